"""PD + gravity in the operational space (eq 4.1), pinned away from equilibrium.

The closed-loop tests of figure 4.2 regulate to a set point, where ẋ_d = 0 and both velocity feedbacks
agree. Here one compute() at a state with a position error, a joint velocity and a moving reference is
compared with the law written out from the model's J_P and g(q): "x_dot" damps −K_D J_P q̇ (eq 4.1),
"error_rate" damps K_D (ẋ_d − J_P q̇). The diagnostics report x̃ and the rate the law damped. The
linearised modes are checked against their definition (each direction row normalised to a max of 1).
"""

from __future__ import annotations

import numpy as np
import pytest

from rpr_controllers.base import References, State
from rpr_controllers.op_pd_gravity import OpPDGravity, linearised_modes
from rpr_sim.model import load_robot

Q = np.array([0.3, 0.07, -0.5])
QD = np.array([0.6, -0.2, 1.1])
X_D = np.array([0.42, 0.03, 0.58])
XD_D = np.array([0.15, -0.25, 0.3])
KP = np.diag([120.0, 90.0, 60.0])
KD = np.diag([12.0, 9.0, 7.0])


@pytest.fixture(scope="module")
def model():
    return load_robot("rpr")


def law_for(model, feedback: str, gravity: bool = True) -> OpPDGravity:
    return OpPDGravity(model, {"KP": KP.ravel().tolist(), "KD": KD.ravel().tolist(),
                               "velocity_feedback": feedback, "gravity_compensation": gravity})


def reference() -> References:
    return References(cartesian=(X_D, XD_D, np.array([1.0, 2.0, -1.0])))


@pytest.mark.parametrize("feedback", ["x_dot", "error_rate"])
def test_the_torque_is_eq_4_1_with_the_chosen_velocity_feedback(model, feedback):
    law = law_for(model, feedback)
    tau = law.compute(0.0, State(Q.copy(), QD.copy()), reference(), None)
    JP = model.position_jacobian(Q)
    e = X_D - model.ee_position(Q)
    damped = -JP @ QD if feedback == "x_dot" else XD_D - JP @ QD
    expected = model.gravity(Q) + JP.T @ (KP @ e + KD @ damped)
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-12)
    labels, values = law.diagnostics()
    np.testing.assert_allclose(values[labels.index("error_x"):labels.index("error_z") + 1], e, rtol=1e-12)
    np.testing.assert_allclose(values[labels.index("error_rate_x"):labels.index("error_rate_z") + 1], damped,
                               rtol=1e-12, atol=1e-15)


def test_the_two_feedbacks_differ_by_jp_transpose_kd_xd_d(model):
    """The control of the test above: the reference velocity is large enough to tell them apart."""
    state = State(Q.copy(), QD.copy())
    tau_x = law_for(model, "x_dot").compute(0.0, state, reference(), None)
    tau_e = law_for(model, "error_rate").compute(0.0, state, reference(), None)
    JP = model.position_jacobian(Q)
    np.testing.assert_allclose(tau_e - tau_x, JP.T @ KD @ XD_D, rtol=1e-12, atol=1e-12)
    assert np.linalg.norm(tau_e - tau_x) > 0.5


def test_without_gravity_compensation_the_torque_lacks_exactly_g(model):
    state = State(Q.copy(), QD.copy())
    with_g = law_for(model, "x_dot").compute(0.0, state, reference(), None)
    without = law_for(model, "x_dot", gravity=False).compute(0.0, state, reference(), None)
    np.testing.assert_allclose(with_g - without, model.gravity(Q), rtol=1e-12, atol=1e-12)


def test_before_any_step_the_diagnostics_are_zero_errors(model):
    law = law_for(model, "x_dot")
    labels, values = law.diagnostics()
    assert len(values) == len(labels) == 7
    np.testing.assert_array_equal(values[:6], np.zeros(6))


def test_linearised_modes_are_the_eigenvalues_of_eq_4_1_and_each_direction_row_peaks_at_one(model):
    q = model.ik(np.array([0.45, 0.05, 0.55]), np.zeros(3))
    poles, dirs = linearised_modes(model, q, 50.0, 10.0)
    B, J = model.mass_matrix(q), model.position_jacobian(q)
    A = np.block([[np.zeros((3, 3)), np.eye(3)],
                  [-np.linalg.solve(B, J.T @ (50.0 * J)), -np.linalg.solve(B, J.T @ (10.0 * J))]])
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(np.linalg.eigvals(A)), rtol=1e-9)
    assert np.all(np.diff(-poles.real) >= 0)                     # slowest (largest real part) first
    assert dirs.shape == (6, 3)
    np.testing.assert_allclose(dirs.max(axis=1), np.ones(6), rtol=1e-12)  # each mode's row, not the table
    assert dirs.min() >= 0.0
