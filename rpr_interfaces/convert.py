"""numpy <-> ROS message conversion, and the QoS profiles (needs the ROS message packages)."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Transform, Twist, TwistStamped, WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import (
    JointTrajectory,
    JointTrajectoryPoint,
    MultiDOFJointTrajectory,
    MultiDOFJointTrajectoryPoint,
)

from rpr_interfaces.topics import BASE_FRAME, DATA_QOS, NS_PER_S, QosSpec


def qos(spec: QosSpec = DATA_QOS) -> QoSProfile:
    return QoSProfile(
        depth=spec.depth, history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local else DurabilityPolicy.VOLATILE)


def stamp(t_ns: int) -> Time:
    return Time(sec=t_ns // NS_PER_S, nanosec=t_ns % NS_PER_S)


def stamp_ns(t: Time) -> int:
    return t.sec * NS_PER_S + t.nanosec


def joint_state(t_ns: int, names: list[str], q: np.ndarray | None, qd: np.ndarray | None,
                effort: np.ndarray | None) -> JointState:
    m = JointState()
    m.header.stamp = stamp(t_ns)
    m.name = names
    if q is not None:
        m.position = q.tolist()
    if qd is not None:
        m.velocity = qd.tolist()
    if effort is not None:
        m.effort = effort.tolist()
    return m


def pose_stamped(t_ns: int, p: np.ndarray, quat_xyzw: np.ndarray) -> PoseStamped:
    m = PoseStamped()
    m.header.stamp = stamp(t_ns)
    m.header.frame_id = BASE_FRAME
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in p)
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in quat_xyzw)
    return m


def twist_stamped(t_ns: int, twist: np.ndarray) -> TwistStamped:
    m = TwistStamped()
    m.header.stamp = stamp(t_ns)
    m.header.frame_id = BASE_FRAME
    m.twist.linear.x, m.twist.linear.y, m.twist.linear.z = (float(v) for v in twist[:3])
    m.twist.angular.x, m.twist.angular.y, m.twist.angular.z = (float(v) for v in twist[3:6])
    return m


def wrench_stamped(t_ns: int, w: np.ndarray) -> WrenchStamped:
    m = WrenchStamped()
    m.header.stamp = stamp(t_ns)
    m.header.frame_id = BASE_FRAME
    f, tq = m.wrench.force, m.wrench.torque
    f.x, f.y, f.z = float(w[0]), float(w[1]), float(w[2])
    if len(w) >= 6:
        tq.x, tq.y, tq.z = float(w[3]), float(w[4]), float(w[5])
    return m


def wrench_array(m: WrenchStamped) -> np.ndarray:
    f, t = m.wrench.force, m.wrench.torque
    return np.array([f.x, f.y, f.z, t.x, t.y, t.z])


def point_array(m) -> np.ndarray:
    return np.array([m.x, m.y, m.z])


def joint_reference(t_ns: int, names: list[str], q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> JointTrajectory:
    m = JointTrajectory()
    m.header.stamp = stamp(t_ns)
    m.joint_names = names
    pt = JointTrajectoryPoint()
    pt.positions, pt.velocities, pt.accelerations = q.tolist(), qd.tolist(), qdd.tolist()
    m.points = [pt]
    return m


def cartesian_reference(t_ns: int, p: np.ndarray, v: np.ndarray, a: np.ndarray) -> MultiDOFJointTrajectory:
    m = MultiDOFJointTrajectory()
    m.header.stamp = stamp(t_ns)
    m.header.frame_id = BASE_FRAME
    m.joint_names = ["ee"]
    pt = MultiDOFJointTrajectoryPoint()
    tf = Transform()
    tf.translation.x, tf.translation.y, tf.translation.z = (float(x) for x in p)
    tf.rotation.w = 1.0
    vel, acc = Twist(), Twist()
    vel.linear.x, vel.linear.y, vel.linear.z = (float(x) for x in v)
    acc.linear.x, acc.linear.y, acc.linear.z = (float(x) for x in a)
    pt.transforms, pt.velocities, pt.accelerations = [tf], [vel], [acc]
    m.points = [pt]
    return m


def cartesian_reference_arrays(m: MultiDOFJointTrajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pt = m.points[0]
    if not (pt.transforms and pt.velocities and pt.accelerations):
        raise ValueError("cartesian reference: the point needs a transform, a velocity and an acceleration")
    return (point_array(pt.transforms[0].translation), point_array(pt.velocities[0].linear),
            point_array(pt.accelerations[0].linear))
