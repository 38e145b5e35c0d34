"""Bad input, injected into real node processes: every one gives a clear log line naming the problem, a
counter, a documented substitute, and no crash.

- effort commands with NaN/Inf, the wrong length, the wrong joint names, a stamp from the past, the future
  or between two steps, published by the probe (playing the controller) into a lockstep plant; the
  rejection shows in the bag (the command itself, the safe torque applied, the diagnostics counters);
- contact wrenches that are non-finite, absurdly large or wrongly stamped;
- references of the wrong size, non-finite or without a point, into a lockstep controller;
- an unreachable Cartesian target, refused by the trajectory node at start;
- broken YAML, an unknown key, a wrong type or a value out of range in a scenario file, a robot file and a
  params file: exit code 2, one line naming the file, the key and the expected form, no traceback;
- a diverging closed loop: the plant stops the run naming the step and the state, and the bag up to that
  point is intact (read back with rosbags).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from faultkit import diagnostic_values, joint_arrays, metadata_counts, read_bag, run_tool, safe_torque, write_yaml

from rpr_interfaces import convert as C
from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_sim.model import load_robot
from rpr_sim.model.config import config_dir
from rpr_sim.tools.cli import EXIT_BAD_INPUT, EXIT_FAILED

PERIOD = 1_000_000  # ns: dt 1 ms, one substep
DAMPING = np.full(3, 5.0)  # the plant's default safe_damping
PLANT_TOPICS = [T.CLOCK, T.JOINT_STATES, T.EE_POSE, T.EE_TWIST, T.EE_WRENCH, T.PLANT_DIAGNOSTICS]


def error_lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ": error: " in ln]


def start_plant_as_controller(ros, params: dict, answer, cmd_pub, *, record: bool, extra_pubs=()) -> tuple:
    """A lockstep plant whose controller is the probe (publishing on ``cmd_pub``): ``answer(msg)`` is called
    for every joint state once everything is matched (for state 0 right away). Returns (plant, recorder)."""
    answering: list[bool] = []
    ros.subscribe(T.JOINT_STATES, callback=lambda m: answer(m) if answering else None)
    ros.subscribe(T.PLANT_DIAGNOSTICS)
    ros.subscribe(T.EE_WRENCH)
    expected = {T.JOINT_STATES: 1, T.PLANT_DIAGNOSTICS: 1, T.EE_WRENCH: 1}
    recorder = None
    if record:
        topics = [*PLANT_TOPICS, T.EFFORT_COMMAND]
        recorder = ros.launch("recorder", {"bag_dir": str(ros.dir / "bag"), "topics": topics, "flush_period": 0.2})
        expected = {t: expected.get(t, 0) + 1 for t in PLANT_TOPICS}
    plant = ros.launch("plant", {
        "robot": "rpr", "dt": 0.001, "mode": "lockstep", "diagnostics_every": 10, "lockstep_timeout": 20.0,
        "peers": ["recorder"] if record else [""], "expected_subscribers": [f"{t}={n}" for t, n in expected.items()],
        **params,
    }, ready=[ros.status_is("running"), ros.got(T.JOINT_STATES), ros.matched(cmd_pub),
              *(ros.matched(p) for p in extra_pubs)])
    answering.append(True)
    answer(ros.messages[T.JOINT_STATES][0])
    return plant, recorder


@pytest.mark.ros
def test_plant_rejects_bad_effort_commands_counts_logs_them_and_applies_the_safe_hold(ros):
    model = load_robot("rpr")
    names = model.joint_names
    q0 = np.array([0.2, 0.05, -0.3])
    steps = 100
    # invalid content: the plant replaces the command of that step by its safe hold g(q) - D qd
    content = {10: ("non_finite", names, [math.nan, 0.0, 0.0]), 20: ("non_finite", names, [0.0, math.inf, 0.0]),
               30: ("wrong_size", names, [1.0, 2.0]), 40: ("wrong_names", ["a", "b", "c"], [0.0, 0.0, 0.0])}
    # invalid stamp, sent before the good command of the step: dropped, the good one is applied
    stamps = {50: ("past_stamp", -3 * PERIOD), 60: ("future_stamp", 3 * PERIOD), 70: ("bad_stamp", 500)}
    good: dict[int, np.ndarray] = {}
    pub = ros.publisher(T.EFFORT_COMMAND)

    def answer(msg) -> None:
        t = C.stamp_ns(msg.header.stamp)
        k = t // PERIOD
        if k > steps:  # a controller answers every state, the last (k = steps) too
            return
        if k in content:
            _, nm, effort = content[k]
            pub.publish(C.joint_state(t, nm, None, None, np.array(effort)))
            return
        tau = model.gravity(np.array(msg.position)) + np.array([0.3, -1.0, 0.05]) * math.cos(k / 7)
        good[k] = tau
        if k in stamps:
            pub.publish(C.joint_state(t + stamps[k][1], names, None, None, tau))
        pub.publish(C.joint_state(t, names, None, None, tau))

    plant, _ = start_plant_as_controller(ros, {"initial_q": q0.tolist(), "duration": steps / 1000}, answer, pub,
                                         record=True)
    ros.wait_for([ros.got(T.JOINT_STATES, steps + 1), ros.status_is("done")], timeout=120)
    codes = ros.stop_all()
    assert codes == {"recorder": 0, "plant": 0}, ros.tails()

    # counters (summary) and the log lines naming each problem
    summary = plant.summary()
    assert summary["failure"] is None and summary["done"] and summary["steps"] == steps
    c = summary["counters"]
    want = {"non_finite": 2, "wrong_size": 1, "wrong_names": 1, "past_stamp": 1, "future_stamp": 1, "bad_stamp": 1}
    assert {k[len("rejected_commands."):]: v for k, v in c.items() if k.startswith("rejected_commands.")} == want
    assert c["rejected_commands"] == 7 and c["safe_hold_steps"] == 4
    log = plant.output()
    for k, (reason, _, _) in content.items():
        assert f"effort command rejected ({reason}) at step {k}:" in log, log
    for k, (reason, _) in stamps.items():
        assert f"effort command rejected ({reason}) at step {k}:" in log, log
    assert "non-finite effort [nan, 0.0, 0.0]" in log and "non-finite effort [0.0, inf, 0.0]" in log
    assert "expected 3 efforts, got 2" in log and "joint names ['a', 'b', 'c'] do not match" in log
    assert "Traceback" not in log

    # the bag: every state, the torque actually applied, the bad commands themselves, the counters
    bag = read_bag(ros.dir / "bag")
    js = joint_arrays(bag[T.JOINT_STATES])
    assert js["t"].tolist() == [k * PERIOD for k in range(steps + 1)]
    limit = model.effort_limit
    for k in range(steps):
        applied = js["effort"][k + 1]  # the effort of state k+1 is the torque held over step k
        if k in content:
            np.testing.assert_allclose(applied, safe_torque(model, js["q"][k], js["qd"][k], DAMPING, limit),
                                       rtol=0, atol=1e-12, err_msg=f"step {k}: not the safe hold")
        else:
            np.testing.assert_array_equal(applied, good[k], err_msg=f"step {k}")
    cmds = bag[T.EFFORT_COMMAND]
    assert len(cmds) == steps + 1 + len(stamps)
    nan_cmd = [m for t, m in cmds if t == 10 * PERIOD]
    assert len(nan_cmd) == 1 and math.isnan(nan_cmd[0].effort[0])
    diags = {t // PERIOD: diagnostic_values(m) for t, m in bag[T.PLANT_DIAGNOSTICS]}
    assert sorted(diags) == list(range(0, steps + 1, 10))
    assert diags[10].get("rejected_commands.non_finite") is None
    assert diags[20]["rejected_commands.non_finite"] == "1" and diags[30]["rejected_commands.non_finite"] == "2"
    assert diags[100]["rejected_commands"] == "7" and diags[100]["rejected_commands.past_stamp"] == "1"
    assert diags[100]["safe_hold_steps"] == "4"


@pytest.mark.ros
def test_plant_counts_and_drops_a_malformed_effort_command(ros):
    """The plant reads /effort_command from its CDR bytes: a truncated buffer is refused, counted and
    logged, and the good command of that step is applied."""
    model = load_robot("rpr")
    steps = 20
    pub = ros.publisher(T.EFFORT_COMMAND)

    def answer(msg) -> None:
        t = C.stamp_ns(msg.header.stamp)
        if t // PERIOD > steps:
            return
        if t // PERIOD == 5:
            pub.publish(b"\x00\x01\x00\x00\x07\x00")  # serialised bytes: a JointState cut after 2 bytes
        pub.publish(C.joint_state(t, model.joint_names, None, None, model.gravity(np.array(msg.position))))

    plant, _ = start_plant_as_controller(ros, {"initial_q": [0.2, 0.05, -0.3], "duration": steps / 1000}, answer,
                                         pub, record=False)
    ros.wait_for([ros.got(T.JOINT_STATES, steps + 1), ros.status_is("done")], timeout=120)
    assert ros.stop_all() == {"plant": 0}, ros.tails()
    summary = plant.summary()
    c = summary["counters"]
    assert summary["steps"] == steps and c["rejected_commands"] == 1 and c["rejected_commands.malformed"] == 1
    assert c["safe_hold_steps"] == 0
    log = plant.output()
    assert "effort command rejected (malformed) at step 5: JointState CDR: malformed" in log, log
    assert "Traceback" not in log


@pytest.mark.ros
def test_a_trajectory_with_a_lookahead_streams_each_step_once_in_order_whatever_clock_another_process_sends(ros):
    """With a lookahead, a stray /clock from another process (a truncated buffer that the padding makes
    readable, a clock off the step grid, past the duration, earlier or repeated) neither publishes a step
    twice nor one step before an earlier one: the controller's hold of a refused reference relies on the
    stream's order. Off the grid and past the duration are refused, counted and logged."""
    m, end = 2, 10
    ref = yaml.safe_dump({"type": "setpoint", "value": [0.0, 0.1, 0.0]}, default_flow_style=True).strip()
    ros.subscribe(T.JOINT_REFERENCE)
    clock = ros.publisher(T.CLOCK)
    traj = ros.launch("trajectory", {"robot": "rpr", "duration": end * PERIOD / 1e9, "use_sim_time": True,
                                     "lookahead_period": PERIOD / 1e9, "lookahead_steps": m, "joint_reference": ref,
                                     "expected_subscribers": [f"{T.JOINT_REFERENCE}=1"]},
                      ready=[ros.node_ready("trajectory"), ros.matched(clock)])
    ros.wait_for(ros.got(T.JOINT_REFERENCE, m))
    sent = [W.clock_bytes(3 * PERIOD)[:11],  # ahead of the plant's: steps 2 .. 5 at once, in order
            0, PERIOD, PERIOD // 2, 3 * PERIOD,  # earlier, off the grid, repeated: nothing new
            4 * PERIOD, 100_000 * PERIOD, 9 * PERIOD, 10 * PERIOD]  # 6; past the duration; 7 .. 10; nothing
    for t in sent:
        clock.publish(t if isinstance(t, bytes) else W.clock_bytes(t))
    ros.wait_for(ros.got(T.JOINT_REFERENCE, end + 1))
    ros.spin(0.2)
    assert [C.stamp_ns(x.header.stamp) for x in ros.messages[T.JOINT_REFERENCE]] == [
        k * PERIOD for k in range(end + 1)]
    assert ros.stop_all() == {"trajectory": 0}, ros.tails()
    summary = traj.summary()
    assert summary["refused_clocks"] == {"off_grid": 1, "after_duration": 1}, summary
    assert summary["published"][T.JOINT_REFERENCE] == end + 1 and summary["malformed_clocks"] == 0
    assert summary["sim_time"]["clock_ns"] == 10 * PERIOD  # the newest clock taken
    log = traj.output()
    assert "/clock t = 500000 ns refused (off grid): no reference answers it" in log, log
    assert "/clock t = 100000000000 ns refused (after duration): no reference answers it" in log, log


@pytest.mark.ros
def test_trajectory_refuses_a_malformed_clock_counts_it_and_answers_the_next_one(ros):
    """The trajectory reads /clock from its CDR bytes (wire.read_clock): a buffer that is not a Clock is
    refused, counted and logged, its clock does not move, and the next good tick is answered."""
    ros.subscribe(T.JOINT_REFERENCE)
    clock = ros.publisher(T.CLOCK)
    ref = yaml.safe_dump({"type": "setpoint", "value": [0.0, 0.1, 0.0]}, default_flow_style=True).strip()
    traj = ros.launch("trajectory", {"robot": "rpr", "duration": 1.0, "use_sim_time": True, "joint_reference": ref,
                                     "expected_subscribers": [f"{T.JOINT_REFERENCE}=1"]},
                      ready=[ros.node_ready("trajectory"), ros.matched(clock)])
    clock.publish(W.clock_bytes(3 * PERIOD))
    clock.publish(b"\x00\x01\x00\x00\x07\x00")  # serialised bytes: a Clock cut after 2 bytes of sec
    clock.publish(W.clock_bytes(4 * PERIOD))
    ros.wait_for(ros.got(T.JOINT_REFERENCE, 2))
    ros.spin(0.2)
    assert [C.stamp_ns(m.header.stamp) for m in ros.messages[T.JOINT_REFERENCE]] == [3 * PERIOD, 4 * PERIOD]
    assert ros.stop_all() == {"trajectory": 0}, ros.tails()
    summary = traj.summary()
    assert summary["malformed_clocks"] == 1 and summary["published"][T.JOINT_REFERENCE] == 2
    assert summary["sim_time"]["clock_ns"] == 4 * PERIOD
    log = traj.output()
    # (DDS pads the 6 bytes to 8)
    assert "/clock message refused: not a little-endian CDR rosgraph_msgs/msg/Clock (8 bytes) (1 so far)" in log, log
    assert "Traceback" not in log


@pytest.mark.ros
def test_plant_refuses_non_finite_and_misstamped_contact_wrenches_and_clamps_absurd_ones(ros):
    model = load_robot("rpr")
    names = model.joint_names
    steps = 60
    fmax = 50.0
    normal = np.array([0.5, 0.0, -0.2, 0.0, 0.0, 0.0])
    faults = {10: np.array([math.nan, 0, 0, 0, 0, 0]), 20: np.array([0, 0, 0, 0, math.inf, 0]),
              30: np.array([1e9, 0, 0, 0, 0, 0])}
    contact_pub = ros.publisher(T.CONTACT_WRENCH)
    cmd_pub = ros.publisher(T.EFFORT_COMMAND)

    def answer(msg) -> None:
        t = C.stamp_ns(msg.header.stamp)
        k = t // PERIOD
        if k > steps:
            return
        if k == 40:  # stamped with the previous step: refused, then the right one arrives
            contact_pub.publish(C.wrench_stamped(t - PERIOD, normal))
        if k == 50:  # serialised bytes that are no WrenchStamped: refused, then the right one arrives
            contact_pub.publish(b"\x00\x01\x00\x00\x07\x00")
        wrench = C.wrench_stamped(t, faults.get(k, normal))
        if k % 2:  # another frame than the environment node's: not its layout, read in full
            wrench.header.frame_id = "world"
        contact_pub.publish(wrench)
        cmd_pub.publish(C.joint_state(t, names, None, None, model.gravity(np.array(msg.position))))

    plant, _ = start_plant_as_controller(
        ros, {"initial_q": [0.0, 0.0, 0.0], "duration": steps / 1000, "use_contact": True,
              "max_contact_force": fmax}, answer, cmd_pub, record=False, extra_pubs=[contact_pub])
    ros.wait_for([ros.got(T.EE_WRENCH, steps + 1), ros.status_is("done")], timeout=120)
    assert ros.stop_all() == {"plant": 0}, ros.tails()

    summary = plant.summary()
    c = summary["counters"]
    assert c["rejected_wrenches.non_finite"] == 2 and c["rejected_wrenches.wrong_stamp"] == 1, c
    assert c["rejected_wrenches.malformed"] == 1, c
    assert c["rejected_wrenches"] == 4 and c["clamped_wrenches"] == 1, c
    # the even steps 0..steps and the misstamped one (k = 40) came in the environment node's layout
    assert summary["fixed_layout_reads"][T.CONTACT_WRENCH] == steps // 2 + 2
    log = plant.output()
    assert "contact wrench refused: [nan, 0.0, 0.0, 0.0, 0.0, 0.0] at step 10: zero wrench applied" in log, log
    assert "contact wrench refused: [0.0, 0.0, 0.0, 0.0, inf, 0.0] at step 20" in log, log
    assert "contact force 1e+09 N clamped to max_contact_force 50 N at step 30" in log, log
    assert "contact wrench stamped step 39 refused at step 40" in log, log
    assert "contact wrench refused (malformed) at step 50: failed to deserialize ROS message" in log, log
    # the F/T sensor of state k+1 shows h_e = -(what was applied over step k)
    sensed = {C.stamp_ns(m.header.stamp) // PERIOD: C.wrench_array(m) for m in ros.messages[T.EE_WRENCH]}
    for k in range(steps):
        want = {10: np.zeros(6), 20: np.zeros(6), 30: -np.array([fmax, 0, 0, 0, 0, 0])}.get(k, -normal)
        np.testing.assert_array_equal(sensed[k + 1], want, err_msg=f"step {k}")
    assert plant.summary()["failure"] is None


@pytest.mark.ros
def test_controller_refuses_bad_references_holds_the_last_valid_one_and_keeps_the_loop(ros):
    from trajectory_msgs.msg import JointTrajectory

    from rpr_controllers.base import Controller, References, State, load_law

    model = load_robot("rpr")
    gains = {"KP": [100.0, 500.0, 20.0], "KD": [10.0, 50.0, 2.0], "velocity_feedback": "error_rate"}
    steps = 20
    state_pub = ros.publisher(T.JOINT_STATES)
    ref_pub = ros.publisher(T.JOINT_REFERENCE)
    ros.subscribe(T.EFFORT_COMMAND)
    ctrl = ros.launch("joint_pd_gravity", {"mode": "lockstep", **gains,
                                           "expected_subscribers": [f"{T.EFFORT_COMMAND}=1"]},
                      ready=[ros.node_ready("joint_pd_gravity"), ros.matched(state_pub), ros.matched(ref_pub)])

    def ref_at(k: int):
        s = 0.01 * k
        return np.array([0.1 + s, 0.02, -0.1 * s]), np.array([1.0, 0.0, -0.1]), np.zeros(3)

    bad = {5: "size", 8: "nan", 12: "empty", 15: "inf", 17: "truncated"}
    expected = []
    law = load_law("joint_pd_gravity")(model, gains)
    reference = Controller(law)
    held = None
    for k in range(steps):
        t = k * PERIOD
        q = np.array([0.1, 0.0, 0.0]) + 0.002 * k
        qd = np.array([0.5, 0.01, -0.2])
        state_pub.publish(C.joint_state(t, model.joint_names, q, qd, np.zeros(3)))
        p, v, a = ref_at(k)
        if k in bad:
            msg = JointTrajectory() if bad[k] == "empty" else C.joint_reference(t, model.joint_names, p, v, a)
            msg.header.stamp = C.stamp(t)
            if bad[k] == "size":
                msg.points[0].positions = [0.1, 0.2]
            elif bad[k] == "nan":
                msg.points[0].velocities = [0.0, math.nan, 0.0]
            elif bad[k] == "inf":
                msg.points[0].accelerations = [math.inf, 0.0, 0.0]
            if bad[k] == "truncated":  # serialised bytes cut inside the positions: only the stamp is readable
                ref_pub.publish(W.JointReferenceBytes(model.joint_names)(t, p, v, a)[:80])
            else:
                ref_pub.publish(msg)
        else:
            held = (p, v, a)
            ref_pub.publish(C.joint_reference(t, model.joint_names, p, v, a))
        expected.append(reference.step(t / 1e9, State(q, qd), References(joint=held), None))
    ros.wait_for(ros.got(T.EFFORT_COMMAND, steps), timeout=60)
    assert ros.stop_all() == {"joint_pd_gravity": 0}, ros.tails()

    got = {C.stamp_ns(m.header.stamp) // PERIOD: np.array(m.effort) for m in ros.messages[T.EFFORT_COMMAND]}
    assert sorted(got) == list(range(steps)), "the controller skipped a step"
    for k in range(steps):
        np.testing.assert_array_equal(got[k], expected[k], err_msg=f"step {k}")
    summary = ctrl.summary()
    assert summary["refused_inputs"] == 5 and summary["refused_by_input"] == {"joint reference": 5}
    assert summary["published"][T.CONTROLLER_DIAGNOSTICS] == 5  # one counter update per refusal, on a topic
    log = ctrl.output()
    assert "joint reference refused at t = 0.005 s: expected 3 finite positions, velocities and accelerations, " \
           "got [[0.1, 0.2]," in log, log
    assert "joint reference refused at t = 0.008 s" in log and "nan" in log
    assert "joint reference refused at t = 0.012 s: no trajectory point" in log, log
    assert "joint reference refused at t = 0.015 s" in log and "inf" in log
    assert "joint reference refused at t = 0.017 s: JointTrajectory CDR: malformed" in log, log
    assert "Traceback" not in log


@pytest.mark.ros
def test_unreachable_cartesian_target_is_refused_at_start_naming_the_reference_and_the_time(ros):
    start = load_robot("rpr").fk(np.zeros(3))[:3, 3]
    ref = yaml.safe_dump({"type": "quintic", "start": start.tolist(), "goal": [1.5, 0.0, 0.5], "duration": 2.0},
                         default_flow_style=True).strip()
    proc = ros.run("trajectory", {"cartesian_reference": ref, "duration": 3.0}, summary=False)
    assert proc.returncode == EXIT_BAD_INPUT, proc.tail()
    (line,) = error_lines(proc.output())
    assert line.startswith("trajectory: error: ") and "'cartesian_reference'" in line, line
    assert "reference unreachable at t = 0.74 s" in line and "outside the workspace" in line, line
    assert "Traceback" not in proc.output()


# --- config files ------------------------------------------------------------------------------------
def demo_text() -> str:
    return (config_dir() / "scenarios" / "demo.yaml").read_text()


SCENARIO_CASES = [
    # id, edit of demo.yaml, words the error line must hold (besides the file)
    ("broken_yaml", lambda s: s.replace("duration: 5.0", "duration: [5.0,"), ["invalid YAML at line", "column"]),
    ("unknown_key", lambda s: s + "colour: red\n", ["key 'colour'", "unknown key", "known keys here", "duration"]),
    ("wrong_type", lambda s: s.replace("substeps: 1", "substeps: 1.5"),
     ["key 'physics.substeps'", "expected an integer, got 1.5"]),
    ("out_of_range", lambda s: s.replace("dt: 0.001", "dt: 5.0"), ["key 'physics.dt'", "expected a number <= 0.1"]),
    ("wrong_length", lambda s: s.replace("initial: {q: [0.0, 0.0, 0.0]}", "initial: {q: [0.0, 0.0]}"),
     ["key 'initial.q'", "expected 3 numbers, got 2"]),
    ("environment_node_not_a_bool", lambda s: s + "environment: {type: none, node: 1}\n",
     ["key 'environment.node'", "expected true or false, got 1"]),
    ("environment_node_off_with_contact", lambda s: s + "environment: {type: spring_plane, axis: z, side: -1, "
     "position: 0.5, stiffness: 1000, node: false}\n", ["key 'environment.node'", "node: false needs type: none"]),
]


@pytest.mark.ros
@pytest.mark.parametrize(("edit", "words"), [c[1:] for c in SCENARIO_CASES], ids=[c[0] for c in SCENARIO_CASES])
def test_bad_scenario_file_exits_2_naming_file_key_and_form(tmp_path, edit, words):
    path = tmp_path / "bad_scenario.yaml"
    path.write_text(edit(demo_text()))
    r = run_tool("rpr-run", str(path), "--out", str(tmp_path / "out"), "--no-figures", timeout=120)
    assert r.returncode == EXIT_BAD_INPUT, r.stdout + r.stderr
    lines = error_lines(r.stderr)
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"rpr-run: error: {path}: "), lines[0]
    for w in words:
        assert w in lines[0], f"{w!r} not in {lines[0]!r}"
    assert "Traceback" not in r.stderr + r.stdout
    assert not (tmp_path / "out" / "bag").exists(), "nothing may start on a bad scenario"


@pytest.mark.ros
@pytest.mark.parametrize(("edit", "words"), [
    (lambda s: s.replace("mass: 2.0", "mass: -2.0", 1), ["key 'links[0].mass'", "expected a number > 0, got -2"]),
    (lambda s: s.replace("links:", "links: [", 1), ["invalid YAML at line"]),
], ids=["negative_mass", "broken_yaml"])
def test_bad_robot_file_of_a_scenario_exits_2_naming_it(tmp_path, edit, words):
    robot = tmp_path / "robot_edit.yaml"
    robot.write_text(edit((config_dir() / "robots" / "rpr.yaml").read_text()))
    scenario = tmp_path / "s.yaml"
    scenario.write_text(demo_text().replace("robot: rpr", f"robot: {robot}"))
    r = run_tool("rpr-run", str(scenario), "--out", str(tmp_path / "out"), "--no-figures", timeout=120)
    assert r.returncode == EXIT_BAD_INPUT, r.stdout + r.stderr
    (line,) = error_lines(r.stderr)
    assert str(robot) in line, line
    for w in words:
        assert w in line, f"{w!r} not in {line!r}"
    assert "Traceback" not in r.stderr + r.stdout


PARAMS_CASES = [
    ("broken_yaml", "plant:\n  ros__parameters:\n    dt: [0.001,\n", ["invalid YAML at line 4"]),
    ("unknown_key", "plant:\n  ros__parameters:\n    dtt: 0.001\n", ["unknown parameter 'dtt'", "(known: ", "dt,"]),
    ("wrong_type", "plant:\n  ros__parameters:\n    dt: fast\n", ["parameter 'dt'", "expected double in [1e-06, 0.1]"]),
    ("out_of_range", "plant:\n  ros__parameters:\n    dt: 5.0\n",
     ["parameter 'dt'", "out of range", "expected double in [1e-06, 0.1]"]),
    ("not_a_mapping", "- dt\n- 0.001\n", ["the top level must be a mapping"]),
]


@pytest.mark.ros
@pytest.mark.parametrize(("text", "words"), [c[1:] for c in PARAMS_CASES], ids=[c[0] for c in PARAMS_CASES])
def test_bad_params_file_exits_2_naming_file_key_and_form(ros, text, words):
    path = ros.dir / "bad_params.yaml"
    path.write_text(text)
    proc = ros.run("plant", args=["--ros-args", "--params-file", str(path)], name="plant_badfile", summary=False)
    assert proc.returncode == EXIT_BAD_INPUT, proc.tail()
    out = proc.output()
    (line,) = error_lines(out)
    assert line.startswith("plant: error: ") and str(path) in line, line
    for w in words:
        assert w in line, f"{w!r} not in {line!r}"
    assert "Traceback" not in out


# --- divergence ----------------------------------------------------------------------------------------
@pytest.mark.ros
def test_diverging_loop_stops_the_run_naming_step_and_state_and_keeps_the_bag(tmp_path):
    """Joint 3 under a derivative gain beyond the discrete-time stability limit: with the torque held over
    T = 1 ms, q̇₃ ← (1 − K_D T / B₃₃) q̇₃ per step, unstable once K_D > 2 B₃₃ / T ≈ 10.4 N m s/rad
    (B₃₃ = 5.2e-3 kg m²). K_D = 11.5 gives |factor| = 1.2: from q̇₃ = 1e-3 rad/s, the velocity passes the
    integrator's bound (1e3) after about 75 steps. The effort limits are lifted (a robot YAML edited to
    1e6) so that saturation does not tame it."""
    model = load_robot("rpr")
    b33 = model.mass_matrix(np.zeros(3))[2, 2]
    kd3 = 11.5
    assert abs(1 - kd3 * 1e-3 / b33) > 1.0
    robot = tmp_path / "rpr_unlimited.yaml"
    robot.write_text((config_dir() / "robots" / "rpr.yaml").read_text().replace(
        "effort_limit: [60.0, 150.0, 20.0]", "effort_limit: [1.0e6, 1.0e6, 1.0e6]"))
    scenario = write_yaml(tmp_path / "diverge.yaml", {
        "description": "a closed loop made unstable on purpose", "robot": str(robot), "duration": 1.0,
        "initial": {"q": [0.0, 0.0, 0.0], "qd": [0.0, 0.0, 0.001]},
        "reference": {"joint": {"type": "setpoint", "value": [0.0, 0.0, 0.0]}},
        "controller": {"scheme": "joint_pd_gravity", "params": {
            "KP": [400, 2000, 0], "KD": [40, 120, kd3], "velocity_feedback": "q_dot"}}})
    out = tmp_path / "run"
    r = run_tool("rpr-run", str(scenario), "--out", str(out), "--no-figures", timeout=180)
    text = r.stdout + r.stderr
    assert r.returncode == EXIT_FAILED, text
    assert "Traceback" not in text
    (line, *_) = error_lines(r.stderr)
    assert line.startswith("rpr-run: error: diverge: "), line
    assert "the simulation diverged (control step" in r.stderr and "q = [" in r.stderr and "qd = [" in r.stderr
    plant = yaml.safe_load((out / "summaries" / "plant.json").read_text())
    assert plant["failure"].startswith("the simulation diverged (control step ")
    k_fail = plant["steps"]
    assert f"(control step {k_fail} -> {k_fail + 1})" in plant["failure"]
    assert 20 < k_fail < 1000

    # the bag up to the failure: closed, readable, every state the plant published, all finite
    bag = out / "bag"
    counts = metadata_counts(bag)
    for topic, n in plant["published"].items():  # the recorder got everything the plant published
        assert counts[topic] == n, (topic, counts, plant["published"])
    for topic in (T.CLOCK, T.JOINT_STATES, T.EE_POSE, T.EE_TWIST, T.EE_WRENCH):  # states 0 .. k_fail
        assert counts[topic] == k_fail + 1, (topic, counts)
    data = read_bag(bag, [T.JOINT_STATES, T.EFFORT_COMMAND])
    js = joint_arrays(data[T.JOINT_STATES])
    assert js["t"].tolist() == [k * PERIOD for k in range(k_fail + 1)]
    assert np.all(np.isfinite(js["q"])) and np.all(np.isfinite(js["qd"]))
    assert abs(js["qd"][-1, 2]) > 100 * abs(js["qd"][1, 2]), "the bag does not show the divergence"
    assert len(data[T.EFFORT_COMMAND]) == k_fail + 1
