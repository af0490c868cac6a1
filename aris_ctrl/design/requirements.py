"""The ISS vibratory requirement: ⅓-octave-band RMS of the flotor's acceleration.

Requirement (the ISS microgravity environment for isolated payloads, in µg RMS per
one-third-octave band): 1.8 µg up to 0.1 Hz, 18·f µg from 0.1 to 100 Hz, 1800 µg from 100 to
300 Hz (:func:`iss_requirement`).  Bands are the base-10 one-third octaves, centres
``10^(k/10)`` Hz, edges ``centre · 10^(±1/20)``.

A time series' band RMS comes from its one-sided periodogram (Hann window, power-corrected)
summed over each band; bands narrower than the record's resolution (centre below
``4 / duration``) or above the Nyquist frequency are left out.  The margin of a band is
``20 log10(limit / rms)`` dB (positive: met).

:func:`iss_like_stator_acceleration` makes a synthetic, seeded stator acceleration whose band
RMS is ``factor`` times the requirement from 0.1 Hz up (the ISS environment is roughly an
order of magnitude above what isolated payloads may see) and falls as f² below 0.1 Hz (the
quasi-steady regime, ~1 µg, is not vibration): random-phase sines on the FFT grid with the
target PSD, so every run with the same seed is the same.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..conventions import MICRO_G, STATOR_INPUT_NAMES
from ..errors import ArisError

__all__ = ["iss_requirement", "third_octave_bands", "band_rms", "check_requirement",
           "RequirementResult", "iss_like_stator_acceleration", "load_stator_series",
           "plot_requirement"]


def iss_requirement(f_hz) -> np.ndarray:
    """The requirement, µg RMS per ⅓-octave band, at band centre(s) ``f_hz`` (≤ 300 Hz)."""
    f = np.asarray(f_hz, float)
    return np.where(f <= 0.1, 1.8, np.where(f <= 100.0, 18.0 * f, 1800.0))


def third_octave_bands(f_min: float = 0.01, f_max: float = 300.0) -> np.ndarray:
    """(centre, lower edge, upper edge) rows of the base-10 ⅓-octave bands in a range."""
    k = np.arange(math.floor(10 * math.log10(f_min) - 1e-9),
                  math.ceil(10 * math.log10(f_max) + 1e-9) + 1)
    c = 10.0 ** (k / 10.0)
    c = c[(c >= f_min * 0.999) & (c <= f_max * 1.001)]
    return np.stack([c, c * 10 ** (-1 / 20), c * 10 ** (1 / 20)], axis=1)


def band_rms(t, a, bands=None) -> tuple[np.ndarray, np.ndarray]:
    """Band RMS of each column of ``a`` (N × m) sampled at uniform times ``t``.

    Returns the bands used (rows centre, low, high) and the RMS (bands × m), in the units of
    ``a``."""
    t = np.asarray(t, float)
    a = np.asarray(a, float)
    if a.ndim == 1:
        a = a[:, None]
    dt = float(np.mean(np.diff(t)))
    n = len(t)
    T = n * dt
    if bands is None:
        bands = third_octave_bands(max(0.01, 4.0 / T), min(300.0, 0.45 / dt))
    win = np.hanning(n)
    X = np.fft.rfft((a - a.mean(axis=0)) * win[:, None], axis=0)
    f = np.fft.rfftfreq(n, dt)
    psd = 2.0 * np.abs(X) ** 2 * dt / np.sum(win ** 2)  # one-sided, units²/Hz
    df = f[1] - f[0]
    out = np.zeros((len(bands), a.shape[1]))
    for i, (_, lo, hi) in enumerate(bands):
        sel = (f >= lo) & (f < hi)
        out[i] = np.sqrt(np.sum(psd[sel], axis=0) * df)
    return np.asarray(bands), out


@dataclass
class RequirementResult:
    """Band RMS of the flotor's linear acceleration (x, y, z; µg) against the requirement."""

    bands: np.ndarray
    rms_ug: np.ndarray  # (bands, 3)
    limit_ug: np.ndarray
    margin_db: np.ndarray  # (bands, 3)

    @property
    def passed(self) -> bool:
        return bool(np.all(self.margin_db >= 0))

    @property
    def worst_margin_db(self) -> float:
        return float(self.margin_db.min())

    def summary(self) -> dict:
        return {"band_centres_hz": self.bands[:, 0].tolist(), "limit_ug": self.limit_ug.tolist(),
                "rms_ug": self.rms_ug.tolist(), "margin_db": self.margin_db.tolist(),
                "worst_margin_db": self.worst_margin_db, "passed": self.passed}


def check_requirement(t, flotor_acc) -> RequirementResult:
    """⅓-octave-band RMS of the flotor's linear acceleration (columns 0–2 of ``flotor_acc``,
    ft/s²) against :func:`iss_requirement`."""
    bands, rms = band_rms(t, np.asarray(flotor_acc)[:, :3])
    rms_ug = rms / MICRO_G
    lim = iss_requirement(bands[:, 0])
    with np.errstate(divide="ignore"):
        margin = 20 * np.log10(lim[:, None] / np.maximum(rms_ug, 1e-300))
    return RequirementResult(bands=bands, rms_ug=rms_ug, limit_ug=lim, margin_db=margin)


def plot_requirement(res: RequirementResult, path=None, stator: RequirementResult | None = None):
    """Band RMS per axis against the requirement (log-log); saved to ``path`` if given."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    c = res.bands[:, 0]
    ax.loglog(c, res.limit_ug, "k-", lw=2, label="ISS requirement")
    for j, name in enumerate("xyz"):
        ax.loglog(c, res.rms_ug[:, j], "o-", ms=3, label=f"flotor {name}")
    if stator is not None:
        ax.loglog(stator.bands[:, 0], stator.rms_ug.max(axis=1), "--", color="0.5",
                  label="stator (largest axis)")
    ax.set_xlabel("one-third-octave band centre, Hz")
    ax.set_ylabel("band RMS acceleration, µg")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"worst margin {res.worst_margin_db:+.1f} dB")
    if path is not None:
        fig.savefig(path, dpi=120, bbox_inches="tight")
    return fig


def iss_like_stator_acceleration(t, factor: float = 10.0, seed: int = 1,
                                 rotation_length: float = 10.0) -> np.ndarray:
    """Synthetic stator acceleration (N × 6: ft/s² and rad/s²) on uniform times ``t``.

    Band RMS ``factor`` × the requirement from 0.1 Hz up, falling as f² below 0.1 Hz; the
    angular components have the same spectrum divided by ``rotation_length`` (ft; default
    10 ft, the scale of a station module — the module's bending, not a rigid spin, is what
    rotates a rack's stator).  Random phases (``seed``), one record per component."""
    t = np.asarray(t, float)
    n = len(t)
    dt = float(np.mean(np.diff(t)))
    f = np.fft.rfftfreq(n, dt)
    band = np.where(f > 0, iss_requirement(np.maximum(f, 1e-12)) * factor, 0.0)
    band = np.where(f < 0.1, band * (f / 0.1) ** 2, band) * MICRO_G  # ft/s² per band
    psd = band ** 2 / (0.2316 * np.maximum(f, 1e-12))  # band width ≈ 0.2316 f
    psd[0] = 0.0
    rng = np.random.default_rng(seed)
    df = 1.0 / (n * dt)
    out = np.zeros((n, 6))
    for j in range(6):
        ph = rng.uniform(0, 2 * np.pi, len(f))
        X = np.sqrt(psd * df / 2) * np.exp(1j * ph) * n
        out[:, j] = np.fft.irfft(X, n) * (1.0 if j < 3 else 1.0 / rotation_length)
    return out


def load_stator_series(path, t) -> np.ndarray:
    """A tabulated stator acceleration (CSV with header ``t, as_x … als_z`` — missing
    columns are zero — or NPZ with ``t`` and ``a`` (N × 6)), interpolated onto ``t``; or a
    measured station record with units (:mod:`aris_ctrl.design.stator_record`), resampled
    onto ``t``."""
    path = Path(path)
    names = STATOR_INPUT_NAMES
    if path.suffix == ".npz":
        with np.load(path) as d:
            tt, A = np.asarray(d["t"], float), np.asarray(d["a"], float)
    else:
        with path.open() as fh:
            rows = list(csv.reader(fh))
        head = [h.strip() for h in rows[0]] if rows else []
        if not set(head) & set(names):  # a measured record (SAMS/PIMS layout, with units)
            from .stator_record import load_stator_record

            return load_stator_record(path).on_grid(t)
        if "t" not in head:
            raise ArisError(f"{path}: a stator series needs a 't' column")
        data = np.array([[float(v) for v in r] for r in rows[1:] if r], float)
        tt = data[:, head.index("t")]
        A = np.zeros((len(tt), 6))
        for j, nme in enumerate(names):
            if nme in head:
                A[:, j] = data[:, head.index(nme)]
    return np.stack([np.interp(t, tt, A[:, j]) for j in range(6)], axis=1)
