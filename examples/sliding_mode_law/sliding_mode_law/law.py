"""Sliding-mode control in the joint space, Slotine-Li style, with a boundary layer.

    q̇_r = q̇_d + Λ q̃,   q̈_r = q̈_d + Λ q̃̇,   s = q̇_r − q̇ = q̃̇ + Λ q̃
    τ = B̂(q) q̈_r + Ĉ(q, q̇) q̇_r + ĝ(q) + F̂(q̇) + K_D s + K sat(s / φ)

with q̃ = q_d − q, sat(x) = min(max(x, −1), 1) per joint, and B̂, Ĉ, ĝ, F̂ the controller's model
(``mass_scale`` makes it wrong on purpose, as for joint_inverse_dynamics). J.-J. E. Slotine and W. Li,
"On the adaptive control of robot manipulators", IJRR 6(3), 1987 (the reference velocity q̇_r), and
Applied Nonlinear Control, Prentice Hall, 1991, ch. 7 (sliding surfaces, the boundary layer) and
ch. 9 (manipulators).

Why it is robust: with the true model, V = ½ sᵀ B s gives V̇ = −sᵀ K_D s − sᵀ K sat(s/φ) ≤ 0, as
Ḃ − 2C is skew-symmetric. A wrong model adds d = (B − B̂) q̈_r + (C − Ĉ) q̇_r + (g − ĝ) to the closed
loop B ṡ + (C + K_D) s = −K sat(s/φ) + d; where K_i > |d_i|, s_i reaches the layer |s_i| ≤ φ_i in
finite time and stays there, so |q̃_i| → at most φ_i / Λ_i: a bound set by the designer, where inverse
dynamics keeps an error set by the model's. Inside the layer the switching term is a high-gain
K/φ linear term, which avoids the chattering of K sign(s).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from rpr_controllers.base import ControlLaw, ParameterError, ParamSpec, References, State
from rpr_controllers.mismatch import scaled_model
from rpr_sim.model import RobotModel


class SlidingMode(ControlLaw):
    NAME = "sliding_mode"
    NEEDS = frozenset({"joint"})
    PARAMS = (
        ParamSpec("Lambda", "vector", 10.0, "Λ: the sliding surface s = q̃̇ + Λ q̃, per joint (1/s)", min=0.0),
        ParamSpec("KD", "vector", 20.0, "K_D on s, per joint (N m s/rad or N s/m)", min=0.0),
        ParamSpec("K", "vector", 5.0, "K: the switching gain, above the model error |d| (N m or N)", min=0.0),
        ParamSpec("phi", "vector", 0.05, "φ: the boundary layer's thickness on s, per joint (rad/s or m/s)",
                  min=1e-6),
        ParamSpec("mass_scale", "vector", 1.0,
                  "mismatch: factor on each link's mass and inertia in the controller's model (rebuilds it)",
                  min=1e-3),
    )

    def __init__(self, model: RobotModel, params: Mapping[str, Any] | None = None):
        self.ctrl_model = model  # replaced by reset() when mass_scale is not all ones
        super().__init__(model, params)

    def reset(self) -> None:
        self._rebuild()
        self.error = np.zeros(self.nq)
        self.s = np.zeros(self.nq)

    def on_param_change(self, name: str) -> None:
        if name == "mass_scale":
            self._rebuild()

    def _rebuild(self) -> None:
        try:
            self.ctrl_model = scaled_model(self.model, self.p["mass_scale"])
        except ValueError as exc:
            raise ParameterError(f"mass_scale: {exc}") from None

    def compute(self, t: float, state: State, reference: References, wrench: np.ndarray | None) -> np.ndarray:
        q_d, qd_d, qdd_d = reference.joint
        p, m = self.p, self.ctrl_model
        q, qd = state.q, state.qd
        e, ed = q_d - q, qd_d - qd                    # q̃, q̃̇
        qd_r = qd_d + p["Lambda"] * e                 # q̇_r
        qdd_r = qdd_d + p["Lambda"] * ed              # q̈_r
        s = qd_r - qd                                 # s = q̃̇ + Λ q̃
        self.error, self.s = e, s
        tau = m.mass_matrix(q) @ qdd_r + m.coriolis_matrix(q, qd) @ qd_r + m.gravity(q) + m.friction(qd)
        return tau + p["KD"] * s + p["K"] * np.clip(s / p["phi"], -1.0, 1.0)

    def diagnostics(self) -> tuple[list[str], np.ndarray]:
        names = self.model.joint_names
        return [f"error_{n}" for n in names] + [f"s_{n}" for n in names], np.concatenate([self.error, self.s])
