"""``aris-design paper``: reproduce the reference's figures (PNG + CSV each)."""

from __future__ import annotations

from . import EXIT_BAD_INPUT, EXIT_OK, add_model_option, error
from .checks import one_of, output_folder

#: The figures ``paper`` can make (checked before any model is built).
FIGURES = [f"fig{k}" for k in range(1, 10)]

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "paper", help="reproduce the reference's figures 1-9 (PNG + CSV each)",
        description="Reproduce figures of NASA/TM-2004-213552 with the nonlinear, truth and "
                    "linear models. Each figure writes NAME.png and NAME.csv; the CSV's "
                    "header lines give the figures of merit beside the reference's values. "
                    "With no names, every available figure.")
    p.add_argument("figures", nargs="*", metavar="FIG", type=one_of(FIGURES, "figure"),
                   help="fig1 … fig9 (default: all)")
    p.add_argument("--out", required=True, type=output_folder, help="output folder")
    add_model_option(p)
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..paper import run_figures

    try:
        results = run_figures(args.figures, args.out, model_path=args.model, force=args.force)
    except FileExistsError as exc:
        error(str(exc))
        return EXIT_BAD_INPUT
    for r in results:
        print(f"{r.name}: {r.png}  {r.csv}")
        for line in r.lines():
            print(f"  {line}")
    return EXIT_OK
