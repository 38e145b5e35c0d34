"""The contact models at their edges: the unilateral clamp on an oblique surface (the normal component of
k δ n − D v removed when it would pull, computed here with a dot product), the bounds of every argument
and config key, and the positive-semidefinite test of the damping at its tolerance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpr_sim.model.config import ConfigError, Section
from rpr_sim.world.contact import PlaneContact, contact_from_config

N = np.array([1.0, 2.0, 2.0]) / 3.0  # an oblique unit normal: every component counts
D = np.array([[30.0, 5.0, 0.0], [5.0, 20.0, 4.0], [0.0, 4.0, 10.0]])


def section(data: dict) -> Section:
    return Section(data, file="scenario.yaml", path="environment")


def expected_force(p: np.ndarray, v: np.ndarray, k: float, offset: float, unilateral: bool) -> np.ndarray:
    delta = offset - float(np.dot(N, p))
    if delta <= 0:
        return np.zeros(3)
    f = k * delta * N - D @ v
    fn = float(np.dot(N, f))
    return f - fn * N if unilateral and fn < 0 else f


@pytest.mark.parametrize("speed", [-0.5, 0.02, 0.5, 2.0, 10.0])  # along the normal; 2 and 10 leave fast
@pytest.mark.parametrize("unilateral", [True, False])
def test_oblique_surface_force_is_k_delta_n_minus_d_v_clamped_to_push_only(speed, unilateral):
    env = PlaneContact(N * 2.0, 0.1, 1000.0, D, unilateral)
    p = 0.09 * N + np.array([0.2, -0.1, 0.0]) - np.dot([0.2, -0.1, 0.0], N) * N  # 1 cm inside
    v = speed * N + np.array([0.3, -0.2, 0.1])
    f = env.force_on_ee(p, v)
    np.testing.assert_allclose(f, expected_force(p, v, 1000.0, 0.1, unilateral), rtol=1e-12, atol=1e-12)
    assert env.in_contact(p)
    if unilateral:
        assert np.dot(N, f) >= -1e-12


def test_a_small_positive_normal_force_is_not_clamped():
    """The normal force of k δ n − D v just above zero (0.5 N) is kept as it is."""
    env = PlaneContact(N, 0.1, 1000.0, D)
    p = 0.09 * N                                   # δ = 1 cm: k δ = 10 N along n
    v = (9.5 / float(N @ D @ N)) * N               # n·D v = 9.5 N: 0.5 N left along the normal
    f = env.force_on_ee(p, v)
    assert float(np.dot(N, f)) == pytest.approx(0.5, rel=1e-9)
    np.testing.assert_allclose(f, 10.0 * N - D @ v, rtol=1e-12)


def test_plane_arguments_at_their_bounds():
    assert PlaneContact([1e-12, 0.0, 0.0], 0.0, 0.0).normal.tolist() == [1.0, 0.0, 0.0]  # tiny, not zero
    assert PlaneContact([[0.0, 0.0, 2.0]], 0.0, 0.5).stiffness == 0.5  # a row: flattened; k in (0, 1)
    with pytest.raises(ValueError, match=r"^normal: expected 3 finite numbers, got \[1.0, 0.0\]$"):
        PlaneContact([1.0, 0.0], 0.0, 1.0)
    with pytest.raises(ValueError, match=r"^normal: must not be the zero vector$"):
        PlaneContact([0.0, 0.0, 0.0], 0.0, 1.0)
    with pytest.raises(ValueError, match=r"^offset: expected a finite number, got nan$"):
        PlaneContact([0.0, 0.0, 1.0], math.nan, 1.0)
    with pytest.raises(ValueError, match=r"^stiffness: expected a number >= 0, got -1.0$"):
        PlaneContact([0.0, 0.0, 1.0], 0.0, -1.0)


def test_damping_forms_and_the_semidefinite_check_at_its_tolerance():
    assert PlaneContact([0, 0, 1], 0.0, 1.0, [1, 2, 3]).damping.dtype == np.float64
    with pytest.raises(ValueError, match=r"^damping: expected a number, 3 numbers or a 3x3 matrix, got 'soft'$"):
        PlaneContact([0, 0, 1], 0.0, 1.0, "soft")
    with pytest.raises(ValueError, match=r"^damping: expected a number, 3 numbers or a 3x3 matrix, got shape \(2, 2\)"):
        PlaneContact([0, 0, 1], 0.0, 1.0, np.eye(2))
    with pytest.raises(ValueError, match=r"^damping: must be >= 0"):  # within the eigenvalue tolerance, not >= 0
        PlaneContact([0, 0, 1], 0.0, 1.0, [-1e-13, 1.0, 1.0])

    def pair(a: float, b: float) -> np.ndarray:
        """[[a, b], [b, a]] in x, y and 0 on z: eigenvalues a − b, a + b, 0."""
        return np.array([[a, b, 0.0], [b, a, 0.0], [0.0, 0.0, 0.0]])

    # the tolerance: the smallest eigenvalue may be down to −1e-12 max(1, max |d|)
    PlaneContact([0, 0, 1], 0.0, 1.0, pair(1.0, 1.0 + 0.6e-12))        # −0.6e-12: accepted
    PlaneContact([0, 0, 1], 0.0, 1.0, pair(10.0, 10.0 + 6e-12))       # −6e-12, tolerance 1e-11: accepted
    for d in (pair(1.0, 1.0 + 1.5e-12), pair(1.0, 2.0)):             # refused, with a non-negative diagonal
        with pytest.raises(ValueError, match=r"^damping: must be >= 0 \(positive semidefinite\), got "):
            PlaneContact([0, 0, 1], 0.0, 1.0, d)


def test_config_keys_at_their_bounds_and_the_unilateral_flag():
    base = {"axis": "Z", "side": 1, "position": 0.1, "stiffness": 0.5}
    env = contact_from_config(section({"type": "spring_plane", **base}))
    assert env.stiffness == 0.5 and env.unilateral is True and env.describe()["type"] == "spring_plane"
    np.testing.assert_array_equal(env.normal, [0.0, 0.0, 1.0])
    env = contact_from_config(section({"type": "spring_damper", **base, "damping": 0.5, "unilateral": False}))
    assert env.unilateral is False
    np.testing.assert_array_equal(np.diag(env.damping), 0.5)
    env = contact_from_config(section({"type": "spring_friction", **base, "friction": 0.5}))
    np.testing.assert_allclose(env.damping, np.diag([0.5, 0.5, 0.0]))
    tiny = contact_from_config(section({"type": "spring_plane", **base, "axis": [0.0, 1e-12, 0.0]}))
    np.testing.assert_array_equal(tiny.normal, [0.0, 1.0, 0.0])
    small = contact_from_config(section({"type": "spring_plane", **base, "axis": [0.0, 0.0, 1e-6]}))
    np.testing.assert_array_equal(small.normal, [0.0, 0.0, 1.0])
    with pytest.raises(ConfigError, match=r"key 'environment.axis': expected x, y, z or a 3-vector, got 3$"):
        contact_from_config(section({"type": "spring_plane", **base, "axis": 3}))
    with pytest.raises(ConfigError, match=r"key 'environment.axis': must not be the zero vector$"):
        contact_from_config(section({"type": "spring_plane", **base, "axis": [0, 0, 0]}))
