"""H∞ by Riccati and by LMI on the ARIS design plants: γ claimed, norm achieved, time.

Plants: the 18-state compact plant of ``tests/test_synthesis.py`` (constant performance
weight) and ``designs/hinf_default.toml``'s 54-state plant (built as
:func:`aris_ctrl.io.gains.run_design` does: the weighted generalized plant, 30 w, 18 z,
12 y, 6 u).  On both: sb10ad at γ_opt and 1.02 γ_opt; on the compact plant the LMIs (joint
projection form, change of variables, and the two-step projection LMI at (1 + δ)·γ_opt,
``hinf_lmi(decoupled=True)``).  ``--full`` runs the LMIs on the 54-state plant too
(``--time-limit`` seconds per solve): on a 2-core machine at load ~10 each two-step attempt
takes about 15 min and the joint one about 35 min, and none has found a strictly feasible
point there (``benchmarks/RESULTS.md``, issue 14 item 2).  Prints a Markdown table with
wall and CPU seconds (``time.process_time``: all threads of this process) and the load
average.

Run: ``python benchmarks/bench_lmi.py [--full] [--time-limit 600]``.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def plants():
    import numpy as np

    from aris_ctrl.analysis.linearize import linearize
    from aris_ctrl.design.plant import ActuatorData, SensorData, Weights, build_design_plant
    from aris_ctrl.design.spec import design_model, design_plant, designs_dir, load_design
    from aris_ctrl.mechanics.plant import build_plant
    from aris_ctrl.model.reader import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = load_model()
        G = linearize(build_plant(m), stiffness=0.001, dist_point=(0.0, 0.0, 0.0))
        compact = build_design_plant(G, m, ActuatorData(), SensorData(gap_noise=1e-4),
                                     weights=Weights(accel_order=0, accel_hf_gain=3.0,
                                                     effort=0.1))
        spec = load_design(designs_dir() / "hinf_default.toml")
        model = design_model(spec)
        k = np.concatenate([lk.stiffness for lk in model.linkages])
        c = np.concatenate([lk.damping for lk in model.linkages])
        Gf = linearize(build_plant(model), stiffness=k, damping=c, dist_point=(0.0, 0.0, 0.0))
        full = design_plant(spec, Gf, model)
    return {"compact (18)": compact, "hinf_default (54)": full}


def margin_with(solver: str, suboptimality: float = 1.02, bound: float = 1e4,
                verbose: bool = True) -> None:
    """The projection LMI's strictness margin τ on the 54-state plant at ``suboptimality ×``
    sb10ad's γ_opt (``R, S ⪯ bound``), solved by another cvxpy solver instead of Clarabel
    (e.g. ``SDPA``: ``pip install sdpa-python``, not a dependency of the project): is the
    missing strictly feasible point Clarabel's or the LMI's?"""
    import cvxpy as cp

    from aris_ctrl.design import lmi
    from aris_ctrl.design import synthesis as syn
    from aris_ctrl.design.scaling import scale_plant

    dp = plants()["hinf_default (54)"]
    g0 = syn.synthesize(dp, "hinf").solver["gamma_optimal"]
    blocks = scale_plant(dp.P, dp.nmeas, dp.ncon, frequency=True).blocks()

    def solve(prob, time_limit, attempts=None):
        t0 = time.perf_counter()
        try:
            prob.solve(solver=getattr(cp, solver), verbose=verbose)
        except cp.error.SolverError as exc:
            return "solver_error", str(exc), time.perf_counter() - t0
        return prob.status, None, time.perf_counter() - t0

    lmi._solve = solve  # noqa: SLF001 - a benchmark swaps the solver
    t, c = time.perf_counter(), time.process_time()
    sol = lmi.projection_lmi(blocks, gamma=suboptimality * g0, bound=bound)
    print(f"{solver}: γ = {suboptimality} γ_opt = {suboptimality * g0:.5g}, R, S ⪯ {bound:g}: "
          f"status {sol.info['status']}, margin τ {sol.margin:.3e}; wall "
          f"{time.perf_counter() - t:.0f} s, CPU {time.process_time() - c:.0f} s, load "
          f"{os.getloadavg()[0]:.1f}")


def main(argv=None):
    from aris_ctrl.design import synthesis as syn

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="LMI on the 54-state plant too")
    ap.add_argument("--time-limit", type=float, default=600.0)
    ap.add_argument("--margin-with", metavar="SOLVER", default=None,
                    help="only the 54-state projection LMI's margin at 1.02 γ_opt, solved by "
                         "this cvxpy solver (e.g. SDPA)")
    args = ap.parse_args(argv)
    if args.margin_with:
        margin_with(args.margin_with)
        return
    rows = []
    for name, dp in plants().items():
        runs = [("Riccati sb10ad (γ_opt)", syn.hinf, {}),
                ("Riccati sb10ad, 1.02 γ_opt", syn.hinf, {"suboptimality": 1.02})]
        if name.startswith("compact") or args.full:
            runs += [("two-step projection LMI at (1 + δ) γ_opt, verified", syn.hinf_lmi,
                      {"decoupled": True, "time_limit": args.time_limit}),
                     ("projection LMI (verified)", syn.hinf_lmi,
                      {"time_limit": args.time_limit}),
                     ("change-of-variables LMI, D_K = 0", syn.hinf_lmi,
                      {"strictly_proper": True, "time_limit": args.time_limit})]
        for label, fn, opts in runs:
            t, c = time.perf_counter(), time.process_time()
            try:
                r = fn(dp, **opts)
                rows.append((label, name, f"{r.gamma:.5g}",
                             f"{r.solver.get('gamma_optimal', float('nan')):.5g}",
                             f"{r.hinf:.5g}", f"{time.perf_counter() - t:.1f} s",
                             f"{time.process_time() - c:.1f} s", f"{os.getloadavg()[0]:.1f}"))
            except Exception as exc:  # noqa: BLE001 - a benchmark reports every failure
                rows.append((label, name, "—", "—", f"failed: {str(exc)[:60]}",
                             f"{time.perf_counter() - t:.1f} s",
                             f"{time.process_time() - c:.1f} s", f"{os.getloadavg()[0]:.1f}"))
            print(" | ".join(rows[-1]), flush=True)
    print("\n| method | plant (states) | γ claimed | γ optimal (method's) | ‖T_zw‖∞ achieved "
          "| wall | CPU | load |\n|---|---|---|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
