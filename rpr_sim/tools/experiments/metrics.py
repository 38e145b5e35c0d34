"""Metrics on arrays, shared by rpr-report (``rpr_sim.tools.report``) and the experiments.

They live here, below the report, because the report imports the experiments: this module imports
nothing of the project. Pure numpy.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["settling_time"]


def settling_time(t: np.ndarray, e: np.ndarray, band: float) -> float:
    """The first sample time after which |e| <= band for good (an absolute band, in e's unit).

    0.0 when |e| never leaves the band, NaN when it is still outside at the last sample (never
    settled). A band relative to a step is the caller's: pass ``fraction * |step|``.
    """
    outside = np.nonzero(np.abs(e) > band)[0]
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    return float(t[last + 1]) if last + 1 < t.size else math.nan
