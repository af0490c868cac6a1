"""The flotor's mass and inertia and every umbilical's stiffness and damping as inputs of the
plant's Functions (the ``phys`` part of the packed parameter vector, issue 13 item 3).

* Against the derivation that baked them into the graph as numbers
  (``tests/data/plant_reference.npz``, written by ``tests/data/make_plant_reference.py`` on
  the commit before this change): the nominal plant at the nominal parameters, and at a
  perturbed parameter vector against the plant then *rebuilt* from the correspondingly
  perturbed model — right-hand side, every output, Kane's M and f, the kinetic energy and
  the exact linearization at random states.
* Closed forms: the flotor's share of the mass matrix is ``blockdiag(m I, I_F)`` in the
  plant's speeds, so a change of mass and inertia changes M by exactly that at any pose;
  the umbilicals' generalized force in a pure translation ``r`` at rest is ``−ΣK r`` and at
  home with a velocity ``v`` ``−ΣC v``, so it changes linearly with each one's K and C.
* Energy: undamped, with a perturbed mass, inertia and umbilical stiffness, the outputs'
  energy (which uses ``phys`` too) is conserved by the right-hand side's motion.
* The packing (``parameters``, ``parameter_slices``, ``with_physical``), the cache key (one
  entry for every member of an uncertainty set) and ``perturb`` (the member's plant is the
  nominal plant at the member's ``phys``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from aris_ctrl.analysis.linearize import linearization_function
from aris_ctrl.analysis.simulate import initial_state, simulate
from aris_ctrl.mechanics.plant import OUTPUT_NAMES, inertia_matrix, physical_vector
from aris_ctrl.mechanics.plant_cache import model_key
from aris_ctrl.model.data import RigidBodyData

REF = Path(__file__).parent / "data" / "plant_reference.npz"
RNG = np.random.default_rng(1313)


@pytest.fixture(scope="module")
def ref():
    with np.load(REF) as z:
        return dict(z)


def _perturbed_model(model, ref):
    """The model the reference's "perturbed" numbers were computed for."""
    fl = RigidBodyData(model.flotor.mass * float(ref["mass_scale"]), ref["inertia"])
    umbs = tuple(dataclasses.replace(u, stiffness=u.stiffness * ks, damping=u.damping * cs)
                 for u, ks, cs in zip(model.umbilicals, ref["k_scale"], ref["c_scale"],
                                      strict=True))
    return dataclasses.replace(model, flotor=fl, umbilicals=umbs)


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)


@pytest.mark.parametrize("tag", ["nominal", "perturbed"])
def test_reproduces_the_baked_in_derivation(nominal_plant, nominal_model, ref, tag):
    """``phys`` at the nominal values reproduces the old plant; at the perturbed values it
    reproduces the old plant rebuilt from the perturbed model: rhs, outputs, M, f, T and the
    linearization at random states, to 1e-13 relative (found bit-for-bit here)."""
    plant = nominal_plant
    if tag == "perturbed":
        plant = plant.with_physical(physical_vector(_perturbed_model(nominal_model, ref)))
    phys = plant.default_parameters()[4]
    if tag == "nominal":
        assert np.array_equal(phys, plant.nominal_physical())
    X, W, K, C, RD, DF = (ref[k] for k in ("X", "W", "K", "C", "RD", "DF"))
    n = X.shape[1]
    PH = np.tile(phys[:, None], (1, n))
    assert _rel(plant.rhs.map(n)(X, W, K, C, RD, DF, PH), ref[f"{tag}_rhs"]) <= 1e-13
    outs = plant.outputs.map(n)(X, W, K, C, RD, DF, PH)
    for name, v in zip(OUTPUT_NAMES, outs, strict=True):
        want = ref[f"{tag}_out_{name}"]
        if name == "closure":  # round-off of the chains' closure itself
            assert np.abs(np.array(v) - want).max() <= 1e-13
        else:
            assert _rel(v, want) <= 1e-13, name
    q = np.array(plant.inverse.map(n)(X)[0])
    M, f = plant.dynamics.map(n)(q, X[6:], W, K, C, RD, DF, PH)
    assert _rel(M, ref[f"{tag}_M"]) <= 1e-13 and _rel(f, ref[f"{tag}_f"]) <= 1e-13
    T = [float(plant.kinetic_energy(q[:, j], X[6:, j], phys)) for j in range(n)]
    assert _rel(T, ref[f"{tag}_T"]) <= 1e-13
    L = linearization_function(plant, False)
    for j in range(2):
        P = plant.parameters(K[:, j], C[:, j], RD[:, j],
                             "stator" if DF[0, j] == 1.0 else "flotor")
        for name, v in zip("ABCD", L(X[:, j], W[:, j], P)[:4], strict=True):
            want = ref[f"{tag}_lin{j}_{name}"]
            assert _rel(v, want) <= 1e-12, (name, j)


def test_the_perturbation_changes_the_plant(ref):
    """The reference's two parameter sets give different right-hand sides (else the test
    above could not tell them apart)."""
    assert _rel(ref["perturbed_rhs"], ref["nominal_rhs"]) > 1e-3
    assert _rel(ref["perturbed_lin0_A"], ref["nominal_lin0_A"]) > 1e-3


def test_flotor_mass_matrix_changes_by_its_own_share(nominal_plant):
    """M(phys₂) − M(phys₁) = blockdiag((m₂ − m₁) I₃, I₂ − I₁) at random poses (speeds:
    v in H axes, ω in F axes), to 1e-12 relative; nothing else in M moves."""
    p1 = nominal_plant.nominal_physical()
    p2 = p1.copy()
    p2[0] *= 1.37
    p2[1:7] = [80.0, 140.0, 190.0, 4.0, -3.0, 2.5]
    X = np.vstack([RNG.uniform(-0.04, 0.04, (3, 6)), RNG.uniform(-0.03, 0.03, (3, 6)),
                   RNG.uniform(-0.3, 0.3, (6, 6))])
    k, c, rd, df, _ = nominal_plant.default_parameters()
    want = np.zeros((6, 6))
    want[:3, :3] = (p2[0] - p1[0]) * np.eye(3)
    want[3:, 3:] = inertia_matrix(p2[1:7]) - inertia_matrix(p1[1:7])
    for j in range(X.shape[1]):
        q = np.array(nominal_plant.inverse(X[:, j])[0]).ravel()
        w = RNG.normal(size=20)
        M1, _ = nominal_plant.dynamics(q, X[6:, j], w, k, c, rd, df, p1)
        M2, _ = nominal_plant.dynamics(q, X[6:, j], w, k, c, rd, df, p2)
        assert _rel(np.array(M2) - np.array(M1), want) <= 1e-12


def test_umbilical_forces_are_linear_in_each_stiffness_and_damping(nominal_plant):
    """Only umbilical j changed by ΔK (ΔC): the generalized force changes by −ΔK r in a
    pure translation r at rest, by −ΔC v at home with velocity v (H axes), and by nothing
    in the moment about the mass centre beyond r_j × that force."""
    n_u = nominal_plant.n_umbilicals
    assert n_u >= 2
    k, c, rd, df, p0 = nominal_plant.default_parameters()
    w = np.zeros(20)
    q0 = np.zeros(48)
    r = np.array([0.03, -0.02, 0.015])
    v = np.array([0.05, 0.02, -0.04])
    pts = [u.flotor_point for u in nominal_plant.model.umbilicals]
    for j in range(n_u):
        for what, dval in (("K", 0.9), ("C", 0.7)):
            p = p0.copy()
            p[7 + j + (n_u if what == "C" else 0)] += dval
            if what == "K":
                x = np.r_[r, np.zeros(9)]
                u_s, disp = np.zeros(6), r
            else:
                x = np.r_[np.zeros(6), v, np.zeros(3)]
                u_s, disp = x[6:], v
            q = np.array(nominal_plant.inverse(x)[0]).ravel() if what == "K" else q0
            f1 = np.array(nominal_plant.dynamics(q, u_s, w, k, c, rd, df, p0)[1]).ravel()
            f2 = np.array(nominal_plant.dynamics(q, u_s, w, k, c, rd, df, p)[1]).ravel()
            F = -dval * disp  # H axes
            moment = np.cross(pts[j], F)  # F = H axes at zero rotation
            want = np.r_[F, moment]
            assert np.abs((f2 - f1) - want).max() <= 1e-12 * np.abs(want).max(), (what, j)


def test_energy_conserved_at_perturbed_parameters(nominal_model, nominal_plant):
    """Undamped joints and umbilicals, a 1.3× heavier flotor with another inertia and
    stiffer, unequal umbilicals: kinetic + spring energy (the outputs', from the same
    ``phys``) constant to 1e-9 relative over 5 s; and the motion differs from the nominal
    parameters' (the parameters reach the right-hand side)."""
    n_u = nominal_plant.n_umbilicals
    plant = nominal_plant.with_physical(
        flotor_mass=1.3 * nominal_model.flotor.mass,
        flotor_inertia=[75.0, 150.0, 185.0, 2.0, -1.0, 1.5],
        umbilical_stiffness=np.linspace(0.6, 1.4, n_u), umbilical_damping=0.0)
    x0 = initial_state(r=(0.04, -0.03, 0.02), theta=(0.02, 0.015, -0.02),
                       v=(0.02, 0.01, -0.015), w=(0.01, -0.005, 0.008))
    grid = np.linspace(0, 5, 101)
    opts = {"reltol": 1e-12, "abstol": 1e-14}
    res = simulate(plant, grid, {}, x0=x0, damping=0.0, integrator_options=opts)
    assert res.event is None
    E = res.energy
    assert E[0] > 1e-3
    assert np.abs(E - E[0]).max() <= 1e-9 * E[0]
    nominal = simulate(nominal_plant.with_physical(umbilical_damping=0.0), grid, {}, x0=x0,
                       damping=0.0, integrator_options=opts)
    assert np.abs(nominal.x[-1] - res.x[-1]).max() > 1e-3


def test_packing_and_views(nominal_plant):
    """Named slices cover the packed vector; ``with_physical`` shares the Functions and
    ``info``, changes only the defaults; bad values are refused."""
    P = nominal_plant.parameters()
    sl = nominal_plant.parameter_slices()
    assert P.shape == (nominal_plant.n_parameters,)
    assert sl["umbilical_damping"].stop == nominal_plant.n_parameters
    assert np.array_equal(P[sl["physical"]], nominal_plant.nominal_physical())
    assert P[sl["flotor_mass"]][0] == nominal_plant.model.flotor.mass
    assert np.array_equal(inertia_matrix(P[sl["flotor_inertia"]]),
                          nominal_plant.model.flotor.inertia)
    assert np.array_equal(P[sl["umbilical_stiffness"]],
                          [u.stiffness for u in nominal_plant.model.umbilicals])
    view = nominal_plant.with_physical(flotor_mass=50.0, umbilical_stiffness=[1.0, 2.0, 3.0])
    assert view.rhs is nominal_plant.rhs and view.info is nominal_plant.info
    Pv = view.parameters(stiffness=2.0)
    assert Pv[sl["flotor_mass"]][0] == 50.0
    assert np.array_equal(Pv[sl["umbilical_stiffness"]], [1.0, 2.0, 3.0])
    assert np.array_equal(Pv[sl["umbilical_damping"]], P[sl["umbilical_damping"]])
    assert np.all(Pv[sl["stiffness"]] == 2.0)
    assert np.array_equal(nominal_plant.parameters(), P)  # the parent is unchanged
    parts = view.split_parameters(Pv)
    assert np.array_equal(np.concatenate([np.ravel(p) for p in parts]), Pv)
    with pytest.raises(ValueError, match="phys"):
        nominal_plant.with_physical(np.ones(3))
    with pytest.raises(ValueError, match="positive mass"):
        nominal_plant.with_physical(flotor_mass=-1.0)
    with pytest.raises(ValueError, match="symmetric"):
        nominal_plant.with_physical(flotor_inertia=np.triu(np.ones((3, 3))))


def test_one_cache_key_for_the_uncertainty_set(nominal_model, ref):
    """The model key ignores what the Functions take as inputs (flotor mass data,
    umbilical stiffness and damping), not the geometry."""
    assert model_key(_perturbed_model(nominal_model, ref)) == model_key(nominal_model)
    moved = tuple(dataclasses.replace(u, flotor_point=u.flotor_point + 0.1)
                  for u in nominal_model.umbilicals)
    assert model_key(dataclasses.replace(nominal_model, umbilicals=moved)) != \
        model_key(nominal_model)


def test_perturbed_member_is_the_nominal_plant_at_its_parameters(nominal_model,
                                                                  nominal_plant):
    """``perturb`` gives the member's ``phys`` (mass, inertia, umbilicals scaled as θ says)
    and ``on`` the nominal plant at it."""
    from aris_ctrl.design.spec import designs_dir, load_design
    from aris_ctrl.design.uncertainty import UncertaintySet, UncertaintySpec, perturb

    uset = UncertaintySet.from_spec(UncertaintySpec(), nominal_model)
    theta = uset.nominal()
    v = {"payload_mass": 1.2, "payload_inertia": 0.8, "umbilical_stiffness_data": 1.9,
         "umbilical_damping_power": 0.6}
    for name, val in v.items():
        theta[uset.index(name)] = val
    spec = load_design(designs_dir() / "hinf_default.toml")
    pp = perturb(spec, nominal_model, theta, uset)
    names = [u.name for u in nominal_model.umbilicals]
    want = nominal_plant.nominal_physical()
    want[0] *= 1.2
    want[1:7] *= 0.8
    want[7 + names.index("data")] *= 1.9
    want[7 + len(names) + names.index("power")] *= 0.6
    np.testing.assert_allclose(pp.physical, want, rtol=1e-15)
    member = pp.on(nominal_plant)
    assert member.rhs is nominal_plant.rhs
    np.testing.assert_array_equal(member.default_parameters()[4], pp.physical)


def test_linearization_takes_the_physical_parameters(nominal_plant):
    """``linearize(plant, physical=p)`` is the plant of ``with_physical(p)`` linearized; the
    umbilicals' stiffness enters the translational stiffness ``M ∂v̇/∂r`` at home as
    exactly ``−ΣΔK I₃`` (a translation stretches every umbilical by r)."""
    from aris_ctrl.analysis.linearize import linearize

    p1 = nominal_plant.nominal_physical()
    n_u = nominal_plant.n_umbilicals
    dK = np.array([0.4, 1.1, 2.3])[:n_u]
    p2 = p1.copy()
    p2[7:7 + n_u] += dK
    G1 = linearize(nominal_plant, dist_point=(0.0, 0.0, 0.0))
    G2 = linearize(nominal_plant, dist_point=(0.0, 0.0, 0.0), physical=p2)
    G2v = linearize(nominal_plant.with_physical(p2), dist_point=(0.0, 0.0, 0.0))
    assert np.array_equal(G2.A, G2v.A) and np.array_equal(G2.B, G2v.B)
    k, c, rd, df, _ = nominal_plant.default_parameters()
    M = np.array(nominal_plant.dynamics(np.zeros(48), np.zeros(6), np.zeros(20), k, c, rd,
                                        df, p1)[0])
    dKt = M[0:3] @ (G2.A[6:12, 0:3] - G1.A[6:12, 0:3])
    want = -dK.sum() * np.eye(3)
    assert np.abs(dKt - want).max() <= 1e-12 * dK.sum()
