"""Parallel force/position control (section 5.3): the force control of section 5.2 with the position
reference x_d added in the inner loop,

    τ = B(q) y + n(q, q̇) + Jᵀ(q) h_e
    y = J⁻¹ M_d⁻¹ (−K_D ẋ_e + K_P (x_f − x_e + x_d) − M_d J̇ q̇),
    x_f = C_F (f_d − f_e) + C_I ∫ (f_d − f_e) dt     (C_I only in the PI variant),

with every sign, gain check, gate and clamp of force_control.py (C_F, C_I >= 0 with f_e = h_e, the force
the end effector exerts on the environment). x_d plays the role of force_control's ``origin``.

At equilibrium x_e = x_d + x_f. Along directions where the environment does not resist, f_e = f_d = 0
there and x_f stays 0, so x_e reaches x_d. Along a resisting direction the PI variant drives f_e to
f_d: x_d − x_e is whatever offset that force needs, compensated by C_I ∫, so x_e does not reach x_d
(the force wins). With the P variant x_f = C_F (f_d − f_e) only and a spring (surface x_s, stiffness
k_e), f_e = k_e (x_d − x_s + C_F f_d) / (1 + C_F k_e) per axis.

``velocity_feedback``: "x_dot" is the report's −K_D ẋ_e; "error_rate" uses K_D (ẋ_d − ẋ_e) and feeds
ẍ_d forward (y = J⁻¹(ẍ_d + M_d⁻¹(...) − J̇q̇)) for moving x_d.
"""

from __future__ import annotations

from rpr_controllers.base import ParamSpec
from rpr_controllers.force_control import GAIN_PARAMS, ForceControl
from rpr_controllers.task_space import DLS_PARAMS


class ParallelForcePosition(ForceControl):
    NAME = "parallel_force_position"
    NEEDS = frozenset({"cartesian", "force", "wrench"})
    PARAMS = (
        *GAIN_PARAMS,
        ParamSpec("velocity_feedback", "choice", "x_dot",
                  "damp -K_D ẋ_e (the report) or K_D (ẋ_d - ẋ_e) with ẍ_d fed forward (moving x_d)",
                  choices=("x_dot", "error_rate")),
        *DLS_PARAMS,
    )
    POSITION_REFERENCE = True


LAW = ParallelForcePosition
