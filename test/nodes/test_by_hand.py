"""The graph by hand, as `ros2 run` users start it: `rpr-run <scenario> --emit DIR` writes the params files
rpr-run passes to each node; started one by one through their entry points, in any order and with delays
between them (waiting on nothing but the delay), the nodes run to the end with rpr-run's bag, message for
message (same topics, log times, publish times and CDR bytes). With default parameters only (no params
files), the plant, a controller and the trajectory started in any order run to the end without a stall.

The scenario is a 1 s copy of config/scenarios/demo.yaml (demo itself runs 5 s; the start order, not the
length, is under test), written by the demo_yaml fixture. No topic is excepted from the comparison: the
bag holds no /rosout, and the lockstep /plant/diagnostics hold no wall-clock figure."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from faultkit import raw_messages, run_tool, tool_env

from rpr_interfaces import topics as T
from rpr_sim.tools.runner import run_scenario

SECONDS = 1.0
CONTROLLER = "joint_pd_gravity"  # demo's scheme

#: (start order, delays in s between consecutive starts)
ORDERS = {
    "plant_first": (["plant", CONTROLLER, "trajectory", "recorder"], [2.0, 1.0, 3.0]),
    "controller_first": ([CONTROLLER, "recorder", "plant", "trajectory"], [3.0, 1.0, 2.0]),
    "trajectory_and_recorder_first": (["trajectory", "recorder", CONTROLLER, "plant"], [1.0, 3.0, 2.0]),
}


def metadata_counts(bag: Path) -> dict[str, int]:
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}


def assert_same_bag(bag: Path, reference: Path) -> None:
    assert metadata_counts(bag) == metadata_counts(reference)
    got, want = raw_messages(bag), raw_messages(reference)
    assert sorted(got) == sorted(want)
    assert len(want[T.JOINT_STATES]) == round(SECONDS / 0.001) + 1
    for topic in want:
        assert len(got[topic]) == len(want[topic]), topic
        for i, (x, y) in enumerate(zip(got[topic], want[topic], strict=True)):
            assert x == y, f"{topic} message {i} differs (log time {x[0]} vs {y[0]})"


@pytest.fixture(scope="module")
def demo_by_hand(tmp_path_factory, demo_yaml):
    """The 1 s demo copy, and the bag rpr-run gets for it."""
    base = tmp_path_factory.mktemp("by_hand")
    scenario = demo_yaml(base, SECONDS, name="demo_by_hand")
    run_scenario(str(scenario), base / "rpr_run", None, False, quiet=True, figures=False)
    return scenario, base / "rpr_run" / "bag"


def emit(scenario: Path, directory: Path) -> dict[str, Path]:
    """rpr-run --emit: node name -> its params file."""
    res = run_tool("rpr-run", str(scenario), "--emit", str(directory), timeout=60)
    assert res.returncode == 0, res.stderr
    assert f"wrote {directory / 'start.sh'}" in res.stdout and f"wrote {directory / 'README.txt'}" in res.stdout
    files = {p.stem: p for p in (directory / "params").glob("*.yaml")}
    assert sorted(files) == sorted(["plant", CONTROLLER, "trajectory", "recorder"])
    for name, path in files.items():
        assert str(path) in res.stdout and list(yaml.safe_load(path.read_text())) == [name]
    assert not (directory / "bag").exists(), "--emit started something"
    return files


def start_by_hand(ros, exe: str, params: Path):
    """The node through its own entry point with the emitted params file, as in a terminal of its own (the
    command line is exactly that: ros.launch with args; nothing is waited for)."""
    return ros.launch(exe, args=["--ros-args", "--params-file", str(params)], summary=False)


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("order", list(ORDERS))
def test_emitted_graph_started_by_hand_in_any_order_gives_rpr_runs_bag(ros, demo_by_hand, order):
    scenario, reference = demo_by_hand
    files = emit(scenario, ros.dir / "emit")
    names, delays = ORDERS[order]
    for i, name in enumerate(names):
        if i:
            time.sleep(delays[i - 1])  # the user's pause between terminals: nothing else is waited for
        start_by_hand(ros, name, files[name])
    ros.wait_for(ros.status_is("done"), timeout=60)
    codes = ros.stop_all()  # the recorder last, as rpr-run does
    assert set(codes.values()) == {0}, (codes, ros.tails())
    assert_same_bag(ros.dir / "emit" / "bag", reference)


@pytest.mark.ros
@pytest.mark.slow
def test_emitted_start_sh_runs_the_graph_and_stops_it_on_sigterm_with_rpr_runs_bag(ros, demo_by_hand):
    scenario, reference = demo_by_hand
    emit(scenario, ros.dir / "emit")
    log = ros.dir / "start.log"
    env = {**tool_env(ros.domain_id), "PATH": os.environ.get("PATH", "")}
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE")  # the script sets LOCALHOST itself
    with open(log, "w") as out:
        script = subprocess.Popen([str(ros.dir / "emit" / "start.sh")], stdout=out, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL, env=env, start_new_session=True)
    try:
        ros.wait_for(ros.status_is("done"), timeout=60, watch=[])
        assert f"ROS_DOMAIN_ID={ros.domain_id}" in log.read_text()
        script.send_signal(signal.SIGTERM)  # as CI cancels, or systemd stops, a launch
        assert script.wait(60) == 0, log.read_text()
    finally:
        if script.poll() is None:
            os.killpg(script.pid, signal.SIGKILL)
            script.wait()
    assert_same_bag(ros.dir / "emit" / "bag", reference)


DEFAULT_ORDERS = {
    "plant_controller_trajectory": (["plant", CONTROLLER, "trajectory"], [3.0, 3.0]),
    "trajectory_plant_controller": (["trajectory", "plant", CONTROLLER], [2.0, 2.0]),
    "controller_trajectory_plant": ([CONTROLLER, "trajectory", "plant"], [1.0, 2.0]),
}
#: the parameters a `ros2 run` user gives on the command line (nothing else: every other default)
DEFAULT_ARGS = {"plant": ["-p", f"duration:={SECONDS}"],
                "trajectory": ["-p", "joint_reference:='{type: setpoint, value: [0, 0.1, 0]}'"], CONTROLLER: []}


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("order", list(DEFAULT_ORDERS))
def test_default_parameters_plant_controller_and_trajectory_in_any_order_run_to_the_end(ros, order):
    names, delays = DEFAULT_ORDERS[order]
    procs = {}
    for i, name in enumerate(names):
        if i:
            time.sleep(delays[i - 1])
        procs[name] = ros.launch(name, args=["--ros-args", *DEFAULT_ARGS[name]], summary=False)
    ros.wait_for(ros.status_is("done"), timeout=60)
    assert ros.stop_all() == dict.fromkeys(names, 0), ros.tails()
    assert "stalled" not in procs["plant"].output()
    assert "rejected" not in procs["plant"].output(), procs["plant"].tail()
