"""rpr-replay in-process on small bags built here: a changed gain shows from the first step where the
law's output changes (derived from how the bag was built, not from the law), the recorded controller
is read from the run folder, and every bad input is one line on stderr with exit 2."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_interfaces.bag import BagWriter
from rpr_sim.tools import replay as R
from rpr_sim.tools.cli import run_cli

NAMES = ["joint1", "joint2", "joint3"]
Q_D = np.array([0.1, 0.2, 0.3])
MOVES_AT = 10  # joint1 leaves q_d at this step; before it the position error is zero on every joint
STEPS = 30
PERIOD = 1_000_000


def positions(k: int) -> np.ndarray:
    q = Q_D.copy()
    if k >= MOVES_AT:
        q[0] += 0.01 * (k - MOVES_AT + 1)
    return q


def make_bag(path: Path, *, commands: list[bytes] | None = None, topics: tuple[str, ...] = ("state", "ref", "cmd"),
             state_type: str = T.TOPICS[T.JOINT_STATES].type, events: list[tuple[int, bytes]] = ()) -> Path:
    """joint_pd_gravity's inputs: q = q_d until MOVES_AT, then joint1 moves; velocities zero."""
    js, ref, cmd = W.JointStateBytes(NAMES, 3, 3, 3), W.JointReferenceBytes(NAMES), W.JointStateBytes(NAMES, 0, 0, 3)
    z = np.zeros(3)
    with BagWriter(path) as bag:
        if "state" in topics:
            bag.add_topic(T.JOINT_STATES, state_type)
        if "ref" in topics:
            bag.add_topic(T.JOINT_REFERENCE, T.TOPICS[T.JOINT_REFERENCE].type)
        if "cmd" in topics:
            bag.add_topic(T.EFFORT_COMMAND, T.TOPICS[T.EFFORT_COMMAND].type)
        for k in range(STEPS):
            t = k * PERIOD
            if "ref" in topics:
                bag.write(T.JOINT_REFERENCE, ref(t, Q_D, z, z), t)
            if "state" in topics:
                data = js(t, positions(k), z, z) if state_type.startswith("sensor_msgs") else \
                    W.encode(state_type, {"header": W.header(t, "base_link")})
                bag.write(T.JOINT_STATES, data, t)
            if "cmd" in topics:
                bag.write(T.EFFORT_COMMAND, commands[k] if commands else cmd(t, z), t)
        if events:
            bag.add_topic(T.PARAMETER_EVENTS, T.PARAMETER_EVENTS_TYPE, T.offered_qos_yaml(T.PARAMETER_EVENTS_QOS))
            for t, data in events:
                bag.write(T.PARAMETER_EVENTS, data, t)
    return path


def parameter_event(t_ns: int, node: str, name: str, values: list[float], new: bool = False) -> bytes:
    """A ParameterEvent, as rcl publishes it: a declaration (``new``) or a change of one double[]."""
    p = [{"name": name, "value": {"type": 8, "double_array_value": values}}]
    return W.encode(T.PARAMETER_EVENTS_TYPE, {"stamp": W.stamp(t_ns), "node": node, "new_parameters": p if new else [],
                                              "changed_parameters": [] if new else p, "deleted_parameters": []})


CHANGED_AT = MOVES_AT + 5  # the event's stamp: the controller had answered this step with the old KP


def run_with_a_change(tmp_path: Path) -> Path:
    """A run folder whose bag records KP 50 -> 80 at step CHANGED_AT, and the commands that go with it:
    those of KP = 50 up to that step, those of KP = 80 after it (two replays spliced)."""
    scratch = make_bag(tmp_path / "scratch" / "bag")
    got = {}
    for kp in (50.0, 80.0):
        R.replay(scratch, tmp_path / f"kp{kp:g}", scheme="joint_pd_gravity", overrides={"KP": kp}, in_process=True,
                 figure=False)
        rec = R.read_recording(tmp_path / f"kp{kp:g}" / "bag", [T.EFFORT_COMMAND])
        got[kp] = [d for _t, d in rec.messages[T.EFFORT_COMMAND]]
    spliced = got[50.0][:CHANGED_AT + 1] + got[80.0][CHANGED_AT + 1:]
    events = [(0, parameter_event(0, "/joint_pd_gravity", "KP", [50.0], new=True)),
              (CHANGED_AT * PERIOD, parameter_event(CHANGED_AT * PERIOD, "/joint_pd_gravity", "KP", [80.0]))]
    make_bag(tmp_path / "run" / "bag", commands=spliced, events=events)
    return tmp_path / "run" / "bag"


def recorded_run(tmp_path: Path) -> Path:
    """A run folder whose bag's commands are the replay's of the defaults, with params/ naming the law."""
    scratch = make_bag(tmp_path / "scratch" / "bag")
    first = R.replay(scratch, tmp_path / "first", scheme="joint_pd_gravity", in_process=True, figure=False)
    assert first["steps"] == STEPS
    replayed = R.read_recording(tmp_path / "first" / "bag", [T.EFFORT_COMMAND])
    commands = [d for _t, d in replayed.messages[T.EFFORT_COMMAND]]
    run = tmp_path / "run"
    make_bag(run / "bag", commands=commands)
    (run / "params").mkdir()
    (run / "params" / "joint_pd_gravity.yaml").write_text(yaml.safe_dump(
        {"joint_pd_gravity": {"ros__parameters": {"robot": "rpr", "mode": "lockstep", "KP": [50.0, 50.0, 50.0]}}}))
    return run


def test_the_recorded_controller_reproduces_its_commands_and_a_gain_shows_where_the_error_starts(tmp_path):
    run = recorded_run(tmp_path)
    same = R.replay(run / "bag", tmp_path / "same", in_process=True, figure=False)
    assert same["scheme"] == "joint_pd_gravity" and "params" in same["source"]
    assert same["comparison"]["identical"] and same["comparison"]["messages_byte_identical"] == STEPS
    changed = R.replay(run / "bag", tmp_path / "kp", overrides={"KP": 80.0}, in_process=True)
    joints = changed["comparison"]["joints"]
    assert not changed["comparison"]["identical"]
    # KP multiplies the position error e = q_d - q, zero everywhere until joint1 moves
    assert joints[0]["first_difference_step"] == MOVES_AT
    assert joints[0]["first_difference_t"] == pytest.approx(MOVES_AT * PERIOD / 1e9)
    # joint1: the difference is (80 - 50) * e_1 exactly where it moves
    e1 = np.array([Q_D[0] - positions(k)[0] for k in range(STEPS)])
    assert joints[0]["max_abs_difference"] == pytest.approx(30.0 * np.abs(e1).max(), rel=1e-9)
    assert joints[1]["identical"] and joints[2]["identical"]
    assert (tmp_path / "kp" / "comparison.png").stat().st_size > 0
    md = (tmp_path / "kp" / "comparison.md").read_text()
    assert "the commands differ" in md and "| joint1 | no |" in md
    saved = json.loads((tmp_path / "kp" / "comparison.json").read_text())
    assert saved["comparison"] == changed["comparison"] and saved["params"]["KP"] == [80.0]


def test_a_reference_not_stamped_with_its_state_is_held_and_restamped(tmp_path):
    bag = make_bag(tmp_path / "bag")
    rec = R.read_recording(bag, [T.JOINT_STATES, T.JOINT_REFERENCE])
    rec.messages[T.JOINT_REFERENCE] = rec.messages[T.JOINT_REFERENCE][::3]  # one reference every third state
    steps = R.build_steps(rec, [T.JOINT_STATES, T.JOINT_REFERENCE])
    assert steps.stamps == [k * PERIOD for k in range(STEPS)]
    assert steps.held == {T.JOINT_REFERENCE: STEPS - len(range(0, STEPS, 3))}
    for t, row in zip(steps.stamps, steps.inputs, strict=True):
        assert [topic for topic, _ in row] == [T.JOINT_REFERENCE, T.JOINT_STATES]  # the state last
        assert W.stamp_of(row[0][1]) == t == W.stamp_of(row[1][1])


def test_compare_names_the_first_differing_bits():
    cmd = W.JointStateBytes(NAMES, 0, 0, 3)
    recorded = [(k, cmd(k, np.array([1.0, 0.0, 2.0]))) for k in range(5)]
    replayed = [(k, cmd(k, np.array([1.0, -0.0 if k >= 3 else 0.0, 2.0 + (k == 4)]))) for k in range(5)]
    c = R.compare(recorded, replayed, NAMES)
    assert [j["first_difference_step"] for j in c["joints"]] == [None, 3, 4]
    assert c["joints"][1]["max_abs_difference"] == 0.0 and not c["joints"][1]["identical"]  # -0.0: other bits
    assert c["joints"][2]["max_abs_difference"] == 1.0
    assert c["joints"][2]["rms_difference"] == pytest.approx(np.sqrt(1 / 5))
    assert not c["identical"] and c["messages_byte_identical"] == 3


def run(argv: list[str], capsys) -> tuple[int, str]:
    code = run_cli(R.PROG, R._main, argv)
    return code, capsys.readouterr().err


def bad(argv: list[str], capsys, *words: str) -> str:
    code, err = run(argv, capsys)
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("rpr-replay: error:") and "Traceback" not in err, err
    for w in words:
        assert w in err, err
    return err


def test_bad_bags_are_refused_in_one_line(tmp_path, capsys):
    out = str(tmp_path / "out")
    bad([str(tmp_path / "nothing"), "--out", out, "--in-process"], capsys, "no such file")
    with BagWriter(tmp_path / "empty") as bag:
        bag.add_topic(T.JOINT_STATES, T.TOPICS[T.JOINT_STATES].type)
    bad([str(tmp_path / "empty"), "--scheme", "joint_pd_gravity", "--in-process", "--out", out], capsys, "empty")
    make_bag(tmp_path / "noref", topics=("state", "cmd"))
    bad([str(tmp_path / "noref"), "--scheme", "joint_pd_gravity", "--in-process", "--out", out], capsys,
        T.JOINT_REFERENCE, "joint_pd_gravity needs")
    make_bag(tmp_path / "wrongtype", state_type="geometry_msgs/msg/PoseStamped")
    bad([str(tmp_path / "wrongtype"), "--scheme", "joint_pd_gravity", "--in-process", "--out", out], capsys,
        T.JOINT_STATES, "geometry_msgs/msg/PoseStamped", "expected sensor_msgs/msg/JointState")
    make_bag(tmp_path / "nocmd", topics=("state", "ref"))
    bad([str(tmp_path / "nocmd"), "--scheme", "joint_pd_gravity", "--in-process", "--out", out], capsys,
        T.EFFORT_COMMAND)


def test_a_truncated_mcap_is_refused_with_the_way_to_recover_it(tmp_path, capsys):
    bag = make_bag(tmp_path / "bag")
    mcap = bag / "bag_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    (bag / "metadata.yaml").unlink()  # as a SIGKILLed recorder leaves it
    bad([str(bag), "--scheme", "joint_pd_gravity", "--in-process", "--out", str(tmp_path / "o")], capsys,
        "truncated", f"rpr-bag-recover {bag}")


def test_bad_controllers_and_parameters_are_refused_naming_them(tmp_path, capsys):
    bag = str(make_bag(tmp_path / "bag"))
    out = ["--in-process", "--out", str(tmp_path / "o")]
    bad([bag, *out], capsys, "does not say which controller ran", "--scheme")
    bad([bag, "--scheme", "no_such_law", *out], capsys, "--scheme", "no_such_law")
    bad([bag, "--scheme", "joint_pd_gravity", "-p", "KQ:=1.0", *out], capsys, "-p KQ", "known: robot, KP")
    bad([bag, "--scheme", "joint_pd_gravity", "-p", "KP:=-1.0", *out], capsys, "KP", ">= 0")
    bad([bag, "--scheme", "joint_pd_gravity", "-p", "KP=1.0", *out], capsys, "KEY:=VALUE")
    bad([bag, "--scheme", "joint_pd_gravity", "-p", "KP:=[1.0, 2.0]", *out], capsys, "KP", "3 values")
    bad([bag, "--scheme", "joint_pd_gravity", "-p", "robot:=no_such_robot", *out], capsys, "no_such_robot")
    bad([bag, "--scheme", "joint_pd_gravity", "-p", "robot:=pendulum", *out], capsys, T.JOINT_STATES,
        "'pendulum' has", "-p robot:=")


def test_help_names_the_inputs_and_the_comparison(capsys):
    with pytest.raises(SystemExit) as exc:
        R._main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for word in ("--scheme", "-p KEY:=VALUE", "--in-process", "--out", "comparison.md", "exit codes", "lockstep"):
        assert word in text


def test_the_run_json_names_the_scenario_when_there_is_no_params_file(tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(make_bag(tmp_path / "bag"), run_dir / "bag")
    (run_dir / "run.json").write_text(json.dumps({"scenario": "joint_pd_gravity"}))
    rec = R.read_recording(run_dir / "bag", [T.JOINT_STATES])
    setup = R.controller_setup(rec, None, {})
    assert setup.scheme == "joint_pd_gravity" and setup.params["KP"] == [100.0, 500.0, 5.0]
    assert "scenario joint_pd_gravity" in setup.source


def test_a_recorded_parameter_change_applies_from_the_step_after_its_stamp(tmp_path):
    bag = run_with_a_change(tmp_path)
    result = R.replay(bag, tmp_path / "replay", in_process=True, figure=False)  # no run folder: the bag says
    assert result["scheme"] == "joint_pd_gravity" and T.PARAMETER_EVENTS in result["source"]
    assert result["changes"] == [[CHANGED_AT * PERIOD, "KP", [80.0]]]
    assert result["comparison"]["identical"], result["comparison"]
    # a -p of the changed gain holds throughout: the recorded change is dropped
    held = R.replay(bag, tmp_path / "held", overrides={"KP": 50.0}, in_process=True, figure=False)
    assert held["changes"] == [] and held["comparison"]["joints"][0]["first_difference_step"] == CHANGED_AT + 1
