"""rpr-replay: drive a controller from a recorded run, step by step, and compare its commands with the bag's.

    rpr-replay runs/joint_inverse_dynamics/bag --out runs/jid_replay            # on the graph
    rpr-replay runs/joint_inverse_dynamics/bag --in-process --out runs/jid_rp  # the law alone
    rpr-replay <bag> -p KP:=200.0 --out <dir>                                  # other gains
    rpr-replay <bag> --scheme joint_pd_gravity --out <dir>                     # another scheme

Each step k of the bag is one recorded ``/joint_states`` message (stamp t_k) with the references the law
NEEDS and ``/ee_wrench``, each the one stamped t_k (or, in a bag whose inputs are not stamped alike, the
newest before t_k, restamped t_k: held). On the graph the controller node starts through its own entry
point (``controller_command``) in lockstep on a domain of its own, and the player node
(rpr_sim.nodes.player.StepPlayer) publishes the recorded bytes of step k, then waits for the
``/effort_command`` stamped t_k before it plays step k+1. ``--in-process`` runs the same
rpr_controllers.base.Controller on the same inputs without middleware. Both write ``<out>/bag`` (the
inputs as played, the new ``/effort_command`` and ``/controller/state``; the same bytes either way) and
the comparison with the recorded ``/effort_command``: ``comparison.json``, ``comparison.md`` and
``comparison.png`` (both commands per joint, and their difference).

The recorded controller and its parameters come from the params file next to the bag
(``params/<scheme>.yaml``, as rpr-run writes it), else the scenario that ``run.json`` next to the bag
names; then, on top, the bag's own ``/parameter_events`` (the controller's declarations, and every
change, applied from the first step stamped after the event; on the graph through the node's
set_parameters service). ``--scheme`` and ``-p`` override them; a bag from elsewhere needs ``--scheme``.
"""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rpr_controllers.base import Controller, ParameterError, References, State, known_schemes, load_law
from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_interfaces.bag import BagWriter
from rpr_sim.model import load_robot
from rpr_sim.model.config import ConfigError
from rpr_sim.tools.cli import RunFailed, parser, run_cli

PROG = "rpr-replay"
#: the input topic of each kind a law NEEDS (rpr_controllers.base.ControlLaw.NEEDS)
NEED_TOPICS = {"joint": T.JOINT_REFERENCE, "cartesian": T.CARTESIAN_REFERENCE, "force": T.FORCE_REFERENCE,
               "wrench": T.EE_WRENCH}
MCAP_MAGIC = b"\x89MCAP0\r\n"
_STAMP = struct.Struct("<iI")

EPILOG = """examples:
  rpr-run joint_inverse_dynamics --out runs/jid && rpr-replay runs/jid/bag --out runs/jid_replay
  rpr-replay runs/jid/bag --in-process --out runs/jid_inproc       # the law alone, no middleware
  rpr-replay runs/jid/bag -p 'KP:=[200.0, 100.0, 100.0]' --in-process --out runs/jid_kp
  rpr-replay recorded_elsewhere/ --scheme joint_pd_gravity -p robot:=rpr --out runs/other

The comparison: comparison.md (per joint the largest and RMS difference from the recorded
/effort_command, the first step where they differ), comparison.json, comparison.png.

exit codes: 0 the replay ran (whether or not the commands differ: read the comparison), 1 the replay
failed (the controller died or did not answer), 2 bad input (the bag: missing, truncated, empty, a
topic missing or of the wrong type; a scheme or a parameter), 130/143 interrupted
"""


# --- the bag ------------------------------------------------------------------------------------

@dataclass
class Recording:
    """The messages of a bag that a replay reads: topic -> [(stamp ns, CDR bytes)] in log order."""

    bag: Path
    types: dict[str, str]  # every topic with a message -> its type
    messages: dict[str, list[tuple[int, bytes]]]
    parameter_events: list[Any] = field(default_factory=list)  # decoded rcl_interfaces/ParameterEvent

    def stamped(self, topic: str) -> dict[int, bytes]:
        """stamp -> bytes (the first message of each stamp)."""
        out: dict[int, bytes] = {}
        for t, data in self.messages.get(topic, ()):
            out.setdefault(t, data)
        return out


def check_bag(path: Path) -> list[Path]:
    """The .mcap files of a bag directory (or a file), refusing a missing, truncated or empty one."""
    from rpr_interfaces.bag import mcap_files

    if not path.exists():
        raise ConfigError(f"bag {path}: no such file or directory")
    try:
        files = mcap_files(path)
    except (FileNotFoundError, OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise ConfigError(f"bag {path}: {exc}") from None
    for f in files:
        with open(f, "rb") as fh:
            head = fh.read(8)
            fh.seek(max(f.stat().st_size - 8, 0))
            tail = fh.read(8)
        if head != MCAP_MAGIC:
            raise ConfigError(f"bag {path}: {f.name} is not an MCAP file")
        if tail != MCAP_MAGIC or f.stat().st_size < 16:
            raise ConfigError(f"bag {path}: {f.name} is truncated (no MCAP footer: was its recorder killed?); "
                              f"recover it first: rpr-bag-recover {path} --out {path}_recovered")
    return files


def read_recording(path: str | Path, topics: Sequence[str]) -> Recording:
    """The raw messages of ``topics`` (and /parameter_events, decoded) of a rosbag2 MCAP bag."""
    from mcap.reader import make_reader

    path = Path(path)
    files = check_bag(path)
    wanted = set(topics)
    types: dict[str, str] = {}
    messages: dict[str, list[tuple[int, bytes]]] = {t: [] for t in topics}
    events = []
    try:
        for f in files:
            with open(f, "rb") as fh:
                for schema, channel, message in make_reader(fh).iter_messages(log_time_order=True):
                    topic = channel.topic
                    types.setdefault(topic, schema.name if schema is not None else "")
                    if topic in wanted:
                        t = W.stamp_of(message.data)
                        messages[topic].append((message.log_time if t is None else t, bytes(message.data)))
                    elif topic == T.PARAMETER_EVENTS:
                        try:
                            events.append(W.decode(T.PARAMETER_EVENTS_TYPE, bytes(message.data)))
                        except ValueError:
                            continue  # no ParameterEvent: left out, as rpr-report does
    except Exception as exc:  # mcap raises its own errors on a damaged file (bad records, CRC)
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"bag {path}: cannot read it ({type(exc).__name__}: {exc}); if its recorder was "
                          f"killed, recover it first: rpr-bag-recover {path} --out {path}_recovered") from None
    if not types:
        raise ConfigError(f"bag {path} is empty: it holds no message")
    return Recording(path, {t: W.normalize_type(n) for t, n in types.items()}, messages, events)


def require_topics(rec: Recording, topics: Sequence[str], who: str) -> None:
    """One line naming the first topic that is missing or of another type than the graph's."""
    for topic in topics:
        want = T.TOPICS[topic].type
        got = rec.types.get(topic)
        if got is None or not rec.messages.get(topic):
            raise ConfigError(f"bag {rec.bag} has no {topic} ({want}), which {who} needs")
        if got != want:
            raise ConfigError(f"bag {rec.bag}: {topic} is {got}, expected {want} ({who} needs it)")


# --- the recorded controller ----------------------------------------------------------------------

@dataclass
class ControllerSetup:
    """The controller a replay runs: its scheme, robot model, start parameters (ROS values) and the
    changes to apply while it runs (stamp ns, name, value), with where they came from."""

    scheme: str
    robot: str
    params: dict[str, Any]
    changes: list[tuple[int, str, Any]] = field(default_factory=list)
    source: str = ""

    @property
    def needs(self) -> frozenset[str]:
        return load_law(self.scheme).NEEDS

    def input_topics(self) -> list[str]:
        """The topics the controller subscribes to, /joint_states first."""
        return [T.JOINT_STATES, *(t for k, t in NEED_TOPICS.items() if k in self.needs)]


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """-p KEY:=VALUE (the value read as YAML, as ros2's -p does) -> {KEY: value}."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition(":=")
        if not sep or not key:
            raise ConfigError(f"-p {item!r}: expected KEY:=VALUE (e.g. -p KP:=200.0)")
        try:
            out[key] = yaml.safe_load(text)
        except yaml.YAMLError:
            raise ConfigError(f"-p {key}: cannot read the value {text!r}") from None
    return out


def recorded_controller(rec: Recording) -> ControllerSetup | None:
    """What the bag and its run folder say about the controller that ran, or None."""
    from rpr_sim.tools.report import parameter_value, params_files

    schemes = set(known_schemes())
    setup: ControllerSetup | None = None
    run_dir = rec.bag.parent if rec.bag.is_dir() else rec.bag.parent.parent
    files = {n: p for n, p in params_files(run_dir / "params").items() if n in schemes}
    if files:
        scheme, params = next(iter(files.items()))
        gains = {s.name: params[s.name] for s in load_law(scheme).PARAMS if s.name in params}
        setup = ControllerSetup(scheme, str(params.get("robot", "rpr")), gains,
                                source=f"{run_dir / 'params' / (scheme + '.yaml')}")
    elif (run_dir / "run.json").is_file():
        try:
            name = json.loads((run_dir / "run.json").read_text()).get("scenario")
        except (OSError, ValueError, AttributeError):
            name = None
        if name:
            from rpr_sim.tools.plan import law_ros_params
            from rpr_sim.tools.scenario import load_scenario

            try:
                sc = load_scenario(name)
            except (ConfigError, OSError) as exc:
                raise ConfigError(f"{run_dir / 'run.json'} names scenario {name!r}, which does not load ({exc}); "
                                  "give --scheme and -p") from None
            setup = ControllerSetup(sc.scheme, sc.controller_robot, law_ros_params(sc.scheme, sc.controller_params),
                                    source=f"scenario {name} (from {run_dir / 'run.json'})")
    # the bag's own record: a controller's declarations, then its changes
    for event in rec.parameter_events:
        node = str(event.node).lstrip("/").rpartition("/")[2]
        if node not in schemes or (setup is not None and node != setup.scheme):
            continue
        if setup is None:
            setup = ControllerSetup(node, "rpr", {}, source="")
        names = {s.name for s in load_law(node).PARAMS} | {"robot"}
        stamp = int(event.stamp.sec) * T.NS_PER_S + int(event.stamp.nanosec)
        for p in event.new_parameters:
            if str(p.name) in names and (v := parameter_value(p.value)) is not None:
                if str(p.name) == "robot":
                    setup.robot = str(v)
                else:
                    setup.params[str(p.name)] = v
        for p in event.changed_parameters:
            if str(p.name) in names and str(p.name) != "robot" and (v := parameter_value(p.value)) is not None:
                setup.changes.append((stamp, str(p.name), v))
        if T.PARAMETER_EVENTS not in setup.source:
            setup.source = ", ".join(filter(None, (setup.source, f"{T.PARAMETER_EVENTS} of {rec.bag}")))
    return setup


def controller_setup(rec: Recording, scheme: str | None, overrides: Mapping[str, Any]) -> ControllerSetup:
    """The controller to replay: the recorded one, or ``scheme``; ``overrides`` (-p) on top, validated
    by the law (an unknown name or a bad value is refused naming the key)."""
    recorded = recorded_controller(rec)
    if scheme is None:
        if recorded is None:
            raise ConfigError(f"bag {rec.bag} does not say which controller ran (no params/ or run.json next to "
                              f"it, no controller in {T.PARAMETER_EVENTS}): give --scheme "
                              f"(one of {', '.join(known_schemes())})")
        setup = recorded
    else:
        try:
            load_law(scheme)
        except ValueError as exc:
            raise ConfigError(f"--scheme: {exc}") from None
        if recorded is not None and recorded.scheme == scheme:
            setup = recorded
        else:  # another law: its own defaults, on the recorded robot model
            setup = ControllerSetup(scheme, recorded.robot if recorded else "rpr", {}, source="--scheme")
    over = dict(overrides)
    if "robot" in over:
        setup.robot = str(over.pop("robot"))
    law_cls = load_law(setup.scheme)
    from rpr_sim.tools.plan import law_ros_params

    for key in over:
        try:
            law_cls.spec(key)
        except ParameterError:
            raise ConfigError(f"-p {key}: {setup.scheme} has no parameter '{key}' (known: robot, "
                              f"{', '.join(s.name for s in law_cls.PARAMS)})") from None
    try:
        params = law_ros_params(setup.scheme, {**setup.params, **over})
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"-p: {exc}") from None
    setup.params = params
    setup.changes = [c for c in setup.changes if c[1] not in over]  # a value given with -p holds throughout
    if over:
        setup.source = f"{setup.source}; -p {', '.join(sorted(over))}" if setup.source else f"-p {', '.join(over)}"
    try:
        model = load_robot(setup.robot)
    except ConfigError as exc:
        raise ConfigError(f"robot {setup.robot!r}: {exc}") from None
    try:
        law = law_cls(model, setup.params)
        for _t, name, value in setup.changes:
            law.check_param(name, value)
    except ParameterError as exc:
        raise ConfigError(f"-p {exc}" if str(exc).split(":")[0] in over else str(exc)) from None
    return setup


def check_joints(rec: Recording, setup: ControllerSetup) -> None:
    """The recorded joint states name the joints of the controller's robot model, in its order (the node
    refuses any other state, and would never answer)."""
    names = load_robot(setup.robot).joint_names
    t, data = rec.messages[T.JOINT_STATES][0]
    try:
        _t, got, q, qd, _e = W.read_joint_state(data)
    except ValueError as exc:
        raise ConfigError(f"bag {rec.bag}: {T.JOINT_STATES} at t = {T.seconds(t):.6g} s: {exc}") from None
    if got != names or len(q) != len(names) or len(qd) != len(names):
        raise ConfigError(f"bag {rec.bag}: {T.JOINT_STATES} names {got} with {len(q)} positions and {len(qd)} "
                          f"velocities; the robot {setup.robot!r} has {names} (another model: -p robot:=...)")


# --- the steps -----------------------------------------------------------------------------------

@dataclass
class Steps:
    """The steps to play: per step its stamp and the bytes of every input topic, in publish order
    (references and wrench first, /joint_states last, as the plant and the trajectory's lookahead
    deliver them); ``held`` counts the inputs taken from an earlier stamp, per topic."""

    stamps: list[int]
    inputs: list[list[tuple[str, bytes]]]
    held: dict[str, int]
    skipped: int  # states before the first input of some kind: no command can be computed


def restamp(data: bytes, t_ns: int) -> bytes:
    """The CDR bytes of a header-first message with its stamp set to t_ns."""
    buf = bytearray(data)
    _STAMP.pack_into(buf, 4, *T.split_ns(t_ns))
    return bytes(buf)


def build_steps(rec: Recording, topics: Sequence[str]) -> Steps:
    states = rec.stamped(T.JOINT_STATES)
    tables = {t: rec.stamped(t) for t in topics if t != T.JOINT_STATES}
    sorted_stamps = {t: sorted(table) for t, table in tables.items()}
    pos = dict.fromkeys(tables, -1)
    held = dict.fromkeys(tables, 0)
    stamps, inputs, skipped = [], [], 0
    for t in sorted(states):
        row: list[tuple[str, bytes]] = []
        for topic, table in tables.items():
            keys = sorted_stamps[topic]
            while pos[topic] + 1 < len(keys) and keys[pos[topic] + 1] <= t:
                pos[topic] += 1
            if pos[topic] < 0:
                row = []
                break
            at = keys[pos[topic]]
            if at == t:
                row.append((topic, table[at]))
            else:
                held[topic] += 1
                row.append((topic, restamp(table[at], t)))
        if tables and not row:
            skipped += 1
            continue
        row.append((T.JOINT_STATES, states[t]))
        stamps.append(t)
        inputs.append(row)
    if not stamps:
        raise ConfigError(f"bag {rec.bag}: no step to play: no {T.JOINT_STATES} at or after the first "
                          f"{', '.join(tables)}")
    return Steps(stamps, inputs, {t: n for t, n in held.items() if n}, skipped)


# --- in-process ----------------------------------------------------------------------------------

def _vec3(v: Any) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


def decode_inputs(row: Sequence[tuple[str, bytes]]) -> tuple[int, State, References, np.ndarray | None]:
    """One step's inputs as the controller node reads them (the same float64 values)."""
    refs = References()
    wrench = None
    for topic, data in row:
        if topic == T.JOINT_STATES:
            t, _names, q, qd, _effort = W.read_joint_state(data)
            state = State(np.array(q), np.array(qd))
        elif topic == T.JOINT_REFERENCE:
            _t, _names, points = W.read_joint_trajectory(data)
            p, v, a, _e = points[0]
            refs.joint = (np.array(p), np.array(v), np.array(a))
        elif topic == T.CARTESIAN_REFERENCE:
            pt = W.decode(T.TOPICS[topic].type, data).points[0]
            refs.cartesian = (_vec3(pt.transforms[0].translation), _vec3(pt.velocities[0].linear),
                              _vec3(pt.accelerations[0].linear))
        elif topic == T.FORCE_REFERENCE:
            refs.force = _vec3(W.decode(T.TOPICS[topic].type, data).wrench.force)
        elif topic == T.EE_WRENCH:
            w = W.decode(T.TOPICS[topic].type, data).wrench
            wrench = np.array([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z])
    return t, state, refs, wrench


def replay_in_process(setup: ControllerSetup, steps: Steps) -> list[tuple[int, bytes, bytes]]:
    """(stamp, /effort_command bytes, /controller/state bytes) of every step, from the law alone."""
    model = load_robot(setup.robot)
    law = load_law(setup.scheme)(model, setup.params)
    controller = Controller(law)
    cmd_bytes = W.JointStateBytes(model.joint_names, 0, 0, model.nq)
    state_bytes = W.LabelledValuesBytes()
    changes = sorted(setup.changes)
    out = []
    for stamp, row in zip(steps.stamps, steps.inputs, strict=True):
        while changes and changes[0][0] < stamp:  # applied from the first step stamped after the event
            _at, name, value = changes.pop(0)
            law.set_param(name, value)
        try:
            t, state, refs, wrench = decode_inputs(row)
        except (ValueError, IndexError, AttributeError) as exc:
            raise ConfigError(f"a recorded input at t = {T.seconds(stamp):.6f} s: {exc}") from None
        if state.q.shape != (model.nq,):
            raise ConfigError(f"{T.JOINT_STATES} has {state.q.size} positions, the robot {setup.robot!r} "
                              f"{model.nq} joints (give -p robot:=...)")
        tau = controller.step(T.seconds(t), state, refs, wrench)
        labels, values = law.diagnostics()
        out.append((t, cmd_bytes(t, tau), state_bytes(t, labels, values)))
    return out


# --- on the graph --------------------------------------------------------------------------------

def controller_command(scheme: str, params_file: Path) -> list[str]:
    """How the controller node is started: the generic ``controller`` entry point, which runs any law
    (built-in or plugin) by its name, with a params file."""
    from rpr_sim.tools.runner import find_executable

    return [find_executable("controller"), "--ros-args", "-p", f"scheme:={scheme}", "--params-file", str(params_file)]


def controller_params(setup: ControllerSetup, out: Path) -> dict[str, Any]:
    """The controller node's parameters for a replay: lockstep, sim time from the played states."""
    return {"executor": "events", "ready_timeout": 30.0, "robot": setup.robot, "mode": "lockstep",
            "use_sim_time": True, "expected_subscribers": [f"{T.EFFORT_COMMAND}=1", f"{T.CONTROLLER_STATE}=1"],
            **setup.params, "summary_file": str(out / "summaries" / f"{setup.scheme}.json")}


def replay_on_graph(setup: ControllerSetup, steps: Steps, out: Path, *, step_timeout: float = 30.0,
                    ready_timeout: float = 60.0) -> list[tuple[int, bytes, bytes]]:
    """Start the controller node, play every step to it through the player, and stop it."""
    import os

    from rpr_interfaces.process import PARENT_PID_ENV
    from rpr_sim.tools.domain import claim_domain
    from rpr_sim.tools.runner import _tail, child_env, stop_node

    for d in ("params", "logs", "summaries"):
        (out / d).mkdir(parents=True, exist_ok=True)
    pfile = out / "params" / f"{setup.scheme}.yaml"
    pfile.write_text(yaml.safe_dump({setup.scheme: {"ros__parameters": controller_params(setup, out)}},
                                    sort_keys=False))
    claim = claim_domain()
    env = child_env(claim.domain_id)
    env[PARENT_PID_ENV] = str(os.getpid())
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION"):
        os.environ[key] = env[key]
    from rpr_sim.model.config import DDS_PROFILES_ENV

    if DDS_PROFILES_ENV in env:
        os.environ[DDS_PROFILES_ENV] = env[DDS_PROFILES_ENV]
    log_path = out / "logs" / f"{setup.scheme}.log"
    from rpr_sim.nodes.player import StepPlayer

    player = proc = None
    try:
        with open(log_path, "w") as log:
            proc = subprocess.Popen(controller_command(setup.scheme, pfile), stdout=log, stderr=subprocess.STDOUT,
                                    env=env, start_new_session=True)
        player = StepPlayer(claim.domain_id, {t: T.TOPICS[t].type for t in setup.input_topics()})
        missing = player.wait_ready(setup.scheme, ready_timeout, alive=lambda: proc.poll() is None)
        if missing:
            raise RunFailed(f"the controller {setup.scheme} is not ready after {ready_timeout:g} s "
                            f"({'; '.join(missing)}); its log {log_path}:\n{_tail(log_path)}")
        got = []
        changes = sorted(setup.changes)
        for k, (stamp, row) in enumerate(zip(steps.stamps, steps.inputs, strict=True)):
            due = {}
            while changes and changes[0][0] < stamp:  # as in-process: from the first step stamped after it
                _at, name, value = changes.pop(0)
                due[name] = value
            if due and (why := player.set_parameters(setup.scheme, due, step_timeout)) is not None:
                raise RunFailed(f"step {k}: the recorded change of {', '.join(due)} was not applied: {why}")
            answer = player.step(stamp, row, step_timeout, alive=lambda: proc.poll() is None)
            if answer is None:
                how = "exited" if proc.poll() is not None else f"sent no {T.EFFORT_COMMAND} within {step_timeout:g} s"
                raise RunFailed(f"step {k} (t = {T.seconds(stamp):.6f} s): the controller {setup.scheme} {how}; "
                                f"its log {log_path}:\n{_tail(log_path)}")
            got.append((stamp, *answer))
        return got
    finally:
        if proc is not None:
            code, how = stop_node(proc)
            if code not in (0, None) and sys.exc_info()[0] is None:
                raise RunFailed(f"the controller {setup.scheme} exited with {code} ({how}); its log {log_path}")
        if player is not None:
            player.close()
        claim.release()


# --- the comparison ------------------------------------------------------------------------------

def efforts(messages: Sequence[tuple[int, bytes]]) -> dict[int, np.ndarray]:
    out: dict[int, np.ndarray] = {}
    for t, data in messages:
        out.setdefault(t, np.array(W.read_joint_state(data)[4], dtype=float))
    return out


def compare(recorded: Sequence[tuple[int, bytes]], replayed: Sequence[tuple[int, bytes]],
            joint_names: Sequence[str]) -> dict[str, Any]:
    """Per joint: the largest and the RMS difference, and the first step where the commands differ (by
    their bits: -0.0 and 0.0 differ, as two NaNs of other payloads would)."""
    rec, new = efforts(recorded), efforts(replayed)
    common = sorted(set(rec) & set(new))
    a = np.array([rec[t] for t in common]).reshape(len(common), -1)
    b = np.array([new[t] for t in common]).reshape(len(common), -1)
    rec_bytes = {t: d for t, d in recorded}
    joints = []
    for j in range(b.shape[1]):
        differs = a[:, j].view(np.int64) != b[:, j].view(np.int64) if a.shape == b.shape else np.ones(len(common), bool)
        d = b[:, j] - a[:, j] if a.shape == b.shape else np.full(len(common), np.nan)
        first = int(np.argmax(differs)) if differs.any() else None
        joints.append({
            "joint": joint_names[j] if j < len(joint_names) else f"joint {j}",
            "identical": not bool(differs.any()),
            "max_abs_difference": float(np.max(np.abs(d))) if len(d) else 0.0,
            "rms_difference": float(np.sqrt(np.mean(d ** 2))) if len(d) else 0.0,
            "first_difference_step": first,
            "first_difference_t": None if first is None else T.seconds(common[first]),
        })
    same_bytes = sum(1 for t, data in replayed if rec_bytes.get(t) == data)
    return {"steps_compared": len(common), "recorded_commands": len(rec), "replayed_commands": len(new),
            "recorded_not_replayed": len(set(rec) - set(new)), "replayed_not_recorded": len(set(new) - set(rec)),
            "identical": bool(common) and all(j["identical"] for j in joints) and len(rec) == len(new) == len(common),
            "messages_byte_identical": same_bytes, "joints": joints}


def comparison_markdown(result: dict[str, Any]) -> str:
    c = result["comparison"]
    lines = [f"# Replay of {result['bag']}", "",
             f"controller {result['scheme']} (robot {result['robot']}), {result['mode']}; parameters from "
             f"{result['source'] or 'the law defaults'}", "",
             f"{c['steps_compared']} steps compared ({c['recorded_commands']} recorded commands, "
             f"{c['replayed_commands']} replayed); {c['messages_byte_identical']} messages byte for byte the same",
             "", "**identical, bit for bit**" if c["identical"] else "**the commands differ**", "",
             "| joint | identical | max abs difference (N·m or N) | RMS difference | first differing step (t) |",
             "|---|---|---|---|---|"]
    for j in c["joints"]:
        first = "-" if j["first_difference_step"] is None else \
            f"{j['first_difference_step']} ({j['first_difference_t']:.6g} s)"
        lines.append(f"| {j['joint']} | {'yes' if j['identical'] else 'no'} | {j['max_abs_difference']:.6g} | "
                     f"{j['rms_difference']:.6g} | {first} |")
    if result.get("held"):
        lines += ["", "inputs held from an earlier stamp: " + ", ".join(f"{t} {n}" for t, n in result["held"].items())]
    if result.get("skipped"):
        lines += ["", f"{result['skipped']} states before the first input of a needed kind were not played"]
    return "\n".join(lines) + "\n"


def comparison_figure(recorded: Sequence[tuple[int, bytes]], replayed: Sequence[tuple[int, bytes]],
                      joint_names: Sequence[str], path: Path, title: str) -> None:
    """Both commands per joint, and their difference (replayed - recorded) below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rec, new = efforts(recorded), efforts(replayed)
    n = len(joint_names)
    fig, axes = plt.subplots(n + 1, 1, figsize=(9, 2.2 * (n + 1)), sharex=True, squeeze=False)
    tr = np.array([T.seconds(t) for t in sorted(rec)])
    tn = np.array([T.seconds(t) for t in sorted(new)])
    ra = np.array([rec[t] for t in sorted(rec)]).reshape(len(rec), -1)
    na = np.array([new[t] for t in sorted(new)]).reshape(len(new), -1)
    common = sorted(set(rec) & set(new))
    tc = np.array([T.seconds(t) for t in common])
    for j, name in enumerate(joint_names):
        ax = axes[j][0]
        if ra.shape[1] > j:
            ax.plot(tr, ra[:, j], label="recorded", lw=2.0, color="tab:blue")
        if na.shape[1] > j:
            ax.plot(tn, na[:, j], label="replayed", lw=1.0, ls="--", color="tab:orange")
        ax.set_ylabel(f"τ {name}")
        ax.legend(loc="upper right", fontsize=8)
        if ra.shape[1] > j and na.shape[1] > j and common:
            axes[n][0].plot(tc, [new[t][j] - rec[t][j] for t in common], label=name)
    axes[n][0].set_ylabel("replayed − recorded")
    axes[n][0].legend(loc="upper right", fontsize=8)
    axes[n][0].set_xlabel("sim time t (s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=140)
    plt.close(fig)


# --- the run -------------------------------------------------------------------------------------

def write_bag(path: Path, rec: Recording, steps: Steps, commands: Sequence[tuple[int, bytes, bytes]]) -> None:
    """The replay's own bag: every step's inputs as played, then its new command and controller state."""
    if path.exists():
        shutil.rmtree(path)
    by_stamp = {t: (c, s) for t, c, s in commands}
    with BagWriter(path) as bag:
        for topic, _data in steps.inputs[0]:
            bag.add_topic(topic, T.TOPICS[topic].type, T.offered_qos_yaml(T.DATA_QOS))
        for topic in (T.EFFORT_COMMAND, T.CONTROLLER_STATE):
            bag.add_topic(topic, T.TOPICS[topic].type, T.offered_qos_yaml(T.DATA_QOS))
        for t, row in zip(steps.stamps, steps.inputs, strict=True):
            items = list(row)
            if t in by_stamp:
                items += [(T.EFFORT_COMMAND, by_stamp[t][0]), (T.CONTROLLER_STATE, by_stamp[t][1])]
            bag.write_step(t, items)


def replay(bag: str | Path, out: str | Path, *, scheme: str | None = None, overrides: Mapping[str, Any] | None = None,
           in_process: bool = False, figure: bool = True, quiet: bool = True) -> dict[str, Any]:
    """Replay a bag to a controller (see the module doc); returns what comparison.json holds."""
    bag, out = Path(bag), Path(out)
    topics = [T.JOINT_STATES, *NEED_TOPICS.values(), T.EFFORT_COMMAND]
    rec = read_recording(bag, topics)
    setup = controller_setup(rec, scheme, overrides or {})
    who = f"the controller {setup.scheme}"
    require_topics(rec, setup.input_topics(), who)
    require_topics(rec, [T.EFFORT_COMMAND], "the comparison")
    steps = build_steps(rec, setup.input_topics())
    check_joints(rec, setup)
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    if in_process:
        commands = replay_in_process(setup, steps)
    else:
        commands = replay_on_graph(setup, steps, out)
    wall = time.monotonic() - started
    write_bag(out / "bag", rec, steps, commands)
    names = load_robot(setup.robot).joint_names
    recorded = rec.messages[T.EFFORT_COMMAND]
    replayed = [(t, c) for t, c, _s in commands]
    result = {"bag": str(bag), "scheme": setup.scheme, "robot": setup.robot, "params": setup.params,
              "changes": [list(c) for c in setup.changes], "source": setup.source,
              "mode": "in-process" if in_process else "graph", "steps": len(steps.stamps), "wall_time": wall,
              "held": steps.held, "skipped": steps.skipped, "comparison": compare(recorded, replayed, names)}
    (out / "comparison.json").write_text(json.dumps(result, indent=2, default=_jsonable) + "\n")
    (out / "comparison.md").write_text(comparison_markdown(result))
    if figure:
        comparison_figure(recorded, replayed, names, out / "comparison.png",
                          f"{setup.scheme}: recorded /effort_command and the replay ({result['mode']})")
    return result


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return str(x)


def _main(argv: Sequence[str] | None) -> int:
    p = parser(PROG, __doc__.split("\n\n")[0].strip() + "\n\n" + __doc__.split("\n\n", 2)[2].strip(), EPILOG)
    p.add_argument("bag", help="a rosbag2 MCAP bag directory (or its .mcap file)")
    p.add_argument("--scheme", help="the controller to replay to (default: the recorded one; one of "
                   f"{', '.join(known_schemes())})")
    p.add_argument("-p", dest="params", action="append", default=[], metavar="KEY:=VALUE",
                   help="a controller parameter (a gain of the law, or robot), as ros2's -p: the value is YAML "
                   "(-p KP:=200.0, -p 'KP:=[200.0, 100.0, 100.0]'); repeat for several")
    p.add_argument("--in-process", action="store_true", help="run the law alone, without middleware")
    p.add_argument("--out", required=True, help="the folder for bag/, comparison.json, comparison.md, comparison.png")
    p.add_argument("--no-figure", action="store_true", help="skip comparison.png")
    args = p.parse_args(argv)
    result = replay(args.bag, args.out, scheme=args.scheme, overrides=parse_overrides(args.params),
                    in_process=args.in_process, figure=not args.no_figure)
    c = result["comparison"]
    print(f"{PROG}: {result['scheme']} ({result['mode']}): {c['steps_compared']} steps, "
          + ("the commands are identical, bit for bit" if c["identical"] else "the commands differ"))
    for j in c["joints"]:
        first = "" if j["first_difference_step"] is None else \
            f", first at step {j['first_difference_step']} (t = {j['first_difference_t']:.6g} s)"
        print(f"  {j['joint']}: max |diff| {j['max_abs_difference']:.3g}, RMS {j['rms_difference']:.3g}{first}")
    print(f"{PROG}: {Path(args.out) / 'comparison.md'}")
    return 0


def main(argv: Sequence[str] | None = None) -> None:
    sys.exit(run_cli(PROG, _main, argv))


if __name__ == "__main__":
    main()


__all__ = ["ControllerSetup", "Recording", "Steps", "build_steps", "compare", "controller_command",
           "controller_setup", "main", "read_recording", "replay", "replay_in_process", "replay_on_graph"]
