"""Helpers the unit tests share: variants of the shipped arm written to temporary robot files."""

from __future__ import annotations

from pathlib import Path

import yaml

ROBOTS = Path(__file__).resolve().parents[2] / "config" / "robots"


def write_robot(directory: Path, name: str, **joint_overrides) -> Path:
    """A copy of config/robots/rpr.yaml with some `joints` keys replaced, as <directory>/<name>.yaml."""
    data = yaml.safe_load((ROBOTS / "rpr.yaml").read_text())
    data["joints"].update(joint_overrides)
    path = directory / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path
