"""rpr-replay on the report's scenarios: the recorded controller with its recorded parameters gives the
recorded /effort_command bit for bit, in-process and on the graph (the controller node through its entry
point), and on a bag converted by rosbags-convert; one changed gain shows from the first step where the
law's output changes, derived here from the bag's own inputs (read with rosbags, not the project).

`make test` replays a representative few (a joint-space, an operational-space, a force and an
admittance law; a graph bag and an in-process bag on the graph). `make replay-all` (RPR_REPLAY_ALL=1)
replays every scenario of config/scenarios both ways."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rpr_sim.model.config import config_dir
from rpr_sim.tools import replay as R
from rpr_sim.tools.scenario import load_scenario

ALL = os.environ.get("RPR_REPLAY_ALL") == "1"
SCENARIOS = sorted(p.stem for p in (config_dir() / "scenarios").glob("*.yaml"))
IN_PROCESS = SCENARIOS if ALL else ["joint_pd_gravity", "op_inverse_dynamics", "force_pi", "admittance"]
#: (scenario, the bag's run: graph or in-process): a graph run's bag, and an in-process one, replayed on the graph
ON_GRAPH = [(s, False) for s in SCENARIOS] if ALL else [("force_pi", True), ("op_inverse_dynamics", False)]


def identical(result: dict) -> None:
    c = result["comparison"]
    assert c["steps_compared"] == c["recorded_commands"] == c["replayed_commands"] > 0
    assert c["identical"], [j for j in c["joints"] if not j["identical"]]
    assert c["messages_byte_identical"] == c["steps_compared"]


@pytest.mark.parametrize("name", IN_PROCESS)
def test_in_process_the_recorded_law_gives_the_recorded_commands(name, scenario_run, tmp_path):
    run = scenario_run(name)
    result = R.replay(run.bag, tmp_path / "replay", in_process=True, figure=False)
    assert result["scheme"] == load_scenario(name).scheme
    identical(result)


@pytest.mark.parametrize(("name", "graph"), ON_GRAPH)
def test_on_the_graph_the_controller_node_gives_the_recorded_commands(name, graph, scenario_run, tmp_path):
    run = scenario_run(name, graph=graph)
    result = R.replay(run.bag, tmp_path / "graph", figure=False)
    assert result["mode"] == "graph"
    identical(result)
    assert (tmp_path / "graph" / "params" / f"{result['scheme']}.yaml").is_file()
    inproc = R.replay(run.bag, tmp_path / "inproc", in_process=True, figure=False)
    # the node and the law alone: the same replay bag, byte for byte
    assert (tmp_path / "graph" / "bag" / "bag_0.mcap").read_bytes() == \
        (tmp_path / "inproc" / "bag" / "bag_0.mcap").read_bytes()
    assert inproc["comparison"] == result["comparison"]


def position_errors(bag: Path) -> tuple[np.ndarray, np.ndarray]:
    """(stamps, q_d - q) per step, read with rosbags."""
    from rosbags.highlevel import AnyReader

    states, refs = {}, {}
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in ("/joint_states", "/joint_reference")]
        for conn, _log_time, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            t = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if conn.topic == "/joint_states":
                states[t] = np.array(msg.position)
            else:
                refs[t] = np.array(msg.points[0].positions)
    stamps = sorted(states)
    return np.array(stamps), np.array([refs[t] - states[t] for t in stamps])


def test_a_changed_gain_differs_from_the_first_step_its_error_is_not_zero(scenario_run, tmp_path):
    run = scenario_run("joint_pd_gravity")
    _stamps, e = position_errors(run.bag)
    # joint_pd_gravity: tau = KP e + KD (qd_d - qd) + g(q); KP of joint 3 alone changes: where e_3 != 0
    result = R.replay(run.bag, tmp_path / "kp", overrides={"KP": [100.0, 500.0, 7.0]}, in_process=True)
    joints = result["comparison"]["joints"]
    first = int(np.argmax(e[:, 2] != 0.0))
    assert e[first, 2] != 0.0
    assert joints[2]["first_difference_step"] == first
    assert joints[2]["max_abs_difference"] == pytest.approx(2.0 * np.abs(e[:, 2]).max(), rel=1e-9)
    assert joints[0]["identical"] and joints[1]["identical"]
    assert (tmp_path / "kp" / "comparison.png").stat().st_size > 10_000  # both commands and the difference


def test_a_bag_converted_by_rosbags_replays_identically(scenario_run, tmp_path):
    run = scenario_run("force_md_coupled")
    converted = tmp_path / "run" / "bag"
    converted.parent.mkdir()
    shutil.copy(run.out / "run.json", converted.parent / "run.json")  # the scenario it was recorded from
    subprocess.run([str(Path(sys.executable).with_name("rosbags-convert")), "--src", str(run.bag), "--dst",
                    str(converted), "--dst-storage", "mcap"], check=True, capture_output=True)
    assert sorted(p.name for p in converted.iterdir()) == ["bag.mcap", "metadata.yaml"]
    identical(R.replay(converted, tmp_path / "replay", in_process=True, figure=False))
