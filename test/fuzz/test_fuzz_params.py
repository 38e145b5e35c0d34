"""Fuzzing the parameter services of a running controller node (one process for the whole target):
set_parameters with NaN, Inf, wrong types, wrong sizes, huge arrays, values out of range and
non-positive-definite matrices, through an rclpy client. Each change is refused with its reason
(rclpy's type and range checks, or the law's own rules in ControllerNode.on_set_parameters), the
parameter keeps its value, and the node keeps answering; a valid change still applies at the end.
"""

from __future__ import annotations

import math
import time

import fuzzkit
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rpr_controllers.base import load_law

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SCHEME = "admittance"  # matrices (Mt must be positive definite), scalars with ranges, booleans
LAW = load_law(SCHEME)
SPECS = {s.name: s for s in LAW.PARAMS if s.runtime}
TIMEOUT = 20.0


def _call(ros, client, request):
    deadline = time.monotonic() + TIMEOUT
    while not client.service_is_ready():
        assert time.monotonic() < deadline, f"{client.srv_name} never appeared"
        ros.spin(0.02)
    future = client.call_async(request)
    while not future.done():
        assert time.monotonic() < deadline, f"{client.srv_name} did not answer within {TIMEOUT} s: the node hangs"
        ros.spin(0.01)
    return future.result()


def _value(v):
    """A ParameterValue of v's ROS type (a list by its first element's type)."""
    from rcl_interfaces.msg import ParameterType as Kind
    from rcl_interfaces.msg import ParameterValue

    if isinstance(v, bool):
        return ParameterValue(type=Kind.PARAMETER_BOOL, bool_value=v)
    if isinstance(v, int):
        return ParameterValue(type=Kind.PARAMETER_INTEGER, integer_value=v)
    if isinstance(v, float):
        return ParameterValue(type=Kind.PARAMETER_DOUBLE, double_value=v)
    if isinstance(v, str):
        return ParameterValue(type=Kind.PARAMETER_STRING, string_value=v)
    if isinstance(v, bytes):
        return ParameterValue(type=Kind.PARAMETER_BYTE_ARRAY, byte_array_value=[bytes([b]) for b in v])
    first = v[0] if v else 0.0
    if isinstance(first, bool):
        return ParameterValue(type=Kind.PARAMETER_BOOL_ARRAY, bool_array_value=v)
    if isinstance(first, int):
        return ParameterValue(type=Kind.PARAMETER_INTEGER_ARRAY, integer_array_value=v)
    if isinstance(first, str):
        return ParameterValue(type=Kind.PARAMETER_STRING_ARRAY, string_array_value=v)
    return ParameterValue(type=Kind.PARAMETER_DOUBLE_ARRAY, double_array_value=v)


finite = st.floats(-1e3, 1e3, allow_nan=False)
non_finite = st.sampled_from([math.nan, math.inf, -math.inf])
#: a wrong type for any parameter: the declared type is never one of these two at once
wrong_types = st.one_of(st.text(max_size=8), st.integers(-5, 5), st.lists(st.text(max_size=3), min_size=1,
                                                                              max_size=3),
                        st.lists(st.booleans(), min_size=1, max_size=3), st.binary(min_size=1, max_size=4))


@st.composite
def bad_change(draw):
    """(name, value): a change its parameter's rules refuse."""
    name = draw(st.sampled_from(sorted(SPECS)))
    spec = SPECS[name]
    n = 3
    if spec.kind == "bool":
        return name, draw(st.one_of(st.text(max_size=5), st.floats(), st.lists(st.booleans(), min_size=2)))
    kind = draw(st.sampled_from(["non_finite", "wrong_type", "wrong_size", "huge", "below_min", "above_max",
                                 "not_pd"]))
    if kind == "non_finite":
        if spec.kind == "scalar":
            return name, draw(non_finite)
        values = draw(st.lists(finite.map(abs), min_size=n, max_size=n))
        values[draw(st.integers(0, n - 1))] = draw(non_finite)
        return name, values
    if kind == "wrong_type":
        v = draw(wrong_types)
        if spec.kind == "scalar" and isinstance(v, int) and not isinstance(v, bool):
            v = str(v)  # rclpy refuses an integer for a double; keep this case a wrong type for sure
        return name, v
    if kind in ("wrong_size", "huge") and spec.kind != "scalar":
        sizes = [0, 2, 4, 5, 8, 10, 16] if kind == "wrong_size" else [10_000, 100_000]
        m = draw(st.sampled_from(sizes))
        return name, [1.0] * m if kind == "huge" else draw(st.lists(finite.map(abs), min_size=m, max_size=m))
    if kind == "above_max" and spec.max is not None:
        return name, spec.max + draw(st.floats(1e-6, 1e6))
    if kind == "not_pd" and name == "Mt":  # an inertia: symmetric positive definite
        a, b = draw(st.floats(0.1, 10)), draw(st.floats(0.1, 10))
        return name, draw(st.sampled_from([[a, 0, 0, 0, b, 0, 0, 0, 0.0],           # singular
                                           [a, 0, 0, 0, b, 0, 0, 0, -a],            # indefinite
                                           [a, 2 * a + b, 0, 0, b, 0, 0, 0, a],     # asymmetric
                                           [a, 4 * a + b, 0, 4 * a + b, a, 0, 0, 0, a]]))  # symmetric, not PD
    # below its minimum (every gain here has one)
    low = (spec.min if spec.min is not None else 0.0) - draw(st.floats(1e-3, 1e6))
    return name, low if spec.kind == "scalar" else [1.0, low, 1.0]


def test_parameter_services_refuse_bad_values_and_keep_answering(ros):
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import GetParameters, SetParameters

    proc = ros.launch(SCHEME, {"robot": "rpr", "mode": "lockstep", "ready_timeout": 3600.0},
                      ready=ros.node_seen(SCHEME))
    setter = ros.node.create_client(SetParameters, f"/{SCHEME}/set_parameters")
    getter = ros.node.create_client(GetParameters, f"/{SCHEME}/get_parameters")
    names = sorted(SPECS)

    def current():
        return [v for v in _call(ros, getter, GetParameters.Request(names=names)).values]

    before = current()

    @settings(max_examples=fuzzkit.examples(30, 600))
    @given(bad_change())
    @fuzzkit.target(f"params.{SCHEME} set_parameters")
    def fuzz(change):
        name, value = change
        result = _call(ros, setter, SetParameters.Request(parameters=[Parameter(name=name, value=_value(value))]))
        (r,) = result.results
        assert not r.successful, f"{name} = {str(value)[:80]} was accepted"
        assert r.reason.strip(), f"{name} = {str(value)[:80]} refused without a reason"
        assert current() == before, f"{name} = {str(value)[:80]}: a refused change changed a parameter"
        assert proc.running, proc.tail()

    fuzz()
    good = _call(ros, setter, SetParameters.Request(parameters=[Parameter(name="KP", value=_value([7.0, 8.0,
                                                                                                  9.0]))]))
    assert good.results[0].successful, good.results[0].reason
    assert proc.running
    codes = ros.stop_all()
    assert codes[proc.name] == 0, proc.tail()
