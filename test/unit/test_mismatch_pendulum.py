"""model_from_parameters on the pendulum: θ = [I, F, G] and the point mass it picks.

Only I, F and G enter the pendulum's dynamics; the mass m and the COM distance c are chosen so that
G = −m c |g| holds and the body stays physical (m c² < I):
- same COM c0 when m = −G / (c0 |g|) is positive with m c0² < I;
- else, when G² / (m0 |g|²) = m0 c² >= I (the old mass would put the COM too far out), m = 2 G² / (|g|² I),
  so that m c² = I / 2;
- else the old mass m0, with c = −G / (m0 |g|);
- without gravity (|g| = 0) the old mass, with the COM at the pivot (c = 0).

Each branch and each of its boundaries is pinned below against masses and COMs computed by hand, and the
new model's dynamics against the report's pendulum: B = I, g(q) = G sin q (with gravity), θ returned as given.
Robots with a weak gravity (|g| = 0.5 < 1), none, or the COM at the pivot are built from the pendulum's
description with dataclasses.replace.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from rpr_controllers.mismatch import model_from_parameters, scaled_model, scaled_parameters
from rpr_sim.model import load_robot
from rpr_sim.model.robot import RobotModel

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


# --- the branches at their boundaries, and other gravities -------------------------------------

def variant(model, gravity_z=None, com=None):
    """The pendulum with another gravity and/or COM, the mass kept and G = −m c |g| made consistent."""
    desc = model.description
    p = dict(desc.pendulum)
    gravity = desc.gravity if gravity_z is None else np.array([0.0, 0.0, gravity_z])
    if com is not None:
        p["com"] = com
    p["gravity_torque"] = -p["mass"] * p["com"] * float(np.linalg.norm(gravity))
    return RobotModel(dataclasses.replace(desc, gravity=gravity, pendulum=p))


def assert_dynamics(model, theta, mass, com):
    I, F, G = theta
    p = pend(model)
    assert p["inertia"] == I and p["gravity_torque"] == G
    assert p["mass"] == pytest.approx(mass, rel=1e-12)
    assert p["com"] == pytest.approx(com, rel=1e-12, abs=1e-300)
    np.testing.assert_array_equal(model.parameters(), [I, F, G])
    g = float(np.linalg.norm(model.description.gravity))
    for q in (0.3, -1.1, 2.0):
        np.testing.assert_allclose(model.mass_matrix(np.array([q])), [[I]], rtol=1e-12)
        np.testing.assert_allclose(model.gravity(np.array([q])), [G * math.sin(q) if g > 0 else 0.0],
                                   rtol=1e-9, atol=1e-12)


def test_integer_parameters_are_taken_as_floats_also_in_the_message(pendulum):
    with pytest.raises(ValueError, match="^" + re.escape("expected 3 finite parameters, got [3.0, 2.0]") + "$"):
        model_from_parameters(pendulum, [3, 2])
    new = model_from_parameters(pendulum, [3, 2, -4])
    ref = model_from_parameters(pendulum, [3.0, 2.0, -4.0])
    assert pend(new) == pend(ref)
    np.testing.assert_array_equal(new.parameters(), ref.parameters())


def test_scaled_down_parameters_keep_the_com_with_a_mass_below_1(pendulum):
    I, F, G = pendulum.parameters()
    m0, c0 = pend(pendulum)["mass"], pend(pendulum)["com"]
    theta = (0.5 * I, F, 0.5 * G)
    new = model_from_parameters(pendulum, np.array(theta))
    assert_dynamics(new, theta, 0.5 * m0, c0)


def test_the_same_com_is_kept_when_m_c_squared_is_below_i_even_with_m_above_i(pendulum):
    # m = 2 > I = 1, but m c0² = 0.32 < I: physical, so the COM stays
    _, F, G = pendulum.parameters()
    c0 = pend(pendulum)["com"]
    theta = (1.0, F, 2.0 * G)
    new = model_from_parameters(pendulum, np.array(theta))
    assert_dynamics(new, theta, 2.0, c0)


def test_m_c_squared_exactly_i_is_not_physical_and_takes_the_heavier_mass(pendulum):
    _, F, G0_ = pendulum.parameters()
    c0 = pend(pendulum)["com"]
    g = float(np.linalg.norm(pendulum.description.gravity))
    G = 2.0 * G0_
    I = -G / (c0 * g) * c0 * c0                  # m c0² = I exactly, m = −G / (c0 g) = 2
    theta = (I, F, G)
    new = model_from_parameters(pendulum, np.array(theta))
    mass = 2.0 * G * G / (g * g * I)             # = 2 m = 4
    assert mass == pytest.approx(4.0, rel=1e-12)
    assert_dynamics(new, theta, mass, -G / (mass * g))
    assert pend(new)["mass"] * pend(new)["com"] ** 2 == pytest.approx(I / 2.0, rel=1e-12)


def test_the_old_mass_at_exactly_m0_c_squared_i_is_not_physical_either(pendulum):
    # G > 0 (the COM on the other side: −G/(c0 g) < 0), and G² / (m0 g²) = m0 c² = I exactly
    g = float(np.linalg.norm(pendulum.description.gravity))
    m0 = pend(pendulum)["mass"]
    G = 3.0
    I = G * G / (m0 * g * g)
    theta = (I, 2.0, G)
    new = model_from_parameters(pendulum, np.array(theta))
    mass = 2.0 * G * G / (g * g * I)             # = 2 m0
    assert mass == pytest.approx(2.0 * m0, rel=1e-12)
    assert_dynamics(new, theta, mass, -G / (mass * g))


def test_no_gravity_torque_keeps_the_mass_with_the_com_at_the_pivot(pendulum):
    I, F, _ = pendulum.parameters()
    theta = (I, F, 0.0)
    new = model_from_parameters(pendulum, np.array(theta))
    assert_dynamics(new, theta, pend(pendulum)["mass"], 0.0)
    assert pend(new)["com"] == 0.0


def test_a_gravity_torque_whose_com_mass_underflows_to_zero_keeps_the_mass(pendulum):
    # −G / (c0 g) = 5e-324 / 3.924 rounds to 0: a zero mass would not be physical, the old one is kept
    I, F, _ = pendulum.parameters()
    G = -5e-324
    c0, g = pend(pendulum)["com"], float(np.linalg.norm(pendulum.description.gravity))
    assert -G / (c0 * g) == 0.0
    new = model_from_parameters(pendulum, np.array([I, F, G]))
    assert pend(new)["mass"] == pend(pendulum)["mass"] > 0.0
    assert pend(new)["com"] == 0.0 and pend(new)["gravity_torque"] == G


def test_a_com_at_the_pivot_keeps_the_mass(pendulum):
    at_pivot = variant(pendulum, com=0.0)
    assert pend(at_pivot)["com"] == 0.0 and at_pivot.parameters()[2] == 0.0
    I, F, G = pendulum.parameters()
    new = model_from_parameters(at_pivot, np.array([I, F, G]))
    m0 = pend(pendulum)["mass"]
    assert_dynamics(new, (I, F, G), m0, -G / (m0 * 9.81))
    again = model_from_parameters(model_from_parameters(pendulum, np.array([I, F, 0.0])), np.array([I, F, G]))
    assert pend(again)["mass"] == m0 and pend(again)["com"] == pytest.approx(pend(pendulum)["com"], rel=1e-12)


def test_without_gravity_the_mass_is_kept_and_the_com_goes_to_the_pivot(pendulum):
    weightless = variant(pendulum, gravity_z=0.0)
    assert pend(weightless)["com"] != 0.0 and weightless.parameters()[2] == 0.0
    m0 = pend(pendulum)["mass"]
    for theta in ((3.0, 2.0, 0.0), (1.0, 0.5, 0.0), (3.0, 2.0, -3.924)):
        new = model_from_parameters(weightless, np.array(theta))
        assert_dynamics(new, theta, m0, 0.0)
        assert pend(new)["mass"] == m0 and pend(new)["com"] == 0.0


def test_a_weak_gravity_below_1_keeps_the_com_when_that_is_physical(pendulum):
    weak = variant(pendulum, gravity_z=-0.5)
    c0, m0 = pend(weak)["com"], pend(weak)["mass"]
    G = -2.0 * m0 * c0 * 0.5                     # twice the torque: m = 2 m0 at the same COM
    theta = (3.0, 2.0, G)
    new = model_from_parameters(weak, np.array(theta))
    assert_dynamics(new, theta, 2.0 * m0, c0)


def test_a_weak_gravity_below_1_raises_the_mass_when_the_old_one_is_not_physical(pendulum):
    weak = variant(pendulum, gravity_z=-0.5)
    m0 = pend(weak)["mass"]
    G, I = 1.0, 3.0                              # COM on the other side; G² / (m0 g²) = 4 >= I
    new = model_from_parameters(weak, np.array([I, 2.0, G]))
    mass = 2.0 * G * G / (0.25 * I)              # 8/3
    assert_dynamics(new, (I, 2.0, G), mass, -G / (mass * 0.5))
    assert pend(new)["com"] == pytest.approx(-0.75, rel=1e-12)
    G = 0.5                                      # G² / (m0 g²) = 1 < I: the old mass, c = −G / (m0 g)
    new = model_from_parameters(weak, np.array([I, 2.0, G]))
    assert_dynamics(new, (I, 2.0, G), m0, -G / (m0 * 0.5))


def test_integer_mass_scales_are_taken_as_floats_also_in_the_message(pendulum):
    message = "mass_scale: every factor must be finite and > 0, got "
    with pytest.raises(ValueError, match="^" + re.escape(message + "[0.0]") + "$"):
        scaled_model(pendulum, [0])
    with pytest.raises(ValueError, match="^" + re.escape(message + "[-2.0]") + "$"):
        scaled_parameters(pendulum, -2)
    np.testing.assert_array_equal(scaled_parameters(pendulum, [2]), scaled_parameters(pendulum, 2.0))
