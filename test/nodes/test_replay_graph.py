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


def test_a_run_whose_gain_changed_mid_run_replays_bit_for_bit(ros, demo_yaml):
    """A real graph run (demo, joint_pd_gravity, 10 s) with KP doubled at about 1 s: the bag holds the change and
    the params file the start values; the replay applies the change where the node did."""
    from test_parameter_events import _wait_step
    from test_runtime_gains import _set

    from rpr_interfaces.process import EXIT_OK
    from rpr_sim.tools.runner import graph_spec
    from rpr_sim.tools.scenario import load_scenario

    sc = load_scenario(demo_yaml(ros.dir, 10.0))  # long enough that the change lands mid-run on a fast machine
    diags = ros.subscribe(T.PLANT_DIAGNOSTICS)
    procs = {}
    for n in graph_spec(sc, ros.dir, "lockstep"):
        ready = [ros.status_is("running"), ros.got(T.PLANT_DIAGNOSTICS)] if n.name == "plant" else None
        procs[n.name] = ros.launch(n.exe, n.params, name=n.name, ready=ready)
    _wait_step(ros, diags, 1000)
    doubled = [2.0 * float(v) for v in sc.controller_params["KP"]]
    assert _set(ros, sc.scheme, "KP", doubled).successful
    ros.wait_for(ros.status_is("done"), timeout=180.0)
    assert ros.stop_all() == dict.fromkeys(procs, EXIT_OK), ros.tails()

    result = R.replay(ros.dir / "bag", ros.dir / "replay", in_process=True, figure=False)
    assert [c[1:] for c in result["changes"]] == [["KP", doubled]]
    assert "params" in result["source"] and T.PARAMETER_EVENTS in result["source"]
    assert result["comparison"]["identical"], result["comparison"]
    # without the change, the commands differ from the first step after it
    kept = R.replay(ros.dir / "bag", ros.dir / "kept", overrides={"KP": sc.controller_params["KP"]},
                    in_process=True, figure=False)
    first = min(j["first_difference_step"] for j in kept["comparison"]["joints"] if not j["identical"])
    assert first * sc.period * 1e9 > result["changes"][0][0]
