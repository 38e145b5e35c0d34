"""The core layer never imports rclpy: every control law and core module is usable without ROS."""

from __future__ import annotations

import subprocess
import sys

import pytest

CORE = ["rpr_sim.model", "rpr_sim.integrate", "rpr_sim.contact", "rpr_sim.trajectories", "rpr_sim.plant",
        "rpr_sim.core_loop", "rpr_sim.bag", "rpr_sim.scenario", "rpr_sim.config", "rpr_interfaces.topics",
        "rpr_controllers.base", "rpr_controllers.joint_pd_gravity", "rpr_controllers.joint_inverse_dynamics",
        "rpr_controllers.adaptive", "rpr_controllers.op_pd_gravity", "rpr_controllers.op_inverse_dynamics",
        "rpr_controllers.compliance", "rpr_controllers.force_control", "rpr_controllers.parallel_force_position",
        "rpr_controllers.admittance", "rpr_sim.experiments"]


@pytest.mark.parametrize("module", CORE)
def test_core_module_does_not_import_rclpy(module: str) -> None:
    code = f"import sys, {module}; print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False", f"importing {module} imported rclpy"


def test_an_in_process_run_does_not_import_rclpy(tmp_path) -> None:
    code = ("import sys; from rpr_sim.scenario import load_scenario; from rpr_sim import core_loop; "
            "sc = load_scenario('demo'); sc.duration = 0.05; core_loop.run(sc, None); print('rclpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
