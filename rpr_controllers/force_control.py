"""Direct force control with an inner position loop (section 5.2), P and PI variants.

    τ = B(q) y + n(q, q̇) + Jᵀ(q) h_e
    y = J⁻¹ M_d⁻¹ (−K_D ẋ_e + K_P (x_f − x_e) − M_d J̇ q̇)
    x_f = origin + C_F (f_d − f_e)                               (variant "P")
    x_f = origin + C_F (f_d − f_e) + C_I ∫ (f_d − f_e) dt        (variant "PI")

SIGNS. f_e is the force part of h_e, the force the end effector exerts ON the environment (base axes),
and f_d is in the same convention (f_d = [−2, 0, 0] N: push along −x). For any environment that resists
(a spring, h_e = K_e (x_e − x_rest) in this convention, K_e positive semidefinite) C_F and C_I must be
POSITIVE semidefinite: pushing further raises f_e, which lowers x_f, which pulls back: negative
feedback. Per axis with the inner loop closed, M_d ẍ + (K_D + K_P C_F d_e) ẋ + K_P (1 + C_F k_e) x = ...,
stable for every C_F >= 0, whereas a negative C_F (what the environment-on-end-effector sign would
need) gives a stiffness K_P (1 − |C_F| k_e), unstable against any spring stiffer than 1/|C_F|. Negative
gains are refused. With the PI variant and a spring-damper (k_e, d_e) the x-axis characteristic
polynomial is M_d s³ + (K_D + K_P C_F d_e) s² + K_P (1 + C_F k_e + C_I d_e) s + K_P C_I k_e: Routh
requires (K_D + K_P C_F d_e)(1 + C_F k_e + C_I d_e) > M_d C_I k_e.

ORIGIN. The report writes x_f = C_F (f_d − f_e), a position measured from the base origin, which on
this arm lies outside the workspace (0.15 m from the shoulder axis, inside the l1 = 0.4 m circle): with
zero force error the inner loop would pull the end effector toward it. ``origin`` is the point x_f is
measured from: ``origin_mode: parameter`` uses the ``origin`` parameter (0 = the report's form),
``initial`` (the default) the end-effector position at the first step after a reset. On axes with no
force error x_f = origin: the end effector holds there. Static balance of the P variant per axis against
a spring (surface at x_s, h_e = k_e (x − x_s) while in contact):
f_e = k_e (x_0 − x_s + C_F f_d) / (1 + C_F k_e), so with origin x_0 = x_s the force error is
f_d / (1 + C_F k_e); the PI variant removes it.

INTEGRAL. Integrated (rectangle rule, dt from the step times) only while a wrench is measured,
‖f_e‖ > ``contact_threshold`` (the report's logical OR on the wrench components), so it does not wind
up on the approach nor after a contact loss; frozen while the previous command saturated; and clamped
so that every component of C_I ∫ stays within ±``integral_limit`` (m). ``integral_gate``:

- ``freeze``: exactly the report's gate: out of contact the integral holds its value. This can
  deadlock: an impact that bounces the end effector off a stiff surface leaves a large force error of
  the opposite sign in the integral, which then holds the end effector just off the surface for ever
  (seen with M_d = diag(5, 1, 1) against a 10 kN/m spring).
- ``contact`` (the default): as ``freeze``, but out of contact each component may move toward zero
  (by the same rectangle rule, stopping at zero): it never winds up (|∫| never grows out of contact),
  and a bounce unwinds until the end effector returns to the surface.
- ``always``: integrate in free space too (wind-up, for comparison).

For the approach from free space, origin + C_F f_d must lie inside the environment: out of contact the
end effector goes to x_f = origin + C_F f_d (+ the held integral).

M_d is a full symmetric positive definite 3x3 (off-diagonal terms couple the axes: a force error on x
accelerates y too); K_P, K_D, C_F, C_I are 3x3 with positive semidefinite symmetric parts. J⁻¹ is the
damped least-squares inverse of task_space (manipulability and damping in the diagnostics). Jᵀh_e uses
the full geometric Jacobian, so it cancels the measured wrench exactly as eq 2.3 applies it.

:class:`ForceControl` also carries section 5.3 (parallel_force_position.py), which adds x_d in the
inner loop.
"""

from __future__ import annotations

import numpy as np

from rpr_controllers.base import ParamSpec, References, State
from rpr_controllers.task_space import DLS_PARAMS, TaskSpaceLaw, clamp_integral, labels3

GAIN_PARAMS = (
    ParamSpec("Md", "matrix", 1.0, "M_d, the desired inertia: symmetric positive definite 3x3 (kg)",
              min=0.0, size=3),
    ParamSpec("KP", "matrix", 400.0, "K_P of the inner position loop, 3x3 (N/m)", min=0.0, size=3),
    ParamSpec("KD", "matrix", 40.0, "K_D on -ẋ_e, 3x3 (N s/m)", min=0.0, size=3),
    ParamSpec("CF", "matrix", 0.005, "C_F, force error to x_f, 3x3 (m/N); >= 0 with the h_e convention",
              min=0.0, size=3),
    ParamSpec("CI", "matrix", 0.02, "C_I, integral of the force error to x_f, 3x3 (m/(N s)); PI variant",
              min=0.0, size=3),
    ParamSpec("variant", "choice", "PI", "P: x_f = C_F (f_d - f_e); PI: + C_I ∫(f_d - f_e) dt",
              choices=("P", "PI")),
    ParamSpec("contact_threshold", "scalar", 0.05,
              "the integral runs only while |f_e| exceeds this (N): the report's logical OR", min=0.0),
    ParamSpec("integral_gate", "choice", "contact",
              "contact: integrate only while a wrench is measured, in free space only unwind toward 0; "
              "freeze: the report's gate, frozen in free space; always: integrate everywhere (winds up)",
              choices=("contact", "freeze", "always")),
    ParamSpec("integral_limit", "scalar", 0.05,
              "anti-windup: each component of C_I ∫(f_d - f_e) is clamped to +- this (m)", min=0.0),
    ParamSpec("wrench_compensation", "bool", True, "add J^T h_e (the measured wrench) to the torque"),
    ParamSpec("friction_compensation", "bool", True, "add the model's joint friction"),
)


def unwind(s: np.ndarray, step: np.ndarray) -> np.ndarray:
    """The free-space rule of integral_gate = contact: a component moves only toward zero, and stops there."""
    out = s.copy()
    toward = step * s < 0.0
    out[toward] = np.where(np.abs(step[toward]) >= np.abs(s[toward]), 0.0, s[toward] + step[toward])
    return out


class ForceControl(TaskSpaceLaw):
    NAME = "force_control"
    NEEDS = frozenset({"force", "wrench"})
    PARAMS = (
        *GAIN_PARAMS,
        ParamSpec("origin_mode", "choice", "initial",
                  "where x_f is measured from: the first end-effector position (initial) or 'origin'",
                  choices=("initial", "parameter")),
        ParamSpec("origin", "vector", 0.0, "with origin_mode = parameter: the point x_f is measured from "
                  "(m, base axes); 0 = the report's form", size=3),
        *DLS_PARAMS,
    )
    MATRIX_RULES = (("Md", "spd"), ("KP", "psd"), ("KD", "psd"), ("CF", "psd"), ("CI", "psd"))
    #: section 5.3 adds x_d to the inner loop
    POSITION_REFERENCE = False

    def on_param_change(self, name: str) -> None:
        self.Md_inv = np.linalg.inv(self.p["Md"])
        if name == "CI" or name == "integral_limit":
            self.integral = clamp_integral(self.integral, self.p["CI"], self.p["integral_limit"])

    def reset(self) -> None:
        self.integral = np.zeros(3)
        self.integral_active = False
        self.last_t: float | None = None
        self.origin_initial: np.ndarray | None = None
        self.force_error = np.zeros(3)
        self.x_f = np.zeros(3)
        self.error = np.zeros(3)

    def origin(self, x: np.ndarray) -> np.ndarray:
        if self.p["origin_mode"] == "parameter":
            return self.p["origin"]
        if self.origin_initial is None:
            self.origin_initial = x.copy()
        return self.origin_initial

    def compute(self, t: float, state: State, reference: References, wrench: np.ndarray | None) -> np.ndarray:
        p = self.p
        q, qd = state.q, state.qd
        f_d = self.force_reference(reference)
        h_e = self.measured_wrench(wrench)
        f_e = h_e[:3]
        k = self.kinematics(q, qd)
        ef = f_d - f_e
        self.force_error = ef

        # the integral action (PI), gated by the contact and clamped
        dt = 0.0 if self.last_t is None else max(0.0, t - self.last_t)
        self.last_t = t
        pi = p["variant"] == "PI"
        gate = p["integral_gate"]
        contact = float(np.linalg.norm(f_e)) > p["contact_threshold"]
        self.integral_active = pi and dt > 0.0 and not self.saturated.any() and (contact or gate == "always")
        if self.integral_active:
            self.integral = clamp_integral(self.integral + ef * dt, p["CI"], p["integral_limit"])
        elif pi and dt > 0.0 and gate == "contact" and not contact:
            self.integral = unwind(self.integral, ef * dt)
        x_f = p["CF"] @ ef
        if pi:
            x_f = x_f + p["CI"] @ self.integral

        # the inner position loop
        xdd_ff = np.zeros(3)
        if self.POSITION_REFERENCE:
            x_d, xd_d, xdd_d = self.cartesian(reference)
            target = x_f + x_d
            if p["velocity_feedback"] == "error_rate":
                v_err, xdd_ff = xd_d - k.xd, xdd_d
            else:
                v_err = -k.xd
        else:
            target = x_f + self.origin(k.x)
            v_err = -k.xd
        self.x_f = x_f
        self.error = target - k.x
        a = xdd_ff + self.Md_inv @ (p["KD"] @ v_err + p["KP"] @ self.error)
        y = self.joint_acceleration(k.JP, a, qd, self.model.jdot_qdot(q, qd)[:3])
        return self.torque(q, qd, y, k.J if p["wrench_compensation"] else None, h_e)

    def diagnostics(self) -> tuple[list[str], np.ndarray]:
        """force_error_* = f_d − f_e (N, h_e convention); x_f_* = C_F (f_d − f_e) + C_I ∫, the offset the
        force loop adds to origin (5.2) or to x_d (5.3) (m); integral_* = C_I ∫(f_d − f_e) dt, its integral
        part (m); error_* = the inner loop's setpoint minus x_e (m); integral_active = 1 while integrating;
        manipulability, sigma_min (m), damping (the DLS λ, m)."""
        labels = [*labels3("force_error"), *labels3("x_f"), *labels3("integral"), *labels3("error"),
                  "integral_active", "manipulability", "sigma_min", "damping"]
        ci = self.p["CI"] @ self.integral
        return labels, np.concatenate([self.force_error, self.x_f, ci, self.error,
                                       [float(self.integral_active), self.manipulability, self.sigma_min,
                                        self.damping]])


LAW = ForceControl
