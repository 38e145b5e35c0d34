"""Clean shutdown: the full graph (runner.graph_spec's nodes and params, environment included) started
through the launch helper; the recorder gets SIGINT or SIGTERM mid-run and closes a bag rosbags reads;
then every other node exits 0 on SIGINT. A lagging recorder loses nothing when a producer stops."""

from __future__ import annotations

import json
import signal

import pytest
import yaml

from rpr_interfaces import topics as T
from rpr_sim.tools.cli import EXIT_OK
from rpr_sim.tools.runner import graph_spec
from rpr_sim.tools.scenario import load_scenario

ROLE_OF = {"plant": "plant", "environment": "environment", "trajectory": "trajectory", "recorder": "recorder"}
OWN = {T.READY, T.STATUS}


def rosbags_counts(bag) -> dict[str, int]:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    counts: dict[str, int] = {}
    with Reader(bag) as reader:
        for conn, _t, raw in reader.messages():
            store.deserialize_cdr(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    return counts


def metadata_counts(bag) -> dict[str, int]:
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    return {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}


def diag_step(msg) -> int:
    return int({kv.key: kv.value for kv in msg.status[0].values}["step"])


@pytest.mark.ros
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_recorder_closes_the_bag_on_signal_mid_run_and_every_node_exits_0(ros, demo_yaml, sig):
    # the demo with a (far away) contact plane, so that the environment node is in the graph too
    path = demo_yaml(ros.dir, 60.0, name="demo_env", environment={
        "type": "spring_plane", "axis": "z", "side": 1, "position": -5.0, "stiffness": 1000.0})
    sc = load_scenario(path)
    specs = graph_spec(sc, ros.dir, "lockstep")
    names = [n.name for n in specs]
    assert names[-1] == "plant" and {"trajectory", "environment", "recorder", sc.scheme} <= set(names)
    diags = ros.subscribe(T.PLANT_DIAGNOSTICS)
    # stopped while the graph runs, the recorder's drain never sees drain_idle without a message: it
    # closes after drain_timeout (10 s by default); 1 s keeps the test short
    specs[names.index("recorder")].params["drain_timeout"] = 1.0
    procs = {}
    for n in specs:
        ready = [ros.status_is("running"), ros.got(T.PLANT_DIAGNOSTICS)] if n.name == "plant" else None
        procs[n.name] = ros.launch(n.exe, n.params, name=n.name, ready=ready)
    # every node's topics have the types of rpr_interfaces.topics.TOPICS
    recorded = dict.fromkeys(specs[names.index("recorder")].params["topics"])
    for name in names:
        pubs, subs = ros.topics_of(name)
        role = ROLE_OF.get(name, "controller")
        for topic, types in pubs.items():
            if topic in OWN:
                continue
            assert topic in T.TOPICS and types == [T.TOPICS[topic].type], (name, topic, types)
            assert T.TOPICS[topic].publisher == role, (name, topic)
        for topic, types in subs.items():
            if topic not in OWN:
                assert types == [T.TOPICS[topic].type], (name, topic, types)
        if name == "recorder":
            assert set(recorded) <= set(subs), set(recorded) - set(subs)

    ros.wait_for(ros.condition("0.5 s of sim time", lambda: diag_step(diags[-1]) >= 500))
    recorder = procs["recorder"]
    assert recorder.stop(sig) == EXIT_OK, recorder.tail()
    assert "bag closed" in recorder.output()
    # the loop goes on without the recorder (it is not part of the lockstep)
    at = diag_step(diags[-1])
    ros.wait_for(ros.condition("100 more steps", lambda: diag_step(diags[-1]) >= at + 100),
                 watch=[p for p in procs.values() if p is not recorder])

    bag = ros.dir / "bag"
    assert (bag / "metadata.yaml").exists()
    meta = metadata_counts(bag)
    assert rosbags_counts(bag) == {t: n for t, n in meta.items() if n}
    summary = json.loads((ros.dir / "summaries" / "recorder.json").read_text())
    assert summary["exit_code"] == EXIT_OK
    for topic, n in summary["received"].items():
        assert meta[topic] == n, topic
    assert set(recorded) <= set(meta)
    for topic in recorded:
        if topic == T.CONTROLLER_DIAGNOSTICS:  # published only when an input is refused: none in a clean run
            continue
        assert meta[topic] > 0, f"nothing recorded on {topic}"
    assert meta[T.JOINT_STATES] >= 500

    codes = ros.stop_all(signal.SIGINT)
    assert codes == dict.fromkeys(names, EXIT_OK), ros.tails()  # the recorder's code from its own signal
    for name in names:
        s = json.loads((ros.dir / "summaries" / f"{name}.json").read_text())
        assert s["exit_code"] == EXIT_OK, name


@pytest.mark.ros
def test_a_lagging_recorder_loses_nothing_when_a_producer_stops(ros):
    """The recorder is frozen (SIGSTOP) while the trajectory streams 3000 references, then the
    trajectory is stopped: it must not take the messages the recorder has not acknowledged with it."""
    from rosgraph_msgs.msg import Clock

    from rpr_interfaces import convert as C

    clock = ros.publisher(T.CLOCK)
    refs = ros.subscribe(T.JOINT_REFERENCE)
    recorder = ros.launch("recorder", {"bag_dir": str(ros.dir / "bag"), "topics": [T.JOINT_REFERENCE]})
    trajectory = ros.launch("trajectory", {
        "joint_reference": "{type: sum_of_sines, offset: [0, 0.05, 0], amplitude: [0.4, 0.05, 0.5], "
                           "frequency_hz: [0.3, 0.25, 0.4]}", "duration": 5.0,
        "expected_subscribers": [f"{T.JOINT_REFERENCE}=2"]},
        ready=[ros.node_ready("trajectory"), ros.node_ready("recorder"), ros.matched(clock)])
    n = 3000
    recorder.popen.send_signal(signal.SIGSTOP)
    try:
        for k in range(n):
            msg = Clock()
            msg.clock = C.stamp(k * 1_000_000)
            clock.publish(msg)
        ros.wait_for(ros.got(T.JOINT_REFERENCE, n))
        trajectory.popen.send_signal(signal.SIGINT)
        ros.spin(0.5)  # the trajectory is now either gone (the bug) or waiting for the recorder's acks
    finally:
        recorder.popen.send_signal(signal.SIGCONT)
    assert trajectory.wait() == EXIT_OK, trajectory.tail()
    assert trajectory.summary()["published"] == {T.JOINT_REFERENCE: n}
    assert trajectory.summary()["unacknowledged"] == []
    assert len(refs) == n
    assert recorder.stop(signal.SIGINT) == EXIT_OK, recorder.tail()
    assert recorder.summary()["received"][T.JOINT_REFERENCE] == n
    assert metadata_counts(ros.dir / "bag")[T.JOINT_REFERENCE] == n


@pytest.mark.ros
def test_a_producer_that_stops_before_a_frozen_subscriber_acknowledged_says_so(ros):
    """No silent loss: past ack_timeout the trajectory goes, names the topic in its log and summary."""
    from rosgraph_msgs.msg import Clock

    from rpr_interfaces import convert as C

    clock = ros.publisher(T.CLOCK)
    ros.subscribe(T.JOINT_REFERENCE)
    recorder = ros.launch("recorder", {"bag_dir": str(ros.dir / "bag"), "topics": [T.JOINT_REFERENCE]})
    trajectory = ros.launch("trajectory", {
        "joint_reference": "{type: setpoint, value: [0, 0.05, 0]}", "duration": 5.0, "ack_timeout": 0.5,
        "expected_subscribers": [f"{T.JOINT_REFERENCE}=2"]},
        ready=[ros.node_ready("trajectory"), ros.node_ready("recorder"), ros.matched(clock)])
    recorder.popen.send_signal(signal.SIGSTOP)
    try:
        for k in range(2000):  # more than the shared-memory port queue (512) holds
            msg = Clock()
            msg.clock = C.stamp(k * 1_000_000)
            clock.publish(msg)
        ros.wait_for(ros.got(T.JOINT_REFERENCE, 2000))
        assert trajectory.stop(signal.SIGINT) == EXIT_OK, trajectory.tail()
    finally:
        recorder.popen.send_signal(signal.SIGCONT)
    assert trajectory.summary()["unacknowledged"] == [T.JOINT_REFERENCE]
    assert "not acknowledged within ack_timeout=0.5 s" in trajectory.output()
    assert recorder.stop(signal.SIGINT) == EXIT_OK, recorder.tail()
