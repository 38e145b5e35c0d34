"""The joint-torque regressor for identification: τ = Y(q, q̇, q̈) π, linear in the standard parameters.

    τ = B(q) q̈ + C(q, q̇) q̇ + g(q) + F_v q̇ + F_s sgn(q̇)          (eq 2.3 without a wrench)
      = [Y_body(q, q̇, q̈) | diag(q̇) | diag(sgn(q̇))] [π_body; F_v; F_s]

- ``Y_body`` is Pinocchio's ``computeJointTorqueRegressor``: 10 columns per body, whose parameters are
  Pinocchio's ``Inertia.toDynamicParameters()`` in the body (joint) frame:
  m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz (the inertia about the frame's origin).
- the friction columns are the plant's friction model (``RobotModel.friction``): sgn is
  tanh(q̇ / v_s) with the robot's ``coulomb_smoothing`` v_s, sign(q̇) when v_s = 0.

This is not the Slotine-Li regressor of ``RobotModel.regressor`` (which multiplies C by q̇_r): here
q̇ and q̈ are measured, so Y(q, q̇, q̈) is Pinocchio's as it is. Pure numpy + Pinocchio.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from rpr_sim.model.robot import RobotModel

__all__ = ["BODY_PARAMETERS", "model_with_parameters", "parameter_names", "sgn", "stacked_regressor",
           "standard_parameters", "torque_regressor"]

#: the 10 inertial parameters of one body, in Pinocchio's order (toDynamicParameters)
BODY_PARAMETERS = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


def parameter_names(model: RobotModel) -> list[str]:
    """The names of π: ``m_1 .. Izz_n``, then ``Fv_1 .. Fv_n``, then ``Fs_1 .. Fs_n``."""
    n = model.nq
    names = [f"{p}_{k + 1}" for k in range(n) for p in BODY_PARAMETERS]
    return names + [f"Fv_{k + 1}" for k in range(n)] + [f"Fs_{k + 1}" for k in range(n)]


def standard_parameters(model: RobotModel) -> np.ndarray:
    """π of a model: 10 per body (toDynamicParameters), then F_v and F_s per joint; 12 n numbers."""
    m = model.pin_model
    inertial = [m.inertias[i].toDynamicParameters() for i in range(1, m.njoints)]
    return np.concatenate([*inertial, model.viscous_friction, model.coulomb_friction])


def sgn(model: RobotModel, qd: np.ndarray) -> np.ndarray:
    """The plant's sign of the velocity: tanh(q̇ / v_s), or sign(q̇) when coulomb_smoothing is 0."""
    qd = np.asarray(qd, dtype=float)
    if model.coulomb_smoothing > 0:
        return np.tanh(qd / model.coulomb_smoothing)
    return np.sign(qd)


def torque_regressor(model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Y(q, q̇, q̈), n x 12 n, with Y π = inverse_dynamics(q, q̇, q̈) for π = standard_parameters(model)."""
    if model.description.kind != "dh":
        raise ValueError(f"robot '{model.name}' is a {model.description.kind}: identification needs a DH arm")
    Y = pin.computeJointTorqueRegressor(model.pin_model, model.data, np.asarray(q, float),
                                        np.asarray(qd, float), np.asarray(qdd, float))
    return np.hstack([Y, np.diag(qd), np.diag(sgn(model, qd))])


def stacked_regressor(model: RobotModel, Q: np.ndarray, QD: np.ndarray, QDD: np.ndarray) -> np.ndarray:
    """The regressors of N samples stacked by joint: rows j·N .. (j+1)·N − 1 are joint j's torques.

    Q, QD, QDD are N x n. The result is (n·N) x 12 n, so that joint j's rows form one block (its weight in
    weighted least squares is one number).
    """
    Q, QD, QDD = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (Q, QD, QDD))
    N, n = Q.shape
    p = 12 * n
    W = np.empty((n, N, p))
    for i in range(N):
        W[:, i, :] = torque_regressor(model, Q[i], QD[i], QDD[i])
    return W.reshape(n * N, p)


def model_with_parameters(model: RobotModel, pi: np.ndarray) -> RobotModel:
    """A copy of ``model`` (kinematics, limits, friction smoothing) with the standard parameters π.

    π need not be physical body by body: only its base combinations act on the torques, and
    Pinocchio's RNEA and ABA take any inertia values (ABA needs B(q) invertible, which the base
    parameters of a real arm give).
    """
    pi = np.asarray(pi, dtype=float)
    n = model.nq
    if pi.shape != (12 * n,):
        raise ValueError(f"expected {12 * n} standard parameters, got {pi.size}")
    other = RobotModel(model.description)
    for k in range(n):
        other.pin_model.inertias[k + 1] = pin.Inertia.FromDynamicParameters(pi[10 * k:10 * k + 10])
    other.viscous_friction = pi[10 * n:11 * n].copy()
    other.coulomb_friction = pi[11 * n:].copy()
    other._has_friction = bool(np.any(other.viscous_friction) or np.any(other.coulomb_friction))
    other.data = other.pin_model.createData()
    return other
