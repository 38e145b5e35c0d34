"""The process contract of every rpr_arm executable: its exit codes (the runner reads them), the
signals that stop it cleanly, and the stop of a node whose runner died.

  0    success
  1    the run failed (a peer died, the simulation diverged, an assertion on the run failed)
  2    bad input: a command-line argument, a config file, or a parameter
  128 + the signal: stopped by SIGINT (130, Ctrl-C), SIGTERM (143: timeout, docker stop, systemd, CI)
       or SIGHUP (129: the terminal closed), after the same clean stop as Ctrl-C
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import time

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
#: the signals every rpr_arm process answers with a clean stop
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: set by rpr-run for the nodes it starts: its pid. A node then stops (SIGTERM) when that process dies.
PARENT_PID_ENV = "RPR_ARM_PARENT_PID"
_PR_SET_PDEATHSIG = 1

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "PARENT_PID_ENV", "STOP_SIGNALS",
           "die_with", "exit_code_of", "process_start", "signal_name", "stop_with_parent"]


def process_start() -> float:
    """time.monotonic() when this process started (to the kernel's clock tick, 10 ms)."""
    with open("/proc/self/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    started = int(fields[19]) / os.sysconf("SC_CLK_TCK")  # field 22, starttime: seconds after boot
    return time.monotonic() - (time.clock_gettime(time.CLOCK_BOOTTIME) - started)


def exit_code_of(signum: int) -> int:
    """The exit code of a clean stop on ``signum``: 128 + its number, as a shell reports it."""
    return 128 + int(signum)


def signal_name(signum: int) -> str:
    return signal.Signals(signum).name


def stop_with_parent(signum: int = signal.SIGTERM) -> bool | None:
    """Have the kernel send ``signum`` to this process when the process that started it dies (Linux
    ``prctl(PR_SET_PDEATHSIG)``), when that process asked for it by setting PARENT_PID_ENV. Returns
    True once armed, False if that process is already gone (the caller should not start), None where
    nobody asked or the platform has no such call (elsewhere a node outlives a SIGKILLed runner)."""
    want = os.environ.get(PARENT_PID_ENV)
    if not want:
        return None
    return die_with(int(want), signum)


def die_with(parent_pid: int, signum: int = signal.SIGTERM) -> bool | None:
    """Have the kernel send ``signum`` to this process when the thread that started it dies (Linux
    ``prctl(PR_SET_PDEATHSIG)``; start it from a thread that lives as long as the process). True once
    armed, False if ``parent_pid`` is no longer this process's parent, None off Linux."""
    if not sys.platform.startswith("linux"):
        return None
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"prctl(PR_SET_PDEATHSIG): {os.strerror(err)}")
    return os.getppid() == parent_pid
