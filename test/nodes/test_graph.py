"""The whole graph through rpr-run's machinery (rpr_sim.tools.runner.run_scenario): lockstep determinism,
the node graph against core_loop, the bag read back by rosbags and by mcap's ROS 2 decoder, and no
message lost at 1 kHz over 10 s of sim time."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from faultkit import fifo_permitted, placed, raw_messages, refuse_sched_fifo, run_tool

from rpr_interfaces import topics as T
from rpr_sim.tools.report import load_run
from rpr_sim.tools.runner import run_scenario

DEMO_SECONDS = 2.0  # 2000 lockstep steps: about 5 s of wall time per graph run on this machine


def metadata(bag: Path) -> dict[str, Any]:
    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def metadata_counts(bag: Path) -> dict[str, int]:
    """Message counts of the topics that hold messages (e.g. /controller/diagnostics stays empty in a clean run)."""
    return {t["topic_metadata"]["name"]: t["message_count"] for t in metadata(bag)["topics_with_message_count"]
            if t["message_count"]}


def plain(obj: Any) -> Any:
    """A decoded message (mcap_ros2 or rosbags) as nested lists/dicts of Python scalars."""
    if isinstance(obj, float):
        return "nan" if math.isnan(obj) else obj
    if isinstance(obj, str | int | bool) or obj is None:
        return obj
    if isinstance(obj, bytes | bytearray):
        return list(obj)
    if isinstance(obj, np.ndarray):
        return [plain(x) for x in obj.tolist()]
    if isinstance(obj, list | tuple):
        return [plain(x) for x in obj]
    slots = getattr(type(obj), "__slots__", None)
    if slots:
        return {s: plain(getattr(obj, s)) for s in slots if not s.startswith("_")}
    if hasattr(obj, "__dataclass_fields__"):
        return {k: plain(getattr(obj, k)) for k in obj.__dataclass_fields__ if k != "__msgtype__"}
    if isinstance(obj, float | np.floating):
        return float(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    raise TypeError(f"cannot compare {type(obj)}")


def decoded(bag: Path) -> dict[str, list[Any]]:
    from rpr_interfaces.bag import read_bag

    return {topic: [(t, plain(m)) for t, m in msgs] for topic, msgs in read_bag(bag).items()}


@pytest.fixture(scope="module")
def demo_runs(tmp_path_factory, demo_yaml):
    """The 2 s demo twice on the node graph, once with its nodes forked (--spawn fork) and once in-process
    (core_loop)."""
    base = tmp_path_factory.mktemp("demo_runs")
    scenario = demo_yaml(base, DEMO_SECONDS)
    runs = {}
    # graph_a as rpr-run places it (--placement auto), graph_b where the scheduler puts it
    for key, in_process, placement in (("graph_a", False, "auto"), ("graph_b", False, "off"),
                                       ("in_process", True, "off")):
        out = base / key
        info = run_scenario(str(scenario), out, None, in_process, quiet=True, figures=False, placement=placement)
        runs[key] = (out, info)
    # as users type it: this process may hold DDS threads of earlier tests, which a fork must not have
    done = run_tool("rpr-run", str(scenario), "--spawn", "fork", "--no-figures", "--out", str(base / "graph_fork"))
    assert done.returncode == 0, done.stdout + done.stderr
    runs["graph_fork"] = (base / "graph_fork", json.loads((base / "graph_fork" / "run.json").read_text()))
    return runs


@pytest.mark.ros
def test_lockstep_runs_twice_give_identical_bags(demo_runs):
    (a, info_a), (b, info_b) = demo_runs["graph_a"], demo_runs["graph_b"]
    assert info_a["mode"] == info_b["mode"] == "lockstep"
    counts = metadata_counts(a / "bag")
    assert counts == metadata_counts(b / "bag")
    steps = round(DEMO_SECONDS / 0.001)
    assert counts[T.JOINT_STATES] == steps + 1
    raw_a, raw_b = raw_messages(a / "bag"), raw_messages(b / "bag")
    assert sorted(raw_a) == sorted(raw_b) == sorted(counts)
    for topic in raw_a:
        assert len(raw_a[topic]) == len(raw_b[topic]) == counts[topic], topic
        for i, (x, y) in enumerate(zip(raw_a[topic], raw_b[topic], strict=True)):
            assert x == y, f"{topic} message {i} differs (log time {x[0]} vs {y[0]})"
    dec_a, dec_b = decoded(a / "bag"), decoded(b / "bag")
    for topic in counts:
        assert dec_a[topic] == dec_b[topic], topic
    # /plant/diagnostics holds no wall-clock value in lockstep, so it is part of the comparison
    assert counts[T.PLANT_DIAGNOSTICS] == steps // 100 + 1
    keys = [kv["key"] for kv in dec_a[T.PLANT_DIAGNOSTICS][-1][1]["status"][0]["values"]]
    assert "step" in keys and not any(k.startswith("latency") or "deadline" in k for k in keys), keys


@pytest.mark.ros
def test_nodes_forked_by_rpr_run_record_the_same_messages_as_nodes_started_by_their_entry_points(demo_runs):
    (a, info_a), (f, info_f) = demo_runs["graph_a"], demo_runs["graph_fork"]
    assert (info_a["spawn"], info_f["spawn"]) == ("exec", "fork")
    assert metadata_counts(f / "bag") == metadata_counts(a / "bag")
    raw_a, raw_f = raw_messages(a / "bag"), raw_messages(f / "bag")
    assert sorted(raw_a) == sorted(raw_f)
    for topic in raw_a:  # every message, its bytes and its times
        assert raw_a[topic] == raw_f[topic], topic
    assert info_f["phases"]["start"] > 0 and set(info_f["startup"]) == set(info_a["startup"])


@pytest.mark.ros
def test_placement_auto_puts_plant_and_controller_on_one_cpu_under_sched_batch_recorder_and_trajectory_on_others(
        demo_runs):
    """What each node reports of its threads (CPUs, scheduling policies; its summary) is what rpr-run set."""
    cpus = sorted(os.sched_getaffinity(0))
    (a, info_a), (b, info_b) = demo_runs["graph_a"], demo_runs["graph_b"]
    reported = {}
    for out in (a, b):
        reported[out] = {p.stem: placed(json.loads(p.read_text())) for p in (out / "summaries").glob("*.json")}
    assert {"plant", "trajectory", "joint_pd_gravity", "recorder"} <= set(reported[a])
    unplaced = {"cpus": cpus, "policies": ["other"]}
    if len(cpus) >= 2:
        expected = {n: {"cpus": cpus[:-1], "policies": ["other"]} if n in ("recorder", "trajectory")
                    else {"cpus": cpus[-1:], "policies": ["batch"]} for n in reported[a]}
        assert info_a["placement"] == {n: {"cpus": e["cpus"], "policy": e["policies"][0]} for n, e in expected.items()}
    else:  # one CPU: nothing to place
        expected = dict.fromkeys(reported[a], unplaced)
        assert info_a["placement"] == {}
    assert reported[a] == expected
    assert info_b["placement"] == {} and reported[b] == dict.fromkeys(reported[b], unplaced)


@pytest.mark.ros
@pytest.mark.parametrize("fifo", ["as_permitted", "refused"])
def test_placement_auto_runs_the_environment_beside_the_chain_under_sched_fifo_or_on_the_chain_where_refused(
        tmp_path, demo_yaml, monkeypatch, capsys, fifo):
    """Lockstep --placement auto with an environment node (free space run as a node): the environment on
    the other CPUs under SCHED_FIFO; where SCHED_FIFO is refused, on the chain under SCHED_BATCH, named in
    a warning. Either way the bag is core_loop's, message for message."""
    import rpr_sim.tools.runner as runner

    cpus = sorted(os.sched_getaffinity(0))
    permitted = fifo_permitted() and fifo == "as_permitted"
    if fifo == "refused":
        refuse_sched_fifo(monkeypatch)
    scenario = demo_yaml(tmp_path, 0.5, name="demo_env_node", environment={"type": "none", "node": True})
    info = run_scenario(str(scenario), tmp_path / "graph", None, False, quiet=True, figures=False)
    summaries = {p.stem: json.loads(p.read_text()) for p in (tmp_path / "graph" / "summaries").glob("*.json")}
    reported = {n: placed(s) for n, s in summaries.items()}
    assert sorted(reported) == ["environment", "joint_pd_gravity", "plant", "recorder", "trajectory"]
    refused = info.get("placement_refused", {})
    if len(cpus) < 2:
        assert info["placement"] == {} and not refused
    elif permitted:
        # lockstep: the whole environment process under SCHED_FIFO (RPR_ARM_FIFO_SCOPE=process), the
        # progress watchdog armed above it, and it did not fire
        assert reported["environment"] == {"cpus": cpus[:-1], "policies": ["fifo"]}, reported
        rt = summaries["environment"]["realtime"]
        assert rt["fifo"] and rt["scope"] == "process" and rt["fallbacks"] == 0 and rt["demoted_threads"] == 0, rt
        assert info["placement"]["environment"] == {"cpus": cpus[:-1], "policy": "fifo",
                                                    "priority": runner.REALTIME_PRIORITY["environment"],
                                                    "fallback": "batch", "fallback_cpus": cpus[-1:]}
        assert not refused
    else:
        assert reported["environment"] == {"cpus": cpus[-1:], "policies": ["batch"]}, reported
        assert sorted(refused) == ["environment"], refused
        assert f"runs under SCHED_BATCH on CPU {cpus[-1]} instead" in refused["environment"], refused
        assert "rpr-run: warning: cannot place environment" in capsys.readouterr().err
    if len(cpus) >= 2:
        for n in ("plant", "joint_pd_gravity"):
            assert reported[n] == {"cpus": cpus[-1:], "policies": ["batch"]}, reported
    inproc = run_scenario(str(scenario), tmp_path / "in_process", None, True, quiet=True, figures=False)
    assert inproc["mode"] == "in-process"
    counts = metadata_counts(tmp_path / "graph" / "bag")
    assert counts == metadata_counts(tmp_path / "in_process" / "bag")
    assert counts[T.CONTACT_WRENCH] == counts[T.JOINT_STATES] == 501
    graph, core = raw_messages(tmp_path / "graph" / "bag"), raw_messages(tmp_path / "in_process" / "bag")
    for topic in (T.JOINT_STATES, T.CONTACT_WRENCH, T.EE_WRENCH, T.EFFORT_COMMAND):
        assert [m[2] for m in graph[topic]] == [m[2] for m in core[topic]], topic


@pytest.mark.ros
def test_node_graph_matches_core_loop_on_every_joint_and_step(demo_runs):
    (graph, _), (inproc, info) = demo_runs["graph_a"], demo_runs["in_process"]
    assert info["mode"] == "in-process"
    assert metadata_counts(graph / "bag") == metadata_counts(inproc / "bag")
    g, c = load_run(graph / "bag"), load_run(inproc / "bag")
    steps = round(DEMO_SECONDS / 0.001)
    assert g.q.shape == c.q.shape == (steps + 1, 3)
    np.testing.assert_array_equal(g.t, c.t)
    for name in ("q", "qd", "effort", "command", "joint_ref"):
        x, y = getattr(g, name), getattr(c, name)
        assert x is not None and y is not None, name
        assert x.shape == y.shape, name
        # the last step has no command (the run ends there): compare where both have one
        both = ~(np.isnan(x) | np.isnan(y))
        assert np.array_equal(np.isnan(x), np.isnan(y)), f"{name}: different steps are missing"
        assert both.any(axis=1).sum() >= steps, name
        err = np.max(np.abs(x[both] - y[both]))
        assert err <= 1e-12, f"{name} differs by {err:g}"
    # the arm moved (a trivial run would match trivially)
    assert np.ptp(g.q[:, 0]) > 0.1


@pytest.mark.ros
def test_node_graph_bag_equals_the_core_loop_bag_message_for_message(demo_runs):
    """core_loop writes "the same topics and message contents as the recorder would": every topic,
    every message, decoded, at the same log time."""
    graph, inproc = decoded(demo_runs["graph_a"][0] / "bag"), decoded(demo_runs["in_process"][0] / "bag")
    assert sorted(graph) == sorted(inproc)
    for topic in graph:
        assert len(graph[topic]) == len(inproc[topic]), topic
        for i, (x, y) in enumerate(zip(graph[topic], inproc[topic], strict=True)):
            assert x == y, f"{topic} message {i}: graph {str(x)[:300]} != core_loop {str(y)[:300]}"


@pytest.mark.ros
def test_bag_reads_back_with_rosbags(demo_runs):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    bag = demo_runs["graph_a"][0] / "bag"
    meta = metadata(bag)
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    store = get_typestore(Stores.ROS2_JAZZY)
    counts: dict[str, int] = {}
    with Reader(bag) as reader:
        for conn in reader.connections:
            assert conn.msgtype == T.TOPICS[conn.topic].type, conn.topic
            assert conn.ext.serialization_format == "cdr"
        for conn, timestamp, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            stamp = getattr(msg, "header", None)
            if stamp is not None:
                assert stamp.stamp.sec * 1_000_000_000 + stamp.stamp.nanosec == timestamp, conn.topic
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
        assert reader.message_count == meta["message_count"] == sum(counts.values())
    assert counts == metadata_counts(bag)


@pytest.mark.ros
def test_bag_reads_back_with_the_mcap_ros2_decoder(demo_runs):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = demo_runs["graph_a"][0] / "bag"
    (mcap_file,) = [bag / p for p in metadata(bag)["relative_file_paths"]]
    counts: dict[str, int] = {}
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None, "the bag was not closed (no summary section)"
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg" and schema.data
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert summary.schemas[channel.schema_id].name == T.TOPICS[channel.topic].type
        for _schema, channel, _message, msg in reader.iter_decoded_messages():
            assert msg is not None
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        stats = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items() if n}
    assert counts == metadata_counts(bag) == stats


@pytest.mark.ros
def test_no_message_lost_at_1khz_over_10_s(tmp_path, demo_yaml):
    scenario = demo_yaml(tmp_path, 10.0, name="demo_10s")
    out = tmp_path / "run"
    info = run_scenario(str(scenario), out, None, False, quiet=True, figures=False)
    assert info["mode"] == "lockstep" and all(c == 0 for c in info["exit_codes"].values()), info["exit_codes"]
    steps = 10_000  # 10 s at dt = 1 ms
    bag = out / "bag"
    in_meta = metadata_counts(bag)
    in_file = {t: len(m) for t, m in raw_messages(bag).items()}
    assert in_file == in_meta, "metadata.yaml disagrees with the messages in the .mcap file"
    summaries = {p.stem: json.loads(p.read_text()) for p in (out / "summaries").glob("*.json")}
    assert {"plant", "trajectory", "joint_pd_gravity", "recorder"} <= set(summaries)
    published: dict[str, tuple[str, int]] = {}
    for node, s in summaries.items():
        assert s["exit_code"] == 0, node
        for topic, n in s.get("published", {}).items():
            assert topic not in published, f"{topic} reported by {published[topic][0]} and {node}"
            published[topic] = (node, n)
    for topic, count in sorted(in_meta.items()):
        assert topic in published, f"no node reports how many {topic} messages it published"
        node, n = published[topic]
        assert count == n, f"{topic}: {node} published {n}, the bag holds {count}"
    received = summaries["recorder"]["received"]
    for topic, n in received.items():
        assert in_meta.get(topic, 0) == n, topic
    # and the counts are the ones lockstep implies: one per step on each stream
    for topic in (T.CLOCK, T.JOINT_STATES, T.EE_POSE, T.EE_TWIST, T.EE_WRENCH, T.JOINT_REFERENCE):
        assert in_meta[topic] == steps + 1, topic
    for topic in (T.EFFORT_COMMAND, T.CONTROLLER_STATE):
        assert in_meta[topic] in (steps, steps + 1), topic  # the plant is done at step N; a last answer may follow
    assert summaries["plant"]["steps"] == steps
    # the recorder closed once it held what the producers said they published (expected_counts.json)
    assert summaries["recorder"]["drain"]["by"] == "expected_counts"
    assert json.loads((out / "expected_counts.json").read_text()) == {
        t: n for t, (node, n) in published.items() if node != "recorder"}
    # and the run says where its time went (the report: metrics.json without figures)
    phases = info["phases"]
    assert all(phases[p] > 0 for p in ("start", "stepping", "stop", "report"))
    assert sum(phases[p] for p in ("start", "stepping", "stop", "report")) == pytest.approx(phases["total"])
    assert phases["detail"]["stop.recorder_exited"] >= phases["detail"]["stop.producers_exited"]
    assert json.loads((out / "run.json").read_text())["phases"] == phases
    # every input of the lockstep loop came in its publisher's fixed layout, and was read by the fast path
    assert summaries["plant"]["fixed_layout_reads"] == {T.EFFORT_COMMAND: in_meta[T.EFFORT_COMMAND]}
    assert summaries["joint_pd_gravity"]["fixed_layout_reads"] == {
        T.JOINT_STATES: in_meta[T.JOINT_STATES], T.JOINT_REFERENCE: in_meta[T.JOINT_REFERENCE]}
    # every answered step was completed by its state or by its reference (the lookahead makes the first usual)
    completed = summaries["joint_pd_gravity"]["completed_by"]
    assert set(completed) <= {"state", "joint"} and sum(completed.values()) == in_meta[T.EFFORT_COMMAND]
