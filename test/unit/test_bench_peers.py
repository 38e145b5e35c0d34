"""The benchmark's plumbing: its scenario, its reference, and the peer interface on the lean peer.

The lean peer wraps the same Pinocchio model as ours, so `validate` against it only shows that the
plumbing works (random states, B, g, RNEA through the peer interface, the loop) and that `validate`
tells a different robot apart; it says nothing about our model. The independent peers, Drake and the
Robotics Toolbox, are benchmark-only dependencies (bench/requirements.txt): `make bench` runs their
same-robot check and their loop and reports both in its table (bench/__main__.py, section 1).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bench.peers import TOLERANCE, BenchSpec, load_peer, random_states, validate
from rpr_controllers.mismatch import scaled_model
from rpr_sim.model import load_robot
from rpr_sim.tools.scenario import load_scenario


@pytest.fixture(scope="module")
def model():
    return load_robot("rpr")


@pytest.fixture(scope="module")
def spec():
    return BenchSpec.from_scenario(load_scenario("bench_inverse_dynamics"))


def test_bench_scenario_is_the_issue_s(spec):
    np.testing.assert_array_equal(spec.q0, [0.0, 0.15, 0.0])
    np.testing.assert_array_equal(spec.offset, spec.q0)
    np.testing.assert_array_equal(spec.amplitude, [0.5, 0.05, 0.5])
    np.testing.assert_allclose(spec.omega, 2 * np.pi * np.array([0.5, 0.4, 0.3]))
    np.testing.assert_array_equal(spec.KP, [100.0] * 3)
    np.testing.assert_array_equal(spec.KD, [20.0] * 3)
    assert spec.dt == 0.001 and spec.steps == 10000
    q2 = spec.reference_table()[:, 1]
    assert q2.min() >= 0.1 - 1e-12 and q2.max() <= 0.2 + 1e-12  # inside the stroke [-0.25, 0.25]


def test_reference_derivatives_are_consistent(spec):
    h = 1e-6
    for t in (0.0, 0.37, 2.5):
        p0, v0, a0 = spec.reference(t)
        p1, v1, _ = spec.reference(t + h)
        np.testing.assert_allclose((p1 - p0) / h, v0, atol=1e-5)
        np.testing.assert_allclose((v1 - v0) / h, a0, atol=1e-4)


def test_lean_peer_plumbing_validate_agrees_with_the_same_model_and_tells_a_wrong_one_apart(model):
    """Plumbing only: the lean peer IS our Pinocchio model, so agreement is expected by construction.
    The check can fail: a lean peer of the arm with 10 % heavier links is told apart."""
    lean = load_peer("lean")
    assert lean.available()[0]
    errs = validate(lean.Peer(model), model, count=10)
    assert max(errs.values()) <= TOLERANCE, errs
    heavier = validate(lean.Peer(scaled_model(model, 1.1)), model, count=10)
    assert min(heavier.values()) > 1e-3, heavier


def test_random_states_are_inside_the_limits(model):
    for q, _, _ in random_states(model, 50):
        assert np.all(q >= model.lower) and np.all(q <= model.upper)


def test_lean_peer_plumbing_loop_tracks_like_ours(model, spec):
    """Plumbing only: a few steps of the lean peer's loop (the same law and RK4 on the same Pinocchio
    model) follow the same trajectory as rpr_sim.tools.core_loop."""
    from rpr_sim.tools import core_loop

    peer = load_peer("lean").Peer(model)
    short = dataclasses.replace(spec, steps=50)
    run = peer.run(short)
    sc = dataclasses.replace(load_scenario("bench_inverse_dynamics"), duration=0.05)
    ours = core_loop.run(sc, None, record=False)
    np.testing.assert_allclose(run.q[-1], ours.final_q, atol=1e-9)
    assert np.abs(run.q[-1] - run.q[0]).max() > 1e-3  # it moved: the comparison is not of two rests
