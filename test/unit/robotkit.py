"""Helpers the unit tests share: variants of the shipped arm written to temporary robot files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

ROBOTS = Path(__file__).resolve().parents[2] / "config" / "robots"


def write_robot(directory: Path, name: str, **joint_overrides) -> Path:
    """A copy of config/robots/rpr.yaml with some `joints` keys replaced, as <directory>/<name>.yaml."""
    data = yaml.safe_load((ROBOTS / "rpr.yaml").read_text())
    data["joints"].update(joint_overrides)
    path = directory / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


# --- independent numpy kinematics (the tests' own, not Pinocchio's) ---------------------------

def rot_z(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def rot_x(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def dh(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    """Standard DH: A = Rz(theta) Tz(d) Tx(a) Rx(alpha), as a product of elementary transforms."""
    return rot_z(theta) @ trans(z=d) @ trans(x=a) @ rot_x(alpha)


def rot_log(R: np.ndarray) -> np.ndarray:
    """The rotation vector of R (axis times angle), for angles away from pi."""
    angle = math.acos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return 0.5 * w if angle < 1e-12 else angle / (2.0 * math.sin(angle)) * w
