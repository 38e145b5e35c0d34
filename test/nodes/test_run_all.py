"""rpr-run --all (runner.run_all): one table of the runs with their phases, and the totals of the whole
command (sim time, wall time, each phase and stepping's share), in-process and on the node graph."""

from __future__ import annotations

import json
import re

import pytest

from rpr_sim.tools.runner import run_all

NAMES = ["joint_pd_gravity", "force_p"]


@pytest.mark.parametrize(("in_process", "spawn"), [(True, "exec"), pytest.param(False, "exec", marks=pytest.mark.ros),
                                                   pytest.param(False, "fork", marks=pytest.mark.ros)],
                         ids=["in_process", "graph", "graph_forked"])
def test_the_table_has_each_runs_phases_and_the_totals(tmp_path, capsys, in_process, spawn):
    """With --spawn fork, each scenario runs in a fresh worker (a worker that ran one holds a DDS thread)."""
    assert run_all(tmp_path, in_process=in_process, placement="off", names=NAMES, spawn=spawn) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| ") and not line.startswith("| scenario")]
    assert [r.split(" | ")[0][2:] for r in rows] == NAMES
    for r in rows:
        cells = [c.strip() for c in r.strip("|").split("|")]
        start, stepping, stop, report = (float(c) for c in cells[5:9])
        assert cells[-1] == "ok" and min(start, stepping, stop, report) >= 0.0 and stepping > 0.0
    total = re.search(r"rpr-run --all: 2 of 2 scenarios, ([\d.]+) s of sim time in ([\d.]+) s \(([\d.]+)x the sim "
                      r"time, 1 job\); the runs' phases add up to start ([\d.]+) s, stepping ([\d.]+) s \((\d+)%\), "
                      r"stop ([\d.]+) s, report ([\d.]+) s", out)
    assert total, out
    sim, wall = float(total[1]), float(total[2])
    # the line prints the wall time to 0.1 s and the ratio to 0.01, each rounded from the same unrounded wall
    assert sim > 0 and wall > 0 and float(total[3]) == pytest.approx(wall / sim, abs=0.005 + 0.05 / sim + 1e-9)
    assert sum(float(total[i]) for i in (4, 5, 7, 8)) <= wall + 0.5  # the phases are inside the command
    summary = json.loads((tmp_path / "all.json").read_text())  # what make bench's section 8 reads
    assert sorted(summary["scenarios"]) == sorted(NAMES) and summary["failed"] == {}
    assert summary["in_process"] is in_process and summary["totals"]["sim"] == pytest.approx(sim, abs=0.05)
    for name, r in summary["scenarios"].items():
        assert r["phases"]["stepping"] > 0.0 and r["sim_time"] > 0.0, name
        assert in_process or r["spawn"] == spawn, name
