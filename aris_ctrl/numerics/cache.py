"""On-disk cache of derived models: the CasADi Functions of a built plant.

A cache entry is keyed by everything the derivation depends on — the resolved model data
(geometry, masses, umbilicals; *not* the joint stiffness or damping, which are run-time
parameters of every Function), the toolbox version and the CasADi version — and holds one
serialized file per Function plus a manifest with each file's SHA-256.  An entry whose
manifest or any file does not match (corrupt, truncated, written by another version) is
detected, removed and rebuilt, never used.  Entries are written whole: into a temporary
folder that is renamed into place.

The cache folder is ``$ARIS_CTRL_CACHE`` or ``~/.cache/aris-ctrl``.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from .. import __version__
from ..mechanics.plant import ArisPlant, build_plant
from ..model.data import Model

__all__ = ["cache_dir", "model_key", "load_or_build", "FUNCTIONS"]

#: The plant Functions kept in a cache entry.
FUNCTIONS = ("rhs", "inverse", "outputs", "dynamics", "constraint_matrix", "joint_rates",
             "kinetic_energy")


def cache_dir() -> Path:
    """The cache folder (created on demand)."""
    return Path(os.environ.get("ARIS_CTRL_CACHE", Path.home() / ".cache" / "aris-ctrl"))


def model_key(model: Model) -> str:
    """SHA-256 of what the derivation depends on."""
    d = model.to_dict()
    for a in d.get("actuators", []):  # run-time parameters, not part of the derivation
        a.pop("stiffness", None)
        a.pop("damping", None)
    for k in ("file", "sha256", "variant", "variants", "description", "name"):
        d.pop(k, None)
    blob = json.dumps({"model": d, "toolbox": __version__, "casadi": ca.__version__},
                      sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _load(entry: Path, model: Model) -> ArisPlant | None:
    manifest = entry / "manifest.json"
    try:
        meta = json.loads(manifest.read_text())
        if meta.get("key") != model_key(model) or set(meta["files"]) != set(FUNCTIONS):
            return None
        funcs = {}
        for name in FUNCTIONS:
            f = entry / f"{name}.casadi"
            if _sha(f) != meta["files"][name]:
                return None
            funcs[name] = ca.Function.load(str(f))
        return ArisPlant(model=model, n_act=model.n_actuators, kane=None,
                         home_position=np.array(meta["home_position"]),
                         R_S_H=np.array(meta["R_S_H"]),
                         info={**meta["info"], "cache": str(entry)}, **funcs)
    except (OSError, ValueError, KeyError, RuntimeError, TypeError):
        return None


def _store(entry: Path, plant: ArisPlant, key: str) -> None:
    entry.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=entry.parent, prefix=".tmp-"))
    try:
        files = {}
        for name in FUNCTIONS:
            path = tmp / f"{name}.casadi"
            getattr(plant, name).save(str(path))
            files[name] = _sha(path)
        info = {k: v for k, v in plant.info.items() if not k.startswith("_")}
        (tmp / "manifest.json").write_text(json.dumps({
            "key": key, "files": files, "toolbox": __version__, "casadi": ca.__version__,
            "home_position": plant.home_position.tolist(), "R_S_H": plant.R_S_H.tolist(),
            "info": info}, indent=1))
        if entry.exists():
            shutil.rmtree(entry, ignore_errors=True)
        tmp.rename(entry)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def load_or_build(model: Model, directory=None, *, use_cache: bool = True) -> ArisPlant:
    """The plant for ``model``: from the cache when a valid entry exists, else built (and
    stored).  ``plant.info["cache"]`` says ``"hit"``, ``"rebuilt"`` (a bad entry was
    replaced) or ``"miss"``.  A plant loaded from the cache has ``kane = None`` (the
    symbolic equations are not kept)."""
    if not use_cache:
        return build_plant(model)
    key = model_key(model)
    entry = Path(directory or cache_dir()) / key[:32]
    status = "miss"
    if entry.exists():
        plant = _load(entry, model)
        if plant is not None:
            plant.info["cache_status"] = "hit"
            return plant
        status = "rebuilt"
        shutil.rmtree(entry, ignore_errors=True)
    plant = build_plant(model)
    try:
        _store(entry, plant, key)
    except OSError:  # a read-only cache is not an error: the plant is built either way
        status = "not stored"
    plant.info["cache_status"] = status
    plant.info["cache"] = str(entry)
    return plant
