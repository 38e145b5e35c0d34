"""The graph's messages as plain dicts and CDR bytes (pure: no rclpy).

One builder per message the graph publishes. Nodes publish ``encode(type, dict)`` bytes straight to
rclpy (``Publisher.publish`` takes serialised bytes), which skips building an rclpy message and its
C conversion (about 30 µs a message); ``core_loop`` writes the same dicts to its bag. So the node
graph and the in-process run produce byte-identical messages.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rpr_interfaces.topics import BASE_FRAME, NS_PER_S
from rpr_sim.bag import encode_cdr

_ZERO3 = {"x": 0.0, "y": 0.0, "z": 0.0}


def stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // NS_PER_S, "nanosec": t_ns % NS_PER_S}


def header(t_ns: int, frame: str = BASE_FRAME) -> dict[str, Any]:
    return {"stamp": {"sec": t_ns // NS_PER_S, "nanosec": t_ns % NS_PER_S}, "frame_id": frame}


def vec3(v: Sequence[float]) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def clock(t_ns: int) -> dict[str, Any]:
    return {"clock": stamp(t_ns)}


def joint_state(t_ns: int, names: list[str], q=None, qd=None, effort=None) -> dict[str, Any]:
    m: dict[str, Any] = {"header": header(t_ns, ""), "name": names}
    if q is not None:
        m["position"] = q
    if qd is not None:
        m["velocity"] = qd
    if effort is not None:
        m["effort"] = effort
    return m


def pose_stamped(t_ns: int, p, quat_xyzw) -> dict[str, Any]:
    return {"header": header(t_ns), "pose": {"position": vec3(p),
                                             "orientation": tuple(float(x) for x in quat_xyzw)}}


def twist_stamped(t_ns: int, twist) -> dict[str, Any]:
    return {"header": header(t_ns), "twist": {"linear": vec3(twist[:3]), "angular": vec3(twist[3:6])}}


def wrench_stamped(t_ns: int, w) -> dict[str, Any]:
    return {"header": header(t_ns), "wrench": {"force": vec3(w[:3]),
                                               "torque": vec3(w[3:6]) if len(w) >= 6 else _ZERO3}}


def joint_reference(t_ns: int, names: list[str], q, qd, qdd) -> dict[str, Any]:
    return {"header": header(t_ns, ""), "joint_names": names,
            "points": [{"positions": q, "velocities": qd, "accelerations": qdd}]}


def cartesian_reference(t_ns: int, p, v, a) -> dict[str, Any]:
    return {"header": header(t_ns), "joint_names": ["ee"], "points": [{
        "transforms": [{"translation": vec3(p), "rotation": (0.0, 0.0, 0.0, 1.0)}],
        "velocities": [{"linear": vec3(v)}], "accelerations": [{"linear": vec3(a)}]}]}


def diagnostics(t_ns: int, robot: str, values: dict[str, Any], message: str, level: int = 0) -> dict[str, Any]:
    kv = [{"key": k, "value": f"{v:.6g}" if isinstance(v, float) else str(v)} for k, v in values.items()]
    return {"header": header(t_ns, ""), "status": [{"level": level, "name": "plant", "message": message,
                                                   "hardware_id": robot, "values": kv}]}


TYPES = {
    "clock": "rosgraph_msgs/msg/Clock",
    "joint_state": "sensor_msgs/msg/JointState",
    "pose_stamped": "geometry_msgs/msg/PoseStamped",
    "twist_stamped": "geometry_msgs/msg/TwistStamped",
    "wrench_stamped": "geometry_msgs/msg/WrenchStamped",
    "joint_reference": "trajectory_msgs/msg/JointTrajectory",
    "cartesian_reference": "trajectory_msgs/msg/MultiDOFJointTrajectory",
    "diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


def encode(type_name: str, msg: dict[str, Any]) -> bytes:
    """CDR bytes (with the encapsulation header) ready for Publisher.publish or a bag."""
    return encode_cdr(type_name, msg)
