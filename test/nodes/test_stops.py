"""Every stop of rpr-run is a clean stop. SIGINT (Ctrl-C), SIGTERM (timeout, docker stop, systemd, CI
cancellation) and SIGHUP (a closed terminal) sent to rpr-run mid-run each stop every node in order, the
recorder last, close the bag and exit 128 + the signal; a SIGKILLed rpr-run leaves no node behind
either: each stops by itself (the kernel sends it SIGTERM when its runner dies) within STOP_BOUND_S,
and the recorder closes the bag on that path too. Each bag then opens in rosbags with a gap-free
prefix of the run. Both hold whether rpr-run starts the nodes through their entry points or as forks
of itself (--spawn)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from faultkit import alive, descendants, kill_tree, processes_mentioning, wait_until
from test_faults_process import rpr_run_stepping

from rpr_interfaces import topics as T
from rpr_interfaces.process import exit_code_of

PERIOD = 1_000_000  # ns, demo's 1 kHz
STOP_BOUND_S = 20.0  # a node's stop: ack_timeout (5 s) for its subscribers, the recorder's drain and close
NODES = ("plant", "recorder", "trajectory", "controller")  # executables: every law runs in the controller node


def node_names(children: dict[int, str]) -> set[str]:
    """The process names (/proc/<pid>/comm) of rpr-run's children: each node's executable, exec'd or forked."""
    names = set()
    for pid in children:
        try:
            names.add(Path(f"/proc/{pid}/comm").read_text().strip())
        except OSError:
            pass
    return names


def rosbags_prefix(bag) -> dict[str, list[int]]:
    """topic -> the stamps of its messages, read by rosbags (an independent reader)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    stamps: dict[str, list[int]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        wanted = [c for c in reader.connections if c.topic in (T.JOINT_STATES, T.EFFORT_COMMAND, T.CLOCK)]
        for conn, _t, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            st = msg.clock if conn.topic == T.CLOCK else msg.header.stamp
            stamps.setdefault(conn.topic, []).append(st.sec * 1_000_000_000 + st.nanosec)
    return stamps


def check_bag(out) -> int:
    """The bag is closed (metadata.yaml), opens in rosbags, and holds a gap-free prefix of the run."""
    bag = out / "bag"
    assert (bag / "metadata.yaml").is_file(), f"the bag was not closed: {sorted(p.name for p in bag.iterdir())}"
    stamps = rosbags_prefix(bag)
    js = stamps[T.JOINT_STATES]
    assert len(js) > 100 and js == [k * PERIOD for k in range(len(js))], "not a gap-free prefix"
    for topic in (T.EFFORT_COMMAND, T.CLOCK):
        assert stamps[topic] == [k * PERIOD for k in range(len(stamps[topic]))], topic
    return len(js)


STOPS = [(signal.SIGINT, "exec"), (signal.SIGTERM, "exec"), (signal.SIGHUP, "exec"), (signal.SIGTERM, "fork")]


@pytest.mark.ros
@pytest.mark.parametrize(("signum", "spawn"), STOPS, ids=[f"{signal.Signals(s).name}-{m}" for s, m in STOPS])
def test_a_stop_signal_to_rpr_run_stops_every_node_and_closes_the_bag(tmp_path, demo_yaml, signum, spawn):
    path = demo_yaml(tmp_path, 120.0, name=f"stopped_by_{signal.Signals(signum).name.lower()}")
    run, out, log = rpr_run_stepping(tmp_path, path, "--spawn", spawn)
    children: dict[int, str] = {}
    try:
        time.sleep(1.0)  # let it record for a while
        children = descendants(run.pid)
        assert set(NODES) <= node_names(children), children
        if spawn == "exec":
            for name in NODES:
                assert any(f"bin/{name} " in cmd for cmd in children.values()), (name, children)
        os.kill(run.pid, signum)  # to rpr-run alone, as timeout(1) and systemd send SIGTERM
        code = run.wait(90)
        gone_after = time.monotonic()
    finally:
        kill_tree(run, children)
    text = log.read_text()
    assert code == exit_code_of(signum), text
    assert f"rpr-run: interrupted ({signal.Signals(signum).name})" in text and "Traceback" not in text
    assert alive(children) == {}, f"left running: {alive(children)}"
    assert processes_mentioning(str(out)) == {}
    assert time.monotonic() - gone_after < 5
    check_bag(out)


@pytest.mark.ros
@pytest.mark.parametrize("spawn", ["exec", "fork"])
def test_a_sigkilled_rpr_run_leaves_no_node_behind_and_the_recorder_closes_the_bag(tmp_path, demo_yaml, spawn):
    path = demo_yaml(tmp_path, 120.0, name="runner_killed")
    run, out, _log = rpr_run_stepping(tmp_path, path, "--spawn", spawn)
    children: dict[int, str] = {}
    try:
        time.sleep(1.0)
        children = descendants(run.pid)
        assert set(NODES) <= node_names(children), children
        if spawn == "exec":
            assert all(any(f"bin/{n} " in c for c in children.values()) for n in NODES), children
        os.kill(run.pid, signal.SIGKILL)
        run.wait(10)
        t_kill = time.monotonic()
        wait_until("every node of the run gone", lambda: alive(children) == {}, timeout=STOP_BOUND_S)
        took = time.monotonic() - t_kill
    finally:
        kill_tree(run, children)
    assert processes_mentioning(str(out)) == {}
    recorder = (out / "logs" / "recorder.log").read_text()
    assert "Traceback" not in recorder
    states = check_bag(out)
    print(f"\nrpr-run ({spawn}) SIGKILLed: every node gone {took:.1f} s later; {states} states in the closed bag")


@pytest.mark.ros
def test_a_node_that_hangs_is_killed_with_every_threads_stack_in_the_failure(ros):
    """What a test prints when a node outlives its timeout: the node is gone, and its log ends with the
    Python stack it hung in (a plant waiting for peers that never come)."""
    plant = ros.launch("plant", {"duration": 1000.0})
    ros.wait_for(ros.node_seen("plant"))
    with pytest.raises(AssertionError, match="did not exit within") as failure:
        plant.wait(0.1)
    assert not plant.running() and plant.returncode == -signal.SIGABRT
    assert "Fatal Python error: Aborted" in str(failure.value)
    assert "in wait_until_matched" in str(failure.value)
