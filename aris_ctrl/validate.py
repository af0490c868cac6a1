"""Closed-loop validation on the nonlinear plant (CasADi, no Python in the inner loop).

The augmented state is ``z = [x (12, the plant's); x_K (the controller's); f (n, coil
forces)]``.  The measurements come from the nonlinear plant's own outputs (``accel``: the
heads' absolute acceleration, ``gap``: the coil gaps), the controller is a set of constant
matrices inside the CasADi graph, and each coil is a first-order lag to its force.

* **Continuous controller** — one CVODES call (BDF, Newton; the controller's fast poles make
  the loop stiff) returns the whole output grid.
* **Sampled controller** — zero-order hold: one sample period per step, the plant integrated by
  ``substeps`` RK4 steps with the coil forces exact (exponential response to the held
  command), the controller's difference equation, all in one ``Function.mapaccum`` over the
  samples: still no Python per step.

The stator disturbance enters as the plant inputs ``as_x … als_z``: a sine dwell on one axis,
or a tabulated series (``casadi.interpolant``) — from a file or synthetic ISS-like
(:func:`aris_ctrl.requirements.iss_like_stator_acceleration`).  Each run reports the
rattle-space margin (largest gap vs the limit), the coil forces vs their limit, and the
smallest linkage transmission ``cos Q2 cos Q3`` (full extension at 0; flagged below 0.05).

Transmissibility (stator → flotor acceleration, per axis) is measured by sine dwell: the
run starts from the linear loop's periodic steady state (so no slow transient), and the
flotor's acceleration (the plant's ``udot`` plus the stator's) is projected on the dwell
frequency over whole periods.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .design_plant import AXES, DesignPlant
from .errors import ArisError

__all__ = ["ClosedLoopRun", "ValidationResult", "closed_loop_matrices", "simulate_closed_loop",
           "sine_dwell", "validate_design", "TRANSMISSION_LIMIT"]

TRANSMISSION_LIMIT = 0.05
_STATOR = ("as_x", "as_y", "as_z", "als_x", "als_y", "als_z")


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

    def summary(self) -> dict:
        return {"freqs_hz": self.freqs_hz, "axes": list(AXES),
                "nonlinear_db": {k: (None if v is None else np.asarray(v).tolist())
                                 for k, v in self.transmissibility_db.items()},
                "linear_db": {k: np.asarray(v).tolist() for k, v in self.linear_db.items()},
                "dwell_margins": self.margins, "broadband_margins": self.broadband_margins}


# --------------------------------------------------------------------------- linear loop
def closed_loop_matrices(dp: DesignPlant, K) -> tuple:
    """The linear closed loop in the validation's state order ``[x, x_K, f]``:
    ``ż = A z + B a_s`` (continuous controller), with ``C`` giving the flotor acceleration."""
    G = dp.linear
    ins = list(G.input_labels)
    outs = list(G.output_labels)
    n = dp.n_act
    fi = [ins.index(f"f_act{k + 1}") for k in range(n)]
    si = [ins.index(s) for s in _STATOR]
    mi = [outs.index(m) for m in dp.measurement_names]
    ai = [outs.index(a) for a in ("acc_x", "acc_y", "acc_z", "alpha_x", "alpha_y", "alpha_z")]
    A, B, C, D = G.A, G.B, G.C, G.D
    Ak, Bk, Ck, Dk = K.A, K.B, K.C, K.D
    nk = Ak.shape[0]
    wc, kf = dp.actuators.omega, dp.actuators.force_per_ampere
    Cy, Dyf, Dys = C[mi], D[np.ix_(mi, fi)], D[np.ix_(mi, si)]
    N = 12 + nk + n
    Acl = np.zeros((N, N))
    Bcl = np.zeros((N, 6))
    Acl[:12, :12] = A
    Acl[:12, 12 + nk:] = B[:, fi]
    Bcl[:12] = B[:, si]
    Acl[12:12 + nk, :12] = Bk @ Cy
    Acl[12:12 + nk, 12:12 + nk] = Ak
    Acl[12:12 + nk, 12 + nk:] = Bk @ Dyf
    Bcl[12:12 + nk] = Bk @ Dys
    # ḟ = ωc (kf i − f), i = Ck xK + Dk y
    Acl[12 + nk:, :12] = wc * kf * Dk @ Cy
    Acl[12 + nk:, 12:12 + nk] = wc * kf * Ck
    Acl[12 + nk:, 12 + nk:] = wc * (kf * Dk @ Dyf - np.eye(n))
    Bcl[12 + nk:] = wc * kf * Dk @ Dys
    Ca = np.zeros((6, N))
    Ca[:, :12] = C[ai]
    Ca[:, 12 + nk:] = D[np.ix_(ai, fi)]
    Da = D[np.ix_(ai, si)]
    return Acl, Bcl, Ca, Da


# --------------------------------------------------------------------------- nonlinear loop
def _params(plant, k, c):
    kd, cd, _, _ = plant.default_parameters()
    k = kd if k is None else np.broadcast_to(np.asarray(k, float), kd.shape)
    c = cd if c is None else np.broadcast_to(np.asarray(c, float), cd.shape)
    return ca.DM(k), ca.DM(c), ca.DM([0.0, 0.0, 0.0]), 0.0


def _loop_pieces(plant, dp, k, c):
    n = plant.n_act
    pk, pc, prd, pfr = _params(plant, k, c)

    def plant_terms(x, f, a_s):
        w = ca.vertcat(f, ca.MX.zeros(6), a_s)
        xdot = plant.rhs(x, w, pk, pc, prd, pfr)
        out = plant.outputs(x, w, pk, pc, prd, pfr)
        y = ca.vertcat(out[9], out[10])  # accel (heads), gap
        return xdot, y, out
    return n, plant_terms


def simulate_closed_loop(plant, dp: DesignPlant, K, t_grid, stator, z0=None, *, k=None,
                         c=None, substeps: int = 1, rtol: float = 1e-6,
                         atol: float = 1e-10) -> ClosedLoopRun:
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
    k, c : joint stiffness and damping (default: the model's).
    """
    t_grid = np.asarray(t_grid, float)
    n, plant_terms = _loop_pieces(plant, dp, k, c)
    Ak, Bk, Ck, Dk = (np.asarray(M, float) for M in (K.A, K.B, K.C, K.D))
    nk = Ak.shape[0]
    N = 12 + nk + n
    z0 = np.zeros(N) if z0 is None else np.asarray(z0, float)
    wc, kf = dp.actuators.omega, dp.actuators.force_per_ampere
    if callable(stator):
        a_fun = stator
    else:
        S = np.asarray(stator, float)
        interp = ca.interpolant("stator", "linear", [t_grid], S.T.ravel(order="F"))

        def a_fun(t):
            return interp(ca.fmin(ca.fmax(t, t_grid[0]), t_grid[-1]))
    sampled = K.dt not in (0, None)
    z = ca.MX.sym("z", N)
    t = ca.MX.sym("t")
    x, xk, f = z[:12], z[12:12 + nk], z[12 + nk:]
    if not sampled:
        a_s = a_fun(t)
        xdot, y, _ = plant_terms(x, f, a_s)
        i_cmd = ca.mtimes(ca.DM(Ck), xk) + ca.mtimes(ca.DM(Dk), y)
        zdot = ca.vertcat(xdot, ca.mtimes(ca.DM(Ak), xk) + ca.mtimes(ca.DM(Bk), y),
                          wc * (kf * i_cmd - f))
        opts = {"abstol": atol, "reltol": rtol, "max_num_steps": 10 ** 7}
        F = ca.integrator("closed_loop", "cvodes", {"x": z, "t": t, "ode": zdot},
                          float(t_grid[0]), [float(v) for v in t_grid[1:]], opts)
        Z = np.hstack([z0.reshape(-1, 1), np.array(F(x0=z0)["xf"])]).T
    else:
        h = float(K.dt)
        if np.max(np.abs(np.diff(t_grid) - h)) > 1e-9 * max(1.0, h):
            raise ArisError("the sampled loop's output grid must be its sample times")
        a_k = a_fun(t)
        _, y, _ = plant_terms(x, f, a_k)
        i_cmd = ca.mtimes(ca.DM(Ck), xk) + ca.mtimes(ca.DM(Dk), y)
        xk_next = ca.mtimes(ca.DM(Ak), xk) + ca.mtimes(ca.DM(Bk), y)
        f_inf = kf * i_cmd

        def f_at(tau):  # exact coil response to the held command
            return f_inf + (f - f_inf) * math.exp(-wc * tau) if isinstance(tau, float) else \
                f_inf + (f - f_inf) * ca.exp(-wc * tau)
        xs = x
        hs = h / substeps
        for j in range(substeps):
            t0 = j * hs
            k1 = plant_terms(xs, f_at(t0), a_fun(t + t0))[0]
            k2 = plant_terms(xs + hs / 2 * k1, f_at(t0 + hs / 2), a_fun(t + t0 + hs / 2))[0]
            k3 = plant_terms(xs + hs / 2 * k2, f_at(t0 + hs / 2), a_fun(t + t0 + hs / 2))[0]
            k4 = plant_terms(xs + hs * k3, f_at(t0 + hs), a_fun(t + t0 + hs))[0]
            xs = xs + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        step = ca.Function("zoh_step", [z, t], [ca.vertcat(xs, xk_next, f_at(h))])
        M = len(t_grid) - 1
        acc = step.mapaccum("zoh_run", M)
        Zs = np.array(acc(z0, t_grid[:-1].reshape(1, -1)))
        Z = np.hstack([z0.reshape(-1, 1), Zs]).T
    return _collect(plant, dp, K, t_grid, Z, a_fun, plant_terms, sampled)


def _collect(plant, dp, K, t_grid, Z, a_fun, plant_terms, sampled) -> ClosedLoopRun:
    nk = K.A.shape[0]
    z = ca.MX.sym("z", Z.shape[1])
    t = ca.MX.sym("t")
    x, f = z[:12], z[12 + nk:]
    a_s = a_fun(t)
    _, y, out = plant_terms(x, f, a_s)
    ud = out[8]
    acc = ud + a_s  # absolute: relative twist rate + stator (H / F axes at small angles)
    tau = ca.mmin(ca.fabs(out[2]))
    fn = ca.Function("collect", [z, t], [acc, out[10], f, tau, a_s])
    m = len(t_grid)
    A_, G_, F_, T_, S_ = (np.array(v) for v in fn.map(m)(Z.T, t_grid.reshape(1, -1)))
    if not np.all(np.isfinite(Z)):
        raise ArisError("the closed-loop run produced non-finite values")
    return ClosedLoopRun(t=t_grid, z=Z, stator=S_.T, flotor_acc=A_.T, gaps=G_.T, forces=F_.T,
                         min_transmission=float(T_.min()), sampled=sampled)


# --------------------------------------------------------------------------- sine dwell
def _steady_state(dp, K, axis, amp, omega):
    """Periodic steady state of the linear loop at t = 0 for a_s = amp sin(ωt) on ``axis``
    (continuous loop; also used to start the sampled loop)."""
    A, B, _, _ = closed_loop_matrices(dp, K)
    Xc = np.linalg.solve(1j * omega * np.eye(A.shape[0]) - A, B[:, axis] * amp)
    return np.imag(Xc)  # x(t) = Im(Xc e^{jωt})


def dwell_amplitude(f_hz: float, axis: int, amplitude_ft: float) -> float:
    """Stator acceleration amplitude for a dwell: the relative motion ``amplitude_ft`` (ft or
    rad) at the dwell frequency, at most 1 ft/s² (rad/s²)."""
    return min(amplitude_ft * (2 * math.pi * f_hz) ** 2, 1.0)


def sine_dwell(plant, dp, K, f_hz: float, axis: int, *, amplitude_ft: float = 0.005,
               periods: float = 2.0, points_per_period: int = 64, k=None, c=None,
               Kc=None) -> tuple[complex, ClosedLoopRun]:
    """Measured transmissibility ``T_axis,axis(f)`` (complex) and the run.

    ``K`` continuous or discrete; ``Kc`` (continuous) gives the starting state for a
    discrete ``K`` (default: K itself when continuous)."""
    omega = 2 * math.pi * f_hz
    amp = dwell_amplitude(f_hz, axis, amplitude_ft)
    sampled = K.dt not in (0, None)
    Kss = Kc if Kc is not None else K
    z0 = _steady_state(dp, Kss, axis, amp, omega) if not sampled else None
    if sampled:
        h = float(K.dt)
        steps = max(int(round(periods / f_hz / h)), 8)
        t_grid = np.arange(steps + 1) * h
        zc = _steady_state(dp, Kss, axis, amp, omega)
        # map the continuous controller's state to the discrete one is not possible in
        # general: start the plant and coils in steady state, the controller at rest
        nk = K.A.shape[0]
        nkc = Kss.A.shape[0]
        z0 = np.concatenate([zc[:12], np.zeros(nk), zc[12 + nkc:]])
    else:
        npts = int(round(periods * points_per_period))
        t_grid = np.linspace(0.0, periods / f_hz, npts + 1)

    def stator(t):
        return ca.vertcat(*[amp * ca.sin(omega * t) if j == axis else 0 for j in range(6)])
    run = simulate_closed_loop(plant, dp, K, t_grid, stator, z0, k=k, c=c)
    # project on the dwell frequency over the last whole period(s)
    T = 1.0 / f_hz
    sel = run.t >= run.t[-1] - math.floor((run.t[-1] - run.t[0]) / T + 1e-9) * T / (
        2 if sampled else 1) - 1e-12
    tt = run.t[sel]
    yy = run.flotor_acc[sel, axis]
    e = np.exp(-1j * omega * tt)
    w = np.ones_like(tt)
    w[0] = w[-1] = 0.5  # trapezoid over whole periods
    Y = 2 * np.sum(w * yy * e) / np.sum(w)
    U = 2 * np.sum(w * amp * np.sin(omega * tt) * e) / np.sum(w)
    return Y / U, run


# --------------------------------------------------------------------------- the job
def validate_design(plant, dp: DesignPlant, Kc, Kd, spec, k=None, c=None,
                    axes=range(6), max_dwell_s: float = 100.0) -> ValidationResult:
    """Sine dwells (continuous loop at every frequency, at most ``max_dwell_s`` long — it
    starts in the linear loop's steady state, so one period is enough; sampled loop at those
    ≥ 1 Hz, whose dwell is short) and a broadband ISS-like run of the sampled loop at the
    controller's rate (a tabulated input every few ms makes the variable-step integrator
    crawl; the fixed-step zero-order-hold loop does not mind)."""
    from .requirements import iss_like_stator_acceleration

    v = spec.validation
    freqs = list(v.frequencies_hz)
    Tn = np.full((len(freqs), 6), np.nan)
    Ts = np.full((len(freqs), 6), np.nan) if v.sampled else None
    margins = {"max_gap_ft": 0.0, "max_force_lbf": 0.0, "min_transmission": 1.0}
    for i, fz in enumerate(freqs):
        periods = max(1.0, min(v.periods, max_dwell_s * fz))  # one period at 0.01 Hz
        for a in axes:
            Tc, run = sine_dwell(plant, dp, Kc, fz, a, amplitude_ft=v.amplitude_ft,
                                 periods=periods, k=k, c=c)
            Tn[i, a] = 20 * math.log10(abs(Tc))
            _merge(margins, run)
            if Ts is not None and fz >= 1.0:
                Td, run = sine_dwell(plant, dp, Kd, fz, a, amplitude_ft=v.amplitude_ft,
                                     periods=max(v.periods, 4.0), k=k, c=c, Kc=Kc)
                Ts[i, a] = 20 * math.log10(abs(Td))
                _merge(margins, run)
    lin_c = 20 * np.log10(dp.transmissibility(Kc, freqs))
    lin_d = 20 * np.log10(dp.transmissibility(Kd, freqs))
    margins = _finish_margins(margins, spec)
    res = ValidationResult(freqs_hz=freqs,
                           transmissibility_db={"continuous": Tn, "sampled": Ts},
                           linear_db={"continuous": lin_c, "sampled": lin_d}, margins=margins)
    if v.duration_s > 0:
        fs = 1.0 / float(Kd.dt)
        t = np.arange(int(round(v.duration_s * fs)) + 1) / fs
        if v.spectrum == "iss":
            S = iss_like_stator_acceleration(t, factor=v.spectrum_factor, seed=v.seed)
        else:
            from .requirements import load_stator_series

            S = load_stator_series(v.spectrum, t)
        run = simulate_closed_loop(plant, dp, Kd, t, S, k=k, c=c)
        res.broadband = run
        m = {"max_gap_ft": 0.0, "max_force_lbf": 0.0, "min_transmission": 1.0}
        _merge(m, run)
        res.broadband_margins = _finish_margins(m, spec)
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
