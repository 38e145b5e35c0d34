"""The plant core's contract, case by case: what it refuses (the reason keys are the counter keys), what
it clamps, what it counts, and the values its constructor settles on. The node tier exercises the same
paths through ROS; these pin them in microseconds."""

from __future__ import annotations

import numpy as np
import pytest

from rpr_sim.model import RobotModel, load_robot
from rpr_sim.world.integrate import DivergenceError
from rpr_sim.world.plant import CommandError, Plant, PlantCounters

DT = 1e-3
Q0 = np.array([0.3, 0.05, 0.4])


@pytest.fixture(scope="module")
def rpr() -> RobotModel:
    return load_robot("rpr")


# --- the constructor ----------------------------------------------------------------------------

def test_initial_state_is_a_float_vector_of_the_joints(rpr):
    p = Plant(rpr, [[0, 0, 0]], [[1, 2, 3]], dt=DT)  # integers, one row: flattened to floats
    assert p.q.shape == p.qd.shape == (3,)
    assert p.q.dtype == p.qd.dtype == np.float64
    np.testing.assert_array_equal(p.qd, [1.0, 2.0, 3.0])
    assert p.k == 0 and p.t_ns == 0 and p.counters.steps == 0


@pytest.mark.parametrize("q0,qd0,match", [
    (np.zeros(2), np.zeros(3), "expected 3 positions and 3 velocities, got 2 and 3"),
    (np.zeros(3), np.zeros(4), "expected 3 positions and 3 velocities, got 3 and 4"),
    (np.array([0.0, np.nan, 0.0]), np.zeros(3), "initial state: non-finite values"),
    (np.zeros(3), np.array([0.0, 0.0, np.inf]), "initial state: non-finite values"),
])
def test_a_bad_initial_state_is_refused_naming_it(rpr, q0, qd0, match):
    with pytest.raises(ValueError, match=f"^initial state: {match.removeprefix('initial state: ')}$"):
        Plant(rpr, q0, qd0, dt=DT)


@pytest.mark.parametrize("dt", [0.0, -1e-3, 0.4e-9, 1.0000004e-3])
def test_dt_must_be_a_positive_whole_number_of_nanoseconds(rpr, dt):
    with pytest.raises(ValueError, match=r"^dt must be a positive whole number of nanoseconds, got "):
        Plant(rpr, Q0, np.zeros(3), dt=dt)


@pytest.mark.parametrize("dt,ns", [(1e-9, 1), (1.0000000001e-3, 1_000_000), (2.5e-3, 2_500_000), (1.0, 10**9)])
def test_dt_within_a_picosecond_of_whole_nanoseconds_is_accepted(rpr, dt, ns):
    p = Plant(rpr, Q0, np.zeros(3), dt=dt, substeps=3)
    assert p.period_ns == 3 * ns
    assert p.integrator.dt == ns / 1e9 and p.integrator.substeps == 3


def test_the_integration_method_and_the_effort_limit_are_passed_on(rpr):
    p = Plant(rpr, Q0, np.zeros(3), dt=DT, method="semi_implicit_euler", effort_limit=[1, 2, 3])
    assert p.integrator.method == "semi_implicit_euler"
    assert p.effort_limit.dtype == np.float64
    np.testing.assert_array_equal(p.effort_limit, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(Plant(rpr, Q0, np.zeros(3), dt=DT).effort_limit, rpr.effort_limit)


def test_safe_damping_defaults_to_five_and_is_lowered_to_b_ii_over_the_period(rpr):
    p = Plant(rpr, Q0, np.zeros(3), dt=DT)
    np.testing.assert_array_equal(p.safe_damping, 5.0)  # B_33 / T = 5.2 at 1 ms: not lowered
    assert p.notes == []
    B = np.diag(rpr.mass_matrix(Q0))
    two = Plant(rpr, Q0, np.zeros(3), dt=DT, substeps=2, safe_damping=[1, 1, 4])  # T = 2 ms: B_33 / T = 2.6
    np.testing.assert_array_equal(two.safe_damping, [1.0, 1.0, B[2] / 2e-3])
    assert len(two.notes) == 1 and "joint3" in two.notes[0] and "lowered from 4 to 2.6" in two.notes[0]
    exact = Plant(rpr, Q0, np.zeros(3), dt=DT, safe_damping=B / DT)  # at the bound: kept, no note
    assert exact.notes == []
    np.testing.assert_array_equal(exact.safe_damping, B / DT)


# --- commands and wrenches -------------------------------------------------------------------------

@pytest.mark.parametrize("tau,names,reason,match", [
    (np.zeros(3), ["a", "b", "c"], "wrong_names", r"joint names \['a', 'b', 'c'\] do not match"),
    (np.zeros(2), None, "wrong_size", "expected 3 efforts, got 2"),
    (np.array([0.0, np.nan, 0.0]), None, "non_finite", r"non-finite effort \[0.0, nan, 0.0\]"),
])
def test_a_bad_command_is_refused_with_its_reason(rpr, tau, names, reason, match):
    p = Plant(rpr, Q0, np.zeros(3), dt=DT)
    with pytest.raises(CommandError, match=match) as info:
        p.check_command(tau, names)
    assert info.value.reason == reason


def test_a_good_command_is_a_float_vector(rpr):
    p = Plant(rpr, Q0, np.zeros(3), dt=DT)
    for names in (None, [], rpr.joint_names):
        tau = p.check_command([1, 2, 3], names)
        assert tau.dtype == np.float64
        np.testing.assert_array_equal(tau, [1.0, 2.0, 3.0])


def test_contact_force_is_clamped_by_its_norm_beyond_the_bound_only(rpr):
    p = Plant(rpr, Q0, np.zeros(3), dt=DT, max_contact_force=100.0)
    w = p.check_contact(np.array([0.0, 0.0, 300.0, 0.0, 0.0, 0.0]))   # along z alone
    np.testing.assert_allclose(w, [0.0, 0.0, 100.0, 0.0, 0.0, 0.0])
    w = p.check_contact(np.array([60.0, 0.0, 0.0, 0.0, 0.0, 500.0]))  # a large moment is not a force
    np.testing.assert_array_equal(w, [60.0, 0.0, 0.0, 0.0, 0.0, 500.0])
    w = p.check_contact(np.array([100.0, 0.0, 0.0, 0.0, 0.0, 0.0]))  # at the bound: as given
    np.testing.assert_array_equal(w, [100.0, 0, 0, 0, 0, 0])
    assert p.counters.clamped_wrenches == 1
    ints = p.check_contact([1, 2, 3, 4, 5, 6])
    assert ints.dtype == np.float64
    with pytest.raises(CommandError, match=r"^contact wrench refused: \[1.0, nan") as info:
        p.check_contact(np.array([1.0, np.nan, 0, 0, 0, 0]))
    assert info.value.reason == "bad_wrench"
    default = Plant(rpr, Q0, np.zeros(3), dt=DT)
    assert np.linalg.norm(default.check_contact(np.array([10000.5, 0, 0, 0, 0, 0]))[:3]) == 1e4


# --- stepping, saturation, the safe hold, the counters ----------------------------------------------

def test_saturation_clamps_and_counts_only_the_joints_beyond_their_limit(rpr):
    p = Plant(rpr, Q0, np.zeros(3), dt=DT)
    lim = rpr.effort_limit
    for _ in range(2):
        p.apply(np.array([lim[0], 2.0 * lim[1], -3.0 * lim[2]]))  # joint 1 exactly at its limit
    np.testing.assert_array_equal(p.effort, [lim[0], lim[1], -lim[2]])
    assert p.counters.saturation_events == [0, 2, 2]


def test_the_safe_hold_is_saturated_on_both_sides(rpr):
    p = Plant(rpr, Q0, np.array([-100.0, 0.0, 100.0]), dt=DT, effort_limit=[5.0, 150.0, 1.0])
    tau = p.safe_torque()
    np.testing.assert_array_equal(tau[[0, 2]], [5.0, -1.0])
    assert tau[1] == pytest.approx(rpr.gravity(Q0)[1])


def test_apply_advances_time_the_counters_and_the_outputs(rpr):
    p = Plant(rpr, Q0, np.zeros(3), dt=DT, substeps=2)
    tau = np.array([1.0, 30.0, 0.1])
    for _ in range(3):
        p.apply(tau)
    assert p.k == 3 and p.counters.steps == 3 and p.t_ns == 6_000_000
    out = p.outputs()
    assert out.k == 3 and out.t_ns == 6_000_000
    np.testing.assert_array_equal(out.q, p.q)
    np.testing.assert_array_equal(out.effort, tau)
    np.testing.assert_array_equal(out.ee_position, rpr.ee_position(p.q))
    with pytest.raises(ValueError):  # free space: the shared zero wrench is read-only
        out.ee_wrench[0] = 1.0
    np.testing.assert_array_equal(out.ee_wrench, 0.0)


def test_divergence_names_the_control_step_and_the_state(rpr):
    p = Plant(rpr, Q0, np.zeros(3), dt=DT, effort_limit=[1e9] * 3)
    p.apply(np.zeros(3))
    with pytest.raises(DivergenceError, match=r"^the simulation diverged \(control step 1 -> 2\) at physics step "
                                              r"\d+: q = \[") as info:
        p.apply(np.array([0.0, 0.0, 1e9]))  # q̈_3 ~ 1e11: beyond the velocity bound in one step
    err = info.value
    assert err.step == 2 and err.q.shape == (3,) and abs(err.qd[2]) > 1e3
    assert p.k == 1  # the state is not advanced


def test_counters_count_by_reason_and_flatten_in_order():
    c = PlantCounters(saturation_events=[1, 0, 2])
    for reason in ("wrong_size", "non_finite", "wrong_size"):
        c.reject_command(reason)
    c.reject_wrench("non_finite")
    c.steps, c.clamped_wrenches, c.safe_hold_steps, c.watchdog_trips = 7, 3, 4, 1
    assert c.rejected_commands == {"wrong_size": 2, "non_finite": 1}
    assert list(c.values().items()) == [
        ("step", 7), ("rejected_commands", 3), ("rejected_commands.non_finite", 1),
        ("rejected_commands.wrong_size", 2), ("rejected_wrenches", 1), ("rejected_wrenches.non_finite", 1),
        ("clamped_wrenches", 3), ("saturation_events", 3), ("safe_hold_steps", 4), ("watchdog_trips", 1)]
    assert CommandError("wrong_size", "x").reason == "wrong_size"
