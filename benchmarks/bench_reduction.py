"""Controller order reduction on ``designs/hinf_default.toml``'s 54-state H∞ controller.

For each weighting of :mod:`aris_ctrl.design.reduction` and a set of orders: the achieved
closed-loop H∞ norm on the full 54-state design plant (recomputed, slycot ab13dd); for the
``input`` weighting also the multiloop balanced disk margins α of the physical loop at the
coil commands and at the measurements, sampled at the design's 1 kHz (Tustin controller,
zero-order-hold plant; ``control.disk_margins``); then :func:`smallest_order`'s answer.
Prints Markdown tables.

Run: ``python benchmarks/bench_reduction.py [--points 120]``.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ORDERS = (54, 50, 48, 46, 44, 40, 36, 34, 32, 31, 30, 28, 24, 20)
MARGIN_ORDERS = (54, 48, 40, 36, 32, 31, 30)


def main(argv=None):
    import numpy as np
    from bench_lmi import plants

    from aris_ctrl.design import reduction as rd
    from aris_ctrl.design import synthesis as syn
    from aris_ctrl.design.margins import frequency_grid
    from aris_ctrl.design.spec import designs_dir, load_design

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=120, help="margin grid points")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    spec = load_design(designs_dir() / "hinf_default.toml")
    dp = plants()["hinf_default (54)"]
    t = time.perf_counter()
    res = syn.hinf(dp, suboptimality=spec.synthesis["suboptimality"])
    print(f"hinf: {res.controller.nstates} states, γ claimed {res.gamma:.5g}, achieved "
          f"{res.hinf:.5g} ({time.perf_counter() - t:.1f} s)", flush=True)
    K = res.controller
    print("\n| order | " + " | ".join(rd.WEIGHTINGS) + " |\n"
          + "|---" * (len(rd.WEIGHTINGS) + 1) + "|")
    weights = {w: rd.closed_loop_weights(dp.P, K, dp.nmeas, dp.ncon, w) for w in rd.WEIGHTINGS}
    for o in ORDERS:
        cells = []
        for w in rd.WEIGHTINGS:
            rc = rd.reduce_controller(dp.P, K, dp.nmeas, dp.ncon, o, w, weights=weights[w],
                                      full_hinf=res.hinf)
            cells.append(f"{rc.hinf:.4g}" if rc.stable else "unstable")
        print(f"| {o} | " + " | ".join(cells) + " |", flush=True)
    f = frequency_grid(spec.sample_time, args.points)
    G = dp.analysis_plant()[list(dp.measurement_names), list(dp.command_names)]
    from aris_ctrl.design.loop import discretize

    print("\n| order | ‖T_zw‖∞ achieved | α in (coils) | α out (measurements) | "
          "time |\n|---|---|---|---|---|")
    for o in MARGIN_ORDERS:
        t = time.perf_counter()
        rc = rd.reduce_controller(dp.P, K, dp.nmeas, dp.ncon, o, "input",
                                  weights=weights["input"], full_hinf=res.hinf)
        if rc.stable:
            Kd = discretize(dp.to_physical(rc.controller), spec.sample_time,
                            spec.discretization)
            m = rd.loop_disk_margins(dp, G, Kd, f)
            cells = [f"{rc.hinf:.5g}", f"{m['alpha_in']:.3f} ({m.get('alpha_in_hz', np.nan):.3g}"
                     " Hz)", f"{m['alpha_out']:.3f} ({m.get('alpha_out_hz', np.nan):.3g} Hz)"]
        else:
            cells = ["unstable", "—", "—"]
        print(f"| {o} | " + " | ".join(cells) + f" | {time.perf_counter() - t:.1f} s |",
              flush=True)
    t = time.perf_counter()
    out = rd.smallest_order(dp, K, weighting="input", tolerance=0.02,
                            sample_time=spec.sample_time, margin_points=args.points)
    ch = out["chosen"]
    print(f"\nsmallest_order(input, tolerance 2 %, sampled 1 kHz): order {out['order']}, "
          f"achieved {ch.hinf:.5g} (full {out['full'].hinf:.5g}), α in "
          f"{ch.margins.get('alpha_in', float('nan')):.3f} (full "
          f"{out['full'].margins['alpha_in']:.3f}), α out "
          f"{ch.margins.get('alpha_out', float('nan')):.3f} (full "
          f"{out['full'].margins['alpha_out']:.3f}); {time.perf_counter() - t:.0f} s")


if __name__ == "__main__":
    main()
