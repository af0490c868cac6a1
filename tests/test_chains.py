"""The chain-by-chain reduced equations (``build_plant(formulation="chains")``, the default)
against the expanded Kane graph (``formulation="expanded"``): the same equations, so the
right-hand side, the outputs and Kane's M and f agree to round-off at random states, inputs
and parameters — with the link masses, without them (reduced mass), and for one linkage."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from aris_ctrl.mechanics.chains import ldl_solve
from aris_ctrl.mechanics.plant import OUTPUT_NAMES, build_plant

RNG = np.random.default_rng(16)
TOL = 1e-12


def _random_arguments(plant, n):
    """n random states in the rattle space, inputs, joint stiffness/damping, disturbance
    points and frames, and physical parameters (flotor mass and inertia, umbilicals; the
    nominal ones scaled by 0.5–2, the inertia's products by ±5 slug·ft²) (columns)."""
    na = plant.n_act
    X = np.vstack([RNG.uniform(-0.04, 0.04, (3, n)), RNG.uniform(-0.03, 0.03, (3, n)),
                   RNG.uniform(-0.3, 0.3, (3, n)), RNG.uniform(-0.2, 0.2, (3, n))])
    W = RNG.normal(size=(na + 12, n))
    K = RNG.uniform(0.0, 3.0, (6 * na, n))
    C = RNG.uniform(0.0, 0.5, (6 * na, n))
    RD = RNG.normal(scale=0.5, size=(3, n))
    DF = RNG.integers(0, 2, (1, n)).astype(float)
    PH = plant.nominal_physical()[:, None] * RNG.uniform(0.5, 2.0, (7 + 2 * plant.n_umbilicals,
                                                                   n))
    PH[4:7] = RNG.uniform(-5.0, 5.0, (3, n))
    return X, W, K, C, RD, DF, PH


def _rel(a, b, axis=None):
    """Largest |a − b| relative to the largest |a| (per column with axis=0)."""
    a, b = np.asarray(a), np.asarray(b)
    return np.abs(a - b).max(axis=axis) / np.abs(a).max(axis=axis)


@pytest.fixture(scope="module")
def nominal_pair(nominal_model, nominal_plant):
    return build_plant(nominal_model, formulation="expanded"), nominal_plant


def test_default_formulation_is_chains(nominal_plant):
    assert nominal_plant.info["formulation"] == "chains"
    with pytest.raises(ValueError, match="formulation"):
        build_plant(nominal_plant.model, formulation="dense")


def test_rhs_and_outputs_agree_with_expanded(nominal_pair):
    """200 random states: ẋ to 1e-12 relative (per state), every output to 1e-12 relative
    (the chain-closure residual, round-off in both, to 1e-12 ft)."""
    expanded, chains = nominal_pair
    n = 200
    args = _random_arguments(chains, n)
    a = np.array(expanded.rhs.map(n)(*args))
    b = np.array(chains.rhs.map(n)(*args))
    assert np.all(np.isfinite(b))
    assert _rel(a, b, axis=0).max() <= TOL
    oa = expanded.outputs.map(n)(*args)
    ob = chains.outputs.map(n)(*args)
    for name, u, v in zip(OUTPUT_NAMES, oa, ob, strict=True):
        if name == "closure":
            assert np.abs(np.array(u)).max() <= TOL and np.abs(np.array(v)).max() <= TOL
        elif np.abs(np.array(u)).max() > 0:
            assert _rel(u, v) <= TOL, name


def test_kane_M_and_f_agree_with_expanded(nominal_pair):
    """``dynamics(q, u_s, …)`` on the constraint manifold (angles from the inverse
    kinematics): M and f to 1e-12 relative; M symmetric positive definite."""
    expanded, chains = nominal_pair
    n = 50
    X, W, K, C, RD, DF, PH = _random_arguments(chains, n)
    q = np.array(chains.inverse.map(n)(X)[0])
    Ma, fa = (np.array(v) for v in expanded.dynamics.map(n)(q, X[6:], W, K, C, RD, DF, PH))
    Mb, fb = (np.array(v) for v in chains.dynamics.map(n)(q, X[6:], W, K, C, RD, DF, PH))
    assert _rel(Ma, Mb) <= TOL and _rel(fa, fb) <= TOL
    for j in range(n):
        Mj = Mb[:, 6 * j:6 * j + 6]
        assert np.abs(Mj - Mj.T).max() <= 1e-14 * np.abs(Mj).max()
        assert np.linalg.eigvalsh(Mj).min() > 0


@pytest.mark.parametrize("which", ["reduced_mass", "single"])
def test_variants_agree_with_expanded(which, nominal_model, single_model, reduced_plant,
                                      single_plant):
    """Link masses zero (the chains then carry no inertia) and one linkage (no
    constraints; ``dynamics`` at arbitrary angles, off any manifold)."""
    model, chains = ((nominal_model.reduced_mass(), reduced_plant) if which == "reduced_mass"
                     else (single_model, single_plant))
    expanded = build_plant(model, formulation="expanded")
    n = 40
    args = _random_arguments(chains, n)
    a = np.array(expanded.rhs.map(n)(*args))
    b = np.array(chains.rhs.map(n)(*args))
    assert _rel(a, b, axis=0).max() <= TOL
    if which == "single":
        X, W, K, C, RD, DF, PH = args
        q = RNG.uniform(-0.3, 0.3, (6, n))
        Ma, fa = (np.array(v) for v in expanded.dynamics.map(n)(q, X[6:], W, K, C, RD, DF, PH))
        Mb, fb = (np.array(v) for v in chains.dynamics.map(n)(q, X[6:], W, K, C, RD, DF, PH))
        assert _rel(Ma, Mb) <= TOL and _rel(fa, fb) <= TOL


def test_ldl_solve_against_numpy():
    """The symmetric solve used by the chains right-hand side, on a random SPD matrix with
    several right-hand sides, against numpy.linalg.solve."""
    A = RNG.normal(size=(6, 6))
    M = A @ A.T + 6 * np.eye(6)
    B = RNG.normal(size=(6, 3))
    Ms, Bs = ca.SX.sym("M", 6, 6), ca.SX.sym("B", 6, 3)
    X = np.array(ca.Function("s", [Ms, Bs], [ldl_solve(Ms, Bs)])(M, B))
    assert np.abs(X - np.linalg.solve(M, B)).max() <= 1e-13 * np.abs(X).max()
