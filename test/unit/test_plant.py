"""The plant core: the safe hold, saturation and the contact-wrench checks (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest

from rpr_sim.model import load_robot
from rpr_sim.world.plant import CommandError, Plant


@pytest.mark.parametrize("period", [0.001, 0.005, 0.02])
def test_safe_hold_is_stable_at_any_control_period(period: float) -> None:
    """D T / B_ii < 2 is needed in discrete time; the plant lowers a too-large D and says so."""
    m = load_robot("rpr")
    q0 = np.array([0.3, 0.05, 0.2])
    p = Plant(m, q0, np.array([0.5, 0.1, 2.0]), dt=period, safe_damping=np.full(3, 5.0))
    B = np.diag(m.mass_matrix(q0))
    assert np.all(p.safe_damping * period / B <= 1.0 + 1e-12)
    if period >= 0.005:
        assert any("joint3" in n for n in p.notes)
    for _ in range(round(2.0 / period)):
        p.apply(p.safe_torque())
    assert np.all(np.isfinite(p.q))
    assert np.abs(p.qd).max() < 0.05, p.qd  # damped out, not oscillating
    assert np.abs(p.q - q0).max() < 0.5


def test_plant_saturates_and_counts() -> None:
    m = load_robot("rpr")
    p = Plant(m, np.zeros(3), np.zeros(3), dt=0.001)
    p.apply(np.array([1e3, 0.0, -1e3]))
    np.testing.assert_array_equal(p.effort, [m.effort_limit[0], 0.0, -m.effort_limit[2]])
    assert p.counters.saturation_events == [1, 0, 1]


def test_contact_wrench_checks() -> None:
    p = Plant(load_robot("rpr"), np.zeros(3), np.zeros(3), dt=0.001, max_contact_force=100.0)
    with pytest.raises(CommandError):
        p.check_contact(np.array([np.nan, 0, 0, 0, 0, 0]))
    with pytest.raises(CommandError):
        p.check_contact(np.array([0, 0, 0, 0, 0, -np.inf]))
    with pytest.raises(CommandError):
        p.check_contact(np.zeros(3))
    assert p.counters.rejected_wrenches == {"non_finite": 2, "wrong_size": 1}
    w = p.check_contact(np.array([300.0, 400.0, 0, 0, 0, 0]))
    assert np.linalg.norm(w[:3]) == pytest.approx(100.0)
    assert p.counters.clamped_wrenches == 1
    w = p.check_contact(np.array([1e308, 1e308, 0, 0, 0, 1e308]))  # finite, though the sum overflows
    assert np.linalg.norm(w[:3]) == pytest.approx(100.0) and w[0] == w[1] and w[5] == pytest.approx(100 / 2**0.5)
    assert p.counters.clamped_wrenches == 2 and sum(p.counters.rejected_wrenches.values()) == 3
    small = np.array([3.0, -4.0, 0.0, 0.1, 0.2, 0.3])
    assert p.check_contact(small) is small  # within the bound: as given, no copy
    with pytest.raises(CommandError, match="joint names"):
        p.check_command(np.zeros(3), ["a", "b", "c"])


def test_quaternion_from_matrix_agrees_with_pinocchio_on_every_branch():
    import pinocchio as pin

    from rpr_sim.model.rotations import quaternion_from_matrix

    rng = np.random.default_rng(3)
    rotations = [pin.exp3(rng.normal(size=3) * 2.0) for _ in range(200)]
    rotations += [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    for R in rotations:
        q = quaternion_from_matrix(R)
        ref = pin.Quaternion(R).coeffs()  # x, y, z, w
        ref = ref if ref[3] >= 0 else -ref
        assert q[3] >= 0
        np.testing.assert_allclose(q, ref, atol=1e-12)


def test_quaternions_from_matrices_give_the_bits_of_one_by_one():
    """The stacked form (core_loop's bag, a block at a time) is quaternion_from_matrix per row, bit for bit,
    on every branch of Shepperd's method."""
    import pinocchio as pin

    from rpr_sim.model.rotations import quaternion_from_matrix, quaternions_from_matrices

    rng = np.random.default_rng(5)
    rotations = [pin.exp3(rng.normal(size=3) * 2.0) for _ in range(300)]
    rotations += [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    stacked = quaternions_from_matrices(np.array(rotations))
    one_by_one = np.array([quaternion_from_matrix(R) for R in rotations])
    assert stacked.tobytes() == one_by_one.tobytes()
    branches = {int(np.trace(R) > 0) * 4 + int(np.argmax(np.diag(R))) for R in rotations}
    assert len(branches) >= 4  # the trace branch and each diagonal branch were exercised
    assert quaternions_from_matrices(np.zeros((0, 3, 3))).shape == (0, 4)


def test_ee_floats_are_the_outputs_properties_bit_for_bit():
    """What the plant node publishes (one kinematics pass, Python floats) is what core_loop records."""
    from rpr_sim.world.plant import PlantOutputs

    m = load_robot("rpr")
    rng = np.random.default_rng(11)
    for _ in range(200):
        q = rng.uniform(m.lower, m.upper)
        qd = rng.normal(size=3)
        position, quaternion, twist = PlantOutputs(m, 0, 0, q, qd, np.zeros(3), np.zeros(6)).ee_floats()
        o = PlantOutputs(m, 0, 0, q, qd, np.zeros(3), np.zeros(6))
        assert np.array(position).tobytes() == o.ee_position.tobytes()
        assert np.array(quaternion).tobytes() == o.ee_quaternion.tobytes()
        assert np.array(twist).tobytes() == o.ee_twist.tobytes()


@pytest.mark.parametrize("n", [1, 3, 5])
def test_within_limits_is_the_elementwise_check_including_nan(n):
    from rpr_sim.model import within_limits

    rng = np.random.default_rng(n)
    limit = rng.uniform(0.5, 2.0, size=n)
    for _ in range(300):
        x = rng.uniform(-2.5, 2.5, size=n)
        if rng.random() < 0.1:
            x[rng.integers(n)] = rng.choice([np.nan, np.inf, -np.inf])
        assert within_limits(x.tolist(), limit.tolist()) == bool(np.all(np.abs(x) <= limit))
    assert within_limits(limit.tolist(), limit.tolist()) and within_limits((-limit).tolist(), limit.tolist())
