"""The controller node: any control law (``scheme``: a registered name or module:Class), its gains as
ROS parameters.

It subscribes to /joint_states, the references the law needs and /ee_wrench (force laws), and
publishes /effort_command stamped with the state it answers, and /controller/state (diagnostics:
name[i] labels position[i]). Lockstep: it answers state k once every input stamped k is there.
Realtime: it answers every state with the newest reference. Gains can be changed at run time through
the parameter services, validated by the law (a negative gain is refused with the reason).
"""

from __future__ import annotations

import sys
import time
from math import isfinite
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from rpr_controllers.base import Controller, ParameterError, References, State, check_law_runs, load_law, node_name_of
from rpr_controllers.nodes import markers as CM
from rpr_interfaces import convert as C
from rpr_interfaces import markers as MK
from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_interfaces.process import EXIT_BAD_INPUT, EXIT_OK
from rpr_interfaces.topics import QosSpec
from rpr_sim.model import load_robot
from rpr_sim.model.config import ConfigError
from rpr_sim.nodes.common import COMMON_PARAMS, Param, RprNode, WarningThrottle, raw_publisher, run_node

DIAG_T = T.TOPICS[T.CONTROLLER_DIAGNOSTICS].type
#: lockstep: a step whose state is in but whose input of some kind was refused, and no valid one came, is
#: answered with the last valid input of that kind after this long (s, wall clock), if no valid input of
#: a later step has come first: only for a kind whose inputs never came ahead of their state (without the
#: trajectory's lookahead, the next valid input comes only after the step)
HOLD_GRACE_S = 0.2
#: lockstep: at most this many refused steps of one kind wait for a hold; beyond it the farthest stamp is
#: dropped (garbage stamped far ahead must not grow the node's memory)
MAX_PENDING_HOLDS = 64
NODE_PARAMS = (
    Param("robot", "rpr", "the controller's model of the robot (a different YAML models a mismatch)"),
    Param("mode", "lockstep", "lockstep: wait for every input of step k; realtime: answer each state at once",
          choices=("lockstep", "realtime")),
)

#: the node's own parameter names, which no law parameter may take
RESERVED = frozenset({"scheme", "use_sim_time", *(p.name for p in NODE_PARAMS)})


def scheme_param(scheme: str) -> Param:
    return Param("scheme", scheme, "the control law: a name in the rpr_arm.laws entry-point group (rpr-run "
                 "--list-laws) or a module:Class path (fixed at start)")


def law_summary(law_cls) -> str:
    """The first paragraph that describes a law: its module's docstring (the built-ins'), else its class's."""
    return (sys.modules[law_cls.__module__].__doc__ or law_cls.__doc__ or "").strip()


def _ros_default(spec) -> Any:
    d = spec.default
    if spec.kind in ("bool", "choice"):
        return d
    if spec.kind == "scalar":
        return float(d)
    arr = np.atleast_1d(np.asarray(d, dtype=float)).reshape(-1)
    return [float(x) for x in arr]


def law_params(law_cls) -> tuple[Param, ...]:
    """The ROS parameters of a law's PARAMS; ConfigError for a name the node itself takes."""
    out = []
    for s in law_cls.PARAMS:
        if s.name in RESERVED or s.name in {p.name for p in COMMON_PARAMS}:
            raise ConfigError(f"law '{law_cls.NAME}': parameter '{s.name}' is one of the controller node's own "
                              "(rename it)")
        rng = {}
        if s.kind == "scalar":
            rng = {"min": s.min, "max": s.max}
        desc = s.description
        if s.kind == "vector":
            desc += f" [vector: 1 value for all, or {s.size} values]"
        elif s.kind == "matrix":
            desc += f" [matrix: 1 value (x identity), {s.size} (diagonal) or {s.size}x{s.size} row-major]"
        if s.kind in ("vector", "matrix") and s.min is not None:
            desc += f" (each >= {s.min:g})"
        if not s.runtime:
            desc += " (fixed at start)"
        out.append(Param(s.name, _ros_default(s), desc, read_only=not s.runtime, choices=s.choices, **rng))
    return tuple(out)


class ControllerNode(RprNode):
    """The controller node of one control law (``scheme``, rpr_controllers.base.load_law): the
    parameters ``scheme`` and NODE_PARAMS, then the law's PARAMS, each declared with its descriptor."""

    SIM_TIME_SOURCE = T.JOINT_STATES  # the stamps of the states it answers drive its clock

    def __init__(self, scheme: str):
        self.scheme = scheme
        try:
            self.law_cls = law_cls = load_law(scheme)
        except ValueError as exc:
            raise ConfigError(f"parameter 'scheme': {exc}", file=f"node {scheme}") from None
        self.PARAMS = (scheme_param(scheme), *NODE_PARAMS, *law_params(law_cls))  # declared by RprNode.__init__
        name = node_name_of(scheme, law_cls)
        super().__init__(name)
        if self.param("scheme") != scheme:  # an alias (joint_pd_gravity, ...) runs its own law only
            raise ConfigError(f"parameter 'scheme': this node runs {scheme}, not {self.param('scheme')} "
                              f"(for that one: controller --ros-args -p scheme:={self.param('scheme')})",
                              file=f"node {name}")
        try:
            self.model = load_robot(self.param("robot"))
        except ConfigError as exc:
            raise ConfigError(f"parameter 'robot': {exc}", file=f"node {name}") from None
        gains = {s.name: self.param(s.name) for s in law_cls.PARAMS}
        try:  # the contract on a model: a torque at rest mid-range, on an instance of its own
            check_law_runs(law_cls, load_robot(self.param("robot")), gains, label=scheme)
            self.law = law_cls(self.model, gains)
        except ValueError as exc:  # ParameterError, LawError
            raise ConfigError(str(exc), file=f"node {name}") from None
        self.controller = Controller(self.law)
        self.lockstep = self.param("mode") == "lockstep"
        self.needs = law_cls.NEEDS
        self.states: dict[int, State] = {}
        self.joint: dict[int, tuple] = {}
        self.cart: dict[int, tuple] = {}
        self.force: dict[int, np.ndarray] = {}
        self.wrench: dict[int, np.ndarray] = {}
        self.latest: dict[str, Any] = {}
        self.last_answered = -1  # the newest stamp answered
        self.state_seen, self.state_period = False, None  # lockstep: a valid state came; their period
        self.ahead: set[str] = set()  # lockstep: the kinds of input that have come ahead of their state
        self.newest_valid: dict[str, int] = {}  # lockstep: kind -> the newest stamp of a valid input
        # kind -> stamp refused -> (the value to hold, time.monotonic() at the refusal)
        self.pending_holds: dict[str, dict[int, tuple[Any, float]]] = {}
        self.completed_by: dict[str, int] = {}  # input kind -> steps that input was the last one of
        self.tables = tables = {"joint": self.joint, "cartesian": self.cart, "force": self.force,
                                "wrench": self.wrench}
        unknown = sorted(self.needs - tables.keys())
        if unknown:
            raise ConfigError(f"law '{scheme}' NEEDS {unknown[0]!r}, which the controller node does not "
                              f"subscribe to (it knows {', '.join(tables)})", file=f"node {name}")
        self.needed = tuple(tables[k] for k in self.needs)  # lockstep: step t is answered once all hold t
        names = self.model.joint_names
        self.read_state = W.joint_state_reader(names, len(names), len(names), len(names))
        self.read_reference = W.joint_reference_reader(names)
        self.published = {T.EFFORT_COMMAND: 0, T.CONTROLLER_STATE: 0, T.CONTROLLER_DIAGNOSTICS: 0}
        self.last_t = 0  # the newest state stamp seen (stamps a refusal of an unstamped input)
        self.markers = MK.has_markers(self.needs)  # /controller/markers every MK.MARKERS_EVERY answers
        if self.markers:
            self.published[T.CONTROLLER_MARKERS] = 0
            self.marker_model = load_robot(self.param("robot"))  # its own fk data, apart from the law's
        self.refused = 0
        self.states_before_ready = 0  # states not answered because a subscriber was not matched yet
        self.refused_by: dict[str, int] = {}  # what -> count, for the summary
        self.warnings = WarningThrottle()  # by what is refused
        self.saturation_reported = np.zeros(self.model.nq, dtype=bool)
        self.gain_names = {s.name for s in self.law_cls.PARAMS}
        self.add_on_set_parameters_callback(self.on_set_parameters)

    def on_set_parameters(self, params) -> SetParametersResult:
        """Validate every gain change with the law's own rules before applying any of them."""
        mine = [p for p in params if p.name in self.gain_names]
        try:
            for p in mine:
                self.law.check_param(p.name, p.value)
        except ParameterError as exc:
            self.get_logger().warning(f"parameter change refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        for p in mine:
            self.law.set_param(p.name, p.value)
            self.get_logger().info(f"parameter {p.name} set to {p.value}")
        return SetParametersResult(successful=True)

    def start(self, executor) -> None:
        q = C.qos()
        self.cmd_pub = self.create_publisher(JointState, T.EFFORT_COMMAND, q)
        self.cmd_bytes = W.JointStateBytes(self.model.joint_names, 0, 0, self.model.nq)
        self.state_bytes = W.LabelledValuesBytes()
        self.state_pub = self.create_publisher(JointState, T.CONTROLLER_STATE, q)
        self.publish_command, self.publish_state = raw_publisher(self.cmd_pub), raw_publisher(self.state_pub)
        # realtime: keep only the newest input, so a controller that fell behind answers the newest state
        # instead of working through a backlog of stale ones (lockstep needs every one: deep history)
        q_in = q if self.lockstep else C.qos(QosSpec(depth=1))
        # the two inputs of every step are read straight from their CDR bytes (wire.read_*)
        subs = {T.JOINT_STATES: self.create_subscription(JointState, T.JOINT_STATES, self.on_state, q_in,
                                                         raw=True)}
        if "joint" in self.needs:
            subs[T.JOINT_REFERENCE] = self.create_subscription(JointTrajectory, T.JOINT_REFERENCE,
                                                               self.on_joint, q_in, raw=True)
        if "cartesian" in self.needs:
            subs[T.CARTESIAN_REFERENCE] = self.create_subscription(
                MultiDOFJointTrajectory, T.CARTESIAN_REFERENCE, self.on_cartesian, q_in)
        if "force" in self.needs:
            subs[T.FORCE_REFERENCE] = self.create_subscription(WrenchStamped, T.FORCE_REFERENCE,
                                                               self.on_force, q_in)
        if "wrench" in self.needs:
            subs[T.EE_WRENCH] = self.create_subscription(WrenchStamped, T.EE_WRENCH, self.on_wrench, q_in)
        self.diag_pub = self.create_publisher(DiagnosticArray, T.CONTROLLER_DIAGNOSTICS, q)
        pubs = {T.EFFORT_COMMAND: self.cmd_pub, T.CONTROLLER_STATE: self.state_pub,
                T.CONTROLLER_DIAGNOSTICS: self.diag_pub}
        if self.markers:
            self.markers_pub = pubs[T.CONTROLLER_MARKERS] = self.create_publisher(
                MarkerArray, T.CONTROLLER_MARKERS, q)
        self.wait_until_matched(executor, pubs, subs)
        if self.lockstep:  # on the wall clock: sim time stops while a step waits
            from rclpy.clock import Clock, ClockType

            self.create_timer(0.05, self.release_holds, clock=Clock(clock_type=ClockType.STEADY_TIME))
        doc = law_summary(self.law_cls).splitlines()
        self.get_logger().info(f"{self.scheme}: {doc[0] if doc else ''} (mode {self.param('mode')})")
        self.announce_ready()
        if self.refused:  # refused while waiting for the subscribers: their count, now that all are matched
            self.publish_refused(f"{self.refused} inputs refused before ready")
        if self.states_before_ready:
            self.get_logger().info(f"{self.states_before_ready} states arrived before every subscriber was "
                                   "matched; answering from the next one" + (
                                       " (lockstep: the plant sends its current state again when a node "
                                       "announces ready)" if self.lockstep else ""))

    # --- inputs: each is checked, then the step is tried --------------------------------
    def refuse(self, what: str, message: str, t: int | None = None) -> None:
        self.refused += 1
        self.refused_by[what] = self.refused_by.get(what, 0) + 1
        if self.live:  # before, the recorder may not be matched yet: the count goes out once ready
            self.publish_refused(f"{what} refused", t)
        at = "" if t is None else f" at t = {T.seconds(t):.6g} s"
        if (line := self.warnings.message(what, f"{what} refused{at}: {message}")) is not None:
            self.get_logger().warning(line)

    def publish_refused(self, message: str, t: int | None = None) -> None:
        """The refused-input counters on /controller/diagnostics."""
        counts = {"refused_inputs": self.refused, **{f"refused.{k}": v for k, v in sorted(self.refused_by.items())}}
        msg = W.diagnostics(t if t is not None else self.last_t, self.scheme, counts, message, level=1)
        msg["status"][0]["name"] = self.scheme
        self.diag_pub.publish(W.encode(DIAG_T, msg))
        self.published[T.CONTROLLER_DIAGNOSTICS] += 1

    def hold_last(self, kind: str, table: dict, t: int) -> None:
        """Lockstep: answer step t with the last valid input of this kind, so that one bad message
        does not stall the loop (before any valid one, nothing is answered). Only once the valid inputs
        of this kind have moved past t (a publisher's messages arrive in order), or the state of t has
        waited HOLD_GRACE_S (release_holds): until then the valid input for t may still come, and a bad
        message from another publisher must not take its place."""
        if not self.lockstep or kind not in self.latest or t in table or t <= self.last_answered:
            return  # a valid one for t stays; a step answered already is not answered again
        if t < self.newest_valid.get(kind, -1):
            table[t] = self.latest[kind]
            self.try_compute(t, kind)
        else:  # held once a valid input stamped after t arrives (store), if none for t came by then
            pending = self.pending_holds.setdefault(kind, {})
            pending[t] = (self.latest[kind], time.monotonic())
            if len(pending) > MAX_PENDING_HOLDS:
                del pending[max(pending)]

    def release_holds(self) -> None:
        """Lockstep (a steady timer): hold the steps whose state has waited HOLD_GRACE_S since the refusal."""
        now = time.monotonic()
        for kind, pending in self.pending_holds.items():
            for gone in [t for t in pending if t <= self.last_answered]:  # answered: never held
                del pending[gone]
            if kind in self.ahead:  # its next valid input comes without the step: store() holds
                continue
            due = [t for t, (_v, since) in pending.items() if t in self.states and now - since >= HOLD_GRACE_S]
            for t in sorted(due):
                held, _since = pending.pop(t)
                if t not in self.tables[kind] and t > self.last_answered:
                    self.tables[kind][t] = held
                    self.try_compute(t, kind)

    def on_state(self, data: bytes) -> None:
        fast = self.read_state(data)  # the plant's layout: one unpack; anything else is read in full
        if fast is not None and isfinite(sum(fast[1][0]) + sum(fast[1][1])):  # finite sum: all finite
            t, (q, qd, _effort) = fast
        else:
            try:
                t, names, q, qd, _effort = W.read_joint_state(data)
            except ValueError as exc:
                self.refuse("joint state", str(exc))
                return
            n = self.model.nq
            if len(q) != n or len(qd) != n or not all(map(isfinite, q + qd)):
                self.refuse("joint state", f"expected {n} finite positions and velocities", t)
                return
            if names != self.model.joint_names:
                self.refuse("joint state", f"joint names {names}, expected {self.model.joint_names}", t)
                return
        if t > self.last_t:
            if self.state_seen:  # the control period, as the states' stamps give it
                self.state_period = min(t - self.last_t, self.state_period or t - self.last_t)
            self.last_t = t
            self.set_sim_time(t)
        self.state_seen = True
        if not self.live:  # a restart in realtime: no command before the recorder is matched too
            self.states_before_ready += 1
            return
        q, qd = np.array(q), np.array(qd)
        if self.lockstep:
            self.states[t] = State(q, qd)
        else:  # only the newest: no backlog while a reference is missing
            self.states = {t: State(q, qd)}
        self.try_compute(t, "state")

    def on_joint(self, data: bytes) -> None:
        fast = self.read_reference(data)  # the trajectory node's layout (one point, no effort)
        if fast is not None:
            t, (p, v, a) = fast
            if isfinite(sum(p) + sum(v) + sum(a)):
                self.store("joint", self.joint, t, (np.array(p), np.array(v), np.array(a)))
                return
        try:
            t, names, points = W.read_joint_trajectory(data)
        except ValueError as exc:
            t = W.stamp_of(data)  # lockstep: a readable stamp still gets its step answered
            self.refuse("joint reference", str(exc), t)
            if t is not None:
                self.hold_last("joint", self.joint, t)
            return
        n = self.model.nq
        if not points:
            problem = "no trajectory point"
        elif names != self.model.joint_names:
            problem = f"joint names {names}, expected {self.model.joint_names}"
        else:
            p, v, a, _effort = points[0]
            problem = ""
            if len(p) != n or len(v) != n or len(a) != n or not all(map(isfinite, p + v + a)):
                problem = (f"expected {n} finite positions, velocities and accelerations, got "
                           f"{[list(p), list(v), list(a)]}")
        if problem:
            self.refuse("joint reference", problem, t)
            self.hold_last("joint", self.joint, t)
            return
        self.store("joint", self.joint, t, (np.array(p), np.array(v), np.array(a)))

    def on_cartesian(self, msg) -> None:
        t = C.stamp_ns(msg.header.stamp)
        try:
            ref = C.cartesian_reference_arrays(msg)
            if not all(np.all(np.isfinite(r)) for r in ref):
                raise ValueError("non-finite values")
        except (IndexError, ValueError) as exc:
            self.refuse("cartesian reference",
                        "no trajectory point" if isinstance(exc, IndexError) else str(exc), t)
            self.hold_last("cartesian", self.cart, t)
            return
        self.store("cartesian", self.cart, t, ref)

    def on_force(self, msg) -> None:
        t = C.stamp_ns(msg.header.stamp)
        f = C.wrench_array(msg)[:3]
        if not np.all(np.isfinite(f)):
            self.refuse("force reference", "non-finite values", t)
            self.hold_last("force", self.force, t)
            return
        self.store("force", self.force, t, f)

    def on_wrench(self, msg) -> None:
        t = C.stamp_ns(msg.header.stamp)
        w = C.wrench_array(msg)
        if not np.all(np.isfinite(w)):
            self.refuse("wrench", "non-finite values", t)
            self.hold_last("wrench", self.wrench, t)
            return
        self.store("wrench", self.wrench, t, w)

    def store(self, kind: str, table: dict, t: int, value) -> None:
        self.latest[kind] = value
        if self.lockstep:
            if kind not in self.ahead and ((not self.state_seen and t > 0) or (
                    self.state_period and t >= self.last_t + 2 * self.state_period)):
                self.ahead.add(kind)  # two steps ahead of the newest state, or past 0 before it: a lookahead
            self.newest_valid[kind] = max(t, self.newest_valid.get(kind, t))
            pending = self.pending_holds.get(kind)
            for held_t in sorted(h for h in pending or () if h < t):  # passed without a valid input
                held, _since = pending.pop(held_t)
                if held_t not in table and held_t > self.last_answered:
                    table[held_t] = held
                    self.try_compute(held_t, kind)
            table[t] = value
            self.try_compute(t, kind)

    def try_compute(self, t: int, by: str) -> None:
        """Answer state t once every input of step t is in (lockstep) or at once (realtime); ``by``: the
        input that just arrived (counted when it completes a step: what the loop waited for)."""
        if t not in self.states:
            return
        if self.lockstep:
            for table in self.needed:
                if t not in table:
                    return
            refs = References(joint=self.joint.pop(t, None), cartesian=self.cart.pop(t, None),
                              force=self.force.pop(t, None))
            wrench = self.wrench.pop(t, None)
        else:
            if any(k not in self.latest for k in self.needs):
                return  # realtime: no reference yet, the plant's watchdog holds the arm
            refs = References(joint=self.latest.get("joint"), cartesian=self.latest.get("cartesian"),
                              force=self.latest.get("force"))
            wrench = self.latest.get("wrench")
        state = self.states.pop(t)
        self.last_answered = max(self.last_answered, t)
        self.completed_by[by] = self.completed_by.get(by, 0) + 1
        try:
            tau = self.controller.step(T.seconds(t), state, refs, wrench)
        except FloatingPointError as exc:
            self.refuse("command", str(exc))
            return
        self.publish_command(self.cmd_bytes(t, tau))  # serialised bytes (wire.py), as core_loop records
        labels, values = self.law.diagnostics()
        self.publish_state(self.state_bytes(t, labels, values))
        self.published[T.EFFORT_COMMAND] += 1
        self.published[T.CONTROLLER_STATE] += 1
        if self.markers and (self.controller.steps - 1) % MK.MARKERS_EVERY == 0:  # as core_loop does
            self.markers_pub.publish(MK.encode(CM.controller_markers_for(
                t, law=self.law, model=self.marker_model, q=state.q, reference=refs, wrench=wrench,
                labels=labels, values=values)))
            self.published[T.CONTROLLER_MARKERS] += 1
        if self.controller.saturation.last:  # a joint clamped this step: warn once per joint
            newly = self.law.saturated & ~self.saturation_reported
            if newly.any():
                self.saturation_reported |= newly
                joints = [self.model.joint_names[i] for i in np.nonzero(newly)[0]]
                self.get_logger().warning(f"effort saturated on {joints} at t = {T.seconds(t):.3f} s "
                                          f"(limits {self.model.effort_limit.tolist()})")

    def finish(self) -> None:
        self.summary.update({"published": dict(self.published), "refused_inputs": self.refused,
                             "refused_by_input": dict(self.refused_by),
                             "states_before_ready": self.states_before_ready,
                             "completed_by": dict(self.completed_by),
                             "fixed_layout_reads": {T.JOINT_STATES: self.read_state.hits,
                                                    T.JOINT_REFERENCE: self.read_reference.hits},
                             "saturation_events": self.controller.saturation.events.tolist()})


def run_controller(scheme: str, argv: list[str] | None = None, prog: str | None = None) -> None:
    """Run the controller node of ``scheme``; ``prog`` names the command (the scheme's alias, or
    ``controller``, whose examples then pass -p scheme:=...)."""
    prog = prog or scheme
    try:
        law_cls = load_law(scheme)
        params = (scheme_param(scheme), *NODE_PARAMS, *law_params(law_cls))
    except (ValueError, ConfigError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    description = f"{scheme}: {law_summary(law_cls)}\n\n{__doc__.strip()}"
    topics = ["  publishes  /effort_command /controller/state /controller/markers", "  subscribes /joint_states"
              + "".join(f" {t}" for k, t in (("joint", T.JOINT_REFERENCE), ("cartesian", T.CARTESIAN_REFERENCE),
                                             ("force", T.FORCE_REFERENCE), ("wrench", T.EE_WRENCH))
                        if k in law_cls.NEEDS)]
    head = prog if prog == scheme else f"{prog} --ros-args -p scheme:={scheme}"
    ros = "--ros-args " if prog == scheme else ""
    examples = [f"{head} {ros or ''}-p mode:=lockstep   # the law's default gains"]
    vector = next((p for p in law_params(law_cls) if p.type_name() == "double[]" and not p.read_only), None)
    if vector is not None:  # a list quoted for bash; rcl reads [1.0, 2.0] as double[] (write 2.0, not 2)
        examples.append(f"{head} {ros}-p '{vector.name}:={[float(x) for x in vector.default]}'")
    from rpr_sim.model.config import config_dir

    scenario = next((p.stem for p in sorted((config_dir() / "scenarios").glob("*.yaml"), key=lambda p: p.stem != scheme)
                     if f"scheme: {scheme}\n" in p.read_text()), None)  # a scenario of this scheme, if any
    if scenario is not None:
        examples.append(f"rpr-run {scenario} --emit runs/{scenario}_graph && {prog} --ros-args --params-file "
                        f"runs/{scenario}_graph/params/{node_name_of(scheme, law_cls)}.yaml")
    sys.exit(run_node(lambda: ControllerNode(scheme), prog, description, params, "\n".join(topics), argv, examples))


def scheme_of_args(argv: list[str]) -> str | None:
    """The ``scheme`` parameter the --ros-args give (``-p scheme:=X``, or ``scheme`` under ros__parameters
    in a ``--params-file``; the last one wins, as in rcl), read before rclpy starts: the node's name
    and its other parameters depend on it. None when none is given; ConfigError for an unreadable file."""
    import yaml

    from rpr_sim.model.config import load_yaml

    def in_file(data: Any) -> str | None:
        found = None
        if isinstance(data, dict):
            for key, value in data.items():
                if key == "ros__parameters" and isinstance(value, dict) and "scheme" in value:
                    found = str(value["scheme"])
                elif (inner := in_file(value)) is not None:
                    found = inner
        return found

    scheme = None
    inside = False
    for i, word in enumerate(argv):
        if word == "--ros-args":
            inside = True
        elif word == "--":
            inside = False
        elif inside and i + 1 < len(argv):
            nxt = argv[i + 1]
            if word in ("-p", "--param") and nxt.startswith("scheme:="):
                value = yaml.safe_load(nxt[len("scheme:="):])
                scheme = None if value is None else str(value)
            elif word == "--params-file":
                scheme = in_file(load_yaml(nxt)) or scheme
    return scheme


HELP = """usage: ros2 run rpr_arm controller --ros-args -p scheme:=<name> [--params-file FILE | -p name:=value ...]

The controller node of any control law: the built-in schemes and every law another package registers
in the rpr_arm.laws entry-point group (docs/own_controller.md), or a module:Class path.
`controller --help --ros-args -p scheme:=<name>` shows that law's parameters and topics.

laws:
{laws}

parameters:
  scheme (string)
      the control law (required)
{node}
examples (with the venv active; `ros2 run rpr_arm controller ...` takes the same arguments):
  controller --ros-args -p scheme:=joint_pd_gravity -p mode:=lockstep
  controller --ros-args -p scheme:=joint_inverse_dynamics -p 'KP:=[100.0, 100.0, 100.0]'

exit codes: 0 ok, 1 the run failed, 2 bad parameters or config, 130 interrupted"""


def main(argv: list[str] | None = None) -> None:
    """``controller``: the law comes from ``-p scheme:=<name>`` (or a params file); without one, --help
    lists the laws and anything else exits 2."""
    from rpr_controllers import plugins

    argv = list(sys.argv if argv is None else argv)
    try:
        scheme = scheme_of_args(argv)
    except ConfigError as exc:
        print(f"controller: error: params file {exc}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    if scheme is not None:
        run_controller(scheme, argv, prog="controller")
        return
    ros_at = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    if any(a in ("-h", "--help") for a in argv[1:ros_at]):
        laws = "\n".join(f"  {e.name:<24} {e.package}" for e in plugins.registered())
        node = "".join(f"  {p.name} ({p.type_name()}, default {p.default!r})\n      {p.description}\n"
                       for p in (*NODE_PARAMS, *COMMON_PARAMS))
        print(HELP.format(laws=laws or "  (none registered: reinstall rpr_arm)", node=node))
        sys.exit(EXIT_OK)
    extra = [a for a in argv[1:ros_at] if a != "--debug"]
    if extra:
        print(f"controller: error: unexpected argument '{extra[0]}' (parameters go after --ros-args; see --help)",
              file=sys.stderr)
    else:
        print("controller: error: no law: give one with --ros-args -p scheme:=<name> (rpr-run --list-laws "
              "lists them)", file=sys.stderr)
    sys.exit(EXIT_BAD_INPUT)
