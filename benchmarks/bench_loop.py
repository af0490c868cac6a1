"""The sampled closed loop and the main job, old and new side by side in one run (issue 16).

Each configuration runs in a child process of its own (a fresh process: no in-process cache
shared between them), one after the other, on the same machine state:

* **100 s of the sampled closed loop** — ``hinf_default.toml``'s broadband run (the design's
  discrete controller at 1 kHz, zero-order hold, RK4; ISS-like stator input, sensor noise,
  inertial start), compiled plant, for (formulation, loop) in :data:`LOOP_CONFIGS`:
  ``expanded``/``mapaccum`` is the old implementation (Kane's M and f as one graph, the step
  in CasADi's MX virtual machine in chunks of one ``mapaccum``), ``chains``/``mapaccum``
  the new right-hand side with the old loop, ``chains``/``compiled`` the new one (the whole
  step and its loop in C: ``NonlinearLoop.compiled_run``).  Wall and CPU time
  (``time.process_time``) of the whole run, inputs included; the largest state difference
  between the configurations' runs.
* **the main job** ``aris-design design designs/hinf_default.toml --force`` (robust analysis
  included) on a warm disk cache, for (formulation, loop) in :data:`JOB_CONFIGS`: wall and
  CPU time, and its ``merits.json`` kept for comparison.

The old loop is selected by :data:`aris_ctrl.design.validate.DEFAULT_LOOP` and the old
formulation by ``build_plant``'s default (``bench_formulations._use_formulation``).

Run ``python benchmarks/bench_loop.py --json out.json`` or through
``benchmarks/run_all.py --only loop`` (writes the section of RESULTS.md).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

DESIGN = "hinf_default.toml"
LOOP_CONFIGS = (("expanded", "mapaccum"), ("chains", "mapaccum"), ("chains", "compiled"))
JOB_CONFIGS = (("chains", "mapaccum"), ("chains", "compiled"))
SECTION = "## Sampled closed loop and main job, old and new (issue 16)"


def _select(form: str, loop: str) -> None:
    from aris_ctrl.design import validate
    from benchmarks.bench_formulations import _use_formulation

    _use_formulation(form)
    validate.DEFAULT_LOOP = loop


def _load() -> float:
    return os.getloadavg()[0]


def child_closed_loop(form: str, loop: str, duration: float, repeat: int, save) -> dict:
    _select(form, loop)
    from aris_ctrl.analysis.compiled import compiled_plant
    from aris_ctrl.design import synthesis as syn
    from aris_ctrl.design.loop import discretize
    from aris_ctrl.design.methods import method_options
    from aris_ctrl.design.validate import NonlinearLoop, broadband_inputs, simulate_closed_loop
    from benchmarks.run_all import _design_setup

    d = _design_setup()
    spec, plant, dp, k, c = d["spec"], d["plant"], d["dp"], d["k"], d["c"]
    res = syn.synthesize(dp, spec.method, **method_options(spec.method, spec.synthesis))
    Kd = discretize(dp.to_physical(res.controller, name="Kc"), spec.sample_time,
                    spec.discretization)
    t0 = time.perf_counter()
    compiled_plant(plant)
    step = NonlinearLoop(plant, dp, Kd, k, c, compiled=True).compiled_run() \
        if loop == "compiled" else None
    load_s = time.perf_counter() - t0
    runs, cpu, loads = [], [], []
    for _ in range(repeat):
        loads.append(_load())
        t0, c0 = time.perf_counter(), time.process_time()
        inp = broadband_inputs(dp, Kd, spec.validation, duration)
        run = simulate_closed_loop(plant, dp, Kd, inp["t"], inp["S"], inp["z0"], stiffness=k,
                                   damping=c, noise=inp["noise"], compiled=True)
        runs.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    if save:
        np.savez(save, z=run.z[:, :12], acc=run.flotor_acc, gaps=run.gaps, forces=run.forces)
    costs = _plant_costs(plant, run, k, c) if loop == "compiled" else None
    pieces = _pieces(plant, dp, Kd, spec, k, c, duration) if loop == "compiled" else None
    return {"plant_costs_s": costs, "pieces_cpu_s": pieces, "formulation": form, "loop": loop,
            "wall_s": statistics.median(runs),
            "cpu_s": statistics.median(cpu), "runs": runs, "cpus": cpu, "loads": loads,
            "compile_or_load_s": load_s, "duration_s": float(inp["t"][-1]),
            "n_samples": len(inp["t"]) - 1, "max_gap_ft": float(np.abs(run.gaps).max()),
            "max_force_lbf": float(np.abs(run.forces).max()),
            "step_library": None if step is None else step.library.name,
            "step_compile_s": None if step is None else step.compile_s,
            "rhs_instructions": plant.rhs.n_instructions(),
            "outputs_instructions": plant.outputs.n_instructions()}


def _pieces(plant, dp, Kd, spec, k, c, duration) -> dict:
    """CPU time of the compiled run's parts, as ``simulate_closed_loop`` does them: the
    inputs (stator record, noise, inertial start), the stator's acceleration at every
    sample's RK4 times (CasADi's linear interpolant), the C loop, the collection."""
    from aris_ctrl.design.validate import NonlinearLoop, broadband_inputs, stator_function

    out = {}

    def timed(name, fn):
        c0 = time.process_time()
        r = fn()
        out[name] = time.process_time() - c0
        return r
    inp = timed("inputs", lambda: broadband_inputs(dp, Kd, spec.validation, duration))
    L = NonlinearLoop(plant, dp, Kd, k, c, compiled=True)
    run = L.compiled_run()
    t = inp["t"]
    a_fun = stator_function(inp["S"], t)
    A = timed("stator samples", lambda: L.stator_samples(a_fun, t[:-1]))
    U, p = np.vstack([A, inp["noise"].T]), L.run_parameters()
    Zs, recs = timed("C loop", lambda: run(inp["z0"], U, p))
    Z = np.hstack([inp["z0"].reshape(-1, 1), Zs]).T
    timed("collection", lambda: L.collect(t, Z, a_fun, recs))
    return out


def _plant_costs(plant, run, k, c, n: int = 5000, rounds: int = 7) -> dict:
    """CPU time per call of the compiled plant's ``rhs`` and ``outputs`` (the calls the
    compiled step makes), each over ``n`` states of the run through one ``Function.map``;
    medians of ``rounds`` interleaved rounds."""
    import casadi as ca

    from aris_ctrl.analysis.compiled import compiled_plant

    cp = compiled_plant(plant)
    n = min(n, run.z.shape[0])
    P = plant.parameters(k, c, dist_point=(0.0, 0.0, 0.0))
    W = np.vstack([run.forces[:n].T, np.zeros((6, n)), run.stator[:n].T])
    args = [ca.DM(run.z[:n, :12].T), ca.DM(W)] + [
        ca.DM(np.tile(np.reshape(a, (-1, 1)), (1, n))) for a in plant.split_parameters(P)]
    maps = {name: getattr(cp, name).map(n, "serial") for name in ("rhs", "outputs")}
    times = {name: [] for name in maps}
    for fm in maps.values():
        fm(*args)
    for _ in range(rounds):
        for name, fm in maps.items():
            c0 = time.process_time()
            fm(*args)
            times[name].append((time.process_time() - c0) / n)
    return {name: statistics.median(v) for name, v in times.items()}


#: The main job's phases timed in CPU (module, function, label): wrapped, not profiled
#: (a profiler inflates Python-heavy code several-fold and leaves Fortran alone).
JOB_PHASES = (
    ("aris_ctrl.design.job", "_robust", "robust step"),
    ("aris_ctrl.design.robustness", "sampled_analysis", "… sampled analysis (17 members)"),
    ("aris_ctrl.design.margins", "loop_margins", "… nominal loop margins"),
    ("aris_ctrl.design.robustness", "mu_analysis", "… μ analysis"),
    ("aris_ctrl.design.margins", "disk_margin_curve",
     "disk margins (`control.disk_margins`: slycot ab13md per frequency)"),
    ("aris_ctrl.design.robustness", "mu_bound", "μ bounds (slycot ab13md per frequency)"),
    ("aris_ctrl.design.margins", "_classic",
     "classic loop-at-a-time margins (`control.stability_margins` on an FRD)"),
    ("aris_ctrl.design.job", "_validate", "nonlinear validation"),
    ("aris_ctrl.design.validate", "DwellRunner.__call__", "… sine dwells"),
    ("aris_ctrl.design.validate", "broadband_run", "… broadband run"),
    ("aris_ctrl.design.validate", "pose_robustness", "… pose robustness"),
    ("aris_ctrl.report.report", "write_plots", "report plots (matplotlib)"),
)


def _time_phases() -> dict:
    """Wrap :data:`JOB_PHASES` to accumulate their CPU time; the accumulator."""
    import functools
    import importlib

    acc: dict = {}
    for mod_name, attr, label in JOB_PHASES:
        owner = importlib.import_module(mod_name)
        *path, name = attr.split(".")
        for p in path:
            owner = getattr(owner, p)
        f = getattr(owner, name, None)
        if f is None:
            continue

        @functools.wraps(f)
        def timed(*a, _f=f, _label=label, **kw):
            c0 = time.process_time()
            try:
                return _f(*a, **kw)
            finally:
                e = acc.setdefault(_label, [0.0, 0])
                e[0] += time.process_time() - c0
                e[1] += 1
        setattr(owner, name, timed)
    return acc


def child_job(form: str, loop: str, out_dir: str) -> dict:
    """The main job once (the disk cache warm), into ``out_dir``, with the CPU time of its
    phases (:data:`JOB_PHASES`)."""
    _select(form, loop)
    acc = _time_phases()
    from aris_ctrl.cli import main as cli_main
    from aris_ctrl.design.spec import designs_dir

    load = _load()
    t0, c0 = time.perf_counter(), time.process_time()
    rc = cli_main(["design", str(designs_dir() / DESIGN), "--out", out_dir, "--force",
                   "--quiet"])
    return {"formulation": form, "loop": loop, "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0, "exit_code": rc, "load": load,
            "load_end": _load(), "phases_cpu_s": acc}


def _run_child(args, timeout: float = 1800.0) -> dict:
    from benchmarks.bench_formulations import run_script_child

    return run_script_child(__file__, args, timeout)


def _merits_difference(a: Path, b: Path) -> dict:
    """Largest relative difference between the numbers of two merits.json (same keys)."""
    worst = {"max_rel": 0.0, "where": None, "mismatched_keys": []}

    def walk(x, y, path):
        if isinstance(x, dict) and isinstance(y, dict):
            for k in sorted(set(x) | set(y)):
                if k not in x or k not in y:
                    worst["mismatched_keys"].append(f"{path}/{k}")
                elif "time" not in k:  # wall times differ by nature
                    walk(x[k], y[k], f"{path}/{k}")
        elif isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
            for i, (u, v) in enumerate(zip(x, y, strict=True)):
                walk(u, v, f"{path}[{i}]")
        elif isinstance(x, int | float) and isinstance(y, int | float) \
                and not isinstance(x, bool):
            if np.isfinite(x) and np.isfinite(y):
                r = abs(x - y) / max(abs(x), abs(y), 1e-300) if x != y else 0.0
                if r > worst["max_rel"]:
                    worst["max_rel"], worst["where"] = r, path
        elif x != y:
            worst["mismatched_keys"].append(path)
    walk(json.loads(a.read_text()), json.loads(b.read_text()), "")
    return worst


def run(duration: float = 100.0, repeat: int = 3, job: bool = True) -> dict:
    R = {"generated": time.strftime("%Y-%m-%d %H:%M %Z"), "load_at_start": _load(),
         "duration": duration}
    with tempfile.TemporaryDirectory() as tmp:
        saved = {}
        for form, loop in LOOP_CONFIGS:
            print(f"closed loop ({form}, {loop}) ...", flush=True)
            saved[form, loop] = Path(tmp) / f"{form}_{loop}.npz"
            R.setdefault("closed_loop", {})[f"{form}/{loop}"] = _run_child(
                ["closed-loop", form, loop, "--duration", str(duration), "--repeat",
                 str(repeat), "--save", str(saved[form, loop])])
        ref = saved["chains", "mapaccum"]
        agree = {}
        for (form, loop), path in saved.items():
            if path.exists() and ref.exists() and path != ref:
                a, b = np.load(path), np.load(ref)
                agree[f"{form}/{loop}"] = {
                    name: float(np.abs(a[name] - b[name]).max() / np.abs(b[name]).max())
                    for name in ("z", "acc", "gaps", "forces")}
        R["agreement_vs_chains_mapaccum"] = agree
        if job:
            merits = {}
            for form, loop in JOB_CONFIGS:
                print(f"main job ({form}, {loop}) ...", flush=True)
                out = Path(tmp) / f"job_{form}_{loop}"
                R.setdefault("job", {})[f"{form}/{loop}"] = _run_child(
                    ["job", form, loop, "--out", str(out)])
                merits[form, loop] = out / "hinf_default_report" / "merits.json"
            a, b = (merits[c] for c in JOB_CONFIGS[:2])
            if a.exists() and b.exists():
                R["job_merits_difference"] = _merits_difference(a, b)
    R["load_at_end"] = _load()
    return R


# --------------------------------------------------------------------------- report
def _t(s) -> str:
    if s is None:
        return "—"
    return f"{s * 1e3:.0f} ms" if s < 1 else f"{s:.3g} s" if s < 120 else f"{s / 60:.2g} min"


def _ratio(old, new) -> str:
    return "—" if not old or not new else f"{old / new:.2g}×"


def report(R: dict) -> str:
    cl, jb = R.get("closed_loop", {}), R.get("job", {})
    L = [SECTION, "",
         f"Measured {R['generated']} by `benchmarks/bench_loop.py` (alone or through "
         f"`run_all.py --only loop`), every configuration in a child process of its own, one "
         f"after the other; load average {R['load_at_start']:.1f} at the start, "
         f"{R['load_at_end']:.1f} at the end (2 cores).  CPU time (`time.process_time`) is "
         f"the robust figure on a shared machine; wall time is inflated by the load.", "",
         "| measurement | old | new | ratio (CPU) | goal | verdict |",
         "|---|---:|---:|---:|---:|---|"]
    old, mid, new = (cl.get(k, {}) for k in ("expanded/mapaccum", "chains/mapaccum",
                                             "chains/compiled"))
    d = R["duration"]

    def cell(r):
        if r.get("cpu_s") is None:
            return r.get("error", "—")
        return f"{_t(r['cpu_s'])} CPU ({_t(r['wall_s'])} wall)"
    ok = new.get("cpu_s") is not None and new["cpu_s"] * 100 / d <= 2.0
    L.append(f"| {d:g} s of sampled closed loop (`hinf_default`'s broadband run, 1 kHz, ZOH, "
             f"RK4, compiled plant); old: expanded formulation, step in a `mapaccum`; new: "
             f"chains, the whole step in C | {cell(old)} | {cell(new)} | "
             f"{_ratio(old.get('cpu_s'), new.get('cpu_s'))} | ≤ 2 s per 100 s | "
             f"{'met' if ok else '**missed**'} |")
    L.append(f"| … the new right-hand side with the old loop (chains, `mapaccum`) against the "
             f"whole step in C (chains, compiled) | {cell(mid)} | {cell(new)} | "
             f"{_ratio(mid.get('cpu_s'), new.get('cpu_s'))} | — | — |")
    jo, jn = (jb.get(k, {}) for k in ("chains/mapaccum", "chains/compiled"))
    if jb:
        okj = jn.get("wall_s") is not None and jn["wall_s"] <= 30
        L.append(f"| main job `aris-design design designs/hinf_default.toml` (robust analysis "
                 f"included), warm cache; old: the step in a `mapaccum`; new: in C "
                 f"| {cell(jo)} | {cell(jn)} | {_ratio(jo.get('cpu_s'), jn.get('cpu_s'))} | "
                 f"≤ 30 s wall | {'met' if okj else '**missed**'} |")
    L += ["", "Closed-loop runs (each the median of its repeats):", "",
          "| formulation | loop | wall | CPU | per sample (CPU) | load (each run) | "
          "largest gap | largest coil force | rhs / outputs instructions |",
          "|---|---|---:|---:|---:|---|---:|---:|---|"]
    for key, r in cl.items():
        if r.get("cpu_s") is None:
            L.append(f"| {key.replace('/', ' | ')} | {r.get('error', '—')} ||||||")
            continue
        L.append(f"| {r['formulation']} | {r['loop']} | {_t(r['wall_s'])} | {_t(r['cpu_s'])} "
                 f"| {r['cpu_s'] / r['n_samples'] * 1e6:.1f} µs | "
                 f"{', '.join(f'{v:.1f}' for v in r['loads'])} | {r['max_gap_ft']:.4g} ft | "
                 f"{r['max_force_lbf']:.4g} lbf | {r['rhs_instructions']} / "
                 f"{r['outputs_instructions']} |")
    ag = R.get("agreement_vs_chains_mapaccum", {})
    if ag:
        L += ["", "Largest difference from the chains/`mapaccum` run, relative to its largest "
              "value (plant state, flotor acceleration, gaps, coil forces): " + "; ".join(
                  f"{k}: " + ", ".join(f"{v:.1e}" for v in a.values()) for k, a in ag.items())
              + "."]
    pc = new.get("plant_costs_s")
    if pc and new.get("cpu_s"):
        per = new["cpu_s"] / new["n_samples"]
        plant_s = 3 * pc["rhs"] + pc["outputs"]
        L += ["", f"**What bounds the sampled loop.**  The goal, 2 s per 100 s at 1 kHz, is "
              f"20 µs per sample, everything included.  The new step calls the compiled "
              f"plant's C four times per sample: the outputs once (the measurement, the "
              f"sample's record and RK4's first stage, whose dynamic half is the outputs' "
              f"`udot`) and the right-hand side three times (RK4's other stages), plus the "
              f"kinematic half of the first stage (a few hundred instructions).  Measured "
              f"alone on the run's states in this process: right-hand side "
              f"{pc['rhs'] * 1e6:.2f} µs, outputs {pc['outputs'] * 1e6:.2f} µs per call, so "
              f"{plant_s * 1e6:.1f} µs of plant per sample against {per * 1e6:.1f} µs per "
              f"sample for the whole run" + _pieces_text(new) + ".  RK4 "
              f"needs four evaluations of the dynamics per step, ≥ "
              f"{(3 * pc['rhs'] + pc['outputs']) * 1e6:.0f} µs here whatever drives them; 2 s "
              f"would need a right-hand side of ≲ {20 / 4:.0f} µs with the outputs' extra cost "
              f"gone, or a scheme with fewer stages (not proposed here: its error against "
              f"RK4 would have to be shown first)."]
    if jb:
        ph = jn.get("phases_cpu_s") or {}
        if ph:
            L += ["", "CPU time of the new job's phases (each function wrapped, not profiled; "
                  "the indented rows are part of the row above them, the solver rows part "
                  "of several):", "", "| phase | CPU | calls |", "|---|---:|---:|"]
            for _mod, _attr, label in JOB_PHASES:
                if label in ph:
                    L.append(f"| {label} | {_t(ph[label][0])} | {ph[label][1]} |")
            L.append(f"| the whole job | {_t(jn['cpu_s'])} | 1 |")
        if R.get("job_measured"):
            L += ["", f"The main-job rows are from the run of {R['job_measured']} (the same "
                  f"script; the closed-loop rows above were measured again afterwards, with "
                  f"the part-by-part timing)."]
        L += ["", "| main job | wall | CPU | load (start → end) | exit code |",
              "|---|---:|---:|---|---:|"]
        for key, r in jb.items():
            if r.get("cpu_s") is None:
                L.append(f"| {key} | {r.get('error', '—')} ||||")
                continue
            L.append(f"| {key} | {_t(r['wall_s'])} | {_t(r['cpu_s'])} | {r['load']:.1f} → "
                     f"{r['load_end']:.1f} | {r['exit_code']} |")
        md = R.get("job_merits_difference")
        if md:
            L += ["", f"`merits.json` of the two jobs: largest relative difference of any "
                  f"number {md['max_rel']:.1e} (at `{md['where']}`); keys that differ: "
                  f"{md['mismatched_keys'] or 'none'}."]
    return "\n".join(L) + "\n"


def _pieces_text(r: dict) -> str:
    pc = r.get("pieces_cpu_s")
    if not pc:
        return ""
    n = r["n_samples"]
    return (" — of which, timed once more part by part: " + ", ".join(
        f"{name} {v / n * 1e6:.1f} µs" for name, v in pc.items()) + " per sample (the C "
        "loop's figure is the step itself: the plant's calls and the controller's "
        "difference equation, the coil lags and the RK4 sums around them; the stator "
        "samples are CasADi's linear interpolant at the three RK4 times of each sample).  "
        "The C loop costs more than the plant's calls timed alone: the step's own "
        "arithmetic is a few thousand flops (the controller's dense products, the coil "
        "lags, the RK4 sums: ~2–3 µs), the rest most likely the plant's ~100 kB of "
        "straight-line code per function leaving the cache between calls of different "
        "functions, where the timings alone run one function over many states — and the "
        "load of the moment, which inflates CPU time too (the same C loop measured 31.8 µs "
        "per sample, median of 5 runs of 10 000 samples, in an earlier run at load ~12; "
        "not explained further)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-job", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--from-json", type=Path, default=None)
    ap.add_argument("--save", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--out", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        kind, form, loop = a.child
        out = (child_closed_loop(form, loop, a.duration, a.repeat, a.save)
               if kind == "closed-loop" else child_job(form, loop, a.out))
        print(json.dumps(out), flush=True)
        return 0
    R = json.loads(a.from_json.read_text()) if a.from_json else run(
        a.duration, a.repeat, not a.no_job)
    if a.json:
        a.json.write_text(json.dumps(R, indent=1, default=str))
    print(report(R))
    return 0


if __name__ == "__main__":
    sys.exit(main())
