"""rpr-sweep: a study of many runs of one scenario, on this machine or a Dask cluster.

    rpr-sweep config/sweeps/force_control.yaml [--workers N | --scheduler tcp://host:port] [--out runs/<name>]
    rpr-sweep force_control --resume          # run only what a stopped sweep has not finished
    rpr-sweep force_control --dry-run         # the runs it would make, validated; nothing runs

A sweep file (config/sweeps/<name>.yaml, docs/sweeps.md) names a base scenario, the scenario keys to vary
(a grid, or a seeded random or Latin-hypercube sample) and the metrics.json keys to collect. Each run is
the base scenario with its varied keys set, validated as a scenario file is, run through
rpr_sim.tools.core_loop (no bag unless --bags; --graph: on the node graph, in its own ROS domain). Its
row (the varied values, the metrics, its status and wall time) is appended to <out>/table.csv as it
finishes, so a stopped sweep loses nothing, and --resume runs only the rows that are missing. At the end
the table is rewritten in run order, the figures are drawn (rpr_sim.tools.sweep_figures) and a summary
is printed.

Dask (distributed) is the engine: a LocalCluster of --workers processes by default, or the cluster of
--scheduler, with no change to the sweep file. In-process runs go several to a Dask task
(task_sizes; --runs-per-task). A run that raises is a row with status "error" and its error,
never retried; a task whose worker dies is re-run by Dask on another worker (up to the scheduler's
allowed-failures, 3 by default); a task of several runs that still fails goes again one run a task, so
that only a run that kills its worker is recorded as an error.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import sys
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rpr_sim.model.config import ConfigError, Section, evaluate, load_yaml, resolve
from rpr_sim.tools.cli import EXIT_OK, RunFailed, hold_stop_signals, parser, run_cli
from rpr_sim.tools.sweep_figures import STATUS_OK, meets

EPILOG = """examples:
  rpr-sweep force_control                               # config/sweeps/force_control.yaml, 2 local workers
  rpr-sweep config/sweeps/pd_gains.yaml --workers 1     # one worker process
  rpr-sweep inverse_dynamics_mismatch --out runs/idm    # the table, figures and summary in runs/idm
  rpr-sweep pd_gains --resume                           # after a stop: only the runs not in the table yet
  rpr-sweep pd_gains --scheduler tcp://10.0.0.5:8786    # on a running Dask cluster (rpr_arm on its workers)
  rpr-sweep pd_gains --dry-run                          # the runs, validated; nothing runs

exit codes: 0 every run finished (some may be rows with status error: see the summary), 1 the sweep
  could not finish, 2 bad input (before any run starts), 130, 143 stopped by SIGINT or SIGTERM: the rows
  of the finished runs are in the table, --resume runs the rest
"""

METHODS = ("grid", "random", "latin_hypercube")
TABLE = "table.csv"
STATE = "sweep.json"
#: the probe that learns which metrics a run produces: the base scenario cut to this many seconds
PROBE_DURATION = 0.2
STATUS_ERROR = "error"


# --- the sweep file ----------------------------------------------------------------------------------

@dataclass
class Axis:
    """One varied scenario key: explicit values (a grid axis, or a random choice), or a range sampled
    uniformly (log: log-uniformly; integer: whole numbers lo..hi, both included)."""

    key: str
    values: list[Any] | None = None
    low: float = 0.0
    high: float = 0.0
    log: bool = False
    integer: bool = False

    def at(self, u: float) -> Any:
        """The value at u in [0, 1) of this axis (a choice, or a point of the range)."""
        if self.values is not None:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.integer:
            return int(min(math.floor(self.low + u * (self.high - self.low + 1)), self.high))
        if self.log:
            return float(math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low))))
        return float(self.low + u * (self.high - self.low))

    def extremes(self) -> list[Any]:
        """The values that validate the axis before any run: every value, or the range's ends."""
        if self.values is not None:
            return list(self.values)
        return [int(self.low), int(self.high)] if self.integer else [self.low, self.high]


@dataclass
class Sweep:
    name: str
    file: str
    description: str
    scenario: str  # as the file names it
    scenario_file: str
    base: dict[str, Any]  # the base scenario's mapping
    axes: list[Axis]
    method: str
    runs: int  # random / latin_hypercube; a grid has the product of its axes
    seed: int
    metrics: dict[str, str]  # column -> metrics.json path
    fixed: dict[str, Any] = field(default_factory=dict)  # set: scenario keys set alike in every run
    derived: dict[str, str] = field(default_factory=dict)  # column -> an expression of metric columns
    criterion: dict[str, Any] = field(default_factory=dict)  # {column, min and/or max, label}
    figures: list[dict[str, Any]] = field(default_factory=list)
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def keys(self) -> list[str]:
        return [a.key for a in self.axes]

    @property
    def columns(self) -> list[str]:
        return ["run", *self.keys, *self.metrics, *self.derived, "status", "error", "wall_time"]

    def points(self) -> list[dict[str, Any]]:
        """Every run's varied values, in run order: a grid's product (the last key fastest), or the
        seeded sample (numpy's default_rng(seed))."""
        if self.method == "grid":
            return [dict(zip(self.keys, combo, strict=True))
                    for combo in itertools.product(*(a.values for a in self.axes))]
        rng = np.random.default_rng(self.seed)
        n, d = self.runs, len(self.axes)
        if self.method == "random":
            u = rng.random((n, d))
        else:  # Latin hypercube: one sample in each of n equal strata per axis, strata paired at random
            u = (np.column_stack([rng.permutation(n) for _ in range(d)]) + rng.random((n, d))) / n
        return [{a.key: a.at(float(u[i, j])) for j, a in enumerate(self.axes)} for i in range(n)]

    def fingerprint(self) -> str:
        """What --resume must find unchanged: the base scenario, the points and the columns."""
        text = json.dumps({"base": self.base, "fixed": self.fixed, "points": self.points(), "columns": self.columns,
                           "metrics": self.metrics, "derived": self.derived}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()


def _axis(sec: Section, key: str, method: str) -> Axis:
    a = Axis(key)
    spec = sec.raw(key)
    if not isinstance(spec, dict):
        raise sec.error(key, "expected a mapping: {values: [...]}, {linspace: [lo, hi, n]}, {logspace: [lo, hi, n]}"
                             " or (random, latin_hypercube) {range: [lo, hi]}, {integers: [lo, hi]}")
    s = sec.section(key)
    forms = [f for f in ("values", "linspace", "logspace", "range", "integers") if s.has(f)]
    if len(forms) != 1:
        raise sec.error(key, f"give exactly one of values, linspace, logspace, range, integers (got "
                             f"{', '.join(forms) or 'none'})")
    form = forms[0]
    if form == "values":
        values = s.raw("values")
        if not isinstance(values, list) or not values:
            raise s.error("values", "expected a non-empty list of values")
        a.values = values
    elif form in ("linspace", "logspace"):
        lo, hi, n = (s.vector(form, length=3))
        if n < 1 or n != int(n):
            raise s.error(form, f"the count must be a whole number >= 1, got {n:g}")
        if form == "logspace" and (lo <= 0 or hi <= 0):
            raise s.error(form, "logspace needs positive ends")
        grid = np.linspace(lo, hi, int(n)) if form == "linspace" else np.geomspace(lo, hi, int(n))
        a.values = [float(x) for x in grid]
    else:
        if method == "grid":
            raise s.error(form, "a range has no grid: give values, linspace or logspace, or sample: "
                                "{method: random | latin_hypercube}")
        a.low, a.high = s.vector(form, length=2)
        if not a.low < a.high:
            raise s.error(form, f"empty range: expected lo < hi, got [{a.low:g}, {a.high:g}]")
        a.integer = form == "integers"
        a.log = s.boolean("log", False)
        if a.integer and (a.low != int(a.low) or a.high != int(a.high)):
            raise s.error(form, "integers needs whole-number ends")
        if a.log and a.low <= 0:
            raise s.error("log", "a log-uniform range needs lo > 0")
    s.done()
    return a


def metric_parts(path: str) -> list[str | int]:
    """``experiment.final_force.x`` or ``max_abs_effort[0]`` as keys and list indices."""
    from rpr_sim.tools.scenario import key_parts

    return key_parts(path)


def metric_value(metrics: Mapping[str, Any], path: str) -> Any:
    """The value at a metrics.json path; KeyError naming the first missing part (and what is there)."""
    node: Any = metrics
    done: list[str] = []
    for part in metric_parts(path):
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                raise KeyError(f"'{'.'.join(done)}' has no element [{part}]")
            node = node[part]
            done[-1] += f"[{part}]"
            continue
        if not isinstance(node, Mapping) or part not in node:
            where = ".".join(done) or "metrics.json"
            known = ", ".join(sorted(map(str, node))) if isinstance(node, Mapping) else "(not a mapping)"
            raise KeyError(f"'{where}' has no key '{part}' (it has: {known})")
        node = node[part]
        done.append(part)
    if isinstance(node, Mapping):
        raise KeyError(f"'{path}' is a mapping, not a value: name one of its keys ({', '.join(sorted(node))})")
    if isinstance(node, list):
        raise KeyError(f"'{path}' is a list of {len(node)}: name one element ({path}[0])")
    return node


def load_sweep(name_or_path: str | os.PathLike, *, probe: bool = True) -> Sweep:
    """Parse and validate a sweep file: every varied key against the base scenario (each value of a
    grid, the ends of a range), and (``probe``) every metric against a short run of the base scenario.
    ConfigError names the file and the key."""
    from rpr_sim.tools.scenario import load_scenario

    path = resolve(name_or_path, "sweeps")
    s = Section(load_yaml(path), file=path)
    description = s.string("description")
    scenario = s.string("scenario")
    try:
        scenario_file = resolve(scenario, "scenarios")
    except ConfigError as exc:
        raise s.error("scenario", str(exc)) from None
    base = load_yaml(scenario_file)
    sample = s.raw("sample", "grid")
    if isinstance(sample, str):
        sample = {"method": sample}
    if not isinstance(sample, dict):
        raise s.error("sample", f"expected grid, random, latin_hypercube or a mapping {{method, runs, seed}}, got "
                                f"{sample!r}")
    ss = Section(sample, file=path, path="sample")
    method = ss.string("method", "grid", choices=METHODS)
    runs = ss.integer("runs", min=1) if method != "grid" else 0
    seed = ss.integer("seed", 0, min=0) if method != "grid" else 0
    ss.done()
    fixed = s.raw("set", {}) or {}
    if not isinstance(fixed, dict):
        raise s.error("set", f"expected a mapping of scenario keys to values, got {fixed!r}")
    vs = s.section("vary")
    if not isinstance(vs.data, dict) or not vs.data:
        raise s.error("vary", "expected a non-empty mapping of scenario keys to their values")
    axes = [_axis(vs, str(key), method) for key in vs.data]
    vs.done()
    for key in fixed:
        if key in vs.data:
            raise s.error(f"set.{key}", "is varied too: set it or vary it")
    ms = s.raw("metrics")
    if isinstance(ms, list):
        ms = {str(m): m for m in ms}
    if not isinstance(ms, dict) or not ms:
        raise s.error("metrics", "expected a non-empty mapping of column names to metrics.json keys (or a list)")
    metrics = {str(k): str(v) for k, v in ms.items()}
    taken = {"run", "status", "error", "wall_time", *(a.key for a in axes)}
    for col, mpath in metrics.items():
        if col in taken:
            raise s.error(f"metrics.{col}", "this column name is taken (run, status, error, wall_time, a varied key)")
        try:
            metric_parts(mpath)
        except ValueError as exc:
            raise s.error(f"metrics.{col}", str(exc)) from None
    derived = s.raw("derived", {}) or {}
    if not isinstance(derived, dict):
        raise s.error("derived", f"expected a mapping of column names to expressions, got {derived!r}")
    derived = {str(k): str(v) for k, v in derived.items()}
    for col, expr in derived.items():
        if col in taken or col in metrics:
            raise s.error(f"derived.{col}", "this column name is taken")
        try:
            evaluate(expr, dict.fromkeys(metrics, 1.0))
        except ValueError as exc:
            raise s.error(f"derived.{col}", str(exc)) from None
    criterion: dict[str, Any] = {}
    if s.has("criterion"):
        cs = s.section("criterion")
        col = cs.string("column", choices=[*metrics, *derived])
        criterion = {"column": col, "label": cs.string("label", col)}
        for bound in ("min", "max", "abs_max"):
            if cs.has(bound):
                criterion[bound] = cs.number(bound)
        if not set(criterion) & {"min", "max", "abs_max"}:
            raise cs.error("max", "a criterion needs min, max or abs_max")
        cs.done()
    figures = []
    for fs in s.sections("figures", []):
        fig = {"kind": fs.string("kind", choices=["line", "heatmap", "histogram"]),
               "value": fs.string("value", choices=[*metrics, *derived]),
               "title": fs.string("title", "")}
        for k in ("x", "y", "facet"):
            if fs.has(k):
                fig[k] = fs.string(k, choices=[a.key for a in axes])
        if fs.has("prediction"):
            fig["prediction"] = fs.string("prediction", choices=[*metrics, *derived])
        fig["band"] = fs.number("band", 0.0, min=0.0)  # a tolerance drawn around the prediction
        fig["logx"] = fs.boolean("logx", False)
        only = fs.raw("only", {}) or {}
        if not isinstance(only, dict) or any(k not in [a.key for a in axes] for k in only):
            raise fs.error("only", f"expected a mapping of varied keys to one of their values, got {only!r}")
        fig["only"] = dict(only)
        if fig["kind"] == "line" and "x" not in fig:
            raise fs.error("x", "a line figure needs x (a varied key)")
        if fig["kind"] == "heatmap" and ("x" not in fig or "y" not in fig):
            raise fs.error("x" if "x" not in fig else "y", "a heatmap needs x and y (varied keys)")
        fs.done()
        figures.append(fig)
    s.done()
    sweep = Sweep(name=Path(path).stem, file=str(path), description=description, scenario=scenario,
                  scenario_file=str(scenario_file), base=base, axes=axes, method=method, runs=runs, seed=seed,
                  metrics=metrics, fixed=fixed, derived=derived, criterion=criterion, figures=figures, raw=s.data)
    try:
        load_scenario(scenario_file, data=base)
    except ConfigError as exc:
        raise s.error("scenario", str(exc)) from None
    for key, v in fixed.items():
        try:
            load_scenario(scenario_file, {key: v}, data=base)
        except ConfigError as exc:
            raise s.error(f"set.{key}", f"= {v!r}: {exc}") from None
    for a in axes:  # each value alone on the base (with set): the error names the key and the value
        for v in a.extremes():
            try:
                load_scenario(scenario_file, {**fixed, a.key: v}, data=base)
            except ConfigError as exc:
                raise vs.error(a.key, f"= {v!r}: {exc}") from None
    if probe:
        check_metrics(sweep)
    return sweep


def check_metrics(sweep: Sweep) -> None:
    """Every metric is a value in a run's metrics.json: a run of the base scenario cut to PROBE_DURATION
    says, or the whole base scenario where the short one cannot say (its experiment fails on so little
    data, or the key is missing from it)."""
    duration = float(sweep.fixed.get("duration", sweep.base.get("duration", PROBE_DURATION)))
    short = {**sweep.fixed, "duration": min(duration, PROBE_DURATION)}
    missing: tuple[str, str] | None = None
    for overrides in (short, dict(sweep.fixed)):
        try:
            metrics = run_metrics(sweep.scenario_file, sweep.base, overrides)
        except Exception as exc:
            if "duration" not in overrides or overrides["duration"] == duration:
                raise ConfigError(f"the base scenario does not run: {type(exc).__name__}: {exc}",
                                  file=sweep.file, key="scenario") from None
            continue
        missing = None
        for col, mpath in sweep.metrics.items():
            try:
                metric_value(metrics, mpath)
            except KeyError as exc:
                missing = (col, str(exc.args[0]))
                break
        if missing is None:
            return
    assert missing is not None
    raise ConfigError(f"no run produces it: {missing[1]}", file=sweep.file, key=f"metrics.{missing[0]}")


# --- one run ---------------------------------------------------------------------------------------

class _Trace:
    """core_loop's observe: every step's numbers, as the bag would hold them."""

    def __init__(self) -> None:
        self.rows: list[tuple[Any, ...]] = []
        self.labels: list[str] = []

    def __call__(self, o, sampled, contact_w, tau, labels, values) -> None:
        self.labels = list(labels)
        self.rows.append((o.t_ns, np.array(o.q), np.array(o.qd), np.array(o.effort), np.array(o.ee_position),
                          np.array(o.ee_wrench), {k: tuple(np.array(x) for x in v) for k, v in sampled.items()},
                          None if contact_w is None else np.array(contact_w), np.array(tau), np.array(values)))

    def run_data(self, joint_names: list[str]):
        """rpr_sim.tools.report.RunData of the trace (what load_run reads from the bag of the same run)."""
        from rpr_sim.tools.report import RunData, Series

        rows = self.rows
        t = np.array([r[0] for r in rows], dtype=np.int64) / 1e9

        def col(i: int) -> np.ndarray:
            return np.array([r[i] for r in rows], dtype=float)

        def ref(kind: str, i: int) -> np.ndarray | None:
            return np.array([r[6][kind][i] for r in rows], dtype=float) if kind in rows[0][6] else None

        force = ref("force", 0)
        d = RunData(t=t, q=col(1), qd=col(2), effort=col(3), joint_names=list(joint_names), ee=col(4),
                    joint_ref=ref("joint", 0), joint_ref_vel=ref("joint", 1), cart_ref=ref("cartesian", 0),
                    force_ref=None if force is None else force[:, :3], ee_wrench=col(5),
                    contact_wrench=None if rows[0][7] is None else col(7), command=col(8))
        if self.labels:
            d.controller = Series(t=t, values=col(9).reshape(len(rows), len(self.labels)), labels=self.labels)
        return d


def run_metrics(scenario_file: str, base: Mapping[str, Any], overrides: Mapping[str, Any], *,
                bag_dir: str | Path | None = None) -> dict[str, Any]:
    """One run through core_loop and its metrics.json content (rpr_sim.tools.report.compute_metrics and
    the scenario's experiment), from the steps in memory, or with ``bag_dir`` from the bag written there
    (rpr-run --in-process does the same)."""
    from rpr_sim.tools import core_loop, report
    from rpr_sim.tools.scenario import load_scenario

    sc = load_scenario(scenario_file, overrides, data=base)
    trace = None if bag_dir is not None else _Trace()
    res = core_loop.run(sc, bag_dir, observe=trace)
    if bag_dir is not None:
        data = report.load_run(bag_dir)
    else:
        from rpr_sim.model import load_robot

        data = trace.run_data(load_robot(sc.robot).joint_names)
    m = report.compute_metrics(data, sc.metrics["settle_tolerance"], sc.metrics["steady_state_window"])
    m.update({"wall_time": res.wall_time, "real_time_factor": res.real_time_factor, "mode": "in-process",
              "scenario": sc.name})
    if sc.metrics.get("experiment"):
        from rpr_sim.tools.experiments import compute

        m["experiment"] = compute(sc.metrics["experiment"], data, sc, sc.metrics.get("options", {}))
    return m


def graph_metrics(scenario_file: str, base: Mapping[str, Any], overrides: Mapping[str, Any], out: Path,
                  keep_bag: bool) -> dict[str, Any]:
    """One run on the node graph, its metrics.json as rpr-run writes it. rpr-run runs as a process of its
    own (it claims a free ROS domain, starts and stops the nodes, and handles signals, which a Dask
    worker's task thread cannot)."""
    import shutil
    import subprocess

    import yaml

    from rpr_sim.tools.runner import find_executable
    from rpr_sim.tools.scenario import apply_overrides

    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{Path(scenario_file).stem}.yaml"
    path.write_text(yaml.safe_dump(apply_overrides(base, overrides), sort_keys=False))
    r = subprocess.run([find_executable("rpr-run"), str(path), "--out", str(out), "--no-figures", "--placement", "off"],
                       capture_output=True, text=True, stdin=subprocess.DEVNULL)
    (out / "rpr-run.log").write_text(r.stdout + r.stderr)
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or [f"exit code {r.returncode}"])[-1]
        raise RunFailed(f"rpr-run exited with {r.returncode}: {last}")
    metrics = json.loads((out / "metrics.json").read_text())
    if not keep_bag:
        shutil.rmtree(out / "bag", ignore_errors=True)
    return metrics


def run_points(tasks: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """A Dask task of several runs, one after the other: their rows, in order."""
    return [run_point(t) for t in tasks]


#: a Dask task costs the scheduler, the client and the worker about 10 ms (a core_loop run of 5 s of sim
#: time takes 0.25 s): in-process runs go several to a task, at most MAX_RUNS_PER_TASK (a stop or a lost
#: worker loses no more than that), fewer towards the end so that the workers finish together
GUIDED_SHARE = 2  # a task takes at most 1 / (GUIDED_SHARE * workers) of the runs left
MAX_RUNS_PER_TASK = 8


def task_sizes(runs: int, workers: int, graph: bool, runs_per_task: int | None = None) -> list[int]:
    """How many runs each Dask task carries, in submission order (Dask runs them about in that order).
    ``runs_per_task``: that many each (the last takes the rest). On the node graph one each (a run takes
    seconds). Else guided: each task gets the runs left over GUIDED_SHARE tasks a worker, between 1
    and MAX_RUNS_PER_TASK, so the last tasks are single runs and no worker waits on another's long task."""
    if graph and runs_per_task is None:
        runs_per_task = 1
    sizes: list[int] = []
    left = runs
    while left > 0:
        n = runs_per_task or max(1, min(MAX_RUNS_PER_TASK, math.ceil(left / (GUIDED_SHARE * max(1, workers)))))
        n = min(n, left)
        sizes.append(n)
        left -= n
    return sizes


def import_run_code() -> int:
    """Import what a run needs (on a worker: its first run then costs no more than the others); the pid."""
    from rpr_sim.tools import core_loop, experiments, report  # noqa: F401

    return os.getpid()


#: s to wait for a first worker on a cluster that has none yet
WORKER_WAIT_S = 30.0


def warm_workers(client) -> int:
    """Import rpr_arm's run code on every worker of ``client`` (a worker without rpr_arm fails here, before
    any run, with one line); return how many workers (threads) run tasks."""
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except TimeoutError:
        raise RunFailed(f"the Dask cluster has no worker (waited {WORKER_WAIT_S:g} s)") from None
    try:
        client.run(import_run_code)
    except ImportError as exc:
        raise RunFailed(f"a Dask worker cannot import rpr_arm: {exc} (install rpr_arm on every worker)") from None
    return sum(client.nthreads().values())


def run_point(task: Mapping[str, Any]) -> dict[str, Any]:
    """A Dask task: one run of a sweep and its table row. Everything the run needs is in ``task`` (the
    base scenario's mapping, not its file: a remote worker need not have it). A run that raises is a row
    with status error and the exception's first line; it is never retried."""
    t0 = time.perf_counter()
    row: dict[str, Any] = {"run": task["run"], **task["values"]}
    try:
        out = Path(task["out"]) / "runs" / f"{task['run']:05d}" if task.get("out") else None
        overrides = {**task.get("fixed", {}), **task["values"]}
        if task.get("graph"):
            m = graph_metrics(task["scenario_file"], task["base"], overrides, out, task.get("bags", False))
        else:
            bag = None
            if task.get("bags"):
                out.mkdir(parents=True, exist_ok=True)
                bag = out / "bag"
                if bag.exists():
                    import shutil

                    shutil.rmtree(bag)
            m = run_metrics(task["scenario_file"], task["base"], overrides, bag_dir=bag)
        row["run_time"] = m.get("wall_time", math.nan)  # the run's own (core_loop's); not a column: for bench
        for col, mpath in task["metrics"].items():
            row[col] = metric_value(m, mpath)
        row.update({"status": STATUS_OK, "error": ""})
    except Exception as exc:
        line = (str(exc).splitlines() or [""])[0]
        row.update({"status": STATUS_ERROR, "error": f"{type(exc).__name__}: {line}"})
        if os.environ.get("RPR_SWEEP_TRACEBACK"):
            traceback.print_exc()
    for col, expr in task.get("derived", {}).items():
        row[col] = derive(expr, row, task["metrics"])
    row["wall_time"] = time.perf_counter() - t0
    return row


def derive(expr: str, row: Mapping[str, Any], metrics: Mapping[str, str]) -> float:
    """A derived column: the expression of the row's metric columns (NaN where one is missing or not a number)."""
    try:
        return evaluate(expr, {c: float(row[c]) for c in metrics})
    except (KeyError, TypeError, ValueError):
        return math.nan


# --- the table -------------------------------------------------------------------------------------

def _cell(v: Any) -> str:
    if isinstance(v, float):
        return repr(v)  # round-trips exactly: a resumed table equals an uninterrupted one, value for value
    if isinstance(v, bool) or v is None or isinstance(v, int | str):
        return "" if v is None else str(v)
    return json.dumps(v)


def parse_cell(text: str) -> Any:
    """A table cell as a value: int, float (nan, inf), or the text."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


class Table:
    """<out>/table.csv: a header, then a row per finished run, appended and flushed as it arrives."""

    def __init__(self, path: Path, columns: Sequence[str]):
        self.path, self.columns = path, list(columns)
        self._file: io.TextIOBase | None = None

    def read(self) -> dict[int, dict[str, str]]:
        """The rows already there, by run (a last line cut off by a kill is dropped, and cut from the file)."""
        if not self.path.exists():
            return {}
        text = self.path.read_text()
        if text and not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]
            self.path.write_text(text)
        rows = list(csv.DictReader(io.StringIO(text)))
        if rows and list(rows[0]) != self.columns:
            raise ConfigError(f"{self.path}: its columns differ from the sweep's", key="--resume")
        return {int(r["run"]): r for r in rows}

    def open(self, fresh: bool) -> None:
        new = fresh or not self.path.exists() or self.path.stat().st_size == 0
        self._file = open(self.path, "w" if new else "a", newline="")
        if new:
            csv.writer(self._file).writerow(self.columns)
            self._file.flush()

    def append(self, row: Mapping[str, Any]) -> None:
        assert self._file is not None
        csv.writer(self._file).writerow([_cell(row.get(c)) for c in self.columns])
        self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def sort(self) -> None:
        """Rewrite the table in run order (atomically: a stop now leaves the old one)."""
        rows = sorted(self.read().values(), key=lambda r: int(r["run"]))
        tmp = self.path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, self.columns)
            w.writeheader()
            w.writerows(rows)
        os.replace(tmp, self.path)


def read_table(path: str | Path) -> list[dict[str, Any]]:
    """A sweep's table as rows of values (parse_cell), in file order."""
    with open(path, newline="") as f:
        return [{k: parse_cell(v) for k, v in r.items()} for r in csv.DictReader(f)]


# --- the engine ------------------------------------------------------------------------------------

@dataclass
class Outcome:
    runs: int
    ran: int  # in this invocation
    ok: int
    errors: int
    wall: float
    run_time: float  # the runs' own wall time, summed (this invocation)
    table: Path
    criterion_share: float | None = None
    figures: list[Path] = field(default_factory=list)
    startup: float = 0.0  # s to import Dask, start the local cluster (or reach the scheduler) and warm the workers
    shutdown: float = 0.0  # s to close the client and stop the local cluster


def tasks_of(sweep: Sweep, out: Path | None, *, graph: bool = False, bags: bool = False) -> list[dict[str, Any]]:
    return [{"run": i, "values": v, "fixed": sweep.fixed, "scenario_file": sweep.scenario_file, "base": sweep.base,
             "metrics": sweep.metrics, "derived": sweep.derived, "graph": graph, "bags": bags,
             "out": str(out) if out is not None else ""}
            for i, v in enumerate(sweep.points())]


#: the local cluster's Dask settings. A worker's event loop shares the GIL with the thread that runs the
#: runs, so each of its wake-ups stalls a run: at Dask's defaults (a stack-sampling profiler every 10 ms,
#: for a dashboard this cluster does not serve; the loop's tick every 20 ms; the memory and system
#: monitors every 100 and 500 ms) the loop took 11 % of a core. With these it takes under 2 % (bench
#: section 10). A cluster of --scheduler keeps its own settings.
LOCAL_CLUSTER_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                        "distributed.worker.memory.monitor-interval": "1s",
                        "distributed.admin.system-monitor.interval": "2s"}


#: how the local cluster's worker processes start. fork: a copy of this process, which has imported
#: Dask and rpr_arm's run code already (the cluster starts and stops in 0.15 s); spawn: a fresh
#: interpreter that imports them (1.1-1.2 s; Dask's default). Each sweep pays it once (bench section 10).
START_METHODS = ("fork", "spawn")
DEFAULT_START_METHOD = "fork" if sys.platform == "linux" else "spawn"


def _client(workers: int, scheduler: str | None, start_method: str = DEFAULT_START_METHOD):
    """A dask.distributed Client: on the cluster at ``scheduler``, or on a LocalCluster of ``workers``
    processes of one thread each (a run holds the GIL: threads would not run in parallel), started by
    ``start_method`` (START_METHODS). The scheduler's HTTP routes (health; the dashboard needs bokeh,
    not installed) go to a free port on loopback: by default they would take 8787, or warn when another
    cluster has it."""
    import logging

    import dask
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="20s"), None
        except OSError as exc:
            raise RunFailed(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    if start_method not in START_METHODS:
        raise ConfigError(f"start method {start_method!r}: one of {', '.join(START_METHODS)}", key="--start-method")
    if start_method == "fork":
        import_run_code()  # the forked workers have it, and their first run costs no more than the others
    with dask.config.set({**LOCAL_CLUSTER_CONFIG, "distributed.worker.multiprocessing-method": start_method}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
    return Client(cluster), cluster


def run_sweep(sweep: Sweep, out: Path, *, workers: int = 2, scheduler: str | None = None, resume: bool = False,
              fresh: bool = False, graph: bool = False, bags: bool = False, quiet: bool = False,
              figures: bool = True, runs_per_task: int | None = None,
              start_method: str = DEFAULT_START_METHOD) -> Outcome:
    """Run the sweep's missing runs on Dask, each row into <out>/table.csv as it finishes; then sort the
    table, draw the figures and return the outcome. ``runs_per_task``: runs a Dask task carries (default:
    task_sizes's guided sizes); ``start_method``: how a local cluster's workers start (START_METHODS)."""
    out.mkdir(parents=True, exist_ok=True)
    table = Table(out / TABLE, sweep.columns)
    state = out / STATE
    fp = sweep.fingerprint()
    if table.path.exists() and not fresh:
        if not resume:
            raise ConfigError(f"{table.path} exists: --resume to run what it lacks, --fresh to start over, or "
                              f"another --out", key="--out")
        old = json.loads(state.read_text()).get("fingerprint") if state.exists() else None
        if old != fp:
            raise ConfigError(f"{out} holds another sweep (the sweep file, its base scenario or its points changed):"
                              " --fresh to start over, or another --out", key="--resume")
    state.write_text(json.dumps({"sweep": sweep.name, "file": sweep.file, "fingerprint": fp,
                                 "runs": len(sweep.points())}, indent=1) + "\n")
    t_start = time.monotonic()  # the start, once a sweep: Dask's import, the cluster, the workers' imports
    from dask.distributed import as_completed  # after the checks: its import takes a second or more
    from tqdm import tqdm

    from rpr_sim.tools.runner import bar_options

    done = {} if fresh else table.read()
    todo = [t for t in tasks_of(sweep, out, graph=graph, bags=bags) if t["run"] not in done]
    total = len(done) + len(todo)
    t0 = time.monotonic()
    ok = errors = 0
    run_time = 0.0
    pace = {**bar_options(), "mininterval": 0.0} if total <= 50 else bar_options()  # a short sweep: every run
    bar = None if quiet else tqdm(total=total, initial=len(done), desc=f"rpr-sweep {sweep.name}", unit="run",
                                  smoothing=0.0, **pace)
    table.open(fresh)
    client = cluster = None
    startup = 0.0
    try:
        if todo:
            client, cluster = _client(workers, scheduler, start_method)
            from distributed import KilledWorker

            n_workers = warm_workers(client)
            startup = time.monotonic() - t_start
            sizes = task_sizes(len(todo), n_workers, graph, runs_per_task)
            prefix = f"rpr-sweep-{sweep.name}-{fp[:8]}"
            by_key: dict[str, tuple[list[dict[str, Any]], int]] = {}

            def submit(chunk: list[dict[str, Any]], attempt: int, suffix: str = ""):
                fut = client.submit(run_points, chunk, key=f"{prefix}-{chunk[0]['run']}x{len(chunk)}{suffix}",
                                    pure=False)
                by_key[fut.key] = (chunk, attempt)
                return fut

            starts = list(itertools.accumulate(sizes, initial=0))
            pending = as_completed([submit(todo[a:b], 0) for a, b in itertools.pairwise(starts)])
            for fut in pending:
                chunk, attempt = by_key.pop(fut.key)
                try:
                    rows = fut.result()
                except KilledWorker as exc:  # a run killed its worker allowed-failures times
                    if len(chunk) > 1:  # which one: each again on its own, so only that run is an error row
                        for t in chunk:
                            pending.add(submit([t], attempt, "-alone"))
                        fut.release()
                        continue
                    rows = [_error_row(chunk[0], exc)]
                except Exception as exc:  # its result was lost with a worker that died after it: run it again
                    if attempt >= LOST_RESULT_RETRIES:
                        rows = [_error_row(t, exc) for t in chunk]
                    else:
                        pending.add(submit(chunk, attempt + 1, f"-again{attempt + 1}"))
                        fut.release()
                        continue
                fut.release()
                for row in rows:
                    table.append(row)
                    ok += row["status"] == STATUS_OK
                    errors += row["status"] != STATUS_OK
                    run_time += row["wall_time"] if math.isfinite(row["wall_time"]) else 0.0
                if bar is not None:
                    bar.set_postfix_str(f"{errors} error{'s' if errors != 1 else ''}", refresh=False)
                    bar.update(len(rows))
    finally:
        t_close = time.monotonic()
        with hold_stop_signals():  # the workers stop and the table closes even on a second Ctrl-C
            table.close()
            if bar is not None:
                bar.close()
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
        shutdown = time.monotonic() - t_close
    table.sort()
    rows = read_table(table.path)
    outcome = Outcome(runs=len(rows), ran=len(todo), ok=sum(r["status"] == STATUS_OK for r in rows),
                      errors=sum(r["status"] != STATUS_OK for r in rows), wall=time.monotonic() - t0,
                      run_time=run_time, table=table.path, criterion_share=criterion_share(sweep, rows),
                      startup=startup, shutdown=shutdown)
    if figures and rows:
        from rpr_sim.tools.sweep_figures import draw  # matplotlib: only when drawn

        outcome.figures = draw(sweep, rows, out / "figures")
    return outcome


#: how many times a run whose finished result was lost with its worker is run again (run_point itself
#: never raises: a run that fails is a row with its error)
LOST_RESULT_RETRIES = 3


def _error_row(t: Mapping[str, Any], exc: BaseException) -> dict[str, Any]:
    return {"run": t["run"], **t["values"], "status": STATUS_ERROR,
            "error": f"{type(exc).__name__}: {(str(exc).splitlines() or [''])[0]}", "wall_time": math.nan}


def criterion_share(sweep: Sweep, rows: Sequence[Mapping[str, Any]]) -> float | None:
    """The share of the runs (errors count as not meeting it) that meet the sweep's criterion."""
    if not sweep.criterion or not rows:
        return None
    return sum(meets(sweep.criterion, r.get(sweep.criterion["column"])) for r in rows) / len(rows)


def summary(sweep: Sweep, outcome: Outcome) -> str:
    lines = [f"rpr-sweep {sweep.name}: {outcome.runs} runs ({outcome.ok} ok, {outcome.errors} error"
             f"{'s' if outcome.errors != 1 else ''}); this call ran {outcome.ran} in {outcome.wall:.1f} s"
             + (f" ({outcome.run_time / outcome.ran:.2f} s a run in its worker)" if outcome.ran else "")]
    rows = read_table(outcome.table)
    for col in [*sweep.metrics, *sweep.derived]:
        vals = np.array([r[col] for r in rows if isinstance(r.get(col), int | float)], dtype=float)
        vals = vals[np.isfinite(vals)]
        if vals.size:
            lines.append(f"  {col}: min {vals.min():.4g}, median {np.median(vals):.4g}, max {vals.max():.4g}")
    if outcome.criterion_share is not None:
        c = sweep.criterion
        bounds = ", ".join(f"{k} {c[k]:g}" for k in ("min", "max", "abs_max") if k in c)
        lines.append(f"  criterion {c['label']} ({c['column']} {bounds}): met by {outcome.criterion_share:.1%} of "
                     f"the runs")
    bad = [r for r in rows if r["status"] != STATUS_OK][:3]
    lines += [f"  run {r['run']} failed: {r['error']}" for r in bad]
    lines.append(f"table:   {outcome.table}")
    if outcome.figures:
        lines.append(f"figures: {', '.join(str(p) for p in outcome.figures)}")
    return "\n".join(lines)


# --- the command -----------------------------------------------------------------------------------

def _main(argv: Sequence[str] | None) -> int:
    p = parser("rpr-sweep", __doc__.strip().splitlines()[0], EPILOG)
    p.add_argument("sweep", help="sweep name (config/sweeps) or YAML path")
    p.add_argument("--out", type=Path, help="output directory (default runs/<sweep>)")
    engine = p.add_mutually_exclusive_group()
    engine.add_argument("--workers", type=int,
                        help="worker processes of the local Dask cluster (default 2)")
    engine.add_argument("--scheduler", metavar="ADDRESS",
                        help="run on the Dask cluster of this scheduler (tcp://host:port); its workers need rpr_arm")
    p.add_argument("--resume", action="store_true", help="keep the table's rows and run only the missing runs")
    p.add_argument("--fresh", action="store_true", help="start over: replace the table of --out")
    p.add_argument("--graph", action="store_true",
                   help="run each on the node graph (rpr-run, its own ROS domain) instead of in-process")
    p.add_argument("--bags", action="store_true", help="keep each run's bag in <out>/runs/<run>/bag")
    p.add_argument("--start-method", choices=START_METHODS,
                   help="how the local cluster's worker processes start: fork (a copy of rpr-sweep, which has "
                        "imported Dask and the run code: 0.15 s) or spawn (fresh interpreters that import them: "
                        f"about 1 s; Dask's default). Default {DEFAULT_START_METHOD}; not with --scheduler")
    p.add_argument("--runs-per-task", type=int, metavar="N",
                   help=f"runs a Dask task carries (default: the runs left over {GUIDED_SHARE} tasks a worker, "
                        f"between 1 and {MAX_RUNS_PER_TASK}, so the last tasks are single runs; 1 with --graph)")
    p.add_argument("--no-figures", action="store_true", help="write the table, skip the figures")
    p.add_argument("--dry-run", action="store_true", help="validate, print the runs, run nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    if a.workers is not None and a.workers < 1:
        p.error("--workers must be >= 1")
    workers = 2 if a.workers is None else a.workers
    if a.runs_per_task is not None and a.runs_per_task < 1:
        p.error("--runs-per-task must be >= 1")
    if a.start_method is not None and a.scheduler:
        p.error("--start-method starts a local cluster's workers: not with --scheduler (its workers run already)")
    if a.resume and a.fresh:
        p.error("--resume keeps the table, --fresh replaces it: give one")
    sweep = load_sweep(a.sweep)
    out = a.out or Path("runs") / sweep.name
    if a.dry_run:
        points = sweep.points()
        print(f"{sweep.name}: {len(points)} runs of {sweep.scenario} ({sweep.method}), columns: "
              f"{', '.join(sweep.columns)}")
        for i, pt in enumerate(points):
            print(f"{i:5d}  " + "  ".join(f"{k}={v!r}" for k, v in pt.items()))
        return EXIT_OK
    outcome = run_sweep(sweep, out, workers=workers, scheduler=a.scheduler, resume=a.resume, fresh=a.fresh,
                        graph=a.graph, bags=a.bags, quiet=a.quiet, figures=not a.no_figures,
                        runs_per_task=a.runs_per_task, start_method=a.start_method or DEFAULT_START_METHOD)
    print(summary(sweep, outcome))
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> None:
    sys.exit(run_cli("rpr-sweep", _main, argv))


if __name__ == "__main__":
    main()
