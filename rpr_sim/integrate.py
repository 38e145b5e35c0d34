"""Fixed-step integration of the equations of motion (eq 2.3) with the end stops.

The torque τ and the end-effector wrench h_e are held constant over one control period (zero-order
hold); the period is split into ``substeps`` physics steps of ``dt`` each.
"""

from __future__ import annotations

import numpy as np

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

    def acceleration(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                     wrench: np.ndarray | None) -> np.ndarray:
        """q̈ of eq 2.4 (corrected), with the end-stop torques added to τ."""
        m = self.model
        if m._has_stops:
            tau = tau + m.joint_stop_torque(q, qd)
        return m.forward_dynamics(q, qd, tau, wrench)

    def step(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
             wrench: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One control period. Raises DivergenceError instead of returning a non-finite state."""
        h = self.dt
        acc = self.acceleration
        for _ in range(self.substeps):
            if self.method == "rk4":
                a1 = acc(q, qd, tau, wrench)
                v2 = qd + 0.5 * h * a1
                a2 = acc(q + 0.5 * h * qd, v2, tau, wrench)
                v3 = qd + 0.5 * h * a2
                a3 = acc(q + 0.5 * h * v2, v3, tau, wrench)
                v4 = qd + h * a3
                a4 = acc(q + h * v3, v4, tau, wrench)
                q = q + (h / 6.0) * (qd + 2.0 * v2 + 2.0 * v3 + v4)
                qd = qd + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            else:  # semi-implicit (symplectic) Euler
                qd = qd + h * acc(q, qd, tau, wrench)
                q = q + h * qd
            self.steps += 1
            if not abs(q).sum() + abs(qd).sum() < self.velocity_bound:  # one check; NaN fails it too
                if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
                    raise DivergenceError("the state became non-finite", step=self.steps, q=q, qd=qd)
                if np.any(np.abs(qd) > self.velocity_bound):
                    raise DivergenceError(f"a joint velocity exceeded {self.velocity_bound:g}",
                                          step=self.steps, q=q, qd=qd)
        return q, qd
