"""Environment models of the report's force-control experiments (sections 5.1-5.4).

A contact model maps the end-effector position ``p`` and linear velocity ``v`` (base axes, m and m/s)
to a wrench.

SIGN CONVENTION. ``wrench_on_ee(p, v)`` returns ``[f; mu]`` (shape (6,), N and N m), the wrench that
the ENVIRONMENT APPLIES ON THE END EFFECTOR, in base axes, at the end-effector point. For these point
contacts ``mu`` is always zero. The wrench the end effector exerts on the environment, the ``h_e`` of
eq 2.3 (``B q'' + ... = tau - J^T h_e``), is its opposite: ``h_e = -wrench_on_ee(p, v)``. Pressing
into a floor below the arm therefore gives ``wrench_on_ee`` an upward (+z) force and ``h_e`` a
downward one.

Models:

- :class:`NoContact`: free space, always zero.
- :class:`PlaneContact`: a half-space environment ``{x : n.x < offset}`` (``n`` the unit outward
  normal, pointing into free space). Penetration ``delta = offset - n.p``; in contact (delta > 0) the
  force is ``k delta n - D v`` (a spring along the normal and viscous damping/friction ``D``, a 3x3
  matrix in base axes, applied only while in contact); out of contact it is zero. When ``unilateral``
  (the default) the normal component of that total force is clamped to >= 0: the surface pushes but
  never pulls, e.g. when the end effector leaves it faster than the spring relaxes.

:func:`contact_from_config` builds the report's environments from YAML (``type``: none, spring_plane
5.1, spring_damper 5.2, spring_friction 5.3-5.4), all of them a :class:`PlaneContact`.

Pure numpy: this module never imports rclpy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rpr_sim.model.config import Section

TYPES = ("none", "spring_plane", "spring_damper", "spring_friction")
_AXES = {"x": 0, "y": 1, "z": 2}


class ContactModel:
    """Base class: an environment that maps end-effector position and velocity to a wrench on it."""

    #: the wrench is zero wherever the end effector is (no pose or twist needs to be read for it)
    free_space = False

    def wrench_on_ee(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """[f; mu], shape (6,): what the environment applies on the end effector (base axes)."""
        raise NotImplementedError

    def penetration(self, p: np.ndarray) -> float:
        """How deep p is inside the environment (m): > 0 in contact, <= 0 in free space."""
        raise NotImplementedError

    def in_contact(self, p: np.ndarray) -> bool:
        return self.penetration(p) > 0.0

    def describe(self) -> dict[str, Any]:
        """Plain-data description (for markers and logs); ``type`` names the model."""
        raise NotImplementedError


class NoContact(ContactModel):
    """Free space: no environment, the wrench is always zero."""

    free_space = True

    def wrench_on_ee(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.zeros(6)

    def penetration(self, p: np.ndarray) -> float:
        return -math.inf

    def describe(self) -> dict[str, Any]:
        return {"type": "none"}


def _damping_matrix(damping: Any) -> np.ndarray:
    """A scalar (times identity), 3 diagonal entries, or a full 3x3 matrix; every form must be >= 0
    (entries for the diagonal forms, positive semidefinite for the full one: it must dissipate)."""
    try:
        d = np.array(damping, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"damping: expected a number, 3 numbers or a 3x3 matrix, got {damping!r}") from None
    if d.ndim == 0:
        d = np.eye(3) * float(d)
    elif d.shape == (3,):
        d = np.diag(d)
    elif d.shape != (3, 3):
        raise ValueError(f"damping: expected a number, 3 numbers or a 3x3 matrix, got shape {d.shape}")
    if not np.all(np.isfinite(d)):
        raise ValueError(f"damping: expected finite numbers, got {damping!r}")
    sym = 0.5 * (d + d.T)
    if np.any(np.diag(d) < 0.0) or np.linalg.eigvalsh(sym).min() < -1e-12 * max(1.0, np.abs(d).max()):
        raise ValueError(f"damping: must be >= 0 (positive semidefinite), got {d.tolist()}")
    return d


class PlaneContact(ContactModel):
    """A half-space environment ``{x : n.x < offset}`` with a normal spring and viscous damping.

    ``normal`` is normalised (the zero vector is refused); it points out of the environment into free
    space. ``stiffness`` k (N/m, >= 0) acts along the normal; ``damping`` D (N s/m, >= 0) is a scalar,
    3 diagonal entries or a 3x3 matrix in base axes, and only acts while in contact. With
    ``unilateral`` the normal component of the total force is clamped to >= 0 (push only). ``label``
    is the ``type`` reported by :meth:`describe` (the config type that built it).
    """

    def __init__(self, normal: Any, offset: float, stiffness: float, damping: Any = (0.0, 0.0, 0.0),
                 unilateral: bool = True, *, label: str = "plane"):
        n = np.array(normal, dtype=np.float64).reshape(-1)
        if n.shape != (3,) or not np.all(np.isfinite(n)):
            raise ValueError(f"normal: expected 3 finite numbers, got {normal!r}")
        norm = float(np.linalg.norm(n))
        if norm < 1e-12:
            raise ValueError("normal: must not be the zero vector")
        if not math.isfinite(offset):
            raise ValueError(f"offset: expected a finite number, got {offset!r}")
        if not (math.isfinite(stiffness) and stiffness >= 0.0):
            raise ValueError(f"stiffness: expected a number >= 0, got {stiffness!r}")
        self.normal = n / norm
        self.offset = float(offset)
        self.stiffness = float(stiffness)
        self.damping = _damping_matrix(damping)
        self.unilateral = bool(unilateral)
        self.label = label
        self._n0, self._n1, self._n2 = (float(x) for x in self.normal)
        self._has_damping = bool(np.any(self.damping))

    def penetration(self, p: np.ndarray) -> float:
        return self.offset - (self._n0 * p[0] + self._n1 * p[1] + self._n2 * p[2])

    def force_on_ee(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The force part of :meth:`wrench_on_ee`, shape (3,)."""
        delta = self.penetration(p)
        if delta <= 0.0:
            return np.zeros(3)
        f = (self.stiffness * delta) * self.normal
        if self._has_damping:
            f -= self.damping @ np.asarray(v, dtype=np.float64)
            if self.unilateral:
                fn = self._n0 * f[0] + self._n1 * f[1] + self._n2 * f[2]
                if fn < 0.0:
                    f -= fn * self.normal
        return f

    def wrench_on_ee(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        w = np.zeros(6)
        w[:3] = self.force_on_ee(p, v)
        return w

    def describe(self) -> dict[str, Any]:
        return {
            "type": self.label,
            "normal": self.normal.tolist(),
            "offset": self.offset,
            "point": (self.offset * self.normal).tolist(),  # the point of the surface nearest the origin
            "stiffness": self.stiffness,
            "damping": self.damping.tolist(),
            "unilateral": self.unilateral,
        }


def _axis(section: Section, key: str = "axis") -> np.ndarray:
    """``x``, ``y``, ``z`` or a 3-vector (normalised)."""
    value = section.raw(key)
    if isinstance(value, str):
        if value.lower() not in _AXES:
            raise section.error(key, f"expected x, y, z or a 3-vector, got '{value}'")
        a = np.zeros(3)
        a[_AXES[value.lower()]] = 1.0
        return a
    if not isinstance(value, list | tuple):
        raise section.error(key, f"expected x, y, z or a 3-vector, got {value!r}")
    a = np.array(section.vector(key, length=3))
    norm = float(np.linalg.norm(a))
    if norm < 1e-12:
        raise section.error(key, "must not be the zero vector")
    return a / norm


def contact_from_config(section: Section) -> ContactModel:
    """Build an environment from a YAML mapping; raises ConfigError naming the bad key.

    ``type: none`` has no other key. The three plane types share::

        axis:       x | y | z | [ax, ay, az]   the surface normal's line (a vector is normalised)
        side:       +1 | -1   which way along axis is free space (the outward normal is side * axis)
        position:   where the surface is along axis (m): the plane axis . x = position
        stiffness:  >= 0, N/m, along the normal only
        unilateral: true (default): push only

    and add
      - spring_plane (5.1):    nothing (no damping);
      - spring_damper (5.2):   ``damping``: >= 0, a scalar or 3 numbers, N s/m, diagonal in base axes
        (x, y, z), applied in contact;
      - spring_friction (5.3, 5.4): ``friction``: >= 0, one number, N s/m, viscous friction on the two
        axes orthogonal to ``axis`` only (``friction * (I - n n^T)``), applied in contact.
    """
    typ = section.string("type", choices=TYPES)
    if typ == "none":
        section.done()
        return NoContact()
    a = _axis(section)
    side = section.number("side")
    if side not in (1.0, -1.0):
        raise section.error("side", f"expected +1 or -1 (the side of free space along axis), got {side:g}")
    position = section.number("position")
    stiffness = section.number("stiffness", min=0.0)
    unilateral = section.boolean("unilateral", True)
    n = side * a
    if typ == "spring_plane":
        damping: Any = np.zeros((3, 3))
    elif typ == "spring_damper":
        damping = section.vector("damping", length=3, min=0.0)
    else:
        c = section.number("friction", min=0.0)
        damping = c * (np.eye(3) - np.outer(n, n))
    section.done()
    return PlaneContact(n, side * position, stiffness, damping, unilateral, label=typ)


__all__ = ["TYPES", "ContactModel", "NoContact", "PlaneContact", "contact_from_config"]
