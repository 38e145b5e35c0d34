"""model_from_parameters on the pendulum: θ = [I, F, G] and the point mass it picks.

Only I, F and G enter the pendulum's dynamics; the mass m and the COM distance c are chosen so that
G = −m c |g| holds and the body stays physical (m c² < I):
- same COM c0 when m = −G / (c0 |g|) is positive with m c0² < I;
- else, when G² / (m0 |g|²) = m0 c² >= I (the old mass would put the COM too far out), m = 2 G² / (|g|² I),
  so that m c² = I / 2;
- else the old mass m0, with c = −G / (m0 |g|).
"""

from __future__ import annotations

import numpy as np
import pytest

from rpr_controllers.mismatch import model_from_parameters
from rpr_sim.model import load_robot

G0 = 9.81


@pytest.fixture(scope="module")
def pendulum():
    return load_robot("pendulum")


def pend(model):
    return model.description.pendulum


def test_scaled_parameters_keep_the_com_and_scale_the_mass(pendulum):
    I, F, G = pendulum.parameters()
    m0, c0 = pend(pendulum)["mass"], pend(pendulum)["com"]
    new = model_from_parameters(pendulum, np.array([1.2 * I, F, 1.2 * G]))
    assert pend(new)["mass"] == pytest.approx(1.2 * m0, rel=1e-12)
    assert pend(new)["com"] == pytest.approx(c0, rel=1e-12)
    np.testing.assert_allclose(new.parameters(), [1.2 * I, F, 1.2 * G], rtol=1e-12)


def test_a_small_inertia_moves_the_com_in_with_a_heavier_mass(pendulum):
    _, F, G = pendulum.parameters()
    m0, c0 = pend(pendulum)["mass"], pend(pendulum)["com"]
    small = 0.5 * m0 * c0 * c0                        # below m0 c0²: the same COM is not physical
    new = model_from_parameters(pendulum, np.array([small, F, G]))
    m, c = pend(new)["mass"], pend(new)["com"]
    assert m == pytest.approx(2.0 * G * G / (G0 * G0 * small), rel=1e-12)   # = 4 m0
    assert m == pytest.approx(4.0 * m0, rel=1e-12)
    assert c == pytest.approx(-G / (m * G0), rel=1e-12)                      # = c0 / 4
    assert m * c * c == pytest.approx(small / 2.0, rel=1e-12)


def test_a_gravity_torque_of_the_other_sign_keeps_the_mass_and_flips_the_com(pendulum):
    I, F, G = pendulum.parameters()
    m0, c0 = pend(pendulum)["mass"], pend(pendulum)["com"]
    new = model_from_parameters(pendulum, np.array([I, F, -G]))
    assert pend(new)["mass"] == m0
    assert pend(new)["com"] == pytest.approx(-c0, rel=1e-12)


def test_the_parameters_are_checked(pendulum):
    I, F, G = pendulum.parameters()
    for theta in ([I, F], [I, F, np.nan]):
        with pytest.raises(ValueError, match=r"^expected 3 finite parameters, got "):
            model_from_parameters(pendulum, np.array(theta))
    with pytest.raises(ValueError, match=r"^a pendulum needs I > 0 and F >= 0, got I = 0, F = 2$"):
        model_from_parameters(pendulum, np.array([0.0, 2.0, G]))
    with pytest.raises(ValueError, match=r"^a pendulum needs I > 0 and F >= 0, got I = 3, F = -0.1$"):
        model_from_parameters(pendulum, np.array([3.0, -0.1, G]))
    for friction in (0.0, 0.5):  # no friction, and friction below 1, are fine
        assert model_from_parameters(pendulum, np.array([I, friction, G])).parameters()[1] == friction
