"""Topic names, message types, QoS, and who publishes and subscribes each, of the rpr_arm graph. Pure:
importable without rclpy.

Wrench sign conventions (written once, here):
- ``/contact_wrench``: the wrench the ENVIRONMENT APPLIES ON THE END EFFECTOR, [f; μ] in base axes at
  the end-effector point (what rpr_sim.world.contact's ``wrench_on_ee`` returns).
- ``/ee_wrench``: the force/torque sensor, h_e = −contact wrench: the wrench the END EFFECTOR EXERTS ON
  THE ENVIRONMENT, base axes. This is the h_e of eq 2.3 (B q̈ + … = τ − Jᵀ h_e), the f_e of section 5,
  and the convention of ``/force_reference`` (f_d). The sensor at step k reports the wrench that was
  applied over the step that ended at t_k (zero at k = 0): a one-step-delayed, noise-free sensor.
- The report plots the environment's force on the end effector (negative when it pushes back); our
  figures say on every axis label which of the two they show.

Stamps: every message carries the sim-time stamp t_k = k · period of the plant state it belongs to.
"""

from __future__ import annotations

from dataclasses import dataclass

import yaml

_INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE as rosbag2 writes it


def qos_profile_yaml(
    reliability: str = "reliable",
    durability: str = "volatile",
    history: str = "unknown",
    depth: int = 0,
) -> str:
    """One offered QoS profile in the YAML form rosbag2 (metadata v9) stores per topic.

    The default is what the rosbag2 recorder sees for an ordinary rclpy/rclcpp publisher
    (history and depth are not visible through discovery, hence ``unknown``/``0``). Use
    ``durability="transient_local"`` for latched topics such as ``/tf_static``.
    """
    profile = {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(_INFINITE),
        "lifespan": dict(_INFINITE),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(_INFINITE),
        "avoid_ros_namespace_conventions": False,
    }
    return yaml.safe_dump([profile], sort_keys=False, default_flow_style=False)


#: The conditions a row of TOPICS may name (``when``), each true or false for one run (rpr_sim.tools.plan
#: evaluates them from the scenario, without building the plant).
CONDITIONS: dict[str, str] = {
    "always": "every run",
    "environment node": "an environment node runs (a contact model, or free space with node: true)",
    "contact model": "the environment is a contact model, not free space",
    "references": "the scenario has a reference, so the trajectory node runs",
    "joint reference": "the scenario has a joint reference",
    "cartesian reference": "the scenario has a Cartesian reference",
    "force reference": "the scenario has a force reference",
    "needs joint": "the control law NEEDS the joint reference",
    "needs cartesian": "the control law NEEDS the Cartesian reference",
    "needs force": "the control law NEEDS the force reference",
    "needs wrench": "the control law NEEDS the measured wrench",
    "markers": "the control law draws markers (rpr_interfaces.markers.has_markers)",
    "record": "the run records a bag, so the recorder runs",
}
ALWAYS = "always"

#: node role -> the condition under which its node runs (the controller node is named after its control law)
ROLES: dict[str, str] = {"plant": ALWAYS, "controller": ALWAYS, "trajectory": "references",
                         "environment": "environment node", "recorder": "record"}


@dataclass(frozen=True)
class Subscriber:
    role: str  # a key of ROLES
    when: str = ALWAYS  # a key of CONDITIONS


RECORDER = Subscriber("recorder")  # the recorder subscribes to every topic on the graph


@dataclass(frozen=True)
class Topic:
    """One topic of the graph. It is published when its publisher's node runs and ``when`` holds, and each
    subscriber's node subscribes when it runs, the topic is published, and the subscriber's ``when`` holds."""

    name: str
    type: str  # ROS type name, pkg/msg/Type
    publisher: str  # the role that publishes it ("bag": not on the graph, written into the bag)
    description: str
    subscribers: tuple[Subscriber, ...] = ()
    when: str = ALWAYS


#: In the order the recorder records them (and core_loop writes them into the bag).
TOPICS: dict[str, Topic] = {t.name: t for t in [
    Topic("/clock", "rosgraph_msgs/msg/Clock", "plant", "sim time; all nodes run with use_sim_time",
          (Subscriber("trajectory"), RECORDER)),
    Topic("/joint_states", "sensor_msgs/msg/JointState", "plant",
          "position, velocity, effort = the torque applied over the last step", (Subscriber("controller"), RECORDER)),
    Topic("/ee_pose", "geometry_msgs/msg/PoseStamped", "plant", "end-effector pose in the base frame",
          (Subscriber("environment"), RECORDER)),
    Topic("/ee_twist", "geometry_msgs/msg/TwistStamped", "plant", "end-effector twist, base axes",
          (Subscriber("environment", "contact model"), RECORDER)),
    Topic("/ee_wrench", "geometry_msgs/msg/WrenchStamped", "plant",
          "F/T sensor: h_e, the wrench the end effector exerts on the environment",
          (Subscriber("controller", "needs wrench"), RECORDER)),
    Topic("/plant/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "plant",
          "counters: rejected commands and wrenches, saturation, latency, deadline misses, watchdog", (RECORDER,)),
    Topic("/contact_wrench", "geometry_msgs/msg/WrenchStamped", "environment",
          "the wrench the environment applies on the end effector (= -h_e)", (Subscriber("plant"), RECORDER)),
    Topic("/joint_reference", "trajectory_msgs/msg/JointTrajectory", "trajectory",
          "one point: q_d, qd_d, qdd_d", (Subscriber("controller", "needs joint"), RECORDER), "joint reference"),
    Topic("/cartesian_reference", "trajectory_msgs/msg/MultiDOFJointTrajectory", "trajectory",
          "one point: x_d (translation), xd_d (linear velocity), xdd_d (linear acceleration)",
          (Subscriber("controller", "needs cartesian"), RECORDER), "cartesian reference"),
    Topic("/force_reference", "geometry_msgs/msg/WrenchStamped", "trajectory",
          "f_d, in the h_e convention (what the end effector should exert)",
          (Subscriber("controller", "needs force"), RECORDER), "force reference"),
    Topic("/effort_command", "sensor_msgs/msg/JointState", "controller",
          "effort only, stamped with the state it answers", (Subscriber("plant"), RECORDER)),
    Topic("/controller/state", "sensor_msgs/msg/JointState", "controller",
          "self-describing diagnostics: name[i] labels position[i] (errors, estimates, frames)", (RECORDER,)),
    Topic("/controller/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "controller",
          "refused inputs by kind (wrong size, non-finite, empty), published when one is refused", (RECORDER,)),
    Topic("/robot_description", "std_msgs/msg/String", "plant",
          "the URDF of the simulated robot (rpr_sim.model.urdf), transient local, once", (RECORDER,)),
    Topic("/environment/markers", "visualization_msgs/msg/MarkerArray", "environment",
          "the contact plane and its spring axis (rpr_interfaces.markers), transient local, once", (RECORDER,)),
    Topic("/controller/markers", "visualization_msgs/msg/MarkerArray", "controller",
          "T_d (cube), the compliant frame x_t, the measured force arrow; every 20th step", (RECORDER,), "markers"),
    # "bag": not on the graph (tf2_msgs is not among the PyPI wheels); the recorder and core_loop write them
    Topic("/tf", "tf2_msgs/msg/TFMessage", "bag",
          "the arm's link transforms, one per /joint_states message, at its stamp (rpr_sim.nodes.tf)"),
    Topic("/tf_static", "tf2_msgs/msg/TFMessage", "bag",
          "the fixed transforms (link3 -> ee), once"),
]}

CLOCK = "/clock"
JOINT_STATES = "/joint_states"
EE_POSE = "/ee_pose"
EE_TWIST = "/ee_twist"
EE_WRENCH = "/ee_wrench"
CONTACT_WRENCH = "/contact_wrench"
JOINT_REFERENCE = "/joint_reference"
CARTESIAN_REFERENCE = "/cartesian_reference"
FORCE_REFERENCE = "/force_reference"
EFFORT_COMMAND = "/effort_command"
PLANT_DIAGNOSTICS = "/plant/diagnostics"
CONTROLLER_STATE = "/controller/state"
CONTROLLER_DIAGNOSTICS = "/controller/diagnostics"
ROBOT_DESCRIPTION = "/robot_description"
ENVIRONMENT_MARKERS = "/environment/markers"
CONTROLLER_MARKERS = "/controller/markers"
TF = "/tf"  # written into the bag by the recorder (and core_loop): tf2_msgs is not among the PyPI wheels
TF_STATIC = "/tf_static"
#: recorded with transient-local durability: published once, for late joiners (as robot_state_publisher does)
LATCHED_TOPICS = frozenset({ROBOT_DESCRIPTION, ENVIRONMENT_MARKERS, TF_STATIC})
#: ROS's own topic, not in TOPICS: every node's rcl publishes a ParameterEvent on it when the node declares,
#: changes or deletes a parameter (stamped with that node's clock; ``node`` names the node whose parameter
#: it is: DDS authenticates no sender). Nobody waits for it and the plan counts no subscriber of it; the
#: recorder subscribes and puts it in the bag once some parameter changes (docs/architecture.md, Bags).
PARAMETER_EVENTS = "/parameter_events"
PARAMETER_EVENTS_TYPE = "rcl_interfaces/msg/ParameterEvent"
READY = "/rpr/ready"  # std_msgs/String, transient local: a node's name once its topics are matched
STATUS = "/rpr/status"  # std_msgs/String, transient local: the plant's "running" / "done" / "failed: ..."

#: reliable, keep-last with a deep history: in lockstep at most one message per step is in flight on a
#: control topic, and the recorder may lag by seconds without a loss.
DATA_QOS_DEPTH = 50000
BASE_FRAME = "base_link"


@dataclass(frozen=True)
class QosSpec:
    reliable: bool = True
    depth: int = DATA_QOS_DEPTH
    transient_local: bool = False


DATA_QOS = QosSpec()
LATCHED_QOS = QosSpec(depth=100, transient_local=True)
#: rclpy's qos_profile_parameter_events (reliable, keep last 1000, volatile): what every node offers
PARAMETER_EVENTS_QOS = QosSpec(depth=1000)


def offered_qos_yaml(spec: QosSpec = DATA_QOS) -> str:
    """The offered_qos_profiles text rosbag2 writes in metadata.yaml for a publisher with this QoS
    (the YAML itself is qos_profile_yaml's)."""
    return qos_profile_yaml(reliability="reliable" if spec.reliable else "best_effort",
                            durability="transient_local" if spec.transient_local else "volatile",
                            history="keep_last", depth=spec.depth)


NS_PER_S = 1_000_000_000


def seconds(t_ns: int) -> float:
    """The one conversion from integer stamps to float seconds, used by every node and core_loop."""
    return t_ns / 1e9


def split_ns(t_ns: int) -> tuple[int, int]:
    return t_ns // NS_PER_S, t_ns % NS_PER_S
