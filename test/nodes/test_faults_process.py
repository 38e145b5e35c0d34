"""Dying, frozen and missing processes, and signals, on the real node graph.

- the controller SIGKILLed in realtime mode: the plant's watchdog holds the arm (g(q) − D q̇) within its
  timeout; a restarted controller resumes the loop with a torque jump within the bound derived below;
- lockstep: a peer that never starts is named after ready_timeout, a peer that freezes is named after
  lockstep_timeout, a peer that dies is named by rpr-run; nothing hangs;
- the recorder SIGKILLed: rpr-bag-recover rebuilds the bag up to the last flushed chunk (rosbags reads it);
- rpr-run gets Ctrl-C: every child is stopped (checked in /proc), the bag is closed and complete;
- two rpr-run at once, each in its own ROS_DOMAIN_ID: each bag holds exactly its own run.

The resumption bound (PD + gravity, eq 3.1, ``velocity_feedback: error_rate``). During the safe hold the
plant applies τ_s = g(q) − D q̇. The first command of the restarted controller answers a state k_c:
τ_r = g(q_c) + K_P (q_d − q_c) + K_D (q̇_d − q̇_c), saturated. Against the last safe torque, at state k_s:

    |τ_r − τ_s| ≤ K_P |q̃_c| + K_D |q̇_d − q̇_c| + D |q̇_s| + |g(q_c) − g(q_s)|      (per joint)

and never more than 2 τ_max (both are saturated). Every term is known at resumption: the jump is what
the law asks for the current error, plus what the hold's damping was doing; no stale command, integral
or estimate adds to it. The test evaluates the right side from the bag and checks the applied torques.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from faultkit import (
    Cond,
    alive,
    descendants,
    diagnostic_values,
    joint_arrays,
    kill_tree,
    launch_graph,
    mcap_complete_counts,
    metadata_counts,
    processes_mentioning,
    read_bag,
    run_tool,
    safe_torque,
    start_tool,
    wait_until,
)

from rpr_interfaces import topics as T
from rpr_sim.model import load_robot
from rpr_sim.tools.cli import EXIT_FAILED, EXIT_INTERRUPTED
from rpr_sim.tools.runner import verify_no_loss

PERIOD = 1_000_000
STEP_TOPICS = (T.CLOCK, T.JOINT_STATES, T.EE_POSE, T.EE_TWIST, T.EE_WRENCH)


def error_lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ": error: " in ln]


# --- realtime: controller SIGKILL, watchdog, restart -------------------------------------------------
# 200 Hz control (1 ms physics, 5 substeps): a realtime Python graph keeps up with it on a shared 2-core machine.
# Soft gains, because realtime adds the (variable) transport delay to the loop. Joint 3 (B33 = 5.2e-3 kg m^2)
# needs K_D T / B33 < 2 for a torque held over T = 5 ms: K_D3 < 2.1, and the same for the safe hold's D3.
RT_PERIOD = 5_000_000
GAINS = {"KP": [20.0, 200.0, 0.5], "KD": [4.0, 40.0, 0.2], "gravity_compensation": True,
         "velocity_feedback": "error_rate"}
SAFE_DAMPING = [5.0, 5.0, 1.0]
WATCHDOG = 0.2  # s: 40 control periods


@pytest.mark.ros
@pytest.mark.slow
def test_controller_sigkill_in_realtime_watchdog_holds_the_arm_and_a_restart_resumes_within_the_bound(
        ros, demo_yaml):
    model = load_robot("rpr")
    damping = np.array(SAFE_DAMPING)
    limit = model.effort_limit
    path = demo_yaml(ros.dir, 120.0, name="realtime_kill", mode="realtime",
                     physics={"dt": 0.001, "substeps": 5, "integrator": "rk4"}, initial={"q": [0.2, 0.05, -0.3]},
                     reference={"joint": {"type": "sum_of_sines", "offset": [0.2, 0.05, -0.3],
                                          "amplitude": [0.05, 0.01, 0.05], "frequency_hz": [0.05, 0.05, 0.05]}},
                     controller={"scheme": "joint_pd_gravity", "params": GAINS},
                     plant={"watchdog_timeout": WATCHDOG, "safe_damping": SAFE_DAMPING})
    diags: list[tuple[float, str, dict]] = []  # (arrival, status message, values)
    ros.subscribe(T.PLANT_DIAGNOSTICS, callback=lambda m: diags.append(
        (time.monotonic(), m.status[0].message, diagnostic_values(m))))
    _sc, procs = launch_graph(ros, path, "realtime", overrides={"plant": {"duration": 0.0, "diagnostics_every": 4}})
    ctrl = procs["joint_pd_gravity"]

    def fed_since(t0: float) -> bool:  # a diagnostics message after t0 that is not a safe hold
        return any(t > t0 and msg == "running" for t, msg, _ in diags)

    ros.wait_for([ros.status_is("running"), Cond("400 steps", lambda: diags and int(diags[-1][2]["step"]) >= 400),
                  Cond("the loop fed by the controller", lambda: fed_since(0.0))], timeout=120)
    t_kill = time.monotonic()
    os.kill(ctrl.pid, signal.SIGKILL)
    ctrl.popen.wait(10)
    ros.wait_for(Cond("a safe-hold diagnostics message after the kill",
                      lambda: any(t > t_kill and msg == "safe hold" for t, msg, _ in diags)),
                 timeout=10, watch=[procs["plant"]])
    t_detect = next(t for t, msg, _ in diags if t > t_kill and msg == "safe hold")
    ros.spin(1.0)  # let the hold go on for a while

    restarted = ros.launch("joint_pd_gravity", {**ctrl_params(ros), "summary_file": str(ros.dir / "restarted.json")},
                           name="joint_pd_gravity_restarted")
    t_restart = time.monotonic()
    ros.wait_for(Cond("commands resumed", lambda: fed_since(t_restart)), timeout=60,
                 watch=[procs["plant"], restarted])
    ros.spin(0.5)
    codes = ros.stop_all()
    assert codes.pop("joint_pd_gravity") == -signal.SIGKILL
    assert set(codes.values()) == {0}, ros.tails()
    summary = procs["plant"].summary()
    assert summary["failure"] is None
    assert summary["counters"]["watchdog_trips"] >= 1

    # --- the bag: commands, applied torques, states --------------------------------------------------
    bag = read_bag(ros.dir / "run" / "bag", [T.JOINT_STATES, T.EFFORT_COMMAND, T.JOINT_REFERENCE])
    js = joint_arrays(bag[T.JOINT_STATES])
    ks = js["t"] // RT_PERIOD
    assert ks.tolist() == list(range(len(ks))), "the realtime plant skipped or repeated a step"
    cmd_steps = np.array(sorted(t // RT_PERIOD for t, _ in bag[T.EFFORT_COMMAND]))
    gap = int(np.argmax(np.diff(cmd_steps)))
    k_last, k_new = int(cmd_steps[gap]), int(cmd_steps[gap + 1])  # last of the killed, first of the restarted
    applied = js["effort"][1:]  # applied[k]: the torque held over step k
    safe = np.array([safe_torque(model, js["q"][k], js["qd"][k], damping, limit) for k in range(len(applied))])
    is_safe = np.all(np.abs(applied - safe) <= 1e-9, axis=1)
    k_trip = k_last + int(np.argmax(is_safe[k_last:]))
    timeout_steps = round(WATCHDOG * 1e9 / RT_PERIOD)
    assert is_safe[k_trip], "the watchdog never applied the safe hold"
    # the newest command the plant held at the trip: the bag's last one, give or take one, since a writer
    # SIGKILLed mid-publish can reach one reader and not the other (seen in CI: the safe hold 42 periods
    # after the bag's last command, 41 after the plant's)
    k_held = int(summary["counters"]["watchdog_command_step"])
    assert abs(k_held - k_last) <= 1, (k_last, k_held)
    assert k_trip - k_held == timeout_steps + 1, (k_held, k_trip)  # one period past the timeout, in sim time
    k_resume = k_trip + int(np.argmax(~is_safe[k_trip:]))
    assert k_resume > k_trip and k_resume >= k_new, (k_trip, k_resume, k_new)
    assert np.all(is_safe[k_trip:k_resume]), "the hold was interrupted before the restart"
    hold = slice(k_trip, k_resume + 1)
    assert np.all(np.isfinite(js["q"][hold])) and np.all(np.isfinite(js["qd"][hold]))
    drift = np.max(np.abs(js["q"][hold] - js["q"][k_trip]), axis=0)
    assert np.all(drift < [0.02, 0.01, 0.02]), f"the arm moved during the safe hold: {drift}"

    # --- the torque jump at resumption against the bound of the module docstring -------------------
    tau_r, tau_s = applied[k_resume], applied[k_resume - 1]
    new_cmds = {t // RT_PERIOD: np.array(m.effort) for t, m in bag[T.EFFORT_COMMAND] if t // RT_PERIOD >= k_new}
    k_c = next(k for k, tau in sorted(new_cmds.items()) if np.array_equal(tau, tau_r))
    ref = {t // RT_PERIOD: m.points[0] for t, m in bag[T.JOINT_REFERENCE]}
    q_c, qd_c, q_s, qd_s = js["q"][k_c], js["qd"][k_c], js["q"][k_resume - 1], js["qd"][k_resume - 1]
    # in realtime the trajectory streams on its own wall clock: the reference the controller held for
    # state k_c is the one of step k_c or of a neighbour (seen in CI: 1.5e-5 N m over ref[k_c]'s bound)
    bounds = []
    for k_r in (k for k in (k_c - 1, k_c, k_c + 1) if k in ref):
        e = np.array(ref[k_r].positions) - q_c
        e_rate = np.array(ref[k_r].velocities) - qd_c
        bounds.append(np.array(GAINS["KP"]) * np.abs(e) + np.array(GAINS["KD"]) * np.abs(e_rate)
                      + damping * np.abs(qd_s) + np.abs(model.gravity(q_c) - model.gravity(q_s)))
    bound = np.minimum(np.max(bounds, axis=0), 2 * limit)
    jump = np.abs(tau_r - tau_s)
    assert np.all(jump <= bound + 1e-9), f"jump {jump} over the bound {bound}"
    # the rest of the run is the restarted controller's commands, held
    assert not np.any(is_safe[k_resume:k_resume + 50])
    detect_ms = (t_detect - t_kill) * 1e3
    delay_ms = summary["counters"]["watchdog_delay_ms"]  # the plant's own wall clock: last command -> hold
    print(f"\nwatchdog: killed after command step {k_last} (the plant held {k_held}), safe hold from step "
          f"{k_trip} ({(k_trip - k_held) * RT_PERIOD / 1e6:.0f} ms of sim time, timeout {WATCHDOG * 1e3:.0f} ms), "
          f"{delay_ms:.0f} ms (wall) after the last command on the plant's clock; seen by the probe on "
          f"/plant/diagnostics {detect_ms:.0f} ms after the SIGKILL; drift in hold {drift}; "
          f"resumed at step {k_resume} (command of state {k_c}): jump {jump} <= bound {bound}")
    assert 0 < delay_ms < WATCHDOG * 1e3 + 500, f"safe hold {delay_ms:.0f} ms after the last command"
    # the probe's callback times include its own lag (it spins a Python executor on a loaded machine): a
    # liveness bound only, the timing itself is the plant's figure above
    assert detect_ms < 5000, f"safe hold seen {detect_ms:.0f} ms after the kill"


def ctrl_params(ros) -> dict:
    """The killed controller's parameters, from the params file the fixture wrote for it."""
    data = yaml.safe_load((ros.dir / "params" / "joint_pd_gravity.yaml").read_text())
    params = data["joint_pd_gravity"]["ros__parameters"]
    params.pop("summary_file", None)
    return params


# --- lockstep: missing, frozen, dying peers ----------------------------------------------------------
@pytest.mark.ros
def test_lockstep_graph_without_its_controller_fails_naming_it_and_nothing_hangs(ros, demo_yaml):
    path = demo_yaml(ros.dir, 1.0)
    timeout = 3.0
    t0 = time.monotonic()
    _sc, procs = launch_graph(ros, path, "lockstep", skip=["joint_pd_gravity"],
                              overrides={n: {"ready_timeout": timeout} for n in ("plant", "trajectory", "recorder")})
    for p in procs.values():  # every node gives up by itself
        p.wait(timeout + 40)
    elapsed = time.monotonic() - t0
    plant = procs["plant"]
    assert plant.returncode == EXIT_FAILED, plant.tail()
    (line,) = error_lines(plant.output())
    assert line.startswith(f"plant: error: plant: peers missing after {timeout:g} s: "), line
    assert f"{T.EFFORT_COMMAND} has no publisher" in line and "not ready: " in line and "joint_pd_gravity" in line
    assert "running" not in ros.status
    for name in ("trajectory", "recorder"):
        assert procs[name].returncode == EXIT_FAILED, procs[name].tail()
        assert "peers missing after" in procs[name].output()
    assert elapsed < timeout + 40
    assert "Traceback" not in "".join(p.output() for p in procs.values())


@pytest.mark.ros
def test_lockstep_peer_that_freezes_mid_run_is_named_after_lockstep_timeout(ros, demo_yaml):
    path = demo_yaml(ros.dir, 5.0)
    stall = 1.5
    _sc, procs = launch_graph(ros, path, "lockstep", overrides={"plant": {"lockstep_timeout": stall}})
    ros.subscribe(T.JOINT_STATES)
    ctrl = procs["joint_pd_gravity"]
    try:
        ros.wait_for([ros.status_is("running"), ros.got(T.JOINT_STATES, 200)], timeout=120)
        os.kill(ctrl.pid, signal.SIGSTOP)
        t_stop = time.monotonic()
        ros.wait_for(Cond("the plant's failed status", lambda: any(s.startswith("failed: ") for s in ros.status)),
                     timeout=stall + 30, watch=[])
        waited = time.monotonic() - t_stop
        procs["plant"].wait(30)
    finally:
        os.kill(ctrl.pid, signal.SIGCONT)
    plant = procs["plant"]
    assert plant.returncode == EXIT_FAILED, plant.tail()
    (line,) = error_lines(plant.output())
    assert "lockstep stalled at step " in line and " s): no input for " in line, line
    assert f"on {T.EFFORT_COMMAND} (publishers: joint_pd_gravity)" in line, line
    assert any(s.startswith("failed: lockstep stalled") for s in ros.status), ros.status
    assert stall <= waited < stall + 30
    summary = plant.summary()
    assert summary["failure"].startswith("lockstep stalled at step ") and not summary["done"]


def rpr_run_stepping(tmp_path: Path, scenario: Path, *args: str) -> tuple[subprocess.Popen, Path, Path]:
    """Start `rpr-run <scenario> [args]` (no figures) and return (process, out dir, log) once its plant
    steps; on a failure to get there the process tree is killed."""
    out, log = tmp_path / "run", tmp_path / "rpr-run.log"
    run = start_tool("rpr-run", str(scenario), "--out", str(out), "--no-figures", *args, log=log)
    plant_log = out / "logs" / "plant.log"
    try:
        wait_until("the plant running", lambda: plant_log.exists() and "lockstep: robot" in plant_log.read_text(),
                   timeout=120, watch=run, log=log)
    except BaseException:
        kill_tree(run, descendants(run.pid))
        raise
    return run, out, log


@pytest.mark.ros
def test_rpr_run_names_a_peer_killed_mid_run_and_stops_the_rest(tmp_path, demo_yaml):
    path = demo_yaml(tmp_path, 10.0, name="kill_mid_run")
    run, out, log = rpr_run_stepping(tmp_path, path)
    children: dict[int, str] = {}
    try:
        children = descendants(run.pid)
        (victim,) = [p for p, cmd in children.items() if "joint_pd_gravity" in cmd]
        os.kill(victim, signal.SIGKILL)
        code = run.wait(60)
    finally:
        kill_tree(run, children)
    text = log.read_text()
    assert code == EXIT_FAILED, text
    assert "rpr-run: error: kill_mid_run: node joint_pd_gravity exited with code -9 before the run was done" in text
    assert "Traceback" not in text
    assert alive(children) == {}, f"left running: {alive(children)}"
    counts = metadata_counts(out / "bag")  # the recorder closed the bag
    assert 0 < counts[T.JOINT_STATES] < 10001


# --- recorder SIGKILL and rpr-bag-recover ------------------------------------------------------------
def recorder_killed_graph(ros, demo_yaml, duration: float, *, kill_when, settle=None):
    """A lockstep demo whose recorder is SIGKILLed when ``kill_when(states, arrivals)`` holds (and, with
    ``settle``, once ``settle(procs)`` returns); returns the probe's joint states (all of them: the plant
    waits for the probe too) with their arrival times, the time of the kill and the node processes."""
    from rpr_sim.tools.runner import graph_spec
    from rpr_sim.tools.scenario import load_scenario

    path = demo_yaml(ros.dir, duration)
    arrivals: list[float] = []
    states = ros.subscribe(T.JOINT_STATES, callback=lambda m: arrivals.append(time.monotonic()))
    plant = next(n for n in graph_spec(load_scenario(path), ros.dir / "run", "lockstep") if n.name == "plant")
    expected = [f"{t}={int(n) + 1}" if t == T.JOINT_STATES else f"{t}={n}"
                for t, _, n in (e.partition("=") for e in plant.params["expected_subscribers"])]
    _sc, procs = launch_graph(ros, path, "lockstep", overrides={"recorder": {"flush_period": 0.2},
                                                                 "plant": {"expected_subscribers": expected}})
    ros.wait_for([Cond("the plant started", lambda: "running" in ros.status),
                  Cond("the moment to kill", lambda: kill_when(states, arrivals))], timeout=180)
    if settle is not None:
        settle(procs)
    t_kill = time.monotonic()
    os.kill(procs["recorder"].pid, signal.SIGKILL)
    procs["recorder"].popen.wait(10)
    return states, arrivals, t_kill, procs


def recover(ros) -> tuple[dict, str]:
    bag = ros.dir / "run" / "bag"
    assert not (bag / "metadata.yaml").exists(), "the recorder was killed: no metadata.yaml"
    r = run_tool("rpr-bag-recover", str(bag), "--out", str(ros.dir / "recovered"), timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    return read_bag(ros.dir / "recovered"), r.stdout


@pytest.mark.ros
def test_recorder_sigkill_after_the_last_flush_loses_nothing_with_rpr_bag_recover(ros, demo_yaml):
    """Killed after its last flush: the run is done, the producers have stopped (each waits until the
    recorder acknowledged what it published) and the flushed chunks hold every message they report. A
    fixed delay after 'done' was not enough under load: Fast DDS repairs a reader that fell behind only
    on its 3 s heartbeat (the recorder once had 231 of 1001 references 1 s after its file stopped growing)."""
    bag_file = ros.dir / "run" / "bag" / "bag_0.mcap"
    published: dict[str, int] = {}  # topic -> messages the producers report, once they have stopped

    def settle(procs) -> None:
        for p in procs.values():
            if p.name != "recorder":
                assert p.stop() == 0, p.tail()
                for topic, n in p.summary()["published"].items():
                    published[topic] = published.get(topic, 0) + n
        checked = {"at": 0.0, "ok": False}

        def all_on_disk() -> bool:  # the file is parsed at most every 0.1 s
            if time.monotonic() - checked["at"] >= 0.1:
                checked["at"] = time.monotonic()
                on_disk = mcap_complete_counts(bag_file)
                checked["ok"] = all(on_disk.get(t, 0) >= n for t, n in published.items())
            return checked["ok"]

        ros.wait_for([Cond("every reported message in the flushed chunks", all_on_disk),
                      Cond("every state at the probe", lambda: len(ros.messages[T.JOINT_STATES]) >= 1001)],
                     timeout=60, watch=[procs["recorder"]])

    states, _arrivals, _t_kill, _procs = recorder_killed_graph(ros, demo_yaml, 1.0,
                                                               kill_when=lambda *_: "done" in ros.status,
                                                               settle=settle)
    codes = ros.stop_all()
    assert codes.pop("recorder") == -signal.SIGKILL and set(codes.values()) == {0}, ros.tails()
    data, stdout = recover(ros)
    recovered = {t: len(m) for t, m in data.items()}
    assert set(STEP_TOPICS) <= set(recovered)
    for topic, n in published.items():
        assert recovered.get(topic, n) == n, (topic, recovered.get(topic), n)
    assert recovered[T.JOINT_STATES] == 1001 and f"recovered {sum(recovered.values())} messages" in stdout
    js = joint_arrays(data[T.JOINT_STATES])
    np.testing.assert_array_equal(js["q"], [m.position for m in states])


@pytest.mark.ros
def test_recorder_sigkill_mid_run_rpr_bag_recover_keeps_everything_up_to_the_last_flushed_chunk(ros, demo_yaml):
    def when(states, arrivals) -> bool:  # 2 s into the run (10 flush periods), whatever the machine's speed
        return len(states) >= 400 and time.monotonic() - arrivals[0] > 2.0

    states, arrivals, t_kill, procs = recorder_killed_graph(ros, demo_yaml, 5.0, kill_when=when)
    assert "done" not in ros.status, "killed too late to be mid-run"
    ros.wait_for(ros.status_is("done"), timeout=120, watch=[procs["plant"]])  # the run goes on without it
    codes = ros.stop_all()
    assert codes.pop("recorder") == -signal.SIGKILL and set(codes.values()) == {0}, ros.tails()
    on_disk = mcap_complete_counts(ros.dir / "run" / "bag" / "bag_0.mcap")  # an independent reader
    data, _ = recover(ros)
    assert {t: len(m) for t, m in data.items() if m} == {t: n for t, n in on_disk.items() if n}
    js = joint_arrays(data[T.JOINT_STATES])
    n = len(js["t"])
    assert js["t"].tolist() == [k * PERIOD for k in range(n)], "not a gap-free prefix of the run"
    np.testing.assert_array_equal(js["q"], [m.position for m in states[:n]])
    old = sum(1 for a in arrivals if a < t_kill - 1.0)  # seen by the probe > 5 flush periods before the kill
    at_kill = sum(1 for a in arrivals if a <= t_kill)
    # the probe may lag the recorder by hundreds of states on a loaded machine, so the upper bound is the
    # run itself: the plant was not done at the kill, and nothing after the kill can be in the bag
    total = len(states)
    assert 0 < old <= n < total, (old, n, at_kill, total)
    for topic in (T.CLOCK, T.EE_POSE, T.EFFORT_COMMAND, T.JOINT_REFERENCE):  # the other topics: gap-free too
        stamps = [t for t, _ in data[topic]]
        assert stamps and stamps == [k * PERIOD for k in range(len(stamps))], topic
        assert len(stamps) < total, (topic, len(stamps), total)
    print(f"\nrecorder SIGKILL at state {at_kill}: {n} states recovered ({old} were older than 1 s)")


# --- rpr-run and Ctrl-C ------------------------------------------------------------------------------
@pytest.mark.ros
def test_ctrl_c_on_rpr_run_stops_every_child_and_keeps_a_complete_bag(tmp_path, demo_yaml):
    path = demo_yaml(tmp_path, 20.0, name="interrupted")
    run, out, log = rpr_run_stepping(tmp_path, path)
    children: dict[int, str] = {}
    try:
        time.sleep(1.0)  # let it record for a while
        children = descendants(run.pid)
        for name in ("plant", "recorder", "trajectory", "controller"):  # every law runs in the controller node
            assert any(f"bin/{name} " in cmd for cmd in children.values()), (name, children)
        os.killpg(run.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: SIGINT to the foreground group
        code = run.wait(90)
    finally:
        kill_tree(run, children)
    text = log.read_text()
    assert code == EXIT_INTERRUPTED, text
    assert "rpr-run: interrupted" in text and "Traceback" not in text
    assert alive(children) == {}, f"left running: {alive(children)}"
    assert processes_mentioning(str(out)) == {}
    # what was recorded is kept: the bag is closed and holds every message the nodes published
    summaries = {p.stem: yaml.safe_load(p.read_text()) for p in (out / "summaries").glob("*.json")}
    assert {"plant", "recorder", "trajectory", "joint_pd_gravity"} <= set(summaries)
    counts = verify_no_loss(out / "bag", summaries)
    steps = summaries["plant"]["steps"]
    assert 0 < steps < 20000 and counts[T.JOINT_STATES] == steps + 1
    js = joint_arrays(read_bag(out / "bag", [T.JOINT_STATES])[T.JOINT_STATES])
    assert js["t"].tolist() == [k * PERIOD for k in range(steps + 1)]


# --- two runs at once --------------------------------------------------------------------------------
@pytest.mark.ros
@pytest.mark.slow
def test_two_runs_at_once_in_their_own_domains_do_not_cross_talk(tmp_path, demo_yaml):
    runs = {"left": (0.8, [0.1, 0.0, 0.0]), "right": (1.2, [-0.2, 0.1, 0.3])}
    paths = {n: demo_yaml(tmp_path, d, name=f"parallel_{n}", initial={"q": q}) for n, (d, q) in runs.items()}
    procs = {n: start_tool("rpr-run", str(p), "--out", str(tmp_path / n), "--no-figures",
                           log=tmp_path / f"{n}.log") for n, p in paths.items()}
    try:
        codes = {n: p.wait(300) for n, p in procs.items()}
    finally:
        for p in procs.values():
            kill_tree(p)
    assert codes == {"left": 0, "right": 0}, {n: (tmp_path / f"{n}.log").read_text()[-2000:] for n in runs}
    domains = {n: yaml.safe_load((tmp_path / n / "run.json").read_text())["domain_id"] for n in runs}
    assert domains["left"] != domains["right"]
    for n, (duration, q0) in runs.items():
        steps = round(duration * 1000)
        counts = metadata_counts(tmp_path / n / "bag")
        for topic in STEP_TOPICS:  # the plant's: states 0 .. steps
            assert counts[topic] == steps + 1, (n, topic, counts[topic])
        for topic in (T.JOINT_REFERENCE, T.EFFORT_COMMAND, T.CONTROLLER_STATE):  # the answer to the last state
            assert counts[topic] in (steps, steps + 1), (n, topic, counts[topic])  # may come after the stop
        graph = joint_arrays(read_bag(tmp_path / n / "bag", [T.JOINT_STATES])[T.JOINT_STATES])
        np.testing.assert_array_equal(graph["q"][0], q0)
        assert graph["t"].tolist() == [k * PERIOD for k in range(steps + 1)]
        # bit for bit the in-process run of the same scenario: nothing of the other run got in
        r = run_tool("rpr-run", str(paths[n]), "--in-process", "--out", str(tmp_path / f"{n}_inproc"),
                     "--no-figures", timeout=300)
        assert r.returncode == 0, r.stderr
        ref = joint_arrays(read_bag(tmp_path / f"{n}_inproc" / "bag", [T.JOINT_STATES])[T.JOINT_STATES])
        np.testing.assert_array_equal(graph["q"], ref["q"])
        np.testing.assert_array_equal(graph["effort"], ref["effort"])
