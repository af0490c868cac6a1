"""A step function and its loop compiled to one library (aris_ctrl.numerics.stepper)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from aris_ctrl.numerics import codegen
from aris_ctrl.numerics.stepper import compile_run

pytestmark = pytest.mark.skipif(codegen.installed_compiler() is None, reason="no C compiler")


@pytest.fixture(autouse=True)
def _compiling(monkeypatch):
    monkeypatch.delenv("ARIS_CTRL_COMPILE", raising=False)


def toy_step(cache):
    """A damped oscillator's explicit Euler step whose right-hand side is a compiled
    external (as the sampled loop's plant is): the run must link it, not compile it again.
    The step and the right-hand side's library."""
    x, q = ca.SX.sym("x", 2), ca.SX.sym("q", 2)
    rhs = ca.Function("stepper_toy_rhs", [x, q],
                      [ca.vertcat(x[1], -q[0] * x[0] - q[1] * ca.sin(x[1]))])
    rhs_c = codegen.compile_function(rhs, cache, jacobian=False)
    lib = codegen.library_path(rhs, cache, jacobian=False)
    z, u, p = ca.MX.sym("z", 2), ca.MX.sym("u"), ca.MX.sym("p", 3)
    z_next = z + p[0] * rhs_c(z, p[1:]) + ca.vertcat(0, u)
    step = ca.Function("stepper_toy", [z, u, p], [z_next, ca.vertcat(z[0] + z[1], u)])
    return step, lib


def _tamper(lib: Path) -> None:
    """Replace ``lib`` by a copy with its last byte flipped (a new file: the loaded one is
    mapped by this process and must not change under it)."""
    blob = bytearray(lib.read_bytes())
    blob[-1] ^= 0xFF
    tmp = lib.with_name(lib.name + ".tmp")
    tmp.write_bytes(bytes(blob))
    os.replace(tmp, lib)


def _reference(step, z0, U, p):
    """The same iteration by CasADi's own mapaccum (the virtual machine)."""
    F = step.mapaccum("ref", U.shape[1], [0], [0])
    Z, R = F(z0, U, np.tile(np.reshape(p, (-1, 1)), (1, U.shape[1])))
    return np.array(Z), np.array(R)


def test_compiled_run_equals_mapaccum_and_serves_any_parameters(tmp_path):
    step, lib = toy_step(tmp_path)
    run = compile_run(step, link=[lib], cache_dir=tmp_path)
    assert run is not None and run.built
    rng = np.random.default_rng(4)
    U = rng.normal(scale=0.1, size=(1, 300))
    z0 = np.array([0.3, -0.1])
    for p in ([0.01, 40.0, 0.5], [0.002, 900.0, 3.0]):  # two parameter vectors, one library
        Z, R = run(z0, U, p)
        Zr, Rr = _reference(step, z0, U, p)
        assert np.abs(Z).max() > 0.05
        np.testing.assert_allclose(Z, Zr, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(R, Rr, rtol=1e-14, atol=1e-15)
        np.testing.assert_array_equal(R[1], U[0])  # the record of each sample, in order
        Zc, Rc = run(z0, U, p, chunk=7)  # called 43 times, the state carried over
        np.testing.assert_array_equal(Zc, Z)
        np.testing.assert_array_equal(Rc, R)
    again = compile_run(step, link=[lib], cache_dir=tmp_path)
    assert again.library == run.library and not again.built
    with pytest.raises(ValueError, match="expected z0"):
        run(z0, U, [1.0, 2.0])


def test_a_second_process_loads_the_library_and_a_tampered_one_is_rebuilt(tmp_path):
    step, lib = toy_step(tmp_path)
    first = compile_run(step, link=[lib], cache_dir=tmp_path)
    mtime = first.library.stat().st_mtime_ns
    script = textwrap.dedent(f"""
        import sys
        import numpy as np
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from aris_ctrl.numerics.stepper import compile_run
        from test_stepper import toy_step
        step, lib = toy_step({str(tmp_path)!r})
        run = compile_run(step, link=[lib], cache_dir={str(tmp_path)!r})
        Z, _ = run([0.3, -0.1], np.zeros((1, 5)), [0.01, 40.0, 0.5])
        print(run.built, repr(float(Z[0, -1])))
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True).stdout.split()
    Z, _ = first([0.3, -0.1], np.zeros((1, 5)), [0.01, 40.0, 0.5])
    assert out == ["False", repr(float(Z[0, -1]))]
    assert first.library.stat().st_mtime_ns == mtime  # loaded, not compiled again
    _tamper(first.library)
    rebuilt = compile_run(step, link=[lib], cache_dir=tmp_path)
    assert rebuilt.built and codegen.verified_library(rebuilt.library)


def test_a_linked_library_that_fails_its_check_is_not_used(tmp_path):
    step, lib = toy_step(tmp_path)
    _tamper(lib)
    with pytest.warns(codegen.CompileWarning, match="SHA-256"):
        assert compile_run(step, link=[lib], cache_dir=tmp_path) is None


def test_the_step_must_be_z_u_p_to_z_r():
    z = ca.MX.sym("z", 2)
    bad = ca.Function("bad", [z, ca.MX.sym("u"), ca.MX.sym("p")], [z])
    with pytest.raises(ValueError, match="z_next"):
        compile_run(bad)
