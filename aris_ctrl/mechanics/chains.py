"""Kane's reduced equations of the ARIS plant, evaluated chain by chain (the lean right-hand
side).

The expanded formulation (:mod:`aris_ctrl.mechanics.kane` on the whole 48-coordinate system)
builds ``M(q)`` and ``f`` as one symbolic graph in which every dependent speed is an entry of
a symbolically inverted 6 × 6 chain Jacobian; CasADi's common-subexpression elimination cannot
recover the structure that graph threw away, and the right-hand side costs ~43 k instructions.
This module writes the *same equations* so that the structure is kept:

* **Flotor-twist coordinates.**  Every chain is solved for the flotor's twist at its mass
  centre in stator axes, ``ν = [v_Fo; ω_F]`` (ft/s, rad/s, S axes); the plant's independent
  speeds are ``u_s = T⁻¹ ν`` with ``T = blockdiag(R_H, R_F)``, so ``M = Tᵀ M_ν T`` and
  ``f = Tᵀ f_ν``, and ``ν̇ = T u̇_s`` exactly (``ω × ω = 0``).
* **Two 3 × 3 solves per chain instead of a 6 × 6 one.**  Referred to the lower stinger O
  (where the three lower-stinger axes meet), the chain Jacobian is block triangular: the
  velocity of the flotor point at O involves only the cross flexure and upper stinger rates
  (``B q̇_up = v_O``, B's columns ``a_j × (O − pivot_j)``), and the pushrod's angular velocity
  then gives the lower-stinger rates (``L q̇_low = ω_P``, ``L = [a4 a5 a6]``).  Both 3 × 3
  inverses are adjugates over determinants.
* **The mass matrix from the chain blocks.**  ``M_ν = M_F + Σ_i (pushrod_i + arm_i)``: the
  pushrod turns about the fixed point O, ``Wᵀ I_O W`` with ``ω_P = W ν``, formed in the
  pushrod's own axes where ``I_O`` is constant; the arm is the
  flotor's rigid neighbour across the one-axis cross flexure, so its contribution is its
  spatial inertia about Fo (added to the flotor's: a composite body) plus a rank-two
  correction in ``g = ∂Q̇1/∂ν``.  Only the upper triangle is formed (M is symmetric), and
  everything in M depends on q only.
* **Forcing by body wrenches.**  Each body's inertia wrench at ``ν̇ = 0`` (velocity products
  and the stator's acceleration field) and the applied loads are projected with the same
  maps; the joint springs and dampers enter through ``∂q̇/∂ν`` transposed, which costs two
  3 × 3 transposed products.
* **One symmetric solve**, ``ν̇ = M_ν⁻¹ f_ν`` by LDLᵀ, then ``u̇_s = T⁻¹ ν̇``.

Nothing here knows the model file: the caller passes each chain's kinematics (joint axes and
points in S, from forward or inverse kinematics) and the mass data.  The agreement with the
expanded formulation is a test (``tests/test_chains.py``, 1e-12 relative).

References
----------
NASA/TM-2004-213552, eq. (66)–(80) (the constraints and the reduced equations);
R. Featherstone, *Rigid Body Dynamics Algorithms*, Springer 2008, ch. 2 and 6 (spatial
inertia, composite bodies); T. R. Kane and D. A. Levinson, *Dynamics: Theory and
Applications*, McGraw-Hill 1985, ch. 6 (generalized forces of torque pairs).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["ChainKinematics", "FlotorLoads", "chain_axes", "flotor_twist_equations",
           "ldl_solve"]


@dataclass(frozen=True)
class ChainKinematics:
    """One linkage's configuration and mass data, in stator (S) axes.

    Attributes
    ----------
    axes : tuple of 6 SX (3 × 1)
        Joint axes, unit, S axes, in the reference's order Q1 … Q6 (cross flexure; upper
        stinger 2; lower stinger 3), signed so that each joint turns its child body relative
        to its parent by ``+q̇_j a_j``.
    O, A2, F1, Po, Ao, A3 : SX (3 × 1)
        Lower stinger, upper stinger, cross flexure, pushrod and arm mass centres, coil point;
        S, ft.
    R_P, R_A : SX (3 × 3)
        Pushrod and arm frames (columns: unit vectors in S).
    q : SX (6 × 1)
        The joint angles, rad (for the springs).
    pushrod_mass, arm_mass : float
        slug.
    pushrod_inertia_O : ndarray (3 × 3)
        The pushrod's inertia about O in its own frame P, slug·ft².
    arm_inertia : ndarray (3 × 3)
        The arm's central inertia in its own frame A, slug·ft².
    coil_direction : ndarray (3,)
        The coil force's line (unit, S).
    upper_axes_P : tuple of 3 SX (3 × 1), optional
        ``axes[0:3]`` in the pushrod frame's components (``R_Pᵀ a_j``), when the caller has
        them in a simpler form than the product (default: computed).
    """

    axes: tuple
    O: ca.SX
    A2: ca.SX
    F1: ca.SX
    Po: ca.SX
    Ao: ca.SX
    A3: ca.SX
    R_P: ca.SX
    R_A: ca.SX
    q: ca.SX
    pushrod_mass: float
    arm_mass: float
    pushrod_inertia_O: np.ndarray
    arm_inertia: np.ndarray
    coil_direction: np.ndarray
    upper_axes_P: tuple | None = None


@dataclass(frozen=True)
class FlotorLoads:
    """The flotor's mass data and the loads on it (S axes unless said otherwise).

    Attributes
    ----------
    mass : float or SX
        slug.
    inertia : ndarray or SX (3 × 3)
        Central inertia in F, slug·ft².
    force, moment : SX (3 × 1)
        Applied force (lbf) and moment about the mass centre (lbf·ft) not depending on the
        twist (direct disturbance).
    points : tuple of (SX (3 × 1), SX (3 × 1), float or SX, float or SX)
        Umbilicals: ``(r, δ, K, C)`` — attachment point relative to the mass centre (S axes,
        ft), its displacement from home (ft), stiffness (lbf/ft) and damping (lbf·s/ft).
    """

    mass: object
    inertia: object
    force: ca.SX
    moment: ca.SX
    points: tuple = ()


def chain_axes(R: dict, chain) -> tuple:
    """The six joint axes (S axes) from the frames of one linkage and a chain table
    ``(child, parent, axis, joint index, sign)``: joint j turns ``child`` relative to
    ``parent`` by ``sign · q_j`` about the parent's ``axis``."""
    axes = [None] * 6
    for _child, parent, axis, j, sign in chain:
        col = R[parent][:, axis - 1]
        axes[j] = col if sign == 1.0 else sign * col
    return tuple(axes)


def _adjugate_inverse(c0, c1, c2):
    """Rows of the inverse of the 3 × 3 matrix with columns c0, c1, c2 (adjugate over
    determinant) and the determinant."""
    r0, r1, r2 = ca.cross(c1, c2), ca.cross(c2, c0), ca.cross(c0, c1)
    det = ca.dot(c0, r0)
    inv = 1.0 / det
    return (r0 * inv, r1 * inv, r2 * inv), det


def _congruence(R, I) -> ca.SX:
    """``R I Rᵀ`` (3 × 3, I symmetric; R a rotation), symmetric by construction; an
    isotropic numeric ``I`` (a multiple of the identity) is the same in every frame and is
    returned as it is."""
    if isinstance(I, np.ndarray):
        I = np.asarray(I, float)
        if np.all(I == I[0, 0] * np.eye(3)):
            return ca.SX(I)
        X = ca.mtimes(R, ca.SX(I))
    else:
        X = ca.mtimes(R, I)
    out = ca.SX(3, 3)
    for i in range(3):
        for j in range(i, 3):
            out[i, j] = ca.dot(X[i, :].T, R[j, :].T)
            if j != i:
                out[j, i] = out[i, j]
    return out


def _skew(r):
    return ca.vertcat(ca.horzcat(0, -r[2], r[1]), ca.horzcat(r[2], 0, -r[0]),
                      ca.horzcat(-r[1], r[0], 0))


class _Sym6:
    """Upper triangle of a symmetric 6 × 6 matrix, accumulated entry by entry."""

    def __init__(self):
        self.e = {}

    def add(self, i, j, v):
        if i > j:
            i, j = j, i
        self.e[(i, j)] = self.e[(i, j)] + v if (i, j) in self.e else v

    def add_block(self, r0, c0, X, sym=False):
        """Add the 3 × 3 block ``X`` at (r0, c0) (and, off the diagonal, its transpose at
        (c0, r0) implicitly)."""
        for i in range(3):
            for j in range(3):
                if r0 == c0 and j < i:
                    continue
                self.add(r0 + i, c0 + j, X[i, j])

    def matrix(self) -> ca.SX:
        M = ca.SX(6, 6)
        for (i, j), v in self.e.items():
            M[i, j] = v
            if i != j:
                M[j, i] = v
        return M


def ldl_solve(M: ca.SX, b: ca.SX) -> ca.SX:
    """``M⁻¹ b`` for a symmetric positive definite ``M`` (n × n) by LDLᵀ (no pivoting: M is
    a mass matrix), from M's upper triangle; ``b`` may have several columns."""
    n = M.size1()
    L = [[None] * n for _ in range(n)]
    D = [None] * n
    D_inv = [None] * n
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d = d - L[j][k] * L[j][k] * D[k]
        D[j] = d
        D_inv[j] = 1.0 / d
        for i in range(j + 1, n):
            s = M[j, i]
            for k in range(j):
                s = s - L[i][k] * L[j][k] * D[k]
            L[i][j] = s * D_inv[j]
    cols = []
    for c in range(b.size2()):
        y = [None] * n
        for i in range(n):
            s = b[i, c]
            for k in range(i):
                s = s - L[i][k] * y[k]
            y[i] = s
        z = [y[i] * D_inv[i] for i in range(n)]
        x = [None] * n
        for i in reversed(range(n)):
            s = z[i]
            for k in range(i + 1, n):
                s = s - L[k][i] * x[k]
            x[i] = s
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)


def flotor_twist_equations(chains, flotor: FlotorLoads, Fo, R_F, nu, f_act, kq, cq, a0, al0):
    """Kane's reduced equations in flotor-twist coordinates: ``M_ν ν̇ = f_ν``.

    Parameters
    ----------
    chains : sequence of ChainKinematics
        One per linkage, at the configuration where the equations are wanted.
    flotor : FlotorLoads
    Fo : SX (3 × 1)
        The flotor's mass centre, S, ft.
    R_F : SX (3 × 3)
        The flotor frame (columns: unit vectors in S).
    nu : SX (6 × 1)
        ``[v_Fo; ω_F]``: the mass centre's velocity and the flotor's angular velocity, S
        axes (ft/s, rad/s).
    f_act : SX (n × 1)
        Coil forces, lbf.
    kq, cq : SX (6n × 1)
        Joint stiffness (lbf·ft/rad) and damping (lbf·ft·s/rad), reference order per linkage.
    a0, al0 : SX (3 × 1)
        The stator's acceleration (of S's origin) and angular acceleration, S axes (ft/s²,
        rad/s²); its angular velocity is neglected.

    Returns
    -------
    M_nu : SX (6 × 6)
        Symmetric mass matrix in ν coordinates (slug, slug·ft, slug·ft²).
    f_nu : SX (6 × 1)
        Generalized active plus velocity-dependent inertia forces (lbf, lbf·ft).
    qdot : list of SX (6 × 1)
        Every linkage's joint rates, rad/s.
    """
    v, w = nu[0:3], nu[3:6]
    Msym = _Sym6()
    fv = ca.SX.zeros(3, 1)  # force part of f_ν
    fw = ca.SX.zeros(3, 1)  # moment part (about Fo)
    # flotor (composite with the arms' rigid parts, below)
    m_c = flotor.mass
    h_c = ca.SX.zeros(3, 1)  # first moment about Fo
    I_F = _congruence(R_F, flotor.inertia)
    I_c = I_F
    fv += flotor.force - flotor.mass * (a0 + ca.cross(al0, Fo))
    fw += flotor.moment - ca.mtimes(I_F, al0) - ca.cross(w, ca.mtimes(I_F, w))
    for r, delta, K, C in flotor.points:  # umbilicals: spring-damper at flotor point r
        F = -K * delta - C * (v + ca.cross(w, r))
        fv += F
        fw += ca.cross(r, F)
    qdots = []
    for i, ch in enumerate(chains):
        a = ch.axes
        qi = ch.q
        ki, ci = kq[6 * i:6 * i + 6], cq[6 * i:6 * i + 6]
        rho = ch.O - Fo
        d = ch.A2 - ch.O
        # velocities: B q̇_up = v_O (flotor point at O), L q̇_low = ω_P
        Binv, _ = _adjugate_inverse(ca.cross(a[0], ch.O - ch.F1), ca.cross(a[1], -d),
                                    ca.cross(a[2], -d))
        v_O = v + ca.cross(w, rho)
        qd_up = [ca.dot(Binv[r], v_O) for r in range(3)]
        w_P = w - (a[0] * qd_up[0] + a[1] * qd_up[1] + a[2] * qd_up[2])
        Linv, _ = _adjugate_inverse(a[3], a[4], a[5])
        qd_low = [ca.dot(Linv[r], w_P) for r in range(3)]
        qd = qd_up + qd_low
        qdots.append(ca.vertcat(*qd))
        # G_up = ∂q̇_up/∂ν: row r = [Binv_r, ρ × Binv_r]  (and ∂ω_P/∂ν = [0 I] − A_u G_up)
        G = [ca.vertcat(Binv[r], ca.cross(rho, Binv[r])) for r in range(3)]  # 6 × 1 each
        # the chain's own velocity-product accelerations (q̈ = 0): b = J̇ q̇
        w_R = a[3] * qd[3]
        w_Q = w_R + a[4] * qd[4]
        al_P = ca.cross(w_R, a[4] * qd[4]) + ca.cross(w_Q, a[5] * qd[5])
        w_T = w_P + a[1] * qd[1]
        al_T = al_P + ca.cross(w_P, a[1] * qd[1])
        w_A = w - a[0] * qd[0]
        al_A = al_T + ca.cross(w_T, a[2] * qd[2])
        al_F = al_A + ca.cross(w_A, a[0] * qd[0])
        e, gg = ch.F1 - ch.A2, Fo - ch.F1
        acc_A2 = ca.cross(al_P, d) + ca.cross(w_P, ca.cross(w_P, d))
        acc_F1 = acc_A2 + ca.cross(al_A, e) + ca.cross(w_A, ca.cross(w_A, e))
        acc_Fo = acc_F1 + ca.cross(al_F, gg) + ca.cross(w, ca.cross(w, gg))
        b = ca.vertcat(acc_Fo, al_F)
        Gb = [ca.dot(G[r], b) for r in range(3)]  # −q̈_up at ν̇ = 0
        # joint springs and dampers, in joint space; the arm's and pushrod's wrenches
        Q = -ki * qi - ci * ca.vertcat(*qd)
        y_up = [Q[0], Q[1], Q[2]]
        m_P = ca.mtimes(ca.horzcat(*Linv), Q[3:6])  # L⁻ᵀ Q_low: a torque on the pushrod
        # coil force at A3 on the arm
        F_coil = f_act[i] * ca.SX(ch.coil_direction.reshape(3, 1))
        fv += F_coil
        fw += ca.cross(ch.A3 - Fo, F_coil)
        y_up[0] = y_up[0] - ca.dot(F_coil, ca.cross(a[0], ch.A3 - ch.F1))
        if ch.arm_mass or np.any(ch.arm_inertia):
            m = ch.arm_mass
            c = ch.Ao - ch.F1
            rA = ch.Ao - Fo
            Ic = _congruence(ch.R_A, ch.arm_inertia)
            # composite: the arm's spatial inertia about Fo
            m_c = m_c + m
            h_c = h_c + m * rA
            I_c = I_c + Ic + m * (ca.dot(rA, rA) * ca.SX.eye(3) - ca.mtimes(rA, rA.T))
            # rank-two correction: K_arm = Φ − s gᵀ, s = [a1 × c; a1], g = G[0]
            s_v = ca.cross(a[0], c)
            Ia = ca.mtimes(Ic, a[0])
            u = ca.vertcat(m * s_v, Ia + ca.cross(rA, m * s_v))
            sig = m * ca.dot(s_v, s_v) + ca.dot(a[0], Ia)
            ww = u - 0.5 * sig * G[0]
            for p in range(6):
                for q_ in range(p, 6):
                    Msym.add(p, q_, -(ww[p] * G[0][q_] + G[0][p] * ww[q_]))
            # the arm's inertia wrench at ν̇ = 0 (q̈1 = −g·b there)
            beta = Gb[0]
            wA_a = ca.cross(w_A, a[0])
            al_Ak = a[0] * beta - qd[0] * wA_a
            v_rel = ca.cross(w, rA) - qd[0] * s_v  # v_Ao − v
            acc_Ak = (ca.cross(w, v_rel) + beta * s_v
                      - qd[0] * (ca.cross(wA_a, c) + ca.cross(a[0], ca.cross(w_A, c))))
            F_s = -m * (acc_Ak + a0 + ca.cross(al0, ch.Ao))
            T_s = -(ca.mtimes(Ic, al_Ak + al0) + ca.cross(w_A, ca.mtimes(Ic, w_A)))
            fv += F_s
            fw += T_s + ca.cross(rA, F_s)
            y_up[0] = y_up[0] - (ca.dot(F_s, s_v) + ca.dot(T_s, a[0]))
        if ch.pushrod_mass or np.any(ch.pushrod_inertia_O):
            # in the pushrod's axes, where its inertia about O is constant:
            # W_P = R_Pᵀ W = [0, R_Pᵀ] − Σ_j (R_Pᵀ a_j) G_jᵀ
            RPt = ch.R_P.T
            aP = ch.upper_axes_P or tuple(ca.mtimes(RPt, a[j]) for j in range(3))
            W_P = ca.horzcat(ca.SX.zeros(3, 3), RPt) - (
                ca.mtimes(aP[0], G[0].T) + ca.mtimes(aP[1], G[1].T)
                + ca.mtimes(aP[2], G[2].T))
            I_P = ca.SX(np.asarray(ch.pushrod_inertia_O, float))
            X = ca.mtimes(I_P, W_P)
            for p in range(6):
                for q_ in range(p, 6):
                    Msym.add(p, q_, ca.dot(W_P[:, p], X[:, q_]))
            # α_P at ν̇ = 0: −A_u q̈_up − Ȧ_u q̇_up, with q̈_up = −G b and ȧ_j = ω × a_j
            al_Pk = (a[0] * Gb[0] + a[1] * Gb[1] + a[2] * Gb[2]
                     - ca.cross(w_A, a[0]) * qd[0] - ca.cross(w_P, a[1]) * qd[1]
                     - ca.cross(w_A, a[2]) * qd[2])
            wP_P = ca.mtimes(RPt, w_P)
            euler = ca.mtimes(I_P, ca.mtimes(RPt, al_Pk + al0)) + ca.cross(
                wP_P, ca.mtimes(I_P, wP_P))
            r_P = ch.Po - ch.O
            m_P = m_P - (ca.mtimes(ch.R_P, euler)
                         + ch.pushrod_mass * ca.cross(r_P, a0 + ca.cross(al0, ch.O)))
        # the pushrod's moment about O through Wᵀ = [0; I] − G_upᵀ A_uᵀ, the upper-joint
        # forces through G_upᵀ
        fw += m_P
        y_up = [y_up[j] - ca.dot(a[j], m_P) for j in range(3)]
        s_up = Binv[0] * y_up[0] + Binv[1] * y_up[1] + Binv[2] * y_up[2]
        fv += s_up
        fw += ca.cross(rho, s_up)
    # composite rigid body about Fo: [[m I, −[h×]], [[h×], I]]
    Msym.add_block(0, 0, m_c * ca.SX.eye(3))
    Msym.add_block(0, 3, -_skew(h_c))
    Msym.add_block(3, 3, I_c)
    return Msym.matrix(), ca.vertcat(fv, fw), qdots
