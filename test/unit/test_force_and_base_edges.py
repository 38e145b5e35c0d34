"""The force loop's integral (its gate at the contact threshold, the first step, a repeated stamp, the
unwinding by f̃ dt, the re-clamp when C_I changes), the parallel law's error_rate feedback written out,
its singular damping, and the base layer's guards: load_law's refusals, the torque check of
Controller.step (mis-sized, non-finite, and finite but overflowing τᵀτ) and Saturation's flags."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpr_controllers.base import ControlLaw, Controller, References, Saturation, State, check_vector, load_law
from rpr_controllers.force_control import ForceControl
from rpr_controllers.parallel_force_position import ParallelForcePosition
from rpr_sim.model import load_robot

Q = np.array([0.3, 0.5, -0.4])
QD = np.array([0.2, -0.1, 0.3])


@pytest.fixture(scope="module")
def rpr():
    return load_robot("rpr")


def force_ref(fz: float) -> References:
    return References(force=np.array([0.0, 0.0, fz]))


def wrench(fz: float) -> np.ndarray:
    return np.array([0.0, 0.0, fz, 0.0, 0.0, 0.0])


# --- the integral --------------------------------------------------------------------------------

def test_the_first_step_integrates_nothing(rpr):
    law = ForceControl(rpr, {"variant": "PI", "CI": 1.0, "integral_limit": 10.0})
    law.compute(5.0, State(Q, QD), force_ref(10.0), wrench(2.0))  # in contact, but no dt yet
    np.testing.assert_array_equal(law.integral, 0.0)


def test_the_integral_runs_by_the_force_error_times_dt_and_not_on_a_repeated_stamp(rpr):
    law = ForceControl(rpr, {"variant": "PI", "CI": 1.0, "integral_limit": 10.0})
    law.compute(0.0, State(Q, QD), force_ref(10.0), wrench(2.0))
    law.compute(0.002, State(Q, QD), force_ref(10.0), wrench(2.0))
    np.testing.assert_allclose(law.integral, [0.0, 0.0, 8.0 * 0.002], rtol=1e-15)
    assert law.integral_active
    law.compute(0.002, State(Q, QD), force_ref(10.0), wrench(2.0))  # the same stamp again: no dt
    assert not law.integral_active
    np.testing.assert_allclose(law.integral, [0.0, 0.0, 8.0 * 0.002], rtol=1e-15)


def test_a_force_exactly_at_the_threshold_is_no_contact_and_unwinds_by_the_error_times_dt(rpr):
    law = ForceControl(rpr, {"variant": "PI", "CI": 1.0, "integral_limit": 10.0, "contact_threshold": 0.5})
    law.compute(0.0, State(Q, QD), force_ref(-4.0), wrench(1.0))
    law.compute(0.01, State(Q, QD), force_ref(-4.0), wrench(1.0))        # contact: s_z = -5 * 0.01
    np.testing.assert_allclose(law.integral[2], -0.05, rtol=1e-15)
    law.compute(0.02, State(Q, QD), force_ref(2.0), wrench(0.5))         # |f_e| = threshold: free space
    assert not law.integral_active
    np.testing.assert_allclose(law.integral[2], -0.05 + 1.5 * 0.01, rtol=1e-12)  # toward 0 by f̃ dt


def test_changing_ci_at_run_time_clamps_the_integral_to_the_new_bound(rpr):
    law = ForceControl(rpr, {"variant": "PI", "CI": 1.0, "integral_limit": 0.05})
    law.integral = np.array([0.04, -0.04, 0.01])
    law.set_param("KP", 500.0)                       # any other gain leaves it alone
    np.testing.assert_array_equal(law.integral, [0.04, -0.04, 0.01])
    law.set_param("CI", 2.0)                         # |C_I s| <= 0.05: |s| <= 0.025
    np.testing.assert_allclose(law.integral, [0.025, -0.025, 0.01])


# --- the parallel law's velocity feedback ----------------------------------------------------------

def test_error_rate_feedback_adds_kd_on_the_reference_velocity_and_feeds_its_acceleration_forward(rpr):
    x = rpr.fk(Q)[:3, 3]
    xd_d, xdd_d = np.array([0.05, -0.02, 0.03]), np.array([0.4, 0.1, -0.2])
    ref = References(cartesian=(x + 0.01, xd_d, xdd_d), force=np.zeros(3))
    gains = {"KD": [30.0, 40.0, 50.0], "Md": [1.0, 2.0, 4.0], "variant": "P"}
    taus = {}
    for feedback in ("x_dot", "error_rate"):
        law = ParallelForcePosition(rpr, {**gains, "velocity_feedback": feedback})
        taus[feedback] = law.compute(0.0, State(Q, QD), ref, np.zeros(6))
        assert law.damping == 0.0  # away from singularities: the plain inverse
    J = law.kinematics(Q, QD).JP
    # a = ẍ_ff + M_d⁻¹ (K_D v + K_P e): the difference is ẍ_d + M_d⁻¹ K_D ẋ_d, mapped by B J_P⁻¹
    da = xdd_d + np.diag([1.0, 0.5, 0.25]) @ np.diag([30.0, 40.0, 50.0]) @ xd_d
    np.testing.assert_allclose(taus["error_rate"] - taus["x_dot"], rpr.mass_matrix(Q) @ np.linalg.solve(J, da),
                               rtol=1e-9, atol=1e-9)


def test_the_force_loop_damps_the_joints_along_the_direction_a_singularity_gives_up(rpr):
    q = np.array([0.2, 0.5, -math.pi / 2])  # J_P singular (l3 |cos q3| = 0)
    taus = {}
    for k in (0.0, 30.0):
        law = ForceControl(rpr, {"singular_damping": k})
        taus[k] = law.compute(0.0, State(q, QD), force_ref(5.0), wrench(1.0))
        assert law.damping > 0.0
    assert np.all(np.isfinite(taus[30.0])) and not np.allclose(taus[30.0], taus[0.0])


# --- the base layer --------------------------------------------------------------------------------

def test_load_law_refuses_what_is_no_scheme_by_name(rpr):
    with pytest.raises(ValueError, match=r"^'no scheme!' is not a controller scheme name$"):
        load_law("no scheme!")
    builtin = ["adaptive", "admittance", "compliance", "force_control", "joint_inverse_dynamics", "joint_pd_gravity",
               "op_inverse_dynamics", "op_pd_gravity", "parallel_force_position"]
    for name in ("task_space", "missing_module"):  # a module of the package without a LAW; none at all
        with pytest.raises(ValueError) as info:
            load_law(name)
        head, sep, known = str(info.value).partition(" (known: ")
        assert head == f"unknown controller scheme '{name}'" and sep and known.endswith(")")
        names = known[:-1].split(", ")  # the built-ins, and the laws installed packages register
        assert names == sorted(names) and set(builtin) <= set(names) and name not in names


def test_check_vector_gives_floats():
    v = check_vector("x_d", [1, 2, 3], 3)
    assert v.dtype == np.float64 and v.tolist() == [1.0, 2.0, 3.0]


class Fixed(ControlLaw):
    NAME = "fixed"
    tau = np.zeros(3)

    def compute(self, t, state, reference, wrench):
        return self.tau


@pytest.mark.parametrize("tau", [np.zeros(2), np.array([np.nan, 0.0, 0.0]), np.array([0.0, np.inf, 0.0])],
                         ids=["mis-sized", "nan", "inf"])
def test_a_torque_that_is_no_torque_is_refused_with_the_law_and_the_time(rpr, tau):
    law = Fixed(rpr)
    law.tau = tau
    c = Controller(law)
    with pytest.raises(FloatingPointError, match=r"^fixed computed a non-finite or mis-sized torque .* at t = "
                                                 r"1\.250000 s$"):
        c.step(1.25, State(Q, QD), References(), None)


def test_a_finite_torque_whose_squares_overflow_is_saturated_not_refused(rpr):
    law = Fixed(rpr)
    law.tau = np.array([1e200, 0.0, -1e200])
    c = Controller(law)
    tau = c.step(0.0, State(Q, QD), References(), None)
    np.testing.assert_array_equal(tau, [c.saturation.limit[0], 0.0, -c.saturation.limit[2]])
    assert c.last_tau is tau and c.steps == 1
    c.step(0.001, State(Q, QD), References(), None)
    c.step(0.002, State(Q, QD), References(), None)
    assert c.steps == 3


def test_saturation_flags_only_what_it_clamps_and_a_later_free_step_clears_the_flag():
    s = Saturation(np.array([10.0, 20.0, 5.0]))
    tau, mask = s(np.array([11.0, 20.0, -5.0]))     # one beyond, two exactly at the limit
    np.testing.assert_array_equal(tau, [10.0, 20.0, -5.0])
    assert mask.tolist() == [True, False, False] and s.events.tolist() == [1, 0, 0] and s.last is True
    tau, mask = s(np.array([1.0, 2.0, 3.0]))
    assert s.last is False and not mask.any()


def test_a_controller_takes_the_given_effort_limit_and_starts_from_zero_torque(rpr):
    c = Controller(Fixed(rpr), effort_limit=np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(c.saturation.limit, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(c.last_tau, np.zeros(3))
    default = Controller(Fixed(rpr))
    np.testing.assert_array_equal(default.saturation.limit, rpr.effort_limit)


def test_saturation_keeps_float_limits_integer_counts_and_a_boolean_mask():
    s = Saturation([10, 20, 5])  # integers, as a YAML may give them
    assert s.limit.dtype == np.float64 and s.events.dtype == np.int64
    _, mask = s(np.array([1.0, 2.0, 3.0]))
    assert mask.dtype == bool and not mask.any()
    s(np.array([11.0, 0.0, 0.0]))
    assert s.events.dtype == np.int64 and s.events.tolist() == [1, 0, 0]


def test_a_fresh_saturation_has_clamped_nothing_and_its_free_mask_is_read_only():
    s = Saturation(np.array([10.0, 20.0, 5.0]))
    assert s.last is False
    _, mask = s(np.array([1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="read-only"):
        mask[0] = True  # shared by every free step: a law cannot change it for the next


def test_coerce_param_refuses_with_messages_that_name_the_parameter():
    from rpr_controllers.base import ParameterError, ParamSpec, coerce_param

    with pytest.raises(ParameterError, match=r"^adapt: expected true or false, got 'yes'$"):
        coerce_param(ParamSpec("adapt", "bool", True, ""), "yes", 3)
    with pytest.raises(ParameterError, match=r"^variant: expected one of P, PI, got 'PD'$"):
        coerce_param(ParamSpec("variant", "choice", "P", "", choices=("P", "PI")), "PD", 3)
    with pytest.raises(ParameterError, match=r"^gamma: expected numbers, got \[1\.0, 2\.0\]$"):
        coerce_param(ParamSpec("gamma", "scalar", 1.0, ""), [1.0, 2.0], 3)  # a scalar is one number
    assert coerce_param(ParamSpec("gamma", "scalar", 1.0, ""), 2, 3) == 2.0


def test_coerce_param_gives_float_vectors_and_names_the_sizes_a_matrix_takes():
    from rpr_controllers.base import ParameterError, ParamSpec, coerce_param

    v = coerce_param(ParamSpec("KP", "vector", 1.0, ""), [1, 2, 3], 3)
    assert v.dtype == np.float64 and v.tolist() == [1.0, 2.0, 3.0]
    with pytest.raises(ParameterError, match=r"^KD: expected 1, 3 \(diagonal\) or 9 \(row-major\) values, got 4$"):
        coerce_param(ParamSpec("KD", "matrix", 1.0, "", size=3), [1.0, 2.0, 3.0, 4.0], 3)


def test_coerce_param_bounds_and_kinds():
    from rpr_controllers.base import ParameterError, ParamSpec, coerce_param

    with pytest.raises(ParameterError, match=r"^gamma: must be <= 1, got 5\.0$"):
        coerce_param(ParamSpec("gamma", "scalar", 1.0, "", max=1.0), 5.0, 3)
    with pytest.raises(ParameterError, match=r"^x: unknown parameter kind bogus$"):
        coerce_param(ParamSpec("x", "bogus", 1.0, ""), 1.0, 3)
    # a matrix's bounds hold for its diagonal: coupling terms may be negative
    m = coerce_param(ParamSpec("KD", "matrix", 1.0, "", min=0.0, size=3), [1, -0.5, 0, -0.5, 1, 0, 0, 0, 1], 3)
    assert m[0, 1] == -0.5


def test_a_law_names_an_unknown_parameter_and_the_known_ones_and_starts_unsaturated(rpr):
    law = Fixed(rpr)
    assert law.saturated.dtype == bool and not law.saturated.any()

    from rpr_controllers.base import ParameterError, ParamSpec

    class Gains(Fixed):
        NAME = "gains"
        PARAMS = (ParamSpec("KP", "scalar", 1.0, ""), ParamSpec("KD", "scalar", 1.0, ""))

    with pytest.raises(ParameterError, match=r"^gains: unknown parameter 'Kp' \(known: KP, KD\)$"):
        Gains(rpr, {"Kp": 2.0})
