"""Shared pieces of the operational-space laws (sections 4 and 5): pure numpy + the model.

The task is the end-effector POSITION x (3), as the report chose (section 4.1): the arm has 3 DOF, so
only the first three rows of the analytic Jacobian are used. For position those rows are the
geometric ones, J_A[:3] = J_P = ``model.position_jacobian(q)``; the orientation rows (ZYZ) are not
part of any task here, so the ZYZ representation singularity at q1 = ±π/2 does not affect these laws.

Singularities of J_P on this arm (all inside the joint limits): with M = l2 + q2 + l3 cos q3,

- q3 = ±π/2: |y| = l3, the boundary of the workspace in y (the y direction is lost);
- M = 0: the end effector on the l1 circle about the shoulder axis, where the motions of q1 and q2
  are parallel (reached only with |q3| > 1.89 rad at the lower end of the stroke).

Damped least squares (:func:`dls_inverse`). J_P = U Σ Vᵀ with singular values σ_1 >= σ_2 >= σ_3 and

    J⁺ = V diag(σ_i / (σ_i² + λ²)) Uᵀ = J_Pᵀ (J_P J_Pᵀ + λ² I)⁻¹,

with the damping schedule of Maciejewski-Klein / Chiaverini on the smallest singular value::

    λ² = 0                                   if σ_3 >= ε   (the plain inverse: exact, undamped)
    λ² = λ_max² (1 − (σ_3 / ε)²)             if σ_3 <  ε

ε = ``sigma_threshold`` (m, as σ: the unit of the prismatic column is 1, of the revolute ones m/rad)
and λ_max = ``damping_max``. λ is continuous in σ_3, zero away from singularities (so the closed loop is
exactly the linear error system there) and λ_max at a singularity. The inverse stays bounded:
‖J⁺‖₂ <= :func:`dls_gain_bound` (ε, λ_max) = max(1/ε, 1/(2 λ_max sqrt(1 − λ_max²/ε²))) for λ_max < ε/√2
(1/ε otherwise).
λ_max = 0 gives the plain inverse (the pseudo-inverse at an exact rank loss), unbounded near a
singularity: only for comparisons.

Manipulability is Yoshikawa's sqrt(det(J_P J_Pᵀ)) = σ_1 σ_2 σ_3 (``model.manipulability``), taken from
the same SVD.

Also here: the admittance ODE of section 5.4 as a pure stepper and integrator (:func:`admittance_step`,
:func:`integrate_admittance`), gain-matrix checks, and :class:`TaskSpaceLaw`, the base of the six laws.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from rpr_controllers.base import ControlLaw, ParameterError, ParamSpec, References, check_vector
from rpr_sim.model import RobotModel

__all__ = [
    "DLS_PARAMS",
    "AdmittanceState",
    "Kinematics",
    "TaskSpaceLaw",
    "admittance_step",
    "admittance_substeps",
    "clamp_integral",
    "damping_schedule",
    "dls_gain_bound",
    "dls_inverse",
    "integrate_admittance",
    "position_error",
    "rotation_zyz",
]

AXES = ("x", "y", "z")

# Tuned on the rpr arm (test_task_space_laws: a 1 s move to y = 0.3 m, beyond |y| <= l3): with these the
# arm stops at the boundary without saturating; with 0.04 / 0.02 it saturates and can spin q3.
DEFAULT_SIGMA_THRESHOLD = 0.08  # m: near the y boundary σ_3 ≈ l3 |cos q3| < ε when |q3| > 1.05 rad (|y| > 0.139 m)
DEFAULT_DAMPING_MAX = 0.04      # m: ‖J⁺‖ <= 14.4 (vs 1/σ_3 -> ∞)
DEFAULT_SINGULAR_DAMPING = 30.0  # 1/s

DLS_PARAMS = (
    ParamSpec("sigma_threshold", "scalar", DEFAULT_SIGMA_THRESHOLD,
              "DLS: damping starts when the smallest singular value of J_P drops below this (m)",
              min=0.0, max=1.0),
    ParamSpec("damping_max", "scalar", DEFAULT_DAMPING_MAX,
              "DLS: damping lambda at a singularity, lambda^2 = lambda_max^2 (1 - (sigma_min/eps)^2) "
              "below the threshold (m); 0 = the plain inverse (unbounded near singularities)",
              min=0.0, max=1.0),
    ParamSpec("singular_damping", "scalar", DEFAULT_SINGULAR_DAMPING,
              "joint damping (1/s) applied only in the directions the damped inverse gives up, "
              "(I - J+ J)(-k q̇): zero away from singularities, it stops drift along the lost direction",
              min=0.0, max=1000.0),
)


# --- damped least squares ------------------------------------------------------------------------

def damping_schedule(sigma_min: float, threshold: float, damping_max: float) -> float:
    """λ(σ_min): 0 for σ_min >= ε, λ_max sqrt(1 − (σ_min/ε)²) below (continuous, λ_max at σ = 0)."""
    if threshold <= 0.0 or damping_max <= 0.0 or sigma_min >= threshold:
        return 0.0
    r = sigma_min / threshold
    return damping_max * math.sqrt(max(0.0, 1.0 - r * r))


def dls_gain_bound(threshold: float, damping_max: float) -> float:
    """An upper bound of ‖J⁺‖₂ under the schedule (inf when λ_max = 0 or ε = 0)."""
    if threshold <= 0.0 or damping_max <= 0.0:
        return math.inf
    if damping_max >= threshold / math.sqrt(2.0):   # σ/(σ² + λ²) peaks beyond ε: the bound is 1/σ at ε
        return 1.0 / threshold
    return max(1.0 / threshold, 1.0 / (2.0 * damping_max * math.sqrt(1.0 - (damping_max / threshold) ** 2)))


def dls_inverse(J: np.ndarray, threshold: float = DEFAULT_SIGMA_THRESHOLD,
                damping_max: float = DEFAULT_DAMPING_MAX) -> tuple[np.ndarray, np.ndarray, float]:
    """(J⁺, singular values (descending), λ): the damped least-squares inverse of J (m x n).

    With λ = 0 and a singular value below 1e-12 σ_1, that direction is dropped (pseudo-inverse), so the
    result is always finite.
    """
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    lam = damping_schedule(float(s[-1]), threshold, damping_max)
    if lam > 0.0:
        gains = s / (s * s + lam * lam)
    else:
        tiny = 1e-12 * max(float(s[0]), 1e-300)
        gains = np.where(s > tiny, 1.0 / np.where(s > tiny, s, 1.0), 0.0)
    return (Vt.T * gains) @ U.T, s, lam


def position_error(x_d: np.ndarray, x: np.ndarray) -> np.ndarray:
    """x̃ = x_d − x (base axes): the report's sign, so that K_P x̃ pulls toward x_d."""
    return np.asarray(x_d, dtype=float) - np.asarray(x, dtype=float)


def rotation_zyz(phi: Any) -> np.ndarray:
    """R = Rz(φ) Ry(θ) Rz(ψ) for ZYZ Euler angles (the model's orientation convention)."""
    a, b, c = (float(v) for v in phi)
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    Rz1 = np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]])
    Rz2 = np.array([[cc, -sc, 0.0], [sc, cc, 0.0], [0.0, 0.0, 1.0]])
    return Rz1 @ Ry @ Rz2


# --- the admittance ODE (section 5.4) ------------------------------------------------------------

@dataclass
class AdmittanceState:
    """z̃ = x_d − x_t and its derivatives (base axes)."""

    z: np.ndarray
    zd: np.ndarray
    zdd: np.ndarray


def admittance_substeps(dt: float, Mt_inv: np.ndarray, KDt: np.ndarray, KPt: np.ndarray) -> int:
    """Sub-steps that keep semi-implicit Euler well inside its stability region: h ω_n <= 0.2 and
    h (K_D/M) <= 0.2 for the fastest mode (1 at the default gains and 1 kHz)."""
    if dt <= 0.0:
        return 1
    wn2 = float(np.max(np.abs(np.linalg.eigvals(Mt_inv @ KPt))))
    rate = max(math.sqrt(wn2), float(np.max(np.abs(np.linalg.eigvals(Mt_inv @ KDt)))))
    return max(1, math.ceil(dt * rate / 0.2))


def admittance_step(state: AdmittanceState, h: np.ndarray, dt: float, Mt_inv: np.ndarray,
                    KDt: np.ndarray, KPt: np.ndarray, substeps: int = 1) -> AdmittanceState:
    """Advance M_t z̃̈ + K_Dt z̃̇ + K_Pt z̃ = h by dt (h held), semi-implicit Euler in ``substeps`` steps.

    z̃̈ is then evaluated at the new (z̃, z̃̇) with the same h, so that the returned triple satisfies the
    ODE at the end of the step. dt = 0 only re-evaluates z̃̈.
    """
    z, zd = state.z.copy(), state.zd.copy()
    if dt > 0.0:
        hs = dt / substeps
        for _ in range(substeps):
            zdd = Mt_inv @ (h - KDt @ zd - KPt @ z)
            zd = zd + hs * zdd
            z = z + hs * zd
    zdd = Mt_inv @ (h - KDt @ zd - KPt @ z)
    return AdmittanceState(z, zd, zdd)


def as_matrix3(m: Any) -> np.ndarray:
    """A scalar (times I), 3 diagonal values or a 3x3 matrix, as a 3x3 float array."""
    a = np.asarray(m, dtype=float)
    if a.ndim == 0:
        return float(a) * np.eye(3)
    if a.ndim == 1:
        return np.diag(np.broadcast_to(a, (3,)))
    return a


def integrate_admittance(times: Any, forces: Any, Mt: Any, KDt: Any, KPt: Any,
                         z0: Any = 0.0, zd0: Any = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """z̃, z̃̇, z̃̈ (each (N, 3)) of the admittance ODE driven by a recorded h_e (force part, (N, 3)).

    The same recursion, step sizes and sub-steps as the admittance law: sample k advances from
    times[k−1] to times[k] under forces[k] (sample 0 only evaluates z̃̈). With the law's own control
    times and measured wrenches it reproduces the law's compliant frame x_t = x_d − z̃ to rounding;
    with a coarser recording it is the same ODE at a coarser step.
    """
    times = np.asarray(times, dtype=float).reshape(-1)
    F = np.asarray(forces, dtype=float)
    if F.ndim != 2 or F.shape[0] != times.size or F.shape[1] < 3:
        raise ValueError(f"forces: expected shape ({times.size}, 3) or ({times.size}, 6), got {F.shape}")
    F = F[:, :3]
    Mt, KDt, KPt = (as_matrix3(m) for m in (Mt, KDt, KPt))
    Mt_inv = np.linalg.inv(Mt)
    st = AdmittanceState(np.broadcast_to(np.asarray(z0, dtype=float), (3,)).copy(),
                         np.broadcast_to(np.asarray(zd0, dtype=float), (3,)).copy(), np.zeros(3))
    out = np.empty((3, times.size, 3))
    last = None
    cache: dict[float, int] = {}
    for k in range(times.size):
        dt = 0.0 if last is None else float(times[k] - last)
        if dt not in cache:
            cache[dt] = admittance_substeps(dt, Mt_inv, KDt, KPt)
        st = admittance_step(st, F[k], dt, Mt_inv, KDt, KPt, cache[dt])
        out[0, k], out[1, k], out[2, k] = st.z, st.zd, st.zdd
        last = float(times[k])
    return out[0], out[1], out[2]


# --- integral action helpers ---------------------------------------------------------------------

def clamp_integral(s: np.ndarray, C: np.ndarray, limit: float) -> np.ndarray:
    """Anti-windup: the integral state s with every component of C s within ±limit.

    Diagonal C: per axis (an axis with C_ii = 0 keeps s_i = 0). Otherwise s is scaled down as a whole.
    """
    if np.count_nonzero(C - np.diag(np.diag(C))) == 0:
        c = np.diag(C)
        with np.errstate(divide="ignore"):
            bound = np.where(c > 0, limit / np.where(c > 0, c, 1.0), 0.0)
        return np.clip(s, -bound, bound)
    v = C @ s
    worst = float(np.max(np.abs(v)))
    if worst > limit:
        s = s * (limit / worst)
    return s


# --- gain checks ---------------------------------------------------------------------------------

def check_gain_matrix(name: str, M: np.ndarray, rule: str) -> None:
    """rule "psd": symmetric part positive semidefinite (a gain). "spd": symmetric, positive definite
    (an inertia). Raises ParameterError with the reason."""
    sym = 0.5 * (M + M.T)
    eig = np.linalg.eigvalsh(sym)
    scale = max(1.0, float(np.abs(M).max()))
    if rule == "spd":
        if not np.allclose(M, M.T, atol=1e-12 * scale):
            raise ParameterError(f"{name}: an inertia matrix must be symmetric, got {M.tolist()}")
        if eig.min() <= 1e-12 * scale:
            raise ParameterError(f"{name}: must be positive definite (eigenvalues {np.round(eig, 6).tolist()})")
    elif eig.min() < -1e-12 * scale:
        raise ParameterError(f"{name}: a gain must be positive semidefinite (eigenvalues of its symmetric "
                             f"part {np.round(eig, 6).tolist()})")


# --- the base class ------------------------------------------------------------------------------

@dataclass
class Kinematics:
    """What one control step knows about the end effector (base axes)."""

    x: np.ndarray        # position
    xd: np.ndarray       # linear velocity J_P q̇
    J: np.ndarray        # geometric Jacobian, 6 x n
    JP: np.ndarray       # J_P = J[:3]


class TaskSpaceLaw(ControlLaw):
    """Common input handling, gain checks and DLS for the operational-space laws.

    ``MATRIX_RULES`` pairs matrix parameters with "psd" (gains) or "spd" (inertias): they are checked on
    construction and by :meth:`set_param` BEFORE the value is stored, so a refused value leaves the law
    unchanged. A wrench of None (no sensor data yet) is zero.
    """

    MATRIX_RULES: ClassVar[tuple[tuple[str, str], ...]] = ()

    def __init__(self, model: RobotModel, params: Mapping[str, Any] | None = None):
        self.manipulability = 0.0
        self.sigma_min = 0.0
        self.damping = 0.0
        super().__init__(model, params)
        for name, rule in self.MATRIX_RULES:
            check_gain_matrix(name, self.p[name], rule)
        self.on_param_change("")

    def check_param(self, name: str, value: Any) -> Any:
        """Every check set_param makes (coerce_param plus the matrix rules), without storing the value;
        returns the coerced value or raises ParameterError with the reason."""
        out = super().check_param(name, value)
        rules = dict(self.MATRIX_RULES)
        if name in rules:
            check_gain_matrix(name, out, rules[name])
        return out

    # inputs
    def cartesian(self, reference: References) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if reference.cartesian is None:
            raise ValueError(f"{self.NAME}: needs a Cartesian reference (x_d, ẋ_d, ẍ_d)")
        x_d, xd_d, xdd_d = reference.cartesian
        return (check_vector("x_d", x_d, 3), check_vector("ẋ_d", xd_d, 3), check_vector("ẍ_d", xdd_d, 3))

    @staticmethod
    def force_reference(reference: References) -> np.ndarray:
        """f_d (3, the h_e convention); a wrench reference keeps its force part; None is zero."""
        if reference.force is None:
            return np.zeros(3)
        f = np.asarray(reference.force, dtype=float).reshape(-1)
        return check_vector("f_d", f[:3], 3)

    @staticmethod
    def measured_wrench(wrench: np.ndarray | None) -> np.ndarray:
        """h_e (6), the wrench the end effector exerts on the environment; None is zero."""
        if wrench is None:
            return np.zeros(6)
        w = np.asarray(wrench, dtype=float).reshape(-1)
        if w.size == 3:
            w = np.concatenate([w, np.zeros(3)])
        return check_vector("wrench", w, 6)

    # kinematics
    def kinematics(self, q: np.ndarray, qd: np.ndarray) -> Kinematics:
        m = self.model
        J = m.jacobian(q)
        JP = J[:3]
        return Kinematics(x=m.ee_position(q), xd=JP @ qd, J=J, JP=JP)

    def inverse(self, JP: np.ndarray) -> np.ndarray:
        """The DLS inverse of J_P with this law's schedule; records σ_min, manipulability and λ."""
        Jinv, s, lam = dls_inverse(JP, self.p["sigma_threshold"], self.p["damping_max"])
        self.sigma_min = float(s[-1])
        self.manipulability = float(np.prod(s))
        self.damping = lam
        return Jinv

    def joint_acceleration(self, JP: np.ndarray, a: np.ndarray, qd: np.ndarray, jdqd: np.ndarray) -> np.ndarray:
        """q̈ = J⁺(a − J̇q̇) − (I − J⁺J) k q̇: the task acceleration a resolved by DLS, plus the joint
        damping in the directions the damped inverse gives up (zero when λ = 0 and J is square)."""
        Jinv = self.inverse(JP)
        y = Jinv @ (a - jdqd)
        k = self.p["singular_damping"]
        if k > 0.0 and self.damping > 0.0:
            y -= k * (qd - Jinv @ (JP @ qd))
        return y

    def manipulability_only(self, JP: np.ndarray) -> None:
        """For the transpose laws: manipulability = |det J_P| (no SVD), no damping."""
        self.manipulability = float(abs(np.linalg.det(JP))) if JP.shape[0] == JP.shape[1] \
            else float(math.sqrt(max(np.linalg.det(JP @ JP.T), 0.0)))

    def torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, J: np.ndarray | None = None,
               h_e: np.ndarray | None = None) -> np.ndarray:
        """B q̈ + C q̇ + g (+ friction if friction_compensation), one RNEA, + Jᵀ h_e when J is given
        (J the 6 x n geometric Jacobian: the model's external wrench enters eq 2.3 as −Jᵀ h_e)."""
        m = self.model
        tau = m.inverse_dynamics(q, qd, qdd)
        if not self.p.get("friction_compensation", True):
            tau -= m.friction(qd)
        if J is not None and h_e is not None:
            tau += J.T @ h_e
        return tau


def labels3(prefix: str) -> list[str]:
    return [f"{prefix}_{a}" for a in AXES]
