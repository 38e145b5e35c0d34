"""rpr_interfaces.columns: a bag's topics cut into numpy columns give the arrays of the generic path
(mcap_ros2's decoder, then arrays_from_messages) key by key, dtype by dtype and bit for bit: for the
project's own bags (every topic of a run), for a sample bag of every container option, for a bag written
by rosbags, and where the fast path must give way (a layout that changes, garbage among the messages).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from test_bag import write_sample_bag

from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_interfaces.bag import BagWriter, arrays_from_messages, message_counts, read_arrays, read_bag
from rpr_interfaces.columns import read_columns_with_paths
from rpr_sim.model.config import config_dir
from rpr_sim.tools import core_loop
from rpr_sim.tools.scenario import load_scenario


def generic(bag: Path, topics: list[str]) -> dict[str, dict[str, Any]]:
    msgs = read_bag(bag, topics)
    return {t: arrays_from_messages(msgs[t]) for t in topics}


def assert_same_arrays(got: dict[str, Any], want: dict[str, Any], topic: str) -> None:
    assert set(got) == set(want), f"{topic}: keys {sorted(set(got) ^ set(want))}"
    for key, w in want.items():
        g = got[key]
        assert (g.dtype, g.shape) == (w.dtype, w.shape), f"{topic} {key}: {g.dtype}{g.shape} != {w.dtype}{w.shape}"
        if w.dtype == object:
            assert (g == w).all(), f"{topic} {key}"
        else:
            assert g.tobytes() == w.tobytes(), f"{topic} {key}"  # bit for bit: -0.0 and NaN payloads too


def check_bag(bag: Path) -> dict[str, str]:
    topics = list(message_counts(bag))
    cols, paths = read_columns_with_paths(bag, topics)
    want = generic(bag, topics)
    for t in topics:
        assert_same_arrays(cols[t], want[t], t)
    return paths


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short run of the admittance scenario: contact, wrenches, Cartesian references, the controller's
    state and markers, /tf and /tf_static."""
    tmp = tmp_path_factory.mktemp("run")
    data = yaml.safe_load((config_dir() / "scenarios" / "admittance.yaml").read_text())
    data["duration"] = 0.2
    path = tmp / "admittance_short.yaml"
    path.write_text(yaml.safe_dump(data))
    core_loop.run(load_scenario(path), tmp / "bag")
    return tmp / "bag"


def test_every_topic_of_a_run_is_cut_into_columns_equal_to_the_generic_arrays(run_bag: Path):
    paths = check_bag(run_bag)
    for t in (T.JOINT_STATES, T.EE_POSE, T.EE_WRENCH, T.CONTACT_WRENCH, T.EFFORT_COMMAND, T.CARTESIAN_REFERENCE,
              T.CONTROLLER_STATE, T.CLOCK, T.TF):
        assert paths[t] == "columns", (t, paths[t])
    assert paths[T.PLANT_DIAGNOSTICS].startswith("generic: ")  # its values' strings change length


@pytest.mark.parametrize(("compression", "chunk_size"), [(None, 1 << 20), ("zstd", 4096), ("lz4", 1500)])
def test_a_sample_bag_of_every_container_option_reads_as_the_generic_path(tmp_path: Path, compression, chunk_size):
    write_sample_bag(tmp_path / "b", compression, chunk_size)
    paths = check_bag(tmp_path / "b")
    assert paths["/joint_states"] == paths["/clock"] == paths["/tf"] == "columns"
    assert paths["/cmd"].startswith("generic: ")  # random trajectories and frames: one size per message
    assert paths["/pose"].startswith("generic: ")
    assert paths["/never"] == "columns"  # no messages: the empty arrays of arrays_from_messages


def test_a_bag_written_by_rosbags_reads_the_same(tmp_path: Path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    js = W.JointStateBytes(["joint1", "joint2", "joint3"], 3, 3, 3)
    with Writer(tmp_path / "rb", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection(T.JOINT_STATES, "sensor_msgs/msg/JointState", typestore=store)
        for k in range(50):
            t = 1_000_000 * k
            w.write(conn, t, js(t, (0.1 * k, -0.2, 0.3), (k, 0.0, -1.0), (0.5, -0.0, float(k))))
    paths = check_bag(tmp_path / "rb")
    assert paths[T.JOINT_STATES] == "columns"
    assert read_arrays(tmp_path / "rb", T.JOINT_STATES)["position"][:, 0].tolist() == [0.1 * k for k in range(50)]


def test_padding_is_not_part_of_the_layout(tmp_path: Path):
    """FastCDR leaves padding uninitialised: messages that differ only there are one layout."""
    ps = W.PoseBytes("base_link")
    with BagWriter(tmp_path / "b") as w:
        w.add_topic("/p", "geometry_msgs/msg/PoseStamped")
        for k in range(4):
            data = bytearray(ps(k, (k, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0)))
            pad = 4 + 8 + 4 + len("base_link") + 1  # after the frame id, up to the 8-aligned position
            data[pad:pad + (-(pad - 4) & 7)] = bytes([k + 1]) * (-(pad - 4) & 7)
            w.write("/p", bytes(data), k)
    assert check_bag(tmp_path / "b") == {"/p": "columns"}


def test_a_layout_that_changes_within_a_topic_reads_the_generic_way(tmp_path: Path):
    with BagWriter(tmp_path / "b") as w:
        w.add_topic("/js", "sensor_msgs/msg/JointState")
        for k, names in enumerate([["a", "b"], ["a", "b"], ["c", "d"]]):  # the same size, other strings
            w.write_message("/js", W.joint_state(k, names, [1.0, 2.0]), k)
        w.add_topic("/other", "sensor_msgs/msg/JointState")
        for k, names in enumerate([["a"], ["a", "b"]]):  # another size
            w.write_message("/other", W.joint_state(k, names, [1.0] * len(names)), k)
    paths = check_bag(tmp_path / "b")
    assert paths == {"/js": "generic: messages of more than one layout",
                     "/other": "generic: messages of more than one size"}
    assert read_arrays(tmp_path / "b", "/js")["name"].tolist() == [["a", "b"], ["a", "b"], ["c", "d"]]


def test_a_message_that_does_not_decode_is_left_out_as_read_bag_does(tmp_path: Path):
    js = W.JointStateBytes(["joint1", "joint2", "joint3"], 3, 3, 3)
    good = js(5, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    with BagWriter(tmp_path / "b") as w:
        w.add_topic(T.JOINT_STATES, "sensor_msgs/msg/JointState")
        w.write(T.JOINT_STATES, good, 1)
        w.write(T.JOINT_STATES, b"\x00\x01\x00\x00" + b"\xff" * (len(good) - 4), 2)  # same size, absurd lengths
        w.write(T.JOINT_STATES, good, 3)
    paths = check_bag(tmp_path / "b")
    assert paths[T.JOINT_STATES] == "generic: messages of more than one layout"
    assert read_arrays(tmp_path / "b", T.JOINT_STATES)["log_time_ns"].tolist() == [1, 3]


def test_messages_out_of_log_time_order_come_back_sorted(tmp_path: Path):
    js = W.JointStateBytes(["joint1"], 1, 1, 1)
    with BagWriter(tmp_path / "b") as w:
        w.add_topic("/js", "sensor_msgs/msg/JointState")
        for t in (30, 10, 20, 10):
            w.write("/js", js(t, (float(t),), (0.0,), (0.0,)), t)
    check_bag(tmp_path / "b")
    a = read_arrays(tmp_path / "b", "/js")
    assert a["log_time_ns"].tolist() == [10, 10, 20, 30]
    assert np.array_equal(a["header.stamp"], a["log_time_ns"])


def test_a_truncated_file_is_refused_naming_the_recovery_tool(tmp_path: Path):
    write_sample_bag(tmp_path / "b", None, 1 << 12)
    mcap = tmp_path / "b" / "b_0.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"runs past the end of its file .*rpr-bag-recover"):
        read_arrays(tmp_path / "b", "/joint_states")


def test_a_file_that_is_no_mcap_is_refused(tmp_path: Path):
    (tmp_path / "x.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match=r"is not an MCAP file"):
        read_arrays(tmp_path / "x.mcap", "/joint_states")
