"""rpr-identify design: an excitation trajectory for identification, written as a scenario.

A finite Fourier series per joint (rpr_sim.world.trajectories.FourierSeries, Swevers 1997) whose
coefficients a, b minimise the condition number of the stacked base regressor (columns scaled to unit
norm, so that the number does not depend on the units) over one period, subject to, at every sample
of the period: the positions within ``margin`` of the joint limits' half range around the offset, the
velocities within ``margin`` · velocity_limit, the accelerations within ``max_acceleration``, and the
torques the nominal model needs within ``margin`` · effort_limit. scipy's SLSQP solves it from a
seeded random start scaled into the limits, so the design is reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rpr_sim.model import RobotModel, load_robot
from rpr_sim.model.ident import stacked_regressor
from rpr_sim.tools import identification as ID
from rpr_sim.tools.cli import parser
from rpr_sim.world.trajectories import FourierSeries

__all__ = ["Design", "design", "design_main", "excitation_condition", "scenario_text"]

EPILOG = """examples:
  rpr-identify design --robot rpr --out /tmp/excitation.yaml
  rpr-identify design --robot rpr --harmonics 4 --base-frequency 0.125 --periods 3 --out /tmp/exc.yaml

The shipped config/scenarios/identification_excitation.yaml is this command's output with its
defaults (rpr-identify design --robot rpr --out config/scenarios/identification_excitation.yaml).

exit codes: 0 ok, 1 failed, 2 bad input, 130 interrupted."""


class Design:
    """The designed coefficients and what they achieve."""

    def __init__(self, offset: np.ndarray, base_frequency_hz: float, a: np.ndarray, b: np.ndarray,
                 condition: float, start_condition: float, iterations: int):
        self.offset, self.base_frequency_hz, self.a, self.b = offset, base_frequency_hz, a, b
        self.condition, self.start_condition, self.iterations = condition, start_condition, iterations

    def reference(self) -> FourierSeries:
        return FourierSeries(self.offset, self.base_frequency_hz, self.a, self.b)


def _samples(ref: FourierSeries, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(count) * ref.period / count
    rows = [ref.sample(float(x)) for x in t]
    return (np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), np.array([r[2] for r in rows]))


def excitation_condition(model: RobotModel, ref: FourierSeries, base: ID.BaseParameters,
                         count: int = 100) -> float:
    """The condition number of the base regressor (unit-norm columns) over one period, ``count`` samples."""
    Q, QD, QDD = _samples(ref, count)
    W1 = base.columns(stacked_regressor(model, Q, QD, QDD))
    col = np.linalg.norm(W1, axis=0)
    if np.any(col == 0):
        return math.inf
    s = np.linalg.svd(W1 / col, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else math.inf


def design(model: RobotModel, *, harmonics: int = 5, base_frequency_hz: float = 0.1, margin: float = 0.8,
           max_acceleration: Sequence[float] | None = None, seed: int = 0, samples: int = 100,
           max_iterations: int = 60) -> Design:
    """The coefficients of the module doc's optimisation."""
    from scipy.optimize import minimize

    n, L = model.nq, harmonics
    base = ID.base_parameters(model)
    offset = 0.5 * (model.lower + model.upper)
    half = 0.5 * (model.upper - model.lower) * margin
    vmax = model.velocity_limit * margin
    amax = np.full(n, 10.0) if max_acceleration is None else np.asarray(max_acceleration, dtype=float)
    tmax = model.effort_limit * margin
    w = 2.0 * math.pi * base_frequency_hz * np.arange(1, L + 1)

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return x[: n * L].reshape(n, L), x[n * L:].reshape(n, L)

    def ref_of(x: np.ndarray) -> FourierSeries:
        a, b = unpack(x)
        return FourierSeries(offset, base_frequency_hz, a, b)

    t = np.arange(samples) / (samples * base_frequency_hz)
    S, C = np.sin(np.outer(t, w)), np.cos(np.outer(t, w))  # samples x L

    def kinematics(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a, b = unpack(x)
        q = offset + (S / w) @ a.T - (C / w) @ b.T
        qd = C @ a.T + S @ b.T
        qdd = (C * w) @ b.T - (S * w) @ a.T
        return q, qd, qdd

    def constraints(x: np.ndarray) -> np.ndarray:
        q, qd, qdd = kinematics(x)
        tau = np.array([model.inverse_dynamics(q[i], qd[i], qdd[i]) for i in range(0, samples, 4)])
        return np.concatenate([(half - np.abs(q - offset)).ravel() / half.max(),
                               ((vmax - np.abs(qd)) / vmax).ravel(), ((amax - np.abs(qdd)) / amax).ravel(),
                               ((tmax - np.abs(tau)) / tmax).ravel()])

    def cost(x: np.ndarray) -> float:
        q, qd, qdd = kinematics(x)
        W1 = base.columns(stacked_regressor(model, q, qd, qdd))
        col = np.linalg.norm(W1, axis=0)
        if np.any(col == 0):
            return 1e6
        s = np.linalg.svd(W1 / col, compute_uv=False)
        return float(math.log(s[0] / max(s[-1], 1e-300)))

    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-1.0, 1.0, 2 * n * L) * np.tile(np.repeat(vmax / L, L), 2)
    while np.min(constraints(x0)) < 0:  # scale the random start into the limits
        x0 *= 0.8
    start = math.exp(cost(x0))
    sol = minimize(cost, x0, method="SLSQP", constraints=[{"type": "ineq", "fun": constraints}],
                   options={"maxiter": max_iterations, "ftol": 1e-6})
    x = sol.x if np.min(constraints(sol.x)) >= -1e-9 else x0
    a, b = unpack(x)
    return Design(offset, base_frequency_hz, a, b, excitation_condition(model, ref_of(x), base, samples), start,
                  int(sol.nit))


def scenario_text(model: RobotModel, d: Design, *, robot: str, periods: int, settle: float, command: str,
                  controller_robot: str | None = None, sensors: str | None = None) -> str:
    """The scenario YAML of an excitation run: the plant starts on the trajectory (q_d(0), q̇_d(0)),
    inverse dynamics tracks it for ``settle`` s plus ``periods`` periods, and it is recorded."""
    ref = d.reference()
    q0, qd0, _ = ref.sample(0.0)
    duration = settle + periods / d.base_frequency_hz

    def vec(x: np.ndarray) -> str:
        return "[" + ", ".join(f"{v:.10g}" for v in np.asarray(x).ravel()) + "]"

    def rows(x: np.ndarray) -> str:
        return "[" + ", ".join(vec(r) for r in x) + "]"

    lines = [
        f"# Written by: {command}",
        f"# A finite Fourier series per joint ({d.a.shape[1]} harmonics of {d.base_frequency_hz:g} Hz) whose "
        "coefficients minimise",
        f"# the condition number of the stacked base regressor within the limits: {d.condition:.4g} "
        f"(from {d.start_condition:.4g} at the seeded start).",
        "# The plant starts on the trajectory; rpr-identify leaves out the first --skip seconds (0.5).",
        "description: \"Identification: Swevers' Fourier-series excitation, tracked by inverse dynamics "
        f"({periods} periods of {1 / d.base_frequency_hz:g} s)"
        + (f"; the plant is {robot}, the controller's model {controller_robot}" if controller_robot else "")
        + (f"; sensors {sensors}" if sensors else "") + "\"",
        f"robot: {robot}",
        f"duration: {duration:g}",
        "physics: {dt: 0.001, substeps: 1, integrator: rk4}",
        f"initial: {{q: {vec(q0)}, qd: {vec(qd0)}}}",
    ]
    if sensors is not None:
        lines.append(f"sensors: {sensors}")
    lines += [
        "reference:",
        f"  joint: {{type: fourier_series, offset: {vec(d.offset)}, base_frequency_hz: {d.base_frequency_hz:g},",
        f"          a: {rows(d.a)},",
        f"          b: {rows(d.b)}}}",
        "controller:",
        "  scheme: joint_inverse_dynamics",
    ]
    if controller_robot:
        lines.append(f"  robot: {controller_robot}")
    lines.append("  params: {KP: [400, 400, 400], KD: [40, 40, 40]}")
    return "\n".join(lines) + "\n"


def design_main(argv: Sequence[str]) -> int:
    p = parser("rpr-identify design", "Design an excitation trajectory (a Fourier series per joint) that "
               "minimises the base regressor's condition number within the limits, and write its scenario.",
               EPILOG)
    p.add_argument("--robot", default="rpr", help="the robot (name in config/robots or a YAML path)")
    p.add_argument("--out", required=True, help="the scenario YAML to write")
    p.add_argument("--harmonics", type=int, default=5, help="harmonics per joint (5)")
    p.add_argument("--base-frequency", type=float, default=0.1, metavar="HZ", help="w_f / 2 pi (0.1 Hz)")
    p.add_argument("--periods", type=int, default=2, help="periods recorded (2)")
    p.add_argument("--settle", type=float, default=0.5, metavar="S", help="seconds before the first period (0.5)")
    p.add_argument("--margin", type=float, default=0.8, help="fraction of the position, velocity and effort "
                   "limits the trajectory may use (0.8)")
    p.add_argument("--max-acceleration", type=float, nargs="+", default=None, metavar="A",
                   help="per joint (rad/s^2, m/s^2; one number for all; default 10)")
    p.add_argument("--seed", type=int, default=0, help="the random start's seed (0)")
    p.add_argument("--iterations", type=int, default=60, help="SLSQP iterations at most (60)")
    p.add_argument("--plant-robot", default=None, help="the arm the plant simulates (e.g. rpr_payload: a tool the "
                   "controller does not know); default: --robot. The design and the controller use --robot")
    p.add_argument("--sensors", default=None, metavar="PRESET",
                   help="a sensors: preset for the run (e.g. default: config/sensors/default.yaml), seed 1")
    a = p.parse_args(argv)
    model = load_robot(a.robot)
    if model.description.kind != "dh":
        raise ValueError(f"--robot: '{model.name}' is a {model.description.kind}; identification needs a DH arm")
    if a.harmonics < 1 or a.harmonics > 20:
        raise ValueError(f"--harmonics: expected 1 to 20, got {a.harmonics}")
    if not (math.isfinite(a.base_frequency) and 0 < a.base_frequency <= 10):
        raise ValueError(f"--base-frequency: expected a frequency in (0, 10] Hz, got {a.base_frequency:g}")
    if a.periods < 1:
        raise ValueError(f"--periods: expected at least 1, got {a.periods}")
    if not (0 < a.margin <= 1):
        raise ValueError(f"--margin: expected a fraction in (0, 1], got {a.margin:g}")
    if not (math.isfinite(a.settle) and a.settle >= 0):
        raise ValueError(f"--settle: expected seconds >= 0, got {a.settle:g}")
    acc = None
    if a.max_acceleration is not None:
        acc = a.max_acceleration * model.nq if len(a.max_acceleration) == 1 else a.max_acceleration
        if len(acc) != model.nq or not all(math.isfinite(x) and x > 0 for x in acc):
            raise ValueError(f"--max-acceleration: expected 1 or {model.nq} numbers > 0, got {a.max_acceleration}")
    d = design(model, harmonics=a.harmonics, base_frequency_hz=a.base_frequency, margin=a.margin,
               max_acceleration=acc, seed=a.seed, max_iterations=a.iterations)
    def name_of(r: str) -> str:
        return r if not r.endswith((".yaml", ".yml")) else str(Path(r).resolve())

    robot = name_of(a.robot)
    if a.plant_robot is not None:
        load_robot(a.plant_robot)  # a bad name fails here, before the design's work
    command = ("rpr-identify design --robot " + a.robot + (f" --harmonics {a.harmonics}" if a.harmonics != 5 else "")
               + (f" --base-frequency {a.base_frequency:g}" if a.base_frequency != 0.1 else "")
               + (f" --periods {a.periods}" if a.periods != 2 else "") + (f" --seed {a.seed}" if a.seed else "")
               + (f" --plant-robot {a.plant_robot}" if a.plant_robot else "")
               + (f" --sensors {a.sensors}" if a.sensors else ""))
    plant = name_of(a.plant_robot) if a.plant_robot else robot
    text = scenario_text(model, d, robot=plant, periods=a.periods, settle=a.settle, command=command,
                         controller_robot=robot if plant != robot else None,
                         sensors=f"{{preset: {a.sensors}, seed: 1}}" if a.sensors else None)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    from rpr_sim.tools.scenario import load_scenario

    load_scenario(out)  # what it wrote must be a valid scenario
    print(f"condition number {d.condition:.4g} (start {d.start_condition:.4g}, {d.iterations} iterations); "
          f"wrote {out}")
    return 0
