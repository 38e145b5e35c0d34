"""Target 3: realtime mode at 1 kHz over 30 s on the node graph (with the recorder).

The bench scenario is copied with ``mode: realtime`` and ``duration: 30``; the plant steps on the wall
clock with a zero-order hold on the newest command and a watchdog. Everything is read from the plant's
summary (``summaries/plant.json`` "counters", over every command of the run): deadline misses (a tick
more than one period late), command latency (state stamp published -> command for it received) p50,
p99 and max, stale commands, the oldest command ever applied (``max_command_age_ms``), and watchdog
trips. The runner also checks that the bag holds every message. ``make bench`` also runs it without the
recorder, where ``rpr-run --placement auto`` puts the control loop under SCHED_FIFO, and a series
(``run_series``): 10 runs of 30 s in a row with the recorder, ``--placement auto``, each its own rpr-run
process under a deadline, counting the runs that hung and the bags that were closed (issue 18, item 6).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from bench import bag_completeness

DURATION = 30.0


def realtime_scenario(sc, workdir: Path, duration: float = DURATION):
    """The bench scenario as a realtime run of ``duration`` s (a YAML copy in workdir)."""
    from bench import scenario_copy

    return scenario_copy(sc, workdir, "realtime", mode="realtime", duration=float(duration))


def run(sc, workdir: Path, duration: float = DURATION, record: bool = True) -> dict[str, Any]:
    """``record`` False: no recorder, so rpr-run's --placement auto runs the control loop under SCHED_FIFO."""
    from bench.graph import run_node_graph

    rt = realtime_scenario(sc, workdir, duration)
    res = run_node_graph(rt, workdir / "run", mode="realtime", full_run=False, record=record)
    counters = res.get("counters") or res.get("summaries", {}).get("plant", {}).get("counters", {})
    steps = int(counters.get("step", 0)) or rt.steps
    watchdog_ms = 1e3 * rt.plant["watchdog_timeout"]
    out: dict[str, Any] = {
        "ok": res.get("ok", False), "error": res.get("error"), "duration_s": duration, "steps": steps,
        "period_ms": 1e3 * rt.period, "watchdog_timeout_ms": watchdog_ms,
        "deadline_misses": counters.get("deadline_misses"),
        "latency_p50_ms": counters.get("latency_p50_ms"), "latency_p99_ms": counters.get("latency_p99_ms"),
        "latency_max_ms": counters.get("latency_max_ms"), "stale_commands": counters.get("stale_commands"),
        "max_command_age_ms": counters.get("max_command_age_ms"), "watchdog_trips": counters.get("watchdog_trips"),
        "safe_hold_steps": counters.get("safe_hold_steps"), "cpu_us_per_step": res.get("cpu_us_per_step"),
        "cpu_utilisation": res.get("cpu_utilisation"), "runner_wall_s": res.get("runner_wall_s"),
        "record": record, "placement": res.get("placement_applied"),
    }
    bag = workdir / "run" / "bag"
    if record and (bag / "metadata.yaml").exists():  # what the bench once saw lost with SCHED_FIFO unpinned
        counts, _published, missing = bag_completeness(bag, res.get("summaries", {}))
        out.update({"bag_messages": sum(counts.values()), "bag_missing": missing})
    if out["deadline_misses"] is not None and steps:
        out["deadline_miss_fraction"] = out["deadline_misses"] / steps
    return out


#: the realtime series (issue 18, item 6): runs of realtime with the recorder, --placement auto, in a row
SERIES_RUNS = 10
#: how long past its duration a run of the series may take before the bench calls it hung and ends it:
#: rpr-run's own bounds (60 s to the first step, 5 s of no progress, every node's stop: 15 s each, the
#: recorder's 30 s, and 10 s after each SIGKILL) fit well inside
SERIES_SLACK_S = 300.0
MCAP_MAGIC = b"\x89MCAP0\r\n"


def bag_closed(bag: Path) -> bool:
    """The recorder closed the bag: metadata.yaml (written last, on close), and an .mcap that ends with
    the magic after its footer."""
    files = sorted(bag.glob("*.mcap"))
    if not (bag / "metadata.yaml").exists() or not files:
        return False
    with open(files[0], "rb") as f:
        f.seek(0, 2)
        if f.tell() < 2 * len(MCAP_MAGIC):
            return False
        f.seek(-len(MCAP_MAGIC), 2)
        return f.read() == MCAP_MAGIC


def run_series(sc, workdir: Path, runs: int = SERIES_RUNS, duration: float = DURATION) -> dict[str, Any]:
    """``runs`` realtime runs of ``duration`` s in a row, recorder on, ``rpr-run --placement auto``, each
    as its own rpr-run process (so that the bench cannot hang with it): a run that has not ended
    SERIES_SLACK_S after its duration is hung; the bench stops it (SIGINT, then SIGKILL 30 s later),
    counts it, and moves on. Per run: rpr-run's exit code and error line (a failure names the node),
    whether the bag is closed, SCHED_FIFO fallbacks (the nodes' summaries), deadline misses."""
    import json
    import subprocess
    import sys
    import time

    from rpr_sim.tools.runner import find_executable, stop_node

    rt = realtime_scenario(sc, workdir, duration)
    out: dict[str, Any] = {"runs": runs, "duration_s": duration, "hung": 0, "bags_closed": 0, "failed": 0,
                           "fallbacks": 0, "per_run": []}
    for i in range(runs):
        run_dir = workdir / f"series_{i}"
        cmd = [find_executable("rpr-run"), str(rt.file), "--mode", "realtime", "--out", str(run_dir),
               "--no-figures", "--placement", "auto"]
        t0 = time.monotonic()
        with open(workdir / f"series_{i}.log", "w") as log:
            p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
            hung = False
            try:
                p.wait(duration + SERIES_SLACK_S)
            except subprocess.TimeoutExpired:
                hung = True
                stop_node(p, 30.0)  # SIGINT, 30 s, then demoted and SIGKILL, as rpr-run stops a node
        wall = time.monotonic() - t0
        text = (workdir / f"series_{i}.log").read_text(errors="replace").splitlines()
        error = next((ln for ln in text if ln.startswith("rpr-run: error")), None)
        closed = bag_closed(run_dir / "bag")
        summaries = {f.stem: json.loads(f.read_text()) for f in (run_dir / "summaries").glob("*.json")}
        fallbacks = sum((s.get("realtime") or {}).get("fallbacks", 0) for s in summaries.values())
        counters = summaries.get("plant", {}).get("counters", {})
        row = {"exit_code": p.returncode, "hung": hung, "wall_s": wall, "bag_closed": closed, "error": error,
               "fallbacks": fallbacks, "deadline_misses": counters.get("deadline_misses"),
               "latency_p99_ms": counters.get("latency_p99_ms")}
        out["per_run"].append(row)
        out["hung"] += hung
        out["bags_closed"] += closed
        out["failed"] += p.returncode != 0
        out["fallbacks"] += fallbacks
        print(f"[bench] realtime series {i + 1}/{runs}: exit {p.returncode}, {wall:.0f} s, bag "
              f"{'closed' if closed else 'NOT closed'}{', HUNG' if hung else ''}{f': {error}' if error else ''}",
              file=sys.stderr, flush=True)
    return out
