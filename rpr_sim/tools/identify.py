"""rpr-identify: the arm's dynamics (B, C, g, friction) from a recorded run, as a robot YAML.

    rpr-identify <bag> --robot rpr --out <robot.yaml>     identify; also <robot>.json and <robot>.png
    rpr-identify validate <robot.yaml> <bag>              predict another run's torques, report the error
    rpr-identify design --robot rpr --out <scenario.yaml> an excitation (Fourier series) and its scenario

The method, its filter and its limits: docs/identification.md; the math: rpr_sim.tools.identification.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rpr_sim.model import RobotModel, load_robot
from rpr_sim.model.ident import model_with_parameters, stacked_regressor, standard_parameters
from rpr_sim.tools import identification as ID
from rpr_sim.tools.cli import parser, run_cli

PROG = "rpr-identify"
JOINT_STATES = "/joint_states"
#: the low-pass filter's cutoff when the record is noisy (Hz); well above the excitation's harmonics
DEFAULT_CUTOFF_HZ = 10.0
#: a record is noise-free when an unfiltered fit leaves less than this of each joint's torque RMS
NOISE_FREE_RESIDUAL = 1e-4

EPILOG = """examples:
  rpr-run identification_excitation --in-process --out runs/ident        # record the excitation
  rpr-identify runs/ident/bag --robot rpr --out runs/ident/identified.yaml
  rpr-identify validate runs/ident/identified.yaml runs/other/bag          # torques of another run
  rpr-identify design --robot rpr --out my_excitation.yaml                 # a new excitation scenario

The bag's /joint_states must hold position, velocity and effort (the torque applied over the step
before each state), evenly spaced (a lockstep run). --robot gives the kinematics, the friction model's
smoothing and the prior the consistent parameters are chosen nearest to; its masses and inertias are
not used to estimate anything.

exit codes: 0 ok, 1 failed, 2 bad input (a bag without /joint_states or efforts, too short, a
rank-deficient excitation, bad arguments), 130 interrupted."""


# --- reading a record ---------------------------------------------------------------------------------

def read_joint_states(bag: str | Path) -> dict[str, np.ndarray]:
    """/joint_states of a bag: stamps (ns) and position, velocity, effort (N x n). IdentificationError
    for a path that is no bag, a bag without /joint_states, or states without velocities or efforts."""
    from rpr_interfaces.bag import read_arrays

    try:
        a = read_arrays(bag, JOINT_STATES)
    except (OSError, ValueError) as exc:
        raise ID.IdentificationError(f"cannot read the bag {bag}: {exc}") from None
    if a["log_time_ns"].size == 0:
        raise ID.IdentificationError(f"the bag {bag} has no {JOINT_STATES} messages")
    out = {"t_ns": np.asarray(a["header.stamp"], dtype=np.int64)}
    for key in ("position", "velocity", "effort"):
        x = np.asarray(a[key], dtype=float)
        if x.ndim != 2 or x.shape[1] == 0 or not np.all(np.isfinite(x)):
            raise ID.IdentificationError(f"the bag {bag}: {JOINT_STATES} has no {key} in some or all messages "
                                         f"(identification needs position, velocity and effort)")
        out[key] = x
    return out


def _check_joints(model: RobotModel, rec: dict[str, np.ndarray], bag: str | Path) -> None:
    n = rec["position"].shape[1]
    if n != model.nq or rec["velocity"].shape[1] != n or rec["effort"].shape[1] != n:
        raise ID.IdentificationError(f"the bag {bag}: {JOINT_STATES} has {n} joints, robot '{model.name}' "
                                     f"has {model.nq}")


def make_samples(model: RobotModel, rec: dict[str, np.ndarray], *, cutoff: float | None, skip: float,
                 stride: int) -> ID.Samples:
    """The samples of a record: unfiltered when ``cutoff`` is 0 or the record is noise-free (``None``:
    decided by an unfiltered fit's residual), else through the zero-phase filter at ``cutoff`` Hz."""
    def build(c: float) -> ID.Samples:
        s = ID.samples_from_joint_states(rec["t_ns"], rec["position"], rec["velocity"], rec["effort"],
                                         cutoff_hz=c, skip=skip)
        sel = slice(None, None, stride)
        return ID.Samples(t=s.t[sel], q=s.q[sel], qd=s.qd[sel], qdd=s.qdd[sel], tau=s.tau[sel], period=s.period,
                          cutoff_hz=s.cutoff_hz, q_start=s.q_start[sel], qd_start=s.qd_start[sel])

    raw = build(math.inf)
    if raw.count < 2:
        raise ID.IdentificationError(f"{raw.count} samples after skipping {skip:g} s: the record is too short")
    if cutoff == 0:
        return raw
    if cutoff is None:
        base = ID.base_parameters(model)
        W1 = base.columns(stacked_regressor(model, raw.q, raw.qd, raw.qdd))
        est = ID.weighted_least_squares(W1, raw.tau, model.nq)
        scale = np.sqrt(np.mean(raw.tau**2, axis=0)) + 1e-12
        if np.all(est.residual_rms < NOISE_FREE_RESIDUAL * scale):
            return raw
        cutoff = DEFAULT_CUTOFF_HZ
    return build(cutoff)


# --- identification -------------------------------------------------------------------------------------

def _correction(model: RobotModel, samples: ID.Samples) -> np.ndarray:
    """The step-average correction of every sample, stacked by joint as the regressor."""
    D = ID.discretisation_correction(model, samples.q_start, samples.qd_start, samples.tau, samples.period)
    return D.transpose(1, 0, 2).reshape(-1, D.shape[2])


def identify(model: RobotModel, rec: dict[str, np.ndarray], *, cutoff: float | None = None, skip: float = 0.5,
             stride: int = 5) -> dict[str, Any]:
    """Everything the command prints and writes, from a record and the robot (kinematics and prior)."""
    started = time.perf_counter()
    n = model.nq
    base = ID.base_parameters(model)
    samples = make_samples(model, rec, cutoff=cutoff, skip=skip, stride=stride)
    if samples.count * n <= base.rank:
        raise ID.IdentificationError(f"{samples.count} samples for {base.rank} base parameters: the record "
                                     "is too short")
    W = stacked_regressor(model, samples.q, samples.qd, samples.qdd)
    est = ID.weighted_least_squares(base.columns(W), samples.tau, n)
    prior = standard_parameters(model)
    E = base.matrix()
    if not math.isfinite(samples.cutoff_hz):
        # a noise-free record: one pass of the step-average correction (identification.
        # discretisation_correction), at β̂; with noise its O(T²) is far below the standard deviations
        pi_hat = prior + np.linalg.pinv(E) @ (est.beta - E @ prior)
        W = W + _correction(model_with_parameters(model, pi_hat), samples)
        est = ID.weighted_least_squares(base.columns(W), samples.tau, n)
    pi, fit = ID.consistent_parameters(base, est.beta, prior, n)
    labels = base.labels()
    masses = []
    for i, label in enumerate(labels):  # the base parameters that are sums of masses (a payload shows there)
        terms = label.replace("+ 1 ", "+ ").split(" + ")
        if all(t.startswith("m_") for t in terms):
            masses.append({"combination": " + ".join(terms), "identified": float(est.beta[i]),
                           "std": float(est.std[i]), "prior": float(base.beta(prior)[i]),
                           "difference": float(est.beta[i] - base.beta(prior)[i])})
    predicted = (base.columns(W) @ est.beta).reshape(n, samples.count).T
    return {
        "robot": model.name,
        "samples": samples.count,
        "period_s": samples.period,
        "filter": ("none (noise-free record)" if not math.isfinite(samples.cutoff_hz) else
                   f"Butterworth order 4, {samples.cutoff_hz:g} Hz, forward and backward (filtfilt)"),
        "cutoff_hz": samples.cutoff_hz if math.isfinite(samples.cutoff_hz) else None,
        "skip_s": skip,
        "stride": stride,
        "condition_number": est.condition,
        "residual_rms": est.residual_rms.tolist(),
        "joint_names": list(model.joint_names),
        "base_parameters": [{"name": f"beta_{i + 1}", "combination": label, "value": float(b), "std": float(s)}
                            for i, (label, b, s) in enumerate(zip(labels, est.beta, est.std, strict=True))],
        "masses": masses,
        "consistent": {"links": ID.body_summary(pi, n), "viscous_friction": pi[10 * n:11 * n].tolist(),
                       "coulomb_friction": pi[11 * n:].tolist(), "base_max_abs_error": fit["max_abs"],
                       "pseudo_inertia_min": fit["violation"]},
        "standard_parameters": pi.tolist(),
        "seconds": time.perf_counter() - started,
        "_series": {"t": samples.t, "measured": samples.tau, "predicted": predicted},
        "_base": base,
        "_beta": est.beta,
    }


def robot_yaml(model: RobotModel, result: dict[str, Any], name: str, source: str) -> dict[str, Any]:
    """The prior robot's YAML (its kinematics, limits, stops) with the identified links and friction."""
    from rpr_sim.model.config import load_yaml, resolve

    raw = load_yaml(model.description.file)
    seen = {str(Path(model.description.file).resolve())}
    while "base" in raw:  # a robot that extends another (base: rpr): the whole chain, the child's keys last
        parent_path = resolve(raw["base"], "robots")
        if str(parent_path.resolve()) in seen:
            raise ID.IdentificationError(f"robot '{model.name}': its base: chain loops")
        seen.add(str(parent_path.resolve()))
        parent = load_yaml(parent_path)
        raw = {**parent, **{k: v for k, v in raw.items() if k != "base"}}
    raw.pop("payload", None)  # an identified model holds the payload in its last link
    raw["name"] = name
    raw["description"] = f"identified by rpr-identify from {source} (prior: {model.name})"
    links = []
    for k, body in enumerate(result["consistent"]["links"]):
        old = raw["links"][k] if k < len(raw.get("links", [])) else {}
        I = np.array(body["inertia"])
        I = 0.5 * (I + I.T)
        links.append({"name": old.get("name", f"link{k + 1}"), "mass": float(body["mass"]),
                      "com": [float(x) for x in body["com"]],
                      "inertia": {"shape": "tensor", "matrix": [[float(x) for x in row] for row in I]}})
    raw["links"] = links
    joints = dict(raw["joints"])
    joints["viscous_friction"] = [float(x) for x in result["consistent"]["viscous_friction"]]
    joints["coulomb_friction"] = [float(x) for x in result["consistent"]["coulomb_friction"]]
    raw["joints"] = joints
    return raw


def print_table(result: dict[str, Any], out=sys.stdout) -> None:
    w = out.write
    w(f"robot {result['robot']}: {result['samples']} samples, filter: {result['filter']}\n")
    w(f"condition number of the base regressor (unit columns): {result['condition_number']:.4g}\n")
    w("residual torque RMS: " + ", ".join(f"{j} {r:.4g}" for j, r in zip(result["joint_names"],
                                                                            result["residual_rms"], strict=True))
      + "\n")
    w(f"{'':8} {'value':>14} {'std':>11} {'std %':>8}  combination\n")
    for b in result["base_parameters"]:
        rel = 100.0 * b["std"] / abs(b["value"]) if b["value"] != 0 else math.inf
        w(f"{b['name']:8} {b['value']:14.7g} {b['std']:11.3g} {rel:8.3g}  {b['combination']}\n")
    for m in result["masses"]:
        w(f"mass {m['combination']}: {m['identified']:.6g} ± {m['std']:.2g} kg (prior {m['prior']:.6g}, "
          f"difference {m['difference']:+.6g} kg)\n")
    c = result["consistent"]
    w("consistent link parameters (mass kg, COM m in the joint frame):\n")
    for k, link in enumerate(c["links"]):
        w(f"  link {k + 1}: mass {link['mass']:.6g}, com {np.round(link['com'], 6).tolist()}\n")
    w(f"  they reproduce the base parameters to {c['base_max_abs_error']:.3g} (largest absolute error)\n")


def draw_figure(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = result["_series"]
    n = len(result["joint_names"])
    fig, axes = plt.subplots(n + 1, 1, figsize=(9, 2.2 * (n + 1)), constrained_layout=True)
    units = ["N m" if "prismatic" != t else "N" for t in result.get("_types", ["revolute"] * n)]
    for j in range(n):
        ax = axes[j]
        ax.plot(s["t"], s["measured"][:, j], lw=0.8, label="measured effort (the samples fitted)")
        ax.plot(s["t"], s["predicted"][:, j], lw=0.8, ls="--", label="identified model")
        ax.set_ylabel(f"{result['joint_names'][j]} ({units[j]})")
        ax.set_title(f"{result['joint_names'][j]}: residual RMS {result['residual_rms'][j]:.3g}", fontsize=9)
        if j == 0:
            ax.legend(fontsize=8)
    axes[n - 1].set_xlabel("t (s)")
    ax = axes[n]
    b = result["base_parameters"]
    rel = [100.0 * x["std"] / max(abs(x["value"]), 1e-12) for x in b]
    ax.bar(range(len(b)), rel)
    ax.set_yscale("log")
    ax.set_xticks(range(len(b)), [x["name"].replace("beta_", "β") for x in b], fontsize=7)
    ax.set_ylabel("std / |value| (%)")
    ax.set_title(f"base parameters (condition number {result['condition_number']:.3g})", fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _public(result: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in result.items() if not k.startswith("_")}


def _check_options(a: Any) -> None:
    if a.cutoff is not None and (not math.isfinite(a.cutoff) or a.cutoff < 0):
        raise ValueError(f"--cutoff: expected 0 or a frequency > 0 Hz, got {a.cutoff:g}")
    if a.skip < 0 or not math.isfinite(a.skip):
        raise ValueError(f"--skip: expected seconds >= 0, got {a.skip:g}")
    if a.stride < 1:
        raise ValueError(f"--stride: expected an integer >= 1, got {a.stride}")


def _identify_main(argv: Sequence[str]) -> int:
    import yaml

    p = parser(PROG, "Identify the arm's dynamics from a bag: base parameters with their standard deviations, "
                     "the residual torques, and a physically consistent robot YAML.", EPILOG)
    p.add_argument("bag", help="a rosbag2 directory with /joint_states (position, velocity, effort)")
    p.add_argument("--robot", required=True, help="the nominal robot (name in config/robots or a YAML path): "
                   "kinematics, friction smoothing, and the prior of the consistent parameters")
    p.add_argument("--out", required=True, help="the identified robot YAML to write (also <out>.json, <out>.png)")
    p.add_argument("--name", default=None, help="the identified robot's name (default: the file's stem)")
    p.add_argument("--cutoff", type=float, default=None, metavar="HZ",
                   help=f"the zero-phase low-pass cutoff; 0: no filter; default: none for a noise-free record, "
                        f"else {DEFAULT_CUTOFF_HZ:g} Hz")
    p.add_argument("--skip", type=float, default=0.5, metavar="S", help="seconds left out at the start (0.5)")
    p.add_argument("--stride", type=int, default=5, help="use every stride-th step (5; the filter's band is far "
                   "below the decimated Nyquist frequency)")
    p.add_argument("--no-figure", action="store_true", help="write no figure")
    a = p.parse_args(argv)
    _check_options(a)
    model = load_robot(a.robot)
    if model.description.kind != "dh":
        raise ValueError(f"--robot: '{model.name}' is a {model.description.kind}; identification needs a DH arm")
    rec = read_joint_states(a.bag)
    _check_joints(model, rec, a.bag)
    result = identify(model, rec, cutoff=a.cutoff, skip=a.skip, stride=a.stride)
    result["_types"] = model.joint_types
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    name = a.name or out.stem
    doc = robot_yaml(model, result, name, str(a.bag))
    body = yaml.safe_dump(doc, sort_keys=False, width=120, default_flow_style=None)
    out.write_text(f"# {doc['description']}\n# base parameters and their standard deviations: "
                   f"{out.with_suffix('.json').name}\n" + body)
    load_robot(out)  # the file must be one load_robot accepts (it raises ConfigError otherwise)
    out.with_suffix(".json").write_text(json.dumps(_public(result), indent=1) + "\n")
    print_table(result)
    if not a.no_figure:
        draw_figure(result, out.with_suffix(".png"))
    print(f"wrote {out}, {out.with_suffix('.json')}" + ("" if a.no_figure else f", {out.with_suffix('.png')}"))
    return 0


# --- validation -------------------------------------------------------------------------------------------

def validate(model: RobotModel, rec: dict[str, np.ndarray], *, cutoff: float | None = None, skip: float = 0.5,
             stride: int = 5) -> dict[str, Any]:
    """The model's torque prediction on a record: per joint the RMS of measured − predicted effort."""
    samples = make_samples(model, rec, cutoff=cutoff, skip=skip, stride=stride)
    W = stacked_regressor(model, samples.q, samples.qd, samples.qdd)
    n = model.nq
    if not math.isfinite(samples.cutoff_hz):
        W = W + _correction(model, samples)
    predicted = (W @ standard_parameters(model)).reshape(n, samples.count).T
    # the measured effort of each sample's step, unfiltered: the error includes the effort noise
    t_mid = (rec["t_ns"][:-1] + rec["t_ns"][1:]) / 2e9
    idx = np.searchsorted(t_mid, samples.t - 1e-12)
    measured = rec["effort"][1:][idx]
    err = measured - predicted
    return {"robot": model.name, "samples": samples.count, "filter": samples.cutoff_hz,
            "joint_names": list(model.joint_names),
            "error_rms": np.sqrt(np.mean(err**2, axis=0)).tolist(),
            "effort_rms": np.sqrt(np.mean(measured**2, axis=0)).tolist()}


def _validate_main(argv: Sequence[str]) -> int:
    p = parser(f"{PROG} validate", "Predict the torques of a recorded run with a robot model and report the "
               "error per joint (RMS of the measured effort minus the prediction).", EPILOG)
    p.add_argument("robot", help="the robot YAML (an identified one, or any in config/robots)")
    p.add_argument("bag", help="a rosbag2 directory with /joint_states (position, velocity, effort)")
    p.add_argument("--cutoff", type=float, default=None, metavar="HZ", help="as for identification")
    p.add_argument("--skip", type=float, default=0.5, metavar="S", help="seconds left out at the start (0.5)")
    p.add_argument("--stride", type=int, default=5, help="use every stride-th step (5)")
    p.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    a = p.parse_args(argv)
    _check_options(a)
    model = load_robot(a.robot)
    rec = read_joint_states(a.bag)
    _check_joints(model, rec, a.bag)
    result = validate(model, rec, cutoff=a.cutoff, skip=a.skip, stride=a.stride)
    print(f"robot {result['robot']} on {a.bag}: {result['samples']} samples")
    for j, e, r in zip(result["joint_names"], result["error_rms"], result["effort_rms"], strict=True):
        print(f"  {j}: torque error RMS {e:.4g} (effort RMS {r:.4g}, {100 * e / max(r, 1e-300):.3g} %)")
    if a.json:
        Path(a.json).write_text(json.dumps(result, indent=1) + "\n")
    return 0


# --- the command -------------------------------------------------------------------------------------------

def _main(argv: Sequence[str] | None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] == "validate":
        return _validate_main(args[1:])
    if args and args[0] == "design":
        from rpr_sim.tools.excitation import design_main

        return design_main(args[1:])
    return _identify_main(args)


def main(argv: Sequence[str] | None = None) -> None:
    sys.exit(run_cli(PROG, _main, argv))


if __name__ == "__main__":
    main()
