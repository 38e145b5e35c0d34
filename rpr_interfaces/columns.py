"""A bag's topics as numpy columns in one pass: what ``read_all_arrays`` gives, without a message object.

Why hand-written: the report reads five to nine topics of 10,000 messages each. mcap's reader costs about
12 µs a message before any decoding, and mcap_ros2's decoder plus the flattening about 60 µs more
(bench section 6 measures it against rosbags). Here the file is scanned once with ``struct`` (about 0.5 µs
a record), and a topic whose messages all have one CDR layout (the same strings, the same sequence
lengths: every hot topic the project writes) is cut into columns by numpy from the stacked bytes. The
layout is read from the schema stored in the bag, so a bag of another writer with the same types reads
the same way. A topic with more than one layout or schema, or a type this reader does not cut (wstring,
char, byte scalars), is decoded message by message with mcap_ros2, from the payloads already read, and
gives the arrays :func:`arrays_from_messages` makes of :func:`rpr_interfaces.bag.read_bag`'s messages
(test_bag_columns checks the two agree key by key, bit for bit).

The bag's metadata (:func:`bag_info`, :func:`message_counts`), its files (:func:`mcap_files`) and the
generic flattening (:func:`arrays_from_messages`) live here too; rpr_interfaces.bag re-exports them.
"""

from __future__ import annotations

import array
import os
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

MAGIC = b"\x89MCAP0\r\n"
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_DATA_END, OP_FOOTER = 0x03, 0x04, 0x05, 0x06, 0x0F, 0x02
_record_head = struct.Struct("<BQ").unpack_from        # opcode, content length
_message_head = struct.Struct("<HIQQ").unpack_from     # channel id, sequence, log time, publish time
_u16 = struct.Struct("<H").unpack_from
_u32 = struct.Struct("<I").unpack_from
_chunk_head = struct.Struct("<QQQI").unpack_from        # start, end, uncompressed size, crc
_u64 = struct.Struct("<Q").unpack_from

#: fixed-size primitives: numpy dtype, size (CDR aligns each to its size)
NUMERIC = {"bool": ("u1", 1), "uint8": ("u1", 1), "int8": ("i1", 1), "int16": ("<i2", 2), "uint16": ("<u2", 2),
           "int32": ("<i4", 4), "uint32": ("<u4", 4), "int64": ("<i8", 8), "uint64": ("<u8", 8),
           "float32": ("<f4", 4), "float64": ("<f8", 8)}
TIME_TYPES = ("builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration")  # flattened to int ns, as _flatten does


class Unsupported(Exception):
    """This topic's messages do not share one layout this reader can cut; read it the generic way."""


@dataclass
class _Topic:
    """The raw messages of one topic: log times and payloads (views into the file or its chunks)."""

    schema_name: str = ""
    schema_text: str = ""
    schema_encoding: str = ""
    encoding: str = ""  # the channel's message encoding
    log_times: list[int] = field(default_factory=list)
    payloads: list[memoryview] = field(default_factory=list)  # views into the file or chunk: no copies
    # channels of other schemas on the same topic (another file, another writer): their payloads' index
    # -> (schema name, schema encoding, text, message encoding)
    others: dict[int, tuple[str, str, str, str]] = field(default_factory=dict)


def _string(buf: Any, o: int) -> tuple[str, int]:
    (n,) = _u32(buf, o)
    return bytes(buf[o + 4:o + 4 + n]).decode("utf-8"), o + 4 + n


def _decompress(compression: str, data: Any, size: int) -> bytes:
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(bytes(data))
    raise ValueError(f"MCAP chunk compression {compression!r} is not one of zstd, lz4")


class _Scan:
    """One pass over the records of MCAP files (chunked or not), keeping the wanted topics' payloads."""

    def __init__(self, wanted: set[str] | None):
        self.wanted = wanted
        self.schemas: dict[int, tuple[str, str, str]] = {}   # id -> name, encoding, text
        self.channels: dict[int, tuple[_Topic, tuple[str, str, str, str] | None] | None] = {}  # id -> topic
        self.topics: dict[str, _Topic] = {}

    def file(self, path: Path) -> None:
        data = path.read_bytes()
        if not data.startswith(MAGIC):
            raise ValueError(f"{path} is not an MCAP file (no MCAP magic)")
        self.schemas.clear()
        self.channels.clear()
        self.records(memoryview(data), len(MAGIC), len(data), top=True)

    def records(self, buf: memoryview, o: int, end: int, top: bool) -> None:
        channels, msg_head, rec_head = self.channels, _message_head, _record_head
        while o + 9 <= end:
            op, n = rec_head(buf, o)
            body = o + 9
            o = body + n
            if o > end:
                raise ValueError(f"MCAP: a record runs past the end of its {'file' if top else 'chunk'} "
                                 "(a recording that was killed? rpr-bag-recover rebuilds it)")
            if op == OP_MESSAGE:
                ch, _seq, log_time, _pub = msg_head(buf, body)
                entry = channels.get(ch)
                if entry is None:
                    if ch not in channels:
                        raise ValueError(f"MCAP: a message on channel {ch} before its channel record")
                    continue
                topic, other = entry
                if other is not None:
                    topic.others[len(topic.payloads)] = other
                topic.log_times.append(log_time)
                topic.payloads.append(buf[body + 22:o])
            elif op == OP_CHUNK and top:
                _s, _e, usize, _crc = _chunk_head(buf, body)
                compression, p = _string(buf, body + 28)
                (rlen,) = _u64(buf, p)
                records = buf[p + 8:p + 8 + rlen]
                chunk = records if compression == "" else memoryview(_decompress(compression, records, usize))
                self.records(chunk, 0, len(chunk), top=False)
            elif op == OP_CHANNEL:
                self.channel(buf, body)
            elif op == OP_SCHEMA:
                (sid,) = _u16(buf, body)
                name, p = _string(buf, body + 2)
                encoding, p = _string(buf, p)
                (tlen,) = _u32(buf, p)
                self.schemas[sid] = (name, encoding, bytes(buf[p + 4:p + 4 + tlen]).decode("utf-8"))
            elif op in (OP_DATA_END, OP_FOOTER) and top:
                return

    def channel(self, buf: memoryview, body: int) -> None:
        cid, sid = struct.unpack_from("<HH", buf, body)
        if cid in self.channels:
            return
        topic_name, p = _string(buf, body + 4)
        encoding, p = _string(buf, p)
        if self.wanted is not None and topic_name not in self.wanted:
            self.channels[cid] = None
            return
        name, schema_encoding, text = self.schemas.get(sid, ("", "", ""))
        t = self.topics.get(topic_name)
        if t is None:
            t = self.topics[topic_name] = _Topic(name, text, schema_encoding, encoding)
        own = (t.schema_name, t.schema_encoding, t.schema_text, t.encoding)
        theirs = (name, schema_encoding, text, encoding)
        self.channels[cid] = (t, None if theirs == own else theirs)


# --- the layout of one message, from the schema text stored in the bag ----------------------------

def schema_fields(name: str, text: str) -> dict[str, list[Any]]:
    """Type -> fields, for a ros2msg schema (the type's text, then ``MSG: pkg/Type`` sections)."""
    from rpr_interfaces.wire import _parse_fields, normalize_type

    sections: dict[str, str] = {}
    current, lines = normalize_type(name), []
    for line in text.splitlines():
        if line.startswith("====="):
            continue
        if line.startswith("MSG: "):
            sections[current] = "\n".join(lines)
            current, lines = normalize_type(line[5:].strip()), []
        else:
            lines.append(line)
    sections[current] = "\n".join(lines)
    return {t: _parse_fields(body, t.split("/")[0]) for t, body in sections.items()}


@dataclass
class Layout:
    """Where each field of one message lies: the columns to cut, and the bytes every message must share."""

    columns: list[tuple[str, str, int, Any, int]]   # (kind, key, offset, dtype or value, count)
    fixed: list[tuple[int, int]]                    # (offset, length): lengths, counts and strings
    end: int


def message_layout(fields: dict[str, list[Any]], type_name: str, data: bytes) -> Layout:
    """The layout of ``data`` (one message of ``type_name``, plain little-endian CDR)."""
    if len(data) < 4 or data[0] != 0 or data[1] != 1:
        raise Unsupported("not little-endian plain CDR")
    cols: list[tuple[str, str, int, Any, int]] = []
    fixed: list[tuple[int, int]] = [(0, 4)]

    def align(o: int, size: int) -> int:
        return o + (-(o - 4) & (size - 1))

    def count_at(o: int) -> tuple[int, int]:
        o = align(o, 4)
        if o + 4 > len(data):
            raise Unsupported("truncated")
        fixed.append((o, 4))
        return _u32(data, o)[0], o + 4

    def string_at(o: int) -> tuple[str, int]:
        n, o = count_at(o)
        if n < 1 or o + n > len(data):
            raise Unsupported("bad string length")
        fixed.append((o, n))
        return data[o:o + n - 1].decode("utf-8"), o + n

    def walk(type_name: str, prefix: str, o: int) -> int:
        if type_name not in fields:
            raise Unsupported(f"no definition of {type_name}")
        for f in fields[type_name]:
            key = f"{prefix}.{f.name}" if prefix else f.name
            if f.type in TIME_TYPES and not f.is_array:
                o = align(o, 4)
                cols.append(("time", key, o, None, 1))
                o += 8
            elif f.primitive:
                if f.type == "string":
                    if not f.is_array:
                        s, o = string_at(o)
                        cols.append(("str", key, 0, s, 1))
                        continue
                    n, o = (f.array_size, o) if f.array_size is not None else count_at(o)
                    values = []
                    for _ in range(n):
                        s, o = string_at(o)
                        values.append(s)
                    cols.append(("strs", key, 0, values, n))
                elif f.type in NUMERIC:
                    dtype, size = NUMERIC[f.type]
                    if not f.is_array:
                        o = align(o, size)
                        cols.append(("int" if f.type not in ("float32", "float64") else "float", key, o, dtype, 1))
                        o += size
                        continue
                    n, o = (f.array_size, o) if f.array_size is not None else count_at(o)
                    if n:
                        o = align(o, size)
                    cols.append(("nums", key, o, dtype, n))
                    o += size * n
                else:
                    raise Unsupported(f"field type {f.type}")
                if o > len(data):
                    raise Unsupported("truncated")
            else:
                if not f.is_array:
                    o = walk(f.type, key, o)
                    continue
                n, o = (f.array_size, o) if f.array_size is not None else count_at(o)
                if n == 0:
                    cols.append(("nums", key, 0, "<f8", 0))  # _flatten keeps an empty list: a (N, 0) column
                for i in range(n):
                    o = walk(f.type, f"{key}[{i}]", o)
        if o > len(data):
            raise Unsupported("truncated")
        return o

    from rpr_interfaces.wire import normalize_type

    end = walk(normalize_type(type_name), "", 4)
    return Layout(cols, fixed, end)


def cut_columns(rows: np.ndarray, layout: Layout) -> dict[str, Any]:
    """The columns of equal-length messages stacked as (N, size) bytes, or Unsupported if one differs
    from the first in any length, count or string."""
    first = rows[0]
    for o, n in layout.fixed:
        block = rows[:, o:o + n]
        if not (block == first[o:o + n]).all():
            raise Unsupported("messages of more than one layout")
    N = rows.shape[0]
    out: dict[str, Any] = {}
    for kind, key, o, what, n in layout.columns:
        if kind == "time":
            b = np.ascontiguousarray(rows[:, o:o + 8])
            sec = b[:, :4].copy().view("<i4")[:, 0].astype(np.int64)
            nsec = b[:, 4:].copy().view("<u4")[:, 0].astype(np.int64)
            out[key] = sec * 1_000_000_000 + nsec
        elif kind == "str":
            out[key] = np.array([what] * N, dtype=object)
        elif kind == "strs":
            arr = np.empty((N, n), dtype=object)
            arr[:] = what
            out[key] = arr
        else:
            size = np.dtype(what).itemsize
            v = np.ascontiguousarray(rows[:, o:o + size * n]).view(what).reshape(N, n)
            if kind == "nums":
                out[key] = v.astype(np.float64)
            elif kind == "int":
                out[key] = v[:, 0].astype(np.int64)
            else:
                out[key] = v[:, 0].astype(np.float64)
    return out


def _topic_columns(t: _Topic) -> dict[str, Any]:
    if t.others or t.encoding != "cdr" or t.schema_encoding != "ros2msg" or not t.schema_text:
        raise Unsupported("not one CDR schema")
    payloads = t.payloads
    sizes = set(map(len, payloads))
    if len(sizes) != 1:
        raise Unsupported("messages of more than one size")
    log_times = np.asarray(t.log_times, dtype=np.int64)
    if (np.diff(log_times) < 0).any():  # in log-time order, as read_bag's stable sort
        order = np.argsort(log_times, kind="stable")
        log_times, payloads = log_times[order], [payloads[i] for i in order.tolist()]
    rows = np.frombuffer(b"".join(payloads), dtype=np.uint8).reshape(len(payloads), sizes.pop())
    layout = message_layout(schema_fields(t.schema_name, t.schema_text), t.schema_name,
                            bytes(rows[0]))
    return {"log_time_ns": log_times, **cut_columns(rows, layout)}


def _decoded(t: _Topic) -> list[tuple[int, Any]]:
    """(log time, message) in log-time order (stable: file order within one time), by mcap_ros2's
    decoder from each channel's schema, as read_bag does; undecodable payloads are left out."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    decoders: dict[tuple[str, str, str, str], Any] = {}
    own = (t.schema_name, t.schema_encoding, t.schema_text, t.encoding)
    out = []
    for i, (log_time, payload) in enumerate(zip(t.log_times, t.payloads, strict=True)):
        key = t.others.get(i, own)
        decode = decoders.get(key)
        if decode is None:
            name, schema_encoding, text, encoding = key
            schema = Schema(id=0, name=name, encoding=schema_encoding, data=text.encode())
            decode = decoders[key] = factory.decoder_for(encoding, schema)
        try:
            out.append((log_time, decode(bytes(payload))))
        except Exception:  # as read_bag: mcap_ros2 raises what its reader meets
            continue
    out.sort(key=lambda m: m[0])
    return out


def read_columns(directory: str | os.PathLike[str], topics: Iterable[str]) -> dict[str, dict[str, Any]]:
    """topic -> the arrays of :func:`rpr_interfaces.bag.read_arrays` (``log_time_ns`` and every field by
    dotted path), for each requested topic; a topic without messages maps to ``{"log_time_ns": []}`` as
    there. :func:`read_columns_with_paths` also says which topics were cut and which were decoded."""
    return read_columns_with_paths(directory, topics)[0]


def read_columns_with_paths(directory: str | os.PathLike[str],
                            topics: Iterable[str]) -> tuple[dict[str, dict[str, Any]], dict[str, str]]:
    """:func:`read_columns`, and per topic the path it took: "columns", or "generic: <why>"."""
    wanted = list(dict.fromkeys(topics))
    scan = _Scan(set(wanted))
    for f in mcap_files(directory):
        scan.file(f)
    out: dict[str, dict[str, Any]] = {}
    paths: dict[str, str] = {}
    for t in wanted:
        topic = scan.topics.get(t)
        if topic is None or not topic.log_times:
            out[t], paths[t] = arrays_from_messages([]), "columns"
            continue
        try:
            out[t], paths[t] = _topic_columns(topic), "columns"
        except Unsupported as exc:  # decode the payloads already read, as read_bag would
            out[t], paths[t] = arrays_from_messages(_decoded(topic)), f"generic: {exc}"
    return out, paths


# --- metadata, files and the generic arrays (rpr_interfaces.bag re-exports these) ---------------------

_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml: 20x faster on a 16-topic metadata.yaml


def bag_info(directory: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` of a bag directory's metadata.yaml."""
    text = (Path(directory) / "metadata.yaml").read_text(encoding="utf-8")
    return yaml.load(text, Loader=_YAML_LOADER)["rosbag2_bagfile_information"]


def message_counts(directory: str | os.PathLike[str]) -> dict[str, int]:
    """Topic -> message count, from metadata.yaml."""
    return {t["topic_metadata"]["name"]: t["message_count"] for t in bag_info(directory)["topics_with_message_count"]}


def mcap_files(directory: str | os.PathLike[str]) -> list[Path]:
    """The .mcap files of a bag directory (as metadata.yaml lists them), or the file itself."""
    path = Path(directory)
    if path.is_file():
        return [path]
    meta = path / "metadata.yaml"
    if meta.is_file():
        info = bag_info(path)
        files = [path / Path(p).name for p in info.get("relative_file_paths", [])]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise FileNotFoundError(f"bag {path}: files listed in metadata.yaml are missing: {missing}")
        return files
    files = sorted(path.glob("*.mcap"))
    if not files:
        raise FileNotFoundError(f"{path} is not a bag: no metadata.yaml and no .mcap file")
    return files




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
