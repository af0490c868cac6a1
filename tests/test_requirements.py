"""The ISS requirement, one-third-octave band RMS, the synthetic ISS-like stator spectrum."""

from __future__ import annotations

import numpy as np
import pytest

from aris_ctrl.conventions import MICRO_G
from aris_ctrl.design.requirements import (
    band_rms,
    check_requirement,
    iss_like_stator_acceleration,
    iss_requirement,
    plot_requirement,
    third_octave_bands,
)


def test_requirement_curve():
    np.testing.assert_allclose(iss_requirement([0.01, 0.1, 1.0, 10.0, 100.0, 200.0]),
                               [1.8, 1.8, 18.0, 180.0, 1800.0, 1800.0])


def test_bands_are_third_octaves():
    b = third_octave_bands(0.01, 300.0)
    assert b[0, 0] == pytest.approx(0.01) and b[-1, 0] == pytest.approx(10 ** 2.4)
    np.testing.assert_allclose(b[1:, 0] / b[:-1, 0], 10 ** 0.1)
    np.testing.assert_allclose(b[:, 2] / b[:, 1], 10 ** 0.1)


def test_band_rms_of_a_sine():
    """A sine of amplitude A has RMS A/√2 in its band and (almost) nothing elsewhere."""
    fs, T = 200.0, 100.0
    t = np.arange(int(fs * T)) / fs
    a = 3.0 * np.sin(2 * np.pi * 1.0 * t)
    bands, rms = band_rms(t, a)
    k = int(np.argmin(np.abs(bands[:, 0] - 1.0)))
    assert rms[k, 0] == pytest.approx(3.0 / np.sqrt(2), rel=0.01)
    others = np.delete(rms[:, 0], [k - 1, k, k + 1])
    assert others.max() < 1e-3 * rms[k, 0]


def test_iss_like_spectrum_level_and_seed():
    fs, T = 200.0, 400.0
    t = np.arange(int(fs * T)) / fs
    S = iss_like_stator_acceleration(t, factor=10.0, seed=3)
    np.testing.assert_array_equal(S, iss_like_stator_acceleration(t, factor=10.0, seed=3))
    bands, rms = band_rms(t, S[:, :3])
    sel = (bands[:, 0] >= 0.2) & (bands[:, 0] <= 50)
    ratio = rms[sel] / MICRO_G / (10.0 * iss_requirement(bands[sel, 0]))[:, None]
    assert np.all(ratio > 10 ** (-3 / 20)) and np.all(ratio < 10 ** (3 / 20))  # within 3 dB


def test_check_requirement_margins(tmp_path):
    fs, T = 200.0, 200.0
    t = np.arange(int(fs * T)) / fs
    S = iss_like_stator_acceleration(t, factor=0.3, seed=1)
    res = check_requirement(t, S)
    # 0.3 × the requirement above 0.1 Hz: about +10.5 dB of margin there
    sel = res.bands[:, 0] >= 0.2
    assert np.all(np.abs(res.margin_db[sel] - 10.46) < 3.0)
    assert res.passed
    loud = check_requirement(t, 100 * S)
    assert not loud.passed and loud.worst_margin_db < -20
    plot_requirement(res, tmp_path / "req.png")
    assert (tmp_path / "req.png").stat().st_size > 1000
