"""rpr_sim.nodes.tf: the link transforms for /tf and /tf_static compose to RobotModel.frame_placements, their
TFMessage CDR is the dynamic encoder's and decodes with an independent reader (rosbags' jazzy typestore,
which knows tf2_msgs), the raw JointState reader gets the positions right, and an in-process bag carries
/tf for every joint state."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.typesys import Stores, get_typestore

from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_interfaces.wire import JointStateReader, joint_positions
from rpr_sim.model import load_robot
from rpr_sim.nodes.tf import TF_TYPE, TfTree, kinematic_chain

TS = get_typestore(Stores.ROS2_JAZZY)
ROBOTS = ["rpr", "pendulum"]
TOL = 1e-12


def matrix(p, quat) -> np.ndarray:
    """4x4 from a translation and an (x, y, z, w) quaternion, written out independently of rpr_sim.nodes.tf."""
    x, y, z, w = quat
    n = x * x + y * y + z * z + w * w
    assert abs(n - 1.0) < 1e-12, f"not a unit quaternion: {quat}"
    T_ = np.eye(4)
    T_[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    T_[:3, 3] = p
    return T_


def compose(items, base: str = T.BASE_FRAME) -> dict[str, np.ndarray]:
    """Frame poses in the base frame from (parent, child, p, quat) edges, as a TF listener would."""
    out = {base: np.eye(4)}
    pending = list(items)
    while pending:
        progressed = False
        for e in list(pending):
            parent, child, p, r = e
            if parent in out:
                out[child] = out[parent] @ matrix(p, r)
                pending.remove(e)
                progressed = True
        assert progressed, f"edges not connected to {base}: {pending}"
    return out


def decoded_items(msg) -> list[tuple]:
    return [(tr.header.frame_id, tr.child_frame_id,
             (tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z),
             (tr.transform.rotation.x, tr.transform.rotation.y, tr.transform.rotation.z, tr.transform.rotation.w))
            for tr in msg.transforms]


def assert_placements(model, poses: dict[str, np.ndarray], q) -> None:
    expected = model.frame_placements(np.asarray(q, dtype=float))
    assert set(expected) <= set(poses), f"missing frames: {set(expected) - set(poses)}"
    for name, M in expected.items():
        err = float(np.abs(poses[name] - M).max())
        assert err < TOL, f"{name} at q = {list(q)}: off by {err:.3g}"


def test_rpr_tree_follows_the_joints():
    chain = kinematic_chain(load_robot("rpr"))
    assert [(j.name, j.type, j.parent, j.child) for j in chain] == [
        ("joint1", "revolute", "base_link", "link1"), ("joint2", "prismatic", "link1", "link2"),
        ("joint3", "revolute", "link2", "link3"), ("ee_joint", "fixed", "link3", "ee")]
    tree = TfTree(load_robot("rpr"))
    assert [(p, c) for p, c, *_ in tree.transforms([0.0, 0.0, 0.0])] == [
        ("base_link", "link1"), ("link1", "link2"), ("link2", "link3")]
    assert [(p, c) for p, c, *_ in tree.static_transforms()] == [("link3", "ee")]


@pytest.mark.parametrize("robot", ROBOTS)
def test_transforms_compose_to_frame_placements(robot):
    model = load_robot(robot)
    tree = TfTree(model)
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = rng.uniform(model.lower - 0.5, model.upper + 0.5)  # beyond the limits too: TF does not clamp
        assert_placements(model, compose(tree.transforms(q) + tree.static_transforms()), q)
        assert_placements(model, tree.placements(q), q)


def test_a_wrong_tree_is_caught():
    """Negative control: swapping two joint values moves the frames off frame_placements."""
    model = load_robot("rpr")
    tree = TfTree(model)
    q = np.array([0.3, 0.1, -0.7])
    with pytest.raises(AssertionError):
        assert_placements(model, compose(tree.transforms(q[[2, 1, 0]]) + tree.static_transforms()), q)


@pytest.mark.parametrize("robot", ROBOTS)
def test_encoding_is_the_dynamic_encoders_and_rosbags_decodes_it(robot):
    model = load_robot(robot)
    tree = TfTree(model)
    rng = np.random.default_rng(2)
    for i in range(50):
        q = rng.uniform(model.lower, model.upper)
        t_ns = int(rng.integers(0, 10**12)) + i
        data = tree.encode(t_ns, q)
        assert data == W.encode(TF_TYPE, tree.message(t_ns, q), fast=False)
        msg = TS.deserialize_cdr(data, TF_TYPE)
        assert all(tr.header.stamp.sec * 10**9 + tr.header.stamp.nanosec == t_ns for tr in msg.transforms)
        items = decoded_items(msg)
        assert items == [(p, c, tuple(v), tuple(r)) for p, c, v, r in tree.transforms(q)]
        static = decoded_items(TS.deserialize_cdr(tree.encode_static(0), TF_TYPE))
        assert_placements(model, compose(items + static), q)
    assert tree.encode_static(5) == W.encode(TF_TYPE, tree.static_message(5), fast=False)


def test_wrong_number_of_positions_is_refused():
    tree = TfTree(load_robot("rpr"))
    with pytest.raises(ValueError, match="expected 3 joint positions"):
        tree.encode(0, [0.0, 0.1])


def joint_state(t_ns: int, names, q, frame: str = "") -> bytes:
    return W.encode("sensor_msgs/msg/JointState", {"header": {"stamp": t_ns, "frame_id": frame}, "name": names,
                                                     "position": list(q), "velocity": list(q), "effort": list(q)})


def test_joint_state_reader():
    read = JointStateReader()
    rng = np.random.default_rng(3)
    cases = [(["joint1", "joint2", "joint3"], "", 3), (["joint1", "joint2", "joint3"], "", 3),
             (["a", "bb", "ccc", "dddd"], "base_link", 4), (["joint1"], "x", 1), ([], "", 0),
             (["joint1", "joint2", "joint3"], "", 3)]
    for names, frame, n in cases:
        for _ in range(3):
            q = rng.normal(size=n)
            t_ns = int(rng.integers(0, 10**12))
            data = joint_state(t_ns, names, q, frame)
            assert joint_positions(data) == (t_ns, tuple(q))
            assert read(data) == (t_ns, tuple(q)), (names, frame)
    with pytest.raises(ValueError, match="truncated"):
        joint_positions(joint_state(5, ["joint1", "joint2"], [1.0, 2.0])[:30])
    big_endian = bytearray(joint_state(5, ["joint1"], [1.0]))
    big_endian[1] = 0
    with pytest.raises(ValueError, match="little-endian"):
        joint_positions(bytes(big_endian))


def test_tf_from_a_raw_joint_state():
    model = load_robot("rpr")
    tree = TfTree(model)
    q = [0.4, -0.2, 1.1]
    t_ns, data = tree.encode_from_joint_state(joint_state(1_234_000_000, model.joint_names, q))
    assert t_ns == 1_234_000_000
    assert data == tree.encode(t_ns, q)


def demo_copy(directory: Path, duration: float) -> Path:
    from rpr_sim.model.config import config_dir

    data = yaml.safe_load((config_dir() / "scenarios" / "demo.yaml").read_text())
    data["duration"] = duration
    path = directory / "demo_tf.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_in_process_bag_carries_tf_for_every_joint_state(tmp_path):
    """The in-process run's bag, read back with rosbags: /tf per /joint_states message at its stamp,
    equal to frame_placements at its positions; /tf_static once, transient local."""
    from rosbags.rosbag2 import Reader

    from rpr_sim.tools import core_loop
    from rpr_sim.tools.scenario import load_scenario

    sc = load_scenario(demo_copy(tmp_path, 0.05))
    res = core_loop.run(sc, tmp_path / "bag")
    model = load_robot(sc.robot)
    with Reader(tmp_path / "bag") as reader:
        conns = {c.topic: c for c in reader.connections}
        assert conns[T.TF].msgtype == conns[T.TF_STATIC].msgtype == TF_TYPE
        assert [q.durability.name for q in conns[T.TF_STATIC].ext.offered_qos_profiles] == ["TRANSIENT_LOCAL"]
        assert [q.durability.name for q in conns[T.TF].ext.offered_qos_profiles] == ["VOLATILE"]
        msgs: dict[str, list] = {}
        for conn, t, raw in reader.messages(connections=[conns[T.TF], conns[T.TF_STATIC], conns[T.JOINT_STATES]]):
            msgs.setdefault(conn.topic, []).append((t, TS.deserialize_cdr(raw, conn.msgtype)))
    states, tfs, static = msgs[T.JOINT_STATES], msgs[T.TF], msgs[T.TF_STATIC]
    assert len(states) == len(tfs) == sc.steps + 1 == res.published[T.TF]
    assert len(static) == 1 == res.published[T.TF_STATIC]
    static_items = decoded_items(static[0][1])
    for (t_js, js), (t_tf, tf) in zip(states, tfs, strict=True):
        assert t_js == t_tf
        assert all(tr.header.stamp.sec * 10**9 + tr.header.stamp.nanosec == t_js for tr in tf.transforms)
        assert_placements(model, compose(decoded_items(tf) + static_items), js.position)


@pytest.mark.parametrize("robot", ROBOTS)
def test_block_is_encode_row_by_row(robot):
    """TfTree.block (core_loop's bag, a block of steps at a time) gives encode's bytes for every row."""
    model = load_robot(robot)
    tree = TfTree(model)
    rng = np.random.default_rng(2)
    q = rng.uniform(model.lower - 0.5, model.upper + 0.5, size=(50, model.nq))
    t = np.arange(50, dtype=np.int64) * 999_999_937
    block = tree.block(t, q)
    assert [row.tobytes() for row in block] == [tree.encode(int(x), r.tolist()) for x, r in zip(t, q, strict=True)]
    with pytest.raises(ValueError, match="rows of"):
        tree.block(t, q[:, :-1])
