"""python -m bench: every benchmark, side by side in one run, one table, bench/results.json.

    python -m bench                       # everything (make bench): about 22 minutes on 2 shared cores
    python -m bench --only core,model     # some sections (of: core, graph, realtime, model, scaling, bag, wait,
                                          # figures, play, sweep)
    python -m bench --quick               # a smoke run: short horizons, one repeat (numbers not comparable)

Sections (the issue's targets): 1 core_loop against Drake, Robotics Toolbox and a lean Pinocchio loop;
2 the node graph against a minimal rclpy lockstep ceiling; 3 realtime mode; 4 RobotModel call overhead;
5 scaling with physics sub-steps and ``rpr-run --all --jobs``; 6 rpr_interfaces.bag's own MCAP writer and the
codec's CDR encoders against mcap's Writer and mcap_ros2's Writer on the messages of one run (bench.bag_writer);
7 the time a user waits: the whole command, enter to figures, in phases, on the graph and in-process, and
rpr-report's reading against rosbags (bench.wait); 8 ``make figures``: ``rpr-run --all`` end to end, on the
graph and in-process, with the phase totals; 9 rpr-play's pacing at --rate 1, 2 and 0 (bench.play);
10 rpr-sweep's Dask engine: a sweep serial, on one worker and on two (bench.sweeps).
Each section runs in a child process bounded by SECTION_BOUNDS_S (bench.bounded): one that hangs is
killed with everything it started and is a MISS with the reason, and a failed run is a MISS too. The
machine's state (its cross-CPU wake-up cost) is measured first and printed next to the ratios; targets
that depend on it are marked [state]. A miss is reported as MISS, never hidden; the exit code is 0 when
every section ran (misses included) and 1 when one of them crashed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
import traceback
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from bench import REPO, bag_completeness, loadavg, machine_info, machine_line, scenario_copy

SCENARIO = "bench_inverse_dynamics"
SECTIONS = ("core", "graph", "realtime", "model", "scaling", "bag", "wait", "figures", "play", "sweep")
#: graph vs ceiling: how many back-to-back pairs the ratio is the median of (pair ratios spread 0.63-0.92x
#: on this VM; with five, one or two pairs split by a busy moment cannot decide the median)
GRAPH_PAIRS = 5
#: bag writers: interleaved repetitions (the order reversed every other one) the ratios are the median of
BAG_REPEATS = 5

TARGETS = {"core_vs_drake": 1.0, "core_vs_lean": 0.5, "core_rec_vs_drake": 0.5, "graph_vs_ceiling": 0.75,
           "graph_rtf": 1.5, "deadline_miss_fraction": 0.01, "latency_p99_ms": 2.0, "realtime_series_hung": 0,
           "bag_container_vs_mcap": 1.5, "bag_steps_vs_mcap": 1.5, "bag_dicts_vs_mcap_ros2": 1.5,
           # 7, the time a user waits (bench.wait)
           "wait_graph_stepping_share": 0.70, "wait_graph_whole_vs_sim": 1.5, "wait_in_process_whole_vs_loop": 3.0,
           "wait_start_s": 1.5, "wait_stop_s": 1.0, "wait_report_s": 2.0, "wait_read_vs_rosbags": 5.0,
           # 8, make figures: rpr-run --all end to end
           "figures_graph_whole_vs_sim": 1.5,
           # 9, rpr-play
           "play_rate2_vs_recorded": 0.5,
           # 10, rpr-sweep (bench.sweeps)
           "sweep_speedup_2_workers": 1.7, "sweep_overhead_vs_core_loop": 0.20}

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.setdefault("MPLBACKEND", "Agg")


# ------------------------------------------------------------------------------------------------ table

class Table:
    COLUMNS = ("#", "measurement", "ours", "reference", "ratio", "target", "result", "notes")

    def __init__(self):
        self.rows: list[dict[str, str]] = []

    def add(self, section: str, name: str, ours: str = "", ref: str = "", ratio: str = "", target: str = "",
            result: str = "", notes: str = "", state: bool = False) -> None:
        """``state``: the target depends on the machine's state (its cross-CPU wake-up cost): marked [state]."""
        if state:
            target += " [state]"
        self.rows.append(dict(zip(self.COLUMNS, (section, name, ours, ref, ratio, target, result, notes),
                                  strict=True)))

    def render(self) -> str:
        widths = {c: max(len(c), *(len(r[c]) for r in self.rows)) if self.rows else len(c) for c in self.COLUMNS}
        widths["notes"] = min(widths["notes"], 200)

        def line(cells: dict[str, str]) -> str:
            return "| " + " | ".join(cells[c].ljust(widths[c]) for c in self.COLUMNS) + " |"

        out = [line({c: c for c in self.COLUMNS}), "|" + "|".join("-" * (widths[c] + 2) for c in self.COLUMNS) + "|"]
        out += [line(r) for r in self.rows]
        return "\n".join(out)

    def misses(self) -> list[dict[str, str]]:
        return [r for r in self.rows if r["result"] == "MISS"]


def _x(v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.2f}x"


def _n(v: float | None, digits: int = 0) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:,.{digits}f}"


def _e(v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.2e}"


def _verdict(ok: bool | None) -> str:
    return "-" if ok is None else ("ok" if ok else "MISS")


# ------------------------------------------------------------------------------------------------ 1 core

def _median(xs: list[float]) -> float:
    return float(np.median(xs)) if xs else float("nan")


def _exact_error(spec, n: int) -> np.ndarray:
    """q̃(t_k) of the ideal continuous closed loop (eq 3.3) from q̃(0), q̃̇(0): what a perfect run follows."""
    from rpr_controllers.error_dynamics import error_ode_solution

    t = np.arange(n) * spec.dt
    q_d, qd_d, _ = spec.reference(0.0)
    e, _ = error_ode_solution(t, q_d - spec.q0, qd_d - spec.qd0, spec.KP, spec.KD)
    return e


def _profile_core_child(mode: str, seconds: float) -> int:
    """--profile-core: run core_loop over and over for ``seconds`` (py-spy attaches from outside)."""
    import tempfile

    from rpr_sim.tools import core_loop
    from rpr_sim.tools.scenario import load_scenario

    sc = load_scenario(SCENARIO)
    core_loop.run(sc, None, record=False)  # warm
    print("ready", flush=True)
    end = time.monotonic() + seconds
    with tempfile.TemporaryDirectory() as tmp:
        i = 0
        while time.monotonic() < end:
            core_loop.run(sc, Path(tmp) / f"bag{i}" if mode == "on" else None, record=mode == "on")
            i += 1
    return 0


def profile_core(mode: str, work: Path, seconds: float = 4.0) -> dict[str, Any]:
    from bench.graph import _py_spy

    p = subprocess.Popen([sys.executable, "-m", "bench", "--profile-core", mode, "--seconds", str(seconds + 3)],
                         cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = p.stdout.readline()
        if "ready" not in line:
            return {"error": f"the profiled child did not start: {line.strip()}"}
        return _py_spy(p.pid, seconds, work / f"pyspy_core_{mode}.txt")
    finally:
        p.kill()
        p.wait()


def core_section(sc, work: Path, table: Table, repeats: int) -> dict[str, Any]:
    from bench.peers import PEERS, TITLES, TOLERANCE, BenchSpec, load_peer, tracking_error, validate
    from rpr_interfaces.bag import read_arrays
    from rpr_sim.model import load_robot
    from rpr_sim.tools import core_loop

    model = load_robot(sc.robot)
    spec = BenchSpec.from_scenario(sc)
    q_table = spec.reference_table()
    e_exact = _exact_error(spec, spec.steps + 1)
    res: dict[str, Any] = {"scenario": sc.name, "steps": spec.steps, "repeats": repeats, "peers": {}}
    peers = {}
    for name in PEERS:
        mod = load_peer(name)
        ok, why = mod.available()
        entry: dict[str, Any] = {"available": ok, "library": why}
        res["peers"][name] = entry
        if not ok:
            table.add("1", f"{TITLES[name]}: not installed", result="-", notes=why + "; compared without it")
            print(f"[bench] peer check {name}: not run ({why})", file=sys.stderr, flush=True)
            continue
        t0 = time.perf_counter()
        peer = mod.Peer(model)
        entry["build_s"] = time.perf_counter() - t0
        errs = validate(peer, model)
        if name == "drake" and max(errs.values()) > TOLERANCE and "URDF" in peer.how:
            entry["urdf_validation"] = errs
            entry["urdf_how"] = peer.how
            peer = mod.Peer(model, prefer_urdf=False)
            errs = validate(peer, model)
        entry["validation_max_abs"] = errs
        entry["valid"] = max(errs.values()) <= TOLERANCE
        entry["how"] = getattr(peer, "how", "")
        # the same-robot check of the independent peers runs here, not in make test (test_bench_peers)
        print(f"[bench] peer check {name}: same robot as ours {'ok' if entry['valid'] else 'INVALID'} "
              f"(max |dB|, |dg|, |d rnea| {max(errs.values()):.1e}, tol {TOLERANCE:.0e})", file=sys.stderr, flush=True)
        note = entry["how"] + ("; its URDF plant differed, see results.json" if "urdf_validation" in entry else "")
        table.add("1", f"same robot as ours: {TITLES[name]} (max |dB|, |dg|, |d rnea|, 20 states)",
                  "/".join(f"{v:.0e}" for v in errs.values()), f"tol {TOLERANCE:.0e}", "", f"<= {TOLERANCE:.0e}",
                  "ok" if entry["valid"] else "INVALID", note)
        if entry["valid"]:
            peers[name] = peer

    times: dict[str, list[float]] = {k: [] for k in ("core_off", "core_on", *peers, "drake_logged")}
    q_runs: dict[str, np.ndarray] = {}
    first_bag = None
    finals = []
    for r in range(repeats):  # interleaved: a busy moment of the machine hits every contender alike
        out = core_loop.run(sc, None, record=False)
        times["core_off"].append(out.steps / out.wall_time)
        finals.append(out.final_q)
        bag = work / f"core_bag_{r}"
        if bag.exists():
            shutil.rmtree(bag)
        out_on = core_loop.run(sc, bag)
        times["core_on"].append(out_on.steps / out_on.wall_time)
        if first_bag is None:
            first_bag = bag
        for name, peer in peers.items():
            run = peer.run(spec, log=False) if name == "drake" else peer.run(spec)
            times[name].append(run.steps_per_s)
            if name != "drake":
                q_runs.setdefault(name, run.q)
            else:
                res["peers"]["drake"]["setup_s"] = run.setup_time
                logged = peer.run(spec, log=True)
                times["drake_logged"].append(logged.steps_per_s)
                q_runs.setdefault("drake", logged.q)
    if "drake" not in peers:
        times.pop("drake_logged")
    js = read_arrays(first_bag, "/joint_states")
    q_ours = js["position"]
    res["bag_messages"] = len(q_ours)
    res["recording_off_on_same_final_q"] = bool(np.array_equal(finals[0], q_ours[-1]))
    rates = {k: _median(v) for k, v in times.items()}
    res["steps_per_s"] = rates
    res["steps_per_s_all"] = times

    def accuracy(q: np.ndarray) -> dict[str, Any]:
        err = tracking_error(q, q_table)
        dev = np.abs((q_table - q) - e_exact)
        err["max_dev_from_eq3_3"] = np.nanmax(dev, axis=0).tolist()
        return err

    res["tracking"] = {"ours": accuracy(q_ours)}
    for name, q in q_runs.items():
        res["tracking"][name] = accuracy(q)
        res["tracking"][name]["max_abs_diff_from_ours"] = np.nanmax(np.abs(q - q_ours), axis=0).tolist()

    def tnote(name: str) -> str:
        a, b = res["tracking"]["ours"], res["tracking"].get(name)
        if b is None:
            return ""
        return (f"max|q~| ours {max(a['max_abs']):.3e} vs {max(b['max_abs']):.3e}; "
                f"max|q~ - q~eq3.3| ours {max(a['max_dev_from_eq3_3']):.1e} vs {max(b['max_dev_from_eq3_3']):.1e}; "
                f"max|q - q_ours| {max(b['max_abs_diff_from_ours']):.1e}")

    off, on = rates["core_off"], rates["core_on"]
    res["ratios"] = {}
    if "drake" in peers:
        d = rates["drake"]
        res["ratios"]["core_vs_drake"] = off / d
        res["ratios"]["core_rec_vs_drake"] = on / d
        table.add("1", "core_loop steps/s, recording off vs Drake", _n(off), _n(d), _x(off / d),
                  f">= {TARGETS['core_vs_drake']:.1f}x", _verdict(off / d >= TARGETS["core_vs_drake"]), tnote("drake"))
        table.add("1", "core_loop steps/s, recording on (bag) vs Drake", _n(on), _n(d), _x(on / d),
                  f">= {TARGETS['core_rec_vs_drake']:.1f}x", _verdict(on / d >= TARGETS["core_rec_vs_drake"]),
                  f"bag of {res['bag_messages']} steps; Drake with a VectorLogSink every step: "
                  f"{_n(rates['drake_logged'])} steps/s")
    else:
        table.add("1", "core_loop vs Drake", _n(off), "-", "-", ">= 1.0x", "-", "pydrake is not available here")
    if "lean" in peers:
        lean = rates["lean"]
        res["ratios"]["core_vs_lean"] = off / lean
        table.add("1", "core_loop steps/s, recording off vs lean Pinocchio loop", _n(off), _n(lean), _x(off / lean),
                  f">= {TARGETS['core_vs_lean']:.1f}x", _verdict(off / lean >= TARGETS["core_vs_lean"]), tnote("lean"))
    if "rtb" in peers:
        rt = rates["rtb"]
        res["ratios"]["core_vs_rtb"] = off / rt
        table.add("1", "core_loop steps/s, recording off vs Robotics Toolbox (rne + accel)", _n(off), _n(rt),
                  _x(off / rt), "(info)", "-", tnote("rtb"))
    for mode in ("off", "on"):
        prof = profile_core(mode, work)
        res[f"profile_recording_{mode}"] = prof
        if "self" in prof:
            top = "; ".join(f"{f['pct']}% {f['frame']}" for f in prof["self"][:4])
            table.add("1", f"core_loop hot frames, recording {mode} (py-spy, self time)", "", "", "", "", "-", top)
    return res


# ------------------------------------------------------------------------------------------------ 2 graph

def graph_section(sc, work: Path, table: Table, profile_seconds: float, core_bag: Path | None) -> dict[str, Any]:
    from bench.graph import run_ceiling, run_node_graph
    from rpr_sim.tools.runner import graph_spec

    nodes = graph_spec(sc, work / "spec", "lockstep", record=True)
    procs = len(nodes)
    res: dict[str, Any] = {"processes": procs, "nodes": [n.name for n in nodes], "steps": sc.steps}
    # the responders: the graph's nodes besides the plant and the recorder (the ceiling places each as its node)
    placed_as = [n.exe for n in nodes if n.name not in ("plant", "recorder")]
    mirrored = sorted(placed_as) in (sorted(["trajectory", "controller"]),  # every law runs in `controller`
                                     sorted(["trajectory", "environment", "controller"]))
    # The ceiling under every --placement (auto: the control-loop stand-ins on one CPU under SCHED_BATCH;
    # pin: the same CPUs; off: the scheduler's), and the fastest of them is the ceiling. The traffic
    # diagnostics are placed as the graph is (auto).
    placements = ("auto", "pin", "off")
    variants = [f"minimal@{p}" for p in placements]
    if mirrored:
        variants += ["traffic@auto", "traffic_prefetch@auto"]
    runs: dict[str, list[dict[str, Any]]] = {v: [] for v in variants}

    def ceiling_run(v: str) -> dict[str, Any]:
        variant, _, placement = v.partition("@")
        return run_ceiling(variant, procs, sc.steps, work / "ceiling" / placement, placement=placement,
                           placed_as=placed_as, free_space=sc.free_space)

    for v in variants:  # before the graph run, and again after it: a busy moment shows as a spread
        runs[v].append(ceiling_run(v))
    graph = run_node_graph(sc, work / "graph", full_run=True)
    graph_off = run_node_graph(sc, work / "graph_off", full_run=False, placement="off")
    for v in variants:
        runs[v].append(ceiling_run(v))

    def rate_of(v: str) -> float | None:
        good = [c["steps_per_s"] for c in runs[v] if c.get("steps_per_s")]
        return float(np.mean(good)) if good else None

    best = max((f"minimal@{p}" for p in placements), key=lambda v: rate_of(v) or 0.0)
    # The target: graph and ceiling (at its fastest placement) in back-to-back pairs, in alternating order,
    # and the median of the pairs' ratios. This machine's speed drifts by up to 2x within a minute;
    # a pair shares its moment, and the median discards the pair a busy moment split.
    pairs = []
    for i in range(GRAPH_PAIRS):
        first_ceiling = i % 2 == 0
        c = ceiling_run(best) if first_ceiling else None
        g = run_node_graph(sc, work / f"graph_pair{i}", full_run=False)
        if c is None:
            c = ceiling_run(best)
        pairs.append({"graph": g, "ceiling": c, "order": "ceiling, graph" if first_ceiling else "graph, ceiling"})
    ceilings = runs[best] + [pr["ceiling"] for pr in pairs]
    runs["traffic"], runs["traffic_prefetch"] = runs.get("traffic@auto", []), runs.get("traffic_prefetch@auto", [])

    def mean_of(v: str) -> dict[str, Any] | None:
        if not runs.get(v):
            return None
        rates = [r["steps_per_s"] for r in runs[v] if r.get("steps_per_s")]
        out = dict(runs[v][0])
        out["steps_per_s"] = float(np.mean(rates)) if rates else None
        out["steps_per_s_runs"] = [r.get("steps_per_s") for r in runs[v]]
        out["lost"] = {k: n for r in runs[v] for k, n in r.get("lost", {}).items()}
        return out

    traffic, prefetch = mean_of("traffic"), mean_of("traffic_prefetch")
    prof = run_node_graph(sc, work / "graph_profile", full_run=False, profile_seconds=profile_seconds) \
        if profile_seconds > 0 else None
    res["ceiling_runs"] = ceilings
    res["ceiling_placement"] = best.partition("@")[2]
    res["ceiling_by_placement"] = {p: [c.get("steps_per_s") for c in runs[f"minimal@{p}"]] for p in placements}
    res["traffic"] = traffic
    res["traffic_prefetch"] = prefetch
    res["graph"] = graph
    res["graph_off"] = graph_off
    res["profile_run"] = prof
    good = [pr for pr in pairs if pr["graph"].get("steps_per_s") and pr["ceiling"].get("steps_per_s")]
    pair_ratios = [pr["graph"]["steps_per_s"] / pr["ceiling"]["steps_per_s"] for pr in good]
    res["pairs"] = [{"order": pr["order"], "graph_steps_per_s": pr["graph"].get("steps_per_s"),
                     "ceiling_steps_per_s": pr["ceiling"].get("steps_per_s"), "graph_ok": pr["graph"].get("ok"),
                     "graph_cpu_us_per_step": pr["graph"].get("cpu_us_per_step")} for pr in pairs]
    ratio = float(np.median(pair_ratios)) if len(good) == len(pairs) else None  # a failed run fails the row
    rate = float(np.median([pr["graph"]["steps_per_s"] for pr in good])) if good else None
    ceiling = float(np.median([pr["ceiling"]["steps_per_s"] for pr in good])) if good else None
    rtf = rate * sc.period if rate else None
    res["ceiling_steps_per_s"], res["graph_steps_per_s"], res["graph_rtf"] = ceiling, rate, rtf
    res["pair_ratios"] = pair_ratios
    res["ratio_vs_ceiling"] = ratio
    lost = {k: v for c in ceilings for k, v in c.get("lost", {}).items()}
    table.add("2", f"node graph lockstep steps/s vs minimal ping-pong ceiling ({procs} processes)", _n(rate),
              _n(ceiling), _x(ratio), f">= {TARGETS['graph_vs_ceiling']:.2f}x",
              _verdict(ratio is not None and ratio >= TARGETS["graph_vs_ceiling"]), state=True,
              notes=(f"the median of {len(pairs)} back-to-back pairs (graph, ceiling at its fastest placement), "
               f"ratios {', '.join(_x(x) for x in pair_ratios)}; graph "
               f"{', '.join(_n(pr['graph'].get('steps_per_s')) for pr in pairs)}, ceiling "
               f"{', '.join(_n(pr['ceiling'].get('steps_per_s')) for pr in pairs)} steps/s (medians shown); "
               f"steady rate (10-90% of the run, from /plant/diagnostics), "
               f"placed as rpr-run places it (--placement auto: plant and controller on one CPU under "
               f"SCHED_BATCH; the recorder, the trajectory and, under SCHED_FIFO, the environment on the other); "
               f"the ceiling's stand-ins placed as the nodes they stand in for; "
               f"ceiling: its fastest placement, {res['ceiling_placement']}; runs before/after by placement "
               + "; ".join(f"{p} {', '.join(_n(x) for x in xs)}" for p, xs in res["ceiling_by_placement"].items())
               + (f"; ceiling recorder LOST {lost}" if lost else "; ceiling recorder got every message")
               + ("" if graph.get("ok") else f"; graph run FAILED: {graph.get('error')}")
               + (f"; rpr-run's report step after the run failed: {graph['report_error']}"
                  if graph.get("report_error") else "")))
    table.add("2", "node graph real-time factor at 1 kHz (steady stepping)", _n(rtf, 2), "", "",
              f">= {TARGETS['graph_rtf']:.1f}", _verdict(rtf is not None and rtf >= TARGETS["graph_rtf"]), state=True,
              notes=f"the median graph run of the pairs; the full run (with its report step) {_n(graph.get('rtf'), 2)} "
              f"steady, end to end as rpr-run reports it (start-up and shutdown included): "
              f"{_n(graph.get('runner_rtf'), 2)} "
              f"in {_n(graph.get('runner_wall_s'), 1)} s")
    from bench import wakeup

    wake = res["wakeup"] = wakeup.measure()
    if "error" not in wake:
        same, across = wake["same_cpu"], wake["across_cpus"]
        table.add("2", "(diagnostic) wake-up cost: pipe ping-pong between two processes, across CPUs vs one CPU",
                  f"{across['round_trip_us']:.1f} us", f"{same['round_trip_us']:.1f} us",
                  _x(across["round_trip_us"] / same["round_trip_us"]), "(info)", "-",
                  f"the sender's CPU per round trip {across['parent_cpu_us']:.1f} vs {same['parent_cpu_us']:.1f} us; "
                  "why --placement keeps the lockstep plant-controller chain on one CPU (python -m bench.wakeup)")
    off_rate = graph_off.get("steps_per_s")
    table.add("2", "(diagnostic) node graph with --placement off (the scheduler places the processes)",
              _n(rate), _n(off_rate), _x(rate / off_rate if rate and off_rate else None), "(info)", "-",
              f"auto vs off; CPU us/step auto {_fmt_cpu(graph.get('cpu_us_per_step'))}; off "
              f"{_fmt_cpu(graph_off.get('cpu_us_per_step'))}"
              + ("" if graph_off.get("ok") else f"; the off run FAILED: {graph_off.get('error')}"))
    # every message in the bag
    bag = work / "graph" / "bag"
    bag_ok, note = None, ""
    if (bag / "metadata.yaml").exists():
        counts, published, missing = bag_completeness(bag, graph.get("summaries", {}))
        per_step = ("/clock", "/joint_states", "/effort_command")  # one per step, k = 0..N, at least these
        short = {t: counts.get(t, 0) for t in per_step if counts.get(t, 0) != sc.steps + 1}
        bag_ok = graph.get("ok", False) and not missing and not short
        res["bag"] = {"counts": counts, "published": published, "missing": missing}
        note = f"{sum(counts.values()):,} messages on {len(counts)} topics"
        if missing:
            note += f"; LOST (published, recorded) {missing}"
        if short:
            note += f"; expected {sc.steps + 1} on {short}"
        if core_bag is not None and (core_bag / "metadata.yaml").exists():
            from rpr_interfaces.bag import read_arrays

            a = read_arrays(bag, "/joint_states")
            b = read_arrays(core_bag, "/joint_states")
            same = a["position"].shape == b["position"].shape and np.array_equal(a["position"], b["position"]) \
                and np.array_equal(a["velocity"], b["velocity"])
            res["bag"]["joint_states_equal_core_loop"] = bool(same)
            note += ("; /joint_states bit-identical to core_loop's" if same
                     else "; /joint_states DIFFER from core_loop's")
    else:
        note = f"no bag: {graph.get('error')}"
    table.add("2", "every message in the bag (graph run)", "all" if bag_ok else "NOT all", "", "", "all",
              _verdict(bag_ok), note)
    if traffic and traffic.get("steps_per_s"):
        t = traffic["steps_per_s"]
        pub = {topic: us for role in traffic.get("publish_us", {}).values() for topic, us in role.items()}
        table.add("2", f"(diagnostic) same-traffic stand-ins: the graph's {len(traffic.get('published', {}))} core "
                  "topics, types, dependencies; no work",
                  _n(rate), _n(t), _x(rate / t if rate else None), "(info)", "-",
                  f"ceiling {_n(ceiling)} -> same traffic {_n(t)} (runs "
                  f"{', '.join(_n(x) for x in traffic['steps_per_s_runs'])}) -> real graph {_n(rate)} steps/s; "
                  f"stand-in CPU us/step {_fmt_cpu(traffic.get('cpu_us_per_step'))}; us per publish {_fmt_cpu(pub)}")
    if prefetch and prefetch.get("steps_per_s") and traffic and traffic.get("steps_per_s"):
        t, pf = traffic["steps_per_s"], prefetch["steps_per_s"]
        table.add("2", "(diagnostic) same traffic, trajectory hop off the critical path (reference of k+1 on /clock k)",
                  _n(pf), _n(t), _x(pf / t), "(info)", "-",
                  "what taking /joint_reference off the plant -> trajectory -> controller chain is worth (runs "
                  f"{', '.join(_n(x) for x in prefetch['steps_per_s_runs'])})"
                  + (f"; LOST {prefetch['lost']}" if prefetch.get("lost") else ""))
    topics = graph.get("graph_topics") or {}
    fan = {t: len(v["subscriptions"]) for t, v in topics.items()
           if v["publishers"] and not t.startswith(("/rosout", "/parameter_events", "/rpr/"))}
    if fan:
        res["subscriptions_per_topic"] = fan
        per_step = {}
        for summ in graph.get("summaries", {}).values():
            for topic, count in summ.get("published", {}).items():
                per_step[topic] = per_step.get(topic, 0) + count / (sc.steps + 1)
        pubs = sum(per_step.values())
        deliveries = sum(n * fan.get(t, 0) for t, n in per_step.items())
        res["publishes_per_step"] = pubs
        res["deliveries_per_step"] = deliveries
        table.add("2", "(diagnostic) publishes and deliveries (publish x subscriptions) per step, graph vs ceiling",
                  f"{pubs:.2f} / {deliveries:.2f}", f"{1 + procs - 2} / {procs - 1 + 2 * (procs - 2)}", "", "(info)",
                  "-", "the ceiling: 1 tick to every responder and the recorder, 1 answer each to the plant and "
                  "the recorder")
        table.add("2", "(diagnostic) subscriptions per topic in the running graph (what each publish fans out to)",
                  "", "", "", "(info)", "-",
                  ", ".join(f"{t} {n}" for t, n in sorted(fan.items()))
                  + (f"; /clock goes to {', '.join(topics['/clock']['subscriptions'])}" if "/clock" in topics else ""))
    if graph.get("cpu_us_per_step"):
        ceiling_cpu = ceilings[0].get("cpu_us_per_step", {})
        g_cpu, c_cpu = graph["cpu_us_per_step"], ceiling_cpu
        g_sum, c_sum = sum(g_cpu.values()), sum(c_cpu.values())
        res["cpu_us_per_step_total"] = {"graph": g_sum, "ceiling": c_sum}
        table.add("2", "(diagnostic) CPU us per step per process (all threads, /proc), graph vs minimal ceiling",
                  _n(g_sum), _n(c_sum), _x(g_sum / c_sum if c_sum else None), "(info)", "-",
                  f"graph {_fmt_cpu(g_cpu)}; ceiling {_fmt_cpu(c_cpu)}; cores busy in the graph "
                  f"{sum(graph.get('cpu_utilisation', {}).values()):.2f} of {os.cpu_count()}")
    if prof and prof.get("profiles"):
        for node, p in sorted(prof["profiles"].items()):
            if "self" not in p:
                table.add("2", f"hot frames: {node}", "", "", "", "", "-", p.get("error", ""))
                continue
            top = "; ".join(f"{f['pct']}% {f['frame']}" for f in p["self"][:4])
            nat = p.get("native") or {}
            if nat.get("by_library"):
                top += " | native leaf by library: " + ", ".join(f"{x['library']} {x['pct']}%"
                                                                  for x in nat["by_library"][:4])
            table.add("2", f"hot frames (py-spy, deepest Python frame): {node}, busy {100 * p['busy_fraction']:.0f}%",
                      "", "", "", "", "-", top)
    return res


def _fmt_cpu(d: dict[str, float] | None) -> str:
    return ", ".join(f"{k} {v:.0f}" for k, v in (d or {}).items()) or "-"


# ------------------------------------------------------------------------------------------------ 3 realtime

def realtime_section(sc, work: Path, table: Table, duration: float, series_runs: int = 10,
                     series_s: float = 30.0) -> dict[str, Any]:
    from bench import realtime

    r = realtime.run(sc, work / "realtime", duration)
    _realtime_rows(table, r, duration, f"with recorder ({_placed_how(r, 'the chain under SCHED_FIFO on one CPU')})")
    bare = realtime.run(sc, work / "realtime_no_record", duration, record=False)
    how = _placed_how(bare, "the loop under SCHED_FIFO")
    _realtime_rows(table, bare, duration, f"no recorder (--no-record: {how})")
    series = None
    if series_runs > 0:
        series = realtime.run_series(sc, work / "realtime_series", series_runs, series_s)
        _series_row(table, series)
    return {**r, "no_record": bare, "series": series}


def _series_row(table: Table, s: dict[str, Any]) -> None:
    n = s["runs"]
    ok = s["hung"] == TARGETS["realtime_series_hung"] and s["bags_closed"] == n
    errors = sorted({r["error"] for r in s["per_run"] if r["error"]})
    misses = [r["deadline_misses"] for r in s["per_run"] if r["deadline_misses"] is not None]
    table.add("3", f"realtime with recorder, --placement auto: {n} runs of {s['duration_s']:g} s in a row",
              f"hung {s['hung']}/{n}, bags closed {s['bags_closed']}/{n}", "", "", f"hung 0/{n}, bags closed {n}/{n}",
              _verdict(ok), f"failed {s['failed']}/{n}; SCHED_FIFO fallbacks {s['fallbacks']}"
              + (f"; deadline misses {min(misses)}-{max(misses)} a run" if misses else "")
              + (f"; {'; '.join(errors)}" if errors else ""))


def _placed_how(r: dict[str, Any], fifo: str) -> str:
    """How rpr-run placed a realtime run: as asked, on a fallback (SCHED_FIFO refused), or not at all."""
    placed = (r.get("placement") or {}).get("set") or {}
    refused = (r.get("placement") or {}).get("refused")
    if refused:
        return f"SCHED_FIFO refused: {next(iter(refused.values()))}"
    if any(p.get("policy") == "fifo" for p in placed.values()):
        return fifo
    return "nothing placed"


def _realtime_rows(table: Table, r: dict[str, Any], duration: float, what: str) -> None:
    steps = r.get("steps") or 0
    frac = r.get("deadline_miss_fraction")
    ok_run = r.get("ok")
    fail = "" if ok_run else f"; the run FAILED: {r.get('error')}"
    table.add("3", f"realtime 1 kHz, {duration:g} s, {what}: deadline misses",
              f"{r.get('deadline_misses')} ({_n(None if frac is None else 100 * frac, 2)}%)", f"{steps:,} ticks", "",
              "< 1%",
              _verdict(False if not ok_run else None if frac is None else frac < TARGETS["deadline_miss_fraction"]),
              f"stale commands {r.get('stale_commands')}, safe-hold steps {r.get('safe_hold_steps')}" + fail,
              state=True)
    p50, p99 = r.get("latency_p50_ms"), r.get("latency_p99_ms")
    table.add("3", f"{what}: command latency (state stamp published -> command received) p50 / p99",
              f"{_n(p50, 2)} / {_n(p99, 2)} ms", "", "", "p99 < 2 ms",
              _verdict(False if not ok_run else None if p99 is None else p99 < TARGETS["latency_p99_ms"]),
              f"max {_n(r.get('latency_max_ms'), 2)} ms" + fail, state=True)
    if r.get("record"):
        missing, n = r.get("bag_missing"), r.get("bag_messages")
        table.add("3", f"{what}: every message in the bag", "all" if missing == {} else "NOT all", "", "", "all",
                  _verdict(None if missing is None else (missing == {} and ok_run)),
                  f"{n:,} messages" if missing == {} else f"LOST (published, recorded) {missing}" if missing
                  else "no bag")
    age, wd = r.get("max_command_age_ms"), r.get("watchdog_timeout_ms")
    trips = r.get("watchdog_trips")
    table.add("3", f"{what}: oldest command applied vs watchdog timeout", f"{_n(age, 1)} ms", f"{_n(wd, 0)} ms", "",
              "< timeout, 0 trips", _verdict(None if age is None else (age < wd and trips == 0)),
              f"watchdog trips {trips}; CPU us/step {_fmt_cpu(r.get('cpu_us_per_step'))}")


# ------------------------------------------------------------------------------------------------ 4 model

def model_section(sc, table: Table) -> dict[str, Any]:
    from bench import model_overhead
    from rpr_sim.model import load_robot

    r = model_overhead.run(load_robot(sc.robot))
    for row in r["rows"]:
        own = row["group"] != "wrapper"
        table.add("4", f"RobotModel.{row['method']}{' (own math)' if own else ''} vs raw Pinocchio",
                  f"{row['ours_us']:.2f} us", f"{row['raw_us']:.2f} us", _x(row["ratio"]),
                  "(info)" if own else f"<= {model_overhead.TARGET}x", "-" if own else _verdict(row["pass"]),
                  f"raw: {row['raw']}")
    comp = r["components_us"]
    table.add("4", "(diagnostic) what the wrappers add, us each", "", "", "", "(info)", "-",
              "; ".join(f"{k} {v:.2f}" for k, v in comp.items()))
    from bench import sensors

    s = sensors.run(load_robot(sc.robot))
    table.add("4", "plant step (apply + outputs) with the default sensors vs without", f"{s['on_us']:.1f} us",
              f"{s['off_us']:.1f} us", _x(s["ratio"]), "(info)", "-",
              f"the sensors add {s['added_us']:.1f} us a step (3n + 6 normals, noise, encoder rounding)")
    r["sensors"] = s
    r["load_law"] = law = load_law_cost()
    table.add("4", "load_law by name, first call of a process (reads the rpr_arm.laws entry points)",
              f"{law['ms']:.0f} ms", "", "", "(info)", "-",
              f"median of {law['repeats']} fresh processes, {law['laws']} laws registered; once per node start "
              "and per rpr-run (after the imports of rpr_controllers.base)")
    from bench import identification

    ident = identification.run(repeats=1 if sc.name.endswith("quick") else 2)
    table.add("4", "rpr-identify on the shipped excitation bag (identification_excitation)",
              f"{ident['read_s'] + ident['identify_s']:.1f} s", "", "", "(info)", "-",
              f"read {ident['read_s']:.2f} s + identify {ident['identify_s']:.2f} s (best of {ident['repeats']}); "
              f"{ident['steps']} steps, {ident['samples']} samples; quiet machine needed")
    r["identification"] = ident
    return r


LOAD_LAW_CODE = """
import time
from rpr_controllers import plugins
from rpr_controllers.base import load_law
t = time.perf_counter()
load_law("joint_pd_gravity")
print(time.perf_counter() - t, len(plugins.registered()))
"""


def load_law_cost(repeats: int = 5) -> dict[str, Any]:
    """The first load_law of a process: importlib.metadata and the scan of the installed packages'
    entry points (later calls are cached)."""
    runs = []
    for _ in range(repeats):
        out = subprocess.run([sys.executable, "-c", LOAD_LAW_CODE], capture_output=True, text=True, check=True)
        seconds, laws = out.stdout.split()
        runs.append(float(seconds))
    return {"ms": 1e3 * _median(runs), "runs_s": runs, "repeats": repeats, "laws": int(laws)}


# ------------------------------------------------------------------------------------------------ 5 scaling

def scaling_section(sc, work: Path, table: Table, duration: float, subset: int, repeats: int) -> dict[str, Any]:
    from bench import scaling

    s = scaling.substeps(sc, duration=duration, repeats=repeats)
    rows = s["rows"]
    base = rows[0]["control_steps_per_s"]
    for r in rows:
        table.add("5", f"core_loop with {r['substeps']} RK4 sub-step(s) per 1 ms control step",
                  f"{_n(r['control_steps_per_s'])} steps/s", _n(base), _x(r["control_steps_per_s"] / base), "(info)",
                  "-", f"{_n(r['physics_steps_per_s'])} physics steps/s, {r['us_per_control_step']:.0f} us/step")
    f = s["fit"]
    table.add("5", "cost per control step = a + b * substeps (least squares)", "", "", "", "(info)", "-",
              f"a = {f['fixed_us_per_step']:.0f} us fixed, b = {f['us_per_substep']:.0f} us per RK4 sub-step, "
              f"R^2 = {f['r2']:.3f}" + (": linear in the sub-steps" if f["r2"] > 0.98 else
                                         ": not a clean line (a noisy machine?)"))
    a = scaling.run_all(work / "all", subset=subset)
    one, two = a["runs"].get("1", {}), a["runs"].get("2", {})
    fails = one.get("failed", []) + two.get("failed", [])
    what = (f"{len(a['scenarios'])} of {a['all_figure_scenarios']} figure scenarios (the shortest: "
            f"{', '.join(a['scenarios'])}; {a['sim_s']:g} of {a['all_sim_s']:g} sim-s)" if a["subset"]
            else f"all {a['all_figure_scenarios']} figure scenarios")
    table.add("5", "rpr-run --all wall time, --jobs 1 vs --jobs 2", f"{_n(two.get('wall_s'), 1)} s (2 jobs)",
              f"{_n(one.get('wall_s'), 1)} s (1 job)", f"{_n(a.get('speedup_2_jobs'), 2)}x speed-up", "(info)",
              "-" if not fails and one.get("exit_code") == 0 and two.get("exit_code") == 0 else "FAILED",
              f"{what}; the full set would take about {_n(a.get('estimated_all_jobs1_s'), 0)} s / "
              f"{_n(a.get('estimated_all_jobs2_s'), 0)} s (extrapolated by sim time)"
              + (f"; failures: {fails}" if fails else ""))
    return {"substeps": s, "run_all": a}


# ------------------------------------------------------------------------------------------------ 6 bag

def bag_section(sc, work: Path, table: Table, repeats: int) -> dict[str, Any]:
    from bench import bag_writer

    r = bag_writer.run(sc, work, repeats)
    n, med, ups, size = r["messages"], r["median_wall_s"], r["us_per_message"], r["bytes"]
    rate, ratio, empty = r["messages_per_s"], r["ratios"], r["median_empty_bag_wall_s"]
    what = (f"{n:,} messages on {r['topics']} topics of a {sc.duration:g} s core_loop run, open to close incl. fsync, "
            f"median of {r['repeats']} interleaved")

    def walls(a: str, b: str) -> str:
        return (f"{med[a]:.3f} s vs {med[b]:.3f} s ({ups[a]:.1f} vs {ups[b]:.1f} us/msg); files {size[a]:,} vs "
                f"{size[b]:,} B; without messages (topics, metadata, close) {1e3 * empty[a]:.0f} vs "
                f"{1e3 * empty[b]:.0f} ms")

    # The targets say whether rpr_interfaces.bag's own writer and encoders earn their code: below 1.5x,
    # mcap's Writer (and mcap_ros2's) would do.
    t = TARGETS["bag_container_vs_mcap"]
    c = ratio["container_project_vs_mcap"]
    table.add("6", "bag of CDR bytes, msgs/s: BagWriter.write vs mcap.writer.Writer.add_message",
              _n(rate["project_cdr"]), _n(rate["mcap_cdr"]), _x(c), f">= {t:.1f}x", _verdict(c >= t),
              f"{what}; {walls('project_cdr', 'mcap_cdr')}")
    t = TARGETS["bag_dicts_vs_mcap_ros2"]
    d = ratio["whole_project_vs_mcap_ros2"]
    table.add("6", "bag from dicts, msgs/s: BagWriter.write_message vs mcap_ros2.writer.Writer.write_message",
              _n(rate["project_dict"]), _n(rate["mcap_ros2"]), _x(d), f">= {t:.1f}x", _verdict(d >= t),
              f"the same messages decoded once to dicts; {walls('project_dict', 'mcap_ros2')}")
    if "steps_project_vs_mcap" in ratio:
        t = TARGETS["bag_steps_vs_mcap"]
        st = ratio["steps_project_vs_mcap"]
        table.add("6", "bag of CDR bytes in core_loop's blocks, msgs/s: BagWriter.write_steps vs mcap "
                       "Writer.add_message", _n(rate["project_steps"]), _n(rate["mcap_cdr"]), _x(st), f">= {t:.1f}x",
                  _verdict(st >= t),
                  f"the in-process simulator's path (numpy rows, {len(r['step_topics'])} topics a step, the rest "
                  f"inserted); {walls('project_steps', 'mcap_cdr')}")
    e = r["encode_us_per_message"]
    groups = r["encoder_groups"]
    table.add("6", "(diagnostic) encoding only, us/msg: hand-written encoders (FAST_TYPES) vs mcap_ros2's dynamic",
              f"{e['project_fast']:.2f}", f"{e['mcap_ros2_fast']:.2f}", _x(ratio["encode_fast_project_vs_mcap_ros2"]),
              "(info)", "-", f"{sum(groups['fast'].values()):,} messages of {', '.join(sorted(groups['fast']))}")
    table.add("6", "(diagnostic) encoding only, us/msg, other types: rpr_interfaces.wire "
                   "(mcap_ros2 after _normalize_value) "
                   "vs mcap_ros2", f"{e['project_other']:.2f}", f"{e['mcap_ros2_other']:.2f}",
              _x(ratio["encode_other_project_vs_mcap_ros2"]), "(info)", "-",
              f"{sum(groups['other'].values()):,} messages of {', '.join(sorted(groups['other']))}")
    v = r["verify"]
    raw = [k for k in ("project_steps", "project_cdr", "mcap_cdr") if k in v]
    raw_ok = all(v[k]["all_identical"] for k in raw)
    dict_diff = sorted({t for k in ("project_dict", "mcap_ros2") for t in v[k]["differing_topics"]})
    same_enc = r["project_dict_vs_mcap_ros2_payloads_identical"]
    table.add("6", "every file read back (mcap.reader) to the source bag's records (topic, times, sequence, payload)",
              "all" if raw_ok else "NOT all", f"{n:,} records", "", "all, for the CDR-byte writers",
              _verdict(raw_ok),
              "; ".join(f"{k} {v[k]['identical_records']:,}" for k in v)
              + f"; from dicts, both encoders give the same bytes ({same_enc:,} of {n:,})"
              + (f", which differ from the source on {', '.join(dict_diff)} only (the nodes' bytes carry the "
                 f"wire's trailing padding)" if dict_diff else ""))
    return r


# ------------------------------------------------------------------------------------------------ 7 wait

def wait_section(sc, work: Path, table: Table, repeats: int) -> dict[str, Any]:
    from bench import wait

    r = wait.run(sc.name if sc.name == SCENARIO else str(sc.file), work, repeats)
    sim = sc.steps * sc.period
    for kind, label in (("graph", "node graph"), ("graph_exec", "node graph, --spawn exec"),
                        ("in_process", "in-process")):
        m = r[kind].get("median")
        failed = r[kind]["failed"]
        why = f"; {len(failed)} of {repeats} runs FAILED: {failed[0]}" if failed else ""
        if m is None:
            table.add("7", f"{label}: {sc.name}, the whole command", "-", "", "", "runs complete",
                      "MISS" if kind != "graph_exec" else "-", f"every run failed{why}")
            continue
        table.add("7", f"(phases) {label}: start / stepping / stop / report / whole command, s",
                  " / ".join(f"{m[k]:.2f}" for k in ("start", "stepping", "stop", "report", "total")), "", "", "(info)",
                  "-", f"medians of {repeats - len(failed)} runs of `rpr-run {sc.name}"
                       f"{ {'in_process': ' --in-process', 'graph_exec': ' --spawn exec'}.get(kind, '')}`, "
                       f"from run.json{why}")
        if kind == "graph_exec":  # the targets are rpr-run's as it starts by default; this is the other way
            table.add("7", f"{label}: start / stop, stepping's share, the whole command vs the sim time",
                      f"{m['start']:.2f} s / {m['stop']:.2f} s, {m['stepping_share']:.0%}, {_x(m['total'] / sim)}",
                      "", "", "(info)", "-", f"each node through its entry point, beside the default{why}")
        elif kind == "graph":
            t = TARGETS["wait_graph_stepping_share"]
            table.add("7", f"{label}: stepping's share of the whole command", f"{m['stepping_share']:.0%}", "", "",
                      f">= {t:.0%}", _verdict(not failed and m["stepping_share"] >= t), f"29 % at d25b25a{why}",
                      state=True)
            t = TARGETS["wait_graph_whole_vs_sim"]
            ratio = m["total"] / sim
            table.add("7", f"{label}: the whole command vs the scenario's sim time", f"{m['total']:.2f} s",
                      f"{sim:g} s", _x(ratio), f"<= {t:.1f}x", _verdict(not failed and ratio <= t), why.lstrip("; "),
                      state=True)
            for key, name in (("start", "start (rpr-run to the first step)"), ("stop", "stop (done to exit)")):
                t = TARGETS[f"wait_{key}_s"]
                table.add("7", f"{label}: {name}", f"{m[key]:.2f} s", "", "", f"< {t:g} s",
                          _verdict(not failed and m[key] < t), why.lstrip("; "), state=key == "start")
        else:
            t = TARGETS["wait_in_process_whole_vs_loop"]
            ratio = m["total"] / m["stepping"] if m["stepping"] > 0 else math.inf
            table.add("7", "in-process: the whole command vs the loop's own time", f"{m['total']:.2f} s",
                      f"{m['stepping']:.2f} s", _x(ratio), f"<= {t:.1f}x", _verdict(not failed and ratio <= t),
                      why.lstrip("; "))
    rep = r["report"]
    t = TARGETS["wait_report_s"]
    failed = rep["failed"]
    table.add("7", "rpr-report of the bench bag, figures included", _n(rep["median_wall_s"], 2) + " s"
              if rep["median_wall_s"] is not None else "-", "", "", f"< {t:g} s",
              _verdict(not failed and rep["median_wall_s"] is not None and rep["median_wall_s"] < t),
              f"the whole command, median of {repeats}" + (f"; FAILED: {failed[0]}" if failed else ""))
    rd = r["read"]
    t = TARGETS["wait_read_vs_rosbags"]
    if rd is None:
        table.add("7", "reading the report's topics: columns vs rosbags", "-", "-", "-", f">= {t:.0f}x", "MISS",
                  "no bag: every graph run failed")
    else:
        ratio = rd["ratio_rosbags_vs_columns"]
        table.add("7", "reading the report's topics into arrays vs rosbags deserialising them, s",
                  f"{rd['median_s']['columns']:.3f}", f"{rd['median_s']['rosbags']:.3f}", _x(ratio), f">= {t:.0f}x",
                  _verdict(ratio is not None and ratio >= t),
                  f"{sum(rd['messages'].values()) // 2:,} messages on {len(rd['topics'])} topics, alternating, "
                  f"median of {repeats}")
    return r


# ------------------------------------------------------------------------------------------------ 8 figures

def figures_section(work: Path, table: Table, quick: bool) -> dict[str, Any]:
    """``rpr-run --all`` (every report scenario, one job) end to end, on the graph and in-process."""
    from bench.bounded import timed
    from bench.scaling import subset_config_env

    r: dict[str, Any] = {}
    work.mkdir(parents=True, exist_ok=True)
    env = subset_config_env(work, ["joint_pd_gravity", "force_p"]) if quick else None
    for kind, label in (("graph", "node graph"), ("in_process", "in-process")):
        out = work / kind
        cmd = [str(Path(sys.executable).with_name("rpr-run")), "--all", "--jobs", "1", "--out", str(out)]
        cmd += ["--in-process"] if kind == "in_process" else []
        run = timed(cmd, FIGURES_BOUND_S, work / f"{kind}.log", env=env)
        try:
            summary = json.loads((out / "all.json").read_text())
        except (OSError, ValueError) as exc:
            summary = None
            run["failed"] = run["failed"] or f"no all.json: {exc}"
        r[kind] = {**run, "summary": summary}
        said = f"FAILED {run['failed']}" if run["failed"] else f"{run['wall_s']:.0f} s"
        print(f"[bench] figures: {kind}: {said}", file=sys.stderr, flush=True)
        if summary is None:
            table.add("8", f"`rpr-run --all`, {label}: the whole command", "-", "", "", "runs complete", "MISS",
                      run["failed"] or "", state=kind == "graph")
            continue
        tot, n = summary["totals"], len(summary["scenarios"])
        failed = summary["failed"]
        why = f"; {len(failed)} of {n} FAILED: {next(iter(failed.items()))}" if failed else ""
        wall, sim = run["wall_s"], tot["sim"]
        busy = sum(tot[k] for k in ("start", "stepping", "stop", "report"))
        table.add("8", f"(phases) `rpr-run --all`, {label}: start / stepping / stop / report, s (sums)",
                  " / ".join(f"{tot[k]:.1f}" for k in ("start", "stepping", "stop", "report")), "", "", "(info)", "-",
                  f"{n} scenarios, stepping {tot['stepping'] / busy:.0%} of the phases" if busy > 0 else "")
        if kind == "graph":
            t = TARGETS["figures_graph_whole_vs_sim"]
            ratio = wall / sim if sim > 0 else math.inf
            table.add("8", f"`rpr-run --all` on the node graph ({n} scenarios, 1 job): the whole command vs sim time",
                      f"{wall:.1f} s", f"{sim:.1f} s", _x(ratio), f"<= {t:.1f}x",
                      _verdict(not failed and not run["failed"] and ratio <= t),
                      f"247 s for 102 s of sim time at d25b25a{why}", state=True)
        else:
            table.add("8", f"`rpr-run --all --in-process` ({n} scenarios): the whole command vs the sim time",
                      f"{wall:.1f} s", f"{sim:.1f} s", _x(wall / sim if sim > 0 else None), "(info)",
                      "-" if not (failed or run["failed"]) else "MISS", why.lstrip("; ") or (run["failed"] or ""))
    return r


# ------------------------------------------------------------------------------------------------ 9 play

def play_section(work: Path, table: Table, seconds: float) -> dict[str, Any]:
    """9: rpr-play's pacing: --rate 2 takes half the recorded time (bench.play)."""
    from bench import play

    r = play.run(work, seconds)
    for rate, got in r["rates"].items():
        played = got["played_s"]
        ok = got["exit"] == 0 and played is not None
        note = f"{r['messages']} messages, {seconds:g} s recorded" + ("" if ok else f"; FAILED: {got['stderr']}")
        if rate == "2":
            t = TARGETS["play_rate2_vs_recorded"]
            ratio = played / seconds if ok else None
            table.add("9", "rpr-play --rate 2: played / recorded time", _n(played, 3) + " s" if ok else "-",
                      f"{seconds:g} s", f"{ratio:.3f}" if ratio is not None else "-", f"{t:g} +- 10 %",
                      _verdict(ratio is not None and abs(ratio - t) <= 0.1 * t), note + "; needs a quiet machine")
        else:
            what = "as fast as possible" if rate == "0" else f"--rate {rate}"
            table.add("9", f"rpr-play {what}: played time, s", _n(played, 3) if ok else "-", f"{seconds:g} s", "",
                      "(info)", "-" if ok else "MISS", note)
    return r


# ------------------------------------------------------------------------------------------------ 10 sweep

def sweep_section(work: Path, table: Table, runs: int, duration: float | None) -> dict[str, Any]:
    from bench import sweeps

    r = sweeps.run(work, runs, duration)
    errors = r["serial_errors"] + r["workers_1_errors"] + r["workers_2_errors"] + r["plain_2_errors"]
    long = "5 s (the scenario's own)" if duration is None else f"{duration:g} s"
    what = (f"{runs} runs of joint_pd_gravity, {long} each (core_loop {r['core_loop_mean_s'] * 1e3:.0f} ms a run), "
            f"in {r['rounds']} interleaved parts, {max(r['task_sizes']['2'])} runs a task down to 1")
    speed, over = r["speedup_2_workers"], r["overhead_vs_core_loop"]
    t_speed, t_over = TARGETS["sweep_speedup_2_workers"], TARGETS["sweep_overhead_vs_core_loop"]
    table.add("10", "rpr-sweep, 2 local Dask workers vs the same sweep serial", f"{_n(r['workers_2_s'], 1)} s",
              f"{_n(r['serial_s'], 1)} s", _x(speed), f">= {t_speed}x",
              "MISS" if errors else ("ok" if speed >= t_speed else "MISS"),
              (f"{errors} runs FAILED; " if errors else "")
              + f"{what}; Dask's import and the cluster's start and stop ({_n(r['workers_2_startup_s'], 1)} s) "
              f"included; this machine's ceiling, two plain processes each half the runs: {_x(r['speedup_2_plain'])}")
    table.add("10", "rpr-sweep engine overhead per run (1 worker vs serial), vs a run's core_loop time",
              f"{r['overhead_per_run_s'] * 1e3:.1f} ms", f"{r['core_loop_mean_s'] * 1e3:.0f} ms",
              f"{over:.0%}", f"< {t_over:.0%}", "MISS" if errors else ("ok" if over < t_over else "MISS"),
              f"1 worker: {_n(r['workers_1_s'], 1)} s of which the cluster's start and stop "
              f"{_n(r['workers_1_startup_s'], 1)} s (once a sweep, not counted), serial {_n(r['serial_s'], 1)} s "
              "(run_point: scenario, core_loop, metrics)")
    return r


# ------------------------------------------------------------------------------------------------ main

#: a section still running after this many seconds is hung: it and everything it started are killed
#: (bench.bounded) and it counts as a miss with that reason. Each is several times the section's usual
#: wall time on this machine, and each section's own runs are bounded more tightly inside it.
SECTION_BOUNDS_S = {"core": 900, "graph": 1200, "realtime": 1800, "model": 300, "scaling": 900, "bag": 600,
                    "wait": 1200, "figures": 2 * 900 + 120, "play": 300,
                    "sweep": 900}
FIGURES_BOUND_S = 900.0


def _section_args(a: argparse.Namespace) -> list[str]:
    """The options a section child is given: the parent's own, so that it runs the same section."""
    out = ["--work", str(a.work), "--repeats", str(a.repeats), "--profile-seconds", str(a.profile_seconds),
           "--all-subset", str(a.all_subset), "--realtime-series", str(a.realtime_series),
           "--realtime-series-seconds", str(a.realtime_series_seconds)]
    return out + (["--quick"] if a.quick else [])


def run_section_bounded(name: str, a: argparse.Namespace, work: Path, bound_s: float) -> dict[str, Any]:
    """One section in a child process (``--section-child``), bounded: its result, its table rows, and
    ``hung``/``error`` when it did not finish."""
    from bench.bounded import kill_tree

    part = work / name / "section.json"
    cmd = [sys.executable, "-m", "bench", "--section-child", name, "--out", str(part), *_section_args(a)]
    log = work / name / "section.log"
    with open(log, "w") as out:  # stdout to the log; stderr (the progress lines) to the user's terminal
        p = subprocess.Popen(cmd, cwd=REPO, stdout=out, start_new_session=True)
        try:
            p.wait(bound_s)
        except subprocess.TimeoutExpired:
            left = kill_tree(p)
            return {"hung": f"hung: killed after {bound_s:g} s with everything it started"
                            + (f" ({len(left)} needed SIGKILL)" if left else "") + f"; see {log}"}
        except KeyboardInterrupt:
            kill_tree(p, 5.0)
            raise
    try:
        return json.loads(part.read_text())
    except (OSError, ValueError) as exc:
        return {"error": f"the section exited {p.returncode} without its results ({exc}); see {log}"}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench", description=__doc__.strip().splitlines()[0])
    p.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated sections ({', '.join(SECTIONS)})")
    p.add_argument("--quick", action="store_true", help="smoke run: short horizons, one repeat")
    p.add_argument("--out", type=Path, default=REPO / "bench" / "results.json")
    p.add_argument("--work", type=Path, default=REPO / "runs" / "bench", help="bags, logs and profiles go here")
    p.add_argument("--repeats", type=int, default=3, help="interleaved repeats of the in-process runs")
    p.add_argument("--profile-seconds", type=float, default=4.0, help="py-spy per node (0: no profile run)")
    p.add_argument("--all-subset", type=int, default=2, help="rpr-run --all on this many scenarios (0: all)")
    p.add_argument("--realtime-series", type=int, default=10, metavar="N",
                   help="realtime: N runs in a row, recorder on, --placement auto (0: none; --quick: 2)")
    p.add_argument("--realtime-series-seconds", type=float, default=30.0, metavar="S",
                   help="the duration of each run of the realtime series (--quick: 5)")
    p.add_argument("--profile-core", choices=["off", "on"], help=argparse.SUPPRESS)
    p.add_argument("--seconds", type=float, default=5.0, help=argparse.SUPPRESS)
    p.add_argument("--section-child", choices=SECTIONS, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.profile_core:
        return _profile_core_child(a.profile_core, a.seconds)
    only = [s.strip() for s in a.only.split(",") if s.strip()]
    bad = [s for s in only if s not in SECTIONS]
    if bad:
        p.error(f"unknown section '{bad[0]}' (known: {', '.join(SECTIONS)})")

    from bench.bounded import stop_on_sigterm
    from rpr_sim.tools.scenario import load_scenario

    stop_on_sigterm()
    work = a.work
    if a.section_child:
        return _section_child(a, work)
    t_start = time.monotonic()
    info = machine_info()
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    sc = load_scenario(SCENARIO)
    if a.quick:
        sc = scenario_copy(sc, work, "quick", duration=2.0)
    from bench import wakeup

    info["wakeup"] = wakeup.measure(5_000)
    state = _state_line(info["wakeup"])
    print(f"rpr_arm bench: {machine_line(info)}", file=sys.stderr)
    print(f"scenario {sc.name}: {sc.steps} steps; sections {', '.join(only)}; load average {info['loadavg_start']}; "
          f"{state}", file=sys.stderr)
    table = Table()
    results: dict[str, Any] = {"machine": info, "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
                               "scenario": sc.name, "quick": a.quick, "targets": TARGETS, "sections": {}}
    crashed = []
    for name in SECTIONS:
        if name not in only:
            continue
        t0 = time.monotonic()
        number = str(SECTIONS.index(name) + 1)
        print(f"[bench] {name} ... (load average {loadavg()})", file=sys.stderr, flush=True)
        (work / name).mkdir(parents=True, exist_ok=True)
        part = run_section_bounded(name, a, work, SECTION_BOUNDS_S[name])
        table.rows.extend(part.get("rows", []))
        if "hung" in part:
            table.add(number, f"{name}: the section finished", "no", "", "", f"< {SECTION_BOUNDS_S[name]} s", "MISS",
                      part["hung"])
            results["sections"][name] = {"hung": part["hung"]}
        elif "error" in part:
            crashed.append(name)
            table.add(number, f"{name}: the benchmark crashed", result="ERROR",
                      notes=part["error"].splitlines()[0] if part["error"] else "")
            results["sections"][name] = {k: part[k] for k in ("error", "traceback") if k in part}
        else:
            results["sections"][name] = part["result"]
        if isinstance(results["sections"][name], dict):
            results["sections"][name]["section_wall_s"] = time.monotonic() - t0
        print(f"[bench] {name} done in {time.monotonic() - t0:.0f} s", file=sys.stderr, flush=True)
    wall = time.monotonic() - t_start
    info["loadavg_end"] = loadavg()
    results["wall_s"] = wall
    results["table"] = table.rows
    misses = table.misses()
    results["misses"] = [f"{r['#']} {r['measurement']}: {r['ours']} vs {r['reference']} ({r['ratio']}), "
                         f"target {r['target']}" for r in misses]
    tmp = a.out.with_suffix(a.out.suffix + ".tmp")
    tmp.write_text(json.dumps(results, indent=1, default=_json_default) + "\n")
    tmp.replace(a.out)
    print()
    print(f"rpr_arm bench ({'QUICK smoke run, not comparable' if a.quick else 'make bench'}), "
          f"{results['started_utc']}")
    print(f"machine: {machine_line(info)}")
    print(f"load average (1/5/15 min): {info['loadavg_start']} at start, {info['loadavg_end']} at end"
          + ("  -- the machine was busy: the absolute numbers are pessimistic" if max(info["loadavg_start"] or [0])
             > 1.0 else ""))
    print(f"machine state: {state}; [state] marks a target that depends on it")
    print()
    print(table.render())
    print()
    targets = [r for r in table.rows if r["result"] in ("ok", "MISS")]
    print(f"{len(misses)} of {len(targets)} targets missed"
          + (": " + "; ".join(f"{r['#']} {r['measurement']}" for r in misses) if misses else ""))
    if crashed:
        print(f"sections that crashed: {', '.join(crashed)} (see {a.out})")
    print(f"results: {a.out}; bags, logs and profiles: {work}; bench wall time {wall:.0f} s")
    return 1 if crashed else 0


def _state_line(wake: dict[str, Any]) -> str:
    if "error" in wake:
        return f"cross-CPU wake-up not measured ({wake['error']})"
    across, same = wake["across_cpus"]["round_trip_us"], wake["same_cpu"]["round_trip_us"]
    return (f"cross-CPU wake-up {across:.0f} us against {same:.0f} us on one CPU ({across / same:.1f}x; "
            f"1.4x on a quiet VM, 13x on a busy one)")


def _section_child(a: argparse.Namespace, work: Path) -> int:
    """Run one section (the parent bounds it) and write its result and table rows to ``a.out``."""
    from rpr_sim.tools.scenario import load_scenario

    name = a.section_child
    sc = load_scenario(SCENARIO)
    repeats, realtime_s, scaling_s = a.repeats, 30.0, 1.0
    series_runs, series_s = a.realtime_series, a.realtime_series_seconds
    if a.quick:
        sc = scenario_copy(sc, work, "quick", duration=2.0)
        repeats, realtime_s, scaling_s = 1, 5.0, 0.5
        series_runs, series_s = min(series_runs, 2), min(series_s, 5.0)
    table = Table()
    runners = {
        "core": lambda: core_section(sc, work / "core", table, repeats),
        "graph": lambda: graph_section(sc, work / "graph", table, a.profile_seconds,
                                       work / "core" / "core_bag_0"),
        "realtime": lambda: realtime_section(sc, work, table, realtime_s, series_runs, series_s),
        "model": lambda: model_section(sc, table),
        "scaling": lambda: scaling_section(sc, work / "scaling", table, scaling_s, a.all_subset, repeats),
        "bag": lambda: bag_section(sc, work / "bag", table, 1 if a.quick else BAG_REPEATS),
        "wait": lambda: wait_section(sc, work / "wait", table, 2 if a.quick else 5),
        "figures": lambda: figures_section(work / "figures", table, a.quick),
        "play": lambda: play_section(work / "play", table, 2.0 if a.quick else 4.0),
        "sweep": lambda: sweep_section(work / "sweep", table, 20 if a.quick else 200, 0.5 if a.quick else None),
    }
    (work / name).mkdir(parents=True, exist_ok=True)
    try:
        part: dict[str, Any] = {"result": runners[name]()}
        code = 0
    except Exception as exc:
        part = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
        code = 1
    part["rows"] = table.rows
    tmp = a.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(part, indent=1, default=_json_default) + "\n")
    tmp.replace(a.out)
    return code


def _json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    return str(x)


if __name__ == "__main__":
    sys.exit(main())
