"""Compiled C code for the plant and the controller.

Two jobs:

* :func:`compile_function` turns any ``casadi.Function`` into a compiled one: CasADi
  generates C (``casadi.CodeGenerator``), the system C compiler builds a shared library
  (``-O2 -fPIC -shared``), and ``casadi.external`` loads it.  Libraries are cached on disk
  (:func:`default_cache_dir`, beside the model cache of :mod:`aris_ctrl.numerics.cache`), keyed by
  the SHA-256 of the function's serialization (plus the CasADi version, the compiler and
  its flags), so a model variant is compiled once per machine.  Without a C
  compiler — or when compiling fails, or ``ARIS_CTRL_COMPILE=0`` — the interpreted function
  is returned with a warning: results are the same, only slower.
* :func:`export_controller_c` writes a discrete-time controller ``x⁺ = A x + B y,
  u = C x + D y`` as a standalone C file (no CasADi, no allocation, no libm) for
  hardware-in-the-loop use.

For the simulator, :func:`guarded_rhs` fuses the plant's right-hand side and its
full-extension guard into one function and compiles it; :func:`compiled_plant` is a
drop-in copy of a plant with ``rhs`` and ``inverse`` compiled; :func:`compiled_linearization`
compiles the linearization ``(x, w, p) → (A, B, C, D, ẋ)``.

Derivatives of a compiled function
----------------------------------
CasADi asks an external function for its Jacobian whenever it sits inside an integrator
(CVODES builds the ODE Jacobian's *expression* at set-up even when, as with the
simulator's Adams/functional iteration, it never evaluates it).  ``jacobian=True`` generates
``f.jacobian()`` into the same library (exact derivatives, the field notes' recipe);
``jacobian=False`` compiles ``f`` alone and loads it with finite differences enabled, which
satisfies that request without generating code for a derivative nobody evaluates.  The
default ``"auto"`` includes the Jacobian when it is small (≤ :data:`JACOBIAN_AUTO_LIMIT`
instructions): for the eight-linkage plant it is ~0.5 M instructions, 15 MB of C and many
minutes of ``gcc -O2``, against ~40 s for the right-hand side alone.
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
import numpy as np

__all__ = [
    "CompileWarning",
    "build_info",
    "cflags",
    "compile_function",
    "compiled_linearization",
    "compiled_plant",
    "compiler",
    "default_cache_dir",
    "export_controller_c",
    "guarded_rhs",
    "library_path",
]

#: Default compiler flags (the system compiler, position-independent shared library);
#: ``$ARIS_CTRL_CFLAGS`` (space-separated) replaces them, e.g. ``"-O3 -march=native -fPIC
#: -shared"`` (~30 % faster code here, built for this CPU only).
CFLAGS = ("-O2", "-fPIC", "-shared")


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
    """Where compiled libraries live: ``codegen/`` in the model cache folder
    (:func:`aris_ctrl.numerics.cache.cache_dir`: ``$ARIS_CTRL_CACHE`` or ``~/.cache/aris-ctrl``)."""
    return Path(os.environ.get("ARIS_CTRL_CACHE", Path.home() / ".cache" / "aris-ctrl")
                ).expanduser() / "codegen"


def compiler() -> str | None:
    """The C compiler to use: ``$CC`` if set (and found), else ``cc``, ``gcc`` or ``clang``
    on the PATH; None when there is none (or ``ARIS_CTRL_COMPILE=0``)."""
    if os.environ.get("ARIS_CTRL_COMPILE", "1").strip().lower() in ("0", "no", "false", "off"):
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
        Compiler flags (default :func:`cflags`: ``$ARIS_CTRL_CFLAGS`` or ``-O2 -fPIC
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
    cache = Path(cache_dir or default_cache_dir())
    name = f.name()
    lib = cache / f"{_c_name(name)}_{_key(f, cc, flags, jac)[:20]}.so"
    if not lib.exists():
        try:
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
                "casadi": ca.__version__}
        _write_whole(lib.with_suffix(".json"), json.dumps(meta, indent=1))
        os.replace(out, lib)  # whole or not at all: a reader never sees half a library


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


# --------------------------------------------------------------------------- the plant
def _plant_cache(plant) -> dict:
    return plant.info.setdefault("_codegen", {})


def guarded_rhs(plant, cache_dir=None, *, compile: bool = True,
                flags=None) -> ca.Function:
    """The simulator's ODE right-hand side as one (compiled) function.

    ``(x[12], w[n+12], p[12n+4], tau_floor) → ẋ[12]``: the plant's ``rhs`` with ``p`` packed
    as ``[k (6n), c (6n), r_d (3), d_frame]`` (as ``aris_ctrl.analysis.linearize.OperatingPoint``),
    frozen (ẋ = 0) when some linkage's transmission |cos Q2 cos Q3| is at or below
    ``tau_floor`` — the guard that keeps an integrator from stepping through a singular
    pose.  The right-hand side and the guard share one inverse-kinematics pass.

    Built once per plant (kept in ``plant.info``); compiled with :func:`compile_function`
    unless ``compile`` is false, falling back to the interpreted function (with a
    :class:`CompileWarning`).
    """
    cache = _plant_cache(plant)
    if "guarded_rhs_sx" not in cache:
        n = plant.n_act
        x = ca.SX.sym("x", 12)
        w = ca.SX.sym("w", n + 12)
        p = ca.SX.sym("p", 12 * n + 4)
        floor = ca.SX.sym("tau_floor")
        xdot = plant.rhs(x, w, p[:6 * n], p[6 * n:12 * n], p[12 * n:12 * n + 3],
                         p[12 * n + 3])
        tau = ca.mmin(ca.fabs(plant.inverse(x)[2]))
        out = ca.if_else(tau > floor, xdot, ca.SX.zeros(12))
        cache["guarded_rhs_sx"] = ca.Function(
            f"aris_sim_rhs_{n}", [x, w, p, floor], [out], ["x", "w", "p", "tau_floor"],
            ["xdot"], {"cse": True})
    f = cache["guarded_rhs_sx"]
    if not compile:
        return f
    key = ("guarded_rhs", str(cache_dir), cflags(flags))
    if key not in cache:
        fc = compile_function(f, cache_dir, jacobian=False, flags=flags)
        if fc is f and compiler() is None:
            return f  # no compiler (yet): ask again next time, it costs nothing
        cache[key] = fc  # compiled, or a build that failed: not retried for this plant
    return cache[key]


def compiled_plant(plant, cache_dir=None, *, flags=None,
                   functions=("rhs", "inverse", "outputs")):
    """A copy of ``plant`` whose ``rhs``, ``inverse`` and ``outputs`` are compiled: a drop-in
    for :func:`aris_ctrl.analysis.simulate.simulate`, the closed-loop validation and anything else
    that calls them (inside CasADi graphs or from Python).

    The copy is made once per plant (kept in ``plant.info``; calling this again returns the
    same copy, so integrators cached in *its* ``info`` are reused) and has its own ``info``
    (integrators built for the interpreted plant are not shared).  Without a C compiler the
    plant itself is returned (with a :class:`CompileWarning`).

    Derivatives of the compiled functions are finite differences (``jacobian=False``): fine
    for CVODES' Adams/functional iteration (which evaluates none) and for a Newton
    iteration's Jacobian, not for an exact linearization (use
    :func:`aris_ctrl.analysis.linearize.linearize` on the interpreted plant, or
    :func:`compiled_linearization`).
    """
    import dataclasses

    if plant.info.get("compiled"):
        return plant
    if os.environ.get("ARIS_CTRL_COMPILE", "1").strip().lower() in ("0", "no", "false", "off"):
        return plant  # compiled code switched off on purpose: no warning
    cache = _plant_cache(plant)
    key = ("compiled_plant", str(cache_dir), cflags(flags), tuple(functions))
    if key in cache:
        return cache[key]
    new = {}
    for name in functions:
        f = getattr(plant, name)
        fc = compile_function(f, cache_dir, jacobian=False, flags=flags)
        if fc is f:
            if compiler() is None:
                return plant  # no compiler: the interpreted plant, asked again next time
            continue  # this one failed to build (warned): keep it interpreted
        new[name] = fc
    info = {k: v for k, v in plant.info.items() if not k.startswith("_")}
    info["compiled"] = tuple(new)
    copy = dataclasses.replace(plant, **new, info=info)
    cache[key] = copy
    return copy


def compiled_linearization(plant, all_angles: bool = False, cache_dir=None,
                           flags=None) -> ca.Function:
    """The linearization ``(x, w, p) → (A, B, C, D, ẋ)`` of
    :mod:`aris_ctrl.analysis.linearize`, compiled (its own derivatives are not generated).

    The eight-linkage Jacobian is large (~0.5 M instructions): the first compile takes
    minutes; the library is then reused from the cache."""
    from ..analysis.linearize import _jacobian_function

    cache = _plant_cache(plant)
    key = ("linearization", bool(all_angles), str(cache_dir), cflags(flags))
    if key not in cache:
        cache[key] = compile_function(_jacobian_function(plant, all_angles), cache_dir,
                                      jacobian=False, flags=flags)
    return cache[key]


# --------------------------------------------------------------------------- controller
_C_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_C_KEYWORDS = {"auto", "break", "case", "char", "const", "continue", "default", "do",
               "double", "else", "enum", "extern", "float", "for", "goto", "if", "inline",
               "int", "long", "register", "restrict", "return", "short", "signed", "sizeof",
               "static", "struct", "switch", "typedef", "union", "unsigned", "void",
               "volatile", "while"}


def _c_array(name: str, M: np.ndarray) -> str:
    if M.size == 0:
        return f"/* {name}: empty */\n"
    rows = []
    for r in M:
        rows.append("    {" + ", ".join(repr(float(v)) for v in r) + "}")
    return (f"static const double {name}[{M.shape[0]}][{M.shape[1]}] = {{\n"
            + ",\n".join(rows) + "\n};\n")


def export_controller_c(Ad, Bd, Cd, Dd, path, name: str = "aris_controller", *,
                        dt: float | None = None, header: bool = True) -> Path:
    """Write a discrete-time controller as a standalone C file.

    The controller is ``x[k+1] = Ad x[k] + Bd y[k]``, ``u[k] = Cd x[k] + Dd y[k]`` (y: the
    measurements it reads, u: the commands it writes).  The file defines::

        void NAME_step(const double *y, double *u);   /* one sample: u from y, then x⁺ */
        void NAME_reset(void);                        /* x = 0 */
        void NAME_set_state(const double *x);
        void NAME_get_state(double *x);
        void NAME_step_r(NAME_state *s, const double *y, double *u);  /* re-entrant */

    with the state in a static ``NAME_state`` struct (``double x[NAME_NX]``), the matrices
    as ``static const double`` arrays printed to 17 significant digits (exact round trip)
    and sizes as ``NAME_NX``, ``NAME_NY``, ``NAME_NU``.  It needs only a C89 compiler: no
    allocation, no library calls.

    Parameters
    ----------
    Ad, Bd, Cd, Dd : array_like
        (nx × nx), (nx × ny), (nu × nx), (nu × ny); nx may be 0 (a static gain).
    path : path
        The ``.c`` file to write (written whole: a temporary file, then renamed).
    name : str
        C identifier prefix.
    dt : float, optional
        Sample time, s (recorded as ``NAME_DT``).
    header : bool
        Also write ``NAME.h`` (the declarations) beside ``path``.

    Returns
    -------
    pathlib.Path
        The C file.
    """
    if not _C_IDENT.match(name) or name in _C_KEYWORDS:
        raise ValueError(f"{name!r} is not a valid C identifier")
    Dd = np.atleast_2d(np.asarray(Dd, dtype=float))
    nu, ny = Dd.shape
    Ad = np.asarray(Ad, dtype=float)
    Ad = np.zeros((0, 0)) if Ad.size == 0 else np.atleast_2d(Ad)
    nx = Ad.shape[0]
    Bd = np.asarray(Bd, dtype=float).reshape(nx, ny)
    Cd = np.asarray(Cd, dtype=float).reshape(nu, nx)
    if Ad.shape != (nx, nx):
        raise ValueError(f"Ad must be square, got {Ad.shape}")
    for label, M in (("Ad", Ad), ("Bd", Bd), ("Cd", Cd), ("Dd", Dd)):
        if not np.all(np.isfinite(M)):
            raise ValueError(f"{label} has non-finite entries")
    if nu == 0 or ny == 0:
        raise ValueError("the controller needs at least one input and one output")
    path = Path(path)
    N = name
    U = name.upper()
    decl = (f"#define {U}_NX {nx}\n#define {U}_NY {ny}\n#define {U}_NU {nu}\n"
            + (f"#define {U}_DT {float(dt)!r}\n" if dt is not None else "")
            + f"typedef struct {{ double x[{max(nx, 1)}]; }} {N}_state;\n"
            f"void {N}_step(const double *y, double *u);\n"
            f"void {N}_step_r({N}_state *s, const double *y, double *u);\n"
            f"void {N}_reset(void);\n"
            f"void {N}_set_state(const double *x);\n"
            f"void {N}_get_state(double *x);\n")
    body = [f"/* {N}: discrete-time controller generated by aris_ctrl.numerics.codegen."
            f"export_controller_c\n *   x[k+1] = A x[k] + B y[k],  u[k] = C x[k] + D y[k]\n"
            f" * nx = {nx} states, ny = {ny} measurements (y), nu = {nu} commands (u)"
            + (f", sample time {float(dt)!r} s" if dt is not None else "") + ".\n */\n",
            decl, "\n",
            _c_array(f"{N}_A", Ad), _c_array(f"{N}_B", Bd), _c_array(f"{N}_C", Cd),
            _c_array(f"{N}_D", Dd), "\n",
            f"static {N}_state {N}_mem;\n\n",
            f"void {N}_step_r({N}_state *s, const double *y, double *u)\n{{\n",
            "    int i, j;\n    double acc;\n"]
    if nx:
        body.append(f"    double xn[{nx}];\n")
    body.append(f"    for (i = 0; i < {nu}; ++i) {{\n        acc = 0.0;\n")
    if nx:
        body.append(f"        for (j = 0; j < {nx}; ++j) acc += {N}_C[i][j] * s->x[j];\n")
    body.append(f"        for (j = 0; j < {ny}; ++j) acc += {N}_D[i][j] * y[j];\n"
                f"        u[i] = acc;\n    }}\n")
    if nx:
        body.append(f"    for (i = 0; i < {nx}; ++i) {{\n        acc = 0.0;\n"
                    f"        for (j = 0; j < {nx}; ++j) acc += {N}_A[i][j] * s->x[j];\n"
                    f"        for (j = 0; j < {ny}; ++j) acc += {N}_B[i][j] * y[j];\n"
                    f"        xn[i] = acc;\n    }}\n"
                    f"    for (i = 0; i < {nx}; ++i) s->x[i] = xn[i];\n")
    else:
        body.append("    (void)s;\n")
    body.append("}\n\n")
    body.append(f"void {N}_step(const double *y, double *u) {{ {N}_step_r(&{N}_mem, y, u); }}\n"
                f"void {N}_reset(void)\n{{\n    int i;\n"
                f"    for (i = 0; i < {max(nx, 1)}; ++i) {N}_mem.x[i] = 0.0;\n}}\n"
                f"void {N}_set_state(const double *x)\n{{\n    int i;\n"
                f"    for (i = 0; i < {nx}; ++i) {N}_mem.x[i] = x[i];\n}}\n"
                f"void {N}_get_state(double *x)\n{{\n    int i;\n"
                f"    for (i = 0; i < {nx}; ++i) x[i] = {N}_mem.x[i];\n}}\n")
    _write_whole(path, "".join(body))
    if header:
        guard = f"{U}_H"
        _write_whole(path.with_name(f"{N}.h"),
                     f"/* {N}: declarations (aris_ctrl.numerics.codegen.export_controller_c) */\n"
                     f"#ifndef {guard}\n#define {guard}\n{decl}#endif\n")
    return path


def _write_whole(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
