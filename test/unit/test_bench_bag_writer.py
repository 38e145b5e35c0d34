"""bench.bag_writer runs on a tiny bag: every writer's file reads back to the source's records.

No timing (the benchmark itself is ``python -m bench --only bag``): a 0.05 s run of the bench scenario,
one repetition.
"""

from __future__ import annotations

from bench import bag_writer, scenario_copy
from rpr_sim.tools.scenario import load_scenario


def test_bag_writers_write_the_same_records(tmp_path):
    sc = scenario_copy(load_scenario("bench_inverse_dynamics"), tmp_path, "tiny", duration=0.05)
    r = bag_writer.run(sc, tmp_path / "work", repeats=1)
    assert r["messages"] > 0 and set(r["contenders"]) == set(bag_writer.CONTENDERS)
    v = r["verify"]
    for name in ("project_steps", "project_cdr", "mcap_cdr"):  # the same CDR bytes in: the same records out
        assert v[name]["all_identical"], (name, v[name])
        assert v[name]["summary_message_count"] == r["messages"]
    # from dicts, the project's encoders and mcap_ros2's agree byte for byte
    assert r["project_dict_vs_mcap_ros2_payloads_identical"] == r["messages"]
    assert v["project_dict"]["differing_topics"] == v["mcap_ros2"]["differing_topics"]
    assert set(v["project_dict"]["differing_topics"]) <= {"/controller/markers"}  # the wire's trailing padding
    for key in ("container_project_vs_mcap", "steps_project_vs_mcap", "whole_project_vs_mcap_ros2"):
        assert r["ratios"][key] > 0
