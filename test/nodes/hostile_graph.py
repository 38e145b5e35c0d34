"""A hostile process beside a lockstep run (test_hostile_graph.py): a plain rclpy node that publishes
garbage, serialised by hand, on every input topic of every node of the run, at a steady rate.

    python hostile_graph.py SPEC.json

SPEC: {"period_ns", "joint_names", "rate_hz", "out", "topics": {topic: subscribers to wait for}}.
It waits until each of its publishers has matched that many subscriptions (never a fixed sleep), then
every 1/rate_hz s publishes one message on each topic, cycling through that topic's kinds, until the
plant says ``done`` on /rpr/status (or SIGINT/SIGTERM). It writes to ``out``: per topic, how many of each
kind it sent in all and while the plant was ``running``, and every payload it sent (hex) with the
time.monotonic() of its publish, so that the test can tell its messages from the run's in the bag.

Every kind is garbage: the buffer is no message of the topic's type, or it carries wrong joint names, a
wrong size, NaN or Inf, or a stamp that is certainly not the current step's: at least PAST steps behind
the newest /clock seen (negative before the first), FUTURE steps ahead of it, or off the step grid. A
well-formed message stamped with the current step is no garbage but a spoof: the lockstep protocol takes
it from any publisher of the domain (a run is closed to other hosts, not to this one), so none is sent.
"""

from __future__ import annotations

import json
import math
import random
import signal
import sys
import time
from pathlib import Path

PAST = 50  # steps behind the newest /clock seen
NEAR = 3  # steps ahead: a slot the run fills itself later (or already has, with the trajectory's lookahead)
FUTURE = 100_000  # steps ahead: never reached in the run


def main(spec_path: str) -> int:
    started = time.monotonic()
    spec = json.loads(Path(spec_path).read_text())
    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    from rpr_interfaces import topics as T
    from rpr_interfaces import wire as W

    stop = {"now": False}
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.update(now=True))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("hostile")
    data_qos = QoSProfile(depth=T.DATA_QOS_DEPTH, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    latched_qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
    period, names = int(spec["period_ns"]), list(spec["joint_names"])
    n = len(names)
    rng = random.Random(18)
    seen = {"clock": None, "status": ""}

    def on_clock(data: bytes) -> None:
        """The plant's step, from /clock, where this node's own garbage arrives too: a clock counts only on
        the step grid and at most 1000 steps ahead of the newest one."""
        try:
            t = W.read_clock(data)
        except ValueError:
            return
        if t % period == 0 and 0 <= t <= (seen["clock"] or 0) + 1000 * period:
            seen["clock"] = max(t, seen["clock"] or 0)

    def on_status(msg) -> None:
        seen["status"] = msg.data

    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    node.create_subscription(Clock, T.CLOCK, on_clock, data_qos, raw=True)
    node.create_subscription(String, T.STATUS, on_status, latched_qos)

    def now_k() -> int:
        return -1 if seen["clock"] is None else seen["clock"] // period

    def past() -> int:  # at least PAST steps before any step the plant is at or will be at
        return (now_k() - PAST) * period

    def near() -> int:
        return (max(now_k(), 0) + NEAR) * period

    def future() -> int:
        return (max(now_k(), 0) + FUTURE) * period

    def off_grid() -> int:
        return max(now_k(), 0) * period + period // 2

    def noise(valid: bytes) -> bytes:  # random bytes, sometimes behind a valid CDR header
        body = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 2 * len(valid))))
        return (valid[:4] + body) if rng.random() < 0.5 else body

    def truncated(valid: bytes) -> bytes:
        """A valid buffer cut inside the length of its frame_id, right after the stamp. (Cut further on,
        the zeros Fast DDS pads a payload with to 4 bytes can complete it: a JointState cut after its
        velocities is a valid one without efforts.)"""
        return valid[:rng.randrange(12, 16)]

    good_q = [0.1] * n
    wrong = [f"hostile_{i}" for i in range(n)]
    nan, inf = math.nan, math.inf

    def joint_state(t, nm, q=None, qd=None, e=None) -> bytes:
        return W.encode(T.TOPICS[T.JOINT_STATES].type, W.joint_state(t, nm, q, qd, e))

    def reference(t, nm, p, v, a) -> bytes:
        return W.encode(T.TOPICS[T.JOINT_REFERENCE].type, W.joint_reference(t, nm, p, v, a))

    def wrench(t, w) -> bytes:
        return W.encode(T.TOPICS[T.CONTACT_WRENCH].type, W.wrench_stamped(t, w))

    def pose(t, p) -> bytes:
        return W.encode(T.TOPICS[T.EE_POSE].type, W.pose_stamped(t, p, [0.0, 0.0, 0.0, 1.0]))

    def twist(t, v) -> bytes:
        return W.encode(T.TOPICS[T.EE_TWIST].type, W.twist_stamped(t, v))

    def clock(t) -> bytes:
        return W.clock_bytes(t)

    def string(s: str) -> bytes:
        return W.encode("std_msgs/msg/String", {"data": s})

    z6 = [0.0] * 6
    makers = {  # topic -> kind -> the garbage of that kind, made now
        T.EFFORT_COMMAND: {
            "random": lambda: noise(joint_state(near(), names, e=[0.0] * n)),
            "truncated": lambda: truncated(joint_state(near(), names, e=[0.0] * n)),
            "wrong_names_past": lambda: joint_state(past(), wrong, e=[1.0] * n),
            "wrong_size_future": lambda: joint_state(future(), names, e=[1.0] * (n + 1)),
            "nan_off_grid": lambda: joint_state(off_grid(), names, e=[nan] * n),
            "inf_future": lambda: joint_state(future(), names, e=[inf] + [0.0] * (n - 1)),
            "valid_past": lambda: joint_state(past(), names, e=[5.0] * n),
            "valid_future": lambda: joint_state(future(), names, e=[5.0] * n),
            "valid_off_grid": lambda: joint_state(off_grid(), names, e=[5.0] * n),
        },
        T.CONTACT_WRENCH: {
            "random": lambda: noise(wrench(near(), z6)),
            "truncated": lambda: truncated(wrench(near(), z6)),
            "nan_past": lambda: wrench(past(), [nan] * 6),
            "inf_future": lambda: wrench(future(), [inf] + [0.0] * 5),
            "valid_past": lambda: wrench(past(), [9.0] * 6),
            "valid_future": lambda: wrench(future(), [9.0] * 6),
        },
        T.READY: {
            "random": lambda: noise(string("hostile")),
            "truncated": lambda: string("hostile")[:6],
            "wrong_name": lambda: string(f"hostile_{rng.randrange(1000)}"),
        },
        T.JOINT_STATES: {
            "random": lambda: noise(joint_state(near(), names, good_q, good_q, good_q)),
            "truncated": lambda: truncated(joint_state(near(), names, good_q, good_q, good_q)),
            "wrong_names_near": lambda: joint_state(near(), wrong, good_q, good_q, good_q),
            "wrong_size_near": lambda: joint_state(near(), names, good_q[:-1], good_q[:-1], good_q[:-1]),
            "nan_near": lambda: joint_state(near(), names, [nan] * n, good_q, good_q),
            "inf_future": lambda: joint_state(future(), names, good_q, [inf] * n, good_q),
        },
        T.JOINT_REFERENCE: {
            "random": lambda: noise(reference(near(), names, good_q, good_q, good_q)),
            "truncated": lambda: truncated(reference(near(), names, good_q, good_q, good_q)),
            "wrong_names_near": lambda: reference(near(), wrong, good_q, good_q, good_q),
            "wrong_size_near": lambda: reference(near(), names, [*good_q, 0.0], good_q, good_q),
            "nan_now": lambda: reference(max(now_k(), 0) * period, names, good_q, [nan] * n, good_q),
            "inf_near": lambda: reference(near(), names, good_q, good_q, [inf] * n),
            "empty_near": lambda: W.encode(T.TOPICS[T.JOINT_REFERENCE].type,
                                           {"header": W.header(near(), ""), "joint_names": names, "points": []}),
        },
        T.EE_POSE: {
            "random": lambda: noise(pose(near(), [0.0, 0.0, 0.0])),
            "truncated": lambda: truncated(pose(near(), [0.0, 0.0, 0.0])),
            "nan_near": lambda: pose(near(), [nan, 0.0, 0.0]),
            "inf_future": lambda: pose(future(), [0.0, inf, 0.0]),
        },
        T.EE_TWIST: {
            "random": lambda: noise(twist(near(), z6)),
            "truncated": lambda: truncated(twist(near(), z6)),
            "nan_near": lambda: twist(near(), [nan] * 6),
            "inf_future": lambda: twist(future(), [0.0, 0.0, inf, 0.0, 0.0, 0.0]),
        },
        T.CLOCK: {
            "random": lambda: noise(clock(near())),
            "truncated": lambda: clock(near())[:rng.randrange(1, 12)],
            "past": lambda: clock(past()),
            "future": lambda: clock(future()),
            "off_grid": lambda: clock(off_grid()),
        },
    }
    topics = spec["topics"]
    unknown = sorted(set(topics) - set(makers))
    if unknown:
        print(f"hostile: no garbage for {unknown}", file=sys.stderr)
        return 2
    import importlib

    def msg_type(name: str):
        pkg, kind, cls = name.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), cls)

    types = {**{t: T.TOPICS[t].type for t in T.TOPICS}, T.READY: "std_msgs/msg/String"}
    pubs = {t: node.create_publisher(msg_type(types[t]), t, latched_qos if t == T.READY else data_qos)
            for t in topics}
    deadline = time.monotonic() + float(spec.get("match_timeout", 60.0))
    while not stop["now"]:  # matched by the run's subscribers: by matching, never by sleeping
        missing = {t: (p.get_subscription_count(), topics[t]) for t, p in pubs.items()
                   if p.get_subscription_count() < topics[t]}
        if not missing:
            break
        if time.monotonic() > deadline:
            print(f"hostile: not matched: {missing}", file=sys.stderr)
            return 1
        rclpy.spin_once(node, timeout_sec=0.02)
    matched_at = time.monotonic()
    sent = {t: dict.fromkeys(makers[t], 0) for t in topics}
    while_running = {t: dict.fromkeys(makers[t], 0) for t in topics}
    payloads: dict[str, list[str]] = {t: [] for t in topics}
    sent_at: dict[str, list[float]] = {t: [] for t in topics}  # time.monotonic() of each payload's publish
    refused: dict[str, dict[str, str]] = {}  # topic -> kind -> why rmw refused to publish one
    from rclpy._rclpy_pybind11 import RCLError
    step = 1.0 / float(spec["rate_hz"])
    tick, i = time.monotonic(), 0
    while not stop["now"] and seen["status"] != "done" and not seen["status"].startswith("failed"):
        running = seen["status"] == "running"
        for t in topics:
            kind = list(makers[t])[i % len(makers[t])]
            data = makers[t][kind]()
            try:
                pubs[t].publish(data)  # rclpy publishes bytes as a serialised message
            except RCLError as exc:  # what the middleware refuses to send is no test of the run
                refused.setdefault(t, {}).setdefault(kind, str(exc).split(",")[0])
                continue
            sent[t][kind] += 1
            while_running[t][kind] += running
            payloads[t].append(data.hex())
            sent_at[t].append(time.monotonic())
        i += 1
        tick += step
        rclpy.spin_once(node, timeout_sec=0.0)  # the status and the clock, even when behind the rate
        while not stop["now"] and time.monotonic() < tick:  # a steady rate; the callbacks in between
            rclpy.spin_once(node, timeout_sec=max(tick - time.monotonic(), 0.0))
    from rclpy.duration import Duration

    acked = all(p.wait_for_all_acked(Duration(seconds=5.0)) for p in pubs.values())
    Path(spec["out"]).write_text(json.dumps({
        "matched_after_s": matched_at - started, "status": seen["status"], "acked": acked,
        "sent": sent, "refused_by_rmw": refused, "while_running": while_running, "payloads": payloads,
        "sent_at": sent_at}))
    node.destroy_node()
    rclpy.shutdown()
    return 0

if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
