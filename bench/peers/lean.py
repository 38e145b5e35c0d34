"""The lean hand-written Pinocchio loop: the Python floor for this scenario.

One ``pin.rnea`` per control step for the law (τ = B v + C q̇ + g = RNEA(q, q̇, v), v = q̈_d + K_D ė + K_P e)
and RK4 on ``pin.aba``, with the reference computed inline. No checks, no saturation, no end stops
(the reference stays well inside the joint limits, where the stops are zero), no recording beyond
storing q_k in a preallocated array. Pinocchio 4's bindings return fresh arrays from rnea/aba, so no
copies are needed.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from bench.peers import BenchSpec, PeerRun


def available() -> tuple[bool, str]:
    return True, f"pinocchio {pin.__version__}"


class Peer:
    name = "lean"

    def __init__(self, model):
        self.model = model
        self.pin_model = model.pin_model.copy()
        self.data = self.pin_model.createData()

    # --- validation -----------------------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        return pin.crba(self.pin_model, self.data, q)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.pin_model, self.data, q)

    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return pin.rnea(self.pin_model, self.data, q, qd, qdd)

    # --- the benchmark --------------------------------------------------------------------------
    def run(self, spec: BenchSpec) -> PeerRun:
        m, d = self.pin_model, self.data
        rnea, aba, sin, cos = pin.rnea, pin.aba, np.sin, np.cos
        N, h = spec.steps, spec.dt
        off, A, w, KP, KD = spec.offset, spec.amplitude, spec.omega, spec.KP, spec.KD
        Aw, Aw2 = A * w, A * w * w
        h2, h6 = 0.5 * h, h / 6.0
        q, qd = spec.q0.copy(), spec.qd0.copy()
        Q = np.empty((N + 1, q.size))
        start = time.perf_counter()
        for k in range(N + 1):
            wt = w * (k * h)
            s, c = sin(wt), cos(wt)
            v = -Aw2 * s + KD * (Aw * c - qd) + KP * (off + A * s - q)
            tau = rnea(m, d, q, qd, v)
            Q[k] = q
            if k == N:
                break
            a1 = aba(m, d, q, qd, tau)
            v2 = qd + h2 * a1
            a2 = aba(m, d, q + h2 * qd, v2, tau)
            v3 = qd + h2 * a2
            a3 = aba(m, d, q + h2 * v2, v3, tau)
            v4 = qd + h * a3
            a4 = aba(m, d, q + h * v3, v4, tau)
            q = q + h6 * (qd + 2.0 * v2 + 2.0 * v3 + v4)
            qd = qd + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        wall = time.perf_counter() - start
        return PeerRun("lean", N, wall, Q, notes="1 rnea + RK4 on aba (4 aba) per step")
