"""Experiment-specific metrics: what a scenario's test asserts beyond the generic errors.

A scenario names one with ``metrics: {experiment: <name>, options: {...}}``. The function gets the
run's data (rpr_sim.tools.report.RunData), the scenario and the options, and returns a JSON-able dict that
rpr-report writes under ``"experiment"`` in metrics.json.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rpr_sim.tools.experiments import joint, task

EXPERIMENTS: dict[str, Callable[..., dict[str, Any]]] = {**joint.EXPERIMENTS, **task.EXPERIMENTS}


def compute(name: str, data: Any, scenario: Any, options: dict[str, Any]) -> dict[str, Any]:
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment '{name}' (known: {', '.join(sorted(EXPERIMENTS))})")
    return EXPERIMENTS[name](data, scenario, options)
