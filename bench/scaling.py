"""Target 5: how the cost grows.

- Physics sub-steps: the bench scenario in-process (``core_loop``, recording off) with S = 1, 2, 5, 10
  RK4 sub-steps per 1 ms control period (dt = 1 ms / S, so the control rate stays 1 kHz). A least-squares
  fit of the cost per control step, a + b S, splits it into the fixed per-step part (outputs, reference,
  law, bookkeeping) and the cost of one RK4 sub-step.
- ``rpr-run --all`` with 1 and 2 parallel workers (``--jobs``). Every figure scenario on the node graph
  takes several minutes here, so the bench runs the real command on a subset: a config directory
  (``RPR_ARM_CONFIG``) holding the robots and the SUBSET shortest figure scenarios. It says which, and
  extrapolates the full run's wall time from the subset's (an estimate, labelled as such).
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

SUBSTEPS = (1, 2, 5, 10)
SUBSET = 2


def substeps(sc, values=SUBSTEPS, duration: float | None = None, repeats: int = 3) -> dict[str, Any]:
    """Control steps/s for each sub-step count (median of ``repeats`` interleaved runs)."""
    from rpr_sim.tools import core_loop

    period = sc.dt * sc.substeps
    walls: dict[int, list[float]] = {S: [] for S in values}
    results = {}
    for _ in range(max(1, repeats)):
        for S in values:
            variant = dataclasses.replace(sc, dt=period / S, substeps=S,
                                          duration=sc.duration if duration is None else duration)
            res = core_loop.run(variant, None, record=False)
            walls[S].append(res.wall_time)
            results[S] = res
    rows = []
    for S in values:
        res, wall = results[S], float(np.median(walls[S]))
        rows.append({"substeps": S, "dt_ms": 1e3 * period / S, "control_steps": res.steps,
                     "control_steps_per_s": res.steps / wall, "physics_steps_per_s": res.steps * S / wall,
                     "us_per_control_step": 1e6 * wall / res.steps, "walls_s": walls[S],
                     "final_q": res.final_q.tolist()})
    S = np.array([r["substeps"] for r in rows], dtype=float)
    cost = np.array([r["us_per_control_step"] for r in rows])
    b, a = np.polyfit(S, cost, 1)
    pred = a + b * S
    r2 = 1.0 - float(np.sum((cost - pred) ** 2) / max(np.sum((cost - cost.mean()) ** 2), 1e-30))
    return {"rows": rows, "fit": {"fixed_us_per_step": float(a), "us_per_substep": float(b), "r2": r2}}


def _figure_scenarios(config: Path) -> list[tuple[float, str]]:
    from rpr_sim.model.config import load_yaml

    out = []
    for p in sorted((config / "scenarios").glob("*.yaml")):
        try:
            data = load_yaml(p)
        except Exception:
            continue
        if data.get("figure"):
            out.append((float(data.get("duration", 0.0)), p.stem))
    return sorted(out)


def subset_config_env(workdir: Path, names: list[str]) -> dict[str, str]:
    """An environment whose RPR_ARM_CONFIG is a copy of config/ with only the scenarios ``names`` (the
    rest linked), so that ``rpr-run --all`` runs just those."""
    from rpr_sim.model.config import config_dir

    config = config_dir()
    cfg = workdir / "config"
    if cfg.exists():
        shutil.rmtree(cfg)
    (cfg / "scenarios").mkdir(parents=True)
    for entry in config.iterdir():
        if entry.name != "scenarios":
            (cfg / entry.name).symlink_to(entry.resolve())
    for name in names:
        shutil.copy(config / "scenarios" / f"{name}.yaml", cfg / "scenarios" / f"{name}.yaml")
    return dict(os.environ, RPR_ARM_CONFIG=str(cfg))


def run_all(workdir: Path, subset: int = SUBSET, jobs=(1, 2), timeout: float = 600.0) -> dict[str, Any]:
    """Time ``rpr-run --all --jobs J`` on the ``subset`` shortest figure scenarios."""
    from rpr_sim.model.config import config_dir

    config = config_dir()
    figures = _figure_scenarios(config)
    chosen = figures[:subset] if subset else figures
    env = subset_config_env(workdir, [n for _, n in chosen])
    exe = Path(sys.executable).parent / "rpr-run"
    out: dict[str, Any] = {"scenarios": [n for _, n in chosen], "sim_s": sum(d for d, _ in chosen),
                           "all_figure_scenarios": len(figures), "all_sim_s": sum(d for d, _ in figures),
                           "subset": bool(subset) and len(chosen) < len(figures), "runs": {}}
    for j in jobs:
        target = workdir / f"jobs{j}"
        if target.exists():
            shutil.rmtree(target)
        t0 = time.monotonic()
        try:
            r = subprocess.run([str(exe), "--all", "--jobs", str(j), "--out", str(target)], env=env,
                               capture_output=True, text=True, timeout=timeout)
            code, tail = r.returncode, (r.stdout + r.stderr).strip().splitlines()[-len(chosen) - 3:]
        except subprocess.TimeoutExpired:
            code, tail = None, [f"timed out after {timeout:g} s"]
        wall = time.monotonic() - t0
        failed = [ln for ln in tail if "FAILED" in ln]
        out["runs"][str(j)] = {"jobs": j, "wall_s": wall, "exit_code": code, "failed": failed}
    one, two = out["runs"].get("1"), out["runs"].get("2")
    if one and two and two["wall_s"] > 0:
        out["speedup_2_jobs"] = one["wall_s"] / two["wall_s"]
    if one and out["sim_s"] > 0:
        out["estimated_all_jobs1_s"] = one["wall_s"] * out["all_sim_s"] / out["sim_s"]
        if two:
            out["estimated_all_jobs2_s"] = two["wall_s"] * out["all_sim_s"] / out["sim_s"]
    return out
