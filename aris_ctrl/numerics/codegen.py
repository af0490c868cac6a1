"""Compile a CasADi Function to C (a leaf: nothing here knows about ARIS).

* :func:`compile_function` turns any ``casadi.Function`` into a compiled one: CasADi
  generates C (``casadi.CodeGenerator``), the system C compiler builds a shared library
  (``-O1 -fPIC -shared``), and ``casadi.external`` loads it.  Libraries are cached on disk
  (:func:`default_cache_dir`, beside the model cache of :mod:`aris_ctrl.numerics.cache`), keyed by
  the SHA-256 of the function's serialization (plus the CasADi version, the compiler and
  its flags), so a model variant is compiled once per machine.  A library is loaded only
  from an owner-only folder, only when its SHA-256 matches the one its build recorded, and
  processes compiling the same library at once take turns (one compiles, the others load;
  :mod:`aris_ctrl.numerics.secure`); one other users could write is refused with a
  :class:`~aris_ctrl.numerics.secure.CacheSecurityWarning` and rebuilt in a private
  folder.  Without a C
  compiler — or when compiling fails, or ``ARIS_CTRL_COMPILE=0`` — the interpreted function
  is returned with a warning: results are the same, only slower.
* :func:`compile_library` compiles several Functions into one library (one C file, one
  ``gcc``): a function the others call is generated once — e.g. an SX right-hand side
  inside MX wrappers — where a library per wrapper would hold a copy each.  Same cache,
  key (over every function's serialization), locking and checks.

The plant's compiled copies are built on this in :mod:`aris_ctrl.analysis.compiled`
(:func:`~aris_ctrl.analysis.compiled.guarded_rhs`,
:func:`~aris_ctrl.analysis.compiled.compiled_plant`) and
:func:`aris_ctrl.analysis.linearize.compiled_linearization`; the standalone C controller
is :func:`aris_ctrl.io.controller_c.export_controller_c`.

Derivatives of a compiled function
----------------------------------
CasADi asks an external function for its Jacobian whenever it sits inside an integrator
(CVODES builds the ODE Jacobian's *expression* at set-up even when, as with the
simulator's Adams/functional iteration, it never evaluates it).  ``jacobian=True`` generates
``f.jacobian()`` into the same library (exact derivatives, the field notes' recipe);
``jacobian=False`` compiles ``f`` alone and loads it with finite differences enabled, which
satisfies that request without generating code for a derivative nobody evaluates.  The
default ``"auto"`` includes the Jacobian when it is small (≤ :data:`JACOBIAN_AUTO_LIMIT`
instructions): for the eight-linkage plant's right-hand side it is ~0.17 M instructions
(~0.53 M with ``build_plant(formulation="expanded")``) and minutes of ``gcc``, against
seconds for the right-hand side alone.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import re
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

from ..files import write_text_atomic
from .cache import cache_dir
from .secure import entry_lock, refuse, trusted_root, unsafe_reason

__all__ = [
    "CompileWarning",
    "build_info",
    "cflags",
    "compile_enabled",
    "compile_function",
    "compile_libraries",
    "compile_library",
    "compiler",
    "default_cache_dir",
    "installed_compiler",
    "library_path",
]

#: Default compiler flags (the system compiler, position-independent shared library).
#: ``-O1``, not ``-O2``: CasADi's C is straight-line code already free of common
#: subexpressions, and on the plant's right-hand side ``-O2``'s further passes (scheduling,
#: GVN-PRE, inlining heuristics) bought no speed (5.7 vs 5.8 µs per evaluation) for ~40 %
#: more compile time (9.2 vs 6.6 s; ``-O0``: 1.9 s but twice as slow code);
#: ``benchmarks/run_all.py`` measures it.  ``$ARIS_CTRL_CFLAGS`` (space-separated) replaces
#: them, e.g. ``"-O3 -march=native -fPIC -shared"`` (~10 % faster code here, built for this
#: CPU only).
CFLAGS = ("-O1", "-fPIC", "-shared")


def cflags(flags=None) -> tuple:
    """``flags``, else ``$ARIS_CTRL_CFLAGS``, else :data:`CFLAGS`."""
    if flags is not None:
        return tuple(flags)
    env = os.environ.get("ARIS_CTRL_CFLAGS", "").split()
    return tuple(env) if env else CFLAGS
#: ``jacobian="auto"`` generates the Jacobian into the library up to this many instructions.
JACOBIAN_AUTO_LIMIT = 20_000


class CompileWarning(UserWarning):
    """Compiled code was wanted but the interpreted function is used instead."""


# --------------------------------------------------------------------------- environment
def default_cache_dir() -> Path:
    """Where compiled libraries live: ``codegen/`` in the cache folder
    (:func:`aris_ctrl.numerics.cache.cache_dir`: ``$ARIS_CTRL_CACHE`` or
    ``~/.cache/aris-ctrl``)."""
    return cache_dir().expanduser() / "codegen"


def compile_enabled() -> bool:
    """False when ``$ARIS_CTRL_COMPILE`` switches compiled code off (0, no, false, off)."""
    return os.environ.get("ARIS_CTRL_COMPILE", "1").strip().lower() not in (
        "0", "no", "false", "off")


def compiler() -> str | None:
    """The C compiler to use: ``$CC`` if set (and found), else ``cc``, ``gcc`` or ``clang``
    on the PATH; None when there is none (or ``ARIS_CTRL_COMPILE=0``)."""
    return installed_compiler() if compile_enabled() else None


def installed_compiler() -> str | None:
    """The C compiler :func:`compiler` would use, whether or not ``ARIS_CTRL_COMPILE``
    switches compiled code off (e.g. to tell "no compiler" from "switched off")."""
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc.split()[0])
    for name in ("cc", "gcc", "clang"):
        found = shutil.which(name)
        if found:
            return found
    return None


@functools.lru_cache(maxsize=8)
def _compiler_id(cc: str) -> str:
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
        return (out.stdout.splitlines() or [""])[0]
    except (OSError, subprocess.SubprocessError):
        return cc


def _key(f, cc: str, flags, jacobian: bool) -> str:
    """SHA-256 naming a library: the serialization of ``f`` (a Function, or a sequence of
    them for one library), the CasADi version, the compiler and its flags."""
    h = hashlib.sha256()
    for fi in ([f] if isinstance(f, ca.Function) else f):
        h.update(fi.serialize().encode())
    parts = [ca.__version__, _compiler_id(cc), " ".join(flags), str(jacobian)]
    if any("native" in fl for fl in flags):  # code for this CPU only: key on the CPU too
        parts.append(_cpu_id())
    for part in parts:
        h.update(b"\0" + part.encode())
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def _cpu_id() -> str:
    import platform

    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("model name", "flags")):
                return platform.machine() + line
    except OSError:
        pass
    return platform.machine() + platform.processor()


def _want_jacobian(f: ca.Function, jacobian) -> bool:
    if jacobian == "auto":
        try:
            # a Jacobian is never smaller than its function: skip building it for big ones
            return (f.n_instructions() <= JACOBIAN_AUTO_LIMIT
                    and f.jacobian().n_instructions() <= JACOBIAN_AUTO_LIMIT)
        except (RuntimeError, NotImplementedError):
            return False
    return bool(jacobian)


def library_path(f: ca.Function, cache_dir=None, *, jacobian="auto", flags=None) -> Path | None:
    """The shared library that :func:`compile_function` uses for ``f`` (None without a
    compiler); it exists once ``f`` has been compiled."""
    cc = compiler()
    if cc is None:
        return None
    jac = _want_jacobian(f, jacobian)
    key = _key(f, cc, cflags(flags), jac)
    return Path(cache_dir or default_cache_dir()) / f"{_c_name(f.name())}_{key[:20]}.so"


def _c_name(name: str) -> str:
    return re.sub(r"\W", "_", name)


# --------------------------------------------------------------------------- compile
def compile_function(f: ca.Function, cache_dir=None, *, jacobian="auto", flags=None,
                     verbose: bool = False) -> ca.Function:
    """A compiled version of ``f`` (same name, inputs, outputs and results to round-off).

    Parameters
    ----------
    f : casadi.Function
        Any function CasADi can generate C for (SX functions; MX functions without LAPACK
        or other plugin nodes).
    cache_dir : path, optional
        Library cache; :func:`default_cache_dir` by default.
    jacobian : bool or "auto"
        Generate ``f.jacobian()`` into the same library (exact derivatives).  Without it
        derivative requests are answered by finite differences (see the module docstring).
    flags : sequence of str, optional
        Compiler flags (default :func:`cflags`: ``$ARIS_CTRL_CFLAGS`` or ``-O1 -fPIC
        -shared``).
    verbose : bool
        Print the compile command and its time.

    Returns
    -------
    casadi.Function
        The external function; ``f`` itself (with a :class:`CompileWarning`) when there is
        no C compiler or the build fails.
    """
    if not isinstance(f, ca.Function):
        raise TypeError(f"compile_function needs a casadi.Function, got {type(f).__name__}")
    lib = _library([f], f.name(), cache_dir, flags, _want_jacobian(f, jacobian), verbose)
    return f if lib is None else _load(f, lib, _want_jacobian(f, jacobian))


def compile_library(functions, name: str, cache_dir=None, *, flags=None,
                    verbose: bool = False) -> dict | None:
    """Several Functions compiled into one shared library (one C file, one ``gcc``): a
    function that the others call — an SX function inside MX wrappers — is generated once
    and shared, where compiling each wrapper alone would copy it into every library.

    Parameters
    ----------
    functions : sequence of casadi.Function
        Distinct names; each is loaded from the library under its name.
    name : str
        The library's file name stem (the cache key is appended).
    cache_dir, flags, verbose
        As for :func:`compile_function`; derivatives are finite differences
        (``jacobian=False``).

    Returns
    -------
    dict or None
        Name → compiled (external) Function; None (with a :class:`CompileWarning`) when
        there is no C compiler or the build or a load fails.
    """
    return compile_libraries({name: functions}, cache_dir, flags=flags, verbose=verbose)


class LoadedLibraries(dict):
    """Function name → compiled Function (what :func:`compile_libraries` returns), with
    ``paths``: function name → the shared library it was loaded from (to link other C
    against, :func:`aris_ctrl.numerics.stepper.compile_run`)."""

    def __init__(self, functions: dict, *, paths: dict):
        super().__init__(functions)
        self.paths = dict(paths)


def compile_libraries(groups: dict, cache_dir=None, *, flags=None,
                      verbose: bool = False) -> dict | None:
    """:func:`compile_library` for several libraries at once (name → functions): the C is
    generated in turn, then one ``gcc`` per library runs concurrently (independent
    libraries use both cores of a two-core machine).

    Returns
    -------
    LoadedLibraries or None
        Function name → compiled Function, over every library (``.paths``: name → its
        library); None (with a :class:`CompileWarning`) when there is no compiler or a
        build or load fails.
    """
    groups = {name: list(fs) for name, fs in groups.items()}
    names = [f.name() for fs in groups.values() for f in fs]
    if len(set(names)) != len(names):
        raise ValueError(f"compile_libraries needs distinct function names, got {names}")
    libs = _libraries(groups, cache_dir, flags, False, verbose)
    if libs is None:
        return None
    out = {f.name(): _load(f, libs[name], False) for name, fs in groups.items() for f in fs}
    if any(out[f.name()] is f for fs in groups.values() for f in fs):
        return None
    return LoadedLibraries(out, paths={f.name(): libs[name] for name, fs in groups.items()
                                       for f in fs})


def _library(functions, name: str, cache_dir, flags, jac: bool, verbose: bool) -> Path | None:
    """The verified library of ``functions`` in the cache, built (under the entry's lock)
    when absent; None with a :class:`CompileWarning` when there is no compiler or the build
    fails."""
    libs = _libraries({name: functions}, cache_dir, flags, jac, verbose)
    return None if libs is None else libs[name]


def _libraries(groups: dict, cache_dir, flags, jac: bool, verbose: bool) -> dict | None:
    """:func:`_library` for several libraries (name → functions): the absent ones are
    generated in turn and compiled by concurrent ``gcc`` processes, under every entry's
    lock (taken in path order, so processes wanting overlapping sets cannot deadlock)."""
    names = ", ".join(groups)
    cc = compiler()
    if cc is None:
        warnings.warn(f"no C compiler (or ARIS_CTRL_COMPILE=0): using the interpreted "
                      f"{names!r}", CompileWarning, stacklevel=4)
        return None
    flags = cflags(flags)
    cache = trusted_root(cache_dir) if cache_dir else trusted_root(
        default_cache_dir().parent, default_cache_dir().name)
    libs = _library_paths(groups, cache, cc, flags, jac)
    todo = sorted((lib, name) for name, lib in libs.items() if not _verified(lib))
    if todo:
        try:
            with contextlib.ExitStack() as stack:
                for lib, _ in todo:
                    stack.enter_context(entry_lock(lib.with_suffix(".lock")))
                # not compiled meanwhile by another process:
                todo = [(groups[name], lib) for lib, name in todo if not _verified(lib)]
                _build_many(todo, cc, flags, jac, verbose)
        except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
            warnings.warn(f"compiling {names!r} failed ({exc}); using the interpreted "
                          f"function", CompileWarning, stacklevel=4)
            return None
    return libs


def _library_paths(groups: dict, cache: Path, cc: str, flags, jac: bool) -> dict:
    """Where each library of ``groups`` (name → functions) is, or is to be, built: in the
    trusted cache ``cache`` under its key, or in a private folder when the cache's entry
    could have been written by others (never loaded, never removed: rebuilt privately)."""
    libs = {}
    for name, functions in groups.items():
        lib = cache / f"{_c_name(name)}_{_key(functions, cc, flags, jac)[:20]}.so"
        reason = _refusal(lib, cache)
        if reason:
            lib = refuse(reason, f"the compiled library {lib}") / "codegen" / lib.name
        libs[name] = lib
    return libs


def _load(f: ca.Function, lib: Path, jac: bool) -> ca.Function:
    """``f`` from ``lib`` (finite differences for derivatives unless ``jac``); ``f`` itself
    with a warning when loading fails."""
    try:
        return ca.external(f.name(), str(lib), {} if jac else {"enable_fd": True})
    except RuntimeError as exc:
        warnings.warn(f"loading {lib} failed ({exc}); using the interpreted {f.name()!r}",
                      CompileWarning, stacklevel=3)
        return f


def _refusal(lib: Path, cache: Path) -> str | None:
    """Why ``lib`` or its build record must not be used (other users could write it)."""
    for p in (lib, lib.with_suffix(".json")):
        reason = unsafe_reason(p, cache)
        if reason:
            return reason
    return None


def _verified(lib: Path) -> bool:
    """True when ``lib`` exists and its SHA-256 is the one its build recorded."""
    try:
        meta = json.loads(lib.with_suffix(".json").read_text())
        return hashlib.sha256(lib.read_bytes()).hexdigest() == meta.get("sha256")
    except (OSError, ValueError, AttributeError):
        return False


def _build(functions, lib: Path, cc: str, flags, jac: bool, verbose: bool) -> None:
    """Generate C for ``functions`` (and their Jacobians) into one file and compile it to
    ``lib`` (atomically)."""
    _build_many([(functions, lib)], cc, flags, jac, verbose)


def _build_many(items, cc: str, flags, jac: bool, verbose: bool) -> None:
    """:func:`_build` for each ``(functions, lib)`` of ``items``: the C generated in turn
    (CasADi is not thread-safe), then one ``gcc`` per library, all running at once."""
    import time

    with contextlib.ExitStack() as stack:
        jobs = []
        for functions, lib in items:
            lib.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(stack.enter_context(
                tempfile.TemporaryDirectory(dir=lib.parent, prefix=".build-")))
            src = tmp / f"{lib.stem}.c"
            cg = ca.CodeGenerator(src.name, {"with_header": False})
            for f in functions:
                cg.add(f)
                if jac:
                    cg.add(f.jacobian())
            cg.generate(str(tmp) + os.sep)
            cmd = [cc, *flags, str(src), "-o", str(tmp / lib.name), "-lm"]
            jobs.append((functions, lib, src, cmd, time.perf_counter(), subprocess.Popen(
                cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)))
        failed = []
        for functions, lib, src, cmd, t0, proc in jobs:
            _, err = proc.communicate()
            seconds = time.perf_counter() - t0
            if proc.returncode != 0:
                failed.append(f"{' '.join(cmd)}: {err.strip()[:2000]}")
                continue
            names = ", ".join(f.name() for f in functions)
            if verbose:
                print(f"compiled {names} in {seconds:.1f} s: {' '.join(cmd)}")
            out = src.parent / lib.name
            meta = {"function": names, "instructions": _n_instructions(functions),
                    "with_jacobian": jac, "c_bytes": src.stat().st_size,
                    "compile_s": seconds, "command": cmd[:1] + list(flags),
                    "casadi": ca.__version__,
                    "sha256": hashlib.sha256(out.read_bytes()).hexdigest()}
            os.replace(out, lib)  # whole or not at all: a reader never sees half a library
            write_text_atomic(lib.with_suffix(".json"), json.dumps(meta, indent=1))
        if failed:
            raise RuntimeError("; ".join(failed))


def _n_instructions(functions) -> int | None:
    """Instructions of the functions' algorithms (an MX wrapper counts its calls, not the
    functions it calls)."""
    try:
        return int(sum(f.n_instructions() for f in functions))
    except (RuntimeError, NotImplementedError):
        return None


def build_info(f: ca.Function, cache_dir=None, *, jacobian="auto", flags=None) -> dict | None:
    """What the build of ``f``'s library recorded (instructions, C size, compile time), or
    None when it has not been built."""
    lib = library_path(f, cache_dir, jacobian=jacobian, flags=flags)
    meta = lib.with_suffix(".json") if lib is not None else None
    if meta is None or not meta.exists() or not lib.exists():
        return None
    return json.loads(meta.read_text())


# --------------------------------------------------------------------------- for other builders
def compiler_id(cc: str) -> str:
    """The first line of ``cc --version`` (what a library's cache key names the compiler by)."""
    return _compiler_id(cc)


def verified_library(lib) -> bool:
    """True when the library ``lib`` exists and its SHA-256 is the one its build recorded
    (``lib`` with the suffix ``.json``: the build record :func:`compile_function` writes)."""
    return _verified(Path(lib))


def library_refusal(lib, cache) -> str | None:
    """Why ``lib`` or its build record in the cache folder ``cache`` must not be used
    (other users could write them), or None."""
    return _refusal(Path(lib), Path(cache))
