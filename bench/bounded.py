"""Bounded runs: a command (or a whole bench section) with a wall-time bound, killed with everything it
started when the bound is exceeded, so that ``make bench`` always finishes and a hang is a reported miss.

What is killed: the command's process group, and every process that descends from it by parent id,
found in /proc before the first signal. The second list matters: rpr-run starts each node in a session
of its own, so the group alone would leave them behind.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any


def descendants(pid: int) -> list[int]:
    """Every live process below ``pid`` (children first), from /proc's parent ids."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as f:
                stat = f.read()
        except OSError:
            continue
        # the command name is in parentheses and may hold spaces: the parent id is the 2nd field after it
        ppid = int(stat[stat.rindex(b")") + 2:].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def kill_tree(p: subprocess.Popen, term_wait_s: float = 20.0) -> list[int]:
    """SIGTERM the process group of ``p`` and each of its descendants, SIGKILL what is left after
    ``term_wait_s``. Returns the pids that needed SIGKILL."""
    tree = descendants(p.pid)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(p.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass
        for pid in tree:
            try:
                os.kill(pid, sig)
            except (ProcessLookupError, PermissionError):
                pass
        if sig == signal.SIGKILL:
            break
        deadline = time.monotonic() + term_wait_s
        while time.monotonic() < deadline and (p.poll() is None or any(_alive(q) for q in tree)):
            time.sleep(0.1)
        if p.poll() is not None and not any(_alive(q) for q in tree):
            return []
    killed = [q for q in tree if _alive(q)]
    try:
        p.wait(10.0)
    except subprocess.TimeoutExpired:
        pass
    return killed


def timed(cmd: list[str], timeout: float, log: Path, env: dict[str, str] | None = None,
          cwd: Path | None = None, term_wait_s: float = 20.0) -> dict[str, Any]:
    """Run one command in its own session, output to ``log``; wall time, exit code, and why it failed
    (None when it exited 0). Past ``timeout`` it and everything it started are killed (kill_tree: SIGTERM,
    then SIGKILL after ``term_wait_s``)."""
    t0 = time.monotonic()
    with open(log, "w") as out:
        p = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True, env=env, cwd=cwd)
        try:
            code = p.wait(timeout)
            why = None if code == 0 else f"exit {code} (see {log})"
        except subprocess.TimeoutExpired:
            kill_tree(p, term_wait_s)
            code, why = None, f"hung: killed after {timeout:g} s (see {log})"
        except KeyboardInterrupt:  # the bench itself stopped (Ctrl-C, or SIGTERM: stop_on_sigterm)
            kill_tree(p, 5.0)
            raise
    return {"cmd": cmd, "wall_s": time.monotonic() - t0, "exit_code": code, "failed": why}


def stop_on_sigterm() -> None:
    """SIGTERM (timeout, CI) stops this process as Ctrl-C does, so that what it started in sessions of
    their own is killed on the way out (timed, run_section_bounded) instead of left running."""
    import signal

    def interrupt(signum, _frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, interrupt)
