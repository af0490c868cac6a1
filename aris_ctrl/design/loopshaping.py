"""H∞ loop shaping (McFarlane and Glover): robust stabilisation of a shaped plant.

The designer shapes the loop with weights, ``G_s = W2 G W1``, so that its singular values are
high where the loop must act and low where it must not (here: the classical isolation loop of
:mod:`aris_ctrl.design.classical` as ``W2``); the normalised-coprime-factor robust
stabilisation then finds the controller ``K∞`` that maximises the stability margin

    b(G_s, K∞) = 1 / ‖ [I; K∞] (I − G_s K∞)⁻¹ [I  G_s] ‖∞      (positive feedback),

the radius of the ball of coprime-factor perturbations the loop survives.  For a strictly
proper ``G_s = (A, B, C, 0)`` the optimum is explicit — no γ-iteration (Glover and McFarlane
1989): with the stabilising solutions of the control and filter Riccati equations

    Aᵀ X + X A − X B Bᵀ X + Cᵀ C = 0,      A Z + Z Aᵀ − Z Cᵀ C Z + B Bᵀ = 0,

``γ_min = 1/b_max = √(1 + ρ(X Z))``, and for ``γ > γ_min`` the central controller (positive
feedback; Skogestad and Postlethwaite 2005, eq. 9.75 with ``D = 0``) is

    A_K = A − B Bᵀ X + γ² (Lᵀ)⁻¹ Z Cᵀ C,   B_K = γ² (Lᵀ)⁻¹ Z Cᵀ,   C_K = Bᵀ X,   D_K = 0,
    L = (1 − γ²) I + X Z,

which achieves ``b = 1/γ``.  The controller of the loop is ``K = W1 K∞ W2``.

What the margin guarantees, loop at a time (Vinnicombe 2001, §3.3; Skogestad and
Postlethwaite, §9.4.2): with ``b = b(G_s, K∞)``, every channel keeps a gain margin of at
least ``(1 + b)/(1 − b)`` and a phase margin of at least ``2 arcsin b`` — the test of this
module checks it on a plant with known answers.  The shaping decides the performance (where
``|G_s|`` ≫ 1 the loop gain stays ≈ ``|G_s|`` within a factor set by γ); the robustification
only repairs the crossover (:func:`controller_gain_bound` says how far the gain may fall
where it is high).

References
----------
.. [1] D. C. McFarlane and K. Glover, "A loop shaping design procedure using H∞ synthesis",
   IEEE Trans. Automatic Control 37 (1992) 759–769.
.. [2] K. Glover and D. McFarlane, "Robust stabilization of normalized coprime factor plant
   descriptions with H∞-bounded uncertainty", IEEE Trans. Automatic Control 34 (1989)
   821–830.
.. [3] S. Skogestad and I. Postlethwaite, *Multivariable Feedback Control*, 2nd ed., Wiley
   2005, §9.4.
.. [4] G. Vinnicombe, *Uncertainty and Feedback: H∞ loop-shaping and the ν-gap metric*,
   Imperial College Press 2001.
.. [5] D. C. McFarlane and K. Glover, *Robust Controller Design Using Normalized Coprime
   Factor Plant Descriptions*, Lecture Notes in Control and Information Sciences 138,
   Springer 1990 (the bound of :func:`controller_gain_bound`).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import scipy.linalg

from ..errors import SynthesisError
from .loop import hinf_norm
from .scaling import balanced

__all__ = ["ncf_controller", "ncf_margin", "control_path", "shaped_plant",
           "loop_shaping_controller", "margin_bounds", "controller_gain_bound"]


def ncf_controller(Gs: ct.StateSpace, suboptimality: float = 1.1):
    """The McFarlane–Glover central controller for a strictly proper shaped plant.

    Parameters
    ----------
    Gs : control.StateSpace
        The shaped plant (``D = 0``), p outputs × m inputs, stabilisable and detectable.
    suboptimality : float
        γ / γ_min, > 1 (1.1: the usual choice; at 1 ``L`` is singular).

    Returns
    -------
    (K, gamma_min, gamma) : (control.StateSpace, float, float)
        ``K`` (m outputs × p inputs) for *positive* feedback ``u = K y`` around ``Gs``; its
        margin ``b(Gs, K)`` is ``1/gamma`` (:func:`ncf_margin` checks it).

    Raises
    ------
    SynthesisError
        When ``Gs`` has a feedthrough, ``suboptimality ≤ 1`` or a Riccati equation has no
        stabilising solution.
    """
    if not suboptimality > 1.0:
        raise SynthesisError(f"loop shaping: suboptimality must be > 1, got {suboptimality}",
                             method="hinf", status="suboptimality")
    if np.any(np.asarray(Gs.D) != 0):
        raise SynthesisError("loop shaping: the shaped plant must be strictly proper (D = 0)",
                             method="hinf", status="D != 0")
    G = balanced(Gs)
    A, B, C = (np.asarray(M, float) for M in (G.A, G.B, G.C))
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    try:
        X = scipy.linalg.solve_continuous_are(A, B, C.T @ C, np.eye(m))
        Z = scipy.linalg.solve_continuous_are(A.T, C.T, B @ B.T, np.eye(p))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SynthesisError(f"loop shaping: Riccati equation: {exc}", method="hinf",
                             status=str(exc)) from exc
    X, Z = (X + X.T) / 2, (Z + Z.T) / 2
    rho = float(np.max(np.abs(np.linalg.eigvals(X @ Z))))
    gmin = math.sqrt(1.0 + rho)
    g = suboptimality * gmin
    L = (1.0 - g ** 2) * np.eye(n) + X @ Z
    LiZC = np.linalg.solve(L.T, Z @ C.T)
    Ak = A - B @ B.T @ X + g ** 2 * LiZC @ C
    K = ct.ss(Ak, g ** 2 * LiZC, B.T @ X, np.zeros((m, p)))
    return balanced(K), gmin, g


def ncf_margin(Gs: ct.StateSpace, K: ct.StateSpace) -> float:
    """The achieved normalised-coprime-factor stability margin ``b(Gs, K)`` (positive
    feedback), from the closed loop itself (slycot ab13dd): 0 when the loop is unstable.

    ``1/b = ‖ [I; K] (I − Gs K)⁻¹ [I  Gs] ‖∞``, the map from the disturbances ``(d_y, d_u)``
    added at the plant's output and input to ``(y, u)``.
    """
    p, m = Gs.noutputs, Gs.ninputs
    # y = G (u + d_u) + d_y, u = K y: inputs [d_y (p), d_u (m), u (m)], outputs
    # [y (p), u (m), y (p) to the controller]
    A, B, C, D = (np.asarray(M, float) for M in (Gs.A, Gs.B, Gs.C, Gs.D))
    n = A.shape[0]
    Bp = np.hstack([np.zeros((n, p)), B, B])
    Cp = np.vstack([C, np.zeros((m, n)), C])
    Dp = np.block([[np.eye(p), D, D], [np.zeros((m, p)), np.zeros((m, m)), np.eye(m)],
                   [np.eye(p), D, D]])
    P = ct.ss(A, Bp, Cp, Dp)
    CL = P.lft(K, nu=m, ny=p)
    h = hinf_norm(CL)
    return 0.0 if not math.isfinite(h) else 1.0 / h


def margin_bounds(b: float) -> tuple[float, float]:
    """Loop-at-a-time margins that an NCF margin ``b`` guarantees: ``(gain margin in dB,
    phase margin in degrees)`` = ``(20 log10((1 + b)/(1 − b)), 2 arcsin b)``."""
    if not 0 < b < 1:
        raise SynthesisError(f"NCF margin must be in (0, 1), got {b}", method="hinf",
                             status="margin")
    return 20 * math.log10((1 + b) / (1 - b)), math.degrees(2 * math.asin(b))


def controller_gain_bound(sigma_shaped, gamma: float):
    """How much of the shaping survives the NCF step: the lower bound on ``σ(K∞)`` where the
    shaped plant's gain is high.

    Every controller that achieves ``b(G_s, K∞) ≥ 1/γ`` has, at each frequency where
    ``σ(G_s) > √(γ² − 1)`` (McFarlane and Glover 1990; Skogestad and Postlethwaite §9.4.2),

        σ(K∞) ≥ (σ(G_s) − √(γ² − 1)) / (√(γ² − 1) σ(G_s) + 1),

    which tends to ``1/√(γ² − 1)`` as ``σ(G_s) → ∞``: the loop gain ``σ(K∞ G_s)`` is kept
    only up to that factor (0.67 at γ = 1.80, 0.6 at 1.95), and the designer raises the
    shaping where the isolation needs it.

    Parameters
    ----------
    sigma_shaped : float or array
        ``σ(G_s(jω))`` (the smallest singular value, for the bound on ``σ_min(K∞)``).
    gamma : float
        The NCF γ the controller was built for (> 1).

    Returns
    -------
    float or array
        The bound, NaN where ``σ(G_s) ≤ √(γ² − 1)`` (no bound there).
    """
    r = math.sqrt(gamma ** 2 - 1.0)
    sg = np.asarray(sigma_shaped, float)
    return np.where(sg > r, (sg - r) / (r * sg + 1.0), np.nan)


def control_path(dp) -> ct.StateSpace:
    """The design plant's control path ``u → y`` (normalised), on its own states: the
    linear model, the coil lags and the delay's Padé term; the weights' states (which ``y``
    does not see) are left out, so the realisation is minimal where the plant is."""
    P = dp.P
    nw = P.ninputs - dp.ncon
    nz = P.noutputs - dp.nmeas
    # the blocks of aris_ctrl.design.plant.build_design_plant on the path u → y: the linear
    # model ("aris"), the coils' lag ("coils") and the delay's Padé term ("delay")
    own = [i for i, s in enumerate(P.state_labels) if s.startswith(("aris_", "coils_", "delay_"))]
    A = P.A[np.ix_(own, own)]
    B = P.B[np.ix_(own, range(nw, P.ninputs))]
    C = P.C[np.ix_(range(nz, P.noutputs), own)]
    D = P.D[nz:, nw:]
    return ct.ss(A, B, C, D)


def shaped_plant(dp, W2: ct.StateSpace) -> ct.StateSpace:
    """``G_s = W2 G`` on the design plant's control path (:func:`control_path`), with an
    exactly zero feedthrough where it has none."""
    Gs = W2 * control_path(dp)
    return ct.ss(Gs.A, Gs.B, Gs.C, np.zeros_like(Gs.D)) if np.abs(Gs.D).max() == 0 else Gs


def loop_shaping_controller(dp, W2: ct.StateSpace, suboptimality: float = 1.1):
    """``K = K∞ W2`` for the design plant, with the shaped plant ``G_s = W2 G``.

    Parameters
    ----------
    dp : DesignPlant
    W2 : control.StateSpace
        The output shaping, 6 × 12 on the normalised signals ``y → (shaped)``; ``−W2`` is a
        stabilising classical controller ``y → u`` of the positive-feedback loop (so that
        ``u = −(W2 G) u`` is the classical loop).
    suboptimality : float
        γ / γ_min.

    Returns
    -------
    (K, info) : (control.StateSpace, dict)
        ``K`` maps the normalised measurements to the normalised commands (positive
        feedback, as every controller of :mod:`aris_ctrl.design.synthesis`); ``info`` holds
        ``gamma_min``, ``gamma``, ``ncf_margin`` (achieved, from the closed loop) and
        ``ncf_margin_claimed`` (``1/gamma``).
    """
    Gs = shaped_plant(dp, W2)
    Kinf, gmin, g = ncf_controller(Gs, suboptimality)
    b = ncf_margin(Gs, Kinf)
    K = balanced(Kinf * W2)
    return K, {"gamma_min": gmin, "gamma": g, "ncf_margin": b, "ncf_margin_claimed": 1.0 / g,
               "shaped_plant_order": Gs.nstates}
