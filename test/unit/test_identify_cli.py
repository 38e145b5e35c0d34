"""rpr-identify's command line: --help, and each kind of bad input gives one line on stderr and exit 2
(a path that is no bag, a bag without /joint_states, joint states without efforts, a record too short, a
rank-deficient excitation, bad arguments). The bags are written here from the model's own torques."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpr_interfaces import wire as W
from rpr_interfaces.bag import BagWriter
from rpr_sim.model import load_robot
from rpr_sim.tools import identify
from rpr_sim.world.trajectories import FourierSeries, reference_from_config

JS = "sensor_msgs/msg/JointState"
NAMES = ["joint1", "joint2", "joint3"]


def write_states(path, q, qd, effort, *, topic="/joint_states", period_ns=1_000_000):
    with BagWriter(path) as bag:
        bag.add_topic(topic, JS)
        for k in range(len(q)):
            t = k * period_ns
            bag.write_message(topic, W.joint_state(t, NAMES, q[k], qd[k], effort[k]), t)
    return path


def model_record(ref, steps, T=0.001):
    """q, q̇ of a reference and the torques inverse dynamics gives (a stand-in for a tracked run)."""
    m = load_robot("rpr")
    rows = [ref.sample(k * T) for k in range(steps)]
    q = np.array([r[0] for r in rows])
    qd = np.array([r[1] for r in rows])
    tau = np.array([m.inverse_dynamics(r[0], r[1], r[2]) for r in rows])
    return q.tolist(), qd.tolist(), tau.tolist()


def run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        identify.main(argv)
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def assert_one_line_exit_2(argv, capsys, match):
    code, _, err = run(argv, capsys)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rpr-identify"), err
    assert match in lines[0], lines[0]


@pytest.mark.parametrize("sub", [[], ["validate"], ["design"]])
def test_help(sub, capsys):
    code, out, _ = run([*sub, "--help"], capsys)
    assert code == 0 and "usage: rpr-identify" in out and "exit codes" in out


def test_not_a_bag(tmp_path, capsys):
    assert_one_line_exit_2([str(tmp_path / "nothing"), "--robot", "rpr", "--out", str(tmp_path / "r.yaml")],
                           capsys, "is not a bag")


def test_a_bag_without_joint_states(tmp_path, capsys):
    bag = write_states(tmp_path / "bag", [[0, 0, 0]] * 3, [[0, 0, 0]] * 3, [[0, 0, 0]] * 3, topic="/other")
    assert_one_line_exit_2([str(bag), "--robot", "rpr", "--out", str(tmp_path / "r.yaml")], capsys,
                           "has no /joint_states")


def test_joint_states_without_efforts(tmp_path, capsys):
    bag = write_states(tmp_path / "bag", [[0, 0, 0]] * 5, [[0, 0, 0]] * 5, [[]] * 5)
    assert_one_line_exit_2([str(bag), "--robot", "rpr", "--out", str(tmp_path / "r.yaml")], capsys,
                           "has no effort")
    assert_one_line_exit_2(["validate", "rpr", str(bag)], capsys, "has no effort")


def test_too_short(tmp_path, capsys):
    ref = FourierSeries([0, 0, 0], 0.5, [[0.5], [0.1], [0.5]], [[0.2], [0.05], [0.3]])
    bag = write_states(tmp_path / "bag", *model_record(ref, 4))
    assert_one_line_exit_2([str(bag), "--robot", "rpr", "--out", str(tmp_path / "r.yaml"), "--skip", "0"],
                           capsys, "too short")
    bag2 = write_states(tmp_path / "bag2", *model_record(ref, 300))
    assert_one_line_exit_2([str(bag2), "--robot", "rpr", "--out", str(tmp_path / "r.yaml")], capsys,
                           "too short")  # 0.3 s, all of it within the 0.5 s skipped at the start


def test_a_rank_deficient_excitation(tmp_path, capsys):
    """Only joint 1 moves: nothing tells joint 3's inertia or friction."""
    ref = FourierSeries([0, 0, 0.4], 0.5, [[0.8, 0.3], [0, 0], [0, 0]], [[0.2, -0.4], [0, 0], [0, 0]])
    bag = write_states(tmp_path / "bag", *model_record(ref, 2500))
    assert_one_line_exit_2([str(bag), "--robot", "rpr", "--out", str(tmp_path / "r.yaml")], capsys,
                           "rank-deficient excitation")
    assert not (tmp_path / "r.yaml").exists()


def test_a_record_of_another_arm(tmp_path, capsys):
    ref = FourierSeries([0, 0, 0], 0.5, [[0.5], [0.1], [0.5]], [[0.2], [0.05], [0.3]])
    bag = write_states(tmp_path / "bag", *model_record(ref, 50))
    assert_one_line_exit_2([str(bag), "--robot", "pendulum", "--out", str(tmp_path / "r.yaml")], capsys,
                           "needs a DH arm")


@pytest.mark.parametrize("args, match", [
    (["--cutoff", "-1"], "--cutoff"), (["--stride", "0"], "--stride"), (["--skip", "-2"], "--skip"),
    (["--robot", "no_such_robot"], "no robot named"),
])
def test_bad_arguments(args, match, tmp_path, capsys):
    ref = FourierSeries([0, 0, 0], 0.5, [[0.5], [0.1], [0.5]], [[0.2], [0.05], [0.3]])
    bag = write_states(tmp_path / "bag", *model_record(ref, 50))
    argv = [str(bag), "--robot", "rpr", "--out", str(tmp_path / "r.yaml")]
    if "--robot" in args:
        argv = argv[:1] + argv[3:]
    assert_one_line_exit_2([*argv, *args], capsys, match)


@pytest.mark.parametrize("args, match", [(["--cutoff", "-3"], "--cutoff"), (["--stride", "0"], "--stride")])
def test_validate_bad_arguments(args, match, tmp_path, capsys):
    ref = FourierSeries([0, 0, 0], 0.5, [[0.5], [0.1], [0.5]], [[0.2], [0.05], [0.3]])
    bag = write_states(tmp_path / "bag", *model_record(ref, 50))
    assert_one_line_exit_2(["validate", "rpr", str(bag), *args], capsys, match)


@pytest.mark.parametrize("args, match", [
    (["--harmonics", "0"], "--harmonics"), (["--margin", "1.5"], "--margin"),
    (["--max-acceleration", "1", "2"], "--max-acceleration"), (["--robot", "pendulum"], "needs a DH arm"),
])
def test_design_bad_arguments(args, match, tmp_path, capsys):
    assert_one_line_exit_2(["design", "--out", str(tmp_path / "s.yaml"), *args], capsys, match)


def test_fourier_series_config_names_the_bad_key():
    from rpr_sim.model.config import ConfigError, Section

    good = {"type": "fourier_series", "offset": [0, 0, 0], "base_frequency_hz": 0.2,
            "a": [[0.1, 0.2], [0.0, 0.1], [0.3, 0.0]], "b": [[0.0, 0.1], [0.1, 0.0], [0.0, 0.2]]}
    ref = reference_from_config(Section(dict(good), file="x"), "joint", 3)
    assert ref.harmonics == 2 and ref.period == 5.0
    for key, value in (("b", [[0.0], [0.1], [0.0]]), ("base_frequency_hz", 0), ("a", [[0.1, 0.2], [0.1], [0.3, 0.0]]),
                       ("offset", [0, 0])):
        with pytest.raises(ConfigError) as info:
            reference_from_config(Section({**good, key: value}, file="x", path="reference"), "joint", 3)
        assert info.value.key == f"reference.{key}", str(info.value)


def test_fourier_series_derivatives_are_analytic():
    ref = FourierSeries([0.1, 0, -0.2], 0.3, [[0.5, -0.2, 0.1], [0.05, 0.0, 0.02], [0.3, 0.1, -0.1]],
                        [[0.1, 0.2, 0.0], [0.0, 0.03, 0.0], [-0.2, 0.0, 0.1]])
    h = 1e-6
    for t in (0.0, 0.7, 2.9):
        _, v, a = ref.sample(t)
        p1, v1, _ = ref.sample(t + h)
        p0, v0, _ = ref.sample(t - h)
        np.testing.assert_allclose((p1 - p0) / (2 * h), v, atol=1e-8)
        np.testing.assert_allclose((v1 - v0) / (2 * h), a, atol=1e-7)
    np.testing.assert_allclose(ref.sample(1 / 0.3)[0], ref.sample(0.0)[0], atol=1e-12)  # periodic
    w = 2 * math.pi * 0.3
    assert ref.sample(0.0)[0][0] == pytest.approx(0.1 - (0.1 / w + 0.2 / (2 * w)))
