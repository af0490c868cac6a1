"""Well-scaled realisations of a generalized plant, and controllers mapped back.

The ARIS design plant mixes entries from 1e-4 to 7.5e6 (coil lags at 1.9e3 rad/s driven by
1.9e3-sized inputs, accelerometer rows of 1e4, rigid-body modes at 0.09 rad/s with damping
1e-4).  Riccati solvers (slycot ``sg02ad`` behind :func:`control.care`, ``sb10ad``, ``sb10hd``)
and interior-point LMI solvers see the realisation, not the transfer function: on such data
their accuracy tests depend on the machine's floating-point path (which BLAS kernel, which
order of summation), so a design can pass on one machine and fail on another of the same
kind.  Every synthesis therefore works on a scaled realisation with the *same* closed-loop
norms and maps its controller back:

* **control and measurement scalings** ``u = S_u u_s``, ``y_s = S_y y`` (diagonal): any
  invertible map of u or y is exact for LQR, LQG, H2 and H∞ — the set of closed loops
  ``w → z`` is the same, a controller ``K_s`` for the scaled plant is ``K = S_u K_s S_y`` for
  the original.  ``S_u`` normalises the columns of ``D12`` (the effort weight), ``S_y`` the
  rows of ``D21`` (the measurement noise);
* **a diagonal state similarity** ``x = T x_s`` that balances the system matrix
  ``[A B; C 0]`` (slycot ``tb01id``, LAPACK's ``gebal`` generalised to B and C; its
  factors, powers of ten, rounded to powers of two): it changes no transfer function;
* optionally a **frequency scaling** ``P_s(s) = P(ω₀ s)``: H∞ norms are invariant, H2 norms
  scale by ``1/√ω₀``, and ``K(s) = K_s(s/ω₀)``.  Used by the LMIs, not by the Riccati
  methods.

All scale factors are powers of two, so the scaled data are the original numbers with other
exponents: the scaling itself rounds nothing, and mapping the controller back is exact.

References
----------
.. [1] E. Anderson et al., *LAPACK Users' Guide*, 3rd ed., SIAM 1999, §4.8 (balancing,
   ``xGEBAL``).
.. [2] SLICOT ``TB01ID``: balancing a system matrix for a given triplet (A, B, C).
.. [3] K. Zhou, J. C. Doyle, K. Glover, *Robust and Optimal Control*, Prentice Hall 1996,
   §14.5 (scaling of ``D12`` and ``D21`` in the H∞ problem: loop-shifting and normalisation
   are exact).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

__all__ = ["ScaledPlant", "scale_plant", "pow2", "balanced"]


def pow2(x: np.ndarray) -> np.ndarray:
    """The power of two nearest to each positive ``x`` (elementwise; 1 where ``x`` is not
    positive and finite)."""
    x = np.asarray(x, dtype=float)
    out = np.ones_like(x)
    ok = np.isfinite(x) & (x > 0)
    out[ok] = np.exp2(np.round(np.log2(x[ok])))
    return out


@dataclass(frozen=True)
class ScaledPlant:
    """A generalized plant ``P_s`` equivalent to ``P`` and the maps between them.

    ``P_s`` has the same partition (``nmeas`` last outputs, ``ncon`` last inputs) and::

        x = √ω₀ · T x_s   (time τ = ω₀ t),   u = S_u u_s,   y_s = S_y y,
        A_s = T⁻¹ A T / ω₀,  B_s = T⁻¹ [B1  B2 S_u] / √ω₀,  C_s = [C1; S_y C2] T / √ω₀,
        D_s = [D11  D12 S_u; S_y D21  S_y D22 S_u].

    Attributes
    ----------
    P : control.StateSpace
        The scaled plant.
    nmeas, ncon : int
    t : ndarray, shape (n,)
        The diagonal of ``T``.
    su : ndarray, shape (ncon,)
        The diagonal of ``S_u``.
    sy : ndarray, shape (nmeas,)
        The diagonal of ``S_y``.
    omega0 : float
        The frequency scale ω₀ (rad/s; 1 when not frequency-scaled).
    modal : ndarray, shape (n, n), or None
        With ``modal=True``: the block-diagonalising similarity ``V`` applied before the
        balancing, so that ``x = √ω₀ · V T x_s``.
    """

    P: ct.StateSpace
    nmeas: int
    ncon: int
    t: np.ndarray
    su: np.ndarray
    sy: np.ndarray
    omega0: float = 1.0
    modal: np.ndarray | None = None

    def controller(self, Ks: ct.StateSpace) -> ct.StateSpace:
        """The controller for the original plant, ``K(s) = S_u K_s(s/ω₀) S_y``, its
        realisation balanced (:func:`balanced`)."""
        w0 = self.omega0
        Dk = self.su[:, None] * np.asarray(Ks.D) * self.sy[None, :]
        if Ks.nstates == 0:
            return ct.ss(np.zeros((0, 0)), np.zeros((0, len(self.sy))),
                         np.zeros((len(self.su), 0)), Dk)
        r = math.sqrt(w0)
        return balanced(ct.ss(np.asarray(Ks.A) * w0, np.asarray(Ks.B) * (r * self.sy[None, :]),
                              (r * self.su[:, None]) * np.asarray(Ks.C), Dk))

    def state_gain(self, Fs: np.ndarray) -> np.ndarray:
        """The state-feedback gain on the original states: ``u_s = F_s x_s`` is
        ``u = S_u F_s T⁻¹ x · √ω₀``."""
        F = (self.su[:, None] * np.asarray(Fs) / self.t[None, :]) * math.sqrt(self.omega0)
        return F if self.modal is None else np.linalg.solve(self.modal.T, F.T).T

    def blocks(self):
        """``A, B1, B2, C1, C2, D11, D12, D21, D22`` of the scaled plant."""
        P = self.P
        nw, nz = P.ninputs - self.ncon, P.noutputs - self.nmeas
        return (P.A, P.B[:, :nw], P.B[:, nw:], P.C[:nz], P.C[nz:], P.D[:nz, :nw],
                P.D[:nz, nw:], P.D[nz:, :nw], P.D[nz:, nw:])


def scale_plant(P: ct.StateSpace, nmeas: int, ncon: int, *, io: bool = True,
                balance: bool = True, frequency: bool = False,
                omega0: float | None = None, modal: bool = False,
                modal_condmax: float = 1e4) -> ScaledPlant:
    """A well-scaled realisation of the generalized plant ``P`` with the same norms.

    Parameters
    ----------
    P : control.StateSpace
        Inputs ``[w; u]`` (``ncon`` controls last), outputs ``[z; y]`` (``nmeas``
        measurements last).
    nmeas, ncon : int
    io : bool
        Normalise the columns of ``D12`` (``S_u``) and the rows of ``D21`` (``S_y``) to unit
        norm (columns/rows that are zero are scaled by the norm of their ``B2`` column /
        ``C2`` row instead).
    balance : bool
        Balance ``[A B; C 0]`` by a diagonal state similarity (slycot ``tb01id``, job
        ``'A'``), after the input/output scaling.
    frequency : bool
        Also scale the frequency, ``s → ω₀ s``.
    omega0 : float, optional
        ω₀ in rad/s; default the geometric mean of the nonzero pole magnitudes, rounded to a
        power of two.
    modal : bool
        First bring A to a block-diagonal real Schur form, eigenvalues sorted
        (:func:`control.bdschur`, slycot ``mb03rd``, blocks merged until the similarity's
        condition number is at most ``modal_condmax``).  This form depends on the plant, not
        on the realisation it was given in (up to rotations inside a block of repeated
        eigenvalues): the LMIs then see the same data whatever coordinates the plant came in.
        Not exact to rounding (the similarity is not a power of two).

    Returns
    -------
    ScaledPlant
    """
    A, B, C, D = (np.array(M, dtype=float) for M in (P.A, P.B, P.C, P.D))
    n = A.shape[0]
    nw, nz = B.shape[1] - ncon, C.shape[0] - nmeas
    su, sy = np.ones(ncon), np.ones(nmeas)
    if io:
        d12 = np.linalg.norm(D[:nz, nw:], axis=0)
        b2 = np.linalg.norm(B[:, nw:], axis=0)
        su = pow2(1.0 / np.where(d12 > 0, d12, b2))
        d21 = np.linalg.norm(D[nz:, :nw], axis=1)
        c2 = np.linalg.norm(C[nz:], axis=1)
        sy = pow2(1.0 / np.where(d21 > 0, d21, c2))
        B[:, nw:] *= su[None, :]
        D[:, nw:] *= su[None, :]
        C[nz:] *= sy[:, None]
        D[nz:] *= sy[:, None]
    V = None
    if modal and n:
        A, V, _blk = ct.bdschur(A, condmax=modal_condmax, sort="continuous")
        B = np.linalg.solve(V, B)
        C = C @ V
    t = np.ones(n)
    if balance and n:
        from slycot import tb01id

        # tb01id's factors are powers of ten: rounded to powers of two, then applied here
        t = pow2(tb01id(n, B.shape[1], C.shape[0], 0.0, A.copy(), B.copy(), C.copy(),
                        job="A")[4])
        A, B, C = A * (t[None, :] / t[:, None]), B / t[:, None], C * t[None, :]
    w0 = 1.0
    if frequency and n:
        if omega0 is None:
            ev = np.abs(np.linalg.eigvals(A))
            ev = ev[ev > 1e-12 * max(1.0, ev.max(initial=0.0))]
            gm = float(np.exp(np.mean(np.log(ev)))) if len(ev) else 1.0
            # an even power of two, so that √ω₀ is one too (nothing rounds)
            omega0 = float(np.exp2(2 * round(math.log2(gm) / 2)))
        w0 = float(omega0)
        r = math.sqrt(w0)
        A, B, C = A / w0, B / r, C / r
    Ps = ct.ss(A, B, C, D)
    return ScaledPlant(P=Ps, nmeas=nmeas, ncon=ncon, t=t, su=su, sy=sy, omega0=w0, modal=V)


def balanced(sys: ct.StateSpace) -> ct.StateSpace:
    """The realisation of ``sys`` balanced by a diagonal state similarity (slycot ``tb01id``
    on ``[A B; C 0]``, power-of-two factors): the same transfer function, for norm and
    Lyapunov computations that would otherwise lose digits on badly scaled data."""
    n = sys.nstates
    if n == 0 or sys.ninputs == 0 or sys.noutputs == 0:
        return sys
    from slycot import tb01id

    A, B, C = (np.array(M, dtype=float) for M in (sys.A, sys.B, sys.C))
    t = pow2(tb01id(n, B.shape[1], C.shape[0], 0.0, A.copy(), B.copy(), C.copy(), job="A")[4])
    return ct.ss(A * (t[None, :] / t[:, None]), B / t[:, None], C * t[None, :], sys.D, sys.dt)
