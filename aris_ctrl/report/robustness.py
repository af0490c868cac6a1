"""The robustness pictures and tables of a design: what the design report, ``aris-design
robustness`` and the design notebooks show.

Data (arrays, no plotting):

* :func:`dense_transmissibility` — the sampled loop's stator → flotor transmissibility per
  axis on a dense grid (1e-3 to 500 Hz, the dwell frequencies included) and the passive
  (open-loop) curve;
* :func:`sensitivities` / :func:`loop_shapes` — S, T and KS at the plant input and output in
  the design's normalised coordinates (where the weights apply), as complex frequency
  responses and singular values, with the inverse weights.

Figures (:class:`matplotlib.figure.Figure`, no pyplot state; saved whole when a path is
given): :func:`plot_transmissibility_dense`, :func:`plot_disk_margins`, :func:`plot_mu`,
:func:`plot_loop_shapes`.  Markdown: :func:`robustness_markdown`.

Loop convention (``shared/design.md``): ``u = K y`` as written, so the negative-feedback loop
transfers are ``L_i = −K G`` (input) and ``L_o = −G K`` (output); ``S = (I + L)⁻¹``,
``T = L (I + L)⁻¹``, ``KS = K (I − G K)⁻¹`` (output disturbance → control).

References
----------
Skogestad, S., Postlethwaite, I., *Multivariable Feedback Control*, 2nd ed., Wiley 2005,
§2.8 and §3.2 (S, T, KS and their weights, the loop-shaping picture).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
from matplotlib.figure import Figure

from ..conventions import AXES

__all__ = ["dense_transmissibility", "sensitivities", "loop_shapes",
           "plot_transmissibility_dense", "plot_disk_margins", "plot_mu", "plot_loop_shapes",
           "robustness_markdown", "save", "DENSE_HZ"]

#: The dense transmissibility grid's ends, Hz.
DENSE_HZ = (1e-3, 500.0)


def save(fig: Figure, path, dpi: int = 110) -> Figure:
    """Save ``fig`` as a PNG at ``path`` whole (a temporary file renamed); None: don't."""
    if path is not None:
        from ..files import atomic_path

        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    return fig


# --------------------------------------------------------------------------- data
def dense_transmissibility(dp, Kd, n: int = 800, extra_hz=()) -> dict:
    """The sampled loop's transmissibility (stator → flotor acceleration, per axis) on a
    dense log grid from 1e-3 to 500 Hz with ``extra_hz`` (e.g. the dwell frequencies)
    merged in, and the passive plant's (no control).

    The closed loop is the design plant's analysis plant sampled with a zero-order hold
    (:func:`aris_ctrl.design.robustness.delayed_sampled`, no extra delay) closed with
    ``Kd`` (:func:`aris_ctrl.design.robustness.close_loop`).

    Returns
    -------
    dict
        ``freqs_hz`` (nf,), ``closed_db`` and ``passive_db`` (nf, 6), ``axes``.
    """
    from ..design import robustness as R
    from ..design.robust_analysis import passive_transmissibility_db

    f = np.unique(np.r_[np.logspace(math.log10(DENSE_HZ[0]), math.log10(DENSE_HZ[1]), n),
                        np.asarray(extra_hz, float)])
    Ga = dp.analysis_plant()
    Gd = R.delayed_sampled(Ga, float(Kd.dt), list(dp.command_names), 0.0)
    CL = R.close_loop(Gd, Kd, dp)
    H = np.asarray(CL.frequency_response(2 * np.pi * f).complex)
    closed = 20 * np.log10(np.abs(np.stack([H[i, i] for i in range(6)], axis=1)))
    return {"freqs_hz": f, "closed_db": closed,
            "passive_db": passive_transmissibility_db(dp, f), "axes": list(AXES)}


def _plain(sys):
    s = ct.ss(sys)
    return ct.ss(s.A, s.B, s.C, s.D, s.dt)


def sensitivities(G: ct.StateSpace, K: ct.StateSpace, freqs_hz) -> dict:
    """Frequency responses of ``S_i, T_i`` (input), ``S_o, T_o`` (output) and ``KS`` of the
    loop ``u = K y`` around ``G`` (same time base), each built as its own closed loop
    (``control.feedback``) and evaluated at ``freqs_hz``.

    Returns
    -------
    dict
        Name → complex array (rows, columns, len(freqs)).
    """
    G, K = _plain(G), _plain(K)
    w = 2 * np.pi * np.asarray(freqs_hz, float)
    ni, no = K.noutputs, G.noutputs

    def eye(n):
        return ct.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), np.eye(n), G.dt)
    Li, Lo = -(K * G), -(G * K)
    systems = {"S_i": ct.feedback(eye(ni), Li), "T_i": ct.feedback(Li, eye(ni)),
               "S_o": ct.feedback(eye(no), Lo), "T_o": ct.feedback(Lo, eye(no)),
               "KS": ct.feedback(K, G, sign=1)}
    out = {}
    for k, s in systems.items():
        H = np.asarray(s.frequency_response(w).complex)
        out[k] = H.reshape(s.noutputs, s.ninputs, len(w))
    return out


def _sv(H: np.ndarray, rank: int | None = None) -> np.ndarray:
    """Singular values (nf, r), largest first; ``rank``: only the first ``rank`` (a
    product through fewer channels has the rest at round-off)."""
    s = np.stack([np.linalg.svd(H[:, :, k], compute_uv=False) for k in range(H.shape[2])])
    return s if rank is None else s[:, :rank]


def loop_shapes(dp, K_design: ct.StateSpace, gamma: float | None = None, n: int = 300,
                f_min: float = 1e-4, f_max: float = 500.0) -> dict:
    """The loop-shaping picture in the design's normalised coordinates (the synthesis's
    ``u`` — commanded flotor accelerations per unit of the force limit — and fused, whitened
    measurements ``y``), where the weights apply.

    Parameters
    ----------
    dp : DesignPlant
    K_design : control.StateSpace
        The synthesised (continuous) controller, design coordinates (``u = K y``).
    gamma : float, optional
        The achieved norm: ``γ/|W_p|`` is drawn as the transmissibility's bound.

    Returns
    -------
    dict
        ``freqs_hz``; ``sv`` (name → singular values (nf, r), largest first, of
        :func:`sensitivities`' responses; ``T_o`` only its ``ncon`` non-zero ones);
        ``inverse_weights`` (label → (nf,) magnitudes): ``1/|W_Δ|`` per translation /
        rotation (the input-uncertainty channel: bounds σ(T_i)), ``1/|W_u|``
        (effort: bounds σ(KS)), ``γ/|W_p|`` (acceleration: bounds the transmissibility).
    """
    from ..design.plant import acceleration_weight

    f = np.logspace(math.log10(f_min), math.log10(f_max), int(n))
    G = dp.P[list(dp.P.output_labels)[-dp.nmeas:], list(dp.P.input_labels)[-dp.ncon:]]
    H = sensitivities(G, K_design, f)
    w = dp.weights
    s = 2j * np.pi * f
    inv = {}
    b_t, b_r = (float(x) for x in w.input_uncertainty)
    wb = 2 * math.pi * w.input_uncertainty_corner_hz
    for label, b in (("translation", b_t), ("rotation", b_r)):
        if b > 0:
            inv[f"1/|W_Δ| ({label})"] = np.abs((s + wb) / (b * wb))
    if math.isfinite(w.effort_corner_hz):
        wu, k = 2 * math.pi * w.effort_corner_hz, w.effort_hf_ratio
        Wu = w.effort * (1 + s / wu) / (1 + s / (k * wu))
    else:
        Wu = np.full_like(s, w.effort)
    inv["1/|W_u| (effort)"] = 1 / np.abs(Wu)
    Wp = np.asarray(acceleration_weight(w)(s)).ravel()
    inv["γ/|W_p| (acceleration)"] = (gamma if gamma else 1.0) / np.abs(Wp)
    rank = {"T_o": dp.ncon}  # T_o = −G K (I − G K)⁻¹ passes through the ncon controls
    return {"freqs_hz": f, "sv": {k: _sv(v, rank.get(k)) for k, v in H.items()},
            "inverse_weights": inv, "gamma": gamma}


# --------------------------------------------------------------------------- figures
def plot_transmissibility_dense(curves: dict, name: str = "", *, linear_db=None,
                                nonlinear_db=None, envelope=None, path=None) -> Figure:
    """Per axis: the sampled loop's transmissibility as a continuous curve
    (:func:`dense_transmissibility`), the passive plant's and (``envelope``: ``freqs_hz``,
    ``min``, ``max``) the envelope over the uncertainty set behind it, the linear values at
    the dwell frequencies (``linear_db``: ``freqs_hz``, ``discrete``) and the nonlinear
    dwells (``nonlinear_db``: ``freqs_hz``, ``continuous``, ``sampled``) as markers, and the
    isolation targets."""
    fig = Figure(figsize=(12, 6.8), layout="constrained")
    axes = fig.subplots(2, 3, sharex=True)
    f = curves["freqs_hz"]
    for j, (ax, a) in enumerate(zip(axes.ravel(), AXES, strict=True)):
        if envelope is not None:
            ax.fill_between(envelope["freqs_hz"], envelope["min"][:, j], envelope["max"][:, j],
                            color="C0", alpha=0.2, lw=0, label="envelope over the set")
        ax.semilogx(f, curves["passive_db"][:, j], color="0.45", lw=1, ls="--",
                    label="passive (open loop)")
        ax.semilogx(f, curves["closed_db"][:, j], color="C0", lw=1.6,
                    label="closed loop (sampled, linear)")
        if linear_db is not None:
            ax.plot(linear_db["freqs_hz"], np.asarray(linear_db["discrete"], float)[:, j], "o",
                    color="C0", ms=4, label="linear at the dwell frequencies")
        if nonlinear_db is not None:
            for loop, mk, c in (("continuous", "s", "C1"), ("sampled", "D", "C2")):
                v = nonlinear_db.get(loop)
                if v is None:
                    continue
                v = np.array([[np.nan if x is None else x for x in row] for row in v], float)
                ax.plot(nonlinear_db["freqs_hz"], v[:, j], mk, mfc="none", color=c, ms=8,
                        label=f"nonlinear dwell ({loop} controller)")
        ax.plot([0.1], [-20], "v", color="C3", label="targets (−20 dB, −60 dB)")
        ax.plot([10.0], [-60], "v", color="C3")
        ax.axhline(0, color="k", lw=0.6)
        ax.set_title(a)
        ax.set_ylim(-130, 25)
        ax.grid(True, which="both", alpha=0.3)
        if j % 3 == 0:
            ax.set_ylabel("transmissibility (dB)")
        if j >= 3:
            ax.set_xlabel("frequency (Hz)")
    axes[0, 0].legend(fontsize=6.5, loc="lower left")
    fig.suptitle(f"{name}: stator → flotor acceleration")
    return save(fig, path)


def plot_disk_margins(margins: dict, name: str = "", path=None) -> Figure:
    """Multiloop balanced disk margin α versus frequency at the plant input (coil
    commands) and output (measurements), for each loop in ``margins`` (``sampled``,
    ``continuous``: :func:`aris_ctrl.design.margins.loop_margins` with its ``curves``), with
    the requirements (α ≥ 0.5 input, ≥ 0.3 output)."""
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    for loop, ls in (("sampled", "-"), ("continuous", "--")):
        if loop not in margins:
            continue
        c = margins[loop]["curves"]
        ax.semilogx(c["freqs_hz"], c["input_alpha"], ls, color="C0",
                    label=f"input (coil commands), {loop}")
        if "output_alpha" in c:
            ax.semilogx(c["output_freqs_hz"], c["output_alpha"], ls, color="C1",
                        label=f"output (measurements), {loop}")
    ax.axhline(0.5, color="C0", ls=":", lw=1)
    ax.axhline(0.3, color="C1", ls=":", lw=1)
    ax.set_ylim(0, 2.05)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("balanced disk margin α")
    ax.set_title(f"{name}: multiloop disk margin (control.disk_margins)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, path)


def plot_mu(mu: dict, name: str = "", path=None) -> Figure:
    """μ (upper bound) versus frequency: robust stability and, when computed, robust
    performance (:func:`aris_ctrl.design.robustness.mu_analysis`; ω = 0 drawn a third of
    the lowest frequency to its left)."""
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    f = np.asarray(mu["freqs_hz"], float)
    pos = f[f > 0]
    f_plot = np.where(f > 0, f, pos.min() / 3 if len(pos) else 1e-5)
    ax.semilogx(f_plot, mu["mu_rs"], "o-", ms=3, label="robust stability μ (upper bound)")
    if "mu_rp" in mu:
        ax.semilogx(f_plot, mu["mu_rp"], "s-", ms=3,
                    label="robust performance μ (requirement weight)")
    ax.axhline(1.0, color="k", lw=1)
    ax.set_xlabel("frequency (Hz; the first point is ω = 0)")
    ax.set_ylabel("μ")
    ax.set_title(f"{name}: μ over the parametric uncertainty (slycot ab13md); "
                 f"peak {mu['rs_peak']:.3g} at {mu['rs_peak_hz']:.3g} Hz", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, path)


def plot_loop_shapes(shapes: dict, name: str = "", path=None) -> Figure:
    """Singular values of S and T at the plant input and output and of KS
    (:func:`loop_shapes`), against the inverse weights that bound them."""
    fig = Figure(figsize=(13, 4.6), layout="constrained")
    axes = fig.subplots(1, 3, sharex=True)
    f, sv, inv = shapes["freqs_hz"], shapes["sv"], shapes["inverse_weights"]

    def draw(ax, key, color, label):
        s = 20 * np.log10(np.maximum(sv[key], 1e-300))
        ax.semilogx(f, s[:, 0], color=color, lw=1.6, label=f"σ̄({label})")
        ax.semilogx(f, s[:, -1], color=color, lw=0.8, ls="--", label=f"σ̲({label})")
    for ax, side, title in ((axes[0], "i", "plant input (u: commanded accelerations)"),
                            (axes[1], "o", "plant output (y: fused measurements)")):
        draw(ax, f"S_{side}", "C0", f"S_{side}")
        draw(ax, f"T_{side}", "C1", f"T_{side}")
        ax.set_title(title, fontsize=10)
    for label, mag in inv.items():
        if label.startswith("1/|W_Δ|"):
            axes[0].semilogx(f, 20 * np.log10(mag), ":", color="C3", label=label)
        elif label.startswith("γ/|W_p|"):
            axes[1].semilogx(f, 20 * np.log10(mag), ":", color="C3",
                             label=label + ", the transmissibility's bound")
    draw(axes[2], "KS", "C2", "KS")
    wu = next((m for k, m in inv.items() if k.startswith("1/|W_u|")), None)
    if wu is not None:
        axes[2].semilogx(f, 20 * np.log10(wu), ":", color="C3", label="1/|W_u| (effort)")
    axes[2].set_title("KS (output disturbance → control)", fontsize=10)
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlabel("frequency (Hz)")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("singular value (dB)")
    fig.suptitle(f"{name}: loop shapes in the design's normalised coordinates")
    return save(fig, path)


# --------------------------------------------------------------------------- markdown
def _fmt(v, nd=3):
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int | float):
        return "—" if not math.isfinite(v) else f"{v:.{nd}g}"
    return "—" if v is None else str(v)


def robustness_markdown(rob: dict, level: int = 2) -> list[str]:
    """Markdown lines for a robust analysis's summary
    (:func:`aris_ctrl.design.job.robustness_summary`): the nominal margins table (multiloop
    input / output α, worst coil gain and phase margins, the closed-loop poles), loop at a
    time, the worst case of each metric with the parameter vector that produced it, μ's
    peaks and the requirements."""
    from ..design.margins import alpha_to_gain_db, alpha_to_phase_deg

    h = "#" * level
    mg, worst, names = rob["margins"], rob["worst"], rob["parameters"]
    L = [f"{h} Nominal margins", "",
         "Loop convention u = K y; L_in = −K G (coil commands), L_out = −G K (measurements). "
         "Disk margins: `control.disk_margins`, balanced (skew 0); gain/phase margins: "
         "`control.stability_margins`, loop at a time (others closed).", "",
         "| loop | α input | at (Hz) | α output | at (Hz) | worst gain margin (coil) | "
         "worst phase margin (coil) | S-based α (min σ(I+L_in)) |",
         "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for loop, m in mg.items():
        wl = m.get("worst_loop", {})
        a = m["input"]["alpha"]
        out = m.get("output", {})
        L.append(f"| {loop} | {_fmt(a)} (±{_fmt(alpha_to_gain_db(a), 2)} dB, "
                 f"±{_fmt(alpha_to_phase_deg(a), 2)}°) | {_fmt(m['input']['frequency_hz'])} | "
                 f"{_fmt(out.get('alpha'))} | {_fmt(out.get('frequency_hz'))} | "
                 f"{_fmt(wl.get('gain_margin_db'))} dB ({wl.get('gain_channel', '')}) | "
                 f"{_fmt(wl.get('phase_margin_deg'))}° ({wl.get('phase_channel', '')}) | "
                 f"{_fmt(m['s_based_input']['s_based_alpha'])} |")
    nom = {r["key"]: r for r in rob["requirements"]}
    if "nominal_max_real_part" in nom:
        L += ["", f"Closed-loop poles (sampled loop, nominal): largest real part "
                  f"{_fmt(nom['nominal_max_real_part']['value'], 4)} 1/s, smallest damping "
                  f"ratio {_fmt(nom['nominal_min_damping']['value'], 3)}; transmissibility "
                  f"peak {_fmt(nom['nominal_peak_db']['value'], 3)} dB "
                  f"({nom['nominal_peak_db']['at']})."]
    loops = (mg.get("sampled") or {}).get("loops")
    if loops:
        L += ["", "Loop at a time, sampled loop:", "",
              "| coil | disk α | gain margin (dB) | at (Hz) | phase margin (°) | at (Hz) |",
              "|---|---:|---:|---:|---:|---:|"]
        for lm in loops:
            L.append(f"| {lm['channel']} | {_fmt(lm['disk_alpha'])} | "
                     f"{_fmt(lm['gain_margin_db'])} | {_fmt(lm['gain_margin_frequency_hz'])} | "
                     f"{_fmt(lm['phase_margin_deg'])} | {_fmt(lm['phase_margin_frequency_hz'])} |")
    m = rob["members"]
    L += ["", f"{h} Uncertainty set ({m['total']} members: nominal, {m['vertices']} vertices, "
              f"{m['samples']} samples)", "",
          "| metric | worst | member | axis |", "|---|---:|---|---|"]
    for w in worst.values():
        L.append(f"| {w['label']} | {_fmt(w['value'], 4)} | {w['kind']} {w['index']} | "
                 f"{w.get('axis', '')} |")
    L += ["", "Parameter vectors of the worst cases:", "",
          "| metric | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for key, w in worst.items():
        L.append(f"| {key} | " + " | ".join(_fmt(w["theta"][n], 3) for n in names) + " |")
    mu = rob.get("mu")
    if mu:
        L += ["", f"{h} μ (structured singular value, upper bound, slycot ab13md; continuous "
                  "loop)", "",
              f"Real parameters pulled out as an LFT: {', '.join(mu['parameters'])} (each "
              "component its own real δ, a superset of the box).", "",
              f"- robust stability: peak μ = {_fmt(mu['rs_peak'], 4)} at "
              f"{_fmt(mu['rs_peak_hz'])} Hz → guaranteed stable for the box scaled by "
              f"{_fmt(mu['rs_margin'], 4)}"]
        if "rp_peak" in mu:
            L.append(f"- robust performance (requirement weight): peak μ = "
                     f"{_fmt(mu['rp_peak'], 4)} at {_fmt(mu['rp_peak_hz'])} Hz")
        for key, what in (("rs_fallback_hz", "robust stability"),
                          ("rp_fallback_hz", "robust performance")):
            if mu.get(key):
                L.append(f"- {what}: ab13md's real-block bound failed at "
                         f"{len(mu[key])} frequencies ({', '.join(_fmt(x) for x in mu[key][:5])}"
                         f"{' …' if len(mu[key]) > 5 else ''} Hz); the complex-block bound "
                         "(conservative) stands in there")
    L += worst_member_markdown(rob.get("nonlinear"), level)
    L += ["", f"{h} Requirements (issue 13)", "",
          f"All met: {'yes' if rob['passed'] else '**no**'}.", "",
          "| requirement | value | limit | at | passed |", "|---|---:|---:|---|---|"]
    for r in rob["requirements"]:
        L.append(f"| {r['where']}: {r['description']} | {_fmt(r['value'], 4)} | "
                 f"{_fmt(r['limit'])} | {r['at'] or ''} | "
                 f"{'yes' if r['passed'] else '**no**'} |")
    return L + [""]


def worst_member_markdown(nl: dict | None, level: int = 2) -> list[str]:
    """The nonlinear broadband run at the worst member
    (:func:`aris_ctrl.design.worst_case.nonlinear_worst_case`) as Markdown lines, or none
    when it did not run."""
    if not nl:
        return []
    req, m = nl["requirement"], nl["margins"]
    spectrum = "the ISS-like spectrum" if nl["spectrum"] == "iss" else nl["spectrum"]
    return ["", f"{'#' * level} The nonlinear plant at the worst member", "",
            f"{nl['member']['kind']} {nl['member']['index']} (worst {nl['metric']}); "
            f"broadband run of {nl['duration_s']:.4g} s on {spectrum}: worst ⅓-octave band "
            f"margin {_fmt(req['worst_margin_db'], 3)} dB "
            f"({'met' if req['passed'] else 'MISSED'}); largest gap "
            f"{_fmt(m['max_gap_ft'], 4)} ft (rattle margin {_fmt(m['rattle_margin'], 3)}); "
            f"largest coil force {_fmt(m['max_force_lbf'], 4)} lbf (force margin "
            f"{_fmt(m['force_margin'], 3)})."]
