"""The on-disk cache under concurrency and against other users: where it lives
(``ARIS_CTRL_CACHE``, ``XDG_CACHE_HOME``, ``~/.cache``), created owner-only, a planted library
or entry in a folder other users can write refused (never loaded) and rebuilt privately, and
several processes starting on an empty cache at once building each thing exactly once."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from aris_ctrl.mechanics.plant_cache import load_or_build, model_key
from aris_ctrl.numerics import cache, codegen, secure

REPO = Path(__file__).resolve().parents[1]
SINGLE = REPO / "models" / "aris_single.toml"


needs_cc = pytest.mark.skipif(  # the compilers codegen.compiler() looks for
    not any(shutil.which(c) for c in (os.environ.get("CC", "cc").split()[0], "gcc", "clang")),
    reason="no C compiler")


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def _function(value: float = 1.0) -> ca.Function:
    """A small function; ``value`` changes what it computes but not its name or shape."""
    x = ca.SX.sym("x", 2)
    return ca.Function("hardening_probe", [x], [ca.sin(x) * x[0] + value])


# --------------------------------------------------------------------------- location
def test_cache_location_follows_aris_ctrl_cache_then_xdg_then_home(monkeypatch, tmp_path):
    monkeypatch.delenv("ARIS_CTRL_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_dir() == tmp_path / "xdg" / "aris-ctrl"
    assert codegen.default_cache_dir() == tmp_path / "xdg" / "aris-ctrl" / "codegen"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/path")  # the spec: ignore a relative one
    assert cache.cache_dir() == Path.home() / ".cache" / "aris-ctrl"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache.cache_dir() == Path.home() / ".cache" / "aris-ctrl"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("ARIS_CTRL_CACHE", str(tmp_path / "mine"))
    assert cache.cache_dir() == tmp_path / "mine"


def test_cache_folders_are_created_owner_only(tmp_path):
    old = os.umask(0o002)  # a permissive umask must not widen the folders
    try:
        root = secure.trusted_root(tmp_path / "a" / "cache", "codegen")
    finally:
        os.umask(old)
    assert root == tmp_path / "a" / "cache" / "codegen"
    for p in (tmp_path / "a", tmp_path / "a" / "cache", root):
        assert _mode(p) == 0o700, (p, oct(_mode(p)))


# --------------------------------------------------------------------------- refusals
@needs_cc
def test_planted_library_in_a_world_writable_cache_is_refused_not_loaded(tmp_path,
                                                                          monkeypatch):
    monkeypatch.delenv("ARIS_CTRL_COMPILE", raising=False)
    f = _function(1.0)
    # build, privately, a library that computes something else under the same name
    evil = codegen.compile_function(_function(666.0), tmp_path / "evil")
    assert float(evil([1.0, 2.0])[0]) > 600
    evil_lib = codegen.library_path(_function(666.0), tmp_path / "evil")
    shared = tmp_path / "shared"  # a shared /tmp folder, as another user would leave it
    shared.mkdir()
    lib = codegen.library_path(f, shared)
    shutil.copy(evil_lib, lib)  # planted where f's library belongs, with a matching record
    meta = json.loads(evil_lib.with_suffix(".json").read_text())
    lib.with_suffix(".json").write_text(json.dumps(meta))
    os.chmod(shared, 0o777)
    with pytest.warns(secure.CacheSecurityWarning, match="writable by other users") as rec:
        g = codegen.compile_function(f, shared)
    assert str(shared) in str(rec[0].message)
    np.testing.assert_allclose(np.array(g([1.0, 2.0])).ravel(),
                               np.sin([1.0, 2.0]) * 1.0 + 1.0, rtol=0, atol=1e-15)
    assert lib.read_bytes() == evil_lib.read_bytes()  # left alone (it may not be ours)
    # the same planted file in a private folder, but itself writable by others: refused too
    private = tmp_path / "private"
    private.mkdir(mode=0o700)
    lib2 = codegen.library_path(f, private)
    shutil.copy(evil_lib, lib2)
    lib2.with_suffix(".json").write_text(json.dumps(meta))
    os.chmod(lib2, 0o666)
    with pytest.warns(secure.CacheSecurityWarning, match=str(lib2)):
        g2 = codegen.compile_function(f, private)
    assert float(g2([1.0, 2.0])[0]) == pytest.approx(np.sin(1.0) + 1.0, abs=1e-15)


def test_model_entry_in_a_group_writable_cache_is_refused_and_rebuilt_privately(
        tmp_path, single_model):
    mine = tmp_path / "mine"
    assert load_or_build(single_model, mine).info["cache_status"] == "miss"
    shared = tmp_path / "cluster"  # a group-writable project folder
    shutil.copytree(mine, shared)
    os.chmod(shared, 0o770)
    with pytest.warns(secure.CacheSecurityWarning, match="writable by other users"):
        plant = load_or_build(single_model, shared)
    assert plant.info["cache_status"] == "miss"  # built, not loaded from the shared folder
    private = secure.fallback_dir()
    assert plant.info["cache"].startswith(str(private)) and _mode(private) == 0o700
    # an entry (not the folder) writable by others, in a private cache: refused as well
    entry = mine / model_key(single_model)[:32]
    os.chmod(entry / "rhs.casadi", 0o646)
    with pytest.warns(secure.CacheSecurityWarning, match="rhs.casadi"):
        again = load_or_build(single_model, mine)
    assert again.info["cache"].startswith(str(private))  # the private copy, stored above
    assert again.info["cache_status"] == "hit"


def test_unsafe_reason_accepts_a_private_folder_under_a_sticky_tmp(tmp_path):
    sticky = tmp_path / "tmp"
    sticky.mkdir()
    os.chmod(sticky, 0o1777)  # like /tmp: others may add names, not replace ours
    root = secure.trusted_root(sticky / "cache")
    assert root == sticky / "cache" and _mode(root) == 0o700
    os.chmod(sticky, 0o777)  # without the sticky bit another user could rename it away
    assert "sticky" in secure.unsafe_reason(root, root)


# --------------------------------------------------------------------------- concurrency
WORKER = textwrap.dedent("""
    import json, os, sys, time, warnings
    import numpy as np, casadi as ca
    warnings.simplefilter("ignore")
    from aris_ctrl.model.reader import load_model
    from aris_ctrl.mechanics.plant_cache import load_or_build
    from aris_ctrl.numerics import codegen
    cache, model_file, go = sys.argv[1], sys.argv[2], sys.argv[3]
    model = load_model(model_file)
    x = ca.SX.sym("x", 2)
    f = ca.Function("hardening_probe", [x], [ca.sin(x) * x[0] + 1.0])
    open(os.path.join(os.path.dirname(go), f"ready-{os.getpid()}"), "w").close()
    while not os.path.exists(go):
        time.sleep(0.002)
    plant = load_or_build(model, cache)
    g = codegen.compile_function(f, os.path.join(cache, "codegen"), verbose=True)
    xs = np.r_[0.02, -0.01, 0.03, 0.01, 0.02, -0.01, 0.01, 0.0, -0.02, 0.003, 0.0, 0.001]
    rhs = np.array(plant.rhs(xs, np.zeros(13), *plant.default_parameters())).ravel()
    print(json.dumps({"status": plant.info["cache_status"], "rhs": rhs.tolist(),
                      "f": np.array(g([1.0, 2.0])).ravel().tolist(),
                      "external": "External" in str(g)}))
""")


@needs_cc
def test_several_processes_on_an_empty_cache_build_each_entry_once(tmp_path, single_plant):
    n = 4
    cache_root = tmp_path / "cache"
    sync = tmp_path / "sync"
    sync.mkdir()
    go = sync / "go"
    env = {**os.environ, "ARIS_CTRL_COMPILE": "1", "OPENBLAS_NUM_THREADS": "1"}
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, str(cache_root), str(SINGLE),
                               str(go)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env) for _ in range(n)]
    deadline = time.monotonic() + 120
    while len(list(sync.glob("ready-*"))) < n:  # every process imported and waiting
        assert time.monotonic() < deadline and all(p.poll() is None for p in procs), \
            [p.communicate() for p in procs if p.poll() is not None]
        time.sleep(0.01)
    go.touch()  # all start at once on the empty cache
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [e[-2000:] for _, e in outs]
    lines = [o.strip().splitlines() for o, _ in outs]
    results = [json.loads(ls[-1]) for ls in lines]
    compiled = sum(line.startswith("compiled hardening_probe") for ls in lines for line in ls)
    statuses = sorted(r["status"] for r in results)
    print(f"{n} processes: model cache {statuses}; library compiled by {compiled} of {n}")
    assert statuses == ["hit"] * (n - 1) + ["miss"]  # one built, the others loaded
    assert compiled == 1 and all(r["external"] for r in results)
    x = np.r_[0.02, -0.01, 0.03, 0.01, 0.02, -0.01, 0.01, 0.0, -0.02, 0.003, 0.0, 0.001]
    want = np.array(single_plant.rhs(x, np.zeros(13),
                                     *single_plant.default_parameters())).ravel()
    for r in results:
        assert np.array_equal(r["rhs"], want)  # every process: the same Functions, bit-exact
        np.testing.assert_allclose(r["f"], np.sin([1.0, 2.0]) + 1.0, rtol=0, atol=1e-15)
    names = sorted(p.name for p in cache_root.iterdir())
    hidden = [s for s in names if s.startswith(".") and not s.endswith(".lock")]
    assert hidden == [] and len([s for s in names if not s.startswith(".")]) == 2, names
    libs = sorted(p.name for p in (cache_root / "codegen").iterdir()
                  if not p.name.endswith(".lock"))
    assert len(libs) == 2 and libs[0].endswith(".json") and libs[1].endswith(".so"), libs
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the entry the processes left is valid and private
        assert load_or_build(single_plant.model, cache_root).info["cache_status"] == "hit"


def test_entry_in_another_serialization_is_rebuilt_not_loaded_as_a_null_function(
        tmp_path, single_model, single_plant):
    """``Function.deserialize`` returns a *null* Function (no exception) for the bytes of
    ``Function.save``, which earlier versions wrote: such an entry must be rebuilt, whether
    its manifest names the format or (an old manifest) not."""
    import hashlib

    assert load_or_build(single_model, tmp_path).info["cache_status"] == "miss"
    entry = tmp_path / model_key(single_model)[:32]
    manifest = json.loads((entry / "manifest.json").read_text())
    single_plant.rhs.save(str(entry / "rhs.casadi"))  # the other serialization
    manifest["files"]["rhs"] = hashlib.sha256((entry / "rhs.casadi").read_bytes()).hexdigest()
    (entry / "manifest.json").write_text(json.dumps(manifest))
    again = load_or_build(single_model, tmp_path)
    assert again.info["cache_status"] == "rebuilt" and not again.rhs.is_null()
    manifest = json.loads((entry / "manifest.json").read_text())  # the rebuilt, valid one
    del manifest["format"]  # as an earlier version's manifest: files valid, format unnamed
    (entry / "manifest.json").write_text(json.dumps(manifest))
    assert load_or_build(single_model, tmp_path).info["cache_status"] == "rebuilt"
    assert load_or_build(single_model, tmp_path).info["cache_status"] == "hit"
