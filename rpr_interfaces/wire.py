"""The codec: every CDR encoder and decoder of the project, and the graph's messages as plain dicts (pure:
no rclpy).

Why here: wire.py already held the hot messages' fixed layouts, their blocks and their fast readers, and the
nodes import it as ``W``; the generic path (message definitions, the dict encoders, mcap_ros2's dynamic
encoder and decoder) moved in from rpr_interfaces.bag, which keeps the rosbag2/MCAP container and calls this
module. "wire": the bytes rmw_fastrtps puts on the wire, which the bags store unchanged.

Two paths, one per kind of message:

* **hot layouts**, one object per type whose strings (frames, names, labels) and vector lengths are fixed in
  a run: ``layout(t_ns, ...)`` gives one message (one struct.pack, about 1-2 µs), ``layout.block(t_ns, ...)``
  B messages as a (B, size) uint8 array (core_loop's step_recorder), ``layout.reader()`` or the
  ``*_reader`` functions the fast reader of what it writes. Clock (:func:`clock_bytes`), JointState
  (:class:`JointStateBytes`, :class:`LabelledValuesBytes`), PoseStamped (:class:`PoseBytes`), TwistStamped
  and WrenchStamped (:class:`SixBytes`), JointTrajectory (:class:`JointReferenceBytes`), TFMessage
  (:class:`TransformsBytes`) and MarkerArray (:func:`marker_array_bytes`, with the wire's padding).
* **the generic path** for everything else (diagnostics, markers' dicts, refusals, /robot_description,
  bags written from dicts): :func:`encode` takes a message dict of any type and :func:`decode` gives back a
  message object. A dict of a hot type goes to its layout (so the bytes are the layout's); a few more types
  have a hand-written dict encoder (:data:`FAST_TYPES`); the rest go through mcap_ros2's dynamic encoder,
  built from the type's definition (:func:`message_definition`).

Message representation for :func:`encode` (and ``BagWriter.write_message``):

* a message is a ``dict`` keyed by the ROS field names; missing fields take the ``.msg`` default
  (0, "", empty array, ``w = 1`` for quaternions). Objects with those attributes (rclpy messages,
  the decoded messages of ``read_bag``, ``SimpleNamespace``) are accepted too.
* ``builtin_interfaces/Time`` and ``Duration`` fields: ``{"sec": int, "nanosec": int}`` or a plain
  ``int`` of nanoseconds (see :func:`stamp`). ``std_msgs/Header``: ``{"stamp": ..., "frame_id": str}``
  (see :func:`header`).
* ``geometry_msgs`` ``Vector3`` / ``Point`` / ``Quaternion``: a dict ``{"x", "y", "z"[, "w"]}`` or a
  sequence ``(x, y, z[, w])``.
* arrays of numbers: list, tuple, ``array.array`` or 1-D numpy array; arrays of messages: lists of
  dicts; strings: ``str`` (UTF-8 encoded); ``byte``/``uint8`` scalars: ``int`` (or 1-byte ``bytes``).

Every encoder writes little-endian plain CDR with zero padding: the bytes rmw_fastrtps puts on the wire
for the same values, except that FastCDR leaves padding bytes uninitialised. Note that
``rclpy.serialization.serialize_message`` also appends the unused tail of its size estimate (8 bytes
for a JointState); rosbags rejects such buffers, so store raw subscription data or these encoders'
output, not serialize_message output. Nodes publish these bytes straight to rclpy
(``Publisher.publish`` takes serialised bytes), which skips building an rclpy message and its C
conversion (about 30 µs a message); core_loop writes the same bytes to its bag, so the node graph and
the in-process run produce byte-identical messages.
"""

from __future__ import annotations

import array
import json
import operator
import os
import re
import struct
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rpr_interfaces.topics import BASE_FRAME, NS_PER_S

_SEPARATOR = "=" * 80

# --------------------------------------------------------------------------------------------------
# Message definitions
# --------------------------------------------------------------------------------------------------

PRIMITIVE_TYPES = frozenset(
    {
        "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
        "int32", "uint32", "int64", "uint64", "string", "wstring",
    }
)  # fmt: skip

_BUILTIN_DEFINITIONS = {
    # tf2_msgs is not among the installed wheels; its definition is one line.
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
}

_lock = threading.RLock()
_registered: dict[str, str] = dict(_BUILTIN_DEFINITIONS)
_text_cache: dict[str, str] = {}
_full_cache: dict[str, str] = {}
_fields_cache: dict[str, list[_Field]] = {}
_hash_cache: dict[str, str] = {}
_dynamic_encoders: dict[str, Callable[[Any], bytes]] = {}
_dynamic_decoders: dict[str, Callable[[bytes], Any]] = {}


def normalize_type(type_name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``."""
    parts = type_name.strip().split("/")
    if len(parts) == 2 and all(parts):
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3 and all(parts):
        return type_name.strip()
    raise ValueError(f"message type {type_name!r} is not of the form pkg/msg/Type")


def _search_prefixes() -> list[Path]:
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    seen: list[Path] = []
    for p in prefixes:
        if p not in seen:
            seen.append(p)
    return seen


def _find_share_file(type_name: str, suffix: str) -> Path | None:
    pkg, kind, name = type_name.split("/")
    for prefix in _search_prefixes():
        candidate = prefix / "share" / pkg / kind / f"{name}{suffix}"
        if candidate.is_file():
            return candidate
    return None


def register_definition(type_name: str, text: str) -> None:
    """Make the ``.msg`` text of a type that is not installed known (its dependencies are resolved
    like installed ones). Replaces an earlier registration and clears the caches."""
    name = normalize_type(type_name)
    if not isinstance(text, str):
        raise TypeError("definition text must be a str")
    with _lock:
        _registered[name] = text
        _text_cache.clear()
        _full_cache.clear()
        _fields_cache.clear()
        _dynamic_encoders.clear()
        _dynamic_decoders.clear()


def _msg_text(type_name: str) -> str:
    """The ``.msg`` text of one type (no dependencies)."""
    name = normalize_type(type_name)
    text = _text_cache.get(name)
    if text is not None:
        return text
    with _lock:
        if name in _registered:
            text = _registered[name]
        else:
            path = _find_share_file(name, ".msg")
            if path is None:
                where = ", ".join(str(p / "share") for p in _search_prefixes())
                raise LookupError(
                    f"no definition for {name}: {name.split('/')[0]}/msg/{name.split('/')[2]}.msg "
                    f"is not under {where}; register it with rpr_interfaces.wire.register_definition()"
                )
            text = path.read_text(encoding="utf-8")
        _text_cache[name] = text
        return text


@dataclass(frozen=True)
class _Field:
    name: str
    type: str  # a primitive name, or pkg/msg/Type
    is_array: bool
    array_size: int | None  # fixed size, None for unbounded/bounded sequences
    ref: str  # the type as written in the .msg, qualified with the package ("std_msgs/Header")

    @property
    def primitive(self) -> bool:
        return self.type in PRIMITIVE_TYPES


def _parse_fields(text: str, package: str) -> list[_Field]:
    """Non-constant fields of a ``.msg`` text."""
    fields: list[_Field] = []
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split(None, 2)
        if len(parts) < 2:
            continue
        type_tok, name_tok = parts[0], parts[1].split("#", 1)[0]
        if "=" in name_tok or (len(parts) > 2 and parts[2].startswith("=")):
            continue  # constant
        is_array, size = False, None
        if "[" in type_tok:
            type_tok, _, dims = type_tok.partition("[")
            is_array = True
            dims = dims.rstrip("]")
            if dims and not dims.startswith("<="):
                size = int(dims)
        if "<=" in type_tok:  # bounded string
            type_tok = type_tok.split("<=", 1)[0]
        if type_tok in PRIMITIVE_TYPES:
            fields.append(_Field(name_tok, type_tok, is_array, size, type_tok))
        else:
            ref = type_tok if "/" in type_tok else f"{package}/{type_tok}"
            fields.append(_Field(name_tok, normalize_type(ref), is_array, size, ref))
    return fields


def _fields(type_name: str) -> list[_Field]:
    name = normalize_type(type_name)
    cached = _fields_cache.get(name)
    if cached is None:
        cached = _parse_fields(_msg_text(name), name.split("/")[0])
        _fields_cache[name] = cached
    return cached


def message_definition(type_name: str) -> str:
    """The complete ``ros2msg`` schema text of a message type, as rosbag2 writes it into MCAP.

    The type's ``.msg`` text, then each dependency once (depth first, in sorted order per level),
    each after a line of 80 ``=`` and a line ``MSG: <type>``. Like rosbag2, a dependency is named
    the way the field refers to it, qualified with the package (``std_msgs/Header``,
    ``builtin_interfaces/Time``): PlotJuggler looks nested types up by exactly that name.
    """
    name = normalize_type(type_name)
    cached = _full_cache.get(name)
    if cached is not None:
        return cached
    with _lock:
        seen: set[str] = set()

        def append(type_: str, depth: int) -> str:
            if depth > 50:
                raise RuntimeError(f"message definition of {name} is recursive")
            out = _msg_text(type_)
            deps = sorted({f.ref for f in _fields(type_) if not f.primitive})
            for ref in deps:
                key = normalize_type(ref)
                if key in seen:
                    continue
                seen.add(key)
                out += f"\n{_SEPARATOR}\nMSG: {ref}\n" + append(key, depth + 1)
            return out

        seen.add(name)
        text = append(name, 0)
        _full_cache[name] = text
        return text


def type_description_hash(type_name: str) -> str:
    """The ``RIHS01_...`` type hash from the installed ``<Type>.json`` type description, or ""."""
    name = normalize_type(type_name)
    cached = _hash_cache.get(name)
    if cached is not None:
        return cached
    result = ""
    path = _find_share_file(name, ".json")
    if path is not None:
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            for entry in data.get("type_hashes", []):
                if entry.get("type_name") == name:
                    result = str(entry.get("hash_string", ""))
                    break
        except (OSError, ValueError, AttributeError):
            result = ""
    _hash_cache[name] = result
    return result


# --------------------------------------------------------------------------------------------------
# Plain-Python message helpers
# --------------------------------------------------------------------------------------------------


def stamp(t_ns: int) -> dict[str, int]:
    """A ``builtin_interfaces/Time`` dict from integer nanoseconds."""
    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nanosec": nanosec}


def header(t_ns: int, frame_id: str) -> dict[str, Any]:
    """A ``std_msgs/Header`` dict. The frame has no default: a stamped pose, twist or wrench names its
    frame (``base_link``), a JointState, a trajectory or a diagnostics array leaves it empty (ROS
    convention), and each caller says which."""
    return {"stamp": stamp(t_ns), "frame_id": frame_id}


def _todict(obj: Any) -> dict[str, Any]:
    """Shallow conversion of a message-like object to a dict of its fields."""
    if obj is None:
        return {}
    if type(obj) is dict:
        return obj
    if isinstance(obj, Mapping):
        return dict(obj)
    get_fields = getattr(obj, "get_fields_and_field_types", None)  # rclpy message
    if get_fields is not None:
        return {k: getattr(obj, k) for k in get_fields()}
    slots = getattr(type(obj), "__slots__", None)
    if slots:
        return {k: getattr(obj, k) for k in slots if hasattr(obj, k)}
    if hasattr(obj, "__dict__"):
        return {k: v for k, v in vars(obj).items() if not k.startswith("_")}
    raise TypeError(f"cannot use {type(obj).__name__} as a message (give a dict of fields)")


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


# --------------------------------------------------------------------------------------------------
# CDR primitives (little endian, plain CDR as rmw_fastrtps writes it)
# --------------------------------------------------------------------------------------------------
# Alignment is relative to the end of the 4-byte encapsulation header. The buffers below start with
# that header, so a position p is n-aligned when (p - 4) % n == 0: for n <= 4 that is p % n == 0,
# for 8 the padding is (4 - p) & 7. Sequences write a uint32 count; an empty sequence adds no
# padding for its (absent) elements.

_CDR_HEADER = b"\x00\x01\x00\x00"
_ZEROS = (b"", b"\0", b"\0\0", b"\0\0\0", b"\0\0\0\0", b"\0" * 5, b"\0" * 6, b"\0" * 7)
_p_u32 = struct.Struct("<I").pack
_p_time = struct.Struct("<iI").pack
_p_6d = struct.Struct("<6d").pack
_p_7d = struct.Struct("<7d").pack
_p_level = struct.Struct("<B").pack
_LITTLE = sys.byteorder == "little"

_f64_packers: dict[int, Callable[..., bytes]] = {}
_str_cache: dict[str, bytes] = {}
_STR_CACHE_MAX = 4096


def _f64_packer(n: int) -> Callable[..., bytes]:
    p = _f64_packers.get(n)
    if p is None:
        p = _f64_packers[n] = struct.Struct(f"<{n}d").pack
    return p


def _cdr_string(s: str) -> bytes:
    """uint32 length (with the terminating NUL) + UTF-8 bytes + NUL. Cached: names repeat."""
    b = _str_cache.get(s)
    if b is None:
        if not isinstance(s, str):
            raise TypeError(f"expected str for a string field, got {type(s).__name__}")
        e = s.encode("utf-8")
        b = _p_u32(len(e) + 1) + e + b"\0"
        if len(_str_cache) >= _STR_CACHE_MAX:
            _str_cache.clear()
        _str_cache[s] = b
    return b


def _time_pair(t: Any) -> tuple[int, int]:
    """(sec, nanosec) of a Time/Duration given as int nanoseconds, dict or object."""
    if t is None:
        return 0, 0
    tt = type(t)
    if tt is int:
        return divmod(t, 1_000_000_000)
    if tt is dict:
        return t.get("sec", 0), t.get("nanosec", 0)
    if hasattr(t, "sec"):
        return t.sec, t.nanosec
    return divmod(operator.index(t), 1_000_000_000)  # numpy integers


def _put_header(b: bytearray, h: Any) -> None:
    # Always the first field of the hot types: the buffer is 4-aligned here.
    sec, nsec, fid = _header_parts(h)
    b += _p_time(sec, nsec)
    b += fid


def _align4(b: bytearray) -> None:
    """Pad the buffer to the next 4-byte boundary (CDR offsets count from after the 4-byte header)."""
    pad = -len(b) & 3
    if pad:
        b += _ZEROS[pad]


def _put_string(b: bytearray, s: str) -> None:
    _align4(b)
    b += _cdr_string(s)


def _put_strings(b: bytearray, seq: Any) -> None:
    _align4(b)
    b += _p_u32(len(seq))
    for s in seq:
        _align4(b)
        b += _cdr_string(s)


def _f64_bytes(v: Any, n: int) -> bytes:
    if type(v) is list or type(v) is tuple:
        return _f64_packer(n)(*v)
    dtype = getattr(v, "dtype", None)
    if dtype is not None and dtype.str == "<f8" and getattr(v, "ndim", 1) == 1:
        return v.tobytes()
    if _LITTLE and type(v) is array.array and v.typecode == "d":
        return v.tobytes()
    return _f64_packer(n)(*v)


def _put_f64s(b: bytearray, v: Any) -> None:
    _align4(b)
    if v is None:
        b += b"\0\0\0\0"
        return
    n = len(v)
    b += _p_u32(n)
    if n:
        pad = (4 - len(b)) & 7
        if pad:
            b += _ZEROS[pad]
        b += _f64_bytes(v, n)


def _put_u32(b: bytearray, x: int) -> None:
    _align4(b)
    b += _p_u32(x)


def _put_duration(b: bytearray, t: Any) -> None:
    _align4(b)
    b += _p_time(*_time_pair(t))


def _xyz(v: Any) -> tuple[float, float, float]:
    if v is None:
        return 0.0, 0.0, 0.0
    if type(v) is dict:
        return v.get("x", 0.0), v.get("y", 0.0), v.get("z", 0.0)
    if hasattr(v, "x"):
        return v.x, v.y, v.z
    x, y, z = v
    return x, y, z


def _xyzw(v: Any) -> tuple[float, float, float, float]:
    if v is None:
        return 0.0, 0.0, 0.0, 1.0
    if type(v) is dict:
        return v.get("x", 0.0), v.get("y", 0.0), v.get("z", 0.0), v.get("w", 1.0)
    if hasattr(v, "x"):
        return v.x, v.y, v.z, v.w
    x, y, z, w = v
    return x, y, z, w


def _pair_fields(v: Any, a: str, b_: str) -> tuple[Any, Any]:
    if v is None:
        return None, None
    if type(v) is not dict:
        v = _todict(v)
    return v.get(a), v.get(b_)


def _align8(b: bytearray) -> None:
    pad = (4 - len(b)) & 7
    if pad:
        b += _ZEROS[pad]


def _header_parts(h: Any) -> tuple[int, int, bytes]:
    """(sec, nanosec, CDR string of frame_id) of a Header in any accepted form."""
    if h is None:
        return 0, 0, _EMPTY_STRING
    if type(h) is not dict:
        h = _todict(h)
    st = h.get("stamp")
    if type(st) is dict:
        sec, nsec = st.get("sec", 0), st.get("nanosec", 0)
    else:
        sec, nsec = _time_pair(st)
    return sec, nsec, _cdr_string(h.get("frame_id", ""))



_EMPTY_STRING = b"\x01\0\0\0\0"



def f64_sequences_format(offset: int, counts: Sequence[int]) -> tuple[str, int]:
    """The struct format (no byte order) of consecutive float64 sequences, each a uint32 count and its
    doubles, starting at an absolute buffer offset (CDR header included), with the CDR alignment
    padding as pad bytes; and the offset after them. Pack it with (count, *values) per sequence."""
    fmt = ""
    o = offset
    for n in counts:
        pad = -o & 3
        fmt += "x" * pad + "I"
        o += pad + 4
        if n:
            pad = (4 - o) & 7
            fmt += "x" * pad + f"{n}d"
            o += pad + 8 * n
    return fmt, o


def header_and_names_bytes(frame_id: str, names: Sequence[str]) -> bytes:
    """The CDR bytes after a Header's stamp: its frame_id, then a string sequence (JointState.name,
    JointTrajectory.joint_names), as they sit at buffer offset 12."""
    b = bytearray(_CDR_HEADER)
    b += b"\0" * 8
    b += _cdr_string(frame_id)
    _put_strings(b, names)
    return bytes(b[12:])


# --------------------------------------------------------------------------------------------------
# The hot layouts: the hot messages as one struct.pack
# --------------------------------------------------------------------------------------------------
# In a run the strings (frames, joint names, labels) and the vector lengths never change, so each
# hot message is a constant prefix and a fixed run of numbers: one struct.pack (~1 µs) instead of a
# dict and a generic encoder (~5-10 µs). Byte-identical to encode(TYPE, builder(...), fast=False) (test_wire).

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
        self.fields = self._of_fields()

    def _of_fields(self) -> Callable[[int, Any, Any, Any], bytes]:
        """``fields(t_ns, position, velocity, effort)``: the message from all three fields, the empty ones
        included (the dict path)."""
        fast, keep = self._fast, [i for i, n in enumerate(self.counts) if n]
        if len(keep) == 3:
            return fast
        if len(keep) == 1:
            (j,) = keep
            return lambda t_ns, *fields: fast(t_ns, fields[j])
        return lambda t_ns, *fields: self(t_ns, *(fields[i] for i in keep))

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

    def values(self, t_ns: int, *values: float) -> bytes:
        """The message from its n doubles, in order (the dict path)."""
        sec, nsec = divmod(t_ns, NS_PER_S)
        return self._pack(_CDR_HEADER, sec, nsec, self._fid, *values)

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


def _floats(v: Any, n: int) -> Sequence[float]:
    """A vector as a list or tuple of exactly n floats (numpy's tolist is the fast way), or ValueError."""
    tv = type(v)
    out = v if tv is list or tv is tuple else v.tolist() if isinstance(v, np.ndarray) else list(v)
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
        self.pack = self._unrolled()  # __call__ without the count check: for poses made from the same pairs

    def _unrolled(self) -> Callable[[int, Sequence[Sequence[float]]], bytes]:
        """One pack call with the poses unpacked in place (written out for this number of transforms, as
        namedtuple does): about 0.6 µs for three, half the time of building the argument list in a loop."""
        poses = "".join(f"p{i}, " for i in range(self.n))
        args = "".join(f", sec, nsec, f{i}, c{i}, *p{i}" for i in range(self.n))
        src = (f"def pack_poses(t_ns, poses):\n    sec, nsec = divmod(t_ns, {NS_PER_S})\n"
               f"    ({poses}) = poses\n    return pack(header, {self.n}{args})\n")
        scope: dict[str, Any] = {"pack": self._pack, "header": _CDR_HEADER}
        for i, (fid, cid) in enumerate(self._frames):
            scope[f"f{i}"], scope[f"c{i}"] = fid, cid
        exec(src, scope)  # the source is built above from integers only
        return scope["pack_poses"]

    def __call__(self, t_ns: int, poses: Sequence[Sequence[float]]) -> bytes:
        if len(poses) != self.n:
            raise ValueError(f"TFMessage: expected {self.n} poses, got {len(poses)}")
        return self.pack(t_ns, poses)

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
_pose_scale = struct.Struct("<10d").pack
_rgba = struct.Struct("<4f").pack
_xyz_d = struct.Struct("<3d").pack


def _marker_cdr(b: bytearray, m: dict[str, Any]) -> None:
    b += _ZEROS[-len(b) & 3]
    st = m["header"]["stamp"]
    b += _p_time(st["sec"], st["nanosec"])
    b += _cdr_string(m["header"]["frame_id"])
    b += _ZEROS[-len(b) & 3]
    b += _cdr_string(m["ns"])
    b += _ZEROS[-len(b) & 3]
    b += _i32x3(m["id"], m["type"], m["action"])
    b += _ZEROS[(4 - len(b)) & 7]
    p, o, s = m["pose"]["position"], m["pose"]["orientation"], m["scale"]
    b += _pose_scale(p["x"], p["y"], p["z"], o["x"], o["y"], o["z"], o["w"], s["x"], s["y"], s["z"])
    c = m["color"]
    b += _rgba(c["r"], c["g"], c["b"], c["a"])
    b += b"\0" * 8  # lifetime (0 s: forever); 4-aligned after the 4 floats
    b += b"\0"  # frame_locked
    b += _ZEROS[-len(b) & 3]
    pts = m["points"]
    b += _p_u32(len(pts))
    if pts:
        b += _ZEROS[(4 - len(b)) & 7]
        for pt in pts:
            b += _xyz_d(pt["x"], pt["y"], pt["z"])
    b += _ZEROS[-len(b) & 3]
    # colors [], texture_resource "", texture (header 0 "", format "", data []), uv_coordinates []
    b += b"\0\0\0\0" + _EMPTY_STRING
    b += _ZEROS[-len(b) & 3]
    b += b"\0" * 8 + _EMPTY_STRING
    b += _ZEROS[-len(b) & 3]
    b += _EMPTY_STRING
    b += _ZEROS[-len(b) & 3]
    b += b"\0\0\0\0\0\0\0\0"  # texture.data [], uv_coordinates []
    b += _cdr_string(m["text"])
    b += _ZEROS[-len(b) & 3]
    b += _EMPTY_STRING  # mesh_resource
    b += _ZEROS[-len(b) & 3]
    b += _EMPTY_STRING  # mesh_file.filename
    b += _ZEROS[-len(b) & 3]
    b += b"\0\0\0\0"  # mesh_file.data []
    b += b"\0"  # mesh_use_embedded_materials


def marker_array_bytes(msg: dict[str, Any]) -> bytes:
    """CDR bytes of a MarkerArray dict made by rpr_interfaces.markers' builders, for Publisher.publish and
    BagWriter.write. Zero-padded to a multiple of 4 bytes, as rmw_fastrtps sends (and the recorder records)
    it: the graph's bag and core_loop's then hold the same bytes; without the padding they equal
    encode(MARKER_ARRAY_TYPE, msg)."""
    b = bytearray(_CDR_HEADER)
    markers = msg["markers"]
    b += _p_u32(len(markers))
    for m in markers:
        _marker_cdr(b, m)
    b += _ZEROS[-len(b) & 3]
    return bytes(b)


# --------------------------------------------------------------------------------------------------
# The generic path: a message dict of any type -> CDR, CDR -> a message object
# --------------------------------------------------------------------------------------------------
# A dict of a hot type is taken apart and handed to its layout (one layout per frame and names, cached):
# one implementation of each hot type's bytes. A few other types have a hand-written dict encoder; the
# rest go to mcap_ros2's dynamic encoder.

_LAYOUTS_MAX = 256
_js_layouts: dict[tuple[Any, ...], JointStateBytes] = {}  # by frame, names and the three lengths
_pose_layouts: dict[str, PoseBytes] = {}  # by frame
_six_layouts: dict[str, SixBytes] = {}
_jt_layouts: dict[tuple[Any, ...], JointReferenceBytes] = {}  # by frame and names


def _new_layout(cache: dict[Any, Any], key: Any, make: Callable[[], Any]) -> Any:
    """Make a layout and cache it (the caller has looked it up: not there)."""
    if len(cache) >= _LAYOUTS_MAX:
        cache.clear()
    enc = cache[key] = make()
    return enc


def _header_fields(h: Any) -> tuple[int, str]:
    """(stamp ns, frame_id) of a Header in any accepted form."""
    if type(h) is dict:
        st = h.get("stamp")
        if type(st) is dict:
            return st.get("sec", 0) * NS_PER_S + st.get("nanosec", 0), h.get("frame_id", "")
    elif h is None:
        return 0, ""
    if type(h) is not dict:
        h = _todict(h)
    sec, nsec = _time_pair(h.get("stamp"))
    return sec * NS_PER_S + nsec, h.get("frame_id", "")


def _vector(v: Any) -> Any:
    return () if v is None else v


def _enc_joint_state(m: Any) -> bytes:
    if type(m) is not dict:
        m = _todict(m)
    t_ns, frame = _header_fields(m.get("header"))
    names = m.get("name", ())
    pos, vel, eff = _vector(m.get("position")), _vector(m.get("velocity")), _vector(m.get("effort"))
    key = (frame, names if type(names) is tuple else tuple(names), len(pos), len(vel), len(eff))
    enc = _js_layouts.get(key) or _new_layout(_js_layouts, key,
                                              lambda: JointStateBytes(key[1], *key[2:], frame_id=frame))
    return enc.fields(t_ns, pos, vel, eff)


def _enc_pose_stamped(m: Any) -> bytes:
    if type(m) is not dict:
        m = _todict(m)
    t_ns, frame = _header_fields(m.get("header"))
    position, orientation = _pair_fields(m.get("pose"), "position", "orientation")
    enc = _pose_layouts.get(frame) or _new_layout(_pose_layouts, frame, lambda: PoseBytes(frame))
    return enc.values(t_ns, *_xyz(position), *_xyzw(orientation))


def _enc_vec_pair_stamped(field: str, a: str, c: str) -> Callable[[Any], bytes]:
    def enc(m: Any) -> bytes:
        if type(m) is not dict:
            m = _todict(m)
        t_ns, frame = _header_fields(m.get("header"))
        first, second = _pair_fields(m.get(field), a, c)
        enc = _six_layouts.get(frame) or _new_layout(_six_layouts, frame, lambda: SixBytes(frame))
        return enc.values(t_ns, *_xyz(first), *_xyz(second))

    return enc


def _enc_clock(m: Any) -> bytes:
    if type(m) is not dict:
        m = _todict(m)
    sec, nsec = _time_pair(m.get("clock"))
    return clock_bytes(sec * NS_PER_S + nsec)


def _enc_joint_trajectory(m: Any) -> bytes:
    """JointReferenceBytes' layout (one point of positions, velocities and accelerations for every joint, no
    effort, time_from_start 0); any other trajectory goes to the dynamic encoder."""
    if type(m) is not dict:
        m = _todict(m)
    names = m.get("joint_names", ())
    names = names if type(names) is tuple else tuple(names)
    points = m.get("points", ())
    if len(points) == 1:
        p = points[0] if type(points[0]) is dict else _todict(points[0])
        q, qd, qdd = _vector(p.get("positions")), _vector(p.get("velocities")), _vector(p.get("accelerations"))
        if (len(q) == len(qd) == len(qdd) == len(names) and not len(_vector(p.get("effort")))
                and _time_pair(p.get("time_from_start")) == (0, 0)):
            t_ns, frame = _header_fields(m.get("header"))
            enc = _jt_layouts.get((frame, names)) or _new_layout(_jt_layouts, (frame, names),
                                                               lambda: JointReferenceBytes(names, frame))
            return enc(t_ns, q, qd, qdd)
    return _dynamic_encoder("trajectory_msgs/msg/JointTrajectory")(m)


def _enc_string(m: Any) -> bytes:
    if type(m) is not dict:
        m = _todict(m)
    return _CDR_HEADER + _cdr_string(m.get("data", ""))


def _put_twists(b: bytearray, twists: Any) -> None:
    _put_u32(b, len(twists))
    for t in twists:
        lin, ang = _pair_fields(t, "linear", "angular")
        _align8(b)
        b += _p_6d(*_xyz(lin), *_xyz(ang))


def _enc_multi_dof_joint_trajectory(m: Any) -> bytearray:
    if type(m) is not dict:
        m = _todict(m)
    b = bytearray(_CDR_HEADER)
    _put_header(b, m.get("header"))
    _put_strings(b, m.get("joint_names", ()))
    points = m.get("points", ())
    _put_u32(b, len(points))
    for p in points:
        if type(p) is not dict:
            p = _todict(p)
        transforms = p.get("transforms", ())
        _put_u32(b, len(transforms))
        for tf in transforms:
            trans, rot = _pair_fields(tf, "translation", "rotation")
            _align8(b)
            b += _p_7d(*_xyz(trans), *_xyzw(rot))
        _put_twists(b, p.get("velocities", ()))
        _put_twists(b, p.get("accelerations", ()))
        _put_duration(b, p.get("time_from_start"))
    return b


def _enc_float64_multi_array(m: Any) -> bytearray:
    if type(m) is not dict:
        m = _todict(m)
    b = bytearray(_CDR_HEADER)
    layout = m.get("layout")
    if layout is not None and type(layout) is not dict:
        layout = _todict(layout)
    dims = layout.get("dim", ()) if layout else ()
    _put_u32(b, len(dims))
    for d in dims:
        if type(d) is not dict:
            d = _todict(d)
        _put_string(b, d.get("label", ""))
        _put_u32(b, d.get("size", 0))
        _put_u32(b, d.get("stride", 0))
    _put_u32(b, layout.get("data_offset", 0) if layout else 0)
    _put_f64s(b, m.get("data", ()))
    return b


def _byte_value(v: Any) -> int:
    if type(v) is int:
        return v
    if isinstance(v, bytes | bytearray):
        if len(v) != 1:
            raise ValueError(f"a byte field needs exactly one byte, got {v!r}")
        return v[0]
    return int(v)


def _enc_diagnostic_array(m: Any) -> bytearray:
    if type(m) is not dict:
        m = _todict(m)
    b = bytearray(_CDR_HEADER)
    _put_header(b, m.get("header"))
    status = m.get("status", ())
    _put_u32(b, len(status))
    for s in status:
        if type(s) is not dict:
            s = _todict(s)
        b += _p_level(_byte_value(s.get("level", 0)))
        _put_string(b, s.get("name", ""))
        _put_string(b, s.get("message", ""))
        _put_string(b, s.get("hardware_id", ""))
        values = s.get("values", ())
        _put_u32(b, len(values))
        for kv in values:
            key, value = _pair_fields(kv, "key", "value")
            _put_string(b, key or "")
            _put_string(b, value or "")
    return b


_FAST_ENCODERS: dict[str, Callable[[Any], bytes | bytearray]] = {
    "sensor_msgs/msg/JointState": _enc_joint_state,
    "geometry_msgs/msg/PoseStamped": _enc_pose_stamped,
    "geometry_msgs/msg/TwistStamped": _enc_vec_pair_stamped("twist", "linear", "angular"),
    "geometry_msgs/msg/WrenchStamped": _enc_vec_pair_stamped("wrench", "force", "torque"),
    "trajectory_msgs/msg/JointTrajectory": _enc_joint_trajectory,
    "trajectory_msgs/msg/MultiDOFJointTrajectory": _enc_multi_dof_joint_trajectory,
    "rosgraph_msgs/msg/Clock": _enc_clock,
    "std_msgs/msg/Float64MultiArray": _enc_float64_multi_array,
    "diagnostic_msgs/msg/DiagnosticArray": _enc_diagnostic_array,
    "std_msgs/msg/String": _enc_string,
}

FAST_TYPES: frozenset[str] = frozenset(_FAST_ENCODERS)
"""Types with a hand-written dict encoder (the hot types' go to their layouts)."""

# --------------------------------------------------------------------------------------------------
# The generic path, continued: mcap_ros2's dynamic encoder and decoder for every other type
# --------------------------------------------------------------------------------------------------

_TIME_TYPES = frozenset({"builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration"})
_SEQ_TYPES = {
    "geometry_msgs/msg/Vector3": ("x", "y", "z"),
    "geometry_msgs/msg/Point": ("x", "y", "z"),
    "geometry_msgs/msg/Quaternion": ("x", "y", "z", "w"),
}


def _normalize_value(type_name: str, value: Any) -> dict[str, Any]:
    """Bring a message in any accepted form into the nested dicts mcap_ros2's encoder takes."""
    if value is None:
        return {}
    if type_name in _TIME_TYPES and hasattr(value, "__index__") and not isinstance(value, bool):
        return stamp(operator.index(value))
    if type_name in _SEQ_TYPES and not isinstance(value, Mapping) and not hasattr(value, "x"):
        return dict(zip(_SEQ_TYPES[type_name], (float(x) for x in value), strict=True))
    src = _todict(value)
    out: dict[str, Any] = {}
    for f in _fields(type_name):
        if f.name not in src:
            continue
        v = src[f.name]
        if v is None:
            continue
        if f.primitive:
            if f.is_array:
                if f.type in ("uint8", "byte") and isinstance(v, bytes | bytearray):
                    out[f.name] = bytes(v)
                elif hasattr(v, "tolist"):
                    out[f.name] = v.tolist()  # numpy and array.array
                else:
                    out[f.name] = list(v)
                if f.type in ("byte", "uint8", "char") and isinstance(out[f.name], list):
                    out[f.name] = [_byte_value(x) for x in out[f.name]]
            elif f.type in ("byte", "uint8", "char") and isinstance(v, bytes | bytearray | str):
                out[f.name] = _byte_value(v if not isinstance(v, str) else v.encode("latin-1"))
            elif hasattr(v, "item"):
                out[f.name] = v.item()  # numpy scalar
            else:
                out[f.name] = v
        elif f.is_array:
            out[f.name] = [_normalize_value(f.type, e) for e in v]
        else:
            out[f.name] = _normalize_value(f.type, v)
    return out


def _dynamic_encoder(type_name: str) -> Callable[[Any], bytes]:
    enc = _dynamic_encoders.get(type_name)
    if enc is None:
        from rpr_interfaces.shim import mcap_dynamic

        _, serialize_dynamic = mcap_dynamic()

        with _lock:
            raw = serialize_dynamic(type_name, message_definition(type_name))[type_name]

        def enc(msg: Any, _raw: Callable[[Any], bytes] = raw, _t: str = type_name) -> bytes:
            return _raw(_normalize_value(_t, msg))

        _dynamic_encoders[type_name] = enc
    return enc


def encoder(type_name: str, fast: bool = True) -> Callable[[Any], bytes | bytearray]:
    """The dict encoder of a type: its hand-written one (:data:`FAST_TYPES`; a hot type's goes to its
    layout) or, and always with ``fast=False``, mcap_ros2's dynamic encoder."""
    name = normalize_type(type_name)
    if fast:
        f = _FAST_ENCODERS.get(name)
        if f is not None:
            return f
    return _dynamic_encoder(name)


def encode(type_name: str, msg: Any, *, fast: bool = True) -> bytes:
    """Serialise a message (see the module doc for the representation) to CDR bytes, including
    the 4-byte encapsulation header. ``fast=False`` forces mcap_ros2's dynamic encoder."""
    return bytes(encoder(type_name, fast)(msg))


def decode(type_name: str, data: bytes) -> Any:
    """Deserialise CDR bytes with mcap_ros2's decoder (attribute access by field name). A buffer that is
    no ``type_name`` (truncated, an absurd sequence length, bad UTF-8, ...) raises ValueError, as the
    fast readers below do: mcap_ros2 lets struct.error, IndexError and RuntimeError out."""
    name = normalize_type(type_name)
    dec = _dynamic_decoders.get(name)
    if dec is None:
        from rpr_interfaces.shim import mcap_dynamic

        generate_dynamic, _ = mcap_dynamic()

        with _lock:
            dec = generate_dynamic(name, message_definition(name))[name]
        _dynamic_decoders[name] = dec
    try:
        return dec(data)
    except (struct.error, UnicodeDecodeError, IndexError, ValueError, RuntimeError, OverflowError) as exc:
        raise ValueError(f"{name} CDR: malformed ({len(data)} bytes: {exc})") from None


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
        if self.o + 8 * n > len(self.data):  # before the cache: a count from the wire creates no struct
            raise ValueError(f"{n} doubles do not fit in the buffer")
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
        if o + 8 * n > len(data):  # before the cache: a count from the wire creates no struct
            raise ValueError(f"JointState CDR: {n} positions do not fit in {len(data)} bytes")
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
        if pre is not None and len(data) >= self._size and data[1] == 1 and data.startswith(pre, 12):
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
