"""The graph's messages as plain dicts and CDR bytes (pure: no rclpy).

One builder per message the graph publishes. Nodes publish ``encode(type, dict)`` bytes straight to
rclpy (``Publisher.publish`` takes serialised bytes), which skips building an rclpy message and its
C conversion (about 30 µs a message); ``core_loop`` writes the same dicts to its bag. So the node
graph and the in-process run produce byte-identical messages.
"""

from __future__ import annotations

import operator
import re
import struct
from collections.abc import Sequence
from typing import Any

import numpy as np

from rpr_interfaces.bag import _cdr_string, encode_cdr, f64_sequences_format, header, header_and_names_bytes, stamp
from rpr_interfaces.topics import BASE_FRAME, NS_PER_S

_ZERO3 = {"x": 0.0, "y": 0.0, "z": 0.0}


def vec3(v: Sequence[float]) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def clock(t_ns: int) -> dict[str, Any]:
    return {"clock": stamp(t_ns)}


def joint_state(t_ns: int, names: list[str], q=None, qd=None, effort=None) -> dict[str, Any]:
    m: dict[str, Any] = {"header": header(t_ns, ""), "name": names}
    if q is not None:
        m["position"] = q
    if qd is not None:
        m["velocity"] = qd
    if effort is not None:
        m["effort"] = effort
    return m


def pose_stamped(t_ns: int, p, quat_xyzw) -> dict[str, Any]:
    return {"header": header(t_ns, BASE_FRAME), "pose": {"position": vec3(p),
                                                         "orientation": tuple(float(x) for x in quat_xyzw)}}


def twist_stamped(t_ns: int, twist) -> dict[str, Any]:
    return {"header": header(t_ns, BASE_FRAME), "twist": {"linear": vec3(twist[:3]), "angular": vec3(twist[3:6])}}


def wrench_stamped(t_ns: int, w) -> dict[str, Any]:
    return {"header": header(t_ns, BASE_FRAME), "wrench": {"force": vec3(w[:3]),
                                                           "torque": vec3(w[3:6]) if len(w) >= 6 else _ZERO3}}


def joint_reference(t_ns: int, names: list[str], q, qd, qdd) -> dict[str, Any]:
    return {"header": header(t_ns, ""), "joint_names": names,
            "points": [{"positions": q, "velocities": qd, "accelerations": qdd}]}


def cartesian_reference(t_ns: int, p, v, a) -> dict[str, Any]:
    return {"header": header(t_ns, BASE_FRAME), "joint_names": ["ee"], "points": [{
        "transforms": [{"translation": vec3(p), "rotation": (0.0, 0.0, 0.0, 1.0)}],
        "velocities": [{"linear": vec3(v)}], "accelerations": [{"linear": vec3(a)}]}]}


def diagnostics(t_ns: int, robot: str, values: dict[str, Any], message: str, level: int = 0) -> dict[str, Any]:
    kv = [{"key": k, "value": f"{v:.6g}" if isinstance(v, float) else str(v)} for k, v in values.items()]
    return {"header": header(t_ns, ""), "status": [{"level": level, "name": "plant", "message": message,
                                                   "hardware_id": robot, "values": kv}]}


TYPES = {
    "clock": "rosgraph_msgs/msg/Clock",
    "joint_state": "sensor_msgs/msg/JointState",
    "pose_stamped": "geometry_msgs/msg/PoseStamped",
    "twist_stamped": "geometry_msgs/msg/TwistStamped",
    "wrench_stamped": "geometry_msgs/msg/WrenchStamped",
    "joint_reference": "trajectory_msgs/msg/JointTrajectory",
    "cartesian_reference": "trajectory_msgs/msg/MultiDOFJointTrajectory",
    "diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


def encode(type_name: str, msg: dict[str, Any]) -> bytes:
    """CDR bytes (with the encapsulation header) ready for Publisher.publish or a bag."""
    return encode_cdr(type_name, msg)


# --- fixed layouts: the hot messages as one struct.pack ------------------------------------------
# In a run the strings (frames, joint names, labels) and the vector lengths never change, so each
# hot message is a constant prefix and a fixed run of numbers: one struct.pack (~1 µs) instead of a
# dict and the generic encoder (~5-10 µs). Byte-identical to encode(TYPE, builder(...)) (test_wire).

_CDR_HEADER = b"\x00\x01\x00\x00"
_CLOCK = struct.Struct("<4siI")


def clock_bytes(t_ns: int) -> bytes:
    """rosgraph_msgs/msg/Clock at t_ns."""
    sec, nsec = divmod(t_ns, NS_PER_S)
    return _CLOCK.pack(_CDR_HEADER, sec, nsec)


# --- blocks: many messages of one fixed layout at once ---------------------------------------------
# ``block(t_ns, *matrices)`` gives B messages as a (B, size) uint8 array: the layout's constant bytes
# (strings, lengths, padding) copied from one encoded message, then the stamps and the doubles written
# column by column with numpy. Row k is byte for byte ``self(t_ns[k], *(m[k] for m in matrices))``.

def arg_offsets(fmt: str) -> list[int]:
    """The byte offset of each argument of a little-endian struct format without alignment ('<'):
    an 'Ns' is one argument, an 'Nx' none, an 'Nd' N of them."""
    if not fmt.startswith("<"):
        raise ValueError(f"expected a '<' struct format, got {fmt!r}")
    out, pos = [], 0
    for count, code in re.findall(r"(\d*)([a-zA-Z?])", fmt[1:]):
        n = int(count) if count else 1
        if code == "s":
            out.append(pos)
            pos += n
        elif code == "x":
            pos += n
        else:
            size = struct.calcsize("<" + code)
            out.extend(range(pos, pos + n * size, size))
            pos += n * size
    return out


def template_rows(message: bytes, rows: int) -> np.ndarray:
    """``rows`` copies of one encoded message, (rows, len(message)) uint8."""
    return np.tile(np.frombuffer(message, dtype=np.uint8), (rows, 1))


def put_stamps(buf: np.ndarray, offset: int, t_ns: np.ndarray) -> None:
    """builtin_interfaces/Time (int32 sec, uint32 nanosec) of each stamp, at ``offset`` of each row."""
    sec, nsec = np.divmod(np.asarray(t_ns, dtype=np.int64), NS_PER_S)
    buf[:, offset:offset + 4] = sec.astype("<i4").view(np.uint8).reshape(-1, 4)
    buf[:, offset + 4:offset + 8] = nsec.astype("<u4").view(np.uint8).reshape(-1, 4)


def put_doubles(buf: np.ndarray, offset: int, values: Any, n: int) -> None:
    """n float64 per row (``values`` is (rows, n)), at ``offset`` of each row."""
    v = np.ascontiguousarray(values, dtype="<f8")
    if v.shape != (buf.shape[0], n):
        raise ValueError(f"expected {buf.shape[0]} rows of {n} values, got shape {v.shape}")
    buf[:, offset:offset + 8 * n] = v.view(np.uint8).reshape(buf.shape[0], 8 * n)


def clock_block(t_ns: np.ndarray) -> np.ndarray:
    """clock_bytes for every stamp, (B, 12) uint8."""
    buf = template_rows(clock_bytes(0), len(t_ns))
    put_stamps(buf, 4, t_ns)
    return buf


class JointStateBytes:
    """sensor_msgs/msg/JointState with fixed names and fixed lengths of position, velocity and effort
    (0 = the field is empty). Call with the non-empty vectors, in that order."""

    def __init__(self, names: Sequence[str], position: int, velocity: int, effort: int, frame_id: str = ""):
        self.counts = (position, velocity, effort)
        self.names = list(names)
        pre = header_and_names_bytes(frame_id, self.names)
        fmt, _ = f64_sequences_format(12 + len(pre), self.counts)
        self._format = f"<4siI{len(pre)}s" + fmt
        self._pack = struct.Struct(self._format).pack
        self._pre = pre
        # per non-empty vector: the counts packed before its values (the empty sequences' zeros, then its
        # own), its length; and the zeros of the empty sequences after the last one
        self._slots: list[tuple[list[int], int]] = []
        lead: list[int] = []
        for n in self.counts:
            lead.append(n)
            if n:
                self._slots.append((lead, n))
                lead = []
        self._trail = lead
        offsets = arg_offsets(self._format)
        self._vector_offsets, i = [], 4  # after the CDR header, sec, nsec and the names
        for lead_j, n in self._slots:
            i += len(lead_j)
            self._vector_offsets.append(offsets[i])
            i += n
        self._fast = self._specialised()

    def block(self, t_ns: np.ndarray, *matrices: Any) -> np.ndarray:
        """B messages at once (see "blocks" above): one (B, n) matrix per non-empty vector."""
        if len(matrices) != len(self._slots):
            raise ValueError(f"JointState: expected {len(self._slots)} matrices, got {len(matrices)}")
        buf = template_rows(self(0, *(np.zeros(n) for _, n in self._slots)), len(t_ns))
        put_stamps(buf, 4, t_ns)
        for (_, n), offset, m in zip(self._slots, self._vector_offsets, matrices, strict=True):
            put_doubles(buf, offset, m, n)
        return buf

    def _specialised(self):
        """The whole message as one pack call, for one or three vectors (the graph's cases)."""
        pack, pre, trail = self._pack, self._pre, self._trail
        if len(self._slots) == 1:
            ((lead, n),) = self._slots

            def one(t_ns: int, a: Any) -> bytes:
                sec, nsec = divmod(t_ns, NS_PER_S)
                return pack(_CDR_HEADER, sec, nsec, pre, *lead, *_floats(a, n), *trail)

            return one
        if len(self._slots) == 3:
            (l1, n1), (l2, n2), (l3, n3) = self._slots

            def three(t_ns: int, a: Any, b: Any, c: Any) -> bytes:
                sec, nsec = divmod(t_ns, NS_PER_S)
                return pack(_CDR_HEADER, sec, nsec, pre, *l1, *_floats(a, n1), *l2, *_floats(b, n2), *l3,
                            *_floats(c, n3), *trail)

            return three
        return None

    def __call__(self, t_ns: int, *vectors: Any) -> bytes:
        if len(vectors) != len(self._slots):
            raise ValueError(f"JointState: expected {len(self._slots)} vectors, got {len(vectors)}")
        if self._fast is not None:
            return self._fast(t_ns, *vectors)
        sec, nsec = divmod(t_ns, NS_PER_S)
        args: list[Any] = [_CDR_HEADER, sec, nsec, self._pre]
        for (lead, n), v in zip(self._slots, vectors, strict=True):
            args += lead
            args += _floats(v, n)
        args += self._trail
        return self._pack(*args)


class _StampedFixed:
    """A stamped message whose body after the header is a fixed number of doubles."""

    def __init__(self, n: int, frame_id: str):
        e = frame_id.encode("utf-8")
        fid = struct.pack("<I", len(e) + 1) + e + b"\0"
        pad = (4 - (12 + len(fid))) & 7  # the doubles are 8-aligned, counted from after the CDR header
        self._format = f"<4siI{len(fid) + pad}s{n}d"
        self._pack = struct.Struct(self._format).pack
        self._fid = fid + b"\0" * pad
        self.n = n
        self._offset = 12 + len(self._fid)  # of the doubles

    def reader(self) -> FixedLayoutReader:
        """The fast reader of what this encoder writes: (stamp ns, (the n doubles,))."""
        return FixedLayoutReader(self._format, self._pack(_CDR_HEADER, 0, 0, self._fid, *([0.0] * self.n)))

    def block(self, t_ns: np.ndarray, values: Any) -> np.ndarray:
        """B messages at once (see "blocks" above): ``values`` is (B, n) (SixBytes: or (B, 3))."""
        buf = template_rows(self._pack(_CDR_HEADER, 0, 0, self._fid, *([0.0] * self.n)), len(t_ns))
        put_stamps(buf, 4, t_ns)
        v = np.asarray(values, dtype=float)
        if self.n == 6 and v.ndim == 2 and v.shape[1] == 3:  # a force without a torque
            v = np.hstack([v, np.zeros_like(v)])
        put_doubles(buf, self._offset, v, self.n)
        return buf


class PoseBytes(_StampedFixed):
    """geometry_msgs/msg/PoseStamped: position (3) and orientation x, y, z, w (4)."""

    def __init__(self, frame_id: str = BASE_FRAME):
        super().__init__(7, frame_id)

    def __call__(self, t_ns: int, p: Any, quat_xyzw: Any) -> bytes:
        sec, nsec = divmod(t_ns, NS_PER_S)
        return self._pack(_CDR_HEADER, sec, nsec, self._fid, *_floats(p, 3), *_floats(quat_xyzw, 4))

    def block(self, t_ns: np.ndarray, p: Any, quat_xyzw: Any = None) -> np.ndarray:  # type: ignore[override]
        """B poses at once: positions (B, 3) and quaternions (B, 4), or one (B, 7) matrix."""
        return super().block(t_ns, p if quat_xyzw is None else np.hstack([p, quat_xyzw]))


class SixBytes(_StampedFixed):
    """geometry_msgs/msg/TwistStamped or WrenchStamped: six doubles (linear/force, angular/torque); a
    3-vector gets a zero torque."""

    def __init__(self, frame_id: str = BASE_FRAME):
        super().__init__(6, frame_id)

    def __call__(self, t_ns: int, v: Any) -> bytes:
        sec, nsec = divmod(t_ns, NS_PER_S)
        v = v.tolist() if hasattr(v, "tolist") else list(v)
        if len(v) == 3:
            v += (0.0, 0.0, 0.0)
        elif len(v) < 6:
            raise ValueError(f"expected 3 or 6 values, got {len(v)}")
        return self._pack(_CDR_HEADER, sec, nsec, self._fid, *v[:6])


class JointReferenceBytes:
    """trajectory_msgs/msg/JointTrajectory with one point: positions, velocities, accelerations."""

    def __init__(self, names: Sequence[str], frame_id: str = ""):
        n = self.n = len(names)
        pre = header_and_names_bytes(frame_id, list(names))
        o = 12 + len(pre)
        pad = -o & 3
        fmt = f"<4siI{len(pre)}s" + "x" * pad + "I"
        seqs, o = f64_sequences_format(o + pad + 4, (n, n, n, 0))
        pad = -o & 3
        self._format = fmt + seqs + "x" * pad + "iI"
        self._pack = struct.Struct(self._format).pack
        self._pre = pre
        offsets = arg_offsets(self._format)
        self._vector_offsets = [offsets[6 + j * (n + 1)] for j in range(3)]  # after hdr sec nsec names 1 n

    def block(self, t_ns: np.ndarray, q: Any, qd: Any, qdd: Any) -> np.ndarray:
        """B messages at once (see "blocks" above): positions, velocities, accelerations, each (B, n)."""
        z = np.zeros(self.n)
        buf = template_rows(self(0, z, z, z), len(t_ns))
        put_stamps(buf, 4, t_ns)
        for offset, m in zip(self._vector_offsets, (q, qd, qdd), strict=True):
            put_doubles(buf, offset, m, self.n)
        return buf

    def __call__(self, t_ns: int, q: Any, qd: Any, qdd: Any) -> bytes:
        sec, nsec = divmod(t_ns, NS_PER_S)
        n = self.n
        return self._pack(_CDR_HEADER, sec, nsec, self._pre, 1, n, *_floats(q, n), n, *_floats(qd, n), n,
                          *_floats(qdd, n), 0, 0, 0)


def _floats(v: Any, n: int) -> list[float]:
    """A vector as a list of exactly n floats (numpy's tolist is the fast way), or ValueError."""
    out = v.tolist() if isinstance(v, np.ndarray) else list(v)
    if len(out) != n:
        raise ValueError(f"expected {n} values, got {len(out)}")
    return out


class LabelledValuesBytes:
    """/controller/state: a JointState whose name[i] labels position[i]. The layout follows the labels
    (rebuilt when they or the number of values change)."""

    def __init__(self) -> None:
        self._enc: JointStateBytes | None = None

    def __call__(self, t_ns: int, labels: Sequence[str], values: Any) -> bytes:
        enc = self._enc
        if enc is None or enc.names != list(labels) or enc.counts[0] != len(values):
            enc = self._enc = JointStateBytes(labels, len(values), 0, 0)
        return enc(t_ns, values) if len(values) else enc(t_ns)  # no values: every sequence is empty

    def block(self, t_ns: np.ndarray, labels: Sequence[str], values: Any) -> np.ndarray:
        """B messages with the same labels at once (see "blocks" above): ``values`` is (B, len(labels))."""
        self(0, labels, np.zeros(len(labels)))  # the layout of these labels
        assert self._enc is not None
        return self._enc.block(t_ns, values) if len(labels) else self._enc.block(t_ns)


class TransformsBytes:
    """tf2_msgs/msg/TFMessage with fixed (parent, child) frame pairs, every transform at one stamp. Call
    with one pose per pair: translation x, y, z and rotation x, y, z, w (7 floats)."""

    def __init__(self, pairs: Sequence[tuple[str, str]]):
        fmt, o = "<4sI", 8
        self._frames: list[tuple[bytes, bytes]] = []
        for parent, child in pairs:
            fid, cid = _cdr_string(parent), _cdr_string(child)
            self._frames.append((fid, cid))
            fmt += "x" * (-o & 3) + "iI"
            o += (-o & 3) + 8
            fmt += f"{len(fid)}s"
            o += len(fid)
            fmt += "x" * (-o & 3) + f"{len(cid)}s"
            o += (-o & 3) + len(cid)
            fmt += "x" * ((4 - o) & 7) + "7d"
            o += ((4 - o) & 7) + 56
        self.n = len(self._frames)
        self._pack = struct.Struct(fmt).pack
        offsets = arg_offsets(fmt)  # header, count, then per transform: sec nsec frame child 7 doubles
        self._stamp_offsets = [offsets[2 + 11 * i] for i in range(self.n)]
        self._pose_offsets = [offsets[6 + 11 * i] for i in range(self.n)]

    def __call__(self, t_ns: int, poses: Sequence[Sequence[float]]) -> bytes:
        if len(poses) != self.n:
            raise ValueError(f"TFMessage: expected {self.n} poses, got {len(poses)}")
        sec, nsec = divmod(t_ns, NS_PER_S)
        args: list[Any] = [_CDR_HEADER, self.n]
        for (fid, cid), pose in zip(self._frames, poses, strict=True):
            args += (sec, nsec, fid, cid)
            args += pose
        return self._pack(*args)

    def block(self, t_ns: np.ndarray, poses: Any) -> np.ndarray:
        """B messages at once (see "blocks" above): ``poses`` is (B, n, 7)."""
        poses = np.asarray(poses, dtype=float)
        if poses.shape != (len(t_ns), self.n, 7):
            raise ValueError(f"TFMessage: expected poses of shape {(len(t_ns), self.n, 7)}, got {poses.shape}")
        buf = template_rows(self(0, [(0.0,) * 7] * self.n), len(t_ns))
        for i, (at_stamp, at_pose) in enumerate(zip(self._stamp_offsets, self._pose_offsets, strict=True)):
            put_stamps(buf, at_stamp, t_ns)
            put_doubles(buf, at_pose, poses[:, i, :], 7)
        return buf


# --- markers: visualization_msgs/msg/MarkerArray of rpr_interfaces.markers' builders ------------------
# Every Marker field the builders set, the others at their defaults; about 5 µs a marker, byte for byte the
# generic encoder's (about 150 µs), plus the wire's zero padding to a multiple of 4 bytes (test_visualization).

_i32x3 = struct.Struct("<iii").pack
_time = struct.Struct("<iI").pack
_pose_scale = struct.Struct("<10d").pack
_rgba = struct.Struct("<4f").pack
_xyz_d = struct.Struct("<3d").pack
_u32 = struct.Struct("<I").pack
_Z = (b"", b"\0", b"\0\0", b"\0\0\0", b"\0\0\0\0", b"\0" * 5, b"\0" * 6, b"\0" * 7)
_EMPTY_STR = b"\x01\0\0\0\0"


def _marker_cdr(b: bytearray, m: dict[str, Any]) -> None:
    b += _Z[-len(b) & 3]
    st = m["header"]["stamp"]
    b += _time(st["sec"], st["nanosec"])
    b += _cdr_string(m["header"]["frame_id"])
    b += _Z[-len(b) & 3]
    b += _cdr_string(m["ns"])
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
    b += _cdr_string(m["text"])
    b += _Z[-len(b) & 3]
    b += _EMPTY_STR  # mesh_resource
    b += _Z[-len(b) & 3]
    b += _EMPTY_STR  # mesh_file.filename
    b += _Z[-len(b) & 3]
    b += b"\0\0\0\0"  # mesh_file.data []
    b += b"\0"  # mesh_use_embedded_materials


def marker_array_bytes(msg: dict[str, Any]) -> bytes:
    """CDR bytes of a MarkerArray dict made by rpr_interfaces.markers' builders, for Publisher.publish and
    BagWriter.write. Zero-padded to a multiple of 4 bytes, as rmw_fastrtps sends (and the recorder records)
    it: the graph's bag and core_loop's then hold the same bytes; without the padding they equal
    encode(MARKER_ARRAY_TYPE, msg)."""
    b = bytearray(_CDR_HEADER)
    markers = msg["markers"]
    b += _u32(len(markers))
    for m in markers:
        _marker_cdr(b, m)
    b += _Z[-len(b) & 3]
    return bytes(b)


# --- reading: the hot inputs straight from the CDR bytes of a raw subscription --------------------
# rclpy's deserialisation builds a message object (about 16 µs for a JointState); these read the few
# fields a node needs with struct (2-4 µs). Little-endian plain CDR only; a truncated or malformed
# buffer raises ValueError (the node refuses the message, as for a wrong size).

_u32_at = struct.Struct("<I").unpack_from
_stamp_at = struct.Struct("<iI").unpack_from
_doubles_at: dict[int, Any] = {}


class _Cdr:
    """A cursor over one CDR buffer (offsets count from the byte after the 4-byte encapsulation)."""

    __slots__ = ("data", "o")

    def __init__(self, data: bytes):
        if len(data) < 4 or data[1] != 1:
            raise ValueError("not little-endian plain CDR")
        self.data, self.o = data, 4

    def u32(self) -> int:
        self.o += -(self.o - 4) & 3
        (v,) = _u32_at(self.data, self.o)
        self.o += 4
        return v

    def stamp(self) -> int:
        sec, nsec = _stamp_at(self.data, self.o)  # the header's stamp is first: 4-aligned
        self.o += 8
        return sec * NS_PER_S + nsec

    def string(self) -> str:
        n = self.u32()
        if n < 1 or self.o + n > len(self.data):
            raise ValueError("bad string length")
        s = self.data[self.o:self.o + n - 1]
        self.o += n
        return s.decode("utf-8")

    def strings(self) -> list[str]:
        return [self.string() for _ in range(self.u32())]

    def doubles(self) -> tuple[float, ...]:
        n = self.u32()
        if not n:
            return ()
        self.o += -(self.o - 4) & 7
        unpack = _doubles_at.get(n)
        if unpack is None:
            unpack = _doubles_at[n] = struct.Struct(f"<{n}d").unpack_from
        v = unpack(self.data, self.o)
        self.o += 8 * n
        return v


def stamp_of(data: bytes) -> int | None:
    """The header stamp (ns) of a stamped message's CDR bytes, or None if the buffer is too short or not
    little-endian plain CDR (the stamp is the first field of every std_msgs/Header)."""
    if len(data) < 12 or data[1] != 1:
        return None
    sec, nsec = _stamp_at(data, 4)
    return sec * NS_PER_S + nsec


def read_clock(data: bytes) -> int:
    """The time (ns) of a rosgraph_msgs/msg/Clock CDR buffer; ValueError if it is not one."""
    if len(data) < _CLOCK.size or data[:2] != _CDR_HEADER[:2]:
        raise ValueError(f"not a little-endian CDR rosgraph_msgs/msg/Clock ({len(data)} bytes)")
    _, sec, nsec = _CLOCK.unpack_from(data)
    if sec < 0 or nsec >= NS_PER_S:
        raise ValueError(f"invalid clock time sec={sec} nanosec={nsec}")
    return sec * NS_PER_S + nsec


def read_joint_state(data: bytes) -> tuple[int, list[str], tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """(stamp ns, name, position, velocity, effort) of a sensor_msgs/msg/JointState CDR buffer."""
    try:
        c = _Cdr(data)
        t = c.stamp()
        c.string()  # frame_id
        return t, c.strings(), c.doubles(), c.doubles(), c.doubles()
    except (struct.error, UnicodeDecodeError, IndexError, ValueError) as exc:
        raise ValueError(f"JointState CDR: malformed ({len(data)} bytes: {exc})") from None


def read_joint_trajectory(data: bytes) -> tuple[int, list[str], list[tuple[tuple[float, ...], ...]]]:
    """(stamp ns, joint_names, points) of a trajectory_msgs/msg/JointTrajectory CDR buffer; a point is
    (positions, velocities, accelerations, effort)."""
    try:
        c = _Cdr(data)
        t = c.stamp()
        c.string()  # frame_id
        names = c.strings()
        points = []
        for _ in range(c.u32()):
            points.append((c.doubles(), c.doubles(), c.doubles(), c.doubles()))
            c.u32()  # time_from_start: sec (int32, read as its bits) and nanosec
            c.u32()
        return t, names, points
    except (struct.error, UnicodeDecodeError, IndexError, ValueError) as exc:
        raise ValueError(f"JointTrajectory CDR: malformed ({len(data)} bytes: {exc})") from None


def _position_count_at(data: bytes) -> int:
    """The offset of the position count in a little-endian JointState CDR buffer: past the stamp, the
    frame_id and the names (each a u32 length and its bytes, 4-aligned)."""
    o = 12
    o += 4 + _u32_at(data, o)[0]  # frame_id
    o += -o & 3
    n_names = _u32_at(data, o)[0]
    o += 4
    for _ in range(n_names):
        o += -o & 3
        o += 4 + _u32_at(data, o)[0]
    return o + (-o & 3)


def joint_positions(data: bytes) -> tuple[int, tuple[float, ...]]:
    """(header stamp in ns, position) of a CDR ``sensor_msgs/msg/JointState`` (little endian), reading
    only the header, the names' lengths and the positions. Raises ValueError on a malformed buffer."""
    try:
        if data[1] != 1:
            raise ValueError("JointState CDR: only little-endian plain CDR is supported")
        sec, nsec = _stamp_at(data, 4)
        o = _position_count_at(data)
        n = _u32_at(data, o)[0]
        o += 4
        if not n:
            return sec * NS_PER_S + nsec, ()
        o += (4 - o) & 7
        unpack = _doubles_at.get(n)
        if unpack is None:
            unpack = _doubles_at[n] = struct.Struct(f"<{n}d").unpack_from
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


class FixedLayoutReader:
    """The fast path of the readers above for the one layout a run's publisher sends.

    Built from a fixed-layout encoder (its struct format and one message it encodes): a buffer of the
    same size whose every field but the stamp and the doubles equals that message's (the CDR header,
    frame, names, sequence lengths, trailing fields) is read with one unpack. Anything else (other
    names or lengths, a truncated buffer) gives None: the caller parses it in full, with the full
    checks. ``__call__`` gives (stamp ns, the runs of doubles in order, one tuple per non-empty sequence).
    """

    def __init__(self, fmt: str, message: bytes):
        codes = _field_codes(fmt)
        s = struct.Struct(fmt)
        if s.size != len(message):
            raise ValueError(f"the message ({len(message)} bytes) does not have the layout {fmt!r} ({s.size})")
        if codes[:3] != ["s", "i", "I"]:
            raise ValueError(f"expected a CDR header and a stamp first, got {fmt!r}")
        self.size = s.size
        self._unpack = s.unpack
        fields = s.unpack(message)
        self._fixed = operator.itemgetter(*(i for i, c in enumerate(codes) if c != "d" and i > 2))
        self._expected = (fields[0], self._fixed(fields))
        runs: list[list[int]] = []
        for i, c in enumerate(codes):
            if c == "d":
                if runs and runs[-1][-1] == i - 1:
                    runs[-1].append(i)
                else:
                    runs.append([i])
        if not runs:
            raise ValueError(f"the layout {fmt!r} has no doubles to read")
        runs_of = operator.itemgetter(*(slice(r[0], r[-1] + 1) for r in runs))
        self._runs = runs_of if len(runs) > 1 else (lambda f: (runs_of(f),))
        self.hits = 0  # messages read by the fast path (the tests check that it is taken)

    def __call__(self, data: bytes) -> tuple[int, tuple[tuple[float, ...], ...]] | None:
        if len(data) != self.size:
            return None
        f = self._unpack(data)
        if (f[0], self._fixed(f)) != self._expected:
            return None
        self.hits += 1
        return f[1] * NS_PER_S + f[2], self._runs(f)


def _field_codes(fmt: str) -> list[str]:
    """One struct code per field of a '<' format ('Ns' is one field, 'x' none, 'Nd' N)."""
    out: list[str] = []
    for count, code in re.findall(r"(\d*)([a-zA-Z?])", fmt[1:]):
        if code == "s":
            out.append("s")
        elif code != "x":
            out.extend(code * (int(count) if count else 1))
    return out


def joint_state_reader(names: Sequence[str], position: int, velocity: int, effort: int) -> FixedLayoutReader:
    """The fast reader of the JointState that JointStateBytes(names, position, velocity, effort) writes."""
    enc = JointStateBytes(names, position, velocity, effort)
    return FixedLayoutReader(enc._format, enc(0, *(np.zeros(n) for _, n in enc._slots)))


def joint_reference_reader(names: Sequence[str]) -> FixedLayoutReader:
    """The fast reader of the one-point JointTrajectory that JointReferenceBytes(names) writes."""
    enc = JointReferenceBytes(names)
    z = np.zeros(len(names))
    return FixedLayoutReader(enc._format, enc(0, z, z, z))
