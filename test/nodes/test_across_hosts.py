"""Across hosts: DDS makes the nodes of different machines one graph. Two network namespaces joined by a
veth pair stand for two hosts; the plant and the recorder run in one, the controller, the trajectory and
the environment in the other. A lockstep scenario run across them gives the same bag (joint states and
contact wrenches bit for bit, the same message counts) as the same scenario run by rpr-run on one host.

Inside the namespaces the nodes run as rpr-run --multi-host starts them (RPR_ARM_MULTI_HOST=1: without
it every node accepts traffic from its own host only, test_outside_host.py), discover each other by
multicast on the veth (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, a route for 224.0.0.0/4 on the veth) and
exchange data over UDPv4 only (FASTDDS_BUILTIN_TRANSPORTS=UDPv4: no shared memory between the
"hosts"). The addresses are a private /30 (10.231.0.1, 10.231.0.2; conftest.HOST_ADDR) that exists only
inside the two namespaces, which the test (conftest.two_hosts) deletes at the end. It needs root
(CAP_SYS_ADMIN, CAP_NET_ADMIN) and iproute2; it is skipped, with the reason, only where the machine
forbids creating network namespaces.

By hand (as root), the same thing:

    ip netns add rpr_a && ip netns add rpr_b
    ip link add rpra netns rpr_a type veth peer name rprb netns rpr_b
    ip -n rpr_a addr add 10.231.0.1/30 dev rpra && ip -n rpr_b addr add 10.231.0.2/30 dev rprb
    for ns in rpr_a rpr_b; do ip -n $ns link set lo up; done
    ip -n rpr_a link set rpra up && ip -n rpr_b link set rprb up
    ip -n rpr_a route add 224.0.0.0/4 dev rpra && ip -n rpr_b route add 224.0.0.0/4 dev rprb
    export RPR_ARM_MULTI_HOST=1 ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET FASTDDS_BUILTIN_TRANSPORTS=UDPv4 ROS_DOMAIN_ID=42
    rpr-run <scenario> --out runs/x --no-figures     # once, to get runs/x/params/*.yaml (or write them)
    ip netns exec rpr_b .venv/bin/trajectory --ros-args --params-file runs/x/params/trajectory.yaml &
    ip netns exec rpr_b .venv/bin/environment --ros-args --params-file runs/x/params/environment.yaml &
    ip netns exec rpr_b .venv/bin/compliance --ros-args --params-file runs/x/params/compliance.yaml &
    ip netns exec rpr_a .venv/bin/recorder --ros-args --params-file runs/x/params/recorder.yaml &
    ip netns exec rpr_a .venv/bin/plant --ros-args --params-file runs/x/params/plant.yaml
    # the plant logs "done: N steps"; then Ctrl-C the plant, kill -INT the others (the recorder last)
    ip netns del rpr_a && ip netns del rpr_b
"""

from __future__ import annotations

import json
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from faultkit import ip, joint_arrays, metadata_counts, read_bag, run_tool, wait_until, write_yaml

from rpr_interfaces import topics as T
from rpr_sim.model.config import config_dir
from rpr_sim.tools.runner import child_env, find_executable, graph_spec, verify_no_loss
from rpr_sim.tools.scenario import load_scenario

HOST_A = ("plant", "recorder")  # the rest (controller, trajectory, environment) on host b
STEP_TOPICS = (T.CLOCK, T.JOINT_STATES, T.EE_POSE, T.EE_TWIST, T.EE_WRENCH, T.CONTACT_WRENCH)


def contact_scenario(directory: Path) -> Path:
    """The compliance scenario (a spring plane, so an environment node is in the graph), 1 s long."""
    data = yaml.safe_load((config_dir() / "scenarios" / "compliance.yaml").read_text())
    data["duration"] = 1.0
    data.pop("metrics", None)
    data.pop("figure", None)
    return write_yaml(directory / "across_hosts.yaml", data)


@pytest.mark.ros
@pytest.mark.slow
def test_lockstep_run_across_two_network_namespaces_gives_the_one_host_bag(two_hosts, tmp_path, domain_id):
    scenario = contact_scenario(tmp_path)
    sc = load_scenario(scenario)
    steps = sc.steps

    # one host: rpr-run (loopback discovery)
    one = tmp_path / "one_host"
    r = run_tool("rpr-run", str(scenario), "--out", str(one), "--no-figures", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr

    # two hosts: the same nodes and parameters (graph_spec), split over the namespaces
    out = tmp_path / "two_hosts"
    nodes = graph_spec(sc, out, "lockstep")
    assert {n.name for n in nodes} == {"plant", "recorder", "trajectory", "environment", sc.scheme}
    env = child_env(domain_id, multi_host=True)  # rpr-run --multi-host's: SUBNET, no loopback-only profile
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
    (out / "params").mkdir(parents=True)
    (out / "logs").mkdir()
    procs: dict[str, subprocess.Popen] = {}
    logs: dict[str, Path] = {}
    try:
        for n in nodes:  # host b first, the plant last (as rpr-run does)
            host = "a" if n.name in HOST_A else "b"
            pfile = write_yaml(out / "params" / f"{n.name}.yaml", {n.name: {"ros__parameters": n.params}})
            logs[n.name] = out / "logs" / f"{n.name}.log"
            with open(logs[n.name], "w") as log:
                procs[n.name] = subprocess.Popen(
                    ["ip", "netns", "exec", two_hosts[host], find_executable(n.exe), "--ros-args", "--params-file",
                     str(pfile)], stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                    start_new_session=True)
        plant_log = logs["plant"]
        for name, p in procs.items():  # nobody died on the way
            assert p.poll() is None or name == "plant", logs[name].read_text()
        wait_until("the plant done", lambda: "done: " in plant_log.read_text(), timeout=300, watch=procs["plant"],
                   log=plant_log)
        codes = {}
        for name in [n.name for n in nodes if n.name != "recorder"] + ["recorder"]:
            procs[name].send_signal(signal.SIGINT)
            codes[name] = procs[name].wait(60)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(10)
    assert set(codes.values()) == {0}, {n: logs[n].read_text()[-1500:] for n, c in codes.items() if c}
    summaries = {n.name: yaml.safe_load(n.summary.read_text()) for n in nodes}
    verify_no_loss(out / "bag", summaries)

    # the same bag as on one host
    got, want = metadata_counts(out / "bag"), metadata_counts(one / "bag")
    for topic in STEP_TOPICS:
        assert got[topic] == want[topic] == steps + 1, (topic, got[topic], want[topic])
    assert set(got) == set(want)
    a = read_bag(out / "bag", [T.JOINT_STATES, T.CONTACT_WRENCH])
    b = read_bag(one / "bag", [T.JOINT_STATES, T.CONTACT_WRENCH])
    ja, jb = joint_arrays(a[T.JOINT_STATES]), joint_arrays(b[T.JOINT_STATES])
    for key in ("t", "q", "qd", "effort"):
        np.testing.assert_array_equal(ja[key], jb[key], err_msg=key)
    wa = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for _, m in a[T.CONTACT_WRENCH]])
    wb = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for _, m in b[T.CONTACT_WRENCH]])
    np.testing.assert_array_equal(wa, wb)
    assert np.any(wa != 0), "the run never touched the plane: the environment's part is not exercised"
    # and it went through the veth: the states, commands, references and wrenches of every step
    stats = json.loads(ip("-n", two_hosts["a"], "-s", "-j", "link", "show", "dev", two_hosts["veth_a"]).stdout)
    rx, tx = stats[0]["stats64"]["rx"]["bytes"], stats[0]["stats64"]["tx"]["bytes"]
    assert rx > 100 * steps and tx > 100 * steps, (rx, tx)
    t_plant = [ln for ln in plant_log.read_text().splitlines() if "done: " in ln]
    print(f"\nacross hosts: {steps} steps, {sum(got.values())} messages, identical to the one-host bag; "
          f"veth of host a: {rx} bytes in, {tx} out; {t_plant}")

