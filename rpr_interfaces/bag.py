"""Writing and reading rosbag2 bags (MCAP storage) without rclpy.

A bag is a directory holding ``metadata.yaml`` (rosbag2 metadata version 9) and ``<dirname>_0.mcap``
(MCAP profile ``ros2``, schemas in ``ros2msg`` encoding with all their dependencies, messages in
``cdr``). ``rosbags``, ``ros2 bag``, Foxglove and PlotJuggler read it. This module must not import
rclpy: the in-process simulator uses it directly.

Writing::

    with BagWriter("runs/demo/bag") as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        bag.write("/joint_states", cdr_bytes, log_time_ns)            # already serialised (recorder)
        bag.write_message("/joint_states", {                            # plain Python (simulator)
            "header": header(t_ns, "base_link"),
            "name": ["j1", "j2", "j3"], "position": [0.0, 0.1, 0.2],
        }, t_ns)

Message representation for :meth:`BagWriter.write_message` and :func:`encode_cdr`:

* a message is a ``dict`` keyed by the ROS field names; missing fields take the ``.msg`` default
  (0, "", empty array, ``w = 1`` for quaternions). Objects with those attributes (rclpy messages,
  the decoded messages of :func:`read_bag`, ``SimpleNamespace``) are accepted too.
* ``builtin_interfaces/Time`` and ``Duration`` fields: ``{"sec": int, "nanosec": int}`` or a plain
  ``int`` of nanoseconds (see :func:`stamp`). ``std_msgs/Header``: ``{"stamp": ..., "frame_id": str}``
  (see :func:`header`).
* ``geometry_msgs`` ``Vector3`` / ``Point`` / ``Quaternion``: a dict ``{"x", "y", "z"[, "w"]}`` or a
  sequence ``(x, y, z[, w])``.
* arrays of numbers: list, tuple, ``array.array`` or 1-D numpy array; arrays of messages: lists of
  dicts; strings: ``str`` (UTF-8 encoded); ``byte``/``uint8`` scalars: ``int`` (or 1-byte ``bytes``).

Hand-written CDR encoders cover the hot types listed in :data:`FAST_TYPES` (~0.2-4 us a message);
every other type goes through mcap_ros2's dynamic encoder built from the type's definition
(~5-60 us). Both produce little-endian plain CDR with zero padding: the bytes rmw_fastrtps puts on
the wire for the same values, except that FastCDR leaves padding bytes uninitialised. Note that
``rclpy.serialization.serialize_message`` also appends the unused tail of its size estimate (8 bytes
for a JointState); rosbags rejects such buffers, so store raw subscription data or these encoders'
output, not serialize_message output.

A SIGKILLed writer leaves an .mcap without summary and no metadata.yaml; every chunk completed
before (chunks are written when full and by :meth:`BagWriter.flush`) is recovered by
``rpr-bag-recover`` (:mod:`rpr_sim.tools.bag_recover`).
"""

from __future__ import annotations

import array
import json
import operator
import os
import struct
import sys
import threading
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "DEFAULT_QOS_PROFILE_YAML",
    "FAST_TYPES",
    "BagWriter",
    "decode_cdr",
    "encode_cdr",
    "header",
    "message_definition",
    "normalize_type",
    "qos_profile_yaml",
    "read_all_arrays",
    "read_arrays",
    "read_bag",
    "register_definition",
    "stamp",
    "type_description_hash",
]

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9
_SEPARATOR = "=" * 80

# --------------------------------------------------------------------------------------------------
# QoS
# --------------------------------------------------------------------------------------------------

_INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE as rosbag2 writes it


def qos_profile_yaml(
    reliability: str = "reliable",
    durability: str = "volatile",
    history: str = "unknown",
    depth: int = 0,
) -> str:
    """One offered QoS profile in the YAML form rosbag2 (metadata v9) stores per topic.

    The default is what the rosbag2 recorder sees for an ordinary rclpy/rclcpp publisher
    (history and depth are not visible through discovery, hence ``unknown``/``0``). Use
    ``durability="transient_local"`` for latched topics such as ``/tf_static``.
    """
    profile = {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(_INFINITE),
        "lifespan": dict(_INFINITE),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(_INFINITE),
        "avoid_ros_namespace_conventions": False,
    }
    return yaml.safe_dump([profile], sort_keys=False, default_flow_style=False)


DEFAULT_QOS_PROFILE_YAML = qos_profile_yaml()


def _parse_qos(text: str) -> list[dict[str, Any]]:
    try:
        data = yaml.safe_load(text) if text and text.strip() else []
    except yaml.YAMLError as exc:
        raise ValueError(f"offered QoS profiles are not valid YAML: {exc}") from None
    if isinstance(data, dict):
        data = [data]
    if not isinstance(data, list) or not all(isinstance(p, dict) for p in data):
        raise ValueError("offered QoS profiles must be a YAML list of mappings (see qos_profile_yaml())")
    return data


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
                    f"is not under {where}; register it with rpr_interfaces.bag.register_definition()"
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


# --------------------------------------------------------------------------------------------------
# Fast CDR encoders (little endian, plain CDR as rmw_fastrtps writes it)
# --------------------------------------------------------------------------------------------------
# Alignment is relative to the end of the 4-byte encapsulation header. The buffers below start with
# that header, so a position p is n-aligned when (p - 4) % n == 0: for n <= 4 that is p % n == 0,
# for 8 the padding is (4 - p) & 7. Sequences write a uint32 count; an empty sequence adds no
# padding for its (absent) elements.

_HDR = b"\x00\x01\x00\x00"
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


def _enc_string(m: Any) -> bytes:
    if type(m) is not dict:
        m = _todict(m)
    return _HDR + _cdr_string(m.get("data", ""))


def _enc_clock(m: Any) -> bytes:
    if type(m) is not dict:
        m = _todict(m)
    return _HDR + _p_time(*_time_pair(m.get("clock")))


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
_js_prefix: dict[tuple[bytes, tuple[str, ...]], bytes] = {}
_js_tail: dict[tuple[int, int, int, int], Callable[..., bytes]] = {}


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
    b = bytearray(_HDR)
    b += b"\0" * 8
    b += _cdr_string(frame_id)
    _put_strings(b, names)
    return bytes(b[12:])


def _js_tail_packer(offset: int, n_pos: int, n_vel: int, n_eff: int) -> Callable[..., bytes]:
    """A struct packer for JointState's three float64 sequences starting at an absolute buffer offset."""
    return struct.Struct("<" + f64_sequences_format(offset, (n_pos, n_vel, n_eff))[0]).pack


def _small_f64_list(v: Any) -> Any:
    """numpy / array.array -> list (cheap for the few joints of an arm); others unchanged."""
    tolist = getattr(v, "tolist", None)
    return tolist() if tolist is not None else v


def _enc_joint_state(m: Any) -> bytes | bytearray:
    if type(m) is not dict:
        m = _todict(m)
    sec, nsec, fid = _header_parts(m.get("header"))
    names = m.get("name", ())
    key = (fid, names if type(names) is tuple else tuple(names))
    pre = _js_prefix.get(key)
    if pre is None:  # frame_id and names rarely change: cache their CDR bytes
        b = bytearray(_HDR)
        b += b"\0" * 8
        b += fid
        _put_strings(b, names)
        pre = bytes(b[12:])
        if len(_js_prefix) >= 256:
            _js_prefix.clear()
        _js_prefix[key] = pre
    pos = m.get("position", ())
    vel = m.get("velocity", ())
    eff = m.get("effort", ())
    tp, tv, te = type(pos), type(vel), type(eff)
    if tp is not list and tp is not tuple and pos is not None and len(pos) <= 64:
        pos = _small_f64_list(pos)
        tp = type(pos)
    if tv is not list and tv is not tuple and vel is not None and len(vel) <= 64:
        vel = _small_f64_list(vel)
        tv = type(vel)
    if te is not list and te is not tuple and eff is not None and len(eff) <= 64:
        eff = _small_f64_list(eff)
        te = type(eff)
    if (tp is list or tp is tuple) and (tv is list or tv is tuple) and (te is list or te is tuple):
        np_, nv, ne = len(pos), len(vel), len(eff)
        tk = (len(pre), np_, nv, ne)
        tail = _js_tail.get(tk)
        if tail is None:
            if len(_js_tail) >= 256:
                _js_tail.clear()
            tail = _js_tail[tk] = _js_tail_packer(12 + len(pre), np_, nv, ne)
        return _HDR + _p_time(sec, nsec) + pre + tail(np_, *pos, nv, *vel, ne, *eff)
    b = bytearray(_HDR)
    b += _p_time(sec, nsec)
    b += pre
    _put_f64s(b, pos)
    _put_f64s(b, vel)
    _put_f64s(b, eff)
    return b


def _enc_pose_stamped(m: Any) -> bytes:
    if type(m) is not dict:
        m = _todict(m)
    sec, nsec, fid = _header_parts(m.get("header"))
    position, orientation = _pair_fields(m.get("pose"), "position", "orientation")
    return _HDR + _p_time(sec, nsec) + fid + _ZEROS[-len(fid) & 7] + _p_7d(*_xyz(position), *_xyzw(orientation))


def _enc_vec_pair_stamped(field: str, a: str, c: str) -> Callable[[Any], bytes]:
    def enc(m: Any) -> bytes:
        if type(m) is not dict:
            m = _todict(m)
        sec, nsec, fid = _header_parts(m.get("header"))
        first, second = _pair_fields(m.get(field), a, c)
        return _HDR + _p_time(sec, nsec) + fid + _ZEROS[-len(fid) & 7] + _p_6d(*_xyz(first), *_xyz(second))

    return enc


def _enc_joint_trajectory(m: Any) -> bytearray:
    if type(m) is not dict:
        m = _todict(m)
    b = bytearray(_HDR)
    _put_header(b, m.get("header"))
    _put_strings(b, m.get("joint_names", ()))
    points = m.get("points", ())
    _put_u32(b, len(points))
    for p in points:
        if type(p) is not dict:
            p = _todict(p)
        _put_f64s(b, p.get("positions", ()))
        _put_f64s(b, p.get("velocities", ()))
        _put_f64s(b, p.get("accelerations", ()))
        _put_f64s(b, p.get("effort", ()))
        _put_duration(b, p.get("time_from_start"))
    return b


def _put_twists(b: bytearray, twists: Any) -> None:
    _put_u32(b, len(twists))
    for t in twists:
        lin, ang = _pair_fields(t, "linear", "angular")
        _align8(b)
        b += _p_6d(*_xyz(lin), *_xyz(ang))


def _enc_multi_dof_joint_trajectory(m: Any) -> bytearray:
    if type(m) is not dict:
        m = _todict(m)
    b = bytearray(_HDR)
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
    b = bytearray(_HDR)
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
    b = bytearray(_HDR)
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


_FAST_ENCODERS: dict[str, Callable[[Any], bytearray]] = {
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
"""Types with a hand-written CDR encoder."""

# --------------------------------------------------------------------------------------------------
# Dynamic (mcap_ros2) encoding for every other type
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


def _encoder(type_name: str, fast: bool = True) -> Callable[[Any], bytes | bytearray]:
    name = normalize_type(type_name)
    if fast:
        f = _FAST_ENCODERS.get(name)
        if f is not None:
            return f
    return _dynamic_encoder(name)


def encode_cdr(type_name: str, msg: Any, *, fast: bool = True) -> bytes:
    """Serialise a message (see the module doc for the representation) to CDR bytes, including
    the 4-byte encapsulation header. ``fast=False`` forces mcap_ros2's dynamic encoder."""
    return bytes(_encoder(type_name, fast)(msg))


def decode_cdr(type_name: str, data: bytes) -> Any:
    """Deserialise CDR bytes with mcap_ros2's decoder (attribute access by field name)."""
    name = normalize_type(type_name)
    dec = _dynamic_decoders.get(name)
    if dec is None:
        from rpr_interfaces.shim import mcap_dynamic

        generate_dynamic, _ = mcap_dynamic()

        with _lock:
            dec = generate_dynamic(name, message_definition(name))[name]
        _dynamic_decoders[name] = dec
    return dec(data)


# --------------------------------------------------------------------------------------------------
# MCAP file writer
# --------------------------------------------------------------------------------------------------
# A lean chunked MCAP writer, kept because `python -m bench --only bag` shows it is needed: on the
# 100,615 messages of a 10 s bench run (same bytes, 1 MiB chunks, fsync), mcap.writer.Writer takes
# 7.7 us a message, BagWriter.write 3.4 (1.8-2.5x faster) and write_steps, core_loop's path, 1.6
# (4-5x); from dicts, write_message 17.7 against mcap_ros2's Writer 35.2 (the hand-written encoders
# are 4x faster; other types 0.7-0.9x). The files read back to identical records (docs/benchmarks.md).
# The record classes of mcap.records write all the non-message records. Schema and Channel records go
# straight into the data section (outside chunks), so after flush() every topic is on disk even if it
# has no message yet.

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_p_msg_record = struct.Struct("<BQHIQQ").pack  # opcode, record length, channel, sequence, log, publish
_OP_MESSAGE = 0x05
_OP_MESSAGE_INDEX = 0x07
_p_msg_index_head = struct.Struct("<BQHI").pack


# The writer named in every bag's MCAP header since the first release: a stable name, not a module path,
# so that moving the module leaves the bags byte-identical.
MCAP_LIBRARY = "rpr_sim.bag"


class _McapWriter:
    def __init__(self, stream: Any, chunk_size: int, compression: str, library: str) -> None:
        from mcap.data_stream import RecordBuilder
        from mcap.records import Header

        if compression == "zstd":
            import zstandard

            self._compress: Callable[[bytes], bytes] | None = zstandard.ZstdCompressor().compress
        elif compression == "lz4":
            import lz4.frame

            self._compress = lz4.frame.compress
        else:
            self._compress = None
        self._compression = compression
        self._f = stream
        self._chunk_size = chunk_size
        self._schemas: list[Any] = []
        self._channels: list[Any] = []
        self._chunk_indexes: list[Any] = []
        self._metadata_indexes: list[Any] = []
        self._channel_counts: dict[int, int] = {}
        self._count = 0
        self._start = 0
        self._end = 0
        self._chunk_count = 0
        self._metadata_count = 0
        self._reset_chunk()
        rb = RecordBuilder()
        Header(profile="ros2", library=library).write(rb)
        self._f.write(_MCAP_MAGIC + rb.end())

    def _reset_chunk(self) -> None:
        self._parts: list[Any] = []
        self._size = 0
        self._index: dict[int, list[int]] = {}
        self._cstart = 0
        self._cend = 0
        self._cn = 0

    def _write_top(self, record: Any) -> tuple[int, int]:
        from mcap.data_stream import RecordBuilder

        rb = RecordBuilder()
        record.write(rb)
        data = rb.end()
        offset = self._f.tell()
        self._f.write(data)
        return offset, len(data)

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        from mcap.records import Schema

        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._write_top(schema)
        return schema.id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]) -> int:
        from mcap.records import Channel

        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            metadata=dict(metadata),
            schema_id=schema_id,
        )
        self._channels.append(channel)
        self._channel_counts[channel.id] = 0
        self._write_top(channel)
        self._f.flush()
        return channel.id

    def add_message(self, channel_id: int, sequence: int, log_time: int, publish_time: int, data: Any) -> None:
        n = len(data)
        parts = self._parts
        parts.append(_p_msg_record(_OP_MESSAGE, 22 + n, channel_id, sequence, log_time, publish_time))
        parts.append(data)
        idx = self._index.get(channel_id)
        if idx is None:
            idx = self._index[channel_id] = []
        idx.append(log_time)
        idx.append(self._size)
        self._size += 31 + n
        self._chunk_added(log_time, log_time, 1)

    def add_messages(self, items: Sequence[tuple[int, int, bytes]], log_time: int) -> None:
        """add_message for several messages with one log (= publish) time: (channel, sequence, data)."""
        parts, index, size = self._parts, self._index, self._size
        pack = _p_msg_record
        for channel_id, sequence, data in items:
            n = len(data)
            parts.append(pack(_OP_MESSAGE, 22 + n, channel_id, sequence, log_time, log_time))
            parts.append(data)
            idx = index.get(channel_id)
            if idx is None:
                idx = index[channel_id] = []
            idx.append(log_time)
            idx.append(size)
            size += 31 + n
        self._size = size
        self._chunk_added(log_time, log_time, len(items))

    def add_rows(self, rows: Any, channels: Sequence[tuple[int, int]], log_times: Any,
                 extras: Mapping[int, Sequence[tuple[int, int, int, bytes]]] | None = None) -> None:
        """Whole steps of message records at once: ``rows`` (B, S) uint8, row k the complete records of
        step k, at the row offsets of ``channels`` ((channel id, offset), in step order), logged at
        ``log_times[k]``. ``extras``: row -> (position among the channels, channel, sequence, data) of
        records inserted into that step. The same bytes, and the same chunks, as add_messages per step."""
        import numpy as np

        n, width = rows.shape
        times = np.asarray(log_times, dtype=np.int64)
        extras = extras or {}
        starts = [o for _, o in channels] + [width]  # where the record at each position begins in a row
        added = {}  # row -> (its extra records by position, how far each channel's record moves in that row)
        row_size = np.full(n, width, dtype=np.int64)
        for k, more in extras.items():
            recs = sorted(more, key=lambda e: e[0])
            shift = np.zeros(len(channels), dtype=np.int64)
            for position, _, _, data in recs:
                shift[position:] += 31 + len(data)
            added[k] = (recs, shift)
            row_size[k] += sum(31 + len(d) for _, _, _, d in recs)
        i = 0
        while i < n:
            room = self._chunk_size - self._size  # > 0: a full chunk is closed at once
            ends = np.cumsum(row_size[i:])
            r = min(n - i, int(np.searchsorted(ends, room)) + 1)  # rows until the chunk is full
            first = self._size
            row_start = first + np.concatenate(([0], ends[:r - 1]))
            t = times[i:i + r]
            ks = sorted(k for k in added if i <= k < i + r)
            pieces, a = [], i
            for k in ks:
                recs, _ = added[k]
                pieces.append(rows[a:k].tobytes())
                row, cut = rows[k], 0
                for position, cid, seq, data in recs:
                    pieces.append(row[cut:starts[position]].tobytes())
                    cut = starts[position]
                    pieces.append(_p_msg_record(_OP_MESSAGE, 22 + len(data), cid, seq, int(times[k]), int(times[k])))
                    pieces.append(data)
                pieces.append(row[cut:].tobytes())
                a = k + 1
            pieces.append(rows[a:i + r].tobytes())
            rel = np.array([k - i for k in ks], dtype=np.int64)
            shifts = np.array([added[k][1] for k in ks], dtype=np.int64).reshape(len(ks), len(channels))
            for j, (cid, offset) in enumerate(channels):
                at = row_start + offset
                at[rel] += shifts[:, j]
                idx = self._index.get(cid)
                if idx is None:
                    idx = self._index[cid] = []
                idx.extend(np.column_stack((t, at)).ravel().tolist())
            for k in ks:  # the extras' own entries
                recs, _ = added[k]
                pos = int(row_start[k - i])
                inserted = 0
                for position, cid, _, data in recs:
                    idx = self._index.get(cid)
                    if idx is None:
                        idx = self._index[cid] = []
                    idx += (int(times[k]), pos + starts[position] + inserted)
                    inserted += 31 + len(data)
            self._parts.extend(pieces)
            self._size = first + int(ends[r - 1])
            self._chunk_added(int(t.min()), int(t.max()), r * len(channels) + sum(len(added[k][0]) for k in ks))
            i += r

    def _chunk_added(self, first: int, last: int, count: int) -> None:
        """Count messages logged in [first, last] into the open chunk, widen its time range, close it
        once it is full."""
        if self._cn:
            if first < self._cstart:
                self._cstart = first
            if last > self._cend:
                self._cend = last
        else:
            self._cstart, self._cend = first, last
        self._cn += count
        if self._size >= self._chunk_size:
            self.end_chunk()

    def end_chunk(self) -> None:
        """Write the chunk being built (if it has messages) and its message indexes."""
        if not self._cn:
            return
        from mcap.records import Chunk, ChunkIndex

        raw = b"".join(self._parts)
        data = self._compress(raw) if self._compress is not None else raw
        chunk = Chunk(
            compression=self._compression,
            data=data,
            message_end_time=self._cend,
            message_start_time=self._cstart,
            uncompressed_crc=zlib.crc32(raw),
            uncompressed_size=len(raw),
        )
        chunk_offset, chunk_length = self._write_top(chunk)
        index_start = chunk_offset + chunk_length
        offsets: dict[int, int] = {}
        pos = index_start
        blobs = []
        for cid in sorted(self._index):
            entries = self._index[cid]
            body = _u64_array_bytes(entries)
            blob = _p_msg_index_head(_OP_MESSAGE_INDEX, 6 + len(body), cid, len(body)) + body
            offsets[cid] = pos
            pos += len(blob)
            blobs.append(blob)
            self._channel_counts[cid] = self._channel_counts.get(cid, 0) + len(entries) // 2
        self._f.write(b"".join(blobs))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=self._cstart,
                message_end_time=self._cend,
                chunk_start_offset=chunk_offset,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=pos - index_start,
                compression=self._compression,
                compressed_size=len(data),
                uncompressed_size=len(raw),
            )
        )
        if self._count:
            self._start = min(self._start, self._cstart)
            self._end = max(self._end, self._cend)
        else:
            self._start, self._end = self._cstart, self._cend
        self._count += self._cn
        self._chunk_count += 1
        self._reset_chunk()
        self._f.flush()  # every complete chunk reaches the OS: a SIGKILL loses only the open chunk

    def add_metadata(self, name: str, metadata: dict[str, str]) -> None:
        from mcap.records import Metadata, MetadataIndex

        self.end_chunk()
        offset, length = self._write_top(Metadata(name=name, metadata=metadata))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))
        self._metadata_count += 1

    def flush(self) -> None:
        self.end_chunk()
        self._f.flush()

    def finish(self) -> None:
        """Data end, summary (schemas, channels, statistics, chunk and metadata indexes, summary
        offsets), footer and the closing magic."""
        from mcap.data_stream import RecordBuilder
        from mcap.opcode import Opcode
        from mcap.records import DataEnd, Footer, Statistics, SummaryOffset

        self.end_chunk()
        self._write_top(DataEnd(data_section_crc=0))
        summary_start = self._f.tell()
        rb = RecordBuilder()
        offsets: list[Any] = []

        def group(opcode: int, records: Iterable[Any]) -> None:
            begin = rb.count
            for r in records:
                r.write(rb)
            if rb.count > begin:
                offsets.append(
                    SummaryOffset(group_opcode=opcode, group_start=summary_start + begin, group_length=rb.count - begin)
                )

        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        stats = Statistics(
            attachment_count=0,
            channel_count=len(self._channels),
            channel_message_counts=dict(self._channel_counts),
            chunk_count=self._chunk_count,
            message_count=self._count,
            message_end_time=self._end,
            message_start_time=self._start,
            metadata_count=self._metadata_count,
            schema_count=len(self._schemas),
        )
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + rb.count
        for o in offsets:
            o.write(rb)
        summary = rb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
        self._f.write(summary)
        fb = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc).write(fb)
        self._f.write(fb.end() + _MCAP_MAGIC)
        self._f.flush()


def _u64_array_bytes(values: list[int]) -> bytes:
    if _LITTLE:
        return array.array("Q", values).tobytes()
    return struct.pack(f"<{len(values)}Q", *values)


# --------------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------------


@dataclass
class _Topic:
    name: str
    type: str
    channel_id: int
    qos: list[dict[str, Any]]
    type_hash: str
    count: int = 0
    encoder: Callable[[Any], bytes | bytearray] | None = None


class BagWriter:
    """Writes a rosbag2 bag directory (``metadata.yaml`` + ``<dirname>_0.mcap``).

    ``chunk_size`` is the uncompressed size (bytes) at which a chunk is closed and written;
    ``compression`` is ``None``, ``"zstd"`` or ``"lz4"`` (per chunk). A completed chunk goes to the
    OS at once; messages of the chunk being built are only in memory until it fills up or
    :meth:`flush` ends it, so a crash loses at most those (rpr-bag-recover restores the rest).
    ``metadata.yaml`` and the MCAP summary are written by :meth:`close`. The target directory must
    not exist or be empty. Thread-safe. Use as a context manager or call :meth:`close`.
    """

    def __init__(
        self,
        directory: str | os.PathLike[str],
        *,
        chunk_size: int = 1024 * 1024,
        compression: str | None = None,
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        comp = {None: "", "": "", "none": "", "zstd": "zstd", "lz4": "lz4"}
        key = compression.lower() if isinstance(compression, str) else compression
        if key not in comp:
            raise ValueError(f"compression must be None, 'zstd' or 'lz4', not {compression!r}")
        if int(chunk_size) <= 0:
            raise ValueError("chunk_size must be positive")
        self.path = Path(os.path.abspath(os.fspath(directory)))
        if self.path.exists():
            if not self.path.is_dir():
                raise FileExistsError(f"bag path {self.path} exists and is not a directory")
            if any(self.path.iterdir()):
                raise FileExistsError(
                    f"bag directory {self.path} already exists and is not empty; "
                    "refusing to overwrite it (choose a new directory or remove it)"
                )
        self.path.mkdir(parents=True, exist_ok=True)
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._lock = threading.Lock()
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[tuple[str, str], int] = {}
        self._start: int | None = None
        self._end = 0
        self._total = 0
        self._closed = False
        self._file = open(self.mcap_path, "xb")  # closed in close()
        try:
            self._writer = _McapWriter(self._file, int(chunk_size), comp[key], MCAP_LIBRARY)
        except BaseException:
            self._file.close()
            raise

    # -- topics -------------------------------------------------------------------------------

    def add_topic(
        self,
        name: str,
        type_name: str,
        qos_profile_yaml: str = DEFAULT_QOS_PROFILE_YAML,
        *,
        message_definition: str | None = None,
        type_description_hash: str | None = None,
    ) -> int:
        """Register a topic; returns its MCAP channel id. Adding the same topic with the same type
        again returns the existing id. ``message_definition`` overrides the schema text (default:
        :func:`message_definition` of the type), ``type_description_hash`` the RIHS01 hash."""
        tname = normalize_type(type_name)
        if not name or not isinstance(name, str):
            raise ValueError(f"invalid topic name {name!r}")
        qos = _parse_qos(qos_profile_yaml)
        with self._lock:
            self._check_open()
            existing = self._topics.get(name)
            if existing is not None:
                if existing.type != tname:
                    raise ValueError(f"topic {name} was already added with type {existing.type}")
                return existing.channel_id
            text = message_definition if message_definition is not None else _module_definition(tname)
            thash = type_description_hash if type_description_hash is not None else _module_hash(tname)
            schema_key = (tname, text)
            schema_id = self._schemas.get(schema_key)
            if schema_id is None:
                schema_id = self._writer.add_schema(tname, "ros2msg", text.encode("utf-8"))
                self._schemas[schema_key] = schema_id
            qos_text = yaml.safe_dump(qos, sort_keys=False, default_flow_style=False) if qos else ""
            channel_id = self._writer.add_channel(
                name, "cdr", schema_id, {"offered_qos_profiles": qos_text, "topic_type_hash": thash}
            )
            self._topics[name] = _Topic(name, tname, channel_id, qos, thash)
            return channel_id

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> type name."""
        return {t.name: t.type for t in self._topics.values()}

    @property
    def message_counts(self) -> dict[str, int]:
        """Topic name -> messages written so far."""
        return {t.name: t.count for t in self._topics.values()}

    @property
    def closed(self) -> bool:
        return self._closed

    # -- writing ------------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"bag {self.path} is closed")

    def _topic(self, topic: str) -> _Topic:
        try:
            return self._topics[topic]
        except KeyError:
            raise KeyError(f"topic {topic!r} was not added to the bag (call add_topic first)") from None

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Write one already CDR-serialised message (with its 4-byte encapsulation header), e.g.
        the bytes of a raw subscription. ``publish_time_ns`` defaults to ``log_time_ns``."""
        t = self._topic(topic)
        if type(data) is not bytes:
            data = bytes(data)  # the chunk keeps a reference until it is written
        self._write(t, data, log_time_ns, publish_time_ns)

    def write_step(self, log_time_ns: int, items: Sequence[tuple[str, bytes]]) -> None:
        """Write several already serialised messages logged (and published) at one time: what a
        simulation step produces. The same records as ``write`` one by one, with one lock and one pass."""
        log_time_ns = int(log_time_ns)
        topics = self._topics
        records = []
        with self._lock:
            if self._closed:
                raise ValueError(f"bag {self.path} is closed")
            resolved = []
            for name, data in items:  # every topic first: a bad one writes nothing
                t = topics.get(name)
                if t is None:
                    raise KeyError(f"topic {name!r} was not added to the bag (call add_topic first)")
                resolved.append((t, data if type(data) is bytes else bytes(data)))
            for t, data in resolved:
                records.append((t.channel_id, t.count & 0xFFFFFFFF, data))
                t.count += 1
            self._writer.add_messages(records, log_time_ns)
            self._total += len(records)
            if self._start is None or log_time_ns < self._start:
                self._start = log_time_ns
            if log_time_ns > self._end:
                self._end = log_time_ns

    def write_steps(self, log_times_ns: Any, items: Sequence[tuple[str, Any]],
                    extras: Mapping[int, Sequence[tuple[int, str, bytes]]] | None = None) -> None:
        """``write_step`` for B steps at once, with numpy: ``log_times_ns`` (B,), and per topic, in the
        order of a step, its B serialised messages of one size as a (B, n) uint8 array. ``extras``:
        step index -> (position among the items, topic, bytes) of messages only some steps have. The
        same records, sequence numbers and chunks as B calls of write_step."""
        import numpy as np

        times = np.asarray(log_times_ns, dtype=np.int64).reshape(-1)
        n = len(times)
        topics = self._topics
        extras = extras or {}
        with self._lock:
            if self._closed:
                raise ValueError(f"bag {self.path} is closed")
            step_topics = {name for name, _ in items}
            for k, more in extras.items():
                if not 0 <= k < n:
                    raise ValueError(f"extra messages for step {k} of a block of {n}")
                for position, name, _ in more:
                    if name not in topics:
                        raise KeyError(f"topic {name!r} was not added to the bag (call add_topic first)")
                    if name in step_topics or not 0 <= position <= len(items):
                        raise ValueError(f"extra {name!r} at position {position}: a topic of every step, or "
                                         f"outside 0..{len(items)}")
            resolved = []
            for name, payload in items:  # every topic first: a bad one writes nothing
                t = topics.get(name)
                if t is None:
                    raise KeyError(f"topic {name!r} was not added to the bag (call add_topic first)")
                if any(t is other for other, _ in resolved):
                    raise ValueError(f"topic {name!r} appears twice in one step")
                if payload.dtype != np.uint8 or payload.ndim != 2 or payload.shape[0] != n:
                    raise ValueError(f"{name}: expected a ({n}, size) uint8 array, got {payload.dtype} "
                                     f"{payload.shape}")
                resolved.append((t, payload))
            if not resolved:
                raise ValueError("write_steps: no topic in the step")
            if not n:
                return
            width = sum(31 + p.shape[1] for _, p in resolved)
            rows = np.empty((n, width), dtype=np.uint8)
            stamp8 = times.astype("<u8").view(np.uint8).reshape(n, 8)
            channels = []
            o = 0
            for t, payload in resolved:
                size = payload.shape[1]
                rows[:, o:o + 11] = np.frombuffer(_p_msg_record(_OP_MESSAGE, 22 + size, t.channel_id, 0, 0, 0)[:11],
                                                  dtype=np.uint8)
                seq = (t.count + np.arange(n, dtype=np.int64)) & 0xFFFFFFFF
                rows[:, o + 11:o + 15] = seq.astype("<u4").view(np.uint8).reshape(n, 4)
                rows[:, o + 15:o + 23] = stamp8
                rows[:, o + 23:o + 31] = stamp8
                rows[:, o + 31:o + 31 + size] = payload
                channels.append((t.channel_id, o))
                t.count += n
                o += 31 + size
            inserted: dict[int, list[tuple[int, int, int, bytes]]] = {}
            for k in sorted(extras):
                for position, name, data in sorted(extras[k], key=lambda e: e[0]):
                    t = topics[name]
                    inserted.setdefault(k, []).append((position, t.channel_id, t.count & 0xFFFFFFFF, bytes(data)))
                    t.count += 1
                    self._total += 1
            self._writer.add_rows(rows, channels, times, inserted)
            self._total += n * len(resolved)
            first, last = int(times.min()), int(times.max())
            if self._start is None or first < self._start:
                self._start = first
            if last > self._end:
                self._end = last

    def write_message(self, topic: str, msg: Any, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Serialise a plain-Python message (module doc) of the topic's type and write it."""
        t = self._topic(topic)
        enc = t.encoder
        if enc is None:
            enc = t.encoder = _encoder(t.type)
        self._write(t, enc(msg), log_time_ns, publish_time_ns)

    def _write(self, t: _Topic, data: Any, log_time_ns: int, publish_time_ns: int | None) -> None:
        log_time_ns = int(log_time_ns)
        with self._lock:
            if self._closed:
                raise ValueError(f"bag {self.path} is closed")
            self._writer.add_message(
                t.channel_id,
                t.count & 0xFFFFFFFF,
                log_time_ns,
                log_time_ns if publish_time_ns is None else int(publish_time_ns),
                data,
            )
            t.count += 1
            self._total += 1
            if self._start is None or log_time_ns < self._start:
                self._start = log_time_ns
            if log_time_ns > self._end:
                self._end = log_time_ns

    def flush(self, fsync: bool = False) -> None:
        """End the chunk in progress and hand everything written so far to the OS (and to the
        disk with ``fsync=True``), so a crash after this loses nothing written before it."""
        with self._lock:
            self._check_open()
            self._writer.flush()
            if fsync:
                os.fsync(self._file.fileno())

    # -- closing ------------------------------------------------------------------------------

    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping for the messages written so far."""
        start = self._start if self._start is not None else 0
        duration = (self._end - start) if self._start is not None else 0
        rel = self.mcap_path.name
        return {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self._total,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.type,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": t.qos,
                        "type_description_hash": t.type_hash,
                    },
                    "message_count": t.count,
                }
                for t in self._topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [rel],
            "files": [
                {
                    "path": rel,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": self._total,
                }
            ],
            "custom_data": dict(self._custom_data),
            "ros_distro": ROS_DISTRO,
        }

    def close(self) -> None:
        """Write the MCAP summary and footer and ``metadata.yaml``. Safe to call more than once."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                info = self.metadata()
                inner = yaml.safe_dump(info, sort_keys=False, default_flow_style=False, allow_unicode=True)
                self._writer.add_metadata("rosbag2", {"serialized_metadata": inner})
                self._writer.finish()
                self._file.flush()
                os.fsync(self._file.fileno())
            finally:
                self._file.close()
            text = yaml.safe_dump(
                {"rosbag2_bagfile_information": info},
                sort_keys=False,
                default_flow_style=False,
                allow_unicode=True,
            )
            tmp = self.path / "metadata.yaml.tmp"
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, self.path / "metadata.yaml")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# add_topic's keyword arguments shadow the module-level functions of the same name
_module_definition = message_definition
_module_hash = type_description_hash

# --------------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------------


def _mcap_files(directory: str | os.PathLike[str]) -> list[Path]:
    path = Path(directory)
    if path.is_file():
        return [path]
    meta = path / "metadata.yaml"
    if meta.is_file():
        info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        files = [path / Path(p).name for p in info.get("relative_file_paths", [])]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise FileNotFoundError(f"bag {path}: files listed in metadata.yaml are missing: {missing}")
        return files
    files = sorted(path.glob("*.mcap"))
    if not files:
        raise FileNotFoundError(f"{path} is not a bag: no metadata.yaml and no .mcap file")
    return files


def read_bag(
    directory: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> dict[str, list[tuple[int, Any]]]:
    """All messages of a bag: topic -> [(log_time_ns, decoded message)] in log-time order.

    Messages are decoded by mcap_ros2 from the schemas stored in the bag (attribute access by
    field name; ``uint8[]`` fields come back as ``bytes``). ``topics`` limits the topics read;
    requested topics without messages map to empty lists.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    wanted = None if topics is None else list(topics)
    out: dict[str, list[tuple[int, Any]]] = {t: [] for t in wanted} if wanted is not None else {}
    for file in _mcap_files(directory):
        with open(file, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            if summary is not None and wanted is None:
                for ch in summary.channels.values():
                    out.setdefault(ch.topic, [])
            for _schema, channel, message, decoded in reader.iter_decoded_messages(topics=wanted):
                out.setdefault(channel.topic, []).append((message.log_time, decoded))
    for msgs in out.values():
        msgs.sort(key=lambda m: m[0])
    return out


def _is_time(obj: Any) -> bool:
    slots = getattr(type(obj), "__slots__", None)
    return slots is not None and list(slots) == ["sec", "nanosec"]


def _flatten(prefix: str, obj: Any, row: dict[str, Any]) -> None:
    if _is_time(obj):
        row[prefix] = int(obj.sec) * 1_000_000_000 + int(obj.nanosec)
        return
    slots = getattr(type(obj), "__slots__", None)
    if slots is not None and not isinstance(obj, str | bytes):
        for name in slots:
            _flatten(f"{prefix}.{name}" if prefix else name, getattr(obj, name), row)
        return
    if isinstance(obj, bytes | bytearray):
        row[prefix] = list(obj)
    elif isinstance(obj, list | tuple | array.array):
        if obj and getattr(type(obj[0]), "__slots__", None) is not None:
            for i, e in enumerate(obj):
                _flatten(f"{prefix}[{i}]", e, row)
        else:
            row[prefix] = list(obj)
    else:
        row[prefix] = obj


def read_arrays(directory: str | os.PathLike[str], topic: str) -> dict[str, Any]:
    """One topic of a bag as numpy arrays, one row per message.

    Keys: ``log_time_ns`` (int64) and every field by dotted path (``header.stamp`` as int64 ns,
    ``pose.position.x``, ``position``...). Numeric arrays become 2-D (NaN-padded if their length
    varies), strings object arrays; elements of message arrays are flattened as
    ``points[0].positions``. For JointState this gives ``name`` (N, J) and ``position``/``velocity``/
    ``effort`` (N, J) float arrays.
    """

    return arrays_from_messages(read_bag(directory, [topic]).get(topic, []))


def read_all_arrays(directory: str | os.PathLike[str], topics: Iterable[str]) -> dict[str, dict[str, Any]]:
    """:func:`read_arrays` for several topics in one pass over the file."""
    msgs = read_bag(directory, list(topics))
    return {t: arrays_from_messages(m) for t, m in msgs.items()}


def arrays_from_messages(msgs: list[tuple[int, Any]]) -> dict[str, Any]:
    """The arrays of :func:`read_arrays` from already decoded (log_time_ns, message) pairs."""
    import numpy as np

    rows: list[dict[str, Any]] = []
    keys: dict[str, None] = {}
    for _t, m in msgs:
        row: dict[str, Any] = {}
        _flatten("", m, row)
        rows.append(row)
        for k in row:
            keys.setdefault(k, None)
    result: dict[str, Any] = {"log_time_ns": np.array([t for t, _ in msgs], dtype=np.int64)}
    missing = object()
    for k in keys:
        vals = [r.get(k, missing) for r in rows]
        present = [v for v in vals if v is not missing]
        if present and isinstance(present[0], list):
            width = max(len(v) for v in present)
            is_str = any(isinstance(x, str) for v in present for x in v)
            if is_str:
                arr = np.full((len(vals), width), "", dtype=object)
            else:
                arr = np.full((len(vals), width), np.nan, dtype=np.float64)
            for i, v in enumerate(vals):
                if v is not missing and v:
                    arr[i, : len(v)] = v
            result[k] = arr
        elif present and isinstance(present[0], str):
            result[k] = np.array(["" if v is missing else v for v in vals], dtype=object)
        elif len(present) == len(vals) and all(isinstance(v, int | bool) and not isinstance(v, float) for v in present):
            result[k] = np.array(vals, dtype=np.int64)
        else:
            result[k] = np.array([np.nan if v is missing else float(v) for v in vals], dtype=np.float64)
    return result
