"""Unit tests (no ROS) for the operational-space laws of section 4 and their helpers (task_space.py).

The closed-loop tests run a tiny simulation: the plant is rpr_sim.world.integrate.Integrator (RK4, 1 ms, the
law's torque held over the period), the law runs inside rpr_controllers.base.Controller (input checks,
saturation). Initial configurations come from model.ik, within the joint limits and away from
singularities (smallest singular value of J_P >= 0.12).
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from rpr_controllers.base import Controller, ParameterError, References, State, known_schemes, load_law
from rpr_controllers.error_dynamics import error_ode_solution
from rpr_controllers.op_inverse_dynamics import OpInverseDynamics
from rpr_controllers.op_pd_gravity import OpPDGravity, linearised_modes
from rpr_controllers.task_space import (
    damping_schedule,
    dls_gain_bound,
    dls_inverse,
    rotation_zyz,
)
from rpr_sim.model import load_robot
from rpr_sim.world.integrate import Integrator
from rpr_sim.world.trajectories import Quintic, section_4_2

DT = 1e-3


@pytest.fixture(scope="module")
def model():
    return load_robot("rpr")


def simulate(model, law, q0, t_end, ref, dt=DT):
    """Closed loop: returns t, q, qd, x (ee position), tau (applied), raw (the law's own torque), diag."""
    ctrl = Controller(law)
    integ = Integrator(model, dt)
    raw: list[np.ndarray] = []
    compute = law.compute

    def spy(*args):
        tau = compute(*args)
        raw.append(tau.copy())
        return tau

    law.compute = spy
    q, qd = np.array(q0, dtype=float), np.zeros(model.nq)
    n = round(t_end / dt) + 1
    T = np.arange(n) * dt
    rec = {k: np.empty((n, 3)) for k in ("q", "qd", "x", "tau")}
    diag = []
    for i, t in enumerate(T):
        rec["q"][i], rec["qd"][i], rec["x"][i] = q, qd, model.ee_position(q)
        tau = ctrl.step(t, State(q.copy(), qd.copy()), ref(t), None)
        rec["tau"][i] = tau
        diag.append(law.diagnostics()[1])
        q, qd = integ.step(q, qd, tau)
    return {"t": T, **rec, "raw": np.array(raw), "diag": np.array(diag), "labels": law.diagnostics()[0],
            "saturations": ctrl.saturation.events.copy()}


def setpoint(x_d):
    x_d = np.asarray(x_d, dtype=float)
    return lambda t: References(cartesian=(x_d, np.zeros(3), np.zeros(3)))


def column(res, label):
    return res["diag"][:, res["labels"].index(label)]


# --- task_space helpers ------------------------------------------------------------------------

def test_dls_is_the_exact_inverse_away_from_singularities(model):
    q = np.zeros(3)                               # home: sigma = [1.09, 0.42, 0.16]
    J = model.position_jacobian(q)
    Jinv, s, lam = dls_inverse(J, 0.08, 0.04)
    assert lam == 0.0
    np.testing.assert_allclose(Jinv, np.linalg.inv(J), rtol=1e-12, atol=1e-12)
    assert np.prod(s) == pytest.approx(model.manipulability(q), rel=1e-12)


def test_damping_schedule_is_continuous_zero_above_threshold_and_max_at_singularity():
    eps, lam = 0.08, 0.04
    sig = np.linspace(0.0, 0.2, 2001)
    d = np.array([damping_schedule(s, eps, lam) for s in sig])
    assert d[0] == pytest.approx(lam)
    assert np.all(d[sig >= eps] == 0.0)
    assert np.all(np.diff(d) <= 1e-15)               # non-increasing in sigma
    assert np.max(np.abs(np.diff(d * d))) < 0.01 * lam * lam   # λ² is smooth in σ: no jump
    assert damping_schedule(0.05, eps, 0.0) == 0.0   # lambda_max = 0: the plain inverse


@pytest.mark.parametrize("q", [
    [0.3, 0.0, math.pi / 2],                 # |y| = l3: the y boundary of the workspace
    [0.3, 0.0, math.pi / 2 - 1e-4],
    [-0.5, 0.1, -math.pi / 2 + 1e-3],
    [0.0, -0.25, 1.9],                       # M = l2 + q2 + l3 cos q3 ~ 0: q1 and q2 motions parallel
])
def test_dls_inverse_is_bounded_and_finite_near_singularities(model, q):
    J = model.position_jacobian(np.array(q))
    eps, lam = 0.08, 0.04
    Jinv, s, used = dls_inverse(J, eps, lam)
    assert s[-1] < eps and used > 0.0
    assert np.all(np.isfinite(Jinv))
    assert np.linalg.norm(Jinv, 2) <= dls_gain_bound(eps, lam) * (1 + 1e-12)
    # along the weakest direction J⁺ gives σ/(σ² + λ²) (test's own SVD), far below the plain 1/σ; at the
    # exact singularity (σ ~ 1e-17) that gain is ~0, not 1/σ
    U, sv, _ = np.linalg.svd(J)
    gain = float(np.linalg.norm(Jinv @ U[:, -1]))
    assert gain == pytest.approx(sv[-1] / (sv[-1] ** 2 + used**2), rel=1e-9, abs=1e-9)
    assert gain < 0.1 / sv[-1]
    plain, _, _ = dls_inverse(J, eps, 0.0)
    assert np.all(np.isfinite(plain))


def test_dls_gain_bound_is_tight_over_the_schedule():
    eps, lam = 0.08, 0.04
    gains = [s / (s * s + damping_schedule(s, eps, lam) ** 2) if s > 0 else 0.0
             for s in np.linspace(0.0, 1.0, 20001)]
    assert max(gains) <= dls_gain_bound(eps, lam) * (1 + 1e-9)
    assert max(gains) > 0.99 * dls_gain_bound(eps, lam)
    assert dls_gain_bound(eps, 0.0) == math.inf


def test_q1_half_pi_is_not_a_singularity_of_the_position_task(model):
    """The ZYZ representation singularity (q1 = ±π/2) only affects the orientation rows of J_A."""
    for q23 in ([0.0, 0.0], [0.1, 0.7]):
        m = [model.manipulability(np.array([q1, *q23])) for q1 in (-math.pi / 2, 0.0, 0.4, math.pi / 2)]
        np.testing.assert_allclose(m, m[1], rtol=1e-10)
    law = OpInverseDynamics(model)
    law.compute(0.0, State(np.array([math.pi / 2, 0.0, 0.0]), np.zeros(3)),
                setpoint(model.ee_position(np.array([math.pi / 2, 0.0, 0.0])))(0.0), None)
    assert law.damping == 0.0 and law.sigma_min > 0.15


@pytest.mark.parametrize("kp,kd", [(100.0, 20.0), (25.0, 2.0), (25.0, 30.0), (0.0, 4.0)])
def test_error_ode_solution_solves_the_double_integrator(kp, kd):
    t = np.linspace(0.0, 2.0, 20001)
    e0, ed0 = np.array([0.03, -0.02, 0.04]), np.array([0.1, 0.0, -0.2])
    e, ed = error_ode_solution(t, e0, ed0, kp, kd)
    np.testing.assert_allclose(e[0], e0, atol=1e-15)
    np.testing.assert_allclose(ed[0], ed0, atol=1e-15)
    h = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(e, h, axis=0)[1:-1], ed[1:-1], atol=2e-5)
    edd = np.gradient(ed, h, axis=0)[1:-1]
    np.testing.assert_allclose(edd + kd * ed[1:-1] + kp * e[1:-1], 0.0, atol=5e-4)


def test_error_ode_solution_with_commuting_matrices_matches_per_axis():
    R = rotation_zyz([0.3, 0.8, -0.2])
    KP = R @ np.diag([100.0, 25.0, 9.0]) @ R.T
    KD = R @ np.diag([20.0, 10.0, 1.0]) @ R.T
    t = np.linspace(0.0, 1.0, 11)
    e0, ed0 = np.array([0.01, 0.02, -0.03]), np.zeros(3)
    e, _ = error_ode_solution(t, e0, ed0, KP, KD)
    ref, _ = error_ode_solution(t, R.T @ e0, R.T @ ed0, [100.0, 25.0, 9.0], [20.0, 10.0, 1.0])
    np.testing.assert_allclose(e, ref @ R.T, atol=1e-12)
    with pytest.raises(ValueError, match="commuting"):
        error_ode_solution(t, e0, ed0, KP, np.diag([1.0, 2.0, 3.0]))


def test_rotation_zyz_matches_the_model_convention(model):
    from rpr_sim.model import euler_zyz

    q = np.array([0.4, 0.1, -0.7])
    R = model.fk(q)[:3, :3]
    np.testing.assert_allclose(rotation_zyz(euler_zyz(R)), R, atol=1e-12)


# --- PD + gravity in the operational space (figure 4.2) -------------------------------------------

FIG42_START = np.array([0.35, -0.05, 0.70])
FIG42_GOAL = np.array([0.45, 0.05, 0.55])


def test_op_pd_gravity_reaches_zero_steady_state_error_from_an_offset_start(model):
    """Figure 4.2: K_P = 50 N/m, K_D = 10 N s/m (small, as the report), a 10/10/15 cm offset."""
    q0 = model.ik(FIG42_START, np.zeros(3))
    assert np.linalg.svd(model.position_jacobian(q0), compute_uv=False)[-1] > 0.12
    law = OpPDGravity(model, {"KP": 50.0, "KD": 10.0})
    res = simulate(model, law, q0, 6.0, setpoint(FIG42_GOAL))
    e = np.abs(res["diag"][:, :3])
    np.testing.assert_allclose(e[0], np.abs(FIG42_GOAL - FIG42_START), atol=1e-12)
    assert e[-1].max() < 1e-5                       # zero steady-state error (10 µm after 6 s)
    assert not res["saturations"].any()
    np.testing.assert_allclose(res["x"][-1], FIG42_GOAL, atol=1e-5)
    # the axes settle at different times, in the order the linearised modes predict: z last
    settle = [res["t"][np.nonzero(e[:, i] > 1e-3)[0][-1]] for i in range(3)]
    assert settle[2] > settle[0] and settle[2] > 1.5 * min(settle)
    poles, dirs = linearised_modes(model, model.ik(FIG42_GOAL, q0), 50.0, 10.0)
    assert np.all(poles.real < 0)
    assert np.argmax(dirs[0]) == 2                  # the slowest mode is mostly along z


def test_op_pd_gravity_without_gravity_compensation_leaves_an_offset(model):
    q0 = model.ik(FIG42_START, np.zeros(3))
    law = OpPDGravity(model, {"KP": 50.0, "KD": 10.0, "gravity_compensation": False})
    res = simulate(model, law, q0, 3.0, setpoint(FIG42_GOAL))
    assert np.abs(res["diag"][-1, :3]).max() > 0.05   # the equilibrium J^T K_P x̃ = g(q) is not x̃ = 0


def test_op_pd_gravity_torque_is_the_transpose_law(model):
    q, qd = np.array([0.2, 0.05, 0.4]), np.array([0.3, -0.1, 0.5])
    KP = np.array([[200.0, 10.0, 0.0], [10.0, 150.0, 0.0], [0.0, 0.0, 100.0]])
    law = OpPDGravity(model, {"KP": KP.ravel().tolist(), "KD": [10.0, 20.0, 30.0]})
    x_d = np.array([0.4, 0.0, 0.6])
    tau = law.compute(0.0, State(q, qd), setpoint(x_d)(0.0), None)
    J = model.position_jacobian(q)
    expected = model.gravity(q) + J.T @ (KP @ (x_d - model.ee_position(q)) - np.diag([10.0, 20.0, 30.0]) @ J @ qd)
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-12)
    labels, values = law.diagnostics()
    assert labels == ["error_x", "error_y", "error_z", "error_rate_x", "error_rate_y", "error_rate_z",
                      "manipulability"]
    assert values[-1] == pytest.approx(model.manipulability(q), rel=1e-12)


# --- inverse dynamics in the operational space (figures 4.4, 4.5) --------------------------------

FIG44_CENTER = np.array([0.45, 0.0, 0.55])
FIG44_RADIUS = 0.08
FIG44_NORMAL = [1.0, 0.0, 1.0]
FIG44_OFFSET = np.array([0.03, -0.02, 0.04])   # x_d(0) - x(0)


def test_op_inverse_dynamics_tracks_the_circle_like_the_double_integrator(model):
    """Figures 4.4/4.5: section_4_2 circle (θ = t²/2, ω = t) of radius 8 cm in the plane with normal
    (1, 0, 1), from a 3/2/4 cm offset at rest. K_P = 100, K_D = 20 (critically damped)."""
    circle = section_4_2(FIG44_CENTER, FIG44_RADIUS, normal=FIG44_NORMAL)
    ref = lambda t: References(cartesian=circle.sample(t))  # noqa: E731
    x0 = circle.sample(0.0)[0] - FIG44_OFFSET
    q0 = model.ik(x0, np.zeros(3))
    law = OpInverseDynamics(model, {"KP": 100.0, "KD": 20.0})
    res = simulate(model, law, q0, 4.0, ref)
    e = res["diag"][:, :3]
    e_exact, _ = error_ode_solution(res["t"], FIG44_OFFSET, np.zeros(3), 100.0, 20.0)
    early = res["t"] <= 1.5
    # the transient is the closed-form double integrator's, within 1% of the initial error
    assert np.abs(e[early] - e_exact[early]).max() < 0.01 * np.abs(FIG44_OFFSET).max()
    # after the transient the reference and the actual agree: the residual is the zero-order hold
    # of the 1 kHz command (a lag of about half a period), not the report's numeric-derivative lag
    late = res["t"] >= 2.0
    assert np.abs(e[late]).max() < 2e-4
    speed = np.array([np.linalg.norm(circle.sample(t)[1]) for t in res["t"][late]])
    lag = np.abs(e[late]).max(axis=1) / speed
    assert lag.max() < DT
    assert column(res, "damping").max() == 0.0
    assert column(res, "sigma_min").min() > 0.1
    assert not res["saturations"].any()


def test_op_inverse_dynamics_wrong_damping_breaks_the_double_integrator_match(model):
    """The same check fails when the law is not the one the closed form assumes (K_D changed)."""
    circle = section_4_2(FIG44_CENTER, FIG44_RADIUS, normal=FIG44_NORMAL)
    ref = lambda t: References(cartesian=circle.sample(t))  # noqa: E731
    q0 = model.ik(circle.sample(0.0)[0] - FIG44_OFFSET, np.zeros(3))
    res = simulate(model, OpInverseDynamics(model, {"KP": 100.0, "KD": 10.0}), q0, 1.0, ref)
    e_exact, _ = error_ode_solution(res["t"], FIG44_OFFSET, np.zeros(3), 100.0, 20.0)
    assert np.abs(res["diag"][:, :3] - e_exact).max() > 0.05 * np.abs(FIG44_OFFSET).max()


SING_START = np.array([0.45, 0.0, 0.55])
SING_GOAL = np.array([0.45, 0.30, 0.55])      # |y| > l3 = 0.16: outside the workspace


def run_toward(model, params, start=SING_START, goal=SING_GOAL):
    q0 = model.ik(start, np.zeros(3))
    move = Quintic(start, goal, 0.0, 1.0, kind="cartesian")
    law = OpInverseDynamics(model, params)
    return simulate(model, law, q0, 3.0, lambda t: References(cartesian=move.sample(t)))


@pytest.mark.parametrize("start,goal,end,singular", [
    # q3 -> -π/2: the y boundary (|y| = l3); the arm stops at the nearest boundary point
    (SING_START, SING_GOAL, [0.45, 0.16, 0.55], True),
    # inside the l1 circle about the shoulder axis with |y| = 0.15: M = 0 (q1 and q2 motions parallel)
    ([0.45, 0.0, 0.35], [0.35, 0.15, 0.15], [0.40, 0.15, 0.15], True),
    # inside the l1 circle at y = 0: the prismatic end stop (q2 = -0.25) is met first
    ([0.45, 0.0, 0.35], [0.30, 0.0, 0.15], None, False),
])
def test_op_inverse_dynamics_toward_a_singularity_stays_bounded_and_finite(model, start, goal, end, singular):
    """A 1 s move to an unreachable target: DLS keeps every torque within the effort limits (before
    saturation) and the state finite, and the arm comes to rest."""
    res = run_toward(model, {}, np.array(start), np.array(goal))
    assert np.all(np.isfinite(res["q"])) and np.all(np.isfinite(res["qd"]))
    assert np.all(np.abs(res["raw"]) <= model.effort_limit)    # bounded before saturation
    assert not res["saturations"].any()
    assert np.abs(res["qd"][-300:]).max() < 1e-2               # at rest, no drift
    assert np.all(res["q"][:, [0, 2]] >= model.lower[[0, 2]]) and np.all(res["q"][:, [0, 2]] <= model.upper[[0, 2]])
    assert np.all(np.abs(res["q"][:, 1]) <= model.upper[1] + 2e-3)   # at most the end stop's compression
    if singular:
        assert column(res, "sigma_min").min() < 1e-3           # it did reach the singularity
        assert column(res, "damping").max() == pytest.approx(0.04, rel=1e-3)
        np.testing.assert_allclose(res["x"][-1], end, atol=2e-3)
    else:
        assert res["q"][-1, 1] == pytest.approx(model.lower[1], abs=2e-3)


def test_op_inverse_dynamics_plain_inverse_toward_the_boundary_is_not_bounded(model):
    """The y-boundary move with the plain inverse (damping_max = 0): torques beyond the effort limits."""
    res = run_toward(model, {"damping_max": 0.0})
    assert np.all(np.isfinite(res["q"]))                       # finite only thanks to saturation
    assert res["saturations"].sum() > 100
    assert np.abs(res["raw"]).max(axis=0)[1] > 2 * model.effort_limit[1]


def test_op_inverse_dynamics_torque_is_inverse_dynamics_of_the_task_acceleration(model):
    q, qd = np.array([0.2, 0.05, 0.4]), np.array([0.3, -0.1, 0.5])
    x_d, xd_d, xdd_d = np.array([0.4, 0.0, 0.6]), np.array([0.1, 0.0, -0.1]), np.array([0.5, 1.0, 0.0])
    law = OpInverseDynamics(model, {"KP": 100.0, "KD": 20.0})
    tau = law.compute(0.0, State(q, qd), References(cartesian=(x_d, xd_d, xdd_d)), None)
    J = model.position_jacobian(q)
    a = xdd_d + 20.0 * (xd_d - J @ qd) + 100.0 * (x_d - model.ee_position(q))
    qdd = np.linalg.solve(J, a - model.jdot_qdot(q, qd)[:3])
    expected = model.mass_matrix(q) @ qdd + model.coriolis_matrix(q, qd) @ qd + model.gravity(q)
    np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-10)
    labels, values = law.diagnostics()
    assert labels[-3:] == ["manipulability", "sigma_min", "damping"]
    assert values[-3] == pytest.approx(model.manipulability(q), rel=1e-10)


# --- parameters, registry, purity ------------------------------------------------------------------

@pytest.mark.parametrize("cls", [OpPDGravity, OpInverseDynamics])
def test_parameter_validation(model, cls):
    with pytest.raises(ParameterError, match="KP"):
        cls(model, {"KP": -1.0})
    with pytest.raises(ParameterError, match="KD"):
        cls(model, {"KD": [10.0, -1.0, 10.0]})
    with pytest.raises(ParameterError, match="positive semidefinite"):
        cls(model, {"KP": [1.0, 5.0, 0.0, 5.0, 1.0, 0.0, 0.0, 0.0, 1.0]})   # eigenvalue -4
    with pytest.raises(ParameterError, match="unknown"):
        cls(model, {"Kp": 1.0})
    law = cls(model, {"KP": [1.0, 2.0, 3.0]})
    np.testing.assert_array_equal(law.p["KP"], np.diag([1.0, 2.0, 3.0]))
    with pytest.raises(ParameterError):
        law.set_param("KP", [1.0, 9.0, 0.0, 9.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(law.p["KP"], np.diag([1.0, 2.0, 3.0]))  # a refused value changes nothing
    law.set_param("KP", 7.0)
    np.testing.assert_array_equal(law.p["KP"], 7.0 * np.eye(3))
    for spec in cls.PARAMS:
        assert spec.description
        if spec.kind in ("scalar", "vector", "matrix") and spec.name != "frame_zyz":
            assert spec.min is not None and spec.min >= 0.0, spec.name


def test_dls_parameters_are_validated(model):
    with pytest.raises(ParameterError, match="damping_max"):
        OpInverseDynamics(model, {"damping_max": -0.1})
    with pytest.raises(ParameterError, match="sigma_threshold"):
        OpInverseDynamics(model, {"sigma_threshold": -1.0})


def test_laws_are_registered_and_need_a_cartesian_reference(model):
    names = known_schemes()
    for name in ("op_pd_gravity", "op_inverse_dynamics", "compliance", "force_control",
                 "parallel_force_position", "admittance"):
        assert name in names
        cls = load_law(name)
        assert cls.NAME == name
    for cls in (OpPDGravity, OpInverseDynamics):
        assert "cartesian" in cls.NEEDS
        with pytest.raises(ValueError, match="Cartesian reference"):
            cls(model).compute(0.0, State(np.zeros(3), np.zeros(3)), References(), None)
    with pytest.raises(ValueError, match="x_d"):
        OpPDGravity(model).compute(0.0, State(np.zeros(3), np.zeros(3)),
                                   References(cartesian=(np.array([np.nan, 0, 0]), np.zeros(3), np.zeros(3))),
                                   None)


def test_task_space_modules_do_not_import_rclpy():
    """In a fresh interpreter: other tests in this process may have imported rclpy themselves."""
    import subprocess

    mods = ("task_space", "op_pd_gravity", "op_inverse_dynamics", "compliance", "force_control",
            "parallel_force_position", "admittance")
    code = ("import sys\n" + "".join(f"import rpr_controllers.{m}\n" for m in mods)
            + "print('rclpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
