"""Linear-model export: .mat / .npz round trips, write-whole-or-nothing, and GNU Octave.

The Octave test loads an exported .mat with ``aris_load.m`` (the shipped MATLAB/Octave
function), builds the ss object, and checks that the poles Octave computes equal Python's
to 1e-9 and that every state, input and output name comes through.  Without Octave (and
its ``control`` package) it skips and says why; ``.ci/run`` installs both.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from aris_ctrl import __version__
from aris_ctrl.analysis import linearize as L
from aris_ctrl.io import export as E


@pytest.fixture(scope="module")
def linear(nominal_plant):
    """The full model at home (pose coordinates) and its operating point."""
    return L.linearize(nominal_plant), L.operating_point(nominal_plant)


@pytest.mark.parametrize("suffix", [".mat", ".npz"])
def test_round_trip_keeps_matrices_names_and_provenance(tmp_path, linear, nominal_model,
                                                        suffix):
    sys, op = linear
    path = E.save_linear_model(tmp_path / f"aris{suffix}", sys, nominal_model, op)
    back, info = E.load_linear_model(path)
    for a, b in ((back.A, sys.A), (back.B, sys.B), (back.C, sys.C), (back.D, sys.D)):
        assert np.array_equal(a, b)  # binary doubles: bit-exact
    assert back.state_labels == sys.state_labels
    assert back.input_labels == sys.input_labels
    assert back.output_labels == sys.output_labels
    assert info["output_units"][sys.output_labels.index("head2_az")] == "ft/s^2"
    assert info["model_sha256"] == nominal_model.sha256
    assert info["toolbox_version"] == __version__
    assert info["units"] == {"length": "ft", "mass": "slug", "force": "lbf", "time": "s",
                             "angle": "rad"}
    np.testing.assert_array_equal(info["x0"], op.x)
    np.testing.assert_array_equal(info["stiffness"], op.split(8)["stiffness"])
    np.testing.assert_array_equal(info["dist_point"], [0.5, 0.5, 0.5])
    assert info["dist_frame"] == "flotor" and info["coordinates"] == "pose"
    assert info["reduced_mass"] == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"aris{suffix}"]  # no leftovers


def test_never_overwrites_without_force_and_writes_whole_or_nothing(tmp_path, linear,
                                                                     nominal_model,
                                                                     monkeypatch):
    sys, op = linear
    path = tmp_path / "aris.mat"
    path.write_bytes(b"precious")
    with pytest.raises(FileExistsError, match="--force"):
        E.save_linear_model(path, sys, nominal_model, op)
    assert path.read_bytes() == b"precious"
    E.save_linear_model(path, sys, nominal_model, op, force=True)
    assert E.load_linear_model(path)[0].nstates == 12

    def broken(fh, data):
        fh.write(b"half a file")
        raise OSError("disk full")

    monkeypatch.setattr(E, "_write_mat", broken)
    with pytest.raises(OSError, match="disk full"):
        E.save_linear_model(tmp_path / "new.mat", sys, nominal_model, op)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["aris.mat"]  # nothing half-written
    with pytest.raises(Exception, match="unknown format"):
        E.save_linear_model(tmp_path / "aris.txt", sys, nominal_model, op)


def _octave_or_skip() -> str:
    exe = shutil.which("octave") or shutil.which("octave-cli")
    if exe is None:
        pytest.skip("GNU Octave is not installed (Debian: apt-get install octave "
                    "octave-control; .ci/run installs it)")
    probe = subprocess.run([exe, "--no-gui", "--no-window-system", "--quiet", "--eval",
                            "pkg load control; disp(42)"], capture_output=True, text=True,
                           timeout=120)
    if "42" not in probe.stdout:
        pytest.skip(f"Octave's control package is not installed (octave-control): "
                    f"{probe.stderr.strip()[:200]}")
    return exe


def test_octave_builds_the_ss_object_with_python_poles_and_names(tmp_path, linear,
                                                                  nominal_model):
    exe = _octave_or_skip()
    sys, op = linear
    mat = E.save_linear_model(tmp_path / "aris.mat", sys, nominal_model, op)
    out = tmp_path / "octave.txt"
    script = f"""
        addpath('{E.matlab_dir()}');
        [G, info] = aris_load('{mat}');
        p = pole(G);
        f = fopen('{out}', 'w');
        fprintf(f, 'pole %.17g %.17g\\n', [real(p(:)) imag(p(:))]');
        for k = 1:numel(G.stname), fprintf(f, 'state %s\\n', G.stname{{k}}); end
        for k = 1:numel(G.inname), fprintf(f, 'input %s\\n', G.inname{{k}}); end
        for k = 1:numel(G.outname), fprintf(f, 'output %s\\n', G.outname{{k}}); end
        fprintf(f, 'sha256 %s\\n', info.model_sha256);
        fprintf(f, 'class %s\\n', class(G));
        fclose(f);
    """
    run = subprocess.run([exe, "--no-gui", "--no-window-system", "--quiet", "--eval", script],
                         capture_output=True, text=True, timeout=120)
    assert out.exists(), f"Octave failed:\n{run.stdout}\n{run.stderr}"
    rows = [line.split(" ", 1) for line in out.read_text().splitlines()]
    poles = np.array([complex(*map(float, v.split())) for k, v in rows if k == "pole"])
    got = {k: [v for kk, v in rows if kk == k] for k in ("state", "input", "output")}
    ours = np.linalg.eigvals(sys.A)
    key = np.lexsort
    poles = poles[key((poles.real, poles.imag))]
    ours = ours[key((ours.real, ours.imag))]
    scale = np.abs(ours).max()
    err = np.abs(poles - ours).max()
    print(f"Octave poles vs numpy: {len(poles)} poles, max |Δλ| = {err:.3e} "
          f"(|λ| up to {scale:.3f} rad/s)")
    assert len(poles) == 12 and err <= 1e-9 * max(1.0, scale)
    assert got["state"] == sys.state_labels
    assert got["input"] == sys.input_labels
    assert got["output"] == sys.output_labels
    assert dict(rows)["sha256"] == nominal_model.sha256
    assert dict(rows)["class"] == "ss"


def test_cli_linearize_writes_reduced_low_stiffness_model_and_refuses_overwrite(
        tmp_path, capsys, nominal_model):
    from aris_ctrl.cli import main

    out = tmp_path / "red.npz"
    argv = ["linearize", "--stiffness", "low", "--reduced-mass", "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "reduced mass" in text and "linearization" in text and str(out) in text
    sys, info = E.load_linear_model(out)
    assert info["reduced_mass"] == 1
    np.testing.assert_array_equal(info["stiffness"], np.full(48, 0.001))
    assert sys.nstates == 12 and sys.ninputs == 20 and sys.noutputs == 29
    # negligible joint springs, no link masses: the translational stiffness the rack feels
    # is the three umbilicals' 3 × 0.5 lbf/ft (isotropic), K = −m ∂v̇/∂r
    K = -nominal_model.flotor.mass * sys.A[6:9, 0:3]
    np.testing.assert_allclose(np.diag(K), 1.5, rtol=0.1)
    assert np.abs(K - np.diag(np.diag(K))).max() < 0.05
    before = out.read_bytes()
    assert main(argv) == 2 and out.read_bytes() == before
    assert "exists" in capsys.readouterr().err
    assert main(["linearize", "--out", str(tmp_path / "m.txt")]) == 2
    assert main(["linearize", "--stiffness", "1,2", "--out", str(tmp_path / "a.mat")]) == 2
    assert not (tmp_path / "a.mat").exists()
