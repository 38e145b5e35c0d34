"""trajectory: streams the scenario's references with analytic derivatives (rpr_sim.world.trajectories).

On each /clock tick t_k it publishes /joint_reference, /cartesian_reference and /force_reference
(those configured) stamped t_k. With lookahead_period T and lookahead_steps m it streams them one
step at a time, in order and each step once: t = 0 .. (m - 1) T when ready, then on /clock t_k every
step up to t_k + m T not yet published (none past duration). References outside the joint limits or the
workspace are refused at start, with the first failing time, never discovered mid-run. A /clock it
cannot read, or (with lookahead_period) off that step grid or past duration, is refused and counted."""

from __future__ import annotations

import sys

from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from rpr_interfaces import convert as C
from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_sim.model import load_robot
from rpr_sim.model.config import ConfigError
from rpr_sim.nodes.common import Param, RprNode, WarningThrottle, raw_publisher, run_node

PROG = "trajectory"
DESCRIPTION = __doc__
TOPICS_HELP = """  publishes  /joint_reference /cartesian_reference /force_reference (each only when configured)
  subscribes /clock"""
PARAMS = (
    Param("robot", "rpr", "robot the references are validated against (limits, workspace)"),
    Param("joint_reference", "", "joint reference as a YAML mapping, e.g. {type: setpoint, value: [0, 0.1, 0]} "
          "(on the command line a quoted YAML string: see the examples)"),
    Param("cartesian_reference", "", "Cartesian position reference as a YAML mapping (type circle, quintic, ...)"),
    Param("force_reference", "", "force reference f_d (h_e convention) as a YAML mapping"),
    Param("duration", 10.0, "horizon in sim seconds over which the references are validated", min=0.0),
    Param("lookahead_period", 0.0, "lockstep speed-up: if > 0 (the control period), answer /clock t_k with the "
          "references lookahead_steps periods ahead (none past duration), so that the trajectory hop is off the "
          "critical path. 0: answer /clock t_k with t_k", min=0.0, max=1.0),
    Param("lookahead_steps", 1, "with lookahead_period: publish t = 0 .. (m - 1) x the period once ready and "
          "answer /clock t_k with t_k + m x the period (m = this), so that a reference late by up to m - 1 "
          "periods still does not hold the loop", min=1, max=1000),
)
KINDS = (("joint", "joint_reference", T.JOINT_REFERENCE), ("cartesian", "cartesian_reference",
         T.CARTESIAN_REFERENCE), ("force", "force_reference", T.FORCE_REFERENCE))


def parse_reference(text: str, kind: str, dim: int, model, duration: float):
    import yaml

    from rpr_sim.model.config import ConfigError, Section
    from rpr_sim.world.trajectories import reference_from_config, validate_reference

    where = f"node trajectory parameter '{kind}_reference'"
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"not valid YAML: {str(exc).splitlines()[0]}", file=where) from None
    ref = reference_from_config(Section(data, file=where), kind, dim)
    try:
        validate_reference(ref, model, duration)
    except ValueError as exc:
        raise ConfigError(f"refused: {exc}", file=where) from None
    return ref


types = {"joint": JointTrajectory, "cartesian": MultiDOFJointTrajectory, "force": WrenchStamped}

class TrajectoryNode(RprNode):
    PARAMS = PARAMS
    SIM_TIME_SOURCE = T.CLOCK  # its own /clock subscription drives its clock too

    def __init__(self):
        super().__init__("trajectory")
        try:
            self.model = load_robot(self.param("robot"))
        except ConfigError as exc:
            raise ConfigError(f"parameter 'robot': {exc}", file="node trajectory") from None
        self.refs = {}
        for kind, pname, _ in KINDS:
            if self.param(pname):
                dim = self.model.nq if kind == "joint" else 3
                self.refs[kind] = parse_reference(self.param(pname), kind, dim, self.model,
                                                  self.param("duration"))
        if not self.refs:
            raise ConfigError("no reference configured (set joint_reference, cartesian_reference or "
                              "force_reference)", file="node trajectory")
        self.published = {topic: 0 for kind, _, topic in KINDS if kind in self.refs}
        self.period_ns = round(self.param("lookahead_period") * 1e9)
        self.lookahead_ns = self.period_ns * self.param("lookahead_steps")
        self.end_ns = round(self.param("duration") * 1e9)
        self.clocks_before_ready = 0
        self.malformed_clocks = 0
        self.newest_clock = -1  # the newest /clock taken
        self.next_ns = 0  # with a lookahead: the next step to publish
        self.refused_clocks = {"off_grid": 0, "after_duration": 0}
        self.warnings = WarningThrottle()

    def start(self, executor) -> None:
        q = C.qos()
        self.pub = {topic: self.create_publisher(types[kind], topic, q)
                    for kind, _, topic in KINDS if kind in self.refs}
        self.topic_of = {kind: topic for kind, _, topic in KINDS}
        self.publish_bytes = {topic: raw_publisher(pub) for topic, pub in self.pub.items()}
        self.ref_bytes, self.six_bytes = W.JointReferenceBytes(self.model.joint_names), W.SixBytes()
        sub = self.create_subscription(Clock, T.CLOCK, self.on_clock, q, raw=True)  # wire.read_clock
        self.wait_until_matched(executor, self.pub, {T.CLOCK: sub})
        self.get_logger().info(f"streaming {', '.join(self.refs)} references")
        self.announce_ready()
        if self.lookahead_ns:  # the steps before the first answered /clock
            self.publish_through(self.lookahead_ns - self.period_ns)

    def on_clock(self, data: bytes) -> None:
        try:
            t_ns = W.read_clock(data)
        except ValueError as exc:
            self.malformed_clocks += 1
            self.get_logger().warning(f"/clock message refused: {exc} ({self.malformed_clocks} so far)",
                                      throttle_duration_sec=1.0)
            return
        if (why := self.refusal(t_ns)) is not None:
            self.refused_clocks[why] += 1
            if (line := self.warnings.message(why, f"/clock t = {t_ns} ns refused ({why.replace('_', ' ')}): "
                                                   f"no reference answers it")) is not None:
                self.get_logger().warning(line)
            return
        if t_ns > self.newest_clock:
            self.newest_clock = t_ns
            self.set_sim_time(t_ns)
        if not self.live:  # restarted in realtime: nothing before the recorder is matched too
            self.clocks_before_ready += 1
            return
        if self.lookahead_ns:
            self.publish_through(t_ns + self.lookahead_ns)
        else:
            self.publish(t_ns)

    def refusal(self, t_ns: int) -> str | None:
        """Why a readable /clock t_ns is refused (None: it is taken). With a lookahead the plant's clock
        is on the step grid and ends at duration. An earlier or repeated one is taken (the plant sends
        its current state again to a late node) and publishes nothing new."""
        if self.period_ns and t_ns % self.period_ns:
            return "off_grid"
        if self.period_ns and t_ns > self.end_ns:
            return "after_duration"
        return None

    def publish_through(self, t_ns: int) -> None:
        """With a lookahead: each step up to t_ns (none past duration) not published yet, in order. The
        controller holds a refused reference once a valid one stamped after it has come, as a publisher's
        messages arrive in order: a stray clock ahead of the plant's must not put a step before another."""
        last = min(t_ns, self.end_ns)
        while self.next_ns <= last:
            self.publish(self.next_ns)
            self.next_ns += self.period_ns

    def publish(self, t_ns: int) -> None:
        t = T.seconds(t_ns)
        for kind, ref in self.refs.items():
            p, v, a = ref.sample(t)
            topic = self.topic_of[kind]
            if kind == "joint":  # serialised bytes (wire.py), the same core_loop records
                data = self.ref_bytes(t_ns, p, v, a)
            elif kind == "cartesian":
                data = W.encode(T.TOPICS[topic].type, W.cartesian_reference(t_ns, p, v, a))
            else:
                data = self.six_bytes(t_ns, p)
            self.publish_bytes[topic](data)
            self.published[topic] += 1

    def finish(self) -> None:
        self.summary.update({"published": dict(self.published), "clocks_before_ready": self.clocks_before_ready,
                             "malformed_clocks": self.malformed_clocks,
                             "refused_clocks": dict(self.refused_clocks)})


EXAMPLES = (
    "trajectory --ros-args -p \"joint_reference:='{type: setpoint, value: [0, 0.1, 0]}'\"",
    "trajectory --ros-args -p \"joint_reference:='{type: sum_of_sines, offset: [0.0, 0.05, 0.0], "
    "amplitude: [0.4, 0.05, 0.5], frequency_hz: [0.3, 0.25, 0.4]}'\" -p duration:=5.0",
    "trajectory --ros-args -p \"cartesian_reference:='{type: section_4_2, center: [0.45, 0.0, 0.55], "
    "radius: 0.08, normal: [1.0, 0.0, 1.0]}'\"",
)


def main(argv: list[str] | None = None) -> None:
    sys.exit(run_node(TrajectoryNode, PROG, DESCRIPTION, PARAMS, TOPICS_HELP, argv, EXAMPLES))


if __name__ == "__main__":
    main()
