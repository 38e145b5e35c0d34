"""rpr_interfaces.bag and rpr_sim.tools.bag_recover: bag layout, independent readers, CDR bytes, recovery.

Independent references used here: rosbags (reader and CDR (de)serialiser), mcap (reader, CRCs),
mcap_ros2 (dynamic encoder/decoder) and rclpy (deserialize_message / serialize_message, DDS).
"""

from __future__ import annotations

import importlib
import io
import os
import random
import re
import shutil
import struct
import subprocess
import sys
import textwrap
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_interfaces.bag import BagWriter, read_arrays, read_bag
from rpr_interfaces.wire import header, message_definition
from rpr_sim.tools.bag_recover import main as recover_main
from rpr_sim.tools.bag_recover import recover

REPO = Path(__file__).resolve().parents[2]
SHARE = Path(sys.prefix) / "share"

HOT_TYPES = [
    "sensor_msgs/msg/JointState",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/TwistStamped",
    "geometry_msgs/msg/WrenchStamped",
    "trajectory_msgs/msg/JointTrajectory",
    "trajectory_msgs/msg/MultiDOFJointTrajectory",
    "rosgraph_msgs/msg/Clock",
    "std_msgs/msg/Float64MultiArray",
    "diagnostic_msgs/msg/DiagnosticArray",
    "std_msgs/msg/String",
]
PRIMITIVES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
}  # fmt: skip


@pytest.fixture(scope="module")
def typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


# --------------------------------------------------------------------------------------------------
# random messages in the plain-dict representation
# --------------------------------------------------------------------------------------------------

ALPHABET = "abcXYZ_09 /-éü→☃中🚀"


class Gen:
    def __init__(self, seed: int) -> None:
        self.r = random.Random(seed)

    def s(self) -> str:
        return "".join(self.r.choice(ALPHABET) for _ in range(self.r.choice([0, 0, 1, 2, 3, 4, 5, 7, 9])))

    def f(self) -> float:
        return self.r.choice([0.0, -0.0, 1.0, self.r.uniform(-1e3, 1e3), self.r.uniform(-1e-9, 1e-9)])

    def fs(self, max_n: int = 5) -> list[float]:
        return [self.f() for _ in range(self.r.choice([0, 0, 1, 2, 3, max_n]))]

    def n(self, max_n: int = 3) -> int:
        return self.r.choice([0, 1, max_n, *list(range(max_n + 1))])

    def time(self) -> dict[str, int]:
        return {"sec": self.r.randint(-(2**31), 2**31 - 1), "nanosec": self.r.randint(0, 999_999_999)}

    def header(self) -> dict[str, Any]:
        return {"stamp": self.time(), "frame_id": self.s()}

    def vec(self) -> dict[str, float]:
        return {"x": self.f(), "y": self.f(), "z": self.f()}

    def quat(self) -> dict[str, float]:
        return {"x": self.f(), "y": self.f(), "z": self.f(), "w": self.f()}

    def twist(self) -> dict[str, Any]:
        return {"linear": self.vec(), "angular": self.vec()}

    def message(self, type_name: str) -> dict[str, Any]:
        short = type_name.rsplit("/", 1)[-1]
        return getattr(self, f"m_{short}")()

    def m_JointState(self) -> dict[str, Any]:
        return {
            "header": self.header(),
            "name": [self.s() for _ in range(self.n(4))],
            "position": self.fs(),
            "velocity": self.fs(),
            "effort": self.fs(),
        }

    def m_PoseStamped(self) -> dict[str, Any]:
        return {"header": self.header(), "pose": {"position": self.vec(), "orientation": self.quat()}}

    def m_TwistStamped(self) -> dict[str, Any]:
        return {"header": self.header(), "twist": self.twist()}

    def m_WrenchStamped(self) -> dict[str, Any]:
        return {"header": self.header(), "wrench": {"force": self.vec(), "torque": self.vec()}}

    def point(self) -> dict[str, Any]:
        return {
            "positions": self.fs(),
            "velocities": self.fs(),
            "accelerations": self.fs(),
            "effort": self.fs(),
            "time_from_start": self.time(),
        }

    def m_JointTrajectory(self) -> dict[str, Any]:
        return {
            "header": self.header(),
            "joint_names": [self.s() for _ in range(self.n())],
            "points": [self.point() for _ in range(self.n(2))],
        }

    def mdof_point(self) -> dict[str, Any]:
        return {
            "transforms": [{"translation": self.vec(), "rotation": self.quat()} for _ in range(self.n(2))],
            "velocities": [self.twist() for _ in range(self.n(2))],
            "accelerations": [self.twist() for _ in range(self.n(2))],
            "time_from_start": self.time(),
        }

    def m_MultiDOFJointTrajectory(self) -> dict[str, Any]:
        return {
            "header": self.header(),
            "joint_names": [self.s() for _ in range(self.n())],
            "points": [self.mdof_point() for _ in range(self.n(2))],
        }

    def m_Clock(self) -> dict[str, Any]:
        return {"clock": self.time()}

    def m_Float64MultiArray(self) -> dict[str, Any]:
        dims = [
            {"label": self.s(), "size": self.r.randint(0, 2**32 - 1), "stride": self.r.randint(0, 9)}
            for _ in range(self.n())
        ]
        return {"layout": {"dim": dims, "data_offset": self.r.randint(0, 2**32 - 1)}, "data": self.fs(7)}

    def m_DiagnosticArray(self) -> dict[str, Any]:
        status = [
            {
                "level": self.r.randint(0, 3),
                "name": self.s(),
                "message": self.s(),
                "hardware_id": self.s(),
                "values": [{"key": self.s(), "value": self.s()} for _ in range(self.n())],
            }
            for _ in range(self.n())
        ]
        return {"header": self.header(), "status": status}

    def m_String(self) -> dict[str, Any]:
        return {"data": self.s()}


# --------------------------------------------------------------------------------------------------
# rclpy helpers (tests may import rclpy; the module under test must not)
# --------------------------------------------------------------------------------------------------


def rclpy_class(type_name: str) -> Any:
    parts = type_name.split("/")
    return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[-1])


def to_rclpy(type_name: str, value: dict[str, Any]) -> Any:
    cls = rclpy_class(type_name)
    msg = cls()
    kinds = cls.get_fields_and_field_types()
    for name, v in value.items():
        kind = kinds[name]
        seq = kind.startswith("sequence<")
        base = kind[len("sequence<") : -1] if seq else kind.split("[")[0]
        if "/" in base:
            pkg, typ = base.split("/")
            full = f"{pkg}/msg/{typ}"
            setattr(msg, name, [to_rclpy(full, e) for e in v] if seq else to_rclpy(full, v))
        elif base == "octet":
            setattr(msg, name, bytes([v]))
        else:
            setattr(msg, name, v)
    return msg


def padding_mask(monkeypatch: pytest.MonkeyPatch, type_name: str, msg: dict[str, Any]) -> set[int]:
    """Byte positions that are CDR alignment padding, found by encoding with mcap_ros2 once with
    zero padding and once with 0xFF padding."""
    import mcap_ros2._dynamic as dyn
    from mcap_ros2._cdr import CdrWriter

    class FFWriter(CdrWriter):
        __slots__ = ()

        def _align(self, size: int) -> None:
            pad = (-(self.offset - 4)) % size
            if pad:
                self.output.write(b"\xff" * pad)
                self.offset += pad

    encode = dyn.serialize_dynamic(type_name, message_definition(type_name))[type_name]
    zero = encode(msg)
    with monkeypatch.context() as m:
        m.setattr(dyn, "CdrWriter", FFWriter)
        ff = encode(msg)
    assert len(zero) == len(ff)
    return {i for i in range(len(zero)) if zero[i] != ff[i]}


# --------------------------------------------------------------------------------------------------
# message definitions and type hashes
# --------------------------------------------------------------------------------------------------

DEF_TYPES = [
    *HOT_TYPES,
    "tf2_msgs/msg/TFMessage",
    "nav_msgs/msg/Odometry",
    "visualization_msgs/msg/MarkerArray",
]


def split_definition(text: str) -> list[tuple[str | None, str]]:
    sep = "\n" + "=" * 80 + "\n"
    parts = text.split(sep)
    sections: list[tuple[str | None, str]] = [(None, parts[0])]
    for part in parts[1:]:
        first, _, body = part.partition("\n")
        assert first.startswith("MSG: "), first
        sections.append((first[5:], body))
    return sections


def referenced_types(body: str, package: str) -> set[str]:
    """Non-primitive field types of a .msg body (the regex rosbag2 uses), qualified by package."""
    refs = set()
    for m in re.finditer(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+", body):
        t = m.group(1)
        if t not in PRIMITIVES:
            refs.add(t if "/" in t else f"{package}/{t}")
    return refs


@pytest.mark.parametrize("type_name", DEF_TYPES)
def test_message_definition_is_complete(type_name: str, typestore: Any) -> None:
    text = message_definition(type_name)
    sections = split_definition(text)
    names = [n for n, _ in sections[1:]]
    assert len(names) == len(set(names)), f"a dependency appears twice: {names}"
    provided = set(names)
    for name, body in sections:
        package = (name or type_name).split("/")[0]
        missing = referenced_types(body, package) - provided
        assert not missing, f"{name or type_name} refers to {missing}, not in the schema"
    # the root section is the installed .msg file verbatim (tf2_msgs is built in)
    pkg, _, typ = type_name.split("/")
    msg_file = SHARE / pkg / "msg" / f"{typ}.msg"
    if msg_file.exists():
        assert sections[0][1] == msg_file.read_text(encoding="utf-8")
    # the same dependencies as rosbags' independent generator
    ref, _ = typestore.generate_msgdef(type_name, ros_version=2)
    assert provided == {line[5:] for line in ref.splitlines() if line.startswith("MSG: ")}
    # and mcap_ros2 can build a decoder from it
    from mcap_ros2._dynamic import generate_dynamic

    assert type_name in generate_dynamic(type_name, text)


def test_definition_lookup_and_registration(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(LookupError, match="register_definition"):
        message_definition("no_such_pkg/msg/Nothing")
    # a package found through AMENT_PREFIX_PATH
    d = tmp_path / "prefix" / "share" / "rpr_test_pkg" / "msg"
    d.mkdir(parents=True)
    (d / "Inner.msg").write_text("int32 a\nstring b\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "prefix"))
    W.register_definition(
        "rpr_test_pkg/msg/Outer", "std_msgs/Header header\nInner[] inner\nfloat64[3] v\nuint8 K=3\n"
    )
    text = message_definition("rpr_test_pkg/Outer")
    assert [n for n, _ in split_definition(text)[1:]] == [
        "rpr_test_pkg/Inner",
        "std_msgs/Header",
        "builtin_interfaces/Time",
    ]
    msg = {"header": header(3_000_000_001, "f"), "inner": [{"a": -5, "b": "ü"}], "v": np.array([1.0, 2, 3])}
    data = W.encode("rpr_test_pkg/msg/Outer", msg)
    back = W.decode("rpr_test_pkg/msg/Outer", data)
    assert back.header.stamp.sec == 3 and back.header.stamp.nanosec == 1
    assert back.inner[0].a == -5 and back.inner[0].b == "ü" and list(back.v) == [1.0, 2.0, 3.0]
    assert W.type_description_hash("rpr_test_pkg/msg/Outer") == ""


@pytest.mark.parametrize("type_name", [*HOT_TYPES, "nav_msgs/msg/Odometry"])
def test_type_description_hash(type_name: str, typestore: Any) -> None:
    h = W.type_description_hash(type_name)
    assert h.startswith("RIHS01_") and len(h) == 7 + 64
    assert h == typestore.hash_rihs01(type_name)  # computed independently by rosbags
    assert W.type_description_hash("tf2_msgs/msg/TFMessage") == ""  # not installed


# --------------------------------------------------------------------------------------------------
# CDR encoders
# --------------------------------------------------------------------------------------------------


def test_fast_types_use_hand_written_encoders() -> None:
    assert set(HOT_TYPES) == W.FAST_TYPES
    for t in HOT_TYPES:
        assert W.encoder(t) is W._FAST_ENCODERS[t]


@pytest.mark.parametrize("type_name", HOT_TYPES)
def test_fast_encoder_bytes(type_name: str, typestore: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    gen = Gen(hash(type_name) & 0xFFFF)
    cls = rclpy_class(type_name)
    for _ in range(60):
        msg = gen.message(type_name)
        ours = W.encode(type_name, msg)
        # 1. the same bytes as mcap_ros2's dynamic encoder and as rosbags' serialiser (both pad
        #    with zeros); rosbags also checks the size
        assert ours == W.encode(type_name, msg, fast=False), msg
        assert typestore.serialize_cdr(typestore.deserialize_cdr(ours, type_name), type_name) == ours
        # 2. rclpy reads back exactly the values
        expected = to_rclpy(type_name, msg)
        assert deserialize_message(ours, cls) == expected, msg
        # 3. identical to rclpy's own serialisation except alignment padding, which rclpy leaves
        #    uninitialised, and the unused tail of rclpy's size estimate
        theirs = serialize_message(expected)
        assert len(theirs) >= len(ours)
        pad = padding_mask(monkeypatch, type_name, msg)
        diff = [i for i in range(len(ours)) if ours[i] != theirs[i] and i not in pad]
        assert not diff, f"bytes differ from rclpy at {diff}: {msg}"
        assert all(ours[i] == 0 for i in pad)
        # 4. rclpy message objects are accepted as input and give the same bytes
        assert W.encode(type_name, expected) == ours


def test_alternative_value_forms() -> None:
    t_ns = 1_700_000_000_123_456_789
    js = {"header": header(t_ns, "base"), "name": ["a", "b"], "position": [1.0, 2.0]}
    ref = W.encode("sensor_msgs/msg/JointState", js)
    assert W.encode("sensor_msgs/msg/JointState", {**js, "header": {"stamp": t_ns, "frame_id": "base"}}) == ref
    assert W.encode("sensor_msgs/msg/JointState", {**js, "position": np.array([1.0, 2.0])}) == ref
    assert W.encode("sensor_msgs/msg/JointState", {**js, "name": ("a", "b"), "position": (1, 2)}) == ref
    assert W.encode("sensor_msgs/msg/JointState", {**js, "velocity": np.array([])}) == ref
    big = np.linspace(0, 1, 100)
    assert W.decode(
        "sensor_msgs/msg/JointState", W.encode("sensor_msgs/msg/JointState", {"position": big})
    ).position == list(big)
    pose = {
        "pose": {
            "position": {"x": 1.0, "y": 2.0, "z": 3.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        }
    }
    ref = W.encode("geometry_msgs/msg/PoseStamped", pose)
    assert W.encode("geometry_msgs/msg/PoseStamped", {"pose": {"position": [1, 2, 3]}}) == ref  # w = 1
    partial = {"pose": {"position": [1, 2, 3], "orientation": {"z": 0.0}}}
    assert W.encode("geometry_msgs/msg/PoseStamped", partial) == ref
    assert W.encode("geometry_msgs/msg/PoseStamped", partial, fast=False) == ref
    assert W.encode("geometry_msgs/msg/PoseStamped", {"pose": {"position": np.array([1.0, 2, 3])}}) == ref
    for t in HOT_TYPES:  # all defaults
        assert W.encode(t, {}) == W.encode(t, {}, fast=False)
    assert W.encode("rosgraph_msgs/msg/Clock", {"clock": 5_000_000_007}) == W.encode(
        "rosgraph_msgs/msg/Clock", {"clock": {"sec": 5, "nanosec": 7}}
    )
    level_bytes = {"status": [{"level": b"\x02", "name": "n"}]}
    assert W.encode("diagnostic_msgs/msg/DiagnosticArray", level_bytes) == W.encode(
        "diagnostic_msgs/msg/DiagnosticArray", {"status": [{"level": 2, "name": "n"}]}
    )
    with pytest.raises(TypeError):
        W.encode("std_msgs/msg/String", {"data": b"bytes are not str"})


def test_dynamic_fallback_matches_rclpy() -> None:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Imu

    cov = np.arange(36, dtype=float)
    odom = {
        "header": header(12_000_000_345, "odom"),
        "child_frame_id": "base_link",
        "pose": {"pose": {"position": [1, 2, 3], "orientation": [0, 0, 0.6, 0.8]}, "covariance": cov},
        "twist": {"twist": {"linear": {"x": 0.5}, "angular": {"z": -0.1}}, "covariance": list(cov)},
    }
    data = W.encode("nav_msgs/msg/Odometry", odom)
    back = deserialize_message(data, Odometry)
    assert back.header.stamp.sec == 12 and back.header.stamp.nanosec == 345
    assert back.child_frame_id == "base_link"
    assert back.pose.pose.orientation.z == 0.6 and back.pose.pose.orientation.w == 0.8
    assert back.twist.twist.angular.z == -0.1 and list(back.pose.covariance) == list(cov)
    imu = Imu()
    imu.header.frame_id = "imu"
    imu.linear_acceleration.z = 9.81
    imu.orientation_covariance[0] = -1.0
    assert deserialize_message(W.encode("sensor_msgs/msg/Imu", imu), Imu) == imu  # an rclpy object


def test_tf_message_roundtrip(typestore: Any) -> None:
    tf = {
        "transforms": [
            {
                "header": header(7, "world"),
                "child_frame_id": "tool0",
                "transform": {"translation": [0.1, 0.2, 0.3], "rotation": {"w": 1.0}},
            }
        ]
    }
    data = W.encode("tf2_msgs/msg/TFMessage", tf)
    m = typestore.deserialize_cdr(data, "tf2_msgs/msg/TFMessage")
    assert m.transforms[0].child_frame_id == "tool0"
    assert m.transforms[0].transform.translation.y == 0.2 and m.transforms[0].transform.rotation.w == 1.0
    assert typestore.serialize_cdr(m, "tf2_msgs/msg/TFMessage") == data


@pytest.mark.ros
def test_fast_encoder_matches_dds_wire_bytes(monkeypatch: pytest.MonkeyPatch) -> None:
    """What the recorder receives from a raw subscription equals what we write for the same values."""
    import rclpy
    from rclpy.node import Node

    gen = Gen(7)
    cases = {t: gen.message(t) for t in ["sensor_msgs/msg/JointState", "trajectory_msgs/msg/JointTrajectory"]}
    rclpy.init()
    try:
        node = Node("rpr_test_bag_wire")
        for i, (t, msg) in enumerate(cases.items()):
            got: list[bytes] = []
            topic = f"/rpr_test_bag_wire_{i}"
            node.create_subscription(rclpy_class(t), topic, got.append, 10, raw=True)
            pub = node.create_publisher(rclpy_class(t), topic, 10)
            deadline = time.monotonic() + 15
            while not got and time.monotonic() < deadline:
                pub.publish(to_rclpy(t, msg))
                rclpy.spin_once(node, timeout_sec=0.1)
            assert got, f"no message received on {topic}"
            ours, wire = W.encode(t, msg), got[0]
            assert len(wire) - len(ours) in (0, 1, 2, 3)  # DDS pads the payload to 4 bytes
            pad = padding_mask(monkeypatch, t, msg)
            assert [i for i in range(len(ours)) if ours[i] != wire[i] and i not in pad] == []
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_module_does_not_import_rclpy(tmp_path: Path) -> None:
    code = textwrap.dedent(
        f"""
        import sys
        from rpr_interfaces import bag
        from rpr_sim.tools import bag_recover
        gen_types = {[*HOT_TYPES, "tf2_msgs/msg/TFMessage", "nav_msgs/msg/Odometry"]!r}
        with bag.BagWriter({str(tmp_path / "b")!r}) as w:
            for t in gen_types:
                w.add_topic("/" + t.replace("/", "_"), t)
                w.write_message("/" + t.replace("/", "_"), {{}}, 1)
        assert sum(len(v) for v in bag.read_bag({str(tmp_path / "b")!r}).values()) == len(gen_types)
        bad = sorted(m for m in sys.modules if m == "rclpy" or m.startswith("rclpy."))
        assert not bad, bad
        print("ok")
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


# --------------------------------------------------------------------------------------------------
# writing and reading bags
# --------------------------------------------------------------------------------------------------


def write_sample_bag(path: Path, compression: str | None, chunk_size: int) -> dict[str, list[tuple[int, Any]]]:
    """Several topics, through write() (raw CDR as a recorder gets it) and write_message().
    Returns topic -> [(log_time_ns, dict message)]."""
    from rclpy.serialization import serialize_message

    gen = Gen(42)
    written: dict[str, list[tuple[int, Any]]] = {}
    t0 = 1_700_000_000_000_000_000
    with BagWriter(path, compression=compression, chunk_size=chunk_size, custom_data={"run": "test"}) as w:
        w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        w.add_topic("/pose", "geometry_msgs/msg/PoseStamped")
        w.add_topic("/cmd", "trajectory_msgs/msg/JointTrajectory")
        w.add_topic("/tf", "tf2_msgs/msg/TFMessage")
        w.add_topic("/tf_static", "tf2_msgs/msg/TFMessage", T.qos_profile_yaml(durability="transient_local"))
        w.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        w.add_topic("/never", "std_msgs/msg/String")
        assert w.add_topic("/clock", "rosgraph_msgs/msg/Clock") == 2  # idempotent
        for i in range(300):
            t = t0 + i * 1_000_000
            js = {
                "header": header(t, "base_link"),
                "name": ["j1", "j2", "j3"],
                "position": [0.1 * i, 0.2, -0.3],
                "velocity": np.array([1.0, 2.0, 3.0 + i]),
                "effort": [],
            }
            w.write_message("/joint_states", js, t)
            written.setdefault("/joint_states", []).append((t, js))
            w.write_message("/clock", {"clock": t}, t)
            written.setdefault("/clock", []).append((t, {"clock": W.stamp(t)}))
            if i % 3 == 0:  # raw bytes from rclpy, with its uninitialised padding
                ps = gen.m_PoseStamped()
                w.write("/pose", serialize_message(to_rclpy("geometry_msgs/msg/PoseStamped", ps)), t, t - 5)
                written.setdefault("/pose", []).append((t, ps))
            if i % 5 == 0:  # raw bytes as they come off the wire
                cmd = gen.m_JointTrajectory()
                w.write("/cmd", W.encode("trajectory_msgs/msg/JointTrajectory", cmd), t)
                written.setdefault("/cmd", []).append((t, cmd))
            if i % 10 == 0:
                tf_ = {"translation": [i, 0, 0], "rotation": [0, 0, 0, 1]}
                tf = {"transforms": [{"header": header(t, "world"), "child_frame_id": "ee", "transform": tf_}]}
                w.write_message("/tf", tf, t)
                written.setdefault("/tf", []).append((t, tf))
            if i % 50 == 0:
                d = gen.m_DiagnosticArray()
                w.write_message("/diagnostics", d, t)
                written.setdefault("/diagnostics", []).append((t, d))
        w.write_message("/tf_static", {"transforms": []}, t0)
        written["/tf_static"] = [(t0, {"transforms": []})]
        written["/never"] = []
        assert w.message_counts == {k: len(v) for k, v in written.items()}
    return written


def check_mcap_structure(path: Path) -> None:
    """Check the MCAP indexes and CRCs against the spec, parsing the file with struct only."""
    import lz4.frame
    import zstandard

    data = path.read_bytes()
    magic = b"\x89MCAP0\r\n"
    assert data[:8] == magic and data[-8:] == magic
    foot = len(data) - 8 - 29
    op, length, summary_start, summary_offset_start, summary_crc = struct.unpack_from("<BQQQI", data, foot)
    assert (op, length) == (0x02, 20)
    assert summary_crc == zlib.crc32(data[summary_start : foot + 25])

    def records(start: int, end: int) -> list[tuple[int, int, int]]:  # (offset, opcode, length)
        out, pos = [], start
        while pos < end:
            o, n = struct.unpack_from("<BQ", data, pos)
            out.append((pos, o, n))
            pos += 9 + n
        assert pos == end
        return out

    summary = records(summary_start, foot)
    offsets = [r for r in summary if r[1] == 0x0E]
    assert offsets and offsets[0][0] == summary_offset_start
    for pos, _, _ in offsets:
        group_op, group_start, group_length = struct.unpack_from("<BQQ", data, pos + 9)
        group = records(group_start, group_start + group_length)
        assert group and {o for _, o, _ in group} == {group_op}
    chunk_indexes = [r for r in summary if r[1] == 0x08]
    data_records = {pos: (o, n) for pos, o, n in records(8, summary_start)}
    n_messages = 0
    for pos, _, _ in chunk_indexes:
        start, end, chunk_off, chunk_len, map_len = struct.unpack_from("<QQQQI", data, pos + 9)
        entries = [struct.unpack_from("<HQ", data, pos + 9 + 36 + 10 * i) for i in range(map_len // 10)]
        p = pos + 9 + 36 + map_len
        index_len, clen = struct.unpack_from("<QI", data, p)
        compression = data[p + 12 : p + 12 + clen].decode()
        compressed_size, uncompressed_size = struct.unpack_from("<QQ", data, p + 12 + clen)
        assert data_records[chunk_off] == (0x06, chunk_len - 9)
        cstart, cend, usize, ucrc, cl = struct.unpack_from("<QQQII", data, chunk_off + 9)
        assert (cstart, cend, usize) == (start, end, uncompressed_size)
        q = chunk_off + 9 + 32 + cl
        (csize,) = struct.unpack_from("<Q", data, q)
        assert csize == compressed_size and data[chunk_off + 9 + 32 : q].decode() == compression
        body = data[q + 8 : q + 8 + csize]
        raw = {"": lambda b: b, "zstd": zstandard.decompress, "lz4": lz4.frame.decompress}[compression](body)
        assert len(raw) == usize and zlib.crc32(raw) == ucrc
        inner = {}
        ipos = 0
        while ipos < len(raw):
            o, n = struct.unpack_from("<BQ", raw, ipos)
            if o == 0x05:
                inner[ipos] = struct.unpack_from("<HIQ", raw, ipos + 9)  # channel, sequence, log time
            ipos += 9 + n
        seen = 0
        assert sum(data_records[off][1] + 9 for _, off in entries) == index_len
        for cid, off in entries:
            assert data_records[off][0] == 0x07
            icid, ilen = struct.unpack_from("<HI", data, off + 9)
            assert icid == cid
            for k in range(ilen // 16):
                t, moff = struct.unpack_from("<QQ", data, off + 15 + 16 * k)
                assert inner[moff][0] == cid and inner[moff][2] == t and start <= t <= end
                seen += 1
        assert seen == len(inner)
        n_messages += seen
    stats = [r for r in summary if r[1] == 0x0B]
    assert len(stats) == 1 and struct.unpack_from("<Q", data, stats[0][0] + 9)[0] == n_messages


@pytest.mark.parametrize(("compression", "chunk_size"), [(None, 1 << 20), ("zstd", 4096), ("lz4", 1500)])
def test_bag_layout_and_readers(tmp_path: Path, typestore: Any, compression: str | None, chunk_size: int) -> None:
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader
    from rosbags.rosbag2 import Reader

    path = tmp_path / "run1"
    written = write_sample_bag(path, compression, chunk_size)
    counts = {k: len(v) for k, v in written.items()}
    total = sum(counts.values())
    all_times = [t for v in written.values() for t, _ in v]
    assert sorted(p.name for p in path.iterdir()) == ["metadata.yaml", "run1_0.mcap"]

    # metadata.yaml
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == ["run1_0.mcap"]
    assert info["message_count"] == total
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(all_times)
    assert info["duration"]["nanoseconds"] == max(all_times) - min(all_times)
    assert info["files"] == [
        {
            "path": "run1_0.mcap",
            "starting_time": {"nanoseconds_since_epoch": min(all_times)},
            "duration": {"nanoseconds": max(all_times) - min(all_times)},
            "message_count": total,
        }
    ]
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["custom_data"] == {"run": "test"}
    topics = {x["topic_metadata"]["name"]: x for x in info["topics_with_message_count"]}
    assert {k: v["message_count"] for k, v in topics.items()} == counts
    for x in topics.values():
        md = x["topic_metadata"]
        assert md["serialization_format"] == "cdr"
        assert md["type_description_hash"] == W.type_description_hash(md["type"])
        assert isinstance(md["offered_qos_profiles"], list) and len(md["offered_qos_profiles"]) == 1
    assert topics["/joint_states"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    assert topics["/tf_static"]["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert topics["/clock"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "reliable"

    # MCAP: profile, schemas, channels, CRCs, statistics
    mcap_file = path / "run1_0.mcap"
    with open(mcap_file, "rb") as f:
        for _ in StreamReader(f, validate_crcs=True).records:  # raises on a bad chunk or summary CRC
            pass
    with open(mcap_file, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None
        assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
        for s in summary.schemas.values():
            assert s.data.decode() == message_definition(s.name)
        chans = {c.topic: c for c in summary.channels.values()}
        assert set(chans) == set(counts)
        assert all(c.message_encoding == "cdr" for c in chans.values())
        assert {summary.schemas[c.schema_id].name for c in chans.values()} == {
            x["topic_metadata"]["type"] for x in topics.values()
        }
        assert yaml.safe_load(chans["/tf_static"].metadata["offered_qos_profiles"])[0]["durability"] == (
            "transient_local"
        )
        assert summary.statistics.message_count == total
        assert {chans[k].id: v for k, v in counts.items() if v} == {
            k: v for k, v in summary.statistics.channel_message_counts.items() if v
        }
        if chunk_size < 10000:
            assert len(summary.chunk_indexes) > 5
        assert {ci.compression for ci in summary.chunk_indexes} == {compression or ""}
        meta = {m.name: m for m in reader.iter_metadata()}
        assert yaml.safe_load(meta["rosbag2"].metadata["serialized_metadata"])["message_count"] == total

    check_mcap_structure(mcap_file)

    # rosbags (independent reader and deserialiser)
    with Reader(path) as r:
        assert {c.topic: c.msgcount for c in r.connections} == counts
        assert {c.topic: c.msgtype for c in r.connections} == {
            k: v["topic_metadata"]["type"] for k, v in topics.items()
        }
        got: dict[str, list[tuple[int, Any]]] = {}
        for conn, t, raw in r.messages():
            got.setdefault(conn.topic, []).append((t, typestore.deserialize_cdr(raw, conn.msgtype)))
    assert {k: len(v) for k, v in got.items()} == {k: v for k, v in counts.items() if v}
    for (t, m), (tw, mw) in zip(got["/joint_states"], written["/joint_states"], strict=True):
        assert t == tw and m.header.stamp.sec == tw // 10**9 and m.header.stamp.nanosec == tw % 10**9
        assert list(m.name) == mw["name"] and list(m.position) == mw["position"]
        assert list(m.velocity) == list(mw["velocity"]) and len(m.effort) == 0
    for (t, m), (tw, mw) in zip(got["/pose"], written["/pose"], strict=True):
        assert t == tw and m.header.frame_id == mw["header"]["frame_id"]
        assert m.pose.orientation.w == mw["pose"]["orientation"]["w"]
    for (_, m), (_, mw) in zip(got["/cmd"], written["/cmd"], strict=True):
        assert list(m.joint_names) == mw["joint_names"] and len(m.points) == len(mw["points"])
    assert [m.transforms[0].transform.translation.x for _, m in got["/tf"]] == [
        float(m["transforms"][0]["transform"]["translation"][0]) for _, m in written["/tf"]
    ]

    # mcap_ros2 through read_bag
    msgs = read_bag(path)
    assert {k: len(v) for k, v in msgs.items()} == counts
    assert [t for t, _ in msgs["/clock"]] == [t for t, _ in written["/clock"]]
    assert [m.clock.nanosec for _, m in msgs["/clock"]] == [t % 10**9 for t, _ in written["/clock"]]
    diag = msgs["/diagnostics"][1][1].status
    assert [s.name for s in diag] == [s["name"] for s in written["/diagnostics"][1][1]["status"]]
    assert set(read_bag(path, ["/pose", "/never"])) == {"/pose", "/never"}


def test_read_arrays(tmp_path: Path) -> None:
    written = write_sample_bag(tmp_path / "b", None, 1 << 16)
    a = read_arrays(tmp_path / "b", "/joint_states")
    n = len(written["/joint_states"])
    assert a["position"].shape == (n, 3) and a["velocity"].shape == (n, 3) and a["effort"].shape == (n, 0)
    assert np.array_equal(a["position"][:, 0], [m["position"][0] for _, m in written["/joint_states"]])
    assert np.array_equal(a["log_time_ns"], [t for t, _ in written["/joint_states"]])
    assert np.array_equal(a["header.stamp"], a["log_time_ns"])
    assert list(a["name"][0]) == ["j1", "j2", "j3"]
    cmd = read_arrays(tmp_path / "b", "/cmd")
    assert cmd["log_time_ns"].shape == (len(written["/cmd"]),)
    assert any(k.startswith("points[0].") for k in cmd)
    pose = read_arrays(tmp_path / "b", "/pose")
    assert np.array_equal(pose["pose.orientation.w"], [m["pose"]["orientation"]["w"] for _, m in written["/pose"]])


def test_writer_refuses_to_overwrite(tmp_path: Path) -> None:
    d = tmp_path / "bag"
    d.mkdir()
    (d / "keep.txt").write_text("precious")
    with pytest.raises(FileExistsError, match="not empty"):
        BagWriter(d)
    assert os.listdir(d) == ["keep.txt"] and (d / "keep.txt").read_text() == "precious"
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(FileExistsError):
        BagWriter(f)
    empty = tmp_path / "empty"
    empty.mkdir()
    with BagWriter(empty):  # an existing empty directory is fine
        pass
    assert (empty / "metadata.yaml").exists() and (empty / "empty_0.mcap").exists()
    with pytest.raises(FileExistsError):
        BagWriter(empty)  # ... once


def test_writer_lifecycle_and_errors(tmp_path: Path) -> None:
    w = BagWriter(tmp_path / "b")
    cid = w.add_topic("/a", "std_msgs/msg/String")
    assert w.add_topic("/a", "std_msgs/String") == cid
    with pytest.raises(ValueError, match="already added"):
        w.add_topic("/a", "sensor_msgs/msg/JointState")
    with pytest.raises(KeyError, match="add_topic"):
        w.write("/unknown", b"\x00\x01\x00\x00", 1)
    with pytest.raises(LookupError):
        w.add_topic("/b", "nope_msgs/msg/Nope")
    with pytest.raises(ValueError, match="QoS"):
        w.add_topic("/c", "std_msgs/msg/String", "- [unbalanced")
    with pytest.raises(ValueError, match="compression"):
        BagWriter(tmp_path / "c", compression="gzip")
    w.write_message("/a", {"data": "x"}, 10)
    w.flush()
    assert not (tmp_path / "b" / "metadata.yaml").exists()
    w.close()
    w.close()  # idempotent
    assert w.closed
    with pytest.raises(ValueError, match="closed"):
        w.write_message("/a", {"data": "y"}, 11)
    info = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 1
    with pytest.raises(RuntimeError), BagWriter(tmp_path / "ctx") as w2:  # closed on an exception too
        w2.add_topic("/a", "std_msgs/msg/String")
        w2.write_message("/a", {"data": "kept"}, 5)
        raise RuntimeError("boom")
    assert [m.data for _, m in read_bag(tmp_path / "ctx")["/a"]] == ["kept"]
    with BagWriter(tmp_path / "nothing"):
        pass
    assert read_bag(tmp_path / "nothing") == {}


# --------------------------------------------------------------------------------------------------
# recovery
# --------------------------------------------------------------------------------------------------


def raw_messages(path: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log_time, data) in file order, read with mcap's own reader."""
    from mcap.reader import make_reader

    mcap = next(path.glob("*.mcap"))
    with open(mcap, "rb") as f:
        reader = make_reader(f)
        return [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages(log_time_order=False)]


def messages_of_chunks(mcap_file: Path, chunk_indexes: list[Any]) -> list[tuple[str, int, bytes]]:
    """The messages of the given chunks, read from the complete file by seeking to each chunk."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Chunk, Message
    from mcap.stream_reader import breakup_chunk

    channels: dict[int, str] = {}
    out = []
    with open(mcap_file, "rb") as f:
        data = f.read()
    for r in _top_level_channels(data):
        channels[r.id] = r.topic
    for ci in chunk_indexes:
        stream = ReadDataStream(io.BytesIO(data[ci.chunk_start_offset + 9 : ci.chunk_start_offset + ci.chunk_length]))
        for rec in breakup_chunk(Chunk.read(stream), validate_crc=True):
            if isinstance(rec, Channel):
                channels[rec.id] = rec.topic
            elif isinstance(rec, Message):
                out.append((channels[rec.channel_id], rec.log_time, rec.data))
    return out


def _top_level_channels(data: bytes) -> list[Any]:
    from mcap.records import Channel
    from mcap.stream_reader import StreamReader

    return [r for r in StreamReader(io.BytesIO(data), emit_chunks=True).records if isinstance(r, Channel)]


def make_killed_copy(tmp_path: Path, compression: str | None) -> tuple[Path, Path, list[Any]]:
    """Write a bag with small chunks, flush, copy the unclosed .mcap (what a SIGKILL leaves), then
    close the original. Returns (original, killed copy, chunk indexes of the original)."""
    from mcap.reader import make_reader

    orig = tmp_path / "orig"
    w = BagWriter(orig, chunk_size=1200, compression=compression)
    w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    w.add_topic("/status", "std_msgs/msg/String", T.qos_profile_yaml(reliability="best_effort"))
    for i in range(400):
        w.write_message("/joint_states", {"header": header(i, ""), "name": ["a", "b"], "position": [i, -i]}, i)
        if i % 7 == 0:
            w.write_message("/status", {"data": f"status {i} ✓"}, i)
    w.flush()
    killed = tmp_path / "killed"
    killed.mkdir()
    shutil.copy(orig / "orig_0.mcap", killed / "killed_0.mcap")
    w.close()
    with open(orig / "orig_0.mcap", "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) > 10
    return orig, killed, chunks


@pytest.mark.parametrize("compression", [None, "zstd"])
@pytest.mark.parametrize("cut", ["mid_chunk", "record_header", "zero_tail", "flushed"])
def test_recover_truncated_bag(tmp_path: Path, typestore: Any, compression: str | None, cut: str) -> None:
    from rosbags.rosbag2 import Reader

    orig, killed, chunks = make_killed_copy(tmp_path, compression)
    f = killed / "killed_0.mcap"
    k = len(chunks) // 2
    if cut == "mid_chunk":
        size, complete = chunks[k].chunk_start_offset + chunks[k].chunk_length // 2, chunks[:k]
    elif cut == "record_header":  # 5 bytes into the record after chunk k's message indexes
        size = chunks[k].chunk_start_offset + chunks[k].chunk_length + chunks[k].message_index_length + 5
        complete = chunks[: k + 1]
    elif cut == "zero_tail":  # a file system that kept the size but not the data
        size, complete = chunks[k].chunk_start_offset + 100, chunks[:k]
    else:  # nothing lost: everything was flushed before the kill
        size, complete = f.stat().st_size, chunks
    os.truncate(f, size)
    if cut == "zero_tail":
        with open(f, "ab") as fh:
            fh.write(b"\0" * 8192)
    expected = messages_of_chunks(orig / "orig_0.mcap", complete)
    assert 0 < len(expected) <= len(raw_messages(orig))
    if cut == "flushed":
        assert expected == raw_messages(orig)

    out = tmp_path / "recovered"
    report = recover(killed, out)
    assert not report.files[0].complete and report.files[0].stopped_at is not None
    exp_counts = {"/joint_states": 0, "/status": 0}
    for topic, _, _ in expected:
        exp_counts[topic] += 1
    assert report.counts == exp_counts
    assert raw_messages(out) == expected  # the same bytes, times and order
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert {x["topic_metadata"]["name"]: x["message_count"] for x in info["topics_with_message_count"]} == exp_counts
    qos = {
        x["topic_metadata"]["name"]: x["topic_metadata"]["offered_qos_profiles"]
        for x in info["topics_with_message_count"]
    }
    assert qos["/status"][0]["reliability"] == "best_effort"  # taken from the input file
    with Reader(out) as r:
        assert {c.topic: c.msgcount for c in r.connections} == exp_counts
        n = 0
        for conn, t, raw in r.messages():
            m = typestore.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "/joint_states":
                assert list(m.position) == [t, -t]
            n += 1
        assert n == len(expected)


def test_recover_after_sigkill(tmp_path: Path) -> None:
    """A real SIGKILL: every message of a completed chunk comes back (flush() completes the open
    chunk; chunks that fill up are written at once), only the chunk being built is lost."""
    if not hasattr(__import__("signal"), "SIGKILL"):
        pytest.skip("no SIGKILL")
    script = textwrap.dedent(
        """
        import os, signal, sys
        from rpr_interfaces.bag import BagWriter
        w = BagWriter(sys.argv[1], chunk_size=2048)
        w.add_topic("/a", "std_msgs/msg/String")
        w.add_topic("/b", "sensor_msgs/msg/JointState")
        for i in range(500):
            w.write_message("/a", {"data": f"message {i}"}, i)
            if i % 2:
                w.write_message("/b", {"position": [float(i)]}, i)
        w.flush()
        for i in range(500, 800):          # no flush: complete chunks only
            w.write_message("/a", {"data": f"message {i}"}, i)
        print(w._writer._cn, flush=True)   # messages in the chunk being built
        os.kill(os.getpid(), signal.SIGKILL)
        """
    )
    run = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path / "bag")], cwd=REPO, timeout=120, capture_output=True, text=True
    )
    assert run.returncode == -9, run.stderr
    open_chunk = int(run.stdout)
    assert 0 < open_chunk < 300
    assert not (tmp_path / "bag" / "metadata.yaml").exists()
    report = recover(tmp_path / "bag")
    assert report.out_dir == tmp_path / "bag_recovered"
    n_a = 800 - open_chunk
    assert report.counts == {"/a": n_a, "/b": 250}
    msgs = read_bag(tmp_path / "bag_recovered")
    assert [m.data for _, m in msgs["/a"]] == [f"message {i}" for i in range(n_a)]
    assert [m.position[0] for _, m in msgs["/b"]] == [float(i) for i in range(1, 500, 2)]


def test_recover_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _, killed, _ = make_killed_copy(tmp_path, None)
    os.truncate(killed / "killed_0.mcap", (killed / "killed_0.mcap").stat().st_size - 300)
    out = tmp_path / "new"
    assert recover_main([str(killed), "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert re.search(r"/joint_states\s+\d+ messages", stdout) and re.search(r"/status\s+\d+ messages", stdout)
    assert "truncated" in stdout
    assert (out / "metadata.yaml").exists()
    # errors: one line on stderr, exit code 2
    for argv in (
        [str(killed), "--out", str(out)],
        [str(tmp_path / "missing")],
        [str(tmp_path / "new" / "metadata.yaml")],
        [],
    ):
        code = None
        try:
            code = recover_main(argv)
        except SystemExit as exc:
            code = exc.code
        err = capsys.readouterr().err
        assert code == 2, argv
        assert err.count("\n") == 1 and err.startswith("rpr-bag-recover: error:") and "Traceback" not in err
    with pytest.raises(SystemExit) as exc:
        recover_main(["--help"])
    assert exc.value.code == 0 and "--out" in capsys.readouterr().out
    run = subprocess.run(
        [sys.executable, "-m", "rpr_sim.tools.bag_recover", str(tmp_path / "missing")],
        cwd=REPO, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert run.returncode == 2 and run.stderr.count("\n") == 1 and "Traceback" not in run.stderr


def test_recover_complete_bag(tmp_path: Path) -> None:
    """A cleanly closed bag is recovered completely (stops at DataEnd)."""
    orig = tmp_path / "ok"
    written = write_sample_bag(orig, "lz4", 3000)
    report = recover(orig, tmp_path / "copy", compression="zstd")
    assert report.files[0].complete
    assert report.counts == {k: len(v) for k, v in written.items()}
    assert raw_messages(tmp_path / "copy") == raw_messages(orig)


@pytest.mark.parametrize("chunk_size", [200, 1 << 20])
def test_write_step_gives_the_same_bag_as_one_write_per_message(tmp_path: Path, chunk_size: int) -> None:
    """write_step (one lock, one pass per simulation step) writes the records write() would."""
    def fill(d: Path, batched: bool) -> None:
        with BagWriter(d, chunk_size=chunk_size) as w:
            w.add_topic("/a", "std_msgs/msg/String")
            w.add_topic("/b", "rosgraph_msgs/msg/Clock")
            for k in range(50):
                t = k * 1_000_000
                items = [("/a", W.encode("std_msgs/msg/String", {"data": f"m{k}"})),
                         ("/b", W.encode("rosgraph_msgs/msg/Clock", {"clock": {"sec": 0, "nanosec": t}}))]
                if batched:
                    w.write_step(t, items)
                else:
                    for topic, data in items:
                        w.write(topic, data, t)

    fill(tmp_path / "one", False)
    fill(tmp_path / "step", True)
    from mcap.reader import make_reader

    def records(d: Path) -> list[tuple]:
        with open(d / f"{d.name}_0.mcap", "rb") as f:
            return [(c.topic, m.sequence, m.log_time, m.publish_time, m.data)
                    for _, c, m in make_reader(f).iter_messages(log_time_order=False)]

    assert records(tmp_path / "one") == records(tmp_path / "step")
    assert len(records(tmp_path / "step")) == 100
    assert read_bag(tmp_path / "step")["/a"][-1][1].data == "m49"


def test_write_step_with_an_unknown_topic_writes_nothing(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "b") as w:
        w.add_topic("/a", "std_msgs/msg/String")
        good = W.encode("std_msgs/msg/String", {"data": "x"})
        with pytest.raises(KeyError, match="/nope"):
            w.write_step(0, [("/a", good), ("/nope", good)])
        w.write_step(1, [("/a", good)])
    assert len(read_bag(tmp_path / "b")["/a"]) == 1


@pytest.mark.parametrize("chunk_size", [1, 700, 4096, 1 << 20])
def test_write_steps_gives_the_file_write_step_gives(tmp_path: Path, chunk_size: int) -> None:
    """write_steps (B steps of fixed-size messages as numpy rows, extras inserted at their place) writes
    the very file write_step gives step by step: records, sequence numbers, chunks and indexes."""
    import numpy as np

    steps = 60
    t = np.arange(steps, dtype=np.int64) * 1_000_000 + 7
    clock = np.array([list(W.encode("rosgraph_msgs/msg/Clock", {"clock": {"sec": 0, "nanosec": int(x)}}))
                      for x in t], dtype=np.uint8)
    text = np.array([list(W.encode("std_msgs/msg/String", {"data": f"m{k:03d}"})) for k in range(steps)],
                    dtype=np.uint8)
    def s(text: str) -> bytes:
        return W.encode("std_msgs/msg/String", {"data": text})

    extras = {0: [(0, "/x", s("first"))], 5: [(1, "/x", s("five")), (2, "/y", s("end"))],
              59: [(2, "/y", s("last")), (2, "/x", s("also last"))], 17: [(1, "/y", s("mid" * 100))]}

    def fill(d: Path, block: int) -> None:
        with BagWriter(d, chunk_size=chunk_size) as w:
            for topic in ("/b", "/a", "/x", "/y"):
                w.add_topic(topic, "std_msgs/msg/String")
            for a in range(0, steps, block):
                rows = range(a, min(a + block, steps))
                if block == 1:
                    (k,) = rows
                    items = [("/b", clock[k].tobytes()), ("/a", text[k].tobytes())]
                    for i, (position, topic, data) in enumerate(sorted(extras.get(k, []), key=lambda e: e[0])):
                        items.insert(position + i, (topic, data))  # before item `position` of the step
                    w.write_step(int(t[k]), items)
                else:
                    w.write_steps(t[rows.start:rows.stop], [("/b", clock[rows.start:rows.stop]),
                                                            ("/a", text[rows.start:rows.stop])],
                                  {k - a: v for k, v in extras.items() if k in rows})

    for block in (1, 7, steps):
        fill(tmp_path / str(block) / "bag", block)
    files = {b: (tmp_path / str(b) / "bag" / "bag_0.mcap").read_bytes() for b in (1, 7, steps)}
    assert files[7] == files[1] and files[steps] == files[1]
    meta = {b: (tmp_path / str(b) / "bag" / "metadata.yaml").read_text() for b in (1, steps)}
    assert meta[steps] == meta[1]
    assert yaml.safe_load(meta[1])["rosbag2_bagfile_information"]["message_count"] == 2 * steps + 6
    bag = read_bag(tmp_path / str(steps) / "bag")
    assert [m.data for _, m in bag["/a"]] == [f"m{k:03d}" for k in range(steps)]
    assert [m.data for _, m in bag["/x"]] == ["first", "five", "also last"]


@pytest.mark.parametrize(("items", "extras", "error", "match"), [
    ([("/nope", 1)], None, KeyError, "/nope"),
    ([("/a", 1), ("/a", 1)], None, ValueError, "twice"),
    ([("/a", 2)], None, ValueError, r"\(3, size\) uint8"),
    ([("/a", 1)], {3: [(0, "/b", b"x")]}, ValueError, "step 3 of a block of 3"),
    ([("/a", 1)], {0: [(2, "/b", b"x")]}, ValueError, "position 2"),
    ([("/a", 1)], {0: [(0, "/a", b"x")]}, ValueError, "a topic of every step"),
    ([("/a", 1)], {0: [(0, "/nope", b"x")]}, KeyError, "/nope"),
])
def test_write_steps_refuses_a_bad_block_and_writes_nothing(tmp_path: Path, items, extras, error, match) -> None:
    import numpy as np

    good = np.frombuffer(W.encode("std_msgs/msg/String", {"data": "x"}), dtype=np.uint8)
    t = np.arange(3, dtype=np.int64)
    with BagWriter(tmp_path / "b") as w:
        w.add_topic("/a", "std_msgs/msg/String")
        w.add_topic("/b", "std_msgs/msg/String")
        blocks = [(topic, np.tile(good, (3 if n == 1 else 2, 1))) for topic, n in items]
        with pytest.raises(error, match=match):
            w.write_steps(t, blocks, extras)
        w.write_steps(t[:1], [("/a", np.tile(good, (1, 1)))])
    bag = read_bag(tmp_path / "b")
    assert len(bag["/a"]) == 1 and not bag.get("/b")


def test_offered_qos_yaml_of_the_graph_specs_is_the_profile_rosbag2_writes():
    from rpr_interfaces import topics as T

    infinite = {"sec": 9223372036, "nsec": 854775807}
    rest = {"deadline": infinite, "lifespan": infinite, "liveliness": "automatic",
            "liveliness_lease_duration": infinite, "avoid_ros_namespace_conventions": False}
    assert yaml.safe_load(T.offered_qos_yaml(T.DATA_QOS)) == [
        {"history": "keep_last", "depth": 50000, "reliability": "reliable", "durability": "volatile", **rest}]
    assert yaml.safe_load(T.offered_qos_yaml(T.LATCHED_QOS)) == [
        {"history": "keep_last", "depth": 100, "reliability": "reliable", "durability": "transient_local", **rest}]
    best_effort = yaml.safe_load(T.offered_qos_yaml(T.QosSpec(reliable=False, depth=1)))[0]
    assert (best_effort["reliability"], best_effort["depth"]) == ("best_effort", 1)
