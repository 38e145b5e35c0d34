"""Writing and reading rosbag2 bags (MCAP storage) without rclpy.

A bag is a directory holding ``metadata.yaml`` (rosbag2 metadata version 9) and ``<dirname>_0.mcap``
(MCAP profile ``ros2``, schemas in ``ros2msg`` encoding with all their dependencies, messages in
``cdr``). ``rosbags``, ``ros2 bag``, Foxglove and PlotJuggler read it. This module must not import
rclpy: the in-process simulator uses it directly.

Writing::

    from rpr_interfaces import wire as W

    with BagWriter("runs/demo/bag") as bag:
        bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        bag.write("/joint_states", cdr_bytes, log_time_ns)            # already serialised (recorder)
        bag.write_message("/joint_states", {                            # plain Python (simulator)
            "header": W.header(t_ns, "base_link"),
            "name": ["j1", "j2", "j3"], "position": [0.0, 0.1, 0.2],
        }, t_ns)

Messages are encoded and decoded by the codec, :mod:`rpr_interfaces.wire` (its module doc gives the
representation :meth:`BagWriter.write_message` takes); this module is the container: topics, schemas
(:func:`rpr_interfaces.wire.message_definition`), the MCAP records, ``metadata.yaml`` and reading.

A SIGKILLed writer leaves an .mcap without summary and no metadata.yaml; every chunk completed
before (chunks are written when full and by :meth:`BagWriter.flush`) is recovered by
``rpr-bag-recover`` (:mod:`rpr_sim.tools.bag_recover`).
"""

from __future__ import annotations

import array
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

from rpr_interfaces.columns import (  # noqa: F401 (public here, as before they moved)
    arrays_from_messages,
    bag_info,
    mcap_files,
    message_counts,
    read_columns,
)
from rpr_interfaces.topics import qos_profile_yaml
from rpr_interfaces.wire import encoder, message_definition, normalize_type, type_description_hash

__all__ = [
    "DEFAULT_QOS_PROFILE_YAML",
    "BagWriter",
    "read_all_arrays",
    "read_arrays",
    "read_bag",
]

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9

# --------------------------------------------------------------------------------------------------
# QoS
# --------------------------------------------------------------------------------------------------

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
    if sys.byteorder == "little":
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
            enc = t.encoder = encoder(t.type)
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


def read_bag(
    directory: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> dict[str, list[tuple[int, Any]]]:
    """All messages of a bag: topic -> [(log_time_ns, decoded message)] in log-time order.

    Messages are decoded by mcap_ros2 from the schemas stored in the bag (attribute access by
    field name; ``uint8[]`` fields come back as ``bytes``). ``topics`` limits the topics read;
    requested topics without messages map to empty lists. A message that is no message of its
    channel's type (a process outside the graph published garbage, and the recorder kept it, as
    rosbag2 does) is left out.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    wanted = None if topics is None else list(topics)
    out: dict[str, list[tuple[int, Any]]] = {t: [] for t in wanted} if wanted is not None else {}
    factory = DecoderFactory()
    for file in mcap_files(directory):
        decoders: dict[int, Any] = {}  # channel id -> decoder, in this file
        with open(file, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is not None and wanted is None:
                for ch in summary.channels.values():
                    out.setdefault(ch.topic, [])
            for schema, channel, message in reader.iter_messages(topics=wanted):
                decode = decoders.get(channel.id)
                if decode is None:
                    decode = decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
                try:
                    decoded = decode(message.data)
                except Exception:  # mcap_ros2 raises what its reader meets: struct, Unicode, Index errors
                    continue
                out.setdefault(channel.topic, []).append((message.log_time, decoded))
    for msgs in out.values():
        msgs.sort(key=lambda m: m[0])
    return out


def read_arrays(directory: str | os.PathLike[str], topic: str) -> dict[str, Any]:
    """One topic of a bag as numpy arrays, one row per message.

    Keys: ``log_time_ns`` (int64) and every field by dotted path (``header.stamp`` as int64 ns,
    ``pose.position.x``, ``position``...). Numeric arrays become 2-D (NaN-padded if their length
    varies), strings object arrays; elements of message arrays are flattened as
    ``points[0].positions``. For JointState this gives ``name`` (N, J) and ``position``/``velocity``/
    ``effort`` (N, J) float arrays. The arrays of :func:`arrays_from_messages` over :func:`read_bag`'s
    messages, cut straight from the bytes where a topic has one layout (:mod:`rpr_interfaces.columns`).
    """
    return read_all_arrays(directory, [topic])[topic]


def read_all_arrays(directory: str | os.PathLike[str], topics: Iterable[str]) -> dict[str, dict[str, Any]]:
    """:func:`read_arrays` for several topics in one pass over the file."""
    return read_columns(directory, topics)
