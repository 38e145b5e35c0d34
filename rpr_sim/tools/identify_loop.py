"""The identification loop closed, in-process: excitation, identification, validation, tracking.

    python -m rpr_sim.tools.identify_loop --out runs/identification [--figure docs/figures/identification.png]

1. ``identification_excitation_payload``: the designed excitation on rpr_payload (a 0.2 kg tool the
   controller's model rpr lacks) with the default sensor noise; its bag;
2. ``rpr-identify <bag> --robot rpr --out identified.yaml``;
3. ``identification_validation``: another trajectory, another noise seed; the identified model
   predicts its torques (``rpr-identify validate``);
4. ``identification_heldout_{nominal,identified,true}``: inverse dynamics tracks that trajectory with
   the nominal model, the identified one (the file just written, not the shipped
   config/robots/rpr_payload_identified.yaml) and the true one.

It writes ``loop.json`` (every number below) and, with ``--figure``, the tracking-error figure. The
scenario test (test/scenarios/test_identification_loop.py) runs :func:`run_loop` and checks the
issue's bounds on its numbers.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rpr_sim.tools.cli import parser, run_cli

PROG = "identify_loop"
EXCITATION = "identification_excitation_payload"
VALIDATION = "identification_validation"
HELDOUT = {"nominal": "identification_heldout_nominal", "identified": "identification_heldout_identified",
           "true": "identification_heldout_true"}


def _run(scenario: str | Path, out: Path) -> dict[str, Any]:
    from rpr_sim.tools.runner import run_scenario

    run_scenario(str(scenario), out, None, True, quiet=True, figures=False)
    return json.loads((out / "metrics.json").read_text())


def run_loop(out: Path) -> dict[str, Any]:
    """Every step of the module doc; returns (and writes to out/loop.json) the numbers."""
    import yaml

    from rpr_sim.model import load_robot
    from rpr_sim.model.config import config_dir
    from rpr_sim.tools import identify
    from rpr_sim.world.sensors import load_preset

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _run(EXCITATION, out / "excitation")
    identified = out / "identified.yaml"
    code = identify._identify_main([str(out / "excitation" / "bag"), "--robot", "rpr", "--out", str(identified)])
    if code != 0:
        raise RuntimeError(f"rpr-identify exited with {code}")
    result = json.loads(identified.with_suffix(".json").read_text())
    _run(VALIDATION, out / "validation")
    model = load_robot(identified)
    validation = identify.validate(model, identify.read_joint_states(out / "validation" / "bag"))
    tracking = {}
    for label, name in HELDOUT.items():
        scenario: str | Path = name
        if label == "identified":  # the model just identified, not the shipped one
            data = yaml.safe_load((config_dir() / "scenarios" / f"{name}.yaml").read_text())
            data["controller"]["robot"] = str(identified.resolve())
            scenario = out / f"{name}.yaml"
            scenario.write_text(yaml.safe_dump(data, sort_keys=False))
        metrics = _run(scenario, out / label)
        tracking[label] = [metrics["joint_error"][j]["rms"] for j in model.joint_names]
    payload = load_robot("rpr_payload").description
    summary = {
        "identification": {k: result[k] for k in ("condition_number", "residual_rms", "samples", "filter",
                                                  "seconds")},
        "base_parameters": result["base_parameters"],
        "masses": result["masses"],
        "payload_mass": _payload_mass(payload),
        "effort_std": [float(x) for x in load_preset("default", model.nq).effort_std],
        "validation_error_rms": validation["error_rms"],
        "tracking_rms": tracking,
        "joint_names": model.joint_names,
    }
    (out / "loop.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def _payload_mass(description: Any) -> float:
    payload = getattr(description, "payload", None)
    if isinstance(payload, dict):
        return float(payload.get("mass", 0.0))
    return float(getattr(payload, "mass", 0.0) or 0.0)


def draw(summary: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = summary["joint_names"]
    t = summary["tracking_rms"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    x = np.arange(len(names))
    for i, (label, color) in enumerate((("nominal", "tab:red"), ("identified", "tab:green"), ("true", "tab:blue"))):
        ax1.bar(x + (i - 1) * 0.27, t[label], 0.27, label=f"{label} model", color=color)
    ax1.set_yscale("log")
    ax1.set_xticks(x, [f"{n} ({'m' if i == 1 else 'rad'})" for i, n in enumerate(names)])
    ax1.set_ylabel("tracking error RMS")
    ax1.set_title("inverse dynamics on rpr_payload, held-out trajectory", fontsize=9)
    ax1.legend(fontsize=8)
    err = summary["validation_error_rms"]
    std = summary["effort_std"]
    ax2.bar(x - 0.2, err, 0.4, label="prediction error RMS", color="tab:green")
    ax2.bar(x + 0.2, std, 0.4, label="effort noise σ", color="tab:gray")
    ax2.set_xticks(x, [f"{n} ({'N' if i == 1 else 'N m'})" for i, n in enumerate(names)])
    ax2.set_title("identified model: torques of a held-out run", fontsize=9)
    ax2.legend(fontsize=8)
    m = summary["masses"][0] if summary["masses"] else None
    if m:
        fig.suptitle(f"payload identified: {m['difference']:.4f} kg (true {summary['payload_mass']:g} kg); "
                     f"condition number {summary['identification']['condition_number']:.3g}", fontsize=10)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _main(argv: Sequence[str] | None) -> int:
    p = parser(PROG, "Run the identification loop in-process and write loop.json (and a figure).",
               "examples:\n  python -m rpr_sim.tools.identify_loop --out runs/identification "
               "--figure docs/figures/identification.png\n\nexit codes: 0 ok, 1 failed, 2 bad input, "
               "130 interrupted.")
    p.add_argument("--out", default="runs/identification", help="the directory of the runs and loop.json")
    p.add_argument("--figure", default=None, help="write the tracking-error figure here")
    a = p.parse_args(argv)
    summary = run_loop(Path(a.out))
    if a.figure:
        Path(a.figure).parent.mkdir(parents=True, exist_ok=True)
        draw(summary, Path(a.figure))
    t = summary["tracking_rms"]
    for j, name in enumerate(summary["joint_names"]):
        print(f"{name}: tracking RMS nominal {t['nominal'][j]:.3g}, identified {t['identified'][j]:.3g}, "
              f"true {t['true'][j]:.3g}; torque prediction error {summary['validation_error_rms'][j]:.3g} "
              f"(effort σ {summary['effort_std'][j]:.3g})")
    m = summary["masses"][0]
    print(f"payload: {m['difference']:.5g} kg identified, {summary['payload_mass']:g} kg true")
    return 0


def main(argv: Sequence[str] | None = None) -> None:
    sys.exit(run_cli(PROG, _main, argv))


if __name__ == "__main__":
    main()
