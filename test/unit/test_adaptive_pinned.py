"""The adaptive law's edges (rpr_controllers.adaptive, section 3.3): the projection box at any bound > 0,
the refusal of a non-finite estimate (named, with its time), and the diagnostics of a fresh law."""

from __future__ import annotations

import numpy as np
import pytest

from rpr_controllers.adaptive import Adaptive
from rpr_controllers.base import References, State
from rpr_sim.model import load_robot


@pytest.fixture(scope="module")
def pendulum():
    return load_robot("pendulum")


def reference(t: float) -> References:
    return References(joint=(np.array([np.sin(t)]), np.array([np.cos(t)]), np.array([-np.sin(t)])))


def test_a_bound_below_one_still_clips_every_estimate(pendulum):
    # θ = [I, F, G] = [3, 2, -3.924]: a box of 0.5 clips all three at construction (θ̂(0) = θ)
    law = Adaptive(pendulum, {"theta_bound": 0.5, "theta0_scale": 1.0})
    np.testing.assert_array_equal(law.theta_hat, [0.5, 0.5, -0.5])
    state = State(np.array([0.3]), np.array([0.0]))
    for k in range(5):
        law.compute(0.001 * k, state, reference(0.001 * k), None)
        assert np.all(np.abs(law.theta_hat) <= 0.5)


def test_a_non_finite_estimate_is_refused_with_its_time(pendulum):
    law = Adaptive(pendulum, {"gamma": 1e308})
    state = State(np.array([0.3]), np.array([0.1]))
    law.compute(0.0, state, reference(0.0), None)
    message = (r"^adaptive: the parameter estimate became non-finite at t = 0\.002000 s "
               r"\(lower gamma, or set theta_bound\)$")
    with np.errstate(over="ignore", invalid="ignore"), pytest.raises(FloatingPointError, match=message):
        law.compute(0.002, state, reference(0.002), None)


def test_a_fresh_law_reports_zero_errors_and_its_initial_estimate(pendulum):
    law = Adaptive(pendulum, {"theta0_scale": 0.5})
    labels, values = law.diagnostics()
    assert labels == ["error_joint1", "error_rate_joint1", "sigma_joint1", "theta_I", "theta_F", "theta_G",
                      "theta_error_norm"]
    theta = pendulum.parameters()
    np.testing.assert_allclose(values, [0.0, 0.0, 0.0, *(0.5 * theta), np.linalg.norm(0.5 * theta)])


def test_a_law_without_diagnostics_publishes_no_values(pendulum):
    from rpr_controllers.base import ControlLaw

    class Silent(ControlLaw):
        NAME = "silent"

        def compute(self, t, state, reference, wrench):
            return np.zeros(self.nq)

    labels, values = Silent(pendulum).diagnostics()
    assert labels == [] and values.shape == (0,) and values.dtype == np.float64
