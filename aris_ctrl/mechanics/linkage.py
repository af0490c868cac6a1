"""Linkage kinematics: the chain of frames as data, forward and closed-form inverse
kinematics of one linkage, and the flotor's pose from the 12-state.

Frames and angles follow the reference (NASA/TM-2004-213552 §4.1, with the prose and
eq. 12–17 where eq. 1–6 and 18 disagree): see :mod:`aris_ctrl.mechanics.plant` for the
table.  Everything here is plain CasADi SX (no Kane's method): :mod:`.plant` builds the
equations of motion on it, :mod:`.kinematics` solves poses and workspaces with it.

References
----------
T. R. Kane and D. A. Levinson, *Dynamics: Theory and Applications*, McGraw-Hill, 1985
(simple rotations, direction cosines, §1–2).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from . import kane

__all__ = ["CHAIN", "euler123", "vee_jacobian", "chain_kinematics", "chain_inverse",
           "home_branch", "pose_kinematics"]

#: The linkage as data: (child, parent, axis, joint index within the linkage, sign).
#: Both the symbolic engine pass and the plain forward kinematics interpret this table.
CHAIN = (
    ("R", "S", 3, 3, 1.0),
    ("Q", "R", 2, 4, 1.0),
    ("P", "Q", 1, 5, 1.0),
    ("T", "P", 1, 1, 1.0),
    ("A", "T", 3, 2, 1.0),
    ("Fi", "A", 3, 0, -1.0),
)


def euler123(theta) -> ca.SX:
    """DCM of body-fixed 1-2-3 angles: columns are the turned frame's axes in the original."""
    return ca.mtimes([kane.rot(1, theta[0]), kane.rot(2, theta[1]), kane.rot(3, theta[2])])


def vee_jacobian(R: ca.SX, q: ca.SX) -> ca.SX:
    """Columns j: vee(Rᵀ ∂R/∂q_j) — the body-axes angular velocity per unit q̇_j."""
    cols = []
    for j in range(q.size1()):
        W = ca.mtimes(R.T, ca.jacobian(ca.vec(R), q[j]).reshape((3, 3)))
        cols.append(ca.vertcat(W[2, 1], W[0, 2], W[1, 0]))
    return ca.horzcat(*cols)


def chain_kinematics(lk, qi, R_S=None):
    """Plain forward kinematics of one linkage (no velocities).

    Parameters
    ----------
    lk : params.Linkage
    qi : SX, 6 × 1
        The linkage's angles, reference order.

    Returns
    -------
    dict
        DCMs ``R_S``, ``R_R`` … ``R_F`` (columns: unit vectors in S) and positions (in S)
        ``O``, ``A2``, ``Po``, ``F1``, ``Ao``, ``A3``, ``Fo``.
    """
    R = {"S": ca.SX(lk.R_S_Si)}
    for child, parent, axis, j, sign in CHAIN:
        R[child] = ca.mtimes(R[parent], kane.rot(axis, sign * qi[j]))
    R["F"] = ca.mtimes(R["Fi"], ca.SX(lk.flotor_dcm.T))
    O = ca.SX(lk.lower_stinger.reshape(3, 1))

    def at(frame, base, v):
        return base + ca.mtimes(R[frame], ca.SX(np.asarray(v).reshape(3, 1)))

    A2 = at("P", O, lk.upper_stinger)
    F1 = at("A", A2, lk.cross_flexure)
    pts = dict(O=O, A2=A2, Po=at("P", O, lk.pushrod_com), F1=F1, Ao=at("A", A2, lk.arm_com),
               A3=at("A", A2, lk.coil_point), Fo=at("Fi", F1, lk.flotor_com))
    return {**{"R_" + k: v for k, v in R.items()}, **pts}


def chain_inverse(lk, p_Fo: ca.SX, R_F: ca.SX, branch: float):
    """Closed-form inverse kinematics of one linkage.

    Given the flotor pose (mass centre ``p_Fo`` and DCM ``R_F``, in S), the cross flexure F1
    and its axis are known; the arm turns about that axis by Q1 until the upper stinger is
    one pushrod length from O (``a cos Q1 + b sin Q1 = c``, two roots; ``branch`` ±1 picks
    the one continuous from home); the pushrod then points at the upper stinger, which fixes
    Q2, Q3 (upper stinger) and, through the 3-2-1 sequence, Q4, Q5, Q6 (lower stinger).

    Returns
    -------
    q : SX, 6 × 1
    reach : SX scalar
        ``c / √(a² + b²)``: |reach| < 1 reachable, = 1 at the singular (fully extended or
        folded) configuration; the angles are clipped there instead of becoming NaN.
    transmission : SX scalar
        ``P2 · A2 = cos Q2 cos Q3``, the cosine of the angle between the pushrod and the
        direction in which the arm swings about the cross flexure: 1 at home, 0 where the
        chain Jacobian is singular (the pushrod in the plane of the arm and the flexure axis,
        collinear with the arm when Q2 = 0: fully extended, reach → +1, or folded, −1).
    length : SX scalar
        |O F1|, the linkage's stator-to-flotor span, ft.
    """
    R_Fi = ca.mtimes(R_F, ca.SX(lk.flotor_dcm))
    F1 = p_Fo - ca.mtimes(R_Fi, ca.SX(lk.flotor_com.reshape(3, 1)))
    w = ca.mtimes(R_Fi.T, F1 - ca.SX(lk.lower_stinger.reshape(3, 1)))  # O→F1, F_i axes
    c1, c2, c3 = (float(x) for x in lk.cross_flexure)
    Lp = lk.pushrod_length
    # A2 = F1 − A c, A = F_i rot3(Q1);  |w − rot3(Q1) c|² = Lp²
    a = w[0] * c1 + w[1] * c2
    b = w[1] * c1 - w[0] * c2
    rhs = 0.5 * (ca.dot(w, w) + c1 * c1 + c2 * c2 + c3 * c3 - Lp * Lp) - w[2] * c3
    rho = ca.sqrt(a * a + b * b)
    reach = rhs / rho
    q1 = ca.atan2(b, a) + branch * ca.acos(ca.fmin(1.0, ca.fmax(-1.0, reach)))
    q1 = ca.atan2(ca.sin(q1), ca.cos(q1))
    R_A = ca.mtimes(R_Fi, kane.rot(3, q1))
    A2 = F1 - ca.mtimes(R_A, ca.SX(lk.cross_flexure.reshape(3, 1)))
    d = ca.mtimes(R_A.T, A2 - ca.SX(lk.lower_stinger.reshape(3, 1)))  # O→A2, A axes
    # rot3(−Q3) rot1(−Q2) (0, Lp, 0) = (Lp cQ2 sQ3, Lp cQ2 cQ3, −Lp sQ2) = d
    q2 = ca.atan2(-d[2], ca.sqrt(d[0] * d[0] + d[1] * d[1]))
    q3 = ca.atan2(d[0], d[1])
    R_P = ca.mtimes([R_A, kane.rot(3, -q3), kane.rot(1, -q2)])
    M = ca.mtimes(ca.SX(lk.R_S_Si).T, R_P)  # = rot3(Q4) rot2(Q5) rot1(Q6)
    q4 = ca.atan2(M[1, 0], M[0, 0])
    q5 = ca.atan2(-M[2, 0], ca.sqrt(M[0, 0] ** 2 + M[1, 0] ** 2))
    q6 = ca.atan2(M[2, 1], M[2, 2])
    transmission = ca.cos(q2) * ca.cos(q3)  # P2 · A2: 1 at home, 0 when singular
    return ca.vertcat(q1, q2, q3, q4, q5, q6), reach, transmission, ca.norm_2(w)


def home_branch(lk, p0, R0) -> float:
    """Pick the inverse-kinematics root that gives Q1 = 0 at home."""
    for branch in (1.0, -1.0):
        q = chain_inverse(lk, ca.SX(p0.reshape(3, 1)), ca.SX(R0), branch)[0]
        if abs(float(ca.evalf(q[0]))) < 1e-6:
            return branch
    raise ValueError(f"actuator {lk.index}: no inverse-kinematics root passes through home")


def pose_kinematics(x: ca.SX, R_H: np.ndarray, p0: np.ndarray):
    """The flotor pose from the 12-state ``x = [r, theta, v, w]``.

    Returns
    -------
    p : SX (3,)
        The mass centre in S, ft (``p0`` at home).
    R_F : SX (3, 3)
        The flotor's DCM (columns: F's unit vectors in S).
    rates : SX (6,)
        ẋ's kinematic half ``[ṙ, θ̇] = [v, E(θ)⁻¹ w]`` (``ω_F = E θ̇``).
    """
    r, th, v, w = x[0:3], x[3:6], x[6:9], x[9:12]
    E = vee_jacobian(euler123(th), th)  # ω_F = E θ̇
    R_F = ca.mtimes(ca.SX(R_H), euler123(th))
    p = ca.SX(p0.reshape(3, 1)) + ca.mtimes(ca.SX(R_H), r)
    return p, R_F, ca.vertcat(v, ca.solve(E, w))
