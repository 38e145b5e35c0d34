"""The pure layers never import rclpy: the model, the world, the laws, the codec and the in-process
loop are usable without ROS. The modules are read off the layer table (test_layers)."""

from __future__ import annotations

import subprocess
import sys

from test_layers import layer_of, module_files

ROS_ADAPTERS = {"rpr_interfaces.convert"}  # numpy <-> rclpy message objects: needs the message packages
TOOLS = ["rpr_sim.tools.core_loop", "rpr_sim.tools.plan", "rpr_sim.tools.scenario", "rpr_sim.tools.experiments",
         "rpr_sim.tools.step_recorder", "rpr_sim.tools.report", "rpr_controllers.nodes.markers", "rpr_sim.nodes.tf"]
CORE = sorted(m for m in module_files()
              if layer_of(m) in {"interfaces", "model", "laws", "world"} and m not in ROS_ADAPTERS) + TOOLS


def test_the_pure_modules_do_not_import_rclpy() -> None:
    """Each module imported alone, in order, in one fresh interpreter: the first that brings in rclpy
    is named."""
    code = ("import importlib, sys\n"
            f"for m in {CORE!r}:\n"
            "    importlib.import_module(m)\n"
            "    if 'rclpy' in sys.modules:\n"
            "        print(m); break\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"importing {out.stdout.strip()} imported rclpy"
    assert len(CORE) > 30


def test_an_in_process_run_does_not_import_rclpy(tmp_path) -> None:
    code = ("import sys; from rpr_sim.tools.scenario import load_scenario; from rpr_sim.tools import core_loop; "
            "sc = load_scenario('demo'); sc.duration = 0.05; core_loop.run(sc, None); print('rclpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
