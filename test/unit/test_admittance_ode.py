"""The admittance law's compliant frame against the exact solution of its ODE (section 5.4).

    M_t z̃̈ + K_Dt z̃̇ + K_Pt z̃ = h_e,   z̃ = x_d − x_t

With diagonal M_t, K_Dt, K_Pt and a constant h_e from rest, each axis is a damped oscillator whose step
response is written out here (under-damped: α = D/2M, ω = √(K/M − α²)):

    z̃(t) = h/K · [1 − e^{−αt} (cos ωt + α/ω sin ωt)],   z̃̇(t) = h/K · (K/(Mω)) e^{−αt} sin ωt

The law integrates the ODE by semi-implicit Euler (sub-stepped when the admittance is fast for the
period). Its error on a lightly damped admittance stays within a few per cent of the static deflection
h/K; explicit Euler adds energy at every step (|1 + i h ω| > 1) and is off by tens of per cent there.
"""

from __future__ import annotations

import numpy as np
import pytest

from rpr_controllers.admittance import Admittance
from rpr_controllers.base import References, State
from rpr_sim.model import load_robot

MT = np.array([1.0, 2.0, 0.5])
KDT = np.array([2.0, 4.0, 1.0])      # ζ = D / (2 √(K M)) = 0.02, 0.05, 0.018: lightly damped
KPT = np.array([2000.0, 800.0, 1500.0])
H = np.array([-6.0, 2.0, 3.0])        # h_e (N), held from t = 0
X_D = np.array([-0.45, 0.0, 0.35])


def step_response(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The exact z̃(t), z̃̇(t) of each axis from rest under the constant H, shape (len(t), 3)."""
    t = np.asarray(t)[:, None]
    a = KDT / (2.0 * MT)
    w = np.sqrt(KPT / MT - a * a)
    decay = np.exp(-a * t)
    z = H / KPT * (1.0 - decay * (np.cos(w * t) + a / w * np.sin(w * t)))
    zd = H / (MT * w) * decay * np.sin(w * t)
    return z, zd


def run_law(dt: float, t_end: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """x_t, ẋ_t, ẍ_t of the law at t_k = k dt under the constant wrench (x_d fixed, the arm at rest)."""
    model = load_robot("rpr")
    law = Admittance(model, {"Mt": MT.tolist(), "KDt": KDT.tolist(), "KPt": KPT.tolist()})
    q = model.ik(X_D, np.zeros(3))
    ref = References(cartesian=(X_D, np.zeros(3), np.zeros(3)))
    wrench = np.concatenate([H, np.zeros(3)])
    t = np.arange(round(t_end / dt) + 1) * dt
    x_t, xd_t, xdd_t = [], [], []
    for tk in t:
        law.compute(float(tk), State(q, np.zeros(3)), ref, wrench)
        x_t.append(law.x_t)
        xd_t.append(law.xd_t)
        xdd_t.append(law.xdd_t)
    return t, np.array(x_t), np.array(xd_t), np.array(xdd_t)


# 1 kHz: one step per period (semi-implicit Euler is within 2.8 %, explicit Euler off by 8-190 %);
# 100 Hz: 3 sub-steps of 3.3 ms (within 11 %, explicit Euler grows without bound: 38-37000 %)
@pytest.mark.parametrize("dt,bound", [(1e-3, 0.05), (1e-2, 0.15)])
def test_compliant_frame_follows_the_exact_step_response(dt, bound):
    t, x_t, xd_t, xdd_t = run_law(dt, 1.5)
    z, zd = step_response(t)
    static = np.abs(H / KPT)
    # x_t = x_d − z̃ within the bound, relative to the static deflection, over 1.5 s (~10 oscillations)
    err = np.abs((X_D - x_t) - z).max(axis=0) / static
    assert np.all(err < bound), err
    err_v = np.abs(-xd_t - zd).max(axis=0) / (static * np.sqrt(KPT / MT))
    assert np.all(err_v < bound), err_v
    # the returned z̃̈ satisfies the ODE at each sample: M z̈ = h − D ż − K z
    zz, zzd = X_D - x_t, -xd_t
    np.testing.assert_allclose(-xdd_t * MT, H - KDT * zzd - KPT * zz, rtol=1e-9, atol=1e-9)
    assert np.abs(z).max(axis=0) == pytest.approx(2 * static, rel=0.1)  # it did overshoot: a real oscillation


def test_diagnostics_before_the_first_step_are_zero_and_labelled():
    law = Admittance(load_robot("rpr"))
    labels, values = law.diagnostics()
    axes = [f"{name}_{a}" for name in ("x_t", "xd_t", "xdd_t", "z", "error", "force") for a in "xyz"]
    assert labels == [*axes, "manipulability", "sigma_min", "damping"]
    np.testing.assert_array_equal(values, np.zeros(21))
