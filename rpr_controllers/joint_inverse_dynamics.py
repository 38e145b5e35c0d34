"""Inverse dynamics (computed torque) in the joint space (section 3.2, eq 3.2).

    τ = B(q) [q̈_d + K_D (q̇_d − q̇) + K_P (q_d − q)] + n(q, q̇),   n = C(q, q̇) q̇ + F_v q̇ + F_s sgn(q̇) + g(q)

with B, C, g and the friction from the CONTROLLER's model. With a perfect model the closed loop is
the linear error system q̃̈ + K_D q̃̇ + K_P q̃ = 0 (eq 3.3), q̃ = q_d − q, whose exact solution is
:func:`rpr_controllers.error_dynamics.error_ode_solution`.

Model mismatch (figure 3.5), all per joint:

- ``B_scale``, ``C_scale``, ``g_scale``, ``friction_scale``: diag(s) applied to one term,
  τ = diag(s_B) B v + diag(s_C) C q̇ + diag(s_F) f(q̇) + diag(s_g) g. Figure 3.5 is C_scale = [1.1, 1.2, −1.2]
  ("a gain in series" on each row of C). Changeable at run time.
- ``mass_scale``: wrong link masses. The controller's model is rebuilt with each link's 10 inertial
  parameters times its factor (``mismatch.scaled_model``: a physical body, COM unchanged). The rebuild
  (a fresh Pinocchio model, well under a millisecond) happens in ``on_param_change``, so it is
  changeable at run time too: the new model is swapped in whole between two compute() calls.
  All ones means the plant's own model object (bit-identical perfect model).

Pure numpy + the model: never imports rclpy.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cached_property
from typing import Any

import numpy as np

from rpr_controllers.base import ControlLaw, ParameterError, ParamSpec, References, State
from rpr_controllers.mismatch import scaled_model
from rpr_sim.model import RobotModel

__all__ = ["JointInverseDynamics"]


class JointInverseDynamics(ControlLaw):
    NAME = "joint_inverse_dynamics"
    NEEDS = frozenset({"joint"})
    PARAMS = (
        ParamSpec("KP", "vector", 100.0, "K_P of eq 3.2 on q_d - q, per joint (1/s^2)", min=0.0),
        ParamSpec("KD", "vector", 20.0, "K_D of eq 3.2 on q̇_d - q̇, per joint (1/s)", min=0.0),
        ParamSpec("B_scale", "vector", 1.0, "mismatch: diag(s) on the controller's B(q) v term, per joint"),
        ParamSpec("C_scale", "vector", 1.0,
                  "mismatch: diag(s) on the controller's C(q, q̇) q̇ (figure 3.5: [1.1, 1.2, -1.2])"),
        ParamSpec("g_scale", "vector", 1.0, "mismatch: diag(s) on the controller's g(q), per joint"),
        ParamSpec("friction_scale", "vector", 1.0,
                  "mismatch: diag(s) on the controller's F_v q̇ + F_s sgn(q̇), per joint"),
        ParamSpec("mass_scale", "vector", 1.0,
                  "mismatch: factor on each link's mass and inertia in the controller's model (rebuilds it)",
                  min=1e-3),
    )

    def __init__(self, model: RobotModel, params: Mapping[str, Any] | None = None):
        self.ctrl_model = model  # replaced by reset() when mass_scale is not all ones
        super().__init__(model, params)

    def _rebuild(self) -> None:
        try:
            self.ctrl_model = scaled_model(self.model, self.p["mass_scale"])
        except ValueError as exc:
            raise ParameterError(f"mass_scale: {exc}") from None

    def _update_unscaled(self) -> None:
        p = self.p
        self.unscaled = all(np.all(p[k] == 1.0) for k in ("B_scale", "C_scale", "g_scale", "friction_scale"))

    def on_param_change(self, name: str) -> None:
        if name == "mass_scale":
            self._rebuild()
        self._update_unscaled()

    def reset(self) -> None:
        self._rebuild()
        self._update_unscaled()
        self.error = np.zeros(self.nq)
        self.error_rate = np.zeros(self.nq)

    def compute(self, t: float, state: State, reference: References, wrench: np.ndarray | None) -> np.ndarray:
        q_d, qd_d, qdd_d = reference.joint
        p, m = self.p, self.ctrl_model
        q, qd = state.q, state.qd
        e = q_d - q                                   # q̃
        ed = qd_d - qd                                # q̃̇
        self.error, self.error_rate = e, ed
        v = qdd_d + p["KD"] * ed + p["KP"] * e        # the outer loop, in brackets in eq 3.2
        if self.unscaled:  # B v + C q̇ + g + friction is exactly inverse dynamics at q̈ = v: one RNEA
            return m.inverse_dynamics(q, qd, v)
        tau = p["B_scale"] * (m.mass_matrix(q) @ v)
        tau += p["C_scale"] * (m.coriolis_matrix(q, qd) @ qd)
        tau += p["g_scale"] * m.gravity(q)
        tau += p["friction_scale"] * m.friction(qd)
        return tau

    @cached_property
    def diagnostic_labels(self) -> list[str]:
        names = self.model.joint_names
        return [f"error_{n}" for n in names] + [f"error_rate_{n}" for n in names]

    def diagnostics(self) -> tuple[list[str], np.ndarray]:
        return self.diagnostic_labels, np.concatenate([self.error, self.error_rate])


LAW = JointInverseDynamics
