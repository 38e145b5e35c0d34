"""core_loop's bag written a block of steps at a time (rpr_sim.tools.step_recorder) is the bag written step by
step, byte for byte, for every kind of scenario: references of each kind, contact, controller markers,
plant diagnostics; and a run that fails keeps every step it recorded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rpr_interfaces import topics as T
from rpr_interfaces.bag import read_bag
from rpr_sim.tools import core_loop
from rpr_sim.tools.scenario import load_scenario
from rpr_sim.world.plant import DivergenceError, Plant

SCENARIOS = ["bench_inverse_dynamics", "op_pd_gravity", "compliance", "force_pi", "parallel_force_position",
             "admittance", "adaptive_rpr"]


def short(name: str, seconds: float = 0.6):
    sc = load_scenario(name)
    sc.duration = seconds
    return sc


def bag_files(d: Path) -> tuple[bytes, str]:
    return (d / "bag_0.mcap").read_bytes(), (d / "metadata.yaml").read_text()


@pytest.mark.parametrize("name", SCENARIOS)
def test_blocks_give_the_bag_of_step_by_step(tmp_path, name):
    sc = short(name)
    runs = {b: core_loop.run(sc, tmp_path / str(b) / "bag", block_steps=b) for b in (1, 7, 500)}
    reference = bag_files(tmp_path / "1" / "bag")
    for b in (7, 500):
        assert bag_files(tmp_path / str(b) / "bag") == reference, f"block_steps={b}"
        assert runs[b].published == runs[1].published
    counts = runs[1].published
    steps = sc.steps + 1
    assert counts[T.JOINT_STATES] == counts[T.TF] == counts[T.EFFORT_COMMAND] == steps
    assert counts[T.PLANT_DIAGNOSTICS] == -(-steps // core_loop.DIAGNOSTICS_EVERY)
    assert sum(len(v) for v in read_bag(tmp_path / "500" / "bag").values()) == sum(counts.values())


def test_block_steps_must_be_positive(tmp_path):
    with pytest.raises(ValueError, match="block_steps must be >= 1"):
        core_loop.run(short("bench_inverse_dynamics", 0.01), tmp_path / "bag", block_steps=0)
    assert not (tmp_path / "bag").exists()  # refused before anything is written


def test_a_run_that_diverges_keeps_every_step_it_recorded(tmp_path, monkeypatch):
    """The steps buffered for the next block are written when the run fails."""
    apply = Plant.apply

    def failing(self, tau, contact_wrench=None):
        if self.k == 730:
            raise DivergenceError("injected", step=self.k, q=self.q, qd=self.qd)
        apply(self, tau, contact_wrench)

    monkeypatch.setattr(Plant, "apply", failing)
    with pytest.raises(DivergenceError, match="injected"):
        core_loop.run(short("bench_inverse_dynamics", 2.0), tmp_path / "bag", block_steps=500)
    states = read_bag(tmp_path / "bag", [T.JOINT_STATES])[T.JOINT_STATES]
    assert [t for t, _ in states] == [k * 1_000_000 for k in range(731)]


def test_a_change_of_labels_mid_run_starts_a_new_block_and_keeps_the_bytes(tmp_path, monkeypatch):
    """A controller whose diagnostics change layout (other labels, more values) mid-run: the block ends
    there, and the bag is still the step-by-step one."""
    from rpr_controllers.joint_inverse_dynamics import JointInverseDynamics

    diagnostics = JointInverseDynamics.diagnostics

    def changing(self):
        labels, values = diagnostics(self)
        if self.t > 0.3:  # from 0.3 s on, one more labelled value
            return [*labels, "extra"], np.append(values, self.t)
        return labels, values

    def step_time(compute):
        def wrapped(self, t, *args):
            self.t = t
            return compute(self, t, *args)
        return wrapped

    monkeypatch.setattr(JointInverseDynamics, "diagnostics", changing)
    monkeypatch.setattr(JointInverseDynamics, "compute", step_time(JointInverseDynamics.compute))
    sc = short("bench_inverse_dynamics")
    for b in (1, 500):
        core_loop.run(sc, tmp_path / str(b) / "bag", block_steps=b)
    assert bag_files(tmp_path / "500" / "bag") == bag_files(tmp_path / "1" / "bag")
    states = read_bag(tmp_path / "500" / "bag", [T.CONTROLLER_STATE])[T.CONTROLLER_STATE]
    assert list(states[0][1].name)[-1] != "extra" and list(states[-1][1].name)[-1] == "extra"
