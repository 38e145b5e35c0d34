"""rpr-replay on the graph with a bag that records a gain change: the player sets it through the controller
node's set_parameters service before the first step stamped after the event, and the node's commands are
the recorded ones, bit for bit (the bag is test/unit/test_replay.py's: two replays spliced at the change)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from rpr_interfaces import topics as T
from rpr_sim.tools import replay as R

_SPEC = importlib.util.spec_from_file_location("replay_bags", Path(__file__).parents[1] / "unit" / "test_replay.py")
U = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(U)


def test_a_recorded_change_reaches_the_node_between_two_steps(tmp_path):
    bag = U.run_with_a_change(tmp_path)
    result = R.replay(bag, tmp_path / "graph", figure=False)
    assert result["mode"] == "graph" and result["changes"] == [[U.CHANGED_AT * U.PERIOD, "KP", [80.0]]]
    assert result["comparison"]["identical"], result["comparison"]
    assert result["comparison"]["messages_byte_identical"] == U.STEPS
    log = (tmp_path / "graph" / "logs" / "joint_pd_gravity.log").read_text()
    assert "parameter KP set to" in log and "80.0" in log, log
    assert (tmp_path / "graph" / "bag" / "bag_0.mcap").is_file()
    assert R.read_recording(tmp_path / "graph" / "bag", [T.EFFORT_COMMAND]).messages[T.EFFORT_COMMAND]
