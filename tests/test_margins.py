"""Margins from python-control's tools, checked on loops whose margins are known in closed
form."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from aris_ctrl.design import margins as M

F = np.logspace(-3, 2, 300)  # Hz


def _static(D):
    D = np.atleast_2d(D)
    return ct.ss(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D)


def test_siso_disk_margin_closed_form():
    """L = k/(s(s+1)): α(ω) = 2|1 + L|/|1 − L| = 2 √(((k−ω²)² + ω²)/((k+ω²)² + ω²))."""
    k = 2.0
    G = ct.ss(ct.tf([k], [1, 1, 0]))
    L = M.loop_transfer(G, _static(-1.0), "input")  # u = −y: L = G
    dm = M.disk_margin(L, F)

    def alpha(w):
        return 2 * math.sqrt(((k - w * w) ** 2 + w * w) / ((k + w * w) ** 2 + w * w))
    best = minimize_scalar(alpha, bounds=(0.1, 10), method="bounded", options={"xatol": 1e-10})
    assert dm.alpha == pytest.approx(best.fun, rel=1e-4)
    assert dm.frequency_hz == pytest.approx(best.x / (2 * math.pi), rel=2e-2)
    assert dm.gain_margin_db == pytest.approx(20 * math.log10((2 + best.fun) / (2 - best.fun)),
                                              rel=1e-4)
    assert dm.phase_margin_deg == pytest.approx(math.degrees(2 * math.atan(best.fun / 2)),
                                                rel=1e-4)
    assert not dm.at_lowest_frequency
    # the S-based margin is min |1 + L|, a different number
    sm = M.sensitivity_margin(L, F)["s_based_alpha"]
    w = 2 * np.pi * F
    assert sm == pytest.approx(np.abs(1 + k / (1j * w * (1j * w + 1))).min(), rel=1e-9)
    assert sm != pytest.approx(dm.alpha, rel=0.05)


def test_classic_margins_loop_at_a_time_closed_form():
    """Two decoupled loops k/(s+1)³: phase crossover at ω = √3 where |L| = k/8 (GM = 8/k),
    gain crossover at ω_c = √(k^(2/3) − 1) (PM = 180° − 3 atan ω_c)."""
    ks = (4.0, 2.0)
    G = ct.append(*[ct.ss(ct.tf([k], [1, 3, 3, 1])) for k in ks])
    L = M.loop_transfer(G, _static(-np.eye(2)), "input")
    loops = M.loop_at_a_time(L, F, names=["a", "b"])
    for lm, k in zip(loops, ks, strict=True):
        wc = math.sqrt(k ** (2 / 3) - 1)
        assert lm.gain_margin_db == pytest.approx(20 * math.log10(8 / k), abs=1e-3)
        assert lm.gain_margin_frequency_hz == pytest.approx(math.sqrt(3) / (2 * math.pi),
                                                            rel=1e-4)
        assert lm.phase_margin_deg == pytest.approx(180 - 3 * math.degrees(math.atan(wc)),
                                                    abs=1e-2)
        assert lm.phase_margin_frequency_hz == pytest.approx(wc / (2 * math.pi), rel=1e-4)
    # decoupled loops: the multiloop disk margin is the smaller loop-at-a-time one
    multi = M.disk_margin(L, F)
    assert multi.alpha == pytest.approx(min(lm.disk.alpha for lm in loops), rel=1e-3)


def test_multiloop_never_above_loop_at_a_time():
    """python-control's MIMO example (a spinning body, disk margin 0.375 at the output):
    perturbing every channel at once can only be worse than one at a time."""
    P = ct.ss([[0, 10], [-10, 0]], np.eye(2), [[1, 10], [-10, 1]], 0)
    K = _static([[1, -2], [0, 1]])
    f = np.logspace(-2, 2.5, 200)
    for at in ("input", "output"):
        L = M.loop_transfer(P, -K, at)  # u = −K y
        multi = M.disk_margin(L, f)
        loops = M.loop_at_a_time(L, f)
        assert multi.alpha == pytest.approx(0.3754, abs=2e-3)
        assert multi.alpha <= min(lm.disk.alpha for lm in loops) + 1e-9
        # the SISO loop with the other closed: 1/[(I + L)^-1]_ii − 1, checked pointwise
        w = 2 * np.pi * f[::37]
        Lf = np.asarray(L.frequency_response(w).complex)
        for i in range(2):
            li = np.asarray(M.siso_loop(L, i).frequency_response(w).complex).ravel()
            ref = [1 / np.linalg.inv(np.eye(2) + Lf[:, :, j])[i, i] - 1 for j in range(len(w))]
            np.testing.assert_allclose(li, ref, rtol=1e-9)


def test_loop_margins_sampled_uses_the_hold():
    """A discrete controller is closed around the plant's zero-order-hold sample: the loop
    of K z⁻¹-free proportional control on 1/s loses the hold's phase ωh/2 at crossover."""
    h = 0.01
    G = ct.ss(ct.tf([10.0], [1, 0]), inputs=["u"], outputs=["y"])
    K = ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[-1.0]], h)
    r = M.loop_margins(G, K, n=400, f_min=1e-2, outputs=False)
    assert r["sampled"]
    # exact: L(z) = 10h/(z − 1); |L| = 1 at 2 sin(ωh/2) = 10h, phase −90° − ωh/2
    wc = 2 * math.asin(10 * h / 2) / h
    assert r["loops"][0]["phase_margin_deg"] == pytest.approx(90 - math.degrees(wc * h / 2),
                                                              abs=1e-2)
