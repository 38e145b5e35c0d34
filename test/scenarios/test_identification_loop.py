"""The identification loop closed (rpr_sim.tools.identify_loop, in-process): the excitation on rpr_payload
with the default sensor noise, rpr-identify with the nominal rpr as prior, then a held-out trajectory.

The bounds are the issue's:
- each base parameter within 3 of its own reported standard deviations of the truth (rpr_payload.yaml's
  base combinations, computed here), or within 0.5 % of it, whichever is wider;
- the payload mass (the identified m_2 + m_3 minus the prior's) within 2 %;
- the torque prediction error on a held-out run at most 1.5x the effort noise's σ, per joint;
- inverse-dynamics tracking of the held-out trajectory: the identified model's RMS within 1.2x of the
  true model's, and the nominal model's at least 5x the true model's, per joint."""

from __future__ import annotations

import numpy as np
import pytest

from rpr_sim.model import load_robot
from rpr_sim.model.ident import standard_parameters
from rpr_sim.tools import identification as ID
from rpr_sim.tools.identify_loop import run_loop


@pytest.fixture(scope="module")
def loop(tmp_path_factory):
    out = tmp_path_factory.mktemp("identification_loop")
    return out, run_loop(out)


def test_base_parameters_are_consistent_with_the_truth(loop):
    _, s = loop
    base = ID.base_parameters(load_robot("rpr"))
    truth = base.beta(standard_parameters(load_robot("rpr_payload")))
    for b, t in zip(s["base_parameters"], truth, strict=True):
        assert abs(b["value"] - t) <= max(3 * b["std"], 0.005 * abs(t)), (b, t)
        assert b["std"] > 0


def test_the_payload_mass(loop):
    _, s = loop
    assert s["payload_mass"] == 0.2
    (m,) = s["masses"]
    assert m["combination"] == "m_2 + m_3"
    assert abs(m["difference"] - s["payload_mass"]) <= 0.02 * s["payload_mass"]


def test_held_out_torques_are_predicted_to_the_noise(loop):
    _, s = loop
    for err, std in zip(s["validation_error_rms"], s["effort_std"], strict=True):
        assert err <= 1.5 * std, (err, std)


def test_tracking_with_the_identified_model(loop):
    _, s = loop
    t = {k: np.array(v) for k, v in s["tracking_rms"].items()}
    assert np.all(t["identified"] <= 1.2 * t["true"]), t
    assert np.all(t["nominal"] >= 5 * t["true"]), t


def test_the_identified_yaml_is_a_controller_model(loop):
    out, _ = loop
    model = load_robot(out / "identified.yaml")
    true = load_robot("rpr_payload")
    q, qd, qdd = np.array([0.2, 0.05, -0.3]), np.array([0.5, 0.1, -0.4]), np.array([1.0, 0.5, 2.0])
    np.testing.assert_allclose(model.inverse_dynamics(q, qd, qdd), true.inverse_dynamics(q, qd, qdd), rtol=0.01,
                               atol=0.01)
    shipped = load_robot("rpr_payload_identified")  # the shipped file is what the loop writes
    np.testing.assert_allclose(shipped.inverse_dynamics(q, qd, qdd), model.inverse_dynamics(q, qd, qdd),
                               rtol=1e-6, atol=1e-9)
