"""Write ``benchmarks/RESULTS.md``: the toolbox's performance on this machine.

Measured (each the median of ``--repeat`` runs unless said otherwise):

* build — :func:`aris_ctrl.mechanics.plant.build_plant` for the nominal 48-coordinate model, with
  the SymPy ratio from ``benchmarks/compare_sympy.py`` (read from its JSON; run it first,
  in the background — it takes up to 40 min — or pass ``--run-sympy``);
* one right-hand-side evaluation, interpreted (CasADi SX virtual machine) and compiled
  (:mod:`aris_ctrl.numerics.codegen`), per evaluation inside CasADi (a batch of states through
  ``Function.map``, no Python in between) and per call from Python;
* the figure-2 scenario (low stiffness, 1 lbf constant along F1 at (0.5, 0.5, 0.5) ft,
  10-s grid at 0.01 s — the run stops where a linkage reaches full extension, ≈ 4.4 s)
  and figure 1's sine input, wall time and real-time factor, interpreted and compiled;
* 100 s of the closed-loop validation's broadband run, as ``validate_design`` does it (the
  sampled loop: discrete controller, zero-order hold, RK4 in one ``mapaccum``), interpreted
  and compiled, with what one sample costs (when ``aris_ctrl.design.validate`` exists);
* linearization at home (first call, which builds the symbolic Jacobian, and warm);
* LMI vs Riccati synthesis (when ``aris_ctrl.design.synthesis`` exists);
* issue 16's rows, old and new side by side in the same run: the formulations
  (``bench_formulations.py``: the right-hand side, figure 2, the compile) and the sampled
  closed loop and the main job (``bench_loop.py``: the old ``mapaccum`` loop and the
  expanded formulation against the whole step in C), the simulator and the plant's first
  C compile (``bench_simulation.py``: the Python engine and the separate libraries against
  the fused engine and the one library).  ``--only formulations``, ``--only loop`` or
  ``--only simulation`` measures one of them and replaces its section of ``--out``.

Where a target is missed the report says what bounds it (counts of operations, integrator
statistics, a profile).  Run: ``python benchmarks/run_all.py``.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import importlib
import importlib.util
import inspect
import io
import json
import os
import pstats
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from benchmarks import (  # noqa: E402
    bench_formulations,
    bench_loop,
    compare_sympy,
)
from benchmarks import bench_simulation as simulator_bench  # noqa: E402

TARGETS = {
    "build_s": 5.0,          # 48-coordinate build
    "sympy_ratio": 100.0,    # ≥ 100× faster than SymPy
    "eval_compiled_s": 20e-6,
    "sim10_s": 20e-3,        # 10 s simulated
    "closed_loop100_s": 2.0,
}
NA = "not yet available"


def _median_time(fn, repeat: int) -> tuple[float, list]:
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs), runs


def fmt_t(s) -> str:
    if s is None:
        return "—"
    if s >= 3600:
        return f"{s / 3600:.2g} h"
    if s >= 120:
        return f"{s / 60:.3g} min"
    if s >= 1.0:
        return f"{s:.3g} s"
    if s >= 1e-3:
        return f"{s * 1e3:.3g} ms"
    return f"{s * 1e6:.3g} µs"


#: Linkages of the nominal model to use (8; fewer only for a quick trial of this script).
N_ACT = 8


def _load(variant=None, umbilicals=True):
    import dataclasses

    from aris_ctrl.model.reader import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = load_model(variant=variant)
    m = dataclasses.replace(m, linkages=m.linkages[:N_ACT])
    return m if umbilicals else m.without_umbilicals()


# --------------------------------------------------------------------------- sections
def bench_build(repeat: int) -> dict:
    """``build_plant`` of the nominal model in a fresh process (as compare_sympy.py's
    aris-ctrl child: median build, the share of Kane's equations, peak RSS)."""
    rec = compare_sympy._run_child(["--child", "aris", str(N_ACT), "--repeat", str(repeat)],
                                   {"built": 600.0}).get("built") or {}
    model = _load()
    return {"build_s": rec.get("seconds"), "runs": rec.get("runs", []),
            "kane_equations_s": rec.get("kane_equations_s"),
            "functions_s": rec.get("functions_s"), "peak_rss_mb": rec.get("peak_rss_mb"),
            "n_q": 6 * model.n_actuators, "n_bodies": model.n_bodies}


def bench_eval(plant, repeat: int, cache_dir) -> dict:
    """Per-evaluation cost of the right-hand side, interpreted and compiled."""
    from aris_ctrl.analysis import compiled
    from aris_ctrl.numerics import codegen

    n = 1000
    rng = np.random.default_rng(0)
    X = np.vstack([rng.uniform(-0.02, 0.02, (6, n)), rng.uniform(-0.05, 0.05, (6, n))])
    W = np.zeros((plant.n_act + 12, n))
    W[plant.n_act] = 1.0
    P = np.tile(plant.parameters()[:, None], (1, n))
    out: dict = {"instructions": {"rhs": plant.rhs.n_instructions(),
                                  "inverse": plant.inverse.n_instructions()}}
    if plant.kane is not None:  # the share of Kane's M and f (with CSE, as in rhs)
        import casadi as ca

        eq = plant.kane
        for label, exprs in (("M", [eq.M]), ("f", [eq.f]), ("M and f", [eq.M, eq.f])):
            v = ca.symvar(ca.vertcat(*[ca.vec(e) for e in exprs]))
            out["instructions"][label] = ca.Function("part", v, exprs,
                                                     {"cse": True}).n_instructions()

    def per_eval(f, args):
        import casadi as ca

        fm = f.map(n, "serial")
        dm = [ca.DM(a) for a in args]  # converted once: NumPy → DM costs ~10 µs per state
        fm(*dm)
        med, _ = _median_time(lambda: fm(*dm), repeat)
        return med / n

    def per_call(f, args):
        f(*args)
        med, _ = _median_time(lambda: f(*args), 200)
        return med

    split = (X, W, *plant.split_parameters(P))
    out["rhs_interpreted"] = per_eval(plant.rhs, split)
    out["rhs_interpreted_call"] = per_call(plant.rhs, [a[:, 0] for a in split])
    g = compiled.guarded_rhs(plant, compile=False)
    out["instructions"]["guarded rhs (rhs + guard, one IK)"] = g.n_instructions()
    args = (X, W, P, np.full((1, n), 0.025))
    out["guarded_interpreted"] = per_eval(g, args)
    t0 = time.perf_counter()
    info = codegen.build_info(g, cache_dir, jacobian=False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", codegen.CompileWarning)
        gc = compiled.guarded_rhs(plant, cache_dir)
    out["compile_wall_s"] = time.perf_counter() - t0 if info is None else None
    out["build_info"] = codegen.build_info(g, cache_dir, jacobian=False)
    out["compiled"] = gc.class_name() == "External"
    out["compile_warnings"] = [str(w.message) for w in caught]
    if out["compiled"]:
        out["guarded_compiled_call"] = per_call(gc, [a[:, 0] for a in args])
        a = np.array(g.map(n)(*args))
        b = np.array(gc.map(n)(*args))
        out["compiled_vs_interpreted_max_abs"] = float(np.abs(a - b).max())
        # the same C with the compiler allowed this CPU's instructions (FMA, AVX)
        native = ("-O3", "-march=native", "-fPIC", "-shared")
        gn = codegen.compile_function(g, cache_dir, jacobian=False, flags=native)
        timed = {"guarded_compiled": gc.map(n, "serial")}
        if gn.class_name() == "External":
            timed["guarded_native"] = gn.map(n, "serial")
            out["native_vs_interpreted_max_abs"] = float(
                np.abs(np.array(gn.map(n)(*args)) - a).max())
            out["native_build_info"] = codegen.build_info(g, cache_dir, jacobian=False,
                                                          flags=native)
        # interleaved, many rounds: on a shared machine both see the same load
        runs: dict = {k: [] for k in timed}
        import casadi as ca

        dm_args = [ca.DM(a) for a in args]  # NumPy → DM outside the timing
        for fm in timed.values():
            fm(*dm_args)
        for _ in range(max(15, repeat)):
            for key, fm in timed.items():
                t0 = time.perf_counter()
                fm(*dm_args)
                runs[key].append((time.perf_counter() - t0) / n)
        for key, r in runs.items():
            out[key] = statistics.median(r)
            out[key + "_min"] = min(r)
        out["eval_rounds"] = len(runs["guarded_compiled"])
        out["per_instruction_ns"] = out["guarded_compiled"] / g.n_instructions() * 1e9
    return out


def _simulate_uses_codegen() -> bool:
    import aris_ctrl.analysis.simulate as sim

    return "guarded_rhs" in inspect.getsource(sim) or "codegen" in inspect.getsource(sim)


@contextlib.contextmanager
def _no_compile():
    """ARIS_CTRL_COMPILE=0 inside the block (aris_ctrl.numerics.codegen falls back to
    interpreted)."""
    old = os.environ.get("ARIS_CTRL_COMPILE")
    os.environ["ARIS_CTRL_COMPILE"] = "0"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("ARIS_CTRL_COMPILE", None)
        else:
            os.environ["ARIS_CTRL_COMPILE"] = old


def bench_simulation(repeat: int, cache_dir) -> dict:
    """Figures 2 (constant) and 1 (sine): the paper's model (low stiffness, no umbilicals)."""
    from aris_ctrl.analysis import compiled
    from aris_ctrl.analysis.simulate import Signal, simulate
    from aris_ctrl.mechanics.plant import build_plant
    from aris_ctrl.numerics import codegen

    model = _load("low", umbilicals=False)
    k_low = np.concatenate([lk.stiffness for lk in model.linkages])
    grid = np.linspace(0.0, 10.0, 1001)
    scenarios = {"fig2": {"fd_x": Signal.constant(1.0)},
                 "fig1": {"fd_x": Signal.sine(1.0, 0.2)}}
    native = _simulate_uses_codegen()
    out: dict = {"simulate_uses_codegen": native}
    interp = build_plant(model)
    plants = {"interpreted": interp}
    if codegen.compiler() is not None:
        base = build_plant(model)
        plants["compiled"] = base if native else compiled.compiled_plant(base, cache_dir)
    results = {}
    for mode, plant in plants.items():
        for name, inputs in scenarios.items():
            def run(plant=plant, inputs=inputs, mode=mode):
                if mode == "interpreted":
                    with _no_compile():
                        return simulate(plant, grid, inputs, stiffness=k_low)
                return simulate(plant, grid, inputs, stiffness=k_low)

            t0 = time.perf_counter()
            res = run()
            first = time.perf_counter() - t0
            med, runs = _median_time(run, repeat)
            span = float(res.t[-1] - res.t[0])
            results[(name, mode)] = res
            out[f"{name}_{mode}"] = {
                "wall_s": med, "first_call_s": first, "runs": runs, "simulated_s": span,
                "rtf": span / med, "wall_per_10s": med * 10.0 / span,
                "event": str(res.event) if res.event else None}
    for name in scenarios:
        if (name, "compiled") in results:
            a, b = results[(name, "interpreted")], results[(name, "compiled")]
            n = min(len(a.t), len(b.t))
            out[f"{name}_compiled"]["max_state_difference"] = float(
                np.abs(a.x[:n] - b.x[:n]).max())
    out["integrator_stats"] = _integrator_stats(interp, k_low, cache_dir)
    prof_plant = plants.get("compiled", interp)
    out["profile_mode"] = "compiled" if "compiled" in plants else "interpreted"
    out["profile"] = _profile(lambda: simulate(prof_plant, grid, scenarios["fig2"],
                                               stiffness=k_low))
    return out


def _integrator_stats(plant, k_low, cache_dir) -> dict:
    """The ODE alone over figure 2's 4.38 s on its 0.01-s grid, with the simulator's CVODES
    settings: right-hand-side evaluations and the integrator's own wall time."""
    import casadi as ca

    from aris_ctrl.analysis import compiled
    from aris_ctrl.analysis.simulate import INTEGRATOR_OPTIONS

    n = plant.n_act
    p = plant.parameters(stiffness=k_low)
    w = np.zeros(n + 12)
    w[n] = 1.0
    out = {}
    for mode in ("interpreted", "compiled"):
        g = compiled.guarded_rhs(plant, cache_dir, compile=(mode == "compiled"))
        if mode == "compiled" and g.class_name() != "External":
            continue
        x = ca.MX.sym("x", 12)
        F = ca.integrator(f"stats_{mode}", "cvodes", {"x": x, "ode": g(x, w, p, 0.025)},
                          0.0, [float(t) for t in np.arange(1, 439) * 0.01], INTEGRATOR_OPTIONS)
        F(x0=np.zeros(12))
        med, _ = _median_time(lambda F=F: F(x0=np.zeros(12)), 3)
        st = F.stats()
        out[mode] = {"wall_s": med, "nfevals": int(st["nfevals"]), "nsteps": int(st["nsteps"]),
                     "n_call_jacF": int(st.get("n_call_jacF", 0)), "simulated_s": 4.38}
    return out


def _profile(fn, top: int = 10) -> list:
    """Where one call of ``fn`` spends its time: aris-ctrl's functions and, for each, the
    CasADi calls it makes directly (cumulative, s)."""
    pr = cProfile.Profile()
    pr.enable()
    fn()
    pr.disable()
    st = pstats.Stats(pr, stream=io.StringIO())
    rows = []
    for (file, line, func), (_cc, nc, _tt, ct, callers) in st.stats.items():
        if "aris_ctrl" in file:
            rows.append((ct, nc, f"{Path(file).name}:{line} {func}"))
        elif "casadi.py" in file and func == "__call__":
            for (cf, cl, cfunc), (_c2, n2, _t2, c2) in callers.items():
                if "aris_ctrl" in cf:
                    rows.append((c2, n2, f"CasADi Function calls from {Path(cf).name}:{cl} "
                                         f"{cfunc}"))
    rows.sort(reverse=True)
    return [{"cumulative_s": ct, "calls": nc, "where": w} for ct, nc, w in rows[:top]]


def bench_linearization(repeat: int, cache_dir, compile_it: bool) -> dict:
    from aris_ctrl.analysis.linearize import (
        compiled_linearization,
        linearization_function,
        linearize,
    )
    from aris_ctrl.mechanics.plant import build_plant
    from aris_ctrl.numerics import codegen

    plant = build_plant(_load())
    t0 = time.perf_counter()
    linearize(plant)
    first = time.perf_counter() - t0
    med, _ = _median_time(lambda: linearize(plant), repeat)
    F = linearization_function(plant, False)
    out = {"first_call_s": first, "warm_s": med, "instructions": F.n_instructions()}
    args = (np.zeros(12), np.zeros(plant.n_act + 12), plant.parameters())
    out["jacobian_eval_interpreted_s"] = _median_time(lambda: F(*args), repeat)[0]
    have = codegen.build_info(F, cache_dir, jacobian=False)
    if have or compile_it:
        t0 = time.perf_counter()
        Fc = compiled_linearization(plant, cache_dir=cache_dir)
        if have is None:
            out["compile_wall_s"] = time.perf_counter() - t0
        if Fc.class_name() == "External":
            out["jacobian_eval_compiled_s"] = _median_time(lambda: Fc(*args), repeat)[0]
            out["build_info"] = codegen.build_info(F, cache_dir, jacobian=False)
    return out


DESIGN = "hinf_default.toml"  # the design whose plant, controller and validation are timed


def _design_setup():
    """As ``aris_ctrl.io.gains.run_design`` does: the design file's model, plant, linearization
    and design plant (timed as ``setup_s``)."""
    from aris_ctrl.analysis.linearize import linearize
    from aris_ctrl.design.spec import design_model, design_plant, designs_dir, load_design
    from aris_ctrl.mechanics.plant import build_plant

    t0 = time.perf_counter()
    spec = load_design(designs_dir() / DESIGN)
    model = design_model(spec)
    plant = build_plant(model)
    k = np.concatenate([lk.stiffness for lk in model.linkages])
    c = np.concatenate([lk.damping for lk in model.linkages])
    G = linearize(plant, stiffness=k, damping=c, dist_point=(0.0, 0.0, 0.0))
    dp = design_plant(spec, G, model, info={})
    return {"spec": spec, "model": model, "plant": plant, "k": k, "c": c, "dp": dp,
            "setup_s": time.perf_counter() - t0}


def child_synthesis(repeat: int) -> None:
    """Riccati (lqr: state feedback; hinf: slycot sb10ad γ-iteration, output feedback)
    against the LMIs (hinf_lmi_state, hinf_lmi: cvxpy + Clarabel) on the design plant."""
    from aris_ctrl.design import synthesis as syn

    d = _design_setup()
    opts = {"hinf": {"suboptimality": d["spec"].synthesis.get("suboptimality", 1.05)}}
    out = {"stage": "synthesis", "setup_s": d["setup_s"], "design": DESIGN,
           "n_states": int(d["dp"].P.A.shape[0]) if hasattr(d["dp"], "P") else None}
    for method in ("lqr", "hinf", "hinf_lmi_state", "hinf_lmi"):
        runs, err, res = [], None, None
        for _ in range(repeat if method in ("lqr", "hinf") else max(1, min(repeat, 3))):
            t0 = time.perf_counter()
            try:
                res = syn.synthesize(d["dp"], method, **opts.get(method, {}))
            except Exception as exc:  # a benchmark reports what happened, it does not stop
                err = f"{type(exc).__name__}: {str(exc)[:300]}"
                runs.append(time.perf_counter() - t0)
                break
            runs.append(time.perf_counter() - t0)
        out[method] = {"seconds": statistics.median(runs), "runs": runs, "error": err,
                       "hinf": None if res is None or err else float(res.hinf)}
        print(json.dumps({"stage": f"progress_{method}"}), flush=True)
    print(json.dumps(out), flush=True)


def _broadband_inputs(spec, dp, Kd, duration: float) -> dict:
    """The broadband run's inputs, as ``validate_design`` makes them
    (:func:`aris_ctrl.design.validate.broadband_inputs`)."""
    from aris_ctrl.design.validate import broadband_inputs

    return broadband_inputs(dp, Kd, spec.validation, duration)


def child_closed_loop(mode: str, duration: float, repeat: int = 1) -> None:
    """``duration`` s of the design's broadband validation run, exactly as ``validate_design``
    does it: the sampled loop (the discrete controller at the design's rate, zero-order hold,
    RK4, one ``mapaccum`` over the samples), the ISS-like stator acceleration, the sensors'
    noise and the inertial start.  *compiled*: ``simulate_closed_loop(..., compiled=True)``
    (what ``validate_design`` passes: the plant as C), *interpreted*: ``compiled=False``.

    JSON stages: ``ready`` (set-up, synthesis, the compile step timed on its own),
    ``closed_loop`` (``repeat`` runs), ``bound`` (what one sample costs)."""
    from aris_ctrl.analysis.compiled import compiled_plant
    from aris_ctrl.conventions import TRANSMISSION_LIMIT
    from aris_ctrl.design import synthesis as syn
    from aris_ctrl.design.loop import discretize
    from aris_ctrl.design.methods import method_options
    from aris_ctrl.design.validate import simulate_closed_loop
    from aris_ctrl.numerics import codegen

    d = _design_setup()
    spec, dp, plant = d["spec"], d["dp"], d["plant"]
    t0 = time.perf_counter()
    res = syn.synthesize(dp, spec.method, **method_options(spec.method, spec.synthesis))
    Kc = dp.to_physical(res.controller, name="Kc")
    Kd = discretize(Kc, spec.sample_time, spec.discretization)
    synthesis_s = time.perf_counter() - t0
    compiled = mode == "compiled"
    compile_s, compiled_functions = None, []
    libs: dict = {}
    if compiled:  # simulate_closed_loop's first step; the copy is kept in plant.info
        names = ("rhs", "inverse", "outputs")
        cached = all(codegen.build_info(getattr(plant, nm), jacobian=False) for nm in names)
        t0 = time.perf_counter()
        cp = compiled_plant(plant)
        compile_s = time.perf_counter() - t0
        compiled_functions = list(cp.info.get("compiled") or ())
        for nm in names:  # what each library's build recorded (its gcc time, its size)
            bi = codegen.build_info(getattr(plant, nm), jacobian=False) or {}
            libs[nm] = {key: bi.get(key) for key in ("compile_s", "c_bytes", "instructions")}
        libs["_cached_before"] = cached
    base = {"mode": mode, "setup_s": d["setup_s"], "synthesis_s": synthesis_s,
            "method": spec.method, "design_duration_s": float(spec.validation.duration_s),
            "compile_s": compile_s,
            "compiled_functions": compiled_functions, "libraries": libs,
            "sample_time_s": float(Kd.dt),
            "discretization": spec.discretization,
            "n_controller_states": int(np.asarray(Kd.A).shape[0])}
    print(json.dumps({"stage": "ready", **base}), flush=True)
    runs, inputs = [], []
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        inp = _broadband_inputs(spec, dp, Kd, duration)
        t1 = time.perf_counter()
        run = simulate_closed_loop(plant, dp, Kd, inp["t"], inp["S"], inp["z0"], stiffness=d["k"],
                                   damping=d["c"], noise=inp["noise"], compiled=compiled)
        runs.append(time.perf_counter() - t0)
        inputs.append(t1 - t0)
    wall = statistics.median(runs)
    n_samples = len(inp["t"]) - 1
    print(json.dumps({"stage": "closed_loop", **base, "duration_s": float(inp["t"][-1]),
                      "n_samples": n_samples, "wall_s": wall, "runs": runs,
                      "inputs_s": statistics.median(inputs), "rtf": float(inp["t"][-1]) / wall,
                      "per_sample_s": wall / n_samples,
                      "max_gap_ft": float(np.abs(run.gaps).max()),
                      "max_force_lbf": float(np.abs(run.forces).max()),
                      "min_transmission": float(run.min_transmission),
                      "full_extension": bool(run.min_transmission < TRANSMISSION_LIMIT)}),
          flush=True)
    n = min(n_samples, 10_000 if compiled else 2_000)
    try:
        bound = _sample_cost(plant, dp, Kd, inp, run, d["k"], d["c"], compiled, n)
    except Exception as exc:  # the breakdown reads validate.py's internals: report, go on
        bound = {"error": f"{type(exc).__name__}: {str(exc)[:300]}"}
    print(json.dumps({"stage": "bound", "mode": mode, **bound}), flush=True)


def _sample_cost(plant, dp, Kd, inp, run, k, c, compiled: bool, n: int,
                 rounds: int = 5) -> dict:
    """What one sample of the sampled loop costs: the zero-order-hold step that
    ``simulate_closed_loop`` builds (``validate.NonlinearLoop.zoh_step``), mapped over ``n``
    samples, against the plant functions it calls — counted in the step's own algorithm —
    each timed alone on ``calls × n`` points of the run (one ``Function.map``, no Python in
    between), and the outputs' collection afterwards (``NonlinearLoop.collect``); medians of
    ``rounds`` interleaved rounds."""
    from collections import Counter

    import casadi as ca

    from aris_ctrl.design.validate import NonlinearLoop, stator_function

    t_all, Z = inp["t"], run.z
    t0 = time.perf_counter()
    L = NonlinearLoop(plant, dp, Kd, k, c, compiled=compiled)
    a_fun = stator_function(inp["S"], t_all)
    ny = len(dp.measurement_names)
    z, t, nz = ca.MX.sym("z", L.N), ca.MX.sym("t"), ca.MX.sym("noise", ny)
    step = ca.Function("zoh_step", [z, t, nz], [L.zoh_step(z, t, a_fun, nz)])
    F = step.mapaccum("zoh_run", n)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    step.mapaccum("zoh_run", len(t_all) - 1)  # the full run's, as simulate_closed_loop's
    build_full_s = time.perf_counter() - t0
    t0 = time.perf_counter()  # one step fewer: CasADi's construction jumps at powers of 10
    step.mapaccum("zoh_run", max(len(t_all) - 2, 1))
    build_less_s = time.perf_counter() - t0
    calls: Counter = Counter()
    funcs = {}
    for i in range(step.n_instructions()):
        if step.instruction_id(i) == ca.OP_CALL:
            f = step.instruction_MX(i).which_function()
            calls[f.name()] += 1
            funcs[f.name()] = f
    args = (inp["z0"], t_all[:n].reshape(1, -1), inp["noise"][:n].T)

    # the plant's functions on the run's own states (x, f, stator)
    nk = L.nk
    x, f, S = Z[:n, :12].T, Z[:n, 12 + nk:].T, inp["S"][:n].T
    W = np.vstack([f, np.zeros((6, n)), S])
    plant_args = (x, W, *L.par)
    jobs = {"__step": (lambda: F(*args), n),
            "__collect": (lambda: L.collect(t_all[:n + 1], Z[:n + 1], a_fun), n + 1)}
    for name, fn in funcs.items():
        m = calls[name] * n
        if name in (L.plant.rhs.name(), L.plant.outputs.name()):
            a = tuple(np.tile(v, (1, calls[name])) if isinstance(v, np.ndarray) else v
                      for v in plant_args)
        else:  # e.g. the stator interpolant: at times within the record
            a = tuple(np.full((fn.size1_in(j), m * fn.size2_in(j)), 0.5 * t_all[-1])
                      for j in range(fn.n_in()))
        fm = fn.map(m, "serial")
        jobs[name] = (lambda fm=fm, a=a: fm(*a), m)
    for fn, _ in jobs.values():
        fn()  # warm: the first call also sets up the work vectors
    times: dict = {key: [] for key in jobs}
    for _ in range(rounds):  # interleaved: on a shared machine all see the same load
        for key, (fn, m) in jobs.items():
            t0 = time.perf_counter()
            fn()
            times[key].append((time.perf_counter() - t0) / m)
    med = {key: statistics.median(v) for key, v in times.items()}
    step_s, collect_s = med.pop("__step"), med.pop("__collect")
    per_call = med
    calls_s = sum(calls[nm] * per_call[nm] for nm in calls)
    return {"n_steps": n, "rounds": rounds, "build_s": build_s,
            "mapaccum_full_s": build_full_s, "mapaccum_one_less_s": build_less_s,
            "n_full": len(t_all) - 1, "step_s": step_s,
            "calls": dict(calls), "per_call_s": per_call, "calls_s": calls_s,
            "rest_s": step_s - calls_s, "collect_per_sample_s": collect_s,
            "step_instructions": step.n_instructions(),
            "rhs_name": L.plant.rhs.name(), "outputs_name": L.plant.outputs.name(),
            "rhs_instructions": plant.rhs.n_instructions(),
            "outputs_instructions": plant.outputs.n_instructions()}


def _child(args, caps) -> dict:
    return compare_sympy._run_child(["--child", *args], caps, script=__file__)


def bench_closed_loop(repeat: int, cap: float, duration: float = 100.0) -> dict:
    """The full ``duration`` of the design's broadband run in each mode, in a child process
    (stopped at ``cap``); compiled: the median of up to 3 runs, interpreted: one."""
    if importlib.util.find_spec("aris_ctrl.design.validate") is None:
        return {"status": NA, "why": "aris_ctrl/design/validate.py does not exist yet"}
    out = {"status": "ok", "cap_s": cap, "duration_s": duration}
    for mode in ("interpreted", "compiled"):
        n_runs = 1 if mode == "interpreted" else max(1, min(repeat, 3))
        got = _child(["closed-loop", mode, "--duration", str(duration), "--repeat",
                      str(n_runs)], {"ready": 900.0, "closed_loop": cap, "bound": cap})
        rec = dict(got.get("ready") or {})
        r = got.get("closed_loop") or {}
        if r.get("wall_s") is not None:
            rec.update(r)
        elif r.get("cap_s"):
            rec["cap_s"] = r["cap_s"]
        else:
            rec["error"] = (r or got.get("ready") or {}).get("error") or "did not finish"
        rec["bound"] = got.get("bound") or {}
        rec.pop("stage", None)
        out[mode] = rec
    return out


def bench_synthesis(repeat: int, cap: float) -> dict:
    if importlib.util.find_spec("aris_ctrl.design.synthesis") is None:
        return {"status": NA, "why": "aris_ctrl/design/synthesis.py does not exist yet"}
    got = _child(["synthesis", "--repeat", str(repeat)], {"synthesis": cap})
    r = got.get("synthesis")
    if not r or r.get("finished") is False:
        return {"status": "error", "why": f"the synthesis benchmark did not finish in "
                f"{cap:.0f} s ({(r or {}).get('error', '')[-300:]})"}
    return {"status": "ok", **r}


# --------------------------------------------------------------------------- report
def _verdict(value, target, smaller_is_better=True) -> str:
    if value is None:
        return "—"
    ok = value <= target if smaller_is_better else value >= target
    return "met" if ok else "**missed**"


def report(R: dict) -> str:
    """RESULTS.md from the measurements ``R`` (the JSON this script writes)."""
    L = _report_header(R)
    for section in (_report_summary, _report_build, _report_sympy, _report_rhs,
                    _report_simulation, _report_linearization, _report_synthesis,
                    _report_closed_loop, _report_pending):
        L += section(R)
    text = "\n".join(L)
    if R.get("formulations"):
        text = _splice(text, bench_formulations.report(R["formulations"]))
    if R.get("loop"):
        text = _splice(text, bench_loop.report(R["loop"]), bench_loop.SECTION)
    if R.get("simulator"):
        return _splice(text, simulator_section(R["simulator"]), SIMULATOR_SECTION)
    return _splice(text, SIMULATOR_PLACEHOLDER, SIMULATOR_SECTION) \
        if SIMULATOR_SECTION not in text else text


def simulator_section(R: dict) -> str:
    """The simulator-and-compile section from ``bench_simulation.run``'s figures."""
    return f"{SIMULATOR_SECTION}\n\n{simulator_bench.report(R)}\n"


#: Issue 16's simulator and compile rows (figure 2 per 10 s, the plant's first C compile),
#: measured by ``benchmarks/bench_simulation.py`` (``--only simulation``, and the full run):
#: without those figures the section is kept as it is in RESULTS.md, or this placeholder
#: written where there is none.
SIMULATOR_SECTION = "## Simulator and the plant's C compile, old and new (issue 16)"
SIMULATOR_PLACEHOLDER = (
    f"{SIMULATOR_SECTION}\n\n"
    "<!-- PLACEHOLDER: the rows of `benchmarks/bench_simulation.py` (figure 2, wall per 10 s "
    "simulated; the first run's C compile of the plant), old and new side by side, with "
    "their ratios and what bounds each figure that misses its goal. -->\n"
    "*To be filled from `benchmarks/bench_simulation.py`.*\n")


def _report_header(R: dict) -> list[str]:
    """Title, date and machine."""
    L = ["# aris-ctrl benchmarks", "",
         f"Generated by `benchmarks/run_all.py`, measured on "
         f"{R.get('generated') or time.strftime('%Y-%m-%d %H:%M %Z')}.", "",
         f"**Machine:** {R['machine']}", "",
         "Every figure is the median of several runs (the count is given) on a machine shared "
         "with other work: the load average is in the machine line, and a loaded core "
         "inflates every wall time here, SymPy's and aris-ctrl's alike.", ""]
    return L


def _sympy_ratio(R: dict) -> tuple:
    """(ratio, text): SymPy's build time over aris-ctrl's at 8 linkages, from
    compare_sympy.py where both were measured back to back."""
    b = R["build"]
    sym = R.get("sympy") or {}
    s8 = (sym.get("sizes") or {}).get("8", {})
    s8s = s8.get("sympy") or {}
    ratio8 = None
    ratio_txt = "SymPy not run"
    a8 = s8.get("aris") or {}
    a_t, kq = a8.get("seconds") or b.get("build_s"), a8.get("kane_equations_s")
    if s8s.get("seconds") is not None and a_t:
        ratio8 = s8s["seconds"] / a_t
        ratio_txt = (f"{ratio8:.0f}× (SymPy {fmt_t(s8s['seconds'])} vs {fmt_t(a_t)} back to "
                     f"back; {s8s['seconds'] / kq:.0f}× for Kane's equations alone)" if kq else
                     f"{ratio8:.0f}× (SymPy {fmt_t(s8s['seconds'])})")
    elif s8s and a_t:
        ratio8 = sym["cap_s"] / a_t
        ratio_txt = (f"> {ratio8:.0f}× (SymPy not finished in {sym['cap_s'] / 60:.0f} min)")
    return ratio8, ratio_txt


def _report_summary(R: dict) -> list[str]:
    """The summary table: every headline figure against its target."""
    b, e, s, lin = R["build"], R["eval"], R["sim"], R["linearization"]
    cl, syn = R["closed_loop"], R["synthesis"]
    ratio8, ratio_txt = _sympy_ratio(R)
    L: list[str] = []
    sim2c = s.get("fig2_compiled") or {}
    sim2i = s.get("fig2_interpreted") or {}
    L += ["## Summary", "",
          "| measurement | interpreted | compiled | ratio to SymPy | target | verdict |",
          "|---|---:|---:|---:|---|---|",
          f"| build, {b['n_q']} coordinates, {b['n_bodies']} bodies ({len(b['runs'])} runs) "
          f"| {fmt_t(b['build_s'])} | — | {ratio_txt} | ≤ 5 s and ≥ 100× | "
          f"{_verdict(b['build_s'], 5.0)} / {_verdict(ratio8, 100.0, False)} |",
          f"| one right-hand-side evaluation (in CasADi, per state of a 1000-state batch; "
          f"compiled: median of {e.get('eval_rounds', 0)} interleaved rounds) | "
          f"{fmt_t(e['guarded_interpreted'])} | {fmt_t(e.get('guarded_compiled'))} (-O1)"
          + (f"; {fmt_t(e['guarded_native'])} (-O3 -march=native)" if e.get("guarded_native")
             else "") + " | — | "
          f"≤ 20 µs compiled | {_verdict(e.get('guarded_compiled'), 20e-6)} (-O1)"
          + (f" / {_verdict(e['guarded_native'], 20e-6)} (native)" if e.get("guarded_native")
             else "") + " |",
          f"| one right-hand-side call from Python | {fmt_t(e['rhs_interpreted_call'])} | "
          f"{fmt_t(e.get('guarded_compiled_call'))} | — | — | — |",
          "| figure 2, 10-s grid" + (f" (stops at {sim2i['simulated_s']:.2f} s: full "
                                       f"extension)" if sim2i.get("event") else "")
          + f" | {fmt_t(sim2i.get('wall_s'))} | {fmt_t(sim2c.get('wall_s'))} | — | — | — |",
          f"| … wall time per 10 s simulated (real-time factor) | "
          f"{fmt_t(sim2i.get('wall_per_10s'))} ({sim2i.get('rtf', 0):.3g}×) | "
          f"{fmt_t(sim2c.get('wall_per_10s'))} ({sim2c.get('rtf', 0):.3g}×) | — | ≤ 20 ms | "
          f"{_verdict(sim2c.get('wall_per_10s') or sim2i.get('wall_per_10s'), 20e-3)} |"]
    if cl["status"] == "ok":
        ci, cc = _cl_cell(cl, "interpreted"), _cl_cell(cl, "compiled")
        best = min((v for v in ((cl.get(m) or {}).get("wall_s")
                                for m in ("interpreted", "compiled")) if v is not None),
                   default=None)
        verdict = (_verdict(best * 100.0 / cl["duration_s"], TARGETS["closed_loop100_s"])
                   if best else "**missed**")  # the target is for 100 s
        ref = cl.get("compiled") or cl.get("interpreted") or {}
        h = ref.get("sample_time_s") or 1e-3
        L.append(f"| {cl['duration_s']:.0f} s closed-loop validation (`{DESIGN}`'s broadband "
                 f"run: sampled `{ref.get('method', '?')}` controller at {1 / h:g} Hz, "
                 "zero-order hold, RK4 in one `mapaccum`; ISS-like stator input, sensor "
                 "noise; wall (real-time factor); compiled: median of "
                 f"{len((cl.get('compiled') or {}).get('runs') or [])} runs) | {ci} | {cc} | — | "
                 f"≤ 2 s | {verdict} |")
    else:
        L.append(f"| 100 s closed-loop validation | {NA} | {NA} | — | ≤ 2 s | — |")
    L.append(f"| linearization at home, 12 states × 20 inputs (warm; first call "
             f"{fmt_t(lin['first_call_s'])}) | {fmt_t(lin['warm_s'])} | "
             f"{fmt_t(lin.get('jacobian_eval_compiled_s'))} | — | — | — |")
    if syn["status"] == "ok":
        L.append(f"| synthesis, Riccati: `hinf` (sb10ad γ-iteration) / `lqr` | "
                 f"{_syn_cell(syn, 'hinf')} / {_syn_cell(syn, 'lqr')} | — | — | — | — |")
        L.append(f"| synthesis, LMI (cvxpy + Clarabel): `hinf_lmi` / `hinf_lmi_state` | "
                 f"{_syn_cell(syn, 'hinf_lmi')} / {_syn_cell(syn, 'hinf_lmi_state')} | — | — "
                 f"| — | — |")
    else:
        L.append(f"| synthesis: LMI vs Riccati | {syn.get('why', NA)} | — | — | — | — |")
    L.append("")
    return L


def _report_build(R: dict) -> list[str]:
    """The build section."""
    b = R["build"]
    L = ["## Build", "",
         f"`build_plant` of the nominal model ({b['n_q']} coordinates, {b['n_bodies']} "
         f"bodies, 42 velocity constraints), fresh process, median of {len(b['runs'])}: "
         f"{fmt_t(b['build_s'])}, of which Kane's equations (`KaneSystem.equations`: "
         f"partial velocities, A_rs by eight 6 × 6 block solves, Fr + Fr*) "
         f"{fmt_t(b.get('kane_equations_s'))} and the construction of the CasADi Functions "
         f"(sorting the expression graphs, common-subexpression elimination of the "
         f"right-hand side) {fmt_t(b.get('functions_s'))}; peak RSS "
         f"{b.get('peak_rss_mb') or 0:.0f} MB.  Against SymPy the build is bounded by that "
         "Function construction: the derivation itself is several hundred times faster.",
         ""]
    return L


def _report_sympy(R: dict) -> list[str]:
    """aris-ctrl against SymPy's KanesMethod."""
    sym = R.get("sympy") or {}
    L = ["## aris-ctrl against SymPy's KanesMethod", "",
         "The same ARIS model — the nominal file's first N linkages, with its umbilicals — "
         "derived by `sympy.physics.mechanics.KanesMethod` (`benchmarks/sympy_model.py`: "
         "`ReferenceFrame.orient_axis` for the SIMPROT chain, `RigidBody` for pushrods, arms "
         "and flotor, joint springs and dampers as equal-and-opposite torque pairs, "
         "`u_dependent` and `velocity_constraints` for N > 1) and by `build_plant`, each in "
         "its own process (wall time; peak RSS from `getrusage`, or `VmHWM` when SymPy is "
         "stopped at the cap).  aris-ctrl's figure also builds the reduced right-hand side, "
         "inverse kinematics and outputs; SymPy's is the derivation of M and f only.", ""]
    if sym:
        L += [compare_sympy.table(sym), "",
              f"SymPy capped at {sym['cap_s'] / 60:.0f} min per size. *What was compared*: "
              "SymPy's independent speeds are linkage 1's joint rates u₁ (u = q̇, the "
              "reference's choice), aris-ctrl's the flotor twist u_s = J u₁; at random "
              "configurations on the constraint manifold (aris-ctrl's closed-form inverse "
              "kinematics at random poses within ±0.05 ft/rad), random twists, coil forces, "
              "disturbances (both frames), stator accelerations, stiffness and damping, the "
              "table gives the largest error relative to the largest entry of SymPy's "
              "reduced mass matrix against Jᵀ M J, of its forcing against "
              "Jᵀ (f − M J̇ u₁), and of the flotor-twist accelerations u̇_s (for N > 1 "
              "SymPy's 6N × 6N system with the acceleration constraints is reduced "
              "numerically).  J, J̇ u₁ and the dependent rates come from SymPy's own "
              "kinematics and constraints. Tolerance 1e-9.", "",
              f"SymPy run: {sym.get('machine', '')}", ""]
    else:
        L += ["`benchmarks/compare_sympy.py` has not been run on this machine.", ""]
    return L


def _report_rhs(R: dict) -> list[str]:
    """The right-hand side: instructions, evaluation cost, what bounds it."""
    e = R["eval"]
    L = ["## Right-hand side", "",
         "| function | instructions | per evaluation (batch) | per call from Python |",
         "|---|---:|---:|---:|",
         f"| `plant.rhs`, interpreted | {e['instructions']['rhs']} | "
         f"{fmt_t(e['rhs_interpreted'])} | {fmt_t(e['rhs_interpreted_call'])} |",
         f"| guarded rhs (the simulator's ODE: rhs + full-extension guard, one inverse "
         f"kinematics), interpreted | "
         f"{e['instructions']['guarded rhs (rhs + guard, one IK)']} | "
         f"{fmt_t(e['guarded_interpreted'])} | — |"]
    if e.get("compiled"):
        bi = e.get("build_info") or {}
        L.append(f"| guarded rhs, compiled (`gcc -O1`, the default) | same | "
                 f"{fmt_t(e['guarded_compiled'])} (fastest round "
                 f"{fmt_t(e['guarded_compiled_min'])}) | "
                 f"{fmt_t(e['guarded_compiled_call'])} |")
        if e.get("guarded_native"):
            nb = e.get("native_build_info") or {}
            L.append(f"| guarded rhs, compiled with `ARIS_CTRL_CFLAGS=\"-O3 -march=native "
                     f"-fPIC -shared\"` (this CPU only; FMA: differs by "
                     f"{e['native_vs_interpreted_max_abs']:.1e}; compiled in "
                     f"{nb.get('compile_s', float('nan')):.0f} s) | same | "
                     f"{fmt_t(e['guarded_native'])} (fastest round "
                     f"{fmt_t(e['guarded_native_min'])}) | — |")
        ins = e["instructions"]
        if "M and f" in ins:
            L += ["", f"**What bounds it.**  The number of operations: compiled code runs at "
                  f"{e['per_instruction_ns']:.2f} ns per SX instruction, and the right-hand "
                  f"side has {ins['rhs']} — Kane's M and f {ins['M and f']} of them (M "
                  f"{ins['M']}, f {ins['f']}), the eight inverse kinematics "
                  f"{ins['inverse']}, the rest the 6 × 6 solve and the kinematic half.  "
                  f"≤ 20 µs needs ≲ {20 / e['per_instruction_ns']:.0f} k instructions "
                  "at this rate: a leaner M (it is symmetric and depends on q only), not a "
                  "faster compiler."]
        L += ["", f"Compiled vs interpreted, 1000 states: largest difference "
              f"{e['compiled_vs_interpreted_max_abs']:.1e}.  Library: "
              f"{bi.get('c_bytes', 0) / 1e6:.2f} MB of C, compiled in "
              f"{bi.get('compile_s', float('nan')):.0f} s (once; then loaded from the cache). "
              f"Compiled cost per SX instruction: {e['per_instruction_ns']:.2f} ns."]
    else:
        L += ["", "No compiled figures: " + "; ".join(e.get("compile_warnings") or ["—"])]
    L.append("")
    return L


def _report_simulation(R: dict) -> list[str]:
    """The simulation: scenarios, the ODE alone, a profile."""
    s = R["sim"]
    L = ["## Simulation", "",
         "`simulate(plant, linspace(0, 10, 1001), {'fd_x': 1 lbf}, stiffness=low)` on the "
         "paper's model (no umbilicals), warm (integrators cached), and figure 1's 0.2-rad/s "
         "sine.  " + ("The simulator uses `codegen.guarded_rhs` itself."
                      if s["simulate_uses_codegen"] else
                      "The simulator does not use compiled code yet: *compiled* is "
                      "`simulate(compiled.compiled_plant(plant), …)` (rhs, inverse "
                      "kinematics and outputs compiled; the change proposed for "
                      "`simulate.py` does exactly this)."), "",
         "| scenario | mode | simulated | wall (median) | first call | wall per 10 s | "
         "real-time factor | stopped by |", "|---|---|---:|---:|---:|---:|---:|---|"]
    for name in ("fig2", "fig1"):
        for mode in ("interpreted", "compiled"):
            r = s.get(f"{name}_{mode}")
            if not r:
                continue
            L.append(f"| {name} | {mode} | {r['simulated_s']:.2f} s | {fmt_t(r['wall_s'])} | "
                     f"{fmt_t(r['first_call_s'])} | {fmt_t(r['wall_per_10s'])} | "
                     f"{r['rtf']:.3g}× | {r['event'] or '—'} |")
    st = s["integrator_stats"]
    L += ["", "**What bounds it.**  The ODE alone (the simulator's CVODES settings: Adams, "
          "functional iteration, abstol 1e-12, reltol 1e-10) over figure 2's 4.38 s:", "",
          "| right-hand side | RHS evaluations | steps | Jacobian evaluations | wall | "
          "wall / evaluations |", "|---|---:|---:|---:|---:|---:|"]
    for mode, r in st.items():
        L.append(f"| {mode} | {r['nfevals']} | {r['nsteps']} | {r['n_call_jacF']} | "
                 f"{fmt_t(r['wall_s'])} | {fmt_t(r['wall_s'] / r['nfevals'])} |")
    c_int, c_sim = (st.get("compiled") or {}).get("wall_s"), (s.get("fig2_compiled") or {})
    if c_int and c_sim.get("wall_s"):
        L += ["", f"Compiled, the ODE itself takes {fmt_t(c_int)} of figure 2's "
              f"{fmt_t(c_sim['wall_s'])} ({fmt_t(c_int * 10 / 4.38)} per 10 s); the other "
              f"{fmt_t(c_sim['wall_s'] - c_int)} are the simulator's work around it."]
    L += ["", "So 10 s of integration costs about (evaluations per second) × (cost per "
          "evaluation); the remainder of the simulator's wall time is Python around the "
          "integrator — chunking, the transmission check on every output, locating the "
          "full-extension event (Brent's method on single-interval integrations), and "
          f"evaluating the outputs. Profile of one {s.get('profile_mode', '')} figure-2 run "
          "(cumulative):", "",
          "| cumulative | calls | where |", "|---:|---:|---|"]
    for row in s["profile"]:
        L.append(f"| {fmt_t(row['cumulative_s'])} | {row['calls']} | `{row['where']}` |")
    L.append("")
    return L


def _report_linearization(R: dict) -> list[str]:
    """The linearization."""
    lin = R["linearization"]
    L = ["## Linearization", "",
         f"`linearize(plant)` at home: first call {fmt_t(lin['first_call_s'])} (builds the "
         f"SX Jacobian of ẋ and y, {lin['instructions']} instructions), then "
         f"{fmt_t(lin['warm_s'])} per call; the Jacobian function alone "
         f"{fmt_t(lin['jacobian_eval_interpreted_s'])} interpreted"
         + (f", {fmt_t(lin['jacobian_eval_compiled_s'])} compiled"
            if lin.get("jacobian_eval_compiled_s") else
            " (compiled: `codegen.compiled_linearization`, not built here — its C takes "
            "many minutes of `gcc -O2` at this size; `run_all.py --compile-linearization` "
            "builds it)") + ".", ""]
    return L


def _report_synthesis(R: dict) -> list[str]:
    """Synthesis times, LMI against Riccati."""
    syn = R["synthesis"]
    L: list[str] = []
    if syn["status"] == "ok":
        L += ["## Synthesis", "",
              f"On the design plant of `designs/{DESIGN}` (its set-up — model, plant, "
              f"linearization, design plant — {fmt_t(syn.get('setup_s'))}); medians of the "
              "runs given; the achieved closed-loop H∞ norm of each result beside it.", "",
              "| method | kind | time | runs | achieved H∞ | note |",
              "|---|---|---:|---:|---:|---|"]
        kinds = {"lqr": "Riccati, state feedback", "hinf": "Riccati, output feedback",
                 "hinf_lmi_state": "LMI, state feedback", "hinf_lmi": "LMI, output feedback"}
        for m, kind in kinds.items():
            r = syn.get(m) or {}
            hinf = r.get("hinf")
            L.append(f"| `{m}` | {kind} | {fmt_t(r.get('seconds'))} | {len(r.get('runs', []))}"
                     f" | {'—' if hinf is None else f'{hinf:.4g}'} | "
                     f"{('failed: ' + r['error']) if r.get('error') else ''} |")
        L.append("")
    return L


def _report_closed_loop(R: dict) -> list[str]:
    """The closed-loop validation: the runs, what one sample costs, what bounds it."""
    cl = R["closed_loop"]
    if cl["status"] != "ok":
        return []
    ref = cl.get("compiled") or cl.get("interpreted") or {}
    h = ref.get("sample_time_s") or 1e-3
    n_s = int(round(cl["duration_s"] / h))
    return (_closed_loop_runs(cl, ref, h, n_s) + _closed_loop_sample_cost(cl, n_s)
            + _closed_loop_bound(cl, h))


def _closed_loop_runs(cl: dict, ref: dict, h: float, n_s: int) -> list[str]:
    """The table of the closed-loop runs."""
    L = ["## Closed-loop validation", "",
         f"`validate_design`'s broadband run of `designs/{DESIGN}`, "
         f"{cl['duration_s']:.0f} s of it (the design file's run is "
         f"{ref.get('design_duration_s', float('nan')):g} s): the discrete controller "
         f"`synthesis.discretize(Kc, {h:g}, \"{ref.get('discretization', '?')}\")` "
         f"({ref.get('n_controller_states', '?')} states; `{ref.get('method', '?')}` "
         "synthesis) in `simulate_closed_loop`'s sampled loop — per "
         f"{h * 1e3:g}-ms sample the measurement plus the sensors' noise "
         "(`measurement_noise`), the controller's difference equation, the coil lags "
         "exact under the held command and the plant by one RK4 step, all in one CasADi "
         f"`mapaccum` over the {n_s} samples, then the outputs evaluated at every "
         "sample — from the inertial start (`inertial_start`), under the ISS-like "
         "stator acceleration (`iss_like_stator_acceleration`, the design file's factor "
         "and seed).  Each mode in its own child process, capped at "
         f"{cl['cap_s'] / 60:.0f} min; the wall time includes making those inputs.  "
         "*compiled*: `compiled=True`, what `validate_design` passes "
         "(`codegen.compiled_plant`: rhs, inverse kinematics and outputs in C, "
         "`gcc -O1`); *interpreted*: `compiled=False` (CasADi's SX virtual machine).  "
         "Before the run, not in its time: model, plant, linearization and design plant "
         f"{fmt_t(ref.get('setup_s'))}, synthesis {fmt_t(ref.get('synthesis_s'))}.", "",
         f"| plant functions | {cl['duration_s']:.0f} s wall | runs | real-time factor | "
         "per sample | of which inputs | compile (once) | largest gap | largest coil "
         "force | smallest transmission |",
         "|---|---:|---:|---:|---:|---:|---|---:|---:|---:|"]
    for mode in ("interpreted", "compiled"):
        r = cl.get(mode) or {}
        comp = "—"
        if mode == "compiled" and r.get("compile_s") is not None:
            libs = r.get("libraries") or {}
            first = sum((libs.get(nm) or {}).get("compile_s") or 0.0
                        for nm in ("rhs", "inverse", "outputs"))
            comp = (f"{fmt_t(r['compile_s'])} (the three libraries loaded from the disk "
                    f"cache; their first build took {fmt_t(first)} of gcc)"
                    if libs.get("_cached_before") else
                    f"{fmt_t(r['compile_s'])} (first build: gcc)")
        if r.get("wall_s") is None:
            L.append(f"| {mode} | {_cl_cell(cl, mode)} | — | — | — | — | {comp} | — | — "
                     "| — |")
            continue
        L.append(f"| {mode} | {fmt_t(r['wall_s'])} | {len(r.get('runs') or [])} | "
                 f"{r['rtf']:.3g}× | {fmt_t(r['per_sample_s'])} | "
                 f"{fmt_t(r.get('inputs_s'))} | {comp} | {r['max_gap_ft']:.3g} ft | "
                 f"{r['max_force_lbf']:.3g} lbf | {r['min_transmission']:.6f} |")
    return L


def _closed_loop_sample_cost(cl: dict, n_s: int) -> list[str]:
    """What one sample costs, and the runs accounted for."""
    L: list[str] = []
    rows, acct = [], []
    rounds = None
    for mode in ("interpreted", "compiled"):
        r = cl.get(mode) or {}
        b_ = r.get("bound") or {}
        if b_.get("step_s") is None:
            if b_.get("error"):
                rows.append(f"| {mode} | failed: {b_['error'][:200]} |||||||||")
            continue
        rounds = b_.get("rounds")
        calls, pc = b_["calls"], b_["per_call_s"]
        rn, on = b_["rhs_name"], b_["outputs_name"]
        other = [nm for nm in calls if nm not in (rn, on)]
        rest = b_["rest_s"]
        rest_txt = (fmt_t(rest) if rest >= 0 else
                    f"≈ 0 (the calls timed alone come to {-rest / b_['step_s']:.0%} "
                    "more than the step)")
        rows.append(
            f"| {mode} | {b_['n_steps']} | {fmt_t(b_['step_s'])} | "
            + ", ".join(f"{nm} × {calls[nm]}" for nm in calls) + " | "
            f"{fmt_t(pc.get(rn))} | {fmt_t(pc.get(on))} | "
            + ", ".join(fmt_t(pc[nm]) for nm in other) + " | "
            f"{fmt_t(b_['calls_s'])} | {rest_txt} | "
            f"{fmt_t(b_['collect_per_sample_s'])} |")
        if r.get("wall_s") is not None:
            nf = b_["n_full"]
            steps, coll = nf * b_["step_s"], (nf + 1) * b_["collect_per_sample_s"]
            other_s = r["wall_s"] - b_["mapaccum_full_s"] - steps - coll
            acct.append(f"| {mode} | {fmt_t(r['wall_s'])} | "
                        f"{fmt_t(b_['mapaccum_full_s'])} | {fmt_t(steps)} | "
                        f"{fmt_t(coll)} | {fmt_t(other_s) if other_s > 0 else '≈ 0'} |")
    if rows:
        L += ["", "**What one sample costs.**  The zero-order-hold step "
              "`simulate_closed_loop` builds (`validate.NonlinearLoop.zoh_step`), mapped "
              "over the "
              "run's first N samples by the same `mapaccum`, against the functions it "
              "calls — counted in the step's own algorithm — each timed alone on "
              "(calls × N) points of the run through one `Function.map` (no Python in "
              f"between); medians of {rounds} interleaved rounds.  The rest of the step is "
              "CasADi's MX virtual machine: the controller's difference equation (dense "
              "matrix products), the coil lags, the RK4 sums, the clamped times.  After "
              "the run `collect` evaluates the outputs once more at every sample "
              "(accelerations, gaps, transmission).", "",
              "| plant functions | N | step (per sample) | calls per step | rhs per call "
              "| outputs per call | stator interpolant per call | calls, total | rest of "
              "the step | collection (per sample) |",
              "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|", *rows]
    if acct:
        L += ["", f"The {cl['duration_s']:.0f}-s runs from these figures: building the "
              f"`mapaccum` of {n_s} steps (timed on its own), the steps (N × the step), "
              "the collection, and what remains (the inputs, converting the results to "
              "NumPy, the loop's set-up):", "",
              "| plant functions | wall | `mapaccum` construction | steps | collection "
              "| rest |", "|---|---:|---:|---:|---:|---:|", *acct]
    return L


def _closed_loop_bound(cl: dict, h: float) -> list[str]:
    """What bounds the closed-loop run."""
    L: list[str] = []
    rc = cl.get("compiled") or {}
    bc = rc.get("bound") or {}
    if rc.get("wall_s") and bc.get("step_s") is not None:
        budget = TARGETS["closed_loop100_s"] / (100.0 / h)
        rn, on = bc["rhs_name"], bc["outputs_name"]
        nr, no = bc["calls"].get(rn, 0), bc["calls"].get(on, 0)
        rhs_c, out_c = bc["per_call_s"].get(rn, 0.0), bc["per_call_s"].get(on, 0.0)
        plant_c = nr * rhs_c + no * out_c
        floor = plant_c + bc["collect_per_sample_s"]
        nf = bc["n_full"]
        L += ["", f"**What bounds it.**  2 s for 100 s is {fmt_t(budget)} per "
              f"{h * 1e3:g}-ms sample, everything included; compiled, a sample costs "
              f"{fmt_t(rc['per_sample_s'])}.  First, a fixed cost: CasADi's construction "
              f"of the `mapaccum` of {nf} steps takes {fmt_t(bc['mapaccum_full_s'])} "
              f"({bc['mapaccum_full_s'] / rc['wall_s']:.0%} of the run) against "
              f"{fmt_t(bc['mapaccum_one_less_s'])} for {nf - 1} steps: the "
              "construction's cost jumps when the step count reaches a power of ten (the "
              "`mapaccum` is a tower of nested loops of at most `base` = 10 "
              "iterations).  Then "
              f"per sample: {nr} right-hand sides (RK4, {fmt_t(rhs_c)} each, "
              f"{bc['rhs_instructions']} SX instructions) and {no} evaluation of the "
              f"outputs (the measurements: {fmt_t(out_c)}, {bc['outputs_instructions']} "
              "instructions — they include the accelerations, a right-hand side of their "
              f"own) = {fmt_t(plant_c)} of the plant's C in the step's "
              f"{fmt_t(bc['step_s'])}, and one more outputs evaluation in the collection "
              f"({fmt_t(bc['collect_per_sample_s'])}): {fmt_t(floor)} per sample, "
              f"{floor / budget:.1f}× the budget, before anything else.  A single compiled "
              f"right-hand side ({fmt_t(rhs_c)}) is {rhs_c / budget:.0%} of the budget on "
              "its own, so 100 s in 2 s is out of reach of any scheme that evaluates "
              "this plant several times per 1-ms sample; the loop driver is not the "
              f"problem (the rest of the step: {fmt_t(max(bc['rest_s'], 0.0))}).  Within "
              "reach in `validate.py`: the `mapaccum` built for fewer steps (≤ 99999, or "
              "10⁴ called in chunks) and the outputs `collect` needs returned by the step "
              "(it evaluates them at the same state and time) would take the run to about "
              f"{fmt_t(nf * (bc['step_s'] + 0.0) + bc['build_s'])}; below that it needs a "
              "cheaper plant (see *Right-hand side*) or fewer right-hand sides per "
              "sample.", ""]
    else:
        L.append("")
    return L


def _report_pending(R: dict) -> list[str]:
    """The sections whose measurements are not available (yet)."""
    cl, syn = R["closed_loop"], R["synthesis"]
    L: list[str] = []
    pending = [(label, sec) for label, sec in
               (("100 s of closed-loop validation", cl), ("LMI vs Riccati synthesis time", syn))
               if sec["status"] != "ok"]
    if pending:
        L += ["## Not yet available", ""]
        for label, sec in pending:
            L.append(f"* {label}: {sec['why']}.")
        L.append("")
    return L


def _cl_cell(cl: dict, mode: str) -> str:
    r = cl.get(mode) or {}
    if r.get("wall_s") is not None:
        return f"{fmt_t(r['wall_s'])} ({r['rtf']:.3g}×)"
    if r.get("cap_s"):
        return f"not finished in {r['cap_s'] / 60:.0f} min"
    return "failed: " + str(r.get("error", ""))[-200:]


def _syn_cell(syn: dict, method: str) -> str:
    r = syn.get(method) or {}
    if r.get("error"):
        return f"failed after {fmt_t(r.get('seconds'))}"
    return fmt_t(r.get("seconds"))


def _splice(text: str, section: str, head: str = bench_formulations.SECTION) -> str:
    """``text`` with its section ``head`` (default the formulations') replaced by
    ``section`` (or ``section`` put before "## Build" when it has none)."""
    if head in text:
        i = text.index(head)
        j = text.find("\n## ", i + len(head))
        return text[:i] + section.rstrip() + "\n" + (text[j:] if j >= 0 else "")
    k = text.find("\n## Build")
    if k < 0:
        return text.rstrip() + "\n\n" + section
    return text[:k + 1] + section.rstrip() + "\n\n" + text[k + 1:]


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)  # written whole


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Write benchmarks/RESULTS.md")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", type=Path, default=HERE / "RESULTS.md")
    ap.add_argument("--sympy-json", type=Path, default=None)
    ap.add_argument("--run-sympy", action="store_true",
                    help="run compare_sympy.py first (up to ~40 min)")
    ap.add_argument("--cache-dir", type=Path, default=None,
                    help="compiled-code cache "
                         "(default: aris_ctrl.numerics.codegen.default_cache_dir())")
    ap.add_argument("--compile-linearization", action="store_true")
    ap.add_argument("--json", type=Path, default=None, help="also write the raw figures")
    ap.add_argument("--from-json", type=Path, default=None,
                    help="only re-render the report from raw figures written by --json")
    ap.add_argument("--actuators", type=int, default=8,
                    help="use the first N linkages (8; fewer for a quick trial only)")
    ap.add_argument("--cap", type=float, default=600.0,
                    help="time cap of the closed-loop and synthesis runs, s")
    ap.add_argument("--duration", type=float, default=100.0, help=argparse.SUPPRESS)
    ap.add_argument("--only", choices=["formulations", "loop", "simulation"], default=None,
                    help="measure only the old and new formulations side by side "
                         "(bench_formulations.py), the old and new sampled loop and "
                         "main job (bench_loop.py), or the old and new simulator and the "
                         "plant's first C compile (bench_simulation.py), and replace that "
                         "section of --out")
    ap.add_argument("--no-job", action="store_true",
                    help="--only loop: without the main job (two runs of a minute or more)")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    global N_ACT
    N_ACT = a.actuators
    if a.child:
        if a.child[0] == "synthesis":
            child_synthesis(a.repeat)
        elif a.child[0] == "closed-loop":
            child_closed_loop(a.child[1], a.duration, a.repeat)
        return 0
    if a.from_json:
        _write(a.out, report(json.loads(a.from_json.read_text())))
        return 0
    if a.only == "formulations":
        R = bench_formulations.run(a.repeat, duration=a.duration)
        if a.json:
            a.json.write_text(json.dumps(R, indent=1, default=str))
        old = a.out.read_text() if a.out.exists() else ""
        _write(a.out, _splice(old, bench_formulations.report(R)))
        print(bench_formulations.report(R))
        return 0
    if a.only == "simulation":
        R = simulator_bench.run(a.repeat)
        if a.json:
            a.json.write_text(json.dumps(R, indent=1, default=str))
        old = a.out.read_text() if a.out.exists() else ""
        _write(a.out, _splice(old, simulator_section(R), SIMULATOR_SECTION))
        print(simulator_section(R))
        return 0
    if a.only == "loop":
        R = bench_loop.run(a.duration, min(3, a.repeat), not a.no_job)
        if a.json:
            a.json.write_text(json.dumps(R, indent=1, default=str))
        old = a.out.read_text() if a.out.exists() else ""
        text = _splice(old, bench_loop.report(R), bench_loop.SECTION)
        if SIMULATOR_SECTION not in text:
            text = _splice(text, SIMULATOR_PLACEHOLDER, SIMULATOR_SECTION)
        _write(a.out, text)
        print(bench_loop.report(R))
        return 0
    sj = a.sympy_json or compare_sympy.default_out()
    if a.run_sympy:
        compare_sympy.run(out_path=sj)
    R: dict = {"machine": compare_sympy.machine_line(),
               "generated": time.strftime("%Y-%m-%d %H:%M %Z")}
    R["sympy"] = json.loads(sj.read_text()) if sj.exists() else None
    print("build ...", flush=True)
    R["build"] = bench_build(a.repeat)
    from aris_ctrl.mechanics.plant import build_plant

    plant = build_plant(_load("low", umbilicals=False))  # the paper's model, as simulated
    print("right-hand side ...", flush=True)
    R["eval"] = bench_eval(plant, a.repeat, a.cache_dir)
    print("simulation ...", flush=True)
    R["sim"] = bench_simulation(a.repeat, a.cache_dir)
    print("linearization ...", flush=True)
    R["linearization"] = bench_linearization(a.repeat, a.cache_dir, a.compile_linearization)
    print("synthesis ...", flush=True)
    R["synthesis"] = bench_synthesis(a.repeat, a.cap)
    print("closed loop ...", flush=True)
    R["closed_loop"] = bench_closed_loop(a.repeat, a.cap, a.duration)
    print("old and new formulations ...", flush=True)
    R["formulations"] = bench_formulations.run(a.repeat, duration=a.duration)
    print("old and new sampled loop, main job ...", flush=True)
    R["loop"] = bench_loop.run(a.duration, min(3, a.repeat))
    print("old and new simulator, the plant's first compile ...", flush=True)
    R["simulator"] = simulator_bench.run(a.repeat)
    text = report(R)
    _write(a.out, text)
    if a.json:
        a.json.write_text(json.dumps(R, indent=1, default=str))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
