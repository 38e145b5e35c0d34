"""Target 2: the node graph in lockstep against the middleware's ceiling on the same topology.

The ceiling is a minimal rclpy lockstep ping-pong between as many processes as the scenario's graph
has (``graph_spec``): a plant stand-in, trivial responders, and a recorder stand-in, all with the
nodes' executor (rclpy.experimental.EventsExecutor), main loop (``rpr_sim.nodes.common.spin_loop``) and
QoS (``rpr_interfaces.convert.qos()``):

- ``minimal`` (the ceiling of the target): the plant stand-in publishes one 3-joint JointState per
  step; each responder answers it with one JointState stamped the same; the plant advances once every
  answer of step k is in. The recorder stand-in subscribes (raw) to every topic and counts. Each
  responder is placed (``--placement``) as the graph's node it stands in for (``placed_as``).
- ``traffic`` (a diagnostic, not a target): the same processes with the real graph's topics, types,
  message sizes and dependencies: the plant stand-in publishes /clock, /joint_states, /ee_pose,
  /ee_twist, /ee_wrench each step (/plant/diagnostics every 100), a trajectory stand-in answers /clock
  with /joint_reference, a controller stand-in answers once /joint_states and /joint_reference of step
  k are in with /effort_command and /controller/state, and (when the graph has an environment node) an
  environment stand-in answers /ee_pose and /ee_twist (in free space /ee_pose alone, as the node does)
  with /contact_wrench, which the plant stand-in waits for as well. Pre-encoded messages, stamps patched in place,
  raw subscriptions: no physics, no law, no conversion. ``minimal`` → ``traffic`` is what the message
  pattern costs; ``traffic`` → the real graph is the Python work inside the nodes.
- ``traffic_prefetch`` (a diagnostic): ``traffic`` with the trajectory hop off the critical path: the
  trajectory stand-in answers /clock t_k with the reference of t_{k+1} (a pure function of time), so
  the controller stand-in has it before /joint_states of step k+1 arrives.

Every stand-in writes a JSON summary (counts, CPU seconds while stepping). Run a stand-in by hand with
``python -m bench.graph --role plant --variant minimal --responders 2 --steps 10000 --summary x.json``.

The real graph is measured by :func:`run_node_graph`: a side listener on /plant/diagnostics (every
100 steps) gives the steady stepping rate, /proc gives each node's CPU time per step, and optionally
py-spy records each node for a few seconds (in a separate run, so the timed run is not perturbed).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
_STAMP = struct.Struct("<iI")
NS = 1_000_000_000
PERIOD_NS = 1_000_000
CLK_TCK = os.sysconf("SC_CLK_TCK")

# ----------------------------------------------------------------------------------------------------
# message templates (CDR bytes, the stamp at offset 4 in every one of them)


def _templates() -> dict[str, tuple[str, bytes]]:
    """topic -> (type, CDR bytes) with the sizes the real graph publishes (3 joints, real names)."""
    from rpr_interfaces.topics import BASE_FRAME
    from rpr_interfaces.wire import encode, header

    names = ["joint1", "joint2", "joint3"]
    q = [0.1234567, 0.1500001, -0.2345678]

    framed, bare = header(0, BASE_FRAME), header(0, "")  # a stamped pose names its frame, a JointState not
    v3 = {"x": 0.1, "y": -0.2, "z": 0.3}
    diag_values = [{"key": k, "value": "0"} for k in (
        "step", "rejected_commands", "rejected_wrenches", "clamped_wrenches", "saturation_events",
        "safe_hold_steps", "watchdog_trips")]
    msgs = {
        "/clock": ("rosgraph_msgs/msg/Clock", {"clock": {"sec": 0, "nanosec": 0}}),
        "/joint_states": ("sensor_msgs/msg/JointState",
                          {"header": bare, "name": names, "position": q, "velocity": q, "effort": q}),
        "/ee_pose": ("geometry_msgs/msg/PoseStamped",
                     {"header": framed, "pose": {"position": v3, "orientation": (0.1, 0.2, 0.3, 0.9)}}),
        "/ee_twist": ("geometry_msgs/msg/TwistStamped", {"header": framed, "twist": {"linear": v3, "angular": v3}}),
        "/ee_wrench": ("geometry_msgs/msg/WrenchStamped", {"header": framed, "wrench": {"force": v3, "torque": v3}}),
        "/contact_wrench": ("geometry_msgs/msg/WrenchStamped",
                            {"header": framed, "wrench": {"force": v3, "torque": v3}}),
        "/plant/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", {"header": bare, "status": [{
            "level": 0, "name": "plant", "message": "running", "hardware_id": "rpr", "values": diag_values}]}),
        "/joint_reference": ("trajectory_msgs/msg/JointTrajectory", {
            "header": bare, "joint_names": names,
            "points": [{"positions": q, "velocities": q, "accelerations": q}]}),
        "/effort_command": ("sensor_msgs/msg/JointState", {"header": bare, "name": names, "effort": q}),
        "/controller/state": ("sensor_msgs/msg/JointState", {
            "header": bare, "name": [f"error_{n}" for n in names] + [f"error_rate_{n}" for n in names],
            "position": q + q}),
        "/bench/tick": ("sensor_msgs/msg/JointState",
                        {"header": bare, "name": names, "position": q, "velocity": q, "effort": q}),
    }
    return {topic: (type_name, bytes(encode(type_name, m))) for topic, (type_name, m) in msgs.items()}


def _stamped(template: bytes, k: int) -> bytes:
    buf = bytearray(template)
    t = k * PERIOD_NS
    _STAMP.pack_into(buf, 4, t // NS, t % NS)
    return bytes(buf)


def _step_of(data: bytes) -> int:
    sec, nsec = _STAMP.unpack_from(data, 4)
    return (sec * NS + nsec) // PERIOD_NS


def _import_type(type_name: str):
    import importlib

    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


# ----------------------------------------------------------------------------------------------------
# the stand-ins (one per process)

VARIANTS = ("minimal", "traffic", "traffic_prefetch")
TRAFFIC_PLANT = ("/clock", "/joint_states", "/ee_pose", "/ee_twist", "/ee_wrench")
TRAFFIC_ALL = (*TRAFFIC_PLANT, "/plant/diagnostics", "/joint_reference", "/effort_command", "/controller/state")


def _topology(variant: str, responders: int, free_space: bool = False) -> dict[str, Any]:
    """Who publishes what and who waits for what, per role."""
    if variant == "minimal":
        answers = [f"/bench/answer{i}" for i in range(responders)]
        return {"plant_pub": ["/bench/tick"], "plant_waits": answers, "all": ["/bench/tick", *answers],
                "responders": [{"name": f"responder{i}", "waits": ["/bench/tick"], "pub": [answers[i]]}
                               for i in range(responders)]}
    if variant in ("traffic", "traffic_prefetch"):
        if responders not in (2, 3):
            raise ValueError("the traffic variant mirrors the bench graph: a trajectory, a controller and "
                             f"optionally an environment (2 or 3 responders, not {responders})")
        chain = [{"name": "trajectory", "waits": ["/clock"], "pub": ["/joint_reference"]},
                 {"name": "controller", "waits": ["/joint_states", "/joint_reference"],
                  "pub": ["/effort_command", "/controller/state"]}]
        plant_waits, everything = ["/effort_command"], list(TRAFFIC_ALL)
        if responders == 3:  # the environment node: /ee_pose and /ee_twist of step k -> /contact_wrench k
            waits = ["/ee_pose"] if free_space else ["/ee_pose", "/ee_twist"]
            chain.append({"name": "environment", "waits": waits, "pub": ["/contact_wrench"]})
            plant_waits.append("/contact_wrench")
            everything.append("/contact_wrench")
        return {"plant_pub": list(TRAFFIC_PLANT), "plant_waits": plant_waits, "all": everything,
                "responders": chain}
    raise ValueError(f"unknown variant {variant}")


def standin_main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.graph", description="a ceiling stand-in process")
    p.add_argument("--role", required=True)  # plant | recorder | responder<i> | trajectory | controller
    p.add_argument("--variant", default="minimal", choices=VARIANTS)
    p.add_argument("--responders", type=int, default=2)
    p.add_argument("--free-space", action="store_true", help="traffic: the environment reads /ee_pose alone")
    p.add_argument("--steps", type=int, default=10000)
    p.add_argument("--summary", required=True)
    p.add_argument("--timeout", type=float, default=30.0)
    a = p.parse_args(argv)

    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String

    from rpr_interfaces.convert import qos

    topo = _topology(a.variant, a.responders, a.free_space)
    templates = _templates()
    for i in range(a.responders):
        templates[f"/bench/answer{i}"] = templates["/bench/tick"]
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"bench_{a.role}")
    ex = EventsExecutor()
    ex.add_node(node)
    q = qos()
    latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    state: dict[str, Any] = {"stop": False, "counts": Counter(), "cpu0": None, "cpu1": None, "t0": None, "t1": None}

    from rclpy.task import Future

    from rpr_sim.nodes.common import spin_loop

    stop_future = Future()
    spin = spin_loop(ex, stop_future, events=True)  # the nodes' main loop (rpr_sim.nodes.common.run_node)

    def on_signal(_s, _f):
        state["stop"] = True
        if not stop_future.done():
            stop_future.set_result(True)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    ready_pub = node.create_publisher(String, "/bench/ready", latched)
    pubs: dict[str, Any] = {}
    subs: dict[str, Any] = {}
    expected_subs: dict[str, int] = {}

    publish_s: Counter = Counter()

    def timed_publish(topic: str, data: bytes) -> None:
        t0 = time.perf_counter()
        pubs[topic].publish(data)
        publish_s[topic] += time.perf_counter() - t0
        state["counts"][topic] += 1

    def publisher(topic: str, n_subscribers: int) -> None:
        pubs[topic] = node.create_publisher(_import_type(templates[topic][0]), topic, q)
        expected_subs[topic] = n_subscribers

    # who subscribes to each topic: the recorder to all; the plant to its waits; responders to theirs
    def subscribers_of(topic: str) -> int:
        n = 1  # the recorder
        n += topic in topo["plant_waits"]
        n += sum(topic in r["waits"] for r in topo["responders"])
        return n

    role = a.role
    if role == "plant":
        for t in topo["plant_pub"]:
            publisher(t, subscribers_of(t))
        if a.variant != "minimal":
            publisher("/plant/diagnostics", subscribers_of("/plant/diagnostics"))
        pending: Counter = Counter()
        waits = topo["plant_waits"]
        k_box = {"k": 0}
        tpl = {t: templates[t][1] for t in pubs}

        def publish_step(k: int) -> None:
            for t in topo["plant_pub"]:
                timed_publish(t, _stamped(tpl[t], k))
            if a.variant != "minimal" and k % 100 == 0:
                timed_publish("/plant/diagnostics", _stamped(tpl["/plant/diagnostics"], k))

        def on_answer(data: bytes) -> None:
            k = _step_of(data)
            pending[k] += 1
            if k != k_box["k"] or pending[k] < len(waits):
                return
            del pending[k]
            if k >= a.steps:
                state["t1"], state["cpu1"] = time.perf_counter(), time.process_time()
                state["done_monotonic"] = time.monotonic()
                state["done"] = True  # keep spinning until SIGINT (as the plant does): nothing in flight is lost
                write_summary()
                return
            k_box["k"] = k + 1
            publish_step(k + 1)

        for t in waits:
            subs[t] = node.create_subscription(_import_type(templates[t][0]), t, on_answer, q, raw=True)
        peers = {r["name"] for r in topo["responders"]} | {"recorder"}
        ready: set[str] = set()
        node.create_subscription(String, "/bench/ready", lambda m: ready.add(m.data), latched)
    elif role == "recorder":
        state["range"] = {}
        last_step = {t: (a.steps // 100 * 100 if t == "/plant/diagnostics" else a.steps) for t in topo["all"]}
        complete: set[str] = set()

        def counter(topic: str):
            def cb(data: bytes) -> None:
                state["counts"][topic] += 1
                k = _step_of(data)
                lo, hi = state["range"].get(topic, (k, k))
                state["range"][topic] = (min(lo, k), max(hi, k))
                if k >= last_step[topic]:
                    complete.add(topic)
                    if len(complete) == len(last_step):  # everything of the last step is in: say so
                        state["complete_at"] = time.monotonic()
                        write_summary()
                state["last"] = time.monotonic()
                if state["cpu0"] is None:
                    state["cpu0"] = time.process_time()
                state["cpu1"] = time.process_time()
            return cb

        for t in topo["all"]:
            subs[t] = node.create_subscription(_import_type(templates[t][0]), t, counter(t), q, raw=True)
    else:
        me = next(r for r in topo["responders"] if r["name"] == role)
        for t in me["pub"]:
            publisher(t, subscribers_of(t))
        got: dict[str, set[int]] = {t: set() for t in me["waits"]}
        tpl = {t: templates[t][1] for t in me["pub"]}
        ahead = 1 if (a.variant == "traffic_prefetch" and role == "trajectory") else 0

        def waiter(topic: str):
            def cb(data: bytes) -> None:
                k = _step_of(data)
                if state["cpu0"] is None:
                    state["cpu0"] = time.process_time()
                got[topic].add(k)
                if all(k in s for s in got.values()):
                    for s in got.values():
                        s.discard(k)
                    for t in me["pub"]:
                        timed_publish(t, _stamped(tpl[t], k + ahead))
                    state["cpu1"] = time.process_time()
            return cb

        for t in me["waits"]:
            subs[t] = node.create_subscription(_import_type(templates[t][0]), t, waiter(t), q, raw=True)

    def write_summary(code: int = 0) -> None:
        summary = {"role": role, "variant": a.variant, "counts": dict(state["counts"]), "exit_code": code,
                   "publish_us": {t: 1e6 * publish_s[t] / n for t, n in state["counts"].items() if t in publish_s}}
        if state["cpu0"] is not None and state["cpu1"] is not None:
            summary["cpu_s"] = state["cpu1"] - state["cpu0"]
        if role == "plant" and state["t1"] is not None:
            summary["steps"] = a.steps
            summary["wall_s"] = state["t1"] - state["t0"]
        if "range" in state:
            summary["step_range"] = state["range"]
        for key in ("t0_monotonic", "done_monotonic", "complete_at"):
            if key in state:
                summary[key] = state[key]
        tmp = Path(a.summary + ".tmp")
        tmp.write_text(json.dumps(summary, indent=2) + "\n")
        tmp.replace(a.summary)

    # readiness by matching, as the nodes do
    deadline = time.monotonic() + a.timeout
    code = 0
    try:
        while not state["stop"]:
            missing = [t for t, p in pubs.items() if p.get_subscription_count() < expected_subs[t]]
            missing += [t for t, s in subs.items() if s.get_publisher_count() < 1]
            if not missing:
                break
            if time.monotonic() > deadline:
                raise TimeoutError(f"{role}: not matched after {a.timeout:g} s: {missing}")
            ex.spin_once(timeout_sec=0.02)
        if role == "plant":
            while not state["stop"] and not peers <= ready:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"plant: peers not ready: {sorted(peers - ready)}")
                ex.spin_once(timeout_sec=0.02)
            state["t0"], state["cpu0"] = time.perf_counter(), time.process_time()
            state["t0_monotonic"] = time.monotonic()
            publish_step(0)
            last_k, last_change = 0, time.monotonic()
            while not state["stop"]:
                spin()
                if k_box["k"] != last_k:
                    last_k, last_change = k_box["k"], time.monotonic()
                elif not state.get("done") and time.monotonic() - last_change > a.timeout:
                    raise TimeoutError(f"plant: stalled at step {last_k}")
        else:
            if role == "trajectory" and a.variant == "traffic_prefetch":
                for t in pubs:  # the reference of step 0, before the plant starts (matched: delivered)
                    timed_publish(t, _stamped(templates[t][1], 0))
            ready_pub.publish(String(data=role))
            while not state["stop"]:
                spin()
            if role == "recorder":  # drain what is still in flight, as the recorder does
                state["last"] = state.get("last", time.monotonic())
                end = time.monotonic() + 10.0
                while time.monotonic() - state["last"] < 0.3 and time.monotonic() < end:
                    ex.spin_once(timeout_sec=0.05)
    except TimeoutError as exc:
        print(str(exc), file=sys.stderr)
        code = 1
    write_summary(code)
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown()
    return code


# ----------------------------------------------------------------------------------------------------
# running the ceiling from the bench


def _free_domain() -> int:
    from rpr_sim.tools.domain import claim_domain

    claim = claim_domain()
    domain = claim.domain_id
    claim.release()
    return domain


def run_ceiling(variant: str, processes: int, steps: int, workdir: Path, timeout: float = 120.0,
                placement: str = "off", placed_as: list[str] | None = None,
                free_space: bool = False) -> dict[str, Any]:
    """Start the stand-ins (a plant, processes - 2 responders, a recorder), step, stop, collect.
    ``placement`` as rpr-run's --placement (rpr_sim.tools.runner.placement_of), by role: the plant stand-in as
    the plant, the recorder's as the recorder. The minimal variant's responders are placed as the
    executables in ``placed_as`` (the graph's nodes besides the plant and the recorder, in order; without
    it, as controllers, on the chain); the traffic variants' stand-ins as the roles they are named after.
    ``free_space``: the traffic variants' environment stand-in reads /ee_pose alone, as the node does."""
    from rpr_sim.tools.domain import claim_domain
    from rpr_sim.tools.runner import NodeSpec, child_env, place_fallback, place_process, placement_of, stop_process

    responders = processes - 2
    if responders < 1:
        raise ValueError("a ceiling needs at least 3 processes (plant, a responder, the recorder)")
    topo = _topology(variant, responders, free_space)
    roles = ["recorder", *(r["name"] for r in topo["responders"]), "plant"]
    exe = {r: r for r in roles}
    if variant == "minimal" and placed_as is not None:
        if len(placed_as) != responders:
            raise ValueError(f"placed_as names {len(placed_as)} executables for {responders} responders")
        exe.update({r["name"]: e for r, e in zip(topo["responders"], placed_as, strict=True)})
    where = placement_of([NodeSpec(r, exe[r], {}) for r in roles], "lockstep", placement)
    workdir.mkdir(parents=True, exist_ok=True)
    claim = claim_domain()
    env = child_env(claim.domain_id)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    for role in roles:
        (workdir / f"{variant}_{role}.json").unlink(missing_ok=True)
    procs: dict[str, subprocess.Popen] = {}
    logs = {}
    t_start = time.monotonic()
    try:
        for role in roles:
            logs[role] = open(workdir / f"{variant}_{role}.log", "w")
            procs[role] = subprocess.Popen(
                [sys.executable, "-m", "bench.graph", "--role", role, "--variant", variant, "--responders",
                 str(responders), "--steps", str(steps), "--summary", str(workdir / f"{variant}_{role}.json"),
                 *(["--free-space"] if free_space else [])],
                cwd=REPO, env=env, stdout=logs[role], stderr=subprocess.STDOUT, start_new_session=True)
            if role in where:
                try:
                    place_process(procs[role].pid, where[role])
                except OSError:  # SCHED_FIFO refused: its fallback, as rpr-run does
                    fallback, _ = place_fallback(procs[role].pid, where[role])
                    if fallback is None:
                        del where[role]
                    else:
                        where[role] = fallback
        plant_summary = workdir / f"{variant}_plant.json"
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and procs["plant"].poll() is None and not plant_summary.exists():
            time.sleep(0.05)
        recorder_summary = workdir / f"{variant}_recorder.json"
        drain = time.monotonic() + 30.0  # let the recorder catch up before the producers go away
        while time.monotonic() < drain and procs["recorder"].poll() is None and not recorder_summary.exists():
            time.sleep(0.05)
        for role in roles:  # the producers first, the recorder last (it drains), as the runner does
            if role != "recorder":
                stop_process(procs[role], 10.0)
        stop_process(procs["recorder"], 20.0)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        for f in logs.values():
            f.close()
        claim.release()
    summaries = {}
    for role in roles:
        f = workdir / f"{variant}_{role}.json"
        summaries[role] = json.loads(f.read_text()) if f.exists() else {"exit_code": procs[role].returncode}
    plant = summaries["plant"]
    out: dict[str, Any] = {"variant": variant, "processes": processes, "steps": steps, "placement": placement,
                           "where": {r: p.as_dict() for r, p in where.items()},
                           "total_wall_s": time.monotonic() - t_start, "roles": summaries}
    if "wall_s" not in plant:
        tail = (workdir / f"{variant}_plant.log").read_text()[-500:]
        out["error"] = f"the plant stand-in did not finish: {tail.strip()}"
        return out
    out["steps_per_s"] = steps / plant["wall_s"]
    published: Counter = Counter()
    for role, s in summaries.items():
        if role != "recorder":
            published.update(s.get("counts", {}))
    received = summaries["recorder"].get("counts", {})
    out["published"] = dict(published)
    out["recorded"] = dict(received)
    out["lost"] = {t: n - received.get(t, 0) for t, n in published.items() if received.get(t, 0) != n}
    out["cpu_us_per_step"] = {r: 1e6 * s["cpu_s"] / steps for r, s in summaries.items() if "cpu_s" in s}
    out["publish_us"] = {r: s["publish_us"] for r, s in summaries.items() if s.get("publish_us")}
    rec = summaries["recorder"]
    if "complete_at" in rec and "t0_monotonic" in plant:
        out["recorder_lag_s"] = max(0.0, rec["complete_at"] - plant["done_monotonic"])
        out["steps_per_s_recorded"] = steps / (rec["complete_at"] - plant["t0_monotonic"])
    return out


# ----------------------------------------------------------------------------------------------------
# the real node graph: rate from /plant/diagnostics, CPU per node from /proc, py-spy per node


def _children() -> dict[str, int]:
    """Node name -> pid of this process's children started with '--params-file .../params/<name>.yaml'."""
    me = os.getpid()
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid != me:
                continue
            args = Path(f"/proc/{d}/cmdline").read_bytes().replace(b"\0", b" ").split()  # a forked node's: spaces
        except (OSError, ValueError, IndexError):
            continue
        for i, arg in enumerate(args):
            if arg == b"--params-file" and i + 1 < len(args):
                out[Path(args[i + 1].decode()).stem] = int(d)
    return out


def _cpu_seconds(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime + stime


class DiagnosticsListener:
    """A thread with its own rclpy context on the run's domain: (monotonic time, step) per
    /plant/diagnostics message, and callbacks at given steps."""

    def __init__(self, domain_id: int):
        self.domain_id = domain_id
        self.samples: list[tuple[float, int]] = []
        self.hooks: list[tuple[int, Any]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self.error: str | None = None

    def graph_snapshot(self) -> dict[str, Any]:
        """Subscribers per topic (node names) as the middleware sees them: what each publish fans out to."""
        node = getattr(self, "_node", None)
        if node is None:
            return {}
        out = {}
        for topic, _types in node.get_topic_names_and_types():
            subs = [i.node_name for i in node.get_subscriptions_info_by_topic(topic) if i.node_name != "bench_listener"]
            pubs = [i.node_name for i in node.get_publishers_info_by_topic(topic)]
            out[topic] = {"publishers": sorted(pubs), "subscriptions": sorted(subs)}
        return out

    def at_step(self, step: int, fn) -> None:
        self.hooks.append((step, fn))

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(10.0)

    def _spin(self) -> None:
        try:
            import rclpy
            from diagnostic_msgs.msg import DiagnosticArray
            from rclpy.executors import SingleThreadedExecutor

            ctx = rclpy.Context()
            rclpy.init(context=ctx, domain_id=self.domain_id)
            node = rclpy.create_node("bench_listener", context=ctx)
            self._node = node

            def on_diag(msg) -> None:
                now = time.monotonic()
                for st in msg.status:
                    for kv in st.values:
                        if kv.key == "step":
                            step = int(kv.value)
                            self.samples.append((now, step))
                            for hook in list(self.hooks):
                                if step >= hook[0]:
                                    self.hooks.remove(hook)
                                    threading.Thread(target=hook[1], daemon=True).start()

            node.create_subscription(DiagnosticArray, "/plant/diagnostics", on_diag, 100)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            while not self._stop.is_set():
                ex.spin_once(timeout_sec=0.05)
            ex.shutdown()
            self._node = None
            node.destroy_node()
            rclpy.shutdown(context=ctx)
        except Exception as exc:  # reported, never fatal to the run
            self.error = f"{type(exc).__name__}: {exc}"

    def rate(self, lo: float = 0.1, hi: float = 0.9, total: int | None = None) -> float | None:
        """Steps per second between the samples at fractions lo and hi of the run (steady state)."""
        s = self.samples
        if len(s) < 3:
            return None
        total = total or s[-1][1]
        inner = [x for x in s if lo * total <= x[1] <= hi * total] or s
        (t0, k0), (t1, k1) = inner[0], inner[-1]
        return (k1 - k0) / (t1 - t0) if t1 > t0 else None


def _library(frame: str) -> str:
    """The shared object of a native frame ('fn (libfoo.so.1)' -> 'libfoo'), or 'python' for a .py frame."""
    if ".py:" in frame:
        return "python code"
    lib = frame.rpartition("(")[2].rstrip(")")
    lib = lib.rsplit("/", 1)[-1]
    for cut in (".cpython", ".so"):
        lib = lib.split(cut)[0]
    return lib or "?"


IDLE_FUNCTIONS = ("pthread_cond_timedwait", "pthread_cond_wait", "pthread_cond_clockwait", "epoll_wait", "poll ",
                  "ppoll", "select ", "sem_timedwait", "sem_wait", "nanosleep", "clock_nanosleep",
                  "__futex_abstimed_wait")


def _idle(frames: list[str]) -> bool:
    """A native stack parked in a wait (py-spy --native cannot tell idle threads apart by itself)."""
    return any(f.startswith(IDLE_FUNCTIONS) for f in frames)


def py_spy_top(raw: str, top: int = 12) -> dict[str, Any]:
    """From py-spy's raw (collapsed) output: the top Python frames by self time (a frame's own line plus
    the C it calls, i.e. the deepest Python frame of each sample), by total time, and, for --native
    stacks, the native leaf frames and the shared objects the time is spent in."""
    own: Counter = Counter()
    total: Counter = Counter()
    native: Counter = Counter()
    libs: Counter = Counter()
    n = idle = 0
    for line in raw.splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack or not count.isdigit():
            continue
        c = int(count)
        frames = [f for f in stack.split(";") if f]
        py = [f for f in frames if ".py:" in f]
        if not frames:
            continue
        if _idle(frames):
            idle += c
            continue
        n += c
        if py:
            own[py[-1]] += c
            for f in set(py):
                total[f] += c
        if frames[-1] not in py:
            native[frames[-1]] += c
        libs[_library(frames[-1])] += c
    pct = (lambda v: round(100.0 * v / n, 1)) if n else (lambda v: 0.0)
    out = {"samples": n, "idle_samples": idle,
           "self": [{"frame": f, "pct": pct(c)} for f, c in own.most_common(top)],
           "total": [{"frame": f, "pct": pct(c)} for f, c in total.most_common(top)]}
    if native:
        out["native_leaf"] = [{"frame": f, "pct": pct(c)} for f, c in native.most_common(top)]
        out["by_library"] = [{"library": f, "pct": pct(c)} for f, c in libs.most_common(top)]
    return out


def _py_spy(pid: int, seconds: float, out: Path, native: bool = False) -> dict[str, Any]:
    """py-spy record of a running process. Non-blocking (no pauses) unless ``native`` (C/C++ frames too,
    which needs the process paused at each sample: use it on a run that is not timed)."""
    exe = Path(sys.executable).parent / "py-spy"
    rate = 100 if native else 250
    cmd = [str(exe if exe.exists() else "py-spy"), "record", "--pid", str(pid), "--duration", str(int(seconds)),
           "--rate", str(rate), "--format", "raw", "-o", str(out), "--native" if native else "--nonblocking"]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return {"error": f"py-spy: {exc}"}
    if not out.exists():
        return {"error": f"py-spy wrote nothing: {(r.stderr or r.stdout).strip().splitlines()[:1]}"}
    result = py_spy_top(out.read_text())
    result["busy_fraction"] = round(result["samples"] / (rate * seconds), 3)  # idle samples are not recorded
    result["mode"] = "native (blocking)" if native else "python (non-blocking)"
    return result


def run_node_graph(sc, out: Path, *, mode: str = "lockstep", profile_seconds: float = 0.0, native: bool = True,
                   full_run: bool = True, cpu_window: tuple[float, float] = (0.1, 0.9),
                   placement: str = "auto", record: bool = True) -> dict[str, Any]:
    """Run the scenario's node graph (with the recorder unless ``record`` is False) and measure it from
    the outside.

    ``full_run``: through ``rpr_sim.tools.runner.run_scenario`` (as ``rpr-run`` does, figures off), else
    through ``run_graph`` alone (no report step). ``profile_seconds`` > 0: py-spy records every node
    for that long once the run is 10% through, with native frames when ``native`` (this perturbs the
    run: time another one).
    """
    from rpr_sim.tools.cli import RunFailed
    from rpr_sim.tools.runner import run_graph, run_scenario

    domain = _free_domain()
    listener = DiagnosticsListener(domain)
    cpu: dict[str, dict[str, Any]] = {}
    graph_info: dict[str, Any] = {}
    profiles: dict[str, Any] = {}
    N = sc.steps

    def sample_cpu(tag: str) -> None:
        try:  # at both samples: the listener joined late and may not have discovered every endpoint at first
            snap = listener.graph_snapshot()
            size = sum(len(v["subscriptions"]) for v in snap.values())
            if size >= sum(len(v["subscriptions"]) for v in graph_info.get("topics", {}).values()):
                graph_info["topics"] = snap
        except Exception as exc:  # introspection is a diagnostic only
            graph_info["error"] = f"{type(exc).__name__}: {exc}"
        cpu[tag] = {"time": time.monotonic(), "steps": listener.samples[-1][1] if listener.samples else 0,
                    "cpu": {name: _cpu_seconds(pid) for name, pid in _children().items()}}

    def profile() -> None:
        threads = []
        for name, pid in _children().items():
            def one(name=name, pid=pid):  # Python frames without pausing the process, then native frames
                profiles[name] = _py_spy(pid, profile_seconds, out / f"pyspy_{name}.txt")
                if native:
                    profiles[name]["native"] = _py_spy(pid, profile_seconds, out / f"pyspy_native_{name}.txt",
                                                       native=True)
            th = threading.Thread(target=one, daemon=True)
            th.start()
            threads.append(th)
        for th in threads:
            th.join()

    listener.at_step(int(cpu_window[0] * N), lambda: sample_cpu("start"))
    listener.at_step(int(cpu_window[1] * N), lambda: sample_cpu("end"))
    prof_thread = {}
    if profile_seconds > 0:
        def start_profile():
            prof_thread["t"] = threading.current_thread()
            profile()
        listener.at_step(int(0.1 * N), start_profile)
    listener.start()
    result: dict[str, Any] = {"mode": mode, "steps": N, "domain_id": domain, "placement": placement,
                              "record": record}
    t0 = time.monotonic()
    try:
        if full_run:
            info = run_scenario(sc.file, out, mode, False, domain_id=domain, record=record, quiet=True,
                                figures=False, placement=placement)
        else:
            out.mkdir(parents=True, exist_ok=True)
            info = run_graph(sc, out, mode, domain_id=domain, record=record, quiet=True, placement=placement)
        result["ok"] = True
    except RunFailed as exc:
        info = {}
        result["ok"] = False
        result["error"] = str(exc).splitlines()[0]
    except Exception as exc:  # after the graph ran: the report step (figures, metrics) is not what we time
        run_json = out / "run.json"
        if not run_json.exists():
            raise
        info = json.loads(run_json.read_text())
        result["ok"] = True
        result["report_error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    result["call_wall_s"] = time.monotonic() - t0
    if profile_seconds > 0:
        deadline = time.monotonic() + 2 * profile_seconds + 60
        while len(profiles) < 1 and time.monotonic() < deadline and "t" in prof_thread:
            time.sleep(0.2)
        if "t" in prof_thread:
            prof_thread["t"].join(max(0.0, deadline - time.monotonic()))
    listener.stop()
    result["listener_error"] = listener.error
    result["runner_wall_s"] = info.get("wall_time")
    result["runner_rtf"] = (sc.steps * sc.period / info["wall_time"]) if info.get("wall_time") else None
    summaries = info.get("summaries") or {}
    if not summaries and (out / "summaries").is_dir():  # a failed run still leaves the nodes' summaries
        for f in sorted((out / "summaries").glob("*.json")):
            try:
                summaries[f.stem] = json.loads(f.read_text())
            except (OSError, ValueError):
                pass
    result["summaries"] = summaries
    result["placement_applied"] = {"set": info.get("placement"), "refused": info.get("placement_refused")}
    result["counters"] = info.get("counters") or summaries.get("plant", {}).get("counters", {})
    rate = listener.rate(*cpu_window, total=N)
    result["steps_per_s"] = rate
    result["rtf"] = rate * sc.period if rate else None
    if "start" in cpu and "end" in cpu:
        a, b = cpu["start"], cpu["end"]
        dk = b["steps"] - a["steps"]
        dt = b["time"] - a["time"]
        result["cpu_us_per_step"] = {n: 1e6 * (b["cpu"][n] - a["cpu"][n]) / dk for n in b["cpu"]
                                     if a["cpu"].get(n) is not None and b["cpu"][n] is not None and dk > 0}
        result["cpu_utilisation"] = {n: round(1e-6 * v * dk / dt, 3) for n, v in result["cpu_us_per_step"].items()}
    if graph_info:
        result["graph_topics"] = graph_info.get("topics", {})
    if profiles:
        result["profiles"] = profiles
    return result


if __name__ == "__main__":
    sys.exit(standin_main())
