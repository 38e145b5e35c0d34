"""Wake-up cost between two processes: a pipe ping-pong with both on one CPU, and on two CPUs.

    python -m bench.wakeup                 # 20,000 round trips each way

This is why ``rpr-run --placement auto`` keeps the lockstep plant-controller chain on one CPU (README, Time):
on a VM, waking a process on another CPU can cost ten times more than waking one on the same CPU.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any


def ping_pong(parent_cpu: int, child_cpu: int, round_trips: int = 20_000) -> dict[str, float]:
    """Wall µs per round trip, and the parent's CPU µs per round trip."""
    r1, w1 = os.pipe()
    r2, w2 = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child answers every byte
        try:
            os.sched_setaffinity(0, {child_cpu})
            for _ in range(round_trips):
                os.read(r1, 1)
                os.write(w2, b"x")
        finally:
            os._exit(0)
    try:
        os.sched_setaffinity(0, {parent_cpu})
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(round_trips):
            os.write(w1, b"x")
            os.read(r2, 1)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        os.waitpid(pid, 0)
        for fd in (r1, w1, r2, w2):
            os.close(fd)
    return {"round_trip_us": 1e6 * wall / round_trips, "parent_cpu_us": 1e6 * cpu / round_trips}


def measure(round_trips: int = 20_000) -> dict[str, Any]:
    """Same CPU and across CPUs, side by side (interleaved, twice each; the faster of each pair)."""
    if not hasattr(os, "sched_setaffinity") or not hasattr(os, "fork"):
        return {"error": "needs Linux (sched_setaffinity, fork)"}
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return {"error": "needs two CPUs"}
    before = os.sched_getaffinity(0)
    try:
        same, across = [], []
        for _ in range(2):
            same.append(ping_pong(cpus[-1], cpus[-1], round_trips))
            across.append(ping_pong(cpus[-1], cpus[0], round_trips))
    finally:
        os.sched_setaffinity(0, before)
    return {"same_cpu": _fastest(same), "across_cpus": _fastest(across), "round_trips": round_trips}


def _fastest(runs: list[dict[str, float]]) -> dict[str, float]:
    return min(runs, key=lambda r: r["round_trip_us"])


def main() -> int:
    r = measure()
    if "error" in r:
        print(f"bench.wakeup: {r['error']}", file=sys.stderr)
        return 1
    s, a = r["same_cpu"], r["across_cpus"]
    print(f"pipe ping-pong, {r['round_trips']:,} round trips: same CPU {s['round_trip_us']:.1f} us "
          f"(parent CPU {s['parent_cpu_us']:.1f} us); across CPUs {a['round_trip_us']:.1f} us "
          f"(parent CPU {a['parent_cpu_us']:.1f} us); {a['round_trip_us'] / s['round_trip_us']:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
