"""The whole robust analysis of one design, as ``aris-design robustness`` and the design job
run it: nominal margins, the sampled uncertainty set, μ, the requirements of issue 13.

:func:`robustness_analysis` takes the loop the caller already has (design plant, continuous
and sampled controller, model and plant: the design job's, or :func:`design_loop`'s from a
gain file), so nothing is linearized twice; the cost is the linearization of each member of
the set (:func:`aris_ctrl.design.robustness.sampled_analysis`) and ``ab13md`` per frequency
(disk margins, μ).
"""

from __future__ import annotations

import math
import time

import control as ct
import numpy as np

from ..errors import ArisError

__all__ = ["robustness_analysis", "design_loop", "passive_transmissibility_db",
           "analysis_steps"]


def design_loop(spec, Kd, plant=None) -> dict:
    """The loop of a design whose sampled controller ``Kd`` (a gain file's) is given:
    ``model``, ``plant`` (from the cache unless given), ``dp`` (the design plant at home),
    ``Kc`` (the continuous controller: Tustin inverted, or the synthesis re-run for another
    discretization), ``Kd`` (named)."""
    from ..analysis.linearize import linearize
    from ..mechanics.plant_cache import load_or_build
    from . import robustness as R
    from .spec import design_model, design_plant

    model = design_model(spec)
    plant = load_or_build(model) if plant is None else plant
    k = np.concatenate([lk.stiffness for lk in model.linkages])
    c = np.concatenate([lk.damping for lk in model.linkages])
    G = linearize(plant, stiffness=k, damping=c, dist_point=(0.0, 0.0, 0.0))
    dp = design_plant(spec, G, model)
    if spec.discretization != "tustin":
        from . import synthesis as syn
        from .methods import method_options

        res = syn.synthesize(dp, spec.method, **method_options(spec.method, spec.synthesis))
        Kc = dp.to_physical(res.controller)
    else:
        Kc = R.continuous_from_tustin(Kd)
    Kd = type(Kd)(Kd.A, Kd.B, Kd.C, Kd.D, Kd.dt, inputs=list(dp.measurement_names),
                  outputs=list(dp.command_names))
    return {"model": model, "plant": plant, "dp": dp, "Kc": Kc, "Kd": Kd}


def analysis_steps(spec, n_samples=None, vertices: bool = True, mu: bool = True,
                   continuous: bool = True, nonlinear: bool = False) -> int:
    """How many ``progress`` calls :func:`robustness_analysis` makes."""
    from .uncertainty import UncertaintySet

    n = spec.uncertainty.samples if n_samples is None else int(n_samples)
    nv = len(UncertaintySet.from_spec(spec).vertices()) if vertices else 0
    return 2 + int(continuous) + 1 + nv + n + int(mu) + int(nonlinear)


def passive_transmissibility_db(dp, freqs_hz) -> np.ndarray:
    """The open loop's (passive: no control) stator → flotor acceleration, per axis, dB,
    shape (len(freqs), 6)."""
    from . import robustness as R

    Ga = dp.analysis_plant()
    n_y, n_u = len(dp.measurement_names), len(dp.command_names)
    K0 = ct.ss(np.zeros((0, 0)), np.zeros((0, n_y)), np.zeros((n_u, 0)),
                 np.zeros((n_u, n_y)))
    passive = R.close_loop(Ga, K0, dp)
    H = np.asarray(passive.frequency_response(2 * np.pi * np.asarray(freqs_hz)).complex)
    return 20 * np.log10(np.abs(np.stack([H[i, i] for i in range(6)], axis=1)))


def robustness_analysis(spec, dp, Kc, Kd, *, model, plant, n_samples=None,
                        vertices: bool = True, mu: bool = True, mu_points: int = 40,
                        margin_points: int = 300, continuous: bool = True,
                        nonlinear: bool = False, progress=None) -> dict:
    """Nominal margins (sampled and continuous loop), the sampled set, μ and the verdicts.

    Parameters
    ----------
    spec : DesignSpec
    dp : DesignPlant
        The nominal design plant (at home).
    Kc, Kd : control.StateSpace
        The physical controller, continuous and sampled (inputs: the measurements).
    model, plant
        The design model and its nonlinear plant (serves every member that perturbs no
        model data).
    n_samples : int, optional
        Quasi-random samples (default the design file's ``[uncertainty] samples``).
    vertices : bool
        Also the corners over ``[uncertainty] vertices``.
    mu : bool
        The structured singular value (robust stability and performance).
    mu_points, margin_points : int
        Frequencies of μ (plus ω = 0) and of the nominal disk margins.
    continuous : bool
        Also the continuous loop's nominal margins (``margins["continuous"]``).
    nonlinear : bool
        Also the broadband run on the nonlinear plant at the worst member of the sampled
        set (worst transmissibility at 0.1 Hz:
        :func:`aris_ctrl.design.worst_case.nonlinear_worst_case`, the design's
        ``[validation]`` spectrum and duration), its verdicts
        (:func:`~aris_ctrl.design.worst_case.nonlinear_requirements`: the ⅓-octave
        requirement, rattle space, coil force, no full extension) added to the
        requirements.
    progress : callable, optional
        ``progress(label)`` after each step (:func:`analysis_steps` of them).

    Returns
    -------
    dict
        ``spec``, ``margins`` (``sampled``, ``continuous``:
        :func:`~aris_ctrl.design.margins.loop_margins`), ``sampled``
        (:class:`~aris_ctrl.design.robustness.SampledRobustness`), ``mu``
        (:func:`~aris_ctrl.design.robustness.mu_analysis`, or None), ``requirements``
        (:func:`~aris_ctrl.design.robustness.check_requirements`), ``passive_db`` (the open
        loop on the sampled set's dense grid), ``uncertainty``, ``times_s``.
    """
    from ..mechanics.plant_cache import model_key
    from . import margins as mg
    from . import robustness as R
    from .uncertainty import UncertaintySet

    def step(label):
        if progress is not None:
            progress(label)
    times = {}
    t0 = time.perf_counter()
    Gu = R.loop_plant(dp.analysis_plant(), dp)
    step("model and linearization")
    nyq = 0.5 / float(Kd.dt)
    margins = {"sampled": mg.loop_margins(Gu, Kd, n=margin_points)}
    step("nominal margins, sampled loop")
    if continuous:
        margins["continuous"] = mg.loop_margins(Gu, Kc, n=margin_points, f_max=nyq)
        step("nominal margins, continuous loop")
    times["nominal_margins"] = time.perf_counter() - t0
    uset = UncertaintySet.from_spec(spec, model)
    sampled = R.sampled_analysis(spec, dp, Kc, Kd, model=model, uset=uset,
                                 n_samples=n_samples, vertices=vertices,
                                 plants={model_key(model): plant}, progress=step)
    times["sampled"] = sampled.times_s["total"]
    mu_res, mu_error = None, None
    if mu:
        t2 = time.perf_counter()
        try:
            lft = R.parametric_lft(dp, Kc, model, uset)
            f_mu = np.r_[0.0, mg.frequency_grid(None, mu_points, 1e-4, nyq)]
            mu_res = R.mu_analysis(lft, f_mu)
        except ArisError as exc:  # e.g. unstable at the centre of the box: a verdict
            mu_error = str(exc)
        step("μ")
        times["mu"] = time.perf_counter() - t2
    reqs = R.check_requirements(margins["sampled"], sampled, mu_res)
    if mu_error is not None:
        reqs.append({"key": "mu_robust_stability", "where": "μ",
                     "description": "μ upper bound < 1 (robust stability guaranteed)",
                     "value": math.nan, "limit": 1.0, "passed": False, "at": mu_error})
    worst_run = None
    if nonlinear:
        from .worst_case import nonlinear_requirements, nonlinear_worst_case

        t3 = time.perf_counter()
        worst_run = nonlinear_worst_case(spec, Kc, Kd, sampled, model=model, plant=plant,
                                         uset=uset)
        reqs += nonlinear_requirements(worst_run)
        step("nonlinear broadband run at the worst member")
        times["nonlinear"] = time.perf_counter() - t3
    times["total"] = time.perf_counter() - t0
    return {"spec": spec, "margins": margins, "sampled": sampled, "mu": mu_res,
            "requirements": reqs, "passive_db": passive_transmissibility_db(
                dp, sampled.freqs_hz), "uncertainty": uset.to_dict(), "nonlinear": worst_run,
            "times_s": times}
