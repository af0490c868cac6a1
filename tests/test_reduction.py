"""Controller order reduction (aris_ctrl.design.reduction): the balanced-truncation bound,
exactness at full order, the closed loop recomputed after reduction, the design-file keys."""

from __future__ import annotations

import inspect

import control as ct
import numpy as np
import pytest

from aris_ctrl.design import reduction as rd
from aris_ctrl.design import synthesis as syn
from aris_ctrl.design.loop import hinf_norm
from aris_ctrl.design.methods import REDUCTION_OPTIONS, method_options
from aris_ctrl.design.plant import ActuatorData, SensorData, Weights, build_design_plant
from aris_ctrl.errors import SynthesisError


def _chain(m=(1.0, 2.0, 0.5, 1.5), k=(4.0, 1.0, 9.0, 2.0), c=(0.05, 0.3, 0.02, 0.1)):
    """A spring–mass chain (4 masses, 8 states), force on masses 1 and 3, positions of 2 and
    4 measured: a stable MIMO system with lightly damped modes."""
    n = len(m)
    K = np.zeros((n, n))
    Cd = np.zeros((n, n))
    for i in range(n):
        K[i, i] += k[i]
        Cd[i, i] += c[i]
        if i + 1 < n:
            K[i, i] += k[i + 1]
            Cd[i, i] += c[i + 1]
            K[i, i + 1] = K[i + 1, i] = -k[i + 1]
            Cd[i, i + 1] = Cd[i + 1, i] = -c[i + 1]
    Mi = np.diag(1.0 / np.asarray(m))
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ Cd]])
    B = np.vstack([np.zeros((n, 2)), Mi @ np.eye(n)[:, [0, 2]]])
    C = np.hstack([np.eye(n)[[1, 3]], np.zeros((2, n))])
    return ct.ss(A, B, C, np.array([[0.1, 0.0], [0.0, -0.2]]))


def _freq(sys, w):
    return np.asarray(ct.ss(sys).frequency_response(w).complex)


W_GRID = np.logspace(-2, 2, 200)


def test_balanced_truncation_obeys_the_hankel_bounds():
    """σ_{r+1} ≤ ‖K − K_r‖∞ ≤ 2 Σ_{i>r} σ_i at every order (Zhou–Doyle–Glover Thm 7.9; the
    lower bound holds for any order-r approximation)."""
    K = _chain()
    hsv = rd.hankel_singular_values(K)
    assert hsv.shape == (8,) and np.all(np.diff(hsv) <= 0)
    assert np.allclose(hsv, ct.hsvd(K), rtol=1e-8)  # slycot ab09md against ct.hsvd
    for r in range(1, 8):
        Kr, bound, _ = rd.balanced_truncation(K, r)
        assert Kr.nstates == r
        err = hinf_norm(ct.ss(K) - Kr)
        assert bound == pytest.approx(2 * hsv[r:].sum())
        assert hsv[r] * (1 - 1e-6) <= err <= bound * (1 + 1e-6), r


def test_unweighted_enns_is_plain_balanced_truncation():
    """The square-root implementation without weights gives ct.balred's (slycot ab09ad)
    reduced model."""
    K = _chain()
    for r in (2, 5):
        Kr, s = rd.weighted_balanced_truncation(K, r)
        assert np.allclose(s, rd.hankel_singular_values(K), rtol=1e-6)
        ref = ct.balred(K, r)
        assert np.allclose(_freq(Kr, W_GRID), _freq(ref, W_GRID), rtol=1e-6, atol=1e-9)


def test_reducing_to_full_order_changes_nothing():
    K = _chain()
    V = ct.ss(-2.0 * np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2)))
    W = ct.ss([[-0.5]], [[1.0, 1.0]], [[1.0], [3.0]], np.zeros((2, 2)))
    for weights in ((None, None), (V, None), (V, W)):
        Kr, _ = rd.weighted_balanced_truncation(K, 8, *weights)
        assert Kr.nstates == 8
        assert np.allclose(_freq(Kr, W_GRID), _freq(K, W_GRID), rtol=1e-8, atol=1e-12)
    Kr, bound, _ = rd.balanced_truncation(K, 8)
    assert bound == 0.0 and np.allclose(_freq(Kr, W_GRID), _freq(K, W_GRID))


def test_unstable_poles_are_kept_exactly():
    K = ct.parallel(_chain(), ct.ss([[0.7]], [[1.0, 0.5]], [[1.0], [2.0]], np.zeros((2, 2))))
    Kr, s = rd.weighted_balanced_truncation(K, 4)
    ev = np.linalg.eigvals(Kr.A)
    assert Kr.nstates == 4 and len(s) == 8
    assert np.min(np.abs(ev - 0.7)) < 1e-10 and np.sum(ev.real > 0) == 1
    # the stable part is the chain's own order-3 truncation: K − K_r is stable and small
    err = hinf_norm(ct.ss(_chain()) - rd.weighted_balanced_truncation(_chain(), 3)[0])
    diff = _freq(ct.ss(K) - Kr, W_GRID)
    assert np.abs(diff).max() <= err * (1 + 1e-6)
    with pytest.raises(SynthesisError, match="unstable"):
        rd.weighted_balanced_truncation(K, 0)


@pytest.fixture(scope="module")
def compact(nominal_plant, nominal_model):
    """The 18-state compact ARIS design plant and its H∞ controller at 1.2 γ_opt (the
    central controller has unstable poles: the stable/unstable split is exercised)."""
    from aris_ctrl.analysis.linearize import linearize

    G = linearize(nominal_plant, stiffness=0.001, dist_point=(0.0, 0.0, 0.0))
    dp = build_design_plant(G, nominal_model, ActuatorData(), SensorData(gap_noise=1e-4),
                            weights=Weights(accel_order=0, accel_hf_gain=3.0, effort=0.1))
    return dp, syn.hinf(dp, suboptimality=1.2)


def _sweep_norm(CL, n=4000):
    """max σ of the closed loop over a dense grid (a lower bound of the H∞ norm)."""
    w = np.logspace(-4, 5, n)
    H = np.asarray(CL.frequency_response(w).complex)
    return max(np.linalg.svd(H[:, :, k], compute_uv=False)[0] for k in range(len(w)))


def test_reduced_norm_is_recomputed_on_the_full_plant(compact):
    dp, res = compact
    full = res.hinf
    n = res.controller.nstates
    for weighting in ("none", "input"):
        rc = rd.reduce_controller(dp.P, res.controller, dp.nmeas, dp.ncon, n - 2, weighting)
        assert rc.order == n - 2 and rc.full_hinf == pytest.approx(full, rel=1e-6)
        CL = dp.P.lft(rc.controller, nu=dp.ncon, ny=dp.nmeas)
        assert rc.stable == bool(np.linalg.eigvals(CL.A).real.max() < 0)
        assert rc.stable
        sweep = _sweep_norm(CL)
        assert sweep <= rc.hinf * (1 + 1e-6) and sweep >= rc.hinf * (1 - 2e-3)
        assert rc.hinf != pytest.approx(full, rel=1e-4)  # the reduction did change it
    # plain truncation far enough destabilises the loop, and says so
    bad = rd.reduce_controller(dp.P, res.controller, dp.nmeas, dp.ncon, n - 6, "none")
    assert not bad.stable and bad.hinf == np.inf


def test_synthesize_reduces_and_recomputes(compact):
    dp, res = compact
    n = res.controller.nstates
    red = syn.synthesize(dp, "hinf", suboptimality=1.2, controller_order=n - 3)
    rc = rd.reduce_controller(dp.P, res.controller, dp.nmeas, dp.ncon, n - 3)
    assert red.controller.nstates == n - 3
    assert red.hinf == pytest.approx(rc.hinf, rel=1e-6)
    assert red.gamma == res.gamma and red.solver["hinf_full_order"] == pytest.approx(res.hinf)
    assert red.solver["controller_order_full"] == n
    with pytest.raises(SynthesisError, match="does not stabilise"):
        syn.synthesize(dp, "hinf", suboptimality=1.2, controller_order=n - 9)
    with pytest.raises(SynthesisError, match="output-feedback"):
        syn.synthesize(dp, "lqr", controller_order=3)


def test_smallest_order_is_the_smallest_that_passes(compact):
    dp, res = compact
    n = res.controller.nstates
    tol = 0.02
    out = rd.smallest_order(dp, res.controller, tolerance=tol, margins=False)
    ch = out["chosen"]
    assert ch.order < n and ch.stable and ch.hinf <= (1 + tol) * res.hinf
    tried = [r for r in out["rows"] if "meets" in r]
    assert all(not r["meets"] for r in tried if r["order"] < ch.order)
    assert all(r["order"] <= ch.order for r in out["rows"])
    # the order below the chosen one really fails (recomputed independently)
    below = rd.reduce_controller(dp.P, res.controller, dp.nmeas, dp.ncon, ch.order - 1)
    assert not (below.stable and below.hinf <= (1 + tol) * res.hinf)


def test_reduction_keys_are_synthesize_keywords_with_their_defaults():
    params = inspect.signature(syn.synthesize).parameters
    for opt in REDUCTION_OPTIONS:
        assert params[opt.name].default == opt.default
    table = {"suboptimality": 1.2, "controller_order": 32.0, "delay_samples": 1.0}
    assert method_options("hinf", table) == {"suboptimality": 1.2, "controller_order": 32.0}
    assert method_options("lqg", table) == {"controller_order": 32.0}


def test_a_design_file_takes_the_reduction_keys(tmp_path):
    from aris_ctrl.design.spec import designs_dir, load_design
    from aris_ctrl.errors import DesignFileError

    text = (designs_dir() / "hinf_default.toml").read_text().replace(
        'model = "../models/', f'model = "{designs_dir().parent}/models/', 1)
    f = tmp_path / "d.toml"
    f.write_text(text.replace("[synthesis]\n", "[synthesis]\ncontroller_order = 32\n", 1))
    spec = load_design(f)
    assert method_options(spec.method, spec.synthesis, f)["controller_order"] == 32
    f.write_text(text.replace("[synthesis]\n", "[synthesis]\ncontroller_order = -1\n", 1))
    with pytest.raises(DesignFileError) as e:
        load_design(f)
    assert e.value.key == "controller_order"
