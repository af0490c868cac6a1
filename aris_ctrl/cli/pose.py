"""``aris-design pose``: the 48 joint angles of a flotor pose and its margin to full extension."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from . import EXIT_BAD_INPUT, EXIT_OK, add_model_arguments, error, model_from_args
from .checks import integer, number, output_file

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "pose", help="inverse kinematics of a flotor pose: the 48 angles and the margin",
        description="Solve every linkage's six joint angles for a flotor pose (closed-form "
                    "inverse kinematics on the branch continuous from home, verified by "
                    "Newton's method on the forward-kinematics closure) and print them with "
                    "each linkage's transmission cos Q2 cos Q3 (1 at home, 0 fully extended "
                    "or folded), span |O F1| and its distance to the span's extreme (ft). "
                    "Or give actuator 1's six angles (the reference's ENVISION input) and "
                    "solve the pose and the other linkages. An unreachable pose is an error "
                    "(exit 2) naming the linkages and how far they fall short.")
    add_model_arguments(p)
    p.add_argument("--translate", nargs=3, type=number(unit="ft"), metavar=("X", "Y", "Z"),
                   default=(0.0, 0.0, 0.0),
                   help="mass-centre displacement from home, ft, in the rack's home axes")
    p.add_argument("--rotate", nargs=3, type=number(unit="rad (deg with --degrees)"),
                   metavar=("R", "P", "Y"),
                   default=(0.0, 0.0, 0.0),
                   help="roll, pitch, yaw: body 1-2-3 angles from the home frame (rad)")
    p.add_argument("--degrees", action="store_true", help="--rotate is in degrees")
    p.add_argument("--from-actuator", nargs=6, type=number(unit="rad"), metavar="Q", default=None,
                   help="instead of a pose: the six angles of --actuator (rad, Q1…Q6 "
                        "order: cross flexure, upper stinger 1, 3, lower stinger 3, 2, 1)")
    p.add_argument("--actuator", type=integer(1), default=1,
                   help="the linkage whose angles --from-actuator gives (default 1)")
    p.add_argument("--view", metavar="PNG", default=None,
                   type=output_file((".png",), "PNG file"),
                   help="also draw the configuration (3-D view and a close-up of the "
                        "linkage nearest its limit)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --view file")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..mechanics.kinematics import Kinematics

    if args.view and Path(args.view).exists() and not args.force:
        error(f"{args.view} exists (use --force to overwrite)")
        return EXIT_BAD_INPUT
    model = model_from_args(args)
    kin = Kinematics(model)
    if not 1 <= args.actuator <= kin.n_act:
        error(f"argument --actuator: expected an actuator 1…{kin.n_act} of the model, got "
              f"{args.actuator}")
        return EXIT_BAD_INPUT
    if args.from_actuator is not None:
        sol = kin.from_actuator(args.from_actuator, args.actuator)
    else:
        rot = np.radians(args.rotate) if args.degrees else np.asarray(args.rotate, float)
        sol = kin.inverse(args.translate, rot)
    m = sol.margin
    if args.json:
        json.dump({
            "pose": {"translate_ft": sol.pose[:3].tolist(), "rotate_rad": sol.pose[3:].tolist()},
            "q_rad": sol.q.tolist(),
            "transmission": m.transmission.tolist(),
            "span_ft": m.span.tolist(),
            "span_extended_ft": m.span_extended.tolist(),
            "span_folded_ft": m.span_folded.tolist(),
            "span_margin_ft": m.span_margin.tolist(),
            "closure_residual": sol.residual.tolist(),
            "nearest": {"actuator": m.actuator, "kind": m.kind(),
                        "transmission": m.min_transmission,
                        "span_margin_ft": float(m.span_margin[m.actuator - 1])},
        }, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        p = sol.pose
        print(f"pose: r = ({p[0]:.6g}, {p[1]:.6g}, {p[2]:.6g}) ft, roll-pitch-yaw = "
              f"({p[3]:.6g}, {p[4]:.6g}, {p[5]:.6g}) rad")
        print("joint angles (rad), transmission cos Q2 cos Q3, span |O F1| and its margin "
              "to the nearer extreme:")
        print(sol.table())
        print(f"closure residual: {sol.residual.max():.2e} (Newton steps: {sol.iterations})")
        print(f"margin: {m}")
    if args.view:
        from ..report.views import plot_pose

        plot_pose(kin, sol.pose, args.view, q=sol.q)
        if not args.json:
            print(f"view: {args.view}")
    return EXIT_OK
