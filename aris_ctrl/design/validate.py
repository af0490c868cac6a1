"""Closed-loop validation on the nonlinear plant (CasADi, no Python in the inner loop).

The augmented state is ``z = [x (12, the plant's); x_K (the controller's); f (n, coil
forces)]``.  The measurements come from the nonlinear plant's own outputs (``accel``: the
heads' absolute acceleration, ``gap``: the coil gaps), the controller is a set of constant
matrices inside the CasADi graph, and each coil is a first-order lag to its force.

* **Continuous controller** — one CVODES integrator (BDF, Newton with the exact Jacobian;
  the controller's fast poles make the loop stiff).
* **Sampled controller** — zero-order hold: one sample period per step, the plant integrated
  by RK4 with the coil forces exact (exponential response to the held command), the
  controller's difference equation on the (optionally noisy) measurements, the step
  returning what the run keeps of each sample.  With a compiler the whole step and its loop
  over the samples are C (:meth:`NonlinearLoop.compiled_run`,
  :mod:`aris_ctrl.numerics.stepper`: one call per run, the controller's matrices as
  inputs); otherwise — or with ``loop="mapaccum"`` — the step runs in CasADi's virtual
  machine in chunks of one ``Function.mapaccum``
  (:func:`aris_ctrl.numerics.chunked.run_chunked`).

:class:`DwellRunner` measures transmissibility (stator → flotor acceleration, per axis) by
sine dwells from one loop built once, with frequency and amplitude as parameters; each dwell
starts in the linear loop's periodic steady state and is projected on its frequency over
its last period.  :func:`validate_design` adds a broadband run (an ISS-like or tabulated
stator acceleration, sensor noise, the rack starting at rest in inertial space:
:func:`inertial_start`) and :func:`pose_robustness`, the loop's stability linearized across
the rattle space.  Every run reports the rattle-space margin (largest gap vs the limit), the
coil forces vs their limit, and the smallest linkage transmission ``cos Q2 cos Q3`` (full
extension at 0; flagged below 0.05).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..conventions import AXES, STATOR_INPUT_NAMES, TRANSMISSION_LIMIT, renamed_keywords
from ..errors import ArisError
from ..numerics.chunked import run_chunked
from .loop import closed_loop_matrices
from .plant import DesignPlant

__all__ = ["ClosedLoopRun", "ValidationResult", "DwellRunner", "NonlinearLoop",
           "stator_function",
           "simulate_closed_loop", "sine_dwell", "measurement_noise", "pose_robustness",
           "broadband_inputs", "broadband_run",
           "validate_design"]

_STATOR = STATOR_INPUT_NAMES

#: The sampled loop's implementations (:func:`simulate_closed_loop`'s ``loop``).
LOOPS = ("compiled", "mapaccum")
#: The implementation used when ``loop`` is not given (a benchmark sets "mapaccum" to time
#: the path before the compiled step).
DEFAULT_LOOP = "compiled"


def _loop(loop):
    loop = DEFAULT_LOOP if loop is None else loop
    if loop not in LOOPS:
        raise ValueError(f"loop must be one of {LOOPS}, got {loop!r}")
    return loop


@dataclass
class ClosedLoopRun:
    """One nonlinear closed-loop run (rows: output times)."""

    t: np.ndarray
    z: np.ndarray  # augmented state
    stator: np.ndarray  # (N, 6)
    flotor_acc: np.ndarray  # (N, 6): ft/s² (H) and rad/s² (F), absolute
    gaps: np.ndarray  # (N, n)
    forces: np.ndarray  # (N, n) lbf
    min_transmission: float
    sampled: bool

    def margins(self, rattle_space: float, force_limit: float) -> dict:
        g = float(np.abs(self.gaps).max())
        f = float(np.abs(self.forces).max())
        return {"max_gap_ft": g, "rattle_margin": 1.0 - g / rattle_space,
                "max_force_lbf": f, "force_margin": 1.0 - f / force_limit,
                "min_transmission": self.min_transmission,
                "full_extension": bool(self.min_transmission < TRANSMISSION_LIMIT)}


@dataclass
class ValidationResult:
    """Sine dwells and the broadband run of one design."""

    freqs_hz: list
    transmissibility_db: dict  # {"continuous": (nf, 6), "sampled": (nf, 6) or None}
    linear_db: dict
    margins: dict
    broadband: ClosedLoopRun | None = None
    broadband_margins: dict = field(default_factory=dict)
    robustness: dict = field(default_factory=dict)
    times_s: dict = field(default_factory=dict)

    def summary(self) -> dict:
        return {"freqs_hz": self.freqs_hz, "axes": list(AXES), "robustness": self.robustness,
                "times_s": self.times_s,
                "nonlinear_db": {k: (None if v is None else np.asarray(v).tolist())
                                 for k, v in self.transmissibility_db.items()},
                "linear_db": {k: np.asarray(v).tolist() for k, v in self.linear_db.items()},
                "dwell_margins": self.margins, "broadband_margins": self.broadband_margins}


# --------------------------------------------------------------------------- nonlinear loop
def _params(plant, stiffness, damping) -> np.ndarray:
    """The packed plant parameters: the given (or the model's) joint stiffness and damping,
    the direct force at the mass centre (the validation applies none)."""
    return plant.parameters(stiffness, damping, dist_point=(0.0, 0.0, 0.0))


class NonlinearLoop:
    """The symbolic pieces of one plant + controller loop (built once, reused by every run).

    ``compiled``: use :func:`~aris_ctrl.analysis.compiled.compiled_plant` (C, no
    derivatives) — for the sampled loop, which needs no Jacobian; the continuous loop's BDF
    needs exact ones."""

    def __init__(self, plant, dp: DesignPlant, K, stiffness=None, damping=None,
                 compiled: bool = False):
        self.source_plant = plant  # the interpreted plant (the compiled libraries' keys)
        if compiled:
            from ..analysis.compiled import compiled_plant

            plant = compiled_plant(plant)
        self.plant, self.dp, self.K = plant, dp, K
        self.n = plant.n_act
        self.P = _params(plant, stiffness, damping)
        self.par = plant.split_parameters(self.P)
        self.Ak, self.Bk, self.Ck, self.Dk = (ca.DM(np.asarray(M, float))
                                              for M in (K.A, K.B, K.C, K.D))
        self.nk = int(np.asarray(K.A).shape[0])
        self.N = 12 + self.nk + self.n
        self.wc, self.kf = dp.actuators.omega, dp.actuators.force_per_ampere
        self.sampled = K.dt not in (0, None)

    def split(self, z):
        nk = self.nk
        return z[:12], z[12:12 + nk], z[12 + nk:]

    def plant_terms(self, x, f, a_s, P=None):
        """ẋ, the measurements y (heads' axes, gaps) and all the plant's outputs by name
        (``P``: the packed plant parameters, default the loop's)."""
        P = self.P if P is None else P
        par = self.par if P is self.P else self.plant.split_parameters(P)
        w = ca.vertcat(f, ca.MX.zeros(6), a_s)
        xdot = self.plant.rhs(x, w, *par)
        out = self.plant.named_outputs(x, w, P)
        return xdot, ca.vertcat(out["accel"], out["gap"]), out

    def command(self, xk, y):
        return ca.mtimes(self.Ck, xk) + ca.mtimes(self.Dk, y)

    def zdot(self, z, a_s):
        """Continuous controller: the augmented state's rate."""
        x, xk, f = self.split(z)
        xdot, y, _ = self.plant_terms(x, f, a_s)
        return ca.vertcat(xdot, ca.mtimes(self.Ak, xk) + ca.mtimes(self.Bk, y),
                          self.wc * (self.kf * self.command(xk, y) - f))

    def record(self, out, f, a_s):
        """What :meth:`collect` keeps of a sample, from the plant's outputs there: the
        flotor's absolute acceleration, the gaps, the coil forces, the smallest
        transmission and the stator's acceleration (one column)."""
        acc = out["udot"] + a_s  # absolute: relative twist rate + stator's (small angles)
        return ca.vertcat(acc, out["gap"], f, ca.mmin(ca.fabs(out["transmission"])), a_s)

    def zoh_step(self, z, t, a_fun, noise, substeps: int = 1, record: bool = False):
        """Sampled controller: one sample period (RK4 plant, exact coil lag, the
        controller's difference equation on the noisy measurement); with ``record`` also
        :meth:`record` of the sample's start, from the outputs the measurement used.  The
        controller, the plant parameters and the coil data are constants of the graph
        (:meth:`compiled_run`'s step takes them as inputs)."""
        times = _stator_times(t, float(self.K.dt), substeps)
        z_next, rec = self._zoh(z, lambda i: a_fun(times[i]), noise,
                                (self.Ak, self.Bk, self.Ck, self.Dk), self.P,
                                float(self.K.dt), self.wc, self.kf, substeps)
        return (z_next, rec) if record else z_next

    def _zoh(self, z, stator, noise, K, P, h, wc, kf, substeps, kinematics=None):
        """The zero-order-hold step: ``stator(i)`` the stator's acceleration at
        :func:`_stator_times` ``[i]``, ``K`` = (A, B, C, D) of the sampled controller, ``P``
        the packed plant parameters, ``h`` the sample time (s), ``wc`` the coils'
        bandwidth (rad/s), ``kf`` their force per unit command — numbers, or symbols.

        ``kinematics`` (``x → ẋ[0:6]``, optional): RK4's first stage from the outputs the
        measurement evaluates — their ``udot`` is the right-hand side's ẋ[6:12] at the
        sample's start, the coil force there f (the held command's exact response at τ = 0,
        which equals f to rounding) — and this for the kinematic half: one right-hand side
        fewer per sample, the same scheme."""
        Ak, Bk, Ck, Dk = K
        x, xk, f = self.split(z)
        a_t = stator(0)
        _, y, out = self.plant_terms(x, f, a_t, P)
        first = None if kinematics is None else ca.vertcat(kinematics(x), out["udot"])
        rec = self.record(out, f, a_t)
        y = y + noise
        f_inf = kf * (ca.mtimes(Ck, xk) + ca.mtimes(Dk, y))
        decay = math.exp if isinstance(wc, float) else ca.exp

        def f_at(tau):  # exact coil response to the held command
            return f_inf + (f - f_inf) * decay(-wc * tau)
        xs, hs = x, h / substeps
        for j in range(substeps):
            t0 = j * hs
            a0, am, a1 = stator(3 * j), stator(3 * j + 1), stator(3 * j + 2)
            k1 = first if j == 0 and first is not None else \
                self.plant_terms(xs, f_at(t0), a0, P)[0]
            k2 = self.plant_terms(xs + hs / 2 * k1, f_at(t0 + hs / 2), am, P)[0]
            k3 = self.plant_terms(xs + hs / 2 * k2, f_at(t0 + hs / 2), am, P)[0]
            k4 = self.plant_terms(xs + hs * k3, f_at(t0 + hs), a1, P)[0]
            xs = xs + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        z_next = ca.vertcat(xs, ca.mtimes(Ak, xk) + ca.mtimes(Bk, y), f_at(h))
        return z_next, rec

    def run_parameters(self) -> np.ndarray:
        """The shared input ``p`` of :meth:`compiled_run`'s step: the sampled controller's
        A, B, C, D (each column-major), the packed plant parameters, the sample time (s),
        the coils' bandwidth (rad/s) and force per unit command."""
        return np.concatenate([np.asarray(M, float).ravel(order="F")
                               for M in (self.K.A, self.K.B, self.K.C, self.K.D)]
                              + [self.P, [float(self.K.dt), self.wc, self.kf]])

    def compiled_run(self, substeps: int = 1):
        """The whole zero-order-hold step — measurement, controller, coil lags, RK4 and the
        sample's :meth:`record` — as C with its loop over the samples
        (:func:`aris_ctrl.numerics.stepper.compile_run`), or None when the plant is not
        compiled (no compiler, ``ARIS_CTRL_COMPILE=0``, ``compiled=False``) or the build
        fails.

        The step is ``(z[N], u, p) → (z_next, record)`` with ``u`` = the stator's
        acceleration at the sample's :func:`_stator_times` (6 per time, time by time) and
        the measurement noise, ``p`` = :meth:`run_parameters`: the controller's matrices,
        the plant parameters and the coil data are inputs, not constants, so one library
        serves every controller of the same order (and measurement count), every plant
        parameter vector (Monte-Carlo samples) and every sample rate.  Its C calls the
        compiled plant's ``outputs`` once (the measurement, the record and RK4's first
        stage's dynamic half) and ``rhs`` 4 × ``substeps`` − 1 times, and the kinematic half
        of the right-hand side once (:meth:`_kinematics`), and is linked against their
        libraries; built once per machine, cached
        (:func:`~aris_ctrl.numerics.codegen.default_cache_dir`), kept in the compiled
        plant's ``info`` for the process."""
        compiled = self.plant.info.get("compiled") or ()
        if "rhs" not in compiled or "outputs" not in compiled:
            return None
        from ..numerics.stepper import compile_run

        ny = len(self.dp.measurement_names)
        shape = (self.nk, ny, self.n, int(substeps))
        cache = self.plant.info.setdefault("_compiled_runs", {})
        if shape not in cache:
            z = ca.MX.sym("z", self.N)
            na = 6 * 3 * substeps
            u = ca.MX.sym("u", na + ny)
            p = ca.MX.sym("p", len(self.run_parameters()))
            nk, n, k = self.nk, self.n, 0
            mats = []
            for r, c in ((nk, nk), (nk, ny), (n, nk), (n, ny)):
                mats.append(ca.reshape(p[k:k + r * c], r, c))
                k += r * c
            P = p[k:k + len(self.P)]
            h, wc, kf = p[k + len(self.P)], p[k + len(self.P) + 1], p[k + len(self.P) + 2]
            kin, kin_lib = self._kinematics()
            z_next, rec = self._zoh(z, lambda i: u[6 * i:6 * i + 6], u[na:], tuple(mats),
                                    P, h, wc, kf, int(substeps), kinematics=kin)
            step = ca.Function(f"aris_zoh_{nk}_{ny}_{n}_{substeps}", [z, u, p],
                               [z_next, rec], ["z", "u", "p"], ["z_next", "record"])
            libraries = self.plant.info["_libraries"]
            link = list(dict.fromkeys(libraries[k] for k in ("rhs", "outputs"))) + kin_lib
            cache[shape] = compile_run(step, link=link)
        return cache[shape]

    def _kinematics(self):
        """The right-hand side's kinematic half ``x → ẋ[0:6]`` (the pose's rates from the
        twist: no dynamics, no parameters) compiled, and its library as a list; (None, [])
        when it cannot be (the step then evaluates RK4's first stage in full)."""
        from ..numerics.codegen import compile_function, library_path

        src = self.source_plant.rhs
        x = ca.SX.sym("x", 12)
        args = [x] + [ca.SX.sym(f"a{i}", src.sparsity_in(i)) for i in range(1, src.n_in())]
        try:
            kin = ca.Function("aris_kinematics", [x], [src(*args)[0:6]], ["x"], ["qdot"],
                              {"cse": True})
        except RuntimeError:  # the kinematic half depends on more than the state
            return None, []
        fc = compile_function(kin, jacobian=False)
        if fc is kin:
            return None, []
        return fc, [library_path(kin, jacobian=False)]

    def stator_samples(self, a_fun, t, substeps: int = 1, params=None) -> np.ndarray:
        """The stator's acceleration at every sample's :func:`_stator_times` (the same
        CasADi expressions :meth:`zoh_step` evaluates): (6 · 3 ``substeps``, len(t)).
        ``a_fun(t, p)`` with ``params`` ``p`` when given, else ``a_fun(t)``."""
        ts = ca.MX.sym("t")
        times = _stator_times(ts, float(self.K.dt), substeps)
        if params is None:
            fn = ca.Function("stator_samples", [ts], [ca.vertcat(*map(a_fun, times))])
            return np.array(fn.map(len(t))(np.reshape(t, (1, -1))))
        ps = ca.MX.sym("p", len(params))
        fn = ca.Function("stator_samples", [ts, ps],
                         [ca.vertcat(*(a_fun(tt, ps) for tt in times))])
        return np.array(fn.map(len(t))(np.reshape(t, (1, -1)), params))

    def collect(self, t_grid, Z, a_fun, records=None) -> ClosedLoopRun:
        """The run from its states ``Z`` (N × nz); ``records`` (:meth:`record` columns of
        the first samples, as the sampled step returns them) are used as they are and only
        the remaining samples evaluated."""
        if not np.all(np.isfinite(Z)):
            raise ArisError("the closed-loop run produced non-finite values")
        z = ca.MX.sym("z", self.N)
        t = ca.MX.sym("t")
        x, _, f = self.split(z)
        a_s = a_fun(t)
        _, _, out = self.plant_terms(x, f, a_s)
        fn = ca.Function("collect", [z, t], [self.record(out, f, a_s)])
        k = 0 if records is None else records.shape[1]
        rest = np.array(fn.map(len(t_grid) - k)(Z[k:].T, t_grid[k:].reshape(1, -1)))
        R = rest if records is None else np.hstack([records, rest])
        n = self.n
        A_, G_, F_, T_, S_ = R[0:6], R[6:6 + n], R[6 + n:6 + 2 * n], R[6 + 2 * n], R[7 + 2 * n:]
        return ClosedLoopRun(t=t_grid, z=Z, stator=S_.T, flotor_acc=A_.T, gaps=G_.T,
                             forces=F_.T, min_transmission=float(T_.min()),
                             sampled=self.sampled)


def _stator_times(t, h: float, substeps: int) -> list:
    """The times within the sample from ``t`` at which the zero-order-hold step needs the
    stator's acceleration: for each RK4 substep (length ``h / substeps``) its start,
    middle and end, computed as the step computes them."""
    hs = h / substeps
    out = []
    for j in range(substeps):
        t0 = j * hs
        out += [t + t0, t + t0 + hs / 2, t + t0 + hs]
    return out


def stator_function(stator, t_grid):
    if callable(stator):
        return stator
    S = np.asarray(stator, float)
    interp = ca.interpolant("stator", "linear", [t_grid], S.T.ravel(order="F"))
    return lambda t: interp(ca.fmin(ca.fmax(t, t_grid[0]), t_grid[-1]))


@renamed_keywords(k="stiffness", c="damping")
def simulate_closed_loop(plant, dp: DesignPlant, K, t_grid, stator, z0=None, *, stiffness=None,
                         damping=None, substeps: int = 1, rtol: float = 1e-6, atol: float = 1e-10,
                         noise=None, compiled: bool = True,
                         loop: str | None = None) -> ClosedLoopRun:
    """Run the nonlinear closed loop.

    Parameters
    ----------
    plant : ArisPlant
    dp : DesignPlant
        For the coil data and the measurement order.
    K : control.StateSpace
        Physical controller (``dp.to_physical``), continuous or discrete (``K.dt > 0``: the
        sampled loop with a zero-order hold; ``t_grid`` must then be its sample times).
    t_grid : array (N,)
        Output times, s (uniform).
    stator : callable ``t (casadi MX) → 6-vector`` or array (N, 6)
        Stator acceleration (ft/s², rad/s²); an array is interpolated linearly on t_grid.
    z0 : array, optional
        Initial augmented state (default: rest at home).
    stiffness, damping : float or array (6n,), optional
        Joint stiffness, lbf·ft/rad, and damping, lbf·ft·s/rad (default: the model's).
    noise : array (N − 1, n_measurements), optional
        Sampled loop: measurement noise added at each sample (heads' axes ft/s², gaps ft).
    compiled : bool
        Sampled loop: the plant as compiled C when a compiler exists.
    loop : {"compiled", "mapaccum"}
        Sampled loop with a compiled plant: ``"compiled"`` runs the whole step as C with
        its loop (:meth:`NonlinearLoop.compiled_run`, one call per run); ``"mapaccum"`` the
        step in CasADi's MX virtual machine, in chunks of one ``mapaccum`` (the path before
        it; the same arithmetic).  Default :data:`DEFAULT_LOOP`.  Without a compiled plant
        the loop is ``"mapaccum"``.
    """
    loop = _loop(loop)
    t_grid = np.asarray(t_grid, float)
    sampled = K.dt not in (0, None)
    L = NonlinearLoop(plant, dp, K, stiffness, damping, compiled=compiled and sampled)
    z0 = np.zeros(L.N) if z0 is None else np.asarray(z0, float)
    a_fun = stator_function(stator, t_grid)
    z = ca.MX.sym("z", L.N)
    t = ca.MX.sym("t")
    if not sampled:
        opts = {"abstol": atol, "reltol": rtol, "max_num_steps": 10 ** 6}
        F = ca.integrator("closed_loop", "cvodes", {"x": z, "t": t, "ode": L.zdot(z, a_fun(t))},
                          float(t_grid[0]), [float(v) for v in t_grid[1:]], opts)
        Z = np.hstack([z0.reshape(-1, 1), np.array(F(x0=z0)["xf"])]).T
    else:
        h = float(K.dt)
        if np.max(np.abs(np.diff(t_grid) - h)) > 1e-9 * max(1.0, h):
            raise ArisError("the sampled loop's output grid must be its sample times")
        ny = len(dp.measurement_names)
        M = len(t_grid) - 1
        Nn = np.zeros((M, ny)) if noise is None else np.asarray(noise, float)
        run = L.compiled_run(substeps) if loop == "compiled" else None
        if run is not None:  # the whole step in C, one call
            A = L.stator_samples(a_fun, t_grid[:-1], substeps)
            Zs, recs = run(z0, np.vstack([A, Nn.T]), L.run_parameters())
        else:
            # the step returns what collect keeps of each sample; chunks of one mapaccum
            nz = ca.MX.sym("noise", ny)
            step = ca.Function("zoh_step", [z, t, nz],
                               list(L.zoh_step(z, t, a_fun, nz, substeps, record=True)))
            Zs, (recs,) = run_chunked(step, z0, [t_grid[:-1].reshape(1, -1), Nn.T])
        Z = np.hstack([z0.reshape(-1, 1), Zs]).T
        return L.collect(t_grid, Z, a_fun, recs)
    return L.collect(t_grid, Z, a_fun)


def measurement_noise(dp: DesignPlant, n_samples: int, dt: float, seed: int = 1) -> np.ndarray:
    """White measurement noise at the design plant's densities, sampled every ``dt``
    (std = density · √(1/(2 dt)) for a one-sided density): (n_samples, n_measurements)."""
    n_heads = len(dp.sensors.accelerometer_noise)
    dens = np.r_[np.repeat(np.asarray(dp.sensors.accelerometer_noise, float), 3),
                 np.full(len(dp.measurement_names) - 3 * n_heads, dp.sensors.gap_noise)]
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n_samples, len(dens))) * dens * math.sqrt(0.5 / dt)


@renamed_keywords(k="stiffness", c="damping")
def pose_robustness(plant, dp: DesignPlant, Kc, *, stiffness=None, damping=None,
                    translation: float = 0.02, rotation: float = 0.005) -> dict:
    """Stability of the nonlinear loop linearized away from home.

    The continuous loop's Jacobian ``∂ż/∂z`` (exact, CasADi AD of the nonlinear plant) at
    rest at 12 poses — ±``translation`` (ft) along x, y, z and ±``rotation`` (rad) about
    roll, pitch, yaw — where the linkages' geometry, and so the plant, differ from the
    design model.  A controller that only works at home (one that cancels the umbilicals'
    stiffness, say) shows up here as a positive real part.

    Returns
    -------
    dict
        ``max_real_part`` (1/s, worst over the poses), ``worst_pose`` (axis and offset),
        ``per_pose`` (list of ``[axis, offset, max real part]``), ``home`` (at home).
    """
    L = NonlinearLoop(plant, dp, Kc, stiffness, damping)
    z = ca.MX.sym("z", L.N)
    J = ca.Function("loop_jacobian", [z], [ca.jacobian(L.zdot(z, ca.DM.zeros(6)), z)])

    def worst(z0):
        return float(np.linalg.eigvals(np.array(J(z0))).real.max())
    per = []
    for a in range(6):
        for sgn in (-1.0, 1.0):
            z0 = np.zeros(L.N)
            z0[a] = sgn * (translation if a < 3 else rotation)
            per.append([AXES[a], float(z0[a]), worst(z0)])
    w = max(per, key=lambda r: r[2])
    return {"max_real_part": w[2], "worst_pose": w[:2], "per_pose": per,
            "home": worst(np.zeros(L.N)), "translation_ft": translation,
            "rotation_rad": rotation}


def inertial_start(t, stator) -> np.ndarray:
    """The rack's starting state (12: pose, twist relative to the stator) for a stator
    acceleration record: the rack at rest in inertial space while the stator moves, i.e.
    minus the stator's own velocity and displacement at ``t[0]`` — both integrated from the
    record with their means removed, so that the station has no net drift.  Starting the
    rack at rest *relative* to the stator instead gives it the record's arbitrary initial
    velocity, a steady drift across the rattle space."""
    from scipy.integrate import cumulative_trapezoid

    t = np.asarray(t, float)
    a = np.asarray(stator, float)
    span = t[-1] - t[0]

    def time_mean(y):  # the record's time average (trapezoid), not the samples' mean
        return np.trapezoid(y, t, axis=0) / span
    vel = cumulative_trapezoid(a, t, axis=0, initial=0.0)
    vel -= time_mean(vel)
    disp = cumulative_trapezoid(vel, t, axis=0, initial=0.0)
    disp -= time_mean(disp)
    x0 = np.zeros(12)
    x0[:6] = -disp[0]
    x0[6:] = -vel[0]
    return x0


# --------------------------------------------------------------------------- sine dwell
def _steady_state(A, B, axis, amp, omega):
    """Periodic steady state at t = 0 of the linear loop ``ż = A z + B a_s``
    (:func:`closed_loop_matrices`, continuous controller) for a_s = amp sin(ωt) on
    ``axis``; also used to start the sampled loop."""
    Xc = np.linalg.solve(1j * omega * np.eye(A.shape[0]) - A, B[:, axis] * amp)
    return np.imag(Xc)  # x(t) = Im(Xc e^{jωt})


def dwell_amplitude(f_hz: float, axis: int, amplitude_ft: float) -> float:
    """Stator acceleration amplitude for a dwell: the relative motion ``amplitude_ft`` (ft or
    rad) at the dwell frequency, at most 1 ft/s² (rad/s²)."""
    return min(amplitude_ft * (2 * math.pi * f_hz) ** 2, 1.0)


def _tustin_map(Kc, Kd):
    """``(M, N)`` with ``x_d = M x_c + N y`` the state of ``Kd`` (Kc by Tustin, as
    :func:`aris_ctrl.design.loop.discretize`) that matches ``Kc``'s state ``x_c`` with input
    ``y``: ``M = I − A h/2``, ``N = −(h/2) B``; None when ``Kd`` is not ``Kc``'s Tustin
    realization."""
    h = float(Kd.dt)
    A, B = np.asarray(Kc.A), np.asarray(Kc.B)
    ima = np.eye(A.shape[0]) - 0.5 * h * A
    if A.shape != np.asarray(Kd.A).shape or not np.allclose(
            np.linalg.solve(ima, np.eye(A.shape[0]) + 0.5 * h * A), Kd.A, rtol=1e-9, atol=1e-12):
        return None
    return ima, -0.5 * h * B


DWELL_GROWTH_LIMIT = 1e6
"""Largest growth ``exp(σ_max T)`` of the linearized closed loop over a continuous dwell of
``T`` seconds for which the nonlinear dwell is still integrated (:class:`DwellRunner`)."""


def _dwell_stator(t, p):
    """A dwell's stator acceleration at ``t`` (s): ``p = [f (Hz), amplitudes (6)]``."""
    return p[1:] * ca.sin(2 * math.pi * p[0] * t)


class DwellRunner:
    """Sine dwells of one controller on the nonlinear loop, from one integrator.

    The loop is built once, with the dwell's frequency and stator amplitudes as parameters
    and time counted in periods (continuous controller: one CVODES integrator; sampled: one
    zero-order-hold step, mapped over the samples), so each further dwell costs only its
    integration.  Every dwell starts in the linear loop's periodic steady state (the sampled
    controller's state from the continuous one through the Tustin relation) and is measured
    over its last whole period.

    Parameters
    ----------
    plant, dp : the nonlinear plant and the design plant.
    K : control.StateSpace
        Physical controller, continuous or discrete.
    Kc : control.StateSpace, optional
        The continuous controller ``K`` was sampled from (for the starting state); default K.
    periods : float
        Length of each dwell, in periods (≥ 2: one to settle, one to measure).
    points_per_period : int
        Output points per period (continuous loop).
    compiled : bool
        Sampled loop: the plant as compiled C when a compiler exists (false: interpreted,
        e.g. for a perturbed model whose C is not cached).
    loop : {"compiled", "mapaccum"}
        Sampled loop: the whole step in C or in a ``mapaccum`` (see
        :func:`simulate_closed_loop`).
    """

    @renamed_keywords(k="stiffness", c="damping")
    def __init__(self, plant, dp, K, *, Kc=None, periods: float = 2.0,
                 points_per_period: int = 64, stiffness=None, damping=None,
                 compiled: bool = True, loop: str | None = None):
        loop = _loop(loop)
        self.dp, self.K = dp, K
        self.Kc = Kc if Kc is not None else K
        self.periods = float(periods)
        self.sampled = K.dt not in (0, None)
        self.L = NonlinearLoop(plant, dp, K, stiffness, damping, compiled=compiled and self.sampled)
        L = self.L
        self._A, self._B, _, _ = closed_loop_matrices(dp, self.Kc)  # the starting states
        self._growth_rate = float(np.linalg.eigvals(self._A).real.max())  # 1/s
        z = ca.MX.sym("z", L.N)
        p = ca.MX.sym("p", 7)  # [f (Hz), stator amplitudes (6)]
        tau = ca.MX.sym("tau")  # periods
        if not self.sampled:
            a_s = p[1:] * ca.sin(2 * math.pi * tau)
            ode = L.zdot(z, a_s) / p[0]
            npts = int(round(self.periods * points_per_period))
            self.tau = np.linspace(0.0, self.periods, npts + 1)
            self._F = ca.integrator("dwell", "cvodes", {"x": z, "p": p, "t": tau, "ode": ode},
                                    0.0, [float(v) for v in self.tau[1:]],
                                    {"abstol": 1e-10, "reltol": 1e-7, "max_num_steps": 10 ** 6})
        else:
            t = ca.MX.sym("t")
            ny = len(dp.measurement_names)

            self._run = L.compiled_run() if loop == "compiled" else None
            self._step = ca.Function("dwell_step", [z, t, p], [
                L.zoh_step(z, t, lambda tt: _dwell_stator(tt, p), ca.DM.zeros(ny))])
            self._maps = {}
            G = dp.linear
            outs, ins = list(G.output_labels), list(G.input_labels)
            mi = [outs.index(m) for m in dp.measurement_names]
            fi = [ins.index(f"f_act{j + 1}") for j in range(L.n)]
            self._Cy, self._Dyf = G.C[mi], G.D[np.ix_(mi, fi)]  # y = Cy x + Dyf f (a_s = 0)
            self._tustin = _tustin_map(self.Kc, K)
            self._ny = ny

    def _check_growth(self, f_hz: float) -> None:
        """Refuse a continuous dwell that cannot end: when the linearized closed loop grows
        by more than :data:`DWELL_GROWTH_LIMIT` over the dwell (``σ_max · periods / f``),
        the nonlinear run diverges, and CVODES spends minutes in ever smaller steps at NaN
        before it says so (seen in Monte-Carlo samples at unstable corners: > 30 min)."""
        T = self.periods / f_hz
        if self._growth_rate * T > math.log(DWELL_GROWTH_LIMIT):
            raise ArisError(
                f"continuous dwell at {f_hz:g} Hz not run: the linearized closed loop is "
                f"unstable (largest real part {self._growth_rate:+.3g} 1/s) and would grow "
                f"by e^{self._growth_rate * T:.0f} over the dwell's {T:g} s")

    def __call__(self, f_hz: float, axis: int, amp: float,
                 offset=None) -> tuple[complex, ClosedLoopRun]:
        """Measured ``T_axis,axis(f)`` (complex) and the run, for the stator acceleration
        ``amp · sin(2π f t)`` on ``axis`` (0–5: x, y, z, roll, pitch, yaw); ``offset``
        (6: ft, rad), optional, is added to the starting pose (an operating pose away from
        home)."""
        omega = 2 * math.pi * f_hz
        av = np.zeros(6)
        av[axis] = amp
        pv = np.r_[f_hz, av]
        zc = _steady_state(self._A, self._B, axis, amp, omega)
        if offset is not None:
            zc[:6] += np.asarray(offset, float)
        L, recs = self.L, None
        if not self.sampled:
            self._check_growth(f_hz)
            z0 = zc
            Z = np.hstack([z0.reshape(-1, 1), np.array(self._F(x0=z0, p=pv)["xf"])]).T
            t_grid = self.tau / f_hz
        else:
            h = float(self.K.dt)
            nkc = int(np.asarray(self.Kc.A).shape[0])
            if self._tustin is None:  # no state correspondence: the controller at rest
                xk = np.zeros(L.nk)
            else:
                y0 = self._Cy @ zc[:12] + self._Dyf @ zc[12 + nkc:]
                xk = self._tustin[0] @ zc[12:12 + nkc] + self._tustin[1] @ y0
            z0 = np.concatenate([zc[:12], xk, zc[12 + nkc:]])
            M = max(int(round(self.periods / f_hz / h)), 8)
            t_grid = np.arange(M + 1) * h
            if self._run is not None:  # the whole step in C, one call
                A = L.stator_samples(_dwell_stator, t_grid[:-1], params=pv)
                Zs, recs = self._run(z0, np.vstack([A, np.zeros((self._ny, M))]),
                                     L.run_parameters())
            else:
                if M not in self._maps:
                    self._maps[M] = self._step.mapaccum("dwell_run", M)
                Zs = np.array(self._maps[M](z0, t_grid[:-1].reshape(1, -1), pv))
            Z = np.hstack([z0.reshape(-1, 1), Zs]).T

        def stator(t):
            return ca.DM(av) * ca.sin(omega * t)
        run = L.collect(t_grid, Z, stator, recs)
        T = 1.0 / f_hz
        sel = run.t >= run.t[-1] - T - 1e-9 * T  # the last whole period
        tt, yy = run.t[sel], run.flotor_acc[sel, axis]
        e = np.exp(-1j * omega * tt)
        w = np.ones_like(tt)
        w[0] = w[-1] = 0.5  # trapezoid over a whole period
        Y = 2 * np.sum(w * yy * e) / np.sum(w)
        U = 2 * np.sum(w * amp * np.sin(omega * tt) * e) / np.sum(w)
        return Y / U, run


@renamed_keywords(k="stiffness", c="damping")
def sine_dwell(plant, dp, K, f_hz: float, axis: int, *, amplitude_ft: float = 0.005,
               periods: float = 2.0, points_per_period: int = 64, stiffness=None, damping=None,
               Kc=None) -> tuple[complex, ClosedLoopRun]:
    """Measured transmissibility ``T_axis,axis(f)`` (complex) and the run, for one dwell
    (:class:`DwellRunner`; ``Kc`` gives the starting state of a discrete ``K``)."""
    runner = DwellRunner(plant, dp, K, Kc=Kc, periods=periods,
                         points_per_period=points_per_period, stiffness=stiffness, damping=damping)
    return runner(f_hz, axis, dwell_amplitude(f_hz, axis, amplitude_ft))


# --------------------------------------------------------------------------- the job
def broadband_inputs(dp: DesignPlant, Kd, validation, duration: float | None = None) -> dict:
    """The broadband run's inputs: sample times ``t``, stator acceleration ``S`` (ISS-like,
    or the design's tabulated series), sensor noise ``noise`` at the design plant's
    densities, and the inertial starting state ``z0`` (:func:`inertial_start`)."""
    from .requirements import iss_like_stator_acceleration, load_stator_series

    v = validation
    h = float(Kd.dt)
    T = v.duration_s if duration is None else duration
    t = np.arange(int(round(T / h)) + 1) * h
    if v.spectrum == "iss":
        S = iss_like_stator_acceleration(t, factor=v.spectrum_factor, seed=v.seed)
    else:
        S = load_stator_series(v.spectrum, t)
    z0 = np.zeros(12 + np.asarray(Kd.A).shape[0] + dp.n_act)
    z0[:12] = inertial_start(t, S)
    return {"t": t, "S": S, "noise": measurement_noise(dp, len(t) - 1, h, seed=v.seed + 1),
            "z0": z0}


@renamed_keywords(k="stiffness", c="damping")
def broadband_run(plant, dp: DesignPlant, Kd, validation, *, stiffness=None, damping=None,
                  duration: float | None = None, compiled: bool = True,
                  loop: str | None = None) -> ClosedLoopRun:
    """The validation's broadband run of the sampled loop: ``duration`` s (default the
    design's ``duration_s``) of :func:`broadband_inputs`.

    Parameters
    ----------
    plant, dp : the nonlinear plant and the design plant.
    Kd : control.StateSpace
        The sampled physical controller.
    validation : designfile.ValidationSpec
    duration : float, optional
        s.
    compiled : bool
        The plant as compiled C when a compiler exists.
    loop : {"compiled", "mapaccum"}
        See :func:`simulate_closed_loop`.
    """
    inp = broadband_inputs(dp, Kd, validation, duration)
    return simulate_closed_loop(plant, dp, Kd, inp["t"], inp["S"], inp["z0"],
                                stiffness=stiffness, damping=damping, noise=inp["noise"],
                                compiled=compiled, loop=loop)


@renamed_keywords(k="stiffness", c="damping")
def validate_design(plant, dp: DesignPlant, Kc, Kd, spec, stiffness=None, damping=None,
                    axes=range(6), progress=None) -> ValidationResult:
    """Validate one design on the nonlinear plant.

    * Sine dwells on every axis at the design file's frequencies: the continuous loop at
      every frequency (two periods, from the linear steady state), the sampled loop at those
      ≥ 1 Hz (four periods; below, a dwell is 10⁵ samples and the continuous loop already
      shows the plant's nonlinearity).
    * A broadband run of the sampled loop at the controller's rate: the ISS-like stator
      acceleration (or the design's tabulated series) and the sensors' noise.

    Parameters
    ----------
    plant : ArisPlant
    dp : DesignPlant
    Kc, Kd : control.StateSpace
        The physical controller, continuous and sampled.
    spec : DesignSpec
        For ``[validation]`` and ``[limits]``.
    stiffness, damping : float or array (6n,), optional
        Joint stiffness, lbf·ft/rad, and damping, lbf·ft·s/rad (default: the model's).
    axes : iterable of int
        The axes to dwell on.
    progress : callable, optional
        Called as ``progress(label)`` after each run (a progress bar's update).

    Returns
    -------
    ValidationResult
    """
    v = spec.validation
    freqs = list(v.frequencies_hz)
    t0 = time.perf_counter()
    robustness = pose_robustness(plant, dp, Kc, stiffness=stiffness, damping=damping,
                                 translation=v.amplitude_ft * 4, rotation=v.amplitude_ft * 2)
    if progress is not None:
        progress("robustness over the rattle space")
    t1 = time.perf_counter()
    Tn = np.full((len(freqs), 6), np.nan)
    Ts = np.full((len(freqs), 6), np.nan) if v.sampled else None
    margins = {"max_gap_ft": 0.0, "max_force_lbf": 0.0, "min_transmission": 1.0}
    cont = DwellRunner(plant, dp, Kc, periods=max(2.0, v.periods), stiffness=stiffness,
                       damping=damping)
    samp = DwellRunner(plant, dp, Kd, Kc=Kc, periods=max(4.0, v.periods), stiffness=stiffness,
                       damping=damping) if v.sampled and max(freqs) >= 1.0 else None
    for i, fz in enumerate(freqs):
        for a in axes:
            amp = dwell_amplitude(fz, a, v.amplitude_ft)
            T, run = cont(fz, a, amp)
            Tn[i, a] = 20 * math.log10(abs(T))
            _merge(margins, run)
            if samp is not None and fz >= 1.0:
                T, run = samp(fz, a, amp)
                Ts[i, a] = 20 * math.log10(abs(T))
                _merge(margins, run)
            if progress is not None:
                progress(f"dwell {fz:g} Hz {AXES[a]}")
    lin_c = 20 * np.log10(dp.transmissibility(Kc, freqs))
    lin_d = 20 * np.log10(dp.transmissibility(Kd, freqs))
    margins = _finish_margins(margins, spec)
    res = ValidationResult(freqs_hz=freqs,
                           transmissibility_db={"continuous": Tn, "sampled": Ts},
                           linear_db={"continuous": lin_c, "sampled": lin_d}, margins=margins,
                           robustness=robustness)
    t2 = time.perf_counter()
    res.times_s = {"robustness": t1 - t0, "dwells": t2 - t1}
    if v.duration_s > 0:
        run = broadband_run(plant, dp, Kd, v, stiffness=stiffness, damping=damping)
        res.broadband = run
        m = {"max_gap_ft": 0.0, "max_force_lbf": 0.0, "min_transmission": 1.0}
        _merge(m, run)
        res.broadband_margins = _finish_margins(m, spec)
        res.times_s["broadband"] = time.perf_counter() - t2
        res.times_s["broadband_simulated_s"] = float(run.t[-1])
        if progress is not None:
            progress("broadband")
    return res


def _merge(m, run):
    m["max_gap_ft"] = max(m["max_gap_ft"], float(np.abs(run.gaps).max()))
    m["max_force_lbf"] = max(m["max_force_lbf"], float(np.abs(run.forces).max()))
    m["min_transmission"] = min(m["min_transmission"], run.min_transmission)


def _finish_margins(m, spec):
    m["rattle_space_ft"] = spec.rattle_space
    m["rattle_margin"] = 1.0 - m["max_gap_ft"] / spec.rattle_space
    m["force_limit_lbf"] = spec.force_limit
    m["force_margin"] = 1.0 - m["max_force_lbf"] / spec.force_limit
    m["full_extension"] = bool(m["min_transmission"] < TRANSMISSION_LIMIT)
    return m
