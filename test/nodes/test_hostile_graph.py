"""A hostile graph (issue 18, item 4): a lockstep run, and beside it a process (hostile_graph.py) that
publishes garbage on every input topic of every node at a steady rate: malformed CDR (random bytes,
truncated buffers), wrong joint names, wrong sizes, NaN and Inf, past, future and off-grid stamps.

The run completes; its /joint_states are the in-process run's, bit for bit; every kind of garbage is
refused and counted where each node counts refusals: /plant/diagnostics, /controller/diagnostics, and the
summaries of the environment and the trajectory (which have no diagnostics topic). The trajectory's stream
stays in order whatever /clock the hostile process sends (a truncated clock the padding completes is a
valid one a few steps ahead). The bag holds what
was on the graph, the garbage too (as `ros2 bag record` would): the run's own messages are the bag's
minus the payloads the hostile process says it sent, and those are all there.

What the garbage is, exactly (the contract, docs/architecture.md "What the plant does with each input"):
a well-formed message stamped with the current step is not garbage but a spoof, which the lockstep
protocol takes from any publisher of the domain (a run is closed to other hosts, not to this one), so
none is sent; NaN or a wrong size stamped with the current step would make the plant apply the safe hold,
as documented, so the plant gets those only with past, future or off-grid stamps. The controller and the
environment get NaN, wrong names and wrong sizes stamped with the steps just ahead, whose slots the run
fills itself: those they must refuse without letting them take a step's place.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import yaml
from faultkit import (
    descendants,
    diagnostic_values,
    free_domain,
    raw_messages,
    read_bag,
    run_tool,
    start_tool,
    tool_env,
    wait_until,
)

from rpr_interfaces import topics as T

HOSTILE = Path(__file__).with_name("hostile_graph.py")
RATE_HZ = 100.0  # messages a second on each topic
MIN_WHILE_RUNNING = 10  # of each kind on each topic while the plant is running (the control)


def scenario(directory: Path) -> Path:
    """The demo (PD + gravity on three sines: /joint_reference) against a spring plane it touches
    (/contact_wrench, /ee_pose, /ee_twist), long enough for the hostile process to be matched mid-run."""
    from rpr_sim.model.config import config_dir

    data = yaml.safe_load((config_dir() / "scenarios" / "demo.yaml").read_text())
    data.update(duration=4.0, environment={"type": "spring_plane", "axis": "z", "side": -1, "position": 0.5,
                                           "stiffness": 1000.0})
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "hostile.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def inputs_of(path: Path) -> dict[str, int]:
    """Every topic a node of the graph subscribes to (the recorder aside) -> how many subscriptions of
    the graph it has (the recorder's included), from rpr-run's plan; /rpr/ready (the plant's)."""
    from rpr_sim.tools.plan import plan_of
    from rpr_sim.tools.scenario import load_scenario

    plan = plan_of(load_scenario(path))
    subscribed: dict[str, int] = {}
    for n in plan.nodes:
        for topic in n.subscribes:
            subscribed[topic] = subscribed.get(topic, 0) + 1
    inputs = {t: c for t, c in subscribed.items()
              if any(t in n.subscribes for n in plan.nodes if n.role != "recorder")}
    inputs[T.READY] = 1
    return inputs


def test_a_hostile_process_publishing_garbage_on_every_input_changes_no_joint_state_and_is_counted(
        tmp_path):
    path = scenario(tmp_path)
    clean = run_tool("rpr-run", str(path), "--in-process", "--no-figures", "--out", str(tmp_path / "clean"))
    assert clean.returncode == 0, clean.stdout + clean.stderr

    from rpr_sim.model import load_robot
    from rpr_sim.tools.scenario import load_scenario

    sc = load_scenario(path)
    inputs = inputs_of(path)
    assert set(inputs) == {T.CLOCK, T.JOINT_STATES, T.EE_POSE, T.EE_TWIST, T.CONTACT_WRENCH, T.JOINT_REFERENCE,
                           T.EFFORT_COMMAND, T.READY}, inputs
    wait = {**inputs, T.CLOCK: inputs[T.CLOCK] + 1}  # its own /clock subscription (it follows the steps)
    spec = {"period_ns": round(sc.period * 1e9), "joint_names": load_robot(sc.robot).joint_names,
            "rate_hz": RATE_HZ, "out": str(tmp_path / "hostile.json"), "topics": wait}
    (tmp_path / "spec.json").write_text(json.dumps(spec))

    log = tmp_path / "run.log"
    domain = free_domain()  # given to rpr-run: a forked node's /proc environ is not its own
    run = start_tool("rpr-run", str(path), "--no-figures", "--out", str(tmp_path / "run"), "--domain-id",
                     str(domain), log=log)
    hostile = None
    try:
        wait_until("rpr-run to start a node", lambda: bool(descendants(run.pid)), 60, watch=run, log=log)
        hostile = subprocess.Popen([sys.executable, str(HOSTILE), str(tmp_path / "spec.json")],
                                   env=tool_env(domain), stdout=open(tmp_path / "hostile.log", "w"),
                                   stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        code = run.wait(240)
        wait_until("the hostile process to write what it sent", lambda: hostile.poll() is not None, 30)
    finally:
        for p in (run, hostile):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(10)
    out = log.read_text(errors="replace")
    assert code == 0, out[-4000:]
    assert hostile.returncode == 0, (tmp_path / "hostile.log").read_text()[-3000:]
    got = json.loads((tmp_path / "hostile.json").read_text())

    # the control: it was matched, and sent every kind on every input while the plant was running
    assert got["status"] == "done" and got["acked"], {k: got[k] for k in ("status", "acked", "matched_after_s")}
    for topic, kinds in got["while_running"].items():
        for kind, count in kinds.items():
            assert count >= MIN_WHILE_RUNNING, f"{topic} {kind}: only {count} sent while running ({got['sent']})"

    # the run's /joint_states are the clean run's, bit for bit; the bag holds every hostile message too
    bag, ref = raw_messages(tmp_path / "run" / "bag"), raw_messages(tmp_path / "clean" / "bag")
    # the recorder closes once it holds what the run's own nodes sent: the hostile process, slower to
    # see the plant's "done", may publish for a while after that
    drain_started = json.loads((tmp_path / "run" / "summaries" / "recorder.json").read_text())["wall"]["drain_started"]
    # Fast DDS pads a payload with zeros to a multiple of 4 bytes
    hostile_sent = {t: [(b := bytes.fromhex(h)) + bytes(-len(b) % 4) for h in hexes]
                    for t, hexes in got["payloads"].items()}
    for topic in (T.JOINT_STATES, T.EFFORT_COMMAND, T.CONTACT_WRENCH):
        theirs = set(hostile_sent.get(topic, ()))
        ours = [(log_t, data) for log_t, _pub, data in bag[topic] if data not in theirs]
        want = [(log_t, data) for log_t, _pub, data in ref[topic]]
        assert len(ours) == len(want), f"{topic}: {len(ours)} messages of the run, {len(want)} in-process"
        first = next((i for i, (a, b) in enumerate(zip(ours, want, strict=True)) if a != b), None)
        assert first is None, f"{topic}: message {first} differs from the in-process run's"
        if topic in hostile_sent:  # in order, up to the last the recorder got; the rest came after it drained
            held = len(bag[topic]) - len(ours)
            assert [d for _t, _p, d in bag[topic] if d in theirs] == hostile_sent[topic][:held], f"{topic}: lost"
            late = got["sent_at"][topic][held:]
            assert not late or late[0] >= drain_started, (
                f"{topic}: {len(late)} hostile messages not in the bag, the first sent "
                f"{drain_started - late[0]:.3f} s before the recorder began to drain")

    # every kind refused and counted: the plant and the controller on their diagnostics topics
    diag = read_bag(tmp_path / "run" / "bag", [T.PLANT_DIAGNOSTICS, T.CONTROLLER_DIAGNOSTICS])
    plant = diagnostic_values(diag[T.PLANT_DIAGNOSTICS][-1][1])
    for key in ("rejected_commands.malformed", "rejected_commands.wrong_names", "rejected_commands.wrong_size",
                "rejected_commands.non_finite", "rejected_commands.past_stamp", "rejected_commands.future_stamp",
                "rejected_commands.bad_stamp", "rejected_wrenches.malformed", "rejected_wrenches.non_finite",
                "rejected_wrenches.wrong_stamp", "refused_ready.malformed", "refused_ready.not_a_peer"):
        assert int(plant.get(key, 0)) > 0, f"/plant/diagnostics: {key} not counted: {plant}"
    assert plant["safe_hold_steps"] == "0" and plant["clamped_wrenches"] == "0", plant
    controller = diagnostic_values(diag[T.CONTROLLER_DIAGNOSTICS][-1][1])
    for key in ("refused.joint state", "refused.joint reference"):
        assert int(controller.get(key, 0)) > 0, f"/controller/diagnostics: {key} not counted: {controller}"
    # the environment and the trajectory have no diagnostics topic: their summaries
    summaries = {p.stem: json.loads(p.read_text()) for p in (tmp_path / "run" / "summaries").glob("*.json")}
    assert summaries["environment"]["malformed_inputs"] > 0 and summaries["environment"]["non_finite_inputs"] > 0
    assert summaries["trajectory"]["malformed_clocks"] > 0
    assert all(n > 0 for n in summaries["trajectory"]["refused_clocks"].values()), summaries["trajectory"]
    assert summaries["plant"]["resent_states"] == 0 and summaries["plant"]["duplicate_answers"] == 0
    run_info = json.loads((tmp_path / "run" / "run.json").read_text())
    assert set(run_info["foreign_messages"]) == {t for t in inputs if t != T.READY}, run_info["foreign_messages"]
