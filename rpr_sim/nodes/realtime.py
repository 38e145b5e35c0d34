"""SCHED_FIFO that cannot starve itself (Linux): only the control step's threads under it, and a fallback.

rpr-run places a realtime process from outside (``rpr_sim.tools.runner.place_process``): affinity and
SCHED_FIFO on every thread, and threads created later inherit them, Fast DDS's too. A Fast DDS thread
under SCHED_FIFO that spins (seen: the plant's ``dds.asyn.0.0`` at FIFO 50, 15 minutes) then starves
every thread of its CPU at its priority or below: the node's own Python thread, its timers, its
watchdog, its SIGINT handler, and the lower-priority processes on that CPU, which cannot even die of a
SIGKILL. So, as ros2_control does for its update loop:

- ``FifoGuard.narrow`` (from ``run_node``, once the node exists, so its DDS threads too) and ``arm``
  (once it is live): where the calling thread, the one that spins the executor and so runs every
  control step, is under SCHED_FIFO, every thread of the process but the control step's goes back to
  SCHED_OTHER (``demote_fifo``), and again at each check of the watchdog (a thread created later
  inherits FIFO from its creator). The control step's threads keep it: the calling thread, the
  executor's own (the EventsExecutor's timers thread, started at its first spin, times the plant's
  tick), and the Fast DDS threads that take the step's messages off shared memory and wake the
  executor (``RECEIVE_THREAD``, ``dds.shm.<port>``). Their writer, event and UDP threads
  (``dds.asyn.0.0`` is the one that spun) go to SCHED_OTHER.
  ``FIFO_SCOPE_ENV=thread`` keeps only the first two; ``process`` the whole process (rpr-run's lockstep
  environment, whose rate was measured that way). The watchdog is armed in every scope.
- the **progress watchdog**: a thread at one FIFO priority above the control thread, asleep but for a
  check every ``check_period`` s, reads a counter the control thread bumps (``progress``, after each
  spin slice: at least every 0.1 s while that thread gets the CPU, idle or not). Unchanged for
  ``stall_timeout`` s, it moves every SCHED_FIFO thread of the process to SCHED_OTHER, logs one line
  and counts it (``fallbacks``); the process then competes like any other and can stop.
  The watchdog is a Python thread and needs the GIL: a spinning C thread (DDS) does not hold it, and a
  spinning Python thread gives it up every switch interval (5 ms); a C call that spins holding the
  GIL would stop the watchdog too, and then rpr-run's stop (SIGINT, demote from outside, SIGKILL) ends it.

No rclpy here: a stand-in process (test/nodes/test_fifo_fallback.py) uses the same code.
"""

from __future__ import annotations

import os
import re
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

#: "step" (the default): the control step's threads under SCHED_FIFO (the control thread, the executor's,
#: and the shared-memory receive threads); "thread": the first two only; "process": every thread as
#: placed from outside. The watchdog is armed in every scope.
FIFO_SCOPE_ENV = "RPR_ARM_FIFO_SCOPE"
FIFO_SCOPES = ("step", "thread", "process")
DEFAULT_FIFO_SCOPE = "step"
#: a Fast DDS shared-memory listener, named after its port (not its watchdog, dds.shm.wdog): it takes
#: each message off shared memory and wakes the executor, so its wake-up is in every command's latency
RECEIVE_THREAD = re.compile(r"dds\.shm\.\d+")



def fifo_scope(env: Mapping[str, str] | None = None, default: str = DEFAULT_FIFO_SCOPE) -> str:
    """RPR_ARM_FIFO_SCOPE in ``env`` (default os.environ), or ``default`` where it is unset or empty;
    ValueError for any other value."""
    value = (os.environ if env is None else env).get(FIFO_SCOPE_ENV) or default
    if value not in FIFO_SCOPES:
        raise ValueError(f"expected one of {', '.join(FIFO_SCOPES)}, got {value!r}")
    return value


_POLICY_NAMES = {getattr(os, n): n[len("SCHED_"):].lower() for n in ("SCHED_OTHER", "SCHED_BATCH", "SCHED_IDLE",
                                                                      "SCHED_FIFO", "SCHED_RR") if hasattr(os, n)}
_REALTIME = {getattr(os, n) for n in ("SCHED_FIFO", "SCHED_RR") if hasattr(os, n)}


def policy_name(policy: int) -> str:
    return _POLICY_NAMES.get(policy, "?")


def thread_ids(pid: int | str = "self") -> list[int]:
    """The thread ids of a process (``/proc/<pid>/task``), the main thread first; [] where it is gone."""
    try:
        tids = sorted(int(t) for t in os.listdir(f"/proc/{pid}/task") if t.isdigit())
    except OSError:
        return []
    main = os.getpid() if pid == "self" else int(pid)
    return sorted(tids, key=lambda t: t != main)


def thread_name(tid: int, pid: int | str = "self") -> str:
    """A thread's name (comm); OSError where it has ended."""
    return Path(f"/proc/{pid}/task/{tid}/comm").read_text().strip()


def receive_threads(pid: int | str = "self") -> set[int]:
    """The tids of a process's Fast DDS shared-memory receive threads (RECEIVE_THREAD)."""
    out = set()
    for tid in thread_ids(pid):
        try:
            if RECEIVE_THREAD.fullmatch(thread_name(tid, pid)):
                out.add(tid)
        except OSError:  # it ended meanwhile
            pass
    return out


def thread_policies(pid: int | str = "self") -> list[dict[str, Any]]:
    """Each thread of a process: tid, name (comm), policy and its priority (Linux)."""
    out = []
    for tid in thread_ids(pid):
        try:
            policy = os.sched_getscheduler(tid)
            prio = os.sched_getparam(tid).sched_priority
            name = thread_name(tid, pid)
        except OSError:  # it ended meanwhile
            continue
        out.append({"tid": tid, "name": name, "policy": policy_name(policy), "priority": prio})
    return out


def demote_fifo(pid: int | str = "self", keep: Iterable[int] = ()) -> list[int]:
    """Every SCHED_FIFO (or SCHED_RR) thread of a process but ``keep`` to SCHED_OTHER; the tids moved.
    Lowering a thread of one's own user needs no privilege."""
    if not hasattr(os, "sched_setscheduler"):
        return []
    keep = set(keep)
    moved = []
    for tid in thread_ids(pid):
        if tid in keep:
            continue
        try:
            if os.sched_getscheduler(tid) in _REALTIME:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                moved.append(tid)
        except OSError:  # it ended meanwhile, or it is not ours
            pass
    return moved


def _policy_of(tid: int) -> int | None:
    try:
        return os.sched_getscheduler(tid)
    except OSError:
        return None


class FifoGuard:
    """The control thread's SCHED_FIFO, narrowed to it, and its progress watchdog (module docstring).

    ``arm`` from the control thread; ``progress`` from it after each unit of work; ``disarm`` before
    the shutdown (which may wait seconds for acknowledgements); ``summary`` for the node's summary."""

    def __init__(self, prog: str, stall_timeout: float = 1.0, scope: str | None = None,
                 log: Callable[[str], None] | None = None):
        try:
            scope = fifo_scope() if scope is None else fifo_scope({FIFO_SCOPE_ENV: scope})
        except ValueError as exc:
            raise ValueError(f"{FIFO_SCOPE_ENV}: {exc}") from None
        self.prog, self.stall_timeout, self.scope = prog, float(stall_timeout), scope
        self.log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self.check_period = min(0.25, self.stall_timeout / 4)
        self.counter = 0
        self.armed = False
        self.control_tid: int | None = None
        self.priority = 0
        self.watchdog_priority: int | None = None
        self.watchdog_tid: int | None = None
        self.demoted: list[int] = []  # threads moved to SCHED_OTHER by the narrowing
        self.executor_tids: set[int] = set()  # the executor's own threads: SCHED_FIFO with the control thread
        self.receive_tids: set[int] = set()  # scope "step": the receive threads, which keep SCHED_FIFO too
        self._before: set[int] | None = None  # the threads at narrow()
        self.fallbacks = 0
        self.fallback_line: str | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def arm(self) -> bool:
        """From the control thread. False (nothing armed) unless that thread is under SCHED_FIFO."""
        if not hasattr(os, "SCHED_FIFO") or os.sched_getscheduler(0) != os.SCHED_FIFO:
            return False
        self.control_tid = threading.get_native_id()
        self.priority = os.sched_getparam(0).sched_priority
        if self._before is not None:  # the executor's threads, started since narrow(), stay with it
            self.executor_tids = {t for t in set(thread_ids()) - self._before
                                  if _policy_of(t) == os.SCHED_FIFO}
        self._narrow()
        self.armed = True
        started = threading.Event()
        self._thread = threading.Thread(target=self._watch, args=(started,), name="rpr_fifo_watchdog", daemon=True)
        self._thread.start()  # created by the control thread: SCHED_FIFO at its priority, raised in _watch
        started.wait(1.0)
        return True

    def narrow(self) -> None:
        """From the control thread, once the node exists (its DDS threads with it) and before its
        executor first spins: under SCHED_FIFO, with scope "step" or "thread", every thread but the
        control step's to SCHED_OTHER.
        The threads that appear from here to ``arm`` are the executor's own (the EventsExecutor starts
        its timers thread at its first spin with a timer, which times the plant's tick): they keep
        SCHED_FIFO. So ``arm`` comes after the first spin slice of the node's main loop."""
        if hasattr(os, "SCHED_FIFO") and os.sched_getscheduler(0) == os.SCHED_FIFO:
            self.control_tid = threading.get_native_id()
            self.priority = os.sched_getparam(0).sched_priority
            self._narrow()
            self._before = set(thread_ids())

    def progress(self) -> None:
        self.counter += 1

    def disarm(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)

    def _narrow(self) -> None:
        if self.scope == "process":
            return
        keep = {self.control_tid, *self.executor_tids} | ({self.watchdog_tid} if self.watchdog_tid else set())
        if self.scope == "step":  # at the control thread's priority, once each (as placed, or not inherited)
            for tid in receive_threads() - self.receive_tids:
                try:
                    os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(self.priority))
                    self.receive_tids.add(tid)
                except OSError:  # it ended meanwhile; or refused: then it goes to SCHED_OTHER with the rest
                    pass
            keep |= self.receive_tids
        self.demoted += demote_fifo(keep=keep)

    def _watch(self, started: threading.Event) -> None:
        self.watchdog_tid = threading.get_native_id()
        try:  # above the control thread, so that no thread at its priority can starve the watchdog
            prio = min(self.priority + 1, os.sched_get_priority_max(os.SCHED_FIFO))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
        except OSError:  # an RLIMIT_RTPRIO at the control thread's priority: the same priority, noted
            pass
        self.watchdog_priority = os.sched_getparam(0).sched_priority
        started.set()
        seen, since = self.counter, time.monotonic()
        while not self._stop.wait(self.check_period):
            self._narrow()  # first: a new thread at the control thread's priority may be what starves it
            now = time.monotonic()
            if self.counter != seen:
                seen, since = self.counter, now
            elif now - since >= self.stall_timeout:
                self._fall_back(now - since)
                return

    def _fall_back(self, stalled: float) -> None:
        moved = demote_fifo(keep={self.watchdog_tid})
        self.fallbacks += 1
        self.fallback_line = (f"{self.prog}: realtime fallback: no progress for {stalled:.2f} s "
                              f"(realtime_stall_timeout {self.stall_timeout:g} s) under SCHED_FIFO "
                              f"{self.priority}: {len(moved)} SCHED_FIFO thread(s) moved to SCHED_OTHER")
        demote_fifo(keep=())  # the watchdog itself last
        self.armed = False
        self.log(self.fallback_line)

    def summary(self) -> dict[str, Any]:
        return {"fifo": self.control_tid is not None, "scope": self.scope, "priority": self.priority,
                "control_tid": self.control_tid, "executor_tids": sorted(self.executor_tids),
                "receive_tids": sorted(self.receive_tids),
                "watchdog_priority": self.watchdog_priority,
                "stall_timeout": self.stall_timeout, "demoted_threads": len(set(self.demoted)),
                "fallbacks": self.fallbacks, "fallback": self.fallback_line}
