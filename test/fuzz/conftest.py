"""The fuzz tier (Hypothesis): profiles and the per-target table.

Two profiles: ``rpr-short`` (the default, run by ``make test``: derandomised, so every run draws the
same inputs; a few dozen examples per target) and ``rpr-long`` (``make fuzz``, RPR_FUZZ_PROFILE=long:
random, thousands of examples per pure target). No example database: the short profile replays the
same inputs anyway, and a failure of the long one prints its reproduction (``print_blob``).
"""

from __future__ import annotations

import fuzzkit
from hypothesis import HealthCheck, settings

_common = dict(deadline=None, database=None, print_blob=True,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                      HealthCheck.function_scoped_fixture])
settings.register_profile("rpr-short", derandomize=True, max_examples=40, **_common)
settings.register_profile("rpr-long", derandomize=False, max_examples=2000, **_common)
settings.load_profile("rpr-long" if fuzzkit.LONG else "rpr-short")


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    rows = [(name, n, bad) for name, (n, bad) in sorted(fuzzkit.COUNTS.items()) if n]
    if not rows:
        return
    tr = terminalreporter
    width = max(len(r[0]) for r in rows)
    tr.write_sep("=", f"fuzz targets (profile {fuzzkit.PROFILE})")
    tr.write_line(f"{'target':<{width}}  {'inputs':>8}  {'failed':>6}")
    for name, n, bad in rows:
        tr.write_line(f"{name:<{width}}  {n:>8}  {bad:>6}")
    total, failed = sum(r[1] for r in rows), sum(r[2] for r in rows)
    tr.write_line(f"{'total':<{width}}  {total:>8}  {failed:>6}")


def _node_tier_fixtures():
    """The node tier's `ros` fixture (test/nodes/conftest.py: a probe node in its own ROS_DOMAIN_ID,
    processes started through their entry points), for the parameter-services target."""
    import importlib.util
    import sys
    from pathlib import Path

    nodes = Path(__file__).resolve().parents[1] / "nodes"
    if str(nodes) not in sys.path:
        sys.path.insert(0, str(nodes))  # its conftest imports faultkit
    spec = importlib.util.spec_from_file_location("rpr_node_tier_conftest", nodes / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module.domain_id, module.ros


domain_id, ros = _node_tier_fixtures()
