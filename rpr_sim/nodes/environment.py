"""environment: the contact model of the scenario (rpr_sim.world.contact), from /ee_pose and /ee_twist to
/contact_wrench, the wrench the environment applies on the end effector, stamped with the state's step.
In free space (contact type none) the wrench is zero wherever the end effector is: the node then answers
each /ee_pose at once and does not subscribe to /ee_twist. At start it publishes /environment/markers
once (transient local): the contact plane and its spring axis (rpr_interfaces.markers)."""

from __future__ import annotations

import sys

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from visualization_msgs.msg import MarkerArray

from rpr_interfaces import convert as C
from rpr_interfaces import markers as MK
from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_sim.nodes.common import Param, RprNode, read_stamped, run_node

PROG = "environment"
DESCRIPTION = __doc__
TOPICS_HELP = """  publishes  /contact_wrench /environment/markers (transient local, once)
  subscribes /ee_pose /ee_twist (not in free space: type none)"""
PARAMS = (
    Param("contact", "{type: none}", "the contact model as a YAML mapping, e.g. "
          "{type: spring_plane, axis: z, side: -1, position: 0.5, stiffness: 1000} (see rpr_sim.world.contact; on the "
          "command line a quoted YAML string: see the examples)"),
)


def parse_contact(text: str):
    """A contact model from the YAML text of the 'contact' parameter; ConfigError names the key."""
    import yaml

    from rpr_sim.model.config import ConfigError, Section
    from rpr_sim.world.contact import contact_from_config

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"parameter 'contact' is not valid YAML: {str(exc).splitlines()[0]}",
                          file="node environment") from None
    return contact_from_config(Section(data, file="node environment parameter 'contact'"))



class EnvironmentNode(RprNode):
    PARAMS = PARAMS
    SIM_TIME_SOURCE = T.EE_POSE  # the stamps of the poses it answers drive its clock

    def __init__(self):
        super().__init__("environment")
        self.model = parse_contact(self.param("contact"))
        self.pose: dict[int, np.ndarray] = {}
        self.twist: dict[int, np.ndarray] = {}
        self.published = 0
        self.malformed_inputs = 0
        self.non_finite_inputs = 0
        self.no_twist = np.zeros(3)  # free space: the twist is not read

    def start(self, executor) -> None:
        q = C.qos()
        self.pub = self.create_publisher(WrenchStamped, T.CONTACT_WRENCH, q)
        self.wrench_bytes = W.SixBytes()
        # the plant's layouts, read by one unpack (wire.FixedLayoutReader); any other is read in full
        self.read_pose, self.read_twist = W.PoseBytes().reader(), W.SixBytes().reader()
        subs = {T.EE_POSE: self.create_subscription(PoseStamped, T.EE_POSE, self.on_pose, q, raw=True)}
        if not self.model.free_space:  # free space: the wrench needs no twist
            subs[T.EE_TWIST] = self.create_subscription(TwistStamped, T.EE_TWIST, self.on_twist, q, raw=True)
        self.markers_pub = self.latched_publisher(MarkerArray, T.ENVIRONMENT_MARKERS)
        self.markers_pub.publish(MK.encode(MK.environment_markers(self.model.describe())))  # CDR bytes
        self.wait_until_matched(executor, {T.CONTACT_WRENCH: self.pub, T.ENVIRONMENT_MARKERS: self.markers_pub},
                                subs)
        self.get_logger().info(f"contact model: {self.model.describe()}")
        self.announce_ready()

    def read_input(self, data: bytes, reader, msg_type, topic: str, vector) -> tuple[int, np.ndarray] | None:
        """(stamp ns, the 3-vector) of /ee_pose or /ee_twist; None for a buffer that is no msg_type
        (refused, counted, logged)."""
        try:
            t, values = read_stamped(data, reader, msg_type, lambda m: C.point_array(vector(m)))
        except ValueError as exc:
            self.malformed_inputs += 1
            self.get_logger().warning(f"{topic} message refused: {exc} ({self.malformed_inputs} so far)",
                                      throttle_duration_sec=1.0)
            return None
        v = np.array(values[:3])
        if not np.all(np.isfinite(v)):  # no wrench from it: the step's own input may still come
            self.non_finite_inputs += 1
            self.get_logger().warning(f"{topic} message refused: non-finite values {v.tolist()} at t = "
                                      f"{T.seconds(t):.6g} s ({self.non_finite_inputs} so far)",
                                      throttle_duration_sec=1.0)
            return None
        return t, v

    def on_pose(self, data: bytes) -> None:
        got = self.read_input(data, self.read_pose, PoseStamped, T.EE_POSE, lambda m: m.pose.position)
        if got is None:
            return
        t, p = got
        self.set_sim_time(t)
        if self.model.free_space:  # the wrench is zero wherever the end effector is: no twist to wait for
            self.answer(t, p, self.no_twist)
            return
        self.pose[t] = p
        self.respond(t)

    def on_twist(self, data: bytes) -> None:
        got = self.read_input(data, self.read_twist, TwistStamped, T.EE_TWIST, lambda m: m.twist.linear)
        if got is None:
            return
        t, v = got
        self.twist[t] = v
        self.respond(t)

    def respond(self, t: int) -> None:
        if t in self.pose and t in self.twist:
            self.answer(t, self.pose.pop(t), self.twist.pop(t))
        elif not self.live:
            self.pose.pop(t, None)
            self.twist.pop(t, None)

    def answer(self, t: int, p: np.ndarray, v: np.ndarray) -> None:
        if not self.live:  # restarted in realtime: nothing before the recorder is matched too
            return
        w = self.model.wrench_on_ee(p, v)
        self.pub.publish(self.wrench_bytes(t, w))  # serialised bytes (wire.py), as core_loop records
        self.published += 1

    def finish(self) -> None:
        self.summary["published"] = {T.CONTACT_WRENCH: self.published, T.ENVIRONMENT_MARKERS: 1}
        self.summary["fixed_layout_reads"] = {T.EE_POSE: self.read_pose.hits, T.EE_TWIST: self.read_twist.hits}
        self.summary["malformed_inputs"] = self.malformed_inputs
        self.summary["non_finite_inputs"] = self.non_finite_inputs


EXAMPLES = (
    "environment --ros-args -p \"contact:='{type: spring_plane, axis: z, side: -1, position: 0.5, "
    "stiffness: 1000}'\"",
    "environment   # free space: a zero wrench for every /ee_pose",
)


def main(argv: list[str] | None = None) -> None:
    sys.exit(run_node(EnvironmentNode, PROG, DESCRIPTION, PARAMS, TOPICS_HELP, argv, EXAMPLES))


if __name__ == "__main__":
    main()
