"""Every private attribute of rclpy and mcap_ros2 that rpr_arm uses, in one place.

rpr_arm reaches past the public APIs in five places, each for a measured reason: a node's clock fed
from an input it already reads (rclpy's TimeSource subscription and the clock handle's override), the
parameter overrides (to refuse an unknown parameter), a publisher's ``publish_raw`` (serialised bytes
without the per-call type dispatch), mcap_ros2's dynamic encoder for the types without a hand-written
one, and (the bench alone) mcap_ros2's channel table. :func:`check` compares the installed version
with the ones this module was written for and raises :class:`UnsupportedVersion` saying what to do;
every accessor calls it, so a node fails at start with one clear line, not mid-run.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from importlib import metadata
from typing import Any

#: distribution -> the versions this module was written for (requirements.txt pins them)
WRITTEN_FOR: dict[str, tuple[str, ...]] = {"rclpy": ("7.1.6",), "mcap_ros2": ("0.6.0",)}
_DISTRIBUTIONS = {"rclpy": ("ros-jazzy-rclpy", "rclpy"), "mcap_ros2": ("mcap-ros2-support",)}

__all__ = ["WRITTEN_FOR", "UnsupportedVersion", "check", "clock_override", "drop_clock_subscription",
           "mcap_dynamic", "mcap_ros2_register_channel", "parameter_overrides", "raw_publisher"]


class UnsupportedVersion(RuntimeError):
    """An installed rclpy or mcap_ros2 that rpr_interfaces.shim was not written for."""


def installed_version(package: str) -> str | None:
    """From the ``<distribution>-<version>.dist-info`` next to the package (one directory listing: about
    1 ms, where importlib.metadata's search of every sys.path entry takes 30-180 ms, at every node's
    start); importlib.metadata when there is none there (an egg, an unusual layout)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.find_spec(package)
    if spec is not None and spec.origin:
        site = Path(spec.origin).resolve().parents[1]
        for dist in _DISTRIBUTIONS[package]:
            norm = dist.replace("-", "_").lower()
            found = sorted(p.name[len(norm) + 1:-len(".dist-info")] for p in site.glob(f"{norm}-*.dist-info"))
            if len(found) == 1:
                return found[0]
    for dist in _DISTRIBUTIONS[package]:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return None


@functools.cache
def check(package: str) -> str:
    """The installed version of ``package`` ('rclpy' or 'mcap_ros2'), or UnsupportedVersion."""
    found = installed_version(package)
    if found not in WRITTEN_FOR[package]:
        raise UnsupportedVersion(
            f"rpr_arm uses private attributes of {package}, written for {package} "
            f"{' or '.join(WRITTEN_FOR[package])}; found {found or 'a version with no package metadata'}. "
            f"Install the pinned version (requirements.txt, constraints.txt), or port rpr_interfaces/shim.py "
            f"and add the version to WRITTEN_FOR")
    return found


def _missing(what: str, exc: BaseException) -> UnsupportedVersion:
    return UnsupportedVersion(f"rclpy {check('rclpy')} has no {what} ({exc}): port rpr_interfaces/shim.py")


# --- rclpy ---------------------------------------------------------------------------------------------

def parameter_overrides(node: Any) -> list[str]:
    """The names of the parameters given to ``node`` at start (params files, -p), declared or not."""
    check("rclpy")
    try:
        return list(node._parameter_overrides)
    except AttributeError as exc:
        raise _missing("Node._parameter_overrides", exc) from None


def drop_clock_subscription(node: Any) -> None:
    """Destroy the /clock subscription that rclpy's TimeSource made for use_sim_time: the node feeds
    its clock from an input of its own (:func:`clock_override`)."""
    check("rclpy")
    try:
        source = node._time_source
        sub = source._clock_sub
    except AttributeError as exc:
        raise _missing("TimeSource._clock_sub", exc) from None
    if sub is None:
        raise UnsupportedVersion("rclpy's TimeSource has no /clock subscription to replace: is use_sim_time set?")
    node.destroy_subscription(sub)
    source._clock_sub = None


def clock_override(node: Any) -> Callable[[int], None]:
    """``set(t_ns)``: the node's ROS clock reads t_ns from now on. What Clock.set_ros_time_override(Time)
    calls, without its type checks and the Time object (1.5 instead of 5.5 us)."""
    check("rclpy")
    from rclpy.clock_type import ClockType
    from rclpy.impl.implementation_singleton import rclpy_implementation

    try:
        override = node.get_clock().handle.set_ros_time_override
        point = rclpy_implementation.rcl_time_point_t
    except AttributeError as exc:
        raise _missing("Clock.handle.set_ros_time_override", exc) from None
    ros_time = ClockType.ROS_TIME
    return lambda t_ns: override(point(t_ns, ros_time))


def raw_publisher(publisher: Any) -> Callable[[bytes], None]:
    """``publisher.publish`` for serialised bytes, minus rclpy's per-call type dispatch and handle guard
    (about 2 us a message): for the hot topics of a single-threaded node that destroys no publisher
    while it spins. The handle's ``publish_raw`` is what ``Publisher.publish(bytes)`` calls."""
    check("rclpy")
    try:
        return publisher.handle.publish_raw
    except AttributeError as exc:
        raise _missing("Publisher.handle.publish_raw", exc) from None


# --- mcap_ros2 -----------------------------------------------------------------------------------------

def mcap_dynamic() -> tuple[Callable[..., Any], Callable[..., Any]]:
    """(generate_dynamic, serialize_dynamic) of mcap_ros2: decoders and encoders built from a .msg text."""
    check("mcap_ros2")
    try:
        from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
    except ImportError as exc:
        raise UnsupportedVersion(f"mcap_ros2 {check('mcap_ros2')} has no _dynamic module ({exc}): "
                                 "port rpr_interfaces/shim.py") from None
    return generate_dynamic, serialize_dynamic


def mcap_ros2_register_channel(writer: Any, topic: str, schema_id: int, metadata: dict[str, str]) -> None:
    """Register ``topic`` on an mcap_ros2 Writer with channel metadata (QoS, type hash): its
    write_message would register the channel without any on the topic's first message (bench only)."""
    check("mcap_ros2")
    try:
        writer._channel_ids[topic] = writer._writer.register_channel(topic, "cdr", schema_id, metadata)
    except AttributeError as exc:
        raise UnsupportedVersion(f"mcap_ros2 {check('mcap_ros2')}'s Writer differs ({exc}): "
                                 "port rpr_interfaces/shim.py") from None
