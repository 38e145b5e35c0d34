"""The law plugin API: a law is found by its rpr_arm.laws entry point or a module:Class path, and a law
that breaks the contract (no compute, a bad PARAMS entry, NaN torques, ...) is refused at load with one
line naming the law and what is wrong: by load_law, by a scenario (rpr-run exits 2) and by the controller
node (exit 2). rpr-run --list-laws lists every law with its package; the test kit's contract check
passes the built-in laws and finds what is wrong with broken ones.

The broken laws live in a module written to a temporary folder (imported by its module:Class path), so
that nothing here is registered in the venv."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from rpr_controllers import plugins
from rpr_controllers.base import (
    ControlLaw,
    LawError,
    ParameterError,
    ParamSpec,
    check_law_class,
    check_law_runs,
    load_law,
)
from rpr_controllers.nodes.base import scheme_of_args
from rpr_sim.model import load_robot
from rpr_sim.model.config import ConfigError
from rpr_sim.tools import runner
from rpr_sim.tools.cli import EXIT_BAD_INPUT, EXIT_OK, run_cli
from rpr_sim.tools.runner import find_executable
from rpr_sim.tools.scenario import load_scenario

BUILTIN = ["adaptive", "admittance", "compliance", "force_control", "joint_inverse_dynamics", "joint_pd_gravity",
           "op_inverse_dynamics", "op_pd_gravity", "parallel_force_position"]

LAWS = '''
import numpy as np
from rpr_controllers.base import ControlLaw, ParamSpec


class Good(ControlLaw):
    """A PD law on the joint error, for the tests."""
    NAME = "good_pd"
    PARAMS = (ParamSpec("KP", "vector", 10.0, "K_P on q_d - q", min=0.0),)

    def compute(self, t, state, reference, wrench):
        return self.p["KP"] * (reference.joint[0] - state.q)


class NoCompute(ControlLaw):
    NAME = "no_compute"


class BadKind(Good):
    PARAMS = (ParamSpec("KP", "tensor", 10.0, "K_P"),)


class NoDescription(Good):
    PARAMS = (ParamSpec("KP", "vector", 10.0, ""),)


class Twice(Good):
    PARAMS = (ParamSpec("KP", "vector", 10.0, "K_P"), ParamSpec("KP", "scalar", 1.0, "again"))


class BadChoice(Good):
    PARAMS = (ParamSpec("mode_of", "choice", "fast", "how", choices=("slow", "safe")),)


class NotASpec(Good):
    PARAMS = ({"name": "KP"},)


class Reserved(Good):
    PARAMS = (ParamSpec("robot", "scalar", 1.0, "clashes with the node's own"),)

    def compute(self, t, state, reference, wrench):
        return np.zeros(self.nq)


class NaNTorque(Good):
    def compute(self, t, state, reference, wrench):
        return np.full(self.nq, np.nan)


class WrongSize(Good):
    def compute(self, t, state, reference, wrench):
        return np.zeros(self.nq + 1)


class Raises(Good):
    def compute(self, t, state, reference, wrench):
        raise KeyError("gain")


class NaNAwayFromRest(Good):
    """Finite at rest mid-range (the load-time probe), NaN wherever q̇ is not zero."""
    def compute(self, t, state, reference, wrench):
        return np.sqrt(-np.abs(state.qd)) + super().compute(t, state, reference, wrench)


class TakesNaN(Good):
    """Replaces a non-finite reference by zero: a torque from a bad reference."""
    def compute(self, t, state, reference, wrench):
        q_d = np.nan_to_num(np.resize(reference.joint[0], self.nq), nan=0.0, posinf=0.0, neginf=0.0)
        return self.p["KP"] * (q_d - state.q)


class Unvalidated(Good):
    """Takes any KP at run time, unchecked."""
    def check_param(self, name, value):
        return value


class NotALaw:
    NAME = "plain"

    def compute(self, t, state, reference, wrench):
        return np.zeros(3)


class PlainWithInit:
    PARAMS = ()
    NEEDS = frozenset({"joint"})

    def __init__(self, gain):
        self.gain = gain

    def compute(self, t, state, reference, wrench):
        return np.zeros(3)

    def diagnostics(self):
        return [], np.zeros(0)

    def reset(self):
        pass


class Plain:
    """A law that keeps the contract without deriving from ControlLaw: tau = KP (q_d - q)."""

    PARAMS = (ParamSpec("KP", "vector", 5.0, "stiffness", min=0.0),)
    NEEDS = frozenset({"joint"})

    def compute(self, t, state, reference, wrench):
        self.error = reference.joint[0] - state.q
        return self.p["KP"] * self.error

    def diagnostics(self):
        return ["error_" + str(i) for i in range(len(self.error))], self.error

    def reset(self):
        self.error = np.zeros(self.nq)


not_a_class = 42
'''


@pytest.fixture(scope="module")
def laws_dir(tmp_path_factory) -> Path:
    """A folder with the module rpr_test_laws (imported as rpr_test_laws:<Class>), on sys.path."""
    d = tmp_path_factory.mktemp("laws")
    (d / "rpr_test_laws.py").write_text(LAWS)
    sys.path.insert(0, str(d))
    yield d
    sys.path.remove(str(d))
    sys.modules.pop("rpr_test_laws", None)


def one_line(text: str) -> str:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1, lines
    return lines[0]


# --- finding a law -------------------------------------------------------------------------------------

def test_the_nine_built_in_schemes_are_registered_entry_points_of_rpr_arm():
    entries = {e.name: e for e in plugins.registered() if e.package.startswith("rpr_arm ")}
    assert sorted(entries) == BUILTIN
    for name in BUILTIN:
        assert entries[name].target == f"rpr_controllers.{name}:LAW"
        assert load_law(name) is __import__(f"rpr_controllers.{name}", fromlist=["LAW"]).LAW


def test_a_module_class_path_names_a_law(laws_dir):
    law = load_law("rpr_test_laws:Good")
    assert law.__name__ == "Good" and law.NAME == "good_pd"
    assert plugins.is_path("a.b:C.D") and not plugins.is_path("joint_pd_gravity") and not plugins.is_path("a:")


def test_a_path_that_names_nothing_is_one_line(laws_dir):
    with pytest.raises(ValueError) as info:
        load_law("rpr_no_such_module:Law")
    assert one_line(str(info.value)).startswith("law 'rpr_no_such_module:Law': cannot import rpr_no_such_module")
    with pytest.raises(ValueError, match=r"^law 'rpr_test_laws:Missing': rpr_test_laws has no Missing$"):
        load_law("rpr_test_laws:Missing")


def test_a_name_two_packages_register_differently_is_refused_naming_both(monkeypatch):
    twice = (plugins.LawEntry("pd", "a.laws:PD", "pkg-a 1.0"), plugins.LawEntry("pd", "b.laws:PD", "pkg-b 2.0"))
    monkeypatch.setattr(plugins, "registered", lambda: twice)
    with pytest.raises(ValueError) as info:
        load_law("pd")
    line = one_line(str(info.value))
    assert line.startswith("law 'pd' is registered twice: ") and "pkg-a 1.0" in line and "pkg-b 2.0" in line


def test_a_registered_law_is_loaded_through_its_entry_point(monkeypatch, laws_dir):
    entry = plugins.LawEntry("good_pd", "rpr_test_laws:Good", "rpr-test-laws 0.1")
    monkeypatch.setattr(plugins, "registered", lambda: (entry,))
    assert load_law("good_pd").__name__ == "Good"


# --- the contract, at load -------------------------------------------------------------------------------

BROKEN = [  # (class, words of the one line after "law 'rpr_test_laws:<class>'")
    ("NoCompute", "has no compute(t, state, reference, wrench) of its own"),
    ("BadKind", "parameter 'KP': kind 'tensor' is none of scalar, vector, matrix, bool, choice"),
    ("NoDescription", "parameter 'KP' has no description"),
    ("Twice", "parameter 'KP' is declared twice in PARAMS"),
    ("BadChoice", "parameter 'mode_of': default 'fast' is not one of its choices ['slow', 'safe']"),
    ("NotASpec", "PARAMS[0] is a dict, not a rpr_controllers.base.ParamSpec"),
    ("NotALaw", "rpr_test_laws.NotALaw does not derive from rpr_controllers.base.ControlLaw and has no PARAMS, "
                "NEEDS, diagnostics, reset"),
    ("PlainWithInit", "rpr_test_laws.PlainWithInit has an __init__ of its own: derive from "
                      "rpr_controllers.base.ControlLaw"),
    ("not_a_class", "is a int, not a class"),
]


@pytest.mark.parametrize(("cls", "words"), BROKEN, ids=[b[0] for b in BROKEN])
def test_a_law_that_breaks_the_contract_is_refused_at_load_in_one_line(laws_dir, cls, words):
    with pytest.raises(LawError) as info:
        load_law(f"rpr_test_laws:{cls}")
    line = one_line(str(info.value))
    assert line.startswith(f"law 'rpr_test_laws:{cls}'") and words in line, line


TORQUE = [
    ("NaNTorque", "compute gives a non-finite torque [nan, nan, nan] at rest mid-range"),
    ("WrongSize", "compute returned array([0., 0., 0., 0.]), not 3 torques"),
    ("Raises", "compute failed at rest mid-range: KeyError: 'gain'"),
]


@pytest.mark.parametrize(("cls", "words"), TORQUE, ids=[t[0] for t in TORQUE])
def test_a_law_whose_torque_is_no_torque_is_refused_when_built(laws_dir, cls, words):
    law = load_law(f"rpr_test_laws:{cls}")  # the class keeps the contract; its step does not
    with pytest.raises(LawError) as info:
        check_law_runs(law, load_robot("rpr"), {}, label=cls)
    line = one_line(str(info.value))
    assert line.startswith(f"law '{cls}': ") and words in line, line


def test_every_built_in_law_passes_the_load_checks():
    for name in BUILTIN:
        check_law_runs(load_law(name), load_robot("rpr"))


def test_a_class_that_keeps_the_contract_without_the_base_class_is_a_law(laws_dir):
    from rpr_sim.model import load_robot

    law_cls = load_law("rpr_test_laws:Plain")
    assert issubclass(law_cls, ControlLaw) and law_cls.NAME == "Plain" and law_cls.__name__ == "Plain"
    model = load_robot("rpr")
    check_law_runs(law_cls, model, {"KP": [1.0, 2.0, 3.0]})
    law = law_cls(model, {"KP": [1.0, 2.0, 3.0]})
    assert law.check_param("KP", 7.0).tolist() == [7.0, 7.0, 7.0]
    with pytest.raises(ParameterError, match="KP"):
        law.set_param("KP", -1.0)


def test_the_class_check_refuses_a_bad_name_and_bad_needs():
    class Named(ControlLaw):
        NAME = "not a name"

        def compute(self, t, state, reference, wrench):
            return np.zeros(self.nq)

    with pytest.raises(LawError, match=r"^law 'x': NAME 'not a name' is not an identifier"):
        check_law_class(Named, "x")
    Named.NAME, Named.NEEDS = "named", ["joint"]
    with pytest.raises(LawError, match=r"^law 'x': NEEDS \['joint'\] is not a set of input kinds"):
        check_law_class(Named, "x")
    Named.NEEDS, Named.PARAMS = frozenset({"joint"}), (ParamSpec("k", "scalar", 1.0, "k", min=2.0, max=1.0),)
    with pytest.raises(LawError, match=r"^law 'x': parameter 'k': min 2 > max 1$"):
        check_law_class(Named, "x")
    Named.PARAMS = (ParamSpec("k", "scalar", "high", "k"),)
    with pytest.raises(LawError, match=r"^law 'x': default of k: expected numbers, got 'high'$"):
        check_law_class(Named, "x")


# --- a scenario names a plugin law; rpr-run refuses a broken one with exit 2 ---------------------------------

def scenario_with(tmp_path: Path, scheme: str, params: dict | None = None) -> Path:
    data = yaml.safe_load((Path(__file__).parents[2] / "config" / "scenarios" / "joint_pd_gravity.yaml").read_text())
    data["controller"] = {"scheme": scheme, "params": params or {}}
    data["duration"] = 0.01
    path = tmp_path / "plugin_law.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_a_scenario_names_a_plugin_law_as_a_built_in_one(laws_dir, tmp_path):
    sc = load_scenario(scenario_with(tmp_path, "rpr_test_laws:Good", {"KP": [5.0, 5.0, 5.0]}))
    (node,) = [n for n in runner.graph_spec(sc, tmp_path, "lockstep") if n.exe == "controller"]
    assert node.name == "good_pd" and node.params["scheme"] == "rpr_test_laws:Good"
    assert node.params["KP"] == [5.0, 5.0, 5.0]


def test_the_example_plugin_is_a_scheme_of_the_venv():
    """make venv installs examples/sliding_mode_law, which registers sliding_mode."""
    (entry,) = [e for e in plugins.registered() if e.name == "sliding_mode"]
    assert entry.package.startswith("rpr-sliding-mode-law ") and entry.target == "sliding_mode_law.law:SlidingMode"


@pytest.mark.parametrize(("cls", "words"), [("NoCompute", "has no compute"), ("BadKind", "kind 'tensor'"),
                                            ("NaNTorque", "non-finite torque"), ("Missing", "has no Missing")])
def test_rpr_run_refuses_a_broken_law_with_one_line_and_exit_2(laws_dir, tmp_path, capsys, cls, words):
    path = scenario_with(tmp_path, f"rpr_test_laws:{cls}")
    out = tmp_path / "out"
    assert run_cli("rpr-run", runner._main, [str(path), "--in-process", "--out", str(out)]) == EXIT_BAD_INPUT
    line = one_line(capsys.readouterr().err)
    assert line.startswith(f"rpr-run: error: {path}: key 'controller': law 'rpr_test_laws:{cls}'") and words in line
    assert not (out / "bag").exists()


@pytest.mark.parametrize("how", [[], ["--emit", "EMIT"]], ids=["graph", "emit"])
def test_rpr_run_refuses_a_law_parameter_named_as_the_nodes_own_before_a_graph_starts(laws_dir, tmp_path, capsys,
                                                                                       how):
    path = scenario_with(tmp_path, "rpr_test_laws:Reserved")
    out = tmp_path / "out"
    args = [str(path), "--out", str(out), *(str(tmp_path / "emit") if a == "EMIT" else a for a in how)]
    assert run_cli("rpr-run", runner._main, args) == EXIT_BAD_INPUT
    line = one_line(capsys.readouterr().err)
    assert line == (f"rpr-run: error: {path}: key 'controller': law 'good_pd': parameter 'robot' is one of the "
                    "controller node's own (rename it)"), line
    assert not (out / "bag").exists() and not (tmp_path / "emit").exists()


def test_rpr_run_lists_every_law_with_its_package(capsys):
    assert run_cli("rpr-run", runner._main, ["--list-laws"]) == EXIT_OK
    rows = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    for name in BUILTIN:
        assert " rpr_arm 0.1.0 " in rows[name] and f"rpr_controllers.{name}:LAW" in rows[name]
    assert "rpr-sliding-mode-law" in rows["sliding_mode"] and "Sliding-mode control" in rows["sliding_mode"]


def test_list_laws_shows_a_broken_plugin_and_why(monkeypatch, laws_dir):
    entries = (plugins.LawEntry("broken_pd", "rpr_test_laws:NoCompute", "rpr-test-laws 0.1"),)
    monkeypatch.setattr(plugins, "registered", lambda: entries)
    rows = {r[0]: r for r in runner.law_rows()}
    assert rows["broken_pd"][1] == "rpr-test-laws 0.1"
    assert rows["broken_pd"][3].startswith("BROKEN: law 'broken_pd' has no compute")
    assert rows["joint_pd_gravity"][1] == "rpr_arm (source tree, not registered)"  # the built-ins stay found


def test_list_laws_goes_alone(capsys):
    with pytest.raises(SystemExit) as info:  # argparse's error: usage, one line, exit 2
        run_cli("rpr-run", runner._main, ["demo", "--list-laws"])
    assert info.value.code == EXIT_BAD_INPUT
    assert capsys.readouterr().err.splitlines()[-1] == ("rpr-run: error: --list-laws lists the laws: give no "
                                                        "scenario, --list, --all, --dry-run or --emit with it")


# --- the controller node refuses the same, exit 2 -------------------------------------------------------------

def controller(args: list[str], laws: Path, exe: str = "controller") -> subprocess.CompletedProcess:
    import os

    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(laws), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([find_executable(exe), *args], capture_output=True, text=True, timeout=60, env=env)


@pytest.mark.parametrize(("args", "words"), [
    ([], "no law: give one with --ros-args -p scheme:=<name>"),
    (["--ros-args", "-p", "scheme:=no_such_law"], "unknown controller scheme 'no_such_law' (known: adaptive, "),
    (["--ros-args", "-p", "scheme:=rpr_test_laws:NoCompute"], "law 'rpr_test_laws:NoCompute' has no compute"),
    (["--ros-args", "-p", "scheme:=rpr_test_laws:Reserved"], "parameter 'robot' is one of the controller node's own"),
    (["--ros-args", "--params-file", "/nonexistent/rpr_params.yaml"], "params file /nonexistent/rpr_params.yaml: "
     "cannot read"),
], ids=["none", "unknown", "no_compute", "reserved", "params_file"])
def test_the_controller_node_refuses_a_missing_or_broken_law_with_exit_2(laws_dir, args, words):
    r = controller(args, laws_dir)
    assert r.returncode == EXIT_BAD_INPUT, r.stderr
    line = one_line(r.stderr)
    assert line.startswith("controller: error: ") and words in line, line


def test_an_alias_runs_its_own_law_only(laws_dir):
    r = controller(["--ros-args", "-p", "scheme:=adaptive", "-p", "ready_timeout:=0.5"], laws_dir,
                   exe="joint_pd_gravity")
    assert r.returncode == EXIT_BAD_INPUT, r.stderr
    line = one_line(r.stderr)
    assert line == ("joint_pd_gravity: error: node joint_pd_gravity: parameter 'scheme': this node runs "
                    "joint_pd_gravity, not adaptive (for that one: controller --ros-args -p scheme:=adaptive)"), line


def test_the_generic_node_help_lists_the_laws(laws_dir):
    r = controller(["--help"], laws_dir)
    assert r.returncode == EXIT_OK and r.stdout.startswith("usage: ros2 run rpr_arm controller ")
    assert all(f"  {name} " in r.stdout for name in BUILTIN) and "sliding_mode" in r.stdout
    r = controller(["--help", "--ros-args", "-p", "scheme:=rpr_test_laws:Good"], laws_dir)
    assert r.returncode == EXIT_OK and "rpr_test_laws:Good: A PD law on the joint error" in r.stdout
    assert "KP (double[], default [10.0])" in r.stdout


# --- the scheme before rclpy starts -----------------------------------------------------------------------

def test_the_scheme_comes_from_the_last_p_or_params_file(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump({"adaptive": {"ros__parameters": {"scheme": "adaptive", "mode": "lockstep"}}}))
    assert scheme_of_args(["controller"]) is None
    assert scheme_of_args(["controller", "--ros-args", "-p", "mode:=lockstep"]) is None
    assert scheme_of_args(["controller", "--ros-args", "-p", "scheme:=a.b:C"]) == "a.b:C"
    assert scheme_of_args(["controller", "--ros-args", "--params-file", str(f)]) == "adaptive"
    assert scheme_of_args(["controller", "--ros-args", "-p", "scheme:=x", "--params-file", str(f)]) == "adaptive"
    assert scheme_of_args(["controller", "--ros-args", "--params-file", str(f), "--param", "scheme:=x"]) == "x"
    assert scheme_of_args(["controller", "-p", "scheme:=x"]) is None  # not a ROS argument
    with pytest.raises(ConfigError):
        scheme_of_args(["controller", "--ros-args", "--params-file", str(tmp_path / "missing.yaml")])


# --- the test kit's contract check can pass and fail --------------------------------------------------------

@pytest.mark.parametrize("name", BUILTIN)
def test_the_kit_passes_every_built_in_law(name):
    from rpr_arm.testing import check_contract

    contract = check_contract(name, samples=40, node=False)
    assert contract.ok, contract.report()
    assert contract.checked == ["loads and builds", "parameters declared", "parameters validated",
                                "finite torque at 40 states", "bad inputs refused"]


@pytest.mark.parametrize(("cls", "words"), [
    ("NaNAwayFromRest", "torque [nan, nan, nan] at t = 0.0, q = "),
    ("TakesNaN", "a joint input with NaN is taken: torque "),
    ("Unvalidated", "parameter 'KP': below min ([-1.0]) is taken"),
    ("NoCompute", "has no compute"),
], ids=["nan_away_from_rest", "takes_nan", "unvalidated", "no_compute"])
def test_the_kit_finds_what_a_broken_law_does_wrong(laws_dir, cls, words):
    from rpr_arm.testing import check_contract

    contract = check_contract(f"rpr_test_laws:{cls}", samples=20, node=False)
    assert not contract.ok and any(words in p for p in contract.problems), contract.report()


def test_the_kit_fixture_fails_the_test_with_every_problem(laws_dir, rpr_law_contract):
    """The plugin is loaded in this suite too (pytest11): its fixture fails a test with the report."""
    with pytest.raises(pytest.fail.Exception) as info:
        rpr_law_contract("rpr_test_laws:TakesNaN", samples=5, node=False)
    report = str(info.value)
    assert report.startswith("law 'rpr_test_laws:TakesNaN': 3 problem(s)"), report
    assert report.count("  - a joint input with ") == 3  # NaN, inf, too few values
    assert rpr_law_contract("rpr_test_laws:Good", samples=5, node=False).ok
