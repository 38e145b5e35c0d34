"""The fixed-layout encoders (rpr_interfaces.wire) give the generic encoder's bytes, and refuse a
vector of the wrong length instead of writing a shifted message."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpr_interfaces import wire as W

NAMES = ["joint1", "joint2", "joint3"]
STAMPS = [0, 1, 999_999_999, 1_000_000_000, 12_345_678_901]


def generic(kind: str, msg: dict) -> bytes:
    """mcap_ros2's dynamic encoder's bytes (independent of the layouts), which the dict path (for a hot
    type: its layout) gives too."""
    dynamic = W.encode(W.TYPES[kind], msg, fast=False)
    assert W.encode(W.TYPES[kind], msg) == dynamic
    return dynamic


@pytest.mark.parametrize("t", STAMPS)
def test_fixed_layouts_are_byte_identical_to_the_generic_encoder(t):
    rng = np.random.default_rng(t % 1000)
    q, qd, e = rng.normal(size=(3, 3))
    labels = [f"error_{i}" for i in range(6)]
    v6 = rng.normal(size=6)
    quat = rng.normal(size=4)
    assert W.clock_bytes(t) == generic("clock", W.clock(t))
    assert W.JointStateBytes(NAMES, 3, 3, 3)(t, q, qd, e) == generic("joint_state", W.joint_state(t, NAMES, q, qd, e))
    assert W.JointStateBytes(NAMES, 0, 0, 3)(t, e) == generic("joint_state", W.joint_state(t, NAMES, None, None, e))
    assert W.JointStateBytes(labels, 6, 0, 0)(t, v6) == generic("joint_state", W.joint_state(t, labels, v6))
    assert W.JointStateBytes(["a"], 1, 0, 1, frame_id="odd")(t, [1.0], [2.0]) == generic(
        "joint_state", {**W.joint_state(t, ["a"], [1.0], None, [2.0]), "header": W.header(t, "odd")})
    assert W.PoseBytes()(t, q, quat) == generic("pose_stamped", W.pose_stamped(t, q, quat))
    assert W.PoseBytes("tool")(t, q, quat) == generic(
        "pose_stamped", {**W.pose_stamped(t, q, quat), "header": W.header(t, "tool")})
    assert W.SixBytes()(t, v6) == generic("twist_stamped", W.twist_stamped(t, v6))
    assert W.SixBytes()(t, v6) == generic("wrench_stamped", W.wrench_stamped(t, v6))
    assert W.SixBytes()(t, v6[:3]) == generic("wrench_stamped", W.wrench_stamped(t, v6[:3]))
    ref = W.joint_reference(t, NAMES, q, qd, e)
    assert W.JointReferenceBytes(NAMES)(t, q, qd, e) == generic("joint_reference", ref)


def test_fixed_layouts_decode_to_the_values_given():
    q, qd, e = np.array([0.1, 0.2, 0.3]), np.array([-1.0, 0.0, 1.0]), np.array([5.0, 6.0, 7.0])
    m = W.decode(W.TYPES["joint_state"], W.JointStateBytes(NAMES, 3, 3, 3)(2_500_000_000, q, qd, e))
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (2, 500_000_000)
    assert list(m.name) == NAMES
    assert list(m.position) == q.tolist() and list(m.velocity) == qd.tolist()
    assert list(m.effort) == e.tolist()


@pytest.mark.parametrize("call", [
    lambda: W.JointStateBytes(NAMES, 3, 3, 3)(0, [1.0, 2.0], [0.0] * 3, [0.0] * 3),
    lambda: W.JointStateBytes(NAMES, 3, 3, 3)(0, [0.0] * 3, [0.0] * 3),
    lambda: W.JointStateBytes(NAMES, 0, 0, 3)(0, [0.0] * 4),
    lambda: W.PoseBytes()(0, [0.0] * 3, [0.0] * 3),
    lambda: W.SixBytes()(0, [0.0] * 5),
    lambda: W.JointReferenceBytes(NAMES)(0, [0.0] * 3, [0.0] * 2, [0.0] * 3),
    lambda: W.TransformsBytes([("base_link", "link1")])(0, []),
])
def test_a_vector_of_the_wrong_length_is_refused(call):
    with pytest.raises(ValueError, match="expected"):
        call()


def test_labelled_values_follow_their_labels():
    enc = W.LabelledValuesBytes()
    for labels, values in ((["a", "b"], [1.0, 2.0]), (["a", "b", "c"], [1.0, 2.0, 3.0]), (["x"], [4.0])):
        assert enc(7, labels, np.array(values)) == generic("joint_state", W.joint_state(7, labels, values))


def test_blocks_are_row_by_row_the_single_messages():
    """``block`` gives B messages at once; row k is the single encoder's message k, byte for byte."""
    rng = np.random.default_rng(11)
    t = np.array([*STAMPS, 2**31 * 10**9 - 1], dtype=np.int64)
    n = len(t)
    q, qd, e = rng.normal(size=(3, n, 3))
    v6, quat, labels = rng.normal(size=(n, 6)), rng.normal(size=(n, 4)), [f"error_{i}" for i in range(6)]
    js3, js1, jsodd = W.JointStateBytes(NAMES, 3, 3, 3), W.JointStateBytes(NAMES, 0, 0, 3), W.JointStateBytes(
        ["a"], 1, 0, 1, frame_id="odd")
    values = np.hstack([q, qd])
    tf = W.TransformsBytes([("base_link", "link1"), ("link1", "a_longer_name")])
    cases = [
        (W.clock_block, W.clock_bytes, ()),
        (js3.block, js3, (q, qd, e)),
        (js1.block, js1, (e,)),
        (jsodd.block, jsodd, (q[:, :1], e[:, :1])),
        (W.PoseBytes("tool").block, W.PoseBytes("tool"), (q, quat)),
        (W.SixBytes().block, W.SixBytes(), (v6,)),
        (W.SixBytes().block, W.SixBytes(), (v6[:, :3],)),
        (W.JointReferenceBytes(NAMES).block, W.JointReferenceBytes(NAMES), (q, qd, e)),
        (lambda t, v: W.LabelledValuesBytes().block(t, labels, v), lambda t, v: W.LabelledValuesBytes()(t, labels, v),
         (values,)),
        (lambda t, v: W.LabelledValuesBytes().block(t, [], v), lambda t, v: W.LabelledValuesBytes()(t, [], v),
         (np.zeros((n, 0)),)),
        (tf.block, lambda t, p: tf(t, p.tolist()), (rng.normal(size=(n, 2, 7)),)),
    ]
    for block_of, single, matrices in cases:
        block = block_of(t, *matrices)
        singles = [single(int(x), *(m[k] for m in matrices)) for k, x in enumerate(t)]
        assert block.dtype == np.uint8 and block.shape == (n, len(singles[0]))
        assert [row.tobytes() for row in block] == singles


@pytest.mark.parametrize("call", [
    lambda: W.JointStateBytes(NAMES, 3, 3, 3).block(np.zeros(2, np.int64), np.zeros((2, 3)), np.zeros((2, 3))),
    lambda: W.JointStateBytes(NAMES, 0, 0, 3).block(np.zeros(2, np.int64), np.zeros((2, 4))),
    lambda: W.JointStateBytes(NAMES, 0, 0, 3).block(np.zeros(2, np.int64), np.zeros((3, 3))),
    lambda: W.PoseBytes().block(np.zeros(2, np.int64), np.zeros((2, 3)), np.zeros((2, 3))),
    lambda: W.SixBytes().block(np.zeros(2, np.int64), np.zeros((2, 5))),
    lambda: W.JointReferenceBytes(NAMES).block(np.zeros(2, np.int64), *np.zeros((2, 2, 3)), np.zeros((2, 2))),
])
def test_a_block_of_the_wrong_shape_is_refused(call):
    with pytest.raises(ValueError, match="expected"):
        call()


def test_arg_offsets_follow_struct():
    import struct

    fmt = "<4siI7sxxI3dx2dB"
    offsets = W.arg_offsets(fmt)
    args = [b"\x00\x01\x00\x00", -5, 7, b"abcdefg", 3, 1.5, 2.5, 3.5, 4.5, 5.5, 9]
    data = struct.pack(fmt, *args)
    assert len(offsets) == len(args)
    assert struct.unpack_from("<i", data, offsets[1])[0] == -5 and data[offsets[3]:offsets[3] + 7] == b"abcdefg"
    assert [struct.unpack_from("<d", data, o)[0] for o in offsets[5:10]] == [1.5, 2.5, 3.5, 4.5, 5.5]
    assert data[offsets[10]] == 9
    with pytest.raises(ValueError, match="'<'"):
        W.arg_offsets("4si")


@pytest.mark.parametrize("msg", [
    W.joint_state(12_345_678_901, NAMES, [0.1, -0.2, 0.3], [1.0, 2.0, 3.0], [-4.0, 5.5, 6.25]),
    W.joint_state(7, NAMES, None, None, [1.0, 2.0, 3.0]),
    W.joint_state(0, [], None, None, None),
    {**W.joint_state(3, ["a", "bb", "ccc", "dddd"], [1.0], None, [2.0, 3.0]), "header": W.header(3, "odd")},
])
def test_read_joint_state_gives_what_was_encoded(msg):
    t, names, q, qd, e = W.read_joint_state(generic("joint_state", msg))
    assert t == msg["header"]["stamp"]["sec"] * 10**9 + msg["header"]["stamp"]["nanosec"]
    assert names == list(msg["name"])
    assert [list(q), list(qd), list(e)] == [list(msg.get(k, [])) for k in ("position", "velocity", "effort")]


@pytest.mark.parametrize("points", [
    [{"positions": [0.1, 0.2, 0.3], "velocities": [1.0, 2.0, 3.0], "accelerations": [-1.0, 0.0, 1.0]}],
    [],
    [{"positions": [0.1], "velocities": [], "accelerations": [], "effort": [9.0]},
     {"positions": [1.0, 2.0], "velocities": [3.0, 4.0], "accelerations": [5.0, 6.0]}],
])
def test_read_joint_trajectory_gives_what_was_encoded(points):
    msg = {"header": W.header(2_000_000_001, "frame"), "joint_names": NAMES, "points": points}
    t, names, got = W.read_joint_trajectory(generic("joint_reference", msg))
    assert (t, names) == (2_000_000_001, NAMES)
    assert [tuple(list(x) for x in p) for p in got] == [
        tuple(list(p.get(k, [])) for k in ("positions", "velocities", "accelerations", "effort")) for p in points]


def test_reading_a_truncated_or_foreign_buffer_raises_value_error():
    data = W.JointStateBytes(NAMES, 3, 3, 3)(5, [1.0] * 3, [2.0] * 3, [3.0] * 3)
    for cut in (0, 3, 10, 20, len(data) - 1):
        with pytest.raises(ValueError, match="JointState CDR"):
            W.read_joint_state(data[:cut])
    with pytest.raises(ValueError, match="little-endian"):
        W.read_joint_state(b"\x00\x00" + data[2:])  # big-endian CDR
    ref = W.JointReferenceBytes(NAMES)(5, [1.0] * 3, [2.0] * 3, [3.0] * 3)
    with pytest.raises(ValueError, match="JointTrajectory CDR"):
        W.read_joint_trajectory(ref[:-9])


def test_the_fixed_layout_readers_give_what_the_full_readers_give_on_the_expected_layout():
    rng = np.random.default_rng(3)
    state, command, reference = (W.joint_state_reader(NAMES, 3, 3, 3), W.joint_state_reader(NAMES, 0, 0, 3),
                                 W.joint_reference_reader(NAMES))
    for t in (0, 1, 999_999_999, 12_345_678_901):
        q, qd, e = rng.normal(size=(3, 3))
        data = W.JointStateBytes(NAMES, 3, 3, 3)(t, q, qd, e)
        assert state(data) == (t, W.read_joint_state(data)[2:]) == (t, (tuple(q), tuple(qd), tuple(e)))
        data = W.JointStateBytes(NAMES, 0, 0, 3)(t, e)
        assert command(data) == (t, (W.read_joint_state(data)[4],)) == (t, (tuple(e),))
        data = W.JointReferenceBytes(NAMES)(t, q, qd, e)
        assert reference(data) == (t, W.read_joint_trajectory(data)[2][0][:3])
    # the stamp and the doubles are free, a NaN included (the caller checks the values)
    nan = command(W.JointStateBytes(NAMES, 0, 0, 3)(5, [math.nan, 1.0, 2.0]))
    assert nan[0] == 5 and math.isnan(nan[1][0][0])
    assert (state.hits, command.hits, reference.hits) == (4, 5, 4)


@pytest.mark.parametrize("other", [
    W.JointStateBytes(["joint1", "joint2", "jointX"], 0, 0, 3)(5, [1.0, 2.0, 3.0]),  # other names, same size
    W.JointStateBytes(NAMES, 3, 0, 0)(5, [1.0, 2.0, 3.0]),  # the values in another field
    W.JointStateBytes(NAMES, 0, 0, 3, frame_id="x")(5, [1.0, 2.0, 3.0]),
    W.JointStateBytes(NAMES, 0, 0, 4)(5, [1.0, 2.0, 3.0, 4.0]),
    W.JointStateBytes(NAMES, 0, 0, 3)(5, [1.0, 2.0, 3.0])[:-1],
    b"\x00\x00" + W.JointStateBytes(NAMES, 0, 0, 3)(5, [1.0, 2.0, 3.0])[2:],  # big-endian CDR
    b"",
])
def test_a_fixed_layout_reader_leaves_every_other_layout_to_the_full_reader(other):
    command = W.joint_state_reader(NAMES, 0, 0, 3)
    assert command(other) is None and command.hits == 0


def test_a_reference_with_another_time_from_start_or_two_points_is_not_read_by_the_fast_path():
    reference = W.joint_reference_reader(NAMES)
    msg = {"header": W.header(5, ""), "joint_names": NAMES,
           "points": [{"positions": [1.0] * 3, "velocities": [2.0] * 3, "accelerations": [3.0] * 3,
                       "time_from_start": {"sec": 0, "nanosec": 1}}]}
    assert reference(generic("joint_reference", msg)) is None
    msg["points"] = [msg["points"][0]] * 2
    assert reference(generic("joint_reference", msg)) is None
    msg["points"] = [{**msg["points"][0], "time_from_start": {"sec": 0, "nanosec": 0}}]
    assert reference(generic("joint_reference", msg)) == (5, ((1.0,) * 3, (2.0,) * 3, (3.0,) * 3))


def test_stamp_of_reads_the_header_stamp_or_says_none():
    data = W.JointReferenceBytes(NAMES)(3_000_000_007, [1.0] * 3, [2.0] * 3, [3.0] * 3)
    assert W.stamp_of(data) == W.stamp_of(data[:12]) == 3_000_000_007
    assert W.stamp_of(data[:11]) is None and W.stamp_of(b"\x00\x00" + data[2:]) is None


@pytest.mark.parametrize("t_ns", [0, 1, 999_999_999, 1_000_000_000, 731_100_000, 2**31 * 1_000_000_000 - 1])
def test_read_clock_gives_what_clock_bytes_encoded_and_the_generic_encoder_agrees(t_ns):
    data = W.clock_bytes(t_ns)
    assert W.read_clock(data) == t_ns
    assert W.read_clock(bytes(W.encode("rosgraph_msgs/msg/Clock", {"clock": {
        "sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}}))) == t_ns


def test_read_clock_refuses_what_is_not_a_clock():
    data = W.clock_bytes(5)
    with pytest.raises(ValueError, match="Clock"):
        W.read_clock(data[:11])
    with pytest.raises(ValueError, match="little-endian"):
        W.read_clock(b"\x00\x00" + data[2:])
    with pytest.raises(ValueError, match="nanosec"):
        W.read_clock(data[:8] + (1_000_000_000).to_bytes(4, "little"))
    with pytest.raises(ValueError, match="sec=-1"):
        W.read_clock(data[:4] + (-1).to_bytes(4, "little", signed=True) + data[8:])


def test_transforms_layout_is_the_generic_encoders():
    pairs = [("base_link", "link1"), ("link1", "l2"), ("l2", "x")]
    poses = np.random.default_rng(4).normal(size=(3, 7)).tolist()
    for t in STAMPS:
        msg = {"transforms": [{"header": W.header(t, parent), "child_frame_id": child,
                               "transform": {"translation": pose[:3], "rotation": pose[3:]}}
                              for (parent, child), pose in zip(pairs, poses, strict=True)]}
        assert W.TransformsBytes(pairs)(t, poses) == W.encode("tf2_msgs/msg/TFMessage", msg, fast=False)
    assert W.TransformsBytes([])(5, []) == W.encode("tf2_msgs/msg/TFMessage", {"transforms": []}, fast=False)
