"""A classical isolation controller: acceleration feedback, blended velocity, relative position.

The structure of flight and ground-based isolation systems, written out instead of found by an
optimiser.  Per rigid-body axis ``i`` (translations x, y, z and rotations roll, pitch, yaw of
the flotor), on the fused measurements — the flotor's absolute acceleration ``a_i`` from the
accelerometer heads (least squares, ft/s² or rad/s²) and its pose relative to the stator
``p_i`` from the gap sensors (ft or rad) — the commanded flotor acceleration is::

    a_cmd,i = −( g_i · ω_a/(s + ω_a) · a_i  +  c_i · v̂_i  +  k_i · p_i )

    v̂_i = 1/(s + ω_b) · a_i  +  ω_b s/(s + ω_b) · p_i          (complementary filters)

* **acceleration feedback** ``g_i`` raises the rack's apparent mass from ``m`` to
  ``(1 + g_i) m`` below the roll-off ``ω_a``: the umbilicals' stiffness is left alone (the net
  stiffness stays that of the umbilicals plus ``k_i``, positive), so the passive modes move
  down by ``√(1 + g_i)`` and the transmissibility above them falls by ``1 + g_i`` — without
  the fragile cancellation of the stiffness (the pass-through trap of the design notes);
* **blended velocity** ``v̂``: the accelerometers' leaky integral above ``ω_b``, the gap
  sensors' relative velocity below (the two filters sum to one, so ``v̂`` is the absolute
  velocity wherever both sensors are right; below ``ω_b`` it is relative, which is what the
  accelerometers cannot see).  ``c_i`` damps the isolated modes ("skyhook" damping above
  ``ω_b``) without transmitting the stator's motion;
* **relative position** ``k_i`` (≥ 0) adds stiffness: it keeps the rack centred when the
  umbilicals are soft.

The six commanded accelerations go through the design plant's force allocation to the coils
(:attr:`aris_ctrl.design.plant.DesignPlant.allocation`), so the loop is the same on every
axis up to the allocation's exactness.

References
----------
.. [1] C. Collette, S. Janssens, K. Artoos, "Review of active vibration isolation strategies",
   Recent Patents on Mechanical Engineering 4 (2011) 212–219 (skyhook damping, acceleration
   feedback, sensor fusion).
.. [2] W. Hua, "Low frequency vibration isolation and alignment system for advanced LIGO",
   PhD thesis, Stanford University (2005), ch. 4 (complementary filters for sensor blending).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import scipy.linalg

from ..errors import ArisError
from .plant import DesignPlant

__all__ = ["acceleration_filter", "classical_axis_controller", "classical_controller"]


def _pair(translation: float, rotation: float) -> np.ndarray:
    return np.array([translation] * 3 + [rotation] * 3, float)


def _six(filters, what: str) -> list:
    """Six per-axis tuples of corner frequencies (Hz) from None (none on any axis) or six
    sequences, checked finite and > 0."""
    if filters is None:
        return [()] * 6
    out = [tuple(float(v) for v in np.atleast_1d(axis)) for axis in filters]
    if len(out) != 6:
        raise ArisError(f"classical controller: {what} must give six per-axis sequences of "
                        f"frequencies (x, y, z, roll, pitch, yaw), got {len(out)}")
    if any(not (v > 0 and math.isfinite(v)) for axis in out for v in axis):
        raise ArisError(f"classical controller: {what} must be finite and > 0 (Hz)")
    return out


def _pair_of_sequences(pair) -> list | None:
    """(translations, rotations) sequences → six per-axis ones (None stays None)."""
    return None if pair is None else [pair[0]] * 3 + [pair[1]] * 3


def acceleration_filter(gain: float, rolloff_hz: float, zeros_hz=(), poles_hz=()):
    """The acceleration feedback's filter of one axis, ``g Π(1 + s/z_j) / Π(1 + s/p_i)``.

    Parameters
    ----------
    gain : float
        g, its DC gain (dimensionless).
    rolloff_hz : float
        The first-order roll-off ``p₁`` (Hz) used when ``poles_hz`` is empty.
    zeros_hz, poles_hz : sequence of float
        Lead zeros ``z_j`` and roll-off poles ``p_i``, Hz (``len(zeros) ≤ len(poles)``:
        proper).  A second-order roll-off with two lead zeros above the crossover keeps
        more loop gain at 10 Hz for the same phase at crossover than a first-order one
        (``benchmarks/roll_10hz_bound.py``).

    Returns
    -------
    control.TransferFunction
        SISO, unity-gain corner factors (the DC gain is ``gain``).
    """
    poles = tuple(poles_hz) or (rolloff_hz,)
    if len(zeros_hz) > len(poles):
        raise ArisError(f"classical controller: the acceleration filter has more zeros "
                        f"({len(zeros_hz)}) than poles ({len(poles)}): not proper")
    s = ct.tf("s")
    F = ct.tf(gain, 1)
    for z in zeros_hz:
        F = F * (1 + s / (2 * math.pi * z))
    for p in poles:
        F = F / (1 + s / (2 * math.pi * p))
    return F


def classical_axis_controller(acceleration_gain, acceleration_rolloff_hz: float,
                              velocity_gain, position_gain, blend_hz: float,
                              acceleration_zeros_hz=None,
                              acceleration_poles_hz=None) -> ct.StateSpace:
    """The six-axis controller on fused signals: ``[a (6), p (6)] → a_cmd (6)``.

    Parameters
    ----------
    acceleration_gain : array_like (6,)
        g, commanded acceleration per measured acceleration (dimensionless), at DC.
    acceleration_rolloff_hz : float
        ω_a/2π, Hz, the first-order roll-off of the acceleration feedback (of the axes whose
        ``acceleration_poles_hz`` is empty).
    velocity_gain : array_like (6,)
        c, 1/s (commanded acceleration per blended velocity).
    position_gain : array_like (6,)
        k, 1/s² (commanded acceleration per relative displacement), ≥ 0.
    blend_hz : float
        ω_b/2π, Hz, the complementary filters' crossover.
    acceleration_zeros_hz, acceleration_poles_hz : optional
        The acceleration filter's lead zeros and roll-off poles, Hz
        (:func:`acceleration_filter`): six per-axis sequences (x, y, z, roll, pitch, yaw);
        None: the first-order roll-off on every axis.

    Returns
    -------
    control.StateSpace
        Per axis the acceleration filter's states (one for the first-order roll-off), then
        the six blends; inputs ``a_*``, ``p_*``, outputs ``acmd_*``.
    """
    g, c, k = (np.broadcast_to(np.asarray(v, float), (6,)) for v in
               (acceleration_gain, velocity_gain, position_gain))
    if np.any(g < 0) or np.any(c < 0) or np.any(k < 0):
        raise ArisError("classical controller: gains must be ≥ 0 (negative feedback)")
    if not (acceleration_rolloff_hz > 0 and blend_hz > 0):
        raise ArisError("classical controller: roll-off and blend frequencies must be > 0")
    zeros = _six(acceleration_zeros_hz, "acceleration_zeros_hz")
    poles = _six(acceleration_poles_hz, "acceleration_poles_hz")
    wb = 2 * math.pi * blend_hz
    axes = ("x", "y", "z", "roll", "pitch", "yaw")
    # the acceleration filters: a_i → g_i F_i(s) a_i, one block per axis (python-control's
    # realisation of each transfer function; one state per pole)
    filt = [ct.ss(acceleration_filter(g[i], acceleration_rolloff_hz, zeros[i], poles[i]))
            for i in range(6)]
    nf = [f.nstates for f in filt]
    Af = scipy.linalg.block_diag(*[f.A for f in filt])
    Bf = scipy.linalg.block_diag(*[f.B for f in filt])
    Cf = scipy.linalg.block_diag(*[f.C for f in filt])
    Df = np.diag([float(f.D[0, 0]) for f in filt])
    I = np.eye(6)
    Zf = np.zeros((sum(nf), 6))
    # blend states: x2 = (a − ω_b² p)/(s + ω_b)  (then v̂ = x2 + ω_b p)
    A = np.block([[Af, Zf], [Zf.T, -wb * I]])
    B = np.block([[Bf, Zf], [I, -wb ** 2 * I]])
    C = -np.hstack([Cf, np.diag(c)])
    D = -np.hstack([Df, np.diag(c * wb + k)])
    states = [f"acc_{a}_{j}" for a, n in zip(axes, nf, strict=True) for j in range(n)]
    return ct.ss(A, B, C, D, inputs=[f"a_{a}" for a in axes] + [f"p_{a}" for a in axes],
                 outputs=[f"acmd_{a}" for a in axes],
                 states=states + [f"blend_{a}" for a in axes], name="classical_axes")


def classical_controller(dp: DesignPlant, acceleration_gain=(2.0, 2.0),
                         acceleration_rolloff_hz: float = 10.0, velocity_gain=(0.3, 0.3),
                         position_gain=(0.0, 0.0), blend_hz: float = 0.005,
                         acceleration_zeros_hz=None, acceleration_poles_hz=None
                         ) -> ct.StateSpace:
    """The classical controller on the design plant's normalised signals ``y → u``.

    Parameters
    ----------
    dp : DesignPlant
        Its :attr:`~DesignPlant.fusion` and :attr:`~DesignPlant.allocation` map the physical
        sensors and coils to the six axes.
    acceleration_gain, velocity_gain, position_gain : (float, float)
        (translations, rotations); units as in :func:`classical_axis_controller`.
    acceleration_rolloff_hz, blend_hz : float
        Hz.
    acceleration_zeros_hz, acceleration_poles_hz : optional
        The acceleration filter's lead zeros and roll-off poles, Hz: a (translations,
        rotations) pair of sequences (:func:`classical_axis_controller`); None: none.

    Returns
    -------
    control.StateSpace
        ``K`` with ``dp.to_physical(K) = allocation/k_F · K_axes · fusion`` exactly.
    """
    if dp.fusion is None or dp.allocation is None:
        raise ArisError("classical controller: the design plant carries no fusion/allocation "
                        "maps (build it with aris_ctrl.design.plant.build_design_plant)")
    Ka = classical_axis_controller(_pair(*acceleration_gain), acceleration_rolloff_hz,
                                   _pair(*velocity_gain), _pair(*position_gain), blend_hz,
                                   _pair_of_sequences(acceleration_zeros_hz),
                                   _pair_of_sequences(acceleration_poles_hz))
    # physical K = S_u K_n S_y with S_u = alloc diag(a_u)/k_F, S_y = L⁻¹ fusion, so
    # K_n = pinv(S_u) (alloc/k_F) K_axes (fusion pinv(S_y)) — exact (ranges agree)
    left = np.linalg.pinv(dp.S_u) @ dp.allocation / dp.actuators.force_per_ampere
    right = dp.fusion @ np.linalg.pinv(dp.S_y)
    return ct.ss(Ka.A, Ka.B @ right, left @ Ka.C, left @ Ka.D @ right)
