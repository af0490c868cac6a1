"""aris-ctrl's Kane equations against an independent SymPy KanesMethod derivation.

One actuator (an unconstrained 6-DOF chain, where SymPy takes a few seconds); the nominal
model's first linkage with its umbilicals, random joint stiffness and damping, random coil
force, direct disturbance (both frames) and stator acceleration.  SymPy's independent
speeds are the linkage's joint rates u₁, aris-ctrl's the flotor twist u_s = J u₁, so

    M_sympy = Jᵀ M J,   f_sympy = Jᵀ (f − M J̇ u₁),   and both give the same u̇_s,

each to 1e-9 of the largest entry (the benchmark benchmarks/compare_sympy.py repeats this at
2, 4 and 8 actuators where SymPy finishes).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("sympy")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.sympy_model import build_sympy_model, evaluate_dag  # noqa: E402

TOL = 1e-9


@pytest.fixture(scope="module")
def one_linkage(nominal_model):
    from aris_ctrl.mechanics.plant import build_plant

    model = dataclasses.replace(nominal_model, linkages=nominal_model.linkages[:1])
    return model, build_plant(model), build_sympy_model(model)


def _random_case(rng, plant, d_frame):
    n = plant.n_act
    x = np.r_[rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.05, 0.05, 3), np.zeros(6)]
    q = np.array(plant.inverse(x)[0]).ravel()
    u_s = rng.normal(size=6) * [0.1, 0.1, 0.1, 0.05, 0.05, 0.05]
    p = np.r_[rng.normal(size=n + 12), rng.uniform(0.0, 2.0, 6 * n),
              rng.uniform(0.0, 0.5, 6 * n), 0.5 * rng.normal(size=3), d_frame]
    return q, u_s, p


def _split(plant, p):
    n = plant.n_act
    return (p[:n + 12], p[n + 12:7 * n + 12], p[7 * n + 12:13 * n + 12], p[-4:-1], p[-1],
            plant.nominal_physical())  # the sympy model has the model file's mass data


def test_sympy_model_is_unconstrained(one_linkage):
    _, plant, sym = one_linkage
    assert plant.info["n_constraints"] == 0 and len(sym.constraints) == 0
    assert sym.kane.mass_matrix.shape == (6, 6) and len(sym.kane.forcing) == 6


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_mass_matrix_forcing_and_accelerations_agree(one_linkage, seed):
    _, plant, sym = one_linkage
    rng = np.random.default_rng(seed)
    q, u_s, p = _random_case(rng, plant, float(seed % 2))
    M, f = (np.array(v) for v in plant.dynamics(q, u_s, *_split(plant, p)))
    f = f.ravel()
    r = sym.evaluate(q, u_s, p)
    J = r["J"]
    assert np.linalg.cond(J) < 1e4  # a regular configuration
    M_ref = J.T @ M @ J
    f_ref = J.T @ (f - M @ r["Jdot_u"])
    ud = np.linalg.solve(M, f)
    assert np.abs(r["M"] - M_ref).max() <= TOL * np.abs(M_ref).max()
    assert np.abs(r["f"] - f_ref).max() <= TOL * np.abs(f_ref).max()
    assert np.abs(r["udot_s"] - ud).max() <= TOL * np.abs(ud).max()
    assert np.abs(ud).max() > 1e-3  # the comparison is not between two zeros


def test_springs_alone_agree(one_linkage):
    """The joint springs' share of the forcing (with and without stiffness, the rack at
    rest, no other load that depends on k): SymPy's equal and opposite torque pairs give
    exactly −k q on its joint-rate speeds, and aris-ctrl's −k q mapped by Jᵀ the same."""
    _, plant, sym = one_linkage
    rng = np.random.default_rng(7)
    q, _, p = _random_case(rng, plant, 0.0)
    n = plant.n_act
    p[7 * n + 12:13 * n + 12] = 0.0  # no damping (at rest it would not act anyway)
    k = p[n + 12:7 * n + 12].copy()
    p0 = p.copy()
    p0[n + 12:7 * n + 12] = 0.0
    zero = np.zeros(6)
    r, r0 = sym.evaluate(q, zero, p), sym.evaluate(q, zero, p0)
    f = np.array(plant.dynamics(q, zero, *_split(plant, p))[1]).ravel()
    f0 = np.array(plant.dynamics(q, zero, *_split(plant, p0))[1]).ravel()
    springs_sym = r["f"] - r0["f"]
    springs_aris = r["J"].T @ (f - f0)
    assert np.abs(springs_sym + k * q).max() <= TOL * np.abs(k * q).max()
    assert np.abs(springs_aris - springs_sym).max() <= TOL * np.abs(springs_sym).max()


def test_dag_evaluator_matches_sympy():
    import sympy as sm

    a, b = sm.symbols("a b")
    e = sm.sin(a) * sm.cos(b) ** 2 + a ** sm.Rational(3, 2) / (1 + b) - sm.exp(-a * b)
    env = {a: 0.7, b: -0.3}
    assert abs(evaluate_dag([e], env)[0] - float(e.subs(env))) < 1e-14
