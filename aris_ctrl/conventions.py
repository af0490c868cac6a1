"""The toolbox's conventions, each written once: signal names, limits, units, constants.

Frames (see :mod:`aris_ctrl.mechanics.plant`): ``S`` the stator, ``H`` the flotor's home
frame (fixed in the stator), ``F`` the flotor.  Internal units are ft, slug, lbf, s, rad
(:data:`INTERNAL_UNITS`); every file is converted to them once, at load.
"""

from __future__ import annotations

import functools
import warnings

__all__ = [
    "AXES", "STATE_NAMES", "DIRECT_INPUT_NAMES", "STATOR_INPUT_NAMES", "DISTURBANCE_NAMES",
    "coil_input_names", "plant_input_names", "JOINT_NAMES", "INTERNAL_UNITS",
    "TRANSMISSION_LIMIT", "DIST_POINT", "MICRO_G", "PASS_THROUGH_HZ", "PASS_THROUGH_DB",
    "TARGETS_DB", "renamed_keywords",
]

#: The flotor's six pose axes: translations along H (ft), then body-fixed 1-2-3 angles (rad).
AXES = ("x", "y", "z", "roll", "pitch", "yaw")

#: The 12-state ``[r, theta, v, omega]``: pose (ft, rad), then the flotor twist (velocity
#: in H axes, ft/s; angular velocity in F axes, rad/s).
STATE_NAMES = AXES + ("vx", "vy", "vz", "wx", "wy", "wz")

#: The direct disturbance: a force (lbf) at a flotor point and a torque (lbf·ft).
DIRECT_INPUT_NAMES = ("fd_x", "fd_y", "fd_z", "td_x", "td_y", "td_z")

#: The indirect disturbance: the stator's acceleration (ft/s²) and angular acceleration
#: (rad/s²), H axes.
STATOR_INPUT_NAMES = ("as_x", "as_y", "as_z", "als_x", "als_y", "als_z")

#: The plant's disturbance inputs, in the order of its input vector (after the coils).
DISTURBANCE_NAMES = DIRECT_INPUT_NAMES + STATOR_INPUT_NAMES


def coil_input_names(n_act: int) -> tuple:
    """``f_act1 … f_actn``: the coil forces, lbf, actuators numbered from 1."""
    return tuple(f"f_act{i + 1}" for i in range(n_act))


def plant_input_names(n_act: int) -> tuple:
    """The plant's input vector ``w``: coil forces, direct, then indirect disturbance."""
    return coil_input_names(n_act) + DISTURBANCE_NAMES


#: The six joints of a linkage in the reference's order Q(1+6n) … Q(6+6n).
JOINT_NAMES = (
    "cross_flexure",  # Q1: arm–flotor
    "upper_stinger_1",  # Q2: pushrod–arm, first rotation
    "upper_stinger_3",  # Q3
    "lower_stinger_3",  # Q4: stator–pushrod (3-2-1 sequence: Q4 about 3, Q5 about 2, Q6 about 1)
    "lower_stinger_2",  # Q5
    "lower_stinger_1",  # Q6
)

#: The internal unit system.
INTERNAL_UNITS = {"length": "ft", "mass": "slug", "force": "lbf", "time": "s", "angle": "rad"}

#: Full extension: a linkage whose transmission ``cos Q2 cos Q3`` falls to this value is
#: at its singular pose for the simulator, the linearization, the kinematics and the
#: closed-loop validation alike.
TRANSMISSION_LIMIT = 0.05

#: The reference's test point for the direct force: 6 in along F1, F2, F3 from the flotor
#: mass centre, ft.
DIST_POINT = (0.5, 0.5, 0.5)

#: One micro-g, ft/s² (g₀ = 32.174 ft/s²).
MICRO_G = 32.174e-6

#: Where the quasi-static pass-through is checked (Hz): below the 0.01 Hz of the g-LIMIT
#: requirement, |T| must be within ``PASS_THROUGH_DB`` (dB) of 0 dB.
PASS_THROUGH_HZ = 0.001
PASS_THROUGH_DB = 1.0

#: Isolation targets: transmissibility ≤ this many dB at these frequencies (Hz), every axis.
TARGETS_DB = {0.1: -20.0, 10.0: -60.0}


def renamed_keywords(**old_to_new):
    """Decorator: accept the old spelling of renamed keyword arguments with a
    :class:`DeprecationWarning` (e.g. ``@renamed_keywords(k="stiffness", c="damping")``)."""

    def wrap(f):
        @functools.wraps(f)
        def inner(*args, **kwargs):
            for old, new in old_to_new.items():
                if old in kwargs:
                    if new in kwargs:
                        raise TypeError(f"{f.__name__}() got both {old!r} and {new!r}")
                    warnings.warn(f"{f.__name__}(): {old}= is deprecated, use {new}=",
                                  DeprecationWarning, stacklevel=2)
                    kwargs[new] = kwargs.pop(old)
            return f(*args, **kwargs)
        return inner
    return wrap
