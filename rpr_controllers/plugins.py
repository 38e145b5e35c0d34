"""Where control laws come from: the ``rpr_arm.laws`` entry-point group, or a ``module:Class`` path.

A package registers its laws in its own ``pyproject.toml`` (or ``setup.py``)::

    [project.entry-points."rpr_arm.laws"]
    sliding_mode = "sliding_mode_law.law:SlidingMode"

rpr_arm registers its nine schemes the same way (setup.py). The entry point's name is the scheme a
scenario names (``controller: {scheme: sliding_mode}``) and the controller node's
``-p scheme:=sliding_mode``; ``module:Class`` (``my_pkg.laws:MyLaw``) names a law that is importable
but not registered. This module only finds and imports them (importlib.metadata, the standard
library's reader of installed packages' entry points, as pytest and setuptools use); the contract a law
must keep is checked by rpr_controllers.base.check_law_class.
"""

from __future__ import annotations

import importlib
import importlib.metadata as md
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

GROUP = "rpr_arm.laws"


class LawNotFound(ValueError):
    """A scheme name that names no law, or a law whose module cannot be imported (one line)."""


@dataclass(frozen=True)
class LawEntry:
    """One registered law: its scheme name, the ``module:attr`` it loads, and the package that registers it."""

    name: str
    target: str
    package: str  # "<distribution> <version>"

    @property
    def origin(self) -> str:
        return f"{self.package} (entry point {self.name} = {self.target})"


@lru_cache(maxsize=1)
def registered() -> tuple[LawEntry, ...]:
    """Every law in the ``rpr_arm.laws`` group of the installed packages, by name; a name registered by
    two packages with different targets is kept once per package (``find`` refuses it)."""
    seen: dict[tuple[str, str], LawEntry] = {}
    for dist in md.distributions():
        mine = [ep for ep in dist.entry_points if ep.group == GROUP]  # entry_points.txt only: cheap
        if not mine:
            continue
        package = f"{dist.metadata['Name'] or '?'} {dist.version}"  # parsing METADATA is not: only here
        for ep in mine:
            seen.setdefault((ep.name, ep.value), LawEntry(ep.name, ep.value, package))
    return tuple(sorted(seen.values(), key=lambda e: (e.name, e.package)))


def forget() -> None:
    """Read the installed packages again on the next call (after a pip install in this process)."""
    registered.cache_clear()


def find(name: str) -> LawEntry | None:
    """The entry of a registered scheme name, or None; LawNotFound if two packages register it differently."""
    hits = [e for e in registered() if e.name == name]
    if len({e.target for e in hits}) > 1:
        raise LawNotFound(f"law '{name}' is registered twice: " + "; ".join(e.origin for e in hits))
    return hits[0] if hits else None


def is_path(scheme: str) -> bool:
    """Whether a scheme is a ``module:Class`` path (every dotted part an identifier)."""
    module, sep, attr = scheme.partition(":")
    return bool(sep) and all(p.isidentifier() for p in module.split(".")) and \
        all(p.isidentifier() for p in attr.split("."))


def import_target(target: str, label: str) -> Any:
    """The object ``module:attr`` names; LawNotFound naming ``label`` (the scheme) and what is missing."""
    module_name, _, attr = target.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise LawNotFound(f"law '{label}': cannot import {module_name} ({exc})") from None
    except Exception as exc:  # a plugin's module that fails while it is imported
        raise LawNotFound(f"law '{label}': importing {module_name} failed: {type(exc).__name__}: {exc}") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise LawNotFound(f"law '{label}': {module_name} has no {attr}")
        obj = getattr(obj, part)
    return obj
