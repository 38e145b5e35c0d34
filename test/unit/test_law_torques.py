"""The joint-space laws' torque formulas, pinned at states away from equilibrium.

A closed loop that regulates to a set point only sees a law at q = q_d, q̇ = 0, where many wrong laws
agree (g(q_d) = g(q) there). These tests evaluate one compute() at a state with a position error, a
velocity and a reference velocity and acceleration, and compare the torque with the equation of the
law written out in the test from the model's B(q) (CRBA), C(q, q̇) (Pinocchio's Coriolis matrix),
g(q) and the friction F_v q̇ + F_s tanh(q̇/v_s) with F_v, F_s and v_s read from the robot file. Every
branch and option is covered: the velocity feedback (q̇ or the error rate), gravity compensation, the
integral with its clamp and its freeze, and each mismatch scale.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from robotkit import write_robot

from rpr_controllers.base import References, State
from rpr_controllers.joint_inverse_dynamics import JointInverseDynamics
from rpr_controllers.joint_pd_gravity import JointPDGravity
from rpr_sim.model import RobotModel, load_robot

Q = np.array([0.4, 0.08, -0.7])
QD = np.array([0.9, -0.3, 1.7])
Q_D = np.array([0.1, 0.15, 0.2])
QD_D = np.array([-0.5, 0.2, 0.6])
QDD_D = np.array([2.0, -1.5, 3.0])
KP = np.array([80.0, 300.0, 40.0])
KD = np.array([9.0, 25.0, 4.0])

FRICTION = {"viscous_friction": [0.3, 4.0, 0.1], "coulomb_friction": [0.8, 3.0, 0.25],
            "coulomb_smoothing": 0.5}


@pytest.fixture(scope="module")
def rpr() -> RobotModel:
    return load_robot("rpr")


@pytest.fixture(scope="module")
def rubbing(tmp_path_factory) -> tuple[RobotModel, dict]:
    """The arm with joint friction (rpr.yaml has none), and the friction numbers as written in its file."""
    path = write_robot(Path(tmp_path_factory.mktemp("robots")), "rpr_friction", **FRICTION)
    joints = yaml.safe_load(path.read_text())["joints"]
    return load_robot(path), joints


def friction_from_file(joints: dict, qd: np.ndarray) -> np.ndarray:
    """F_v q̇ + F_s tanh(q̇ / v_s), with the numbers of the robot file."""
    fv, fs = np.array(joints["viscous_friction"]), np.array(joints["coulomb_friction"])
    return fv * qd + fs * np.tanh(qd / joints["coulomb_smoothing"])


def refs() -> References:
    return References(joint=(Q_D, QD_D, QDD_D))


# --- PD + gravity (eq 3.1) --------------------------------------------------------------------------

@pytest.mark.parametrize("feedback", ["q_dot", "error_rate"])
@pytest.mark.parametrize("gravity", [True, False])
def test_pd_gravity_torque_at_a_moving_state(rpr, feedback, gravity):
    """τ = g(q) + K_P (q_d − q) − K_D q̇ (set-point form) or + K_D (q̇_d − q̇) (tracking form); g at the
    measured q, not at q_d."""
    law = JointPDGravity(rpr, {"KP": KP.tolist(), "KD": KD.tolist(), "velocity_feedback": feedback,
                               "gravity_compensation": gravity})
    tau = law.compute(0.0, State(Q, QD), refs(), None)
    damping = -KD * QD if feedback == "q_dot" else KD * (QD_D - QD)
    expected = KP * (Q_D - Q) + damping + (rpr.gravity(Q) if gravity else 0.0)
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-12)
    assert np.abs(rpr.gravity(Q) - rpr.gravity(Q_D)).max() > 1.0  # g(q_d) would be told apart
    np.testing.assert_array_equal(law.error, Q_D - Q)


def test_pd_gravity_integral_accumulates_the_error_times_the_elapsed_time(rpr):
    """K_I ∫q̃ dt by rectangles: nothing at the first call, then q̃_k (t_k − t_{k−1}) per call."""
    KI = np.array([5.0, 20.0, 2.0])
    law = JointPDGravity(rpr, {"KP": KP.tolist(), "KD": KD.tolist(), "KI": KI.tolist(), "integral": True,
                               "integral_limit": 1.0})
    base = KP * (Q_D - Q) - KD * QD + rpr.gravity(Q)
    np.testing.assert_allclose(law.compute(1.0, State(Q, QD), refs(), None), base, rtol=1e-12)
    tau = law.compute(1.02, State(Q, QD), refs(), None)
    np.testing.assert_allclose(law.integral, 0.02 * (Q_D - Q), rtol=1e-9)
    np.testing.assert_allclose(tau, base + KI * 0.02 * (Q_D - Q), rtol=1e-9)
    q2 = Q + np.array([0.05, -0.01, 0.1])
    law.compute(1.05, State(q2, QD), refs(), None)
    np.testing.assert_allclose(law.integral, 0.02 * (Q_D - Q) + 0.03 * (Q_D - q2), rtol=1e-9)
    labels, values = law.diagnostics()
    assert labels[3:] == [f"integral_{n}" for n in rpr.joint_names]
    np.testing.assert_allclose(values, np.concatenate([Q_D - q2, law.integral]))


def test_pd_gravity_integral_is_clamped_to_its_share_of_the_effort_limit_and_frozen_when_saturated(rpr):
    """Anti-windup: |K_I ∫q̃| <= integral_limit · effort limit on each joint, i.e. |∫q̃| <= that / K_I (K_I
    below and above 1); K_I = 0 keeps ∫q̃ at 0; a joint whose command saturated does not integrate."""
    KI = np.array([5.0, 0.0, 0.5])
    law = JointPDGravity(rpr, {"KP": 0.0, "KD": 0.0, "KI": KI.tolist(), "integral": True,
                               "gravity_compensation": False, "integral_limit": 0.25})
    labels, values = law.diagnostics()  # before the first step: zero errors, zero integrals
    assert len(labels) == 6
    np.testing.assert_array_equal(values, 0.0)
    for k in range(200):  # 200 s of a constant error: far beyond the clamp
        tau = law.compute(float(k), State(Q, QD), refs(), None)
    cap = 0.25 * rpr.effort_limit
    sign = np.sign(Q_D - Q)
    np.testing.assert_allclose(tau, [sign[0] * cap[0], 0.0, sign[2] * cap[2]], rtol=1e-12)
    np.testing.assert_allclose(law.integral, [sign[0] * cap[0] / 5.0, 0.0, sign[2] * cap[2] / 0.5], rtol=1e-12)
    # freeze: joint 1 saturated, joints 2 and 3 integrate on (back from the clamp on joint 3)
    law.reset()
    law.compute(0.0, State(Q, QD), refs(), None)
    law.compute(0.1, State(Q, QD), refs(), None)
    before = law.integral.copy()
    law.saturated = np.array([True, False, False])
    law.compute(0.3, State(Q, QD), refs(), None)
    assert law.integral[0] == before[0]
    assert law.integral[2] == pytest.approx(before[2] + 0.2 * (Q_D[2] - Q[2]), rel=1e-12)


# --- inverse dynamics (eq 3.2) with the mismatch scales ----------------------------------------------

def outer_loop() -> np.ndarray:
    """v = q̈_d + K_D (q̇_d − q̇) + K_P (q_d − q), the bracket of eq 3.2."""
    return QDD_D + KD * (QD_D - QD) + KP * (Q_D - Q)


def test_inverse_dynamics_torque_is_b_v_plus_c_qdot_plus_g_plus_friction(rubbing):
    model, joints = rubbing
    law = JointInverseDynamics(model, {"KP": KP.tolist(), "KD": KD.tolist()})
    tau = law.compute(0.0, State(Q, QD), refs(), None)
    v = outer_loop()
    expected = model.mass_matrix(Q) @ v + model.coriolis_matrix(Q, QD) @ QD + model.gravity(Q) \
        + friction_from_file(joints, QD)
    np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-10)
    assert np.abs(friction_from_file(joints, QD)).min() > 0.1  # the friction is in it, on every joint
    np.testing.assert_array_equal(law.error_rate, QD_D - QD)
    # with every scale at 1 the law is one RNEA at q̈ = v, to the bit (the perfect model is the plant's);
    # B v + C q̇ + g + f differs from it in the last bits at some of these states
    rng = np.random.default_rng(4)
    for _ in range(20):
        q, qd = rng.uniform(model.lower, model.upper), rng.normal(size=3)
        t = law.compute(0.0, State(q, qd), refs(), None)
        vq = QDD_D + KD * (QD_D - qd) + KP * (Q_D - q)
        np.testing.assert_array_equal(t, model.inverse_dynamics(q, qd, vq))
    law.set_param("g_scale", [1.0, 1.0, 1.01])
    assert not np.array_equal(law.compute(0.0, State(Q, QD), refs(), None), tau)
    law.set_param("g_scale", 1.0)
    np.testing.assert_array_equal(law.compute(0.0, State(Q, QD), refs(), None), tau)


def test_inverse_dynamics_diagnostics_before_the_first_step_are_zero(rpr):
    labels, values = JointInverseDynamics(rpr).diagnostics()
    assert labels == [f"error_{n}" for n in rpr.joint_names] + [f"error_rate_{n}" for n in rpr.joint_names]
    np.testing.assert_array_equal(values, 0.0)


@pytest.mark.parametrize("term", ["B_scale", "C_scale", "g_scale", "friction_scale"])
def test_inverse_dynamics_each_mismatch_scale_multiplies_its_own_term(rubbing, term):
    """τ = diag(s_B) B v + diag(s_C) C q̇ + diag(s_g) g + diag(s_F) f(q̇), one scale away from 1."""
    model, joints = rubbing
    s = np.array([1.1, 0.7, -1.3])
    law = JointInverseDynamics(model, {"KP": KP.tolist(), "KD": KD.tolist(), term: s.tolist()})
    tau = law.compute(0.0, State(Q, QD), refs(), None)
    terms = {"B_scale": model.mass_matrix(Q) @ outer_loop(), "C_scale": model.coriolis_matrix(Q, QD) @ QD,
             "g_scale": model.gravity(Q), "friction_scale": friction_from_file(joints, QD)}
    expected = sum(terms.values()) + (s - 1.0) * terms[term]
    np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-10)
    assert np.abs((s - 1.0) * terms[term]).min() > 1e-3  # the scaled term moved every joint's torque


def test_inverse_dynamics_mass_scale_scales_the_rigid_body_terms_not_the_friction(rubbing):
    """The dynamics are linear in the inertial parameters: every link's mass and inertia times s gives
    s (B v + C q̇ + g); the joint friction does not depend on the masses."""
    model, joints = rubbing
    s = 1.3
    law = JointInverseDynamics(model, {"KP": KP.tolist(), "KD": KD.tolist(), "mass_scale": s})
    tau = law.compute(0.0, State(Q, QD), refs(), None)
    rigid = model.mass_matrix(Q) @ outer_loop() + model.coriolis_matrix(Q, QD) @ QD + model.gravity(Q)
    np.testing.assert_allclose(tau, s * rigid + friction_from_file(joints, QD), rtol=1e-10, atol=1e-10)
    law.set_param("mass_scale", 1.0)  # back to the plant's own model
    assert law.ctrl_model is model
    np.testing.assert_allclose(law.compute(0.0, State(Q, QD), refs(), None),
                               rigid + friction_from_file(joints, QD), rtol=1e-10, atol=1e-10)
