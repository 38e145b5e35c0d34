"""rpr-run's --placement rule (rpr_sim.tools.runner.placement_of): no processes needed."""

from __future__ import annotations

import pytest

from rpr_sim.model.config import ConfigError
from rpr_sim.tools.runner import REALTIME_PRIORITY, NodeSpec, Placement, placement_of

NODES = [NodeSpec(name, exe, {}) for name, exe in (("trajectory", "trajectory"), ("environment", "environment"),
                                                    ("force_control", "force_control"), ("recorder", "recorder"),
                                                    ("plant", "plant"))]


@pytest.mark.parametrize("policy, batch", [("auto", True), ("pin", False)])
@pytest.mark.parametrize("cpus, chain, beside", [([0, 1], (1,), (0,)), ([2, 5, 7, 9], (9,), (2, 5, 7))])
def test_lockstep_puts_the_chain_on_the_last_cpu_and_the_recorder_and_trajectory_on_the_others(policy, batch, cpus,
                                                                                             chain, beside):
    where = placement_of(NODES, "lockstep", policy, cpus=cpus)
    chained = Placement(chain, "batch" if batch else "other")
    # auto: the environment beside the chain under SCHED_FIFO, falling back to the chain under SCHED_BATCH
    environment = Placement(beside, "fifo", REALTIME_PRIORITY["environment"], "batch", chain) if batch else chained
    assert where == {"plant": chained, "force_control": chained, "environment": environment,
                     "recorder": Placement(beside), "trajectory": Placement(beside)}
    assert where["plant"].as_dict() == {"cpus": list(chain), "policy": "batch" if batch else "other"}
    if batch:
        assert where["environment"].as_dict() == {"cpus": list(beside), "policy": "fifo", "fallback": "batch",
                                                  "priority": REALTIME_PRIORITY["environment"],
                                                  "fallback_cpus": list(chain)}
        assert where["environment"].fallback_placement() == chained
    assert where["plant"].fallback_placement() is None


@pytest.mark.parametrize("mode, policy, cpus", [("realtime", "pin", [0, 1]), ("realtime", "off", [0, 1]),
                                                ("lockstep", "off", [0, 1]), ("lockstep", "auto", [3])])
def test_nothing_is_placed_with_off_with_pin_in_realtime_or_in_lockstep_on_one_cpu(mode, policy, cpus):
    assert placement_of(NODES, mode, policy, cpus=cpus) == {}


@pytest.mark.parametrize("cpus, chain, beside", [([0, 1], (1,), (0,)), ([2, 5, 7, 9], (9,), (2, 5, 7))])
def test_realtime_with_a_recorder_runs_the_chain_under_sched_fifo_on_the_last_cpu_beside_the_recorder(cpus, chain,
                                                                                                   beside):
    assert any(n.exe == "recorder" for n in NODES)
    where = placement_of(NODES, "realtime", "auto", cpus=cpus)
    fifo = {name: Placement(chain, "fifo", REALTIME_PRIORITY[role], "batch")
            for name, role in (("plant", "plant"), ("force_control", "controller"))}
    # the environment beside the chain under SCHED_FIFO, falling back to the chain's CPU under SCHED_BATCH
    environment = Placement(beside, "fifo", REALTIME_PRIORITY["environment"], "batch", chain)
    assert where == {**fifo, "environment": environment, "recorder": Placement(beside),
                     "trajectory": Placement(beside)}
    assert where["environment"].fallback_placement() == Placement(chain, "batch")
    assert where["plant"].as_dict() == {"cpus": list(chain), "policy": "fifo", "priority": REALTIME_PRIORITY["plant"],
                                        "fallback": "batch"}
    assert where["plant"].fallback_placement() == Placement(chain, "batch")  # on the same CPU
    assert placement_of(NODES, "realtime", "auto", cpus=[3]) == {}  # one CPU: nothing to keep apart


@pytest.mark.parametrize("cpus", [[0, 1], [3]])
def test_realtime_auto_without_a_recorder_runs_the_control_loop_under_sched_fifo_plant_first_on_every_cpu(cpus):
    loop = [n for n in NODES if n.exe != "recorder"]
    where = placement_of(loop, "realtime", "auto", cpus=cpus)
    assert sorted(where) == ["environment", "force_control", "plant", "trajectory"]
    assert {p.cpus for p in where.values()} == {tuple(cpus)}  # not pinned: realtime needs every core
    assert {p.policy for p in where.values()} == {"fifo"}
    prio = {name: p.priority for name, p in where.items()}
    assert prio == {"plant": REALTIME_PRIORITY["plant"], "force_control": REALTIME_PRIORITY["controller"],
                    "environment": REALTIME_PRIORITY["environment"], "trajectory": REALTIME_PRIORITY["trajectory"]}
    assert prio["plant"] > prio["force_control"] > max(prio["environment"], prio["trajectory"]) > 0
    assert where["plant"].as_dict() == {"cpus": cpus, "policy": "fifo", "priority": REALTIME_PRIORITY["plant"]}
    assert placement_of(loop, "realtime", "pin", cpus=cpus) == {}


def test_an_unknown_policy_is_refused_by_name():
    with pytest.raises(ConfigError, match="--placement: expected one of auto, pin, off, got 'fast'"):
        placement_of(NODES, "lockstep", "fast", cpus=[0, 1])
