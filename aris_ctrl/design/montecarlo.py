"""Monte-Carlo campaigns of the nonlinear closed loop over a design's uncertainty, on Dask.

A campaign runs ``N`` samples of one design file with its gain file.  Sample ``i`` draws
the parameter vector ``θ_i = UncertaintySet.sample(1, seed, start=i)`` from the design's
``[uncertainty]`` (:mod:`aris_ctrl.design.uncertainty`, scrambled Sobol/Halton), applies it
(:func:`aris_ctrl.design.uncertainty.perturb`: payload, umbilicals, coils, loop delay,
accelerometer scale, operating pose) and runs, on the nonlinear plant with the gain file's
sampled controller:

* **sine dwells** on every axis at the design file's ``frequencies_hz``
  (:class:`aris_ctrl.design.validate.DwellRunner`): the sampled loop at 1 Hz and above, the
  continuous controller the gain file was sampled from below (a sampled dwell at 0.01 Hz
  would be 2·10⁵ samples), each starting in the perturbed linear loop's steady state, offset
  by the operating pose;
* **the broadband run** (:func:`aris_ctrl.design.validate.broadband_run`): ``duration_s`` of the
  ISS-like stator acceleration and sensor noise, whose realisation is seeded by
  ``(seed, i)`` — so sample ``i`` is the same whatever the number of workers, the order of
  completion, a retry or a resume.

Per sample it records (:func:`run_sample`, one row): θ; the dwells' transmissibility (dB) per
frequency and axis; the ISS ⅓-octave band margins of the broadband run (worst over x, y, z
per band, :func:`aris_ctrl.design.requirements.check_requirement`); the largest coil gap and force
and the smallest linkage transmission over all runs with their margins; full-extension events
(runs whose smallest transmission fell below :data:`aris_ctrl.design.validate.TRANSMISSION_LIMIT`);
the status — ``ok``, ``diverged`` (the nonlinear run failed numerically: a failed sample,
never a crash of the campaign) or ``error``; wall time split into worker set-up, model,
integration and metrics.

The engine (:func:`run_campaign`) is ``dask.distributed``: a ``LocalCluster`` (processes,
one thread each, as many workers as cores) by default, or an existing scheduler.  Tasks are
pure functions of (the design bundle, sample index, seed); the bundle is the design file's,
model file's (and tabulated stator series') bytes and the gain file's bytes.  Each worker
process loads the model, the gain file and the continuous controller once
(:data:`_WORKER`), not per sample.  Dask re-runs the samples of a worker that dies.

Storage (``OUT/``): ``manifest.json`` (design, model and gain-file SHA-256, seed,
parameter names, frequencies) and ``samples/sample-NNNNNN.parquet``, one Parquet file per
sample written (whole: temporary file, then rename) as it completes, so an interrupted
campaign keeps every finished sample and ``resume`` runs only the missing ones; results of
another design, model, gain file or seed are refused (:class:`CampaignMismatchError`).
:func:`summarize` and :func:`plot_campaign` turn the records into the report.

Perturbed models and compiled code
----------------------------------
The plant's physical parameters (the flotor's mass and inertia, each umbilical's stiffness
and damping) are inputs of its CasADi Functions (:data:`aris_ctrl.mechanics.plant.PHYSICAL_LAYOUT`),
so every sample runs the design model's plant — loaded from the model cache and compiled
(or its C loaded) once per worker — with the sample's parameters (:func:`plant_for`).

References
----------
M. McKay, R. Beckman, W. Conover, "A comparison of three methods for selecting values of
input variables in the analysis of output from a computer code", Technometrics 21 (1979) —
sampling-based uncertainty propagation; Dask distributed documentation,
https://distributed.dask.org (LocalCluster, Client.submit, as_completed, worker plugins).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import shlex
import shutil
import socket
import sys
import tempfile
import threading
import time
import uuid
import weakref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ArisError
from ..files import atomic_path

__all__ = ["CampaignError", "CampaignMismatchError", "CampaignWarning", "CampaignInputs",
           "CampaignResult", "campaign_inputs", "run_sample", "run_campaign", "read_records",
           "read_manifest", "summarize", "summary_text", "write_summary", "plot_campaign",
           "continuous_from_discrete", "sample_controllers", "plant_for",
           "nominal_linearization", "sample_seed", "record_schema", "rerun_command", "AXES",
           "CONNECT_TIMEOUT_S"]

AXES = ("x", "y", "z", "roll", "pitch", "yaw")
#: How long a client waits for ``--scheduler ADDRESS`` before giving up, s.
CONNECT_TIMEOUT_S = 5.0
#: Manifest format version.
FORMAT = 1
#: Columns that depend on the machine (not on the sample): left out of equality checks.
TIMING_COLUMNS = ("worker", "wall_s", "t_worker_setup_s", "t_model_s", "t_integration_s",
                  "t_metrics_s")


class CampaignError(ArisError):
    """A campaign cannot start or continue (bad arguments, unreachable scheduler):
    exit code 2."""

    exit_code = 2


class CampaignMismatchError(CampaignError):
    """``OUT`` holds results of a different design, model, gain file or seed."""


class CampaignWarning(UserWarning):
    """Something about a campaign's inputs worth knowing (a gain file written from another
    version of the design file, say) that does not stop it."""


# --------------------------------------------------------------------------- inputs
@dataclass(frozen=True)
class CampaignInputs:
    """What travels to the workers: the design bundle and the gain file, as bytes.

    Attributes
    ----------
    files : dict
        Relative path → bytes: the design file, its model file and (if any) its tabulated
        stator series, laid out as on the client (relative to their common folder), so the
        design file's relative references resolve on a worker.
    design_rel : str
        The design file's key in ``files``.
    gains : bytes
        The gain file (``.npz`` or ``.json``).
    gains_suffix : str
    key : str
        SHA-256 over all of it (the worker cache's key).
    design_sha256, model_sha256, model_key, gains_sha256 : str
        Provenance (``model_key``: :func:`aris_ctrl.mechanics.plant_cache.model_key` of the
        design model).
    design_path, gains_path : str
        Where they are on the client (for messages and the re-run command).
    stator_rel, stator_sha256, stator_path : str, optional
        A measured station record (``--stator FILE``) the broadband runs use instead of the
        design's spectrum: its key in ``files``, its SHA-256 and where it is on the client.
    """

    files: dict
    design_rel: str
    gains: bytes
    gains_suffix: str
    key: str
    design_sha256: str
    model_sha256: str
    model_key: str
    gains_sha256: str
    design_path: str
    gains_path: str
    name: str
    stator_rel: str | None = None
    stator_sha256: str | None = None
    stator_path: str | None = None


def _sha(b: bytes) -> str:
    return hashlib.sha256(b).hexdigest()


def default_gains(spec) -> Path:
    """The gain file ``aris-design design`` writes for a design: ``designs/out/NAME.npz``
    beside the design file."""
    return spec.path.parent / "out" / f"{spec.name}.npz"


def campaign_inputs(design, gains=None, stator=None) -> CampaignInputs:
    """Read a design file, its model file and its gain file into :class:`CampaignInputs`.

    Parameters
    ----------
    design : path
        Design file (TOML).
    gains : path, optional
        Gain file; default :func:`default_gains`.
    stator : path, optional
        A station acceleration record for the broadband runs
        (:func:`aris_ctrl.design.stator_record.with_stator_record`).

    Raises
    ------
    DesignFileError
        A bad design file.
    CampaignError
        No readable gain file.
    """
    import warnings

    from ..io.gains import read_gain_file
    from ..mechanics.plant_cache import model_key
    from .spec import design_model, load_design

    spec = load_design(design)
    gains = Path(gains) if gains is not None else default_gains(spec)
    try:
        gbytes = gains.read_bytes()
        _, prov = read_gain_file(gains)
    except (OSError, ValueError, KeyError) as exc:
        raise CampaignError(f"{gains}: not a readable gain file ({exc}); write it with "
                            f"'aris-design design {spec.path}' or pass --gains") from None
    model = design_model(spec)
    if prov.get("design_sha256") not in (None, spec.sha256):
        warnings.warn(f"{gains} was written from another version of {spec.path} (SHA-256 "
                      f"{str(prov['design_sha256'])[:12]}…, the file is {spec.sha256[:12]}…); "
                      "its controller is used as it is", CampaignWarning, stacklevel=2)
    if prov.get("model_sha256") not in (None, model.sha256):
        warnings.warn(f"{gains} was designed on another model file (SHA-256 "
                      f"{str(prov['model_sha256'])[:12]}…)", CampaignWarning, stacklevel=2)
    paths = [spec.path.resolve()]
    if spec.model is not None:
        paths.append(Path(spec.model).resolve())
    if spec.validation.spectrum != "iss":
        paths.append(Path(spec.validation.spectrum).resolve())
    if stator is not None:
        paths.append(Path(stator).resolve())
    root = Path(os.path.commonpath([str(p.parent) for p in paths]))
    files = {str(p.relative_to(root)): p.read_bytes() for p in paths}
    design_rel = str(paths[0].relative_to(root))
    stator_rel = None if stator is None else str(paths[-1].relative_to(root))
    h = hashlib.sha256()
    for k in sorted(files):
        h.update(k.encode() + b"\0" + _sha(files[k]).encode())
    h.update(_sha(gbytes).encode())
    return CampaignInputs(files=files, design_rel=design_rel, gains=gbytes,
                          gains_suffix=gains.suffix, key=h.hexdigest(),
                          design_sha256=spec.sha256, model_sha256=model.sha256,
                          model_key=model_key(model), gains_sha256=_sha(gbytes),
                          design_path=str(spec.path.resolve()), gains_path=str(gains.resolve()),
                          name=spec.name, stator_rel=stator_rel,
                          stator_sha256=None if stator_rel is None else _sha(files[stator_rel]),
                          stator_path=None if stator is None else str(paths[-1]))


# --------------------------------------------------------------------------- controllers
def continuous_from_discrete(Kd, method: str = "tustin"):
    """The continuous controller a sampled one was made from (inverse of
    :func:`aris_ctrl.design.synthesis.discretize`), in the same state coordinates.

    Tustin (``scipy.signal.cont2discrete`` "bilinear"): ``A = (2/h)(A_d − I)(A_d + I)⁻¹``,
    ``B = (I − A h/2) B_d / h``, ``C = C_d (I − A h/2)``, ``D = D_d − C B_d / 2``.
    Zero-order hold: the matrix logarithm of ``[[A_d, B_d], [0, I]]`` is
    ``h [[A, B], [0, 0]]``; ``C``, ``D`` are unchanged.

    Parameters
    ----------
    Kd : control.StateSpace
        Discrete (``dt > 0``).
    method : "tustin" or "zoh"

    Returns
    -------
    control.StateSpace
        Continuous, with ``Kd``'s signal names.

    References
    ----------
    G. Franklin, J. Powell, M. Workman, *Digital Control of Dynamic Systems*, 3rd ed.,
    §6.3 (the bilinear map) and §4.3 (the zero-order-hold equivalent).
    """
    import control as ct
    import scipy.linalg

    h = float(Kd.dt)
    Ad, Bd, Cd, Dd = (np.asarray(M, float) for M in (Kd.A, Kd.B, Kd.C, Kd.D))
    n = Ad.shape[0]
    eye = np.eye(n)
    if method == "tustin":
        A = (2.0 / h) * np.linalg.solve((Ad + eye).T, (Ad - eye).T).T
        ima = eye - 0.5 * h * A
        B = ima @ Bd / h
        C = Cd @ ima
        D = Dd - 0.5 * C @ Bd
    elif method == "zoh":
        m = Bd.shape[1]
        M = np.zeros((n + m, n + m))
        M[:n, :n], M[:n, n:], M[n:, n:] = Ad, Bd, np.eye(m)
        L = np.real(scipy.linalg.logm(M)) / h
        A, B, C, D = L[:n, :n], L[:n, n:], Cd, Dd
    else:
        raise ValueError(f"method must be 'tustin' or 'zoh', got {method!r}")
    return ct.ss(A, B, C, D, inputs=list(Kd.input_labels), outputs=list(Kd.output_labels))


def sample_controllers(Kc, dt: float, method: str, delay_samples: float = 0.0,
                       accelerometer_scale: float = 1.0, n_accel: int = 0):
    """The controller one sample's loop runs: continuous and sampled.

    ``Kc`` with its first ``n_accel`` inputs (the accelerometer heads' axes) scaled by
    ``accelerometer_scale`` (a head reads scale × the true acceleration) and, for a loop
    delay of ``d = delay_samples`` sample periods, each command delayed by ``⌊d⌋``
    first-order Padé all-passes of one period and one of the remaining fraction; then
    sampled by :func:`aris_ctrl.design.synthesis.discretize`.  With Tustin a one-period Padé term
    ``(1 − s h/2)/(1 + s h/2)`` maps exactly to ``z⁻¹``, so an integer delay is exact;
    a fractional one is an all-pass (Thiran-like) approximation.

    Returns
    -------
    (Kc_p, Kd_p) : control.StateSpace
        Continuous (for the dwells' starting states) and sampled (``dt``).
    """
    import control as ct

    from .loop import discretize

    A, B, C, D = (np.array(M, float) for M in (Kc.A, Kc.B, Kc.C, Kc.D))
    B[:, :n_accel] *= accelerometer_scale
    D[:, :n_accel] *= accelerometer_scale
    K = ct.ss(A, B, C, D)
    d = float(delay_samples)
    whole = int(math.floor(d + 1e-9))
    taus = [dt] * whole + ([(d - whole) * dt] if d - whole > 1e-9 else [])
    nu = K.noutputs
    for tau in taus:
        num, den = ct.pade(tau, 1)
        P = ct.ss(ct.tf(num, den))
        K = ct.append(*([P] * nu)) * K
    K = ct.ss(K.A, K.B, K.C, K.D, inputs=list(Kc.input_labels),
              outputs=list(Kc.output_labels), name="sample_controller")
    return K, discretize(K, dt, method)


# --------------------------------------------------------------------------- worker side
def plant_for(model, nominal_plant, nominal_key: str):
    """The nonlinear plant for a (perturbed) model and its run-time parameters.

    Returns ``(plant, k, c, compiled)``: when ``model`` derives the same equations as the
    nominal one (:func:`aris_ctrl.mechanics.plant_cache.model_key`, which the flotor's mass
    data and the umbilicals' stiffness and damping do not enter — every member of an
    uncertainty set), ``nominal_plant`` with ``model``'s physical parameters
    (:meth:`~aris_ctrl.mechanics.plant.ArisPlant.with_physical`: the same Functions and
    compiled code); else a new ``build_plant`` (not stored in the model cache).  ``k``, ``c``
    are the joint stiffness and damping (6n each, the Functions' run-time inputs);
    ``compiled`` says whether the sampled loop may use compiled C — always for the nominal
    plant, for a new one only when its C is already in the cache (else a ~40 s compile per
    sample).
    """
    from ..mechanics.plant import build_plant, physical_vector
    from ..mechanics.plant_cache import model_key
    from ..numerics.codegen import compiler, library_path

    k = np.concatenate([lk.stiffness for lk in model.linkages])
    c = np.concatenate([lk.damping for lk in model.linkages])
    if model_key(model) == nominal_key:
        return nominal_plant.with_physical(physical_vector(model)), k, c, True
    plant = build_plant(model)
    compiled = False
    if compiler() is not None:
        libs = [library_path(getattr(plant, n), jacobian=False)
                for n in ("rhs", "inverse", "outputs")]
        compiled = all(p is not None and p.exists() for p in libs)
    return plant, k, c, compiled


class _WorkerContext:
    """What a worker loads once per campaign: the design, the model and its plant, the
    uncertainty set, the gain file's controller and the continuous one it came from."""

    def __init__(self, inputs: CampaignInputs):
        import warnings

        from ..analysis.compiled import compiled_plant
        from ..io.gains import read_gain_file
        from ..mechanics.plant_cache import load_or_build, model_key
        from .spec import design_model, load_design
        from .uncertainty import UncertaintySet

        t0 = time.perf_counter()
        self.root = Path(tempfile.mkdtemp(prefix="aris-mc-"))
        weakref.finalize(self, shutil.rmtree, str(self.root), True)
        for rel, data in inputs.files.items():
            p = self.root / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(data)
        gpath = self.root / f"gains{inputs.gains_suffix}"
        gpath.write_bytes(inputs.gains)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.spec = load_design(self.root / inputs.design_rel)
            if inputs.stator_rel is not None:  # --stator: the broadband run on the record
                from .stator_record import with_stator_record

                self.spec = with_stator_record(self.spec, self.root / inputs.stator_rel)
            self.model = design_model(self.spec)
        self.key = model_key(self.model)
        self.plant = load_or_build(self.model)
        self.uset = UncertaintySet.from_spec(self.spec, self.model)
        compiled_plant(self.plant)  # every sample runs it: its C compiled/loaded once
        self.Kd, _ = read_gain_file(gpath)
        self.Kc = continuous_from_discrete(self.Kd, self.spec.discretization)
        self.setup_s = time.perf_counter() - t0
        self.used = False
        self._linear = {}

    def linear(self, plant, k, c):
        """The linearization at home of ``plant`` with joint stiffness ``k`` and damping
        ``c``.  The nominal plant's (its physical parameters too) is kept in memory and on
        disk beside the model cache (:func:`nominal_linearization`), so a worker process pays
        it once per machine and a sample that perturbs no model data reuses it; another
        member's is one evaluation of the nominal plant's symbolic Jacobian (built once)."""
        from ..analysis.linearize import linearize

        phys = plant.default_parameters()[4]
        if (plant.rhs is not self.plant.rhs
                or not np.array_equal(phys, self.plant.default_parameters()[4])):
            return linearize(plant, stiffness=k, damping=c, dist_point=(0.0, 0.0, 0.0))
        key = (k.tobytes(), c.tobytes())
        if key not in self._linear:
            self._linear[key] = nominal_linearization(plant, self.key, k, c)
        return self._linear[key]


def nominal_linearization(plant, key: str, k, c):
    """:func:`aris_ctrl.analysis.linearize.linearize` at home (``dist_point`` at the mass centre)
    of a plant whose :func:`aris_ctrl.mechanics.plant_cache.model_key` is ``key`` (at its
    default physical parameters, which enter the file's name with ``k`` and ``c``), stored as
    ``$ARIS_CTRL_CACHE/linear/SHA.npz`` (matrices and signal names, written whole) and
    loaded from there when present."""
    import control as ct

    from .. import __version__
    from ..analysis.linearize import linearize
    from ..numerics.cache import cache_dir

    k, c = np.asarray(k, float), np.asarray(c, float)
    phys = np.asarray(plant.default_parameters()[4], float)
    h = hashlib.sha256(f"{key}|{__version__}|".encode() + k.tobytes() + c.tobytes()
                       + phys.tobytes())
    path = cache_dir() / "linear" / f"{h.hexdigest()[:32]}.npz"
    try:
        with np.load(path, allow_pickle=False) as z:
            return ct.ss(z["A"], z["B"], z["C"], z["D"], states=z["states"].tolist(),
                         inputs=z["inputs"].tolist(), outputs=z["outputs"].tolist(),
                         name=str(z["name"]))
    except (OSError, KeyError, ValueError):
        pass
    G = linearize(plant, stiffness=k, damping=c, dist_point=(0.0, 0.0, 0.0))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            np.savez(tmp, A=G.A, B=G.B, C=G.C, D=G.D, states=np.array(G.state_labels),
                     inputs=np.array(G.input_labels), outputs=np.array(G.output_labels),
                     name=np.array(G.name))
    except OSError:  # a read-only cache is not an error
        pass
    return G


_WORKER: dict = {}
_WORKER_LOCK = threading.Lock()


def _context(inputs: CampaignInputs) -> tuple[_WorkerContext, float]:
    """This process's context for ``inputs`` (built on first use) and the set-up time
    this call paid (0 after the first)."""
    with _WORKER_LOCK:
        ctx = _WORKER.get(inputs.key)
        if ctx is None:
            _WORKER.clear()  # one campaign at a time per worker: free the previous one
            ctx = _WORKER[inputs.key] = _WorkerContext(inputs)
        paid = 0.0 if ctx.used else ctx.setup_s
        ctx.used = True
        return ctx, paid


def sample_seed(seed: int, index: int) -> int:
    """The noise and disturbance seed of sample ``index`` (``numpy.random.SeedSequence``
    of ``(seed, index)``)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0] % 2 ** 31)


def dwell_loops(spec) -> list[str]:
    """Per dwell frequency: ``"sampled"`` (≥ 1 Hz and ``[validation] sampled``) or
    ``"continuous"``."""
    v = spec.validation
    return ["sampled" if v.sampled and f >= 1.0 else "continuous" for f in v.frequencies_hz]


def _t_column(f: float, axis: str) -> str:
    return f"T_db_{f:g}Hz_{axis}"


def record_schema(names, freqs):
    """The pyarrow schema every sample file of a campaign shares."""
    import pyarrow as pa

    f64, i64 = pa.float64(), pa.int64()
    cols = [("index", i64), ("seed", i64), ("status", pa.string()), ("error", pa.string()),
            ("worker", pa.string()), ("wall_s", f64), ("t_worker_setup_s", f64),
            ("t_model_s", f64), ("t_integration_s", f64), ("t_metrics_s", f64),
            ("compiled", pa.bool_())]
    cols += [(f"p_{n}", f64) for n in names]
    cols += [(_t_column(f, a), f64) for f in freqs for a in AXES]
    cols += [("worst_band_margin_db", f64), ("iss_met", pa.bool_()),
             ("band_centres_hz", pa.list_(f64)), ("band_margin_db", pa.list_(f64)),
             ("max_gap_ft", f64), ("rattle_margin", f64), ("max_force_lbf", f64),
             ("force_margin", f64), ("min_transmission", f64), ("full_extension", pa.bool_()),
             ("full_extension_events", i64), ("broadband_s", f64)]
    return pa.schema(cols)


def _empty_record(ctx: _WorkerContext, index: int, seed: int, theta) -> dict:
    freqs = ctx.spec.validation.frequencies_hz
    rec = {"index": int(index), "seed": int(seed), "status": "ok", "error": "",
           "worker": f"{socket.gethostname()}:{os.getpid()}", "compiled": False}
    rec.update({f"p_{n}": float(v) for n, v in zip(ctx.uset.names, theta, strict=True)})
    rec.update({_t_column(f, a): math.nan for f in freqs for a in AXES})
    rec.update({"worst_band_margin_db": math.nan, "iss_met": False, "band_centres_hz": [],
                "band_margin_db": [], "max_gap_ft": math.nan, "rattle_margin": math.nan,
                "max_force_lbf": math.nan, "force_margin": math.nan,
                "min_transmission": math.nan, "full_extension": False,
                "full_extension_events": 0, "broadband_s": math.nan,
                "t_model_s": 0.0, "t_integration_s": 0.0, "t_metrics_s": 0.0})
    return rec


def run_sample(inputs: CampaignInputs, index: int, seed: int) -> dict:
    """Run sample ``index`` of a campaign (the Dask task; also called serially).

    Never raises for a sample that fails: a numerical failure of a nonlinear run gives
    ``status = "diverged"``, any other exception ``"error"``, with the message in ``error``.

    Returns
    -------
    dict
        One record (the columns of :func:`record_schema`).
    """
    t0 = time.perf_counter()
    ctx, setup = _context(inputs)
    theta = ctx.uset.sample(1, seed, start=index)[0]
    rec = _empty_record(ctx, index, seed, theta)
    rec["t_worker_setup_s"] = setup
    stage = ["model"]
    try:
        _simulate_sample(ctx, rec, theta, sample_seed(seed, index), stage)
    except (ArisError, RuntimeError, FloatingPointError, np.linalg.LinAlgError) as exc:
        rec["status"], rec["error"] = "diverged", f"{stage[0]}: {_one_line(exc)}"
    except Exception as exc:  # a failed sample is a record, never a crashed campaign
        rec["status"] = "error"
        rec["error"] = f"{stage[0]}: {type(exc).__name__}: {_one_line(exc)}"
    rec["wall_s"] = time.perf_counter() - t0
    return rec


def _one_line(exc: BaseException) -> str:
    lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()]
    return (lines[-1] if lines else type(exc).__name__)[:500]


def _simulate_sample(ctx: _WorkerContext, rec: dict, theta, noise_seed: int,
                     stage: list) -> None:
    from .requirements import check_requirement
    from .spec import design_plant
    from .uncertainty import perturb
    from .validate import DwellRunner, broadband_run, dwell_amplitude

    spec, v = ctx.spec, ctx.spec.validation
    t0 = time.perf_counter()
    pp = perturb(spec, ctx.model, theta, ctx.uset)
    plant, k, c, compiled = plant_for(pp.model, ctx.plant, ctx.key)
    rec["compiled"] = bool(compiled)
    G = ctx.linear(plant, k, c)
    dp = design_plant(dataclasses.replace(spec, actuators=pp.actuators), G, pp.model)
    n_accel = 3 * len(dp.sensors.accelerometer_noise)
    Kc, Kd = sample_controllers(ctx.Kc, spec.sample_time, spec.discretization,
                                pp.delay_samples, pp.accelerometer_scale, n_accel)
    t1 = time.perf_counter()
    rec["t_model_s"] = t1 - t0
    runs = []
    loops = dwell_loops(spec)
    runners = {}
    try:  # the integration time is recorded for a diverged sample too
        for f, loop in zip(v.frequencies_hz, loops, strict=True):
            if loop not in runners:
                runners[loop] = (
                    DwellRunner(plant, dp, Kd, Kc=Kc, periods=max(4.0, v.periods),
                                stiffness=k, damping=c, compiled=compiled)
                    if loop == "sampled"
                    else DwellRunner(plant, dp, Kc, periods=max(2.0, v.periods),
                                     stiffness=k, damping=c))
            for a, ax in enumerate(AXES):
                stage[0] = f"{loop} dwell {f:g} Hz {ax}"
                T, run = runners[loop](f, a, dwell_amplitude(f, a, v.amplitude_ft),
                                       offset=pp.pose)
                rec[_t_column(f, ax)] = 20.0 * math.log10(abs(T))
                runs.append(run)
        stage[0] = "broadband run"
        bb = broadband_run(plant, dp, Kd, dataclasses.replace(v, seed=noise_seed),
                           stiffness=k, damping=c, compiled=compiled)
        runs.append(bb)
    finally:
        t2 = time.perf_counter()
        rec["t_integration_s"] = t2 - t1
    stage[0] = "metrics"
    req = check_requirement(bb.t, bb.flotor_acc)
    band = req.margin_db.min(axis=1)
    ms = [r.margins(spec.rattle_space, spec.force_limit) for r in runs]
    rec.update({"worst_band_margin_db": float(band.min()), "iss_met": bool(req.passed),
                "band_centres_hz": req.bands[:, 0].tolist(), "band_margin_db": band.tolist(),
                "max_gap_ft": max(m["max_gap_ft"] for m in ms),
                "rattle_margin": min(m["rattle_margin"] for m in ms),
                "max_force_lbf": max(m["max_force_lbf"] for m in ms),
                "force_margin": min(m["force_margin"] for m in ms),
                "min_transmission": min(m["min_transmission"] for m in ms),
                "full_extension_events": sum(bool(m["full_extension"]) for m in ms),
                "broadband_s": float(bb.t[-1] - bb.t[0])})
    rec["full_extension"] = rec["full_extension_events"] > 0
    rec["t_metrics_s"] = time.perf_counter() - t2


# --------------------------------------------------------------------------- storage
def _sample_path(out: Path, index: int) -> Path:
    return out / "samples" / f"sample-{index:06d}.parquet"


def read_manifest(out) -> dict | None:
    """``OUT/manifest.json``, or None when there is none."""
    p = Path(out) / "manifest.json"
    if not p.exists():
        return None
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise CampaignError(f"{p}: not a readable campaign manifest ({exc})") from None


def _write_whole(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def _manifest(inputs: CampaignInputs, spec, uset, seed: int, samples: int) -> dict:
    from .. import __version__

    return {"format": FORMAT, "design": inputs.name, "design_file": inputs.design_path,
            "design_sha256": inputs.design_sha256, "model_sha256": inputs.model_sha256,
            "model_key": inputs.model_key, "gains_file": inputs.gains_path,
            "gains_sha256": inputs.gains_sha256, "seed": int(seed), "samples": int(samples),
            "uncertainty": uset.to_dict(), "parameters": list(uset.names),
            "frequencies_hz": list(spec.validation.frequencies_hz),
            "dwell_loops": dwell_loops(spec), "axes": list(AXES),
            "stator_file": inputs.stator_path, "stator_sha256": inputs.stator_sha256,
            "duration_s": spec.validation.duration_s, "rattle_space_ft": spec.rattle_space,
            "force_limit_lbf": spec.force_limit, "aris_ctrl": __version__,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


_IDENTITY = ("design_sha256", "model_sha256", "model_key", "gains_sha256", "seed",
             "stator_sha256")


def _check_manifest(out: Path, old: dict, new: dict) -> None:
    diff = [k for k in _IDENTITY if old.get(k) != new.get(k)]
    if old.get("format") != FORMAT:
        diff.insert(0, "format")
    if diff:
        what = "; ".join(f"{k} {str(old.get(k))[:16]} there, {str(new.get(k))[:16]} now"
                         for k in diff)
        raise CampaignMismatchError(
            f"{out} holds results of a different campaign ({what}); refusing to mix them: "
            "use another --out, or the same design, model, gain file and seed")


def _done(out: Path) -> set[int]:
    """Indices with a complete sample file (stale temporary files removed)."""
    d = out / "samples"
    if not d.exists():
        return set()
    done = set()
    for p in d.iterdir():
        if p.name.startswith("."):
            p.unlink(missing_ok=True)  # a write interrupted before its rename
        elif p.name.startswith("sample-") and p.suffix == ".parquet":
            try:
                done.add(int(p.stem.split("-")[1]))
            except ValueError:
                continue
    return done


def _write_record(out: Path, rec: dict, schema) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist([rec], schema=schema)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    path = _sample_path(out, rec["index"])
    _write_whole(path, sink.getvalue().to_pybytes())
    return path


def read_records(out):
    """Every finished sample of a campaign as one ``pyarrow.Table`` sorted by index
    (``.to_pandas()`` for a DataFrame)."""
    import pyarrow.compute as pc
    import pyarrow.dataset as ds

    d = Path(out) / "samples"
    if not d.exists() or not any(d.glob("sample-*.parquet")):
        raise CampaignError(f"{out}: no finished samples")
    t = ds.dataset(str(d), format="parquet").to_table()
    return t.take(pc.sort_indices(t, [("index", "ascending")]))


# --------------------------------------------------------------------------- the engine
@dataclass
class CampaignResult:
    """What :func:`run_campaign` did."""

    out: Path | None
    manifest: dict
    ran: list = field(default_factory=list)  # indices run now
    skipped: list = field(default_factory=list)  # already on disk (resume)
    failed: list = field(default_factory=list)  # indices whose record is not ok
    lost: dict = field(default_factory=dict)  # index → why no record (e.g. KilledWorker)
    records: list = field(default_factory=list)  # the records run now
    interrupted: bool = False
    wall_s: float = 0.0
    engine: str = ""


class _Progress:
    """Completed samples with the failure count: a tqdm bar on a terminal, plain lines
    otherwise."""

    def __init__(self, total: int, enabled: bool, stream=None):
        self.stream = stream or sys.stderr
        self.total, self.n, self.failed, self.bar = total, 0, 0, None
        self.enabled = enabled
        if enabled and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=total, file=self.stream, unit="sample", desc="montecarlo",
                            dynamic_ncols=True)
            self.bar.set_postfix(failed=0)

    def update(self, index: int, ok: bool, note: str = "") -> None:
        self.n += 1
        self.failed += 0 if ok else 1
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.set_postfix(failed=self.failed)
            self.bar.update(1)
        else:
            print(f"montecarlo: {self.n}/{self.total} done, {self.failed} failed (sample "
                  f"{index}{': ' + note if note else ''})", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _pin_blas() -> None:
    """One BLAS/OpenMP thread in this process (workers: before numpy's first use where
    possible — the nanny's environment — and again here)."""
    for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[v] = "1"


def _client(workers: int | None, scheduler: str | None, timeout: float):
    """(client, cluster or None, engine description)."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise CampaignError(f"cannot reach the Dask scheduler at {scheduler!r} within "
                                f"{timeout:g} s ({_one_line(exc)}); start one with 'dask "
                                "scheduler' and 'dask worker ADDRESS' (see the README)"
                                ) from None
        return client, None, f"scheduler {scheduler}"
    n = workers or os.cpu_count() or 1
    _pin_blas()
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR)
    return Client(cluster), cluster, f"LocalCluster of {n} worker(s)"


def _register_blas_pin(client) -> None:
    from distributed.diagnostics.plugin import WorkerPlugin

    class PinBLAS(WorkerPlugin):
        name = "aris-ctrl-pin-blas"

        def setup(self, worker):
            _pin_blas()

    client.register_plugin(PinBLAS(), name="aris-ctrl-pin-blas")


def run_campaign(design, samples: int | None = None, out=None, *, seed: int = 1, gains=None,
                 workers: int | None = None, scheduler: str | None = None,
                 resume: bool = False, serial: bool = False, only=None, progress: bool = True,
                 connect_timeout: float = CONNECT_TIMEOUT_S, stator=None) -> CampaignResult:
    """Run (or resume) a Monte-Carlo campaign.

    Parameters
    ----------
    design : path
        Design file.
    samples : int
        N: samples ``0 … N − 1`` (not needed with ``only``).
    out : path, optional
        Results folder (``manifest.json``, ``samples/``); None: nothing is written (only
        with ``only``).
    seed : int
        The campaign's seed (parameter sequence, noise and disturbance).
    gains : path, optional
        Gain file (default ``designs/out/NAME.npz`` beside the design file).
    workers : int, optional
        LocalCluster size (default: the number of cores).
    scheduler : str, optional
        ``tcp://HOST:PORT`` of an existing Dask scheduler.
    resume : bool
        Continue the campaign in ``out``: run only the samples without a file.
    serial : bool
        Run in this process, without Dask (the reference the distributed run must equal).
    only : sequence of int, optional
        Run just these sample indices, in this process (a failed sample, alone).
    progress : bool
        Show progress on stderr.
    stator : path, optional
        A measured station acceleration record: every broadband run uses it (over its whole
        length) instead of the design's spectrum, and the ⅓-octave check runs on that.

    Returns
    -------
    CampaignResult
        ``interrupted`` is true after Ctrl-C or SIGTERM (finished samples are on disk).

    Raises
    ------
    CampaignError
        Bad arguments, an unreachable scheduler, or (:class:`CampaignMismatchError`)
        ``out`` holding another campaign's results.
    """
    from .spec import load_design
    from .uncertainty import UncertaintySet

    t_start = time.perf_counter()
    from .stator_record import with_stator_record

    inputs = campaign_inputs(design, gains, stator)
    spec = with_stator_record(load_design(design), stator)
    uset = UncertaintySet.from_spec(spec)
    if only is not None:
        todo = sorted({int(i) for i in only})
        if any(i < 0 for i in todo):
            raise CampaignError(f"sample indices must be ≥ 0, got {todo}")
        serial = True
        samples = max(samples or 0, max(todo) + 1)
    elif samples is None or samples < 1:
        raise CampaignError(f"--samples must be a positive integer, got {samples}")
    out = Path(out) if out is not None else None
    manifest = _manifest(inputs, spec, uset, seed, samples)
    done = set()
    if out is not None:
        old = read_manifest(out)
        done = _done(out)
        if old is not None:
            _check_manifest(out, old, manifest)
            if done and not resume and only is None:
                raise CampaignError(f"{out} already holds {len(done)} samples of this "
                                    "campaign: use --resume to continue it, or another --out")
            manifest["samples"] = max(int(old.get("samples", 0)), samples)
            manifest["created"] = old.get("created", manifest["created"])
        elif done:
            raise CampaignError(f"{out}/samples exists without a manifest: not a campaign "
                                "folder this toolbox wrote")
        (out / "samples").mkdir(parents=True, exist_ok=True)
        _write_whole(out / "manifest.json", json.dumps(manifest, indent=1).encode())
    if only is None:
        todo = [i for i in range(samples) if i not in done]
    res = CampaignResult(out=out, manifest=manifest,
                         skipped=sorted(done & set(range(samples))) if only is None else [])
    schema = record_schema(uset.names, spec.validation.frequencies_hz)
    bar = _Progress(len(todo), progress)

    def finish(rec):
        if out is not None:
            _write_record(out, rec, schema)
        res.ran.append(rec["index"])
        res.records.append(rec)
        ok = rec["status"] == "ok"
        if not ok:
            res.failed.append(rec["index"])
        bar.update(rec["index"], ok, "" if ok else f"{rec['status']}: {rec['error'][:80]}")

    try:
        if serial or not todo:
            res.engine = "serial (this process)"
            for i in todo:
                finish(run_sample(inputs, i, seed))
        else:
            _distributed(res, inputs, todo, seed, workers, scheduler, connect_timeout,
                         finish, bar)
    except KeyboardInterrupt:
        res.interrupted = True
    finally:
        bar.close()
    res.wall_s = time.perf_counter() - t_start
    return res


def _distributed(res, inputs, todo, seed, workers, scheduler, timeout, finish, bar) -> None:
    from distributed import as_completed

    client, cluster, res.engine = _client(workers, scheduler, timeout)
    futures = {}
    try:
        _register_blas_pin(client)
        token = uuid.uuid4().hex[:8]
        for i in todo:
            f = client.submit(run_sample, inputs, i, seed, key=f"aris-mc-{token}-{i:06d}",
                              pure=False, retries=1)
            futures[f.key] = (f, i)
        for fut in as_completed([f for f, _ in futures.values()]):
            i = futures[fut.key][1]
            try:
                rec = fut.result()
            except Exception as exc:  # KilledWorker (a sample that kills every worker), …
                res.lost[i] = f"{type(exc).__name__}: {_one_line(exc)}"
                bar.update(i, False, f"lost ({res.lost[i][:80]}): --resume re-runs it")
                continue
            finish(rec)
    finally:
        for f, _ in futures.values():
            if not f.done():
                f.cancel()
        try:
            client.close(timeout=10)
        finally:
            if cluster is not None:
                cluster.close(timeout=10)


# --------------------------------------------------------------------------- summary
def rerun_command(manifest: dict, index: int) -> str:
    """The one command that re-runs sample ``index`` alone."""
    return " ".join(["aris-design", "montecarlo", shlex.quote(manifest["design_file"]),
                     "--gains", shlex.quote(manifest["gains_file"]),
                     "--seed", str(manifest["seed"]), "--only", str(index)]
                    + (["--stator", shlex.quote(manifest["stator_file"])]
                       if manifest.get("stator_file") else []))


def _metrics(manifest: dict) -> list[dict]:
    """The summarized metrics: column, label, unit, which end is worse, requirement."""
    from ..conventions import TARGETS_DB, TRANSMISSION_LIMIT

    rs, fl = manifest["rattle_space_ft"], manifest["force_limit_lbf"]
    m = [{"col": "worst_band_margin_db", "label": "ISS band margin (worst band)", "unit": "dB",
          "worse": "min", "limit": 0.0, "text": "≥ 0 dB"},
         {"col": "max_gap_ft", "label": "largest coil gap", "unit": "ft", "worse": "max",
          "limit": rs, "text": f"≤ {rs:g} ft"},
         {"col": "max_force_lbf", "label": "largest coil force", "unit": "lbf", "worse": "max",
          "limit": fl, "text": f"≤ {fl:g} lbf"},
         {"col": "min_transmission", "label": "smallest linkage transmission", "unit": "",
          "worse": "min", "limit": TRANSMISSION_LIMIT, "text": f"≥ {TRANSMISSION_LIMIT:g}"}]
    for f in manifest["frequencies_hz"]:
        for a in AXES:
            lim = TARGETS_DB.get(f)
            m.append({"col": _t_column(f, a), "label": f"transmissibility {a} at {f:g} Hz",
                      "unit": "dB", "worse": "max", "limit": lim,
                      "text": "" if lim is None else f"≤ {lim:g} dB"})
    m.append({"col": "wall_s", "label": "wall time per sample", "unit": "s", "worse": "max",
              "limit": None, "text": ""})
    return m


def _meets(m: dict, v: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        ok = v >= m["limit"] if m["worse"] == "min" else v <= m["limit"]
    return ok & np.isfinite(v)


def summarize(table, manifest: dict) -> dict:
    """Per metric over the campaign's samples: the worst case, the 5/50/95 % percentiles
    (of the samples that finished) and the fraction of *all* samples meeting the
    requirement (a failed sample meets none); and every failed sample — diverged, errored,
    or missing a requirement — with its parameter vector and the command that re-runs it.

    Parameters
    ----------
    table : pyarrow.Table
        :func:`read_records`.
    manifest : dict
        :func:`read_manifest`.
    """
    cols = table.column_names
    status = np.array(table.column("status").to_pylist())
    ok = status == "ok"
    n = len(status)
    rows, misses = [], {i: [] for i in range(n)}
    for m in _metrics(manifest):
        if m["col"] not in cols:
            continue
        v = np.array(table.column(m["col"]).to_pylist(), float)
        fin = v[ok & np.isfinite(v)]
        row = {"metric": m["col"], "label": m["label"], "unit": m["unit"],
               "requirement": m["text"], "n": int(fin.size)}
        if fin.size:
            p5, p50, p95 = np.percentile(fin, [5, 50, 95])
            row.update({"worst": float(fin.min() if m["worse"] == "min" else fin.max()),
                        "p5": float(p5), "p50": float(p50), "p95": float(p95)})
        else:
            row.update({"worst": None, "p5": None, "p50": None, "p95": None})
        if m["limit"] is not None:
            meet = _meets(m, v) & ok
            row["fraction_met"] = float(meet.mean()) if n else None
            for j in np.flatnonzero(ok & ~meet):
                misses[j].append(f"{m['label']} {v[j]:.4g} {m['unit']} (needs {m['text']})")
        else:
            row["fraction_met"] = None
        rows.append(row)
    idx = table.column("index").to_pylist()
    errs = table.column("error").to_pylist()
    pnames = [c for c in cols if c.startswith("p_")]
    P = {c: table.column(c).to_pylist() for c in pnames}
    failed = []
    for j in range(n):
        why = [f"{status[j]}: {errs[j]}"] if not ok[j] else misses[j]
        if why:
            failed.append({"index": int(idx[j]), "status": str(status[j]), "why": why,
                           "parameters": {c[2:]: P[c][j] for c in pnames},
                           "command": rerun_command(manifest, int(idx[j]))})
    fe = np.array(table.column("full_extension_events").to_pylist(), int)
    return {"design": manifest["design"], "seed": manifest["seed"], "samples": n,
            "requested": manifest["samples"], "ok": int(ok.sum()),
            "diverged": int((status == "diverged").sum()),
            "errors": int((status == "error").sum()),
            "full_extension_samples": int((fe > 0).sum()),
            "all_requirements_met": int(n - len(failed)), "metrics": rows, "failed": failed,
            "missing": sorted(set(range(manifest["samples"])) - set(idx))}


def _fmt(v, unit=""):
    if v is None:
        return "—"
    return f"{v:.4g}" + (f" {unit}" if unit else "")


def summary_text(s: dict, max_failed: int | None = None) -> str:
    """The summary as Markdown (the terminal shows the same text)."""
    lines = [f"# Monte-Carlo campaign: {s['design']} (seed {s['seed']})", "",
             f"{s['samples']} of {s['requested']} samples finished: {s['ok']} ran through, "
             f"{s['diverged']} diverged, {s['errors']} errored; {s['full_extension_samples']} "
             f"with a full-extension event; {s['all_requirements_met']} met every requirement."]
    if s["missing"]:
        lines.append(f"Missing samples (not run yet: --resume): {len(s['missing'])}.")
    lines += ["", "| metric | worst | 5 % | 50 % | 95 % | requirement | met |",
              "|---|---:|---:|---:|---:|---|---:|"]
    for r in s["metrics"]:
        met = "—" if r["fraction_met"] is None else f"{100 * r['fraction_met']:.1f} %"
        lines.append(f"| {r['label']} | {_fmt(r['worst'], r['unit'])} | {_fmt(r['p5'])} | "
                     f"{_fmt(r['p50'])} | {_fmt(r['p95'])} | {r['requirement'] or '—'} | "
                     f"{met} |")
    fl = s["failed"]
    lines += ["", f"## Failed samples ({len(fl)})", ""]
    shown = fl if max_failed is None else fl[:max_failed]
    for f in shown:
        par = ", ".join(f"{k} = {v:.4g}" for k, v in f["parameters"].items())
        lines += [f"- sample {f['index']} ({f['status']}): " + "; ".join(f["why"]),
                  f"  - θ: {par}", f"  - re-run: `{f['command']}`"]
    if len(shown) < len(fl):
        lines.append(f"- … {len(fl) - len(shown)} more in summary.md")
    if not fl:
        lines.append("none")
    return "\n".join(lines) + "\n"


def write_summary(out, plots: bool = True) -> dict:
    """Write ``OUT/summary.md``, ``OUT/summary.json`` and (``plots``) ``OUT/plots/*.png``;
    return the summary."""
    out = Path(out)
    manifest = read_manifest(out)
    if manifest is None:
        raise CampaignError(f"{out}: no campaign manifest")
    table = read_records(out)
    s = summarize(table, manifest)
    if plots:
        s["plots"] = [str(p) for p in plot_campaign(table, manifest, out / "plots")]
    _write_whole(out / "summary.json", json.dumps(s, indent=1, default=str).encode())
    _write_whole(out / "summary.md", summary_text(s).encode())
    return s


def plot_campaign(table, manifest: dict, folder) -> list[Path]:
    """Histograms of the key margins, the transmissibility envelope over the samples, and
    the worst ISS band margin against each uncertain parameter that varies (failures in
    red; a diverged sample, which has no margin, as a dotted red line at its value)."""
    import matplotlib.pyplot as plt

    from ..conventions import TARGETS_DB

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    status = np.array(table.column("status").to_pylist())
    ok = status == "ok"
    s = summarize(table, manifest)
    bad = np.isin(np.array(table.column("index").to_pylist()), [f["index"] for f in s["failed"]])
    paths = []

    def col(c):
        return np.array(table.column(c).to_pylist(), float)

    keys = [m for m in _metrics(manifest) if m["col"] in ("worst_band_margin_db",
                                                           "max_gap_ft", "max_force_lbf",
                                                           "min_transmission")]
    fig, axs = plt.subplots(2, 2, figsize=(9, 6.5))
    for ax, m in zip(axs.ravel(), keys, strict=True):
        v = col(m["col"])[ok]
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=max(5, min(30, v.size // 2)), color="C0", alpha=0.8)
        ax.axvline(m["limit"], color="r", lw=1.5, label=f"requirement {m['text']}")
        ax.set_xlabel(f"{m['label']}" + (f", {m['unit']}" if m["unit"] else ""))
        ax.set_ylabel("samples")
        ax.legend(fontsize=7)
    fig.suptitle(f"{manifest['design']}: {len(status)} samples, {int((~ok).sum())} failed runs")
    fig.tight_layout()
    paths.append(folder / "margins_histograms.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    freqs = manifest["frequencies_hz"]
    fig, axs = plt.subplots(2, 3, figsize=(11, 6), sharex=True)
    for a, (ax, name) in enumerate(zip(axs.ravel(), AXES, strict=True)):
        T = np.array([col(_t_column(f, name)) for f in freqs]).T[ok]  # (samples, nf)
        if T.size:
            lo, med, hi = (np.nanmin(T, axis=0), np.nanmedian(T, axis=0),
                           np.nanmax(T, axis=0))
            ax.fill_between(freqs, lo, hi, color="C0", alpha=0.3, label="min–max")
            ax.semilogx(freqs, med, "o-", color="C0", ms=3, label="median")
            for row in T[bad[ok]]:
                ax.semilogx(freqs, row, "-", color="r", lw=0.6, alpha=0.6)
        tf = [f for f in TARGETS_DB if f in freqs]
        ax.semilogx(tf, [TARGETS_DB[f] for f in tf], "kv", label="target")
        ax.set_title(name)
        ax.grid(True, which="both", alpha=0.3)
        if a % 3 == 0:
            ax.set_ylabel("transmissibility, dB")
        if a >= 3:
            ax.set_xlabel("frequency, Hz")
    axs[0, 0].legend(fontsize=7)
    fig.suptitle("nonlinear transmissibility over the samples (failed samples in red)")
    fig.tight_layout()
    paths.append(folder / "transmissibility_envelope.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    pnames = [c for c in table.column_names if c.startswith("p_")]
    pnames = [c for c in pnames if np.ptp(col(c)) > 0] or pnames  # fixed ones: no plot
    y = col("worst_band_margin_db")
    nc = min(4, max(1, len(pnames)))
    nr = max(1, math.ceil(len(pnames) / nc))
    fig, axs = plt.subplots(nr, nc, figsize=(3.2 * nc, 2.6 * nr), squeeze=False)
    for ax in axs.ravel()[len(pnames):]:
        ax.axis("off")
    for ax, c in zip(axs.ravel(), pnames, strict=False):
        x = col(c)
        ax.plot(x[~bad], y[~bad], "o", ms=3, color="C0")
        ax.plot(x[bad & ok], y[bad & ok], "o", ms=4, color="r")
        for xv in x[~ok]:  # diverged: no margin, a red tick at the bottom
            ax.axvline(xv, color="r", lw=0.8, ls=":")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel(c[2:], fontsize=8)
        ax.tick_params(labelsize=7)
    axs[0, 0].set_ylabel("worst ISS band margin, dB", fontsize=8)
    fig.suptitle("worst band margin vs each uncertain parameter (red: failed samples)")
    fig.tight_layout()
    paths.append(folder / "worst_margin_vs_parameters.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
