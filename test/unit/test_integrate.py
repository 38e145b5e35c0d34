"""rpr_sim.world.integrate: the RK4 and semi-implicit Euler steps, their accuracy, energy conservation,
sub-steps, the end stops, divergence and argument checking."""

from __future__ import annotations

import math

import numpy as np
import pytest
from robotkit import write_robot

from rpr_sim.model import load_robot
from rpr_sim.world.integrate import DivergenceError, Integrator


@pytest.fixture(scope="module")
def rpr():
    """The shipped arm: frictionless, with end stops on the prismatic stroke."""
    return load_robot("rpr")


@pytest.fixture(scope="module")
def free_arm(tmp_path_factory):
    """No friction and no end stops: a conservative system (the slider may leave its stroke)."""
    d = tmp_path_factory.mktemp("free")
    return load_robot(write_robot(d, "rpr_free", viscous_friction=[0.0] * 3, coulomb_friction=[0.0] * 3,
                                  stop_stiffness=[0.0] * 3, stop_damping=[0.0] * 3))


def energy(model, q, qd):
    return model.kinetic_energy(q, qd) + model.potential_energy(q)


Q0 = np.array([0.5, 0.0, 0.3])
QD0 = np.array([1.0, 0.2, -1.0])
TAU = np.array([1.0, 5.0, 0.2])
WRENCH = np.array([2.0, -1.0, 3.0, 0.1, 0.0, -0.2])


# --- one step, written out -------------------------------------------------------------------

def test_rk4_step_is_classical_rk4(free_arm):
    """x = (q, q̇), ẋ = f(x) = (q̇, forward_dynamics(q, q̇, τ, h_e)): one step equals the textbook RK4."""
    m, h = free_arm, 1e-3

    def f(x):
        q, qd = x[:3], x[3:]
        return np.concatenate([qd, m.forward_dynamics(q, qd, TAU, WRENCH)])

    x = np.concatenate([Q0, QD0])
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    expected = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    q, qd = Integrator(m, h).step(Q0, QD0, TAU, WRENCH)
    np.testing.assert_allclose(np.concatenate([q, qd]), expected, rtol=0, atol=1e-14)


@pytest.mark.parametrize("robot", ["rpr", "pendulum"])  # the unrolled 3-joint path and the generic one
def test_rk4_float_stages_are_bit_identical_to_the_vector_form(robot):
    """step() does the stage arithmetic on Python floats (speed); it must give the vector form's bits,
    with end stops (inside and beyond the stroke) and with a wrench."""
    m, h = load_robot(robot), 1e-3
    n = m.nq
    rng = np.random.default_rng(7)
    tau = rng.normal(size=n) * 5.0

    def acc(q, qd, wrench):
        return m.forward_dynamics(q, qd, tau + m.joint_stop_torque(q, qd), wrench)

    lo = np.where(np.isfinite(m.lower), m.lower - 0.02, -1.0)  # sometimes beyond a stop
    hi = np.where(np.isfinite(m.upper), m.upper + 0.02, 1.0)
    integrator = Integrator(m, h)
    for i in range(300):
        q, qd = rng.uniform(lo, hi), rng.normal(size=n)
        wrench = WRENCH * rng.normal() if i % 3 == 0 else None
        a1 = acc(q, qd, wrench)
        v2 = qd + 0.5 * h * a1
        a2 = acc(q + 0.5 * h * qd, v2, wrench)
        v3 = qd + 0.5 * h * a2
        a3 = acc(q + 0.5 * h * v2, v3, wrench)
        v4 = qd + h * a3
        a4 = acc(q + h * v3, v4, wrench)
        q_next = q + (h / 6.0) * (qd + 2.0 * v2 + 2.0 * v3 + v4)
        qd_next = qd + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        got_q, got_qd = integrator.step(q, qd, tau, wrench)
        assert np.array_equal(got_q, q_next) and np.array_equal(got_qd, qd_next), i


def test_semi_implicit_euler_step(free_arm):
    """q̇⁺ = q̇ + h q̈(q, q̇), then q⁺ = q + h q̇⁺ (the updated velocity)."""
    m, h = free_arm, 1e-3
    qd_next = QD0 + h * m.forward_dynamics(Q0, QD0, TAU, WRENCH)
    q_next = Q0 + h * qd_next
    q, qd = Integrator(m, h, method="semi_implicit_euler").step(Q0, QD0, TAU, WRENCH)
    np.testing.assert_allclose(qd, qd_next, rtol=0, atol=1e-15)
    np.testing.assert_allclose(q, q_next, rtol=0, atol=1e-15)


@pytest.mark.parametrize(("method", "order"), [("rk4", 4), ("semi_implicit_euler", 1)])
def test_convergence_order(method, order, free_arm):
    """Halving dt divides the error after 0.4 s by 2^order (against RK4 at dt = 0.1 ms)."""
    def run(method, dt, T=0.4):
        integ = Integrator(free_arm, dt, method=method)
        q, qd = Q0.copy(), QD0.copy()
        for _ in range(round(T / dt)):
            q, qd = integ.step(q, qd, TAU)
        return np.concatenate([q, qd])

    ref = run("rk4", 1e-4)
    e1, e2 = (np.max(np.abs(run(method, dt) - ref)) for dt in (4e-3, 2e-3))
    ratio = e1 / e2
    assert 2**order * 0.8 < ratio < 2**order * 1.25, f"{method}: error ratio {ratio:.3g}"


# --- energy ------------------------------------------------------------------------------------

def test_rk4_conserves_energy_in_free_motion(free_arm):
    """Zero torque, no friction, no stops: T + U is constant. RK4 at dt = 1 ms over 5 s.

    (The slider has no stops in this copy and falls out of its stroke; the equations of motion are
    still eq 2.3 and conserve T + U.)
    """
    rng = np.random.default_rng(0)
    m = free_arm
    q = rng.uniform(0.5 * m.lower, 0.5 * m.upper)
    qd = rng.uniform(-0.5, 0.5, 3)
    E0 = energy(m, q, qd)
    assert abs(E0) > 1.0  # so that a relative drift means something
    integ = Integrator(m, 1e-3, method="rk4")
    zero = np.zeros(3)
    worst = 0.0
    T_max = 0.0
    for _ in range(5000):
        q, qd = integ.step(q, qd, zero)
        worst = max(worst, abs(energy(m, q, qd) - E0))
        T_max = max(T_max, m.kinetic_energy(q, qd))
    drift = worst / abs(E0)
    print(f"\nRK4 dt=1ms, 5 s free motion: E0 = {E0:.6g} J, max |E - E0| = {worst:.3g} J, "
          f"relative drift = {drift:.3g} (max T = {T_max:.4g} J)")
    assert T_max > 10.0  # the arm did move
    assert drift < 1e-6


def test_energy_changes_by_the_work_of_the_torque(free_arm):
    """With a constant τ, E(t) - E(0) = ∫ τᵀ q̇ dt = τᵀ (q(t) - q(0)): τ enters with the right sign."""
    m = free_arm
    integ = Integrator(m, 1e-3)
    q, qd = Q0.copy(), QD0.copy()
    E0 = energy(m, q, qd)
    for _ in range(500):
        q, qd = integ.step(q, qd, TAU)
    work = TAU @ (q - Q0)
    assert abs(work) > 0.1
    assert energy(m, q, qd) - E0 == pytest.approx(work, abs=1e-7)


def test_wrench_does_work_through_the_end_effector(free_arm):
    """A constant wrench h_e exerted ON the environment does work -h_eᵀ Δp (pure force, no moment)."""
    m = free_arm
    h_e = np.array([3.0, 0.0, -4.0, 0.0, 0.0, 0.0])
    integ = Integrator(m, 1e-3)
    q, qd = Q0.copy(), QD0.copy()
    E0, p0 = energy(m, q, qd), m.ee_position(q)
    zero = np.zeros(3)
    for _ in range(500):
        q, qd = integ.step(q, qd, zero, h_e)
    work = -h_e[:3] @ (m.ee_position(q) - p0)
    assert abs(work) > 0.1
    assert energy(m, q, qd) - E0 == pytest.approx(work, abs=1e-7)


# --- sub-steps ----------------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["rk4", "semi_implicit_euler"])
def test_substeps_equal_repeated_steps_with_held_torque(method, rpr):
    dt = 1e-3
    five = Integrator(rpr, dt, method=method, substeps=5)
    one = Integrator(rpr, dt, method=method)
    assert five.period == pytest.approx(5 * dt)
    q_a, qd_a = Q0.copy(), QD0.copy()
    q_b, qd_b = Q0.copy(), QD0.copy()
    for _ in range(3):
        q_a, qd_a = five.step(q_a, qd_a, TAU, WRENCH)
        for _ in range(5):
            q_b, qd_b = one.step(q_b, qd_b, TAU, WRENCH)
    np.testing.assert_array_equal(q_a, q_b)
    np.testing.assert_array_equal(qd_a, qd_b)
    assert five.steps == one.steps == 15
    assert np.max(np.abs(q_a - Q0)) > 1e-3


# --- the end stops -------------------------------------------------------------------------------

@pytest.mark.parametrize("side", ["upper", "lower"])
def test_end_stop_holds_the_effort_limit(side, rpr):
    """The prismatic pushed at its effort limit against a stop stays within a few mm of the limit,
    and the stop only ever pushes back (never pulls the slider into the stop)."""
    sign = 1.0 if side == "upper" else -1.0
    limit = rpr.upper[1] if side == "upper" else rpr.lower[1]
    force = sign * rpr.effort_limit[1]
    assert abs(force) == 150.0
    integ = Integrator(rpr, 1e-3)
    q, qd = np.array([0.3, 0.0, 0.2]), np.zeros(3)
    tau = np.array([0.0, force, 0.0])
    penetration, stop = [], []
    for _ in range(2000):
        q, qd = integ.step(q, qd, tau)
        penetration.append(sign * (q[1] - limit))
        stop.append(rpr.joint_stop_torque(q, qd))
    penetration, stop = np.array(penetration), np.array(stop)
    assert penetration.max() > 0           # it did reach the stop
    assert penetration.max() < 1e-2        # the impact at ~5 m/s dents it by a few mm
    # at rest on the stop: k x = force (minus the part of gravity along the slider): ~1.5 mm
    assert 0.5e-3 < penetration[-1] < 3e-3
    assert np.all(sign * stop[:, 1] <= 0.0)   # pushes back only
    np.testing.assert_array_equal(stop[:, [0, 2]], 0.0)  # no stops on the revolute joints
    np.testing.assert_array_equal(stop[penetration < 0, 1], 0.0)  # nothing inside the stroke


def test_end_stop_does_not_pull_on_the_rebound(rpr):
    """Hitting the stop at 1 m/s: while the slider leaves it fast, -k x - c v would pull; the stop gives 0."""
    integ = Integrator(rpr, 1e-3)
    q, qd = np.array([0.0, 0.24, 0.0]), np.array([0.0, 1.0, 0.0])
    k, c = rpr.stop_stiffness[1], rpr.stop_damping[1]
    would_pull = 0
    slowest = 0.0
    for _ in range(300):
        q, qd = integ.step(q, qd, rpr.gravity(q))  # gravity held, so the slider is free along its axis
        over = q[1] - rpr.upper[1]
        tau_stop = rpr.joint_stop_torque(q, qd)[1]
        slowest = min(slowest, qd[1])
        assert tau_stop <= 0.0
        if over > 0 and -k * over - c * qd[1] > 0:
            would_pull += 1
            assert tau_stop == 0.0
        elif over > 0:
            assert tau_stop == pytest.approx(-k * over - c * qd[1], rel=1e-12)
    assert would_pull > 0  # the case the clamp exists for did happen
    assert slowest < -0.05  # it bounced back (the stop is close to critically damped)


def test_joint_stop_torque_values(rpr):
    k, c = rpr.stop_stiffness[1], rpr.stop_damping[1]
    up, lo = rpr.upper[1], rpr.lower[1]
    q = np.array([0.0, up + 1e-3, 0.0])
    np.testing.assert_allclose(rpr.joint_stop_torque(q, np.array([0, 0.1, 0])), [0, -k * 1e-3 - c * 0.1, 0])
    np.testing.assert_allclose(rpr.joint_stop_torque(q, np.array([0, -10.0, 0])), 0.0)  # leaving fast
    q = np.array([0.0, lo - 2e-3, 0.0])
    np.testing.assert_allclose(rpr.joint_stop_torque(q, np.zeros(3)), [0, 2e-3 * k, 0])
    np.testing.assert_allclose(rpr.joint_stop_torque(np.array([3.0, 0.0, -1.9]), np.ones(3) * 5), 0.0)


# --- divergence ------------------------------------------------------------------------------------

@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("method", ["rk4", "semi_implicit_euler"])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_torque_raises_divergence(method, bad, rpr):
    integ = Integrator(rpr, 1e-3, method=method, substeps=2)
    q, qd = integ.step(Q0, QD0, TAU)            # physics steps 1 and 2 are fine
    with pytest.raises(DivergenceError) as err:
        integ.step(q, qd, np.array([bad, 0.0, 0.0]))
    e = err.value
    assert e.step == 3
    assert "physics step 3" in str(e)
    assert "non-finite" in str(e)
    assert "q = [" in str(e) and "qd = [" in str(e)
    assert e.q.shape == (3,) and e.qd.shape == (3,)


def test_runaway_velocity_raises_divergence(rpr):
    integ = Integrator(rpr, 1e-3, velocity_bound=50.0)
    with pytest.raises(DivergenceError, match=r"exceeded 50 at physics step \d+") as err:
        q, qd = Q0.copy(), QD0.copy()
        for _ in range(100):
            q, qd = integ.step(q, qd, np.array([1e6, 0.0, 0.0]))
    assert np.max(np.abs(err.value.qd)) > 50.0
    assert np.all(np.isfinite(err.value.q))


# --- construction -----------------------------------------------------------------------------------

@pytest.mark.parametrize(("kwargs", "match"), [
    ({"dt": 0.0}, "dt must be > 0"),
    ({"dt": -1e-3}, "dt must be > 0"),
    ({"dt": math.nan}, "dt must be > 0"),
    ({"dt": 1e-3, "method": "euler"}, "method must be one of rk4, semi_implicit_euler"),
    ({"dt": 1e-3, "substeps": 0}, "substeps must be >= 1"),
])
def test_constructor_validation(kwargs, match, rpr):
    with pytest.raises(ValueError, match=match):
        Integrator(rpr, **kwargs)
