"""The stator-disturbance high-pass of the design plant ([disturbance] stator_highpass_hz)."""

from __future__ import annotations

import numpy as np
import pytest

from aris_ctrl.design.plant import DisturbanceData, build_design_plant
from aris_ctrl.design.spec import designs_dir, load_design
from aris_ctrl.errors import DesignFileError


def test_highpass_rolls_the_stator_level_off_below_its_corner(nominal_plant, nominal_model):
    """w_as → z_acc with the high-pass is the flat plant's times s/(s + ω_h) (first order:
    −3 dB at the corner, −20 dB a decade below, 1 far above); 6 more states; direct loads
    untouched."""
    from aris_ctrl.analysis.linearize import linearize

    G = linearize(nominal_plant, stiffness=0.001, dist_point=(0.0, 0.0, 0.0))
    flat = build_design_plant(G, nominal_model)
    hp = build_design_plant(G, nominal_model, disturbance=DisturbanceData(stator_highpass_hz=0.005))
    assert hp.P.nstates == flat.P.nstates + 6
    wh = 2 * np.pi * 0.005
    for f in (0.0005, 0.005, 0.5):
        s = 2j * np.pi * f
        Hf = flat.P.frequency_response([2 * np.pi * f]).frdata[:, :, 0]
        Hh = hp.P.frequency_response([2 * np.pi * f]).frdata[:, :, 0]
        np.testing.assert_allclose(Hh[:6, :6], Hf[:6, :6] * s / (s + wh), rtol=1e-6,
                                   atol=1e-9 * np.abs(Hf[:6, :6]).max())
        np.testing.assert_allclose(Hh[:, 6:12], Hf[:, 6:12], rtol=1e-6,
                                   atol=1e-9 * np.abs(Hf[:, 6:12]).max())


def _disturbance_fault(tmp_path, lines: str, key: str) -> None:
    """hinf_default.toml with ``lines`` added to its [disturbance] is refused, naming
    ``[disturbance] key``."""
    text = (designs_dir() / "hinf_default.toml").read_text()
    text = text.replace('model = "../models/', f'model = "{designs_dir().parent}/models/', 1)
    f = tmp_path / "d.toml"
    f.write_text(text.replace("direct_torque = 1e-3", f"direct_torque = 1e-3\n{lines}", 1))
    with pytest.raises(DesignFileError) as e:
        load_design(f)
    assert e.value.table == "disturbance" and e.value.key == key


def test_highpass_key_is_checked(tmp_path):
    assert load_design(designs_dir() / "hinf_default.toml").disturbance.stator_highpass_hz == 0
    _disturbance_fault(tmp_path, "stator_highpass_hz = -1.0", "stator_highpass_hz")


def test_highpass_floor_is_the_level_at_dc_and_the_estimators_leak(nominal_plant,
                                                                   nominal_model):
    """With ``stator_highpass_floor`` r the stator's level is the flat one times
    (s + r ω_h)/(s + ω_h): r at DC, −3 dB… at the corner, 1 far above.  In an LQG design the
    Kalman filter rebuilds the stator's velocity by integrating the measured stator
    acceleration with a leak: on lqr_default's data (its stator level is ~100× its
    accelerometers' noise) the controller's six slowest poles are at −r ω_h, and the pure
    high-pass, r = 0, leaves them at ≈ 0 (a closed-loop pole the requirements reject)."""
    from aris_ctrl.analysis.linearize import linearize
    from aris_ctrl.design import synthesis as syn

    G = linearize(nominal_plant, stiffness=0.001, dist_point=(0.0, 0.0, 0.0))
    flat = build_design_plant(G, nominal_model)
    f_h, r = 0.05, 0.1
    wh = 2 * np.pi * f_h
    floor = build_design_plant(G, nominal_model, disturbance=DisturbanceData(
        stator_highpass_hz=f_h, stator_highpass_floor=r))
    for f in (1e-5, 0.05, 50.0):
        s = 2j * np.pi * f
        Hf = flat.P.frequency_response([2 * np.pi * f]).frdata[:, :, 0]
        Hr = floor.P.frequency_response([2 * np.pi * f]).frdata[:, :, 0]
        np.testing.assert_allclose(Hr[:6, :6], Hf[:6, :6] * (s + r * wh) / (s + wh),
                                   rtol=1e-6, atol=1e-9 * np.abs(Hf[:6, :6]).max())
    # on lqr_default's own design data (its noises, weights, the low joint stiffness)
    import dataclasses

    from aris_ctrl.design.spec import design_model, design_plant
    from aris_ctrl.mechanics.plant_cache import load_or_build

    spec = load_design(designs_dir() / "lqr_default.toml")
    model = design_model(spec)
    G_low = linearize(load_or_build(model),
                      stiffness=np.concatenate([lk.stiffness for lk in model.linkages]),
                      damping=np.concatenate([lk.damping for lk in model.linkages]),
                      dist_point=(0.0, 0.0, 0.0))

    def slowest(fh, rr):  # the LQG controller's seven slowest poles, |λ| (1/s)
        d = dataclasses.replace(spec.disturbance, stator_highpass_hz=fh,
                                stator_highpass_floor=rr)
        dp = design_plant(dataclasses.replace(spec, disturbance=d), G_low, model)
        ev = np.linalg.eigvals(syn.lqg(dp, ltr_q=spec.synthesis["ltr_q"]).controller.A)
        return np.sort(np.abs(ev))[:7]
    for fh, rr in ((0.01, 0.5), (0.05, 0.1)):  # the shipped corner and floor, and another
        w = 2 * np.pi * fh
        lam = slowest(fh, rr)
        np.testing.assert_allclose(lam[:6], rr * w, rtol=0.03)  # one leak per stator axis
        assert lam[6] > 1.5 * rr * w
        assert slowest(fh, 0.0)[:6].max() < 0.02 * w  # the pure high-pass: ≈ 0


def test_highpass_floor_key_is_checked(tmp_path):
    _disturbance_fault(tmp_path, "stator_highpass_hz = 0.05\nstator_highpass_floor = 1.0",
                       "stator_highpass_floor")
