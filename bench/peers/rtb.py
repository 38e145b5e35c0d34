"""Robotics Toolbox for Python: a DHRobot with the arm's standard DH table and inertias, its own
``rne`` for the law (τ = RNE(q, q̇, v)) and RK4 on its own ``accel`` (forward dynamics) at 1 kHz.

RTB's link frame i is the distal DH frame (after A_i); our Pinocchio body i is the joint frame before
the row's fixed part F_i = Rz(θ0) Tz(d0) Tx(a) Rx(α), so each COM and inertia is moved by F_i⁻¹.
Leading fixed DH rows become the robot's base transform.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from bench.peers import BenchSpec, PeerRun


def available() -> tuple[bool, str]:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import roboticstoolbox as rtb
    except Exception as exc:
        return False, f"roboticstoolbox cannot be imported here ({type(exc).__name__}: {str(exc).splitlines()[0]})"
    return True, f"roboticstoolbox-python {getattr(rtb, '__version__', '?')}"


def build_robot(model):
    """A DHRobot equal to RobotModel (kinematics from the DH rows, dynamics from the Pinocchio inertias)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import roboticstoolbox as rtb
        from spatialmath import SE3

    desc = model.description
    if desc.kind != "dh":
        raise ValueError(f"robot '{model.name}' has no DH table")
    base = np.eye(4)
    links = []
    pm = model.pin_model
    for row in desc.dh:
        F = row.fixed_transform()
        if row.joint == "fixed":
            if links:
                raise ValueError("a fixed DH row after a joint has no DHRobot equivalent")
            base = base @ F.homogeneous
            continue
        k = len(links) + 1  # Pinocchio joint/body index
        inertia = pm.inertias[k]
        R, p = np.asarray(F.rotation), np.asarray(F.translation)
        r = R.T @ (np.asarray(inertia.lever) - p)  # COM in the distal (RTB) frame
        I = R.T @ np.asarray(inertia.inertia) @ R  # central inertia in that frame
        dyn = {"m": float(inertia.mass), "r": r, "I": I, "Jm": 0.0, "B": 0.0, "Tc": [0.0, 0.0], "G": 1.0}
        if row.joint == "revolute":
            links.append(rtb.RevoluteDH(d=row.d, a=row.a, alpha=row.alpha, offset=row.theta, **dyn))
        else:
            links.append(rtb.PrismaticDH(theta=row.theta, a=row.a, alpha=row.alpha, offset=row.d, **dyn))
    robot = rtb.DHRobot(links, name=model.name, base=SE3(base, check=False))
    robot.gravity = np.asarray(model.gravity_vector, dtype=float)
    return robot


class Peer:
    name = "rtb"

    def __init__(self, model):
        self.model = model
        self.robot = build_robot(model)

    # --- validation -----------------------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(self.robot.inertia(q))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(self.robot.gravload(q)).reshape(-1)

    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return np.asarray(self.robot.rne(q, qd, qdd)).reshape(-1)

    # --- the benchmark --------------------------------------------------------------------------
    def run(self, spec: BenchSpec) -> PeerRun:
        robot = self.robot
        rne, accel = robot.rne, robot.accel
        N, h = spec.steps, spec.dt
        h2, h6 = 0.5 * h, h / 6.0
        q, qd = spec.q0.copy(), spec.qd0.copy()
        Q = np.empty((N + 1, q.size))
        KP, KD = spec.KP, spec.KD
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            start = time.perf_counter()
            for k in range(N + 1):
                q_d, qd_d, qdd_d = spec.reference(k * h)
                v = qdd_d + KD * (qd_d - qd) + KP * (q_d - q)
                tau = np.asarray(rne(q, qd, v)).reshape(-1)
                Q[k] = q
                if k == N:
                    break
                a1 = accel(q, qd, tau)
                v2 = qd + h2 * a1
                a2 = accel(q + h2 * qd, v2, tau)
                v3 = qd + h2 * a2
                a3 = accel(q + h2 * v2, v3, tau)
                v4 = qd + h * a3
                a4 = accel(q + h * v3, v4, tau)
                q = q + h6 * (qd + 2.0 * v2 + 2.0 * v3 + v4)
                qd = qd + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            wall = time.perf_counter() - start
        return PeerRun("rtb", N, wall, Q, notes="DHRobot.rne for the law + RK4 on DHRobot.accel (4 per step)")
