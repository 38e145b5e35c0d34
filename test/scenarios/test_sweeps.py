"""rpr-sweep on Dask: the force-control study against its closed form, every shipped sweep's metrics, a
sweep stopped by SIGINT or SIGTERM and resumed (the final table equals an uninterrupted run's), a
worker killed mid-sweep (its runs in flight are re-run; the table is complete and the same), and one
killed with no failure allowed (its runs are KilledWorker rows, never retried forever).

Kept small for the CI budget: a handful of short runs each. The whole studies run by hand
(`rpr-sweep <name>`) or `make sweeps` (docs/sweeps.md)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import force_study
import pytest
import yaml

from rpr_sim.model.config import config_dir, load_yaml
from rpr_sim.tools import sweep as S

SHIPPED = sorted(p.stem for p in (config_dir() / "sweeps").glob("*.yaml"))
#: a short sweep of short runs (one worker: the runs finish one by one, so a stop lands mid-sweep)
RESUME_RUNS = 8


def _rpr_sweep() -> str:
    return str(Path(sys.executable).parent / "rpr-sweep")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("RPR_ARM_PARENT_PID", None)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _values(rows: list[dict]) -> list[dict]:
    """A table's rows as the text of their cells (NaN equals NaN), without the wall time (the one column
    that differs between two runs of a sweep)."""
    return [{k: S._cell(v) for k, v in r.items() if k != "wall_time"} for r in rows]


def _write(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_sweeps_metrics_are_produced_by_its_runs(name):
    sweep = S.load_sweep(name)  # the probe: a short run of its base scenario (the whole run if need be)
    assert sweep.metrics


@pytest.mark.slow
def test_force_control_study_matches_c_f_k_e_f_d_over_1_plus_c_f_k_e_and_pi_has_no_error(tmp_path):
    """A corner of config/sweeps/force_control.yaml's grid (its base, set, metrics and derived columns as
    shipped), checked as make sweeps checks the whole grid (force_study.py): P, f_e = C_F k_e f_d /
    (1 + C_F k_e) within 1e-3 N; PI, f_e = f_d within 1e-3 N."""
    data = load_yaml(config_dir() / "sweeps" / "force_control.yaml")
    f_d = load_yaml(config_dir() / "scenarios" / f"{data['scenario']}.yaml")["reference"]["force"]["value"][0]
    data["vary"] = {"controller.params.variant": {"values": ["P", "PI"]},
                    "environment.stiffness": {"values": [250.0, 2000.0]},
                    "controller.params.CF": {"values": [0.001, 0.01]}}
    data.pop("figures")
    sweep = S.load_sweep(_write(tmp_path / "force_corner.yaml", data))
    # 4 of its 8 points: the slowest to settle (PI on the softest wall with the largest C_F, P on the
    # stiffest), and the two other corners; the sweep's points are replaced, its columns stay
    keys = ["controller.params.variant", "environment.stiffness", "controller.params.CF"]
    points = [dict(zip(keys, k, strict=True))
              for k in (("P", 250.0, 0.001), ("P", 2000.0, 0.01), ("PI", 250.0, 0.01), ("PI", 2000.0, 0.001))]
    sweep.points = lambda: points  # type: ignore[method-assign]
    outcome = S.run_sweep(sweep, tmp_path / "out", workers=2, quiet=True, figures=False)
    rows = S.read_table(outcome.table)
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows), rows
    assert {r["f_d"] for r in rows} == {f_d}
    assert force_study.misses(rows, f_d) == []


def test_the_force_study_check_names_a_point_off_its_closed_form():
    ok = {"run": 0, "status": "ok", "error": "", "environment.stiffness": 1000.0, "controller.params.CF": 0.005,
          "controller.params.variant": "P", "force": 0.005 * 1000 * -2.0 / (1 + 5.0), "force_error": 0.0}
    assert force_study.misses([ok], -2.0) == []
    assert len(force_study.misses([{**ok, "force": ok["force"] + 2e-3}], -2.0)) == 1
    assert len(force_study.misses([{**ok, "controller.params.variant": "PI", "force_error": -2e-3}], -2.0)) == 1
    assert len(force_study.misses([{**ok, "status": "error", "error": "boom"}], -2.0)) == 1


def resume_sweep(directory: Path) -> Path:
    return _write(directory / "resume.yaml", {
        "description": "stop and resume", "scenario": "joint_pd_gravity", "set": {"duration": 0.6},
        "vary": {"controller.params.KP[0]": {"linspace": [40.0, 400.0, RESUME_RUNS]}},
        "metrics": {"settling": "experiment.joints.joint1.settling_time", "rms": "joint_error.joint1.rms",
                    "final": "joint_error.joint1.final"}})


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> list[dict]:
    d = tmp_path_factory.mktemp("uninterrupted")
    r = subprocess.run([_rpr_sweep(), str(resume_sweep(d)), "--out", str(d / "out"), "--workers", "1",
                        "--no-figures"], capture_output=True, text=True, timeout=600, env=_env(),
                       stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"{RESUME_RUNS} runs ({RESUME_RUNS} ok, 0 errors)" in r.stdout, r.stdout
    rows = S.read_table(d / "out" / S.TABLE)
    assert [r["run"] for r in rows] == list(range(RESUME_RUNS))
    return rows


def _data_rows(table: Path) -> int:
    try:
        return max(0, len(table.read_text().splitlines()) - 1)
    except OSError:
        return 0


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_sweep_stopped_mid_way_and_resumed_gives_the_uninterrupted_table(signum, uninterrupted, tmp_path):
    sweep_file = resume_sweep(tmp_path)
    out = tmp_path / "out"
    table = out / S.TABLE
    # two runs a task: a stop loses the task in flight, and the rows kept are whole tasks
    args = [_rpr_sweep(), str(sweep_file), "--out", str(out), "--workers", "1", "--no-figures", "--runs-per-task", "2"]
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
                         stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while _data_rows(table) < 2 and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert p.poll() is None, p.communicate()
        p.send_signal(signum)
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 128 + signum, stdout + stderr
    assert f"interrupted ({signal.Signals(signum).name})" in stderr
    kept = S.read_table(table)
    assert 2 <= len(kept) < RESUME_RUNS, f"the stop did not land mid-sweep: {len(kept)} rows"
    got = sorted(_values(kept), key=lambda r: int(r["run"]))  # as they finished: not sorted yet
    assert got == [r for r in _values(uninterrupted) if r["run"] in {k["run"] for k in got}]
    r = subprocess.run([*args, "--resume"], capture_output=True, text=True, timeout=600, env=_env(),
                       stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"this call ran {RESUME_RUNS - len(kept)} in" in r.stdout, r.stdout  # only the missing ones
    assert _values(S.read_table(table)) == _values(uninterrupted)


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_loses_only_its_runs_in_flight(uninterrupted, tmp_path):
    """Two workers; one is killed (SIGKILL) once the first rows are in: Dask re-runs what it held on the
    other worker (and on the one its nanny restarts), and the table is complete and the same."""
    import logging

    from dask.distributed import Client, LocalCluster

    sweep = S.load_sweep(resume_sweep(tmp_path))
    out = tmp_path / "out"
    killed: list[int] = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        pids = list(client.run(os.getpid).values())
        assert len(pids) == 2

        def kill_one() -> None:
            deadline = time.monotonic() + 300
            while _data_rows(out / S.TABLE) < 1 and time.monotonic() < deadline:
                time.sleep(0.02)
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

        killer = threading.Thread(target=kill_one, daemon=True)
        killer.start()
        outcome = S.run_sweep(sweep, out, scheduler=cluster.scheduler_address, quiet=True, figures=False)
        killer.join(10)
    assert killed, "no worker was killed"
    assert outcome.ok == RESUME_RUNS and outcome.errors == 0
    assert _values(S.read_table(outcome.table)) == _values(uninterrupted)


def _sweep_with_a_worker_killed_while_it_runs(tmp_path: Path, after_rows: int, **kwargs) -> S.Outcome:
    """The resume sweep on two workers with no failure allowed (distributed.scheduler.allowed-failures
    0), one of them SIGKILLed while it runs a task, once the table has ``after_rows`` rows."""
    import logging

    import dask
    from dask.distributed import Client, LocalCluster

    sweep = S.load_sweep(resume_sweep(tmp_path))
    out = tmp_path / "out"
    killed: list[int] = []
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                         silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        (address, pid), *_ = client.run(os.getpid).items()

        def kill_while_running() -> None:
            deadline = time.monotonic() + 300
            while time.monotonic() < deadline and not (_data_rows(out / S.TABLE) >= after_rows
                                                        and client.processing(workers=[address]).get(address)):
                time.sleep(0.005)
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

        killer = threading.Thread(target=kill_while_running, daemon=True)
        killer.start()
        outcome = S.run_sweep(sweep, out, scheduler=cluster.scheduler_address, quiet=True, figures=False, **kwargs)
        killer.join(10)
    assert killed, "no worker was killed"
    return outcome


@pytest.mark.slow
def test_a_task_of_several_runs_whose_worker_dies_is_run_again_one_run_a_task(uninterrupted, tmp_path):
    """Four runs a task, no failure allowed: the worker killed while it runs a task makes that task a
    KilledWorker; its runs go again one a task (none of them killed its worker again), so every row is
    the uninterrupted one's, and none is an error."""
    outcome = _sweep_with_a_worker_killed_while_it_runs(tmp_path, 0, runs_per_task=4)
    assert outcome.ok == RESUME_RUNS and outcome.errors == 0
    assert _values(S.read_table(outcome.table)) == _values(uninterrupted)


def test_a_cluster_without_workers_fails_before_any_run_with_one_line(tmp_path, monkeypatch):
    import logging

    from dask.distributed import LocalCluster

    monkeypatch.setattr(S, "WORKER_WAIT_S", 0.5)
    sweep = S.load_sweep(resume_sweep(tmp_path), probe=False)
    with LocalCluster(n_workers=0, processes=True, dashboard_address="127.0.0.1:0",
                      silence_logs=logging.ERROR) as cluster:
        with pytest.raises(S.RunFailed, match="has no worker"):
            S.run_sweep(sweep, tmp_path / "out", scheduler=cluster.scheduler_address, quiet=True, figures=False)
    assert S.read_table(tmp_path / "out" / S.TABLE) == []


@pytest.mark.parametrize("method", S.START_METHODS)
def test_the_local_clusters_workers_get_its_settings_and_start_method(method):
    """rpr-sweep's own cluster: no stack-sampling profiler and slow event-loop ticks on its workers (each
    wake-up takes the GIL from the runs: bench section 10), started as asked: forked workers have the run
    code imported already, spawned ones import it when warmed."""
    import dask

    client, cluster = S._client(1, None, method)
    try:
        got = list(client.run(lambda: {k: dask.config.get(k) for k in S.LOCAL_CLUSTER_CONFIG}).values())
        imported = list(client.run(lambda: "rpr_sim.tools.core_loop" in sys.modules).values())
        assert got == [S.LOCAL_CLUSTER_CONFIG]
        assert imported == [method == "fork"]
        S.warm_workers(client)
        assert list(client.run(lambda: "rpr_sim.tools.core_loop" in sys.modules).values()) == [True]
    finally:
        client.close()
        cluster.close()


def test_a_sweep_gives_the_same_table_with_forked_and_spawned_workers(uninterrupted, tmp_path):
    rows = {}
    for method in S.START_METHODS:
        (tmp_path / method).mkdir()
        outcome = S.run_sweep(S.load_sweep(resume_sweep(tmp_path / method), probe=False), tmp_path / method / "out",
                              workers=2, quiet=True, figures=False, start_method=method)
        rows[method] = _values(S.read_table(outcome.table))
    assert rows["fork"] == rows["spawn"] == _values(uninterrupted)


@pytest.mark.slow
def test_a_run_whose_worker_dies_past_allowed_failures_is_a_row_with_its_error(uninterrupted, tmp_path):
    """With no failure allowed (distributed.scheduler.allowed-failures 0), a worker killed while it runs a
    task of one run makes that run a KilledWorker row, not a retry; every other run is the uninterrupted
    one's. (A task of several runs would go again one run a task: the test above.)"""
    outcome = _sweep_with_a_worker_killed_while_it_runs(tmp_path, 1, runs_per_task=1)
    rows = S.read_table(outcome.table)
    assert [r["run"] for r in rows] == list(range(RESUME_RUNS))
    errors = [r for r in rows if r["status"] == "error"]
    assert errors and all(r["error"].startswith("KilledWorker") for r in errors), errors
    want = {r["run"]: r for r in _values(uninterrupted)}
    assert [r for r in _values(rows) if r["status"] == "ok"] == \
        [want[str(r["run"])] for r in rows if r["status"] == "ok"]
