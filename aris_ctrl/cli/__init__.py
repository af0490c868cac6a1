"""``aris-design``: the toolbox's command line.

Subcommands live in modules of this package, one module each, listed in :data:`SUBCOMMANDS`.
To add one, write ``aris_ctrl/cli/NAME.py`` with

.. code-block:: python

    from aris_ctrl.cli import EXIT_OK, add_model_arguments, model_from_args

    def register(subparsers):
        p = subparsers.add_parser("NAME", help="one line", description="a paragraph")
        add_model_arguments(p)          # MODEL, --variant, --stiffness, --reduced-mass
        p.set_defaults(func=run)

    def run(args) -> int:
        model = model_from_args(args)
        ...
        return EXIT_OK                  # or EXIT_FAILED when a check fails

and append ``"NAME"`` to :data:`SUBCOMMANDS`.  ``run`` returns an exit code (``None`` counts
as 0).  It need not catch the toolbox's errors: :func:`main` turns an
:class:`~aris_ctrl.errors.ArisError` into ``aris-design: error: <message>`` on stderr and
exit code 2 (bad input: :data:`BAD_INPUT_ERRORS`) or 1 (anything else, a failed check),
without a traceback.

Exit codes: 0 ok, 1 a check failed, 2 bad input (bad arguments or a bad model/design file).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
import warnings

from .. import __version__
from ..errors import ArisError, DesignFileError, ModelFileError, SingularConfigurationError

__all__ = [
    "SUBCOMMANDS",
    "EXIT_OK",
    "EXIT_FAILED",
    "EXIT_BAD_INPUT",
    "BAD_INPUT_ERRORS",
    "build_parser",
    "main",
    "add_model_arguments",
    "add_model_option",
    "model_path",
    "model_from_args",
    "stiffness_value",
    "error",
    "warn",
]

#: Modules of ``aris_ctrl.cli`` that provide a subcommand, in the order ``--help`` lists them.
SUBCOMMANDS = ["info", "paper", "linearize", "modes", "pose", "rattle_space", "design",
               "robustness", "montecarlo"]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2

#: Toolbox errors that mean the user's input was bad (exit code 2); other ArisErrors exit 1.
BAD_INPUT_ERRORS: tuple[type[BaseException], ...] = (ModelFileError, DesignFileError,
                                                    SingularConfigurationError)

PROG = "aris-design"

#: Deprecation messages of this run, printed after its output (or its error) by :func:`main`.
_DEPRECATED: list[str] = []


def error(message: str) -> None:
    """Print ``aris-design: error: message`` to stderr."""
    print(f"{PROG}: error: {message}", file=sys.stderr)


def warn(message: str) -> None:
    """Print ``aris-design: warning: message`` to stderr."""
    print(f"{PROG}: warning: {message}", file=sys.stderr)


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line on stderr,
    ``aris-design SUBCOMMAND: error: argument --NAME: what was expected (see … --help)``,
    and exit code 2."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message} (see '{self.prog} --help')", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every module of :data:`SUBCOMMANDS` registered."""
    parser = OneLineParser(
        prog=PROG,
        description="Kane's-method models and controller design for NASA's Active Rack "
                    "Isolation System (ARIS).",
        epilog="Exit codes: 0 ok, 1 a check failed, 2 bad input. "
               f"Run '{PROG} COMMAND --help' for a command's options.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands",
                                       parser_class=OneLineParser)
    subparsers.required = True
    for name in SUBCOMMANDS:
        module = importlib.import_module(f"{__name__}.{name}")
        module.register(subparsers)
    return parser


def stiffness_value(text: str):
    """argparse type: a joint stiffness, one number or 6 comma-separated numbers (lbf·ft/rad)."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number or 6 comma-separated numbers (lbf·ft/rad), got {text!r}"
        ) from None
    if len(values) not in (1, 6):
        raise argparse.ArgumentTypeError(
            f"expected 1 or 6 values (one per joint), got {len(values)} in {text!r}")
    if any(not math.isfinite(v) or v < 0 for v in values):
        raise argparse.ArgumentTypeError(
            f"expected finite, non-negative stiffness, got {text!r}")
    return values[0] if len(values) == 1 else values


def add_model_option(parser: argparse.ArgumentParser, positional: bool = False) -> None:
    """``--model FILE``: every subcommand names its model file this way.

    ``positional``: also accept the old spelling, a positional ``MODEL`` (``info``, ``pose``
    and ``rattle-space`` took one), with a deprecation message (:func:`model_path`)."""
    parser.add_argument("--model", metavar="FILE", default=None,
                        help="model file (TOML); default: the embedded nominal model")
    if positional:
        parser.add_argument("model_positional", nargs="?", default=None, metavar="MODEL",
                            help="deprecated spelling of --model FILE")


def model_path(args):
    """The model file of ``args`` (:func:`add_model_option`): ``--model``, or the deprecated
    positional ``MODEL`` (with a warning on stderr); None for the embedded nominal model."""
    old = getattr(args, "model_positional", None)
    if old is None:
        return args.model
    if args.model is not None:
        raise ModelFileError(old, None, "MODEL", "one model file: give --model FILE only")
    _DEPRECATED.append(f"the positional MODEL is deprecated: use --model {old}")
    return old


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--model`` (and the deprecated positional ``MODEL``), ``--variant``,
    ``--stiffness`` and ``--reduced-mass`` to ``parser``."""
    add_model_option(parser, positional=True)
    parser.add_argument("--variant", metavar="NAME", default=None,
                        help="apply the file's stiffness variant [variants.NAME] "
                             "(the nominal file has 'low' and 'moderate')")
    parser.add_argument("--stiffness", metavar="VALUE", type=stiffness_value, default=None,
                        help="joint stiffness override, lbf·ft/rad: one value for every joint "
                             "or 6 comma-separated per-joint values (applied after --variant)")
    parser.add_argument("--reduced-mass", action="store_true",
                        help="set the arm and pushrod masses and inertias to zero (ref. §8)")


def model_from_args(args):
    """Load the model named by :func:`add_model_arguments`' options.

    Model-file repairs (``ModelFileWarning``) are printed to stderr as
    ``aris-design: warning: …``; errors propagate to :func:`main`.
    """
    from ..errors import ModelFileWarning
    from ..model.reader import load_model

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ModelFileWarning)
        model = load_model(model_path(args), variant=args.variant, stiffness=args.stiffness,
                           reduced_mass=args.reduced_mass)
    for w in caught:
        if issubclass(w.category, ModelFileWarning):
            warn(str(w.message))
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return model


def _exit_code(exc: ArisError) -> int:
    code = getattr(exc, "exit_code", None)
    if isinstance(code, int):
        return code
    return EXIT_BAD_INPUT if isinstance(exc, BAD_INPUT_ERRORS) else EXIT_FAILED


def main(argv=None) -> int:
    """Run ``aris-design`` with ``argv`` (default ``sys.argv[1:]``); return the exit code.

    Never raises for a user's error: argparse errors, ``--help`` and ``--version`` return
    their exit codes instead of raising ``SystemExit``, and toolbox errors are printed.
    """
    _DEPRECATED.clear()
    try:
        return _run(argv)
    finally:
        for message in _DEPRECATED:
            warn(message)


def _run(argv) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error (argparse prints it)
        return exc.code if isinstance(exc.code, int) else (EXIT_OK if exc.code is None
                                                           else EXIT_BAD_INPUT)
    from . import interrupt

    with interrupt.handled_signals():
        try:
            code = args.func(args)
        except KeyboardInterrupt:
            return _interrupted()
        except ArisError as exc:
            if interrupt.received():  # a signal inside compiled code, reported as a failure
                return _interrupted()
            error(str(exc))
            return _exit_code(exc)
        except BrokenPipeError:  # e.g. `aris-design info --json | head`: stop quietly
            try:
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            except (OSError, ValueError, AttributeError):
                pass
            return EXIT_OK
        except Exception:
            if interrupt.received():
                return _interrupted()
            raise
    if interrupt.received():  # a signal some library swallowed (a bare ``except:``)
        return _interrupted()
    return EXIT_OK if code is None else int(code)


def _interrupted() -> int:
    """Report an interrupt (what was kept) and return 130 (SIGINT) or 143 (SIGTERM)."""
    import signal

    from . import interrupt

    signum = interrupt.received() or signal.SIGINT
    error(f"interrupted by {signal.Signals(signum).name}; {interrupt.kept_message()}")
    return interrupt.exit_code(signum)
