"""The on-disk cache folder, and entries of serialized CasADi Functions.

An entry is a folder holding one serialized file per Function and a manifest with each
file's SHA-256 and the entry's key (a string naming everything the Functions depend on).
An entry whose manifest, key or any file does not match (corrupt, truncated, written by
another version) is not used: :func:`load_functions` returns None and the caller rebuilds.
Entries are written whole: into a temporary folder that is renamed into place
(:func:`aris_ctrl.files.atomic_dir`).  Nothing here knows what the Functions are; the
plant's cache (:mod:`aris_ctrl.mechanics.plant_cache`) is built on it.

The cache folder is ``$ARIS_CTRL_CACHE`` or ``~/.cache/aris-ctrl``.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import casadi as ca

from ..files import atomic_dir

__all__ = ["cache_dir", "file_sha256", "load_functions", "store_functions"]


def cache_dir() -> Path:
    """The cache folder: ``$ARIS_CTRL_CACHE`` or ``~/.cache/aris-ctrl`` (created on
    demand by the writers)."""
    return Path(os.environ.get("ARIS_CTRL_CACHE", Path.home() / ".cache" / "aris-ctrl"))


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_functions(entry: Path, key: str, names) -> tuple[dict, dict] | None:
    """The Functions ``names`` of the entry ``entry`` and its manifest, or None when the
    entry is missing, has another key, another set of Functions, or a file whose SHA-256
    does not match."""
    try:
        meta = json.loads((Path(entry) / "manifest.json").read_text())
        if meta.get("key") != key or set(meta["files"]) != set(names):
            return None
        funcs = {}
        for name in names:
            f = Path(entry) / f"{name}.casadi"
            if file_sha256(f) != meta["files"][name]:
                return None
            funcs[name] = ca.Function.load(str(f))
        return funcs, meta
    except (OSError, ValueError, KeyError, RuntimeError, TypeError):
        return None


def store_functions(entry: Path, key: str, functions: dict, meta: dict) -> None:
    """Write ``functions`` (name → casadi.Function) and a manifest (``meta`` plus the key
    and the files' SHA-256) as the entry ``entry``, replacing it whole."""
    with atomic_dir(entry) as tmp:
        files = {}
        for name, f in functions.items():
            path = tmp / f"{name}.casadi"
            f.save(str(path))
            files[name] = file_sha256(path)
        (tmp / "manifest.json").write_text(json.dumps(
            {**meta, "key": key, "files": files, "casadi": ca.__version__}, indent=1))
