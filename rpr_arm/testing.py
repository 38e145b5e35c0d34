"""rpr_arm's test kit for control laws, launch_testing in spirit: a pytest plugin.

rpr_arm registers it in the ``pytest11`` entry-point group (setup.py), so pytest loads it in every venv
rpr_arm is installed in: a test asks for a fixture by name, with nothing to import or configure (in a
tree where rpr_arm is not installed: ``pytest_plugins = ["rpr_arm.testing"]`` in a conftest.py).
The fixtures, each a function (docs/own_controller.md walks through them)::

    def test_tracks(rpr_scenario):
        run = rpr_scenario("scenarios/sliding_mode_mismatch.yaml", graph=False, duration=3.0)
        assert max(run.joint_error_rms()) < 0.01
        tau = run.arrays("/effort_command")["effort"]          # (steps, nq), from the bag

    def test_contract(rpr_law_contract):
        rpr_law_contract("sliding_mode")                      # fails the test with every problem found

    def test_better(rpr_compare):
        cmp = rpr_compare("scenarios/sliding_mode_mismatch.yaml",
                          {"sm": "sliding_mode", "id": law_of("scenarios/inverse_dynamics_mismatch.yaml")})
        assert cmp.best() == "sm", cmp.table()

- ``rpr_scenario(scenario, *, graph=False, scheme=None, params=None, duration=None, mode=None)`` runs a
  scenario (a name in config/scenarios or a YAML path) in-process (rpr_sim.tools.core_loop) or on the
  node graph (rpr-run: one process per node, the law in the generic ``controller`` node) and returns a
  ScenarioRun: its metrics.json, its bag and the bag's topics as numpy arrays. ``scheme``/``params``/
  ``duration`` run a copy of the scenario with those changed. Runs are kept for the session.
- ``rpr_law_contract(scheme, *, robot="rpr", params=None, samples=100, seed=0, node=True)`` checks a law
  against the contract (check_contract): it loads and builds; each PARAMS entry is declared as a ROS
  parameter with its descriptor, a bad value of it is refused, and a good one is taken (through the
  controller node's parameter services in this process with ``node=True``, else through the law); the
  torque is finite over ``samples`` random states within the joint limits and references near them;
  a reference or wrench with NaN, inf or too few values is refused, not turned into a torque.
- ``rpr_compare(scenario, laws, *, graph=False, duration=None)`` runs one scenario once per law
  (label -> scheme, or (scheme, params)) and returns a Comparison (metrics side by side, ``table()``,
  ``best()``).

The same are plain functions (run_scenario, check_contract, compare_laws) for use outside pytest;
``law_of(scenario)`` gives a scenario file's (scheme, params).
Importing this module imports pytest and the standard library only: the suites that do not use a
fixture pay nothing for the plugin.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

__all__ = ["Comparison", "Contract", "ScenarioRun", "check_contract", "compare_laws", "law_of", "run_scenario"]


# --- running a scenario -------------------------------------------------------------------------------

@dataclass
class ScenarioRun:
    """One run of a scenario: its folder (bag/, metrics.json, run.json), metrics and the runner's info."""

    name: str
    out: Path
    graph: bool
    metrics: dict[str, Any]
    info: dict[str, Any]
    _arrays: dict[str, dict[str, Any]] = field(default_factory=dict, repr=False)

    @property
    def bag(self) -> Path:
        return self.out / "bag"

    def arrays(self, topic: str) -> dict[str, Any]:
        """One topic of the bag as numpy arrays, a row per message (rpr_interfaces.bag.read_arrays:
        ``header.stamp``, ``position``, ``effort``, ...)."""
        if topic not in self._arrays:
            from rpr_interfaces.bag import read_arrays

            self._arrays[topic] = read_arrays(self.bag, topic)
        return self._arrays[topic]

    def joint_error_rms(self) -> list[float]:
        """The RMS tracking error of each joint over the run (metrics.json joint_error.<joint>.rms)."""
        return [float(j["rms"]) for j in self.metrics["joint_error"].values()]

    def joint_error_max(self) -> list[float]:
        return [float(j["max_abs"]) for j in self.metrics["joint_error"].values()]


def _variant(scenario: str | os.PathLike, directory: Path, scheme: str | None, params: Mapping[str, Any] | None,
             duration: float | None) -> str:
    """The scenario's file, or a copy of it with the law, its parameters or the duration changed (a new
    ``scheme`` starts from its law's defaults; ``params`` alone are merged into the scenario's)."""
    import yaml

    from rpr_sim.model.config import load_yaml, resolve

    path = resolve(scenario, "scenarios")
    if scheme is None and params is None and duration is None:
        return str(path)
    data = load_yaml(path)
    ctrl = dict(data.get("controller") or {})
    if scheme is not None:
        ctrl["scheme"], ctrl["params"] = scheme, dict(params or {})
    elif params is not None:
        ctrl["params"] = {**(ctrl.get("params") or {}), **params}
    data["controller"] = ctrl
    if duration is not None:
        data["duration"] = float(duration)
    directory.mkdir(parents=True, exist_ok=True)
    copy = directory / Path(path).name
    copy.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True))
    return str(copy)


def run_scenario(scenario: str | os.PathLike, out: str | os.PathLike, *, graph: bool = False,
                 scheme: str | None = None, params: Mapping[str, Any] | None = None,
                 duration: float | None = None, mode: str | None = None) -> ScenarioRun:
    """Run a scenario in-process or on the node graph (``graph``) into ``out``, as rpr-run does, without
    figures; a bad scenario raises rpr_sim.model.config.ConfigError naming the file and the key."""
    from rpr_sim.tools.runner import run_scenario as run

    out = Path(out)
    path = _variant(scenario, out / "scenario", scheme, params, duration)
    info = run(path, out, mode, not graph, quiet=True, figures=False)
    metrics = json.loads((out / "metrics.json").read_text())
    return ScenarioRun(name=info["scenario"], out=out, graph=graph, metrics=metrics, info=info)


# --- comparing laws ------------------------------------------------------------------------------------

@dataclass
class Comparison:
    """Runs of one scenario, one per law, by label."""

    scenario: str
    runs: dict[str, ScenarioRun]

    def rms(self) -> dict[str, float]:
        """Label -> the norm over the joints of the RMS tracking errors."""
        return {label: math.hypot(*run.joint_error_rms()) for label, run in self.runs.items()}

    def best(self) -> str:
        """The label with the smallest rms()."""
        rms = self.rms()
        return min(rms, key=rms.__getitem__)

    def table(self) -> str:
        """The runs side by side, as Markdown: RMS and max error per joint, max |τ| per joint."""
        first = next(iter(self.runs.values()))
        joints = list(first.metrics["joint_error"])
        head = ["law", *(f"rms {j}" for j in joints), *(f"max {j}" for j in joints), "max abs effort"]
        lines = [f"{self.scenario}:", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for label, run in self.runs.items():
            cells = [label, *(f"{v:.3g}" for v in run.joint_error_rms()), *(f"{v:.3g}" for v in run.joint_error_max()),
                     ", ".join(f"{v:.3g}" for v in run.metrics.get("max_abs_effort", []))]
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)


LawSpec = str | tuple[str, Mapping[str, Any]]


def law_of(scenario: str | os.PathLike) -> tuple[str, dict[str, Any]]:
    """(scheme, params) of a scenario's controller, as written in its file: to run that law, so tuned,
    on another scenario (``rpr_compare(other, {"theirs": law_of(path)})``)."""
    from rpr_sim.model.config import load_yaml, resolve

    ctrl = load_yaml(resolve(scenario, "scenarios")).get("controller") or {}
    return str(ctrl.get("scheme")), dict(ctrl.get("params") or {})


def compare_laws(scenario: str | os.PathLike, laws: Mapping[str, LawSpec] | Sequence[str], out: str | os.PathLike,
                 *, graph: bool = False, duration: float | None = None,
                 run: Callable[..., ScenarioRun] | None = None) -> Comparison:
    """Run ``scenario`` once per law: label -> scheme (with the scenario's params if it is the scenario's
    own law, else the law's defaults) or (scheme, params); a list of schemes labels each by itself."""
    from rpr_sim.model.config import load_yaml, resolve

    own = load_yaml(resolve(scenario, "scenarios")).get("controller") or {}
    table = {s: s for s in laws} if not isinstance(laws, Mapping) else dict(laws)
    runs: dict[str, ScenarioRun] = {}
    for label, spec in table.items():
        scheme, params = (spec, None) if isinstance(spec, str) else spec
        if params is None:
            params = dict(own.get("params") or {}) if scheme == own.get("scheme") else {}
        if run is not None:
            runs[label] = run(scenario, graph=graph, scheme=scheme, params=params, duration=duration)
        else:
            runs[label] = run_scenario(scenario, Path(out) / label, graph=graph, scheme=scheme, params=params,
                                       duration=duration)
    return Comparison(str(scenario), runs)


# --- the contract ----------------------------------------------------------------------------------------

@dataclass
class Contract:
    """What check_contract found: ``problems`` (empty: the law keeps the contract) and what it checked."""

    scheme: str
    problems: list[str] = field(default_factory=list)
    checked: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def report(self) -> str:
        lines = [f"law '{self.scheme}': {len(self.problems)} problem(s)", *(f"  - {p}" for p in self.problems)]
        return "\n".join([*lines, "checked: " + ", ".join(self.checked)])


def _bad_values(spec: Any, nq: int) -> list[tuple[str, Any]]:
    """(why, ROS value) pairs every law must refuse for one parameter."""
    n = nq if spec.size == "nq" else spec.size if isinstance(spec.size, int) else None
    if spec.kind == "bool":
        return [("a string", "yes")]
    if spec.kind == "choice":
        return [("no choice", "no_such_choice_" + "_".join(spec.choices))]
    out: list[tuple[str, Any]] = [("a string", "high")]
    low = None if spec.min is None else spec.min - 1.0 - abs(spec.min)
    high = None if spec.max is None else spec.max + 1.0 + abs(spec.max)
    if spec.kind == "scalar":
        out += [("below min", low)] if low is not None else []
        out += [("above max", high)] if high is not None else []
    else:
        out += [("below min", [low])] if low is not None else []
        out += [("above max", [high])] if high is not None else []
        if n is not None and n + 1 not in (1, n, n * n):
            out.append((f"{n + 1} values", [1.0] * (n + 1)))
    return out


def _ros_value(spec: Any, value: Any) -> Any:
    """A law value as the node's parameter holds it (double, double[], bool, string)."""
    import numpy as np

    if spec.kind in ("bool", "choice"):
        return value
    if spec.kind == "scalar":
        return float(value)
    return [float(x) for x in np.atleast_1d(np.asarray(value, dtype=float)).reshape(-1)]


def _check_declared(contract: Contract, law_cls: Any, nq: int) -> None:
    """Each PARAMS entry is a ROS parameter of the node with the descriptor its spec gives."""
    from rpr_controllers.nodes.base import law_params

    try:
        declared = {p.name: p for p in law_params(law_cls)}
    except ValueError as exc:  # ConfigError: a name the node takes itself
        contract.problems.append(str(exc))
        return
    want_type = {"scalar": "double", "vector": "double[]", "matrix": "double[]", "bool": "bool", "choice": "string"}
    for spec in law_cls.PARAMS:
        p = declared.get(spec.name)
        if p is None:
            contract.problems.append(f"parameter '{spec.name}' is not declared")
            continue
        if p.type_name() != want_type[spec.kind]:
            contract.problems.append(f"parameter '{spec.name}': declared {p.type_name()}, its kind {spec.kind} "
                                     f"is a {want_type[spec.kind]} (default {spec.default!r})")
        if p.read_only != (not spec.runtime):
            contract.problems.append(f"parameter '{spec.name}': read_only {p.read_only}, runtime {spec.runtime}")
    contract.checked.append("parameters declared")


def _check_validated(contract: Contract, law: Any) -> None:
    """Through the law (check_param, as the node's on_set_parameters): a bad value is refused, the
    default is taken; a parameter fixed at start refuses any change."""
    from rpr_controllers.base import ParameterError

    for spec in law.PARAMS:
        if not spec.runtime:
            try:
                law.check_param(spec.name, spec.default)
                contract.problems.append(f"parameter '{spec.name}' is fixed at start, but a change is taken")
            except ParameterError:
                pass
            continue
        for why, value in _bad_values(spec, law.nq):
            try:
                law.check_param(spec.name, value)
                contract.problems.append(f"parameter '{spec.name}': {why} ({value!r}) is taken")
            except ParameterError:
                pass
        try:
            law.check_param(spec.name, _ros_value(spec, law.p[spec.name]))
        except ParameterError as exc:
            contract.problems.append(f"parameter '{spec.name}': its own value is refused: {exc}")
    contract.checked.append("parameters validated")


def _check_node(contract: Contract, scheme: str, law_cls: Any, robot: str, params: Mapping[str, Any],
                directory: Path) -> None:
    """The controller node, built in this process (no spinning, on a domain of its own): each PARAMS
    entry is a parameter with its description; the parameter service refuses a bad value and takes the
    current one."""
    import rclpy
    import yaml
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from rpr_controllers.base import node_name_of
    from rpr_controllers.nodes.base import ControllerNode
    from rpr_sim.model.config import dds_environment
    from rpr_sim.tools.domain import claim_domain
    from rpr_sim.tools.plan import law_ros_params

    if rclpy.ok():
        contract.checked.append("node skipped (rclpy is initialised in this process already)")
        return
    name = node_name_of(scheme, law_cls)
    directory.mkdir(parents=True, exist_ok=True)
    pfile = directory / f"{name}.yaml"
    values = {"scheme": scheme, "robot": robot, **law_ros_params(scheme, params)}
    pfile.write_text(yaml.safe_dump({name: {"ros__parameters": values}}))
    saved = dict(os.environ)
    node = None
    with claim_domain() as claim:
        os.environ.update({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", **dds_environment(False)})
        try:
            rclpy.init(args=["controller", "--ros-args", "--params-file", str(pfile)], domain_id=claim.domain_id,
                       signal_handler_options=SignalHandlerOptions.NO)  # pytest keeps its Ctrl-C
            node = ControllerNode(scheme)
            for spec in law_cls.PARAMS:
                (desc,) = node.describe_parameters([spec.name])
                if not desc.description.startswith(spec.description):
                    contract.problems.append(f"node parameter '{spec.name}': description {desc.description!r}")
                own = _ros_value(spec, node.law.p[spec.name])
                bad = [(why, v) for why, v in _bad_values(spec, node.law.nq) if why != "a string"]  # rclpy's type check
                for why, value in bad if spec.runtime else [("a change", own)]:
                    (result,) = node.set_parameters([Parameter(spec.name, value=value)])
                    if result.successful:
                        contract.problems.append(f"node parameter '{spec.name}': {why} ({value!r}) is taken")
                if spec.runtime:
                    (result,) = node.set_parameters([Parameter(spec.name, value=own)])
                    if not result.successful:
                        contract.problems.append(f"node parameter '{spec.name}': its own value is refused: "
                                                 f"{result.reason}")
            contract.checked.append("node parameters")
        except Exception as exc:  # ConfigError and what rclpy raises: the node does not start with this law
            contract.problems.append(f"the controller node does not start: {type(exc).__name__}: {exc}")
        finally:
            if node is not None:
                node.destroy_node()
            if rclpy.ok():
                rclpy.shutdown()
            os.environ.clear()
            os.environ.update(saved)


def _samples(model: Any, count: int, seed: int) -> list[tuple[Any, Any, Any, Any]]:
    """(State, References, wrench, label) at random states within the joint limits (±π where a joint has
    none), velocities within the velocity limits, references near the state."""
    import numpy as np

    from rpr_controllers.base import References, State

    rng = np.random.default_rng(seed)
    lower = np.where(np.isfinite(model.lower), model.lower, -np.pi)
    upper = np.where(np.isfinite(model.upper), model.upper, np.pi)
    vmax = np.where(np.isfinite(model.velocity_limit) & (model.velocity_limit > 0), model.velocity_limit, 1.0)
    out = []
    for _ in range(count):
        q, qd = rng.uniform(lower, upper), rng.uniform(-vmax, vmax)
        q_d = np.clip(q + rng.normal(0.0, 0.05 * (upper - lower)), lower, upper)
        qd_d, qdd_d = rng.uniform(-vmax, vmax), rng.uniform(-5.0, 5.0, model.nq)
        x_d = model.ee_position(q_d)
        xd_d = np.reshape(model.position_jacobian(q_d), (3, model.nq)) @ qd_d  # (3,) for one joint
        refs = References(joint=(q_d, qd_d, qdd_d), cartesian=(x_d, xd_d, rng.uniform(-1.0, 1.0, 3)),
                          force=rng.uniform(-10.0, 10.0, 3))
        out.append((State(q, qd), refs, rng.uniform(-10.0, 10.0, 6), f"q = {q.tolist()}, q̇ = {qd.tolist()}"))
    return out


def _check_finite(contract: Contract, law: Any, samples: list, period: float = 0.001) -> None:
    """τ is nq finite numbers at every sample: its first step (after reset) and the next one."""
    import numpy as np

    for state, refs, wrench, where in samples:
        law.reset()
        for t in (0.0, period):
            try:
                tau = np.asarray(law.compute(t, state, refs, wrench), dtype=float)
            except Exception as exc:
                contract.problems.append(f"compute raises {type(exc).__name__}: {exc} at t = {t}, {where}")
                return
            if tau.shape != (law.nq,) or not np.all(np.isfinite(tau)):
                contract.problems.append(f"torque {tau.tolist()} at t = {t}, {where}")
                return
    contract.checked.append(f"finite torque at {len(samples)} states")


def _check_refusals(contract: Contract, law: Any, sample: tuple) -> None:
    """A reference (or wrench) the law NEEDS, with NaN, inf or too few values, makes Controller.step
    raise (ValueError, or FloatingPointError for a non-finite torque): it never becomes a command."""
    import dataclasses

    import numpy as np

    from rpr_controllers.base import Controller

    state, refs, wrench, _where = sample
    bad = {"NaN": lambda v: np.full_like(v, np.nan), "inf": lambda v: np.full_like(v, np.inf),
           "too few values": lambda v: np.zeros(v.size - 1 if v.size > 1 else 2)}  # more may be a wrench's 6
    for kind in sorted(law.NEEDS & {"joint", "cartesian", "force", "wrench"}):
        for why, make in bad.items():
            r, w = dataclasses.replace(refs), wrench
            if kind in ("joint", "cartesian"):
                value = list(getattr(refs, kind))
                value[0] = make(value[0])
                setattr(r, kind, tuple(value))
            elif kind == "force":
                r.force = make(refs.force)
            else:
                w = make(wrench)
            law.reset()
            try:
                with np.errstate(all="ignore"):  # NaN in, NaN through the law's arithmetic: no warning
                    tau = Controller(law).step(0.0, state, r, w)
            except (ValueError, ArithmeticError):
                continue
            except Exception as exc:
                contract.problems.append(f"a {kind} input with {why} raises {type(exc).__name__} ({exc}), "
                                         "not ValueError")
                continue
            contract.problems.append(f"a {kind} input with {why} is taken: torque {tau.tolist()}")
    contract.checked.append("bad inputs refused")


def check_contract(scheme: str, *, robot: str = "rpr", params: Mapping[str, Any] | None = None,
                   samples: int = 100, seed: int = 0, node: bool = True,
                   directory: str | os.PathLike | None = None) -> Contract:
    """Check a law (a registered name or module:Class) against the contract on ``robot``: every
    problem found, not only the first (``node``: also through the controller node, in this process;
    ``directory`` takes its params file, a temporary folder by default)."""
    import tempfile

    from rpr_controllers.base import ParameterError, check_law_runs, load_law
    from rpr_sim.model import load_robot

    contract = Contract(scheme)
    params = dict(params or {})
    try:
        law_cls = load_law(scheme)
        model = load_robot(robot)
        check_law_runs(law_cls, model, params, label=scheme)
        law = law_cls(model, params)
    except (ParameterError, ValueError) as exc:
        contract.problems.append(str(exc))
        return contract
    contract.checked.append("loads and builds")
    _check_declared(contract, law_cls, model.nq)
    _check_validated(contract, law)
    if node:
        if directory is None:
            with tempfile.TemporaryDirectory(prefix="rpr_contract_") as tmp:
                _check_node(contract, scheme, law_cls, robot, params, Path(tmp))
        else:
            _check_node(contract, scheme, law_cls, robot, params, Path(directory))
    states = _samples(model, samples, seed)
    _check_finite(contract, law_cls(load_robot(robot), params), states)
    _check_refusals(contract, law_cls(load_robot(robot), params), states[0])
    return contract


# --- the fixtures ------------------------------------------------------------------------------------------

@pytest.fixture(scope="session")
def rpr_scenario(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., ScenarioRun]:
    """run(scenario, *, graph=False, scheme=None, params=None, duration=None, mode=None) -> ScenarioRun,
    each distinct run once per session."""
    cache: dict[str, ScenarioRun] = {}

    def run(scenario: str | os.PathLike, *, graph: bool = False, scheme: str | None = None,
            params: Mapping[str, Any] | None = None, duration: float | None = None,
            mode: str | None = None) -> ScenarioRun:
        key = json.dumps([str(scenario), graph, scheme, params, duration, mode], sort_keys=True, default=str)
        if key not in cache:
            stem = Path(str(scenario)).stem
            out = tmp_path_factory.mktemp(f"{stem}_{scheme or 'own'}_{'graph' if graph else 'inproc'}")
            cache[key] = run_scenario(scenario, out, graph=graph, scheme=scheme, params=params, duration=duration,
                                      mode=mode)
        return cache[key]

    return run


@pytest.fixture
def rpr_law_contract(tmp_path: Path) -> Callable[..., Contract]:
    """check(scheme, *, robot="rpr", params=None, samples=100, seed=0, node=True) -> Contract; fails the
    test with every problem found."""

    def check(scheme: str, **kwargs: Any) -> Contract:
        contract = check_contract(scheme, directory=tmp_path / "contract", **kwargs)
        if contract.problems:
            pytest.fail(contract.report(), pytrace=False)
        return contract

    return check


@pytest.fixture
def rpr_compare(rpr_scenario: Callable[..., ScenarioRun]) -> Callable[..., Comparison]:
    """compare(scenario, laws, *, graph=False, duration=None) -> Comparison (runs shared with rpr_scenario)."""

    def compare(scenario: str | os.PathLike, laws: Mapping[str, LawSpec] | Sequence[str], *, graph: bool = False,
                duration: float | None = None) -> Comparison:
        return compare_laws(scenario, laws, "", graph=graph, duration=duration, run=rpr_scenario)

    return compare
