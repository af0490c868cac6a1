"""Exact linearization of the ARIS nonlinear model by automatic differentiation.

The reference linearized its Autolev model with AUTOTAYLOR (§6, eq. 73–76: first-order
Taylor terms of the generalized forces in every Q, Q', U, U').  Here CasADi differentiates
the very right-hand side that the simulator integrates (:attr:`ArisPlant.rhs`, whose angles
come from each linkage's closed-form inverse kinematics), so A, B, C, D are exact to
round-off at the operating point: no step size, no truncation.  The result is a
:class:`control.StateSpace` with named states, inputs and outputs.

States (12), ``coordinates="pose"`` (default) — the flotor pose and twist, the simulation
state of :mod:`aris_ctrl.analysis.simulate`:
    ``x, y, z``        mass-centre displacement from home, ft, H axes;
    ``roll, pitch, yaw`` body 1-2-3 angles taking H into F, rad;
    ``vx, vy, vz``     mass-centre velocity relative to the stator, ft/s, H axes (= ẋ, ẏ, ż);
    ``wx, wy, wz``     angular velocity relative to the stator, rad/s, F axes (= the angle
                       rates at home, where the 1-2-3 kinematic matrix is the identity).

States (12), ``coordinates="joint"`` — the reference's independent coordinates and speeds,
actuator 1's six joint angles and rates: ``Q1 … Q6`` (rad) and ``U1 … U6`` = Q1' … Q6'
(rad/s).  :func:`joint_coordinate_transform` gives the 12 × 12 matrix T with
``δ[Q; U] = T δx`` at the operating point; the joint-coordinate model is the similarity
transform (T A T⁻¹, T B, C T⁻¹, D) of the pose model — exact at an equilibrium, where the
linearization commutes with the change of coordinates.

Inputs (n + 12): ``f_act1 … f_actn`` coil forces, lbf; ``fd_x, fd_y, fd_z`` direct force on
the flotor, lbf, and ``td_x, td_y, td_z`` direct torque, lbf·ft (F axes, the force at
``dist_point`` from the mass centre — the reference's test point by default);
``as_x, as_y, as_z`` stator acceleration, ft/s², and ``als_x, als_y, als_z`` stator angular
acceleration, rad/s² (H axes).

Outputs: the pose ``x … yaw`` (6); each accelerometer head's absolute acceleration
``<head>_ax, _ay, _az`` (ft/s², F axes; the heads' positions are model data) — these have
a direct feedthrough D from the forces and the stator acceleration; the coil gaps
``gap1 … gapn`` (ft, the coil point's displacement along the coil force); actuator 1's
angles ``Q1 … Q6`` (rad), or all 6n angles ``Q1 … Q(6n)`` with ``all_angles=True``.

Units of every signal: :func:`signal_units`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import casadi as ca
import control as ct
import numpy as np

from ..conventions import STATE_NAMES, TRANSMISSION_LIMIT
from ..errors import ArisError, SingularConfigurationError
from ..mechanics.plant import ArisPlant
from ..numerics.codegen import cflags, compile_function

__all__ = ["OperatingPoint", "linearize", "output_names", "plant_functions",
           "operating_point", "find_equilibrium", "joint_coordinate_transform",
           "joint_state_names", "signal_units", "linear_matrices", "check_configuration",
           "COORDINATES", "compiled_linearization", "linearization_function"]

#: State sets :func:`linearize` offers.
COORDINATES = ("pose", "joint")


@dataclass(frozen=True)
class OperatingPoint:
    """Where the model is linearized.

    Attributes
    ----------
    x : ndarray (12,)
        State.
    w : ndarray (n_inputs,)
        Inputs.
    params : ndarray
        ``[k (6n), c (6n), r_d (3), d_frame, phys (7 + 2u)]`` as the plant Functions take
        them (:meth:`~aris_ctrl.mechanics.plant.ArisPlant.parameters`).
    """

    x: np.ndarray
    w: np.ndarray
    params: np.ndarray

    def split(self, n_act: int) -> dict:
        """The parameters by name: stiffness, damping (6n each), dist_point, dist_frame."""
        P = self.params
        return {"stiffness": P[:6 * n_act], "damping": P[6 * n_act:12 * n_act],
                "dist_point": P[12 * n_act:12 * n_act + 3],
                "dist_frame": "stator" if P[12 * n_act + 3] else "flotor"}


def output_names(plant: ArisPlant, all_angles: bool = False) -> tuple:
    """Names of the linear model's outputs, in order."""
    heads = [f"{h.name}_a{c}" for h in plant.model.accelerometers for c in "xyz"]
    n_q = 6 * plant.n_act if all_angles else 6
    return (STATE_NAMES[:6] + tuple(heads) + tuple(f"gap{i + 1}" for i in range(plant.n_act))
            + tuple(f"Q{j + 1}" for j in range(n_q)))


def joint_state_names() -> tuple:
    """State names of the joint-coordinate model: actuator 1's angles and rates."""
    return tuple(f"Q{j + 1}" for j in range(6)) + tuple(f"U{j + 1}" for j in range(6))


_UNITS = [
    (r"^[xyz]$", "ft"), (r"^(roll|pitch|yaw)$", "rad"), (r"^v[xyz]$", "ft/s"),
    (r"^w[xyz]$", "rad/s"), (r"^Q\d+$", "rad"), (r"^U\d+$", "rad/s"),
    (r"^f_act\d+$", "lbf"), (r"^fd_[xyz]$", "lbf"), (r"^td_[xyz]$", "lbf*ft"),
    (r"^as_[xyz]$", "ft/s^2"), (r"^als_[xyz]$", "rad/s^2"), (r"_a[xyz]$", "ft/s^2"),
    (r"^gap\d+$", "ft"),
]


def signal_units(names) -> tuple:
    """The unit of each named state, input or output (internal units ft, slug, lbf, s, rad).

    Raises
    ------
    KeyError
        For a name that is none of the linear model's signals.
    """
    out = []
    for n in names:
        for pattern, unit in _UNITS:
            if re.search(pattern, n):
                out.append(unit)
                break
        else:
            raise KeyError(f"no unit known for signal {n!r}")
    return tuple(out)


def plant_functions(plant: ArisPlant, all_angles: bool = False) -> ca.Function:
    """``(x, w, params) → (ẋ, y)`` as one CasADi Function (params as in OperatingPoint)."""
    n = plant.n_act
    x = ca.SX.sym("x", 12)
    w = ca.SX.sym("w", n + 12)
    P = ca.SX.sym("P", plant.n_parameters)
    xdot = plant.rhs(x, w, *plant.split_parameters(P))
    out = plant.named_outputs(x, w, P)
    q, accel, gap = out["q"], out["accel"], out["gap"]
    y = ca.vertcat(x[0:6], accel, gap, q if all_angles else q[0:6])
    return ca.Function("aris_xy", [x, w, P], [xdot, y], ["x", "w", "p"], ["xdot", "y"])


def _cache(plant: ArisPlant) -> dict:
    return plant.info.setdefault("_linearize", {})


def linearization_function(plant: ArisPlant, all_angles: bool) -> ca.Function:
    """``(x, w, p) → (A, B, C, D, ẋ)``, built once per plant and output set.

    One symbolic Jacobian of ``[ẋ; y]`` with respect to ``[x; w]`` on the SX graph (about
    1 s for the eight-linkage model; CasADi's MX-level differentiation of the same call was
    2–7 s here), wrapped in a Function that then evaluates in ~10 ms at any point.
    """
    cache = _cache(plant)
    key = ("jac", bool(all_angles))
    if key not in cache:
        F = plant_functions(plant, all_angles)
        x = ca.SX.sym("x", 12)
        w = ca.SX.sym("w", plant.n_act + 12)
        P = ca.SX.sym("P", plant.n_parameters)
        xdot, y = F(x, w, P)
        J = ca.jacobian(ca.vertcat(xdot, y), ca.vertcat(x, w))
        cache[key] = ca.Function(
            "aris_linearization", [x, w, P],
            [J[0:12, 0:12], J[0:12, 12:], J[12:, 0:12], J[12:, 12:], xdot],
            ["x", "w", "p"], ["A", "B", "C", "D", "xdot"])
    return cache[key]


def compiled_linearization(plant: ArisPlant, all_angles: bool = False, cache_dir=None,
                           flags=None) -> ca.Function:
    """The linearization ``(x, w, p) → (A, B, C, D, ẋ)`` of
    :func:`linearization_function`, compiled (its own derivatives are not generated).

    The eight-linkage Jacobian is large (~0.5 M instructions): the first compile takes
    minutes; the library is then reused from the cache."""
    cache = _cache(plant)
    key = ("compiled", bool(all_angles), str(cache_dir), cflags(flags))
    if key not in cache:
        cache[key] = compile_function(linearization_function(plant, all_angles), cache_dir,
                                      jacobian=False, flags=flags)
    return cache[key]


def operating_point(plant: ArisPlant, x0=None, w0=None, *, stiffness=None, damping=None,
                    dist_point=None, dist_frame="flotor", physical=None) -> OperatingPoint:
    """Assemble an operating point (home at rest with no input by default; the parameters
    as :meth:`~aris_ctrl.mechanics.plant.ArisPlant.parameters`, ``physical`` the flotor's
    mass data and the umbilicals' stiffness and damping,
    :data:`~aris_ctrl.mechanics.plant.PHYSICAL_LAYOUT`)."""
    x0 = np.zeros(12) if x0 is None else np.asarray(x0, float).ravel()
    w0 = np.zeros(plant.n_act + 12) if w0 is None else _input_vector(plant, w0)
    if x0.shape != (12,) or w0.shape != (plant.n_act + 12,):
        raise ValueError(f"x0 must have 12 and w0 {plant.n_act + 12} entries")
    return OperatingPoint(x0, w0, plant.parameters(stiffness, damping, dist_point, dist_frame,
                                                   physical))


def _input_vector(plant: ArisPlant, w0) -> np.ndarray:
    """``w0`` as an array, or a dict input name → constant value."""
    if isinstance(w0, dict):
        names = plant.input_names
        unknown = set(w0) - set(names)
        if unknown:
            raise ValueError(f"unknown input(s) {sorted(unknown)}; inputs are {list(names)}")
        return np.array([float(w0.get(n, 0.0)) for n in names])
    return np.asarray(w0, float).ravel()


def linear_matrices(plant: ArisPlant, op: OperatingPoint, all_angles: bool = False):
    """``(A, B, C, D, ẋ)`` at ``op`` (pose coordinates), as numpy arrays; no checks."""
    J = linearization_function(plant, all_angles)
    return tuple(np.array(v) for v in J(op.x, op.w, op.params))


def check_configuration(plant: ArisPlant, x, limit: float = TRANSMISSION_LIMIT) -> None:
    """Raise :class:`SingularConfigurationError` unless every linkage can reach the pose
    ``x`` (|reach| < 1) with transmission above ``limit`` (away from full extension)."""
    _q, reach, tau, _length = (np.array(v).ravel() for v in plant.inverse(x))
    bad = np.flatnonzero(~(np.abs(reach) < 1.0) | ~(np.abs(tau) > limit))
    if len(bad):
        i = int(bad[0])
        what = ("cannot reach it" if not abs(reach[i]) < 1.0
                else f"is at full extension (transmission {tau[i]:.3g} ≤ {limit:g})")
        raise SingularConfigurationError(
            f"flotor pose r = {np.round(x[0:3], 6).tolist()} ft, roll-pitch-yaw = "
            f"{np.round(x[3:6], 6).tolist()} rad: actuator {i + 1} {what}")


def find_equilibrium(plant: ArisPlant, w0=None, x_guess=None, *, stiffness=None,
                     damping=None, dist_point=None, dist_frame="flotor", tol: float = 1e-12,
                     max_iter: int = 50) -> np.ndarray:
    """The static equilibrium (flotor at rest) under constant inputs ``w0``.

    Newton's method on the pose, with the exact Jacobian: the joint springs balance the
    constant coil forces, direct disturbance and stator acceleration.

    Parameters
    ----------
    w0 : array_like (n_inputs,) or dict, optional
        Constant inputs (name → value as in :func:`aris_ctrl.analysis.simulate.simulate`); none by
        default, which gives home.
    x_guess : array_like (12,), optional
        Starting state (home by default); its twist is ignored (set to zero).
    tol : float
        On the largest |acceleration| (ft/s², rad/s²).

    Returns
    -------
    ndarray (12,)
        The equilibrium state (zero twist).

    Raises
    ------
    ArisError
        When Newton's method does not converge (no stiffness against the load, …);
        :class:`SingularConfigurationError` when the equilibrium lies beyond a linkage's
        reach or at full extension.
    """
    op = operating_point(plant, x_guess, w0, stiffness=stiffness, damping=damping,
                         dist_point=dist_point, dist_frame=dist_frame)
    x = op.x.copy()
    x[6:] = 0.0
    err = np.inf
    for _ in range(max_iter):
        A, _B, _C, _D, f = linear_matrices(plant, OperatingPoint(x, op.w, op.params))
        g = f.ravel()[6:12]
        err = float(np.abs(g).max())
        if err <= tol:
            check_configuration(plant, x)
            return x
        if not np.all(np.isfinite(g)):  # the equations break down: beyond a linkage's reach?
            check_configuration(plant, x)
            break
        Jp = A[6:12, 0:6]
        try:
            dx = np.linalg.solve(Jp, -g)
        except np.linalg.LinAlgError:
            raise ArisError("no static equilibrium: the stiffness matrix is singular "
                            "(no joint stiffness against the load?)") from None
        x[0:6] += dx
        if not np.all(np.isfinite(x)):
            break
    raise ArisError(f"no static equilibrium found for the given inputs: Newton's method "
                    f"stopped at |acceleration| = {err:.3g} after {max_iter} steps")


def _joint_map(plant: ArisPlant) -> ca.Function:
    """``x → [Q1…Q6; U1…U6]``: actuator 1's angles (inverse kinematics) and their rates."""
    cache = _cache(plant)
    if "joint_map" not in cache:
        n = plant.n_act
        x = ca.SX.sym("x", 12)
        q1 = plant.inverse(x)[0][0:6]
        # the kinematic half of ẋ ([v; E(θ)⁻¹ ω]) depends on the state only
        pose_rate = plant.rhs(x, ca.DM.zeros(n + 12), ca.DM.zeros(6 * n), ca.DM.zeros(6 * n),
                              ca.DM.zeros(3), 0.0, plant.nominal_physical())[0:6]
        u1 = ca.mtimes(ca.jacobian(q1, x[0:6]), pose_rate)
        z = ca.vertcat(q1, u1)
        cache["joint_map"] = ca.Function("joint_map", [x], [z, ca.jacobian(z, x)],
                                         ["x"], ["z", "T"])
    return cache["joint_map"]


def joint_coordinate_transform(plant: ArisPlant, x0=None) -> np.ndarray:
    """The 12 × 12 matrix T with ``δ[Q1…Q6; U1…U6] = T δx`` at state ``x0`` (home default).

    ``Q`` are actuator 1's joint angles (the reference's independent coordinates) from the
    closed-form inverse kinematics, ``U = Q'`` their rates (its independent speeds), ``x``
    the pose-and-twist state.  Invertible wherever linkage 1's chain Jacobian is.

    Raises
    ------
    ArisError
        When linkage 1 is singular at ``x0`` (T not invertible).
    """
    x0 = np.zeros(12) if x0 is None else np.asarray(x0, float).ravel()
    T = np.array(_joint_map(plant)(x0)[1])
    if not np.all(np.isfinite(T)) or np.linalg.cond(T) > 1e12:
        raise ArisError("actuator 1's joint coordinates are singular at this state "
                        "(linkage 1 at full extension)")
    return T


def linearize(plant: ArisPlant, x0=None, w0=None, *, stiffness=None, damping=None,
              dist_point=None, dist_frame="flotor", physical=None, all_angles: bool = False,
              coordinates: str = "pose", equilibrium_tol: float = 1e-9,
              name: str | None = None) -> ct.StateSpace:
    """Linearize about an equilibrium (home at rest by default).

    Parameters
    ----------
    plant : ArisPlant
        From :func:`aris_ctrl.mechanics.plant.build_plant` (a reduced-mass model gives the
        reference's linearized reduced-mass model, §8, with the same signals).
    x0 : array_like (12,), optional
        Operating state (pose coordinates); must be an equilibrium with ``w0``
        (|ẋ| ≤ ``equilibrium_tol``) — :func:`find_equilibrium` finds one.
    w0 : array_like (n_inputs,) or dict, optional
        Operating inputs (name → value for a dict).
    stiffness, damping, dist_point, dist_frame :
        As for :func:`aris_ctrl.analysis.simulate.simulate` (default: the model file's).
    physical : array_like (7 + 2u,), optional
        The flotor's mass and inertia and each umbilical's stiffness and damping
        (:data:`~aris_ctrl.mechanics.plant.PHYSICAL_LAYOUT`; default the plant's,
        :meth:`~aris_ctrl.mechanics.plant.ArisPlant.with_physical`).  The linearization is
        exact AD at any of them: one symbolic Jacobian per plant serves all.
    all_angles : bool
        Output all 6n joint angles instead of actuator 1's six.
    coordinates : {"pose", "joint"}
        State set: the flotor pose and twist, or actuator 1's angles and rates (see the
        module docstring and :func:`joint_coordinate_transform`).

    Returns
    -------
    control.StateSpace
        Named states, inputs and outputs (see the module docstring).

    Raises
    ------
    ArisError
        When the operating point is not an equilibrium, or (joint coordinates) linkage 1 is
        singular there; :class:`SingularConfigurationError` when a linkage cannot reach
        the pose or is at full extension.
    """
    if coordinates not in COORDINATES:
        raise ValueError(f"coordinates must be one of {COORDINATES}, got {coordinates!r}")
    op = operating_point(plant, x0, w0, stiffness=stiffness, damping=damping,
                         dist_point=dist_point, dist_frame=dist_frame, physical=physical)
    check_configuration(plant, op.x)
    A, B, C, D, f0 = linear_matrices(plant, op, all_angles)
    if not np.all(np.isfinite(f0)) or np.abs(f0).max() > equilibrium_tol:
        k = int(np.nanargmax(np.abs(np.nan_to_num(f0.ravel(), nan=np.inf))))
        raise ArisError(f"the operating point is not an equilibrium: |ẋ| = "
                        f"{np.abs(f0).max():.3g} > {equilibrium_tol:g} (state "
                        f"{STATE_NAMES[k]}d); use find_equilibrium()")
    if not all(np.all(np.isfinite(M)) for M in (A, B, C, D)):
        raise ArisError("the linearization is not finite at this operating point "
                        "(a linkage at full extension?)")
    states = STATE_NAMES
    if coordinates == "joint":
        T = joint_coordinate_transform(plant, op.x)
        Ti = np.linalg.inv(T)
        A, B, C = T @ A @ Ti, T @ B, C @ Ti
        states = joint_state_names()
    return ct.ss(A, B, C, D, states=list(states), inputs=list(plant.input_names),
                 outputs=list(output_names(plant, all_angles)),
                 name=name or f"aris_linear_{plant.model.name.replace(' ', '_')}")
