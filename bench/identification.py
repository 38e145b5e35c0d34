"""Identification time for the shipped excitation bag (bench section 4): rpr-identify's work on the bag of
config/scenarios/identification_excitation.yaml, recorded in-process once, in its parts.

The parts are reading /joint_states, the whole identification (rpr_sim.tools.identify.identify: base
parameters, samples, regressor, the step-average correction, weighted least squares, the consistent
parameters) and the best of ``repeats`` runs of it. Measure on a quiet machine.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

SCENARIO = "identification_excitation"


def run(*, repeats: int = 2, work: Path | None = None) -> dict[str, Any]:
    """{"read_s", "identify_s" (the best of ``repeats``), "samples", "steps"}."""
    from rpr_sim.model import load_robot
    from rpr_sim.tools import core_loop, identify
    from rpr_sim.tools.scenario import load_scenario

    with tempfile.TemporaryDirectory(dir=work) as tmp:
        sc = load_scenario(SCENARIO)
        bag = Path(tmp) / "bag"
        core_loop.run(sc, bag)
        t0 = time.perf_counter()
        rec = identify.read_joint_states(bag)
        read_s = time.perf_counter() - t0
        model = load_robot("rpr")
        best, result = float("inf"), None
        for _ in range(max(repeats, 1)):
            t0 = time.perf_counter()
            result = identify.identify(model, rec)
            best = min(best, time.perf_counter() - t0)
    return {"read_s": read_s, "identify_s": best, "samples": result["samples"], "steps": sc.steps,
            "repeats": repeats, "condition_number": result["condition_number"]}
