"""Linear models to MATLAB/Octave ``.mat`` and NumPy ``.npz`` files, and back.

A file holds

=========================  ==========================================================
``A, B, C, D``             the state-space matrices (double)
``state_names``            names, cell arrays of strings in ``.mat`` (column cells),
``input_names``            string arrays in ``.npz``
``output_names``
``state_units`` …          the unit of every state, input and output (same layout)
``x0, w0``                 the operating point: state and inputs
``stiffness, damping``     joint stiffness lbf·ft/rad and damping lbf·ft·s/rad (6n each)
``dist_point``             where the direct force acts, ft from the mass centre, F axes
``dist_frame``             ``'flotor'`` or ``'stator'`` (axes of fd_*, td_*)
``coordinates``            ``'pose'`` or ``'joint'`` (see :mod:`aris_ctrl.analysis.linearize`)
``units``                  the unit system (``.mat``: a struct; ``.npz``: ``units_<quantity>``)
``model_name, model_file``
``model_sha256``           SHA-256 of the model file's bytes
``reduced_mass``           1 for the reduced-mass model (§8)
``toolbox``, ``toolbox_version``, ``created``
=========================  ==========================================================

With ``SOURCE_DATE_EPOCH`` set, the same model gives the same bytes (``created`` from it,
``model_file`` without the folder; :mod:`aris_ctrl.io.reproducible`).
The file is written whole or not at all: to a temporary file in the target folder, then
moved into place; an existing file is replaced only with ``force=True``.
``aris_ctrl/matlab/aris_load.m`` builds an ``ss`` object with the names in MATLAB or Octave.
"""

from __future__ import annotations

import os
from pathlib import Path

import control as ct
import numpy as np

from .. import __version__
from ..analysis.linearize import OperatingPoint, signal_units
from ..errors import ArisError
from ..files import atomic_path
from ..model.data import INTERNAL_UNITS, Model
from .reproducible import created_stamp, stable_path, write_mat, write_npz

__all__ = ["FORMATS", "save_linear_model", "load_linear_model", "matlab_dir"]

#: File suffixes :func:`save_linear_model` writes.
FORMATS = (".mat", ".npz")

_NAME_KEYS = ("state_names", "input_names", "output_names",
              "state_units", "input_units", "output_units")


def matlab_dir() -> Path:
    """The folder holding ``aris_load.m`` (add it to the MATLAB/Octave path)."""
    return Path(__file__).resolve().parents[1] / "matlab"


def _contents(sys: ct.StateSpace, model: Model, op: OperatingPoint, coordinates: str) -> dict:
    n_act = model.n_actuators
    if sys.ninputs != len(op.w) or sys.nstates != len(op.x):
        raise ValueError("the operating point does not fit the model's states and inputs")
    P = op.split(n_act)
    states, inputs, outputs = (list(v) for v in (sys.state_labels, sys.input_labels,
                                                 sys.output_labels))
    return {
        "A": np.asarray(sys.A, float), "B": np.asarray(sys.B, float),
        "C": np.asarray(sys.C, float), "D": np.asarray(sys.D, float),
        "state_names": states, "input_names": inputs, "output_names": outputs,
        "state_units": list(signal_units(states)), "input_units": list(signal_units(inputs)),
        "output_units": list(signal_units(outputs)),
        "x0": np.asarray(op.x, float), "w0": np.asarray(op.w, float),
        "stiffness": np.asarray(P["stiffness"], float),
        "damping": np.asarray(P["damping"], float),
        "dist_point": np.asarray(P["dist_point"], float), "dist_frame": P["dist_frame"],
        "coordinates": coordinates,
        "units": dict(INTERNAL_UNITS),
        "model_name": model.name, "model_file": stable_path(model.path),
        "model_sha256": model.sha256,
        "reduced_mass": int(model.is_reduced_mass()),
        "toolbox": "aris-ctrl", "toolbox_version": __version__,
        "created": created_stamp(),
    }


def _write_mat(fh, data: dict) -> None:
    out = {}
    for k, v in data.items():
        if k in _NAME_KEYS:
            cell = np.empty((len(v), 1), dtype=object)  # column cell array of char
            for i, s in enumerate(v):
                cell[i, 0] = s
            out[k] = cell
        elif isinstance(v, np.ndarray) and v.ndim == 1:
            out[k] = v.reshape(-1, 1)  # column vectors, as MATLAB users expect
        else:
            out[k] = v
    write_mat(fh, out, format="5", do_compression=True, oned_as="column")


def _write_npz(fh, data: dict) -> None:
    out = {}
    for k, v in data.items():
        if k in _NAME_KEYS:
            out[k] = np.array(v, dtype=str)
        elif k == "units":
            for q, u in v.items():
                out[f"units_{q}"] = np.array(u)
        else:
            out[k] = np.asarray(v)
    write_npz(fh, out, compress=True)


def save_linear_model(path, sys: ct.StateSpace, model: Model, op: OperatingPoint, *,
                      coordinates: str = "pose", force: bool = False) -> Path:
    """Write ``sys`` (from :func:`aris_ctrl.analysis.linearize.linearize`) to ``path``.

    Parameters
    ----------
    path : path
        ``.mat`` (MATLAB 5, readable by MATLAB and GNU Octave) or ``.npz``.
    sys : control.StateSpace
    model : params.Model
        The model the plant was built from (name, file SHA-256, mass variant).
    op : OperatingPoint
        Where ``sys`` was linearized (:func:`aris_ctrl.analysis.linearize.operating_point`).
    coordinates : {"pose", "joint"}
        The state set ``sys`` uses.
    force : bool
        Replace an existing file.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ArisError
        For an unknown suffix.
    FileExistsError
        When ``path`` exists and ``force`` is false.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ArisError(f"{path}: unknown format {path.suffix!r}; use one of "
                        f"{', '.join(FORMATS)}")
    if path.exists() and not force:
        raise FileExistsError(f"{path} exists (use --force to overwrite)")
    data = _contents(sys, model, op, coordinates)
    with atomic_path(path, overwrite=force) as tmp, tmp.open("wb") as fh:
        (_write_mat if suffix == ".mat" else _write_npz)(fh, data)
        fh.flush()
        os.fsync(fh.fileno())
    return path


def _text(v) -> str:
    a = np.asarray(v)
    return str(a.ravel()[0]) if a.size else ""


def load_linear_model(path) -> tuple[ct.StateSpace, dict]:
    """Read a file written by :func:`save_linear_model`.

    Returns
    -------
    sys : control.StateSpace
        With the file's state, input and output names.
    info : dict
        Everything else in the file (operating point, units, model SHA-256, …).
    """
    path = Path(path)
    if path.suffix.lower() == ".mat":
        from scipy.io import loadmat

        raw = loadmat(path, simplify_cells=True)
        raw = {k: v for k, v in raw.items() if not k.startswith("__")}
    elif path.suffix.lower() == ".npz":
        with np.load(path, allow_pickle=False) as z:
            raw = {k: z[k] for k in z.files}
        raw["units"] = {k[6:]: _text(raw.pop(k)) for k in list(raw) if k.startswith("units_")}
    else:
        raise ArisError(f"{path}: unknown format {path.suffix!r}")
    info = {}
    for k, v in raw.items():
        if k in _NAME_KEYS:
            info[k] = [str(s) for s in np.atleast_1d(v)]
        elif k in ("A", "B", "C", "D", "units"):
            info[k] = v
        elif isinstance(v, str) or (isinstance(v, np.ndarray) and v.dtype.kind in "US"):
            info[k] = _text(v)
        else:
            info[k] = np.asarray(v, float).ravel() if np.size(v) != 1 else float(
                np.asarray(v).ravel()[0])
    mats = [np.atleast_2d(np.asarray(info.pop(k), float)) for k in ("A", "B", "C", "D")]
    n, m, p = len(info["state_names"]), len(info["input_names"]), len(info["output_names"])
    A, B, C, D = (M.reshape(shape) for M, shape in zip(mats, ((n, n), (n, m), (p, n), (p, m)),
                                                      strict=True))
    sys = ct.ss(A, B, C, D, states=info["state_names"], inputs=info["input_names"],
                outputs=info["output_names"], name=f"aris_{path.stem}")
    return sys, info
