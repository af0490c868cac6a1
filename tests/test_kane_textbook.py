"""The Kane's-method engine (``aris_ctrl.mechanics.kane``) against textbook mechanics.

Every expected value here is written by hand from classical mechanics (Lagrange's equations,
Euler's equations, Newton–Euler for a rolling disc, plane geometry of a four-bar loop) and
evaluated with numpy; nothing expected is taken from the engine's own output.  The engine's
symbolic results are turned into CasADi functions and compared at random states.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from aris_ctrl.mechanics.kane import KaneSystem, block_solve, cross, rot

G_ACC = 9.81


# --------------------------------------------------------------------------- helpers
def _fn(ks: KaneSystem, *outs) -> ca.Function:
    """A CasADi function (q, u, ud, t) -> outs of the engine's expressions."""
    return ca.Function("f", [ks.q, ks.u, ks.ud, ks.t], [ca.SX(o) for o in outs])


def _ev(F: ca.Function, q, u, ud=None, t=0.0):
    ud = np.zeros(F.size1_in(2)) if ud is None else ud
    res = F(np.asarray(q, float), np.asarray(u, float), np.asarray(ud, float), float(t))
    res = res if isinstance(res, tuple | list) else [res]
    return [np.array(r, dtype=float) for r in res]


def _assert_rel(actual, expected, tol, what=""):
    """max |actual − expected| ≤ tol · max |expected| (a norm-wise relative error)."""
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    assert actual.shape == expected.shape, f"{what}: shape {actual.shape} != {expected.shape}"
    scale = max(np.max(np.abs(expected)), 1e-300)
    err = np.max(np.abs(actual - expected)) / scale
    assert err <= tol, f"{what}: relative error {err:.3e} > {tol:.1e}"


def _Rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _Ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _Rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


# ============================================================== 1. double pendulum
def _double_pendulum(kind, m1, m2, L1, L2):
    q, u = ca.SX.sym("q", 2), ca.SX.sym("u", 2)
    ks = KaneSystem(q, u)
    ks.kinematic_equations(u)
    A = ks.simprot(ks.N, "A", 3, q[0])
    if kind == "particles-relative":
        B = ks.simprot(A, "B", 3, q[1])  # q2 measured from link 1
        P1 = ks.point_fixed_in(A, ks.origin, [0, -L1, 0], "P1")
        P2 = ks.point_fixed_in(B, P1, [0, -L2, 0], "P2")
        ks.particle("P1", P1, m1)
        ks.particle("P2", P2, m2)
        ks.force(P1, [0, -m1 * G_ACC, 0])
        ks.force(P2, [0, -m2 * G_ACC, 0])
    else:  # uniform rods, absolute angles from the downward vertical
        B = ks.simprot(ks.N, "B", 3, q[1])
        G1 = ks.point_fixed_in(A, ks.origin, [0, -L1 / 2, 0], "G1")
        P1 = ks.point_fixed_in(A, ks.origin, [0, -L1, 0], "P1")
        G2 = ks.point_fixed_in(B, P1, [0, -L2 / 2, 0], "G2")
        # a slender rod along its y axis: m L²/12 about x and z; a thickness term about y
        ks.body("rod1", A, G1, m1, np.diag([m1 * L1**2 / 12, 0.01 * m1, m1 * L1**2 / 12]))
        ks.body("rod2", B, G2, m2, np.diag([m2 * L2**2 / 12, 0.02 * m2, m2 * L2**2 / 12]))
        ks.force(G1, [0, -m1 * G_ACC, 0])
        ks.force(G2, [0, -m2 * G_ACC, 0])
    return ks


def _lagrange_particles_relative(q, qd, m1, m2, L1, L2, g=G_ACC):
    """Lagrange: T = ½(m1+m2)L1²q̇1² + ½m2L2²(q̇1+q̇2)² + m2L1L2 cos q2 q̇1(q̇1+q̇2),
    V = −(m1+m2)gL1 cos q1 − m2gL2 cos(q1+q2)."""
    c2, h = np.cos(q[1]), m2 * L1 * L2 * np.sin(q[1])
    M = np.array([
        [(m1 + m2) * L1**2 + m2 * L2**2 + 2 * m2 * L1 * L2 * c2, m2 * L2**2 + m2 * L1 * L2 * c2],
        [m2 * L2**2 + m2 * L1 * L2 * c2, m2 * L2**2],
    ])
    dV = np.array([
        (m1 + m2) * g * L1 * np.sin(q[0]) + m2 * g * L2 * np.sin(q[0] + q[1]),
        m2 * g * L2 * np.sin(q[0] + q[1]),
    ])
    f = np.array([h * (2 * qd[0] * qd[1] + qd[1] ** 2), -h * qd[0] ** 2]) - dV
    return M, f


def _lagrange_rods_absolute(q, qd, m1, m2, L1, L2, g=G_ACC):
    """Lagrange for two uniform rods with absolute angles θ1, θ2 (from the downward
    vertical): M11 = m1L1²/3 + m2L1², M22 = m2L2²/3, M12 = ½m2L1L2 cos(θ1−θ2)."""
    d = q[0] - q[1]
    c = 0.5 * m2 * L1 * L2
    M = np.array([
        [m1 * L1**2 / 3 + m2 * L1**2, c * np.cos(d)],
        [c * np.cos(d), m2 * L2**2 / 3],
    ])
    f = np.array([
        -c * np.sin(d) * qd[1] ** 2 - (m1 / 2 + m2) * g * L1 * np.sin(q[0]),
        c * np.sin(d) * qd[0] ** 2 - m2 * g * L2 / 2 * np.sin(q[1]),
    ])
    return M, f


@pytest.mark.parametrize(
    "kind, hand",
    [("particles-relative", _lagrange_particles_relative),
     ("rods-absolute", _lagrange_rods_absolute)],
)
def test_double_pendulum_matches_lagrange(kind, hand):
    rng = np.random.default_rng(1)
    m1, m2, L1, L2 = 1.3, 0.7, 0.9, 1.4
    ks = _double_pendulum(kind, m1, m2, L1, L2)
    eq = ks.equations()
    assert eq.independent == (0, 1) and eq.dependent == ()
    F = _fn(ks, eq.M, eq.f)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.uniform(-4, 4, 2)
        M, f = _ev(F, q, qd)
        Mh, fh = hand(q, qd, m1, m2, L1, L2)
        _assert_rel(M, Mh, 1e-12, f"{kind} M at q={q}")
        _assert_rel(f.ravel(), fh, 1e-12, f"{kind} f at q={q}, q̇={qd}")


# ============================================================== 2. spatial rigid body
def _random_inertia(rng):
    """A physically valid, non-diagonal central inertia (principal moments obey the
    triangle inequality) turned by a random rotation."""
    Q = _Rz(rng.uniform(0, 6)) @ _Rx(rng.uniform(0, 6)) @ _Ry(rng.uniform(0, 6))
    return Q @ np.diag([0.9, 1.4, 2.1]) @ Q.T


def test_heavy_top_313_matches_euler_equations_about_fixed_point():
    """A top with a fixed point O, mass centre at a general body offset r, Euler angles
    3-1-3 and body-fixed speeds u = ω (body components).  About O:
    I_O ω̇ + ω × I_O ω = T + r × m g,   I_O = I_G + m (r·r 1 − r rᵀ)."""
    rng = np.random.default_rng(2)
    m = 2.3
    I_G = _random_inertia(rng)
    r = np.array([0.05, -0.08, 0.4])
    T_b = np.array([0.3, -0.2, 0.15])  # a constant torque, body components

    q, u = ca.SX.sym("q", 3), ca.SX.sym("u", 3)
    ks = KaneSystem(q, u)
    psi, th, ph = q[0], q[1], q[2]
    # inverse of ω = ψ̇ n3 + θ̇ a1 + φ̇ c3 in body components
    w12 = (u[0] * ca.sin(ph) + u[1] * ca.cos(ph)) / ca.sin(th)
    ks.kinematic_equations(ca.vertcat(w12, u[0] * ca.cos(ph) - u[1] * ca.sin(ph),
                                      u[2] - ca.cos(th) * w12))
    A = ks.simprot(ks.N, "A", 3, psi)
    B = ks.simprot(A, "B", 1, th)
    C = ks.simprot(B, "C", 3, ph)
    G = ks.point_fixed_in(C, ks.origin, r, "G")
    ks.body("top", C, G, m, I_G)
    ks.force(G, [0, 0, -m * G_ACC])
    ks.torque(C, C.express(T_b))
    eq = ks.equations()
    F = _fn(ks, eq.M, eq.f, C.components(C.omega))

    I_O = I_G + m * (r @ r * np.eye(3) - np.outer(r, r))
    for _ in range(20):
        qv = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(0.3, 2.8),
                       rng.uniform(-np.pi, np.pi)])
        w = rng.uniform(-3, 3, 3)
        M, f, w_eng = _ev(F, qv, w)
        R = _Rz(qv[0]) @ _Rx(qv[1]) @ _Rz(qv[2])
        g_b = R.T @ np.array([0, 0, -G_ACC])
        fh = T_b + np.cross(r, m * g_b) - np.cross(w, I_O @ w)
        _assert_rel(w_eng.ravel(), w, 1e-12, "body-frame ω from the kinematic equations")
        _assert_rel(M, I_O, 1e-12, "M = I_O")
        _assert_rel(f.ravel(), fh, 1e-12, "f = T + r × mg − ω × I_O ω")


def test_free_body_123_matches_newton_euler():
    """A free rigid body: Euler angles 1-2-3, u = (ω in body components, v_G in N).
    M = diag(I, m 1), f = (T − ω × I ω, F)."""
    rng = np.random.default_rng(3)
    m = 1.7
    I_G = _random_inertia(rng)
    T_b = np.array([-0.4, 0.25, 0.1])
    F_n = np.array([0.6, -1.1, -m * G_ACC])

    q, u = ca.SX.sym("q", 6), ca.SX.sym("u", 6)
    ks = KaneSystem(q, u)
    c2, s2 = ca.cos(q[1]), ca.sin(q[1])
    c3, s3 = ca.cos(q[2]), ca.sin(q[2])
    q1d = (c3 * u[0] - s3 * u[1]) / c2
    ks.kinematic_equations(ca.vertcat(q1d, s3 * u[0] + c3 * u[1], u[2] - s2 * q1d,
                                      u[3], u[4], u[5]))
    A = ks.simprot(ks.N, "A", 1, q[0])
    B = ks.simprot(A, "B", 2, q[1])
    C = ks.simprot(B, "C", 3, q[2])
    G = ks.point("G", q[3:6])
    ks.body("body", C, G, m, I_G)
    ks.force(G, F_n)
    ks.torque(C, C.express(T_b))
    eq = ks.equations()
    F = _fn(ks, eq.M, eq.f)
    Mh = np.zeros((6, 6))
    Mh[:3, :3], Mh[3:, 3:] = I_G, m * np.eye(3)
    for _ in range(20):
        qv = np.concatenate([rng.uniform(-np.pi, np.pi, 1), rng.uniform(-1.3, 1.3, 1),
                             rng.uniform(-np.pi, np.pi, 1), rng.uniform(-2, 2, 3)])
        uv = rng.uniform(-3, 3, 6)
        M, f = _ev(F, qv, uv)
        w = uv[:3]
        fh = np.concatenate([T_b - np.cross(w, I_G @ w), F_n])
        _assert_rel(M, Mh, 1e-12, "M = diag(I, m)")
        _assert_rel(f.ravel(), fh, 1e-12, "f = (T − ω × Iω, F)")


# ============================================================== 3. four-bar linkage
# ground pivots O = (0, 0), D = (d, 0); crank L1, coupler L2, rocker L3 (Grashof
# crank-rocker: the crank turns fully and the transmission angle stays in [54°, 100°], so
# the coupler and rocker are never collinear and B_r stays regular).
FB = dict(d=4.0, L1=1.0, L2=3.5, L3=3.0, m1=0.8, m2=1.5, m3=1.2, k=6.0, phi0=1.2)


def _e(a):
    return np.array([np.cos(a), np.sin(a)])


def _eperp(a):
    return np.array([-np.sin(a), np.cos(a)])


def _fourbar():
    d, L1, L2, L3 = FB["d"], FB["L1"], FB["L2"], FB["L3"]
    q, u = ca.SX.sym("q", 3), ca.SX.sym("u", 3)
    ks = KaneSystem(q, u)
    ks.kinematic_equations(u)
    F1 = ks.simprot(ks.N, "link1", 3, q[0])
    F2 = ks.simprot(ks.N, "link2", 3, q[1])
    F3 = ks.simprot(ks.N, "link3", 3, q[2])
    P1 = ks.point_fixed_in(F1, ks.origin, [L1, 0, 0], "P1")
    D = ks.point_fixed_in(ks.N, ks.origin, [d, 0, 0], "D")
    C_12 = ks.point_fixed_in(F2, P1, [L2, 0, 0], "C via crank and coupler")
    C_3 = ks.point_fixed_in(F3, D, [L3, 0, 0], "C via rocker")
    links = [(F1, ks.point_fixed_in(F1, ks.origin, [L1 / 2, 0, 0]), FB["m1"], L1),
             (F2, ks.point_fixed_in(F2, P1, [L2 / 2, 0, 0]), FB["m2"], L2),
             (F3, ks.point_fixed_in(F3, D, [L3 / 2, 0, 0]), FB["m3"], L3)]
    for i, (fr, Gi, mi, Li) in enumerate(links):
        ks.body(f"link{i + 1}", fr, Gi, mi, np.diag([0.001 * mi, mi * Li**2 / 12,
                                                     mi * Li**2 / 12]))
        ks.force(Gi, [0, -mi * G_ACC, 0])
    # torsional spring at the coupler–rocker joint: V = ½ k (q3 − q2 − φ0)²
    phi = q[2] - q[1] - FB["phi0"]
    ks.generalized_force(ca.vertcat(0, FB["k"] * phi, -FB["k"] * phi))
    Bmat = ca.jacobian((C_12.vel - C_3.vel)[:2], u)
    ks.constrain(dependent=[1, 2], B=Bmat)
    return ks, [Gi for _, Gi, _, _ in links]


def _fourbar_closed(q1):
    """q2, q3 closing the loop for a crank angle q1 (circle intersection, upper branch)."""
    d, L1, L2, L3 = FB["d"], FB["L1"], FB["L2"], FB["L3"]
    P1 = L1 * _e(q1)
    r = np.array([d, 0.0]) - P1
    delta = np.hypot(*r)
    a = (L2**2 - L3**2 + delta**2) / (2 * delta)
    h = np.sqrt(L2**2 - a**2)
    e = r / delta
    C = P1 + a * e + h * np.array([-e[1], e[0]])
    return np.arctan2(*(C - P1)[::-1]), np.arctan2(*(C - np.array([d, 0.0]))[::-1])


def _fourbar_loop_error(q):
    d, L1, L2, L3 = FB["d"], FB["L1"], FB["L2"], FB["L3"]
    return L1 * _e(q[0]) + L2 * _e(q[1]) - L3 * _e(q[2]) - np.array([d, 0.0])


def _fourbar_hand_A(q):
    """u_r = A u_s from L1 e⊥(q1) u1 + L2 e⊥(q2) u2 − L3 e⊥(q3) u3 = 0."""
    L1, L2, L3 = FB["L1"], FB["L2"], FB["L3"]
    B = np.column_stack([L1 * _eperp(q[0]), L2 * _eperp(q[1]), -L3 * _eperp(q[2])])
    return np.linalg.solve(B[:, 1:], -B[:, :1])


def _fourbar_hand_T(q, u):
    L1, L2, L3 = FB["L1"], FB["L2"], FB["L3"]
    v1 = L1 / 2 * u[0] * _eperp(q[0])
    v2 = L1 * u[0] * _eperp(q[0]) + L2 / 2 * u[1] * _eperp(q[1])
    v3 = L3 / 2 * u[2] * _eperp(q[2])
    T = 0.0
    for mi, Li, vi, wi in [(FB["m1"], L1, v1, u[0]), (FB["m2"], L2, v2, u[1]),
                           (FB["m3"], L3, v3, u[2])]:
        T += 0.5 * mi * vi @ vi + 0.5 * mi * Li**2 / 12 * wi**2
    return T


def test_fourbar_constraint_matrix_and_kinetic_energy_match_hand():
    ks, _ = _fourbar()
    eq = ks.equations()
    assert eq.independent == (0,) and eq.dependent == (1, 2)
    F = _fn(ks, eq.A, ks.kinetic_energy())
    rng = np.random.default_rng(4)
    for q1 in rng.uniform(-np.pi, np.pi, 5):
        q = np.array([q1, *_fourbar_closed(q1)])
        assert np.max(np.abs(_fourbar_loop_error(q))) < 1e-12
        uv = rng.uniform(-2, 2, 3)
        A, T = _ev(F, q, uv)
        _assert_rel(A, _fourbar_hand_A(q), 1e-12, f"A_rs at q={q}")
        _assert_rel(T.item(), _fourbar_hand_T(q, uv), 1e-12, "kinetic energy")


def test_fourbar_conserves_energy_and_loop_closure():
    ks, Gs = _fourbar()
    eq = ks.equations()
    q, u = ks.q, ks.u
    T = ca.substitute(ks.kinetic_energy(), u, eq.u_full)
    phi = q[2] - q[1] - FB["phi0"]
    V = 0.5 * FB["k"] * phi**2
    V += sum(mi * G_ACC * Gi.pos[1] for Gi, mi in zip(Gs, (FB["m1"], FB["m2"], FB["m3"]),
                                                          strict=True))
    x = ca.vertcat(q, u[0])
    xdot = ca.vertcat(eq.qdot, ca.solve(eq.M, eq.f))
    subs = ca.vertcat(u[1], u[2], ks.t)
    rhs_fn = ca.Function("rhs", [x], [ca.substitute(xdot, subs, ca.DM.zeros(3))])
    en_fn = ca.Function("E", [x], [ca.substitute(ca.vertcat(T, V), subs, ca.DM.zeros(3))])

    q1 = 0.7
    x0 = np.array([q1, *_fourbar_closed(q1), 2.5])
    sol = solve_ivp(lambda t, y: np.asarray(rhs_fn(y)).ravel(), (0.0, 10.0), x0,
                    method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=np.linspace(0.0, 10.0, 501))
    assert sol.success, sol.message
    TV = np.array([np.asarray(en_fn(y)).ravel() for y in sol.y.T])
    E = TV.sum(axis=1)
    E0 = E[0]
    assert E0 > 0
    # the motion really exchanges energy between kinetic and potential forms
    assert np.ptp(TV[:, 0]) > 0.1 * E0
    rel = np.max(np.abs(E - E0)) / abs(E0)
    assert rel < 1e-8, f"energy drift {rel:.2e}"
    loop = max(np.max(np.abs(_fourbar_loop_error(y[:3]))) for y in sol.y.T)
    assert loop < 1e-7, f"loop-closure error {loop:.2e}"


# ============================================================== 4. rolling disc
# yaw q1 about n3 (frame A), lean q2 about a1 (frame B), spin q3 about b2 (disc frame C);
# contact point P = (q4, q5, 0), disc centre G = P + r b3.  Speeds u = q̇, u4 and u5
# dependent through the no-slip condition v(material point at contact) = 0.
DISC = dict(m=0.6, r=0.35)


def _rolling_disc():
    m, r = DISC["m"], DISC["r"]
    q, u = ca.SX.sym("q", 5), ca.SX.sym("u", 5)
    ks = KaneSystem(q, u)
    ks.kinematic_equations(u)
    A = ks.simprot(ks.N, "A", 3, q[0])
    B = ks.simprot(A, "B", 1, q[1])
    C = ks.simprot(B, "C", 2, q[2])
    P = ks.point("P", ca.vertcat(q[3], q[4], 0))
    G = ks.point_fixed_in(B, P, [0, 0, r], "G")
    ks.body("disc", C, G, m, np.diag([m * r**2 / 4, m * r**2 / 2, m * r**2 / 4]))
    ks.force(G, [0, 0, -m * G_ACC])
    v_contact = G.vel + cross(C.omega, -r * B.axis(3))
    ks.constrain(dependent=[3, 4], B=ca.jacobian(v_contact[:2], u))
    return ks


def _disc_hand_udot(q, us):
    """Newton–Euler for the disc, in the lean frame B (which G moves with).

    ω = (θ̇, φ̇ + sψ̇, cψ̇), Ω_B = (θ̇, sψ̇, cψ̇) with θ = lean, s = sin θ, c = cos θ;
    rolling: v_G = ω × r b3 = r(ω2, −ω1, 0); a_G = v̇_G + Ω × v_G.
    Contact force F = m a_G + m g n3 (n3 = (0, s, c)); about G:
    dH/dt = Ḣ + Ω × H = (−r b3) × F, H = (I ω1, J ω2, I ω3).
    Linear in (ψ̈, θ̈, φ̈); solved for them."""
    m, r = DISC["m"], DISC["r"]
    I, J = m * r**2 / 4, m * r**2 / 2
    th = q[1]
    s, c = np.sin(th), np.cos(th)
    psid, thd, phid = us

    def residual(acc):
        psidd, thdd, phidd = acc
        w = np.array([thd, phid + s * psid, c * psid])
        wd = np.array([thdd, phidd + s * psidd + c * thd * psid, c * psidd - s * thd * psid])
        Om = np.array([thd, s * psid, c * psid])
        vG = r * np.array([w[1], -w[0], 0.0])
        aG = r * np.array([wd[1], -wd[0], 0.0]) + np.cross(Om, vG)
        Fc = m * aG + m * G_ACC * np.array([0.0, s, c])
        H = np.array([I * w[0], J * w[1], I * w[2]])
        Hd = np.array([I * wd[0], J * wd[1], I * wd[2]])
        return Hd + np.cross(Om, H) - np.cross([0.0, 0.0, -r], Fc)

    b = -residual(np.zeros(3))
    Mh = np.column_stack([residual(e) + b for e in np.eye(3)])
    return np.linalg.solve(Mh, b)


def _disc_steady_spin(th, psid):
    """Steady circular rolling (θ, ψ̇, φ̇ constant, textbook condition):
    I s c ψ̇² − (J + m r²) c ψ̇ ω2 − m g r s = 0, ω2 = φ̇ + s ψ̇; returns φ̇."""
    m, r = DISC["m"], DISC["r"]
    I, J = m * r**2 / 4, m * r**2 / 2
    s, c = np.sin(th), np.cos(th)
    w2 = (I * s * c * psid**2 - m * G_ACC * r * s) / ((J + m * r**2) * c * psid)
    return w2 - s * psid


def test_rolling_disc_matches_newton_euler():
    ks = _rolling_disc()
    eq = ks.equations()
    assert eq.independent == (0, 1, 2) and eq.dependent == (3, 4)
    F = _fn(ks, eq.M, eq.f, eq.A)
    r = DISC["r"]
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-1.2, 1.2),
                      rng.uniform(-np.pi, np.pi), *rng.uniform(-2, 2, 2)])
        us = rng.uniform(-4, 4, 3)
        M, f, A = _ev(F, q, np.concatenate([us, [0, 0]]))
        # no slip: the contact point moves at r φ̇ along a1 = (cos ψ, sin ψ, 0)
        _assert_rel(A, [[0, 0, r * np.cos(q[0])], [0, 0, r * np.sin(q[0])]], 1e-12, "A_rs")
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-13 * np.max(np.abs(M)))
        assert np.all(np.linalg.eigvalsh(M) > 0)
        _assert_rel(np.linalg.solve(M, f).ravel(), _disc_hand_udot(q, us), 1e-10,
                    f"u̇_s at q={q}, u_s={us}")


def test_rolling_disc_steady_motions():
    ks = _rolling_disc()
    eq = ks.equations()
    F = _fn(ks, eq.M, eq.f)
    scale = G_ACC / DISC["r"]  # a typical angular acceleration

    def udot(q, us):
        M, f = _ev(F, q, np.concatenate([us, [0, 0]]))
        return np.linalg.solve(M, f).ravel()

    # upright rolling at constant spin: an equilibrium of the lean equation
    for phid in (-7.0, 0.5, 12.0):
        acc = udot([0.4, 0.0, 1.1, 0.3, -0.2], [0.0, 0.0, phid])
        assert np.max(np.abs(acc)) < 1e-12 * scale, acc
    # steady rolling in a circle: lean, yaw rate and spin rate constant
    for th, psid in [(0.4, 1.3), (-0.25, 2.0), (0.15, -3.5), (0.9, 4.0)]:
        phid = _disc_steady_spin(th, psid)
        acc = udot([-0.8, th, 0.3, 1.0, 2.0], [psid, 0.0, phid])
        assert np.max(np.abs(acc)) < 1e-10 * scale, (th, psid, acc)
        # … and not for a spin 10 % off: the lean accelerates
        acc_off = udot([-0.8, th, 0.3, 1.0, 2.0], [psid, 0.0, 1.1 * phid])
        assert abs(acc_off[1]) > 1e-3 * scale
    # the coin limit, r ψ̇ ≪ v: tan θ ≈ (3/2) v²/(g R) with v = r|ω2|, R = v/|ψ̇|
    th, psid = 0.05, 0.02
    w2 = _disc_steady_spin(th, psid) + np.sin(th) * psid
    v = DISC["r"] * abs(w2)
    assert np.tan(th) == pytest.approx(1.5 * v * abs(psid) / G_ACC, rel=1e-3)


# ============================================================== 5. vocabulary
def test_rot_is_a_proper_rotation_with_the_right_sense():
    th = ca.SX.sym("th")
    fns = {k: ca.Function(f"rot{k}", [th], [rot(k, th)]) for k in (1, 2, 3)}
    hand = {1: _Rx, 2: _Ry, 3: _Rz}
    for a in np.random.default_rng(6).uniform(-7, 7, 10):
        for k, F in fns.items():
            R = np.array(F(a))
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
            assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-15)
            np.testing.assert_allclose(R[:, k - 1], np.eye(3)[k - 1], atol=0)  # axis kept
            np.testing.assert_allclose(R, hand[k](a), atol=1e-15)
        # +θ turns e1 toward e2 (about 3), e2 toward e3 (about 1), e3 toward e1 (about 2)
        np.testing.assert_allclose(np.array(fns[3](a))[:, 0], [np.cos(a), np.sin(a), 0],
                                   atol=1e-15)
        np.testing.assert_allclose(np.array(fns[1](a))[:, 1], [0, np.cos(a), np.sin(a)],
                                   atol=1e-15)
        np.testing.assert_allclose(np.array(fns[2](a))[:, 2], [np.sin(a), 0, np.cos(a)],
                                   atol=1e-15)
    with pytest.raises(ValueError):
        rot(4, th)


def _chain_123():
    q, u = ca.SX.sym("q", 3), ca.SX.sym("u", 3)
    ks = KaneSystem(q, u)
    ks.kinematic_equations(u)
    A = ks.simprot(ks.N, "A", 1, q[0])
    B = ks.simprot(A, "B", 2, q[1])
    C = ks.simprot(B, "C", 3, q[2])
    return ks, A, B, C


def _traj(t):
    """A smooth trajectory of three angles with its first and second derivatives."""
    w = np.array([1.3, -0.7, 2.1])
    a0 = np.array([0.4, -0.9, 1.7])
    amp = np.array([0.8, 0.5, 1.1])
    return (a0 + amp * np.sin(w * t) + 0.3 * t**2,
            amp * w * np.cos(w * t) + 0.6 * t,
            -amp * w**2 * np.sin(w * t) + 0.6)


def _fd1(f, t, h):
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


def _fd2(f, t, h):
    return (-f(t + 2 * h) + 16 * f(t + h) - 30 * f(t) + 16 * f(t - h)
            - f(t - 2 * h)) / (12 * h**2)


def test_simprot_123_angular_velocity_matches_hand_formula():
    ks, A, B, C = _chain_123()
    F = _fn(ks, C.R, C.omega, C.components(C.omega), C.alpha)
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, qd = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-3, 3, 3)
        R, w, w_b, _ = _ev(F, q, qd)
        R1, R2, R3 = _Rx(q[0]), _Ry(q[1]), _Rz(q[2])
        _assert_rel(R, R1 @ R2 @ R3, 1e-15, "DCM of the 1-2-3 sequence")
        # ω = q̇1 n1 + q̇2 a2 + q̇3 c3
        wh = qd[0] * np.eye(3)[0] + qd[1] * (R1 @ [0, 1, 0]) + qd[2] * (R1 @ R2 @ R3)[:, 2]
        _assert_rel(w.ravel(), wh, 1e-14, "ω in N")
        c2, s2, c3, s3 = np.cos(q[1]), np.sin(q[1]), np.cos(q[2]), np.sin(q[2])
        wbh = [c2 * c3 * qd[0] + s3 * qd[1], -c2 * s3 * qd[0] + c3 * qd[1], s2 * qd[0] + qd[2]]
        _assert_rel(w_b.ravel(), wbh, 1e-14, "ω in body components")
    # α = dω/dt along a trajectory, by finite differences
    for t0 in (0.0, 0.37, 1.9):
        qt, qdt, qddt = _traj(t0)
        alpha = _ev(F, qt, qdt, qddt)[3].ravel()
        alpha_fd = _fd1(lambda t: _ev(F, *_traj(t)[:2])[1].ravel(), t0, 1e-3)
        _assert_rel(alpha, alpha_fd, 1e-8, "α vs finite differences of ω")


def test_point_fixed_in_velocity_and_acceleration_match_finite_differences():
    ks, A, B, C = _chain_123()
    P1 = ks.point_fixed_in(A, ks.origin, [0.3, -1.2, 0.5], "P1")
    P2 = ks.point_fixed_in(C, P1, [0.7, 0.2, -0.9], "P2")
    P3 = ks.point_fixed_in(B, P2, [-0.4, 1.0, 0.25], "P3")
    F = _fn(ks, P3.pos, P3.vel, P3.acc)

    def pos(t):
        return _ev(F, *_traj(t)[:2])[0].ravel()

    for t0 in (0.0, 0.81, 2.3):
        _, v, a = (x.ravel() for x in _ev(F, *_traj(t0)))
        _assert_rel(v, _fd1(pos, t0, 1e-3), 1e-9, "velocity vs finite differences")
        _assert_rel(a, _fd2(pos, t0, 1e-3), 1e-7, "acceleration vs finite differences")
    # the hand formula: p3 = R_A o1 + R_C o2 + R_B o3
    qt = _traj(0.81)[0]
    RA, RB = _Rx(qt[0]), _Rx(qt[0]) @ _Ry(qt[1])
    RC = RB @ _Rz(qt[2])
    ph = RA @ [0.3, -1.2, 0.5] + RC @ [0.7, 0.2, -0.9] + RB @ [-0.4, 1.0, 0.25]
    _assert_rel(pos(0.81), ph, 1e-14, "position")


def test_cross_matches_numpy():
    a, b = np.array([0.3, -1.0, 2.0]), np.array([1.5, 0.2, -0.7])
    np.testing.assert_allclose(np.array(ca.DM(cross(a, b))).ravel(), np.cross(a, b),
                               atol=1e-15)
    np.testing.assert_allclose(_skew(a) @ b, np.cross(a, b), atol=1e-15)


def _sym_matrix(n, pattern):
    """An n × n SX matrix with a fresh symbol at each (i, j) in pattern, and its symbols."""
    M = ca.SX(n, n)
    syms = []
    for i, j in pattern:
        s = ca.SX.sym(f"m{i}{j}")
        M[i, j] = s
        syms.append(s)
    return M, ca.vertcat(*syms)


@pytest.mark.parametrize("case", ["permuted-blocks", "dense", "tridiagonal"])
def test_block_solve_equals_dense_solve(case):
    n = 5
    if case == "permuted-blocks":
        # rows {0, 3} × cols {1, 4}, rows {1} × cols {2}, rows {2, 4} × cols {0, 3}
        blocks = [([0, 3], [1, 4]), ([1], [2]), ([2, 4], [0, 3])]
        pattern = [(i, j) for r, c in blocks for i in r for j in c]
    elif case == "dense":
        blocks = None
        pattern = [(i, j) for i in range(n) for j in range(n)]
    else:
        blocks = None
        pattern = [(i, j) for i in range(n) for j in range(n) if abs(i - j) <= 1]
    Mat, syms = _sym_matrix(n, pattern)
    rhs = ca.SX.sym("b", n, 2)
    X = block_solve(Mat, rhs)
    F = ca.Function("bs", [syms, rhs], [X])
    rng = np.random.default_rng(8)
    for _ in range(5):
        vals = rng.normal(size=len(pattern))
        Mnum = np.zeros((n, n))
        for (i, j), v in zip(pattern, vals, strict=True):
            Mnum[i, j] = v
        if np.linalg.cond(Mnum) > 1e3:
            continue
        b = rng.uniform(-1, 1, (n, 2))
        _assert_rel(np.array(F(vals, b)), np.linalg.solve(Mnum, b), 1e-12, case)
    if blocks is not None:
        # each block's unknowns depend only on that block's entries and right-hand side
        for r, c in blocks:
            own = {(i, j) for i in r for j in c}
            for k, (i, j) in enumerate(pattern):
                assert ca.depends_on(X[c, :], syms[k]) == ((i, j) in own)
            for i in range(n):
                assert ca.depends_on(X[c, :], rhs[i, :]) == (i in r)


def test_block_solve_rejects_bad_input():
    with pytest.raises(ValueError):
        block_solve(ca.SX.sym("M", 2, 3), ca.SX.sym("b", 2))
    with pytest.raises(ValueError):
        block_solve(ca.SX(3, 3), ca.SX.sym("b", 3))


def test_force_given_as_list_with_symbolic_entry():
    """A pendulum (mass 2, length 1) pulled down by a symbolic force F given as a Python
    list: Lagrange gives M = m L², f = −F L sin q."""
    q, u, F = ca.SX.sym("q"), ca.SX.sym("u"), ca.SX.sym("F")
    ks = KaneSystem(q, u)
    ks.kinematic_equations(u)
    A = ks.simprot(ks.N, "A", 3, q)
    P = ks.point_fixed_in(A, ks.origin, [0, -1.0, 0], "P")
    ks.particle("P", P, 2.0)
    ks.force(P, [0, -F, 0])
    eq = ks.equations()
    f = float(ca.Function("f", [q, u, F], [eq.f])(0.3, 0.0, 19.62))
    assert f == pytest.approx(-19.62 * np.sin(0.3), rel=1e-12)
