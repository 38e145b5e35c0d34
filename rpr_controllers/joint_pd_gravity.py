"""PD control with gravity compensation in the joint space (section 3.1, eq 3.1).

    τ = g(q) + K_P q̃ − K_D q̇  (+ K_I ∫q̃ dt when the integral action is on)

with q̃ = q_d − q. Options: gravity compensation on or off, and an integral action on the position
error with anti-windup (the integral is clamped so that K_I ∫q̃ never exceeds ``integral_limit`` of
the effort limit, and it is frozen on a joint while its command saturates).
"""

from __future__ import annotations

import numpy as np

from rpr_controllers.base import ControlLaw, ParamSpec, References, State


class JointPDGravity(ControlLaw):
    NAME = "joint_pd_gravity"
    NEEDS = frozenset({"joint"})
    PARAMS = (
        ParamSpec("KP", "vector", 50.0, "proportional gain on q_d - q, per joint (N m/rad, N/m)", min=0.0),
        ParamSpec("KD", "vector", 10.0, "derivative gain on -q̇, per joint (N m s/rad, N s/m)", min=0.0),
        ParamSpec("KI", "vector", 0.0, "integral gain on ∫(q_d - q) dt, per joint", min=0.0),
        ParamSpec("gravity_compensation", "bool", True, "add g(q) from the controller's model (eq 3.1)"),
        ParamSpec("integral", "bool", False, "enable the integral action on the position error"),
        ParamSpec("integral_limit", "scalar", 0.5,
                  "anti-windup: |K_I ∫q̃| is clamped to this fraction of each effort limit", min=0.0, max=1.0),
        ParamSpec("velocity_feedback", "choice", "q_dot",
                  "damp -K_D q̇ (set-point regulation, eq 3.1) or K_D (q̇_d - q̇) (tracking)",
                  choices=("q_dot", "error_rate")),
    )

    def reset(self) -> None:
        self.integral = np.zeros(self.nq)
        self.last_t: float | None = None
        self.error = np.zeros(self.nq)

    def compute(self, t: float, state: State, reference: References, wrench: np.ndarray | None) -> np.ndarray:
        q_d, qd_d, _ = reference.joint
        p = self.p
        e = q_d - state.q
        self.error = e
        if p["velocity_feedback"] == "q_dot":
            tau = p["KP"] * e - p["KD"] * state.qd
        else:
            tau = p["KP"] * e + p["KD"] * (qd_d - state.qd)
        if p["gravity_compensation"]:
            tau = tau + self.model.gravity(state.q)
        if p["integral"]:
            dt = 0.0 if self.last_t is None else t - self.last_t
            frozen = self.saturated  # anti-windup: no integration on a saturated joint
            self.integral = np.where(frozen, self.integral, self.integral + e * dt)
            cap = p["integral_limit"] * self.model.effort_limit
            ki = p["KI"]
            with np.errstate(divide="ignore", invalid="ignore"):
                bound = np.where(ki > 0, cap / np.where(ki > 0, ki, 1.0), 0.0)
            self.integral = np.clip(self.integral, -bound, bound)
            tau = tau + ki * self.integral
        self.last_t = t
        return tau

    def diagnostics(self) -> tuple[list[str], np.ndarray]:
        labels = [f"error_{n}" for n in self.model.joint_names] + [f"integral_{n}" for n in self.model.joint_names]
        return labels, np.concatenate([self.error, self.integral])


LAW = JointPDGravity
