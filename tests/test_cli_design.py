"""The main job end to end (synthesis without the long nonlinear validation, which
tests/test_validate.py covers): gain files and a report written, the second run uses the
model cache, outputs are not overwritten without --force, bad design files exit 2."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from aris_ctrl.cli import main

DESIGNS = Path(__file__).resolve().parents[1] / "designs"


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("design")
    shutil.copytree(DESIGNS.parent / "models", tmp / "models")
    (tmp / "designs").mkdir()
    shutil.copy(DESIGNS / "lqr_default.toml", tmp / "designs" / "lqr_default.toml")
    return tmp


def test_main_job_writes_gains_and_report_then_uses_the_cache(job, monkeypatch, capsys):
    monkeypatch.setenv("ARIS_CTRL_CACHE", str(job / "cache"))
    design = str(job / "designs" / "lqr_default.toml")
    # without the robust step only the linear isolation targets are judged: the retuned LQG
    # gives 10 Hz up on the rotations (its crossover sits near 20 Hz to survive the delay),
    # so the job exits 1 and names exactly those targets
    assert main(["design", design, "--no-validate", "--no-robustness", "--quiet"]) == 1
    first = capsys.readouterr().out
    assert "model miss" in first
    failed = [line for line in first.splitlines() if line.startswith("FAILED: ")]
    assert failed and all("at 10 Hz (linear" in line for line in failed)
    assert any(line.startswith("FAILED: isolation target: roll") for line in failed)
    out = job / "designs" / "out"
    for ext in ("npz", "mat", "json"):
        assert (out / f"lqr_default.{ext}").is_file()
    report = out / "lqr_default_report"
    assert {p.name for p in report.iterdir()} >= {"summary.md", "merits.json",
                                                  "transmissibility.png"}
    gains = json.loads((out / "lqr_default.json").read_text())
    assert gains["dt"] == pytest.approx(1e-3) and len(gains["input_names"]) == 17
    assert gains["provenance"]["gamma_optimal"] is None  # LQG: no γ optimum to record
    # --no-robustness: no robust step, so no verdicts anywhere and nothing it would draw
    assert "robustness" not in gains["provenance"]
    assert "robustness" not in json.loads((report / "merits.json").read_text())
    assert not {"disk_margin.png", "mu.png"} & {p.name for p in report.iterdir()}
    # an existing output is not overwritten without --force …
    assert main(["design", design, "--no-validate", "--no-robustness", "--quiet"]) == 2
    assert "exists" in capsys.readouterr().err
    # … and with it the second run loads the model from the cache
    assert main(["design", design, "--no-validate", "--no-robustness", "--quiet",
                 "--force"]) == 1
    assert "model hit" in capsys.readouterr().out
    # (a corrupt cache entry is rebuilt, never used: tests/test_cache.py)
    # the report can be rewritten from the gain file alone
    assert main(["report", str(out / "lqr_default.json"), "--out", str(job / "rep")]) == 0
    assert "lqr_default" in (job / "rep" / "summary.md").read_text()


#: A cheap robust-analysis step: the nominal member only, coarse margins, no μ.
CHEAP_ROBUSTNESS = "\n[robustness]\nvertices = false\nmu = false\nmargin_points = 20\n"


def test_main_job_with_a_short_nonlinear_validation(job, monkeypatch, capsys):
    """``design`` with its validation (one frequency, six axes, 2 s of broadband) and a
    cheap robust step: the nonlinear checks pass; the exit code is what the robust
    verdicts say (1 while the shipped design misses issue 13's margins, 0 once it meets
    them), each failed requirement printed by name; a report with the nonlinear results and
    both plots."""
    monkeypatch.setenv("ARIS_CTRL_CACHE", str(job / "cache"))
    text = (DESIGNS / "hinf_default.toml").read_text()
    old_f = "frequencies_hz = [0.01, 0.1, 1.0, 10.0, 100.0]"
    assert old_f in text and "duration_s = 60.0" in text
    short = job / "designs" / "hinf_short.toml"
    # the weighted sb10ad problem (loop_shaping = false: the file's [weights] at the
    # suboptimality it used to ship with), whose provenance this test reads below
    assert "\nloop_shaping = true" in text and "\nsuboptimality = 1.02 " in text
    text = text.replace("\nloop_shaping = true", "\nloop_shaping = false", 1).replace(
        "\nsuboptimality = 1.02 ", "\nsuboptimality = 1.2 ", 1)
    short.write_text(text.replace(old_f, "frequencies_hz = [0.1]")
                     .replace("duration_s = 60.0", "duration_s = 2.0")
                     .replace('name = "hinf_default"', 'name = "hinf_short"')
                     + CHEAP_ROBUSTNESS)
    code = main(["design", str(short), "--quiet"])
    out = capsys.readouterr().out
    assert "ISS requirement: worst band margin" in out
    merits_ = json.loads((job / "designs" / "out" / "hinf_short_report" / "merits.json"
                          ).read_text())
    rows = merits_["robustness"]["requirements"]
    assert {r["key"] for r in rows} >= {"nominal_input_alpha", "nominal_output_alpha",
                                        "nominal_loop_gain_db", "nominal_loop_phase_deg",
                                        "nominal_max_real_part", "nominal_min_damping",
                                        "nominal_peak_db"}
    failed = [r for r in rows if not r["passed"]]
    assert code == (1 if failed else 0)
    printed = [line for line in out.splitlines() if line.startswith("FAILED: ")]
    assert len(printed) == len(failed)  # only the robust verdicts fail; each named
    for r, line in zip(failed, printed, strict=True):
        assert line.startswith(f"FAILED: robustness, {r['where']}: {r['description']}")
    # the verdict's input margin is control.disk_margins' own on the files any tool reads
    # (the judged loop NAME_loop.npz and the gain file), on a dense grid about its minimum
    import control as ct
    import numpy as np

    from aris_ctrl.io.gains import read_gain_file

    folder = job / "designs" / "out"
    K, _ = read_gain_file(folder / "hinf_short.npz")
    with np.load(folder / "hinf_short_loop.npz", allow_pickle=True) as z:
        G = ct.ss(z["A"], z["B"], z["C"], z["D"])
    Gd = ct.sample_system(G, K.dt, method="zoh")
    L = -(ct.ss(K.A, K.B, K.C, K.D, K.dt) * ct.ss(Gd.A, Gd.B, Gd.C, Gd.D, K.dt))
    row = next(r for r in rows if r["key"] == "nominal_input_alpha")
    f0 = merits_["robustness"]["margins"]["sampled"]["input"]["frequency_hz"]
    f = np.logspace(np.log10(f0) - 0.05, np.log10(min(f0 * 10 ** 0.05, 499.9)), 25)
    alpha = np.asarray(ct.disk_margins(L, 2 * np.pi * f, skew=0.0, returnall=True)[0])
    assert alpha.min() == pytest.approx(row["value"], rel=0.02)
    assert row["passed"] == (row["value"] >= 0.5)
    report = job / "designs" / "out" / "hinf_short_report"
    assert {"requirement.png", "transmissibility.png"} <= {p.name for p in report.iterdir()}
    summary = (report / "summary.md").read_text()
    for part in ("## Isolation targets", "| 0.1 Hz | roll |", "nonlinear",
                 "## Robustness over the rattle space", "band centre"):
        assert part in summary, part
    merits = json.loads((report / "merits.json").read_text())
    nl = merits["validation"]["nonlinear_db"]["continuous"]
    assert len(nl) == 1 and max(nl[0]) < -20
    # the robust step's broadband run on the nonlinear plant at the worst member ([robustness]
    # nonlinear, on by default): with the nominal member alone it is the validation's own
    # broadband run (same plant, controller, spectrum and seed), so its ⅓-octave verdict is
    # the ISS requirement's; its four verdicts are requirements (exit code, report, gain file)
    worst = merits["robustness"]["nonlinear"]
    assert worst["member"] == {"kind": "nominal", "index": 0}
    assert worst["duration_s"] == pytest.approx(2.0, abs=2e-3)
    assert worst["requirement"]["worst_margin_db"] == pytest.approx(
        merits["requirement"]["worst_margin_db"], abs=1e-6)
    nl_rows = {r["key"]: r for r in rows if r["where"] == "nonlinear"}
    assert set(nl_rows) == {"nonlinear_iss", "nonlinear_rattle", "nonlinear_force",
                            "nonlinear_extension"}
    assert nl_rows["nonlinear_iss"]["value"] == worst["requirement"]["worst_margin_db"]
    assert nl_rows["nonlinear_iss"]["passed"] == worst["requirement"]["passed"]
    assert nl_rows["nonlinear_rattle"]["passed"] == (worst["margins"]["rattle_margin"] >= 0)
    assert "The nonlinear plant at the worst member" in summary
    # the gain file records the optimum sb10ad's bisection found beside the claim (at the
    # design's suboptimality 1.2, or sb10ad's documented 10 % steps above it) and the
    # achieved norm, which is never below the optimum
    prov = json.loads((job / "designs" / "out" / "hinf_short.json").read_text())["provenance"]
    ratio = prov["gamma_claimed"] / prov["gamma_optimal"]
    assert any(ratio == pytest.approx(1.2 * 1.1 ** j, rel=1e-9) for j in range(6))
    assert prov["hinf_achieved"] >= prov["gamma_optimal"]
    assert prov["robustness"]["nonlinear"]["requirement"] == worst["requirement"]


BAD = [  # (replace this, with that) in lqr_default.toml → the table and key named
    ('method = "lqg"', 'method = "magic"', "method"),
    ("sample_rate_hz = 1000.0", "sample_rate_hz = -5.0", "sample_rate_hz"),
    ('model = "../models/aris_nominal.toml"', 'model = "../models/none.toml"', "model"),
    ("force_per_ampere = 0.5", "force_per_ampere = 'half'", "force_per_ampere"),
    ("bandwidth_hz = 300.0", "bandwidth_hz = 0.0", "bandwidth_hz"),
    ("order = 1                 #", "order = 1.5               #", "order"),
    ("dc_gain = 1.0", "dc_gain = 5000.0", "dc_gain"),
    ("rotation = 0.1", "rotation = -0.1", "rotation"),
    ("rattle_space = 0.04", "rattle_space = 0", "rattle_space"),
    ("frequencies_hz = [0.01, 0.1, 1.0, 10.0, 100.0]", "frequencies_hz = []", "frequencies_hz"),
    ("[limits]", "[limits]\ncolour = 1", "colour"),
    ("delay_samples = 1.0", "delay_samples = -1.0", "delay_samples"),
    ("[limits]", "[robustness]\nmargin_points = 3\n[limits]", "margin_points"),
    ("[limits]", "[robustness]\nsamples = -2\n[limits]", "samples"),
    ("[limits]", "[robustness]\nvertices = 3\n[limits]", "vertices"),
    ("[limits]", "[robustness]\nnonlinear = 'yes'\n[limits]", "nonlinear"),
]


@pytest.mark.parametrize("old, new, key", BAD, ids=[b[2] for b in BAD])
def test_bad_design_file_exits_2_naming_file_and_key(job, capsys, old, new, key):
    """Each fault: exit 2, one line naming the file and the key, and nothing written."""
    bad = job / "designs" / f"bad_{key}.toml"
    text = (DESIGNS / "lqr_default.toml").read_text()
    assert old in text
    bad.write_text(text.replace(old, new, 1))
    assert main(["design", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert bad.name in err and repr(key)[1:-1] in err, err
    assert not (job / "designs" / "out" / f"{bad.stem}.npz").exists()
