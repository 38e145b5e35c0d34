"""Where a run's wall time went, from the moment the command started to the figures.

A run has four phases, each ending at a mark on ``time.monotonic()`` (one clock for every process of the
machine, so the nodes' marks in their summaries compare with the runner's):

- **start**: the command's process started (from ``/proc/self/stat``) to the first step (the plant's
  state 0; in-process: the loop's first step). Imports, the plan, the nodes' set-up, discovery.
- **stepping**: the first step to the last (the plant's "done").
- **stop**: the last step to every node gone and the bag closed (in-process: the bag's close).
- **report**: metrics.json, the figures and summary.md.

Parts (``detail``): ``start.launched`` (the command's start to every node process spawned),
``start.nodes_ready`` (to the last node ready), ``start.discovery`` (the plant's node created to every
topic matched),
``stop.producers_exited`` and ``stop.recorder_exited`` (from the stop's start: they overlap, the recorder
is stopped as soon as the producers' messages are acknowledged), ``report.read``, ``report.metrics`` and
``report.figures`` (one after the other).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

from rpr_interfaces.process import process_start

PHASES = ("start", "stepping", "stop", "report")
#: the mark that ends each phase
ENDS = {"start": "first_step", "stepping": "done", "stop": "stopped", "report": "reported"}


class Phases:
    """Marks on time.monotonic(), from the process start (or ``t0``) on."""

    def __init__(self, t0: float | None = None):
        self.t0 = process_start() if t0 is None else float(t0)
        self.marks: dict[str, float] = {}
        self.details: dict[str, float] = {}

    def mark(self, name: str, at: float | None = None) -> None:
        self.marks[name] = time.monotonic() if at is None else float(at)

    def detail(self, name: str, seconds: float) -> None:
        """A part of a phase (e.g. report.figures), in seconds."""
        self.details[name] = float(seconds)

    def as_dict(self) -> dict[str, Any]:
        """{"start": s, "stepping": s, "stop": s, "report": s, "total": s, "stepping_share": x, "detail": {...}}:
        the phases whose end was marked, the total up to the last mark."""
        out: dict[str, Any] = {}
        last = self.t0
        for phase in PHASES:
            end = self.marks.get(ENDS[phase])
            if end is None:
                break
            out[phase] = end - last
            last = end
        out["total"] = max([self.t0, *self.marks.values()]) - self.t0
        if "stepping" in out and out["total"] > 0:
            out["stepping_share"] = out["stepping"] / out["total"]
        if self.details:
            out["detail"] = dict(self.details)
        return out


def format_phases(phases: Mapping[str, Any]) -> str:
    """One line: 'start 1.21 s · stepping 7.40 s (71 %) · stop 0.52 s · report 1.10 s · total 10.23 s'."""
    parts = []
    for phase in PHASES:
        if phase in phases:
            share = f" ({phases['stepping_share']:.0%})" if phase == "stepping" and "stepping_share" in phases else ""
            parts.append(f"{phase} {phases[phase]:.2f} s{share}")
    parts.append(f"total {phases.get('total', 0.0):.2f} s")
    return " · ".join(parts)


def markdown_table(phases: Mapping[str, Any]) -> list[str]:
    """summary.md's table of the phases, with their parts (see the module doc)."""
    lines = ["| phase | wall [s] | share |", "|---|---|---|"]
    total = phases.get("total", 0.0) or float("nan")
    for phase in PHASES:
        if phase in phases:
            lines.append(f"| {phase} | {phases[phase]:.2f} | {phases[phase] / total:.0%} |")
            for key, v in sorted(phases.get("detail", {}).items()):
                if key.startswith(phase + "."):
                    lines.append(f"| &nbsp;&nbsp;{key.split('.', 1)[1]} | {v:.2f} | |")
    lines.append(f"| **whole command** | **{phases.get('total', 0.0):.2f}** | |")
    return lines
