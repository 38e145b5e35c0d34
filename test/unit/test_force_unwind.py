"""force_control.unwind, the free-space rule of integral_gate = contact: each component of the force
integral moves only toward zero, by the step, and stops at zero instead of crossing it."""

from __future__ import annotations

import numpy as np

from rpr_controllers.force_control import unwind


def test_a_component_moves_toward_zero_and_stops_there():
    s = np.array([1.0, -1.0, 0.5, 0.0, 2.0, 1.0])
    step = np.array([-0.3, 0.3, -0.5, 0.2, 0.1, -3.0])
    # toward zero by the step; exactly to zero; a zero stays; away from zero: held; past zero: stops at it
    np.testing.assert_array_equal(unwind(s, step), [0.7, -0.7, 0.0, 0.0, 2.0, 0.0])
    np.testing.assert_array_equal(s, [1.0, -1.0, 0.5, 0.0, 2.0, 1.0])  # the input is not changed


def test_unwind_is_defined_at_zero_without_a_floating_point_exception():
    with np.errstate(all="raise"):
        np.testing.assert_array_equal(unwind(np.zeros(3), np.array([-1.0, 0.0, 1.0])), np.zeros(3))
