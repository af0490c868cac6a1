"""Modes at home: the linear model's modes are free vibrations of the nonlinear model, and
``aris-design modes`` prints them, full and reduced mass side by side."""

from __future__ import annotations

import numpy as np
import pytest

from aris_ctrl.analysis import linearize as L
from aris_ctrl.analysis.modes import mac as modes_mac
from aris_ctrl.analysis.modes import modal_analysis, pair_modes
from aris_ctrl.analysis.simulate import simulate
from aris_ctrl.cli import main


@pytest.fixture(scope="module")
def modes(nominal_plant):
    return modal_analysis(L.linearize(nominal_plant))


def test_six_flotor_modes_lightly_damped(modes):
    assert len(modes) == 6
    f = np.array([m.frequency_hz for m in modes])
    assert np.all(np.diff(f) > 0) and f[0] > 0.05 and f[-1] < 2.0
    # the only damping is the umbilicals' 0.01 lbf·s/ft against a 38.7-slug rack
    assert all(0 < m.damping_ratio < 1e-2 for m in modes)
    for m in modes:
        assert np.max(np.abs(m.shape)) == pytest.approx(1.0) and m.shape[
            np.argmax(np.abs(m.shape))] == pytest.approx(1.0)


@pytest.mark.parametrize("k", [0, 5])
def test_a_mode_shape_released_at_rest_swings_at_its_frequency(nominal_plant, modes, k):
    """The nonlinear model started at ε·shape (at rest) moves as ε·shape·cos(2πft)."""
    m = modes[k]
    eps = 1e-4
    x0 = np.r_[eps * m.shape, np.zeros(6)]
    period = 1 / m.frequency_hz
    t = np.linspace(0, period, 101)
    res = simulate(nominal_plant, t, x0=x0)
    expected = np.outer(np.exp(-m.damping_ratio * 2 * np.pi * m.frequency_hz * t)
                        * np.cos(2 * np.pi * m.frequency_hz * t), eps * m.shape)
    err = np.abs(res.x[:, 0:6] - expected).max()
    assert err < 5e-3 * eps, f"mode {k + 1}: |x − ε·shape·cos| = {err / eps:.2e} ε"
    # half a period later the pose is the mirror image
    np.testing.assert_allclose(res.x[50, 0:6], -eps * m.shape, atol=5e-3 * eps)


def test_modal_assurance_pairs_modes_by_shape(modes):
    swapped = modes[::-1]
    pairs = pair_modes(modes, swapped)
    assert all(p[1] is m for p, m in zip(pairs, modes, strict=True))
    assert all(p[2] == pytest.approx(1) for p in pairs)
    assert modes_mac(modes[0].shape, modes[1].shape) < 0.9


def test_cli_prints_full_and_reduced_mass_side_by_side(capsys, nominal_model):
    assert main(["modes", "--reduced-mass"]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines()
            if line.split() and line.split()[0].isdigit()]
    assert len(rows) == 6, out
    f_full = np.array([float(r[1]) for r in rows])
    f_red = np.array([float(r[2]) for r in rows])
    df = np.array([float(r[3]) for r in rows])
    mac = np.array([float(r[4]) for r in rows])
    np.testing.assert_allclose(100 * (f_red / f_full - 1), df, atol=2e-3)
    ratio = nominal_model.linkage_mass() / nominal_model.total_mass()
    # less mass, same springs: every frequency rises, by less than half the mass fraction
    assert np.all(df > 0) and np.all(df < 100 * ratio / 2)
    assert np.all(mac > 0.99)  # the arm and pushrod masses barely change the shapes
    assert "(reduced):" in out and "shape (full)" in out and "Hz" in out
