"""Robust analysis of a design over its uncertainty set (:mod:`aris_ctrl.design.uncertainty`).

Two views of the same question — does the loop hold on the rack that will fly?

**Sampled** (:func:`sampled_analysis`): the nominal point, the corners of the box over the
design file's ``vertices`` and N seeded quasi-random samples.  Each member is linearized
exactly (:func:`linearize_member`: the design plant at the member's physical parameters,
CasADi AD, at the member's
operating pose held by the coils' static forces), given its coils (force constant,
bandwidth), accelerometer scale factor and extra loop delay (:func:`member_open_loop`,
:func:`delayed_sampled`, :func:`delayed_continuous`), and closed with the controller —
continuous and sampled (zero-order hold, the delay exact, fractional samples included).
Per member: the closed-loop poles' largest real part and smallest damping ratio, the
multiloop input disk margin (``control.disk_margins``), the transmissibility (stator →
flotor acceleration, per axis) at 0.001, 0.1 and 10 Hz and its peak over a dense grid.  The
worst case of every metric comes with the parameter vector that produced it.

**Guaranteed** (:func:`mu_analysis`): the structured singular value's upper bound (slycot
``ab13md``, as ``control.disk_margins`` calls it) for real parametric uncertainty written as
an LFT of the linear model at home (:func:`parametric_lft`).  Each parameter enters the
linear model exactly as a feedback of one of its own signals into another:

* flotor mass ``m = m₀ s_m``: a force ``−(s_m − 1) m₀ a`` at the mass centre, with ``a`` the
  flotor's absolute acceleration (the inertial force of the extra mass) — channels
  ``acc_x … acc_z`` → ``fd_x … fd_z``;
* flotor inertia ``I = I₀ s_I``: a torque ``−(s_I − 1) I₀ α`` — ``alpha_x … z`` →
  ``td_x … td_z``;
* umbilical u's stiffness ``k = k₀ s_k``: a force ``−(s_k − 1) k₀ δp`` at its flotor point r,
  ``δp = [I −[r]×] pose`` (its attachment's displacement), i.e. ``fd += f``, ``td += r × f``;
* coil force constant ``k_F s_c``: each coil's force ``f = s_c f₀`` (the lag's output).

About the centre ``c`` of each range with half-width ``r``, ``s = c + r δ`` with real
``|δ| ≤ 1``.  ``ab13md`` takes real blocks only as 1 × 1, so every component is its own δ
(the mass in x, y, z; each coil's gain; each umbilical's three directions): a superset of the
physical set, so μ is conservative, never optimistic.  Robust stability: ``μ_Δ(M₁₁(jω)) < 1``
for every ω ⇔ stable for every such δ (the loop is stable at the centre); ``1/max μ`` is the
factor by which the box may grow.  Robust performance adds a full complex 6 × 6 block on
``W_req · T`` (stator → flotor acceleration) with the requirement weight
:func:`requirement_weight`: ``μ_RP < 1`` ⇒ ``|T_ii(jω)| < 1/|W_req(jω)|`` on every axis for
every δ.  μ is computed on the continuous loop (the parameters perturb a continuous plant; the
hold and the extra delay are the sampled analysis's job).

:func:`check_requirements` turns the nominal margins, the sampled worst cases and μ into the
pass/fail list of issue 13 (:data:`REQUIREMENTS`).

References
----------
Doyle, J. C., "Analysis of feedback systems with structured uncertainties", IEE Proc. D 129,
1982.  Fan, M. K. H., Tits, A. L., Doyle, J. C., "Robustness in the presence of mixed
parametric uncertainty and unmodeled dynamics", IEEE Trans. Automatic Control 36, 1991
(the bound of ``ab13md``).  Zhou, K., Doyle, J. C., Glover, K., *Robust and Optimal Control*,
Prentice Hall 1996, ch. 9–11 (LFTs, parametric uncertainty, μ).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import control as ct
import numpy as np
import scipy.linalg

from ..conventions import AXES
from ..errors import ArisError
from . import margins as mg
from .plant import ACC_NAMES, with_acceleration_outputs
from .uncertainty import PerturbedPlant, UncertaintySet, perturb

__all__ = ["linearize_member", "holding_forces", "member_open_loop", "delayed_sampled",
           "delayed_continuous", "close_loop", "member_metrics", "sampled_analysis",
           "SampledRobustness", "member_loops", "parametric_lft", "ParametricLFT", "mu_bound",
           "mu_analysis",
           "requirement_weight", "check_requirements", "REQUIREMENTS", "TRANSMISSIBILITY_HZ",
           "dense_grid", "continuous_from_tustin", "stator_names", "loop_plant"]

_STATOR = ("as_x", "as_y", "as_z", "als_x", "als_y", "als_z")
_DIRECT = ("fd_x", "fd_y", "fd_z", "td_x", "td_y", "td_z")
#: Where the transmissibility is judged, Hz: the pass-through and the two isolation targets.
TRANSMISSIBILITY_HZ = (0.001, 0.1, 10.0)


def stator_names() -> tuple:
    """The stator-acceleration inputs, in axis order."""
    return _STATOR


def dense_grid(n: int = 600, f_min: float = 1e-3, f_max: float = 500.0) -> np.ndarray:
    """The dense log grid of the transmissibility curves, Hz."""
    return np.logspace(math.log10(f_min), math.log10(f_max), int(n))


# --------------------------------------------------------------------------- one member
def holding_forces(plant, x0, stiffness, damping) -> np.ndarray:
    """Inputs that hold the flotor at rest at pose ``x0``: the minimum-norm static coil
    forces (the plant is affine in them, so they are exact), nothing else.

    Returns
    -------
    ndarray (n + 12,)
        The input vector of the plant's Functions.
    """
    from ..analysis.linearize import linear_matrices, operating_point

    op = operating_point(plant, x0, None, stiffness=stiffness, damping=damping,
                         dist_point=(0.0, 0.0, 0.0))
    _A, B, _C, _D, f = linear_matrices(plant, op)
    n = plant.n_act
    u = -np.linalg.lstsq(B[6:12, :n], np.asarray(f).ravel()[6:12], rcond=None)[0]
    w = np.zeros(n + 12)
    w[:n] = u
    return w


def linearize_member(pp: PerturbedPlant, plants: dict | None = None) -> ct.StateSpace:
    """The exact linear model of one member of the uncertainty set.

    The nonlinear plant of the design model (built once per
    :func:`~aris_ctrl.mechanics.plant_cache.model_key`, which the flotor's mass data and the
    umbilicals' stiffness and damping do not enter, so one plant and one symbolic Jacobian
    serve every member) with the member's physical parameters
    (:meth:`~aris_ctrl.mechanics.plant.ArisPlant.with_physical`), linearized at the member's
    pose, held there by the coils' static forces, with the direct load at the mass centre
    (``dist_point = 0``, flotor axes).

    Parameters
    ----------
    pp : PerturbedPlant
    plants : dict, optional
        ``cache.model_key(model) → ArisPlant``; filled as models are built.

    Returns
    -------
    control.StateSpace
        As :func:`aris_ctrl.analysis.linearize.linearize` (pose coordinates).
    """
    from ..analysis.linearize import linearize
    from ..mechanics.plant import build_plant
    from ..mechanics.plant_cache import model_key

    model = pp.model
    key = model_key(model)
    plants = {} if plants is None else plants
    if key not in plants:
        plants[key] = build_plant(model)
    plant = pp.on(plants[key])
    k = np.concatenate([lk.stiffness for lk in model.linkages])
    c = np.concatenate([lk.damping for lk in model.linkages])
    x0 = np.zeros(12)
    x0[:6] = pp.pose
    w0 = holding_forces(plant, x0, k, c) if np.any(pp.pose != 0) else None
    return linearize(plant, x0, w0, stiffness=k, damping=c, dist_point=(0.0, 0.0, 0.0))


def member_open_loop(dp, pp: PerturbedPlant, linear: ct.StateSpace) -> ct.StateSpace:
    """The physical open loop of one member, without the extra delay: inputs
    ``as_x … als_z, fd_x … td_z, i_cmd1 …``, outputs ``acc_x … alpha_z, x … yaw,
    f_act1 …`` and the measurements (heads scaled by the accelerometer scale factor), with
    the member's coil lags (:meth:`DesignPlant.analysis_plant` of the member's data)."""
    dpm = replace(dp, linear=with_acceleration_outputs(linear), actuators=pp.actuators)
    G = dpm.analysis_plant()
    if pp.accelerometer_scale != 1.0:
        heads = [i for i, n in enumerate(G.output_labels)
                 if n in dp.measurement_names and not n.startswith("gap")]
        C, D = G.C.copy(), G.D.copy()
        C[heads] *= pp.accelerometer_scale
        D[heads] *= pp.accelerometer_scale
        G = ct.ss(G.A, G.B, C, D, states=list(G.state_labels), inputs=list(G.input_labels),
                  outputs=list(G.output_labels), name=G.name)
    return G


def delayed_continuous(G: ct.StateSpace, inputs, delay: float,
                       order: int = 3) -> ct.StateSpace:
    """``G`` with a delay of ``delay`` s on ``inputs`` (Padé approximant of ``order``,
    ``control.pade``), names kept."""
    if delay <= 0:
        return G
    num, den = ct.pade(delay, order)
    P = ct.ss(ct.tf(num, den))
    ins = list(G.input_labels)
    blocks, inplist = [G], []
    for name in ins:
        if name in inputs:
            blocks.append(ct.ss(P.A, P.B, P.C, P.D, inputs=[f"{name}_cmd"], outputs=[name],
                                name=f"delay_{name}"))
            inplist.append(f"{name}_cmd")
        else:
            inplist.append(name)
    H = ct.interconnect(blocks, inplist=inplist, outlist=list(G.output_labels),
                        inputs=ins, outputs=list(G.output_labels), check_unused=False)
    return ct.ss(H.A, H.B, H.C, H.D, inputs=ins, outputs=list(G.output_labels))


def _phi_gamma(A, B, t):
    """``(e^{At}, ∫₀ᵗ e^{Aσ} dσ B)`` from one matrix exponential."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * t, B * t
    E = scipy.linalg.expm(M)
    return E[:n, :n], E[:n, n:]


def delayed_sampled(G: ct.StateSpace, dt: float, inputs, delay_samples: float
                    ) -> ct.StateSpace:
    """``G`` sampled with a zero-order hold at ``dt``, its ``inputs`` delayed by
    ``delay_samples`` sample periods (fractional allowed: the modified z-transform).

    With ``d = m + φ`` (m whole, 0 ≤ φ < 1, ε = φ dt) the held input reaches the plant ε
    late, so over one period the plant sees ``u[k−m−1]`` for ε and ``u[k−m]`` for dt − ε::

        x[k+1] = Φ x[k] + Γ₀ u[k−m] + Γ₁ u[k−m−1],
        Γ₀ = ∫₀^{dt−ε} e^{Aσ}dσ B,   Γ₁ = e^{A(dt−ε)} ∫₀^ε e^{Aσ}dσ B,

    realized with ``m`` (``m + 1`` when ε > 0) shift registers per delayed input.  The other
    inputs are held without delay.  ``delay_samples = 0`` is ``control.sample_system``'s
    zero-order hold.
    """
    A, B, C, D = (np.asarray(M, float) for M in (G.A, G.B, G.C, G.D))
    ins = list(G.input_labels)
    di = [i for i, n in enumerate(ins) if n in inputs]
    oi = [i for i in range(len(ins)) if i not in di]
    n = A.shape[0]
    Phi, Gam = _phi_gamma(A, B, dt)
    m = int(math.floor(delay_samples + 1e-12))
    eps = (delay_samples - m) * dt
    if eps < 1e-12 * dt:
        eps = 0.0
    Bu = B[:, di]
    gam = {}
    if eps == 0.0:
        gam[m] = Gam[:, di]
    else:
        P0, G0 = _phi_gamma(A, Bu, dt - eps)
        _P1, G1 = _phi_gamma(A, Bu, eps)
        gam[m], gam[m + 1] = G0, P0 @ G1
    R = max(gam)  # shift registers r_1 … r_R hold u[k−1] … u[k−R]
    nu = len(di)
    N = n + R * nu
    Ad = np.zeros((N, N))
    Bd = np.zeros((N, len(ins)))
    Ad[:n, :n] = Phi
    Bd[:n, oi] = Gam[:, oi]
    for j, g in gam.items():
        if j == 0:
            Bd[:n, di] += g
        else:
            Ad[:n, n + (j - 1) * nu:n + j * nu] += g
    for j in range(1, R + 1):
        rows = slice(n + (j - 1) * nu, n + j * nu)
        if j == 1:
            Bd[rows, di] = np.eye(nu)
        else:
            Ad[rows, n + (j - 2) * nu:n + (j - 1) * nu] = np.eye(nu)
    Cd = np.zeros((C.shape[0], N))
    Cd[:, :n] = C
    Dd = np.zeros_like(D)
    Dd[:, oi] = D[:, oi]
    j_now = m + 1 if eps > 0 else m  # the value applied at the sampling instant
    if j_now == 0:
        Dd[:, di] = D[:, di]
    else:
        Cd[:, n + (j_now - 1) * nu:n + j_now * nu] += D[:, di]
    states = list(G.state_labels) + [f"{ins[i]}_z{j}" for j in range(1, R + 1) for i in di]
    return ct.ss(Ad, Bd, Cd, Dd, dt, inputs=ins, outputs=list(G.output_labels),
                 states=states)


def member_loops(dp, pp: PerturbedPlant, linear: ct.StateSpace, dt: float):
    """A member's open loop with its loop delay, continuous and sampled: ``(Gc, Gd)``.

    ``linear`` is the member's linearization (:func:`linearize_member`), ``dt`` the sample
    period, s; the delay is ``pp.delay_samples`` on the coil commands
    (:func:`delayed_continuous`, :func:`delayed_sampled`)."""
    G = member_open_loop(dp, pp, linear)
    cmds = list(dp.command_names)
    return (delayed_continuous(G, cmds, pp.delay_samples * dt),
            delayed_sampled(G, dt, cmds, pp.delay_samples))


def loop_plant(G: ct.StateSpace, dp) -> ct.StateSpace:
    """The commands → measurements part of an open loop (:func:`member_open_loop`)."""
    return G[list(dp.measurement_names), list(dp.command_names)]


def close_loop(G: ct.StateSpace, K: ct.StateSpace, dp) -> ct.StateSpace:
    """``u = K y`` around ``G`` (same time base): inputs ``as_x … als_z``, outputs
    ``acc_x … alpha_z``."""
    Kn = ct.ss(K.A, K.B, K.C, K.D, K.dt, inputs=list(dp.measurement_names),
               outputs=list(dp.command_names), name="controller")
    CL = ct.interconnect([G, Kn], inplist=list(_STATOR), outlist=list(ACC_NAMES),
                         inputs=list(_STATOR), outputs=list(ACC_NAMES), check_unused=False)
    return ct.ss(CL.A, CL.B, CL.C, CL.D, CL.dt, inputs=list(_STATOR), outputs=list(ACC_NAMES))


def _pole_figures(CL: ct.StateSpace) -> dict:
    """Largest real part (1/s) and smallest damping ratio of the closed loop's poles (a
    discrete loop's poles z map to s = ln z / dt; poles at z = 0 are skipped)."""
    ev = np.linalg.eigvals(CL.A) if CL.nstates else np.zeros(0)
    if CL.dt not in (0, None):
        ev = ev[np.abs(ev) > 1e-12]
        ev = np.log(ev.astype(complex)) / float(CL.dt)
    if not len(ev):
        return {"max_real_part": -math.inf, "min_damping": 1.0, "stable": True}
    mag = np.abs(ev)
    zeta = np.where(mag > 0, -ev.real / np.where(mag > 0, mag, 1.0), 1.0)
    k = int(np.argmax(ev.real))
    j = int(np.argmin(zeta))
    return {"max_real_part": float(ev.real[k]), "slowest_pole": [float(ev[k].real),
                                                                 float(ev[k].imag)],
            "min_damping": float(zeta[j]), "least_damped_pole": [float(ev[j].real),
                                                                 float(ev[j].imag)],
            "stable": bool(ev.real.max() < 0)}


def member_metrics(Gc: ct.StateSpace, Gd: ct.StateSpace, Kc: ct.StateSpace,
                   Kd: ct.StateSpace, dp, *, margin_freqs=None, trans_freqs=None,
                   curves: bool = False) -> dict:
    """The figures of one member: continuous loop (``Gc`` with ``Kc``) and sampled loop
    (``Gd``, discrete at ``Kd``'s rate, with ``Kd``).

    Returns
    -------
    dict
        ``continuous`` and ``sampled`` pole figures (:func:`_pole_figures`),
        ``input_alpha`` (sampled multiloop input disk margin; 0 when the loop is unstable)
        and its frequency, ``transmissibility_db`` (per axis at :data:`TRANSMISSIBILITY_HZ`,
        sampled loop), ``peak_db`` per axis and ``peak_hz``; with ``curves`` also
        ``curve_db`` (len(trans_freqs), 6).
    """
    CLc, CLd = close_loop(Gc, Kc, dp), close_loop(Gd, Kd, dp)
    out = {"continuous": _pole_figures(CLc), "sampled": _pole_figures(CLd)}
    mf = mg.frequency_grid(float(Kd.dt), 120) if margin_freqs is None else margin_freqs
    if out["sampled"]["stable"]:
        dm = mg.disk_margin(mg.loop_transfer(loop_plant(Gd, dp), Kd, "input"), mf, refine=12)
        out["input_alpha"], out["input_alpha_hz"] = dm.alpha, dm.frequency_hz
    else:
        out["input_alpha"], out["input_alpha_hz"] = 0.0, math.nan
    tf_ = dense_grid() if trans_freqs is None else np.asarray(trans_freqs, float)
    def trans_db(freqs):  # (len, 6); python-control returns responses on a sorted grid
        H = np.asarray(CLd.frequency_response(2 * np.pi * np.sort(freqs)).complex)
        return 20 * np.log10(np.abs(np.stack([H[i, i, :] for i in range(6)], axis=1)))
    T = trans_db(np.asarray(TRANSMISSIBILITY_HZ))
    out["transmissibility_db"] = {f"{fz:g}": T[i].tolist()
                                  for i, fz in enumerate(sorted(TRANSMISSIBILITY_HZ))}
    tf_ = np.sort(tf_)
    Tc = trans_db(tf_)
    out["peak_db"] = Tc.max(axis=0).tolist()
    out["peak_hz"] = tf_[Tc.argmax(axis=0)].tolist()
    if not out["sampled"]["stable"]:  # a frequency response of an unstable loop means nothing
        out["peak_db"] = [math.inf] * 6
    if curves:
        out["curve_db"] = Tc
    return out


# --------------------------------------------------------------------------- the sampled set
#: The sampled metrics, how their worst case is taken, and a label.
_WORST = {
    "max_real_part_sampled": ("max", "largest closed-loop real part, sampled loop (1/s)"),
    "max_real_part_continuous": ("max", "largest closed-loop real part, continuous loop (1/s)"),
    "min_damping_sampled": ("min", "smallest closed-loop damping ratio, sampled loop"),
    "min_damping_continuous": ("min", "smallest closed-loop damping ratio, continuous loop"),
    "input_alpha": ("min", "multiloop input disk margin α, sampled loop"),
    "peak_db": ("max", "transmissibility peak over 1e-3…500 Hz (dB), worst axis"),
    "t0.1_db": ("max", "transmissibility at 0.1 Hz (dB), worst axis"),
    "t10_db": ("max", "transmissibility at 10 Hz (dB), worst axis"),
    "pass_through_db": ("maxabs", "|transmissibility| deviation from 0 dB at 0.001 Hz, worst "
                                  "axis"),
}


_FREQUENCY_METRICS = ("peak_db", "t0.1_db", "t10_db", "pass_through_db")


def _scalars(m: dict) -> dict:
    t = m["transmissibility_db"]
    return {"max_real_part_sampled": m["sampled"]["max_real_part"],
            "max_real_part_continuous": m["continuous"]["max_real_part"],
            "min_damping_sampled": m["sampled"]["min_damping"],
            "min_damping_continuous": m["continuous"]["min_damping"],
            "input_alpha": m["input_alpha"], "peak_db": max(m["peak_db"]),
            "t0.1_db": max(t["0.1"]), "t10_db": max(t["10"]),
            "pass_through_db": max(t["0.001"], key=abs)}


@dataclass
class SampledRobustness:
    """The sampled analysis: one record per member and the worst case of each metric.

    Attributes
    ----------
    names : tuple of str
        Parameter names (the order of every ``theta``).
    records : list of dict
        ``kind`` (``nominal``, ``vertex``, ``sample``), ``index``, ``theta`` (list), the
        scalar metrics (:data:`_WORST`'s keys) and ``detail`` (:func:`member_metrics`).
    worst : dict
        Metric → ``{"value", "kind", "index", "theta": {name: value}, "label", "axis"}``.
    freqs_hz : ndarray
        The dense transmissibility grid.
    envelope_db : dict
        ``min``, ``max`` (len(freqs), 6) over the members; ``nominal`` curve.
    times_s : dict
    """

    names: tuple
    records: list
    worst: dict
    freqs_hz: np.ndarray
    envelope_db: dict
    times_s: dict = field(default_factory=dict)

    def summary(self) -> dict:
        return {"names": list(self.names), "worst": self.worst, "times_s": self.times_s,
                "n_members": len(self.records),
                "records": [{k: v for k, v in r.items() if k != "curve_db"}
                            for r in self.records]}


def sampled_analysis(spec, dp, Kc, Kd, *, model=None, uset: UncertaintySet | None = None,
                     n_samples: int | None = None, seed: int | None = None,
                     vertices: bool = True, plants: dict | None = None, progress=None,
                     margin_points: int = 120, trans_points: int = 600
                     ) -> SampledRobustness:
    """Close ``Kc`` and ``Kd`` around every member: nominal, vertices, N samples.

    Parameters
    ----------
    spec : designfile.DesignSpec
    dp : DesignPlant
        The design's (nominal) design plant: measurement and command names, coil data.
    Kc, Kd : control.StateSpace
        Physical controller, continuous and sampled.
    model : params.Model, optional
        The design model (default ``designfile.design_model(spec)``).
    uset : UncertaintySet, optional
        Default from the design file.
    n_samples, seed : int, optional
        Default the design file's ``samples`` and ``seed``.
    vertices : bool
        Also the corners over the design file's ``vertices``.
    plants : dict, optional
        Plant cache of :func:`linearize_member` (pass one to share builds between calls).
    progress : callable, optional
        ``progress(label)`` after each member.

    Returns
    -------
    SampledRobustness
    """
    from .spec import design_model

    t0 = time.perf_counter()
    model = design_model(spec) if model is None else model
    uset = UncertaintySet.from_spec(spec, model) if uset is None else uset
    n = uset.samples if n_samples is None else int(n_samples)
    members = [("nominal", 0, uset.nominal())]
    if vertices:
        members += [("vertex", i, v) for i, v in enumerate(uset.vertices())]
    members += [("sample", i, v) for i, v in enumerate(uset.sample(n, seed))]
    plants = {} if plants is None else plants
    h = float(Kd.dt)
    mf = mg.frequency_grid(h, margin_points)
    tf_ = dense_grid(trans_points)
    records, curves = [], []
    t_lin = t_an = 0.0
    for kind, idx, theta in members:
        pp = perturb(spec, model, theta, uset)
        ta = time.perf_counter()
        lin = linearize_member(pp, plants)
        tb = time.perf_counter()
        Gc, Gd = member_loops(dp, pp, lin, h)
        m = member_metrics(Gc, Gd, Kc, Kd, dp, margin_freqs=mf, trans_freqs=tf_,
                           curves=True)
        t_lin += tb - ta
        t_an += time.perf_counter() - tb
        curves.append(m.pop("curve_db"))
        rec = {"kind": kind, "index": idx, "theta": theta.tolist(), **_scalars(m), "detail": m}
        records.append(rec)
        if progress is not None:
            progress(f"{kind} {idx}")
    worst = {}
    stable_ = [r["detail"]["sampled"]["stable"] and r["detail"]["continuous"]["stable"]
               for r in records]
    for key, (how, label) in _WORST.items():
        # a frequency response of an unstable member means nothing: the transmissibility
        # figures are judged over the stable members (instability is its own verdict)
        pool = [r for r, ok in zip(records, stable_, strict=True) if ok] \
            if key in _FREQUENCY_METRICS and any(stable_) else records
        vals = np.array([r[key] for r in pool], float)
        vals = np.where(np.isnan(vals), -np.inf if how != "min" else np.inf, vals)
        j = int(np.argmax(vals) if how == "max" else np.argmin(vals) if how == "min"
                else np.argmax(np.abs(vals)))
        r = pool[j]
        worst[key] = {"value": float(vals[j]), "label": label, "kind": r["kind"],
                      "index": r["index"], "theta": uset.as_dict(r["theta"])}
        dt_ = r["detail"]
        per_axis = {"peak_db": dt_["peak_db"], "t0.1_db": dt_["transmissibility_db"]["0.1"],
                    "t10_db": dt_["transmissibility_db"]["10"],
                    "pass_through_db": dt_["transmissibility_db"]["0.001"]}.get(key)
        if per_axis is not None:
            worst[key]["axis"] = AXES[int(np.argmax(np.abs(per_axis) if key == "pass_through_db"
                                                    else per_axis))]
    C = np.stack(curves)  # (members, nf, 6)
    stable = np.array([r["detail"]["sampled"]["stable"] for r in records])
    Cs = C[stable] if stable.any() else C
    env = {"min": Cs.min(axis=0), "max": Cs.max(axis=0), "nominal": C[0]}
    return SampledRobustness(names=uset.names, records=records, worst=worst, freqs_hz=tf_,
                             envelope_db=env,
                             times_s={"total": time.perf_counter() - t0,
                                      "linearization": t_lin, "analysis": t_an,
                                      "members": len(records), "plants_built": len(plants)})


# --------------------------------------------------------------------------- μ
def requirement_weight(low_hz: float = 0.005, high_hz: float = 50.0,
                       dc: float = 0.5) -> ct.TransferFunction:
    """The isolation requirement as a weight: ``W(s) = dc (1 + s/ω_z)/(1 + s/ω_p)``.

    With the defaults ``1/|W|`` is +6 dB at DC (the set's peak limit), −20 dB at 0.1 Hz
    and ≈ −60 dB at 10 Hz (the targets), flattening at −74 dB above 50 Hz.
    """
    wz, wp = 2 * math.pi * low_hz, 2 * math.pi * high_hz
    return ct.tf([dc / wz, dc], [1 / wp, 1])


@dataclass
class ParametricLFT:
    """The loop's LFT in the real parameters: ``M(s)`` from ``[w_Δ; w_as]`` to
    ``[z_Δ; z_perf]``, the closed loop at the centre of the box.

    Attributes
    ----------
    M : control.StateSpace
        Inputs ``w_Δ`` (n_Δ) then the stator acceleration (6); outputs ``z_Δ`` (n_Δ) then
        ``W_req · (flotor acceleration)`` (6).
    blocks : list of (str, int)
        Name of each real scalar δ, in the order of w_Δ (every block 1 × 1).
    parameters : list of dict
        Per uncertain parameter: name, centre, half-width, its δ indices.
    n_delta : int
    """

    M: ct.StateSpace
    blocks: list
    parameters: list
    n_delta: int

    def at(self, delta) -> ct.StateSpace:
        """The closed loop (stator → weighted acceleration) with every δ fixed (real
        vector, n_Δ): ``F_u(M, diag(δ))``."""
        d = np.asarray(delta, float).ravel()
        nd = self.n_delta
        A, B, C, D = self.M.A, self.M.B, self.M.C, self.M.D
        Dl = np.diag(d)
        X = np.linalg.solve(np.eye(nd) - Dl @ D[:nd, :nd], Dl)  # (I − Δ D11)⁻¹ Δ
        A2 = A + B[:, :nd] @ X @ C[:nd]
        B2 = B[:, nd:] + B[:, :nd] @ X @ D[:nd, nd:]
        C2 = C[nd:] + D[nd:, :nd] @ X @ C[:nd]
        D2 = D[nd:, nd:] + D[nd:, :nd] @ X @ D[:nd, nd:]
        return ct.ss(A2, B2, C2, D2)


def _skew(r):
    return np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])


def parametric_lft(dp, K: ct.StateSpace, model, uset: UncertaintySet, *,
                   weight: ct.TransferFunction | None = None,
                   parameters=("payload_mass", "payload_inertia", "umbilical_stiffness",
                               "coil_force_constant")) -> ParametricLFT:
    """Write the continuous loop ``u = K y`` as an LFT in the real parameters (module
    docstring), at home, about the centre of each parameter's range.

    Parameters
    ----------
    dp : DesignPlant
        Nominal design plant (its linear model, coil data, measurement and command names).
    K : control.StateSpace
        Physical continuous controller.
    model : params.Model
        The design model (flotor mass and inertia, umbilicals' points and stiffness).
    uset : UncertaintySet
        The ranges.
    weight : control.TransferFunction, optional
        Performance weight on every acceleration channel (default
        :func:`requirement_weight`).
    parameters : sequence of str
        Which parameters (or groups) to pull out.

    Returns
    -------
    ParametricLFT
    """
    G = dp.linear  # with acceleration outputs
    n = dp.n_act
    ins, outs = list(G.input_labels), list(G.output_labels)
    A, B, C, D = G.A, G.B, G.C, G.D
    nx = A.shape[0]
    fcol = [ins.index(f"f_act{k + 1}") for k in range(n)]
    dcol = [ins.index(s) for s in _DIRECT]
    scol = [ins.index(s) for s in _STATOR]
    acc = [outs.index(a) for a in ACC_NAMES]
    meas = [outs.index(m) for m in dp.measurement_names]
    # Each δ channel: z = c_x x + c_f0 f0 + d·[linear inputs]  (f0: the coils' nominal
    # force, the lag states), and its w enters as extra coil force Ef·w and direct load Ed·w.
    rows_x, rows_f0, rows_d, Ef, Ed, blocks, params = [], [], [], [], [], [], []
    flt = model.flotor
    lo, hi = uset.lows(), uset.highs()
    chosen = set()
    for p in parameters:
        for members in uset.expand([p]):
            chosen.update(uset.names[i] for i in members)

    def channel(cx, cf0, d, ef, ed, label):
        rows_x.append(cx)
        rows_f0.append(cf0)
        rows_d.append(d)
        Ef.append(ef)
        Ed.append(ed)
        blocks.append(label)
    zero_n, zero_6, zero_in = np.zeros(n), np.zeros(6), np.zeros(len(ins))
    for name in uset.names:
        if name not in chosen:
            continue
        i = uset.index(name)
        c, r = 0.5 * (lo[i] + hi[i]), 0.5 * (hi[i] - lo[i])
        start = len(blocks)
        if name in ("payload_mass", "payload_inertia"):
            I0 = np.asarray(flt.inertia, float)
            for j in range(3):  # −(s−1) m₀ a_j (force) or −(s−1) I₀ e_j α_j (torque)
                row = acc[j] if name == "payload_mass" else acc[3 + j]
                ed = np.zeros(6)
                if name == "payload_mass":
                    ed[j] = -flt.mass
                else:
                    ed[3:] = -I0[:, j]
                channel(C[row], zero_n, D[row], zero_n, ed, f"{name}_{'xyz'[j]}")
        elif name.startswith("umbilical_stiffness_"):
            um = next(u for u in model.umbilicals
                      if f"umbilical_stiffness_{u.name}" == name)
            r_u = np.asarray(um.flotor_point, float)
            Ju = np.hstack([np.eye(3), -_skew(r_u)])  # δp = Ju · pose (H ≈ F at home)
            for j in range(3):  # −(s−1) k₀ δp_j at the attachment: force and r × force
                cx = np.zeros(nx)
                cx[:6] = Ju[j]
                fv = np.zeros(3)
                fv[j] = -um.stiffness
                channel(cx, zero_n, zero_in, zero_n, np.r_[fv, np.cross(r_u, fv)],
                        f"{name}_{'xyz'[j]}")
        elif name == "coil_force_constant":
            for k in range(n):  # f_k = s f0_k
                cf0 = np.zeros(n)
                cf0[k] = 1.0
                channel(np.zeros(nx), cf0, zero_in, cf0.copy(), zero_6,
                        f"coil_force_constant_{k + 1}")
        else:
            raise ArisError(f"parametric_lft: no LFT for parameter {name!r}")
        params.append({"name": name, "centre": float(c), "half_width": float(r),
                       "deltas": list(range(start, len(blocks)))})
    nd = len(blocks)
    if nd == 0:
        raise ArisError("parametric_lft: no uncertain parameter to pull out")
    Ew, Edw = np.array(Ef).T, np.array(Ed).T  # (n, nd), (6, nd)
    wc, kf = dp.actuators.omega, dp.actuators.force_per_ampere
    # open loop P, state [x; f0]: inputs [w (nd), a_s (6), i_cmd (n)],
    # outputs [z (nd), acc (6), y (measurements)]
    N = nx + n
    Ap = np.zeros((N, N))
    Ap[:nx, :nx] = A
    Ap[:nx, nx:] = B[:, fcol]
    Ap[nx:, nx:] = -wc * np.eye(n)
    Bp = np.zeros((N, nd + 6 + n))
    Bp[:nx, :nd] = B[:, fcol] @ Ew + B[:, dcol] @ Edw
    Bp[:nx, nd:nd + 6] = B[:, scol]
    Bp[nx:, nd + 6:] = wc * kf * np.eye(n)

    def rows(cx, cf0, d):  # z = cx x + (cf0 + d_f) f0 + (d_f Ew + d_d Ed) w + d_s a_s
        Cr = np.hstack([cx, cf0 + d[:, fcol]])
        Dr = np.hstack([d[:, fcol] @ Ew + d[:, dcol] @ Edw, d[:, scol], np.zeros((len(d), n))])
        return Cr, Dr
    Cz, Dz = rows(np.array(rows_x), np.array(rows_f0), np.array(rows_d))
    Ca, Da = rows(C[acc], np.zeros((6, n)), D[acc])
    Cy, Dy = rows(C[meas], np.zeros((len(meas), n)), D[meas])
    Cp, Dp = np.vstack([Cz, Ca, Cy]), np.vstack([Dz, Da, Dy])
    # about the centre of each range: w = diag(c − 1) z + diag(r) w'
    cvec, rvec = np.zeros(nd), np.zeros(nd)
    for p in params:
        cvec[p["deltas"]] = p["centre"] - 1.0
        rvec[p["deltas"]] = p["half_width"]
    Dc = np.diag(cvec)
    X = np.linalg.inv(np.eye(nd) - Dc @ Dp[:nd, :nd])  # w = X (Dc (Cz ξ + Dz_rest v) + R w')
    Bw = Bp[:, :nd]
    Ap2 = Ap + Bw @ X @ Dc @ Cz
    Bp2 = np.hstack([Bw @ X @ np.diag(rvec), Bp[:, nd:] + Bw @ X @ Dc @ Dp[:nd, nd:]])
    Cp2 = Cp + Dp[:, :nd] @ X @ Dc @ Cz
    Dp2 = np.hstack([Dp[:, :nd] @ X @ np.diag(rvec),
                     Dp[:, nd:] + Dp[:, :nd] @ X @ Dc @ Dp[:nd, nd:]])
    # close u = K y (positive feedback as written)
    Acl, Bcl, Ccl, Dcl = _lower_lft(Ap2, Bp2, Cp2, Dp2, np.asarray(K.A), np.asarray(K.B),
                                    np.asarray(K.C), np.asarray(K.D), nd + 6, nd + 6)
    W = ct.ss(weight if weight is not None else requirement_weight())
    Ipass = ct.ss(np.zeros((0, 0)), np.zeros((0, nd)), np.zeros((nd, 0)), np.eye(nd))
    Mfull = ct.append(Ipass, *[W] * 6) * ct.ss(Acl, Bcl, Ccl, Dcl)
    Mfull = ct.ss(Mfull.A, Mfull.B, Mfull.C, Mfull.D)
    return ParametricLFT(M=Mfull, blocks=blocks, parameters=params, n_delta=nd)


def _lower_lft(A, B, C, D, Ak, Bk, Ck, Dk, nw, nz):
    """``P`` (inputs [w (nw), u], outputs [z (nz), y]) closed with ``u = K y``."""
    B1, B2 = B[:, :nw], B[:, nw:]
    C1, C2 = C[:nz], C[nz:]
    D11, D12, D21, D22 = D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:]
    ny = C2.shape[0]
    Z = np.linalg.inv(np.eye(ny) - D22 @ Dk)  # y = Z (C2 x + D21 w + D22 Ck xk)
    nk = Ak.shape[0]
    Acl = np.block([[A + B2 @ Dk @ Z @ C2, B2 @ (Ck + Dk @ Z @ D22 @ Ck)],
                    [Bk @ Z @ C2, Ak + Bk @ Z @ D22 @ Ck]]) if nk else A + B2 @ Dk @ Z @ C2
    Bcl = np.vstack([B1 + B2 @ Dk @ Z @ D21, Bk @ Z @ D21]) if nk else B1 + B2 @ Dk @ Z @ D21
    Ccl = np.hstack([C1 + D12 @ Dk @ Z @ C2, D12 @ (Ck + Dk @ Z @ D22 @ Ck)]) if nk else \
        C1 + D12 @ Dk @ Z @ C2
    Dcl = D11 + D12 @ Dk @ Z @ D21
    return Acl, Bcl, Ccl, Dcl


def mu_bound(H: np.ndarray, nblock, itype, fallbacks: list | None = None) -> np.ndarray:
    """μ upper bound of each ``H[:, :, k]`` for the block structure (slycot ``ab13md``;
    a lone real 1 × 1 block, for which ab13md returns 0, is |H| when H is real).

    Where ab13md's bound with real blocks fails (``SlycotArithmeticError`` from its
    eigenvalue or singular-value step: seen with slycot 0.7.1 near 2.4 Hz on the rank-one
    2 × 2 matrices of ``tests/test_robustness.py``'s mass–spring–damper), the bound with every
    block complex is used there — an upper bound of the real-block μ too (μ_real ≤ μ_complex
    ≤ its bound), so the answer is conservative at that frequency, never optimistic — and,
    should that fail as well, σ̄(H), an upper bound for any structure.  ``fallbacks``, a
    list, receives ``(k, "complex" | "sigma")`` for each such frequency index.
    """
    from slycot import ab13md
    from slycot.exceptions import SlycotArithmeticError

    nblock, itype = np.asarray(nblock, int), np.asarray(itype, int)
    out = np.zeros(H.shape[2])
    for k in range(H.shape[2]):
        Z = np.asarray(H[:, :, k], complex)
        if Z.shape == (1, 1) and itype[0] == 1:
            out[k] = abs(Z[0, 0]) if abs(Z[0, 0].imag) <= 1e-12 * abs(Z[0, 0]) else 0.0
            continue
        try:
            out[k] = ab13md(Z, nblock, itype)[0]  # (its warm start stalled here: not used)
        except SlycotArithmeticError:
            try:
                out[k], how = ab13md(Z, nblock, np.full_like(itype, 2))[0], "complex"
            except SlycotArithmeticError:
                out[k], how = np.linalg.norm(Z, 2), "sigma"
            if fallbacks is not None:
                fallbacks.append((k, how))
    return out


def mu_analysis(lft: ParametricLFT, freqs_hz=None, *, performance: bool = True) -> dict:
    """Robust stability (and performance) μ of an LFT over frequency (ω = 0 included).

    Returns
    -------
    dict
        ``freqs_hz``, ``mu_rs`` (len f), ``rs_peak``, ``rs_peak_hz``, ``rs_margin``
        (1/peak: the box may grow by this factor and stay stable), ``nominal_stable``;
        with ``performance`` also ``mu_rp``, ``rp_peak``, ``rp_peak_hz``; ``rs_fallback_hz``
        (and ``rp_fallback_hz``): the frequencies where ab13md's real-block bound failed and a
        conservative one stands in (:func:`mu_bound`).
    """
    f = np.r_[0.0, mg.frequency_grid(None, 200, 1e-4, 500.0)] if freqs_hz is None \
        else np.asarray(freqs_hz, float)
    M, nd = lft.M, lft.n_delta
    ev = np.linalg.eigvals(M.A)
    out = {"freqs_hz": f, "nominal_stable": bool(ev.real.max() < 0),
           "blocks": list(lft.blocks), "parameters": lft.parameters}
    if not out["nominal_stable"]:
        raise ArisError("mu_analysis: the loop is unstable at the centre of the box "
                        f"(largest real part {ev.real.max():.3g} 1/s)")
    H = np.asarray(M.frequency_response(2 * np.pi * f).complex)
    t0 = time.perf_counter()
    fb_rs, fb_rp = [], []
    rs = mu_bound(H[:nd, :nd], [1] * nd, [1] * nd, fb_rs)
    k = int(np.argmax(rs))
    out.update(mu_rs=rs, rs_peak=float(rs[k]), rs_peak_hz=float(f[k]),
               rs_margin=float(1 / rs[k]) if rs[k] > 0 else math.inf,
               rs_fallback_hz=[float(f[i]) for i, _ in fb_rs])
    if performance:
        rp = mu_bound(H, [1] * nd + [6], [1] * nd + [2], fb_rp)
        j = int(np.argmax(rp))
        out.update(mu_rp=rp, rp_peak=float(rp[j]), rp_peak_hz=float(f[j]),
                   rp_fallback_hz=[float(f[i]) for i, _ in fb_rp])
    out["time_s"] = time.perf_counter() - t0
    return out


# --------------------------------------------------------------------------- tools
def continuous_from_tustin(Kd: ct.StateSpace, name: str | None = None) -> ct.StateSpace:
    """The continuous controller whose Tustin discretization (``control.sample_system``,
    as :func:`aris_ctrl.design.synthesis.discretize`) is ``Kd``: the bilinear map inverted."""
    h = float(Kd.dt)
    Ad, Bd, Cd, Dd = (np.asarray(M, float) for M in (Kd.A, Kd.B, Kd.C, Kd.D))
    n = Ad.shape[0]
    if n == 0:
        return ct.ss(Ad, Bd, Cd, Dd, inputs=list(Kd.input_labels),
                     outputs=list(Kd.output_labels))
    I = np.eye(n)
    A = (2 / h) * np.linalg.solve((Ad + I).T, (Ad - I).T).T
    ima = I - 0.5 * h * A
    B = ima @ Bd / h
    C = Cd @ ima
    D = Dd - 0.5 * C @ Bd
    return ct.ss(A, B, C, D, inputs=list(Kd.input_labels), outputs=list(Kd.output_labels),
                 name=name or f"{Kd.name}_c")


# --------------------------------------------------------------------------- requirements
#: The requirements of issue 13: (key, where, description, limit).
REQUIREMENTS = (
    ("nominal_input_alpha", "nominal", "multiloop input disk margin α (sampled)", 0.5),
    ("nominal_output_alpha", "nominal", "multiloop output disk margin α (sampled)", 0.3),
    ("nominal_loop_gain_db", "nominal", "loop-at-a-time gain margin, every coil (dB)", 6.0),
    ("nominal_loop_phase_deg", "nominal", "loop-at-a-time phase margin, every coil (deg)", 45.0),
    ("nominal_max_real_part", "nominal", "every closed-loop pole: real part ≤ (1/s)", -0.02),
    ("nominal_min_damping", "nominal", "every closed-loop pole: damping ratio ≥", 0.2),
    ("nominal_peak_db", "nominal", "transmissibility peak ≤ (dB)", 3.0),
    ("set_stable", "set", "stable at every member", None),
    ("set_input_alpha", "set", "multiloop input disk margin α ≥", 0.3),
    ("set_max_real_part", "set", "every pole: real part ≤ (1/s)", -0.01),
    ("set_min_damping", "set", "every pole: damping ratio ≥", 0.1),
    ("set_t0.1_db", "set", "transmissibility at 0.1 Hz ≤ (dB), every axis", -20.0),
    ("set_t10_db", "set", "transmissibility at 10 Hz ≤ (dB), every axis", -60.0),
    ("set_pass_through_db", "set", "|transmissibility| at 0.001 Hz within ± (dB)", 1.0),
    ("set_peak_db", "set", "transmissibility peak ≤ (dB)", 6.0),
    ("mu_robust_stability", "μ", "μ upper bound < 1 (robust stability guaranteed)", 1.0),
)


def check_requirements(nominal_margins: dict | None, sampled: SampledRobustness | None,
                       mu: dict | None = None) -> list[dict]:
    """Pass/fail per requirement (:data:`REQUIREMENTS`).

    Parameters
    ----------
    nominal_margins : dict, optional
        :func:`aris_ctrl.design.margins.loop_margins` of the nominal sampled loop.
    sampled : SampledRobustness, optional
        Its first record must be the nominal member.
    mu : dict, optional
        :func:`mu_analysis`.

    Returns
    -------
    list of dict
        ``key, where, description, value, limit, passed`` (and ``at``: the member or
        channel that decides it).
    """
    rows = []

    def add(key, value, passed, at=None):
        where, desc, lim = next((w, d, lm) for k, w, d, lm in REQUIREMENTS if k == key)
        rows.append({"key": key, "where": where, "description": desc, "value": value,
                     "limit": lim, "passed": bool(passed), "at": at})
    if nominal_margins is not None:
        a_in = nominal_margins["input"]["alpha"]
        add("nominal_input_alpha", a_in, a_in >= 0.5,
            f"{nominal_margins['input']['frequency_hz']:.3g} Hz")
        if "output" in nominal_margins:
            a = nominal_margins["output"]["alpha"]
            add("nominal_output_alpha", a, a >= 0.3,
                f"{nominal_margins['output']['frequency_hz']:.3g} Hz")
        wl = nominal_margins.get("worst_loop")
        if wl:
            add("nominal_loop_gain_db", wl["gain_margin_db"], wl["gain_margin_db"] >= 6.0,
                wl["gain_channel"])
            add("nominal_loop_phase_deg", wl["phase_margin_deg"],
                wl["phase_margin_deg"] >= 45.0, wl["phase_channel"])
    if sampled is not None:
        nom = sampled.records[0]
        if nom["kind"] != "nominal":
            raise ValueError("the sampled analysis's first record must be the nominal member")
        add("nominal_max_real_part", nom["max_real_part_sampled"],
            nom["max_real_part_sampled"] <= -0.02)
        add("nominal_min_damping", nom["min_damping_sampled"], nom["min_damping_sampled"] >= 0.2)
        add("nominal_peak_db", nom["peak_db"], nom["peak_db"] <= 3.0,
            AXES[int(np.argmax(nom["detail"]["peak_db"]))])
        w = sampled.worst
        def ok(r):
            return r["detail"]["sampled"]["stable"] and r["detail"]["continuous"]["stable"]
        stable = all(ok(r) for r in sampled.records)
        bad = next((r for r in sampled.records if not ok(r)), None)
        add("set_stable", stable, stable,
            None if bad is None else f"{bad['kind']} {bad['index']}")

        def at(key):
            x = w[key]
            return f"{x['kind']} {x['index']}" + (f", {x['axis']}" if "axis" in x else "")
        add("set_input_alpha", w["input_alpha"]["value"], w["input_alpha"]["value"] >= 0.3,
            at("input_alpha"))
        mr = max(w["max_real_part_sampled"]["value"], w["max_real_part_continuous"]["value"])
        key_mr = ("max_real_part_sampled" if w["max_real_part_sampled"]["value"] >= mr
                  else "max_real_part_continuous")
        add("set_max_real_part", mr, mr <= -0.01, at(key_mr))
        md = min(w["min_damping_sampled"]["value"], w["min_damping_continuous"]["value"])
        key_md = ("min_damping_sampled" if w["min_damping_sampled"]["value"] <= md
                  else "min_damping_continuous")
        add("set_min_damping", md, md >= 0.1, at(key_md))
        add("set_t0.1_db", w["t0.1_db"]["value"], w["t0.1_db"]["value"] <= -20.0, at("t0.1_db"))
        add("set_t10_db", w["t10_db"]["value"], w["t10_db"]["value"] <= -60.0, at("t10_db"))
        pt = w["pass_through_db"]["value"]
        add("set_pass_through_db", pt, abs(pt) <= 1.0, at("pass_through_db"))
        add("set_peak_db", w["peak_db"]["value"], w["peak_db"]["value"] <= 6.0, at("peak_db"))
    if mu is not None:
        add("mu_robust_stability", mu["rs_peak"], mu["rs_peak"] < 1.0,
            f"{mu['rs_peak_hz']:.3g} Hz")
    return rows
