"""Benchmark of the nonlinear model (not a test): build time, one right-hand-side evaluation,
and 10 s of the figure-2 scenario.  Each figure is the median of several runs.

Run: ``python benchmarks/bench_model.py``.  Targets on a 2-core machine: build ≤ 5 s, one
evaluation ≤ 20 µs, 10 s simulated in ≤ 20 ms wall.
"""

from __future__ import annotations

import statistics
import time
import warnings

import numpy as np

from aris_ctrl.analysis.simulate import Signal, simulate
from aris_ctrl.mechanics.plant import build_plant
from aris_ctrl.model.reader import load_model


def _median(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def measure(repeat: int = 5) -> dict:
    """Returns a dict of figures (seconds) for the nominal 48-coordinate model."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = load_model(variant="low").without_umbilicals()
    build = _median(lambda: build_plant(model), repeat)
    plant = build_plant(model)
    k, c, rd, df, phys = plant.default_parameters()
    x = np.r_[0.05, -0.03, 0.02, 0.02, -0.01, 0.03, 0.01, 0.02, -0.01, 0.003, 0.002, -0.001]
    w = np.zeros(plant.n_act + 12)
    n = 2000
    X = np.tile(x.reshape(-1, 1), (1, n))
    mapped = plant.rhs.map(n)
    P = [np.tile(np.asarray(v, float).reshape(-1, 1), (1, n)) for v in (w, k, c, rd, [df], phys)]
    batch = _median(lambda: mapped(X, *P), repeat) / n   # no Python-call overhead
    single = _median(lambda: plant.rhs(x, w, k, c, rd, df, phys), 200)
    grid = np.linspace(0, 10, 1001)
    inputs = {"fd_x": Signal.constant(1.0)}
    simulate(plant, grid, inputs)  # creates and caches the integrators
    sim = _median(lambda: simulate(plant, grid, inputs), repeat)
    res = simulate(plant, grid, inputs)
    k_mod = np.ones_like(k)  # moderate stiffness: no full extension, the whole 10 s
    simulate(plant, grid, inputs, stiffness=k_mod)
    sim_mod = _median(lambda: simulate(plant, grid, inputs, stiffness=k_mod), repeat)
    return {"fig2_moderate_wall_s": sim_mod, "build_s": build, "rhs_eval_s": batch,
            "rhs_call_s": single, "fig2_wall_s": sim, "fig2_simulated_s": float(res.t[-1]),
            "rhs_instructions": plant.rhs.n_instructions()}


def main():
    m = measure()
    print(f"build (48 coordinates, 42 constraints)  {m['build_s']:.3f} s   (target ≤ 5 s)")
    print(f"one RHS evaluation, interpreted SX       {m['rhs_eval_s'] * 1e6:.1f} µs "
          f"(batched; {m['rhs_call_s'] * 1e6:.1f} µs per Python call; "
          f"{m['rhs_instructions']} instructions)   (target ≤ 20 µs)")
    print(f"figure-2 scenario, {m['fig2_simulated_s']:.2f} s simulated (stops at full "
          f"extension) in {m['fig2_wall_s'] * 1e3:.0f} ms wall "
          f"= {m['fig2_wall_s'] / m['fig2_simulated_s'] * 10e3:.0f} ms per 10 s   "
          f"(target ≤ 20 ms per 10 s)")
    print(f"the same input at moderate stiffness, 10 s simulated in "
          f"{m['fig2_moderate_wall_s'] * 1e3:.0f} ms wall (no linkage near its limit)")


if __name__ == "__main__":
    main()
