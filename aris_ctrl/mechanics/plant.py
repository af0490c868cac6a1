"""The ARIS truth model and nonlinear Kane model, built with :mod:`aris_ctrl.mechanics.kane`.

Frames and conventions
----------------------
* ``S``: the stator (station) frame of the model file; its origin is where the flotor's
  mass centre sits at home.  The engine's base frame N is S.
* ``H``: the flotor's *home* frame, fixed in the stator, equal to the flotor frame F when
  all 48 angles are zero.  Translations and stator accelerations are given in H axes, so
  "x" is the rack's own x axis.
* Flotor pose: ``r`` (3) — displacement of the flotor mass centre from home, H axes, ft;
  ``theta`` (3) — body-fixed 1-2-3 angles (roll, pitch, yaw) taking H into F, rad.
* Independent generalized speeds (the state's rates): ``u_s = [v; w]`` — ``v`` the flotor
  mass-centre velocity relative to the stator in H axes (so v = ṙ), ``w`` the flotor's
  angular velocity relative to the stator in F axes.  The reference instead takes actuator
  1's six joint rates; the flotor twist has no singularity when linkage 1 is singular and is
  what a control engineer wants as states.
* Simulation state ``x = [r, theta, v, w]`` (12).

The linkage (reference §4.1, with the prose and eq. 12–17 where eq. 1–6 and 18 disagree)
---------------------------------------------------------------------------------------
For linkage i (angles ``q[6n:6n+6]`` = Q(1+6n) … Q(6+6n)):

  S_i  fixed in S (``stator_dcm``)
  R_i  = S_i turned by Q4 about S_i3     (eq. 1)
  Q_i  = R_i turned by Q5 about R_i2     (eq. 2 prints SIMPROT(Sa, Ra, 2, Q5): typo)
  P_i  = Q_i turned by Q6 about Q_i1     (eq. 3 prints axis 2: typo)    pushrod
  T_i  = P_i turned by Q2 about P_i1     (eq. 4 prints axis 2: typo)
  A_i  = T_i turned by Q3 about T_i3     (eq. 5 prints axis 2: typo)    arm
  F_i  = A_i turned by −Q1 about A_i3    (A turns by +Q1 about F3 rel. F; eq. 6, 17, 19)
  F    = F_i · (``flotor_dcm``)ᵀ                                         flotor
  (eq. 18 prints W_Aa_Pa = U2·Pa2 + U3·Ta3; the prose and eq. 15 say Pa1.)

Points: O_i (lower stinger, fixed in S), A2 = O + P·upper_stinger (upper stinger),
Po = O + P·pushrod_com, F1 = A2 + A·cross_flexure (cross flexure),
Ao = A2 + A·arm_com, A3 = A2 + A·coil_point (Lorentz coil), Fo = F1 + F_i·flotor_com.

Umbilicals (reference Part Three): each is a parallel spring and damper acting on its flotor
attachment point, ``−K δ − C δ̇`` with δ the point's displacement from its home position
(isotropic, no preload).

Loads: torsional springs and dampers at every joint as generalized forces −k q − c q̇
(an exact potential ½ k q², so energy is conserved; the reference's TORQUE form, eq. 56–60,
is the same at home where the gimbal axes are orthogonal); the coil force (input, lbf)
along the stator-fixed ``coil_direction`` at A3; the direct disturbance, a force at a
flotor point plus a torque; the indirect disturbance, the stator's translational and
angular acceleration (its angular velocity, ~1e-3 rad/s on orbit, is neglected).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..conventions import DIST_POINT, plant_input_names
from ..model.data import Model
from . import kane
from .linkage import (
    CHAIN,
    chain_inverse,
    chain_kinematics,
    home_branch,
    pose_kinematics,
    vee_jacobian,
)

__all__ = [
    "ArisPlant",
    "TruthModel",
    "build_plant",
    "build_truth",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
]

#: Names of the :attr:`ArisPlant.outputs` Function's results, in order.
OUTPUT_NAMES = ("q", "reach", "transmission", "length", "closure", "energy", "kinetic",
                "position_S", "udot", "accel", "gap")


#: Names of the plant's input vector (:func:`aris_ctrl.conventions.plant_input_names`).
INPUT_NAMES = plant_input_names


@dataclass
class ArisPlant:
    """The nonlinear ARIS model as CasADi Functions (built once per model variant).

    Attributes
    ----------
    model : params.Model
    n_act : int
        Number of actuators (linkages).
    rhs : casadi.Function
        ``(x[12], w[n_act+12], k[6n], c[6n], r_d[3], d_frame) → ẋ[12]``: the simulation
        right-hand side; ``w`` is ordered as :func:`INPUT_NAMES` (coil forces lbf, direct
        force lbf and torque lbf·ft, stator acceleration ft/s² and angular acceleration
        rad/s², all in H axes except the direct force/torque, which are in F axes when
        ``d_frame`` = 0 and in H axes when 1); ``r_d`` is the direct force's point of
        application relative to the mass centre, F axes, ft.
    inverse : casadi.Function
        ``(x[12]) → (q[6n], reach[n], transmission[n], length[n])``: the 48 angles on the
        home branch and each linkage's singularity measures (see :func:`chain_inverse`).
    outputs : casadi.Function
        ``(x, w, k, c, r_d, d_frame) → (q[6n], reach[n], transmission[n], length[n],
        closure[n], energy, kinetic, position_S[3], udot[6], accel[3h], gap[n])``
        (:data:`OUTPUT_NAMES`; by name: :meth:`named_outputs`): closure is each chain's
        forward-kinematics residual (ft or DCM element), energy kinetic + spring (ft·lbf),
        kinetic the kinetic energy alone (ft·lbf), position_S the mass centre in S (ft),
        udot the twist rate (ft/s², rad/s²), accel the h accelerometer heads' absolute
        acceleration (F axes, ft/s²), gap each coil's displacement from home along its
        force line (ft).
    dynamics : casadi.Function
        ``(q[6n], u_s[6], w, k, c, r_d, d_frame) → (M[6×6], f[6])``: Kane's reduced equations.
    constraint_matrix : casadi.Function
        ``q → A_rs`` ((6n−6) × 6).
    joint_rates : casadi.Function
        ``(q, u_s) → q̇`` (6n): every linkage's joint rates from the flotor twist.
    kinetic_energy : casadi.Function
        ``(q, u_s) → T``, summed body by body (½ m v² + ½ ω·Iω); the ``outputs`` use the
        equal and cheaper ½ u_sᵀ M u_s.
    kane : kane.KaneEquations
        The symbolic equations (for inspection).
    """

    model: Model
    n_act: int
    rhs: ca.Function
    inverse: ca.Function
    outputs: ca.Function
    dynamics: ca.Function
    constraint_matrix: ca.Function
    joint_rates: ca.Function
    kinetic_energy: ca.Function
    kane: kane.KaneEquations | None
    home_position: np.ndarray
    R_S_H: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def input_names(self):
        return INPUT_NAMES(self.n_act)

    def default_parameters(self):
        """``(k, c, r_d, d_frame)`` from the model file and the reference's test point.

        Returns
        -------
        k, c : ndarray (6n,)
            Joint stiffness, lbf·ft/rad, and damping, lbf·ft·s/rad (the model file's).
        r_d : ndarray (3,)
            Direct force's point of application, F axes, ft (:data:`DIST_POINT`).
        d_frame : float
            0: direct force and torque in F axes; 1: in H axes.
        """
        k = np.concatenate([lk.stiffness for lk in self.model.linkages])
        c = np.concatenate([lk.damping for lk in self.model.linkages])
        return k, c, np.array(DIST_POINT), 0.0

    @property
    def n_parameters(self) -> int:
        """Length of the packed parameter vector ``[k (6n), c (6n), r_d (3), d_frame]``."""
        return 12 * self.n_act + 4

    def parameters(self, stiffness=None, damping=None, dist_point=None,
                   dist_frame: str = "flotor") -> np.ndarray:
        """The packed parameter vector ``[k (6n), c (6n), r_d (3), d_frame]`` (the one place
        it is assembled; :meth:`split_parameters` takes it apart).

        Parameters
        ----------
        stiffness, damping : float or array_like (6n,), optional
            Joint stiffness, lbf·ft/rad, and damping, lbf·ft·s/rad; default the model's.
        dist_point : array_like (3,), optional
            Where the direct force acts, F axes, ft; default :data:`DIST_POINT`.
        dist_frame : {"flotor", "stator"}
            Axes of the direct force and torque: F (flotor) or H (stator-fixed home frame).

        Returns
        -------
        ndarray (12n + 4,)
        """
        k, c, rd, _ = self.default_parameters()
        if stiffness is not None:
            k = np.broadcast_to(np.asarray(stiffness, float), k.shape).copy()
        if damping is not None:
            c = np.broadcast_to(np.asarray(damping, float), c.shape).copy()
        if dist_point is not None:
            rd = np.asarray(dist_point, float)
        if dist_frame not in ("flotor", "stator"):
            raise ValueError("dist_frame must be 'flotor' or 'stator'")
        return np.concatenate([k, c, rd, [1.0 if dist_frame == "stator" else 0.0]])

    def split_parameters(self, P) -> tuple:
        """``(k, c, r_d, d_frame)`` of a packed parameter vector (numeric or symbolic), as
        the plant's Functions take them: ``f(x, w, *plant.split_parameters(P))``."""
        n = self.n_act
        return P[:6 * n], P[6 * n:12 * n], P[12 * n:12 * n + 3], P[12 * n + 3]

    def named_outputs(self, x, w, P) -> dict:
        """The :attr:`outputs` Function's results by name (:data:`OUTPUT_NAMES`) for state
        ``x``, inputs ``w`` and packed parameters ``P`` (numeric or symbolic)."""
        args = dict(zip(("k", "c", "r_d", "d_frame"), self.split_parameters(P), strict=True))
        return self.outputs.call({"x": x, "w": w, **args})


def _flotor_twist_map(R_H: np.ndarray, R_F: ca.SX, p: ca.SX, q: ca.SX) -> ca.SX:
    """Jacobian (6 × len(q)) of the flotor twist [v in H axes; ω in F axes] wrt q̇."""
    Jv = ca.mtimes(ca.SX(R_H.T), ca.jacobian(p, q))
    return ca.vertcat(Jv, vee_jacobian(R_F, q))


def _flotor_loads(ks: kane.KaneSystem, F: kane.Frame, Fo: kane.Point, R_H: np.ndarray,
                  f_d, t_d, r_d, d_frame):
    """Direct disturbance: a force at flotor point r_d (F axes) plus a torque, with
    components in F (d_frame = 0) or in H (d_frame = 1)."""
    P = ks.point_fixed_in(F, Fo, r_d, "P_d")
    RH = ca.SX(R_H)
    ks.force(P, (1 - d_frame) * F.express(f_d) + d_frame * ca.mtimes(RH, f_d))
    ks.torque(F, (1 - d_frame) * F.express(t_d) + d_frame * ca.mtimes(RH, t_d))


def _linkage_constraints(ks: kane.KaneSystem, links, q, u, R_H):
    """Linkage 1's kinematic differential equations (its joint rates from the twist through
    its chain Jacobian J_1) and the velocity constraints J_i q̇_i − u_s = 0 of linkages
    2…n (A_rs = the stack of J_i⁻¹, solved block by block); returns each chain's forward
    kinematics."""
    n_act = len(links)
    fk = [chain_kinematics(lk, q[6 * i:6 * i + 6]) for i, lk in enumerate(links)]
    J = [_flotor_twist_map(R_H, fk[i]["R_F"], fk[i]["Fo"], q[6 * i:6 * i + 6])
         for i in range(n_act)]

    u_s = u[0:6]
    qd1 = kane.block_solve(J[0], u_s)
    # q̈_1 = J_1⁻¹ (u̇_s − J̇_1 q̇_1): differentiate J_1, not its inverse
    V = ca.SX.sym("V", 6)
    J1dot_qd = ca.substitute(ca.jtimes(ca.mtimes(J[0], V), q[0:6], V), V, qd1)
    qdd1 = kane.block_solve(J[0], ks.ud[0:6] - J1dot_qd)
    ks.kinematic_equations(ca.vertcat(qd1, u[6:]), ca.vertcat(qdd1, ks.ud[6:]))
    if n_act > 1:
        B = ca.SX(6 * (n_act - 1), 6 * n_act)
        for i in range(1, n_act):
            rows = list(range(6 * (i - 1), 6 * i))
            B[rows, list(range(6))] = -ca.SX.eye(6)
            B[rows, list(range(6 * i, 6 * i + 6))] = J[i]
        ks.constrain(dependent=range(6, 6 * n_act), B=B)
    return fk


def _linkage_bodies(ks: kane.KaneSystem, links, q, f_act) -> None:
    """The pushrod and arm of every linkage (frames by the chain table), and its coil force
    along the stator-fixed ``coil_direction`` at A3."""
    for i, lk in enumerate(links):
        qi = q[6 * i:6 * i + 6]
        fr = {"S": ks.fixed_frame(ks.N, f"S{i + 1}", lk.R_S_Si)}
        for child, parent, axis, j, sign in CHAIN[:5]:
            fr[child] = ks.simprot(fr[parent], f"{child}{i + 1}", axis, sign * qi[j])
        O = ks.point("O", ca.SX(lk.lower_stinger.reshape(3, 1)), ca.SX.zeros(3, 1),
                     ca.SX.zeros(3, 1))
        A2 = ks.point_fixed_in(fr["P"], O, lk.upper_stinger, f"A2_{i + 1}")
        Po = ks.point_fixed_in(fr["P"], O, lk.pushrod_com, f"Po_{i + 1}")
        Ao = ks.point_fixed_in(fr["A"], A2, lk.arm_com, f"Ao_{i + 1}")
        A3 = ks.point_fixed_in(fr["A"], A2, lk.coil_point, f"A3_{i + 1}")
        if lk.pushrod.mass or lk.pushrod.inertia.any():
            ks.body(f"pushrod{i + 1}", fr["P"], Po, lk.pushrod.mass, lk.pushrod.inertia)
        if lk.arm.mass or lk.arm.inertia.any():
            ks.body(f"arm{i + 1}", fr["A"], Ao, lk.arm.mass, lk.arm.inertia)
        ks.force(A3, f_act[i] * ca.SX(lk.coil_direction.reshape(3, 1)))


def _flotor(ks: kane.KaneSystem, model: Model, fk, u, R_H, p0, direct, kq, cq, q):
    """The flotor (orientation through linkage 1, velocities from the twist), the direct
    disturbance ``(f_d, t_d, r_d, d_frame)``, the joint springs and dampers and the
    umbilicals; returns the umbilicals' potential energy."""
    RH = ca.SX(R_H)
    f_d, t_d, r_d, d_frame = direct
    R_F = fk[0]["R_F"]
    F = ks.frame("F", R_F, ca.mtimes(R_F, u[3:6]), ca.mtimes(R_F, ks.ud[3:6]))
    Fo = ks.point("Fo", fk[0]["Fo"], ca.mtimes(RH, u[0:3]), ca.mtimes(RH, ks.ud[0:3]))
    ks.body("flotor", F, Fo, model.flotor.mass, model.flotor.inertia)
    _flotor_loads(ks, F, Fo, R_H, f_d, t_d, r_d, d_frame)
    ks.generalized_force(-kq * q - cq * ks.qdot)
    V_umb = ca.SX(0)
    for umb in model.umbilicals:  # parallel spring-damper at the flotor attachment point
        Pu = ks.point_fixed_in(F, Fo, umb.flotor_point, umb.name)
        delta = Pu.pos - ca.SX((p0 + R_H @ umb.flotor_point).reshape(3, 1))
        ks.force(Pu, -umb.stiffness * delta - umb.damping * Pu.vel)
        V_umb += 0.5 * umb.stiffness * ca.dot(delta, delta)
    return V_umb


def _state_functions(model: Model, ks, eq, fk, q, u, dynamics, params, p0, R_H, kq, V_umb,
                     a_s, al_s):
    """The Functions of the 12-state: ``rhs`` (closed-form inverse kinematics → Kane's
    reduced equations), ``inverse``, ``outputs`` and ``kinetic_energy``."""
    links, n_act = model.linkages, model.n_actuators
    u_s = u[0:6]
    # simulation state → angles (closed-form inverse kinematics) → dynamics
    x = ca.SX.sym("x", 12)
    p_x, R_x, kin = pose_kinematics(x, R_H, p0)
    inv = [chain_inverse(lk, p_x, R_x, home_branch(lk, p0, R_H)) for lk in links]
    q_x = ca.vertcat(*[v[0] for v in inv])
    reach, transmission, length = (ca.vertcat(*[v[j] for v in inv]) for j in (1, 2, 3))
    M_x, f_x = dynamics(q_x, x[6:12], *params)
    ud = ca.solve(M_x, f_x)
    rhs = ca.Function("aris_rhs", [x] + params, [ca.vertcat(kin, ud)],
                      ["x", "w", "k", "c", "r_d", "d_frame"], ["xdot"], {"cse": True})
    inverse = ca.Function("aris_inverse", [x], [q_x, reach, transmission, length], ["x"],
                          ["q", "reach", "transmission", "length"])

    # outputs: closure error of every chain, energies, accelerometer-free flotor acceleration
    fk_fun = ca.Function("fk", [q], [ca.vertcat(*[ca.vertcat(f["Fo"], ca.vec(f["R_F"]))
                                                  for f in fk])])
    chains = fk_fun(q_x)
    closure = []
    for i in range(n_act):
        ci = chains[12 * i:12 * i + 12]
        closure.append(ca.fmax(ca.norm_inf(ci[0:3] - p_x),
                               ca.norm_inf(ci[3:12] - ca.vec(R_x))))
    accel, gap = _sensors(model, fk, q, q_x, x, p_x, R_x, ud, a_s, al_s, R_H)
    kinetic = ca.substitute(ks.kinetic_energy(), u, eq.u_full)
    kinetic_fun = ca.Function("kinetic_energy", [q, u_s], [kinetic], ["q", "u_s"], ["T"])
    T_x = 0.5 * ca.dot(x[6:12], ca.mtimes(M_x, x[6:12]))  # = Σ bodies ½ m v² + ½ ω·Iω
    V_x = 0.5 * ca.dot(kq * q_x, q_x) + ca.substitute(V_umb, q, q_x)
    outputs = ca.Function(
        "aris_outputs", [x] + params,
        [q_x, reach, transmission, length, ca.vertcat(*closure), T_x + V_x, T_x, p_x, ud,
         accel, gap],
        ["x", "w", "k", "c", "r_d", "d_frame"], list(OUTPUT_NAMES))
    return rhs, inverse, outputs, kinetic_fun


def build_plant(model: Model) -> ArisPlant:
    """Build the nonlinear ARIS model for ``model`` (any number of linkages ≥ 1).

    The 6n angles are the generalized coordinates; the speeds are the flotor twist u_s (6)
    and the joint rates of linkages 2…n (the 6n − 6 dependent speeds).  Linkage 1's joint
    rates follow from the twist through its chain Jacobian J_1 (its kinematic differential
    equations); the other linkages' rates are made dependent by the velocity constraints
    J_i q̇_i − u_s = 0 (the reference's eq. 66–71: every chain gives the flotor the same
    velocity and angular velocity), so A_rs is the stack of J_i⁻¹ — solved block by block.
    """
    n_act = model.n_actuators
    links = model.linkages
    p0, R_H = model.home_pose()
    q = ca.SX.sym("q", 6 * n_act)
    u = ca.SX.sym("u", 6 * n_act)
    t = ca.SX.sym("t")
    w_in = ca.SX.sym("w", n_act + 12)
    kq = ca.SX.sym("k", 6 * n_act)
    cq = ca.SX.sym("c", 6 * n_act)
    r_d = ca.SX.sym("r_d", 3)
    d_frame = ca.SX.sym("d_frame")
    f_act, f_d, t_d = w_in[:n_act], w_in[n_act:n_act + 3], w_in[n_act + 3:n_act + 6]
    a_s, al_s = w_in[n_act + 6:n_act + 9], w_in[n_act + 9:n_act + 12]

    u_s = u[0:6]
    ks = kane.KaneSystem(q, u, t)
    fk = _linkage_constraints(ks, links, q, u, R_H)
    ks.base_motion(acc_origin=ca.mtimes(ca.SX(R_H), a_s), alpha=ca.mtimes(ca.SX(R_H), al_s))
    _linkage_bodies(ks, links, q, f_act)
    V_umb = _flotor(ks, model, fk, u, R_H, p0, (f_d, t_d, r_d, d_frame), kq, cq, q)
    eq = ks.equations()
    params = [w_in, kq, cq, r_d, d_frame]
    dynamics = ca.Function("aris_dynamics", [q, u_s] + params, [eq.M, eq.f],
                           ["q", "u_s", "w", "k", "c", "r_d", "d_frame"], ["M", "f"])
    A_fun = ca.Function("A_rs", [q], [eq.A], ["q"], ["A_rs"])
    rates = ca.Function("joint_rates", [q, u_s], [eq.qdot], ["q", "u_s"], ["qdot"])

    rhs, inverse, outputs, kinetic_fun = _state_functions(
        model, ks, eq, fk, q, u, dynamics, params, p0, R_H, kq, V_umb, a_s, al_s)
    return ArisPlant(model=model, n_act=n_act, rhs=rhs, inverse=inverse, outputs=outputs,
                     dynamics=dynamics, constraint_matrix=A_fun, joint_rates=rates,
                     kinetic_energy=kinetic_fun, kane=eq,
                     home_position=p0, R_S_H=R_H,
                     info={"n_bodies": len(ks.bodies), "n_q": 6 * n_act, "n_u": 6 * n_act,
                           "n_constraints": 6 * (n_act - 1)})


def _sensors(model, fk, q, q_x, x, p_x, R_x, ud, a_s, al_s, R_H):
    """Accelerometer heads (absolute acceleration, F axes, ft/s²) and coil gaps (ft).

    A head at r (F axes) measures the inertial acceleration of its point: the stator's
    acceleration field a_S + α_S × p (station angular velocity neglected) plus the
    acceleration relative to the stator, v̇ + α × r + ω × (ω × r).  The gap of actuator i is
    the displacement of its coil point A3 from home along the coil's force direction.
    """
    RH = ca.SX(R_H)
    w_F = ca.mtimes(R_x, x[9:12])
    al_F = ca.mtimes(R_x, ud[3:6]) + ca.mtimes(RH, al_s)
    accel = []
    for head in model.accelerometers:
        r = ca.mtimes(R_x, ca.SX(head.position.reshape(3, 1)))
        a = (ca.mtimes(RH, ud[0:3] + a_s) + kane.cross(ca.mtimes(RH, al_s), p_x + r)
             + kane.cross(al_F, r) + kane.cross(w_F, kane.cross(w_F, r)))
        accel.append(ca.mtimes(R_x.T, a))
    A3 = ca.Function("A3", [q], [ca.horzcat(*[f["A3"] for f in fk])])
    A3_home = np.array(A3(np.zeros(q.size1())))
    A3_x = A3(q_x)
    gap = [ca.dot(ca.SX(lk.coil_direction.reshape(3, 1)), A3_x[:, i] - A3_home[:, i])
           for i, lk in enumerate(model.linkages)]
    return (ca.vertcat(*accel) if accel else ca.SX(0, 1)), ca.vertcat(*gap)


@dataclass
class TruthModel:
    """The free rigid rack in zero g (reference §3), same state and disturbance inputs as
    :class:`ArisPlant` (``w`` has only the 12 disturbance components: direct force, torque,
    stator acceleration, angular acceleration)."""

    model: Model
    rhs: ca.Function
    R_S_H: np.ndarray
    home_position: np.ndarray


def build_truth(model: Model) -> TruthModel:
    """The flotor alone, built with the Kane engine: 6 coordinates (pose), 6 speeds."""
    p0, R_H = model.home_pose()
    x = ca.SX.sym("x", 12)
    w_in = ca.SX.sym("w", 12)
    r_d = ca.SX.sym("r_d", 3)
    d_frame = ca.SX.sym("d_frame")
    pose, u = x[0:6], x[6:12]
    ks = kane.KaneSystem(pose, u)
    p, R_F, kin = pose_kinematics(x, R_H, p0)
    ks.kinematic_equations(kin)
    RH = ca.SX(R_H)
    ks.base_motion(acc_origin=ca.mtimes(RH, w_in[6:9]), alpha=ca.mtimes(RH, w_in[9:12]))
    F = ks.frame("F", R_F, ca.mtimes(R_F, u[3:6]), ca.mtimes(R_F, ks.ud[3:6]))
    Fo = ks.point("Fo", p, ca.mtimes(RH, u[0:3]), ca.mtimes(RH, ks.ud[0:3]))
    ks.body("flotor", F, Fo, model.flotor.mass, model.flotor.inertia)
    _flotor_loads(ks, F, Fo, R_H, w_in[0:3], w_in[3:6], r_d, d_frame)
    eq = ks.equations()
    ud = ca.solve(eq.M, eq.f)
    rhs = ca.Function("truth_rhs", [x, w_in, r_d, d_frame], [ca.vertcat(kin, ud)],
                      ["x", "w", "r_d", "d_frame"], ["xdot"])
    return TruthModel(model=model, rhs=rhs, R_S_H=R_H, home_position=p0)
