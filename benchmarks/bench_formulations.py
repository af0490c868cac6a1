"""The expanded (old) and chains (new) formulations of the plant, side by side in one run.

``build_plant(model, formulation=...)`` (:data:`aris_ctrl.mechanics.plant.FORMULATIONS`)
keeps the expanded Kane graph selectable; this script measures both on the same machine, in
the same run, for every row of issue 16's table:

* instructions of the right-hand side, the simulator's guarded right-hand side, the outputs,
  Kane's M and f, and the right-hand side's Jacobian;
* one compiled evaluation of the guarded right-hand side (a batch of 1000 states through
  ``Function.map``, arguments converted to ``DM`` once beforehand; interleaved rounds,
  process CPU time, which a shared machine's other jobs do not inflate as much as wall time);
* the C compile of the plant on a cold cache (the simulator's guarded right-hand side and the
  compiled plant's ``rhs``, ``inverse``, ``outputs``), for the default and other flags;
* figure 2 (the paper's model, 1 lbf constant, low stiffness), wall per 10 s simulated;
* 100 s of the sampled closed loop (``hinf_default.toml``'s broadband run), in a child
  process per formulation;
* the main job ``aris-design design designs/hinf_default.toml`` with a warm cache, in a
  child process per formulation.

Run ``python benchmarks/bench_formulations.py --json out.json`` (or through
``benchmarks/run_all.py --only formulations``, which writes the section of RESULTS.md).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

FORMULATIONS = ("expanded", "chains")
DESIGN = "hinf_default.toml"
#: Flags compared for the compile (the first is what codegen uses by default).
FLAG_SETS = (None, ("-O2", "-fPIC", "-shared"), ("-O3", "-march=native", "-fPIC", "-shared"))


def _model(variant="low", umbilicals=False):
    from aris_ctrl.model.reader import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = load_model(variant=variant)
    return m if umbilicals else m.without_umbilicals()


def _plants(model) -> dict:
    from aris_ctrl.mechanics.plant import build_plant

    return {f: build_plant(model, formulation=f) for f in FORMULATIONS}


def instructions(plants) -> dict:
    import casadi as ca

    from aris_ctrl.analysis.compiled import guarded_rhs

    out = {}
    for form, p in plants.items():
        q, u = ca.SX.sym("q", 6 * p.n_act), ca.SX.sym("u", 6)
        args = [q, u] + [ca.SX.sym(n, p.dynamics.size_in(i + 2))
                         for i, n in enumerate(("w", "k", "c", "r_d", "d_frame", "phys"))]
        M, f = p.dynamics(*args)
        out[form] = {
            "rhs": p.rhs.n_instructions(),
            "guarded rhs": guarded_rhs(p, compile=False).n_instructions(),
            "outputs": p.outputs.n_instructions(),
            "M": ca.Function("M", args, [M], {"cse": True}).n_instructions(),
            "f": ca.Function("f", args, [f], {"cse": True}).n_instructions(),
            "rhs Jacobian": p.rhs.jacobian().n_instructions()}
    return out


def _batch(plant, n=1000):
    import casadi as ca

    rng = np.random.default_rng(0)
    X = np.vstack([rng.uniform(-0.02, 0.02, (6, n)), rng.uniform(-0.05, 0.05, (6, n))])
    W = np.zeros((plant.n_act + 12, n))
    W[plant.n_act] = 1.0
    P = np.tile(plant.parameters()[:, None], (1, n))
    return [X, W, P, np.full((1, n), 0.025)], [ca.DM(a) for a in (X, W, P)] + [ca.DM(0.025)]


def evaluation(plants, rounds: int) -> dict:
    """One compiled evaluation of each formulation's guarded right-hand side (the default
    cache, compiled if absent)."""
    from aris_ctrl.analysis.compiled import guarded_rhs

    n = 1000
    fns = {form: guarded_rhs(p) for form, p in plants.items()}
    np_args, dm_args = _batch(next(iter(plants.values())), n)
    maps = {form: f.map(n, "serial") for form, f in fns.items()}
    ref = np.array(guarded_rhs(plants["expanded"], compile=False).map(n)(*dm_args))
    out = {form: {"compiled": f.class_name() == "External",
                  "max_abs_vs_expanded_interpreted": float(
                      np.abs(np.array(maps[form](*dm_args)) - ref).max())}
           for form, f in fns.items()}
    cpu = {form: [] for form in maps}
    wall = {form: [] for form in maps}
    conv = {form: [] for form in maps}
    for _ in range(rounds):
        for form, fm in maps.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fm(*dm_args)
            cpu[form].append((time.process_time() - c0) / n)
            wall[form].append((time.perf_counter() - t0) / n)
            c0 = time.process_time()
            fm(*np_args)  # with NumPy → DM conversion of the 132 000 inputs, as before
            conv[form].append((time.process_time() - c0) / n)
    for form in maps:
        out[form].update(cpu_s=statistics.median(cpu[form]), cpu_min_s=min(cpu[form]),
                         wall_s=statistics.median(wall[form]),
                         with_numpy_conversion_s=statistics.median(conv[form]))
    out["rounds"] = rounds
    return out


def compile_times(plants, flag_sets=FLAG_SETS, forms=FORMULATIONS) -> dict:
    """The plant's C on a cold cache: the guarded rhs, then ``compiled_plant``'s rhs,
    inverse and outputs (what a first simulation and a first closed-loop run compile)."""
    from aris_ctrl.analysis.compiled import compiled_plant, guarded_rhs
    from aris_ctrl.numerics import codegen

    out = {}
    for form, p in plants.items():
        if form not in forms:
            continue
        out[form] = {}
        for flags in flag_sets:
            if flags is not None and form == "expanded" and flags[0] != "-O2":
                continue  # the old formulation at its old flags only (minutes each)
            key = " ".join(codegen.cflags(flags))
            with tempfile.TemporaryDirectory() as tmp:
                p.info.pop("_codegen", None)
                t0 = time.perf_counter()
                guarded_rhs(p, tmp, flags=flags)
                t1 = time.perf_counter()
                cp = compiled_plant(p, tmp, flags=flags)
                t2 = time.perf_counter()
                libs = {nm: codegen.build_info(getattr(p, nm), tmp, jacobian=False,
                                               flags=flags) or {}
                        for nm in ("rhs", "inverse", "outputs")}
                libs["guarded rhs"] = codegen.build_info(guarded_rhs(p, compile=False), tmp,
                                                         jacobian=False, flags=flags) or {}
                p.info.pop("_codegen", None)
            out[form][key] = {
                "guarded_rhs_s": t1 - t0, "compiled_plant_s": t2 - t1, "total_s": t2 - t0,
                "compiled": list(cp.info.get("compiled") or ()),
                "libraries": {nm: {k: b.get(k) for k in ("compile_s", "c_bytes")}
                              for nm, b in libs.items()}}
    return out


def figure2(plants, repeat: int) -> dict:
    from aris_ctrl.analysis.simulate import Signal, simulate

    out = {}
    res = {}
    for form, p in plants.items():
        k = np.concatenate([lk.stiffness for lk in p.model.linkages])
        grid = np.linspace(0.0, 10.0, 1001)

        def run(p=p, k=k, grid=grid):
            return simulate(p, grid, {"fd_x": Signal.constant(1.0)}, stiffness=k)
        t0 = time.perf_counter()
        r = run()
        first = time.perf_counter() - t0
        runs, cpu = [], []
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            run()
            runs.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        res[form] = r
        med = statistics.median(runs)
        span = float(r.t[-1] - r.t[0])
        out[form] = {"wall_s": med, "first_call_s": first, "runs": runs, "simulated_s": span,
                     "wall_per_10s": med * 10.0 / span,
                     "cpu_per_10s": statistics.median(cpu) * 10.0 / span,
                     "event": str(r.event)}
    a, b = res["expanded"], res["chains"]
    n = min(len(a.t), len(b.t))
    out["max_state_difference"] = float(np.abs(a.x[:n] - b.x[:n]).max())
    return out


# --------------------------------------------------------------------------- report
SECTION = "## Old and new formulations (issue 16)"


def _t(s) -> str:
    from benchmarks.run_all import fmt_t  # run_all imports this module: not at the top

    return fmt_t(s)


def _ratio(old, new) -> str:
    return "—" if not old or not new else f"{old / new:.2g}×"


def report(R: dict) -> str:
    """The section of RESULTS.md: issue 16's table, old and new side by side."""
    ins, ev, f2 = R["instructions"], R["evaluation"], R["figure2"]
    cl, job, comp = R.get("closed_loop") or {}, R.get("job") or {}, R.get("compile") or {}
    old, new = "expanded", "chains"

    def first_total(form):
        d = comp.get(form) or {}
        for key in sorted(d, key=lambda k: ("-O1" not in k, "-O2" not in k)):
            return d[key]["total_s"], key
        return None, ""
    c_old, k_old = first_total(old)
    c_new, k_new = first_total(new)
    old_cell = _t(c_old) if c_old is not None else R.get("compile_old_note", "—")
    rows = [
        ("compiled right-hand side, one evaluation (CPU time per state, 1000-state batch)",
         f"{_t(ev[old]['cpu_s'])} ({ins[old]['guarded rhs']} instr.)",
         f"{_t(ev[new]['cpu_s'])} ({ins[new]['guarded rhs']} instr.)",
         _ratio(ev[old]["cpu_s"], ev[new]["cpu_s"]), "≤ 5 µs",
         "met" if ev[new]["cpu_s"] <= 5e-6 else "**missed**"),
        ("figure 2, wall per 10 s simulated (compiled; CPU time in parentheses)",
         f"{_t(f2[old]['wall_per_10s'])} ({_t(f2[old].get('cpu_per_10s'))})",
         f"{_t(f2[new]['wall_per_10s'])} ({_t(f2[new].get('cpu_per_10s'))})",
         _ratio(f2[old]["wall_per_10s"], f2[new]["wall_per_10s"]),
         "≤ 20 ms", "met" if f2[new]["wall_per_10s"] <= 0.02 else "**missed**"),
    ]
    if cl:
        o, n = (cl.get(f, {}).get("wall_s") for f in (old, new))
        oc, nc = (cl.get(f, {}).get("cpu_s") for f in (old, new))
        rows.append((f"{R.get('duration', 100):g} s of sampled closed loop (1 kHz, ZOH, RK4 "
                     "in a `mapaccum`; compiled plant; CPU time in parentheses)",
                     f"{_t(o)} ({_t(oc)})", f"{_t(n)} ({_t(nc)})", _ratio(o, n), "≤ 2 s",
                     "met" if n and n <= 2.0 else "**missed**"))
    if job:
        o, n = (job.get(f, {}).get("warm_s") for f in (old, new))
        oc, nc = (job.get(f, {}).get("warm_cpu_s") for f in (old, new))
        rows.append(("main job (`aris-design design designs/hinf_default.toml`), warm cache "
                     "(CPU time in parentheses)", f"{_t(o)} ({_t(oc)})", f"{_t(n)} ({_t(nc)})",
                     _ratio(o, n), "≤ 30 s", "met" if n and n <= 30 else "**missed**"))
    if comp:
        rows.append((f"first run's C compile of the plant (guarded rhs + rhs, inverse, "
                     f"outputs; new `{k_new}`)", old_cell, _t(c_new),
                     _ratio(c_old, c_new), "≤ 15 s",
                     "met" if c_new and c_new <= 15 else "**missed**"))
    L = [SECTION, "",
         f"Measured {R['generated']} by `benchmarks/bench_formulations.py` (alone or through "
         f"`run_all.py --only formulations`), both formulations in the same run: "
         f"`build_plant(model, formulation=\"expanded\")` — Kane's M and f of the whole "
         f"system as one graph, "
         f"the old path — and `formulation=\"chains\"`, the default "
         f"(`aris_ctrl.mechanics.chains`).  Load average {R['load_at_start']:g} at the start, "
         f"{R.get('load_at_end', float('nan')):g} at the end (2 cores): wall times on a "
         f"loaded machine are inflated; the ratios are the robust figures.", "",
         "| measurement | old (expanded) | new (chains) | ratio | goal | verdict |",
         "|---|---:|---:|---:|---|---|"]
    L += [f"| {' | '.join(r)} |" for r in rows]
    L += ["", "Instructions (SX, after common-subexpression elimination):", "",
          "| function | old | new | ratio |", "|---|---:|---:|---:|"]
    for key in ins[old]:
        L.append(f"| {key} | {ins[old][key]} | {ins[new][key]} | "
                 f"{_ratio(ins[old][key], ins[new][key])} |")
    L += ["", f"The compiled right-hand sides agree with the old interpreted one to "
          f"{ev[new]['max_abs_vs_expanded_interpreted']:.1g} (absolute, 1000 states); figure "
          f"2's trajectories to {f2['max_state_difference']:.1g}; `tests/test_chains.py` "
          f"checks rhs, outputs, M and f to 1e-12 relative.  The old benchmark's "
          f"evaluation figure included converting the batch's 132 000 inputs from NumPy on "
          f"every call: {_t(ev[old]['with_numpy_conversion_s'])} (old) and "
          f"{_t(ev[new]['with_numpy_conversion_s'])} (new) per state that way.", ""]
    if comp:
        L += ["C compile on a cold cache (wall; gcc per library in parentheses):", "",
              "| formulation | flags | guarded rhs | rhs, inverse, outputs | total |",
              "|---|---|---:|---:|---:|"]
        for form in (old, new):
            for key, d in (comp.get(form) or {}).items():
                libs = d["libraries"]
                per = ", ".join(f"{nm} {_t(v.get('compile_s'))}" for nm, v in libs.items()
                                if v.get("compile_s") is not None)
                L.append(f"| {form} | `{key}` | {_t(d['guarded_rhs_s'])} | "
                         f"{_t(d['compiled_plant_s'])} | {_t(d['total_s'])} ({per}) |")
        L.append("")
    L += ["**What bounds the figures that miss.**  Figure 2: the ODE itself is a small part "
          "(~520 right-hand sides of a few µs per run); the rest is the simulator's Python "
          "around the integrator — chunking, the transmission check on every output, "
          "locating the event by Brent's method on single-interval integrations, collecting "
          "the outputs (issue 16 item 2, not done).  The sampled closed loop (both columns "
          "run the new loop: chunks of one 1000-step `mapaccum`, each sample's record "
          "returned by the step, so neither builds a 100 000-step `mapaccum` nor evaluates "
          "the outputs again): four right-hand sides and one outputs evaluation of the "
          "compiled plant per sample, and CasADi's MX virtual machine for the rest of the "
          "step (the controller's difference equation, the coil lags, the RK4 sums).  The "
          "main job: the continuous-controller dwells (CVODES BDF with the interpreted "
          "plant's exact Jacobian), the broadband run and the synthesis.  Compile: gcc on "
          "~0.3 MB (rhs) and ~0.4 MB (outputs) of C; gcc alone on the guarded rhs took "
          "1.7–2.5 s at `-O1` and 3.2 s at `-O2` when timed directly (the table's per-library "
          "figures include CasADi's code generation and the load of the moment).", ""]
    return "\n".join(L)


# --------------------------------------------------------------------------- children
def _use_formulation(form: str) -> None:
    """Make ``form`` the default of build_plant and load_or_build in this process."""
    from aris_ctrl.mechanics import plant, plant_cache

    plant.build_plant.__defaults__ = (form,)
    plant_cache.load_or_build.__kwdefaults__["formulation"] = form


def child_closed_loop(form: str, duration: float, repeat: int) -> dict:
    _use_formulation(form)
    from aris_ctrl.analysis.compiled import compiled_plant
    from aris_ctrl.design import synthesis as syn
    from aris_ctrl.design.loop import discretize
    from aris_ctrl.design.methods import method_options
    from aris_ctrl.design.validate import broadband_inputs, simulate_closed_loop
    from benchmarks.run_all import _design_setup

    d = _design_setup()  # the design file's model, plant (this formulation), design plant
    spec, plant, dp, k, c = d["spec"], d["plant"], d["dp"], d["k"], d["c"]
    res = syn.synthesize(dp, spec.method, **method_options(spec.method, spec.synthesis))
    Kd = discretize(dp.to_physical(res.controller, name="Kc"), spec.sample_time,
                    spec.discretization)
    t0 = time.perf_counter()
    compiled_plant(plant)
    compile_s = time.perf_counter() - t0
    runs, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        inp = broadband_inputs(dp, Kd, spec.validation, duration)
        run = simulate_closed_loop(plant, dp, Kd, inp["t"], inp["S"], inp["z0"], stiffness=k,
                                   damping=c, noise=inp["noise"], compiled=True)
        runs.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {"formulation": form, "wall_s": statistics.median(runs), "runs": runs,
            "cpu_s": statistics.median(cpu),
            "compile_or_load_s": compile_s, "duration_s": float(inp["t"][-1]),
            "n_samples": len(inp["t"]) - 1, "max_gap_ft": float(np.abs(run.gaps).max()),
            "max_force_lbf": float(np.abs(run.forces).max())}


def child_job(form: str) -> dict:
    """The main job twice into a temporary folder (the first run warms the caches); the
    second run's wall time."""
    _use_formulation(form)
    from aris_ctrl.cli import main as cli_main
    from aris_ctrl.design.spec import designs_dir

    walls, cpu = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(2):
            t0, c0 = time.perf_counter(), time.process_time()
            rc = cli_main(["design", str(designs_dir() / DESIGN), "--out", tmp, "--force",
                           "--no-robustness", "--quiet"])
            walls.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
    return {"formulation": form, "cold_or_first_s": walls[0], "warm_s": walls[1],
            "warm_cpu_s": cpu[1], "exit_code": rc}


def _run_child(kind: str, form: str, extra=(), timeout: float = 1800.0) -> dict:
    return run_script_child(__file__, [kind, form, *extra], timeout)


def run_script_child(script, args, timeout: float = 1800.0) -> dict:
    """``python SCRIPT --child ARGS…`` in a fresh process (one BLAS thread): the JSON object
    it prints last, or ``{"error": …}`` (time-out, or the last line of its stderr)."""
    cmd = [sys.executable, str(script), "--child", *args]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                           env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    except subprocess.TimeoutExpired:
        return {"error": f"not finished in {timeout:.0f} s"}
    for line in reversed(p.stdout.splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    return {"error": (p.stderr.strip().splitlines() or ["no output"])[-1][:300]}


def run(repeat: int = 5, rounds: int = 30, closed_loop: bool = True, job: bool = True,
        compile_cold: bool = True, duration: float = 100.0,
        compile_forms=FORMULATIONS) -> dict:
    with open("/proc/loadavg") as fh:
        load = fh.read().split()[0]
    R = {"load_at_start": float(load), "generated": time.strftime("%Y-%m-%d %H:%M %Z"),
         "duration": duration}
    plants = _plants(_model())
    print("instructions ...", flush=True)
    R["instructions"] = instructions(plants)
    print("one evaluation ...", flush=True)
    R["evaluation"] = evaluation(plants, rounds)
    print("figure 2 ...", flush=True)
    R["figure2"] = figure2(plants, repeat)
    if compile_cold:
        print("cold compile ...", flush=True)
        R["compile"] = compile_times(plants, forms=compile_forms)
    if closed_loop:
        for form in FORMULATIONS:
            print(f"closed loop ({form}) ...", flush=True)
            R.setdefault("closed_loop", {})[form] = _run_child(
                "closed-loop", form, ["--duration", str(duration), "--repeat",
                                      str(min(3, repeat))])
    if job:
        for form in FORMULATIONS:
            print(f"main job ({form}) ...", flush=True)
            R.setdefault("job", {})[form] = _run_child("job", form)
    with open("/proc/loadavg") as fh:
        R["load_at_end"] = float(fh.read().split()[0])
    return R


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=30)
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--no-closed-loop", action="store_true")
    ap.add_argument("--no-job", action="store_true")
    ap.add_argument("--no-compile", action="store_true", help="skip the cold compile")
    ap.add_argument("--compile-formulations", nargs="+", default=list(FORMULATIONS),
                    choices=FORMULATIONS, help="cold-compile only these (the expanded plant "
                    "takes minutes of gcc)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        kind, form = a.child
        out = (child_closed_loop(form, a.duration, a.repeat) if kind == "closed-loop"
               else child_job(form))
        print(json.dumps(out), flush=True)
        return 0
    R = run(a.repeat, a.rounds, not a.no_closed_loop, not a.no_job, not a.no_compile,
            a.duration, tuple(a.compile_formulations))
    if a.json:
        a.json.write_text(json.dumps(R, indent=1, default=str))
    print(report(R))
    return 0


if __name__ == "__main__":
    sys.exit(main())
