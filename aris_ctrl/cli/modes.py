"""``aris-design modes``: natural frequencies and flotor mode shapes at home."""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from ..conventions import AXES
from . import EXIT_OK
from .linearize import add_linear_model_arguments, load_for_linearization

__all__ = ["register", "run", "modal_table"]

_POSE = AXES


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "modes", help="natural frequencies (Hz) and flotor mode shapes at home",
        description="Linearize the nonlinear model about home (exact AD linearization) and "
                    "print its modes: natural frequency (Hz), damping ratio and the flotor's "
                    "6-DOF mode shape (x y z in ft, roll pitch yaw in rad, scaled so the "
                    "largest component is +1). With --reduced-mass, the reduced-mass model "
                    "(arm and pushrod mass properties zero, reference §8) side by side, its "
                    "modes matched to the full model's by shape (MAC).")
    add_linear_model_arguments(
        p, reduced_help="also the reduced-mass model, side by side with the full model")
    p.add_argument("--json", action="store_true", help="print the modes as JSON")
    p.set_defaults(func=run)


def _modes_of(model):
    from ..analysis.linearize import linearize
    from ..analysis.modes import modal_analysis
    from ..mechanics.plant import build_plant

    t0 = time.perf_counter()
    sys_ = linearize(build_plant(model))
    return modal_analysis(sys_), time.perf_counter() - t0


def _zeta(m) -> str:
    return "0" if abs(m.damping_ratio) < 1e-12 else f"{m.damping_ratio:.2e}"


def _shape(v) -> str:
    return " ".join(f"{c:+7.3f}" for c in v)


def modal_table(full, reduced=None) -> str:
    """The modes as text: one row per mode, the reduced-mass model's beside the full one's."""
    from ..analysis.modes import pair_modes

    head = (f"{'mode':>4}  {'f full (Hz)':>11}  {'zeta':>8}  {'dominant':>8}  "
            f"{'shape (full): ' + ' '.join(f'{n:>7}' for n in _POSE)}")
    lines = []
    if reduced is None:
        lines.append(head)
        for i, m in enumerate(full, 1):
            lines.append(f"{i:>4}  {m.frequency_hz:>11.5f}  {_zeta(m):>8}  "
                         f"{m.dominant:>8}  {' ' * 14}{_shape(m.shape)}")
        return "\n".join(lines) + "\n"
    head = (f"{'mode':>4}  {'f full (Hz)':>11}  {'f reduced':>11}  {'Δf (%)':>7}  "
            f"{'MAC':>6}  {'zeta full':>9}  {'dominant':>8}  "
            f"{'shape (full): ' + ' '.join(f'{n:>7}' for n in _POSE)}")
    lines.append(head)
    for i, (m, r, c) in enumerate(pair_modes(full, reduced), 1):
        df = 100 * (r.frequency_hz / m.frequency_hz - 1)
        lines.append(f"{i:>4}  {m.frequency_hz:>11.5f}  {r.frequency_hz:>11.5f}  {df:>+7.3f}  "
                     f"{c:>6.4f}  {_zeta(m):>9}  {m.dominant:>8}  {' ' * 14}"
                     f"{_shape(m.shape)}")
        lines.append(f"{'':>4}  {'':>11}  {'':>11}  {'':>7}  {'':>6}  {'':>9}  {'':>8}  "
                     f"{'(reduced):':>14}{_shape(r.shape)}")
    return "\n".join(lines) + "\n"


def run(args) -> int:
    model = load_for_linearization(args, reduced_mass=False)
    full, t_full = _modes_of(model)
    reduced = None
    if args.reduced_mass:
        reduced, _ = _modes_of(model.reduced_mass())
    if args.json:
        def rows(ms):
            return [{"frequency_hz": m.frequency_hz, "damping_ratio": m.damping_ratio,
                     "dominant": m.dominant, "shape": dict(zip(_POSE, m.shape.tolist(),
                                                               strict=True))} for m in ms]
        out = {"model": model.name, "sha256": model.sha256, "full": rows(full)}
        if reduced is not None:
            out["reduced_mass"] = rows(reduced)
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return EXIT_OK
    k = sorted({float(v) for lk in model.linkages for v in lk.stiffness})
    print(f"{model.name}: modes at home, joint stiffness "
          f"{', '.join(f'{v:g}' for v in k)} lbf·ft/rad, {len(model.umbilicals)} "
          f"umbilical(s); link bodies {100 * model.linkage_mass() / model.total_mass():.2f} "
          f"% of the total mass")
    print("mode shapes: flotor x y z (ft) and roll pitch yaw (rad), largest component +1")
    sys.stdout.write(modal_table(full, reduced))
    print(f"(plant build + linearization of the full model: {t_full:.2f} s; "
          f"{int(np.sum([m.frequency_hz > 0 for m in full]))} modes)")
    return EXIT_OK
