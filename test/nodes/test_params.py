"""Bad parameters make a node exit non-zero with one line naming the parameter; --help works for every
entry point; an unexpected command-line argument exits 2; a missing peer fails after ready_timeout
naming what is missing."""

from __future__ import annotations

import subprocess
from importlib.metadata import distribution

import numpy as np
import pytest
import yaml

from rpr_interfaces import convert as C
from rpr_interfaces import topics as T
from rpr_sim.tools.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK
from rpr_sim.tools.runner import find_executable

ENTRY_POINTS = sorted(e.name for e in distribution("rpr_arm").entry_points if e.group == "console_scripts")
NODES = [e for e in ENTRY_POINTS if not e.startswith("rpr-")]
DEMO_REF = "{type: sum_of_sines, offset: [0.0, 0.05, 0.0], amplitude: [0.4, 0.05, 0.5], frequency_hz: [0.3, 0.25, 0.4]}"
PLANE = "{type: spring_plane, axis: z, side: -1, position: 0.5, stiffness: 1000}"

# (id, exe, params, words the error line must contain)
BAD = [
    ("unknown", "plant", {"bogus_gain": 1.0}, ["unknown parameter", "'bogus_gain'"]),
    ("wrong_type", "plant", {"dt": "fast"}, ["'dt'", "type"]),
    ("wrong_type_int", "plant", {"substeps": 1.5}, ["'substeps'", "INTEGER"]),
    ("out_of_range", "plant", {"dt": -1.0}, ["'dt'", "out of range"]),
    ("out_of_range_int", "plant", {"substeps": 0}, ["'substeps'", "range"]),
    ("bad_choice", "plant", {"mode": "fast"}, ["'mode'", "lockstep, realtime"]),
    ("bad_robot", "plant", {"robot": "no_such_robot"}, ["'robot'", "no_such_robot"]),
    ("initial_q_length", "plant", {"initial_q": [0.0, 0.0]}, ["'initial_q'", "3"]),
    ("initial_q_limits", "plant", {"initial_q": [0.0, 0.5, 0.0]}, ["'initial_q'", "joint2", "limits"]),
    ("common_choice", "plant", {"executor": "multi"}, ["'executor'"]),
    ("common_range", "environment", {"ready_timeout": 0.0}, ["'ready_timeout'", "range"]),
    ("contact_unknown_key", "environment", {"contact": PLANE[:-1] + ", bogus_key: 1}"},
     ["'contact'", "'bogus_key'", "unknown key"]),
    ("contact_not_yaml", "environment", {"contact": "{type: spring_plane, axis: [z"}, ["'contact'", "YAML"]),
    ("contact_bad_type", "environment", {"contact": "{type: jelly}"}, ["'contact'", "jelly"]),
    ("trajectory_robot", "trajectory", {"robot": "no_such_robot", "joint_reference": DEMO_REF},
     ["'robot'", "no_such_robot"]),
    ("trajectory_nothing", "trajectory", {}, ["joint_reference"]),
    ("controller_negative_gain", "joint_pd_gravity", {"KP": [-1.0, 10.0, 10.0]}, ["KP"]),
    ("controller_wrong_type", "joint_pd_gravity", {"KP": "high"}, ["'KP'", "type"]),
    ("controller_choice", "joint_pd_gravity", {"velocity_feedback": "psychic"}, ["velocity_feedback"]),
    ("sensor_negative", "plant", {"sensor_effort_std": [0.1, -0.2, 0.0]}, ["'sensor_effort_std'", ">= 0"]),
    ("sensor_length", "plant", {"sensor_position_std": [1e-5, 1e-5]}, ["'sensor_position_std'", "3 numbers"]),
    ("sensor_seed_range", "plant", {"sensor_seed": -1}, ["'sensor_seed'", "range"]),
    ("recorder_no_bag", "recorder", {"topics": ["/clock"]}, ["'bag_dir'"]),
    ("recorder_unknown_topic", "recorder", {"bag_dir": "bag", "topics": ["/no_such_topic"]},
     ["'topics'", "/no_such_topic"]),
]


def error_lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ": error: " in ln]


OUTSIDE = "{type: setpoint_sequence, times: [0.0, 5.0], values: [[0, 0, 0], [0, 0.3, 0]]}"  # q2 = 0.3 m at 5 s


@pytest.fixture(scope="module")
def bad_runs(tmp_path_factory, entry_points_run):
    """Every bad-parameter case at once (four processes at a time), in one claimed domain; none of
    them gets as far as a publisher."""
    from rpr_sim.tools.domain import claim_domain
    from rpr_sim.tools.runner import child_env

    base = tmp_path_factory.mktemp("bad_params")
    jobs = {key: {"exe": exe, "params": {"ready_timeout": 5.0, **params}, "summary": False}
            for key, exe, params, _ in BAD}
    jobs["outside"] = {"exe": "trajectory", "params": {"joint_reference": OUTSIDE, "duration": 10.0}}
    # the same reference over 4 s is fine: it then waits for /clock, and times out
    jobs["inside"] = {"exe": "trajectory", "params": {"joint_reference": OUTSIDE, "duration": 4.0,
                                                       "ready_timeout": 0.5}}
    jobs["cli_yaml"] = {"exe": "environment", "args": ["--ros-args", "-p", f"contact:={PLANE}"]}
    jobs["cli_missing_file"] = {"exe": "plant", "args": ["--ros-args", "--params-file", str(base / "nowhere.yaml")]}
    jobs["cli_p"] = {"exe": "plant", "args": ["--ros-args", "-p", "dt:=-0.5"]}
    with claim_domain() as claim:
        return entry_points_run(jobs, base, child_env(claim.domain_id))


@pytest.mark.ros
@pytest.mark.parametrize(("exe", "params", "words"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_parameter_exits_2_naming_it(bad_runs, request, exe, params, words):
    proc = bad_runs[request.node.callspec.id]
    out = proc.output()
    assert proc.returncode == EXIT_BAD_INPUT, proc.tail()
    lines = error_lines(out)
    assert len(lines) == 1, f"expected one error line:\n{out}"
    assert lines[0].startswith(f"{exe}: error: "), lines[0]
    for w in words:
        assert w in lines[0], f"{w!r} not in {lines[0]!r}"
    assert "Traceback" not in out


@pytest.mark.ros
def test_reference_outside_the_joint_limits_is_refused_at_start_naming_it_and_the_time(bad_runs):
    proc = bad_runs["outside"]
    assert proc.returncode == EXIT_BAD_INPUT, proc.tail()
    (line,) = error_lines(proc.output())
    assert "'joint_reference'" in line and "t = 5 s" in line and "joint 2" in line and "upper limit" in line, line
    ok = bad_runs["inside"]  # inside the horizon only: accepted, then no /clock
    assert ok.returncode == EXIT_FAILED and "/clock has no publisher" in ok.output(), ok.tail()


@pytest.mark.ros
def test_bad_command_line_parameter_exits_2_naming_it(bad_runs):
    """-p values rcl cannot parse, a params file that does not exist, and a -p override out of range:
    one error line, exit 2, no traceback."""
    for key, word in (("cli_yaml", "contact:="), ("cli_missing_file", "nowhere.yaml"), ("cli_p", "'dt'")):
        proc = bad_runs[key]
        assert proc.returncode == EXIT_BAD_INPUT, proc.tail()
        lines = error_lines(proc.output())
        assert len(lines) == 1 and word in lines[0], proc.tail()
        assert "Traceback" not in proc.output(), proc.tail()


def _run_all(cmds: dict[str, list[str]], env: dict[str, str], cwd) -> dict[str, subprocess.CompletedProcess]:
    procs = {k: subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=cwd)
             for k, c in cmds.items()}
    out = {}
    for k, p in procs.items():
        stdout, stderr = p.communicate(timeout=120)
        out[k] = subprocess.CompletedProcess(cmds[k], p.returncode, stdout, stderr)
    return out


@pytest.mark.ros
def test_help_works_for_every_entry_point(ros):
    assert {"plant", "environment", "trajectory", "recorder", "joint_pd_gravity", "rpr-run"} <= set(ENTRY_POINTS)
    res = _run_all({e: [find_executable(e), "--help"] for e in ENTRY_POINTS}, ros.env, ros.dir)
    for exe, r in res.items():
        assert r.returncode == EXIT_OK, f"{exe} --help exited {r.returncode}\n{r.stderr}"
        assert r.stdout.startswith("usage:"), f"{exe}: {r.stdout[:200]}"
        if exe in NODES:
            assert f"ros2 run rpr_arm {exe} " in r.stdout
            assert "parameters:" in r.stdout and "ready_timeout" in r.stdout
            assert "exit codes:" in r.stdout


@pytest.mark.ros
def test_unexpected_cli_argument_exits_2(ros):
    # an option and a stray positional before --ros-args (the tools need their positional to get that far)
    cmds = {e: [find_executable(e), "--no-such-option", "stray", "--ros-args", "-p", "dt:=0.001"]
            for e in ENTRY_POINTS}
    res = _run_all(cmds, ros.env, ros.dir)
    for key, r in res.items():
        assert r.returncode == EXIT_BAD_INPUT, f"{key} exited {r.returncode}\n{r.stdout}\n{r.stderr}"
        assert "--no-such-option" in r.stderr, f"{key}: {r.stderr}"
        if key in NODES:
            assert f"{key}: error: unexpected argument" in r.stderr, r.stderr
        assert "Traceback" not in r.stderr


@pytest.mark.ros
def test_missing_peer_fails_after_ready_timeout_naming_it(ros):
    """The plant's /effort_command is matched (the probe publishes it), but the peers it must hear on
    /rpr/ready never start: exit 1 after ready_timeout, naming them; it never runs."""
    cmd = ros.publisher(T.EFFORT_COMMAND)
    # long enough for discovery (usually < 0.6 s, up to 2.4 s), short for a test
    proc = ros.launch("plant", {"peers": ["ghost_controller", "recorder"], "ready_timeout": 4.0})
    ros.wait_for(ros.matched(cmd))  # so the failure is about the peers, not the topics
    proc.wait(30.0)
    assert proc.returncode == EXIT_FAILED, proc.tail()
    (line,) = error_lines(proc.output())
    assert line.startswith("plant: error: ") and "after 4 s" in line, line
    assert "ghost_controller" in line and "recorder" in line, line
    assert T.EFFORT_COMMAND not in line, line
    ros.spin(0.2)
    assert "running" not in ros.status
    summary = proc.summary()
    assert summary["exit_code"] == EXIT_FAILED and summary["steps"] == 0


UNMATCHED = [  # (exe, params, what the error line must name); each alone in its domain, nobody publishes
    ("plant", {}, [f"{T.EFFORT_COMMAND} has no publisher"]),
    ("trajectory", {"joint_reference": DEMO_REF}, [f"{T.CLOCK} has no publisher"]),
    ("joint_pd_gravity", {}, [f"{T.JOINT_STATES} has no publisher", f"{T.JOINT_REFERENCE} has no publisher"]),
    ("environment", {"contact": PLANE, "expected_subscribers": [f"{T.CONTACT_WRENCH}=1"]},
     [f"{T.CONTACT_WRENCH} has 0 of 1 subscribers", f"{T.EE_POSE} has no publisher"]),
    ("recorder", {"bag_dir": "bag", "topics": [T.JOINT_STATES]}, [f"{T.JOINT_STATES} has no publisher"]),
]


@pytest.fixture(scope="module")
def unmatched_runs(tmp_path_factory, entry_points_run):
    """Each UNMATCHED node alone in its own claimed domain, all at once."""
    from contextlib import ExitStack

    from rpr_sim.tools.domain import claim_domain
    from rpr_sim.tools.runner import child_env

    base = tmp_path_factory.mktemp("unmatched")
    with ExitStack() as stack:
        jobs = {exe: {"exe": exe, "params": {**params, "ready_timeout": 1.0},
                      "env": child_env(stack.enter_context(claim_domain()).domain_id)} for exe, params, _ in UNMATCHED}
        return entry_points_run(jobs, base, {}, parallel=len(jobs))


@pytest.mark.ros
@pytest.mark.parametrize(("exe", "words"), [(u[0], u[2]) for u in UNMATCHED], ids=[u[0] for u in UNMATCHED])
def test_unmatched_topics_fail_after_ready_timeout_naming_the_topic(unmatched_runs, exe, words):
    proc = unmatched_runs[exe]
    assert proc.returncode == EXIT_FAILED, proc.tail()
    (line,) = error_lines(proc.output())
    assert line.startswith(f"{exe}: error: ") and "peers missing after 1 s" in line, line
    for w in words:
        assert w in line, f"{w!r} not in {line!r}"
    assert proc.summary()["exit_code"] == EXIT_FAILED
    if exe == "recorder":  # it still closed its (empty) bag
        bag = proc.log.parents[1] / "bag"
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert meta["message_count"] == 0


@pytest.mark.ros
def test_robot_name_is_not_shadowed_by_a_directory_in_the_working_directory(ros):
    """`robot: rpr` names config/robots/rpr.yaml even when the node runs where a folder rpr/ exists."""
    (ros.dir / "rpr").mkdir()
    clock = ros.publisher(T.CLOCK)
    ros.subscribe(T.JOINT_REFERENCE)
    ros.launch("trajectory", {"robot": "rpr", "joint_reference": "{type: setpoint, value: [0.1, 0.0, 0.2]}",
                              "expected_subscribers": [f"{T.JOINT_REFERENCE}=1"]},
               ready=[ros.node_ready("trajectory"), ros.matched(clock)])
    from rosgraph_msgs.msg import Clock

    clock.publish(Clock())
    ros.wait_for(ros.got(T.JOINT_REFERENCE))
    np.testing.assert_array_equal(ros.messages[T.JOINT_REFERENCE][0].points[0].positions, [0.1, 0.0, 0.2])
    assert C.stamp_ns(ros.messages[T.JOINT_REFERENCE][0].header.stamp) == 0
    assert ros.stop_all() == {"trajectory": 0}
