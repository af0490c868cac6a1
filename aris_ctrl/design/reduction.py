"""Controller order reduction: balanced truncation, plain and closed-loop weighted, with the
closed loop recomputed after every reduction.

Methods
-------
* **Balanced truncation** (:func:`balanced_truncation`): :func:`control.balred` (slycot
  ``ab09ad``; for an unstable controller ``ab09md``, which keeps the unstable part and
  reduces the stable one, Hsu & Hou [3]_).  For a stable ``K`` of order n and a reduced
  ``K_r`` of order r the error obeys the a-priori bound ([1]_, Thm 7.9)::

      ‖K − K_r‖∞ ≤ 2 (σ_{r+1} + … + σ_n),       σ_i the Hankel singular values of K.

  The bound says nothing about the closed loop: on ARIS's 54-state H∞ controller plain
  truncation to 46 states already destabilises the loop, though σ₄₇ is 5 decades below σ₁
  — the plant amplifies the controller's error where the controller's own Gramians do not
  look.
* **Frequency-weighted balanced truncation** (Enns [2]_; :func:`weighted_balanced_truncation`):
  the controllability Gramian of ``K V`` and the observability Gramian of ``W K``, restricted
  to K's states, are balanced and truncated, so that ``W (K − K_r) V`` is small where it
  matters.  slycot 0.7.1 has no ``ab09id``; the Gramians come from
  :func:`scipy.linalg.solve_continuous_lyapunov` on balanced realisations, the balancing by
  the square-root method.  No a-priori error bound exists for Enns' method; the closed loop
  is always recomputed.
* **Closed-loop weights** (:func:`closed_loop_weights`), from the generalized plant ``P``
  closed with ``K`` (``u = K y + d``, ``d`` a test input at the controls):

  - ``"input"`` (default): ``V = T_{y←w}`` — the controller's input as the exogenous inputs
    drive it in closed loop (one-sided);
  - ``"performance"``: ``V = T_{y←w}`` and ``W = T_{z←d}``: to first order a controller
    error Δ changes the closed loop by ``T_{z←d} Δ T_{y←w}`` (two-sided);
  - ``"stability"``: ``V = T_{y←d} = (I − P22 K)⁻¹ P22``: the closed loop stays stable when
    ``‖Δ V‖∞ < 1`` (small gain, sufficient only).

  On ARIS ``"input"`` keeps the achieved norm to 32 states, ``"performance"`` to 34 within
  2.5 %, ``"stability"`` to 46, plain truncation to 48 (``benchmarks/RESULTS.md``).

**Never assume the reduced norm.**  :func:`reduce_controller` closes the full plant with the
reduced controller and computes its H∞ norm (slycot ab13dd) and poles; :func:`smallest_order`
scans the orders and adds the loop's disk margins (:mod:`aris_ctrl.design.margins`,
``control.disk_margins``) for the candidates.

References
----------
.. [1] K. Zhou, J. C. Doyle, K. Glover, *Robust and Optimal Control*, Prentice Hall 1996,
   ch. 7 (balanced truncation, the 2Σσ bound) and ch. 19 (controller order reduction).
.. [2] D. Enns, "Model reduction with balanced realizations: an error bound and a frequency
   weighted generalization", *Proc. 23rd IEEE CDC*, 1984, 127–132.
.. [3] C. S. Hsu and D. Hou, "Reducing unstable linear control systems via real Schur
   transformation", *Electronics Letters* 27 (1991) 984–986.
.. [4] B. D. O. Anderson and Y. Liu, "Controller reduction: concepts and approaches",
   *IEEE Trans. Automat. Control* 34 (1989) 802–812 (closed-loop weights).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import control as ct
import numpy as np
import scipy.linalg

from ..errors import SynthesisError
from .scaling import balanced

__all__ = ["ReducedController", "hankel_singular_values", "balanced_truncation",
           "truncation_bound", "closed_loop_weights", "weighted_balanced_truncation",
           "reduce_controller", "smallest_order", "loop_disk_margins", "WEIGHTINGS"]

#: The closed-loop weightings :func:`closed_loop_weights` knows, and ``"none"``.
WEIGHTINGS = ("none", "input", "performance", "stability")


def _plain(sys) -> ct.StateSpace:
    s = ct.ss(sys)
    return ct.ss(s.A, s.B, s.C, s.D)


def _split_stable(K: ct.StateSpace):
    """``K = K_s + K_u`` with the stable poles (Re λ < 0) in ``K_s`` (ordered real Schur form
    and a Sylvester equation decoupling the two blocks); ``K_u`` carries ``D``."""
    A = np.asarray(K.A, float)
    T, Z, ns = scipy.linalg.schur(A, output="real", sort="lhp")
    B, C = Z.T @ K.B, K.C @ Z
    n = A.shape[0]
    if ns in (0, n):
        if ns == n:
            return ct.ss(T, B, C, np.zeros_like(K.D)), None
        return None, ct.ss(T, B, C, K.D)
    A11, A12, A22 = T[:ns, :ns], T[:ns, ns:], T[ns:, ns:]
    X = scipy.linalg.solve_sylvester(A11, -A22, -A12)  # A11 X − X A22 + A12 = 0
    Bs = B[:ns] - X @ B[ns:]
    Cu = C[:, ns:] + C[:, :ns] @ X
    return (ct.ss(A11, Bs, C[:, :ns], np.zeros_like(K.D)),
            ct.ss(A22, B[ns:], Cu, K.D))


def hankel_singular_values(K: ct.StateSpace) -> np.ndarray:
    """Hankel singular values of the stable part of ``K``, largest first (slycot ``ab09md``
    with ``nr`` = n, which reports them without truncating)."""
    from slycot import ab09md

    K = _plain(K)
    n = K.nstates
    if n == 0:
        return np.zeros(0)
    out = ab09md("C", "B", "N", n, K.ninputs, K.noutputs, K.A.copy(), K.B.copy(),
                 K.C.copy(), alpha=0.0, nr=n, tol=0.0)
    return np.asarray(out[5], float)


def truncation_bound(hsv, order: int, n_unstable: int = 0) -> float:
    """The balanced-truncation bound ``2 Σ_{i > r} σ_i`` for a reduced order ``order``
    (``n_unstable`` unstable states are kept and do not count)."""
    k = max(order - n_unstable, 0)
    return 2.0 * float(np.sum(np.asarray(hsv)[k:]))


def balanced_truncation(K: ct.StateSpace, order: int):
    """Balanced truncation of ``K`` to ``order`` states (:func:`control.balred`).

    Returns
    -------
    Kr : control.StateSpace
    bound : float
        ``2 Σ`` of the discarded Hankel singular values (stable part): ``‖K − K_r‖∞`` is at
        most this.
    hsv : ndarray
        The Hankel singular values of the stable part.
    """
    K = _plain(K)
    n = K.nstates
    if order >= n:
        return K, 0.0, hankel_singular_values(K)
    nu = int(np.sum(np.linalg.eigvals(K.A).real >= 0))
    if order < nu:
        raise SynthesisError(f"balanced truncation: K has {nu} unstable states, more than "
                             f"the order {order} asked for", status="order", method="reduce")
    hsv = hankel_singular_values(K)
    Kr = ct.balred(K, order)
    return Kr, truncation_bound(hsv, order, nu), hsv


def _gram(sys: ct.StateSpace, kind: str) -> np.ndarray:
    A = np.asarray(sys.A, float)
    if kind == "c":
        G = scipy.linalg.solve_continuous_lyapunov(A, -sys.B @ sys.B.T)
    else:
        G = scipy.linalg.solve_continuous_lyapunov(A.T, -sys.C.T @ sys.C)
    return (G + G.T) / 2


def _psd_factor(G: np.ndarray) -> np.ndarray:
    """``L`` with ``L Lᵀ = G`` for a symmetric positive semidefinite ``G`` (negative
    rounding eigenvalues set to zero)."""
    w, V = np.linalg.eigh(G)
    return V * np.sqrt(np.clip(w, 0.0, None))[None, :]


def _cascade(first: ct.StateSpace, second: ct.StateSpace) -> ct.StateSpace:
    """``second · first`` with the states ordered [first, second]."""
    A = np.block([[first.A, np.zeros((first.nstates, second.nstates))],
                  [second.B @ first.C, second.A]])
    B = np.vstack([first.B, second.B @ first.D])
    C = np.hstack([second.D @ first.C, second.C])
    return ct.ss(A, B, C, second.D @ first.D)


def weighted_balanced_truncation(K: ct.StateSpace, order: int, V: ct.StateSpace | None = None,
                                 W: ct.StateSpace | None = None):
    """Enns' frequency-weighted balanced truncation of ``K`` to ``order`` states.

    Parameters
    ----------
    K : control.StateSpace
        The controller (ny → nu).  Unstable poles are kept exactly; the stable part is
        reduced.
    order : int
    V : control.StateSpace, optional
        Stable input weight (· → ny): ``K V``'s controllability Gramian is used.
    W : control.StateSpace, optional
        Stable output weight (nu → ·): ``W K``'s observability Gramian is used.  With
        neither weight this is plain balanced truncation.

    Returns
    -------
    Kr : control.StateSpace
    wsv : ndarray
        The weighted Hankel singular values of the stable part, largest first.
    """
    K = _plain(K)
    Ks, Ku = _split_stable(K)
    nu_ = 0 if Ku is None else Ku.nstates
    if Ks is None or order >= K.nstates:
        return K, np.zeros(0)
    r = order - nu_
    if r < 0:
        raise SynthesisError(f"weighted balanced truncation: K has {nu_} unstable states, "
                             f"more than the order {order} asked for", status="order",
                             method="reduce")
    Ks = balanced(Ks)
    m = Ks.nstates
    for w in (V, W):
        if w is not None and w.nstates and np.linalg.eigvals(w.A).real.max() >= 0:
            raise SynthesisError("weighted balanced truncation: the weights must be stable",
                                 status="weights", method="reduce")
    Pc = _gram(_cascade(balanced(_plain(V)), Ks), "c")[-m:, -m:] if V is not None \
        else _gram(Ks, "c")
    Qo = _gram(_cascade(Ks, balanced(_plain(W))), "o")[:m, :m] if W is not None \
        else _gram(Ks, "o")
    Lc, Lo = _psd_factor(Pc), _psd_factor(Qo)
    U, s, Vt = np.linalg.svd(Lo.T @ Lc)
    if r and s[r - 1] <= 0:
        raise SynthesisError(f"weighted balanced truncation: the weighted Gramians have rank "
                             f"below {r}", status="rank", method="reduce")
    Tr = Lc @ Vt[:r].T / np.sqrt(s[:r])[None, :]
    Tl = (U[:, :r] / np.sqrt(s[:r])[None, :]).T @ Lo.T
    Kr = ct.ss(Tl @ Ks.A @ Tr, Tl @ Ks.B, Ks.C @ Tr, Ks.D)
    if Ku is not None:
        Kr = ct.parallel(Kr, Ku)
    else:
        Kr = ct.ss(Kr.A, Kr.B, Kr.C, K.D)
    return Kr, s


def closed_loop_weights(P: ct.StateSpace, K: ct.StateSpace, nmeas: int, ncon: int,
                        weighting: str = "input"):
    """The closed-loop weights ``(V, W)`` of the module notes for ``u = K y`` around ``P``.

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant, ``nmeas`` last outputs, ``ncon`` last inputs.
    K : control.StateSpace
    weighting : {"none", "input", "performance", "stability"}

    Returns
    -------
    V, W : control.StateSpace or None
    """
    if weighting not in WEIGHTINGS:
        raise SynthesisError(f"controller reduction: weighting must be one of "
                             f"{', '.join(WEIGHTINGS)}, got {weighting!r}",
                             status="weighting", method="reduce")
    if weighting == "none":
        return None, None
    A, B, C, D = (np.asarray(M, float) for M in (P.A, P.B, P.C, P.D))
    nw, nz = P.ninputs - ncon, P.noutputs - nmeas
    Bw, Bu, C1, C2 = B[:, :nw], B[:, nw:], C[:nz], C[nz:]
    D11, D12, D21, D22 = D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:]
    # inputs [w, d, u], outputs [z, y, y]: d enters where u does, y is read twice
    Pa = ct.ss(A, np.hstack([Bw, Bu, Bu]), np.vstack([C1, C2, C2]),
               np.block([[D11, D12, D12], [D21, D22, D22], [D21, D22, D22]]))
    CL = balanced(Pa.lft(_plain(K), nu=ncon, ny=nmeas))  # inputs [w, d], outputs [z, y]
    if CL.nstates and np.linalg.eigvals(CL.A).real.max() >= 0:
        raise SynthesisError("controller reduction: the full-order closed loop is unstable",
                             status="unstable", method="reduce")

    def part(rows, cols):
        return ct.ss(CL.A, CL.B[:, cols], CL.C[rows], CL.D[rows][:, cols])
    z, y = slice(0, nz), slice(nz, nz + nmeas)
    w, d = slice(0, nw), slice(nw, nw + ncon)
    if weighting == "input":
        return part(y, w), None
    if weighting == "performance":
        return part(y, w), part(z, d)
    return part(y, d), None


@dataclass
class ReducedController:
    """A reduced controller and its closed loop on the full plant, computed, not assumed.

    Attributes
    ----------
    controller : control.StateSpace
        ``y → u``, ``order`` states.
    order, full_order : int
    weighting : str
    stable : bool
        The full plant closed with it is stable.
    max_real_part : float
        Largest closed-loop real part, 1/s.
    hinf : float
        Achieved closed-loop H∞ norm on the full plant (``inf`` when unstable).
    full_hinf : float
        The same with the full-order controller.
    bound : float or None
        ``2 Σ σ`` of the discarded Hankel singular values (``weighting="none"`` only).
    singular_values : ndarray
        The (weighted) Hankel singular values of the controller's stable part.
    margins : dict
        Disk margins of the physical loop when computed (:func:`smallest_order`).
    """

    controller: ct.StateSpace
    order: int
    full_order: int
    weighting: str
    stable: bool
    max_real_part: float
    hinf: float
    full_hinf: float
    bound: float | None = None
    singular_values: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    margins: dict = field(default_factory=dict)

    def summary(self) -> dict:
        return {"order": self.order, "full_order": self.full_order,
                "weighting": self.weighting, "stable": self.stable,
                "max_real_part": self.max_real_part, "hinf_achieved": self.hinf,
                "hinf_full_order": self.full_hinf, "bound": self.bound, **self.margins}


def _closed_loop(P, K, nmeas, ncon):
    from .lmi import closed_loop_hinf

    return closed_loop_hinf(P, _plain(K), nmeas, ncon)


def reduce_controller(P: ct.StateSpace, K: ct.StateSpace, nmeas: int, ncon: int,
                      order: int, weighting: str = "input", *, weights=None,
                      full_hinf: float | None = None) -> ReducedController:
    """Reduce ``K`` to ``order`` states and close the full plant ``P`` with it.

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant (``nmeas`` last outputs, ``ncon`` last inputs).
    K : control.StateSpace
        Its controller, ``y → u`` (``u = K y``, :meth:`control.StateSpace.lft`).
    order : int
        States of the reduced controller (≥ the full order: ``K`` unchanged).
    weighting : {"none", "input", "performance", "stability"}
        ``"none"``: :func:`balanced_truncation` (with its bound); otherwise
        :func:`weighted_balanced_truncation` with :func:`closed_loop_weights`.
    weights : tuple, optional
        ``(V, W)`` already computed (saves the closed-loop build in a scan).
    full_hinf : float, optional
        The full-order closed loop's H∞ norm, if known.

    Returns
    -------
    ReducedController
    """
    K = _plain(K)
    n = K.nstates
    if order < 0:
        raise SynthesisError(f"controller reduction: order must be ≥ 0, got {order}",
                             status="order", method="reduce")
    if full_hinf is None:
        full_hinf = _closed_loop(P, K, nmeas, ncon)[1]
    bound, sv = None, np.zeros(0)
    if order >= n:
        Kr = K
        bound = 0.0
    elif weighting == "none":
        Kr, bound, sv = balanced_truncation(K, order)
    else:
        V, W = weights if weights is not None else closed_loop_weights(P, K, nmeas, ncon,
                                                                       weighting)
        Kr, sv = weighted_balanced_truncation(K, order, V, W)
    mr, hn = _closed_loop(P, Kr, nmeas, ncon)
    return ReducedController(controller=Kr, order=Kr.nstates, full_order=n,
                             weighting=weighting, stable=bool(mr < 0), max_real_part=mr,
                             hinf=hn, full_hinf=full_hinf, bound=bound, singular_values=sv)


def loop_disk_margins(dp, G, K_phys, freqs_hz) -> dict:
    """Multiloop balanced disk margins at the coil commands and at the measurements of the
    physical loop (``K_phys`` continuous, or discrete: the loop sampled with a zero-order
    hold), 0 when that loop is unstable.

    Parameters
    ----------
    dp : DesignPlant
        For the loop's stability (:meth:`~aris_ctrl.design.plant.DesignPlant.closed_loop`).
    G : control.StateSpace
        Commands (A) → measurements (ft/s², ft), continuous.
    K_phys : control.StateSpace
        Measurements → commands, physical units (``dp.to_physical``), continuous or sampled.
    freqs_hz : array_like
        Grid, Hz (refined near each minimum).

    Returns
    -------
    dict
        ``alpha_in``, ``alpha_in_hz``, ``alpha_out``, ``alpha_out_hz``, ``loop_stable``.
    """
    from .margins import disk_margin, loop_transfer, sampled_loop_plant

    sampled = K_phys.dt not in (0, None)
    ev = np.linalg.eigvals(dp.closed_loop(K_phys).A)
    if not (np.abs(ev).max() < 1 if sampled else ev.real.max() < 0):
        return {"alpha_in": 0.0, "alpha_out": 0.0, "loop_stable": False}
    Gl = sampled_loop_plant(G, float(K_phys.dt)) if sampled else G
    a_in = disk_margin(loop_transfer(Gl, K_phys, "input"), freqs_hz)
    a_out = disk_margin(loop_transfer(Gl, K_phys, "output"), freqs_hz)
    return {"alpha_in": a_in.alpha, "alpha_in_hz": a_in.frequency_hz,
            "alpha_out": a_out.alpha, "alpha_out_hz": a_out.frequency_hz, "loop_stable": True}


def smallest_order(dp, K: ct.StateSpace, *, weighting: str = "input", tolerance: float = 0.02,
                   orders=None, sample_time: float | None = None,
                   discretization: str = "tustin", margins: bool = True,
                   margin_points: int = 120, freqs_hz=None, progress=None) -> dict:
    """The smallest controller order that still meets the design's requirements.

    A reduced controller meets them when, on the full design plant, (1) the closed loop is
    stable, (2) its achieved H∞ norm is at most ``(1 + tolerance)`` times the full-order
    one, and (3) (``margins``) the physical loop's multiloop balanced disk margins at the
    coil commands and at the measurements (:func:`aris_ctrl.design.margins.disk_margin`,
    ``control.disk_margins``), on the loop sampled at ``sample_time`` with the design's
    ``discretization`` (continuous without ``sample_time``), are at least ``(1 − tolerance)``
    times the full-order ones.  The full-order controller's own figures are the reference:
    reduction is to lose nothing the design has, not to meet limits it does not meet.

    Orders are tried from the smallest up for (1)–(2) (cheap); the margins (3) are computed
    for the first order that passes them, and the next passing order is tried when they
    fail.

    Parameters
    ----------
    dp : DesignPlant
    K : control.StateSpace
        The full-order controller on ``dp``'s normalised signals (``SynthesisResult.controller``).
    weighting, tolerance : see above
    orders : iterable of int, optional
        Orders to consider (default 1 … n − 1).
    sample_time : float, optional
        s.
    discretization : str
        :func:`aris_ctrl.design.loop.discretize`'s method.
    margins : bool
    margin_points : int
        Log grid points from 1e-4 Hz to Nyquist (or 1 kHz), refined near the minimum.
    freqs_hz : array_like, optional
        Overrides the grid.
    progress : callable, optional
        ``progress(ReducedController)`` after each order.

    Returns
    -------
    dict
        ``order`` (the smallest passing one; the full order when none smaller passes),
        ``chosen`` (its :class:`ReducedController`), ``full`` (the full order's, margins
        included), ``rows`` (every order tried: :meth:`ReducedController.summary`),
        ``criteria``, ``time_s``.
    """
    from .loop import discretize
    from .margins import frequency_grid

    t0 = time.perf_counter()
    P, nmeas, ncon = dp.P, dp.nmeas, dp.ncon
    K = _plain(K)
    n = K.nstates
    f = np.asarray(freqs_hz, float) if freqs_hz is not None else \
        frequency_grid(sample_time, margin_points)
    G = dp.analysis_plant()
    G = G[list(dp.measurement_names), list(dp.command_names)]

    def add_margins(rc: ReducedController):
        Kp = dp.to_physical(rc.controller)
        if sample_time:
            Kp = discretize(Kp, sample_time, discretization)
        rc.margins = loop_disk_margins(dp, G, Kp, f)

    full = reduce_controller(P, K, nmeas, ncon, n, weighting)
    if not full.stable:
        raise SynthesisError("controller reduction: the full-order closed loop is unstable",
                             status="unstable", method="reduce")
    if margins:
        add_margins(full)
    weights = None if weighting == "none" else closed_loop_weights(P, K, nmeas, ncon,
                                                                   weighting)
    rows, chosen = [], None
    for r in sorted(set(int(o) for o in (orders if orders is not None else range(1, n)))):
        if r >= n:
            continue
        try:
            rc = reduce_controller(P, K, nmeas, ncon, r, weighting, weights=weights,
                                   full_hinf=full.hinf)
        except (SynthesisError, np.linalg.LinAlgError, ValueError) as exc:
            rows.append({"order": r, "error": str(exc)})
            continue
        ok = rc.stable and rc.hinf <= (1 + tolerance) * full.hinf
        if ok and margins:
            add_margins(rc)
            ok = (rc.margins["loop_stable"]
                  and rc.margins["alpha_in"] >= (1 - tolerance) * full.margins["alpha_in"]
                  and rc.margins["alpha_out"] >= (1 - tolerance) * full.margins["alpha_out"])
        rows.append({**rc.summary(), "meets": bool(ok)})
        if progress is not None:
            progress(rc)
        if ok:
            chosen = rc
            break
    if chosen is None:
        chosen = full
    return {"order": chosen.order, "chosen": chosen, "full": full, "rows": rows,
            "criteria": {"weighting": weighting, "tolerance": tolerance,
                         "sample_time": sample_time, "margins": margins,
                         "hinf_max": (1 + tolerance) * full.hinf,
                         "alpha_in_min": (1 - tolerance) * full.margins["alpha_in"]
                         if margins else None,
                         "alpha_out_min": (1 - tolerance) * full.margins["alpha_out"]
                         if margins else None},
            "time_s": time.perf_counter() - t0, "hsv_full": hankel_singular_values(K)}
