"""Every law's diagnostics (what /controller/state carries, name[i] labelling position[i]): the labels are an
interface (the report groups them by prefix, users plot them from bags), so they are written out here;
a fresh law, and a law reset after it ran, report them with zero errors. The admittance law's sub-step
limit and the joint damping it adds near a singularity are pinned at their edges."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpr_controllers.admittance import MAX_SUBSTEPS, Admittance
from rpr_controllers.base import References, State, known_schemes, load_law
from rpr_controllers.task_space import admittance_substeps
from rpr_sim.model import load_robot


def xyz(prefix: str) -> list[str]:
    return [f"{prefix}_{a}" for a in "xyz"]


def joint3(prefix: str) -> list[str]:
    return [f"{prefix}_joint{i}" for i in (1, 2, 3)]


THETA_RPR = [f"theta_{p}_{k}" for k in (1, 2, 3)
             for p in ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")] + \
            [f"theta_Fv_{k}" for k in (1, 2, 3)]
FORCE = [*xyz("force_error"), *xyz("x_f"), *xyz("integral"), *xyz("error"), "integral_active", "manipulability",
         "sigma_min", "damping"]
LABELS = {
    "adaptive": [*joint3("error"), *joint3("error_rate"), *joint3("sigma"), *THETA_RPR, "theta_error_norm"],
    "admittance": [*xyz("x_t"), *xyz("xd_t"), *xyz("xdd_t"), *xyz("z"), *xyz("error"), *xyz("force"),
                   "manipulability", "sigma_min", "damping"],
    "compliance": [*xyz("error_d"), *xyz("force_pred_d"), *xyz("force_meas_d"), "manipulability"],
    "force_control": FORCE,
    "joint_inverse_dynamics": [*joint3("error"), *joint3("error_rate")],
    "joint_pd_gravity": [*joint3("error"), *joint3("integral")],
    "op_inverse_dynamics": [*xyz("error"), *xyz("error_rate"), "manipulability", "sigma_min", "damping"],
    "op_pd_gravity": [*xyz("error"), *xyz("error_rate"), "manipulability"],
    "parallel_force_position": FORCE,
}
#: labels that are no error: estimates, frames, the kinematic measures
NOT_ERRORS = ("theta_", "x_t_", "x_f_", "manipulability", "sigma_min")


@pytest.fixture(scope="module")
def rpr():
    return load_robot("rpr")


def test_every_scheme_is_in_the_table():
    assert sorted(LABELS) == sorted(known_schemes())


def inputs(law, rpr, t: float) -> tuple[State, References, np.ndarray]:
    q = np.array([0.3, 0.5, -0.4])
    x = rpr.fk(q)[:3, 3]
    joint = (q + 0.05, np.full(3, 0.1), np.zeros(3))
    return (State(q, np.array([0.2, -0.1, 0.3])),
            References(joint=joint, cartesian=(x + 0.01, np.full(3, 0.02), np.zeros(3)), force=np.array([0, 0, 5.0])),
            np.array([1.0, -2.0, 4.0, 0.0, 0.0, 0.0]))


@pytest.mark.parametrize("scheme", sorted(LABELS))
def test_a_fresh_law_and_a_reset_one_report_their_labels_with_zero_errors(scheme, rpr):
    law = load_law(scheme)(rpr)
    labels, values = law.diagnostics()
    assert labels == LABELS[scheme]
    assert values.shape == (len(labels),) and np.all(np.isfinite(values))
    fresh = dict(zip(labels, values.tolist(), strict=True))
    for label, v in fresh.items():
        if not label.startswith(NOT_ERRORS):
            assert v == 0.0, label
    state, ref, wrench = inputs(law, rpr, 0.0)
    law.compute(0.0, state, ref, wrench)
    law.compute(0.001, state, ref, wrench)
    assert law.diagnostics()[0] == labels
    law.reset()
    again = dict(zip(*law.diagnostics(), strict=True))
    for label, v in fresh.items():
        if not label.startswith(NOT_ERRORS):
            assert again[label] == v, label


def test_admittance_allows_exactly_max_substeps_and_refuses_one_more(rpr):
    law = Admittance(rpr)
    Mt_inv, KDt, KPt = law.Mt_inv, law.p["KDt"], law.p["KPt"]
    # the fastest mode: h ω_n <= 0.2 and h K_D/M <= 0.2 per sub-step h
    rate = max(math.sqrt(np.max(np.abs(np.linalg.eigvals(Mt_inv @ KPt)))),
               np.max(np.abs(np.linalg.eigvals(Mt_inv @ KDt))))
    state, ref, wrench = inputs(law, rpr, 0.0)
    for n, ok in ((MAX_SUBSTEPS, True), (MAX_SUBSTEPS + 1, False)):
        law.reset()
        dt = (n - 0.5) * 0.2 / rate
        assert admittance_substeps(dt, Mt_inv, KDt, KPt) == n
        law.compute(0.0, state, ref, wrench)
        if ok:
            law.compute(dt, state, ref, wrench)
            continue
        message = (rf"^admittance: M_t, K_Dt, K_Pt need {n} sub-steps of {dt:g} s \(at most {MAX_SUBSTEPS}\): "
                   r"the compliant frame is too fast for the control period; raise M_t or lower K_Dt, K_Pt$")
        with pytest.raises(FloatingPointError, match=message):
            law.compute(dt, state, ref, wrench)


def test_admittance_damps_the_joints_along_the_direction_a_singularity_gives_up(rpr):
    # q3 = -pi/2: the smallest singular value of J_P, l3 |cos q3|, is 0 (docs: op_singularity)
    q, qd = np.array([0.2, 0.5, -math.pi / 2]), np.array([0.1, -0.2, 0.4])
    x = rpr.fk(q)[:3, 3]
    ref = References(cartesian=(x, np.zeros(3), np.zeros(3)))
    taus = {}
    for k in (0.0, 30.0):
        law = Admittance(rpr, {"singular_damping": k})
        taus[k] = law.compute(0.0, State(q, qd), ref, np.zeros(6))
        assert law.damping > 0.0
    # the damping torque opposes q̇ along the lost direction: (I - J⁺J) q̇ is not zero there
    assert np.all(np.isfinite(taus[30.0])) and not np.allclose(taus[30.0], taus[0.0])
