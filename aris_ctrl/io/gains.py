"""Gain files and the whole design job (:func:`run_design`).

A gain file ``designs/out/NAME.{npz,mat,json}`` holds the discrete controller
``x[k+1] = A x[k] + B y[k]``, ``u[k] = C x[k] + D y[k]`` with ``y`` the physical
measurements (accelerometer heads ft/s², F axes; coil gaps ft) and ``u`` the coil current
commands (A), its sample time, the signal names, and the provenance: the model and design
files' SHA-256, the toolbox's and libraries' versions, the method, γ (claimed and achieved)
and the stability margins.  The three files are written whole (temporary file, then rename)
and never overwrite existing ones unless ``force=True``.  With ``SOURCE_DATE_EPOCH`` set
the bytes depend on the design, the model and the versions only
(:mod:`aris_ctrl.io.reproducible`).  Beside them the job writes the generalized plant it
synthesised on, ``NAME_plant.{npz,mat}`` (:meth:`DesignPlant.export
<aris_ctrl.design.plant.DesignPlant.export>`), for a second implementation to check.
"""

from __future__ import annotations

import json
import math
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path

import control as ct
import numpy as np

from ..errors import ArisError
from .reproducible import created_stamp, stable_path, strip_volatile, write_mat, write_npz

__all__ = ["write_gain_files", "read_gain_file", "run_design", "DesignReport",
           "GainFileExistsError", "versions"]


#: Where the quasi-static pass-through is checked (Hz): below the 0.01 Hz of the g-LIMIT
#: requirement, |T| must be within ``PASS_THROUGH_DB`` of 0 dB.
PASS_THROUGH_HZ = 0.001
PASS_THROUGH_DB = 1.0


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


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, np.floating | float):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, Path):
        return str(v)
    return v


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
    targets = [out_dir / f"{name}{s}" for s in (".npz", ".mat", ".json")]
    existing = [str(t) for t in targets if t.exists()]
    if existing and not force:
        raise GainFileExistsError(f"gain file(s) exist: {', '.join(existing)} (use force to "
                                  "overwrite)")
    dt = float(K.dt) if K.dt not in (None, True) else 0.0
    prov = _jsonable(provenance)
    data = {"A": np.asarray(K.A), "B": np.asarray(K.B), "C": np.asarray(K.C),
            "D": np.asarray(K.D), "dt": dt, "sample_time": dt,
            "input_names": list(K.input_labels), "output_names": list(K.output_labels)}
    tmps = []
    try:
        tmp = targets[0].with_name(targets[0].name + ".tmp")
        with tmp.open("wb") as fh:
            write_npz(fh, {**{k: (np.array(v, dtype=str) if isinstance(v, list) else v)
                              for k, v in data.items()}, "provenance": json.dumps(prov)})
        tmps.append((tmp, targets[0]))
        tmp = targets[1].with_name(targets[1].name + ".tmp")
        with tmp.open("wb") as fh:
            write_mat(fh, {**data, "provenance": json.dumps(prov)}, oned_as="column")
        tmps.append((tmp, targets[1]))
        tmp = targets[2].with_name(targets[2].name + ".tmp")
        tmp.write_text(json.dumps({"A": data["A"].tolist(), "B": data["B"].tolist(),
                                   "C": data["C"].tolist(), "D": data["D"].tolist(),
                                   "dt": dt, "input_names": data["input_names"],
                                   "output_names": data["output_names"],
                                   "provenance": prov}, indent=1))
        tmps.append((tmp, targets[2]))
    except BaseException:
        for t, _ in tmps:
            t.unlink(missing_ok=True)
        raise
    for t, target in tmps:
        t.replace(target)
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


@dataclass
class DesignReport:
    """Everything :func:`run_design` produced, with the figures of merit."""

    spec: object
    design_plant: object
    result: object
    controller: ct.StateSpace  # physical, continuous
    controller_d: ct.StateSpace  # physical, discrete
    transmissibility: dict  # {"freqs_hz", "continuous", "discrete"} linear predictions (dB)
    margins: dict
    validation: object | None = None
    requirement: object | None = None
    comparisons: dict = field(default_factory=dict)
    files: list = field(default_factory=list)
    times: dict = field(default_factory=dict)

    def figures_of_merit(self) -> dict:
        out = {"name": self.spec.name, "method": self.spec.method,
               **self.result.summary(), "transmissibility_linear_db": self.transmissibility,
               "margins": self.margins, "times_s": self.times,
               "comparisons": {k: v.summary() for k, v in self.comparisons.items()},
               "files": [str(f) for f in self.files]}
        if self.validation is not None:
            out["validation"] = self.validation.summary()
        if self.requirement is not None:
            out["requirement"] = self.requirement.summary()
        return _jsonable(out)


def run_design(design_path, out_dir=None, force: bool = False, validate: bool | None = None,
               plant=None, progress=None) -> DesignReport:
    """Do the whole job for one design file.

    Load the model (with the design's stiffness and umbilicals), build and linearize the
    nonlinear plant, assemble the design plant, synthesize, discretize at the design's
    sample rate, compute the linear transmissibility and the stability margins, validate on
    the nonlinear plant (unless ``validate`` is false or the design disables it), check the
    ISS requirement, and write the gain files ``out_dir/NAME.{npz,mat,json}`` (default
    ``designs/out`` beside the design file).

    Parameters
    ----------
    design_path : path
    out_dir : path, optional
    force : bool
        Overwrite existing gain files.
    validate : bool, optional
        Override the design file's ``[validation] enabled``.
    plant : ArisPlant, optional
        A plant already built for the same model file (saves ~1 s).
    progress : callable, optional
        ``progress(label)`` after each validation run (see
        :func:`aris_ctrl.design.validate.validate_design`).

    Returns
    -------
    DesignReport
    """
    from ..analysis.linearize import linearize
    from ..design import synthesis as syn
    from ..design.spec import design_model, design_plant, load_design
    from ..mechanics.plant import build_plant

    times = {}
    t0 = time.perf_counter()
    spec = load_design(design_path)
    out_dir = Path(out_dir) if out_dir is not None else spec.path.parent / "out"
    targets = [out_dir / f"{spec.name}{s}" for s in (".npz", ".mat", ".json", "_plant.npz",
                                                      "_plant.mat")]
    if not force and any(t.exists() for t in targets):
        raise GainFileExistsError(f"gain file(s) exist in {out_dir} for {spec.name} (use "
                                  "force to overwrite)")
    model = design_model(spec)
    if plant is None or plant.model.sha256 != model.sha256 or (
            len(plant.model.umbilicals) != len(model.umbilicals)):
        plant = build_plant(model)
    k = np.concatenate([lk.stiffness for lk in model.linkages])
    c = np.concatenate([lk.damping for lk in model.linkages])
    G = linearize(plant, stiffness=k, damping=c, dist_point=(0.0, 0.0, 0.0))
    times["model_and_linearization"] = time.perf_counter() - t0
    info = {"model": stable_path(model.path), "model_sha256": model.sha256,
            "stiffness": spec.stiffness, "variant": model.variant,
            "umbilicals": len(model.umbilicals)}
    dp = design_plant(spec, G, model, info=info)
    t1 = time.perf_counter()
    opts = method_options(spec.method, spec.synthesis)
    res = syn.synthesize(dp, spec.method, **opts)
    times["synthesis"] = time.perf_counter() - t1
    if res.state_feedback:
        raise ArisError(f"{spec.path}: method {spec.method!r} gives a state-feedback gain; a "
                        "gain file needs an output-feedback method (lqg, h2, hinf, hinf_lmi)")
    comparisons = {}
    for m in spec.compare:
        if m == spec.method:
            continue
        try:
            comparisons[m] = syn.synthesize(dp, m, **method_options(m, spec.synthesis))
        except ArisError as exc:
            comparisons[m] = exc
    comparisons = {k_: v for k_, v in comparisons.items() if not isinstance(v, Exception)}
    Kc = dp.to_physical(res.controller, name=f"{spec.name}_continuous")
    Kd = syn.discretize(Kc, spec.sample_time, spec.discretization)
    CLd = dp.closed_loop(Kd)
    rho = float(np.abs(np.linalg.eigvals(CLd.A)).max())
    if not rho < 1:
        raise ArisError(f"{spec.path}: the controller sampled at {spec.sample_rate_hz:g} Hz "
                        f"does not stabilise the sampled loop (spectral radius {rho:.4g}); "
                        "lower the loop bandwidth (effort weight) or raise the sample rate")
    freqs = list(spec.validation.frequencies_hz)
    Tc = dp.transmissibility(Kc, freqs)
    Td = dp.transmissibility(Kd, freqs)
    trans = {"freqs_hz": freqs, "axes": ["x", "y", "z", "roll", "pitch", "yaw"],
             "continuous": (20 * np.log10(Tc)).tolist(),
             "discrete": (20 * np.log10(Td)).tolist(),
             "pass_through_hz": PASS_THROUGH_HZ,
             "pass_through_db": (20 * np.log10(dp.transmissibility(Kd, [PASS_THROUGH_HZ])[0])
                                 ).tolist()}
    margins = syn.stability_margins(dp, Kd)
    margins["sampled_spectral_radius"] = rho
    report = DesignReport(spec=spec, design_plant=dp, result=res, controller=Kc,
                          controller_d=Kd, transmissibility=trans, margins=margins,
                          comparisons=comparisons, times=times)
    do_val = spec.validation.enabled if validate is None else validate
    if do_val:
        from ..design.requirements import check_requirement
        from ..design.validate import validate_design

        t2 = time.perf_counter()
        report.validation = validate_design(plant, dp, Kc, Kd, spec, k=k, c=c,
                                            progress=progress)
        times["validation"] = time.perf_counter() - t2
        bb = report.validation.broadband
        if bb is not None:
            report.requirement = check_requirement(bb.t, bb.flotor_acc)
    prov = {"design": spec.name, "design_file": stable_path(spec.path),
            "design_sha256": spec.sha256,
            "model_file": stable_path(model.path), "model_sha256": model.sha256,
            "stiffness": spec.stiffness, "method": spec.method,
            "gamma_claimed": res.gamma, "norm_achieved": res.norm, "norm_type": res.norm_type,
            "hinf_achieved": res.hinf, "sample_rate_hz": spec.sample_rate_hz,
            "discretization": spec.discretization, "margins": margins,
            "transmissibility_linear_db": trans, "versions": versions(),
            "units": {"inputs": "ft/s^2 (accelerometer heads, F axes), ft (gaps)",
                      "outputs": "A (coil current commands)"},
            "created": created_stamp()}
    if report.validation is not None:
        prov["validation"] = report.validation.summary()
    if report.requirement is not None:
        prov["requirement"] = report.requirement.summary()
    Kd_named = ct.ss(Kd.A, Kd.B, Kd.C, Kd.D, Kd.dt, inputs=list(dp.measurement_names),
                     outputs=list(dp.command_names))
    report.files = write_gain_files(out_dir, spec.name, Kd_named, strip_volatile(prov),
                                    force=force)
    report.files += dp.export(out_dir / f"{spec.name}_plant", controller=res.controller,
                              result=res.summary())
    times["total"] = time.perf_counter() - t0
    return report


def method_options(method: str, synthesis: dict) -> dict:
    allowed = {"hinf": ("suboptimality",),
               "hinf_lmi": ("strictly_proper", "coupling_margin", "time_limit"),
               "hinf_lmi_state": ("time_limit",)}.get(method, ())
    return {k: v for k, v in synthesis.items() if k in allowed}
