"""Model mismatch for the model-based laws: the controller's own, deliberately wrong, RobotModel.

Section 3.2 (figure 3.5) shows what a wrong model does to inverse dynamics. Two kinds of mismatch:

- *term scales*, applied by the law itself (``diag(s)`` on one term of eq 3.2, per joint: cheap, no
  rebuild; see ``joint_inverse_dynamics``);
- *wrong parameters*: a controller model with different inertial parameters. :func:`scaled_model`
  scales all 10 inertial parameters of each link (m, m c, the inertia about the joint origin) by one
  factor per link. That is the same body with a different density, so the model stays physical
  (B(q) symmetric positive definite, Ḃ − 2C skew-symmetric): a wrong mass, with the COM where it was.
  :func:`model_from_parameters` builds a model from any regressor parameter vector θ (eq 3.4).

Pure numpy + Pinocchio (through RobotModel): never imports rclpy.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from rpr_sim.model import RobotModel

__all__ = ["model_from_parameters", "scaled_model", "scaled_parameters"]

#: inertial parameters per body in model.parameters() (m, m c (3), the 6 of the inertia)
BODY_PARAMETERS = 10


def _check_scale(model: RobotModel, mass_scale: np.ndarray | float) -> np.ndarray:
    s = np.asarray(mass_scale, dtype=float)
    if s.ndim == 0:
        s = np.full(model.nq, float(s))
    if s.shape != (model.nq,):
        raise ValueError(f"mass_scale: expected {model.nq} factors (one per link), got {s.size}")
    if not np.all(np.isfinite(s)) or np.any(s <= 0.0):
        raise ValueError(f"mass_scale: every factor must be finite and > 0, got {s.tolist()}")
    return s


def scaled_parameters(model: RobotModel, mass_scale: np.ndarray | float) -> np.ndarray:
    """θ of ``model`` with each link's inertial parameters times its factor (friction unchanged).

    For the pendulum θ = [I, F, G]: I and G scale with the (single) link's mass, F does not (and
    :func:`model_from_parameters` keeps its COM, so its mass scales too).
    """
    s = _check_scale(model, mass_scale)
    theta = model.parameters().copy()
    if model.description.kind == "pendulum":
        theta[0] *= s[0]
        theta[2] *= s[0]
        return theta
    for k in range(model.nq):
        theta[BODY_PARAMETERS * k:BODY_PARAMETERS * (k + 1)] *= s[k]
    return theta


def model_from_parameters(model: RobotModel, theta: np.ndarray) -> RobotModel:
    """A copy of ``model`` whose regressor parameters are ``theta`` (kinematics, limits unchanged).

    DH arms go through ``RobotModel.with_parameters``; a θ that is not physically consistent gives a
    model whose B(q) may not be positive definite (the caller's responsibility). For the pendulum,
    θ = [I, F, G] with I > 0 and F >= 0. Only I, F and G enter its dynamics; the point mass is chosen
    so that the COM stays where it was (m = −G/(c g)) when that is physical (m > 0, m c² < I), else
    the mass is kept, or raised to 2 G²/(g² I) if m c² >= I.
    """
    theta = np.asarray(theta, dtype=float)
    n = model.parameters().size
    if theta.shape != (n,) or not np.all(np.isfinite(theta)):
        raise ValueError(f"expected {n} finite parameters, got {theta.tolist()}")
    desc = model.description
    if desc.kind != "pendulum":
        return model.with_parameters(theta)
    inertia, friction, G = (float(x) for x in theta)
    if inertia <= 0.0 or friction < 0.0:
        raise ValueError(f"a pendulum needs I > 0 and F >= 0, got I = {inertia:g}, F = {friction:g}")
    g = float(np.linalg.norm(desc.gravity))
    pend = dict(desc.pendulum)
    mass, c0 = pend["mass"], pend["com"]
    if g > 0 and c0 != 0.0 and -G / (c0 * g) > 0.0 and -G / (c0 * g) * c0 * c0 < inertia:
        mass = -G / (c0 * g)                       # same COM, another mass
    elif g > 0 and G * G / (mass * g * g) >= inertia:
        mass = 2.0 * G * G / (g * g * inertia)
    pend.update(inertia=inertia, gravity_torque=G, mass=mass, com=-G / (mass * g) if g > 0 else 0.0)
    new = dataclasses.replace(desc, pendulum=pend, viscous_friction=np.array([friction]))
    return RobotModel(new)


def scaled_model(model: RobotModel, mass_scale: np.ndarray | float) -> RobotModel:
    """The controller's model with wrong link masses: link k's 10 inertial parameters times mass_scale[k].

    All factors 1 returns ``model`` itself (no rebuild), so a perfect model is bit-identical to the plant's.
    """
    s = _check_scale(model, mass_scale)
    if np.all(s == 1.0):
        return model
    return model_from_parameters(model, scaled_parameters(model, s))
