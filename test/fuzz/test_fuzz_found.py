"""What the fuzz tier found, one plain example each (the regression tests of the fixes)."""

from __future__ import annotations

import struct

import pytest
from test_fuzz_readers import RECORDED, bag_writer, recorder_callback, tf_tree  # noqa: F401 (fixtures)

from rpr_interfaces import topics as T
from rpr_interfaces import wire as W

NAMES = ["joint1", "joint2", "joint3"]


def _joint_state(sec: int, nsec: int) -> bytes:
    b = bytearray(W.JointStateBytes(NAMES, 3, 3, 3)(0, [0.1, 0.2, 0.3], [0, 0, 0], [0, 0, 0]))
    b[4:12] = struct.pack("<iI", sec, nsec)
    return bytes(b)


def test_generic_decode_of_a_truncated_buffer_raises_value_error_not_struct_error():
    """Found: wire.decode let mcap_ros2's struct.error (and IndexError, RuntimeError) escape."""
    for data in (b"\0\1\0\0", W.clock_bytes(5)[:-3], b""):
        with pytest.raises(ValueError, match="malformed"):
            W.decode("sensor_msgs/msg/JointState", data)


def test_generic_decode_of_an_absurd_sequence_length_raises_value_error():
    data = bytearray(W.JointStateBytes(NAMES, 3, 3, 3)(0, [0.1] * 3, [0] * 3, [0] * 3))
    data[20:24] = struct.pack("<I", 2**32 - 1)  # the name count (after the stamp and frame_id "")
    with pytest.raises(ValueError):
        W.decode("sensor_msgs/msg/JointState", bytes(data))


def test_tf_refuses_a_joint_state_stamp_that_overflows_the_tf_header(tf_tree):  # noqa: F811
    """Found: nanosec >= 10^9 at sec = 2^31 - 1 carried past int32 seconds, and struct.error escaped
    TfTree.encode_from_joint_state (the recorder catches ValueError only: it would have died)."""
    with pytest.raises(ValueError, match="outside"):
        tf_tree.encode_from_joint_state(_joint_state(2**31 - 1, 2**32 - 1))
    with pytest.raises(ValueError, match="outside"):
        tf_tree.encode_from_joint_state(_joint_state(-1, 0))
    t, _ = tf_tree.encode_from_joint_state(_joint_state(7, 5))
    assert t == 7_000_000_005


@pytest.mark.parametrize("data", [b"", b"\0\1\0\0\7", _joint_state(-5, 0), _joint_state(-(2**31), 2**32 - 1)],
                         ids=["empty", "5 bytes", "sec -5", "sec -2^31"])
def test_recorder_logs_a_buffer_without_a_usable_stamp_at_the_newest_stamp(tf_tree, bag_writer, data):  # noqa: F811
    """Found: the recorder's callback raised struct.error on a stamped topic's buffer shorter than a
    stamp, and the bag writer's on a negative stamp (MCAP log times are unsigned); either ended the
    recorder. Now such a buffer is recorded at the newest stamp seen, like an unstamped message."""
    node, written, callback = recorder_callback(tf_tree, bag_writer, T.JOINT_STATES)
    node.last_stamp = 42
    callback(data)
    assert [(w[1], w[2]) for w in written if w[0] == T.JOINT_STATES] == [(data, 42)]
    assert node.counts[T.JOINT_STATES] == 1 and node.last_stamp == 42
    assert RECORDED  # the topics the bag_writer fixture added
