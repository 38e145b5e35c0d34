"""Dynamics of rpr_sim.model (section 2): structure of B and C, RNEA vs eq 2.3, wrenches, forward
dynamics, friction, and the Slotine-Li regressor (section 3.3).

The independent Lagrangian derivation of B, C and g is in test_lagrange.py; here the model's pieces
are checked against each other through identities that hold only if each piece is right.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from robotkit import write_robot

from rpr_sim.model import load_robot

# friction written into a temporary copy of rpr.yaml
FV = [0.8, 3.0, 0.25]     # N m s/rad, N s/m, N m s/rad
FS = [0.5, 2.0, 0.1]      # N m, N, N m
VS = 0.05                 # coulomb_smoothing, rad/s or m/s


@pytest.fixture(scope="module")
def rpr():
    return load_robot("rpr")


@pytest.fixture(scope="module")
def rpr_friction(tmp_path_factory):
    d = tmp_path_factory.mktemp("friction")
    return load_robot(write_robot(d, "rpr_friction", viscous_friction=FV, coulomb_friction=FS,
                                  coulomb_smoothing=VS))


@pytest.fixture(scope="module")
def rpr_sharp_friction(tmp_path_factory):
    d = tmp_path_factory.mktemp("sharp")
    return load_robot(write_robot(d, "rpr_sharp", viscous_friction=FV, coulomb_friction=FS,
                                  coulomb_smoothing=0.0))


@pytest.fixture(scope="module")
def pendulum():
    return load_robot("pendulum")


@pytest.fixture
def rng():
    return np.random.default_rng(42)


def random_state(model, rng):
    q = rng.uniform(model.lower, model.upper)
    return q, rng.uniform(-3, 3, model.nq), rng.uniform(-5, 5, model.nq)


def skew_part(A):
    return 0.5 * (A + A.T)


# --- B and C ------------------------------------------------------------------------------------

def test_mass_matrix_symmetric_positive_definite(rpr, rng):
    for _ in range(100):
        q, _, _ = random_state(rpr, rng)
        B = rpr.mass_matrix(q)
        assert B.shape == (3, 3)
        np.testing.assert_array_equal(B, B.T)
        assert np.min(np.linalg.eigvalsh(B)) > 1e-4


def test_bdot_minus_2c_is_skew_symmetric(rpr, rng):
    h = 1e-6
    for _ in range(50):
        q, qd, _ = random_state(rpr, rng)
        Bdot = (rpr.mass_matrix(q + h * qd) - rpr.mass_matrix(q - h * qd)) / (2 * h)
        N = Bdot - 2 * rpr.coriolis_matrix(q, qd)
        assert np.max(np.abs(Bdot)) > 1e-2  # a configuration where B changes
        np.testing.assert_allclose(skew_part(N), 0.0, atol=1e-7)


def test_coriolis_is_christoffel_symmetric(rpr, rng):
    """C(q, a) b == C(q, b) a, which holds for the Christoffel form (and the regressor relies on)."""
    for _ in range(50):
        q, _, _ = random_state(rpr, rng)
        a, b = rng.normal(size=3), rng.normal(size=3)
        lhs, rhs = rpr.coriolis_matrix(q, a) @ b, rpr.coriolis_matrix(q, b) @ a
        assert np.max(np.abs(lhs)) > 1e-3
        np.testing.assert_allclose(lhs, rhs, atol=1e-12)
        # and C is linear in q̇
        np.testing.assert_allclose(rpr.coriolis_matrix(q, 2 * a - b),
                                   2 * rpr.coriolis_matrix(q, a) - rpr.coriolis_matrix(q, b), atol=1e-12)


def test_coriolis_power_identity(rpr, rng):
    """q̇ᵀ C q̇ = ½ q̇ᵀ Ḃ q̇ (the work of the Coriolis/centrifugal forces equals the change of T at fixed q̇)."""
    h = 1e-6
    for _ in range(20):
        q, qd, _ = random_state(rpr, rng)
        Bdot = (rpr.mass_matrix(q + h * qd) - rpr.mass_matrix(q - h * qd)) / (2 * h)
        assert qd @ rpr.coriolis_matrix(q, qd) @ qd == pytest.approx(0.5 * qd @ Bdot @ qd, abs=1e-7)


# --- inverse dynamics (RNEA) against eq 2.3 ------------------------------------------------------

def test_rnea_equals_eq_2_3_without_friction(rpr, rng):
    for _ in range(50):
        q, qd, qdd = random_state(rpr, rng)
        expected = rpr.mass_matrix(q) @ qdd + rpr.coriolis_matrix(q, qd) @ qd + rpr.gravity(q)
        np.testing.assert_allclose(rpr.inverse_dynamics(q, qd, qdd), expected, atol=1e-10)
        np.testing.assert_allclose(rpr.friction(qd), 0.0, atol=0)


def test_friction_values_from_yaml(rpr_friction, rpr_sharp_friction, rng):
    np.testing.assert_array_equal(rpr_friction.viscous_friction, FV)
    np.testing.assert_array_equal(rpr_friction.coulomb_friction, FS)
    for _ in range(20):
        qd = rng.uniform(-0.2, 0.2, 3)  # small speeds, where the smoothing matters
        np.testing.assert_allclose(rpr_friction.friction(qd),
                                   np.array(FV) * qd + np.array(FS) * np.tanh(qd / VS), atol=1e-14)
        np.testing.assert_allclose(rpr_sharp_friction.friction(qd),
                                   np.array(FV) * qd + np.array(FS) * np.sign(qd), atol=1e-14)


@pytest.mark.parametrize("which", ["rpr_friction", "rpr_sharp_friction"])
def test_rnea_equals_eq_2_3_with_friction(which, request, rpr, rng):
    model = request.getfixturevalue(which)
    smooth = which == "rpr_friction"
    for _ in range(50):
        q, qd, qdd = random_state(model, rng)
        sgn = np.tanh(qd / VS) if smooth else np.sign(qd)
        expected = (model.mass_matrix(q) @ qdd + model.coriolis_matrix(q, qd) @ qd + np.array(FV) * qd
                    + np.array(FS) * sgn + model.gravity(q))
        np.testing.assert_allclose(model.inverse_dynamics(q, qd, qdd), expected, atol=1e-10)
        # the rigid-body part is the frictionless arm's
        np.testing.assert_allclose(model.mass_matrix(q), rpr.mass_matrix(q), atol=0)


def test_inverse_dynamics_with_wrench_adds_jacobian_transpose(rpr, rpr_friction, rng):
    for model in (rpr, rpr_friction):
        for _ in range(30):
            q, qd, qdd = random_state(model, rng)
            h = rng.normal(scale=20.0, size=6)
            tau0 = model.inverse_dynamics(q, qd, qdd)
            tau_w = model.inverse_dynamics(q, qd, qdd, wrench=h)
            np.testing.assert_allclose(tau_w, tau0 + model.jacobian(q).T @ h, atol=1e-9)
            assert np.max(np.abs(tau_w - tau0)) > 1e-2


def test_static_wrench_sign(rpr):
    """Pushing down on a table (h_e = [0, 0, -f], exerted ON the environment) needs extra τ = J_Pᵀ h_e."""
    q = np.array([0.3, 0.0, 0.2])
    zero = np.zeros(3)
    f = 10.0
    tau = rpr.inverse_dynamics(q, zero, zero, wrench=np.array([0, 0, -f, 0, 0, 0]))
    # by virtual work with eq 1.1's partial derivatives: the prismatic moves the tip along
    # (-sin q1, 0, cos q1), so pushing down by f costs -f cos(q1) on joint 2
    assert tau[1] - rpr.gravity(q)[1] == pytest.approx(-f * math.cos(q[0]), abs=1e-10)


def test_forward_dynamics_inverts_inverse_dynamics(rpr, rpr_friction, rpr_sharp_friction, rng):
    for model in (rpr, rpr_friction, rpr_sharp_friction):
        for _ in range(30):
            q, qd, qdd = random_state(model, rng)
            tau = model.inverse_dynamics(q, qd, qdd)
            np.testing.assert_allclose(model.forward_dynamics(q, qd, tau), qdd, atol=1e-8)
            h = rng.normal(scale=20.0, size=6)
            tau_w = model.inverse_dynamics(q, qd, qdd, wrench=h)
            np.testing.assert_allclose(model.forward_dynamics(q, qd, tau_w, wrench=h), qdd, atol=1e-8)
            # and it is eq 2.4 solved with B
            expected = np.linalg.solve(model.mass_matrix(q), tau - model.inverse_dynamics(q, qd, 0 * qd))
            np.testing.assert_allclose(model.forward_dynamics(q, qd, tau), expected, atol=1e-8)


def test_gravity_on_the_vertical_slider_is_its_weight(rpr):
    """At q1 = 0 the slider axis is +z (eq 1.1: dp/dq2 = (-sin q1, 0, cos q1)): joint 2 carries the
    weight of link 2 and link 3, and with τ = 0 the arm accelerates as B q̈ = -g(q)."""
    q = np.zeros(3)
    assert rpr.gravity(q)[1] == pytest.approx((2.0 + 0.6) * 9.81, abs=1e-9)
    qdd = rpr.forward_dynamics(q, np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(rpr.mass_matrix(q) @ qdd, -rpr.gravity(q), atol=1e-12)
    assert qdd[1] < -1.0


# --- the regressor ----------------------------------------------------------------------------------

def regressor_rhs(model, q, qd, qd_r, qdd_r):
    return (model.mass_matrix(q) @ qdd_r + model.coriolis_matrix(q, qd) @ qd_r
            + model.viscous_friction * qd_r + model.gravity(q))


def test_regressor_times_parameters(rpr, rpr_friction, rng):
    for model in (rpr, rpr_friction):
        theta = model.parameters()
        for _ in range(50):
            q, qd, qdd_r = random_state(model, rng)
            qd_r = rng.uniform(-3, 3, 3)
            Y = model.regressor(q, qd, qd_r, qdd_r)
            assert Y.shape == (3, theta.size)
            np.testing.assert_allclose(Y @ theta, regressor_rhs(model, q, qd, qd_r, qdd_r), atol=1e-10)


def test_regressor_reduces_to_rnea_when_reference_is_the_state(rpr_friction, rng):
    """With q̇_r = q̇, q̈_r = q̈ and no Coulomb term, Yθ is the inverse dynamics."""
    model = rpr_friction
    for _ in range(20):
        q, qd, qdd = random_state(model, rng)
        Ytheta = model.regressor(q, qd, qd, qdd) @ model.parameters()
        expected = model.inverse_dynamics(q, qd, qdd) - np.array(FS) * np.tanh(qd / VS)
        np.testing.assert_allclose(Ytheta, expected, atol=1e-10)


def test_regressor_with_random_physical_parameters(rpr, rng):
    for _ in range(5):
        theta = []
        for _ in range(3):
            m = rng.uniform(0.3, 3.0)
            c = rng.uniform(-0.2, 0.2, 3)
            A = rng.normal(scale=0.1, size=(3, 3))
            I_com = A @ A.T + 1e-3 * np.eye(3)
            I_o = I_com + m * (c @ c * np.eye(3) - np.outer(c, c))  # about the joint origin
            theta += [m, *(m * c), I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2], I_o[2, 2]]
        theta = np.array(theta + list(rng.uniform(0.0, 2.0, 3)))
        other = rpr.with_parameters(theta)
        np.testing.assert_allclose(other.parameters(), theta, atol=1e-12)
        np.testing.assert_allclose(other.viscous_friction, theta[-3:], atol=0)
        q, qd, qdd_r = random_state(rpr, rng)
        qd_r = rng.uniform(-3, 3, 3)
        Y = rpr.regressor(q, qd, qd_r, qdd_r)
        np.testing.assert_allclose(other.regressor(q, qd, qd_r, qdd_r), Y, atol=1e-12)  # Y has no θ in it
        rhs = regressor_rhs(other, q, qd, qd_r, qdd_r)
        np.testing.assert_allclose(Y @ theta, rhs, atol=1e-10)
        assert np.max(np.abs(rhs - regressor_rhs(rpr, q, qd, qd_r, qdd_r))) > 1e-2


def test_with_parameters_rejects_a_wrong_length(rpr):
    with pytest.raises(ValueError, match="parameters"):
        rpr.with_parameters(np.ones(5))


# --- the pendulum of section 3.3 ---------------------------------------------------------------------

def test_pendulum_parameters_are_the_reports(pendulum):
    np.testing.assert_allclose(pendulum.parameters(), [3.0, 2.0, -3.924], atol=1e-15)
    assert pendulum.nq == 1


def test_pendulum_regressor(pendulum, rng):
    for _ in range(20):
        q, qd, qd_r, qdd_r = rng.uniform(-3, 3, 4)
        Y = pendulum.regressor(np.array([q]), np.array([qd]), np.array([qd_r]), np.array([qdd_r]))
        np.testing.assert_allclose(Y, [[qdd_r, qd_r, math.sin(q)]], atol=0)
        # with the reference equal to the state, Yθ is the pendulum's inverse dynamics
        Y = pendulum.regressor(np.array([q]), np.array([qd]), np.array([qd]), np.array([qdd_r]))
        tau = pendulum.inverse_dynamics(np.array([q]), np.array([qd]), np.array([qdd_r]))
        np.testing.assert_allclose(Y @ pendulum.parameters(), tau, atol=1e-12)


def test_pendulum_inverse_dynamics_is_the_reports_equation(pendulum, rng):
    """I q̈ + F q̇ + G sin q = τ with [I, F, G] = [3, 2, -3.924]."""
    I, F, G = 3.0, 2.0, -3.924
    for _ in range(20):
        q, qd, qdd = rng.uniform(-3, 3, 3)
        tau = pendulum.inverse_dynamics(np.array([q]), np.array([qd]), np.array([qdd]))
        assert tau[0] == pytest.approx(I * qdd + F * qd + G * math.sin(q), abs=1e-12)
        qdd_back = pendulum.forward_dynamics(np.array([q]), np.array([qd]), tau)
        assert qdd_back[0] == pytest.approx(qdd, abs=1e-10)


def test_wrench_as_generalised_force_equals_pinocchio_external_force() -> None:
    """The model applies h_e as Jᵀh_e; Pinocchio's rnea/aba with the per-joint force −h_e agree."""
    import pinocchio as pin

    from rpr_sim.model import load_robot as _load

    m = _load("rpr")
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(m.lower, m.upper)
        qd, qdd, tau = rng.normal(size=(3, m.nq))
        w = rng.normal(size=6) * 5
        fext = m.external_forces(q, w)
        rnea = pin.rnea(m.pin_model, m.data, q, qd, qdd, fext)
        np.testing.assert_allclose(m.inverse_dynamics(q, qd, qdd, w), rnea, atol=1e-10)
        aba = pin.aba(m.pin_model, m.data, q, qd, tau, fext)
        np.testing.assert_allclose(m.forward_dynamics(q, qd, tau, w), aba, atol=1e-9)


def test_every_dynamics_wrapper_returns_an_array_of_its_own(rpr_friction, rng):
    """The wrappers return Pinocchio's result without copying it (pin 4 returns a new array, not a view of
    data): a later call, or a write into a result, must not change an earlier result."""
    m = rpr_friction
    w = np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3])
    calls = {
        "mass_matrix": lambda q, v: m.mass_matrix(q),
        "coriolis_matrix": lambda q, v: m.coriolis_matrix(q, v),
        "gravity": lambda q, v: m.gravity(q),
        "nonlinear_effects": lambda q, v: m.nonlinear_effects(q, v),
        "inverse_dynamics": lambda q, v: m.inverse_dynamics(q, v, 0.5 * v),
        "inverse_dynamics(wrench)": lambda q, v: m.inverse_dynamics(q, v, 0.5 * v, w),
        "forward_dynamics": lambda q, v: m.forward_dynamics(q, v, np.array([1.0, 2.0, 0.5])),
        "forward_dynamics(wrench)": lambda q, v: m.forward_dynamics(q, v, np.array([1.0, 2.0, 0.5]), w),
    }
    (q1, v1, _), (q2, v2, _) = random_state(m, rng), random_state(m, rng)
    for name, f in calls.items():
        first = f(q1, v1)
        kept = first.copy()
        second = f(q2, v2)
        assert not np.array_equal(second, kept), f"{name}: the two states give the same result"
        np.testing.assert_array_equal(first, kept, err_msg=f"{name}: a later call changed an earlier result")
        second[...] = 7.0  # a caller writing into its result does not reach the model's buffers
        np.testing.assert_array_equal(f(q1, v1), kept, err_msg=f"{name}: a write into a result leaked")
