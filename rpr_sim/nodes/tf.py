"""TF for the arm: what robot_state_publisher would broadcast for our URDF, computed from q. Pure.

The tree follows the arm's joints, with the URDF's names (:mod:`rpr_sim.model.urdf` builds its joints from
:func:`kinematic_chain` too, so the two cannot disagree)::

    base_link --joint1--> link1 --joint2--> link2 --joint3--> link3 --ee_joint (fixed)--> ee

Each moving joint's transform is its placement in the parent link times the joint's motion (a rotation
about, or a translation along, its axis); they go on ``/tf`` once per joint state. Fixed joints (the end
effector) go on ``/tf_static`` once. Composed from ``base_link``, they equal
:meth:`rpr_sim.model.RobotModel.frame_placements` (test_tf).

:class:`TfTree` computes them with a few float operations per joint (no Pinocchio call), and encodes
``tf2_msgs/msg/TFMessage`` CDR itself, byte for byte what :func:`rpr_interfaces.bag.encode_cdr` gives from the
built-in definition, in about 3 µs (the dynamic encoder takes about 60). :func:`joint_positions` reads
the stamp and the positions out of a raw ``sensor_msgs/msg/JointState`` CDR buffer (what the recorder
receives) without decoding the rest.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np

from rpr_interfaces.topics import BASE_FRAME, NS_PER_S, TF, TF_STATIC
from rpr_sim.model.chain import JointSpec, kinematic_chain
from rpr_sim.model.rotations import quaternion_from_matrix as _plant_quaternion

__all__ = ["TF", "TF_STATIC", "TF_TYPE", "JointSpec", "JointStateReader", "TfTree", "joint_positions",
           "kinematic_chain"]

TF_TYPE = "tf2_msgs/msg/TFMessage"


def _quaternion(R) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix, w >= 0 (rpr_sim.world.plant.quaternion_from_matrix, as a tuple)."""
    return tuple(float(x) for x in _plant_quaternion(np.asarray(R, dtype=float)))


def _qmul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    """Hamilton product of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _cdr_string(s: str) -> bytes:
    e = s.encode("utf-8")
    return struct.pack("<I", len(e) + 1) + e + b"\0"


def _tf_packer(pairs: list[tuple[str, str]]) -> tuple[struct.Struct, list[bytes]]:
    """A struct for a whole TFMessage with these (parent, child) frames: its arguments are, per
    transform, sec, nanosec, the two CDR strings and 7 doubles. Offsets count the 4-byte
    encapsulation header, as in rpr_interfaces.bag: 8-byte alignment is relative to its end."""
    fmt = "<4sI"
    o = 8
    strings: list[bytes] = []
    for parent, child in pairs:
        fid, cid = _cdr_string(parent), _cdr_string(child)
        strings += [fid, cid]
        fmt += "x" * (-o & 3) + "iI"
        o += (-o & 3) + 8
        fmt += f"{len(fid)}s"
        o += len(fid)
        fmt += "x" * (-o & 3) + f"{len(cid)}s"
        o += (-o & 3) + len(cid)
        fmt += "x" * ((4 - o) & 7) + "7d"
        o += ((4 - o) & 7) + 56
    return struct.Struct(fmt), strings


_HDR = b"\x00\x01\x00\x00"


class TfTree:
    """The arm's transforms from q, as values, TFMessage dicts or CDR bytes.

    ``transforms(q)`` -> [(parent, child, (x, y, z), (qx, qy, qz, qw))] for the moving joints;
    ``static_transforms()`` the same for the fixed ones. ``message``/``static_message`` give TFMessage
    dicts for :meth:`rpr_interfaces.bag.BagWriter.write_message`; ``encode``/``encode_static`` the CDR bytes
    for :meth:`rpr_interfaces.bag.BagWriter.write` (the fast path).
    """

    def __init__(self, model, base_frame: str = BASE_FRAME):
        self.base_frame = base_frame
        self.chain = kinematic_chain(model, base_frame)
        self.nq = int(model.nq)
        self.moving = [j for j in self.chain if j.type != "fixed"]
        self.fixed = [j for j in self.chain if j.type == "fixed"]
        self.frames = [base_frame, *(j.child for j in self.chain)]
        # per moving joint: (is_revolute, q index, translation, quaternion of the placement, and for a
        # revolute joint placement ⊗ (axis, 0), so that the rotation at q is cos(q/2) qp + sin(q/2) qa;
        # for a prismatic one R_placement axis, so that the translation at q is p + q R a)
        self._steps = []
        for j in self.moving:
            qp = _quaternion(j.rotation)
            p = tuple(float(x) for x in j.translation)
            if j.type == "revolute":
                self._steps.append((True, j.q_index, p, qp, _qmul(qp, (*j.axis, 0.0))))
            else:
                self._steps.append((False, j.q_index, p, qp, tuple(float(x) for x in j.rotation @ np.array(j.axis))))
        self._pack, strings = _tf_packer([(j.parent, j.child) for j in self.moving])
        self._encode_steps = [(*step, strings[2 * i], strings[2 * i + 1]) for i, step in enumerate(self._steps)]
        self._pack_static, self._strings_static = _tf_packer([(j.parent, j.child) for j in self.fixed])
        self._read = JointStateReader()

    # --- values ---------------------------------------------------------------------------------
    def transforms(self, q) -> list[tuple[str, str, tuple[float, ...], tuple[float, ...]]]:
        vals = self._values(q)
        return [(j.parent, j.child, vals[i][0], vals[i][1]) for i, j in enumerate(self.moving)]

    def static_transforms(self) -> list[tuple[str, str, tuple[float, ...], tuple[float, ...]]]:
        return [(j.parent, j.child, tuple(float(x) for x in j.translation), _quaternion(j.rotation))
                for j in self.fixed]

    def _values(self, q) -> list[tuple[tuple[float, float, float], tuple[float, float, float, float]]]:
        if len(q) != self.nq:
            raise ValueError(f"expected {self.nq} joint positions, got {len(q)}")
        out = []
        cos, sin = math.cos, math.sin
        for revolute, k, p, qp, extra in self._steps:
            v = float(q[k])
            if revolute:
                c, s = cos(0.5 * v), sin(0.5 * v)
                out.append((p, (c * qp[0] + s * extra[0], c * qp[1] + s * extra[1], c * qp[2] + s * extra[2],
                                c * qp[3] + s * extra[3])))
            else:
                out.append(((p[0] + v * extra[0], p[1] + v * extra[1], p[2] + v * extra[2]), qp))
        return out

    def placements(self, q) -> dict[str, np.ndarray]:
        """Every frame's 4x4 pose in the base frame, by composing the tree (what a TF listener gets)."""
        out = {self.base_frame: np.eye(4)}
        for j in self.chain:
            out[j.child] = out[j.parent] @ j.transform(0.0 if j.type == "fixed" else float(q[j.q_index]))
        return out

    # --- messages -------------------------------------------------------------------------------
    @staticmethod
    def _message(t_ns: int, items) -> dict[str, Any]:
        st = {"sec": t_ns // NS_PER_S, "nanosec": t_ns % NS_PER_S}
        return {"transforms": [{"header": {"stamp": st, "frame_id": parent}, "child_frame_id": child,
                                "transform": {"translation": p, "rotation": r}}
                               for parent, child, p, r in items]}

    def message(self, t_ns: int, q) -> dict[str, Any]:
        """The /tf TFMessage dict at stamp t_ns (plain-Python form of rpr_interfaces.bag)."""
        return self._message(t_ns, self.transforms(q))

    def static_message(self, t_ns: int = 0) -> dict[str, Any]:
        """The /tf_static TFMessage dict (the fixed joints)."""
        return self._message(t_ns, self.static_transforms())

    def encode(self, t_ns: int, q) -> bytes:
        """The /tf message's CDR bytes (== rpr_interfaces.bag.encode_cdr(TF_TYPE, self.message(t_ns, q))).
        The hot path of the recorder: about 2 µs for the 3 joints (q a tuple of floats)."""
        if len(q) != self.nq:
            raise ValueError(f"expected {self.nq} joint positions, got {len(q)}")
        sec, nsec = divmod(int(t_ns), NS_PER_S)
        args: list[Any] = [_HDR, len(self._encode_steps)]
        ext = args.extend
        cos, sin = math.cos, math.sin
        for revolute, k, p, qp, ex, fid, cid in self._encode_steps:
            v = float(q[k])
            if revolute:
                c, s = cos(0.5 * v), sin(0.5 * v)
                ext((sec, nsec, fid, cid, p[0], p[1], p[2], c * qp[0] + s * ex[0], c * qp[1] + s * ex[1],
                     c * qp[2] + s * ex[2], c * qp[3] + s * ex[3]))
            else:
                ext((sec, nsec, fid, cid, p[0] + v * ex[0], p[1] + v * ex[1], p[2] + v * ex[2], *qp))
        return self._pack.pack(*args)

    def block(self, t_ns: np.ndarray, q: np.ndarray) -> np.ndarray:
        """encode() for B stamps and (B, nq) positions at once: (B, size) uint8, row k byte for byte
        ``encode(t_ns[k], q[k])`` (the same float operations, column by column)."""
        from rpr_interfaces.wire import arg_offsets, put_doubles, put_stamps, template_rows

        q = np.asarray(q, dtype=float)
        n = len(t_ns)
        if q.shape != (n, self.nq):
            raise ValueError(f"expected {n} rows of {self.nq} joint positions, got shape {q.shape}")
        buf = template_rows(self.encode(0, [0.0] * self.nq), n)
        offsets = arg_offsets(self._pack.format)  # header, count, then per transform sec nsec frame child 7 d
        cos, sin = math.cos, math.sin
        for i, (revolute, k, p, qp, ex, _fid, _cid) in enumerate(self._encode_steps):
            at = 2 + 11 * i
            put_stamps(buf, offsets[at], t_ns)
            v = q[:, k]
            if revolute:
                half = (0.5 * v).tolist()
                c = np.array([cos(x) for x in half])
                s = np.array([sin(x) for x in half])
                cols = [np.full(n, p[0]), np.full(n, p[1]), np.full(n, p[2]), c * qp[0] + s * ex[0],
                        c * qp[1] + s * ex[1], c * qp[2] + s * ex[2], c * qp[3] + s * ex[3]]
            else:
                cols = [p[0] + v * ex[0], p[1] + v * ex[1], p[2] + v * ex[2], *(np.full(n, x) for x in qp)]
            put_doubles(buf, offsets[at + 4], np.column_stack(cols), 7)
        return buf

    def encode_static(self, t_ns: int = 0) -> bytes:
        sec, nsec = divmod(int(t_ns), NS_PER_S)
        args: list[Any] = []
        s = self._strings_static
        for i, (_parent, _child, p, r) in enumerate(self.static_transforms()):
            args += (sec, nsec, s[2 * i], s[2 * i + 1], *p, *r)
        return self._pack_static.pack(_HDR, len(self.fixed), *args)

    def encode_from_joint_state(self, data: bytes) -> tuple[int, bytes]:
        """(stamp, /tf bytes) for a raw JointState CDR buffer: the recorder's per-message path."""
        t_ns, q = self._read(data)
        return t_ns, self.encode(t_ns, q)


_u32 = struct.Struct("<I").unpack_from
_stamp = struct.Struct("<iI").unpack_from
_f64s: dict[int, Any] = {}


def _position_count_at(data: bytes) -> int:
    """The offset of the position count in a little-endian JointState CDR buffer: past the stamp, the
    frame_id and the names (each a u32 length and its bytes, 4-aligned)."""
    o = 12
    o += 4 + _u32(data, o)[0]  # frame_id
    o += -o & 3
    n_names = _u32(data, o)[0]
    o += 4
    for _ in range(n_names):
        o += -o & 3
        o += 4 + _u32(data, o)[0]
    return o + (-o & 3)


def joint_positions(data: bytes) -> tuple[int, tuple[float, ...]]:
    """(header stamp in ns, position) of a CDR ``sensor_msgs/msg/JointState`` (little endian), reading
    only the header, the names' lengths and the positions. Raises ValueError on a malformed buffer."""
    try:
        if data[1] != 1:
            raise ValueError("JointState CDR: only little-endian plain CDR is supported")
        sec, nsec = _stamp(data, 4)
        o = _position_count_at(data)
        n = _u32(data, o)[0]
        o += 4
        if not n:
            return sec * NS_PER_S + nsec, ()
        o += (4 - o) & 7
        unpack = _f64s.get(n)
        if unpack is None:
            unpack = _f64s[n] = struct.Struct(f"<{n}d").unpack_from
        return sec * NS_PER_S + nsec, unpack(data, o)
    except (struct.error, IndexError):
        raise ValueError(f"JointState CDR: truncated buffer ({len(data)} bytes)") from None


class JointStateReader:
    """:func:`joint_positions` with a fast path for a stream of JointStates of one publisher: while the
    bytes between the stamp and the positions (frame_id, names) repeat, one struct call reads the stamp
    and the positions (about 0.5 µs instead of 2-3)."""

    def __init__(self) -> None:
        self._prefix: bytes | None = None
        self._unpack: Any = None
        self._n = -1

    def __call__(self, data: bytes) -> tuple[int, tuple[float, ...]]:
        pre = self._prefix
        if pre is not None and data.startswith(pre, 12) and len(data) >= self._size:
            vals = self._unpack(data, 0)
            if vals[2] == self._n:
                return vals[0] * NS_PER_S + vals[1], vals[3:]
        t_ns, q = joint_positions(data)
        self._learn(data, len(q))
        return t_ns, q

    def _learn(self, data: bytes, n: int) -> None:
        o = _position_count_at(data)
        self._prefix = bytes(data[12:o])
        pad = (4 - (o + 4)) & 7 if n else 0
        fmt = f"<4xiI{o - 12}xI{pad}x{n}d"
        self._unpack = struct.Struct(fmt).unpack_from
        self._size = struct.calcsize(fmt)
        self._n = n
