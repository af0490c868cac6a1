"""Figures 4–9: stiffness, the small-angle band, and the linearized models (reference §7–9).

All use the reference's constant test input (1 lbf along F1 at 0.5 ft along F1, F2, F3
from the mass centre) on a 10-s grid of 0.01 s.  The nonlinear runs are
:func:`aris_ctrl.analysis.simulate.simulate` at negligible ("low", 0.001 lbf·ft/rad) and moderate
(1 lbf·ft/rad) joint stiffness; the low-stiffness run stops where a linkage reaches full
extension (``result.event``), and every comparison with it is over that run.  The linear
models are :func:`aris_ctrl.analysis.linearize.linearize` about home at the same stiffness, driven
on the same grid by :func:`control.forced_response` (exact for a constant input).

Figures of merit (each CSV's ``#`` header, beside the reference's words):

* fig4 — the full-extension event (time, actuator, CoM displacement) and how small the
  moderate-stiffness motion is against the low-stiffness one;
* fig5 — when actuator 1's angles leave ±0.2 rad at low stiffness (and when any of the
  48 angles does);
* fig6, fig8 — the largest linear–nonlinear deviation of the CoM displacement relative to
  its peak, at low and at moderate stiffness;
* fig7 — the largest actuator-1 angle at moderate stiffness;
* fig9 — the reduced-mass linear model against the full nonlinear model (and against the
  full linear model: the effect of the arm and pushrod masses alone).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..analysis.linearize import linearize
from ..analysis.simulate import SimulationResult, simulate
from . import FigureResult, PaperContext, figure, test_input, write_csv

GRID = np.linspace(0.0, 10.0, 1001)
#: The small-angle band of the reference's figures 5 and 7, rad.
BAND = 0.2
_XYZ = ("x", "y", "z")


# --------------------------------------------------------------------------- shared runs
def nonlinear_run(ctx: PaperContext, variant: str) -> SimulationResult:
    """The nonlinear model under the constant test input (the low run is shared with
    figures 2 and 3)."""
    return ctx.cached(("nonlinear", variant, "constant"),
                      lambda: simulate(ctx.plant(variant), GRID, test_input("constant"),
                                       stiffness=ctx.stiffness(variant)))


def linear_model(ctx: PaperContext, variant: str, reduced_mass: bool = False):
    """The linearized (optionally reduced-mass) model about home at a stiffness variant."""
    return ctx.cached(("linear-model", variant, reduced_mass),
                      lambda: linearize(ctx.plant(variant, reduced_mass),
                                        stiffness=ctx.stiffness(variant)))


def linear_run(ctx: PaperContext, variant: str, reduced_mass: bool = False) -> dict:
    """The linear model's response to the constant test input on :data:`GRID`:
    ``{"t": (N,), "y": {output name: (N,)}}``."""

    def make():
        import control as ct

        sys = linear_model(ctx, variant, reduced_mass)
        U = np.zeros((sys.ninputs, len(GRID)))
        for name, sig in test_input("constant").items():
            U[sys.input_labels.index(name)] = sig(GRID)
        res = ct.forced_response(sys, GRID, U)
        Y = np.asarray(res.outputs)
        return {"t": GRID, "y": dict(zip(sys.output_labels, Y, strict=True))}

    return ctx.cached(("linear", variant, reduced_mass, "constant"), make)


def _r(lin: dict, n: int | None = None) -> np.ndarray:
    return np.column_stack([lin["y"][c] for c in _XYZ])[:n]


def _deviation(r_a: np.ndarray, r_b: np.ndarray) -> tuple[np.ndarray, float]:
    """Per-time largest |Δ| over x, y, z, and the peak |component| of ``r_b``."""
    n = min(len(r_a), len(r_b))
    return np.abs(r_a[:n] - r_b[:n]).max(axis=1), float(np.abs(r_b[:n]).max())


def _first_exit(t: np.ndarray, q: np.ndarray, band: float = BAND):
    """First time any column of ``q`` leaves ±band (linear interpolation between
    samples), and the column; ``(None, None)`` when none does."""
    out = np.abs(q) > band
    rows = np.flatnonzero(out.any(axis=1))
    if len(rows) == 0:
        return None, None
    k = int(rows[0])
    j = int(np.flatnonzero(out[k])[0])
    if k == 0:
        return float(t[0]), j
    a, b = abs(q[k - 1, j]), abs(q[k, j])
    return float(t[k - 1] + (band - a) / (b - a) * (t[k] - t[k - 1])), j


def _event_merits(res: SimulationResult) -> dict:
    if res.event is None:
        return {"full_extension": "none within the run"}
    ev = res.event
    return {"full_extension_time_s": ev.time, "full_extension_actuator": ev.actuator,
            "full_extension_displacement_ft": ev.displacement}


def _mark_event(ax, res: SimulationResult, y=None, label=True, offset=(-170, -10)) -> None:
    if res.event is None:
        return
    ev = res.event
    ax.axvline(ev.time, color="k", ls=":", lw=1)
    if label:
        y = res.r[-1, 0] if y is None else y
        ax.annotate(f"actuator {ev.actuator} at full extension\n"
                    f"t = {ev.time:.2f} s, |r| = {ev.displacement:.3f} ft",
                    (ev.time, y), xytext=offset, textcoords="offset points",
                    fontsize=8, arrowprops={"arrowstyle": "->"})


def _save(fig, out_dir: Path, name: str) -> Path:
    import matplotlib.pyplot as plt

    png = out_dir / f"{name}.png"
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def _subplots(n=1, height=4.2):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(n, 1, figsize=(8, height * n if n > 1 else height),
                             sharex=True, squeeze=False)
    return fig, list(axes[:, 0])


# --------------------------------------------------------------------------- figures
@figure("fig4", "Low versus moderate actuator spring stiffness (constant test input)")
def fig4(ctx: PaperContext, out_dir: Path) -> FigureResult:
    low, mod = nonlinear_run(ctx, "low"), nonlinear_run(ctx, "moderate")
    n = len(low.t)
    peak_low = float(np.abs(low.r).max())
    peak_mod_window = float(np.abs(mod.r[:n]).max())
    merits = {**_event_merits(low),
              "peak_displacement_low_ft": peak_low,
              "peak_displacement_moderate_ft": float(np.abs(mod.r).max()),
              "moderate_over_low_peak_same_window": peak_mod_window / peak_low,
              "low_run_length_s": float(low.t[-1]), "moderate_run_length_s": float(mod.t[-1])}
    reference = {"moderate_over_low_peak_same_window": "motion at moderate stiffness is "
                                                       "relatively small by comparison",
                 "full_extension_time_s": "≈ 4.4", "full_extension_displacement_ft": "≈ 0.25"}
    fig, (ax,) = _subplots()
    for j, c in enumerate(_XYZ):
        ax.plot(low.t, low.r[:, j], color=f"C{j}", lw=2, label=f"low stiffness {c}")
        ax.plot(mod.t, mod.r[:, j], "--", color=f"C{j}", lw=1.3,
                label=f"moderate stiffness {c}")
    if low.event is not None:
        j = int(np.argmax(np.abs(low.r[-1])))
        ax.plot(low.t[-1], low.r[-1, j], "kx", ms=9)
        _mark_event(ax, low, low.r[-1, j], offset=(30, -30))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("CoM displacement (ft, rack axes)")
    ax.set_title("Fig. 4: nonlinear model, low (0.001) vs moderate (1 lbf·ft/rad) stiffness")
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=2, fontsize=7, loc="center right")
    png = _save(fig, out_dir, "fig4")
    cols = {"t": GRID}
    cols.update({f"low_{c}": low.r[:, j] for j, c in enumerate(_XYZ)})
    cols.update({f"moderate_{c}": mod.r[:, j] for j, c in enumerate(_XYZ)})
    csv = write_csv(out_dir / "fig4.csv", merits, reference, cols)
    return FigureResult("fig4", png, csv, merits, reference)


def _angles_figure(ctx: PaperContext, out_dir: Path, variant: str, name: str, title: str,
                   merits: dict, reference: dict) -> FigureResult:
    res = nonlinear_run(ctx, variant)
    lin = linear_run(ctx, variant)
    q = res.q[:, 0:6]
    fig, (ax,) = _subplots(height=4.6)
    for j in range(6):
        ax.plot(res.t, q[:, j], color=f"C{j}", lw=2, label=f"Q{j + 1}")
        ax.plot(lin["t"], lin["y"][f"Q{j + 1}"], ":", color=f"C{j}", lw=1)
    ax.plot([], [], "k:", lw=1, label="linear model")
    for s in (-BAND, BAND):
        ax.axhline(s, color="r", ls="--", lw=1.2)
    for s in (-BAND / 2, BAND / 2):
        ax.axhline(s, color="r", ls=":", lw=0.8, alpha=0.6)
    ax.axhspan(-BAND, BAND, color="g", alpha=0.06, label=f"±{BAND} rad small-angle band")
    _mark_event(ax, res, label=False)
    ax.set_ylim(-1.6 * BAND, 1.6 * BAND)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("actuator 1 joint angle (rad)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=4, fontsize=7, loc="lower left")
    png = _save(fig, out_dir, name)
    cols = {"t": lin["t"]}
    cols.update({f"Q{j + 1}": q[:, j] for j in range(6)})
    cols.update({f"linear_Q{j + 1}": lin["y"][f"Q{j + 1}"] for j in range(6)})
    csv = write_csv(out_dir / f"{name}.csv", merits, reference, cols)
    return FigureResult(name, png, csv, merits, reference)


@figure("fig5", "Actuator 1 angles against the ±0.2 rad small-angle band, low stiffness")
def fig5(ctx: PaperContext, out_dir: Path) -> FigureResult:
    res = nonlinear_run(ctx, "low")
    lin = linear_run(ctx, "low")
    t_out, j = _first_exit(res.t, res.q[:, 0:6])
    merits: dict = {}
    if t_out is None:
        merits["actuator1_leaves_band_s"] = (f"not within the run (it stops at full extension "
                                             f"of actuator {res.event.actuator} at "
                                             f"{res.event.time:.3f} s)" if res.event else
                                             "never")
    else:
        merits["actuator1_leaves_band_s"] = t_out
        merits["actuator1_leaves_band_angle"] = f"Q{j + 1}"
    merits["actuator1_max_angle_rad"] = float(np.abs(res.q[:, 0:6]).max())
    t_any, j_any = _first_exit(res.t, res.q)
    if t_any is not None:
        merits["any_angle_leaves_band_s"] = t_any
        merits["any_angle_leaves_band"] = (f"actuator {j_any // 6 + 1} "
                                           f"Q{j_any % 6 + 1} (Q{j_any + 1})")
    t_lin, j_lin = _first_exit(lin["t"], np.column_stack([lin["y"][f"Q{k + 1}"]
                                                          for k in range(6)]))
    merits["linear_actuator1_leaves_band_s"] = t_lin if t_lin is not None else "never in 10 s"
    merits.update(_event_merits(res))
    reference = {"actuator1_leaves_band_s": "≈ 4.4", "full_extension_time_s": "≈ 4.4"}
    return _angles_figure(ctx, out_dir, "low", "fig5",
                          "Fig. 5: actuator 1 angles vs the ±0.2 rad band, low stiffness "
                          "(dotted: linear)", merits, reference)


@figure("fig7", "Actuator 1 angles against the ±0.2 rad small-angle band, moderate stiffness")
def fig7(ctx: PaperContext, out_dir: Path) -> FigureResult:
    res = nonlinear_run(ctx, "moderate")
    q = res.q[:, 0:6]
    k = int(np.argmax(np.abs(q).max(axis=0)))
    merits = {"actuator1_max_angle_rad": float(np.abs(q).max()),
              "actuator1_max_angle": f"Q{k + 1}",
              "within_band": bool(np.abs(q).max() <= BAND),
              "max_angle_any_actuator_rad": float(np.abs(res.q).max()),
              "run_length_s": float(res.t[-1]), **_event_merits(res)}
    reference = {"actuator1_max_angle_rad": "< 0.1 (never beyond ±0.1 rad)",
                 "within_band": "True"}
    return _angles_figure(ctx, out_dir, "moderate", "fig7",
                          "Fig. 7: actuator 1 angles vs the ±0.2 rad band, moderate stiffness "
                          "(dotted: linear)", merits, reference)


def _linear_vs_nonlinear(ctx: PaperContext, out_dir: Path, name: str, title: str,
                         variant: str, reduced_mass: bool, reference: dict,
                         extra: dict | None = None) -> FigureResult:
    res = nonlinear_run(ctx, variant)
    lin = linear_run(ctx, variant, reduced_mass)
    n = len(res.t)
    r_lin = _r(lin)
    dev, peak = _deviation(r_lin, res.r)
    merits = {"max_deviation_ft": float(dev.max()), "peak_displacement_ft": peak,
              "max_deviation_relative_to_peak": float(dev.max() / peak),
              "max_deviation_time_s": float(res.t[int(np.argmax(dev))]),
              "compared_over_s": float(res.t[-1])}
    over = np.flatnonzero(dev > 0.05 * peak)
    merits["deviation_exceeds_5pct_of_peak_at_s"] = (float(res.t[over[0]]) if len(over)
                                                    else "never")
    merits.update(extra or {})
    merits.update(_event_merits(res))
    label = "reduced-mass linear" if reduced_mass else "linear"
    fig, (ax, axd) = _subplots(2, height=3.6)
    for j, c in enumerate(_XYZ):
        ax.plot(res.t, res.r[:, j], color=f"C{j}", lw=2.2, alpha=0.7, label=f"nonlinear {c}")
        ax.plot(lin["t"], r_lin[:, j], "--", color=f"C{j}", lw=1.2, label=f"{label} {c}")
        axd.plot(res.t, r_lin[:n, j] - res.r[:, j], color=f"C{j}", lw=1.2,
                 label=f"{label} − nonlinear, {c}")
    if res.event is not None:
        j = int(np.argmax(np.abs(res.r[-1])))
        ax.plot(res.t[-1], res.r[-1, j], "kx", ms=9)
        _mark_event(ax, res, res.r[-1, j], offset=(-190, 0))
        _mark_event(axd, res, label=False)
        # the linear model runs on past the event; show it failing, keep the scale
        for a in (ax, axd):
            a.set_xlim(0, min(GRID[-1], 1.3 * res.event.time))
        lo, hi = res.r.min(), res.r.max()
        ax.set_ylim(lo - 0.3 * (hi - lo), hi + 0.5 * (hi - lo))
    ax.set_ylabel("CoM displacement (ft, rack axes)")
    axd.set_ylabel("deviation (ft)")
    axd.set_xlabel("time (s)")
    ax.set_title(title)
    for a in (ax, axd):
        a.grid(True, alpha=0.3)
        a.legend(ncol=3, fontsize=7, loc="upper left")
    png = _save(fig, out_dir, name)
    cols = {"t": lin["t"]}
    cols.update({f"nonlinear_{c}": res.r[:, j] for j, c in enumerate(_XYZ)})
    cols.update({f"{label.replace(' ', '_').replace('-', '_')}_{c}": r_lin[:, j]
                 for j, c in enumerate(_XYZ)})
    csv = write_csv(out_dir / f"{name}.csv", merits, reference, cols)
    return FigureResult(name, png, csv, merits, reference)


@figure("fig6", "Linearized versus nonlinear model, low stiffness (constant test input)")
def fig6(ctx: PaperContext, out_dir: Path) -> FigureResult:
    return _linear_vs_nonlinear(
        ctx, out_dir, "fig6",
        "Fig. 6: linearized vs nonlinear, low stiffness (dashed: linear, past the event)",
        "low", False,
        {"max_deviation_relative_to_peak": "very good correspondence until ≈ 4.4 s, then the "
                                           "linear model fails"})


@figure("fig8", "Linearized versus nonlinear model, moderate stiffness (constant test input)")
def fig8(ctx: PaperContext, out_dir: Path) -> FigureResult:
    return _linear_vs_nonlinear(
        ctx, out_dir, "fig8", "Fig. 8: linearized vs nonlinear, moderate stiffness", "moderate",
        False, {"max_deviation_relative_to_peak": "nearly exact match"})


@figure("fig9", "Linearized reduced-mass versus nonlinear model, moderate stiffness")
def fig9(ctx: PaperContext, out_dir: Path) -> FigureResult:
    full = _r(linear_run(ctx, "moderate"))
    red = _r(linear_run(ctx, "moderate", reduced_mass=True))
    res = nonlinear_run(ctx, "moderate")
    dev_full, peak = _deviation(full, res.r)
    dev_mass, peak_full = _deviation(red, full)
    extra = {"full_linear_max_deviation_relative_to_peak": float(dev_full.max() / peak),
             "reduced_vs_full_linear_relative_to_peak": float(dev_mass.max() / peak_full),
             "link_mass_fraction": ctx.model("moderate").linkage_mass()
             / ctx.model("moderate").total_mass()}
    return _linear_vs_nonlinear(
        ctx, out_dir, "fig9", "Fig. 9: reduced-mass linear vs full nonlinear, moderate "
                              "stiffness", "moderate", True,
        {"max_deviation_relative_to_peak": "little effect of the arm and pushrod masses",
         "link_mass_fraction": "≈ 0.015"}, extra)
