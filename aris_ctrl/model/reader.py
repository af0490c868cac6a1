"""The model-file reader: TOML → a validated, unit-converted, frozen
:class:`~aris_ctrl.model.data.Model`.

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
import warnings
from pathlib import Path

import numpy as np

from ..conventions import INTERNAL_UNITS
from ..errors import ModelFileError, ModelFileWarning
from ..files import TomlReader, describe, toml_repr
from .data import Accelerometer, Linkage, Model, RigidBodyData, Umbilical, frozen, home_through

__all__ = ["load_model", "nominal_model_path", "UNIT_FACTORS"]

#: Units a model file may declare, with the factor that converts one of them to internal units.
UNIT_FACTORS = {
    "length": {"ft": 1.0, "in": 1.0 / 12.0, "m": 1.0 / 0.3048, "mm": 1.0 / 304.8},
    "mass": {"slug": 1.0, "kg": 1.0 / 14.593902937206364, "lbm": 1.0 / 32.17404855643044},
    "force": {"lbf": 1.0, "N": 1.0 / 4.4482216152605},
    "time": {"s": 1.0},
    "angle": {"rad": 1.0, "deg": math.pi / 180.0},
}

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



def nominal_model_path() -> Path:
    """Path of the embedded nominal model file (``models/aris_nominal.toml``)."""
    return Path(__file__).resolve().parents[1] / "data" / "aris_nominal.toml"






class _Reader(TomlReader):
    """Reads typed values out of a model file's tables (in its units, converted to the
    internal ones) and raises ModelFileError with the location.

    Repairs (re-orthonormalized DCMs) are collected in :attr:`repairs` and issued as
    warnings by :func:`load_model` once the whole file has been accepted.
    """

    error = ModelFileError
    kind = "model file"

    def __init__(self, path: Path, units: dict):
        super().__init__(path)
        self.units = units
        self.repairs: list[str] = []

    def factor(self, dimension: str) -> float:
        f = 1.0
        for base, power in _DIMENSIONS[dimension].items():
            f *= UNIT_FACTORS[base][self.units[base]] ** power
        return f

    def scale(self, value, dimension: str | None):
        return value if dimension is None else value * self.factor(dimension)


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
        a = rd.array(tab, table, key, (6,), dimension="inertia")
        I = np.array([[a[0], a[3], a[5]], [a[3], a[1], a[4]], [a[5], a[4], a[2]]])
    else:
        I = rd.array(tab, table, key, (3, 3), dimension="inertia")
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
        rd.fail("actuator", str(i), f"an [[actuator]] table, got {describe(tab)}")
    rd.check_keys(tab, table, optional=_LINKAGE_KEYS)
    merged = {**defaults, **tab}
    for k in sorted(_REQUIRED_LINKAGE):
        if k not in merged:
            rd.fail(table, k, "missing (required, here or in [linkage])")

    def where(key):  # report the table the value came from
        if key in tab:
            return table
        return "linkage" if key in defaults else "joints"

    vec = {key: rd.array(merged, where(key), key, (3,), dimension="length") for key in _VECTOR_KEYS}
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
    pm = rd.number(merged, where("pushrod_mass"), "pushrod_mass", dimension="mass",
                   nonneg=True)
    am = rd.number(merged, where("arm_mass"), "arm_mass", dimension="mass", nonneg=True)
    return Linkage(
        index=i,
        name=rd.string(tab, table, "name", default=str(i)),
        stator_dcm=frozen(_rotation(rd, merged, where("stator_dcm"), "stator_dcm", i)),
        flotor_dcm=frozen(_rotation(rd, merged, where("flotor_dcm"), "flotor_dcm", i)),
        coil_direction=frozen(_unit_vector(rd, merged, where("coil_direction"),
                                            "coil_direction")),
        pushrod=RigidBodyData(pm, frozen(_inertia(rd, merged, where("pushrod_inertia"),
                                                   "pushrod_inertia", allow_zero=pm == 0))),
        arm=RigidBodyData(am, frozen(_inertia(rd, merged, where("arm_inertia"), "arm_inertia",
                                               allow_zero=am == 0))),
        stiffness=frozen(k),
        damping=frozen(c),
        force_limit=rd.number(merged, where("force_limit"), "force_limit", math.inf,
                              dimension="force", positive=True),
        **{k_: frozen(v) for k_, v in vec.items()},
    )


def _fmt_vec(v) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"


def _joint_values(rd: _Reader, tab, table, key, dimension) -> np.ndarray:
    """A scalar (every joint) or 6 per-joint values, non-negative; zeros when absent."""
    if key not in tab:
        return np.zeros(6)
    v = tab[key]
    if isinstance(v, list):
        a = rd.array(tab, table, key, (6,), dimension=dimension)
        if np.any(a < 0):
            rd.fail(table, key, f"non-negative values, got {toml_repr(v)}")
        return a
    if isinstance(v, bool) or not isinstance(v, int | float):
        rd.fail(table, key, f"a number or an array of 6 numbers (one per joint), "
                f"got {describe(v)}")
    return np.full(6, rd.number(tab, table, key, dimension=dimension, nonneg=True))


def _read_units(path: Path, doc: dict) -> dict:
    rd = _Reader(path, INTERNAL_UNITS)
    tab = doc.get("units")
    if not isinstance(tab, dict):
        rd.fail(None, "units", "a [units] table declaring length, mass, force, time and angle"
                + ("" if tab is None else f", got {describe(tab)}"))
    rd.check_keys(tab, "units", required=tuple(UNIT_FACTORS))
    for base, options in UNIT_FACTORS.items():
        u = rd.string(tab, "units", base)
        if u not in options:
            rd.fail("units", base, f"one of {', '.join(options)}, got {u!r}")
    return dict(tab)


_TOP_KEYS = ("model", "units", "flotor", "stator", "joints", "linkage", "actuator",
             "variants", "accelerometer", "umbilical")


def _bodies(rd: _Reader, doc: dict):
    """``[flotor]`` and ``[stator]``: (flotor, stator or None)."""
    fl = rd.table(doc, "flotor")
    rd.check_keys(fl, "flotor", required=("mass", "inertia"))
    flotor = RigidBodyData(rd.number(fl, "flotor", "mass", dimension="mass", positive=True),
                           frozen(_inertia(rd, fl, "flotor", "inertia")))

    st = rd.table(doc, "stator", required=False)
    stator = None
    if "stator" in doc:
        rd.check_keys(st, "stator", required=("inertia",), optional=("mass",))
        stator = RigidBodyData(rd.number(st, "stator", "mass", math.inf, dimension="mass",
                                         positive=True),
                               frozen(_inertia(rd, st, "stator", "inertia")))
    return flotor, stator


def _linkages(rd: _Reader, doc: dict) -> tuple:
    """``[joints]``, ``[linkage]`` and the ``[[actuator]]`` tables: the linkages."""
    joints = rd.table(doc, "joints", required=False)
    rd.check_keys(joints, "joints", optional=("stiffness", "damping"))
    _joint_values(rd, joints, "joints", "stiffness", "torsional_stiffness")
    _joint_values(rd, joints, "joints", "damping", "torsional_damping")

    defaults = rd.table(doc, "linkage", required=False)
    rd.check_keys(defaults, "linkage", optional=_LINKAGE_KEYS - {"name"})

    if "actuator" not in doc:
        rd.fail(None, "actuator", "one or more [[actuator]] tables (missing)")
    acts = rd.array_of_tables(doc, "actuator")
    if not acts:
        rd.fail(None, "actuator", "one or more [[actuator]] tables")
    linkages = tuple(_read_linkage(rd, i + 1, a, defaults, joints) for i, a in enumerate(acts))
    _check_unique(rd, "actuator", [lk.name for lk in linkages])
    return linkages


def _variants(rd: _Reader, doc: dict) -> dict:
    """``[variants.NAME]``: name → stiffness (a number or 6 per-joint values)."""
    variants = {}
    vt = rd.table(doc, "variants", required=False)
    for vname, vtab in vt.items():
        if not isinstance(vtab, dict):
            rd.fail("variants", vname, "a table [variants.NAME] with a 'stiffness' key, got "
                    f"{describe(vtab)}")
        vtable = f"variants.{vname}"
        rd.check_keys(vtab, vtable, required=("stiffness",))
        k = _joint_values(rd, vtab, vtable, "stiffness", "torsional_stiffness")
        variants[vname] = frozen(k) if isinstance(vtab["stiffness"], list) else float(k[0])
    return variants


def _accelerometers(rd: _Reader, doc: dict) -> list:
    """The ``[[accelerometer]]`` heads."""
    accels = []
    for i, a in enumerate(rd.array_of_tables(doc, "accelerometer")):
        table = f"accelerometer.{i + 1}"
        rd.check_keys(a, table, required=("position",), optional=("name", "noise"))
        accels.append(Accelerometer(
            name=rd.string(a, table, "name", default=f"head{i + 1}"),
            position=frozen(rd.array(a, table, "position", (3,), dimension="length")),
            noise=rd.number(a, table, "noise", 0.0, dimension="acceleration_noise", nonneg=True),
        ))
    _check_unique(rd, "accelerometer", [a.name for a in accels])
    return accels


def _umbilicals(rd: _Reader, doc: dict) -> list:
    """The ``[[umbilical]]`` spring-dampers."""
    umbs = []
    for i, a in enumerate(rd.array_of_tables(doc, "umbilical")):
        table = f"umbilical.{i + 1}"
        rd.check_keys(a, table, required=("stator_point", "flotor_point", "stiffness"),
                      optional=("name", "damping"))
        umbs.append(Umbilical(
            name=rd.string(a, table, "name", default=f"umbilical{i + 1}"),
            stator_point=frozen(rd.array(a, table, "stator_point", (3,), dimension="length")),
            flotor_point=frozen(rd.array(a, table, "flotor_point", (3,), dimension="length")),
            stiffness=rd.number(a, table, "stiffness", dimension="stiffness", nonneg=True),
            damping=rd.number(a, table, "damping", 0.0, dimension="damping", nonneg=True),
        ))
    _check_unique(rd, "umbilical", [u.name for u in umbs])
    return umbs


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
    raw, doc = _Reader(path, INTERNAL_UNITS).read()

    for k in doc:
        if k not in _TOP_KEYS:
            raise ModelFileError(path, None, k,
                                 f"unknown table (allowed: {', '.join(sorted(_TOP_KEYS))})")
    units = _read_units(path, doc)
    rd = _Reader(path, units)

    meta = rd.table(doc, "model", required=False)
    rd.check_keys(meta, "model", optional=("name", "description", "layout"))
    name = rd.string(meta, "model", "name", default=path.stem)
    description = rd.string(meta, "model", "description", default="")
    rd.string(meta, "model", "layout", default="")

    flotor, stator = _bodies(rd, doc)
    linkages = _linkages(rd, doc)
    variants = _variants(rd, doc)
    accels = _accelerometers(rd, doc)
    umbs = _umbilicals(rd, doc)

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
