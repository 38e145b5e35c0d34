"""Scenario tier, section 5 (issue 6): compliance (figure 5.3), direct force control P and PI (5.5),
the desired inertia M_d (5.6), parallel force/position (5.8, 5.9), admittance (5.11), and the
robustness items (a 10x stiffer wall, contact loss and re-contact).

Sign convention (rpr_interfaces.topics): /ee_wrench is h_e, the force the end effector exerts ON the
environment, the convention of f_d; /contact_wrench is the environment's force on the end effector,
what the report plots. Decisions and errata, documented in the scenario files:

- compliance: the plane is ABOVE the end effector (free space z < 0.40 m), so that the environment's
  force on the end effector is negative, as the report describes its figure 5.3.
- force control: the report puts the spring on z but regulates f_d along x; the spring is on x (the
  wall x < −0.46 m), and f_d = [−2, 0, 0] is in N, not the report's "N/m".

Tolerances. The runs are deterministic, so a tolerance states how close to the analytic equilibrium
the discrete loop must settle in the scenario's duration: 1 mN on static forces (the issue's "within a
stated tolerance"; measured < 1e-5 N except force_md, 3e-4 N, still converging), 10 µm on static
positions (measured < 1 µm), ±5 ms on rise times (5 steps; the M_d effect is 36 ms). The impact peak of
the stiff wall is a transient of a 10 kN/m contact: ±0.5 N.
"""

from __future__ import annotations

import numpy as np
import pytest

from rpr_sim.tools.scenario import load_scenario

KE = 1000.0
F_D = -2.0
WALL_X = -0.46
CF = 0.005

REFERENCE_TOPICS = {"cartesian": "/cartesian_reference", "force": "/force_reference"}
INTERACTION_SCENARIOS = ("compliance", "compliance_free", "force_pi", "force_p", "force_md", "force_md_identity",
                         "force_md_coupled", "force_stiff", "force_recontact", "parallel_force_position",
                         "admittance")


@pytest.mark.parametrize("name", INTERACTION_SCENARIOS)
def test_bag_records_the_interaction_topics(scenario_run, name):
    """/ee_pose, /ee_wrench, /contact_wrench, the references and /controller/state, one per step."""
    m = scenario_run(name).metrics
    sc = load_scenario(name)
    topics = ["/ee_pose", "/ee_wrench", "/contact_wrench", "/controller/state",
              *(REFERENCE_TOPICS[k] for k in sc.references)]
    for topic in topics:
        assert m["messages"].get(topic) == m["steps"] + 1, f"{name}: {topic} has {m['messages'].get(topic)}"


@pytest.mark.parametrize("name", INTERACTION_SCENARIOS)
def test_scenario_metadata(name):
    sc = load_scenario(name)
    assert sc.description and "\n" not in sc.description
    assert sc.metrics["experiment"]
    assert sc.environment.get("type") != "none"
    assert sc.duration <= 10.0


# --- 5.1 compliance, figure 5.3 ----------------------------------------------------------------------

def test_compliance_equilibrium_force_equals_kp_error_equals_spring(scenario_run):
    m = scenario_run("compliance").metrics
    ex = m["experiment"]
    first, second = ex["phases"]
    for ph, depth in ((first, 0.02), (second, 0.05)):
        assert ph["desired_depth"] == pytest.approx(depth, abs=1e-12)
        force = 500.0 * KE * depth / (500.0 + KE)                       # k_p k_e δ_d / (k_p + k_e)
        # the environment pushes the end effector down (the report's negative force) ...
        assert ph["environment_on_ee"]["z"] == pytest.approx(-force, abs=1e-3)
        # ... and h_e = K_P x̃ (desired frame) = k_e δ at the measured penetration, within 1 mN
        assert ph["h_e"]["z"] == pytest.approx(force, abs=1e-3)
        assert ph["kp_error_d"]["z"] == pytest.approx(ph["h_e"]["z"], abs=1e-3)
        assert ph["max_abs_kp_error_minus_h_e"] < 1e-3
        assert ph["max_abs_h_e_minus_spring"] < 1e-3
        assert ph["max_abs_kp_error_minus_spring"] < 1e-3
        assert ph["penetration"] == pytest.approx(ph["predicted_penetration"], abs=1e-5)
        assert ph["drift_in_window"] < 1e-3                              # at rest
        assert abs(ph["h_e"]["x"]) < 1e-3 and abs(ph["h_e"]["y"]) < 1e-3
    assert first["h_e"]["z"] == pytest.approx(6.6667, abs=1e-3)
    assert second["h_e"]["z"] == pytest.approx(16.6667, abs=1e-3)
    assert ex["force_ratio"] == pytest.approx(2.5, abs=1e-3)
    assert ex["force_ratio"] == pytest.approx(ex["desired_depth_ratio"], abs=1e-3)


def test_compliance_in_free_space_has_zero_error(scenario_run):
    ex = scenario_run("compliance_free").metrics["experiment"]
    assert ex["max_abs_h_e_whole_run"] == 0.0 and ex["min_clearance"] > 0.0   # never touched the plane
    for ph in ex["phases"]:
        assert max(abs(v) for v in ph["error_d"].values()) < 1e-6
        assert max(abs(v) for v in ph["kp_error_d"].values()) < 1e-3


# --- 5.2 direct force control, figures 5.5 and 5.6 ---------------------------------------------------

def test_force_pi_reaches_zero_force_error(scenario_run):
    m = scenario_run("force_pi").metrics
    ex = m["experiment"]
    assert ex["final_force"]["x"] == pytest.approx(F_D, abs=1e-3)
    assert abs(ex["final_force_error"]["x"]) < 1e-3
    assert m["force_error"]["fx"]["steady_state_mean_abs"] < 1e-3
    assert ex["final_position"]["x"] == pytest.approx(WALL_X + F_D / KE, abs=1e-5)   # x = -0.462
    assert ex["final_position"]["x"] == pytest.approx(ex["predicted_position_pi"]["x"], abs=1e-5)
    assert abs(ex["final_deviation_from_start"]["y"]) < 1e-4 and abs(ex["final_deviation_from_start"]["z"]) < 1e-4
    assert ex["saturated_steps"] == 0


def test_force_p_leaves_the_predicted_steady_state_error(scenario_run):
    """P only: f_e = C_F k_e f_d / (1 + C_F k_e) = -1.6667 N for f_d = -2 N (origin on the surface)."""
    ex = scenario_run("force_p").metrics["experiment"]
    predicted = CF * KE * F_D / (1.0 + CF * KE)
    assert ex["predicted_force_p"] == pytest.approx(predicted, abs=1e-12)
    assert ex["final_force"]["x"] == pytest.approx(predicted, abs=1e-3)
    assert ex["final_force_error"]["x"] == pytest.approx(F_D - predicted, abs=1e-3)   # -0.333 N
    assert abs(ex["final_force_error"]["x"]) > 0.3
    assert ex["force_ptp_in_window"] < 1e-3
    assert ex["final_integral"]["x"] == 0.0


def test_force_md_diag_5_slows_the_x_response(scenario_run):
    heavy = scenario_run("force_md").metrics["experiment"]
    light = scenario_run("force_md_identity").metrics["experiment"]
    assert heavy["rise_time_position"] == pytest.approx(0.127, abs=0.005)
    assert light["rise_time_position"] == pytest.approx(0.091, abs=0.005)
    assert heavy["rise_time_position"] > 1.25 * light["rise_time_position"]
    assert abs(heavy["impact_peak_force"]) > abs(light["impact_peak_force"])    # more momentum at impact
    for ex in (heavy, light):
        assert ex["final_force"]["x"] == pytest.approx(F_D, abs=1e-3)
        assert ex["max_abs_deviation_from_start"]["y"] < 1e-6                   # diagonal: no coupling


def test_force_md_off_diagonal_couples_the_axes(scenario_run):
    coupled = scenario_run("force_md_coupled").metrics["experiment"]
    diagonal = scenario_run("force_md_identity").metrics["experiment"]
    assert coupled["max_abs_deviation_from_start"]["y"] == pytest.approx(1.9e-3, abs=2e-4)
    assert diagonal["max_abs_deviation_from_start"]["y"] < 1e-6
    assert coupled["max_abs_deviation_from_start"]["z"] < 1e-4                 # z is not coupled in this M_d
    assert coupled["final_force"]["x"] == pytest.approx(F_D, abs=5e-3)


def test_force_control_against_a_ten_times_stiffer_wall_is_stable_at_the_default_rate(scenario_run):
    """10 kN/m at 1 kHz, no sub-steps: the impact peaks at -9.9 N and the PI settles at -2 N without a
    limit cycle (issue 6 item 6: stable at the default rates, no warning or sub-steps needed)."""
    sc = load_scenario("force_stiff")
    assert sc.environment["stiffness"] == 10 * KE and sc.substeps == 1 and sc.dt == 0.001
    ex = scenario_run("force_stiff").metrics["experiment"]
    assert ex["final_force"]["x"] == pytest.approx(F_D, abs=1e-3)
    assert ex["force_ptp_in_window"] < 1e-3
    assert ex["impact_peak_force"] == pytest.approx(-9.86, abs=0.5)
    assert ex["final_penetration"] == pytest.approx(-F_D / (10 * KE), abs=1e-6)
    assert ex["saturated_steps"] == 0


def test_contact_loss_and_recontact_cause_no_windup_spike(scenario_run):
    ex = scenario_run("force_recontact").metrics["experiment"]
    assert ex["contact_lost"] and ex["free_steps_without_force"] > 900         # 0.9 s in free space
    # out of contact the integral never grows (it unwinds to 0), so re-contact is a first contact again
    assert ex["integral_growth_out_of_contact"] <= 0.0
    assert ex["integral_max_abs_out_of_contact"] == pytest.approx(abs(ex["integral_at_loss"]), abs=1e-12)
    assert ex["integral_at_t1"] == 0.0
    assert abs(ex["peak_force_recontact"]) < 1.1 * abs(ex["peak_force_first_contact"])
    assert ex["final_force"] == pytest.approx(F_D, abs=0.02)
    assert ex["saturated_steps"] == 0


def test_recontact_with_an_ungated_integral_spikes(run_variant, scenario_run):
    """integral_gate: always (integrating in free space too) winds up while the contact is lost: at
    re-contact its C_I ∫ points 2.2 cm into the wall instead of 0, and it hits the wall 1.55x harder
    (-11.0 N against -7.1 N): the comparison that shows the gate is what the test above measures."""
    gated = scenario_run("force_recontact").metrics["experiment"]

    def always(d):
        d["controller"]["params"]["integral_gate"] = "always"

    ex = run_variant("force_recontact", always)["experiment"]
    assert ex["contact_lost"]
    assert ex["integral_growth_out_of_contact"] > 1e-3
    assert ex["integral_at_t1"] < -0.01                                         # wound into the wall
    assert abs(ex["peak_force_recontact"]) > 1.4 * abs(gated["peak_force_recontact"])


# --- 5.3 parallel force/position, figures 5.8 and 5.9 ------------------------------------------------

def test_parallel_force_wins_along_x_position_along_y_z(scenario_run):
    ex = scenario_run("parallel_force_position").metrics["experiment"]
    assert ex["final_force"]["x"] == pytest.approx(F_D, abs=1e-3)               # x reaches f_d ...
    assert abs(ex["position_error_along_axis"]) > 0.015                         # ... not x_d
    assert ex["final_position"]["x"] == pytest.approx(ex["predicted_position_along_axis"], abs=1e-5)
    assert ex["final_position"]["x"] == pytest.approx(-0.462, abs=1e-5)
    assert ex["final_position"]["y"] == pytest.approx(0.05, abs=1e-5)           # y, z reach x_d ...
    assert ex["final_position"]["z"] == pytest.approx(0.40, abs=1e-5)
    assert ex["max_abs_force_other_axes_whole_run"] < 1e-9                      # ... with zero force
    assert ex["saturated_steps"] == 0


# --- 5.4 admittance, figure 5.11 ---------------------------------------------------------------------

def test_admittance_in_contact_follows_its_ode_and_the_arm_tracks_x_t(scenario_run):
    ex = scenario_run("admittance").metrics["experiment"]
    # before the first contact: free motion, x_t = x_d exactly (z̃ stays 0)
    assert ex["free_motion_steps"] > 50 and ex["free_motion_max_abs_x_t_minus_x_d"] == 0.0
    # the ODE integrated separately from the recorded h_e reproduces the law's x_t
    assert ex["ode_max_abs_x_t_minus_xd_minus_z"] < 1e-9
    # in contact x_t deviates as predicted: z̃_x = k_e (x_d - x_s) / (K_Pt + k_e) = -6.667 mm, h_e,x = -3.33 N
    assert ex["in_contact_fraction_after_transient"] == 1.0
    assert ex["predicted_z_normal"] == pytest.approx(-1000.0 * 0.01 / 1500.0, abs=1e-9)
    assert ex["mean_z_normal"] == pytest.approx(ex["predicted_z_normal"], abs=1e-5)
    assert ex["max_abs_z_normal_minus_prediction"] < 2e-5
    assert ex["mean_force_normal"] == pytest.approx(-3.333, abs=0.01)
    assert ex["max_abs_z_tangential_after_transient"] > 1e-3                    # friction drags x_t along y, z
    # the arm tracks x_t (20 µm), not x_d (6.7 mm off along x)
    assert ex["tracking_max_abs_x_minus_x_t"] < 3e-5
    assert ex["min_abs_x_minus_x_d_along_normal"] > 6e-3
    assert ex["saturated_steps"] == 0


def test_admittance_in_free_motion_x_t_is_x_d(run_variant):
    """The same reference without the wall: x_t = x_d to the last bit over the whole run."""

    def free(d):
        d["environment"] = {"type": "none"}
        d["duration"] = 1.5

    m = run_variant("admittance", free)
    ex = m["experiment"]
    assert ex["free_motion_steps"] == m["steps"] + 1
    assert ex["free_motion_max_abs_x_t_minus_x_d"] == 0.0
    assert ex["tracking_max_abs_x_minus_x_d"] < 1e-4


# --- the node graph reproduces the in-process run ----------------------------------------------------

@pytest.mark.ros
@pytest.mark.slow
def test_force_pi_on_the_node_graph_matches_in_process(scenario_run):
    graph = scenario_run("force_pi", graph=True)
    inproc = scenario_run("force_pi")
    g, i = graph.data(), inproc.data()
    assert g.t.shape == i.t.shape
    np.testing.assert_array_equal(g.t, i.t)
    np.testing.assert_allclose(g.q, i.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(g.qd, i.qd, rtol=0, atol=1e-12)
    gm, im = graph.metrics, inproc.metrics
    for key in ("final_force", "final_force_error"):
        for axis in "xyz":
            assert gm["experiment"][key][axis] == pytest.approx(im["experiment"][key][axis], abs=1e-9)
    for axis in ("fx", "fy", "fz"):
        assert gm["force_error"][axis]["final"] == pytest.approx(im["force_error"][axis]["final"], abs=1e-9)
    assert gm["experiment"]["final_force"]["x"] == pytest.approx(F_D, abs=1e-3)
    assert gm["messages"]["/ee_wrench"] == im["messages"]["/ee_wrench"]
