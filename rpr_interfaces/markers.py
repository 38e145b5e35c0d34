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

Messages are plain dicts in :mod:`rpr_interfaces.bag`'s representation (``BagWriter.write_message`` and
``encode_cdr`` take them); :func:`encode` serialises the builders' output to CDR in about 5 µs a
marker, byte for byte what the dynamic encoder gives in about 150 (plus the wire's padding to 4 bytes;
test_visualization). Nodes publish those bytes (``Publisher.publish`` takes them) and core_loop writes
the same bytes to its bag.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np

from rpr_interfaces.bag import header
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
        "header": header(t_ns, frame_id),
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


# --- CDR -------------------------------------------------------------------------------------------
# Plain little-endian CDR as rpr_interfaces.bag writes it: alignment counts from the end of the 4-byte
# encapsulation header, so a position p is 4-aligned when p % 4 == 0 and 8-aligned when (p - 4) % 8 == 0.

_HDR = b"\x00\x01\x00\x00"
_u32 = struct.Struct("<I").pack
_i32x3 = struct.Struct("<iii").pack
_time = struct.Struct("<iI").pack
_pose_scale = struct.Struct("<10d").pack
_rgba = struct.Struct("<4f").pack
_xyz_d = struct.Struct("<3d").pack
_Z = (b"", b"\0", b"\0\0", b"\0\0\0", b"\0\0\0\0", b"\0" * 5, b"\0" * 6, b"\0" * 7)
_EMPTY_STR = b"\x01\0\0\0\0"
_strings: dict[str, bytes] = {}


def _string(s: str) -> bytes:
    b = _strings.get(s)
    if b is None:
        e = s.encode("utf-8")
        b = _u32(len(e) + 1) + e + b"\0"
        if len(_strings) < 256:
            _strings[s] = b
    return b


def _marker_cdr(b: bytearray, m: dict[str, Any]) -> None:
    b += _Z[-len(b) & 3]
    st = m["header"]["stamp"]
    b += _time(st["sec"], st["nanosec"])
    b += _string(m["header"]["frame_id"])
    b += _Z[-len(b) & 3]
    b += _string(m["ns"])
    b += _Z[-len(b) & 3]
    b += _i32x3(m["id"], m["type"], m["action"])
    b += _Z[(4 - len(b)) & 7]
    p, o, s = m["pose"]["position"], m["pose"]["orientation"], m["scale"]
    b += _pose_scale(p["x"], p["y"], p["z"], o["x"], o["y"], o["z"], o["w"], s["x"], s["y"], s["z"])
    c = m["color"]
    b += _rgba(c["r"], c["g"], c["b"], c["a"])
    b += b"\0" * 8  # lifetime (0 s: forever); 4-aligned after the 4 floats
    b += b"\0"  # frame_locked
    b += _Z[-len(b) & 3]
    pts = m["points"]
    b += _u32(len(pts))
    if pts:
        b += _Z[(4 - len(b)) & 7]
        for pt in pts:
            b += _xyz_d(pt["x"], pt["y"], pt["z"])
    b += _Z[-len(b) & 3]
    # colors [], texture_resource "", texture (header 0 "", format "", data []), uv_coordinates []
    b += b"\0\0\0\0" + _EMPTY_STR
    b += _Z[-len(b) & 3]
    b += b"\0" * 8 + _EMPTY_STR
    b += _Z[-len(b) & 3]
    b += _EMPTY_STR
    b += _Z[-len(b) & 3]
    b += b"\0\0\0\0\0\0\0\0"  # texture.data [], uv_coordinates []
    b += _string(m["text"])
    b += _Z[-len(b) & 3]
    b += _EMPTY_STR  # mesh_resource
    b += _Z[-len(b) & 3]
    b += _EMPTY_STR  # mesh_file.filename
    b += _Z[-len(b) & 3]
    b += b"\0\0\0\0"  # mesh_file.data []
    b += b"\0"  # mesh_use_embedded_materials


def encode(msg: dict[str, Any]) -> bytes:
    """CDR bytes of a MarkerArray dict made by these builders (every Marker field they set; the others
    at their defaults), for Publisher.publish and BagWriter.write. Zero-padded to a multiple of 4 bytes,
    as rmw_fastrtps sends (and the recorder records) it: the graph's bag and core_loop's then hold the
    same bytes; without the padding they equal rpr_interfaces.bag.encode_cdr's."""
    b = bytearray(_HDR)
    markers = msg["markers"]
    b += _u32(len(markers))
    for m in markers:
        _marker_cdr(b, m)
    b += _Z[-len(b) & 3]
    return bytes(b)
