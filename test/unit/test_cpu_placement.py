"""rpr-run's CPU placement rule (rpr_sim.runner.cpu_placement): no processes needed."""

from __future__ import annotations

import pytest

from rpr_sim.config import ConfigError
from rpr_sim.runner import NodeSpec, cpu_placement

NODES = [NodeSpec(name, exe, {}) for name, exe in (("trajectory", "trajectory"), ("environment", "environment"),
                                                    ("force_control", "force_control"), ("recorder", "recorder"),
                                                    ("plant", "plant"))]


@pytest.mark.parametrize("cpus, control, recorder", [([0, 1], [1], [0]), ([2, 5, 7, 9], [9], [2, 5, 7])])
def test_auto_lockstep_puts_the_control_loop_on_the_last_cpu_and_the_recorder_on_the_others(cpus, control, recorder):
    placement = cpu_placement(NODES, "lockstep", "auto", cpus=cpus)
    assert placement == {n.name: recorder if n.exe == "recorder" else control for n in NODES}


@pytest.mark.parametrize("mode, policy, cpus", [("realtime", "auto", [0, 1]), ("lockstep", "off", [0, 1]),
                                                ("lockstep", "auto", [3])])
def test_nothing_is_placed_in_realtime_with_off_or_on_one_cpu(mode, policy, cpus):
    assert cpu_placement(NODES, mode, policy, cpus=cpus) == {}


def test_an_unknown_policy_is_refused_by_name():
    with pytest.raises(ConfigError, match="--cpu-affinity: expected one of auto, off, got 'fast'"):
        cpu_placement(NODES, "lockstep", "fast", cpus=[0, 1])
