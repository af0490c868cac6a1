"""Syntheses on the ARIS design plant: achieved norms, LMI vs Riccati, failures."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from aris_ctrl.design import synthesis as syn
from aris_ctrl.design.lmi import design_plant_from_ss
from aris_ctrl.design.loop import hinf_norm
from aris_ctrl.design.plant import (
    ActuatorData,
    DesignPlant,
    SensorData,
    Weights,
    build_design_plant,
    load_design_plant,
)
from aris_ctrl.design.scaling import balanced
from aris_ctrl.design.spec import design_plant, designs_dir, load_design
from aris_ctrl.errors import SynthesisError


@pytest.fixture(scope="module")
def low_linear(nominal_plant):
    """The linear ARIS model at the design stiffness ("low"), force at the mass centre."""
    from aris_ctrl.analysis.linearize import linearize

    return linearize(nominal_plant, stiffness=0.001, dist_point=(0.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def hinf_plant(low_linear, nominal_model) -> DesignPlant:
    """The design plant of designs/hinf_default.toml."""
    spec = load_design(designs_dir() / "hinf_default.toml")
    return design_plant(spec, low_linear, nominal_model)


@pytest.fixture(scope="module")
def compact_plant(low_linear, nominal_model) -> DesignPlant:
    """The ARIS design plant with a constant performance weight (18 states: 12 rigid-body,
    6 coil lags) — small enough for the output-feedback LMI in a test."""
    w = Weights(accel_order=0, accel_hf_gain=3.0, effort=0.1)
    return build_design_plant(low_linear, nominal_model, ActuatorData(),
                              SensorData(gap_noise=1e-4), weights=w)


def test_design_plant_signals(hinf_plant):
    P = hinf_plant.P
    assert hinf_plant.nmeas == 12 and hinf_plant.ncon == 6
    assert P.input_labels[:6] == [f"w_{s}" for s in ("as_x", "as_y", "as_z", "als_x",
                                                     "als_y", "als_z")]
    assert P.input_labels[-6:] == ["u_x", "u_y", "u_z", "u_roll", "u_pitch", "u_yaw"]
    assert P.output_labels[:6] == ["z_acc_x", "z_acc_y", "z_acc_z", "z_alpha_x", "z_alpha_y",
                                   "z_alpha_z"]
    b = hinf_plant.blocks()
    assert np.all(b["D22"] == 0)  # the coil lag: no direct force → accelerometer path
    # regular problem: full-rank D12 and D21 (unit-density noise on every measurement)
    assert np.linalg.matrix_rank(b["D12"]) == 6 and np.linalg.matrix_rank(b["D21"]) == 12
    # 12 rigid-body + 6 coil lags + 3 × 6 acceleration weight + 6 effort weight + 6 input
    # uncertainty + 6 Padé terms of the one-sample delay
    assert P.nstates == 54
    assert P.input_labels[-12:-6] == [f"w_du_{a}" for a in ("x", "y", "z", "roll", "pitch",
                                                             "yaw")]
    assert hinf_plant.performance_slices()["w_input"] == slice(24, 30)


def test_design_plant_export_roundtrip(hinf_plant, tmp_path):
    files = hinf_plant.export(tmp_path / "P")
    assert {f.suffix for f in files} == {".npz", ".mat"}
    for f in files:
        d = load_design_plant(f)
        assert d["nmeas"] == 12 and d["ncon"] == 6
        np.testing.assert_array_equal(d["P"].A, hinf_plant.P.A)
        np.testing.assert_array_equal(d["P"].D, hinf_plant.P.D)
        assert d["P"].input_labels == hinf_plant.P.input_labels
        assert d["P"].output_labels == hinf_plant.P.output_labels


def test_riccati_hinf_reports_achieved_norm(hinf_plant):
    """The norm reported is the closed loop's own (a frequency sweep agrees), never below
    the optimum sb10ad found; on this 54-state plant sb10ad's central controller at
    1.05 γ_opt misses its claim by about 26 % — which is why the claim is not what is
    reported."""
    r = syn.hinf(hinf_plant, suboptimality=1.05)
    assert r.solver["max_closed_loop_real_part"] < 0
    CL = hinf_plant.P.lft(r.controller)
    assert r.hinf == pytest.approx(hinf_norm(CL), rel=1e-9)
    w = np.logspace(-4, 4, 1500)
    # evaluated on the balanced realisation: at jω the raw 108-state closed loop loses
    # 1e-5 relative (its sweep peak came out 1.4e-5 above ab13dd's norm)
    H = balanced(CL).frequency_response(w).frdata
    sweep = max(np.linalg.svd(H[:, :, i], compute_uv=False)[0] for i in range(len(w)))
    assert sweep <= r.hinf * (1 + 1e-6) and sweep >= r.hinf * 0.99
    assert r.hinf >= r.solver["gamma_optimal"] * 0.999
    # the central controller at 1.05 γ_opt, or — where sb10ad's accuracy tests reject that
    # γ — at the first of 1.05 · 1.1^j γ_opt they accept (the documented retry)
    s = r.solver["suboptimality"]
    assert r.gamma == pytest.approx(s * r.solver["gamma_optimal"], rel=1e-12)
    assert any(s == pytest.approx(1.05 * 1.1 ** j, rel=1e-12) for j in range(6))


@pytest.fixture(scope="module")
def compact_riccati(compact_plant):
    return syn.hinf(compact_plant)


@pytest.fixture(scope="module")
def compact_lmi(compact_plant):
    return syn.hinf_lmi(compact_plant)


def test_lmi_matches_gamma_and_beats_riccati(compact_plant, compact_riccati, compact_lmi):
    """The LMI controller is verified: stabilising, its achieved norm within the γ it was
    built for, and within 0.5 % of the optimum — which the Riccati route's own controller
    reaches on this plant (so the optimum is known), and which neither method beats."""
    ric, lmi = compact_riccati, compact_lmi
    gopt = ric.solver["gamma_optimal"]
    assert ric.hinf == pytest.approx(gopt, rel=1e-4)  # on this plant sb10ad's claim holds
    assert lmi.solver["status"] == "optimal"
    assert lmi.solver["max_closed_loop_real_part"] < 0
    assert lmi.hinf <= lmi.gamma * (1 + 1e-3)
    assert gopt * (1 - 1e-4) <= lmi.hinf <= gopt * 1.005
    assert lmi.solver["gamma_star"] >= gopt * (1 - 1e-3)  # the LMI optimum is not below it
    # gain files carry the optimum each method found
    assert lmi.solver["gamma_optimal"] == lmi.solver["gamma_star"]


def _perturbed(P: ct.StateSpace, nmeas: int, ncon: int, seed: int):
    """The same problem in other coordinates: a random state similarity (orthogonal times
    diag(10^U(−1, 1))), the w, u, z and y signals reordered within their groups, and every
    entry of the data multiplied by (1 + 1e-9 ε), ε standard normal."""
    rng = np.random.default_rng(seed)
    n = P.nstates
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    T = Q @ np.diag(10.0 ** rng.uniform(-1, 1, n))
    Ti = np.linalg.inv(T)
    nw, nz = P.ninputs - ncon, P.noutputs - nmeas
    pin = np.concatenate([rng.permutation(nw), nw + rng.permutation(ncon)])
    pout = np.concatenate([rng.permutation(nz), nz + rng.permutation(nmeas)])
    data = (Ti @ P.A @ T, (Ti @ P.B)[:, pin], (P.C @ T)[pout], P.D[pout][:, pin])
    return [M * (1 + 1e-9 * rng.standard_normal(M.shape)) for M in data]


_PERTURBED_RUN = """
import json, sys
import numpy as np, control as ct
from aris_ctrl.design import synthesis as syn
from aris_ctrl.design.lmi import design_plant_from_ss
d = np.load(sys.argv[1])
P = ct.ss(d["A"], d["B"], d["C"], d["D"])
ny, nu = int(d["nmeas"]), int(d["ncon"])
r = syn.hinf_lmi(design_plant_from_ss(P, ny, nu))
print(json.dumps({"hinf": r.hinf, "gamma": r.gamma,
                  "max_re": r.solver["max_closed_loop_real_part"]}))
"""


def test_lmi_controller_does_not_depend_on_the_realisation(compact_plant, compact_riccati,
                                                          compact_lmi, tmp_path):
    """Issue 14: the reconstruction failed on an Intel machine (a destabilising controller
    at the right γ).  The same problem under perturbations that must not matter — a random
    state similarity, reordered signals, 1e-9 relative noise, and (in a subprocess) another
    OpenBLAS kernel — always gives a stabilising controller within 0.5 % of γ_opt."""
    import json
    import os
    import subprocess
    import sys

    gopt = compact_riccati.solver["gamma_optimal"]
    P, ny, nu = compact_plant.P, compact_plant.nmeas, compact_plant.ncon
    achieved = [compact_lmi.hinf]
    A, B, C, D = _perturbed(P, ny, nu, 1)
    r = syn.hinf_lmi(design_plant_from_ss(ct.ss(A, B, C, D), ny, nu))
    assert r.solver["max_closed_loop_real_part"] < 0 and r.hinf <= r.gamma * (1 + 1e-3)
    achieved.append(r.hinf)
    A, B, C, D = _perturbed(P, ny, nu, 2)
    f = tmp_path / "perturbed.npz"
    np.savez(f, A=A, B=B, C=C, D=D, nmeas=ny, ncon=nu)
    env = {**os.environ, "OPENBLAS_CORETYPE": "Haswell", "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", _PERTURBED_RUN, str(f)], env=env,
                         capture_output=True, text=True, check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["max_re"] < 0 and res["hinf"] <= res["gamma"] * (1 + 1e-3)
    achieved.append(res["hinf"])
    # (the perturbed plants' norms differ from the nominal one's by ~1e-9 only)
    assert all(gopt * (1 - 1e-4) <= h <= gopt * 1.005 for h in achieved), achieved


def test_lq_family(hinf_plant):
    lq = syn.lqr(hinf_plant)
    assert lq.state_feedback and lq.h2 == pytest.approx(lq.gamma, rel=1e-6)
    g = syn.lqg(hinf_plant)
    # LQG on P (D11 = 0) is H2-optimal: its cost is its achieved H2 norm, above the LQR cost
    assert g.h2 == pytest.approx(g.gamma, rel=1e-5)
    assert g.h2 >= lq.h2 * (1 - 1e-9)
    h = syn.h2(hinf_plant)
    assert h.h2 == pytest.approx(g.h2, rel=1e-3)


def test_state_feedback_lmi_small(compact_plant):
    """State-feedback bounded-real LMI: achieved norm equals its γ, below output feedback."""
    r = syn.hinf_lmi_state(compact_plant)
    assert abs(r.hinf - r.gamma) <= 2e-3 * r.gamma
    ric = syn.hinf(compact_plant)
    assert r.hinf <= ric.hinf * (1 + 1e-3)


def _toy(unstable_hidden: bool):
    """A 2-state plant; optionally an unstable mode that neither u nor y sees."""
    A = np.array([[0.0, 1.0], [-1.0, -0.2]])
    B1 = np.array([[0.0], [1.0]])
    B2 = np.array([[0.0], [1.0]])
    C1 = np.array([[1.0, 0.0], [0.0, 0.0]])
    D12 = np.array([[0.0], [0.1]])
    C2 = np.array([[1.0, 0.0]])
    D21 = np.array([[0.1]])
    if unstable_hidden:
        A = np.block([[A, np.zeros((2, 1))], [np.zeros((1, 2)), np.array([[0.5]])]])
        B1 = np.vstack([B1, [[1.0]]])
        B2 = np.vstack([B2, [[0.0]]])
        C1 = np.hstack([C1, [[1.0], [0.0]]])
        C2 = np.hstack([C2, [[0.0]]])
    P = ct.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
              np.block([[np.zeros((2, 1)), D12], [D21, np.zeros((1, 1))]]))
    return P


def _toy_dp(P):
    nw, nz = 1, 2
    return DesignPlant(P=P, nmeas=1, ncon=1, w_names=("w",), u_names=("u",),
                       z_names=("z1", "z2"), y_names=("y",), linear=P, measurement_names=("y",),
                       command_names=("i",), S_y=np.eye(1), S_u=np.eye(1),
                       actuators=ActuatorData(), sensors=SensorData(), disturbance=None,
                       weights=Weights(), info={"nw": nw, "nz": nz})


def test_ill_posed_raises_with_status():
    dp = _toy_dp(_toy(unstable_hidden=True))
    with pytest.raises(SynthesisError) as e:
        syn.hinf(dp)
    assert e.value.method == "hinf" and e.value.status
    with pytest.raises(SynthesisError) as e:
        syn.hinf_lmi(dp)
    assert e.value.method == "hinf_lmi" and e.value.status != "optimal"


def test_toy_lmi_equals_riccati():
    dp = _toy_dp(_toy(unstable_hidden=False))
    lmi = syn.hinf_lmi(dp, exact_gamma=True)
    ric = syn.hinf(dp)
    assert lmi.hinf <= lmi.gamma * (1 + 1e-3)
    assert lmi.hinf <= ric.hinf * (1 + 1e-3)
    assert lmi.solver["gamma_star"] <= lmi.gamma
    # within 2 % of the optimum, which sb10ad's bisection brackets from below
    assert ric.solver["gamma_optimal"] * (1 - 1e-3) <= lmi.hinf <= lmi.solver["gamma_star"] * 1.02
    assert lmi.solver["status"] == "optimal" and math.isfinite(lmi.hinf)


def test_two_step_lmi_within_two_percent_of_riccati(compact_plant, compact_riccati):
    """``decoupled=True`` (the route for the 54-state design plant, issue 14 item 2): γ₀ is
    sb10ad's bisection bound, the projection LMIs at (1 + δ)γ₀ are solved filter side first,
    then control side with R ⪰ S⁻¹; the controller is verified: stabilising, its achieved
    norm within its claim, within 2 % of γ_opt and not below it."""
    gopt = compact_riccati.solver["gamma_optimal"]
    r = syn.hinf_lmi(compact_plant, decoupled=True)
    assert r.solver["gamma_optimal"] == pytest.approx(gopt, rel=1e-12)
    assert r.solver["max_closed_loop_real_part"] < 0
    assert r.hinf <= r.gamma * (1 + 1e-3)
    assert gopt * (1 - 1e-4) <= r.hinf <= gopt * 1.02
    ok = r.solver["attempts"][-1]
    assert ok["margin"] > 0 and [s["step"] for s in ok["solve"]["steps"]] == [
        "filter margin", "filter S large", "control R, coupling"]


def test_two_step_lmi_finds_nothing_below_the_optimum():
    """The two-step LMIs are a sufficient condition: below the optimum γ (sb10ad's bound on
    a 2-state plant) they have no strictly feasible point; above it they give a verified
    controller."""
    from aris_ctrl.design.lmi import decoupled_projection, hinf_decoupled
    from aris_ctrl.design.scaling import scale_plant

    P = _toy(unstable_hidden=False)
    gopt = syn.hinf(_toy_dp(P)).solver["gamma_optimal"]
    blocks = scale_plant(P, 1, 1, frequency=True).blocks()
    try:
        below = decoupled_projection(blocks, 0.97 * gopt).margin
    except SynthesisError as exc:
        assert exc.status == "infeasible" or exc.status.startswith("infeasible")
    else:
        assert below <= 0
    K, g1, info = hinf_decoupled(P, 1, 1, gopt)
    assert g1 == pytest.approx(gopt * (1 + info["delta"]), rel=1e-12)
    assert info["hinf_check"] <= g1 * (1 + 1e-3) and info["hinf_check"] >= gopt * (1 - 1e-4)
    assert hinf_norm(P.lft(K)) == pytest.approx(info["hinf_check"], rel=1e-6)


def test_two_step_lmi_takes_known_states_out_of_the_filter_side():
    """A dynamic effort weight W(s) = 1 − 45/(s + 50) on u (one state, driven by u alone):
    the controller knows that state, S is unbounded along it, and the two-step LMI takes it
    out of S exactly (on the 54-state plant: the effort weight's 6 fast states).  The state
    is found, the completed S satisfies the full filter-side inequality, and the controller
    is verified within 2 % of γ_opt."""
    from aris_ctrl.design.lmi import decoupled_projection, hinf_decoupled, known_states
    from aris_ctrl.design.scaling import scale_plant

    T = _toy(unstable_hidden=False)
    A = np.block([[T.A, np.zeros((2, 1))], [np.zeros((1, 2)), np.array([[-50.0]])]])
    B1 = np.vstack([T.B[:, :1], [[0.0]]])
    B2 = np.vstack([T.B[:, 1:], [[1.0]]])
    C1 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -45.0]])
    C2 = np.hstack([T.C[2:], [[0.0]]])
    D12 = np.array([[0.0], [1.0]])
    P = ct.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
              np.block([[np.zeros((2, 1)), D12], [T.D[2:, :1], np.zeros((1, 1))]]))
    blocks = scale_plant(P, 1, 1, frequency=True).blocks()
    assert known_states(blocks) == [2]
    gopt = syn.hinf(_toy_dp(P)).solver["gamma_optimal"]
    sol = decoupled_projection(blocks, 1.01 * gopt)
    assert sol.margin > 0 and sol.info["full_filter_max_eig"] < 0
    assert np.linalg.eigvalsh(np.block([[sol.R, np.eye(3)], [np.eye(3), sol.S]])).min() > 0
    K, g1, info = hinf_decoupled(P, 1, 1, gopt)
    assert info["attempts"][-1]["solve"]["known_states"] == [2]
    assert gopt * (1 - 1e-4) <= info["hinf_check"] <= min(g1 * (1 + 1e-3), 1.02 * gopt)
    assert hinf_norm(P.lft(K)) == pytest.approx(info["hinf_check"], rel=1e-6)
