"""The scenario's ``environment.node`` (rpr_sim.tools.scenario): free space run as an environment node that
answers zero wrenches, in the graph (rpr_sim.tools.runner.graph_spec) and in-process (rpr_sim.tools.core_loop),
without changing the motion; and the errors that name the key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_interfaces import topics as T
from rpr_interfaces.bag import read_arrays
from rpr_sim.model.config import ConfigError, config_dir
from rpr_sim.tools import core_loop
from rpr_sim.tools.runner import graph_spec
from rpr_sim.tools.scenario import load_scenario
from rpr_sim.world.contact import NoContact, PlaneContact

PLANE = {"type": "spring_plane", "axis": "z", "side": -1, "position": 0.5, "stiffness": 1000.0}


def bench_with(tmp_path: Path, environment: dict | None, seconds: float = 0.05) -> Path:
    data = yaml.safe_load((config_dir() / "scenarios" / "bench_inverse_dynamics.yaml").read_text())
    data["duration"] = seconds
    if environment is None:
        data.pop("environment")
    else:
        data["environment"] = environment
    path = tmp_path / f"bench_{len(list(tmp_path.glob('*.yaml')))}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_bench_scenario_runs_the_environment_node_with_no_contact(tmp_path):
    sc = load_scenario("bench_inverse_dynamics")
    assert sc.free_space and sc.environment_node and sc.environment == {"type": "none"}
    nodes = {n.name: n for n in graph_spec(sc, tmp_path, "lockstep")}
    assert sorted(nodes) == ["environment", "joint_inverse_dynamics", "plant", "recorder", "trajectory"]
    assert nodes["environment"].params["contact"] == "{type: none}"  # node is not a contact-model key
    assert nodes["plant"].params["use_contact"] is True
    assert isinstance(core_loop.build_world(sc).contact, NoContact)


@pytest.mark.parametrize(("environment", "node", "model"), [
    (None, False, None), ({"type": "none"}, False, None), ({"type": "none", "node": False}, False, None),
    ({"type": "none", "node": True}, True, NoContact), (PLANE, True, PlaneContact),
    ({**PLANE, "node": True}, True, PlaneContact)])
def test_node_defaults_to_a_node_for_a_contact_model_only(tmp_path, environment, node, model):
    sc = load_scenario(bench_with(tmp_path, environment))
    assert sc.environment_node is node
    assert "node" not in sc.environment
    contact = core_loop.build_world(sc).contact
    assert contact is None if model is None else isinstance(contact, model)
    names = [n.name for n in graph_spec(sc, tmp_path, "lockstep")]
    assert ("environment" in names) is node


def test_zero_wrenches_of_the_node_leave_the_motion_bit_identical(tmp_path):
    free = core_loop.run(load_scenario(bench_with(tmp_path, {"type": "none"})), tmp_path / "free")
    node = core_loop.run(load_scenario(bench_with(tmp_path, {"type": "none", "node": True})), tmp_path / "node")
    assert T.CONTACT_WRENCH not in free.published and T.ENVIRONMENT_MARKERS not in free.published
    assert node.published[T.CONTACT_WRENCH] == node.published[T.JOINT_STATES] == 51
    assert node.published[T.ENVIRONMENT_MARKERS] == 1
    a, b = read_arrays(tmp_path / "free", T.JOINT_STATES), read_arrays(tmp_path / "node", T.JOINT_STATES)
    for key in ("position", "velocity", "effort"):
        assert np.array_equal(a[key], b[key]), key
    wrench = read_arrays(tmp_path / "node", T.CONTACT_WRENCH)
    ee = read_arrays(tmp_path / "node", T.EE_WRENCH)
    for arrays in (wrench, ee):
        for key in ("wrench.force.x", "wrench.force.z", "wrench.torque.y"):
            assert np.all(arrays[key] == 0.0) and not np.any(np.signbit(arrays[key])), key  # +0.0, no -0.0


@pytest.mark.parametrize(("environment", "words"), [
    ({"type": "none", "node": "yes"}, "expected true or false, got 'yes'"),
    ({**PLANE, "node": False}, "a contact model (spring_plane) runs in the environment node: node: false needs "
                               "type: none"),
    ({"type": "none", "nod": True}, "unknown key")])
def test_a_bad_node_key_names_it(tmp_path, environment, words):
    path = bench_with(tmp_path, environment)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    message = str(info.value)
    assert words in message and str(path) in message, message
    assert "'environment.no" in message, message
