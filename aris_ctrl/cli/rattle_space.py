"""``aris-design rattle-space``: how far the flotor can move before a linkage is fully
extended."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from ..conventions import TRANSMISSION_LIMIT
from . import EXIT_BAD_INPUT, EXIT_OK, add_model_arguments, error, model_from_args
from .checks import integer, output_file

__all__ = ["register", "run"]


def _threshold(text: str) -> float:
    import argparse

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and 0 < v < 1):
        raise argparse.ArgumentTypeError(f"a transmission threshold is in (0, 1), got {v}")
    return v


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "rattle-space", help="largest translation and rotation along each flotor axis",
        description="For each flotor axis (the rack's home axes x, y, z) and both senses, "
                    "the largest translation along it and rotation about it before a linkage "
                    "reaches its singular limit (transmission cos Q2 cos Q3 = 0: fully "
                    "extended or folded), the linkage(s) that reach it, and the motion at "
                    "which the smallest transmission reaches --transmission-limit (the simulator's "
                    "full-extension event). With --plot, also sample the boundary of the "
                    "translational workspace at zero rotation and draw both.")
    add_model_arguments(p)
    p.add_argument("--transmission-limit", "--threshold", dest="transmission_limit",
                   type=_threshold, default=TRANSMISSION_LIMIT,
                   help=f"transmission limit (default {TRANSMISSION_LIMIT:g}, the simulator's; "
                   "--threshold is the old spelling)")
    p.add_argument("--plot", metavar="PNG", default=None,
                   type=output_file((".png",), "PNG file"),
                   help="draw the per-axis limits and the translational workspace boundary")
    p.add_argument("--rays", nargs=2, type=integer(2, 1000), metavar=("N_EL", "N_AZ"),
                   default=(19, 36),
                   help="elevation × azimuth rays of the workspace boundary (default 19 36)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --plot file")
    p.add_argument("--json", action="store_true", help="print the limits as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..mechanics.kinematics import Kinematics

    if args.plot and Path(args.plot).exists() and not args.force:
        error(f"{args.plot} exists (use --force to overwrite)")
        return EXIT_BAD_INPUT
    if min(args.rays) < 2:
        error("--rays needs at least 2 elevations and 2 azimuths")
        return EXIT_BAD_INPUT
    kin = Kinematics(model_from_args(args))
    rs = kin.axis_limits(args.transmission_limit)
    wb = kin.workspace_boundary(*args.rays) if args.plot else None
    if args.json:
        out = {"threshold": rs.threshold, "limits": [
            {"axis": a.axis, "sign": a.sign, "unit": a.unit, "limit": a.limit,
             "actuators": list(a.actuators), "kind": a.kind, "at_threshold": a.at_threshold,
             "actuators_at_threshold": list(a.actuators_at_threshold)} for a in rs.limits]}
        if wb is not None:
            r = wb.radius[np.isfinite(wb.radius)]
            out["workspace"] = {"min_radius_ft": float(r.min()), "max_radius_ft": float(r.max())}
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print("rattle space: largest motion from home along / about each flotor axis before "
              "a linkage reaches its limit")
        print(f"(transmission 0; and where the smallest transmission reaches {rs.threshold:g})")
        print(rs.table())
        if wb is not None:
            r = np.where(np.isfinite(wb.radius), wb.radius, np.nan)
            kmin, kmax = np.unravel_index(np.nanargmin(r), r.shape), \
                np.unravel_index(np.nanargmax(r), r.shape)
            d = wb.directions
            print(f"translational workspace at zero rotation ({r.size} rays): radius "
                  f"{np.nanmin(r):.4f} ft (toward {_fmt(d[kmin])}, actuator "
                  f"{wb.actuator[kmin]}) … {np.nanmax(r):.4f} ft (toward {_fmt(d[kmax])})")
    if args.plot:
        from ..report.views import plot_rattle_space

        plot_rattle_space(rs, wb, args.plot)
        if not args.json:
            print(f"plot: {args.plot}")
    return EXIT_OK


def _fmt(v) -> str:
    return "(" + ", ".join(f"{x:+.3f}" for x in v) + ")"
