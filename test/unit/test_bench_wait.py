"""bench.wait's bounded runs: a command that fails or hangs is a failed run with its reason, and a hung one
is killed with everything it started (its process group)."""

from __future__ import annotations

import os
import time

from bench.wait import timed


def test_a_command_that_fails_is_reported_with_its_exit_code(tmp_path):
    r = timed(["sh", "-c", "exit 3"], 10.0, tmp_path / "log")
    assert r["exit_code"] == 3 and r["failed"] == f"exit 3 (see {tmp_path / 'log'})"


def test_a_command_that_hangs_is_killed_with_its_children_and_reported(tmp_path):
    pidfile = tmp_path / "child.pid"
    t0 = time.monotonic()
    r = timed(["sh", "-c", f"sleep 60 & echo $! > {pidfile}; wait"], 0.5, tmp_path / "log")
    assert time.monotonic() - t0 < 20.0
    assert r["exit_code"] is None and r["failed"].startswith("hung: killed after 0.5 s")
    child = int(pidfile.read_text())
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        raise AssertionError(f"the command's child {child} outlived it")


def test_a_command_that_succeeds_has_no_failure(tmp_path):
    r = timed(["true"], 10.0, tmp_path / "log")
    assert r["exit_code"] == 0 and r["failed"] is None and r["wall_s"] >= 0.0
