"""The test kit's contract check through the controller node (rpr_arm.testing.check_contract with
node=True): the node is built in this process on a domain of its own, its parameters are described and
set through rclpy. A built-in law passes; a law that takes any value at run time is caught by the
node's parameter service, not only by the law."""

from __future__ import annotations

import sys

import pytest

from rpr_arm.testing import check_contract

UNVALIDATED = '''
from rpr_controllers.base import ControlLaw, ParamSpec


class Unvalidated(ControlLaw):
    """Takes any KP at run time, unchecked."""
    NAME = "unvalidated"
    PARAMS = (ParamSpec("KP", "vector", 10.0, "K_P on q_d - q", min=0.0),
              ParamSpec("fixed", "scalar", 1.0, "fixed at start", runtime=False))

    def compute(self, t, state, reference, wrench):
        return self.p["KP"] * (reference.joint[0] - state.q)

    def check_param(self, name, value):
        return value
'''


@pytest.fixture
def unvalidated(tmp_path, monkeypatch):
    (tmp_path / "rpr_kit_laws.py").write_text(UNVALIDATED)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "rpr_kit_laws:Unvalidated"
    sys.modules.pop("rpr_kit_laws", None)


@pytest.mark.ros
def test_a_built_in_law_passes_through_the_node(tmp_path):
    contract = check_contract("joint_pd_gravity", samples=10, directory=tmp_path)
    assert contract.ok, contract.report()
    assert "node parameters" in contract.checked
    assert (tmp_path / "joint_pd_gravity.yaml").is_file()  # the params file the node was started with


@pytest.mark.ros
def test_the_node_check_catches_a_law_that_takes_any_value(tmp_path, unvalidated):
    contract = check_contract(unvalidated, samples=10, directory=tmp_path)
    problems = contract.problems
    assert "node parameter 'KP': below min ([-1.0]) is taken" in problems, contract.report()
    assert "parameter 'KP': below min ([-1.0]) is taken" in problems  # through the law as well
    assert "parameter 'fixed' is fixed at start, but a change is taken" in problems  # the law's check_param
    assert not any(p.startswith("node parameter 'fixed'") for p in problems)  # rclpy refuses it: read-only
