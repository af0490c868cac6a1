"""The continuous-time simulator and the plant's first C compile, old path vs new, one run.

Issue 16 items 2 (no Python in the simulator's loop) and 3 (cheaper C to compile).  Both
paths are selectable in the package, and this script measures them side by side:

* **old**: ``simulate(..., engine="python")`` on ``compiled_plant(..., layout="separate")``
  (one library per Function; the simulator's guarded rhs compiled as its own library too,
  as ``bench_formulations.py`` counted it);
* **new**: ``simulate(..., engine="fused")`` (the default) on ``compiled_plant(...)``
  (``layout="library"``, the default: one library, the right-hand side's C once).

Rows: figure 2 (``simulate(plant, linspace(0, 10, 1001), {'fd_x': 1 lbf},
stiffness=low)`` on the paper's model) and figure 1 (1 lbf at 0.2 rad/s), wall and process
CPU per 10 s simulated (median of ``--repeat`` warm runs); the ODE alone (one integrator
call over the simulated span, the simulator's CVODES settings); the cold-cache compile (wall,
and CPU of this process plus its ``gcc`` children); C sizes and instructions; compile time
and per-evaluation speed for several flags; the agreement of the two paths.

Run ``python benchmarks/bench_simulation.py [--repeat 9] [--json out.json]``; it prints a
markdown table (``ARIS_CTRL_CACHE`` is left alone: every compile here goes to a fresh
temporary folder).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

#: Flags compared for the new library (the first is codegen's default).
FLAG_SETS = (("-O1", "-fPIC", "-shared"), ("-Og", "-fPIC", "-shared"),
             ("-O2", "-fPIC", "-shared"), ("-O0", "-fPIC", "-shared"))


def _model():
    from aris_ctrl.model.reader import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_model(variant="low").without_umbilicals()


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _clock():
    return time.perf_counter(), time.process_time(), _cpu_children()


def _since(c0) -> dict:
    w, p, ch = _clock()
    return {"wall_s": w - c0[0], "cpu_s": (p - c0[1]) + (ch - c0[2]), "gcc_cpu_s": ch - c0[2]}


def compile_cold(plant, tmp: Path) -> dict:
    """Both layouts on empty caches (what a first simulation or closed-loop run compiles)."""
    from aris_ctrl.analysis.compiled import (
        compiled_plant,
        guarded_rhs,
        library_parts,
        plant_library,
        sim_outputs,
    )
    from aris_ctrl.numerics import codegen

    out = {}
    c0 = _clock()
    guarded_rhs(plant, tmp / "old")
    old = compiled_plant(plant, tmp / "old", layout="separate")
    out["old"] = _since(c0)
    c0 = _clock()
    new = compiled_plant(plant, tmp / "new")
    out["new"] = _since(c0)
    libs = {}
    for f in (plant.rhs, plant.inverse, plant.outputs, guarded_rhs(plant, compile=False)):
        b = codegen.build_info(f, tmp / "old", jacobian=False) or {}
        libs[f.name()] = {"c_bytes": b.get("c_bytes"), "instructions": f.n_instructions()}
    out["old"]["libraries"] = libs
    c0 = _clock()  # the same two libraries, one gcc after the other
    for name, fs in plant_library(plant).items():
        codegen.compile_library(fs, name, tmp / "serial")
    out["new_serial"] = _since(c0)
    meta = [json.loads(p.read_text()) for p in (tmp / "new").glob("aris_plant_*.json")]
    parts = {f.name(): f.n_instructions()
             for f in (*library_parts(plant), plant.inverse, sim_outputs(plant))}
    out["new"]["libraries"] = {"aris_plant": {"c_bytes": sum(m["c_bytes"] for m in meta),
                                              "instructions": sum(parts.values())},
                               "parts": parts}
    return out, old, new


def _batch(plant, n=1000, seed=0):
    import casadi as ca

    rng = np.random.default_rng(seed)
    X = np.vstack([rng.uniform(-0.02, 0.02, (6, n)), rng.uniform(-0.1, 0.1, (6, n))])
    W = rng.uniform(-1.0, 1.0, (plant.n_act + 12, n))
    P = plant.parameters(1.0)
    return [ca.DM(X), ca.DM(W)] + [ca.DM(np.tile(np.asarray(a, float).reshape(-1, 1), (1, n)))
                                   for a in plant.split_parameters(P)]


def flags(plant, tmp: Path, rounds: int) -> dict:
    """The new library at each of :data:`FLAG_SETS`: cold compile, then CPU per evaluation
    of ``rhs`` and ``outputs`` (1000-state batch, arguments converted once; interleaved
    rounds, the smallest)."""
    from aris_ctrl.analysis.compiled import compiled_plant

    out, maps = {}, {}
    args = _batch(plant)
    n = 1000
    for fl in FLAG_SETS:
        c0 = _clock()
        cp = compiled_plant(plant, tmp / ("flags" + "".join(fl)), flags=fl)
        out[" ".join(fl)] = _since(c0)
        maps[" ".join(fl)] = {"rhs": cp.rhs.map(n), "outputs": cp.outputs.map(n)}
    times = {k: {"rhs": [], "outputs": []} for k in maps}
    for _ in range(rounds):
        for k, m in maps.items():
            for name, f in m.items():
                c0 = time.process_time()
                f(*args)
                times[k][name].append(time.process_time() - c0)
    for k in out:
        out[k]["rhs_us"] = min(times[k]["rhs"]) / n * 1e6
        out[k]["outputs_us"] = min(times[k]["outputs"]) / n * 1e6
    return out


def scenarios():
    from aris_ctrl.analysis.simulate import Signal

    return {"fig2": {"fd_x": Signal.constant(1.0)}, "fig1": {"fd_x": Signal.sine(1.0, 0.2)}}


def figures(old_plant, new_plant, repeat: int) -> dict:
    """Wall and CPU per 10 s simulated, both paths, interleaved runs; agreement."""
    from aris_ctrl.analysis.simulate import simulate

    k = np.concatenate([lk.stiffness for lk in old_plant.model.linkages])
    grid = np.linspace(0.0, 10.0, 1001)
    paths = {"old": (old_plant, "python"), "new": (new_plant, "fused")}
    out = {}
    for name, inputs in scenarios().items():
        runs = {p: simulate(pl, grid, inputs, stiffness=k, engine=e)
                for p, (pl, e) in paths.items()}  # warm-up: integrators built
        wall, cpu = {p: [] for p in paths}, {p: [] for p in paths}
        for _ in range(repeat):
            for p, (pl, e) in paths.items():
                t0, c0 = time.perf_counter(), time.process_time()
                simulate(pl, grid, inputs, stiffness=k, engine=e)
                wall[p].append(time.perf_counter() - t0)
                cpu[p].append(time.process_time() - c0)
        span = float(runs["new"].t[-1] - runs["new"].t[0])
        d = {"simulated_s": span, "event_old": str(runs["old"].event),
             "event_new": str(runs["new"].event)}
        for p in paths:
            d[p] = {"wall_per_10s": statistics.median(wall[p]) * 10 / span,
                    "cpu_per_10s": statistics.median(cpu[p]) * 10 / span}
        a, b = runs["old"], runs["new"]
        d["event_dt"] = (abs(a.event.time - b.event.time) if a.event and b.event else None)
        d["agreement"] = {f: float(np.abs(getattr(a, f) - getattr(b, f)).max()
                                   / max(np.abs(getattr(a, f)).max(), 1e-300))
                          for f in ("x", "q", "transmission", "length", "energy", "kinetic",
                                    "closure", "position_S", "inputs")}
        d["ode"] = ode_alone(paths, inputs, k, span, repeat)
        d["breakdown"] = breakdown(new_plant, inputs, k, repeat)
        out[name] = d
    return out


def breakdown(plant, inputs, k, repeat) -> dict:
    """Where the new path's CPU goes in one run: the CasADi calls by kind (the chunks'
    integration and transmission checks, the event's sub-grid and Brent iterations, the
    recorded outputs), the rest being Python (medians over ``repeat`` runs)."""
    from aris_ctrl.analysis import simulate as sim

    grid = np.linspace(0.0, 10.0, 1001)
    orig, spent = sim._buffer_call, {}

    def timed(f, *args):
        c0 = time.process_time()
        try:
            return orig(f, *args)
        finally:
            name = f.name()
            kind = ("event" if name in ("sim_chunk_32", "sim_chunk_1", "tau_min") else
                    "outputs" if name.startswith("sim_collect") else "chunks")
            spent[kind] = spent.get(kind, 0.0) + time.process_time() - c0
    sim._buffer_call = timed
    rows = []
    try:
        for _ in range(repeat):
            spent.clear()
            c0 = time.process_time()
            sim.simulate(plant, grid, inputs, stiffness=k)
            rows.append({**spent, "total": time.process_time() - c0})
    finally:
        sim._buffer_call = orig
    out = {key: statistics.median(r.get(key, 0.0) for r in rows)
           for key in ("chunks", "event", "outputs", "total")}
    out["python"] = out["total"] - out["chunks"] - out["event"] - out["outputs"]
    return out


def ode_alone(paths, inputs, k, span, repeat) -> dict:
    """One integrator call over the simulated span (as many outputs as the grid has there):
    the old path's ODE (MX: rhs and inverse calls, guard) and the new one's (one guarded
    rhs call)."""
    from aris_ctrl.analysis import simulate as sim

    n = int(round(span / 0.01))
    out = {}
    for p, (pl, e) in paths.items():
        p_num = pl.parameters(k)
        run = (sim._FusedRun if e == "fused" else sim._PythonRun)(
            pl, pl.input_names, inputs, p_num, 0.05, {})
        if e == "fused":
            run._build_chunk(n)
            F = run.cache[("ode", n, *run.key)]
        else:
            F = run.integ(n)
        P = np.r_[0.0, span, p_num]
        F(x0=np.zeros(12), p=P)
        cpu = []
        for _ in range(repeat):
            c0 = time.process_time()
            F(x0=np.zeros(12), p=P)
            cpu.append(time.process_time() - c0)
        st = F.stats()
        out[p] = {"cpu_per_10s": statistics.median(cpu) * 10 / span,
                  "n_rhs": int(st.get("nfevals", 0)), "n_steps": int(st.get("nsteps", 0))}
    return out


def _ms(s) -> str:
    return "—" if s is None else (f"{s * 1e3:.3g} ms" if s < 1 else f"{s:.3g} s")


def report(R: dict) -> str:
    L = [f"bench_simulation.py, {R['date']}, load average {R['load'][0]:.2f} → "
         f"{R['load'][1]:.2f} (2 cores); old = engine='python' on layout='separate', "
         f"new = engine='fused' on layout='library'", "",
         "| measurement | old | new | ratio | goal |", "|---|---:|---:|---:|---|"]
    for name in ("fig2", "fig1"):
        d = R["figures"][name]
        o, n = d["old"], d["new"]
        L.append(f"| {name} ({d['simulated_s']:.2f} s simulated), wall per 10 s (CPU) | "
                 f"{_ms(o['wall_per_10s'])} ({_ms(o['cpu_per_10s'])}) | "
                 f"{_ms(n['wall_per_10s'])} ({_ms(n['cpu_per_10s'])}) | "
                 f"{o['wall_per_10s'] / n['wall_per_10s']:.1f}× "
                 f"({o['cpu_per_10s'] / n['cpu_per_10s']:.1f}×) | "
                 f"{'≤ 20 ms' if name == 'fig2' else ''} |")
        oo, on = d["ode"]["old"], d["ode"]["new"]
        L.append(f"| {name}: the ODE alone, CPU per 10 s (RHS evaluations) | "
                 f"{_ms(oo['cpu_per_10s'])} ({oo['n_rhs']}) | {_ms(on['cpu_per_10s'])} "
                 f"({on['n_rhs']}) | {oo['cpu_per_10s'] / on['cpu_per_10s']:.1f}× | |")
    c = R["compile"]
    L.append(f"| first compile of the plant, cold cache: wall (CPU incl. gcc) | "
             f"{_ms(c['old']['wall_s'])} ({_ms(c['old']['cpu_s'])}) | "
             f"{_ms(c['new']['wall_s'])} ({_ms(c['new']['cpu_s'])}) | "
             f"{c['old']['wall_s'] / c['new']['wall_s']:.1f}× "
             f"({c['old']['cpu_s'] / c['new']['cpu_s']:.1f}×) | ≤ 15 s |")
    L.append(f"| … the new libraries compiled one after the other | | "
             f"{_ms(c['new_serial']['wall_s'])} ({_ms(c['new_serial']['cpu_s'])}) | | |")
    old_c = sum(v["c_bytes"] or 0 for v in c["old"]["libraries"].values())
    new_c = c["new"]["libraries"]["aris_plant"]["c_bytes"] or 0
    old_i = sum(v["instructions"] for v in c["old"]["libraries"].values())
    new_i = c["new"]["libraries"]["aris_plant"]["instructions"]
    L.append(f"| C generated (SX instructions compiled) | {old_c / 1e3:.0f} kB ({old_i}) | "
             f"{new_c / 1e3:.0f} kB ({new_i}) | {old_c / max(new_c, 1):.1f}× | |")
    L += ["", "Libraries: old " + ", ".join(
        f"{k} {v['c_bytes'] / 1e3:.0f} kB / {v['instructions']} instr."
        for k, v in c["old"]["libraries"].items() if v["c_bytes"])
          + "; new two libraries, " + ", ".join(
        f"{k} {v} instr." for k, v in c["new"]["libraries"]["parts"].items()), "",
          "Flags (new library, cold compile; CPU per evaluation, 1000-state batch):", "",
          "| flags | compile wall | compile CPU (gcc) | rhs | outputs |",
          "|---|---:|---:|---:|---:|"]
    for k, v in R["flags"].items():
        L.append(f"| `{k}` | {_ms(v['wall_s'])} | {_ms(v['cpu_s'])} ({_ms(v['gcc_cpu_s'])}) | "
                 f"{v['rhs_us']:.2f} µs | {v['outputs_us']:.2f} µs |")
    L += ["", "Where the new path's CPU goes, per run (median): "
          + "; ".join(f"{name}: " + ", ".join(
              f"{key} {_ms(R['figures'][name]['breakdown'][key])}"
              for key in ("chunks", "event", "outputs", "python", "total"))
              for name in ("fig2", "fig1")) + " (chunks: integration and transmission "
          "checks; event: sub-grid and Brent iterations; outputs: the recorded outputs)."]
    L += ["", "Agreement, new vs old (largest relative difference over the run):", ""]
    for name in ("fig2", "fig1"):
        d = R["figures"][name]
        worst = max(d["agreement"].values())
        L.append(f"* {name}: event time |Δt| = {d['event_dt']:.3g} s, messages "
                 f"{'identical' if d['event_old'] == d['event_new'] else 'DIFFER'} "
                 f"(`{d['event_new']}`); trajectories and outputs ≤ {worst:.3g}")
    return "\n".join(L)


def run(repeat: int = 9, rounds: int = 30, *, with_flags: bool = True) -> dict:
    """Every measurement of this script (the raw figures :func:`report` renders): the cold
    compile of both layouts, figures 1 and 2 on both engines, and (``with_flags``) the
    compiler flags; also called by ``run_all.py --only simulation``."""
    os.environ.pop("ARIS_CTRL_COMPILE", None)
    from aris_ctrl.mechanics.plant import build_plant

    R = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
         "load": [os.getloadavg()[0]]}
    with tempfile.TemporaryDirectory(prefix="bench-sim-") as tmp:
        plant = build_plant(_model())
        R["compile"], old, new = compile_cold(plant, Path(tmp))
        R["figures"] = figures(old, new, repeat)
        R["flags"] = flags(build_plant(_model()), Path(tmp), rounds) if with_flags else {}
    R["load"].append(os.getloadavg()[0])
    return R


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--rounds", type=int, default=30)
    ap.add_argument("--no-flags", action="store_true", help="skip the flags comparison")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    R = run(args.repeat, args.rounds, with_flags=not args.no_flags)
    text = report(R)
    print(text)
    if args.json:
        args.json.write_text(json.dumps(R, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
