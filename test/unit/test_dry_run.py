"""rpr-run <scenario> --dry-run: prints the plan's graph (table, yaml or json) and exits 0, without
starting a process, claiming a domain, importing rclpy or creating a folder. Each run goes through a
harness, in a fresh interpreter, where subprocess.Popen and the domain claim refuse and say so; a real
run through the same harness shows that they do."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from rpr_interfaces import topics as T

HARNESS = """
import json, subprocess, sys
from rpr_sim.tools import domain, runner
from rpr_sim.tools.cli import run_cli

started = []

def refuse(*args, **kwargs):
    started.append(str(args[0]) if args else "?")
    raise RuntimeError("refused by the test harness")

subprocess.Popen = refuse
domain.claim_domain = lambda *args, **kwargs: refuse("domain claim")
try:
    rc = run_cli("rpr-run", runner._main, sys.argv[2:])
except SystemExit as exc:  # argparse's errors
    rc = exc.code
with open(sys.argv[1], "w") as f:
    json.dump({"rc": rc, "started": started, "rclpy": "rclpy" in sys.modules}, f)
"""


def rpr_run(tmp_path: Path, *args: str) -> tuple[dict, str, str]:
    """Run rpr-run's main in the harness, in an empty folder: (report, stdout, stderr)."""
    cwd = tmp_path / "cwd"
    cwd.mkdir(exist_ok=True)
    report = tmp_path / "report.json"
    out = subprocess.run([sys.executable, "-c", HARNESS, str(report), *args], cwd=cwd, capture_output=True,
                         text=True, timeout=120)
    assert report.exists(), out.stderr
    return json.loads(report.read_text()), out.stdout, out.stderr


def nothing_happened(tmp_path: Path, report: dict) -> None:
    assert report["started"] == [] and not report["rclpy"], report
    assert list((tmp_path / "cwd").iterdir()) == []  # no runs/ folder, no params


def by_name(plan: dict) -> dict[str, dict]:
    return {n["name"]: n for n in plan["nodes"]}


def test_a_contact_scenario_as_a_table(tmp_path):
    report, out, err = rpr_run(tmp_path, "compliance", "--dry-run")
    assert report["rc"] == 0 and err == ""
    nothing_happened(tmp_path, report)
    nodes = [line.split()[1] for line in out.splitlines() if line.startswith("node ")]
    assert nodes == ["trajectory", "environment", "compliance", "recorder", "plant"]
    lines = [" ".join(line.split()) for line in out.splitlines()]
    for want in ["node environment (executable environment, role environment)",
                 "/contact_wrench 2 subscribers: plant, recorder", "/ee_twist from plant",
                 "/ee_wrench 2 subscribers: compliance, recorder", "/ee_wrench from plant",
                 "expected_subscribers [/contact_wrench=2, /environment/markers=1]",
                 "peers [trajectory, environment, compliance, recorder]", "bag_dir runs/compliance/bag"]:
        assert want in lines, want


def test_free_space_with_an_environment_node_as_json(tmp_path):
    report, out, _ = rpr_run(tmp_path, "bench_inverse_dynamics", "--dry-run", "--format", "json", "--out", "x")
    assert report["rc"] == 0
    nothing_happened(tmp_path, report)
    plan = json.loads(out)
    assert plan["environment"] == {"contact": {"type": "none"}, "free_space": True, "node": True}
    nodes = by_name(plan)
    assert list(nodes) == ["trajectory", "environment", "joint_inverse_dynamics", "recorder", "plant"]
    assert nodes["environment"]["subscribes"] == {T.EE_POSE: "plant"}  # no /ee_twist in free space
    assert nodes["plant"]["publishes"][T.EE_TWIST]["subscribers"] == ["recorder"]
    assert nodes["plant"]["parameters"]["use_contact"] is True
    assert nodes["recorder"]["parameters"]["bag_dir"] == "x/bag"


def test_no_recorder_as_yaml(tmp_path):
    report, out, _ = rpr_run(tmp_path, "demo", "--dry-run", "--no-record", "--format", "yaml", "--mode", "realtime")
    assert report["rc"] == 0
    nothing_happened(tmp_path, report)
    plan = yaml.safe_load(out)
    assert plan["record"] is False and plan["mode"] == "realtime"
    nodes = by_name(plan)
    assert "recorder" not in nodes and "environment" not in nodes
    assert nodes["plant"]["parameters"]["expected_subscribers"] == ["/clock=1", "/joint_states=1"]
    assert nodes["plant"]["parameters"]["peers"] == ["trajectory", plan["law"]["scheme"]]


def test_a_real_run_in_the_harness_is_caught(tmp_path):
    """The harness sees what a run does: it claims a domain, imports rclpy and makes runs/demo."""
    report, _, err = rpr_run(tmp_path, "demo", "--no-record")
    assert report["rc"] == 1 and report["started"] == ["domain claim"] and report["rclpy"], (report, err)
    assert (tmp_path / "cwd" / "runs" / "demo").is_dir()


def test_a_bad_scenario_name_exits_2_with_one_line(tmp_path):
    report, out, err = rpr_run(tmp_path, "nosuch", "--dry-run")
    assert report["rc"] == 2 and out == ""
    assert len(err.splitlines()) == 1 and err.startswith("rpr-run: error: no scenario named 'nosuch'"), err
    nothing_happened(tmp_path, report)


@pytest.mark.parametrize(("args", "words"), [  # argparse's: the usage, then one error line
    (["demo", "--format", "json"], "rpr-run: error: --format needs --dry-run"),
    (["demo", "--dry-run", "--in-process"], "rpr-run: error: --dry-run prints the node graph"),
    (["--all", "--dry-run"], "rpr-run: error: --dry-run prints one scenario's graph"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, args, words):
    report, out, err = rpr_run(tmp_path, *args)
    assert report["rc"] == 2 and out == ""
    error_lines = [line for line in err.splitlines() if line.startswith("rpr-run:")]
    assert len(error_lines) == 1 and error_lines[0].startswith(words), err
    nothing_happened(tmp_path, report)


def test_the_help_shows_dry_run_with_an_example():
    out = subprocess.run([sys.executable, "-m", "rpr_sim.tools.runner", "--help"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0
    assert "--dry-run" in out.stdout and "rpr-run compliance --dry-run " in out.stdout
    assert "--format {table,yaml,json}" in out.stdout
