"""A scenario resolved once into a plan: what one run is, before anything is built or started.

    plan = plan_of(load_scenario("demo"), Path("runs/demo"), "lockstep", record=True)

The plan holds the robots, the contact model's config (and whether it is free space), the references,
the control law and its parameters, and the graph: the nodes in the order rpr-run starts them (the
plant last, as it waits for the others), each with its executable, its parameters (the params file
rpr-run writes), the topics it publishes with the nodes that subscribe to each (their number is the
node's ``expected_subscribers``), and the topics it subscribes to. Who publishes and subscribes what is
read from the topic table, rpr_interfaces.topics.TOPICS, whose conditions are evaluated here.

Building a plan builds no plant, no contact model and no law: core_loop builds those from the plan,
rpr-run starts the plan's nodes, and ``rpr-run --dry-run`` prints them.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import yaml

from rpr_controllers.base import ControlLaw, load_law
from rpr_interfaces import markers as MK
from rpr_interfaces import topics as T
from rpr_sim.model.config import ConfigError
from rpr_sim.tools.scenario import Scenario

MODES = ("lockstep", "realtime")
REFERENCE_KINDS = ("joint", "cartesian", "force")

#: the roles in the order rpr-run starts their nodes: the plant last, as it waits for every other one
#: in the run's folder: what the producers published, written by rpr-run before it stops the recorder
EXPECTED_COUNTS = "expected_counts.json"
START_ORDER = ("trajectory", "environment", "controller", "recorder", "plant")

#: lockstep: the trajectory answers /clock t_k with the references of t_(k+2). Beside the busy recorder it
#: was late for t_(k+1) on 23 % of the steps (the controller then waited for it); one period more of slack
REFERENCE_LOOKAHEAD_STEPS = 2

COMMON_PARAMS = {"executor": "events", "ready_timeout": 30.0}  # every node's, before its own

#: named last in a node's expected_subscribers, after the table's order of the others: the controller
#: listed it after /controller/markers before there was a plan, and its params file stays byte for byte
EXPECTED_LAST = frozenset({T.CONTROLLER_DIAGNOSTICS})


@dataclass(frozen=True)
class NodePlan:
    """One node of the graph."""

    name: str  # the ROS node name: the role's, or the control law's for the controller
    executable: str  # its entry point
    role: str  # a key of rpr_interfaces.topics.ROLES
    params: Mapping[str, Any]  # its ROS parameters, in the order of its params file
    publishes: Mapping[str, tuple[str, ...]]  # topic -> the nodes that subscribe to it
    subscribes: Mapping[str, str]  # topic -> the node that publishes it

    @property
    def expected_subscribers(self) -> dict[str, int]:
        """Published topic -> how many nodes of the graph subscribe to it (0: none, not waited for)."""
        return {topic: len(nodes) for topic, nodes in self.publishes.items()}


@dataclass(frozen=True)
class Plan:
    """One run of a scenario, resolved: what core_loop builds and what rpr-run starts."""

    scenario: Scenario
    mode: str  # lockstep or realtime
    record: bool  # a bag is recorded: the recorder runs
    out: Path  # the run's folder (the params name files under it; nothing is created)
    robot: str  # the simulated robot
    controller_robot: str  # the robot model the law is given
    contact: Mapping[str, Any]  # the contact model's config, for rpr_sim.world.contact.contact_from_config
    free_space: bool
    environment_node: bool  # an environment node runs (for every contact model; in free space if asked)
    references: Mapping[str, Mapping[str, Any]]  # kind -> its config, in REFERENCE_KINDS order
    law: type[ControlLaw]
    law_params: Mapping[str, Any]  # the scenario's controller params
    conditions: frozenset[str]  # the rpr_interfaces.topics.CONDITIONS that hold for this run
    nodes: tuple[NodePlan, ...]  # in START_ORDER

    @property
    def topics(self) -> dict[str, str]:
        """Topic -> type of everything the graph publishes, in the table's order (what the recorder records)."""
        published = {t for n in self.nodes for t in n.publishes}
        return {name: topic.type for name, topic in T.TOPICS.items() if name in published}

    def node(self, name: str) -> NodePlan:
        for n in self.nodes:
            if n.name == name:
                return n
        raise KeyError(f"no node {name!r} in the plan of {self.scenario.name} (nodes: "
                       f"{', '.join(n.name for n in self.nodes)})")

    def as_dict(self) -> dict[str, Any]:
        """The plan as plain data (what --dry-run --format yaml/json prints)."""
        return {
            "scenario": self.scenario.name, "file": self.scenario.file, "mode": self.mode, "record": self.record,
            "out": str(self.out), "robot": self.robot, "controller_robot": self.controller_robot,
            "environment": {"contact": dict(self.contact), "free_space": self.free_space,
                            "node": self.environment_node},
            "references": {k: dict(v) for k, v in self.references.items()},
            "law": {"scheme": self.law.NAME, "needs": sorted(self.law.NEEDS), "params": dict(self.law_params)},
            "conditions": sorted(self.conditions),
            "nodes": [{"name": n.name, "executable": n.executable, "role": n.role, "parameters": dict(n.params),
                       "publishes": {t: {"type": T.TOPICS[t].type, "subscribers": list(s)}
                                     for t, s in n.publishes.items()},
                       "subscribes": dict(n.subscribes)} for n in self.nodes],
        }


def _floats(values) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=float).reshape(-1)]


def _flow(value: Any) -> str:
    """A value as one line of YAML flow style (a string as it is, when YAML reads it back the same)."""
    return yaml.safe_dump([value], default_flow_style=True, width=1 << 30).strip()[1:-1]


def law_ros_params(scheme: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """Scenario controller params -> ROS parameter values of the declared types."""
    out: dict[str, Any] = {}
    for spec in load_law(scheme).PARAMS:
        if spec.name not in params:
            continue
        v = params[spec.name]
        if spec.kind in ("bool", "choice"):
            out[spec.name] = v
        elif spec.kind == "scalar":
            out[spec.name] = float(v)
        else:
            out[spec.name] = _floats(v)
    return out


def conditions_of(sc: Scenario, law: type[ControlLaw], record: bool) -> frozenset[str]:
    """The rpr_interfaces.topics.CONDITIONS that hold for a run of this scenario."""
    holds = {T.ALWAYS, *(f"{kind} reference" for kind in sc.references), *(f"needs {k}" for k in law.NEEDS)}
    if sc.references:
        holds.add("references")
    if sc.environment_node:
        holds.add("environment node")
        if not sc.free_space:
            holds.add("contact model")
    if MK.has_markers(law.NEEDS):
        holds.add("markers")
    if record:
        holds.add("record")
    unknown = holds - set(T.CONDITIONS)
    if unknown:  # a law's NEEDS the topic table does not name
        raise ConfigError(f"{sc.scheme} NEEDS {sorted(unknown)[0][6:]!r}, which no topic "
                          "provides", file=sc.file, key="controller.scheme")
    return frozenset(holds)


def _params(role: str, sc: Scenario, mode: str, out: Path, expected: list[str], subscribes: list[str],
            peers: list[str]) -> dict[str, Any]:
    """A node's own ROS parameters, in the order of its params file."""
    if role == "trajectory":
        params = {"robot": sc.robot, "duration": sc.duration, "use_sim_time": True,
                  "lookahead_period": sc.period if mode == "lockstep" else 0.0,
                  "lookahead_steps": REFERENCE_LOOKAHEAD_STEPS, "expected_subscribers": expected}
        for kind in REFERENCE_KINDS:
            if kind in sc.references:
                params[f"{kind}_reference"] = yaml.safe_dump(sc.references[kind], default_flow_style=True).strip()
        return params
    if role == "environment":
        return {"contact": yaml.safe_dump(sc.environment, default_flow_style=True).strip(), "use_sim_time": True,
                "expected_subscribers": expected}
    if role == "controller":
        return {"robot": sc.controller_robot, "mode": mode, "use_sim_time": True, "expected_subscribers": expected,
                **law_ros_params(sc.scheme, sc.controller_params)}
    if role == "recorder":
        return {"bag_dir": str(out / "bag"), "topics": subscribes, "use_sim_time": True, "robot": sc.robot,
                "latched_topics": [t for t in subscribes if t in T.LATCHED_TOPICS] or [""],
                "expected_counts_file": str(out / EXPECTED_COUNTS)}
    params = {"robot": sc.robot, "initial_q": _floats(sc.q0), "initial_qd": _floats(sc.qd0), "dt": sc.dt,
              "substeps": sc.substeps, "integrator": sc.integrator, "mode": mode, "duration": sc.duration,
              "effort_limit": _floats(sc.plant["effort_limit"]), "watchdog_timeout": sc.plant["watchdog_timeout"],
              "max_contact_force": sc.plant["max_contact_force"], "safe_damping": _floats(sc.plant["safe_damping"]),
              "use_contact": sc.environment_node, "peers": peers, "use_sim_time": False,
              "expected_subscribers": expected}
    if sc.sensors is not None:  # only then: the params files of a run without sensors stay as they were
        params.update({f"sensor_{key}": value if key == "seed" else _floats(value)
                       for key, value in sc.sensors.as_dict().items()})
    return params


def plan_of(sc: Scenario, out: Path | None = None, mode: str | None = None, record: bool = True) -> Plan:
    """Resolve a loaded scenario into its plan. ``out`` defaults to runs/<scenario>, ``mode`` to the
    scenario's."""
    out = Path("runs") / sc.name if out is None else Path(out)
    mode = mode or sc.mode
    if mode not in MODES:
        raise ConfigError(f"expected one of {', '.join(MODES)}, got {mode!r}", key="mode")
    law = load_law(sc.scheme)
    holds = conditions_of(sc, law, record)
    name = {r: sc.scheme if r == "controller" else r for r in START_ORDER if T.ROLES[r] in holds}  # running roles
    published = [t for t in T.TOPICS.values() if t.publisher in name and t.when in holds]
    readers = {t.name: tuple(name[s.role] for s in t.subscribers if s.role in name and s.when in holds)
               for t in published}
    nodes: list[NodePlan] = []
    for role in name:
        publishes = {t.name: readers[t.name] for t in published if t.publisher == role}
        subscribes = {t.name: name[t.publisher] for t in published if name[role] in readers[t.name]}
        expected = [f"{t}={len(n)}" for t, n in sorted(publishes.items(), key=lambda tn: tn[0] in EXPECTED_LAST)
                    if n] or [""]
        params = {**COMMON_PARAMS, **_params(role, sc, mode, out, expected, list(subscribes), [n.name for n in nodes]),
                  "summary_file": str(out / "summaries" / f"{name[role]}.json")}
        nodes.append(NodePlan(name[role], name[role], role, MappingProxyType(params), MappingProxyType(publishes),
                              MappingProxyType(subscribes)))
    return Plan(scenario=sc, mode=mode, record=record, out=out, robot=sc.robot, controller_robot=sc.controller_robot,
                contact=MappingProxyType(dict(sc.environment)), free_space=sc.free_space,
                environment_node=sc.environment_node,
                references=MappingProxyType({k: sc.references[k] for k in REFERENCE_KINDS if k in sc.references}),
                law=law, law_params=MappingProxyType(dict(sc.controller_params)), conditions=holds,
                nodes=tuple(nodes))


def format_table(plan: Plan) -> str:
    """The graph as a readable table: each node's executable, parameters, and topics."""
    space = "free space" if plan.free_space else "contact model"
    node = "environment node" if plan.environment_node else "no environment node"
    bag = f"bag in {plan.out / 'bag'}" if plan.record else "no bag"
    lines = [f"{plan.scenario.name}: {plan.mode}, {bag}; {len(plan.nodes)} nodes, in the order rpr-run starts "
             "them (dry run: nothing is started)",
             f"robot {plan.robot}, controller robot {plan.controller_robot}, law {plan.law.NAME} "
             f"(needs {', '.join(sorted(plan.law.NEEDS))}), references: {', '.join(plan.references) or 'none'}",
             f"environment {_flow(dict(plan.contact))} ({space}, {node})"]
    for n in plan.nodes:
        width = max([len(k) for k in n.params] + [len(t) for t in (*n.publishes, *n.subscribes)])
        lines += ["", f"node {n.name}  (executable {n.executable}, role {n.role})", "  parameters:"]
        lines += [f"    {k:<{width}}  {_flow(v)}" for k, v in n.params.items()]
        lines.append("  publishes:" if n.publishes else "  publishes: nothing")
        lines += [f"    {t:<{width}}  {len(s)} subscriber{'' if len(s) == 1 else 's'}"
                  f"{': ' + ', '.join(s) if s else ''}" for t, s in n.publishes.items()]
        lines.append("  subscribes:" if n.subscribes else "  subscribes: nothing")
        lines += [f"    {t:<{width}}  from {p}" for t, p in n.subscribes.items()]
    return "\n".join(lines)


FORMATS = ("table", "yaml", "json")


def format_plan(plan: Plan, fmt: str = "table") -> str:
    if fmt == "table":
        return format_table(plan)
    if fmt == "yaml":
        return yaml.safe_dump(plan.as_dict(), sort_keys=False, width=1 << 30).rstrip()
    if fmt == "json":
        return json.dumps(plan.as_dict(), indent=2)
    raise ConfigError(f"expected one of {', '.join(FORMATS)}, got {fmt!r}", key="format")
