"""A run on one host is closed to other hosts. Two network namespaces joined by a veth pair stand for two
hosts (conftest.two_hosts). In host a, rpr-run runs a short copy of the demo the default way (its own
domain id, every node on the loopback-only DDS profile config/dds/localhost_only.xml). In host b, a plain
rclpy node with the same domain id and ROS_STATIC_PEERS set to host a's address (the probe of the
reliability issue) subscribes to /joint_states and publishes on /effort_command for the whole run: it
sees no node and no topic of the run, receives nothing, and its publisher matches no subscriber. The run
completes (its own nodes still see each other) with the bag of an in-process run of the same scenario.

The same probe against rpr-run --multi-host receives /joint_states and its /effort_command publisher
matches the plant: what the default closes, and that the probe can see it when it is open (it does not
publish there, so the run is not disturbed).

Needs root (CAP_SYS_ADMIN, CAP_NET_ADMIN) and iproute2; skipped, with the reason, only where the machine
forbids creating network namespaces. By hand: make the namespaces as test_across_hosts.py says, then

    ip netns exec rpr_a .venv/bin/rpr-run demo --domain-id 42 &
    ip netns exec rpr_b env ROS_DOMAIN_ID=42 ROS_STATIC_PEERS=10.231.0.1 python3 <probe>
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from faultkit import free_domain, joint_arrays, metadata_counts, read_bag, tool_env

from rpr_interfaces import topics as T
from rpr_sim.model.config import DDS_PROFILES_ENV, MULTI_HOST_ENV
from rpr_sim.tools.runner import find_executable, run_scenario

SECONDS = 3.0  # of sim time: about 3.5 s of stepping, the probe runs from before the start to the end
#: the control's run is longer: the probe, started first, learns of the run's later participants only at its
#: next periodic announcement (Fast DDS: every 3 s after the first few), so it is matched 1-4 s into the run
CONTROL_SECONDS = 12.0

#: the outside node: a plain rclpy node, no rpr_arm code; prints what it saw as JSON when STOP_FILE exists
PROBE = r"""
import importlib, json, os, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy

states_type, command_type, run_nodes, publish, stop_file = sys.argv[1], sys.argv[2], sys.argv[3].split(","), \
    sys.argv[4] == "1", sys.argv[5]

def msg_type(name):
    pkg, _, cls = name.split("/")
    return getattr(importlib.import_module(pkg + ".msg"), cls)

rclpy.init()
node = rclpy.create_node("outside_probe")
received = [0]
node.create_subscription(msg_type(states_type), "/joint_states", lambda m: received.__setitem__(0, received[0] + 1),
                         QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))  # matches any writer
pub = node.create_publisher(msg_type(command_type), "/effort_command",
                            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))  # matches any reader
command = msg_type(command_type)()
matched, sent, topics, nodes, last_look = 0, 0, set(), set(), 0.0
deadline = time.monotonic() + 120.0
while not os.path.exists(stop_file) and time.monotonic() < deadline:
    if publish:
        pub.publish(command)
        sent += 1
    rclpy.spin_once(node, timeout_sec=0.005)
    matched = max(matched, pub.get_subscription_count())
    if time.monotonic() - last_look > 0.2:
        last_look = time.monotonic()
        topics |= {name for name, _ in node.get_topic_names_and_types()}
        nodes |= set(node.get_node_names())
print(json.dumps({"received": received[0], "matched": matched, "sent": sent, "topics": sorted(topics),
                  "nodes": sorted(nodes), "run_nodes_seen": sorted(set(run_nodes) & nodes)}), flush=True)
"""


def probe_run(two_hosts, tmp_path: Path, scenario: Path, *, multi_host: bool, publish: bool) -> tuple[dict, Path]:
    """rpr-run of ``scenario`` in host a (--multi-host or not), the probe in host b for the whole run.
    Returns (what the probe saw, the run's out directory)."""
    out, domain = tmp_path / "run", free_domain()
    stop_file = tmp_path / "probe.stop"
    probe_env = {k: v for k, v in os.environ.items() if k not in (DDS_PROFILES_ENV, MULTI_HOST_ENV)}
    probe_env.update({"ROS_DOMAIN_ID": str(domain), "ROS_STATIC_PEERS": two_hosts["addr_a"],
                      "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                      "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp", "PYTHONUNBUFFERED": "1"})
    probe_env.pop("ROS_LOCALHOST_ONLY", None)
    run_nodes = ["plant", "recorder", "trajectory", "joint_pd_gravity", "rpr_run"]
    probe_log = tmp_path / "probe.log"
    with open(probe_log, "w") as log:
        probe = subprocess.Popen(
            ["ip", "netns", "exec", two_hosts["b"], sys.executable, "-c", PROBE, T.TOPICS[T.JOINT_STATES].type,
             T.TOPICS[T.EFFORT_COMMAND].type, ",".join(run_nodes), "1" if publish else "0", str(stop_file)],
            stdout=subprocess.PIPE, stderr=log, stdin=subprocess.DEVNULL, env=probe_env, text=True)
    try:
        run = subprocess.run(
            ["ip", "netns", "exec", two_hosts["a"], find_executable("rpr-run"), str(scenario), "--out", str(out),
             "--no-figures", "--domain-id", str(domain), *(["--multi-host"] if multi_host else [])],
            capture_output=True, text=True, timeout=300, env=tool_env(), stdin=subprocess.DEVNULL)
        stop_file.touch()
        seen, _ = probe.communicate(timeout=60)
    finally:
        stop_file.touch()
        if probe.poll() is None:
            probe.kill()
            probe.wait(10)
    assert run.returncode == 0, run.stdout + run.stderr  # the run's own nodes found each other
    assert probe.returncode == 0, probe_log.read_text()
    return json.loads(seen.strip().splitlines()[-1]), out


def assert_bag_of_in_process_run(out: Path, scenario: Path, tmp_path: Path, seconds: float = SECONDS) -> None:
    """The run's bag is the in-process run's: the same topics and counts, joint states bit for bit."""
    ref = tmp_path / "in_process"
    run_scenario(str(scenario), ref, None, True, quiet=True, figures=False)
    got, want = metadata_counts(out / "bag"), metadata_counts(ref / "bag")
    assert got == want
    assert got[T.JOINT_STATES] == round(seconds / 0.001) + 1
    a, b = read_bag(out / "bag", [T.JOINT_STATES]), read_bag(ref / "bag", [T.JOINT_STATES])
    ja, jb = joint_arrays(a[T.JOINT_STATES]), joint_arrays(b[T.JOINT_STATES])
    for key in ("t", "q", "qd", "effort"):
        np.testing.assert_array_equal(ja[key], jb[key], err_msg=key)


@pytest.mark.ros
@pytest.mark.slow
def test_a_node_on_another_host_sees_receives_and_commands_nothing_of_a_default_run(two_hosts, tmp_path, demo_yaml):
    scenario = demo_yaml(tmp_path, SECONDS, name="outside_host")
    seen, out = probe_run(two_hosts, tmp_path, scenario, multi_host=False, publish=True)
    print(f"\noutside probe against a default run: {seen}")
    assert seen["sent"] > 100, seen  # it did publish on /effort_command throughout
    assert seen["run_nodes_seen"] == [], seen
    run_topics = set(T.TOPICS) - {T.JOINT_STATES, T.EFFORT_COMMAND}  # the probe's own two are in its list
    assert not run_topics & set(seen["topics"]), seen
    assert seen["received"] == 0, seen
    assert seen["matched"] == 0, seen
    assert_bag_of_in_process_run(out, scenario, tmp_path)


@pytest.mark.ros
@pytest.mark.slow
def test_the_same_node_gets_into_a_multi_host_run(two_hosts, tmp_path, demo_yaml):
    """The control: with --multi-host the probe is let in, so the test above can fail."""
    scenario = demo_yaml(tmp_path, CONTROL_SECONDS, name="outside_host")
    seen, out = probe_run(two_hosts, tmp_path, scenario, multi_host=True, publish=False)
    print(f"\noutside probe against a --multi-host run: {seen}")
    assert "plant" in seen["run_nodes_seen"], seen
    assert seen["received"] > 100, seen
    assert seen["matched"] >= 1, seen  # the plant's (and the recorder's) /effort_command subscription
    assert_bag_of_in_process_run(out, scenario, tmp_path, CONTROL_SECONDS)
