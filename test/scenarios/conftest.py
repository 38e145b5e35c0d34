"""Scenario tier: run a scenario (in-process or on the node graph) once per session, then assert on
its metrics.json and its bag."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from rpr_sim.tools.report import RunData, load_run
from rpr_sim.tools.runner import run_scenario


@dataclass
class ScenarioRun:
    out: Path
    metrics: dict[str, Any]
    info: dict[str, Any]

    @property
    def bag(self) -> Path:
        return self.out / "bag"

    def data(self) -> RunData:
        return load_run(self.bag)


@pytest.fixture(scope="session")
def scenario_run(tmp_path_factory):
    """run(name, graph=False, mode=None) -> ScenarioRun, cached per (name, graph, mode)."""
    cache: dict[tuple, ScenarioRun] = {}

    def run(name: str, graph: bool = False, mode: str | None = None, figures: bool = False) -> ScenarioRun:
        key = (name, graph, mode)
        if key not in cache:
            out = tmp_path_factory.mktemp(f"{name}_{'graph' if graph else 'inproc'}")
            info = run_scenario(name, out, mode, not graph, quiet=True, figures=figures)
            metrics = json.loads((out / "metrics.json").read_text())
            cache[key] = ScenarioRun(out=out, metrics=metrics, info=info)
        return cache[key]

    return run


@pytest.fixture
def run_variant(tmp_path):
    """run_variant(name, edit) -> metrics.json of a copy of scenario ``name`` changed by ``edit(data)``,
    run in-process without figures."""
    import yaml

    from rpr_sim.model.config import config_dir

    def run(name: str, edit) -> dict[str, Any]:
        data = yaml.safe_load((config_dir() / "scenarios" / f"{name}.yaml").read_text())
        edit(data)
        path = tmp_path / f"{name}_variant.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        out = tmp_path / "run"
        run_scenario(str(path), out, None, True, quiet=True, figures=False)
        return json.loads((out / "metrics.json").read_text())

    return run
