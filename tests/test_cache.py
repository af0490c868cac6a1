"""The on-disk model cache: a second load uses it, a corrupt entry is rebuilt, and the
cached Functions compute what the freshly built ones do."""

from __future__ import annotations

import numpy as np

from aris_ctrl.mechanics.plant_cache import load_or_build, model_key


def test_cache_hit_then_corrupt_entry_is_rebuilt(tmp_path, single_model, single_plant):
    first = load_or_build(single_model, tmp_path)
    assert first.info["cache_status"] == "miss"
    second = load_or_build(single_model, tmp_path)
    assert second.info["cache_status"] == "hit" and second.kane is None
    x = np.r_[0.02, -0.01, 0.03, 0.01, 0.02, -0.01, 0.01, 0.0, -0.02, 0.003, 0.0, 0.001]
    args = (x, np.zeros(13), *single_plant.default_parameters())
    assert np.array_equal(np.array(second.rhs(*args)), np.array(single_plant.rhs(*args)))
    # corrupt one file: detected, rebuilt, never used
    entry = tmp_path / model_key(single_model)[:32]
    f = entry / "rhs.casadi"
    f.write_bytes(f.read_bytes()[:-100] + b"garbage")
    third = load_or_build(single_model, tmp_path)
    assert third.info["cache_status"] == "rebuilt"
    assert np.array_equal(np.array(third.rhs(*args)), np.array(single_plant.rhs(*args)))
    assert load_or_build(single_model, tmp_path).info["cache_status"] == "hit"


def test_key_ignores_stiffness_but_not_mass(single_model):
    assert model_key(single_model) == model_key(single_model.with_stiffness(0.5))
    assert model_key(single_model) != model_key(single_model.reduced_mass())
