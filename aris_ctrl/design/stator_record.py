"""Measured station acceleration records (``--stator FILE``): read, convert, resample.

A record is a text table in the layout SAMS / PIMS exports of ISS accelerometer data use:
optional comment lines first (``#`` or ``%``: sensor, location, sample rate, …), one header
line naming the columns, then one row per sample::

    # SYNTHETIC example, not a measurement (see designs/examples/make_stator_synthetic.py)
    # unit: ug
    Time (s), X-Axis (ug), Y-Axis (ug), Z-Axis (ug)
    0.000, 12.3, -4.1, 7.7
    0.005, 11.8, -3.9, 7.1

* **Columns.** A time column (``t``, ``time``, ``Time (s)``, ``time_s``, …; seconds) and
  the x, y and z accelerations of the station structure (``x``, ``X-Axis``, ``ax``,
  ``accel_x``, …), in the station's axes, which the toolbox takes as the stator frame S.
  Other columns are ignored.  Separators: commas, tabs, semicolons or white space.
* **Unit.** ``g``, ``µg`` (also ``ug``, ``micro-g``), ``m/s²`` (also ``m/s^2``, ``m/s2``) or
  ``ft/s²`` (``ft/s^2``, ``ft/s2``), given in the acceleration columns' headers (``X-Axis
  (g)``, ``x [ug]``, ``x_m/s^2``) or by a comment line ``unit: …``; one unit for the three
  axes.  1 g = 9.80665 m/s² = 32.174 ft/s² (the requirement's µg, :data:`MICRO_G`).
* **Samples.** Finite numbers; time strictly increasing; at least :data:`MIN_DURATION_S`
  seconds (the ⅓-octave check needs a few periods of its lowest band: bands start at
  4 / duration); no gap longer than :data:`MAX_GAP_SAMPLES` sample intervals.  Slightly
  irregular sampling (jitter) is first interpolated onto the record's median interval.

:meth:`StatorRecord.on_grid` resamples it to the loop's rate (polyphase FIR: an anti-alias
low-pass when the record is faster than the loop, band-limited interpolation when slower;
:func:`scipy.signal.resample_poly`) and returns the simulator's six stator inputs (ft/s²
and, zero, rad/s²).  Every fault raises :class:`StatorFileError` naming the file, the line
and what was expected.

References
----------
.. [1] NASA Glenn Research Center, PIMS, "ISS Microgravity Environment" data products
   (SAMS/MAMS acceleration records: time and X, Y, Z acceleration columns, in g).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from ..conventions import MICRO_G
from ..errors import ArisError

__all__ = ["StatorFileError", "StatorRecord", "load_stator_record", "with_stator_record",
           "UNITS", "MIN_DURATION_S", "MAX_GAP_SAMPLES"]

#: The shortest record accepted, s.
MIN_DURATION_S = 10.0
#: The longest gap between two samples, in median sample intervals.
MAX_GAP_SAMPLES = 5.0

_G_FT = MICRO_G * 1e6  # ft/s² per g, as the requirement's µg
#: Accepted units → ft/s² per unit.
UNITS = {"g": _G_FT, "µg": MICRO_G, "m/s²": 1.0 / 0.3048, "ft/s²": 1.0}
_UNIT_ALIASES = {
    "g": "g", "g0": "g",
    "µg": "µg", "μg": "µg", "ug": "µg", "micro-g": "µg", "microg": "µg", "micro g": "µg",
    "m/s²": "m/s²", "m/s^2": "m/s²", "m/s2": "m/s²", "m s-2": "m/s²", "m/sec^2": "m/s²",
    "ft/s²": "ft/s²", "ft/s^2": "ft/s²", "ft/s2": "ft/s²", "ft s-2": "ft/s²",
    "ft/sec^2": "ft/s²",
}
_TIME_UNITS = {"s", "sec", "secs", "second", "seconds"}
_EXPECTED_UNITS = "g, µg (ug), m/s² (m/s^2) or ft/s² (ft/s^2)"


class StatorFileError(ArisError, ValueError):
    """A station acceleration record is unreadable or malformed (bad input: exit code 2)."""

    exit_code = 2


@dataclass
class StatorRecord:
    """A station acceleration record in the toolbox's units.

    Attributes
    ----------
    path : Path
    t : ndarray (N,)
        Sample times, s, from 0, uniform (jitter removed).
    a : ndarray (N, 3)
        Stator acceleration along S_1, S_2, S_3, ft/s².
    unit : str
        The file's unit (a key of :data:`UNITS`).
    comments : list of str
        The file's comment lines (without ``#``/``%``).
    """

    path: Path
    t: np.ndarray
    a: np.ndarray
    unit: str
    comments: list = field(default_factory=list)

    @property
    def rate_hz(self) -> float:
        """The record's sample rate, Hz."""
        return 1.0 / float(self.t[1] - self.t[0])

    @property
    def duration_s(self) -> float:
        """Its length, s."""
        return float(self.t[-1] - self.t[0])

    def resampled(self, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
        """``(t, a)`` at ``rate_hz`` (Hz) over the record's duration: polyphase resampling
        (:func:`scipy.signal.resample_poly`, Kaiser-window FIR, which low-passes at the
        lower of the two Nyquist frequencies), then linear interpolation onto the exact
        grid ``k / rate_hz`` (the polyphase ratio is a fraction with a denominator ≤ 1000)."""
        from scipy.signal import resample_poly

        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise StatorFileError(f"{self.path}: resampling rate {rate_hz!r}: expected a "
                                  "finite rate > 0 Hz")
        ratio = Fraction(rate_hz / self.rate_hz).limit_denominator(1000)
        if ratio == 1:
            tr, ar = self.t, self.a
        else:
            ar = resample_poly(self.a, ratio.numerator, ratio.denominator, axis=0,
                               padtype="line")
            tr = np.arange(len(ar)) / (self.rate_hz * float(ratio))
        t = np.arange(int(math.floor(self.duration_s * rate_hz + 1e-9)) + 1) / rate_hz
        t = t[t <= tr[-1] + 1e-12]
        return t, np.stack([np.interp(t, tr, ar[:, j]) for j in range(3)], axis=1)

    def on_grid(self, t) -> np.ndarray:
        """The simulator's stator input on the loop's uniform sample times ``t`` (from 0):
        (N, 6) = linear acceleration (ft/s², S axes) and angular acceleration (rad/s²,
        zero: a linear accelerometer record has none).

        Raises
        ------
        StatorFileError
            When ``t`` runs past the record's end.
        """
        t = np.asarray(t, float)
        h = float(t[1] - t[0]) if len(t) > 1 else 1.0 / self.rate_hz
        if t[-1] > self.duration_s + 0.5 * h:
            raise StatorFileError(
                f"{self.path}: the record is {self.duration_s:.6g} s long; the run needs "
                f"{t[-1]:.6g} s (a longer record, or a shorter run)")
        tr, ar = self.resampled(1.0 / h)
        out = np.zeros((len(t), 6))
        for j in range(3):
            out[:, j] = np.interp(t, tr, ar[:, j])
        return out


# --------------------------------------------------------------------------- parsing
def _split_unit(name: str) -> tuple[str, str | None]:
    """``'X-Axis (g)'`` → ``('x-axis', 'g')``; ``'x_ug'`` → ``('x', 'ug')``."""
    text = name.strip()
    m = re.match(r"^(.*?)[\s_]*[\(\[]\s*([^\)\]]*?)\s*[\)\]]\s*$", text)
    if m:
        return m.group(1).strip().lower(), m.group(2).strip()
    low = text.lower()
    for alias in sorted(_UNIT_ALIASES, key=len, reverse=True) + sorted(_TIME_UNITS):
        for sep in ("_", " "):
            if low.endswith(sep + alias.lower()) and len(low) > len(alias) + 1:
                return low[: -len(alias) - 1].strip(), text[-len(alias):]
    return low, None


def _role(base: str) -> str | None:
    b = re.sub(r"[^a-z]", "", base)
    if b in ("t", "time", "times", "timesec", "elapsedtime", "seconds", "sec"):
        return "t"
    for word in ("acceleration", "accel", "acc", "axis"):
        b = b.replace(word, "")
    if len(b) == 2 and b[0] == "a":
        b = b[1]
    return b if b in ("x", "y", "z") else None


def _unit_name(raw: str) -> str | None:
    s = raw.strip()
    for cand in (s, s.lower(), s.replace(" ", ""), s.lower().replace(" ", "")):
        if cand in _UNIT_ALIASES:
            return _UNIT_ALIASES[cand]
    return None


def _split(line: str) -> list[str]:
    for sep in (",", "\t", ";"):
        if sep in line:
            return [f.strip() for f in line.split(sep)]
    return line.split()


def load_stator_record(path, *, min_duration_s: float = MIN_DURATION_S) -> StatorRecord:
    """Read a station acceleration record (see the module docstring for the format).

    Parameters
    ----------
    path : path-like
        The CSV file.
    min_duration_s : float
        The shortest record accepted, s.

    Returns
    -------
    StatorRecord

    Raises
    ------
    StatorFileError
        Naming the file (and line) and what was expected.
    """
    path = Path(path)

    def fail(where: str, expected: str):
        raise StatorFileError(f"{path}: {where + ': ' if where else ''}{expected}")

    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except UnicodeDecodeError:
        fail("", "not a text file (expected a CSV station acceleration record)")
    except OSError as exc:
        fail("", f"cannot read the file ({exc.strerror or exc})")
    comments, unit_line, header_no = [], None, None
    for no, line in enumerate(lines, 1):
        s = line.strip()
        if not s:
            continue
        if s[0] in "#%":
            text = s.lstrip("#%").strip()
            comments.append(text)
            m = re.match(r"^units?\s*[:=]\s*(.+?)\s*$", text, re.IGNORECASE)
            if m:
                unit_line = (no, m.group(1))
            continue
        header_no = no
        break
    if header_no is None:
        fail("", "no header line (expected a line naming the time and x, y, z columns, "
             "e.g. 'Time (s), X-Axis (g), Y-Axis (g), Z-Axis (g)')")
    header = _split(lines[header_no - 1])
    cols, units = {}, {}
    for j, name in enumerate(header):
        base, unit = _split_unit(name)
        role = _role(base)
        if role and role not in cols:
            cols[role] = j
            if unit is not None:
                units[role] = unit
    missing = [r for r in ("t", "x", "y", "z") if r not in cols]
    if missing:
        names = {"t": "time", "x": "x", "y": "y", "z": "z"}
        fail(f"line {header_no}", f"header {lines[header_no - 1].strip()!r} has no "
             f"{', '.join(names[r] for r in missing)} column (expected columns for time and "
             "x, y, z acceleration, e.g. 'Time (s), X-Axis (g), Y-Axis (g), Z-Axis (g)')")
    if "t" in units and units["t"].strip().lower() not in _TIME_UNITS:
        fail(f"line {header_no}", f"time column unit {units['t']!r}: expected seconds (s)")
    axis_units = {units[r] for r in "xyz" if r in units}
    named = {u: _unit_name(u) for u in axis_units}
    bad = [u for u, n in named.items() if n is None]
    if bad:
        fail(f"line {header_no}", f"unit {bad[0]!r}: expected {_EXPECTED_UNITS}")
    if len(set(named.values())) > 1:
        fail(f"line {header_no}", f"the x, y, z columns have different units "
             f"({', '.join(sorted(axis_units))}): expected one unit for the three axes")
    if 0 < len(axis := [r for r in "xyz" if r in units]) < 3:
        fail(f"line {header_no}", f"a unit on the {', '.join(axis)} column(s) only: expected "
             "it on all three, or one comment line '# unit: …'")
    unit = next(iter(named.values()), None)
    if unit_line is not None:
        from_line = _unit_name(unit_line[1])
        if from_line is None:
            fail(f"line {unit_line[0]}", f"unit {unit_line[1]!r}: expected {_EXPECTED_UNITS}")
        if unit is not None and unit != from_line:
            fail(f"line {unit_line[0]}", f"unit {unit_line[1]!r} disagrees with the header's "
                 f"{unit!r}: expected one unit")
        unit = from_line
    if unit is None:
        fail(f"line {header_no}", f"no unit for the accelerations: expected {_EXPECTED_UNITS}"
             ", in the header ('X-Axis (g)') or a comment line '# unit: g'")
    need = max(cols.values()) + 1
    rows, line_nos = [], []
    for no in range(header_no + 1, len(lines) + 1):
        s = lines[no - 1].strip()
        if not s or s[0] in "#%":
            continue
        fields = _split(s)
        if len(fields) < need:
            fail(f"line {no}", f"{len(fields)} fields: expected {len(header)} (as the header)")
        try:
            vals = [float(fields[cols[r]]) for r in ("t", "x", "y", "z")]
        except ValueError:
            fail(f"line {no}", f"{s[:60]!r}: expected numbers in the time and x, y, z columns")
        if not all(math.isfinite(v) for v in vals):
            fail(f"line {no}", f"{s[:60]!r}: expected finite numbers (no nan or inf)")
        rows.append(vals)
        line_nos.append(no)
    if len(rows) < 3:
        fail("", f"{len(rows)} samples: expected a record of at least {min_duration_s:g} s")
    data = np.array(rows)
    t, a = data[:, 0], data[:, 1:] * UNITS[unit]
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        fail(f"line {line_nos[k + 1]}", f"time {t[k + 1]:g} s after {t[k]:g} s: expected "
             "strictly increasing times")
    h = float(np.median(dt))
    if np.any(dt > MAX_GAP_SAMPLES * h):
        k = int(np.argmax(dt > MAX_GAP_SAMPLES * h))
        fail(f"line {line_nos[k + 1]}", f"a gap of {dt[k]:.6g} s after {t[k]:g} s: expected "
             f"no gap longer than {MAX_GAP_SAMPLES:g} sample intervals ({h:.6g} s); split the "
             "record at the gap")
    if t[-1] - t[0] < min_duration_s:
        fail("", f"the record is {t[-1] - t[0]:.6g} s long: expected at least "
             f"{min_duration_s:g} s (the lowest ⅓-octave band checked is 4 / duration)")
    tu = t[0] + h * np.arange(int(math.floor((t[-1] - t[0]) / h + 1e-9)) + 1)
    if np.abs(dt - h).max() > 1e-6 * h:  # jitter: onto the median interval
        a = np.stack([np.interp(tu, t, a[:, j]) for j in range(3)], axis=1)
    else:
        tu = t[0] + h * np.arange(len(t))
    return StatorRecord(path=path, t=tu - tu[0], a=a, unit=unit, comments=comments)


def with_stator_record(spec, path):
    """``spec`` (a :class:`~aris_ctrl.design.spec.DesignSpec`) with its broadband run on the
    station record ``path`` over the record's whole length, instead of the design file's
    ``[validation] spectrum`` (what ``--stator FILE`` means for ``validate``, ``robustness``
    and ``montecarlo``); ``spec`` itself when ``path`` is None.

    Raises
    ------
    StatorFileError
        The record is unreadable, malformed or too short.
    """
    import dataclasses

    if path is None:
        return spec
    record = load_stator_record(path)
    return dataclasses.replace(spec, validation=dataclasses.replace(
        spec.validation, spectrum=str(Path(path).resolve()), duration_s=record.duration_s))
