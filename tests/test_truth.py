"""The truth model (reference §3) against an independent Newton–Euler solution and the
conservation of momentum."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from aris_ctrl.analysis.simulate import Signal, initial_state, simulate_truth


def _newton_euler(model, t, force_of_t, point, frame, x0):
    """Rigid body in zero g written by hand: m r̈ = F, I ω̇ + ω × I ω = M (body axes);
    attitude as a 3×3 DCM integrated with Ṙ = R [ω×]."""
    m, I = model.flotor.mass, model.flotor.inertia
    Iinv = np.linalg.inv(I)
    R0 = Rotation.from_euler("XYZ", x0[3:6]).as_matrix()  # body 1-2-3 from H

    def f(_t, y):
        v, R, w = y[3:6], y[6:15].reshape(3, 3), y[15:18]
        fb = force_of_t(_t)
        F_H = R @ fb if frame == "flotor" else fb
        F_B = fb if frame == "flotor" else R.T @ fb
        M_B = np.cross(point, F_B)
        wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        return np.concatenate([v, F_H / m, (R @ wx).ravel(),
                               Iinv @ (M_B - np.cross(w, I @ w))])

    y0 = np.concatenate([x0[0:3], x0[6:9], R0.ravel(), x0[9:12]])
    sol = solve_ivp(f, (t[0], t[-1]), y0, t_eval=t, rtol=1e-12, atol=1e-13, method="DOP853")
    return sol.y.T


@pytest.mark.parametrize("kind, frame", [("constant", "flotor"), ("sine", "flotor"),
                                         ("constant", "stator"), ("sine", "stator")])
def test_truth_matches_independent_newton_euler(nominal_model, truth, kind, frame):
    """The reference's test force (1 lbf along F1 at 0.5 ft along F1, F2, F3; constant or at
    0.2 rad/s), with its direction fixed in the flotor or in the stator."""
    t = np.linspace(0.0, 10.0, 201)
    sig = Signal.constant(1.0) if kind == "constant" else Signal.sine(1.0, 0.2)
    x0 = initial_state(theta=(0.01, -0.02, 0.03), w=(0.002, -0.001, 0.003))
    res = simulate_truth(truth, t, {"fd_x": sig}, x0=x0, dist_frame=frame)
    ref = _newton_euler(nominal_model, t, lambda tt: np.array([float(sig(tt)[0]), 0, 0]),
                        np.array([0.5, 0.5, 0.5]), frame, x0)
    scale = np.abs(ref[:, 0:3]).max()
    assert np.abs(res.x[:, 0:3] - ref[:, 0:3]).max() <= 1e-9 * scale
    R_ours = Rotation.from_euler("XYZ", res.x[:, 3:6]).as_matrix().reshape(len(t), 9)
    assert np.abs(R_ours - ref[:, 6:15]).max() <= 1e-9
    assert np.abs(res.x[:, 9:12] - ref[:, 15:18]).max() <= 1e-10
    # the constant force gives the textbook CoM motion (1 lbf / 38.7 slug)
    if kind == "constant" and frame == "stator":
        a = 1.0 / nominal_model.flotor.mass
        assert np.allclose(res.x[:, 0], 0.5 * a * t**2, rtol=1e-9, atol=1e-12)


def test_truth_conserves_momentum_when_unforced(nominal_model, truth):
    """Force off: linear momentum m v and angular momentum R I ω (H axes) stay constant."""
    t = np.linspace(0.0, 30.0, 301)
    x0 = initial_state(v=(0.01, -0.02, 0.005), w=(0.02, 0.05, -0.03))
    res = simulate_truth(truth, t, {}, x0=x0)
    m, I = nominal_model.flotor.mass, nominal_model.flotor.inertia
    p = m * res.x[:, 6:9]
    R = Rotation.from_euler("XYZ", res.x[:, 3:6]).as_matrix()
    h = np.einsum("nij,jk,nk->ni", R, I, res.x[:, 9:12])
    assert np.abs(p - p[0]).max() <= 1e-12 * np.abs(p[0]).max()
    assert np.abs(h - h[0]).max() <= 1e-9 * np.abs(h[0]).max()
    # ω does change (the body tumbles): the check above is not trivial
    assert np.abs(res.x[:, 9:12] - x0[9:12]).max() > 1e-3
