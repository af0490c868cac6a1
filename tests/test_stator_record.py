"""Measured station acceleration records (``--stator FILE``): the four units give the same
internal numbers, resampling to the loop's rate keeps what is below the loop's Nyquist
frequency and removes what is above (no aliasing), the ⅓-octave requirement check of a
known sine gives its closed-form band RMS, the shipped example is what it says, and every
fault is the toolbox's own error naming the file, the line and what was expected."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from aris_ctrl.conventions import MICRO_G
from aris_ctrl.design.requirements import check_requirement, iss_requirement
from aris_ctrl.design.stator_record import MIN_DURATION_S, StatorFileError, load_stator_record

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "designs" / "examples" / "stator_synthetic.csv"


def _write(tmp_path, header, t, cols, name="rec.csv", pre=()):
    lines = [*pre, header] + [", ".join(f"{v:.17g}" for v in (ti, *row))
                              for ti, row in zip(t, np.asarray(cols), strict=True)]
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


def _signal(rate=500.0, duration=12.0):
    t = np.arange(int(duration * rate) + 1) / rate
    a = np.stack([np.sin(2 * np.pi * 3 * t), 0.5 * np.cos(2 * np.pi * 7 * t),
                  0.2 + 0.1 * t], axis=1)  # in g
    return t, a


@pytest.mark.parametrize(("header", "scale", "pre"), [
    ("Time (s), X-Axis (g), Y-Axis (g), Z-Axis (g)", 1.0, ()),
    ("time_s,x_ug,y_ug,z_ug", 1e6, ()),
    ("t, x [µg], y [µg], z [µg]", 1e6, ()),
    ("t, ax, ay, az", 9.80665, ("# sensor 121f03 (synthetic test)", "# unit: m/s^2")),
    ("Time [sec], accel_x (ft/s²), accel_y (ft/s²), accel_z (ft/s²)", 32.174, ()),
])
def test_every_unit_gives_the_same_acceleration_in_ft_per_s2(tmp_path, header, scale, pre):
    t, a_g = _signal()
    rec = load_stator_record(_write(tmp_path, header, t, a_g * scale, pre=pre))
    # 1 g = 32.174 ft/s² (MICRO_G · 1e6) = 9.80665 m/s²; 1 ft = 0.3048 m exactly
    want = a_g * MICRO_G * 1e6
    np.testing.assert_allclose(rec.a, want, rtol=3e-5 if "m/s" in header + "".join(pre)
                               else 1e-12, atol=1e-12)
    assert rec.rate_hz == pytest.approx(500.0) and rec.duration_s == pytest.approx(12.0)


def test_resampling_keeps_the_band_below_nyquist_and_removes_what_is_above(tmp_path):
    rate = 2000.0  # a fast record (SAMS heads sample at up to 1 kHz and more)
    t = np.arange(int(12 * rate) + 1) / rate
    x = 1e-3 * np.sin(2 * np.pi * 3.0 * t) + 1e-3 * np.sin(2 * np.pi * 700.0 * t)
    rec = load_stator_record(_write(tmp_path, "t, x (g), y (g), z (g)", t,
                                    np.stack([x, 0 * x, 0 * x], axis=1)))
    loop = np.arange(int(10 * 1000) + 1) / 1000.0  # the 1-kHz loop, 10 s
    S = rec.on_grid(loop)
    assert S.shape == (len(loop), 6) and not S[:, 3:].any()
    inner = slice(1000, -1000)  # away from the ends' filter transients
    want = 1e-3 * MICRO_G * 1e6 * np.sin(2 * np.pi * 3.0 * loop)  # 700 Hz gone
    err = np.abs(S[inner, 0] - want[inner]).max() / np.abs(want).max()
    # a plain sample-and-pick would fold 700 Hz onto 300 Hz at full amplitude (err ≈ 1)
    assert err < 1e-3, err


def test_one_third_octave_check_of_a_sine_gives_amplitude_over_root_two(tmp_path):
    t = np.arange(int(30 * 250) + 1) / 250.0
    amp_ug = 400.0  # at 10 Hz, the band centre; the requirement there is 180 µg
    x = amp_ug * np.sin(2 * np.pi * 10.0 * t)
    rec = load_stator_record(_write(tmp_path, "t, x (ug), y (ug), z (ug)", t,
                                    np.stack([x, 0 * x, 0 * x], axis=1)))
    loop = np.arange(int(30 * 1000)) / 1000.0
    res = check_requirement(loop, rec.on_grid(loop))
    k = int(np.argmin(np.abs(res.bands[:, 0] - 10.0)))
    assert res.rms_ug[k, 0] == pytest.approx(amp_ug / math.sqrt(2), rel=0.01)
    assert res.limit_ug[k] == pytest.approx(iss_requirement(10.0))
    assert res.margin_db[k, 0] == pytest.approx(20 * math.log10(180 / (amp_ug / 2 ** 0.5)),
                                                abs=0.1)
    assert not res.passed


def test_shipped_example_is_labelled_synthetic_and_ten_times_the_requirement():
    rec = load_stator_record(EXAMPLE)
    assert any("SYNTHETIC" in c and "NOT A MEASUREMENT" in c for c in rec.comments)
    assert rec.duration_s >= MIN_DURATION_S and rec.unit == "µg"
    loop = np.arange(int(rec.duration_s * 1000)) / 1000.0
    res = check_requirement(loop, rec.on_grid(loop))
    sel = (res.bands[:, 0] >= 5) & (res.bands[:, 0] <= 80)  # many FFT lines per band
    ratio = res.rms_ug[sel] / res.limit_ug[sel, None]
    assert np.all((ratio > 10 / 1.5) & (ratio < 10 * 1.5)), ratio  # the generator's factor


GOOD = "Time (s), X-Axis (g), Y-Axis (g), Z-Axis (g)"


def _rows(n=2401, rate=200.0):
    return [f"{k / rate:.4f}, 1e-6, 2e-6, 3e-6" for k in range(n)]


FAULTS = [  # (file text or None for a missing file, words the message must contain)
    (None, "cannot read the file"),
    ("", "no header line"),
    ("# only comments\n# unit: g\n", "no header line"),
    ("\n".join(["Time (s), X-Axis (g), Y-Axis (g)", *_rows()]), "has no z column"),
    ("\n".join(["speed, x (g), y (g), z (g)", *_rows()]), "has no time column"),
    ("\n".join(["t (s), x (furlong/fortnight²), y (furlong/fortnight²), z "
                "(furlong/fortnight²)", *_rows()]), "expected g, µg"),
    ("\n".join(["t (ms), x (g), y (g), z (g)", *_rows()]), "expected seconds"),
    ("\n".join(["t, x (g), y (ug), z (g)", *_rows()]), "different units"),
    ("\n".join(["t, x (g), y, z", *_rows()]), "x column(s) only"),
    ("\n".join(["t, x, y, z", *_rows()]), "no unit for the accelerations"),
    ("# unit: g\n" + "\n".join(["t, x (ug), y (ug), z (ug)", *_rows()]), "disagrees"),
    ("\n".join([GOOD, *_rows()[:5], "0.0250, 1e-6, oops, 3e-6", *_rows()[6:]]),
     "line 7: '0.0250, 1e-6, oops, 3e-6': expected numbers"),
    ("\n".join([GOOD, *_rows()[:5], "0.0250, nan, 2e-6, 3e-6"]), "line 7"),
    ("\n".join([GOOD, *_rows()[:5], "0.0250, 1e-6"]), "2 fields: expected 4"),
    ("\n".join([GOOD, *_rows()[:5], "0.0100, 1e-6, 2e-6, 3e-6", *_rows()[6:]]),
     "strictly increasing"),
    ("\n".join([GOOD, *_rows()[:100], *_rows()[200:]]), "a gap of"),
    ("\n".join([GOOD, *_rows(n=400)]), "expected at least 10 s"),
    ("\n".join([GOOD, *_rows(n=2)]), "2 samples"),
]


@pytest.mark.parametrize(("text", "words"), FAULTS,
                         ids=[f"fault{i}" for i in range(len(FAULTS))])
def test_every_fault_is_a_stator_file_error_naming_the_file(tmp_path, text, words):
    path = tmp_path / "record.csv"
    if text is not None:
        path.write_text(text)
    with pytest.raises(StatorFileError) as info:
        load_stator_record(path)
    msg = str(info.value)
    print(f"{words!r:40} -> {msg}")
    assert msg.startswith(f"{path}: ") and words in msg, msg
    assert info.value.exit_code == 2  # bad input for the CLI (aris_ctrl.cli.main)


def test_a_binary_file_and_a_run_longer_than_the_record(tmp_path):
    path = tmp_path / "record.csv"
    path.write_bytes(b"\xff\xfe\x00\x01binary")
    with pytest.raises(StatorFileError, match="not a text file"):
        load_stator_record(path)
    rec = load_stator_record(EXAMPLE)
    with pytest.raises(StatorFileError, match=r"the record is 12 s long; the run needs 20 s"):
        rec.on_grid(np.arange(20001) / 1000.0)


def test_the_validation_reads_a_measured_record_where_it_reads_a_spectrum_file():
    """``validate --stator FILE`` sets the design's ``[validation] spectrum`` to the file:
    the broadband run's input reader must hand back the record, resampled."""
    from aris_ctrl.design.requirements import load_stator_series

    t = np.arange(12001) / 1000.0
    np.testing.assert_array_equal(load_stator_series(EXAMPLE, t),
                                  load_stator_record(EXAMPLE).on_grid(t))
