"""recorder: writes every topic of the run to a rosbag2 directory (metadata.yaml v9 + MCAP, profile
ros2, ros2msg schemas, cdr), losing no message.

Subscriptions are raw (no deserialisation) and reliable with a deep history. Each message is logged at
its own sim-time stamp (its header stamp; the newest one seen for unstamped topics). On SIGINT or
SIGTERM it drains what is still in flight, then closes the bag (summary + metadata.yaml). Chunks are
flushed every ``flush_period`` s, so a SIGKILL loses at most that much (see rpr-bag-recover).

With ``robot`` set it also writes /tf (tf2_msgs/msg/TFMessage: the arm's link transforms, computed from
the positions of each /joint_states message, at its stamp) and /tf_static (the fixed end-effector
transform, once), so that Foxglove's 3D panel shows the arm from the bag alone (rpr_sim.nodes.tf). tf2_msgs is
not among the PyPI wheels: the messages are encoded here, from the built-in definition in rpr_interfaces.bag.

Every gain change is on record: it subscribes to /parameter_events (rcl_interfaces/msg/ParameterEvent, which
every node publishes when it declares, changes or deletes a parameter) and keeps the events that only
declare parameters in memory. The bag gets the topic at the first event that changes or deletes one: then
the declarations held so far (the values before the change, for the nodes that started after the
recorder) and every event from then on. A run in which no parameter changes gives the bag it gave before
the topic existed, byte for byte. Each event is logged at the newest sim-time stamp the recorder has seen
(its own stamp is the changing node's clock, the wall clock for the plant). A buffer that is no
ParameterEvent is refused and counted (``parameter_events_refused`` in the summary)."""

from __future__ import annotations

import json
import struct
import sys
import time

from rpr_interfaces import convert as C
from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_interfaces.bag import BagWriter
from rpr_sim.model.config import ConfigError
from rpr_sim.nodes.common import Param, RprNode, run_node

PROG = "recorder"
DESCRIPTION = __doc__
TOPICS_HELP = """  subscribes every topic in the 'topics' parameter; without it, as `ros2 bag record -a` does, every
             topic of the rpr_arm graph (rpr_interfaces.topics) that a publisher offers, as it is discovered
  writes     /tf /tf_static into the bag (with 'robot'; derived from /joint_states, never subscribed)
  subscribes /parameter_events (with 'parameter_events'): in the bag once a parameter changes"""
PARAMS = (
    Param("bag_dir", "", "the rosbag2 directory to create (must not exist or be empty)"),
    Param("topics", [""], "topics to record: names from the rpr_arm graph, or name=pkg/msg/Type for others "
          "([''] = every topic of the rpr_arm graph that is published, subscribed as it is discovered)"),
    Param("latched_topics", [""], "topics recorded with transient-local durability (e.g. /robot_description; "
          "[''] with no 'topics': the graph's latched ones)"),
    Param("flush_period", 1.0, "seconds between chunk flushes (bounds what a SIGKILL loses)", min=0.01),
    Param("drain_idle", 0.3, "on shutdown: close once no message arrived for this long (s)", min=0.0, max=60.0),
    Param("drain_timeout", 10.0, "on shutdown: close after this long at most (s)", min=0.0, max=600.0),
    Param("expected_counts_file", "", "on shutdown: a JSON file {topic: messages published} (rpr-run writes it "
          "once the producers are gone): close as soon as every count is in, without waiting drain_idle; "
          "missing or unreadable: drain_idle as without it"),
    Param("compression", "none", "chunk compression", choices=("none", "zstd", "lz4")),
    Param("robot", "", "robot name or YAML: write /tf per /joint_states message and /tf_static for it "
          "(empty: no TF)"),
    Param("parameter_events", True, "record /parameter_events: the topic is in the bag once some node's "
          "parameter changes (then with the declarations seen before), absent when none does"),
)

_STAMP = struct.Struct("<iI")
#: types whose CDR payload starts with a builtin_interfaces/Time (a Header or a Clock)
_STAMPED_PREFIXES = ("sensor_msgs/", "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/TwistStamped",
                     "geometry_msgs/msg/WrenchStamped", "trajectory_msgs/", "rosgraph_msgs/msg/Clock",
                     "diagnostic_msgs/msg/DiagnosticArray", "visualization_msgs/msg/Marker")
#: types whose first element's header stamp follows the uint32 element count (when there is one)
_ARRAY_STAMPED = ("visualization_msgs/msg/MarkerArray",)
_U32 = struct.Struct("<I")
#: declaration-only ParameterEvents held until the first change (then written): enough for every node of
#: the graph and a few restarts; past it they are counted (parameter_events_dropped), not kept
PENDING_EVENTS_MAX = 1000
#: with expected_counts_file: once the counts are in, close after this long without a message (s), so that
#: what the executor holds already (acknowledged, not yet dispatched) is written too
EXPECTED_SETTLE_S = 0.02


def _import_type(type_name: str):
    import importlib

    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)



class RecorderNode(RprNode):
    PARAMS = PARAMS
    SIM_TIME_SOURCE = T.CLOCK  # what it records of /clock drives its clock too

    def __init__(self):
        super().__init__("recorder")
        if not self.param("bag_dir"):
            raise ConfigError("parameter 'bag_dir' is required", file="node recorder")
        self.topics: dict[str, str] = {}
        for item in self.param("topics"):
            if not item:
                continue
            name, _, type_name = item.partition("=")
            if not type_name:
                if name not in T.TOPICS and name != T.PARAMETER_EVENTS:
                    raise ConfigError(f"parameter 'topics': unknown topic '{name}' (give it as name=pkg/msg/Type)",
                                      file="node recorder")
                type_name = T.TOPICS[name].type if name in T.TOPICS else T.PARAMETER_EVENTS_TYPE
            self.topics[name] = type_name
        self.parameter_events = bool(self.param("parameter_events"))
        if self.topics.pop(T.PARAMETER_EVENTS, None) is not None:  # always recorded by the rule below
            self.parameter_events = True
        # no topics given: record the graph's topics as they are discovered (ros2 bag record -a)
        self.discover = not self.topics
        self.latched = {t for t in self.param("latched_topics") if t}
        if self.discover and not self.latched:
            self.latched = set(T.LATCHED_TOPICS)
        compression = None if self.param("compression") == "none" else self.param("compression")
        try:
            self.writer = BagWriter(self.param("bag_dir"), compression=compression)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"parameter 'bag_dir': {exc}", file="node recorder") from None
        self.counts = dict.fromkeys(self.topics, 0)
        self.tf = None
        if self.param("robot"):
            from rpr_sim.model import load_robot
            from rpr_sim.nodes.tf import TfTree

            try:
                self.tf = TfTree(load_robot(self.param("robot")))
            except (ConfigError, ValueError) as exc:
                raise ConfigError(f"parameter 'robot': {exc}", file="node recorder") from None
        self.tf_written = {T.TF: 0, T.TF_STATIC: 0}
        self.tf_errors = 0
        self.last_stamp = 0
        self.last_receive = time.monotonic()
        self.closed = False
        # /parameter_events: declarations held until the first change, (data, log time) each
        self.pending_events: list[tuple[bytes, int]] = []
        self.event_counts = {"changes": 0, "refused": 0, "dropped": 0}

    def start(self, executor) -> None:
        self.executor = executor
        subs = {}
        if self.parameter_events:  # first: matched to every node's publisher as early as possible
            msg_type = _import_type(T.PARAMETER_EVENTS_TYPE)
            self.create_subscription(msg_type, T.PARAMETER_EVENTS, self.on_parameter_event,
                                     C.qos(T.PARAMETER_EVENTS_QOS), raw=True)

        def subscribe(name: str, type_name: str) -> None:
            spec = T.LATCHED_QOS if name in self.latched else T.DATA_QOS
            qos = C.qos(spec)
            try:
                msg_type = _import_type(type_name)
            except (ImportError, AttributeError, ValueError):
                raise ConfigError(f"parameter 'topics': message type '{type_name}' of {name} is not installed",
                                  file="node recorder") from None
            self.writer.add_topic(name, type_name, T.offered_qos_yaml(spec))
            stamped = 2 if type_name in _ARRAY_STAMPED else int(type_name.startswith(_STAMPED_PREFIXES))
            subs[name] = self.create_subscription(msg_type, name, self._callback(name, stamped), qos, raw=True)

        for name, type_name in self.topics.items():
            subscribe(name, type_name)

        def discover() -> None:
            """Subscribe to every topic of the graph's table that some publisher offers now."""
            offered = {name for name, _types in self.get_topic_names_and_types()}
            for name, topic in T.TOPICS.items():
                if (name in offered and name not in subs and topic.publisher != "bag"
                        and self.count_publishers(name) > 0):
                    self.topics[name] = topic.type
                    self.counts[name] = 0
                    subscribe(name, topic.type)
                    self.get_logger().info(f"recording {name} (discovered)")

        if self.tf is not None:
            self.writer.add_topic(T.TF, T.TOPICS[T.TF].type, T.offered_qos_yaml(T.DATA_QOS))
            self.writer.add_topic(T.TF_STATIC, T.TOPICS[T.TF_STATIC].type, T.offered_qos_yaml(T.LATCHED_QOS))
            self.writer.write(T.TF_STATIC, self.tf.encode_static(0), 0, 0)
            self.tf_written[T.TF_STATIC] += 1
        # on the wall clock: a use_sim_time timer would stop with /clock (a paused, done or stalled run)
        # and leave the last messages in memory, where a SIGKILL loses them
        from rclpy.clock import Clock, ClockType

        self.create_timer(self.param("flush_period"), self.writer.flush,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.wait_until_matched(executor, {}, {n: s for n, s in subs.items() if n not in self.latched})
        if self.discover:
            discover()
            self.create_timer(0.1, discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
            self.get_logger().info(f"recording every rpr_arm topic published, as discovered, to "
                                   f"{self.param('bag_dir')}")
        else:
            self.get_logger().info(f"recording {len(self.topics)} topics to {self.param('bag_dir')}")
        self.announce_ready()

    def _callback(self, topic: str, stamped: int):
        """stamped: 0 no stamp (log at the newest stamp seen), 1 a stamp at the start, 2 an array
        whose first element starts with one."""
        write = self.writer.write
        counts = self.counts
        unpack = _STAMP.unpack_from
        tf = self.tf if topic == T.JOINT_STATES else None
        tf_written = self.tf_written
        latched = topic in self.latched
        sim_time = self.set_sim_time if topic == T.CLOCK and self.sim_time_from_input else None

        def on_message(data: bytes) -> None:
            t = -1
            if (stamped == 1 and len(data) >= 12) or (stamped == 2 and len(data) >= 16
                                                      and _U32.unpack_from(data, 4)[0]):
                sec, nsec = unpack(data, 4 if stamped == 1 else 8)
                if sec >= 0:  # sim time starts at 0: an earlier stamp (a bag's log time is unsigned) is none
                    t = sec * 1_000_000_000 + nsec
                    if t > self.last_stamp:
                        self.last_stamp = t
                    if sim_time is not None:
                        sim_time(t)
            if t < 0:  # no stamp, or a buffer too short to hold one: logged at the newest stamp seen;
                # latched descriptions belong to the start of the run: deterministic, whenever they arrive
                t = 0 if latched else self.last_stamp
            write(topic, data, t, t)
            counts[topic] += 1
            if tf is not None:  # /tf at the joint state's stamp, from its positions
                try:
                    _, tf_data = tf.encode_from_joint_state(data)
                except ValueError as exc:
                    self.tf_errors += 1
                    self.get_logger().warning(f"no /tf for a joint state: {exc}", throttle_duration_sec=1.0)
                else:
                    write(T.TF, tf_data, t, t)
                    tf_written[T.TF] += 1
            self.last_receive = time.monotonic()

        return on_message

    def on_parameter_event(self, data: bytes) -> None:
        """Hold a declaration until the first change; from the first change on, write every event."""
        try:
            event = W.decode(T.PARAMETER_EVENTS_TYPE, data)
            node, changed = str(event.node), [str(p.name) for p in event.changed_parameters]
            deleted = [str(p.name) for p in event.deleted_parameters]
        except Exception as exc:  # the dynamic decoder raises struct.error, IndexError, UnicodeDecodeError...
            self.event_counts["refused"] += 1
            self.get_logger().warning(f"refused a {T.PARAMETER_EVENTS} message that is no ParameterEvent "
                                      f"({len(data)} bytes: {type(exc).__name__})", throttle_duration_sec=1.0)
            return
        self.last_receive = time.monotonic()
        t = self.last_stamp
        if T.PARAMETER_EVENTS not in self.counts:
            if not changed and not deleted:
                if len(self.pending_events) < PENDING_EVENTS_MAX:
                    self.pending_events.append((bytes(data), t))
                else:
                    self.event_counts["dropped"] += 1
                return
            self.writer.add_topic(T.PARAMETER_EVENTS, T.PARAMETER_EVENTS_TYPE,
                                  T.offered_qos_yaml(T.PARAMETER_EVENTS_QOS))
            self.counts[T.PARAMETER_EVENTS] = 0
            for held, at in self.pending_events:
                self.writer.write(T.PARAMETER_EVENTS, held, at, at)
                self.counts[T.PARAMETER_EVENTS] += 1
            self.pending_events.clear()
        self.writer.write(T.PARAMETER_EVENTS, data, t, t)
        self.counts[T.PARAMETER_EVENTS] += 1
        if changed or deleted:
            self.event_counts["changes"] += 1
            what = ", ".join(changed + [f"{n} (deleted)" for n in deleted])
            self.get_logger().info(f"parameter change on record: {node}: {what}")

    def expected_counts(self) -> dict[str, int] | None:
        """What the producers published, of the topics recorded (expected_counts_file), or None."""
        path = self.param("expected_counts_file")
        if not path:
            return None
        try:
            with open(path, encoding="utf-8") as f:
                counts = json.load(f)
            expected = {str(t): int(n) for t, n in counts.items() if t in self.counts}
        except FileNotFoundError:  # a graph started by hand: nobody wrote it
            self.get_logger().info(f"no {path}: draining until idle for {self.param('drain_idle'):g} s")
            return None
        except (OSError, ValueError, TypeError, AttributeError) as exc:
            self.get_logger().warning(f"expected_counts_file {path}: {exc}; draining until idle for "
                                      f"{self.param('drain_idle'):g} s")
            return None
        return expected

    def finish(self) -> None:
        if self.closed:
            return
        executor = getattr(self, "executor", None)
        start = time.monotonic()
        if executor is not None:
            # idle counts from the later of the drain's start and the last message: samples that DDS
            # has already acknowledged to their writer may still wait in the executor's queue
            self.last_receive = max(self.last_receive, start)
            expected = self.expected_counts()
            counts = self.counts

            def drained() -> bool:
                if expected is not None:  # and what is queued already: a process outside the graph may
                    # have published on these topics too, so reaching the counts may come early
                    return (all(counts.get(t, 0) >= n for t, n in expected.items())
                            and time.monotonic() - self.last_receive >= EXPECTED_SETTLE_S)
                return time.monotonic() - self.last_receive >= self.param("drain_idle")

            while not drained() and time.monotonic() - start < self.param("drain_timeout"):
                executor.spin_once(timeout_sec=0.05 if expected is None else 0.01)
            by = "timeout" if not drained() else "idle" if expected is None else "expected_counts"
            self.summary["drain"] = {"by": by, "waited_s": time.monotonic() - start}
            if expected is not None and by == "timeout":
                short = sorted(t for t, n in expected.items() if counts.get(t, 0) < n)
                self.get_logger().warning(f"closing after drain_timeout={self.param('drain_timeout'):g} s "
                                          f"without every message published on {', '.join(short)}")
        self.writer.close()
        self.closed = True
        self.summary["wall"] = {"drain_started": start, "closed": time.monotonic()}
        total = sum(self.counts.values())
        self.get_logger().info(f"bag closed: {total} messages on {len(self.counts)} topics")
        self.summary.update({"received": dict(self.counts), "bag_dir": self.param("bag_dir")})
        if self.parameter_events:
            self.summary.update({f"parameter_events_{k}": v for k, v in self.event_counts.items()})
        if self.tf is not None:  # what the recorder wrote itself (the runner checks it against the bag)
            self.summary.update({"published": dict(self.tf_written), "tf_errors": self.tf_errors})


EXAMPLES = (
    "recorder --ros-args -p bag_dir:=runs/my_bag   # every rpr_arm topic published (ros2 bag record -a)",
    "recorder --ros-args -p bag_dir:=runs/arm_bag -p 'topics:=[/joint_states, /effort_command]' -p robot:=rpr",
)


def main(argv: list[str] | None = None) -> None:
    sys.exit(run_node(RecorderNode, PROG, DESCRIPTION, PARAMS, TOPICS_HELP, argv, EXAMPLES))


if __name__ == "__main__":
    main()
