"""Argument checks for ``aris-design``: refuse a bad argument before any work starts.

Each function here is an argparse ``type=`` (it returns the converted value or raises
:class:`argparse.ArgumentTypeError`, which argparse reports as ``argument --NAME:
MESSAGE`` with exit code 2) or a check a subcommand runs on its parsed arguments before the
first heavy step (:func:`writable_folder_problem`).  Messages say what was expected.

* :func:`input_file` — a path to read: exists, is a file, is readable, has a known suffix.
* :func:`output_folder` / :func:`output_file` — a path to write: the folder exists and is
  writable, or can be created (probed by creating and removing a temporary folder in its
  nearest existing ancestor: the only test that also holds for read-only file systems,
  quotas and root).
* :func:`number` / :func:`integer` — finite numbers in a range.
* :func:`one_of` — a name from a list (with the nearest spelling as a hint).
"""

from __future__ import annotations

import argparse
import difflib
import math
import os
import tempfile
from pathlib import Path

__all__ = ["input_file", "output_folder", "output_file", "number", "integer", "one_of",
           "writable_folder_problem", "stator_record_file", "STATOR_HELP"]


def _fail(message: str):
    raise argparse.ArgumentTypeError(message)


def input_file(suffixes=None, what: str = "file"):
    """argparse type: an existing, readable ``what`` with one of ``suffixes`` (any if None)."""
    suffixes = tuple(s.lower() for s in suffixes) if suffixes else None

    def check(text: str) -> Path:
        p = Path(text).expanduser()
        if not text.strip():
            _fail(f"expected a {what} path, got an empty string")
        if suffixes and p.suffix.lower() not in suffixes:
            _fail(f"{text!r}: expected a {what} ending in {' or '.join(suffixes)}")
        if not p.exists():
            _fail(f"{text!r}: no such file (expected an existing {what})")
        if not p.is_file():
            _fail(f"{text!r}: not a file (expected a {what})")
        try:
            with p.open("rb") as fh:
                fh.read(1)
        except OSError as exc:
            _fail(f"{text!r}: cannot read it ({exc.strerror or exc})")
        return p

    return check


#: ``--help`` text of ``--stator FILE`` (``validate``, ``robustness``, ``montecarlo``).
STATOR_HELP = ("a measured station acceleration record (CSV: time and x, y, z columns, unit g, "
               "µg, m/s² or ft/s²; SAMS/PIMS layout) for the broadband run, instead of the "
               "design's ISS-like spectrum")


def stator_record_file(text: str) -> Path:
    """argparse type: a station acceleration record that reads (checked whole, now: a bad
    or too-short record is refused before any work,
    :func:`aris_ctrl.design.stator_record.load_stator_record`)."""
    from ..design.stator_record import StatorFileError, load_stator_record

    path = input_file((".csv", ".txt", ".dat"), "station acceleration record (CSV)")(text)
    try:
        load_stator_record(path)
    except StatorFileError as exc:
        _fail(str(exc))
    return path


def writable_folder_problem(path) -> str | None:
    """Why the folder ``path`` cannot be written (or created and written), or None.

    Nothing is left behind: where ``path`` does not exist the probe creates and removes a
    temporary folder in its nearest existing ancestor."""
    p = Path(path).expanduser()
    if p.exists():
        if not p.is_dir():
            return f"{path}: exists and is not a folder"
        probe_in = p
    else:
        probe_in = p.parent
        while not probe_in.exists() and probe_in != probe_in.parent:
            probe_in = probe_in.parent
        if not probe_in.is_dir():
            return f"{path}: cannot be created ({probe_in} is not a folder)"
    try:
        os.rmdir(tempfile.mkdtemp(dir=probe_in, prefix=".aris-probe-"))
    except OSError as exc:
        where = "cannot write in it" if probe_in == p else f"cannot create it in {probe_in}"
        return f"{path}: {where} ({exc.strerror or exc})"
    return None


def output_folder(text: str) -> Path:
    """argparse type: a folder that exists and is writable, or can be created."""
    if not text.strip():
        _fail("expected a folder path, got an empty string")
    problem = writable_folder_problem(text)
    if problem:
        _fail(f"{problem} (expected a folder that can be created and written)")
    return Path(text).expanduser()


def output_file(suffixes=None, what: str = "output file"):
    """argparse type: a file to write, with one of ``suffixes``, whose folder can be
    created and written, and which is not a folder itself."""
    suffixes = tuple(s.lower() for s in suffixes) if suffixes else None

    def check(text: str) -> Path:
        p = Path(text).expanduser()
        if not text.strip() or p.name in ("", ".", ".."):
            _fail(f"{text!r}: expected a file name")
        if suffixes and p.suffix.lower() not in suffixes:
            _fail(f"{text!r}: expected a {what} ending in {' or '.join(suffixes)}")
        if p.is_dir():
            _fail(f"{text!r}: is a folder (expected a {what})")
        problem = writable_folder_problem(p.parent if str(p.parent) else ".")
        if problem:
            _fail(f"{problem} (expected a {what} in a folder that can be written)")
        return p

    return check


def number(low=None, high=None, *, low_open: bool = False, high_open: bool = False,
           unit: str = ""):
    """argparse type: a finite float in ``[low, high]`` (open ends with ``*_open``)."""
    def check(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = None
        lo = "" if low is None else f"{'>' if low_open else '≥'} {low:g}"
        hi = "" if high is None else f"{'<' if high_open else '≤'} {high:g}"
        rng = " and ".join(s for s in (lo, hi) if s)
        want = f"a finite number{' ' + rng if rng else ''}{' ' + unit if unit else ''}"
        if v is None or not math.isfinite(v):
            _fail(f"expected {want}, got {text!r}")
        if low is not None and (v < low or (low_open and v == low)):
            _fail(f"expected {want}, got {text!r}")
        if high is not None and (v > high or (high_open and v == high)):
            _fail(f"expected {want}, got {text!r}")
        return v

    return check


def integer(low=None, high=None):
    """argparse type: an integer in ``[low, high]``."""
    def check(text: str) -> int:
        rng = " and ".join(s for s in (None if low is None else f"≥ {low}",
                                       None if high is None else f"≤ {high}") if s)
        want = f"an integer{' ' + rng if rng else ''}"
        try:
            v = int(text)
        except ValueError:
            _fail(f"expected {want}, got {text!r}")
        if (low is not None and v < low) or (high is not None and v > high):
            _fail(f"expected {want}, got {text!r}")
        return v

    return check


def one_of(names, what: str = "name"):
    """argparse type: one of ``names`` (exact), with the nearest spelling as a hint."""
    names = list(names)

    def check(text: str) -> str:
        if text in names:
            return text
        near = difflib.get_close_matches(text, names, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        _fail(f"unknown {what} {text!r}{hint}: expected one of {', '.join(names)}")

    return check
