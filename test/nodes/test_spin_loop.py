"""The nodes' main loop (rpr_sim.nodes.common.spin_loop): with the EventsExecutor one call dispatches every
event until the node asks to stop, and a stop ends the call at once, not at the end of its slice.
(RprNode.request_stop completes that future: the signal, failure and end-of-run tests of the node tier
go through it.)"""

from __future__ import annotations

import time

import pytest

from rpr_sim.tools.domain import claim_domain


@pytest.fixture
def context():
    import rclpy

    claim = claim_domain()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=claim.domain_id)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()
        claim.release()


@pytest.mark.ros
@pytest.mark.parametrize("events", [True, False], ids=["events", "single_threaded"])
def test_one_call_of_the_loop_and_a_stop(context, monkeypatch, events):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future
    from std_msgs.msg import String

    import rpr_sim.nodes.common as common
    from rpr_interfaces.convert import qos

    node = rclpy.create_node("spin_loop_probe", context=context)
    executor = EventsExecutor(context=context) if events else SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = Future()
    n = 50
    received: list[bytes] = []

    def count(data: bytes) -> None:
        received.append(data)
        if len(received) == n:
            stop.set_result(True)

    sub = node.create_subscription(String, "/spin_loop_probe", count, qos(), raw=True)
    pub = node.create_publisher(String, "/spin_loop_probe", qos())
    deadline = time.monotonic() + 20.0
    while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:  # matched, never a sleep
        assert time.monotonic() < deadline, "the probe's publisher and subscription never matched"
        executor.spin_once(timeout_sec=0.02)
    monkeypatch.setattr(common, "SPIN_SLICE_S", 30.0)
    for i in range(n):
        pub.publish(String(data=str(i)))
    spin = common.spin_loop(executor, stop, events=events)
    t0 = time.monotonic()
    calls = 0
    while not stop.done() and time.monotonic() - t0 < 60.0:
        spin()
        calls += 1
    took = time.monotonic() - t0
    assert len(received) == n
    if events:  # every message in one call, and the stop ended it long before its 30 s slice
        assert calls == 1, f"{calls} calls for {n} messages"
        assert took < 20.0, f"the call ran {took:.1f} s (the slice is 30 s)"
    else:  # spin_once: one event a call
        assert calls >= n, f"{calls} calls for {n} messages"
    executor.shutdown()
    node.destroy_node()
