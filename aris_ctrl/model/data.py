"""Model data: the validated, unit-converted, frozen physical data of an ARIS model.

:class:`Model` (flotor, stator, linkages, accelerometers, umbilicals) and its parts, all in
the internal units ft, slug, lbf, s, rad (:data:`~aris_ctrl.conventions.INTERNAL_UNITS`);
read from a model file by :func:`aris_ctrl.model.reader.load_model`.  Conventions (the
reference's Autolev conventions, NASA/TM-2004-213552 §4.1):

* ``stator_dcm`` is Autolev's ``Sa_S``: element (i, j) = Sa_i · S_j, so its *rows* are the
  unit vectors of the linkage's stator-fixed frame S_i expressed in the stator frame S.
* ``flotor_dcm`` is Autolev's ``F_Fa``: element (i, j) = F_i · Fa_j, so its *columns* are
  the unit vectors of the flotor-fixed frame F_i at the cross flexure, expressed in F.
* Joint angles of linkage i are ordered as the reference's Q(1+6n) … Q(6+6n)
  (:data:`~aris_ctrl.conventions.JOINT_NAMES`); per-joint stiffness lists follow that order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..conventions import INTERNAL_UNITS, JOINT_NAMES
from ..errors import ModelFileError
from ..files import jsonable

__all__ = [
    "Accelerometer",
    "Linkage",
    "Model",
    "RigidBodyData",
    "Umbilical",
    "frozen",
    "home_through",
    "JOINT_NAMES",
    "INTERNAL_UNITS",
]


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
            replace(lk, stiffness=frozen(k), damping=lk.damping if d is None else frozen(d))
            for lk in self.linkages
        )
        return replace(self, linkages=links, variant=name)

    def without_umbilicals(self) -> Model:
        """A copy with no umbilicals (the reference's models have none)."""
        return replace(self, umbilicals=())

    def reduced_mass(self) -> Model:
        """A copy with the arm and pushrod masses and inertias set to zero (reference §8)."""
        zero = RigidBodyData(0.0, frozen(np.zeros((3, 3))))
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
            "variants": {k: jsonable(v) for k, v in self.variants.items()},
            "reduced_mass": self.is_reduced_mass(),
            "n_actuators": self.n_actuators,
            "n_bodies": self.n_bodies,
            "n_coordinates": self.n_coordinates,
            "joint_names": list(JOINT_NAMES),
            "flotor": _body_dict(self.flotor),
            "stator": None if self.stator is None else _body_dict(self.stator),
            "total_mass": self.total_mass(),
            "linkage_mass": self.linkage_mass(),
            "home_pose": {"position": jsonable(position), "R_S_F": jsonable(R_S_F)},
            "actuators": [
                {
                    "index": lk.index,
                    "name": lk.name,
                    **{k: jsonable(getattr(lk, k)) for k in (
                        "stator_dcm", "flotor_dcm", "lower_stinger", "upper_stinger",
                        "pushrod_com", "cross_flexure", "arm_com", "flotor_com",
                        "coil_point", "coil_direction")},
                    "pushrod": _body_dict(lk.pushrod),
                    "arm": _body_dict(lk.arm),
                    "stiffness": jsonable(lk.stiffness),
                    "damping": jsonable(lk.damping),
                    "force_limit": jsonable(lk.force_limit),
                }
                for lk in self.linkages
            ],
            "accelerometers": [
                {"name": a.name, "position": jsonable(a.position), "noise": a.noise}
                for a in self.accelerometers
            ],
            "umbilicals": [
                {"name": u.name, "stator_point": jsonable(u.stator_point),
                 "flotor_point": jsonable(u.flotor_point), "stiffness": u.stiffness,
                 "damping": u.damping}
                for u in self.umbilicals
            ],
        }


def _body_dict(b: RigidBodyData) -> dict:
    return {"mass": jsonable(b.mass), "inertia": jsonable(b.inertia)}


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


def frozen(a) -> np.ndarray:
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
