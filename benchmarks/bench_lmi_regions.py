"""What Riccati cannot do, shown on ARIS's 18-state compact design plant
(``tests/test_synthesis.py``'s: 12 rigid-body states, 6 coil lags, constant performance
weight; :func:`bench_lmi.plants`): regional pole placement with the H∞ objective, multi-model
design over payload mass × umbilical stiffness vertices and rattle-space poses, and mixed
H2/H∞ on the stator-acceleration channel.  Prints Markdown tables.

Run: ``python benchmarks/bench_lmi_regions.py [--part region|multi|mixed|all]``.
"""

from __future__ import annotations

import argparse
import math
import os
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _fmt(x, f="{:.4g}"):
    return "—" if x is None else ("∞ (unstable)" if x == math.inf else f.format(x))


def compact_vertices():
    """Compact design plants at the nominal model, the 4 corners payload mass 0.7/1.3 ×
    umbilical stiffness 0.5/2 (every umbilical), and 2 poses ±0.02 ft along x (the rattle
    space's half), each linearized exactly
    (:func:`aris_ctrl.design.robustness.linearize_member`)."""
    import numpy as np

    from aris_ctrl.design.plant import ActuatorData, SensorData, Weights, build_design_plant
    from aris_ctrl.design.robustness import linearize_member
    from aris_ctrl.design.spec import design_model, designs_dir, load_design
    from aris_ctrl.design.uncertainty import UncertaintySet, perturb

    spec = load_design(designs_dir() / "hinf_default.toml")
    model = design_model(spec)
    uset = UncertaintySet.from_spec(spec, model)
    names = uset.names
    w = Weights(accel_order=0, accel_hf_gain=3.0, effort=0.1)
    members = [("nominal", {})]
    for m in (0.7, 1.3):
        for k in (0.5, 2.0):
            members.append((f"mass ×{m}, umbilicals ×{k}",
                            {"payload_mass": m, **{n: k for n in names
                                                   if n.startswith("umbilical_stiffness")}}))
    for x in (-0.02, 0.02):
        members.append((f"pose x = {x:+.2f} ft", {"pose_x": x}))
    plants, labels, cache = [], [], {}
    for label, change in members:
        theta = uset.nominal().copy()
        for n, v in change.items():
            if n in names:
                theta[uset.index(n)] = v
        pp = perturb(spec, model, theta, uset)
        if "pose_x" in change:
            pose = np.zeros(6)
            pose[0] = change["pose_x"]
            from dataclasses import replace

            pp = replace(pp, pose=pose)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            G = linearize_member(pp, cache)
            dp = build_design_plant(G, pp.model, ActuatorData(), SensorData(gap_noise=1e-4),
                                    weights=w)
        plants.append(dp)
        labels.append(label)
    return plants, labels


def part_region(dp):
    import numpy as np

    from aris_ctrl.design import lmi_regions as lr

    P = dp.P
    rows = []
    free_sf = lr.region_state_feedback(P, dp.nmeas, dp.ncon, None)
    free_of = lr.region_output_feedback(P, dp.nmeas, dp.ncon, None)
    f_sf, f_of = lr.PoleRegion().figures(free_sf.poles[0]), lr.PoleRegion().figures(
        free_of.poles[0])
    print(f"unconstrained: SF {f_sf}, OF {f_of}", flush=True)
    regions = [lr.PoleRegion(sigma=0.05, zeta=0.2, omega_max=2000.0),
               lr.PoleRegion(sigma=0.1, zeta=0.4, omega_max=1000.0)]
    for kind, free, fn in (("state feedback", free_sf, lr.region_state_feedback),
                           ("output feedback", free_of, lr.region_output_feedback)):
        fg = lr.PoleRegion().figures(free.poles[0])
        rows.append((kind, "none", _fmt(free.gamma), _fmt(free.hinf[0]),
                     f"{fg['max_real_part']:.3g}", f"{fg['min_damping']:.3f}",
                     f"{fg['max_magnitude']:.4g}", "—", f"{free.info['time_total']:.1f} s"))
        for reg in regions:
            t = time.perf_counter()
            label = f"σ {reg.sigma:g}, ζ {reg.zeta:g}, ω ≤ {reg.omega_max:g}"
            try:
                r = fn(P, dp.nmeas, dp.ncon, reg)
                fg = reg.figures(r.poles[0])
                rows.append((kind, label, _fmt(r.gamma), _fmt(r.hinf[0]),
                             f"{fg['max_real_part']:.3g}", f"{fg['min_damping']:.3f}",
                             f"{fg['max_magnitude']:.4g}",
                             f"{reg.contains(r.poles[0], rtol=1e-4)} (free: "
                             f"{reg.contains(free.poles[0], rtol=1e-4)})",
                             f"{time.perf_counter() - t:.1f} s"))
            except Exception as exc:  # noqa: BLE001 - a benchmark reports failures
                rows.append((kind, label, "failed", str(exc)[:60], "", "", "", "",
                             f"{time.perf_counter() - t:.1f} s"))
            print(rows[-1], flush=True)
    del np
    print("\n| feedback | region | γ (LMI) | ‖T_zw‖∞ achieved | max Re λ (1/s) | min ζ | "
          "max |λ| (rad/s) | in region (unconstrained) | time |\n|---|---|---|---|---|---|---|"
          "---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")


def part_multi(members=None):
    """``members``: indices into :func:`compact_vertices`'s list (default: all seven)."""
    from aris_ctrl.design import lmi_regions as lr

    t = time.perf_counter()
    dps, labels = compact_vertices()
    if members is not None:
        dps, labels = [dps[i] for i in members], [labels[i] for i in members]
    print(f"vertices built in {time.perf_counter() - t:.1f} s", flush=True)
    Ps = [d.P for d in dps]
    nm, nc = dps[0].nmeas, dps[0].ncon
    nom = lr.region_state_feedback(Ps[0], nm, nc, None)
    from aris_ctrl.errors import SynthesisError

    try:
        mm = lr.multi_model_state_feedback(Ps, nm, nc)
    except SynthesisError as exc:  # e.g. an inaccurate solution that is no certificate
        print(f"\nmulti-model state feedback: {exc} ({time.perf_counter() - t:.1f} s)")
        return
    nom_at = []
    for P in Ps:
        S = lr._state_plant(P, nc, nm)  # noqa: SLF001 - benchmark only
        nom_at.append(lr.closed_loop_norm(S, nom.controller, P.nstates, nc)[1])
    mo = lr.multi_model_output_feedback(Ps, nm, nc, state_feedback=mm)
    from aris_ctrl.design import synthesis as syn

    ric = syn.hinf(dps[0])
    ric_at = [lr.closed_loop_norm(P, ric.controller, nm, nc)[1] for P in Ps]
    print(f"\nstate feedback: nominal γ {nom.gamma:.4g}, multi-model certified γ "
          f"{mm.gamma:.4g} ({mm.info['time_total']:.1f} s); output feedback (Kalman at the "
          f"nominal + multi-model gain): common certificate {mo.info['certificate']['status']}"
          f", γ {_fmt(mo.gamma)} ({mo.info['time_total']:.1f} s)\n")
    print("| vertex | SF nominal gain ‖T‖∞ | SF multi-model ‖T‖∞ | OF Riccati (nominal) ‖T‖∞ "
          "| OF multi-model ‖T‖∞ |\n|---|---|---|---|---|")
    for i, lab in enumerate(labels):
        print(f"| {lab} | {_fmt(nom_at[i])} | {_fmt(mm.hinf[i])} | {_fmt(ric_at[i])} | "
              f"{_fmt(mo.hinf[i])} |")


def part_mixed(dp):
    from aris_ctrl.design import lmi_regions as lr

    P = dp.P
    nw = P.ninputs - dp.ncon
    nz = P.noutputs - dp.nmeas
    import numpy as np

    w_st = [i for i, n in enumerate(dp.w_names) if n.startswith(("w_as_", "w_als_"))]
    # the compact plant's acceleration outputs feed the stator through (linkage inertia):
    # the H2 channel is stator → the outputs without feedthrough (rattle, effort)
    z2 = [i for i in range(nz) if not np.any(P.D[i, w_st])]
    print(f"H2 channel: {[dp.w_names[i] for i in w_st]} → {[dp.z_names[i] for i in z2]}; "
          f"H∞ on all {nw} w → all {nz} z", flush=True)
    free = lr.mixed_h2_hinf_state_feedback(P, dp.nmeas, dp.ncon, w_st, z2, None)
    hopt = lr.region_state_feedback(P, dp.nmeas, dp.ncon, None)
    rows = [("none (H2-optimal)", free)]
    for f in (2.0, 1.2, 1.05):
        g = f * hopt.info["gamma_star"]
        try:
            rows.append((f"{f:g} × γ*∞ = {g:.4g}",
                         lr.mixed_h2_hinf_state_feedback(P, dp.nmeas, dp.ncon, w_st, z2, g)))
        except Exception as exc:  # noqa: BLE001
            print("failed", f, exc)
    print(f"\nH∞-optimal state feedback γ* = {hopt.info['gamma_star']:.4g} (its H2 on the "
          "channel: see below)\n")
    print("| H∞ bound | H2 bound √tr Z | H2 achieved (stator channel) | ‖T_zw‖∞ achieved | "
          "time |\n|---|---|---|---|---|")
    for lab, r in rows:
        print(f"| {lab} | {_fmt(r.h2_bound)} | {_fmt(r.h2[0])} | {_fmt(r.hinf[0])} | "
              f"{r.info['time_total']:.1f} s |")


def main(argv=None):
    from bench_lmi import plants

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="all", choices=("region", "multi", "mixed", "all"))
    ap.add_argument("--members", default=None,
                    help="multi: comma-separated indices of the vertices to use (0 nominal, "
                         "1–4 the mass × umbilical corners, 5–6 the poses; default all)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    dp = plants()["compact (18)"]
    if args.part in ("region", "all"):
        part_region(dp)
    if args.part in ("multi", "all"):
        part_multi(None if args.members is None
                   else [int(i) for i in args.members.split(",")])
    if args.part in ("mixed", "all"):
        part_mixed(dp)


if __name__ == "__main__":
    main()
