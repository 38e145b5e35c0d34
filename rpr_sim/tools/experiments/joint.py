"""Experiment metrics for the joint-space scenarios of section 3 (see rpr_sim.tools.experiments).

Each function takes the run (``rpr_sim.tools.report.RunData``, read back from the bag), the scenario and its
``metrics.options`` and returns a JSON-able dict, written under ``"experiment"`` in metrics.json:

- ``pd_steady_state`` (figure 3.2, eq 3.1): per joint settling time to a band around the set point,
  overshoot, the steady-state error, and what the equilibrium of eq 3.1 predicts for it:
  K_P q̃ = g(q) − ĝ(q) without integral action (ĝ the compensation, 0 when it is off), 0 with it.
- ``inverse_dynamics_ode`` (figure 3.4, eq 3.3): the measured error against the closed-form solution
  of q̃̈ + K_D q̃̇ + K_P q̃ = 0 from the run's own initial error and error rate.
- ``mismatch_bounded`` (figure 3.5): error RMS and max per joint over time windows, and the growth
  from the first window to the last (a persistent, bounded error).
- ``adaptive`` (figures 3.7, 3.8, and the 3-DOF arm, eq 3.4): tracking error early against late, the
  settling of θ̂, ‖θ̂ − θ‖ at the start and the end, Y θ̃ along the trajectory (with the model's
  regressor), and how well the reference excites the parameters (the Gram matrix of Y).

All numbers are computed from the recorded data and the models, never by simulating again. The
controller's parameters are the law's own (coerced) values, so defaults count as they do in the run.
Pure numpy + the model: never imports rclpy.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from rpr_sim.tools.experiments.metrics import settling_time

__all__ = ["EXPERIMENTS", "adaptive", "inverse_dynamics_ode", "mismatch_bounded", "pd_steady_state"]


# --- helpers ---------------------------------------------------------------------------------------

def _law(scenario: Any):
    """The scenario's law, built as the run built it (so the parameters are the coerced ones)."""
    from rpr_controllers.base import load_law
    from rpr_sim.model import load_robot

    return load_law(scenario.scheme)(load_robot(scenario.controller_robot), scenario.controller_params)


def _plant(scenario: Any):
    from rpr_sim.model import load_robot

    return load_robot(scenario.robot)


def _floats(x: Any) -> list[float]:
    return [float(v) for v in np.asarray(x, dtype=float).reshape(-1)]


def _per_joint(names: list[str], **columns: Any) -> dict[str, dict[str, float]]:
    """{joint: {key: value}} from per-joint columns."""
    out: dict[str, dict[str, float]] = {}
    for i, n in enumerate(names):
        out[n] = {k: float(np.asarray(v, dtype=float).reshape(-1)[i]) for k, v in columns.items()}
    return out


def _window(t: np.ndarray, w: Any) -> np.ndarray:
    """Mask of t0 <= t <= t1 for w = [t0, t1]; a negative bound counts back from the end of the run."""
    t0, t1 = (float(x) for x in w)
    end = float(t[-1])
    t0 = end + t0 if t0 < 0 else t0
    t1 = end + t1 if t1 < 0 or (t1 == 0 and t0 < 0) else t1
    mask = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    if not mask.any():
        raise ValueError(f"window {list(w)} holds no samples of a run of {end:g} s")
    return mask


def _rms(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(x[mask] ** 2, axis=0))


def _joint_error(data: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t, q̃ = q_d − q and q̃̇ = q̇_d − q̇ on the samples that have a reference."""
    if data.joint_ref is None:
        raise ValueError("the run has no /joint_reference")
    ok = ~np.isnan(data.joint_ref).any(axis=1)
    e = data.joint_ref[ok] - data.q[ok]
    ed = data.joint_ref_vel[ok] - data.qd[ok]
    return data.t[ok], e, ed


def _saturation(data: Any, scenario: Any) -> dict[str, Any]:
    """Whether the command reached the effort limits (the controller clamps there)."""
    limit = np.asarray(_law(scenario).model.effort_limit, dtype=float)
    peak = np.nanmax(np.abs(data.command), axis=0) if data.command is not None else np.zeros(limit.size)
    return {"max_abs_effort": _floats(peak), "effort_limit": _floats(limit),
            "saturated": bool(np.any(peak >= limit * (1.0 - 1e-12)))}


def _controller_columns(data: Any, labels: list[str]) -> np.ndarray:
    """The /controller/state columns with these labels (N, len(labels))."""
    if data.controller is None:
        raise ValueError("the run has no /controller/state")
    index = {lab: i for i, lab in enumerate(data.controller.labels)}
    missing = [lab for lab in labels if lab not in index]
    if missing:
        raise ValueError(f"/controller/state has no '{missing[0]}' (has {', '.join(data.controller.labels)})")
    return data.controller.values[:, [index[lab] for lab in labels]]


# --- PD + gravity compensation (figure 3.2, eq 3.1) ------------------------------------------------

def _equilibrium_error(KP: np.ndarray, residual: Callable[[np.ndarray], np.ndarray], q_d: np.ndarray,
                       iterations: int = 200) -> tuple[np.ndarray, float]:
    """Solve K_P q̃ = r(q_d − q̃) for q̃ by fixed-point iteration; returns q̃ and the final |update|."""
    e = np.zeros_like(q_d)
    step = math.inf
    for _ in range(iterations):
        new = residual(q_d - e) / KP
        step = float(np.abs(new - e).max())
        e = new
        if step < 1e-14:
            break
    return e, step


def pd_steady_state(data: Any, scenario: Any, options: dict[str, Any]) -> dict[str, Any]:
    """Set-point regulation with eq 3.1: settling, overshoot, and the steady state against its prediction.

    options: ``settle_fraction`` (0.02): the settling band, as a fraction of each joint's step, around
    the set point (``settling_time``) and around the run's own final value (``settling_time_to_final``).

    Prediction: at an equilibrium (q̇ = 0) of τ = K_P q̃ − K_D q̇ + ĝ(q) the plant needs τ = g(q), so
    K_P q̃ = g(q) − ĝ(q), with ĝ the controller's compensation (its model's g, or 0 when it is off).
    It is solved (``predicted_steady_state_error``) for q = q_d − q̃, and evaluated at the run's final q
    (``predicted_at_final_q``). With the integral action on, any constant offset is integrated away,
    so the prediction is 0 while the integral is not clamped by the anti-windup (``integral_clamped``).
    ``equilibrium_residual`` = K_P q̃ + K_I ∫q̃ − (g − ĝ)(q) at the steady state (N m, N): ~0 at rest.
    """
    law = _law(scenario)
    plant = _plant(scenario)
    p = law.p
    t, e, _ = _joint_error(data)
    q = data.q[~np.isnan(data.joint_ref).any(axis=1)]
    target = data.joint_ref[0]
    if np.ptp(data.joint_ref[~np.isnan(data.joint_ref).any(axis=1)], axis=0).max() > 1e-12:
        raise ValueError("pd_steady_state needs a set-point reference")
    start = q[0]
    step = target - start
    frac = float(options.get("settle_fraction", 0.02))
    band = frac * np.maximum(np.abs(step), 1e-9)
    window = float(scenario.metrics.get("steady_state_window", 1.0))
    tail = t >= t[-1] - window
    e_ss = e[tail].mean(axis=0)
    KP = np.asarray(p["KP"], dtype=float)

    def residual(qq: np.ndarray) -> np.ndarray:
        r = plant.gravity(qq)
        if p["gravity_compensation"]:
            r = r - law.model.gravity(qq)
        return r

    integral_clamped = False
    integral_torque = np.zeros_like(target)  # K_I ∫q̃ at the end of the run
    if p["integral"]:
        cap = p["integral_limit"] * np.asarray(law.model.effort_limit, dtype=float)
        names = [f"integral_{n}" for n in law.model.joint_names]
        final_int = _controller_columns(data, names)[-1]
        integral_torque = p["KI"] * final_int
        integral_clamped = bool(np.any(np.abs(integral_torque) >= cap * (1.0 - 1e-9)))
    if p["integral"] and not integral_clamped:
        predicted = np.zeros_like(target)
        at_final = np.zeros_like(target)
        fixed_point_step = 0.0
    else:
        predicted, fixed_point_step = _equilibrium_error(KP, residual, target)
        at_final = residual(q[-1]) / KP
    overshoot = np.maximum(((q - target) * np.sign(step)).max(axis=0), 0.0) / np.maximum(np.abs(step), 1e-12)
    overshoot = np.where(np.abs(step) < 1e-9, 0.0, overshoot)
    settle = np.array([settling_time(t, e[:, i], band[i]) for i in range(e.shape[1])])
    settle_final = np.array([settling_time(t, e[:, i] - e_ss[i], band[i]) for i in range(e.shape[1])])
    qd_tail = np.abs(data.qd[tail]).max(axis=0)
    joints = _per_joint(
        data.joint_names, start=start, target=target, step=step, settle_band=band, settling_time=settle,
        settling_time_to_final=settle_final, overshoot=overshoot, steady_state_error=e_ss,
        steady_state_max_abs=np.abs(e[tail]).max(axis=0), final_error=e[-1],
        predicted_steady_state_error=predicted, predicted_at_final_q=at_final,
        prediction_deviation=np.abs(e_ss - predicted),
        equilibrium_residual=KP * e_ss + integral_torque - residual(target - e_ss),
        integral_torque=integral_torque, steady_state_max_abs_velocity=qd_tail)
    return {
        "gravity_compensation": bool(p["gravity_compensation"]), "integral": bool(p["integral"]),
        "integral_clamped": integral_clamped, "settle_fraction": frac, "joints": joints,
        "settling_time_max": float(np.max(settle)) if not np.isnan(settle).any() else math.nan,
        "overshoot_max": float(np.max(overshoot)),
        "steady_state_max_abs_error": float(np.abs(e[tail]).max()),
        "max_prediction_deviation": float(np.abs(e_ss - predicted).max()),
        "fixed_point_step": fixed_point_step, **_saturation(data, scenario)}


# --- inverse dynamics (figure 3.4, eq 3.3) ---------------------------------------------------------

def inverse_dynamics_ode(data: Any, scenario: Any, options: dict[str, Any]) -> dict[str, Any]:
    """Measured q̃(t) against the exact solution of q̃̈ + K_D q̃̇ + K_P q̃ = 0 from the same q̃(0), q̃̇(0).

    options: ``late_after`` (2.0 s): the error after this time (the transient is over) is reported as
    ``late_max_abs``. The deviation from eq 3.3 with a perfect model is the sampled-data effect: τ is
    computed at t_k and held over the period (zero-order hold), about half a period of delay.
    """
    from rpr_controllers.error_dynamics import damping_cases, error_ode_solution

    law = _law(scenario)
    p = law.p
    t, e, ed = _joint_error(data)
    KP, KD = np.asarray(p["KP"], dtype=float), np.asarray(p["KD"], dtype=float)
    e_ode, ed_ode = error_ode_solution(t - t[0], e[0], ed[0], KP, KD)
    dev = np.abs(e - e_ode)
    dev_rate = np.abs(ed - ed_ode)
    late = t >= float(options.get("late_after", 2.0))
    damping = damping_cases(KP, KD)
    perfect = all(np.all(np.asarray(p[k]) == 1.0) for k in ("B_scale", "C_scale", "g_scale", "friction_scale",
                                                              "mass_scale"))
    joints = _per_joint(data.joint_names, initial_error=e[0], initial_error_rate=ed[0],
                        max_deviation=dev.max(axis=0), max_rate_deviation=dev_rate.max(axis=0),
                        time_of_max_deviation=t[np.argmax(dev, axis=0)],
                        relative_max_deviation=dev.max(axis=0) / np.maximum(np.abs(e).max(axis=0), 1e-15),
                        max_abs_error=np.abs(e).max(axis=0),
                        late_max_abs=np.abs(e[late]).max(axis=0) if late.any() else np.full(e.shape[1], np.nan),
                        zeta=KD / (2.0 * np.sqrt(np.maximum(KP, 1e-300))))
    for n, d in zip(data.joint_names, damping, strict=True):
        joints[n]["damping"] = d  # type: ignore[assignment]
    return {"perfect_model": perfect, "KP": _floats(KP), "KD": _floats(KD), "period": scenario.period,
            "max_deviation": _floats(dev.max(axis=0)), "joints": joints, **_saturation(data, scenario)}


# --- model mismatch (figure 3.5) -------------------------------------------------------------------

def mismatch_bounded(data: Any, scenario: Any, options: dict[str, Any]) -> dict[str, Any]:
    """Error RMS and max |q̃| per joint over windows: a wrong model leaves a persistent, bounded error.

    options: ``windows`` ([[0, T/2], [T/2, T]]): [t0, t1] pairs (s; negative counts from the end).
    ``growth`` is max |q̃| over the last window divided by that over the first (<= 1: not growing).
    """
    t, e, ed = _joint_error(data)
    T = float(t[-1])
    windows = options.get("windows") or [[0.0, T / 2.0], [T / 2.0, T]]
    out_w = []
    for w in windows:
        m = _window(t, w)
        out_w.append({"window": _floats(w), "rms": _floats(_rms(e, m)), "max_abs": _floats(np.abs(e[m]).max(axis=0)),
                      "rms_rate": _floats(_rms(ed, m))})
    first, last = np.array(out_w[0]["max_abs"]), np.array(out_w[-1]["max_abs"])
    p = _law(scenario).p
    mismatch = {k: _floats(p[k]) for k in ("B_scale", "C_scale", "g_scale", "friction_scale", "mass_scale")
                if k in p}
    return {"mismatch": mismatch, "windows": out_w, "growth": _floats(last / np.maximum(first, 1e-300)),
            "late_rms": out_w[-1]["rms"], "late_rms_norm": float(np.linalg.norm(out_w[-1]["rms"])),
            "max_abs": _floats(np.abs(e).max(axis=0)), **_saturation(data, scenario)}


# --- adaptive control (figures 3.7, 3.8, eq 3.4) ---------------------------------------------------

def _structural_null_space(model: Any, samples: int = 200, seed: int = 0) -> tuple[int, np.ndarray]:
    """The rank of the regressor over random states (any reference), and a basis of its null space:
    the parameter combinations no trajectory can identify (the non-base parameters)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
    rows = [model.regressor(rng.uniform(lo, hi), rng.normal(size=model.nq), rng.normal(size=model.nq),
                            rng.normal(size=model.nq)) for _ in range(samples)]
    _, s, vt = np.linalg.svd(np.vstack(rows))
    rank = int((s > 1e-9 * s[0]).sum())
    return rank, vt[rank:].T


def adaptive(data: Any, scenario: Any, options: dict[str, Any]) -> dict[str, Any]:
    """Slotine-Li runs: does the error go to zero, do the estimates settle, and where do they settle.

    options: ``early`` ([0, 5]) and ``late`` ([-5, 0]) windows (s; negative counts from the end),
    ``stride`` (1): use every stride-th sample for the regressor quantities, ``theta_error_at``: times
    (s) at which ‖θ̂ − θ‖ is reported.

    - tracking: RMS of q̃ and q̃̇ per joint in both windows;
    - settling: ``theta_late_change`` = max over the late window of ‖θ̂(t) − θ̂(T)‖, against the total
      movement ``theta_moved`` = ‖θ̂(T) − θ̂(0)‖;
    - ``theta_error_start``/``end`` = ‖θ̂ − θ‖ with θ the PLANT's parameters (the truth);
    - ``y_theta_error``: RMS over the late window of Y(q, q̇, q̇_r, q̈_r) θ̃(t) (what the wrong estimate
      still costs in torque along the trajectory), against ``y_theta_error_initial``: Y θ̃(0) on the same
      samples. q̈_d comes from the scenario's analytic reference, Λ from the law;
    - excitation: the eigenvalues of the Gram matrix G = mean over the late window of YᵀY (normalised by
      the largest) and the share of θ̃(T) in the eigen-directions with λ < ``weak`` (1e-4) λ_max:
      the estimates can only stop in the directions the reference does not excite;
    - ``structural_rank``: the rank of Y over random states, and the share of θ̃(T) in its null space
      (parameter combinations that no reference can identify: the RPR arm has 16 base parameters of 33).
    """
    from rpr_sim.world.trajectories import reference_from_config

    law = _law(scenario)
    plant = _plant(scenario)
    p = law.p
    t, e, ed = _joint_error(data)
    ok = ~np.isnan(data.joint_ref).any(axis=1)
    q, qd = data.q[ok], data.qd[ok]
    early = _window(t, options.get("early", [0.0, 5.0]))
    late = _window(t, options.get("late", [-5.0, 0.0]))
    names = plant.parameter_names()
    theta_hat = _controller_columns(data, [f"theta_{n}" for n in names])[ok]
    reported_norm = _controller_columns(data, ["theta_error_norm"])[ok, 0]
    theta = plant.parameters()
    err_norm = np.linalg.norm(theta_hat - theta, axis=1)
    moved = float(np.linalg.norm(theta_hat[-1] - theta_hat[0]))
    late_change = float(np.linalg.norm(theta_hat[late] - theta_hat[-1], axis=1).max())

    # the regressor along the run
    stride = max(1, int(options.get("stride", 1)))
    idx = np.arange(0, t.size, stride)
    ref = reference_from_config(scenario.section("reference").section("joint"), "joint", plant.nq)
    lam = np.asarray(p["Lambda"], dtype=float)
    y_err = np.zeros((idx.size, plant.nq))
    y_err0 = np.zeros_like(y_err)
    gram = np.zeros((theta.size, theta.size))
    n_late = 0
    th0_err = theta_hat[0] - theta
    late_idx = late[idx]
    for j, k in enumerate(idx):
        qdd_d = ref.sample(float(t[k]))[2]
        Y = plant.regressor(q[k], qd[k], data.joint_ref_vel[ok][k] + lam * e[k], qdd_d + lam * ed[k])
        y_err[j] = Y @ (theta_hat[k] - theta)
        y_err0[j] = Y @ th0_err
        if late_idx[j]:
            gram += Y.T @ Y
            n_late += 1
    gram /= max(n_late, 1)
    evals, evecs = np.linalg.eigh(gram)
    lmax = float(evals[-1]) if evals[-1] > 0 else 1.0
    weak = float(options.get("weak", 1e-4))
    weak_dirs = evecs[:, evals < weak * lmax]
    th_end = theta_hat[-1] - theta
    share = float(np.linalg.norm(weak_dirs.T @ th_end) / max(np.linalg.norm(th_end), 1e-300))
    rank, null = _structural_null_space(plant)
    null_share = float(np.linalg.norm(null.T @ th_end) / max(np.linalg.norm(th_end), 1e-300)) if null.size else 0.0
    out: dict[str, Any] = {
        "parameter_names": names, "theta_true": _floats(theta), "theta_initial": _floats(theta_hat[0]),
        "theta_final": _floats(theta_hat[-1]),
        "early_window": _floats([t[early][0], t[early][-1]]), "late_window": _floats([t[late][0], t[late][-1]]),
        "rms_early": _floats(_rms(e, early)), "rms_late": _floats(_rms(e, late)),
        "rms_rate_early": _floats(_rms(ed, early)), "rms_rate_late": _floats(_rms(ed, late)),
        "late_max_abs": _floats(np.abs(e[late]).max(axis=0)),
        "theta_error_start": float(err_norm[0]), "theta_error_end": float(err_norm[-1]),
        "theta_error_reported_end": float(reported_norm[-1]),
        "theta_moved": moved, "theta_late_change": late_change,
        "y_theta_error_late_rms": _floats(_rms(y_err, late_idx)),
        "y_theta_error_initial_late_rms": _floats(_rms(y_err0, late_idx)),
        "gram_eigenvalues_normalised": _floats(evals / lmax) if theta.size <= 6 else [],
        "gram_weak_directions": int(weak_dirs.shape[1]), "gram_weak_threshold": weak,
        "theta_error_share_in_weak_directions": share,
        "structural_rank": rank, "theta_error_share_in_structural_null_space": null_share,
        "controller_robot_is_plant": scenario.controller_robot == scenario.robot,
        **_saturation(data, scenario)}
    at = options.get("theta_error_at")
    if at:
        out["theta_error_at"] = {f"{float(x):g}": float(err_norm[int(np.argmin(np.abs(t - float(x))))]) for x in at}
    if theta.size <= 6:
        out["theta_final_by_name"] = {n: float(v) for n, v in zip(names, theta_hat[-1], strict=True)}
    return out


EXPERIMENTS: dict[str, Callable[..., dict[str, Any]]] = {
    "pd_steady_state": pd_steady_state,
    "inverse_dynamics_ode": inverse_dynamics_ode,
    "mismatch_bounded": mismatch_bounded,
    "adaptive": adaptive,
}
