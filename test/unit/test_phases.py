"""Where a run's time went (rpr_sim.tools.phases): the phases from the marks, the line and the table, and
an in-process run's run.json and summary.md."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
import yaml

from rpr_sim.model.config import config_dir
from rpr_sim.tools.phases import Phases, format_phases, markdown_table, process_start
from rpr_sim.tools.runner import run_scenario


def test_phases_are_the_spans_between_their_marks():
    p = Phases(t0=100.0)
    p.mark("first_step", 101.5)
    p.mark("done", 109.0)
    p.mark("stopped", 109.5)
    p.mark("reported", 110.0)
    p.detail("report.figures", 0.3)
    d = p.as_dict()
    assert d.pop("detail") == {"report.figures": 0.3}
    assert d == pytest.approx({"start": 1.5, "stepping": 7.5, "stop": 0.5, "report": 0.5, "total": 10.0,
                               "stepping_share": 0.75})
    d["detail"] = {"report.figures": 0.3}
    assert format_phases(d) == ("start 1.50 s · stepping 7.50 s (75%) · stop 0.50 s · report 0.50 s · "
                                "total 10.00 s")
    table = markdown_table(d)
    assert "| stepping | 7.50 | 75% |" in table and "| &nbsp;&nbsp;figures | 0.30 | |" in table
    assert table[-1] == "| **whole command** | **10.00** | |"


def test_a_phase_whose_end_is_not_marked_ends_the_list():
    p = Phases(t0=0.0)
    p.mark("first_step", 2.0)
    p.mark("stopped", 5.0)  # no "done": a run that failed before its last step
    assert p.as_dict() == {"start": 2.0, "total": 5.0}


def test_the_process_started_before_now_and_after_the_machine():
    t0 = process_start()
    assert t0 <= time.monotonic()
    assert time.monotonic() - t0 < time.clock_gettime(time.CLOCK_BOOTTIME) + 0.02


def test_an_in_process_run_says_where_its_time_went(tmp_path: Path):
    data = yaml.safe_load((config_dir() / "scenarios" / "joint_pd_gravity.yaml").read_text())
    data["duration"] = 0.3
    scenario = tmp_path / "short.yaml"
    scenario.write_text(yaml.safe_dump(data))
    t0 = time.monotonic()
    info = run_scenario(str(scenario), tmp_path / "run", None, True, quiet=True, phases=Phases(t0))
    ph = info["phases"]
    assert all(ph[k] > 0 for k in ("start", "stepping", "stop", "report"))
    assert sum(ph[k] for k in ("start", "stepping", "stop", "report")) == pytest.approx(ph["total"])
    assert ph["total"] <= time.monotonic() - t0
    assert set(ph["detail"]) == {"report.read", "report.metrics", "report.figures"}
    assert json.loads((tmp_path / "run" / "run.json").read_text())["phases"] == ph
    summary = (tmp_path / "run" / "summary.md").read_text()
    assert "## where the time went" in summary and "| **whole command** |" in summary
