"""Figures 4–9 reproduce the reference's findings (§7–9) with our models.

One :class:`PaperContext` for the module: each plant is built once and the nonlinear and
linear runs are shared by the figures, as ``aris-design paper`` does.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest

from aris_ctrl.paper import PaperContext, run_figures

FIGS = ["fig4", "fig5", "fig6", "fig7", "fig8", "fig9"]


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    ctx = PaperContext()
    out = tmp_path_factory.mktemp("paper")
    results = {r.name: r for r in run_figures(FIGS, out, ctx=ctx)}
    return ctx, out, results


def read_csv(path):
    """(merits from the '#' header as text, columns as float arrays)."""
    merits, rows = {}, []
    with open(path) as fh:
        lines = fh.read().splitlines()
    for line in lines:
        if line.startswith("# "):
            k, _, v = line[2:].partition(" = ")
            merits[k] = v
    body = [ln for ln in lines if not ln.startswith("#")]
    reader = csv.reader(body)
    head = next(reader)
    rows = [[float(v) if v else np.nan for v in r] for r in reader]
    cols = dict(zip(head, np.array(rows).T, strict=True))
    return merits, cols


def test_every_figure_writes_png_and_csv_with_merits(figures):
    _, out, results = figures
    for name in FIGS:
        r = results[name]
        assert r.png == out / f"{name}.png" and r.png.stat().st_size > 10_000
        assert r.png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        merits, cols = read_csv(r.csv)
        assert merits and "t" in cols and len(cols["t"]) == 1001
        assert any("(reference:" in v for v in merits.values()), name
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary left


def test_low_stiffness_run_is_shared_and_stops_at_full_extension(figures):
    ctx, _, results = figures
    low = ctx.runs[("nonlinear", "low", "constant")]  # the key figures 2 and 3 use
    assert low.event is not None and low.t[-1] < 10
    # the reference: full extension after ≈ 4.4 s, the mass centre ≈ 0.25 ft from home
    assert 3.5 < low.event.time < 5.5
    assert 0.15 < low.event.displacement < 0.35
    m = results["fig4"].merits
    assert m["full_extension_time_s"] == low.event.time
    # moderate stiffness: the motion is small by comparison (same window)
    assert m["moderate_over_low_peak_same_window"] < 0.25


def test_actuator_1_angles_against_the_small_angle_band(figures):
    _, out, results = figures
    m5, m7 = results["fig5"].merits, results["fig7"].merits
    _, c5 = read_csv(out / "fig5.csv")
    q5 = np.column_stack([c5[f"Q{j}"] for j in range(1, 7)])
    assert np.nanmax(np.abs(q5)) == pytest.approx(m5["actuator1_max_angle_rad"], rel=1e-8)
    exit_time = m5["actuator1_leaves_band_s"]
    if isinstance(exit_time, float):  # the band is left inside the run, near the event
        assert exit_time <= results["fig4"].merits["full_extension_time_s"]
    # some joint of the linkage that reaches full extension has left the band before it
    assert m5["any_angle_leaves_band_s"] < m5["full_extension_time_s"]
    # moderate stiffness: actuator 1 never beyond ±0.1 rad (reference fig. 7)
    assert m7["actuator1_max_angle_rad"] < 0.1 and m7["within_band"] is True
    assert m7["run_length_s"] == 10.0


def test_linear_models_track_the_nonlinear_model(figures):
    _, out, results = figures
    m6, m8, m9 = (results[n].merits for n in ("fig6", "fig8", "fig9"))
    # low stiffness: very good until full extension
    assert m6["max_deviation_relative_to_peak"] < 0.05
    assert m6["compared_over_s"] == pytest.approx(m6["full_extension_time_s"], abs=0.011)
    # moderate stiffness: a close match over the 10 s
    assert m8["max_deviation_relative_to_peak"] < 0.05 and m8["compared_over_s"] == 10.0
    # the merit is what the CSV's columns show
    _, c8 = read_csv(out / "fig8.csv")
    dev = np.abs(np.column_stack([c8[f"linear_{c}"] - c8[f"nonlinear_{c}"] for c in "xyz"]))
    assert np.nanmax(dev) == pytest.approx(m8["max_deviation_ft"], rel=1e-6)
    # reduced mass (fig. 9): little effect — its linear model misses the nonlinear model by
    # hardly more than the full linear model does, and differs from that one by less than
    # the link-mass fraction of the peak
    assert m9["max_deviation_relative_to_peak"] < 1.5 * m9[
        "full_linear_max_deviation_relative_to_peak"]
    assert 0 < m9["reduced_vs_full_linear_relative_to_peak"] < m9["link_mass_fraction"]
