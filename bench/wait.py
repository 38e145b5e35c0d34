"""Bench section 7: the time a user waits, from enter to the figures.

Each run is the whole command, as a user types it (``rpr-run <scenario> --out ...`` on the node graph,
its nodes forked, the default; then with ``--spawn exec``, then with ``--in-process``, then
``rpr-report`` of the graph's bag), started through its entry point in a new session and bounded
(bench.bounded): past ``timeout`` it and everything it started are killed (SIGTERM, then SIGKILL) and the
run counts as failed, with the reason. The phases come from each run's run.json (rpr_sim.tools.phases);
the medians are over the runs, interleaved graph / exec / in-process / report.

Reading the bag into arrays (what the report does, rpr_interfaces.columns) is measured side by side with
rosbags deserialising the same topics' messages, alternating, the median of each.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from bench.bounded import timed
from rpr_interfaces import topics as T

#: what the report reads (rpr_sim.tools.report.load_run)
REPORT_TOPICS = (T.JOINT_STATES, T.EE_POSE, T.JOINT_REFERENCE, T.CARTESIAN_REFERENCE, T.FORCE_REFERENCE, T.EE_WRENCH,
                 T.CONTACT_WRENCH, T.EFFORT_COMMAND, T.CONTROLLER_STATE)


def _bin(exe: str) -> str:
    return str(Path(sys.executable).with_name(exe))


def read_side_by_side(bag: Path, repeats: int) -> dict[str, Any]:
    """Seconds to read the report's topics: rpr_interfaces.columns (arrays) vs rosbags (messages)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from rpr_interfaces.bag import message_counts
    from rpr_interfaces.columns import read_columns

    counts = message_counts(bag)
    topics = [t for t in REPORT_TOPICS if counts.get(t)]
    store = get_typestore(Stores.ROS2_JAZZY)

    def ours() -> int:
        cols = read_columns(bag, topics)
        return sum(len(c["log_time_ns"]) for c in cols.values())

    def rosbags() -> int:
        n = 0
        with Reader(bag) as r:
            conns = [c for c in r.connections if c.topic in topics]
            for conn, _t, raw in r.messages(connections=conns):
                store.deserialize_cdr(raw, conn.msgtype)
                n += 1
        return n

    times: dict[str, list[float]] = {"columns": [], "rosbags": []}
    n = {}
    for i in range(repeats):
        for name, f in ((("columns", ours), ("rosbags", rosbags)) if i % 2 == 0 else
                        (("rosbags", rosbags), ("columns", ours))):
            t0 = time.perf_counter()
            n[name] = f()
            times[name].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    return {"topics": topics, "messages": n, "median_s": med, "runs_s": times,
            "ratio_rosbags_vs_columns": med["rosbags"] / med["columns"] if med["columns"] > 0 else None}


#: the runs besides the node graph as rpr-run starts it by default (its nodes forked): each node exec'd
#: through its entry point, and in-process
KIND_ARGS = {"graph_exec": ["--spawn", "exec"], "in_process": ["--in-process"]}


def run(sc_name: str, work: Path, repeats: int = 5, timeout: float = 120.0) -> dict[str, Any]:
    work.mkdir(parents=True, exist_ok=True)
    runs: dict[str, list[dict[str, Any]]] = {"graph": [], "graph_exec": [], "in_process": [], "report": []}
    for i in range(repeats):
        for kind in ("graph", "graph_exec", "in_process", "report"):
            out = work / f"{kind}_{i}"
            if kind == "report":
                src = work / f"graph_{i}"
                if not (src / "bag" / "metadata.yaml").exists():
                    runs[kind].append({"failed": "no bag: the graph run before it failed", "wall_s": None})
                    continue
                cmd = [_bin("rpr-report"), str(src / "bag"), "--out", str(out)]
            else:
                cmd = [_bin("rpr-run"), sc_name, "--out", str(out), *KIND_ARGS.get(kind, [])]
            r = timed(cmd, timeout, work / f"{kind}_{i}.log")
            if kind != "report" and r["failed"] is None:
                try:
                    r["phases"] = json.loads((out / "run.json").read_text())["phases"]
                except (OSError, ValueError, KeyError) as exc:
                    r["failed"] = f"no phases in run.json: {exc}"
            runs[kind].append(r)
            said = f"FAILED {r['failed']}" if r["failed"] else f"{r['wall_s']:.1f} s"
            print(f"[bench] wait: {kind} {i + 1}/{repeats}: {said}", file=sys.stderr, flush=True)
    out: dict[str, Any] = {"runs": runs, "repeats": repeats, "timeout_s": timeout}
    for kind in ("graph", "graph_exec", "in_process"):
        ok = [r for r in runs[kind] if r["failed"] is None]
        out[kind] = {"failed": [r["failed"] for r in runs[kind] if r["failed"]]}
        if ok:
            keys = ("start", "stepping", "stop", "report", "total")
            out[kind]["median"] = {k: statistics.median(r["phases"][k] for r in ok) for k in keys}
            out[kind]["median"]["command_wall"] = statistics.median(r["wall_s"] for r in ok)
            out[kind]["median"]["stepping_share"] = statistics.median(r["phases"]["stepping_share"] for r in ok)
    ok = [r for r in runs["report"] if r["failed"] is None]
    out["report"] = {"failed": [r["failed"] for r in runs["report"] if r["failed"]],
                     "median_wall_s": statistics.median(r["wall_s"] for r in ok) if ok else None}
    bag = next((work / f"graph_{i}" / "bag" for i in range(repeats)
                if (work / f"graph_{i}" / "bag" / "metadata.yaml").exists()), None)
    out["read"] = read_side_by_side(bag, repeats) if bag is not None else None
    return out
