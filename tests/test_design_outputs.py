"""What the design job writes: byte-reproducible gain and plant files under
``SOURCE_DATE_EPOCH`` (identical matrices without it), linear-model exports likewise, and the
generalized plant beside the gain files checked by a second implementation (GNU Octave's
control package: ``lft``, ``norm(·, inf)``, ``hinfsyn``, ``eig``).

The job runs three times on ``designs/hinf_default.toml`` without the nonlinear validation
(the linear part is what the files hold): twice with the same ``SOURCE_DATE_EPOCH`` into two
folders, once without it.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from aris_ctrl.design.plant import load_design_plant
from aris_ctrl.io import reproducible as R

REPO = Path(__file__).resolve().parents[1]
DESIGN = REPO / "designs" / "hinf_default.toml"
EPOCH = "1700000000"  # 2023-11-14T22:13:20Z
FILES = ("hinf_default.npz", "hinf_default.mat", "hinf_default.json",
         "hinf_default_plant.npz", "hinf_default_plant.mat",
         "hinf_default_loop.npz", "hinf_default_loop.mat")


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def runs(tmp_path_factory, nominal_plant):
    from aris_ctrl.design.job import run_design
    from aris_ctrl.report.report import write_report

    mp = pytest.MonkeyPatch()
    out = {}
    try:
        for label, epoch in (("first", EPOCH), ("second", EPOCH), ("plain", None)):
            if epoch is None:
                mp.delenv("SOURCE_DATE_EPOCH", raising=False)
            else:
                mp.setenv("SOURCE_DATE_EPOCH", epoch)
            folder = tmp_path_factory.mktemp(f"design_{label}")
            rep = run_design(DESIGN, folder, validate=False, plant=nominal_plant,
                             robustness=False)
            rep.times["wall"] = 1.0 + len(out)  # as the command line adds it: differs per run
            write_report(rep, folder.parent / f"{folder.name}_report")
            out[label] = (folder, rep)
    finally:
        mp.undo()
    return out


def test_same_design_same_bytes_under_source_date_epoch(runs):
    (a, _), (b, _) = runs["first"], runs["second"]
    assert sorted(p.name for p in a.iterdir()) == sorted(FILES)  # plant beside the gains
    hashes = {name: (_sha(a / name), _sha(b / name)) for name in FILES}
    for name, (ha, hb) in hashes.items():
        print(f"{name}: {ha} {hb}")
        assert ha == hb, name
    prov = json.loads((a / "hinf_default.json").read_text())["provenance"]
    assert prov["created"] == "2023-11-14T22:13:20+00:00"
    assert prov["design_file"] == "hinf_default.toml"
    assert prov["model_file"] == "aris_nominal.toml"
    assert str(REPO) not in (a / "hinf_default.json").read_text()
    assert b"Created on: Tue Nov 14 22:13:20 2023" in (a / "hinf_default.mat").read_bytes()[:116]


def test_without_source_date_epoch_the_matrices_are_identical(runs):
    (a, _), (c, _) = runs["first"], runs["plain"]
    for name in ("hinf_default.npz", "hinf_default_plant.npz"):
        with np.load(a / name) as za, np.load(c / name) as zc:
            assert za.files == zc.files
            for k in ("A", "B", "C", "D", "K_A", "K_B", "K_C", "K_D"):
                if k in za.files:
                    assert np.array_equal(za[k], zc[k]), (name, k)  # bit for bit
    prov = json.loads((c / "hinf_default.json").read_text())["provenance"]
    assert prov["model_file"] == str((REPO / "models" / "aris_nominal.toml").resolve())
    assert prov["created"] != "2023-11-14T22:13:20+00:00"


def test_linear_model_exports_are_reproducible(tmp_path, nominal_plant, nominal_model,
                                               monkeypatch):
    from aris_ctrl.analysis.linearize import linearize, operating_point
    from aris_ctrl.io.export import load_linear_model, save_linear_model

    sys_, op = linearize(nominal_plant), operating_point(nominal_plant)
    monkeypatch.setenv("SOURCE_DATE_EPOCH", EPOCH)
    for suffix in (".mat", ".npz"):
        one = save_linear_model(tmp_path / f"one{suffix}", sys_, nominal_model, op)
        two = save_linear_model(tmp_path / f"two{suffix}", sys_, nominal_model, op)
        assert _sha(one) == _sha(two), suffix
        assert load_linear_model(one)[1]["created"] == "2023-11-14T22:13:20+00:00"
    monkeypatch.delenv("SOURCE_DATE_EPOCH")
    plain = save_linear_model(tmp_path / "plain.npz", sys_, nominal_model, op)
    back = load_linear_model(plain)[0]
    for a, b in ((back.A, sys_.A), (back.B, sys_.B), (back.C, sys_.C), (back.D, sys_.D)):
        assert np.array_equal(a, b)


def test_a_malformed_source_date_epoch_is_the_toolbox_error(monkeypatch):
    from aris_ctrl.errors import ArisError

    monkeypatch.setenv("SOURCE_DATE_EPOCH", "yesterday")
    with pytest.raises(ArisError, match="SOURCE_DATE_EPOCH='yesterday': expected"):
        R.created_stamp()


# --------------------------------------------------------------------------- GNU Octave
def _octave_or_skip() -> str:
    exe = shutil.which("octave") or shutil.which("octave-cli")
    if exe is None:
        pytest.skip("GNU Octave is not installed (Debian: apt-get install octave "
                    "octave-control; .ci/run installs it)")
    return exe


def test_octave_closes_the_exported_plant_with_the_toolbox_controller(runs, tmp_path):
    exe = _octave_or_skip()
    folder, rep = runs["first"]
    mat = folder / "hinf_default_plant.mat"
    d = load_design_plant(mat)
    assert d["nmeas"] == rep.design_plant.nmeas and d["ncon"] == rep.design_plant.ncon
    assert d["P"].input_labels == rep.design_plant.P.input_labels
    out = tmp_path / "octave.txt"
    script = f"""
        pkg load control
        load('{mat}');
        P = ss(A, B, C, D);
        K = ss(K_A, K_B, K_C, K_D);
        CL = lft(P, K);
        f = fopen('{out}', 'w');
        fprintf(f, 'norm %.17g\\n', norm(CL, inf, 1e-10));
        p = eig(CL.a);
        fprintf(f, 'pole %.17g %.17g\\n', [real(p(:)) imag(p(:))]');
        [K2, CL2, g2] = hinfsyn(P, double(nmeas), double(ncon));
        fprintf(f, 'hinfsyn_gamma %.17g\\n', g2);
        fprintf(f, 'hinfsyn_norm %.17g\\n', norm(CL2, inf, 1e-10));
        fprintf(f, 'names %d %d %d\\n', numel(state_names), numel(input_names),
                numel(output_names));
        fclose(f);
    """
    run = subprocess.run([exe, "--no-gui", "--no-window-system", "--quiet", "--eval", script],
                         capture_output=True, text=True, timeout=300)
    assert out.exists() and "hinfsyn_norm" in out.read_text(), \
        f"Octave failed:\n{run.stdout}\n{run.stderr}"
    rows = [line.split(" ", 1) for line in out.read_text().splitlines()]
    vals = {k: v for k, v in rows if k != "pole"}
    ours = rep.result
    octave_norm = float(vals["norm"])
    # the weighted problem's optimum from sb10ad (the shipped controller is a loop-shaping
    # design, which reports no γ of this plant's own)
    from aris_ctrl.design import synthesis as syn

    gamma_opt = syn.hinf(rep.design_plant, suboptimality=1.2).solver["gamma_optimal"]
    oct_gamma, oct_norm = float(vals["hinfsyn_gamma"]), float(vals["hinfsyn_norm"])
    claimed = "none (loop shaping)" if ours.gamma is None else f"{ours.gamma:.6g}"
    print(f"toolbox: γ_opt {gamma_opt:.6g}, claimed {claimed}, achieved "
          f"{ours.norm:.6g}; Octave: lft+norm of the toolbox's controller {octave_norm:.6g}, "
          f"its own hinfsyn γ {oct_gamma:.6g}, achieved {oct_norm:.6g}")
    assert octave_norm == pytest.approx(ours.norm, rel=1e-3)
    assert oct_norm >= gamma_opt * (1 - 1e-3)  # below γ_opt would make γ_opt wrong
    n_names = [int(v) for v in vals["names"].split()]
    P = rep.design_plant.P
    assert n_names == [P.nstates, P.ninputs, P.noutputs]
    poles = np.array([complex(*map(float, v.split())) for k, v in rows if k == "pole"])
    mine = np.linalg.eigvals(P.lft(ours.controller).A)
    assert len(poles) == len(mine) == P.nstates + ours.controller.nstates
    # each of Octave's poles has one of ours beside it, and the other way round
    gap = max(np.abs(poles[:, None] - mine[None, :]).min(axis=1).max(),
              np.abs(mine[:, None] - poles[None, :]).min(axis=1).max())
    scale = np.abs(mine).max()
    print(f"closed-loop poles: {len(mine)}, largest gap {gap:.3e} (|λ| up to {scale:.3g})")
    assert gap <= 1e-8 * scale


def _report(run) -> Path:
    folder, _ = run
    return folder.parent / f"{folder.name}_report"


def test_report_folder_same_bytes_under_source_date_epoch(runs):
    """The report folder (PNG plots, summary.md, merits.json) of two runs under the same
    ``SOURCE_DATE_EPOCH`` is byte-identical: no time stamp, wall time or absolute path in
    it; without it, the summary names the gain files by their absolute paths."""
    a, b, plain = _report(runs["first"]), _report(runs["second"]), _report(runs["plain"])
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    assert {"summary.md", "merits.json", "transmissibility.png"} <= set(names)
    for name in names:
        print(f"{name}: {_sha(a / name)[:16]}")
        assert _sha(a / name) == _sha(b / name), name
    text = (a / "summary.md").read_text()
    assert str(runs["first"][0]) not in text and "`hinf_default.npz`" in text
    assert "wall" not in json.loads((a / "merits.json").read_text()).get("times_s", {})
    assert str(runs["plain"][0].resolve() / "hinf_default.npz") in (plain / "summary.md"
                                                                   ).read_text()
    assert json.loads((plain / "merits.json").read_text())["times_s"]["wall"] == 3.0
