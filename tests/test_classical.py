"""The classical isolation controller: its structure in physical units and its physics."""

from __future__ import annotations

import numpy as np
import pytest

from aris_ctrl.design import synthesis as syn
from aris_ctrl.design.classical import classical_axis_controller, classical_controller
from aris_ctrl.design.plant import build_design_plant
from aris_ctrl.errors import ArisError


@pytest.fixture(scope="module")
def low_plant(nominal_plant, nominal_model):
    from aris_ctrl.analysis.linearize import linearize

    G = linearize(nominal_plant, stiffness=0.001, dist_point=(0.0, 0.0, 0.0))
    return build_design_plant(G, nominal_model)


def test_physical_controller_is_allocation_axes_fusion(low_plant):
    """On the normalised signals the controller is exactly coils ← allocation ← six-axis law
    ← fusion ← sensors (the whitening and the command scaling cancel)."""
    opts = dict(acceleration_gain=(3.0, 5.0), acceleration_rolloff_hz=4.0,
                velocity_gain=(0.5, 0.7), position_gain=(0.01, 0.02), blend_hz=0.008)
    K = low_plant.to_physical(classical_controller(low_plant, **opts))
    Ka = classical_axis_controller([3.0] * 3 + [5.0] * 3, 4.0, [0.5] * 3 + [0.7] * 3,
                                   [0.01] * 3 + [0.02] * 3, 0.008)
    left = low_plant.allocation / low_plant.actuators.force_per_ampere
    for f in (1e-3, 0.1, 10.0):
        s = 2j * np.pi * f
        Hk = K.C @ np.linalg.solve(s * np.eye(K.nstates) - K.A, K.B) + K.D
        Ha = Ka.C @ np.linalg.solve(s * np.eye(12) - Ka.A, Ka.B) + Ka.D
        np.testing.assert_allclose(Hk, left @ Ha @ low_plant.fusion, rtol=1e-9,
                                   atol=1e-12 * np.abs(Hk).max())
    # the blend is complementary: v̂ = a/s for a pure absolute motion (a = s² x, p = 0) and
    # v̂ = s p for a pure relative one (a = 0 at the accelerometers' blindness, DC)
    f = 0.37
    s = 2j * np.pi * f
    Ha = Ka.C @ np.linalg.solve(s * np.eye(12) - Ka.A, Ka.B) + Ka.D
    wb, wa = 2 * np.pi * 0.008, 2 * np.pi * 4.0
    acc, pos = Ha[0, 0], Ha[0, 6]
    assert acc == pytest.approx(-(3.0 * wa / (s + wa) + 0.5 / (s + wb)), rel=1e-12)
    assert pos == pytest.approx(-(0.5 * wb * s / (s + wb) + 0.01), rel=1e-12)
    with pytest.raises(ArisError):
        classical_axis_controller(-1.0, 4.0, 0.5, 0.0, 0.008)


def test_acceleration_feedback_raises_the_apparent_mass(low_plant):
    """With acceleration feedback g alone (no damping, no stiffness, roll-off far above),
    the umbilicals' suspension modes drop by √(1 + g) — the stiffness is not touched — and
    the quasi-static pass-through stays 1 (net stiffness positive)."""
    g = 3.0
    res = syn.classical(low_plant, acceleration_gain=g, acceleration_gain_rotation=g,
                        acceleration_rolloff_hz=50.0, velocity_gain=0.0,
                        velocity_gain_rotation=0.0, blend_hz=1e-4)
    CL = low_plant.closed_loop(low_plant.to_physical(res.controller))
    lam = np.linalg.eigvals(CL.A)
    passive = np.linalg.eigvals(low_plant.linear.A)
    wp = np.sort(np.abs(passive[passive.imag > 1e-9]))
    wc = np.abs(lam[(lam.imag > 1e-9) & (np.abs(lam) < 2 * wp.max())])
    wc = np.sort(wc)[-len(wp):]
    np.testing.assert_allclose(wc, wp / np.sqrt(1 + g), rtol=0.02)
    T0 = low_plant.transmissibility(low_plant.to_physical(res.controller), [1e-5])[0]
    np.testing.assert_allclose(T0, 1.0, atol=1e-3)
