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
    "compiler",
    "default_cache_dir",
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
    if not compile_enabled():
        return None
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


def _key(f: ca.Function, cc: str, flags, jacobian: bool) -> str:
    h = hashlib.sha256()
    h.update(f.serialize().encode())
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
    cc = compiler()
    if cc is None:
        warnings.warn(f"no C compiler (or ARIS_CTRL_COMPILE=0): using the interpreted "
                      f"{f.name()!r}", CompileWarning, stacklevel=2)
        return f
    flags = cflags(flags)
    jac = _want_jacobian(f, jacobian)
    cache = trusted_root(cache_dir) if cache_dir else trusted_root(
        default_cache_dir().parent, default_cache_dir().name)
    name = f.name()
    lib = cache / f"{_c_name(name)}_{_key(f, cc, flags, jac)[:20]}.so"
    reason = _refusal(lib, cache)
    if reason:  # never loaded, never removed (it may not be ours): rebuilt privately
        cache = refuse(reason, f"the compiled library {lib}") / "codegen"
        lib = cache / lib.name
    if not _verified(lib):
        try:
            with entry_lock(lib.with_suffix(".lock")):
                if not _verified(lib):  # not compiled meanwhile by another process
                    _build(f, lib, cc, flags, jac, verbose)
        except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
            warnings.warn(f"compiling {name!r} failed ({exc}); using the interpreted "
                          f"function", CompileWarning, stacklevel=2)
            return f
    opts = {} if jac else {"enable_fd": True}
    try:
        return ca.external(name, str(lib), opts)
    except RuntimeError as exc:
        warnings.warn(f"loading {lib} failed ({exc}); using the interpreted {name!r}",
                      CompileWarning, stacklevel=2)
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


def _build(f, lib: Path, cc: str, flags, jac: bool, verbose: bool) -> None:
    """Generate C for ``f`` (and its Jacobian) and compile it to ``lib`` (atomically)."""
    import time

    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=lib.parent, prefix=".build-") as tmp:
        src = f"{lib.stem}.c"
        cg = ca.CodeGenerator(src, {"with_header": False})
        cg.add(f)
        if jac:
            cg.add(f.jacobian())
        cg.generate(tmp + os.sep)
        out = Path(tmp) / lib.name
        cmd = [cc, *flags, str(Path(tmp) / src), "-o", str(out), "-lm"]
        t0 = time.perf_counter()
        res = subprocess.run(cmd, capture_output=True, text=True)
        seconds = time.perf_counter() - t0
        if res.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: {res.stderr.strip()[:2000]}")
        if verbose:
            print(f"compiled {f.name()} in {seconds:.1f} s: {' '.join(cmd)}")
        meta = {"function": f.name(), "instructions": _n_instructions(f),
                "with_jacobian": jac, "c_bytes": (Path(tmp) / src).stat().st_size,
                "compile_s": seconds, "command": cmd[:1] + list(flags),
                "casadi": ca.__version__,
                "sha256": hashlib.sha256(out.read_bytes()).hexdigest()}
        os.replace(out, lib)  # whole or not at all: a reader never sees half a library
        write_text_atomic(lib.with_suffix(".json"), json.dumps(meta, indent=1))


def _n_instructions(f: ca.Function) -> int | None:
    try:
        return int(f.n_instructions())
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
