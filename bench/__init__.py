"""rpr_arm's benchmark suite (``make bench`` = ``python -m bench``), issue 8.

Everything is measured side by side in one run and printed as one table of ratios; the numbers,
the profiles and the machine they ran on go to ``bench/results.json``. Nothing here is a timed unit
test, and ``make test`` never runs it (``test/unit/test_bench_peers.py`` checks the plumbing on the lean
peer; the same-robot check of Drake and the Robotics Toolbox runs here, section 1, and prints that it ran).

Modules: ``bench.peers`` (Drake, Robotics Toolbox, the lean Pinocchio loop), ``bench.graph`` (the node
graph against a minimal rclpy lockstep ceiling, py-spy per node), ``bench.realtime``,
``bench.model_overhead``, ``bench.scaling``, ``bench.bag_writer`` (rpr_interfaces.bag's writer against mcap's).
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
DISTRIBUTIONS = ("pin", "numpy", "drake", "roboticstoolbox-python", "spatialmath-python", "py-spy",
                 "ros-jazzy-rclpy", "ros-jazzy-rmw-fastrtps-cpp", "mcap")


def loadavg() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def machine_info() -> dict[str, Any]:
    """What the numbers depend on: CPU, cores, memory, OS, Python, package versions, commit, load."""
    from importlib.metadata import PackageNotFoundError, version

    cpu = platform.processor() or ""
    mhz = None
    try:
        text = Path("/proc/cpuinfo").read_text()
        for line in text.splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and not cpu.strip():
                cpu = value.strip()
            if key.strip() == "model name":
                cpu = value.strip()
            if key.strip() == "cpu MHz" and mhz is None:
                mhz = float(value)
    except OSError:
        pass
    mem_gib = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem_gib = round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    versions = {}
    for dist in DISTRIBUTIONS:
        try:
            versions[dist] = version(dist)
        except PackageNotFoundError:
            versions[dist] = None
    os_name = ""
    try:
        for line in Path("/etc/os-release").read_text().splitlines():
            if line.startswith("PRETTY_NAME="):
                os_name = line.split("=", 1)[1].strip('"')
    except OSError:
        pass
    commit = None
    try:
        commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=5).stdout.strip() or None
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        if commit and dirty:
            commit += " (with uncommitted changes)"
    except (OSError, subprocess.TimeoutExpired):
        pass
    return {"cpu": cpu, "cpu_mhz": mhz, "cores": os.cpu_count(), "memory_gib": mem_gib,
            "os": os_name, "kernel": platform.release(), "python": platform.python_version(),
            "executable": sys.executable, "versions": versions,
            "rmw": os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"),
            "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"), "commit": commit, "loadavg_start": loadavg()}


def bag_completeness(bag: Path, summaries: dict[str, Any]) -> tuple[dict[str, int], dict[str, int],
                                                                     dict[str, tuple[int, int]]]:
    """(messages per topic in the bag's metadata, messages per topic the nodes say they published,
    topic -> (published, recorded) for every topic where they differ)."""
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: int(t["message_count"]) for t in meta["topics_with_message_count"]}
    published: dict[str, int] = {}
    for s in summaries.values():
        for topic, n in s.get("published", {}).items():
            published[topic] = published.get(topic, 0) + n
    missing = {t: (n, counts.get(t, 0)) for t, n in published.items() if counts.get(t, 0) != n}
    return counts, published, missing


def scenario_copy(sc, workdir: Path, suffix: str, **overrides):
    """The scenario ``sc`` with top-level keys overridden, as a YAML file in workdir, loaded again."""
    import yaml

    from rpr_sim.tools.scenario import load_scenario

    data = yaml.safe_load(Path(sc.file).read_text())
    data.update(overrides)
    workdir.mkdir(parents=True, exist_ok=True)
    path = workdir / f"{sc.name}_{suffix}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return load_scenario(path)


def machine_line(info: dict[str, Any]) -> str:
    v = info["versions"]
    parts = [f"{info['cpu']} ({info['cores']} cores, {info['memory_gib']} GiB)", info["os"], f"Linux {info['kernel']}",
             f"Python {info['python']}", f"pin {v.get('pin')}", f"numpy {v.get('numpy')}",
             f"drake {v.get('drake') or 'not installed'}", f"rtb {v.get('roboticstoolbox-python') or 'not installed'}",
             f"rclpy {v.get('ros-jazzy-rclpy')} ({info['rmw']})", f"commit {info['commit']}"]
    return ", ".join(p for p in parts if p)
