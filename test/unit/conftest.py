"""Under make mutate only: run the cheapest test modules first, so that a mutant dies in the first fast test
that catches it (mutmut runs the tests that reach the mutated function with -x, in no useful order; a
mutant of the integrator reaches every closed-loop test). The modules keep their own order inside, so
module fixtures are built once. Tests that call rclpy.init in the test process are left out under mutmut:
mutmut forks its workers from a process whose rcl is initialised already (its stats run), and rcl's init
deadlocks in such a child. Outside mutmut nothing changes."""

from __future__ import annotations

import json
import os
from pathlib import Path

#: mutmut's test durations: its workers run in mutants/, its own process in the project root
STATS = (Path("mutmut-stats.json"), Path("mutants") / "mutmut-stats.json")
#: rclpy.init in the test process (see the module doc); they check help texts and rcl's argument parsing
NOT_UNDER_MUTMUT = ("test/unit/test_help_examples.py",)


def pytest_collection_modifyitems(config, items) -> None:
    mutant = os.environ.get("MUTANT_UNDER_TEST", "")
    if not mutant or mutant in ("stats", "list_all_tests", "fail"):
        return
    left_out = [item for item in items if item.nodeid.startswith(NOT_UNDER_MUTMUT)]
    if left_out:
        config.hook.pytest_deselected(items=left_out)
        items[:] = [item for item in items if not item.nodeid.startswith(NOT_UNDER_MUTMUT)]
    stats = next((p for p in STATS if p.is_file()), None)
    if stats is None:
        return
    try:
        durations = json.loads(stats.read_text())["duration_by_test"]
    except (OSError, ValueError, KeyError):
        return
    cost: dict[str, float] = {}
    for item in items:
        module = item.nodeid.split("::", 1)[0]
        cost[module] = cost.get(module, 0.0) + float(durations.get(item.nodeid, 1.0))
    items.sort(key=lambda item: cost[item.nodeid.split("::", 1)[0]])  # stable: each module's own order
