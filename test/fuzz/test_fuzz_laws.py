"""Fuzzing every law's compute(): finite states and references drawn over and beyond the joint limits,
finite wrenches and force references, gains drawn within their declared ranges, a few steps in a row
(the integrators, estimates and admittance frames move). Each step gives a finite torque of nq values,
or the documented refusal, FloatingPointError (what rpr_controllers.base.Controller raises for a
non-finite torque and the controller node refuses as a command), never NaN and nothing else.
"""

from __future__ import annotations

import fuzzkit
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rpr_controllers.base import Controller, ParameterError, References, State, known_schemes, load_law
from rpr_sim.model import load_robot

SCHEMES = known_schemes()
MODEL = load_robot("rpr")
SPAN = MODEL.upper - MODEL.lower


def _floats(lo: float, hi: float):
    return st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False)


def _vector(lo, hi):
    return st.tuples(*(_floats(a, b) for a, b in zip(lo, hi, strict=True))).map(np.array)


def _uniform(n: int, bound: float):
    return _vector([-bound] * n, [bound] * n)


#: joint positions over and beyond the limits, velocities up to 10x their limits
positions = _vector(MODEL.lower - SPAN, MODEL.upper + SPAN)
velocities = _vector(-10 * MODEL.velocity_limit, 10 * MODEL.velocity_limit)
# magnitudes: everyday, then far out (still finite: a law may saturate, it may not give NaN)
magnitude = st.sampled_from([1.0, 1e3, 1e6])


@st.composite
def gains(draw, law_cls):
    """A few parameters of the law drawn within their declared ranges (the rest at their defaults)."""
    out = {}
    for spec in law_cls.PARAMS:
        if not draw(st.booleans()):
            continue
        if spec.kind == "bool":
            out[spec.name] = draw(st.booleans())
        elif spec.kind == "choice":
            out[spec.name] = draw(st.sampled_from(spec.choices))
        elif spec.size == "ntheta" or spec.name in ("frame_zyz", "origin") or spec.kind not in ("scalar",
                                                                                             "vector", "matrix"):
            continue  # sizes that depend on the law, or free vectors left at their default
        else:
            lo = spec.min if spec.min is not None else -10.0
            hi = spec.max if spec.max is not None else lo + draw(st.sampled_from([10.0, 1e3, 1e5]))
            n = 1 if spec.kind == "scalar" else draw(st.sampled_from([1, MODEL.nq if spec.size == "nq"
                                                                      else int(spec.size)]))
            values = draw(st.lists(_floats(lo, hi), min_size=n, max_size=n))
            out[spec.name] = values[0] if spec.kind == "scalar" else values
    return out


@st.composite
def steps(draw, needs: frozenset[str]):
    """1-5 consecutive steps: (t, State, References, wrench)."""
    m = draw(magnitude)
    out = []
    for k in range(draw(st.integers(1, 5))):
        state = State(draw(positions), draw(velocities))
        refs = References(
            joint=(draw(positions), draw(velocities), draw(_uniform(3, 100 * m))) if "joint" in needs else None,
            cartesian=(draw(_uniform(3, 2 * m)), draw(_uniform(3, 10 * m)), draw(_uniform(3, 100 * m)))
            if "cartesian" in needs else None,
            force=draw(_uniform(3, 100 * m)) if "force" in needs else None)
        wrench = draw(_uniform(6, 100 * m)) if "wrench" in needs else None
        out.append((0.001 * k, state, refs, wrench))
    return out


@pytest.mark.parametrize("scheme", SCHEMES)
def test_law_compute(scheme):
    law_cls = load_law(scheme)

    @settings(max_examples=fuzzkit.examples(25, 300))
    @given(gains(law_cls), steps(law_cls.NEEDS))
    @fuzzkit.target(f"laws.{scheme}")
    def fuzz(params, run):
        try:
            law = law_cls(MODEL, params)
        except ParameterError:
            return  # a combination the law refuses at construction (checked by the parameter targets)
        controller = Controller(law)
        for t, state, refs, wrench in run:
            kind, tau = fuzzkit.bounded(lambda t=t, s=state, r=refs, w=wrench: law.compute(t, s, r, w),
                                        n_bytes=0, constant=16 * 1024 * 1024)
            if kind == "raised":
                if isinstance(tau, FloatingPointError):
                    return  # the documented refusal
                raise AssertionError(f"{scheme}.compute raised {type(tau).__name__}: {tau}") from tau
            tau = np.asarray(tau)
            assert tau.shape == (MODEL.nq,), f"{scheme}: torque of shape {tau.shape}"
            assert np.all(np.isfinite(tau)), f"{scheme}: non-finite torque {tau.tolist()} at q={state.q.tolist()}"
        # the same steps through the Controller (what the node and core_loop run): saturated, finite
        law.reset()
        for t, state, refs, wrench in run:
            try:
                out = controller.step(t, state, refs, wrench)
            except FloatingPointError:
                return
            assert np.all(np.abs(out) <= MODEL.effort_limit)

    fuzz()
