"""Experiment metrics for the joint-space scenarios (see rpr_sim.experiments)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

EXPERIMENTS: dict[str, Callable[..., dict[str, Any]]] = {}
