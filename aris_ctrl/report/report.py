"""The design report folder: PNG plots and a Markdown summary with the figures of merit.

Written whole or not at all: everything goes to a temporary folder beside the target,
which replaces the target only when complete (and only with ``force`` if it exists).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..conventions import PASS_THROUGH_DB, TARGETS_DB
from ..errors import ArisError
from ..files import atomic_dir

__all__ = ["write_report", "write_plots", "design_figures", "reproducible_merits",
           "provenance_merits", "provenance_figures", "write_provenance_report",
           "ReportExistsError", "failed_checks", "requirement_line", "plot_transmissibility",
           "summary_markdown", "isolation_targets"]


class ReportExistsError(ArisError):
    """The report folder exists and ``force`` was not given."""


def _fmt(v, nd=1):
    return "—" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.{nd}f}"


def _nonlinear(merits: dict, loop: str = "continuous"):
    """Nonlinear-loop transmissibility (dB), frequencies × axes, or None (``loop``:
    ``continuous`` or ``sampled`` controller)."""
    nl = (merits.get("validation") or {}).get("nonlinear_db") or {}
    v = nl.get(loop)
    return None if v is None else [[np.nan if x is None else x for x in row] for row in v]




def isolation_targets(merits: dict) -> list[dict]:
    """The isolation targets, per frequency and axis: the value judged (nonlinear loop when
    validated, else the linear prediction of the sampled loop), the limit and the verdict;
    plus the quasi-static pass-through (linear, sampled loop)."""

    lin = merits["transmissibility_linear_db"]
    nonlin = _nonlinear(merits)
    rows = []
    for f, lim in TARGETS_DB.items():
        if f not in lin["freqs_hz"]:
            continue
        i = lin["freqs_hz"].index(f)
        for j, ax in enumerate(lin["axes"]):
            nv = None if nonlin is None else nonlin[i][j]
            v, src = (nv, "nonlinear") if nv is not None and np.isfinite(nv) else (
                lin["discrete"][i][j], "linear")
            rows.append({"freq_hz": f, "axis": ax, "db": v, "limit_db": lim, "source": src,
                         "met": bool(v <= lim)})
    pt = lin.get("pass_through_db")
    if pt is not None:
        for j, ax in enumerate(lin["axes"]):
            rows.append({"freq_hz": lin["pass_through_hz"], "axis": ax, "db": pt[j],
                         "limit_db": f"±{PASS_THROUGH_DB:g}", "source": "linear",
                         "met": bool(abs(pt[j]) <= PASS_THROUGH_DB)})
    return rows


def failed_checks(merits: dict) -> list[str]:
    """What the design's nonlinear validation, isolation targets and requirement check say
    failed."""
    out = [f"isolation target: {r['axis']} {r['db']:.1f} dB at {r['freq_hz']:g} Hz "
           f"({r['source']}; limit {r['limit_db']} dB)"
           for r in isolation_targets(merits) if not r["met"]]
    val = merits.get("validation") or {}
    rob = val.get("robustness") or {}
    if rob and not rob.get("max_real_part", -1) < 0:
        out.append(f"robustness: the loop linearized at {rob['worst_pose'][0]} "
                   f"{rob['worst_pose'][1]:+g} is unstable (Re λ = "
                   f"{rob['max_real_part']:.3g} 1/s)")
    for key in ("dwell_margins", "broadband_margins"):
        m = val.get(key) or {}
        if m.get("rattle_margin", 1) < 0:
            out.append(f"{key}: rattle space exceeded ({m['max_gap_ft']:.4g} ft > "
                       f"{m['rattle_space_ft']:.4g} ft)")
        if m.get("force_margin", 1) < 0:
            out.append(f"{key}: coil force limit exceeded ({m['max_force_lbf']:.4g} lbf > "
                       f"{m['force_limit_lbf']:.4g} lbf)")
        if m.get("full_extension"):
            out.append(f"{key}: a linkage reached full extension")
    req = merits.get("requirement")
    if req is not None and not req.get("passed", True):
        out.append(f"ISS requirement missed (worst band margin {req['worst_margin_db']:.1f} dB)")
    out += [requirement_line(r) for r in (merits.get("robustness") or {}).get("requirements", [])
            if not r["passed"]]
    return out


def _g(v, nd=4):
    if isinstance(v, bool) or v is None:
        return {True: "yes", False: "no", None: "—"}[v]
    if isinstance(v, int | float):
        return f"{v:.{nd}g}" if np.isfinite(v) else str(v)
    return str(v)


def requirement_line(r: dict) -> str:
    """One line for a robust-analysis requirement row
    (:func:`aris_ctrl.design.robustness.check_requirements`): which, the value, the limit,
    where."""
    at = f" at {r['at']}" if r.get("at") else ""
    lim = "" if r.get("limit") is None else f" (limit {_g(r['limit'])})"
    return f"robustness, {r['where']}: {r['description']} {_g(r['value'])}{lim}{at}"


def _transmissibility_table(merits: dict, loop: str = "continuous") -> list[str]:
    """Markdown rows: per axis and frequency, ``linear / nonlinear`` (dB) for the
    continuous or the sampled controller."""
    lin = merits["transmissibility_linear_db"]
    freqs, axes = lin["freqs_hz"], lin["axes"]
    lin_v = lin["continuous" if loop == "continuous" else "discrete"]
    nonlin = _nonlinear(merits, loop)
    lines = ["| axis | " + " | ".join(f"{f:g} Hz" for f in freqs) + " |",
             "|---|" + "---:|" * len(freqs)]
    for j, ax in enumerate(axes):
        cells = []
        for i in range(len(freqs)):
            nv = None if nonlin is None else nonlin[i][j]
            cells.append(f"{_fmt(lin_v[i][j])} / {_fmt(nv)}")
        lines.append(f"| {ax} | " + " | ".join(cells) + " |")
    return lines


def plot_transmissibility(merits: dict, path=None):
    """Per-axis transmissibility (dB) of a design's figures of merit: the linear prediction
    of the sampled loop and, where validated, the nonlinear loop's sine dwells.  Returns the
    figure (saved to ``path`` and closed when a path is given)."""
    import matplotlib.pyplot as plt

    lin = merits["transmissibility_linear_db"]
    freqs = np.asarray(lin["freqs_hz"])
    disc = np.asarray(lin["discrete"])
    nonlin = _nonlinear(merits)
    fig, axes = plt.subplots(2, 3, figsize=(11, 6), sharex=True)
    for j, (ax, name) in enumerate(zip(axes.ravel(), lin["axes"], strict=True)):
        ax.semilogx(freqs, disc[:, j], "o-", label="linear (sampled controller)")
        if nonlin is not None:
            ax.semilogx(freqs, np.asarray(nonlin, float)[:, j], "s", mfc="none", ms=9,
                        label="nonlinear loop (sine dwell)")
        ax.set_title(name)
        ax.grid(True, which="both", alpha=0.3)
        ax.axhline(-20, color="C3", ls=":", lw=1)
        ax.axhline(-60, color="C3", ls=":", lw=1)
        if j % 3 == 0:
            ax.set_ylabel("transmissibility (dB)")
        if j >= 3:
            ax.set_xlabel("frequency (Hz)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{merits['name']}: stator → flotor acceleration")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def reproducible_merits(merits: dict) -> dict:
    """``merits`` as the report folder holds them: the files' paths through
    :func:`~aris_ctrl.io.reproducible.stable_path` and, when ``SOURCE_DATE_EPOCH`` is set,
    without wall-clock durations (:func:`~aris_ctrl.io.reproducible.strip_volatile`), so that
    the same design gives the same bytes."""
    from ..io.reproducible import stable_path, strip_volatile

    return strip_volatile({**merits, "files": [stable_path(f) for f in merits.get("files", [])]})


def design_figures(report, merits: dict | None = None) -> dict:
    """The design's pictures, name → :class:`matplotlib.figure.Figure`:
    ``transmissibility.png`` (the dense curve, the passive plant, the envelope over the
    uncertainty set when the robust analysis ran, the dwells as markers),
    ``loop_shapes.png`` (S, T, KS against the inverse weights) and, with the robust
    analysis, ``disk_margin.png`` and ``mu.png`` (:mod:`aris_ctrl.report.robustness`).  What
    the report folder holds and the design notebooks show."""
    from . import robustness as RB

    merits = report.figures_of_merit() if merits is None else merits
    dp, name, rob = report.design_plant, report.spec.name, report.robustness
    lin = merits["transmissibility_linear_db"]
    curves = RB.dense_transmissibility(dp, report.controller_d, extra_hz=lin["freqs_hz"])
    val = merits.get("validation") or {}
    nonlin = None
    if val.get("nonlinear_db"):
        nonlin = {"freqs_hz": val["freqs_hz"], **val["nonlinear_db"]}
    env = None
    if rob is not None:
        S = rob["sampled"]
        env = {"freqs_hz": S.freqs_hz, "min": S.envelope_db["min"], "max": S.envelope_db["max"]}
    figs = {"transmissibility.png": RB.plot_transmissibility_dense(
        curves, name, linear_db=lin, nonlinear_db=nonlin, envelope=env)}
    res = report.result
    if res.controller is not None and not res.state_feedback:
        shapes = RB.loop_shapes(dp, res.controller, gamma=res.hinf)
        figs["loop_shapes.png"] = RB.plot_loop_shapes(shapes, name)
    if rob is not None:
        figs["disk_margin.png"] = RB.plot_disk_margins(rob["margins"], name)
        if rob["mu"] is not None:
            figs["mu.png"] = RB.plot_mu(rob["mu"], name)
    return figs


def write_plots(report, merits: dict, folder) -> list[str]:
    """:func:`design_figures` saved in ``folder`` (each file whole); returns their names."""
    from .robustness import save

    names = []
    for name, fig in design_figures(report, merits).items():
        save(fig, Path(folder) / name)
        names.append(name)
    return names


def write_report(report, out_dir, force: bool = False) -> Path:
    """Write ``out_dir`` (PNG plots, ``summary.md``, ``merits.json``) for a
    :class:`aris_ctrl.design.job.DesignReport`.

    Byte-reproducible under ``SOURCE_DATE_EPOCH`` (:func:`reproducible_merits`; the PNGs'
    only metadata is matplotlib's ``Software`` text, no time stamp)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not force:
        raise ReportExistsError(f"{out_dir} exists (use --force to overwrite)")
    merits = reproducible_merits(report.figures_of_merit())
    with atomic_dir(out_dir) as tmp:
        pngs = write_plots(report, merits, tmp)
        if report.requirement is not None:
            from ..design.requirements import plot_requirement

            plot_requirement(report.requirement, tmp / "requirement.png")
            pngs.append("requirement.png")
        (tmp / "merits.json").write_text(json.dumps(merits, indent=1))
        (tmp / "summary.md").write_text(summary_markdown(merits, pngs))
    return out_dir


def provenance_merits(prov: dict, gain_file) -> dict:
    """The figures of merit a gain file's provenance holds (:func:`aris_ctrl.design.job.
    run_design` writes them), in the form :func:`summary_markdown` reads: the synthesis
    claims, margins, linear transmissibility, validation, ISS requirement and — when the
    design job ran its robust step — the robust analysis's summary (``robustness``, without
    the curves the plots are drawn from)."""
    merits = {"name": prov.get("design", Path(gain_file).stem), "method": prov.get("method"),
              "gamma_claimed": prov.get("gamma_claimed"), "norm": prov.get("norm_achieved"),
              "norm_type": prov.get("norm_type"), "margins": prov.get("margins", {}),
              "transmissibility_linear_db": prov["transmissibility_linear_db"],
              "validation": prov.get("validation"), "requirement": prov.get("requirement"),
              "files": [str(gain_file)]}
    if prov.get("loop_shaping"):
        merits["solver"] = prov["loop_shaping"]
    rob = prov.get("robustness")
    if rob and "margins" in rob:  # gain files before the whole summary was kept: no section
        merits["robustness"] = {k: v for k, v in rob.items() if k != "curves"}
    return merits


def _floats(v) -> np.ndarray:
    """A JSON list (``null`` for a non-finite number) as floats (``nan``)."""
    return np.array([math.nan if x is None else x for x in v], float)


def provenance_figures(prov: dict) -> dict:
    """The robustness plots redrawn from a gain file's provenance (its ``robustness``
    ``curves``, :func:`aris_ctrl.design.job.robustness_curves`): ``disk_margin.png`` and,
    when μ was computed, ``mu.png`` — the same functions as the design report's
    (:mod:`aris_ctrl.report.robustness`).  Empty when the gain file keeps no curves."""
    from . import robustness as RB

    curves = (prov.get("robustness") or {}).get("curves")
    if not curves:
        return {}
    name = prov.get("design", "")
    margins = {loop: {"curves": {k: (_floats(v) if isinstance(v, list) else v)
                                 for k, v in c.items()}}
               for loop, c in curves["margins"].items()}
    figs = {"disk_margin.png": RB.plot_disk_margins(margins, name)}
    mu = curves.get("mu")
    if mu:
        figs["mu.png"] = RB.plot_mu({k: (_floats(v) if isinstance(v, list) else v)
                                     for k, v in mu.items()}, name)
    return figs


def write_provenance_report(prov: dict, gain_file, out_dir, force: bool = False) -> Path:
    """Write ``out_dir`` (``summary.md``, ``merits.json`` and the robustness plots) from a
    gain file's provenance alone (``aris-design report NAME.json``): the summary's sections
    as the design job wrote them, the robustness section (tables, the nonlinear run at the
    worst member) and :func:`provenance_figures`.  Whole or not at all, like
    :func:`write_report`."""
    from .robustness import save

    out_dir = Path(out_dir)
    if out_dir.exists() and not force:
        raise ReportExistsError(f"{out_dir} exists (use --force to overwrite)")
    merits = reproducible_merits(provenance_merits(prov, gain_file))
    with atomic_dir(out_dir) as tmp:
        pngs = []
        for name, fig in provenance_figures(prov).items():
            save(fig, tmp / name)
            pngs.append(name)
        (tmp / "merits.json").write_text(json.dumps(merits, indent=1))
        (tmp / "summary.md").write_text(summary_markdown(merits, pngs))
    return out_dir


def ncf_line(m: dict) -> str:
    """The H∞ loop-shaping claim and its check, or ``""`` for other designs.

    Parameters
    ----------
    m : dict
        Figures of merit (``DesignReport.figures_of_merit``); the loop-shaping route's
        ``solver`` holds ``ncf_gamma`` (claimed), ``gamma_min`` and ``ncf_margin`` (b, recomputed
        from the closed loop).

    References
    ----------
    McFarlane, D. and Glover, K. (1992), IEEE Trans. Autom. Control 37(6), 759–769.
    """
    sol = m.get("solver") or {}
    if sol.get("ncf_margin") is None:
        return ""
    b = sol["ncf_margin"]
    return (f"loop shaping (normalised coprime factors): γ claimed {_fmt(sol.get('ncf_gamma'), 4)}"
            f" (γ_min {_fmt(sol.get('gamma_min'), 4)}), achieved 1/b {_fmt(1.0 / b, 4)} "
            f"(stability margin b = {_fmt(b, 3)}); the weighted plant's norm above is not "
            f"what this design minimises")


def summary_markdown(m: dict, pngs: list[str]) -> str:
    lines = [f"# Design report: {m['name']}", "",
             f"Method **{m['method']}**; γ claimed {_fmt(m.get('gamma_claimed'), 4)}, "
             f"closed-loop norm "
             f"achieved {_fmt(m.get('norm'), 4)} ({m.get('norm_type', '')}).", ""]
    ncf = ncf_line(m)
    if ncf:
        lines += [ncf + ".", ""]
    mg = m.get("margins") or {}
    if mg:
        lines += ["## Stability margins", "", "| margin | value |", "|---|---:|"]
        lines += [f"| {k} | {v:.4g} |" for k, v in mg.items() if isinstance(v, int | float)]
        lines.append("")
    lines += ["## Transmissibility (dB): linear / nonlinear", "",
              "Continuous controller (nonlinear: sine dwells on the nonlinear plant):", ""]
    lines += _transmissibility_table(m, "continuous")
    lines += ["", "Sampled controller behind a zero-order hold (nonlinear dwells at ≥ 1 Hz):",
              ""]
    lines += _transmissibility_table(m, "sampled")
    lines.append("")
    lines += ["## Isolation targets", "", "| frequency | axis | dB | limit | from | met |",
              "|---:|---|---:|---:|---|---|"]
    lines += [f"| {r['freq_hz']:g} Hz | {r['axis']} | {_fmt(r['db'])} | {r['limit_db']} | "
              f"{r['source']} | {'yes' if r['met'] else '**no**'} |"
              for r in isolation_targets(m)]
    lines.append("")
    req = m.get("requirement")
    if req:
        lines += ["## ISS vibratory requirement (⅓-octave bands, broadband nonlinear run)", ""]
        worst = req.get("worst_margin_db")
        lines.append(f"Worst band margin: {_fmt(worst, 1)} dB; all bands met: "
                     f"{req.get('passed')}.")
        lines += ["", "| band centre (Hz) | limit (µg) | RMS x / y / z (µg) | margin (dB) |",
                  "|---:|---:|---:|---:|"]
        for fc, lim, rms, mar in zip(req["band_centres_hz"], req["limit_ug"], req["rms_ug"],
                                     req["margin_db"], strict=True):
            lines.append(f"| {fc:.3g} | {lim:.3g} | " + " / ".join(f"{v:.3g}" for v in rms)
                         + f" | {min(mar):.1f} |")
        lines.append("")
    if m.get("robustness"):
        from .robustness import robustness_markdown

        lines += ["## Robustness (issue 13): margins, the uncertainty set, μ", ""]
        lines += robustness_markdown(m["robustness"], level=3)
    val = m.get("validation") or {}
    rob = val.get("robustness") or {}
    if rob:
        lines += ["## Robustness over the rattle space", "",
                  f"The continuous loop linearized (exact AD of the nonlinear plant) at rest "
                  f"at ±{rob['translation_ft']:g} ft and ±{rob['rotation_rad']:g} rad on each "
                  f"axis: largest Re λ {rob['max_real_part']:.4g} 1/s (at "
                  f"{rob['worst_pose'][0]} {rob['worst_pose'][1]:+g}); at home "
                  f"{rob['home']:.4g} 1/s.", ""]
    for key in ("dwell_margins", "broadband_margins"):
        if val.get(key):
            lines += [f"## Nonlinear validation: {key.replace('_', ' ')}", "", "```",
                      json.dumps(val[key], indent=1), "```", ""]
    lines += ["## Times (s)", "", "```", json.dumps(m.get("times_s", {}), indent=1), "```", ""]
    lines += ["## Files", ""] + [f"- `{f}`" for f in m.get("files", [])] + [""]
    lines += [f"![{p}]({p})" for p in pngs] + [""]
    return "\n".join(lines)
