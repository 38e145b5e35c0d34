"""Section 10: rpr-sweep's engine. One sweep of core_loop runs, four ways, side by side in one bench run:

- serial: every run through rpr_sim.tools.sweep.run_point in this process, one after the other (no
  Dask): the work itself;
- 1 worker: the same runs through rpr_sim.tools.sweep.run_sweep on a LocalCluster of one worker process:
  the engine's cost on top of the serial work per run (task shipping, result streaming, the table),
  against a run's own core_loop time (target: under 20 %);
- 2 workers: the same on two worker processes (target: at least 1.7x the serial speed, the cluster's
  start included);
- 2 plain processes: the same runs split in two halves over a ProcessPoolExecutor of two processes
  started beforehand, no Dask: the speed-up this machine gives two processes at all (two busy vCPUs of a
  VM run slower each than one), the 2-worker speed-up's ceiling, printed next to it.

The machine's speed drifts by tens of per cent within a minute, so the four are interleaved: the sweep's
runs are cut into ROUNDS parts, and each part runs each way of HOW, in the order ABCD, then DCBA, ... (a
linear drift cancels). Each part's rpr-sweep starts its own cluster: that start (the processes, and
the workers' imports of rpr_arm: rpr_sim.tools.sweep.warm_workers) and its stop are measured apart,
and the whole sweep's time is the parts' run time plus one start and stop (the median of the parts'),
plus Dask's import in a fresh interpreter (this process pays it in its first part only).
Each part is a sweep of its own, with rpr-sweep's task sizes (task_sizes: guided, 8 runs a task down to
1 at its end), so the four parts pay four tails where the whole sweep would pay one.

The sweep: joint_pd_gravity's gains (K_P of joint 1 over a linspace, so every run differs), each run as
long as in the shipped studies (the scenario's own 5 s of sim time; pd_gains, pd_gains_sample; the others
run 3-6 s), or ``duration`` s (``python -m bench --quick``: 0.5 s).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Any

import yaml

#: parts of the sweep, each run every way of HOW before the next part
ROUNDS = 4
#: serial; rpr-sweep on 1 and on 2 local workers; two plain processes (no Dask) each running half the
#: runs: what this machine gives two processes, the ceiling of the 2-worker speed-up
HOW = ("serial", "workers_1", "workers_2", "plain_2")


def sweep_file(work: Path, runs: int, duration: float | None, lo: float = 40.0, hi: float = 400.0,
               name: str = "bench_sweep") -> Path:
    """The bench's sweep file; ``duration`` None: the scenario's own (5 s, as the shipped studies run it)."""
    work.mkdir(parents=True, exist_ok=True)
    path = work / f"{name}.yaml"
    data: dict[str, Any] = {"description": "bench: joint PD gains", "scenario": "joint_pd_gravity"}
    if duration is not None:
        data["set"] = {"duration": duration}
    data["vary"] = {"controller.params.KP[0]": {"linspace": [lo, hi, runs]}}
    data["metrics"] = {"settling": "experiment.joints.joint1.settling_time", "rms": "joint_error.joint1.rms"}
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def parts(runs: int, rounds: int) -> list[tuple[int, float, float]]:
    """The sweep's linspace 40..400 cut into ``rounds`` consecutive parts: (runs, lo, hi) each."""
    step = (400.0 - 40.0) / max(1, runs - 1)
    out, start = [], 0
    for k in range(rounds):
        n = runs // rounds + (1 if k < runs % rounds else 0)
        if n:
            out.append((n, 40.0 + start * step, 40.0 + (start + n - 1) * step))
        start += n
    return out


def dask_import_s(repeats: int = 3) -> float:
    """Seconds a fresh interpreter takes to import dask.distributed (rpr-sweep does once, after its checks),
    the median of ``repeats``."""
    import subprocess
    import sys

    code = "import time; t = time.perf_counter(); import dask.distributed; print(time.perf_counter() - t)"
    return statistics.median(float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                                  check=True).stdout) for _ in range(repeats))


def run(work: Path, runs: int = 200, duration: float | None = None, rounds: int = ROUNDS) -> dict[str, Any]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from rpr_sim.tools import sweep as S

    walls: dict[str, list[float]] = {how: [] for how in HOW}
    starts: dict[str, list[float]] = {"workers_1": [], "workers_2": []}  # the cluster's start and stop
    in_worker: dict[str, list[float]] = {"workers_1": [], "workers_2": []}  # the runs' own time there
    errors = dict.fromkeys(walls, 0)
    loop: list[float] = []
    plain = ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn"), initializer=S.import_run_code)
    try:
        list(plain.map(abs, [0, 0]))  # both processes started and warm before any timing
        for k, (n, lo, hi) in enumerate(parts(runs, rounds)):
            sweep = S.load_sweep(sweep_file(work, n, duration, lo, hi, f"bench_sweep_{k}"), probe=k == 0)
            tasks = S.tasks_of(sweep, None)
            for how in HOW if k % 2 == 0 else HOW[::-1]:
                t0 = time.perf_counter()
                if how == "serial":
                    rows = S.run_points(tasks)
                    walls[how].append(time.perf_counter() - t0)
                    loop += [r["run_time"] for r in rows]
                elif how == "plain_2":
                    rows = [r for half in plain.map(S.run_points, [tasks[0::2], tasks[1::2]]) for r in half]
                    walls[how].append(time.perf_counter() - t0)
                else:
                    o = S.run_sweep(sweep, work / f"{how}_{k}", workers=int(how[-1]), fresh=True, quiet=True,
                                    figures=False)
                    walls[how].append(time.perf_counter() - t0 - o.startup - o.shutdown)
                    starts[how].append(o.startup + o.shutdown)
                    in_worker[how].append(o.run_time)
                    rows = S.read_table(o.table)
                errors[how] += sum(r["status"] != "ok" for r in rows)
    finally:
        plain.shutdown()
    out: dict[str, Any] = {"runs": runs, "duration_s": duration, "rounds": rounds,
                           "task_sizes": {str(w): S.task_sizes(parts(runs, rounds)[0][0], w, False) for w in (1, 2)},
                           "core_loop_mean_s": statistics.fmean(loop), "core_loop_sum_s": sum(loop),
                           "parts_s": walls, "startups_s": starts, "in_worker_s": in_worker}
    for how in HOW:
        out[f"{how}_errors"] = errors[how]
    out["dask_import_s"] = dask_import_s()
    out["serial_s"] = sum(walls["serial"])
    out["run_point_mean_s"] = out["serial_s"] / runs
    for how in ("workers_1", "workers_2"):
        # a sweep's start, as rpr-sweep pays it once: the cluster's start and stop (the median of the parts'),
        # and Dask's import, which this process paid in its first part only
        out[f"{how}_startup_s"] = statistics.median(starts[how]) + out["dask_import_s"]
        out[f"{how}_runs_s"] = sum(walls[how])
        out[f"{how}_s"] = out[f"{how}_runs_s"] + out[f"{how}_startup_s"]
    out["plain_2_s"] = sum(walls["plain_2"])
    out["speedup_2_workers"] = out["serial_s"] / out["workers_2_s"]
    out["speedup_2_plain"] = out["serial_s"] / out["plain_2_s"]  # the machine's ceiling for two processes
    out["overhead_per_run_s"] = (out["workers_1_runs_s"] - out["serial_s"]) / runs
    out["overhead_vs_core_loop"] = out["overhead_per_run_s"] / out["core_loop_mean_s"]
    return out
