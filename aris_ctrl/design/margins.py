"""Stability margins of the ARIS loop, from python-control's own tools.

Loop convention (``shared/design.md``): the controller maps measurements to coil current
commands, ``u = K y`` (positive feedback as written), so the negative-feedback loop
transfers python-control expects are::

    L_in  = −K G     broken at the plant input (the coil commands), n_coils × n_coils
    L_out = −G K     broken at the measurements, n_meas × n_meas

with ``G`` the physical open loop from the coil commands (A) to the measurements
(accelerometer heads ft/s², gaps ft), coil lags included
(:meth:`aris_ctrl.design.plant.DesignPlant.analysis_plant`).  Continuous ``G`` and ``K``
give the continuous loop; a discrete ``K`` is closed around ``G`` sampled with a
zero-order hold (:func:`sampled_loop_plant`), the sampled loop.

What each number is
-------------------
* **Multiloop balanced disk margin** α (:func:`disk_margin`): ``control.disk_margins(L, ω,
  skew=0)``, i.e. 1/μ of ``S − ½I`` (the balanced sensitivity) for a diagonal complex
  perturbation — every channel's gain and phase may vary *at once*, independently, inside
  the disk D(α).  Gain margin ``[(2−α)/(2+α), (2+α)/(2−α)]``, phase margin ``2 atan(α/2)``;
  α = 0.5 is ±4.4 dB / ±28°.
* **Loop-at-a-time disk margin** (:func:`loop_at_a_time`): the same on the SISO loop of
  channel i with every other channel closed, ``l_i = 1/[(I + L)⁻¹]_ii − 1``.  The multiloop
  α is never larger than the smallest loop-at-a-time α (the diagonal perturbations of one
  channel are a subset of the multiloop set).
* **Classic gain and phase margins** per channel, loop at a time: ``control.stability_margins``
  on ``l_i`` (its frequency response on the grid, interpolated: the FRD method; the
  polynomial method is useless at these orders).  The gain margin is the smallest
  ``|20 log10 GM|`` over every phase crossing (a gain *reduction* counts too), the phase
  margin the smallest ``|PM|`` over every gain crossover.
* **S-based margin** (:func:`sensitivity_margin`): ``min σ(I + L) = 1/‖S‖∞`` (skew +1), a
  different, less symmetric number, kept as a cross-check
  (:func:`aris_ctrl.design.synthesis.stability_margins` computes it too).

``control.disk_margins`` evaluates a μ upper bound (slycot ``ab13md``) per frequency, which
is slow on a 17 × 17 loop: :func:`disk_margin` uses a log grid of a few hundred points from
1e-4 Hz to Nyquist and refines it around the minimum.

References
----------
Seiler, P., Packard, A., Gahinet, P., "An introduction to disk margins", IEEE Control
Systems Magazine 40(5), 2020.  Blight, J. D., Dailey, R. L., Gangsaas, D., "Practical
control law design for aircraft using multivariable techniques", Int. J. Control 59(1),
1994 (disk margins as a generalisation of MIL-F-9490D's ±6 dB / ±45°).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field

import control as ct
import numpy as np

__all__ = ["DiskMargin", "LoopMargin", "loop_transfer", "frequency_grid", "disk_margin",
           "disk_margin_curve", "loop_at_a_time", "sensitivity_margin", "loop_margins",
           "sampled_loop_plant", "alpha_to_gain_db", "alpha_to_phase_deg", "siso_loop"]


def alpha_to_gain_db(alpha: float) -> float:
    """Balanced disk margin → symmetric gain margin, dB (``20 log10((2+α)/(2−α))``)."""
    return math.inf if alpha >= 2 else 20 * math.log10((2 + alpha) / (2 - alpha))


def alpha_to_phase_deg(alpha: float) -> float:
    """Balanced disk margin → phase margin, degrees (``2 atan(α/2)``)."""
    return math.degrees(2 * math.atan(alpha / 2))


@dataclass
class DiskMargin:
    """A balanced disk margin and where it was found.

    Attributes
    ----------
    alpha : float
        The disk margin (``inf``: none found on the grid).
    frequency_hz : float
        Where the minimum is.
    gain_margin_db, phase_margin_deg : float
        ±dB and ±deg of the disk.
    at_lowest_frequency : bool
        The minimum is at the grid's lowest frequency (still falling there: the margin may be
        smaller below the grid).
    freqs_hz, alphas : ndarray
        The curve α(f) on the grid (refinement points included, sorted).
    """

    alpha: float
    frequency_hz: float
    gain_margin_db: float
    phase_margin_deg: float
    at_lowest_frequency: bool = False
    freqs_hz: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    alphas: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    def summary(self) -> dict:
        d = asdict(self)
        d.pop("freqs_hz")
        d.pop("alphas")
        return d


@dataclass
class LoopMargin:
    """Loop-at-a-time margins of one channel (the others closed)."""

    channel: str
    disk: DiskMargin
    gain_margin_db: float
    gain_margin_frequency_hz: float
    phase_margin_deg: float
    phase_margin_frequency_hz: float

    def summary(self) -> dict:
        return {"channel": self.channel, "disk_alpha": self.disk.alpha,
                "disk_frequency_hz": self.disk.frequency_hz,
                "gain_margin_db": self.gain_margin_db,
                "gain_margin_frequency_hz": self.gain_margin_frequency_hz,
                "phase_margin_deg": self.phase_margin_deg,
                "phase_margin_frequency_hz": self.phase_margin_frequency_hz}


def _plain(sys, dt=None) -> ct.StateSpace:
    s = ct.ss(sys)
    return ct.ss(s.A, s.B, s.C, s.D, s.dt if dt is None else dt)


def sampled_loop_plant(G: ct.StateSpace, dt: float) -> ct.StateSpace:
    """``G`` sampled with a zero-order hold at ``dt`` (``control.sample_system``), names
    kept."""
    Gd = ct.sample_system(G, dt, method="zoh")
    return ct.ss(Gd.A, Gd.B, Gd.C, Gd.D, dt, inputs=list(G.input_labels),
                 outputs=list(G.output_labels), states=list(G.state_labels))


def loop_transfer(G: ct.StateSpace, K: ct.StateSpace, at: str = "input") -> ct.StateSpace:
    """The negative-feedback loop transfer for ``u = K y``: ``−K G`` (``at="input"``) or
    ``−G K`` (``at="output"``).  A discrete ``K`` needs ``G`` discrete at the same rate
    (:func:`sampled_loop_plant`)."""
    Gs, Ks = _plain(G), _plain(K)
    if Ks.dt not in (0, None) and Gs.dt in (0, None):
        raise ValueError("a discrete controller needs the plant sampled at its rate "
                         "(sampled_loop_plant)")
    if at == "input":
        return -(Ks * Gs)
    if at == "output":
        return -(Gs * Ks)
    raise ValueError(f"at must be 'input' or 'output', got {at!r}")


def frequency_grid(dt: float | None = None, n: int = 300, f_min: float = 1e-4,
                   f_max: float | None = None) -> np.ndarray:
    """A log grid, Hz, from ``f_min`` to Nyquist (``0.5/dt``; ``f_max`` overrides, default
    1 kHz without ``dt``)."""
    if f_max is None:
        f_max = 0.5 / dt if dt else 1e3
    return np.logspace(math.log10(f_min), math.log10(f_max), int(n))


def disk_margin_curve(L: ct.StateSpace, freqs_hz) -> np.ndarray:
    """α(f): ``control.disk_margins(L, 2πf, skew=0, returnall=True)``, shape (len(f),)."""
    f = np.asarray(freqs_hz, float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        dm, _gm, _pm = ct.disk_margins(L, 2 * np.pi * f, skew=0.0, returnall=True)
    return np.asarray(dm, float)


def disk_margin(L: ct.StateSpace, freqs_hz=None, *, refine: int = 24) -> DiskMargin:
    """The balanced disk margin of ``L`` (SISO or MIMO) on a grid, refined near its minimum.

    Parameters
    ----------
    L : control.StateSpace
        Negative-feedback loop transfer (:func:`loop_transfer`), continuous or discrete.
    freqs_hz : array_like, optional
        Default :func:`frequency_grid` (300 points from 1e-4 Hz to Nyquist).
    refine : int
        Extra log-spaced points between the minimum's two grid neighbours (0: none).

    Returns
    -------
    DiskMargin
    """
    f = frequency_grid(L.dt if L.dt not in (0, None, True) else None) if freqs_hz is None \
        else np.asarray(freqs_hz, float)
    a = disk_margin_curve(L, f)
    k = int(np.argmin(a))
    if refine and len(f) > 2:
        lo, hi = f[max(k - 1, 0)], f[min(k + 1, len(f) - 1)]
        fr = np.logspace(math.log10(lo), math.log10(hi), refine + 2)[1:-1]
        ar = disk_margin_curve(L, fr)
        f = np.concatenate([f, fr])
        a = np.concatenate([a, ar])
        order = np.argsort(f)
        f, a = f[order], a[order]
        k = int(np.argmin(a))
    alpha = float(a[k])
    return DiskMargin(alpha=alpha, frequency_hz=float(f[k]),
                      gain_margin_db=alpha_to_gain_db(alpha),
                      phase_margin_deg=alpha_to_phase_deg(alpha),
                      at_lowest_frequency=bool(k == 0), freqs_hz=f, alphas=a)


def siso_loop(L: ct.StateSpace, i: int) -> ct.StateSpace:
    """Channel ``i``'s SISO loop with every other channel closed (unity negative feedback):
    ``l_i = 1/[(I + L)⁻¹]_ii − 1``."""
    n = L.ninputs
    E = np.eye(n)
    E[i, i] = 0.0
    T = ct.feedback(_plain(L), ct.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), E,
                                     L.dt), sign=-1)
    return ct.ss(T.A, T.B[:, [i]], T.C[[i], :], T.D[[i]][:, [i]], L.dt)


def _classic(l: ct.StateSpace, f: np.ndarray):
    """Gain (dB) and phase (deg) margins with their frequencies from the FRD method."""
    w = 2 * np.pi * f
    resp = l.frequency_response(w)
    H = np.asarray(resp.complex).reshape(-1)
    frd = ct.frd(H, w)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _sm, w180, wc, _ws = ct.stability_margins(frd, returnall=True)
    gm, pm = np.atleast_1d(gm), np.atleast_1d(pm)
    gm_db, f_gm = math.inf, math.nan
    if gm.size:
        g = np.abs(20 * np.log10(np.asarray(gm, float)))
        j = int(np.argmin(g))
        gm_db, f_gm = float(g[j]), float(np.atleast_1d(w180)[j] / (2 * np.pi))
    pm_deg, f_pm = math.inf, math.nan
    if pm.size:
        p = np.abs(np.asarray(pm, float))
        j = int(np.argmin(p))
        pm_deg, f_pm = float(p[j]), float(np.atleast_1d(wc)[j] / (2 * np.pi))
    return gm_db, f_gm, pm_deg, f_pm


def loop_at_a_time(L: ct.StateSpace, freqs_hz=None, names=None, *, refine: int = 12,
                   classic_points: int = 4000) -> list[LoopMargin]:
    """Loop-at-a-time margins of every channel of ``L``: the balanced disk margin
    (``control.disk_margins`` on :func:`siso_loop`) and the classic gain and phase margins
    (``control.stability_margins`` on its response over a dense grid of
    ``classic_points`` from the grid's ends)."""
    f = frequency_grid(L.dt if L.dt not in (0, None, True) else None) if freqs_hz is None \
        else np.asarray(freqs_hz, float)
    fc = np.logspace(math.log10(f[0]), math.log10(f[-1]), classic_points)
    names = list(names) if names is not None else [f"loop{i + 1}" for i in range(L.ninputs)]
    out = []
    for i in range(L.ninputs):
        li = siso_loop(L, i)
        dm = disk_margin(li, f, refine=refine)
        out.append(LoopMargin(names[i], dm, *_classic(li, fc)))
    return out


def sensitivity_margin(L: ct.StateSpace, freqs_hz) -> dict:
    """The S-based margin ``min_f σ_min(I + L(j2πf)) = 1/‖S‖∞`` (skew +1; a cross-check,
    not the balanced disk margin)."""
    f = np.asarray(freqs_hz, float)
    H = np.asarray(L.frequency_response(2 * np.pi * f).complex)
    if H.ndim == 1:
        H = H.reshape(1, 1, -1)
    n = H.shape[0]
    s = np.array([np.linalg.svd(np.eye(n) + H[:, :, k], compute_uv=False).min()
                  for k in range(len(f))])
    k = int(np.argmin(s))
    return {"s_based_alpha": float(s[k]), "frequency_hz": float(f[k])}


def loop_margins(G: ct.StateSpace, K: ct.StateSpace, freqs_hz=None, *, n: int = 300,
                 f_min: float = 1e-4, f_max: float | None = None, outputs: bool = True,
                 per_loop: bool = True, refine: int = 24) -> dict:
    """Every margin of the loop ``u = K y`` around ``G``: multiloop disk margins at the
    input and (``outputs``) the output, loop-at-a-time disk and classic margins per coil
    (``per_loop``), and the S-based cross-check.

    Parameters
    ----------
    G : control.StateSpace
        Commands → measurements (continuous; sampled here with a zero-order hold when ``K``
        is discrete), named inputs and outputs.
    K : control.StateSpace
        Measurements → commands, continuous or discrete.
    freqs_hz : array_like, optional
        Default: ``n`` log points from ``f_min`` to Nyquist (the continuous loop: to
        ``f_max``, default 1 kHz).

    Returns
    -------
    dict
        ``input``, ``output`` (DiskMargin summaries), ``loops`` (per coil:
        :meth:`LoopMargin.summary`), ``worst_loop`` (smallest gain and phase margins and
        which coil), ``s_based_input``, ``sampled`` (bool), ``curves`` (f, α at the input
        and output: for plots).
    """
    sampled = K.dt not in (0, None)
    Gl = sampled_loop_plant(G, float(K.dt)) if sampled and G.dt in (0, None) else G
    f = frequency_grid(float(K.dt) if sampled else None, n, f_min, f_max) \
        if freqs_hz is None else np.asarray(freqs_hz, float)
    Lin = loop_transfer(Gl, K, "input")
    din = disk_margin(Lin, f, refine=refine)
    out = {"sampled": sampled, "input": din.summary(),
           "s_based_input": sensitivity_margin(Lin, f),
           "curves": {"freqs_hz": din.freqs_hz.tolist(), "input_alpha": din.alphas.tolist()}}
    if outputs:
        dout = disk_margin(loop_transfer(Gl, K, "output"), f, refine=refine)
        out["output"] = dout.summary()
        out["curves"]["output_freqs_hz"] = dout.freqs_hz.tolist()
        out["curves"]["output_alpha"] = dout.alphas.tolist()
    if per_loop:
        loops = loop_at_a_time(Lin, f, names=list(G.input_labels), refine=0)
        out["loops"] = [lm.summary() for lm in loops]
        g = min(loops, key=lambda m: m.gain_margin_db)
        p = min(loops, key=lambda m: m.phase_margin_deg)
        d = min(loops, key=lambda m: m.disk.alpha)
        out["worst_loop"] = {"gain_margin_db": g.gain_margin_db, "gain_channel": g.channel,
                             "phase_margin_deg": p.phase_margin_deg,
                             "phase_channel": p.channel, "disk_alpha": d.disk.alpha,
                             "disk_channel": d.channel}
    return out
