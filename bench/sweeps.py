"""Section 8: rpr-sweep's engine. One sweep of short core_loop runs, side by side in one bench run:

- serial: every run's task through rpr_sim.tools.sweep.run_point in this process, one after the other
  (no Dask): the work itself;
- 1 worker: the same sweep through rpr_sim.tools.sweep.run_sweep on a LocalCluster of one worker
  process: the engine's cost on top of the serial work per run (task shipping, result streaming, the
  table, the worker's first imports), against a run's own core_loop time (target: under 20 %). The
  cluster's start, once per sweep, is measured apart (``startup``) and not spread over the runs;
- 2 workers: the same on two worker processes (target: at least 1.7x the serial speed).

The sweep: joint_pd_gravity's gains (K_P of joint 1 over a linspace, so every run differs), each run
``duration`` s of sim time. Needs a quiet machine: other processes on the two cores take from the
workers, and the speed-up then says nothing.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Any

import yaml


def sweep_file(work: Path, runs: int, duration: float) -> Path:
    work.mkdir(parents=True, exist_ok=True)
    path = work / "bench_sweep.yaml"
    path.write_text(yaml.safe_dump({
        "description": "bench: joint PD gains", "scenario": "joint_pd_gravity", "set": {"duration": duration},
        "vary": {"controller.params.KP[0]": {"linspace": [40.0, 400.0, runs]}},
        "metrics": {"settling": "experiment.joints.joint1.settling_time", "rms": "joint_error.joint1.rms"}},
        sort_keys=False))
    return path


def run(work: Path, runs: int = 200, duration: float = 1.0) -> dict[str, Any]:
    from rpr_sim.tools import sweep as S

    sweep = S.load_sweep(sweep_file(work, runs, duration))
    tasks = S.tasks_of(sweep, None)
    t0 = time.perf_counter()
    rows = [S.run_point(t) for t in tasks]
    serial = time.perf_counter() - t0
    loop = [r["run_time"] for r in rows]
    out: dict[str, Any] = {"runs": runs, "duration_s": duration, "serial_s": serial,
                           "serial_errors": sum(r["status"] != "ok" for r in rows),
                           "core_loop_mean_s": statistics.fmean(loop), "core_loop_sum_s": sum(loop),
                           "run_point_mean_s": serial / runs}
    for workers in (1, 2):
        t0 = time.perf_counter()
        o = S.run_sweep(sweep, work / f"workers_{workers}", workers=workers, fresh=True, quiet=True, figures=False)
        out[f"workers_{workers}_s"] = time.perf_counter() - t0
        out[f"workers_{workers}_errors"] = o.errors
        out[f"workers_{workers}_startup_s"] = o.startup
    out["speedup_2_workers"] = serial / out["workers_2_s"]
    out["overhead_per_run_s"] = (out["workers_1_s"] - out["workers_1_startup_s"] - serial) / runs
    out["overhead_vs_core_loop"] = out["overhead_per_run_s"] / out["core_loop_mean_s"]
    return out
