"""What users open in their tools: the markers (rpr_interfaces.markers), the robot description and TF in
the bags of a node-graph run (read back with rosbags' jazzy typestore, an independent reader that knows
tf2_msgs and visualization_msgs), and the Foxglove and PlotJuggler layouts, whose every series must
resolve on the bags of the default scenarios."""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from rosbags.typesys import Stores, get_typestore

from rpr_controllers.nodes import markers as CM
from rpr_interfaces import markers as MK
from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_interfaces.bag import read_bag
from rpr_interfaces.wire import JointStateReader, joint_positions
from rpr_sim.model import load_robot
from rpr_sim.model.config import config_dir
from rpr_sim.model.urdf import urdf_from_robot
from rpr_sim.nodes.tf import TF_TYPE
from rpr_sim.world.contact import PlaneContact

TS = get_typestore(Stores.ROS2_JAZZY)
LAYOUTS = config_dir() / "layouts"
TOL = 1e-12


# --- helpers ---------------------------------------------------------------------------------------

def quat_matrix(q) -> np.ndarray:
    x, y, z, w = (q.x, q.y, q.z, q.w) if hasattr(q, "w") else q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def vec(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


def scenario_copy(directory: Path, name: str, duration: float, **changes) -> Path:
    """A copy of config/scenarios/<name>.yaml with another duration (and top-level keys)."""
    data = yaml.safe_load((config_dir() / "scenarios" / f"{name}.yaml").read_text())
    data["duration"] = duration
    data["metrics"] = {k: v for k, v in data.get("metrics", {}).items() if k not in ("experiment", "options")}
    data.update(changes)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"viz_{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def admittance_copy(directory: Path, duration: float) -> Path:
    """compliance.yaml (a spring plane above the end effector, T_d inside it) under admittance control:
    every marker at once (plane, T_d, x_t, the force arrow)."""
    return scenario_copy(directory, "compliance", duration, controller={"scheme": "admittance", "params": {}})


def read_rosbags(bag: Path) -> tuple[dict[str, list], dict[str, object]]:
    """topic -> [(log time, deserialised message)] with rosbags' own jazzy types, and the connections."""
    from rosbags.rosbag2 import Reader

    out: dict[str, list] = {}
    with Reader(bag) as reader:
        conns = {c.topic: c for c in reader.connections}
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, TS.deserialize_cdr(raw, conn.msgtype)))
    return out, conns


def raw_messages(bag: Path, topics) -> dict[str, list[tuple[int, bytes]]]:
    from mcap.reader import make_reader

    out: dict[str, list] = {t: [] for t in topics}
    for f in sorted(bag.glob("*.mcap")):
        with open(f, "rb") as fh:
            for _s, ch, msg in make_reader(fh).iter_messages(topics=list(topics)):
                out[ch.topic].append((msg.log_time, msg.data))
    return out


def compose_tf(tf_msg, static_msg) -> dict[str, np.ndarray]:
    out = {T.BASE_FRAME: np.eye(4)}
    edges = [*tf_msg.transforms, *static_msg.transforms]
    while edges:
        done = [e for e in edges if e.header.frame_id in out]
        assert done, f"TF edges not connected to {T.BASE_FRAME}"
        for e in done:
            M = np.eye(4)
            M[:3, :3] = quat_matrix(e.transform.rotation)
            M[:3, 3] = vec(e.transform.translation)
            out[e.child_frame_id] = out[e.header.frame_id] @ M
            edges.remove(e)
    return out


# --- the markers -----------------------------------------------------------------------------------

def marker_examples() -> list[dict]:
    env = PlaneContact([0.3, -0.2, 0.9], 0.35, 1500.0, damping=[5.0, 0.0, 2.0])
    return [
        MK.environment_markers(PlaneContact([0, 0, -1], -0.4, 1000.0).describe()),
        MK.environment_markers(env.describe(), 7),
        MK.environment_markers({"type": "none"}),
        MK.controller_markers(1_234_567_890, desired=((0.4, 0.0, 0.42), (0.0, 0.0, 0.0, 1.0)),
                              compliant=(0.4, 0.0, 0.41), ee=(0.45, 0.01, 0.4), force=(0.0, 0.0, 12.5)),
        MK.controller_markers(20_000_000, desired=((0.1, -0.2, 0.3), (0.5, 0.5, 0.5, 0.5)), ee=(0.1, 0.2, 0.3),
                              force=(0.0, 0.0, 0.0)),
        MK.controller_markers(0),
    ]


@pytest.mark.parametrize("i", range(len(marker_examples())))
def test_marker_encoding_is_the_dynamic_encoders_and_three_readers_decode_it(i):
    from rclpy.serialization import deserialize_message
    from visualization_msgs.msg import MarkerArray

    msg = marker_examples()[i]
    data = MK.encode(msg)
    dynamic = W.encode(MK.MARKER_ARRAY_TYPE, msg, fast=False)
    assert len(data) % 4 == 0 and data[:len(dynamic)] == dynamic and set(data[len(dynamic):]) <= {0}
    assert len(data) - len(dynamic) < 4
    ros = deserialize_message(data, MarkerArray)  # rclpy's C type support
    rb = TS.deserialize_cdr(data, MK.MARKER_ARRAY_TYPE)
    assert len(ros.markers) == len(rb.markers) == len(msg["markers"])
    for m, a, b in zip(msg["markers"], ros.markers, rb.markers, strict=True):
        for dec in (a, b):
            assert (dec.ns, dec.id, dec.type, dec.action, dec.text) == (m["ns"], m["id"], m["type"], m["action"],
                                                                       m["text"])
            assert dec.header.frame_id == T.BASE_FRAME
            assert dec.header.stamp.sec * 10**9 + dec.header.stamp.nanosec == \
                m["header"]["stamp"]["sec"] * 10**9 + m["header"]["stamp"]["nanosec"]
            p, o = m["pose"]["position"], m["pose"]["orientation"]
            assert (dec.pose.position.x, dec.pose.position.y, dec.pose.position.z) == (p["x"], p["y"], p["z"])
            assert (dec.pose.orientation.x, dec.pose.orientation.y, dec.pose.orientation.z,
                    dec.pose.orientation.w) == (o["x"], o["y"], o["z"], o["w"])
            assert (dec.scale.x, dec.scale.y, dec.scale.z) == tuple(m["scale"][k] for k in "xyz")
            assert [(q.x, q.y, q.z) for q in dec.points] == [(q["x"], q["y"], q["z"]) for q in m["points"]]
            np.testing.assert_allclose([dec.color.r, dec.color.g, dec.color.b, dec.color.a],
                                       [m["color"][k] for k in "rgba"], rtol=1e-7)  # float32


@pytest.mark.parametrize("normal", [(0, 0, 1), (0, 0, -1), (1, 0, 0), (0.3, -0.2, 0.9), (-1e-9, 0, -1)])
def test_contact_plane_marker_lies_on_the_surface_along_the_normal(normal):
    contact = PlaneContact(normal, 0.37, 800.0)
    d = contact.describe()
    markers = {m["ns"]: m for m in MK.environment_markers(d)["markers"]}
    n = np.asarray(d["normal"])
    plane = markers["environment/plane"]
    assert plane["type"] == MK.CUBE
    R = quat_matrix(tuple(plane["pose"]["orientation"][k] for k in "xyzw"))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R[:, 2], n, atol=1e-12)  # thin along the normal
    sx, sy, sz = (plane["scale"][k] for k in "xyz")
    assert sz == MK.PLANE_THICKNESS < 0.01 < sx == sy
    top = np.array([plane["pose"]["position"][k] for k in "xyz"]) + 0.5 * sz * n
    assert abs(contact.penetration(top)) < 1e-12  # the top face is the surface
    arrow = markers["environment/spring_axis"]
    assert arrow["type"] == MK.ARROW and len(arrow["points"]) == 2
    a, b = (np.array([p[k] for k in "xyz"]) for p in arrow["points"])
    assert abs(contact.penetration(a)) < 1e-12
    np.testing.assert_allclose((b - a) / np.linalg.norm(b - a), n, atol=1e-12)  # into free space
    assert contact.penetration(b) < 0
    assert "k = 800 N/m" in markers["environment/label"]["text"]


def test_free_space_has_no_environment_markers():
    assert MK.environment_markers({"type": "none"}) == {"markers": []}


def test_controller_markers_from_the_laws():
    """T_d = fk(q_d) for a joint law, x_d with R_d for compliance, x_t from admittance's diagnostics,
    the force arrow from the measured h_e (deleted when there is none)."""
    from rpr_controllers.base import References, load_law
    from rpr_controllers.task_space import rotation_zyz

    model, kin = load_robot("rpr"), load_robot("rpr")
    q = np.array([0.2, 0.05, -0.3])
    q_d = np.array([0.5, -0.1, 0.4])
    joint = load_law("joint_pd_gravity")(model, {})
    ref = References(joint=(q_d, np.zeros(3), np.zeros(3)))
    labels, values = joint.diagnostics()
    msg = CM.controller_markers_for(5, law=joint, model=kin, q=q, reference=ref, wrench=None, labels=labels,
                                    values=values)
    (cube,) = msg["markers"]
    assert cube["ns"] == "controller/desired" and cube["type"] == MK.CUBE
    T_d = model.fk(q_d)
    np.testing.assert_allclose([cube["pose"]["position"][k] for k in "xyz"], T_d[:3, 3], atol=TOL)
    np.testing.assert_allclose(quat_matrix(tuple(cube["pose"]["orientation"][k] for k in "xyzw")), T_d[:3, :3],
                               atol=TOL)

    zyz = [0.3, 0.4, -0.2]
    compliance = load_law("compliance")(model, {"frame_zyz": zyz})
    x_d = np.array([0.45, 0.0, 0.42])
    h_e = np.array([1.0, -2.0, 30.0, 0.0, 0.0, 0.0])
    msg = CM.controller_markers_for(5, law=compliance, model=kin, q=q,
                                    reference=References(cartesian=(x_d, np.zeros(3), np.zeros(3))), wrench=h_e,
                                    labels=[], values=[])
    by_ns = {m["ns"]: m for m in msg["markers"]}
    assert set(by_ns) == {"controller/desired", "controller/force"}
    cube = by_ns["controller/desired"]
    np.testing.assert_allclose([cube["pose"]["position"][k] for k in "xyz"], x_d, atol=TOL)
    np.testing.assert_allclose(quat_matrix(tuple(cube["pose"]["orientation"][k] for k in "xyzw")),
                               rotation_zyz(zyz), atol=TOL)
    arrow = by_ns["controller/force"]
    assert arrow["action"] == MK.ADD and arrow["type"] == MK.ARROW
    a, b = (np.array([p[k] for k in "xyz"]) for p in arrow["points"])
    np.testing.assert_allclose(a, model.fk(q)[:3, 3], atol=TOL)
    np.testing.assert_allclose(b - a, MK.FORCE_SCALE * h_e[:3], atol=TOL)
    msg = CM.controller_markers_for(5, law=compliance, model=kin, q=q,
                                    reference=References(cartesian=(x_d, np.zeros(3), np.zeros(3))),
                                    wrench=np.zeros(6), labels=[], values=[])
    assert {m["ns"]: m["action"] for m in msg["markers"]}["controller/force"] == MK.DELETE

    labels = ["x_t_x", "x_t_y", "x_t_z", "z_x"]
    msg = MK.controller_markers(5, compliant=CM.compliant_frame(labels, [0.1, 0.2, 0.3, 9.0]))
    (sphere,) = msg["markers"]
    assert sphere["type"] == MK.SPHERE and [sphere["pose"]["position"][k] for k in "xyz"] == [0.1, 0.2, 0.3]
    assert CM.compliant_frame(["error_x", "error_y", "error_z"], [1, 2, 3]) is None


def test_markers_do_not_touch_the_laws_model():
    """The markers' fk runs on a model of its own: the law's Pinocchio data stays as compute left it."""
    from rpr_controllers.base import References, load_law

    model, kin = load_robot("rpr"), load_robot("rpr")
    law = load_law("joint_pd_gravity")(model, {})
    model.fk(np.array([0.1, 0.0, 0.2]))
    before = [M.homogeneous.copy() for M in model.data.oMf]
    CM.controller_markers_for(0, law=law, model=kin, q=np.zeros(3),
                              reference=References(joint=(np.ones(3), np.zeros(3), np.zeros(3))), wrench=np.ones(6),
                              labels=[], values=[])
    assert all(np.array_equal(a, b.homogeneous) for a, b in zip(before, model.data.oMf, strict=True))


def test_joint_state_reader_on_rclpy_serialised_messages():
    """rclpy's serialize_message (with its unused tail) and FastCDR's uninitialised padding: the reader
    still finds the stamp and the positions."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    read = JointStateReader()
    rng = np.random.default_rng(5)
    for names, frame in ((["joint1", "joint2", "joint3"], ""), (["j"], "base_link"), (["joint1", "x", "yy"], "f")):
        for _ in range(3):
            m = JointState()
            m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(0, 1000)), int(rng.integers(0, 10**9))
            m.header.frame_id = frame
            m.name = names
            m.position = rng.normal(size=len(names)).tolist()
            m.velocity = rng.normal(size=len(names)).tolist()
            data = serialize_message(m)
            t = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
            assert joint_positions(data) == read(data) == (t, tuple(m.position))


# --- the layouts -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def default_bags(tmp_path_factory):
    """In-process bags (0.05 s) of a joint-space, a task-space and a contact scenario, decoded."""
    from rpr_sim.tools import core_loop
    from rpr_sim.tools.scenario import load_scenario

    base = tmp_path_factory.mktemp("layout_bags")
    out = {}
    for name, path in (("demo", scenario_copy(base, "demo", 0.05)),
                       ("op_pd_gravity", scenario_copy(base, "op_pd_gravity", 0.05)),
                       ("admittance", admittance_copy(base, 0.05))):
        core_loop.run(load_scenario(path), base / name)
        out[name] = read_bag(base / name)
    return out


def foxglove_value(msg, fields: str):
    """A Foxglove message path below the topic (".pose.position.x", ".points[0].positions[2]")."""
    value = msg
    for part in re.findall(r"\.(\w+)|\[(\d+)\]", fields):
        name, index = part
        value = getattr(value, name) if name else value[int(index)]
    return value


def plotjuggler_series(topic: str, msg) -> set[str]:
    """The series PlotJuggler's ROS 2 parser makes of one message: JointState by name
    (<topic>/<name>/position ...), other types flattened (<topic>/a/b[0]/c)."""
    out: set[str] = set()
    if hasattr(msg, "name") and hasattr(msg, "effort") and hasattr(msg, "position"):
        for field in ("position", "velocity", "effort"):
            arr = getattr(msg, field)
            out |= {f"{topic}/{n}/{field}" for n in list(msg.name)[:len(arr)]}
        return out

    def walk(prefix: str, v) -> None:
        slots = getattr(type(v), "__slots__", None)
        if slots is not None and not isinstance(v, str | bytes):
            for s in slots:
                walk(f"{prefix}/{s}", getattr(v, s))
        elif isinstance(v, list | tuple) and v and getattr(type(v[0]), "__slots__", None) is not None:
            for i, e in enumerate(v):
                walk(f"{prefix}[{i}]", e)
        elif isinstance(v, list | tuple | bytes):
            out.update(f"{prefix}[{i}]" for i in range(len(v)))
        elif isinstance(v, int | float):
            out.add(prefix)

    walk(topic, msg)
    return out


def test_foxglove_layout(default_bags):
    layout = json.loads((LAYOUTS / "foxglove_rpr.json").read_text())
    panels = layout["configById"]

    def leaves(node):
        return [node] if isinstance(node, str) else [*leaves(node["first"]), *leaves(node["second"])]

    assert sorted(leaves(layout["layout"])) == sorted(panels)
    three_d = [v for k, v in panels.items() if k.startswith("3D!")]
    assert len(three_d) == 1
    assert three_d[0]["followTf"] == T.BASE_FRAME
    assert all(three_d[0]["topics"][t]["visible"] for t in (T.ROBOT_DESCRIPTION, T.ENVIRONMENT_MARKERS,
                                                            T.CONTROLLER_MARKERS))
    plots = {k: v for k, v in panels.items() if k.startswith("Plot!")}
    paths = [p for v in plots.values() for p in v["paths"]]
    assert all(p["label"] and p["timestampMethod"] in ("receiveTime", "headerStamp") for p in paths)
    for p in paths:
        topic, _, fields = p["value"].partition(".")
        assert topic in T.TOPICS, p["value"]
        resolved = [name for name, bag in default_bags.items()
                    if bag.get(topic) and isinstance(foxglove_value(bag[topic][-1][1], "." + fields), float)]
        assert resolved, f"{p['value']} resolves in none of the default scenarios' bags"
    values = {p["value"] for p in paths}
    assert {f"/controller/state.position[{i}]" for i in range(3)} <= values  # the joint errors, labelled
    assert {f"/ee_wrench.wrench.force.{a}" for a in "xyz"} <= values
    assert {f"/contact_wrench.wrench.force.{a}" for a in "xyz"} <= values
    demo = default_bags["demo"]
    labels = list(demo[T.CONTROLLER_STATE][-1][1].name)
    for p in paths:
        m = re.fullmatch(r"/controller/state\.position\[(\d)\]", p["value"])
        if m:
            assert labels[int(m.group(1))] in p["label"]  # the label says which error it is


def test_plotjuggler_layout(default_bags):
    root = ET.parse(LAYOUTS / "plotjuggler_rpr.xml").getroot()
    assert root.tag == "root" and root.find("tabbed_widget") is not None
    series = {name: set().union(*(plotjuggler_series(topic, m[-1][1]) for topic, m in bag.items() if m))
              for name, bag in default_bags.items()}
    tabs = {tab.get("tab_name"): [c.get("name") for c in tab.iter("curve")] for tab in root.iter("Tab")}
    assert set(tabs) == {"joints", "task space"}
    for curves in tabs.values():
        for c in curves:
            assert any(c in s for s in series.values()), f"{c} resolves in none of the default scenarios' bags"
    for splitter in root.iter("DockSplitter"):
        assert int(splitter.get("count")) == len(list(splitter)) == len(splitter.get("sizes").split(";"))
    # the joints tab is whole on a joint-space run but the contact force; the task tab on a contact run
    assert {c for c in tabs["joints"] if not c.startswith(T.CONTACT_WRENCH)} <= series["demo"]
    assert set(tabs["task space"]) <= series["admittance"] | {f"/controller/state/error_{a}/position" for a in "xyz"}
    assert {c for c in tabs["task space"] if "x_t" not in c and "contact" not in c} <= series["op_pd_gravity"]
    assert any("/controller/state/error_joint1/position" == c for c in tabs["joints"])
    assert {f"/ee_wrench/wrench/force/{a}" for a in "xyz"} <= set(tabs["joints"])


# --- the node graph ----------------------------------------------------------------------------------

@pytest.mark.ros
def test_plant_publishes_robot_description_transient_local(tmp_path, monkeypatch):
    """A subscriber that joins after the plant published (robot_state_publisher's QoS) gets the URDF,
    and Pinocchio builds the robot from it. (Self-contained: its own domain, process and probe.)"""
    import signal
    import subprocess
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from rpr_sim.tools.domain import claim_domain
    from rpr_sim.tools.runner import child_env, find_executable

    claim = claim_domain()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    # no controller: the plant waits in start() for an /effort_command publisher, its description already out
    params = tmp_path / "plant.yaml"
    params.write_text(yaml.safe_dump({"plant": {"ros__parameters": {
        "robot": "rpr", "initial_q": [0.0, 0.0, 0.0], "ready_timeout": 300.0}}}))
    log = open(tmp_path / "plant.log", "w")  # closed below
    proc = subprocess.Popen([find_executable("plant"), "--ros-args", "--params-file", str(params)], stdout=log,
                            stderr=subprocess.STDOUT, env=child_env(claim.domain_id), start_new_session=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=claim.domain_id)
    node = rclpy.create_node("viz_probe", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    got: list[str] = []
    try:
        deadline = time.monotonic() + 60.0
        while node.count_publishers(T.ROBOT_DESCRIPTION) < 1:  # the plant has published it by now
            assert proc.poll() is None, (tmp_path / "plant.log").read_text()
            assert time.monotonic() < deadline, "no publisher on /robot_description"
            ex.spin_once(timeout_sec=0.05)
        node.create_subscription(String, T.ROBOT_DESCRIPTION, lambda m: got.append(m.data),
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        while not got:
            assert time.monotonic() < deadline, "the late subscriber got no URDF"
            ex.spin_once(timeout_sec=0.05)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        log.close()
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        claim.release()
    assert got == [urdf_from_robot("rpr")]
    assert pin.buildModelFromXML(got[0]).nq == 3


@pytest.fixture(scope="module")
def contact_runs(tmp_path_factory):
    """The admittance-on-a-plane scenario (0.4 s) on the node graph (lockstep, recorded; run_graph
    verifies that the bag lost nothing) and in-process."""
    from rpr_sim.tools import core_loop
    from rpr_sim.tools.runner import run_graph
    from rpr_sim.tools.scenario import load_scenario

    base = tmp_path_factory.mktemp("viz_graph")
    sc = load_scenario(admittance_copy(base, 0.4))
    info = run_graph(sc, base / "graph", "lockstep", quiet=True)
    core_loop.run(sc, base / "inproc")
    return sc, base / "graph" / "bag", base / "inproc", info


@pytest.mark.ros
@pytest.mark.slow
def test_graph_bag_has_tf_for_every_joint_state(contact_runs):
    sc, bag, _, info = contact_runs
    msgs, conns = read_rosbags(bag)
    model = load_robot(sc.robot)
    assert conns[T.TF].msgtype == conns[T.TF_STATIC].msgtype == TF_TYPE
    states, tfs, static = msgs[T.JOINT_STATES], msgs[T.TF], msgs[T.TF_STATIC]
    assert len(tfs) == len(states) == sc.steps + 1
    assert info["summaries"]["recorder"]["published"] == {T.TF: sc.steps + 1, T.TF_STATIC: 1}
    assert len(static) == 1 and [(e.header.frame_id, e.child_frame_id) for e in static[0][1].transforms] == [
        ("link3", "ee")]
    for (t_js, js), (t_tf, tf) in zip(states, tfs, strict=True):
        assert t_js == t_tf
        assert [(e.header.frame_id, e.child_frame_id) for e in tf.transforms] == [
            ("base_link", "link1"), ("link1", "link2"), ("link2", "link3")]
        poses = compose_tf(tf, static[0][1])
        for name, M in model.frame_placements(np.asarray(js.position)).items():
            assert float(np.abs(poses[name] - M).max()) < TOL, (name, t_js)


@pytest.mark.ros
@pytest.mark.slow
def test_graph_bag_has_the_description_and_the_markers(contact_runs):
    sc, bag, _, _ = contact_runs
    msgs, conns = read_rosbags(bag)
    assert [m.data for _, m in msgs[T.ROBOT_DESCRIPTION]] == [urdf_from_robot(sc.robot)]
    for topic in (T.ROBOT_DESCRIPTION, T.ENVIRONMENT_MARKERS, T.TF_STATIC):
        assert [q.durability.name for q in conns[topic].ext.offered_qos_profiles] == ["TRANSIENT_LOCAL"], topic
    ((t_env, env),) = msgs[T.ENVIRONMENT_MARKERS]
    assert t_env == 0
    assert [m.ns for m in env.markers] == ["environment/plane", "environment/spring_axis", "environment/label"]
    plane = env.markers[0]
    n = quat_matrix(plane.pose.orientation)[:, 2]
    np.testing.assert_allclose(n, [0, 0, -1], atol=TOL)  # side -1: free space below z = 0.40
    assert (vec(plane.pose.position) + 0.5 * plane.scale.z * n)[2] == pytest.approx(0.40, abs=1e-12)  # top face

    markers = msgs[T.CONTROLLER_MARKERS]
    assert len(markers) == math.ceil((sc.steps + 1) / MK.MARKERS_EVERY)
    period_ns = round(sc.period * 1e9)
    assert [t for t, _ in markers] == [k * period_ns for k in range(0, sc.steps + 1, MK.MARKERS_EVERY)]
    wrench = {t: vec(m.wrench.force) for t, m in msgs[T.EE_WRENCH]}
    pose = {t: vec(m.pose.position) for t, m in msgs[T.EE_POSE]}
    state = {t: dict(zip(m.name, m.position, strict=True)) for t, m in msgs[T.CONTROLLER_STATE]}
    actions = []
    for t, arr in markers:
        by_ns = {m.ns: m for m in arr.markers}
        assert set(by_ns) == {"controller/desired", "controller/compliant", "controller/force"}
        np.testing.assert_allclose(vec(by_ns["controller/desired"].pose.position), [0.45, 0.0, 0.42], atol=TOL)
        np.testing.assert_array_equal(vec(by_ns["controller/compliant"].pose.position),
                                      [state[t][f"x_t_{a}"] for a in "xyz"])
        force = by_ns["controller/force"]
        actions.append(force.action)
        if force.action == MK.ADD:
            a, b = vec(force.points[0]), vec(force.points[1])
            np.testing.assert_allclose(a, pose[t], atol=1e-12)  # at the end effector
            np.testing.assert_allclose(b - a, MK.FORCE_SCALE * wrench[t], atol=1e-12)
        else:
            assert np.linalg.norm(wrench[t]) < MK.FORCE_MIN
    assert actions[0] == MK.DELETE and MK.ADD in actions  # no force at step 0, contact later


@pytest.mark.ros
@pytest.mark.slow
def test_graph_and_in_process_bags_hold_the_same_visualisation_bytes(contact_runs):
    _, graph, inproc, _ = contact_runs
    topics = (T.TF, T.TF_STATIC, T.ROBOT_DESCRIPTION, T.ENVIRONMENT_MARKERS, T.CONTROLLER_MARKERS)
    a, b = raw_messages(graph, topics), raw_messages(inproc, topics)
    for topic in topics:
        assert a[topic], topic
        assert a[topic] == b[topic], f"{topic} differs between the node graph and core_loop"
    meta = {t["topic_metadata"]["name"]: t["message_count"] for t in yaml.safe_load(
        (graph / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["topics_with_message_count"]}
    meta_ip = {t["topic_metadata"]["name"]: t["message_count"] for t in yaml.safe_load(
        (inproc / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["topics_with_message_count"]}
    assert meta == meta_ip
