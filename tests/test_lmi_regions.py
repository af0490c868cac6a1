"""What Riccati cannot do (aris_ctrl.design.lmi_regions): regional pole placement with the
H∞ objective, multi-model design with a common certificate, mixed H2/H∞ — on 2-state plants
whose answers are known."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from aris_ctrl.design import lmi_regions as lr
from aris_ctrl.design.loop import h2_norm, hinf_norm
from aris_ctrl.errors import DesignFileError


def _toy(a: float = 0.0, b: float = 1.0) -> ct.StateSpace:
    """x1'' = (a − 1) x1 − 0.2 x1' + w + b u;  z = [x1; 0.1 u];  y = x1 + 0.1 v."""
    A = np.array([[0.0, 1.0], [a - 1.0, -0.2]])
    B1 = np.array([[0.0, 0.0], [1.0, 0.0]])
    B2 = np.array([[0.0], [b]])
    C1 = np.array([[1.0, 0.0], [0.0, 0.0]])
    D12 = np.array([[0.0], [0.1]])
    C2 = np.array([[1.0, 0.0]])
    D21 = np.array([[0.0, 0.1]])
    return ct.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
                 np.block([[np.zeros((2, 2)), D12], [D21, np.zeros((1, 1))]]))


REGION = lr.PoleRegion(sigma=0.5, zeta=0.7, omega_max=5.0)


def test_region_membership_is_geometry():
    r = REGION
    assert r.contains([-1.0, -2 + 1j])
    assert not r.contains([-0.4])  # Re λ > −σ
    assert not r.contains([-1 + 2j])  # damping 0.447 < 0.7
    assert not r.contains([-6.0])  # |λ| > ω_max
    f = r.figures([-1 + 1j, -3.0])
    assert f["min_damping"] == pytest.approx(math.sqrt(0.5))
    assert f["max_real_part"] == -1.0 and f["max_magnitude"] == 3.0


def test_region_state_feedback_meets_the_region_and_gamma_rises():
    P = _toy()
    free = lr.region_state_feedback(P, 1, 1, None)
    assert not REGION.contains(free.poles[0])  # the unconstrained optimum is too fast
    reg = lr.region_state_feedback(P, 1, 1, REGION)
    assert REGION.contains(reg.poles[0])
    assert reg.info["gamma_star"] >= free.info["gamma_star"] * (1 - 1e-6)
    assert reg.hinf[0] <= reg.gamma * (1 + 1e-6)  # the LMI's γ bounds what is achieved
    # the poles are those of A + B2 F, computed independently
    A, B2 = P.A, P.B[:, 2:]
    assert np.allclose(np.sort_complex(np.linalg.eigvals(A + B2 @ reg.gain)),
                       np.sort_complex(reg.poles[0]))


def test_region_output_feedback_meets_the_region_and_gamma_rises():
    P = _toy()
    free = lr.region_output_feedback(P, 1, 1, None)
    assert not REGION.contains(free.poles[0], rtol=1e-4)
    reg = lr.region_output_feedback(P, 1, 1, REGION)
    assert reg.info["in_region"] == [True]
    assert REGION.contains(reg.poles[0], rtol=1e-4)
    assert reg.gamma >= free.gamma * (1 - 1e-6)
    assert reg.hinf[0] <= reg.gamma * (1 + 1e-4)
    CL = P.lft(reg.controller)
    assert hinf_norm(CL) == pytest.approx(reg.hinf[0], rel=1e-6)


def test_pole_region_from_the_design_table():
    assert lr.PoleRegion.from_table({"sigma": 0.5, "zeta": 0.7}) == lr.PoleRegion(0.5, 0.7)
    with pytest.raises(DesignFileError) as e:
        lr.PoleRegion.from_table({"zeta": 1.5}, "d.toml")
    assert e.value.table == "synthesis.pole_region" and e.value.key == "zeta"
    with pytest.raises(DesignFileError, match="omega_max"):
        lr.PoleRegion.from_table({"sigma": 2.0, "omega_max": 1.0}, "d.toml")
    with pytest.raises(DesignFileError, match="damping"):
        lr.PoleRegion.from_table({"damping": 0.5}, "d.toml")


def test_identical_vertices_give_the_single_model_answer():
    P = _toy(a=1.2)
    one = lr.multi_model_state_feedback([P], 1, 1)
    three = lr.multi_model_state_feedback([P, P, P], 1, 1)
    assert three.info["gamma_star"] == pytest.approx(one.info["gamma_star"], rel=1e-6)
    assert three.hinf[0] == pytest.approx(one.hinf[0], rel=1e-4)
    single = lr.region_state_feedback(P, 1, 1, None)
    assert single.info["gamma_star"] == pytest.approx(one.info["gamma_star"], rel=1e-6)


def test_multi_model_stabilises_where_the_nominal_gain_fails():
    nominal, weak = _toy(a=1.2), _toy(a=1.2, b=0.002)
    nom = lr.region_state_feedback(nominal, 1, 1, None)
    A, B2 = weak.A, weak.B[:, 2:]
    assert np.linalg.eigvals(A + B2 @ nom.gain).real.max() > 0  # fails at the weak vertex
    mm = lr.multi_model_state_feedback([nominal, weak], 1, 1)
    for P, hn in zip((nominal, weak), mm.hinf, strict=True):
        assert np.linalg.eigvals(P.A + P.B[:, 2:] @ mm.gain).real.max() < 0
        assert hn <= mm.gamma * (1 + 1e-6)  # one certificate bounds every vertex
    # a plant between the vertices (b = 0.5) is covered by the hull guarantee
    mid = _toy(a=1.2, b=0.5)
    Acl = mid.A + mid.B[:, 2:] @ mm.gain
    assert np.linalg.eigvals(Acl).real.max() < 0
    Bw, C1, D12 = mid.B[:, :2], mid.C[:2], mid.D[:2, 2:]
    assert hinf_norm(ct.ss(Acl, Bw, C1 + D12 @ mm.gain, np.zeros((2, 2)))) <= mm.gamma


def test_a_solution_whose_gamma_does_not_bound_the_achieved_norm_is_no_certificate(
        monkeypatch):
    """A solver's "optimal_inaccurate" answer is kept only when it is a certificate: the
    multi-model gain of two toy vertices, with the LMI's γ replaced by one 5 % below what
    the gain achieves (as SCS returned on three ARIS vertices), is refused with the figures;
    the true γ passes the same check."""
    plants = [_toy(a=1.2), _toy(a=1.2, b=0.5)]
    good = lr.multi_model_state_feedback(plants, 1, 1)
    assert max(good.hinf) <= good.gamma * (1 + lr.CERTIFICATE_RTOL)
    real = lr._state_feedback  # noqa: SLF001 - the solver's answer, falsified below

    def inaccurate(vertices, **kw):
        Fs, _gam, h2b, info = real(vertices, **kw)
        return Fs, 0.95 * max(good.hinf), h2b, {**info, "status": "optimal_inaccurate"}

    monkeypatch.setattr(lr, "_state_feedback", inaccurate)
    with pytest.raises(lr.SynthesisError, match="no certificate") as e:
        lr.multi_model_state_feedback(plants, 1, 1)
    assert e.value.status == "certificate" and "optimal_inaccurate" in str(e.value)


def test_multi_model_output_feedback_certificate_bounds_every_vertex():
    verts = [_toy(a=0.5), _toy(a=0.5, b=0.7), _toy(a=0.5, b=1.4)]
    res = lr.multi_model_output_feedback(verts, 1, 1)
    cert = res.info["certificate"]
    assert cert["certified"] and res.gamma is not None
    for P, hn in zip(verts, res.hinf, strict=True):
        assert math.isfinite(hn)
        assert hinf_norm(P.lft(res.controller)) == pytest.approx(hn, rel=1e-6)
        assert hn <= res.gamma * (1 + 1e-4)


def _lqr_h2(P, w_idx):
    A, B = P.A, P.B
    Bw, B2, C1, D12 = B[:, w_idx], B[:, 2:], P.C[:2], P.D[:2, 2:]
    _K, S, _ = ct.lqr(A, B2, C1.T @ C1, D12.T @ D12, C1.T @ D12)
    return math.sqrt(np.trace(Bw.T @ S @ Bw))


def test_mixed_h2_hinf_inactive_bound_is_lqr_and_active_bound_holds():
    """Khargonekar–Rotea: with no (or a loose) H∞ bound the optimum is the H2-optimal state
    feedback (the LQR cost √tr(B₂ᵀSB₂)); with an active bound it holds and H2 rises."""
    for stiff in (-15.0, -200.0):  # plants the LMI frequency-scales (ω₀ = 4, 16)
        Pf = _toy(a=stiff)
        fr = lr.mixed_h2_hinf_state_feedback(Pf, 1, 1, [0], [0, 1], None)
        assert fr.info["omega0"] != 1.0
        assert fr.h2_bound == pytest.approx(_lqr_h2(Pf, [0]), rel=1e-4)
        assert fr.h2[0] == pytest.approx(_lqr_h2(Pf, [0]), rel=1e-4)
    P = _toy()
    lqr_cost = _lqr_h2(P, [0])
    free = lr.mixed_h2_hinf_state_feedback(P, 1, 1, [0], [0, 1], None)
    assert free.h2[0] == pytest.approx(lqr_cost, rel=1e-4)
    assert free.h2_bound == pytest.approx(lqr_cost, rel=1e-4)
    loose = lr.mixed_h2_hinf_state_feedback(P, 1, 1, [0], [0, 1], 10 * free.hinf[0])
    assert loose.h2[0] == pytest.approx(lqr_cost, rel=1e-3)
    bound = 0.8 * free.info["hinf_channel"]  # the H2-optimal gain violates it
    act = lr.mixed_h2_hinf_state_feedback(P, 1, 1, [0], [0, 1], bound)
    assert act.info["hinf_channel"] <= bound * (1 + 1e-6)
    assert act.h2[0] > lqr_cost * (1 + 1e-3)
    assert act.h2[0] <= act.h2_bound * (1 + 1e-6)
    CL = ct.ss(P.A + P.B[:, 2:] @ act.gain, P.B[:, :1], P.C[:2] + P.D[:2, 2:] @ act.gain,
               np.zeros((2, 1)))
    assert h2_norm(CL) == pytest.approx(act.h2[0], rel=1e-6)


def test_pole_region_method_from_a_design_file(tmp_path):
    """``method = "hinf_lmi_region"`` with ``[synthesis.pole_region]``: the table is checked
    where it is read, and the method reaches the LMI through synthesize()."""
    from aris_ctrl.design import synthesis as syn
    from aris_ctrl.design.lmi import design_plant_from_ss
    from aris_ctrl.design.methods import method_options
    from aris_ctrl.design.spec import designs_dir, load_design

    text = (designs_dir() / "hinf_default.toml").read_text().replace(
        'model = "../models/', f'model = "{designs_dir().parent}/models/', 1).replace(
        'method = "hinf"', 'method = "hinf_lmi_region"', 1)
    # the shipped file's [synthesis] holds hinf's own options: keep only the common one
    head, rest = text.split("\n[synthesis]\n", 1)
    tail = rest[rest.index("\n[", 0):]
    text = head + "\n[synthesis]\ndelay_samples = 1.0\n" + tail
    f = tmp_path / "d.toml"
    f.write_text(text + "\n[synthesis.pole_region]\nsigma = 0.5\nzeta = 0.7\nomega_max = 5.0\n")
    spec = load_design(f)
    opts = method_options(spec.method, spec.synthesis, f)
    assert opts["pole_region"] == {"sigma": 0.5, "zeta": 0.7, "omega_max": 5.0}
    res = syn.synthesize(design_plant_from_ss(_toy(), 1, 1), spec.method, **opts)
    assert res.solver["in_region"] and REGION.contains(np.linalg.eigvals(res.closed_loop.A),
                                                       rtol=1e-4)
    assert res.hinf <= res.gamma * (1 + 1e-4)
    f.write_text(text + "\n[synthesis.pole_region]\nzeta = 1.2\n")
    with pytest.raises(DesignFileError) as e:
        load_design(f)
    assert e.value.table == "synthesis.pole_region" and e.value.key == "zeta"


def test_mixed_h2_hinf_method_from_a_design_file(tmp_path):
    """``method = "h2_hinf_lmi_state"`` with ``[synthesis.h2_channel]``: read and checked with
    the file, reaches the LMI through synthesize(); no bound gives the LQR cost of the channel
    (Khargonekar–Rotea), an active bound holds on the achieved closed loop and costs H2."""
    from aris_ctrl.design import synthesis as syn
    from aris_ctrl.design.lmi import design_plant_from_ss
    from aris_ctrl.design.methods import method_options
    from aris_ctrl.design.spec import designs_dir, load_design
    from aris_ctrl.errors import SynthesisError

    text = (designs_dir() / "hinf_default.toml").read_text().replace(
        'model = "../models/', f'model = "{designs_dir().parent}/models/', 1).replace(
        'method = "hinf"', 'method = "h2_hinf_lmi_state"', 1)
    head, rest = text.split("\n[synthesis]\n", 1)
    tail = rest[rest.index("\n[", 0):]
    channel = '\n[synthesis.h2_channel]\ninputs = ["w0"]\noutputs = ["z0", "z1"]\n'
    f = tmp_path / "d.toml"
    P = _toy()
    dp = design_plant_from_ss(P, 1, 1)
    lqr_cost = _lqr_h2(P, [0])
    results = {}
    for bound in (0.0, None):
        if bound is None:  # 80 % of what the H2-optimal gain achieves: active
            bound = 0.8 * results[0.0].hinf
        f.write_text(head + f"\n[synthesis]\nhinf_bound = {bound!r}\n" + tail + channel)
        spec = load_design(f)
        opts = method_options(spec.method, spec.synthesis, f)
        assert opts["h2_channel"] == {"inputs": ["w0"], "outputs": ["z0", "z1"]}
        results[bound] = res = syn.synthesize(dp, spec.method, **opts)
        assert res.state_feedback and res.norm_type == "2"
        assert res.solver["h2_inputs"] == ["w0"] and res.solver["h2_outputs"] == ["z0", "z1"]
        CL = ct.ss(P.A + P.B[:, 2:] @ res.controller.D, P.B[:, :1],
                   P.C[:2] + P.D[:2, 2:] @ res.controller.D, np.zeros((2, 1)))
        assert h2_norm(CL) == pytest.approx(res.norm, rel=1e-6)
        assert res.norm <= res.solver["h2_bound"] * (1 + 1e-6)
    free, act = results[0.0], results[bound]
    assert free.gamma is None and free.norm == pytest.approx(lqr_cost, rel=1e-4)
    assert act.gamma == bound and act.hinf <= bound * (1 + 1e-6)
    assert act.norm > lqr_cost * (1 + 1e-3)
    f.write_text(head + "\n[synthesis]\n" + tail + '\n[synthesis.h2_channel]\ninputs = "w0"\n')
    with pytest.raises(DesignFileError) as e:
        load_design(f)
    assert e.value.table == "synthesis.h2_channel" and e.value.key == "inputs"
    with pytest.raises(SynthesisError, match="w_as_x"):
        syn.h2_hinf_lmi_state(dp, h2_channel={"inputs": ["w_as_x"]})
