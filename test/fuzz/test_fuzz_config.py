"""Fuzzing every scenario and robot YAML under config/, mutated: keys dropped, renamed, retyped,
values out of range, the YAML syntax broken.

In process (most examples): the validating loader (load_scenario, load_robot) either accepts the file
(a mutation can leave it valid) or raises ConfigError, one line, naming the file and, but for a file
that is not YAML or not a mapping, the key. Nothing else may escape. A handful of examples go through
the real CLI, ``rpr-run <file> --dry-run``: exit 0, or exit 2 with exactly one error line naming the
file and the key, no traceback, no output folder.
"""

from __future__ import annotations

import copy
import math
import re
import subprocess
import sys
from pathlib import Path

import fuzzkit
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from rpr_sim.model.config import ConfigError, config_dir

CONFIG = config_dir()
SCENARIOS = sorted((CONFIG / "scenarios").glob("*.yaml"))
ROBOTS = sorted((CONFIG / "robots").glob("*.yaml"))

#: values a mutation puts where a value was: every YAML type, non-finite, huge, out of range
ODD_VALUES = st.one_of(
    st.sampled_from([None, True, False, "", "fast", "1/0", "10**400", "(-8)**0.5", "pi*1e308", "nan", ".inf",
                     "base", "task_space", "nodes", "rpr", "pendulum",  # names of modules and robots
                     [], {}, [[]], {"a": 1}, 0, -1, 2**63, 1e308, -1e-300, math.inf, -math.inf, math.nan]),
    st.integers(), st.floats(), st.text(max_size=8),
    st.lists(st.floats(allow_nan=False), max_size=4),
)


def _paths(node, prefix=()):
    """Every (path, value) in a YAML tree: keys of mappings and indices of lists."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        yield (*prefix, k), v
        yield from _paths(v, (*prefix, k))


def _parent(tree, path):
    for k in path[:-1]:
        tree = tree[k]
    return tree


@st.composite
def mutated_tree(draw, text: str):
    """The file's YAML tree with one to three structural mutations."""
    tree = yaml.safe_load(text)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in _paths(tree)]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, key = _parent(tree, path), path[-1]
        op = draw(st.sampled_from(["drop", "rename", "retype", "scale", "negate"]))
        value = parent[key]
        if op == "drop":
            del parent[key]
        elif op == "rename" and isinstance(parent, dict):
            parent[f"{key}_x" if draw(st.booleans()) else str(key).upper()] = parent.pop(key)
        elif op == "scale" and isinstance(value, int | float) and not isinstance(value, bool):
            parent[key] = value * draw(st.sampled_from([0, 1e12, -1e12, 1e-12, 2**40]))
        elif op == "negate" and isinstance(value, int | float) and not isinstance(value, bool):
            parent[key] = -value if value else -1
        else:
            parent[key] = draw(ODD_VALUES)
    return yaml.safe_dump(tree, sort_keys=False, allow_unicode=True)


BREAKERS = ["[", "{", ": :", "\n  - ", "'", '"', "&a *b", "!!python/object:os.system", "%", "\0"]


@st.composite
def broken_syntax(draw, text: str):
    """The file's text with its YAML syntax broken in one place (or cut short)."""
    i = draw(st.integers(0, len(text)))
    op = draw(st.sampled_from(["insert", "delete", "truncate", "tab"]))
    if op == "insert":
        return text[:i] + draw(st.sampled_from(BREAKERS)) + text[i:]
    if op == "delete":
        return text[:i] + text[i + draw(st.integers(1, 20)):]
    if op == "tab":
        return text[:i] + "\t" + text[i:]
    return text[:i]


def mutations(files):
    texts = {p: p.read_text() for p in files}

    @st.composite
    def draw_one(draw):
        path = draw(st.sampled_from(files))
        text = texts[path]
        return path, draw(st.one_of(mutated_tree(text), mutated_tree(text), broken_syntax(text)))

    return draw_one()


def expect_config_error(exc: BaseException, path: Path) -> None:
    """One line naming the file, and the key unless the whole file is refused."""
    msg = str(exc)
    assert isinstance(exc, ConfigError), f"{type(exc).__name__} escaped the loader: {msg}"
    assert "\n" not in msg, f"more than one line: {msg!r}"
    assert msg.startswith(f"{path}: "), f"does not start with the file: {msg!r}"
    whole_file = re.search(r"invalid YAML|top level must be a mapping|cannot read", msg)
    assert exc.key or whole_file, f"names no key: {msg!r}"


def _validation_seconds(text: str) -> float:
    """A generous bound for one load: the loader samples the references every 10 ms of the duration
    (a Cartesian one through the IK), so a valid long duration legitimately takes longer."""
    try:
        duration = yaml.safe_load(text).get("duration", 0)
    except Exception:
        duration = 0
    ok = isinstance(duration, int | float) and not isinstance(duration, bool) and 0 < duration <= 3600
    return 20.0 + (0.1 * duration if ok else 0.0)


def load_in_process(loader, path: Path, text: str) -> None:
    path.write_text(text)
    kind, out = fuzzkit.bounded(lambda: loader(path), n_bytes=len(text), constant=64 * 1024 * 1024,
                                seconds=_validation_seconds(text))
    if kind == "raised":
        expect_config_error(out, path)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("config_fuzz")


@settings(max_examples=fuzzkit.examples(40, 1500))
@given(mutations(SCENARIOS))
@fuzzkit.target("config.scenario (in process)")
def test_mutated_scenario_in_process(workdir, case):
    from rpr_sim.tools.scenario import load_scenario

    source, text = case
    load_in_process(load_scenario, workdir / source.name, text)


@settings(max_examples=fuzzkit.examples(40, 2000))
@given(mutations(ROBOTS))
@fuzzkit.target("config.robot (in process)")
def test_mutated_robot_in_process(workdir, case):
    from rpr_sim.model import load_robot

    source, text = case
    load_in_process(load_robot, workdir / f"{source.stem}_m.yaml", text)


def rpr_run_dry(path: Path, cwd: Path) -> subprocess.CompletedProcess:
    from rpr_sim.tools.runner import find_executable

    return subprocess.run([find_executable("rpr-run"), str(path), "--dry-run", "--out", str(cwd / "out")],
                          capture_output=True, text=True, timeout=120, cwd=cwd, stdin=subprocess.DEVNULL)


def expect_cli_refusal(r: subprocess.CompletedProcess, path: Path, cwd: Path, *, key: bool = True) -> None:
    assert "Traceback" not in r.stdout + r.stderr, r.stderr
    assert not (cwd / "out").exists(), "nothing may start on a bad file"
    if r.returncode == 0:
        return  # the mutation left a valid file: --dry-run printed its graph
    assert r.returncode == 2, f"exit {r.returncode}: {r.stderr}"
    lines = [ln for ln in r.stderr.splitlines() if ": error: " in ln]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"rpr-run: error: {path}: "), lines[0]
    if key:
        assert "key '" in lines[0] or re.search(r"invalid YAML|top level must be a mapping", lines[0]), lines[0]


@settings(max_examples=fuzzkit.examples(4, 40))
@given(mutations(SCENARIOS))
@fuzzkit.target("config.scenario (rpr-run --dry-run)")
def test_mutated_scenario_through_the_cli(workdir, case):
    source, text = case
    cwd = workdir / "cli"
    cwd.mkdir(exist_ok=True)
    path = cwd / source.name
    path.write_text(text)
    expect_cli_refusal(rpr_run_dry(path, cwd), path, cwd)


@settings(max_examples=fuzzkit.examples(3, 30))
@given(mutations(ROBOTS))
@fuzzkit.target("config.robot (rpr-run --dry-run)")
def test_mutated_robot_through_the_cli(workdir, case):
    source, text = case
    cwd = workdir / "cli_robot"
    cwd.mkdir(exist_ok=True)
    robot = cwd / f"{source.stem}_m.yaml"
    robot.write_text(text)
    scenario = cwd / "s.yaml"
    base = "adaptive_pendulum_setpoint.yaml" if source.stem == "pendulum" else "demo.yaml"
    tree = yaml.safe_load((CONFIG / "scenarios" / base).read_text())
    tree = copy.deepcopy(tree)
    tree["robot"] = str(robot)
    scenario.write_text(yaml.safe_dump(tree, sort_keys=False))
    r = rpr_run_dry(scenario, cwd)
    expect_cli_refusal(r, scenario, cwd)
    if r.returncode:
        assert str(robot) in r.stderr, r.stderr  # the robot file is named too


def test_the_cli_target_runs_with_this_python():
    assert Path(sys.executable).parent.joinpath("rpr-run").exists()
