"""The force-control study's claim, checked on its table (config/sweeps/force_control.yaml): at every grid
point the P loop's final force is C_F k_e f_d / (1 + C_F k_e) and the PI loop's force error is zero, each
within the scenario tests' tolerance (1e-3 N, test_interaction.py). The prediction is computed here from
the row's own k_e and C_F and the base scenario's f_d, not taken from the run's metrics.

    python test/scenarios/force_study.py runs/sweeps/force_control/table.csv     # make sweeps runs it
"""

from __future__ import annotations

import csv
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

#: the force loop's tolerance of test_interaction.py (test_force_p, test_force_pi)
FORCE_TOL = 1e-3


def misses(rows: Iterable[Mapping[str, Any]], f_d: float) -> list[str]:
    """One line per row that breaks the claim (or did not run); empty when every point holds."""
    out = []
    for r in rows:
        ke, cf = float(r["environment.stiffness"]), float(r["controller.params.CF"])
        if r["status"] != "ok":
            out.append(f"run {r['run']}: {r['status']} {r['error']}")
        elif r["controller.params.variant"] == "P":
            want = cf * ke * f_d / (1.0 + cf * ke)
            if not abs(float(r["force"]) - want) <= FORCE_TOL:
                out.append(f"run {r['run']} P k_e={ke:g} C_F={cf:g}: f_e {float(r['force']):.6f} N, "
                           f"C_F k_e f_d / (1 + C_F k_e) = {want:.6f} N")
        elif not abs(float(r["force_error"])) <= FORCE_TOL:
            out.append(f"run {r['run']} PI k_e={ke:g} C_F={cf:g}: force error {float(r['force_error']):.6f} N")
    return out


def main(argv: list[str]) -> int:
    import yaml

    from rpr_sim.model.config import config_dir

    base = yaml.safe_load((config_dir() / "scenarios" / "force_p.yaml").read_text())
    f_d = float(base["reference"]["force"]["value"][0])
    with open(Path(argv[0]), newline="") as f:
        rows = list(csv.DictReader(f))
    bad = misses(rows, f_d)
    for line in bad:
        print(line)
    print(f"force study: {len(rows) - len(bad)} of {len(rows)} grid points within {FORCE_TOL:g} N of the closed form")
    return 1 if bad or not rows else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
