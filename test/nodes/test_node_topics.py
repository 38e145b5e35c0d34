"""Each node alone with the probe: its topics and types (rpr_interfaces.topics.TOPICS), and what it
answers, message by message, checked against the core objects it wraps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_interfaces import convert as C
from rpr_interfaces import topics as T
from rpr_sim.model.config import Section

PLANT_OUT = (T.CLOCK, T.JOINT_STATES, T.EE_POSE, T.EE_TWIST, T.EE_WRENCH)
STATUS_TYPE = "std_msgs/msg/String"


def expected_types(*topics: str) -> dict[str, list[str]]:
    return {t: [T.TOPICS[t].type] for t in topics}


def published_by(role: str) -> dict[str, list[str]]:
    """What TOPICS says a node of this role publishes, plus the readiness topic every node announces on."""
    out = {n: [t.type] for n, t in T.TOPICS.items() if t.publisher == role}
    out[T.READY] = [STATUS_TYPE]
    if role == "plant":
        out[T.STATUS] = [STATUS_TYPE]
    return out


def assert_node_topics(ros, name: str, publishes: dict[str, list[str]], subscribes: dict[str, list[str]]) -> None:
    ros.wait_for(ros.node_seen(name))
    try:  # the graph cache is eventually consistent: wait for it to settle, then compare
        ros.wait_for(ros.condition(f"the topics of {name}", lambda: ros.topics_of(name) == (publishes, subscribes)),
                     timeout=10.0)
    except AssertionError:
        pass
    pubs, subs = ros.topics_of(name)
    assert pubs == publishes, f"{name} publishes {pubs}"
    assert subs == subscribes, f"{name} subscribes {subs}"


def assert_transport_is_shared_memory_and_udp(pid: int) -> None:
    """What README and rpr_sim.tools.runner say of the graph's transport: with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    rmw_fastrtps sets up shared memory and UDP itself, whatever FASTDDS_BUILTIN_TRANSPORTS says. Fast DDS
    names its receive threads after their transport (dds.shm.<port>, dds.udp.<port>)."""
    tasks = Path(f"/proc/{pid}/task")
    if not tasks.is_dir():
        pytest.skip("no /proc on this platform: the transport is not visible")
    names = set()
    for task in tasks.iterdir():
        try:
            names.add((task / "comm").read_text().strip())
        except OSError:  # a thread that ended meanwhile
            pass
    kinds = {n.split(".")[1] for n in names if n.startswith("dds.") and n.count(".") >= 2}
    assert {"shm", "udp"} <= kinds, f"Fast DDS threads {sorted(names)}"


@pytest.mark.ros
def test_plant_topics_types_and_lockstep_stepping(ros):
    from rpr_sim.model import load_robot
    from rpr_sim.world.plant import Plant

    model = load_robot("rpr")
    q0 = np.array([0.3, 0.05, -0.4])
    steps = 25
    commands: dict[int, np.ndarray] = {}
    cmd_pub = ros.publisher(T.EFFORT_COMMAND)
    answering = []

    def answer(msg) -> None:  # the probe plays the controller: gravity plus a step-dependent torque
        t = C.stamp_ns(msg.header.stamp)
        k = t // 1_000_000
        if k >= steps or not answering:
            return
        tau = model.gravity(np.array(msg.position)) + np.array([0.5, -2.0, 0.1]) * np.sin(k)
        commands[k] = tau
        cmd_pub.publish(C.joint_state(t, model.joint_names, None, None, tau))

    for topic in PLANT_OUT:
        ros.subscribe(topic, callback=answer if topic == T.JOINT_STATES else None)
    ros.subscribe(T.PLANT_DIAGNOSTICS)
    plant = ros.launch("plant", {
        "robot": "rpr", "initial_q": q0.tolist(), "initial_qd": [0.0], "dt": 0.001, "mode": "lockstep",
        "diagnostics_every": 10, "expected_subscribers": [f"{t}=1" for t in (*PLANT_OUT, T.PLANT_DIAGNOSTICS)],
    }, ready=[ros.status_is("running"), ros.got(T.JOINT_STATES), ros.matched(cmd_pub)])
    answering.append(True)  # our command publisher is matched too: answer state 0, then each new state
    answer(ros.messages[T.JOINT_STATES][0])
    ros.wait_for([ros.got(t, steps + 1) for t in PLANT_OUT])

    assert_node_topics(
        ros, "plant",
        publishes=published_by("plant"),
        subscribes={**expected_types(T.EFFORT_COMMAND), T.READY: [STATUS_TYPE]})
    assert ros.node.get_publishers_info_by_topic(T.CLOCK)[0].node_name == "plant"

    # the same steps through the core Plant: the node must publish exactly these states
    ref = Plant(model, q0, np.zeros(3), dt=0.001)
    m = ros.messages
    for k in range(steps + 1):
        t = k * 1_000_000
        o = ref.outputs()
        assert C.stamp_ns(m[T.CLOCK][k].clock) == t
        js = m[T.JOINT_STATES][k]
        assert C.stamp_ns(js.header.stamp) == t
        assert list(js.name) == model.joint_names
        assert len(js.position) == len(js.velocity) == len(js.effort) == 3
        np.testing.assert_array_equal(js.position, o.q)
        np.testing.assert_array_equal(js.velocity, o.qd)
        np.testing.assert_array_equal(js.effort, o.effort)  # the torque applied over the last step
        if k:
            np.testing.assert_array_equal(js.effort, commands[k - 1])
        else:
            np.testing.assert_array_equal(js.effort, np.zeros(3))
        pose, twist, wrench = m[T.EE_POSE][k], m[T.EE_TWIST][k], m[T.EE_WRENCH][k]
        for msg in (pose, twist, wrench):
            assert C.stamp_ns(msg.header.stamp) == t
            assert msg.header.frame_id == T.BASE_FRAME
        np.testing.assert_allclose(C.point_array(pose.pose.position), model.fk(o.q)[:3, 3], rtol=0, atol=1e-12)
        quat = pose.pose.orientation
        assert abs(np.linalg.norm([quat.x, quat.y, quat.z, quat.w]) - 1.0) < 1e-12
        np.testing.assert_allclose(np.r_[C.point_array(twist.twist.linear), C.point_array(twist.twist.angular)],
                                   model.ee_velocity(o.q, o.qd), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(C.wrench_array(wrench), np.zeros(6))  # no environment
        if k < steps:
            ref.apply(commands[k])
    # the plant waits for command 25, which never comes: state 25 is the last one
    diag = m[T.PLANT_DIAGNOSTICS]
    assert [C.stamp_ns(d.header.stamp) for d in diag] == [k * 1_000_000 for k in range(0, steps + 1, 10)]
    values = {kv.key: kv.value for kv in diag[-1].status[0].values}
    assert values["step"] == "20" and values["rejected_commands"] == "0"
    assert not any(k.startswith("latency") for k in values), "lockstep diagnostics must hold no wall-clock figures"

    codes = ros.stop_all()
    assert codes == {"plant": 0}, plant.tail()
    summary = plant.summary()
    assert summary["exit_code"] == 0 and summary["steps"] == steps and summary["failure"] is None
    for topic in PLANT_OUT:
        assert summary["published"][topic] == len(m[topic]) == steps + 1


@pytest.mark.ros
def test_trajectory_answers_each_clock_with_its_references(ros):
    from rpr_sim.model import load_robot
    from rpr_sim.world.trajectories import reference_from_config

    model = load_robot("rpr")
    centre = model.fk(np.array([0.2, 0.0, 0.3]))[:3, 3]
    specs = {
        "joint": {"type": "sum_of_sines", "offset": [0.0, 0.05, 0.0], "amplitude": [0.4, 0.05, 0.5],
                  "frequency_hz": [0.3, 0.25, 0.4]},
        "cartesian": {"type": "circle", "center": [float(x) for x in centre], "radius": 0.02,
                      "normal": [0.0, 0.0, 1.0], "angular_velocity": 1.0},
        "force": {"type": "setpoint_sequence", "times": [0.0, 0.01], "values": [[0.0, 0.0, 5.0], [1.0, 0.0, 8.0]]},
    }
    topics = {"joint": T.JOINT_REFERENCE, "cartesian": T.CARTESIAN_REFERENCE, "force": T.FORCE_REFERENCE}
    refs = {k: reference_from_config(Section(v, file="test"), k, model.nq if k == "joint" else 3)
            for k, v in specs.items()}
    for topic in topics.values():
        ros.subscribe(topic)
    clock = ros.publisher(T.CLOCK)
    params = {"robot": "rpr", "duration": 2.0, "use_sim_time": True,
              "expected_subscribers": [f"{t}=1" for t in topics.values()]}
    params.update({f"{k}_reference": yaml.safe_dump(v, default_flow_style=True).strip() for k, v in specs.items()})
    ros.launch("trajectory", params, ready=[ros.node_ready("trajectory"), ros.matched(clock)])
    assert_node_topics(ros, "trajectory", publishes=published_by("trajectory"),
                       subscribes=expected_types(T.CLOCK))
    assert_transport_is_shared_memory_and_udp(ros.procs[0].pid)

    from rosgraph_msgs.msg import Clock

    stamps = [k * 1_000_000 for k in range(20)] + [731_100_000, 1_999_000_000]
    for t in stamps:
        msg = Clock()
        msg.clock = C.stamp(t)
        clock.publish(msg)
    ros.wait_for([ros.got(topic, len(stamps)) for topic in topics.values()])
    ros.spin(0.2)  # nothing beyond one answer per clock
    clock_subscriptions = sum(i.node_name == "trajectory" for i in ros.node.get_subscriptions_info_by_topic(T.CLOCK))
    m = ros.messages
    for kind, topic in topics.items():
        assert [C.stamp_ns(x.header.stamp) for x in m[topic]] == stamps, topic
        for t, msg in zip(stamps, m[topic], strict=True):
            p, v, a = refs[kind].sample(T.seconds(t))
            if kind == "joint":
                assert list(msg.joint_names) == model.joint_names
                pt = msg.points[0]
                got = (pt.positions, pt.velocities, pt.accelerations)
            elif kind == "cartesian":
                got = C.cartesian_reference_arrays(msg)
            else:
                got, (v, a) = (C.wrench_array(msg)[:3],), (None, None)  # f_d only; torque zero
                np.testing.assert_array_equal(C.wrench_array(msg)[3:], np.zeros(3))
            for g, e in zip(got, (p, v, a)[: len(got)], strict=True):
                np.testing.assert_array_equal(np.asarray(g), e, err_msg=f"{topic} at t = {t} ns")
    assert ros.stop_all() == {"trajectory": 0}, ros.tails()
    summary = ros.procs[0].summary()
    # use_sim_time from its own /clock subscription (rclpy's second, best-effort one is dropped): the clock
    # reads the last /clock, and exactly one /clock subscription belongs to the node
    assert summary["sim_time"] == {"use_sim_time": True, "sim_time_source": T.CLOCK, "clock_ns": stamps[-1]}
    assert summary["malformed_clocks"] == 0
    assert clock_subscriptions == 1


@pytest.mark.ros
def test_environment_answers_pose_and_twist_with_the_contact_wrench_of_the_same_stamp(ros):
    from rpr_sim.world.contact import contact_from_config

    spec = {"type": "spring_damper", "axis": "z", "side": 1, "position": 0.5, "stiffness": 1000.0,
            "damping": [10.0, 20.0, 30.0]}
    model = contact_from_config(Section(spec, file="test"))
    ros.subscribe(T.CONTACT_WRENCH)
    pose_pub, twist_pub = ros.publisher(T.EE_POSE), ros.publisher(T.EE_TWIST)
    ros.launch("environment", {"contact": yaml.safe_dump(spec, default_flow_style=True).strip(),
                               "use_sim_time": True, "expected_subscribers": [f"{T.CONTACT_WRENCH}=1"]},
               ready=[ros.node_ready("environment"), ros.matched(pose_pub), ros.matched(twist_pub)])
    assert_node_topics(ros, "environment", publishes=published_by("environment"),
                       subscribes=expected_types(T.EE_POSE, T.EE_TWIST))  # sim time from /ee_pose

    rng = np.random.default_rng(3)
    cases = []
    for k in range(30):  # above the plane (no contact), on it, and pressed into it
        p = np.array([0.3, -0.1, 0.5]) + rng.normal(0, 0.01, 3)
        v = rng.normal(0, 0.2, 3)
        cases.append((k * 1_000_000, p, v))
    for i, (t, p, v) in enumerate(cases):  # pose first, then twist first: the node pairs them by stamp
        pose = C.pose_stamped(t, p, np.array([0.0, 0.0, 0.0, 1.0]))
        twist = C.twist_stamped(t, np.r_[v, 0.0, 0.0, 0.0])
        if i % 3 == 0:  # another frame than the plant's: not its layout, so read in full
            pose.header.frame_id = twist.header.frame_id = "tool0"
        if i == 7:
            pose_pub.publish(b"\x00\x01\x00\x00\x07\x00")  # serialised bytes: a PoseStamped cut short
        for msg, pub in ((pose, pose_pub), (twist, twist_pub))[:: 1 if i % 2 else -1]:
            pub.publish(msg)
    ros.wait_for(ros.got(T.CONTACT_WRENCH, len(cases)))
    ros.spin(0.2)
    got = ros.messages[T.CONTACT_WRENCH]
    assert len(got) == len(cases)
    by_stamp = {C.stamp_ns(w.header.stamp): C.wrench_array(w) for w in got}
    assert sorted(by_stamp) == [t for t, _, _ in cases]
    in_contact = 0
    for t, p, v in cases:
        expected = model.wrench_on_ee(p, v)
        np.testing.assert_array_equal(by_stamp[t], expected, err_msg=f"stamp {t}")
        in_contact += bool(np.any(expected))
    assert 0 < in_contact < len(cases), "the cases should cover free space and contact"
    assert ros.stop_all() == {"environment": 0}, ros.tails()
    summary = ros.procs[0].summary()
    fast = len([i for i in range(len(cases)) if i % 3])  # the plant's layout: one unpack (wire.FixedLayoutReader)
    assert summary["fixed_layout_reads"] == {T.EE_POSE: fast, T.EE_TWIST: fast}
    assert summary["malformed_inputs"] == 1
    log = ros.procs[0].output()
    assert "/ee_pose message refused: failed to deserialize ROS message" in log and "(1 so far)" in log, log
    assert "Traceback" not in log


@pytest.mark.ros
def test_controller_answers_each_state_with_an_effort_command_of_the_same_stamp(ros):
    from rpr_controllers.base import Controller, References, State, load_law
    from rpr_sim.model import load_robot
    from rpr_sim.world.trajectories import reference_from_config

    gains = {"KP": [400.0, 2000.0, 40.0], "KD": [40.0, 120.0, 4.0], "gravity_compensation": True,
             "velocity_feedback": "error_rate"}
    model = load_robot("rpr")
    law = load_law("joint_pd_gravity")(model, gains)
    reference = Controller(law)
    ref = reference_from_config(Section({"type": "sum_of_sines", "offset": [0.0, 0.05, 0.0],
                                         "amplitude": [0.4, 0.05, 0.5], "frequency_hz": [0.3, 0.25, 0.4]},
                                        file="test"), "joint", 3)
    ros.subscribe(T.EFFORT_COMMAND)
    ros.subscribe(T.CONTROLLER_STATE)
    state_pub, ref_pub = ros.publisher(T.JOINT_STATES), ros.publisher(T.JOINT_REFERENCE)
    ros.launch("joint_pd_gravity", {"robot": "rpr", "mode": "lockstep", "use_sim_time": True, **gains,
                                    "expected_subscribers": [f"{T.EFFORT_COMMAND}=1", f"{T.CONTROLLER_STATE}=1"]},
               ready=[ros.node_ready("joint_pd_gravity"), ros.matched(state_pub), ros.matched(ref_pub)])
    assert_node_topics(ros, "joint_pd_gravity",
                       publishes=published_by("controller"),
                       subscribes=expected_types(T.JOINT_STATES, T.JOINT_REFERENCE))  # sim time from the states

    rng = np.random.default_rng(7)
    steps = 30
    expected = {}
    for k in range(steps):
        t = k * 1_000_000
        q = np.array([0.1, 0.02, -0.2]) + rng.normal(0, 0.05, 3)
        qd = rng.normal(0, 0.3, 3)
        p, v, a = ref.sample(T.seconds(t))
        expected[t] = reference.step(T.seconds(t), State(q, qd), References(joint=(p, v, a)), None)
        state = C.joint_state(t, model.joint_names, q, qd, np.zeros(3))
        jref = C.joint_reference(t, model.joint_names, p, v, a)
        # lockstep: the controller answers once it has both inputs of a stamp, whatever their order
        for msg, pub in ((state, state_pub), (jref, ref_pub))[:: 1 if k % 2 else -1]:
            pub.publish(msg)
    ros.wait_for([ros.got(T.EFFORT_COMMAND, steps), ros.got(T.CONTROLLER_STATE, steps)])
    ros.spin(0.2)
    cmds = ros.messages[T.EFFORT_COMMAND]
    assert [C.stamp_ns(c.header.stamp) for c in cmds] == sorted(expected)
    for c in cmds:
        t = C.stamp_ns(c.header.stamp)
        assert list(c.name) == model.joint_names
        assert len(c.position) == 0 and len(c.velocity) == 0
        np.testing.assert_allclose(c.effort, expected[t], rtol=0, atol=1e-12, err_msg=f"stamp {t}")
    labels = list(ros.messages[T.CONTROLLER_STATE][0].name)
    assert labels and len(ros.messages[T.CONTROLLER_STATE][0].position) == len(labels)
    assert [C.stamp_ns(s.header.stamp) for s in ros.messages[T.CONTROLLER_STATE]] == sorted(expected)
    codes = ros.stop_all()
    assert codes == {"joint_pd_gravity": 0}, ros.tails()
    summary = ros.procs[0].summary()
    assert summary["published"][T.EFFORT_COMMAND] == summary["published"][T.CONTROLLER_STATE] == steps
    assert summary["refused_inputs"] == 0
    # use_sim_time: the clock reads the newest state's stamp (t_k, as /clock would), with no /clock subscription
    assert summary["sim_time"] == {"use_sim_time": True, "sim_time_source": T.JOINT_STATES,
                                   "clock_ns": max(expected)}


@pytest.mark.ros
def test_trajectory_with_a_lookahead_of_m_steps_publishes_the_first_m_then_answers_clock_k_with_k_plus_m(ros):
    """What the runner's lockstep graph asks for (REFERENCE_LOOKAHEAD_STEPS): t_0 .. t_(m-1) once ready,
    then /clock t_k -> t_(k+m), and nothing past the duration."""
    from rosgraph_msgs.msg import Clock

    from rpr_sim.tools.plan import REFERENCE_LOOKAHEAD_STEPS

    m = 3
    assert REFERENCE_LOOKAHEAD_STEPS >= 2
    spec = {"type": "setpoint", "value": [0.0, 0.1, 0.0]}
    ros.subscribe(T.JOINT_REFERENCE)
    clock = ros.publisher(T.CLOCK)
    ros.launch("trajectory", {"robot": "rpr", "duration": 0.01, "use_sim_time": True, "lookahead_period": 0.001,
                              "lookahead_steps": m, "expected_subscribers": [f"{T.JOINT_REFERENCE}=1"],
                              "joint_reference": yaml.safe_dump(spec, default_flow_style=True).strip()},
               ready=[ros.node_ready("trajectory"), ros.matched(clock)])
    ros.wait_for([ros.got(T.JOINT_REFERENCE, m)])
    for k in range(11):  # /clock t_0 .. t_10 (the duration): answers t_3 .. t_10, then nothing
        msg = Clock()
        msg.clock = C.stamp(k * 1_000_000)
        clock.publish(msg)
    ros.wait_for([ros.got(T.JOINT_REFERENCE, 11)])
    ros.spin(0.2)
    assert [C.stamp_ns(x.header.stamp) for x in ros.messages[T.JOINT_REFERENCE]] == [k * 1_000_000 for k in range(11)]
    assert ros.stop_all() == {"trajectory": 0}, ros.tails()


def test_raw_publisher_refuses_an_rclpy_whose_publisher_handle_has_no_publish_raw():
    from types import SimpleNamespace

    from rpr_sim.nodes.common import raw_publisher

    with pytest.raises(RuntimeError, match="publish_raw"):
        raw_publisher(SimpleNamespace(handle=object()))
    calls = []
    assert raw_publisher(SimpleNamespace(handle=SimpleNamespace(publish_raw=calls.append)))(b"x") is None
    assert calls == [b"x"]
