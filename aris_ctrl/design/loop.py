"""The loop around a synthesized controller: norms, discretization, stability margins and
the linear closed loop in the nonlinear validation's state order.

The closed loop itself is built once, by :meth:`aris_ctrl.design.plant.DesignPlant.closed_loop`
(``control.interconnect`` of the design's linear plant, the coil lags and the controller);
:func:`closed_loop_matrices` re-orders that same system's states for the validation.

References
----------
K. Zhou, J. C. Doyle and K. Glover, *Robust and Optimal Control*, Prentice Hall, 1996
(norms, §4; the return difference and multivariable margins, §9).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from ..conventions import STATOR_INPUT_NAMES
from .plant import ACC_NAMES, DesignPlant
from .scaling import balanced

__all__ = ["hinf_norm", "h2_norm", "discretize", "stability_margins", "closed_loop_matrices"]


def hinf_norm(sys: ct.StateSpace, tol: float = 1e-8) -> float:
    """H∞ norm (``inf`` when unstable), slycot ab13dd with a tight tolerance, on the
    balanced realisation (:func:`aris_ctrl.design.scaling.balanced`)."""
    if sys.nstates and np.max(np.linalg.eigvals(sys.A).real) >= 0:
        return math.inf
    if sys.nstates == 0:
        return float(np.linalg.norm(sys.D, 2))
    return float(ct.system_norm(balanced(sys), p="inf", tol=tol, print_warning=False))


def h2_norm(sys: ct.StateSpace) -> float:
    """H2 norm (``inf`` when unstable or with a direct feedthrough): slycot ab13bd on the
    balanced realisation.  (A controllability-Gramian Lyapunov solve on the raw ARIS closed
    loop, eigenvector condition 6e16, was 0.7 % off; balanced, the Gramian, the observability
    Gramian and ab13bd agree to 1e-7.)"""
    if np.any(sys.D != 0):
        return math.inf
    if sys.nstates == 0:
        return 0.0
    if np.max(np.linalg.eigvals(sys.A).real) >= 0:
        return math.inf
    return float(ct.system_norm(balanced(sys), p=2))


def discretize(K: ct.StateSpace, dt: float, method: str = "tustin") -> ct.StateSpace:
    """The controller sampled at ``dt`` (``control.sample_system``), names kept."""
    Kd = ct.sample_system(K, dt, method=method)
    return ct.ss(Kd.A, Kd.B, Kd.C, Kd.D, dt=dt, inputs=list(K.input_labels),
                 outputs=list(K.output_labels), name=f"{K.name}_d")


def stability_margins(dp: DesignPlant, K_phys: ct.StateSpace, freqs_hz=None) -> dict:
    """Margins of the loop broken at the coil commands (physical controller, 8 coils).

    Returns the multivariable disk margin ``α = min_ω σ_min(I + L(jω))`` (simultaneous gain
    margin ``[1/(1+α), 1/(1−α)]``, phase margin ``2 asin(α/2)``) and loop-at-a-time gain and
    phase margins of each coil (the other loops closed).
    """
    G = dp.analysis_plant()
    n = dp.n_act
    meas = list(dp.measurement_names)
    cmds = list(dp.command_names)
    Gu = G[[list(G.output_labels).index(m) for m in meas],
           [list(G.input_labels).index(c) for c in cmds]]
    dt = K_phys.dt
    if dt not in (0, None):
        Gu = ct.sample_system(ct.ss(Gu.A, Gu.B, Gu.C, Gu.D), dt, method="zoh")
    f = np.logspace(-3, np.log10(0.45 / dt) if dt else 3, 400) if freqs_hz is None else \
        np.asarray(freqs_hz)
    L = ct.ss(K_phys.A, K_phys.B, K_phys.C, K_phys.D, dt=K_phys.dt) * ct.ss(
        Gu.A, Gu.B, Gu.C, Gu.D, dt=Gu.dt)
    Lf = L.frequency_response(2 * np.pi * f).frdata  # (n, n, nf); L = K G with u → −u feedback
    # the controller's sign convention: u = K y (positive feedback), so the return difference
    # is I − L
    smin = np.array([np.linalg.svd(np.eye(n) - Lf[:, :, k], compute_uv=False).min()
                     for k in range(len(f))])
    alpha = float(smin.min())
    out = {"disk_alpha": alpha,
           "disk_gain_margin": [1.0 / (1.0 + alpha), (1.0 / (1.0 - alpha)) if alpha < 1
                                else math.inf],
           "disk_phase_margin_deg": math.degrees(2 * math.asin(min(alpha / 2, 1.0))),
           "disk_frequency_hz": float(f[int(np.argmin(smin))])}
    gms, pms = [], []
    for i in range(n):
        # loop i broken, others closed: L_i = −[ (I − L)^-1 ... ]; use the SISO formula
        # l_i(jω) = 1 − 1/[(I − L)^{-1}]_ii
        li = np.array([1.0 - 1.0 / np.linalg.inv(np.eye(n) - Lf[:, :, k])[i, i]
                       for k in range(len(f))])
        gm, pm = _siso_margins(-li, f)
        gms.append(gm)
        pms.append(pm)
    out["loop_gain_margins_db"] = gms
    out["loop_phase_margins_deg"] = pms
    return out


def _siso_margins(l: np.ndarray, f: np.ndarray):
    """Gain (dB) and phase (deg) margins of a negative-feedback loop gain sampled on ``f``:
    the smallest over every crossing of |l| = 1 (phase) and of ∠l = ±180° with |l| < 1."""
    mag = np.abs(l)
    pm = math.inf
    for k in range(len(f) - 1):
        if (mag[k] - 1) * (mag[k + 1] - 1) <= 0 and mag[k] != mag[k + 1]:
            t = (1 - mag[k]) / (mag[k + 1] - mag[k])
            z = l[k] + t * (l[k + 1] - l[k])
            pm = min(pm, 180.0 - abs(math.degrees(np.angle(z))))
    gm = math.inf
    im = l.imag
    for k in range(len(f) - 1):
        if im[k] * im[k + 1] <= 0 and im[k] != im[k + 1]:
            t = -im[k] / (im[k + 1] - im[k])
            re = l[k].real + t * (l[k + 1].real - l[k].real)
            if -1 < re < 0:
                gm = min(gm, -20 * math.log10(-re))
    return float(gm), float(pm)


def closed_loop_matrices(dp: DesignPlant, K) -> tuple:
    """The linear closed loop in the validation's state order ``z = [x, x_K, f]``:
    ``ż = A z + B a_s``, ``a = C z + D a_s`` (a continuous controller ``K``).

    Parameters
    ----------
    dp : DesignPlant
    K : control.StateSpace
        The physical controller (measurements → coil currents), continuous.

    Returns
    -------
    A : ndarray (12 + n_K + n, 12 + n_K + n)
    B : ndarray (·, 6)
        From the stator's acceleration (:data:`~aris_ctrl.conventions.STATOR_INPUT_NAMES`).
    C : ndarray (6, ·)
        To the flotor's absolute acceleration (``acc_x … alpha_z``).
    D : ndarray (6, 6)

    Notes
    -----
    :meth:`DesignPlant.closed_loop` orders its states ``[x (12), s (n coil lags), x_K]``
    with the coil force ``f = k_f s``; here ``z = T ξ`` with ``T`` that permutation and
    scaling, so ``A = T A_cl T⁻¹``, ``B = T B_cl``, ``C = C_cl T⁻¹``.
    """
    CL = dp.closed_loop(K)
    ins, outs = list(CL.input_labels), list(CL.output_labels)
    si = [ins.index(s) for s in STATOR_INPUT_NAMES]
    ai = [outs.index(a) for a in ACC_NAMES]
    n, nk = dp.n_act, int(np.asarray(K.A).shape[0])
    N = 12 + n + nk
    if CL.nstates != N:
        raise ValueError(f"closed loop has {CL.nstates} states, expected 12 + {n} + {nk}")
    T = np.zeros((N, N))
    T[:12, :12] = np.eye(12)
    T[12:12 + nk, 12 + n:] = np.eye(nk)
    T[12 + nk:, 12:12 + n] = dp.actuators.force_per_ampere * np.eye(n)
    Ti = np.linalg.inv(T)
    A, B, C, D = (np.asarray(M) for M in (CL.A, CL.B, CL.C, CL.D))
    return T @ A @ Ti, T @ B[:, si], C[ai] @ Ti, D[np.ix_(ai, si)]
