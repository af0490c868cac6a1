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

from . import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, error, interrupt
from .checks import STATOR_HELP, input_file, integer, output_folder, stator_record_file
from .progress import Progress

__all__ = ["register", "run", "analyse"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "robustness", help="disk margins, the uncertainty set sampled, μ; exit 1 on a "
                           "failed requirement",
        description=__doc__.split("\n\n")[1])
    p.add_argument("design", metavar="DESIGN.toml", type=input_file((".toml",), "design file"))
    p.add_argument("--samples", type=integer(0, 100000), default=None,
                   help="quasi-random samples (default: the design file's [uncertainty] "
                        "samples)")
    p.add_argument("--no-vertices", action="store_true",
                   help="skip the corners of the box")
    p.add_argument("--mu-points", type=integer(2, 5000), default=40,
                   help="frequencies of the μ analysis (default 40, plus ω = 0)")
    p.add_argument("--margin-points", type=integer(10, 20000), default=300,
                   help="frequencies of the nominal disk margins (default 300)")
    p.add_argument("--gains", default=None, type=input_file((".json", ".npz", ".mat"),
                                                            "gain file"),
                   help="gain file (default OUT/NAME.json)")
    p.add_argument("--stator", metavar="FILE", default=None, type=stator_record_file,
                   help=STATOR_HELP + "; implies --nonlinear")
    p.add_argument("--nonlinear", action="store_true",
                   help="also run the broadband run on the nonlinear plant at the worst "
                        "member (worst transmissibility at 0.1 Hz) and check the ISS "
                        "requirement, the rattle space and the coil force there")
    p.add_argument("--out", default=None, type=output_folder,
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
            progress=None, plant=None, nonlinear=False) -> dict:
    """The whole analysis of one design from its sampled physical controller ``Kd`` (a gain
    file's): :func:`aris_ctrl.design.robust_analysis.design_loop`, then
    :func:`~aris_ctrl.design.robust_analysis.robustness_analysis` (its dict, with the loop's
    ``model``, ``plant``, ``dp``, ``Kc``, ``Kd`` added)."""
    from ..design.robust_analysis import design_loop, robustness_analysis

    t0 = time.perf_counter()
    loop = design_loop(spec, Kd, plant)
    t_model = time.perf_counter() - t0
    res = robustness_analysis(spec, loop["dp"], loop["Kc"], loop["Kd"], model=loop["model"],
                              plant=loop["plant"], n_samples=n_samples, vertices=vertices,
                              mu_points=mu_points, margin_points=margin_points,
                              nonlinear=nonlinear, progress=progress)
    res["times_s"]["model"] = t_model
    res["times_s"]["total"] += t_model
    return {**res, **loop}


def _jsonable(v):
    from ..files import jsonable

    return jsonable(v)


def _plots(res: dict, out: Path) -> list[str]:
    """The pictures (:mod:`aris_ctrl.report.robustness`, as the design report draws them)."""
    from ..report import robustness as RB

    name, S = res["spec"].name, res["sampled"]
    RB.plot_disk_margins(res["margins"], name, path=out / "disk_margin.png")
    pngs = ["disk_margin.png"]
    if res["mu"] is not None:
        RB.plot_mu(res["mu"], name, path=out / "mu.png")
        pngs.append("mu.png")
    lin = {"freqs_hz": list(res["spec"].validation.frequencies_hz)}
    curves = RB.dense_transmissibility(res["dp"], res["Kd"], extra_hz=lin["freqs_hz"])
    lin["discrete"] = [curves["closed_db"][list(curves["freqs_hz"]).index(f)]
                       for f in lin["freqs_hz"]]
    RB.plot_transmissibility_dense(
        curves, f"{name} over {len(S.records)} members", linear_db=lin,
        envelope={"freqs_hz": S.freqs_hz, "min": S.envelope_db["min"],
                  "max": S.envelope_db["max"]}, path=out / "transmissibility.png")
    return pngs + ["transmissibility.png"]


def _fmt(v, nd=3):
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int | float):
        return "—" if not math.isfinite(v) else f"{v:.{nd}g}"
    return str(v)


def summary_markdown(res: dict, pngs=()) -> str:
    """The robustness summary as Markdown (the tables of
    :func:`aris_ctrl.report.robustness.robustness_markdown`, and the nonlinear run at the
    worst member when it ran)."""
    from ..design.job import robustness_summary
    from ..report.robustness import robustness_markdown

    L = [f"# Robustness: {res['spec'].name}", ""]
    L += robustness_markdown(robustness_summary(res))
    L += ["## Times (s)", "", "```", json.dumps(_jsonable(res["times_s"]), indent=1), "```",
          ""]
    L += [f"![{p}]({p})" for p in pngs] + [""]
    return "\n".join(L)


def to_json(res: dict) -> dict:
    mu = None if res["mu"] is None else dict(res["mu"])
    return _jsonable({"design": res["spec"].name, "margins": res["margins"],
                      "sampled": res["sampled"].summary(), "mu": mu,
                      "nonlinear": res.get("nonlinear"),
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
    from ..design.stator_record import with_stator_record
    from ..io.gains import read_gain_file

    spec = with_stator_record(load_design(args.design), args.stator)
    nonlinear = args.nonlinear or args.stator is not None
    out_dir = spec.path.parent / "out"
    gains = Path(args.gains) if args.gains else out_dir / f"{spec.name}.json"
    target = Path(args.out) if args.out else out_dir / f"{spec.name}_robustness"
    if target.exists() and not args.force:
        error(f"{target} exists (use --force to overwrite)")
        return EXIT_BAD_INPUT
    interrupt.expect(target)
    if not gains.exists():
        if not args.quiet:
            print(f"no gain file {gains}: designing first", file=sys.stderr)
        run_design(spec.path, gains.parent, force=False, validate=False, robustness=False)
    try:
        Kd, _prov = read_gain_file(gains)
    except (OSError, ValueError, KeyError) as exc:
        name = "--gains" if args.gains else "DESIGN.toml"
        error(f"argument {name}: {gains}: not a readable gain file ({exc})")
        return EXIT_BAD_INPUT
    from ..design.robust_analysis import analysis_steps

    n = spec.uncertainty.samples if args.samples is None else args.samples
    prog = _Progress(args.quiet, analysis_steps(spec, n, not args.no_vertices,
                                                nonlinear=nonlinear))
    try:
        res = analyse(spec, Kd, n_samples=n, vertices=not args.no_vertices,
                      mu_points=args.mu_points, margin_points=args.margin_points,
                      progress=prog, nonlinear=nonlinear)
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
