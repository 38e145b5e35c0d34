"""The plant's step cost with the sensors on (the default preset) and off (bench section 4).

One step is what the plant node and core_loop do once a control period: ``Plant.apply`` (saturation,
one RK4 step, and with sensors the next step's readings: 3n + 6 normals, noise and encoder rounding)
then ``Plant.outputs()``. Each variant is timed as the best of interleaved windows of steps under a
constant torque that holds the arm near its start (a microbenchmark: on a shared machine the minimum
over short windows is the least disturbed figure; measure on a quiet machine).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from rpr_sim.world.plant import Plant
from rpr_sim.world.sensors import load_preset


def _window_us(plant: Plant, tau: np.ndarray, steps: int) -> float:
    t0 = time.perf_counter()
    for _ in range(steps):
        plant.apply(tau)
        plant.outputs()
    return (time.perf_counter() - t0) / steps * 1e6


def run(model, *, steps: int = 500, windows: int = 15, seed: int = 1) -> dict[str, Any]:
    """{"off_us", "on_us", "ratio", "added_us"}: the best window's cost per step of each variant."""
    q0 = 0.5 * (model.lower + model.upper)
    tau = model.gravity(q0)  # gravity compensation: the arm stays where it is, whatever the horizon
    spec = load_preset("default", model.nq)
    spec = type(spec).create(model.nq, seed=seed, **{k: v for k, v in spec.as_dict().items() if k != "seed"})
    best = {"off": float("inf"), "on": float("inf")}
    for w in range(windows):
        for name in (("off", "on") if w % 2 == 0 else ("on", "off")):  # interleaved, the order alternating
            plant = Plant(model, q0, np.zeros(model.nq), dt=0.001, sensors=spec if name == "on" else None)
            best[name] = min(best[name], _window_us(plant, tau, steps))
    return {"off_us": best["off"], "on_us": best["on"], "ratio": best["on"] / best["off"],
            "added_us": best["on"] - best["off"], "steps_per_window": steps, "windows": windows}
