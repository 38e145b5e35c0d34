"""The control-law contract every scheme implements (pure: numpy + the model, no rclpy).

A law is a small class with ``compute(t, state, reference, wrench) -> tau`` that owns its internal
state (integrators, parameter estimates, compliant frame). It declares its tunable parameters in
``PARAMS`` so that the controller node can declare them as ROS parameters with descriptors (type,
range, description) and validate changes at run time with the same rules.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from rpr_sim.model import RobotModel, within_limits


@dataclass
class State:
    """The measured joint state at time t (from /joint_states)."""

    q: np.ndarray
    qd: np.ndarray


@dataclass
class References:
    """What the trajectory node streams at time t. Unused kinds stay None.

    joint: (q_d, q̇_d, q̈_d); cartesian: (x_d, ẋ_d, ẍ_d) end-effector positions in base axes;
    force: f_d, the force (3) the end effector should exert ON the environment (the h_e convention).
    """

    joint: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    cartesian: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    force: np.ndarray | None = None


@dataclass(frozen=True)
class ParamSpec:
    """One tunable parameter of a law.

    kind: "scalar" | "vector" (n values, or 1 broadcast) | "matrix" (n*n row-major, n values = diagonal,
    or 1 = times identity) | "bool" | "choice". ``size`` is the vector/matrix dimension: "nq" (joints) or
    an int (3 for the operational space).
    """

    name: str
    kind: str
    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    size: int | str = "nq"
    choices: tuple[str, ...] = ()
    runtime: bool = True  # may be changed while running


class ParameterError(ValueError):
    """A parameter value that a law refuses, with the reason."""


def _dim(spec: ParamSpec, nq: int) -> int:
    return nq if spec.size == "nq" else int(spec.size)


def coerce_param(spec: ParamSpec, value: Any, nq: int) -> Any:
    """Validate a parameter value and return it in the law's form (float, bool, str, vector, matrix)."""
    name = spec.name
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"{name}: expected true or false, got {value!r}")
        return value
    if spec.kind == "choice":
        if value not in spec.choices:
            raise ParameterError(f"{name}: expected one of {', '.join(spec.choices)}, got {value!r}")
        return value
    if spec.kind == "scalar":
        values = [value]
    else:
        values = list(value) if isinstance(value, Sequence | np.ndarray) and not isinstance(value, str) \
            else [value]
    if not all(isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool) for v in values):
        raise ParameterError(f"{name}: expected numbers, got {value!r}")
    arr = np.array(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name}: expected finite numbers, got {value!r}")
    n = _dim(spec, nq)
    if spec.kind == "scalar":
        out: Any = float(arr[0])
    elif spec.kind == "vector":
        if arr.size == 1:
            arr = np.full(n, arr[0])
        if arr.size != n:
            raise ParameterError(f"{name}: expected {n} values (or 1 for all), got {arr.size}")
        out = arr
    elif spec.kind == "matrix":
        if arr.size == 1:
            out = arr[0] * np.eye(n)
        elif arr.size == n:
            out = np.diag(arr)
        elif arr.size == n * n:
            out = arr.reshape(n, n)
        else:
            raise ParameterError(f"{name}: expected 1, {n} (diagonal) or {n * n} (row-major) values, got {arr.size}")
    else:
        raise ParameterError(f"{name}: unknown parameter kind {spec.kind}")
    check = np.diag(out) if spec.kind == "matrix" else np.atleast_1d(out)
    if spec.min is not None and np.any(check < spec.min):
        raise ParameterError(f"{name}: must be >= {spec.min:g}, got {value!r}")
    if spec.max is not None and np.any(check > spec.max):
        raise ParameterError(f"{name}: must be <= {spec.max:g}, got {value!r}")
    return out


class ControlLaw:
    """Base class: subclasses set NAME, PARAMS, NEEDS and implement compute()."""

    NAME: ClassVar[str] = "law"
    PARAMS: ClassVar[tuple[ParamSpec, ...]] = ()
    #: which inputs the law needs: subset of {"joint", "cartesian", "force", "wrench"}
    NEEDS: ClassVar[frozenset[str]] = frozenset({"joint"})

    def __init__(self, model: RobotModel, params: Mapping[str, Any] | None = None):
        self.model = model
        self.nq = model.nq
        self.p: dict[str, Any] = {}
        params = dict(params or {})
        unknown = set(params) - {s.name for s in self.PARAMS}
        if unknown:
            raise ParameterError(f"{self.NAME}: unknown parameter '{sorted(unknown)[0]}' "
                                 f"(known: {', '.join(s.name for s in self.PARAMS)})")
        for spec in self.PARAMS:
            self.p[spec.name] = coerce_param(spec, params.get(spec.name, spec.default), self.nq)
        self.saturated = np.zeros(self.nq, dtype=bool)
        self.reset()

    @classmethod
    def spec(cls, name: str) -> ParamSpec:
        for s in cls.PARAMS:
            if s.name == name:
                return s
        raise ParameterError(f"{cls.NAME}: unknown parameter '{name}'")

    def check_param(self, name: str, value: Any) -> Any:
        """Every check set_param makes, without storing: the coerced value, or ParameterError."""
        spec = self.spec(name)
        if not spec.runtime:
            raise ParameterError(f"{name}: cannot be changed while running")
        return coerce_param(spec, value, self.nq)

    def set_param(self, name: str, value: Any) -> None:
        """Change one parameter at run time, validated; raises ParameterError with the reason."""
        self.p[name] = self.check_param(name, value)
        self.on_param_change(name)

    def on_param_change(self, name: str) -> None:
        """Hook for laws that cache something derived from a parameter."""

    def reset(self) -> None:
        """Reset the internal state (integrators, estimates) to its initial value."""

    def compute(self, t: float, state: State, reference: References, wrench: np.ndarray | None) -> np.ndarray:
        raise NotImplementedError

    def diagnostics(self) -> tuple[list[str], np.ndarray]:
        """Labels and values published on /<controller>/state (errors, estimates, frames)."""
        return [], np.zeros(0)


@dataclass
class Saturation:
    """Clamp τ to the effort limits and count the events (per joint)."""

    limit: np.ndarray
    events: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.limit = np.asarray(self.limit, dtype=float)
        self._limits = self.limit.tolist()
        self.events = np.zeros(self.limit.size, dtype=np.int64)
        self._none = np.zeros(self.limit.size, dtype=bool)
        self._none.flags.writeable = False  # the mask of every step within the limits (shared)
        self.last = False  # whether the last call clamped anything

    def __call__(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if within_limits(tau.tolist(), self._limits):
            self.last = False
            return tau, self._none  # the common case, without numpy masks
        mask = np.abs(tau) > self.limit
        self.last = bool(mask.any())
        if self.last:
            self.events += mask
            tau = np.clip(tau, -self.limit, self.limit)
        return tau, mask


def check_vector(name: str, value: np.ndarray, n: int) -> np.ndarray:
    """A finite float vector of length n, or ValueError naming it (for references and wrenches)."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected {n} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: non-finite values {arr.tolist()}")
    return arr



PARAM_KINDS = ("scalar", "vector", "matrix", "bool", "choice")
#: the members of the contract (docs/own_controller.md), each a method a law class must have
CONTRACT_METHODS = ("compute", "diagnostics", "reset")


class LawError(ValueError):
    """A law that breaks the contract: one line naming the law and what is wrong."""


def _check_spec(label: str, i: int, spec: Any, names: set[str]) -> None:
    """One PARAMS entry, by itself (its default is checked against a model when the law is built)."""
    if not isinstance(spec, ParamSpec):
        raise LawError(f"law '{label}': PARAMS[{i}] is a {type(spec).__name__}, not a rpr_controllers.base.ParamSpec")
    where = f"law '{label}': parameter '{spec.name}'"
    if not isinstance(spec.name, str) or not spec.name.isidentifier():
        raise LawError(f"law '{label}': PARAMS[{i}] has the name {spec.name!r}, not an identifier")
    if spec.name in names:
        raise LawError(f"{where} is declared twice in PARAMS")
    names.add(spec.name)
    if spec.kind not in PARAM_KINDS:
        raise LawError(f"{where}: kind {spec.kind!r} is none of {', '.join(PARAM_KINDS)}")
    if not isinstance(spec.description, str) or not spec.description.strip():
        raise LawError(f"{where} has no description (the node's descriptor and --help show it)")
    # "nq", a positive integer, or a name the law resolves on its instance (adaptive's "ntheta")
    size = spec.size
    if not ((isinstance(size, str) and size.isidentifier())
            or (isinstance(size, int) and not isinstance(size, bool) and size > 0)):
        raise LawError(f"{where}: size {size!r} is neither 'nq', a name nor a positive integer")
    if spec.kind == "choice" and spec.default not in spec.choices:
        raise LawError(f"{where}: default {spec.default!r} is not one of its choices {list(spec.choices)}")
    for bound in ("min", "max"):
        value = getattr(spec, bound)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)
                                  or not math.isfinite(value)):
            raise LawError(f"{where}: {bound} {value!r} is not a finite number")
    if spec.min is not None and spec.max is not None and spec.min > spec.max:
        raise LawError(f"{where}: min {spec.min:g} > max {spec.max:g}")
    if not isinstance(spec.runtime, bool):
        raise LawError(f"{where}: runtime {spec.runtime!r} is not true or false")
    if spec.kind in ("scalar", "bool", "choice"):  # a vector's or a matrix's default needs the model's nq
        try:
            coerce_param(spec, spec.default, 1)
        except ParameterError as exc:
            raise LawError(f"law '{label}': default of {exc}") from None


def _with_base(law: type, label: str) -> type[ControlLaw]:
    """A class that keeps the contract without deriving from ControlLaw (PARAMS, NEEDS, compute,
    diagnostics, reset; no __init__ of its own), with ControlLaw mixed in after it: its __init__(model,
    params) builds ``self.model`` and ``self.p``, and the node's parameter checks come with it. NAME
    defaults to the class's name. LawError names what is missing."""
    where = f"law '{label}': {law.__module__}.{law.__qualname__}"
    missing = [m for m in ("PARAMS", "NEEDS", *CONTRACT_METHODS) if not hasattr(law, m)]
    if missing:
        raise LawError(f"{where} does not derive from rpr_controllers.base.ControlLaw and has no "
                       f"{', '.join(missing)} (the contract: PARAMS, NEEDS, compute, diagnostics, reset)")
    if law.__init__ is not object.__init__:
        raise LawError(f"{where} has an __init__ of its own: derive from rpr_controllers.base.ControlLaw and call "
                       "super().__init__(model, params), which builds self.model and self.p")
    return type(law.__name__, (law, ControlLaw), {"__module__": law.__module__, "__qualname__": law.__qualname__,
                                                  "__doc__": law.__doc__, "NAME": getattr(law, "NAME", law.__name__)})


def check_law_class(law: Any, label: str) -> type[ControlLaw]:
    """The contract a law class keeps, checked without a model: NAME an identifier, NEEDS a set of
    names, every PARAMS entry a well-formed ParamSpec, and compute, diagnostics and reset methods
    (compute its own). A class that does not derive from ControlLaw gets it as a mixin (_with_base),
    which gives it the parameter checks the node uses. Returns the class, a ControlLaw; LawError
    naming ``label`` (the scheme) and the first thing wrong."""
    if not isinstance(law, type):
        raise LawError(f"law '{label}' is a {type(law).__name__}, not a class")
    if not issubclass(law, ControlLaw):
        law = _with_base(law, label)
    if not isinstance(law.NAME, str) or not law.NAME.isidentifier():
        raise LawError(f"law '{label}': NAME {law.NAME!r} is not an identifier (it names the controller's node)")
    needs = law.NEEDS  # which kinds a topic provides is the topic table's (plan.conditions_of, the node)
    if not isinstance(needs, frozenset | set) or not all(isinstance(k, str) and k for k in needs):
        raise LawError(f"law '{label}': NEEDS {needs!r} is not a set of input kinds (joint, cartesian, force, wrench)")
    if not isinstance(law.PARAMS, tuple | list):
        raise LawError(f"law '{label}': PARAMS is a {type(law.PARAMS).__name__}, not a tuple of ParamSpec")
    names: set[str] = set()
    for i, spec in enumerate(law.PARAMS):
        _check_spec(label, i, spec, names)
    for method in CONTRACT_METHODS:
        if not callable(getattr(law, method, None)):
            raise LawError(f"law '{label}': {method} is not a method")
    if law.compute is ControlLaw.compute:
        raise LawError(f"law '{label}' has no compute(t, state, reference, wrench) of its own")
    return law


def probe_state(model: RobotModel) -> tuple[State, References, np.ndarray]:
    """A state within the joint limits (their middle, 0 for an unbounded joint), at rest, with every
    reference at that state and no wrench: where any law must give a finite torque."""
    lower, upper = model.lower, model.upper
    q = np.where(np.isfinite(lower) & np.isfinite(upper), 0.5 * (lower + upper), 0.0)
    zero = np.zeros(model.nq)
    x = model.ee_position(q)
    refs = References(joint=(q.copy(), zero.copy(), zero.copy()), cartesian=(x, np.zeros(3), np.zeros(3)),
                      force=np.zeros(3))
    return State(q, zero.copy()), refs, np.zeros(6)


def check_law_runs(law_cls: type[ControlLaw], model: RobotModel, params: Mapping[str, Any] | None = None,
                   label: str | None = None) -> None:
    """Build the law on ``model`` with ``params`` and compute one step at probe_state, on an instance
    that is then dropped: ParameterError for a refused parameter, LawError naming the law for a
    constructor or a compute that raises, or a torque that is not nq finite numbers."""
    label = label or law_cls.NAME
    try:
        law = law_cls(model, params)
    except ParameterError:
        raise
    except Exception as exc:
        raise LawError(f"law '{label}': building it failed: {type(exc).__name__}: {exc}") from None
    state, refs, wrench = probe_state(model)
    try:
        tau = law.compute(0.0, state, refs, wrench)
    except Exception as exc:
        raise LawError(f"law '{label}': compute failed at rest mid-range: {type(exc).__name__}: {exc}") from None
    arr = np.asarray(tau, dtype=float) if isinstance(tau, np.ndarray | list | tuple) else None
    if arr is None or arr.shape != (model.nq,):
        raise LawError(f"law '{label}': compute returned {tau!r}, not {model.nq} torques")
    if not np.all(np.isfinite(arr)):
        raise LawError(f"law '{label}': compute gives a non-finite torque {arr.tolist()} at rest mid-range "
                       f"(q = {state.q.tolist()}, on the reference)")


def load_law(scheme: str) -> type[ControlLaw]:
    """The law class a scheme names: a ``module:Class`` path, a name registered in the ``rpr_arm.laws``
    entry-point group (rpr_controllers.plugins; the nine built-in schemes are registered there too), or
    a module rpr_controllers.<scheme> that exposes ``LAW`` (rpr_arm run from a tree it was not installed
    from). The class is checked against the contract (check_law_class): ValueError naming the law."""
    import importlib

    from rpr_controllers import plugins

    if plugins.is_path(scheme):
        return check_law_class(plugins.import_target(scheme, scheme), scheme)
    if not scheme.isidentifier():
        raise ValueError(f"'{scheme}' is not a controller scheme name")
    entry = plugins.find(scheme)
    if entry is not None:
        return check_law_class(plugins.import_target(entry.target, scheme), scheme)
    try:
        module = importlib.import_module(f"rpr_controllers.{scheme}")
    except ModuleNotFoundError:
        module = None
    law = getattr(module, "LAW", None)  # base, task_space, nodes, ...: modules of the package, no scheme
    if law is None:
        raise ValueError(f"unknown controller scheme '{scheme}' (known: {', '.join(available_schemes())})")
    return check_law_class(law, scheme)


def node_name_of(scheme: str, law_cls: type[ControlLaw]) -> str:
    """The controller's ROS node name: the scheme (a registered name), or its law's NAME (module:Class)."""
    return scheme if scheme.isidentifier() else law_cls.NAME


def available_schemes() -> list[str]:
    """Every scheme name load_law takes: the registered ones and the built-in modules."""
    from rpr_controllers import plugins

    return sorted({*known_schemes(), *(e.name for e in plugins.registered())})


def known_schemes() -> list[str]:
    """The built-in schemes: every module in rpr_controllers that defines a LAW."""
    import pkgutil
    from pathlib import Path

    here = Path(__file__).parent
    return sorted(m.name for m in pkgutil.iter_modules([str(here)])
                  if m.name not in ("base", "nodes") and "LAW =" in (here / f"{m.name}.py").read_text())


class Controller:
    """A law with input checks and saturation at the effort limits: what both the controller node and
    ``core_loop`` run, so that they compute the same command bit for bit."""

    def __init__(self, law: ControlLaw, effort_limit: np.ndarray | None = None):
        self.law = law
        self.saturation = Saturation(law.model.effort_limit if effort_limit is None else effort_limit)
        self.last_tau = np.zeros(law.nq)
        self.steps = 0

    def step(self, t: float, state: State, reference: References, wrench: np.ndarray | None) -> np.ndarray:
        tau = self.law.compute(t, state, reference, wrench)
        if tau.shape != (self.law.nq,) or not (math.isfinite(tau.dot(tau)) or np.all(np.isfinite(tau))):
            raise FloatingPointError(f"{self.law.NAME} computed a non-finite or mis-sized torque {tau!r} "
                                     f"at t = {t:.6f} s")
        tau, mask = self.saturation(tau)
        self.law.saturated = mask
        self.last_tau = tau
        self.steps += 1
        return tau
