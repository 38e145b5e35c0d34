"""Fixed-step integration of the equations of motion (eq 2.3) with the end stops.

The torque τ and the end-effector wrench h_e are held constant over one control period (zero-order
hold); the period is split into ``substeps`` physics steps of ``dt`` each.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from rpr_sim.model import RobotModel

METHODS = ("rk4", "semi_implicit_euler")


class DivergenceError(RuntimeError):
    """The state became non-finite or left its physical bounds. Names the step and the state."""

    def __init__(self, message: str, *, step: int, q: np.ndarray, qd: np.ndarray):
        self.step, self.q, self.qd = step, q.copy(), qd.copy()
        super().__init__(f"{message} at physics step {step}: q = {np.array2string(q, precision=6)}, "
                         f"qd = {np.array2string(qd, precision=6)}")


class Integrator:
    """Advance (q, q̇) by one control period of ``substeps * dt`` under a held τ and h_e."""

    def __init__(self, model: RobotModel, dt: float, *, method: str = "rk4", substeps: int = 1,
                 velocity_bound: float = 1e3):
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        if method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got '{method}'")
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.model = model
        self.dt = float(dt)
        self.method = method
        self.substeps = int(substeps)
        self.period = self.dt * self.substeps
        self.velocity_bound = float(velocity_bound)
        self.steps = 0  # physics steps taken
        self._acc = self._fused_acceleration()

    def acceleration(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                     wrench: np.ndarray | None) -> np.ndarray:
        """q̈ of eq 2.4 (corrected), with the end-stop torques added to τ."""
        m = self.model
        if m._has_stops:
            tau = tau + m.joint_stop_torque(q, qd)
        return m.forward_dynamics(q, qd, tau, wrench)

    def _fused_acceleration(self):
        """``acceleration`` with the wrappers inlined (the same operations in the same order, so the same
        bits): RK4 calls it four times per physics step, and each wrapper layer costs ~0.5 µs."""
        m = self.model
        aba, pm, data = pin.aba, m.pin_model, m.data
        stops, friction = m._has_stops, m._has_friction
        lower, upper = m._lower_list, m._upper_list
        stop_torque, friction_torque, wrench_torque = m.joint_stop_torque, m.friction, m.wrench_torque

        three = len(lower) == 3
        (lo0, lo1, lo2), (hi0, hi1, hi2) = (lower, upper) if three else ((0.0,) * 3, (0.0,) * 3)

        def acc(q: np.ndarray, qd: np.ndarray, tau: np.ndarray, wrench: np.ndarray | None) -> np.ndarray:
            if stops:
                if three:  # inside every stroke (the common case): joint_stop_torque would add zeros
                    x0, x1, x2 = q.tolist()
                    inside = lo0 <= x0 <= hi0 and lo1 <= x1 <= hi1 and lo2 <= x2 <= hi2
                else:
                    inside = False  # joint_stop_torque checks for itself
                if not inside:
                    tau = tau + stop_torque(q, qd)
            if friction:
                tau = tau - friction_torque(qd)
            if wrench is not None:
                tau = tau - wrench_torque(q, wrench)
            return aba(pm, data, q, qd, tau)  # a new array: pin 4 returns copies (test_dynamics)

        return acc

    def step(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
             wrench: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One control period. Raises DivergenceError instead of returning a non-finite state."""
        h = self.dt
        hh, h6 = 0.5 * h, h / 6.0
        acc, arr = self._acc, np.array
        n3 = q.shape == (3,)
        bound2 = self.velocity_bound * self.velocity_bound
        for _ in range(self.substeps):
            if self.method == "rk4" and n3:
                q, qd = _rk4_three(acc, q, qd, tau, wrench, h)
            elif self.method == "rk4":
                # the stage arithmetic on Python floats (a few joints: faster than numpy's per-call cost),
                # the same IEEE operations in the same order as the vector form q + h/6 (q̇ + 2 v2 + ...)
                ql, vl = q.tolist(), qd.tolist()
                a1 = acc(q, qd, tau, wrench).tolist()
                v2 = [v + hh * a for v, a in zip(vl, a1)]
                a2 = acc(arr([x + hh * v for x, v in zip(ql, vl)]), arr(v2), tau, wrench).tolist()
                v3 = [v + hh * a for v, a in zip(vl, a2)]
                a3 = acc(arr([x + hh * v for x, v in zip(ql, v2)]), arr(v3), tau, wrench).tolist()
                v4 = [v + h * a for v, a in zip(vl, a3)]
                a4 = acc(arr([x + h * v for x, v in zip(ql, v3)]), arr(v4), tau, wrench).tolist()
                q = arr([x + h6 * (v + 2.0 * b + 2.0 * c + d) for x, v, b, c, d in zip(ql, vl, v2, v3, v4)])
                qd = arr([v + h6 * (p + 2.0 * b + 2.0 * c + d)
                          for v, p, b, c, d in zip(vl, a1, a2, a3, a4)])
            else:  # semi-implicit (symplectic) Euler
                qd = qd + h * acc(q, qd, tau, wrench)  # a new array: acc's buffer is read at once
                q = q + h * qd
            self.steps += 1
            if not q.dot(q) + qd.dot(qd) < bound2:  # one check (NaN fails it too); the precise ones below
                if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
                    raise DivergenceError("the state became non-finite", step=self.steps, q=q, qd=qd)
                if np.any(np.abs(qd) > self.velocity_bound):
                    raise DivergenceError(f"a joint velocity exceeded {self.velocity_bound:g}",
                                          step=self.steps, q=q, qd=qd)
        return q, qd


def _rk4_three(acc, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, wrench: np.ndarray | None,
               h: float) -> tuple[np.ndarray, np.ndarray]:
    """One RK4 step of a 3-joint arm, unrolled on Python floats: the generic float form's operations in
    the same order (so the same bits), 40 % cheaper than its list comprehensions."""
    arr = np.array
    hh, h6 = 0.5 * h, h / 6.0
    x0, x1, x2 = q.tolist()
    u0, u1, u2 = qd.tolist()
    a0, a1, a2 = acc(q, qd, tau, wrench).tolist()
    v0, v1, v2 = u0 + hh * a0, u1 + hh * a1, u2 + hh * a2
    b0, b1, b2 = acc(arr((x0 + hh * u0, x1 + hh * u1, x2 + hh * u2)), arr((v0, v1, v2)), tau, wrench).tolist()
    w0, w1, w2 = u0 + hh * b0, u1 + hh * b1, u2 + hh * b2
    c0, c1, c2 = acc(arr((x0 + hh * v0, x1 + hh * v1, x2 + hh * v2)), arr((w0, w1, w2)), tau, wrench).tolist()
    y0, y1, y2 = u0 + h * c0, u1 + h * c1, u2 + h * c2
    d0, d1, d2 = acc(arr((x0 + h * w0, x1 + h * w1, x2 + h * w2)), arr((y0, y1, y2)), tau, wrench).tolist()
    q_next = arr((x0 + h6 * (u0 + 2.0 * v0 + 2.0 * w0 + y0), x1 + h6 * (u1 + 2.0 * v1 + 2.0 * w1 + y1),
                  x2 + h6 * (u2 + 2.0 * v2 + 2.0 * w2 + y2)))
    qd_next = arr((u0 + h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0), u1 + h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1),
                   u2 + h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)))
    return q_next, qd_next
