"""The model layer: the robot description (YAML, URDF) and its Pinocchio model.

It needs numpy, Pinocchio and PyYAML only, and of the project only :mod:`rpr_interfaces` (frame names).
``from rpr_sim.model import load_robot, RobotModel`` is the usual entry; the names load lazily, so that
``rpr_sim.model.config`` imports without Pinocchio.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rpr_sim.model.robot import RobotModel, UnreachableError, euler_zyz, load_robot, parse_robot, within_limits

__all__ = ["RobotModel", "UnreachableError", "euler_zyz", "load_robot", "parse_robot", "within_limits"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from rpr_sim.model import robot

        return getattr(robot, name)
    raise AttributeError(f"module 'rpr_sim.model' has no attribute '{name}'")
