"""The closed-loop error system of the inverse-dynamics laws, solved in closed form.

    ë + K_D ė + K_P e = 0,   e(0) = e0,   ė(0) = ė0

is the closed loop of joint-space inverse dynamics with a perfect model (eq 3.3, e = q̃ = q_d − q) and
of operational-space inverse dynamics away from singularities (section 4.2, e = x̃ = x_d − x: "an
equivalent double integrator" under a PD). :func:`error_ode_solution` is its exact solution, and
:func:`damping_cases` names the case of each axis. Pure numpy: never imports rclpy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["CRITICAL_RTOL", "damping_cases", "error_ode_solution"]

#: the critically damped form is taken for |α² − K_P| <= CRITICAL_RTOL (α² + |K_P|); every form is
#: continuous in α² − K_P, so the band only avoids dividing by a vanishing ω or β
CRITICAL_RTOL = 1e-12


def damping_cases(KP: Any, KD: Any) -> list[str]:
    """The damping of each axis of ë + K_D ė + K_P e = 0 (K_P, K_D: scalars or vectors): "under",
    "critical" or "over", by the sign of Δ = (K_D/2)² − K_P, as :func:`error_ode_solution` takes them."""
    KP, KD = np.broadcast_arrays(*(np.atleast_1d(np.asarray(x, dtype=float)) for x in (KP, KD)))
    a = 0.5 * KD
    disc = a * a - KP
    crit = np.abs(disc) <= CRITICAL_RTOL * (a * a + np.abs(KP))
    return ["critical" if c else ("under" if d < 0 else "over") for c, d in zip(crit, disc, strict=True)]


def error_ode_solution(t: Any, e0: Any, ed0: Any, KP: Any, KD: Any) -> tuple[np.ndarray, np.ndarray]:
    """The exact solution (e(t), ė(t)) of ë + K_D ė + K_P e = 0 from e(0) = e0, ė(0) = ed0.

    K_P and K_D are scalars or vectors (the diagonal, one value per axis), broadcast with ``e0`` and
    ``ed0``; the result has shape ``np.shape(t) + that shape``. They may also be n x n matrices
    (``e0`` of length n): diagonal ones are taken by their diagonal, symmetric and commuting ones are
    solved in their common eigenbasis, any other raises ValueError. With α = K_D/2 and Δ = α² − K_P,
    per axis:

    - Δ < 0 (under-damped, ω = √−Δ): e = e^{−αt} [e0 cos ωt + (ė0 + α e0) sin(ωt)/ω];
    - Δ = 0 (critically damped):     e = e^{−αt} [e0 + (ė0 + α e0) t];
    - Δ > 0 (over-damped, β = √Δ):   e = e0 e^{−αt} cosh βt + (ė0 + α e0) e^{−αt} sinh(βt)/β,
      evaluated as e^{(β−α)t} (1 ± e^{−2βt})/2 with expm1, so that it neither overflows for large βt
      nor cancels for small βt.

    The critical case is taken for |Δ| <= CRITICAL_RTOL (α² + K_P). K_P, K_D >= 0 is assumed (a
    stable or marginally stable error system).
    """
    if np.ndim(KP) == 2 or np.ndim(KD) == 2:
        return _matrix_solution(t, e0, ed0, KP, KD)
    t = np.asarray(t, dtype=float)
    e0, ed0, KP, KD = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (e0, ed0, KP, KD)))
    tt = t.reshape(t.shape + (1,) * e0.ndim)
    a = 0.5 * KD
    disc = a * a - KP
    k = ed0 + a * e0
    crit = np.abs(disc) <= CRITICAL_RTOL * (a * a + np.abs(KP))
    under = (disc < 0) & ~crit
    over = (disc > 0) & ~crit
    decay = np.exp(-a * tt)
    e = np.zeros(np.broadcast_shapes(tt.shape, e0.shape))
    ed = np.zeros_like(e)
    # critically damped
    ec = decay * (e0 + k * tt)
    e = np.where(crit, ec, e)
    ed = np.where(crit, -a * ec + decay * k, ed)
    # under-damped
    w = np.sqrt(np.where(under, -disc, 1.0))
    c, s = np.cos(w * tt), np.sin(w * tt)
    eu = decay * (e0 * c + k * s / w)
    e = np.where(under, eu, e)
    ed = np.where(under, -a * eu + decay * (k * c - e0 * w * s), ed)
    # over-damped: E_c = e^{−αt} cosh βt, E_s/β = e^{−αt} sinh(βt)/β
    b = np.where(over, np.sqrt(np.abs(disc)), np.where(a > 0, a, 1.0))  # off-branch: finite, unused
    lead = np.exp((b - a) * tt)
    Ec = 0.5 * lead * (1.0 + np.exp(-2.0 * b * tt))
    Es_b = -0.5 * lead * np.expm1(-2.0 * b * tt) / b
    eo = e0 * Ec + k * Es_b
    e = np.where(over, eo, e)
    ed = np.where(over, -a * eo + e0 * b * b * Es_b + k * Ec, ed)
    return e, ed


def _matrix_solution(t: Any, e0: Any, ed0: Any, KP: Any, KD: Any) -> tuple[np.ndarray, np.ndarray]:
    """Matrix gains: per axis of their common eigenbasis V (e = V a, a solved per axis)."""
    e0 = np.atleast_1d(np.asarray(e0, dtype=float))
    ed0 = np.broadcast_to(np.asarray(ed0, dtype=float), e0.shape)
    n = e0.size

    def as_matrix(K: Any) -> np.ndarray:
        K = np.asarray(K, dtype=float)
        return K if K.ndim == 2 else np.diag(np.broadcast_to(K, (n,)))

    KP, KD = as_matrix(KP), as_matrix(KD)
    if np.allclose(KP, np.diag(np.diag(KP))) and np.allclose(KD, np.diag(np.diag(KD))):
        return error_ode_solution(t, e0, ed0, np.diag(KP), np.diag(KD))
    scale = max(1.0, float(np.abs(KP).max()), float(np.abs(KD).max()))
    if not (np.allclose(KP, KP.T) and np.allclose(KD, KD.T)
            and np.allclose(KP @ KD, KD @ KP, atol=1e-9 * scale * scale)):
        raise ValueError("error_ode_solution: K_P and K_D must be diagonal, or symmetric and commuting")
    _, V = np.linalg.eigh(KP + math.sqrt(2.0) * KD)  # a generic combination: diagonalises both
    a, ad = error_ode_solution(t, V.T @ e0, V.T @ ed0, np.diag(V.T @ KP @ V), np.diag(V.T @ KD @ V))
    return a @ V.T, ad @ V.T
