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
import shutil
import tempfile
import tomllib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .errors import ArisError

__all__ = ["atomic_path", "atomic_files", "atomic_dir", "write_text_atomic", "jsonable",
           "TomlReader"]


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
    """Base of the TOML file readers: the file, its parsed document, and errors that name
    the file, the table and the key.

    Subclasses set :attr:`error` (an :class:`~aris_ctrl.errors.ArisError` subclass taking
    the message) and add the typed getters of their file format.

    Parameters
    ----------
    path : path-like
        The file, for messages and :meth:`parse`.
    """

    #: The exception type raised for a bad file.
    error: type[ArisError] = ArisError

    def __init__(self, path):
        self.path = Path(path)

    def parse(self, text: str | None = None) -> dict:
        """The TOML document (the file's text unless ``text`` is given); a syntax error or
        an unreadable file is :attr:`error` naming the file."""
        try:
            text = self.path.read_text() if text is None else text
        except OSError as exc:
            raise self.error(f"{self.path}: cannot read the file ({exc.strerror or exc})") \
                from None
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise self.error(f"{self.path}: not valid TOML: {exc}") from None

    @staticmethod
    def where(table, key) -> str:
        """``[table] key 'key'`` (either part may be None)."""
        parts = []
        if table:
            parts.append(f"[{table}]")
        if key is not None:
            parts.append(f"key {key!r}")
        return " ".join(parts)

    def fail(self, table, key, expected: str):
        """Raise :attr:`error`: ``FILE: [TABLE] key 'KEY': EXPECTED``."""
        where = self.where(table, key)
        raise self.error(f"{self.path}: {where + ': ' if where else ''}{expected}")

    def table(self, doc: dict, name: str, *, required: bool = True, parent=None) -> dict:
        """The sub-table ``doc[name]`` ({} when absent and not required)."""
        label = f"{parent}.{name}" if parent else name
        if name not in doc:
            if required:
                self.fail(label, None, "missing table")
            return {}
        tab = doc[name]
        if not isinstance(tab, dict):
            self.fail(parent, name, f"a table, got {type(tab).__name__}")
        return tab

    def check_keys(self, tab: dict, table, allowed) -> None:
        """Fail on the first key of ``tab`` that is not in ``allowed``."""
        for key in tab:
            if key not in allowed:
                self.fail(table, key, "unknown key (allowed: "
                          + ", ".join(sorted(allowed)) + ")")
