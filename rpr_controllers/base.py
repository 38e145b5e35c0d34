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



def load_law(scheme: str) -> type[ControlLaw]:
    """The law class of a scheme: module rpr_controllers.<scheme> exposes it as ``LAW``."""
    import importlib

    if not scheme.isidentifier():
        raise ValueError(f"'{scheme}' is not a controller scheme name")
    try:
        module = importlib.import_module(f"rpr_controllers.{scheme}")
    except ModuleNotFoundError:
        module = None
    law = getattr(module, "LAW", None)  # base, task_space, nodes, ...: modules of the package, no scheme
    if law is None:
        raise ValueError(f"unknown controller scheme '{scheme}' (known: {', '.join(known_schemes())})")
    return law


def known_schemes() -> list[str]:
    """Every module in rpr_controllers that defines a LAW."""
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
