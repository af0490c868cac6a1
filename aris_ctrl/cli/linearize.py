"""``aris-design linearize``: the exact linear model, exported to .mat (MATLAB/Octave) or .npz.

Shared with ``aris-design modes``: :func:`add_linear_model_arguments` and
:func:`load_for_linearization` (``--model``, ``--stiffness low|moderate|VALUE``,
``--reduced-mass``, ``--no-umbilicals``).
"""

from __future__ import annotations

import argparse
import time

from . import (
    EXIT_BAD_INPUT,
    EXIT_OK,
    add_model_option,
    error,
    model_from_args,
    stiffness_value,
)
from .checks import output_file

__all__ = ["register", "run", "add_linear_model_arguments", "load_for_linearization",
           "parse_load", "stiffness_or_variant"]


def add_linear_model_arguments(p: argparse.ArgumentParser, reduced_help: str | None = None):
    """``--model``, ``--stiffness``, ``--reduced-mass``, ``--no-umbilicals``."""
    add_model_option(p)
    p.add_argument("--stiffness", metavar="low|moderate|VALUE", default=None,
                   type=stiffness_or_variant,
                   help="joint stiffness: a variant the model file defines (the nominal file "
                        "has 'low' 0.001 and 'moderate' 1 lbf·ft/rad), one value for every "
                        "joint, or 6 comma-separated per-joint values, lbf·ft/rad "
                        "(default: the file's [joints] value)")
    p.add_argument("--reduced-mass", action="store_true",
                   help=reduced_help or "the reduced-mass model: arm and pushrod masses and "
                                        "inertias zero (reference §8)")
    p.add_argument("--no-umbilicals", action="store_true",
                   help="leave out the model file's umbilicals (the reference's models "
                        "have none)")


def stiffness_or_variant(text: str):
    """argparse type for ``--stiffness``: ``(variant, None)`` for a name (an identifier,
    checked against the model file when it is loaded), ``(None, value)`` for numbers."""
    if text.strip().isidentifier():
        return text.strip(), None
    return None, stiffness_value(text)


def load_for_linearization(args, reduced_mass: bool | None = None):
    """The model the options describe (file warnings go to stderr as for ``info``)."""
    variant, value = args.stiffness or (None, None)
    ns = argparse.Namespace(model=args.model, variant=variant, stiffness=value,
                            reduced_mass=args.reduced_mass if reduced_mass is None
                            else reduced_mass)
    model = model_from_args(ns)
    if args.no_umbilicals:
        model = model.without_umbilicals()
    return model


def parse_load(text: str):
    """argparse type: ``NAME=VALUE`` (a constant input at the operating point)."""
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE (e.g. fd_x=0.5), got "
                                         f"{text!r}") from None


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "linearize", help="export the exact linear model (A, B, C, D with names) to .mat/.npz",
        description="Linearize the nonlinear ARIS model by automatic differentiation (the "
                    "reference's AUTOTAYLOR, §6) about home at rest — or, with --load, about "
                    "the static equilibrium under constant inputs — and write A, B, C, D, the "
                    "state/input/output names and units, the operating point, the unit "
                    "system, the model file's SHA-256 and the toolbox version to a .mat file "
                    "(MATLAB/Octave: [G, info] = aris_load(FILE) builds the named ss object; "
                    "aris_load.m is in the package's matlab/ folder) or an .npz file. States: "
                    "flotor pose and twist (x y z roll pitch yaw vx vy vz wx wy wz), or with "
                    "--coordinates joint actuator 1's angles and rates (Q1..Q6, U1..U6). "
                    "Inputs: f_act1..8 (lbf), fd_x..td_z (direct force lbf / torque lbf·ft on "
                    "the flotor, F axes, force at 0.5 ft along F1, F2, F3), as_x..als_z "
                    "(stator acceleration, H axes). Outputs: pose, accelerometer heads, coil "
                    "gaps, actuator 1's angles (--all-angles: all 48).")
    add_linear_model_arguments(p)
    p.add_argument("--out", required=True, metavar="FILE.mat|FILE.npz",
                   type=output_file((".mat", ".npz"), "linear-model file"), help="output file")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.add_argument("--coordinates", choices=("pose", "joint"), default="pose",
                   help="state set (default: pose)")
    p.add_argument("--all-angles", action="store_true",
                   help="output all 48 joint angles instead of actuator 1's six")
    p.add_argument("--load", metavar="NAME=VALUE", type=parse_load, action="append",
                   default=[], help="a constant input at the operating point (repeatable); "
                                    "the model is linearized about the static equilibrium "
                                    "it produces")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from ..analysis.linearize import find_equilibrium, linearize, operating_point
    from ..io.export import FORMATS, save_linear_model
    from ..mechanics.plant import build_plant

    out = Path(args.out)
    if out.suffix.lower() not in FORMATS:
        error(f"--out {out}: the file name must end in {' or '.join(FORMATS)}")
        return EXIT_BAD_INPUT
    if out.exists() and not args.force:
        error(f"{out} exists (use --force to overwrite)")
        return EXIT_BAD_INPUT
    model = load_for_linearization(args)
    t0 = time.perf_counter()
    plant = build_plant(model)
    t_build = time.perf_counter() - t0
    loads = dict(args.load)
    unknown = sorted(set(loads) - set(plant.input_names))
    if unknown:
        error(f"--load: unknown input(s) {', '.join(unknown)}; inputs are "
              f"{', '.join(plant.input_names)}")
        return EXIT_BAD_INPUT
    t0 = time.perf_counter()
    x0 = find_equilibrium(plant, loads) if loads else None
    sys = linearize(plant, x0, loads or None, all_angles=args.all_angles,
                    coordinates=args.coordinates)
    t_lin = time.perf_counter() - t0
    op = operating_point(plant, x0, loads or None)
    try:
        save_linear_model(out, sys, model, op, coordinates=args.coordinates,
                          force=args.force)
    except FileExistsError as exc:
        error(str(exc))
        return EXIT_BAD_INPUT
    k = sorted({float(v) for lk in model.linkages for v in lk.stiffness})
    print(f"model        {model.name}  ({model.path}, SHA-256 {model.sha256[:16]}…)")
    print(f"variant      {'reduced mass' if model.is_reduced_mass() else 'full mass'}, "
          f"joint stiffness {', '.join(f'{v:g}' for v in k)} lbf·ft/rad, "
          f"{len(model.umbilicals)} umbilical(s)")
    where = "home at rest" if not loads else (
        "static equilibrium under " + ", ".join(f"{n}={v:g}" for n, v in loads.items())
        + f" (r = [{', '.join(f'{v:.4g}' for v in op.x[0:3])}] ft)")
    print(f"about        {where}")
    print(f"size         {sys.nstates} states ({args.coordinates}), {sys.ninputs} inputs, "
          f"{sys.noutputs} outputs")
    print(f"time         plant build {t_build:.2f} s, linearization {t_lin:.2f} s")
    print(f"written      {out}")
    return EXIT_OK
