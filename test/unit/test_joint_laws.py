"""Unit tests for the joint-space laws of section 3: PD + gravity (eq 3.1), inverse dynamics (eq 3.2,
3.3) with model mismatch, and Slotine-Li adaptive control (eq 3.4), for the pendulum and the RPR arm.

Closed-loop checks run a small simulation in the test: the plant is rpr_sim.world.integrate.Integrator (RK4,
τ held over each 1 ms control period, as in the scenarios), the law runs inside base.Controller (with
its saturation). One check evaluates the law continuously (at every RK4 stage) instead, to separate the
law's exactness from the sampled-data (zero-order hold) effect.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable

import numpy as np
import pytest

from rpr_controllers.adaptive import Adaptive
from rpr_controllers.base import Controller, ParameterError, References, State, known_schemes, load_law
from rpr_controllers.error_dynamics import damping_cases, error_ode_solution
from rpr_controllers.joint_inverse_dynamics import JointInverseDynamics
from rpr_controllers.joint_pd_gravity import JointPDGravity
from rpr_controllers.mismatch import model_from_parameters, scaled_model, scaled_parameters
from rpr_sim.model import RobotModel, load_robot
from rpr_sim.world.integrate import Integrator
from rpr_sim.world.trajectories import Setpoint, SumOfSines

DT = 1e-3  # the control period of the scenarios (1 kHz)
Ref = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]

# The three-sine reference of figures 3.4/3.5 (one sine per joint), inside the joint limits and
# the prismatic stroke (|q2| <= 0.25 m).
THREE_SINES = SumOfSines([0.0, 0.0, 0.0], [0.6, 0.15, 0.8], [0.2, 0.3, 0.25])
PENDULUM_THETA0 = [1.0, 1.0, -9.81]  # the report's initial estimate; true [3, 2, -3.924]


@pytest.fixture(scope="module")
def rpr() -> RobotModel:
    return load_robot("rpr")


@pytest.fixture(scope="module")
def pendulum() -> RobotModel:
    return load_robot("pendulum")


def simulate(model: RobotModel, law, ref: Ref, T: float, q0=None, qd0=None, dt: float = DT) -> dict:
    """A sampled-data closed loop: the law at every control period, τ held by the RK4 plant."""
    integ = Integrator(model, dt)
    ctrl = Controller(law)
    q_d0, qd_d0, _ = ref(0.0)
    q = q_d0.copy() if q0 is None else np.array(q0, dtype=float)
    qd = qd_d0.copy() if qd0 is None else np.array(qd0, dtype=float)
    n = round(T / dt)
    t_all, e_all, ed_all, theta, tau_all, Ys = [], [], [], [], [], []
    for k in range(n + 1):
        t = k * dt
        r = ref(t)
        tau = ctrl.step(t, State(q, qd), References(joint=r), None)
        t_all.append(t)
        e_all.append(r[0] - q)
        ed_all.append(r[1] - qd)
        tau_all.append(tau)
        if isinstance(law, Adaptive):
            theta.append(law.theta_hat.copy())
            Ys.append(model.regressor(r[0], r[1], r[1], r[2]))  # Y along the reference
        if k < n:
            q, qd = integ.step(q, qd, tau)
    return {"t": np.array(t_all), "e": np.array(e_all), "ed": np.array(ed_all), "tau": np.array(tau_all),
            "theta": np.array(theta), "Y": np.array(Ys), "sat": ctrl.saturation.events.copy(), "q": q}


def rms(x: np.ndarray, t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Per-column RMS over t0 <= t <= t1."""
    sel = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    return np.sqrt(np.mean(np.asarray(x)[sel] ** 2, axis=0))


# --- eq 3.3: the closed-form error solution ----------------------------------------------------

def rk4_linear(KP: float, KD: float, e0: float, ed0: float, T: float, h: float) -> np.ndarray:
    A = np.array([[0.0, 1.0], [-KP, -KD]])
    y = np.array([e0, ed0])
    out = [y]
    for _ in range(round(T / h)):
        k1 = A @ y
        k2 = A @ (y + 0.5 * h * k1)
        k3 = A @ (y + 0.5 * h * k2)
        k4 = A @ (y + h * k3)
        y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(y)
    return np.array(out)


@pytest.mark.parametrize(("KP", "KD", "case"), [
    (100.0, 20.0, "critical"), (100.0, 6.0, "under"), (100.0, 45.0, "over"), (25.0, 0.0, "undamped"),
    (0.0, 4.0, "no stiffness"), (0.0, 0.0, "double integrator"), (100.0, 20.0 + 1e-7, "nearly critical")])
def test_error_ode_solution_matches_numerical_integration(KP: float, KD: float, case: str) -> None:
    h, T = 2e-4, 1.5
    num = rk4_linear(KP, KD, 0.3, -1.2, T, h)
    t = np.arange(num.shape[0]) * h
    e, ed = error_ode_solution(t, 0.3, -1.2, KP, KD)
    np.testing.assert_allclose(e, num[:, 0], atol=1e-10, err_msg=case)
    np.testing.assert_allclose(ed, num[:, 1], atol=1e-9, err_msg=case)


def test_damping_cases_by_the_sign_of_the_discriminant() -> None:
    # Δ = (K_D/2)² − K_P: 0, −91, 406.25, ≈ +1e-6 (outside the 1e-12 relative band), −25
    assert damping_cases([100.0, 100.0, 100.0, 100.0, 25.0], [20.0, 6.0, 45.0, 20.0 + 1e-7, 0.0]) == [
        "critical", "under", "over", "over", "under"]
    assert damping_cases(100.0, [20.0, 20.0 * (1 + 1e-14)]) == ["critical", "critical"]


def test_error_ode_solution_shapes_and_initial_values() -> None:
    t = np.linspace(0.0, 1.0, 7)
    e, ed = error_ode_solution(t, [0.1, 0.2, 0.3], [1.0, 0.0, -1.0], 100.0, [20.0, 5.0, 50.0])
    assert e.shape == ed.shape == (7, 3)
    np.testing.assert_allclose(e[0], [0.1, 0.2, 0.3], atol=1e-15)
    np.testing.assert_allclose(ed[0], [1.0, 0.0, -1.0], atol=1e-15)
    e1, _ = error_ode_solution(0.5, 0.1, 0.0, 100.0, 20.0)
    assert np.shape(e1) == ()
    # large βt neither overflows nor loses the slow mode: e -> e0 * r1/(r1-r2) e^{r1 t}-like decay
    with np.errstate(over="raise", divide="raise", invalid="raise"):
        e_far, _ = error_ode_solution(200.0, 1.0, 0.0, 1.0, 1000.0)
    assert 0.0 < e_far < 1.0


# --- inverse dynamics (eq 3.2) -------------------------------------------------------------------

E0 = np.array([0.1, 0.03, -0.1])
ED0 = np.array([0.0, -0.2, 0.5])
KP_ID = np.array([100.0, 100.0, 100.0])
KD_ID = np.array([20.0, 6.0, 45.0])  # critically, under- and over-damped joints


def test_inverse_dynamics_perfect_model_is_the_linear_error_system(rpr: RobotModel) -> None:
    """Eq 3.2 with the plant's own model turns the arm into q̃̈ + K_D q̃̇ + K_P q̃ = 0 (eq 3.3).

    The law is evaluated at every RK4 stage (continuous-time control), so the only differences from
    the closed form are the integrator's truncation and round-off.
    """
    law = JointInverseDynamics(rpr, {"KP": KP_ID, "KD": KD_ID})
    integ = Integrator(rpr, DT)
    ref = THREE_SINES.sample

    def acc(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        tau = law.compute(t, State(q, qd), References(joint=ref(t)), None)
        return integ.acceleration(q, qd, tau, None)

    h, n = 1e-3, 2000
    q, qd = ref(0.0)[0] - E0, ref(0.0)[1] - ED0
    errors = [E0.copy()]
    rates = [ED0.copy()]
    for k in range(n):
        t = k * h
        a1 = acc(t, q, qd)
        v2 = qd + 0.5 * h * a1
        a2 = acc(t + 0.5 * h, q + 0.5 * h * qd, v2)
        v3 = qd + 0.5 * h * a2
        a3 = acc(t + 0.5 * h, q + 0.5 * h * v2, v3)
        v4 = qd + h * a3
        a4 = acc(t + h, q + h * v3, v4)
        q = q + h / 6.0 * (qd + 2 * v2 + 2 * v3 + v4)
        qd = qd + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        r = ref(t + h)
        errors.append(r[0] - q)
        rates.append(r[1] - qd)
    t = np.arange(n + 1) * h
    e, ed = error_ode_solution(t, E0, ED0, KP_ID, KD_ID)
    np.testing.assert_allclose(np.array(errors), e, atol=1e-6)
    np.testing.assert_allclose(np.array(rates), ed, atol=1e-6)
    law.compute(n * h, State(q, qd), References(joint=ref(n * h)), None)
    labels, values = law.diagnostics()
    assert labels == [f"error_{j}" for j in rpr.joint_names] + [f"error_rate_{j}" for j in rpr.joint_names]
    np.testing.assert_allclose(values, np.concatenate([errors[-1], rates[-1]]), atol=1e-15)


def test_inverse_dynamics_sampled_data_deviation_is_first_order_in_the_period(rpr: RobotModel) -> None:
    """At 1 kHz with τ held, the measured error follows eq 3.3 to a few 1e-4 rad; halving the period
    halves the deviation (a zero-order hold is a half-period delay), so it is not model error."""
    dev = {}
    for dt in (1e-3, 5e-4):
        law = JointInverseDynamics(rpr, {"KP": KP_ID, "KD": KD_ID})
        out = simulate(rpr, law, THREE_SINES.sample, 1.0, q0=THREE_SINES.sample(0)[0] - E0,
                       qd0=THREE_SINES.sample(0)[1] - ED0, dt=dt)
        e, _ = error_ode_solution(out["t"], E0, ED0, KP_ID, KD_ID)
        dev[dt] = np.abs(out["e"] - e).max()
    assert dev[1e-3] < 1e-3
    assert 1.6 < dev[1e-3] / dev[5e-4] < 2.5


@pytest.fixture(scope="module")
def id_runs(rpr: RobotModel) -> dict[str, dict]:
    """10 s of the three-sine reference from zero initial error, perfect model and each mismatch."""
    cases = {
        "perfect": {},
        "C": {"C_scale": [1.1, 1.2, -1.2]},            # figure 3.5
        "B": {"B_scale": [0.8, 1.2, 0.7]},
        "g": {"g_scale": [0.9, 1.1, 1.0]},
        "mass": {"mass_scale": [0.5, 0.5, 0.5]},
    }
    return {k: simulate(rpr, JointInverseDynamics(rpr, {"KP": 100.0, "KD": 20.0, **p}), THREE_SINES.sample, 10.0)
            for k, p in cases.items()}


@pytest.mark.parametrize("case", ["C", "B", "g", "mass"])
def test_inverse_dynamics_mismatch_leaves_a_persistent_bounded_error(id_runs: dict, case: str) -> None:
    perfect, run = id_runs["perfect"], id_runs[case]
    t = run["t"]
    late = rms(run["e"], t, 5.0, 10.0)
    floor = rms(perfect["e"], t, 5.0, 10.0)  # the sampled-data floor of the perfect model
    # persistent: clearly above the perfect model's floor, over the whole second half
    assert np.linalg.norm(late) > 5.0 * np.linalg.norm(floor), (late, floor)
    # bounded: no growth from the first period of the slowest sine to the second, and small
    first, second = np.abs(run["e"][t <= 5.0]).max(), np.abs(run["e"][t > 5.0]).max()
    assert second < 1.5 * first
    assert second < 0.35
    assert not run["sat"].any()


def test_inverse_dynamics_perfect_model_tracks_to_the_sampling_floor(id_runs: dict) -> None:
    run = id_runs["perfect"]
    assert np.abs(run["e"]).max() < 1e-3
    assert np.abs(id_runs["C"]["e"][:, 2]).max() > 5e-3  # figure 3.5: joint 3 (C row scaled by -1.2)


def test_mass_scale_rebuilds_the_controller_model_at_run_time(rpr: RobotModel) -> None:
    law = JointInverseDynamics(rpr)
    assert law.ctrl_model is rpr
    q = np.array([0.3, 0.1, -0.4])
    law.set_param("mass_scale", [0.5, 2.0, 1.0])
    assert law.ctrl_model is not rpr
    masses = [law.ctrl_model.pin_model.inertias[k].mass for k in (1, 2, 3)]
    np.testing.assert_allclose(masses, [1.0, 4.0, 0.6])
    np.testing.assert_allclose(np.linalg.eigvalsh(law.ctrl_model.mass_matrix(q)) > 0, True)
    law.set_param("mass_scale", 1.0)
    assert law.ctrl_model is rpr


def test_term_scales_enter_as_diag_on_each_term(rpr: RobotModel) -> None:
    q, qd = np.array([0.3, 0.1, -0.4]), np.array([0.5, -0.2, 1.0])
    ref = References(joint=(q + 0.01, qd + 0.02, np.array([0.1, 0.2, 0.3])))
    s = {"B_scale": [0.9, 1.1, 1.2], "C_scale": [1.1, 1.2, -1.2], "g_scale": [1.0, 0.8, 1.3]}
    tau = JointInverseDynamics(rpr, {"KP": 100.0, "KD": 20.0, **s}).compute(0.0, State(q, qd), ref, None)
    v = ref.joint[2] + 20.0 * 0.02 + 100.0 * 0.01
    expect = (np.array(s["B_scale"]) * (rpr.mass_matrix(q) @ v)
              + np.array(s["C_scale"]) * (rpr.coriolis_matrix(q, qd) @ qd) + np.array(s["g_scale"]) * rpr.gravity(q))
    np.testing.assert_allclose(tau, expect, rtol=1e-12, atol=1e-12)
    # unit scales: the full inverse dynamics (RNEA) at q̈ = v
    tau1 = JointInverseDynamics(rpr, {"KP": 100.0, "KD": 20.0}).compute(0.0, State(q, qd), ref, None)
    np.testing.assert_allclose(tau1, rpr.inverse_dynamics(q, qd, v), rtol=1e-10, atol=1e-10)


# --- mismatch helpers ----------------------------------------------------------------------------

def test_scaled_model_scales_each_link_physically(rpr: RobotModel) -> None:
    q, qd = np.array([0.4, -0.1, 0.7]), np.array([0.3, 0.2, -0.5])
    half = scaled_model(rpr, 0.5)
    np.testing.assert_allclose(half.mass_matrix(q), 0.5 * rpr.mass_matrix(q), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(half.gravity(q), 0.5 * rpr.gravity(q), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(half.coriolis_matrix(q, qd), 0.5 * rpr.coriolis_matrix(q, qd), atol=1e-14)
    np.testing.assert_allclose(scaled_parameters(rpr, 0.5), 0.5 * rpr.parameters())  # F_v = 0 on this arm
    mixed = scaled_model(rpr, [2.0, 0.5, 1.5])
    coms = [mixed.pin_model.inertias[k].lever for k in (1, 2, 3)]
    for k, c in zip((1, 2, 3), coms, strict=True):  # same COM, only the density changed
        np.testing.assert_allclose(c, rpr.pin_model.inertias[k].lever, atol=1e-14)
    assert np.all(np.linalg.eigvalsh(mixed.mass_matrix(q)) > 0)
    qdd = np.array([0.1, -0.3, 0.2])
    Y = rpr.regressor(q, qd, qd, qdd)
    np.testing.assert_allclose(Y @ mixed.parameters(), mixed.inverse_dynamics(q, qd, qdd), atol=1e-10)
    with pytest.raises(ValueError, match="> 0"):
        scaled_model(rpr, [1.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="3 factors"):
        scaled_model(rpr, [1.0, 1.0])


def test_pendulum_models_from_parameters(pendulum: RobotModel) -> None:
    np.testing.assert_allclose(scaled_parameters(pendulum, 2.0), [6.0, 2.0, -7.848])
    wrong = model_from_parameters(pendulum, np.array(PENDULUM_THETA0))
    np.testing.assert_allclose(wrong.parameters(), PENDULUM_THETA0)
    q = np.array([0.7])
    np.testing.assert_allclose(wrong.mass_matrix(q), [[1.0]], rtol=1e-12)
    np.testing.assert_allclose(wrong.gravity(q), [-9.81 * np.sin(0.7)], rtol=1e-12)
    np.testing.assert_allclose(wrong.friction(np.array([0.5])), [0.5])
    doubled = scaled_model(pendulum, 2.0)
    assert doubled.description.pendulum["mass"] == pytest.approx(2.0 * pendulum.description.pendulum["mass"])
    assert doubled.description.pendulum["com"] == pytest.approx(pendulum.description.pendulum["com"])
    np.testing.assert_allclose(doubled.mass_matrix(q), 2.0 * pendulum.mass_matrix(q), rtol=1e-12)
    with pytest.raises(ValueError, match="I > 0"):
        model_from_parameters(pendulum, np.array([-1.0, 1.0, 0.0]))


# --- adaptive control (eq 3.4): the pendulum ------------------------------------------------------

PEND_GAINS = {"Lambda": 5.0, "KD": 20.0, "gamma": 10.0, "gamma_vector": [1.0, 1.0, 10.0],
              "theta0": PENDULUM_THETA0}
SINE = SumOfSines([0.0], [0.5], [0.5])                                 # figure 3.7: one sinusoid
MULTI_SINE = SumOfSines([0.0], [[1.0, 0.3, 0.1]], [[0.25, 0.6, 1.3]])  # persistently exciting
T_PEND, LATE = 15.0, 10.0  # run length; the "late" window is [LATE, T_PEND]


@pytest.fixture(scope="module")
def pend_runs(pendulum: RobotModel) -> dict[str, dict]:
    refs = {"sine": SINE.sample, "multi": MULTI_SINE.sample, "setpoint": Setpoint([0.8]).sample}
    return {k: simulate(pendulum, Adaptive(pendulum, PEND_GAINS), r, T_PEND, q0=[0.0], qd0=[0.0])
            for k, r in refs.items()}


def test_adaptive_pendulum_sine_tracks_and_the_estimates_settle(pend_runs: dict) -> None:
    run = pend_runs["sine"]
    t = run["t"]
    assert rms(run["e"], t, LATE, T_PEND)[0] < 0.01 * rms(run["e"], t, 0.0, 5.0)[0]
    assert rms(run["e"], t, LATE, T_PEND)[0] < 2e-4
    assert rms(run["ed"], t, LATE, T_PEND)[0] < 2e-3
    late = run["theta"][t >= LATE]
    moved = np.linalg.norm(late[-1] - run["theta"][0])
    assert moved > 1.0                                           # the estimates moved, then
    assert np.abs(late - late[-1]).max() < 0.02 * moved          # settled


def test_adaptive_pendulum_persistent_excitation_finds_the_true_parameters(pendulum: RobotModel,
                                                                         pend_runs: dict) -> None:
    run = pend_runs["multi"]
    theta = pendulum.parameters()
    err = np.linalg.norm(run["theta"] - theta, axis=1)
    assert err[0] == pytest.approx(np.linalg.norm(np.array(PENDULUM_THETA0) - theta))
    assert err[-1] < 0.02 * err[0]
    # componentwise; the viscous term keeps a small bias from the half-period delay of the hold
    assert np.all(np.abs(run["theta"][-1] - theta) < [0.05, 0.1, 0.05]), run["theta"][-1]
    assert rms(run["e"], run["t"], LATE, T_PEND)[0] < 1e-3
    # the single sinusoid does not get there in the same time
    assert np.linalg.norm(pend_runs["sine"]["theta"][-1] - theta) > 20 * err[-1]


@pytest.mark.parametrize("case", ["setpoint", "sine"])
def test_adaptive_pendulum_without_persistent_excitation_stops_in_the_set_y_theta_tilde_zero(
        pendulum: RobotModel, pend_runs: dict, case: str) -> None:
    """Not persistently exciting: σ → 0 forces only Y θ̃ → 0 along the trajectory, not θ̃ → 0.

    Set point q_d = 0.8: Y = [0, 0, sin q_d], so only G is learnt and I, F keep wrong values.
    One sinusoid A sin ωt: Y θ̃ ≈ (−Aω² Ĩ + 2 J1(A) G̃) sin ωt + Aω F̃ cos ωt (sin(A sin ωt) has only a
    tiny third harmonic), so the estimates stop on a line through θ instead of at θ.
    """
    run = pend_runs[case]
    t = run["t"]
    theta = pendulum.parameters()
    late = t >= LATE
    assert rms(run["e"], t, LATE, T_PEND)[0] < 2e-4                    # the error goes to zero
    y_err = np.einsum("kij,kj->ki", run["Y"], run["theta"] - theta)[:, 0]
    y_err0 = np.einsum("kij,j->ki", run["Y"], run["theta"][0] - theta)[:, 0]
    assert np.sqrt(np.mean(y_err[late] ** 2)) < 0.01 * np.sqrt(np.mean(y_err0[late] ** 2))  # Y θ̃ → 0
    assert np.all(np.linalg.norm(run["theta"][late] - theta, axis=1) > 1.0)               # θ̃ does not
    if case == "setpoint":
        assert abs(run["theta"][-1, 2] - theta[2]) < 1e-6       # G is identified
        assert abs(run["theta"][-1, 0] - theta[0]) > 1.0        # I is not
        assert abs(run["theta"][-1, 1] - theta[1]) > 1.0        # F is not


# --- adaptive control: the 3-DOF arm ---------------------------------------------------------------

RPR_ADAPTIVE = {"Lambda": 5.0, "KD": [10.0, 20.0, 0.5], "gamma": 20.0, "theta0_scale": 0.5}


def test_adaptive_rpr_converges_where_inverse_dynamics_with_the_same_wrong_model_does_not(
        rpr: RobotModel, id_runs: dict) -> None:
    law = Adaptive(rpr, RPR_ADAPTIVE)
    np.testing.assert_allclose(law.theta_hat, scaled_parameters(rpr, 0.5))  # the same wrong parameters
    run = simulate(rpr, law, THREE_SINES.sample, 10.0)
    t = run["t"]
    first, last = np.linalg.norm(rms(run["e"], t, 0.0, 2.0)), np.linalg.norm(rms(run["e"], t, 8.0, 10.0))
    wrong_id = np.linalg.norm(rms(id_runs["mass"]["e"], t, 8.0, 10.0))
    assert last < 0.1 * first
    assert last < 1e-3 * wrong_id
    assert not run["sat"].any()
    frozen = simulate(rpr, Adaptive(rpr, {**RPR_ADAPTIVE, "adapt": False}), THREE_SINES.sample, 4.0)
    assert np.linalg.norm(rms(frozen["e"], frozen["t"], 2.0, 4.0)) > 100 * last  # adaptation does it
    labels, values = law.diagnostics()
    assert len(labels) == len(values) == 9 + 33 + 1
    assert labels[9:12] == ["theta_m_1", "theta_mcx_1", "theta_mcy_1"]
    assert labels[-1] == "theta_error_norm"
    assert values[-1] == pytest.approx(np.linalg.norm(run["theta"][-1] - rpr.parameters()))


# --- adaptive: the update rule --------------------------------------------------------------------

def test_adaptive_trapezoidal_update_and_first_call(pendulum: RobotModel) -> None:
    law = Adaptive(pendulum, {**PEND_GAINS, "gamma_vector": [1.0, 2.0, 3.0]})
    gamma = 10.0 * np.array([1.0, 2.0, 3.0])
    lam, kd = 5.0, 20.0

    def phi_tau(q, qd, ref, theta):
        e, ed = ref[0] - q, ref[1] - qd
        qd_r, qdd_r = ref[1] + lam * e, ref[2] + lam * ed
        Y = pendulum.regressor(q, qd, qd_r, qdd_r)
        sigma = qd_r - qd
        return gamma * (Y.T @ sigma), Y @ theta + kd * sigma

    s0, r0 = State(np.array([0.1]), np.array([0.0])), (np.array([0.3]), np.array([0.2]), np.array([-0.5]))
    s1, r1 = State(np.array([0.11]), np.array([0.05])), (np.array([0.31]), np.array([0.25]), np.array([-0.4]))
    th0 = np.array(PENDULUM_THETA0)
    tau0 = law.compute(1.0, s0, References(joint=r0), None)
    phi0, expect0 = phi_tau(s0.q, s0.qd, r0, th0)
    np.testing.assert_array_equal(law.theta_hat, th0)            # first call: dt = 0
    np.testing.assert_allclose(tau0, expect0, rtol=1e-14)
    tau1 = law.compute(1.002, s1, References(joint=r1), None)
    phi1, _ = phi_tau(s1.q, s1.qd, r1, th0)
    th1 = th0 + 0.5 * 0.002 * (phi0 + phi1)                     # trapezoidal
    np.testing.assert_allclose(law.theta_hat, th1, rtol=1e-13)
    np.testing.assert_allclose(tau1, phi_tau(s1.q, s1.qd, r1, th1)[1], rtol=1e-13)
    law.compute(1.002, s1, References(joint=r1), None)            # repeated stamp: nothing integrated
    np.testing.assert_allclose(law.theta_hat, th1, rtol=1e-13)
    law.reset()
    np.testing.assert_array_equal(law.theta_hat, th0)


def test_adaptive_projection_and_freeze(pendulum: RobotModel) -> None:
    law = Adaptive(pendulum, {**PEND_GAINS, "theta_bound": 5.0})
    np.testing.assert_array_equal(law.theta_hat, [1.0, 1.0, -5.0])  # the projected initial estimate
    run = simulate(pendulum, law, MULTI_SINE.sample, 3.0, q0=[0.0], qd0=[0.0])
    assert np.abs(run["theta"]).max() <= 5.0
    frozen = Adaptive(pendulum, {**PEND_GAINS, "adapt": False})
    simulate(pendulum, frozen, MULTI_SINE.sample, 0.5, q0=[0.0], qd0=[0.0])
    np.testing.assert_array_equal(frozen.theta_hat, PENDULUM_THETA0)
    scaled = Adaptive(pendulum, {"theta0_scale": 0.5})  # theta0 all zeros (default): scale × true
    np.testing.assert_allclose(scaled.theta_hat, [1.5, 1.0, -1.962])
    given = Adaptive(pendulum, {"theta0_scale": 0.5, "theta0": [0.0, 0.0, -1.0]})  # any non-zero: theta0
    np.testing.assert_array_equal(given.theta_hat, [0.0, 0.0, -1.0])
    np.testing.assert_array_equal(Adaptive(pendulum, {"theta0_scale": 0.0}).theta_hat, 0.0)
    truth = Adaptive(pendulum, {"theta0_scale": 0.5}, true_parameters=np.array([1.0, 1.0, 1.0]))
    np.testing.assert_allclose(truth.theta_hat, [0.5, 0.5, 0.5])


# --- PD + gravity compensation (eq 3.1) -----------------------------------------------------------

PD_GAINS = {"KP": [100.0, 500.0, 5.0], "KD": [10.0, 20.0, 0.5]}  # K_D 3 small: B_33 is 5e-3 kg m^2


def test_pd_gravity_compensation_regulates_to_zero(rpr: RobotModel) -> None:
    run = simulate(rpr, JointPDGravity(rpr, PD_GAINS), Setpoint([0.5, 0.1, 0.3]).sample, 6.0,
                   q0=np.zeros(3), qd0=np.zeros(3))
    assert np.abs(run["e"][run["t"] >= 5.0]).max() < 1e-4


def test_pd_without_gravity_leaves_the_error_kp_qtilde_equals_g(rpr: RobotModel) -> None:
    q_d = np.array([0.5, 0.1, 0.3])
    run = simulate(rpr, JointPDGravity(rpr, {**PD_GAINS, "gravity_compensation": False}), Setpoint(q_d).sample,
                   8.0, q0=np.zeros(3), qd0=np.zeros(3))
    e_ss = run["e"][-1]
    assert np.abs(e_ss).max() > 0.02                        # a real steady-state error
    np.testing.assert_allclose(np.array(PD_GAINS["KP"]) * e_ss, rpr.gravity(q_d - e_ss), atol=1e-4)


def test_pd_integral_removes_the_error_and_is_clamped(rpr: RobotModel) -> None:
    p = {**PD_GAINS, "gravity_compensation": False, "integral": True, "KI": [100.0, 500.0, 5.0]}
    run = simulate(rpr, JointPDGravity(rpr, p), Setpoint([0.5, 0.1, 0.3]).sample, 10.0,
                   q0=np.zeros(3), qd0=np.zeros(3))
    assert np.abs(run["e"][run["t"] >= 9.0]).max() < 2e-3
    law = JointPDGravity(rpr, {**p, "integral_limit": 0.1})
    ref = References(joint=(np.array([3.0, 0.2, 1.5]), np.zeros(3), np.zeros(3)))
    for k in range(5000):  # a large, held error: the integral must stop at the clamp
        law.compute(k * DT, State(np.zeros(3), np.zeros(3)), ref, None)
    np.testing.assert_allclose(np.abs(law.p["KI"] * law.integral), 0.1 * rpr.effort_limit, rtol=1e-12)


# --- parameters ------------------------------------------------------------------------------------

@pytest.mark.parametrize("cls", [JointInverseDynamics, Adaptive, JointPDGravity])
def test_negative_gains_wrong_lengths_and_unknown_names_are_refused(rpr: RobotModel, cls) -> None:
    law = cls(rpr)
    before = law.p["KD"].copy()
    with pytest.raises(ParameterError, match=r"KD: must be >= 0"):
        law.set_param("KD", [1.0, -2.0, 3.0])
    np.testing.assert_array_equal(law.p["KD"], before)  # unchanged
    with pytest.raises(ParameterError, match=r"KD: expected 3 values"):
        law.set_param("KD", [1.0, 2.0])
    with pytest.raises(ParameterError, match="unknown parameter 'Kp'"):
        cls(rpr, {"Kp": 1.0})
    with pytest.raises(ParameterError, match="unknown parameter"):
        law.set_param("nope", 1.0)
    with pytest.raises(ParameterError, match="finite"):
        law.set_param("KD", float("nan"))


def test_law_specific_parameter_checks(rpr: RobotModel, pendulum: RobotModel) -> None:
    with pytest.raises(ParameterError, match="KP: must be >= 0"):
        JointInverseDynamics(rpr, {"KP": -1.0})
    with pytest.raises(ParameterError, match=r"mass_scale: must be >= 0\.001"):
        JointInverseDynamics(rpr, {"mass_scale": [1.0, 0.0, 1.0]})
    with pytest.raises(ParameterError, match="gamma: must be >= 0"):
        Adaptive(rpr, {"gamma": -1.0})
    with pytest.raises(ParameterError, match="Lambda: must be >= 0"):
        Adaptive(pendulum).set_param("Lambda", -0.1)
    law = Adaptive(rpr)
    assert law.spec("theta0").size == 33 and Adaptive.spec("theta0").size == "ntheta"
    with pytest.raises(ParameterError, match="theta0: expected 33 values"):
        Adaptive(rpr, {"theta0": PENDULUM_THETA0})
    with pytest.raises(ParameterError, match="gamma_vector: expected 3 values"):
        Adaptive(pendulum).set_param("gamma_vector", [1.0, 2.0])
    with pytest.raises(ParameterError, match="gamma_vector: must be >= 0"):
        Adaptive(pendulum).set_param("gamma_vector", [1.0, -2.0, 1.0])
    with pytest.raises(ParameterError, match="cannot be changed while running"):
        law.set_param("theta0_scale", 0.5)
    with pytest.raises(ParameterError, match="true_parameters"):
        Adaptive(rpr, true_parameters=np.ones(3))
    Adaptive(pendulum).set_param("gamma_vector", [1.0, 2.0, 3.0])  # the right length is accepted


def test_laws_are_registered_and_pure() -> None:
    assert load_law("joint_inverse_dynamics") is JointInverseDynamics
    assert load_law("adaptive") is Adaptive
    assert {"adaptive", "joint_inverse_dynamics", "joint_pd_gravity"} <= set(known_schemes())
    assert "mismatch" not in known_schemes()
    code = ("import sys, rpr_controllers.adaptive, rpr_controllers.joint_inverse_dynamics, "
            "rpr_controllers.mismatch, rpr_controllers.joint_pd_gravity; assert 'rclpy' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
