"""The uncertainty model of a design: what the real rack may differ in from the design model.

A design file's ``[uncertainty]`` table (parsed by :func:`aris_ctrl.design.spec.load_design`
into an :class:`UncertaintySpec`) gives a range for each physical parameter; the
:class:`UncertaintySet` turns them into a box of named parameters with a nominal point,
its corners (:meth:`UncertaintySet.vertices`) and seeded quasi-random samples
(:meth:`UncertaintySet.sample`); :func:`perturb` applies one parameter vector to the design's
model and coil data (:class:`PerturbedPlant`; its plant is the design model's plant at its
physical parameters, :meth:`PerturbedPlant.on`: no rebuild).

Parameters (the keys of ``[uncertainty]``; defaults in brackets)
-----------------------------------------------------------------
================================  ==========  ====================================================
key                               unit        meaning [default]
================================  ==========  ====================================================
``payload_mass``                  × nominal   the flotor's (payload rack's) mass [0.7, 1.3]:
                                              racks are loaded differently
``payload_inertia``               × nominal   its central inertia, all moments alike [0.7, 1.3]
``umbilical_stiffness``           × nominal   each umbilical's stiffness, independently
                                              (one parameter per umbilical) [0.5, 2]
``umbilical_damping``             × nominal   each umbilical's damping, independently [0.5, 2]
``coil_force_constant``           × nominal   the coils' force per ampere k_F (all coils alike:
                                              one magnet batch, one temperature) [0.9, 1.1]
``coil_bandwidth``                × nominal   the coils' current-loop bandwidth [0.8, 1.2]
``delay_samples``                 samples     extra loop delay beyond the zero-order hold
                                              (computation, transport), sample periods;
                                              nominal 0: the sampled loop as validated [0, 2]
``accelerometer_scale``           × nominal   the accelerometer heads' scale factor (all heads
                                              alike) [0.98, 1.02]
``pose_translation``              ft          ± the operating pose's mass-centre offset on x, y,
                                              z (the rattle space) [0.02]
``pose_rotation``                 rad         ± its roll, pitch, yaw [0.01]
``samples``                       —           N, quasi-random samples of the robust analysis [32]
``seed``                          —           the sequence's scrambling seed [1]
``sequence``                      —           ``"sobol"`` or ``"halton"`` (scipy.stats.qmc,
                                              scrambled) [sobol]
``vertices``                      —           the parameters (or groups) whose corners the robust
                                              analysis visits, the others nominal [payload,
                                              umbilical_stiffness, coil_force_constant,
                                              delay_samples]; the group ``payload`` is the mass
                                              and the inertia together (a lighter rack is
                                              lighter in both: the rotations' hardest corners)
================================  ==========  ====================================================

A range is ``[low, high]`` (nominal: 1 for a scale, 0 for the delay) or ``[low, nominal,
high]``; ``low ≤ nominal ≤ high`` and scales are positive.  A range with ``low = high``
fixes the parameter at that value (and its nominal, too).

Parameter vector
----------------
``UncertaintySet.names`` orders the vector θ: ``payload_mass``, ``payload_inertia``,
``umbilical_stiffness_<name>`` and ``umbilical_damping_<name>`` for each of the model's
umbilicals (in the model file's order), ``coil_force_constant``, ``coil_bandwidth``,
``delay_samples``, ``accelerometer_scale``, ``pose_x``, ``pose_y``, ``pose_z`` (ft),
``pose_roll``, ``pose_pitch``, ``pose_yaw`` (rad).  A *group* name (``umbilical_stiffness``,
``umbilical_damping``, ``pose_translation``, ``pose_rotation``, ``pose``) stands for all its
members: at a vertex they move together.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

__all__ = ["UncertainParameter", "UncertaintySpec", "UncertaintySet", "PerturbedPlant",
           "perturb", "SCALE_KEYS", "DEFAULT_RANGES", "SEQUENCES"]

#: Keys of ``[uncertainty]`` that are scale factors (× nominal), with their defaults.
DEFAULT_RANGES = {
    "payload_mass": (0.7, 1.0, 1.3),
    "payload_inertia": (0.7, 1.0, 1.3),
    "umbilical_stiffness": (0.5, 1.0, 2.0),
    "umbilical_damping": (0.5, 1.0, 2.0),
    "coil_force_constant": (0.9, 1.0, 1.1),
    "coil_bandwidth": (0.8, 1.0, 1.2),
    "delay_samples": (0.0, 0.0, 2.0),
    "accelerometer_scale": (0.98, 1.0, 1.02),
}
#: The range keys that are scale factors (must be positive).
SCALE_KEYS = tuple(k for k in DEFAULT_RANGES if k != "delay_samples")
#: Quasi-random sequences :meth:`UncertaintySet.sample` offers.
SEQUENCES = ("sobol", "halton")
_UNITS = {"delay_samples": "samples"}
_DESCRIPTIONS = {
    "payload_mass": "flotor (payload rack) mass, × nominal",
    "payload_inertia": "flotor central inertia, × nominal",
    "umbilical_stiffness": "stiffness of umbilical {u}, × nominal",
    "umbilical_damping": "damping of umbilical {u}, × nominal",
    "coil_force_constant": "coil force per ampere (every coil), × nominal",
    "coil_bandwidth": "coil current-loop bandwidth (every coil), × nominal",
    "delay_samples": "extra loop delay beyond the zero-order hold, sample periods",
    "accelerometer_scale": "accelerometer scale factor (every head), × nominal",
}
_POSE = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class UncertaintySpec:
    """The ``[uncertainty]`` table of a design file, validated (see the module docstring).

    Attributes
    ----------
    ranges : dict
        Key of :data:`DEFAULT_RANGES` → ``(low, nominal, high)``.
    pose_translation : float
        ft, ± on x, y, z.
    pose_rotation : float
        rad, ± on roll, pitch, yaw.
    samples : int
        N quasi-random samples.
    seed : int
    sequence : str
        One of :data:`SEQUENCES`.
    vertices : tuple of str
        Parameter or group names whose corners the robust analysis visits.
    """

    ranges: dict = field(default_factory=lambda: dict(DEFAULT_RANGES))
    pose_translation: float = 0.02
    pose_rotation: float = 0.01
    samples: int = 32
    seed: int = 1
    sequence: str = "sobol"
    vertices: tuple = ("payload", "umbilical_stiffness", "coil_force_constant",
                       "delay_samples")


@dataclass(frozen=True)
class UncertainParameter:
    """One uncertain parameter: its range, nominal value and unit.

    Attributes
    ----------
    name : str
    low, high : float
        The range (``low ≤ nominal ≤ high``).
    nominal : float
        The design model's value.
    unit : str
        ``"×"`` for a scale factor on the nominal, ``"samples"``, ``"ft"`` or ``"rad"``.
    description : str
    """

    name: str
    low: float
    high: float
    nominal: float
    unit: str
    description: str = ""


class UncertaintySet:
    """A box of uncertain parameters with its nominal point, corners and samples.

    Parameters
    ----------
    parameters : sequence of UncertainParameter
    groups : dict, optional
        Group name → member names (moved together at a vertex).
    seed : int
        Default seed of :meth:`sample`.
    sequence : str
        ``"sobol"`` or ``"halton"``.
    samples : int
        Default N of the robust analysis.
    vertex_names : sequence of str
        Default names of :meth:`vertices` for the robust analysis.
    """

    def __init__(self, parameters, groups=None, *, seed: int = 1, sequence: str = "sobol",
                 samples: int = 32, vertex_names=()):
        self.parameters = tuple(parameters)
        names = [p.name for p in self.parameters]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate parameter names in {names}")
        if sequence not in SEQUENCES:
            raise ValueError(f"sequence must be one of {SEQUENCES}, got {sequence!r}")
        self.groups = {k: tuple(v) for k, v in (groups or {}).items()}
        self.seed, self.sequence, self.samples = int(seed), sequence, int(samples)
        self.vertex_names = tuple(vertex_names)
        self._index = {n: i for i, n in enumerate(names)}

    # ------------------------------------------------------------------ views
    @property
    def names(self) -> tuple:
        """Parameter names, in the order of a parameter vector."""
        return tuple(p.name for p in self.parameters)

    def __len__(self) -> int:
        return len(self.parameters)

    def __repr__(self) -> str:
        return f"UncertaintySet({len(self)} parameters: {', '.join(self.names)})"

    def index(self, name: str) -> int:
        """Position of parameter ``name`` in a parameter vector."""
        return self._index[name]

    def lows(self) -> np.ndarray:
        return np.array([p.low for p in self.parameters])

    def highs(self) -> np.ndarray:
        return np.array([p.high for p in self.parameters])

    def nominal(self) -> np.ndarray:
        """The nominal parameter vector, shape (p,)."""
        return np.array([p.nominal for p in self.parameters])

    def as_dict(self, theta) -> dict:
        """Parameter vector → ``{name: value}``."""
        theta = np.asarray(theta, float).ravel()
        return {n: float(v) for n, v in zip(self.names, theta, strict=True)}

    def expand(self, names) -> list[list[int]]:
        """Parameter or group names → lists of parameter indices (one list per name)."""
        out = []
        for n in names:
            if n in self._index:
                out.append([self._index[n]])
            elif n in self.groups:
                members = [self._index[m] for m in self.groups[n] if m in self._index]
                if members:
                    out.append(members)
            else:
                raise KeyError(f"unknown uncertain parameter or group {n!r} (parameters: "
                               f"{', '.join(self.names)}; groups: {', '.join(self.groups)})")
        return out

    # ------------------------------------------------------------------ points
    def vertices(self, names=None) -> np.ndarray:
        """The corners of the box over ``names`` (parameters or groups; a group's members
        move together), every other parameter nominal.

        Parameters
        ----------
        names : sequence of str, optional
            Default: :attr:`vertex_names` (the design file's ``vertices``), or every
            parameter when that is empty.

        Returns
        -------
        ndarray (2^k, p)
            k = number of names; row j has name i at its high end when bit i of j is set.
        """
        if names is None:
            names = self.vertex_names or self.names
        idx = self.expand(names)
        lo, hi = self.lows(), self.highs()
        V = np.tile(self.nominal(), (2 ** len(idx), 1))
        for j in range(V.shape[0]):
            for i, members in enumerate(idx):
                V[j, members] = hi[members] if (j >> i) & 1 else lo[members]
        return V

    def unit_sample(self, n: int, seed: int | None = None, start: int = 0) -> np.ndarray:
        """Points ``start … start + n − 1`` of the scrambled sequence in [0, 1)^p."""
        from scipy.stats import qmc

        seed = self.seed if seed is None else int(seed)
        d = max(len(self), 1)
        eng = (qmc.Sobol(d, scramble=True, seed=seed) if self.sequence == "sobol"
               else qmc.Halton(d, scramble=True, seed=seed))
        if start:
            eng.fast_forward(int(start))
        with warnings.catch_warnings():  # Sobol's balance warning for n not a power of 2
            warnings.simplefilter("ignore", UserWarning)
            return eng.random(int(n))[:, :len(self)]

    def sample(self, n: int, seed: int | None = None, start: int = 0) -> np.ndarray:
        """``n`` quasi-random parameter vectors (scipy.stats.qmc, scrambled, seeded).

        Deterministic per index: row i of ``sample(n, seed)`` equals row 0 of
        ``sample(1, seed, start=i)``, so samples can be computed apart and resumed.

        Returns
        -------
        ndarray (n, p)
            Uniform over the box ``[low, high]``.
        """
        lo, hi = self.lows(), self.highs()
        return lo + self.unit_sample(n, seed, start) * (hi - lo)

    # ------------------------------------------------------------------ i/o
    def to_dict(self) -> dict:
        """JSON-able description: parameters, groups, sequence, seed, samples, vertices."""
        return {"parameters": [{"name": p.name, "low": p.low, "high": p.high,
                                "nominal": p.nominal, "unit": p.unit,
                                "description": p.description} for p in self.parameters],
                "groups": {k: list(v) for k, v in self.groups.items()},
                "sequence": self.sequence, "seed": self.seed, "samples": self.samples,
                "vertices": list(self.vertex_names)}

    @classmethod
    def from_dict(cls, d: dict) -> UncertaintySet:
        """Inverse of :meth:`to_dict`."""
        return cls([UncertainParameter(**p) for p in d["parameters"]], d.get("groups"),
                   seed=d.get("seed", 1), sequence=d.get("sequence", "sobol"),
                   samples=d.get("samples", 32), vertex_names=d.get("vertices", ()))

    @classmethod
    def from_spec(cls, spec, model=None) -> UncertaintySet:
        """The set of a design file.

        Parameters
        ----------
        spec : designfile.DesignSpec or UncertaintySpec
        model : params.Model, optional
            For the umbilicals' names (default: the design's model,
            :func:`aris_ctrl.design.spec.design_model`; needed only with a DesignSpec).
        """
        if isinstance(spec, UncertaintySpec):
            u, umbilicals = spec, () if model is None else tuple(model.umbilicals)
        else:
            u = spec.uncertainty
            if model is None:
                model = spec.design_model()
            umbilicals = tuple(model.umbilicals)
        params, groups = [], {}

        def add(key, name, unit="×", u_name=None):
            lo, nom, hi = u.ranges[key]
            params.append(UncertainParameter(name, float(lo), float(hi), float(nom),
                                             _UNITS.get(key, unit),
                                             _DESCRIPTIONS[key].format(u=u_name)))
        add("payload_mass", "payload_mass")
        add("payload_inertia", "payload_inertia")
        groups["payload"] = ["payload_mass", "payload_inertia"]
        for key in ("umbilical_stiffness", "umbilical_damping"):
            groups[key] = []
            for um in umbilicals:
                add(key, f"{key}_{um.name}", u_name=um.name)
                groups[key].append(f"{key}_{um.name}")
        for key in ("coil_force_constant", "coil_bandwidth", "delay_samples",
                    "accelerometer_scale"):
            add(key, key)
        for i, ax in enumerate(_POSE):
            a = u.pose_translation if i < 3 else u.pose_rotation
            params.append(UncertainParameter(f"pose_{ax}", -float(a), float(a), 0.0,
                                             "ft" if i < 3 else "rad",
                                             f"operating pose offset, {ax}"))
        groups["pose_translation"] = [f"pose_{a}" for a in _POSE[:3]]
        groups["pose_rotation"] = [f"pose_{a}" for a in _POSE[3:]]
        groups["pose"] = [f"pose_{a}" for a in _POSE]
        out = cls(params, groups, seed=u.seed, sequence=u.sequence, samples=u.samples,
                  vertex_names=u.vertices)
        try:
            out.expand(u.vertices)
        except KeyError as exc:
            from ..errors import DesignFileError

            raise DesignFileError(getattr(spec, "path", "<design>"), "uncertainty", "vertices",
                                  str(exc.args[0])) from None
        return out


@dataclass
class PerturbedPlant:
    """One member of the uncertainty set: the perturbed model and loop data.

    Attributes
    ----------
    model : params.Model
        The design model with the flotor's mass and inertia and each umbilical's stiffness
        and damping scaled (``sha256`` is the file's;
        :func:`aris_ctrl.mechanics.plant_cache.model_key` tells the perturbed models apart).
    actuators : design_plant.ActuatorData
        The coils with the perturbed force constant (lbf/A) and bandwidth (Hz).
    delay_samples : float
        Extra loop delay, sample periods.
    accelerometer_scale : float
        Scale factor on every accelerometer reading.
    pose : ndarray (6,)
        Operating pose: mass-centre offset (ft, H axes), body 1-2-3 angles (rad).
    theta : ndarray (p,)
        The parameter vector.
    names : tuple of str
        Its names.
    physical : ndarray (7 + 2u,)
        :attr:`model`'s flotor mass and inertia and umbilical stiffness and damping as the
        plant's ``phys`` input (:data:`aris_ctrl.mechanics.plant.PHYSICAL_LAYOUT`): the
        nominal plant evaluated there is this member's plant (:meth:`on`).
    """

    model: object
    actuators: object
    delay_samples: float
    accelerometer_scale: float
    pose: np.ndarray
    theta: np.ndarray
    names: tuple
    physical: np.ndarray | None = None

    def parameters(self) -> dict:
        """``{name: value}`` of :attr:`theta`."""
        return {n: float(v) for n, v in zip(self.names, self.theta, strict=True)}

    def on(self, plant):
        """``plant`` (the design model's :class:`~aris_ctrl.mechanics.plant.ArisPlant`,
        compiled or not) with this member's physical parameters: the same Functions, no
        rebuild (:meth:`~aris_ctrl.mechanics.plant.ArisPlant.with_physical`)."""
        phys = self.physical
        if phys is None:
            from ..mechanics.plant import physical_vector

            phys = physical_vector(self.model)
        return plant.with_physical(phys)


def perturb(spec, model, theta, uset: UncertaintySet | None = None) -> PerturbedPlant:
    """Apply the parameter vector ``theta`` to a design's model and coil data.

    Only data are changed (``dataclasses.replace`` on :class:`aris_ctrl.model.data.Model`,
    its :class:`~aris_ctrl.model.data.RigidBodyData` and :class:`~aris_ctrl.model.data.Umbilical`,
    and :class:`~aris_ctrl.design.plant.ActuatorData`); no plant is built here: the physical
    parameters are inputs of the plant's Functions, so the design model's plant with
    :attr:`PerturbedPlant.physical` (:meth:`PerturbedPlant.on`) is the member's plant.

    Parameters
    ----------
    spec : designfile.DesignSpec
        For the nominal coil data.
    model : params.Model
        The design model (:func:`aris_ctrl.design.spec.design_model`).
    theta : array_like (p,)
        In the order of ``uset.names``.
    uset : UncertaintySet, optional
        Default ``UncertaintySet.from_spec(spec, model)``.

    Returns
    -------
    PerturbedPlant
    """
    from ..mechanics.plant import physical_vector
    from ..model.data import RigidBodyData

    uset = uset if uset is not None else UncertaintySet.from_spec(spec, model)
    theta = np.asarray(theta, float).ravel()
    if theta.shape != (len(uset),):
        raise ValueError(f"theta must have {len(uset)} entries ({', '.join(uset.names)}), "
                         f"got shape {theta.shape}")
    if not np.all(np.isfinite(theta)):
        raise ValueError(f"theta must be finite, got {theta}")
    v = uset.as_dict(theta)
    for k in SCALE_KEYS:
        for n, x in v.items():
            if n.startswith(k) and not x > 0:
                raise ValueError(f"uncertain parameter {n} must be positive, got {x}")
    fl = model.flotor
    flotor = RigidBodyData(fl.mass * v.get("payload_mass", 1.0),
                           _frozen(np.asarray(fl.inertia) * v.get("payload_inertia", 1.0)))
    umbs = tuple(replace(u, stiffness=u.stiffness * v.get(f"umbilical_stiffness_{u.name}", 1.0),
                         damping=u.damping * v.get(f"umbilical_damping_{u.name}", 1.0))
                 for u in model.umbilicals)
    act = spec.actuators
    act = replace(act, force_per_ampere=act.force_per_ampere * v.get("coil_force_constant", 1.0),
                  bandwidth_hz=act.bandwidth_hz * v.get("coil_bandwidth", 1.0))
    delay = v.get("delay_samples", 0.0)
    if delay < 0:
        raise ValueError(f"delay_samples must be ≥ 0, got {delay}")
    pose = np.array([v.get(f"pose_{a}", 0.0) for a in _POSE])
    member = replace(model, flotor=flotor, umbilicals=umbs)
    return PerturbedPlant(model=member, actuators=act,
                          delay_samples=float(delay),
                          accelerometer_scale=float(v.get("accelerometer_scale", 1.0)),
                          pose=pose, theta=theta.copy(), names=uset.names,
                          physical=physical_vector(member))


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def parse_table(reader, tab: dict) -> UncertaintySpec:
    """Validate a design file's ``[uncertainty]`` table (``reader``: the design file's
    reader, whose ``fail(table, key, expected)`` raises
    :class:`~aris_ctrl.errors.DesignFileError`)."""
    t = "uncertainty"
    dflt = UncertaintySpec()
    ranges = {}
    for key, (dlo, dnom, dhi) in DEFAULT_RANGES.items():
        if key not in tab:
            ranges[key] = (dlo, dnom, dhi)
            continue
        v = tab[key]
        if (not isinstance(v, list) or len(v) not in (2, 3)
                or any(isinstance(x, bool) or not isinstance(x, int | float) for x in v)):
            reader.fail(t, key, f"a range [low, high] or [low, nominal, high] of numbers, "
                                f"got {v!r}")
        v = [float(x) for x in v]
        if not all(math.isfinite(x) for x in v):
            reader.fail(t, key, f"finite numbers, got {v!r}")
        lo, nom, hi = (v[0], dnom, v[1]) if len(v) == 2 else v
        if lo == hi and len(v) == 2:
            nom = lo
        if not lo <= nom <= hi:
            reader.fail(t, key, f"low ≤ nominal ≤ high (nominal {nom:g}), got {v!r}")
        if key in SCALE_KEYS and not lo > 0:
            reader.fail(t, key, f"positive scale factors (× nominal), got {v!r}")
        if key == "delay_samples" and lo < 0:
            reader.fail(t, key, f"a non-negative delay (sample periods), got {v!r}")
        ranges[key] = (lo, nom, hi)
    pt = reader.number(tab, t, "pose_translation", dflt.pose_translation, nonneg=True)
    pr = reader.number(tab, t, "pose_rotation", dflt.pose_rotation, nonneg=True)
    n = reader.number(tab, t, "samples", dflt.samples, nonneg=True, integer=True)
    seed = reader.number(tab, t, "seed", dflt.seed, nonneg=True, integer=True)
    seq = reader.string(tab, t, "sequence", dflt.sequence, choices=SEQUENCES)
    known = set(DEFAULT_RANGES) | {"payload", "pose_translation", "pose_rotation", "pose"}
    vert = tab.get("vertices", list(dflt.vertices))
    if not isinstance(vert, list) or any(not isinstance(x, str) for x in vert):
        reader.fail(t, "vertices", f"a list of parameter names ({', '.join(sorted(known))})")
    bad = [x for x in vert if x not in known and not x.startswith("pose_")
           and not x.startswith("umbilical_")]
    if bad:
        reader.fail(t, "vertices", f"names among {', '.join(sorted(known))}, got {bad[0]!r}")
    if len(vert) > 12:
        reader.fail(t, "vertices", f"at most 12 names (2^k corners), got {len(vert)}")
    return UncertaintySpec(ranges=ranges, pose_translation=pt, pose_rotation=pr, samples=n,
                           seed=seed, sequence=seq, vertices=tuple(vert))


#: Keys ``[uncertainty]`` accepts.
TABLE_KEYS = frozenset(DEFAULT_RANGES) | {"pose_translation", "pose_rotation", "samples", "seed",
                                          "sequence", "vertices"}
