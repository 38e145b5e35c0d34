"""The identification excitation on the node graph: the trajectory node streams the fourier_series
reference, the controller tracks it on rpr_payload with the default sensor noise, and the bag is
core_loop's, byte for byte on the reference, the readings and the commands (1 s of the shipped
identification_excitation_payload), so rpr-identify reads the same record from either."""

from __future__ import annotations

import pytest
import yaml
from faultkit import raw_messages

from rpr_interfaces import topics as T
from rpr_sim.model.config import config_dir
from rpr_sim.tools.runner import run_scenario

SECONDS = 1.0


@pytest.mark.ros
def test_the_excitation_on_the_graph_is_core_loops(tmp_path):
    data = yaml.safe_load((config_dir() / "scenarios" / "identification_excitation_payload.yaml").read_text())
    data["duration"] = SECONDS
    path = tmp_path / "excitation_short.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    bags = {}
    for key, in_process in (("graph", False), ("in_process", True)):
        run_scenario(str(path), tmp_path / key, None, in_process, quiet=True, figures=False, placement="off")
        bags[key] = raw_messages(tmp_path / key / "bag")
    for topic in (T.JOINT_REFERENCE, T.JOINT_STATES, T.EFFORT_COMMAND):
        graph, inproc = [m[2] for m in bags["graph"][topic]], [m[2] for m in bags["in_process"][topic]]
        assert len(graph) == round(SECONDS / 0.001) + 1, topic
        assert graph == inproc, topic
