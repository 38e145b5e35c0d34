"""error_ode_solution and damping_cases pinned against references built here, not in the module.

ë + K_D ė + K_P e = 0 is integrated with a fine fixed-step RK4 (numpy, in this file) and solved by the
closed forms of each case (α = K_D/2, Δ = α² − K_P: under-damped Δ < 0, critical Δ = 0, over-damped
Δ > 0). What is pinned:

- every case, per axis, against RK4 (relative 1e-9) and the closed forms;
- matrix gains: diagonal ones give the per-axis solution bit for bit (also when the other gain is a vector or
  a scalar, which then stands for a diagonal matrix); symmetric commuting ones give V a(t), with V their
  common eigenbasis (a rotation built here) and a(t) the per-axis solution, also when K_P ± √2 K_D or
  K_P + √3 K_D has a repeated eigenvalue; any other raises ValueError with its exact message; "commuting" is
  ‖K_P K_D − K_D K_P‖ within 1e-9 · max(1, |K_P|, |K_D|)² (absolute), checked on both sides at three scales;
- shapes: np.shape(t) + the gains' broadcast shape, 3-D gain arrays taken per element (not as matrices);
- real numbers of any Python type (int, Fraction) give bit for bit the float inputs' result, as float64;
- the critical band |Δ| <= CRITICAL_RTOL (α² + |K_P|) with α ≠ 1, inside and outside, and its inclusive
  boundary at zero gains (|Δ| = 0 = the band: the free double integrator e = e0 + ė0 t);
- no floating-point overflow, invalid or divide for damped axes at any time (the off-branch values are
  finite), nor for undamped ones (K_D = 0) up to t = 600 s.
"""

from __future__ import annotations

import math
import re
from fractions import Fraction

import numpy as np
import pytest

from rpr_controllers.error_dynamics import CRITICAL_RTOL, damping_cases, error_ode_solution

MESSAGE = "error_ode_solution: K_P and K_D must be diagonal, or symmetric and commuting"


def rk4(t_end, e0, ed0, KP, KD, steps=20000):
    """(e, ė) at t_end of ë = −K_D ė − K_P e, K_P and K_D matrices (n x n), by classical RK4."""
    KP, KD = np.atleast_2d(KP), np.atleast_2d(KD)
    x = np.concatenate([np.asarray(e0, dtype=float), np.asarray(ed0, dtype=float)])
    n = x.size // 2
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-KP, -KD]])
    h = t_end / steps
    for _ in range(steps):
        k1 = A @ x
        k2 = A @ (x + 0.5 * h * k1)
        k3 = A @ (x + 0.5 * h * k2)
        k4 = A @ (x + h * k3)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x[:n], x[n:]


def closed_form(t, e0, ed0, KP, KD):
    """The textbook solution of one axis (Python floats), by the sign of Δ."""
    a = 0.5 * KD
    disc = a * a - KP
    k = ed0 + a * e0
    d = math.exp(-a * t)
    if disc < 0:
        w = math.sqrt(-disc)
        e = d * (e0 * math.cos(w * t) + k * math.sin(w * t) / w)
        return e, -a * e + d * (k * math.cos(w * t) - e0 * w * math.sin(w * t))
    if disc == 0:
        e = d * (e0 + k * t)
        return e, -a * e + d * k
    b = math.sqrt(disc)
    e = d * (e0 * math.cosh(b * t) + k * math.sinh(b * t) / b)
    return e, -a * e + d * (e0 * b * math.sinh(b * t) + k * math.cosh(b * t))


def rotation(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def sym(R, diag):
    K = R @ np.diag(diag) @ R.T
    return 0.5 * (K + K.T)


# --- the cases per axis ------------------------------------------------------------------------

@pytest.mark.parametrize(("KP", "KD"), [(4.0, 1.0), (4.0, 4.0), (4.0, 5.0), (4.0, 0.0), (0.0, 3.0), (0.0, 0.0)],
                         ids=["under", "critical", "over", "undamped", "no-stiffness", "free"])
def test_each_case_matches_rk4_and_its_closed_form(KP, KD):
    e0, ed0, t = 0.7, -1.3, 2.5
    e, ed = error_ode_solution(t, e0, ed0, KP, KD)
    re_, red = rk4(t, [e0], [ed0], KP, KD)
    np.testing.assert_allclose([e, ed], [re_[0], red[0]], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose([e, ed], closed_form(t, e0, ed0, KP, KD), rtol=1e-12, atol=1e-14)


def test_vector_gains_are_solved_per_axis():
    t = np.linspace(0.0, 3.0, 7)
    e0, ed0 = np.array([0.3, -0.2, 1.0, 0.5]), np.array([1.0, 0.4, 0.0, -2.0])
    KP, KD = np.array([9.0, 1.0, 2.0, 0.0]), np.array([2.0, 2.0, 5.0, 0.0])
    e, ed = error_ode_solution(t, e0, ed0, KP, KD)
    assert e.shape == ed.shape == (7, 4)
    for i in range(4):
        for j, tj in enumerate(t):
            np.testing.assert_allclose([e[j, i], ed[j, i]], closed_form(tj, e0[i], ed0[i], KP[i], KD[i]),
                                       rtol=1e-12, atol=1e-14)


# --- shapes ------------------------------------------------------------------------------------

def test_the_result_has_the_shape_of_t_then_the_gains():
    e, ed = error_ode_solution(1.0, [0.1, 0.2], 0.0, 4.0, 1.0)
    assert e.shape == ed.shape == (2,)
    e, ed = error_ode_solution(np.array([0.0, 1.0, 2.0]), 0.1, 0.0, [4.0, 1.0, 9.0], 1.0)
    assert e.shape == ed.shape == (3, 3)
    e, ed = error_ode_solution(np.zeros((2, 5)), 0.1, 0.0, 4.0, 1.0)
    assert e.shape == ed.shape == (2, 5)
    np.testing.assert_array_equal(e, 0.1)


def test_three_dimensional_gain_arrays_are_taken_per_element_not_as_matrices():
    KP = np.array([4.0, 1.0, 0.25, 9.0, 2.0, 0.0]).reshape(2, 1, 3)
    KD = np.array([1.0, 2.0, 3.0]).reshape(1, 1, 3) * np.ones((2, 1, 1))
    t = np.array([0.5, 1.5])
    e, ed = error_ode_solution(t, 0.4, -0.3, KP, KD)
    assert e.shape == ed.shape == (2, 2, 1, 3)
    for j in range(2):
        for i in range(2):
            for k in range(3):
                np.testing.assert_allclose([e[j, i, 0, k], ed[j, i, 0, k]],
                                           closed_form(t[j], 0.4, -0.3, KP[i, 0, k], KD[i, 0, k]), rtol=1e-12)
    e2, _ = error_ode_solution(t, 0.4, -0.3, KD, KP)  # K_D three-dimensional and K_P too: still per element
    assert e2.shape == (2, 2, 1, 3)


# --- matrix gains ------------------------------------------------------------------------------

T = np.linspace(0.0, 2.0, 5)
E0, ED0 = np.array([0.5, -0.3]), np.array([0.2, 1.1])


def test_diagonal_matrix_gains_give_the_per_axis_solution():
    ref = error_ode_solution(T, E0, ED0, [4.0, 1.0], [1.0, 3.0])
    for KP, KD in ((np.diag([4.0, 1.0]), np.diag([1.0, 3.0])), (np.diag([4.0, 1.0]), [1.0, 3.0]),
                   ([4.0, 1.0], np.diag([1.0, 3.0]))):
        e, ed = error_ode_solution(T, E0, ED0, KP, KD)
        assert e.shape == ed.shape == (5, 2)
        np.testing.assert_array_equal(e, ref[0])
        np.testing.assert_array_equal(ed, ref[1])


def test_a_scalar_beside_a_diagonal_matrix_stands_for_that_scalar_times_the_identity():
    ref = error_ode_solution(T, E0, ED0, [4.0, 1.0], [2.5, 2.5])
    for KP, KD in ((np.diag([4.0, 1.0]), 2.5), (np.diag([4.0, 1.0]), np.float64(2.5))):
        e, ed = error_ode_solution(T, E0, ED0, KP, KD)
        np.testing.assert_array_equal(e, ref[0])
        np.testing.assert_array_equal(ed, ref[1])
    ref = error_ode_solution(T, E0, ED0, [3.0, 3.0], [1.0, 6.0])
    e, ed = error_ode_solution(T, E0, ED0, 3.0, np.diag([1.0, 6.0]))
    np.testing.assert_array_equal(e, ref[0])
    np.testing.assert_array_equal(ed, ref[1])


def eigenbasis_reference(t, e0, ed0, R, kp, kd):
    """e = R a(t), a solved per axis of R (the gains' common eigenbasis) from R.T e0, R.T ed0."""
    a, ad = error_ode_solution(t, R.T @ e0, R.T @ ed0, kp, kd)
    return a @ R.T, ad @ R.T


def assert_matches_rk4(t_end, e0, ed0, KP, KD, e, ed):
    re_, red = rk4(t_end, e0, ed0, np.broadcast_to(KP, (2, 2)) if np.ndim(KP) == 2 else np.diag(
        np.broadcast_to(KP, (2,))), np.broadcast_to(KD, (2, 2)) if np.ndim(KD) == 2 else np.diag(
        np.broadcast_to(KD, (2,))))
    np.testing.assert_allclose(e, re_, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ed, red, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(("kp", "kd"), [((4.0, 1.0), (1.0, 3.0)), ((9.0, 0.25), (6.0, 1.0)), ((4.0, 1.0), (1.5, 1.5))],
                         ids=["under-and-over", "critical-and-critical", "scalar-damping"])
def test_symmetric_commuting_gains_are_solved_in_their_common_eigenbasis(kp, kd):
    R = rotation(0.4)
    KP, KD = sym(R, kp), sym(R, kd)
    e, ed = error_ode_solution(T, E0, ED0, KP, KD)
    ref_e, ref_ed = eigenbasis_reference(T, E0, ED0, R, kp, kd)
    assert e.shape == ed.shape == (5, 2)
    np.testing.assert_allclose(e, ref_e, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ed, ref_ed, rtol=1e-12, atol=1e-14)
    e1, ed1 = error_ode_solution(T[-1], E0, ED0, KP, KD)
    assert_matches_rk4(T[-1], E0, ED0, KP, KD, e1, ed1)


def test_a_non_diagonal_matrix_beside_a_scalar_or_vector_goes_through_the_matrix_path():
    R = rotation(-0.7)
    KP = sym(R, (4.0, 1.0))
    for KD in (1.5, [1.5, 1.5], np.array(1.5)):
        e, ed = error_ode_solution(T, E0, ED0, KP, KD)
        ref_e, ref_ed = eigenbasis_reference(T, E0, ED0, R, (4.0, 1.0), (1.5, 1.5))
        assert e.shape == ed.shape == (5, 2)
        np.testing.assert_allclose(e, ref_e, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(ed, ref_ed, rtol=1e-12, atol=1e-14)
    KD = sym(R, (3.0, 0.5))
    for KP in (2.0, [2.0, 2.0]):
        e, ed = error_ode_solution(T, E0, ED0, KP, KD)
        ref_e, ref_ed = eigenbasis_reference(T, E0, ED0, R, (2.0, 2.0), (3.0, 0.5))
        np.testing.assert_allclose(e, ref_e, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(ed, ref_ed, rtol=1e-12, atol=1e-14)
        e1, ed1 = error_ode_solution(2.0, E0, ED0, KP, KD)
        assert_matches_rk4(2.0, E0, ED0, KP, KD, e1, ed1)


@pytest.mark.parametrize(("kp", "kd"), [((math.sqrt(2.0), 0.0), (1.0, 0.0)), ((math.sqrt(3.0), 0.0), (0.0, 1.0))],
                         ids=["KP-minus-sqrt2-KD-is-zero", "KP-plus-sqrt3-KD-is-scalar"])
def test_commuting_gains_whose_simple_combinations_are_degenerate_are_still_solved(kp, kd):
    # K_P − √2 K_D ≈ 0 or K_P + √3 K_D ≈ √3 I: any basis diagonalises those, only the common one is right
    R = rotation(0.3)
    KP, KD = sym(R, kp), sym(R, kd)
    e, ed = error_ode_solution(T, E0, ED0, KP, KD)
    ref_e, ref_ed = eigenbasis_reference(T, E0, ED0, R, kp, kd)
    np.testing.assert_allclose(e, ref_e, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ed, ref_ed, rtol=1e-9, atol=1e-12)
    e1, ed1 = error_ode_solution(T[-1], E0, ED0, KP, KD)
    assert_matches_rk4(T[-1], E0, ED0, KP, KD, e1, ed1)


def test_asymmetric_or_non_commuting_gains_raise_with_the_exact_message():
    pattern = "^" + re.escape(MESSAGE) + "$"
    R = rotation(0.5)
    for KP, KD in ((np.array([[4.0, 1.0], [0.0, 1.0]]), np.eye(2)),        # K_P not symmetric
                   (np.diag([4.0, 1.0]), np.array([[1.0, 0.5], [0.0, 1.0]])),  # K_D not symmetric
                   (sym(R, (4.0, 1.0)), np.diag([1.0, 3.0])),                # symmetric, not commuting
                   (sym(R, (4.0, 1.0)), [1.0, 3.0])):                        # the vector is diag(1, 3)
        with pytest.raises(ValueError, match=pattern):
            error_ode_solution(T, E0, ED0, KP, KD)


def near_commuting(p1, p2, d, factor):
    """K_P = [[p1, ε], [ε, p2]], K_D = diag(0, d): K_P K_D − K_D K_P has entries ±ε d, set to factor·1e-9·s²."""
    s = max(1.0, p1, p2, d)
    eps = factor * 1e-9 * s * s / d
    return np.array([[p1, eps], [eps, p2]]), np.diag([0.0, d])


SCALES = [(0.5, 0.3, 0.02), (100.0, 50.0, 0.5), (0.5, 0.3, 100.0)]
SCALE_IDS = ["gains-below-1", "KP-largest", "KD-largest"]


@pytest.mark.parametrize(("p1", "p2", "d"), SCALES, ids=SCALE_IDS)
def test_gains_commuting_within_1e_9_times_the_squared_gain_scale_are_accepted(p1, p2, d):
    KP, KD = near_commuting(p1, p2, d, 0.5)
    assert np.abs(KP[0, 1]) > 1e-8  # not taken as diagonal
    e, ed = error_ode_solution(1.0, E0, ED0, KP, KD)
    re_, red = rk4(1.0, E0, ED0, KP, KD)
    np.testing.assert_allclose(e, re_, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(ed, red, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize(("p1", "p2", "d"), SCALES, ids=SCALE_IDS)
def test_gains_commuting_only_beyond_that_raise(p1, p2, d):
    KP, KD = near_commuting(p1, p2, d, 2.0)
    with pytest.raises(ValueError, match="^" + re.escape(MESSAGE) + "$"):
        error_ode_solution(1.0, E0, ED0, KP, KD)


# --- inputs of any real type -------------------------------------------------------------------

def test_ints_and_fractions_give_the_float_result_bit_for_bit():
    t = [0.0, 0.5, 1.25]
    ref = error_ode_solution(np.array(t), [1.0, -0.5], [0.0, 2.0], [4.0, 1.0], [1.0, 2.0])
    inputs = [([Fraction(0), Fraction(1, 2), Fraction(5, 4)], [1, Fraction(-1, 2)], [0, 2], [4, 1], [1, 2]),
              (np.array(t), [1, Fraction(-1, 2)], [Fraction(0), Fraction(2)], [Fraction(4), 1], [1, Fraction(2)]),
              ([Fraction(0), Fraction(1, 2), Fraction(5, 4)], [1.0, -0.5], [0.0, 2.0], [4.0, 1.0], [1.0, 2.0])]
    for args in inputs:
        e, ed = error_ode_solution(*args)
        assert e.dtype == ed.dtype == np.float64
        np.testing.assert_array_equal(e, ref[0])
        np.testing.assert_array_equal(ed, ref[1])
    e, _ = error_ode_solution(Fraction(1, 2), 1, 0, 4, 1)
    assert e.dtype == np.float64 and e == error_ode_solution(0.5, 1.0, 0.0, 4.0, 1.0)[0]


def rational_gain(p1, p2):
    """p1 v1 v1ᵀ + p2 v2 v2ᵀ with v1 = (3, 4)/5, v2 = (−4, 3)/5: exact rationals sharing one eigenbasis."""
    return [[Fraction(9 * p1 + 16 * p2, 25), Fraction(12 * p1 - 12 * p2, 25)],
            [Fraction(12 * p1 - 12 * p2, 25), Fraction(16 * p1 + 9 * p2, 25)]]


def test_matrix_gains_of_ints_and_fractions_give_the_float_result_bit_for_bit():
    KP_q, KD_q = rational_gain(4, 1), rational_gain(3, 2)
    KP_f, KD_f = np.array(KP_q, dtype=float), np.array(KD_q, dtype=float)
    ref = error_ode_solution(T, E0, ED0, KP_f, KD_f)
    R = np.array([[3.0, -4.0], [4.0, 3.0]]) / 5.0
    np.testing.assert_allclose(ref[0], eigenbasis_reference(T, E0, ED0, R, (4.0, 1.0), (3.0, 2.0))[0],
                               rtol=1e-12, atol=1e-14)
    e, ed = error_ode_solution(T, [Fraction(1, 2), Fraction(-3, 10)], [Fraction(1, 5), Fraction(11, 10)], KP_q, KD_q)
    assert e.dtype == ed.dtype == np.float64
    np.testing.assert_array_equal(e, ref[0])
    np.testing.assert_array_equal(ed, ref[1])
    ref = error_ode_solution(T, [1.0, 2.0], [0.0, -1.0], np.diag([4.0, 9.0]), np.diag([2.0, 1.0]))
    e, ed = error_ode_solution(T, [1, 2], [0, -1], [[4, 0], [0, 9]], [[2, 0], [0, 1]])
    assert e.dtype == np.float64
    np.testing.assert_array_equal(e, ref[0])
    np.testing.assert_array_equal(ed, ref[1])
    ref = error_ode_solution(T, [1.0, 2.0], [0.0, -1.0], [[3.0, 1.0], [1.0, 3.0]], 2.0)
    e, ed = error_ode_solution(T, [1, 2], [0, -1], [[3, 1], [1, 3]], [Fraction(2), 2])
    np.testing.assert_array_equal(e, ref[0])
    np.testing.assert_array_equal(ed, ref[1])


def rotation3(a, b):
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    return np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]]) @ np.array(
        [[1.0, 0.0, 0.0], [0.0, cb, -sb], [0.0, sb, cb]])


def test_fraction_initial_errors_with_commuting_matrix_gains_give_the_float_result_bit_for_bit():
    # the eigenbasis path too: V.T @ e0 on floats, never on Python objects (whose sums round otherwise)
    R = rotation3(0.4, -0.9)
    KP, KD = sym(R, (4.0, 1.0, 9.0)), sym(R, (1.0, 3.0, 2.0))
    t = np.linspace(0.0, 2.0, 5)
    for q in ([Fraction(1, 3), Fraction(-2, 7), Fraction(5, 11)], [Fraction(1, 2), Fraction(-3, 10), Fraction(7, 10)],
              [Fraction(2), Fraction(-19, 2), Fraction(-7, 6)], [Fraction(2, 3), Fraction(-5), Fraction(7, 9)]):
        f = np.array(q, dtype=float)
        other = np.array([0.25, -1.0, 0.5])
        for args, ref_args in (((q, other), (f, other)), ((other, q), (other, f))):
            e, ed = error_ode_solution(t, *args, KP, KD)
            ref = error_ode_solution(t, *ref_args, KP, KD)
            np.testing.assert_array_equal(e, ref[0])
            np.testing.assert_array_equal(ed, ref[1])
        e, _ = error_ode_solution(t, q, other, KP, KD)
        np.testing.assert_allclose(e, eigenbasis_reference(t, f, other, R, (4.0, 1.0, 9.0), (1.0, 3.0, 2.0))[0],
                                   rtol=1e-12, atol=1e-14)


# --- the critical band -------------------------------------------------------------------------

A, KD_BAND = 2.0, 4.0                       # α = 2 ≠ 1: α² + |K_P| ≈ 8, not 1 + |K_P|, nor α² − |K_P| ≈ 0
BAND = CRITICAL_RTOL * (A * A + A * A)      # 8e-12


def test_damping_cases_inside_and_outside_the_critical_band():
    inside = [A * A - 0.75 * BAND, A * A + 0.75 * BAND, A * A]
    outside = [A * A - 1.5 * BAND, A * A + 1.5 * BAND]
    assert damping_cases(inside, KD_BAND) == ["critical", "critical", "critical"]
    assert damping_cases(outside, KD_BAND) == ["over", "under"]


def test_zero_gains_are_critical_the_inclusive_band_boundary():
    # Δ = 0 and the band CRITICAL_RTOL (α² + |K_P|) = 0: |Δ| <= band holds with equality
    assert damping_cases(0.0, 0.0) == ["critical"]
    assert damping_cases([0.0, 1.0, 0.0], [0.0, 2.0, 3.0]) == ["critical", "critical", "over"]
    t = np.array([0.0, 1.0, 10.0])
    e, ed = error_ode_solution(t, 0.5, -0.2, 0.0, 0.0)
    np.testing.assert_array_equal(e, 0.5 - 0.2 * t)
    np.testing.assert_array_equal(ed, np.full(3, -0.2))


@pytest.mark.parametrize("delta_over_band", [0.75, -0.75])
def test_inside_the_band_the_critically_damped_form_is_taken(delta_over_band):
    # at α t = 500 the under/over form differs from the critical one by (ω t)²/6 ≈ 4e-8
    KP = A * A - delta_over_band * BAND
    t = np.array([1.0, 100.0, 250.0])
    e0, ed0 = 0.0, 1.0
    e, ed = error_ode_solution(t, e0, ed0, KP, KD_BAND)
    decay = np.exp(-A * t)
    k = ed0 + A * e0
    np.testing.assert_allclose(e, decay * (e0 + k * t), rtol=1e-13)
    np.testing.assert_allclose(ed, -A * decay * (e0 + k * t) + decay * k, rtol=1e-13)


@pytest.mark.parametrize("delta_over_band", [1.5, -1.5])
def test_outside_the_band_the_exact_form_is_taken(delta_over_band):
    KP = A * A - delta_over_band * BAND
    t = 250.0
    e, _ = error_ode_solution(t, 0.0, 1.0, KP, KD_BAND)
    disc = A * A - KP
    w = math.sqrt(abs(disc))
    shape = math.sinh(w * t) / w if disc > 0 else math.sin(w * t) / w
    assert e == pytest.approx(math.exp(-A * t) * shape, rel=1e-9)
    assert abs(e / (t * math.exp(-A * t)) - 1.0) > 1e-8  # not the critical t e^{−αt}


# --- floating-point hygiene --------------------------------------------------------------------

def test_damped_axes_raise_no_floating_point_error_at_any_time():
    # under (α = 0.5), critical (α = 0.5), over with 0 < Δ < 1 (α = 1.25, Δ = 0.5625), over with Δ > 1
    t = np.array([0.0, 1.0, 50.0, 2000.0, 1e6])
    KP, KD = [1.0, 0.25, 1.0, 1.0], [1.0, 1.0, 2.5, 10.0]
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        e, ed = error_ode_solution(t, 1.0, 0.5, KP, KD)
    assert np.all(np.isfinite(e)) and np.all(np.isfinite(ed))
    np.testing.assert_array_equal(e[-1], 0.0)
    np.testing.assert_array_equal(e[3, :3], 0.0)             # e^{−(α−β) t} with α − β >= 0.5 at t = 2000
    b = math.sqrt(24.0)                                       # the slow over-damped axis: α − β ≈ 0.1
    assert e[3, 3] == pytest.approx(0.5 * math.exp((b - 5.0) * 2000.0) * (1.0 + 5.5 / b), rel=1e-9)
    assert damping_cases(KP, KD) == ["under", "critical", "over", "over"]


def test_undamped_axes_raise_no_floating_point_error_up_to_600_s():
    t = np.array([0.0, 1.0, 100.0, 400.0, 600.0])
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        e, ed = error_ode_solution(t, [1.0, 0.0], [0.5, 1.0], [1.0, 4.0], 0.0)
    np.testing.assert_allclose(e[:, 0], np.cos(t) + 0.5 * np.sin(t), atol=1e-12)
    np.testing.assert_allclose(e[:, 1], np.sin(2.0 * t) / 2.0, atol=1e-12)
    np.testing.assert_allclose(ed[:, 0], -np.sin(t) + 0.5 * np.cos(t), atol=1e-12)
