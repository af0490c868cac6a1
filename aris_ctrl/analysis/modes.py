"""Modal analysis of a linear (pose-coordinate) model, and matching modes by shape.

:func:`modal_analysis` turns the eigenvalues and eigenvectors of A (from
:func:`aris_ctrl.analysis.linearize.linearize`) into :class:`Mode` records — frequency,
damping ratio, the flotor-pose part of the shape; :func:`pair_modes` matches the modes of
two models by the modal assurance criterion (:func:`mac`).

References
----------
R. J. Allemang, "The modal assurance criterion — twenty years of use and abuse", *Sound
and Vibration* 37(8), 2003.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from ..conventions import STATE_NAMES

__all__ = ["Mode", "modal_analysis", "mac", "pair_modes"]


@dataclass(frozen=True)
class Mode:
    """A vibration mode of a linear model (a complex pair of A's eigenvalues).

    Attributes
    ----------
    frequency_hz : float
        Natural frequency |λ| / 2π.
    damping_ratio : float
        −Re λ / |λ|.
    shape : ndarray (6,)
        The flotor pose part of the eigenvector (``x, y, z`` ft, ``roll, pitch, yaw``
        rad), turned real and scaled so that its largest component is +1.
    eigenvalue : complex
        λ, with Im λ ≥ 0.
    """

    frequency_hz: float
    damping_ratio: float
    shape: np.ndarray
    eigenvalue: complex

    @property
    def dominant(self) -> str:
        """Name of the pose component with the largest share of the shape."""
        return STATE_NAMES[int(np.argmax(np.abs(self.shape)))]


def modal_analysis(sys: ct.StateSpace) -> list[Mode]:
    """The modes of a pose-coordinate model, lowest frequency first.

    Each complex-conjugate pair of eigenvalues of A gives one mode; a real eigenvalue (an
    overdamped or a rigid-body mode) gives one too, with ``frequency_hz`` = |λ| / 2π.
    """
    labels = list(sys.state_labels)
    if labels != list(STATE_NAMES):
        raise ValueError("modal_analysis needs the pose-coordinate states "
                         f"{STATE_NAMES}, got {labels}")
    lam, V = np.linalg.eig(np.asarray(sys.A, float))
    modes = []
    scale = max(1.0, float(np.abs(lam).max()))
    for k in np.argsort(np.abs(lam), kind="stable"):
        if lam[k].imag < -1e-12 * scale:
            continue  # the conjugate of a mode already counted
        v = V[0:6, k]
        j = int(np.argmax(np.abs(v)))
        shape = (v * np.exp(-1j * np.angle(v[j]))).real
        shape = shape / shape[j]
        mag = abs(lam[k])
        modes.append(Mode(frequency_hz=mag / (2 * np.pi),
                          damping_ratio=float(-lam[k].real / mag) if mag else 0.0,
                          shape=shape, eigenvalue=complex(lam[k].real, abs(lam[k].imag))))
    return modes


def mac(a, b) -> float:
    """Modal assurance criterion |aᵀb|² / (|a|² |b|²) of two real mode shapes (1: same)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.dot(a, b) ** 2 / (np.dot(a, a) * np.dot(b, b)))


def pair_modes(first: list[Mode], second: list[Mode]) -> list[tuple[Mode, Mode, float]]:
    """Match each mode of ``first`` with the ``second`` mode of most similar shape (largest
    MAC, each used once; the assignment maximizes the total MAC).  Returns
    ``(mode, partner, MAC)`` in the order of ``first``."""
    from scipy.optimize import linear_sum_assignment

    M = np.array([[mac(a.shape, b.shape) for b in second] for a in first])
    rows, cols = linear_sum_assignment(-M)
    partner = dict(zip(rows, cols, strict=True))
    return [(a, second[partner[i]], float(M[i, partner[i]])) for i, a in enumerate(first)
            if i in partner]
