"""Side-by-side: the ARIS equations of motion derived by SymPy's KanesMethod and by aris-ctrl.

For 1, 2, 4 and 8 actuators (the nominal model's first N linkages, ``dataclasses.replace(
model, linkages=model.linkages[:N])``), each derivation runs in its own subprocess, which
reports its wall time and its peak resident memory (``resource.getrusage``; for a SymPy
run killed at the cap, the kernel's high-water mark ``VmHWM`` read just before the kill):

* SymPy: :func:`benchmarks.sympy_model.build_sympy_model` — frames, points, bodies, loads
  and ``KanesMethod(...).kanes_equations`` (with ``u_dependent`` and
  ``velocity_constraints`` for N > 1), capped at ``--cap`` seconds (10 min) and reported
  as not finished past that.
* aris-ctrl: :func:`aris_ctrl.mechanics.plant.build_plant` (Kane's equations, A_rs, the reduced
  right-hand side, inverse kinematics and outputs as CasADi Functions), the median of
  ``--repeat`` builds.

Where SymPy finishes, the same child then checks agreement at ``--points`` random closed
configurations (angles from aris-ctrl's closed-form inverse kinematics at random small
poses, random flotor twists, inputs, stiffness, damping and disturbance point): SymPy's mass
matrix against Jᵀ M J and its forcing against Jᵀ (f − M J̇ u₁) (J: the flotor-twist Jacobian
of linkage 1, since SymPy's independent speeds are linkage 1's joint rates and aris-ctrl's
the flotor twist), and the flotor-twist accelerations u̇_s, all as the largest error
relative to the largest entry.

At ``--lambdify-sizes`` (1 and 2 by default) the child then also times what a SymPy user
does next, ``lambdify(..., cse=True)`` of M and f, under the same cap.  aris-ctrl's
figure is the whole ``build_plant`` (which ends in CasADi Functions), with the share of
``KaneSystem.equations`` — the like-for-like part — beside it.

Run ``python benchmarks/compare_sympy.py`` (15–20 min here: SymPy finished every size, the
N = 2 lambdify reached the cap; run it in the background).  Results go to ``--out`` (JSON;
by default ``$ARIS_CTRL_CACHE/benchmarks/compare_sympy.json``, beside the model and
compiled-code caches, which ``benchmarks/run_all.py`` reads) and a table is printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import queue
import resource
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SIZES = (1, 2, 4, 8)
TOL = 1e-9


def default_out() -> Path:
    """``benchmarks/compare_sympy.json`` in the model cache folder (``$ARIS_CTRL_CACHE`` or
    ``~/.cache/aris-ctrl``, as :func:`aris_ctrl.numerics.cache.cache_dir`)."""
    root = Path(os.environ.get("ARIS_CTRL_CACHE", Path.home() / ".cache" / "aris-ctrl"))
    return root.expanduser() / "benchmarks" / "compare_sympy.json"


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def _emit(**kw) -> None:
    print(json.dumps(kw), flush=True)


def _model(n: int, path=None):
    from aris_ctrl.model.reader import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the reference's DCM repairs: reported by `info`
        m = load_model(path or ROOT / "models" / "aris_nominal.toml")
    return dataclasses.replace(m, linkages=m.linkages[:n])


# --------------------------------------------------------------------------- children
def child_sympy(n: int, points: int, seed: int, lambdify: bool = False) -> None:
    sys.path.insert(0, str(ROOT))
    import sympy  # noqa: F401  (imported before the baseline is taken)

    from benchmarks.sympy_model import build_sympy_model

    model = _model(n)
    base = _rss_mb()
    t0 = time.perf_counter()
    sm_model = build_sympy_model(model)
    wall = time.perf_counter() - t0
    _emit(stage="derived", n=n, seconds=wall, **sm_model.timings, peak_rss_mb=_rss_mb(),
          baseline_rss_mb=base)
    if points <= 0:
        return
    res = agreement(sm_model, model, points, seed)
    _emit(stage="agreement", n=n, **res)
    if lambdify:
        # what a SymPy user does next to simulate: numeric code for M and f
        import sympy as sm

        t0 = time.perf_counter()
        args = [sm_model.q, sm_model.u, sm_model.param_symbols()]
        sm.lambdify(args, [sm_model.kane.mass_matrix, sm_model.kane.forcing], "numpy",
                    cse=True)
        _emit(stage="lambdified", n=n, seconds=time.perf_counter() - t0,
              peak_rss_mb=_rss_mb())


def agreement(sm_model, model, points: int = 3, seed: int = 0) -> dict:
    """Largest relative disagreement of M, f and u̇_s at ``points`` random closed states."""
    import numpy as np

    from aris_ctrl.mechanics.plant import build_plant

    plant = build_plant(model)
    n = plant.n_act
    rng = np.random.default_rng(seed)
    err = {"M": 0.0, "f": 0.0, "udot_s": 0.0}
    t0 = time.perf_counter()
    for trial in range(points):
        x = np.r_[rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.05, 0.05, 3), np.zeros(6)]
        q = np.array(plant.inverse(x)[0]).ravel()
        u_s = rng.normal(size=6) * [0.1, 0.1, 0.1, 0.05, 0.05, 0.05]
        w = rng.normal(size=n + 12)
        k = rng.uniform(0.0, 2.0, 6 * n)
        c = rng.uniform(0.0, 0.5, 6 * n)
        r_d = rng.normal(size=3) * 0.5
        d_frame = float(trial % 2)
        M, f = (np.array(v) for v in plant.dynamics(q, u_s, w, k, c, r_d, d_frame,
                                                          plant.nominal_physical()))
        f = f.ravel()
        r = sm_model.evaluate(q, u_s, np.r_[w, k, c, r_d, d_frame])
        J = r["J"]
        M_ref = J.T @ M @ J
        f_ref = J.T @ (f - M @ r["Jdot_u"])
        ud = np.linalg.solve(M, f)
        for key, a, b in (("M", M_ref, r["M"]), ("f", f_ref, r["f"]),
                          ("udot_s", ud, r["udot_s"])):
            err[key] = max(err[key], float(np.abs(a - b).max() / np.abs(a).max()))
    return {"points": points, "M_rel": err["M"], "f_rel": err["f"],
            "udot_s_rel": err["udot_s"], "seconds": time.perf_counter() - t0,
            "agrees": all(v <= TOL for v in err.values())}


def child_aris(n: int, repeat: int) -> None:
    import casadi as ca

    from aris_ctrl.mechanics import kane
    from aris_ctrl.mechanics.plant import build_plant

    model = _model(n)
    base = _rss_mb()
    # where the build's time goes: Kane's equations (the part SymPy's figure measures) and
    # the construction of the CasADi Functions (sorting, CSE of the right-hand side)
    spent = {"kane": 0.0, "functions": 0.0}

    def timed(fn, key):
        def wrapper(*a, **kw):
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                spent[key] += time.perf_counter() - t0
        return wrapper

    kane.KaneSystem.equations = timed(kane.KaneSystem.equations, "kane")
    ca.Function.__init__ = timed(ca.Function.__init__, "functions")
    runs, parts = [], []
    peak = None
    for _ in range(max(1, repeat)):
        spent.update(kane=0.0, functions=0.0)
        t0 = time.perf_counter()
        build_plant(model)
        runs.append(time.perf_counter() - t0)
        parts.append(dict(spent))
        if peak is None:
            peak = _rss_mb()
    order = sorted(range(len(runs)), key=runs.__getitem__)
    mid = order[len(runs) // 2]
    _emit(stage="built", n=n, seconds=runs[mid], runs=runs,
          kane_equations_s=parts[mid]["kane"], functions_s=parts[mid]["functions"],
          peak_rss_mb=peak, baseline_rss_mb=base)


# --------------------------------------------------------------------------- parent
def _vm_hwm_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _run_child(args: list[str], stage_caps: dict, script=None) -> dict:
    """Run ``script`` (this file by default) as a child; collect its JSON lines, each stage
    within its own time cap (s); a stage past its cap is killed and reported unfinished."""
    proc = subprocess.Popen([sys.executable, str(script or __file__), *args],
                            stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            cwd=ROOT)
    lines: queue.Queue = queue.Queue()

    def reader():
        for line in proc.stdout:
            lines.put(line)
        lines.put(None)

    threading.Thread(target=reader, daemon=True).start()
    out: dict = {}
    t_start = time.perf_counter()
    for stage, cap in stage_caps.items():
        deadline = time.perf_counter() + cap
        got = False
        while True:
            left = deadline - time.perf_counter()
            if left <= 0:
                break
            try:
                line = lines.get(timeout=min(left, 5.0))
            except queue.Empty:
                continue
            if line is None:
                break
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            out[rec["stage"]] = rec
            if rec["stage"] == stage:
                got = True
                break
        if not got:
            if proc.poll() is None:  # still working: the cap is reached
                hwm = _vm_hwm_mb(proc.pid)
                os.killpg(proc.pid, signal.SIGKILL)
                out[stage] = {"stage": stage, "finished": False, "cap_s": cap,
                              "elapsed_s": time.perf_counter() - t_start,
                              "peak_rss_mb": hwm}
            else:
                out[stage] = {"stage": stage, "finished": False, "error":
                              proc.stderr.read()[-2000:]}
            break
    proc.wait()
    return out


def run(sizes=SIZES, cap: float = 600.0, points: int = 3, repeat: int = 5,
        out_path: Path | None = None, seed: int = 0, verbose: bool = True,
        lambdify_sizes=(1, 2)) -> dict:
    results = {"machine": machine_line(), "cap_s": cap, "tolerance": TOL, "sizes": {}}
    out_path = Path(out_path or default_out())
    for n in sizes:
        rec: dict = {"n_act": n, "n_q": 6 * n}
        if verbose:
            print(f"[{n} actuator(s)] aris-ctrl ...", flush=True)
        rec["aris"] = _run_child(["--child", "aris", str(n), "--repeat", str(repeat)],
                                 {"built": max(cap, 300.0)}).get("built")
        if verbose:
            print(f"[{n} actuator(s)] sympy (cap {cap:.0f} s) ...", flush=True)
        lam = n in lambdify_sizes
        caps = {"derived": cap, "agreement": cap, **({"lambdified": cap} if lam else {})}
        got = _run_child(["--child", "sympy", str(n), "--points", str(points), "--seed",
                          str(seed)] + (["--lambdify"] if lam else []), caps)
        rec["sympy"] = got.get("derived")
        rec["agreement"] = got.get("agreement")
        rec["lambdify"] = got.get("lambdified")
        results["sizes"][str(n)] = rec
        out_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = out_path.with_name(out_path.name + ".tmp")
        tmp.write_text(json.dumps(results, indent=1))
        tmp.replace(out_path)  # partial results survive an interrupted run
        if verbose:
            print(table(results), flush=True)
    return results


def machine_line() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import importlib.metadata as md

    vers = []
    for pkg in ("sympy", "casadi", "numpy"):
        try:
            vers.append(f"{pkg} {md.version(pkg)}")
        except md.PackageNotFoundError:
            pass
    mem = ""
    try:
        kb = int(Path("/proc/meminfo").read_text().split()[1])
        mem = f", {kb / 2**20:.0f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    load = ""
    try:
        load = f", load average {os.getloadavg()[0]:.1f} at start"
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} cores{mem}; {platform.system()} {platform.release()}; "
            f"Python {platform.python_version()}, {', '.join(vers)}{load}")


def _fmt_s(v) -> str:
    return "—" if v is None else (f"{v:.3g} s" if v >= 0.01 else f"{v * 1e3:.3g} ms")


def table(results: dict) -> str:
    """Markdown tables of the comparison."""
    rows = ["| actuators | coordinates | aris-ctrl build (Kane's equations) | aris-ctrl peak RSS "
            "| SymPy derivation | SymPy peak RSS | SymPy / aris-ctrl build "
            "(/ Kane's equations) | agreement: M, f, u̇_s (max rel. error) |",
            "|---:|---:|---:|---:|---:|---:|---:|---|"]
    cap = results.get("cap_s", 600)
    lam_rows = []
    for n, rec in results["sizes"].items():
        a, s, g = rec.get("aris") or {}, rec.get("sympy") or {}, rec.get("agreement")
        a_t, a_k = a.get("seconds"), a.get("kane_equations_s")
        a_m = a.get("peak_rss_mb")
        if s.get("finished", True) and "seconds" in s:
            s_t = _fmt_s(s["seconds"])
            ratio = f"{s['seconds'] / a_t:.0f}×" if a_t else "—"
            if a_k:
                ratio += f" ({s['seconds'] / a_k:.0f}×)"
        else:
            s_t = (f"not finished in {cap / 60:.0f} min" if cap >= 60 else
                   f"not finished in {cap:.0f} s")
            ratio = f"> {cap / a_t:.0f}×" if a_t else "—"
            if a_k:
                ratio += f" (> {cap / a_k:.0f}×)"
        s_m = s.get("peak_rss_mb")
        s_m = "—" if s_m is None else (f"{s_m:.0f} MB" + ("" if s.get("finished", True)
                                                          else " (at the cap)"))
        if g and g.get("finished", True) and "M_rel" in g:
            agr = (f"{g['M_rel']:.1e}, {g['f_rel']:.1e}, {g['udot_s_rel']:.1e} at "
                   f"{g['points']} states — {'agrees' if g['agrees'] else 'DISAGREES'}")
        elif g:
            agr = "check not finished"
        else:
            agr = "—"
        build = _fmt_s(a_t) + (f" ({_fmt_s(a_k)})" if a_k else "")
        rows.append(f"| {n} | {rec['n_q']} | {build} | "
                    f"{'—' if a_m is None else f'{a_m:.0f} MB'} | {s_t} | {s_m} | {ratio} | "
                    f"{agr} |")
        lam = rec.get("lambdify")
        if lam is not None:
            lt = (_fmt_s(lam["seconds"]) if lam.get("finished", True) and "seconds" in lam
                  else f"not finished in {cap / 60:.0f} min")
            lam_rows.append(f"| {n} | {lt} | {_fmt_s(a_t)} |")
    out = "\n".join(rows)
    if lam_rows:
        out += ("\n\nTo numeric code (SymPy: `lambdify(..., cse=True)` of M and f, after the "
                "derivation; aris-ctrl's build already ends in CasADi Functions):\n\n"
                "| actuators | SymPy lambdify | aris-ctrl build |\n|---:|---:|---:|\n"
                + "\n".join(lam_rows))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--cap", type=float, default=600.0, help="SymPy time cap per size, s")
    ap.add_argument("--points", type=int, default=3, help="random states for agreement")
    ap.add_argument("--repeat", type=int, default=5, help="aris-ctrl builds (median)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--lambdify-sizes", type=int, nargs="*", default=[1, 2],
                    help="sizes at which to also time SymPy's lambdify (cse) of M and f")
    ap.add_argument("--lambdify", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--child", nargs=2, metavar=("KIND", "N"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        kind, n = a.child[0], int(a.child[1])
        if kind == "sympy":
            child_sympy(n, a.points, a.seed, a.lambdify)
        else:
            child_aris(n, a.repeat)
        return 0
    res = run(a.sizes, a.cap, a.points, a.repeat, a.out, a.seed,
              lambdify_sizes=tuple(a.lambdify_sizes))
    print(f"\nwritten {a.out or default_out()}")
    bad = [n for n, r in res["sizes"].items()
           if r.get("agreement") and r["agreement"].get("agrees") is False]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
