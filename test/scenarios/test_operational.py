"""Scenario tier, section 4 (issue 5): operational-space PD + gravity (figure 4.2), operational-space
inverse dynamics (figures 4.4, 4.5) and the singularity/workspace handling.

Each scenario runs in-process once per session (fixture ``scenario_run``); the assertions read its
metrics.json: the generic ``cartesian_error`` and the ``experiment`` block written by
rpr_sim.tools.experiments.task. The runs are deterministic (lockstep, fixed step), so the tolerances are not
there for noise: they state how close to the analytic prediction the discrete-time loop must be, and
each is a few times smaller than the effect the test is about.

- 4.2: zero steady-state error: |x̃| < 10 µm at 6 s (measured 3.1 µm, from 0.21 m); settling to 1 mm
  x 1.25 s, y 1.94 s, z 2.70 s, within ±0.05 s (a 10 % gain change moves them by more than that).
- 4.5: the error follows the closed-form double integrator within 0.1 mm up to 1.5 s (measured
  0.083 mm for a 40 mm initial error). The deviation is the zero-order hold of the torque over the 1 ms
  period (about max|ė|·T/2 ≈ 0.1 mm), not a model error: it doubles when the period doubles (tested).
- 4.4, the lag: after 2 s the residual is < 0.1 mm (measured 0.074 mm) and the least-squares time lag
  of the actual curve behind the reference is < T/2 = 0.5 ms (measured −0.17 ms), where a lag of one
  period would already give 0.24 mm at the reference's 0.24 m/s.
"""

from __future__ import annotations

import math

import pytest
import yaml

from rpr_sim.model.config import ConfigError, config_dir
from rpr_sim.tools.scenario import load_scenario

OP_TOPICS = ("/ee_pose", "/cartesian_reference", "/joint_states", "/effort_command")
OP_SCENARIOS = ("op_pd_gravity", "op_inverse_dynamics", "op_singularity")


@pytest.mark.parametrize("name", OP_SCENARIOS)
def test_bag_records_the_operational_topics(scenario_run, name):
    """One message per control step on every topic issue 5 requires."""
    m = scenario_run(name).metrics
    steps = m["steps"]
    for topic in OP_TOPICS:
        assert m["messages"].get(topic) == steps + 1, f"{name}: {topic} has {m['messages'].get(topic)} messages"


@pytest.mark.parametrize("name", OP_SCENARIOS)
def test_scenario_metadata(name):
    sc = load_scenario(name)
    assert sc.description and "\n" not in sc.description
    assert sc.metrics["experiment"]
    assert sc.duration <= 6.0


# --- 4.1, figure 4.2 ---------------------------------------------------------------------------------

def test_op_pd_gravity_reaches_zero_steady_state_error(scenario_run):
    m = scenario_run("op_pd_gravity").metrics
    ex = m["experiment"]
    assert ex["initial_error_norm"] == pytest.approx(math.sqrt(0.1**2 + 0.1**2 + 0.15**2), abs=1e-9)
    assert ex["final_error_norm"] < 1e-5
    for axis in "xyz":
        assert abs(m["cartesian_error"][axis]["final"]) < 1e-5
        assert m["cartesian_error"][axis]["steady_state_mean_abs"] < 1e-5
    assert ex["saturated_steps"] == 0


def test_op_pd_gravity_settling_times_and_why_some_axes_are_slow(scenario_run):
    """Settling to 1 mm: x 1.25 s, y 1.94 s, z 2.70 s. The explanation: linearised at the goal, with
    K_P = k I and K_D = d I, the closed loop decouples along the eigenvectors of the operational-space
    inertia Λ = (J_P B⁻¹ J_Pᵀ)⁻¹, one mass-spring-damper Λ_i s² + d s + k per direction. Λ_i is 2.84 kg
    (mostly z: both heavy links move), 1.24 kg (x) and 0.20 kg (mostly y: only the 0.6 kg last link
    turns): the heavy directions are under-damped and decay like e^{-d t / (2 Λ_i)}, so z (-1.76 ± 3.81j,
    0.57 s time constant) is the slowest, then x (-4.0 ± 4.9j); y is over-damped and fast (-5.6, -43)
    but its direction is not a pure axis: the z mode has a 0.30 y component, which drags y's settling
    to 1.94 s. The report's X, Y being slow is the same mechanism at its (unknown) configuration."""
    ex = scenario_run("op_pd_gravity").metrics["experiment"]
    st = ex["settling_time"]
    assert st["x"] == pytest.approx(1.25, abs=0.05)
    assert st["y"] == pytest.approx(1.94, abs=0.05)
    assert st["z"] == pytest.approx(2.70, abs=0.05)
    assert ex["slowest_axis"] == "z"
    slow = ex["modes"][0]
    assert slow["axis"] == "z"
    assert slow["real"] == pytest.approx(-1.76, abs=0.01) and slow["imag"] == pytest.approx(3.81, abs=0.01)
    assert ex["modes"][1]["axis"] == "x" and ex["modes"][1]["real"] < 2 * slow["real"]
    lam = sorted(ex["operational_space_inertia_eigenvalues"])
    assert lam[2] > 10 * lam[0]
    kd, kp = 10.0, 50.0
    assert slow["real"] == pytest.approx(-kd / (2 * lam[2]), rel=1e-6)            # the heaviest direction
    assert ex["modes"][1]["real"] == pytest.approx(-kd / (2 * lam[1]), rel=1e-6)
    y_poles = [mode["real"] for mode in ex["modes"][2:]]
    assert all(mode["axis"] == "y" and mode["imag"] == 0.0 for mode in ex["modes"][2:])
    assert sum(y_poles) == pytest.approx(-kd / lam[0], rel=1e-6)                 # over-damped, light
    assert y_poles[0] * y_poles[1] == pytest.approx(kp / lam[0], rel=1e-6)
    assert slow["direction"][1] > 0.25                                            # the z mode moves y too


# --- 4.2, figures 4.4 and 4.5 ------------------------------------------------------------------------

def test_op_inverse_dynamics_error_is_the_double_integrators(scenario_run):
    ex = scenario_run("op_inverse_dynamics").metrics["experiment"]
    assert [ex["initial_error"][a] for a in "xyz"] == pytest.approx([0.03, -0.02, 0.04], abs=1e-9)
    assert ex["ode_max_deviation"] < 1e-4                    # 0.1 mm against a 40 mm initial error
    assert ex["max_error_in_ode_window"] == pytest.approx(0.04, abs=1e-9)
    assert ex["saturated_steps"] == 0


def test_op_inverse_dynamics_has_no_lag_after_the_transient(scenario_run):
    """The report's lag came from Simulink's numeric derivative; the references here are analytic."""
    m = scenario_run("op_inverse_dynamics").metrics
    ex = m["experiment"]
    period = ex["period"]
    assert ex["residual_max_after_transient"] < 1e-4
    assert abs(ex["lag_s"]) < period / 2
    # a lag of a single period would leave more than twice the residual measured
    assert ex["residual_max_after_transient"] < 0.5 * ex["reference_speed_max_after_transient"] * period
    for axis in "xyz":
        assert m["cartesian_error"][axis]["steady_state_mean_abs"] < 1e-4


def test_op_inverse_dynamics_deviation_is_the_zero_order_hold(run_variant, scenario_run):
    """With a 2 ms period the deviation from the closed form doubles: it is the held torque (T/2)."""
    base = scenario_run("op_inverse_dynamics").metrics["experiment"]

    def coarse(d):
        d["physics"]["dt"] = 0.002

    ex = run_variant("op_inverse_dynamics", coarse)["experiment"]
    assert ex["ode_max_deviation"] / base["ode_max_deviation"] == pytest.approx(2.0, rel=0.15)
    assert ex["residual_max_after_transient"] / base["residual_max_after_transient"] == pytest.approx(2.0, rel=0.15)


# --- singularities and the workspace -----------------------------------------------------------------

def test_op_singularity_torques_bounded_state_finite_manipulability_published(scenario_run):
    m = scenario_run("op_singularity").metrics
    ex = m["experiment"]
    assert ex["finite_state"] is True
    assert "manipulability" in m["controller_final"]
    assert ex["manipulability_min"] < 0.15 * ex["manipulability_start"]       # it really got close
    assert ex["sigma_min_min"] < 0.02                                         # σ_3 = l3 |cos q3|
    assert ex["damping_max"] > 0.03 and ex["damped_steps"] > 500              # DLS was active
    assert ex["saturated_steps"] == 0
    assert all(f < 0.5 for f in ex["effort_fraction_of_limit"])
    assert all(v < lim for v, lim in zip(ex["max_abs_qd"], ex["velocity_limit"], strict=True))
    assert ex["within_joint_limits"] is True


def test_op_singularity_stops_at_the_workspace_edge(scenario_run):
    """The goal y = l3 is the nearest reachable point of that direction: the arm creeps up to it (the
    damped direction converges slowly) and never beyond."""
    ex = scenario_run("op_singularity").metrics["experiment"]
    assert ex["final_reference"]["y"] == pytest.approx(ex["l3"], abs=1e-12)
    assert ex["max_abs_y"] <= ex["l3"]
    assert ex["final_distance_to_reference"] < 1.5e-3
    assert abs(ex["final_position"]["x"] - 0.45) < 1e-4 and abs(ex["final_position"]["z"] - 0.55) < 1e-4


def test_op_singularity_without_damping_saturates(run_variant):
    """The same run with the plain inverse (damping_max = 0): torques hit the limits and q̇3 exceeds its
    limit. This is what the damped least squares prevents (and shows the test above can fail)."""

    def plain(d):
        d["controller"]["params"]["damping_max"] = 0.0
        d["duration"] = 1.5                    # the singular point is reached at t = 1.2 s

    ex = run_variant("op_singularity", plain)["experiment"]
    assert ex["saturated_steps"] > 0
    assert max(ex["effort_fraction_of_limit"]) == pytest.approx(1.0)
    assert ex["max_abs_qd"][2] > ex["velocity_limit"][2]


def test_a_reference_leaving_the_workspace_is_refused_at_load(tmp_path):
    data = yaml.safe_load((config_dir() / "scenarios" / "op_singularity.yaml").read_text())
    data["reference"]["cartesian"]["goal"] = [0.45, 0.20, 0.55]                # |y| > l3
    path = tmp_path / "unreachable.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="outside the workspace") as info:
        load_scenario(str(path))
    assert info.value.key == "reference.cartesian"
    assert "reference.cartesian" in str(info.value)
