"""The matrix rules of the operational-space laws (task_space.check_gain_matrix), at their boundaries.

A gain ("psd") is accepted when the smallest eigenvalue of its symmetric part ½(M + Mᵀ) is at least
−1e-12·s; an inertia ("spd") must be symmetric to 1e-12·s and have its smallest eigenvalue above 1e-12·s,
with the scale s = max(1, max |M_ij|). The refusal names the parameter and prints the eigenvalues of the
symmetric part rounded to 6 decimals.
"""

from __future__ import annotations

import numpy as np
import pytest

from rpr_controllers.base import ParameterError
from rpr_controllers.op_pd_gravity import OpPDGravity
from rpr_controllers.task_space import check_gain_matrix
from rpr_sim.model import load_robot


def accepted(M: np.ndarray, rule: str) -> bool:
    try:
        check_gain_matrix("G", np.asarray(M, dtype=float), rule)
    except ParameterError:
        return False
    return True


def test_a_zero_gain_is_positive_semidefinite():
    assert accepted(np.zeros((3, 3)), "psd")


@pytest.mark.parametrize(("smallest", "ok"), [(-1e-12, True), (-1.0000001e-12, False)])
def test_a_gain_may_dip_below_zero_by_exactly_the_tolerance_at_unit_scale(smallest, ok):
    assert accepted(np.diag([1.0, smallest]), "psd") is ok


@pytest.mark.parametrize(("smallest", "ok"), [(1e-12, False), (1.5e-12, True)])
def test_an_inertia_needs_its_smallest_eigenvalue_above_the_tolerance_at_unit_scale(smallest, ok):
    # s = 1 for entries below 1 as well: the tolerance never shrinks below 1e-12 (nor grows to 2e-12)
    assert accepted(np.diag([1.0, smallest]), "spd") is ok


def test_the_tolerances_grow_with_the_largest_entry():
    # s = 1000: the psd floor is -1e-9, the spd floor 1e-9, the symmetry tolerance 1e-9
    assert accepted(np.diag([1000.0, -5e-10]), "psd")
    assert not accepted(np.diag([1000.0, -2e-9]), "psd")
    assert not accepted(np.diag([1000.0, 5e-10]), "spd")
    assert accepted(np.diag([1000.0, 2e-9]), "spd")
    assert accepted(np.array([[1000.0, 5e-10], [0.0, 1000.0]]), "spd")


def test_an_inertia_must_be_symmetric_to_1e_12_at_unit_scale():
    assert not accepted(np.array([[1.0, 1e-10], [0.0, 1.0]]), "spd")
    assert accepted(np.array([[1.0, 5e-13], [0.0, 1.0]]), "spd")


def test_a_gain_is_judged_by_its_symmetric_part():
    # [[1, 4], [0, 1]] has eigenvalues 1, 1 but its symmetric part [[1, 2], [2, 1]] has -1 and 3
    assert not accepted(np.array([[1.0, 4.0], [0.0, 1.0]]), "psd")
    assert accepted(np.array([[1.0, 1.0], [-1.0, 1.0]]), "psd")  # skew part only: ½(M + Mᵀ) = I


def test_the_gain_refusal_names_the_parameter_and_prints_the_symmetric_parts_eigenvalues():
    M = np.array([[-0.12345678, 0.4], [-0.4, 2.0]])   # symmetric part diag(-0.12345678, 2)
    with pytest.raises(ParameterError) as info:
        check_gain_matrix("KP", M, "psd")
    assert str(info.value) == ("KP: a gain must be positive semidefinite (eigenvalues of its symmetric part "
                               "[-0.123457, 2.0])")


def test_the_inertia_refusal_prints_the_eigenvalues_to_6_decimals():
    with pytest.raises(ParameterError) as info:
        check_gain_matrix("Md", np.diag([-0.12345678, 3.0]), "spd")
    assert str(info.value) == "Md: must be positive definite (eigenvalues [-0.123457, 3.0])"


def test_a_law_refuses_a_bad_matrix_at_construction_naming_it():
    # every entry >= 0 (the ParamSpec's min), yet the eigenvalues are -2, 1, 4
    with pytest.raises(ParameterError, match=r"^KD: a gain must be positive semidefinite"):
        OpPDGravity(load_robot("rpr"), {"KD": [1.0, 3.0, 0.0, 3.0, 1.0, 0.0, 0.0, 0.0, 1.0]})
