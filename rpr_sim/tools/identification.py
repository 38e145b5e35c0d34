"""Identification of the arm's dynamics from a recorded run (docs/identification.md).

The steps, each a function here (numpy, scipy and the model; no rclpy):

1. :func:`samples_from_joint_states`: /joint_states -> the step-averaged samples. The effort published
   with state k+1 is the torque applied over [t_k, t_(k+1)] (zero-order hold), so it is paired with the
   step's midpoint: q = (q_k + q_(k+1))/2, q̇ = (q̇_k + q̇_(k+1))/2, q̈ = (q̇_(k+1) − q̇_k)/T, the
   derivative of q̇ by a central difference at the midpoint. Before that every signal (q, q̇ and the
   effort alike, "parallel filtering") goes through the same zero-phase low-pass filter
   (:func:`zero_phase_lowpass`: a Butterworth filter run forward and backward, scipy's ``filtfilt``),
   so that the noise of q̇ is not amplified by the differentiation and no signal is delayed.
2. :func:`base_parameters`: the identifiable combinations. The regressor of random states is
   factored by QR with column pivoting, W P = Q R; its rank r gives the independent columns W_1 (the
   first r of W P) and W_2 = W_1 K, K = R_11⁻¹ R_12, so that W π = W_1 (π_1 + K π_2) = W_1 β.
3. :func:`weighted_least_squares`: β̂ by ordinary least squares, then each joint's rows weighted by
   1/σ_j, σ_j² = ‖ρ_j‖² / (N − r) its residual variance (Gautier's weighting), and solved again;
   cov(β̂) = (Σ_j W_jᵀ W_j / (σ_j² τ_j))⁻¹, the standard deviations its diagonal's square roots, where
   τ_j is the residual's integrated autocorrelation time (filtered samples are not independent).
4. :func:`consistent_parameters`: standard parameters that reproduce β̂ and are a physical body each:
   m > 0, and the rotational inertia about the COM I_c = tr(Σ) 1 − Σ with Σ = L Lᵀ the (positive
   definite) second moment of the mass distribution, which is exactly the set of inertias that satisfy
   the triangle inequalities; friction ≥ 0. Among them, the one nearest the prior (the nominal robot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rpr_sim.model.ident import BODY_PARAMETERS, parameter_names, stacked_regressor, standard_parameters
from rpr_sim.model.robot import RobotModel

__all__ = [
    "BaseParameters",
    "Estimate",
    "IdentificationError",
    "Samples",
    "base_parameters",
    "consistent_parameters",
    "discretisation_correction",
    "integrated_autocorrelation",
    "pseudo_inertia",
    "samples_from_joint_states",
    "weighted_least_squares",
    "zero_phase_lowpass",
]

#: relative threshold on |R_ii| / |R_00| below which a column of the pivoted QR is dependent
RANK_TOLERANCE = 1e-8
#: the largest condition number of the data's base regressor accepted (rank-deficient excitation beyond)
MAX_CONDITION = 1e8


class IdentificationError(ValueError):
    """Input that cannot be identified from (no efforts, too short, a rank-deficient excitation)."""


# --- 1. the samples ---------------------------------------------------------------------------------

def zero_phase_lowpass(x: np.ndarray, period: float, cutoff_hz: float, order: int = 4) -> np.ndarray:
    """x (N x m) through a Butterworth low-pass of ``order`` at ``cutoff_hz``, forward and backward.

    filtfilt doubles the order and has zero phase: |H(f)|² = 1 / (1 + (f/f_c)^(2·order)) squared, so a
    component at f_c / 10 is kept to 1e-8 (order 4). Edges use Gustafsson's initial conditions.
    ``cutoff_hz`` at or above the Nyquist frequency returns x unchanged.
    """
    from scipy.signal import butter, filtfilt

    nyquist = 0.5 / period
    if cutoff_hz >= nyquist:
        return np.array(x, dtype=float)
    b, a = butter(order, cutoff_hz / nyquist)
    return filtfilt(b, a, np.asarray(x, dtype=float), axis=0, method="gust")


@dataclass
class Samples:
    """Step-averaged samples: q, q̇, q̈ at each step's midpoint and the torque applied over the step."""

    t: np.ndarray     # N, s: the midpoints
    q: np.ndarray     # N x n
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray   # N x n
    period: float
    cutoff_hz: float
    q_start: np.ndarray   # N x n: the (filtered) state at the start of each step
    qd_start: np.ndarray

    @property
    def count(self) -> int:
        return int(self.t.size)


def samples_from_joint_states(t_ns: np.ndarray, position: np.ndarray, velocity: np.ndarray,
                              effort: np.ndarray, *, cutoff_hz: float, skip: float = 0.0,
                              edge: float = 0.5) -> Samples:
    """The samples of one run's /joint_states (stamps in ns, N x n arrays), as the module doc says.

    ``skip`` s at the start are left out (a start-up transient), and ``edge`` s at each end after
    filtering (where filtfilt's edge effects are). Raises IdentificationError for an irregular or too
    short record.
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    q, qd, tau = (np.asarray(x, dtype=float) for x in (position, velocity, effort))
    if t_ns.size < 3:
        raise IdentificationError(f"{t_ns.size} joint states: too short to identify anything")
    steps = np.diff(t_ns)
    period_ns = int(np.median(steps))
    if period_ns <= 0 or np.any(steps != period_ns):
        bad = int(np.nonzero(steps != period_ns)[0][0]) if period_ns > 0 else 0
        raise IdentificationError(f"the joint states are not evenly spaced (a gap or a repeat after "
                                  f"t = {t_ns[bad] / 1e9:.6g} s): identification needs a lockstep record")
    T = period_ns / 1e9
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(tau))):
        raise IdentificationError("the joint states hold non-finite positions, velocities or efforts")
    # the effort of message k+1 was applied over [t_k, t_(k+1)]: pair it with that step
    signals = np.hstack([q, qd, tau])
    filtered = zero_phase_lowpass(signals, T, cutoff_hz)
    n = q.shape[1]
    fq, fqd, ftau = filtered[:, :n], filtered[:, n:2 * n], filtered[:, 2 * n:]
    t = (t_ns[:-1] + t_ns[1:]) / 2e9
    mid_q = 0.5 * (fq[:-1] + fq[1:])
    mid_qd = 0.5 * (fqd[:-1] + fqd[1:])
    mid_qdd = (fqd[1:] - fqd[:-1]) / T
    applied = ftau[1:]
    lo = t[0] + max(skip, 0.0) + (edge if cutoff_hz < 0.5 / T else 0.0)
    hi = t[-1] - (edge if cutoff_hz < 0.5 / T else 0.0)
    keep = (t >= lo) & (t <= hi)
    return Samples(t=t[keep], q=mid_q[keep], qd=mid_qd[keep], qdd=mid_qdd[keep], tau=applied[keep],
                   period=T, cutoff_hz=float(cutoff_hz), q_start=fq[:-1][keep], qd_start=fqd[:-1][keep])


#: Gauss-Legendre nodes and weights on [0, 1] (3 points: exact for polynomials of degree 5)
_GAUSS_X = np.array([0.5 - math.sqrt(15.0) / 10.0, 0.5, 0.5 + math.sqrt(15.0) / 10.0])
_GAUSS_W = np.array([5.0, 8.0, 5.0]) / 18.0


def discretisation_correction(model: RobotModel, q0: np.ndarray, qd0: np.ndarray, tau: np.ndarray,
                              period: float) -> np.ndarray:
    """D_k: the step average of the regressor minus its midpoint estimate, per step (N x n x 12 n).

    Over step k the torque τ_k is constant and, exactly, τ_k = (1/T) ∫ Y(q, q̇, q̈) dt π; the samples use
    Y(q̄, q̄̇, Δq̇/T) from the step's two end states, which is off by O(T²) (the curvature of the motion
    inside the step). ``model`` (an estimate of the arm) reconstructs the motion inside each step
    from its start state (q0[k], qd0[k]) under tau[k], by RK4 to the 3 Gauss-Legendre nodes and the
    end; D_k is the Gauss average of Y over the reconstruction minus the midpoint estimate from the
    reconstruction's own end states. At the true parameters the samples' Y + D is the step's exact
    average, and D changes with the model's error only at O(T² · that error): a fixed point that one
    or two passes reach. Used without filtering (noise-free records), where O(T²) shows.
    """
    from rpr_sim.model.ident import torque_regressor

    def acc(q: np.ndarray, qd: np.ndarray, t: np.ndarray) -> np.ndarray:
        return model.forward_dynamics(q, qd, t)

    def advance(q: np.ndarray, qd: np.ndarray, t: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        a1 = acc(q, qd, t)
        a2 = acc(q + 0.5 * h * qd, qd + 0.5 * h * a1, t)
        a3 = acc(q + 0.5 * h * qd + 0.25 * h * h * a1, qd + 0.5 * h * a2, t)
        a4 = acc(q + h * qd + 0.5 * h * h * a2, qd + h * a3, t)
        return (q + h * qd + h * h / 6.0 * (a1 + a2 + a3),
                qd + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4))

    N, n = q0.shape
    out = np.empty((N, n, 12 * n))
    marks = np.concatenate([_GAUSS_X, [1.0]]) * period
    for k in range(N):
        q, qd, t = q0[k], qd0[k], tau[k]
        prev = 0.0
        avg = np.zeros((n, 12 * n))
        for i, mark in enumerate(marks):
            q, qd = advance(q, qd, t, mark - prev)
            prev = mark
            if i < 3:
                avg += _GAUSS_W[i] * torque_regressor(model, q, qd, acc(q, qd, t))
        mid = torque_regressor(model, 0.5 * (q0[k] + q), 0.5 * (qd0[k] + qd), (qd - qd0[k]) / period)
        out[k] = avg - mid
    return out


# --- 2. the base parameters -------------------------------------------------------------------------

@dataclass
class BaseParameters:
    """β = π_1 + K π_2 (π_1 = π[independent], π_2 = π[dependent]); W π = W[:, independent] β."""

    independent: np.ndarray   # r column indices of π
    dependent: np.ndarray     # p − r column indices
    K: np.ndarray             # r x (p − r)
    names: list[str]          # the standard names
    zero_columns: np.ndarray  # columns that are zero for every state (no effect on any torque)

    @property
    def rank(self) -> int:
        return int(self.independent.size)

    def beta(self, pi: np.ndarray) -> np.ndarray:
        """β of a standard parameter vector π."""
        pi = np.asarray(pi, dtype=float)
        return pi[self.independent] + self.K @ pi[self.dependent]

    def matrix(self) -> np.ndarray:
        """The r x p matrix E with β = E π."""
        E = np.zeros((self.rank, len(self.names)))
        E[np.arange(self.rank), self.independent] = 1.0
        E[:, self.dependent] = self.K
        return E

    def columns(self, W: np.ndarray) -> np.ndarray:
        """The base regressor W_1 = W[:, independent]."""
        return W[:, self.independent]

    def labels(self, threshold: float = 1e-9) -> list[str]:
        """Each β as the combination it is, e.g. ``Izz_1 + 0.16 mcx_3 + ...`` (coefficients below
        ``threshold`` left out)."""
        out = []
        for i, col in enumerate(self.independent):
            terms = [self.names[col]]
            for j, dep in enumerate(self.dependent):
                c = self.K[i, j]
                if abs(c) > threshold:
                    terms.append(f"{'+' if c > 0 else '-'} {abs(c):.6g} {self.names[dep]}")
            out.append(" ".join(terms))
        return out


def base_parameters(model: RobotModel, samples: int = 400, seed: int = 0,
                    tolerance: float = RANK_TOLERANCE) -> BaseParameters:
    """The base parameters of ``model``'s structure, from its regressor at ``samples`` random states.

    The states are uniform within the position limits, with velocities and accelerations uniform in
    ±velocity_limit and ±10 per unit: the structure (which columns combine) does not depend on them,
    only on the kinematics. QR with column pivoting (scipy.linalg.qr, LAPACK geqp3) orders the columns
    by how much each adds; a diagonal |R_ii| below ``tolerance`` · |R_00| ends the independent set.
    """
    from scipy.linalg import qr, solve_triangular

    rng = np.random.default_rng(seed)
    n = model.nq
    Q = rng.uniform(model.lower, model.upper, (samples, n))
    QD = rng.uniform(-1.0, 1.0, (samples, n)) * model.velocity_limit
    QDD = rng.uniform(-10.0, 10.0, (samples, n))
    W = stacked_regressor(model, Q, QD, QDD)
    scale = np.linalg.norm(W, axis=0)
    zero = np.nonzero(scale <= tolerance * scale.max())[0]
    _, R, P = qr(W, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    r = int(np.sum(d > tolerance * d[0]))
    K = solve_triangular(R[:r, :r], R[:r, r:])
    K[np.abs(K) < 1e-12] = 0.0
    return BaseParameters(independent=np.array(P[:r]), dependent=np.array(P[r:]), K=K,
                          names=parameter_names(model), zero_columns=zero)


# --- 3. weighted least squares ----------------------------------------------------------------------

@dataclass
class Estimate:
    """β̂ with its standard deviations, and what the fit says about itself."""

    beta: np.ndarray
    std: np.ndarray
    condition: float               # of the (unweighted) base regressor of the data
    sigma: np.ndarray              # per joint: the residual standard deviation (N m or N)
    residual_rms: np.ndarray       # per joint
    samples: int
    extra: dict[str, Any] = field(default_factory=dict)


def weighted_least_squares(W1: np.ndarray, tau: np.ndarray, n: int, *,
                           max_condition: float = MAX_CONDITION) -> Estimate:
    """β̂ from the base regressor W1 ((n·N) x r, stacked by joint) and the torques tau (N x n).

    Raises IdentificationError when W1 is rank-deficient (condition number above ``max_condition``):
    the excitation does not move some combination, so its value cannot be told from the data.
    """
    N = tau.shape[0]
    y = np.asarray(tau, dtype=float).T.reshape(-1)  # stacked by joint, as W1
    r = W1.shape[1]
    if N * n <= r:
        raise IdentificationError(f"{N} samples for {r} base parameters: too short")
    col = np.linalg.norm(W1, axis=0)
    if np.any(col == 0.0):
        raise IdentificationError("rank-deficient excitation: the run never moves the base parameter(s) "
                                  f"{np.nonzero(col == 0.0)[0].tolist()}")
    s = np.linalg.svd(W1 / col, compute_uv=False)  # the condition number of the column-scaled regressor
    condition = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
    if not condition <= max_condition:
        raise IdentificationError(f"rank-deficient excitation: the base regressor's condition number is "
                                  f"{condition:.3g} (more than {max_condition:.3g}); excite every joint "
                                  "(rpr-identify design)")
    beta, *_ = np.linalg.lstsq(W1, y, rcond=None)
    rho = (y - W1 @ beta).reshape(n, N)
    dof = max(N - r / n, 1.0)  # each joint's share of the degrees of freedom
    sigma = np.sqrt(np.sum(rho**2, axis=1) / dof)
    floor = max(float(sigma.max()) * 1e-6, 1e-300)  # a noise-free joint keeps a finite weight
    w = 1.0 / np.maximum(sigma, floor)
    Ww = W1 * np.repeat(w, N)[:, None]
    yw = y * np.repeat(w, N)
    beta, *_ = np.linalg.lstsq(Ww, yw, rcond=None)
    rho = (y - W1 @ beta).reshape(n, N)
    sigma = np.sqrt(np.sum(rho**2, axis=1) / dof)
    # filtered samples are correlated: each joint's residual variance counts τ_j = 1 + 2 Σ ρ_j(l) times
    # (its integrated autocorrelation time, in samples), as the regressor varies slowly against it
    tau_int = np.array([integrated_autocorrelation(rho[j]) for j in range(n)])
    w = np.repeat(1.0 / np.maximum(sigma * np.sqrt(tau_int), floor), N)
    Ww = W1 * w[:, None]
    cov = np.linalg.pinv(Ww.T @ Ww)
    return Estimate(beta=beta, std=np.sqrt(np.maximum(np.diag(cov), 0.0)), condition=condition, sigma=sigma,
                    residual_rms=np.sqrt(np.mean(rho**2, axis=1)), samples=N,
                    extra={"autocorrelation_time": tau_int.tolist()})


def integrated_autocorrelation(x: np.ndarray, max_lag: int | None = None) -> float:
    """1 + 2 Σ_(l ≥ 1) ρ(l) of a residual series, summed until ρ first drops below zero (at least 1)."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    N = x.size
    var = float(x @ x)
    if N < 4 or var <= 0:
        return 1.0
    L = min(N // 4, max_lag or 2000)
    f = np.fft.rfft(x, 2 * N)
    acf = np.fft.irfft(f * np.conj(f))[: L + 1] / var
    total = 1.0
    for l in range(1, L + 1):
        if acf[l] <= 0:
            break
        total += 2.0 * acf[l]
    return max(total, 1.0)


# --- 4. physically consistent parameters --------------------------------------------------------------

def pseudo_inertia(p: np.ndarray) -> np.ndarray:
    """J = [[Σ_o, m c], [m cᵀ, m]] of one body's 10 dynamic parameters, Σ_o = ½ tr(I_o) 1 − I_o.

    J ≻ 0 exactly when the body is physical: m > 0 and the second moment about the COM
    Σ_c = Σ_o − m c cᵀ (its Schur complement) positive definite, which is I_c = tr(Σ_c) 1 − Σ_c with
    positive principal moments that satisfy the triangle inequalities (Wensing, Kim, Slotine, IEEE RA-L
    2018, "Linear matrix inequalities for physically consistent inertial parameter identification").
    """
    Io = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
    J = np.empty((4, 4))
    J[:3, :3] = 0.5 * np.trace(Io) * np.eye(3) - Io
    J[:3, 3] = J[3, :3] = p[1:4]
    J[3, 3] = p[0]
    return J


def consistent_parameters(base: BaseParameters, beta: np.ndarray, prior: np.ndarray, n: int, *,
                          margin: float = 1e-6) -> tuple[np.ndarray, dict[str, float]]:
    """Standard parameters π that give β (E π = β), each body physical, nearest the prior.

    π is parametrised by its dependent part z: π[dependent] = z, π[independent] = β − K z, which
    reproduces β exactly for every z. Over z, scipy's SLSQP minimises Σ ((π − π_prior)/s)², s = |π_prior|
    + 1e-3, subject to λ_min(J_k) ≥ ``margin`` · tr(J_k of the prior) for each body's pseudo-inertia
    (:func:`pseudo_inertia`): positive masses, inertias within the triangle inequalities. Friction
    (F_v, F_s) that β gives negative is set to zero, the one place where π may not reproduce β; the
    returned numbers say by how much: ``max_abs`` |E π − β| and ``violation`` (the smallest
    λ_min(J_k) / tr(J_k), negative if the optimiser failed to reach a physical point).
    """
    from scipy.optimize import minimize

    beta = np.asarray(beta, dtype=float)
    prior = np.asarray(prior, dtype=float)
    ind, dep, K = base.independent, base.dependent, base.K
    scale = np.abs(prior) + 1e-3
    traces = [float(np.trace(pseudo_inertia(prior[10 * k:10 * k + 10]))) for k in range(n)]

    def standard(z: np.ndarray) -> np.ndarray:
        pi = np.empty(prior.size)
        pi[dep] = z
        pi[ind] = beta - K @ z
        return pi

    def cost(z: np.ndarray) -> float:
        return float(np.sum(((standard(z) - prior) / scale) ** 2))

    def physical(z: np.ndarray) -> np.ndarray:
        pi = standard(z)
        return np.array([np.linalg.eigvalsh(pseudo_inertia(pi[10 * k:10 * k + 10]))[0] / traces[k] - margin
                         for k in range(n)])

    z0 = prior[dep].copy()
    sol = minimize(cost, z0, method="SLSQP", constraints=[{"type": "ineq", "fun": physical}],
                   options={"maxiter": 500, "ftol": 1e-14})
    pi = standard(sol.x)
    friction = pi[10 * n:]
    np.maximum(friction, 0.0, out=friction)
    err = base.beta(pi) - beta
    return pi, {"max_abs": float(np.max(np.abs(err))), "violation": float(np.min(physical(sol.x)) + margin),
                "iterations": int(sol.nit)}


def body_summary(pi: np.ndarray, n: int) -> list[dict[str, Any]]:
    """Per link: mass, COM (in its joint frame), inertia about the COM (3x3), from 10 dynamic parameters."""
    out = []
    for k in range(n):
        p = pi[10 * k:10 * k + 10]
        m = float(p[0])
        c = np.asarray(p[1:4]) / m
        Io = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
        Ic = Io - m * (float(c @ c) * np.eye(3) - np.outer(c, c))
        out.append({"mass": m, "com": c.tolist(), "inertia": Ic.tolist()})
    return out


def triangle_ok(I: np.ndarray, tol: float = 0.0) -> bool:
    """Whether a rotational inertia is physical: positive principal moments, each ≤ the sum of the others."""
    w = np.linalg.eigvalsh(0.5 * (np.asarray(I) + np.asarray(I).T))
    return bool(np.all(w > 0) and w[0] + w[1] >= w[2] - tol)


def prediction(model: RobotModel, base: BaseParameters, beta: np.ndarray, samples: Samples) -> np.ndarray:
    """The torques W_1 β̂ of the samples (N x n)."""
    W = stacked_regressor(model, samples.q, samples.qd, samples.qdd)
    return (base.columns(W) @ beta).reshape(model.nq, samples.count).T


__all__ += ["BODY_PARAMETERS", "body_summary", "prediction", "standard_parameters", "triangle_ok"]
