"""H∞ output feedback by LMIs in the projection form, with a controller that does not depend
on rounding.

The method (Gahinet & Apkarian 1994 [1]_)
-----------------------------------------
For the generalized plant ``P = [A B1 B2; C1 D11 D12; C2 D21 0]`` (n states) an n-th order
controller with closed-loop H∞ norm < γ exists iff there are symmetric ``R, S`` (n × n) with::

    [N_R 0]ᵀ [ AR + RAᵀ   RC1ᵀ   B1   ] [N_R 0]
    [ 0  I ]  [ C1R       −γI    D11  ] [ 0  I ]  ≺ 0,    N_R = basis of ker [B2ᵀ D12ᵀ],
              [ B1ᵀ       D11ᵀ   −γI  ]

    [N_S 0]ᵀ [ AᵀS + SA   SB1    C1ᵀ  ] [N_S 0]
    [ 0  I ]  [ B1ᵀS      −γI    D11ᵀ ] [ 0  I ]  ≺ 0,    N_S = basis of ker [C2 D21],
              [ C1        D11    −γI  ]

    [ R  I ]
    [ I  S ]  ⪰ 0.

Only R, S and γ are unknown: n(n+1) scalars, blocks of about n + nz and n + nw, instead of the
2n + nw + nz block and the extra (n + nu)(n + ny) controller unknowns of the change of
variables.

Why the textbook reconstruction is fragile, and what is done instead
--------------------------------------------------------------------
At the optimum γ* the coupling ``[R I; I S]`` is singular (``I − RS`` has eigenvalues at 0)
and the projected inequalities are active: the controller built from ``M Nᵀ = I − RS`` divides
by those vanishing eigenvalues, and the closed-loop Lyapunov inequality holds only to the
solver's tolerance.  Which side of zero the rounding falls decides whether the controller
stabilises: the Intel/AMD difference of issue 14.  Here:

1. **γ\\*** is found first (minimise γ; R, S bounded, ``‖R‖, ‖S‖ ≤ bound``, so the
   interior-point iterates cannot run off along a degenerate direction).
2. At ``γ₁ = (1 + δ) γ*`` a **centring problem** is solved: maximise the margin τ with which
   both projected inequalities hold (``≺ −τ I``) and the coupling holds
   (``[R I; I S] ⪰ τ I``), R, S bounded.  The solution is strictly inside the feasible set by
   a margin that is a property of the problem, not of the solver's last iterate.
3. The closed-loop Lyapunov matrix ``X_cl = [S, S − R⁻¹; S − R⁻¹, S − R⁻¹]`` (its inverse's
   leading block is R) turns the bounded-real lemma into ``Θ + ΓΩΛ + (ΓΩΛ)ᵀ ≺ 0``, affine in
   ``Ω = [A_K B_K; C_K D_K]``; Ω is the **explicit solution** of Iwasaki & Skelton [2]_,
   ``Ω = −ρ Γᵀ Φ Λᵀ (Λ Φ Λᵀ)⁻¹``, ``Φ = (ρ ΓΓᵀ − Θ)⁻¹``, with ρ twice the smallest value that
   makes Φ positive definite (no second LMI).
4. The controller is **verified** on the plant it was designed for (closed-loop poles, the
   H∞ norm by slycot ab13dd, at most ``(1 + tol) γ₁``).  On failure δ is doubled (at most
   ``retries`` times, from 0.25 %: 0.5 %, 1 %, … 16 %), and only then is
   :class:`~aris_ctrl.errors.SynthesisError` raised.

Large plants: the two-step form (:func:`hinf_decoupled`, ``hinf_lmi(decoupled=True)``)
------------------------------------------------------------------------------------
On ``hinf_default``'s 54-state design plant the joint problem above costs about 19 CPU-s
per Clarabel iteration (the 2n × 2n coupling cone: Clarabel keeps each cone's scaling as a
dense block of (size(size+1)/2)² entries, 5886² here) and 25–40 iterations, and with
Clarabel's default equilibration its first step fails (NumericalError).  At a fixed
``γ₁ = (1 + δ) γ₀`` (γ₀ from sb10ad) the LMIs are solved filter side first, then control
side with ``R ⪰ S⁻¹`` (:func:`decoupled_projection`): n × n and projected cones only, about
3 CPU-s per iteration there.  States the controller knows exactly (:func:`known_states`)
are taken out of S.

References
----------
.. [1] P. Gahinet and P. Apkarian, "A linear matrix inequality approach to H∞ control",
   *Int. J. Robust Nonlinear Control* 4 (1994) 421–448.
.. [2] T. Iwasaki and R. E. Skelton, "All controllers for the general H∞ control problem:
   LMI existence conditions and state space formulas", *Automatica* 30 (1994) 1307–1317;
   R. E. Skelton, T. Iwasaki, K. Grigoriadis, *A Unified Algebraic Approach to Linear
   Control Design*, Taylor & Francis 1998, Thm 2.3.12.
.. [3] P. Gahinet, "Explicit controller formulas for LMI-based H∞ synthesis",
   *Automatica* 32 (1996) 1007–1014.
.. [4] C. Scherer, P. Gahinet, M. Chilali, "Multiobjective output-feedback control via LMI
   optimization", *IEEE Trans. Automat. Control* 42 (1997) 896–911.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import control as ct
import numpy as np
import scipy.linalg

from ..errors import SynthesisError
from .scaling import ScaledPlant, balanced, scale_plant

__all__ = ["ProjectionSolution", "projection_lmi", "decoupled_projection",
           "controller_from_projection", "hinf_decoupled", "known_states",
           "hinf_projection", "null_basis", "closed_loop_hinf", "basic_lmi_solution",
           "design_plant_from_ss"]

#: Clarabel settings.  Its chordal decomposition (on by default) splits these dense LMIs
#: into overlapping cones and then stops at the first iteration with "NumericalError" on the
#: ARIS plants; without it the same problems solve.  On a solver error the solve is repeated
#: once with QDLDL instead of faer (the two factorizations fail on different problems).
CLARABEL_SETTINGS: dict = {"chordal_decomposition_enable": False}


def design_plant_from_ss(P: ct.StateSpace, nmeas: int, ncon: int):
    """A :class:`~aris_ctrl.design.plant.DesignPlant` around any generalized plant ``P``
    (``nmeas`` last outputs, ``ncon`` last inputs; generic signal names, identity unit
    maps), so that the synthesis functions of :mod:`aris_ctrl.design.synthesis` accept it."""
    from .plant import ActuatorData, DesignPlant, SensorData, Weights

    nw, nz = P.ninputs - ncon, P.noutputs - nmeas
    return DesignPlant(P=P, nmeas=nmeas, ncon=ncon, w_names=tuple(f"w{i}" for i in range(nw)),
                       u_names=tuple(f"u{i}" for i in range(ncon)),
                       z_names=tuple(f"z{i}" for i in range(nz)),
                       y_names=tuple(f"y{i}" for i in range(nmeas)), linear=P,
                       measurement_names=(), command_names=(), S_y=np.eye(nmeas),
                       S_u=np.eye(ncon), actuators=ActuatorData(), sensors=SensorData(),
                       disturbance=None, weights=Weights(), info={"nw": nw, "nz": nz})


def null_basis(M: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Orthonormal basis of ``ker M`` (columns), from the SVD."""
    return scipy.linalg.null_space(M, rcond=rtol)


def _range_factor(M: np.ndarray, rtol: float = 1e-12) -> np.ndarray:
    """``F`` with ``F Fᵀ = M Mᵀ`` and as many columns as ``M`` has rank (``U Σ`` of its SVD)."""
    if M.size == 0:
        return M
    U, sv, _ = np.linalg.svd(M, full_matrices=False)
    r = int(np.sum(sv > rtol * max(sv[0], 1e-300)))
    return U[:, :r] * sv[None, :r]


def _sym(M):
    return (M + M.T) / 2


def _solve(prob, time_limit: float, attempts=({}, {"direct_solve_method": "qdldl"})):
    import cvxpy as cp

    t0 = time.perf_counter()
    err = None
    for extra in attempts:
        try:
            with warnings.catch_warnings():  # "inaccurate" is in the status, and verified
                warnings.simplefilter("ignore", UserWarning)
                prob.solve(solver=cp.CLARABEL, time_limit=float(time_limit),
                           **{**CLARABEL_SETTINGS, **extra})
        except cp.error.SolverError as exc:
            err = str(exc)
            continue
        return prob.status, None, time.perf_counter() - t0
    return "solver_error", err, time.perf_counter() - t0


@dataclass
class ProjectionSolution:
    """R, S of the projection LMIs at a γ, with what the solver said.

    Attributes
    ----------
    gamma : float
        The γ of the inequalities (γ* when minimised, γ₁ after centring).
    R, S : ndarray, shape (n, n)
    margin : float
        τ: the inequalities hold with ``≺ −τ I`` and the coupling with ``⪰ τ I``.
    info : dict
    """

    gamma: float
    R: np.ndarray
    S: np.ndarray
    margin: float
    info: dict = field(default_factory=dict)


def _projected(blocks, R, S, g):
    """The projected inequalities' blocks: ``[T11 T12; T12ᵀ −γI] ≺ 0`` (control side, in R)
    and ``[U11 U12; U12ᵀ −γI] ≺ 0`` (filter side, in S), with T11, U11 affine in R, S, γ.

    ``[N_R 0; 0 I]ᵀ M_R [N_R 0; 0 I]`` with ``M_R`` over (x, z, w), written blockwise.  The
    off-diagonal block ``T12 = N_Rᵀ[B1; D11]`` is data: ``[T11 T12; T12ᵀ −γI] ≺ 0`` is
    ``T11 + T12 T12ᵀ/γ ≺ 0``, so T12 is replaced by its rank-r factor ``U Σ`` (exact; drops
    the noise inputs, which have no B1/D11 column, from this block — and the effort outputs,
    which have no C1/D11 row, from the other)."""
    A, B1, B2, C1, C2, D11, D12, D21, _D22 = blocks
    n = A.shape[0]
    NR = null_basis(np.hstack([B2.T, D12.T]))  # (n + nz) × kR
    NS = null_basis(np.hstack([C2, D21]))  # (n + nw) × kS
    NRx, NRz = NR[:n], NR[n:]
    NSx, NSw = NS[:n], NS[n:]
    T12 = _range_factor(NRx.T @ B1 + NRz.T @ D11)
    U12 = _range_factor(NSx.T @ C1.T + NSw.T @ D11.T)
    T11 = NRx.T @ (A @ R + R @ A.T) @ NRx + NRx.T @ R @ C1.T @ NRz + NRz.T @ C1 @ R @ NRx \
        - g * (NRz.T @ NRz)
    U11 = NSx.T @ (A.T @ S + S @ A) @ NSx + NSx.T @ S @ B1 @ NSw + NSw.T @ B1.T @ S @ NSx \
        - g * (NSw.T @ NSw)
    return T11, T12, U11, U12


def projection_lmi(blocks, gamma: float | None = None, *, bound: float = 1e6,
                   penalty: float = 0.0,
                   eps: float = 1e-9, time_limit: float = 600.0) -> ProjectionSolution:
    """Solve the projection-form H∞ LMIs ([1]_) on the (scaled) plant data.

    Parameters
    ----------
    blocks : tuple
        ``A, B1, B2, C1, C2, D11, D12, D21, D22`` (``D22 = 0``).
    gamma : float, optional
        None: minimise γ (margin ``eps``).  A number: maximise the margin τ at that γ.
    bound : float
        ``R ⪯ bound·I``, ``S ⪯ bound·I`` (the data are scaled to order one).
    eps : float
        Strictness of the inequalities when γ is minimised.
    time_limit : float
        Seconds, per solve.

    Returns
    -------
    ProjectionSolution

    Raises
    ------
    SynthesisError
        When the solver reports anything but (inaccurate-)optimal.
    """
    import cvxpy as cp

    n = blocks[0].shape[0]
    R = cp.Variable((n, n), symmetric=True)
    S = cp.Variable((n, n), symmetric=True)
    minimise = gamma is None
    g = cp.Variable() if minimise else float(gamma)
    tau = eps if minimise else cp.Variable()
    T11, T12, U11, U12 = _projected(blocks, R, S, g)
    rw, rz = T12.shape[1], U12.shape[1]
    LR = cp.bmat([[T11, T12], [T12.T, -g * np.eye(rw)]])
    LS = cp.bmat([[U11, U12], [U12.T, -g * np.eye(rz)]])
    I_n = np.eye(n)
    sizes = [T11.shape[0] + rw, U11.shape[0] + rz, 2 * n]
    cons = [_sym(LR) << -tau * np.eye(sizes[0]), _sym(LS) << -tau * np.eye(sizes[1]),
            cp.bmat([[R, I_n], [I_n, S]]) >> tau * np.eye(2 * n)]
    if penalty:  # soft bound: γ + μ (tr R + tr S)/n  (no extra cones)
        pen = penalty * (cp.trace(R) + cp.trace(S)) / n
    else:
        cons += [R << bound * I_n, S << bound * I_n]
        pen = 0
    if minimise:
        prob = cp.Problem(cp.Minimize(g + pen), cons)
    else:
        prob = cp.Problem(cp.Maximize(tau - pen), cons + [tau <= 1.0])
    status, err, dt = _solve(prob, time_limit)
    info = {"status": status, "time": dt, "lmi_sizes": sizes,
            "iterations": prob.solver_stats.num_iters if prob.solver_stats else None}
    if status not in ("optimal", "optimal_inaccurate") or R.value is None:
        raise SynthesisError(f"projection LMI ({'min γ' if minimise else 'centring'}): "
                             f"{status} ({err or 'no solution'})", status=status,
                             method="hinf_lmi")
    gam = float(g.value) if minimise else float(gamma)
    return ProjectionSolution(gamma=gam, R=_sym(R.value), S=_sym(S.value),
                              margin=float(tau if minimise else tau.value), info=info)


#: Clarabel settings of the two-step LMIs: Ruiz equilibration off first.  On the 54-state
#: design plant Clarabel's equilibration (its default) turns initial residuals of 0.3 / 0.06
#: into 10 / 165 and the first step fails (NumericalError, step length 0); without it the
#: iterations proceed.  The default settings are the fallback.
DECOUPLED_ATTEMPTS = ({"equilibrate_enable": False}, {}, {"direct_solve_method": "qdldl"})


def known_states(blocks) -> list[int]:
    """Indices of the states the controller knows exactly: driven by u alone and driving
    nothing else (``B1``, ``C2`` zero there, ``A`` zero between them and the rest) — on
    the ARIS design plant the effort weight's fast pole (6 states at 5027 rad/s).  Their
    estimation error is zero, so the filter-side S is unbounded along them (module notes
    of :func:`decoupled_projection`)."""
    A, B1, _B2, _C1, C2, *_ = blocks
    n = A.shape[0]
    E = [i for i in range(n) if not B1[i].any() and not C2[:, i].any()]
    while True:  # drop candidates coupled to the rest through A
        O = np.setdiff1d(np.arange(n), E)
        keep = [i for i in E if not A[O, i].any() and not A[i, O].any()]
        if keep == E:
            return E
        E = keep


def decoupled_projection(blocks, gamma: float, *, bound: float = 1e4,
                         filter_margin: float = 1e-2,
                         time_limit: float = 600.0) -> ProjectionSolution:
    """The projection LMIs at a fixed γ, solved in two steps: the filter side (S), then the
    control side (R) with the coupling ``R ⪰ S⁻¹`` for that S.

    The joint problem couples R and S only through ``[R I; I S] ⪰ 0``, a 2n × 2n cone that
    dominates the interior-point cost (Clarabel's KKT system holds each cone's scaling as a
    dense block of ``(size(size+1)/2)²`` entries: on the 54-state design plant 5886² for the
    coupling against 2628² and 2211² for the projected inequalities at fixed γ).  Here only
    n × n and projected cones appear:

    1. ``max τ_S``: ``Φ_S(S) ⪯ −τ_S I``, ``τ_S I ⪯ S ⪯ bound·I``, ``τ_S ≤ 1``;
    2. ``max t``: ``Φ_S(S) ⪯ −filter_margin·τ_S I``, ``t I ⪯ S ⪯ bound·I`` (S large, so
       that ``S⁻¹ ⪯ I/t`` is small);
    3. ``max τ``: ``Φ_R(R) ⪯ −τ I``, ``R − S⁻¹ ⪰ τ I``, ``R ⪯ bound·I``, ``τ ≤ 1``,

    with ``Φ_R = T11 + T12 T12ᵀ/γ`` and ``Φ_S = U11 + U12 U12ᵀ/γ`` (:func:`_projected`, the
    Schur complements at fixed γ).  ``R − S⁻¹ ⪰ τ I`` is the coupling with a margin.  Since
    the constraint ``R ⪰ S⁻¹`` only weakens as S grows, the scheme would lose nothing with
    the largest S of step 1's set; maximising its smallest eigenvalue is a scalarisation of
    that, so the two-step problem can be infeasible where the joint one is not
    (conservative): a negative τ says so, and the caller raises γ.

    **Known states** (:func:`known_states`: driven by u alone, driving nothing) are taken out
    of S exactly.  With ``S = diag(S_o, c I)`` the S-inequality's rows of those states carry
    ``c(A_ee + A_eeᵀ)`` (negative definite: they are stable) and only ``C1e`` besides, so as
    c → ∞ it becomes the S-inequality of the plant without them, and ``S⁻¹ → diag(S_o⁻¹, 0)``.
    Steps 1–2 are solved on that smaller plant and step 3 with ``R ⪰ diag(S_o⁻¹, 0) + τI``;
    S is then completed with ``c = 2/τ`` (raised tenfold until the full S-inequality and the
    coupling hold strictly).  This is exact and makes the filter-side cones smaller (72 → 66
    on the 54-state plant); it is not what limits that plant: there the bounded problem
    (``R, S ⪯ 10⁴ I``) has no strictly feasible point at 1.01 γ_opt with or without it
    (τ = −1.07e-3 and −1.09e-3; the joint LMI: −1.17e-3).

    Returns
    -------
    ProjectionSolution
        ``margin`` is τ (> 0: strictly feasible; ≤ 0: not found at this γ).

    Raises
    ------
    SynthesisError
        A solver failure, or no S at this γ (``τ_S ≤ 0``).
    """
    import cvxpy as cp

    n = blocks[0].shape[0]
    E = known_states(blocks)
    O = np.setdiff1d(np.arange(n), E)
    A, B1, B2, C1, C2, D11, D12, D21, D22 = blocks
    blocks_o = (A[np.ix_(O, O)], B1[O], B2[O], C1[:, O], C2[:, O], D11, D12, D21, D22)
    no = len(O)
    I_n, I_o = np.eye(n), np.eye(no)
    R = cp.Variable((n, n), symmetric=True)
    S = cp.Variable((no, no), symmetric=True)
    T11, T12, _, _ = _projected(blocks, R, np.zeros((n, n)), float(gamma))
    _, _, U11, U12 = _projected(blocks_o, np.zeros((no, no)), S, float(gamma))
    PhiR = _sym(T11 + T12 @ T12.T / gamma)
    PhiS = _sym(U11 + U12 @ U12.T / gamma)
    kR, kS = PhiR.shape[0], PhiS.shape[0]
    info = {"lmi_sizes": [kS, kR, n], "known_states": [int(i) for i in E], "steps": []}

    def run(prob, what):
        status, err, dt = _solve(prob, time_limit, DECOUPLED_ATTEMPTS)
        info["steps"].append({"step": what, "status": status, "time": dt,
                              "iterations": prob.solver_stats.num_iters
                              if prob.solver_stats else None})
        if status not in ("optimal", "optimal_inaccurate"):
            raise SynthesisError(f"decoupled projection LMI ({what}, γ {gamma:.6g}): {status} "
                                 f"({err or 'no solution'})", status=status,
                                 method="hinf_lmi")

    tS, t = cp.Variable(), cp.Variable()
    run(cp.Problem(cp.Maximize(tS), [PhiS << -tS * np.eye(kS), S >> tS * I_o,
                                     S << bound * I_o, tS <= 1.0]), "filter margin")
    tSv = float(tS.value)
    if not tSv > 0:
        raise SynthesisError(f"decoupled projection LMI: no filter-side S at γ {gamma:.6g} "
                             f"(margin {tSv:.3g})", status="infeasible", method="hinf_lmi")
    run(cp.Problem(cp.Maximize(t), [PhiS << -filter_margin * tSv * np.eye(kS), S >> t * I_o,
                                    S << bound * I_o]), "filter S large")
    So = _sym(S.value)
    Si = np.zeros((n, n))
    Si[np.ix_(O, O)] = _sym(np.linalg.inv(So))
    tau = cp.Variable()
    run(cp.Problem(cp.Maximize(tau), [PhiR << -tau * np.eye(kR), R - Si >> tau * I_n,
                                      R << bound * I_n, tau <= 1.0]), "control R, coupling")
    Rv, margin = _sym(R.value), float(tau.value)
    Sv = np.zeros((n, n))
    Sv[np.ix_(O, O)] = So
    if E and margin > 0:  # complete S on the known states
        for k in range(8):
            c = 2.0 / margin * 10.0 ** k
            Sv[E, E] = c
            _, _, U11f, U12f = _projected(blocks, np.zeros((n, n)), Sv, float(gamma))
            phis = float(np.linalg.eigvalsh(_sym(U11f + U12f @ U12f.T / gamma)).max())
            coup = float(np.linalg.eigvalsh(np.block([[Rv, I_n], [I_n, Sv]])).min())
            if phis < 0 and coup > 0:
                break
        else:
            margin = -abs(margin)  # no completion found: not strictly feasible
        info.update(known_state_c=c, full_filter_max_eig=phis)
    info.update(filter_margin=tSv, s_min=float(t.value),
                time=sum(st["time"] for st in info["steps"]))
    return ProjectionSolution(gamma=float(gamma), R=Rv, S=Sv, margin=margin, info=info)


def _cov_data(blocks, X, Y, gamma):
    """Θ, Γ, Λ of the change-of-variables bounded-real LMI ([4]_) with X, Y fixed:
    ``Θ + ΓΩΛ + (ΓΩΛ)ᵀ ≺ 0`` in ``Ω = [Â B̂; Ĉ D̂]``, rows/columns ordered (x₁, x₂, w, z).
    Γ and Λ are plant data only (``[0 B2; I 0; 0 0; 0 D12]``, ``[I 0 0 0; 0 C2 D21 0]``);
    with ``N`` a basis of ``ker Γᵀ`` (``ker Λ``), ``NᵀΘN ≺ 0`` is the projection LMI in
    R = Y (in S = X)."""
    A, B1, B2, C1, C2, D11, D12, D21, _D22 = blocks
    n, nw, nz, nu, ny = A.shape[0], B1.shape[1], C1.shape[0], B2.shape[1], C2.shape[0]
    Z = np.zeros
    Theta = np.block([
        [A @ Y + Y @ A.T, A, B1, Y @ C1.T],
        [A.T, A.T @ X + X @ A, X @ B1, C1.T],
        [B1.T, B1.T @ X, -gamma * np.eye(nw), D11.T],
        [C1 @ Y, C1, D11, -gamma * np.eye(nz)]])
    Gamma = np.block([[Z((n, n)), B2], [np.eye(n), Z((n, nu))], [Z((nw, n)), Z((nw, nu))],
                      [Z((nz, n)), D12]])
    Lam = np.block([[np.eye(n), Z((n, n)), Z((n, nw)), Z((n, nz))],
                    [Z((ny, n)), C2, D21, Z((ny, nz))]])
    return _sym(Theta), Gamma, Lam


def basic_lmi_solution(Theta, Gamma, Lam, rho_factor: float = 2.0):
    """An explicit solution Ω of ``Θ + ΓΩΛ + (ΓΩΛ)ᵀ ≺ 0`` ([2]_, Thm 2.3.12, with
    ``R = I/ρ`` and ``L = 0``): ``Ω = −ρ Γᵀ Φ Λᵀ (Λ Φ Λᵀ)⁻¹``, ``Φ = (ρ ΓΓᵀ − Θ)⁻¹``.

    ρ is ``rho_factor`` times the smallest value that makes ``ρΓΓᵀ − Θ`` positive definite,
    computed from the Schur complement of Θ on ``ker Γᵀ`` (which must be negative definite:
    the projection condition).  Returns ``(Ω, ρ, λ_max(Θ + ΓΩΛ + (ΓΩΛ)ᵀ))``.

    Raises
    ------
    numpy.linalg.LinAlgError
        When Θ is not negative definite on ``ker Γᵀ``.
    """
    Qg, _ = np.linalg.qr(Gamma)
    N = null_basis(Gamma.T)
    TNN = _sym(N.T @ Theta @ N)
    scipy.linalg.cho_factor(-TNN)  # raises unless the projection condition holds
    TGN = Qg.T @ Theta @ N
    Sc = _sym(Qg.T @ Theta @ Qg - TGN @ np.linalg.solve(TNN, TGN.T))
    GG = _sym(Qg.T @ Gamma @ Gamma.T @ Qg)
    lam = float(scipy.linalg.eigh(Sc, GG, eigvals_only=True).max())
    rho = rho_factor * max(lam, 1e-9 * float(np.linalg.eigvalsh(GG).max()))
    c = scipy.linalg.cho_factor(_sym(rho * Gamma @ Gamma.T - Theta))
    PhiLt = scipy.linalg.cho_solve(c, Lam.T)  # Φ Λᵀ
    Om = -rho * Gamma.T @ PhiLt @ np.linalg.inv(_sym(Lam @ PhiLt))
    GOL = Gamma @ Om @ Lam
    return Om, rho, float(np.linalg.eigvalsh(_sym(Theta + GOL + GOL.T)).max())


def controller_from_projection(blocks, sol: ProjectionSolution, rho_factor: float = 2.0):
    """The n-th order controller of a projection-LMI solution (step 3 of the module notes).

    With ``X = S``, ``Y = R`` the change-of-variables LMI is affine in ``Â, B̂, Ĉ, D̂``
    (:func:`_cov_data`); its explicit solution (:func:`basic_lmi_solution`) gives them, and
    ``M Nᵀ = I − XY`` with ``M = I``::

        D_K = D̂,  C_K = Ĉ − D_K C2 Y,  B_K = N⁻¹(B̂ − X B2 D_K),
        A_K = N⁻¹(Â − N B_K C2 Y − X B2 C_K − X(A + B2 D_K C2)Y).

    Returns
    -------
    K : control.StateSpace
        ``y → u`` on the same (scaled) signals as ``blocks``.
    info : dict
        ``rho``, ``basic_lmi_max_eig`` (negative: the certificate holds), ``cond_N``.
    """
    A, B1, B2, C1, C2, *_ = blocks
    n = A.shape[0]
    X, Y = sol.S, sol.R
    Theta, Gam, Lam = _cov_data(blocks, X, Y, sol.gamma)
    Om, rho, top = basic_lmi_solution(Theta, Gam, Lam, rho_factor)
    Ah, Bh, Ch, Dk = Om[:n, :n], Om[:n, n:], Om[n:, :n], Om[n:, n:]
    N = np.eye(n) - X @ Y
    Ck = Ch - Dk @ C2 @ Y
    Bk = np.linalg.solve(N, Bh - X @ B2 @ Dk)
    Ak = np.linalg.solve(N, Ah - N @ Bk @ C2 @ Y - X @ B2 @ Ck - X @ (A + B2 @ Dk @ C2) @ Y)
    info = {"rho": rho, "basic_lmi_max_eig": top, "basic_lmi_scale": float(np.abs(Theta).max()),
            "cond_N": float(np.linalg.cond(N))}
    return ct.ss(Ak, Bk, Ck, Dk), info


def closed_loop_hinf(P: ct.StateSpace, K: ct.StateSpace, nmeas: int, ncon: int):
    """Largest closed-loop real part and the H∞ norm (``inf`` when unstable) of ``P ⋆ K``."""
    CL = P.lft(K, nu=ncon, ny=nmeas)
    ev = np.linalg.eigvals(CL.A)
    mr = float(ev.real.max()) if len(ev) else -math.inf
    if not mr < 0:
        return mr, math.inf
    return mr, float(ct.system_norm(balanced(CL), p="inf", tol=1e-8, print_warning=False))


def _retry(P, nmeas, ncon, sp, solve, g_base: float, delta: float, retries: int,
           tol: float, info: dict, tag: dict):
    """Build and verify a controller at ``γ₁ = (1 + δ) g_base``, δ doubling up to
    ``retries`` times: ``solve(γ₁)`` gives a :class:`ProjectionSolution` on the scaled
    plant ``sp`` (a margin ≤ 0: none found); the controller is rebuilt, mapped back and
    checked on ``P`` (stable, norm ≤ (1 + tol) γ₁).  Every attempt goes into
    ``info["attempts"]``.  Returns ``(K, γ₁)`` or ``(None, last attempt as text)``."""
    d, last = delta, "no attempt"
    for _ in range(retries + 1):
        g1 = g_base * (1 + d)
        attempt = {"delta": d, "gamma": g1, **tag}
        try:
            sol = solve(g1)
            attempt.update(margin=sol.margin, solve=sol.info)
            ok = sol.margin > 0
            if ok:
                Ks, rinfo = controller_from_projection(sp.blocks(), sol)
                attempt.update(rinfo)
                K = sp.controller(Ks)
                mr, hn = closed_loop_hinf(P, K, nmeas, ncon)
                attempt.update(max_closed_loop_real_part=mr, hinf_check=hn)
                ok = mr < 0 and hn <= g1 * (1 + tol)
        except (SynthesisError, np.linalg.LinAlgError) as exc:
            attempt["error"] = str(exc)
            ok = False
        info["attempts"].append(attempt)
        if ok:
            info.update(status="optimal", delta=d, suboptimality=1 + d, margin=sol.margin,
                        max_closed_loop_real_part=mr, hinf_check=hn)
            return K, g1
        last = str({k: v for k, v in attempt.items() if k != "solve"})
        d *= 2
    return None, last


def hinf_projection(P: ct.StateSpace, nmeas: int, ncon: int, *, delta: float = 2.5e-3,
                    retries: int = 6, tol: float = 1e-3, bound: float = 1e4,
                    time_limit: float = 600.0, scaled: ScaledPlant | None = None,
                    penalty: float = 1e-7):
    """H∞ output feedback by the projection LMIs, verified (module notes, steps 1–4).

    Parameters
    ----------
    P : control.StateSpace
        The generalized plant (``nmeas`` last outputs, ``ncon`` last inputs, ``D22 = 0``).
    nmeas, ncon : int
    delta : float
        First suboptimality: the controller is built at ``(1 + delta) γ*``.
    retries : int
        How many times δ is doubled when a controller fails its check.
    tol : float
        The achieved norm may exceed the γ it was built for by this fraction.
    bound : float
        Bound on R and S (scaled data).
    time_limit : float
        Seconds per LMI solve.
    scaled : ScaledPlant, optional
        A scaled realisation to use (default: :func:`aris_ctrl.design.scaling.scale_plant` with
        frequency scaling; see the formulations below).
    penalty : float
        μ of the soft-bounded formulations.

    Notes
    -----
    Clarabel stops with "NumericalError" at its first iteration on some realisations of the
    same ARIS problem and solves others (the optimum has R, S unbounded along the rigid-body
    modes, which are lightly damped and nearly unobservable from z, and along the coil
    states, which w does not reach: the LMIs are degenerate there).  Four formulations are
    tried in turn, each with its own γ* and δ-retries: the balanced realisation with
    ``R, S ⪯ bound·I``; the block-diagonal modal form (:func:`~aris_ctrl.design.scaling.scale_plant`
    ``modal=True``) with the same bound; both with the soft bound ``μ (tr R + tr S)/n`` added
    to the objective instead.  The first verified controller is returned.

    Returns
    -------
    K : control.StateSpace
        The controller for ``P`` (``y → u``).
    gamma : float
        The γ it was built for (``(1 + δ) γ*``).
    info : dict
        ``gamma_star``, ``gamma_optimal`` (= γ*), ``delta``, ``attempts``, times, solver
        statuses, margins, ``max_closed_loop_real_part``, ``hinf_check``.

    Raises
    ------
    SynthesisError
        Solver failure, or no controller passing the check within the retries.
    """
    t0 = time.perf_counter()
    info = {"solver": "cvxpy/CLARABEL (projection form)", "n": P.nstates, "attempts": [],
            "formulations": []}
    forms = [{"modal": False, "penalty": 0.0}, {"modal": True, "penalty": 0.0},
             {"modal": False, "penalty": penalty}, {"modal": True, "penalty": penalty}]
    if scaled is not None:
        forms = [{"modal": None, "penalty": 0.0}]
    last = "no formulation tried"
    for form in forms:
        sp = scaled if scaled is not None else scale_plant(P, nmeas, ncon, frequency=True,
                                                           modal=form["modal"])
        blocks = sp.blocks()
        if np.any(blocks[8] != 0):
            raise SynthesisError("hinf_lmi: the design plant has D22 ≠ 0 (not supported)",
                                 method="hinf_lmi", status="D22")
        kw = {"bound": bound, "penalty": form["penalty"], "time_limit": time_limit}
        try:
            opt = projection_lmi(blocks, None, **kw)
        except SynthesisError as exc:
            info["formulations"].append({**form, "phase1": str(exc)})
            last = str(exc)
            continue
        gstar = opt.gamma
        info["formulations"].append({**form, "phase1": opt.info, "gamma_star": gstar})
        info.update(gamma_star=gstar, gamma_optimal=gstar, omega0=sp.omega0, form=form)
        K, out = _retry(P, nmeas, ncon, sp, lambda g1, b=blocks, k=kw: projection_lmi(b, g1, **k),
                        gstar, delta, retries, tol, info, form)
        if K is not None:
            info["time"] = time.perf_counter() - t0
            return K, out, info
        last = out
    raise SynthesisError(f"hinf_lmi: no verified controller (γ* = {info.get('gamma_star')}; "
                         f"last attempt: {last})", gamma=info.get("gamma_star"),
                         status="reconstruction", method="hinf_lmi")


def hinf_decoupled(P: ct.StateSpace, nmeas: int, ncon: int, gamma0: float, *,
                   delta: float = 1e-2, retries: int = 4, tol: float = 1e-3,
                   bound: float = 1e4, filter_margin: float = 1e-2,
                   time_limit: float = 600.0):
    """H∞ output feedback by the two-step projection LMIs (:func:`decoupled_projection`)
    at ``γ₁ = (1 + δ) γ₀``, verified on ``P``.

    ``γ₀`` is a lower bound of the optimum from elsewhere (sb10ad's bisection bound in
    :func:`aris_ctrl.design.synthesis.hinf_lmi`): no γ is minimised, which is what makes
    the method cheap enough for the 54-state design plant.  The controller is rebuilt from
    (R, S) as in :func:`hinf_projection` (:func:`controller_from_projection`) and checked:
    stable closed loop, H∞ norm (slycot ab13dd) at most ``(1 + tol) γ₁``.  When the two-step
    problem has no strictly feasible point (τ ≤ 0) or the check fails, δ doubles (1 % →
    2 % → … → 16 % with the defaults) before :class:`~aris_ctrl.errors.SynthesisError` is
    raised.

    Returns
    -------
    K : control.StateSpace
        ``y → u`` for ``P``.
    gamma : float
        The γ₁ it was built for.
    info : dict
        ``gamma_optimal`` (= γ₀), ``delta``, ``attempts`` (per γ₁: the solve steps, statuses, times,
        margins, the check), ``hinf_check``, ``max_closed_loop_real_part``.
    """
    t0 = time.perf_counter()
    sp = scale_plant(P, nmeas, ncon, frequency=True)
    blocks = sp.blocks()
    if np.any(blocks[8] != 0):
        raise SynthesisError("hinf_lmi: the design plant has D22 ≠ 0 (not supported)",
                             method="hinf_lmi", status="D22")
    info = {"solver": "cvxpy/CLARABEL (two-step projection form)", "n": P.nstates,
            "gamma_optimal": float(gamma0), "omega0": sp.omega0, "attempts": []}
    K, out = _retry(P, nmeas, ncon, sp,
                    lambda g1: decoupled_projection(blocks, g1, bound=bound,
                                                    filter_margin=filter_margin,
                                                    time_limit=time_limit),
                    gamma0, delta, retries, tol, info, {})
    if K is not None:
        info["time"] = time.perf_counter() - t0
        return K, out, info
    raise SynthesisError(f"hinf_lmi (two-step): no verified controller from γ₀ {gamma0:.6g} "
                         f"up to {gamma0 * (1 + delta * 2 ** retries):.6g} (last attempt: "
                         f"{out})",
                         gamma=gamma0, status="reconstruction", method="hinf_lmi")
