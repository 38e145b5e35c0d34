"""visualization_msgs/MarkerArray builders for the bags and Foxglove's 3D panel. Pure: no rclpy.

Two topics (both in ``base_link``):

- ``/environment/markers`` (the environment node, transient local, once at start): the contact plane as
  a thin CUBE whose top face is the surface (its z axis along the outward normal), its spring axis as
  an ARROW from the surface along the normal (the direction the environment pushes), and a
  TEXT_VIEW_FACING label with the stiffness.
- ``/controller/markers`` (the controller node, every :data:`MARKERS_EVERY` answered states): the
  desired frame T_d as a CUBE (x_d with the law's R_d for a Cartesian reference, fk(q_d) for a joint
  reference), the compliant frame x_t as a SPHERE (laws whose diagnostics carry ``x_t_*``: admittance),
  and the measured force h_e (/ee_wrench: what the end effector exerts on the environment) as an ARROW
  from the end effector, :data:`FORCE_SCALE` m per N; below 1e-6 N the arrow is deleted.

Messages are plain dicts in :mod:`rpr_interfaces.wire`'s representation (``BagWriter.write_message`` and
``wire.encode`` take them); :func:`encode` (the codec's :func:`rpr_interfaces.wire.marker_array_bytes`)
serialises the builders' output to CDR in about 5 µs a marker, byte for byte what the generic encoder gives
in about 150 (plus the wire's padding to 4 bytes; test_visualization). Nodes publish those bytes
(``Publisher.publish`` takes them) and core_loop writes the same bytes to its bag.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rpr_interfaces import wire as W
from rpr_interfaces.topics import BASE_FRAME

__all__ = [
    "FORCE_SCALE", "MARKERS_EVERY", "MARKER_ARRAY_TYPE", "controller_markers", "encode",
    "environment_markers", "has_markers", "marker", "quaternion_z_to",
]

MARKER_ARRAY_TYPE = "visualization_msgs/msg/MarkerArray"
ARROW, CUBE, SPHERE, TEXT_VIEW_FACING = 0, 1, 2, 9
ADD, DELETE = 0, 2
#: /controller/markers is published on answered states 0, N, 2N, ... (lockstep: steps k % N == 0)
MARKERS_EVERY = 20
#: the force arrow's length per newton (m/N): 10 N is a 10 cm arrow
FORCE_SCALE = 0.01
FORCE_MIN = 1e-6
PLANE_SIZE = 1.2  # m, the contact plane's side (the arm reaches about 1 m)
PLANE_THICKNESS = 0.004
AXIS_LENGTH = 0.15  # m, the spring-axis arrow
FRAME_CUBE = 0.04  # m, the side of the T_d cube
COMPLIANT_SPHERE = 0.03

COLORS = {
    "plane": (0.55, 0.7, 0.9, 0.45),
    "spring": (0.1, 0.45, 0.95, 1.0),
    "text": (1.0, 1.0, 1.0, 1.0),
    "desired": (0.2, 0.85, 0.3, 0.6),
    "compliant": (1.0, 0.6, 0.1, 0.9),
    "force": (0.9, 0.1, 0.1, 1.0),
}


# --- geometry ------------------------------------------------------------------------------------

def quaternion_z_to(n) -> tuple[float, float, float, float]:
    """The smallest rotation taking the z axis onto the direction n, as (x, y, z, w)."""
    n = np.asarray(n, dtype=float)
    n = n / np.linalg.norm(n)
    a = np.array([-n[1], n[0], 0.0])  # z x n
    s = float(np.linalg.norm(a))
    half = 0.5 * math.atan2(s, float(n[2]))
    a = a / s if s > 1e-300 else np.array([1.0, 0.0, 0.0])  # n = +-z: any axis orthogonal to z
    sh = math.sin(half)
    return (float(a[0] * sh), float(a[1] * sh), 0.0, math.cos(half))


def _xyz(v) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


# --- builders ------------------------------------------------------------------------------------

def marker(ns: str, id: int, type: int, t_ns: int = 0, *, position=(0.0, 0.0, 0.0),
           orientation=(0.0, 0.0, 0.0, 1.0), scale=(1.0, 1.0, 1.0), color=(1.0, 1.0, 1.0, 1.0), points=(),
           text: str = "", action: int = ADD, frame_id: str = BASE_FRAME) -> dict[str, Any]:
    """One visualization_msgs/Marker dict (lifetime 0: it stays until replaced or deleted)."""
    x, y, z, w = (float(v) for v in orientation)
    return {
        "header": W.header(t_ns, frame_id),
        "ns": ns, "id": int(id), "type": int(type), "action": int(action),
        "pose": {"position": _xyz(position), "orientation": {"x": x, "y": y, "z": z, "w": w}},
        "scale": _xyz(scale),
        "color": dict(zip("rgba", (float(c) for c in color), strict=True)),
        "points": [_xyz(p) for p in points],
        "text": text,
    }


def environment_markers(description: dict[str, Any], t_ns: int = 0) -> dict[str, Any]:
    """/environment/markers from a contact model's ``describe()`` (rpr_sim.world.contact): empty for free
    space; for a plane, the plane (CUBE), its spring axis (ARROW) and a label (TEXT_VIEW_FACING)."""
    if "normal" not in description:
        return {"markers": []}
    n = np.asarray(description["normal"], dtype=float)
    n = n / np.linalg.norm(n)
    point = np.asarray(description.get("point", float(description["offset"]) * n), dtype=float)
    quat = quaternion_z_to(n)
    tip = point + AXIS_LENGTH * n
    k = float(description.get("stiffness", 0.0))
    label = f"{description.get('type', 'plane')}: k = {k:g} N/m"
    damping = np.asarray(description.get("damping", np.zeros((3, 3))), dtype=float)
    if np.any(damping):
        label += f", D = {float(np.max(np.abs(damping))):g} N s/m"
    return {"markers": [
        marker("environment/plane", 0, CUBE, t_ns, position=point - 0.5 * PLANE_THICKNESS * n, orientation=quat,
               scale=(PLANE_SIZE, PLANE_SIZE, PLANE_THICKNESS), color=COLORS["plane"]),
        marker("environment/spring_axis", 0, ARROW, t_ns, points=(point, tip), scale=(0.01, 0.02, 0.03),
               color=COLORS["spring"]),
        marker("environment/label", 0, TEXT_VIEW_FACING, t_ns, position=tip + 0.03 * n, scale=(0.0, 0.0, 0.03),
               color=COLORS["text"], text=label),
    ]}


def controller_markers(t_ns: int, *, desired=None, compliant=None, ee=None, force=None) -> dict[str, Any]:
    """/controller/markers: ``desired`` = (position, (x, y, z, w)) of T_d, ``compliant`` = x_t,
    ``ee`` and ``force`` = the end-effector position and the measured force h_e (both or neither)."""
    out = []
    if desired is not None:
        p, quat = desired
        out.append(marker("controller/desired", 0, CUBE, t_ns, position=p, orientation=quat,
                          scale=(FRAME_CUBE, FRAME_CUBE, FRAME_CUBE), color=COLORS["desired"]))
    if compliant is not None:
        out.append(marker("controller/compliant", 0, SPHERE, t_ns, position=compliant,
                          scale=(COMPLIANT_SPHERE, COMPLIANT_SPHERE, COMPLIANT_SPHERE), color=COLORS["compliant"]))
    if ee is not None and force is not None:
        f = np.asarray(force, dtype=float)[:3]
        if float(np.linalg.norm(f)) < FORCE_MIN:
            out.append(marker("controller/force", 0, ARROW, t_ns, action=DELETE))
        else:
            p = np.asarray(ee, dtype=float)
            out.append(marker("controller/force", 0, ARROW, t_ns, points=(p, p + FORCE_SCALE * f),
                              scale=(0.01, 0.02, 0.02), color=COLORS["force"]))
    return {"markers": out}


def has_markers(needs) -> bool:
    """Whether a law with these NEEDS publishes /controller/markers (a reference to draw, or a force)."""
    return bool(set(needs) & {"joint", "cartesian", "wrench"})


# --- CDR: the codec's MarkerArray layout (rpr_interfaces.wire); ``encode`` is the name the nodes call ------
encode = W.marker_array_bytes
