"""rpr_sim.tools.experiments.metrics: the array metrics that rpr-report and the experiments share."""

from __future__ import annotations

import math

import numpy as np

from rpr_sim.tools.experiments.metrics import settling_time

T = np.arange(6) * 0.5  # 0, 0.5, ..., 2.5 s


def test_settling_time_is_the_sample_after_the_last_one_outside_the_band():
    e = np.array([1.0, -0.5, 0.2, -0.11, 0.05, 0.0])
    assert settling_time(T, e, 0.1) == 2.0      # -0.11 at 1.5 s is the last one outside
    assert settling_time(T, e, 0.2) == 1.0      # the band is closed: |0.2| at 1.0 s is inside
    assert settling_time(T, -e, 0.1) == 2.0     # |e|: the sign does not matter


def test_settling_time_is_zero_inside_from_the_start_and_nan_when_never_settled():
    assert settling_time(T, np.full(6, 0.01), 0.1) == 0.0
    assert math.isnan(settling_time(T, np.array([0.0, 0, 0, 0, 0, 0.5]), 0.1))
