"""Design files (``designs/*.toml``): what to synthesize, on which model, with which weights.

Schema (every table and key; anything else is rejected with a
:class:`~aris_ctrl.errors.DesignFileError` naming the file, the table and the key):

``[design]``
    ``name`` (default: the file's stem), ``description``,
    ``method`` — one of :data:`METHODS` (required),
    ``model`` — model file, relative to the design file (default: the embedded nominal model),
    ``stiffness`` — the design model's joint stiffness: a variant name of the model file
    (``"low"``, ``"moderate"``) or a number, lbf·ft/rad (default: the model file's),
    ``umbilicals`` — keep the model file's umbilicals (default true),
    ``sample_rate_hz`` — the discrete controller's rate (required, > 0),
    ``discretization`` — ``"tustin"`` (default) or ``"zoh"``,
    ``compare`` — other methods to run on the same plant for the report (list of names).
``[actuators]``   ``force_per_ampere`` (lbf/A), ``bandwidth_hz``, ``force_limit`` (lbf).
``[sensors]``     ``gap_noise`` (ft/√Hz), ``accelerometer_noise`` ((ft/s²)/√Hz, overrides
                  the model file's, one value for every head).
``[disturbance]`` ``stator_acceleration_ug`` (µg/√Hz), ``stator_angular_acceleration``
                  (rad/s² per √Hz), ``direct_force`` (lbf/√Hz), ``direct_torque`` (lbf·ft/√Hz),
                  ``stator_highpass_hz`` (Hz; > 0: the stator's design level rolls off below
                  it, first order; default 0, flat), ``stator_highpass_floor`` (0 ≤ r < 1:
                  the level at DC, × the design level; default 0).
``[weights.acceleration]`` ``dc_gain``, ``hf_gain``, ``zero_hz``, ``order``, ``rolloff_hz``,
                  ``rolloff_order`` (see :class:`aris_ctrl.design.plant.Weights`).
``[weights.rattle]`` ``corner_hz``.
``[weights.effort]`` ``weight``, ``corner_hz``, ``hf_ratio``.
``[weights.input_uncertainty]`` ``translation``, ``rotation`` (β, per unit command; 0: no
channel), ``corner_hz`` (Hz) — the robustness channel of :class:`design_plant.Weights`.
``[limits]``      ``rattle_space`` (ft, largest gap excursion), ``force_limit`` (lbf; default:
                  the actuators').
``[synthesis]``   ``delay_samples`` (default 1: the digital loop's delay, in sample periods,
                  put in the design plant as a Padé term so that the continuous design
                  leaves phase for the hold and Tustin's warping; 0: none); options of the
                  method: ``suboptimality`` (Riccati H∞: central controller
                  at this multiple of γ_opt; loop shaping: γ/γ_min), ``loop_shaping``
                  (H∞: McFarlane–Glover around the classical loop, whose options
                  ``acceleration_gain`` … ``blend_hz`` are then the shaping), ``ltr_q``
                  (LQG: loop transfer recovery at the controls), ``strictly_proper``
                  (LMI: D_K = 0), ``coupling_margin`` (LMI), ``time_limit`` (LMI solver, s),
                  ``[synthesis.pole_region]`` (``hinf_lmi_region``), ``hinf_bound`` and
                  ``[synthesis.h2_channel]`` (``h2_hinf_lmi_state``: ``inputs``, ``outputs``,
                  lists of signal names); every option and default:
                  :data:`aris_ctrl.design.methods.REGISTRY`.
``[validation]``  ``enabled``, ``frequencies_hz``, ``amplitude_ft`` (sine-dwell relative motion),
                  ``periods``, ``sampled`` (also the zero-order-hold loop), ``duration_s``
                  (broadband run), ``seed``, ``spectrum`` (``"iss"`` or a CSV/NPZ file of
                  time and stator acceleration, relative to the design file),
                  ``spectrum_factor`` (ISS-like level / requirement), ``output_rate_hz``.
``[uncertainty]`` ranges of the uncertain parameters (``payload_mass``, ``payload_inertia``,
                  ``umbilical_stiffness``, ``umbilical_damping``, ``coil_force_constant``,
                  ``coil_bandwidth``, ``accelerometer_scale``: × nominal; ``delay_samples``:
                  sample periods; ``pose_translation`` ft, ``pose_rotation`` rad) and the
                  robust analysis's ``samples``, ``seed``, ``sequence``, ``vertices`` — units
                  and defaults in :mod:`aris_ctrl.uncertainty`.
``[robustness]``  the design job's robust-analysis step (:class:`RobustnessSpec`):
                  ``enabled`` (default true; ``--no-robustness`` skips it), ``vertices``
                  (true: the corners of ``[uncertainty] vertices``), ``samples`` (quasi-random
                  samples of the set, default 0), ``mu`` (the structured singular value),
                  ``mu_points``, ``margin_points`` (frequencies), ``continuous`` (also the
                  continuous loop's nominal margins), ``nonlinear`` (default true: the
                  broadband run on the nonlinear plant at the worst member found, judged by
                  the ISS requirement, rattle space and coil force; runs with the nonlinear
                  validation, so ``--no-validate`` skips it too).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from ..conventions import MICRO_G
from ..errors import DesignFileError
from ..files import TomlReader
from .methods import DESIGN_OPTIONS, METHOD_NAMES, REGISTRY, SYNTHESIS_KEYS
from .plant import ActuatorData, DisturbanceData, SensorData, Weights
from .uncertainty import TABLE_KEYS as UNCERTAINTY_KEYS
from .uncertainty import UncertaintySpec, parse_table

__all__ = ["METHODS", "DesignSpec", "ValidationSpec", "RobustnessSpec", "load_design",
           "designs_dir", "design_model", "design_plant"]

#: Synthesis methods a design file may name (:data:`aris_ctrl.design.methods.METHOD_NAMES`).
METHODS = METHOD_NAMES


@dataclass(frozen=True)
class ValidationSpec:
    """Closed-loop validation settings on the nonlinear plant."""

    enabled: bool = True
    frequencies_hz: tuple = (0.01, 0.1, 1.0, 10.0, 100.0)
    amplitude_ft: float = 0.005
    periods: float = 2.0
    sampled: bool = True
    duration_s: float = 200.0
    seed: int = 1
    spectrum: str = "iss"
    spectrum_factor: float = 10.0
    output_rate_hz: float = 200.0


@dataclass(frozen=True)
class RobustnessSpec:
    """The design job's robust-analysis step (``[robustness]``): which members of the
    uncertainty set and how fine the grids (the cost is one exact linearization and one
    disk-margin sweep per member, ``ab13md`` per frequency for μ).

    Attributes
    ----------
    enabled : bool
    vertices : bool
        The corners over ``[uncertainty] vertices`` (16 with the defaults).
    samples : int
        Quasi-random samples of the set besides the corners.
    mu : bool
        Robust stability and performance μ (the parametric LFT).
    mu_points : int
        Frequencies of μ (plus ω = 0).
    margin_points : int
        Frequencies of the nominal disk margins (1e-4 Hz to Nyquist, refined at the minimum).
    continuous : bool
        Also the continuous loop's nominal margins (the requirements judge the sampled one).
    nonlinear : bool
        The broadband run on the nonlinear plant at the worst member of the sampled set
        (:func:`aris_ctrl.design.worst_case.nonlinear_worst_case`: the ⅓-octave ISS
        requirement, rattle space, coil force, no full extension), when the job also runs
        its nonlinear validation (one more broadband run of ``[validation] duration_s``).
    """

    enabled: bool = True
    vertices: bool = True
    samples: int = 0
    mu: bool = True
    mu_points: int = 8
    margin_points: int = 60
    continuous: bool = False
    nonlinear: bool = True


@dataclass(frozen=True)
class DesignSpec:
    """A validated design file."""

    path: Path
    sha256: str
    name: str
    description: str
    method: str
    model: Path | None
    stiffness: object  # str (variant) | float | None
    umbilicals: bool
    sample_rate_hz: float
    discretization: str
    compare: tuple
    actuators: ActuatorData
    sensors: SensorData
    disturbance: DisturbanceData
    weights: Weights
    rattle_space: float
    force_limit: float
    synthesis: dict = field(default_factory=dict)
    validation: ValidationSpec = field(default_factory=ValidationSpec)
    uncertainty: UncertaintySpec = field(default_factory=UncertaintySpec)
    robustness: RobustnessSpec = field(default_factory=RobustnessSpec)

    @property
    def sample_time(self) -> float:
        return 1.0 / self.sample_rate_hz

    def design_model(self):
        """The model this design is made for (:func:`design_model`)."""
        return design_model(self)


def designs_dir() -> Path:
    """The repository's ``designs/`` folder (next to ``aris_ctrl/``)."""
    return Path(__file__).resolve().parents[2] / "designs"


class _Reader(TomlReader):
    """Reads a design file's tables (:class:`~aris_ctrl.files.TomlReader`) and raises
    DesignFileError with the location."""

    error = DesignFileError
    kind = "design file"

    def __init__(self, path: Path, doc: dict | None = None):
        super().__init__(path)
        self.doc = doc or {}

    def section(self, name, allowed, required=False) -> dict:
        """The (dotted) table ``[name]`` with only the keys ``allowed`` (``[weights]``
        holds sub-tables only); {} when absent and not ``required``."""
        parts = name.split(".")
        tab = self.doc
        for p in parts:
            if p not in tab:
                if required:
                    self.fail(None if len(parts) == 1 else ".".join(parts[:-1]), p,
                              f"a [{name}] table (missing)")
                return {}
            tab = tab[p]
            if not isinstance(tab, dict):
                self.fail(None, name, f"a table, got {type(tab).__name__}")
        self.check_keys({k: v for k, v in tab.items()
                         if not (isinstance(v, dict) and name == "weights")}, name,
                        optional=allowed)
        return tab


def _synthesis_table(rd: _Reader, method: str, compare) -> dict:
    """``[synthesis]``: the options of the design's methods (:mod:`.methods`) and the
    design plant's ``delay_samples``; an option of none of the design's methods is an
    error (it would be silently unused)."""
    sy = rd.section("synthesis", set(SYNTHESIS_KEYS))
    used = {method, *compare}
    synthesis = {}
    for key in sy:
        takers = [m for m in METHOD_NAMES if key in {o.name for o in REGISTRY[m].options}]
        if takers and not used & set(takers):
            rd.fail("synthesis", key, f"an option of the design's method(s) "
                    f"({', '.join(sorted(used))}); it is one of {', '.join(takers)}")
        opt = SYNTHESIS_KEYS[key]
        if opt.kind == "table":  # [synthesis.pole_region], [synthesis.h2_channel]
            from .lmi_regions import H2Channel, PoleRegion

            keys, parse = {"pole_region": ({"sigma", "zeta", "omega_max"},
                                           PoleRegion.from_table),
                           "h2_channel": ({"inputs", "outputs"}, H2Channel.from_table)}[key]
            tab = rd.section(f"synthesis.{key}", keys)
            parse(tab, rd.path)
            synthesis[key] = dict(tab)
        elif opt.kind == "boolean":
            synthesis[key] = rd.boolean(sy, "synthesis", key, opt.default)
        elif opt.kind == "frequencies":
            synthesis[key] = rd.frequencies(sy, "synthesis", key, opt.default)
        else:
            synthesis[key] = rd.number(sy, "synthesis", key, positive=opt.positive,
                                       nonneg=opt.minimum is not None and opt.minimum <= 0)
            if opt.minimum is not None and synthesis[key] < opt.minimum:
                rd.fail("synthesis", key, f"a number ≥ {opt.minimum:g}")
    for suffix in ("", "_rotation"):  # the classical acceleration filter must be proper
        zeros = synthesis.get(f"acceleration_zeros_hz{suffix}", ())
        poles = synthesis.get(f"acceleration_poles_hz{suffix}", ()) or (1,)
        if len(zeros) > len(poles):
            rd.fail("synthesis", f"acceleration_zeros_hz{suffix}",
                    f"at most as many zeros as acceleration_poles_hz{suffix} has poles "
                    f"({len(poles)}; none: the first-order roll-off), got {len(zeros)}")
    for opt in DESIGN_OPTIONS:
        synthesis.setdefault(opt.name, opt.default)
    return synthesis


def _design_section(rd: _Reader, path: Path):
    """``[design]``: the table, the method, the model file, the stiffness, the compare list."""
    d = rd.section("design", {"name", "description", "method", "model", "stiffness",
                            "umbilicals", "sample_rate_hz", "discretization", "compare"},
                 required=True)
    method = rd.string(d, "design", "method", choices=METHODS)
    model = None
    if "model" in d:
        m = rd.string(d, "design", "model")
        model = (path.parent / m).resolve()
        if not model.is_file():
            rd.fail("design", "model", f"an existing model file, {model} is not one")
    stiffness = None
    if "stiffness" in d:
        s = d["stiffness"]
        if isinstance(s, str):
            stiffness = s
        else:
            stiffness = rd.number(d, "design", "stiffness", nonneg=True)
    compare = d.get("compare", [])
    if not isinstance(compare, list) or any(c not in METHODS for c in compare):
        rd.fail("design", "compare", f"a list of methods among {', '.join(METHODS)}")
    return d, method, model, stiffness, compare


def _actuators(rd: _Reader) -> ActuatorData:
    """``[actuators]``: the coils (defaults: :class:`ActuatorData`)."""
    a = rd.section("actuators", {"force_per_ampere", "bandwidth_hz", "force_limit"})
    dflt = ActuatorData()
    return ActuatorData(
        force_per_ampere=rd.number(a, "actuators", "force_per_ampere", dflt.force_per_ampere,
                                   positive=True),
        bandwidth_hz=rd.number(a, "actuators", "bandwidth_hz", dflt.bandwidth_hz,
                               positive=True),
        force_limit=rd.number(a, "actuators", "force_limit", dflt.force_limit, positive=True))


def _sensors(rd: _Reader) -> SensorData:
    """``[sensors]``: the measurement noise (defaults: :class:`SensorData`)."""
    s = rd.section("sensors", {"gap_noise", "accelerometer_noise"})
    acc_noise = ()
    if "accelerometer_noise" in s:
        acc_noise = rd.number(s, "sensors", "accelerometer_noise", positive=True)
    return SensorData(accelerometer_noise=acc_noise,
                      gap_noise=rd.number(s, "sensors", "gap_noise", SensorData().gap_noise,
                                          positive=True))


def _disturbance(rd: _Reader) -> DisturbanceData:
    """``[disturbance]``: the disturbance levels (defaults: :class:`DisturbanceData`)."""
    t = rd.section("disturbance", {"stator_acceleration_ug", "stator_angular_acceleration",
                                 "direct_force", "direct_torque", "stator_highpass_hz",
                                 "stator_highpass_floor"})
    dd = DisturbanceData()
    return DisturbanceData(
        stator_acceleration=MICRO_G * rd.number(t, "disturbance", "stator_acceleration_ug",
                                                dd.stator_acceleration / MICRO_G,
                                                positive=True),
        stator_angular_acceleration=rd.number(t, "disturbance", "stator_angular_acceleration",
                                              dd.stator_angular_acceleration, positive=True),
        direct_force=rd.number(t, "disturbance", "direct_force", dd.direct_force,
                               positive=True),
        direct_torque=rd.number(t, "disturbance", "direct_torque", dd.direct_torque,
                                positive=True),
        stator_highpass_hz=rd.number(t, "disturbance", "stator_highpass_hz",
                                     dd.stator_highpass_hz, nonneg=True),
        stator_highpass_floor=_floor(rd, t, dd.stator_highpass_floor))


def _floor(rd: _Reader, t: dict, default: float) -> float:
    r = rd.number(t, "disturbance", "stator_highpass_floor", default, nonneg=True)
    if r >= 1:
        rd.fail("disturbance", "stator_highpass_floor", f"a number in [0, 1), got {r!r}")
    return r


def _weights(rd: _Reader) -> Weights:
    """``[weights.*]``: the design weights (defaults: :class:`Weights`)."""
    rd.section("weights", set())
    wd = Weights()
    wa = rd.section("weights.acceleration", {"dc_gain", "hf_gain", "zero_hz", "order",
                                           "rolloff_hz", "rolloff_order"})
    tb = "weights.acceleration"
    wr = rd.section("weights.rattle", {"corner_hz"})
    we = rd.section("weights.effort", {"weight", "corner_hz", "hf_ratio"})
    wi = rd.section("weights.input_uncertainty", {"translation", "rotation", "corner_hz"})
    ti = "weights.input_uncertainty"
    weights = Weights(
        accel_dc_gain=rd.number(wa, tb, "dc_gain", wd.accel_dc_gain, positive=True),
        accel_hf_gain=rd.number(wa, tb, "hf_gain", wd.accel_hf_gain, positive=True),
        accel_zero_hz=rd.number(wa, tb, "zero_hz", wd.accel_zero_hz, positive=True),
        accel_order=rd.number(wa, tb, "order", wd.accel_order, positive=True, integer=True),
        accel_rolloff_hz=rd.number(wa, tb, "rolloff_hz", wd.accel_rolloff_hz, positive=True,
                                   allow_inf=True),
        accel_rolloff_order=rd.number(wa, tb, "rolloff_order", wd.accel_rolloff_order,
                                      nonneg=True, integer=True),
        rattle_corner_hz=rd.number(wr, "weights.rattle", "corner_hz", wd.rattle_corner_hz,
                                   positive=True),
        effort=rd.number(we, "weights.effort", "weight", wd.effort, positive=True),
        effort_corner_hz=rd.number(we, "weights.effort", "corner_hz", wd.effort_corner_hz,
                                   positive=True, allow_inf=True),
        effort_hf_ratio=rd.number(we, "weights.effort", "hf_ratio", wd.effort_hf_ratio,
                                  positive=True),
        input_uncertainty=(
            rd.number(wi, ti, "translation", wd.input_uncertainty[0], nonneg=True),
            rd.number(wi, ti, "rotation", wd.input_uncertainty[1], nonneg=True)),
        input_uncertainty_corner_hz=rd.number(wi, ti, "corner_hz",
                                              wd.input_uncertainty_corner_hz, positive=True))
    if not weights.accel_dc_gain < weights.accel_hf_gain:
        rd.fail(tb, "dc_gain", f"less than hf_gain ({weights.accel_hf_gain:g})")
    return weights


def _validation(rd: _Reader, path: Path) -> ValidationSpec:
    """``[validation]``: the nonlinear checks (defaults: :class:`ValidationSpec`)."""
    v = rd.section("validation", {"enabled", "frequencies_hz", "amplitude_ft", "periods",
                                "sampled", "duration_s", "seed", "spectrum",
                                "spectrum_factor", "output_rate_hz"})
    vd = ValidationSpec()
    freqs = rd.frequencies(v, "validation", "frequencies_hz", vd.frequencies_hz,
                           nonempty=True)
    spectrum = rd.string(v, "validation", "spectrum", vd.spectrum)
    if spectrum != "iss":
        sp = (path.parent / spectrum).resolve()
        if not sp.is_file():
            rd.fail("validation", "spectrum", f"'iss' or an existing file, {sp} is not one")
        spectrum = str(sp)
    return ValidationSpec(
        enabled=rd.boolean(v, "validation", "enabled", vd.enabled),
        frequencies_hz=freqs,
        amplitude_ft=rd.number(v, "validation", "amplitude_ft", vd.amplitude_ft, positive=True),
        periods=rd.number(v, "validation", "periods", vd.periods, positive=True),
        sampled=rd.boolean(v, "validation", "sampled", vd.sampled),
        duration_s=rd.number(v, "validation", "duration_s", vd.duration_s, positive=True),
        seed=rd.number(v, "validation", "seed", vd.seed, nonneg=True, integer=True),
        spectrum=spectrum,
        spectrum_factor=rd.number(v, "validation", "spectrum_factor", vd.spectrum_factor,
                                  positive=True),
        output_rate_hz=rd.number(v, "validation", "output_rate_hz", vd.output_rate_hz,
                                 positive=True))


def load_design(path) -> DesignSpec:
    """Load and validate a design file.

    Raises
    ------
    DesignFileError
        Naming the file, the table and the key, and what was expected.
    """
    path = Path(path)
    rd = _Reader(path)
    raw, rd.doc = rd.read()
    doc = rd.doc
    top = {"design", "actuators", "sensors", "disturbance", "weights", "limits", "synthesis",
           "validation", "uncertainty", "robustness"}
    for k in doc:
        if k not in top:
            rd.fail(None, k, f"a known table ({', '.join(sorted(top))})")

    d, method, model, stiffness, compare = _design_section(rd, path)
    act = _actuators(rd)
    sens = _sensors(rd)
    dist = _disturbance(rd)
    weights = _weights(rd)
    lim = rd.section("limits", {"rattle_space", "force_limit"})
    rattle = rd.number(lim, "limits", "rattle_space", 0.04, positive=True)
    flim = rd.number(lim, "limits", "force_limit", act.force_limit, positive=True)

    synthesis = _synthesis_table(rd, method, compare)

    val = _validation(rd, path)

    uncertainty = parse_table(rd, rd.section("uncertainty", UNCERTAINTY_KEYS))
    robustness = _robustness(rd)

    return DesignSpec(
        path=path, sha256=hashlib.sha256(raw).hexdigest(),
        name=rd.string(d, "design", "name", path.stem),
        description=rd.string(d, "design", "description", ""), method=method, model=model,
        stiffness=stiffness, umbilicals=rd.boolean(d, "design", "umbilicals", True),
        sample_rate_hz=rd.number(d, "design", "sample_rate_hz", positive=True),
        discretization=rd.string(d, "design", "discretization", "tustin",
                                 choices=("tustin", "zoh")),
        compare=tuple(compare), actuators=act, sensors=sens, disturbance=dist,
        weights=weights, rattle_space=rattle, force_limit=flim, synthesis=synthesis,
        validation=val, uncertainty=uncertainty, robustness=robustness)


def _robustness(rd: _Reader) -> RobustnessSpec:
    """``[robustness]``: the design job's robust-analysis step (defaults:
    :class:`RobustnessSpec`)."""
    t = rd.section("robustness", {"enabled", "vertices", "samples", "mu", "mu_points",
                                  "margin_points", "continuous", "nonlinear"})
    d = RobustnessSpec()
    out = RobustnessSpec(
        enabled=rd.boolean(t, "robustness", "enabled", d.enabled),
        vertices=rd.boolean(t, "robustness", "vertices", d.vertices),
        samples=int(rd.number(t, "robustness", "samples", d.samples, nonneg=True,
                              integer=True)),
        mu=rd.boolean(t, "robustness", "mu", d.mu),
        mu_points=int(rd.number(t, "robustness", "mu_points", d.mu_points, positive=True,
                                integer=True)),
        margin_points=int(rd.number(t, "robustness", "margin_points", d.margin_points,
                                    positive=True, integer=True)),
        continuous=rd.boolean(t, "robustness", "continuous", d.continuous),
        nonlinear=rd.boolean(t, "robustness", "nonlinear", d.nonlinear))
    if out.margin_points < 10:
        rd.fail("robustness", "margin_points", "an integer ≥ 10 (frequencies)")
    if out.mu_points < 2:
        rd.fail("robustness", "mu_points", "an integer ≥ 2 (frequencies)")
    if out.samples > 100000:
        rd.fail("robustness", "samples", "an integer ≤ 100000")
    return out


def design_model(spec: DesignSpec):
    """The model a design is made for: the design's model file, with or without its
    umbilicals and at the design's stiffness (the reference's DCM repairs, which ``info``
    reports, are not repeated here)."""
    import warnings

    from ..model.reader import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = load_model(spec.model)
    if not spec.umbilicals:
        model = model.without_umbilicals()
    if spec.stiffness is not None:
        if isinstance(spec.stiffness, str) and spec.stiffness not in model.variants:
            # the design file's key is what is wrong, not the model file's [variants]
            raise DesignFileError(
                spec.path, "design", "stiffness",
                f"a number or a variant of {model.path.name} "
                f"({', '.join(sorted(model.variants)) or 'none defined'}), "
                f"got {spec.stiffness!r}")
        model = model.with_stiffness(spec.stiffness)
    return model


def design_plant(spec: DesignSpec, linear, model, info: dict | None = None):
    """The design plant of a design file: :func:`aris_ctrl.design.plant.build_design_plant`
    of ``linear`` (the linearized ``model``) with the file's actuators, sensors,
    disturbance levels, weights and digital delay (``delay_samples`` sample periods)."""
    from .plant import build_design_plant

    return build_design_plant(linear, model, spec.actuators, spec.sensors, spec.disturbance,
                              spec.weights, info=info,
                              delay=spec.synthesis["delay_samples"] * spec.sample_time)
