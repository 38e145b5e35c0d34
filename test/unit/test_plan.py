"""A scenario's plan (rpr_sim.tools.plan): the params files rpr-run writes are byte for byte those
runner.graph_spec wrote before the plan (graph_params.json, recorded then), building a plan builds no
plant, and the graph of a contact scenario, of free space with an environment node and without a
recorder has the nodes and topics written out here by hand."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from rpr_controllers.base import load_law
from rpr_interfaces import topics as T
from rpr_sim.model.config import ConfigError, config_dir
from rpr_sim.tools import core_loop
from rpr_sim.tools.plan import plan_of
from rpr_sim.tools.runner import graph_spec
from rpr_sim.tools.scenario import load_scenario
from rpr_sim.world import plant as plant_module

FIXTURE = Path(__file__).with_name("graph_params.json")  # "<scenario> <mode> <record|no-record>" -> nodes
SCENARIOS = sorted(p.stem for p in (config_dir() / "scenarios").glob("*.yaml"))
RUNS = [(mode, record) for mode in ("lockstep", "realtime") for record in (True, False)]


#: parameters added since the fixture was recorded (each with its own test below)
ADDED_SINCE = {"recorder": ("expected_counts_file",)}
#: since the fixture was recorded, every law runs in the generic node (executable ``controller``, its law in
#: the parameter ``scheme``); the fixture names the scheme's alias, which runs the same node
CONTROLLER_SINCE = ("scheme",)


def params_files(sc, mode: str, record: bool) -> list[list[str]]:
    """[name, executable, params file text] of each node, as runner.run_graph writes them (out runs/<name>),
    without the parameters added since (ADDED_SINCE)."""
    out = []
    for n in graph_spec(sc, Path("runs") / sc.name, mode, record):
        added, exe = ADDED_SINCE.get(n.name, ()), n.exe
        if exe == "controller":
            added, exe = CONTROLLER_SINCE, n.params["scheme"]
        params = {k: v for k, v in n.params.items() if k not in added}
        out.append([n.name, exe, yaml.safe_dump({n.name: {"ros__parameters": params}}, sort_keys=False)])
    return out


def test_every_law_runs_in_the_generic_controller_node_named_by_its_scheme():
    for name in SCENARIOS:
        sc = load_scenario(name)
        (ctrl,) = [n for n in graph_spec(sc, Path("runs") / name, "lockstep", True) if n.exe == "controller"]
        assert ctrl.name == sc.scheme and ctrl.params["scheme"] == sc.scheme
        assert list(ctrl.params)[2:4] == ["scheme", "robot"]  # after executor and ready_timeout


def test_the_recorder_is_told_where_rpr_run_writes_the_expected_counts():
    for name in SCENARIOS:
        (rec,) = [n for n in graph_spec(load_scenario(name), Path("runs") / name, "lockstep", True)
                  if n.name == "recorder"]
        assert rec.params["expected_counts_file"] == str(Path("runs") / name / "expected_counts.json")


def differences(got: list[list[str]], want: list[list[str]]) -> list[str]:
    if [g[:2] for g in got] != [w[:2] for w in want]:
        return [f"nodes {[g[0] for g in got]} != {[w[0] for w in want]}"]
    return [g[0] for g, w in zip(got, want, strict=True) if g[2] != w[2]]


@pytest.fixture(scope="module")
def recorded() -> dict[str, list[list[str]]]:
    return json.loads(FIXTURE.read_text())


def test_the_fixture_covers_every_scenario(recorded):
    assert sorted(recorded) == sorted(f"{s} {m} {'record' if r else 'no-record'}" for s in SCENARIOS for m, r in RUNS)


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_params_files_are_byte_for_byte_those_of_before_the_plan(name, recorded):
    sc = load_scenario(name)
    for mode, record in RUNS:
        key = f"{name} {mode} {'record' if record else 'no-record'}"
        assert differences(params_files(sc, mode, record), recorded[key]) == [], key


def test_a_changed_params_file_is_found(recorded):
    sc = load_scenario("compliance")
    sc.duration = 9.0
    assert differences(params_files(sc, "lockstep", True), recorded["compliance lockstep record"]) == \
        ["trajectory", "plant"]
    assert differences(params_files(sc, "lockstep", False), recorded["compliance lockstep record"]) == \
        ["nodes ['trajectory', 'environment', 'compliance', 'plant'] != "
         "['trajectory', 'environment', 'compliance', 'recorder', 'plant']"]


def test_building_the_plan_builds_no_plant(monkeypatch):
    def no_plant(self, *args, **kwargs):
        raise AssertionError("a Plant was built")

    monkeypatch.setattr(plant_module.Plant, "__init__", no_plant)
    for name in SCENARIOS:
        sc = load_scenario(name)
        for mode, record in RUNS:
            plan = plan_of(sc, Path("runs") / name, mode, record)
            assert plan.nodes[-1].name == "plant"
    with pytest.raises(AssertionError, match="a Plant was built"):  # the patch does catch a plant
        core_loop.build_world(load_scenario("demo"))


def graph(plan) -> dict[str, tuple[dict[str, int], list[str]]]:
    """node -> (expected subscribers per published topic, subscribed topics)."""
    return {n.name: (n.expected_subscribers, sorted(n.subscribes)) for n in plan.nodes}


STATE = [T.CLOCK, T.JOINT_STATES, T.EE_POSE, T.EE_TWIST, T.EE_WRENCH, T.PLANT_DIAGNOSTICS, T.ROBOT_DESCRIPTION]
CONTROLLER_OUT = [T.EFFORT_COMMAND, T.CONTROLLER_STATE, T.CONTROLLER_DIAGNOSTICS, T.CONTROLLER_MARKERS]


def test_a_contact_scenario():
    plan = plan_of(load_scenario("compliance"), Path("runs/x"), "lockstep", True)
    assert not plan.free_space and plan.environment_node and plan.contact["type"] == "spring_plane"
    everything = [*STATE, T.CONTACT_WRENCH, T.CARTESIAN_REFERENCE, *CONTROLLER_OUT, T.ENVIRONMENT_MARKERS]
    assert graph(plan) == {
        "trajectory": ({T.CARTESIAN_REFERENCE: 2}, [T.CLOCK]),
        "environment": ({T.CONTACT_WRENCH: 2, T.ENVIRONMENT_MARKERS: 1}, [T.EE_POSE, T.EE_TWIST]),
        "compliance": ({T.EFFORT_COMMAND: 2, T.CONTROLLER_STATE: 1, T.CONTROLLER_DIAGNOSTICS: 1,
                        T.CONTROLLER_MARKERS: 1}, sorted([T.JOINT_STATES, T.EE_WRENCH, T.CARTESIAN_REFERENCE])),
        "recorder": ({}, sorted(everything)),
        "plant": ({T.CLOCK: 2, T.JOINT_STATES: 2, T.EE_POSE: 2, T.EE_TWIST: 2, T.EE_WRENCH: 2,
                   T.PLANT_DIAGNOSTICS: 1, T.ROBOT_DESCRIPTION: 1}, [T.CONTACT_WRENCH, T.EFFORT_COMMAND]),
    }
    assert sorted(plan.topics) == sorted(everything)
    assert plan.node("plant").params["peers"] == ["trajectory", "environment", "compliance", "recorder"]


def test_free_space_with_an_environment_node_reads_no_twist():
    plan = plan_of(load_scenario("bench_inverse_dynamics"), Path("runs/x"), "lockstep", True)
    assert plan.free_space and plan.environment_node and dict(plan.contact) == {"type": "none"}
    g = graph(plan)
    assert g["environment"] == ({T.CONTACT_WRENCH: 2, T.ENVIRONMENT_MARKERS: 1}, [T.EE_POSE])
    assert g["plant"][0][T.EE_TWIST] == 1 and g["plant"][0][T.EE_POSE] == 2  # the recorder alone reads the twist
    assert g["plant"][0][T.EE_WRENCH] == 1  # joint_inverse_dynamics needs no wrench
    assert g["joint_inverse_dynamics"][1] == [T.JOINT_REFERENCE, T.JOINT_STATES]


def test_no_recorder_and_no_environment():
    plan = plan_of(load_scenario("demo"), Path("runs/x"), "realtime", False)
    assert [n.name for n in plan.nodes] == ["trajectory", plan.scenario.scheme, "plant"]
    g = graph(plan)
    assert g["plant"] == ({T.CLOCK: 1, T.JOINT_STATES: 1, T.EE_POSE: 0, T.EE_TWIST: 0, T.EE_WRENCH: 0,
                           T.PLANT_DIAGNOSTICS: 0, T.ROBOT_DESCRIPTION: 0}, [T.EFFORT_COMMAND])
    assert plan.node("plant").params["expected_subscribers"] == [f"{T.CLOCK}=1", f"{T.JOINT_STATES}=1"]
    assert plan.node("plant").params["use_contact"] is False
    assert plan.node("trajectory").params["lookahead_period"] == 0.0  # realtime: no lookahead
    assert T.CONTACT_WRENCH not in plan.topics


def test_a_bad_mode_names_the_key():
    with pytest.raises(ConfigError, match="key 'mode': expected one of lockstep, realtime, got 'fast'"):
        plan_of(load_scenario("demo"), None, "fast")


def test_a_need_no_topic_provides_names_the_scheme(monkeypatch):
    sc = load_scenario("demo")
    law = load_law(sc.scheme)
    monkeypatch.setattr(law, "NEEDS", frozenset({"joint", "torque"}))
    with pytest.raises(ConfigError, match=f"key 'controller.scheme': {sc.scheme} NEEDS 'torque', which no topic"):
        plan_of(sc)
