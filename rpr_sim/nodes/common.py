"""What every rpr_arm node shares: declared parameters with descriptors, --help, signal handling,
readiness by matching (never by sleeping), the summary file, and exit codes.

A node holds no physics and no control law: it wraps one core object and converts messages.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import sys
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.node import Node

from rpr_interfaces.process import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, PARENT_PID_ENV, STOP_SIGNALS, stop_with_parent
from rpr_interfaces.topics import PARAMETER_EVENTS, READY, STATUS
from rpr_sim.model.config import ConfigError, dds_environment, load_yaml, multi_host
from rpr_sim.nodes.realtime import FifoGuard, thread_policies


@dataclass(frozen=True)
class Param:
    """A ROS parameter a node declares: the descriptor's type, range and description come from here."""

    name: str
    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    read_only: bool = True
    choices: tuple[str, ...] = ()

    def type_name(self) -> str:
        d = self.default
        if isinstance(d, bool):
            return "bool"
        if isinstance(d, int):
            return "integer"
        if isinstance(d, float):
            return "double"
        if isinstance(d, str):
            return "string"
        if isinstance(d, list) and d and isinstance(d[0], str):
            return "string[]"
        return "double[]"


COMMON_PARAMS = (
    Param("executor", "events", "rclpy executor: events (rclpy.experimental.EventsExecutor, the fast one) "
          "or single_threaded", choices=("events", "single_threaded")),
    Param("ready_timeout", 20.0, "seconds to wait for every topic to be matched before failing", min=0.1,
          max=3600.0),
    Param("expected_subscribers", [""], "topic=count pairs: wait until each published topic has at least "
          "count matched subscribers before announcing ready"),
    Param("summary_file", "", "if set, write a JSON summary (counts, statistics) here on shutdown"),
    Param("ack_timeout", 5.0, "on shutdown: wait this long at most for every reliable subscriber to acknowledge "
          "what was published (a subscriber that fell behind, e.g. a frozen recorder, gets the rest by DDS "
          "retransmission, which Fast DDS triggers with a 3 s heartbeat)", min=0.0, max=600.0),
    Param("realtime_stall_timeout", 1.0, "under SCHED_FIFO (rpr-run --placement auto): when the control thread "
          "(the one that spins the executor) makes no progress for this long, every SCHED_FIFO thread of the "
          "process falls back to SCHED_OTHER, with one line in the log (docs/placement.md)", min=0.2, max=60.0),
)


class WarningThrottle:
    """Warnings by kind: the first ``first`` of each kind, then at most one every ``period`` s (wall
    clock) with the count so far. rclpy's ``throttle_duration_sec`` is per call site and counts
    nothing, so one call site that logs several kinds would hide every kind but the first."""

    def __init__(self, first: int = 10, period: float = 1.0, clock: Callable[[], float] = time.monotonic):
        self.first, self.period, self.clock = first, period, clock
        self.counts: dict[str, int] = {}  # kind -> how many, logged or not
        self.last: dict[str, float] = {}  # kind -> clock() when it was last logged

    def message(self, kind: str, text: str) -> str | None:
        """Count one warning of this kind: the line to log, or None while it is throttled."""
        n = self.counts[kind] = self.counts.get(kind, 0) + 1
        now = self.clock()
        if n > self.first and now - self.last.get(kind, -math.inf) < self.period:
            return None
        self.last[kind] = now
        return text if n <= self.first else f"{text} ({n} so far)"


class NodeExit(Exception):
    """Stop the node with an exit code and a one-line message."""

    def __init__(self, code: int, message: str):
        self.code = code
        super().__init__(message)


def print_help(prog: str, description: str, params: Sequence[Param], topics: str,
               examples: Sequence[str] = ()) -> None:
    print(f"usage: ros2 run rpr_arm {prog} [--ros-args --params-file FILE | -p name:=value ...]\n")
    print(description.strip() + "\n")
    if topics:
        print("topics:\n" + topics.rstrip() + "\n")
    print("parameters:")
    for p in (*params, *COMMON_PARAMS):
        rng = ""
        if p.min is not None or p.max is not None:
            rng = f" range [{'' if p.min is None else f'{p.min:g}'}, {'' if p.max is None else f'{p.max:g}'}]"
        if p.choices:
            rng = f" one of {{{', '.join(p.choices)}}}"
        print(f"  {p.name} ({p.type_name()}, default {p.default!r}){rng}\n      {p.description}")
    if examples:  # each line pastes into bash as it is: YAML mappings and lists quoted for rcl's -p parser
        print(f"\nexamples (with the venv active; `ros2 run rpr_arm {prog} ...` takes the same arguments):")
        for line in examples:
            print(f"  {line}")
    print("\nexit codes: 0 ok, 1 the run failed, 2 bad parameters or config, 130 interrupted")


def _descriptor(p: Param):
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

    types = {"bool": ParameterType.PARAMETER_BOOL, "integer": ParameterType.PARAMETER_INTEGER,
             "double": ParameterType.PARAMETER_DOUBLE, "string": ParameterType.PARAMETER_STRING,
             "string[]": ParameterType.PARAMETER_STRING_ARRAY, "double[]": ParameterType.PARAMETER_DOUBLE_ARRAY}
    d = ParameterDescriptor(name=p.name, type=types[p.type_name()], description=p.description,
                            read_only=p.read_only)
    if p.choices:
        d.additional_constraints = "one of: " + ", ".join(p.choices)
    if p.type_name() == "double" and (p.min is not None or p.max is not None):
        d.floating_point_range = [FloatingPointRange(from_value=-math.inf if p.min is None else float(p.min),
                                                     to_value=math.inf if p.max is None else float(p.max))]
    if p.type_name() == "integer" and (p.min is not None or p.max is not None):
        d.integer_range = [IntegerRange(from_value=-(2**63) if p.min is None else int(p.min),
                                        to_value=2**63 - 1 if p.max is None else int(p.max), step=0)]
    return d


#: every RprNode this process built: run_node destroys the one whose __init__ raised (its rclpy Node exists)
_BUILT: weakref.WeakSet[RprNode] = weakref.WeakSet()


def build_node(factory: Callable[[], Any]) -> Any:
    """factory(); when it raises after the rclpy Node exists (a bad parameter, robot, ...), that half-built
    node is destroyed here, before rclpy shuts down, not left to the garbage collector and Fast DDS's exit."""
    before = set(_BUILT)
    try:
        return factory()
    except BaseException:
        for half_built in set(_BUILT) - before:
            half_built.destroy_node()
        raise


class RprNode(Node):
    PROG = "node"
    DESCRIPTION = ""
    TOPICS = ""
    PARAMS: tuple[Param, ...] = ()
    #: use_sim_time: the input whose stamps (sim time t_k, the value /clock carries at step k) drive this
    #: node's ROS clock, in place of rclpy's own /clock subscription (one delivery less per step)
    SIM_TIME_SOURCE: str | None = None

    def __init__(self, name: str):
        super().__init__(name)
        _BUILT.add(self)
        self.values: dict[str, Any] = {}
        self.stop_requested = False
        from rclpy.task import Future

        self.stop_future = Future()  # completed by request_stop: run_node spins until it
        self.failure: str | None = None
        self.summary: dict[str, Any] = {"node": name}
        self.live = False  # set by announce_ready: a node answers no input before every peer is matched
        self.sim_time_from_input = False
        self._declare_all()
        self._take_sim_time_from_input()

    # --- sim time ---------------------------------------------------------------------
    def _take_sim_time_from_input(self) -> None:
        """With use_sim_time, rclpy's TimeSource subscribes to /clock (best effort) on top of the node's
        own input of the same step: drop that subscription; set_sim_time() feeds the clock instead."""
        if self.SIM_TIME_SOURCE is None or not self.get_parameter("use_sim_time").value:
            return
        from rpr_interfaces import shim

        shim.drop_clock_subscription(self)
        self.sim_time_from_input = True
        self._set_override = shim.clock_override(self)  # once a step (the clock lives as long as the node)

    def set_sim_time(self, t_ns: int) -> None:
        """The node's clock reads t_ns from now on (use_sim_time, with SIM_TIME_SOURCE)."""
        if self.sim_time_from_input:
            self._set_override(t_ns)

    def sim_time_summary(self) -> dict[str, Any]:
        """What the node's clock reads, and where it comes from (for the summary)."""
        use = bool(self.get_parameter("use_sim_time").value)
        source = (self.SIM_TIME_SOURCE if self.sim_time_from_input else "/clock") if use else None
        return {"use_sim_time": use, "sim_time_source": source,
                "clock_ns": self.get_clock().now().nanoseconds}

    # --- parameters -------------------------------------------------------------------
    def _declare_all(self) -> None:
        from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

        from rpr_interfaces import shim

        params = (*self.PARAMS, *COMMON_PARAMS)
        known = {p.name for p in params} | {"use_sim_time"}
        unknown = sorted(k for k in shim.parameter_overrides(self) if k not in known)
        if unknown:
            raise ConfigError(f"unknown parameter '{unknown[0]}' (known: {', '.join(sorted(known))})",
                              file=f"node {self.get_name()}")
        for p in params:
            try:
                value = self.declare_parameter(p.name, p.default, _descriptor(p)).value
            except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
                raise ConfigError(f"parameter '{p.name}': {exc} (expected {p.type_name()}"
                                  + (f" in [{p.min}, {p.max}]" if p.min is not None or p.max is not None
                                     else "") + ")", file=f"node {self.get_name()}") from None
            if p.choices and value not in p.choices:
                raise ConfigError(f"parameter '{p.name}': expected one of {', '.join(p.choices)}, "
                                  f"got {value!r}", file=f"node {self.get_name()}")
            self.values[p.name] = value

    def request_stop(self) -> None:
        self.stop_requested = True
        if not self.stop_future.done():
            self.stop_future.set_result(True)

    def param(self, name: str) -> Any:
        return self.values[name]

    # --- readiness --------------------------------------------------------------------
    def expected_subscriber_counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for item in self.param("expected_subscribers"):
            if not item:
                continue
            topic, _, count = item.partition("=")
            try:
                out[topic] = int(count or 1)
            except ValueError:
                raise ConfigError(f"parameter 'expected_subscribers': '{item}' is not topic=count",
                                  file=f"node {self.get_name()}") from None
        return out

    def unmatched(self, publishers: dict[str, Any], subscriptions: dict[str, Any]) -> list[str]:
        """Human-readable list of what is not matched yet."""
        missing = []
        expected = self.expected_subscriber_counts()
        for topic, pub in publishers.items():
            want = expected.get(topic, 0)
            have = pub.get_subscription_count()
            if have < want:
                missing.append(f"{topic} has {have} of {want} subscribers")
        for topic, sub in subscriptions.items():
            if sub.get_publisher_count() < 1:
                missing.append(f"{topic} has no publisher")
        return missing

    def wait_until_matched(self, executor, publishers: dict[str, Any], subscriptions: dict[str, Any]) -> None:
        """Spin until every subscription has a publisher and every publisher its expected subscribers."""
        deadline = time.monotonic() + self.param("ready_timeout")
        while not self.stop_requested:
            missing = self.unmatched(publishers, subscriptions)
            if not missing:
                return
            if time.monotonic() > deadline:
                raise NodeExit(EXIT_FAILED, f"{self.get_name()}: peers missing after "
                               f"{self.param('ready_timeout'):g} s: {'; '.join(missing)}")
            executor.spin_once(timeout_sec=0.02)

    def latched_publisher(self, msg_type, topic: str):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        return self.create_publisher(msg_type, topic, qos)

    def announce_ready(self) -> None:
        from std_msgs.msg import String

        if not hasattr(self, "_ready_pub"):
            self._ready_pub = self.latched_publisher(String, READY)
        self._ready_pub.publish(String(data=self.get_name()))
        self.live = True
        if "startup" not in self.summary:  # the process start to ready: what a run's start phase is made of
            from rpr_interfaces.process import process_start

            self.summary["startup"] = {"wall_s": time.monotonic() - process_start(), "cpu_s": time.process_time(),
                                       "ready": time.monotonic()}
        self.get_logger().info("ready: every topic matched")

    # --- lifecycle hooks --------------------------------------------------------------
    def start(self, executor) -> None:
        """Create topics, wait for peers, announce ready. Subclasses override."""

    def finish(self) -> None:
        """Called once on shutdown (SIGINT/SIGTERM or done)."""

    def wait_for_acks(self, timeout: float) -> list[str]:
        """Before the node goes: let every reliable subscriber acknowledge what was published.
        Destroying a publisher drops the samples still in flight (the last state, which a recorder
        slower than the probe would then miss). Returns the topics not acknowledged in time.
        rcl's own /parameter_events is waited for last, with the time left, and never returned: a change
        published before the node goes should reach the recorder, but an acknowledgement the recorder
        still owes for the node's declarations (it froze right after matching) is no data of the run lost."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout
        missing = []
        events = [p for p in self.publishers if p.topic_name == PARAMETER_EVENTS]
        for pub in [p for p in self.publishers if p.topic_name != PARAMETER_EVENTS]:
            left = max(deadline - time.monotonic(), 0.02)  # a zero timeout can report a false miss
            if not pub.wait_for_all_acked(Duration(seconds=left)):
                missing.append(pub.topic_name)
        for pub in events:
            left = deadline - time.monotonic()
            if left > 0.02 and not pub.wait_for_all_acked(Duration(seconds=left)):
                self.get_logger().warning(f"{PARAMETER_EVENTS} not acknowledged by every subscriber within "
                                          f"ack_timeout: a parameter change may be missing from the bag")
        return missing

    def write_summary(self) -> None:
        path = self.param("summary_file")
        if path:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(f"{path}.tmp")  # whole or absent: rpr-run reads it as soon as it exists
            tmp.write_text(json.dumps(self.summary, indent=2, default=_jsonable) + "\n")
            os.replace(tmp, path)



def raw_publisher(publisher: Any) -> Callable[[bytes], None]:
    """``publisher.publish`` for serialised bytes (rpr_interfaces.shim.raw_publisher)."""
    from rpr_interfaces import shim

    return shim.raw_publisher(publisher)


def read_stamped(data: bytes, reader: Callable[[bytes], Any], msg_type: Any,
                 values: Callable[[Any], Any]) -> tuple[int, Any]:
    """(stamp ns, values) of a raw lockstep input: one unpack where the buffer has its publisher's layout
    (``reader``, a wire.FixedLayoutReader: its first run of doubles), else deserialised in full
    (``values(msg)``). ValueError names why a buffer that is no ``msg_type`` is refused."""
    fast = reader(data)
    if fast is not None:
        return fast[0], fast[1][0]
    from rclpy.serialization import deserialize_message

    try:
        msg = deserialize_message(data, msg_type)
    except Exception as exc:  # rclpy raises its RMWError on a buffer that is not msg_type
        raise ValueError(str(exc).split(", at ")[0]) from None
    stamp = msg.header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec, values(msg)


def process_placement() -> dict[str, Any] | None:
    """The CPUs that some thread of this process may run on, the scheduling policies of its threads, and
    each thread's (``threads``: tid, name, policy, priority) (Linux; None elsewhere): what rpr-run's
    --placement set, seen from inside, after the node narrowed SCHED_FIFO to its control thread."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    names = {getattr(os, n): n[len("SCHED_"):].lower() for n in ("SCHED_OTHER", "SCHED_BATCH", "SCHED_IDLE",
                                                                   "SCHED_FIFO", "SCHED_RR") if hasattr(os, n)}
    cpus, policies = set(os.sched_getaffinity(0)), {names.get(os.sched_getscheduler(0), "?")}
    for task in Path("/proc/self/task").glob("*"):
        try:
            tid = int(task.name)
            cpus |= os.sched_getaffinity(tid)
            policies.add(names.get(os.sched_getscheduler(tid), "?"))
        except (OSError, ValueError):  # a thread that ended meanwhile
            pass
    return {"cpus": sorted(cpus), "policies": sorted(policies), "threads": thread_policies()}


def _jsonable(x: Any) -> Any:
    try:
        return x.tolist()
    except AttributeError:
        return str(x)


#: how long one call of the spin loop runs before it returns to Python (signals are handled in between)
SPIN_SLICE_S = 0.1


def spin_loop(executor, stop_future, events: bool) -> Callable[[], None]:
    """One slice of a node's main loop. The EventsExecutor (``events``) dispatches every event of the
    slice in C++ until ``stop_future`` completes; its spin_once returns to Python, and checks the
    context, after each event, which costs 15-20 % of a message's CPU in a ping-pong."""
    if events:
        return lambda: executor.spin_until_future_complete(stop_future, timeout_sec=SPIN_SLICE_S)
    return lambda: executor.spin_once(timeout_sec=SPIN_SLICE_S)


def run_node(factory: Callable[[], Any], prog: str, description: str, params: Sequence[Param], topics: str,
             argv: Sequence[str] | None = None, examples: Sequence[str] = ()) -> int:
    """Start one node: --help, rclpy.init without rclpy's signal handlers, spin until SIGINT, SIGTERM or
    SIGHUP, the death of the rpr-run that started it (rpr_interfaces.process.stop_with_parent), or the
    node stops itself; then finish() and the summary. Returns the exit code."""
    argv = list(sys.argv if argv is None else argv)
    ros_at = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    if any(a in ("-h", "--help") for a in argv[1:ros_at]):
        print_help(prog, description, params, topics, examples)
        return EXIT_OK
    extra = [a for a in argv[1:ros_at] if a != "--debug"]
    if extra:
        print(f"{prog}: error: unexpected argument '{extra[0]}' (parameters go after --ros-args; see --help)",
              file=sys.stderr)
        return EXIT_BAD_INPUT

    params_files = [argv[i + 1] for i in range(ros_at, len(argv) - 1) if argv[i] == "--params-file"]
    try:  # a readable message (file, line, column) instead of rcl's parser error and a traceback
        for f in params_files:
            load_yaml(f)
    except ConfigError as exc:
        print(f"{prog}: error: params file {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT

    # SIGINT, SIGTERM and SIGHUP stop the node cleanly from here on; one that comes before the node
    # exists stops it as soon as it does
    stop: dict[str, Any] = {"signal": None, "node": None, "executor": None}

    def on_signal(signum, _frame):
        stop["signal"] = stop["signal"] or signum
        if stop["node"] is not None:
            stop["node"].request_stop()
        if stop["executor"] is not None:
            try:
                stop["executor"].wake()
            except Exception:
                pass

    for s in STOP_SIGNALS:
        signal.signal(s, on_signal)
    if stop_with_parent() is False:  # started by rpr-run, which is gone already
        print(f"{prog}: error: the process that started it ({os.environ[PARENT_PID_ENV]}) is gone",
              file=sys.stderr)
        return EXIT_FAILED

    try:  # this machine only, unless RPR_ARM_MULTI_HOST=1: set before rclpy makes the participant
        os.environ.update(dds_environment(multi_host()))
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import get_default_context

    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rclpy's RCLError: a -p value or a params file rcl cannot parse
        reason = re.sub(r",? at /\S+:\d+", "", str(exc)).strip()
        print(f"{prog}: error: {reason}", file=sys.stderr)
        return EXIT_BAD_INPUT
    node = None
    executor = None
    guard: FifoGuard | None = None
    code = EXIT_OK
    context = get_default_context()
    try:
        node = build_node(factory)
        stop["node"] = node
        # the DDS threads exist now: under SCHED_FIFO, only the control step's keep it (this thread, which
        # spins the executor, the executor's own and the shared-memory receive threads: realtime.py)
        try:
            guard = FifoGuard(prog, node.param("realtime_stall_timeout"), log=node.get_logger().warning)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        guard.narrow()
        events = node.param("executor") == "events"
        if events:
            from rclpy.experimental import EventsExecutor

            executor = EventsExecutor()
        else:
            from rclpy.executors import SingleThreadedExecutor

            executor = SingleThreadedExecutor()
        executor.add_node(node)
        stop["executor"] = executor
        if stop["signal"] is not None:
            node.request_stop()
        node.start(executor)
        spin = spin_loop(executor, node.stop_future, events)
        if not node.stop_requested:  # live: from here on the control thread makes progress every slice;
            spin()  # armed after one slice, which starts the executor's timers thread (it keeps SCHED_FIFO)
            guard.arm()
        while not node.stop_requested:
            spin()
            guard.progress()
        guard.disarm()  # the shutdown may wait seconds (ack_timeout) without a slice
        if node.failure:
            code = EXIT_FAILED
            print(f"{prog}: error: {node.failure}", file=sys.stderr)
    except ConfigError as exc:
        origin = ""
        if params_files and (exc.file or "").startswith("node "):  # name the file the bad value came from
            origin = f" (parameters from {', '.join(params_files)})"
        print(f"{prog}: error: {exc}{origin}", file=sys.stderr)
        code = EXIT_BAD_INPUT
    except NodeExit as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        code = exc.code
    finally:
        if node is not None:
            try:
                node.finish()
                node.summary["exit_code"] = code
                node.summary["stopped_by"] = None if stop["signal"] is None else signal.Signals(stop["signal"]).name
                node.summary["sim_time"] = node.sim_time_summary()
                node.summary["placement"] = process_placement()
                if guard is not None:
                    guard.disarm()
                    node.summary["realtime"] = guard.summary()
                unacked = node.wait_for_acks(node.param("ack_timeout"))
                if unacked:
                    node.get_logger().warning(
                        f"not acknowledged within ack_timeout={node.param('ack_timeout'):g} s by every subscriber "
                        f"(a subscriber died or lags; it misses the rest): {', '.join(unacked)}")
                node.summary["unacknowledged"] = unacked
                node.write_summary()
            except Exception as exc:
                print(f"{prog}: error while finishing: {exc}", file=sys.stderr)
                code = code or EXIT_FAILED
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        if executor is not None:
            executor.shutdown(timeout_sec=0)
        context.destroy()  # the participant goes now, and says so to its peers: not at the interpreter's exit
    return code


__all__ = [
    "COMMON_PARAMS",
    "STATUS",
    "NodeExit",
    "Param",
    "RprNode",
    "WarningThrottle",
    "build_node",
    "raw_publisher",
    "read_stamped",
    "run_node",
    "spin_loop",
]
