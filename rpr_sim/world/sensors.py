"""The arm's sensors: what the plant publishes is measured, never its state (pure, no rclpy).

A real arm reports its joints through encoders and its torques and end-effector wrench through
sensors with noise. With a scenario's ``sensors:`` section the plant publishes, at every step k,

    q_m   = Q(q + σ_q ∘ z_q)        Q(x)_i = r_i · round(x_i / r_i)   (encoder of resolution r_i; r_i = 0: none)
    q̇_m   = q̇ + σ_q̇ ∘ z_q̇
    τ_m   = τ + σ_τ ∘ z_τ            (the effort of /joint_states: the torque applied over the last step)
    h_e,m = h_e + [σ_f; σ_μ] ∘ z_h   (/ee_wrench, the F/T sensor)

with z ~ N(0, 1) drawn from one numpy Generator (PCG64) seeded with ``seed``: 3n + 6 standard normals
a step, in the order z_q, z_q̇, z_τ, z_h, one draw per step from k = 0 on (a channel whose σ is zero
draws too, so that turning one channel off leaves the others' noise as it was). The plant measures
each step once, when it reaches it, so a state sent again is the same measurement, and the node graph
and core_loop, which step the same Plant, publish the same bits. The plant integrates, and the safe
hold reads, the true state; /ee_pose and /ee_twist stay the true pose and twist (the environment's
contact acts on the arm itself, not on a reading of it).

Presets live in config/sensors/<name>.yaml (``default``: docs/sensors.md); a scenario writes
``sensors: {preset: default, seed: 3}`` and may override any key of the preset.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rpr_sim.model.config import ConfigError, Section, load_yaml, resolve

#: the keys of a sensors mapping besides ``preset``, each with its unit (n per-joint values, or 3)
PER_JOINT = ("position_std", "velocity_std", "effort_std", "encoder_resolution")
CARTESIAN = ("force_std", "torque_std")
KEYS = ("seed", *PER_JOINT, *CARTESIAN)
#: the largest seed (numpy takes any non-negative integer; a ROS integer parameter holds int64)
MAX_SEED = 2**63 - 1


class SensorError(ValueError):
    """A bad sensor value; ``key`` names it (a key of KEYS), the message says what was expected."""

    def __init__(self, key: str, message: str):
        self.key, self.message = key, message
        super().__init__(f"{key}: {message}")


@dataclass(frozen=True)
class SensorSpec:
    """The noise of each channel (standard deviations, in the joint's or the axis' unit), the encoders'
    resolutions (0: continuous) and the seed. ``preset`` names the preset it came from, if any."""

    seed: int
    position_std: tuple[float, ...]  # rad or m, per joint
    velocity_std: tuple[float, ...]  # rad/s or m/s, per joint
    effort_std: tuple[float, ...]  # N m or N, per joint
    encoder_resolution: tuple[float, ...]  # rad or m per count, per joint; 0 = not quantised
    force_std: tuple[float, float, float]  # N, base axes
    torque_std: tuple[float, float, float]  # N m, base axes
    preset: str = ""

    @property
    def n(self) -> int:
        return len(self.position_std)

    @property
    def enabled(self) -> bool:
        """Whether any reading differs from the state (all zero: the plant publishes its state as it is)."""
        return any(any(getattr(self, key)) for key in (*PER_JOINT, *CARTESIAN))

    def as_dict(self) -> dict[str, object]:
        """The keys of a sensors mapping (what a scenario or a preset file writes), as plain data."""
        return {"seed": self.seed, **{key: list(getattr(self, key)) for key in (*PER_JOINT, *CARTESIAN)}}

    @classmethod
    def create(cls, n: int, *, seed: int = 0, preset: str = "", **values: object) -> SensorSpec:
        """A spec from plain values: per-joint keys take n numbers (or one, the same on every joint), the
        F/T keys 3 (or one). Raises SensorError naming the key. A missing key is zero."""
        unknown = sorted(set(values) - set(PER_JOINT) - set(CARTESIAN))
        if unknown:
            raise SensorError(unknown[0], f"unknown sensor key (known: {', '.join(KEYS)})")
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= int(seed) <= MAX_SEED:
            raise SensorError("seed", f"expected an integer in [0, 2**63 - 1], got {seed!r}")
        out: dict[str, tuple[float, ...]] = {}
        for key in (*PER_JOINT, *CARTESIAN):
            size = n if key in PER_JOINT else 3
            raw = values.get(key, 0.0)
            try:
                arr = np.array(raw, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise SensorError(key, f"expected {size} numbers, got {raw!r}") from None
            if arr.size == 1:
                arr = np.full(size, arr[0])
            if arr.size != size:
                raise SensorError(key, f"expected {size} numbers (or one for all), got {arr.size}")
            if not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise SensorError(key, f"expected finite numbers >= 0, got {arr.tolist()}")
            out[key] = tuple(float(x) for x in arr)
        return cls(seed=int(seed), preset=preset, **out)  # type: ignore[arg-type]


def sensors_from_config(s: Section, n: int) -> SensorSpec:
    """A scenario's ``sensors:`` mapping: ``preset`` (a name in config/sensors, or a path), then any key
    of KEYS, which overrides the preset's. Raises ConfigError naming the file and the key: a preset's
    own keys are checked in the preset's file."""
    values: dict[str, object] = {}
    preset = ""
    if s.has("preset"):
        preset = s.string("preset")
        try:
            path = resolve(preset, "sensors")
        except ConfigError as exc:
            raise s.error("preset", str(exc)) from None
        values.update(_read(Section(load_yaml(path), file=path), n, preset_file=True))
    values.update(_read(s, n, preset_file=False))
    seed = int(values.pop("seed", 0))  # type: ignore[call-overload]
    return SensorSpec.create(n, seed=seed, preset=preset, **values)


def load_preset(name_or_path: str | os.PathLike, n: int) -> SensorSpec:
    """A preset of config/sensors (e.g. ``load_preset("default", 3).effort_std``), validated."""
    path = resolve(name_or_path, "sensors")
    spec = _read(Section(load_yaml(path), file=path), n, preset_file=True)
    seed = int(spec.pop("seed", 0))  # type: ignore[call-overload]
    return SensorSpec.create(n, seed=seed, preset=Path(path).stem, **spec)


def _read(s: Section, n: int, *, preset_file: bool) -> dict[str, object]:
    """The keys of one sensors mapping that are present, validated with their file and key."""
    out: dict[str, object] = {}
    if preset_file:
        s.string("description", "")
    if s.has("seed"):
        out["seed"] = s.integer("seed", min=0, max=MAX_SEED)
    for key in PER_JOINT:
        if s.has(key):
            out[key] = s.vector(key, length=n, min=0.0)
    for key in CARTESIAN:
        if s.has(key):
            out[key] = s.vector(key, length=3, min=0.0)
    s.done()
    return out


class Sensors:
    """One run's sensors: ``measure`` turns the state of one step into its readings, drawing that step's
    noise (call it once a step, in step order)."""

    def __init__(self, spec: SensorSpec):
        self.spec = spec
        n = self.n = spec.n
        self.rng = np.random.Generator(np.random.PCG64(spec.seed))
        # σ of the 3n + 6 readings, in the stream's order: q, q̇, τ, h_e
        self.sigma = np.concatenate([spec.position_std, spec.velocity_std, spec.effort_std, spec.force_std,
                                     spec.torque_std])
        self._encoders = [(i, r) for i, r in enumerate(spec.encoder_resolution) if r > 0]
        self._draws = 3 * n + 6

    def measure(self, q: np.ndarray, qd: np.ndarray, effort: np.ndarray,
                wrench: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q_m, q̇_m, τ_m, h_e,m) of one step (the module's equations), new arrays; the inputs are not
        modified. A channel of σ = 0 reads its value (x + 0·z = x; only a −0.0 may read +0.0)."""
        n = self.n
        x = np.concatenate((q, qd, effort, wrench))
        x += self.sigma * self.rng.standard_normal(self._draws)
        if self._encoders:
            for i, r in self._encoders:  # Python's round() is numpy's rint: half to even, exact
                x[i] = r * round(float(x[i]) / r)
        return x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:]
