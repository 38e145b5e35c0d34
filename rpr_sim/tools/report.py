"""rpr-report: figures and metrics from a bag, the way the report draws them.

    rpr-report runs/demo/bag [--out runs/demo] [--scenario demo]     (or the run's folder, runs/demo)

Writes figures/*.png (reference, actual and error per joint or axis; forces with their convention on
the axis label; efforts; the controller's state), metrics.json and summary.md, and lists the run's
parameter changes (from /parameter_events: node, parameter, old -> new value, time) in all three: its
output, summary.md and metrics.json's ``parameter_changes``.
"""

from __future__ import annotations

import json
import os
import pickle
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from rpr_interfaces import topics as T
from rpr_sim.tools.cli import EXIT_OK, parser, run_cli
from rpr_sim.tools.experiments.metrics import settling_time


@dataclass
class Series:
    t: np.ndarray  # s
    values: np.ndarray  # (N, d)
    labels: list[str] = field(default_factory=list)


@dataclass
class RunData:
    """The topics of one bag as arrays on a common time base (the plant's steps)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    effort: np.ndarray
    joint_names: list[str]
    ee: np.ndarray | None = None
    joint_ref: np.ndarray | None = None  # (N, n) q_d
    joint_ref_vel: np.ndarray | None = None
    cart_ref: np.ndarray | None = None  # (N, 3) x_d
    force_ref: np.ndarray | None = None  # (N, 3) f_d (h_e convention)
    ee_wrench: np.ndarray | None = None  # (N, 6) h_e (end effector on environment)
    contact_wrench: np.ndarray | None = None  # (N, 6) environment on end effector
    command: np.ndarray | None = None  # (N, n) /effort_command
    controller: Series | None = None
    counts: dict[str, int] = field(default_factory=dict)
    parameter_events: list[tuple[int, Any]] = field(default_factory=list)  # (log time ns, ParameterEvent)
    started_with: dict[str, dict[str, Any]] = field(default_factory=dict)  # node -> its params file's values


def _stamps(arr: dict[str, Any], key: str = "header.stamp") -> np.ndarray:
    return np.asarray(arr[key], dtype=np.int64)


def _align(t_ns: np.ndarray, stamps: np.ndarray, values: np.ndarray) -> np.ndarray:
    """values re-indexed onto t_ns by stamp (NaN where a step has no message)."""
    out = np.full((t_ns.size, values.shape[1]), np.nan)
    index = {int(s): i for i, s in enumerate(stamps)}
    for j, s in enumerate(t_ns):
        i = index.get(int(s))
        if i is not None:
            out[j] = values[i]
    return out


def _xyz(arr: dict[str, Any], prefix: str) -> np.ndarray:
    return np.column_stack([np.asarray(arr[f"{prefix}.{a}"], dtype=float) for a in "xyz"])


def load_run(bag_dir: str | Path) -> RunData:
    """Read a bag written by the recorder or core_loop."""
    from rpr_interfaces.bag import message_counts, read_bag
    from rpr_interfaces.columns import read_columns

    bag_dir = Path(bag_dir)
    counts = message_counts(bag_dir)
    wanted = [T.JOINT_STATES, T.EE_POSE, T.JOINT_REFERENCE, T.CARTESIAN_REFERENCE, T.FORCE_REFERENCE, T.EE_WRENCH,
              T.CONTACT_WRENCH, T.EFFORT_COMMAND, T.CONTROLLER_STATE]
    read = [t for t in wanted if counts.get(t)]
    arrays = read_columns(bag_dir, read)  # one pass, fixed layouts cut by numpy (rpr_interfaces.columns)
    messages = read_bag(bag_dir, [T.PARAMETER_EVENTS]) if counts.get(T.PARAMETER_EVENTS) else {}

    def read_arrays(_bag, topic):
        return arrays[topic]

    js = read_arrays(bag_dir, T.JOINT_STATES)
    t_ns = _stamps(js)
    order = np.argsort(t_ns, kind="stable")
    t_ns = t_ns[order]
    names = [str(x) for x in js["name"][0]]
    data = RunData(t=t_ns / 1e9, q=js["position"][order], qd=js["velocity"][order], effort=js["effort"][order],
                   joint_names=names, counts=counts)
    if counts.get(T.EE_POSE):
        a = read_arrays(bag_dir, T.EE_POSE)
        data.ee = _align(t_ns, _stamps(a), _xyz(a, "pose.position"))
    if counts.get(T.JOINT_REFERENCE):
        a = read_arrays(bag_dir, T.JOINT_REFERENCE)
        data.joint_ref = _align(t_ns, _stamps(a), a["points[0].positions"])
        data.joint_ref_vel = _align(t_ns, _stamps(a), a["points[0].velocities"])
    if counts.get(T.CARTESIAN_REFERENCE):
        a = read_arrays(bag_dir, T.CARTESIAN_REFERENCE)
        data.cart_ref = _align(t_ns, _stamps(a), _xyz(a, "points[0].transforms[0].translation"))
    for topic, attr in ((T.FORCE_REFERENCE, "force_ref"), (T.EE_WRENCH, "ee_wrench"),
                        (T.CONTACT_WRENCH, "contact_wrench")):
        if counts.get(topic):
            a = read_arrays(bag_dir, topic)
            w = np.column_stack([_xyz(a, "wrench.force"), _xyz(a, "wrench.torque")])
            aligned = _align(t_ns, _stamps(a), w)
            setattr(data, attr, aligned[:, :3] if attr == "force_ref" else aligned)
    if counts.get(T.EFFORT_COMMAND):
        a = read_arrays(bag_dir, T.EFFORT_COMMAND)
        data.command = _align(t_ns, _stamps(a), a["effort"])
    if counts.get(T.CONTROLLER_STATE):
        a = read_arrays(bag_dir, T.CONTROLLER_STATE)
        if "position" in a and a["position"].size:
            labels = [str(x) for x in a["name"][0]]
            data.controller = Series(t=t_ns / 1e9, values=_align(t_ns, _stamps(a), a["position"]), labels=labels)
    data.parameter_events = messages.get(T.PARAMETER_EVENTS, [])
    if data.parameter_events:  # the values before a change whose node declared it before the recorder ran
        data.started_with = params_files(bag_dir.parent / "params")
    return data


# --- parameter changes ---------------------------------------------------------------------------

#: rcl_interfaces/msg/ParameterType -> the ParameterValue field that holds the value
PARAMETER_FIELDS = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
                    5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value",
                    8: "double_array_value", 9: "string_array_value"}


def _field(obj: Any, name: str, default: Any = None) -> Any:
    return obj.get(name, default) if isinstance(obj, Mapping) else getattr(obj, name, default)


def parameter_value(value: Any) -> Any:
    """An rcl_interfaces/ParameterValue (a decoded message or a dict) as plain data; None: not set."""
    name = PARAMETER_FIELDS.get(int(_field(value, "type", 0)))
    if name is None:
        return None
    v = _field(value, name)
    if isinstance(v, bytes | bytearray):
        return list(v)
    if hasattr(v, "tolist"):
        return v.tolist()
    return list(v) if isinstance(v, list | tuple) else v


def params_files(directory: Path) -> dict[str, dict[str, Any]]:
    """node -> the parameters of its params file (``<node>.yaml``: {node: {ros__parameters: ...}}), as
    rpr-run, ``--emit`` and the node tests write them next to the bag; {} when there are none."""
    import yaml

    out: dict[str, dict[str, Any]] = {}
    for path in sorted(Path(directory).glob("*.yaml")) if Path(directory).is_dir() else ():
        try:
            data = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError):
            continue
        for node, body in (data or {}).items() if isinstance(data, dict) else ():
            params = body.get("ros__parameters") if isinstance(body, dict) else None
            if isinstance(params, dict):
                out[str(node).lstrip("/")] = params
    return out


def parameter_changes(events: Sequence[tuple[int, Any]], started_with: Mapping[str, Mapping[str, Any]] | None = None,
                      end_ns: int | None = None) -> list[dict[str, Any]]:
    """The changes of a run from its /parameter_events, in log-time order: one entry per changed or
    deleted parameter, {node, parameter, old, new, old_from, stamp_s, clock, logged_at_s}.

    ``events``: (log time ns, rcl_interfaces/ParameterEvent) pairs, decoded messages or dicts. The old
    value is the one the node last declared or set in ``events`` (``old_from`` "declared" or "changed"),
    else its value in ``started_with`` (node -> the params file it was started with: "params file"),
    else unknown (None). ``stamp_s`` is the event's stamp, the changing node's clock: sim time
    (``clock`` "sim") when it is at most 1 s past ``end_ns`` (default: the last event's log time), the
    wall clock otherwise (a node without use_sim_time, such as the plant). ``logged_at_s`` is the
    recorder's sim time when the event arrived."""
    started_with = {k.lstrip("/"): v for k, v in (started_with or {}).items()}
    events = sorted(events, key=lambda e: e[0])
    if end_ns is None:
        end_ns = max((t for t, _ in events), default=0)
    known: dict[tuple[str, str], tuple[Any, str]] = {}
    out: list[dict[str, Any]] = []
    for logged, event in events:
        node = str(_field(event, "node", ""))
        stamp = _field(event, "stamp", 0)
        stamp_ns = stamp if isinstance(stamp, int) else int(_field(stamp, "sec", 0)) * T.NS_PER_S + int(
            _field(stamp, "nanosec", 0))
        for p in _field(event, "new_parameters", ()) or ():
            known[(node, str(_field(p, "name")))] = (parameter_value(_field(p, "value")), "declared")
        for kind in ("changed_parameters", "deleted_parameters"):
            for p in _field(event, kind, ()) or ():
                name = str(_field(p, "name"))
                new = parameter_value(_field(p, "value")) if kind == "changed_parameters" else None
                old, old_from = known.get((node, name), (None, None))
                if old_from is None and name in started_with.get(node.lstrip("/"), {}):
                    old, old_from = started_with[node.lstrip("/")][name], "params file"
                out.append({"node": node, "parameter": name, "old": old, "new": new, "old_from": old_from,
                            "deleted": kind == "deleted_parameters", "stamp_s": stamp_ns / 1e9,
                            "clock": "sim" if stamp_ns <= end_ns + T.NS_PER_S else "wall",
                            "logged_at_s": logged / 1e9})
                known[(node, name)] = (new, "changed")
    return out


def _value_text(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value_text(x) for x in v) + "]"
    return str(v)


def format_parameter_changes(changes: Sequence[Mapping[str, Any]], markdown: bool = False) -> list[str]:
    """The changes as a table (node, parameter, old -> new, time and its clock); one line when none."""
    if not changes:
        return ["no parameter changes"]
    head = ("node", "parameter", "old -> new", "t [s]", "clock")
    rows = [(c["node"], c["parameter"],
             f"{'?' if c['old_from'] is None else _value_text(c['old'])} -> "
             f"{'(deleted)' if c['deleted'] else _value_text(c['new'])}",
             f"{c['stamp_s']:.6g}", c["clock"] if c["clock"] == "sim" else
             f"wall (recorded at sim time {c['logged_at_s']:.6g} s)") for c in changes]
    if markdown:
        return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head),
                *("| " + " | ".join(r) + " |" for r in rows)]
    widths = [max(len(r[i]) for r in (head, *rows)) for i in range(len(head))]
    return [f"parameter changes ({len(rows)}; t: the changing node's clock, sim time with use_sim_time):",
            *("  " + "  ".join(f"{x:<{w}}" for x, w in zip(r, widths, strict=True)).rstrip()
              for r in (head, *rows))]


# --- metrics ---------------------------------------------------------------------------------------

def overshoot(actual: np.ndarray, start: float, target: float) -> float:
    """Overshoot past a set point, as a fraction of the step (0 when there is no step)."""
    step = target - start
    if abs(step) < 1e-9:
        return 0.0
    beyond = (actual - target) * np.sign(step)
    return float(max(beyond.max(), 0.0) / abs(step))


def axis_metrics(t: np.ndarray, e: np.ndarray, labels: list[str], tol: float, window: float,
                 actual: np.ndarray | None = None, reference: np.ndarray | None = None) -> dict[str, Any]:
    ok = ~np.isnan(e).any(axis=1)
    t, e = t[ok], e[ok]
    tail = t >= t[-1] - window
    out: dict[str, Any] = {}
    for i, name in enumerate(labels):
        m = {"rms": float(np.sqrt(np.mean(e[:, i] ** 2))), "max_abs": float(np.abs(e[:, i]).max()),
             "final": float(e[-1, i]), "steady_state_mean_abs": float(np.abs(e[tail, i]).mean()),
             "settling_time": settling_time(t, e[:, i], tol)}
        if actual is not None and reference is not None:
            a, r = actual[ok][:, i], reference[ok][:, i]
            if np.ptp(r) < 1e-12:  # a set point: overshoot is meaningful
                m["overshoot"] = overshoot(a, float(a[0]), float(r[0]))
        out[name] = m
    return out


def compute_metrics(d: RunData, settle_tolerance: float = 0.02, window: float = 1.0) -> dict[str, Any]:
    m: dict[str, Any] = {"steps": int(d.t.size - 1), "sim_time": float(d.t[-1]),
                         "settle_tolerance": settle_tolerance, "steady_state_window": window,
                         "messages": d.counts}
    end_ns = round(float(d.t[-1]) * 1e9)
    m["parameter_changes"] = parameter_changes(d.parameter_events, d.started_with,
                                               max([end_ns, *(t for t, _ in d.parameter_events)]))
    if d.joint_ref is not None:
        m["joint_error"] = axis_metrics(d.t, d.joint_ref - d.q, d.joint_names, settle_tolerance, window,
                                        d.q, d.joint_ref)
    if d.cart_ref is not None and d.ee is not None:
        m["cartesian_error"] = axis_metrics(d.t, d.cart_ref - d.ee, ["x", "y", "z"], settle_tolerance, window,
                                            d.ee, d.cart_ref)
    if d.force_ref is not None and d.ee_wrench is not None:
        m["force_error"] = axis_metrics(d.t, d.force_ref - d.ee_wrench[:, :3], ["fx", "fy", "fz"],
                                        settle_tolerance * 10, window)
    if d.ee_wrench is not None:
        tail = d.t >= d.t[-1] - window
        m["final_force"] = {"ee_on_environment": np.nanmean(d.ee_wrench[tail, :3], axis=0).tolist()}
    if d.controller is not None and d.controller.labels:
        m["controller_final"] = {k: float(v) for k, v in zip(d.controller.labels, d.controller.values[-1],
                                                             strict=False)}
    if d.command is not None:
        m["max_abs_effort"] = np.nanmax(np.abs(d.command), axis=0).tolist()
    return m


# --- figures ---------------------------------------------------------------------------------------

def _units(names: list[str]) -> list[str]:
    return ["m" if "2" in n else "rad" for n in names]


def _label_group(label: str, suffixes: set[str]) -> str:
    """'error_rate_joint1' -> 'error_rate', 'theta_m_1' -> 'theta', 'x_t_x' -> 'x_t'."""
    if label.startswith("theta_") and label != "theta_error_norm":
        return "theta"
    head, _, tail = label.rpartition("_")
    return head if head and tail in suffixes else label


def _min_span(ax, values: np.ndarray, span: float) -> None:
    """Keep an axis with (numerically) nothing on it from zooming into 1e-16 noise."""
    v = values[np.isfinite(values)]
    if v.size and np.ptp(v) < span:
        mid = float(v.mean())
        ax.set_ylim(mid - span, mid + span)


def preload_figures() -> None:
    """Import what the figures need (matplotlib, about half a second): each FigurePool worker does it
    as it starts, while the caller is still stepping or reading the bag."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot


def _save(fig, out: Path, name: str) -> Path:
    import matplotlib.pyplot as plt

    p = out / name
    fig.savefig(p, dpi=150)
    plt.close(fig)
    return p


def _tracking(d: RunData, out: Path, title: str, note: str, actual, ref, labels, units, name, what,
              extra=None) -> Path:
    import matplotlib.pyplot as plt

    n = len(labels)
    fig, axes = plt.subplots(n, 2, figsize=(11, 2.4 * n + 0.6), sharex=True, squeeze=False)
    for i in range(n):
        ax = axes[i, 0]
        if ref is not None:
            ax.plot(d.t, ref[:, i], "--", color="C1", label="reference")
        if extra is not None:
            ax.plot(d.t, extra[1][:, i], ":", color="C2", label=extra[0])
        ax.plot(d.t, actual[:, i], color="C0", label="actual")
        ax.set_ylabel(f"{labels[i]} [{units[i]}]")
        ax.grid(alpha=0.3)
        _min_span(ax, actual[:, i], 1e-3)
        ax2 = axes[i, 1]
        if ref is not None:
            ax2.plot(d.t, ref[:, i] - actual[:, i], color="C3")
            _min_span(ax2, ref[:, i] - actual[:, i], 1e-6)
        ax2.set_ylabel(f"error {labels[i]} [{units[i]}]")
        ax2.grid(alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[0, 0].set_title(f"{what}: reference and actual")
    axes[0, 1].set_title(f"{what}: error = reference - actual")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title)
    note_lines = 0
    if note:
        import textwrap

        note = textwrap.fill(note, 170)
        note_lines = note.count("\n") + 1
        fig.text(0.01, 0.01, note, fontsize=7.5, va="bottom")
    _grid_layout(fig, n, 2, bottom_in=0.55 + 0.14 * note_lines)
    return _save(fig, out, name)


def _grid_layout(fig, rows: int, cols: int, bottom_in: float) -> None:
    """A rows x cols grid of axes placed by margins in inches: room for the suptitle and the titles
    above, tick labels up to eight characters and the axis label at the left of each column, the x tick
    labels and label below. tight_layout measures every tick label to place them and drew them once
    more: 0.2-0.3 s of the joint tracking figure, rpr-report's longest (docs/benchmarks.md)."""
    w, h = fig.get_size_inches()
    left, right, top, gap_x, gap_y = 0.9, 0.15, 0.75, 1.0, 0.25
    axes_w = (w - left - right - gap_x * (cols - 1)) / cols
    axes_h = (h - top - bottom_in - gap_y * (rows - 1)) / rows
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom_in / h, top=1 - top / h,
                        wspace=gap_x / axes_w, hspace=gap_y / axes_h)


def _controller_groups(d: RunData) -> list[tuple[str, list[int]]]:
    """The /controller/state figure's panels: labels grouped by what they are, the estimates left out."""
    suffixes = {*d.joint_names, "x", "y", "z", "fx", "fy", "fz"}
    groups: dict[str, list[int]] = {}
    for i, lab in enumerate(d.controller.labels):
        groups.setdefault(_label_group(lab, suffixes), []).append(i)
    groups.pop("theta", None)  # the estimates get their own figure
    return list(groups.items())[:10]


def _theta_indices(d: RunData) -> list[int]:
    return [i for i, lab in enumerate(d.controller.labels) if lab.startswith("theta_") and lab != "theta_error_norm"]


def figure_names(d: RunData) -> list[str]:
    """The figures a run's data makes, in the order draw_figures returns them."""
    names = []
    if d.joint_ref is not None:
        names.append("joint_tracking.png")
    if d.ee is not None and (d.cart_ref is not None or d.force_ref is not None):
        names.append("cartesian_tracking.png")
    if d.ee_wrench is not None and (np.nanmax(np.abs(d.ee_wrench)) > 0 or d.force_ref is not None):
        names.append("forces.png")
    if d.command is not None:
        names.append("efforts.png")
    if d.controller is not None and d.controller.labels:
        if _controller_groups(d):
            names.append("controller_state.png")
        if _theta_indices(d):
            names.append("parameters.png")
    return names


def draw_figure(name: str, d: RunData, out: Path, title: str, true_parameters: dict[str, float] | None = None,
                note: str = "") -> Path:
    """One of figure_names(d), written to out/name."""
    preload_figures()
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    if name == "joint_tracking.png":
        return _tracking(d, out, title, note, d.q, d.joint_ref, d.joint_names, _units(d.joint_names), name,
                         "joint space")
    if name == "cartesian_tracking.png":
        x_t = None
        if d.controller is not None and all(f"x_t_{a}" in d.controller.labels for a in "xyz"):
            idx = [d.controller.labels.index(f"x_t_{a}") for a in "xyz"]
            x_t = ("compliant frame x_t", d.controller.values[:, idx])
        return _tracking(d, out, title, note, d.ee, d.cart_ref, ["x", "y", "z"], ["m"] * 3, name,
                         "operational space", x_t)
    if name == "forces.png":
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for i, a in enumerate("xyz"):
            ax = axes[i]
            ax.plot(d.t, d.ee_wrench[:, i], label="h_e: end effector on environment (/ee_wrench)")
            if d.contact_wrench is not None:
                ax.plot(d.t, d.contact_wrench[:, i], ":", label="environment on end effector (/contact_wrench)")
            if d.force_ref is not None:
                ax.plot(d.t, d.force_ref[:, i], "--", label="f_d (h_e convention)")
            ax.set_ylabel(f"f{a} [N]")
            ax.grid(alpha=0.3)
            _min_span(ax, d.ee_wrench[:, i], 1e-2)
        axes[0].legend(fontsize=7, loc="best")
        axes[-1].set_xlabel("t [s]")
        fig.suptitle(f"{title}: forces")
        fig.tight_layout()
        return _save(fig, out, name)
    if name == "efforts.png":
        fig, ax = plt.subplots(figsize=(9, 3.2))
        for i, n in enumerate(d.joint_names):
            ax.plot(d.t, d.command[:, i], label=f"{n} [{'N' if '2' in n else 'N m'}]")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("commanded effort")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"{title}: /effort_command")
        fig.tight_layout()
        return _save(fig, out, name)
    if name == "controller_state.png":
        labels, g = d.controller.labels, _controller_groups(d)
        fig, axes = plt.subplots(len(g), 1, figsize=(9, 1.9 * len(g) + 0.6), sharex=True, squeeze=False)
        for ax, (key, idx) in zip(axes[:, 0], g, strict=False):
            for i in idx:
                ax.plot(d.controller.t, d.controller.values[:, i], label=labels[i])
            ax.set_ylabel(key, fontsize=8)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6, ncol=3, loc="best")
        axes[-1, 0].set_xlabel("t [s]")
        fig.suptitle(f"{title}: /controller/state")
        fig.tight_layout()
        return _save(fig, out, name)
    if name == "parameters.png":
        labels, theta = d.controller.labels, _theta_indices(d)
        norm = labels.index("theta_error_norm") if "theta_error_norm" in labels else None
        fig, axes = plt.subplots(2 if norm is not None else 1, 1, figsize=(9, 6), sharex=True, squeeze=False)
        ax = axes[0, 0]
        true = true_parameters or {}
        if len(theta) <= 6:
            shown = theta
        else:  # the arm's 33: the ones whose true value is not zero, largest first, at most 8
            shown = sorted((i for i in theta if abs(true.get(labels[i][6:], 0.0)) > 1e-9),
                           key=lambda i: -abs(true.get(labels[i][6:], 0.0)))[:8]
        for c, i in enumerate(shown):
            key = labels[i][6:]
            ax.plot(d.controller.t, d.controller.values[:, i], color=f"C{c}", label=f"θ̂ {key}")
            if key in true:
                ax.axhline(true[key], color=f"C{c}", ls="--", lw=1, label=f"true {key} = {true[key]:.4g}")
        ax.set_ylabel("parameter estimates θ̂")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=2, loc="best")
        if norm is not None:
            axes[1, 0].plot(d.controller.t, d.controller.values[:, norm], color="k")
            axes[1, 0].set_ylabel("‖θ̂ − θ‖")
            axes[1, 0].grid(alpha=0.3)
        axes[-1, 0].set_xlabel("t [s]")
        fig.suptitle(f"{title}: parameter estimates (dashed: the plant's true values)")
        fig.tight_layout()
        return _save(fig, out, name)
    raise ValueError(f"unknown figure {name!r} (known: {', '.join(figure_names(d))})")


def _draw_pickled(name: str, task: bytes) -> Path:
    """draw_figure(name, *pickle.loads(task)), in a FigurePool worker."""
    return draw_figure(name, *pickle.loads(task))


def _figure_worker(parent_pid: int) -> None:
    """A FigurePool worker's start: it dies with the process that made it, even a SIGKILLed one (no worker
    is ever left behind), leaves Ctrl-C to that process (which stops the pool), and imports matplotlib."""
    import signal

    from rpr_interfaces.process import die_with

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if die_with(parent_pid) is False:  # that process is already gone
        os._exit(0)
    preload_figures()


#: processes a FigurePool draws in: the figures are independent, and the machines this runs on have 2 cores
FIGURE_WORKERS = 2


class FigurePool:
    """Worker processes that draw a run's figures in parallel, one figure a task.

    Made early (rpr-report: before it reads the bag; rpr-run: once the run steps), each worker imports
    matplotlib while the caller does other work, so that neither the import nor the drawing is on the
    critical path alone. Spawned, not forked: a fork of a process that has used rclpy can deadlock. A
    figure that fails raises here, as it would drawn in-process. Make it from the main thread: a worker
    dies with the thread that started it (``die_with``)."""

    def __init__(self, workers: int = FIGURE_WORKERS):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.workers = max(1, workers)
        self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_figure_worker, initargs=(os.getpid(),))
        # each submit while none is idle starts one more worker
        self._submitted = [self._pool.submit(int) for _ in range(self.workers)]

    def draw(self, d: RunData, out: Path, title: str, true_parameters: dict[str, float] | None = None,
             note: str = "") -> list[Path]:
        # pickled here, once: an argument that does not pickle raises in this thread. Pickled by the
        # executor's feeder thread, it left the pool waiting at shutdown for ever (CPython 3.11). The
        # parameter events are mcap_ros2's dynamic classes, which do not pickle, and no figure draws them.
        task = pickle.dumps((replace(d, parameter_events=[], started_with={}), out, title, true_parameters, note))
        futures = [self._pool.submit(_draw_pickled, n, task) for n in figure_names(d)]
        self._submitted += futures
        return [f.result() for f in futures]

    def close(self) -> None:
        """Stop the workers. Once every task is done they are idle and terminated (SIGTERM): a worker
        that exits by itself takes 0.25 s, its interpreter's teardown with matplotlib loaded, and
        rpr-report waited for it. Otherwise (an error, Ctrl-C) each finishes the figure it draws."""
        if all(f.done() for f in self._submitted):
            for worker in list((getattr(self._pool, "_processes", None) or {}).values()):  # pid -> Process
                worker.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def figure_workers() -> int:
    """How many FigurePool workers pay off here: FIGURE_WORKERS when the machine has a core to spare (at
    least 2 CPUs, and fewer than CPUs - 0.5 threads runnable elsewhere, runnable_elsewhere()), else 0
    (draw in-process). On a busy machine the workers' own start (each imports matplotlib) costs more than
    drawing in parallel saves. Ask before the run starts its own processes (rpr-run does)."""
    cpus = os.cpu_count() or 1
    return FIGURE_WORKERS if cpus >= 2 and runnable_elsewhere() < cpus - 0.5 else 0


def runnable_elsewhere(samples: int = 5, interval: float = 0.002) -> float:
    """Threads runnable on the machine now besides this one: the mean of ``samples`` reads of
    /proc/stat's procs_running, less 1. Not the load average, which lags by a minute: after a run
    that kept both CPUs busy (a bench's previous run, the user's last command) it still reads about
    1.5 though the CPUs are idle. Where /proc/stat has no procs_running, the 1-minute load average."""
    counts = []
    for i in range(samples):
        try:
            with open("/proc/stat", "rb") as f:
                line = next((x for x in f if x.startswith(b"procs_running ")), None)
        except OSError:
            line = None
        if line is None:
            try:
                return os.getloadavg()[0]
            except OSError:
                return float(os.cpu_count() or 1)
        counts.append(int(line.split()[1]) - 1)
        if i + 1 < samples:
            time.sleep(interval)
    return sum(counts) / len(counts)


def figure_pool(workers: int | None = None) -> FigurePool | None:
    """A FigurePool of ``workers`` (None: figure_workers()), or None for none."""
    n = figure_workers() if workers is None else workers
    return FigurePool(n) if n > 0 else None


def draw_figures(d: RunData, out: Path, title: str, true_parameters: dict[str, float] | None = None,
                 note: str = "", pool: FigurePool | None = None) -> list[Path]:
    """Every figure of figure_names(d): in ``pool``'s workers when one is given, else here, one by one."""
    if pool is not None:
        return pool.draw(d, out, title, true_parameters, note)
    return [draw_figure(n, d, out, title, true_parameters, note) for n in figure_names(d)]


def write_report(bag_dir: Path, out: Path, sc=None, info: dict[str, Any] | None = None,
                 figures: bool = True, phases=None, pool: FigurePool | None = None) -> dict[str, Any]:
    """metrics.json, the figures and summary.md of a bag. With ``phases`` (rpr_sim.tools.phases.Phases of
    the run), summary.md says where the run's time went, this report included. ``pool``: draw the
    figures in its workers."""
    t0 = time.monotonic()
    d = load_run(bag_dir)
    t_read = time.monotonic()
    tol = sc.metrics["settle_tolerance"] if sc is not None else 0.02
    window = sc.metrics["steady_state_window"] if sc is not None else 1.0
    metrics = compute_metrics(d, tol, window)
    if info:
        metrics.update({k: info[k] for k in ("wall_time", "real_time_factor", "mode") if k in info})
        if info.get("counters"):
            metrics["plant_counters"] = info["counters"]
    name = sc.name if sc is not None else Path(bag_dir).parent.name
    metrics["scenario"] = name
    if sc is not None and sc.metrics.get("experiment"):
        from rpr_sim.tools.experiments import compute

        metrics["experiment"] = compute(sc.metrics["experiment"], d, sc, sc.metrics.get("options", {}))
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=float) + "\n")
    true = None
    if sc is not None and sc.scheme == "adaptive":
        from rpr_sim.model import load_robot

        robot = load_robot(sc.robot)
        true = dict(zip(robot.parameter_names(), robot.parameters().tolist(), strict=True))
    title = name + (f" (report figure {sc.figure})" if sc and sc.figure else "")
    t_metrics = time.monotonic()
    paths = draw_figures(d, out / "figures", title, true, sc.figure_note if sc else "", pool) if figures else []
    lines = [f"# {name}", ""]
    if sc is not None:
        lines += [sc.description, "", f"- scheme: `{sc.scheme}`, robot: `{sc.robot}`, duration {sc.duration:g} s, "
                  f"period {sc.period * 1e3:g} ms"]
    lines += [f"- steps: {metrics['steps']}, mode: {metrics.get('mode', '?')}, wall time: "
              f"{metrics.get('wall_time', float('nan')):.2f} s, real-time factor: "
              f"{metrics.get('real_time_factor', float('nan')):.2f}", ""]
    for key in ("joint_error", "cartesian_error", "force_error"):
        if key in metrics:
            lines += [f"## {key.replace('_', ' ')}", "", "| axis | rms | max | final | settling time [s] |",
                      "|---|---|---|---|---|"]
            for axis, v in metrics[key].items():
                lines.append(f"| {axis} | {v['rms']:.3g} | {v['max_abs']:.3g} | {v['final']:.3g} | "
                             f"{v['settling_time']:.3g} |")
            lines.append("")
    counters = metrics.get("plant_counters") or {}
    if counters:
        lines += ["## plant", "", "| counter | value |", "|---|---|"]
        lines += [f"| {k} | {v:.4g} |" if isinstance(v, float) else f"| {k} | {v} |" for k, v in counters.items()]
        lines.append("")
    lines += ["## parameter changes", "", *format_parameter_changes(metrics["parameter_changes"], markdown=True), ""]
    if phases is not None:
        from rpr_sim.tools.phases import markdown_table

        now = time.monotonic()
        phases.detail("report.read", t_read - t0)
        phases.detail("report.metrics", t_metrics - t_read)
        phases.detail("report.figures", now - t_metrics)
        phases.mark("reported", now)  # summary.md's own writing is the rest
        lines += ["## where the time went", "", *markdown_table(phases.as_dict()), ""]
    if paths:
        lines += [f"{len(paths)} figures, drawn " + (f"by {pool.workers} worker processes (FigurePool)" if pool
                                                    else "in this process") + ":", ""]
    lines += [f"![{p.stem}](figures/{p.name})" for p in paths]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    return metrics


#: per scenario: (what the scenario test asserts, the metrics.json path of the measured value, format)
HEADLINES: dict[str, tuple[str, str, str]] = {
    "joint_pd_gravity": ("settles (2% band), no steady-state error", "experiment.settling_time_max", "{:.2f} s"),
    "joint_pd_integral": ("settles slower, more overshoot", "experiment.overshoot_max", "overshoot {:.0%}"),
    "joint_inverse_dynamics": ("error = eq 3.3 closed form", "experiment.max_deviation", "max dev {}"),
    "joint_inverse_dynamics_mismatch": ("persistent, bounded error", "experiment.late_rms", "late RMS {}"),
    "adaptive_pendulum_sine": ("error → 0, θ̂ settles off θ", "experiment.theta_error_end", "‖θ̂−θ‖ = {:.2f}"),
    "adaptive_pendulum_square": ("persistent excitation: θ̂ → θ", "experiment.theta_error_end", "‖θ̂−θ‖ = {:.2f}"),
    "op_pd_gravity": ("zero steady-state error", "experiment.final_error_norm", "|x̃| = {:.1e} m"),
    "op_inverse_dynamics": ("error = double integrator", "experiment.ode_max_deviation", "max dev {:.1e} m"),
    "compliance": ("h_e = K_P x̃ = k δ; ratio", "experiment.force_ratio", "ratio {:.3f}"),
    "force_pi": ("zero force error (PI)", "experiment.final_force.x", "f_x = {:.4f} N"),
    "force_p": ("steady force error (P)", "experiment.final_force.x", "f_x = {:.4f} N"),
    "force_md": ("slower x rise than M_d = I", "experiment.rise_time_position", "rise {:.3f} s"),
    "parallel_force_position": ("x: f_d, not x_d", "experiment.final_force.x", "f_x = {:.4f} N"),
    "admittance": ("x_t follows its ODE; tracks x_t", "experiment.tracking_max_abs_x_minus_x_t",
                   "|x − x_t| ≤ {:.1e} m"),
}


def headline(name: str, metrics: dict[str, Any]) -> tuple[str, str]:
    """(what is asserted, the measured value) for the reproduction table."""
    if name not in HEADLINES:
        return "", ""
    what, path, fmt = HEADLINES[name]
    value: Any = metrics
    for part in path.split("."):
        value = value.get(part) if isinstance(value, dict) else None
    if value is None:
        return what, "(missing)"
    if isinstance(value, list):
        return what, fmt.format("[" + ", ".join(f"{v:.2g}" for v in value) + "]")
    return what, fmt.format(value)


def _main(argv: Sequence[str] | None) -> int:
    p = parser("rpr-report", "Redraw figures and metrics from a bag.")
    p.add_argument("bag", type=Path, help="a bag directory (with metadata.yaml), or a run's folder (with bag/)")
    p.add_argument("--out", type=Path, help="output directory (default: the bag's parent)")
    p.add_argument("--scenario", help="the scenario it came from (for tolerances and titles)")
    a = p.parse_args(argv)
    if not (a.bag / "metadata.yaml").exists() and (a.bag / "bag" / "metadata.yaml").exists():
        a.bag = a.bag / "bag"  # a run's folder
    if not (a.bag / "metadata.yaml").exists():
        raise ValueError(f"{a.bag} is not a bag directory (no metadata.yaml); for a killed recording run "
                         f"rpr-bag-recover first")
    sc = None
    if a.scenario:
        from rpr_sim.tools.scenario import load_scenario

        sc = load_scenario(a.scenario)
    out = a.out or a.bag.parent
    out.mkdir(parents=True, exist_ok=True)
    pool = figure_pool()  # its workers import matplotlib while this process reads the bag
    try:
        metrics = write_report(a.bag, out, sc, pool=pool)
    finally:
        if pool is not None:
            pool.close()
    print("\n".join(format_parameter_changes(metrics["parameter_changes"])))
    print(f"figures: {out / 'figures'}\nmetrics: {out / 'metrics.json'}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> None:
    sys.exit(run_cli("rpr-report", _main, argv))


if __name__ == "__main__":
    main()
