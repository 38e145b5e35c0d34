"""Sensors and a payload on the node graph: the demo on rpr_payload (the plant) under a law given rpr
(the controller's model lacks the payload), with the default sensor noise and a seed. Lockstep stays
deterministic: two graph runs give the same bag byte for byte, and the graph's bag is core_loop's,
message for message (the machinery of test_graph)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from faultkit import raw_messages
from test_graph import decoded, metadata_counts

from rpr_interfaces import topics as T
from rpr_sim.model.config import config_dir
from rpr_sim.tools.report import load_run
from rpr_sim.tools.runner import run_scenario
from rpr_sim.world.sensors import load_preset

SECONDS = 1.0
SEED = 17


@pytest.fixture(scope="module")
def sensed_runs(tmp_path_factory, demo_yaml):
    base = tmp_path_factory.mktemp("sensed_runs")
    demo = yaml.safe_load((config_dir() / "scenarios" / "demo.yaml").read_text())
    scenario = demo_yaml(base, SECONDS, name="demo_sensed", robot="rpr_payload",
                         controller={**demo["controller"], "robot": "rpr"},
                         sensors={"preset": "default", "seed": SEED})
    plain = demo_yaml(base, SECONDS, name="demo_plain_payload", robot="rpr_payload",
                      controller={**demo["controller"], "robot": "rpr"})
    runs = {}
    for key, path, in_process in (("graph_a", scenario, False), ("graph_b", scenario, False),
                                  ("in_process", scenario, True), ("no_sensors", plain, True)):
        out = base / key
        info = run_scenario(str(path), out, None, in_process, quiet=True, figures=False, placement="off")
        runs[key] = (out, info)
    return runs


@pytest.mark.ros
def test_with_a_seed_two_graph_runs_give_the_same_bag_byte_for_byte(sensed_runs):
    a, b = sensed_runs["graph_a"][0] / "bag", sensed_runs["graph_b"][0] / "bag"
    counts = metadata_counts(a)
    assert counts == metadata_counts(b)
    assert counts[T.JOINT_STATES] == round(SECONDS / 0.001) + 1
    raw_a, raw_b = raw_messages(a), raw_messages(b)
    assert sorted(raw_a) == sorted(raw_b)
    for topic in raw_a:
        assert [m[2] for m in raw_a[topic]] == [m[2] for m in raw_b[topic]], topic


@pytest.mark.ros
def test_with_sensors_the_graph_bag_is_core_loops_message_for_message(sensed_runs):
    graph, inproc = decoded(sensed_runs["graph_a"][0] / "bag"), decoded(sensed_runs["in_process"][0] / "bag")
    assert sorted(graph) == sorted(inproc)
    for topic in graph:
        assert len(graph[topic]) == len(inproc[topic]), topic
        for i, (x, y) in enumerate(zip(graph[topic], inproc[topic], strict=True)):
            assert x == y, f"{topic} message {i}: graph {str(x)[:300]} != core_loop {str(y)[:300]}"
    # and the readings and the answers to them byte for byte
    raw_g, raw_c = raw_messages(sensed_runs["graph_a"][0] / "bag"), raw_messages(sensed_runs["in_process"][0] / "bag")
    for topic in (T.JOINT_STATES, T.EE_WRENCH, T.EE_POSE, T.EFFORT_COMMAND):
        assert [m[2] for m in raw_g[topic]] == [m[2] for m in raw_c[topic]], topic


@pytest.mark.ros
def test_the_graph_publishes_readings_and_the_plant_carries_the_payload(sensed_runs):
    g = load_run(sensed_runs["graph_a"][0] / "bag")
    plain = load_run(sensed_runs["no_sensors"][0] / "bag")
    r = load_preset("default", 3).encoder_resolution
    counts = g.q[:, 0] / r[0]
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)  # joint 1's encoder counts
    assert not np.array_equal(g.effort, plain.effort)
    assert np.max(np.abs(g.q - plain.q)) < 5e-3  # small noise: the arm follows the same path
    params = sensed_runs["graph_a"][0] / "params"
    plant = yaml.safe_load((params / "plant.yaml").read_text())["plant"]["ros__parameters"]
    law = yaml.safe_load((params / "joint_pd_gravity.yaml").read_text())["joint_pd_gravity"]["ros__parameters"]
    assert plant["robot"] == "rpr_payload" and law["robot"] == "rpr"
    assert plant["sensor_seed"] == SEED
    summary = json.loads((sensed_runs["graph_a"][0] / "summaries" / "plant.json").read_text())
    assert summary["sensors"] == {**load_preset("default", 3).as_dict(), "seed": SEED}
