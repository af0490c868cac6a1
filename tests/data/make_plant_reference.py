"""Regenerate ``plant_reference.npz``: the plant's right-hand side, outputs, Kane's M and f
and the exact linearization, evaluated with the physical parameters (flotor mass and inertia,
each umbilical's stiffness and damping) *baked into the graph as numbers* — the derivation
before they became Function inputs (run at commit 9926f66, ``python
tests/data/make_plant_reference.py``).  ``tests/test_physical_parameters.py`` checks that the
plant with those parameters as inputs reproduces these numbers, nominal and perturbed.

Not to be rerun on a later derivation: the point of the file is that it was computed by the
old one.
"""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np

from aris_ctrl.analysis.linearize import linearization_function
from aris_ctrl.mechanics.plant import OUTPUT_NAMES, build_plant
from aris_ctrl.model.data import RigidBodyData
from aris_ctrl.model.reader import load_model

OUT = Path(__file__).with_name("plant_reference.npz")
#: Perturbation "p": flotor mass ×1.23, a different inertia with products, each umbilical's
#: stiffness and damping scaled by its own factor.
MASS_SCALE = 1.23
INERTIA = np.array([[70.1, -2.0, 3.3], [-2.0, 150.3, 1.5], [3.3, 1.5, 180.2]])
K_SCALE = (0.6, 1.7, 1.3)
C_SCALE = (1.9, 0.55, 1.2)


def perturbed(model):
    fl = RigidBodyData(model.flotor.mass * MASS_SCALE, INERTIA)
    umbs = tuple(dataclasses.replace(u, stiffness=u.stiffness * ks, damping=u.damping * cs)
                 for u, ks, cs in zip(model.umbilicals, K_SCALE, C_SCALE, strict=True))
    return dataclasses.replace(model, flotor=fl, umbilicals=umbs)


def evaluate(plant, X, W, K, C, RD, DF, tag, out):
    n = X.shape[1]
    out[f"{tag}_rhs"] = np.array(plant.rhs.map(n)(X, W, K, C, RD, DF))
    res = plant.outputs.map(n)(X, W, K, C, RD, DF)
    for name, v in zip(OUTPUT_NAMES, res, strict=True):
        out[f"{tag}_out_{name}"] = np.array(v)
    q = np.array(plant.inverse.map(n)(X)[0])
    M, f = plant.dynamics.map(n)(q, X[6:], W, K, C, RD, DF)
    out[f"{tag}_M"], out[f"{tag}_f"] = np.array(M), np.array(f)
    out[f"{tag}_T"] = np.array([float(plant.kinetic_energy(q[:, j], X[6:, j]))
                                for j in range(n)])
    L = linearization_function(plant, False)
    for j in range(2):
        P = np.concatenate([K[:, j], C[:, j], RD[:, j], DF[:, j]])
        A, B, Cm, D, _ = L(X[:, j], W[:, j], P)
        for name, v in zip("ABCD", (A, B, Cm, D), strict=True):
            out[f"{tag}_lin{j}_{name}"] = np.array(v)


def main():
    rng = np.random.default_rng(20261216)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = load_model()
    n, na = 8, model.n_actuators
    X = np.vstack([rng.uniform(-0.04, 0.04, (3, n)), rng.uniform(-0.03, 0.03, (3, n)),
                   rng.uniform(-0.3, 0.3, (3, n)), rng.uniform(-0.2, 0.2, (3, n))])
    W = rng.normal(size=(na + 12, n))
    K = rng.uniform(0.0, 3.0, (6 * na, n))
    C = rng.uniform(0.0, 0.5, (6 * na, n))
    RD = rng.normal(scale=0.5, size=(3, n))
    DF = rng.integers(0, 2, (1, n)).astype(float)
    out = {"X": X, "W": W, "K": K, "C": C, "RD": RD, "DF": DF, "mass_scale": MASS_SCALE,
           "inertia": INERTIA, "k_scale": np.array(K_SCALE), "c_scale": np.array(C_SCALE)}
    evaluate(build_plant(model), X, W, K, C, RD, DF, "nominal", out)
    evaluate(build_plant(perturbed(model)), X, W, K, C, RD, DF, "perturbed", out)
    np.savez_compressed(OUT, **out)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
