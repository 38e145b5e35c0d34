"""Adaptive control in the joint space, Slotine-Li (section 3.3, eq 3.4).

    q̇_r = q̇_d + Λ q̃,   q̈_r = q̈_d + Λ q̃̇,   σ = q̇_r − q̇ = q̃̇ + Λ q̃
    τ = Y(q, q̇, q̇_r, q̈_r) θ̂ + K_D σ,        θ̂̇ = Γ Yᵀ σ,   Γ = gamma · diag(gamma_vector) ≽ 0

with q̃ = q_d − q and Y θ = B(q) q̈_r + C(q, q̇) q̇_r + F_v q̇_r + g(q) (``RobotModel.regressor``). The
parameters are ``model.parameters()``: [I, F, G] for the report's pendulum (Y = [q̈_r, q̇_r, sin q]);
10 inertial parameters per link plus F_v per joint (33) for the RPR arm. Coulomb friction is not in θ:
it is unmodelled for this law.

The initial estimate θ̂(0) is ``theta0`` (e.g. the report's [1, 1, −9.81] for the pendulum), or, while
``theta0`` is all zeros (its default), ``theta0_scale`` × the true θ (0.5: the "50% off" experiment;
θ̂(0) = 0 is theta0_scale = 0).

The law needs only the structure of the model (the regressor does not depend on θ). The true θ is used
only for the diagnostic ‖θ̂ − θ‖ and for ``theta0_scale``: it is ``model.parameters()`` of the model the
law is given (so give it the plant's robot) unless the constructor gets ``true_parameters``.

A zero in gamma_vector freezes that parameter at its initial value (Γ is then only semi-definite).

Why θ̂ need not reach θ (the report's remark on figure 3.7): the closed loop is
B σ̇ + (C + F_v + K_D) σ = −Y θ̃ (θ̃ = θ̂ − θ), and with V = ½ σᵀBσ + ½ θ̃ᵀΓ⁻¹θ̃, V̇ = −σᵀ(K_D + F_v)σ <= 0,
so σ → 0 and q̃ → 0, and θ̂̇ = ΓYᵀσ → 0: the estimates settle. σ → 0 (with σ̇ → 0) forces
Y θ̃ → 0 along the trajectory, nothing more.
θ̂ converges to θ only if the reference is persistently exciting (∫_t^{t+T} YᵀY ds ≽ αI for some T,
α > 0); otherwise θ̂ stops anywhere in the set {θ̂ : Y θ̃ = 0 along the trajectory}, e.g. for a set point
q_d only G sin q_d is seen, and I and F keep their initial errors.

Projection (``theta_bound`` > 0): θ̂ is clipped componentwise to the box [−bound, bound] after every
update (and at the start). For a diagonal Γ this is the Γ⁻¹-weighted projection onto the box, so it
does not increase θ̃ᵀΓ⁻¹θ̃ as long as the true θ is inside the box: it only keeps θ̂ finite.

Discretisation: θ̂ is integrated between successive compute() calls with the trapezoidal rule,
θ̂_k = θ̂_{k−1} + (t_k − t_{k−1}) (φ_{k−1} + φ_k) / 2, φ = Γ Yᵀ σ, which is explicit (φ does not
depend on θ̂) and second order; τ_k uses θ̂_k. The first call, and a call whose t does not advance,
integrates nothing (dt = 0).

Parameters whose length is the number of parameters (``theta0``, ``gamma_vector``) are declared with
``size = "ntheta"`` on the class; on an instance, ``law.PARAMS`` and ``law.spec(name)`` carry the resolved
int size, so ``set_param`` and ``coerce_param(law.spec(name), value, nq)`` validate against it.

Pure numpy + the model: never imports rclpy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from rpr_controllers.base import ControlLaw, ParameterError, ParamSpec, References, State
from rpr_sim.model import RobotModel

__all__ = ["NTHETA", "Adaptive"]

#: ParamSpec.size of a vector with one entry per model parameter (resolved per instance)
NTHETA = "ntheta"


class _SpecLookup:
    """``spec(name)``: on the class, the declared spec; on an instance, with the size resolved."""

    def __get__(self, obj: Any, cls: type) -> Callable[[str], ParamSpec]:
        specs = cls.PARAMS if obj is None else obj.PARAMS

        def spec(name: str) -> ParamSpec:
            for s in specs:
                if s.name == name:
                    return s
            raise ParameterError(f"{cls.NAME}: unknown parameter '{name}'")

        return spec


class Adaptive(ControlLaw):
    NAME = "adaptive"
    NEEDS = frozenset({"joint"})
    PARAMS = (
        ParamSpec("Lambda", "vector", 5.0, "Λ in q̇_r = q̇_d + Λ q̃, per joint (1/s)", min=0.0),
        ParamSpec("KD", "vector", 2.0, "K_D on σ = q̇_r - q̇, per joint (N m s/rad, N s/m); "
                  "sampled at T_s keep K_D T_s / B_ii well below 2", min=0.0),
        ParamSpec("gamma", "scalar", 1.0, "adaptation gain: Γ = gamma * diag(gamma_vector)", min=0.0),
        ParamSpec("gamma_vector", "vector", 1.0,
                  "per-parameter weights of Γ, one per model parameter (1 value = all)",
                  min=0.0, size=NTHETA),
        ParamSpec("adapt", "bool", True, "integrate θ̂̇ = Γ Yᵀ σ (false: freeze the estimates)"),
        ParamSpec("theta0", "vector", 0.0,
                  "θ̂(0), one per model parameter (pendulum [I, F, G]); all zeros: use theta0_scale",
                  size=NTHETA, runtime=False),
        ParamSpec("theta0_scale", "scalar", 1.0,
                  "θ̂(0) = theta0_scale * true θ when theta0 is all zeros (0.5: 50% off)", runtime=False),
        ParamSpec("theta_bound", "scalar", 0.0,
                  "projection: clip every θ̂ component to [-bound, bound] after each update (0 = off)",
                  min=0.0),
    )

    spec = _SpecLookup()  # type: ignore[assignment]

    def __init__(self, model: RobotModel, params: Mapping[str, Any] | None = None, *,
                 true_parameters: np.ndarray | None = None):
        self.n_theta = model.parameters().size
        self.PARAMS = tuple(dataclasses.replace(s, size=self.n_theta) if s.size == NTHETA else s
                            for s in type(self).PARAMS)  # type: ignore[misc]
        theta = model.parameters() if true_parameters is None else np.asarray(true_parameters, dtype=float)
        if theta.shape != (self.n_theta,) or not np.all(np.isfinite(theta)):
            raise ParameterError(f"true_parameters: expected {self.n_theta} finite values, "
                                 f"got {theta.tolist()}")
        self.theta_true = theta.copy()
        self.theta_names = model.parameter_names()
        super().__init__(model, params)

    def initial_estimate(self) -> np.ndarray:
        """θ̂(0): ``theta0`` if any of it is non-zero, else ``theta0_scale`` × the true θ."""
        p = self.p
        if np.any(p["theta0"] != 0.0):
            return np.array(p["theta0"], dtype=float)
        return p["theta0_scale"] * self.theta_true

    def reset(self) -> None:
        self.theta_hat = self._project(self.initial_estimate())
        self.phi_prev = np.zeros(self.n_theta)
        self.last_t: float | None = None
        self.error = np.zeros(self.nq)
        self.error_rate = np.zeros(self.nq)
        self.sigma = np.zeros(self.nq)

    def _project(self, theta: np.ndarray) -> np.ndarray:
        bound = self.p["theta_bound"]
        return np.clip(theta, -bound, bound) if bound > 0 else theta

    def compute(self, t: float, state: State, reference: References, wrench: np.ndarray | None) -> np.ndarray:
        q_d, qd_d, qdd_d = reference.joint
        p = self.p
        q, qd = state.q, state.qd
        e = q_d - q                                   # q̃
        ed = qd_d - qd                                # q̃̇
        qd_r = qd_d + p["Lambda"] * e                 # q̇_r (eq 3.4)
        qdd_r = qdd_d + p["Lambda"] * ed              # q̈_r
        sigma = qd_r - qd                             # σ
        Y = self.model.regressor(q, qd, qd_r, qdd_r)
        phi = p["gamma"] * p["gamma_vector"] * (Y.T @ sigma)   # θ̂̇ = Γ Yᵀ σ
        dt = 0.0 if self.last_t is None else max(t - self.last_t, 0.0)
        if p["adapt"] and dt > 0.0:
            theta = self._project(self.theta_hat + 0.5 * dt * (self.phi_prev + phi))  # trapezoidal
            if not np.all(np.isfinite(theta)):
                raise FloatingPointError(f"adaptive: the parameter estimate became non-finite at "
                                         f"t = {t:.6f} s (lower gamma, or set theta_bound)")
            self.theta_hat = theta
        self.phi_prev = phi
        self.last_t = t
        self.error, self.error_rate, self.sigma = e, ed, sigma
        return Y @ self.theta_hat + p["KD"] * sigma

    def parameter_error(self) -> float:
        """‖θ̂ − θ‖ (Euclidean, in the parameters' own units)."""
        return float(np.linalg.norm(self.theta_hat - self.theta_true))

    def diagnostics(self) -> tuple[list[str], np.ndarray]:
        names = self.model.joint_names
        labels = ([f"error_{n}" for n in names] + [f"error_rate_{n}" for n in names]
                  + [f"sigma_{n}" for n in names] + [f"theta_{n}" for n in self.theta_names]
                  + ["theta_error_norm"])
        values = np.concatenate([self.error, self.error_rate, self.sigma, self.theta_hat,
                                 [self.parameter_error()]])
        return labels, values


LAW = Adaptive
