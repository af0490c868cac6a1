"""H∞ loop shaping (aris_ctrl.design.loopshaping): closed-form optimum, achieved vs claimed
margin, and the loop-at-a-time margins the NCF margin guarantees."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from aris_ctrl.design.loopshaping import margin_bounds, ncf_controller, ncf_margin
from aris_ctrl.errors import SynthesisError


def _siso(num, den):
    G = ct.ss(ct.tf(num, den))
    return ct.ss(G.A, G.B, G.C, np.zeros_like(G.D))


def test_integrator_optimum_in_closed_form():
    """G = 1/s: X = Z = 1, so γ_min = √(1 + 1) = √2 (b_max = 1/√2); the central controller at
    γ achieves a margin between 1/γ and b_max."""
    G = _siso([1.0], [1.0, 0.0])
    for s in (1.01, 1.2, 2.0):
        K, gmin, g = ncf_controller(G, s)
        assert gmin == pytest.approx(math.sqrt(2.0), rel=1e-12)
        assert g == pytest.approx(s * math.sqrt(2.0), rel=1e-12)
        b = ncf_margin(G, K)
        assert 1.0 / g * (1 - 1e-6) <= b <= 1.0 / math.sqrt(2.0) * (1 + 1e-6)


@pytest.mark.parametrize("num, den", [([1.0, 2.0], [1.0, -1.0, 4.0]),   # unstable, min. phase
                                      ([-1.0, 3.0], [1.0, 0.5, 2.0]),   # right-half-plane zero
                                      ([4.0], [1.0, 1.0, 0.0])])        # type 1, 2 poles
def test_achieved_margin_and_what_it_guarantees(num, den):
    """b(G, K∞) ≥ 1/γ from the closed loop itself, and the loop's classic gain and phase
    margins (control.margin, an independent computation) meet the bounds b implies."""
    G = _siso(num, den)
    K, gmin, g = ncf_controller(G, 1.1)
    b = ncf_margin(G, K)
    assert b >= 1.0 / g * (1 - 1e-6)
    assert b <= 1.0 / gmin * (1 + 1e-6)
    gm_bound, pm_bound = margin_bounds(b)
    L = -K * G  # positive-feedback controller: the negative-feedback return ratio is −K G
    gm, pm, _, _ = ct.margin(L)
    gm_db = math.inf if not np.isfinite(gm) else abs(20 * math.log10(gm))
    assert gm_db >= gm_bound * (1 - 1e-6)
    assert abs(pm) >= pm_bound * (1 - 1e-6)
    # the closed loop is stable
    CL = ct.feedback(G, K, sign=+1)
    assert np.max(np.linalg.eigvals(CL.A).real) < 0


def test_two_by_two_plant_margin():
    """A coupled 2 × 2 plant: the achieved margin is at least the claimed one."""
    A = np.array([[-1.0, 2.0], [0.0, 0.5]])
    B = np.eye(2)
    C = np.array([[1.0, 0.0], [1.0, 1.0]])
    G = ct.ss(A, B, C, np.zeros((2, 2)))
    K, gmin, g = ncf_controller(G, 1.2)
    assert 1.0 / g * (1 - 1e-6) <= ncf_margin(G, K) <= 1.0 / gmin * (1 + 1e-6)


def test_bad_input_is_a_synthesis_error():
    G = ct.ss(ct.tf([1.0, 1.0], [1.0, 2.0]))  # biproper
    with pytest.raises(SynthesisError, match="strictly proper"):
        ncf_controller(G)
    with pytest.raises(SynthesisError, match="suboptimality"):
        ncf_controller(_siso([1.0], [1.0, 0.0]), 1.0)
    with pytest.raises(SynthesisError):
        margin_bounds(1.5)


@pytest.fixture(scope="module")
def aris_design_plant(nominal_plant, nominal_model):
    from aris_ctrl.analysis.linearize import linearize
    from aris_ctrl.design.spec import design_plant, designs_dir, load_design

    spec = load_design(designs_dir() / "hinf_default.toml")
    G = linearize(nominal_plant, stiffness=0.001, dist_point=(0.0, 0.0, 0.0))
    return spec, design_plant(spec, G, nominal_model)


def test_control_path_is_the_design_plants_u_to_y(aris_design_plant):
    """Dropping the weights' states (which y does not see) changes no transfer function."""
    from aris_ctrl.design.loopshaping import control_path

    _, dp = aris_design_plant
    G = control_path(dp)
    nw, nz = dp.P.ninputs - dp.ncon, dp.P.noutputs - dp.nmeas
    Pyu = dp.P[nz:, nw:]
    assert G.nstates < dp.P.nstates
    w = 2 * np.pi * np.array([1e-3, 0.05, 1.0, 30.0, 400.0])
    H1 = np.asarray(G.frequency_response(w).complex)
    H2 = np.asarray(Pyu.frequency_response(w).complex)
    assert np.abs(H1 - H2).max() <= 1e-8 * np.abs(H2).max()


def test_shipped_loop_shaping_design_achieves_its_margin(aris_design_plant):
    """hinf_default (loop_shaping = true): the controller stabilises the design plant and the
    NCF margin recomputed from its shaped loop is at least the 1/γ it was built for."""
    from aris_ctrl.design import synthesis as syn
    from aris_ctrl.design.methods import method_options

    spec, dp = aris_design_plant
    opts = method_options("hinf", spec.synthesis)
    assert opts["loop_shaping"] is True
    r = syn.synthesize(dp, "hinf", **opts)
    s = r.solver
    assert s["ncf_gamma"] == pytest.approx(opts["suboptimality"] * s["gamma_min"], rel=1e-12)
    assert s["ncf_margin"] >= s["ncf_margin_claimed"] * (1 - 1e-6)
    assert s["max_closed_loop_real_part"] < 0
    # the NCF γ bounds the shaped loop, not the weighted plant: no γ is claimed for the norm
    # the report prints beside it, and the report says which is which
    assert r.gamma is None and r.summary()["gamma_claimed"] is None
    from aris_ctrl.report.report import ncf_line
    line = ncf_line(r.summary())
    assert f"{1.0 / s['ncf_margin']:.4f}" in line and f"{s['ncf_gamma']:.4f}" in line


def test_the_ncf_step_keeps_the_shaping_only_down_to_its_bound(aris_design_plant):
    """hinf_default's shaped plant: wherever σ(G_s) > √(γ² − 1), σ(K∞) is at least
    McFarlane and Glover's bound (controller_gain_bound), at the file's γ and at a larger
    one; and in the isolation band (0.1–10 Hz) K∞ is well below 1 — the step takes gain out
    there, which is why the file's shaping gains are raised above robust_default's."""
    from aris_ctrl.design import synthesis as syn
    from aris_ctrl.design.loopshaping import controller_gain_bound, shaped_plant
    from aris_ctrl.design.methods import method_options, shaping_options

    spec, dp = aris_design_plant
    opts = method_options("hinf", spec.synthesis)
    Gs = shaped_plant(dp, -syn.classical(dp, **shaping_options(opts)).controller)
    f = np.logspace(-3, 2.5, 120)
    sg = np.array([np.linalg.svd(Gs(2j * np.pi * x), compute_uv=False).min() for x in f])
    band = (f >= 0.1) & (f <= 10.0)
    assert sg[band].min() > 5  # the shaping is high-gain in the band
    for sub in (opts["suboptimality"], 1.5):
        K, _, g = ncf_controller(Gs, sub)
        sk = np.array([np.linalg.svd(K(2j * np.pi * x), compute_uv=False).min() for x in f])
        bound = controller_gain_bound(sg, g)
        has = np.isfinite(bound)
        assert has[band].all()
        assert np.all(sk[has] >= bound[has] * (1 - 1e-6))
        assert sk[band].max() < 0.8
    # the bound's closed form at its ends: 0 at σ(G_s) = √(γ² − 1)⁺, 1/√(γ² − 1) as σ → ∞,
    # none below
    r = math.sqrt(g * g - 1)
    assert controller_gain_bound(r * (1 + 1e-9), g) == pytest.approx(0.0, abs=1e-8)
    assert controller_gain_bound(1e12, g) == pytest.approx(1 / r, rel=1e-9)
    assert np.isnan(controller_gain_bound(0.5 * r, g))
