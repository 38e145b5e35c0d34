"""PD control with gravity compensation in the operational space (section 4.1, eq 4.1).

    τ = g(q) + J_Aᵀ K_P x̃ − J_Aᵀ K_D J_A q̇,      x̃ = x_d − x_e (base axes)

The task is the end-effector position: J_A is the first three rows of the analytic Jacobian, which
for position are the geometric ones, J_P. At equilibrium J_Pᵀ K_P x̃ = 0 (eq 4.2), so x̃ = 0 wherever
J_P has full rank. Only transposes appear, so near a singularity the torque stays bounded by
‖J_P‖ (‖K_P x̃‖ + ‖K_D ẋ‖); the arm then converges slowly along the direction it has lost.

Why some axes converge slowly (figure 4.2). Linearised at the goal, the closed loop is
B q̃̈ + J_Pᵀ K_D J_P q̃̇ + J_Pᵀ K_P J_P q̃ = 0, i.e. along each Cartesian direction a mass-spring-damper
with the arm's operational-space inertia Λ = (J_P B⁻¹ J_Pᵀ)⁻¹ as the mass. Λ differs by orders of
magnitude between directions: x and z are moved by the heavy links 1 and 2 (kilograms), y only by the
light last link through l3 cos q3 (grams). With the same K_P and K_D on every axis no direction is
well damped at once: the heavy directions are under-damped (they decay like e^{−K_D t / (2Λ)}), the light
one is over-damped (its slow pole tends to −K_P/K_D), so the settling time of each axis is set by its
own Λ, not by the gains alone. :func:`linearised_modes` gives the poles and the Cartesian direction of
each mode (the figure's explanation); at the figure 4.2 setup of the tests (K_P = 50, K_D = 10) the
slowest mode is the under-damped one mostly along z (-1.8 ± 3.8j), then x (-4.0 ± 4.9j), with y
over-damped (-5.6 and -43).

``velocity_feedback``: "x_dot" damps −K_D J_A q̇ as eq 4.1 (set-point regulation); "error_rate" uses
K_D (ẋ_d − J_A q̇) for moving references.
"""

from __future__ import annotations

import numpy as np

from rpr_controllers.base import ParamSpec, References, State
from rpr_controllers.task_space import TaskSpaceLaw, as_matrix3, labels3


class OpPDGravity(TaskSpaceLaw):
    NAME = "op_pd_gravity"
    NEEDS = frozenset({"cartesian"})
    PARAMS = (
        ParamSpec("KP", "matrix", 200.0, "K_P of eq 4.1 on x_d - x_e, 3x3 in base axes (N/m)", min=0.0, size=3),
        ParamSpec("KD", "matrix", 40.0, "K_D of eq 4.1 on -J_A q̇, 3x3 in base axes (N s/m)", min=0.0, size=3),
        ParamSpec("gravity_compensation", "bool", True, "add g(q) from the controller's model (eq 4.1)"),
        ParamSpec("velocity_feedback", "choice", "x_dot",
                  "damp -K_D J_A q̇ (eq 4.1, set-point regulation) or K_D (ẋ_d - J_A q̇) (tracking)",
                  choices=("x_dot", "error_rate")),
    )
    MATRIX_RULES = (("KP", "psd"), ("KD", "psd"))

    def reset(self) -> None:
        self.error = np.zeros(3)
        self.error_rate = np.zeros(3)

    def compute(self, t: float, state: State, reference: References, wrench: np.ndarray | None) -> np.ndarray:
        p = self.p
        x_d, xd_d, _ = self.cartesian(reference)
        k = self.kinematics(state.q, state.qd)
        e = x_d - k.x
        v = k.xd if p["velocity_feedback"] == "x_dot" else k.xd - xd_d
        self.error, self.error_rate = e, -v
        self.manipulability_only(k.JP)
        tau = k.JP.T @ (p["KP"] @ e - p["KD"] @ v)
        if p["gravity_compensation"]:
            tau = tau + self.model.gravity(state.q)
        return tau

    def diagnostics(self) -> tuple[list[str], np.ndarray]:
        """error_* = x̃ = x_d − x_e, error_rate_* = −J_A q̇ (x_dot) or ẋ_d − J_A q̇ (m, m/s, base axes);
        manipulability = |det J_P|."""
        labels = [*labels3("error"), *labels3("error_rate"), "manipulability"]
        return labels, np.concatenate([self.error, self.error_rate, [self.manipulability]])


def linearised_modes(model, q, KP, KD) -> tuple[np.ndarray, np.ndarray]:
    """Poles (6, slowest first) of eq 4.1 linearised at an equilibrium q, and for each the Cartesian
    direction of its mode (rows, |J_P v| normalised to a max of 1)."""
    KP, KD = as_matrix3(KP), as_matrix3(KD)
    B = model.mass_matrix(q)
    J = model.position_jacobian(q)
    Binv = np.linalg.inv(B)
    n = B.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Binv @ J.T @ KP @ J, -Binv @ J.T @ KD @ J]])
    w, V = np.linalg.eig(A)
    order = np.argsort(-w.real, kind="stable")
    dirs = np.abs(J @ V[:n, order]).T
    dirs /= np.maximum(dirs.max(axis=1, keepdims=True), 1e-300)
    return w[order], dirs


LAW = OpPDGravity
