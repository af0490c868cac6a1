"""``aris-design design | validate | report``: the main job and its checks.

``design DESIGN.toml`` builds (or loads from the cache) the nonlinear model, synthesises the
controller, validates it in closed loop on the nonlinear plant, and writes the gain files
(``designs/out/NAME.{npz,mat,json}``) and a report folder (``designs/out/NAME_report/``:
PNG plots, ``summary.md``, ``merits.json``).  Exit 1 when the validation or the ISS
requirement check fails, 2 on a bad design file.  ``validate`` runs the same job into a
temporary folder and only reports; ``report`` rewrites the report of an earlier run from
its gain file's JSON.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from . import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, error, interrupt
from .checks import (
    STATOR_HELP,
    input_file,
    output_folder,
    stator_record_file,
    writable_folder_problem,
)
from .progress import Progress

__all__ = ["register"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "design", help="the main job: synthesise, validate on the nonlinear plant, write gains",
        description=__doc__.split("\n\n")[1])
    p.add_argument("design", metavar="DESIGN.toml", type=_design_file,
                   help="design file (e.g. designs/hinf_default.toml)")
    p.add_argument("--out", default=None, type=output_folder,
                   help="gain-file folder (default: designs/out beside the design file)")
    p.add_argument("--report", default=None, type=output_folder,
                   help="report folder (default: OUT/NAME_report)")
    p.add_argument("--no-validate", action="store_true",
                   help="skip the nonlinear closed-loop validation")
    p.add_argument("--no-robustness", action="store_true", help=_NO_ROBUSTNESS)
    _common(p)
    p.set_defaults(func=run_design_cmd)

    v = subparsers.add_parser(
        "validate", help="run a design and its nonlinear validation without writing files",
        description="Synthesise and validate DESIGN.toml on the nonlinear plant into a "
                    "temporary folder; print the figures of merit; exit 1 when a check fails.")
    v.add_argument("design", metavar="DESIGN.toml", type=_design_file)
    v.add_argument("--stator", metavar="FILE", default=None, type=stator_record_file,
                   help=STATOR_HELP)
    v.add_argument("--no-robustness", action="store_true", help=_NO_ROBUSTNESS)
    v.add_argument("--quiet", action="store_true", help="no progress messages")
    v.set_defaults(func=run_validate_cmd)

    r = subparsers.add_parser(
        "report", help="rewrite a design's report from its gain file (NAME.json)",
        description="Write summary.md and merits.json for an earlier design from the "
                    "provenance stored in its gain file NAME.json.")
    r.add_argument("gains", metavar="NAME.json", type=input_file((".json",), "gain file"))
    r.add_argument("--out", required=True, type=output_folder, help="report folder")
    r.add_argument("--force", action="store_true", help="overwrite an existing folder")
    r.set_defaults(func=run_report_cmd)


_design_file = input_file((".toml",), "design file")
_NO_ROBUSTNESS = ("skip the robust analysis (nominal disk and loop-at-a-time margins, the "
                  "uncertainty set's vertices and samples, μ: the design file's [robustness]) "
                  "and its requirements")


def _bad_argument(name: str, problem: str) -> int:
    error(f"argument {name}: {problem}")
    return EXIT_BAD_INPUT


def _common(p):
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument("--quiet", action="store_true", help="no progress messages")


def _job(design, out_dir, force, validate, quiet, stator=None, robustness=None):
    """run_design with the model from the cache; a numerical failure becomes an ArisError
    (exit 1, no traceback)."""
    from ..errors import ArisError

    try:
        return _run_job(design, out_dir, force, validate, quiet, stator, robustness)
    except RuntimeError as exc:  # CasADi integrator or solver failures
        last = str(exc).strip().splitlines()[-1]
        raise ArisError(f"{design}: the design job failed numerically: {last}") from exc


def _run_job(design, out_dir, force, validate, quiet, stator=None, robustness=None):
    from ..design.job import run_design
    from ..design.robust_analysis import analysis_steps
    from ..design.spec import design_model, load_design
    from ..design.stator_record import with_stator_record
    from ..mechanics.plant_cache import load_or_build

    spec = with_stator_record(load_design(design), stator)
    do_val = spec.validation.enabled if validate is None else validate
    n_val = (2 + 6 * len(spec.validation.frequencies_hz)) if do_val else 0
    rs = spec.robustness
    do_rob = rs.enabled if robustness is None else robustness
    n_rob = analysis_steps(spec, rs.samples, rs.vertices, rs.mu, rs.continuous,
                           rs.nonlinear and do_val) if do_rob else 0
    prog = Progress(quiet, 2 + n_val + n_rob)
    t0 = time.perf_counter()

    def advance(label):
        prog.step(label if label.startswith("robustness: ") else
                  f"nonlinear validation: {label}")
        prog.done()
    try:
        prog.step("model: build or load from cache")
        model = design_model(spec)
        plant = load_or_build(model)
        prog.done()
        prog.step("synthesis" + (", then the robust analysis" if do_rob else "")
                  + (", then the nonlinear validation" if do_val else ""))
        rep = run_design(spec, out_dir, force=force, validate=validate, plant=plant,
                         progress=advance, robustness=robustness)
        prog.step("synthesis and gain files")
        prog.done()
    finally:
        prog.close()
    rep.times["model_cache"] = plant.info.get("cache_status", "")
    rep.times["wall"] = time.perf_counter() - t0
    return rep


def _num(v):
    return "—" if v is None else f"{v:.5g}"


def _print_merits(merits: dict) -> None:
    from ..report.report import failed_checks, ncf_line

    print(f"design {merits['name']} ({merits['method']}): γ claimed "
          f"{_num(merits.get('gamma_claimed'))}, closed-loop {merits.get('norm_type')}-norm "
          f"achieved {_num(merits.get('norm'))}")
    ncf = ncf_line(merits)
    if ncf:
        print(ncf)
    lin = merits["transmissibility_linear_db"]
    print("transmissibility, linear (sampled) dB:  " + "  ".join(
        f"{f:g} Hz: " + "/".join(f"{v:.0f}" for v in row)
        for f, row in zip(lin["freqs_hz"], lin["discrete"], strict=True)))
    req = merits.get("requirement")
    if req:
        print(f"ISS requirement: worst band margin {req['worst_margin_db']:.1f} dB "
              f"({'met' if req['passed'] else 'MISSED'})")
    rob = merits.get("robustness")
    if rob:
        m = rob["members"]
        n_failed = sum(not r["passed"] for r in rob["requirements"])
        print(f"robustness ({m['total']} members: nominal, {m['vertices']} vertices, "
              f"{m['samples']} samples{', μ' if rob.get('mu') else ''}): "
              + ("every requirement met" if not n_failed else
                 f"{n_failed} of {len(rob['requirements'])} requirements FAILED"))
    for f in failed_checks(merits):
        print(f"FAILED: {f}")


def run_design_cmd(args) -> int:
    from ..design.job import output_paths
    from ..io.gains import GainFileExistsError
    from ..report.report import ReportExistsError, failed_checks, write_report

    out = Path(args.out) if args.out else None
    try:
        from ..design.spec import load_design

        spec = load_design(args.design)
        out = out or spec.path.parent / "out"
        report_dir = Path(args.report) if args.report else out / f"{spec.name}_report"
        # every output checked before the model is built (not after a minute of work)
        for name, folder in (("--out", out), ("--report", report_dir.parent)):
            problem = writable_folder_problem(folder)
            if problem:
                return _bad_argument(name, f"{problem} (expected a folder that can be "
                                           "created and written)")
        targets = output_paths(out, spec.name)
        existing = [str(t) for t in targets if t.exists()]
        if existing and not args.force:
            more = f" (and {len(existing) - 1} more of its outputs)" if len(existing) > 1 \
                else ""
            return _bad_argument("--out", f"{existing[0]} exists{more} (use --force to "
                                          "overwrite)")
        if report_dir.exists() and not args.force:
            raise ReportExistsError(f"{report_dir} exists (use --force to overwrite)")
        interrupt.expect(*targets, report_dir)
        rep = _job(args.design, out, args.force, False if args.no_validate else None,
                   args.quiet, robustness=False if args.no_robustness else None)
        write_report(rep, report_dir, force=args.force)
    except (GainFileExistsError, ReportExistsError) as exc:
        error(str(exc))
        return EXIT_BAD_INPUT
    merits = rep.figures_of_merit()
    _print_merits(merits)
    for f in rep.files:
        print(f"wrote {f}")
    print(f"wrote {report_dir}/summary.md")
    print(f"model {rep.times.get('model_cache')}; wall {rep.times['wall']:.1f} s")
    return EXIT_FAILED if failed_checks(merits) else EXIT_OK


def run_validate_cmd(args) -> int:
    from ..report.report import failed_checks

    with tempfile.TemporaryDirectory() as tmp:
        rep = _job(args.design, tmp, True, True, args.quiet, stator=args.stator,
                   robustness=False if args.no_robustness else None)
    merits = rep.figures_of_merit()
    _print_merits(merits)
    return EXIT_FAILED if failed_checks(merits) else EXIT_OK


def run_report_cmd(args) -> int:
    from ..report.report import ReportExistsError, write_provenance_report

    path = Path(args.gains)
    try:
        prov = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        error(f"{path}: not a readable gain file ({exc})")
        return EXIT_BAD_INPUT
    prov = prov.get("provenance", prov)
    if not isinstance(prov, dict) or "transmissibility_linear_db" not in prov:
        error(f"argument NAME.json: {path}: not a gain file of aris-design design (no "
              "provenance)")
        return EXIT_BAD_INPUT
    try:
        out = write_provenance_report(prov, path, args.out, force=args.force)
    except ReportExistsError as exc:
        error(str(exc))
        return EXIT_BAD_INPUT
    print(f"wrote {out}/summary.md")
    return EXIT_OK
