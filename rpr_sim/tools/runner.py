"""rpr-run: run a scenario on the node graph (one process per node) or in-process, then report.

    rpr-run config/scenarios/demo.yaml [--out runs/demo] [--mode lockstep|realtime] [--in-process]
    rpr-run demo --dry-run [--format table|yaml|json]
    rpr-run --list
    rpr-run --list-laws
    rpr-run --all [--out runs] [--jobs 2]

Each node starts through its own entry point with a generated params file and a fresh ROS_DOMAIN_ID.
The runner waits for the graph (every node announces ready once its topics are matched; the plant
waits for all of them), follows the run on /plant/diagnostics, stops every node with SIGINT when the
plant says done, checks exit codes and that the bag holds every message published, then writes
figures/*.png, metrics.json and summary.md next to bag/.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from tqdm import tqdm

from rpr_interfaces import topics as T
from rpr_interfaces.process import PARENT_PID_ENV
from rpr_sim.model.config import DDS_PROFILES_ENV, LOCALHOST_PROFILE, MULTI_HOST_ENV, ConfigError, dds_environment
from rpr_sim.nodes.realtime import DEFAULT_FIFO_SCOPE, FIFO_SCOPE_ENV, demote_fifo, fifo_scope
from rpr_sim.tools.cli import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    Interrupted,
    RunFailed,
    hold_stop_signals,
    parser,
    run_cli,
    stop_signal_received,
)
from rpr_sim.tools.phases import Phases, format_phases
from rpr_sim.tools.plan import EXPECTED_COUNTS, FORMATS, MODES, format_plan, plan_of
from rpr_sim.tools.spawn import (
    DEFAULT_SPAWN,
    SPAWN_MODES,
    check_fork_safe,
    entry_point_main,
    entry_point_target,
    fork_entry_point,
    prepare_fork,
)

EPILOG = """examples:
  rpr-run config/scenarios/demo.yaml                  # node graph, lockstep, bag + figures in runs/demo
  rpr-run joint_inverse_dynamics --in-process         # the same scenario without middleware
  rpr-run demo --mode realtime                        # wall-clock plant with a watchdog
  rpr-run compliance --dry-run                        # the graph: each node's parameters and topics; starts nothing
  rpr-run compliance --dry-run --format yaml          # the same plan, machine-readable (or --format json)
  rpr-run --list                                      # every scenario with its description
  rpr-run --list-laws                                 # every control law found, with the package it comes from
  rpr-run --all --jobs 2                              # every figure of the report
  rpr-run demo --emit runs/demo_graph                 # params files + start.sh, to start the nodes by hand
  rpr-run demo --multi-host --domain-id 42            # other hosts on domain 42 may join (and command the arm)

exit codes: 0 ok, 1 the run failed (a node died, stalled, or lost messages), 2 bad input, 130, 143, 129
  stopped by SIGINT (Ctrl-C), SIGTERM or SIGHUP: every node stopped in order, the bag closed
"""

@dataclass
class NodeSpec:
    name: str  # ROS node name
    exe: str  # entry point
    params: dict[str, Any]
    process: subprocess.Popen | None = None
    log: Path | None = None
    summary: Path | None = None

@dataclass
class GraphRun:
    out: Path
    nodes: list[NodeSpec] = field(default_factory=list)
    domain_id: int = 0

def graph_spec(sc, out: Path, mode: str, record: bool = True) -> list[NodeSpec]:
    """The nodes of a scenario's graph and their parameters (what a launch file would hold): its plan's."""
    return [NodeSpec(n.name, n.executable, dict(n.params), summary=Path(n.params["summary_file"]))
            for n in plan_of(sc, out, mode, record).nodes]

def find_executable(exe: str) -> str:
    """The entry point's script: next to this Python (venv / pip), in lib/rpr_arm (colcon), or on PATH."""
    here = Path(sys.executable).parent / exe
    if here.exists():
        return str(here)
    try:
        from ament_index_python.packages import get_package_prefix

        colcon = Path(get_package_prefix("rpr_arm")) / "lib" / "rpr_arm" / exe
        if colcon.exists():
            return str(colcon)
    except Exception:
        pass
    found = shutil.which(exe)
    if not found:
        raise RunFailed(f"cannot find the entry point '{exe}' (is rpr_arm installed? try `make venv`)")
    return found

#: The graph's transport: shared memory plus UDPv4 bound to 127.0.0.1, from config/dds/localhost_only.xml.
#: LOCALHOST alone limits whom a node looks for, not whom it accepts (its UDP sockets on 0.0.0.0).
#: rmw_fastrtps builds transports itself for LOCALHOST, so FASTDDS_BUILTIN_TRANSPORTS has no effect there
#: (test_node_topics.py checks which transport the nodes use; test_outside_host.py that no host gets in).
GRAPH_DISCOVERY_RANGE = "LOCALHOST"
#: rpr-run --multi-host: the nodes look for peers by multicast on the subnet (and ROS_STATIC_PEERS)
MULTI_HOST_DISCOVERY_RANGE = "SUBNET"


#: --placement (Linux). Lockstep: "auto" pins the plant-controller chain to one CPU and runs it under
#: SCHED_BATCH, with the environment beside it under SCHED_FIFO; "pin" only pins. Realtime: "auto" runs
#: the control loop under SCHED_FIFO (with a recorder, the chain pinned beside it). "off" leaves all to
#: the scheduler.
PLACEMENT_CHOICES = ("auto", "pin", "off")

#: lockstep --placement auto/pin: the roles that run on the other CPUs, beside the plant-controller chain
BESIDE_THE_CHAIN = ("recorder", "trajectory")

#: realtime --placement auto: the SCHED_FIFO priority of each control-loop role. The plant's
#: tick is the deadline, so it preempts the controller, which preempts the rest.
REALTIME_PRIORITY = {"plant": 50, "controller": 49, "environment": 48, "trajectory": 47}


@dataclass(frozen=True)
class Placement:
    """Where one process runs: the CPUs it may use, and its scheduling policy ("other", "batch", or
    "fifo" at ``priority``)."""

    cpus: tuple[int, ...]
    policy: str = "other"
    priority: int = 0  # SCHED_FIFO only
    fallback: str = ""  # SCHED_FIFO only: the policy where it is refused ("": none, the scheduler decides)
    fallback_cpus: tuple[int, ...] = ()  # and the CPUs of that fallback (empty: the same CPUs)

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"cpus": list(self.cpus), "policy": self.policy}
        if self.policy == "fifo":
            out["priority"] = self.priority
        if self.fallback:
            out["fallback"] = self.fallback
        if self.fallback_cpus:
            out["fallback_cpus"] = list(self.fallback_cpus)
        return out

    def fallback_placement(self) -> Placement | None:
        return Placement(self.fallback_cpus or self.cpus, self.fallback) if self.fallback else None


def role_of(node: NodeSpec) -> str:
    """plant, trajectory, environment, recorder, or controller (every other executable is a control law)."""
    return node.exe if node.exe in ("plant", "trajectory", "environment", "recorder") else "controller"


def placement_of(nodes: Sequence[NodeSpec], mode: str, policy: str,
                 cpus: Sequence[int] | None = None) -> dict[str, Placement]:
    """node name -> its Placement; {} leaves every process to the scheduler.

    Lockstep, two CPUs or more. "pin" puts the control loop's chain (plant, controller, environment) on
    the last CPU, and the recorder and the trajectory on the others. The chain runs one process at a
    time, and waking a process on another CPU costs more than waking one on the same CPU. The
    trajectory is off that chain (it answers /clock t_k with the references of t_(k+2)), so its work runs
    beside it, not in turn with it. "auto" also runs the chain under SCHED_BATCH: a process woken by a
    message does not preempt the one that is finishing its step, so each step runs through without
    being cut off (fewer switches, warmer caches). And "auto" moves the environment off the chain, beside
    it under SCHED_FIFO at its REALTIME_PRIORITY: its short answer then runs while the controller works,
    and it is woken at once beside the busy recorder (under the default policy there it waited its turn:
    README, Time). Where SCHED_FIFO is refused it runs on the chain under SCHED_BATCH (its fallback).
    make bench measures all three.

    Realtime, "auto": the control loop runs under SCHED_FIFO (REALTIME_PRIORITY), so that its processes
    wake on time; each node then narrows it to its control step's threads (rpr_sim.nodes.realtime: its
    other DDS threads under SCHED_OTHER, a progress watchdog that falls back; docs/placement.md). Without
    a recorder it may use every CPU. With one, the chain (plant, controller) runs on the last CPU, and
    the recorder and the trajectory under the default policy on the others: unpinned, SCHED_FIFO would
    starve the recorder, its reliable writers would then spend ever more CPU on a reader that lags, and
    the bag loses messages (README, Benchmarks). The environment runs beside the chain under SCHED_FIFO,
    as in lockstep: it is off the command's path (the plant holds the newest wrench), and on the chain's
    CPU it made that CPU 93 % busy, where each jitter left a backlog of seconds (docs/placement.md).
    SCHED_FIFO needs CAP_SYS_NICE or an RLIMIT_RTPRIO; rpr-run says when it is refused, and then runs
    the pinned chain, the environment with it, under SCHED_BATCH (its fallback), or the unpinned loop
    where the scheduler puts it. "pin" does nothing in realtime.
    """
    if policy not in PLACEMENT_CHOICES:
        raise ConfigError(f"--placement: expected one of {', '.join(PLACEMENT_CHOICES)}, got {policy!r}",
                          key="placement")
    if policy == "off" or not hasattr(os, "sched_setaffinity"):
        return {}
    allowed = tuple(sorted(os.sched_getaffinity(0) if cpus is None else cpus))
    if mode == "realtime":
        if policy != "auto" or not hasattr(os, "SCHED_FIFO"):
            return {}
        if not any(role_of(n) == "recorder" for n in nodes):
            return {n.name: Placement(allowed, "fifo", REALTIME_PRIORITY[role_of(n)]) for n in nodes}
        if len(allowed) < 2:
            return {}
        fallback = "batch" if hasattr(os, "SCHED_BATCH") else ""
        environment = Placement(allowed[:-1], "fifo", REALTIME_PRIORITY["environment"], fallback, (allowed[-1],))
        return {n.name: Placement(allowed[:-1]) if role_of(n) in BESIDE_THE_CHAIN else
                environment if role_of(n) == "environment" else
                Placement((allowed[-1],), "fifo", REALTIME_PRIORITY[role_of(n)], fallback) for n in nodes}
    if mode != "lockstep" or len(allowed) < 2:
        return {}
    chain = Placement((allowed[-1],), "batch" if policy == "auto" and hasattr(os, "SCHED_BATCH") else "other")
    beside = Placement(allowed[:-1])
    environment = chain  # auto: beside the chain under SCHED_FIFO, falling back to the chain's placement
    if policy == "auto" and hasattr(os, "SCHED_FIFO"):
        environment = Placement(beside.cpus, "fifo", REALTIME_PRIORITY["environment"], chain.policy, chain.cpus)
    return {n.name: environment if role_of(n) == "environment" else beside if role_of(n) in BESIDE_THE_CHAIN
            else chain for n in nodes}


def place_process(pid: int, placement: Placement) -> None:
    """Place a process that has just been started: its threads, and those it creates later. OSError
    (EPERM: SCHED_FIFO not permitted) if the process itself cannot be placed."""
    tids = [pid]
    for task in Path(f"/proc/{pid}/task").glob("*"):  # a thread started before this call
        if task.name.isdigit() and int(task.name) != pid:
            tids.append(int(task.name))
    for i, tid in enumerate(tids):
        try:
            os.sched_setaffinity(tid, placement.cpus)
            if placement.policy == "fifo":
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(placement.priority))
            elif placement.policy == "batch":
                os.sched_setscheduler(tid, os.SCHED_BATCH, os.sched_param(0))
        except OSError:
            if i == 0:  # the process itself: the caller says so; a thread may have ended meanwhile
                raise


def place_fallback(pid: int, wanted: Placement) -> tuple[Placement | None, str]:
    """After place_process(pid, wanted) was refused: its fallback, if it has one and that is allowed, and
    where the process runs now (for the warning)."""
    fallback = wanted.fallback_placement()
    if fallback is not None:
        try:
            place_process(pid, fallback)
            where = f" on CPU {', '.join(map(str, fallback.cpus))}" if fallback.cpus != wanted.cpus else ""
            return fallback, f"it runs under SCHED_{fallback.policy.upper()}{where} instead"
        except OSError:
            pass
    return None, "it runs where the scheduler puts it"


def child_env(domain_id: int, multi_host: bool = False) -> dict[str, str]:
    """The environment of the graph's nodes: its domain, and by default this machine only (LOCALHOST
    discovery, every transport bound to loopback by config/dds/localhost_only.xml). ``multi_host``
    (rpr-run --multi-host): discovery on the subnet and every interface open (RPR_ARM_MULTI_HOST=1)."""
    env = dict(os.environ)
    env.update({"ROS_DOMAIN_ID": str(domain_id),
                "ROS_AUTOMATIC_DISCOVERY_RANGE": MULTI_HOST_DISCOVERY_RANGE if multi_host else GRAPH_DISCOVERY_RANGE,
                "RMW_IMPLEMENTATION": env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"), "PYTHONUNBUFFERED": "1"})
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop(PARENT_PID_ENV, None)  # only run_graph's own children stop with it
    if multi_host:
        env[MULTI_HOST_ENV] = "1"
        if env.get(DDS_PROFILES_ENV, "").endswith(LOCALHOST_PROFILE):  # left by a one-host run in this process
            env.pop(DDS_PROFILES_ENV)
    else:
        env.pop(MULTI_HOST_ENV, None)
        env.update(dds_environment(False))
    return env

class _Lines:
    """stderr off a terminal, for tqdm: each redraw ("\\r" + the bar) becomes a line of its own."""

    def __init__(self, stream: Any):
        self.stream, self.last = stream, ""

    def write(self, text: str) -> None:
        for part in text.split("\r"):
            line = part.rstrip()
            if line.strip() and line != self.last:  # closing redraws the last state: once is enough
                self.stream.write(line + "\n")
                self.last = line

    def flush(self) -> None:
        self.stream.flush()


def bar_options() -> dict[str, Any]:
    """tqdm's stream and pace: on a terminal redrawn in place, 5 times a second; elsewhere a line
    every 5 s, in ASCII (#)."""
    tty = sys.stderr.isatty()
    return {"file": sys.stderr if tty else _Lines(sys.stderr), "mininterval": 0.2 if tty else 5.0,
            "ascii": False if tty else " #", "dynamic_ncols": tty}


class _RunBar(tqdm):
    """tqdm with the real-time factor of the run: {rtf} = steps/s × the control period (? until known)."""

    period = 0.0

    @property
    def format_dict(self) -> dict[str, Any]:
        d = super().format_dict
        n, elapsed = d.get("n") or 0, d.get("elapsed") or 0.0
        rate = d.get("rate") or (n / elapsed if n > 0 and elapsed > 0 else None)
        return {**d, "rtf": "?" if rate is None else f"{rate * self.period:.2f}"}


class Progress:
    """The run's progress bar on stderr (tqdm): the scenario, steps done, steps/s, the real-time
    factor and the ETA (? until the first steps are done), timed from the first update (the run's
    start). Silent when quiet."""

    def __init__(self, label: str, total: int, period: float, quiet: bool = False):
        self.label, self.total, self.period, self.quiet = label, max(total, 1), period, quiet
        self.bar: _RunBar | None = None  # made at the first update

    def update(self, done: int) -> None:
        if self.bar is None:
            self.bar = _RunBar(total=self.total, desc=self.label, unit="step", disable=self.quiet, smoothing=0.0,
                               bar_format="{desc} {percentage:5.1f}%|{bar:24}| step {n}/{total} "
                                          "[{elapsed}<{remaining}, {rate_fmt}, RTF {rtf}]", **bar_options())
            self.bar.period = self.period
        done = min(done, self.total)
        if done > self.bar.n:
            self.bar.update(done - self.bar.n)

    def close(self, done: int | None = None) -> None:
        """End the bar: at ``done`` steps (the run stopped there), or at the end of the run."""
        self.update(self.total if done is None else done)
        self.bar.close()


def _tail(path: Path | None, lines: int = 6) -> str:
    if path is None or not path.exists():
        return ""
    text = path.read_text(errors="replace").strip().splitlines()
    return "\n".join("    " + ln for ln in text[-lines:])

#: the stop of a node: SIGINT, then this long for it to exit (its ack_timeout, 5 s, fits), then SIGKILL
STOP_TIMEOUT_S = 15.0
#: the recorder's, which drains and closes the bag after the others have gone
RECORDER_STOP_TIMEOUT_S = 30.0
#: after SIGKILL: how long to wait for the process to be gone before rpr-run gives up on it
KILL_WAIT_S = 10.0
#: realtime: a run whose plant reports no new step (/plant/diagnostics) for this long, or for ten of its
#: diagnostics periods if that is longer, makes no progress: rpr-run stops it and names the plant
REALTIME_STALL_S = 5.0


def stop_node(p: subprocess.Popen, timeout: float = STOP_TIMEOUT_S) -> tuple[int | None, str]:
    """Stop one node: SIGINT, ``timeout`` s for it to exit; then its SCHED_FIFO threads to SCHED_OTHER
    and SIGKILL. A process starved by a SCHED_FIFO thread at its priority or above cannot even die of a
    SIGKILL (it needs the CPU to exit), so it is demoted from outside first (which needs no privilege
    for one's own processes). Returns (exit code, how): "exited" (by itself or on SIGINT), "killed",
    or "not killed" (still there KILL_WAIT_S s after SIGKILL: its exit code is None)."""
    return stop_nodes([p], timeout)[0]


def stop_nodes(procs: Sequence[subprocess.Popen], timeout: float = STOP_TIMEOUT_S,
               interrupted: bool = False) -> list[tuple[int | None, str]]:
    """stop_node for several nodes at once: SIGINT to every one (unless ``interrupted``: sent already),
    then each gets what is left of the same ``timeout`` before it is demoted and killed. Their shutdowns
    (acknowledgements, DDS teardown) overlap."""
    for p in procs:
        if p.poll() is None and not interrupted:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    out: list[tuple[int | None, str]] = []
    for p in procs:
        try:
            p.wait(max(0.0, deadline - time.monotonic()))
            out.append((p.returncode, "exited"))
            continue
        except subprocess.TimeoutExpired:
            pass
        demote_fifo(p.pid)
        p.kill()
        try:
            p.wait(KILL_WAIT_S)
            out.append((p.returncode, "killed"))
        except subprocess.TimeoutExpired:
            out.append((None, "not killed"))
    return out


def stop_process(p: subprocess.Popen, timeout: float = STOP_TIMEOUT_S) -> int | None:
    """stop_node's exit code (None: the process would not die)."""
    return stop_node(p, timeout)[0]


def _forced_stop(name: str, how: str) -> str:
    wait = RECORDER_STOP_TIMEOUT_S if name == "recorder" else STOP_TIMEOUT_S
    then = "killed (SIGKILL)" if how == "killed" else f"still there {KILL_WAIT_S:g} s after SIGKILL"
    return f"node {name} did not exit within {wait:g} s of SIGINT: {then}"


def write_params_file(directory: Path, n: NodeSpec) -> Path:
    """The params file rpr-run passes to node ``n``: <directory>/<name>.yaml, {name: {ros__parameters: ...}}."""
    pfile = directory / f"{n.name}.yaml"
    pfile.write_text(yaml.safe_dump({n.name: {"ros__parameters": n.params}}, sort_keys=False))
    return pfile


def _sh(word: str) -> str:
    import shlex

    return shlex.quote(str(word))


START_SH = """#!/usr/bin/env bash
# The {scenario} graph ({mode}), as a launch file would start it: every node through its own entry point
# with its params file, in the background; Ctrl-C (or SIGTERM) stops them, the recorder last.
# Written by: rpr-run {scenario_arg} --emit {directory}
# ROS_DOMAIN_ID: $ROS_DOMAIN_ID if set, else {domain_hint}.
set -u
DIR={directory}
VENV_BIN={venv_bin}
export ROS_AUTOMATIC_DISCOVERY_RANGE="${{ROS_AUTOMATIC_DISCOVERY_RANGE:-{discovery}}}"
export RMW_IMPLEMENTATION="${{RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}}"
unset ROS_LOCALHOST_ONLY
if [ -z "${{ROS_DOMAIN_ID:-}}" ]; then
{domain_block}
fi
export ROS_DOMAIN_ID
echo "start.sh: ROS_DOMAIN_ID=$ROS_DOMAIN_ID"
mkdir -p "$DIR/summaries"
rm -rf "$DIR/bag"  # the recorder needs a new bag directory (rpr-run removes <out>/bag alike)
if command -v ros2 >/dev/null 2>&1; then
  run_node() {{ exec ros2 run rpr_arm "$2" --ros-args --params-file "$DIR/params/$1.yaml"; }}
else
  run_node() {{ exec "$VENV_BIN/$2" --ros-args --params-file "$DIR/params/$1.yaml"; }}
fi
# job control: each node in its own process group (a background job of a non-interactive shell would
# otherwise ignore SIGINT); stop_all signals each group
set -m
PRODUCERS=()
RECORDER=""
start_node() {{  # NAME EXE
  run_node "$1" "$2" &
  if [ "$2" = recorder ]; then RECORDER=$!; else PRODUCERS+=($!); fi
  echo "start.sh: started $1 (pid $!)"
}}
stop_all() {{
  trap - INT TERM
  for pid in "${{PRODUCERS[@]}}"; do kill -INT -- "-$pid" 2>/dev/null; done
  for pid in "${{PRODUCERS[@]}}"; do wait "$pid" 2>/dev/null; done
  if [ -n "$RECORDER" ]; then kill -INT -- "-$RECORDER" 2>/dev/null; wait "$RECORDER" 2>/dev/null; fi
  exit 0
}}
trap stop_all INT TERM
{starts}
echo "start.sh: every node started; the plant says 'done' on /rpr/status at the end; Ctrl-C stops the graph"
wait
"""

README_TXT = """The {scenario} graph ({mode}), emitted by: rpr-run {scenario_arg} --emit {directory}

params/<node>.yaml   the params file rpr-run passes to each node (the same parameters)
start.sh             starts every node in the background, as a launch file would; Ctrl-C stops them
                     (the recorder last, so that it drains everything)

To start each node in its own terminal, in any order and with any delay up to its ready_timeout
({ready_timeout:g} s), set the same environment in every terminal first:

    export ROS_DOMAIN_ID={domain_example}      # any id in 0-101 no other graph on this machine uses
    export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

then one node per terminal (with ros2 on PATH; else the venv's scripts, second form):

{commands}

Each node waits for its peers by matching, never by sleeping; the plant makes step 0 once every node
in its 'peers' list has announced ready on /rpr/ready, so the bag does not depend on the start order.
At the end the plant publishes 'done' on /rpr/status (sim time {duration:g} s) and keeps running: stop
the nodes with Ctrl-C, the recorder last. The bag is {bag}.
"""


def emit_graph(sc, directory: Path, mode: str, *, scenario_arg: str, domain_id: int | None = None,
               record: bool = True) -> list[Path]:
    """rpr-run --emit: the params files of the graph, start.sh and README.txt in ``directory``; starts nothing.
    Paths in the params files (bag, summaries) are absolute, under ``directory``."""
    directory = Path(directory).resolve()
    nodes = graph_spec(sc, directory, mode, record)
    (directory / "params").mkdir(parents=True, exist_ok=True)
    written = [write_params_file(directory / "params", n) for n in nodes]
    if domain_id is not None:
        domain_hint = f"{domain_id} (rpr-run --domain-id)"
        domain_block = f"  ROS_DOMAIN_ID={domain_id}"
    else:
        from rpr_sim.tools.domain import FIRST, LAST, LOCK_DIR

        domain_hint = "a free one, locked as rpr-run locks it, for as long as the script runs"
        # the lock rpr_sim.tools.domain.claim_domain takes (flock on <LOCK_DIR>/<id>.lock), held by fd 9
        domain_block = (f"  mkdir -p {_sh(LOCK_DIR)}\n"
                        f"  for d in $(shuf -i {FIRST}-{LAST}); do\n"
                        f"    exec 9>{_sh(LOCK_DIR)}/$d.lock\n"
                        "    if flock -n 9; then ROS_DOMAIN_ID=$d; break; fi\n"
                        "    exec 9>&-\n"
                        "  done\n"
                        '  [ -n "${ROS_DOMAIN_ID:-}" ] || { echo "start.sh: no free ROS_DOMAIN_ID" >&2; exit 1; }')
    venv_bin = Path(find_executable("plant")).parent
    starts = "\n".join(f"start_node {_sh(n.name)} {_sh(n.exe)}" for n in nodes)
    fields = {"scenario": sc.name, "mode": mode, "scenario_arg": _sh(scenario_arg), "directory": _sh(directory),
              "venv_bin": _sh(venv_bin), "discovery": GRAPH_DISCOVERY_RANGE}
    script = directory / "start.sh"
    script.write_text(START_SH.format(**fields, domain_hint=domain_hint, domain_block=domain_block, starts=starts))
    script.chmod(0o755)
    commands = "\n".join(
        f"    ros2 run rpr_arm {n.exe} --ros-args --params-file {_sh(directory / 'params' / f'{n.name}.yaml')}\n"
        f"    {_sh(venv_bin / n.exe)} --ros-args --params-file {_sh(directory / 'params' / f'{n.name}.yaml')}\n"
        for n in nodes).rstrip()
    readme = directory / "README.txt"
    readme.write_text(README_TXT.format(**fields, ready_timeout=min(n.params["ready_timeout"] for n in nodes),
                                        domain_example=domain_id if domain_id is not None else 42,
                                        commands=commands, duration=sc.duration,
                                        bag=directory / "bag" if record else "not recorded (--no-record)"))
    return [*written, script, readme]


def run_graph(sc, out: Path, mode: str, *, domain_id: int | None = None, record: bool = True,
              timeout: float = 60.0, quiet: bool = False, placement: str = "auto",
              multi_host: bool = False, phases: Phases | None = None,
              preload: Callable[[], None] | None = None, spawn: str = "exec") -> dict[str, Any]:
    """Start the graph, follow it to 'done', stop it, verify it. Returns run information; ``phases``
    gets the marks first_step, done (the plant's) and stopped. ``preload`` is called once the plant
    steps, from this thread: it starts the report's figure workers (or a thread for its imports) and
    returns at once. ``spawn``: how each node starts, "exec" (its entry point) or "fork" (of this
    process, rpr_sim.tools.spawn)."""
    phases = Phases(time.monotonic()) if phases is None else phases
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from rpr_sim.tools.domain import claim_domain

    if spawn not in SPAWN_MODES:
        raise ConfigError(f"--spawn: expected one of {', '.join(SPAWN_MODES)}, got {spawn!r}", key="spawn")
    # realtime: a node under SCHED_FIFO narrows it to its control step's threads (rpr_sim.nodes.realtime);
    # the lockstep environment keeps its whole process under it, as its rate was measured
    # (docs/placement.md); RPR_ARM_FIFO_SCOPE set for rpr-run decides for every node
    try:
        scope = fifo_scope(default="process" if mode == "lockstep" else DEFAULT_FIFO_SCOPE)
    except ValueError as exc:
        raise ConfigError(str(exc), key=FIFO_SCOPE_ENV) from None
    nodes = graph_spec(sc, out, mode, record)
    if spawn == "fork":  # the nodes' modules, imported once here (docs/benchmarks.md, "Start")
        check_fork_safe()
        mains = {n.exe: entry_point_main(entry_point_target(n.exe)) for n in nodes}
        prepare_fork()
    claim = claim_domain(domain_id)
    where = placement_of(nodes, mode, placement)
    for d in ("params", "logs", "summaries"):
        (out / d).mkdir(parents=True, exist_ok=True)
    for stale in [n.summary for n in nodes] + [out / EXPECTED_COUNTS]:  # a rerun's, into the same out
        if stale is not None:
            stale.unlink(missing_ok=True)
    env = child_env(claim.domain_id, multi_host)
    env[PARENT_PID_ENV] = str(os.getpid())  # each node stops (SIGTERM) when this process dies
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", DDS_PROFILES_ENV):  # the watcher joins as the nodes do
        if key in env:
            os.environ[key] = env[key]
        else:
            os.environ.pop(key, None)
    status = {"text": "", "step": 0}
    progress = ctx = watcher = ex = None  # made once the nodes are spawned: no thread before a fork
    wall0 = time.monotonic()
    interrupted: KeyboardInterrupt | None = None  # the signal that stopped the run, raised again after the stop
    failure = None
    stalled = False  # no progress: every node is demoted from SCHED_FIFO before the stop
    unplaced: dict[str, str] = {}  # node -> why its placement was refused
    node_env = {**env, FIFO_SCOPE_ENV: scope}
    try:
        for n in nodes:
            pfile = write_params_file(out / "params", n)
            n.log = out / "logs" / f"{n.name}.log"
            argv = [find_executable(n.exe), "--ros-args", "--params-file", str(pfile)]
            if spawn == "fork":
                n.process = fork_entry_point(mains[n.exe], argv, n.log, node_env)
            else:
                with open(n.log, "w") as log:
                    n.process = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=node_env,
                                                 start_new_session=True)
            if n.name in where:
                try:
                    place_process(n.process.pid, where[n.name])
                except OSError as exc:  # not fatal: the run goes on (on the fallback, or unplaced), and says so
                    wanted = where.pop(n.name)
                    fallback, then = place_fallback(n.process.pid, wanted)
                    if fallback is not None:
                        where[n.name] = fallback
                    unplaced[n.name] = f"cannot place {n.name} ({wanted.as_dict()}): {exc}; {then}"
                    print(f"rpr-run: warning: {unplaced[n.name]}", file=sys.stderr)
        phases.detail("start.launched", time.monotonic() - phases.t0)  # the runner's own set-up, nodes spawned
        progress = Progress(f"{sc.name} ({mode}, graph)", sc.steps, sc.period, quiet=quiet)
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=claim.domain_id)
        ctx = context  # initialised: the stop shuts it down
        watcher = rclpy.create_node("rpr_run", context=ctx)
        watcher.create_subscription(String, T.STATUS, lambda m: status.__setitem__("text", m.data),
                                    QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                               durability=DurabilityPolicy.TRANSIENT_LOCAL))

        def on_diag(msg) -> None:
            for st in msg.status:
                for kv in st.values:
                    if kv.key == "step":
                        status["step"] = int(kv.value)

        watcher.create_subscription(DiagnosticArray, T.PLANT_DIAGNOSTICS, on_diag, 10)
        from rclpy.executors import SingleThreadedExecutor

        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(watcher)
        last_step, last_change = -1, time.monotonic()
        plant = next((n for n in nodes if n.exe == "plant"), None)
        stall = timeout
        if mode == "realtime" and plant is not None:  # the plant publishes its step on the wall clock
            stall = min(timeout, max(REALTIME_STALL_S,
                                     10 * plant.params.get("diagnostics_every", 100) * sc.period))
        while True:
            ex.spin_once(timeout_sec=0.05)
            if preload is not None and status["step"] > 0:
                preload()
                preload = None
            if status["text"] == "done":
                break
            if status["text"].startswith("failed"):
                failure = f"the plant stopped: {status['text'][8:]}"
                break
            dead = [n for n in nodes if n.process.poll() is not None]
            if dead:
                n = dead[0]
                failure = (f"node {n.name} exited with code {n.process.returncode} before the run was done"
                           f"\n{_tail(n.log)}")
                break
            if status["step"] != last_step:
                last_step, last_change = status["step"], time.monotonic()
            elif time.monotonic() - last_change > (stall if last_step > 0 else timeout):
                limit = stall if last_step > 0 else timeout
                who = f"node {plant.name} reported no new step" if plant is not None else "no new step"
                failure = f"no progress for {limit:g} s: {who} after step {last_step} (see {out / 'logs'})"
                stalled = True
                break
            progress.update(max(status["step"], 0))
    except KeyboardInterrupt as exc:
        interrupted = exc
    except Exception as exc:
        if stop_signal_received() is None:
            raise
        interrupted = Interrupted(stop_signal_received())  # the signal's exception, mangled by pybind11
        interrupted.__cause__ = exc
    finally:
        wall = time.monotonic() - wall0
        if progress is not None:
            progress.close(None if failure is None and interrupted is None else max(status["step"], 0))
        # stop the data producers first, the recorder last so that it drains everything; a second
        # signal meanwhile (Ctrl-C again, SIGTERM after SIGINT) is noted, not raised: the stop goes on
        codes, how = {}, {}
        with hold_stop_signals() as held:
            if stalled:  # a node starved under SCHED_FIFO could not handle SIGINT: demote every node first
                for n in nodes:
                    if n.process is not None and n.process.poll() is None:
                        demote_fifo(n.process.pid)
            stop0 = time.monotonic()
            producers = [n for n in nodes if n.process is not None and n.name != "recorder"]
            recorders = [n for n in nodes if n.process is not None and n.name == "recorder"]
            for n in producers:
                if n.process.poll() is None:
                    n.process.send_signal(signal.SIGINT)
            if recorders:
                # a producer writes its summary once every reliable subscriber acknowledged its messages
                # (wait_for_acks): from then on the recorder has them, while the producer still tears down
                deadline = stop0 + STOP_TIMEOUT_S
                while time.monotonic() < deadline and not all(
                        n.process.poll() is not None or n.summary.exists() for n in producers):
                    time.sleep(0.005)
                write_expected_counts(nodes, out / EXPECTED_COUNTS)
                recorders[0].process.send_signal(signal.SIGINT)
            for n, (code, how_) in zip(producers, stop_nodes([n.process for n in producers], STOP_TIMEOUT_S,
                                                             interrupted=True), strict=True):
                codes[n.name], how[n.name] = code, how_
            phases.detail("stop.producers_exited", time.monotonic() - stop0)
            for n, (code, how_) in zip(recorders, stop_nodes([n.process for n in recorders], RECORDER_STOP_TIMEOUT_S,
                                                             interrupted=True), strict=True):
                codes[n.name], how[n.name] = code, how_
            if recorders:
                phases.detail("stop.recorder_exited", time.monotonic() - stop0)
            if ex is not None:
                ex.shutdown()
            if watcher is not None:
                watcher.destroy_node()
            if ctx is not None:
                rclpy.shutdown(context=ctx)
                ctx.destroy()  # its participant goes now, not in the interpreter's teardown
            claim.release()
            phases.mark("stopped")
        if interrupted is None and held.signum is not None:
            interrupted = Interrupted(held.signum)
    if interrupted is not None:
        raise interrupted
    info: dict[str, Any] = {"mode": mode, "spawn": spawn, "wall_time": wall, "domain_id": claim.domain_id,
                            "exit_codes": codes,
                            "placement": {name: p.as_dict() for name, p in where.items()}}
    if unplaced:
        info["placement_refused"] = unplaced
    forced = {name: h for name, h in how.items() if h != "exited"}
    if forced:
        info["stop_forced"] = forced
    summaries = {n.name: json.loads(n.summary.read_text()) for n in nodes if n.summary.exists()}
    info["summaries"] = summaries
    info["startup"] = {name: s["startup"] for name, s in summaries.items() if "startup" in s}  # to ready
    if info["startup"]:
        phases.detail("start.nodes_ready", max(s["ready"] for s in info["startup"].values()) - phases.t0)
    marks = summaries.get("plant", {}).get("wall", {})
    for mark in ("first_step", "done"):
        if mark in marks:
            phases.mark(mark, marks[mark])
    if "matched" in marks:
        phases.detail("start.discovery", marks["matched"] - marks.get("created", marks["matched"]))
    killed = "; ".join(_forced_stop(name, h) for name, h in sorted(forced.items()))
    if failure:
        raise RunFailed(f"{sc.name}: {failure}" + (f"; {killed}" if killed else ""))
    if forced:
        name = sorted(forced)[0]
        node = next(n for n in nodes if n.name == name)
        raise RunFailed(f"{sc.name}: {killed}\n{_tail(node.log)}")
    bad = {k: v for k, v in codes.items() if v not in (0, -signal.SIGINT)}
    if bad:
        name = sorted(bad)[0]
        node = next(n for n in nodes if n.name == name)
        raise RunFailed(f"{sc.name}: node {name} exited with code {bad[name]}\n{_tail(node.log)}")
    if record:
        in_bag = verify_no_loss(out / "bag", summaries)
        foreign = foreign_messages(in_bag, summaries)
        if foreign:  # a process outside the graph published on its topics: recorded, as rosbag2 would
            info["foreign_messages"] = foreign
            print(f"rpr-run: warning: the bag holds messages no node of the graph published (another process "
                  f"on domain {claim.domain_id}): {', '.join(f'{t} {n}' for t, n in foreign.items())}",
                  file=sys.stderr)
    plant = summaries.get("plant", {})
    info["counters"] = plant.get("counters", {})
    return info

def write_expected_counts(nodes: Sequence[NodeSpec], path: Path) -> None:
    """The producers' published counts (their summaries), for the recorder's drain (expected_counts_file).
    A producer without a summary (it was killed) leaves the file out: the recorder then drains until idle."""
    summaries = {}
    for n in nodes:
        if n.name == "recorder":
            continue
        try:
            summaries[n.name] = json.loads(n.summary.read_text())
        except (OSError, ValueError):
            path.unlink(missing_ok=True)
            return
    path.write_text(json.dumps(_published(summaries), indent=1) + "\n")


def _published(summaries: dict[str, Any]) -> dict[str, int]:
    published: dict[str, int] = {}
    for s in summaries.values():
        for topic, count in s.get("published", {}).items():
            published[topic] = published.get(topic, 0) + count
    return published


def verify_no_loss(bag: Path, summaries: dict[str, Any]) -> dict[str, int]:
    """Every message a node published is in the bag, or RunFailed names the topic and the counts. The
    bag may hold more: what a process outside the graph published on its topics (foreign_messages)."""
    from rpr_interfaces.bag import message_counts

    in_bag = message_counts(bag)
    lost = {t: (c, in_bag.get(t, 0)) for t, c in _published(summaries).items() if t in in_bag and in_bag[t] < c}
    if lost:
        t, (pub, got) = sorted(lost.items())[0]
        raise RunFailed(f"the bag lost messages: {t} published {pub}, recorded {got}")
    return in_bag


def foreign_messages(in_bag: dict[str, int], summaries: dict[str, Any]) -> dict[str, int]:
    """Topic -> messages in the bag beyond what the graph's nodes published."""
    published = _published(summaries)
    return {t: n - published[t] for t, n in in_bag.items() if t in published and n > published[t]}

def run_scenario(name: str, out: Path | None, mode: str | None, in_process: bool, *, domain_id: int | None = None,
                 record: bool = True, quiet: bool = False, figures: bool = True,
                 placement: str = "auto", multi_host: bool = False, phases: Phases | None = None,
                 figure_workers: int | None = None, spawn: str = "exec") -> dict[str, Any]:
    """Run one scenario, then its report. ``phases`` (default: from now) gets every mark; run.json and
    summary.md say where the time went (rpr_sim.tools.phases). ``figure_workers``: the report's
    FigurePool size (None: report.figure_workers(), asked before the run starts; 0: draw in this process).
    ``spawn``: run_graph's."""
    from rpr_sim.tools.scenario import load_scenario

    phases = Phases(time.monotonic()) if phases is None else phases
    sc = load_scenario(name)
    mode = mode or sc.mode
    out = Path(out) if out is not None else Path("runs") / sc.name
    if (out / "bag").exists():
        shutil.rmtree(out / "bag")
    out.mkdir(parents=True, exist_ok=True)
    figures_at: dict[str, Any] = {}  # the FigurePool, started once the run steps (its workers import matplotlib)
    if record and figures and figure_workers is None:  # asked now, before the run's own processes keep the CPUs busy
        from rpr_sim.tools import report

        figure_workers = report.figure_workers()
    once = threading.Lock()

    def start_figures() -> None:  # in the main thread once the run steps, and again before the report
        from rpr_sim.tools.report import figure_pool, preload_figures

        with once:
            if "pool" not in figures_at:  # a pool's workers die with the thread that starts them: this one
                figures_at["pool"] = figure_pool(figure_workers)
                if figures_at["pool"] is None:  # no workers: matplotlib imported in a thread, as the run steps
                    threading.Thread(target=preload_figures, name="rpr-run-figures", daemon=True).start()

    try:
        return _run_and_report(sc, out, mode, in_process, phases, domain_id, record, quiet, figures, placement,
                               multi_host, start_figures if record and figures else None, figures_at, spawn)
    finally:
        if figures_at.get("pool") is not None:
            figures_at["pool"].close()


def _run_and_report(sc, out: Path, mode: str, in_process: bool, phases: Phases, domain_id: int | None, record: bool,
                    quiet: bool, figures: bool, placement: str, multi_host: bool,
                    start_figures: Callable[[], None] | None, figures_at: dict[str, Any],
                    spawn: str = "exec") -> dict[str, Any]:
    if in_process:
        from rpr_sim.tools import core_loop

        if mode != "lockstep":
            raise ConfigError("--in-process runs have no wall clock: use --mode lockstep", key="mode")
        progress = Progress(f"{sc.name} (in-process)", sc.steps, sc.period, quiet=quiet)
        if start_figures is not None:
            start_figures()
        try:
            res = core_loop.run(plan_of(sc, out, mode, record), out / "bag" if record else None,
                                progress=None if quiet else (lambda k, n: progress.update(k)))
        except BaseException:
            progress.close(progress.bar.n if progress.bar is not None else 0)
            raise
        progress.close()
        phases.mark("first_step", res.loop_started)
        phases.mark("done", res.loop_started + res.loop_time)
        phases.mark("stopped", res.loop_started + res.wall_time)  # the bag closed
        info = {"mode": "in-process", "wall_time": res.wall_time}
    else:
        check_node_params(sc)
        info = run_graph(sc, out, mode, domain_id=domain_id, record=record, quiet=quiet, placement=placement,
                         multi_host=multi_host, phases=phases, preload=start_figures, spawn=spawn)
    info["scenario"] = sc.name
    info["steps"] = sc.steps
    info["sim_time"] = sc.steps * sc.period
    info["real_time_factor"] = info["sim_time"] / info["wall_time"] if info["wall_time"] > 0 else 0.0
    info["phases"] = phases.as_dict()
    (out / "run.json").write_text(json.dumps(info, indent=2, default=str) + "\n")
    if record and info.get("foreign_messages"):  # figures and metrics of the run's messages alone: not yet
        print("rpr-run: warning: no metrics or figures: the bag holds messages from outside the graph "
              "(foreign_messages in run.json)", file=sys.stderr)
    elif record:
        from rpr_sim.tools import report

        if start_figures is not None:  # when the run ended before it stepped, or the thread has not yet
            start_figures()
        report.write_report(out / "bag", out, sc, info, figures=figures, phases=phases, pool=figures_at.get("pool"))
    if record:
        phases.mark("reported")
        info["phases"] = phases.as_dict()
        (out / "run.json").write_text(json.dumps(info, indent=2, default=str) + "\n")
    return info

def check_node_params(sc) -> None:
    """Before a graph starts: a law parameter named as one of the controller node's own (robot, mode,
    ...) is refused naming the law (in-process, where no node declares it, the law runs)."""
    from rpr_controllers.base import load_law
    from rpr_controllers.nodes.base import law_params

    try:
        law_params(load_law(sc.scheme))
    except ConfigError as exc:
        raise ConfigError(str(exc), file=sc.file, key="controller") from None


def law_rows() -> list[tuple[str, str, str, str]]:
    """(scheme, package, module:attr, the law's first doc line or why it cannot load) of every law
    rpr_controllers.base.load_law finds: the rpr_arm.laws entry points, then any built-in module that is
    not registered (a source tree rpr_arm was not installed from)."""
    from rpr_controllers import plugins
    from rpr_controllers.base import known_schemes, load_law

    entries = [(e.name, e.package, e.target) for e in plugins.registered()]
    registered = {name for name, _, _ in entries}
    entries += [(s, "rpr_arm (source tree, not registered)", f"rpr_controllers.{s}:LAW")
                for s in known_schemes() if s not in registered]
    rows = []
    for name, package, target in sorted(entries):
        try:
            law = load_law(name)
            doc = (sys.modules[law.__module__].__doc__ or law.__doc__ or "").strip()
            about = doc.splitlines()[0] if doc else ""
        except ValueError as exc:
            about = f"BROKEN: {exc}"
        rows.append((name, package, target, about))
    return rows


def run_all(out: Path, jobs: int = 1, in_process: bool = False, placement: str = "auto",
            names: Sequence[str] | None = None, spawn: str = "exec") -> int:
    """Run every scenario that reproduces a report figure (or ``names``), then print a table of their
    runs with where their time went, and the totals; the same in ``out/all.json``."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from rpr_sim.model.config import config_dir, load_yaml

    if names is None:
        names = [p.stem for p in sorted((config_dir() / "scenarios").glob("*.yaml")) if load_yaml(p).get("figure")]
    results: dict[str, Any] = {}
    failed: dict[str, str] = {}
    t0 = time.monotonic()
    bar = tqdm(total=len(names), desc="rpr-run --all", unit="scenario", smoothing=0.0,
               bar_format="{desc} |{bar:24}| {n}/{total} scenarios [{elapsed}<{remaining}]{postfix}",
               **{**bar_options(), "mininterval": 0.0})  # every scenario done shows
    # spawned, not forked: a fork of a process that has used rclpy (its DDS threads) deadlocks in rclpy.init;
    # with --spawn fork, one worker a scenario: Fast DDS's shared-memory watchdog thread outlives a run
    with ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=multiprocessing.get_context("spawn"),
                             max_tasks_per_child=1 if spawn == "fork" else None) as pool:
        futures = {pool.submit(run_scenario, n, out / n, None, in_process, quiet=True,  # with jobs, no figure workers
                               placement=placement if jobs <= 1 else "off", figure_workers=None if jobs <= 1 else 0,
                               spawn=spawn): n
                   for n in names}
        for fut, n in futures.items():
            try:
                results[n] = fut.result()
            except Exception as exc:
                failed[n] = str(exc).splitlines()[0]
            bar.set_postfix_str(n + (" FAILED" if n in failed else ""), refresh=False)
            bar.update(1)
    bar.close()
    print("\n| scenario | figure | mode | wall [s] | RTF | start | stepping | stop | report [s] | status |\n"
          "|---|---|---|---|---|---|---|---|---|---|")
    totals = dict.fromkeys(("sim", "start", "stepping", "stop", "report"), 0.0)
    for n in names:
        fig = load_yaml(config_dir() / "scenarios" / f"{n}.yaml").get("figure", "")
        if n in results:
            r = results[n]
            ph = r.get("phases", {})
            totals["sim"] += r["sim_time"]
            for k in ("start", "stepping", "stop", "report"):
                totals[k] += ph.get(k, 0.0)
            cells = " | ".join(f"{ph[k]:.1f}" if k in ph else "-" for k in ("start", "stepping", "stop", "report"))
            print(f"| {n} | {fig} | {r['mode']} | {r['wall_time']:.1f} | {r['real_time_factor']:.2f} | {cells} | ok |")
        else:
            print(f"| {n} | {fig} | - | - | - | - | - | - | - | FAILED: {failed[n]} |")
    wall = time.monotonic() - t0
    busy = sum(totals[k] for k in ("start", "stepping", "stop", "report"))
    out.mkdir(parents=True, exist_ok=True)
    (out / "all.json").write_text(json.dumps({
        "scenarios": {n: {"phases": results[n].get("phases", {}), "sim_time": results[n]["sim_time"],
                          "wall_time": results[n]["wall_time"], "mode": results[n]["mode"],
                          "spawn": results[n].get("spawn")} for n in results},
        "failed": failed, "jobs": jobs, "in_process": in_process, "spawn": None if in_process else spawn,
        "wall_s": wall, "totals": totals},
        indent=2) + "\n")
    print(f"\nrpr-run --all: {len(results)} of {len(names)} scenarios, {totals['sim']:.1f} s of sim time in "
          f"{wall:.1f} s ({wall / totals['sim']:.2f}x the sim time, {jobs} job{'s' if jobs > 1 else ''}); "
          f"the runs' phases add up to start {totals['start']:.1f} s, stepping {totals['stepping']:.1f} s "
          f"({totals['stepping'] / busy:.0%}), stop {totals['stop']:.1f} s, report {totals['report']:.1f} s"
          if totals["sim"] > 0 and busy > 0 else f"\nrpr-run --all: {len(results)} of {len(names)} scenarios ran")
    return 1 if failed else EXIT_OK


def _main(argv: Sequence[str] | None) -> int:
    p = parser("rpr-run", __doc__.strip().splitlines()[0], EPILOG)
    p.add_argument("scenario", nargs="?", help="scenario name (config/scenarios) or YAML path")
    p.add_argument("--out", type=Path, help="output directory (default runs/<scenario>)")
    p.add_argument("--mode", choices=MODES, help="override the scenario's time mode")
    p.add_argument("--in-process", action="store_true", help="run through rpr_sim.tools.core_loop, no middleware")
    p.add_argument("--domain-id", type=int, help="use this ROS_DOMAIN_ID instead of a free one")
    p.add_argument("--no-record", action="store_true", help="do not record a bag (no figures either)")
    p.add_argument("--no-figures", action="store_true", help="write metrics but skip the PNG figures")
    p.add_argument("--dry-run", action="store_true",
                   help="print the graph (each node's executable, parameters, the topics it publishes with their "
                        "subscribers, the topics it subscribes to) and exit: nothing is started or written")
    p.add_argument("--format", choices=FORMATS, help="--dry-run's output: table (default), yaml or json")
    p.add_argument("--emit", type=Path, metavar="DIR",
                   help="start nothing: write the graph's params files (DIR/params/<node>.yaml, as rpr-run passes "
                        "them), DIR/start.sh (every node through its entry point, in the background, as a "
                        "launch file would) and DIR/README.txt (one node per terminal)")
    p.add_argument("--multi-host", action="store_true",
                   help="let nodes on other hosts join the graph: no loopback-only DDS profile, discovery on "
                        "the subnet; every interface is open and any host on the domain can publish and "
                        "subscribe (also commands). Default: the nodes accept traffic from this machine only. "
                        "Nodes started by hand: RPR_ARM_MULTI_HOST=1")
    p.add_argument("--list", action="store_true", help="list the scenarios with a one-line description")
    p.add_argument("--list-laws", action="store_true",
                   help="list every control law a scenario's controller.scheme may name: the rpr_arm.laws entry "
                        "points of the installed packages (the built-in schemes and plugins), with the package "
                        "each comes from, its module:Class and its first doc line (docs/own_controller.md)")
    p.add_argument("--all", action="store_true", help="run every report-figure scenario, then print a table")
    p.add_argument("--jobs", type=int, default=1, help="parallel runs for --all (each in its own domain)")
    p.add_argument("--placement", choices=PLACEMENT_CHOICES, default="auto",
                   help="lockstep on 2+ CPUs. auto: the plant and the controller on one CPU under SCHED_BATCH, "
                        "the recorder, the trajectory and the environment (under SCHED_FIFO; refused: on the "
                        "plant's CPU under SCHED_BATCH) on the others (the fastest: see README); pin: the plant, "
                        "the controller and the environment on one CPU, the rest on the others, default "
                        "scheduling. realtime: auto runs the control loop under "
                        "SCHED_FIFO (needs CAP_SYS_NICE; a warning says when it is refused); with a recorder, "
                        "the chain on one CPU and the recorder and the trajectory on the others (refused: the "
                        "chain under SCHED_BATCH); realtime with pin: nothing is placed. "
                        "off: the scheduler decides. --all with --jobs > 1 is always off")
    p.add_argument("--spawn", choices=SPAWN_MODES, default=DEFAULT_SPAWN,
                   help=f"how the nodes start. fork: each as a fork of rpr-run, which imports their modules once "
                        f"(a start about 1 s shorter on 2 CPUs; `ps` shows each node's executable and arguments, "
                        f"/proc/<pid>/environ is rpr-run's: docs/architecture.md). exec: each through its entry "
                        f"point, as a launch file would. Default: {DEFAULT_SPAWN}")
    a = p.parse_args(argv)
    if a.format and not a.dry_run:
        p.error("--format needs --dry-run")
    if a.multi_host and (a.in_process or a.all or a.dry_run or a.emit is not None):
        p.error("--multi-host opens one node graph run: not with --in-process, --all, --dry-run or --emit "
                "(for nodes started by hand, export RPR_ARM_MULTI_HOST=1)")
    if a.dry_run and (a.list or a.all):
        p.error("--dry-run prints one scenario's graph: give a scenario, not --list or --all")
    if a.list_laws:
        if a.scenario or a.list or a.all or a.dry_run or a.emit is not None:
            p.error("--list-laws lists the laws: give no scenario, --list, --all, --dry-run or --emit with it")
        rows = law_rows()
        widths = [max(len(r[i]) for r in rows) for i in range(3)]
        for row in rows:
            print("  ".join(f"{c:<{w}}" for c, w in zip(row[:3], widths, strict=True)) + f"  {row[3]}")
        return EXIT_OK
    from rpr_sim.tools.scenario import list_scenarios

    if a.list:
        rows = list_scenarios()
        width = max(len(n) for n, _ in rows)
        for name, desc in rows:
            print(f"{name:<{width}}  {desc}")
        return EXIT_OK
    if a.all:
        return run_all(out=a.out or Path("runs"), jobs=a.jobs, in_process=a.in_process,
                       placement=a.placement if a.jobs <= 1 else "off", spawn=a.spawn)
    if not a.scenario:
        p.error("a scenario is required (or --list / --all)")
    if a.dry_run:
        if a.in_process:
            p.error("--dry-run prints the node graph, which --in-process does not start")
        from rpr_sim.tools.scenario import load_scenario

        plan = plan_of(load_scenario(a.scenario), a.out, a.mode, record=not a.no_record)
        print(format_plan(plan, a.format or "table"))  # nothing started, no domain claimed, no folder made
        return EXIT_OK
    if a.emit is not None:
        from rpr_sim.tools.scenario import load_scenario

        sc = load_scenario(a.scenario)
        if a.in_process:
            p.error("--emit writes the node graph: it does not go with --in-process")
        check_node_params(sc)
        written = emit_graph(sc, a.emit, a.mode or sc.mode, scenario_arg=a.scenario, domain_id=a.domain_id,
                             record=not a.no_record)
        for path in written:
            print(f"wrote {path}")
        print(f"start the graph with {a.emit.resolve() / 'start.sh'}, or one node per terminal (README.txt)")
        return EXIT_OK
    info = run_scenario(a.scenario, a.out, a.mode, a.in_process, domain_id=a.domain_id, record=not a.no_record,
                        figures=not a.no_figures, placement=a.placement, multi_host=a.multi_host,
                        phases=Phases(), spawn=a.spawn)  # from the command's start
    out = a.out or Path("runs") / info["scenario"]
    print(f"{info['scenario']}: {info['steps']} steps in {info['wall_time']:.2f} s "
          f"(real-time factor {info['real_time_factor']:.2f}, {info['mode']})")
    print(f"where the time went: {format_phases(info['phases'])}")
    if not a.no_record:
        print(f"bag:     {out / 'bag'}\nfigures: {out / 'figures'}\nmetrics: {out / 'metrics.json'}\n"
              f"summary: {out / 'summary.md'}")
    return EXIT_OK

def main(argv: Sequence[str] | None = None) -> None:
    code = run_cli("rpr-run", _main, argv)
    sys.exit(EXIT_INTERRUPTED if code == EXIT_INTERRUPTED else code)

if __name__ == "__main__":
    main()
