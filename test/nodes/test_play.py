"""rpr-play, as its own process, to a subscriber in the test process: every message of every chosen topic
arrives once, in order, byte for byte as recorded (so with its recorded stamp); a latched topic reaches a
subscriber that joins after it was played; a bag written by rosbags plays too; bad input is one line,
exit 2. (How long --rate 2 takes is measured in bench, `python -m bench --only play`, not here.)"""

from __future__ import annotations

import importlib
import signal
from pathlib import Path

import numpy as np
import pytest

from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_interfaces.bag import BagWriter

NAMES = ["joint1", "joint2", "joint3"]
N = 200


def msg_class(type_name: str):
    """The Python class of a ROS type name, pkg/msg/Type (not imported from conftest: under `make test`
    the module named conftest is test/unit's)."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def raw_subscription(ros, topic: str, type_name: str, qos=None) -> list[bytes]:
    got: list[bytes] = []
    ros.node.create_subscription(msg_class(type_name), topic, lambda data: got.append(bytes(data)),
                                 qos or ros.qos(), raw=True)
    return got


def latched_qos():
    from rpr_interfaces import convert as C

    return C.qos(T.LATCHED_QOS)


def make_bag(path: Path, steps: int = N, period_ns: int = 1_000_000) -> dict[str, list[bytes]]:
    """/robot_description (latched) at 0, then /joint_states and /ee_pose each step; what was written."""
    js, pose = W.JointStateBytes(NAMES, 3, 3, 3), W.PoseBytes()
    written: dict[str, list[bytes]] = {T.ROBOT_DESCRIPTION: [], T.JOINT_STATES: [], T.EE_POSE: []}
    with BagWriter(path) as bag:
        bag.add_topic(T.ROBOT_DESCRIPTION, T.TOPICS[T.ROBOT_DESCRIPTION].type, T.offered_qos_yaml(T.LATCHED_QOS))
        for topic in (T.JOINT_STATES, T.EE_POSE):
            bag.add_topic(topic, T.TOPICS[topic].type, T.offered_qos_yaml(T.DATA_QOS))
        urdf = W.encode(T.TOPICS[T.ROBOT_DESCRIPTION].type, {"data": "<robot name='rpr'/>"})
        bag.write(T.ROBOT_DESCRIPTION, urdf, 0)
        written[T.ROBOT_DESCRIPTION].append(urdf)
        for k in range(steps):
            t = k * period_ns
            q = np.array([0.001 * k, -0.002 * k, 0.5])
            for topic, data in ((T.JOINT_STATES, js(t, q, q, q)), (T.EE_POSE, pose(t, q, [0.0, 0.0, 0.0, 1.0]))):
                bag.write(topic, data, t)
                written[topic].append(data)
    return written


def test_every_message_of_the_chosen_topics_arrives_once_in_order(ros, tmp_path):
    written = make_bag(tmp_path / "bag")
    got = {t: raw_subscription(ros, t, T.TOPICS[t].type) for t in (T.JOINT_STATES, T.EE_POSE)}
    other = raw_subscription(ros, T.ROBOT_DESCRIPTION, T.TOPICS[T.ROBOT_DESCRIPTION].type, latched_qos())
    player = ros.launch("rpr-play", args=[str(tmp_path / "bag"), "--rate", "0", "--topics", T.JOINT_STATES,
                                          T.EE_POSE, "--wait", "30"])
    ros.wait_for([ros.condition("rpr-play exited", lambda: not player.running())], watch=[])
    assert player.returncode == 0, player.tail()
    ros.wait_for([ros.condition(f"{N} messages on each topic", lambda: all(len(g) >= N for g in got.values()))],
                 watch=[])
    ros.spin(0.2)  # nothing more comes: each message once
    for topic, messages in got.items():
        assert messages == written[topic], topic  # in order, byte for byte: the recorded stamps
        assert [W.stamp_of(m) for m in messages] == [k * 1_000_000 for k in range(N)]
    assert other == []  # not chosen: not played
    assert f"played {2 * N} messages on 2 topics" in player.output()


def test_a_latched_topic_reaches_a_subscriber_that_joins_after_it_was_played(ros, tmp_path):
    make_bag(tmp_path / "bag", steps=120, period_ns=500_000_000)  # a minute of recording, at the recorded rate
    states = raw_subscription(ros, T.JOINT_STATES, T.TOPICS[T.JOINT_STATES].type)
    player = ros.launch("rpr-play", args=[str(tmp_path / "bag"), "--topics", T.ROBOT_DESCRIPTION, T.JOINT_STATES,
                                          "--wait", "0.5"])
    # any /joint_states message comes after the /robot_description message, which was played at 0
    ros.wait_for(ros.condition("a joint state", lambda: bool(states)), watch=[player])
    late = raw_subscription(ros, T.ROBOT_DESCRIPTION, T.TOPICS[T.ROBOT_DESCRIPTION].type, latched_qos())
    ros.wait_for(ros.condition("the late subscriber's /robot_description", lambda: bool(late)), watch=[player])
    assert W.decode(T.TOPICS[T.ROBOT_DESCRIPTION].type, late[0]).data == "<robot name='rpr'/>"
    assert player.stop(signal.SIGTERM) == 128 + signal.SIGTERM


def test_a_bag_written_by_rosbags_plays(ros, tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    JointState = store.types["sensor_msgs/msg/JointState"]
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    written = []
    with Writer(tmp_path / "rb", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection(T.JOINT_STATES, JointState.__msgtype__, typestore=store)
        for k in range(50):
            msg = JointState(header=Header(stamp=Time(sec=k, nanosec=7), frame_id=""), name=NAMES,
                             position=np.array([0.1 * k, 0.0, 0.2]), velocity=np.zeros(3), effort=np.zeros(3))
            data = bytes(store.serialize_cdr(msg, JointState.__msgtype__))
            w.write(conn, k * 1_000_000_000 + 7, data)
            written.append(data)
    got = raw_subscription(ros, T.JOINT_STATES, T.TOPICS[T.JOINT_STATES].type)
    clocks = raw_subscription(ros, T.CLOCK, T.TOPICS[T.CLOCK].type)
    player = ros.launch("rpr-play", args=[str(tmp_path / "rb"), "--rate", "0", "--clock", "--wait", "30"])
    ros.wait_for([ros.condition("rpr-play exited", lambda: not player.running())], watch=[])
    assert player.returncode == 0, player.tail()
    ros.wait_for(ros.condition("50 joint states and clocks", lambda: len(got) >= 50 and len(clocks) >= 50),
                 watch=[])
    assert got == written
    # --clock: one /clock at each recorded (log) time, before the message of that time
    assert [W.read_clock(c) for c in clocks] == [k * 1_000_000_000 + 7 for k in range(50)]


@pytest.mark.parametrize(("case", "words"), [
    ("missing", ["no such file"]),
    ("empty", ["empty"]),
    ("truncated", ["truncated", "rpr-bag-recover"]),
    ("unknown topic", ["--topics", "/nope"]),
    ("not installed", ["/tf", "tf2_msgs/msg/TFMessage", "not installed"]),
    ("negative rate", ["--rate"]),
])
def test_bad_input_is_one_line_and_exit_2(case, words, tmp_path, capsys):
    from rpr_sim.tools import play
    from rpr_sim.tools.cli import run_cli

    bag = tmp_path / "bag"
    argv = [str(bag)]
    if case == "missing":
        bag = tmp_path / "nothing"
        argv = [str(bag)]
    elif case == "empty":
        with BagWriter(bag) as w:
            w.add_topic(T.JOINT_STATES, T.TOPICS[T.JOINT_STATES].type)
    else:
        make_bag(bag, steps=20)
        if case == "truncated":
            mcap = bag / "bag_0.mcap"
            mcap.write_bytes(mcap.read_bytes()[:-100])
        elif case == "unknown topic":
            argv += ["--topics", "/nope"]
        elif case == "not installed":
            with BagWriter(tmp_path / "tf") as w:
                w.add_topic(T.TF, T.TOPICS[T.TF].type)
                w.write(T.TF, W.TransformsBytes([("base_link", "link1")])(0, [[0, 0, 0, 0, 0, 0, 1]]), 0)
            argv = [str(tmp_path / "tf"), "--topics", T.TF]
        elif case == "negative rate":
            argv += ["--rate", "-1"]
    code = run_cli(play.PROG, play._main, argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("rpr-play: error:") and "Traceback" not in err, err
    for w in words:
        assert w in err, err


def test_help_shows_the_ros2_bag_play_options_it_matches(capsys):
    from rpr_sim.tools import play

    with pytest.raises(SystemExit) as exc:
        play._main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for word in ("ros2 bag play", "-r/--rate", "--topics", "-l/--loop", "--clock", "--wait-for-all-acked",
                 "transient local", "ROS_DOMAIN_ID"):
        assert word in text, word
