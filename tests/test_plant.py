"""The ARIS nonlinear model: equilibrium, energy, closure, the truth model, one linkage
against a joint-space chain built without constraints, reduced vs full mass."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from aris_ctrl.analysis.simulate import Signal, initial_state, simulate, simulate_truth
from aris_ctrl.errors import FullExtensionError
from aris_ctrl.mechanics import kane
from aris_ctrl.mechanics.plant import build_plant

RNG = np.random.default_rng(20041101)


def test_counts(nominal_plant):
    """17 bodies, 48 coordinates, 42 constraints, A_rs 42 × 6."""
    info = nominal_plant.info
    assert (info["n_bodies"], info["n_q"], info["n_constraints"]) == (17, 48, 42)
    A = np.array(nominal_plant.constraint_matrix(np.zeros(48)))
    assert A.shape == (42, 6) and np.linalg.matrix_rank(A) == 6


@pytest.mark.parametrize("k", [0.001, 1.0])
def test_home_is_equilibrium(nominal_plant, k):
    kk, c, rd, df, phys = nominal_plant.default_parameters()
    xdot = np.array(nominal_plant.rhs(np.zeros(12), np.zeros(20), np.full(48, k), c, rd, df,
                                      phys))
    assert np.abs(xdot).max() < 1e-13


def test_constraints_give_every_chain_the_flotor_twist(nominal_plant):
    """u_r = A_rs u_s: the cross-flexure velocity of every linkage, computed through its own
    chain with the dependent joint rates, equals the flotor's rigid-body velocity there."""
    q = ca.SX.sym("q", 48)
    from aris_ctrl.mechanics.linkage import chain_kinematics, euler123

    x = initial_state(r=(0.03, -0.02, 0.04), theta=(0.02, -0.03, 0.01))
    qx = np.array(nominal_plant.inverse(x)[0]).ravel()
    us = RNG.normal(size=6) * [0.1, 0.1, 0.1, 0.02, 0.02, 0.02]
    qd = np.array(nominal_plant.joint_rates(qx, us)).ravel()
    R_H = nominal_plant.R_S_H
    p_Fo = np.array(nominal_plant.outputs(x, np.zeros(20), *nominal_plant.default_parameters()
                                          )[7]).ravel()
    R_F = R_H @ np.array(ca.evalf(euler123(ca.DM(x[3:6]))))
    v_Fo, w_F = R_H @ us[0:3], R_F @ us[3:6]
    for i, lk in enumerate(nominal_plant.model.linkages):
        fk = chain_kinematics(lk, q[6 * i:6 * i + 6])
        F1 = fk["F1"]
        J = ca.Function("J", [q], [ca.jacobian(F1, q)])
        v_chain = np.array(J(qx)) @ qd
        r = np.array(ca.Function("F1", [q], [F1])(qx)).ravel() - p_Fo
        v_rigid = v_Fo + np.cross(w_F, r)
        assert np.abs(v_chain - v_rigid).max() < 1e-12, f"actuator {i + 1}"


def _joint_space_chain(lk, flotor):
    """One linkage with the reference's speeds u = q̇ and no constraints, written from the
    reference's §4.1 prose (not from plant.CHAIN)."""
    q = ca.SX.sym("q", 6)
    u = ca.SX.sym("u", 6)
    ks = kane.KaneSystem(q, u)
    ks.kinematic_equations(u)
    S = ks.fixed_frame(ks.N, "S", lk.stator_dcm.T)
    R = ks.simprot(S, "R", 3, q[3])      # Q4 about S3
    Q = ks.simprot(R, "Q", 2, q[4])      # Q5 about R2
    P = ks.simprot(Q, "P", 1, q[5])      # Q6 about Q1: pushrod
    T = ks.simprot(P, "T", 1, q[1])      # Q2 about P1
    A = ks.simprot(T, "A", 3, q[2])      # Q3 about T3: arm
    Fi = ks.simprot(A, "Fi", 3, -q[0])   # A turns +Q1 about F3 relative to F
    F = ks.fixed_frame(Fi, "F", lk.flotor_dcm.T)
    O = ks.point("O", lk.lower_stinger.reshape(3, 1), np.zeros((3, 1)), np.zeros((3, 1)))
    A2 = ks.point_fixed_in(P, O, lk.upper_stinger)
    F1 = ks.point_fixed_in(A, A2, lk.cross_flexure)
    Fo = ks.point_fixed_in(Fi, F1, lk.flotor_com)
    ks.body("P", P, ks.point_fixed_in(P, O, lk.pushrod_com), lk.pushrod.mass, lk.pushrod.inertia)
    ks.body("A", A, ks.point_fixed_in(A, A2, lk.arm_com), lk.arm.mass, lk.arm.inertia)
    ks.body("F", F, Fo, flotor.mass, flotor.inertia)
    k = ca.SX.sym("k", 6)
    ks.generalized_force(-k * q)
    eq = ks.equations()
    return q, u, k, eq, ks, F, Fo


def test_single_linkage_equals_unconstrained_joint_space_chain(single_plant, single_model):
    """The one-linkage model (speeds = flotor twist) and the same chain with speeds = joint
    rates give the same flotor motion: twist rate = J q̈ + J̇ q̇ at random states."""
    lk = single_model.linkages[0]
    q, u, k, eq, ks, F, Fo = _joint_space_chain(lk, single_model.flotor)
    ud = ca.solve(eq.M, eq.f)
    R_H = single_plant.R_S_H
    twist = ca.vertcat(ca.mtimes(R_H.T, Fo.vel), ca.mtimes(F.R.T, F.omega))
    twist_rate = ca.vertcat(ca.mtimes(R_H.T, Fo.acc), ca.mtimes(F.R.T, F.alpha))
    twist_rate = ca.substitute(twist_rate, ks.ud, ud)
    g = ca.Function("g", [q, u, k], [twist, twist_rate])
    kk = np.array([0.3, 0.5, 0.7, 1.1, 1.3, 1.7])
    _, c, rd, df, phys = single_plant.default_parameters()
    for _ in range(10):
        qn = RNG.uniform(-0.2, 0.2, 6)
        un = RNG.uniform(-0.3, 0.3, 6)
        tw, twr = (np.array(v).ravel() for v in g(qn, un, kk))
        M, f = single_plant.dynamics(qn, tw, np.zeros(13), kk, c, rd, df, phys)
        ours = np.linalg.solve(np.array(M), np.array(f)).ravel()
        assert np.abs(ours - twr).max() <= 1e-10 * max(1.0, np.abs(twr).max())


def test_energy_conserved_over_20_s(nominal_model):
    """Damping and inputs off, moderate springs and undamped umbilicals, perturbed start:
    kinetic + spring energy constant to 1e-9 relative over 20 s."""
    umbs = tuple(dataclasses.replace(u, damping=0.0) for u in nominal_model.umbilicals)
    plant = build_plant(dataclasses.replace(nominal_model, umbilicals=umbs))
    x0 = initial_state(r=(0.04, -0.03, 0.02), theta=(0.02, 0.015, -0.02),
                       v=(0.02, 0.01, -0.015), w=(0.01, -0.005, 0.008))
    res = simulate(plant, np.linspace(0, 20, 401), {}, x0=x0,
                   integrator_options={"reltol": 1e-12, "abstol": 1e-14})
    assert res.event is None
    E = res.energy
    assert E[0] > 1e-3 and np.abs(res.kinetic).max() > 0.5 * E[0] * 0.1
    assert np.abs(E - E[0]).max() <= 1e-9 * E[0]
    # the kinetic energy ½ uᵀ M u equals the body-by-body sum ½ m v² + ½ ω·Iω
    for k in range(0, len(res.t), 50):
        T = float(plant.kinetic_energy(res.q[k], res.x[k, 6:12], plant.nominal_physical()))
        assert T == pytest.approx(res.kinetic[k], rel=1e-12)


def test_closure_held_over_100_s(nominal_plant):
    """Every chain closes to ≤ 1e-10 ft over 100 s of forced motion (moderate springs)."""
    inputs = {"fd_x": Signal.sine(1.0, 0.7), "fd_z": Signal.sine(0.5, 1.9, 0.3),
              "td_y": Signal.constant(0.2)}
    res = simulate(nominal_plant, np.linspace(0, 100, 1001), inputs)
    assert res.event is None and len(res.t) == 1001
    assert np.abs(res.r).max() > 0.01  # it moved
    assert res.closure.max() <= 1e-10


def test_reduced_mass_without_springs_equals_truth(nominal_model, truth):
    """With the link masses, springs and umbilicals gone, the 48-coordinate model is the
    free rack."""
    reduced_plant = build_plant(nominal_model.without_umbilicals().reduced_mass())
    t = np.linspace(0, 3.0, 151)
    inputs = {"fd_x": Signal.constant(1.0), "fd_y": Signal.sine(0.5, 0.7),
              "td_z": Signal.constant(0.3)}
    res = simulate(reduced_plant, t, inputs, stiffness=0.0)
    ref = simulate_truth(truth, t, inputs)
    assert res.event is None
    assert np.abs(res.x - ref.x).max() <= 1e-8 * np.abs(ref.x).max()


def test_negligible_springs_force_through_com_tracks_truth(low_model, truth, k_low):
    """Negligible springs, 1 lbf through the mass centre: the full model follows the truth
    model within the links' share of the mass (1.5 %) — and the links are felt (> 0.1 %)."""
    plant = build_plant(low_model.without_umbilicals())
    t = np.linspace(0, 4.0, 201)
    res = simulate(plant, t, {"fd_x": 1.0}, stiffness=k_low, dist_point=(0, 0, 0))
    ref = simulate_truth(truth, t, {"fd_x": 1.0}, dist_point=(0, 0, 0))
    dev = np.abs(res.r - ref.r).max() / np.abs(ref.r).max()
    ratio = low_model.linkage_mass() / low_model.total_mass()
    assert 1e-3 < dev < ratio


def test_reduced_and_full_mass_agree_on_a_slow_input(nominal_plant, reduced_plant,
                                                     nominal_model):
    t = np.linspace(0, 30, 301)
    inputs = {"fd_x": Signal.sine(0.5, 0.1), "td_z": Signal.sine(0.2, 0.1)}
    a = simulate(nominal_plant, t, inputs)
    b = simulate(reduced_plant, t, inputs)
    ratio = nominal_model.linkage_mass() / nominal_model.total_mass()
    dev = np.abs(a.x[:, :6] - b.x[:, :6]).max() / np.abs(a.x[:, :6]).max()
    assert dev < ratio


def test_full_extension_stops_the_run(low_model, k_low):
    """Figure 2's constant force drives a linkage to its singular configuration: the run
    stops there, names the actuator, and holds no NaN; 'raise' raises."""
    plant = build_plant(low_model.without_umbilicals())
    t = np.linspace(0, 10, 201)
    res = simulate(plant, t, {"fd_x": 1.0}, stiffness=k_low)
    ev = res.event
    assert ev is not None and 1 <= ev.actuator <= 8 and 2.0 < ev.time < 10.0
    assert abs(ev.transmission) == pytest.approx(0.05, abs=1e-6)
    assert res.t[-1] <= ev.time and np.all(np.isfinite(res.x))
    assert np.abs(res.transmission).min() >= 0.05
    with pytest.raises(FullExtensionError, match=f"actuator {ev.actuator}"):
        simulate(plant, t, {"fd_x": 1.0}, stiffness=k_low, on_full_extension="raise")
