"""rpr-sweep --graph: each run on the node graph (rpr-run, its own ROS domain) gives the row the in-process
run gives, value for value (lockstep: the graph reproduces core_loop to the last bit), and keeps its bag
with --bags."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from rpr_sim.tools import sweep as S


def _cells(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in csv.DictReader(f)]


@pytest.mark.ros
@pytest.mark.slow
def test_a_sweep_on_the_node_graph_gives_the_in_process_table(tmp_path):
    sweep_file = tmp_path / "graph.yaml"
    sweep_file.write_text(yaml.safe_dump({
        "description": "graph", "scenario": "joint_pd_gravity", "set": {"duration": 0.3},
        "vary": {"controller.params.KP[0]": {"values": [50.0, 200.0]}},
        "metrics": {"rms": "joint_error.joint1.rms", "final": "joint_error.joint1.final",
                    "overshoot": "experiment.joints.joint2.overshoot"}}, sort_keys=False))
    exe = str(Path(sys.executable).parent / "rpr-sweep")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    tables = {}
    for mode, extra in (("in_process", []), ("graph", ["--graph", "--bags"])):
        r = subprocess.run([exe, str(sweep_file), "--out", str(tmp_path / mode), "--workers", "1", "--no-figures",
                            "--quiet", *extra], capture_output=True, text=True, timeout=600, env=env,
                           stdin=subprocess.DEVNULL)
        assert r.returncode == 0, r.stdout + r.stderr
        tables[mode] = _cells(tmp_path / mode / S.TABLE)
    assert [r["status"] for r in tables["graph"]] == ["ok", "ok"], tables["graph"]
    assert tables["graph"] == tables["in_process"]
    for run in ("00000", "00001"):
        assert (tmp_path / "graph" / "runs" / run / "bag" / "metadata.yaml").is_file()
    assert not (tmp_path / "in_process" / "runs").exists()  # no bag unless asked
