"""The design plant: the linear ARIS model with sensors, actuators, disturbances and weights.

What it holds
-------------
* **Plant** — :func:`aris_ctrl.analysis.linearize.linearize` of the nonlinear model at home (the
  umbilicals are in it), with the direct disturbance applied at the flotor's mass centre, and
  six more outputs: the flotor's absolute mass-centre acceleration ``acc_x, acc_y, acc_z``
  (ft/s², H axes: v̇ + a_stator) and angular acceleration ``alpha_x, alpha_y, alpha_z``
  (rad/s², F axes: ẇ + α_stator; the station's angular velocity is neglected as in the plant).
* **Actuators** — each Lorentz coil is a first-order lag from its current command
  ``i_cmd<k>`` (A) to its force ``f_act<k>`` (lbf): ``f = k_F / (1 + s/ω_c) · i``, with the
  force per ampere ``k_F``, the bandwidth ``ω_c`` and the force limit as data
  (:class:`ActuatorData`).
* **Sensors** — the accelerometer heads of the model file (absolute acceleration, F axes,
  ft/s²) and the eight coil-gap sensors (ft), each with additive white noise of a given
  density (:class:`SensorData`).
* **Disturbances** — the stator's acceleration (6 components, H axes) and direct forces and
  torques on the rack (F axes), each normalised by a design level (:class:`DisturbanceData`).

The generalized plant ``P`` (:func:`build_design_plant`)
--------------------------------------------------------
Built with :func:`control.interconnect` from named blocks, so every signal keeps its name::

    w = [w_as_x … w_als_z,  w_fd_x … w_td_z,  n_<head>_a<c> …,  n_gap1 … n_gapn,
         (w_du_x … w_du_yaw)]
    u = [u_x … u_yaw]                  (normalised commanded flotor accelerations, 6)
    z = [z_acc_x … z_alpha_z,  z_rat_x … z_rat_yaw,  z_u_x … z_u_yaw]
    y = [y_acc_x … y_alpha_z,  y_x … y_yaw]    (fused, whitened measurements, 12)

The measurements enter fused (the heads' readings → the rigid-body acceleration, the gaps
→ the pose, by least squares) and the controls leave allocated (6 accelerations → n coil
currents by the minimum-norm force): :attr:`DesignPlant.S_y` and :attr:`DesignPlant.S_u`
are those static maps, so the physical controller reads the 3k head axes and n gaps and
commands the n coils.

All signals of ``P`` are normalised so that the synthesis sees numbers of order one:

* ``w_as = a_stator / a_ref`` (``a_ref``: the design stator-acceleration level),
  ``w_als = α_stator / α_ref``, ``w_fd = f_d / f_ref``, ``w_td = t_d / t_ref``;
* ``n`` — unit-density sensor noise; ``y = (measurement + noise) / noise density``;
* ``u = a_cmd / a_u`` per axis, ``a_u`` the acceleration at which the busiest coil reaches
  the force limit (so ``|u| ≤ 1`` keeps every coil within it for one axis at a time);
* ``z_acc = W_p(s) · a_flotor / a_ref`` and ``z_alpha = W_p(s) · α_flotor / α_ref`` — so that
  the path ``w_as → z_acc`` *is* ``W_p · T`` with ``T`` the transmissibility (stator →
  flotor acceleration);
* ``z_rat = ω_r² · pose / a_ref`` (rotations: ``/ α_ref``): bounds the relative motion
  ``(T − 1)/s²``, which forces the quasi-static pass-through below the corner ``ω_r``;
* ``z_u = ρ · u`` — the effort weight;
* ``w_du`` (only when ``Weights.input_uncertainty`` is not zero) — a disturbance
  ``β ω_b/(s + ω_b) · w_du`` added to ``u``: through ``z_u`` and ``z_rat`` it bounds the input
  sensitivity below ``ω_b``, the loop's robustness to the umbilicals' and linkages' stiffness
  (see :class:`Weights`).

``W_p(s) = H · ((s + ω_z)/(s + ω_p))^m · (ω_r/(s + ω_r))^r`` with ``(ω_z/ω_p)^m = L/H``
(:class:`Weights`): the DC gain ``L`` (< 1, so that ``T(0) = 1`` costs less than γ = 1), the
high-frequency plateau ``H`` (``|T| ≤ γ/H`` there), the zero ``ω_z`` where the isolation
demand starts, and an ``r``-th order roll-off above ``ω_r`` (the loop cannot isolate beyond its
bandwidth).  With γ ≤ 1 the closed loop meets every bound.

The controller found for ``P`` maps normalised measurements to normalised commands;
:meth:`DesignPlant.to_physical` turns it into the physical controller ``(heads in ft/s²,
gaps in ft) → i_cmd (A)`` that the gain files and the nonlinear validation use.

References
----------
K. Zhou, J. C. Doyle and K. Glover, *Robust and Optimal Control*, Prentice Hall, 1996
(the generalized plant and its normalisation, §13–17).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import control as ct
import numpy as np

from ..conventions import AXES, DIRECT_INPUT_NAMES, MICRO_G, STATOR_INPUT_NAMES
from ..errors import ArisError
from ..files import atomic_path, jsonable
from ..io.reproducible import strip_volatile, write_mat, write_npz

__all__ = [
    "ActuatorData",
    "SensorData",
    "DisturbanceData",
    "Weights",
    "DesignPlant",
    "build_design_plant",
    "acceleration_weight",
    "with_acceleration_outputs",
    "write_matrices",
    "load_design_plant",
    "ACC_NAMES",
]

#: Names of the flotor's absolute acceleration outputs (linear ft/s², H; angular rad/s², F).
ACC_NAMES = ("acc_x", "acc_y", "acc_z", "alpha_x", "alpha_y", "alpha_z")
_STATOR = STATOR_INPUT_NAMES
_DIRECT = DIRECT_INPUT_NAMES


@dataclass(frozen=True)
class ActuatorData:
    """The Lorentz coils (the same for every actuator).

    Attributes
    ----------
    force_per_ampere : float
        Coil force constant k_F, lbf/A.
    bandwidth_hz : float
        Coil (current-loop) bandwidth, Hz: a first-order lag from command to force.
    force_limit : float
        Largest coil force, lbf.
    """

    force_per_ampere: float = 0.5
    bandwidth_hz: float = 300.0
    force_limit: float = 2.0

    @property
    def current_limit(self) -> float:
        """A: the current that gives the force limit."""
        return self.force_limit / self.force_per_ampere

    @property
    def omega(self) -> float:
        """Coil bandwidth, rad/s."""
        return 2.0 * math.pi * self.bandwidth_hz


@dataclass(frozen=True)
class SensorData:
    """Sensor noise densities (white, one-sided).

    Attributes
    ----------
    accelerometer_noise : tuple of float, or float
        Per accelerometer head, (ft/s²)/√Hz (3.2e-5 ≈ 1 µg/√Hz), the same on its three axes;
        one number for every head; empty: the model file's.
    gap_noise : float
        Gap-sensor noise, ft/√Hz.
    """

    accelerometer_noise: tuple = ()
    gap_noise: float = 1e-5


@dataclass(frozen=True)
class DisturbanceData:
    """Design levels that normalise the exogenous inputs (densities, per √Hz).

    Attributes
    ----------
    stator_acceleration : float
        ft/s² per √Hz (the level at which the stator's acceleration enters the design).
    stator_angular_acceleration : float
        rad/s² per √Hz.
    direct_force : float
        lbf per √Hz, on the rack at its mass centre.
    direct_torque : float
        lbf·ft per √Hz.
    stator_highpass_hz : float
        Hz; when > 0 the stator's acceleration enters the design through a first-order
        high-pass ``s/(s + ω_h)`` (6 more states): the station does not accelerate at DC, and
        a flat design level down to DC charges the loop for raising the rack's apparent mass
        at frequencies where that costs effort and rattle but isolates nothing — the optimum
        then cancels the umbilicals' stiffness instead (the pass-through trap).  0: flat
        (the default; older design files are unchanged).
    stator_highpass_floor : float
        r, 0 ≤ r < 1: the high-pass keeps a floor, ``(s + r ω_h)/(s + ω_h)`` — the level
        is ``r`` times the design level at DC and the design level above ω_h (0: the pure
        high-pass).  It matters to an estimator (LQG): the stator's velocity, the integral
        of its acceleration, is a state of the design plant that the Kalman filter
        reconstructs from the accelerometers and the gaps; with the pure high-pass the
        filter integrates the measured stator acceleration without leak and the loop has a
        pole at ≈ 0, with the floor the leak is ``r ω_h`` (the filter's pole for that state
        is at ``−r ω_h`` 1/s when the stator's acceleration is measured much better than
        it is expected, as here).
    """

    stator_acceleration: float = 1000.0 * MICRO_G
    stator_angular_acceleration: float = 1000.0 * MICRO_G
    direct_force: float = 1e-3
    direct_torque: float = 1e-3
    stator_highpass_hz: float = 0.0
    stator_highpass_floor: float = 0.0


@dataclass(frozen=True)
class Weights:
    """Performance, rattle-space and effort weights (see the module docstring).

    Attributes
    ----------
    accel_dc_gain : float
        L, |W_p(0)| (< 1).
    accel_hf_gain : float
        H, the plateau of |W_p| (T ≤ γ/H there: 1000 asks for −60 dB).
    accel_zero_hz : float
        Where W_p starts to rise, Hz.
    accel_order : int
        m, the slope of W_p's rise (20·m dB/decade).
    accel_rolloff_hz : float
        Above this W_p falls (``inf``: no roll-off).
    accel_rolloff_order : int
        r.
    rattle_corner_hz : float
        ω_r/2π: the relative-motion weight is ω_r² (pass-through below about this).
    effort : float
        ρ, the weight on the normalised command at low frequency.
    effort_corner_hz : float
        Above this the effort weight rises (``inf``: a constant weight), to
        ``effort · effort_hf_ratio``: ``W_u(s) = ρ (1 + s/ω_u)/(1 + s/(k ω_u))`` — this is
        what keeps the loop's bandwidth below what the coils and the sample rate allow.
    effort_hf_ratio : float
        k.
    input_uncertainty : tuple of float
        ``(β_translation, β_rotation)``: the level of a low-pass disturbance
        ``β ω_b/(s + ω_b) · w_du`` added to the normalised commands (``(0, 0)``: none).  It is
        the robustness channel: without it the optimal controller cancels the umbilicals'
        stiffness by positive gap feedback (the loop gain at DC is ≈ 1, the disk margin
        ≈ 0.002) and a millimetre off home the nonlinear loop is unstable; with it the
        synthesis must keep the return difference away from zero below ω_b, and raises the
        rack's apparent mass with the accelerometers instead.
    input_uncertainty_corner_hz : float
        ω_b/2π, Hz.
    """

    accel_dc_gain: float = 0.5
    accel_hf_gain: float = 1000.0
    accel_zero_hz: float = 0.005
    accel_order: int = 1
    accel_rolloff_hz: float = 30.0
    accel_rolloff_order: int = 1
    rattle_corner_hz: float = 0.02
    effort: float = 0.1
    effort_corner_hz: float = math.inf
    effort_hf_ratio: float = 100.0
    input_uncertainty: tuple = (0.0, 0.0)
    input_uncertainty_corner_hz: float = 0.02


def acceleration_weight(w: Weights) -> ct.TransferFunction:
    """W_p(s) (SISO) from :class:`Weights` (``accel_order = 0``: the constant ``hf_gain``)."""
    m = int(w.accel_order)
    if m == 0:
        return ct.tf([w.accel_hf_gain], [1.0])
    if not 0 < w.accel_dc_gain < w.accel_hf_gain:
        raise ArisError("acceleration weight: need 0 < dc_gain < hf_gain")
    wz = 2 * math.pi * w.accel_zero_hz
    wp = wz * (w.accel_hf_gain / w.accel_dc_gain) ** (1.0 / m)
    s = ct.tf("s")
    W = w.accel_hf_gain * ((s + wz) / (s + wp)) ** m
    if math.isfinite(w.accel_rolloff_hz) and w.accel_rolloff_order > 0:
        wr = 2 * math.pi * w.accel_rolloff_hz
        W = W * (wr / (s + wr)) ** int(w.accel_rolloff_order)
    return ct.tf(W)


def _static(D, inputs, outputs, name):
    D = np.atleast_2d(np.asarray(D, float))
    return ct.ss(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D,
                 inputs=list(inputs), outputs=list(outputs), name=name, dt=0)


def with_acceleration_outputs(G: ct.StateSpace) -> ct.StateSpace:
    """Append the flotor's absolute acceleration (6) to a linear ARIS model's outputs."""
    names = list(G.input_labels)
    if list(G.state_labels[6:12]) != ["vx", "vy", "vz", "wx", "wy", "wz"]:
        raise ArisError("the design plant needs the pose-coordinate linear model")
    Ca = G.A[6:12, :]
    Da = G.B[6:12, :].copy()
    for i, n in enumerate(_STATOR):
        Da[i, names.index(n)] += 1.0  # absolute = relative + stator
    return ct.ss(G.A, G.B, np.vstack([G.C, Ca]), np.vstack([G.D, Da]),
                 states=list(G.state_labels), inputs=names,
                 outputs=list(G.output_labels) + list(ACC_NAMES), name="aris")


@dataclass
class DesignPlant:
    """The generalized plant and everything needed to go back to physical units.

    Attributes
    ----------
    P : control.StateSpace
        Normalised generalized plant, inputs ``w + u``, outputs ``z + y`` (module docstring).
    nmeas, ncon : int
        Number of measurements (last outputs) and controls (last inputs).
    w_names, u_names, z_names, y_names : tuple of str
    linear : control.StateSpace
        The linear ARIS model (physical units) with the acceleration outputs.
    measurement_names : tuple of str
        Physical measurements, in the order of ``y``: the heads' axes then the gaps.
    command_names : tuple of str
        ``i_cmd1 … i_cmdn`` (A).
    S_y : ndarray (nmeas, n_physical_measurements)
        ``y = S_y · measurements`` (fusion and whitening; noise-free part).
    S_u : ndarray (n_coils, ncon)
        ``i_cmd = S_u · u`` (allocation), A per unit.
    actuators, sensors, disturbance, weights :
        The data it was built from.
    info : dict
        Provenance (model name and hash, stiffness, umbilicals).
    fusion : ndarray (12, n_physical_measurements), optional
        The static fusion before whitening: ``[a; α; pose] = fusion · measurements``
        (least squares over the heads, ft/s² and rad/s² at the F frame's origin; over the
        gaps, ft and rad), ``S_y = blockdiag(L_a⁻¹, L_g⁻¹) · fusion``.
    allocation : ndarray (n_coils, 6), optional
        Minimum-norm coil forces (lbf) per unit commanded flotor acceleration (ft/s²,
        rad/s²): ``pinv(B_v)``; ``S_u = allocation · diag(a_u) / k_F``.
    """

    P: ct.StateSpace
    nmeas: int
    ncon: int
    w_names: tuple
    u_names: tuple
    z_names: tuple
    y_names: tuple
    linear: ct.StateSpace
    measurement_names: tuple
    command_names: tuple
    S_y: np.ndarray
    S_u: np.ndarray
    actuators: ActuatorData
    sensors: SensorData
    disturbance: DisturbanceData
    weights: Weights
    info: dict = field(default_factory=dict)
    fusion: np.ndarray | None = None
    allocation: np.ndarray | None = None

    # ------------------------------------------------------------------ blocks
    @property
    def n_act(self) -> int:
        return len(self.command_names)

    def blocks(self) -> dict:
        """The matrices A, B1, B2, C1, C2, D11, D12, D21, D22 of ``P``."""
        P, nu, ny = self.P, self.ncon, self.nmeas
        nw, nz = P.ninputs - nu, P.noutputs - ny
        return {"A": P.A, "B1": P.B[:, :nw], "B2": P.B[:, nw:], "C1": P.C[:nz],
                "C2": P.C[nz:], "D11": P.D[:nz, :nw], "D12": P.D[:nz, nw:],
                "D21": P.D[nz:, :nw], "D22": P.D[nz:, nw:]}

    def performance_slices(self) -> dict:
        """Index ranges of the w and z groups, by name (``w_input``: the input-uncertainty
        channel, empty when the design has none)."""
        nw = len(self.w_names)
        return {"w_stator": slice(0, 6), "w_direct": slice(6, 12), "w_noise": slice(12, 24),
                "w_input": slice(24, nw), "z_acc": slice(0, 6), "z_rattle": slice(6, 12),
                "z_effort": slice(12, 18)}

    # ------------------------------------------------------------------ units
    def to_physical(self, K: ct.StateSpace, name: str = "controller") -> ct.StateSpace:
        """The controller in physical units: measurements (ft/s², ft) → commands (A).

        Its states are scaled by one power of two that evens the largest entries of ``B``
        and ``C`` (the transfer function is unchanged): the measurement scaling makes ``B``
        large (1.6e5 against ``C`` ≈ 3 for the scaled-plant H∞ controller), and the
        nonlinear simulation at rest then drifts in proportion (5e-12 instead of 1e-14)."""
        Dy, Du = self.S_y, self.S_u
        B, C = K.B @ Dy, Du @ K.C
        if K.nstates and np.abs(B).max() > 0 and np.abs(C).max() > 0:
            f = 2.0 ** round(0.5 * math.log2(np.abs(B).max() / np.abs(C).max()))
            B, C = B / f, C * f
        return ct.ss(K.A, B, C, Du @ K.D @ Dy,
                     inputs=list(self.measurement_names), outputs=list(self.command_names),
                     name=name, dt=K.dt)

    def analysis_plant(self) -> ct.StateSpace:
        """Physical open loop for analysis: inputs ``as_x … als_z, fd_x … td_z,
        i_cmd1 …``, outputs ``acc_x … alpha_z, x … yaw, f_act1 …`` and the measurements
        (noise-free), with the coil lags."""
        n = self.n_act
        coil = _coil_block(self.actuators, n)
        G = self.linear
        outs = (list(ACC_NAMES) + list(AXES) + [f"f_act{k + 1}" for k in range(n)]
                + list(self.measurement_names))
        ins = list(_STATOR) + list(_DIRECT) + list(self.command_names)
        return ct.interconnect([G, coil], inplist=ins, outlist=outs, inputs=ins,
                               outputs=outs, name="aris_open_loop", check_unused=False)

    def closed_loop(self, K_phys: ct.StateSpace) -> ct.StateSpace:
        """Physical closed loop (continuous or discrete controller): inputs ``as_x … td_z``,
        outputs ``acc_x … alpha_z, x … yaw, f_act1 … f_actn, i_cmd1 … i_cmdn``.

        A discrete controller is closed around the plant discretised with a zero-order hold
        at the controller's sample time (the linear prediction of the sampled loop)."""
        G = self.analysis_plant()
        if K_phys.dt not in (0, None):
            G = ct.sample_system(G, K_phys.dt, method="zoh")
            G = ct.ss(G.A, G.B, G.C, G.D, inputs=list(G.input_labels),
                      outputs=list(G.output_labels), dt=K_phys.dt, name="aris_open_loop_d")
        n = self.n_act
        ins = list(_STATOR) + list(_DIRECT)
        outs = (list(ACC_NAMES) + list(AXES) + [f"f_act{k + 1}" for k in range(n)]
                + list(self.command_names))
        K = ct.ss(K_phys.A, K_phys.B, K_phys.C, K_phys.D, inputs=list(self.measurement_names),
                  outputs=list(self.command_names), name="controller", dt=K_phys.dt)
        return ct.interconnect([G, K], inplist=ins, outlist=outs, inputs=ins, outputs=outs,
                               name="aris_closed_loop", check_unused=False)

    def transmissibility(self, K_phys: ct.StateSpace, freqs_hz) -> np.ndarray:
        """Per-axis transmissibility |T_ii(f)| (stator → flotor acceleration), shape
        (len(freqs), 6), linear prediction."""
        CL = self.closed_loop(K_phys)
        f = np.atleast_1d(np.asarray(freqs_hz, float))
        H = CL.frequency_response(2 * np.pi * f).frdata  # (outputs, inputs, nf)
        return np.abs(np.stack([H[i, i, :] for i in range(6)], axis=1))

    # ------------------------------------------------------------------ export
    def export(self, path, controller: ct.StateSpace | None = None,
               result: dict | None = None) -> list[Path]:
        """Write ``P`` to ``path`` (.npz or .mat) with nmeas, ncon and every signal name.

        In MATLAB: ``load(file); P = ss(A, B, C, D); [K, CL, g] = hinfsyn(P, nmeas, ncon)``.
        Written whole (temporary file, then rename); both formats when the suffix is omitted.
        With ``SOURCE_DATE_EPOCH`` set the bytes depend on the contents only
        (:mod:`aris_ctrl.io.reproducible`).

        Parameters
        ----------
        path : path-like
        controller : control.StateSpace, optional
            A controller synthesised on ``P`` (design coordinates: ``u = K y`` with ``P``'s
            scaled measurements and commands), stored as ``K_A, K_B, K_C, K_D`` so that
            ``lft(P, ss(K_A, K_B, K_C, K_D))`` is the closed loop the synthesis judged.
        result : dict, optional
            The synthesis summary (:meth:`SynthesisResult.summary`); its ``gamma_claimed``,
            ``norm`` (achieved) and ``solver.gamma_optimal`` are stored as the scalars
            ``gamma_claimed``, ``norm_achieved`` and ``gamma_optimal`` (NaN when absent) and
            the whole of it as the JSON string ``result``.
        """
        path = Path(path)
        data = {"A": self.P.A, "B": self.P.B, "C": self.P.C, "D": self.P.D,
                "nmeas": self.nmeas, "ncon": self.ncon,
                "state_names": np.array(self.P.state_labels, dtype=object),
                "input_names": np.array(self.P.input_labels, dtype=object),
                "output_names": np.array(self.P.output_labels, dtype=object),
                "S_y": self.S_y, "S_u": self.S_u,
                "measurement_names": np.array(self.measurement_names, dtype=object),
                "command_names": np.array(self.command_names, dtype=object),
                "info": json.dumps(strip_volatile(self.describe()))}
        if controller is not None:
            data.update({f"K_{m}": np.asarray(getattr(controller, m), float)
                         for m in "ABCD"})
        if result is not None:
            def num(v):
                return float(v) if isinstance(v, int | float) else math.nan

            data.update({"gamma_claimed": num(result.get("gamma_claimed")),
                         "norm_achieved": num(result.get("norm")),
                         "gamma_optimal": num((result.get("solver") or {}).get(
                             "gamma_optimal")),
                         "result": json.dumps(jsonable(strip_volatile(result)))})
        suffixes = [path.suffix] if path.suffix in (".npz", ".mat") else [".npz", ".mat"]
        out = []
        for suf in suffixes:
            target = path.with_name(path.stem + suf) if path.suffix in (
                ".npz", ".mat") else path.with_name(path.name + suf)
            out.append(write_matrices(target, data))
        return out

    def describe(self) -> dict:
        """JSON-able summary: sizes, data and provenance."""
        return {"n_states": self.P.nstates, "nmeas": self.nmeas, "ncon": self.ncon,
                "n_w": self.P.ninputs - self.ncon, "n_z": self.P.noutputs - self.nmeas,
                "actuators": asdict(self.actuators), "sensors": asdict(self.sensors),
                "disturbance": asdict(self.disturbance), "weights": asdict(self.weights),
                **self.info}


def write_matrices(target: Path, data: dict) -> Path:
    """Write ``data`` (arrays; name lists as object arrays) to ``target`` (.npz or .mat),
    whole: a temporary file, then a rename; reproducible under ``SOURCE_DATE_EPOCH``
    (:mod:`aris_ctrl.io.reproducible`), name lists as cell arrays of strings in ``.mat``."""
    with atomic_path(target) as tmp, tmp.open("wb") as fh:
        if target.suffix == ".npz":
            write_npz(fh, {k: (np.array(v, dtype=str) if isinstance(v, np.ndarray)
                               and v.dtype == object else v) for k, v in data.items()})
        else:
            write_mat(fh, {k: (_cell(v) if isinstance(v, np.ndarray) and v.dtype == object
                               else v) for k, v in data.items()}, oned_as="column")
    return target


def _cell(names) -> np.ndarray:
    """A column cell array of strings for savemat (MATLAB/Octave read it as a cellstr)."""
    cell = np.empty((len(names), 1), dtype=object)
    for i, name in enumerate(names):
        cell[i, 0] = str(name)
    return cell


def load_design_plant(path) -> dict:
    """Read an exported design plant back: ``{"P": StateSpace, "nmeas", "ncon", ...}``."""
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as d:
            raw = {k: d[k] for k in d.files}
        names = {k: [str(s) for s in raw[k]] for k in ("state_names", "input_names",
                                                       "output_names")}
        nmeas, ncon = int(raw["nmeas"]), int(raw["ncon"])
    else:
        import scipy.io

        raw = scipy.io.loadmat(path)
        names = {k: [str(np.ravel(s)[0]).strip() for s in np.ravel(raw[k])]
                 for k in ("state_names", "input_names", "output_names")}
        nmeas, ncon = int(np.ravel(raw["nmeas"])[0]), int(np.ravel(raw["ncon"])[0])
    P = ct.ss(raw["A"], raw["B"], raw["C"], raw["D"], states=names["state_names"],
              inputs=names["input_names"], outputs=names["output_names"])
    return {"P": P, "nmeas": nmeas, "ncon": ncon}


def _coil_block(act: ActuatorData, n: int) -> ct.StateSpace:
    wc = act.omega
    if not math.isfinite(wc):
        return _static(act.force_per_ampere * np.eye(n), [f"i_cmd{k + 1}" for k in range(n)],
                       [f"f_act{k + 1}" for k in range(n)], "coil")
    I = np.eye(n)
    return ct.ss(-wc * I, wc * I, act.force_per_ampere * I, np.zeros((n, n)),
                 inputs=[f"i_cmd{k + 1}" for k in range(n)],
                 outputs=[f"f_act{k + 1}" for k in range(n)],
                 states=[f"coil{k + 1}" for k in range(n)], name="coil")


def _skew(r):
    return np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])


def _sensor_data(sensors: SensorData | None, heads) -> SensorData:
    """The sensor data with one accelerometer noise density per head (one value for every
    head, or the model file's), checked."""
    sensors = sensors or SensorData()
    if isinstance(sensors.accelerometer_noise, int | float):  # one value for every head
        sensors = SensorData(accelerometer_noise=(float(sensors.accelerometer_noise),)
                             * len(heads), gap_noise=sensors.gap_noise)
    elif not sensors.accelerometer_noise:  # the model file's
        sensors = SensorData(accelerometer_noise=tuple(float(h.noise) for h in heads),
                             gap_noise=sensors.gap_noise)
    if len(sensors.accelerometer_noise) != len(heads):
        raise ArisError(f"{len(sensors.accelerometer_noise)} accelerometer noise levels for "
                        f"{len(heads)} heads")
    if min(sensors.accelerometer_noise) <= 0 or sensors.gap_noise <= 0:
        raise ArisError("sensor noise densities must be positive (the synthesis needs a "
                        "full-rank measurement noise)")
    return sensors


def _sensor_fusion(G: ct.StateSpace, heads, sensors: SensorData, n: int):
    """Heads → rigid-body acceleration and gaps → pose by least squares, each group
    whitened: ``(S_y (12 × 3k+n), measurement names, y names, noise names, the block,
    the fusion before whitening (12 × 3k+n))``."""
    meas = [f"{h.name}_a{c}" for h in heads for c in "xyz"] + [f"gap{k + 1}" for k in range(n)]
    C_h = np.vstack([np.hstack([np.eye(3), -_skew(h.position)]) for h in heads])
    out_G = list(G.output_labels)
    C_g = G.C[[out_G.index(f"gap{k + 1}") for k in range(n)], 0:6]
    if np.linalg.matrix_rank(C_h) < 6 or np.linalg.matrix_rank(C_g) < 6:
        raise ArisError("the accelerometer heads or gap sensors do not observe all six axes")
    sig_h = np.repeat(np.asarray(sensors.accelerometer_noise, float), 3)
    F_a, F_g = np.linalg.pinv(C_h), np.linalg.pinv(C_g)
    L_a = np.linalg.cholesky(F_a @ np.diag(sig_h ** 2) @ F_a.T)
    L_g = np.linalg.cholesky(sensors.gap_noise ** 2 * F_g @ F_g.T)
    S_y = np.zeros((12, len(meas)))
    S_y[:6, :3 * len(heads)] = np.linalg.solve(L_a, F_a)
    S_y[6:, 3 * len(heads):] = np.linalg.solve(L_g, F_g)
    y_names = [f"y_{a}" for a in ACC_NAMES] + [f"y_{a}" for a in AXES]
    n_names = [f"n_{a}" for a in ACC_NAMES] + [f"n_{a}" for a in AXES]
    sens = _static(np.hstack([S_y, np.eye(12)]), meas + n_names, y_names, "sensors")
    fusion = np.block([[F_a, np.zeros((6, n))], [np.zeros((6, 3 * len(heads))), F_g]])
    return S_y, meas, y_names, n_names, sens, fusion


def _actuation(G: ct.StateSpace, actuators: ActuatorData, weights: Weights, delay: float,
               n: int):
    """The controls ``u`` (commanded flotor accelerations, scaled to the force limit) to the
    coil forces: allocation, input uncertainty, the Padé delay and the coil lag.  Returns
    ``(S_f (n × 6) lbf per unit u, S_u (n × 6) A per unit u, u names, uncertainty input
    names, the lag block, the other blocks, the allocation (n × 6) lbf per ft/s² or rad/s²)``.
    """
    f_cols = [list(G.input_labels).index(f"f_act{k + 1}") for k in range(n)]
    B_v = G.B[6:12, f_cols]
    alloc = np.linalg.pinv(B_v)  # (n, 6): minimum-norm forces for a unit acceleration
    a_u = actuators.force_limit / np.abs(alloc).max(axis=0)
    S_f = alloc @ np.diag(a_u)  # lbf per unit u
    S_u = S_f / actuators.force_per_ampere  # A per unit u
    u_names = [f"u_{a}" for a in AXES]
    beta = np.repeat(np.asarray(weights.input_uncertainty, float), 3)
    robust = bool(np.any(beta > 0))
    w_du = [f"w_du_{a}" for a in AXES] if robust else []
    extra = []
    if robust:  # u_applied = u + β ω_b/(s + ω_b) w_du
        wb = 2 * math.pi * weights.input_uncertainty_corner_hz
        ua = [f"ua_{a}" for a in AXES]
        du = [f"du_{a}" for a in AXES]
        extra = [ct.ss(-wb * np.eye(6), wb * np.eye(6), np.diag(beta), np.zeros((6, 6)),
                       inputs=w_du, outputs=du, states=[f"wdu_{a}" for a in AXES],
                       name="W_input"),
                 _static(np.hstack([np.eye(6), np.eye(6)]), u_names + du, ua, "input_sum")]
    lag_in = ua if robust else u_names
    if delay > 0:  # first-order Padé: −1 + (4/τ)/(s + 2/τ)
        ud = [f"ud_{a}" for a in AXES]
        extra.append(ct.ss(-2.0 / delay * np.eye(6), np.eye(6), 4.0 / delay * np.eye(6),
                           -np.eye(6), inputs=lag_in, outputs=ud,
                           states=[f"delay_{a}" for a in AXES], name="delay"))
        lag_in = ud
    wc = actuators.omega
    if math.isfinite(wc):
        lag = ct.ss(-wc * np.eye(6), wc * np.eye(6), S_f, np.zeros((n, 6)), inputs=lag_in,
                    outputs=[f"f_act{k + 1}" for k in range(n)],
                    states=[f"coil_{a}" for a in AXES], name="coils")
    else:  # ideal coils (a model for quick studies; the validation keeps no lag either)
        lag = _static(S_f, lag_in, [f"f_act{k + 1}" for k in range(n)], "coils")
    return S_f, S_u, u_names, w_du, lag, extra, alloc


def _disturbance_inputs(lev: DisturbanceData):
    """The normalised exogenous inputs: ``(stator scale (6,), stator input names, direct
    input names, the scaling block)``."""
    d_scale = np.array([lev.stator_acceleration] * 3 + [lev.stator_angular_acceleration] * 3)
    f_scale = np.array([lev.direct_force] * 3 + [lev.direct_torque] * 3)
    w_st = [f"w_{s}" for s in _STATOR]
    w_dir = [f"w_{s}" for s in _DIRECT]
    if lev.stator_highpass_hz > 0:
        # a_s = level · (s + r ω_h)/(s + ω_h) · w_as = level (1 − (1 − r) ω_h/(s + ω_h)) w_as
        wh = 2 * math.pi * lev.stator_highpass_hz
        r = lev.stator_highpass_floor
        if not 0 <= r < 1:
            raise ArisError(f"stator_highpass_floor must be in [0, 1), got {r!r}")
        Z = np.zeros((6, 6))
        dist = ct.ss(-wh * np.eye(6), np.hstack([np.eye(6), Z]),
                     np.vstack([-(1 - r) * wh * np.diag(d_scale), Z]),
                     np.diag(np.r_[d_scale, f_scale]),
                     inputs=w_st + w_dir, outputs=list(_STATOR) + list(_DIRECT),
                     states=[f"hp_{s}" for s in _STATOR], name="disturbance")
    else:
        dist = _static(np.diag(np.r_[d_scale, f_scale]), w_st + w_dir,
                       list(_STATOR) + list(_DIRECT), "disturbance")
    return d_scale, w_st, w_dir, dist


def _weight_blocks(weights: Weights, d_scale: np.ndarray, u_names: list):
    """The performance weights: acceleration (per axis, normalised by the stator level),
    rattle space and effort, with their output names."""
    Wp = ct.ss(acceleration_weight(weights))
    z_acc = [f"z_{a}" for a in ACC_NAMES]
    blocks = []
    for i, a in enumerate(ACC_NAMES):
        sc = 1.0 / d_scale[i]
        blocks.append(ct.ss(Wp.A, Wp.B * sc, Wp.C, Wp.D * sc, inputs=[a], outputs=[z_acc[i]],
                            states=[f"wp_{a}_{j}" for j in range(Wp.nstates)],
                            name=f"Wp_{a}"))
    wr2 = (2 * math.pi * weights.rattle_corner_hz) ** 2
    z_rat = [f"z_rat_{a}" for a in AXES]
    rattle = _static(np.diag(wr2 / d_scale), list(AXES), z_rat, "W_rattle")
    z_u = [f"z_{u}" for u in u_names]
    if math.isfinite(weights.effort_corner_hz):
        wu = 2 * math.pi * weights.effort_corner_hz
        k = weights.effort_hf_ratio
        # ρ (1 + s/ω)/(1 + s/(kω)) = ρk + ρ(1 − k)·kω/(s + kω)
        a = -k * wu
        effort = ct.ss(a * np.eye(6), np.eye(6), weights.effort * (1 - k) * k * wu * np.eye(6),
                       weights.effort * k * np.eye(6), inputs=u_names, outputs=z_u,
                       states=[f"wu_{a_}" for a_ in AXES], name="W_effort")
    else:
        effort = _static(weights.effort * np.eye(6), u_names, z_u, "W_effort")
    return blocks, rattle, effort, z_acc, z_rat, z_u


def build_design_plant(linear: ct.StateSpace, model, actuators: ActuatorData | None = None,
                       sensors: SensorData | None = None,
                       disturbance: DisturbanceData | None = None,
                       weights: Weights | None = None, info: dict | None = None,
                       delay: float = 0.0) -> DesignPlant:
    """Assemble the normalised generalized plant for synthesis.

    Sensor fusion and force allocation are part of the design plant (static, exact maps):

    * the heads' 3k readings become the rigid-body acceleration by least squares
      (``F_a = pinv(C_h)``, ``C_h`` the heads' kinematics ``a + α × r``), the n gaps become the
      pose (``F_g = pinv(C_g)``); each fused group is whitened (``L⁻¹ F`` with ``L Lᵀ`` the
      fused noise covariance), so ``y`` has unit-density noise and ``D21`` is ``[0 I]``;
    * the 6 controls are commanded flotor accelerations ``a_cmd = diag(a_u) u`` (the coils'
      common lag acts on them), allocated to the n coils by the minimum-norm force
      ``f = pinv(B_v) a_cmd`` (``B_v``: flotor acceleration per coil force); ``a_u`` is the
      acceleration, per axis, at which the busiest coil reaches the force limit.

    The redundant combinations (2 of the 8 coil forces only load the linkages; 3 of the 9
    head axes and 2 of the 8 gaps only carry noise) are left out, which keeps the LMIs small.

    Parameters
    ----------
    linear : control.StateSpace
        :func:`aris_ctrl.analysis.linearize.linearize` of the plant (pose coordinates), preferably
        with ``dist_point=(0, 0, 0)`` so that ``fd``/``td`` are a pure force and torque.
    model : params.Model
        For the accelerometer heads (names, positions, noise) and the number of actuators.
    actuators, sensors, disturbance, weights :
        Data; defaults as in the dataclasses (sensor noise from the model file).
    delay : float
        s: the digital loop's delay (a zero-order hold is half a sample), put in front of the
        coils as a first-order Padé all-pass ``(1 − sτ/2)/(1 + sτ/2)`` so that the
        continuous synthesis leaves phase for the sampled loop; the analysis plant keeps no
        such term (its sampled loop is exact).

    Returns
    -------
    DesignPlant
    """
    actuators = actuators or ActuatorData()
    weights = weights or Weights()
    disturbance = disturbance or DisturbanceData()
    n = model.n_actuators
    heads = list(model.accelerometers)
    if len(heads) < 2:
        raise ArisError("the design plant needs at least two accelerometer heads (three "
                        "non-collinear for all six axes) in the model file")
    sensors = _sensor_data(sensors, heads)
    G = with_acceleration_outputs(linear)
    S_y, meas, y_names, n_names, sens, fusion = _sensor_fusion(G, heads, sensors, n)
    S_f, S_u, u_names, w_du, lag, extra, alloc = _actuation(G, actuators, weights, delay, n)
    d_scale, w_st, w_dir, dist = _disturbance_inputs(disturbance)
    blocks, rattle, effort, z_acc, z_rat, z_u = _weight_blocks(weights, d_scale, u_names)

    inputs = w_st + w_dir + n_names + w_du + u_names
    outputs = z_acc + z_rat + z_u + y_names
    P = ct.interconnect([G, lag, dist, sens, *blocks, rattle, effort, *extra],
                        inplist=inputs, outlist=outputs, inputs=inputs, outputs=outputs,
                        name="aris_design_plant", check_unused=False)
    P = ct.ss(P.A, P.B, P.C, P.D, states=list(P.state_labels), inputs=inputs, outputs=outputs,
              name="aris_design_plant")
    return DesignPlant(
        P=P, nmeas=len(y_names), ncon=6, w_names=tuple(w_st + w_dir + n_names + w_du),
        u_names=tuple(u_names), z_names=tuple(z_acc + z_rat + z_u), y_names=tuple(y_names),
        linear=G, measurement_names=tuple(meas),
        command_names=tuple(f"i_cmd{k + 1}" for k in range(n)), S_y=S_y, S_u=S_u,
        actuators=actuators, sensors=sensors, disturbance=disturbance, weights=weights,
        info={**(info or {}), "delay_s": float(delay)},
        fusion=fusion, allocation=alloc)
