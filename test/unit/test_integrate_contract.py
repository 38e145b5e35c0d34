"""The integrator's acceleration and its divergence report, pinned.

q̈ = B(q)⁻¹ (τ + τ_stop − J(q)ᵀ h_e − C(q, q̇) q̇ − g(q)) (eq 2.4 with the end stops), written out here from
B (CRBA), C and g, and the end stop τ_stop = −k (q − q_max) − c q̇ (pushing back only) with k and c read
from the robot file; J by central differences of the end-effector pose (position, and the rotation vector
for the angular rows).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml
from robotkit import ROBOTS

from rpr_sim.model import load_robot
from rpr_sim.world.integrate import DivergenceError, Integrator


@pytest.fixture(scope="module")
def rpr():
    return load_robot("rpr")


def numeric_jacobian(model, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """6 x n: [linear; angular] velocity of the end effector per unit q̇_i, base axes."""
    cols = []
    for i in range(q.size):
        dq = np.zeros_like(q)
        dq[i] = h
        Tp, Tm = model.fk(q + dq), model.fk(q - dq)
        lin = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        ang = pin.log3(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)
        cols.append(np.concatenate([lin, ang]))
    return np.array(cols).T


def test_acceleration_beyond_the_stop_with_a_wrench_is_eq_2_4(rpr):
    joints = yaml.safe_load((ROBOTS / "rpr.yaml").read_text())["joints"]
    k, c = float(joints["stop_stiffness"][1]), float(joints["stop_damping"][1])
    q = np.array([0.4, rpr.upper[1] + 0.002, -0.3])   # 2 mm into the upper stop
    qd = np.array([0.3, 0.05, -0.6])                    # still moving into it
    tau = np.array([2.0, 40.0, -0.3])
    h_e = np.array([3.0, -2.0, 5.0, 0.2, -0.1, 0.3])    # what the end effector exerts
    stop = np.array([0.0, min(-k * 0.002 - c * 0.05, 0.0), 0.0])
    rhs = tau + stop - numeric_jacobian(rpr, q).T @ h_e - rpr.coriolis_matrix(q, qd) @ qd - rpr.gravity(q)
    expected = np.linalg.solve(rpr.mass_matrix(q), rhs)
    integ = Integrator(rpr, 1e-3)
    np.testing.assert_allclose(integ.acceleration(q, qd, tau, h_e), expected, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(integ._acc(q, qd, tau, h_e), expected, rtol=1e-6, atol=1e-6)  # the fused form
    assert abs(stop[1]) > 100.0  # the stop is a large part of it


def test_divergence_reports_the_step_and_the_state_to_six_digits(rpr):
    err = DivergenceError("boom", step=3, q=np.array([1.23456789, 0.0, -2.0]), qd=np.array([0.1, 7.65432187, 0.0]))
    assert str(err).startswith("boom at physics step 3: q = [")
    assert "1.234568" in str(err) and "1.2345679" not in str(err)
    assert "7.654322" in str(err) and "7.6543219" not in str(err)
    integ = Integrator(rpr, 1e-3)
    with pytest.raises(DivergenceError, match=r"^the state became non-finite at physics step 1: ") as info:
        integ.step(np.zeros(3), np.zeros(3), np.array([np.nan, 0.0, 0.0]))
    assert info.value.step == 1
    with pytest.raises(DivergenceError, match=r"^a joint velocity exceeded 1000 at physics step 2: "):
        integ.step(np.zeros(3), np.zeros(3), np.array([0.0, 0.0, 1e6]))


# --- the fused acceleration: acceleration's operations inlined, so the same bits ----------------------

def stroke_states(model, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """Inside every stroke, and each joint in turn 2 mm past each of its limits, moving both ways."""
    lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
    mid = 0.5 * (lo + hi)
    out = []
    for _ in range(3):
        qd = rng.uniform(-0.8, 0.8, model.nq)
        out.append((mid + rng.uniform(-0.2, 0.2, model.nq) * (hi - lo), qd))
        for j in range(model.nq):
            for edge, past in ((lo[j], -0.002), (hi[j], 0.002)):
                q = mid.copy()
                q[j] = edge + past
                out.append((q, qd.copy()))
                out.append((q, -qd))
    return out


def fused_matches(model, wrench: np.ndarray | None) -> int:
    """Checks _acc against acceleration bit for bit over stroke_states; returns how many states."""
    integ = Integrator(model, 1e-3)
    rng = np.random.default_rng(7)
    states = stroke_states(model, rng)
    for q, qd in states:
        tau = rng.uniform(-5.0, 5.0, model.nq)
        np.testing.assert_array_equal(integ._acc(q, qd, tau, wrench), integ.acceleration(q, qd, tau, wrench),
                                      err_msg=f"q = {q}, qd = {qd}")
    return len(states)


@pytest.mark.parametrize("wrench", [None, np.array([3.0, -2.0, 5.0, 0.2, -0.1, 0.3])], ids=["free", "wrench"])
def test_the_fused_acceleration_is_acceleration_bit_for_bit_at_and_beyond_the_stops(rpr, wrench):
    assert rpr._has_stops
    assert fused_matches(rpr, wrench) == 3 * (1 + 4 * rpr.nq)
    # and the stops do push: past a limit the acceleration differs from the free one
    integ = Integrator(rpr, 1e-3)
    q = np.array([0.4, rpr.upper[1] + 0.002, -0.3])
    free = rpr.forward_dynamics(q, np.zeros(3), np.zeros(3), wrench)
    assert integ._acc(q, np.zeros(3), np.zeros(3), wrench)[1] < free[1] - 10.0


def test_the_fused_acceleration_subtracts_the_friction():
    m = load_robot("rpr")
    m.viscous_friction = np.array([0.5, 4.0, 0.2])
    m.coulomb_friction = np.array([0.3, 2.0, 0.1])
    m._has_friction = True
    fused_matches(m, None)
    integ = Integrator(m, 1e-3)
    q, qd = 0.5 * (np.asarray(m.lower) + np.asarray(m.upper)), np.array([0.3, -0.2, 0.6])  # inside every stroke
    np.testing.assert_array_equal(integ._acc(q, qd, np.zeros(3), None),
                                  m.forward_dynamics(q, qd, np.zeros(3), None))
    assert not np.allclose(integ._acc(q, qd, np.zeros(3), None), load_robot("rpr").forward_dynamics(q, qd, np.zeros(3)))


def test_the_fused_acceleration_of_a_one_joint_arm_with_stops_checks_every_state():
    m = load_robot("pendulum")
    m.stop_stiffness, m.stop_damping = np.array([1e3]), np.array([5.0])
    m._has_stops = True
    assert fused_matches(m, None) == 3 * 5
    integ = Integrator(m, 1e-3)
    q = np.array([m.upper[0] + 0.002])
    assert integ._acc(q, np.zeros(1), np.zeros(1), None)[0] < m.forward_dynamics(q, np.zeros(1), np.zeros(1))[0] - 0.5
