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


def test_highpass_key_is_checked(tmp_path):
    text = (designs_dir() / "hinf_default.toml").read_text()
    text = text.replace('model = "../models/', f'model = "{designs_dir().parent}/models/', 1)
    assert load_design(designs_dir() / "hinf_default.toml").disturbance.stator_highpass_hz == 0
    f = tmp_path / "d.toml"
    f.write_text(text.replace("direct_torque = 1e-3", "direct_torque = 1e-3\n"
                              "stator_highpass_hz = -1.0", 1))
    with pytest.raises(DesignFileError) as e:
        load_design(f)
    assert e.value.table == "disturbance" and e.value.key == "stator_highpass_hz"
