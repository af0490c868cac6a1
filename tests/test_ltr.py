"""Loop transfer recovery (aris_ctrl.design.ltr, synthesis.lqg's ltr_q): the LQG loop at
the plant input tends to the LQR loop as q grows on a minimum-phase plant, not on a
non-minimum-phase one, and the LQR loop keeps Kalman's guaranteed disk margin."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
import scipy.linalg

from aris_ctrl.design import synthesis as syn
from aris_ctrl.design.ltr import input_loops, recovery_noise
from aris_ctrl.design.plant import ActuatorData, DesignPlant, SensorData, Weights
from aris_ctrl.errors import ArisError

W = np.logspace(-2, 2, 200)


def _plant(zero):
    """(s − zero)/((s + 1)(s + 2)) in controllable form."""
    A = np.array([[0.0, 1.0], [-2.0, -3.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[-zero, 1.0]])
    return A, B, C


def _lqg_gains(A, B, C, q):
    K, _, _ = ct.lqr(A, B, C.T @ C, 0.01 * np.eye(1))
    Bn = recovery_noise(0.1 * np.eye(2), B, q)  # some process noise of its own
    P = scipy.linalg.solve_continuous_are(A.T, C.T, Bn @ Bn.T, 1e-2 * np.eye(1))
    return K, P @ C.T / 1e-2


def _recovery_error(zero, q):
    A, B, C = _plant(zero)
    K, L = _lqg_gains(A, B, C, q)
    Lsf, Lof = input_loops(A, B, C, K, L, W)
    return float(np.max(np.abs(Lof - Lsf) / np.maximum(1.0, np.abs(Lsf)))), Lsf, Lof


def test_recovery_on_a_minimum_phase_plant():
    errs = [_recovery_error(-3.0, q)[0] for q in (0.0, 10.0, 100.0, 1000.0)]
    assert all(b < a for a, b in zip(errs, errs[1:], strict=False)), errs
    assert errs[0] > 0.1 and errs[-1] < 0.01, errs
    # Kalman's guarantee: |1 + L_LQR| ≥ 1 (R scalar), so the LQR loop's balanced disk
    # margin is ≥ 2/3; the recovered loop's comes within 1 % of it
    _, Lsf, Lof = _recovery_error(-3.0, 1000.0)
    assert np.min(np.abs(1 + Lsf[:, 0, 0])) >= 1 - 1e-9
    dm_sf = np.min(2 / np.abs((1 - Lsf[:, 0, 0]) / (1 + Lsf[:, 0, 0])))
    dm_of = np.min(2 / np.abs((1 - Lof[:, 0, 0]) / (1 + Lof[:, 0, 0])))
    assert dm_sf >= 2 / 3
    assert dm_of == pytest.approx(dm_sf, rel=1e-2)


def test_no_recovery_with_a_right_half_plane_zero():
    err = _recovery_error(3.0, 1000.0)[0]
    assert err > 0.1


def test_recovery_noise_shape_and_errors():
    B1, B2 = np.ones((3, 2)), np.arange(3.0)[:, None]
    assert recovery_noise(B1, B2, 0.0).shape == (3, 2)
    N = recovery_noise(B1, B2, 2.0)
    np.testing.assert_allclose(N @ N.T, B1 @ B1.T + 4.0 * B2 @ B2.T)
    with pytest.raises(ArisError):
        recovery_noise(B1, B2, -1.0)


def _toy_dp():
    """A lightly damped oscillator with white process noise at its input, a position
    measurement and an effort weight (the LQ problem of test_synthesis's toy)."""
    A = np.array([[0.0, 1.0], [-1.0, -0.2]])
    B1 = np.array([[0.0, 0.0], [1.0, 0.0]])
    B2 = np.array([[0.0], [1.0]])
    C1 = np.array([[1.0, 0.0], [0.0, 0.0]])
    D12 = np.array([[0.0], [0.1]])
    C2 = np.array([[1.0, 0.0]])
    D21 = np.array([[0.0, 0.1]])
    P = ct.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
              np.block([[np.zeros((2, 2)), D12], [D21, np.zeros((1, 1))]]))
    return DesignPlant(P=P, nmeas=1, ncon=1, w_names=("w", "n"), u_names=("u",),
                       z_names=("z1", "z2"), y_names=("y",), linear=P, measurement_names=("y",),
                       command_names=("i",), S_y=np.eye(1), S_u=np.eye(1),
                       actuators=ActuatorData(), sensors=SensorData(), disturbance=None,
                       weights=Weights(), info={})


def test_synthesis_lqg_recovers_the_lqr_loop():
    """Through synthesis.lqg (scaled realisation and all): the LQG loop broken at the control
    approaches synthesis.lqr's as ltr_q grows, and the cost reported is the achieved one."""
    dp = _toy_dp()
    A, B2, C2 = dp.P.A, dp.P.B[:, 2:], dp.P.C[2:]
    F = -syn.lqr(dp).controller.D  # u = −F x
    G = ct.ss(A, B2, C2, 0)
    w = np.logspace(-2, 1.5, 150)
    Lsf = np.array([(F @ np.linalg.solve(1j * x * np.eye(2) - A, B2))[0, 0] for x in w])
    errs = []
    for q in (0.0, 10.0, 1e4):  # the error falls like q^(-1/2) (relative degree 2)
        r = syn.lqg(dp, ltr_q=q)
        Lof = -(r.controller * G).frequency_response(w).complex.ravel()  # positive feedback
        errs.append(float(np.max(np.abs(Lof - Lsf) / np.maximum(1.0, np.abs(Lsf)))))
        if q > 0:
            assert r.gamma == pytest.approx(r.h2, rel=1e-9)
    assert errs[0] > errs[1] > errs[2] and errs[2] < 0.02, errs
