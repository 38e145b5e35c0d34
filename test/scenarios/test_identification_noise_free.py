"""Identification end to end: the shipped excitation (config/scenarios/identification_excitation.yaml)
run in-process on the noise-free rpr arm, rpr-identify on its bag, and the model it writes.

- every base parameter is recovered to 1e-6 relative error, or 1e-9 absolute where the truth is zero
  (the truth: the base combinations of rpr.yaml's own parameters, computed here from the YAML);
- the robot YAML written loads, and its inverse dynamics is rpr.yaml's;
- rpr-identify validate predicts the torques of another run (the report's joint_inverse_dynamics) to
  1e-6 of their RMS."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rpr_sim.model import load_robot
from rpr_sim.model.ident import standard_parameters
from rpr_sim.tools import identification as ID
from rpr_sim.tools import identify


@pytest.fixture(scope="module")
def identified(scenario_run, tmp_path_factory):
    run = scenario_run("identification_excitation")
    out = tmp_path_factory.mktemp("identified") / "identified.yaml"
    with pytest.raises(SystemExit) as exc:
        identify.main([str(run.bag), "--robot", "rpr", "--out", str(out)])
    assert exc.value.code == 0
    return out, json.loads(out.with_suffix(".json").read_text())


def test_noise_free_base_parameters_are_recovered(identified):
    _, result = identified
    rpr = load_robot("rpr")
    base = ID.base_parameters(rpr)
    truth = base.beta(standard_parameters(rpr))
    got = np.array([b["value"] for b in result["base_parameters"]])
    assert [b["combination"] for b in result["base_parameters"]] == base.labels()
    assert result["filter"].startswith("none")  # a noise-free record is not filtered
    for name, t, g in zip(base.labels(), truth, got, strict=True):
        if abs(t) < 1e-12:
            assert abs(g) <= 1e-9, (name, t, g)
        else:
            assert abs(g - t) <= 1e-6 * abs(t), (name, t, g)
    assert result["condition_number"] < 10  # the designed excitation's (4.3 over one period)


def test_the_written_robot_is_the_arm(identified):
    path, result = identified
    model = load_robot(path)
    rpr = load_robot("rpr")
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = rng.uniform(rpr.lower, rpr.upper)
        qd, qdd = rng.uniform(-2, 2, 3), rng.uniform(-5, 5, 3)
        tau = rpr.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(model.inverse_dynamics(q, qd, qdd), tau, rtol=0, atol=1e-7 * (1 + abs(tau).max()))
    for link in result["consistent"]["links"]:
        assert link["mass"] > 0 and ID.triangle_ok(np.array(link["inertia"]))
    assert path.with_suffix(".png").stat().st_size > 10_000


def test_validate_predicts_another_run(identified, scenario_run, tmp_path, capsys):
    path, _ = identified
    other = scenario_run("joint_inverse_dynamics")
    out = tmp_path / "validate.json"
    with pytest.raises(SystemExit) as exc:
        identify.main(["validate", str(path), str(other.bag), "--json", str(out)])
    assert exc.value.code == 0
    assert "torque error RMS" in capsys.readouterr().out
    v = json.loads(out.read_text())
    for err, rms in zip(v["error_rms"], v["effort_rms"], strict=True):
        assert err <= 1e-6 * rms
