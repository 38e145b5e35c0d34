"""Fuzzing every raw CDR reader and fixed-layout fast path a node uses.

Inputs: arbitrary bytes, and valid buffers of each type (drawn values) with bit flips, truncations,
extensions, and a u32 overwritten by an absurd sequence length (2^32 - 1 and friends). Each reader
returns a value or raises its one documented error (ValueError; the fast paths and stamp_of return
None instead); nothing else escapes, the peak Python allocation stays within a small multiple of the
buffer's size plus a constant, and no example takes seconds (fuzzkit.bounded).
"""

from __future__ import annotations

import struct
from types import SimpleNamespace

import fuzzkit
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rpr_interfaces import topics as T
from rpr_interfaces import wire as W

NAMES = ["joint1", "joint2", "joint3"]
NS = 1_000_000_000

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
anyfloat = st.floats(width=64)
stamps = st.integers(min_value=0, max_value=(2**31 - 1) * NS)
vec3 = st.lists(anyfloat, min_size=3, max_size=3)
names = st.lists(st.text(max_size=12), max_size=5)


# --- valid buffers of each type -------------------------------------------------------------------
def _joint_state(draw) -> bytes:
    nm = draw(st.one_of(st.just(NAMES), names))
    sizes = draw(st.sampled_from([(3, 3, 3), (0, 0, 3), (len(nm),) * 3, (2, 0, 5)]))
    vecs = [draw(st.lists(anyfloat, min_size=n, max_size=n)) for n in sizes if n]
    return W.JointStateBytes(nm, *sizes)(draw(stamps), *vecs)


def _joint_trajectory(draw) -> bytes:
    if draw(st.booleans()):
        return W.JointReferenceBytes(NAMES)(draw(stamps), draw(vec3), draw(vec3), draw(vec3))
    points = draw(st.lists(st.fixed_dictionaries({"positions": st.lists(anyfloat, max_size=4),
                                                  "velocities": st.lists(anyfloat, max_size=4),
                                                  "accelerations": st.lists(anyfloat, max_size=4)}),
                           max_size=3))
    msg = {"header": W.header(draw(stamps), ""), "joint_names": draw(names), "points": points}
    return W.encode("trajectory_msgs/msg/JointTrajectory", msg)


def _pose(draw) -> bytes:
    return W.PoseBytes()(draw(stamps), draw(vec3), draw(st.lists(anyfloat, min_size=4, max_size=4)))


def _six(draw) -> bytes:
    return W.SixBytes()(draw(stamps), draw(st.lists(anyfloat, min_size=6, max_size=6)))


def _clock(draw) -> bytes:
    return W.clock_bytes(draw(stamps))


def _cartesian(draw) -> bytes:
    return W.encode("trajectory_msgs/msg/MultiDOFJointTrajectory",
                    W.cartesian_reference(draw(stamps), draw(vec3), draw(vec3), draw(vec3)))


VALID = {"joint_state": _joint_state, "joint_trajectory": _joint_trajectory, "pose": _pose, "six": _six,
         "clock": _clock, "cartesian": _cartesian}

ABSURD = [2**32 - 1, 2**31, 2**31 - 1, 2**28, 2**16]


@st.composite
def mutated(draw, kinds: tuple[str, ...]) -> bytes:
    """A valid buffer of one of ``kinds``, then zero to three mutations."""
    kind = draw(st.sampled_from(kinds))
    data = bytearray(draw(st.composite(lambda d: VALID[kind](d))()))
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(["flip", "truncate", "extend", "absurd", "u32"]))
        if op == "flip" and data:
            i = draw(st.integers(0, len(data) * 8 - 1))
            data[i // 8] ^= 1 << (i % 8)
        elif op == "truncate":
            del data[draw(st.integers(0, len(data))):]
        elif op == "extend":
            data += draw(st.binary(min_size=1, max_size=64))
        elif op in ("absurd", "u32") and len(data) >= 8:
            o = draw(st.integers(1, (len(data) - 4) // 4)) * 4  # a u32 slot (4-aligned)
            v = draw(st.sampled_from(ABSURD)) if op == "absurd" else draw(st.integers(0, 2**32 - 1))
            data[o:o + 4] = struct.pack("<I", v)
    return bytes(data)


def inputs(*kinds: str):
    return st.one_of(st.binary(max_size=300), mutated(tuple(kinds) or tuple(VALID)))


def check(reader, data: bytes, *, errors: tuple[type[BaseException], ...] = (ValueError,), none_ok=False):
    """reader(data) under the bounds: a value, or one of ``errors``; returns the value (or None)."""
    kind, out = fuzzkit.bounded(lambda: reader(data), n_bytes=len(data))
    if kind == "raised":
        if not isinstance(out, errors):
            raise AssertionError(f"{type(out).__name__} escaped {getattr(reader, '__name__', reader)!r} "
                                 f"on {len(data)} bytes {data[:64].hex()}...: {out}") from out
        return None
    if out is None:
        assert none_ok, "None from a reader that raises instead"
    return out


# --- the codec's readers --------------------------------------------------------------------------
@settings(max_examples=fuzzkit.examples(60, 3000))
@given(inputs())
@fuzzkit.target("wire.read_joint_state")
def test_read_joint_state(data):
    out = check(W.read_joint_state, data)
    if out is not None:
        t, nm, q, qd, eff = out
        assert isinstance(t, int) and all(isinstance(x, str) for x in nm)
        assert 8 * (len(q) + len(qd) + len(eff)) <= len(data)


@settings(max_examples=fuzzkit.examples(60, 3000))
@given(inputs())
@fuzzkit.target("wire.joint_positions")
def test_joint_positions(data):
    out = check(W.joint_positions, data)
    if out is not None:
        assert 8 * len(out[1]) <= len(data)


@settings(max_examples=fuzzkit.examples(60, 3000))
@given(st.lists(inputs("joint_state"), min_size=1, max_size=4))
@fuzzkit.target("wire.JointStateReader")
def test_joint_state_reader_stream(stream):
    """The stateful reader over a stream (its fast path learns the first buffer's layout)."""
    reader = W.JointStateReader()
    for data in stream:
        out = check(reader, data)
        if out is not None:  # the fast path reads what the full path reads (NaN for NaN: compare the bits)
            t, q = W.joint_positions(data)
            assert out[0] == t and struct.pack(f"<{len(q)}d", *out[1]) == struct.pack(f"<{len(q)}d", *q)


@settings(max_examples=fuzzkit.examples(60, 3000))
@given(inputs())
@fuzzkit.target("wire.read_joint_trajectory")
def test_read_joint_trajectory(data):
    out = check(W.read_joint_trajectory, data)
    if out is not None:
        assert 8 * sum(len(s) for p in out[2] for s in p) <= len(data)


@settings(max_examples=fuzzkit.examples(40, 2000))
@given(inputs())
@fuzzkit.target("wire.read_clock")
def test_read_clock(data):
    out = check(W.read_clock, data)
    if out is not None:
        assert out >= 0


@settings(max_examples=fuzzkit.examples(40, 2000))
@given(inputs())
@fuzzkit.target("wire.stamp_of")
def test_stamp_of(data):
    check(W.stamp_of, data, errors=(), none_ok=True)


FAST = {
    "joint_state_reader": lambda: W.joint_state_reader(NAMES, 3, 3, 3),
    "command_reader": lambda: W.joint_state_reader(NAMES, 0, 0, 3),
    "joint_reference_reader": lambda: W.joint_reference_reader(NAMES),
    "PoseBytes.reader": lambda: W.PoseBytes().reader(),
    "SixBytes.reader": lambda: W.SixBytes().reader(),
}


@settings(max_examples=fuzzkit.examples(40, 2000))
@given(st.sampled_from(sorted(FAST)), inputs())
@fuzzkit.target("wire.FixedLayoutReader")
def test_fixed_layout_fast_paths(which, data):
    """A fast path returns (stamp, runs of doubles) for a buffer of its layout and None for any other."""
    reader = FAST[which]()
    out = check(reader, data, errors=(), none_ok=True)
    if out is not None:
        assert len(data) == reader.size


@settings(max_examples=fuzzkit.examples(30, 1500))
@given(inputs())
@fuzzkit.target("wire.decode (generic)")
def test_generic_decode(data):
    """The generic path (mcap_ros2's decoder) behind every non-hot type: ValueError, nothing else."""
    for type_name in ("sensor_msgs/msg/JointState", "trajectory_msgs/msg/MultiDOFJointTrajectory",
                      "geometry_msgs/msg/WrenchStamped"):
        check(lambda d, tn=type_name: W.decode(tn, d), data)


# --- the nodes' readers ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def msg_types():
    from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
    from rclpy.serialization import deserialize_message

    types = {"PoseStamped": PoseStamped, "TwistStamped": TwistStamped, "WrenchStamped": WrenchStamped}
    for t in types.values():  # load each type support once, before anything is measured
        for data in (W.PoseBytes()(0, (0, 0, 0), (0, 0, 0, 1)), b"\0\1\0\0\xff\xff\xff\xff"):
            try:
                deserialize_message(data, t)
            except Exception:  # only warming up
                pass
    return types


def max_rss_mb() -> float:
    """This process's peak resident set (MB): rclpy's C allocations, which tracemalloc does not see."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


STAMPED = {  # what the environment (pose, twist) and the plant (contact wrench) read
    "PoseStamped": (lambda: W.PoseBytes().reader(), lambda m: (m.pose.position.x, m.pose.position.y,
                                                               m.pose.position.z)),
    "TwistStamped": (lambda: W.SixBytes().reader(), lambda m: (m.twist.linear.x, m.twist.linear.y,
                                                               m.twist.linear.z)),
    "WrenchStamped": (lambda: W.SixBytes().reader(), lambda m: (m.wrench.force.x, m.wrench.torque.z)),
}


@settings(max_examples=fuzzkit.examples(40, 2000))
@given(st.sampled_from(sorted(STAMPED)), inputs("pose", "six", "joint_state"))
@fuzzkit.target("nodes.read_stamped")
def test_read_stamped(msg_types, type_name, data):
    """rpr_sim.nodes.common.read_stamped: the fast path, else rclpy's deserialisation; ValueError."""
    from rpr_sim.nodes.common import read_stamped

    make_reader, values = STAMPED[type_name]
    before = max_rss_mb()
    check(lambda d: read_stamped(d, make_reader(), msg_types[type_name], values), data)
    assert max_rss_mb() - before < 64, "rclpy's deserialisation allocated far more than the buffer warrants"


@pytest.fixture(scope="module")
def tf_tree():
    from rpr_sim.model import load_robot
    from rpr_sim.nodes.tf import TfTree

    return TfTree(load_robot("config/robots/rpr.yaml"))


@settings(max_examples=fuzzkit.examples(40, 2000))
@given(inputs("joint_state"))
@fuzzkit.target("nodes.tf.encode_from_joint_state")
def test_tf_from_joint_state(tf_tree, data):
    """The recorder's /tf path: a raw JointState to TFMessage bytes, or ValueError."""
    check(tf_tree.encode_from_joint_state, data)


RECORDED = [T.JOINT_STATES, T.CLOCK, T.EE_POSE, T.PLANT_DIAGNOSTICS, T.CONTROLLER_MARKERS, T.ROBOT_DESCRIPTION]


@pytest.fixture(scope="module")
def bag_writer(tmp_path_factory):
    from rpr_interfaces.bag import BagWriter

    writer = BagWriter(tmp_path_factory.mktemp("fuzz") / "bag")
    for topic in RECORDED:
        writer.add_topic(topic, T.TOPICS[topic].type, "")
    writer.add_topic(T.TF, T.TOPICS[T.TF].type, "")  # the recorder's /tf of each joint state
    yield writer
    writer.close()


def recorder_callback(tf_tree, bag_writer, topic: str):
    """The recorder's raw callback for ``topic`` (rpr_sim.nodes.recorder.RecorderNode._callback), bound to
    a stand-in node that writes into a real bag (whose log times are unsigned) and keeps what it wrote."""
    from rpr_sim.nodes import recorder as R

    written: list = []

    def write(*args):
        bag_writer.write(*args)
        written.append(args)

    node = SimpleNamespace(
        writer=SimpleNamespace(write=write), counts={topic: 0},
        tf=tf_tree, tf_written={T.TF: 0}, latched=set(), sim_time_from_input=True, set_sim_time=lambda t: None,
        last_stamp=0, last_receive=0.0, tf_errors=0,
        get_logger=lambda: SimpleNamespace(warning=lambda *a, **k: None))
    type_name = T.TOPICS[topic].type
    stamped = 2 if type_name in R._ARRAY_STAMPED else int(type_name.startswith(R._STAMPED_PREFIXES))
    return node, written, R.RecorderNode._callback(node, topic, stamped)


@settings(max_examples=fuzzkit.examples(40, 2000))
@given(st.sampled_from(RECORDED), inputs())
@fuzzkit.target("nodes.recorder callback")
def test_recorder_callback(tf_tree, bag_writer, topic, data):
    """The recorder writes every buffer it is given (it records, it does not judge) and nothing escapes
    its callback."""
    node, written, callback = recorder_callback(tf_tree, bag_writer, topic)
    check(callback, data, errors=(), none_ok=True)
    assert written and written[0][1] == data and node.counts[topic] == 1


READERS = {"read_joint_state": W.read_joint_state, "joint_positions": W.joint_positions,
           "read_joint_trajectory": W.read_joint_trajectory, "read_clock": W.read_clock,
           "decode": lambda d: W.decode("sensor_msgs/msg/JointState", d)}


@pytest.mark.parametrize("name", sorted(READERS))
def test_a_length_of_2_32_minus_1_at_every_u32_slot_is_refused_quickly_within_the_allocation_bound(name):
    """Not drawn: every 4-aligned u32 of a JointState and of a JointTrajectory set to 2^32 - 1, in turn."""
    reader = READERS[name]
    for good in (W.JointStateBytes(NAMES, 3, 3, 3)(5, [0.1] * 3, [0.2] * 3, [0.3] * 3),
                 W.JointReferenceBytes(NAMES)(5, [0.1] * 3, [0.2] * 3, [0.3] * 3)):
        try:  # once unmeasured: the generic decoder is generated on first use
            reader(good)
        except ValueError:
            pass
        for o in range(4, len(good) - 3, 4):
            data = bytearray(good)
            data[o:o + 4] = struct.pack("<I", 2**32 - 1)
            check(reader, bytes(data))  # bounded: 64 bytes per input byte + 256 KiB, under 5 s
