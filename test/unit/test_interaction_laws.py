"""Unit tests (no ROS) for the interaction laws of section 5: compliance, force control (P, PI),
parallel force/position and admittance.

Closed loop as in test_task_space_laws: Integrator (RK4, 1 ms) + Controller, and an inline spring
environment (not rpr_sim.world.contact, so these tests do not depend on its API) with the project's sign
convention: ``h_e`` is the wrench the end effector exerts ON the environment, i.e. minus the force the
environment applies on it; the plant gets h_e (eq 2.3: τ − Jᵀh_e) and the law gets it as ``wrench``.

Setups (initial configurations from model.ik, inside the joint limits, σ_min(J_P) >= 0.16):
- compliance (figure 5.3): a floor z < 0.30 m (k_e = 1000 N/m); the end effector starts at
  (0.45, 0, 0.35); T_d = (0.45, 0, 0.28) then, at t = 5 s, (0.45, 0, 0.25).
- force control and parallel (figures 5.5, 5.6, 5.8): a wall x < −0.46 m (k_e = 1000 N/m; damping
  10 N s/m on x, y, z for section 5.2, none for 5.3); the end effector starts at (−0.44, 0, 0.35), 2 cm
  off the wall, and pushes along −x: f_d = [−2, 0, 0] N (h_e convention).
- admittance (figure 5.11): the same wall with viscous friction 10 N s/m on y, z; x_d a circle of
  radius 5 cm in the (y, z) plane about (−0.47, 0, 0.35), 1 cm inside the wall, at 2 rad/s.
"""

from __future__ import annotations

import numpy as np
import pytest

from rpr_controllers.admittance import Admittance
from rpr_controllers.base import Controller, ParameterError, References, State
from rpr_controllers.compliance import Compliance
from rpr_controllers.force_control import ForceControl
from rpr_controllers.parallel_force_position import ParallelForcePosition
from rpr_controllers.task_space import integrate_admittance
from rpr_sim.model import load_robot
from rpr_sim.world.integrate import Integrator
from rpr_sim.world.trajectories import Circle, SetpointSequence

DT = 1e-3


@pytest.fixture(scope="module")
def model():
    return load_robot("rpr")


class Spring:
    """A half-space environment: free space on the side ``side`` of the plane x[axis] = surface.

    In contact (penetration δ > 0) the environment pushes the end effector with k δ n − D v (n the
    outward normal; its normal part clamped >= 0: push only); ``h_e`` returns minus that. ``surface``
    may be a function of time (a moving wall).
    """

    def __init__(self, axis: int, side: float, surface, k: float, damping=(0.0, 0.0, 0.0)):
        self.axis, self.side = axis, side
        self.n = side * np.eye(3)[axis]
        self.surface = surface
        self.k = k
        self.D = np.diag(damping) if np.ndim(damping) == 1 else np.asarray(damping, dtype=float)

    def h_e(self, t: float, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        s = self.surface(t) if callable(self.surface) else self.surface
        delta = self.side * (s - p[self.axis])
        h = np.zeros(6)
        if delta > 0.0:
            f_on_ee = self.k * delta * self.n - self.D @ v
            fn = self.n @ f_on_ee
            if fn < 0.0:
                f_on_ee = f_on_ee - fn * self.n
            h[:3] = -f_on_ee
        return h


def simulate(model, law, q0, t_end, ref, env=None, dt=DT, fold_wrench=True):
    """Closed loop; returns t, q, qd, x, tau, h (h_e), diag, labels, saturations.

    With ``fold_wrench`` the plant applies h_e as the joint torque −J(q_k)ᵀ h_e held over the period
    (eq 2.3 with J frozen at the period start), which is 4x faster than the Integrator's own external
    force path (``fold_wrench=False``: h_e held, J re-evaluated at every RK4 stage); both are checked.
    """
    ctrl = Controller(law)
    integ = Integrator(model, dt)
    q, qd = np.array(q0, dtype=float), np.zeros(model.nq)
    n = round(t_end / dt) + 1
    T = np.arange(n) * dt
    rec = {k: np.empty((n, 3)) for k in ("q", "qd", "x", "tau")}
    H = np.zeros((n, 6))
    diag = []
    for i, t in enumerate(T):
        x = model.ee_position(q)
        rec["q"][i], rec["qd"][i], rec["x"][i] = q, qd, x
        h = np.zeros(6) if env is None else env.h_e(t, x, model.position_jacobian(q) @ qd)
        H[i] = h
        tau = ctrl.step(t, State(q.copy(), qd.copy()), ref(t), h)
        rec["tau"][i] = tau
        diag.append(law.diagnostics()[1])
        if not h.any():
            q, qd = integ.step(q, qd, tau)
        elif fold_wrench:
            q, qd = integ.step(q, qd, tau - model.jacobian(q).T @ h)
        else:
            q, qd = integ.step(q, qd, tau, h)
    return {"t": T, **rec, "h": H, "diag": np.array(diag), "labels": law.diagnostics()[0],
            "saturations": ctrl.saturation.events.copy()}


def col(res, label):
    return res["diag"][:, res["labels"].index(label)]


def cols(res, prefix):
    return np.stack([col(res, f"{prefix}_{a}") for a in "xyz"], axis=1)


def rise_time(t, s):
    """10 % to 90 % of the change from s[0] to s[-1]."""
    u = (s - s[0]) / (s[-1] - s[0])
    return t[np.argmax(u >= 0.9)] - t[np.argmax(u >= 0.1)]


# --- compliance control (section 5.1, figure 5.3) --------------------------------------------------

FLOOR_Z = 0.30
KE = 1000.0
COMP_START = np.array([0.45, 0.0, 0.35])
TD1 = np.array([0.45, 0.0, 0.28])
TD2 = np.array([0.45, 0.0, 0.25])


def compliance_run(model, params, env, t_end=10.0):
    seq = SetpointSequence([0.0, 5.0], [TD1, TD2], kind="cartesian")
    q0 = model.ik(COMP_START, np.zeros(3))
    law = Compliance(model, params)
    return simulate(model, law, q0, t_end, lambda t: References(cartesian=seq.sample(t)), env)


def test_compliance_equilibrium_force_equals_kp_error_equals_the_spring_force(model):
    """At rest h_e^d = K_P x̃ (desired frame) = the plane's spring force at the measured penetration,
    both within 1 mN; the penetration is the predicted k_p δ_d / (k_p + k_e)."""
    kp = 500.0
    res = compliance_run(model, {"KP": kp, "KD": 40.0}, Spring(2, +1.0, FLOOR_Z, KE))
    assert not res["saturations"].any()
    forces = []
    for t_end, td in ((4.999, TD1), (9.999, TD2)):
        i = round(t_end / DT)
        pred = cols(res, "force_pred_d")[i]            # K_P x̃
        meas = cols(res, "force_meas_d")[i]            # h_e in T_d (= base here)
        spring = -KE * (FLOOR_Z - res["x"][i, 2])      # h_e,z at the measured penetration
        np.testing.assert_allclose(pred, meas, atol=1e-3)
        assert meas[2] == pytest.approx(spring, abs=1e-3)
        depth = FLOOR_Z - td[2]
        assert FLOOR_Z - res["x"][i, 2] == pytest.approx(kp * depth / (kp + KE), abs=1e-5)
        assert np.abs(pred[:2]).max() < 1e-3 and np.abs(cols(res, "error_d")[i, :2]).max() < 1e-5
        forces.append(meas[2])
    # the environment pushes up on the end effector: h_e points down, into the floor
    assert forces[0] < 0.0 and forces[1] < forces[0]
    # the deeper setpoint gives the larger force, in the ratio of the desired depths (2.5)
    assert forces[1] / forces[0] == pytest.approx((FLOOR_Z - TD2[2]) / (FLOOR_Z - TD1[2]), rel=1e-3)


def test_compliance_in_free_space_reaches_the_setpoint(model):
    res = compliance_run(model, {"KP": 500.0, "KD": 40.0}, None, t_end=4.0)
    assert np.abs(cols(res, "error_d")[-1]).max() < 1e-6
    np.testing.assert_allclose(res["x"][-1], TD1, atol=1e-6)
    assert np.all(res["h"] == 0.0) and np.all(cols(res, "force_meas_d") == 0.0)


def test_compliance_stiffness_acts_along_the_desired_frame(model):
    """R_d = Rz(π/2) Ry(π/2) maps T_d's x axis onto the base −z: K_P = diag(200, 500, 500) then gives
    the floor a stiffness of 200 N/m, and x̃, K_P x̃ are reported along T_d's x."""
    res = compliance_run(model, {"KP": [200.0, 500.0, 500.0], "KD": 40.0,
                                 "frame_zyz": [np.pi / 2, np.pi / 2, 0.0]}, Spring(2, +1.0, FLOOR_Z, KE), 4.0)
    i = -1
    depth = FLOOR_Z - TD1[2]
    force = 200.0 * KE * depth / (200.0 + KE)
    assert res["h"][i, 2] == pytest.approx(-force, abs=1e-3)
    assert col(res, "force_pred_d_x")[i] == pytest.approx(force, abs=1e-3)       # along T_d's x = -z
    assert col(res, "error_d_x")[i] == pytest.approx(force / 200.0, abs=1e-6)
    np.testing.assert_allclose(cols(res, "force_pred_d")[i], cols(res, "force_meas_d")[i], atol=1e-3)


# --- direct force control (section 5.2, figures 5.5 and 5.6) --------------------------------------

WALL_X = -0.46
FORCE_START = np.array([-0.44, 0.0, 0.35])
F_D = np.array([-2.0, 0.0, 0.0])
ORIGIN = [WALL_X, 0.0, 0.35]      # x_f is measured from the undeformed surface


def force_run(model, params, k=KE, damping=(10.0, 10.0, 10.0), t_end=4.0, wall=WALL_X, cls=ForceControl,
              ref=None, start=FORCE_START, fold_wrench=True):
    q0 = model.ik(start, np.zeros(3))
    if cls is ForceControl:
        params = {"origin_mode": "parameter", "origin": ORIGIN, **params}
    law = cls(model, params)
    ref = ref or (lambda t: References(force=F_D))
    return simulate(model, law, q0, t_end, ref, Spring(0, +1.0, wall, k, damping),
                    fold_wrench=fold_wrench)


def test_force_pi_reaches_zero_force_error(model):
    res = force_run(model, {"variant": "PI"})
    f = res["h"][:, :3]
    assert f[-1, 0] == pytest.approx(F_D[0], abs=1e-3)
    assert np.abs(col(res, "force_error_x")[-1]) < 1e-3
    assert np.abs(f[-1, 1:]).max() < 1e-6
    np.testing.assert_allclose(res["x"][-1, 1:], FORCE_START[1:], atol=1e-4)   # y, z hold (origin)
    assert res["x"][-1, 0] == pytest.approx(WALL_X + F_D[0] / KE, abs=1e-5)     # 2 mm into the wall
    assert not res["saturations"].any()


def test_force_p_leaves_the_static_balance_error(model):
    """P only: f_e = C_F k_e f_d / (1 + C_F k_e) with the origin on the surface: -1.667 N for -2 N."""
    cf = 0.005
    res = force_run(model, {"variant": "P", "CF": cf})
    predicted = cf * KE * F_D[0] / (1.0 + cf * KE)
    assert res["h"][-1, 0] == pytest.approx(predicted, abs=1e-3)
    assert abs(res["h"][-1, 0] - F_D[0]) > 0.3                          # a real steady-state error
    assert np.all(col(res, "integral_x") == 0.0)


def test_force_p_static_balance_depends_on_the_origin(model):
    """x_f = origin + C_F (f_d − f_e): with the origin 5 mm on the free side of the surface the
    balance is f_e = k_e (x_0 − x_s + C_F f_d) / (1 + C_F k_e) = -0.833 N."""
    cf, x0 = 0.005, WALL_X + 0.005
    res = force_run(model, {"variant": "P", "CF": cf, "origin": [x0, 0.0, 0.35]})
    assert res["h"][-1, 0] == pytest.approx(KE * (x0 - WALL_X + cf * F_D[0]) / (1 + cf * KE), abs=1e-3)


def test_force_origin_initial_holds_the_start_in_free_space(model):
    """origin_mode = initial: out of contact the end effector goes to x(0) + C_F f_d (the integral is
    gated off), 1 cm along -x for f_d = -2 N and C_F = 0.005 m/N; with f_d = 0 it holds x(0)."""
    q0 = model.ik(FORCE_START, np.zeros(3))
    for f_d in (F_D, np.zeros(3)):
        law = ForceControl(model, {"origin_mode": "initial"})
        res = simulate(model, law, q0, 1.5, lambda t, f=f_d: References(force=f))
        np.testing.assert_allclose(res["x"][-1], FORCE_START + 0.005 * f_d, atol=1e-6)
        assert np.all(col(res, "integral_x") == 0.0)


def test_force_pi_is_stable_against_a_ten_times_stiffer_spring(model):
    """10 kN/m, the plant's own external-force path (h_e held over the 1 ms period)."""
    res = force_run(model, {"variant": "PI"}, k=10 * KE, t_end=3.0, fold_wrench=False)
    f = res["h"][:, 0]
    assert f[-1] == pytest.approx(F_D[0], abs=1e-3)
    assert np.ptp(f[-500:]) < 1e-3                                       # settled, no limit cycle
    assert not res["saturations"].any()


def test_force_control_c_f_sign(model):
    """C_F >= 0 is the stable sign with f_e = h_e: a spring stiffer than 1/|C_F| makes C_F < 0 a positive
    feedback that throws the end effector off the surface (the gain is forced past the validation)."""
    start = np.array([WALL_X - 0.002, 0.0, 0.35])                      # in contact at -2 N
    good = force_run(model, {"variant": "P"}, k=10 * KE, start=start, t_end=2.0)
    assert good["h"][-1, 0] == pytest.approx(0.005 * 10 * KE * F_D[0] / (1 + 0.005 * 10 * KE), abs=1e-3)
    q0 = model.ik(start, np.zeros(3))
    law = ForceControl(model, {"variant": "P", "origin_mode": "parameter", "origin": ORIGIN})
    law.p["CF"] = -0.005 * np.eye(3)
    bad = simulate(model, law, q0, 2.0, lambda t: References(force=F_D), Spring(0, 1.0, WALL_X, 10 * KE,
                                                                                  (10.0, 10.0, 10.0)))
    assert bad["h"][-1, 0] == 0.0                                       # lost the contact
    assert np.abs(bad["h"][:, 0]).max() > 50.0                          # after a violent kick
    with pytest.raises(ParameterError, match="CF"):
        ForceControl(model, {"CF": -0.005})


def test_force_md_diag_5_slows_the_x_response(model):
    """Figure 5.6: M_d = diag(5, 1, 1) against I: the x rise time (10-90 %) grows, the final force is
    the same."""
    heavy = force_run(model, {"variant": "PI", "Md": [5.0, 1.0, 1.0]}, t_end=3.0)
    light = force_run(model, {"variant": "PI", "Md": 1.0}, t_end=3.0)
    r_heavy, r_light = rise_time(heavy["t"], heavy["x"][:, 0]), rise_time(light["t"], light["x"][:, 0])
    assert r_heavy > 1.25 * r_light
    for res in (heavy, light):
        assert res["h"][-1, 0] == pytest.approx(F_D[0], abs=1e-3)


def test_force_md_off_diagonal_couples_the_axes(model):
    coupled = force_run(model, {"Md": [1.0, 0.5, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 1.0]}, t_end=2.0)
    diagonal = force_run(model, {"Md": 1.0}, t_end=2.0)
    y_c = np.abs(coupled["x"][:, 1] - FORCE_START[1]).max()
    y_d = np.abs(diagonal["x"][:, 1] - FORCE_START[1]).max()
    assert y_c > 1e-3 and y_d < 1e-5                                    # x motion drives y through M_d
    assert np.abs(coupled["x"][:, 2] - FORCE_START[2]).max() < 1e-4    # z is not coupled in this M_d
    assert coupled["h"][-1, 0] == pytest.approx(F_D[0], abs=1e-3)


def _smoothstep(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


def moving_wall(t: float) -> float:
    """The wall retreats 8 cm during [1.5, 2.0] s (contact lost) and comes back during [3, 4] s."""
    return WALL_X - 0.08 * (_smoothstep((t - 1.5) / 0.5) - _smoothstep((t - 3.0) / 1.0))


def test_force_integral_does_not_wind_up_on_contact_loss(model):
    gated = force_run(model, {"variant": "PI"}, wall=moving_wall, t_end=6.0)
    always = force_run(model, {"variant": "PI", "integral_gate": "always"}, wall=moving_wall, t_end=6.0)
    t = gated["t"]
    free = (t > 2.0) & (t < 3.2)
    assert np.all(gated["h"][free, 0] == 0.0)                          # the contact is really lost
    held = col(gated, "integral_x")[free]
    assert np.ptp(held) < 1e-12 and np.all(col(gated, "integral_active")[free] == 0.0)
    after = t > 3.0
    assert gated["h"][after, 0].min() > 1.3 * F_D[0]                   # re-contact: no spike (-2.3 N)
    assert always["h"][after, 0].min() < 2.0 * F_D[0]                  # wound up: -5.8 N
    assert np.abs(col(always, "integral_x")).max() == pytest.approx(0.05, abs=1e-9)  # anti-windup clamp
    for res in (gated, always):
        assert res["h"][-1, 0] == pytest.approx(F_D[0], abs=0.05)


def test_force_integral_unwinds_after_a_bounce_where_the_report_gate_deadlocks(model):
    """M_d = diag(5, 1, 1) against 10 kN/m bounces off on impact with a positive force error in the
    integral: the report's gate (freeze) then holds the end effector off the surface for ever; the
    default gate lets the integral unwind in free space until the contact is back."""
    frozen = force_run(model, {"Md": [5.0, 1.0, 1.0], "integral_gate": "freeze"}, k=10 * KE, t_end=3.0)
    default = force_run(model, {"Md": [5.0, 1.0, 1.0]}, k=10 * KE, t_end=3.0)
    assert np.all(frozen["h"][-1000:, 0] == 0.0)
    assert default["h"][-1, 0] == pytest.approx(F_D[0], abs=0.01)


# --- parallel force/position (section 5.3, figures 5.8, 5.9) ---------------------------------------

PAR_XD = np.array([-0.48, 0.05, 0.40])     # 2 cm inside the wall, 5 cm off in y and z


def parallel_run(model, params, t_end=4.0):
    ref = lambda t: References(cartesian=(PAR_XD, np.zeros(3), np.zeros(3)), force=F_D)  # noqa: E731
    return force_run(model, params, damping=(0.0, 0.0, 0.0), cls=ParallelForcePosition, ref=ref, t_end=t_end)


def test_parallel_force_wins_along_x_position_along_y_z(model):
    res = parallel_run(model, {"variant": "PI"})
    x, f = res["x"][-1], res["h"][-1, :3]
    assert f[0] == pytest.approx(F_D[0], abs=1e-3)                     # x reaches f_d ...
    assert abs(x[0] - PAR_XD[0]) > 0.015                               # ... not x_d
    assert x[0] == pytest.approx(WALL_X + F_D[0] / KE, abs=1e-5)
    np.testing.assert_allclose(x[1:], PAR_XD[1:], atol=1e-4)           # y, z reach x_d
    np.testing.assert_allclose(f[1:], 0.0, atol=1e-9)                  # with zero force
    assert not res["saturations"].any()


def test_parallel_p_variant_static_balance(model):
    cf = 0.005
    res = parallel_run(model, {"variant": "P", "CF": cf})
    predicted = KE * (PAR_XD[0] - WALL_X + cf * F_D[0]) / (1.0 + cf * KE)   # -5 N
    assert res["h"][-1, 0] == pytest.approx(predicted, abs=1e-3)


# --- admittance (section 5.4, figure 5.11) ---------------------------------------------------------

CIRCLE = Circle([-0.47, 0.0, 0.35], 0.05, normal=[1.0, 0.0, 0.0], angular_velocity=2.0, ramp_time=1.0)


def admittance_run(model, env, params=None, t_end=6.0):
    start = CIRCLE.sample(0.0)[0] + np.array([0.02, 0.0, 0.0])        # 1 cm off the wall
    law = Admittance(model, params or {})
    return simulate(model, law, model.ik(start, np.zeros(3)), t_end,
                    lambda t: References(cartesian=CIRCLE.sample(t)), env), law


def test_admittance_in_free_motion_x_t_is_x_d(model):
    res, _ = admittance_run(model, None, t_end=3.0)
    x_d = np.array([CIRCLE.sample(t)[0] for t in res["t"]])
    np.testing.assert_array_equal(cols(res, "x_t"), x_d)               # exactly: z̃ stays 0
    np.testing.assert_array_equal(cols(res, "z"), 0.0)
    assert np.abs(res["x"][res["t"] > 1.0] - x_d[res["t"] > 1.0]).max() < 1e-4   # and the arm tracks it


def test_admittance_in_contact_x_t_follows_its_ode_and_the_arm_tracks_it(model):
    env = Spring(0, +1.0, WALL_X, KE, np.diag([0.0, 10.0, 10.0]))     # spring on x, friction on y, z
    res, law = admittance_run(model, env)
    t = res["t"]
    x_t = cols(res, "x_t")
    x_d = np.array([CIRCLE.sample(s)[0] for s in t])
    z, zd, zdd = integrate_admittance(t, res["h"], law.p["Mt"], law.p["KDt"], law.p["KPt"])
    np.testing.assert_allclose(x_t, x_d - z, atol=1e-12)               # the separately integrated ODE
    np.testing.assert_allclose(cols(res, "xd_t"), np.array([CIRCLE.sample(s)[1] for s in t]) - zd, atol=1e-12)
    # the ODE holds: M_t z̈ + K_Dt ż + K_Pt z = h_e
    resid = zdd @ law.p["Mt"].T + zd @ law.p["KDt"].T + z @ law.p["KPt"].T - res["h"][:, :3]
    assert np.abs(resid).max() < 1e-9
    # it deviates: at rest along x, K_Pt z̃ = h_e = k_e (x_t − x_s): z̃_x = k_e (x_d − x_s)/(K_Pt + k_e)
    kpt = law.p["KPt"][0, 0]
    late = t > 4.0
    assert z[late, 0].mean() == pytest.approx(KE * (x_d[0, 0] - WALL_X) / (kpt + KE), rel=1e-3)
    assert np.all(x_t[late, 0] > x_d[late, 0])                         # x_t yields to the free side
    assert np.abs(res["h"][late, 0]).max() > 3.0 and np.abs(z[late, 1:]).max() > 1e-3  # friction drags x_t
    # the arm tracks the compliant frame, not x_d
    assert np.abs(res["x"][t > 1.0] - x_t[t > 1.0]).max() < 1e-4
    assert np.abs(res["x"][late, 0] - x_d[late, 0]).min() > 5e-3
    assert not res["saturations"].any()


def test_admittance_ode_integrator_matches_the_closed_form_step_response():
    """integrate_admittance against the exact spring-damper step: M z̈ + D ż + K z = h (ζ = 1)."""
    t = np.arange(0.0, 1.0, 1e-4)
    h = np.tile([5.0, 0.0, -3.0], (t.size, 1))
    z, _, _ = integrate_admittance(t, h, 1.0, 2 * np.sqrt(500.0), 500.0)
    w = np.sqrt(500.0)
    exact = (1 - np.exp(-w * t) * (1 + w * t))[:, None] * np.array([5.0, 0.0, -3.0]) / 500.0
    assert np.abs(z - exact).max() < 2e-3 * 5.0 / 500.0


def test_admittance_sign_x_t_yields_along_the_environment_force(model):
    """One step with a constant h_e = [-3, 0, 0] (pushing along -x): x_t moves along +x (away)."""
    law = Admittance(model)
    q = model.ik(np.array([-0.45, 0.0, 0.35]), np.zeros(3))
    ref = References(cartesian=(np.array([-0.45, 0.0, 0.35]), np.zeros(3), np.zeros(3)))
    for k in range(2000):
        law.compute(k * DT, State(q, np.zeros(3)), ref, np.array([-3.0, 0, 0, 0, 0, 0]))
    assert law.x_t[0] - (-0.45) == pytest.approx(3.0 / law.p["KPt"][0, 0], rel=1e-3)


# --- parameters, inputs, diagnostics ---------------------------------------------------------------

@pytest.mark.parametrize("cls", [Compliance, ForceControl, ParallelForcePosition, Admittance])
def test_parameter_validation_and_diagnostics(model, cls):
    with pytest.raises(ParameterError):
        cls(model, {"KP": -1.0})
    with pytest.raises(ParameterError, match="positive semidefinite"):
        cls(model, {"KD": [1.0, 3.0, 0.0, 3.0, 1.0, 0.0, 0.0, 0.0, 1.0]})
    law = cls(model)
    for spec in cls.PARAMS:
        assert spec.description
        if spec.kind in ("scalar", "matrix") or (spec.kind == "vector" and spec.name not in ("frame_zyz", "origin")):
            assert spec.min is not None and spec.min >= 0.0, spec.name
    q = model.ik(np.array([-0.45, 0.0, 0.35]), np.zeros(3))
    ref = References(cartesian=(np.array([-0.45, 0.0, 0.35]), np.zeros(3), np.zeros(3)), force=F_D)
    tau_none = law.compute(0.0, State(q, np.zeros(3)), ref, None)
    law.reset()
    tau_zero = law.compute(0.0, State(q, np.zeros(3)), ref, np.zeros(6))
    np.testing.assert_array_equal(tau_none, tau_zero)                  # no sensor data yet = zero wrench
    labels, values = law.diagnostics()
    assert len(labels) == len(values) == len(set(labels))
    assert np.all(np.isfinite(values))
    assert "manipulability" in labels


@pytest.mark.parametrize("cls,name", [(ForceControl, "Md"), (ParallelForcePosition, "Md"), (Admittance, "Mt")])
def test_inertia_matrices_must_be_symmetric_positive_definite(model, cls, name):
    for bad, why in (([1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], "symmetric"),
                     ([1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0], "positive definite"),
                     ([0.0, 1.0, 1.0], "positive definite")):
        with pytest.raises(ParameterError, match=why):
            cls(model, {name: bad})
    law = cls(model, {name: [2.0, 1.0, 1.0]})
    with pytest.raises(ParameterError, match="positive definite"):
        law.check_param(name, [1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    with pytest.raises(ParameterError):
        law.set_param(name, [1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(law.p[name], np.diag([2.0, 1.0, 1.0]))   # unchanged
    law.set_param(name, [1.0, 0.2, 0.0, 0.2, 1.0, 0.0, 0.0, 0.0, 1.0])


def test_force_control_choices_and_limits(model):
    with pytest.raises(ParameterError, match="variant"):
        ForceControl(model, {"variant": "PID"})
    with pytest.raises(ParameterError, match="integral_gate"):
        ForceControl(model, {"integral_gate": "sometimes"})
    with pytest.raises(ParameterError, match="CI"):
        ForceControl(model, {"CI": [0.01, -0.01, 0.0]})
    with pytest.raises(ParameterError, match="contact_threshold"):
        ForceControl(model, {"contact_threshold": -1.0})
    law = ForceControl(model, {"CI": 0.1, "integral_limit": 0.05})
    law.integral = np.array([1.0, -1.0, 0.2])
    law.set_param("integral_limit", 0.01)                               # re-clamps the held integral
    np.testing.assert_allclose(law.p["CI"] @ law.integral, [0.01, -0.01, 0.01])


def test_jt_h_e_compensation(model):
    """τ(with compensation) − τ(without) = Jᵀ h_e, the full geometric Jacobian (same state, same h_e)."""
    q = model.ik(np.array([-0.45, 0.0, 0.35]), np.zeros(3))
    qd = np.array([0.1, -0.05, 0.2])
    h = np.array([-2.0, 0.5, 1.0, 0.0, 0.0, 0.0])
    J = model.jacobian(q)
    ref = References(cartesian=(model.ee_position(q), np.zeros(3), np.zeros(3)), force=np.zeros(3))
    for cls in (ForceControl, ParallelForcePosition, Admittance):
        with_comp = cls(model).compute(0.0, State(q, qd), ref, h)
        without = cls(model, {"wrench_compensation": False}).compute(0.0, State(q, qd), ref, h)
        np.testing.assert_allclose(with_comp - without, J.T @ h, atol=1e-10)
