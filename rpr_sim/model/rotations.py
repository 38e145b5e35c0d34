"""Rotations as the messages carry them: quaternions (x, y, z, w) with w >= 0, from rotation matrices."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["quaternion_floats", "quaternion_from_matrix", "quaternions_from_matrices"]


def quaternion_from_matrix(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) of a rotation matrix (Shepperd's method), w >= 0."""
    return np.array(quaternion_floats(np.asarray(R)[:3, :3].tolist()))


def quaternion_floats(R: list[list[float]]) -> tuple[float, float, float, float]:
    """quaternion_from_matrix on the rotation's rows as Python floats (4x faster than on numpy)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R[0][:3], R[1][:3], R[2][:3]
    tr = r00 + r11 + r22
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = ((r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s, 0.25 * s)
    elif r00 > r11 and r00 > r22:
        s = math.sqrt(1.0 + r00 - r11 - r22) * 2
        q = (0.25 * s, (r01 + r10) / s, (r02 + r20) / s, (r21 - r12) / s)
    elif r11 > r22:
        s = math.sqrt(1.0 + r11 - r00 - r22) * 2
        q = ((r01 + r10) / s, 0.25 * s, (r12 + r21) / s, (r02 - r20) / s)
    else:
        s = math.sqrt(1.0 + r22 - r00 - r11) * 2
        q = ((r02 + r20) / s, (r12 + r21) / s, 0.25 * s, (r10 - r01) / s)
    return q if q[3] >= 0 else (-q[0], -q[1], -q[2], -q[3])


def quaternions_from_matrices(R: np.ndarray) -> np.ndarray:
    """quaternion_from_matrix for a stack of rotations (B, 3, 3) -> (B, 4): the same operations per
    branch on columns, so each row has the same bits."""
    R = np.asarray(R, dtype=float)
    r00, r01, r02 = R[:, 0, 0], R[:, 0, 1], R[:, 0, 2]
    r10, r11, r12 = R[:, 1, 0], R[:, 1, 1], R[:, 1, 2]
    r20, r21, r22 = R[:, 2, 0], R[:, 2, 1], R[:, 2, 2]
    tr = r00 + r11 + r22
    out = np.empty((len(R), 4))
    i = tr > 0
    s = np.sqrt(tr[i] + 1.0) * 2
    out[i] = np.column_stack(((r21[i] - r12[i]) / s, (r02[i] - r20[i]) / s, (r10[i] - r01[i]) / s, 0.25 * s))
    rest = ~i
    i = rest & (r00 > r11) & (r00 > r22)
    s = np.sqrt(1.0 + r00[i] - r11[i] - r22[i]) * 2
    out[i] = np.column_stack((0.25 * s, (r01[i] + r10[i]) / s, (r02[i] + r20[i]) / s, (r21[i] - r12[i]) / s))
    rest &= ~i
    i = rest & (r11 > r22)
    s = np.sqrt(1.0 + r11[i] - r00[i] - r22[i]) * 2
    out[i] = np.column_stack(((r01[i] + r10[i]) / s, 0.25 * s, (r12[i] + r21[i]) / s, (r02[i] - r20[i]) / s))
    i = rest & ~i
    s = np.sqrt(1.0 + r22[i] - r00[i] - r11[i]) * 2
    out[i] = np.column_stack(((r02[i] + r20[i]) / s, (r12[i] + r21[i]) / s, 0.25 * s, (r10[i] - r01[i]) / s))
    out[~(out[:, 3] >= 0)] *= -1.0
    return out
