"""Loop transfer recovery at the plant input (Doyle and Stein).

An LQR state feedback ``u = −K x`` has, broken at the controls, the loop
``L_LQR(s) = K (sI − A)⁻¹ B`` and with it Kalman's guarantee: ``(I + L)ᴴ R (I + L) ⪰ R``, so
with ``R = r I`` every singular value of the input sensitivity is ≤ 1 — gain margin
``[1/2, ∞)`` and phase margin ±60° in every channel at once, a balanced disk margin of at
least 2/3.  An LQG controller (the same gain on a Kalman filter) keeps none of that: its
loop at the input, ``L_LQG = K (sI − A + B K + L C)⁻¹ L · C (sI − A)⁻¹ B``, depends on the
filter.  Adding fictitious process noise ``q² B Bᵀ`` at the controls makes the filter trust
the measurements more along ``B``; as ``q → ∞``, ``L_LQG(jω) → L_LQR(jω)`` at every
frequency when the plant ``C (sI − A)⁻¹ B`` is square or tall, of full column rank and
minimum phase (Doyle and Stein 1979/1981; Maciejowski 1989 §5.4).  With right-half-plane
zeros (here: the Padé model of the loop's delay) the recovery is partial above the zeros'
frequency.

References
----------
.. [1] J. C. Doyle and G. Stein, "Robustness with observers", IEEE Trans. Automatic Control
   24 (1979) 607–611.
.. [2] J. C. Doyle and G. Stein, "Multivariable feedback design: concepts for a
   classical/modern synthesis", IEEE Trans. Automatic Control 26 (1981) 4–16.
.. [3] J. M. Maciejowski, *Multivariable Feedback Design*, Addison-Wesley 1989, §5.4.
"""

from __future__ import annotations

import control as ct
import numpy as np

from ..errors import ArisError

__all__ = ["recovery_noise", "observer_controller", "input_loops"]


def recovery_noise(B1: np.ndarray, B2: np.ndarray, q: float) -> np.ndarray:
    """The Kalman filter's noise input matrix with the recovery term.

    Parameters
    ----------
    B1 : ndarray (n, nw)
        The plant's own process-noise input (unit-intensity noise).
    B2 : ndarray (n, nu)
        The control input.
    q : float
        Recovery level, ≥ 0 (per unit control); 0 leaves ``B1`` alone.

    Returns
    -------
    ndarray (n, nw) or (n, nw + nu)
        ``B1`` or ``[B1, q B2]``: the filter's process-noise covariance is
        ``B1 B1ᵀ + q² B2 B2ᵀ`` for unit-intensity noise.
    """
    if not q >= 0:
        raise ArisError(f"loop transfer recovery: q must be ≥ 0, got {q!r}")
    if q == 0:
        return np.asarray(B1, float)
    return np.hstack([np.asarray(B1, float), q * np.asarray(B2, float)])


def observer_controller(A, B, C, K, L) -> ct.StateSpace:
    """The observer-based controller ``u = −K x̂``, ``x̂' = A x̂ + B u + L (y − C x̂)``, as a map
    ``y → u`` (positive feedback convention: the plant's input is this controller's output).

    Parameters
    ----------
    A, B, C : ndarray
        The plant (strictly proper), shapes (n, n), (n, nu), (ny, n).
    K : ndarray (nu, n)
        State-feedback gain.
    L : ndarray (n, ny)
        Observer gain.
    """
    A, B, C, K, L = (np.atleast_2d(np.asarray(v, float)) for v in (A, B, C, K, L))
    return ct.ss(A - B @ K - L @ C, L, -K, np.zeros((K.shape[0], C.shape[0])))


def input_loops(A, B, C, K, L, omega) -> tuple[np.ndarray, np.ndarray]:
    """The LQR loop and the observer-based loop, both broken at the plant input, on a grid.

    Parameters
    ----------
    A, B, C, K, L : ndarray
        As :func:`observer_controller`.
    omega : array_like (nf,)
        rad/s.

    Returns
    -------
    (L_sf, L_of) : ndarrays (nf, nu, nu)
        ``K (jωI − A)⁻¹ B`` and ``−K_obs(jω) C (jωI − A)⁻¹ B`` (``K_obs`` the controller of
        :func:`observer_controller`): the return ratios whose ``I + ·`` is the input
        return difference, negative-feedback convention.
    """
    A, B, C, K, L = (np.atleast_2d(np.asarray(v, float)) for v in (A, B, C, K, L))
    Kobs = observer_controller(A, B, C, K, L)
    n = A.shape[0]
    out_sf, out_of = [], []
    for w in np.atleast_1d(np.asarray(omega, float)):
        X = np.linalg.solve(1j * w * np.eye(n) - A, B)
        Kj = Kobs.C @ np.linalg.solve(1j * w * np.eye(n) - Kobs.A, Kobs.B) + Kobs.D
        out_sf.append(K @ X)
        out_of.append(-Kj @ (C @ X))
    return np.array(out_sf), np.array(out_of)
