"""The figures of a sweep's table (rpr-sweep): what a study needs, from the sweep's shape.

- one varied key: each metric against it (line), with its prediction where the sweep names one;
- two keys or more on a grid: a heatmap of each metric over two of them, one panel per value of the rest;
- a random or Latin-hypercube sample: a histogram of each metric, and the share of the runs that met the
  sweep's criterion.

A sweep file's ``figures:`` list replaces these defaults (kind line / heatmap / histogram, value, x, y,
prediction, band, logx, only: {varied key: value} to draw those runs alone, title). Runs with status
error are left out of a figure (they have no metrics).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: a row's status when its run finished (rpr_sim.tools.sweep)
STATUS_OK = "ok"


def meets(criterion: Mapping[str, Any], value: Any) -> bool:
    """Whether a value meets a sweep's criterion ({min, max, abs_max}; NaN or text never does)."""
    if not isinstance(value, int | float) or isinstance(value, bool) or math.isnan(value):
        return False
    return (value >= criterion.get("min", -math.inf) and value <= criterion.get("max", math.inf)
            and abs(value) <= criterion.get("abs_max", math.inf))


def default_figures(sweep: Any) -> list[dict[str, Any]]:
    cols = [*sweep.metrics, *sweep.derived]
    if sweep.method != "grid":
        return [{"kind": "histogram", "value": c} for c in cols]
    sizes = sorted(sweep.axes, key=lambda a: -len(a.values))
    if len(sweep.axes) == 1:
        return [{"kind": "line", "x": sweep.keys[0], "value": c} for c in cols]
    x, y = sizes[0].key, sizes[1].key
    return [{"kind": "heatmap", "x": x, "y": y, "value": c} for c in cols]


def _number(v: Any) -> float:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else math.nan


def _order(v: Any) -> tuple:
    """Numbers by value, then text."""
    n = _number(v)
    return (0, n, "") if math.isfinite(n) else (1, 0.0, str(v))


def _groups(rows: Sequence[Mapping[str, Any]], keys: Sequence[str]) -> list[tuple[tuple, list[Mapping[str, Any]]]]:
    """The rows by their values of ``keys``, in the order of those values."""
    out: dict[tuple, list[Mapping[str, Any]]] = {}
    for r in rows:
        out.setdefault(tuple(r[k] for k in keys), []).append(r)
    return sorted(out.items(), key=lambda kv: [_order(v) for v in kv[0]])


def _label(keys: Sequence[str], combo: tuple) -> str:
    return ", ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in zip(keys, combo, strict=True))


def _cell_equal(a: Any, b: Any) -> bool:
    """A table value (parsed back from its cell) against a sweep file's value."""
    return a == b or str(a) == str(b)


def draw(sweep: Any, rows: Sequence[Mapping[str, Any]], out: Path) -> list[Path]:
    """Write the sweep's figures to ``out`` (PNG); returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    ok = [r for r in rows if r.get("status") == STATUS_OK]
    paths: list[Path] = []
    for i, fig_spec in enumerate(sweep.figures or default_figures(sweep)):
        value, kind = fig_spec["value"], fig_spec["kind"]
        title = fig_spec.get("title") or f"{sweep.name}: {value}"
        only = fig_spec.get("only") or {}
        shown = [r for r in ok if all(_cell_equal(r[k], v) for k, v in only.items())]
        rest = [k for k in sweep.keys if k not in (fig_spec.get("x"), fig_spec.get("y"), *only)]
        if kind == "line":
            x = fig_spec["x"]
            fig, ax = plt.subplots(figsize=(7, 4.5))
            for n, (combo, grp) in enumerate(_groups(shown, rest)):
                grp = sorted(grp, key=lambda r: _number(r[x]))
                xs = np.array([_number(r[x]) for r in grp])
                label = _label(rest, combo) or "measured"
                ax.plot(xs, [_number(r[value]) for r in grp], "o-", alpha=0.7, label=label)
                if "prediction" in fig_spec:
                    pred = np.array([_number(r[fig_spec["prediction"]]) for r in grp])
                    ax.plot(xs, pred, "k--", linewidth=1.0, zorder=3,
                            label=f"dashed: {fig_spec['prediction']}" if n == 0 else None)
                    if fig_spec.get("band"):
                        ax.fill_between(xs, pred - fig_spec["band"], pred + fig_spec["band"], color="k", alpha=0.15)
            ax.set_xlabel(x)
            ax.set_ylabel(value)
            if fig_spec.get("logx"):
                ax.set_xscale("log")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        elif kind == "heatmap":
            x, y = fig_spec["x"], fig_spec["y"]
            groups = _groups(shown, rest) or [((), [])]
            fig, axes = plt.subplots(1, len(groups), figsize=(5.2 * len(groups), 4.5), squeeze=False)
            xs = sorted({r[x] for r in shown}, key=_order)
            ys = sorted({r[y] for r in shown}, key=_order)
            for ax, (combo, grp) in zip(axes[0], groups, strict=True):
                grid = np.full((len(ys), len(xs)), np.nan)
                for r in grp:
                    grid[ys.index(r[y]), xs.index(r[x])] = _number(r[value])
                im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
                ax.set_xticks(range(len(xs)), [f"{_number(v):.3g}" for v in xs], rotation=45, fontsize=7)
                ax.set_yticks(range(len(ys)), [f"{_number(v):.3g}" for v in ys], fontsize=7)
                finite = grid[np.isfinite(grid)]
                lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
                for (j, k), v in np.ndenumerate(grid):
                    if np.isfinite(v):  # dark text on the bright end of viridis
                        bright = hi > lo and (v - lo) / (hi - lo) > 0.6
                        ax.text(k, j, f"{v:.3g}", ha="center", va="center", fontsize=6, color="k" if bright else "w")
                ax.set_xlabel(x)
                ax.set_ylabel(y)
                ax.set_title(_label(rest, combo), fontsize=8)
                fig.colorbar(im, ax=ax, label=value)
        else:
            vals = np.array([_number(r[value]) for r in shown])
            vals = vals[np.isfinite(vals)]
            fig, ax = plt.subplots(figsize=(7, 4.5))
            ax.hist(vals, bins=max(5, min(40, int(math.sqrt(max(vals.size, 1))) * 2)))
            c = sweep.criterion
            if c and c["column"] == value:
                share = sum(meets(c, r.get(value)) for r in rows) / max(len(rows), 1)
                for bound in ("min", "max"):
                    if bound in c:
                        ax.axvline(c[bound], color="r", linestyle="--")
                if "abs_max" in c:
                    for b in (-c["abs_max"], c["abs_max"]):
                        ax.axvline(b, color="r", linestyle="--")
                title += f"\n{c['label']}: met by {share:.1%} of {len(rows)} runs"
            ax.set_xlabel(value)
            ax.set_ylabel("runs")
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        path = out / f"{i:02d}_{kind}_{value}.png"
        fig.savefig(path, dpi=max(150, math.ceil(1300 / fig.get_figwidth())))  # 1300 px wide at least (test_docs)
        plt.close(fig)
        paths.append(path)
    return paths


__all__ = ["STATUS_OK", "default_figures", "draw", "meets"]
