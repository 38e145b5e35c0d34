"""Experiment metrics for the task-space scenarios (see rpr_sim.tools.experiments): sections 4 and 5.

Each function takes (data: RunData, scenario: Scenario, options: dict) and returns a JSON-able dict
that rpr-report writes under ``"experiment"`` in metrics.json; the scenario tests assert on it.

Conventions (rpr_interfaces.topics): ``data.ee_wrench`` is h_e, the force the end effector exerts ON
the environment (the convention of f_d); ``data.contact_wrench`` is the environment's force on the end
effector (= −h_e, what the report plots). Errors are reference − actual. The controller's own
diagnostics (``data.controller``, labels + values) give the quantities only the law knows (x̃ in the
desired frame, K_P x̃, the integral, the compliant frame x_t).

Options common to several experiments: ``window`` (s, the tail averaged for steady-state values,
default the scenario's steady_state_window), ``transient`` (s, when the transient is over).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from rpr_sim.tools.experiments.metrics import settling_time

AXES = ("x", "y", "z")


# --- helpers ----------------------------------------------------------------------------------------

def _f(x: Any) -> Any:
    """JSON-able: numpy scalars and arrays to floats and lists (NaN stays NaN)."""
    if isinstance(x, dict):
        return {k: _f(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_f(v) for v in x]
    if isinstance(x, np.ndarray):
        return _f(x.tolist())
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x)
    return x


def _xyz(v: Any) -> dict[str, float]:
    return {a: float(v[i]) for i, a in enumerate(AXES)}


def column(data, label: str) -> np.ndarray:
    """One diagnostics series of /controller/state by label (KeyError naming the known labels)."""
    if data.controller is None:
        raise KeyError(f"the bag has no /controller/state (needed for '{label}')")
    labels = data.controller.labels
    if label not in labels:
        raise KeyError(f"/controller/state has no '{label}' (labels: {', '.join(labels)})")
    return data.controller.values[:, labels.index(label)]


def columns(data, prefix: str) -> np.ndarray:
    """The (N, 3) diagnostics <prefix>_x, _y, _z."""
    return np.column_stack([column(data, f"{prefix}_{a}") for a in AXES])


def law_params(sc) -> dict[str, Any]:
    """The controller's parameters as the law coerced them (matrices 3x3, defaults filled in)."""
    from rpr_controllers.base import load_law
    from rpr_sim.model import load_robot

    return dict(load_law(sc.scheme)(load_robot(sc.controller_robot), sc.controller_params).p)


def reference(sc, kind: str):
    """The scenario's reference of this kind, rebuilt (analytic derivatives), or None."""
    from rpr_sim.model import load_robot
    from rpr_sim.world.trajectories import reference_from_config

    if kind not in sc.references:
        return None
    dim = load_robot(sc.robot).nq if kind == "joint" else 3
    return reference_from_config(sc.section("reference").section(kind), kind, dim)


def sample(ref, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows = [ref.sample(float(s)) for s in t]
    return tuple(np.array([r[i] for r in rows]) for i in range(3))  # type: ignore[return-value]


def environment(sc):
    """The scenario's contact model, or None in free space."""
    from rpr_sim.world.contact import contact_from_config

    return None if sc.free_space else contact_from_config(sc.contact_section())


def window_of(sc, options: dict[str, Any]) -> float:
    return float(options.get("window", sc.metrics.get("steady_state_window", 1.0)))


def tail_mean(t: np.ndarray, v: np.ndarray, t_end: float, window: float) -> np.ndarray:
    """Mean of v over [t_end − window, t_end] (NaN rows ignored)."""
    m = (t >= t_end - window - 1e-12) & (t <= t_end + 1e-12)
    return np.nanmean(v[m], axis=0)


def index_at(t: np.ndarray, time: float) -> int:
    """The last sample at or before ``time``."""
    return int(max(0, np.searchsorted(t, time + 1e-9, side="right") - 1))


def rise_time(t: np.ndarray, s: np.ndarray, lo: float = 0.1, hi: float = 0.9) -> float:
    """10 %-90 % rise time of the change from s[0] to s[-1] (NaN if there is no change)."""
    span = float(s[-1] - s[0])
    if abs(span) < 1e-12:
        return math.nan
    u = (s - s[0]) / span
    i_lo, i_hi = int(np.argmax(u >= lo)), int(np.argmax(u >= hi))
    return float(t[i_hi] - t[i_lo])


def _finite(*arrays: np.ndarray | None) -> bool:
    return all(a is None or bool(np.all(np.isfinite(a[~np.isnan(a).all(axis=-1)] if a.ndim > 1 else a)))
               for a in arrays)


def _efforts(data, sc) -> dict[str, Any]:
    from rpr_sim.model import load_robot

    limit = np.asarray(sc.plant["effort_limit"], dtype=float)
    cmd = data.command if data.command is not None else data.effort
    peak = np.nanmax(np.abs(cmd), axis=0)
    return {"max_abs_effort": peak.tolist(), "effort_limit": limit.tolist(),
            "effort_fraction_of_limit": (peak / limit).tolist(),
            "saturated_steps": int(np.sum(np.any(np.abs(cmd) >= limit * (1 - 1e-12), axis=1))),
            "joint_names": load_robot(sc.robot).joint_names}


# --- section 4.1: operational-space PD + gravity -----------------------------------------------------

def op_steady_state(data, sc, options: dict[str, Any]) -> dict[str, Any]:
    """Set-point regulation (figure 4.2): final error, per-axis settling to ``tolerance`` (m), and the
    poles of eq 4.1 linearised at the goal with the Cartesian axis each mode mostly moves (why some axes
    converge slowly: the operational-space inertia differs by orders of magnitude between directions)."""
    from rpr_controllers.op_pd_gravity import linearised_modes
    from rpr_sim.model import load_robot

    tol = float(options.get("tolerance", 1e-3))
    e = data.cart_ref - data.ee
    t = data.t
    model = load_robot(sc.controller_robot)
    p = law_params(sc)
    goal = data.cart_ref[-1]
    q_goal = model.ik(goal, q_hint=data.q[-1])
    poles, dirs = linearised_modes(model, q_goal, p["KP"], p["KD"])
    modes = []
    seen: set[tuple[float, float]] = set()
    for w, d in zip(poles, dirs, strict=True):
        key = (round(float(w.real), 6), round(abs(float(w.imag)), 6))
        if key in seen:           # one entry per complex pair
            continue
        seen.add(key)
        modes.append({"real": float(w.real), "imag": abs(float(w.imag)), "axis": AXES[int(np.argmax(d))],
                      "direction": [float(x) for x in d],
                      "time_constant": -1.0 / float(w.real) if w.real < 0 else math.inf})
    settle = {a: settling_time(t, e[:, i], tol) for i, a in enumerate(AXES)}
    J = model.position_jacobian(q_goal)
    Lam = np.linalg.inv(J @ np.linalg.inv(model.mass_matrix(q_goal)) @ J.T)   # operational-space inertia
    return _f({
        "tolerance": tol,
        "final_error": _xyz(e[-1]),
        "final_error_norm": float(np.linalg.norm(e[-1])),
        "initial_error_norm": float(np.linalg.norm(e[0])),
        "settling_time": settle,
        "slowest_axis": max(settle, key=lambda a: (np.nan_to_num(settle[a], nan=np.inf))),
        "modes": modes,            # slowest first
        "operational_space_inertia_diag": _xyz(np.diag(Lam)),
        "operational_space_inertia_eigenvalues": np.linalg.eigvalsh(Lam).tolist(),
        "manipulability_min": float(np.nanmin(column(data, "manipulability"))),
        **_efforts(data, sc),
    })


# --- section 4.2: operational-space inverse dynamics -------------------------------------------------

def op_tracking_ode(data, sc, options: dict[str, Any]) -> dict[str, Any]:
    """Tracking against the equivalent double integrator (figure 4.5) and the lag check (figure 4.4).

    The closed-form error e(t) of ë + K_D ė + K_P e = 0 from the measured x̃(0), x̃̇(0)
    (``rpr_controllers.error_dynamics.error_ode_solution``, per axis) is compared with the recorded
    x_d − x_e up to ``ode_window`` (s). After ``transient`` (s): the residual |x_d − x_e| and the time lag
    τ of the actual curve behind the reference, the least-squares fit of x_e(t) ≈ x_d(t − τ),
    τ = Σ (x_d − x_e)·ẋ_d / Σ |ẋ_d|² (ẋ_d analytic). The report saw a visible lag; here τ ≈ 0.
    """
    from rpr_controllers.error_dynamics import error_ode_solution

    t = data.t
    e = data.cart_ref - data.ee
    p = law_params(sc)
    kp, kd = np.diag(p["KP"]), np.diag(p["KD"])
    e0 = columns(data, "error")[0]
    ed0 = columns(data, "error_rate")[0]
    e_ode, _ = error_ode_solution(t, e0, ed0, kp, kd)
    ode_window = float(options.get("ode_window", 1.5))
    transient = float(options.get("transient", 2.0))
    w = t <= ode_window + 1e-12
    dev = np.abs(e[w] - e_ode[w])
    after = t >= transient - 1e-12
    ref = reference(sc, "cartesian")
    _, v_d, a_d = sample(ref, t[after])
    de = e[after]
    lag = float(np.sum(de * v_d) / np.sum(v_d * v_d))
    resid_after_lag = de - lag * v_d
    speed = np.linalg.norm(v_d, axis=1)
    return _f({
        "ode_window": ode_window,
        "initial_error": _xyz(e0),
        "initial_error_rate": _xyz(ed0),
        "ode_max_deviation": float(dev.max()),
        "ode_max_deviation_axis": {a: float(dev[:, i].max()) for i, a in enumerate(AXES)},
        "max_error_in_ode_window": float(np.abs(e[w]).max()),
        "transient": transient,
        "residual_max_after_transient": float(np.linalg.norm(de, axis=1).max()),
        "residual_max_axis_after_transient": {a: float(np.abs(de[:, i]).max()) for i, a in enumerate(AXES)},
        "lag_s": lag,
        "lag_fit_residual_max": float(np.linalg.norm(resid_after_lag, axis=1).max()),
        "reference_speed_max_after_transient": float(speed.max()),
        "reference_acceleration_max_after_transient": float(np.linalg.norm(a_d, axis=1).max()),
        "period": sc.period,
        **_efforts(data, sc),
    })


def singularity(data, sc, options: dict[str, Any]) -> dict[str, Any]:
    """Driving toward a singular configuration: bounded torques, a finite state, the manipulability
    and DLS damping published on /controller/state, and where the arm stops relative to the final
    reference (``target``: the reference's final value)."""
    from rpr_sim.model import load_robot

    model = load_robot(sc.robot)
    man = column(data, "manipulability")
    out: dict[str, Any] = {
        "finite_state": _finite(data.q, data.qd, data.ee, data.command),
        "manipulability_start": float(man[0]),
        "manipulability_min": float(np.nanmin(man)),
        "manipulability_final": float(man[-1]),
        "final_position": _xyz(data.ee[-1]),
        "final_reference": _xyz(data.cart_ref[-1]),
        "final_distance_to_reference": float(np.linalg.norm(data.cart_ref[-1] - data.ee[-1])),
        "max_abs_qd": np.nanmax(np.abs(data.qd), axis=0).tolist(),
        "velocity_limit": model.velocity_limit.tolist(),
        "q_final": data.q[-1].tolist(),
        "within_joint_limits": bool(np.all((data.q >= model.lower - 1e-6) & (data.q <= model.upper + 1e-6))),
        "max_abs_y": float(np.nanmax(np.abs(data.ee[:, 1]))),
        "l3": float(model.lengths["l3"]),
        **_efforts(data, sc),
    }
    labels = data.controller.labels if data.controller is not None else []
    if "sigma_min" in labels:
        out["sigma_min_min"] = float(np.nanmin(column(data, "sigma_min")))
        damp = column(data, "damping")
        out["damping_max"] = float(np.nanmax(damp))
        out["damped_steps"] = int(np.sum(damp > 0.0))
        p = law_params(sc)
        from rpr_controllers.task_space import dls_gain_bound

        out["dls_gain_bound"] = dls_gain_bound(p["sigma_threshold"], p["damping_max"])
    return _f(out)


# --- section 5.1: compliance control -----------------------------------------------------------------

def compliance_equilibrium(data, sc, options: dict[str, Any]) -> dict[str, Any]:
    """Equilibria of compliance control (figure 5.3) at the end of each setpoint phase (``times``, s).

    At each: h_e (from /ee_wrench), the law's K_P x̃ and x̃ in the desired frame, the spring force
    k_e δ n at the measured penetration δ (h_e convention: −k_e δ n), the predicted penetration
    k_p δ_d / (k_p + k_e) along the normal (δ_d the desired point's depth), and the environment's force
    on the end effector (/contact_wrench, what the report plots). Then the ratio of the forces of the
    last and first phases against the ratio of the desired depths. In free space the spring terms are 0.
    """
    t = data.t
    times = [float(x) for x in options.get("times", [t[-1]])]
    window = window_of(sc, options)
    env = environment(sc)
    p = law_params(sc)
    ref = reference(sc, "cartesian")
    pred = columns(data, "force_pred_d")
    meas = columns(data, "force_meas_d")
    err = columns(data, "error_d")
    phases = []
    for time in times:
        i = index_at(t, time)
        he = tail_mean(t, data.ee_wrench[:, :3], t[i], window)
        x = data.ee[i]
        x_d = ref.sample(float(t[i]))[0]
        ph: dict[str, Any] = {
            "time": float(t[i]),
            "x_d": _xyz(x_d), "x": _xyz(x),
            "h_e": _xyz(he),
            "kp_error_d": _xyz(pred[i]),
            "error_d": _xyz(err[i]),
            "force_meas_d": _xyz(meas[i]),
            "max_abs_kp_error_minus_h_e": float(np.abs(pred[i] - meas[i]).max()),
            "drift_in_window": float(np.ptp(data.ee_wrench[(t >= t[i] - window) & (t <= t[i]), :3], axis=0).max()),
        }
        if data.contact_wrench is not None:
            ph["environment_on_ee"] = _xyz(tail_mean(t, data.contact_wrench[:, :3], t[i], window))
        if env is not None:
            n = env.normal
            depth = float(env.penetration(x))
            depth_d = float(env.penetration(x_d))
            kp_n = float(n @ p["KP"] @ n)
            spring = -env.stiffness * max(depth, 0.0) * n          # h_e convention
            ph.update({
                "penetration": depth, "desired_depth": depth_d,
                "predicted_penetration": kp_n * depth_d / (kp_n + env.stiffness) if depth_d > 0 else 0.0,
                "spring_force_at_penetration": _xyz(spring),
                "max_abs_h_e_minus_spring": float(np.abs(data.ee_wrench[i, :3] - spring).max()),
                "max_abs_kp_error_minus_spring": float(np.abs(pred[i] - spring).max()),
                "normal_force": float(he @ n),
            })
        phases.append(ph)
    out: dict[str, Any] = {"phases": phases, "max_abs_error_d_final": float(np.abs(err[-1]).max()),
                           "max_abs_h_e_whole_run": float(np.nanmax(np.abs(data.ee_wrench[:, :3])))}
    if env is not None:
        out["min_clearance"] = float(min(-env.penetration(x) for x in data.ee))   # < 0: it was in contact
    if env is not None and len(phases) >= 2:
        f0, f1 = phases[0]["normal_force"], phases[-1]["normal_force"]
        out["force_ratio"] = f1 / f0 if f0 != 0 else math.nan
        d0, d1 = phases[0]["desired_depth"], phases[-1]["desired_depth"]
        out["desired_depth_ratio"] = d1 / d0 if d0 != 0 else math.nan
    return _f(out)


# --- section 5.2: direct force control ---------------------------------------------------------------

def force_regulation(data, sc, options: dict[str, Any]) -> dict[str, Any]:
    """Force regulation along the environment's normal (figures 5.5, 5.6).

    Along the wall normal n (the scenario's environment): the final h_e, the force error, the end
    position, the 10-90 % rise times of the position along ``axis`` and of the force, the impact peak
    (the extreme of h_e,axis), how far the other axes moved from the start (M_d coupling), and the
    predictions: PI, x = surface − |f_d|/k_e along n; P, the static balance
    f_n = k_e (n·x_0 − offset + C_F f_d,n) / (1 + C_F k_e) with x_0 the origin x_f is measured from.
    """
    t = data.t
    axis = int(options.get("axis", 0))
    window = window_of(sc, options)
    env = environment(sc)
    p = law_params(sc)
    f_d = data.force_ref[-1]
    he = data.ee_wrench[:, :3]
    f_end = tail_mean(t, he, t[-1], window)
    x = data.ee
    out: dict[str, Any] = {
        "axis": AXES[axis],
        "variant": p["variant"],
        "f_d": _xyz(f_d),
        "final_force": _xyz(f_end),
        "final_force_error": _xyz(f_d - f_end),
        "final_position": _xyz(x[-1]),
        "force_ptp_in_window": float(np.ptp(he[t >= t[-1] - window, axis])),
        "rise_time_position": rise_time(t, x[:, axis]),
        "rise_time_force": rise_time(t, he[:, axis]),
        "impact_peak_force": float(he[np.nanargmax(np.abs(he[:, axis])), axis]),
        "max_abs_deviation_from_start": {a: float(np.nanmax(np.abs(x[:, i] - x[0, i])))
                                          for i, a in enumerate(AXES)},
        "final_deviation_from_start": {a: float(x[-1, i] - x[0, i]) for i, a in enumerate(AXES)},
        "max_abs_other_forces": float(np.nanmax(np.abs(np.delete(he, axis, axis=1)))),
        "first_contact_time": float(t[np.argmax(np.linalg.norm(he, axis=1) > 0)]) if np.any(he) else math.nan,
        "substeps": sc.substeps, "dt": sc.dt,
        **_efforts(data, sc),
    }
    labels = data.controller.labels if data.controller is not None else []
    if "integral_x" in labels:
        out["final_integral"] = _xyz(columns(data, "integral")[-1])
    if env is not None:
        n = env.normal
        k = env.stiffness
        origin = np.asarray(p["origin"], float) if p.get("origin_mode") == "parameter" else x[0]
        cf = float(n @ p["CF"] @ n)
        fdn = float(f_d @ n)
        out["surface_offset"] = env.offset
        out["stiffness"] = k
        depth_pi = max(-fdn, 0.0) / k if k > 0 else math.nan     # PI: k_e δ = |f_d| along n
        out["predicted_penetration_pi"] = depth_pi
        out["predicted_position_pi"] = _xyz(x[-1] + (env.penetration(x[-1]) - depth_pi) * n)
        out["predicted_force_p"] = k * (float(n @ origin) - env.offset + cf * fdn) / (1.0 + cf * k) if k > 0 \
            else math.nan
        out["final_penetration"] = float(env.penetration(x[-1]))
    return _f(out)


def force_recontact(data, sc, options: dict[str, Any]) -> dict[str, Any]:
    """Contact loss and re-contact (issue 6 item 6). ``free``: [t0, t1] (s), an interval in which the
    reference takes the end effector off the surface. Reports: whether the contact was really lost,
    how the integral behaved there (C_I ∫ at the interval's ends, its largest magnitude), the impact
    peaks of the first contact (before t0) and of the re-contact (after t1), and the final force.
    ``integral`` is the law's C_I ∫ (diagnostics integral_<axis>, m)."""
    t = data.t
    axis = int(options.get("axis", 0))
    t0, t1 = (float(v) for v in options["free"])
    he = data.ee_wrench[:, axis]
    integ = column(data, f"integral_{AXES[axis]}")
    before, free, after = t < t0, (t >= t0) & (t <= t1), t > t1
    lost = np.nonzero(free & (np.abs(he) == 0.0))[0]
    window = window_of(sc, options)
    return _f({
        "free": [t0, t1],
        "contact_lost": bool(lost.size > 0),
        "contact_lost_at": float(t[lost[0]]) if lost.size else math.nan,
        "free_steps_without_force": int(lost.size),
        "integral_at_loss": float(integ[lost[0]]) if lost.size else math.nan,
        "integral_at_t1": float(integ[index_at(t, t1)]),
        "integral_max_abs_free": float(np.abs(integ[free]).max()),
        "integral_max_abs_out_of_contact": float(np.abs(integ[lost]).max()) if lost.size else math.nan,
        # > 0: |C_I ∫| grew while out of contact (wind-up); <= 0: it held or unwound
        "integral_growth_out_of_contact": float(np.abs(integ[lost]).max() - abs(integ[lost[0]])) if lost.size
        else math.nan,
        "integral_max_abs_before": float(np.abs(integ[before]).max()),
        "peak_force_first_contact": float(he[before][np.argmax(np.abs(he[before]))]),
        "peak_force_recontact": float(he[after][np.argmax(np.abs(he[after]))]),
        "final_force": float(tail_mean(t, he, t[-1], window)),
        "f_d": float(data.force_ref[-1, axis]),
        **_efforts(data, sc),
    })


# --- section 5.3: parallel force/position ------------------------------------------------------------

def parallel(data, sc, options: dict[str, Any]) -> dict[str, Any]:
    """Parallel force/position (figures 5.8, 5.9): along the wall normal the force reaches f_d and the
    position does not reach x_d; along the other axes x_e reaches x_d with zero force."""
    t = data.t
    axis = int(options.get("axis", 0))
    window = window_of(sc, options)
    env = environment(sc)
    x_d = data.cart_ref[-1]
    x = tail_mean(t, data.ee, t[-1], window)
    f = tail_mean(t, data.ee_wrench[:, :3], t[-1], window)
    others = [i for i in range(3) if i != axis]
    out: dict[str, Any] = {
        "axis": AXES[axis],
        "x_d": _xyz(x_d), "final_position": _xyz(x), "final_force": _xyz(f),
        "f_d": _xyz(data.force_ref[-1]),
        "force_error_along_axis": float(data.force_ref[-1, axis] - f[axis]),
        "position_error_along_axis": float(x_d[axis] - x[axis]),
        "max_abs_position_error_other_axes": float(np.abs(x_d[others] - x[others]).max()),
        "max_abs_force_other_axes": float(np.abs(f[others]).max()),
        "max_abs_force_other_axes_whole_run": float(np.nanmax(np.abs(data.ee_wrench[:, others]))),
        "impact_peak_force": float(data.ee_wrench[np.nanargmax(np.abs(data.ee_wrench[:, axis])), axis]),
        **_efforts(data, sc),
    }
    if env is not None and env.stiffness > 0:
        n = env.normal
        fdn = float(data.force_ref[-1] @ n)
        out["predicted_position_along_axis"] = float(env.offset * n[axis] - max(-fdn, 0.0) / env.stiffness
                                                     * n[axis])
    return _f(out)


# --- section 5.4: admittance -------------------------------------------------------------------------

def admittance(data, sc, options: dict[str, Any]) -> dict[str, Any]:
    """Admittance control (figure 5.11).

    - free motion: every sample before the first measured wrench, max |x_t − x_d| (0: z̃ stays 0);
    - in contact: the admittance ODE M_t z̃̈ + K_Dt z̃̇ + K_Pt z̃ = h_e integrated separately from the
      recorded h_e (task_space.integrate_admittance), max |x_t − (x_d − z̃)| over the run; z̃_x and
      h_e,x averaged after ``transient`` against the static prediction along the wall normal,
      z̃_n = k_e (x_d − surface)_n / (K_Pt + k_e) (a spring in series with K_Pt);
    - tracking: max |x_e − x_t| after ``transient``, and max |x_e − x_d| there (the arm does not follow
      x_d in contact).
    """
    from rpr_controllers.task_space import integrate_admittance

    t = data.t
    p = law_params(sc)
    transient = float(options.get("transient", 1.0))
    x_t = columns(data, "x_t")
    z_law = columns(data, "z")
    x_d = data.cart_ref
    he = data.ee_wrench[:, :3]
    contact = np.linalg.norm(he, axis=1) > 0.0
    first = int(np.argmax(contact)) if contact.any() else t.size
    z, _, _ = integrate_admittance(t, he, p["Mt"], p["KDt"], p["KPt"])
    late = t >= transient - 1e-12
    out: dict[str, Any] = {
        "free_motion_steps": first,
        "free_motion_until": float(t[first - 1]) if first > 0 else 0.0,
        "free_motion_max_abs_x_t_minus_x_d": float(np.abs(x_t[:first] - x_d[:first]).max()) if first else 0.0,
        "ode_max_abs_x_t_minus_xd_minus_z": float(np.abs(x_t - (x_d - z)).max()),
        "ode_max_abs_z_law_minus_z": float(np.abs(z_law - z).max()),
        "transient": transient,
        "tracking_max_abs_x_minus_x_t": float(np.abs(data.ee[late] - x_t[late]).max()),
        "tracking_max_abs_x_minus_x_d": float(np.abs(data.ee[late] - x_d[late]).max()),
        "min_abs_x_minus_x_d_along_normal": math.nan,
        "mean_z_after_transient": _xyz(z[late].mean(axis=0)),
        "mean_force_after_transient": _xyz(he[late].mean(axis=0)),
        "max_abs_z_tangential_after_transient": math.nan,
        **_efforts(data, sc),
    }
    env = environment(sc)
    if env is not None:
        n = env.normal
        kpt = float(n @ p["KPt"] @ n)
        depth_d = np.array([env.penetration(xd) for xd in x_d[late]])
        z_pred = -env.stiffness * depth_d / (kpt + env.stiffness)      # along n (z̃ = x_d − x_t)
        zn = z[late] @ n
        out.update({
            "mean_z_normal": float(zn.mean()), "predicted_z_normal": float(z_pred.mean()),
            "max_abs_z_normal_minus_prediction": float(np.abs(zn - z_pred).max()),
            "mean_force_normal": float((he[late] @ n).mean()),
            "predicted_force_normal": float(kpt * z_pred.mean()),
            "min_abs_x_minus_x_d_along_normal": float(np.abs((data.ee[late] - x_d[late]) @ n).min()),
            "max_abs_z_tangential_after_transient": float(np.abs(z[late] - np.outer(zn, n)).max()),
            "in_contact_fraction_after_transient": float(np.mean(contact[late])),
        })
    return _f(out)


EXPERIMENTS: dict[str, Callable[..., dict[str, Any]]] = {
    "op_steady_state": op_steady_state,
    "op_tracking_ode": op_tracking_ode,
    "singularity": singularity,
    "compliance_equilibrium": compliance_equilibrium,
    "force_regulation": force_regulation,
    "force_recontact": force_recontact,
    "parallel": parallel,
    "admittance": admittance,
}
