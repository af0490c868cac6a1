"""``aris-design info``: summarize a model file, or print the whole resolved model as JSON."""

from __future__ import annotations

import json
import sys

import numpy as np

from . import EXIT_OK, add_model_arguments, model_from_args

__all__ = ["register", "run", "summary"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "info",
        help="summarize a model file (or print it resolved, as JSON)",
        description="Load and validate a model file and summarize it: name, file, SHA-256, "
                    "units, actuators, bodies, coordinates, masses, inertias, joint stiffness, "
                    "variants and accelerometer heads. With --json, print the whole resolved "
                    "model (internal units ft, slug, lbf, s, rad) as JSON.",
    )
    add_model_arguments(p)
    p.add_argument("--json", action="store_true",
                   help="print the resolved model as JSON on stdout instead of a summary")
    p.set_defaults(func=run)


def run(args) -> int:
    model = model_from_args(args)
    if args.json:
        json.dump(model.to_dict(), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(summary(model))
    return EXIT_OK


def _num(x: float) -> str:
    return f"{x:.6g}"


def _vec(v) -> str:
    return "[" + ", ".join(_num(x) for x in np.asarray(v).ravel()) + "]"


def _per_joint(values: np.ndarray, unit: str) -> list[str]:
    """Lines describing a (n_actuators, 6) array of joint values."""
    from ..conventions import JOINT_NAMES

    if np.all(values == values.flat[0]):
        return [f"{_num(values.flat[0])} {unit} at every joint of every linkage"]
    if np.all(values == values[0]):
        return [f"{name} {_num(x)}" for name, x in zip(JOINT_NAMES, values[0], strict=True)] \
            + [f"({unit}, the same in every linkage)"]
    head = "actuator  " + "  ".join(f"{n:>15}" for n in JOINT_NAMES)
    rows = [f"{i + 1:>8}  " + "  ".join(f"{_num(x):>15}" for x in row)
            for i, row in enumerate(values)]
    return [f"({unit})", head, *rows]


def summary(model) -> str:
    """A human-readable summary of ``model`` (a :class:`~aris_ctrl.model.data.Model`)."""
    from ..conventions import INTERNAL_UNITS

    n = model.n_actuators
    lines: list[str] = []

    def row(label, value=""):
        lines.append(f"{label:<24}{value}".rstrip())

    def more(text):
        lines.append(" " * 24 + text)

    row("model", model.name + (f" — {model.description}" if model.description else ""))
    row("file", str(model.path))
    row("SHA-256", model.sha256)
    declared = ", ".join(f"{k} {v}" for k, v in model.units.items())
    row("units", f"file: {declared}")
    more("internal: " + ", ".join(INTERNAL_UNITS.values()) + " (all numbers below)")
    row("actuators", str(n))
    plural = "" if n == 1 else "s"
    row("moving bodies", f"{model.n_bodies} ({n} pushrod{plural}, {n} arm{plural}, the flotor)")
    row("generalized coordinates", f"{model.n_coordinates} (6 per linkage); the flotor has 6 "
        f"degrees of freedom, so {max(model.n_coordinates - 6, 0)} speeds are dependent")

    total = model.total_mass()
    I = model.flotor.inertia
    row("flotor mass", f"{_num(model.flotor.mass)} slug ({100 * model.flotor.mass / total:.2f} "
        f"% of the total {_num(total)} slug)")
    row("flotor inertia", "slug·ft², about the mass centre, in F:")
    for r in I:
        more("[" + ", ".join(f"{x:>9.4g}" for x in r) + "]")
    more("principal moments " + ", ".join(_num(x) for x in np.linalg.eigvalsh(I)))

    if model.is_reduced_mass():
        row("link masses", "zero (reduced-mass model)")
    else:
        pm = sorted({lk.pushrod.mass for lk in model.linkages})
        am = sorted({lk.arm.mass for lk in model.linkages})
        lm = model.linkage_mass()
        row("link masses", f"pushrod {', '.join(map(_num, pm))} slug, arm "
            f"{', '.join(map(_num, am))} slug")
        more(f"all {2 * n} link bodies: {_num(lm)} slug = {100 * lm / total:.2f} % of the total")

    k_lines = _per_joint(np.array([lk.stiffness for lk in model.linkages]), "lbf·ft/rad")
    row("joint stiffness", k_lines[0])
    for t in k_lines[1:]:
        more(t)
    if model.variant:
        more(f"(variant '{model.variant}')")
    c_lines = _per_joint(np.array([lk.damping for lk in model.linkages]), "lbf·ft·s/rad")
    row("joint damping", c_lines[0])
    for t in c_lines[1:]:
        more(t)

    if model.variants:
        first = True
        for name, v in model.variants.items():
            value = _num(v) if np.ndim(v) == 0 else _vec(v)
            row("variants" if first else "", f"{name}: {value} lbf·ft/rad"
                + ("  (applied)" if name == model.variant else ""))
            first = False
    else:
        row("variants", "none")

    if model.accelerometers:
        for j, a in enumerate(model.accelerometers):
            row("accelerometer heads" if j == 0 else "",
                f"{a.name} at {_vec(a.position)} ft in F from the mass centre, noise "
                f"{_num(a.noise)} (ft/s²)/√Hz")
    else:
        row("accelerometer heads", "none")
    if model.umbilicals:
        for j, u in enumerate(model.umbilicals):
            row("umbilicals" if j == 0 else "",
                f"{u.name}: stator {_vec(u.stator_point)} ft, flotor {_vec(u.flotor_point)} ft, "
                f"{_num(u.stiffness)} lbf/ft, {_num(u.damping)} lbf·s/ft")
    else:
        row("umbilicals", "none")
    return "\n".join(lines) + "\n"
