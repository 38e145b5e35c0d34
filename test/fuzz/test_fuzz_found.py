"""What the fuzz tier found, one plain example each (the regression tests of the fixes)."""

from __future__ import annotations

import re
import struct
from pathlib import Path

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


# --- config files (rpr_sim.model.config, rpr_sim.tools.scenario, rpr_sim.model.robot) ----------------
def _scenario_with(tmp_path, base: str, edit) -> Path:
    import yaml

    from rpr_sim.model.config import config_dir

    tree = yaml.safe_load((config_dir() / "scenarios" / f"{base}.yaml").read_text())
    edit(tree)
    path = tmp_path / f"{base}_edit.yaml"
    path.write_text(yaml.safe_dump(tree, sort_keys=False))
    return path


@pytest.mark.parametrize(("expression", "words"), [
    ("1/0", "cannot be evaluated"), ("10**400", "cannot be evaluated"), ("(-8)**0.5", "not a real number"),
    ("1\0", "not an arithmetic expression"),
])
def test_a_number_expression_that_cannot_be_evaluated_is_a_value_error(expression, words):
    """Found: evaluate() let ZeroDivisionError and OverflowError escape, and returned a complex number
    for (-8)**0.5 (then TypeError in the range checks); the loaders turn ValueError into ConfigError."""
    from rpr_sim.model.config import evaluate

    with pytest.raises(ValueError, match=re.escape(words)):
        evaluate(expression)
    assert evaluate("-pi/2 + 3/20") == pytest.approx(-1.5707963267948966 + 0.15)


@pytest.mark.parametrize(("edit", "key"), [
    (lambda t: t.__setitem__("duration", 1e13), "duration"),
    (lambda t: t["controller"].__setitem__("params", 5), "controller.params"),
    (lambda t: t["controller"].__setitem__("scheme", "task_space"), "controller"),
    (lambda t: t["controller"].__setitem__("scheme", "base"), "controller"),
    (lambda t: t.setdefault("metrics", {}).__setitem__("options", [1]), "metrics.options"),
    (lambda t: t.__setitem__("initial", {"position": [0.5, 0.0, 0.3], "q_hint": [1e308] * 3}), "initial.position"),
    (lambda t: t["initial"].__setitem__("q", "1/0"), "initial.q"),
], ids=["duration_1e13", "params_not_a_mapping", "scheme_task_space", "scheme_base", "options_a_list",
        "q_hint_1e308", "q_1_over_0"])
def test_a_bad_scenario_value_is_a_config_error_naming_the_key(tmp_path, edit, key):
    """Found: a duration of 1e13 s made the reference check allocate 1e15 samples (MemoryError) or run
    for hours; params or options that are no mapping raised TypeError; a scheme name of a module without
    a law (base, task_space, nodes) AttributeError; an IK hint of 1e308 spun for ever (2π shifts lost in
    the rounding); 1/0 ZeroDivisionError. Each is now one ConfigError naming the file and the key."""
    from rpr_sim.model.config import ConfigError
    from rpr_sim.tools.scenario import load_scenario

    path = _scenario_with(tmp_path, "compliance", edit)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert str(err.value).startswith(f"{path}: key '{key}"), str(err.value)
    assert "\n" not in str(err.value)


def test_a_pendulum_whose_joint_names_are_no_list_is_a_config_error(tmp_path):
    """Found: joints.names: 5 in a pendulum robot file raised TypeError (not iterable)."""
    from rpr_sim.model import load_robot
    from rpr_sim.model.config import ConfigError, config_dir

    path = tmp_path / "pendulum_edit.yaml"
    path.write_text((config_dir() / "robots" / "pendulum.yaml").read_text().replace("names: [joint1]", "names: 5"))
    with pytest.raises(ConfigError, match=r"key 'joints.names': expected a list of joint names"):
        load_robot(path)


def test_absurd_sequence_lengths_leave_the_readers_struct_cache_as_it_was():
    """Found reviewing the readers target's allocation bound: each distinct position count read from the
    wire (2^32 - 1, 2^32 - 2, ...) added a struct.Struct to wire._doubles_at before the unpack failed, so
    garbage grew the cache without bound. The count is now checked against the buffer first."""
    good = W.JointStateBytes(NAMES, 3, 3, 3)(0, [0.1] * 3, [0.0] * 3, [0.0] * 3)
    offset = W._position_count_at(good)
    W.read_joint_state(good), W.joint_positions(good)
    before = len(W._doubles_at)
    for k in range(200):
        data = bytearray(good)
        data[offset:offset + 4] = struct.pack("<I", 2**32 - 1 - k)
        for reader in (W.read_joint_state, W.joint_positions, W.JointStateReader()):
            with pytest.raises(ValueError):
                reader(bytes(data))
    assert len(W._doubles_at) == before


def test_a_config_error_quoting_a_line_break_stays_one_line(tmp_path):
    """Found by the config target's long profile: type: '\\n' in a robot file gave the two-line error
    "... expected one of dh, pendulum, got '" + "\\n" + "'" (a value quoted as it is); a key with a line
    break did the same. ConfigError now writes line breaks as \\n."""
    from rpr_sim.model import load_robot
    from rpr_sim.model.config import ConfigError, config_dir

    path = tmp_path / "pendulum_edit.yaml"
    path.write_text((config_dir() / "robots" / "pendulum.yaml").read_text().replace("type: pendulum",
                                                                                     "type: \"\\n\\n\""))
    with pytest.raises(ConfigError) as err:
        load_robot(path)
    assert "\n" not in str(err.value) and str(err.value).startswith(f"{path}: key 'type': "), str(err.value)
    assert "\n" not in str(ConfigError("unknown key", file="f.yaml", key="a\nb"))


def test_the_joint_state_readers_fast_path_refuses_what_the_full_path_refuses():
    """Found by the readers target's long profile: once JointStateReader had learned a layout, a buffer
    with the same bytes after the stamp but a big-endian encapsulation (byte 1 = 0) was read by the fast
    path as little-endian, where joint_positions refuses it."""
    good = W.JointStateBytes(NAMES, 3, 3, 3)(0, [0.1] * 3, [0.0] * 3, [0.0] * 3)
    reader = W.JointStateReader()
    assert reader(good) == W.joint_positions(good)
    big_endian = good[:1] + b"\0" + good[2:]
    with pytest.raises(ValueError, match="little-endian"):
        W.joint_positions(big_endian)
    with pytest.raises(ValueError, match="little-endian"):
        reader(big_endian)


def test_an_admittance_too_fast_for_the_period_is_refused_not_sub_stepped_for_ever():
    """Found by the laws target in make test: M_t = 1e-9 kg against K_Dt = 1e6 N s/m asks semi-implicit
    Euler for ~5e12 sub-steps of a 1 ms period; the step is refused (the node's FloatingPointError path)."""
    import numpy as np

    from rpr_controllers.admittance import MAX_SUBSTEPS, Admittance
    from rpr_controllers.base import References, State
    from rpr_sim.model import load_robot

    law = Admittance(load_robot("rpr"), {"Mt": 1e-9, "KDt": 1e6, "KPt": 1e6})
    q = np.array([0.2, 0.1, 0.3])
    ref = References(cartesian=(np.array([0.4, 0.0, 0.6]), np.zeros(3), np.zeros(3)))
    law.compute(0.0, State(q, np.zeros(3)), ref, np.zeros(6))  # the first step only evaluates
    with pytest.raises(FloatingPointError, match=rf"sub-steps of 0.001 s \(at most {MAX_SUBSTEPS}\)"):
        law.compute(0.001, State(q, np.zeros(3)), ref, np.zeros(6))
    slow = Admittance(load_robot("rpr"), {"Mt": 1.0, "KDt": 60.0, "KPt": 500.0})   # the defaults: 1 sub-step
    slow.compute(0.0, State(q, np.zeros(3)), ref, np.zeros(6))
    assert np.all(np.isfinite(slow.compute(0.001, State(q, np.zeros(3)), ref, np.zeros(6))))
