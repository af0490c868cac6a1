"""Model files: TOML → validated, unit-converted, frozen physical data.

A model file declares its unit system in ``[units]``; every number is converted once, here,
to the toolbox's internal system (ft, slug, lbf, s, rad — the reference's), and nothing
downstream guesses units.  See ``models/aris_nominal.toml`` for the schema with comments.

Conventions (the reference's Autolev conventions, NASA/TM-2004-213552 §4.1):

* ``stator_dcm`` is Autolev's ``Sa_S``: element (i, j) = Sa_i · S_j, so its *rows* are the
  unit vectors of the linkage's stator-fixed frame S_i expressed in the stator frame S.
* ``flotor_dcm`` is Autolev's ``F_Fa``: element (i, j) = F_i · Fa_j, so its *columns* are
  the unit vectors of the flotor-fixed frame F_i at the cross flexure, expressed in F.
* Inertias are given as ``[I11, I22, I33, I12, I23, I31]`` about the body's mass centre in
  the body frame (Autolev's INERTIA order), or as a full 3×3 matrix.
* Joint angles of linkage i are ordered as the reference's Q(1+6n) … Q(6+6n): cross flexure,
  upper stinger (2), lower stinger (3); per-joint stiffness lists follow that order.

Schema (every table and key; anything else is rejected):

``[model]``        ``name``, ``description``, ``layout`` (strings, optional)
``[units]``        ``length`` (ft, in, m, mm), ``mass`` (slug, kg, lbm), ``force`` (lbf, N),
                   ``time`` (s), ``angle`` (rad, deg) — all five required
``[flotor]``       ``mass`` (> 0), ``inertia`` (required)
``[stator]``       ``inertia`` (required if the table is present), ``mass`` (optional)
``[joints]``       ``stiffness``, ``damping``: defaults for every joint (scalar or 6 values)
``[variants.X]``   ``stiffness``: a named stiffness variant (scalar or 6 values)
``[linkage]``      any ``[[actuator]]`` key, shared by every actuator unless overridden
``[[actuator]]``   ``stator_dcm``, ``flotor_dcm`` (3×3), ``lower_stinger``, ``upper_stinger``,
                   ``pushrod_com``, ``cross_flexure``, ``arm_com``, ``flotor_com``,
                   ``coil_point``, ``coil_direction`` (3-vectors), ``pushrod_mass``,
                   ``pushrod_inertia``, ``arm_mass``, ``arm_inertia``, ``stiffness``,
                   ``damping``, ``force_limit`` (> 0), ``name``
``[[accelerometer]]`` ``position`` (required), ``name``, ``noise`` ((length/s²)/√Hz)
``[[umbilical]]``  ``stator_point``, ``flotor_point``, ``stiffness`` (force/length),
                   ``name``, ``damping`` (force·time/length)

Checks: numbers are finite and not booleans or strings; arrays have their shapes; masses are
non-negative (the flotor's positive); inertias are symmetric, positive definite and satisfy
the triangle inequality; DCMs are proper rotations (a departure ``|M Mᵀ − I|`` up to 1e-3 is
repaired to the nearest rotation by SVD with a :class:`~aris_ctrl.errors.ModelFileWarning`,
larger departures and det −1 are errors); ``coil_direction`` is a unit vector;
``upper_stinger`` lies on the pushrod's P_i2 axis (the closed-form inverse kinematics needs
it); and every chain gives the same flotor pose at home (all angles zero).  Every error is a
:class:`~aris_ctrl.errors.ModelFileError` naming the file, the table, the key and what was
expected.
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..conventions import INTERNAL_UNITS, JOINT_NAMES
from ..errors import ModelFileError, ModelFileWarning

__all__ = [
    "Accelerometer",
    "Linkage",
    "Model",
    "RigidBodyData",
    "Umbilical",
    "load_model",
    "nominal_model_path",
    "JOINT_NAMES",
    "INTERNAL_UNITS",
    "UNIT_FACTORS",
]

#: Units a model file may declare, with the factor that converts one of them to internal units.
UNIT_FACTORS = {
    "length": {"ft": 1.0, "in": 1.0 / 12.0, "m": 1.0 / 0.3048, "mm": 1.0 / 304.8},
    "mass": {"slug": 1.0, "kg": 1.0 / 14.593902937206364, "lbm": 1.0 / 32.17404855643044},
    "force": {"lbf": 1.0, "N": 1.0 / 4.4482216152605},
    "time": {"s": 1.0},
    "angle": {"rad": 1.0, "deg": math.pi / 180.0},
}
_UNIT_FACTORS = UNIT_FACTORS  # old private name

#: Dimensions of the quantities that appear in a model file, as exponents of base units.
_DIMENSIONS = {
    "length": {"length": 1},
    "mass": {"mass": 1},
    "inertia": {"mass": 1, "length": 2},
    "torsional_stiffness": {"force": 1, "length": 1, "angle": -1},
    "torsional_damping": {"force": 1, "length": 1, "time": 1, "angle": -1},
    "stiffness": {"force": 1, "length": -1},
    "damping": {"force": 1, "length": -1, "time": 1},
    "force": {"force": 1},
    "acceleration_noise": {"length": 1, "time": -2},  # per √Hz: s^-1/2 is the same in s
    "none": {},
}

ORTHONORMAL_REPAIR_TOL = 1e-3
SILENT_REPAIR_TOL = 1e-9  # below this a DCM is taken as exact to its printed digits
CLOSURE_TOL = 1e-6  # ft and rad: how closely every chain must give the same flotor home pose
UNIT_VECTOR_TOL = 1e-6
AXIS_TOL = 1e-9  # ft: how far off the pushrod's P_i2 axis the upper stinger may lie


@dataclass(frozen=True)
class RigidBodyData:
    """Mass properties of one rigid body.

    Attributes
    ----------
    mass : float
        Mass, slug.
    inertia : ndarray, shape (3, 3)
        Central inertia dyadic in the body's own frame, slug·ft².
    """

    mass: float
    inertia: np.ndarray


@dataclass(frozen=True)
class Linkage:
    """One actuator linkage: stator → pushrod → arm → flotor (reference §4).

    All vectors are in ft, expressed in the frame named in their description.

    Attributes
    ----------
    index : int
        1-based actuator number, as users see it.
    stator_dcm : ndarray, shape (3, 3)
        Autolev ``Sa_S``: rows are the stator-fixed linkage frame S_i's unit vectors in S.
    flotor_dcm : ndarray, shape (3, 3)
        Autolev ``F_Fa``: columns are the flotor-fixed frame F_i's unit vectors in F.
    lower_stinger : ndarray, shape (3,)
        Point O_i (lower stinger) in the stator frame S.
    upper_stinger : ndarray, shape (3,)
        P_O_A2 in the pushrod frame P_i (eq. 32); always ``[0, L, 0]`` with L > 0.
    pushrod_com : ndarray, shape (3,)
        P_O_Po in P_i (eq. 33).
    cross_flexure : ndarray, shape (3,)
        P_A2_F1 in the arm frame A_i (eq. 34).
    arm_com : ndarray, shape (3,)
        P_A2_Ao in A_i (eq. 35).
    flotor_com : ndarray, shape (3,)
        P_F1_Fo in F_i (eq. 36).
    coil_point : ndarray, shape (3,)
        P_A2_A3 in A_i: where the Lorentz coil force acts on the arm.
    coil_direction : ndarray, shape (3,)
        Unit vector, fixed in the stator, expressed in S: the coil force's line.
    pushrod, arm : RigidBodyData
        Mass properties.
    stiffness : ndarray, shape (6,)
        Joint stiffness, lbf·ft/rad, in the order of :data:`JOINT_NAMES`.
    damping : ndarray, shape (6,)
        Joint damping, lbf·ft·s/rad, same order.
    force_limit : float
        Largest coil force, lbf (``inf`` when the file gives none).
    name : str
        The actuator's ``name`` in the file (default: its index).
    """

    index: int
    stator_dcm: np.ndarray
    flotor_dcm: np.ndarray
    lower_stinger: np.ndarray
    upper_stinger: np.ndarray
    pushrod_com: np.ndarray
    cross_flexure: np.ndarray
    arm_com: np.ndarray
    flotor_com: np.ndarray
    coil_point: np.ndarray
    coil_direction: np.ndarray
    pushrod: RigidBodyData
    arm: RigidBodyData
    stiffness: np.ndarray
    damping: np.ndarray
    force_limit: float = math.inf
    name: str = ""

    @property
    def R_S_Si(self) -> np.ndarray:
        """Columns: the unit vectors of S_i expressed in S (the transpose of ``stator_dcm``)."""
        return self.stator_dcm.T

    @property
    def pushrod_length(self) -> float:
        """|P_O_A2|, ft."""
        return float(np.linalg.norm(self.upper_stinger))

    @property
    def arm_length(self) -> float:
        """|P_A2_F1|, ft."""
        return float(np.linalg.norm(self.cross_flexure))


@dataclass(frozen=True)
class Accelerometer:
    """A triaxial accelerometer head fixed in the flotor.

    Attributes
    ----------
    name : str
    position : ndarray, shape (3,)
        Position relative to the flotor mass centre, in F, ft.
    noise : float
        White-noise level, (ft/s²)/√Hz.
    """

    name: str
    position: np.ndarray
    noise: float = 0.0


@dataclass(frozen=True)
class Umbilical:
    """A flexible umbilical between a stator point and a flotor point (reference Part Three).

    Attributes
    ----------
    name : str
    stator_point : ndarray, shape (3,)
        Attachment on the stator, in S, ft.
    flotor_point : ndarray, shape (3,)
        Attachment on the flotor relative to its mass centre, in F, ft.
    stiffness : float
        Translational stiffness of the attachment-point displacement, lbf/ft.
    damping : float
        Translational damping, lbf·s/ft.
    """

    name: str
    stator_point: np.ndarray
    flotor_point: np.ndarray
    stiffness: float
    damping: float


@dataclass(frozen=True)
class Model:
    """A validated ARIS model file in internal units (ft, slug, lbf, s, rad).

    Attributes
    ----------
    path : pathlib.Path
    sha256 : str
        SHA-256 of the file's bytes.
    name, description : str
    units : dict
        The unit system the *file* declared (kept for reports).
    flotor, stator : RigidBodyData
    linkages : tuple of Linkage
    accelerometers : tuple of Accelerometer
    umbilicals : tuple of Umbilical
    variants : dict
        Named stiffness variants: name → stiffness (lbf·ft/rad), a float for every joint
        or a length-6 per-joint array.
    variant : str or None
        The variant applied, if any.
    """

    path: Path
    sha256: str
    name: str
    description: str
    units: dict
    flotor: RigidBodyData
    stator: RigidBodyData | None
    linkages: tuple
    accelerometers: tuple = ()
    umbilicals: tuple = ()
    variants: dict = field(default_factory=dict)
    variant: str | None = None

    @property
    def n_actuators(self) -> int:
        return len(self.linkages)

    @property
    def n_bodies(self) -> int:
        """Moving bodies: a pushrod and an arm per linkage, and the flotor."""
        return 2 * self.n_actuators + 1

    @property
    def n_coordinates(self) -> int:
        return 6 * self.n_actuators

    def linkage_mass(self) -> float:
        return float(sum(lk.pushrod.mass + lk.arm.mass for lk in self.linkages))

    def total_mass(self) -> float:
        return self.flotor.mass + self.linkage_mass()

    def home_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Flotor home pose through linkage 1 (all angles zero).

        Returns
        -------
        position : ndarray, shape (3,)
            Flotor mass centre in S, ft.
        R_S_F : ndarray, shape (3, 3)
            Columns: the flotor's unit vectors in S.
        """
        return home_through(self.linkages[0])

    def with_stiffness(self, stiffness, damping=None) -> Model:
        """A copy with every joint's stiffness (lbf·ft/rad) replaced.

        ``stiffness`` may be a scalar, a length-6 per-joint sequence (order of
        :data:`JOINT_NAMES`), or the name of one of :attr:`variants`; ``damping``
        (lbf·ft·s/rad, scalar or 6 values) likewise replaces every joint's damping.

        Raises
        ------
        ModelFileError
            For a variant name the file does not define.
        ValueError
            For a value of the wrong shape, negative or not finite.
        """
        name = None
        if isinstance(stiffness, str):
            if stiffness not in self.variants:
                raise ModelFileError(
                    self.path, "variants", stiffness,
                    f"a defined variant ({', '.join(sorted(self.variants)) or 'none defined'})",
                )
            name, stiffness = stiffness, self.variants[stiffness]
        k = _broadcast6(stiffness, "stiffness")
        d = None if damping is None else _broadcast6(damping, "damping")
        links = tuple(
            replace(lk, stiffness=_frozen(k), damping=lk.damping if d is None else _frozen(d))
            for lk in self.linkages
        )
        return replace(self, linkages=links, variant=name)

    def without_umbilicals(self) -> Model:
        """A copy with no umbilicals (the reference's models have none)."""
        return replace(self, umbilicals=())

    def reduced_mass(self) -> Model:
        """A copy with the arm and pushrod masses and inertias set to zero (reference §8)."""
        zero = RigidBodyData(0.0, _frozen(np.zeros((3, 3))))
        links = tuple(replace(lk, pushrod=zero, arm=zero) for lk in self.linkages)
        return replace(self, linkages=links)

    def is_reduced_mass(self) -> bool:
        return all(lk.pushrod.mass == 0 and lk.arm.mass == 0 for lk in self.linkages)

    def to_dict(self) -> dict:
        """The whole resolved model as plain JSON-able Python data (lists, floats, str).

        Values are in internal units (``units["internal"]``); infinities (an unlimited
        ``force_limit``, the stator's unspecified mass) become ``None``.
        """
        position, R_S_F = self.home_pose()
        return {
            "name": self.name,
            "description": self.description,
            "file": str(self.path),
            "sha256": self.sha256,
            "units": {
                "internal": dict(INTERNAL_UNITS),
                "file": dict(self.units),
                "quantities": {
                    "length": "ft", "mass": "slug", "inertia": "slug*ft^2",
                    "joint_stiffness": "lbf*ft/rad", "joint_damping": "lbf*ft*s/rad",
                    "force": "lbf", "umbilical_stiffness": "lbf/ft",
                    "umbilical_damping": "lbf*s/ft", "accelerometer_noise": "(ft/s^2)/sqrt(Hz)",
                },
            },
            "variant": self.variant,
            "variants": {k: _jsonable(v) for k, v in self.variants.items()},
            "reduced_mass": self.is_reduced_mass(),
            "n_actuators": self.n_actuators,
            "n_bodies": self.n_bodies,
            "n_coordinates": self.n_coordinates,
            "joint_names": list(JOINT_NAMES),
            "flotor": _body_dict(self.flotor),
            "stator": None if self.stator is None else _body_dict(self.stator),
            "total_mass": self.total_mass(),
            "linkage_mass": self.linkage_mass(),
            "home_pose": {"position": _jsonable(position), "R_S_F": _jsonable(R_S_F)},
            "actuators": [
                {
                    "index": lk.index,
                    "name": lk.name,
                    **{k: _jsonable(getattr(lk, k)) for k in (
                        "stator_dcm", "flotor_dcm", "lower_stinger", "upper_stinger",
                        "pushrod_com", "cross_flexure", "arm_com", "flotor_com",
                        "coil_point", "coil_direction")},
                    "pushrod": _body_dict(lk.pushrod),
                    "arm": _body_dict(lk.arm),
                    "stiffness": _jsonable(lk.stiffness),
                    "damping": _jsonable(lk.damping),
                    "force_limit": _jsonable(lk.force_limit),
                }
                for lk in self.linkages
            ],
            "accelerometers": [
                {"name": a.name, "position": _jsonable(a.position), "noise": a.noise}
                for a in self.accelerometers
            ],
            "umbilicals": [
                {"name": u.name, "stator_point": _jsonable(u.stator_point),
                 "flotor_point": _jsonable(u.flotor_point), "stiffness": u.stiffness,
                 "damping": u.damping}
                for u in self.umbilicals
            ],
        }


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return [_jsonable(x) for x in v.tolist()] if v.ndim else _jsonable(float(v))
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, float | np.floating):
        return float(v) if math.isfinite(v) else None
    return v


def _body_dict(b: RigidBodyData) -> dict:
    return {"mass": _jsonable(b.mass), "inertia": _jsonable(b.inertia)}


def _broadcast6(value, what: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be a number or 6 numbers, got {value!r}") from exc
    if a.ndim == 0:
        a = np.full(6, float(a))
    if a.shape != (6,):
        raise ValueError(f"{what} must be a scalar or 6 values, got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{what} must be finite and non-negative, got {value!r}")
    return a


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def home_through(lk: Linkage) -> tuple[np.ndarray, np.ndarray]:
    """Flotor pose when every joint angle of ``lk`` is zero (all chain frames equal S_i)."""
    R_Si = lk.R_S_Si
    r = lk.upper_stinger + lk.cross_flexure + lk.flotor_com  # all in S_i at home
    position = lk.lower_stinger + R_Si @ r
    R_S_F = R_Si @ lk.flotor_dcm.T
    return position, R_S_F


def nominal_model_path() -> Path:
    """Path of the embedded nominal model file (``models/aris_nominal.toml``)."""
    return Path(__file__).resolve().parents[1] / "data" / "aris_nominal.toml"


# --------------------------------------------------------------------------- parsing


class _Reader:
    """Reads typed values out of TOML tables and raises ModelFileError with the location.

    Repairs (re-orthonormalized DCMs) are collected in :attr:`repairs` and issued as
    warnings by :func:`load_model` once the whole file has been accepted.
    """

    def __init__(self, path: Path, units: dict):
        self.path = path
        self.units = units
        self.repairs: list[str] = []

    def fail(self, table, key, expected):
        raise ModelFileError(self.path, table, key, expected)

    def factor(self, dimension: str) -> float:
        f = 1.0
        for base, power in _DIMENSIONS[dimension].items():
            f *= UNIT_FACTORS[base][self.units[base]] ** power
        return f

    def check_keys(self, tab: dict, table: str, required=(), optional=()):
        for k in required:
            if k not in tab:
                self.fail(table, k, "missing (required)")
        allowed = set(required) | set(optional)
        for k in tab:
            if k not in allowed:
                self.fail(table, k, f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def number(self, tab, table, key, dimension="none", *, positive=False, nonneg=False,
               default=None):
        if key not in tab:
            if default is None:
                self.fail(table, key, "missing (required)")
            return default
        v = tab[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.fail(table, key, f"a number, got {_describe(v)}")
        v = float(v)
        if not math.isfinite(v):
            self.fail(table, key, f"a finite number, got {v}")
        if positive and v <= 0:
            self.fail(table, key, f"a positive number, got {v:g}")
        if nonneg and v < 0:
            self.fail(table, key, f"a non-negative number, got {v:g}")
        return v * self.factor(dimension)

    def array(self, tab, table, key, shape, dimension="none", default=None):
        if key not in tab:
            if default is None:
                self.fail(table, key, "missing (required)")
            return default
        v = tab[key]
        desc = " × ".join(str(s) for s in shape)
        what = f"an array of {desc} numbers"
        bad = _first_non_number(v)
        if bad is not None:
            self.fail(table, key, f"{what}, got {_describe(bad)} in {_toml_repr(v)}")
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError):  # ragged nesting
            self.fail(table, key, f"{what}, got {_toml_repr(v)}")
        if a.shape != tuple(shape):
            self.fail(table, key, f"{what}, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            self.fail(table, key, f"{what}, all finite, got {_toml_repr(v)}")
        return a * self.factor(dimension)

    def string(self, tab, table, key, default=None):
        if key not in tab:
            if default is None:
                self.fail(table, key, "missing (required)")
            return default
        v = tab[key]
        if not isinstance(v, str):
            self.fail(table, key, f"a string, got {_describe(v)}")
        return v


def _describe(v) -> str:
    """``v`` as the file spelled it, with its TOML type: ``boolean true``, ``string '1.0'``."""
    kind = {bool: "boolean", str: "string", dict: "table", list: "array"}.get(type(v))
    return f"{kind or type(v).__name__} {_toml_repr(v)}"


def _toml_repr(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list):
        return "[" + ", ".join(_toml_repr(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_repr(x)}" for k, x in v.items()) + "}"
    return repr(v)


def _first_non_number(v):
    """The first leaf of a nested list that is not an int or float (booleans count as bad)."""
    if isinstance(v, list):
        for x in v:
            bad = _first_non_number(x)
            if bad is not None:
                return bad
        return None
    if isinstance(v, bool) or not isinstance(v, int | float):
        return v
    return None


def _rotation(rd: _Reader, tab, table, key, actuator: int) -> np.ndarray:
    """Read a DCM; repair small departures from a rotation, reject larger ones."""
    M = rd.array(tab, table, key, (3, 3))
    dev = float(np.abs(M @ M.T - np.eye(3)).max())
    det = float(np.linalg.det(M))
    if det <= 0:
        rd.fail(table, key, f"a proper rotation matrix (det +1), got det {det:.6g}")
    if dev <= SILENT_REPAIR_TOL:  # exact to the printed digits
        return _nearest_rotation(M) if dev > 0 else M
    if dev > ORTHONORMAL_REPAIR_TOL:
        rd.fail(
            table, key,
            f"an orthonormal matrix (|M Mᵀ − I| ≤ {ORTHONORMAL_REPAIR_TOL:g}), "
            f"got a departure of {dev:.3g}",
        )
    R = _nearest_rotation(M)
    rd.repairs.append(
        f"{rd.path}: [{table}] key '{key}' of actuator {actuator}: not orthonormal "
        f"(|M Mᵀ − I| = {dev:.2g}); replaced by the nearest rotation (SVD; largest element "
        f"change {np.abs(R - M).max():.2g})"
    )
    return R


def _nearest_rotation(M: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(M)
    return U @ Vt


def _inertia(rd: _Reader, tab, table, key, allow_zero=False) -> np.ndarray:
    if key not in tab:
        rd.fail(table, key, "missing (required)")
    v = tab[key]
    if isinstance(v, list) and v and not isinstance(v[0], list):
        if len(v) != 6:
            rd.fail(table, key, "an inertia [I11, I22, I33, I12, I23, I31] (6 numbers) or a "
                    f"3 × 3 matrix, got {len(v)} numbers")
        a = rd.array(tab, table, key, (6,), "inertia")
        I = np.array([[a[0], a[3], a[5]], [a[3], a[1], a[4]], [a[5], a[4], a[2]]])
    else:
        I = rd.array(tab, table, key, (3, 3), "inertia")
        if np.abs(I - I.T).max() > 1e-12 * max(1.0, np.abs(I).max()):
            rd.fail(table, key, "a symmetric 3 × 3 inertia matrix")
    if allow_zero and not I.any():
        return I
    ev = np.linalg.eigvalsh(I)
    if ev[0] <= 0:
        rd.fail(table, key, "a positive-definite inertia, got principal moments "
                f"{', '.join(f'{x:.6g}' for x in ev)}")
    a, b, c = ev
    if a + b < c * (1 - 1e-9):
        rd.fail(
            table, key,
            "principal moments satisfying the triangle inequality (I1 + I2 ≥ I3, as every "
            f"rigid body's do), got {a:.6g} + {b:.6g} = {a + b:.6g} < {c:.6g}",
        )
    return I


def _unit_vector(rd: _Reader, tab, table, key) -> np.ndarray:
    v = rd.array(tab, table, key, (3,))
    n = float(np.linalg.norm(v))
    if abs(n - 1.0) > UNIT_VECTOR_TOL:
        rd.fail(table, key, f"a unit vector (length 1 ± {UNIT_VECTOR_TOL:g}), got length {n:.6g}")
    return v / n


_LINKAGE_KEYS = {
    "stator_dcm", "flotor_dcm", "lower_stinger", "upper_stinger", "pushrod_com",
    "cross_flexure", "arm_com", "flotor_com", "coil_point", "coil_direction",
    "pushrod_mass", "pushrod_inertia", "arm_mass", "arm_inertia", "stiffness", "damping",
    "force_limit", "name",
}
_REQUIRED_LINKAGE = _LINKAGE_KEYS - {"stiffness", "damping", "force_limit", "name"}
_VECTOR_KEYS = ("lower_stinger", "upper_stinger", "pushrod_com", "cross_flexure", "arm_com",
                "flotor_com", "coil_point")


def _read_linkage(rd: _Reader, i: int, tab, defaults: dict, joints: dict):
    table = f"actuator.{i}"
    if not isinstance(tab, dict):
        rd.fail("actuator", str(i), f"an [[actuator]] table, got {_describe(tab)}")
    rd.check_keys(tab, table, optional=_LINKAGE_KEYS)
    merged = {**defaults, **tab}
    for k in sorted(_REQUIRED_LINKAGE):
        if k not in merged:
            rd.fail(table, k, "missing (required, here or in [linkage])")

    def where(key):  # report the table the value came from
        if key in tab:
            return table
        return "linkage" if key in defaults else "joints"

    vec = {key: rd.array(merged, where(key), key, (3,), "length") for key in _VECTOR_KEYS}
    # The closed-form inverse kinematics (and the reference's eq. 32) put the upper stinger
    # on the pushrod's P_i2 axis: P_O_A2 = L P_i2 with L > 0.
    us = vec["upper_stinger"]
    if abs(us[0]) > AXIS_TOL or abs(us[2]) > AXIS_TOL or us[1] <= 0:
        rd.fail(
            where("upper_stinger"), "upper_stinger",
            "a point on the pushrod's P_i2 axis, [0, L, 0] with L > 0 (the closed-form "
            f"inverse kinematics needs it), got {_fmt_vec(us / rd.factor('length'))}",
        )
    if np.linalg.norm(vec["cross_flexure"]) <= 0:
        rd.fail(where("cross_flexure"), "cross_flexure", "an arm of non-zero length")

    if "stiffness" in merged:
        k = _joint_values(rd, merged, where("stiffness"), "stiffness", "torsional_stiffness")
    elif "stiffness" in joints:
        k = _joint_values(rd, joints, "joints", "stiffness", "torsional_stiffness")
    else:
        rd.fail(table, "stiffness", "missing (required, here, in [linkage] or in [joints])")
    if "damping" in merged:
        c = _joint_values(rd, merged, where("damping"), "damping", "torsional_damping")
    else:
        c = _joint_values(rd, joints, "joints", "damping", "torsional_damping")
    pm = rd.number(merged, where("pushrod_mass"), "pushrod_mass", "mass", nonneg=True)
    am = rd.number(merged, where("arm_mass"), "arm_mass", "mass", nonneg=True)
    return Linkage(
        index=i,
        name=rd.string(tab, table, "name", default=str(i)),
        stator_dcm=_frozen(_rotation(rd, merged, where("stator_dcm"), "stator_dcm", i)),
        flotor_dcm=_frozen(_rotation(rd, merged, where("flotor_dcm"), "flotor_dcm", i)),
        coil_direction=_frozen(_unit_vector(rd, merged, where("coil_direction"),
                                            "coil_direction")),
        pushrod=RigidBodyData(pm, _frozen(_inertia(rd, merged, where("pushrod_inertia"),
                                                   "pushrod_inertia", allow_zero=pm == 0))),
        arm=RigidBodyData(am, _frozen(_inertia(rd, merged, where("arm_inertia"), "arm_inertia",
                                               allow_zero=am == 0))),
        stiffness=_frozen(k),
        damping=_frozen(c),
        force_limit=rd.number(merged, where("force_limit"), "force_limit", "force",
                              positive=True, default=math.inf),
        **{k_: _frozen(v) for k_, v in vec.items()},
    )


def _fmt_vec(v) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"


def _joint_values(rd: _Reader, tab, table, key, dimension) -> np.ndarray:
    """A scalar (every joint) or 6 per-joint values, non-negative; zeros when absent."""
    if key not in tab:
        return np.zeros(6)
    v = tab[key]
    if isinstance(v, list):
        a = rd.array(tab, table, key, (6,), dimension)
        if np.any(a < 0):
            rd.fail(table, key, f"non-negative values, got {_toml_repr(v)}")
        return a
    if isinstance(v, bool) or not isinstance(v, int | float):
        rd.fail(table, key, f"a number or an array of 6 numbers (one per joint), "
                f"got {_describe(v)}")
    return np.full(6, rd.number(tab, table, key, dimension, nonneg=True))


def _read_units(path: Path, doc: dict) -> dict:
    rd = _Reader(path, INTERNAL_UNITS)
    tab = doc.get("units")
    if not isinstance(tab, dict):
        rd.fail(None, "units", "a [units] table declaring length, mass, force, time and angle"
                + ("" if tab is None else f", got {_describe(tab)}"))
    rd.check_keys(tab, "units", required=tuple(UNIT_FACTORS))
    for base, options in UNIT_FACTORS.items():
        u = rd.string(tab, "units", base)
        if u not in options:
            rd.fail("units", base, f"one of {', '.join(options)}, got {u!r}")
    return dict(tab)


def _table(rd: _Reader, doc, name, required=True, what="table"):
    tab = doc.get(name)
    if tab is None:
        if required:
            rd.fail(None, name, f"a [{name}] {what} (missing)")
        return {}
    if not isinstance(tab, dict):
        rd.fail(None, name, f"a [{name}] {what}, got {_describe(tab)}")
    return tab


def _array_of_tables(rd: _Reader, doc, name) -> list:
    v = doc.get(name, [])
    if not isinstance(v, list):
        rd.fail(None, name, f"an array of tables [[{name}]], got {_describe(v)}")
    for i, t in enumerate(v):
        if not isinstance(t, dict):
            rd.fail(name, str(i + 1), f"a [[{name}]] table, got {_describe(t)}")
    return v


_TOP_KEYS = ("model", "units", "flotor", "stator", "joints", "linkage", "actuator",
             "variants", "accelerometer", "umbilical")


def load_model(path=None, *, variant: str | None = None, stiffness=None,
               reduced_mass: bool = False) -> Model:
    """Load and validate a model file.

    Parameters
    ----------
    path : str or Path, optional
        Model file (TOML). Default: the embedded nominal model.
    variant : str, optional
        Name of a ``[variants.NAME]`` table whose ``stiffness`` replaces every joint's.
    stiffness : float or sequence of 6 floats, optional
        Joint stiffness override, lbf·ft/rad (applied after ``variant``).
    reduced_mass : bool
        Set arm and pushrod mass properties to zero (reference §8).

    Returns
    -------
    Model

    Raises
    ------
    ModelFileError
        Naming the file, table and key, and what was expected.
    ValueError
        For a ``stiffness`` override of the wrong shape, negative or not finite.

    Warns
    -----
    ModelFileWarning
        For every DCM repaired to the nearest rotation (naming the actuator and key).
    """
    path = Path(path) if path is not None else nominal_model_path()
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ModelFileError(path, None, "*",
                             f"a readable model file ({exc.strerror or exc})") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ModelFileError(path, None, "*", f"a UTF-8 text file ({exc.reason} at byte "
                             f"{exc.start})") from exc
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        table, key, line = _locate_toml_error(text, str(exc))
        expected = f"valid TOML ({exc})"
        if line:
            expected = f"valid TOML ({exc}; line {line} reads {_line(text, line)!r})"
        raise ModelFileError(path, table, key, expected) from exc

    for k in doc:
        if k not in _TOP_KEYS:
            raise ModelFileError(path, None, k,
                                 f"unknown table (allowed: {', '.join(sorted(_TOP_KEYS))})")
    units = _read_units(path, doc)
    rd = _Reader(path, units)

    meta = _table(rd, doc, "model", required=False)
    rd.check_keys(meta, "model", optional=("name", "description", "layout"))
    name = rd.string(meta, "model", "name", default=path.stem)
    description = rd.string(meta, "model", "description", default="")
    rd.string(meta, "model", "layout", default="")

    fl = _table(rd, doc, "flotor")
    rd.check_keys(fl, "flotor", required=("mass", "inertia"))
    flotor = RigidBodyData(rd.number(fl, "flotor", "mass", "mass", positive=True),
                           _frozen(_inertia(rd, fl, "flotor", "inertia")))

    st = _table(rd, doc, "stator", required=False)
    stator = None
    if "stator" in doc:
        rd.check_keys(st, "stator", required=("inertia",), optional=("mass",))
        stator = RigidBodyData(rd.number(st, "stator", "mass", "mass", positive=True,
                                         default=math.inf),
                               _frozen(_inertia(rd, st, "stator", "inertia")))

    joints = _table(rd, doc, "joints", required=False)
    rd.check_keys(joints, "joints", optional=("stiffness", "damping"))
    _joint_values(rd, joints, "joints", "stiffness", "torsional_stiffness")
    _joint_values(rd, joints, "joints", "damping", "torsional_damping")

    defaults = _table(rd, doc, "linkage", required=False)
    rd.check_keys(defaults, "linkage", optional=_LINKAGE_KEYS - {"name"})

    if "actuator" not in doc:
        rd.fail(None, "actuator", "one or more [[actuator]] tables (missing)")
    acts = _array_of_tables(rd, doc, "actuator")
    if not acts:
        rd.fail(None, "actuator", "one or more [[actuator]] tables")
    linkages = tuple(_read_linkage(rd, i + 1, a, defaults, joints) for i, a in enumerate(acts))
    _check_unique(rd, "actuator", [lk.name for lk in linkages])

    variants = {}
    vt = _table(rd, doc, "variants", required=False)
    for vname, vtab in vt.items():
        if not isinstance(vtab, dict):
            rd.fail("variants", vname, "a table [variants.NAME] with a 'stiffness' key, got "
                    f"{_describe(vtab)}")
        vtable = f"variants.{vname}"
        rd.check_keys(vtab, vtable, required=("stiffness",))
        k = _joint_values(rd, vtab, vtable, "stiffness", "torsional_stiffness")
        variants[vname] = _frozen(k) if isinstance(vtab["stiffness"], list) else float(k[0])

    accels = []
    for i, a in enumerate(_array_of_tables(rd, doc, "accelerometer")):
        table = f"accelerometer.{i + 1}"
        rd.check_keys(a, table, required=("position",), optional=("name", "noise"))
        accels.append(Accelerometer(
            name=rd.string(a, table, "name", default=f"head{i + 1}"),
            position=_frozen(rd.array(a, table, "position", (3,), "length")),
            noise=rd.number(a, table, "noise", "acceleration_noise", nonneg=True, default=0.0),
        ))
    _check_unique(rd, "accelerometer", [a.name for a in accels])

    umbs = []
    for i, a in enumerate(_array_of_tables(rd, doc, "umbilical")):
        table = f"umbilical.{i + 1}"
        rd.check_keys(a, table, required=("stator_point", "flotor_point", "stiffness"),
                      optional=("name", "damping"))
        umbs.append(Umbilical(
            name=rd.string(a, table, "name", default=f"umbilical{i + 1}"),
            stator_point=_frozen(rd.array(a, table, "stator_point", (3,), "length")),
            flotor_point=_frozen(rd.array(a, table, "flotor_point", (3,), "length")),
            stiffness=rd.number(a, table, "stiffness", "stiffness", nonneg=True),
            damping=rd.number(a, table, "damping", "damping", nonneg=True, default=0.0),
        ))
    _check_unique(rd, "umbilical", [u.name for u in umbs])

    model = Model(
        path=path, sha256=hashlib.sha256(raw).hexdigest(), name=name,
        description=description, units=units, flotor=flotor, stator=stator,
        linkages=linkages, accelerometers=tuple(accels), umbilicals=tuple(umbs),
        variants=variants,
    )
    _check_closure(rd, model)
    for msg in rd.repairs:
        warnings.warn(msg, ModelFileWarning, stacklevel=2)
    if variant is not None:
        model = model.with_stiffness(variant)
    if stiffness is not None:
        model = model.with_stiffness(stiffness)
    if reduced_mass:
        model = model.reduced_mass()
    return model


def _check_unique(rd: _Reader, what: str, names: list):
    for i, n in enumerate(names):
        if n in names[:i]:
            rd.fail(f"{what}.{i + 1}", "name",
                    f"a unique name, got {n!r} again (first in [{what}.{names.index(n) + 1}])")


_TOML_POS = re.compile(r"at line (\d+), column (\d+)")
_TOML_HEADER = re.compile(r"^\s*\[\[?\s*([^\]\s]+)\s*\]\]?")
_TOML_KEY = re.compile(r"^\s*([A-Za-z0-9_\-\".']+)\s*=")


def _locate_toml_error(text: str, message: str):
    """(table, key, line of the key) of a TOML syntax error, from tomllib's 'at line L'.

    The key is that of the statement the error is in: the error's own line, or, for an error
    at the very start of a line (an unclosed array or string reported where the next
    statement begins), the nearest key above it.
    """
    m = _TOML_POS.search(message)
    if not m:
        return None, "*", None
    line, column = int(m.group(1)), int(m.group(2))
    lines = text.splitlines()
    last = min(line if column > 1 else line - 1, len(lines))
    table, key, key_line = None, "*", line
    for n, ln in reversed(list(enumerate(lines[:last]))):
        hm = _TOML_HEADER.match(ln)
        if hm:
            table = hm.group(1)
            if ln.lstrip().startswith("[["):  # the k-th [[name]]: name.k, as elsewhere
                count = sum(1 for x in lines[: n + 1] if _TOML_HEADER.match(x)
                            and x.lstrip().startswith("[[") and _TOML_HEADER.match(x).group(1)
                            == table)
                table = f"{table}.{count}"
            break
        km = _TOML_KEY.match(ln)
        if km and key == "*":
            key, key_line = km.group(1).strip("\"'"), n + 1
    return table, key, key_line


def _line(text: str, line: int) -> str:
    lines = text.splitlines()
    return lines[line - 1].strip() if 1 <= line <= len(lines) else ""


def _check_closure(rd: _Reader, model: Model):
    """Every chain must give one and the same flotor pose when all 48 angles are zero."""
    p0, R0 = model.home_pose()
    for lk in model.linkages[1:]:
        p, R = home_through(lk)
        dp = float(np.linalg.norm(p - p0))
        dR = float(np.abs(R - R0).max())
        if dp <= CLOSURE_TOL and dR <= CLOSURE_TOL:
            continue
        key = "lower_stinger" if dp > CLOSURE_TOL else "flotor_dcm"
        rd.fail(
            f"actuator.{lk.index}", key,
            f"a linkage that closes at home (all angles zero): through actuator {lk.index} "
            f"the flotor mass centre lies {dp:.3g} ft and its attitude {dR:.3g} (largest DCM "
            f"element) from actuator 1's, expected ≤ {CLOSURE_TOL:g} "
            f"(check lower_stinger, stator_dcm and flotor_dcm)",
        )
