"""What a controller draws on /controller/markers: the desired frame T_d, the compliant frame x_t and
the measured force, from the law, a model and the state. The controller node and core_loop both call
:func:`controller_markers_for`, so that they publish the same bytes. Pure: no rclpy."""

from __future__ import annotations

from typing import Any

import numpy as np

from rpr_interfaces.markers import controller_markers
from rpr_sim.model.rotations import quaternion_from_matrix as _quaternion

__all__ = ["compliant_frame", "controller_markers_for", "desired_frame", "quaternion_from_matrix"]


def quaternion_from_matrix(R) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix, w >= 0 (rpr_sim.model.rotations, as a tuple)."""
    return tuple(float(x) for x in _quaternion(np.asarray(R, dtype=float)))


def desired_frame(reference, model, R_d=None):
    """T_d as (position, quaternion): x_d (with R_d, or parallel to the base) for a Cartesian reference,
    fk(q_d) for a joint reference, None without either. ``model`` needs ``fk`` (a RobotModel; give one
    the law does not use, fk moves its Pinocchio data)."""
    if reference.cartesian is not None:
        quat = (0.0, 0.0, 0.0, 1.0) if R_d is None else quaternion_from_matrix(R_d)
        return np.asarray(reference.cartesian[0], dtype=float), quat
    if reference.joint is not None:
        T = model.fk(np.asarray(reference.joint[0], dtype=float))
        return T[:3, 3].copy(), quaternion_from_matrix(T[:3, :3])
    return None


def compliant_frame(labels, values):
    """x_t from a law's diagnostics (labels x_t_x, x_t_y, x_t_z), or None."""
    try:
        i = list(labels).index("x_t_x")
    except ValueError:
        return None
    if list(labels)[i:i + 3] != ["x_t_x", "x_t_y", "x_t_z"]:
        return None
    return np.asarray(values[i:i + 3], dtype=float)


def controller_markers_for(t_ns: int, *, law, model, q, reference, wrench, labels, values) -> dict[str, Any]:
    """/controller/markers after ``law`` answered state (t_ns, q) with ``reference`` and ``wrench``
    (None unless the law needs it); ``labels, values`` = law.diagnostics(); ``model`` a RobotModel of
    the controller's robot that the law does not use (for fk). What the controller node and core_loop
    both call, so that they publish the same bytes."""
    desired = desired_frame(reference, model, getattr(law, "R_d", None))
    ee = model.fk(np.asarray(q, dtype=float))[:3, 3].copy() if wrench is not None else None
    return controller_markers(t_ns, desired=desired, compliant=compliant_frame(labels, values), ee=ee,
                              force=None if wrench is None else wrench[:3])
