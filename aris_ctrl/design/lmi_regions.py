"""LMI designs that a Riccati equation cannot do: regional pole placement, multi-model
(common-certificate) design and mixed H2/H∞, with cvxpy and Clarabel.

Regional pole placement (Chilali & Gahinet [1]_)
------------------------------------------------
An *LMI region* is ``D = {z : L + M z + Mᵀ z̄ ≺ 0}``; the eigenvalues of ``A`` lie in D iff
some ``X ≻ 0`` has ``L ⊗ X + M ⊗ (AX) + Mᵀ ⊗ (AX)ᵀ ≺ 0``.  :class:`PoleRegion` intersects

* the half plane ``Re λ ≤ −σ``:  ``AX + XAᵀ + 2σX ≺ 0``;
* the conic sector of damping ``≥ ζ`` (half-angle ``θ = acos ζ`` about the negative real
  axis): ``[sinθ (AX + XAᵀ), cosθ (AX − XAᵀ); cosθ (XAᵀ − AX), sinθ (AX + XAᵀ)] ≺ 0``;
* the disc ``|λ| ≤ ω_max``:  ``[−ω_max X, AX; XAᵀ, −ω_max X] ≺ 0``.

With the H∞ objective the same ``X`` certifies the region and the bounded-real lemma (the
*common Lyapunov matrix* of Chilali & Gahinet and of Scherer, Gahinet & Chilali [2]_): this
is **conservative** — the γ found is an upper bound on the best H∞ norm achievable with the
poles in D, and on the norm the controller achieves (which is computed).

* state feedback (:func:`region_state_feedback`): ``X ≻ 0``, ``W = K X``, ``A_cl X = AX + B2W``;
* output feedback (:func:`region_output_feedback`): Scherer, Gahinet & Chilali's change of
  variables (X, Y, Â, B̂, Ĉ, D̂) — the region constraints are those of ``(P̃, 𝒜)`` with
  ``P̃ = [Y I; I X]``, ``𝒜 = [AY + B2Ĉ, A + B2D̂C2; Â, XA + B̂C2]`` — and the controller
  from ``M Nᵀ = I − XY`` (``M = I``), checked on the plant.

Multi-model design
------------------
* **State feedback** (:func:`multi_model_state_feedback`): one gain ``K = W X⁻¹`` with one
  ``X`` satisfying the bounded-real lemma at every vertex plant ``(A_i, B_i, C_i, D_i)``
  (quadratic H∞ performance).  Guarantee: since every inequality is affine in the plant
  data for fixed ``(X, W)``, the closed loop is stable with ``‖T_zw‖∞ < γ`` for every plant
  in the **convex hull** of the vertices' data.
* **Output feedback** (:func:`multi_model_output_feedback`): the multi-model state-feedback
  gain on a **fixed estimator designed at the nominal plant** (the Kalman filter of ``P``'s
  own noises, as :func:`aris_ctrl.design.synthesis.lqg`); then an analysis LMI looks for one
  Lyapunov matrix certifying every vertex's closed loop (:func:`common_certificate`).  Its
  guarantee is exactly what that certificate says: when it is found, every plant in the
  convex hull of the vertex data is stabilised with ``‖T_zw‖∞ < γ_common``; when it is not,
  nothing beyond the per-vertex checks is claimed.  Not optimal (the estimator is not
  designed for the set).

Linearizations of ARIS at other masses, stiffnesses and poses are a finite set of plants,
not a polytope: the hull guarantee covers the plants between them only as far as the
family is affine in the parameters (it is not exactly), which is why every vertex is also
checked on its own.

Mixed H2/H∞ (Khargonekar & Rotea [3]_, Scherer [2]_)
----------------------------------------------------
:func:`mixed_h2_hinf_state_feedback` minimises an upper bound of the H2 norm of one channel
``w₂ → z₂`` subject to ``‖T_{z∞w∞}‖∞ < γ`` on another, one ``X`` for both (conservative)::

    AX + XAᵀ + B2W + WᵀB2ᵀ + B₂B₂ᵀ ≺ 0,   [Z, C₂X + D₂W; (C₂X + D₂W)ᵀ, X] ≻ 0,
    the bounded-real lemma of the H∞ channel in the same X, W,

minimising ``tr Z`` (``‖T₂‖₂² < tr Z``).  With the H∞ bound inactive the optimum is the
H2-optimal (LQR) cost ``tr(B₂ᵀ S B₂)``.

Numerics: every problem is posed on a scaled realisation
(:func:`aris_ctrl.design.scaling.scale_plant`,
frequency scaling included; the region scaled with it), one scaling for all vertices of a
multi-model problem (common coordinates are needed for a common certificate).  Solver:
Clarabel (chordal decomposition off, :data:`aris_ctrl.design.lmi.CLARABEL_SETTINGS`); SCS
only when Clarabel reports a solver error, and the result says so (``solver`` key).

References
----------
.. [1] M. Chilali and P. Gahinet, "H∞ design with pole placement constraints: an LMI
   approach", *IEEE Trans. Automat. Control* 41 (1996) 358–367.
.. [2] C. Scherer, P. Gahinet, M. Chilali, "Multiobjective output-feedback control via LMI
   optimization", *IEEE Trans. Automat. Control* 42 (1997) 896–911.
.. [3] P. P. Khargonekar and M. A. Rotea, "Mixed H2/H∞ control: a convex optimization
   approach", *IEEE Trans. Automat. Control* 36 (1991) 824–837.
.. [4] S. Boyd, L. El Ghaoui, E. Feron, V. Balakrishnan, *Linear Matrix Inequalities in
   System and Control Theory*, SIAM 1994, §7.2 (quadratic stabilisation of polytopic
   systems).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import control as ct
import numpy as np

from ..errors import DesignFileError, SynthesisError
from .scaling import ScaledPlant, scale_plant

__all__ = ["PoleRegion", "LMIResult", "region_state_feedback", "region_output_feedback",
           "multi_model_state_feedback", "multi_model_output_feedback", "common_certificate",
           "mixed_h2_hinf_state_feedback", "scale_like", "closed_loop_norm", "H2Channel"]


# --------------------------------------------------------------------------- regions
@dataclass(frozen=True)
class PoleRegion:
    """Closed-loop poles with ``Re λ ≤ −sigma``, damping ``≥ zeta``, ``|λ| ≤ omega_max``.

    Attributes
    ----------
    sigma : float
        1/s (0: the open left half plane).
    zeta : float
        Damping ratio in [0, 1) (0: no sector).
    omega_max : float
        rad/s (``inf``: no disc).
    """

    sigma: float = 0.0
    zeta: float = 0.0
    omega_max: float = math.inf

    def __post_init__(self):
        if not (self.sigma >= 0 and 0 <= self.zeta < 1 and self.omega_max > self.sigma):
            raise ValueError(f"pole region: need sigma ≥ 0, 0 ≤ zeta < 1, omega_max > sigma; "
                             f"got {self}")

    @classmethod
    def from_table(cls, table: dict, path=None) -> PoleRegion:
        """The region of a design file's ``[synthesis.pole_region]`` table (keys ``sigma``
        1/s, ``zeta``, ``omega_max`` rad/s, each optional).

        Raises
        ------
        DesignFileError
            Naming the file, the table and the key.
        """
        where = "synthesis.pole_region"
        known = {"sigma", "zeta", "omega_max"}
        for k in table:
            if k not in known:
                raise DesignFileError(path or "<design>", where, k,
                                      f"one of {', '.join(sorted(known))}")
        vals = {}
        for k, v in table.items():
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise DesignFileError(path or "<design>", where, k,
                                      f"a finite number, got {v!r}")
            vals[k] = float(v)
        if vals.get("sigma", 0.0) < 0:
            raise DesignFileError(path or "<design>", where, "sigma", "a number ≥ 0 (1/s)")
        if not 0 <= vals.get("zeta", 0.0) < 1:
            raise DesignFileError(path or "<design>", where, "zeta", "a damping ratio in [0, 1)")
        if vals.get("omega_max", math.inf) <= vals.get("sigma", 0.0):
            raise DesignFileError(path or "<design>", where, "omega_max",
                                  "a number > sigma (rad/s)")
        return cls(**vals)

    def scaled(self, omega0: float) -> PoleRegion:
        """The region for the frequency-scaled plant ``P(ω₀ s)`` (poles divided by ω₀)."""
        return PoleRegion(self.sigma / omega0, self.zeta, self.omega_max / omega0)

    def figures(self, poles) -> dict:
        """Largest real part, smallest damping, largest magnitude of ``poles``."""
        p = np.asarray(poles, complex)
        mag = np.abs(p)
        damp = np.where(mag > 0, -p.real / np.where(mag > 0, mag, 1.0), 1.0)
        return {"max_real_part": float(p.real.max()), "min_damping": float(damp.min()),
                "max_magnitude": float(mag.max())}

    def contains(self, poles, rtol: float = 1e-6) -> bool:
        """Whether every pole is in the region (to ``rtol`` of the pole's magnitude)."""
        p = np.asarray(poles, complex)
        mag = np.abs(p)
        tol = rtol * np.maximum(mag, 1.0)
        ok = p.real <= -self.sigma + tol
        if self.zeta > 0:
            ok &= -p.real >= self.zeta * mag - tol
        if math.isfinite(self.omega_max):
            ok &= mag <= self.omega_max + tol
        return bool(np.all(ok))

    def constraints(self, X, AX, margin: float = 0.0) -> list:
        """The region's LMIs in a Lyapunov matrix ``X`` and ``AX`` (cvxpy expressions, or
        arrays), each ``≺ −margin·I``."""
        import cvxpy as cp

        n = X.shape[0]
        He = AX + AX.T
        out = [_sym(He + 2 * self.sigma * X) << -margin * np.eye(n)]
        if self.zeta > 0:
            th = math.acos(self.zeta)
            s, c = math.sin(th), math.cos(th)
            Sk = AX - AX.T
            out.append(_sym(cp.bmat([[s * He, c * Sk], [-c * Sk, s * He]]))
                       << -margin * np.eye(2 * n))
        if math.isfinite(self.omega_max):
            r = self.omega_max
            out.append(_sym(cp.bmat([[-r * X, AX], [AX.T, -r * X]])) << -margin * np.eye(2 * n))
        return out


@dataclass(frozen=True)
class H2Channel:
    """The H2 channel of a mixed H2/H∞ design: exogenous inputs and performance outputs by
    signal name (``[synthesis.h2_channel]``; None: the design's default).

    Attributes
    ----------
    inputs : tuple of str or None
        Names of ``w`` signals (the design plant's ``w_names``).
    outputs : tuple of str or None
        Names of ``z`` signals (``z_names``).
    """

    inputs: tuple | None = None
    outputs: tuple | None = None

    @classmethod
    def from_table(cls, table: dict, path=None) -> H2Channel:
        """The channel of a design file's ``[synthesis.h2_channel]`` table (keys ``inputs``
        and ``outputs``, each an optional non-empty list of signal names).

        Raises
        ------
        DesignFileError
            Naming the file, the table and the key.
        """
        where = "synthesis.h2_channel"
        known = {"inputs", "outputs"}
        vals = {}
        for k, v in table.items():
            if k not in known:
                raise DesignFileError(path or "<design>", where, k,
                                      f"one of {', '.join(sorted(known))}")
            if (not isinstance(v, list) or not v
                    or not all(isinstance(x, str) and x for x in v) or len(set(v)) != len(v)):
                raise DesignFileError(path or "<design>", where, k,
                                      f"a non-empty list of distinct signal names, got {v!r}")
            vals[k] = tuple(v)
        return cls(**vals)

    def indices(self, w_names, z_names, D11: np.ndarray, default_inputs) -> tuple[list, list]:
        """Indices into ``w`` and ``z``.  Default inputs: ``default_inputs`` (names); default
        outputs: every ``z`` with no direct feedthrough from the inputs (``D11`` rows zero
        there: an H2 norm is finite only without one).

        Raises
        ------
        SynthesisError
            A name the design plant does not have, or an empty default channel.
        """
        def pick(names, known, what):
            miss = [x for x in names if x not in known]
            if miss:
                raise SynthesisError(f"h2_channel: {what} {', '.join(miss)} not in the design "
                                     f"plant (it has {', '.join(known)})", status="h2_channel",
                                     method="h2_hinf_lmi_state")
            return [list(known).index(x) for x in names]

        wi = pick(self.inputs if self.inputs is not None else tuple(default_inputs),
                  tuple(w_names), "inputs")
        if self.outputs is not None:
            zi = pick(self.outputs, tuple(z_names), "outputs")
        else:
            zi = [i for i in range(len(z_names)) if not np.any(D11[i, wi] != 0)]
        if not wi or not zi:
            raise SynthesisError("h2_channel: the H2 channel is empty (inputs "
                                 f"{wi}, outputs {zi})", status="h2_channel",
                                 method="h2_hinf_lmi_state")
        return wi, zi


def _sym(M):
    return (M + M.T) / 2


# --------------------------------------------------------------------------- plumbing
@dataclass
class LMIResult:
    """What one of these designs produced.

    Attributes
    ----------
    controller : control.StateSpace
        Output feedback: ``y → u``.  State feedback: static, ``u = controller.D @ x``.
    gain : ndarray or None
        The state-feedback gain (``u = gain @ x``), original coordinates.
    gamma : float or None
        The certified H∞ bound (the LMI's γ; multi-model: over the whole set).
    h2_bound : float or None
        The certified H2 bound ``√tr Z`` (mixed H2/H∞).
    hinf : list of float
        The achieved closed-loop H∞ norms, one per plant (computed, slycot ab13dd).
    h2 : list of float
        The achieved H2 norms of the H2 channel (mixed problems).
    poles : list of ndarray
        Closed-loop poles, one array per plant.
    info : dict
        Solver, status, times, scaling, region figures.
    """

    controller: ct.StateSpace
    gain: np.ndarray | None
    gamma: float | None
    h2_bound: float | None
    hinf: list
    h2: list = field(default_factory=list)
    poles: list = field(default_factory=list)
    info: dict = field(default_factory=dict)


def scale_like(P: ct.StateSpace, sp: ScaledPlant) -> ct.StateSpace:
    """``P`` in the coordinates of another plant's scaling ``sp`` (same ``T``, ``S_u``,
    ``S_y``, ω₀; ``sp.modal`` must be None): vertices of a multi-model problem must share
    coordinates for a common Lyapunov matrix to mean anything."""
    if sp.modal is not None:
        raise ValueError("scale_like: a modal scaling is plant-specific")
    A, B, C, D = (np.array(M, dtype=float) for M in (P.A, P.B, P.C, P.D))
    nw, nz = B.shape[1] - sp.ncon, C.shape[0] - sp.nmeas
    B[:, nw:] *= sp.su[None, :]
    D[:, nw:] *= sp.su[None, :]
    C[nz:] *= sp.sy[:, None]
    D[nz:] *= sp.sy[:, None]
    t, w0 = sp.t, sp.omega0
    r = math.sqrt(w0)
    return ct.ss(A * (t[None, :] / t[:, None]) / w0, B / t[:, None] / r, C * t[None, :] / r, D)


def _blocks(P: ct.StateSpace, nmeas: int, ncon: int):
    nw, nz = P.ninputs - ncon, P.noutputs - nmeas
    return (P.A, P.B[:, :nw], P.B[:, nw:], P.C[:nz], P.C[nz:], P.D[:nz, :nw], P.D[:nz, nw:],
            P.D[nz:, :nw], P.D[nz:, nw:])


def _solve(prob, time_limit: float) -> dict:
    """Clarabel; SCS only when Clarabel raises a solver error (recorded)."""
    import cvxpy as cp

    from .lmi import CLARABEL_SETTINGS

    t0 = time.perf_counter()
    info = {"solver": "CLARABEL"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        try:
            prob.solve(solver=cp.CLARABEL, time_limit=float(time_limit), **CLARABEL_SETTINGS)
        except cp.error.SolverError as exc:
            info.update(clarabel_error=str(exc), solver="SCS (Clarabel failed)")
            prob.solve(solver=cp.SCS, eps=1e-7, max_iters=200000)
    info.update(status=prob.status, time=time.perf_counter() - t0,
                iterations=prob.solver_stats.num_iters if prob.solver_stats else None)
    return info


def _ok(info: dict, what: str, method: str):
    if info["status"] not in ("optimal", "optimal_inaccurate"):
        raise SynthesisError(f"{what}: the LMI is {info['status']} ({info})",
                             status=info["status"], method=method)


def closed_loop_norm(P: ct.StateSpace, K: ct.StateSpace, nmeas: int, ncon: int):
    """Poles and H∞ norm (``inf`` when unstable) of ``P ⋆ K``."""
    from .lmi import closed_loop_hinf

    CL = P.lft(K, nu=ncon, ny=nmeas)
    return np.linalg.eigvals(CL.A), closed_loop_hinf(P, K, nmeas, ncon)[1]


def _state_plant(P: ct.StateSpace, ncon: int, nmeas: int) -> ct.StateSpace:
    """``P`` with its measurement replaced by the state (``y = x``)."""
    A, B1, B2, C1, _C2, D11, D12, _D21, _D22 = _blocks(P, nmeas, ncon)
    n = A.shape[0]
    return ct.ss(A, np.hstack([B1, B2]), np.vstack([C1, np.eye(n)]),
                 np.vstack([np.hstack([D11, D12]), np.zeros((n, B1.shape[1] + B2.shape[1]))]))


def _static(F: np.ndarray) -> ct.StateSpace:
    nu, n = F.shape
    return ct.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((nu, 0)), F)


# --------------------------------------------------------------------------- state feedback
def _state_feedback(vertices, *, region=None, gamma=None, minimise_gamma=True, h2=None,
                    bound=1e6, eps=1e-8, suboptimality=1e-2, time_limit=600.0):
    """The core state-feedback LMI over scaled vertex blocks (common X, W).

    Minimise γ (``gamma`` None, ``minimise_gamma``), or, with ``h2 = {"w": …, "z": …}``,
    minimise ``tr Z`` of that channel under the H∞ bound ``gamma`` (None: no bound).  When
    γ is minimised the gain comes from a centred solution at ``(1 + suboptimality) γ*``
    (γ* is an infimum that ever higher gains approach): ``X ⪰ τI`` with τ maximised and
    ``X ⪯ 10 λ_max(X*)``; W is then bounded by the LMI itself (``D12`` of full column rank).
    Returns ``(F_s, γ, h2 bound, info)``.
    """
    import cvxpy as cp

    A0, _B1, B2_0, *_ = vertices[0]["blocks"]
    n, nu = A0.shape[0], B2_0.shape[1]
    X = cp.Variable((n, n), symmetric=True)
    W = cp.Variable((nu, n))
    Z = cp.Variable((len(h2["z"]), len(h2["z"])), symmetric=True) if h2 is not None else None

    def lmis(g):
        cons = [X >> eps * np.eye(n)]
        for v in vertices:
            A, B1, B2, C1, _C2, D11, D12, _D21, _D22 = v["blocks"]
            AX = A @ X + B2 @ W
            if g is not None:
                wi, zi = v.get("hinf_w", slice(None)), v.get("hinf_z", slice(None))
                Bw, Cz, Dzw, Dzu = B1[:, wi], C1[zi], D11[zi][:, wi], D12[zi]
                nw, nz = Bw.shape[1], Cz.shape[0]
                CX = Cz @ X + Dzu @ W
                if h2 is None:  # X/γ is the Lyapunov matrix: γ enters linearly
                    M = cp.bmat([[AX + AX.T, Bw, CX.T], [Bw.T, -g * np.eye(nw), Dzw.T],
                                 [CX, Dzw, -g * np.eye(nz)]])
                else:  # γ fixed; X bounds the channel's controllability Gramian, as for H2
                    M = cp.bmat([[AX + AX.T, Bw, CX.T], [Bw.T, -np.eye(nw), Dzw.T],
                                 [CX, Dzw, -g ** 2 * np.eye(nz)]])
                cons.append(_sym(M) << -eps * np.eye(n + nw + nz))
            if h2 is not None:
                wi, zi = h2["w"], h2["z"]
                if np.any(D11[zi][:, wi] != 0):
                    raise SynthesisError("mixed H2/H∞: the H2 channel has a direct "
                                         "feedthrough (D11 ≠ 0): its H2 norm is infinite",
                                         status="D11", method="mixed_h2_hinf")
                cons.append(_sym(AX + AX.T + B1[:, wi] @ B1[:, wi].T) << -eps * np.eye(n))
                CX2 = C1[zi] @ X + D12[zi] @ W
                cons.append(_sym(cp.bmat([[Z, CX2], [CX2.T, X]]))
                            >> eps * np.eye(len(zi) + n))
            if region is not None:
                cons += region.constraints(X, AX, eps)
            if g is None and h2 is None:
                cons.append(_sym(AX + AX.T) << -eps * np.eye(n))
        return cons

    minimise = gamma is None and minimise_gamma and h2 is None
    g = cp.Variable() if minimise else gamma
    if h2 is not None:
        obj = cp.Minimize(cp.trace(Z))
    elif minimise:
        obj = cp.Minimize(g)
    else:
        obj = cp.Minimize(0)
    prob = cp.Problem(obj, lmis(g) + [X << bound * np.eye(n)])
    info = _solve(prob, time_limit)
    _ok(info, "state-feedback LMI", "lmi_state_feedback")
    gam = float(g.value) if minimise else gamma
    if minimise:
        info["gamma_star"] = gam
        g1 = gam * (1 + suboptimality)
        tau = cp.Variable()
        qmax = 10.0 * float(np.linalg.eigvalsh(_sym(X.value)).max())
        Xv, Wv = X.value, W.value
        prob2 = cp.Problem(cp.Maximize(tau), lmis(g1) + [X >> tau * np.eye(n),
                                                          X << qmax * np.eye(n)])
        info2 = _solve(prob2, time_limit)
        info["centring"] = info2
        if info2["status"] in ("optimal", "optimal_inaccurate") and X.value is not None:
            gam = g1
        else:  # keep the γ* solution
            X.value, W.value = Xv, Wv
    Fs = W.value @ np.linalg.inv(X.value)
    h2b = math.sqrt(max(float(np.trace(Z.value)), 0.0)) if Z is not None else None
    info["cond_X"] = float(np.linalg.cond(X.value))
    return Fs, gam, h2b, info


def _scaled_vertices(plants, nmeas, ncon, frequency=True):
    """One scaling (the first plant's) applied to every plant."""
    sp = scale_plant(plants[0], nmeas, ncon, frequency=frequency)
    return sp, [{"blocks": _blocks(scale_like(P, sp), nmeas, ncon)} for P in plants]


def _sf_result(plants, nmeas, ncon, sp, Fs, gam, h2b, info, t0, region=None, h2=None):
    F = sp.state_gain(Fs)
    K = _static(F)
    hinf, h2n, poles = [], [], []
    for P in plants:
        Ps = _state_plant(P, ncon, nmeas)
        ev, hn = closed_loop_norm(Ps, K, P.nstates, ncon)
        poles.append(ev)
        hinf.append(hn)
        if h2 is not None:
            from .loop import h2_norm

            CL = Ps.lft(K, nu=ncon, ny=P.nstates)
            h2n.append(h2_norm(ct.ss(CL.A, CL.B[:, h2["w"]], CL.C[h2["z"]],
                                     CL.D[h2["z"]][:, h2["w"]])) if hn < math.inf
                       else math.inf)
    info = {**info, "omega0": sp.omega0, "time_total": time.perf_counter() - t0}
    _check_certificate(gam, hinf, "‖T‖∞", info)
    if h2b is not None:
        _check_certificate(h2b, h2n, "H2 norm", info)
    if region is not None:
        info["region"] = [region.figures(p) for p in poles]
        info["in_region"] = [region.contains(p) for p in poles]
    return LMIResult(controller=K, gain=F, gamma=gam, h2_bound=h2b, hinf=hinf, h2=h2n,
                     poles=poles, info=info)


#: Relative slack of :func:`_check_certificate` (the achieved norms are computed to ~1e-6).
CERTIFICATE_RTOL = 1e-4


def _check_certificate(bound, achieved, what: str, info: dict) -> None:
    """Raise when an LMI's bound does not bound what its gain achieves at every plant.

    A solution the solver calls "optimal_inaccurate" (SCS after Clarabel failed, say) can be
    infeasible: on three ARIS vertices SCS stopped at its iteration limit with γ* below the
    single-model optimum, and the gain achieved 6–12 % more than the γ it claimed.  Such a
    solution is no certificate, and nothing downstream may present it as one.
    """
    if bound is None or not achieved:
        return
    worst = int(np.argmax(achieved))
    if not achieved[worst] <= bound * (1 + CERTIFICATE_RTOL):
        raise SynthesisError(
            f"state-feedback LMI: its bound {bound:.6g} does not bound the achieved {what} "
            f"{achieved[worst]:.6g} at plant {worst} (solver {info.get('solver')}, status "
            f"{info.get('status')}): the solution is no certificate", gamma=bound,
            status="certificate", method="lmi_state_feedback")


def region_state_feedback(P: ct.StateSpace, nmeas: int, ncon: int,
                          region: PoleRegion | None, *, time_limit: float = 600.0,
                          bound: float = 1e6) -> LMIResult:
    """H∞ state feedback with the closed-loop poles in ``region`` (module notes).

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant (``nmeas`` last outputs — not used: the state is measured —,
        ``ncon`` last inputs).
    region : PoleRegion or None
        None: the unconstrained H∞ state-feedback optimum (the same LMI without the region).

    Returns
    -------
    LMIResult
        ``gamma``: the LMI's γ (bound on the achieved norm), ``hinf[0]`` the achieved norm,
        ``info["in_region"]``.
    """
    t0 = time.perf_counter()
    sp, verts = _scaled_vertices([P], nmeas, ncon)
    reg = region.scaled(sp.omega0) if region is not None else None
    Fs, gam, _, info = _state_feedback(verts, region=reg, bound=bound, time_limit=time_limit)
    return _sf_result([P], nmeas, ncon, sp, Fs, gam, None, info, t0, region=region)


def multi_model_state_feedback(plants, nmeas: int, ncon: int, *,
                               region: PoleRegion | None = None, time_limit: float = 600.0,
                               bound: float = 1e6) -> LMIResult:
    """One H∞ state-feedback gain for a set of plants, one Lyapunov matrix for all.

    Parameters
    ----------
    plants : sequence of control.StateSpace
        Generalized plants with the same partition and the same state coordinates (the
        first is the nominal one: its scaling is used for all).
    region : PoleRegion, optional
        Also place every vertex's poles.

    Returns
    -------
    LMIResult
        ``gamma``: the certified bound over the convex hull of the vertices; ``hinf``: the
        achieved norm at each vertex.
    """
    t0 = time.perf_counter()
    plants = list(plants)
    sp, verts = _scaled_vertices(plants, nmeas, ncon)
    reg = region.scaled(sp.omega0) if region is not None else None
    Fs, gam, _, info = _state_feedback(verts, region=reg, bound=bound, time_limit=time_limit)
    return _sf_result(plants, nmeas, ncon, sp, Fs, gam, None, info, t0, region=region)


def mixed_h2_hinf_state_feedback(P: ct.StateSpace, nmeas: int, ncon: int, h2_inputs,
                                 h2_outputs, gamma: float | None, *, hinf_inputs=None,
                                 hinf_outputs=None, time_limit: float = 600.0,
                                 bound: float = 1e6) -> LMIResult:
    """Minimise the H2 norm of ``w[h2_inputs] → z[h2_outputs]`` subject to
    ``‖T_{z∞ w∞}‖∞ < gamma`` (module notes), state feedback, one Lyapunov matrix.

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant.
    h2_inputs, h2_outputs : sequence of int
        Indices into ``w`` and ``z`` of the H2 channel (its ``D11`` block must be 0).
    gamma : float or None
        The H∞ bound; None: no H∞ constraint (the H2-optimal state feedback).
    hinf_inputs, hinf_outputs : sequence of int, optional
        The H∞ channel (default: every ``w`` and ``z``).

    Returns
    -------
    LMIResult
        ``h2_bound`` (√tr Z), ``h2[0]`` the achieved H2 norm of the channel, ``hinf[0]`` the
        achieved H∞ norm of the whole ``w → z`` (``info["hinf_channel"]``: of the bounded
        channel).
    """
    t0 = time.perf_counter()
    h2 = {"w": list(h2_inputs), "z": list(h2_outputs)}
    sp, verts = _scaled_vertices([P], nmeas, ncon)
    wi = slice(None) if hinf_inputs is None else list(hinf_inputs)
    zi = slice(None) if hinf_outputs is None else list(hinf_outputs)
    for v in verts:
        v.update(hinf_w=wi, hinf_z=zi)
    # ‖P(ω₀ ·)‖₂ = ‖P‖₂ / √ω₀: the bound is mapped back
    Fs, gam, h2b, info = _state_feedback(verts, gamma=gamma, minimise_gamma=False, h2=h2,
                                         bound=bound, time_limit=time_limit)
    h2b = h2b * math.sqrt(sp.omega0)
    res = _sf_result([P], nmeas, ncon, sp, Fs, gam, h2b, info, t0, h2=h2)
    Ps = _state_plant(P, ncon, nmeas)
    CL = Ps.lft(res.controller, nu=ncon, ny=P.nstates)
    nwz = (list(range(P.ninputs - ncon)) if hinf_inputs is None else list(hinf_inputs),
           list(range(P.noutputs - nmeas)) if hinf_outputs is None else list(hinf_outputs))
    from .loop import hinf_norm

    res.info["hinf_channel"] = hinf_norm(ct.ss(CL.A, CL.B[:, nwz[0]], CL.C[nwz[1]],
                                               CL.D[nwz[1]][:, nwz[0]])) \
        if res.hinf[0] < math.inf else math.inf
    return res


# --------------------------------------------------------------------------- output feedback
def _cov_reconstruct(blocks, X, Y, Ah, Bh, Ch, Dk):
    """The controller of the change of variables with ``M = I``, ``N = I − XY``."""
    A, _B1, B2, _C1, C2, *_ = blocks
    N = np.eye(A.shape[0]) - X @ Y
    Ck = Ch - Dk @ C2 @ Y
    Bk = np.linalg.solve(N, Bh - X @ B2 @ Dk)
    Ak = np.linalg.solve(N, Ah - N @ Bk @ C2 @ Y - X @ B2 @ Ck - X @ (A + B2 @ Dk @ C2) @ Y)
    return ct.ss(Ak, Bk, Ck, Dk), float(np.linalg.cond(N))


def region_output_feedback(P: ct.StateSpace, nmeas: int, ncon: int,
                           region: PoleRegion | None, *, coupling_margin: float = 1e-2,
                           bound: float = 1e6, eps: float = 1e-8,
                           strictly_proper: bool = False, exact_gamma: bool = False,
                           time_limit: float = 600.0,
                           method: str = "region_output_feedback") -> LMIResult:
    """H∞ output feedback with the closed-loop poles in ``region`` (Scherer, Gahinet &
    Chilali's change of variables, common Lyapunov matrix: conservative).  With
    ``region=None`` this is the plain change-of-variables H∞ LMI ([4]_ of
    :mod:`aris_ctrl.design.lmi`), which :func:`aris_ctrl.design.synthesis.hinf_lmi` uses
    for ``strictly_proper=True``.

    Variables X, Y (n × n, symmetric), Â, B̂, Ĉ, D̂ and γ; with ``D22 = 0``::

        [ AY+YAᵀ+B2Ĉ+ĈᵀB2ᵀ   *                    *                 *  ]
        [ Â+(A+B2D̂C2)ᵀ       AᵀX+XA+B̂C2+C2ᵀB̂ᵀ    *                 *  ]  ≺ 0.
        [ (B1+B2D̂D21)ᵀ       (XB1+B̂D21)ᵀ          −γI               *  ]
        [ C1Y+D12Ĉ           C1+D12D̂C2            D11+D12D̂D21      −γI ]

    The coupling is tightened to ``[Y βI; βI X] ⪰ 0``, ``β = 1 + coupling_margin``, so that
    ``I − XY`` stays invertible; ``X, Y ⪯ bound·I``.  The controller is checked on ``P``:
    poles and achieved norm are computed, ``info["in_region"]`` says whether the poles of
    the actual closed loop are in the region.

    Parameters
    ----------
    strictly_proper : bool
        ``D̂ = D_K = 0``.
    exact_gamma : bool
        Also solve with ``β = 1`` first: the LMI optimum γ*, ``info["gamma_star"]``.
    method : str
        The method named in errors.

    Raises
    ------
    SynthesisError
        Infeasible or solver failure; a controller that does not stabilise ``P``.
    """
    import cvxpy as cp

    t0 = time.perf_counter()
    sp = scale_plant(P, nmeas, ncon, frequency=True)
    blocks = sp.blocks()
    A, B1, B2, C1, C2, D11, D12, D21, D22 = blocks
    if np.any(D22 != 0):
        raise SynthesisError(f"{method}: the design plant has D22 ≠ 0 (not supported)",
                             status="D22", method=method)
    n, nw, nz, nu, ny = A.shape[0], B1.shape[1], C1.shape[0], B2.shape[1], C2.shape[0]
    X = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((n, n), symmetric=True)
    Ah, Bh, Ch = cp.Variable((n, n)), cp.Variable((n, ny)), cp.Variable((nu, n))
    Dh = np.zeros((nu, ny)) if strictly_proper else cp.Variable((nu, ny))
    g = cp.Variable()
    I_n = np.eye(n)
    AY = A @ Y + B2 @ Ch
    AX = X @ A + Bh @ C2
    M21 = Ah + (A + B2 @ Dh @ C2).T
    M31 = (B1 + B2 @ Dh @ D21).T
    M32 = (X @ B1 + Bh @ D21).T
    M41 = C1 @ Y + D12 @ Ch
    M42 = C1 + D12 @ Dh @ C2
    M43 = D11 + D12 @ Dh @ D21
    L = cp.bmat([[AY + AY.T, M21.T, M31.T, M41.T], [M21, AX + AX.T, M32.T, M42.T],
                 [M31, M32, -g * np.eye(nw), M43.T], [M41, M42, M43, -g * np.eye(nz)]])
    Pt = cp.bmat([[Y, I_n], [I_n, X]])
    rest = [X << bound * I_n, Y << bound * I_n]
    if region is not None:
        Acal = cp.bmat([[AY, A + B2 @ Dh @ C2], [Ah, AX]])
        rest += region.scaled(sp.omega0).constraints(_sym(Pt), Acal, eps)

    def cons(beta):
        return [_sym(L) << -eps * np.eye(2 * n + nw + nz),
                _sym(cp.bmat([[Y, beta * I_n], [beta * I_n, X]])) >> 0, *rest]

    gamma_star = None
    if exact_gamma:  # the LMI optimum itself, without the coupling margin
        first = _solve(cp.Problem(cp.Minimize(g), cons(1.0)), time_limit)
        if first["status"] in ("optimal", "optimal_inaccurate") and g.value is not None:
            gamma_star = float(g.value)
    beta = 1.0 + coupling_margin
    info = _solve(cp.Problem(cp.Minimize(g), cons(beta)), time_limit)
    if info["status"] not in ("optimal", "optimal_inaccurate") or X.value is None:
        raise SynthesisError(f"{method}: the LMI is {info['status']} ({info})",
                             gamma=gamma_star, status=info["status"], method=method)
    Ks, condN = _cov_reconstruct(blocks, _sym(X.value), _sym(Y.value), Ah.value, Bh.value,
                                 Ch.value, np.zeros((nu, ny)) if strictly_proper else Dh.value)
    K = sp.controller(Ks)
    ev, hn = closed_loop_norm(P, K, nmeas, ncon)
    if not ev.real.max() < 0:
        raise SynthesisError(f"{method}: the controller does not stabilise the "
                             f"plant (largest real part {ev.real.max():.3g}, γ {g.value})",
                             gamma=float(g.value), status="reconstruction", method=method)
    info.update(omega0=sp.omega0, cond_N=condN, beta=beta, n=n, lmi_size=2 * n + nw + nz,
                time_total=time.perf_counter() - t0)
    if gamma_star is not None:
        info["gamma_star"] = gamma_star
    if region is not None:
        info["region"] = [region.figures(ev)]
        info["in_region"] = [region.contains(ev, rtol=1e-4)]
    return LMIResult(controller=K, gain=None, gamma=float(g.value), h2_bound=None,
                     hinf=[hn], poles=[ev], info=info)


def common_certificate(closed_loops, *, bound: float = 1e6, eps: float = 1e-8,
                       time_limit: float = 600.0) -> dict:
    """One Lyapunov matrix for a set of closed loops ``w → z`` (analysis LMI): minimise γ
    with ``[A_iᵀX + XA_i, XB_i, C_iᵀ; ·, −γI, D_iᵀ; ·, ·, −γI] ≺ 0`` for every i.

    The closed loops must share state coordinates (they are put in the first one's scaled
    coordinates here).  Returns ``{"certified": bool, "gamma": γ or None, "status", …}``:
    certified means every system in the convex hull of the closed loops' data is stable
    with H∞ norm < γ.
    """
    import cvxpy as cp

    cls = [ct.ss(c) for c in closed_loops]
    sp = scale_plant(cls[0], 0, 0, io=False, frequency=True)
    scaled = [scale_like(c, sp) for c in cls]
    n = scaled[0].nstates
    X = cp.Variable((n, n), symmetric=True)
    g = cp.Variable()
    cons = [X >> eps * np.eye(n), X << bound * np.eye(n)]
    for c in scaled:
        A, B, C, D = c.A, c.B, c.C, c.D
        nw, nz = B.shape[1], C.shape[0]
        M = cp.bmat([[A.T @ X + X @ A, X @ B, C.T], [B.T @ X, -g * np.eye(nw), D.T],
                     [C, D, -g * np.eye(nz)]])
        cons.append(_sym(M) << -eps * np.eye(n + nw + nz))
    prob = cp.Problem(cp.Minimize(g), cons)
    info = _solve(prob, time_limit)
    ok = info["status"] in ("optimal", "optimal_inaccurate") and g.value is not None
    info.update(certified=bool(ok), gamma=float(g.value) if ok else None, n=n)
    return info


def multi_model_output_feedback(plants, nmeas: int, ncon: int, *, time_limit: float = 600.0,
                                bound: float = 1e6,
                                state_feedback: LMIResult | None = None) -> LMIResult:
    """Output feedback for a set of plants: the multi-model state-feedback gain
    (:func:`multi_model_state_feedback`) on a Kalman estimator designed at the nominal plant
    (``plants[0]``: process noise ``B1 w``, measurement noise ``D21 w``), then
    :func:`common_certificate` over every vertex's closed loop (module notes: what is and is
    not guaranteed).

    ``state_feedback``: a :func:`multi_model_state_feedback` result for the same plants, if
    already computed.

    Returns
    -------
    LMIResult
        ``hinf``: achieved norm per vertex; ``gamma``: the common certificate's γ (None
        when no common certificate was found); ``info["certificate"]``.
    """
    t0 = time.perf_counter()
    plants = list(plants)
    sf = state_feedback if state_feedback is not None else multi_model_state_feedback(
        plants, nmeas, ncon, time_limit=time_limit, bound=bound)
    sp = scale_plant(plants[0], nmeas, ncon, frequency=False)
    A, B1, B2, C1, C2, D11, D12, D21, D22 = sp.blocks()
    try:
        _Pf, _, G = ct.care(A.T, C2.T, B1 @ B1.T, D21 @ D21.T, B1 @ D21.T)
    except Exception as exc:  # noqa: BLE001 - slycot/scipy raise several types
        raise SynthesisError(f"multi_model_output_feedback: estimator: {exc}",
                             status="estimator", method="multi_model_output_feedback") from exc
    L = G.T
    # the gain on the scaled states: u_s = F_s x_s, with u = S_u u_s and x = T x_s
    Fs = (sf.gain * sp.t[None, :]) / sp.su[:, None]
    Ak = A + B2 @ Fs - L @ C2 - L @ D22 @ Fs
    K = sp.controller(ct.ss(Ak, L, Fs, np.zeros((ncon, nmeas))))
    hinf, poles, cls = [], [], []
    for P in plants:
        ev, hn = closed_loop_norm(P, K, nmeas, ncon)
        poles.append(ev)
        hinf.append(hn)
        cls.append(P.lft(K, nu=ncon, ny=nmeas))
    cert = common_certificate(cls, time_limit=time_limit, bound=bound) \
        if all(h < math.inf for h in hinf) else {"certified": False, "gamma": None,
                                                  "status": "a vertex is unstable"}
    info = {"state_feedback": {"gamma": sf.gamma, "hinf": sf.hinf, **sf.info},
            "certificate": cert, "time_total": time.perf_counter() - t0,
            "estimator": "Kalman filter at plants[0]"}
    return LMIResult(controller=K, gain=sf.gain, gamma=cert.get("gamma"), h2_bound=None,
                     hinf=hinf, poles=poles, info=info)
