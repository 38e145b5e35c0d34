"""The peers that the in-process core is compared with, on the same arm and the same scenario.

Each peer module (``lean``, ``drake``, ``rtb``) exposes ``available() -> (bool, reason)`` and a class
``Peer(model)`` with:

- ``mass_matrix(q)``, ``gravity(q)`` (g(q) = ∂U/∂q, the sign of eq 2.2) and ``rnea(q, qd, qdd)`` in
  the peer's own library, for :func:`validate` (the same robot as ours: B, g and RNEA within 1e-9);
- ``run(spec) -> PeerRun``: the benchmark scenario in the peer's idiom, timed over the loop only
  (building the model and the system is reported apart, as ``setup_time``).

The scenario numbers come from ``config/scenarios/bench_inverse_dynamics.yaml`` through
:class:`BenchSpec`, so every peer tracks the same reference with the same gains, period and horizon.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

TOLERANCE = 1e-9
PEERS = ("lean", "drake", "rtb")
TITLES = {"lean": "lean Pinocchio loop", "drake": "Drake", "rtb": "Robotics Toolbox (Python)"}


@dataclass(frozen=True)
class BenchSpec:
    """q_d(t) = offset + A sin(ω t) per joint, the joint inverse-dynamics gains, the clock."""

    q0: np.ndarray
    qd0: np.ndarray
    offset: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray  # rad/s
    KP: np.ndarray
    KD: np.ndarray
    dt: float  # control period = physics step (s)
    steps: int

    @classmethod
    def from_scenario(cls, sc) -> BenchSpec:
        ref = sc.references["joint"]
        if ref.get("type") != "sum_of_sines" or sc.scheme != "joint_inverse_dynamics":
            raise ValueError(f"{sc.name}: the peers implement a sum_of_sines joint reference under "
                             f"joint_inverse_dynamics, not {ref.get('type')} / {sc.scheme}")
        n = sc.q0.size

        def vec(value, default=None) -> np.ndarray:
            v = np.atleast_1d(np.asarray(default if value is None else value, dtype=float)).reshape(-1)
            return np.full(n, v[0]) if v.size == 1 else v

        if np.any(vec(ref.get("phase"), 0.0)):
            raise ValueError("the peers implement zero phases only")
        if sc.substeps != 1:
            raise ValueError("the peers step the physics once per control period")
        p = sc.controller_params
        return cls(q0=sc.q0.copy(), qd0=sc.qd0.copy(), offset=vec(ref["offset"]), amplitude=vec(ref["amplitude"]),
                   omega=2.0 * math.pi * vec(ref["frequency_hz"]), KP=vec(p.get("KP"), 100.0),
                   KD=vec(p.get("KD"), 20.0), dt=sc.dt, steps=sc.steps)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.sin(self.omega * t)
        c = np.cos(self.omega * t)
        return (self.offset + self.amplitude * s, self.amplitude * self.omega * c,
                -self.amplitude * self.omega * self.omega * s)

    def reference_table(self) -> np.ndarray:
        """q_d at t_k = k dt, k = 0..steps (rows)."""
        t = np.arange(self.steps + 1)[:, None] * self.dt
        return self.offset + self.amplitude * np.sin(self.omega * t)


@dataclass
class PeerRun:
    """One timed run: q_k for k = 0..steps, the loop's wall time, and what was measured how."""

    name: str
    steps: int
    wall_time: float  # the stepping loop only
    q: np.ndarray  # (steps + 1, n)
    setup_time: float = 0.0  # building the model / diagram / simulator (not in wall_time)
    notes: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.wall_time if self.wall_time > 0 else 0.0


def tracking_error(q: np.ndarray, q_d: np.ndarray) -> dict[str, Any]:
    """Per-joint max |q_d - q| and RMS over the run (rad, m, rad)."""
    e = np.asarray(q_d) - np.asarray(q)
    return {"max_abs": np.max(np.abs(e), axis=0).tolist(), "rms": np.sqrt(np.mean(e * e, axis=0)).tolist()}


def random_states(model, count: int, seed: int = 8) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(q, q̇, q̈) inside the joint limits, with velocities and accelerations of a few units."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        q = rng.uniform(model.lower, model.upper)
        out.append((q, rng.uniform(-3.0, 3.0, model.nq), rng.uniform(-10.0, 10.0, model.nq)))
    return out


def validate(peer, model, count: int = 20, seed: int = 8) -> dict[str, float]:
    """Max abs difference of the peer's B, g and RNEA from ours (RobotModel) at random states."""
    worst = {"B": 0.0, "g": 0.0, "rnea": 0.0}
    for q, qd, qdd in random_states(model, count, seed):
        worst["B"] = max(worst["B"], float(np.max(np.abs(peer.mass_matrix(q) - model.mass_matrix(q)))))
        worst["g"] = max(worst["g"], float(np.max(np.abs(peer.gravity(q) - model.gravity(q)))))
        worst["rnea"] = max(worst["rnea"], float(np.max(np.abs(peer.rnea(q, qd, qdd)
                                                                - model.inverse_dynamics(q, qd, qdd)))))
    return worst


def load_peer(name: str):
    """The peer module ``bench.peers.<name>``."""
    import importlib

    if name not in PEERS:
        raise ValueError(f"unknown peer '{name}' (known: {', '.join(PEERS)})")
    return importlib.import_module(f"bench.peers.{name}")
