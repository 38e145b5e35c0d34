"""Identification (rpr_sim.model.ident, rpr_sim.tools.identification): the regressor, the base
parameters, the filter, weighted least squares and the consistent-parameter step, each checked against
something derived another way (inverse_dynamics, an SVD rank, Butterworth's magnitude formula, the
spread of repeated noisy fits, the triangle inequalities on the eigenvalues)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from robotkit import write_robot

from rpr_sim.model import load_robot
from rpr_sim.model.ident import (
    model_with_parameters,
    parameter_names,
    stacked_regressor,
    standard_parameters,
    torque_regressor,
)
from rpr_sim.tools import identification as ID

FV = [0.8, 3.0, 0.25]
FS = [0.5, 2.0, 0.1]


@pytest.fixture(scope="module")
def rpr():
    return load_robot("rpr")


@pytest.fixture(scope="module")
def rpr_friction(tmp_path_factory):
    d = tmp_path_factory.mktemp("ident_friction")
    return load_robot(write_robot(d, "rpr_friction", viscous_friction=FV, coulomb_friction=FS,
                                  coulomb_smoothing=0.05))


@pytest.fixture(scope="module")
def base(rpr):
    return ID.base_parameters(rpr)


def random_states(model, rng, count):
    Q = rng.uniform(model.lower, model.upper, (count, model.nq))
    return Q, rng.uniform(-3, 3, (count, model.nq)), rng.uniform(-8, 8, (count, model.nq))


# --- the regressor -------------------------------------------------------------------------------------

@pytest.mark.parametrize("robot", ["rpr", "rpr_friction"])
def test_the_regressor_reproduces_inverse_dynamics_with_friction(robot, request):
    model = request.getfixturevalue(robot)
    pi = standard_parameters(model)
    rng = np.random.default_rng(7)
    for q, qd, qdd in zip(*random_states(model, rng, 50), strict=True):
        tau = model.inverse_dynamics(q, qd, qdd)
        assert np.max(np.abs(torque_regressor(model, q, qd, qdd) @ pi - tau)) < 1e-10 * (1 + np.abs(tau).max())


def test_the_friction_columns_are_the_plants_friction(rpr_friction):
    """Only the friction columns move with F_v and F_s: their product is RobotModel.friction exactly."""
    n = rpr_friction.nq
    pi = standard_parameters(rpr_friction)
    assert pi[10 * n:11 * n].tolist() == FV and pi[11 * n:].tolist() == FS
    qd = np.array([0.01, -0.2, 0.0])
    Y = torque_regressor(rpr_friction, np.zeros(n), qd, np.zeros(n))
    np.testing.assert_allclose(Y[:, 10 * n:] @ pi[10 * n:], rpr_friction.friction(qd), rtol=0, atol=1e-15)
    np.testing.assert_allclose(Y[:, 11 * n:].diagonal(), np.tanh(qd / 0.05), rtol=0, atol=1e-15)


def test_stacking_is_by_joint_and_names_match(rpr):
    rng = np.random.default_rng(3)
    Q, QD, QDD = random_states(rpr, rng, 4)
    W = stacked_regressor(rpr, Q, QD, QDD)
    assert W.shape == (12, 36) and len(parameter_names(rpr)) == 36
    np.testing.assert_array_equal(W[4 + 2], torque_regressor(rpr, Q[2], QD[2], QDD[2])[1])


def test_model_with_parameters_moves_the_dynamics(rpr):
    pi = standard_parameters(rpr)
    pi2 = pi.copy()
    pi2[20] += 0.3  # the third body's mass
    other = model_with_parameters(rpr, pi2)
    q, qd, qdd = np.array([0.3, 0.1, -0.4]), np.array([0.2, 0.1, 0.3]), np.array([1.0, -1.0, 2.0])
    np.testing.assert_allclose(other.inverse_dynamics(q, qd, qdd), torque_regressor(rpr, q, qd, qdd) @ pi2,
                               atol=1e-12)
    with pytest.raises(ValueError, match="36 standard parameters"):
        model_with_parameters(rpr, pi[:5])


# --- the base parameters -------------------------------------------------------------------------------

def test_the_base_parameters_reproduce_every_torque(rpr, base):
    """On states the reduction never saw: W π = W_1 β, for the arm's π and for any other π."""
    rng = np.random.default_rng(11)
    W = stacked_regressor(rpr, *random_states(rpr, rng, 60))
    for pi in (standard_parameters(rpr), rng.normal(size=36)):
        np.testing.assert_allclose(base.columns(W) @ base.beta(pi), W @ pi, rtol=0,
                                   atol=1e-10 * (1 + np.abs(W @ pi).max()))


def test_the_base_is_as_large_as_the_regressors_rank(rpr, base):
    rng = np.random.default_rng(5)
    W = stacked_regressor(rpr, *random_states(rpr, rng, 200))
    s = np.linalg.svd(W, compute_uv=False)
    assert base.rank == int(np.sum(s > 1e-9 * s[0])) == 19
    assert np.linalg.matrix_rank(base.columns(W)) == base.rank  # the kept columns are independent
    assert base.matrix().shape == (19, 36)
    np.testing.assert_allclose(base.matrix() @ standard_parameters(rpr), base.beta(standard_parameters(rpr)))


def test_known_combinations(rpr, base):
    """The prismatic joint carries links 2 and 3: only their total mass acts; link 1 only turns about z,
    so its mass and z moment act on nothing; every friction coefficient is its own base parameter."""
    labels = base.labels()
    assert "m_2 + 1 m_3" in labels
    names = parameter_names(rpr)
    zero = {names[i] for i in base.zero_columns}
    assert {"m_1", "mcz_1", "Ixx_1"} <= zero
    for f in ("Fv_1", "Fv_2", "Fv_3", "Fs_1", "Fs_2", "Fs_3"):
        assert f in labels


# --- the filter and the samples ------------------------------------------------------------------------

def test_the_filter_has_zero_phase_and_butterworths_magnitude():
    T, fc = 0.001, 10.0
    t = np.arange(8000) * T
    for f in (1.0, 10.0, 30.0):
        x = np.sin(2 * math.pi * f * t)[:, None]
        y = ID.zero_phase_lowpass(x, T, fc)[2000:6000, 0]
        ref = x[2000:6000, 0]
        gain = float(y @ ref / (ref @ ref))  # the in-phase part
        quadrature = float(y @ np.cos(2 * math.pi * f * t[2000:6000]) / (ref @ ref))
        # |H|^2 of a digital 4th-order Butterworth (bilinear, prewarped at fc), run forward and backward
        ratio = math.tan(math.pi * f * T) / math.tan(math.pi * fc * T)
        expected = 1.0 / (1.0 + ratio**8)
        assert abs(gain - expected) < 1e-3 * expected + 1e-7, (f, gain, expected)
        assert abs(quadrature) < 1e-4  # no phase: nothing out of phase
    x = np.random.default_rng(0).normal(size=(1000, 2))
    np.testing.assert_array_equal(ID.zero_phase_lowpass(x, T, 600.0), x)  # above Nyquist: unchanged


def test_samples_pair_the_effort_with_its_step_and_differentiate():
    """q = sin t: the midpoint q̈ is −sin(t_mid) to O(T²); the effort of message k+1 is step k's."""
    T = 0.001
    k = np.arange(3001)
    t = k * T
    q = np.stack([np.sin(t), np.cos(t), t], axis=1)
    qd = np.stack([np.cos(t), -np.sin(t), np.ones_like(t)], axis=1)
    effort = np.repeat(k[:, None].astype(float), 3, axis=1)  # message k holds the number k
    s = ID.samples_from_joint_states(k * 1_000_000, q, qd, effort, cutoff_hz=math.inf, skip=0.0)
    tm = s.t
    np.testing.assert_allclose(s.qdd[:, 0], -np.sin(tm), atol=T * T)
    np.testing.assert_allclose(s.q[:, 0], np.sin(tm), atol=T * T)
    np.testing.assert_array_equal(s.tau[:, 0], np.round(tm / T + 0.5))  # step k (t_mid = (k + 1/2) T) -> k + 1
    s2 = ID.samples_from_joint_states(k * 1_000_000, q, qd, effort, cutoff_hz=math.inf, skip=1.0)
    assert s2.t[0] >= 1.0 and s2.count < s.count


def test_samples_refuse_irregular_or_short_records():
    k = np.arange(10)
    x = np.zeros((10, 3))
    stamps = k * 1_000_000
    stamps[5] += 1
    with pytest.raises(ID.IdentificationError, match="not evenly spaced"):
        ID.samples_from_joint_states(stamps, x, x, x, cutoff_hz=math.inf)
    with pytest.raises(ID.IdentificationError, match="too short"):
        ID.samples_from_joint_states(k[:2] * 1_000_000, x[:2], x[:2], x[:2], cutoff_hz=math.inf)


# --- weighted least squares -----------------------------------------------------------------------------

def test_weighted_least_squares_standard_deviations_are_the_spread(rpr, base):
    """Noisy torques (a different σ per joint): over repeated fits the estimates scatter as the reported
    standard deviations say, and the residual σ per joint is the noise's."""
    rng = np.random.default_rng(21)
    N = 120
    Q, QD, QDD = random_states(rpr, rng, N)
    W1 = base.columns(stacked_regressor(rpr, Q, QD, QDD))
    beta = base.beta(standard_parameters(rpr))
    clean = (W1 @ beta).reshape(3, N).T
    noise = np.array([0.1, 0.5, 0.02])
    estimates, stds = [], []
    for _ in range(80):
        est = ID.weighted_least_squares(W1, clean + rng.normal(size=(N, 3)) * noise, 3)
        estimates.append(est.beta)
        stds.append(est.std)
    spread = np.std(estimates, axis=0)
    np.testing.assert_allclose(np.mean(stds, axis=0), spread, rtol=0.3)
    np.testing.assert_allclose(est.sigma, noise, rtol=0.2)
    assert np.all(np.abs(np.mean(estimates, axis=0) - beta) < 4 * spread / math.sqrt(80) + 1e-12)


def test_weighted_least_squares_refuses_a_rank_deficient_excitation(rpr, base):
    rng = np.random.default_rng(2)
    Q, QD, QDD = random_states(rpr, rng, 100)
    QD[:, 2] = QDD[:, 2] = 0.0  # joint 3 never moves: its friction and its inertia cannot be told apart
    Q[:, 2] = 0.3
    W1 = base.columns(stacked_regressor(rpr, Q, QD, QDD))
    with pytest.raises(ID.IdentificationError, match="rank-deficient excitation"):
        ID.weighted_least_squares(W1, np.zeros((100, 3)), 3)
    with pytest.raises(ID.IdentificationError, match="too short"):
        ID.weighted_least_squares(W1[:6], np.zeros((2, 3)), 3)


# --- the consistent parameters --------------------------------------------------------------------------

def test_consistent_parameters_are_physical_and_reproduce_beta(rpr, base):
    """From a prior far from the truth (masses 1.3x, link 3 0.5x): the result reproduces β, every body
    has a positive mass and an inertia whose principal moments satisfy the triangle inequalities."""
    truth = standard_parameters(rpr)
    beta = base.beta(truth)
    prior = truth.copy()
    prior[:20] *= 1.3
    prior[20:30] *= 0.5
    pi, fit = ID.consistent_parameters(base, beta, prior, 3)
    np.testing.assert_allclose(base.beta(pi), beta, rtol=0, atol=1e-12)
    assert fit["max_abs"] < 1e-12 and fit["violation"] > 0
    for body in ID.body_summary(pi, 3):
        assert body["mass"] > 0
        w = np.linalg.eigvalsh(np.array(body["inertia"]))
        assert np.all(w > 0) and w[0] + w[1] >= w[2]  # the eigenvalues themselves, not J
    rng = np.random.default_rng(1)
    q, qd, qdd = (x[0] for x in random_states(rpr, rng, 1))
    other = model_with_parameters(rpr, pi)
    np.testing.assert_allclose(other.inverse_dynamics(q, qd, qdd), rpr.inverse_dynamics(q, qd, qdd), atol=1e-10)


def test_consistent_parameters_clip_negative_friction(rpr, base):
    truth = standard_parameters(rpr)
    beta = base.beta(truth)
    i = base.labels().index("Fv_2")
    beta[i] = -1e-3  # noise made a friction coefficient negative
    pi, fit = ID.consistent_parameters(base, beta, truth, 3)
    assert pi[31] == 0.0 and abs(fit["max_abs"] - 1e-3) < 1e-12


def test_pseudo_inertia_is_positive_exactly_for_physical_bodies():
    import pinocchio as pin

    good = pin.Inertia(2.0, np.array([0.1, 0.0, 0.2]), np.diag([0.01, 0.02, 0.025])).toDynamicParameters()
    assert np.linalg.eigvalsh(ID.pseudo_inertia(good))[0] > 0
    bad = pin.Inertia(2.0, np.array([0.1, 0.0, 0.2]), np.diag([0.01, 0.02, 0.04])).toDynamicParameters()
    assert np.linalg.eigvalsh(ID.pseudo_inertia(bad))[0] < 0  # 0.01 + 0.02 < 0.04: no body has it
    assert not ID.triangle_ok(np.diag([0.01, 0.02, 0.04])) and ID.triangle_ok(np.diag([0.01, 0.02, 0.025]))


# --- the step-average correction ------------------------------------------------------------------------

@pytest.mark.parametrize("friction, bound", [(False, 1e-9), (True, 1e-7)])
def test_the_step_average_correction_makes_the_plants_steps_exact(friction, bound, tmp_path):
    """The plant (RK4, zero-order-hold torque) under a smooth torque: the midpoint regressor misses each
    step's torque by O(T²); with the correction from the true model it gives the torque to 1e-9 on rpr.
    The correction is the continuous motion's, so what is left is the plant's own RK4 error, larger with
    friction (1e-8; with Coulomb friction smoothed over 0.05 rad/s, crossing zero at 50 rad/s², 1e-5)."""
    from rpr_sim.world.plant import Plant

    model = load_robot(write_robot(tmp_path, "rpr_smooth_friction", viscous_friction=FV, coulomb_friction=FS,
                                   coulomb_smoothing=0.5)) if friction else load_robot("rpr")
    q0 = np.array([0.2, 0.0, -0.3])
    plant = Plant(model, q0, np.array([0.3, 0.05, 0.4]), dt=0.001)
    T, steps = 0.001, 400
    rows = []
    for k in range(steps + 1):
        o = plant.outputs()
        rows.append((o.t_ns, o.q.copy(), o.qd.copy(), o.effort.copy()))
        t = k * T
        tau = model.gravity(o.q) + np.array([3.0 * math.sin(7 * t), 2.0 * math.sin(5 * t), 0.3 * math.cos(9 * t)])
        if k < steps:
            plant.apply(tau)
    t_ns = np.array([r[0] for r in rows])
    q, qd, eff = (np.array([r[i] for r in rows]) for i in (1, 2, 3))
    s = ID.samples_from_joint_states(t_ns, q, qd, eff, cutoff_hz=math.inf)
    pi = standard_parameters(model)
    W = stacked_regressor(model, s.q, s.qd, s.qdd)
    y = s.tau.T.reshape(-1)
    before = np.max(np.abs(W @ pi - y))
    D = ID.discretisation_correction(model, s.q_start, s.qd_start, s.tau, s.period)
    after = np.max(np.abs((W + D.transpose(1, 0, 2).reshape(-1, D.shape[2])) @ pi - y))
    assert before > 1e-6 and after < bound, (before, after)
