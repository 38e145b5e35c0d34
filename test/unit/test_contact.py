"""Unit tests for rpr_sim.world.contact: the environment models of sections 5.1-5.4."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpr_sim.model.config import ConfigError, Section
from rpr_sim.world.contact import NoContact, PlaneContact, contact_from_config


def section(data: dict) -> Section:
    return Section(data, file="scenario.yaml", path="environment")


FLOOR = dict(normal=[0.0, 0.0, 1.0], offset=0.1, stiffness=1000.0)  # environment is z < 0.1


def test_no_contact_is_zero():
    env = NoContact()
    w = env.wrench_on_ee(np.array([0.0, 0.0, -5.0]), np.array([1.0, 2.0, 3.0]))
    assert w.shape == (6,)
    np.testing.assert_array_equal(w, 0.0)
    assert env.penetration(np.zeros(3)) == -math.inf
    assert env.describe() == {"type": "none"}


def test_plane_zero_force_outside_and_on_surface():
    env = PlaneContact(**FLOOR, damping=[5.0, 5.0, 5.0])
    for p in ([0.3, 0.0, 0.2], [0.0, -1.0, 0.1000001], [0.0, 0.0, 0.1]):
        w = env.wrench_on_ee(np.array(p), np.array([1.0, -1.0, -2.0]))  # moving, but damping only in contact
        np.testing.assert_array_equal(w, 0.0)
        assert not env.in_contact(np.array(p))


def test_plane_spring_force_is_k_delta_along_normal():
    env = PlaneContact(**FLOOR)
    p = np.array([0.4, -0.2, 0.07])  # 3 cm inside
    assert env.penetration(p) == pytest.approx(0.03)
    w = env.wrench_on_ee(p, np.zeros(3))
    np.testing.assert_allclose(w, [0, 0, 30.0, 0, 0, 0], atol=1e-12)
    # the force grows linearly with the penetration
    w2 = env.wrench_on_ee(np.array([0.4, -0.2, 0.04]), np.zeros(3))
    assert w2[2] == pytest.approx(60.0)


def test_plane_oblique_normal_is_normalised():
    n = np.array([1.0, 1.0, 0.0])
    env = PlaneContact(n * 3.0, offset=0.0, stiffness=200.0)   # environment: x + y < 0
    np.testing.assert_allclose(env.normal, n / math.sqrt(2))
    p = np.array([-0.01, -0.01, 0.5])
    delta = 0.02 / math.sqrt(2)
    assert env.penetration(p) == pytest.approx(delta)
    f = env.wrench_on_ee(p, np.zeros(3))[:3]
    np.testing.assert_allclose(f, 200.0 * delta * n / math.sqrt(2), rtol=1e-12)


def test_plane_damping_only_in_contact_and_opposes_velocity():
    env = PlaneContact(**FLOOR, damping=[2.0, 3.0, 4.0])
    v = np.array([0.5, -1.0, -0.25])
    inside = np.array([0.0, 0.0, 0.09])
    f = env.wrench_on_ee(inside, v)[:3]
    np.testing.assert_allclose(f, [-1.0, 3.0, 10.0 + 1.0], atol=1e-12)
    outside = np.array([0.0, 0.0, 0.11])
    np.testing.assert_array_equal(env.wrench_on_ee(outside, v), 0.0)


def test_unilateral_clamp_and_bilateral():
    # leaving the surface fast: spring 1000 * 0.001 = 1 N up, damping 100 * 0.5 = 50 N down
    p = np.array([0.0, 0.0, 0.099])
    v = np.array([0.2, 0.0, 0.5])
    uni = PlaneContact(**FLOOR, damping=100.0)
    f = uni.wrench_on_ee(p, v)[:3]
    assert f[2] == 0.0                       # normal part clamped: the surface does not pull
    assert f[0] == pytest.approx(-20.0)      # tangential damping untouched by the clamp
    bi = PlaneContact(**FLOOR, damping=100.0, unilateral=False)
    f = bi.wrench_on_ee(p, v)[:3]
    assert f[2] == pytest.approx(1.0 - 50.0)
    # pressing in: the clamp does nothing
    f_in = uni.wrench_on_ee(p, np.array([0.0, 0.0, -0.1]))[:3]
    assert f_in[2] == pytest.approx(1.0 + 10.0)


def test_plane_rejects_bad_arguments():
    with pytest.raises(ValueError, match="normal"):
        PlaneContact([0, 0, 0], 0.0, 10.0)
    with pytest.raises(ValueError, match="stiffness"):
        PlaneContact([0, 0, 1], 0.0, -1.0)
    with pytest.raises(ValueError, match="damping"):
        PlaneContact([0, 0, 1], 0.0, 1.0, damping=[1.0, -1.0, 0.0])
    with pytest.raises(ValueError, match="damping"):
        PlaneContact([0, 0, 1], 0.0, 1.0, damping=[1.0, 2.0])


def test_describe_is_plain_data():
    env = PlaneContact(**FLOOR, damping=[1, 2, 3])
    d = env.describe()
    assert d["type"] == "plane"
    assert d["normal"] == [0.0, 0.0, 1.0]
    assert d["offset"] == 0.1 and d["stiffness"] == 1000.0
    assert d["point"] == pytest.approx([0.0, 0.0, 0.1])
    assert d["damping"] == [[1.0, 0, 0], [0, 2.0, 0], [0, 0, 3.0]]
    assert d["unilateral"] is True


# ------------------------------------------------------------------------------------------ config

def test_config_none():
    assert isinstance(contact_from_config(section({"type": "none"})), NoContact)
    with pytest.raises(ConfigError) as info:
        contact_from_config(section({"type": "none", "stiffness": 1.0}))
    assert info.value.key == "environment.stiffness"


def test_config_spring_plane_51():
    # free space below a surface at z = 0.3: the environment is z > 0.3, pushing the arm down (-z)
    env = contact_from_config(section({"type": "spring_plane", "axis": "z", "side": -1, "position": 0.3,
                                       "stiffness": 500.0}))
    assert isinstance(env, PlaneContact)
    np.testing.assert_allclose(env.normal, [0, 0, -1])
    assert env.describe()["type"] == "spring_plane"
    np.testing.assert_array_equal(env.wrench_on_ee(np.array([0.1, 0.1, 0.29]), np.zeros(3)), 0.0)
    w = env.wrench_on_ee(np.array([0.1, 0.1, 0.32]), np.array([1.0, 1.0, 1.0]))
    np.testing.assert_allclose(w, [0, 0, -10.0, 0, 0, 0], atol=1e-12)  # no damping at all


def test_config_spring_damper_52():
    env = contact_from_config(section({"type": "spring_damper", "axis": "z", "side": 1, "position": 0.1,
                                       "stiffness": 1000.0, "damping": [1.0, 2.0, 3.0]}))
    f = env.wrench_on_ee(np.array([0.0, 0.0, 0.09]), np.array([1.0, 1.0, -1.0]))[:3]
    np.testing.assert_allclose(f, [-1.0, -2.0, 10.0 + 3.0], atol=1e-12)
    scalar = contact_from_config(section({"type": "spring_damper", "axis": "x", "side": 1, "position": 0.5,
                                          "stiffness": 10.0, "damping": 4.0}))
    np.testing.assert_allclose(scalar.damping, 4.0 * np.eye(3))


def test_config_spring_friction_53_friction_only_tangential():
    # 5.3-5.4: a spring along x (wall at x = 0.45, free space at x < 0.45), viscous friction on y, z
    env = contact_from_config(section({"type": "spring_friction", "axis": "x", "side": -1, "position": 0.45,
                                       "stiffness": 800.0, "friction": 5.0}))
    np.testing.assert_allclose(env.normal, [-1, 0, 0])
    np.testing.assert_allclose(env.damping, np.diag([0.0, 5.0, 5.0]))
    p = np.array([0.46, 0.0, 0.2])             # 1 cm into the wall
    f = env.wrench_on_ee(p, np.array([0.3, 0.2, -0.1]))[:3]
    # x: spring only (-8 N: pushes back to free space), no damping from v_x; y, z: friction only
    np.testing.assert_allclose(f, [-8.0, -1.0, 0.5], atol=1e-12)
    np.testing.assert_array_equal(env.wrench_on_ee(np.array([0.44, 0.0, 0.2]), np.array([0, 1.0, 1.0])), 0.0)


def test_config_spring_friction_oblique_axis():
    env = contact_from_config(section({"type": "spring_friction", "axis": [0, 1, 1], "side": 1,
                                       "position": 0.0, "stiffness": 100.0, "friction": 2.0}))
    n = np.array([0, 1, 1]) / math.sqrt(2)
    # velocity along the normal meets no friction; tangential velocity does
    p_in = -0.01 * n
    f_normal = env.wrench_on_ee(p_in, -0.3 * n)[:3]
    np.testing.assert_allclose(f_normal, 100.0 * 0.01 * n, atol=1e-12)
    t = np.array([1.0, 0.0, 0.0])
    f_tan = env.wrench_on_ee(p_in, t)[:3]
    np.testing.assert_allclose(f_tan, 100.0 * 0.01 * n - 2.0 * t, atol=1e-12)


@pytest.mark.parametrize("data, key", [
    ({"stiffness": 1.0}, "environment.type"),
    ({"type": "wall"}, "environment.type"),
    ({"type": "spring_plane", "axis": "w", "side": 1, "position": 0, "stiffness": 1}, "environment.axis"),
    ({"type": "spring_plane", "axis": [0, 0, 0], "side": 1, "position": 0, "stiffness": 1},
     "environment.axis"),
    ({"type": "spring_plane", "axis": [0, 1], "side": 1, "position": 0, "stiffness": 1}, "environment.axis"),
    ({"type": "spring_plane", "axis": "z", "side": 2, "position": 0, "stiffness": 1}, "environment.side"),
    ({"type": "spring_plane", "axis": "z", "side": 1, "stiffness": 1}, "environment.position"),
    ({"type": "spring_plane", "axis": "z", "side": 1, "position": 0, "stiffness": -1},
     "environment.stiffness"),
    ({"type": "spring_plane", "axis": "z", "side": 1, "position": 0, "stiffness": "stiff"},
     "environment.stiffness"),
    ({"type": "spring_plane", "axis": "z", "side": 1, "position": 0, "stiffness": 1, "damping": 1},
     "environment.damping"),
    ({"type": "spring_damper", "axis": "z", "side": 1, "position": 0, "stiffness": 1, "damping": [1, -1, 0]},
     "environment.damping"),
    ({"type": "spring_damper", "axis": "z", "side": 1, "position": 0, "stiffness": 1, "damping": [1, 1]},
     "environment.damping"),
    ({"type": "spring_damper", "axis": "z", "side": 1, "position": 0, "stiffness": 1}, "environment.damping"),
    ({"type": "spring_friction", "axis": "x", "side": 1, "position": 0, "stiffness": 1, "friction": -2},
     "environment.friction"),
    ({"type": "spring_friction", "axis": "x", "side": 1, "position": 0, "stiffness": 1, "friction": 1,
      "damping": 1}, "environment.damping"),
    ({"type": "spring_friction", "axis": "x", "side": 1, "position": 0, "stiffness": 1, "friction": 1,
      "unilateral": "yes"}, "environment.unilateral"),
])
def test_config_errors_name_the_key(data, key):
    with pytest.raises(ConfigError) as info:
        contact_from_config(section(data))
    assert info.value.key == key, str(info.value)
    assert "scenario.yaml" in str(info.value)
