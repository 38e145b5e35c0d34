"""Node tier fixtures, launch_testing style without `launch` (it is not on PyPI).

Each test gets its own ROS_DOMAIN_ID (rpr_sim.tools.domain.claim_domain) and a `ros` object holding:

- a probe: an rclpy node in the test process, in that domain (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST),
  that subscribes, publishes and asks the graph what is matched;
- `launch(exe, params, ready=...)`: starts an entry point (.venv/bin/<exe>) as its own process with a
  params file of the structure rpr_sim.tools.runner.graph_spec produces ({node: {ros__parameters: {...}}}),
  its stdout and stderr in <tmp>/logs/<node>.log, then waits for a ready condition by MATCHING (a
  publisher or subscription seen, a topic's first message, /rpr/ready or /rpr/status == "running"),
  never by sleeping, with a timeout. A node that dies while the test waits fails it at once, with its log.
- `stop_all()`: SIGINT in the runner's order (the recorder last), returning the exit codes for the
  post-shutdown assertions. Teardown always SIGINTs whatever is left, then kills what does not exit.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml
from faultkit import ip

from rpr_interfaces import topics as T
from rpr_sim.tools.domain import claim_domain
from rpr_sim.tools.runner import child_env, find_executable

# The Ctrl-C tests send SIGINT to rpr-run as a terminal does to a foreground job. A shell script that
# starts make or pytest in the background (`cmd &`) makes them ignore SIGINT, and an ignored signal stays
# ignored across exec, so rpr-run would never see it. Give the processes the tests start the default.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

#: generous: a process start costs about 1 s of CPU (rclpy + Pinocchio), and other runs share the 2 cores
READY_TIMEOUT = 45.0
STOP_TIMEOUT = 20.0


def msg_class(type_name: str):
    """The Python class of a ROS type name, pkg/msg/Type."""
    import importlib

    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def params_file(path: Path, node: str, params: dict[str, Any]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({node: {"ros__parameters": params}}, sort_keys=False))
    return path


@dataclass
class NodeProcess:
    name: str
    exe: str
    cmd: list[str]
    popen: subprocess.Popen
    log: Path
    summary_file: Path | None = None
    stopped_by: int | None = None

    @property
    def pid(self) -> int:
        return self.popen.pid

    def running(self) -> bool:
        return self.popen.poll() is None

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    def output(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def tail(self, lines: int = 25) -> str:
        text = self.output().rstrip().splitlines()[-lines:]
        return f"--- {self.name} (pid {self.pid}, exit {self.returncode}) {self.log}\n" + "\n".join(text)

    def kill_with_stacks(self) -> str:
        """Kill a node that hangs, and return its log's tail with every thread's Python stack: the node runs
        with PYTHONFAULTHANDLER, so SIGABRT makes it print them before it dies; SIGKILL if it does not."""
        if self.running():
            os.kill(self.pid, signal.SIGABRT)
            try:
                self.popen.wait(5.0)
            except subprocess.TimeoutExpired:
                os.killpg(self.pid, signal.SIGKILL)
                self.popen.wait()
        return self.tail(80)

    def wait(self, timeout: float = STOP_TIMEOUT) -> int:
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{self.name} did not exit within {timeout:g} s\n{self.kill_with_stacks()}") from None

    def stop(self, sig: int = signal.SIGINT, timeout: float = STOP_TIMEOUT) -> int:
        """Send ``sig`` and wait; a node that does not exit is killed and the test fails."""
        if self.running():
            self.stopped_by = sig
            self.popen.send_signal(sig)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                raise AssertionError(f"{self.name} ignored {signal.Signals(sig).name} for {timeout:g} s "
                                     f"and was killed\n{self.kill_with_stacks()}") from None
        return self.popen.returncode

    def summary(self) -> dict[str, Any]:
        assert self.summary_file is not None and self.summary_file.exists(), \
            f"{self.name} wrote no summary ({self.summary_file})\n{self.tail()}"
        return json.loads(self.summary_file.read_text())


def start_process(directory: Path, env: dict[str, str], exe: str, params: dict[str, Any] | None = None, *,
                  name: str | None = None, args: Iterable[str] | None = None, summary: bool = True) -> NodeProcess:
    """Start an entry point in ``directory``: the params file, the log and the summary go under it."""
    name = name or exe
    cmd = [find_executable(exe)]
    summary_file = None
    if args is not None:
        cmd += list(args)
    else:
        params = dict(params or {})
        if summary and "summary_file" not in params:
            params["summary_file"] = str(directory / "summaries" / f"{name}.json")
        if params.get("summary_file"):
            summary_file = Path(params["summary_file"])
        pfile = params_file(directory / "params" / f"{name}.yaml", name, params)
        cmd += ["--ros-args", "--params-file", str(pfile)]
        if name != exe:
            cmd += ["-r", f"__node:={name}"]
    log = directory / "logs" / f"{name}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as out:
        popen = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                 env={**env, "PYTHONFAULTHANDLER": "1"}, cwd=directory, start_new_session=True)
    return NodeProcess(name=name, exe=exe, cmd=cmd, popen=popen, log=log, summary_file=summary_file)


def run_many(jobs: dict[str, dict[str, Any]], directory: Path, env: dict[str, str], *, parallel: int = 4,
             timeout: float = 120.0) -> dict[str, NodeProcess]:
    """Run entry points that exit by themselves, ``parallel`` at a time. A job is
    {"exe", "params" | "args", "env" (optional, e.g. another domain)}; each runs under directory/<key>/."""
    pending = list(jobs.items())
    running: dict[str, tuple[NodeProcess, float]] = {}
    done: dict[str, NodeProcess] = {}
    try:
        while pending or running:
            while pending and len(running) < parallel:
                key, job = pending.pop(0)
                d = directory / key
                d.mkdir(parents=True, exist_ok=True)
                proc = start_process(d, job.get("env", env), job["exe"], job.get("params"), args=job.get("args"),
                                     summary=job.get("summary", True))
                running[key] = (proc, time.monotonic())
            for key, (proc, started) in list(running.items()):
                if not proc.running():
                    done[key] = running.pop(key)[0]
                elif time.monotonic() - started > timeout:
                    raise AssertionError(f"{key} did not exit within {timeout:g} s\n{proc.kill_with_stacks()}")
            time.sleep(0.02)  # polling for exits, not a readiness wait
    finally:
        for proc, _ in running.values():
            if proc.running():
                os.killpg(proc.pid, signal.SIGKILL)
                proc.popen.wait()
    return done


@dataclass
class Condition:
    """A ready condition: ``check()`` is polled while the probe spins."""

    what: str
    check: Callable[[], bool]

    def __call__(self) -> bool:
        return bool(self.check())


@dataclass
class Ros:
    """One test's graph: the probe node, the processes it started, their files."""

    domain_id: int
    dir: Path
    env: dict[str, str]
    procs: list[NodeProcess] = field(default_factory=list)
    messages: dict[str, list[Any]] = field(default_factory=dict)
    status: list[str] = field(default_factory=list)
    ready_nodes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.node = rclpy.create_node("test_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(String, T.STATUS, lambda m: self.status.append(m.data), latched)
        self.node.create_subscription(String, T.READY, lambda m: self.ready_nodes.append(m.data), latched)

    # --- processes ----------------------------------------------------------------------------
    def launch(self, exe: str, params: dict[str, Any] | None = None, *, name: str | None = None,
               args: Iterable[str] | None = None, ready: Condition | list[Condition] | None = None,
               timeout: float = READY_TIMEOUT, summary: bool = True) -> NodeProcess:
        """Start an entry point. With ``args`` the command line is exactly those arguments (no params
        file); otherwise ``params`` go into <dir>/params/<name>.yaml (plus a summary_file)."""
        proc = start_process(self.dir, self.env, exe, params, name=name, args=args, summary=summary)
        self.procs.append(proc)
        if ready is not None:
            self.wait_for(ready, timeout=timeout, watch=[proc])
        return proc

    def run(self, exe: str, params: dict[str, Any] | None = None, *, timeout: float = 60.0,
            **kw: Any) -> NodeProcess:
        """Start an entry point and wait for it to exit by itself (bad parameters, --help, a timeout)."""
        proc = self.launch(exe, params, **kw)
        proc.wait(timeout)
        return proc

    def stop_all(self, sig: int = signal.SIGINT) -> dict[str, int]:
        """Stop every running process as the runner does (data producers first, the recorder last)."""
        order = [p for p in self.procs if p.exe != "recorder"] + [p for p in self.procs if p.exe == "recorder"]
        return {p.name: p.stop(sig) for p in order}

    def tails(self) -> str:
        return "\n".join(p.tail() for p in self.procs)

    # --- the probe ----------------------------------------------------------------------------
    def qos(self):
        from rpr_interfaces import convert as C

        return C.qos()

    def subscribe(self, topic: str, type_name: str | None = None,
                  callback: Callable[[Any], None] | None = None) -> list[Any]:
        """Record every message of ``topic`` (reliable, deep history) into ``messages[topic]``."""
        received = self.messages.setdefault(topic, [])

        def on_message(msg: Any) -> None:
            received.append(msg)
            if callback is not None:
                callback(msg)

        self.node.create_subscription(msg_class(type_name or T.TOPICS[topic].type), topic, on_message, self.qos())
        return received

    def publisher(self, topic: str, type_name: str | None = None):
        return self.node.create_publisher(msg_class(type_name or T.TOPICS[topic].type), topic, self.qos())

    def spin(self, seconds: float) -> None:
        """Spin the probe for a while (to collect messages; never used as a ready condition)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def wait_for(self, conditions: Condition | list[Condition], *, timeout: float = READY_TIMEOUT,
                 watch: Iterable[NodeProcess] | None = None) -> None:
        """Spin the probe until every condition holds; fail on timeout or when a watched process exits."""
        conds = conditions if isinstance(conditions, list) else [conditions]
        watch = list(self.procs if watch is None else watch)
        deadline = time.monotonic() + timeout
        while True:
            pending = [c for c in conds if not c()]
            if not pending:
                return
            dead = [p for p in watch if not p.running()]
            if dead:
                raise AssertionError(f"{dead[0].name} exited with code {dead[0].returncode} while waiting for "
                                     f"{pending[0].what}\n{dead[0].tail()}")
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout:g} s waiting for {pending[0].what}\n{self.tails()}")
            self.executor.spin_once(timeout_sec=0.01)

    # --- ready conditions ----------------------------------------------------------------------
    def condition(self, what: str, check: Callable[[], bool]) -> Condition:
        return Condition(what, check)

    def publishes(self, topic: str, count: int = 1) -> Condition:
        return Condition(f"{count} publisher(s) on {topic}", lambda: self.node.count_publishers(topic) >= count)

    def subscribes(self, topic: str, count: int = 1) -> Condition:
        return Condition(f"{count} subscriber(s) on {topic}", lambda: self.node.count_subscribers(topic) >= count)

    def matched(self, publisher, count: int = 1) -> Condition:
        """The probe's own publisher is matched to ``count`` subscriptions (so nothing it sends is lost)."""
        return Condition(f"{count} subscription(s) matched to the probe's {publisher.topic_name}",
                         lambda: publisher.get_subscription_count() >= count)

    def got(self, topic: str, count: int = 1) -> Condition:
        return Condition(f"{count} message(s) on {topic}", lambda: len(self.messages.get(topic, ())) >= count)

    def node_ready(self, name: str) -> Condition:
        return Condition(f"{name} on {T.READY}", lambda: name in self.ready_nodes)

    def status_is(self, text: str) -> Condition:
        return Condition(f"{T.STATUS} == {text!r}", lambda: bool(self.status) and self.status[-1] == text)

    def log_contains(self, proc: NodeProcess, text: str) -> Condition:
        return Condition(f"{text!r} in {proc.log}", lambda: text in proc.output())

    def node_seen(self, name: str) -> Condition:
        return Condition(f"node {name} in the graph",
                         lambda: (name, "/") in self.node.get_node_names_and_namespaces())

    def topics_of(self, name: str) -> tuple[dict[str, list[str]], dict[str, list[str]]]:
        """(publishers, subscriptions) of a node: topic -> types, without ROS's own topics. Waits until
        the probe's graph cache knows the node (it lags behind discovery)."""
        self.wait_for(self.node_seen(name), watch=[])
        own = ("/rosout", "/parameter_events")
        pubs = {t: list(ty) for t, ty in self.node.get_publisher_names_and_types_by_node(name, "/") if t not in own}
        subs = {t: list(ty) for t, ty in self.node.get_subscriber_names_and_types_by_node(name, "/") if t not in own}
        return pubs, subs

    # --- teardown -----------------------------------------------------------------------------
    def close(self) -> None:
        for p in self.procs:
            if p.running():
                try:
                    p.popen.send_signal(signal.SIGINT)
                    p.popen.wait(10)
                except subprocess.TimeoutExpired:
                    pass
            if p.running():
                os.killpg(p.pid, signal.SIGKILL)
                p.popen.wait()
        self.executor.shutdown()
        self.node.destroy_node()
        import rclpy

        rclpy.shutdown(context=self.context)


@pytest.fixture
def domain_id():
    """A ROS_DOMAIN_ID no other rpr_arm run on this machine is using, held for the test."""
    claim = claim_domain()
    try:
        yield claim.domain_id
    finally:
        claim.release()


@pytest.fixture
def ros(domain_id, tmp_path, monkeypatch):
    # the probe must discover like the nodes (and rclpy reads this at init)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    env = child_env(domain_id)
    env["MPLBACKEND"] = "Agg"
    graph = Ros(domain_id=domain_id, dir=tmp_path, env=env)
    try:
        yield graph
    finally:
        graph.close()


@pytest.fixture
def launch(ros):
    """launch(exe, params, ready=...) -> NodeProcess (see Ros.launch)."""
    return ros.launch


def demo_copy(directory: Path, duration: float, name: str = "demo_short", **overrides: Any) -> Path:
    """A copy of config/scenarios/demo.yaml in ``directory`` with another duration (and keys)."""
    from rpr_sim.model.config import config_dir

    data = yaml.safe_load((config_dir() / "scenarios" / "demo.yaml").read_text())
    data["duration"] = duration
    data.update(overrides)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture(scope="session")
def entry_points_run():
    """run_many(jobs, directory, env, parallel=..., timeout=...) -> {key: NodeProcess} (exited)."""
    return run_many


@pytest.fixture(scope="session")
def demo_yaml():
    """demo_yaml(directory, duration, name=..., **overrides) -> path (see demo_copy)."""
    return demo_copy


#: the two hosts' addresses: a private /30 that exists only inside the two_hosts namespaces
HOST_ADDR = {"a": "10.231.0.1/30", "b": "10.231.0.2/30"}


@pytest.fixture
def two_hosts():
    """{"a": netns name, "b": netns name, "veth_a": host a's end, "addr_a": its address}: two hosts, as
    two network namespaces joined by a veth pair (HOST_ADDR, a route for multicast on it), deleted
    afterwards. Skipped, with the reason, where namespaces cannot be made."""
    if shutil.which("ip") is None:
        pytest.skip("cannot create network namespaces here: iproute2's `ip` is not installed")
    tag = f"{os.getpid() % 100000}"
    ns = {"a": f"rpr_hostA_{tag}", "b": f"rpr_hostB_{tag}"}
    veth = {"a": f"rpra{tag}", "b": f"rprb{tag}"}
    probe = ip("netns", "add", ns["a"], check=False)
    if probe.returncode != 0:
        pytest.skip(f"this machine forbids network namespaces (ip netns add: {probe.stderr.strip()})")
    try:
        ip("netns", "add", ns["b"])
        ip("link", "add", veth["a"], "netns", ns["a"], "type", "veth", "peer", "name", veth["b"], "netns", ns["b"])
        for h in ("a", "b"):
            ip("-n", ns[h], "addr", "add", HOST_ADDR[h], "dev", veth[h])
            ip("-n", ns[h], "link", "set", "lo", "up")
            ip("-n", ns[h], "link", "set", veth[h], "up")
            ip("-n", ns[h], "route", "add", "224.0.0.0/4", "dev", veth[h])
        yield {**ns, "veth_a": veth["a"], "addr_a": HOST_ADDR["a"].split("/")[0]}
    finally:
        for h in ("a", "b"):
            ip("netns", "del", ns[h], check=False)  # deletes the veth pair with it
        left = ip("netns", "list", check=False).stdout
        assert ns["a"] not in left and ns["b"] not in left, left
