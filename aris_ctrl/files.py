"""Writing files whole, JSON-ready values, and the base of the TOML file readers.

The toolbox's outputs are written whole or not at all (design notes: *nothing is
overwritten silently; outputs are written whole or not at all*): every writer goes through
:func:`atomic_path` (one file), :func:`atomic_files` (several files, all or none) or
:func:`atomic_dir` (a folder), which write into a temporary name in the target's folder and
rename it into place only when the writing succeeded.  :func:`jsonable` turns numpy values
into what :mod:`json` writes (non-finite numbers as ``null``).  :class:`TomlReader` is the
shared base of the model-file and design-file readers: it parses a TOML file and turns
every bad table, key or value into the reader's error type naming the file, the table and
the key.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import shutil
import tempfile
import tomllib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .errors import FileContentError

__all__ = ["atomic_path", "atomic_files", "atomic_dir", "write_text_atomic", "jsonable",
           "TomlReader", "describe", "toml_repr"]


def _temporary_name(path: Path) -> Path:
    return path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")


def _replace(tmp: Path, path: Path, overwrite: bool) -> None:
    if overwrite:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)  # fails if the file appeared since any earlier check
    except FileExistsError:
        raise FileExistsError(f"{path} exists (use --force to overwrite)") from None
    except OSError:  # no hard links on this file system
        if path.exists():
            raise FileExistsError(f"{path} exists (use --force to overwrite)") from None
        os.replace(tmp, path)
        return
    os.unlink(tmp)


@contextlib.contextmanager
def atomic_path(path, *, overwrite: bool = True) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) to write; renamed to ``path`` when
    the block ends without an exception, removed otherwise.

    Parameters
    ----------
    path : path-like
        The file to write.
    overwrite : bool
        Replace an existing ``path``.  False: :class:`FileExistsError` if ``path`` exists
        when the file is moved into place (atomically where hard links work).
    """
    path = Path(path)
    tmp = _temporary_name(path)
    try:
        yield tmp
        _replace(tmp, path, overwrite)
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_files(paths) -> Iterator[list[Path]]:
    """Temporary paths for several files that appear together: all are renamed into place
    when the block succeeds, none when it raises."""
    paths = [Path(p) for p in paths]
    tmps = [_temporary_name(p) for p in paths]
    try:
        yield tmps
        for tmp, path in zip(tmps, paths, strict=True):
            os.replace(tmp, path)
    finally:
        for tmp in tmps:
            tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_dir(path) -> Iterator[Path]:
    """A temporary folder beside ``path`` to fill; it replaces ``path`` (and whatever was
    there) when the block succeeds and is removed when it raises."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}-"))
    try:
        yield tmp
        if path.exists():
            shutil.rmtree(path, ignore_errors=True)
        tmp.rename(path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def write_text_atomic(path, text: str) -> Path:
    """Write ``text`` to ``path`` whole (:func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def jsonable(v):
    """``v`` with numpy arrays and scalars, tuples and paths turned into what :mod:`json`
    writes; non-finite floats become None (``null``), dictionary keys strings."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, Path):
        return str(v)
    return v


class TomlReader:
    """Base of the TOML file readers (model files, design files): reads and parses the
    file, reads typed values out of its tables, and raises :attr:`error` naming the file,
    the table and the key and saying what was expected.

    Subclasses set :attr:`error` (a :class:`~aris_ctrl.errors.FileContentError` subclass)
    and :attr:`kind` (``"model file"``, ``"design file"``) and may override :meth:`scale`
    (the model reader converts units there).

    Parameters
    ----------
    path : path-like
        The file (for :meth:`read` and every message).
    """

    #: The exception type: ``error(path, table, key, expected)``.
    error: type[FileContentError] = FileContentError
    #: What the file is, for messages (``a readable model file``).
    kind = "TOML file"

    def __init__(self, path):
        self.path = Path(path)

    # ------------------------------------------------------------------ the file
    def read(self) -> tuple[bytes, dict]:
        """The file's bytes and its TOML document.  An unreadable file, one that is not
        UTF-8 and a TOML syntax error (located: the table, the key and the line) are
        :attr:`error`."""
        try:
            raw = self.path.read_bytes()
        except OSError as exc:
            raise self.error(self.path, None, "*",
                             f"a readable {self.kind} ({exc.strerror or exc})") from exc
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise self.error(self.path, None, "*", f"a UTF-8 text file ({exc.reason} at "
                             f"byte {exc.start})") from exc
        try:
            return raw, tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            table, key, line = _locate_toml_error(text, str(exc))
            expected = f"valid TOML ({exc})"
            if line:
                expected = f"valid TOML ({exc}; line {line} reads {_line(text, line)!r})"
            raise self.error(self.path, table, key, expected) from exc

    def fail(self, table, key, expected: str):
        """Raise :attr:`error` for ``[table] key``."""
        raise self.error(self.path, table, key, expected)

    def scale(self, value, dimension: str | None):
        """``value`` converted to internal units (here: unchanged)."""
        return value

    # ------------------------------------------------------------------ tables
    def check_keys(self, tab: dict, table, required=(), optional=()) -> None:
        """Every key of ``required`` present, no key outside ``required`` and ``optional``."""
        for k in required:
            if k not in tab:
                self.fail(table, k, "missing (required)")
        allowed = set(required) | set(optional)
        for k in tab:
            if k not in allowed:
                self.fail(table, k, f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def table(self, doc: dict, name: str, required: bool = True, what: str = "table") -> dict:
        """The top-level table ``[name]`` ({} when absent and not ``required``)."""
        tab = doc.get(name)
        if tab is None:
            if required:
                self.fail(None, name, f"a [{name}] {what} (missing)")
            return {}
        if not isinstance(tab, dict):
            self.fail(None, name, f"a [{name}] {what}, got {describe(tab)}")
        return tab

    def array_of_tables(self, doc: dict, name: str) -> list:
        """The tables ``[[name]]`` ([] when absent)."""
        v = doc.get(name, [])
        if not isinstance(v, list):
            self.fail(None, name, f"an array of tables [[{name}]], got {describe(v)}")
        for i, t in enumerate(v):
            if not isinstance(t, dict):
                self.fail(name, str(i + 1), f"a [[{name}]] table, got {describe(t)}")
        return v

    # ------------------------------------------------------------------ values
    def number(self, tab, table, key, default=None, *, dimension: str | None = None,
               positive: bool = False, nonneg: bool = False, integer: bool = False,
               allow_inf: bool = False):
        """A finite number (``allow_inf``: or ±inf) in internal units; ``default`` (not
        scaled) when absent, an error when absent without one."""
        if key not in tab:
            if default is None:
                self.fail(table, key, "missing (required)")
            return default
        v = tab[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.fail(table, key, f"a number, got {describe(v)}")
        v = float(v)
        if math.isnan(v) or (math.isinf(v) and not allow_inf):
            self.fail(table, key, f"a finite number, got {v}")
        if positive and not v > 0:
            self.fail(table, key, f"a positive number, got {v:g}")
        if nonneg and v < 0:
            self.fail(table, key, f"a non-negative number, got {v:g}")
        if integer:
            if v != int(v):
                self.fail(table, key, f"an integer, got {v:g}")
            return int(v)
        return self.scale(v, dimension)

    def frequencies(self, tab, table, key, default=None, *, nonempty: bool = False) -> tuple:
        """A list of positive finite frequencies (Hz) as a tuple of floats; ``default`` when
        absent (an error when absent without one); ``nonempty``: at least one."""
        if key not in tab:
            if default is None:
                self.fail(table, key, "missing (required)")
            return tuple(default)
        v = tab[key]
        what = ("a non-empty list" if nonempty else "a list") + " of positive frequencies, Hz"
        if (not isinstance(v, list) or (nonempty and not v)
                or any(isinstance(f, bool) or not isinstance(f, int | float)
                       or not (f > 0 and math.isfinite(f)) for f in v)):
            self.fail(table, key, f"{what}, got {toml_repr(v)}")
        return tuple(float(f) for f in v)

    def array(self, tab, table, key, shape, default=None, *, dimension: str | None = None):
        """An array of ``shape`` finite numbers in internal units."""
        if key not in tab:
            if default is None:
                self.fail(table, key, "missing (required)")
            return default
        v = tab[key]
        what = f"an array of {' × '.join(str(s) for s in shape)} numbers"
        bad = _first_non_number(v)
        if bad is not None:
            self.fail(table, key, f"{what}, got {describe(bad)} in {toml_repr(v)}")
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError):  # ragged nesting
            self.fail(table, key, f"{what}, got {toml_repr(v)}")
        if a.shape != tuple(shape):
            self.fail(table, key, f"{what}, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            self.fail(table, key, f"{what}, all finite, got {toml_repr(v)}")
        return self.scale(a, dimension)

    def string(self, tab, table, key, default=None, choices=None) -> str:
        """A string (one of ``choices`` when given)."""
        if key not in tab:
            if default is None:
                self.fail(table, key, "missing (required)")
            return default
        v = tab[key]
        if not isinstance(v, str):
            self.fail(table, key, f"a string, got {describe(v)}")
        if choices is not None and v not in choices:
            self.fail(table, key, f"one of {', '.join(choices)}, got {v!r}")
        return v

    def boolean(self, tab, table, key, default: bool) -> bool:
        """``true`` or ``false``; ``default`` when absent."""
        if key not in tab:
            return default
        v = tab[key]
        if not isinstance(v, bool):
            self.fail(table, key, f"true or false, got {describe(v)}")
        return v


def describe(v) -> str:
    """``v`` as the file spelled it, with its TOML type: ``boolean true``, ``string '1.0'``."""
    kind = {bool: "boolean", str: "string", dict: "table", list: "array"}.get(type(v))
    return f"{kind or type(v).__name__} {toml_repr(v)}"


def toml_repr(v) -> str:
    """``v`` written as TOML."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list):
        return "[" + ", ".join(toml_repr(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_repr(x)}" for k, x in v.items()) + "}"
    return repr(v)


def _first_non_number(v):
    """The first leaf of a nested list that is not an int or float (booleans count as bad)."""
    if isinstance(v, list):
        for x in v:
            bad = _first_non_number(x)
            if bad is not None:
                return bad
        return None
    if isinstance(v, bool) or not isinstance(v, int | float):
        return v
    return None


_TOML_POS = re.compile(r"at line (\d+), column (\d+)")
_TOML_HEADER = re.compile(r"^\s*\[\[?\s*([^\]\s]+)\s*\]\]?")
_TOML_KEY = re.compile(r"^\s*([A-Za-z0-9_\-\".']+)\s*=")


def _locate_toml_error(text: str, message: str):
    """(table, key, line of the key) of a TOML syntax error, from tomllib's 'at line L'.

    The key is that of the statement the error is in: the error's own line, or, for an error
    at the very start of a line (an unclosed array or string reported where the next
    statement begins), the nearest key above it.
    """
    m = _TOML_POS.search(message)
    if not m:
        return None, "*", None
    line, column = int(m.group(1)), int(m.group(2))
    lines = text.splitlines()
    last = min(line if column > 1 else line - 1, len(lines))
    table, key, key_line = None, "*", line
    for n, ln in reversed(list(enumerate(lines[:last]))):
        hm = _TOML_HEADER.match(ln)
        if hm:
            table = hm.group(1)
            if ln.lstrip().startswith("[["):  # the k-th [[name]]: name.k, as elsewhere
                count = sum(1 for x in lines[: n + 1] if _TOML_HEADER.match(x)
                            and x.lstrip().startswith("[[") and _TOML_HEADER.match(x).group(1)
                            == table)
                table = f"{table}.{count}"
            break
        km = _TOML_KEY.match(ln)
        if km and key == "*":
            key, key_line = km.group(1).strip("\"'"), n + 1
    return table, key, key_line


def _line(text: str, line: int) -> str:
    lines = text.splitlines()
    return lines[line - 1].strip() if 1 <= line <= len(lines) else ""
