"""The design report's robustness section and pictures: the data behind the plots checked
against independent routes (S + T = I, KS = K·S_o from the controller's own response, the
dense transmissibility through the design plant's own sampled-loop values at the dwell
frequencies, the passive plant's direct feedthrough at 10 Hz), the section's tables, and
the folder's bytes reproducible under SOURCE_DATE_EPOCH with the robust analysis in it."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from aris_ctrl.report import robustness as RB

REPO = Path(__file__).resolve().parents[1]
DESIGN = REPO / "designs" / "hinf_default.toml"


@pytest.fixture(scope="module")
def job(tmp_path_factory, nominal_plant):
    """hinf_default with a cheap robust step: the nominal member only, μ at 3 frequencies."""
    from aris_ctrl.design.job import run_design
    from aris_ctrl.design.spec import RobustnessSpec, load_design

    spec = dataclasses.replace(load_design(DESIGN), robustness=RobustnessSpec(
        vertices=False, samples=0, mu_points=2, margin_points=20))
    out = tmp_path_factory.mktemp("report_rob")
    rep = run_design(spec, out, validate=False, plant=nominal_plant)
    return out, rep


def test_s_plus_t_is_identity_and_ks_is_k_times_output_sensitivity(job):
    _, rep = job
    dp, K = rep.design_plant, rep.result.controller
    G = dp.P[list(dp.P.output_labels)[-dp.nmeas:], list(dp.P.input_labels)[-dp.ncon:]]
    f = np.array([1e-3, 0.05, 1.0, 30.0, 300.0])
    H = RB.sensitivities(G, K, f)
    for side, n in (("i", dp.ncon), ("o", dp.nmeas)):
        total = H[f"S_{side}"] + H[f"T_{side}"]
        np.testing.assert_allclose(total, np.repeat(np.eye(n)[:, :, None], len(f), axis=2),
                                   atol=1e-7)
    Kw = np.asarray(K.frequency_response(2 * np.pi * f).complex)
    for k in range(len(f)):  # relative to the product's scale (spectral norms)
        ref = Kw[:, :, k] @ H["S_o"][:, :, k]
        scale = np.linalg.norm(Kw[:, :, k], 2) * np.linalg.norm(H["S_o"][:, :, k], 2)
        assert np.linalg.norm(H["KS"][:, :, k] - ref, 2) <= 1e-6 * scale, f[k]
        assert np.linalg.norm(ref, 2) > 1e-3 * scale  # not a comparison of two zeros
    shapes = RB.loop_shapes(dp, K, gamma=rep.result.hinf, n=40)
    s0 = np.linalg.svd(RB.sensitivities(G, K, shapes["freqs_hz"][:1])["S_i"][:, :, 0],
                       compute_uv=False)
    np.testing.assert_allclose(shapes["sv"]["S_i"][0], s0, rtol=1e-9)
    assert shapes["sv"]["T_o"].shape == (40, dp.ncon)


def test_dense_transmissibility_passes_through_the_dwell_values(job):
    """The continuous curve at the dwell frequencies equals the design plant's own
    sampled-loop prediction (DesignPlant.transmissibility: another interconnection); the
    passive plant's 10-Hz feedthrough is the linkages' inertia (issue 13: −58 dB in x,
    −45 dB in roll)."""
    _, rep = job
    lin = rep.transmissibility
    c = RB.dense_transmissibility(rep.design_plant, rep.controller_d,
                                  extra_hz=lin["freqs_hz"])
    assert c["freqs_hz"][0] == pytest.approx(1e-3) and c["freqs_hz"][-1] == pytest.approx(500)
    assert len(c["freqs_hz"]) >= 800 and np.all(np.diff(c["freqs_hz"]) > 0)
    idx = [int(np.flatnonzero(c["freqs_hz"] == f)[0]) for f in lin["freqs_hz"]]
    np.testing.assert_allclose(c["closed_db"][idx], np.asarray(lin["discrete"]), atol=1e-6)
    i10 = idx[lin["freqs_hz"].index(10.0)]
    assert c["passive_db"][i10, 0] == pytest.approx(-58, abs=1.5)
    assert c["passive_db"][i10, 3] == pytest.approx(-45, abs=1.5)


def test_report_has_the_robustness_section_and_same_bytes_under_source_date_epoch(
        job, tmp_path, monkeypatch):
    from aris_ctrl.report.report import write_report

    _, rep = job
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    a, b = write_report(rep, tmp_path / "a"), write_report(rep, tmp_path / "b")
    names = sorted(p.name for p in a.iterdir())
    assert {"transmissibility.png", "loop_shapes.png", "disk_margin.png", "mu.png",
            "summary.md", "merits.json"} <= set(names)
    for n in names:
        assert hashlib.sha256((a / n).read_bytes()).digest() == \
            hashlib.sha256((b / n).read_bytes()).digest(), n
    text = (a / "summary.md").read_text()
    merits = json.loads((a / "merits.json").read_text())
    rob = merits["robustness"]
    for part in ("## Robustness (issue 13)", "### Nominal margins", "| sampled |",
                 "Loop at a time", "Parameter vectors of the worst cases", "### μ",
                 "### Requirements (issue 13)", "![mu.png](mu.png)"):
        assert part in text, part
    assert f"peak μ = {rob['mu']['rs_peak']:.4g}" in text
    a_in = rob["margins"]["sampled"]["input"]["alpha"]
    assert f"| sampled | {a_in:.3g} " in text
    row = next(r for r in rob["requirements"] if r["key"] == "nominal_input_alpha")
    assert row["value"] == a_in and row["passed"] == (a_in >= 0.5)
    prov = json.loads(next(p for p in rep.files if p.suffix == ".json").read_text())
    assert prov["provenance"]["robustness"]["requirements"] == rob["requirements"]


def test_report_from_the_gain_file_redraws_the_robustness_section(job, tmp_path, monkeypatch):
    """``aris-design report NAME.json`` from the gain file alone: the robustness section is
    the design job's own, line for line (margins, the worst cases and their parameter
    vectors, μ, the requirements), and the disk-margin and μ plots are redrawn from the
    curves the gain file keeps — which are the analysis's own numbers — to the same bytes."""
    from aris_ctrl.cli import main
    from aris_ctrl.report.report import write_report

    _, rep = job
    gain = next(p for p in rep.files if p.suffix == ".json")
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    ref = write_report(rep, tmp_path / "ref")
    again = tmp_path / "again"
    assert main(["report", str(gain), "--out", str(again)]) == 0

    def section(folder):
        text = (folder / "summary.md").read_text()
        i = text.index("## Robustness (issue 13)")
        return text[i:text.index("\n## ", i + 1)]
    assert "### Nominal margins" in section(again) and "### μ" in section(again)
    assert section(again) == section(ref)
    for name in ("disk_margin.png", "mu.png"):
        assert (again / name).read_bytes() == (ref / name).read_bytes(), name
        assert f"![{name}]({name})" in (again / "summary.md").read_text()
    curves = json.loads(gain.read_text())["provenance"]["robustness"]["curves"]
    rob = rep.robustness
    mine = rob["margins"]["sampled"]["curves"]
    assert np.array(curves["margins"]["sampled"]["input_alpha"], float) == pytest.approx(
        np.asarray(mine["input_alpha"], float))
    assert np.array(curves["mu"]["mu_rs"], float) == pytest.approx(
        np.asarray(rob["mu"]["mu_rs"], float))
    assert max(curves["mu"]["mu_rs"]) == pytest.approx(rob["mu"]["rs_peak"])
    merits = json.loads((again / "merits.json").read_text())
    assert merits["robustness"]["requirements"] == json.loads(
        (ref / "merits.json").read_text())["robustness"]["requirements"]
    assert "curves" not in merits["robustness"]
    # without --force an existing folder is kept: exit 2, nothing rewritten
    before = (again / "summary.md").read_bytes()
    assert main(["report", str(gain), "--out", str(again)]) == 2
    assert (again / "summary.md").read_bytes() == before
