"""A colcon build of rpr_arm into a temporary directory, then an entry point resolved the way
`ros2 run rpr_arm <exe>` does it: the ament index prefix + lib/rpr_arm/<exe>."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SOURCE = Path(__file__).resolve().parents[2]
IGNORE = shutil.ignore_patterns(".venv", ".git", "runs", "build", "install", "log", "__pycache__", "*.egg-info",
                                ".pytest_cache", ".ruff_cache")


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory) -> Path:
    ws = tmp_path_factory.mktemp("colcon_ws")
    shutil.copytree(SOURCE, ws / "src" / "rpr_arm", ignore=IGNORE)
    colcon = Path(sys.executable).parent / "colcon"
    assert colcon.exists(), "colcon-common-extensions is not installed in the venv"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AMENT_", "COLCON_"))}
    proc = subprocess.run([str(colcon), "--log-base", str(ws / "log"), "build", "--base-paths", str(ws / "src"),
                           "--build-base", str(ws / "build"), "--install-base", str(ws / "install")],
                          cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"colcon build failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return ws / "install"


def ros2_run_env(install: Path) -> dict[str, str]:
    """What `. install/setup.bash` sets for an ament_python package: the ament prefix and PYTHONPATH."""
    prefix = install / "rpr_arm"
    site = next(prefix.glob("lib/python3*/site-packages"))
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(prefix), sys.prefix])
    env["PYTHONPATH"] = str(site)
    return env


def ros2_run_path(install: Path, exe: str, env: dict[str, str]) -> Path:
    """ros2 run's lookup: ament_index_python.get_package_prefix(pkg) / lib / pkg / exe."""
    code = "from ament_index_python.packages import get_package_prefix as p; print(p('rpr_arm'))"
    prefix = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return Path(prefix.stdout.strip()) / "lib" / "rpr_arm" / exe


@pytest.mark.slow
def test_colcon_build_installs_entry_points_config_and_index(colcon_install: Path) -> None:
    prefix = colcon_install / "rpr_arm"
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "rpr_arm").exists()
    assert (prefix / "share" / "rpr_arm" / "package.xml").exists()
    assert (prefix / "share" / "rpr_arm" / "config" / "robots" / "rpr.yaml").exists()
    assert (prefix / "share" / "rpr_arm" / "config" / "scenarios" / "demo.yaml").exists()
    for exe in ("plant", "environment", "trajectory", "recorder", "joint_pd_gravity", "rpr-run"):
        assert (prefix / "lib" / "rpr_arm" / exe).exists(), f"lib/rpr_arm/{exe} missing"


@pytest.mark.slow
@pytest.mark.parametrize("exe", ["plant", "joint_inverse_dynamics"])
def test_ros2_run_resolves_and_runs_help(colcon_install: Path, exe: str, tmp_path: Path) -> None:
    env = ros2_run_env(colcon_install)
    path = ros2_run_path(colcon_install, exe, env)
    assert path.is_relative_to(colcon_install), path
    proc = subprocess.run([str(path), "--help"], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert f"ros2 run rpr_arm {exe}" in proc.stdout
    assert "parameters:" in proc.stdout


@pytest.mark.slow
def test_installed_package_finds_its_config_through_the_ament_index(colcon_install: Path, tmp_path: Path) -> None:
    env = ros2_run_env(colcon_install)
    code = ("import rpr_sim, rpr_sim.model.config as c; from rpr_sim.model import load_robot; "
            "print(rpr_sim.__file__); print(c.config_dir()); print(load_robot('rpr').nq)")
    proc = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    module, config, nq = proc.stdout.split()
    assert Path(module).is_relative_to(colcon_install), "imported the source tree, not the colcon install"
    assert Path(config) == colcon_install / "rpr_arm" / "share" / "rpr_arm" / "config"
    assert nq == "3"


@pytest.mark.slow
def test_pip_installed_package_finds_its_config(tmp_path: Path) -> None:
    """`pip install .` puts config/ under <prefix>/share/rpr_arm/config; the code must find it there."""
    prefix = tmp_path / "prefix"
    src = tmp_path / "src"
    shutil.copytree(SOURCE, src, ignore=IGNORE)
    # --ignore-installed: never uninstall the venv's own (editable) rpr_arm while installing elsewhere
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                           "--ignore-installed", "--prefix", str(prefix), str(src)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    site = next(prefix.glob("lib/python3*/site-packages"))
    env = {k: v for k, v in os.environ.items() if not k.startswith("AMENT_")}
    env["PYTHONPATH"] = str(site)
    code = "import rpr_sim, rpr_sim.model.config as c; print(rpr_sim.__file__); print(c.config_dir())"
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    module, config = out.stdout.split()
    assert Path(module).is_relative_to(prefix)
    assert Path(config) == prefix / "share" / "rpr_arm" / "config"
