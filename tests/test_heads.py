"""The accelerometer heads measure inertial acceleration: the stator's rotation counts once."""

from __future__ import annotations

import numpy as np

from aris_ctrl.analysis.linearize import linearize
from aris_ctrl.design.plant import ACC_NAMES, build_design_plant


def test_fused_heads_give_the_flotors_absolute_angular_acceleration(nominal_plant,
                                                                    nominal_model):
    """Least-squares fusion of the heads' readings gives, for a stator angular acceleration,
    the flotor's absolute angular acceleration ẇ + α_S that the design plant computes from
    the state derivative alone (an independent path) — at 0.1 and 10 Hz, where the flotor
    barely follows the stator (−45 dB in roll) and a head that counted α_S × r twice would
    read the stator's own rotation (0 dB)."""
    G = linearize(nominal_plant, stiffness=0.001, dist_point=(0.0, 0.0, 0.0))
    dp = build_design_plant(G, nominal_model)
    L = dp.linear
    outs, ins = list(L.output_labels), list(L.input_labels)
    meas = [outs.index(m) for m in dp.measurement_names]
    acc = [outs.index(a) for a in ACC_NAMES[3:]]
    cols = [ins.index(s) for s in ("als_x", "als_y", "als_z")]
    for f in (0.1, 10.0):
        H = L.frequency_response([2 * np.pi * f]).frdata[:, :, 0]
        fused = (dp.fusion @ H[meas])[3:6][:, cols]
        np.testing.assert_allclose(fused, H[np.ix_(acc, cols)], rtol=0, atol=1e-9)
    assert np.abs(H[np.ix_(acc, cols)]).max() < 0.05  # isolated: far from the stator's 1
