"""Simulation of the ARIS nonlinear and truth models on CasADi's CVODES integrator.

* **No Python in the right-hand side**: the input signals are CasADi expressions of time
  inside the ODE; the integrator returns a whole chunk of the output grid per call.  The
  plant's Functions run as compiled C when a C compiler exists (:mod:`aris_ctrl.numerics.codegen`;
  compiled once per model, cached; ``ARIS_CTRL_COMPILE=0`` keeps them interpreted).
* **Closure**: the state is the flotor pose and twist; the 48 angles come from each
  linkage's closed-form inverse kinematics (:func:`~aris_ctrl.mechanics.linkage.chain_inverse`),
  so every
  chain closes by construction (coordinate partitioning with exact projection).  The
  reported closure error is the forward-kinematics residual of every chain at every output
  time — what remains is round-off.
* **Full extension**: each linkage's transmission ``τ_i = cos Q2 cos Q3`` (1 at home, 0
  where the chain Jacobian is singular: the pushrod in the plane of the arm and the cross
  flexure's axis — collinear with the arm when Q2 = 0 — fully extended or folded) is
  monitored at
  every output time; when one falls below ``transmission_limit`` (default 0.05, i.e. within
  about 3° of that plane, a span within ~3e-4 ft of its limit) the crossing is located by
  root finding on a single-interval integrator and the run stops with a
  :class:`FullExtensionEvent` naming the actuator, the time and the state.  An integrator
  failure near a singular configuration is located the same way; a run never returns NaN.
* **No Python around the integrator** (``engine="fused"``, the default): each chunk is one
  CasADi call that integrates the guarded ODE (one call of the guarded right-hand side per
  evaluation) and returns every output time's smallest |transmission|; the first crossing
  is found on that vector with NumPy; the event's sub-grid and each of Brent's iterations
  are one call; the outputs are recorded in blocks of one call each (``sim_outputs``:
  what the result keeps, not the accelerations).  Arguments and results go through
  ``casadi.Function.buffer`` — converting NumPy ↔ DM element by element cost more than the
  integration.  ``engine="python"`` is the earlier implementation, kept for comparison
  (``benchmarks/bench_simulation.py``; the same answers, bit for bit on this machine).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from ..conventions import DIST_POINT, DISTURBANCE_NAMES, STATE_NAMES, TRANSMISSION_LIMIT
from ..errors import ArisError, FullExtensionError
from ..files import atomic_path
from ..mechanics.plant import PARAMETER_INPUTS, ArisPlant, TruthModel
from .compiled import SIM_OUTPUTS, compiled_plant, guarded_rhs, sim_outputs

__all__ = ["Signal", "SimulationResult", "FullExtensionEvent", "simulate", "simulate_truth",
           "initial_state"]


# --------------------------------------------------------------------------- signals
@dataclass(frozen=True)
class Signal:
    """A scalar input signal of time (s).

    Build one with :meth:`constant`, :meth:`sine`, :meth:`step` or :meth:`table`; signals
    add (``Signal.constant(1) + Signal.sine(0.5, 2.0)``).
    """

    terms: tuple = ()

    @staticmethod
    def constant(value: float) -> Signal:
        return Signal((("constant", float(value)),))

    @staticmethod
    def sine(amplitude: float, omega: float, phase: float = 0.0, offset: float = 0.0) -> Signal:
        """``offset + amplitude · sin(omega · t + phase)``; ``omega`` in rad/s."""
        return Signal((("sine", float(amplitude), float(omega), float(phase)),
                       ("constant", float(offset))))

    @staticmethod
    def step(time: float, after: float, before: float = 0.0) -> Signal:
        """``before`` until ``time``, ``after`` from then on."""
        return Signal((("step", float(time), float(before), float(after)),))

    @staticmethod
    def table(times, values) -> Signal:
        """Piecewise-linear through (times, values), held constant outside (each table
        point adds a term to the right-hand side: keep tables to a few hundred points)."""
        t = np.asarray(times, float)
        v = np.asarray(values, float)
        if t.ndim != 1 or t.shape != v.shape or len(t) < 2 or np.any(np.diff(t) <= 0):
            raise ValueError("table needs ≥ 2 strictly increasing times and as many values")
        return Signal((("table", tuple(t), tuple(v)),))

    def __add__(self, other: Signal) -> Signal:
        return Signal(self.terms + other.terms)

    def expr(self, t):
        """CasADi expression of ``t``."""
        out = 0
        for term in self.terms:
            kind = term[0]
            if kind == "constant":
                out += term[1]
            elif kind == "sine":
                out += term[1] * ca.sin(term[2] * t + term[3])
            elif kind == "step":
                out += ca.if_else(t >= term[1], term[3], term[2])
            elif kind == "table":  # v0 + Σ slope changes × ramps, clamped at the ends
                tt, vv = np.asarray(term[1]), np.asarray(term[2])
                tc = ca.fmin(ca.fmax(t, tt[0]), tt[-1])
                slope = np.diff(vv) / np.diff(tt)
                out += vv[0] + slope[0] * (tc - tt[0])
                for k in range(1, len(slope)):
                    out += (slope[k] - slope[k - 1]) * ca.fmax(0.0, tc - tt[k])
        return out

    def __call__(self, t):
        return np.array(ca.evalf(self.expr(ca.DM(np.atleast_1d(t))))).ravel()

    def breakpoints(self) -> tuple:
        """Times where the signal or its slope jumps (the integrator restarts there)."""
        out = []
        for term in self.terms:
            if term[0] == "step":
                out.append(term[1])
            elif term[0] == "table":
                out.extend(term[1])
        return tuple(out)


def _inputs_expr(names, inputs: dict | None, t):
    inputs = dict(inputs or {})
    unknown = set(inputs) - set(names)
    if unknown:
        raise ValueError(f"unknown input(s) {sorted(unknown)}; inputs are {list(names)}")
    sigs = []
    for n in names:
        s = inputs.get(n, 0.0)
        sigs.append(s if isinstance(s, Signal) else Signal.constant(float(s)))
    return ca.vertcat(*[s.expr(t) for s in sigs]), sigs


# --------------------------------------------------------------------------- results
@dataclass
class FullExtensionEvent:
    """A linkage reached its singular (fully extended or folded) configuration."""

    actuator: int  # 1-based
    time: float
    state: np.ndarray
    transmission: float
    length: float
    displacement: float  # |r|, ft
    extended: bool = True  # False: folded (arm doubled back along the pushrod)

    @property
    def kind(self) -> str:
        return "full extension" if self.extended else "its folded limit"

    def __str__(self):
        return (f"actuator {self.actuator} reached {self.kind} at t = {self.time:.4f} s "
                f"(transmission {self.transmission:.3g}, span {self.length:.5f} ft, flotor "
                f"mass centre {self.displacement:.4f} ft from home)")


@dataclass
class SimulationResult:
    """Time series of a simulation (rows: output times).

    Attributes
    ----------
    t : ndarray (N,)
        s.
    x : ndarray (N, 12)
        State [r (ft, H axes), roll-pitch-yaw (rad), v (ft/s, H), ω (rad/s, F)].
    inputs : ndarray (N, n_inputs)
    input_names : tuple
    q : ndarray (N, 6n) or None
        Joint angles, rad (nonlinear model only).
    transmission, length : ndarray (N, n) or None
    energy, kinetic : ndarray (N,) or None
        ft·lbf.
    closure : ndarray (N,) or None
        Largest chain-closure residual over the chains, ft.
    position_S : ndarray (N, 3)
        Flotor mass centre in the stator frame S, ft.
    event : FullExtensionEvent or None
    """

    t: np.ndarray
    x: np.ndarray
    inputs: np.ndarray
    input_names: tuple
    position_S: np.ndarray
    q: np.ndarray | None = None
    transmission: np.ndarray | None = None
    length: np.ndarray | None = None
    energy: np.ndarray | None = None
    kinetic: np.ndarray | None = None
    closure: np.ndarray | None = None
    event: FullExtensionEvent | None = None
    stats: dict = field(default_factory=dict)

    @property
    def r(self):
        return self.x[:, 0:3]

    @property
    def theta(self):
        return self.x[:, 3:6]

    def to_csv(self, path, extra: dict | None = None) -> Path:
        """Write the series to CSV (written whole: a temporary file, then renamed)."""
        path = Path(path)
        cols = {"t": self.t}
        for i, n in enumerate(STATE_NAMES):
            cols[n] = self.x[:, i]
        for i, n in enumerate(("xS", "yS", "zS")):
            cols[n] = self.position_S[:, i]
        if self.q is not None:
            for j in range(self.q.shape[1]):
                cols[f"Q{j + 1}"] = self.q[:, j]
            for j in range(self.transmission.shape[1]):
                cols[f"transmission{j + 1}"] = self.transmission[:, j]
            cols["energy"] = self.energy
            cols["closure"] = self.closure
        for k, v in (extra or {}).items():
            cols[k] = v
        with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            for row in zip(*cols.values(), strict=True):
                w.writerow([f"{v:.12g}" for v in row])
        return path


def initial_state(r=(0, 0, 0), theta=(0, 0, 0), v=(0, 0, 0), w=(0, 0, 0)) -> np.ndarray:
    """The 12-state from a flotor pose (ft, rad; H axes) and twist (ft/s in H, rad/s in F)."""
    return np.concatenate([np.asarray(a, float).ravel() for a in (r, theta, v, w)])


# --------------------------------------------------------------------------- integrators
#: CVODES settings: Adams with functional iteration — the rigid-body dynamics are not stiff
#: (the linkages add no degrees of freedom), and no Jacobian has to be generated, so an
#: integrator is created in milliseconds.
INTEGRATOR_OPTIONS = {"abstol": 1e-12, "reltol": 1e-10, "max_num_steps": 20000,
                 "linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"}


def _make_integrator(rhs_of, n_p, n_out, key_cache, key, opts):
    """Integrator over [t_a, t_a + h] with ``n_out`` uniformly spaced outputs (after t_a),
    time-scaled so one integrator serves every chunk; ``rhs_of(x, t, p)`` builds the ODE."""
    if key in key_cache:
        return key_cache[key]
    x = ca.MX.sym("x", 12)
    s = ca.MX.sym("s")
    P = ca.MX.sym("P", n_p + 2)  # [t_a, h, params...]
    t = P[0] + P[1] * s
    ode = P[1] * rhs_of(x, t, P[2:])
    grid = [k / n_out for k in range(1, n_out + 1)]
    F = ca.integrator(f"sim{len(key_cache)}", "cvodes", {"x": x, "t": s, "p": P, "ode": ode},
                      0.0, grid, {**INTEGRATOR_OPTIONS, **opts})
    key_cache[key] = F
    return F


def _signal_key(inputs) -> tuple:
    """A hashable key of the inputs (integrators are cached per inputs)."""
    return tuple(sorted((k, v.terms if isinstance(v, Signal) else float(v))
                        for k, v in (inputs or {}).items()))


def _integrator_factory(plant: ArisPlant, names, inputs, n_p: int, transmission_limit: float,
                        opts: dict):
    """``integ(n_out)``: the (cached) integrator of the guarded ODE for these inputs — ẋ is
    frozen past half the transmission limit, so no step goes through a singular pose."""
    sig_spec = _signal_key(inputs)
    _inputs_expr(names, inputs, ca.SX.sym("t"))  # validate names early

    def rhs_of(x, t, P):
        w, _ = _inputs_expr(names, inputs, t)
        xdot = plant.rhs(x, w, *plant.split_parameters(P))
        tau = ca.mmin(ca.fabs(plant.inverse(x)[2]))
        return ca.if_else(tau > 0.5 * transmission_limit, xdot, ca.MX.zeros(12))

    cache = plant.info.setdefault("_integrators", {})

    def integ(n_out):
        return _make_integrator(rhs_of, n_p, n_out, cache,
                                (sig_spec, n_out, transmission_limit,
                                 tuple(sorted(opts.items()))), opts)

    return integ


def _chunk_end(t_grid: np.ndarray, i: int, chunk: int, breaks) -> int:
    """End index of the next chunk from ``i``: at most ``chunk`` uniformly spaced outputs,
    not straddling a signal breakpoint."""
    N = len(t_grid)
    j = min(N - 1, i + chunk)
    dt0 = t_grid[i + 1] - t_grid[i]
    jj = i + 1
    while jj < j and abs((t_grid[jj + 1] - t_grid[jj]) - dt0) <= 1e-9 * max(1.0, dt0):
        jj += 1
    return _before_break(t_grid, i, jj, breaks)


def _chunk_end_vectorized(t_grid: np.ndarray, i: int, chunk: int, breaks) -> int:
    """:func:`_chunk_end` with the uniform-spacing scan vectorized (the same index)."""
    N = len(t_grid)
    j = min(N - 1, i + chunk)
    dt0 = t_grid[i + 1] - t_grid[i]
    steps = np.diff(t_grid[i + 1:j + 1])  # steps[m]: the step after index i + 1 + m
    uneven = np.flatnonzero(np.abs(steps - dt0) > 1e-9 * max(1.0, dt0))
    return _before_break(t_grid, i, i + 1 + (int(uneven[0]) if len(uneven) else len(steps)),
                         breaks)


def _before_break(t_grid: np.ndarray, i: int, j: int, breaks) -> int:
    """``j``, or the last output index before the first signal breakpoint inside
    ``(t_grid[i], t_grid[j])`` (at least ``i + 1``)."""
    inside = [b for b in breaks if t_grid[i] < b < t_grid[j]]
    if inside:
        j = max(i + 1, int(np.searchsorted(t_grid, min(inside), side="left")))
        if t_grid[j] > min(inside) and j > i + 1:
            j -= 1
    return j


def simulate(plant: ArisPlant, t_grid, inputs: dict | None = None, x0=None, *,
             stiffness=None, damping=None, dist_point=None, dist_frame="flotor",
             transmission_limit: float = TRANSMISSION_LIMIT, on_full_extension: str = "stop",
             chunk: int = 2000, integrator_options: dict | None = None,
             engine: str = "fused") -> SimulationResult:
    """Simulate the nonlinear ARIS model.

    Parameters
    ----------
    plant : ArisPlant
    t_grid : array_like (N,)
        Output times, s, strictly increasing; the run starts at ``t_grid[0]``.
    inputs : dict, optional
        Input name (see ``plant.input_names``) → :class:`Signal` or constant.  Coil forces
        ``f_act1…`` lbf; direct force ``fd_*`` lbf and torque ``td_*`` lbf·ft (F axes, or H
        axes with ``dist_frame="stator"``); stator acceleration ``as_*`` ft/s² and angular
        acceleration ``als_*`` rad/s² (H axes).
    x0 : array_like (12,), optional
        Initial state (:func:`initial_state`); home at rest by default.
    stiffness, damping : float or array (6n,), optional
        Joint stiffness lbf·ft/rad and damping lbf·ft·s/rad; default: the model file's.
    dist_point : array_like (3,), optional
        Where the direct force acts, relative to the mass centre, F axes, ft; default the
        reference's (0.5, 0.5, 0.5).
    transmission_limit : float
        Full-extension threshold on each linkage's transmission ``cos Q2 cos Q3``.
    on_full_extension : {"stop", "raise"}
        Stop and return the result up to the event, or raise :class:`FullExtensionError`.
    engine : {"fused", "python"}
        How the work around the integrator is done (:data:`ENGINES`): ``"fused"`` (the
        default) in a few CasADi calls per run — each chunk's integration and transmission
        check in one call, the event's root finding one call per iteration, the outputs in
        blocks of one call each, arguments and results passed through
        ``casadi.Function.buffer`` without conversion; ``"python"`` the earlier
        implementation (an integrator call, then the checks and outputs assembled in
        Python), kept for comparison.  The same answers (to round-off).

    Returns
    -------
    SimulationResult
    """
    t_grid = np.asarray(t_grid, float)
    if t_grid.ndim != 1 or len(t_grid) < 2 or np.any(np.diff(t_grid) <= 0):
        raise ValueError("t_grid must hold ≥ 2 strictly increasing times")
    x0 = np.zeros(12) if x0 is None else np.asarray(x0, float)
    plant = compiled_plant(plant)  # C when a compiler exists (ARIS_CTRL_COMPILE=0: never)
    names = plant.input_names
    p_num = plant.parameters(stiffness, damping, dist_point, dist_frame)
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    run = (_FusedRun if engine == "fused" else _PythonRun)(
        plant, names, inputs, p_num, transmission_limit, integrator_options or {})
    xs = [x0]
    event = None
    breaks = set()
    for v in (inputs or {}).values():
        if isinstance(v, Signal):
            breaks.update(v.breakpoints())
    i = 0
    N = len(t_grid)
    tau0 = np.array(plant.inverse(x0)[2]).ravel()
    if np.any(np.abs(tau0) < transmission_limit):
        raise FullExtensionError(f"initial state is at full extension of actuator "
                                 f"{int(np.argmin(np.abs(tau0))) + 1}")
    while i < N - 1:
        j = run.chunk_end(t_grid, i, chunk, breaks)
        n = j - i
        try:
            X, tau_min = run.chunk(xs[-1], t_grid[i], t_grid[j], n)
            ok = np.all(np.isfinite(X))
        except RuntimeError:
            X, ok = None, False
        if ok:
            bad = np.flatnonzero(tau_min < transmission_limit)
            if len(bad) == 0:
                xs.extend(X)
                i = j
                continue
            good_until = int(bad[0])
            xs.extend(X[:good_until])
            i += good_until
        elif n > 1:
            chunk = max(1, n // 2)
            continue
        # the event (or an integrator failure) lies in (t_grid[i], t_grid[i+1]]
        event = _locate_event(plant, run, xs[-1], t_grid[i], t_grid[i + 1],
                              transmission_limit)
        if event is None:  # the single step succeeds with margin: carry on
            xs.append(run.advance(xs[-1], t_grid[i], t_grid[i + 1])[0])
            i += 1
            continue
        break

    X = np.array(xs)
    t_out = t_grid[:len(X)]
    res = run.collect(t_out, X)
    res.event = event
    if event is not None and on_full_extension == "raise":
        raise FullExtensionError(str(event))
    return res


def _margin(x, tau_min: float, limit: float) -> float:
    """``min |τ| − limit`` at ``x``; −1 when ``x`` is not finite (an integrator failure)."""
    if not np.all(np.isfinite(x)):
        return -1.0
    return float(tau_min) - limit


def _locate_event(plant, run, xa, ta, tb, limit, n_sub: int = 32) -> FullExtensionEvent | None:
    """First time in (ta, tb] where min |τ| reaches ``limit`` or the integrator fails;
    None when neither happens on the interval.  A dense sub-grid brackets the crossing in
    one integrator call; Brent's method then refines it on one sub-interval (``run``: the
    engine's calls, :class:`_PythonRun` or :class:`_FusedRun`)."""
    ts = np.linspace(ta, tb, n_sub + 1)
    try:
        X, tau_min = run.sub(xa, ta, tb, n_sub)
        margins = np.where(np.all(np.isfinite(X), axis=1), tau_min - limit, -1.0)  # _margin
    except RuntimeError:
        margins = np.full(n_sub, -1.0)
    bad = np.flatnonzero(margins <= 0)
    if len(bad) == 0:
        return None
    k = int(bad[0])
    x_lo = xa if k == 0 else X[k - 1]
    t_lo, t_hi = ts[k], ts[k + 1]

    def g(t):
        if t <= t_lo:
            return _margin(x_lo, run.tau_min(x_lo), limit)
        try:
            return _margin(*run.advance(x_lo, t_lo, t), limit)
        except RuntimeError:
            return -1.0

    te = brentq(g, t_lo, t_hi, xtol=1e-10 * max(1.0, abs(t_hi)), rtol=1e-12)
    xe = run.advance(x_lo, t_lo, te)[0] if te > t_lo else np.asarray(x_lo)
    _, reach, tau, length = (np.array(v).ravel() for v in plant.inverse(xe))
    k = int(np.argmin(np.abs(tau)))
    return FullExtensionEvent(actuator=k + 1, time=float(te), state=xe,
                              transmission=float(tau[k]), length=float(length[k]),
                              displacement=float(np.linalg.norm(xe[0:3])),
                              extended=bool(reach[k] > 0))  # reach → +1 extended, −1 folded


# --------------------------------------------------------------------------- engines
#: The simulator's engines (:func:`simulate`'s ``engine``): ``"fused"`` — a few CasADi calls
#: per run through ``Function.buffer``; ``"python"`` — the earlier implementation, for
#: comparison.
ENGINES = ("fused", "python")


class _PythonRun:
    """The earlier engine: integrator calls with NumPy ↔ DM conversion; the transmission
    checks, the event's margins and the outputs assembled in Python."""

    def __init__(self, plant, names, inputs, p_num, limit, opts):
        self.plant, self.names, self.inputs, self.p_num = plant, names, inputs, p_num
        self.integ = _integrator_factory(plant, names, inputs, len(p_num), limit, opts)

    chunk_end = staticmethod(_chunk_end)

    def chunk(self, x, ta, tb, n):
        """States at the ``n`` uniformly spaced times of (ta, tb] (rows) and the smallest
        |transmission| at each."""
        X = self._states(x, ta, tb, n)
        if not np.all(np.isfinite(X)):
            return X, np.full(n, np.nan)
        taus = np.array(self.plant.inverse.map(n)(X.T)[2]).T
        return X, np.min(np.abs(taus), axis=1)

    def sub(self, x, ta, tb, n):
        """:meth:`chunk` on the event's sub-grid: one inverse-kinematics call per state."""
        X = self._states(x, ta, tb, n)
        return X, np.array([self.tau_min(xk) if np.all(np.isfinite(xk)) else np.nan
                            for xk in X])

    def _states(self, x, ta, tb, n):
        return np.array(self.integ(n)(x0=x, p=np.r_[ta, tb - ta, self.p_num])["xf"]).T

    def tau_min(self, x) -> float:
        return float(np.min(np.abs(np.array(self.plant.inverse(x)[2]))))

    def advance(self, x, t0, t1):
        """The state at ``t1`` from ``x`` at ``t0`` and its smallest |transmission|."""
        x1 = np.array(self.integ(1)(x0=x, p=np.r_[t0, t1 - t0, self.p_num])["xf"]).ravel()
        return x1, (self.tau_min(x1) if np.all(np.isfinite(x1)) else np.nan)

    def collect(self, t, X) -> SimulationResult:
        return _collect(self.plant, t, X, self.names, self.inputs, self.p_num)


def _buffer_call(f: ca.Function, *args) -> list:
    """``f(*args)`` through ``Function.buffer``: NumPy arrays in and out without conversion.
    A matrix argument or result of shape (r, c) is the C-ordered array of shape (c, r)
    (column-major storage): for the simulator's r × n series, one row per time."""
    buf, trigger = f.buffer()
    args = [np.ascontiguousarray(a, dtype=float) for a in args]  # kept alive for the call
    outs = [np.empty((f.size2_out(k), f.size1_out(k))) for k in range(f.n_out())]
    for k, a in enumerate(args):
        buf.set_arg(k, memoryview(a))
    for k, o in enumerate(outs):
        buf.set_res(k, memoryview(o))
    trigger()  # an integrator failure raises RuntimeError, as a plain call does
    return outs


def _guarded_rhs_of(plant: ArisPlant):
    """The guarded right-hand side ``(x, w, p, tau_floor) → ẋ`` of ``plant``: the compiled
    library's when ``compiled_plant`` built one, the SX function of
    :func:`~aris_ctrl.analysis.compiled.guarded_rhs` for an interpreted plant, else the
    plant's ``rhs`` and ``inverse`` composed."""
    if plant.info.get("_guarded_rhs") is not None:
        return plant.info["_guarded_rhs"]
    if not plant.info.get("compiled"):
        return guarded_rhs(plant, compile=False)
    x, w = ca.MX.sym("x", 12), ca.MX.sym("w", plant.n_act + 12)
    p, floor = ca.MX.sym("p", plant.n_parameters), ca.MX.sym("tau_floor")
    tau = ca.mmin(ca.fabs(plant.inverse(x)[2]))
    xdot = ca.if_else(tau > floor, plant.rhs(x, w, *plant.split_parameters(p)), ca.MX.zeros(12))
    return ca.Function("guarded_rhs", [x, w, p, floor], [xdot])


def _sim_outputs_of(plant: ArisPlant):
    """:func:`~aris_ctrl.analysis.compiled.sim_outputs` of ``plant`` (the compiled library's
    or the SX function), or None for a plant compiled one Function per library (then the
    plant's ``outputs``)."""
    if plant.info.get("_sim_outputs") is not None:
        return plant.info["_sim_outputs"]
    return None if plant.info.get("compiled") else sim_outputs(plant)


def _tau_min_function(plant: ArisPlant) -> ca.Function:
    """``x → min_i |τ_i|`` (SX when the plant's ``inverse`` is)."""
    sym = ca.SX if plant.inverse.is_a("SXFunction") else ca.MX
    x = sym.sym("x", 12)
    return ca.Function("tau_min", [x], [ca.mmin(ca.fabs(plant.inverse(x)[2]))])


#: Output blocks of :meth:`_FusedRun.collect`: the largest, and the smallest (a last block
#: is padded to it).
_BLOCK_MAX, _BLOCK_MIN = 512, 16


def _blocks(n: int) -> list:
    """Block sizes covering ``n`` outputs: ``_BLOCK_MAX`` while they fit, then the binary
    digits of the rest down to ``_BLOCK_MIN`` (the last one padded)."""
    sizes = [_BLOCK_MAX] * (n // _BLOCK_MAX)
    rest = n % _BLOCK_MAX
    b = _BLOCK_MAX // 2
    while rest > 0:
        if rest >= b or b == _BLOCK_MIN:
            sizes.append(b)
            rest -= b
        b = max(_BLOCK_MIN, b // 2)
    return sizes


class _FusedRun:
    """The fused engine: per chunk one CasADi call integrates and returns every output
    time's smallest |transmission|; the outputs of the accepted states in blocks of one
    call each; the guarded right-hand side in one function call per evaluation.  Functions
    are built once per plant, inputs and chunk size (kept in ``plant.info``)."""

    def __init__(self, plant, names, inputs, p_num, limit, opts):
        self.plant, self.names, self.inputs, self.p_num = plant, names, inputs, p_num
        self.limit, self.opts = limit, opts
        self.key = (_signal_key(inputs), limit, tuple(sorted(opts.items())))
        self.cache = plant.info.setdefault("_fused", {})

    chunk_end = staticmethod(_chunk_end_vectorized)

    def _function(self, kind, n, build):
        key = (kind, n, *self.key)
        if key not in self.cache:
            self.cache[key] = build(n)
        return self.cache[key]

    def _build_chunk(self, n):
        plant, names, inputs = self.plant, self.names, self.inputs
        if "guarded" not in self.cache:
            self.cache["guarded"] = _guarded_rhs_of(plant)
            self.cache["tau_min"] = _tau_min_function(plant)
        g, floor = self.cache["guarded"], 0.5 * self.limit

        def rhs_of(x, t, P):
            return g(x, _inputs_expr(names, inputs, t)[0], P, floor)

        F = _make_integrator(rhs_of, len(self.p_num), n, self.cache, ("ode", n, *self.key),
                             self.opts)
        x0, P = ca.MX.sym("x0", 12), ca.MX.sym("P", len(self.p_num) + 2)
        X = F(x0=x0, p=P)["xf"]
        return ca.Function(f"sim_chunk_{n}", [x0, P], [X, self.cache["tau_min"].map(n)(X)])

    def chunk(self, x, ta, tb, n):
        P = np.empty(len(self.p_num) + 2)  # [t_a, h, parameters]
        P[0], P[1], P[2:] = ta, tb - ta, self.p_num
        X, tau_min = _buffer_call(self._function("chunk", n, self._build_chunk), x, P)
        return X, tau_min.ravel()

    sub = chunk

    def tau_min(self, x) -> float:
        return float(_buffer_call(self.cache["tau_min"], x)[0][0, 0])

    def advance(self, x, t0, t1):
        X, tau_min = self.chunk(x, t0, t1, 1)
        return X[0], tau_min[0]

    def _build_collect(self, n):
        plant = self.plant
        tsym = ca.SX.sym("t")
        wfun = ca.Function("w", [tsym], [_inputs_expr(self.names, self.inputs, tsym)[0]])
        X, t = ca.MX.sym("X", 12, n), ca.MX.sym("t", 1, n)
        P = ca.MX.sym("p", len(self.p_num))
        W = wfun.map(n)(t)
        f = _sim_outputs_of(plant)
        if f is not None:  # columns of P repeated by the map
            o = dict(zip(SIM_OUTPUTS, f.map(n)(X, W, P), strict=True))
        else:
            o = plant.outputs.map(n).call({"x": X, "w": W, **dict(zip(
                PARAMETER_INPUTS, plant.split_parameters(P), strict=True))})
        return ca.Function(f"sim_collect_{n}", [X, t, P],
                           [ca.densify(v) for v in [W] + [o[k] for k in SIM_OUTPUTS]])

    def collect(self, t, X) -> SimulationResult:
        parts, start = [], 0
        for size in _blocks(len(t)):
            idx = np.minimum(np.arange(start, start + size), len(t) - 1)  # pad: the last
            parts.append(_buffer_call(self._function("collect", size, self._build_collect),
                                      X[idx], t[idx], self.p_num))
            start += size
        W, q, tau, length, closure, energy, kinetic, pos = (
            np.concatenate(col)[:len(t)] for col in zip(*parts, strict=True))
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(q))):
            raise ArisError("simulation produced non-finite values")
        return SimulationResult(t=t, x=X, inputs=W, input_names=self.names, position_S=pos,
                                q=q, transmission=tau, length=length, energy=energy.ravel(),
                                kinetic=kinetic.ravel(), closure=closure.max(axis=1))


def _collect(plant: ArisPlant, t, X, names, inputs, p_num) -> SimulationResult:
    n = len(t)
    tsym = ca.SX.sym("t")
    w_expr, _ = _inputs_expr(names, inputs, tsym)
    W = np.array(ca.Function("w", [tsym], [w_expr]).map(n)(t.reshape(1, -1))).T
    P = np.tile(p_num.reshape(-1, 1), (1, n))
    k, c, rd, df, phys = plant.split_parameters(P)  # rows of P: one column per sample
    o = plant.outputs.map(n, "thread", 2).call(
        {"x": X.T, "w": W.T, "k": k, "c": c, "r_d": rd, "d_frame": df, "phys": phys})
    q, tau, length, closure, energy, kinetic, pos = (
        np.array(o[name]) for name in ("q", "transmission", "length", "closure", "energy",
                                       "kinetic", "position_S"))
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(q))):
        raise ArisError("simulation produced non-finite values")
    return SimulationResult(t=t, x=X, inputs=W, input_names=names, position_S=pos.T, q=q.T,
                            transmission=tau.T, length=length.T, energy=energy.ravel(),
                            kinetic=kinetic.ravel(), closure=closure.max(axis=0))


def simulate_truth(truth: TruthModel, t_grid, inputs: dict | None = None, x0=None, *,
                   dist_point=None, dist_frame="flotor") -> SimulationResult:
    """Simulate the truth model (the free rack) on the same grid and inputs."""
    t_grid = np.asarray(t_grid, float)
    x0 = np.zeros(12) if x0 is None else np.asarray(x0, float)
    names = DISTURBANCE_NAMES
    inputs = {k: v for k, v in (inputs or {}).items() if not k.startswith("f_act")}
    rd = np.array(DIST_POINT) if dist_point is None else np.asarray(dist_point, float)
    x = ca.MX.sym("x", 12)
    t = ca.MX.sym("t")
    w, _ = _inputs_expr(names, inputs, t)
    ode = truth.rhs(x, w, rd, 1.0 if dist_frame == "stator" else 0.0)
    F = ca.integrator("truth", "cvodes", {"x": x, "t": t, "ode": ode}, float(t_grid[0]),
                      [float(v) for v in t_grid[1:]], INTEGRATOR_OPTIONS)
    X = np.hstack([x0.reshape(-1, 1), np.array(F(x0=x0)["xf"])]).T
    wfun = ca.Function("w", [t], [w])
    W = np.array(wfun.map(len(t_grid))(t_grid.reshape(1, -1))).T
    pos = truth.home_position + X[:, 0:3] @ truth.R_S_H.T
    return SimulationResult(t=t_grid, x=X, inputs=W, input_names=names, position_S=pos)
