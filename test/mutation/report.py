"""The mutation score per module, from mutmut's results in mutants/ (make mutate runs it after mutmut run).

    python test/mutation/report.py [--survivors] [GLOB ...]

Counts the mutants that test/mutation/scope.txt (or the GLOBs given) selects. score = (killed + timeout) /
(killed + timeout + survived + no tests), with the mutants listed in test/mutation/equivalent.txt left
out: each line there is ``<mutant name>  # <why it is equivalent>``. ``mutmut show <name>`` prints a
mutant's diff.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
# mutmut's exit codes (mutmut.stats.status_by_exit_code), folded into the columns of the table
STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 36: "timeout", -24: "timeout",
          24: "timeout", 152: "timeout", 255: "timeout", 34: "skipped", 37: "killed", None: "not run"}
COLUMNS = ("killed", "timeout", "survived", "no tests", "equivalent", "not run", "other")
AREAS = (("laws", "rpr_controllers."), ("world", "rpr_sim.world."), ("codec", "rpr_interfaces."))


def read_lines(path: Path) -> list[tuple[int, str]]:
    out = []
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip() and not line.lstrip().startswith("#"):
            out.append((i, line))
    return out


def load_equivalent(path: Path) -> dict[str, str]:
    """Mutant name -> reason; a line without a reason is refused, naming it."""
    out = {}
    if not path.exists():
        return out
    for i, line in read_lines(path):
        name, _, reason = line.partition("#")
        name, reason = name.strip(), reason.strip()
        if not reason:
            raise SystemExit(f"{path.name} line {i}: {name}: no reason (write `<mutant name>  # <why equivalent>`)")
        out[name] = reason
    return out


def load_results(mutants: Path) -> dict[str, int | None]:
    results: dict[str, int | None] = {}
    for meta in sorted(mutants.rglob("*.py.meta")):
        results.update(json.loads(meta.read_text())["exit_code_by_key"])
    return results


def module_of(name: str) -> str:
    return name.partition("__mutmut_")[0].rpartition(".")[0]


def score(c: Counter) -> float | None:
    tested = c["killed"] + c["timeout"] + c["survived"] + c["no tests"]
    return None if tested == 0 else (c["killed"] + c["timeout"]) / tested


def table(rows: list[tuple[str, Counter]]) -> str:
    head = ("module", *COLUMNS, "score")
    body = [(name, *(str(c[k]) for k in COLUMNS), "-" if score(c) is None else f"{100 * score(c):.1f} %")
            for name, c in rows]
    widths = [max(len(r[i]) for r in [head, *body]) for i in range(len(head))]
    fmt = "  ".join(f"{{:{'<' if i == 0 else '>'}{w}}}" for i, w in enumerate(widths))
    return "\n".join(fmt.format(*r) for r in [head, *body])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("globs", nargs="*", help="mutant-name globs (default: test/mutation/scope.txt)")
    ap.add_argument("--survivors", action="store_true", help="list every surviving and untested mutant")
    ap.add_argument("--mutants", type=Path, default=REPO / "mutants", help="mutmut's work directory")
    a = ap.parse_args(argv)
    if not a.mutants.is_dir():
        print(f"{a.mutants}: no mutmut results (run make mutate first)", file=sys.stderr)
        return 2
    globs = a.globs or [line.strip() for _, line in read_lines(HERE / "scope.txt")]
    equivalent = load_equivalent(HERE / "equivalent.txt")
    results = {k: v for k, v in load_results(a.mutants).items() if any(fnmatch.fnmatch(k, g) for g in globs)}
    unknown = sorted(set(equivalent) - set(load_results(a.mutants)))
    if unknown:
        print(f"equivalent.txt names mutants mutmut does not have (source changed?): {', '.join(unknown)}",
              file=sys.stderr)
    per_module: dict[str, Counter] = defaultdict(Counter)
    survivors: dict[str, list[str]] = defaultdict(list)
    for name, code in sorted(results.items()):
        status = "equivalent" if name in equivalent else STATUS.get(code, "other")
        per_module[module_of(name)][status] += 1
        if status in ("survived", "no tests"):
            survivors[module_of(name)].append(name.rpartition(".")[2] + ("" if status == "survived" else " (no tests)"))
    rows = sorted(per_module.items())
    for area, prefix in AREAS:
        total = sum((c for m, c in per_module.items() if m.startswith(prefix)), Counter())
        if total:
            rows.append((f"[{area}]", total))
    print(table(rows))
    for module, names in sorted(survivors.items()):
        if a.survivors:
            print(f"\n{module}: {len(names)} survivors\n  " + "\n  ".join(names))
        else:
            by_function = Counter(n.partition("__mutmut_")[0] for n in names)
            print(f"\n{module}: {len(names)} survivors in " + ", ".join(f"{f} ({k})" for f, k in by_function.items()))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BrokenPipeError:  # piped into head
        sys.exit(0)
