"""Gain files: a discrete controller with its provenance, written whole.

A gain file ``designs/out/NAME.{npz,mat,json}`` holds the discrete controller
``x[k+1] = A x[k] + B y[k]``, ``u[k] = C x[k] + D y[k]`` with ``y`` the physical
measurements (accelerometer heads ft/s², F axes; coil gaps ft) and ``u`` the coil current
commands (A), its sample time, the signal names, and the provenance: the model and design
files' SHA-256, the toolbox's and libraries' versions, the method, γ (claimed and achieved;
``gamma_optimal``: the optimum the method found — sb10ad's bisection bound, the LMI's γ* —
or null for the H2 family) and the stability margins.  The three files are written whole
(temporary file, then rename) and never overwrite existing ones unless ``force=True``.
With ``SOURCE_DATE_EPOCH`` set the bytes depend on the design, the model and the versions only
(:mod:`aris_ctrl.io.reproducible`).  Beside them the job writes the generalized plant it
synthesised on, ``NAME_plant.{npz,mat}`` (:meth:`DesignPlant.export
<aris_ctrl.design.plant.DesignPlant.export>`), for a second implementation to check.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path

import control as ct
import numpy as np

from ..errors import ArisError
from ..files import atomic_files, jsonable
from .reproducible import write_mat, write_npz

__all__ = ["write_gain_files", "read_gain_file", "GainFileExistsError", "versions",
           "gain_file_paths"]


class GainFileExistsError(ArisError):
    """A gain file exists and ``force`` was not given."""


def versions() -> dict:
    """Versions of the toolbox and of the libraries the result depends on."""
    import casadi
    import clarabel
    import cvxpy
    import scipy
    import slycot

    from .. import __version__

    return {"aris_ctrl": __version__, "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__, "control": ct.__version__,
            "slycot": slycot.__version__, "casadi": casadi.__version__,
            "cvxpy": cvxpy.__version__, "clarabel": getattr(clarabel, "__version__", "?")}


def gain_file_paths(out_dir, name: str) -> list[Path]:
    """``out_dir/NAME.npz``, ``.mat`` and ``.json``: the files of one gain file."""
    return [Path(out_dir) / f"{name}{s}" for s in (".npz", ".mat", ".json")]


def write_gain_files(out_dir, name: str, K: ct.StateSpace, provenance: dict,
                     force: bool = False) -> list[Path]:
    """Write ``NAME.npz``, ``NAME.mat`` and ``NAME.json`` for the discrete controller ``K``.

    Raises
    ------
    GainFileExistsError
        When one of the files exists and ``force`` is false (nothing is written then).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    targets = gain_file_paths(out_dir, name)
    existing = [str(t) for t in targets if t.exists()]
    if existing and not force:
        raise GainFileExistsError(f"gain file(s) exist: {', '.join(existing)} (use force to "
                                  "overwrite)")
    dt = float(K.dt) if K.dt not in (None, True) else 0.0
    prov = jsonable(provenance)
    data = {"A": np.asarray(K.A), "B": np.asarray(K.B), "C": np.asarray(K.C),
            "D": np.asarray(K.D), "dt": dt, "sample_time": dt,
            "input_names": list(K.input_labels), "output_names": list(K.output_labels)}
    with atomic_files(targets) as (npz, mat, js):
        with npz.open("wb") as fh:
            write_npz(fh, {**{k: (np.array(v, dtype=str) if isinstance(v, list) else v)
                              for k, v in data.items()}, "provenance": json.dumps(prov)})
        with mat.open("wb") as fh:
            write_mat(fh, {**data, "provenance": json.dumps(prov)}, oned_as="column")
        js.write_text(json.dumps({"A": data["A"].tolist(), "B": data["B"].tolist(),
                                  "C": data["C"].tolist(), "D": data["D"].tolist(),
                                  "dt": dt, "input_names": data["input_names"],
                                  "output_names": data["output_names"],
                                  "provenance": prov}, indent=1))
    return targets


def read_gain_file(path) -> tuple[ct.StateSpace, dict]:
    """The controller (``control.StateSpace``, discrete) and the provenance of a gain file."""
    path = Path(path)
    if path.suffix == ".json":
        d = json.loads(path.read_text())
        prov = d["provenance"]
    else:
        with np.load(path.with_suffix(".npz"), allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
        prov = json.loads(str(d["provenance"]))
    K = ct.ss(np.array(d["A"], float), np.array(d["B"], float), np.array(d["C"], float),
              np.array(d["D"], float), float(d["dt"]) or 0,
              inputs=[str(s) for s in d["input_names"]],
              outputs=[str(s) for s in d["output_names"]])
    return K, prov
