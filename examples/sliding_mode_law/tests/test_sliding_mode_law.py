"""The sliding-mode law's tests, written with rpr_arm's test kit alone (rpr_arm.testing: the fixtures
rpr_law_contract, rpr_scenario and rpr_compare, which pytest finds by itself once rpr_arm is installed).

The expectations come from the theory in the law's docstring, not from a recorded run: in the boundary
layer |s_i| <= φ_i, and there |q̃_i| <= φ_i / Λ_i; inverse dynamics under the same mass mismatch has no
such bound.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rpr_arm.testing import law_of

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
SLIDING = SCENARIOS / "sliding_mode_mismatch.yaml"
INVERSE_DYNAMICS = SCENARIOS / "inverse_dynamics_mismatch.yaml"
SECONDS = 4.0  # of the scenario's 10 s (a sine of 0.3 Hz: more than one period of each joint's)


def test_the_law_keeps_the_contract(rpr_law_contract):
    rpr_law_contract("sliding_mode")  # on the RPR arm, through the controller node too
    rpr_law_contract("sliding_mode", robot="pendulum", node=False)  # a one-joint robot
    scheme, params = law_of(SLIDING)
    rpr_law_contract(scheme, params=params, node=False)  # the scenario's gains


def test_s_stays_in_the_boundary_layer_and_the_error_within_phi_over_lambda(rpr_scenario):
    run = rpr_scenario(SLIDING, duration=SECONDS)
    _, params = law_of(SLIDING)
    phi, lam = np.array(params["phi"], dtype=float), np.array(params["Lambda"], dtype=float)
    state = run.arrays("/controller/state")  # the law's diagnostics: error_<joint>, s_<joint>
    labels = list(state["name"][0])
    s = state["position"][:, [labels.index(f"s_joint{i}") for i in (1, 2, 3)]]
    error = state["position"][:, [labels.index(f"error_joint{i}") for i in (1, 2, 3)]]
    assert len(s) == round(SECONDS / 0.001) + 1
    assert np.all(np.abs(s) <= phi), np.abs(s).max(axis=0)  # it starts on the reference: s(0) = 0
    assert np.all(np.abs(error) <= phi / lam), np.abs(error).max(axis=0)
    assert run.joint_error_max() == np.abs(error).max(axis=0).tolist()  # the metrics say the same


def test_it_beats_inverse_dynamics_under_the_same_mismatch(rpr_compare):
    sliding, theirs = law_of(SLIDING), law_of(INVERSE_DYNAMICS)
    assert sliding[1]["mass_scale"] == theirs[1]["mass_scale"]  # the same wrong controller model
    cmp = rpr_compare(SLIDING, {"sliding_mode": sliding, "inverse_dynamics": theirs}, duration=SECONDS)
    rms = cmp.rms()
    assert cmp.best() == "sliding_mode" and rms["sliding_mode"] < rms["inverse_dynamics"] / 5, cmp.table()


def test_the_graph_runs_it_in_the_generic_controller_node_as_in_process(rpr_scenario):
    graph = rpr_scenario(SLIDING, graph=True, duration=1.0)
    alone = rpr_scenario(SLIDING, duration=1.0)
    assert graph.info["mode"] == "lockstep" and alone.info["mode"] == "in-process"
    assert graph.info["exit_codes"] == {"trajectory": 0, "sliding_mode": 0, "recorder": 0, "plant": 0}
    for topic in ("/effort_command", "/joint_states", "/controller/state"):
        a, b = graph.arrays(topic), alone.arrays(topic)
        assert np.array_equal(a["header.stamp"], b["header.stamp"]), topic
        for field in ("position", "velocity", "effort"):
            assert np.array_equal(a[field], b[field], equal_nan=True), (topic, field)
