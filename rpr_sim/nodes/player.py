"""Players: recorded CDR bytes back onto the graph (the rclpy side of rpr-replay and rpr-play).

- ``StepPlayer`` (rpr-replay): publishes one step's recorded inputs, then waits for the controller's
  ``/effort_command`` and ``/controller/state`` stamped with that step before it plays the next.
- ``BagPlayer`` (rpr-play): publishes a bag's messages in recorded order at their recorded times (scaled),
  with each topic's recorded QoS, after every played topic has a subscriber, and waits at the end until
  every reliable subscriber has acknowledged them.

Each holds its own rclpy context on the domain it is given, so a tool can run one after another in one
process. The bytes are published as they are (``publish_raw``): a subscriber gets the recorded message
byte for byte.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from rpr_interfaces import convert as C
from rpr_interfaces import shim
from rpr_interfaces import topics as T
from rpr_interfaces import wire as W


def message_class(type_name: str) -> Any:
    """The rclpy message class of pkg/msg/Type; ImportError / AttributeError when it is not installed."""
    pkg, kind, name = W.normalize_type(type_name).split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


class _Context:
    """An rclpy context, node and executor of their own, on one domain."""

    def __init__(self, name: str, domain_id: int | None):
        import rclpy
        from rclpy.experimental import EventsExecutor

        self.ctx = rclpy.Context()
        if domain_id is None:
            rclpy.init(context=self.ctx)
        else:
            rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.executor = EventsExecutor(context=self.ctx)
        self.executor.add_node(self.node)

    def close(self) -> None:
        import rclpy

        try:
            self.executor.shutdown()
            self.node.destroy_node()
        finally:
            if self.ctx.ok():
                rclpy.shutdown(context=self.ctx)


class StepPlayer(_Context):
    """rpr-replay's player: step k+1 only once the command stamped k is back."""

    def __init__(self, domain_id: int | None, topics: Mapping[str, str]):
        super().__init__("rpr_replay_player", domain_id)
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        node = self.node
        self.publishers = {t: node.create_publisher(message_class(ty), t, C.qos()) for t, ty in topics.items()}
        self.publish = {t: shim.raw_publisher(p) for t, p in self.publishers.items()}
        self.answers: dict[str, dict[int, bytes]] = {T.EFFORT_COMMAND: {}, T.CONTROLLER_STATE: {}}
        self.subscriptions = {t: node.create_subscription(JointState, t, self._on(t), C.qos(), raw=True)
                              for t in self.answers}
        self.ready: set[str] = set()
        node.create_subscription(String, T.READY, lambda m: self.ready.add(m.data),
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.waiting: tuple[int, Any] | None = None

    def _on(self, topic: str) -> Callable[[bytes], None]:
        table = self.answers[topic]

        def on_message(data: bytes) -> None:
            t = W.stamp_of(data)
            if t is None:
                return
            table.setdefault(t, bytes(data))
            if self.waiting is not None and all(self.waiting[0] in a for a in self.answers.values()):
                if not self.waiting[1].done():
                    self.waiting[1].set_result(True)

        return on_message

    def unmatched(self, name: str) -> list[str]:
        missing = [f"{t} has no subscriber" for t, p in self.publishers.items() if p.get_subscription_count() < 1]
        missing += [f"{t} has no publisher" for t, s in self.subscriptions.items() if s.get_publisher_count() < 1]
        if name not in self.ready:
            missing.append(f"{name} has not announced ready on {T.READY}")
        return missing

    def wait_ready(self, name: str, timeout: float, alive: Callable[[], bool] = lambda: True) -> list[str]:
        """Spin until the controller ``name`` is matched and ready (by matching, never a sleep); what is
        missing when ``timeout`` passes or ``alive()`` turns false, else []."""
        deadline = time.monotonic() + timeout
        while True:
            missing = self.unmatched(name)
            if not missing:
                return []
            if time.monotonic() > deadline or not alive():
                return missing if alive() else [*missing, "the controller exited"]
            self.executor.spin_once(timeout_sec=0.02)

    def set_parameters(self, node_name: str, values: Mapping[str, Any], timeout: float) -> str | None:
        """Set parameters of ``node_name`` through its set_parameters service (as ``ros2 param set``
        does); None when every one was accepted, else the reason."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        client = getattr(self, "_param_clients", {}).get(node_name)
        if client is None:
            client = self.node.create_client(SetParameters, f"/{node_name}/set_parameters")
            self._param_clients = {**getattr(self, "_param_clients", {}), node_name: client}
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                return f"/{node_name}/set_parameters is not available"
            self.executor.spin_once(timeout_sec=0.02)
        request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                    for k, v in values.items()])
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=max(deadline - time.monotonic(), 0.1))
        if not future.done():
            return f"/{node_name}/set_parameters did not answer within {timeout:g} s"
        refused = [r.reason for r in future.result().results if not r.successful]
        return "; ".join(refused) or None

    def step(self, t_ns: int, row: Sequence[tuple[str, bytes]], timeout: float,
             alive: Callable[[], bool] = lambda: True) -> tuple[bytes, bytes] | None:
        """Publish one step's inputs (in the order given) and wait for the answers stamped t_ns."""
        from rclpy.task import Future

        future = Future()
        self.waiting = (t_ns, future)
        for topic, data in row:
            self.publish[topic](data)
        deadline = time.monotonic() + timeout
        cmd, state = self.answers[T.EFFORT_COMMAND], self.answers[T.CONTROLLER_STATE]
        while not (t_ns in cmd and t_ns in state):
            if time.monotonic() > deadline or not alive():
                return None
            self.executor.spin_until_future_complete(future, timeout_sec=0.1)
        self.waiting = None
        return cmd.pop(t_ns), state.pop(t_ns)


def qos_profile(profile: Mapping[str, Any] | None, messages: int, latched: bool) -> Any:
    """The QoS a topic is played with: its recorded offered profile (reliability, durability, keep-last
    depth), else reliable and volatile (transient local for a latched topic of the graph); a depth the
    recording does not know (``unknown``/0, as discovery reports it) becomes one deep enough for every
    message of the topic."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    profile = dict(profile or {})
    reliable = str(profile.get("reliability", "reliable")).lower() != "best_effort"
    durability = str(profile.get("durability", "transient_local" if latched else "volatile")).lower()
    depth = int(profile.get("depth", 0) or 0)
    if str(profile.get("history", "keep_last")).lower() != "keep_last" or depth <= 0:
        depth = max(messages, 1) if durability == "transient_local" else max(messages, T.DATA_QOS_DEPTH)
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if durability == "transient_local"
                      else DurabilityPolicy.VOLATILE)


class BagPlayer(_Context):
    """rpr-play's player: one publisher per played topic, with the QoS it was recorded with."""

    def __init__(self, topics: Mapping[str, tuple[str, Any]], clock: bool = False, domain_id: int | None = None):
        """``topics``: name -> (type, rclpy QoSProfile). ``clock``: publish /clock too."""
        super().__init__("rpr_play", domain_id)
        self.publishers = {t: self.node.create_publisher(message_class(ty), t, q) for t, (ty, q) in topics.items()}
        self.publish = {t: shim.raw_publisher(p) for t, p in self.publishers.items()}
        self.published = dict.fromkeys(self.publishers, 0)
        self.clock_pub = None
        if clock:  # waited for and acknowledged as the played topics are
            from rosgraph_msgs.msg import Clock

            self.publishers[T.CLOCK] = self.node.create_publisher(Clock, T.CLOCK, C.qos())
            self.clock_pub = shim.raw_publisher(self.publishers[T.CLOCK])

    def without_subscribers(self) -> list[str]:
        return [t for t, p in self.publishers.items() if p.get_subscription_count() < 1]

    def wait_for_subscribers(self, timeout: float) -> list[str]:
        """Until every played topic has a subscriber (by matching), at most ``timeout`` s; those without."""
        deadline = time.monotonic() + timeout
        while (missing := self.without_subscribers()) and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
        return missing

    def play(self, messages: Sequence[tuple[int, str, bytes]], rate: float,
             stop: Callable[[], bool] = lambda: False) -> int:
        """Publish (log time ns, topic, CDR bytes) in order, message i at start + (t_i - t_0) / rate of
        the monotonic clock (``rate`` 0: at once); with ``clock``, /clock = t_i before each new time.
        Returns how many were published."""
        if not messages:
            return 0
        t0, start = messages[0][0], time.monotonic()
        last_clock = None
        n = 0
        for t, topic, data in messages:
            if stop():
                break
            if rate > 0:
                due = start + (t - t0) / 1e9 / rate
                while (wait := due - time.monotonic()) > 0 and not stop():
                    time.sleep(min(wait, 0.1))  # pacing on the wall clock, as ros2 bag play does
            if self.clock_pub is not None and t != last_clock:
                self.clock_pub(W.clock_bytes(t))
                last_clock = t
            self.publish[topic](data)
            self.published[topic] += 1
            n += 1
        return n

    def wait_for_acks(self, timeout: float) -> list[str]:
        """Until every reliable subscriber acknowledged every message; the topics that did not."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout
        missing = []
        for topic, pub in self.publishers.items():
            left = max(deadline - time.monotonic(), 0.02)
            if not pub.wait_for_all_acked(Duration(seconds=left)):
                missing.append(topic)
        return missing


__all__ = ["BagPlayer", "StepPlayer", "message_class", "qos_profile"]
