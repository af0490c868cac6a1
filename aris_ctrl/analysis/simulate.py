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
from ..mechanics.plant import ArisPlant, TruthModel
from .compiled import compiled_plant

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


def _integrator_factory(plant: ArisPlant, names, inputs, n_p: int, transmission_limit: float,
                        opts: dict):
    """``integ(n_out)``: the (cached) integrator of the guarded ODE for these inputs — ẋ is
    frozen past half the transmission limit, so no step goes through a singular pose."""
    sig_spec = tuple(sorted((k, v.terms if isinstance(v, Signal) else float(v))
                            for k, v in (inputs or {}).items()))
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
    j = jj
    inside = [b for b in breaks if t_grid[i] < b < t_grid[j]]
    if inside:
        j = max(i + 1, int(np.searchsorted(t_grid, min(inside), side="left")))
        if t_grid[j] > min(inside) and j > i + 1:
            j -= 1
    return j


def simulate(plant: ArisPlant, t_grid, inputs: dict | None = None, x0=None, *,
             stiffness=None, damping=None, dist_point=None, dist_frame="flotor",
             transmission_limit: float = TRANSMISSION_LIMIT, on_full_extension: str = "stop",
             chunk: int = 2000, integrator_options: dict | None = None) -> SimulationResult:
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
    integ = _integrator_factory(plant, names, inputs, len(p_num), transmission_limit,
                                integrator_options or {})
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
        j = _chunk_end(t_grid, i, chunk, breaks)
        n = j - i
        try:
            out = integ(n)(x0=xs[-1], p=np.r_[t_grid[i], t_grid[j] - t_grid[i], p_num])
            X = np.array(out["xf"]).T
            ok = np.all(np.isfinite(X))
        except RuntimeError:
            X, ok = None, False
        if ok:
            taus = np.array(plant.inverse.map(n)(X.T)[2]).T
            bad = np.flatnonzero(np.any(np.abs(taus) < transmission_limit, axis=1))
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
        event = _locate_event(plant, integ, p_num, xs[-1], t_grid[i], t_grid[i + 1],
                              transmission_limit)
        if event is None:  # the single step succeeds with margin: carry on
            xs.append(_advance(integ, p_num, xs[-1], t_grid[i], t_grid[i + 1]))
            i += 1
            continue
        break

    X = np.array(xs)
    t_out = t_grid[:len(X)]
    res = _collect(plant, t_out, X, names, inputs, p_num)
    res.event = event
    if event is not None and on_full_extension == "raise":
        raise FullExtensionError(str(event))
    return res


def _advance(integ, p_num, x, t0, t1) -> np.ndarray:
    """The state at ``t1`` from ``x`` at ``t0`` (one single-interval integrator call)."""
    return np.array(integ(1)(x0=x, p=np.r_[t0, t1 - t0, p_num])["xf"]).ravel()


def _locate_event(plant, integ, p_num, xa, ta, tb, limit,
                  n_sub: int = 32) -> FullExtensionEvent | None:
    """First time in (ta, tb] where min |τ| reaches ``limit`` or the integrator fails;
    None when neither happens on the interval.  A dense sub-grid brackets the crossing in
    one integrator call; Brent's method then refines it on one sub-interval."""

    def margin(x):
        if not np.all(np.isfinite(x)):
            return -1.0
        return float(np.min(np.abs(np.array(plant.inverse(x)[2]))) - limit)

    ts = np.linspace(ta, tb, n_sub + 1)
    try:
        X = np.array(integ(n_sub)(x0=xa, p=np.r_[ta, tb - ta, p_num])["xf"]).T
        margins = [margin(xk) for xk in X]
    except RuntimeError:
        margins = [-1.0] * n_sub
    bad = [k for k, m in enumerate(margins) if m <= 0]
    if not bad:
        return None
    k = bad[0]
    x_lo = xa if k == 0 else X[k - 1]
    t_lo, t_hi = ts[k], ts[k + 1]

    def g(t):
        if t <= t_lo:
            return margin(x_lo)
        try:
            return margin(_advance(integ, p_num, x_lo, t_lo, t))
        except RuntimeError:
            return -1.0

    te = brentq(g, t_lo, t_hi, xtol=1e-10 * max(1.0, abs(t_hi)), rtol=1e-12)
    xe = _advance(integ, p_num, x_lo, t_lo, te) if te > t_lo else np.asarray(x_lo)
    _, reach, tau, length = (np.array(v).ravel() for v in plant.inverse(xe))
    k = int(np.argmin(np.abs(tau)))
    return FullExtensionEvent(actuator=k + 1, time=float(te), state=xe,
                              transmission=float(tau[k]), length=float(length[k]),
                              displacement=float(np.linalg.norm(xe[0:3])),
                              extended=bool(reach[k] > 0))  # reach → +1 extended, −1 folded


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
