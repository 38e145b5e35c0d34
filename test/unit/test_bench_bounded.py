"""bench.bounded: a command that fails or hangs is a failed run with its reason, and a hung one is killed
with everything it started: its process group, and descendants in sessions of their own (as rpr-run
starts its nodes), SIGKILL for what ignores SIGTERM."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from bench.bounded import timed


def test_a_command_that_fails_is_reported_with_its_exit_code(tmp_path):
    r = timed(["sh", "-c", "exit 3"], 10.0, tmp_path / "log")
    assert r["exit_code"] == 3 and r["failed"] == f"exit 3 (see {tmp_path / 'log'})"


def test_a_command_that_hangs_is_killed_with_its_children_and_reported(tmp_path):
    pidfile = tmp_path / "child.pid"
    t0 = time.monotonic()
    r = timed(["sh", "-c", f"sleep 60 & echo $! > {pidfile}; wait"], 0.5, tmp_path / "log")
    assert time.monotonic() - t0 < 20.0
    assert r["exit_code"] is None and r["failed"].startswith("hung: killed after 0.5 s")
    _assert_gone(int(pidfile.read_text()))


def _assert_gone(pid: int) -> None:
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    raise AssertionError(f"the command's descendant {pid} outlived it")


def test_a_descendant_in_a_session_of_its_own_is_killed_too(tmp_path):
    """A process group kill alone misses it: it left the group with setsid (rpr-run's nodes do)."""
    pidfile = tmp_path / "child.pid"
    r = timed([sys.executable, "-c", "import os, subprocess, sys, time; "
               "p = subprocess.Popen(['sleep', '60'], start_new_session=True); "
               f"open({str(pidfile)!r}, 'w').write(str(p.pid)); time.sleep(60)"], 2.0, tmp_path / "log")
    assert r["failed"].startswith("hung: killed after 2 s")
    _assert_gone(int(pidfile.read_text()))


def test_a_command_that_ignores_sigterm_is_killed(tmp_path):
    t0 = time.monotonic()
    r = timed([sys.executable, "-c", "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
               "time.sleep(120)"], 0.5, tmp_path / "log", term_wait_s=1.0)
    assert r["exit_code"] is None and r["failed"].startswith("hung")
    assert time.monotonic() - t0 < 30.0


def test_a_command_that_succeeds_has_no_failure(tmp_path):
    r = timed(["true"], 10.0, tmp_path / "log")
    assert r["exit_code"] == 0 and r["failed"] is None and r["wall_s"] >= 0.0


def test_a_bench_stopped_by_sigterm_kills_the_command_it_was_timing(tmp_path):
    """SIGTERM to the bench (timeout, CI) stops it as Ctrl-C does: the command it was timing, which runs
    in a session of its own, goes with it."""
    import signal
    import subprocess

    pidfile = tmp_path / "child.pid"
    code = ("import sys\n"
            "from pathlib import Path\n"
            "from bench.bounded import stop_on_sigterm, timed\n"
            "stop_on_sigterm()\n"
            f"timed(['sh', '-c', 'sleep 60 & echo $! > {pidfile}; wait'], 120.0, Path({str(tmp_path / 'log')!r}))\n")
    p = subprocess.Popen([sys.executable, "-c", code], cwd=Path(__file__).resolve().parents[2])
    deadline = time.monotonic() + 30.0
    while not (pidfile.exists() and pidfile.read_text().strip()) and time.monotonic() < deadline:
        time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    p.wait(30)
    _assert_gone(int(pidfile.read_text()))
