"""Realtime that cannot starve itself (issue 18, item 6; docs/placement.md).

A stand-in process (fifo_standin.py, the same rpr_sim.nodes.realtime code as every node) is placed
from outside as rpr-run places a realtime node: pinned to one CPU, under SCHED_FIFO. Its progress
watchdog moves it to SCHED_OTHER once it stops making progress, and says so; a thread it creates under
SCHED_FIFO (as a Fast DDS thread inherits it) goes back to SCHED_OTHER; rpr-run's stop (SIGINT, then
its SCHED_FIFO threads demoted from outside and SIGKILL) ends it although it ignores SIGINT. Where
SCHED_FIFO is refused the guard does not arm and the stop still ends it. Then a realtime graph whose
plant stops (SIGSTOP: no step, no SIGINT handled) fails naming the plant, kills it, and closes the bag.

The assertions do not depend on fine timing: only on bounds of seconds.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from faultkit import fifo_permitted

import rpr_sim.tools.runner as runner
from rpr_sim.nodes.realtime import thread_policies
from rpr_sim.tools.cli import RunFailed
from rpr_sim.tools.runner import Placement, place_process, stop_node

STANDIN = Path(__file__).with_name("fifo_standin.py")
PRIORITY = 10  # low: the stand-in spins on a shared machine


def start_standin(spin: str, placement: Placement, stall_timeout: float = 0.5, *extra: str) -> subprocess.Popen:
    wait = "5" if placement.policy == "fifo" else "0.5"  # for the placement from outside
    p = subprocess.Popen([sys.executable, str(STANDIN), spin, "--stall-timeout", str(stall_timeout),
                          "--wait-fifo", wait, *extra],
                         stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    place_process(p.pid, placement)  # as rpr-run does, right after the start
    return p


def read_json_lines(p: subprocess.Popen, want: str, timeout: float = 20.0) -> tuple[list[str], dict]:
    """stdout lines up to the first JSON line with key ``want`` (the lines before it, that object)."""
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([p.stdout], [], [], 0.5)
        if not ready:
            continue
        line = p.stdout.readline()
        if not line:
            break
        if line.startswith("{") and want in json.loads(line):
            return lines, json.loads(line)
        lines.append(line.rstrip())
    raise AssertionError(f"no {want!r} line within {timeout:g} s; got {lines}")


def last_cpu() -> int:
    return sorted(os.sched_getaffinity(0))[-1]


needs_fifo = pytest.mark.skipif(not fifo_permitted(), reason="SCHED_FIFO is refused here (no root, CAP_SYS_NICE "
                                "or RLIMIT_RTPRIO): the refused path is test_where_sched_fifo_is_refused_...")


@needs_fifo
def test_a_fifo_process_that_spins_falls_back_to_sched_other_by_itself_says_so_and_the_stop_kills_it():
    p = start_standin("main", Placement((last_cpu(),), "fifo", PRIORITY))
    try:
        _, armed = read_json_lines(p, "armed")
        assert armed["armed"], armed
        fifo = sorted((t["priority"], t["tid"]) for t in armed["threads"] if t["policy"] == "fifo")
        assert [prio for prio, _ in fifo] == [PRIORITY, PRIORITY + 1], armed  # the control thread, the watchdog
        assert fifo[0][1] == p.pid == armed["guard"]["control_tid"], armed
        lines, after = read_json_lines(p, "after")
        assert any("realtime fallback: no progress for" in ln and "moved to SCHED_OTHER" in ln for ln in lines), lines
        assert all(t["policy"] == "other" for t in after["after"]), after
        assert all(t["policy"] == "other" for t in thread_policies(p.pid)), thread_policies(p.pid)
        t0 = time.monotonic()
        code, how = stop_node(p, timeout=1.0)  # it ignores SIGINT
        assert (code, how) == (-signal.SIGKILL, "killed") and time.monotonic() - t0 < 1.0 + runner.KILL_WAIT_S
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(10)


@needs_fifo
def test_the_default_scope_keeps_the_receive_thread_under_sched_fifo_and_the_fallback_moves_it_too():
    """Scope "step": the shared-memory receive thread (dds.shm.<port>) runs at the control thread's
    priority, raised by the guard even where it did not inherit it; the writer thread (dds.asyn.0.0)
    goes to SCHED_OTHER. When the control thread stops making progress, the fallback moves them all."""
    p = start_standin("main", Placement((last_cpu(),), "fifo", PRIORITY), 0.5, "--scope", "step", "--dds-threads")
    try:
        _, armed = read_json_lines(p, "armed")
        assert armed["armed"] and armed["guard"]["scope"] == "step", armed
        policy = {t["name"]: (t["policy"], t["priority"]) for t in armed["threads"]}
        assert policy["dds.shm.4242"] == ("fifo", PRIORITY) and policy["dds.asyn.0.0"] == ("other", 0), policy
        receive = [t["tid"] for t in armed["threads"] if t["name"] == "dds.shm.4242"]
        assert armed["guard"]["receive_tids"] == receive, armed
        fifo = sorted(t["priority"] for t in armed["threads"] if t["policy"] == "fifo")
        assert fifo == [PRIORITY, PRIORITY, PRIORITY + 1], armed  # control, receive, the watchdog
        lines, after = read_json_lines(p, "after")
        assert all(t["policy"] == "other" for t in after["after"]), after
        assert any("realtime fallback: no progress for" in ln for ln in lines), lines
        assert all(t["policy"] == "other" for t in thread_policies(p.pid)), thread_policies(p.pid)
    finally:
        stop_node(p, timeout=1.0)


@needs_fifo
def test_a_thread_created_under_sched_fifo_goes_back_to_sched_other_and_the_control_thread_keeps_it():
    """A spinning C thread that inherited SCHED_FIFO (as the plant's dds.asyn.0.0 did) is moved to
    SCHED_OTHER at the watchdog's next check: the control thread runs again, and nothing falls back."""
    p = start_standin("dds", Placement((last_cpu(),), "fifo", PRIORITY), stall_timeout=5.0)
    try:
        read_json_lines(p, "armed")
        _, done = read_json_lines(p, "spinner_demoted")
        assert done["guard"]["fallbacks"] == 0 and done["guard"]["demoted_threads"] >= 1, done
        fifo = sorted(t["priority"] for t in done["threads"] if t["policy"] == "fifo")
        assert fifo == [PRIORITY, PRIORITY + 1], done["threads"]  # the control thread and its watchdog
    finally:
        stop_node(p, timeout=1.0)


def test_where_sched_fifo_is_refused_the_guard_does_not_arm_and_the_stop_still_kills_a_process_ignoring_sigint():
    """rpr-run's fallback placement where SCHED_FIFO is refused (the chain's CPU under SCHED_BATCH): the
    process is not under SCHED_FIFO, nothing is narrowed or armed, no fallback line; it spins, ignores
    SIGINT, and stop_node kills it."""
    p = start_standin("main", Placement((last_cpu(),), "batch"))
    try:
        _, armed = read_json_lines(p, "armed")
        assert not armed["armed"] and not armed["guard"]["fifo"], armed
        assert {t["policy"] for t in armed["threads"]} == {"batch"}, armed
        code, how = stop_node(p, timeout=1.0)
        assert (code, how) == (-signal.SIGKILL, "killed")
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(10)


@pytest.mark.ros
def test_a_realtime_run_whose_plant_makes_no_progress_fails_naming_it_kills_it_and_closes_the_bag(
        tmp_path, demo_yaml, monkeypatch):
    """SIGSTOP on the plant mid-run (realtime, recorder on, --placement auto): it reports no step and
    handles no SIGINT, as a starved plant. rpr-run stops the run after REALTIME_STALL_S, SIGKILLs the
    plant once its stop time is over, stops the rest, and fails naming the plant; the bag is closed."""
    monkeypatch.setattr(runner, "REALTIME_STALL_S", 3.0)
    monkeypatch.setattr(runner, "STOP_TIMEOUT_S", 3.0)
    scenario = demo_yaml(tmp_path, 30.0, name="demo_rt_stall")
    out = tmp_path / "run"
    stopped = {}

    def stop_plant_when_running() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            logs = out / "logs" / "plant.log"
            if logs.exists() and "realtime: robot" in logs.read_text():
                time.sleep(1.0)
                pid = plant_pid(out)
                if pid:
                    os.kill(pid, signal.SIGSTOP)
                    stopped["pid"] = pid
                return
            time.sleep(0.1)

    threading.Thread(target=stop_plant_when_running, daemon=True).start()
    t0 = time.monotonic()
    with pytest.raises(RunFailed) as err:
        runner.run_scenario(str(scenario), out, "realtime", False, quiet=True, figures=False)
    wall = time.monotonic() - t0
    msg = str(err.value)
    print(msg, f"wall {wall:.1f} s")
    assert stopped, "the plant was never seen running"
    assert "no progress for 3 s: node plant reported no new step" in msg, msg
    assert "node plant did not exit within 3 s of SIGINT: killed (SIGKILL)" in msg, msg
    assert wall < 30.0 + 60, wall  # stopped well before the scenario's 30 s and every stop bound
    meta = yaml.safe_load((out / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] > 0  # the recorder drained and closed the bag
    summary = json.loads((out / "summaries" / "recorder.json").read_text())
    assert summary["exit_code"] == 0, summary


def plant_pid(out: Path) -> int | None:
    """The plant's pid: the process whose command line names its params file."""
    want = str(out / "params" / "plant.yaml")
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if want in (d / "cmdline").read_bytes().decode(errors="replace"):
                    return int(d.name)
            except OSError:
                pass
    return None
