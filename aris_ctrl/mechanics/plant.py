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

Physical parameters: the flotor's mass and central inertia and every umbilical's stiffness
and damping are an input of the Functions (``phys``, :data:`PHYSICAL_LAYOUT`), as the joint
stiffness and damping are, so one build (one cache entry, one compiled library) serves every
member of an uncertainty set; :meth:`ArisPlant.with_physical` gives the same plant with other
default values.  The pushrods' and arms' mass data and the geometry stay numbers of the graph.

Loads: torsional springs and dampers at every joint as generalized forces −k q − c q̇
(an exact potential ½ k q², so energy is conserved; the reference's TORQUE form, eq. 56–60,
is the same at home where the gimbal axes are orthogonal); the coil force (input, lbf)
along the stator-fixed ``coil_direction`` at A3; the direct disturbance, a force at a
flotor point plus a torque; the indirect disturbance, the stator's translational and
angular acceleration (its angular velocity, ~1e-3 rad/s on orbit, is neglected).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from ..conventions import DIST_POINT, plant_input_names
from ..model.data import Model
from . import kane
from .chains import ChainKinematics, FlotorLoads, chain_axes, flotor_twist_equations, ldl_solve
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
    "PHYSICAL_LAYOUT",
    "PARAMETER_INPUTS",
    "inertia_matrix",
    "inertia_vector",
    "physical_vector",
    "TruthModel",
    "build_plant",
    "build_truth",
    "FORMULATIONS",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
]

#: How :func:`build_plant` forms the reduced equations: ``"chains"`` (the default) chain by
#: chain in flotor-twist coordinates (:mod:`aris_ctrl.mechanics.chains`), ``"expanded"``
#: Kane's M and f of the whole system as one graph (:mod:`aris_ctrl.mechanics.kane`).  The
#: same equations; ``"expanded"`` is kept for comparison.
FORMULATIONS = ("chains", "expanded")

#: Names of the :attr:`ArisPlant.outputs` Function's results, in order.
OUTPUT_NAMES = ("q", "reach", "transmission", "length", "closure", "energy", "kinetic",
                "position_S", "udot", "accel", "gap")


#: The physical parameters (the Functions' ``phys`` input), in order: name, length (``u``:
#: the number of umbilicals), unit.  The inertia is ``[I11, I22, I33, I12, I23, I31]``, the
#: flotor's central inertia in its own frame (the model file's order; the products are the
#: matrix entries, :func:`inertia_matrix`); the umbilicals are in the model file's order.
PHYSICAL_LAYOUT = (("flotor_mass", "1", "slug"), ("flotor_inertia", "6", "slug*ft^2"),
                   ("umbilical_stiffness", "u", "lbf/ft"),
                   ("umbilical_damping", "u", "lbf*s/ft"))

#: The Functions' parameter inputs after ``x`` and ``w``, by name.
PARAMETER_INPUTS = ("k", "c", "r_d", "d_frame", "phys")


def inertia_matrix(v):
    """The symmetric 3 × 3 inertia of ``v = [I11, I22, I33, I12, I23, I31]`` (numeric:
    ndarray; SX: SX), slug·ft²."""
    if isinstance(v, ca.SX):
        return ca.vertcat(ca.horzcat(v[0], v[3], v[5]), ca.horzcat(v[3], v[1], v[4]),
                          ca.horzcat(v[5], v[4], v[2]))
    a = np.asarray(v, float).ravel()
    return np.array([[a[0], a[3], a[5]], [a[3], a[1], a[4]], [a[5], a[4], a[2]]])


def inertia_vector(I) -> np.ndarray:
    """``[I11, I22, I33, I12, I23, I31]`` of a symmetric 3 × 3 inertia (slug·ft²)."""
    I = np.asarray(I, float)
    return np.array([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[1, 2], I[2, 0]])


def physical_vector(model: Model) -> np.ndarray:
    """The model's physical parameters as the ``phys`` input (:data:`PHYSICAL_LAYOUT`)."""
    return np.concatenate([[float(model.flotor.mass)], inertia_vector(model.flotor.inertia),
                           [float(u.stiffness) for u in model.umbilicals],
                           [float(u.damping) for u in model.umbilicals]])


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
        ``(x[12], w[n_act+12], k[6n], c[6n], r_d[3], d_frame, phys[7+2u]) → ẋ[12]``: the
        simulation right-hand side; ``w`` is ordered as :func:`INPUT_NAMES` (coil forces lbf, direct
        force lbf and torque lbf·ft, stator acceleration ft/s² and angular acceleration
        rad/s², all in H axes except the direct force/torque, which are in F axes when
        ``d_frame`` = 0 and in H axes when 1); ``r_d`` is the direct force's point of
        application relative to the mass centre, F axes, ft; ``phys`` the physical
        parameters (:data:`PHYSICAL_LAYOUT`: flotor mass and inertia, each umbilical's
        stiffness and damping).
    inverse : casadi.Function
        ``(x[12]) → (q[6n], reach[n], transmission[n], length[n])``: the 48 angles on the
        home branch and each linkage's singularity measures (see :func:`chain_inverse`).
    outputs : casadi.Function
        ``(x, w, k, c, r_d, d_frame, phys) → (q[6n], reach[n], transmission[n], length[n],
        closure[n], energy, kinetic, position_S[3], udot[6], accel[3h], gap[n])``
        (:data:`OUTPUT_NAMES`; by name: :meth:`named_outputs`): closure is each chain's
        forward-kinematics residual (ft or DCM element), energy kinetic + spring (ft·lbf),
        kinetic the kinetic energy alone (ft·lbf), position_S the mass centre in S (ft),
        udot the twist rate (ft/s², rad/s²), accel the h accelerometer heads' absolute
        acceleration (F axes, ft/s²), gap each coil's displacement from home along its
        force line (ft).
    dynamics : casadi.Function
        ``(q[6n], u_s[6], w, k, c, r_d, d_frame, phys) → (M[6×6], f[6])``: Kane's reduced
        equations.
    constraint_matrix : casadi.Function
        ``q → A_rs`` ((6n−6) × 6).
    joint_rates : casadi.Function
        ``(q, u_s) → q̇`` (6n): every linkage's joint rates from the flotor twist.
    kinetic_energy : casadi.Function
        ``(q, u_s, phys) → T``, summed body by body (½ m v² + ½ ω·Iω); the ``outputs`` use the
        equal and cheaper ½ u_sᵀ M u_s.
    kane : kane.KaneEquations
        The symbolic equations (for inspection).
    physical : ndarray (7 + 2u,) or None
        The physical parameters :meth:`parameters` packs by default; None: the model's
        (:meth:`with_physical` sets them).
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
    physical: np.ndarray | None = None

    @property
    def input_names(self):
        return INPUT_NAMES(self.n_act)

    @property
    def n_umbilicals(self) -> int:
        return len(self.model.umbilicals)

    def parameter_slices(self) -> dict:
        """Name → slice of the packed parameter vector :meth:`parameters`: ``stiffness``,
        ``damping`` (6n each), ``dist_point`` (3), ``dist_frame`` (1), then the physical
        parameters of :data:`PHYSICAL_LAYOUT` (``flotor_mass``, ``flotor_inertia``,
        ``umbilical_stiffness``, ``umbilical_damping``) and ``physical`` (all of them)."""
        n, u = self.n_act, self.n_umbilicals
        sizes = [("stiffness", 6 * n), ("damping", 6 * n), ("dist_point", 3),
                 ("dist_frame", 1), ("flotor_mass", 1), ("flotor_inertia", 6),
                 ("umbilical_stiffness", u), ("umbilical_damping", u)]
        out, i = {}, 0
        for name, m in sizes:
            out[name] = slice(i, i + m)
            i += m
        out["physical"] = slice(12 * n + 4, i)
        return out

    def nominal_physical(self) -> np.ndarray:
        """The model's physical parameters (:data:`PHYSICAL_LAYOUT`), shape (7 + 2u,)."""
        return physical_vector(self.model)

    def physical_parameters(self, flotor_mass=None, flotor_inertia=None,
                            umbilical_stiffness=None, umbilical_damping=None) -> np.ndarray:
        """A ``phys`` vector (:data:`PHYSICAL_LAYOUT`): the given values, the others this
        plant's defaults (:attr:`physical`, else the model's).

        Parameters
        ----------
        flotor_mass : float, optional
            slug.
        flotor_inertia : array_like (3, 3) or (6,), optional
            Central inertia in F, slug·ft² (a symmetric matrix or ``[I11, I22, I33, I12,
            I23, I31]``).
        umbilical_stiffness, umbilical_damping : float or array_like (u,), optional
            lbf/ft and lbf·s/ft, per umbilical in the model file's order.
        """
        u = self.n_umbilicals
        phys = (self.nominal_physical() if self.physical is None
                else np.array(self.physical, float))
        if flotor_mass is not None:
            phys[0] = float(flotor_mass)
        if flotor_inertia is not None:
            a = np.asarray(flotor_inertia, float)
            if a.shape == (3, 3):
                if np.abs(a - a.T).max() > 1e-12 * max(1.0, np.abs(a).max()):
                    raise ValueError("flotor_inertia must be symmetric")
                a = inertia_vector(a)
            if a.shape != (6,):
                raise ValueError(f"flotor_inertia must be 3 × 3 or 6 values, got {a.shape}")
            phys[1:7] = a
        for j, v in ((7, umbilical_stiffness), (7 + u, umbilical_damping)):
            if v is not None:
                phys[j:j + u] = np.broadcast_to(np.asarray(v, float), (u,))
        return phys

    def with_physical(self, phys=None, **values) -> ArisPlant:
        """This plant (the same Functions, compiled or not, and the same ``info``, whose
        caches of integrators and linearizations take the parameters as inputs) with other
        default physical parameters: ``phys`` (7 + 2u, :data:`PHYSICAL_LAYOUT`) or the keyword
        arguments of :meth:`physical_parameters`.  :meth:`parameters`, and so the simulator,
        the linearization and the closed-loop validation, then use them."""
        if phys is None:
            phys = self.physical_parameters(**values)
        elif values:
            raise TypeError("give phys or keyword values, not both")
        phys = np.array(phys, float).ravel()
        if phys.shape != (7 + 2 * self.n_umbilicals,):
            raise ValueError(f"phys must have {7 + 2 * self.n_umbilicals} entries "
                             f"({PHYSICAL_LAYOUT}), got {phys.shape}")
        if not np.all(np.isfinite(phys)) or phys[0] <= 0:
            raise ValueError(f"phys must be finite with a positive mass, got {phys}")
        phys.setflags(write=False)
        return replace(self, physical=phys)

    def default_parameters(self):
        """``(k, c, r_d, d_frame, phys)`` from the model file and the reference's test
        point (:attr:`physical` for ``phys`` when set).

        Returns
        -------
        k, c : ndarray (6n,)
            Joint stiffness, lbf·ft/rad, and damping, lbf·ft·s/rad (the model file's).
        r_d : ndarray (3,)
            Direct force's point of application, F axes, ft (:data:`DIST_POINT`).
        d_frame : float
            0: direct force and torque in F axes; 1: in H axes.
        phys : ndarray (7 + 2u,)
            Physical parameters (:data:`PHYSICAL_LAYOUT`).
        """
        k = np.concatenate([lk.stiffness for lk in self.model.linkages])
        c = np.concatenate([lk.damping for lk in self.model.linkages])
        phys = self.nominal_physical() if self.physical is None else np.array(self.physical)
        return k, c, np.array(DIST_POINT), 0.0, phys

    @property
    def n_parameters(self) -> int:
        """Length of the packed parameter vector ``[k (6n), c (6n), r_d (3), d_frame,
        phys (7 + 2u)]``."""
        return 12 * self.n_act + 11 + 2 * self.n_umbilicals

    def parameters(self, stiffness=None, damping=None, dist_point=None,
                   dist_frame: str = "flotor", physical=None) -> np.ndarray:
        """The packed parameter vector ``[k (6n), c (6n), r_d (3), d_frame, phys (7 + 2u)]``
        (the one place it is assembled; :meth:`split_parameters` takes it apart,
        :meth:`parameter_slices` names its parts).

        Parameters
        ----------
        stiffness, damping : float or array_like (6n,), optional
            Joint stiffness, lbf·ft/rad, and damping, lbf·ft·s/rad; default the model's.
        dist_point : array_like (3,), optional
            Where the direct force acts, F axes, ft; default :data:`DIST_POINT`.
        dist_frame : {"flotor", "stator"}
            Axes of the direct force and torque: F (flotor) or H (stator-fixed home frame).
        physical : array_like (7 + 2u,), optional
            Flotor mass and inertia, umbilical stiffness and damping
            (:data:`PHYSICAL_LAYOUT`); default :attr:`physical`, else the model's.

        Returns
        -------
        ndarray (12n + 11 + 2u,)
        """
        k, c, rd, _, phys = self.default_parameters()
        if stiffness is not None:
            k = np.broadcast_to(np.asarray(stiffness, float), k.shape).copy()
        if damping is not None:
            c = np.broadcast_to(np.asarray(damping, float), c.shape).copy()
        if dist_point is not None:
            rd = np.asarray(dist_point, float)
        if dist_frame not in ("flotor", "stator"):
            raise ValueError("dist_frame must be 'flotor' or 'stator'")
        if physical is not None:
            phys = np.asarray(physical, float).ravel()
            if phys.shape != (7 + 2 * self.n_umbilicals,):
                raise ValueError(f"physical must have {7 + 2 * self.n_umbilicals} entries "
                                 f"({PHYSICAL_LAYOUT}), got {phys.shape}")
        return np.concatenate([k, c, rd, [1.0 if dist_frame == "stator" else 0.0], phys])

    def split_parameters(self, P) -> tuple:
        """``(k, c, r_d, d_frame, phys)`` of a packed parameter vector (numeric or symbolic;
        a 2-D array: one column per point), as the plant's Functions take them:
        ``f(x, w, *plant.split_parameters(P))``."""
        n = self.n_act
        return (P[:6 * n], P[6 * n:12 * n], P[12 * n:12 * n + 3], P[12 * n + 3:12 * n + 4],
                P[12 * n + 4:])

    def named_outputs(self, x, w, P) -> dict:
        """The :attr:`outputs` Function's results by name (:data:`OUTPUT_NAMES`) for state
        ``x``, inputs ``w`` and packed parameters ``P`` (numeric or symbolic)."""
        args = dict(zip(PARAMETER_INPUTS, self.split_parameters(P), strict=True))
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


def _physical(phys: ca.SX, n_umb: int) -> tuple:
    """``(mass, inertia (3 × 3), stiffness (u), damping (u))`` of the ``phys`` symbol
    (:data:`PHYSICAL_LAYOUT`)."""
    return (phys[0], inertia_matrix(phys[1:7]), phys[7:7 + n_umb],
            phys[7 + n_umb:7 + 2 * n_umb])


def _flotor(ks: kane.KaneSystem, model: Model, fk, u, R_H, p0, direct, kq, cq, q, phys):
    """The flotor (orientation through linkage 1, velocities from the twist; mass and
    inertia from ``phys``), the direct disturbance ``(f_d, t_d, r_d, d_frame)``, the joint
    springs and dampers and the umbilicals (stiffness and damping from ``phys``); returns
    the umbilicals' potential energy."""
    RH = ca.SX(R_H)
    f_d, t_d, r_d, d_frame = direct
    R_F = fk[0]["R_F"]
    F = ks.frame("F", R_F, ca.mtimes(R_F, u[3:6]), ca.mtimes(R_F, ks.ud[3:6]))
    Fo = ks.point("Fo", fk[0]["Fo"], ca.mtimes(RH, u[0:3]), ca.mtimes(RH, ks.ud[0:3]))
    mass, inertia, K_u, C_u = _physical(phys, len(model.umbilicals))
    ks.body("flotor", F, Fo, mass, inertia)
    _flotor_loads(ks, F, Fo, R_H, f_d, t_d, r_d, d_frame)
    ks.generalized_force(-kq * q - cq * ks.qdot)
    V_umb = ca.SX(0)
    for j, umb in enumerate(model.umbilicals):  # parallel spring-damper at the attachment
        Pu = ks.point_fixed_in(F, Fo, umb.flotor_point, umb.name)
        delta = Pu.pos - ca.SX((p0 + R_H @ umb.flotor_point).reshape(3, 1))
        ks.force(Pu, -K_u[j] * delta - C_u[j] * Pu.vel)
        V_umb += 0.5 * K_u[j] * ca.dot(delta, delta)
    return V_umb


def _state_functions(model: Model, ks, eq, fk, q, u, dynamics, params, p0, R_H, kq, V_umb,
                     a_s, al_s, formulation: str = "chains"):
    """The Functions of the 12-state: ``rhs`` (closed-form inverse kinematics → Kane's
    reduced equations, by ``formulation``), ``inverse``, ``outputs`` and
    ``kinetic_energy``."""
    links, n_act = model.linkages, model.n_actuators
    u_s = u[0:6]
    # simulation state → angles (closed-form inverse kinematics) → dynamics
    x = ca.SX.sym("x", 12)
    p_x, R_x, kin = pose_kinematics(x, R_H, p0)
    if formulation == "expanded":
        inv = [chain_inverse(lk, p_x, R_x, home_branch(lk, p0, R_H)) for lk in links]
    else:  # the same inverse kinematics, with the frames the chains' equations need
        inv = [_inverse_chain(lk, p_x, R_x, home_branch(lk, p0, R_H)) for lk in links]
        kin_x, inv = [v[0] for v in inv], [v[1:] for v in inv]
    q_x = ca.vertcat(*[v[0] for v in inv])
    reach, transmission, length = (ca.vertcat(*[v[j] for v in inv]) for j in (1, 2, 3))
    if formulation == "expanded":
        M_x, f_x = dynamics(q_x, x[6:12], *params)
        ud = ca.solve(M_x, f_x)
        T_x = 0.5 * ca.dot(x[6:12], ca.mtimes(M_x, x[6:12]))  # = Σ bodies ½ m v² + ½ ω·Iω
    else:
        RHx = ca.SX(R_H)
        nu_x = ca.vertcat(ca.mtimes(RHx, x[6:9]), ca.mtimes(R_x, x[9:12]))
        M_nu, f_nu = _twist_equations(model, kin_x, p_x, R_x, nu_x, params, R_H, p0)
        nud = ldl_solve(M_nu, f_nu)  # ν̇ = [a_Fo; α_F], S axes
        ud = ca.vertcat(ca.mtimes(RHx.T, nud[0:3]), ca.mtimes(R_x.T, nud[3:6]))
        T_x = 0.5 * ca.dot(nu_x, ca.mtimes(M_nu, nu_x))
    rhs = ca.Function("aris_rhs", [x] + params, [ca.vertcat(kin, ud)],
                      ["x", "w", *PARAMETER_INPUTS], ["xdot"], {"cse": True})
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
    phys = params[-1]
    kinetic_fun = ca.Function("kinetic_energy", [q, u_s, phys], [kinetic],
                              ["q", "u_s", "phys"], ["T"])
    V_x = 0.5 * ca.dot(kq * q_x, q_x) + ca.substitute(V_umb, q, q_x)
    outputs = ca.Function(
        "aris_outputs", [x] + params,
        [q_x, reach, transmission, length, ca.vertcat(*closure), T_x + V_x, T_x, p_x, ud,
         accel, gap],
        ["x", "w", *PARAMETER_INPUTS], list(OUTPUT_NAMES))
    return rhs, inverse, outputs, kinetic_fun


def build_plant(model: Model, formulation: str = "chains") -> ArisPlant:
    """Build the nonlinear ARIS model for ``model`` (any number of linkages ≥ 1).

    ``formulation`` (:data:`FORMULATIONS`) says how ``rhs``, ``outputs`` and ``dynamics``
    evaluate the reduced equations: ``"chains"`` chain by chain
    (:func:`aris_ctrl.mechanics.chains.flotor_twist_equations`: two 3 × 3 solves per linkage,
    the mass matrix from the chain blocks; ~3.6× fewer instructions), ``"expanded"`` as the one
    symbolic graph of :meth:`aris_ctrl.mechanics.kane.KaneSystem.equations`.  They agree to
    round-off (on the constraint manifold: ``dynamics`` of the chains formulation takes the
    flotor's pose through linkage 1 and every linkage's own joints, so at angles that do not
    close the chains the two differ).  ``constraint_matrix``, ``joint_rates`` and
    ``kinetic_energy`` come from the Kane engine in both.

    The 6n angles are the generalized coordinates; the speeds are the flotor twist u_s (6)
    and the joint rates of linkages 2…n (the 6n − 6 dependent speeds).  Linkage 1's joint
    rates follow from the twist through its chain Jacobian J_1 (its kinematic differential
    equations); the other linkages' rates are made dependent by the velocity constraints
    J_i q̇_i − u_s = 0 (the reference's eq. 66–71: every chain gives the flotor the same
    velocity and angular velocity), so A_rs is the stack of J_i⁻¹ — solved block by block.
    """
    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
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
    phys = ca.SX.sym("phys", 7 + 2 * len(model.umbilicals))
    f_act, f_d, t_d = w_in[:n_act], w_in[n_act:n_act + 3], w_in[n_act + 3:n_act + 6]
    a_s, al_s = w_in[n_act + 6:n_act + 9], w_in[n_act + 9:n_act + 12]

    u_s = u[0:6]
    ks = kane.KaneSystem(q, u, t)
    fk = _linkage_constraints(ks, links, q, u, R_H)
    ks.base_motion(acc_origin=ca.mtimes(ca.SX(R_H), a_s), alpha=ca.mtimes(ca.SX(R_H), al_s))
    _linkage_bodies(ks, links, q, f_act)
    V_umb = _flotor(ks, model, fk, u, R_H, p0, (f_d, t_d, r_d, d_frame), kq, cq, q, phys)
    eq = ks.equations()
    params = [w_in, kq, cq, r_d, d_frame, phys]
    if formulation == "expanded":
        dynamics = ca.Function("aris_dynamics", [q, u_s] + params, [eq.M, eq.f],
                               ["q", "u_s", "w", *PARAMETER_INPUTS], ["M", "f"])
    else:
        T = ca.diagcat(ca.SX(R_H), fk[0]["R_F"])
        kin = [_forward_chain(lk, fk[i], q[6 * i:6 * i + 6]) for i, lk in enumerate(links)]
        M_nu, f_nu = _twist_equations(model, kin, fk[0]["Fo"], fk[0]["R_F"],
                                      ca.mtimes(T, u_s), params, R_H, p0)
        dynamics = ca.Function("aris_dynamics", [q, u_s] + params,
                               [ca.mtimes([T.T, M_nu, T]), ca.mtimes(T.T, f_nu)],
                               ["q", "u_s", "w", *PARAMETER_INPUTS], ["M", "f"])
    A_fun = ca.Function("A_rs", [q], [eq.A], ["q"], ["A_rs"])
    rates = ca.Function("joint_rates", [q, u_s], [eq.qdot], ["q", "u_s"], ["qdot"])

    rhs, inverse, outputs, kinetic_fun = _state_functions(
        model, ks, eq, fk, q, u, dynamics, params, p0, R_H, kq, V_umb, a_s, al_s,
        formulation)
    return ArisPlant(model=model, n_act=n_act, rhs=rhs, inverse=inverse, outputs=outputs,
                     dynamics=dynamics, constraint_matrix=A_fun, joint_rates=rates,
                     kinetic_energy=kinetic_fun, kane=eq,
                     home_position=p0, R_S_H=R_H,
                     info={"n_bodies": len(ks.bodies), "n_q": 6 * n_act, "n_u": 6 * n_act,
                           "n_constraints": 6 * (n_act - 1), "formulation": formulation})


def _chain_mass_data(lk) -> dict:
    """The mass data :class:`~aris_ctrl.mechanics.chains.ChainKinematics` takes."""
    c = np.asarray(lk.pushrod_com, float)
    I_O = lk.pushrod.inertia + lk.pushrod.mass * (c @ c * np.eye(3) - np.outer(c, c))
    return dict(pushrod_mass=lk.pushrod.mass, arm_mass=lk.arm.mass, pushrod_inertia_O=I_O,
                arm_inertia=lk.arm.inertia, coil_direction=lk.coil_direction)


def _forward_chain(lk, f: dict, qi) -> ChainKinematics:
    """One linkage's :class:`~aris_ctrl.mechanics.chains.ChainKinematics` from its forward
    kinematics ``f`` (:func:`~aris_ctrl.mechanics.linkage.chain_kinematics`) at angles ``qi``."""
    R = {k: f["R_" + k] for k in ("S", "R", "Q", "P", "T", "A")}
    t = ca.vertcat(0.0, -ca.sin(qi[1]), ca.cos(qi[1]))  # A3 = T3 = P rot1(Q2) e3, P axes
    return ChainKinematics(axes=chain_axes(R, CHAIN), O=f["O"], A2=f["A2"], F1=f["F1"],
                           Po=f["Po"], Ao=f["Ao"], A3=f["A3"], R_P=f["R_P"], R_A=f["R_A"],
                           q=qi, upper_axes_P=(-t, ca.SX(np.array([[1.0], [0], [0]])), t),
                           **_chain_mass_data(lk))


def _inverse_chain(lk, p_Fo, R_F, branch: float):
    """:func:`~aris_ctrl.mechanics.linkage.chain_inverse` without trigonometry of the angles
    it finds: the frames follow algebraically from the same quantities (cos and sin of Q1
    from the circle's ``a cos Q1 + b sin Q1 = c``, of Q2 and Q3 from the upper stinger's
    position, of Q4 from the pushrod frame), so the right-hand side needs no second
    forward-kinematics pass.

    Returns
    -------
    ChainKinematics, and ``q``, ``reach``, ``transmission``, ``length`` as
    :func:`chain_inverse` (equal to round-off).
    """
    RFi = ca.mtimes(R_F, ca.SX(lk.flotor_dcm))
    O = ca.SX(lk.lower_stinger.reshape(3, 1))
    F1 = p_Fo - ca.mtimes(RFi, ca.SX(lk.flotor_com.reshape(3, 1)))
    w = ca.mtimes(RFi.T, F1 - O)
    c1, c2, c3 = (float(v) for v in lk.cross_flexure)
    Lp = lk.pushrod_length
    a = w[0] * c1 + w[1] * c2
    b = w[1] * c1 - w[0] * c2
    rhs = 0.5 * (ca.dot(w, w) + c1 * c1 + c2 * c2 + c3 * c3 - Lp * Lp) - w[2] * c3
    rho_inv = 1.0 / ca.sqrt(a * a + b * b)
    reach = rhs * rho_inv
    r = ca.fmin(1.0, ca.fmax(-1.0, reach))
    s = branch * ca.sqrt(1.0 - r * r)  # sin of branch · acos(r)
    cq1, sq1 = (a * r - b * s) * rho_inv, (b * r + a * s) * rho_inv  # Q1 = atan2(b, a) ± acos r
    A0 = cq1 * RFi[:, 0] + sq1 * RFi[:, 1]
    A1 = cq1 * RFi[:, 1] - sq1 * RFi[:, 0]
    A2c = RFi[:, 2]
    R_A = ca.horzcat(A0, A1, A2c)
    A2 = F1 - ca.mtimes(R_A, ca.SX(lk.cross_flexure.reshape(3, 1)))
    d = ca.mtimes(R_A.T, A2 - O)  # = (Lp cQ2 sQ3, Lp cQ2 cQ3, −Lp sQ2)
    rd = ca.sqrt(d[0] * d[0] + d[1] * d[1])
    rd_inv = 1.0 / rd
    nd_inv = 1.0 / ca.sqrt(rd * rd + d[2] * d[2])
    cq3, sq3, cq2, sq2 = d[1] * rd_inv, d[0] * rd_inv, rd * nd_inv, -d[2] * nd_inv
    T0 = cq3 * A0 - sq3 * A1  # R_T = R_A rot3(−Q3), R_P = R_T rot1(−Q2)
    T1 = sq3 * A0 + cq3 * A1
    R_P = ca.horzcat(T0, cq2 * T1 - sq2 * A2c, sq2 * T1 + cq2 * A2c)
    R_S = lk.R_S_Si
    M = ca.mtimes(ca.SX(R_S.T), R_P)  # = rot3(Q4) rot2(Q5) rot1(Q6)
    c5 = ca.sqrt(M[0, 0] ** 2 + M[1, 0] ** 2)
    q = ca.vertcat(ca.atan2(b * r + a * s, a * r - b * s), ca.atan2(-d[2], rd),
                   ca.atan2(d[0], d[1]), ca.atan2(M[1, 0], M[0, 0]), ca.atan2(-M[2, 0], c5),
                   ca.atan2(M[2, 1], M[2, 2]))
    # joint axes (chain_axes' order): −A3; P1 (= T1 of the Q2 joint); T3 = A3; S3; R2; Q1 = P1
    a4 = ca.mtimes(ca.SX(R_S), ca.vertcat(-M[1, 0], M[0, 0], 0.0) * (1.0 / c5))
    axes = (-A2c, T0, A2c, ca.SX(R_S[:, 2].reshape(3, 1)), a4, T0)

    def at(R, base, v):
        return base + ca.mtimes(R, ca.SX(np.asarray(v, float).reshape(3, 1)))
    t = ca.vertcat(0.0, -sq2, cq2)  # A3 = T3 in P's axes
    kin = ChainKinematics(axes=axes, O=O, A2=A2, F1=F1, Po=at(R_P, O, lk.pushrod_com),
                          Ao=at(R_A, A2, lk.arm_com), A3=at(R_A, A2, lk.coil_point), R_P=R_P,
                          R_A=R_A, q=q, upper_axes_P=(-t, ca.SX(np.array([[1.0], [0], [0]])), t),
                          **_chain_mass_data(lk))
    return kin, q, reach, d[1] * nd_inv, ca.norm_2(w)


def _twist_equations(model: Model, kin, Fo, R_F, nu, params, R_H, p0):
    """``(M_ν, f_ν)``: the reduced equations in flotor-twist coordinates
    (:func:`~aris_ctrl.mechanics.chains.flotor_twist_equations`) for the linkages'
    kinematics ``kin`` and the flotor at pose (``Fo``, ``R_F``) with twist ``nu`` (S axes)."""
    n_act = model.n_actuators
    w_in, kq, cq, r_d, d_frame, phys = params
    mass, inertia, K_u, C_u = _physical(phys, len(model.umbilicals))
    RH = ca.SX(R_H)
    f_act, f_d, t_d = w_in[:n_act], w_in[n_act:n_act + 3], w_in[n_act + 3:n_act + 6]
    a_s, al_s = w_in[n_act + 6:n_act + 9], w_in[n_act + 9:n_act + 12]
    F_d = (1 - d_frame) * ca.mtimes(R_F, f_d) + d_frame * ca.mtimes(RH, f_d)
    T_d = (1 - d_frame) * ca.mtimes(R_F, t_d) + d_frame * ca.mtimes(RH, t_d)
    points = []
    for j, umb in enumerate(model.umbilicals):
        r = ca.mtimes(R_F, ca.SX(umb.flotor_point.reshape(3, 1)))
        delta = Fo + r - ca.SX((p0 + R_H @ umb.flotor_point).reshape(3, 1))
        points.append((r, delta, K_u[j], C_u[j]))
    flotor = FlotorLoads(
        mass=mass, inertia=inertia, force=F_d,
        moment=ca.cross(ca.mtimes(R_F, r_d), F_d) + T_d, points=tuple(points))
    M_nu, f_nu, _ = flotor_twist_equations(
        kin, flotor, Fo, R_F, nu, f_act, kq, cq, ca.mtimes(RH, a_s), ca.mtimes(RH, al_s))
    return M_nu, f_nu


def _sensors(model, fk, q, q_x, x, p_x, R_x, ud, a_s, al_s, R_H):
    """Accelerometer heads (absolute acceleration, F axes, ft/s²) and coil gaps (ft).

    A head at r (F axes) measures the inertial acceleration of its point: the stator's
    acceleration field a_S + α_S × p (station angular velocity neglected) plus the
    acceleration relative to the stator, v̇ + α × r + ω × (ω × r).  The gap of actuator i is
    the displacement of its coil point A3 from home along the coil's force direction.
    """
    RH = ca.SX(R_H)
    w_F = ca.mtimes(R_x, x[9:12])
    al_rel = ca.mtimes(R_x, ud[3:6])  # relative to the stator: α_S is in the field term only
    accel = []
    for head in model.accelerometers:
        r = ca.mtimes(R_x, ca.SX(head.position.reshape(3, 1)))
        a = (ca.mtimes(RH, ud[0:3] + a_s) + kane.cross(ca.mtimes(RH, al_s), p_x + r)
             + kane.cross(al_rel, r) + kane.cross(w_F, kane.cross(w_F, r)))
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
