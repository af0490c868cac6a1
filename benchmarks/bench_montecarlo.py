"""Benchmark of Monte-Carlo campaigns (not a test): samples per minute on a LocalCluster of
1 and 2 workers, and the per-sample cost split.

Each sample is ``hinf_default`` with a broadband run of ``--duration`` s (default 100) and
sine dwells at ``--frequencies`` (default 100 Hz only: the design's full set adds minutes of
low-frequency dwells per sample), under the design's default ``[uncertainty]``
(``--model perturbed``: payload and umbilicals vary) or with the model data fixed (``--model
nominal``).  Either way every sample runs the design model's plant — loaded from the model
cache and compiled (or its C loaded) once per worker — at the sample's physical parameters
(the plant's ``phys`` input).  The loop delay is kept at 0–1 extra
samples (the design's sampled loop is unstable beyond ~1.2).

Figures: campaign wall time (cluster start, per-worker set-up, samples), samples per minute
over that wall, scaling efficiency ``rate(K) / (K · rate(1))``, and the mean per-sample split:
worker set-up (model load, paid once per worker), model (perturbed plant, linearization,
controller), integration (dwells + broadband), metrics.

Run: ``python benchmarks/bench_montecarlo.py [--duration 100] [--samples-per-worker 2]
[--model perturbed|nominal] [--workers 1 2] [--out benchmarks/RESULTS_montecarlo.md]``.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import tempfile
import time
from pathlib import Path

from aris_ctrl.design import montecarlo as mc
from aris_ctrl.design.job import run_design
from aris_ctrl.design.spec import design_model, designs_dir, load_design
from aris_ctrl.mechanics.plant_cache import load_or_build

ROOT = Path(__file__).resolve().parents[1]


def make_design(work: Path, duration: float, freqs, model: str) -> tuple[Path, Path]:
    text = (designs_dir() / "hinf_default.toml").read_text()
    text = text.replace('model = "../models/', f'model = "{ROOT}/models/')
    text = re.sub(r"(?m)^frequencies_hz = .*$",
                  f"frequencies_hz = [{', '.join(repr(float(f)) for f in freqs)}]", text)
    text = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {float(duration)!r}", text)
    text += "\n[uncertainty]\ndelay_samples = [0.0, 1.0]\n"
    if model == "nominal":
        text += ("payload_mass = [1.0, 1.0]\npayload_inertia = [1.0, 1.0]\n"
                 "umbilical_stiffness = [1.0, 1.0]\numbilical_damping = [1.0, 1.0]\n")
    design = work / "bench_mc.toml"
    design.write_text(text)
    spec = load_design(design)
    plant = load_or_build(design_model(spec))
    rep = run_design(design, out_dir=work / "out", validate=False, plant=plant, force=True,
                     robustness=False)
    return design, rep.files[0]


def campaign(design, gains, workers: int, samples: int, out: Path) -> dict:
    t0 = time.perf_counter()
    res = mc.run_campaign(design, samples, out, gains=gains, seed=1, workers=workers,
                          progress=False)
    wall = time.perf_counter() - t0
    recs = res.records
    ok = [r for r in recs if r["status"] == "ok"] or recs

    def mean(k):  # per-sample costs: over the samples that ran through
        return statistics.fmean(r[k] for r in ok)
    return {"workers": workers, "samples": len(recs), "failed": len(res.failed),
            "wall_s": wall, "per_minute": 60.0 * len(recs) / wall,
            "setup_s": sum(r["t_worker_setup_s"] for r in recs) / max(workers, 1),
            "model_s": mean("t_model_s"), "integration_s": mean("t_integration_s"),
            "metrics_s": mean("t_metrics_s"), "sample_wall_s": mean("wall_s"),
            "compiled": all(r["compiled"] for r in recs),
            "broadband_s": mean("broadband_s"),
            "per_simulated_s": mean("t_integration_s") / mean("broadband_s")}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--frequencies", type=float, nargs="+", default=[100.0])
    ap.add_argument("--samples-per-worker", type=int, default=2)
    ap.add_argument("--model", choices=("perturbed", "nominal"), default="perturbed")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--out", default=None, help="append the table to this Markdown file")
    a = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="aris-bench-mc-"))
    design, gains = make_design(work, a.duration, a.frequencies, a.model)
    rows = []
    for k in a.workers:
        r = campaign(design, gains, k, k * a.samples_per_worker, work / f"w{k}")
        rows.append(r)
        print(r, flush=True)
    base = rows[0]["per_minute"] / rows[0]["workers"]
    load = os.getloadavg()
    lines = [f"### Monte-Carlo campaigns: {a.duration:g}-s broadband samples, dwells at "
             f"{', '.join(f'{f:g}' for f in a.frequencies)} Hz, model {a.model} "
             f"({time.strftime('%Y-%m-%d')}, {os.cpu_count()} cores, load average "
             f"{load[0]:.1f} at the end)", "",
             "Per-sample costs are means over the samples that ran through (a diverged sample "
             "stops early); integration includes the dwells.", "",
             "| workers | samples | failed | campaign wall, s | samples/min | efficiency | "
             "worker set-up, s | model, s | integration, s | metrics, s | sample wall, s | "
             "integration per broadband s | compiled plant |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        eff = r["per_minute"] / (r["workers"] * base)
        lines.append(f"| {r['workers']} | {r['samples']} | {r['failed']} | {r['wall_s']:.1f} | "
                     f"{r['per_minute']:.2f} | {eff:.2f} | {r['setup_s']:.2f} | "
                     f"{r['model_s']:.2f} | {r['integration_s']:.1f} | "
                     f"{r['metrics_s']:.3f} | {r['sample_wall_s']:.1f} | "
                     f"{r['per_simulated_s']:.2f} | {r['compiled']} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        with open(a.out, "a") as fh:
            fh.write("\n" + text)


if __name__ == "__main__":
    main()
