"""plant: integrates the arm under /effort_command and /contact_wrench and owns sim time (/clock).

Lockstep (default): publish state k; advance to k+1 only once the command stamped k (and, with
``use_contact``, the contact wrench stamped k) has arrived. State 0 goes out once every subscription has
a publisher, every published topic its expected_subscribers and every node in ``peers`` is ready on
/rpr/ready; a node that announces ready later (one started by hand after the plant, or restarted) gets
the current state again (and again every RESEND_RETRY_S while that step waits), so that no start order
stalls the loop; the answers to a state sent again come twice, and the second is ignored. Realtime: step
on the wall clock with a zero-order hold on the last command; a watchdog applies the safe hold when
commands stop.
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque
from math import isfinite

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from rpr_interfaces import convert as C
from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_interfaces.process import EXIT_FAILED
from rpr_sim.model import load_robot
from rpr_sim.model.config import ConfigError
from rpr_sim.nodes.common import (
    NodeExit,
    Param,
    RprNode,
    WarningThrottle,
    raw_publisher,
    read_stamped,
    run_node,
)
from rpr_sim.world.integrate import DivergenceError
from rpr_sim.world.plant import CommandError, Plant
from rpr_sim.world.sensors import CARTESIAN as SENSOR_CARTESIAN
from rpr_sim.world.sensors import MAX_SEED, SensorError, SensorSpec
from rpr_sim.world.sensors import PER_JOINT as SENSOR_PER_JOINT

PROG = "plant"
STATE_TOPICS = (T.CLOCK, T.JOINT_STATES, T.EE_POSE, T.EE_TWIST, T.EE_WRENCH)  # one message each per step
DESCRIPTION = __doc__
TOPICS_HELP = """  publishes  /clock /joint_states /ee_pose /ee_twist /ee_wrench /plant/diagnostics /rpr/status
             /robot_description (the URDF, transient local, once)
  subscribes /effort_command /contact_wrench (with use_contact) /rpr/ready"""

PARAMS = (
    Param("robot", "rpr", "robot name in config/robots, or a path to a robot YAML"),
    Param("initial_q", [0.0], "initial joint positions (one per joint)"),
    Param("initial_qd", [0.0], "initial joint velocities (one per joint; [0.0] = all zero)"),
    Param("dt", 0.001, "physics step in seconds", min=1e-6, max=0.1),
    Param("substeps", 1, "physics steps per control period", min=1, max=1000),
    Param("integrator", "rk4", "rk4 or semi_implicit_euler", choices=("rk4", "semi_implicit_euler")),
    Param("mode", "lockstep", "lockstep (deterministic) or realtime (wall clock)", choices=("lockstep", "realtime")),
    Param("duration", 0.0, "sim seconds to run, then publish 'done' on /rpr/status (0 = run until stopped)",
          min=0.0),
    Param("effort_limit", [0.0], "effort saturation per joint ([0.0] = the robot's effort limits)"),
    Param("watchdog_timeout", 0.05, "realtime: hold the arm safe when the newest command is older than this (s)",
          min=0.001, max=10.0),
    Param("max_contact_force", 1e4, "contact forces above this norm (N) are clamped to it, and counted", min=0.0),
    Param("safe_damping", [5.0], "safe hold tau = g(q) - D qd: D per joint ([x] = the same on every joint)"),
    Param("use_contact", False, "expect /contact_wrench from an environment node (lockstep waits for it)"),
    Param("peers", [""], "node names that must announce ready on /rpr/ready before step 0"),
    Param("lockstep_timeout", 10.0, "lockstep: fail if an input for the current step is missing this long (s)",
          min=0.01, max=3600.0),
    Param("diagnostics_every", 100, "publish /plant/diagnostics every this many steps", min=1),
    # the sensors (rpr_sim.world.sensors): Gaussian noise and encoder rounding on what /joint_states and
    # /ee_wrench report, never on the state; all zero (the default): the state as it is
    Param("sensor_seed", 0, "seed of the sensor noise (one numpy PCG64 stream, 3n + 6 normals a step)",
          min=0, max=MAX_SEED),
    Param("sensor_position_std", [0.0], "noise on /joint_states position, per joint (rad or m; [x] = every joint)"),
    Param("sensor_velocity_std", [0.0], "noise on /joint_states velocity, per joint (rad/s or m/s)"),
    Param("sensor_effort_std", [0.0], "noise on /joint_states effort, per joint (N m or N)"),
    Param("sensor_encoder_resolution", [0.0], "position rounded to this step per joint (rad or m; 0 = not rounded)"),
    Param("sensor_force_std", [0.0], "noise on /ee_wrench force, per base axis (N; [x] = every axis)"),
    Param("sensor_torque_std", [0.0], "noise on /ee_wrench torque, per base axis (N m)"),
)
#: lockstep: how long a state sent again for a newly ready node waits for every subscription to match
RESEND_MATCH_WAIT_S = 1.0
#: lockstep: a state sent again goes out again after this long without a step
RESEND_RETRY_S = 1.0



class PlantNode(RprNode):
    PARAMS = PARAMS

    def __init__(self):
        super().__init__("plant")
        v = self.values
        try:
            self.model = load_robot(v["robot"])
        except ConfigError as exc:
            raise ConfigError(f"parameter 'robot': {exc}", file="node plant") from None
        n = self.model.nq

        def per_joint(name: str) -> np.ndarray:
            arr = np.array(v[name], dtype=float)
            if arr.size == 1:
                arr = np.full(n, arr[0])  # one value: the same on every joint
            if arr.size != n or not np.all(np.isfinite(arr)):
                raise ConfigError(f"parameter '{name}': expected {n} finite values for robot "
                                  f"'{self.model.name}', got {v[name]}", file="node plant")
            return arr

        q0 = per_joint("initial_q")
        qd0 = per_joint("initial_qd")
        effort = per_joint("effort_limit")
        if np.all(effort == 0):
            effort = self.model.effort_limit.copy()
        if np.any(effort <= 0):
            raise ConfigError("parameter 'effort_limit': expected positive values", file="node plant")
        try:
            sensors = SensorSpec.create(n, seed=v["sensor_seed"], **{
                key: v[f"sensor_{key}"] for key in (*SENSOR_PER_JOINT, *SENSOR_CARTESIAN)})
        except SensorError as exc:
            raise ConfigError(f"parameter 'sensor_{exc.key}': {exc.message}", file="node plant") from None
        try:
            self.plant = Plant(self.model, q0, qd0, dt=v["dt"], substeps=v["substeps"],
                               method=v["integrator"], effort_limit=effort,
                               max_contact_force=v["max_contact_force"],
                               safe_damping=per_joint("safe_damping"), sensors=sensors)
        except ValueError as exc:
            raise ConfigError(str(exc), file="node plant") from None
        for note in self.plant.notes:
            self.get_logger().warning(note)
        bad = np.nonzero((q0 < self.model.lower) | (q0 > self.model.upper))[0]
        if bad.size:
            raise ConfigError(f"parameter 'initial_q': {self.model.joint_names[bad[0]]} = {q0[bad[0]]:g} is "
                              f"outside its limits", file="node plant")
        self.realtime = v["mode"] == "realtime"
        self.read_command = W.joint_state_reader(self.model.joint_names, 0, 0, n)  # the controllers' layout
        self.use_contact = v["use_contact"]
        self.end_step = math.inf if v["duration"] <= 0 else round(v["duration"] * 1e9 / self.plant.period_ns)
        self.peers = {p for p in v["peers"] if p}
        self.ready_peers: set[str] = set()
        self.resend_since = 0.0  # lockstep: a node announced ready after the current state went out (when)
        self.resent_states = 0  # how often the current state went out again for such a node
        self.resent_steps: set[int] = set()  # the steps sent again: a second answer to one is ignored
        self.last_resend = 0.0
        self.duplicate_answers = 0
        self.started = False
        self.done = False
        self.wall = {"created": time.monotonic()}  # then matched, first_step, done (rpr_sim.tools.phases)
        self.cmd: dict[int, np.ndarray] = {}
        self.contact: dict[int, np.ndarray] = {}
        self.last_progress = time.monotonic()
        self.states_published = 0  # messages on each of STATE_TOPICS
        self.description_published = 0  # for the no-loss check
        self.diagnostics_published = 0
        self.diagnostics_every = v["diagnostics_every"]
        # realtime statistics
        self.latest_cmd: tuple[int, np.ndarray] | None = None
        self.latest_contact = np.zeros(6)
        self.wall_published: dict[int, float] = {}
        self.latencies: list[float] = []  # every command's latency (s), for the summary
        self.recent_latencies: deque[float] = deque(maxlen=1000)  # for the diagnostics topic
        self.deadline_misses = 0
        self.stale_commands = 0
        self.max_command_age_steps = 0
        self.latest_cmd_wall = 0.0  # time.monotonic() at the newest command's receipt
        self.watchdog_delay_ms = 0.0  # at the latest trip: wall time from the newest command to the hold
        self.watchdog_command_step = -1  # at the latest trip: the newest command's step (-1: no trip yet)
        self.in_safe_hold = False
        self.status_text = "starting"
        self.warnings = WarningThrottle()  # by kind: "command.<reason>", "contact.<what>", "ready.<reason>"
        self.refused_ready: dict[str, int] = {}  # /rpr/ready messages ignored, by reason

    # --- topics ---------------------------------------------------------------------------
    def start(self, executor) -> None:
        q = C.qos()
        n = self.model.nq
        self.js_bytes = W.JointStateBytes(self.model.joint_names, n, n, n)
        self.pose_bytes, self.six_bytes = W.PoseBytes(), W.SixBytes()
        self.pub = {
            T.CLOCK: self.create_publisher(Clock, T.CLOCK, q),
            T.JOINT_STATES: self.create_publisher(JointState, T.JOINT_STATES, q),
            T.EE_POSE: self.create_publisher(PoseStamped, T.EE_POSE, q),
            T.EE_TWIST: self.create_publisher(TwistStamped, T.EE_TWIST, q),
            T.EE_WRENCH: self.create_publisher(WrenchStamped, T.EE_WRENCH, q),
            T.PLANT_DIAGNOSTICS: self.create_publisher(DiagnosticArray, T.PLANT_DIAGNOSTICS, q),
        }
        # the order of publish_state: the controller's and the environment's inputs first
        self.state_publishers = tuple(raw_publisher(self.pub[topic]) for topic in
                                      (T.JOINT_STATES, T.EE_POSE, T.EE_TWIST, T.EE_WRENCH, T.CLOCK))
        self.status_pub = self.latched_publisher(String, T.STATUS)
        from rpr_sim.model.urdf import urdf_from_model  # /robot_description, latched as robot_state_publisher does

        self.pub[T.ROBOT_DESCRIPTION] = self.latched_publisher(String, T.ROBOT_DESCRIPTION)
        self.pub[T.ROBOT_DESCRIPTION].publish(String(data=urdf_from_model(self.model)))
        self.description_published = 1
        self.diagnostic_ok, self.diagnostic_warn = ord(DiagnosticStatus.OK), ord(DiagnosticStatus.WARN)
        subs = {T.EFFORT_COMMAND: self.create_subscription(JointState, T.EFFORT_COMMAND, self.on_command, q,
                                                           raw=True)}  # read by wire.read_joint_state
        if self.use_contact:
            self.read_contact = W.SixBytes().reader()  # the environment node's layout
            subs[T.CONTACT_WRENCH] = self.create_subscription(WrenchStamped, T.CONTACT_WRENCH,
                                                              self.on_contact, q, raw=True)
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        self.create_subscription(String, T.READY, self.on_ready,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL), raw=True)
        self.set_status("waiting for peers")
        try:
            self.wait_until_matched(executor, self.pub, subs)
        except NodeExit as exc:  # name the peers that never came, not only the topics
            missing = sorted(self.peers - self.ready_peers)
            raise NodeExit(exc.code, f"{exc}; not ready: {', '.join(missing)}" if missing else str(exc)) from None
        self.wall["matched"] = time.monotonic()
        deadline = time.monotonic() + self.param("ready_timeout")
        while not self.stop_requested and not self.peers <= self.ready_peers:
            if time.monotonic() > deadline:
                missing = sorted(self.peers - self.ready_peers)
                raise NodeExit(EXIT_FAILED, f"plant: peers not ready after {self.param('ready_timeout'):g} s: "
                                            f"{', '.join(missing)}")
            executor.spin_once(timeout_sec=0.02)
        if self.stop_requested:  # SIGINT/SIGTERM while waiting: no step 0
            return
        self.announce_ready()
        self.started = True
        # the lockstep timeout counts from state 0, not the wait
        self.last_progress = self.wall["first_step"] = time.monotonic()
        self.set_status("running")
        self.get_logger().info(
            f"{self.param('mode')}: robot {self.model.name}, period {self.plant.period_ns / 1e6:g} ms "
            f"({self.plant.integrator.substeps} x {self.plant.integrator.method}), "
            f"{'until stopped' if self.end_step == math.inf else f'{self.end_step} steps'}")
        self.publish_state()
        if self.realtime:
            self.period_s = self.plant.period_ns / 1e9
            self.t0_wall = time.monotonic()
            self.create_timer(self.period_s, self.on_tick)
        else:
            self.create_timer(0.1, self.check_lockstep_progress)

    def on_ready(self, data: bytes) -> None:
        from rclpy.serialization import deserialize_message

        try:
            name = deserialize_message(data, String).data
        except Exception as exc:  # rclpy's RMWError on a buffer that is no String
            self.refuse_ready("malformed", f"{len(data)} bytes: {str(exc).split(', at ')[0]}")
            return
        if self.peers and name not in self.peers and name != self.get_name():
            # with peers the graph is known: another name sends nothing again (the bag stays the same)
            self.refuse_ready("not_a_peer", repr(name))
            return
        self.ready_peers.add(name)
        # each node announces once (transient local): after step 0 it is a node that joined late
        if (self.started and name != self.get_name() and not self.realtime and not self.done
                and not self.failure):
            # it may have dropped the current state (not ready yet) or joined after it: send it again
            self.resend_since = self.resend_since or time.monotonic()
            self.resend_state()

    def refuse_ready(self, reason: str, what: str) -> None:
        """A /rpr/ready message that names no peer (with ``peers``) or is no String: ignored, counted."""
        self.refused_ready[reason] = self.refused_ready.get(reason, 0) + 1
        self.warn(f"ready.{reason}", f"/rpr/ready message ignored ({reason}): {what}")

    def resend_state(self) -> None:
        """Lockstep: the current state again, for a node that announced ready after it went out, once
        every subscription the graph shows on the state topics is matched (the ready message may
        overtake the match), or after RESEND_MATCH_WAIT_S at the latest (a subscriber that never
        matches, e.g. one of incompatible QoS). Every node answers a stamp once, so the nodes that had
        the state already ignore it; the bag of such a run holds the state twice."""
        if not self.resend_since:
            return
        waited = time.monotonic() - self.resend_since
        for topic in STATE_TOPICS:
            if self.pub[topic].get_subscription_count() < self.count_subscribers(topic) and \
                    waited < RESEND_MATCH_WAIT_S:
                return  # retried by check_lockstep_progress
        self.resend_since = 0.0
        o = self.plant.outputs()
        self.send_state(o)
        self.resent_states += 1
        self.resent_steps.add(o.k)
        self.last_resend = time.monotonic()
        self.get_logger().info(f"state {o.k} sent again: a node announced ready after it went out")

    def set_status(self, text: str) -> None:
        self.status_text = text
        self.status_pub.publish(String(data=text))

    def send_state(self, o) -> None:
        """State k on the five state topics, serialised by the codec's layouts (rpr_interfaces.wire): the
        bytes core_loop records. The controller's and the environment's inputs first: they are the
        lockstep's critical path."""
        t = o.t_ns
        publish_joint_states, publish_pose, publish_twist, publish_wrench, publish_clock = self.state_publishers
        publish_joint_states(self.js_bytes(t, o.q, o.qd, o.effort))
        position, quaternion, twist = o.ee_floats()
        publish_pose(self.pose_bytes(t, position, quaternion))
        publish_twist(self.six_bytes(t, twist))
        publish_wrench(self.six_bytes(t, o.ee_wrench))
        publish_clock(W.clock_bytes(t))
        self.states_published += 1  # on each of STATE_TOPICS

    def publish_state(self) -> None:
        o = self.plant.outputs()
        self.wall_published[o.k] = time.monotonic()
        self.wall_published.pop(o.k - 10000, None)
        self.send_state(o)
        if o.k % self.diagnostics_every == 0:
            self.publish_diagnostics(o.t_ns)
        if o.k >= self.end_step and self.realtime:
            self.finish_run()
        # lockstep: done once every input stamped end_step is in (try_step), so that the bag ends as
        # core_loop's does, with the answers to the last state

    def finish_run(self) -> None:
        if not self.done:
            self.done = True
            self.wall["done"] = time.monotonic()
            self.set_status("done")
            self.get_logger().info(f"done: {self.plant.k} steps, t = {self.plant.t_ns / 1e9:.3f} s")

    def counters(self, window: bool = True) -> dict[str, float]:
        """Plant counters, plus realtime latency statistics (the last 1000 commands, or all)."""
        out: dict[str, float] = dict(self.plant.counters.values())
        if not window or self.realtime:  # lockstep diagnostics stay deterministic: no wall-clock figures
            source = self.recent_latencies if window else self.latencies
            lat = np.array(source) if source else np.zeros(1)
            out.update({"latency_p50_ms": float(np.percentile(lat, 50)) * 1e3,
                        "latency_p99_ms": float(np.percentile(lat, 99)) * 1e3,
                        "latency_max_ms": float(lat.max()) * 1e3})
        # only once one is refused: the diagnostics of a run without any stay those of core_loop
        out.update({f"refused_ready.{k}": v for k, v in sorted(self.refused_ready.items())})
        if self.realtime:
            out.update({"deadline_misses": self.deadline_misses, "stale_commands": self.stale_commands,
                        "max_command_age_ms": self.max_command_age_steps * self.plant.period_ns / 1e6,
                        "watchdog_delay_ms": self.watchdog_delay_ms,
                        "watchdog_command_step": self.watchdog_command_step})
        return out

    def publish_diagnostics(self, t_ns: int) -> None:
        msg = W.diagnostics(t_ns, self.model.name, self.counters(),
                            "safe hold" if self.in_safe_hold else self.status_text,
                            level=self.diagnostic_warn if self.in_safe_hold else self.diagnostic_ok)
        self.pub[T.PLANT_DIAGNOSTICS].publish(W.encode(T.TOPICS[T.PLANT_DIAGNOSTICS].type, msg))  # as core_loop
        self.diagnostics_published += 1

    # --- inputs ---------------------------------------------------------------------------
    def warn(self, kind: str, message: str) -> None:
        """A warning, throttled by kind (WarningThrottle)."""
        if (line := self.warnings.message(kind, message)) is not None:
            self.get_logger().warning(line)

    def reject(self, reason: str, message: str) -> None:
        self.plant.counters.reject_command(reason)
        self.warn(f"command.{reason}", f"effort command rejected ({reason}) at step {self.plant.k}: {message}")

    def on_command(self, data: bytes) -> None:
        fast = self.read_command(data)  # the controllers' layout: the joint names, one effort each
        if fast is not None and isfinite(sum(fast[1][0])):  # then check_command's checks all hold
            t_ns, tau = fast[0], np.array(fast[1][0])
        else:
            try:
                t_ns, names, _q, _qd, effort = W.read_joint_state(data)
            except ValueError as exc:
                self.reject("malformed", str(exc))
                return
            try:
                tau = self.plant.check_command(np.array(effort), names)
            except CommandError as exc:
                self.reject(exc.reason, str(exc))
                tau = None
        k, rest = divmod(t_ns, self.plant.period_ns)
        exact = rest == 0
        now_k = self.plant.k
        if not exact or k > now_k:
            self.reject("future_stamp" if exact else "bad_stamp",
                        f"stamp {t_ns} ns is not a past or current step (now {now_k})")
            return
        sent = self.wall_published.get(k)
        if sent is not None and tau is not None:
            latency = time.monotonic() - sent
            self.latencies.append(latency)
            self.recent_latencies.append(latency)
        if self.realtime:
            if k < now_k:
                self.stale_commands += 1
            if tau is not None and (self.latest_cmd is None or k >= self.latest_cmd[0]):
                self.latest_cmd = (k, tau)
                self.latest_cmd_wall = time.monotonic()
            return
        if k < now_k:
            if k in self.resent_steps:  # the second answer to a state sent again
                self.duplicate_answers += 1
                return
            self.reject("past_stamp", f"stamp of step {k} arrived at step {now_k}")
            return
        # lockstep: an invalid command for the current step is replaced by the safe hold
        self.cmd[k] = tau if tau is not None else self.plant.safe_torque()
        if tau is None:
            self.plant.counters.safe_hold_steps += 1
        self.try_step()

    def on_contact(self, data: bytes) -> None:
        try:  # one unpack for the environment node's layout
            t_ns, values = read_stamped(data, self.read_contact, WrenchStamped, C.wrench_array)
        except ValueError as exc:
            self.plant.counters.reject_wrench("malformed")
            self.warn("contact.malformed", f"contact wrench refused (malformed) at step {self.plant.k}: {exc}")
            return
        given = np.array(values)
        k = t_ns // self.plant.period_ns
        clamped = self.plant.counters.clamped_wrenches
        try:
            w = self.plant.check_contact(given)
        except CommandError as exc:
            self.warn("contact.refused", f"{exc} at step {self.plant.k}: zero wrench applied")
            w = np.zeros(6)
        if self.plant.counters.clamped_wrenches > clamped:
            self.warn("contact.clamped", f"contact force {np.linalg.norm(given[:3]):.6g} N "
                      f"clamped to max_contact_force {self.plant.max_contact_force:g} N at step {self.plant.k}")
        if self.realtime:
            self.latest_contact = w
            return
        if k < self.plant.k and k in self.resent_steps:  # the second answer to a state sent again
            self.duplicate_answers += 1
            return
        if k != self.plant.k:
            self.plant.counters.reject_wrench("wrong_stamp")
            self.warn("contact.wrong_stamp", f"contact wrench stamped step {k} refused at step {self.plant.k}")
            return
        self.contact[k] = w
        self.try_step()

    # --- stepping -------------------------------------------------------------------------
    def advance(self, tau: np.ndarray, contact: np.ndarray | None) -> None:
        try:
            self.plant.apply(tau, contact)
        except DivergenceError as exc:
            self.fail(str(exc))
            return
        self.publish_state()

    def try_step(self) -> None:
        k = self.plant.k
        if not self.started or self.done or k not in self.cmd:
            return
        if self.use_contact and k not in self.contact:
            return
        tau = self.cmd.pop(k)
        contact = self.contact.pop(k, None)
        self.last_progress = time.monotonic()
        if k >= self.end_step:
            self.finish_run()
            return
        self.advance(tau, contact)

    def check_lockstep_progress(self) -> None:
        if self.done or self.failure:
            return
        if (self.plant.k in self.resent_steps and not self.resend_since
                and time.monotonic() - self.last_resend > RESEND_RETRY_S):
            # a late joiner's answer to the state sent again may have been lost to a match still under way
            # between it and its own peers (e.g. the trajectory and a controller that started after it)
            self.resend_since = time.monotonic()
        self.resend_state()
        waited = time.monotonic() - self.last_progress
        if waited > self.param("lockstep_timeout"):
            k = self.plant.k
            missing = [] if k in self.cmd else [T.EFFORT_COMMAND]
            if self.use_contact and k not in self.contact:
                missing.append(T.CONTACT_WRENCH)
            who = []
            for topic in missing:
                names = [i.node_name for i in self.get_publishers_info_by_topic(topic)]
                who.append(f"{topic} (publishers: {', '.join(names) or 'none'})")
            self.fail(f"lockstep stalled at step {k} (t = {k * self.plant.period_ns / 1e9:.3f} s): no input "
                      f"for {waited:.1f} s on {'; '.join(who)}")

    def on_tick(self) -> None:
        if self.done or self.failure:
            return
        now = time.monotonic()
        due = self.t0_wall + self.plant.k * self.period_s
        if now - due > self.period_s:
            self.deadline_misses += 1
            # the timer skips the periods it missed, so the schedule restarts here: otherwise one slip
            # would count every later step as a miss
            self.t0_wall = now - self.plant.k * self.period_s
        k = self.plant.k
        timeout_steps = self.param("watchdog_timeout") * 1e9 / self.plant.period_ns
        if self.latest_cmd is None or k - self.latest_cmd[0] > timeout_steps:
            if not self.in_safe_hold:
                self.in_safe_hold = True
                if self.latest_cmd is not None:
                    self.plant.counters.watchdog_trips += 1
                    # the delay on this node's own wall clock (what an outside observer sees adds its lag)
                    self.watchdog_delay_ms = (now - self.latest_cmd_wall) * 1e3
                    self.watchdog_command_step = self.latest_cmd[0]
                    self.get_logger().error(
                        f"watchdog: no command for {(k - self.latest_cmd[0]) * self.plant.period_ns / 1e6:.1f} "
                        f"ms (timeout {self.param('watchdog_timeout') * 1e3:g} ms): safe hold (g(q) - D qd)")
            self.plant.counters.safe_hold_steps += 1
            tau = self.plant.safe_torque()
        else:
            if self.in_safe_hold:
                self.in_safe_hold = False
                self.get_logger().info(f"commands resumed at step {k}: leaving the safe hold")
            self.max_command_age_steps = max(self.max_command_age_steps, k - self.latest_cmd[0])
            tau = self.latest_cmd[1]
        self.advance(tau, self.latest_contact if self.use_contact else None)

    def fail(self, message: str) -> None:
        self.failure = message
        self.get_logger().error(message)
        self.set_status(f"failed: {message}")
        self.request_stop()

    def finish(self) -> None:
        self.summary.update({"published": {**{topic: self.states_published for topic in STATE_TOPICS},
                                           T.ROBOT_DESCRIPTION: self.description_published,
                                           T.PLANT_DIAGNOSTICS: self.diagnostics_published},
                             "counters": self.counters(window=False),
                             # commands read by the fixed-layout fast path (the rest: read in full)
                             "fixed_layout_reads": {T.EFFORT_COMMAND: self.read_command.hits,
                                                    **({T.CONTACT_WRENCH: self.read_contact.hits}
                                                       if self.use_contact else {})},
                             "resent_states": self.resent_states, "duplicate_answers": self.duplicate_answers,
                             "mode": self.param("mode"), "steps": self.plant.k, "done": self.done, "wall": self.wall,
                             "failure": self.failure})
        if self.plant.sensors is not None:  # only then: the summary of a run without sensors stays as it was
            self.summary["sensors"] = self.plant.sensors.spec.as_dict()


EXAMPLES = (
    "plant --ros-args -p duration:=5.0 -p 'initial_q:=[0.0, 0.1, 0.0]'   # lockstep, waits for a controller",
    "plant --ros-args -p mode:=realtime -p watchdog_timeout:=0.05",
    "rpr-run demo --emit runs/demo_graph && plant --ros-args --params-file runs/demo_graph/params/plant.yaml",
)


def main(argv: list[str] | None = None) -> None:
    sys.exit(run_node(PlantNode, PROG, DESCRIPTION, PARAMS, TOPICS_HELP, argv, EXAMPLES))


if __name__ == "__main__":
    main()
