"""On-disk cache of built plants: the CasADi Functions of an :class:`ArisPlant`.

A cache entry is keyed by everything the derivation depends on — the resolved model data
(geometry, the linkages' masses, the umbilicals' attachment points; *not* the joint
stiffness or damping, the flotor's mass and inertia or the umbilicals' stiffness and
damping, which are run-time parameters of every Function), the toolbox version and the
CasADi version — so the members of an uncertainty set share one entry; it holds one
serialized file per Function (:mod:`aris_ctrl.numerics.cache`).  A bad entry is detected,
removed and rebuilt, never used.  Processes building the same entry at the same moment
take turns (:func:`aris_ctrl.numerics.secure.entry_lock`): the first builds and stores it,
the others load it.  A cache folder or entry other users could write is refused with a
:class:`~aris_ctrl.numerics.secure.CacheSecurityWarning` and the plant is built and stored
in a private folder instead (:mod:`aris_ctrl.numerics.secure`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import casadi as ca
import numpy as np

from .. import __version__
from ..model.data import Model
from ..numerics.cache import cache_dir, entry_refusal, load_functions, store_functions
from ..numerics.secure import entry_lock, refuse, trusted_root
from .plant import ArisPlant, build_plant

__all__ = ["cache_dir", "model_key", "load_or_build", "FUNCTIONS"]

#: The plant Functions kept in a cache entry.
FUNCTIONS = ("rhs", "inverse", "outputs", "dynamics", "constraint_matrix", "joint_rates",
             "kinetic_energy")


#: Bumped whenever the derivation's code changes what a cached Function computes (the
#: toolbox version alone does not change between commits): 2 — the accelerometer heads no
#: longer count the stator's angular acceleration twice; 3 — the flotor's mass and inertia
#: and the umbilicals' stiffness and damping are a ``phys`` input of the Functions.
DERIVATION_REVISION = 3


def model_key(model: Model, formulation: str = "chains") -> str:
    """SHA-256 of what the derivation depends on (the model data, the versions and the
    :data:`~aris_ctrl.mechanics.plant.FORMULATIONS` entry)."""
    d = model.to_dict()
    for a in d.get("actuators", []):  # run-time parameters, not part of the derivation
        a.pop("stiffness", None)
        a.pop("damping", None)
    for u in d.get("umbilicals", []):
        u.pop("stiffness", None)
        u.pop("damping", None)
    d.pop("flotor", None)  # mass and inertia: the ``phys`` input
    for k in ("file", "sha256", "variant", "variants", "description", "name", "total_mass"):
        d.pop(k, None)
    blob = json.dumps({"model": d, "toolbox": __version__, "casadi": ca.__version__,
                       "revision": DERIVATION_REVISION,
                       **({} if formulation == "expanded" else {"formulation": formulation})},
                      sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()


def _load(entry: Path, model: Model, formulation: str) -> ArisPlant | None:
    found = load_functions(entry, model_key(model, formulation), FUNCTIONS)
    if found is None:
        return None
    funcs, meta = found
    try:
        return ArisPlant(model=model, n_act=model.n_actuators, kane=None,
                         home_position=np.array(meta["home_position"]),
                         R_S_H=np.array(meta["R_S_H"]),
                         info={**meta["info"], "cache": str(entry)}, **funcs)
    except (KeyError, TypeError, ValueError):
        return None


def _store(entry: Path, plant: ArisPlant, key: str) -> None:
    info = {k: v for k, v in plant.info.items() if not k.startswith("_")}
    store_functions(entry, key, {name: getattr(plant, name) for name in FUNCTIONS},
                    {"toolbox": __version__, "home_position": plant.home_position.tolist(),
                     "R_S_H": plant.R_S_H.tolist(), "info": info})


def load_or_build(model: Model, directory=None, *, use_cache: bool = True,
                  formulation: str = "chains") -> ArisPlant:
    """The plant for ``model`` (:func:`~aris_ctrl.mechanics.plant.build_plant` with
    ``formulation``): from the cache when a valid entry exists, else built (and
    stored).  ``plant.info["cache_status"]`` says ``"hit"``, ``"rebuilt"`` (a bad entry was
    replaced), ``"miss"`` or ``"not stored"`` (a read-only cache).  A plant loaded from the
    cache has ``kane = None`` (the symbolic equations are not kept)."""
    if not use_cache:
        return build_plant(model, formulation)
    key = model_key(model, formulation)
    root = trusted_root(directory or cache_dir())
    entry = root / key[:32]
    reason = entry_refusal(entry) if entry.exists() else None
    if reason:  # never loaded, never removed (it may not be ours): rebuilt privately
        root = refuse(reason, f"the cache entry {entry}")
        entry = root / key[:32]
    status = "miss"
    if entry.exists():
        plant = _load(entry, model, formulation)
        if plant is not None:
            plant.info["cache_status"] = "hit"
            return plant
    with entry_lock(root / f".{key[:32]}.lock"):
        if entry.exists():  # stored meanwhile by another process, or a bad entry
            plant = _load(entry, model, formulation)
            if plant is not None:
                plant.info["cache_status"] = "hit"
                return plant
            status = "rebuilt"
        plant = build_plant(model, formulation)
        try:
            _store(entry, plant, key)
        except OSError:  # a read-only cache is not an error: the plant is built either way
            status = "not stored"
    plant.info["cache_status"] = status
    plant.info["cache"] = str(entry)
    return plant
