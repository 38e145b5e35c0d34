"""Compliance control (section 5.1): PD + gravity compensation in the operational space, with the
error taken in the desired frame T_d.

    τ = g(q) + J_Adᵀ (K_P x̃ − K_D J_Ad q̇),     x̃ = R_dᵀ (o_d − o_e),   J_Ad = R_dᵀ J_P

The task is the end-effector position, so only the position part of x̃ = −[o_{d,e}^d; φ_{d,e}] is used
and the report's T_A⁻¹(φ_{d,e}) (an orientation factor) is the identity. R_d is the orientation of the
desired frame: the Cartesian reference carries positions only, so R_d is the parameter ``frame_zyz``
(ZYZ Euler angles in rad, the model's convention, R_d = Rz(φ) Ry(θ) Rz(ψ)); the default 0 is R_d = I,
the desired frame parallel to the base. K_P and K_D act along the axes of T_d: with R_d ≠ I a diagonal
K_P is a stiffness along rotated axes.

Equilibrium (q̇ = 0, the model exact, J_P full rank): τ = g + Jᵀh_e in eq 2.3, so J_Pᵀ R_d K_P x̃ = J_Pᵀ f_e,

    h_e^d = R_dᵀ f_e = K_P x̃       (the report's h_e^d = T_A⁻¹ K_P x̃ with T_A = I),

with f_e the force the end effector exerts on the environment (the h_e convention). In free space
x̃ -> 0. Against a spring plane of stiffness k_e along its normal n, with the desired point a depth
δ_d below the surface and K_P = k_p along n: the end effector settles at a penetration
δ = k_p δ_d / (k_p + k_e) and exerts |f| = k_e δ = k_p k_e δ_d / (k_p + k_e) (so two desired depths
give forces in the ratio of the depths). The report plots the environment's force on the end effector,
−f_e.

The law does not use the measured wrench: it is read only for the diagnostics (x̃ and forces in T_d).
"""

from __future__ import annotations

import numpy as np

from rpr_controllers.base import ParamSpec, References, State
from rpr_controllers.task_space import TaskSpaceLaw, labels3, rotation_zyz


class Compliance(TaskSpaceLaw):
    NAME = "compliance"
    NEEDS = frozenset({"cartesian", "wrench"})
    PARAMS = (
        ParamSpec("KP", "matrix", 500.0, "K_P on x̃ in the desired frame, 3x3 along T_d's axes (N/m)",
                  min=0.0, size=3),
        ParamSpec("KD", "matrix", 40.0, "K_D on -J_Ad q̇, 3x3 along T_d's axes (N s/m)", min=0.0, size=3),
        ParamSpec("frame_zyz", "vector", 0.0,
                  "orientation R_d of the desired frame T_d, ZYZ Euler angles (rad); 0 = parallel to the base",
                  size=3),
        ParamSpec("gravity_compensation", "bool", True, "add g(q) from the controller's model"),
    )
    MATRIX_RULES = (("KP", "psd"), ("KD", "psd"))

    def on_param_change(self, name: str) -> None:
        self.R_d = rotation_zyz(self.p["frame_zyz"])

    def reset(self) -> None:
        self.error_d = np.zeros(3)
        self.force_pred_d = np.zeros(3)
        self.force_meas_d = np.zeros(3)

    def compute(self, t: float, state: State, reference: References, wrench: np.ndarray | None) -> np.ndarray:
        p = self.p
        x_d, _, _ = self.cartesian(reference)
        h_e = self.measured_wrench(wrench)
        k = self.kinematics(state.q, state.qd)
        Rt = self.R_d.T
        e_d = Rt @ (x_d - k.x)                  # x̃ in T_d
        JAd = Rt @ k.JP                          # J_Ad
        pred = p["KP"] @ e_d
        self.error_d = e_d
        self.force_pred_d = pred
        self.force_meas_d = Rt @ h_e[:3]
        self.manipulability_only(k.JP)
        tau = JAd.T @ (pred - p["KD"] @ (JAd @ state.qd))
        if p["gravity_compensation"]:
            tau = tau + self.model.gravity(state.q)
        return tau

    def diagnostics(self) -> tuple[list[str], np.ndarray]:
        """error_d_* = x̃ in T_d (m); force_pred_d_* = K_P x̃, the force predicted at equilibrium (N, T_d
        axes); force_meas_d_* = R_dᵀ f_e, the measured h_e in T_d (N); manipulability = |det J_P|."""
        labels = [*labels3("error_d"), *labels3("force_pred_d"), *labels3("force_meas_d"), "manipulability"]
        return labels, np.concatenate([self.error_d, self.force_pred_d, self.force_meas_d,
                                       [self.manipulability]])


LAW = Compliance
