"""Shared pieces of the fuzz tier: the profile in use, per-target counters, and the bounds every
target checks (time per example, peak Python allocation).

A target is a Hypothesis test decorated with :func:`target` (below ``@given``): each example it runs is
counted as an input, and each example that raises (the test's own assertion or an escaping exception)
as a failed one. conftest.py prints the table at the end of the session (``make fuzz``).
"""

from __future__ import annotations

import functools
import os
import time
import tracemalloc
from collections.abc import Callable
from typing import Any

#: "short" (make test: derandomised, a few examples per target) or "long" (make fuzz)
PROFILE = os.environ.get("RPR_FUZZ_PROFILE", "short")
LONG = PROFILE == "long"

#: name -> [inputs, failed inputs]
COUNTS: dict[str, list[int]] = {}


def examples(short: int, long: int) -> int:
    """max_examples of a target in the profile in use."""
    return long if LONG else short


def _internal(exc: BaseException) -> bool:
    """Hypothesis' own control flow (assume(), the end of a test case): neither an input nor a failure."""
    return type(exc).__module__.startswith("hypothesis")


def target(name: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Count the examples of a Hypothesis test under ``name``."""
    def wrap(fn: Callable[..., Any]) -> Callable[..., Any]:
        COUNTS.setdefault(name, [0, 0])

        @functools.wraps(fn)
        def run(*args: Any, **kwargs: Any) -> Any:
            row = COUNTS[name]
            try:
                out = fn(*args, **kwargs)
            except BaseException as exc:
                if not _internal(exc):
                    row[0] += 1
                    row[1] += 1
                raise
            row[0] += 1
            return out

        return run

    return wrap


#: seconds one example may take: generous (two shared cores), far below a hang
EXAMPLE_SECONDS = 5.0


def bounded(fn: Callable[[], Any], *, n_bytes: int, per_byte: float = 64.0, constant: int = 256 * 1024,
            seconds: float = EXAMPLE_SECONDS) -> tuple[str, Any]:
    """Run fn() once under tracemalloc: ("ok", value) or ("raised", exception). Asserts that it took
    less than ``seconds`` and that its peak Python allocation stayed under per_byte * n_bytes + constant
    (what a buffer of n_bytes warrants: the values it holds, a few copies, the parsing state)."""
    tracemalloc.start()
    tracemalloc.reset_peak()
    start = time.perf_counter()
    try:
        out: tuple[str, Any] = ("ok", fn())
    except Exception as exc:
        out = ("raised", exc)
    finally:
        elapsed = time.perf_counter() - start
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    limit = per_byte * n_bytes + constant
    assert peak <= limit, f"peak allocation {peak} bytes for a {n_bytes}-byte input (bound {limit:.0f})"
    assert elapsed < seconds, f"took {elapsed:.3f} s for a {n_bytes}-byte input (bound {seconds} s)"
    return out
