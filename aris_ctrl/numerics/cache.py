"""The on-disk cache folder, and entries of serialized CasADi Functions.

An entry is a folder holding one serialized file per Function and a manifest with each
file's SHA-256 and the entry's key (a string naming everything the Functions depend on).
An entry whose manifest, key or any file does not match (corrupt, truncated, written by
another version) is not used: :func:`load_functions` returns None and the caller rebuilds.
Entries are written whole: into a temporary folder that is renamed into place, so a
reader running at the same moment sees the old entry, the new one or none — never half of
one; a reader hashes each file's bytes once and deserializes those same bytes.  An entry
(or cache folder) that other users could write is refused, never loaded
(:mod:`aris_ctrl.numerics.secure`).  Nothing here knows what the Functions are; the
plant's cache (:mod:`aris_ctrl.mechanics.plant_cache`) is built on it.

The cache folder is ``$ARIS_CTRL_CACHE``, else ``$XDG_CACHE_HOME/aris-ctrl``, else
``~/.cache/aris-ctrl`` (created owner-only, 0700).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import warnings
from pathlib import Path

import casadi as ca

from .secure import CacheSecurityWarning, unsafe_reason

__all__ = ["cache_dir", "file_sha256", "load_functions", "entry_refusal", "store_functions"]


#: How an entry's files are written: ``casadi.Function.serialize()`` text (entries written
#: with ``Function.save`` by earlier versions are rebuilt, not read).
FORMAT = "casadi-serialize-1"


def cache_dir() -> Path:
    """The cache folder: ``$ARIS_CTRL_CACHE``, else ``$XDG_CACHE_HOME/aris-ctrl`` (an
    absolute ``XDG_CACHE_HOME`` only, as the XDG specification says), else
    ``~/.cache/aris-ctrl``; created on demand, owner-only, by
    :func:`aris_ctrl.numerics.secure.trusted_root`."""
    env = os.environ.get("ARIS_CTRL_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    if xdg and os.path.isabs(xdg):
        return Path(xdg) / "aris-ctrl"
    return Path.home() / ".cache" / "aris-ctrl"


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_functions(entry: Path, key: str, names) -> tuple[dict, dict] | None:
    """The Functions ``names`` of the entry ``entry`` and its manifest, or None when the
    entry is missing, has another key, another set of Functions, or a file whose SHA-256
    does not match.  An entry other users could write is not read: a
    :class:`~aris_ctrl.numerics.secure.CacheSecurityWarning` and None (see
    :func:`entry_refusal` to tell the two apart first)."""
    entry = Path(entry)
    reason = entry_refusal(entry)
    if reason:
        warnings.warn(f"refusing the cache entry {entry}: {reason}", CacheSecurityWarning,
                      stacklevel=2)
        return None
    try:
        meta = json.loads((entry / "manifest.json").read_bytes())
        if (meta.get("key") != key or set(meta["files"]) != set(names)
                or meta.get("format") != FORMAT):
            return None
        funcs = {}
        for name in names:
            blob = (entry / f"{name}.casadi").read_bytes()  # read once: hash what is used
            if hashlib.sha256(blob).hexdigest() != meta["files"][name]:
                return None
            f = ca.Function.deserialize(blob.decode("ascii"))
            if f.is_null():  # CasADi returns a null Function for bytes it cannot read
                return None
            funcs[name] = f
        return funcs, meta
    except (OSError, ValueError, KeyError, RuntimeError, TypeError, UnicodeDecodeError):
        return None


def entry_refusal(entry: Path) -> str | None:
    """Why the entry ``entry`` (a folder in the cache folder) or one of its files must not
    be loaded (:func:`aris_ctrl.numerics.secure.unsafe_reason`), or None."""
    entry = Path(entry)
    reason = unsafe_reason(entry, entry.parent)
    if reason is None and entry.is_dir():
        for f in sorted(entry.iterdir()):
            reason = unsafe_reason(f, entry.parent)
            if reason:
                break
    return reason


def store_functions(entry: Path, key: str, functions: dict, meta: dict) -> None:
    """Write ``functions`` (name → casadi.Function) and a manifest (``meta`` plus the key
    and the files' SHA-256) as the entry ``entry``, replacing it whole.

    The entry is filled in a temporary folder (owner-only) beside it and renamed into
    place; an existing entry is first renamed away and then removed, so no reader ever
    sees a mixture of two entries."""
    entry = Path(entry)
    tmp = Path(tempfile.mkdtemp(dir=entry.parent, prefix=f".{entry.name}-"))
    try:
        files = {}
        for name, f in functions.items():
            blob = f.serialize().encode("ascii")
            (tmp / f"{name}.casadi").write_bytes(blob)
            files[name] = hashlib.sha256(blob).hexdigest()
        (tmp / "manifest.json").write_text(json.dumps(
            {**meta, "key": key, "files": files, "casadi": ca.__version__, "format": FORMAT},
            indent=1))
        try:
            os.rename(tmp, entry)
        except OSError:  # an entry is there (a stale one, or a concurrent writer's)
            old = Path(tempfile.mkdtemp(dir=entry.parent, prefix=f".{entry.name}-old-"))
            with contextlib.suppress(FileNotFoundError):
                os.replace(entry, old / "entry")
            os.rename(tmp, entry)
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
