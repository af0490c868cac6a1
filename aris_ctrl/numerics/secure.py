"""A cache folder the toolbox may trust: owner-only, checked before anything is loaded,
and one writer at a time per entry.

The cache holds compiled shared libraries that the toolbox loads and runs (and serialized
CasADi Functions it evaluates), so whoever can write into it can run code as the user.
Three rules follow (the reasoning of OpenSSH's ``StrictModes`` for ``~/.ssh``):

* :func:`private_dir` creates the cache folder (and missing parents) owner-only (0700).
* :func:`unsafe_reason` refuses a path that another user could have written or replaced:
  every file and folder from the entry up to the cache folder itself must belong to the
  current user, be writable by nobody else, and not be a symbolic link; the cache folder's
  ancestors must belong to the user or root and be writable by nobody else unless they have
  the sticky bit (as ``/tmp``: others can add names there but cannot rename ours).
* :func:`trusted_root` is the folder the writers and readers use: the configured one when
  it passes, else — with a :class:`CacheSecurityWarning` naming the path and the reason —
  :func:`fallback_dir`, a fresh owner-only folder of this process (removed at exit), in
  which the entries are rebuilt.  An entry that fails the check is never loaded.

:func:`entry_lock` serializes the builders of one entry across processes (``flock`` on a
lock file beside it): the first builds and stores, the others wait and then load what it
stored.  Readers never need the lock, because entries are written to a temporary name and
renamed into place whole, and readers verify what they read (SHA-256) — the lock only saves
the duplicate work.  Where ``flock`` is unavailable (some network file systems) the lock is
a no-op and the rename-plus-verify protocol alone keeps readers correct.

References
----------
.. [1] OpenSSH, sshd_config(5): ``StrictModes``.
.. [2] XDG Base Directory Specification 0.8: ``$XDG_CACHE_HOME``.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import os
import shutil
import stat
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path

__all__ = ["CacheSecurityWarning", "private_dir", "unsafe_reason", "trusted_root",
           "fallback_dir", "entry_lock"]


class CacheSecurityWarning(UserWarning):
    """A cache folder or entry other users could write was refused (and rebuilt elsewhere)."""


def _uid() -> int:
    return os.geteuid()


def private_dir(path) -> Path:
    """Create ``path`` (and missing parents) owner-only (0700) if it does not exist.

    An existing folder keeps its mode (the checks of :func:`unsafe_reason` decide whether
    it is used).  Returns the path."""
    path = Path(path).expanduser()
    missing = []
    p = path
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    for p in reversed(missing):
        try:
            p.mkdir(mode=0o700)
        except FileExistsError:  # another process made it meanwhile
            continue
        os.chmod(p, 0o700)  # mkdir's mode is filtered by the umask; 0700 is never widened
    return path


def _describe(st: os.stat_result) -> str:
    return f"mode {stat.filemode(st.st_mode)}, owner uid {st.st_uid}"


def _inside_problem(p: Path, st: os.stat_result) -> str | None:
    if stat.S_ISLNK(st.st_mode):
        return f"{p} is a symbolic link"
    if st.st_uid != _uid():
        return f"{p} belongs to another user ({_describe(st)})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"{p} is writable by other users ({_describe(st)})"
    return None


def _ancestor_problem(p: Path, st: os.stat_result) -> str | None:
    if st.st_uid not in (_uid(), 0):
        return f"{p} belongs to another user ({_describe(st)})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH) and not st.st_mode & stat.S_ISVTX:
        return (f"{p} is writable by other users without the sticky bit "
                f"({_describe(st)}): they could replace the cache folder")
    return None


def unsafe_reason(path, root) -> str | None:
    """Why ``path`` (the cache folder ``root`` itself, or a file or folder inside it) must
    not be trusted, or None when it may be.

    Parameters
    ----------
    path : path-like
        What is about to be loaded (or the folder about to be used).
    root : path-like
        The cache folder ``path`` lives in.

    Returns
    -------
    str or None
        A sentence naming the offending path, its mode and owner.
    """
    given = Path(os.path.abspath(Path(root).expanduser()))
    root = Path(os.path.realpath(given))
    path = Path(os.path.abspath(Path(path).expanduser()))
    rel = None
    for base in (given, root):
        with contextlib.suppress(ValueError):
            rel = path.relative_to(base)
            break
    if rel is None:  # not under the root: judge it as a cache folder of its own
        root, rel = Path(os.path.realpath(path)), Path(".")
    chain = [root / Path(*rel.parts[:i]) for i in range(len(rel.parts), 0, -1)] + [root]
    try:
        for p in chain:  # the entry up to the cache folder: ours, private, no links
            problem = _inside_problem(p, os.lstat(p))
            if problem:
                return problem
        for p in root.parents:  # above the cache folder: nobody else can swap it out
            problem = _ancestor_problem(p, os.stat(p))
            if problem:
                return problem
    except FileNotFoundError:
        return None  # nothing there to load: the caller builds it
    except OSError as exc:
        return f"cannot inspect {exc.filename}: {exc.strerror}"
    return None


@functools.lru_cache(maxsize=1)
def fallback_dir() -> Path:
    """A fresh owner-only folder (``tempfile.mkdtemp``, mode 0700) for this process's cache
    entries when the configured cache is refused; removed when the process exits."""
    path = Path(tempfile.mkdtemp(prefix=f"aris-ctrl-cache-{_uid()}-"))
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path


def refuse(reason: str, what: str = "the cache") -> Path:
    """Warn (:class:`CacheSecurityWarning`) that ``what`` was refused for ``reason`` and
    return :func:`fallback_dir`."""
    place = fallback_dir()
    warnings.warn(f"refusing {what}: {reason}; rebuilding in the private folder {place}",
                  CacheSecurityWarning, stacklevel=3)
    return place


def trusted_root(root, sub: str | None = None) -> Path:
    """The cache folder to use for ``root`` (optionally its sub-folder ``sub``): created
    owner-only, and returned when :func:`unsafe_reason` passes it; otherwise a warning and
    the matching folder under :func:`fallback_dir`."""
    root = Path(root).expanduser()
    target = root / sub if sub else root
    try:
        private_dir(target)
        reason = unsafe_reason(target, root)
    except OSError as exc:
        reason = f"cannot create {exc.filename or target}: {exc.strerror or exc}"
    if reason is None:
        return target
    place = refuse(reason, f"the cache folder {target}")
    place = place / sub if sub else place
    private_dir(place)
    return place


@contextlib.contextmanager
def entry_lock(path) -> Iterator[bool]:
    """Hold an exclusive ``flock`` on the lock file ``path`` (created 0600) for the block;
    yields False (and does not lock) where locking is unavailable."""
    try:
        import fcntl

        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    except (ImportError, OSError):
        yield False
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            locked = True
        except OSError:
            locked = False
        yield locked
    finally:
        os.close(fd)  # closing releases the lock
