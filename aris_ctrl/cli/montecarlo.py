"""``aris-design montecarlo``: a Monte-Carlo campaign of the nonlinear closed loop on Dask.

``montecarlo DESIGN.toml --samples N`` runs N samples of the design's ``[uncertainty]``
(each: sine dwells at the design file's frequencies and the broadband ISS-like run, on the
perturbed nonlinear plant with the design's gain file) on a local Dask cluster (one worker
process per core) or, with ``--scheduler tcp://HOST:PORT``, on an existing one.  Every
finished sample is written at once to OUT/samples/ (Parquet); Ctrl-C or SIGTERM keeps them
and ``--resume`` runs only the missing ones.  At the end OUT/summary.md, summary.json and
OUT/plots/ hold the per-metric worst case, percentiles and pass fractions, the failed
samples with the command that re-runs each alone (``--only INDEX``), and the plots.

Exit codes: 0 every sample met every requirement, 1 some sample failed (diverged or missed a
requirement) or was lost, 2 bad input (design or gain file, arguments, an unreachable
scheduler, OUT holding another campaign), 130 (143) interrupted by SIGINT (SIGTERM).
"""

from __future__ import annotations

import argparse
import shlex
import signal
import warnings
from pathlib import Path

from . import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, error, warn
from .checks import STATOR_HELP, stator_record_file

__all__ = ["register"]


def _indices(text: str) -> list[int]:
    try:
        out = [int(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected sample indices like 3 or 3,7, got {text!r}"
                                         ) from None
    if not out or any(i < 0 for i in out):
        raise argparse.ArgumentTypeError(f"expected non-negative sample indices, got {text!r}")
    return out


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "montecarlo", help="Monte-Carlo campaign of the nonlinear closed loop (Dask)",
        description=__doc__.split("\n\n")[1])
    p.add_argument("design", metavar="DESIGN.toml", help="design file with an [uncertainty] "
                   "table (defaults apply without one)")
    p.add_argument("--samples", type=_positive, metavar="N", help="number of samples "
                   "(indices 0 … N−1)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="results folder (default: designs/out/NAME_montecarlo beside the "
                        "design file; with --only: nothing written unless given)")
    p.add_argument("--seed", type=int, default=1, help="campaign seed: parameter sequence, "
                   "noise and disturbance (default 1)")
    p.add_argument("--gains", metavar="FILE", default=None,
                   help="gain file (default: designs/out/NAME.npz beside the design file)")
    eng = p.add_mutually_exclusive_group()
    eng.add_argument("--workers", type=_positive, metavar="K", default=None,
                     help="local Dask cluster of K worker processes (default: one per core)")
    eng.add_argument("--scheduler", metavar="ADDRESS", default=None,
                     help="an existing Dask scheduler, e.g. tcp://HOST:8786")
    eng.add_argument("--serial", action="store_true",
                     help="run in this process, without Dask")
    p.add_argument("--resume", action="store_true",
                   help="continue the campaign in DIR: run only the samples not on disk")
    p.add_argument("--only", type=_indices, metavar="INDEX", default=None,
                   help="run just these samples (e.g. 17 or 3,17) in this process and print "
                        "their records")
    p.add_argument("--stator", metavar="FILE", default=None, type=stator_record_file,
                   help=STATOR_HELP)
    p.add_argument("--no-plots", action="store_true", help="write no plots")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)


_SIGNALLED = {"term": False}


def _on_sigterm(signum, frame):
    _SIGNALLED["term"] = True
    raise KeyboardInterrupt  # finished samples are on disk; run_campaign stops the rest


def run(args) -> int:
    from ..design.montecarlo import CampaignWarning, run_campaign, summary_text, write_summary
    from ..design.spec import load_design

    if args.only is None and args.samples is None:
        error("montecarlo: --samples N is required (or --only INDEX)")
        return EXIT_BAD_INPUT
    spec = load_design(args.design)
    out = Path(args.out) if args.out else (
        None if args.only is not None else spec.path.parent / "out" / f"{spec.name}_montecarlo")
    _SIGNALLED["term"] = False
    old = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", CampaignWarning)
            res = run_campaign(args.design, args.samples, out, seed=args.seed,
                               gains=args.gains, workers=args.workers,
                               scheduler=args.scheduler, resume=args.resume,
                               serial=args.serial, only=args.only, progress=not args.quiet,
                               stator=args.stator)
    finally:
        signal.signal(signal.SIGTERM, old)
    for w in caught:
        if issubclass(w.category, CampaignWarning):
            warn(str(w.message))
    if res.interrupted:
        kept = "" if out is None else (f"; {len(res.ran) + len(res.skipped)} finished "
                                       f"samples are in {out}")
        cmd = ["aris-design", "montecarlo", args.design, "--samples", str(args.samples),
               "--out", str(out), "--seed", str(args.seed), "--resume"]
        if args.gains:
            cmd[3:3] = ["--gains", args.gains]
        if args.stator:
            cmd += ["--stator", str(args.stator)]
        error(f"interrupted{kept}; continue with: {shlex.join(cmd)}")
        return 143 if _SIGNALLED["term"] else 130
    if args.only is not None:
        for rec in res.records:
            _print_record(rec)
        if out is not None:
            print(f"wrote {len(res.records)} sample(s) to {out}/samples")
        return EXIT_OK if all(r["status"] == "ok" for r in res.records) else EXIT_FAILED
    print(f"{res.engine}: ran {len(res.ran)} sample(s), {len(res.skipped)} already on disk, "
          f"wall {res.wall_s:.1f} s")
    for i, why in sorted(res.lost.items()):
        print(f"sample {i} lost ({why}): --resume re-runs it")
    s = write_summary(out, plots=not args.no_plots)
    print(summary_text(s, max_failed=20), end="")
    print(f"wrote {out}/summary.md")
    for p in s.get("plots", []):
        print(f"wrote {p}")
    failed = s["failed"] or res.lost or s["missing"]
    return EXIT_FAILED if failed else EXIT_OK


def _print_record(rec: dict) -> None:
    print(f"sample {rec['index']} (seed {rec['seed']}): {rec['status']}"
          + (f" — {rec['error']}" if rec["error"] else "") + f", wall {rec['wall_s']:.1f} s")
    print("  θ: " + ", ".join(f"{k[2:]} = {v:.5g}" for k, v in rec.items()
                              if k.startswith("p_")))
    keys = ("worst_band_margin_db", "max_gap_ft", "max_force_lbf", "min_transmission",
            "full_extension_events")
    print("  " + ", ".join(f"{k} = {rec[k]:.5g}" for k in keys))
    T = {k[5:]: v for k, v in rec.items() if k.startswith("T_db_")}
    print("  transmissibility dB: " + ", ".join(f"{k} {v:.1f}" for k, v in T.items()))
