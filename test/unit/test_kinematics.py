"""Kinematics of the RPR arm against the report (section 1): eq 1.1, the DH table, the IK of 1.2, Jacobians.

Everything here is checked against something written independently of rpr_sim.model: the report's
equations typed out literally, a numpy DH product written in this file, or finite differences.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from robotkit import dh, rot_log, rot_z

from rpr_sim.model import UnreachableError, load_robot

# The report's constants (section 1.2: "l_0 = 3/20, l_1 = 2/5, l_2 = 3/10, l_3 = 4/25").
L0, L1, L2, L3 = 3 / 20, 2 / 5, 3 / 10, 4 / 25


@pytest.fixture(scope="module")
def rpr():
    return load_robot("rpr")


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)


def random_q(model, rng, n, shrink=1.0):
    mid = 0.5 * (model.lower + model.upper)
    half = 0.5 * (model.upper - model.lower) * shrink
    return rng.uniform(mid - half, mid + half, size=(n, model.nq))


# --- the report's equations, typed out literally ----------------------------------------------

def eq_1_1(q):
    """Eq 1.1 of the report with θ0 = q1, d1 = q2, θ2 = q3."""
    theta0, d1, theta2 = q
    sin, cos = math.sin, math.cos
    x = 2 * cos(theta0) / 5 - 3 * sin(theta0) / 10 - 4 * cos(theta2) * sin(theta0) / 25 - d1 * sin(theta0)
    y = -4 * sin(theta2) / 25
    z = (3 * cos(theta0) / 10 + 2 * sin(theta0) / 5 + 4 * cos(theta0) * cos(theta2) / 25 + d1 * cos(theta0)
         + 3 / 20)
    return np.array([x, y, z])


def report_theta0_arctan(x, z, M):
    """The report's final θ0 formula (section 1.2), a plain arctan of a quotient."""
    return math.atan((2 / 5 * (z - 3 / 20) - x * M) / (2 / 5 * x + (z - 3 / 20) * M))


# --- an independent DH product -----------------------------------------------------------------

def dh_chain(q, theta_23):
    """Table 1 of the report, with the row 2-3 theta given (0 as printed, -pi/2 as corrected)."""
    q1, q2, q3 = q
    rows = [
        (0.0, math.pi / 2, L0, 0.0),          # b-1
        (L1, -math.pi / 2, 0.0, q1),          # 1-2
        (0.0, -math.pi / 2, q2 + L2, theta_23),  # 2-3
        (L3, 0.0, 0.0, q3 - math.pi / 2),     # 3-ee
    ]
    T = np.eye(4)
    for row in rows:
        T = T @ dh(*row)
    return T


def vee(S):
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


# --- direct kinematics ---------------------------------------------------------------------------

def test_yaml_lengths_are_the_reports(rpr):
    assert rpr.lengths == pytest.approx({"l0": L0, "l1": L1, "l2": L2, "l3": L3}, abs=1e-15)


def test_fk_matches_eq_1_1(rpr, rng):
    qs = random_q(rpr, rng, 300)
    worst = 0.0
    for q in qs:
        p = rpr.ee_position(q)
        worst = max(worst, float(np.max(np.abs(p - eq_1_1(q)))))
        T = rpr.fk(q)
        np.testing.assert_allclose(T[:3, 3], p, atol=1e-15)
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
    assert worst < 1e-12, f"max |fk - eq 1.1| = {worst:.3g} m"


def test_fk_zero_pose():
    # At q = 0 eq 1.1 gives x = 2/5, y = 0, z = 3/10 + 4/25 + 3/20 (figure 1.1's zero pose).
    np.testing.assert_allclose(eq_1_1([0.0, 0.0, 0.0]), [0.4, 0.0, 0.61], atol=1e-15)
    model = load_robot("rpr")
    np.testing.assert_allclose(model.ee_position(np.zeros(3)), [0.4, 0.0, 0.61], atol=1e-15)


def test_fk_full_pose_matches_corrected_dh_table(rpr, rng):
    """The whole 4x4 pose (orientation included) equals the DH product with theta_23 = -pi/2."""
    for q in random_q(rpr, rng, 200):
        np.testing.assert_allclose(rpr.fk(q), dh_chain(q, -math.pi / 2), atol=1e-12)


def test_printed_dh_table_is_an_erratum(rpr, rng):
    """Table 1 as printed (theta = 0 on row 2-3) makes the arm planar and does not give eq 1.1.

    The YAML uses theta = -pi/2 on that row, which reproduces eq 1.1 exactly.
    """
    qs = random_q(rpr, rng, 200)
    printed = np.array([dh_chain(q, 0.0)[:3, 3] for q in qs])
    corrected = np.array([dh_chain(q, -math.pi / 2)[:3, 3] for q in qs])
    eq = np.array([eq_1_1(q) for q in qs])
    assert np.max(np.abs(printed[:, 1])) < 1e-15            # y = 0 whatever q3 is
    assert np.max(np.abs(eq[:, 1])) > 0.1                   # while eq 1.1 has y = -l3 sin(q3)
    assert np.max(np.linalg.norm(printed - eq, axis=1)) > 0.1
    np.testing.assert_allclose(corrected, eq, atol=1e-12)
    assert rpr.description.dh[2].theta == pytest.approx(-math.pi / 2, abs=1e-15)


# --- inverse kinematics -------------------------------------------------------------------------

def same_angle(a, b, tol):
    return abs(wrap(a - b)) < tol


def test_ik_all_round_trip_every_branch(rpr, rng):
    n_branches = 0
    for q in random_q(rpr, rng, 200):
        p = eq_1_1(q)
        sols = rpr.ik_all(p)
        assert 1 <= len(sols) <= 4
        for s in sols:
            np.testing.assert_allclose(eq_1_1(s), p, atol=1e-10)
            np.testing.assert_allclose(rpr.ee_position(s), p, atol=1e-10)
        n_branches += len(sols)
        # the configuration p came from is one of the branches (q1 up to 2 pi)
        assert any(same_angle(s[0], q[0], 1e-9) and abs(s[1] - q[1]) < 1e-9 and same_angle(s[2], q[2], 1e-9)
                   for s in sols), (q, sols)
    assert n_branches == 4 * 200  # generic points have both theta2 branches and both signs of M


def test_report_arctan_is_wrong_by_pi_when_denominator_negative(rpr):
    q_true = np.array([2.5, 0.1, 0.3])
    x, y, z = eq_1_1(q_true)
    # the report's steps, literally
    theta2 = math.asin(-25 / 4 * y)
    d1 = math.sqrt(x**2 + (z - 3 / 20) ** 2 - (2 / 5) ** 2) - 3 / 10 - 4 * math.cos(theta2) / 25
    M = 3 / 10 + 4 * math.cos(theta2) / 25 + d1
    assert theta2 == pytest.approx(0.3, abs=1e-12)
    assert d1 == pytest.approx(0.1, abs=1e-12)
    denominator = 2 / 5 * x + (z - 3 / 20) * M
    assert denominator < 0
    theta0_report = report_theta0_arctan(x, z, M)
    assert abs(abs(theta0_report - q_true[0]) - math.pi) < 1e-12  # off by exactly pi
    wrong = eq_1_1([theta0_report, d1, theta2])
    assert abs(wrong[0] - x) > 0.3 and abs(wrong[2] - z) > 0.3    # (x, z - l0) mirrored through the axis
    theta0_atan2 = math.atan2(2 / 5 * (z - 3 / 20) - x * M, 2 / 5 * x + (z - 3 / 20) * M)
    np.testing.assert_allclose(eq_1_1([theta0_atan2, d1, theta2]), [x, y, z], atol=1e-12)
    np.testing.assert_allclose(rpr.ik([x, y, z], q_hint=q_true), q_true, atol=1e-10)


def test_report_arctan_is_right_when_denominator_positive():
    """The control case: with a positive denominator the printed arctan and atan2 agree."""
    q_true = np.array([0.7, 0.05, -0.4])
    x, _, z = eq_1_1(q_true)
    M = 3 / 10 + 4 * math.cos(q_true[2]) / 25 + q_true[1]
    assert 2 / 5 * x + (z - 3 / 20) * M > 0
    assert report_theta0_arctan(x, z, M) == pytest.approx(q_true[0], abs=1e-12)


def test_ik_returns_the_configuration_near_the_hint(rpr, rng):
    for q in random_q(rpr, rng, 200):
        s = rpr.ik(eq_1_1(q), q_hint=q)
        np.testing.assert_allclose(s, q, atol=1e-9)
        assert np.all(s >= rpr.lower - 1e-9) and np.all(s <= rpr.upper + 1e-9)


def test_ik_picks_the_branch_closest_to_the_hint_within_limits(rpr):
    # q3 = 1.3 and pi - 1.3 = 1.84 are both inside [-2, 2]: two branches within the limits.
    qa = np.array([0.3, 0.0, 1.3])
    qb = np.array([0.3, L3 * (math.cos(1.3) - math.cos(math.pi - 1.3)), math.pi - 1.3])
    p = eq_1_1(qa)
    np.testing.assert_allclose(eq_1_1(qb), p, atol=1e-12)
    assert np.all(qb >= rpr.lower) and np.all(qb <= rpr.upper)
    np.testing.assert_allclose(rpr.ik(p, q_hint=[0.3, 0.0, 1.0]), qa, atol=1e-10)
    np.testing.assert_allclose(rpr.ik(p, q_hint=[0.3, 0.1, 2.0]), qb, atol=1e-10)
    # without a hint: closest to the middle of the limits (q = 0): qa
    np.testing.assert_allclose(rpr.ik(p), qa, atol=1e-10)
    # the other two branches (M < 0) need q2 far below the stroke: never chosen
    others = [s for s in rpr.ik_all(p) if s[1] < rpr.lower[1]]
    assert len(others) == 2
    for hint in others:
        s = rpr.ik(p, q_hint=hint)
        assert np.all(s >= rpr.lower - 1e-9) and np.all(s <= rpr.upper + 1e-9)


def test_ik_shifts_q1_by_2pi_into_the_limits_near_the_hint(rpr):
    q = np.array([3.0, 0.05, 0.2])
    s = rpr.ik(eq_1_1(q), q_hint=[3.1, 0.0, 0.0])
    np.testing.assert_allclose(s, q, atol=1e-10)


def test_ik_unreachable_y_beyond_l3(rpr):
    with pytest.raises(UnreachableError, match=r"l3"):
        rpr.ik([0.4, 1.01 * L3, 0.6])
    with pytest.raises(UnreachableError, match=r"l3"):
        rpr.ik_all([0.4, -1.01 * L3, 0.6])


def test_ik_unreachable_inside_l1_circle(rpr):
    # 0.1 m from the shoulder axis, which is at (x, z) = (0, l0): inside the l1 = 0.4 m circle
    with pytest.raises(UnreachableError, match=r"inside") as err:
        rpr.ik([0.1, 0.0, L0])
    assert "l1" in str(err.value)


def test_ik_unreachable_outside_the_stroke(rpr):
    # 2 m away: M = sqrt(4 - l1^2) needs q2 ~ 1.5 m; the stroke ends at 0.25 m
    p = [2.0, 0.0, L0]
    assert len(rpr.ik_all(p)) > 0   # the closed form has solutions, all beyond the limits
    with pytest.raises(UnreachableError, match=r"within the joint limits") as err:
        rpr.ik(p)
    assert "joint2" in str(err.value)


def test_ik_rejects_a_non_finite_target(rpr):
    with pytest.raises(UnreachableError):
        rpr.ik([float("nan"), 0.0, 0.5])


# --- Jacobians ----------------------------------------------------------------------------------

H = 1e-6


def test_position_jacobian_vs_finite_differences(rpr, rng):
    for q in random_q(rpr, rng, 50):
        J = rpr.jacobian(q)
        assert J.shape == (6, 3)
        fd = np.column_stack([(eq_1_1(q + H * e) - eq_1_1(q - H * e)) / (2 * H) for e in np.eye(3)])
        np.testing.assert_allclose(J[:3], fd, atol=1e-8)
        np.testing.assert_allclose(rpr.position_jacobian(q), fd, atol=1e-8)


def test_angular_jacobian_vs_rotation_log(rpr, rng):
    for q in random_q(rpr, rng, 50):
        J = rpr.jacobian(q)
        R = dh_chain(q, -math.pi / 2)[:3, :3]
        for j, e in enumerate(np.eye(3)):
            Rp = dh_chain(q + H * e, -math.pi / 2)[:3, :3]
            Rm = dh_chain(q - H * e, -math.pi / 2)[:3, :3]
            w_log = rot_log(Rp @ Rm.T) / (2 * H)       # R(q + h) = exp(2h [w]) R(q - h)
            S = (Rp - Rm) / (2 * H) @ R.T               # dR/dq_j R^T = [w]
            np.testing.assert_allclose(S, -S.T, atol=1e-8)
            np.testing.assert_allclose(J[3:, j], w_log, atol=1e-8)
            np.testing.assert_allclose(J[3:, j], vee(S), atol=1e-8)
        # the prismatic joint does not rotate the end effector
        np.testing.assert_allclose(J[3:, 1], 0.0, atol=1e-15)


def rot_y(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def test_analytic_jacobian_vs_finite_differences_of_euler_angles(rpr, rng):
    """[J_P; T(φ)⁻¹ J_O] is the derivative of ee_pose (position and its Euler angles) w.r.t. q."""
    checked = 0
    for q in random_q(rpr, rng, 100):
        theta = rpr.ee_pose(q)[4]
        if abs(math.sin(theta)) < 0.3:  # near the ZYZ representation singularity (theta = 0 or pi)
            continue
        JA = rpr.analytic_jacobian(q)
        fd = np.zeros((6, 3))
        for j, e in enumerate(np.eye(3)):
            d = rpr.ee_pose(q + H * e) - rpr.ee_pose(q - H * e)
            d[3:] = [wrap(v) for v in d[3:]]
            fd[:, j] = d / (2 * H)
        np.testing.assert_allclose(JA, fd, atol=1e-7)
        np.testing.assert_allclose(JA[:3], rpr.jacobian(q)[:3], atol=1e-15)
        checked += 1
    assert checked >= 30


def test_ee_pose_angles_rebuild_the_rotation(rpr, rng):
    """ee_pose's angles are ZYZ (model.py's convention): R = Rz(φ) Ry(θ) Rz(ψ), θ in [0, π]."""
    for q in random_q(rpr, rng, 50):
        pose = rpr.ee_pose(q)
        phi, theta, psi = pose[3:]
        assert 0.0 <= theta <= math.pi
        R = rot_z(phi)[:3, :3] @ rot_y(theta) @ rot_z(psi)[:3, :3]
        np.testing.assert_allclose(R, dh_chain(q, -math.pi / 2)[:3, :3], atol=1e-12)
        np.testing.assert_allclose(pose[:3], eq_1_1(q), atol=1e-12)


def test_jdot_qdot_vs_finite_differences(rpr, rng):
    for q in random_q(rpr, rng, 50, shrink=0.9):
        qd = rng.uniform(-2, 2, 3)
        h = 1e-6
        Jp, Jm = rpr.jacobian(q + h * qd), rpr.jacobian(q - h * qd)
        fd = (Jp - Jm) / (2 * h) @ qd                   # d/dt J(q(t)) qd along q(t) = q + t qd
        np.testing.assert_allclose(rpr.jdot_qdot(q, qd), fd, atol=1e-7)


def test_jdot_qdot_is_the_acceleration_of_the_end_effector(rpr, rng):
    """Second differences of eq 1.1 along q(t) = q + t qd (q̈ = 0) give the linear part."""
    for q in random_q(rpr, rng, 20, shrink=0.9):
        qd = rng.uniform(-2, 2, 3)
        h = 1e-4
        acc = (eq_1_1(q + h * qd) - 2 * eq_1_1(q) + eq_1_1(q - h * qd)) / h**2
        np.testing.assert_allclose(rpr.jdot_qdot(q, qd)[:3], acc, atol=1e-5)


def test_ee_transform_and_twist_is_fk_and_ee_velocity_bit_for_bit(rpr, rng):
    """One kinematics pass for the recorder gives the very bits of the two separate calls."""
    for _ in range(50):
        q, qd = rng.uniform(-1, 1, 3) * [1.5, 0.1, 1.5], rng.normal(size=3)
        H, twist = rpr.ee_transform_and_twist(q, qd)
        assert H.tobytes() == rpr.fk(q).tobytes()
        assert twist.tobytes() == rpr.ee_velocity(q, qd).tobytes()
