"""``aris-design robustness DESIGN.toml``: margins, the sampled uncertainty set and μ.

Runs the robust analysis (:mod:`aris_ctrl.design.robustness`,
:mod:`aris_ctrl.design.margins`) on the
design's gain file (``OUT/NAME.json``; the design is synthesised first when there is none)
and writes ``OUT/NAME_robustness/`` (``summary.md``, ``robustness.json``,
``disk_margin.png``, ``mu.png``, ``transmissibility.png``).  Exit 1 when a requirement of
issue 13 fails (each is printed), 2 on a bad design file.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from . import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, error
from .progress import Progress

__all__ = ["register", "run", "analyse"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "robustness", help="disk margins, the uncertainty set sampled, μ; exit 1 on a "
                           "failed requirement",
        description=__doc__.split("\n\n")[1])
    p.add_argument("design", metavar="DESIGN.toml")
    p.add_argument("--samples", type=int, default=None,
                   help="quasi-random samples (default: the design file's [uncertainty] "
                        "samples)")
    p.add_argument("--no-vertices", action="store_true",
                   help="skip the corners of the box")
    p.add_argument("--mu-points", type=int, default=40,
                   help="frequencies of the μ analysis (default 40, plus ω = 0)")
    p.add_argument("--margin-points", type=int, default=300,
                   help="frequencies of the nominal disk margins (default 300)")
    p.add_argument("--gains", default=None, help="gain file (default OUT/NAME.json)")
    p.add_argument("--out", default=None,
                   help="folder for the results (default OUT/NAME_robustness, OUT = "
                        "designs/out beside the design file)")
    p.add_argument("--force", action="store_true", help="overwrite an existing folder")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=run)


class _Progress:
    """``progress(label, step)`` for :func:`analyse` on :class:`~aris_ctrl.cli.progress.
    Progress` (a bar on a terminal, one line per finished step in a log)."""

    def __init__(self, quiet, total):
        self.progress = Progress(quiet, total)

    def __call__(self, label, step=1):
        self.progress.step(label)
        self.progress.done(step)

    def close(self):
        self.progress.close()


def analyse(spec, Kd, *, n_samples=None, vertices=True, mu_points=40, margin_points=300,
            progress=None, plant=None) -> dict:
    """The whole analysis of one design (``Kd``: the sampled physical controller).

    Returns a dict with ``margins`` (``sampled``, ``continuous``: :func:`margins.loop_margins`),
    ``sampled`` (:class:`robustness.SampledRobustness`), ``mu`` (:func:`robustness.mu_analysis`),
    ``requirements``, ``passive_db`` (open-loop transmissibility on the dense grid), ``times_s``.
    """
    from ..analysis.linearize import linearize
    from ..design import margins as mg
    from ..design import robustness as R
    from ..design.spec import design_model, design_plant
    from ..design.uncertainty import UncertaintySet
    from ..mechanics.plant_cache import load_or_build

    def step(label):
        if progress is not None:
            progress(label)
    times = {}
    t0 = time.perf_counter()
    model = design_model(spec)
    plant = load_or_build(model) if plant is None else plant
    k = np.concatenate([lk.stiffness for lk in model.linkages])
    c = np.concatenate([lk.damping for lk in model.linkages])
    G = linearize(plant, stiffness=k, damping=c, dist_point=(0.0, 0.0, 0.0))
    dp = design_plant(spec, G, model)
    if spec.discretization != "tustin":
        from ..design import synthesis as syn
        from ..design.methods import method_options

        res = syn.synthesize(dp, spec.method, **method_options(spec.method, spec.synthesis))
        Kc = dp.to_physical(res.controller)
    else:
        Kc = R.continuous_from_tustin(Kd)
    Kd = type(Kd)(Kd.A, Kd.B, Kd.C, Kd.D, Kd.dt, inputs=list(dp.measurement_names),
                  outputs=list(dp.command_names))
    Ga = dp.analysis_plant()
    Gu = R.loop_plant(Ga, dp)
    step("model and linearization")
    times["model"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    nyq = 0.5 / float(Kd.dt)
    margins = {"sampled": mg.loop_margins(Gu, Kd, n=margin_points)}
    step("nominal margins, sampled loop")
    margins["continuous"] = mg.loop_margins(Gu, Kc, n=margin_points, f_max=nyq)
    step("nominal margins, continuous loop")
    times["nominal_margins"] = time.perf_counter() - t1
    uset = UncertaintySet.from_spec(spec, model)
    from ..mechanics.plant_cache import model_key

    sampled = R.sampled_analysis(spec, dp, Kc, Kd, model=model, uset=uset,
                                 n_samples=n_samples, vertices=vertices,
                                 plants={model_key(model): plant}, progress=step)
    times["sampled"] = sampled.times_s["total"]
    t2 = time.perf_counter()
    lft = R.parametric_lft(dp, Kc, model, uset)
    f_mu = np.r_[0.0, mg.frequency_grid(None, mu_points, 1e-4, nyq)]
    mu = R.mu_analysis(lft, f_mu)
    step("μ")
    times["mu"] = time.perf_counter() - t2
    passive = R.close_loop(Ga, type(Kd)(np.zeros((0, 0)), np.zeros((0, Kd.ninputs)),
                                        np.zeros((Kd.noutputs, 0)),
                                        np.zeros((Kd.noutputs, Kd.ninputs))), dp)
    H = np.asarray(passive.frequency_response(2 * np.pi * sampled.freqs_hz).complex)
    passive_db = 20 * np.log10(np.abs(np.stack([H[i, i] for i in range(6)], axis=1)))
    reqs = R.check_requirements(margins["sampled"], sampled, mu)
    times["total"] = time.perf_counter() - t0
    return {"spec": spec, "margins": margins, "sampled": sampled, "mu": mu,
            "requirements": reqs, "passive_db": passive_db, "uncertainty": uset.to_dict(),
            "times_s": times}


def _jsonable(v):
    from ..files import jsonable

    return jsonable(v)


def _plots(res: dict, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..conventions import AXES

    name = res["spec"].name
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for loop, ls in (("sampled", "-"), ("continuous", "--")):
        c = res["margins"][loop]["curves"]
        ax.semilogx(c["freqs_hz"], c["input_alpha"], ls, color="C0",
                    label=f"input (coil commands), {loop}")
        ax.semilogx(c["output_freqs_hz"], c["output_alpha"], ls, color="C1",
                    label=f"output (measurements), {loop}")
    ax.axhline(0.5, color="C0", ls=":", lw=1)
    ax.axhline(0.3, color="C1", ls=":", lw=1)
    ax.set_ylim(0, 2.05)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("balanced disk margin α")
    ax.set_title(f"{name}: multiloop disk margin (control.disk_margins)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "disk_margin.png", dpi=110)
    plt.close(fig)

    mu = res["mu"]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    f = np.asarray(mu["freqs_hz"])
    f_plot = np.where(f > 0, f, f[1] / 3 if len(f) > 1 else 1e-5)
    ax.semilogx(f_plot, mu["mu_rs"], "o-", ms=3, label="robust stability μ (upper bound)")
    ax.semilogx(f_plot, mu["mu_rp"], "s-", ms=3, label="robust performance μ (requirement "
                                                       "weight)")
    ax.axhline(1.0, color="k", lw=1)
    ax.set_xlabel("frequency (Hz; the first point is ω = 0)")
    ax.set_ylabel("μ")
    ax.set_title(f"{name}: μ over the parametric uncertainty (slycot ab13md)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "mu.png", dpi=110)
    plt.close(fig)

    S = res["sampled"]
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), sharex=True)
    for j, (ax, a) in enumerate(zip(axes.ravel(), AXES, strict=True)):
        ax.fill_between(S.freqs_hz, S.envelope_db["min"][:, j], S.envelope_db["max"][:, j],
                        color="C0", alpha=0.25, lw=0, label="envelope over the set")
        ax.semilogx(S.freqs_hz, S.envelope_db["nominal"][:, j], color="C0", lw=1.5,
                    label="nominal (sampled loop)")
        ax.semilogx(S.freqs_hz, res["passive_db"][:, j], color="0.4", lw=1, ls="--",
                    label="open loop (passive)")
        for fz, lim in ((0.1, -20), (10.0, -60)):
            ax.plot([fz], [lim], "v", color="C3")
        ax.axhline(6, color="C3", ls=":", lw=1)
        ax.set_title(a)
        ax.set_ylim(-120, 20)
        ax.grid(True, which="both", alpha=0.3)
        if j % 3 == 0:
            ax.set_ylabel("transmissibility (dB)")
        if j >= 3:
            ax.set_xlabel("frequency (Hz)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{name}: stator → flotor acceleration over {len(S.records)} members")
    fig.tight_layout()
    fig.savefig(out / "transmissibility.png", dpi=110)
    plt.close(fig)
    return ["disk_margin.png", "mu.png", "transmissibility.png"]


def _fmt(v, nd=3):
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int | float):
        return "—" if not math.isfinite(v) else f"{v:.{nd}g}"
    return str(v)


def summary_markdown(res: dict, pngs=()) -> str:
    """The robustness summary as Markdown."""
    from ..design.margins import alpha_to_gain_db, alpha_to_phase_deg

    spec, mgs, S, mu = res["spec"], res["margins"], res["sampled"], res["mu"]
    L = [f"# Robustness: {spec.name}", "",
         "Loop convention u = K y; L_in = −K G (coil commands), L_out = −G K (measurements). "
         "Disk margins: `control.disk_margins`, balanced (skew 0); gain/phase margins: "
         "`control.stability_margins`, loop at a time (others closed).", "",
         "## Nominal margins", "",
         "| loop | α input | at (Hz) | α output | at (Hz) | worst gain margin (coil) | "
         "worst phase margin (coil) | S-based α (min σ(I+L_in)) |",
         "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for loop in ("sampled", "continuous"):
        m = mgs[loop]
        wl = m["worst_loop"]
        a = m["input"]["alpha"]
        L.append(f"| {loop} | {_fmt(a)} (±{_fmt(alpha_to_gain_db(a), 2)} dB"
                 f", ±{_fmt(alpha_to_phase_deg(a), 2)}°) | "
                 f"{_fmt(m['input']['frequency_hz'])} | {_fmt(m['output']['alpha'])} | "
                 f"{_fmt(m['output']['frequency_hz'])} | {_fmt(wl['gain_margin_db'])} dB "
                 f"({wl['gain_channel']}) | {_fmt(wl['phase_margin_deg'])}° "
                 f"({wl['phase_channel']}) | {_fmt(m['s_based_input']['s_based_alpha'])} |")
    L += ["", "Loop at a time, sampled loop:", "",
          "| coil | disk α | gain margin (dB) | at (Hz) | phase margin (°) | at (Hz) |",
          "|---|---:|---:|---:|---:|---:|"]
    for lm in mgs["sampled"]["loops"]:
        L.append(f"| {lm['channel']} | {_fmt(lm['disk_alpha'])} | {_fmt(lm['gain_margin_db'])}"
                 f" | {_fmt(lm['gain_margin_frequency_hz'])} | {_fmt(lm['phase_margin_deg'])} "
                 f"| {_fmt(lm['phase_margin_frequency_hz'])} |")
    L += ["", f"## Sampled uncertainty set ({len(S.records)} members: nominal, "
          f"{sum(r['kind'] == 'vertex' for r in S.records)} vertices, "
          f"{sum(r['kind'] == 'sample' for r in S.records)} samples)", "",
          "| metric | worst | member | axis |", "|---|---:|---|---|"]
    for w in S.worst.values():
        L.append(f"| {w['label']} | {_fmt(w['value'], 4)} | {w['kind']} {w['index']} | "
                 f"{w.get('axis', '')} |")
    L += ["", "Parameter vectors of the worst cases:", ""]
    names = list(S.names)
    L.append("| metric | " + " | ".join(names) + " |")
    L.append("|---|" + "---:|" * len(names))
    for key, w in S.worst.items():
        L.append(f"| {key} | " + " | ".join(_fmt(w["theta"][n], 3) for n in names) + " |")
    L += ["", "## μ (structured singular value, upper bound, slycot ab13md; continuous loop)",
          "",
          f"Real parameters pulled out as an LFT: {', '.join(p['name'] for p in mu['parameters'])}"
          f" ({len(mu['blocks'])} real scalars: each component its own δ, a superset of the "
          "box).", "",
          f"- robust stability: peak μ = {_fmt(mu['rs_peak'], 4)} at {_fmt(mu['rs_peak_hz'])} Hz "
          f"→ guaranteed stable for the box scaled by {_fmt(mu['rs_margin'], 4)}",
          f"- robust performance (requirement weight): peak μ = {_fmt(mu['rp_peak'], 4)} at "
          f"{_fmt(mu['rp_peak_hz'])} Hz", "",
          "## Requirements", "", "| requirement | value | limit | at | passed |",
          "|---|---:|---:|---|---|"]
    for r in res["requirements"]:
        L.append(f"| {r['where']}: {r['description']} | {_fmt(r['value'], 4)} | "
                 f"{_fmt(r['limit'])} | {r['at'] or ''} | "
                 f"{'yes' if r['passed'] else '**no**'} |")
    L += ["", "## Times (s)", "", "```", json.dumps(_jsonable(res["times_s"]), indent=1), "```",
          ""]
    L += [f"![{p}]({p})" for p in pngs] + [""]
    return "\n".join(L)


def to_json(res: dict) -> dict:
    mu = {k: v for k, v in res["mu"].items()}
    return _jsonable({"design": res["spec"].name, "margins": res["margins"],
                      "sampled": res["sampled"].summary(), "mu": mu,
                      "requirements": res["requirements"], "uncertainty": res["uncertainty"],
                      "times_s": res["times_s"]})


def write(res: dict, out: Path, force: bool = False) -> Path:
    """Write the folder whole (a temporary folder renamed into place)."""
    out = Path(out)
    if out.exists() and not force:
        raise FileExistsError(f"{out} exists (use --force to overwrite)")
    from ..files import atomic_dir

    with atomic_dir(out) as tmp:
        pngs = _plots(res, tmp)
        (tmp / "robustness.json").write_text(json.dumps(to_json(res), indent=1))
        (tmp / "summary.md").write_text(summary_markdown(res, pngs))
    return out


def run(args) -> int:
    from ..design.job import run_design
    from ..design.spec import load_design
    from ..io.gains import read_gain_file

    spec = load_design(args.design)
    out_dir = spec.path.parent / "out"
    gains = Path(args.gains) if args.gains else out_dir / f"{spec.name}.json"
    target = Path(args.out) if args.out else out_dir / f"{spec.name}_robustness"
    if target.exists() and not args.force:
        error(f"{target} exists (use --force to overwrite)")
        return EXIT_BAD_INPUT
    if not gains.exists():
        if not args.quiet:
            print(f"no gain file {gains}: designing first", file=sys.stderr)
        run_design(spec.path, gains.parent, force=False, validate=False)
    Kd, _prov = read_gain_file(gains)
    from ..design.uncertainty import UncertaintySet

    n = spec.uncertainty.samples if args.samples is None else args.samples
    nv = 0 if args.no_vertices else len(UncertaintySet.from_spec(spec).vertices())
    prog = _Progress(args.quiet, 5 + nv + n)
    try:
        res = analyse(spec, Kd, n_samples=n, vertices=not args.no_vertices,
                      mu_points=args.mu_points, margin_points=args.margin_points,
                      progress=prog)
    finally:
        prog.close()
    write(res, target, force=args.force)
    failed = [r for r in res["requirements"] if not r["passed"]]
    for r in res["requirements"]:
        at = f" at {r['at']}" if r["at"] else ""
        print(f"{'ok    ' if r['passed'] else 'FAILED'} {r['where']}: {r['description']} "
              f"{_fmt(r['value'], 4)} (limit {_fmt(r['limit'])}){at}")
    print(f"wrote {target}/summary.md ({res['times_s']['total']:.0f} s)")
    return EXIT_FAILED if failed else EXIT_OK
