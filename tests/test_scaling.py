"""Scaled realisations (aris_ctrl.design.scaling): exact, and what the Riccati methods need."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from aris_ctrl.design import synthesis as syn
from aris_ctrl.design.lmi import design_plant_from_ss
from aris_ctrl.design.loop import hinf_norm
from aris_ctrl.design.scaling import balanced, scale_plant


def _badly_scaled(seed=0, n=6, nw=2, nu=2, nz=3, ny=2):
    """A random stable generalized plant, then a state similarity diag(10^k), k ∈ [-4, 4],
    and control/measurement scalings of 1e3 / 1e-3: the data span 16 decades."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) - 3 * np.eye(n)
    B = rng.standard_normal((n, nw + nu))
    C = rng.standard_normal((nz + ny, n))
    D = np.zeros((nz + ny, nw + nu))
    D[nz - nu:nz, nw:] = 0.1 * np.eye(nu)  # effort weight: D12 full column rank
    D[nz:, :ny] = 0.05 * np.eye(ny)  # measurement noise: D21 full row rank
    T = np.diag(10.0 ** rng.uniform(-4, 4, n))
    Ti = np.linalg.inv(T)
    B, C = Ti @ B, C @ T
    B[:, nw:] *= 1e3
    D[:, nw:] *= 1e3
    C[nz:] *= 1e-3
    D[nz:] *= 1e-3
    return ct.ss(Ti @ A @ T, B, C, D), ny, nu


def test_scaled_plant_is_the_same_problem():
    P, ny, nu = _badly_scaled()
    sp = scale_plant(P, ny, nu, frequency=True)
    assert set(np.log2(np.concatenate([sp.t, sp.su, sp.sy])) % 1) == {0.0}  # powers of two
    w = np.logspace(-2, 2, 7)
    H = P.frequency_response(w).frdata
    Hs = sp.P.frequency_response(w / sp.omega0).frdata  # P_s(jω/ω₀) = P(jω) rescaled
    nz, nw = P.noutputs - ny, P.ninputs - nu
    Hs[:, nw:] *= (1.0 / sp.su)[None, :, None]
    Hs[nz:] *= (1.0 / sp.sy)[:, None, None]
    # (evaluating the unscaled data at jω itself rounds at ~1e-10 relative)
    np.testing.assert_allclose(Hs, H, rtol=1e-8, atol=1e-10 * np.abs(H).max())
    # a controller for the scaled plant, mapped back, gives the same closed loop w → z
    Ks = ct.rss(3, nu, ny, strictly_proper=False)
    Ks = ct.ss(Ks.A - 5 * np.eye(3), Ks.B, Ks.C, Ks.D)
    CLs = sp.P.lft(Ks, nu=nu, ny=ny)
    CL = P.lft(sp.controller(Ks), nu=nu, ny=ny)
    Gs = CLs.frequency_response(w / sp.omega0).frdata
    G = CL.frequency_response(w).frdata
    Gb = balanced(CL).frequency_response(w).frdata
    # the unscaled closed loop's own evaluation loses digits (1e-7 here); balanced, it
    # agrees with the scaled one to rounding
    np.testing.assert_allclose(Gs, Gb, rtol=1e-11, atol=1e-12 * np.abs(G).max())
    np.testing.assert_allclose(Gs, G, rtol=1e-5, atol=1e-6 * np.abs(G).max())


def test_state_gain_maps_back():
    P, ny, nu = _badly_scaled(1)
    sp = scale_plant(P, ny, nu, frequency=True)
    rng = np.random.default_rng(3)
    Fs = rng.standard_normal((nu, P.nstates))
    nw = P.ninputs - nu
    # the closed loop A + B2 F on the original states is similar to the scaled one (× ω₀)
    F = sp.state_gain(Fs)
    ev = np.sort_complex(np.linalg.eigvals(P.A + P.B[:, nw:] @ F))
    evs = np.sort_complex(np.linalg.eigvals(sp.P.A + sp.P.B[:, nw:] @ Fs) * sp.omega0)
    np.testing.assert_allclose(evs, ev, rtol=1e-9)


def test_balanced_realisation_keeps_the_norms():
    P, ny, nu = _badly_scaled(2)
    S = P[:P.noutputs - ny, :P.ninputs - nu]
    S = ct.ss(S.A, S.B, S.C, 0 * S.D)
    Sb = balanced(S)
    w = np.logspace(-4, 4, 4001)
    H = S.frequency_response(w).frdata
    f = np.einsum("ijk,ijk->k", H, H.conj()).real
    h2_freq = np.sqrt(np.trapezoid(f, w) / np.pi)  # tails beyond 1e±4 rad/s are < 1e-6
    assert syn.h2_norm(S) == pytest.approx(h2_freq, rel=1e-4)
    assert syn.h2_norm(Sb) == pytest.approx(syn.h2_norm(S), rel=1e-10)
    peak = max(np.linalg.svd(H[:, :, k], compute_uv=False)[0] for k in range(len(w)))
    assert hinf_norm(S) >= peak * (1 - 1e-9)
    assert hinf_norm(S) == pytest.approx(peak, rel=1e-3)


def test_lq_methods_agree_on_a_badly_scaled_plant():
    """LQR, LQG, H2 on a plant whose data span 16 decades: each cost equals its achieved
    norm (1e-8), LQG equals h2syn, and LQR's cost equals scipy's Riccati solution on the
    unscaled data (an independent solver)."""
    import scipy.linalg

    P, ny, nu = _badly_scaled(4)
    dp = design_plant_from_ss(P, ny, nu)
    lq = syn.lqr(dp)
    assert lq.h2 == pytest.approx(lq.gamma, rel=1e-8)
    nw, nz = P.ninputs - nu, P.noutputs - ny
    A, B1, B2, C1, D12 = P.A, P.B[:, :nw], P.B[:, nw:], P.C[:nz], P.D[:nz, nw:]
    S = scipy.linalg.solve_continuous_are(A, B2, C1.T @ C1, D12.T @ D12, s=C1.T @ D12)
    assert lq.gamma == pytest.approx(np.sqrt(np.trace(B1.T @ S @ B1)), rel=1e-6)
    g = syn.lqg(dp)
    assert g.h2 == pytest.approx(g.gamma, rel=1e-8)
    assert syn.h2(dp).h2 == pytest.approx(g.h2, rel=1e-8)
