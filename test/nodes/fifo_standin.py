"""A stand-in for a node under SCHED_FIFO that stops making progress (test_fifo_fallback.py).

    python fifo_standin.py SPIN [--stall-timeout S] [--work S] [--wait-fifo S] [--scope SCOPE] [--dds-threads]

It waits (up to ``--wait-fifo`` s) until rpr-run's placement, set from outside, has put it under SCHED_FIFO, arms
rpr_sim.nodes.realtime.FifoGuard as run_node does (narrow, arm, progress after each unit of work),
works for ``--work`` s, prints one JSON line ``{"armed": ..., "threads": [...]}``, and then, by SPIN:

- ``main``: its control thread spins in Python (the GIL given up every switch interval), no progress;
- ``dds``: a second thread, created by the control thread (so under SCHED_FIFO at its priority, as a
  Fast DDS thread), spins in C without the GIL (zlib), while the control thread keeps working.

``--dds-threads``: before the guard narrows, two idle threads named as Fast DDS names its shared-memory
receive thread (``dds.shm.4242``) and its writer thread (``dds.asyn.0.0``), both under SCHED_OTHER (so
the guard must raise the receive thread itself). ``--scope``: the guard's (default ``thread``).

The watchdog's line, then a JSON line of every thread's policy, go to stdout. SIGINT is ignored: the
stop must SIGKILL it. Without SCHED_FIFO (refused) the guard does not arm, and it spins all the same.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
import zlib

from rpr_sim.nodes.realtime import FifoGuard, thread_policies


def idle_named(name: str, named: threading.Event) -> None:
    """Name this thread (its comm), leave SCHED_FIFO if it inherited it, and sleep for good."""
    with open(f"/proc/self/task/{threading.get_native_id()}/comm", "w") as f:
        f.write(name)
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    named.set()
    threading.Event().wait()


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("spin", choices=("main", "dds"))
    p.add_argument("--stall-timeout", type=float, default=0.5)
    p.add_argument("--work", type=float, default=0.5)
    p.add_argument("--wait-fifo", type=float, default=5.0, help="how long to wait for the placement")
    p.add_argument("--scope", default="thread")
    p.add_argument("--dds-threads", action="store_true")
    a = p.parse_args()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a node whose handler cannot run

    def say(line: str) -> None:
        print(line, flush=True)
        print(json.dumps({"after": thread_policies()}), flush=True)

    deadline = time.monotonic() + a.wait_fifo
    while os.sched_getscheduler(0) != os.SCHED_FIFO and time.monotonic() < deadline:
        time.sleep(0.01)  # placed from outside right after the start, as rpr-run does
    if a.dds_threads:
        for name in ("dds.shm.4242", "dds.asyn.0.0"):
            named = threading.Event()
            threading.Thread(target=idle_named, args=(name, named), daemon=True).start()
            named.wait(5.0)
    guard = FifoGuard("fifo_standin", a.stall_timeout, scope=a.scope, log=say)
    guard.narrow()
    armed = guard.arm()
    end = time.monotonic() + a.work
    while time.monotonic() < end:
        time.sleep(0.01)
        guard.progress()
    print(json.dumps({"armed": armed, "guard": guard.summary(), "threads": thread_policies()}), flush=True)
    if a.spin == "main":
        while True:  # no progress, under SCHED_FIFO until the watchdog moves it
            pass
    block = os.urandom(1 << 20)

    def spin_in_c() -> None:
        while True:
            zlib.compress(block, 1)  # zlib gives up the GIL while it works

    spinner_thread = threading.Thread(target=spin_in_c, name="dds.standin", daemon=True)
    spinner_thread.start()
    spinner_done = False
    while True:  # the control thread keeps working: progress, and a line when the spinner is demoted
        time.sleep(0.01)
        guard.progress()
        spinner = [t for t in thread_policies() if t["tid"] == spinner_thread.native_id]
        if spinner and spinner[0]["policy"] == "other":
            print(json.dumps({"spinner_demoted": spinner[0], "guard": guard.summary(),
                              "threads": thread_policies()}), flush=True)
            spinner_done = True
            break
    while spinner_done:
        time.sleep(0.05)
        guard.progress()


if __name__ == "__main__":
    sys.exit(main())
