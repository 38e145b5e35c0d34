"""A controller's gains change at run time through the ROS parameter services, validated by its law:
a negative gain or a wrongly sized vector is refused with the reason, a valid change is applied."""

from __future__ import annotations

import time

import pytest

pytestmark = pytest.mark.ros


def _set(ros, node: str, name: str, values: list[float]):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    client = ros.node.create_client(SetParameters, f"/{node}/set_parameters")
    deadline = time.monotonic() + 20.0
    while not client.service_is_ready():
        assert time.monotonic() < deadline, f"/{node}/set_parameters never appeared"
        ros.spin(0.05)
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=values)
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name=name, value=value)]))
    while not future.done():
        assert time.monotonic() < deadline, "set_parameters did not answer"
        ros.spin(0.05)
    return future.result().results[0]


def _get(ros, node: str, name: str) -> list[float]:
    from rcl_interfaces.srv import GetParameters

    client = ros.node.create_client(GetParameters, f"/{node}/get_parameters")
    deadline = time.monotonic() + 20.0
    while not client.service_is_ready():
        assert time.monotonic() < deadline
        ros.spin(0.05)
    future = client.call_async(GetParameters.Request(names=[name]))
    while not future.done():
        assert time.monotonic() < deadline
        ros.spin(0.05)
    return list(future.result().values[0].double_array_value)


@pytest.mark.parametrize("scheme, gain, bad, reason", [
    ("joint_pd_gravity", "KP", [-1.0, 10.0, 10.0], ">= 0"),
    ("joint_pd_gravity", "KD", [1.0, 2.0], "expected 3 values"),
    ("op_pd_gravity", "KP", [-5.0], ">= 0"),
])
def test_negative_or_missized_gain_is_refused_with_a_reason_and_a_valid_one_applies(
        ros, scheme: str, gain: str, bad: list[float], reason: str) -> None:
    proc = ros.launch(scheme, {"robot": "rpr", "mode": "lockstep"}, ready=ros.node_seen(scheme))
    before = _get(ros, scheme, gain)
    refused = _set(ros, scheme, gain, bad)
    assert not refused.successful
    assert gain in refused.reason and reason in refused.reason, refused.reason
    assert _get(ros, scheme, gain) == before  # nothing changed
    good = [v * 2.0 for v in before]
    accepted = _set(ros, scheme, gain, good)
    assert accepted.successful, accepted.reason
    assert _get(ros, scheme, gain) == good
    assert proc.running
    codes = ros.stop_all()
    assert codes[proc.name] == 0, proc.tail()
    assert "parameter change refused" in proc.output() and f"parameter {gain} set to" in proc.output()
