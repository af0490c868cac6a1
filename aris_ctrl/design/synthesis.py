"""Controller synthesis on a :class:`~aris_ctrl.design.plant.DesignPlant`.

One function per method, one result type (:class:`SynthesisResult`):

===================  ===========================================================  ==========
function             method                                                       feedback
===================  ===========================================================  ==========
:func:`lqr`          ``control.lqr`` on the generalized plant (Q = C1ᵀC1, …)      state
:func:`lqg`          LQR gain on a Kalman estimator (``control.lqe``)              output
:func:`h2`           ``control.h2syn`` (slycot sb10hd)                             output
:func:`hinf`         γ-iteration on the Riccati equations (slycot sb10ad, the      output
                     routine of ``control.hinfsyn``)
:func:`hinf_lmi_state` bounded-real lemma LMI, cvxpy + Clarabel, γ minimised        state
:func:`hinf_lmi`     output-feedback LMI (Scherer's change of variables),          output
                     cvxpy + Clarabel, γ minimised, controller reconstructed
===================  ===========================================================  ==========

**Never trust a claimed γ.**  Every result carries the closed-loop H∞ norm computed from the
closed loop ``P.lft(K)`` itself (slycot ab13dd) beside what the solver claims: python-control's
``hinfsyn`` (0.10.2, slycot 0.7.1) can claim a γ below what its controller achieves.  A
closed loop that is not stable raises :class:`~aris_ctrl.errors.SynthesisError` (with the best
γ and the solver status): no function here returns a destabilising controller.

Numerics.  Before an LMI is set up the plant is balanced (a diagonal state similarity that
evens the row and column sizes of ``[A B; C ·]``) and frequency-scaled (``s → ω₀ s`` with
``ω₀`` the geometric mean of the plant's pole magnitudes), which keeps the LMI entries within
a few decades; the controller is scaled back.  The output-feedback LMI minimises γ with the
coupling tightened to ``[Y βI; βI X] ⪰ 0``, β = 1 + ``coupling_margin`` (1 %): at the
unmodified optimum ``I − XY`` is singular and the reconstruction ``A_K = N⁻¹(…)M⁻ᵀ`` blows
up; with the margin its eigenvalues stay beyond ``β² − 1`` and the controller is well
conditioned, for a γ a hair above the optimum (``exact_gamma=True`` also solves for the
optimum γ* itself, reported in ``solver["gamma_star"]``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import control as ct
import numpy as np

from ..errors import SynthesisError
from .loop import h2_norm, hinf_norm
from .ltr import recovery_noise
from .methods import REGISTRY
from .plant import DesignPlant
from .scaling import scale_plant

__all__ = ["SynthesisResult", "lqr", "lqg", "h2", "hinf", "hinf_lmi", "hinf_lmi_state",
           "hinf_lmi_region", "h2_hinf_lmi_state", "classical", "synthesize", "METHODS",
           "check_well_posed"]


@dataclass
class SynthesisResult:
    """What a synthesis produced.

    Attributes
    ----------
    method : str
    controller : control.StateSpace
        On the design plant's normalised signals: ``y → u`` (output feedback) or
        ``x → u`` (state feedback, ``u = controller.D @ x``).
    closed_loop : control.StateSpace
        ``w → z`` with the controller in place (normalised).
    gamma : float or None
        What the solver claims: γ for H∞ methods, the optimal cost (H2 norm) for LQ/H2.
    norm : float
        The achieved closed-loop norm of the method's kind, computed from ``closed_loop``.
    hinf : float
        The achieved closed-loop H∞ norm (every method, for comparison).
    h2 : float
        The achieved closed-loop H2 norm (``inf`` with a direct feedthrough).
    norm_type : str
        ``"inf"`` or ``"2"``: which of the two ``norm`` is.
    state_feedback : bool
    time : float
        Wall-clock seconds of the synthesis (setup + solve + reconstruction).
    solver : dict
        Solver name, status, iterations, times, conditioning.
    """

    method: str
    controller: ct.StateSpace
    closed_loop: ct.StateSpace
    gamma: float | None
    norm: float
    hinf: float
    h2: float
    norm_type: str
    state_feedback: bool
    time: float
    solver: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """JSON-able figures of merit."""
        return {"method": self.method, "gamma_claimed": self.gamma, "norm": self.norm,
                "norm_type": self.norm_type, "hinf_achieved": self.hinf, "h2_achieved": self.h2,
                "controller_order": self.controller.nstates,
                "state_feedback": self.state_feedback, "time_s": self.time,
                "solver": {k: v for k, v in self.solver.items()
                           if isinstance(v, str | int | float | bool | type(None))}}


def _blocks(P: ct.StateSpace, nmeas: int, ncon: int):
    nw, nz = P.ninputs - ncon, P.noutputs - nmeas
    return (P.A, P.B[:, :nw], P.B[:, nw:], P.C[:nz], P.C[nz:], P.D[:nz, :nw], P.D[:nz, nw:],
            P.D[nz:, :nw], P.D[nz:, nw:])


def check_well_posed(dp: DesignPlant, method: str, need_regular: bool = True) -> None:
    """Raise :class:`SynthesisError` when no stabilising controller can exist: a mode with
    Re λ ≥ 0 that ``u`` cannot reach or ``y`` cannot see (PBH test), or — for the Riccati
    methods — rank-deficient ``D12`` / ``D21`` (a singular problem).  slycot's sb10ad does
    not return on some such plants."""
    A, B1, B2, C1, C2, D11, D12, D21, D22 = _blocks(dp.P, dp.nmeas, dp.ncon)
    n = A.shape[0]
    scale = max(1.0, float(np.abs(A).max()))
    for lam in np.linalg.eigvals(A):
        if lam.real < -1e-9 * max(1.0, abs(lam)):  # stable relative to its own magnitude
            continue
        M = A - lam * np.eye(n)
        if np.linalg.matrix_rank(np.hstack([M, B2]), tol=1e-9 * scale) < n:
            raise SynthesisError(f"{method}: ill-posed: the mode λ = {lam:.4g} is not "
                                 "stabilisable from the controls", method=method,
                                 status="not stabilisable")
        if np.linalg.matrix_rank(np.vstack([M, C2]), tol=1e-9 * scale) < n:
            raise SynthesisError(f"{method}: ill-posed: the mode λ = {lam:.4g} is not "
                                 "detectable from the measurements", method=method,
                                 status="not detectable")
    if need_regular:
        if np.linalg.matrix_rank(D12) < D12.shape[1]:
            raise SynthesisError(f"{method}: singular problem: D12 has rank "
                                 f"{np.linalg.matrix_rank(D12)} < {D12.shape[1]} (put an "
                                 "effort weight on every control)", method=method,
                                 status="D12 rank")
        if np.linalg.matrix_rank(D21) < D21.shape[0]:
            raise SynthesisError(f"{method}: singular problem: D21 has rank "
                                 f"{np.linalg.matrix_rank(D21)} < {D21.shape[0]} (give every "
                                 "measurement a noise)", method=method, status="D21 rank")


def _state_feedback_plant(dp: DesignPlant) -> ct.StateSpace:
    """``P`` with the measurement replaced by the full state (y = x)."""
    A, B1, B2, C1, _C2, D11, D12, _D21, _D22 = _blocks(dp.P, dp.nmeas, dp.ncon)
    n = A.shape[0]
    C = np.vstack([C1, np.eye(n)])
    D = np.vstack([np.hstack([D11, D12]), np.zeros((n, B1.shape[1] + B2.shape[1]))])
    return ct.ss(A, np.hstack([B1, B2]), C, D)


def _finish(dp: DesignPlant, method: str, K: ct.StateSpace, gamma, t0: float, solver: dict,
            norm_type: str, state_feedback: bool = False) -> SynthesisResult:
    P = _state_feedback_plant(dp) if state_feedback else dp.P
    nmeas = dp.P.nstates if state_feedback else dp.nmeas
    CL = P.lft(K, nu=dp.ncon, ny=nmeas)
    nz = dp.P.noutputs - dp.nmeas
    CL = ct.ss(CL.A, CL.B, CL.C, CL.D, inputs=list(dp.w_names), outputs=list(dp.z_names[:nz]),
               name=f"closed_loop_{method}")
    eig = np.linalg.eigvals(CL.A) if CL.nstates else np.zeros(0)
    max_re = float(eig.real.max()) if len(eig) else -math.inf
    solver = {**solver, "max_closed_loop_real_part": max_re}
    if not max_re < 0:
        raise SynthesisError(
            f"{method}: the controller does not stabilise the design plant (largest closed-loop "
            f"real part {max_re:.3g}; solver status {solver.get('status')!r}, claimed "
            f"gamma {gamma})", gamma=gamma, status=solver.get("status"), method=method)
    hinf = hinf_norm(CL)
    h2v = h2_norm(CL)
    K = ct.ss(K.A, K.B, K.C, K.D, inputs=(list(dp.P.state_labels) if state_feedback
                                          else list(dp.y_names)),
              outputs=list(dp.u_names), name=f"K_{method}")
    return SynthesisResult(method=method, controller=K, closed_loop=CL, gamma=gamma,
                           norm=hinf if norm_type == "inf" else h2v, hinf=hinf, h2=h2v,
                           norm_type=norm_type, state_feedback=state_feedback,
                           time=time.perf_counter() - t0, solver=solver)


# --------------------------------------------------------------------------- LQ / H2
def _lq_weights(dp: DesignPlant):
    A, B1, B2, C1, C2, D11, D12, D21, D22 = _blocks(dp.P, dp.nmeas, dp.ncon)
    return A, B1, B2, C1, C2, D11, D12, D21, D22, C1.T @ C1, D12.T @ D12, C1.T @ D12


def lqr(dp: DesignPlant) -> SynthesisResult:
    """LQR on the generalized plant: ``∫ |z|² dt`` with ``z = C1 x + D12 u`` (state feedback).

    The gain ``u = −K x`` uses all of ``P``'s states (plant, coil lags and weight states); it
    is returned as a static controller (``controller.D = −K``).  ``gamma`` is the optimal
    cost's square root for unit-intensity white ``w`` (``√tr(B1ᵀ S B1)``), ``norm`` the
    achieved H2 norm.
    """
    t0 = time.perf_counter()
    sp = scale_plant(dp.P, dp.nmeas, dp.ncon)  # same cost, well-scaled data (see scaling)
    A, B1, B2, C1, _C2, _D11, D12, *_ = sp.blocks()
    try:
        K, S, _E = ct.lqr(A, B2, C1.T @ C1, D12.T @ D12, C1.T @ D12)
    except Exception as exc:  # noqa: BLE001 - slycot/scipy raise several types
        raise SynthesisError(f"lqr: {exc}", status=str(exc), method="lqr") from exc
    n = A.shape[0]
    Kc = ct.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((dp.ncon, 0)), -sp.state_gain(K))
    cost = float(np.sqrt(max(np.trace(B1.T @ S @ B1), 0.0)))  # invariant under the scaling
    return _finish(dp, "lqr", Kc, cost, t0, {"solver": "control.lqr", "status": "ok"}, "2",
                   state_feedback=True)


def lqg(dp: DesignPlant, ltr_q: float = 0.0) -> SynthesisResult:
    """LQG: the LQR gain (:func:`control.lqr`) on a Kalman filter (:func:`control.lqe`).

    The filter's noises are those of ``P``: process noise ``B1 w`` and measurement noise
    ``D21 w`` with the same unit-intensity ``w`` (so ``RN = D21 D21ᵀ``, ``NN = D21ᵀ``) — the
    H2-optimal output-feedback controller for ``P`` when ``D11 = 0``.

    ``ltr_q`` > 0 adds Doyle and Stein's fictitious process noise ``q² B2 B2ᵀ`` at the
    controls (loop transfer recovery at the plant input,
    :func:`aris_ctrl.design.ltr.recovery_noise`): as ``q`` grows the LQG loop broken at the
    controls tends to the LQR loop ``K (sI − A)⁻¹ B2`` — and so to its guaranteed margins —
    wherever the plant (controls → measurements) has no right-half-plane zeros.  ``q`` is
    per unit normalised control (the scaled realisation's ``u``, whose effort weight
    ``D12`` has unit columns), so its size is comparable between designs.  The cost
    reported stays the H2 cost of this controller on ``P`` (no longer the optimum).
    """
    t0 = time.perf_counter()
    check_well_posed(dp, "lqg")
    sp = scale_plant(dp.P, dp.nmeas, dp.ncon)  # same closed loops, well-scaled data
    A, B1, B2, C1, C2, D11, D12, D21, D22 = sp.blocks()
    Q, R, N = C1.T @ C1, D12.T @ D12, C1.T @ D12
    solvers = []
    try:
        K, S, _ = _riccati(ct.lqr, solvers, A, B2, Q, R, N)
        Bn = recovery_noise(B1, B2, ltr_q)  # B1, or [B1, q B2] (loop transfer recovery)
        cross = Bn @ np.vstack([D21.T, np.zeros((Bn.shape[1] - B1.shape[1], D21.shape[0]))])
        if np.abs(cross).max() <= 1e-14 * max(1.0, np.abs(B1).max()):
            L, Pf, _ = _riccati(ct.lqe, solvers, A, Bn, C2, np.eye(Bn.shape[1]),
                                D21 @ D21.T)
        else:  # correlated process and measurement noise: the filter Riccati equation
            Pf, _, G = _riccati(ct.care, solvers, A.T, C2.T, Bn @ Bn.T, D21 @ D21.T, cross)
            L = G.T
    except Exception as exc:  # noqa: BLE001
        raise SynthesisError(f"lqg: {exc}", status=str(exc), method="lqg") from exc
    Ak = A - B2 @ K - L @ C2 + L @ D22 @ K
    Kc = sp.controller(ct.ss(Ak, L, -K, np.zeros((dp.ncon, dp.nmeas))))
    cost = float(np.sqrt(max(np.trace(B1.T @ S @ B1) + np.trace(R @ K @ Pf @ K.T), 0.0)))
    res = _finish(dp, "lqg", Kc, cost, t0,
                  {"solver": "control.lqr + control.lqe", "status": "ok", "ltr_q": ltr_q,
                   "riccati": solvers},
                  "2")
    if ltr_q > 0:  # the filter's covariance is the fictitious noise's: report the achieved
        res.gamma = res.h2
    return res


def _riccati(solve, used: list, *args):
    """``solve(*args)`` (:func:`control.lqr`, :func:`control.lqe` or :func:`control.care`)
    with slycot, and with SciPy's ``solve_continuous_are`` (``method="scipy"``) where slycot
    declines with "the computed solution may be inaccurate" (its condition estimate;
    here: a design plant whose Hamiltonian has eigenvalues close to the imaginary axis —
    slow exogenous models such as a stator high-pass with a small floor).  The SciPy
    solution is checked by the caller's closed loop like any other (the job recomputes the
    achieved norm and the margins).  ``used`` collects which solver answered."""
    try:
        out = solve(*args)
        used.append("slycot")
        return out
    except Exception as exc:  # noqa: BLE001
        if "inaccurate" not in str(exc):
            raise
    out = solve(*args, method="scipy")
    used.append("scipy")
    return out


def h2(dp: DesignPlant) -> SynthesisResult:
    """H2-optimal output feedback by :func:`control.h2syn` (slycot sb10hd)."""
    t0 = time.perf_counter()
    check_well_posed(dp, "h2")
    try:
        sp = scale_plant(dp.P, dp.nmeas, dp.ncon)  # same closed loops, well-scaled data
        K = sp.controller(ct.ss(ct.h2syn(sp.P, dp.nmeas, dp.ncon)))
    except Exception as exc:  # noqa: BLE001
        raise SynthesisError(f"h2syn: {exc}", status=str(exc), method="h2") from exc
    res = _finish(dp, "h2", K, None, t0, {"solver": "control.h2syn", "status": "ok"},
                  "2")
    res.gamma = res.h2  # h2syn reports no cost of its own
    return res


# --------------------------------------------------------------------------- H∞ Riccati
def hinf(dp: DesignPlant, gamma0: float | None = None, gtol: float = 1e-6,
         suboptimality: float = 1.0, loop_shaping: bool = False,
         acceleration_gain: float = 2.0, acceleration_gain_rotation: float = 2.0,
         acceleration_rolloff_hz: float = 10.0, velocity_gain: float = 0.3,
         velocity_gain_rotation: float = 0.3, position_gain: float = 0.0,
         position_gain_rotation: float = 0.0, blend_hz: float = 0.005,
         acceleration_poles_hz: tuple = (), acceleration_zeros_hz: tuple = (),
         acceleration_poles_hz_rotation: tuple = (), acceleration_zeros_hz_rotation: tuple = ()
         ) -> SynthesisResult:
    """H∞ output feedback by the Riccati γ-iteration of slycot ``sb10ad``.

    This is the routine behind :func:`control.hinfsyn`; it is called directly so that the
    iteration can start from a finite ``gamma0`` (``hinfsyn`` starts at 1e100, which takes
    about a minute on the ARIS design plant).  Starting points that are too small are
    raised tenfold until the routine succeeds.  ``gamma`` is what sb10ad claims, ``norm``
    what its controller achieves.

    ``suboptimality`` > 1 then recomputes the central controller at ``suboptimality · γ``
    (sb10ad ``job=4``): the near-optimal central controller has nearly singular
    ``γ²I − X∞Y∞`` and very fast (often unstable) poles that no sampled implementation
    can follow; a few per cent above the optimum gives a well-conditioned controller.

    ``loop_shaping=True`` designs by McFarlane and Glover's H∞ loop shaping instead
    (:func:`_hinf_loop_shaping`): the classical loop of :func:`classical` (the remaining
    keywords, same units) is the shaping ``W2``, the normalised-coprime-factor robust
    stabilisation repairs its crossover at ``suboptimality · γ_min`` (default 1.1 there);
    ``solver["ncf_gamma"]`` is that γ, ``solver["ncf_margin"]`` the achieved margin
    ``b ≥ 1/γ``; ``gamma`` is None (nothing is claimed for the weighted plant's norm).
    """
    from slycot import sb10ad

    if loop_shaping:
        return _hinf_loop_shaping(
            dp, 1.1 if suboptimality == 1.0 else suboptimality,
            (acceleration_gain, acceleration_gain_rotation), acceleration_rolloff_hz,
            (velocity_gain, velocity_gain_rotation), (position_gain, position_gain_rotation),
            blend_hz, (acceleration_zeros_hz, acceleration_zeros_hz_rotation),
            (acceleration_poles_hz, acceleration_poles_hz_rotation))
    t0 = time.perf_counter()
    check_well_posed(dp, "hinf")
    sp = scale_plant(dp.P, dp.nmeas, dp.ncon)  # γ-invariant scalings, well-scaled data
    P = sp.P
    g = gamma0 if gamma0 is not None else 100.0
    last = None
    for _ in range(12):
        try:
            out = sb10ad(P.nstates, P.ninputs, P.noutputs, dp.ncon, dp.nmeas, g, P.A, P.B,
                         P.C, P.D, gtol=gtol)
            break
        except Exception as exc:  # noqa: BLE001 - slycot raises SlycotArithmeticError etc.
            last = exc
            g *= 10.0
    else:
        raise SynthesisError(f"hinf (sb10ad): no admissible controller up to gamma {g:.3g}: "
                             f"{last}", gamma=None, status=str(last), method="hinf")
    gam = float(out[0])
    info = {"solver": "slycot.sb10ad", "status": "ok", "gamma0": g, "gamma_optimal": gam,
            "rcond": [float(r) for r in out[9]]}
    if suboptimality > 1.0:
        # sb10ad's γ_opt is only as good as its bisection and rcond tests: when the central
        # controller at s·γ_opt fails those tests, γ is raised 10 % at a time (5 times)
        exc = None
        for j in range(6):
            g_try = gam * suboptimality * 1.1 ** j
            try:
                out = sb10ad(P.nstates, P.ninputs, P.noutputs, dp.ncon, dp.nmeas, g_try,
                             P.A, P.B, P.C, P.D, job=4)
                break
            except Exception as e:  # noqa: BLE001
                exc = e
        else:
            raise SynthesisError(f"hinf (sb10ad): no central controller between "
                                 f"{gam * suboptimality:.6g} and {g_try:.6g}: {exc}",
                                 gamma=info["gamma_optimal"], status=str(exc),
                                 method="hinf") from exc
        gam = g_try
        info["suboptimality"] = gam / info["gamma_optimal"]
    Ak, Bk, Ck, Dk = out[1], out[2], out[3], out[4]
    K = sp.controller(ct.ss(Ak, Bk, Ck, Dk))
    return _finish(dp, "hinf", K, gam, t0, info, "inf")


def _hinf_loop_shaping(dp: DesignPlant, suboptimality, acceleration_gain, rolloff_hz,
                       velocity_gain, position_gain, blend_hz, zeros_hz,
                       poles_hz) -> SynthesisResult:
    """H∞ loop shaping around the classical loop (:mod:`aris_ctrl.design.loopshaping`)."""
    from .classical import classical_controller
    from .loopshaping import loop_shaping_controller

    t0 = time.perf_counter()
    Kc = classical_controller(dp, acceleration_gain, rolloff_hz, velocity_gain,
                              position_gain, blend_hz, zeros_hz, poles_hz)
    K, info = loop_shaping_controller(dp, -Kc, suboptimality)
    info = {"solver": "McFarlane-Glover (scipy solve_continuous_are)", "status": "ok",
            **{("ncf_gamma" if k == "gamma" else k): v for k, v in info.items()}}
    # the claim is on the shaped loop's coprime-factor norm (ncf_gamma, achieved 1/ncf_margin),
    # not on the weighted design plant's norm, which this design does not minimise: no γ is
    # claimed for the latter (None), so no report compares the two
    return _finish(dp, "hinf", K, None, t0, info, "inf")


# --------------------------------------------------------------------------- scaling
def _scaled(P: ct.StateSpace, iters: int = 40):
    """Balanced, frequency-scaled copy ``P_s(s) = P(ω₀ s)`` (same I/O, same norms)."""
    A, B, C, D = P.A, P.B, P.C, P.D
    n = A.shape[0]
    sc = np.ones(n)
    for _ in range(iters):
        Ab = A * (sc[None, :] / sc[:, None])
        r = np.abs(Ab).sum(1) - np.abs(np.diag(Ab)) + np.abs(B / sc[:, None]).sum(1)
        c = np.abs(Ab).sum(0) - np.abs(np.diag(Ab)) + np.abs(C * sc[None, :]).sum(0)
        ok = (r > 0) & (c > 0)
        sc[ok] *= np.sqrt(r[ok] / c[ok])
    ev = np.abs(np.linalg.eigvals(A))
    ev = ev[ev > 1e-12]
    w0 = float(np.exp(np.mean(np.log(ev)))) if len(ev) else 1.0
    Ab = A * (sc[None, :] / sc[:, None])
    Ps = ct.ss(Ab / w0, B / sc[:, None] / np.sqrt(w0), C * sc[None, :] / np.sqrt(w0), D)
    return Ps, sc, w0


#: Clarabel settings for the LMIs (its defaults, 1e-8; tighter ones end "inaccurate" on the
#: ARIS design plant).
CLARABEL_SETTINGS: dict = {}


def _clarabel(prob, time_limit):
    import cvxpy as cp

    try:
        prob.solve(solver=cp.CLARABEL, time_limit=float(time_limit), **CLARABEL_SETTINGS)
    except cp.error.SolverError as exc:
        return "solver_error", str(exc)
    return prob.status, None


def _sym(M):
    return (M + M.T) / 2


# --------------------------------------------------------------------------- H∞ LMI
def hinf_lmi_state(dp: DesignPlant, gamma_slack: float = 5e-4, eps: float = 1e-8,
                   time_limit: float = 600.0) -> SynthesisResult:
    """H∞ state feedback by the bounded-real lemma (cvxpy + Clarabel).

    With ``Q = X⁻¹ ≻ 0`` and ``W = K Q`` the closed loop ``A + B2 K`` has H∞ norm < γ iff::

        [ AQ + QAᵀ + B2W + WᵀB2ᵀ   B1    (C1Q + D12W)ᵀ ]
        [ B1ᵀ                      −γI   D11ᵀ          ]  ≺ 0,
        [ C1Q + D12W               D11   −γI           ]

    γ is minimised, then the LMI is solved again at ``(1 + gamma_slack) γ*`` maximising the
    smallest eigenvalue of Q (bounded above), and ``K = W Q⁻¹``.
    """
    import cvxpy as cp

    t0 = time.perf_counter()
    P = _state_feedback_plant(dp)
    Ps, sc, w0 = _scaled(dp.P)
    A, B1, B2, C1, _C2, D11, D12, _D21, _D22 = _blocks(Ps, dp.nmeas, dp.ncon)
    n, nw, nz, nu = A.shape[0], B1.shape[1], C1.shape[0], B2.shape[1]
    Q = cp.Variable((n, n), symmetric=True)
    W = cp.Variable((nu, n))
    g = cp.Variable()

    def lmi(gam):
        M = cp.bmat([[A @ Q + Q @ A.T + B2 @ W + W.T @ B2.T, B1, (C1 @ Q + D12 @ W).T],
                     [B1.T, -gam * np.eye(nw), D11.T],
                     [C1 @ Q + D12 @ W, D11, -gam * np.eye(nz)]])
        return _sym(M) << -eps * np.eye(n + nw + nz)

    prob = cp.Problem(cp.Minimize(g), [lmi(g), Q >> eps * np.eye(n)])
    status, err = _clarabel(prob, time_limit)
    info = {"solver": "cvxpy/CLARABEL", "status": status, "phase1_status": status,
            "omega0": w0, "n": n, "lmi_size": n + nw + nz}
    if status not in ("optimal", "optimal_inaccurate") or g.value is None:
        raise SynthesisError(f"hinf_lmi_state: the LMI is {status} ({err or 'no solution'})",
                             gamma=None, status=status, method="hinf_lmi_state")
    gstar = float(g.value)
    info["phase1_time"] = prob.solver_stats.solve_time
    Qv, Wv = Q.value, W.value
    gam = gstar * (1 + gamma_slack)
    beta = cp.Variable()
    qmax = 10.0 * float(np.linalg.eigvalsh(Qv).max())
    prob2 = cp.Problem(cp.Maximize(beta), [lmi(gam), Q >> beta * np.eye(n),
                                           Q << qmax * np.eye(n)])
    status2, _ = _clarabel(prob2, time_limit)
    info["phase2_status"] = status2
    if status2 in ("optimal", "optimal_inaccurate") and Q.value is not None:
        Qv, Wv = Q.value, W.value
    else:
        gam = gstar
    Ks = Wv @ np.linalg.inv(Qv)  # u = K x_scaled; x_scaled = diag(1/sc) x
    Kx = Ks / sc[None, :]
    K = ct.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((nu, 0)), Kx)
    info["gamma_star"] = gstar
    del P
    return _finish(dp, "hinf_lmi_state", K, float(gam), t0, info, "inf", state_feedback=True)


def hinf_lmi(dp: DesignPlant, coupling_margin: float = 1e-2, strictly_proper: bool = False,
             exact_gamma: bool = False, eps: float = 1e-8, decoupled: bool = False,
             time_limit: float = 600.0) -> SynthesisResult:
    """H∞ output feedback by LMIs.

    By default (``strictly_proper=False``) the projection form of Gahinet & Apkarian with a
    verified, rounding-independent reconstruction (:func:`aris_ctrl.lmi.hinf_projection`:
    γ* first, then a centred solution at ``(1 + δ)γ*``, the controller from the closed-loop
    LMI's explicit solution, checked on the plant, δ raised 0.25 % → 0.5 % → … → 16 % on
    failure); ``gamma`` is the γ the controller was built for, ``solver["gamma_star"]``
    (also ``"gamma_optimal"``) the LMI optimum.  ``coupling_margin``, ``exact_gamma`` and
    ``eps`` apply to the change-of-variables route only.

    ``decoupled=True`` (for plants too large for the joint LMI, such as the 54-state design
    plant) takes γ₀ from sb10ad's bisection bound (:func:`hinf`) and solves the projection
    LMIs at ``(1 + δ)γ₀`` in two steps, filter side then control side with ``R ⪰ S⁻¹``
    (:func:`aris_ctrl.design.lmi.hinf_decoupled`: n × n cones only, no γ minimised; δ from
    1 % doubling to 16 %); the controller is checked on the plant; ``solver["gamma_optimal"]``
    is sb10ad's bound.

    ``strictly_proper=True`` (``D_K = 0``) uses Scherer, Gahinet & Chilali's change of
    variables, the LMI of :func:`aris_ctrl.design.lmi_regions.region_output_feedback`
    without a pole region: X, Y, Â, B̂, Ĉ and γ, the coupling tightened to
    ``[Y βI; βI X] ⪰ 0`` (β = 1 + ``coupling_margin``) so that ``I − XY`` stays
    invertible; ``exact_gamma=True`` also solves for the unmodified optimum γ*
    (``solver["gamma_star"]``, ``solver["gamma_optimal"]``).

    Raises
    ------
    SynthesisError
        When the LMI is infeasible or the solver fails (with its status), or when the
        reconstructed controller does not stabilise the plant.
    """
    t0 = time.perf_counter()
    if decoupled and not strictly_proper:
        from .lmi import hinf_decoupled

        check_well_posed(dp, "hinf_lmi")
        g0 = hinf(dp).solver["gamma_optimal"]
        K, gam, info = hinf_decoupled(dp.P, dp.nmeas, dp.ncon, g0, time_limit=time_limit)
        info["gamma_source"] = "slycot.sb10ad bisection bound"
        return _finish(dp, "hinf_lmi", K, gam, t0, info, "inf")
    if not strictly_proper:
        from .lmi import hinf_projection

        check_well_posed(dp, "hinf_lmi", need_regular=False)
        K, gam, info = hinf_projection(dp.P, dp.nmeas, dp.ncon, time_limit=time_limit)
        return _finish(dp, "hinf_lmi", K, gam, t0, info, "inf")
    from .lmi_regions import region_output_feedback

    r = region_output_feedback(dp.P, dp.nmeas, dp.ncon, None, coupling_margin=coupling_margin,
                               eps=eps, strictly_proper=True, exact_gamma=exact_gamma,
                               time_limit=time_limit, method="hinf_lmi")
    info = {k: v for k, v in r.info.items() if not isinstance(v, list)}
    info["solver"] = f"cvxpy/{r.info['solver']} (change of variables, D_K = 0)"
    if "gamma_star" in info:
        info["gamma_optimal"] = info["gamma_star"]
    return _finish(dp, "hinf_lmi", r.controller, r.gamma, t0, info, "inf")


# --------------------------------------------------------------------------- LMI regions
def hinf_lmi_region(dp: DesignPlant, pole_region: dict | None = None,
                    time_limit: float = 600.0) -> SynthesisResult:
    """H∞ output feedback with the closed-loop poles in ``[synthesis.pole_region]``
    (:func:`aris_ctrl.design.lmi_regions.region_output_feedback`: Scherer–Gahinet–Chilali
    change of variables with a common Lyapunov matrix, conservative); ``gamma`` the LMI's
    bound, ``solver["in_region"]`` whether the achieved closed loop's poles are in it."""
    from .lmi_regions import PoleRegion, region_output_feedback

    t0 = time.perf_counter()
    check_well_posed(dp, "hinf_lmi_region", need_regular=False)
    region = PoleRegion.from_table(pole_region) if pole_region else None
    r = region_output_feedback(dp.P, dp.nmeas, dp.ncon, region, time_limit=time_limit)
    info = {**{k: v for k, v in r.info.items() if not isinstance(v, list)},
            "in_region": bool(r.info.get("in_region", [True])[0]),
            "solver": f"cvxpy/{r.info['solver']} (change of variables, pole region)"}
    info.update({f"region_{k}": v for k, v in (r.info.get("region") or [{}])[0].items()})
    return _finish(dp, "hinf_lmi_region", r.controller, r.gamma, t0, info, "inf")


def h2_hinf_lmi_state(dp: DesignPlant, hinf_bound: float = 0.0,
                      h2_channel: dict | None = None,
                      time_limit: float = 600.0) -> SynthesisResult:
    """Mixed H2/H∞ state feedback: minimise the H2 norm of ``[synthesis.h2_channel]``
    subject to ``‖T_zw‖∞ < hinf_bound`` on the whole ``w → z``
    (:func:`aris_ctrl.design.lmi_regions.mixed_h2_hinf_state_feedback`: Khargonekar &
    Rotea's LMIs, one Lyapunov matrix for both, so the H2 figure is a bound).

    ``hinf_bound = 0`` drops the H∞ constraint: the H2-optimal (LQR) state feedback of the
    channel.  The channel's inputs default to the stator accelerations (``w_stator`` of
    :meth:`~aris_ctrl.design.plant.DesignPlant.performance_slices`), its outputs to every
    ``z`` without feedthrough from them.  ``gamma`` is the H∞ bound (None without one);
    ``norm`` the achieved H2 norm of the channel; ``solver["h2_bound"]`` the certified
    ``√tr Z``, ``solver["hinf_channel"]`` the achieved H∞ norm of ``w → z``.
    """
    from .lmi_regions import H2Channel, mixed_h2_hinf_state_feedback

    t0 = time.perf_counter()
    ch = H2Channel.from_table(h2_channel or {})
    nz = dp.P.noutputs - dp.nmeas
    D11 = np.asarray(dp.P.D)[:nz, :dp.P.ninputs - dp.ncon]
    stator = dp.performance_slices()["w_stator"]
    wi, zi = ch.indices(dp.w_names, dp.z_names[:nz], D11, dp.w_names[stator])
    r = mixed_h2_hinf_state_feedback(dp.P, dp.nmeas, dp.ncon, wi, zi,
                                     hinf_bound if hinf_bound > 0 else None,
                                     time_limit=time_limit)
    info = {k: v for k, v in r.info.items() if not isinstance(v, list | dict)}
    info.update(solver=f"cvxpy/{r.info['solver']} (mixed H2/H∞, state feedback)",
                h2_bound=r.h2_bound, h2_channel_achieved=r.h2[0],
                h2_inputs=[dp.w_names[i] for i in wi], h2_outputs=[dp.z_names[i] for i in zi])
    res = _finish(dp, "h2_hinf_lmi_state", r.controller, r.gamma, t0, info, "inf",
                  state_feedback=True)
    res.norm, res.norm_type = r.h2[0], "2"  # the channel's H2 norm: what was minimised
    return res


# --------------------------------------------------------------------------- classical
def classical(dp: DesignPlant, acceleration_gain: float = 2.0,
              acceleration_gain_rotation: float = 2.0, acceleration_rolloff_hz: float = 10.0,
              velocity_gain: float = 0.3, velocity_gain_rotation: float = 0.3,
              position_gain: float = 0.0, position_gain_rotation: float = 0.0,
              blend_hz: float = 0.005, acceleration_poles_hz: tuple = (),
              acceleration_zeros_hz: tuple = (), acceleration_poles_hz_rotation: tuple = (),
              acceleration_zeros_hz_rotation: tuple = ()) -> SynthesisResult:
    """The classical controller of :mod:`aris_ctrl.design.classical` (gains from the design
    file, nothing optimised); ``norm`` is the H∞ norm it achieves on the design plant.

    Units: accelerations gains dimensionless, velocity gains 1/s, position gains 1/s²,
    frequencies Hz; ``*_rotation`` for roll, pitch and yaw, the others for x, y, z.  The
    acceleration filter (:func:`aris_ctrl.design.classical.acceleration_filter`) is the
    first-order roll-off at ``acceleration_rolloff_hz`` unless ``acceleration_poles_hz*``
    name its poles; ``acceleration_zeros_hz*`` are its lead zeros.
    """
    from .classical import classical_controller

    t0 = time.perf_counter()
    K = classical_controller(dp, (acceleration_gain, acceleration_gain_rotation),
                             acceleration_rolloff_hz, (velocity_gain, velocity_gain_rotation),
                             (position_gain, position_gain_rotation), blend_hz,
                             (acceleration_zeros_hz, acceleration_zeros_hz_rotation),
                             (acceleration_poles_hz, acceleration_poles_hz_rotation))
    return _finish(dp, "classical", K, None, t0,
                   {"solver": "aris_ctrl.design.classical", "status": "ok"}, "inf")


# --------------------------------------------------------------------------- dispatch
#: Method name → function, for every method of :data:`aris_ctrl.design.methods.REGISTRY`.
METHODS = {name: globals()[name] for name in REGISTRY}


def synthesize(dp: DesignPlant, method: str, controller_order: float = 0.0,
               reduce_auto: bool = False, reduction_tolerance: float = 0.02,
               **options) -> SynthesisResult:
    """Run the synthesis ``method`` (a key of :data:`METHODS`) with its options.

    ``controller_order`` > 0 or ``reduce_auto`` then reduce the output-feedback controller
    (:mod:`aris_ctrl.design.reduction`: balanced truncation weighted by the closed loop
    ``y ← w``; :data:`aris_ctrl.design.methods.REDUCTION_OPTIONS`): to that order, or to the
    smallest order whose closed loop on the full design plant keeps the achieved H∞ norm
    within ``(1 + reduction_tolerance)`` and the continuous loop's disk margins within
    ``(1 − reduction_tolerance)`` of the full order's.  The result's norms are those of the
    reduced controller, recomputed; ``solver["reduction"]`` records the full order's.
    """
    if method not in METHODS:
        raise SynthesisError(f"unknown synthesis method {method!r} (known: "
                             f"{', '.join(METHODS)})", method=method, status="unknown")
    res = METHODS[method](dp, **options)
    if controller_order or reduce_auto:
        res = _reduced(dp, res, int(controller_order), reduce_auto, reduction_tolerance)
    return res


def _reduced(dp: DesignPlant, res: SynthesisResult, order: int, auto: bool,
             tolerance: float) -> SynthesisResult:
    """``res`` with its controller reduced (:func:`synthesize`), checked on the full plant."""
    from .reduction import reduce_controller, smallest_order

    t0 = time.perf_counter() - res.time
    if res.state_feedback:
        raise SynthesisError(f"{res.method}: controller_order / reduce_auto apply to "
                             "output-feedback controllers", method=res.method,
                             status="reduction")
    if auto:
        rc = smallest_order(dp, res.controller, tolerance=tolerance)["chosen"]
    else:
        rc = reduce_controller(dp.P, res.controller, dp.nmeas, dp.ncon, order)
    info = {**res.solver, "reduction": {**rc.summary(), "auto": auto, "tolerance": tolerance},
            "controller_order_full": rc.full_order, "hinf_full_order": rc.full_hinf,
            "reduction_weighting": rc.weighting}
    return _finish(dp, res.method, rc.controller, res.gamma, t0, info, res.norm_type)
