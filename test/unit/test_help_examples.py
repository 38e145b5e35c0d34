"""Every --help example of every rpr_arm entry point pastes into bash as it is: each line splits with shlex
(balanced quotes, comments dropped), names an entry point, and each -p name:=value of a node is what rcl's
parser takes for that parameter (a YAML mapping only as a quoted string, a list of one type, the declared
type: 5.0 for a double, not 5), and rcl itself parses the --ros-args. A node's YAML-valued string
parameters (references, contact model) are parsed and validated as the node does at start."""

from __future__ import annotations

import shlex
import sys
from importlib.metadata import distribution

import pytest
import yaml

ENTRY_POINTS = {ep.name: ep for ep in distribution("rpr_arm").entry_points if ep.group == "console_scripts"}
NODE_MODULES = {"plant": "rpr_sim.nodes.plant", "trajectory": "rpr_sim.nodes.trajectory",
                "recorder": "rpr_sim.nodes.recorder", "environment": "rpr_sim.nodes.environment"}
OTHER_COMMANDS = {"check_urdf"}  # urdfdom's checker (rpr-urdf's example)
SEPARATORS = {"&&", "||", ";", "|"}


def is_node(name: str) -> bool:
    return name in NODE_MODULES or ENTRY_POINTS[name].value.startswith("rpr_controllers.nodes.")


def declared_params(name: str, scheme: str | None = None) -> dict:
    """The parameters node ``name`` declares; the generic ``controller`` declares its law's, the one its
    ``-p scheme:=`` names (``scheme``), or none without one."""
    import importlib

    from rpr_sim.nodes.common import COMMON_PARAMS

    if name in NODE_MODULES:
        params = importlib.import_module(NODE_MODULES[name]).PARAMS
    else:
        from rpr_controllers.base import load_law
        from rpr_controllers.nodes.base import NODE_PARAMS, law_params, scheme_param

        law = scheme if name == "controller" else name
        params = (scheme_param(law or ""), *NODE_PARAMS, *(law_params(load_law(law)) if law else ()))
    return {p.name: p for p in (*params, *COMMON_PARAMS)}


def help_text(name: str, capsys, monkeypatch) -> str:
    monkeypatch.setattr(sys, "argv", [name, "--help"])
    try:
        ENTRY_POINTS[name].load()()
    except SystemExit as exc:
        assert exc.code in (0, None), f"{name} --help exited with {exc.code}"
    return capsys.readouterr().out


def examples(text: str) -> list[str]:
    """The lines of the 'examples' block (from a line starting with 'examples' to the next blank line)."""
    out, inside = [], False
    for line in text.splitlines():
        if line.startswith("examples"):
            inside = True
        elif inside and not line.strip():
            inside = False
        elif inside:
            out.append(line.strip())
    return out


def commands(line: str) -> list[list[str]]:
    """shlex words of each command of a shell line (split at && || ; |)."""
    words = shlex.split(line, comments=True)
    out: list[list[str]] = [[]]
    for w in words:
        if w in SEPARATORS:
            out.append([])
        else:
            out[-1].append(w)
    return [c for c in out if c]


def rcl_value_problem(value: str, type_name: str) -> str | None:
    """Why rcl's -p parser (or the node's declared type) refuses this value text, or None."""
    try:
        v = yaml.safe_load(value)
    except yaml.YAMLError as exc:
        return f"not YAML: {exc}"
    if isinstance(v, dict):
        return "a YAML mapping: rcl refuses it ('Unknown YAML event'); quote it as a string, e.g. \"name:='{...}'\""
    if isinstance(v, list):
        kinds = {type(x) for x in v}
        if len(kinds) > 1:
            return f"a list of mixed types {sorted(k.__name__ for k in kinds)}: rcl refuses it (write 0.0, not 0)"
        want = {"double[]": float, "string[]": str}.get(type_name)
        if want is None or not v or kinds != {want}:
            return f"a list of {sorted(k.__name__ for k in kinds)} for a {type_name} parameter"
        return None
    want = {"double": float, "integer": int, "bool": bool, "string": str}[type_name] if "[" not in type_name else list
    if type(v) is not want:
        return f"{type(v).__name__} {v!r} for a {type_name} parameter"
    return None


def test_every_entry_point_is_listed():
    assert {"plant", "trajectory", "recorder", "environment", "joint_pd_gravity", "rpr-run"} <= set(ENTRY_POINTS)


@pytest.mark.parametrize("name", sorted(ENTRY_POINTS))
def test_help_examples_paste_into_bash_and_parse_as_rcl_parses_them(name, capsys, monkeypatch):
    lines = examples(help_text(name, capsys, monkeypatch))
    if is_node(name):
        assert lines, f"{name} --help has no examples"
    for line in lines:
        try:
            cmds = commands(line)
        except ValueError as exc:
            pytest.fail(f"{name}: {line!r} does not split in bash: {exc}")
        assert cmds, line
        for words in cmds:
            exe = words[0]
            assert exe in ENTRY_POINTS or exe in OTHER_COMMANDS, f"{name}: {line!r}: unknown command {exe!r}"
            if exe in ENTRY_POINTS and is_node(exe):
                check_node_arguments(exe, words[1:], line)


def check_node_arguments(exe: str, args: list[str], line: str) -> None:
    if not args:
        return
    assert args[0] == "--ros-args", f"{line!r}: parameters go after --ros-args"
    ros_args = args[1:]
    schemes = [w.partition(":=")[2] for i, w in enumerate(ros_args) if w.startswith("scheme:=") and i
               and ros_args[i - 1] == "-p"]
    declared = declared_params(exe, schemes[-1] if schemes else None)
    for i, word in enumerate(ros_args):
        if word != "-p":
            continue
        assert i + 1 < len(ros_args), line
        name, sep, value = ros_args[i + 1].partition(":=")
        assert sep, f"{line!r}: -p {ros_args[i + 1]!r} is not name:=value"
        assert name in declared, f"{line!r}: {exe} declares no parameter {name!r}"
        problem = rcl_value_problem(value, declared[name].type_name())
        assert problem is None, f"{line!r}: -p {name}: {problem}"
        check_yaml_parameter(exe, name, yaml.safe_load(value), line)
    # a params file is written by the line's first command (rpr-run --emit): rcl parses the rest here
    files = {i for i, w in enumerate(ros_args) if w == "--params-file"}
    rcl_parses(["--ros-args", *(w for i, w in enumerate(ros_args) if i not in files and i - 1 not in files)], line)


def check_yaml_parameter(exe: str, name: str, text, line: str) -> None:
    """The YAML-valued string parameters, read as the node reads them at start."""
    if exe == "trajectory" and name.endswith("_reference"):
        from rpr_sim.model import load_robot
        from rpr_sim.nodes.trajectory import parse_reference

        model = load_robot("rpr")
        kind = name[: -len("_reference")]
        parse_reference(text, kind, model.nq if kind == "joint" else 3, model, 10.0)
    elif exe == "environment" and name == "contact":
        from rpr_sim.nodes.environment import parse_contact

        parse_contact(text)


def rcl_parses(args: list[str], line: str) -> None:
    import rclpy  # a requirement: its absence is a failure, not a skip

    ctx = rclpy.Context()
    try:
        rclpy.init(args=["example", *args], context=ctx)
    except Exception as exc:  # rclpy's RCLError
        pytest.fail(f"{line!r}: rcl refuses the arguments: {exc}")
    finally:
        if ctx.ok():
            rclpy.shutdown(context=ctx)


@pytest.mark.parametrize("value,type_name,ok", [
    ("{type: setpoint, value: [0, 0.1, 0]}", "string", False),
    ("'{type: setpoint, value: [0, 0.1, 0]}'", "string", True),
    ("[0, 0.5, 0]", "double[]", False),
    ("[0.0, 0.5, 0.0]", "double[]", True),
    ("2", "double", False),
    ("2.0", "double", True),
    ("[/clock, /joint_states]", "string[]", True),
])
def test_the_checker_refuses_what_rcl_refuses(value, type_name, ok):
    assert (rcl_value_problem(value, type_name) is None) is ok
