"""Section 6: rpr_interfaces.bag's hand-written MCAP writer and the codec's CDR encoders against mcap's own writers.

rpr_interfaces.bag writes bags with a lean MCAP writer of its own (``_McapWriter``, behind ``BagWriter``), and
the codec (rpr_interfaces.wire) has hand-written CDR encoders for the hot types; its comment says mcap's
``Writer`` costs ~5.6 us a message and its own ~1 us. This measures it on the messages of a real run:
``core_loop`` runs the bench scenario into a bag (every topic, ~100k messages for the 10 s scenario), the bag
is read back once with ``mcap.reader`` (payload bytes, times, sequence numbers, schemas, channel metadata) and
decoded once into plain dicts (mcap_ros2's decoder). Then each contender writes the same messages to
a file of its own, open to close (fsync included: ``BagWriter.close`` does one):

* ``project_cdr``  ``BagWriter.write`` of the CDR bytes (what the recorder node does): container only
* ``mcap_cdr``     ``mcap.writer.Writer.add_message`` of the same bytes: container only
* ``project_dict`` ``BagWriter.write_message`` of the dicts: its encoders + its container
* ``mcap_ros2``    ``mcap_ros2.writer.Writer.write_message`` of the same dicts: the dynamic encoder +
  mcap's container

All write the same schemas (the source bag's ros2msg texts), the same channel metadata (QoS, type
hash), the same rosbag2 metadata record, 1 MiB chunks, no compression. The repetitions are
interleaved, the order reversed every other one (ABBA...), and each ratio is the median of the
per-repetition ratios: this machine's speed drifts, a repetition shares its moment. The files of the
first repetition are read back with ``mcap.reader`` and compared record by record with the source.
"""

from __future__ import annotations

import gc
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rpr_interfaces.shim import mcap_dynamic, mcap_ros2_register_channel

CONTENDERS = ("project_steps", "project_cdr", "mcap_cdr", "project_dict", "mcap_ros2")
CHUNK_SIZE = 1024 * 1024  # BagWriter's and mcap's default


@dataclass
class Source:
    """The messages of one bag, in file order, and what the writers need to reproduce it."""

    topics: list[tuple[str, str, str, dict[str, str]]]  # (topic, type, schema text, channel metadata)
    records: list[tuple[str, int, int, int, bytes]]  # (topic, log time, publish time, sequence, CDR bytes)
    dicts: list[Any]  # the records' messages as plain nested dicts
    metadata: dict[str, dict[str, str]]  # MCAP metadata records (rosbag2's serialized_metadata)
    mcap_bytes: int
    blocks: list[tuple[Any, list, dict]] | None = None  # write_steps' arguments (step_blocks)


def _plain(obj: Any) -> Any:
    """mcap_ros2's decoded message objects (slots) -> nested dicts and lists, the values unchanged."""
    slots = getattr(type(obj), "__slots__", None)
    if slots is not None and not isinstance(obj, (str, bytes)):
        return {k: _plain(getattr(obj, k)) for k in slots}
    if isinstance(obj, list):
        return [_plain(x) for x in obj]
    return obj


def read_records(mcap_file: Path) -> list[tuple[str, int, int, int, bytes]]:
    from mcap.reader import make_reader

    with open(mcap_file, "rb") as f:
        return [(ch.topic, m.log_time, m.publish_time, m.sequence, bytes(m.data))
                for _, ch, m in make_reader(f).iter_messages(log_time_order=False)]


def load_source(mcap_file: Path) -> Source:
    from mcap.reader import make_reader

    from rpr_interfaces.wire import decode

    topics, records, dicts = [], [], []
    with open(mcap_file, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for ch in sorted(summary.channels.values(), key=lambda c: c.id):
            sch = summary.schemas[ch.schema_id]
            topics.append((ch.topic, sch.name, sch.data.decode(), dict(ch.metadata)))
        for _, ch, m in reader.iter_messages(log_time_order=False):
            records.append((ch.topic, m.log_time, m.publish_time, m.sequence, bytes(m.data)))
        metadata = {r.name: dict(r.metadata) for r in reader.iter_metadata()}
    types = {t: ty for t, ty, _, _ in topics}
    for topic, _, _, _, data in records:
        dicts.append(_plain(decode(types[topic], data)))
    return Source(topics, records, dicts, metadata, mcap_file.stat().st_size)


def _close(f) -> None:
    f.flush()
    os.fsync(f.fileno())
    f.close()


def write_project(src: Source, path: Path, dicts: bool) -> Path:
    from rpr_interfaces.bag import BagWriter

    bag = BagWriter(path)
    for topic, type_name, text, meta in src.topics:
        bag.add_topic(topic, type_name, meta.get("offered_qos_profiles", ""), message_definition=text,
                      type_description_hash=meta.get("topic_type_hash", ""))
    if dicts:
        wm = bag.write_message
        for (topic, log, pub, _, _), msg in zip(src.records, src.dicts, strict=True):
            wm(topic, msg, log, pub)
    else:
        w = bag.write
        for topic, log, pub, _, data in src.records:
            w(topic, data, log, pub)
    bag.close()  # the rosbag2 metadata record, summary, footer, fsync, metadata.yaml
    return bag.mcap_path


def write_mcap_cdr(src: Source, path: Path) -> Path:
    from mcap.writer import CompressionType, Writer

    path.mkdir(parents=True)
    out = path / f"{path.name}_0.mcap"
    f = open(out, "xb")
    w = Writer(f, chunk_size=CHUNK_SIZE, compression=CompressionType.NONE)
    w.start(profile="ros2", library="bench mcap.writer")
    schemas: dict[tuple[str, str], int] = {}
    channels = {}
    for topic, type_name, text, meta in src.topics:
        sid = schemas.get((type_name, text))
        if sid is None:
            sid = schemas[(type_name, text)] = w.register_schema(type_name, "ros2msg", text.encode())
        channels[topic] = w.register_channel(topic, "cdr", sid, meta)
    add = w.add_message
    for topic, log, pub, seq, data in src.records:
        add(channels[topic], log, data, pub, seq)
    for name, meta in src.metadata.items():
        w.add_metadata(name, meta)
    w.finish()
    _close(f)
    return out


def write_mcap_ros2(src: Source, path: Path) -> Path:
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    path.mkdir(parents=True)
    out = path / f"{path.name}_0.mcap"
    f = open(out, "xb")
    w = Writer(f, chunk_size=CHUNK_SIZE, compression=CompressionType.NONE)
    schemas = {}
    by_topic = {}
    for topic, type_name, text, meta in src.topics:
        sch = schemas.get((type_name, text))
        if sch is None:
            sch = schemas[(type_name, text)] = w.register_msgdef(type_name, text)
        by_topic[topic] = sch
        # mcap_ros2 registers a channel without metadata on a topic's first message; registered here
        # first, with the QoS and type hash, the file has the same channels as the others
        mcap_ros2_register_channel(w, topic, sch.id, meta)
    wm = w.write_message
    for (topic, log, pub, seq, _), msg in zip(src.records, src.dicts, strict=True):
        wm(topic, by_topic[topic], msg, log, pub, seq)
    for name, meta in src.metadata.items():
        w.add_metadata(name, meta)
    w.finish()
    _close(f)
    return out


def step_blocks(src: Source, block_steps: int) -> tuple[list[str], list[tuple[Any, list, dict]]] | None:
    """The records as core_loop's StepRecorder hands them to ``BagWriter.write_steps``: consecutive
    records of one log time are a step; the topics once in every step, at one size, in one order, are
    the step's (B, size) uint8 arrays, the others extras at their place. None if the bag has no such
    layout."""
    import numpy as np

    groups: list[list[int]] = []
    last = None
    for i, rec in enumerate(src.records):
        if rec[1] != last:
            groups.append([])
            last = rec[1]
        groups[-1].append(i)
    shapes: dict[str, set[tuple[int, int]]] = {t: set() for t, _, _, _ in src.topics}  # {(count in a step, size)}
    for g in groups:
        sizes: dict[str, list[int]] = {}
        for i in g:
            sizes.setdefault(src.records[i][0], []).append(len(src.records[i][4]))
        for t, s in shapes.items():
            got = sizes.get(t, [])
            s.add((len(got), got[0] if len(got) == 1 else -1))
    regular = {t for t, s in shapes.items() if len(s) == 1 and next(iter(s))[0] == 1}
    order = None
    blocks = []
    for b0 in range(0, len(groups), block_steps):
        block = groups[b0:b0 + block_steps]
        rows: dict[str, list[bytes]] = {}
        extras: dict[int, list[tuple[int, str, bytes]]] = {}
        times = np.array([src.records[g[0]][1] for g in block], dtype=np.int64)
        for k, g in enumerate(block):
            names = [src.records[i][0] for i in g if src.records[i][0] in regular]
            if order is None:
                order = names
            if names != order:
                return None
            place = 0
            for i in g:
                topic, data = src.records[i][0], src.records[i][4]
                if topic in regular:
                    rows.setdefault(topic, []).append(data)
                    place += 1
                else:
                    extras.setdefault(k, []).append((place, topic, data))
        items = [(t, np.frombuffer(b"".join(rows[t]), dtype=np.uint8).reshape(len(block), -1)) for t in order]
        blocks.append((times, items, extras))
    return order or [], blocks


def write_project_steps(src: Source, path: Path) -> Path:
    from rpr_interfaces.bag import BagWriter

    bag = BagWriter(path)
    for topic, type_name, text, meta in src.topics:
        bag.add_topic(topic, type_name, meta.get("offered_qos_profiles", ""), message_definition=text,
                      type_description_hash=meta.get("topic_type_hash", ""))
    ws = bag.write_steps
    for times, items, extras in src.blocks:
        ws(times, items, extras)
    bag.close()
    return bag.mcap_path


WRITERS = {
    "project_steps": write_project_steps,
    "project_cdr": lambda src, p: write_project(src, p, dicts=False),
    "mcap_cdr": write_mcap_cdr,
    "project_dict": lambda src, p: write_project(src, p, dicts=True),
    "mcap_ros2": write_mcap_ros2,
}


def verify(src: Source, files: dict[str, Path]) -> dict[str, Any]:
    """Each file read back with mcap.reader against the source, record by record: (topic, log time,
    publish time, sequence, payload bytes); and the files' summaries."""
    from mcap.reader import make_reader

    out: dict[str, Any] = {}
    want = src.records
    for name, f in files.items():
        got = read_records(f)
        same = sum(a == b for a, b in zip(got, want, strict=False))
        diff_topics = sorted({a[0] for a, b in zip(got, want, strict=False) if a != b})
        with open(f, "rb") as fh:
            summ = make_reader(fh).get_summary()
        out[name] = {"messages": len(got), "identical_records": same, "all_identical": same == len(want) == len(got),
                     "differing_topics": diff_topics, "chunks": summ.statistics.chunk_count,
                     "summary_message_count": summ.statistics.message_count, "bytes": f.stat().st_size}
    return out


def encoders(src: Source) -> dict[str, dict[str, tuple[Any, Any, list[Any]]]]:
    """group -> type -> (the project's encoder as write_message uses it, mcap_ros2's as its Writer builds
    it, the type's messages); groups: the types with a hand-written encoder (FAST_TYPES) and the others."""
    _, serialize_dynamic = mcap_dynamic()

    from rpr_interfaces.wire import FAST_TYPES, encoder

    texts = {ty: text for _, ty, text, _ in src.topics}
    types = {t: ty for t, ty, _, _ in src.topics}
    msgs: dict[str, list[Any]] = {}
    for rec, m in zip(src.records, src.dicts, strict=True):
        msgs.setdefault(types[rec[0]], []).append(m)
    out: dict[str, dict[str, tuple[Any, Any, list[Any]]]] = {"fast": {}, "other": {}}
    for ty, ms in msgs.items():
        out["fast" if ty in FAST_TYPES else "other"][ty] = (encoder(ty), serialize_dynamic(ty, texts[ty])[ty], ms)
    return out


def _encode_s(group: dict[str, tuple[Any, Any, list[Any]]], which: int) -> float:
    gc.collect()
    t = time.perf_counter()
    for entry in group.values():
        enc = entry[which]
        for m in entry[2]:
            enc(m)
    return time.perf_counter() - t


def run(sc, work: Path, repeats: int) -> dict[str, Any]:
    """The source bag from core_loop, then ``repeats`` interleaved repetitions of every contender."""
    import numpy as np

    from rpr_sim.tools import core_loop
    from rpr_sim.tools.step_recorder import DEFAULT_BLOCK_STEPS

    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    t0 = time.perf_counter()
    core_loop.run(sc, work / "source")
    src_file = next((work / "source").glob("*.mcap"))
    src = load_source(src_file)
    steps = step_blocks(src, DEFAULT_BLOCK_STEPS)
    contenders = CONTENDERS
    if steps is None:
        contenders = tuple(c for c in CONTENDERS if c != "project_steps")
    else:
        src.blocks = steps[1]
    enc = encoders(src)
    n = len(src.records)
    res: dict[str, Any] = {"scenario": sc.name, "messages": n, "topics": len(src.topics),
                           "source_bytes": src.mcap_bytes, "repeats": repeats, "contenders": contenders,
                           "step_topics": None if steps is None else steps[0],
                           "encoder_groups": {g: {ty: len(e[2]) for ty, e in d.items()} for g, d in enc.items()}}
    empty = Source(src.topics, [], [], src.metadata, 0, [])
    walls: dict[str, list[float]] = {c: [] for c in contenders}
    empties: dict[str, list[float]] = {c: [] for c in contenders}
    enc_s: dict[str, list[float]] = {f"{w}_{g}": [] for g in enc for w in ("project", "mcap_ros2")}
    sizes: dict[str, int] = {}
    res["prepare_s"] = time.perf_counter() - t0
    for r in range(repeats):  # interleaved, the order reversed every other repetition
        order = contenders if r % 2 == 0 else contenders[::-1]
        files = {}
        for name in order:
            p = work / f"{name}_{r}"
            gc.collect()
            t = time.perf_counter()
            f = WRITERS[name](src, p)
            walls[name].append(time.perf_counter() - t)
            files[name] = f
            sizes[name] = f.stat().st_size
            t = time.perf_counter()
            WRITERS[name](empty, work / f"{name}_{r}_empty")  # the fixed cost: topics, metadata, close
            empties[name].append(time.perf_counter() - t)
            shutil.rmtree(work / f"{name}_{r}_empty")
        for g in (enc if r % 2 == 0 else list(enc)[::-1]):
            for which, who in ((0, "project"), (1, "mcap_ros2")):
                enc_s[f"{who}_{g}"].append(_encode_s(enc[g], which))
        if r == 0:
            res["verify"] = verify(src, files)
            res["project_dict_vs_mcap_ros2_payloads_identical"] = sum(
                a[4] == b[4] for a, b in zip(read_records(files["project_dict"]), read_records(files["mcap_ros2"]),
                                             strict=True))
        for f in files.values():
            shutil.rmtree(f.parent)
    med = {c: float(np.median(v)) for c, v in walls.items()}

    def ratio(xs: list[float], ys: list[float]) -> float:  # speed of xs over ys: per repetition, median
        return float(np.median([b / a for a, b in zip(xs, ys, strict=True)]))

    ratios = {"container_project_vs_mcap": ratio(walls["project_cdr"], walls["mcap_cdr"]),
              "whole_project_vs_mcap_ros2": ratio(walls["project_dict"], walls["mcap_ros2"]),
              "encode_fast_project_vs_mcap_ros2": ratio(enc_s["project_fast"], enc_s["mcap_ros2_fast"]),
              "encode_other_project_vs_mcap_ros2": ratio(enc_s["project_other"], enc_s["mcap_ros2_other"])}
    if "project_steps" in walls:
        ratios["steps_project_vs_mcap"] = ratio(walls["project_steps"], walls["mcap_cdr"])
    counts = {g: sum(d.values()) for g, d in res["encoder_groups"].items()}
    res.update({
        "wall_s": walls, "median_wall_s": med, "messages_per_s": {c: n / t for c, t in med.items()},
        "us_per_message": {c: 1e6 * t / n for c, t in med.items()}, "bytes": sizes,
        "empty_bag_wall_s": empties, "median_empty_bag_wall_s": {c: float(np.median(v)) for c, v in empties.items()},
        "encode_s": enc_s,
        "encode_us_per_message": {k: 1e6 * float(np.median(v)) / max(1, counts[k.rsplit("_", 1)[1]])
                                  for k, v in enc_s.items()},
        "ratios": ratios,
    })
    return res
