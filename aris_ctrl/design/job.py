"""The whole design job on one design file: :func:`run_design` and its :class:`DesignReport`.

Model → plant → linearization → design plant → synthesis (and the ``compare`` methods) →
discretization and the sampled loop's stability → linear transmissibility and stability
margins → the robust analysis and the requirements of issue 13 (:mod:`aris_ctrl.design.
robust_analysis`: nominal disk and loop-at-a-time margins, the uncertainty set's vertices
and samples, μ, the nonlinear broadband run at the worst member) → nonlinear validation and
the ISS requirement → gain files (:mod:`aris_ctrl.io.gains`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import control as ct
import numpy as np

from ..analysis.linearize import linearize
from ..conventions import AXES, PASS_THROUGH_HZ
from ..errors import ArisError
from ..files import jsonable
from ..io.gains import GainFileExistsError, gain_file_paths, versions, write_gain_files
from ..io.reproducible import created_stamp, stable_path, strip_volatile
from ..mechanics.plant import build_plant
from . import synthesis as syn
from .loop import discretize, stability_margins
from .methods import method_options, output_feedback_methods
from .plant import write_matrices
from .spec import DesignSpec, design_model, design_plant, load_design

__all__ = ["DesignReport", "run_design", "output_paths", "write_loop_files",
           "robustness_summary", "robustness_curves"]


@dataclass
class DesignReport:
    """Everything :func:`run_design` produced, with the figures of merit.

    Attributes
    ----------
    spec : DesignSpec
    design_plant : DesignPlant
    result : SynthesisResult
    controller, controller_d : control.StateSpace
        The physical controller (measurements → coil currents, A), continuous and sampled.
    transmissibility : dict
        ``{"freqs_hz", "axes", "continuous", "discrete", "pass_through_hz",
        "pass_through_db"}``: the linear loop's stator-to-flotor transmissibility, dB
        (rows: frequencies, columns: :data:`~aris_ctrl.conventions.AXES`).
    margins : dict
        :func:`aris_ctrl.design.loop.stability_margins` and the sampled loop's spectral
        radius.
    validation, requirement : optional
        The nonlinear validation and the ISS requirement check (when run).
    robustness : dict, optional
        The robust analysis (:func:`aris_ctrl.design.robust_analysis.robustness_analysis`)
        when run; its ``requirements`` are the verdicts.
    comparisons : dict
        Method → SynthesisResult of the design's ``compare`` methods that succeeded.
    files : list of Path
        The gain files written.
    times : dict
        Wall time of each stage, s.
    """

    spec: object
    design_plant: object
    result: object
    controller: ct.StateSpace  # physical, continuous
    controller_d: ct.StateSpace  # physical, discrete
    transmissibility: dict  # {"freqs_hz", "continuous", "discrete"} linear predictions (dB)
    margins: dict
    validation: object | None = None
    requirement: object | None = None
    robustness: dict | None = None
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
        if self.robustness is not None:
            out["robustness"] = robustness_summary(self.robustness)
        return jsonable(out)

    def failed_requirements(self) -> list[dict]:
        """The robust analysis's failed requirements (empty when it passed or did not run)."""
        if self.robustness is None:
            return []
        return [r for r in self.robustness["requirements"] if not r["passed"]]


def run_design(design, out_dir=None, force: bool = False, validate: bool | None = None,
               plant=None, progress=None, robustness: bool | None = None) -> DesignReport:
    """Do the whole job for one design file.

    Load the model (with the design's stiffness and umbilicals), build and linearize the
    nonlinear plant, assemble the design plant, synthesize, discretize at the design's
    sample rate, compute the linear transmissibility and the stability margins, validate on
    the nonlinear plant (unless ``validate`` is false or the design disables it), check the
    ISS requirement, and write the gain files ``out_dir/NAME.{npz,mat,json}`` (default
    ``designs/out`` beside the design file).

    Parameters
    ----------
    design : path or DesignSpec
        The design file, or one already parsed (:func:`~aris_ctrl.design.spec.load_design`).
    out_dir : path, optional
    force : bool
        Overwrite existing gain files.
    validate : bool, optional
        Override the design file's ``[validation] enabled``.
    plant : ArisPlant, optional
        A plant already built for the same model file (saves ~1 s).
    progress : callable, optional
        ``progress(label)`` after each validation run (see
        :func:`aris_ctrl.design.validate.validate_design`) and each step of the robust
        analysis (labels ``robustness: …``;
        :func:`~aris_ctrl.design.robust_analysis.analysis_steps` of them).
    robustness : bool, optional
        Override the design file's ``[robustness] enabled``: the robust analysis
        (:class:`~aris_ctrl.design.spec.RobustnessSpec` says which members and grids), and,
        when the nonlinear validation runs too and ``[robustness] nonlinear`` is true (the
        default), the broadband run on the nonlinear plant at the worst member
        (:func:`aris_ctrl.design.worst_case.nonlinear_worst_case`), whose verdicts join
        the requirements (exit code, report, provenance).

    Returns
    -------
    DesignReport
    """
    times = {}
    t0 = time.perf_counter()
    spec = design if isinstance(design, DesignSpec) else load_design(design)
    out_dir = Path(out_dir) if out_dir is not None else spec.path.parent / "out"
    if not force and any(t.exists() for t in output_paths(out_dir, spec.name)):
        raise GainFileExistsError(f"gain file(s) exist in {out_dir} for {spec.name} (use "
                                  "force to overwrite)")
    model, plant, G = _model_and_linearization(spec, plant)
    times["model_and_linearization"] = time.perf_counter() - t0
    info = {"model": stable_path(model.path), "model_sha256": model.sha256,
            "stiffness": spec.stiffness, "variant": model.variant,
            "umbilicals": len(model.umbilicals)}
    dp = design_plant(spec, G, model, info=info)
    t1 = time.perf_counter()
    res, comparisons = _synthesize(spec, dp)
    times["synthesis"] = time.perf_counter() - t1
    Kc = dp.to_physical(res.controller, name=f"{spec.name}_continuous")
    Kd, rho = _sampled(spec, dp, Kc)
    trans = _transmissibility(spec, dp, Kc, Kd)
    margins = stability_margins(dp, Kd)
    margins["sampled_spectral_radius"] = rho
    Kd_named = ct.ss(Kd.A, Kd.B, Kd.C, Kd.D, Kd.dt, inputs=list(dp.measurement_names),
                     outputs=list(dp.command_names))
    report = DesignReport(spec=spec, design_plant=dp, result=res, controller=Kc,
                          controller_d=Kd, transmissibility=trans, margins=margins,
                          comparisons=comparisons, times=times)
    do_validate = spec.validation.enabled if validate is None else validate
    if spec.robustness.enabled if robustness is None else robustness:
        t3 = time.perf_counter()
        report.robustness = _robust(spec, dp, Kc, Kd_named, model, plant, progress,
                                    nonlinear=spec.robustness.nonlinear and do_validate)
        times["robustness"] = time.perf_counter() - t3
    if do_validate:
        t2 = time.perf_counter()
        _validate(report, plant, model, progress)
        times["validation"] = time.perf_counter() - t2
    report.files = write_gain_files(out_dir, spec.name, Kd_named,
                                    strip_volatile(_provenance(report, model)), force=force)
    report.files += dp.export(out_dir / f"{spec.name}_plant", controller=res.controller,
                              result=res.summary())
    report.files += write_loop_files(out_dir, spec.name, dp)
    times["total"] = time.perf_counter() - t0
    return report


# --------------------------------------------------------------------------- the stages
def _model_and_linearization(spec: DesignSpec, plant):
    """The design's model, its plant (``plant`` when it is for the same model) and the
    linearization at home with the model's joint stiffness and damping."""
    model = design_model(spec)
    if plant is None or plant.model.sha256 != model.sha256 or (
            len(plant.model.umbilicals) != len(model.umbilicals)):
        plant = build_plant(model)
    k = np.concatenate([lk.stiffness for lk in model.linkages])
    c = np.concatenate([lk.damping for lk in model.linkages])
    G = linearize(plant, stiffness=k, damping=c, dist_point=(0.0, 0.0, 0.0))
    return model, plant, G


def _synthesize(spec: DesignSpec, dp):
    """The design's method (an output-feedback one) and its ``compare`` methods (those
    that fail are left out)."""
    res = syn.synthesize(dp, spec.method, **method_options(spec.method, spec.synthesis,
                                                           spec.path))
    if res.state_feedback:
        raise ArisError(f"{spec.path}: method {spec.method!r} gives a state-feedback gain; a "
                        "gain file needs an output-feedback method ("
                        + ", ".join(output_feedback_methods()) + ")")
    comparisons = {}
    for m in spec.compare:
        if m == spec.method:
            continue
        try:
            comparisons[m] = syn.synthesize(dp, m, **method_options(m, spec.synthesis,
                                                                    spec.path))
        except ArisError:
            continue
    return res, comparisons


def _sampled(spec: DesignSpec, dp, Kc):
    """The controller sampled at the design's rate, and the sampled loop's spectral radius
    (an error unless < 1)."""
    Kd = discretize(Kc, spec.sample_time, spec.discretization)
    rho = float(np.abs(np.linalg.eigvals(dp.closed_loop(Kd).A)).max())
    if not rho < 1:
        raise ArisError(f"{spec.path}: the controller sampled at {spec.sample_rate_hz:g} Hz "
                        f"does not stabilise the sampled loop (spectral radius {rho:.4g}); "
                        "lower the loop bandwidth (effort weight) or raise the sample rate")
    return Kd, rho


def _transmissibility(spec: DesignSpec, dp, Kc, Kd) -> dict:
    """The linear loop's transmissibility (dB) at the validation frequencies, continuous
    and sampled, and the sampled one at the pass-through check frequency."""
    freqs = list(spec.validation.frequencies_hz)
    return {"freqs_hz": freqs, "axes": list(AXES),
            "continuous": (20 * np.log10(dp.transmissibility(Kc, freqs))).tolist(),
            "discrete": (20 * np.log10(dp.transmissibility(Kd, freqs))).tolist(),
            "pass_through_hz": PASS_THROUGH_HZ,
            "pass_through_db": (20 * np.log10(dp.transmissibility(Kd, [PASS_THROUGH_HZ])[0])
                                ).tolist()}


def _robust(spec: DesignSpec, dp, Kc, Kd, model, plant, progress,
            nonlinear: bool = False) -> dict:
    """The robust analysis as the design file's ``[robustness]`` asks for it, with the
    nonlinear broadband run at the worst member when ``nonlinear``."""
    from .robust_analysis import robustness_analysis

    rs = spec.robustness

    def step(label):
        if progress is not None:
            progress(f"robustness: {label}")
    return robustness_analysis(spec, dp, Kc, Kd, model=model, plant=plant,
                               n_samples=rs.samples, vertices=rs.vertices, mu=rs.mu,
                               mu_points=rs.mu_points, margin_points=rs.margin_points,
                               continuous=rs.continuous, nonlinear=nonlinear,
                               progress=step)


def robustness_summary(rob: dict) -> dict:
    """What the summary, the report and the gain file's provenance record of a robust
    analysis (:func:`~aris_ctrl.design.robust_analysis.robustness_analysis`): the verdicts,
    the nominal margins (without their curves), the worst case of each metric with its
    parameter vector, μ's peaks, the members and the times."""
    S, mu = rob["sampled"], rob["mu"]
    margins = {k: {kk: vv for kk, vv in m.items() if kk != "curves"}
               for k, m in rob["margins"].items()}
    out = {"passed": all(r["passed"] for r in rob["requirements"]),
           "requirements": rob["requirements"], "margins": margins,
           "worst": S.worst, "parameters": list(S.names),
           "members": {"total": len(S.records),
                       "vertices": sum(r["kind"] == "vertex" for r in S.records),
                       "samples": sum(r["kind"] == "sample" for r in S.records)},
           "uncertainty": rob["uncertainty"], "times_s": rob["times_s"]}
    if rob.get("nonlinear") is not None:
        out["nonlinear"] = rob["nonlinear"]
    if mu is not None:
        out["mu"] = {k: mu[k] for k in ("rs_peak", "rs_peak_hz", "rs_margin", "rp_peak",
                                        "rp_peak_hz", "rs_fallback_hz", "rp_fallback_hz")
                     if k in mu and not (k.endswith("fallback_hz") and not mu[k])}
        out["mu"]["parameters"] = [p["name"] for p in mu["parameters"]]
    return out


def robustness_curves(rob: dict) -> dict:
    """The curves a robust analysis's plots are drawn from, as plain lists: ``margins``
    (loop → the multiloop disk margin against frequency, :func:`~aris_ctrl.design.margins.
    loop_margins`' ``curves``) and ``mu`` (``freqs_hz``, ``mu_rs``, ``rs_peak``,
    ``rs_peak_hz`` and, when computed, ``mu_rp``, ``rp_peak``, ``rp_peak_hz``; or None) —
    what the gain file keeps for :func:`aris_ctrl.report.report.write_provenance_report`
    (a few kB; the set's transmissibility envelope, 160 kB on the dense grid, is not kept:
    the transmissibility plot needs the loop itself)."""
    mu = rob["mu"]
    out = {"margins": {k: m["curves"] for k, m in rob["margins"].items()}, "mu": None}
    if mu is not None:
        out["mu"] = {k: mu[k] for k in ("freqs_hz", "mu_rs", "rs_peak", "rs_peak_hz",
                                        "mu_rp", "rp_peak", "rp_peak_hz") if k in mu}
    return jsonable(out)


def _validate(report: DesignReport, plant, model, progress) -> None:
    """The nonlinear validation and, on its broadband run, the ISS requirement."""
    from .requirements import check_requirement
    from .validate import validate_design

    k = np.concatenate([lk.stiffness for lk in model.linkages])
    c = np.concatenate([lk.damping for lk in model.linkages])
    report.validation = validate_design(plant, report.design_plant, report.controller,
                                        report.controller_d, report.spec, stiffness=k,
                                        damping=c, progress=progress)
    bb = report.validation.broadband
    if bb is not None:
        report.requirement = check_requirement(bb.t, bb.flotor_acc)


def output_paths(out_dir, name: str) -> list[Path]:
    """Every file the job writes in ``out_dir``: the gain files
    (:func:`~aris_ctrl.io.gains.gain_file_paths`), the generalized plant beside them,
    ``NAME_plant.npz`` and ``NAME_plant.mat`` (:meth:`DesignPlant.export
    <aris_ctrl.design.plant.DesignPlant.export>`, with the synthesised controller), and the
    judged open loop ``NAME_loop.{npz,mat}`` (:func:`write_loop_files`)."""
    return [*gain_file_paths(out_dir, name),
            *(Path(out_dir) / f"{name}_{kind}{s}" for kind in ("plant", "loop")
              for s in (".npz", ".mat"))]


def _provenance(report: DesignReport, model) -> dict:
    """What a gain file records about where its controller came from."""
    spec, res = report.spec, report.result
    prov = {"design": spec.name, "design_file": stable_path(spec.path),
            "design_sha256": spec.sha256,
            "model_file": stable_path(model.path), "model_sha256": model.sha256,
            "stiffness": spec.stiffness, "method": spec.method,
            "gamma_claimed": res.gamma, "gamma_optimal": res.solver.get("gamma_optimal"),
            "norm_achieved": res.norm, "norm_type": res.norm_type,
            "hinf_achieved": res.hinf, "sample_rate_hz": spec.sample_rate_hz,
            "discretization": spec.discretization, "margins": report.margins,
            "transmissibility_linear_db": report.transmissibility, "versions": versions(),
            "units": {"inputs": "ft/s^2 (accelerometer heads, F axes), ft (gaps)",
                      "outputs": "A (coil current commands)"},
            "created": created_stamp()}
    if res.solver.get("ncf_margin") is not None:  # H∞ loop shaping: its own claim and check
        prov["loop_shaping"] = {k: res.solver.get(k) for k in
                                ("ncf_gamma", "gamma_min", "ncf_margin", "ncf_margin_claimed")}
    if report.validation is not None:
        prov["validation"] = report.validation.summary()
    if report.requirement is not None:
        prov["requirement"] = report.requirement.summary()
    if report.robustness is not None:
        # the whole summary and the curves, so that `aris-design report NAME.json` redraws
        # the robustness section (tables and plots) from the gain file alone
        prov["robustness"] = {**robustness_summary(report.robustness),
                              "curves": robustness_curves(report.robustness)}
    return prov


def write_loop_files(out_dir, name: str, dp) -> list[Path]:
    """Write the physical open loop the design was judged on — coil commands (A) →
    measurements (heads ft/s², gaps ft), coil lags included — as ``NAME_loop.npz`` and
    ``NAME_loop.mat`` (``A, B, C, D``, ``dt = 0``: continuous, ``input_names``,
    ``output_names``, ``state_names``), so that any tool can recompute the margins with the
    gain file's controller (``u = K y``; ``L_in = −K G``).

    Parameters
    ----------
    out_dir : path
        The gain files' folder.
    name : str
        The design's name.
    dp : DesignPlant
        The design plant whose :meth:`~aris_ctrl.design.plant.DesignPlant.analysis_plant`
        is written.

    Returns
    -------
    list of Path
    """
    G = dp.analysis_plant()
    G = G[list(dp.measurement_names), list(dp.command_names)]
    data = {"A": np.asarray(G.A), "B": np.asarray(G.B), "C": np.asarray(G.C),
            "D": np.asarray(G.D), "dt": 0.0,
            "input_names": np.array(list(G.input_labels), dtype=object),
            "output_names": np.array(list(G.output_labels), dtype=object),
            "state_names": np.array(list(G.state_labels), dtype=object)}
    out_dir = Path(out_dir)
    return [write_matrices(out_dir / f"{name}_loop{s}", data) for s in (".npz", ".mat")]
