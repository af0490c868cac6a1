"""Robust analysis: the sampled loop with a fractional delay, the parametric LFT against the
perturbed model's own linearization, μ against a closed-form margin and against the
sampled destabilising scale, and the requirement verdicts."""

from __future__ import annotations

import math
from dataclasses import replace

import control as ct
import numpy as np
import pytest

from aris_ctrl.design import robustness as R
from aris_ctrl.design.methods import method_options
from aris_ctrl.design.spec import design_plant, designs_dir, load_design
from aris_ctrl.design.uncertainty import UncertaintySet, perturb


# --------------------------------------------------------------------------- small systems
def test_fractional_delay_zoh_of_an_integrator():
    """1/s behind a hold and a delay of d = m + φ samples: over one period the plant
    integrates u[k−m−1] for φh and u[k−m] for (1−φ)h."""
    h = 0.1
    G = ct.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], inputs=["u"], outputs=["y"])
    for d in (0.0, 0.3, 1.0, 1.75):
        Gd = R.delayed_sampled(G, h, ["u"], d)
        u = np.zeros(12)
        u[2] = 1.0  # a unit pulse at sample 2
        _t, y = ct.forced_response(Gd, np.arange(12) * h, u)
        m, phi = int(d), d - int(d)
        x = np.zeros(13)
        for k in range(12):  # x[k+1] = x[k] + (1−φ)h u[k−m] + φh u[k−m−1]
            x[k + 1] = x[k] + (1 - phi) * h * (u[k - m] if k >= m else 0) + phi * h * (
                u[k - m - 1] if k >= m + 1 else 0)
        np.testing.assert_allclose(y, x[:12], atol=1e-12)
    # no delay: control.sample_system's zero-order hold
    G2 = ct.ss(ct.tf([1.0], [1, 0.3, 2.0]))
    G2 = ct.ss(G2.A, G2.B, G2.C, G2.D, inputs=["u"], outputs=["y"])
    ref = ct.sample_system(G2, h, "zoh")
    mine = R.delayed_sampled(G2, h, ["u"], 0.0)
    np.testing.assert_allclose(mine.A, ref.A, atol=1e-12)
    np.testing.assert_allclose(mine.B, ref.B, atol=1e-12)


def _msd_lft(m, c, k1, k2, kp, w1, w2):
    """m ẍ + c ẋ + k1(1 + w1 δ1) x + k2(1 + w2 δ2) x = u, u = kp x: the δ channels
    z_i = x, w_Δi = δ_i z_i enter as forces −k_i w_i w_Δi."""
    keff = k1 + k2 - kp
    A = [[0, 1], [-keff / m, -c / m]]
    B = [[0, 0], [-k1 * w1 / m, -k2 * w2 / m]]
    C = [[1, 0], [1, 0]]
    return R.ParametricLFT(M=ct.ss(A, B, C, np.zeros((2, 2))), blocks=["k1", "k2"],
                           parameters=[], n_delta=2)


def test_mu_closed_form_mass_spring_damper():
    """Two uncertain springs under positive position feedback: the loop loses stability when
    the net stiffness k1(1 + w1δ1) + k2(1 + w2δ2) − kp reaches zero, first at
    δ1 = δ2 = −β*, β* = (k1 + k2 − kp)/(k1 w1 + k2 w2), at ω = 0: μ's peak is 1/β*."""
    m, c, k1, k2, kp, w1, w2 = 2.0, 0.3, 3.0, 1.0, 2.5, 0.4, 0.5
    lft = _msd_lft(m, c, k1, k2, kp, w1, w2)
    f = np.r_[0.0, np.logspace(-3, 1, 40)]
    mu = R.mu_analysis(lft, f, performance=False)
    beta = (k1 + k2 - kp) / (k1 * w1 + k2 * w2)
    assert mu["rs_peak_hz"] == 0.0
    assert mu["rs_margin"] == pytest.approx(beta, rel=1e-6)
    for s, stable in ((0.999, True), (1.001, False)):
        ev = np.linalg.eigvals(lft.at([-s * beta, -s * beta]).A)
        assert (ev.real.max() < 0) == stable


def test_mu_bound_falls_back_to_conservative_bounds(monkeypatch):
    """Where ab13md's real-block bound raises (it does near 2.4 Hz on this plant with slycot
    0.7.1), the complex-block bound stands in — never below the real-block answer — and,
    should that fail too, σ̄; each fallback is recorded."""
    import slycot
    from slycot.exceptions import SlycotArithmeticError

    lft = _msd_lft(2.0, 0.3, 3.0, 1.0, 2.5, 0.4, 0.5)
    f = np.array([0.0, 0.05, 0.5])
    H = np.asarray(lft.M.frequency_response(2 * np.pi * f).complex)
    real = R.mu_bound(H, [1, 1], [1, 1])
    sigma = np.array([np.linalg.norm(H[:, :, k], 2) for k in range(len(f))])
    ab13md = slycot.ab13md

    def failing(kinds):
        def fake(Z, nblock, itype, *a, **kw):
            if set(np.asarray(itype).tolist()) <= kinds:
                raise SlycotArithmeticError("Error in eigenvalue or singular value "
                                            "computation", 1)
            return ab13md(Z, nblock, itype, *a, **kw)
        return fake

    monkeypatch.setattr(slycot, "ab13md", failing({1}))
    fb = []
    out = R.mu_bound(H, [1, 1], [1, 1], fb)
    assert fb == [(0, "complex"), (1, "complex"), (2, "complex")]
    assert np.all(out >= real * (1 - 1e-9)) and np.all(out <= sigma * (1 + 1e-9))
    monkeypatch.setattr(slycot, "ab13md", failing({1, 2}))
    fb = []
    np.testing.assert_allclose(R.mu_bound(H, [1, 1], [1, 1], fb), sigma, rtol=1e-12)
    assert [how for _, how in fb] == ["sigma"] * 3


# --------------------------------------------------------------------------- the ARIS loop
@pytest.fixture(scope="module")
def hinf_loop(nominal_plant, low_model):
    """hinf_default synthesised on the low-stiffness model (the session's plant)."""
    from aris_ctrl.analysis.linearize import linearize
    from aris_ctrl.design import synthesis as syn
    from aris_ctrl.design.loop import discretize

    spec = load_design(designs_dir() / "hinf_default.toml")
    k = np.concatenate([lk.stiffness for lk in low_model.linkages])
    G = linearize(nominal_plant, stiffness=k, dist_point=(0.0, 0.0, 0.0))
    dp = design_plant(spec, G, low_model)
    res = syn.synthesize(dp, "hinf", **method_options("hinf", spec.synthesis))
    Kc = dp.to_physical(res.controller)
    return {"spec": spec, "dp": dp, "Kc": Kc, "Kd": discretize(Kc, spec.sample_time),
            "model": low_model, "uset": UncertaintySet.from_spec(spec, low_model)}


def test_continuous_from_tustin_inverts_the_discretization(hinf_loop):
    from aris_ctrl.design.loop import discretize

    Kc = R.continuous_from_tustin(hinf_loop["Kd"])
    ref = hinf_loop["Kc"]
    w = 2 * np.pi * np.array([1e-3, 0.1, 10.0])
    np.testing.assert_allclose(np.asarray(Kc.frequency_response(w).complex),
                               np.asarray(ref.frequency_response(w).complex), rtol=1e-6,
                               atol=1e-9 * np.abs(ref.D).max())
    assert np.allclose(discretize(Kc, hinf_loop["Kd"].dt).A, hinf_loop["Kd"].A, atol=1e-10)


def test_lft_equals_the_perturbed_models_linearization(hinf_loop, nominal_plant):
    """Mass, inertia, every umbilical's stiffness and the coils' force constant pulled out
    as an LFT and closed at a fixed δ give the closed loop of the perturbed model's own
    exact linearization (a new plant built from the perturbed data)."""
    L = hinf_loop
    U = L["uset"]
    lft = R.parametric_lft(L["dp"], L["Kc"], L["model"], U)
    scales = {"payload_mass": 1.25, "payload_inertia": 0.8, "coil_force_constant": 1.06,
              "umbilical_stiffness_power": 1.7, "umbilical_stiffness_data": 0.6,
              "umbilical_stiffness_coolant": 1.2}
    th = U.nominal()
    for n, v in scales.items():
        th[U.index(n)] = v
    pp = perturb(L["spec"], L["model"], th, U)
    lin = R.linearize_member(pp)
    CL = R.close_loop(R.member_open_loop(L["dp"], pp, lin), L["Kc"], L["dp"])
    W = ct.ss(R.requirement_weight())
    ref = ct.append(*[W] * 6) * CL
    d = np.zeros(lft.n_delta)
    for p in lft.parameters:
        d[p["deltas"]] = (scales[p["name"]] - p["centre"]) / p["half_width"]
    f = 2 * np.pi * np.logspace(-3, 2, 40)
    H1 = np.asarray(lft.at(d).frequency_response(f).complex)
    H2 = np.asarray(ref.frequency_response(f).complex)
    assert np.abs(H1 - H2).max() <= 1e-5 * np.abs(H2).max()
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(lft.at(d).A)),
                               np.sort_complex(np.linalg.eigvals(ref.A)), rtol=1e-6, atol=1e-8)


def test_mu_never_above_the_sampled_destabilising_scale(hinf_loop):
    """All coils' force constant raised together until the continuous loop goes unstable
    (a ray in the box): μ's guaranteed margin, over independent per-coil gains, must not
    exceed it."""
    L = hinf_loop
    U = L["uset"]
    dp = L["dp"]
    lft = R.parametric_lft(dp, L["Kc"], L["model"], U, parameters=("coil_force_constant",))
    f = np.r_[0.0, np.logspace(-4, 2.5, 30)]
    mu = R.mu_analysis(lft, f, performance=False)
    p = lft.parameters[0]

    def unstable(scale):
        act = replace(dp.actuators, force_per_ampere=dp.actuators.force_per_ampere * scale)
        G = replace(dp, actuators=act).analysis_plant()
        return np.linalg.eigvals(R.close_loop(G, L["Kc"], dp).A).real.max() >= 0
    lo, hi = 1.0, 3.0
    assert not unstable(lo)
    while not unstable(hi):  # bracket the destabilising scale along the ray
        lo, hi = hi, 2.0 * hi
        assert hi < 1e4, "no destabilising coil gain found below 1e4 × nominal"
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    delta_star = (hi - p["centre"]) / p["half_width"]
    assert mu["rs_margin"] <= delta_star * (1 + 1e-6)
    # and not vacuous: the design's own ±10 % coil-gain box is guaranteed (μ < 1)
    assert mu["rs_margin"] >= 1.0


def test_requirements_verdicts(hinf_loop, nominal_plant):
    """A tiny sampled set (nominal + one sample) through the requirement check: each row
    agrees with the numbers it judges."""
    from aris_ctrl.mechanics.plant_cache import model_key

    L = hinf_loop
    plants = {model_key(L["model"]): nominal_plant}  # stiffness is a run-time parameter
    S = R.sampled_analysis(L["spec"], L["dp"], L["Kc"], L["Kd"], model=L["model"],
                           uset=L["uset"], n_samples=1, vertices=False, margin_points=40,
                           trans_points=120, plants=plants)
    assert [r["kind"] for r in S.records] == ["nominal", "sample"]
    nom = S.records[0]
    # the nominal member is the design plant's own loop
    T = 20 * np.log10(L["dp"].transmissibility(L["Kd"], [0.1])[0])
    np.testing.assert_allclose(nom["detail"]["transmissibility_db"]["0.1"], T, atol=1e-6)
    rows = {r["key"]: r for r in R.check_requirements(None, S)}
    stable = [r for r in S.records
              if r["detail"]["sampled"]["stable"] and r["detail"]["continuous"]["stable"]]
    # frequency figures are judged over the stable members (instability is its own verdict)
    assert rows["set_t0.1_db"]["value"] == max(
        max(r["detail"]["transmissibility_db"]["0.1"]) for r in stable)
    assert rows["set_t0.1_db"]["passed"] == (rows["set_t0.1_db"]["value"] <= -20)
    assert rows["nominal_min_damping"]["passed"] == (nom["min_damping_sampled"] >= 0.2)
    assert S.envelope_db["max"].shape == (120, 6)
    assert np.all(S.envelope_db["max"] >= S.envelope_db["min"])
    assert math.isfinite(S.worst["input_alpha"]["value"])


def test_loop_files_hold_the_judged_open_loop(hinf_loop, tmp_path):
    """NAME_loop.npz / .mat: the coil commands → measurements loop with the coil lags,
    continuous (dt = 0), with its names — the same frequency response as the design's."""
    import scipy.io

    from aris_ctrl.design.job import write_loop_files

    dp = hinf_loop["dp"]
    files = write_loop_files(tmp_path, "x", dp)
    assert [f.name for f in files] == ["x_loop.npz", "x_loop.mat"]
    with np.load(files[0]) as z:
        G = ct.ss(z["A"], z["B"], z["C"], z["D"])
        assert float(z["dt"]) == 0.0
        assert list(z["input_names"]) == list(dp.command_names)
        assert list(z["output_names"]) == list(dp.measurement_names)
    m = scipy.io.loadmat(files[1])
    assert [str(np.ravel(s)[0]).strip() for s in np.ravel(m["output_names"])] == list(
        dp.measurement_names)
    ref = R.loop_plant(dp.analysis_plant(), dp)
    w = 2 * np.pi * np.array([1e-3, 0.1, 10.0])
    np.testing.assert_allclose(np.asarray(G.frequency_response(w).complex),
                               np.asarray(ref.frequency_response(w).complex), rtol=1e-12)
    assert G.nstates == dp.linear.nstates + dp.n_act  # the plant and one lag per coil


def test_cli_bad_design_file_exits_2(tmp_path, capsys):
    from aris_ctrl.cli import main

    f = tmp_path / "bad.toml"
    f.write_text('[design]\nmethod = "hinf"\nsample_rate_hz = 1000.0\n'
                 '[uncertainty]\npayload_mass = [1.2, 0.9]\n')
    assert main(["robustness", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "[uncertainty] key 'payload_mass'" in err and str(f) in err
