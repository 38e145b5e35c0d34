"""Realtime mode: the plant steps on the wall clock (zero-order hold). Its summary and /plant/diagnostics
report command latency, deadline misses and stale commands; its watchdog holds the arm safe (g(q) - D qd)
while no command arrives, and lets go once commands resume.

Only sanity bounds on the statistics: this is a shared 2-core machine."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from faultkit import fifo_permitted, placed, refuse_sched_fifo

from rpr_interfaces import topics as T
from rpr_sim.tools.runner import run_scenario

SECONDS = 3.0
STAT_KEYS = ("latency_p50_ms", "latency_p99_ms", "latency_max_ms", "deadline_misses", "stale_commands",
             "max_command_age_ms")


@pytest.mark.ros
def test_realtime_demo_reports_latency_deadline_misses_and_stale_commands(tmp_path, demo_yaml):
    scenario = demo_yaml(tmp_path, SECONDS, name="demo_rt")
    out = tmp_path / "run"
    info = run_scenario(str(scenario), out, "realtime", False, quiet=True, figures=False)
    assert info["mode"] == "realtime" and all(c == 0 for c in info["exit_codes"].values()), info["exit_codes"]
    plant = json.loads((out / "summaries" / "plant.json").read_text())
    assert plant["mode"] == "realtime" and plant["done"] and plant["failure"] is None
    assert_recording_realtime_placement(info, out)
    steps = plant["steps"]
    assert steps == round(SECONDS / 0.001)
    c = plant["counters"]
    print("realtime counters:", json.dumps({k: c[k] for k in (*STAT_KEYS, "safe_hold_steps", "watchdog_trips")}))
    for k in STAT_KEYS:
        assert k in c, f"summaries/plant.json counters lack {k}: {sorted(c)}"
        assert isinstance(c[k], int | float) and math.isfinite(c[k]) and c[k] >= 0, (k, c[k])
    assert 0 < c["latency_p50_ms"] <= c["latency_p99_ms"] <= c["latency_max_ms"]
    assert c["latency_max_ms"] < 10_000.0
    # measured 8-31 % with the machine's load average at 8 (other runs on both cores); a plant that
    # cannot keep the pace at all, or that counts every step after its first slip, is at 100 %
    assert c["deadline_misses"] < 0.5 * steps, f"{c['deadline_misses']} deadline misses in {steps} steps"
    assert c["stale_commands"] <= steps
    assert c["max_command_age_ms"] <= 1000 * plant_watchdog(out) + 1.0  # beyond the timeout: safe hold
    # the same statistics on /plant/diagnostics, in the bag
    from rpr_interfaces.bag import read_bag

    diags = read_bag(out / "bag", [T.PLANT_DIAGNOSTICS])[T.PLANT_DIAGNOSTICS]
    assert len(diags) == steps // 100 + 1
    keys = {kv.key for kv in diags[-1][1].status[0].values}
    assert {"latency_p50_ms", "latency_p99_ms", "deadline_misses", "stale_commands"} <= keys, keys
    # the controller kept the arm on track most of the time: commands did arrive
    assert c["safe_hold_steps"] < 0.5 * steps


@pytest.mark.ros
def test_realtime_without_a_recorder_runs_every_thread_of_the_control_loop_under_sched_fifo_or_says_why_not(
        tmp_path, demo_yaml):
    """rpr-run --mode realtime --no-record (--placement auto): SCHED_FIFO, the plant first; where that is
    refused, each process is named with the reason, and the run goes on unplaced."""
    scenario = demo_yaml(tmp_path, 1.0, name="demo_rt_fifo")
    out = tmp_path / "run"
    info = run_scenario(str(scenario), out, "realtime", False, record=False, quiet=True, figures=False)
    summaries = {p.stem: json.loads(p.read_text()) for p in (out / "summaries").glob("*.json")}
    assert "recorder" not in summaries and summaries["plant"]["done"], sorted(summaries)
    loop = sorted(summaries)
    assert "plant" in loop and len(loop) >= 3, loop
    print("placement:", json.dumps(info["placement"]), json.dumps(info.get("placement_refused")))
    if fifo_permitted():
        assert sorted(info["placement"]) == loop and "placement_refused" not in info, info
        for n in loop:
            assert info["placement"][n]["policy"] == "fifo", info["placement"]
            assert_only_the_control_thread_is_fifo(summaries[n], info["placement"][n]["priority"])
        prio = {n: p["priority"] for n, p in info["placement"].items()}
        assert prio["plant"] > max(p for n, p in prio.items() if n != "plant"), prio
    else:
        assert info["placement"] == {} and sorted(info["placement_refused"]) == loop, info
        assert all("Operation not permitted" in why for why in info["placement_refused"].values()), info
        assert all(s["placement"]["policies"] == ["other"] and not s["realtime"]["fifo"] for s in summaries.values())
    assert summaries["plant"]["counters"]["latency_p50_ms"] > 0  # commands came: the loop ran


@pytest.mark.ros
def test_a_refused_sched_fifo_is_reported_for_each_process_and_the_run_goes_on_unplaced(tmp_path, demo_yaml,
                                                                                       monkeypatch, capsys):
    import errno

    import rpr_sim.tools.runner as runner

    def refuse(pid, placement):
        raise PermissionError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(runner, "place_process", refuse)  # what an unprivileged user gets
    scenario = demo_yaml(tmp_path, 0.5, name="demo_rt_refused")
    out = tmp_path / "run"
    info = run_scenario(str(scenario), out, "realtime", False, record=False, quiet=True, figures=False)
    summaries = {p.stem: json.loads(p.read_text()) for p in (out / "summaries").glob("*.json")}
    assert summaries["plant"]["done"] and info["placement"] == {}, info
    assert sorted(info["placement_refused"]) == sorted(summaries), info
    assert all("'policy': 'fifo'" in why and "Operation not permitted" in why
               for why in info["placement_refused"].values()), info
    assert all(s["placement"]["policies"] == ["other"] and not s["realtime"]["fifo"] for s in summaries.values())
    err = capsys.readouterr().err
    assert err.count("rpr-run: warning: cannot place") == len(summaries), err
    assert json.loads((out / "run.json").read_text())["placement_refused"] == info["placement_refused"]


def assert_recording_realtime_placement(info, out) -> None:
    """Realtime with a recorder, --placement auto, two CPUs or more: the chain (plant, controller) on the
    last CPU under SCHED_FIFO (or, where that is refused, under its fallback SCHED_BATCH, and the refusal
    is named), the environment beside it under SCHED_FIFO (refused: with the chain under SCHED_BATCH),
    the recorder and the trajectory there under the default policy; each node reports it."""
    import os

    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        assert info["placement"] == {}, info
        return
    summaries = {p.stem: json.loads(p.read_text()) for p in (out / "summaries").glob("*.json")}
    fifo = sorted(n for n in summaries if n not in ("recorder", "trajectory"))
    refused = info.get("placement_refused", {})
    print("placement:", json.dumps(info["placement"]), json.dumps(refused))
    for n in fifo:
        policy = "batch" if n in refused else "fifo"
        if n in refused:
            assert "Operation not permitted" in refused[n] and "runs under SCHED_BATCH instead" in refused[n], refused
        where = cpus[:-1] if n == "environment" and n not in refused else [cpus[-1]]
        assert info["placement"][n]["cpus"] == where and info["placement"][n]["policy"] == policy, info
        policies = ["batch"] if n in refused else ["fifo", "other"]  # FIFO: the control step's threads only
        assert placed(summaries[n]) == {"cpus": where, "policies": policies}, (n, summaries[n])
        if n not in refused:
            assert_only_the_control_thread_is_fifo(summaries[n], info["placement"][n]["priority"])
    for n in ("recorder", "trajectory"):
        assert placed(summaries[n]) == {"cpus": cpus[:-1], "policies": ["other"]}, (n, summaries[n])


def assert_only_the_control_thread_is_fifo(summary, priority: int) -> None:
    """The node narrowed rpr-run's SCHED_FIFO to its control step's threads: the one that spins its
    executor (its main thread, named after the process), the executor's own (its timers, started at
    its first spin), and the Fast DDS threads that take its messages off shared memory (dds.shm.<port>).
    Its other DDS threads (dds.asyn, dds.ev, dds.udp, dds.shm.wdog) and the rest are under SCHED_OTHER;
    the progress watchdog armed, did not fire, and was gone by the summary."""
    threads = summary["placement"]["threads"]
    rt = summary["realtime"]
    fifo = {t["tid"] for t in threads if t["policy"] == "fifo"}
    main = threads[0]["tid"]
    receive = {t["tid"] for t in threads if re.fullmatch(r"dds\.shm\.\d+", t["name"])}
    assert rt["fifo"] and rt["scope"] == "step" and rt["control_tid"] == main and len(rt["executor_tids"]) <= 1, rt
    assert receive and set(rt["receive_tids"]) == receive, (rt, threads)
    assert fifo == {main, *rt["executor_tids"], *receive}, threads
    assert all(t["priority"] == priority for t in threads if t["policy"] == "fifo"), threads
    dds = [t for t in threads if t["name"].startswith("dds.") and t["tid"] not in receive]
    assert len(dds) >= 3 and all(t["policy"] == "other" for t in dds), threads
    assert rt["demoted_threads"] >= len(dds), rt
    assert rt["fallbacks"] == 0 and rt["watchdog_priority"] == priority + 1, rt


@pytest.mark.ros
def test_a_refused_sched_fifo_with_a_recorder_runs_the_chain_under_sched_batch_and_says_so(tmp_path, demo_yaml,
                                                                                          monkeypatch, capsys):
    refuse_sched_fifo(monkeypatch)  # what an unprivileged user gets
    scenario = demo_yaml(tmp_path, 0.5, name="demo_rt_rec_refused")
    out = tmp_path / "run"
    info = run_scenario(str(scenario), out, "realtime", False, quiet=True, figures=False)
    assert all(c == 0 for c in info["exit_codes"].values()), info["exit_codes"]
    import os

    if len(os.sched_getaffinity(0)) >= 2:
        chain = sorted(n for n in info["exit_codes"] if n not in ("recorder", "trajectory"))
        assert sorted(info["placement_refused"]) == chain, info
        assert capsys.readouterr().err.count("runs under SCHED_BATCH instead") == len(chain)
    assert_recording_realtime_placement(info, out)


def plant_watchdog(out) -> float:
    import yaml

    return yaml.safe_load((out / "params" / "plant.yaml").read_text())["plant"]["ros__parameters"]["watchdog_timeout"]


def diag_values(msg) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.status[0].values}


@pytest.mark.ros
def test_watchdog_holds_the_arm_safe_without_commands_and_recovers_when_they_resume(ros):
    from rpr_sim.model import load_robot

    model = load_robot("rpr")
    q0 = np.array([0.3, 0.05, -0.4])
    target = q0 + np.array([0.2, 0.0, 0.0])
    silent = ros.publisher(T.EFFORT_COMMAND)  # a controller that never answers: the plant may start
    states = ros.subscribe(T.JOINT_STATES)
    diags = ros.subscribe(T.PLANT_DIAGNOSTICS)
    # a 5 ms control period (5 x 1 ms physics steps) keeps the probe, which follows every state, light.
    # The damping of the safe hold (and the controller's KD) is held over a period: on joint 3
    # (B33 = 0.005 kg m2) h D / B33 must stay below 2, hence 0.5 there (the default 5 is for 1 ms).
    plant = ros.launch("plant", {
        "robot": "rpr", "initial_q": q0.tolist(), "mode": "realtime", "dt": 0.001, "substeps": 5,
        "safe_damping": [5.0, 5.0, 0.5], "watchdog_timeout": 0.1, "diagnostics_every": 20,
        "expected_subscribers": [f"{T.JOINT_STATES}=1", f"{T.PLANT_DIAGNOSTICS}=1"],
    }, ready=[ros.status_is("running"), ros.got(T.JOINT_STATES), ros.matched(silent)])

    def safe_hold() -> int:
        return int(diag_values(diags[-1])["safe_hold_steps"]) if diags else 0

    ros.wait_for(ros.condition("200 steps of safe hold", lambda: safe_hold() >= 200), watch=[plant])
    status = diags[-1].status[0]
    assert status.message == "safe hold" and status.level in (1, b"\x01"), (status.message, status.level)  # WARN
    assert diag_values(diags[-1])["watchdog_trips"] == "0"  # no command ever came: nothing to trip from
    q = np.array([m.position for m in states])
    qd = np.array([m.velocity for m in states])
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd))
    # gravity compensation + damping from rest: the arm stays where it started
    assert np.max(np.abs(q - q0)) < 1e-6 and np.max(np.abs(qd)) < 1e-5, (np.max(np.abs(q - q0)), np.max(np.abs(qd)))
    effort = np.array(states[-1].effort)
    np.testing.assert_allclose(effort, model.gravity(np.array(states[-2].position)), rtol=0, atol=1e-6)

    # now a controller and its reference: commands resume, the safe hold stops growing
    gains = {"KP": [400.0, 2000.0, 4.0], "KD": [40.0, 120.0, 0.4]}
    ros.launch("trajectory", {"robot": "rpr", "duration": 60.0, "use_sim_time": True,
                              "joint_reference": f"{{type: setpoint, value: {target.tolist()}}}"})
    ros.launch("joint_pd_gravity", {"robot": "rpr", "mode": "realtime", "use_sim_time": True, **gains})
    ros.wait_for(ros.log_contains(plant, "commands resumed"))
    ros.wait_for(ros.condition("joint1 near its new setpoint", lambda: abs(states[-1].position[0] - target[0]) < 0.02))
    n0, held0 = len(diags), safe_hold()
    step0 = int(diag_values(diags[-1])["step"])
    ros.wait_for(ros.condition("400 more steps", lambda: int(diag_values(diags[-1])["step"]) >= step0 + 400))
    held1, step1 = safe_hold(), int(diag_values(diags[-1])["step"])
    assert len(diags) > n0
    # commands flow: the safe hold grows by a small fraction at most (a long scheduling hiccup may trip it)
    assert held1 - held0 < 0.25 * (step1 - step0), f"safe hold grew by {held1 - held0} in {step1 - step0} steps"
    assert abs(states[-1].position[1] - q0[1]) < 0.01 and abs(states[-1].position[2] - q0[2]) < 0.05

    codes = ros.stop_all()
    assert codes == {"plant": 0, "trajectory": 0, "joint_pd_gravity": 0}, ros.tails()
    summary = plant.summary()
    c = summary["counters"]
    assert summary["mode"] == "realtime" and c["safe_hold_steps"] >= 200
    for k in STAT_KEYS:
        assert k in c and math.isfinite(c[k]), k
    assert "commands resumed" in plant.output()


@pytest.mark.ros
def test_a_controller_started_into_a_running_realtime_loop_answers_nothing_before_its_subscribers_match(ros):
    """A controller restarted while the plant runs on (realtime) gets states at once, but its first
    commands must reach the recorder too: it answers no state before every expected subscriber of
    /effort_command is matched. Here the probe plays the plant, then the recorder joins late."""
    from sensor_msgs.msg import JointState

    from rpr_interfaces import convert as C
    from rpr_sim.model import load_robot

    model = load_robot("rpr")
    plant_side = ros.subscribe(T.EFFORT_COMMAND)
    state_pub, ref_pub = ros.publisher(T.JOINT_STATES), ros.publisher(T.JOINT_REFERENCE)
    ctrl = ros.launch("joint_pd_gravity", {"robot": "rpr", "mode": "realtime", "ready_timeout": 120.0,
                                           "expected_subscribers": [f"{T.EFFORT_COMMAND}=2"]},
                      ready=[ros.matched(state_pub), ros.matched(ref_pub), ros.publishes(T.EFFORT_COMMAND)])
    q0 = np.array([0.2, 0.05, -0.3])
    k = 0

    def feed(steps: int) -> None:  # the plant's states and the trajectory's reference, 100 Hz
        nonlocal k
        for _ in range(steps):
            t = k * 10_000_000
            ref_pub.publish(C.joint_reference(t, model.joint_names, q0, np.zeros(3), np.zeros(3)))
            state_pub.publish(C.joint_state(t, model.joint_names, q0, np.zeros(3), np.zeros(3)))
            k += 1
            ros.spin(0.01)

    feed(100)
    stamps = joined_late_misses_nothing(ros, ctrl, "joint_pd_gravity", T.EFFORT_COMMAND, JointState, plant_side, feed)
    summary = ctrl.summary()
    assert summary["states_before_ready"] > 0, summary  # the states did arrive, and went unanswered
    assert summary["published"][T.EFFORT_COMMAND] == len(stamps)
    assert "states arrived before every subscriber was matched" in ctrl.output()


@pytest.mark.ros
def test_a_trajectory_node_started_into_a_running_loop_streams_nothing_before_its_subscribers_match(ros):
    """The same for the trajectory node: /clock arrives at once, but no reference goes out before the
    late subscriber (the recorder) is matched, so it misses none."""
    from rosgraph_msgs.msg import Clock
    from trajectory_msgs.msg import JointTrajectory

    controller_side = ros.subscribe(T.JOINT_REFERENCE)
    clock_pub = ros.node.create_publisher(Clock, T.CLOCK, ros.qos())
    traj = ros.launch("trajectory", {"robot": "rpr", "duration": 60.0, "ready_timeout": 120.0,
                                     "joint_reference": "{type: setpoint, value: [0.1, 0.05, 0.2]}",
                                     "expected_subscribers": [f"{T.JOINT_REFERENCE}=2"]},
                      ready=[ros.matched(clock_pub), ros.publishes(T.JOINT_REFERENCE)])
    k = 0

    def tick(n: int) -> None:
        nonlocal k
        for _ in range(n):
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(k * 10_000_000, 1_000_000_000)
            clock_pub.publish(msg)
            k += 1
            ros.spin(0.01)

    tick(100)
    joined_late_misses_nothing(ros, traj, "trajectory", T.JOINT_REFERENCE, JointTrajectory, controller_side, tick)
    assert traj.summary()["clocks_before_ready"] > 0


def joined_late_misses_nothing(ros, proc, name: str, topic: str, msg_type, first: list, feed) -> list[int]:
    """``first`` (subscribed before ``name`` started) got nothing while ``name`` waits for a second
    subscriber; subscribe that one late (the recorder), feed until 50 messages: both got the same
    stamps. Stops the node; returns the stamps."""
    from rpr_interfaces import convert as C

    assert first == [], f"{name} published on {topic} before its second subscriber was matched"
    assert name not in ros.ready_nodes
    late: list = []
    ros.node.create_subscription(msg_type, topic, late.append, ros.qos())
    ros.wait_for(ros.node_ready(name), watch=[proc])
    while len(first) < 50:
        feed(10)
    ros.spin(0.5)
    assert ros.stop_all() == {name: 0}, ros.tails()
    stamps = [[C.stamp_ns(m.header.stamp) for m in side] for side in (first, late)]
    assert stamps[0] and stamps[0] == stamps[1], f"the late subscriber missed messages on {topic}"
    return stamps[0]
