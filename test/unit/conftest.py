"""Under make mutate only: run the cheapest test modules first, so that a mutant dies in the first fast test
that catches it (mutmut runs the tests that reach the mutated function with -x, in no useful order; a
mutant of the integrator reaches every closed-loop test). The modules keep their own order inside, so
module fixtures are built once. Outside mutmut nothing changes."""

from __future__ import annotations

import json
import os
from pathlib import Path

STATS = Path("mutants") / "mutmut-stats.json"  # mutmut runs from the project root


def pytest_collection_modifyitems(config, items) -> None:
    mutant = os.environ.get("MUTANT_UNDER_TEST", "")
    if not mutant or mutant in ("stats", "list_all_tests", "fail") or not STATS.is_file():
        return
    try:
        durations = json.loads(STATS.read_text())["duration_by_test"]
    except (OSError, ValueError, KeyError):
        return
    cost: dict[str, float] = {}
    for item in items:
        module = item.nodeid.split("::", 1)[0]
        cost[module] = cost.get(module, 0.0) + float(durations.get(item.nodeid, 1.0))
    items.sort(key=lambda item: cost[item.nodeid.split("::", 1)[0]])  # stable: each module's own order
