"""Target 4: each RobotModel method against the raw Pinocchio call(s) it wraps (target ≤ 1.5×).

"Raw" is what a user would write against Pinocchio directly to get the same numbers: the same calls
on the same model and a Data of its own, no defensive copies, a preallocated external-force vector.
Each case is timed as the best of 15 interleaved windows of ~2 ms of calls (a microbenchmark: on a
shared machine the minimum over short windows is the least disturbed figure). Methods that add their
own mathematics on top of Pinocchio (ZYZ angles, the manipulability, the polarised regressor, friction
and end stops) are listed apart, without the target. ``components`` times the pieces the wrappers
add, to say where the time goes.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pinocchio as pin

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
TARGET = 1.5


def _best_us(fn, calls: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best * 1e6


def _calibrate(fn, budget_s: float = 0.002) -> int:
    t0 = time.perf_counter()
    n = 0
    while time.perf_counter() - t0 < 0.002:
        fn()
        n += 1
    per = (time.perf_counter() - t0) / n
    return max(50, int(budget_s / per))


def cases(model) -> tuple[list[tuple], list[tuple]]:
    """(wrappers, own-math methods): (name, RobotModel call, raw Pinocchio call, what the raw call is), or
    (name, RobotModel call, [(raw call, what), ...]) when there are several raw ways to the same numbers
    (the fastest is the reference)."""
    m = model
    M = model.pin_model
    D = M.createData()
    ee = model.ee_frame
    jid = M.frames[ee].parentJoint
    rng = np.random.default_rng(4)
    q = rng.uniform(model.lower, model.upper)
    qd = rng.uniform(-1, 1, model.nq)
    qdd = rng.uniform(-1, 1, model.nq)
    tau = rng.uniform(-5, 5, model.nq)
    w = np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3])
    fext = pin.StdVec_Force()
    for _ in range(M.njoints):
        fext.append(pin.Force.Zero())
    eye = np.eye(3)
    frames = range(1, len(M.frames))

    def raw_fext():
        pin.forwardKinematics(M, D, q)
        oMf = pin.updateFramePlacement(M, D, ee)
        fext[jid] = D.oMi[jid].actInv(pin.SE3(eye, oMf.translation).act(pin.Force(-w[:3], -w[3:])))
        return fext

    def raw_fk():
        pin.framesForwardKinematics(M, D, q)
        return D.oMf[ee].homogeneous

    def raw_ee_position():
        pin.framesForwardKinematics(M, D, q)
        return D.oMf[ee].translation

    def raw_frames():
        pin.framesForwardKinematics(M, D, q)
        return [D.oMf[i].homogeneous for i in frames]

    def raw_jdot():
        pin.forwardKinematics(M, D, q, qd, np.zeros(model.nq))
        return pin.getFrameClassicalAcceleration(M, D, ee, LWA).vector

    def raw_ee_velocity():
        pin.forwardKinematics(M, D, q, qd)
        return pin.getFrameVelocity(M, D, ee, LWA).vector

    def raw_transform_and_twist():
        pin.forwardKinematics(M, D, q, qd)
        pin.updateFramePlacement(M, D, ee)
        return D.oMf[ee].homogeneous, pin.getFrameVelocity(M, D, ee, LWA).vector

    wrappers = [
        ("fk", lambda: m.fk(q), raw_fk, "framesForwardKinematics + oMf[ee].homogeneous"),
        ("ee_position", lambda: m.ee_position(q), raw_ee_position, "framesForwardKinematics + oMf[ee].translation"),
        ("frame_placements", lambda: m.frame_placements(q), raw_frames,
         "framesForwardKinematics + oMf[i].homogeneous for every frame"),
        ("jacobian", lambda: m.jacobian(q), lambda: pin.computeFrameJacobian(M, D, q, ee, LWA),
         "computeFrameJacobian(LOCAL_WORLD_ALIGNED)"),
        ("position_jacobian", lambda: m.position_jacobian(q), lambda: pin.computeFrameJacobian(M, D, q, ee, LWA)[:3],
         "computeFrameJacobian(...)[:3]"),
        ("jdot_qdot", lambda: m.jdot_qdot(q, qd), raw_jdot,
         "forwardKinematics(q, v, 0) + getFrameClassicalAcceleration(...).vector"),
        ("ee_velocity", lambda: m.ee_velocity(q, qd), raw_ee_velocity,
         "forwardKinematics(q, v) + getFrameVelocity(...).vector"),
        ("ee_transform_and_twist", lambda: m.ee_transform_and_twist(q, qd), raw_transform_and_twist,
         "forwardKinematics(q, v) + updateFramePlacement + homogeneous + getFrameVelocity(...).vector"),
        ("mass_matrix", lambda: m.mass_matrix(q), lambda: pin.crba(M, D, q), "crba (symmetric from the binding)"),
        ("coriolis_matrix", lambda: m.coriolis_matrix(q, qd), lambda: pin.computeCoriolisMatrix(M, D, q, qd),
         "computeCoriolisMatrix"),
        ("gravity", lambda: m.gravity(q), lambda: pin.computeGeneralizedGravity(M, D, q), "computeGeneralizedGravity"),
        ("nonlinear_effects", lambda: m.nonlinear_effects(q, qd), lambda: pin.nonLinearEffects(M, D, q, qd),
         "nonLinearEffects"),
        ("inverse_dynamics", lambda: m.inverse_dynamics(q, qd, qdd), lambda: pin.rnea(M, D, q, qd, qdd), "rnea"),
        ("inverse_dynamics(wrench)", lambda: m.inverse_dynamics(q, qd, qdd, w), [
            (lambda: pin.rnea(M, D, q, qd, qdd, raw_fext()),
             "forwardKinematics + updateFramePlacement + Force to the joint frame + rnea(fext)"),
            (lambda: pin.rnea(M, D, q, qd, qdd) + pin.computeFrameJacobian(M, D, q, ee, LWA).T @ w,
             "rnea + computeFrameJacobian(LWA).T @ h_e")]),
        ("forward_dynamics", lambda: m.forward_dynamics(q, qd, tau), lambda: pin.aba(M, D, q, qd, tau), "aba"),
        ("forward_dynamics(wrench)", lambda: m.forward_dynamics(q, qd, tau, w), [
            (lambda: pin.aba(M, D, q, qd, tau, raw_fext()),
             "forwardKinematics + updateFramePlacement + Force to the joint frame + aba(fext)"),
            (lambda: pin.aba(M, D, q, qd, tau - pin.computeFrameJacobian(M, D, q, ee, LWA).T @ w),
             "aba(tau - computeFrameJacobian(LWA).T @ h_e)")]),
        ("kinetic_energy", lambda: m.kinetic_energy(q, qd), lambda: pin.computeKineticEnergy(M, D, q, qd),
         "computeKineticEnergy"),
        ("potential_energy", lambda: m.potential_energy(q), lambda: pin.computePotentialEnergy(M, D, q),
         "computePotentialEnergy"),
    ]
    reg = pin.computeJointTorqueRegressor
    z = np.zeros(model.nq)
    own = [
        ("ee_pose", lambda: m.ee_pose(q), raw_fk, "fk + ZYZ Euler angles (own math)"),
        ("analytic_jacobian", lambda: m.analytic_jacobian(q), lambda: pin.computeFrameJacobian(M, D, q, ee, LWA),
         "computeFrameJacobian + ZYZ rate-matrix solve (own math)"),
        ("manipulability", lambda: m.manipulability(q), lambda: pin.computeFrameJacobian(M, D, q, ee, LWA),
         "computeFrameJacobian + sqrt(det(J Jᵀ)) (own math)"),
        ("regressor", lambda: m.regressor(q, qd, qd, qdd),
         lambda: (reg(M, D, q, z, qdd), reg(M, D, q, qd + qd, z), reg(M, D, q, qd, z), reg(M, D, q, qd, z),
                  reg(M, D, q, z, z)),
         "5 x computeJointTorqueRegressor + polarisation and hstack (own math)"),
        ("friction", lambda: m.friction(qd), None, "no Pinocchio call (zeros when frictionless)"),
        ("joint_stop_torque", lambda: m.joint_stop_torque(q, qd), None, "no Pinocchio call"),
    ]
    return wrappers, own


def components(model) -> dict[str, float]:
    """µs of the pieces the wrappers add around Pinocchio (measured here, on this machine)."""
    rng = np.random.default_rng(5)
    v = rng.uniform(-1, 1, 3)
    B = model.mass_matrix(rng.uniform(model.lower, model.upper))
    q = rng.uniform(model.lower, model.upper)
    w = np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3])
    parts = {
        "ndarray.copy() of a 3-vector": lambda: v.copy(),
        "np.triu(B) + np.triu(B, 1).T (3x3)": lambda: np.triu(B) + np.triu(B, 1).T,
        "np.concatenate of two 3-vectors": lambda: np.concatenate([v, v]),
        "np.cross of two 3-vectors": lambda: np.cross(v, v),
        "np.asarray(w[:3], dtype=float)": lambda: np.asarray(w[:3], dtype=float),
        "np.zeros(3) (friction() when frictionless)": lambda: np.zeros(3),
    }
    qd = rng.uniform(-1, 1, model.nq)
    for name in ("_external_forces", "external_forces", "wrench_torque", "joint_stop_torque"):
        fn = getattr(model, name, None)  # RobotModel changes under us: time what is there
        if callable(fn):
            parts[f"RobotModel.{name}"] = ((lambda fn=fn: fn(q, qd)) if name == "joint_stop_torque"
                                           else (lambda fn=fn: fn(q, w)))
    return {name: round(_best_us(fn, _calibrate(fn), 15), 3) for name, fn in parts.items()}


def _raw_calls(rest: list) -> list[tuple[Any, str]]:
    """The raw calls of a case (see ``cases``) as [(call, what), ...]; no raw call times an empty one."""
    return rest[0] if len(rest) == 1 else [(rest[0] or (lambda: None), rest[1])]


def run(model, repeats: int = 15) -> dict[str, Any]:
    wrappers, own = cases(model)
    for _name, ours, *rest in (*wrappers, *own):  # warm every path first: the first one timed is not the cold one
        raws = _raw_calls(rest)
        for _ in range(200):
            ours()
            for raw, _ in raws:
                raw()
    rows = []
    for group, items in (("wrapper", wrappers), ("own math", own)):
        for name, ours, *rest in items:
            raws = _raw_calls(rest)
            no_raw = len(rest) == 2 and rest[0] is None
            n_o = _calibrate(ours)
            n_r = [_calibrate(raw) for raw, _ in raws]
            best_o = float("inf")
            best = [float("inf")] * len(raws)
            for _ in range(repeats):  # interleaved, so that a slow moment hits both
                best_o = min(best_o, _best_us(ours, n_o, 1))
                for i, (raw, _) in enumerate(raws):
                    best[i] = min(best[i], _best_us(raw, n_r[i], 1))
            i = int(np.argmin(best))
            best_r, what = best[i], raws[i][1]
            ratio = None if no_raw else best_o / best_r
            rows.append({"method": name, "group": group, "ours_us": round(best_o, 3), "raw_us": round(best_r, 3),
                         "ratio": None if ratio is None else round(ratio, 2), "raw": what,
                         "target": TARGET if group == "wrapper" else None,
                         "pass": (ratio is not None and ratio <= TARGET) if group == "wrapper" else None})
    return {"rows": rows, "components_us": components(model), "target": TARGET}
