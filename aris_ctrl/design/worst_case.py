"""The nonlinear plant at the worst member of the sampled uncertainty set (issue 13, item 5).

The sampled analysis (:func:`aris_ctrl.design.robustness.sampled_analysis`) judges linear
models; the last requirement asks the nonlinear plant at the worst member found: the
broadband ISS run (the design's ISS-like spectrum, or a measured station record with
``--stator FILE``: :func:`aris_ctrl.design.stator_record.with_stator_record`) meets the
⅓-octave requirement and the rattle-space and force limits.

:func:`nonlinear_worst_case` picks the member (by default the one with the worst
transmissibility at 0.1 Hz: the broadband requirement's bands are isolation bands), builds
its perturbed nonlinear plant as a Monte-Carlo sample does
(:func:`aris_ctrl.design.montecarlo.plant_for`, :func:`~aris_ctrl.design.montecarlo.
sample_controllers`: its coils, loop delay and accelerometer scale), runs
:func:`aris_ctrl.design.validate.broadband_run` and checks
:func:`aris_ctrl.design.requirements.check_requirement` on it.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

__all__ = ["nonlinear_worst_case", "worst_member", "nonlinear_requirements"]


def worst_member(sampled, metric: str = "t0.1_db") -> dict:
    """The record of :class:`~aris_ctrl.design.robustness.SampledRobustness` that is the
    worst case of ``metric`` (a key of its ``worst``)."""
    w = sampled.worst[metric]
    return next(r for r in sampled.records if r["kind"] == w["kind"] and
                r["index"] == w["index"])


def nonlinear_worst_case(spec, Kc, Kd, sampled, *, model, plant, uset,
                         metric: str = "t0.1_db") -> dict:
    """The broadband nonlinear run at the worst member of ``metric``.

    Parameters
    ----------
    spec : DesignSpec
        With the broadband run's spectrum (a station record already applied, if any).
    Kc, Kd : control.StateSpace
        The physical controller, continuous and sampled (the gain file's).
    sampled : SampledRobustness
    model : Model
        The design model.
    plant : ArisPlant
        The design model's nonlinear plant (serves every member that perturbs no model data).
    uset : UncertaintySet
    metric : str
        Which worst case to run.

    Returns
    -------
    dict
        ``member`` (kind, index), ``metric``, ``theta`` (name → value), ``spectrum``,
        ``duration_s``, ``requirement`` (:meth:`RequirementResult.summary`), ``margins``
        (rattle space, coil force, transmission: :meth:`ClosedLoopRun.margins`),
        ``time_s``.
    """
    from ..mechanics.plant_cache import model_key
    from .montecarlo import plant_for, sample_controllers
    from .requirements import check_requirement
    from .spec import design_plant
    from .uncertainty import perturb
    from .validate import broadband_run

    t0 = time.perf_counter()
    rec = worst_member(sampled, metric)
    pp = perturb(spec, model, np.asarray(rec["theta"], float), uset)
    mplant, k, c, compiled = plant_for(pp.model, plant, model_key(model))
    from ..analysis.linearize import linearize

    G = linearize(mplant, stiffness=k, damping=c, dist_point=(0.0, 0.0, 0.0))
    dp = design_plant(dataclasses.replace(spec, actuators=pp.actuators), G, pp.model)
    _Kc, Kd_m = sample_controllers(Kc, spec.sample_time, spec.discretization,
                                   pp.delay_samples, pp.accelerometer_scale,
                                   3 * len(dp.sensors.accelerometer_noise))
    bb = broadband_run(mplant, dp, Kd_m, spec.validation, stiffness=k, damping=c,
                       compiled=compiled)
    req = check_requirement(bb.t, bb.flotor_acc)
    return {"member": {"kind": rec["kind"], "index": rec["index"]}, "metric": metric,
            "theta": uset.as_dict(rec["theta"]), "spectrum": spec.validation.spectrum,
            "duration_s": float(bb.t[-1] - bb.t[0]), "requirement": req.summary(),
            "margins": bb.margins(spec.rattle_space, spec.force_limit),
            "time_s": time.perf_counter() - t0}


def nonlinear_requirements(worst: dict) -> list[dict]:
    """The worst-member nonlinear run's verdicts, as rows of
    :func:`aris_ctrl.design.robustness.check_requirements`: the ⅓-octave requirement, the
    rattle space, the coil force, no full extension."""
    at = f"{worst['member']['kind']} {worst['member']['index']} (worst {worst['metric']})"
    m, req = worst["margins"], worst["requirement"]
    rows = [("nonlinear_iss", "ISS ⅓-octave requirement, broadband run: worst band margin "
             "≥ (dB)", req["worst_margin_db"], 0.0, bool(req["passed"])),
            ("nonlinear_rattle", "rattle space, broadband run: margin ≥", m["rattle_margin"],
             0.0, m["rattle_margin"] >= 0),
            ("nonlinear_force", "coil force limit, broadband run: margin ≥", m["force_margin"],
             0.0, m["force_margin"] >= 0),
            ("nonlinear_extension", "no linkage at full extension, broadband run",
             not m["full_extension"], None, not m["full_extension"])]
    return [{"key": k, "where": "nonlinear", "description": d, "value": v, "limit": lim,
             "passed": bool(ok), "at": at} for k, d, v, lim, ok in rows]
