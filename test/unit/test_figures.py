"""The report's figures: which a run's data makes, the same bytes drawn by a FigurePool's workers as in
this process, when the workers pay off, and an unknown figure named."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rpr_sim.tools import report
from rpr_sim.tools.report import RunData, Series


def _run_data(n: int = 400) -> RunData:
    t = np.linspace(0.0, 1.0, n)
    q = np.stack([np.sin(t), 0.1 * t, np.cos(t)], axis=1)
    labels = ["error_joint1", "error_joint2", "error_joint3", "theta_m_1", "theta_error_norm"]
    values = np.stack([np.sin(k * t) for k in range(1, len(labels) + 1)], axis=1)
    return RunData(t=t, q=q, qd=np.gradient(q, axis=0), effort=q * 2.0, joint_names=["joint1", "joint2", "joint3"],
                   joint_ref=q + 0.01, command=-q, ee=q[:, ::-1], cart_ref=q[:, ::-1] + 0.001,
                   ee_wrench=np.hstack([q, 0 * q]), controller=Series(t=t, labels=labels, values=values))


def test_a_run_with_every_topic_makes_every_figure_in_order():
    assert report.figure_names(_run_data()) == ["joint_tracking.png", "cartesian_tracking.png", "forces.png",
                                                "efforts.png", "controller_state.png", "parameters.png"]


def test_a_run_without_references_or_a_controller_makes_only_the_efforts():
    d = _run_data()
    d.joint_ref = d.cart_ref = d.ee = d.ee_wrench = d.controller = None
    assert report.figure_names(d) == ["efforts.png"]


def test_the_pool_draws_the_same_bytes_as_this_process(tmp_path):
    d = _run_data()
    here = report.draw_figures(d, tmp_path / "here", "t", {"m_1": 0.5}, "a note")
    with report.FigurePool(2) as pool:
        there = report.draw_figures(d, tmp_path / "pool", "t", {"m_1": 0.5}, "a note", pool=pool)
    assert [p.name for p in here] == [p.name for p in there] == report.figure_names(d)
    for a, b in zip(here, there, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name


def _pool_in_a_child(tmp_path: Path, body: str) -> str:
    """``body`` run with ``d = _run_data()`` and ``pool = FigurePool(2)`` in a child bounded in time (a pool
    that hangs fails the test instead of stopping the suite); the pool closed after it. Returns its output."""
    code = ("import pickle, sys\n"
            "from pathlib import Path\n"
            "sys.path.insert(0, sys.argv[1])\n"
            "from test_figures import _run_data\n"
            "from rpr_sim.tools import report\n"
            "out = Path(sys.argv[2])\n"
            "d = _run_data()\n"
            "pool = report.FigurePool(2)\n"
            "try:\n" + "".join(f"    {line}\n" for line in body.splitlines()) +
            "finally:\n"
            "    pool.close()\n")
    done = subprocess.run([sys.executable, "-c", code, str(Path(__file__).parent), str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_the_pool_draws_a_run_with_parameter_changes(tmp_path):
    """The parameter events rpr-report reads are mcap_ros2's dynamic classes, which do not pickle: the
    figures, which do not draw them, are drawn all the same (they once failed, or hung rpr-report)."""
    said = _pool_in_a_child(tmp_path, """
d.parameter_events = [(1_000_000_000, type("ParameterEvent", (), {})())]  # a class pickle cannot find
d.started_with = {"/c": {"KP": [1.0]}}
there = report.draw_figures(d, out, "t", pool=pool)
assert [p.name for p in there] == report.figure_names(d), there
assert d.parameter_events and d.started_with, "the caller's data changed"
print("drew", len(there))""")
    assert said.split() == ["drew", str(len(report.figure_names(_run_data())))]


def test_an_argument_that_does_not_pickle_raises_before_any_figure_is_sent_and_the_pool_closes(tmp_path):
    said = _pool_in_a_child(tmp_path, """
warm_up = len(pool._submitted)  # the tasks that start the workers
try:
    pool.draw(d, out, "t", {"m_1": type("T", (), {})()})
except pickle.PicklingError as exc:
    assert len(pool._submitted) == warm_up, "a figure was sent to the executor's feeder thread"
    print("raised", exc)""")
    assert said.startswith("raised "), said


def test_an_unknown_figure_is_refused_with_the_known_ones(tmp_path):
    with pytest.raises(ValueError, match=r"unknown figure 'nope.png' \(known: joint_tracking.png, "):
        report.draw_figure("nope.png", _run_data(), tmp_path, "t")


@pytest.mark.parametrize(("cpus", "load", "workers"), [(2, 0.2, report.FIGURE_WORKERS), (2, 1.6, 0), (1, 0.0, 0),
                                                       (8, 6.0, report.FIGURE_WORKERS)])
def test_workers_only_when_the_machine_has_a_core_to_spare(monkeypatch, cpus, load, workers):
    monkeypatch.setattr(report.os, "cpu_count", lambda: cpus)
    monkeypatch.setattr(report, "runnable_elsewhere", lambda: load)
    assert report.figure_workers() == workers
    assert report.figure_pool(0) is None  # 0: draw in this process


def test_runnable_elsewhere_counts_the_busy_processes_now():
    """Two processes spinning are two more runnable threads, at once (the load average takes a minute)."""
    before = report.runnable_elsewhere(samples=20)
    spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        time.sleep(0.3)
        during = report.runnable_elsewhere(samples=20)
    finally:
        for sp in spinners:
            sp.kill()
            sp.wait()
    assert during >= 1.5, (before, during)
    assert during - before >= 1.0, (before, during)


def test_runnable_elsewhere_falls_back_to_the_load_average_without_proc_stat(monkeypatch):
    import builtins

    real_open = builtins.open

    def no_proc_stat(path, *args, **kwargs):
        if str(path) == "/proc/stat":
            raise FileNotFoundError(path)
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", no_proc_stat)
    monkeypatch.setattr(report.os, "getloadavg", lambda: (3.25, 1.0, 1.0))
    assert report.runnable_elsewhere() == 3.25


def test_the_workers_die_with_a_sigkilled_parent(tmp_path):
    """rpr-run SIGKILLed mid-run leaves no figure worker behind: each dies with the process that made it."""
    pids = tmp_path / "pids"
    code = ("import multiprocessing, os, signal, time\n"
            "from rpr_sim.tools.report import FigurePool\n"
            "pool = FigurePool(2)\n"
            "deadline = time.monotonic() + 60\n"
            "while len(multiprocessing.active_children()) < 2 and time.monotonic() < deadline:\n"
            "    time.sleep(0.05)\n"
            f"open({str(pids)!r}, 'w').write(' '.join(str(c.pid) for c in multiprocessing.active_children()))\n"
            "os.kill(os.getpid(), signal.SIGKILL)\n")
    subprocess.run([sys.executable, "-c", code], timeout=120, capture_output=True)
    workers = [int(p) for p in pids.read_text().split()]
    assert len(workers) >= 2
    deadline = time.monotonic() + 10.0
    left = workers
    while left and time.monotonic() < deadline:
        left = [p for p in workers if _alive(p)]
        time.sleep(0.05)
    assert not left, f"figure workers outlived their parent: {left}"


def _alive(pid: int) -> bool:
    """Running (a zombie waits only for init to reap it)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_close_terminates_idle_workers_and_lets_a_busy_one_finish_its_figure(tmp_path):
    """Every figure drawn: close() terminates the idle workers (SIGTERM, not their own 0.25 s exit).
    A figure still being drawn (an error elsewhere, Ctrl-C): close() waits for it, and its file is whole."""
    d = _run_data()
    pool = report.FigurePool(2)
    workers = list(pool._pool._processes.values())
    pool.draw(d, tmp_path / "all", "t")
    pool.close()
    assert {w.exitcode for w in workers} == {-15}, [w.exitcode for w in workers]  # SIGTERM

    pool = report.FigurePool(1)
    busy = pool._pool.submit(report.draw_figure, "joint_tracking.png", d, tmp_path / "busy", "t")
    pool._submitted.append(busy)
    workers = list(pool._pool._processes.values())
    deadline = time.monotonic() + 60
    while not busy.running() and not busy.done() and time.monotonic() < deadline:  # queued: no longer cancellable
        time.sleep(0.01)
    pool.close()
    assert busy.done() and busy.result().stat().st_size > 0
    assert [w.exitcode for w in workers] == [0]  # it exited by itself, once its figure was written
