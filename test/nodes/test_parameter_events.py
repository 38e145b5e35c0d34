"""Every gain change is on record (issue 18, item 7).

In-process: the recorder's rule for /parameter_events. Events that only declare parameters, and buffers
that are no ParameterEvent, leave the bag byte for byte the bag of a recorder that got nothing; the first
change puts the topic in the bag (rcl_interfaces/msg/ParameterEvent, rclpy's parameter-events QoS) with
the declarations held so far and every event after it, which rosbags reads.

On the node graph (lockstep): a valid change of the running controller's KP is in the bag with the
controller's name, the parameter, its new value and a sim-time stamp inside the run; a refused change is
not; rpr-report, given the run's folder, lists the change with the value before it."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
import yaml

from rpr_interfaces import topics as T
from rpr_interfaces import wire as W
from rpr_sim.tools.cli import EXIT_OK

pytestmark = pytest.mark.ros

S = 1_000_000_000
EVENT = "rcl_interfaces/msg/ParameterEvent"


def encoded(stamp_ns: int, node: str, new=(), changed=()) -> bytes:
    def params(items):
        return [{"name": n, "value": {"type": 3, "double_value": v}} for n, v in items]

    return W.encode(EVENT, {"stamp": stamp_ns, "node": node, "new_parameters": params(new),
                            "changed_parameters": params(changed)})


MALFORMED = [b"", b"\x00\x01\x00\x00", encoded(0, "/x", changed=[("a", 1.0)])[:21],
             b"\x00\x01\x00\x00" + b"\xff" * 40]


def record(bag: Path, domain_id: int, feed, *args: str) -> dict:
    """A RecorderNode built in-process (no start: nothing subscribed), fed by ``feed(node)``, then closed."""
    import rclpy

    from rpr_sim.nodes.recorder import RecorderNode

    rclpy.init(args=["--ros-args", "-p", f"bag_dir:={bag}", *args], domain_id=domain_id)
    try:
        node = RecorderNode()
        try:
            feed(node)
            node.finish()
            return dict(node.summary)
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown()


def files(bag: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(bag.iterdir())}


def rosbags_messages(bag: Path, topic: str) -> list[tuple[int, object]]:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        assert [c.msgtype for c in conns] == [EVENT] if conns else True
        return [(t, store.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages(connections=conns)] \
            if conns else []


def metadata_topic(bag: Path, name: str) -> dict | None:
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return next((t for t in meta["topics_with_message_count"] if t["topic_metadata"]["name"] == name), None)


def test_declarations_and_malformed_buffers_leave_the_bag_unchanged(tmp_path, domain_id):
    def declare_and_garble(node):
        for k in range(3):
            node.on_parameter_event(encoded(0, f"/node{k}", new=[("gain", float(k))]))
        for data in MALFORMED:
            node.on_parameter_event(data)

    nothing = record(tmp_path / "a" / "bag", domain_id, lambda node: None)
    summary = record(tmp_path / "b" / "bag", domain_id, declare_and_garble)
    assert files(tmp_path / "a" / "bag") == files(tmp_path / "b" / "bag")
    assert metadata_topic(tmp_path / "b" / "bag", T.PARAMETER_EVENTS) is None
    assert summary["parameter_events_refused"] == len(MALFORMED) and summary["parameter_events_changes"] == 0
    assert summary["received"] == nothing["received"] == {}


def test_the_first_change_puts_the_topic_in_the_bag_with_the_declarations_before_it(tmp_path, domain_id):
    def run(node):
        node.on_parameter_event(encoded(0, "/plant", new=[("dt", 0.001)]))
        node.on_parameter_event(MALFORMED[2])
        node.last_stamp = 2 * S  # the recorder's newest sim time (from /clock)
        node.on_parameter_event(encoded(2 * S - 1, "/joint_pd_gravity", changed=[("KP", 5.0)]))
        node.last_stamp = 3 * S
        node.on_parameter_event(encoded(3 * S, "/late", new=[("x", 1.0)]))

    bag = tmp_path / "bag"
    summary = record(bag, domain_id, run)
    topic = metadata_topic(bag, T.PARAMETER_EVENTS)
    assert topic["message_count"] == 3 == summary["received"][T.PARAMETER_EVENTS]
    assert topic["topic_metadata"]["type"] == EVENT and topic["topic_metadata"]["serialization_format"] == "cdr"
    (qos,) = topic["topic_metadata"]["offered_qos_profiles"]
    assert (qos["reliability"], qos["durability"], qos["history"], qos["depth"]) == \
        ("reliable", "volatile", "keep_last", 1000)  # rclpy's qos_profile_parameter_events
    msgs = rosbags_messages(bag, T.PARAMETER_EVENTS)
    assert [(t, m.node) for t, m in msgs] == [(0, "/plant"), (2 * S, "/joint_pd_gravity"), (3 * S, "/late")]
    change = msgs[1][1]
    assert [(p.name, p.value.double_value) for p in change.changed_parameters] == [("KP", 5.0)]
    assert (change.stamp.sec, change.stamp.nanosec) == (1, S - 1)  # the changing node's own stamp, kept
    assert summary["parameter_events_changes"] == 1 and summary["parameter_events_refused"] == 1


def _wait_step(ros, diags, step: int) -> None:
    def at() -> int:
        return int({kv.key: kv.value for kv in diags[-1].status[0].values}["step"]) if diags else -1

    ros.wait_for(ros.condition(f"step {step}", lambda: at() >= step), timeout=120.0)


def test_a_gain_change_of_the_running_controller_is_in_the_bag_and_the_report(ros, demo_yaml):
    from test_runtime_gains import _get, _set

    from rpr_sim.tools.runner import find_executable, graph_spec
    from rpr_sim.tools.scenario import load_scenario

    duration = 6.0
    sc = load_scenario(demo_yaml(ros.dir, duration))
    specs = graph_spec(sc, ros.dir, "lockstep")
    diags = ros.subscribe(T.PLANT_DIAGNOSTICS)
    procs = {}
    for n in specs:
        ready = [ros.status_is("running"), ros.got(T.PLANT_DIAGNOSTICS)] if n.name == "plant" else None
        procs[n.name] = ros.launch(n.exe, n.params, name=n.name, ready=ready)
    scheme = sc.scheme
    before = [float(v) for v in sc.controller_params["KP"]]
    _wait_step(ros, diags, 1000)  # 1 s of sim time: the change comes mid-run
    refused = _set(ros, scheme, "KP", [-1.0, 1.0, 1.0])
    assert not refused.successful and ">= 0" in refused.reason
    good = [2.0 * v for v in before]
    assert _set(ros, scheme, "KP", good).successful
    assert _get(ros, scheme, "KP") == good
    ros.wait_for(ros.status_is("done"), timeout=180.0)
    assert ros.stop_all() == dict.fromkeys(procs, EXIT_OK), ros.tails()

    bag = ros.dir / "bag"
    events = rosbags_messages(bag, T.PARAMETER_EVENTS)
    changes = [(t, m) for t, m in events if m.changed_parameters or m.deleted_parameters]
    assert len(changes) == 1, [m for _, m in changes]  # the refused change is not one
    logged, change = changes[0]
    assert change.node == f"/{scheme}"
    assert [(p.name, list(p.value.double_array_value)) for p in change.changed_parameters] == [("KP", good)]
    stamp = change.stamp.sec * S + change.stamp.nanosec
    assert 1 * S <= stamp <= duration * S and 1 * S <= logged <= duration * S  # sim time, inside the run
    recorder = procs["recorder"].summary()
    assert recorder["parameter_events_changes"] == 1 and recorder["parameter_events_refused"] == 0
    assert recorder["received"][T.PARAMETER_EVENTS] == len(events) == \
        metadata_topic(bag, T.PARAMETER_EVENTS)["message_count"]
    assert f"parameter change on record: /{scheme}: KP" in procs["recorder"].output()

    out = ros.dir / "report"
    result = subprocess.run([find_executable("rpr-report"), str(ros.dir), "--out", str(out)], capture_output=True,
                            text=True, env=ros.env, timeout=300)
    assert result.returncode == EXIT_OK, result.stderr
    row = next(line for line in result.stdout.splitlines() if f"/{scheme}" in line)
    assert row.split()[:2] == [f"/{scheme}", "KP"]
    old, new = (f"[{', '.join(f'{v:g}' for v in vs)}]" for vs in (before, good))
    assert f"{old} -> {new}" in row and row.split()[-1] == "sim", row
    (listed,) = json.loads((out / "metrics.json").read_text())["parameter_changes"]
    assert (listed["node"], listed["parameter"], listed["old"], listed["new"], listed["clock"]) \
        == (f"/{scheme}", "KP", before, good, "sim")
    # the declaration is in the bag when the recorder matched the controller before it declared KP
    assert listed["old_from"] in ("declared", "params file"), listed
    assert listed["stamp_s"] == stamp / 1e9
    assert f"| /{scheme} | KP | {old} -> {new} |" in (out / "summary.md").read_text()


def test_naming_the_topic_in_topics_records_it_by_the_same_rule(tmp_path, domain_id):
    def check(node):
        assert node.topics == {T.JOINT_STATES: T.TOPICS[T.JOINT_STATES].type} and node.parameter_events

    for given in (T.PARAMETER_EVENTS, f"{T.PARAMETER_EVENTS}={EVENT}"):
        record(tmp_path / given[-5:] / "bag", domain_id, check, "-p", "parameter_events:=false",
               "-p", f"topics:=[{given}, {T.JOINT_STATES}]")
