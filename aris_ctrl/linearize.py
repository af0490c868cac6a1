"""Exact linearization of the ARIS nonlinear model by automatic differentiation.

The reference linearized its Autolev model with AUTOTAYLOR (§6); here CasADi differentiates
the very right-hand side that the simulator integrates, so A, B, C, D are exact to
round-off at the operating point.  The result is a :class:`control.StateSpace` with named
states, inputs and outputs.

States (12): the flotor pose and twist — ``x, y, z`` (mass-centre displacement, ft, H axes),
``roll, pitch, yaw`` (body 1-2-3 angles, rad), ``vx, vy, vz`` (ft/s, H axes), ``wx, wy, wz``
(rad/s, F axes).
Inputs: ``f_act1 … f_actn`` (coil forces, lbf), ``fd_x … td_z`` (direct force lbf and torque
lbf·ft on the flotor, F axes), ``as_x … als_z`` (stator acceleration ft/s² and angular
acceleration rad/s², H axes).
Outputs: the pose (6), each accelerometer head's absolute acceleration ``<head>_ax…_az``
(ft/s², F axes), the coil gaps ``gap1 … gapn`` (ft), actuator 1's angles ``Q1 … Q6`` (rad) —
or all 6n angles with ``all_angles=True``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import control as ct
import numpy as np

from .errors import ArisError
from .plant import STATE_NAMES, ArisPlant

__all__ = ["OperatingPoint", "linearize", "output_names", "plant_functions"]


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
        ``[k (6n), c (6n), r_d (3), d_frame]`` as the plant Functions take them.
    """

    x: np.ndarray
    w: np.ndarray
    params: np.ndarray


def output_names(plant: ArisPlant, all_angles: bool = False) -> tuple:
    """Names of the linear model's outputs, in order."""
    heads = [f"{h.name}_a{c}" for h in plant.model.accelerometers for c in "xyz"]
    n_q = 6 * plant.n_act if all_angles else 6
    return (STATE_NAMES[:6] + tuple(heads) + tuple(f"gap{i + 1}" for i in range(plant.n_act))
            + tuple(f"Q{j + 1}" for j in range(n_q)))


def _split(plant: ArisPlant, P):
    n = plant.n_act
    return P[:6 * n], P[6 * n:12 * n], P[12 * n:12 * n + 3], P[12 * n + 3]


def plant_functions(plant: ArisPlant, all_angles: bool = False) -> ca.Function:
    """``(x, w, params) → (ẋ, y)`` as one CasADi Function (params as in OperatingPoint)."""
    n = plant.n_act
    x = ca.SX.sym("x", 12)
    w = ca.SX.sym("w", n + 12)
    P = ca.SX.sym("P", 12 * n + 4)
    args = (x, w, *_split(plant, P))
    xdot = plant.rhs(*args)
    out = plant.outputs(*args)
    q, accel, gap = out[0], out[9], out[10]
    y = ca.vertcat(x[0:6], accel, gap, q if all_angles else q[0:6])
    return ca.Function("aris_xy", [x, w, P], [xdot, y], ["x", "w", "p"], ["xdot", "y"])


def operating_point(plant: ArisPlant, x0=None, w0=None, *, stiffness=None, damping=None,
                    dist_point=None, dist_frame="flotor") -> OperatingPoint:
    """Assemble an operating point (home at rest with no input by default)."""
    from .simulate import _plant_params  # the one place plant parameters are assembled

    x0 = np.zeros(12) if x0 is None else np.asarray(x0, float).ravel()
    w0 = np.zeros(plant.n_act + 12) if w0 is None else np.asarray(w0, float).ravel()
    if x0.shape != (12,) or w0.shape != (plant.n_act + 12,):
        raise ValueError(f"x0 must have 12 and w0 {plant.n_act + 12} entries")
    return OperatingPoint(x0, w0, _plant_params(plant, stiffness, damping, dist_point,
                                                dist_frame))


def linearize(plant: ArisPlant, x0=None, w0=None, *, stiffness=None, damping=None,
              dist_point=None, dist_frame="flotor", all_angles: bool = False,
              equilibrium_tol: float = 1e-9, name: str | None = None) -> ct.StateSpace:
    """Linearize about an equilibrium (home at rest by default).

    Parameters
    ----------
    plant : ArisPlant
    x0 : array_like (12,), optional
        Operating state; must be an equilibrium with ``w0`` (|ẋ| ≤ ``equilibrium_tol``).
    w0 : array_like (n_inputs,), optional
        Operating inputs.
    stiffness, damping, dist_point, dist_frame :
        As for :func:`aris_ctrl.simulate.simulate`.
    all_angles : bool
        Output all 6n joint angles instead of actuator 1's six.

    Returns
    -------
    control.StateSpace
        Named states, inputs and outputs (see the module docstring).

    Raises
    ------
    ArisError
        When the operating point is not an equilibrium.
    """
    op = operating_point(plant, x0, w0, stiffness=stiffness, damping=damping,
                         dist_point=dist_point, dist_frame=dist_frame)
    F = plant_functions(plant, all_angles)
    x, w, P = (ca.SX.sym(n, s) for n, s in (("x", 12), ("w", len(op.w)), ("P", len(op.params))))
    xdot, y = F(x, w, P)
    J = ca.Function("J", [x, w, P],
                    [ca.jacobian(xdot, x), ca.jacobian(xdot, w), ca.jacobian(y, x),
                     ca.jacobian(y, w), xdot])
    A, B, C, D, f0 = (np.array(v) for v in J(op.x, op.w, op.params))
    if np.abs(f0).max() > equilibrium_tol:
        raise ArisError(f"the operating point is not an equilibrium: |ẋ| = "
                        f"{np.abs(f0).max():.3g} > {equilibrium_tol:g} (state "
                        f"{STATE_NAMES[int(np.argmax(np.abs(f0)))]}d)")
    return ct.ss(A, B, C, D, states=list(STATE_NAMES), inputs=list(plant.input_names),
                 outputs=list(output_names(plant, all_angles)),
                 name=name or f"aris_linear_{plant.model.name.replace(' ', '_')}")
