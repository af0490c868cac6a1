"""A discrete-time step function and the loop over its samples, compiled to one C library.

CasADi's ``mapaccum`` runs a step function sample after sample, but in its MX virtual
machine, and it takes every non-accumulated input once per sample: parameters shared by
all samples (a controller's matrices, say) would be copied into every column.
:func:`compile_run` generates C for the step (``casadi.CodeGenerator``) and appends a loop
of its own, ``<name>_run``, that calls the step ``count`` times, carrying the state and
passing the same parameter vector to every call; the library is loaded with ``ctypes`` and
called once per run — no Python and no virtual machine between two samples.

The step may call compiled Functions (``casadi.external`` of libraries built by
:func:`aris_ctrl.numerics.codegen.compile_function`): CasADi's C then calls their symbols,
and the new library is linked against those libraries (by path), so their C is compiled
once, not again into every step.

Libraries are cached beside :func:`~aris_ctrl.numerics.codegen.compile_function`'s
(:func:`~aris_ctrl.numerics.codegen.default_cache_dir`), keyed by the SHA-256 of the
generated C, the compiler and its flags and the SHA-256 of every linked library: what the
step computes and what it links, nothing else — its parameters are inputs, so one library
serves every parameter vector of the same length.  The same guarantees as there: loaded
only from an owner-only folder and only when the library's SHA-256 (and those of the
libraries it links) match what its build recorded; processes building the same library at
once take turns.  A leaf module: nothing here knows ARIS.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import subprocess
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ..files import write_text_atomic
from .codegen import (
    CompileWarning,
    cflags,
    compiler,
    compiler_id,
    default_cache_dir,
    library_refusal,
    verified_library,
)
from .secure import entry_lock, refuse, trusted_root

__all__ = ["CompiledRun", "compile_run"]

#: Changes whenever the appended loop's C changes (part of every key).
_DRIVER_VERSION = "1"

_DRIVER = r"""
/* ---- appended by aris_ctrl.numerics.stepper: the loop over the samples ---- */
#include <stdlib.h>

/* Z[:, k] = STEP(Z[:, k-1] (z0 for k = 0), U[:, k], p); R[:, k] its record.
   Column-major: column k of U starts at U + k*NU.  Returns 0, or k + 1 when the
   step failed at sample k, or -1 when memory ran out. */
CASADI_SYMBOL_EXPORT int @RUN@(const casadi_real* z0, const casadi_real* U,
                               const casadi_real* p, long long count,
                               casadi_real* Z, casadi_real* R) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  const casadi_real** arg;
  casadi_real** res;
  casadi_int* iw;
  casadi_real* w;
  const casadi_real* z = z0;
  long long k;
  int flag = 0, mem;
  if (@STEP@_work(&sz_arg, &sz_res, &sz_iw, &sz_w)) return -1;
  if (sz_arg < 3) sz_arg = 3;
  if (sz_res < 2) sz_res = 2;
  arg = (const casadi_real**) malloc(sz_arg * sizeof(casadi_real*));
  res = (casadi_real**) malloc(sz_res * sizeof(casadi_real*));
  iw = (casadi_int*) malloc((sz_iw > 0 ? sz_iw : 1) * sizeof(casadi_int));
  w = (casadi_real*) malloc((sz_w > 0 ? sz_w : 1) * sizeof(casadi_real));
  if (!arg || !res || !iw || !w) { free(arg); free(res); free(iw); free(w); return -1; }
  @STEP@_incref();
  mem = @STEP@_checkout();
  for (k = 0; k < count; ++k) {
    arg[0] = z;
    arg[1] = U + k * @NU@;
    arg[2] = p;
    res[0] = Z + k * @NZ@;
    res[1] = R + k * @NR@;
    if (@STEP@(arg, res, iw, w, mem)) { flag = (int) (k + 1); break; }
    z = Z + k * @NZ@;
  }
  @STEP@_release(mem);
  @STEP@_decref();
  free(arg); free(res); free(iw); free(w);
  return flag;
}
"""


@dataclass
class CompiledRun:
    """A compiled run of a step function (see :func:`compile_run`).

    Call as ``Z, R = run(z0, U, p)``: ``z0`` (nz,), ``U`` (nu, M) — one column per sample,
    ``p`` (np,) — shared by every sample; ``Z`` (nz, M) the states after each step,
    ``R`` (nr, M) the step's record of each sample (at the state before the step).
    """

    library: Path
    nz: int
    nu: int
    np_: int
    nr: int
    built: bool  # this process compiled the library (False: loaded from the cache)
    compile_s: float | None
    _fn: object = field(repr=False, default=None)

    def __call__(self, z0, U, p, *, chunk: int = 10_000) -> tuple[np.ndarray, np.ndarray]:
        """The run; the C loop is called for at most ``chunk`` samples at a time, so that
        Python's signal handlers (an interrupt) run between calls."""
        z0 = np.ascontiguousarray(np.asarray(z0, float).ravel())
        p = np.ascontiguousarray(np.asarray(p, float).ravel())
        U = np.atleast_2d(np.asarray(U, float))
        if z0.shape != (self.nz,) or p.shape != (self.np_,) or U.shape[0] != self.nu:
            raise ValueError(f"{self.library.name}: expected z0 ({self.nz},), U ({self.nu}, M) "
                             f"and p ({self.np_},); got {z0.shape}, {U.shape} and {p.shape}")
        M = U.shape[1]
        Uc = np.ascontiguousarray(U.T)  # row k = sample k: column-major (nu, M)
        Z = np.empty((M, self.nz))
        R = np.empty((M, self.nr))
        z = z0
        for s in range(0, M, max(int(chunk), 1)):
            m = min(M - s, max(int(chunk), 1))
            flag = self._fn(z.ctypes.data, Uc[s:].ctypes.data, p.ctypes.data, m,
                            Z[s:].ctypes.data, R[s:].ctypes.data)
            if flag != 0:
                where = "out of memory" if flag < 0 else f"at sample {s + flag - 1}"
                raise RuntimeError(f"{self.library.name}: the step failed ({where})")
            z = np.ascontiguousarray(Z[s + m - 1])
        return Z.T, R.T


def _dense_column(f: ca.Function, io: str, i: int) -> int:
    sp = f.sparsity_in(i) if io == "in" else f.sparsity_out(i)
    if not (sp.is_dense() and sp.size2() == 1):
        raise ValueError(f"{f.name()}: {io}put {i} must be a dense column, got "
                         f"{sp.size1()}×{sp.size2()} ({sp.nnz()} non-zeros)")
    return sp.size1()


def compile_run(step: ca.Function, *, link=(), cache_dir=None, flags=None,
                verbose: bool = False) -> CompiledRun | None:
    """Compile ``step`` and a loop over its samples into one library.

    Parameters
    ----------
    step : casadi.Function
        ``(z[nz], u[nu], p[np]) → (z_next[nz], r[nr])``, every input and output a dense
        column: the state, the sample's inputs, the parameters every sample shares; the
        next state and a record of the sample.  Any Function CasADi generates C for; calls
        of ``casadi.external`` Functions stay calls, resolved in ``link``.
    link : sequence of path
        Shared libraries holding the external Functions ``step`` calls (built by
        :func:`~aris_ctrl.numerics.codegen.compile_function`: each must pass its SHA-256
        check, now and at every load).
    cache_dir : path, optional
        Library cache (default :func:`~aris_ctrl.numerics.codegen.default_cache_dir`).
    flags : sequence of str, optional
        Compiler flags (default :func:`~aris_ctrl.numerics.codegen.cflags`).
    verbose : bool
        Print the compile command and its time.

    Returns
    -------
    CompiledRun or None
        None (with a :class:`~aris_ctrl.numerics.codegen.CompileWarning` when something
        failed) when there is no C compiler, a linked library is not verified, or the build
        or the load fails: the caller runs its interpreted path.
    """
    shape = f"{step.name()} must be (z, u, p) → (z_next, r) with z_next like z"
    if step.n_in() != 3 or step.n_out() != 2:
        raise ValueError(shape)
    nz, nu, np_ = (_dense_column(step, "in", i) for i in range(3))
    nz_out, nr = (_dense_column(step, "out", i) for i in range(2))
    if nz_out != nz:
        raise ValueError(shape)
    cc = compiler()
    if cc is None:
        return None
    link = [Path(p).resolve() for p in link]
    for lib in link:
        if library_refusal(lib, lib.parent) or not verified_library(lib):
            warnings.warn(f"{lib} is missing, fails its SHA-256 check or is writable by "
                          f"others: {step.name()} not compiled", CompileWarning, stacklevel=2)
            return None
    flags = cflags(flags)
    name = step.name()
    with tempfile.TemporaryDirectory(prefix="aris-run-") as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(step)
        cg.generate(tmp + os.sep)
        source = (Path(tmp) / f"{name}.c").read_text()
    run_name = f"{name}_run"
    source += (_DRIVER.replace("@RUN@", run_name).replace("@STEP@", name)
               .replace("@NU@", str(nu)).replace("@NZ@", str(nz)).replace("@NR@", str(nr)))
    h = hashlib.sha256(source.encode())
    for part in [ca.__version__, compiler_id(cc), " ".join(flags), _DRIVER_VERSION,
                 *(json.loads(lib.with_suffix(".json").read_text())["sha256"] for lib in link)]:
        h.update(b"\0" + part.encode())
    key = h.hexdigest()
    cache = trusted_root(cache_dir) if cache_dir else trusted_root(
        default_cache_dir().parent, default_cache_dir().name)
    lib = cache / f"{name}_run_{key[:20]}.so"
    reason = library_refusal(lib, cache)
    if reason:
        cache = refuse(reason, f"the compiled library {lib}") / "codegen"
        lib = cache / lib.name
    built, seconds = False, None
    try:
        if not _usable(lib, link):
            with entry_lock(lib.with_suffix(".lock")):
                if not _usable(lib, link):
                    seconds = _build(source, name, lib, cc, flags, link, verbose)
                    built = True
        if seconds is None:
            seconds = json.loads(lib.with_suffix(".json").read_text()).get("compile_s")
        fn = getattr(ctypes.CDLL(str(lib)), run_name)
    except (OSError, RuntimeError, ValueError, subprocess.SubprocessError) as exc:
        warnings.warn(f"compiling or loading {name!r} with its loop failed ({exc}); using the "
                      f"interpreted step", CompileWarning, stacklevel=2)
        return None
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_longlong,
                   ctypes.c_void_p, ctypes.c_void_p]
    return CompiledRun(library=lib, nz=nz, nu=nu, np_=np_, nr=nr, built=built,
                       compile_s=seconds, _fn=fn)


def _usable(lib: Path, link) -> bool:
    """``lib`` passes its SHA-256 check and was linked against the libraries ``link`` as
    they are now (their SHA-256 as its build recorded them)."""
    if not verified_library(lib):
        return False
    try:
        meta = json.loads(lib.with_suffix(".json").read_text())
        now = [json.loads(p.with_suffix(".json").read_text())["sha256"] for p in link]
    except (OSError, ValueError, KeyError):
        return False
    return meta.get("linked") == [[str(p), s] for p, s in zip(link, now, strict=True)]


def _build(source: str, name: str, lib: Path, cc: str, flags, link, verbose: bool) -> float:
    """Compile ``source`` to ``lib`` (atomically) and write its build record; the time."""
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=lib.parent, prefix=".build-") as tmp:
        src = Path(tmp) / f"{lib.stem}.c"
        src.write_text(source)
        out = Path(tmp) / lib.name
        # linked by path: the library records each dependency's absolute path; no
        # undefined symbol may be left for load time
        cmd = [cc, *flags, str(src), "-o", str(out), *map(str, link), "-lm",
               "-Wl,--no-undefined"]
        t0 = time.perf_counter()
        res = subprocess.run(cmd, capture_output=True, text=True)
        seconds = time.perf_counter() - t0
        if res.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: {res.stderr.strip()[:2000]}")
        if verbose:
            print(f"compiled {name} and its loop in {seconds:.1f} s: {' '.join(cmd)}")
        linked = [[str(p), json.loads(p.with_suffix(".json").read_text())["sha256"]]
                  for p in link]
        meta = {"function": name, "c_bytes": len(source.encode()), "compile_s": seconds,
                "command": cmd[:1] + list(flags), "casadi": ca.__version__, "linked": linked,
                "sha256": hashlib.sha256(out.read_bytes()).hexdigest()}
        os.replace(out, lib)
        write_text_atomic(lib.with_suffix(".json"), json.dumps(meta, indent=1))
    return seconds
