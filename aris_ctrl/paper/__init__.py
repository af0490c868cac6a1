"""Reproductions of the reference's figures 1–9 (NASA/TM-2004-213552).

Each figure is a function registered with :func:`figure` in one of the modules listed in
:data:`FIGURE_MODULES`; it receives a :class:`PaperContext` (which builds each model variant
once and shares simulation runs between figures) and an output folder, writes ``NAME.png``
and ``NAME.csv`` (whose ``#`` header lines give the figures of merit beside the reference's
values) and returns a :class:`FigureResult`.

The reference's test input (§5): a force of 1 lbf along F1 (fixed in the flotor), applied at
the point 0.5 ft along F1, F2 and F3 from the flotor's mass centre; constant, or a sinusoid
of angular frequency 0.2 rad/s.
"""

from __future__ import annotations

import csv
import importlib
import shutil
import tempfile
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..analysis.simulate import Signal
from ..errors import ArisError
from ..mechanics.plant import ArisPlant, TruthModel, build_plant, build_truth
from ..model.data import Model
from ..model.reader import load_model

__all__ = ["FIGURE_MODULES", "REGISTRY", "FigureResult", "PaperContext", "figure",
           "run_figures", "test_input", "write_csv", "TEST_POINT"]

#: Modules that register figures (imported on demand, in this order).
FIGURE_MODULES = ["aris_ctrl.paper.truth", "aris_ctrl.paper.linear",
                  "aris_ctrl.paper.configuration"]

#: name → (title, function)
REGISTRY: dict[str, tuple[str, Callable]] = {}

#: Point of application of the reference's test force, relative to the mass centre, F axes.
TEST_POINT = (0.5, 0.5, 0.5)


def test_input(kind: str = "constant") -> dict:
    """The reference's test force along F1: ``"constant"`` 1 lbf or ``"sine"`` 1 lbf at
    0.2 rad/s (apply at :data:`TEST_POINT` — the simulator's default point)."""
    if kind == "constant":
        return {"fd_x": Signal.constant(1.0)}
    if kind == "sine":
        return {"fd_x": Signal.sine(1.0, 0.2)}
    raise ValueError(f"unknown test input {kind!r}")


test_input.__test__ = False  # not a pytest test


@dataclass
class FigureResult:
    """What a figure produced.

    Attributes
    ----------
    name : str
    png, csv : Path
    merits : dict
        Figure-of-merit name → value (ours).
    reference : dict
        Figure-of-merit name → what the reference says (text).
    """

    name: str
    png: Path
    csv: Path
    merits: dict
    reference: dict = field(default_factory=dict)

    def lines(self) -> list[str]:
        out = []
        for k, v in self.merits.items():
            ref = self.reference.get(k)
            val = f"{v:.6g}" if isinstance(v, float) else str(v)
            out.append(f"{k} = {val}" + (f"   (reference: {ref})" if ref else ""))
        return out


def figure(name: str, title: str):
    """Register ``func(ctx, out_dir) -> FigureResult`` as figure ``name``."""

    def deco(func):
        REGISTRY[name] = (title, func)
        return func

    return deco


class PaperContext:
    """Builds each model variant once and keeps simulation runs shared between figures.

    Parameters
    ----------
    model_path : path, optional
        Model file; the embedded nominal model by default.
    """

    def __init__(self, model_path=None):
        self.model_path = model_path
        self._models: dict = {}
        self._plants: dict = {}
        self._truth: TruthModel | None = None
        self.runs: dict = {}  # free-form cache of simulation results shared between figures

    def model(self, variant: str = "low", reduced_mass: bool = False) -> Model:
        """The model file at a stiffness variant, without umbilicals (as the reference)."""
        key = (variant, reduced_mass)
        if key not in self._models:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # DCM repairs are reported by `info`
                m = load_model(self.model_path, variant=variant, reduced_mass=reduced_mass)
            self._models[key] = m.without_umbilicals()  # the reference's models have none
        return self._models[key]

    def plant(self, variant: str = "low", reduced_mass: bool = False) -> ArisPlant:
        """The nonlinear plant; the stiffness enters as a parameter, so the variants share
        one build per mass model."""
        if reduced_mass not in self._plants:
            self._plants[reduced_mass] = build_plant(self.model(variant, reduced_mass))
        return self._plants[reduced_mass]

    def stiffness(self, variant: str) -> np.ndarray:
        return np.concatenate([lk.stiffness for lk in self.model(variant).linkages])

    def truth(self) -> TruthModel:
        if self._truth is None:
            self._truth = build_truth(self.model())
        return self._truth

    def cached(self, key, make: Callable):
        """``self.runs[key]``, computed by ``make()`` the first time."""
        if key not in self.runs:
            self.runs[key] = make()
        return self.runs[key]


def write_csv(path, merits: dict, reference: dict, columns: dict) -> Path:
    """CSV with ``# name = value (reference: …)`` header lines, then the columns."""
    path = Path(path)
    with path.open("w", newline="") as fh:
        for k, v in merits.items():
            ref = reference.get(k)
            val = f"{v:.9g}" if isinstance(v, float) else str(v)
            fh.write(f"# {k} = {val}" + (f"  (reference: {ref})" if ref else "") + "\n")
        w = csv.writer(fh)
        w.writerow(columns)
        n = max(len(np.atleast_1d(c)) for c in columns.values())
        cols = [np.resize(np.asarray(c, float), n) if len(np.atleast_1d(c)) == n
                else np.pad(np.asarray(c, float), (0, n - len(c)), constant_values=np.nan)
                for c in columns.values()]
        for row in zip(*cols, strict=True):
            w.writerow(["" if not np.isfinite(v) else f"{v:.12g}" for v in row])
    return path


def _load_registry():
    for mod in FIGURE_MODULES:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise


def available() -> list[str]:
    """Registered figure names, in numeric order."""
    _load_registry()
    return sorted(REGISTRY, key=lambda n: (len(n), n))


def run_figures(names, out_dir, model_path=None, force: bool = False,
                ctx: PaperContext | None = None) -> list[FigureResult]:
    """Produce the named figures in ``out_dir``.

    Every file is first written to a temporary folder beside ``out_dir`` and moved in only
    when all the figures succeeded, so a failed run leaves nothing half-written; an existing
    file is not replaced unless ``force``.
    """
    _load_registry()
    names = list(names) or available()
    unknown = [n for n in names if n not in REGISTRY]
    if unknown:
        raise ArisError(f"unknown figure(s) {', '.join(unknown)}; available: "
                        f"{', '.join(available())}")
    out_dir = Path(out_dir)
    clashes = [out_dir / f"{n}.{ext}" for n in names for ext in ("png", "csv")
               if (out_dir / f"{n}.{ext}").exists()]
    if clashes and not force:
        raise FileExistsError(f"{clashes[0]} exists (use --force to overwrite)")
    out_dir.mkdir(parents=True, exist_ok=True)
    ctx = ctx or PaperContext(model_path)
    results = []
    with tempfile.TemporaryDirectory(dir=out_dir, prefix=".paper-") as tmp:
        tmp = Path(tmp)
        for n in names:
            results.append(REGISTRY[n][1](ctx, tmp))
        for r in results:
            for attr in ("png", "csv"):
                src = getattr(r, attr)
                dst = out_dir / src.name
                shutil.move(str(src), str(dst))
                setattr(r, attr, dst)
    return results
