"""Physical parameters as symbols of the equations: the Kane engine with a symbolic mass and
inertia, checked against the hand-written mass matrix of a free rigid body."""

from __future__ import annotations

import casadi as ca
import numpy as np

from aris_ctrl.mechanics.kane import KaneSystem, rot

RNG = np.random.default_rng(13)


def test_kane_engine_takes_a_symbolic_mass_and_inertia():
    """A free body with speeds ``[v (N axes); ω (body axes)]`` has the mass matrix
    ``blockdiag(m I, J)`` whatever its orientation, and no velocity-product force in v; with
    m and J symbols of the equations, evaluated at random values."""
    q = ca.SX.sym("q", 6)  # position (3), body 1-2-3 angles (3)
    u = ca.SX.sym("u", 6)
    m = ca.SX.sym("m")
    Jv = ca.SX.sym("J", 6)  # I11, I22, I33, I12, I23, I31
    J = ca.vertcat(ca.horzcat(Jv[0], Jv[3], Jv[5]), ca.horzcat(Jv[3], Jv[1], Jv[4]),
                   ca.horzcat(Jv[5], Jv[4], Jv[2]))
    ks = KaneSystem(q, u)
    R = ca.mtimes([rot(1, q[3]), rot(2, q[4]), rot(3, q[5])])
    E = ca.horzcat(*[ca.vertcat(W[2, 1], W[0, 2], W[1, 0]) for W in
                     (ca.mtimes(R.T, ca.jacobian(ca.vec(R), q[k]).reshape((3, 3)))
                      for k in range(3, 6))])  # ω_body = E θ̇
    ks.kinematic_equations(ca.vertcat(u[0:3], ca.solve(E, u[3:6])))
    B = ks.frame("B", R, ca.mtimes(R, u[3:6]), ca.mtimes(R, ks.ud[3:6]))
    P = ks.point("P", q[0:3], u[0:3], ks.ud[0:3])
    ks.body("B", B, P, m, J)
    eq = ks.equations()
    F = ca.Function("F", [q, u, m, Jv], [eq.M, eq.f, ks.kinetic_energy()])
    for _ in range(5):
        qn, un = RNG.uniform(-1, 1, 6), RNG.uniform(-1, 1, 6)
        mn = RNG.uniform(1, 3)
        A = RNG.normal(size=(3, 3))
        Jn = A @ A.T + np.eye(3)
        Jp = [Jn[0, 0], Jn[1, 1], Jn[2, 2], Jn[0, 1], Jn[1, 2], Jn[2, 0]]
        M, f, T = (np.array(v) for v in F(qn, un, mn, Jp))
        expected = np.zeros((6, 6))
        expected[:3, :3] = mn * np.eye(3)
        expected[3:, 3:] = Jn
        assert np.abs(M - expected).max() <= 1e-14 * np.abs(expected).max()
        w = un[3:]
        # Euler: J ω̇ = −ω × J ω; no force on the mass centre
        assert np.abs(f.ravel() - np.r_[np.zeros(3), -np.cross(w, Jn @ w)]).max() <= 1e-13
        T_hand = 0.5 * mn * un[:3] @ un[:3] + 0.5 * w @ Jn @ w
        assert abs(T.item() - T_hand) <= 1e-14 * T_hand
