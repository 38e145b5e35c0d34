"""Limits on the real node graph: effort saturation (counted), the prismatic end stops under the largest
force a controller can ask for, and a sustained 60 s (sim) lockstep run at 1 kHz with every message in
the bag and flat memory.

Memory bound: after a warm-up of 10 % of the run, the resident set (VmRSS from /proc/<pid>/status) of
each node may grow by less than RSS_GROWTH_MB over the rest of the run. The plant keeps every command
latency for its summary (8 bytes each in a list: about 0.5 MB at 60 000 steps); nothing else may grow
with the run's length.
"""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
import yaml
from faultkit import (
    descendants,
    diagnostic_values,
    kill_tree,
    metadata_counts,
    run_tool,
    start_tool,
    vm_rss_mb,
    wait_until,
)

from rpr_interfaces import convert as C
from rpr_interfaces import topics as T
from rpr_sim.model import load_robot
from rpr_sim.tools.runner import verify_no_loss
from rpr_sim.world.plant import Plant

PERIOD = 1_000_000
RSS_GROWTH_MB = 30.0


def drive_plant(ros, q0, steps: int, torque) -> tuple:
    """A lockstep plant driven by the probe: the command for state k is ``torque(k, q, qd)``. Returns
    (plant process, {k: JointState}) once the plant is done."""
    cmd_pub = ros.publisher(T.EFFORT_COMMAND)
    answering: list[bool] = []
    names = load_robot("rpr").joint_names

    def answer(msg) -> None:
        if not answering:
            return
        t = C.stamp_ns(msg.header.stamp)
        if t // PERIOD <= steps:  # every state, the last too: the plant is done once it has that answer
            tau = torque(t // PERIOD, np.array(msg.position), np.array(msg.velocity))
            cmd_pub.publish(C.joint_state(t, names, None, None, tau))

    ros.subscribe(T.JOINT_STATES, callback=answer)
    ros.subscribe(T.PLANT_DIAGNOSTICS)
    plant = ros.launch("plant", {
        "robot": "rpr", "initial_q": list(q0), "dt": 0.001, "mode": "lockstep", "duration": steps / 1000,
        "diagnostics_every": 10, "expected_subscribers": [f"{T.JOINT_STATES}=1", f"{T.PLANT_DIAGNOSTICS}=1"],
    }, ready=[ros.status_is("running"), ros.got(T.JOINT_STATES), ros.matched(cmd_pub)])
    answering.append(True)
    answer(ros.messages[T.JOINT_STATES][0])
    ros.wait_for([ros.got(T.JOINT_STATES, steps + 1), ros.got(T.PLANT_DIAGNOSTICS, steps // 10 + 1),
                  ros.status_is("done")], timeout=240)
    assert ros.stop_all() == {"plant": 0}, ros.tails()
    states = {C.stamp_ns(m.header.stamp) // PERIOD: m for m in ros.messages[T.JOINT_STATES]}
    assert sorted(states) == list(range(steps + 1))
    return plant, states


@pytest.mark.ros
def test_plant_saturates_efforts_at_the_robot_limits_and_counts_every_event(ros):
    model = load_robot("rpr")
    limit = model.effort_limit  # 60 N m, 150 N, 20 N m
    steps = 60
    over = {k: np.array([100.0, -1000.0, 25.0]) for k in range(10, 30)}  # all three joints over
    over.update({k: np.array([0.0, 0.0, -30.0]) for k in range(30, 40)})  # joint 3 only

    def torque(k, q, _qd):
        return over.get(k, model.gravity(q))

    plant, states = drive_plant(ros, [0.0, 0.0, 0.0], steps, torque)
    for k in range(steps):
        applied = np.array(states[k + 1].effort)
        want = np.clip(over[k], -limit, limit) if k in over else model.gravity(np.array(states[k].position))
        np.testing.assert_array_equal(applied, want, err_msg=f"step {k}")
    c = plant.summary()["counters"]
    assert c["saturation_events"] == 20 * 3 + 10 * 1, c
    last = diagnostic_values(ros.messages[T.PLANT_DIAGNOSTICS][-1])
    assert last["step"] == str(steps) and last["saturation_events"] == "70", last


@pytest.mark.ros
def test_prismatic_stop_holds_whatever_force_the_controller_commands(ros):
    """+1e6 N outward on the slider for 0.7 s from the inner stop (a full stroke at the 150 N limit: it hits
    the outer stop at about 5 m/s), then -1e6 N for 0.7 s. The stops (1e5 N/m, 1e3 N s/m) hold: the
    impact overshoot stays under 15 mm and the settled penetration, (150 N - g2) / 1e5 N/m, under 3 mm.
    The node's states are the core Plant's, bit for bit."""
    model = load_robot("rpr")
    lower, upper = float(model.lower[1]), float(model.upper[1])
    steps = 1400
    q0 = [0.0, lower, 0.0]

    def torque(k, q, _qd):
        return model.gravity(q) + np.array([0.0, 1e6 if k < 700 else -1e6, 0.0])

    plant, states = drive_plant(ros, q0, steps, torque)
    q2 = np.array([states[k].position[1] for k in range(steps + 1)])
    out, back = q2[1:701], q2[701:]
    assert out.max() - upper < 0.015, f"overshoot {1e3 * (out.max() - upper):.1f} mm past the outer stop"
    assert 0.0 < out[-200:].min() - upper and out[-200:].max() - upper < 0.003, out[-200:].max() - upper
    assert lower - back.min() < 0.015, f"overshoot {1e3 * (lower - back.min()):.1f} mm past the inner stop"
    assert 0.0 < lower - back[-200:].max() and lower - back[-200:].min() < 0.003
    assert plant.summary()["counters"]["saturation_events"] == steps  # joint 2, every step
    ref = Plant(model, np.array(q0), np.zeros(3), dt=0.001)
    for k in range(steps):
        np.testing.assert_array_equal(states[k].position, ref.q, err_msg=f"state {k}")
        ref.apply(torque(k, ref.q, ref.qd))
    print(f"\nprismatic stop: peak {1e3 * (out.max() - upper):.2f} mm past the outer stop, settled "
          f"{1e3 * (out[-1] - upper):.2f} mm; peak {1e3 * (lower - back.min()):.2f} mm past the inner one, "
          f"settled {1e3 * (lower - back[-1]):.2f} mm")


@pytest.mark.ros
def test_controller_saturates_its_own_command_and_says_so(tmp_path, demo_yaml):
    """Huge gains: the controller clips to the effort limits of its model (counted in its summary, one log
    line per joint); the plant then never sees an over-limit command."""
    path = demo_yaml(tmp_path, 0.3, name="saturating", controller={
        "scheme": "joint_pd_gravity", "params": {"KP": [1e5, 1e6, 1e5], "KD": [10.0, 100.0, 1.0]}},
        initial={"q": [0.3, -0.1, 0.5]})
    out = tmp_path / "run"
    r = run_tool("rpr-run", str(path), "--out", str(out), "--no-figures", timeout=300)
    assert r.returncode == 0, r.stderr
    ctrl = yaml.safe_load((out / "summaries" / "joint_pd_gravity.json").read_text())
    plant = yaml.safe_load((out / "summaries" / "plant.json").read_text())
    assert all(n > 0 for n in ctrl["saturation_events"]), ctrl["saturation_events"]
    assert plant["counters"]["saturation_events"] == 0
    log = (out / "logs" / "joint_pd_gravity.log").read_text()
    for joint in ("joint1", "joint2", "joint3"):
        assert re.search(rf"effort saturated on \[[^]]*'{joint}'", log), log


@pytest.mark.ros
@pytest.mark.slow
def test_sustained_60_s_at_1_khz_lockstep_keeps_every_message_and_flat_memory(tmp_path, demo_yaml):
    duration = 60.0
    steps = round(duration * 1000)
    path = demo_yaml(tmp_path, duration, name="sustained")
    out = tmp_path / "run"
    log = tmp_path / "rpr-run.log"
    run = start_tool("rpr-run", str(path), "--out", str(out), "--no-figures", log=log)
    samples: list[tuple[int, dict[str, float]]] = []  # (plant step, node -> RSS MB)
    children: dict[int, str] = {}
    names = ("plant", "recorder", "trajectory", "joint_pd_gravity")
    executable_of = {"joint_pd_gravity": "controller"}  # rpr-run runs every law in the controller node
    try:
        plant_log = out / "logs" / "plant.log"
        wait_until("the plant running", lambda: plant_log.exists() and "lockstep: robot" in plant_log.read_text(),
                   timeout=180, watch=run, log=log)
        children = descendants(run.pid)
        pids = {n: next(p for p, cmd in children.items() if f"bin/{executable_of.get(n, n)} " in cmd) for n in names}
        t0 = time.monotonic()
        while run.poll() is None and time.monotonic() - t0 < 1500:
            steps_done = [int(m) for m in re.findall(r"step (\d+)/", log.read_text())]
            rss = {n: vm_rss_mb(p) for n, p in pids.items()}
            if all(v is not None for v in rss.values()):
                samples.append((steps_done[-1] if steps_done else 0, rss))
            time.sleep(1.0)
        code = run.wait(300)
    finally:
        kill_tree(run, children)
    text = log.read_text()
    assert code == 0, text[-3000:]  # rpr-run itself checked that the bag holds every message published

    summaries = {n: yaml.safe_load((out / "summaries" / f"{n}.json").read_text()) for n in names}
    counts = verify_no_loss(out / "bag", summaries)
    for topic in (T.CLOCK, T.JOINT_STATES, T.EE_POSE, T.EE_TWIST, T.EE_WRENCH):
        assert counts[topic] == steps + 1, (topic, counts[topic])
    for topic in (T.JOINT_REFERENCE, T.EFFORT_COMMAND, T.CONTROLLER_STATE):
        assert counts[topic] in (steps, steps + 1), (topic, counts[topic])
    assert metadata_counts(out / "bag") == counts
    assert summaries["plant"]["steps"] == steps and summaries["plant"]["done"]

    warm = [s for s in samples if s[0] >= steps // 10]
    assert len(warm) >= 10, f"too few RSS samples after the warm-up: {samples}"
    first, last = warm[0][1], samples[-1][1]
    peak = {n: max(s[1][n] for s in warm) for n in names}
    growth = {n: peak[n] - first[n] for n in names}
    wall = float(re.findall(r"in ([\d.]+) s", text)[-1]) if re.findall(r"in ([\d.]+) s", text) else float("nan")
    print(f"\nsustained run: {steps} steps in {wall:.0f} s; RSS (MB) after warm-up -> peak: "
          + ", ".join(f"{n} {first[n]:.0f} -> {peak[n]:.0f} ({growth[n]:+.1f})" for n in names)
          + f"; at the end {', '.join(f'{n} {last[n]:.0f}' for n in names)}")
    for n in names:
        assert growth[n] < RSS_GROWTH_MB, f"{n} grew by {growth[n]:.1f} MB after the warm-up"
