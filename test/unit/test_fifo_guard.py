"""rpr_sim.nodes.realtime without SCHED_FIFO (no privilege, no processes): what a node under the
default policy does with it. The SCHED_FIFO cases are test/nodes/test_fifo_fallback.py."""

from __future__ import annotations

import os
import sys
import threading

import pytest

from rpr_sim.nodes.realtime import (
    FIFO_SCOPE_ENV,
    FIFO_SCOPES,
    FifoGuard,
    demote_fifo,
    fifo_scope,
    receive_threads,
    thread_policies,
)

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc and sched_* are Linux")


@linux
def test_thread_policies_list_every_thread_of_this_process_main_first():
    done = threading.Event()
    t = threading.Thread(target=done.wait, daemon=True)
    t.start()
    try:
        threads = thread_policies()
        assert threads[0]["tid"] == os.getpid()
        assert t.native_id in {x["tid"] for x in threads}
        assert all(x["policy"] in ("other", "batch", "idle", "fifo", "rr") for x in threads), threads
    finally:
        done.set()


@linux
def test_a_process_not_under_sched_fifo_arms_nothing_and_demotes_nothing():
    if os.sched_getscheduler(0) == os.SCHED_FIFO:
        pytest.skip("this test process runs under SCHED_FIFO")
    guard = FifoGuard("probe", 1.0, scope="thread", log=lambda line: pytest.fail(line))
    guard.narrow()
    assert not guard.arm() and guard.control_tid is None
    guard.progress()
    guard.disarm()
    assert guard.summary()["fifo"] is False and guard.summary()["fallbacks"] == 0
    assert demote_fifo() == []


def test_the_scope_comes_from_the_environment_and_a_bad_one_is_refused(monkeypatch):
    monkeypatch.setenv(FIFO_SCOPE_ENV, "process")
    assert FifoGuard("probe").scope == "process"
    monkeypatch.delenv(FIFO_SCOPE_ENV)
    assert FifoGuard("probe").scope == "step"
    monkeypatch.setenv(FIFO_SCOPE_ENV, "thread")
    assert FifoGuard("probe").scope == "thread"
    monkeypatch.setenv(FIFO_SCOPE_ENV, "everything")
    with pytest.raises(ValueError, match=f"{FIFO_SCOPE_ENV}: expected one of step, thread, process, got 'everything'"):
        FifoGuard("probe")
    with pytest.raises(ValueError, match=f"{FIFO_SCOPE_ENV}: .*got 'all'"):
        FifoGuard("probe", scope="all")
    assert FifoGuard("probe", 0.2, scope="thread").check_period == pytest.approx(0.05)


def named_thread(name: str, done: threading.Event) -> threading.Thread:
    """A thread that names itself (its comm, as a Fast DDS thread does) and waits for ``done``."""
    named = threading.Event()

    def run() -> None:
        with open(f"/proc/self/task/{threading.get_native_id()}/comm", "w") as f:
            f.write(name)
        named.set()
        done.wait()

    t = threading.Thread(target=run, daemon=True)
    t.start()
    assert named.wait(5.0)
    return t


@linux
def test_the_receive_threads_are_the_shared_memory_listeners_named_after_their_port():
    done = threading.Event()
    try:
        threads = {name: named_thread(name, done) for name in ("dds.shm.7003", "dds.shm.28663", "dds.shm.wdog",
                                                              "dds.asyn.0.0", "dds.udp.7400", "dds.ev.0")}
        assert receive_threads() == {threads["dds.shm.7003"].native_id, threads["dds.shm.28663"].native_id}
    finally:
        done.set()


@pytest.mark.parametrize("value, default, expected", [(None, "step", "step"), ("", "process", "process"),
                                                      *((v, "step", v) for v in FIFO_SCOPES)])
def test_fifo_scope_reads_the_variable_or_the_default(value, default, expected):
    env = {} if value is None else {FIFO_SCOPE_ENV: value}
    assert fifo_scope(env, default) == expected


def test_rpr_run_refuses_a_bad_scope_by_name_before_any_node_starts(monkeypatch, tmp_path, capsys):
    from rpr_sim.tools.runner import main

    monkeypatch.setenv(FIFO_SCOPE_ENV, "Thread")
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--mode", "realtime", "--out", str(out), "--no-figures"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"key '{FIFO_SCOPE_ENV}': expected one of step, thread, process, got 'Thread'" in err, err
    assert not (out / "logs").exists()  # no node was started
