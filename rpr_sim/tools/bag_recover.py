"""rpr-bag-recover: rebuild a valid bag from the .mcap of a recorder that died without closing it.

A SIGKILLed recorder leaves an .mcap without summary or footer, possibly ending in the middle of a
record, and no ``metadata.yaml``. This tool scans the file record by record from the start, keeps
every complete record (schemas, channels, messages of every chunk whose data and CRC are intact),
stops at the first truncated or damaged record, and writes a new bag directory (.mcap with summary
+ ``metadata.yaml``) with :class:`rpr_interfaces.bag.BagWriter`. Schema texts, QoS profiles and type hashes
are taken from the input file, so message types need not be installed.

Usage: ``rpr-bag-recover <bag_dir | file.mcap> [--out <new_dir>] [--compression none|zstd|lz4]``
"""

from __future__ import annotations

import argparse
import io
import os
import struct
import sys
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x02, 0x03, 0x04, 0x05, 0x06
_OP_DATA_END = 0x0F
_MAX_RECORD = 1 << 32  # a longer record is garbage, not data


class RecoverError(Exception):
    """A one-line reason why a bag cannot be recovered."""


@dataclass
class FileReport:
    path: Path
    size: int
    complete: bool = False  # footer reached
    stopped_at: int | None = None  # byte offset of the first unusable record
    reason: str = ""
    chunks: int = 0


@dataclass
class RecoveryReport:
    out_dir: Path
    counts: dict[str, int] = field(default_factory=dict)
    skipped: int = 0
    files: list[FileReport] = field(default_factory=list)

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def _input_files(src: Path) -> list[Path]:
    if src.is_file():
        return [src]
    if not src.is_dir():
        raise RecoverError(f"{src} does not exist")
    files = sorted(src.glob("*.mcap"), key=_split_index)
    if not files:
        raise RecoverError(f"{src} contains no .mcap file")
    return files


def _split_index(p: Path) -> tuple[int, str]:
    """rosbag2 split files are <name>_<n>.mcap: order by n."""
    stem = p.stem
    head, _, tail = stem.rpartition("_")
    return (int(tail), head) if head and tail.isdigit() else (0, stem)


class _DamagedRecordError(Exception):
    """A record that is complete but cannot be parsed or fails its CRC."""


def _parse(cls: Any, body: bytes) -> Any:
    from mcap.data_stream import ReadDataStream
    from mcap.exceptions import McapError

    try:
        return cls.read(ReadDataStream(io.BytesIO(body)))
    except (McapError, ValueError, struct.error, UnicodeDecodeError) as exc:
        raise _DamagedRecordError(f"bad {cls.__name__} record: {exc or type(exc).__name__}") from None


def _chunk_records(body: bytes) -> list[tuple[int, bytes]]:
    """Decompress a chunk record body, check its CRC and split it into (opcode, body) records."""
    from mcap.records import Chunk

    chunk = _parse(Chunk, body)
    try:
        if chunk.compression == "zstd":
            import zstandard

            data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            import lz4.frame

            data = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "":
            data = chunk.data
        else:
            raise _DamagedRecordError(f"unsupported chunk compression {chunk.compression!r}")
    except _DamagedRecordError:
        raise
    except Exception as exc:  # zstandard.ZstdError, lz4's RuntimeError
        raise _DamagedRecordError(f"chunk does not decompress: {exc}") from None
    if len(data) != chunk.uncompressed_size:
        raise _DamagedRecordError("chunk size does not match its header")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise _DamagedRecordError("chunk CRC mismatch")
    records = []
    pos = 0
    while pos < len(data):
        if pos + 9 > len(data):
            raise _DamagedRecordError("chunk ends inside a record header")
        op, length = struct.unpack_from("<BQ", data, pos)
        pos += 9
        if pos + length > len(data):
            raise _DamagedRecordError("chunk ends inside a record")
        records.append((op, data[pos : pos + length]))
        pos += length
    return records


class _Recovery:
    def __init__(self, out_dir: Path, compression: str | None, chunk_size: int) -> None:
        self.out_dir = out_dir
        self.compression = compression
        self.chunk_size = chunk_size
        self.writer: Any = None
        self.counts: dict[str, int] = {}
        self.skipped = 0  # messages of channels that could not be recovered
        # per input file: schema id -> (name, encoding, text); channel id -> output topic name
        self.schemas: dict[int, tuple[str, str, str]] = {}
        self.channels: dict[int, str | None] = {}

    def _bag(self) -> Any:
        if self.writer is None:
            from rpr_interfaces.bag import BagWriter

            self.writer = BagWriter(self.out_dir, chunk_size=self.chunk_size, compression=self.compression)
        return self.writer

    def record(self, op: int, body: bytes) -> None:
        from mcap.records import Channel, Schema

        if op == _OP_SCHEMA:
            s = _parse(Schema, body)
            try:
                self.schemas[s.id] = (s.name, s.encoding, s.data.decode("utf-8"))
            except UnicodeDecodeError:
                raise _DamagedRecordError(f"schema {s.name} is not UTF-8 text") from None
        elif op == _OP_CHANNEL:
            channel = _parse(Channel, body)
            self.channels[channel.id] = self._add_topic(channel)
        elif op == _OP_MESSAGE:
            if len(body) < 22:
                raise _DamagedRecordError("message record too short")
            channel_id, _seq, log_time, publish_time = struct.unpack_from("<HIQQ", body, 0)
            topic = self.channels.get(channel_id)
            if topic is None:  # channel unknown (its record was lost) or not a cdr/ros2msg channel
                self.skipped += 1
                return
            self._bag().write(topic, body[22:], log_time, publish_time)
            self.counts[topic] += 1

    def _add_topic(self, c: Any) -> str | None:
        from rpr_interfaces.bag import DEFAULT_QOS_PROFILE_YAML, _parse_qos

        if c.message_encoding != "cdr" or c.schema_id not in self.schemas:
            return None
        name, encoding, text = self.schemas[c.schema_id]
        if encoding != "ros2msg":
            return None
        bag = self._bag()
        known = bag.topics.get(c.topic)
        if known is not None and known != name:
            return None  # same topic with another type in a later split file: keep the first
        qos = c.metadata.get("offered_qos_profiles") or DEFAULT_QOS_PROFILE_YAML
        try:
            _parse_qos(qos)
        except ValueError:
            qos = DEFAULT_QOS_PROFILE_YAML
        bag.add_topic(
            c.topic,
            name,
            qos,
            message_definition=text,
            type_description_hash=c.metadata.get("topic_type_hash", ""),
        )
        self.counts.setdefault(c.topic, 0)
        return c.topic

    def scan(self, path: Path) -> FileReport:
        self.schemas = {}
        self.channels = {}
        size = path.stat().st_size
        rep = FileReport(path, size)
        with open(path, "rb") as f:
            if f.read(8) != MCAP_MAGIC:
                raise RecoverError(f"{path} is not an MCAP file (bad magic)")
            pos = 8
            while True:
                head = f.read(9)
                if len(head) == 0:
                    rep.stopped_at, rep.reason = pos, "file ends without footer"
                    break
                if len(head) < 9:
                    rep.stopped_at, rep.reason = pos, "truncated record header"
                    break
                op, length = struct.unpack("<BQ", head)
                if op == 0 or length > _MAX_RECORD or pos + 9 + length > size:
                    rep.stopped_at = pos
                    rep.reason = "truncated record" if pos + 9 + length > size else "invalid record"
                    break
                body = f.read(length)
                if len(body) < length:
                    rep.stopped_at, rep.reason = pos, "truncated record"
                    break
                try:
                    if op == _OP_CHUNK:
                        records = _chunk_records(body)  # all or nothing: validated first
                        for rop, rbody in records:
                            self.record(rop, rbody)
                        rep.chunks += 1
                    elif op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
                        self.record(op, body)
                    elif op in (_OP_DATA_END, _OP_FOOTER):
                        rep.complete = True
                        break
                except _DamagedRecordError as exc:
                    rep.stopped_at, rep.reason = pos, f"damaged record ({exc})"
                    break
                pos += 9 + length
        return rep

    def close(self) -> None:
        self._bag().close()


def recover(
    src: str | os.PathLike[str],
    out_dir: str | os.PathLike[str] | None = None,
    *,
    compression: str | None = None,
    chunk_size: int = 1024 * 1024,
) -> RecoveryReport:
    """Recover every complete message of the .mcap file(s) of ``src`` (a bag directory or one
    .mcap file) into the new bag directory ``out_dir`` (default ``<src>_recovered``)."""
    src_path = Path(src)
    files = _input_files(src_path)
    if out_dir is None:
        base = src_path.with_suffix("") if src_path.is_file() else src_path
        out_dir = base.parent / f"{base.name}_recovered"
    out = Path(out_dir)
    if out.resolve() == (src_path if src_path.is_dir() else src_path.parent).resolve():
        raise RecoverError("the output directory must differ from the input bag")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise RecoverError(f"output {out} already exists and is not empty")
    rec = _Recovery(out, compression, chunk_size)
    report = RecoveryReport(out)
    try:
        for path in files:
            report.files.append(rec.scan(path))
    finally:
        if rec.writer is not None or report.files:
            rec.close()
    report.counts = dict(rec.counts)
    report.skipped = rec.skipped
    return report


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def main(argv: Sequence[str] | None = None) -> int:
    parser = _ArgumentParser(
        prog="rpr-bag-recover",
        description=(
            "Rebuild a valid rosbag2 bag (MCAP with summary + metadata.yaml) from the .mcap of a "
            "recorder that was killed before it closed the bag. Every complete chunk is kept; the "
            "truncated tail is dropped."
        ),
    )
    parser.add_argument("bag", help="bag directory (or a single .mcap file) to recover")
    parser.add_argument("--out", help="new bag directory to write (default: <bag>_recovered)")
    parser.add_argument(
        "--compression",
        choices=["none", "zstd", "lz4"],
        default="none",
        help="chunk compression of the recovered bag (default: none)",
    )
    args = parser.parse_args(argv)
    try:
        report = recover(args.bag, args.out, compression=None if args.compression == "none" else args.compression)
    except (RecoverError, OSError, ValueError) as exc:
        print(f"rpr-bag-recover: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # no traceback for the user; the message names the problem
        print(f"rpr-bag-recover: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    for fr in report.files:
        state = "complete" if fr.complete else f"{fr.reason} at byte {fr.stopped_at} of {fr.size}"
        print(f"{fr.path}: {fr.chunks} chunks read, {state}")
    width = max([len(t) for t in report.counts] + [5])
    for topic in sorted(report.counts):
        print(f"  {topic:<{width}}  {report.counts[topic]:>9d} messages")
    print(f"recovered {report.total} messages on {len(report.counts)} topics into {report.out_dir}")
    if report.skipped:
        print(
            f"rpr-bag-recover: warning: {report.skipped} messages of unknown channels dropped",
            file=sys.stderr,
        )
    if not report.counts:
        print("rpr-bag-recover: warning: no topic could be recovered", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
