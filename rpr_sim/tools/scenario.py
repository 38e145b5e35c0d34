"""Scenario files (config/scenarios/*.yaml): one experiment, validated on load.

    description: one line, shown by rpr-run --list
    figure: "3.2"                  # the report figure this reproduces (rpr-run --all runs these)
    figure_note: "..."             # optional: an explanation printed under the tracking figure
    robot: rpr                     # config/robots/<name>.yaml or a path
    duration: 10.0                 # s of sim time, at most MAX_DURATION (an hour)
    mode: lockstep                 # or realtime
    physics: {dt: 0.001, substeps: 1, integrator: rk4}   # control period = dt * substeps
    initial: {q: [..], qd: [..]}   # or {position: [x, y, z], q_hint: [..]} solved by IK
    plant: {effort_limit: [..], watchdog_timeout: 0.05, max_contact_force: 1e4, safe_damping: [..]}
    reference: {joint: {...}, cartesian: {...}, force: {...}}   # rpr_sim.world.trajectories types
    environment: {type: none}      # rpr_sim.world.contact types; node: true runs the environment node for none too
    controller: {scheme: joint_pd_gravity, robot: <optional controller-side robot>, params: {...}}
    metrics: {settle_tolerance: 0.01, steady_state_window: 1.0}
    sensors: {preset: default, seed: 1}   # optional: noise and encoders on what the plant publishes
                                   # (rpr_sim.world.sensors; absent: the plant publishes its state)

The plant simulates ``robot``; the controller's law is given ``controller.robot`` (default: the same),
e.g. a plant carrying a payload (rpr_payload) under a law that knows only rpr.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rpr_sim.model.config import ConfigError, Section, config_dir, load_yaml, resolve
from rpr_sim.world.sensors import SensorError, SensorSpec, sensors_from_config

#: s of sim time: the references are validated every 10 ms of the run before it starts, so a duration
#: must stay within what can be checked (3.6e5 samples; an hour at 1 kHz is 3.6e6 steps)
MAX_DURATION = 3600.0


@dataclass
class Scenario:
    name: str
    file: str
    description: str
    robot: str
    duration: float
    mode: str
    dt: float
    substeps: int
    integrator: str
    q0: np.ndarray
    qd0: np.ndarray
    plant: dict[str, Any]
    references: dict[str, dict[str, Any]]  # kind -> spec mapping
    environment: dict[str, Any]
    scheme: str
    controller_robot: str
    controller_params: dict[str, Any]
    metrics: dict[str, Any] = field(default_factory=dict)
    figure: str = ""
    figure_note: str = ""
    raw: dict[str, Any] = field(default_factory=dict)
    environment_node: bool = False  # the environment runs as a node (for type none: answering zero wrenches)
    sensors: SensorSpec | None = None  # what the plant's readings add to its state (None: it publishes its state)

    @property
    def period(self) -> float:
        return self.dt * self.substeps

    @property
    def steps(self) -> int:
        return round(self.duration / self.period)

    def section(self, key: str) -> Section:
        return Section(self.raw[key], file=self.file, path=key)

    @property
    def free_space(self) -> bool:
        return self.environment.get("type", "none") == "none"

    def contact_section(self) -> Section:
        """The contact model's mapping (environment without ``node``), for rpr_sim.world.contact.contact_from_config."""
        return Section(self.environment, file=self.file, path="environment")


def _mapping(section: Section, key: str) -> dict[str, Any]:
    """An optional mapping of free keys (checked by their user): {} when absent or empty."""
    value = section.raw(key, {}) or {}
    if not isinstance(value, dict):
        raise section.error(key, f"expected a mapping of names to values, got {value!r}")
    return dict(value)


def load_scenario(name_or_path: str | os.PathLike) -> Scenario:
    """Parse and validate a scenario, its references, environment and controller parameters."""
    from rpr_controllers.base import ParameterError, load_law
    from rpr_sim.model import UnreachableError, load_robot
    from rpr_sim.world.contact import contact_from_config
    from rpr_sim.world.trajectories import reference_from_config, validate_reference

    path = resolve(name_or_path, "scenarios")
    data = load_yaml(path)
    s = Section(data, file=path)
    name = Path(path).stem
    description = s.string("description")
    figure = str(s.raw("figure", ""))
    figure_note = s.string("figure_note", "")
    robot_name = s.string("robot", "rpr")
    try:
        model = load_robot(robot_name)
    except ConfigError as exc:
        raise ConfigError(f"robot: {exc}", file=path, key="robot") from None
    duration = s.number("duration", min=0.0, exclusive_min=True, max=MAX_DURATION)
    mode = s.string("mode", "lockstep", choices=["lockstep", "realtime"])
    ph = s.section("physics", {})
    dt = ph.number("dt", 0.001, min=1e-6, max=0.1)
    substeps = ph.integer("substeps", 1, min=1, max=1000)
    integrator = ph.string("integrator", "rk4", choices=["rk4", "semi_implicit_euler"])
    ph.done()
    n = model.nq
    ini = s.section("initial", {})
    if ini.has("position"):
        position = np.array(ini.vector("position", length=3))
        hint = np.array(ini.vector("q_hint", list(0.5 * (model.lower + model.upper)), length=n))
        try:
            q0 = model.ik(position, q_hint=hint)
        except UnreachableError as exc:
            raise ini.error("position", str(exc)) from None
    else:
        q0 = np.array(ini.vector("q", [0.0] * n, length=n))
    qd0 = np.array(ini.vector("qd", [0.0] * n, length=n))
    ini.done()
    bad = np.nonzero((q0 < model.lower) | (q0 > model.upper))[0]
    if bad.size:
        i = bad[0]
        raise ConfigError(f"{model.joint_names[i]} = {q0[i]:g} is outside its limits "
                          f"[{model.lower[i]:g}, {model.upper[i]:g}]", file=path, key="initial.q")
    pl = s.section("plant", {})
    plant = {
        "effort_limit": pl.vector("effort_limit", list(model.effort_limit), length=n, min=0.0),
        "watchdog_timeout": pl.number("watchdog_timeout", 0.05, min=0.001, max=10.0),
        "max_contact_force": pl.number("max_contact_force", 1e4, min=0.0, exclusive_min=True),
        "safe_damping": pl.vector("safe_damping", [5.0] * n, length=n, min=0.0),
    }
    pl.done()
    rs = s.section("reference", {})
    references: dict[str, dict[str, Any]] = {}
    t_end = duration
    for kind, dim in (("joint", n), ("cartesian", 3), ("force", 3)):
        if rs.has(kind):
            sec = rs.section(kind)
            ref = reference_from_config(sec, kind, dim)
            try:
                validate_reference(ref, model, t_end)
            except ValueError as exc:
                raise ConfigError(str(exc), file=path, key=f"reference.{kind}") from None
            references[kind] = dict(rs.data[kind])
    rs.done()
    es = s.section("environment", {"type": "none"})
    node = es.boolean("node", es.data.get("type") != "none")  # a contact model always runs as a node
    contact_from_config(es)
    if not node and es.data["type"] != "none":
        raise es.error("node", f"a contact model ({es.data['type']}) runs in the environment node: "
                               "node: false needs type: none")
    environment = {k: v for k, v in es.data.items() if k != "node"}
    cs = s.section("controller")
    scheme = cs.string("scheme")
    controller_robot = cs.string("robot", robot_name)
    params = _mapping(cs, "params")
    cs.done()
    try:
        law_cls = load_law(scheme)
        ctrl_model = load_robot(controller_robot)
        law_cls(ctrl_model, params)
    except (ParameterError, ValueError) as exc:
        raise ConfigError(str(exc), file=path, key="controller") from None
    missing = sorted(k for k in law_cls.NEEDS if k in ("joint", "cartesian", "force") and k not in references)
    if missing:
        raise ConfigError(f"scheme '{scheme}' needs reference.{missing[0]}", file=path, key="reference")
    ms = s.section("metrics", {})
    metrics = {
        "settle_tolerance": ms.number("settle_tolerance", 0.02, min=0.0),
        "steady_state_window": ms.number("steady_state_window", 1.0, min=0.0),
        "experiment": ms.string("experiment", ""),
        "options": _mapping(ms, "options"),
    }
    if metrics["experiment"]:
        from rpr_sim.tools.experiments import EXPERIMENTS

        if metrics["experiment"] not in EXPERIMENTS:
            raise ms.error("experiment", f"unknown experiment (known: {', '.join(sorted(EXPERIMENTS))})")
    ms.done()
    sensors = None
    if s.has("sensors"):
        try:
            sensors = sensors_from_config(s.section("sensors"), n)
        except SensorError as exc:  # (the keys were checked already: this is the seed's range)
            raise ConfigError(exc.message, file=path, key=f"sensors.{exc.key}") from None
        if not sensors.enabled:
            sensors = None  # every standard deviation and resolution zero: the state as it is
    s.done()
    return Scenario(name=name, file=str(path), description=description, robot=robot_name, duration=duration,
                    mode=mode, dt=dt, substeps=substeps, integrator=integrator, q0=q0, qd0=qd0, plant=plant,
                    references=references, environment=environment, scheme=scheme,
                    controller_robot=controller_robot, controller_params=params, metrics=metrics, figure=figure,
                    figure_note=figure_note, raw=data, environment_node=node, sensors=sensors)


def list_scenarios() -> list[tuple[str, str]]:
    """(name, description) of every scenario in config/scenarios."""
    out = []
    for p in sorted((config_dir() / "scenarios").glob("*.yaml")):
        try:
            desc = str(load_yaml(p).get("description", ""))
        except ConfigError as exc:
            desc = f"(invalid: {exc})"
        out.append((p.stem, desc))
    return out
