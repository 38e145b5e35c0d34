"""rpr-sweep --scheduler on a Dask cluster of two hosts: the scheduler in one network namespace, a worker in
another, joined by a veth pair (conftest.two_hosts, as test_across_hosts.py makes them), and rpr-sweep on
the scheduler's host. The table is the one a local run (rpr-sweep --workers 1) writes, value for value
(all but the wall times), and the runs went over the veth to the other host.

By hand (as root), with the namespaces of test_across_hosts.py's docstring:

    ip netns exec rpr_a .venv/bin/dask scheduler --host 10.231.0.1 --port 8786 --no-dashboard &
    ip netns exec rpr_b .venv/bin/dask worker tcp://10.231.0.1:8786 --nworkers 1 --nthreads 1 --no-dashboard &
    ip netns exec rpr_a .venv/bin/rpr-sweep pd_gains --scheduler tcp://10.231.0.1:8786 --out runs/pd_gains_remote
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from faultkit import ip, wait_until

from rpr_sim.tools import sweep as S

PORT = 8786


def _bin(name: str) -> str:
    return str(Path(sys.executable).parent / name)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("RPR_ARM_PARENT_PID", None)
    env.update({"PYTHONUNBUFFERED": "1", "DASK_DISTRIBUTED__WORKER__DAEMON": "False"})
    return env


def _cells(path: Path) -> list[dict[str, str]]:
    """The table as the text of its cells, without the wall time (it differs between any two runs)."""
    import csv

    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in csv.DictReader(f)]


@pytest.mark.slow
def test_a_sweep_on_a_scheduler_and_a_worker_in_two_network_namespaces_gives_the_local_table(two_hosts, tmp_path):
    sweep_file = tmp_path / "remote.yaml"
    sweep_file.write_text(yaml.safe_dump({
        "description": "across hosts", "scenario": "joint_pd_gravity", "set": {"duration": 0.4},
        "vary": {"controller.params.KP[0]": {"values": [50.0, 200.0]},
                 "controller.params.KD[0]": {"values": [5.0, 20.0]}},
        "metrics": {"rms": "joint_error.joint1.rms", "final": "joint_error.joint1.final",
                    "overshoot": "experiment.joints.joint2.overshoot"}}, sort_keys=False))

    local = subprocess.run([_bin("rpr-sweep"), str(sweep_file), "--out", str(tmp_path / "local"), "--workers", "1",
                            "--no-figures", "--quiet"], capture_output=True, text=True, timeout=300, env=_env(),
                           stdin=subprocess.DEVNULL)
    assert local.returncode == 0, local.stdout + local.stderr

    address = f"tcp://{two_hosts['addr_a']}:{PORT}"
    logs = {"scheduler": tmp_path / "scheduler.log", "worker": tmp_path / "worker.log"}
    commands = {
        "scheduler": [two_hosts["a"], _bin("dask"), "scheduler", "--host", two_hosts["addr_a"], "--port", str(PORT),
                      "--no-dashboard"],
        "worker": [two_hosts["b"], _bin("dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
                   "--no-dashboard", "--local-directory", str(tmp_path / "worker_space")],
    }
    procs: dict[str, subprocess.Popen] = {}
    try:
        for name in ("scheduler", "worker"):
            with open(logs[name], "w") as log:
                procs[name] = subprocess.Popen(["ip", "netns", "exec", *commands[name]], stdout=log,
                                               stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=_env(),
                                               start_new_session=True)
            ready = "Scheduler at:" if name == "scheduler" else "Registered to:"
            wait_until(f"the {name} ready", lambda n=name, r=ready: r in logs[n].read_text(), timeout=120,
                       watch=procs[name], log=logs[name])
        before = json.loads(ip("-n", two_hosts["a"], "-s", "-j", "link", "show", "dev",
                               two_hosts["veth_a"]).stdout)[0]["stats64"]
        remote = subprocess.run(["ip", "netns", "exec", two_hosts["a"], _bin("rpr-sweep"), str(sweep_file),
                                 "--scheduler", address, "--out", str(tmp_path / "remote"), "--no-figures", "--quiet"],
                                capture_output=True, text=True, timeout=300, env=_env(), stdin=subprocess.DEVNULL)
        after = json.loads(ip("-n", two_hosts["a"], "-s", "-j", "link", "show", "dev",
                              two_hosts["veth_a"]).stdout)[0]["stats64"]
    finally:
        for name in ("worker", "scheduler"):  # the worker first: it would wait for a scheduler that is gone
            p = procs.get(name)
            if p is not None and p.poll() is None:
                p.terminate()
                try:
                    p.wait(30)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(10)
    assert remote.returncode == 0, remote.stdout + remote.stderr + logs["worker"].read_text()[-3000:]
    assert "4 runs (4 ok, 0 errors)" in remote.stdout, remote.stdout
    want, got = _cells(tmp_path / "local" / S.TABLE), _cells(tmp_path / "remote" / S.TABLE)
    assert len(want) == 4
    assert got == want
    # the runs went to the worker on the other host: the tasks (the base scenario) out, the rows back
    sent = after["tx"]["bytes"] - before["tx"]["bytes"]
    received = after["rx"]["bytes"] - before["rx"]["bytes"]
    assert sent > 4 * 1000 and received > 4 * 200, (sent, received)
