"""Byte-reproducible output files: ``SOURCE_DATE_EPOCH``, stable paths, and ``.npz`` /
``.mat`` writers without wall-clock time stamps.

Same design, same model, same library versions → the same bytes, when the environment sets
``SOURCE_DATE_EPOCH`` (the reproducible-builds convention [1]_: an integer number of seconds
since 1970-01-01 00:00 UTC).  Three things in a file change from run to run otherwise:

* time stamps — the provenance's ``created`` field (:func:`created_stamp`), the ``.mat``
  header's "Created on" text that :func:`scipy.io.savemat` fills with ``time.asctime()``
  (:func:`write_mat` rewrites it), and the modification time of every member of an
  ``.npz`` zip archive that :func:`numpy.savez` stamps with the current time
  (:func:`write_npz` writes the archive itself);
* absolute paths (:func:`stable_path`: the file's name, or ``aris_ctrl/…`` for a file
  shipped in the package — the SHA-256 beside it says which content it was);
* wall-clock durations in the provenance (:func:`strip_volatile` drops ``times_s`` and
  ``time_s``).

Without ``SOURCE_DATE_EPOCH`` the time stamps are the current time and paths are
absolute, as a user reading the provenance wants; the matrices are identical either way.

References
----------
.. [1] Reproducible Builds, "SOURCE_DATE_EPOCH specification", version 1.1,
   https://reproducible-builds.org/specs/source-date-epoch/
"""

from __future__ import annotations

import datetime as _dt
import io
import os
import time
import zipfile
from pathlib import Path

import numpy as np

from ..errors import ArisError

__all__ = ["source_date_epoch", "created_stamp", "stable_path", "strip_volatile",
           "write_npz", "write_mat", "VOLATILE_KEYS"]

#: Provenance keys holding wall-clock durations: dropped when ``SOURCE_DATE_EPOCH`` is set.
VOLATILE_KEYS = ("times_s", "time_s")

_PACKAGE = Path(__file__).resolve().parents[1]  # .../aris_ctrl


def source_date_epoch() -> int | None:
    """``$SOURCE_DATE_EPOCH`` as an integer (s since the Unix epoch), None when unset or
    empty.

    Raises
    ------
    ArisError
        When it is set to something other than a non-negative integer (the specification
        says a malformed value must be an error, not ignored).
    """
    raw = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if not raw:
        return None
    if not raw.isdigit():
        raise ArisError(f"SOURCE_DATE_EPOCH={raw!r}: expected a non-negative integer number "
                        "of seconds since 1970-01-01 00:00 UTC")
    return int(raw)


def _moment() -> _dt.datetime:
    sde = source_date_epoch()
    if sde is None:
        return _dt.datetime.now(_dt.UTC)
    return _dt.datetime.fromtimestamp(sde, _dt.UTC)


def created_stamp() -> str:
    """ISO 8601 UTC time stamp (seconds): ``SOURCE_DATE_EPOCH`` when set, else now."""
    return _moment().isoformat(timespec="seconds")


def stable_path(path) -> str | None:
    """``path`` for a provenance field: absolute without ``SOURCE_DATE_EPOCH``; with it,
    ``aris_ctrl/<relative>`` for a file inside the package, else the file's name only."""
    if path is None:
        return None
    p = Path(path).expanduser()
    if source_date_epoch() is None:
        return str(p.resolve()) if p.exists() else str(p)
    try:
        return (Path("aris_ctrl") / p.resolve().relative_to(_PACKAGE)).as_posix()
    except ValueError:
        return p.name


def strip_volatile(value):
    """``value`` (nested dicts and lists) without :data:`VOLATILE_KEYS` when
    ``SOURCE_DATE_EPOCH`` is set; unchanged otherwise."""
    if source_date_epoch() is None:
        return value

    def strip(v):
        if isinstance(v, dict):
            return {k: strip(x) for k, x in v.items() if k not in VOLATILE_KEYS}
        if isinstance(v, list | tuple):
            return [strip(x) for x in v]
        return v

    return strip(value)


def _zip_time() -> tuple:
    # zip stores local-time fields from 1980 on; the epoch's UTC fields, clamped, are stable
    return max(_moment().timetuple()[:6], (1980, 1, 1, 0, 0, 0))


def write_npz(fh, arrays: dict, *, compress: bool = False) -> None:
    """Write ``arrays`` (name → array-like) to the binary file object ``fh`` as an ``.npz``
    archive that :func:`numpy.load` reads, like :func:`numpy.savez` (or
    :func:`numpy.savez_compressed` with ``compress=True``), but with every member's time
    stamp from :func:`created_stamp`'s moment and a fixed order and mode, so the bytes
    depend on the contents only (when ``SOURCE_DATE_EPOCH`` is set)."""
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    stamp = _zip_time()
    with zipfile.ZipFile(fh, mode="w", compression=method, allowZip64=True) as zf:
        for name, value in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(value), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=stamp)
            info.compress_type = method
            info.external_attr = 0o644 << 16
            info.create_system = 3  # unix, whatever the host
            zf.writestr(info, buf.getvalue())


#: The MAT-file 5 header's text field is its first 116 bytes (MATLAB's "MAT-File Format").
_MAT_TEXT = 116


def write_mat(fh, data: dict, **savemat_options) -> None:
    """:func:`scipy.io.savemat` ``data`` to the binary file object ``fh`` (MAT-file 5), with
    the header's "Created on" text at ``SOURCE_DATE_EPOCH`` (when set) instead of the
    current time."""
    from scipy.io import savemat

    buf = io.BytesIO()
    savemat(buf, data, **savemat_options)
    raw = bytearray(buf.getvalue())
    sde = source_date_epoch()
    if sde is not None and raw[:10] == b"MATLAB 5.0":
        text = (f"MATLAB 5.0 MAT-file Platform: posix, Created on: "
                f"{time.asctime(time.gmtime(sde))}").encode("ascii")
        raw[:_MAT_TEXT] = text[:_MAT_TEXT].ljust(_MAT_TEXT, b" ")
    fh.write(bytes(raw))
