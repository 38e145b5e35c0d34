"""Helpers of the fault-injection tests (test_faults_*.py, test_limits.py, test_across_hosts.py), on top of
the `ros` fixture of conftest.py: ready conditions of our own, bags read back with `rosbags` (a reader
independent of rpr_interfaces.bag), the process tree from /proc (no psutil), and the plant's documented safe hold.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rpr_sim.tools.domain import claim_domain
from rpr_sim.tools.runner import child_env, find_executable

NS = 1_000_000_000


@dataclass
class Cond:
    """A ready condition for ``ros.wait_for`` (same protocol as conftest's Condition)."""

    what: str
    check: Callable[[], bool]

    def __call__(self) -> bool:
        return bool(self.check())


# --- bags, read with rosbags ---------------------------------------------------------------------
def read_bag(bag: Path, topics: Iterable[str] | None = None) -> dict[str, list[tuple[int, Any]]]:
    """topic -> [(header/clock stamp in ns, else the log time; message)] in file order, decoded by rosbags
    from the bag's own schemas. Raises if rosbags cannot open or decode the bag."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    wanted = None if topics is None else set(topics)
    out: dict[str, list[tuple[int, Any]]] = {t: [] for t in wanted} if wanted else {}
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for c in conns:
            out.setdefault(c.topic, [])
        for con, log_time, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, con.msgtype)
            st = msg.clock if hasattr(msg, "clock") else getattr(getattr(msg, "header", None), "stamp", None)
            out[con.topic].append((log_time if st is None else st.sec * NS + st.nanosec, msg))
    return out


def mcap_complete_counts(mcap_file: Path) -> dict[str, int]:
    """topic -> messages in the complete records of a (possibly truncated, footer-less) .mcap file, read
    with the `mcap` library's stream reader up to the first truncated record."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    topics: dict[int, str] = {}
    counts: dict[str, int] = {}
    with open(mcap_file, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                    counts.setdefault(record.topic, 0)
                elif isinstance(record, Message):
                    counts[topics[record.channel_id]] += 1
        except (McapError, EOFError, ValueError):
            pass  # the truncated tail
    return counts


def metadata_counts(bag: Path) -> dict[str, int]:
    meta = yaml.safe_load((Path(bag) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}


def joint_arrays(msgs: list[tuple[int, Any]]) -> dict[str, np.ndarray]:
    """JointState messages as arrays: t (stamp, ns), q, qd, effort."""
    return {"t": np.array([t for t, _ in msgs], dtype=np.int64),
            "q": np.array([m.position for _, m in msgs], dtype=float),
            "qd": np.array([m.velocity for _, m in msgs], dtype=float),
            "effort": np.array([m.effort for _, m in msgs], dtype=float)}


def diagnostic_values(msg: Any) -> dict[str, str]:
    return {kv.key: kv.value for st in msg.status for kv in st.values}


# --- the plant's documented safe command ----------------------------------------------------------
def safe_torque(model, q: np.ndarray, qd: np.ndarray, damping: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """rpr_sim.world.plant.Plant.safe_torque, written out: tau = g(q) - D qd, saturated."""
    return np.clip(model.gravity(np.asarray(q, float)) - damping * np.asarray(qd, float), -limit, limit)


# --- processes -----------------------------------------------------------------------------------
def proc_table() -> dict[int, tuple[int, str, str]]:
    """pid -> (parent pid, state, command line) of every process, from /proc."""
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            status = Path(f"/proc/{d}/status").read_text()
            cmd = Path(f"/proc/{d}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
        fields = dict(line.split(":\t", 1) for line in status.splitlines() if ":\t" in line)
        out[int(d)] = (int(fields.get("PPid", "0")), fields.get("State", "?")[:1], cmd)
    return out


def descendants(pid: int) -> dict[int, str]:
    """pid -> command line of every live descendant of ``pid``."""
    table = proc_table()
    found: dict[int, str] = {}
    frontier = [pid]
    while frontier:
        parent = frontier.pop()
        for p, (ppid, state, cmd) in table.items():
            if ppid == parent and p not in found and state != "Z":
                found[p] = cmd
                frontier.append(p)
    return found


def alive(pids: Iterable[int]) -> dict[int, str]:
    """The pids that still exist (and are not zombies), with their command lines."""
    table = proc_table()
    return {p: table[p][2] for p in pids if p in table and table[p][1] != "Z"}


def processes_mentioning(text: str) -> dict[int, str]:
    me = os.getpid()
    return {p: cmd for p, (_pp, st, cmd) in proc_table().items() if text in cmd and p != me and st != "Z"}


def vm_rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


# --- command-line tools --------------------------------------------------------------------------
def free_domain() -> int:
    """A domain id no rpr_arm run on this machine holds; released at once, for rpr-run --domain-id to claim."""
    claim = claim_domain()
    claim.release()
    return claim.domain_id


def tool_env(domain_id: int | None = None) -> dict[str, str]:
    """The environment of an rpr-run / rpr-bag-recover child (loopback discovery, our python first)."""
    env = child_env(domain_id if domain_id is not None else 0)
    if domain_id is None:
        env.pop("ROS_DOMAIN_ID", None)
    env["MPLBACKEND"] = "Agg"
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    return env


def run_tool(exe: str, *args: str, timeout: float = 300.0, cwd: Path | None = None,
             env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([find_executable(exe), *args], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd, env=env or tool_env(), stdin=subprocess.DEVNULL)


def start_tool(exe: str, *args: str, log: Path, cwd: Path | None = None,
               env: dict[str, str] | None = None) -> subprocess.Popen:
    """Start a tool in its own process group (as a shell does), stdout+stderr into ``log``."""
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as out:
        return subprocess.Popen([find_executable(exe), *args], stdout=out, stderr=subprocess.STDOUT, cwd=cwd,
                                env=env or tool_env(), stdin=subprocess.DEVNULL, start_new_session=True)


def wait_until(what: str, check: Callable[[], bool], timeout: float, poll: float = 0.05,
               watch: subprocess.Popen | None = None, log: Path | None = None) -> None:
    """Poll ``check`` (a match on a file, a count...) until it holds; fail on timeout or if ``watch`` exits."""
    deadline = time.monotonic() + timeout
    while not check():
        tail = f"\n{log.read_text(errors='replace')[-3000:]}" if log is not None and log.exists() else ""
        if watch is not None and watch.poll() is not None:
            raise AssertionError(f"process exited with {watch.returncode} while waiting for {what}{tail}")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}{tail}")
        time.sleep(poll)


def kill_tree(popen: subprocess.Popen, pids: Iterable[int] = ()) -> None:
    """Teardown: SIGKILL a tool and the given (descendant) pids that are still alive."""
    for p in [popen.pid, *pids]:
        try:
            os.kill(p, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
    try:
        popen.wait(10)
    except subprocess.TimeoutExpired:
        pass


def write_yaml(path: Path, data: dict[str, Any]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


# --- a scenario's graph, launched through the conftest `ros` fixture ------------------------------
def launch_graph(ros, scenario: Path, mode: str, *, overrides: dict[str, dict[str, Any]] | None = None,
                 skip: Iterable[str] = (), out: Path | None = None) -> tuple[Any, dict[str, Any]]:
    """Start the nodes rpr_sim.tools.runner.graph_spec gives for ``scenario`` (same parameters as rpr-run, plus
    ``overrides`` per node name), except those in ``skip``. Returns (scenario, {name: NodeProcess})."""
    from rpr_sim.tools.runner import graph_spec
    from rpr_sim.tools.scenario import load_scenario

    sc = load_scenario(scenario)
    out = out or ros.dir / "run"
    procs = {}
    for n in graph_spec(sc, out, mode):
        if n.name in skip:
            continue
        procs[n.name] = ros.launch(n.exe, {**n.params, **(overrides or {}).get(n.name, {})}, name=n.name)
    return sc, procs


# --- scheduling -----------------------------------------------------------------------------------------
def fifo_permitted() -> bool:
    """Whether a process started here may run under SCHED_FIFO (root, CAP_SYS_NICE or an RLIMIT_RTPRIO)."""
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


def placed(summary: dict[str, Any]) -> dict[str, Any]:
    """A node's summary placement (CPUs, policies) without its per-thread list (``threads``)."""
    return {k: v for k, v in summary["placement"].items() if k != "threads"}


def refuse_sched_fifo(monkeypatch) -> None:
    """rpr-run's placement as an unprivileged user gets it: SCHED_FIFO refused (EPERM), the rest applied."""
    import errno

    import rpr_sim.tools.runner as runner

    real = runner.place_process

    def refuse_fifo(pid, placement):
        if placement.policy == "fifo":
            raise PermissionError(errno.EPERM, "Operation not permitted")
        real(pid, placement)

    monkeypatch.setattr(runner, "place_process", refuse_fifo)


# --- two hosts: network namespaces joined by a veth pair (test_across_hosts.py, test_outside_host.py) ----
ADDR = {"a": "10.231.0.1/30", "b": "10.231.0.2/30"}
def ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    if check and r.returncode != 0:
        raise AssertionError(f"ip {' '.join(args)} failed: {r.stderr.strip()}")
    return r


def raw_messages(bag: Path) -> dict[str, list[tuple[int, int, bytes]]]:
    """topic -> [(log_time, publish_time, CDR bytes)] in the order the bag holds them."""
    from mcap.reader import make_reader

    out: dict[str, list[tuple[int, int, bytes]]] = {}
    for f in sorted(bag.glob("*.mcap")):
        with open(f, "rb") as stream:
            for _schema, channel, message in make_reader(stream).iter_messages(log_time_order=False):
                out.setdefault(channel.topic, []).append((message.log_time, message.publish_time, bytes(message.data)))
    return out
