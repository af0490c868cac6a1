"""``aris-design robustness``: a station record for the nonlinear run at the worst member,
and the interrupt (exit 130/143, nothing partial, no temporary file)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from aris_ctrl.cli import main

REPO = Path(__file__).resolve().parents[1]
DESIGN = REPO / "designs" / "hinf_default.toml"
STATOR = REPO / "designs" / "examples" / "stator_synthetic.csv"
#: The cheapest analysis: the nominal member only, a coarse margin grid, μ at 3 frequencies.
CHEAP = ["--samples", "0", "--no-vertices", "--mu-points", "2", "--margin-points", "10",
         "--quiet"]


@pytest.fixture(scope="module")
def gains(tmp_path_factory, nominal_plant):
    from aris_ctrl.design.job import run_design
    from aris_ctrl.design.spec import design_model, load_design
    from aris_ctrl.mechanics.plant_cache import load_or_build

    out = tmp_path_factory.mktemp("gains")
    plant = load_or_build(design_model(load_design(DESIGN)))
    rep = run_design(DESIGN, out, validate=False, plant=plant, robustness=False)
    return rep.files[0]


def test_stator_record_drives_the_nonlinear_run_at_the_worst_member(gains, tmp_path, capsys):
    """With ``--stator`` the broadband run at the worst member is the record's length (12 s,
    not the design's 60 s), and its ⅓-octave check starts at the band that length allows
    (4 / 12 s); the verdict rows are the exit code's."""
    from aris_ctrl.design.stator_record import load_stator_record

    out = tmp_path / "rob"
    code = main(["robustness", str(DESIGN), "--gains", str(gains), "--out", str(out),
                 "--stator", str(STATOR), *CHEAP])
    printed = capsys.readouterr().out
    res = json.loads((out / "robustness.json").read_text())
    nl = res["nonlinear"]
    record = load_stator_record(STATOR)
    assert record.duration_s == pytest.approx(12.0, abs=0.01)
    assert nl["spectrum"] == str(STATOR.resolve())
    assert nl["duration_s"] == pytest.approx(record.duration_s, abs=2e-3)
    centres = nl["requirement"]["band_centres_hz"]
    assert 4.0 / 12.0 / 2 ** (1 / 6) <= centres[0] <= 4.0 / 12.0 * 2 ** (1 / 3)
    keys = {r["key"]: r for r in res["requirements"]}
    assert {"nonlinear_iss", "nonlinear_rattle", "nonlinear_force"} <= set(keys)
    assert keys["nonlinear_iss"]["passed"] == nl["requirement"]["passed"]
    failed = [r for r in res["requirements"] if not r["passed"]]
    assert code == (1 if failed else 0)
    for r in failed:
        assert f"FAILED {r['where']}: {r['description']}" in printed
    assert "## The nonlinear plant at the worst member" in (out / "summary.md").read_text()


def test_signals_mid_run_exit_130_and_143_and_leave_nothing_behind(gains, tmp_path):
    """SIGTERM and SIGINT while the analysis runs (after its first step): exit 143 / 130,
    the line says nothing was written and no temporary file is left, in the process's
    TMPDIR or beside the target folder."""
    import signal

    from test_interrupts import _start, _wait_for

    from aris_ctrl.cli import interrupt

    outs = {s: tmp_path / f"out_{s.name}" for s in (signal.SIGTERM, signal.SIGINT)}
    runs = {s: _start(["robustness", str(DESIGN), "--gains", str(gains), "--out", str(o),
                       "--samples", "4", "--margin-points", "40"], tmp_path, s.name)
            for s, o in outs.items()}
    for s, (proc, err, _) in runs.items():
        _wait_for(err, "[1/", proc)  # the loop is built: the margins are being computed
        proc.send_signal(s)
    for s, (proc, err, tmpdir) in runs.items():
        proc.communicate(timeout=240)
        text = err.read_text()
        print(f"robustness ({s.name}): exit {proc.returncode}; stderr: "
              f"{text.strip().splitlines()[-1]}")
        assert proc.returncode == interrupt.SIGNALS[s]
        assert f"interrupted by {s.name}" in text and "Traceback" not in text
        assert "no output was written" in text and "no temporary files left" in text
        assert list(tmpdir.iterdir()) == []
        assert not outs[s].exists()
    left = sorted(p.name for p in tmp_path.iterdir())
    assert all(not n.startswith(".") for n in left), left  # no temporary folder beside
