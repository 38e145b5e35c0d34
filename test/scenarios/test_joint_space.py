"""Scenario tier, section 3 (joint space): the report's experiments, run through rpr_sim.tools.runner and asserted
on metrics.json ("joint_error" from rpr_sim.tools.report, "experiment" from rpr_sim.tools.experiments.joint).

Tolerances, and why (measured values at 1 kHz in the comments of each test):
- set-point regulation (figure 3.2): "zero steady-state error" is |q̃| < 1e-4 (rad or m) over the last
  1 s of a 5 s run; settling times use a 2% band of each joint's step.
- the no-gravity equilibrium K_P q̃ = g(q): the measured steady state matches the solved prediction to
  1e-6 (the residual transient at 5 s is ~1e-11), while the error itself is > 0.02.
- eq 3.3 (figure 3.4): the measured error differs from the closed form by the sampled-data effect (τ is
  held over the 1 ms period, about half a period of delay), measured [2.1e-4, 6.2e-5, 5.3e-4]; asserted
  < 1e-3 per joint, and < 1% of the error itself. The unit tests show it is first order in the period.
- mismatch (figure 3.5): "non-zero" is 5x above the perfect model's late error in joint_inverse_dynamics,
  "bounded" is a max |q̃| over 5-10 s no more than 1.5x that over 0-5 s.
- adaptive: the late error RMS is at most 1% (pendulum sine, set point), 3% (square wave) or 10% (3-DOF)
  of the early one; "settled" is a change of θ̂ over the late window below 2% (pendulum sine), 5% (square
  wave, still converging to θ) or 10% (3-DOF) of its total movement.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from rpr_controllers.mismatch import scaled_parameters
from rpr_sim.model import load_robot
from rpr_sim.model.config import config_dir, load_yaml

SCENARIOS = [
    "joint_pd_gravity", "joint_pd_integral", "joint_pd_no_gravity", "joint_inverse_dynamics",
    "joint_inverse_dynamics_mismatch", "adaptive_pendulum_sine", "adaptive_pendulum_square",
    "adaptive_pendulum_setpoint", "adaptive_rpr", "adaptive_rpr_fixed",
]
FIGURES = {"joint_pd_gravity": "3.2 (left)", "joint_pd_integral": "3.2 (right)", "joint_inverse_dynamics": "3.4",
           "joint_inverse_dynamics_mismatch": "3.5", "adaptive_pendulum_sine": "3.7",
           "adaptive_pendulum_square": "3.8"}
RECORDED = ["/joint_states", "/joint_reference", "/effort_command", "/controller/state"]
JOINTS = ["joint1", "joint2", "joint3"]


def experiment(scenario_run, name: str) -> dict:
    return scenario_run(name).metrics["experiment"]


def column(ex: dict, key: str, joints: list[str] = JOINTS) -> np.ndarray:
    """Per-joint values of ex["joints"][j][key]."""
    return np.array([ex["joints"][j][key] for j in joints])


def joint_error(m: dict, key: str, joints: list[str] = JOINTS) -> np.ndarray:
    return np.array([m["joint_error"][j][key] for j in joints])


# --- every scenario ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name", SCENARIOS)
def test_scenario_file_and_bag_topics(scenario_run, name: str) -> None:
    raw = load_yaml(config_dir() / "scenarios" / f"{name}.yaml")
    assert raw["description"] and "\n" not in raw["description"]
    assert raw.get("figure", "") == FIGURES.get(name, "")
    run = scenario_run(name)
    m = run.metrics
    steps = run.info["steps"]
    assert m["steps"] == steps and steps == round(raw["duration"] / raw["physics"]["dt"])
    for topic in RECORDED:  # one message per plant step on each
        assert m["messages"].get(topic) == steps + 1, (topic, m["messages"])
    assert m["experiment"]["saturated"] is False  # none of these experiments relies on the effort limits
    if raw["controller"]["scheme"] == "adaptive":
        assert raw["controller"]["robot"] == raw["robot"]  # the true θ of the diagnostics is the plant's
        assert m["experiment"]["controller_robot_is_plant"] is True


# --- figure 3.2: PD + gravity compensation (eq 3.1) ----------------------------------------------

@pytest.mark.parametrize("name", ["joint_pd_gravity", "joint_pd_integral"])
def test_pd_reaches_zero_steady_state_error(scenario_run, name: str) -> None:
    """Both the compensated PD and the uncompensated PID regulate to the set point: |q̃| < 1e-4 over
    4-5 s (measured 1.5e-11 with compensation, 9.1e-6 with the integral), settled (2% band) by 2.5 s."""
    m = scenario_run(name).metrics
    ex = m["experiment"]
    assert ex["gravity_compensation"] is (name == "joint_pd_gravity")
    assert ex["integral"] is (name == "joint_pd_integral")
    assert ex["integral_clamped"] is False  # the anti-windup clamp never decides the steady state
    assert m["steady_state_window"] == 1.0 and m["sim_time"] == pytest.approx(5.0)
    assert ex["steady_state_max_abs_error"] < 1e-4
    assert np.all(column(ex, "steady_state_max_abs_velocity") < 1e-3)  # at rest, not passing through
    assert np.all(np.abs(joint_error(m, "final")) < 1e-4)
    assert ex["settling_time_max"] < 2.5
    np.testing.assert_allclose(column(ex, "predicted_steady_state_error"), 0.0)
    np.testing.assert_allclose(column(ex, "target"), [0.4, 0.1, 0.3])
    np.testing.assert_allclose(column(ex, "start"), 0.0)
    # at rest the torques balance: K_P q̃ + K_I ∫q̃ = g(q) − ĝ(q) to 1e-2 N m, N (measured < 3e-4)
    assert np.all(np.abs(column(ex, "equilibrium_residual")) < 1e-2)
    if ex["integral"]:  # the integral has taken over the gravity compensation: K_I ∫q̃ → g(q_d)
        rpr = load_robot("rpr")
        np.testing.assert_allclose(column(ex, "integral_torque"), rpr.gravity(column(ex, "target")), atol=1e-2)


def test_gravity_compensation_settles_faster_with_less_overshoot(scenario_run) -> None:
    """The report's comparison (same K_P, K_D): per joint, compensation settles sooner and overshoots less.
    Measured: settling (0.002 band) [0.73, 0.68, 0.64] s vs [2.17, 1.48, 1.69] s with the integral;
    overshoot [0, 3.4%, 0] vs [16%, 23%, 17%]."""
    grav, integ = scenario_run("joint_pd_gravity").metrics, scenario_run("joint_pd_integral").metrics
    for key in ("settling_time", "overshoot"):
        g, i = joint_error(grav, key), joint_error(integ, key)
        assert not np.isnan(g).any() and not np.isnan(i).any()
        assert np.all(g < i), (key, g, i)
    assert np.all(joint_error(grav, "settling_time") < 0.6 * joint_error(integ, "settling_time"))
    assert joint_error(grav, "overshoot").max() < 0.5 * joint_error(integ, "overshoot").min()
    # the same in the experiment's 2%-of-step band
    ge, ie = grav["experiment"], integ["experiment"]
    assert np.all(column(ge, "settling_time") < column(ie, "settling_time"))
    assert ge["overshoot_max"] < ie["overshoot_max"]
    # the same gains on both sides of the comparison
    g_raw = load_yaml(config_dir() / "scenarios" / "joint_pd_gravity.yaml")["controller"]["params"]
    i_raw = load_yaml(config_dir() / "scenarios" / "joint_pd_integral.yaml")["controller"]["params"]
    assert g_raw["KP"] == i_raw["KP"] and g_raw["KD"] == i_raw["KD"]


def test_pd_without_gravity_stops_where_kp_error_equals_gravity(scenario_run) -> None:
    """The Lyapunov argument's equilibrium without g(q) and without integral: K_P q̃ = g(q), q = q_d − q̃.
    Measured q̃ = [0.118 rad, 0.049 m, −0.029 rad], equal to the prediction to 2e-11."""
    ex = experiment(scenario_run, "joint_pd_no_gravity")
    assert ex["gravity_compensation"] is False and ex["integral"] is False
    e_ss = column(ex, "steady_state_error")
    assert np.all(np.abs(e_ss) > 0.02), e_ss                       # a real steady-state error on every joint
    np.testing.assert_allclose(e_ss, column(ex, "predicted_steady_state_error"), rtol=0, atol=1e-6)
    np.testing.assert_allclose(e_ss, column(ex, "predicted_at_final_q"), rtol=0, atol=1e-6)
    assert np.all(np.abs(column(ex, "equilibrium_residual")) < 1e-4)  # N m, N
    assert np.all(column(ex, "steady_state_max_abs_velocity") < 1e-3)
    assert ex["fixed_point_step"] < 1e-12
    # the prismatic sags g2/K_P2 ~ 0.05 m and stays off its end stop (stroke [-0.25, 0.25] m)
    assert -0.25 < ex["joints"]["joint2"]["target"] - e_ss[1] < 0.25
    # the independent check: the plant's g at the final q, through the model
    rpr = load_robot("rpr")
    q_final = column(ex, "target") - e_ss
    np.testing.assert_allclose(np.array([100.0, 500.0, 5.0]) * e_ss, rpr.gravity(q_final), rtol=0, atol=1e-4)


# --- figure 3.4: inverse dynamics, perfect model (eq 3.2, 3.3) -------------------------------------

def test_inverse_dynamics_error_follows_the_linear_error_system(scenario_run) -> None:
    """q̃ against the closed form of q̃̈ + K_D q̃̇ + K_P q̃ = 0 from q̃(0) = [0.1, 0.03, −0.1], q̃̇(0) = 0.
    Max deviation < 1e-3 per joint (measured [2.1e-4, 6.2e-5, 5.3e-4]: the zero-order hold)."""
    m = scenario_run("joint_inverse_dynamics").metrics
    ex = m["experiment"]
    assert ex["perfect_model"] is True
    np.testing.assert_allclose(column(ex, "initial_error"), [0.1, 0.03, -0.1], atol=1e-12)
    np.testing.assert_allclose(column(ex, "initial_error_rate"), 0.0, atol=1e-12)
    assert [ex["joints"][j]["damping"] for j in JOINTS] == ["critical"] * 3
    assert np.all(column(ex, "max_deviation") < 1e-3), ex["max_deviation"]
    assert np.all(column(ex, "relative_max_deviation") < 0.01)
    # the error goes to zero (down to the sampled-data floor, < 1% of the initial error after 2 s)
    assert np.all(column(ex, "late_max_abs") < 0.01 * np.abs(column(ex, "initial_error")))
    assert np.all(column(ex, "late_max_abs") < 1e-3)
    np.testing.assert_allclose(joint_error(m, "max_abs"), [0.1, 0.03, 0.1], rtol=1e-9)


@pytest.mark.ros
def test_inverse_dynamics_on_the_node_graph_equals_the_in_process_run(scenario_run) -> None:
    """The same scenario on the node graph (one process per node, lockstep) records the same joint states
    to 1e-12 on every joint and step, and so the same metrics."""
    graph, local = scenario_run("joint_inverse_dynamics", graph=True), scenario_run("joint_inverse_dynamics")
    a, b = graph.data(), local.data()
    assert a.t.shape == b.t.shape == (local.info["steps"] + 1,)
    np.testing.assert_array_equal(a.t, b.t)
    for attr in ("q", "qd", "effort", "command", "joint_ref"):
        np.testing.assert_allclose(getattr(a, attr), getattr(b, attr), rtol=0, atol=1e-12, err_msg=attr)
    for topic in RECORDED:
        assert graph.metrics["messages"][topic] == local.metrics["messages"][topic] == local.info["steps"] + 1
    assert graph.info["mode"] == "lockstep" and local.info["mode"] == "in-process"

    def close(x, y, path=""):
        if isinstance(x, dict):
            assert set(x) == set(y), path
            for k in x:
                close(x[k], y[k], f"{path}.{k}")
        elif isinstance(x, list):
            assert len(x) == len(y), path
            for k, (u, v) in enumerate(zip(x, y, strict=True)):
                close(u, v, f"{path}[{k}]")
        elif isinstance(x, float):
            assert (math.isnan(x) and math.isnan(y)) or abs(x - y) <= 1e-12 + 1e-9 * abs(y), (path, x, y)
        else:
            assert x == y, path

    close(graph.metrics["joint_error"], local.metrics["joint_error"], "joint_error")
    close(graph.metrics["experiment"], local.metrics["experiment"], "experiment")


# --- figure 3.5: inverse dynamics with a wrong Coriolis matrix -------------------------------------

def test_coriolis_mismatch_leaves_a_persistent_bounded_error(scenario_run) -> None:
    """C_scale [1.1, 1.2, −1.2]: late (5-10 s) RMS measured [6.0e-4, 5.5e-4, 1.74e-2]; the perfect model's
    error after its transient is [1.3e-4, 5.0e-5, 5.3e-4] at most."""
    ex = experiment(scenario_run, "joint_inverse_dynamics_mismatch")
    assert ex["mismatch"]["C_scale"] == [1.1, 1.2, -1.2]
    assert all(v == [1.0, 1.0, 1.0] for k, v in ex["mismatch"].items() if k != "C_scale")
    first, last = ex["windows"]
    assert first["window"] == [0.0, 5.0] and last["window"] == [5.0, 10.0]
    floor = column(experiment(scenario_run, "joint_inverse_dynamics"), "late_max_abs")
    # persistent: over the whole second half, well above what the perfect model leaves
    assert np.all(np.array(last["max_abs"]) > 5.0 * floor), (last["max_abs"], floor)
    assert np.all(np.array(last["rms"]) > 2e-4)
    # the row of C scaled by −1.2 (joint 3) carries the error
    assert last["rms"][2] > 10.0 * max(last["rms"][:2])
    # bounded: no growth from the first window to the second, and small
    assert np.all(np.array(ex["growth"]) < 1.5), ex["growth"]
    assert max(ex["max_abs"]) < 0.05


# --- figures 3.7, 3.8: adaptive control of the report's 1-DOF arm (eq 3.4) -------------------------

THETA_PENDULUM = [3.0, 2.0, -3.924]
THETA0_PENDULUM = [1.0, 1.0, -9.81]


@pytest.mark.parametrize(("name", "ratio"), [("adaptive_pendulum_sine", 0.01), ("adaptive_pendulum_square", 0.03),
                                             ("adaptive_pendulum_setpoint", 0.01)])
def test_adaptive_pendulum_tracking_error_goes_to_zero(scenario_run, name: str, ratio: float) -> None:
    """Late RMS < ratio x early RMS (measured: sine 2.5e-2 (0-5 s) -> 5.5e-5 (15-20 s), 0.2%; square
    8.6e-3 (0-2 s) -> 1.2e-4 (18-20 s), 1.4%: each switch of q̈_d still kicks the error through Ĩ; set
    point 0.2 -> 2e-6); the estimates start at the report's [1, 1, −9.81] (true [3, 2, −3.924])."""
    ex = experiment(scenario_run, name)
    assert ex["parameter_names"] == ["I", "F", "G"]
    np.testing.assert_allclose(ex["theta_true"], THETA_PENDULUM)
    np.testing.assert_allclose(ex["theta_initial"], THETA0_PENDULUM)
    assert ex["rms_late"][0] < ratio * ex["rms_early"][0]
    assert ex["rms_late"][0] < 2e-4
    assert ex["rms_rate_late"][0] < 2e-3
    # the controller's own ‖θ̂ − θ‖ (its state topic) is the one computed from the plant's parameters
    assert ex["theta_error_reported_end"] == pytest.approx(ex["theta_error_end"], rel=1e-9)
    # along the trajectory Y θ̃ → 0: what is left of the initial estimate's torque error
    assert ex["y_theta_error_late_rms"][0] < 0.02 * ex["y_theta_error_initial_late_rms"][0]


def test_adaptive_pendulum_sine_estimates_settle_off_the_true_parameters(scenario_run) -> None:
    """Figure 3.7: one sinusoid is not persistently exciting for [I, F, G]. Measured θ̂(20 s) =
    [2.63, 1.98, −7.70], ‖θ̃‖ 6.30 -> 3.79, θ̂ moving 0.008 over the last 5 s after 2.84 in total.

    q_d = A sin ωt: q̈_r ~ −Aω² sin ωt and sin q ~ 2 J1(A) sin ωt are (nearly) the same signal, so only
    −Aω² Ĩ + 2 J1(A) G̃ is seen (and F̃): θ̂ stops on that line, in the one direction the Gram matrix of Y
    does not excite (its smallest eigenvalue is ~1e-6 of the largest)."""
    ex = experiment(scenario_run, "adaptive_pendulum_sine")
    assert ex["theta_moved"] > 1.0                                   # the estimates moved,
    assert ex["theta_late_change"] < 0.02 * ex["theta_moved"]        # then settled,
    assert ex["theta_error_end"] > 0.5 * ex["theta_error_start"]     # but not at the true parameters
    assert ex["theta_error_end"] > 2.0
    at = ex["theta_error_at"]
    assert abs(at["20"] - at["10"]) < 0.02 * at["0"]                 # and they stay there
    assert ex["gram_eigenvalues_normalised"][0] < 1e-4
    assert ex["gram_weak_directions"] == 1
    assert ex["theta_error_share_in_weak_directions"] > 0.99         # θ̃ lies in the unexcited direction
    assert ex["structural_rank"] == 3                                # a richer reference could identify it
    # the line: A = 0.5, ω = π; −Aω² Ĩ + 2 J1(A) G̃ ≈ 0 while F is nearly identified
    I_err, F_err, G_err = np.array(ex["theta_final"]) - THETA_PENDULUM
    j1 = 0.2422684576748739  # J1(0.5)
    assert abs(-0.5 * math.pi**2 * I_err + 2 * j1 * G_err) < 0.05 * abs(2 * j1 * G_err)
    assert abs(F_err) < 0.1 and abs(G_err) > 1.0


def test_adaptive_pendulum_square_wave_is_persistently_exciting(scenario_run) -> None:
    """Figure 3.8: the square-wave acceleration excites every parameter (the smallest Gram eigenvalue is
    1.3e-3 of the largest, vs 1e-6 for one sine): ‖θ̃‖ 6.30, 5.52, 1.56, 0.44, 0.13 at 0, 5, 10, 15, 20 s."""
    ex = experiment(scenario_run, "adaptive_pendulum_square")
    sine = experiment(scenario_run, "adaptive_pendulum_sine")
    at = [ex["theta_error_at"][k] for k in ("0", "5", "10", "15", "20")]
    assert at[0] == pytest.approx(ex["theta_error_start"])
    assert all(b < a for a, b in itertools.pairwise(at)), at          # ‖θ̂ − θ‖ shrinks,
    assert ex["theta_error_end"] < 0.05 * ex["theta_error_start"]     # nearly to zero,
    assert ex["theta_error_end"] < 0.1 * sine["theta_error_end"]      # unlike with one sinusoid
    np.testing.assert_allclose(ex["theta_final"], THETA_PENDULUM, atol=0.2)
    assert ex["theta_late_change"] < 0.05 * ex["theta_moved"]         # and the estimates are settling
    assert ex["gram_weak_directions"] == 0
    assert ex["gram_eigenvalues_normalised"][0] > 1e-4


def test_adaptive_pendulum_set_point_identifies_only_gravity(scenario_run) -> None:
    """The non-convergence case at its plainest: at a set point Y = [0, 0, sin q_d], so G is learnt
    exactly and I, F keep whatever values the transient left (measured θ̂ = [6.54, 3.99, −3.924])."""
    ex = experiment(scenario_run, "adaptive_pendulum_setpoint")
    I_hat, F_hat, G_hat = ex["theta_final"]
    assert G_hat == pytest.approx(-3.924, abs=1e-3)
    assert abs(I_hat - 3.0) > 1.0 and abs(F_hat - 2.0) > 1.0
    assert ex["theta_late_change"] < 1e-3 * ex["theta_moved"]
    assert ex["gram_weak_directions"] == 2
    assert ex["theta_error_share_in_weak_directions"] > 0.999


# --- beyond the report: adaptive control of the 3-DOF arm -------------------------------------------

def test_adaptive_rpr_converges_where_fixed_inverse_dynamics_does_not(scenario_run) -> None:
    """33 parameters starting at 0.5 θ. Measured RMS [9.0e-5, 8.8e-4, 9.2e-5] over 0-2 s -> [2.0e-5,
    1.4e-5, 5.4e-5] over 8-10 s; inverse dynamics with the same wrong model keeps [0.26, 0.03, 0.013]."""
    ad = experiment(scenario_run, "adaptive_rpr")
    fx = experiment(scenario_run, "adaptive_rpr_fixed")
    rpr = load_robot("rpr")
    # the same wrong parameters: mass_scale 0.5 on every link is θ/2 (the arm has no friction)
    assert fx["mismatch"]["mass_scale"] == [0.5, 0.5, 0.5]
    np.testing.assert_allclose(scaled_parameters(rpr, 0.5), 0.5 * rpr.parameters(), rtol=0, atol=1e-15)
    np.testing.assert_allclose(ad["theta_initial"], 0.5 * np.array(ad["theta_true"]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(ad["theta_true"], rpr.parameters(), rtol=0, atol=1e-15)
    assert ad["late_window"] == [8.0, 10.0] and fx["windows"][-1]["window"] == [8.0, 10.0]
    early, late = np.linalg.norm(ad["rms_early"]), np.linalg.norm(ad["rms_late"])
    fixed_late = fx["late_rms_norm"]
    assert late < 0.1 * early                           # the adaptive error converges,
    assert np.all(np.array(ad["late_max_abs"]) < 2e-4)
    assert late < 1e-3 * fixed_late                     # the fixed wrong model's does not:
    assert fixed_late > 0.1                             # 0.27 rad, dominated by the unmodelled half of g
    assert fixed_late > 0.5 * np.linalg.norm(fx["windows"][0]["rms"])
    # the estimates settle, with Y θ̃ → 0 along the trajectory
    assert ad["theta_late_change"] < 0.1 * ad["theta_moved"]
    assert np.all(np.array(ad["y_theta_error_late_rms"]) < 0.01 * np.array(ad["y_theta_error_initial_late_rms"]))
    # but not at θ: most of θ̃ is in parameter combinations that no reference can identify
    assert ad["structural_rank"] == 16
    assert ad["theta_error_end"] > 0.5 * ad["theta_error_start"]
    assert ad["theta_error_share_in_structural_null_space"] > 0.9
    # the 33 estimates are on the controller's state topic
    m = scenario_run("adaptive_rpr").metrics
    assert len([k for k in m["controller_final"] if k.startswith("theta_") and k != "theta_error_norm"]) == 33
