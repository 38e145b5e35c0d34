"""Admittance control (section 5.4): a compliant frame x_t computed from the measured wrench, tracked by
operational-space inverse dynamics with Jᵀh_e compensation.

    M_t z̃̈ + K_Dt z̃̇ + K_Pt z̃ = h_e,        z̃ = x_d − x_t                                 (the admittance)
    τ = B J⁻¹ (ẍ_t + K_D (ẋ_t − ẋ_e) + K_P (x_t − x_e) − J̇ q̇) + n + Jᵀ h_e               (the tracker)

SIGNS, checked against the physics. h_e is the force the end effector exerts on the environment, so the
environment pushes the end effector with −h_e. A compliant end effector must give way along −h_e: at
rest K_Pt z̃ = h_e, x_t = x_d − K_Pt⁻¹ h_e, i.e. x_t moves away from x_d in the direction the
environment pushes. Pressing into a wall along −x (h_e,x < 0) puts x_t on the free side of x_d, as it
must. With a spring environment h_e = K_e (x_t − x_s) (the tracker holding x_e ≈ x_t) the loop is
M_t z̃̈ + K_Dt z̃̇ + (K_Pt + K_e) z̃ = K_e (x_d − x_s): stable for any positive definite M_t, K_Pt and
positive semidefinite K_Dt. The report's rearrangement ẍ_t = M_t⁻¹(−h_e + K_Dt z̃̇ + K_Pt z̃ + M_t ẍ_d)
is the same equation (ẍ_t = ẍ_d − z̃̈), so it is kept. The report writes h_e^d, the wrench in the
desired frame; the desired frame here is parallel to the base (the references carry positions only),
so h_e^d = h_e.

INTEGRATION. The controller integrates z̃ itself, not x_t (x_t = x_d − z̃, ẋ_t = ẋ_d − z̃̇,
ẍ_t = ẍ_d − z̃̈): in free motion z̃ stays exactly 0, so x_t = x_d to the last bit, with no drift from
integrating ẍ_d twice. Each step advances from the previous control time to this one, under the wrench
measured now, by semi-implicit Euler (task_space.admittance_step, with sub-steps when the admittance is
fast for the period). task_space.integrate_admittance runs the same recursion on a recorded h_e.
"""

from __future__ import annotations

import numpy as np

from rpr_controllers.base import ParamSpec, References, State
from rpr_controllers.task_space import (
    DLS_PARAMS,
    AdmittanceState,
    TaskSpaceLaw,
    admittance_step,
    admittance_substeps,
    labels3,
)

#: at most this many sub-steps of the admittance ODE per control step; a compliant frame that needs more
#: (M_t tiny against K_Dt, K_Pt) is refused at that step instead of stalling the loop
MAX_SUBSTEPS = 1000


class Admittance(TaskSpaceLaw):
    NAME = "admittance"
    NEEDS = frozenset({"cartesian", "wrench"})
    PARAMS = (
        ParamSpec("Mt", "matrix", 1.0, "M_t, the compliant frame's inertia: symmetric positive definite (kg)",
                  min=0.0, size=3),
        ParamSpec("KDt", "matrix", 60.0, "K_Dt, the compliant frame's damping, 3x3 (N s/m)", min=0.0, size=3),
        ParamSpec("KPt", "matrix", 500.0, "K_Pt, the compliant frame's stiffness, 3x3 (N/m)", min=0.0, size=3),
        ParamSpec("KP", "matrix", 400.0, "K_P of the inverse-dynamics tracker of x_t (1/s^2)", min=0.0, size=3),
        ParamSpec("KD", "matrix", 40.0, "K_D of the inverse-dynamics tracker of x_t (1/s)", min=0.0, size=3),
        ParamSpec("wrench_compensation", "bool", True, "add J^T h_e (the measured wrench) to the torque"),
        ParamSpec("friction_compensation", "bool", True, "add the model's joint friction"),
        *DLS_PARAMS,
    )
    MATRIX_RULES = (("Mt", "spd"), ("KDt", "psd"), ("KPt", "psd"), ("KP", "psd"), ("KD", "psd"))

    def on_param_change(self, name: str) -> None:
        self.Mt_inv = np.linalg.inv(self.p["Mt"])
        self._substeps: dict[float, int] = {}

    def reset(self) -> None:
        self.adm = AdmittanceState(np.zeros(3), np.zeros(3), np.zeros(3))
        self.last_t: float | None = None
        self.x_t = np.zeros(3)
        self.xd_t = np.zeros(3)
        self.xdd_t = np.zeros(3)
        self.error = np.zeros(3)
        self.force = np.zeros(3)

    def compute(self, t: float, state: State, reference: References, wrench: np.ndarray | None) -> np.ndarray:
        p = self.p
        q, qd = state.q, state.qd
        x_d, xd_d, xdd_d = self.cartesian(reference)
        h_e = self.measured_wrench(wrench)
        self.force = h_e[:3]
        dt = 0.0 if self.last_t is None else max(0.0, t - self.last_t)
        self.last_t = t
        n = self._substeps.get(dt)
        if n is None:
            n = self._substeps[dt] = admittance_substeps(dt, self.Mt_inv, p["KDt"], p["KPt"])
        if n > MAX_SUBSTEPS:
            raise FloatingPointError(
                f"admittance: M_t, K_Dt, K_Pt need {n} sub-steps of {dt:g} s (at most {MAX_SUBSTEPS}): the "
                "compliant frame is too fast for the control period; raise M_t or lower K_Dt, K_Pt")
        self.adm = admittance_step(self.adm, h_e[:3], dt, self.Mt_inv, p["KDt"], p["KPt"], n)
        x_t = x_d - self.adm.z
        xd_t = xd_d - self.adm.zd
        xdd_t = xdd_d - self.adm.zdd
        self.x_t, self.xd_t, self.xdd_t = x_t, xd_t, xdd_t

        k = self.kinematics(q, qd)
        e = x_t - k.x
        self.error = e
        a = xdd_t + p["KD"] @ (xd_t - k.xd) + p["KP"] @ e
        y = self.joint_acceleration(k.JP, a, qd, self.model.jdot_qdot(q, qd)[:3])
        return self.torque(q, qd, y, k.J if p["wrench_compensation"] else None, h_e)

    def diagnostics(self) -> tuple[list[str], np.ndarray]:
        """x_t_*, xd_t_*, xdd_t_* = the compliant frame and its derivatives (m, m/s, m/s²); z_* = z̃ = x_d −
        x_t (m); error_* = x_t − x_e, the tracker's error (m); force_* = the measured f_e (N, h_e
        convention); manipulability, sigma_min (m), damping (the DLS λ, m)."""
        labels = [*labels3("x_t"), *labels3("xd_t"), *labels3("xdd_t"), *labels3("z"), *labels3("error"),
                  *labels3("force"), "manipulability", "sigma_min", "damping"]
        return labels, np.concatenate([self.x_t, self.xd_t, self.xdd_t, self.adm.z, self.error, self.force,
                                       [self.manipulability, self.sigma_min, self.damping]])


LAW = Admittance
