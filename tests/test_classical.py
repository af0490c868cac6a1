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


def test_shaped_acceleration_filter_is_its_transfer_function():
    """Poles and lead zeros replace the first-order roll-off on the axes that name them:
    the acceleration entry is −(g Π(1 + s/z)/Π(1 + s/p) + c/(s + ω_b)) there, unchanged on
    the others; a filter with more zeros than poles is refused."""
    from aris_ctrl.design.classical import acceleration_filter

    zeros, poles = (0.1, 31.0, 150.0), (0.9, 3.6, 3.6)
    Ka = classical_axis_controller([6.0] * 3 + [9.0] * 3, 4.0, [0.8] * 3 + [1.2] * 3,
                                   [0.01] * 3 + [0.02] * 3, 0.008, [()] * 3 + [zeros] * 3,
                                   [()] * 3 + [poles] * 3)
    assert Ka.nstates == 3 * 1 + 3 * 3 + 6
    wb, wa = 2 * np.pi * 0.008, 2 * np.pi * 4.0
    for f in (0.05, 2.0, 10.0, 80.0):
        s = 2j * np.pi * f
        H = Ka.C @ np.linalg.solve(s * np.eye(Ka.nstates) - Ka.A, Ka.B) + Ka.D
        shaped = 9.0 * np.prod([1 + s / (2 * np.pi * z) for z in zeros]) / np.prod(
            [1 + s / (2 * np.pi * p) for p in poles])
        assert H[3, 3] == pytest.approx(-(shaped + 1.2 / (s + wb)), rel=1e-10)
        assert H[0, 0] == pytest.approx(-(6.0 * wa / (s + wa) + 0.8 / (s + wb)), rel=1e-10)
        F = acceleration_filter(9.0, 4.0, zeros, poles)
        assert complex(F(s)) == pytest.approx(shaped, rel=1e-12)
    # off-diagonal entries stay zero: the axes are decoupled in the six-axis law
    H = Ka.C @ np.linalg.solve(2j * np.pi * np.eye(Ka.nstates) - Ka.A, Ka.B) + Ka.D
    assert np.abs(H[:, :6] - np.diag(np.diag(H[:, :6]))).max() == 0.0
    with pytest.raises(ArisError, match="more zeros"):
        acceleration_filter(1.0, 4.0, (1.0, 2.0), (3.0,))
    with pytest.raises(ArisError, match="> 0"):
        classical_axis_controller(1.0, 4.0, 0.5, 0.0, 0.008, [(-3.0,)] * 6, [(1.0,)] * 6)


def test_robust_default_meets_10hz_roll_at_its_worst_corners(nominal_plant, low_model):
    """The shipped classical design at the uncertainty box's corners where 10 Hz in roll is
    hardest (stiff umbilicals, two extra samples of delay, and the light rack — mass and
    inertia 0.7 × — with the coils 10 % strong, the heavy one — 1.3 × — with them 10 % weak:
    the highest and the lowest loop gain; the sampled 1-kHz loop): the shaped acceleration
    filter reaches ≤ −60 dB with a multiloop input disk margin ≥ 0.3, where the first-order
    roll-off at the same DC gains — the file before the shaping — cannot (the premise,
    asserted too)."""
    from aris_ctrl.analysis.linearize import linearize
    from aris_ctrl.design import robustness as R
    from aris_ctrl.design.loop import discretize
    from aris_ctrl.design.methods import method_options
    from aris_ctrl.design.spec import design_plant, designs_dir, load_design
    from aris_ctrl.design.uncertainty import UncertaintySet, perturb

    spec = load_design(designs_dir() / "robust_default.toml")
    k = np.concatenate([lk.stiffness for lk in low_model.linkages])
    dp = design_plant(spec, linearize(nominal_plant, stiffness=k, dist_point=(0.0, 0.0, 0.0)),
                      low_model)
    shaped = method_options("classical", spec.synthesis)
    assert shaped["acceleration_poles_hz_rotation"]  # the shipped file is shaped
    first = {key: v for key, v in shaped.items() if not key.startswith(
        ("acceleration_zeros", "acceleration_poles"))}
    uset = UncertaintySet.from_spec(spec, low_model)
    h = spec.sample_time
    mf = np.logspace(-4, np.log10(0.5 / h * 0.999), 60)
    plants = {}
    for mass, coil in ((0.7, 1.1), (1.3, 0.9)):  # the highest and the lowest loop gain
        th = uset.nominal()
        for name, v in (("payload_mass", mass), ("payload_inertia", mass),
                        ("coil_force_constant", coil),
                        ("delay_samples", 2.0), ("umbilical_stiffness_power", 2.0),
                        ("umbilical_stiffness_data", 2.0), ("umbilical_stiffness_coolant", 2.0)):
            th[uset.index(name)] = v
        pp = perturb(spec, low_model, th, uset)
        Gc, Gd = R.member_loops(dp, pp, R.linearize_member(pp, plants), h)
        roll = {}
        for label, opts in (("shaped", shaped), ("first", first)):
            Kc = dp.to_physical(syn.classical(dp, **opts).controller)
            m = R.member_metrics(Gc, Gd, Kc, discretize(Kc, h, spec.discretization), dp,
                                 margin_freqs=mf, trans_freqs=[1e-3, 10.0])
            assert m["sampled"]["stable"], (mass, label)
            roll[label] = m["transmissibility_db"]["10"][3]
            if label == "shaped":
                assert max(m["transmissibility_db"]["10"]) <= -60.0, mass
                assert m["input_alpha"] >= 0.3, mass
        assert roll["first"] > -60.0 > roll["shaped"], (mass, roll)
