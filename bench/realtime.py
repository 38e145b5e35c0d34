"""Target 3: realtime mode at 1 kHz over 30 s on the node graph (with the recorder).

The bench scenario is copied with ``mode: realtime`` and ``duration: 30``; the plant steps on the wall
clock with a zero-order hold on the newest command and a watchdog. Everything is read from the plant's
summary (``summaries/plant.json`` "counters", over every command of the run): deadline misses (a tick
more than one period late), command latency (state stamp published -> command for it received) p50,
p99 and max, stale commands, the oldest command ever applied (``max_command_age_ms``), and watchdog
trips. The runner also checks that the bag holds every message. ``make bench`` also runs it without the
recorder, where ``rpr-run --placement auto`` puts the control loop under SCHED_FIFO.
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
