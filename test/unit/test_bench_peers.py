"""The benchmark's peers model the same robot as ours: B, g and RNEA within 1e-9 at random states.

Fast checks only (no timing: the benchmark itself is `make bench`). Drake and the Robotics Toolbox are
benchmark-only dependencies (bench/requirements.txt); their checks are skipped where they are not
installed.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bench.peers import TOLERANCE, BenchSpec, load_peer, random_states, validate
from rpr_sim.model import load_robot
from rpr_sim.tools.scenario import load_scenario


@pytest.fixture(scope="module")
def model():
    return load_robot("rpr")


@pytest.fixture(scope="module")
def spec():
    return BenchSpec.from_scenario(load_scenario("bench_inverse_dynamics"))


def _peer(name: str, model):
    mod = load_peer(name)
    ok, why = mod.available()
    if not ok:
        pytest.skip(why)
    return mod.Peer(model)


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


@pytest.mark.parametrize("name", ["lean", "drake", "rtb"])
def test_peer_is_the_same_robot(name, model):
    peer = _peer(name, model)
    errs = validate(peer, model, count=10)
    assert max(errs.values()) <= TOLERANCE, errs


def test_random_states_are_inside_the_limits(model):
    for q, _, _ in random_states(model, 50):
        assert np.all(q >= model.lower) and np.all(q <= model.upper)


@pytest.mark.parametrize("name", ["lean", "rtb"])
def test_peer_loop_tracks_like_ours(name, model, spec):
    """A few steps of each Python peer's loop follow the same trajectory as rpr_sim.tools.core_loop."""
    from rpr_sim.tools import core_loop

    peer = _peer(name, model)
    short = dataclasses.replace(spec, steps=50)
    run = peer.run(short)
    sc = dataclasses.replace(load_scenario("bench_inverse_dynamics"), duration=0.05)
    ours = core_loop.run(sc, None, record=False)
    np.testing.assert_allclose(run.q[-1], ours.final_q, atol=1e-9)
