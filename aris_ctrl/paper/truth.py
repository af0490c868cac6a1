"""Figures 1 and 2: the nonlinear model against the truth model (reference §5)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..analysis.simulate import SimulationResult, simulate, simulate_truth
from . import FigureResult, PaperContext, figure, test_input, write_csv

GRID = np.linspace(0.0, 10.0, 1001)


def shared_run(ctx: PaperContext, kind: str) -> SimulationResult:
    """The nonlinear model at negligible stiffness under the test input (shared by figures
    1–6)."""
    return ctx.cached(("nonlinear", "low", kind),
                      lambda: simulate(ctx.plant("low"), GRID, test_input(kind),
                                       stiffness=ctx.stiffness("low")))


def truth_run(ctx: PaperContext, kind: str) -> SimulationResult:
    return ctx.cached(("truth", kind),
                      lambda: simulate_truth(ctx.truth(), GRID, test_input(kind)))


def _compare(ctx: PaperContext, kind: str, name: str, title: str, out_dir: Path,
             reference: dict) -> FigureResult:
    import matplotlib.pyplot as plt

    nl, tr = shared_run(ctx, kind), truth_run(ctx, kind)
    n = len(nl.t)
    dev = np.abs(nl.r - tr.r[:n]).max(axis=1)
    peak = float(np.abs(tr.r[:n]).max())
    merits = {
        "run_length_s": float(nl.t[-1]),
        "peak_displacement_ft": peak,
        "max_deviation_ft": float(dev.max()),
        "max_deviation_relative_to_peak": float(dev.max() / peak),
        "max_closure_error_ft": float(nl.closure.max()),
    }
    if nl.event is not None:
        ev = nl.event
        merits.update({
            "full_extension_time_s": ev.time,
            "full_extension_actuator": ev.actuator,
            "full_extension_displacement_ft": ev.displacement,
            "full_extension_span_ft": ev.length,
            "full_extension_kind": "extended" if ev.extended else "folded",
        })
    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for j, lab in enumerate("xyz"):
        axes[0].plot(tr.t, tr.r[:, j], "--", color=f"C{j}", lw=1.2, label=f"truth {lab}")
        axes[0].plot(nl.t, nl.r[:, j], color=f"C{j}", lw=2, alpha=0.7,
                     label=f"nonlinear {lab}")
    for j, lab in enumerate(("roll", "pitch", "yaw")):
        axes[1].plot(tr.t, tr.theta[:, j], "--", color=f"C{j}", lw=1.2, label=f"truth {lab}")
        axes[1].plot(nl.t, nl.theta[:, j], color=f"C{j}", lw=2, alpha=0.7,
                     label=f"nonlinear {lab}")
    if nl.event is not None:
        for ax in axes:
            ax.axvline(nl.event.time, color="k", ls=":", lw=1)
        axes[0].annotate(f"actuator {nl.event.actuator}: {nl.event.kind}\n"
                         f"t = {nl.event.time:.2f} s, |r| = {nl.event.displacement:.3f} ft",
                         (nl.event.time, nl.r[-1, 0]), xytext=(-150, -40),
                         textcoords="offset points", arrowprops={"arrowstyle": "->"})
    axes[0].set_ylabel("CoM displacement (ft, rack axes)")
    axes[1].set_ylabel("attitude (rad)")
    axes[1].set_xlabel("time (s)")
    axes[0].set_title(title)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(ncol=3, fontsize=7, loc="upper left")
        if nl.event is not None:  # the truth model runs on; show the comparison window
            ax.set_xlim(0, min(tr.t[-1], 1.25 * nl.event.time))
    png = out_dir / f"{name}.png"
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    cols = {"t": tr.t}
    for j, lab in enumerate(("x", "y", "z", "roll", "pitch", "yaw")):
        cols[f"truth_{lab}"] = tr.x[:, j]
    for j, lab in enumerate(("x", "y", "z", "roll", "pitch", "yaw")):
        cols[f"nonlinear_{lab}"] = nl.x[:, j]
    cols["nonlinear_min_transmission"] = np.abs(nl.transmission).min(axis=1)
    csv = write_csv(out_dir / f"{name}.csv", merits, reference, cols)
    return FigureResult(name, png, csv, merits, reference)


@figure("fig1", "Comparison no. 1 between truth and nonlinear models (1 lbf at 0.2 rad/s)")
def fig1(ctx: PaperContext, out_dir: Path) -> FigureResult:
    return _compare(ctx, "sine", "fig1",
                    "Fig. 1: truth vs nonlinear, 1 lbf along F1 at 0.2 rad/s, low stiffness",
                    out_dir, {"max_deviation_relative_to_peak": "very similar over 10 s",
                              "run_length_s": "10"})


@figure("fig2", "Comparison no. 2 between truth and nonlinear models (1 lbf constant)")
def fig2(ctx: PaperContext, out_dir: Path) -> FigureResult:
    return _compare(ctx, "constant", "fig2",
                    "Fig. 2: truth vs nonlinear, 1 lbf constant along F1, low stiffness",
                    out_dir, {"full_extension_time_s": "≈ 4.4",
                              "full_extension_displacement_ft": "≈ 0.25"})
