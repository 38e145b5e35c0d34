"""Inverse dynamics in the operational space (section 4.2).

    τ = B(q) J_A⁻¹(q) (ẍ_d + K_D x̃̇ + K_P x̃ − J̇_A q̇) + C(q, q̇) q̇ + g(q) (+ friction),

x̃ = x_d − x_e, x̃̇ = ẋ_d − J_A q̇, the task being the end-effector position (J_A = J_P, 3x3). With a
perfect model and J_P invertible, J_P q̈ + J̇_P q̇ = ẍ_e gives the linear error system
x̃̈ + K_D x̃̇ + K_P x̃ = 0 (the "equivalent double integrator" of figure 4.5), whose exact solution is
:func:`rpr_controllers.error_dynamics.error_ode_solution`. The references have analytic derivatives
(rpr_sim.world.trajectories), so the lag the report blamed on Simulink's numeric derivative is absent.

J_A⁻¹ is the damped least-squares inverse of task_space (schedule there: zero damping while the smallest
singular value is above ``sigma_threshold``, growing to ``damping_max`` at a singularity), plus a joint
damping ``singular_damping`` acting only in the directions the damped inverse gives up. Near a
singularity (or for a reference outside the workspace) the commanded joint acceleration is then bounded
by ‖J⁺‖ <= dls_gain_bound, so torques stay bounded and the state finite. Manipulability, σ_min and the
damping used are published in the diagnostics.

B y + C q̇ + g (+ F_v q̇ + F_s sgn q̇) is evaluated by one RNEA call (model.inverse_dynamics).
"""

from __future__ import annotations

import numpy as np

from rpr_controllers.base import ParamSpec, References, State
from rpr_controllers.task_space import DLS_PARAMS, TaskSpaceLaw, labels3


class OpInverseDynamics(TaskSpaceLaw):
    NAME = "op_inverse_dynamics"
    NEEDS = frozenset({"cartesian"})
    PARAMS = (
        ParamSpec("KP", "matrix", 100.0, "K_P on x_d - x_e, 3x3 in base axes (1/s^2)", min=0.0, size=3),
        ParamSpec("KD", "matrix", 20.0, "K_D on ẋ_d - ẋ_e, 3x3 in base axes (1/s)", min=0.0, size=3),
        ParamSpec("friction_compensation", "bool", True, "add the model's joint friction F_v q̇ + F_s sgn(q̇)"),
        *DLS_PARAMS,
    )
    MATRIX_RULES = (("KP", "psd"), ("KD", "psd"))

    def reset(self) -> None:
        self.error = np.zeros(3)
        self.error_rate = np.zeros(3)

    def compute(self, t: float, state: State, reference: References, wrench: np.ndarray | None) -> np.ndarray:
        p = self.p
        q, qd = state.q, state.qd
        x_d, xd_d, xdd_d = self.cartesian(reference)
        k = self.kinematics(q, qd)
        e = x_d - k.x
        ed = xd_d - k.xd
        self.error, self.error_rate = e, ed
        a = xdd_d + p["KD"] @ ed + p["KP"] @ e
        y = self.joint_acceleration(k.JP, a, qd, self.model.jdot_qdot(q, qd)[:3])
        return self.torque(q, qd, y)

    def diagnostics(self) -> tuple[list[str], np.ndarray]:
        """error_* = x̃, error_rate_* = x̃̇ (m, m/s, base axes); manipulability = σ1 σ2 σ3 of J_P; sigma_min
        = σ3 (m); damping = the DLS λ used this step (m, 0 away from singularities)."""
        labels = [*labels3("error"), *labels3("error_rate"), "manipulability", "sigma_min", "damping"]
        return labels, np.concatenate([self.error, self.error_rate,
                                       [self.manipulability, self.sigma_min, self.damping]])


LAW = OpInverseDynamics
