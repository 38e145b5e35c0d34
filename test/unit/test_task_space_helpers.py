"""The operational-space helpers (task_space.py) pinned to their definitions: the DLS gain bound, the
admittance sub-steps and integration, the gain matrices, the integral clamp, the input checks and the
manipulability of the transpose laws. The closed-loop tests use them only at their defaults.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from test_admittance_ode import KDT, KPT, MT, H, step_response

from rpr_controllers.base import ParameterError, References
from rpr_controllers.op_inverse_dynamics import OpInverseDynamics
from rpr_controllers.op_pd_gravity import OpPDGravity
from rpr_controllers.task_space import (
    AdmittanceState,
    admittance_step,
    admittance_substeps,
    as_matrix3,
    clamp_integral,
    dls_gain_bound,
    dls_inverse,
    integrate_admittance,
    position_error,
)
from rpr_sim.model import load_robot


@pytest.fixture(scope="module")
def law():
    return OpPDGravity(load_robot("rpr"))


# --- the DLS gain bound: max over σ of σ / (σ² + λ(σ)²) ------------------------------------------

def brute_bound(eps: float, lam_max: float) -> float:
    s = np.linspace(1e-6, 3.0 * eps, 400_001)
    lam2 = np.where(s < eps, lam_max**2 * (1.0 - (s / eps) ** 2), 0.0)
    return float(np.max(s / (s * s + lam2)))


@pytest.mark.parametrize("eps, lam_max", [(0.1, 0.08), (0.1, 0.065), (0.08, 0.04), (0.5, 0.2)])
def test_the_dls_gain_bound_is_the_peak_of_the_damped_gain(eps, lam_max):
    """λ_max >= ε/√2: the peak is 1/ε at σ = ε; below, 1/(2 λ_max √(1 − λ_max²/ε²)); (0.1, 0.065) lies
    between ε/√3 and ε/√2, where only the second form is right."""
    assert dls_gain_bound(eps, lam_max) == pytest.approx(brute_bound(eps, lam_max), rel=1e-4)


def test_the_dls_gain_bound_is_infinite_without_damping_or_threshold():
    assert dls_gain_bound(0.0, 0.04) == math.inf
    assert dls_gain_bound(0.08, 0.0) == math.inf


# --- the admittance ODE ---------------------------------------------------------------------------

def test_admittance_substeps_keep_h_omega_within_0_2():
    Mt_inv, KDt, KPt = np.eye(3), np.eye(3) * 2.0, np.eye(3) * 100.0   # ω_n = 10 rad/s
    assert admittance_substeps(0.0, Mt_inv, KDt, KPt) == 1
    assert admittance_substeps(1e-3, Mt_inv, KDt, KPt) == 1                # h ω = 0.01
    assert admittance_substeps(0.1, Mt_inv, KDt, KPt) == 5                 # 0.1 * 10 / 0.2
    assert admittance_substeps(0.1, Mt_inv, np.eye(3) * 40.0, KPt) == 20   # the damping rate 40/s rules


def test_one_admittance_step_is_semi_implicit_euler():
    """Velocity first, then the position with the new velocity; z̃̈ re-evaluated at the end."""
    Mt_inv, KDt, KPt = np.diag(1.0 / MT), np.diag(KDT), np.diag(KPT)
    z0, zd0, h, dt = np.array([0.01, -0.02, 0.005]), np.array([0.1, 0.2, -0.3]), H, 1e-3
    got = admittance_step(AdmittanceState(z0, zd0, np.zeros(3)), h, dt, Mt_inv, KDt, KPt)  # substeps=1
    zd = zd0 + dt * (h - KDT * zd0 - KPT * z0) / MT
    z = z0 + dt * zd
    np.testing.assert_allclose(got.zd, zd, rtol=1e-14)
    np.testing.assert_allclose(got.z, z, rtol=1e-14)
    np.testing.assert_allclose(got.zdd, (h - KDT * zd - KPT * z) / MT, rtol=1e-12)


def test_integrate_admittance_follows_the_exact_step_response_with_sub_steps():
    """A 10 ms recording of the lightly damped admittance: one step per sample (h ω_n = 0.45) would be
    off by far more; the sub-steps keep z̃ and z̃̇ within a few per cent of the exact solution."""
    t = np.arange(0, 101) * 0.01
    z, zd, zdd = integrate_admittance(t, np.tile(H, (t.size, 1)), MT, KDT, KPT)
    z_ex, zd_ex = step_response(t)
    static = np.abs(H / KPT)
    assert np.max(np.abs(z - z_ex) / static) < 0.15
    assert np.max(np.abs(zd - zd_ex) / (static * np.sqrt(KPT / MT))) < 0.15
    np.testing.assert_allclose(zdd, (H - KDT * zd - KPT * z) / MT, rtol=1e-9, atol=1e-12)  # the ODE holds


def test_integrate_admittance_refuses_forces_of_the_wrong_shape():
    t = np.arange(5) * 0.01
    for bad in (np.zeros(5), np.zeros((4, 3)), np.zeros((5, 2))):
        with pytest.raises(ValueError, match=r"forces: expected shape \(5, 3\) or \(5, 6\)"):
            integrate_admittance(t, bad, MT, KDT, KPT)


def test_as_matrix3_reads_a_scalar_three_values_or_a_matrix_as_floats():
    np.testing.assert_array_equal(as_matrix3(2), 2.0 * np.eye(3))
    np.testing.assert_array_equal(as_matrix3([1, 2, 3]), np.diag([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(as_matrix3([4]), 4.0 * np.eye(3))   # one value for every axis
    assert as_matrix3([1, 2, 3]).dtype == np.float64
    assert as_matrix3(np.arange(9).reshape(3, 3)).dtype == np.float64


# --- the integral clamp ---------------------------------------------------------------------------

def test_clamp_integral_diagonal_per_axis_and_zero_where_the_gain_is_zero():
    s = np.array([5.0, -5.0, 5.0])
    out = clamp_integral(s, np.diag([2.0, 4.0, 0.0]), 2.0)
    np.testing.assert_array_equal(out, [1.0, -0.5, 0.0])   # |C_ii s_i| <= 2; C_33 = 0 keeps s_3 = 0


def test_clamp_integral_coupled_scales_the_whole_state():
    C = np.array([[2.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    s = np.array([1.0, 2.0, -1.0])                          # C s = (4, 2, -1)
    out = clamp_integral(s, C, 2.0)
    np.testing.assert_allclose(out, s * 0.5, rtol=1e-15)   # the direction kept, max |C s| = 2
    np.testing.assert_array_equal(clamp_integral(s, C, 10.0), s)


# --- the law's input checks and manipulability ----------------------------------------------------

@pytest.mark.parametrize("which, name", [(0, "x_d"), (1, "ẋ_d"), (2, "ẍ_d")])
def test_a_cartesian_reference_of_the_wrong_size_is_refused_naming_it(law, which, name):
    parts = [np.zeros(3), np.zeros(3), np.zeros(3)]
    parts[which] = np.zeros(2)
    with pytest.raises(ValueError, match=f"^{name}: expected 3 values, got 2"):
        law.cartesian(References(cartesian=tuple(parts)))


def test_a_non_psd_gain_is_refused_naming_the_parameter(law):
    with pytest.raises(ParameterError, match=r"^KD: a gain must be positive semidefinite"):
        law.check_param("KD", [1.0, 3.0, 0.0, 3.0, 1.0, 0.0, 0.0, 0.0, 1.0])  # eigenvalues 4, -2, 1


def test_manipulability_of_a_square_and_of_a_wide_jacobian(law):
    J = np.array([[0.2, 0.1, 0.0], [0.0, 0.3, 0.1], [0.1, 0.0, 0.4]])
    law.manipulability_only(J)
    assert law.manipulability == pytest.approx(abs(np.linalg.det(J)), rel=1e-12)
    wide = J[:2] * 0.5                                      # Yoshikawa's sqrt(det(J Jᵀ)), here below 1
    law.manipulability_only(wide)
    assert law.manipulability == pytest.approx(math.sqrt(np.linalg.det(wide @ wide.T)), rel=1e-12)
    assert law.manipulability < 0.1


def test_integrate_admittance_takes_times_as_a_column_too():
    """A (N, 1) column of times (as a CSV column reads) is flattened, without numpy's scalar warning."""
    t = np.arange(0, 21) * 0.01
    F = np.tile(H, (t.size, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        column = integrate_admittance(t[:, None], F, MT, KDT, KPT)
    for a, b in zip(column, integrate_admittance(t, F, MT, KDT, KPT), strict=True):
        np.testing.assert_array_equal(a, b)


# --- damped least squares at and near a rank loss -------------------------------------------------

def with_singular_values(s, seed: int = 7) -> np.ndarray:
    """A 3 x 3 matrix U diag(s) Vᵀ with random orthonormal U, V."""
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    V, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return U @ np.diag(s) @ V.T, U, V


@pytest.mark.parametrize("s, kept", [
    ((1.0, 0.5, 0.0), 2),          # an exact rank loss: the pseudo-inverse, finite
    ((1.0, 1e-3, 5e-13), 2),       # below 1e-12 σ_1 (not σ_2): dropped
    ((1e-3, 5e-4, 1e-13), 3),      # above 1e-12 σ_1 of a small matrix (not 1e-12 absolute): kept
])
def test_the_undamped_inverse_drops_only_directions_below_1e_12_sigma_1(s, kept):
    J, U, V = with_singular_values(s)
    Jinv, _, lam = dls_inverse(J, 0.08, 0.0)   # λ_max = 0: the plain inverse
    assert lam == 0.0
    gains = np.array([1.0 / x if i < kept else 0.0 for i, x in enumerate(s)])
    np.testing.assert_allclose(Jinv, V @ np.diag(gains) @ U.T, rtol=1e-4, atol=1e-9 * max(gains))  # 1/σ_3 ~ 1e13
    assert np.all(np.isfinite(Jinv))


def test_the_damped_inverse_of_a_wide_jacobian():
    """J (2 x 3): J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹, the reduced SVD."""
    J = np.array([[0.3, 0.1, 0.0], [0.0, 0.02, 0.05]])
    Jinv, sv, lam = dls_inverse(J, 0.08, 0.04)
    assert Jinv.shape == (3, 2) and sv.shape == (2,)
    assert lam > 0.0
    np.testing.assert_allclose(Jinv, J.T @ np.linalg.inv(J @ J.T + lam**2 * np.eye(2)), rtol=1e-10)


def test_position_error_is_x_d_minus_x():
    np.testing.assert_array_equal(position_error([1, 2, 3], [0.5, 0.5, 0.5]), [0.5, 1.5, 2.5])


# --- the laws' force and wrench inputs, joint acceleration, torque --------------------------------

def test_the_force_reference_is_the_force_part_and_zero_without_one(law):
    np.testing.assert_array_equal(law.force_reference(References()), np.zeros(3))
    np.testing.assert_array_equal(law.force_reference(References(force=[1, 2, 3, 4, 5, 6])), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(law.force_reference(References(force=[[1, 2, 3]])), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"^f_d: expected 3 values, got 2"):
        law.force_reference(References(force=[1.0, 2.0]))


def test_the_measured_wrench_pads_a_force_and_is_zero_without_one(law):
    np.testing.assert_array_equal(law.measured_wrench(None), np.zeros(6))
    np.testing.assert_array_equal(law.measured_wrench([1, 2, 3]), [1.0, 2.0, 3.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(law.measured_wrench([[1, 2, 3, 4, 5, 6]]), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    with pytest.raises(ValueError, match=r"^wrench: expected 6 values, got 4"):
        law.measured_wrench([1.0, 2.0, 3.0, 4.0])


def test_the_joint_acceleration_adds_the_singular_damping_only_where_the_inverse_is_damped():
    law = OpInverseDynamics(load_robot("rpr"), {"singular_damping": 0.5})
    a, qd, jdqd = np.array([0.3, -0.2, 0.1]), np.array([0.4, 0.1, -0.6]), np.array([0.01, 0.0, -0.02])
    J, _, _ = with_singular_values((0.6, 0.3, 0.02))          # σ_3 < ε = 0.08: damped
    y = law.joint_acceleration(J, a, qd, jdqd)
    Jinv = law.inverse(J)
    assert law.damping > 0.0
    np.testing.assert_allclose(y, Jinv @ (a - jdqd) - 0.5 * (qd - Jinv @ (J @ qd)), rtol=1e-12)
    law.set_param("damping_max", 0.0)                           # undamped: no joint damping, even at a rank loss
    J0, _, _ = with_singular_values((0.6, 0.3, 0.0))
    y0 = law.joint_acceleration(J0, a, qd, jdqd)
    np.testing.assert_allclose(y0, law.inverse(J0) @ (a - jdqd), rtol=1e-12)


def test_the_torque_adds_the_model_friction_only_with_friction_compensation(tmp_path):
    from robotkit import write_robot

    robot = load_robot(write_robot(tmp_path, "rubbing", viscous_friction=[0.3, 4.0, 0.1],
                                   coulomb_friction=[0.8, 3.0, 0.25], coulomb_smoothing=0.5))
    q, qd, qdd = np.array([0.2, 0.05, 0.4]), np.array([0.7, -0.3, 1.1]), np.array([1.0, -2.0, 0.5])
    on = OpInverseDynamics(robot).torque(q, qd, qdd)
    off = OpInverseDynamics(robot, {"friction_compensation": False}).torque(q, qd, qdd)
    np.testing.assert_allclose(on, robot.inverse_dynamics(q, qd, qdd), rtol=1e-12)
    np.testing.assert_allclose(on - off, robot.friction(qd), rtol=1e-12)
    assert np.linalg.norm(robot.friction(qd)) > 1.0
