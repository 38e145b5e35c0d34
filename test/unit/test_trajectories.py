"""Unit tests for rpr_sim.world.trajectories: analytic derivatives, exact integration, config, validation."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_sim.model.config import ConfigError, Section
from rpr_sim.world.trajectories import (
    Circle,
    Quintic,
    Reference,
    Setpoint,
    SetpointSequence,
    SquareWaveAcceleration,
    SumOfSines,
    UnreachableReferenceError,
    reference_from_config,
    section_4_2,
    validate_reference,
)


def central_diff(ref: Reference, t: float, h: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """(d position / dt, d velocity / dt) by central differences."""
    p1, v1, _ = ref.sample(t + h)
    p0, v0, _ = ref.sample(t - h)
    return (p1 - p0) / (2 * h), (v1 - v0) / (2 * h)


def assert_derivatives(ref: Reference, times, rtol: float = 1e-6, atol: float = 1e-6) -> None:
    for t in times:
        _, v, a = ref.sample(t)
        dp, dv = central_diff(ref, t)
        np.testing.assert_allclose(v, dp, rtol=rtol, atol=atol, err_msg=f"velocity at t={t}")
        np.testing.assert_allclose(a, dv, rtol=rtol, atol=atol, err_msg=f"acceleration at t={t}")


def check_shapes(ref: Reference, t: float = 0.3) -> None:
    out = ref.sample(t)
    assert len(out) == 3
    for x in out:
        assert isinstance(x, np.ndarray)
        assert x.shape == (ref.dim,)
        assert x.dtype == np.float64


def section(data: dict, path: str = "reference") -> Section:
    return Section(data, file="scenario.yaml", path=path)


# ----------------------------------------------------------------------------------------- Setpoint

def test_setpoint_constant_and_zero_derivatives():
    ref = Setpoint([0.1, -0.2, 0.3])
    check_shapes(ref)
    for t in (0.0, 1.0, 1e6):
        p, v, a = ref.sample(t)
        np.testing.assert_array_equal(p, [0.1, -0.2, 0.3])
        np.testing.assert_array_equal(v, 0.0)
        np.testing.assert_array_equal(a, 0.0)
    assert ref.kind == "joint" and ref.duration == 0.0


def test_setpoint_returns_fresh_arrays():
    ref = Setpoint([1.0, 2.0, 3.0])
    p, v, _ = ref.sample(0.0)
    p[0] = 99.0
    v[0] = 99.0
    p2, v2, _ = ref.sample(0.0)
    assert p2[0] == 1.0 and v2[0] == 0.0


def test_force_setpoint_dim6():
    ref = Setpoint([-2, 0, 0, 0, 0, 0], kind="force")
    assert ref.dim == 6 and ref.kind == "force"
    with pytest.raises(ValueError, match="kind"):
        Setpoint([0, 0, 0], kind="torque")


def test_setpoint_sequence_switches_at_times():
    ref = SetpointSequence([0.0, 5.0], [[0.1, 0.2, 0.3], [0.1, 0.2, 0.25]], kind="cartesian")
    check_shapes(ref)
    np.testing.assert_array_equal(ref.sample(-1.0)[0], [0.1, 0.2, 0.3])  # before the first: first holds
    np.testing.assert_array_equal(ref.sample(4.999)[0], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(ref.sample(5.0)[0], [0.1, 0.2, 0.25])  # switch is right-continuous
    np.testing.assert_array_equal(ref.sample(100.0)[0], [0.1, 0.2, 0.25])
    np.testing.assert_array_equal(ref.sample(5.0)[1], 0.0)
    np.testing.assert_array_equal(ref.sample(5.0)[2], 0.0)
    assert ref.duration == 5.0


@pytest.mark.parametrize("times, values, key", [
    ([0.0, 5.0, 5.0], [[0.0], [1.0], [2.0]], "times"),
    ([1.0, 0.5], [[0.0], [1.0]], "times"),
    ([-1.0], [[0.0]], "times"),
    ([0.0, 1.0], [[0.0]], "values"),
    ([0.0, 1.0], [[0.0], [1.0, 2.0]], "values[1]"),
])
def test_setpoint_sequence_rejects(times, values, key):
    with pytest.raises(ValueError, match=re.escape(key)):
        SetpointSequence(times, values)


# ------------------------------------------------------------------------------------- SumOfSines

def test_sum_of_sines_values_and_derivatives():
    ref = SumOfSines([0.1, 0.0, -0.2], [0.5, 0.1, 0.3], [0.5, 1.0, 0.25], [0.0, 0.3, 1.0])
    check_shapes(ref)
    t = 0.7
    p, v, a = ref.sample(t)
    w = 2 * math.pi * np.array([0.5, 1.0, 0.25])
    A = np.array([0.5, 0.1, 0.3])
    ph = np.array([0.0, 0.3, 1.0])
    np.testing.assert_allclose(p, [0.1, 0.0, -0.2] + A * np.sin(w * t + ph), rtol=0, atol=1e-15)
    np.testing.assert_allclose(v, A * w * np.cos(w * t + ph), rtol=1e-14)
    np.testing.assert_allclose(a, -A * w * w * np.sin(w * t + ph), rtol=1e-14)
    assert_derivatives(ref, np.linspace(0.0, 5.0, 23))


def test_sum_of_sines_multiple_components_per_joint():
    # joint 1: two components; joint 2: a scalar amplitude repeated over three frequencies; joint 3: one
    ref = SumOfSines([0.0, 0.0, 1.0], [[0.2, 0.1], 0.05, 0.3], [[0.5, 2.0], [1.0, 2.0, 3.0], 0.1],
                     [[0.0, 1.0], 0.0, 0.0])
    t = 1.3
    p, _, _ = ref.sample(t)
    s = math.sin
    expected = [
        0.2 * s(2 * math.pi * 0.5 * t) + 0.1 * s(2 * math.pi * 2.0 * t + 1.0),
        0.05 * (s(2 * math.pi * 1.0 * t) + s(2 * math.pi * 2.0 * t) + s(2 * math.pi * 3.0 * t)),
        1.0 + 0.3 * s(2 * math.pi * 0.1 * t),
    ]
    np.testing.assert_allclose(p, expected, atol=1e-14)
    assert_derivatives(ref, np.linspace(0.0, 3.0, 17))


def test_sum_of_sines_rejects_mismatched_components():
    with pytest.raises(ValueError, match=r"(amplitude|frequency_hz)\[0\]"):
        SumOfSines([0.0, 0.0], [[0.2, 0.1], 0.1], [[0.5, 1.0, 2.0], 1.0])
    with pytest.raises(ValueError, match="amplitude"):
        SumOfSines([0.0, 0.0], [0.1, 0.2, 0.3], 1.0)


# ------------------------------------------------------------------------- SquareWaveAcceleration

def test_square_wave_acceleration_values():
    ref = SquareWaveAcceleration([0.5], [0.0], [2.0], 4.0)
    check_shapes(ref)
    assert ref.sample(0.0)[2][0] == 2.0
    assert ref.sample(1.999)[2][0] == 2.0
    assert ref.sample(2.0)[2][0] == -2.0
    assert ref.sample(3.999)[2][0] == -2.0
    assert ref.sample(4.0)[2][0] == 2.0
    p, v, _ = ref.sample(1.0)
    assert p[0] == pytest.approx(0.5 + 0.5 * 2.0 * 1.0) and v[0] == pytest.approx(2.0)
    p, v, _ = ref.sample(2.0)  # end of the first half: v = a T/2, q = q0 + a T^2/8
    assert p[0] == pytest.approx(0.5 + 4.0) and v[0] == pytest.approx(4.0)
    p, v, _ = ref.sample(4.0)  # one period: v back to qd0, q advanced by a T^2/4
    assert p[0] == pytest.approx(0.5 + 8.0) and v[0] == pytest.approx(0.0, abs=1e-12)


def test_square_wave_matches_fine_numerical_integration():
    q0, qd0, a, T = np.array([0.1, -0.3]), np.array([0.2, -0.5]), np.array([1.5, -0.7]), np.array([1.0, 0.6])
    ref = SquareWaveAcceleration(q0, qd0, a, T)
    # Exact trapezoid/midpoint integration of a piecewise-constant acceleration on a grid that hits
    # every switch (T/2 = 0.5 and 0.3 are multiples of dt): velocity-Verlet is exact for constant acc.
    dt = 1e-3
    q, v = q0.copy(), qd0.copy()
    n = 4000
    for k in range(n):
        tk = k * dt
        acc = ref.sample(tk + 0.5 * dt)[2]   # the acceleration on (tk, tk + dt)
        q = q + v * dt + 0.5 * acc * dt * dt
        v = v + acc * dt
    p_ref, v_ref, _ = ref.sample(n * dt)
    np.testing.assert_allclose(p_ref, q, atol=1e-9)
    np.testing.assert_allclose(v_ref, v, atol=1e-9)


def test_square_wave_matches_crude_euler_integration():
    # an independent integrator that knows nothing of the closed form: semi-implicit Euler
    ref = SquareWaveAcceleration([0.0], [0.0], [1.0], 2.0)
    dt = 1e-4
    q = v = 0.0
    for k in range(int(5.3 / dt)):
        tk = k * dt
        acc = 1.0 if (tk % 2.0) < 1.0 else -1.0
        v += acc * dt
        q += v * dt
    p_ref, v_ref, _ = ref.sample(5.3)
    assert p_ref[0] == pytest.approx(q, abs=2e-3)
    assert v_ref[0] == pytest.approx(v, abs=2e-3)


def test_square_wave_continuity_at_switches_and_derivatives():
    ref = SquareWaveAcceleration([0.2, 0.0, -0.1], [0.1, 0.0, 0.3], [1.0, 2.0, 0.5], [2.0, 1.0, 3.0])
    eps = 1e-9
    for k in range(1, 8):
        for T in (2.0, 1.0, 3.0):
            ts = k * T / 2.0
            p0, v0, _ = ref.sample(ts - eps)
            p1, v1, _ = ref.sample(ts + eps)
            np.testing.assert_allclose(p0, p1, atol=1e-8)
            np.testing.assert_allclose(v0, v1, atol=1e-8)
    # away from switches the analytic derivatives match central differences
    times = [0.23, 0.77, 1.31, 2.64, 5.11, 10.37]
    assert_derivatives(ref, times)


def test_square_wave_periodicity_and_far_future():
    a, T, q0, qd0 = 0.8, 1.5, 0.3, -0.8 * 1.5 / 4  # qd0 = -aT/4: zero mean velocity, periodic position
    ref = SquareWaveAcceleration([q0], [qd0], [a], T)
    for t in (0.1, 0.4, 0.9, 1.3):
        p, v, acc = ref.sample(t)
        for n in (1, 7, 1000, 10**6):
            pn, vn, accn = ref.sample(t + n * T)
            assert pn[0] == pytest.approx(p[0], abs=1e-6)
            assert vn[0] == pytest.approx(v[0], abs=1e-6)
            assert accn[0] == acc[0]
    # with drift, far in the future the position is n * drift + the in-period value
    ref2 = SquareWaveAcceleration([0.0], [1.0], [2.0], 1.0)
    drift = 1.0 * 1.0 + 2.0 * 1.0 / 4.0
    p_far = ref2.sample(10**6 + 0.25)[0][0]
    p_near = ref2.sample(0.25)[0][0]
    assert p_far == pytest.approx(10**6 * drift + p_near, rel=1e-14)


def test_square_wave_rejects_bad_period():
    with pytest.raises(ValueError, match="period"):
        SquareWaveAcceleration([0.0], [0.0], [1.0], 0.0)


# ----------------------------------------------------------------------------------------- Circle

def test_circle_in_plane_at_constant_radius():
    n = np.array([1.0, 2.0, -0.5])
    n_unit = n / np.linalg.norm(n)
    c = np.array([0.3, -0.1, 0.4])
    ref = Circle(c, 0.07, normal=n, angular_velocity=1.3, phase=0.4, angular_acceleration=0.2)
    check_shapes(ref)
    for t in np.linspace(0.0, 10.0, 41):
        p, v, _ = ref.sample(t)
        assert abs((p - c) @ n_unit) < 1e-14
        assert np.linalg.norm(p - c) == pytest.approx(0.07, rel=1e-13)
        assert abs(v @ n_unit) < 1e-13
    np.testing.assert_allclose(ref.normal, n_unit, atol=1e-15)
    assert_derivatives(ref, np.linspace(0.0, 6.0, 19))


def test_circle_axes_from_normal_and_explicit():
    ref = Circle([0, 0, 0], 1.0, normal=[1, 0, 0], angular_velocity=1.0)  # section 5.4: (y, z) plane
    np.testing.assert_allclose(ref.u, [0, 1, 0])
    np.testing.assert_allclose(ref.v, [0, 0, 1])
    p, _, _ = ref.sample(math.pi / 2)
    np.testing.assert_allclose(p, [0, 0, 1], atol=1e-15)
    ref2 = Circle([1, 2, 3], 0.5, u=[0, 0, 2], v=[3, 0, 0], angular_velocity=2.0)
    np.testing.assert_allclose(ref2.sample(0.0)[0], [1, 2, 3.5])
    with pytest.raises(ValueError, match="orthogonal"):
        Circle([0, 0, 0], 1.0, u=[1, 0, 0], v=[1, 1, 0], angular_velocity=1.0)
    with pytest.raises(ValueError, match="normal"):
        Circle([0, 0, 0], 1.0, normal=[0, 0, 0], angular_velocity=1.0)
    with pytest.raises(ValueError, match="radius"):
        Circle([0, 0, 0], 0.0, normal=[0, 0, 1], angular_velocity=1.0)


def test_circle_ramp_is_smooth():
    ref = Circle([0, 0, 0], 0.1, normal=[0, 0, 1], angular_velocity=2.0, ramp_time=1.5)
    _, v0, a0 = ref.sample(0.0)
    np.testing.assert_allclose(v0, 0.0, atol=1e-15)
    np.testing.assert_allclose(a0, 0.0, atol=1e-15)
    assert ref.phase_at(1.5)[1] == pytest.approx(2.0)
    assert ref.phase_at(3.0)[1] == 2.0
    # continuity of theta and its derivatives across the end of the ramp
    for k in range(3):
        assert ref.phase_at(1.5 - 1e-9)[k] == pytest.approx(ref.phase_at(1.5 + 1e-9)[k], abs=1e-7)
    assert_derivatives(ref, [0.1, 0.6, 1.2, 1.49, 1.51, 2.5])


def test_section_4_2_omega_equals_t():
    ref = section_4_2([0.4, 0.0, 0.3], 0.05, normal=[0, 0, 1])
    for t in (0.0, 0.5, 2.0, 3.7):
        th, thd, thdd = ref.phase_at(t)
        assert th == pytest.approx(0.5 * t * t)
        assert thd == pytest.approx(t)
        assert thdd == 1.0
        _, v, _ = ref.sample(t)
        assert np.linalg.norm(v) == pytest.approx(0.05 * t)   # speed r * omega = r * t
    assert_derivatives(ref, [0.2, 1.0, 2.5, 4.0])


# ---------------------------------------------------------------------------------------- Quintic

def test_quintic_boundary_conditions():
    start, goal = np.array([0.1, -0.2, 0.5]), np.array([0.6, 0.2, -0.5])
    ref = Quintic(start, goal, t0=1.0, duration=2.0)
    check_shapes(ref)
    for t in (0.0, 1.0):
        p, v, a = ref.sample(t)
        np.testing.assert_array_equal(p, start)
        np.testing.assert_array_equal(v, 0.0)
        np.testing.assert_array_equal(a, 0.0)
    for t in (3.0, 50.0):
        p, v, a = ref.sample(t)
        np.testing.assert_array_equal(p, goal)
        np.testing.assert_array_equal(v, 0.0)
        np.testing.assert_array_equal(a, 0.0)
    # just inside the ends: velocity and acceleration tend to zero (continuous)
    for t in (1.0 + 1e-6, 3.0 - 1e-6):
        _, v, a = ref.sample(t)
        assert np.abs(v).max() < 1e-9 and np.abs(a).max() < 1e-4
    p, v, _ = ref.sample(2.0)   # the midpoint, at peak velocity 15/8 * delta / T
    np.testing.assert_allclose(p, 0.5 * (start + goal), atol=1e-15)
    np.testing.assert_allclose(v, 15 / 8 * (goal - start) / 2.0, rtol=1e-14)
    assert ref.duration == 3.0
    assert_derivatives(ref, np.linspace(1.05, 2.95, 15))


def test_quintic_cartesian_is_straight_line():
    ref = Quintic([0.3, 0.0, 0.2], [0.4, 0.1, 0.2], duration=1.0, kind="cartesian")
    d = np.array([0.1, 0.1, 0.0]) / np.linalg.norm([0.1, 0.1, 0.0])
    for t in np.linspace(0, 1, 11):
        p, _, _ = ref.sample(t)
        r = p - np.array([0.3, 0.0, 0.2])
        np.testing.assert_allclose(r - (r @ d) * d, 0.0, atol=1e-15)


# ------------------------------------------------------------------------------------------ config

def test_config_builds_each_type():
    cases = [
        ({"type": "setpoint", "value": [0.1, 0.2, 0.3]}, Setpoint),
        ({"type": "setpoint_sequence", "times": [0, 5], "values": [[0, 0, 0.3], [0, 0, 0.25]]},
         SetpointSequence),
        ({"type": "sum_of_sines", "offset": [0, 0, 0], "amplitude": [0.5, 0.1, [0.3, 0.1]],
          "frequency_hz": [0.5, 1.0, [0.25, 1.0]], "phase": ["pi/2", 0, 0]}, SumOfSines),
        ({"type": "square_wave_acceleration", "q0": [0, 0, 0], "amplitude": 1.0, "period": 2.0},
         SquareWaveAcceleration),
        ({"type": "quintic", "start": [0, 0, 0], "goal": [1, 0.1, 0], "duration": 2.0}, Quintic),
    ]
    for data, cls in cases:
        ref = reference_from_config(section(data), "joint", 3)
        assert type(ref) is cls and ref.dim == 3 and ref.kind == "joint"
    sines = reference_from_config(section(cases[2][0]), "joint", 3)
    assert sines.sample(0.0)[0][0] == pytest.approx(0.5)   # phase pi/2 evaluated: 0.5 sin(pi/2)
    circ = reference_from_config(section({"type": "circle", "center": [0.4, 0, 0.3], "radius": 0.05,
                                          "normal": [1, 0, 0], "angular_velocity": 1.0}), "cartesian", 3)
    assert isinstance(circ, Circle)
    s42 = reference_from_config(section({"type": "section_4_2", "center": [0.4, 0, 0.3], "radius": 0.05,
                                         "u": [0, 1, 0], "v": [0, 0, 1]}), "cartesian", 3)
    assert s42.phase_at(2.0)[1] == pytest.approx(2.0)
    force = reference_from_config(section({"type": "setpoint", "value": [-2, 0, 0]}), "force", 3)
    assert force.kind == "force"


def test_config_from_yaml_file(tmp_path: Path):
    text = """
reference:
  type: setpoint_sequence
  times: [0.0, 5.0]
  values:
    - [0.45, 0.0, 0.10]
    - [0.45, 0.0, 0.08]
"""
    f = tmp_path / "s.yaml"
    f.write_text(text)
    data = yaml.safe_load(text)
    sec = Section(data, file=f).section("reference")
    ref = reference_from_config(sec, "cartesian", 3)
    np.testing.assert_allclose(ref.sample(6.0)[0], [0.45, 0.0, 0.08])


@pytest.mark.parametrize("data, key", [
    ({"type": "setpoint", "value": [0, 0, 0], "speed": 1}, "reference.speed"),                 # unknown
    ({"type": "setpoint", "value": [0, 0]}, "reference.value"),                                # length
    ({"type": "setpoint", "value": "abc"}, "reference.value"),                                 # type
    ({"value": [0, 0, 0]}, "reference.type"),                                                  # missing
    ({"type": "spline", "value": [0, 0, 0]}, "reference.type"),                                # bad type
    ({"type": "setpoint_sequence", "times": [0, 5], "values": [[0, 0, 0], [0, 0]]}, "reference.values[1]"),
    ({"type": "setpoint_sequence", "times": [5, 0], "values": [[0, 0, 0], [0, 0, 0]]}, "reference.times"),
    ({"type": "setpoint_sequence", "times": [0, 5], "values": [[0, 0, 0]]}, "reference.values"),
    ({"type": "sum_of_sines", "offset": [0, 0, 0], "amplitude": [1, 1], "frequency_hz": 1},
     "reference.amplitude"),
    ({"type": "sum_of_sines", "offset": [0, 0, 0], "amplitude": 1, "frequency_hz": [1, [1, 2], "x"]},
     "reference.frequency_hz[2]"),
    ({"type": "square_wave_acceleration", "q0": [0, 0, 0], "amplitude": 1, "period": 0},
     "reference.period"),
    ({"type": "square_wave_acceleration", "q0": [0, 0, 0], "amplitude": 1, "period": 1, "qd": 0},
     "reference.qd"),
    ({"type": "quintic", "start": [0, 0, 0], "goal": [1, 1, 1], "duration": -1}, "reference.duration"),
    ({"type": "quintic", "start": [0, 0, 0], "goal": [1, 1, 1]}, "reference.duration"),
    ({"type": "circle", "center": [0, 0, 0], "radius": 0.1, "angular_velocity": 1}, "reference.type"),
])
def test_config_errors_name_the_key(data, key):
    with pytest.raises(ConfigError) as info:
        reference_from_config(section(data), "joint", 3)
    assert info.value.key == key, str(info.value)
    assert "scenario.yaml" in str(info.value)


@pytest.mark.parametrize("data, key", [
    ({"type": "circle", "center": [0, 0, 0], "radius": 0.1, "angular_velocity": 1}, "reference.normal"),
    ({"type": "circle", "center": [0, 0, 0], "radius": 0.1, "normal": [0, 0, 0], "angular_velocity": 1},
     "reference.normal"),
    ({"type": "circle", "center": [0, 0, 0], "radius": 0.1, "normal": [0, 0, 1], "u": [1, 0, 0],
      "angular_velocity": 1}, "reference.u"),
    ({"type": "circle", "center": [0, 0, 0], "radius": 0.1, "u": [1, 0, 0], "v": [1, 1, 0],
      "angular_velocity": 1}, "reference.v"),
    ({"type": "circle", "center": [0, 0], "radius": 0.1, "normal": [0, 0, 1], "angular_velocity": 1},
     "reference.center"),
    ({"type": "circle", "center": [0, 0, 0], "radius": -0.1, "normal": [0, 0, 1], "angular_velocity": 1},
     "reference.radius"),
    ({"type": "circle", "center": [0, 0, 0], "radius": 0.1, "normal": [0, 0, 1]},
     "reference.angular_velocity"),
    ({"type": "section_4_2", "center": [0, 0, 0], "radius": 0.1, "normal": [0, 0, 1],
      "angular_velocity": 1}, "reference.angular_velocity"),
])
def test_config_circle_errors(data, key):
    with pytest.raises(ConfigError) as info:
        reference_from_config(section(data), "cartesian", 3)
    assert info.value.key == key, str(info.value)


# -------------------------------------------------------------------------------------- validation

class UnreachableError(ValueError):
    """Same name as rpr_sim.model.UnreachableError: validation recognises it by name."""


class FakeModel:
    """A 3-joint robot with box limits and a spherical workspace of radius 0.5 m about the origin."""

    nq = 3
    lower = np.array([-1.0, -0.25, -2.0])
    upper = np.array([1.0, 0.25, 2.0])
    velocity_limit = np.array([2.0, 0.5, 3.0])
    effort_limit = np.array([10.0, 10.0, 10.0])

    def __init__(self):
        self.hints = []

    def ik(self, p, q_hint=None):
        self.hints.append(None if q_hint is None else np.array(q_hint))
        if np.linalg.norm(p) > 0.5:
            raise UnreachableError(f"|p| = {np.linalg.norm(p):.3f} > 0.5")
        return np.array(p, dtype=float)  # any q: the hint chain is what the test checks


def test_validate_accepts_joint_reference_within_limits():
    """Peaks 0.9, 0.2, 1.5 inside the limits 1, 0.25, 2; peak velocities 2π 0.3 A = 1.70, 0.38, 2.83 inside
    2, 0.5, 3. The same sines 10 % beyond a limit on one joint are refused: the check is live."""
    amplitude = np.array([0.9, 0.2, 1.5])
    assert validate_reference(SumOfSines([0.0] * 3, amplitude, [0.3] * 3), FakeModel(), t_end=10.0) is None
    for j, limit in enumerate(FakeModel.upper):
        over = amplitude.copy()
        over[j] = 1.1 * limit
        with pytest.raises(UnreachableReferenceError, match=f"joint {j + 1}"):
            validate_reference(SumOfSines([0.0] * 3, over, [0.1] * 3), FakeModel(), t_end=10.0)


def test_validate_refuses_joint_position_outside_limits_with_time():
    # q2 goal above 0.25; peak velocity 15/8 * 0.3 / 2 = 0.28 stays below its 0.5 limit
    ref = Quintic([0.0, 0.0, 0.0], [0.0, 0.3, 0.0], t0=1.0, duration=2.0)
    with pytest.raises(UnreachableReferenceError) as info:
        validate_reference(ref, FakeModel(), t_end=4.0, dt=0.01)
    err = info.value
    # s(x) = 10x^3 - 15x^4 + 6x^5 = 0.25/0.3 at x ~ 0.698 (bisection): t = 1 + 2x ~ 2.396 -> sample 2.40
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if 10 * mid**3 - 15 * mid**4 + 6 * mid**5 < 0.25 / 0.3 else (lo, mid)
    expected = math.ceil((1.0 + 2.0 * lo) / 0.01) * 0.01
    assert expected == pytest.approx(2.40)
    assert err.time == pytest.approx(expected, abs=1e-9)
    assert "joint 2" in err.reason and "upper" in err.reason
    assert "t = 2.4 s" in str(err)


def test_validate_refuses_joint_velocity_and_lower_limit():
    ref = SumOfSines([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0])  # q3' peak 2 pi > 3 at t = 0
    with pytest.raises(UnreachableReferenceError) as info:
        validate_reference(ref, FakeModel(), t_end=1.0)
    assert info.value.time == 0.0 and "velocity" in info.value.reason
    low = Setpoint([-1.2, 0.0, 0.0])
    with pytest.raises(UnreachableReferenceError, match=r"joint 1 .* below"):
        validate_reference(low, FakeModel(), t_end=1.0)


def test_validate_refuses_short_step_between_grid_points():
    # a step lasting less than dt is caught because breakpoints are sampled too
    ref = SetpointSequence([0.0, 0.503, 0.506], [[0, 0, 0], [0, 0.3, 0], [0, 0, 0]])
    with pytest.raises(UnreachableReferenceError) as info:
        validate_reference(ref, FakeModel(), t_end=1.0, dt=0.01)
    assert info.value.time == pytest.approx(0.503)


def test_validate_cartesian_workspace_and_hints():
    model = FakeModel()
    inside = Circle([0.0, 0.0, 0.2], 0.1, normal=[0, 0, 1], angular_velocity=1.0)
    validate_reference(inside, model, t_end=2.0, dt=0.1)
    assert model.hints[0] is None
    np.testing.assert_allclose(model.hints[1], inside.sample(0.0)[0])  # the previous solution is the hint
    # |p| = sqrt(0.4^2 + x^2) with x going up to 0.4: leaves the 0.5 sphere when x > 0.3
    out = Quintic([0.0, 0.0, 0.4], [0.4, 0.0, 0.4], t0=0.0, duration=1.0, kind="cartesian")
    with pytest.raises(UnreachableReferenceError) as info:
        validate_reference(out, FakeModel(), t_end=1.0, dt=0.01)
    t_cross = 0.0
    while out.sample(t_cross)[0][0] <= 0.3:
        t_cross = round(t_cross + 0.01, 10)
    assert info.value.time == pytest.approx(t_cross)
    assert "workspace" in info.value.reason


def test_validate_does_not_swallow_other_errors():
    class Broken(FakeModel):
        def ik(self, p, q_hint=None):
            raise RuntimeError("bug in ik")

    with pytest.raises(RuntimeError, match="bug in ik"):
        validate_reference(Setpoint([0, 0, 0.1], kind="cartesian"), Broken(), t_end=0.1)


def test_validate_against_rpr_model():
    from rpr_sim.model import load_robot

    model = load_robot("rpr")
    q = np.array([0.3, 0.05, 0.4])
    p = model.ee_position(q)
    validate_reference(Setpoint(p, kind="cartesian"), model, t_end=0.5)
    validate_reference(Setpoint(q), model, t_end=0.5)
    with pytest.raises(UnreachableReferenceError):
        validate_reference(Setpoint([5.0, 0.0, 0.0], kind="cartesian"), model, t_end=0.5)
    with pytest.raises(UnreachableReferenceError, match="joint 2"):
        validate_reference(Setpoint([0.0, 0.3, 0.0]), model, t_end=0.5)
