"""Compiled C code: the plant's right-hand side and linearization compiled with CasADi's code
generator equal the interpreted functions to 1e-12; the exported controller, compiled with a
tiny main, reproduces numpy's x[k+1] = A x + B y, u = C x + D y over 100 steps to 1e-12."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from aris_ctrl.analysis import compiled
from aris_ctrl.analysis.linearize import compiled_linearization, linearization_function
from aris_ctrl.io.controller_c import export_controller_c
from aris_ctrl.mechanics.plant import OUTPUT_NAMES
from aris_ctrl.numerics import codegen

pytestmark = pytest.mark.skipif(codegen.installed_compiler() is None, reason="no C compiler")

RNG = np.random.default_rng(8)


@pytest.fixture(autouse=True)
def _compile_on(monkeypatch):
    """These tests are about compiled code: on even where the suite turns it off for speed
    (ARIS_CTRL_COMPILE=0), and with the default flags."""
    monkeypatch.delenv("ARIS_CTRL_COMPILE", raising=False)
    monkeypatch.delenv("ARIS_CTRL_CFLAGS", raising=False)


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("codegen_cache")


def _random_states(n, scale=0.02):
    """Small poses and twists, well inside the linkages' workspace."""
    return np.vstack([RNG.uniform(-scale, scale, (6, n)),
                      RNG.uniform(-5 * scale, 5 * scale, (6, n))])


def _params(plant):
    k, c, rd, df, phys = plant.default_parameters()
    return np.concatenate([RNG.uniform(0.5, 2.0, k.shape), RNG.uniform(0.0, 0.1, c.shape),
                           rd, [df], phys * RNG.uniform(0.8, 1.2, phys.shape)])


@pytest.fixture(scope="session")
def sim_rhs(single_plant, cache_dir):
    """The one-linkage guarded right-hand side, interpreted and compiled."""
    with pytest.MonkeyPatch.context() as mp:  # session scope: before the autouse fixture
        mp.delenv("ARIS_CTRL_COMPILE", raising=False)
        mp.delenv("ARIS_CTRL_CFLAGS", raising=False)
        f = compiled.guarded_rhs(single_plant, cache_dir, compile=False)
        fc = compiled.guarded_rhs(single_plant, cache_dir)
    return f, fc


def test_compiled_rhs_equals_interpreted(single_plant, sim_rhs):
    f, fc = sim_rhs
    assert fc.class_name() == "External" and f.class_name() == "SXFunction"
    n = 50
    X = _random_states(n)
    W = RNG.normal(size=(single_plant.n_act + 12, n))
    P = np.tile(_params(single_plant)[:, None], (1, n))
    a = np.array(f.map(n)(X, W, P, 0.025))
    b = np.array(fc.map(n)(X, W, P, 0.025))
    assert np.abs(a).max() > 1e-3  # a real test: the dynamics are not trivially zero
    assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(a).max())
    # and it is the plant's own rhs, with the guard open
    ref = np.array(single_plant.rhs(X[:, 0], W[:, 0], *single_plant.split_parameters(P[:, 0])))
    assert np.abs(ref.ravel() - b[:, 0]).max() <= 1e-12 * max(1.0, np.abs(ref).max())


def test_guard_freezes_at_the_floor(single_plant, sim_rhs):
    """ẋ = 0 once the transmission is at or below tau_floor (here: every state)."""
    _, fc = sim_rhs
    x = _random_states(1).ravel()
    out = np.array(fc(x, np.ones(single_plant.n_act + 12), _params(single_plant), 2.0))
    assert np.all(out == 0)


def test_compiled_rhs_in_cvodes(single_plant, sim_rhs):
    """Inside a CVODES integrator (as the simulator uses it, Adams + functional iteration,
    finite differences only satisfying the set-up's Jacobian request): same trajectory."""
    opts = {"abstol": 1e-12, "reltol": 1e-10, "linear_multistep_method": "adams",
            "nonlinear_solver_iteration": "functional"}
    p = _params(single_plant)
    w = np.r_[0.0, 1.0, np.zeros(11)]
    x0 = np.r_[0.01, -0.01, 0.0, 0.0, 0.01, 0.0, np.zeros(6)]
    out = []
    for fun in sim_rhs:
        x = ca.MX.sym("x", 12)
        F = ca.integrator("I", "cvodes", {"x": x, "ode": fun(x, w, p, 0.025)}, 0.0,
                          [0.5, 1.0], opts)
        out.append(np.array(F(x0=x0)["xf"]))
    assert np.abs(out[0] - x0[:, None]).max() > 1e-3
    assert np.abs(out[0] - out[1]).max() <= 1e-12


def test_compiled_plant_in_the_simulator(single_plant, cache_dir):
    """The drop-in copy with compiled ``rhs`` and ``inverse`` gives the simulator the same
    trajectory as the interpreted plant."""
    from aris_ctrl.analysis.simulate import Signal, simulate

    cp = compiled.compiled_plant(single_plant, cache_dir)
    assert cp is not single_plant
    assert all(getattr(cp, n).class_name() == "External" for n in ("rhs", "inverse", "outputs"))
    assert compiled.compiled_plant(single_plant, cache_dir) is cp  # one copy per plant
    assert compiled.compiled_plant(cp, cache_dir) is cp
    grid = np.linspace(0.0, 1.0, 21)
    inputs = {"fd_x": Signal.constant(1.0), "f_act1": Signal.sine(0.5, 3.0)}
    a = simulate(single_plant, grid, inputs)
    b = simulate(cp, grid, inputs)
    assert len(a.t) == len(b.t) == len(grid) and np.abs(a.x).max() > 1e-4
    for name in ("x", "q", "energy", "closure", "transmission"):
        va, vb = getattr(a, name), getattr(b, name)
        assert np.abs(va - vb).max() <= 1e-12 * max(1.0, np.abs(va).max()), name


def test_one_library_holds_the_rhs_once_and_equals_the_separate_libraries(single_plant,
                                                                           cache_dir):
    """``layout="library"`` (the default): rhs, the simulator's guarded rhs and outputs
    from one library in which the right-hand side's C appears once (the kinematic functions
    in a second, compiled at the same time); every result equals the
    interpreted plant's and the one-library-per-Function layout's (``"separate"``, the
    earlier one), and the libraries' C is smaller than the separate libraries' together."""
    lib = compiled.compiled_plant(single_plant, cache_dir)
    sep = compiled.compiled_plant(single_plant, cache_dir, layout="separate")
    assert lib is not sep and lib.info["_guarded_rhs"].class_name() == "External"
    assert "_guarded_rhs" not in sep.info
    n = 40
    X, W = _random_states(n), RNG.normal(size=(single_plant.n_act + 12, n))
    P = _params(single_plant)
    args = [X, W, *(np.tile(np.asarray(a, float).reshape(-1, 1), (1, n))
                    for a in single_plant.split_parameters(P))]
    for name in ("rhs", "outputs", "inverse"):
        ref = getattr(single_plant, name).map(n)(*(args if name != "inverse" else args[:1]))
        ref = ref if isinstance(ref, (list, tuple)) else [ref]
        for plant in (lib, sep):
            got = getattr(plant, name).map(n)(*(args if name != "inverse" else args[:1]))
            got = got if isinstance(got, (list, tuple)) else [got]
            for a, b in zip(ref, got, strict=True):
                a, b = np.array(a), np.array(b)
                assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(a).max()), name
    g = compiled.guarded_rhs(single_plant, compile=False)
    for floor in (0.025, 2.0):  # open, and frozen (ẋ = 0) at every state
        a = np.array(g.map(n)(X, W, np.tile(P[:, None], (1, n)), floor))
        b = np.array(lib.info["_guarded_rhs"].map(n)(X, W, np.tile(P[:, None], (1, n)), floor))
        assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(a).max())
        assert floor < 1 or np.all(b == 0)
    ref = dict(zip(OUTPUT_NAMES, single_plant.outputs.map(n)(*args), strict=True))
    Pn = np.tile(P[:, None], (1, n))
    for f in (compiled.sim_outputs(single_plant), lib.info["_sim_outputs"]):
        for name, v in zip(compiled.SIM_OUTPUTS, f.map(n)(X, W, Pn), strict=True):
            a, b = np.array(ref[name]), np.array(v)
            assert a.shape == b.shape and np.abs(a - b).max() <= 1e-12 * max(
                1.0, np.abs(a).max()), name
    assert (compiled.sim_outputs(single_plant).n_instructions()
            < 0.8 * single_plant.outputs.n_instructions())
    libs = sorted(Path(cache_dir).glob("aris_plant_*.json"))
    assert [p.name.split("_")[2] for p in libs] == ["1", "kin"]  # the plant's two libraries
    c_lib = sum(json.loads(p.read_text())["c_bytes"] for p in libs)
    compiled.guarded_rhs(single_plant, cache_dir)  # what the separate layout compiles too
    c_sep = {f.name(): codegen.build_info(f, cache_dir, jacobian=False)["c_bytes"]
             for f in (single_plant.rhs, single_plant.inverse, single_plant.outputs, g)}
    print(f"C: one library {c_lib} B, separate {c_sep}")
    # the separate libraries hold the right-hand side three times (rhs, guarded, outputs),
    # the one library once (plus the simulator's outputs, about half an rhs here)
    assert c_lib < sum(c_sep.values()) - c_sep[single_plant.rhs.name()]


def test_compile_library_refuses_duplicate_names(cache_dir):
    x = ca.SX.sym("x")
    f = ca.Function("same", [x], [x])
    with pytest.raises(ValueError, match="distinct"):
        codegen.compile_library([f, f], "dup", cache_dir)


def test_compiled_plant_keeps_the_physical_parameters(single_plant, cache_dir):
    """A plant of ``with_physical`` gets its parent's compiled Functions (no new library)
    with its own default parameters, and the simulator follows them: twice the flotor's
    mass, half the displacement under a constant force at the mass centre (to the linkage's
    1.5 % share of the mass)."""
    from aris_ctrl.analysis.simulate import Signal, simulate

    cp = compiled.compiled_plant(single_plant, cache_dir)
    heavy = single_plant.with_physical(flotor_mass=2.0 * single_plant.model.flotor.mass)
    ch = compiled.compiled_plant(heavy, cache_dir)
    assert ch.rhs is cp.rhs and ch.rhs.class_name() == "External"
    assert ch.physical is heavy.physical and cp.physical is None
    assert compiled.compiled_plant(single_plant, cache_dir) is cp  # the parent's copy intact
    grid = np.linspace(0.0, 1.0, 21)
    inputs = {"fd_x": Signal.constant(1.0)}
    a, b = simulate(heavy, grid, inputs), simulate(ch, grid, inputs)
    assert np.abs(a.x - b.x).max() <= 1e-12 * np.abs(a.x).max()
    light = simulate(cp, grid, inputs)
    assert b.x[-1, 0] / light.x[-1, 0] == pytest.approx(0.5, abs=0.01)


def test_cache_reuses_the_library(single_plant, cache_dir):
    f = compiled.guarded_rhs(single_plant, compile=False)
    lib = codegen.library_path(f, cache_dir, jacobian=False)
    assert lib.exists()  # built by the fixture
    info = codegen.build_info(f, cache_dir, jacobian=False)
    assert info["instructions"] == f.n_instructions() and info["compile_s"] > 0
    mtime = lib.stat().st_mtime_ns
    fc = codegen.compile_function(f, cache_dir, jacobian=False)
    assert lib.stat().st_mtime_ns == mtime and fc.class_name() == "External"
    # a different function gets a different library
    x = ca.SX.sym("x", 2)
    g = ca.Function("aris_sim_rhs_1", [x], [ca.sin(x)])
    assert codegen.library_path(g, cache_dir, jacobian=False) != lib


def test_flags_from_the_environment(monkeypatch, cache_dir):
    x = ca.SX.sym("x")
    f = ca.Function("flag_probe", [x], [x * x])
    monkeypatch.delenv("ARIS_CTRL_CFLAGS", raising=False)
    default = codegen.library_path(f, cache_dir)
    assert codegen.cflags() == codegen.CFLAGS
    monkeypatch.setenv("ARIS_CTRL_CFLAGS", "-O0 -fPIC -shared")
    assert codegen.cflags() == ("-O0", "-fPIC", "-shared")
    assert codegen.library_path(f, cache_dir) != default  # a library per set of flags
    fc = codegen.compile_function(f, cache_dir)
    assert codegen.build_info(f, cache_dir)["command"][1:] == ["-O0", "-fPIC", "-shared"]
    assert float(fc(3.0)) == 9.0


def test_exact_jacobian_in_the_same_library(cache_dir):
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p")
    f = ca.Function("small", [x, p], [ca.vertcat(ca.sin(x[0]) * x[1], x[2] ** 3 * p,
                                                 ca.exp(x[0] * x[2]))], ["x", "p"], ["y"])
    fc = codegen.compile_function(f, cache_dir, jacobian=True)
    assert fc.class_name() == "External"
    xv, pv = np.array([0.3, -1.2, 0.7]), 2.5
    assert np.abs(np.array(fc(xv, pv)) - np.array(f(xv, pv))).max() <= 1e-15
    xs = ca.MX.sym("x", 3)
    Jc = ca.Function("Jc", [xs], [ca.jacobian(fc(xs, pv), xs)])
    J = ca.Function("J", [xs], [ca.jacobian(f(xs, pv), xs)])
    assert np.abs(np.array(Jc(xv)) - np.array(J(xv))).max() <= 1e-14  # exact, not FD


@pytest.mark.skipif(os.environ.get("ARIS_CTRL_SLOW_TESTS") != "1",
                    reason="the linearization's C (~0.24 M instructions for one linkage) takes "
                           "~30 s to compile even at -O0; set ARIS_CTRL_SLOW_TESTS=1")
def test_compiled_linearization(single_plant, cache_dir):
    F = linearization_function(single_plant, False)
    Fc = compiled_linearization(single_plant, cache_dir=cache_dir,
                                        flags=("-O0", "-fPIC", "-shared"))
    assert Fc.class_name() == "External"
    x = _random_states(1).ravel()
    w = RNG.normal(size=single_plant.n_act + 12)
    p = _params(single_plant)
    for a, b in zip(F(x, w, p), Fc(x, w, p), strict=True):
        a, b = np.array(a), np.array(b)
        assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(a).max())


def test_fallback_without_compiler(monkeypatch, cache_dir):
    monkeypatch.setenv("ARIS_CTRL_COMPILE", "0")
    x = ca.SX.sym("x")
    f = ca.Function("fallback_probe", [x], [2 * x])
    with pytest.warns(codegen.CompileWarning, match="interpreted"):
        g = codegen.compile_function(f, cache_dir)
    assert g is f


def test_build_failure_falls_back(monkeypatch, cache_dir, tmp_path):
    fake = tmp_path / "cc"
    fake.write_text("#!/bin/sh\necho 'no such compiler' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    x = ca.SX.sym("x")
    f = ca.Function("broken_probe", [x], [3 * x])
    with pytest.warns(codegen.CompileWarning, match="failed"):
        g = codegen.compile_function(f, cache_dir)
    assert g is f


def test_libraries_compiled_at_once(monkeypatch, tmp_path):
    """``compile_libraries``: both gcc processes run at the same time (a compiler that
    waits for the other's start file proves it), each library is recorded and loads; when
    one build fails, nothing half-built is left and the interpreted functions stay."""
    real = codegen.compiler()
    sync = tmp_path / "sync"
    sync.mkdir()
    cc = tmp_path / "cc"
    cc.write_text(f"""#!/bin/sh
[ "$1" = "--version" ] && exec "{real}" "$@"
touch "{sync}/$$"
n=0
while [ "$(ls "{sync}" | wc -l)" -lt 2 ] && [ $n -lt 300 ]; do sleep 0.1; n=$((n+1)); done
[ $n -lt 300 ] || exit 3
exec "{real}" "$@"
""")
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    x = ca.SX.sym("x")
    a, b = ca.Function("lib_a", [x], [2 * x]), ca.Function("lib_b", [x], [ca.sin(x)])
    out = codegen.compile_libraries({"first": [a], "second": [b]}, tmp_path / "cache")
    assert out is not None and float(out["lib_a"](1.5)) == 3.0
    assert float(out["lib_b"](0.5)) == pytest.approx(np.sin(0.5), abs=1e-15)
    assert len(list((tmp_path / "cache").glob("*.so"))) == 2
    assert len(list(sync.iterdir())) == 2  # two compilers, each saw the other start
    bad = tmp_path / "bad"
    bad.write_text("#!/bin/sh\nexit 1\n")
    bad.chmod(0o755)
    monkeypatch.setenv("CC", str(bad))
    c = ca.Function("lib_c", [x], [3 * x])
    with pytest.warns(codegen.CompileWarning, match="failed"):
        assert codegen.compile_libraries({"third": [c], "fourth": [a]},
                                         tmp_path / "cache2") is None
    assert not list((tmp_path / "cache2").glob("*.so"))
    assert not [q for q in (tmp_path / "cache2").iterdir() if q.name.startswith(".build")]


# --------------------------------------------------------------------------- controller
MAIN = r"""
#include <stdio.h>
#include "{name}.h"
int main(void)
{{
    double y[{ny}], u[{nu}];
    int k, j;
    for (k = 0; k < {steps}; ++k) {{
        for (j = 0; j < {ny}; ++j)
            if (scanf("%lf", &y[j]) != 1) return 2;
        {name}_step(y, u);
        for (j = 0; j < {nu}; ++j) printf("%.17g ", u[j]);
        printf("\n");
    }}
    return 0;
}}
"""


def _run_controller(tmp_path, Ad, Bd, Cd, Dd, Y, name):
    src = export_controller_c(Ad, Bd, Cd, Dd, tmp_path / f"{name}.c", name, dt=1e-3)
    nu, ny = np.atleast_2d(Dd).shape
    main = tmp_path / "main.c"
    main.write_text(MAIN.format(name=name, ny=ny, nu=nu, steps=len(Y)))
    exe = tmp_path / "ctrl"
    cc = codegen.compiler()
    subprocess.run([cc, "-std=c89", "-pedantic", "-Wall", "-Werror", "-O2", str(main),
                    str(src), "-o", str(exe)], check=True, cwd=tmp_path)
    stdin = "\n".join(" ".join(repr(float(v)) for v in y) for y in Y)
    out = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, check=True)
    return np.array([[float(v) for v in line.split()] for line in out.stdout.splitlines()])


def test_exported_controller_matches_numpy(tmp_path):
    nx, ny, nu = 7, 5, 8
    A = RNG.normal(size=(nx, nx))
    A *= 0.95 / max(abs(np.linalg.eigvals(A)))  # stable, so 100 steps stay O(1)
    B, C, D = RNG.normal(size=(nx, ny)), RNG.normal(size=(nu, nx)), RNG.normal(size=(nu, ny))
    Y = RNG.normal(size=(100, ny))
    U_c = _run_controller(tmp_path, A, B, C, D, Y, "hil_ctrl")
    x = np.zeros(nx)
    U = []
    for y in Y:
        U.append(C @ x + D @ y)
        x = A @ x + B @ y
    U = np.array(U)
    assert U_c.shape == U.shape
    assert np.abs(U_c - U).max() <= 1e-12 * max(1.0, np.abs(U).max())


def test_exported_static_gain(tmp_path):
    D = RNG.normal(size=(3, 2))
    Y = RNG.normal(size=(10, 2))
    U_c = _run_controller(tmp_path, np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((3, 0)), D,
                          Y, "gain")
    assert np.abs(U_c - Y @ D.T).max() <= 1e-14


def test_export_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="identifier"):
        export_controller_c(np.eye(1), [[1.0]], [[1.0]], [[0.0]], tmp_path / "a.c",
                                    "2bad")
    with pytest.raises(ValueError, match="non-finite"):
        export_controller_c(np.eye(1) * np.nan, [[1.0]], [[1.0]], [[0.0]],
                                    tmp_path / "a.c", "ok")
    with pytest.raises(ValueError):
        export_controller_c(np.eye(2), np.ones((3, 1)), np.ones((1, 2)), [[0.0]],
                                    tmp_path / "a.c", "ok")
    assert not (tmp_path / "a.c").exists()


def test_no_warning_when_compiled(single_plant, cache_dir):
    """With a compiler the compiled path is silent (a cached library, no CompileWarning)."""
    assert shutil.which(codegen.compiler())
    with warnings.catch_warnings():
        warnings.simplefilter("error", codegen.CompileWarning)
        codegen.compile_function(compiled.guarded_rhs(single_plant, compile=False), cache_dir,
                                 jacobian=False)
