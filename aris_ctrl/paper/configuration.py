"""Figure 3: the configuration at the full-extension event of the figure-2 run (§5).

The reference entered the Autolev angles at 4.4 s into ENVISION, "which clearly showed an
actuator arm and pushrod having just reached full extension".  Here the flotor pose at the
simulator's event (:class:`~aris_ctrl.analysis.simulate.FullExtensionEvent`, transmission 0.05) is
solved for all 48 angles by :class:`~aris_ctrl.mechanics.kinematics.Kinematics` and drawn by
:func:`~aris_ctrl.report.views.plot_pose`: the whole system (linkage nearest its limit in red) and
that linkage in the plane of its pushrod and arm, beside its home configuration.  The CSV
has one row per actuator: its six angles, transmission, span, span limit and margin.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..analysis.simulate import simulate
from ..conventions import JOINT_NAMES
from ..mechanics.kinematics import Kinematics
from . import FigureResult, PaperContext, figure, test_input, write_csv

GRID = np.linspace(0.0, 10.0, 1001)


def figure2_run(ctx: PaperContext):
    """The nonlinear model at negligible stiffness under the constant test force (the run
    of figure 2, shared through the context's cache)."""
    return ctx.cached(("nonlinear", "low", "constant"),
                      lambda: simulate(ctx.plant("low"), GRID, test_input("constant"),
                                       stiffness=ctx.stiffness("low")))


def kinematics(ctx: PaperContext) -> Kinematics:
    return ctx.cached(("kinematics", "low"), lambda: Kinematics(ctx.model("low")))


@figure("fig3", "ENVISION view: the configuration at the full-extension event")
def fig3(ctx: PaperContext, out_dir) -> FigureResult:
    from ..errors import ArisError
    from ..report.views import Configuration, plot_pose

    out_dir = Path(out_dir)
    res = figure2_run(ctx)
    if res.event is None:
        raise ArisError("fig3: the figure-2 run reached no full-extension event in "
                        f"{GRID[-1]:g} s, so there is no configuration to show")
    ev = res.event
    kin = kinematics(ctx)
    sol = kin.inverse(pose=ev.state)
    m = sol.margin
    a = m.actuator
    i = a - 1
    cfg = Configuration(kin, ev.state, sol.q)
    q_sim = np.array(ctx.plant("low").inverse(ev.state)[0]).ravel()
    kind = "fully extended" if m.kind(a) == "extension" else "folded"
    png = out_dir / "fig3.png"
    fig = plot_pose(kin, ev.state, png, q=sol.q, title=(
        f"Figure 3 — configuration at the full-extension event of the figure-2 run: "
        f"t = {ev.time:.3f} s, |r| = {ev.displacement:.4f} ft, actuator {a} {kind}"))
    del fig

    merits = {
        "event_time_s": float(ev.time),
        "event_actuator": int(ev.actuator),
        "nearest_actuator_by_kinematics": int(a),
        "event_kind": kind,
        "event_displacement_ft": float(ev.displacement),
        "event_transmission": float(m.transmission[i]),
        "event_span_ft": float(m.span[i]),
        "event_span_limit_ft": float(m.limit_span(a)),
        "event_span_margin_ft": float(m.span_margin[i]),
        "pushrod_arm_angle_from_collinear_deg": float(np.degrees(cfg.angle_to_collinear(a))),
        "ik_max_closure_residual": float(sol.residual.max()),
        "ik_vs_simulator_max_angle_difference_rad": float(np.abs(sol.q - q_sim).max()),
        # independent of the closed form: Newton on the forward-kinematics closure from home
        "newton_from_home_vs_simulator_max_angle_difference_rad": float(np.abs(
            kin.inverse(pose=ev.state, start="home").q - q_sim).max()),
    }
    reference = {
        "event_time_s": "≈ 4.4 s (the mass centre reverses direction)",
        "event_displacement_ft": "≈ 0.25 ft (3 in)",
        "event_kind": "an actuator arm and pushrod having just reached full extension",
    }
    A = sol.angles
    columns = {"actuator": np.arange(1, kin.n_act + 1)}
    for j, name in enumerate(JOINT_NAMES):
        columns[f"Q{j + 1}+6n_{name}_rad"] = A[:, j]
    columns.update({
        "transmission": m.transmission,
        "reach": m.reach,
        "span_ft": m.span,
        "span_extended_ft": m.span_extended,
        "span_folded_ft": m.span_folded,
        "span_margin_ft": m.span_margin,
        "closure_residual": sol.residual,
    })
    csv = write_csv(out_dir / "fig3.csv", merits, reference, columns)
    return FigureResult("fig3", png, csv, merits, reference)
