"""The plant's physics pinned to statics: the end stop's settled penetration and the sign of the contact
wrench in Plant.apply.

- End stop: the slider pushed with F against its stop comes to rest where the stop's spring balances F
  and the weight along the slider: k δ = ±(F − g_2), with k from the robot file and g_2 = (m_2 + m_3) |g| a_z
  (a the slider's axis in base axes, from the test's own DH chain; both links ride on the slider).
- Contact: the environment's force f on the end effector enters the joints as +J_Pᵀ f (virtual work), so
  τ = g(q) − J_Pᵀ f holds the arm still. J_P is taken by central differences of the end-effector position.
  Plant.apply is also the integrator under h_e = −(the contact wrench), bit for bit.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import yaml
from robotkit import ROBOTS, dh

from rpr_sim.model import RobotModel, load_robot
from rpr_sim.world.integrate import Integrator
from rpr_sim.world.plant import Plant

DT = 1e-3


@pytest.fixture(scope="module")
def rpr() -> RobotModel:
    return load_robot("rpr")


@pytest.fixture(scope="module")
def robot_file() -> dict:
    return yaml.safe_load((ROBOTS / "rpr.yaml").read_text())


def slider_weight(robot_file: dict, q: np.ndarray) -> float:
    """g_2(q) = ∂U/∂q2 = (m_2 + m_3) |g| a_z: the weight of the two links on the slider along its axis."""
    L = {k: float(Fraction(str(v))) for k, v in robot_file["lengths"].items()}  # written as "3/20"
    # the slider moves along z of the frame after DH rows b-1 and 1-2 (standard DH: joint i along z_{i-1})
    T = dh(0.0, math.pi / 2, L["l0"], 0.0) @ dh(L["l1"], -math.pi / 2, 0.0, q[0])
    axis_z = T[2, 2]
    masses = [link["mass"] for link in robot_file["links"]]
    gravity = np.linalg.norm(robot_file["gravity"])
    return (masses[1] + masses[2]) * gravity * axis_z


@pytest.mark.parametrize("side,q1", [("upper", 0.0), ("upper", 1.0), ("lower", 0.5)])
def test_end_stop_settles_where_its_spring_balances_the_push(rpr, robot_file, side, q1):
    sign = 1.0 if side == "upper" else -1.0
    limit = rpr.upper[1] if side == "upper" else rpr.lower[1]
    k = float(robot_file["joints"]["stop_stiffness"][1])
    F = sign * 100.0
    hold = np.array([q1, 0.0, 0.3])
    B = np.diag(rpr.mass_matrix(hold))
    KP, KD = 400.0 * B, 40.0 * B  # the revolute joints held at ω_n = 20 rad/s, ζ = 1
    integ = Integrator(rpr, DT)
    q, qd = hold.copy(), np.zeros(3)
    for _ in range(3000):
        tau = rpr.gravity(q) + KP * (hold - q) - KD * qd
        tau[1] = F
        q, qd = integ.step(q, qd, tau)
    assert np.abs(qd).max() < 1e-6  # at rest
    penetration = sign * (q[1] - limit)
    expected = sign * (F - slider_weight(robot_file, q)) / k
    assert expected > 5e-4
    assert penetration == pytest.approx(expected, rel=1e-4)


def numeric_position_jacobian(model: RobotModel, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(q.size):
        dq = np.zeros_like(q)
        dq[i] = h
        cols.append((model.ee_position(q + dq) - model.ee_position(q - dq)) / (2 * h))
    return np.array(cols).T


@pytest.mark.parametrize("f", [[20.0, 0.0, 0.0], [0.0, -15.0, 10.0]])
def test_a_contact_force_is_held_by_g_minus_jt_f(rpr, f):
    """τ = g(q) − J_Pᵀ f against the environment's force f on the end effector: the arm does not move."""
    q0 = np.array([0.3, 0.05, 0.4])
    f = np.array(f)
    wrench = np.concatenate([f, np.zeros(3)])
    tau = rpr.gravity(q0) - numeric_position_jacobian(rpr, q0).T @ f
    plant = Plant(rpr, q0, np.zeros(3), dt=DT)
    for _ in range(200):
        plant.apply(tau, wrench)
    assert np.abs(plant.q - q0).max() < 1e-6, plant.q - q0
    assert np.abs(plant.qd).max() < 1e-5
    free = Plant(rpr, q0, np.zeros(3), dt=DT)  # the same torque without the contact: it moves
    for _ in range(200):
        free.apply(tau)
    assert np.abs(free.q - q0).max() > 1e-3


def test_plant_apply_is_the_integrator_under_minus_the_contact_wrench(rpr):
    q0, qd0 = np.array([0.3, 0.05, 0.4]), np.array([0.2, -0.1, 0.5])
    tau = np.array([3.0, 20.0, -0.5])
    wrench = np.array([4.0, -2.0, 6.0, 0.1, -0.3, 0.2])  # the environment on the end effector
    plant = Plant(rpr, q0, qd0, dt=DT, substeps=2)
    integ = Integrator(rpr, DT, substeps=2)
    q, qd = q0, qd0
    for _ in range(5):
        plant.apply(tau, wrench)
        q, qd = integ.step(q, qd, tau, -wrench)
    np.testing.assert_array_equal(plant.q, q)
    np.testing.assert_array_equal(plant.qd, qd)
    np.testing.assert_array_equal(plant.h_e, -wrench)       # the sensor reads h_e
    np.testing.assert_array_equal(plant.effort, tau)
    assert plant.k == 5 and plant.t_ns == 5 * 2 * 1_000_000
    plant.apply(tau, np.zeros(6))                             # a zero wrench is free space
    q, qd = integ.step(q, qd, tau)
    np.testing.assert_array_equal(plant.q, q)
    np.testing.assert_array_equal(plant.h_e, 0.0)
