"""Chunked ``mapaccum`` runs (``aris_ctrl.numerics.chunked``) against a plain loop."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from aris_ctrl.numerics.chunked import run_chunked


def _step():
    """A two-state discrete system with an input and two records (a measurement and the
    input it saw): z⁺ = A z + B u, records C z and u."""
    A = np.array([[0.9, 0.1], [-0.2, 0.95]])
    B = np.array([[0.0], [0.1]])
    z, u = ca.SX.sym("z", 2), ca.SX.sym("u")
    return A, B, ca.Function("lin", [z, u], [ca.mtimes(A, z) + B * u,
                                             ca.vertcat(z[0] + 2 * z[1], ca.sin(z[0])), u])


@pytest.mark.parametrize("chunk", [1, 7, 50, 1000])
def test_chunks_equal_a_plain_loop(chunk):
    A, B, step = _step()
    M = 123
    u = np.random.default_rng(3).normal(size=(1, M))
    Z, (y, uu) = run_chunked(step, [1.0, -0.5], [u], chunk=chunk)
    z = np.array([1.0, -0.5])
    for k in range(M):
        assert y[0, k] == pytest.approx(z[0] + 2 * z[1], rel=1e-15, abs=1e-15)
        assert y[1, k] == pytest.approx(np.sin(z[0]), rel=1e-15, abs=1e-15)
        z = A @ z + B[:, 0] * u[0, k]
        assert np.abs(Z[:, k] - z).max() <= 1e-14
    assert np.array_equal(uu, u)


def test_bad_inputs():
    _, _, step = _step()
    with pytest.raises(ValueError, match="per-sample inputs"):
        run_chunked(step, [0.0, 0.0], [])
    with pytest.raises(ValueError, match="chunk"):
        run_chunked(step, [0.0, 0.0], [np.zeros((1, 3))], chunk=0)
