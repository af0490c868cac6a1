"""3-D views of the ARIS configuration (matplotlib): the reference's ENVISION pictures.

A view shows, in the rack's home axes H (ft, origin at the flotor's home mass centre):
the stator attachment points (lower stingers O, black triangles, numbered), the pushrods
(O → upper stinger A2, blue), the arms (A2 → cross flexure F1, orange; the thin dashed
extension A2 → A3 is the lever to the Lorentz coil), the flotor as a box (the bounding box
of its cross flexures, translucent grey) with its mass centre and axes, and — highlighted
in red and labelled — the linkage nearest its singular (full-extension or folded) limit.

* :func:`plot_pose` — one pose (optionally with a close-up of the critical linkage in the
  plane of its pushrod and arm, home configuration ghosted);
* :func:`plot_times` — the configuration at chosen times of a :class:`SimulationResult`
  (and at its full-extension event);
* :func:`animate` — a GIF (Pillow) or MP4 (when ffmpeg exists) of a simulation;
* :func:`plot_rattle_space` — per-axis limits and the translational workspace boundary.

Every function writes its file whole (a temporary file, then renamed) and returns the
:class:`matplotlib.figure.Figure`; no pyplot state is used, so any backend (Agg in tests)
works.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import animation
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from ..errors import ArisError
from ..files import atomic_path
from ..mechanics.kinematics import Kinematics, RattleSpace, WorkspaceBoundary

__all__ = ["Configuration", "configuration", "draw_configuration", "draw_closeup", "margin_label",
           "plot_pose", "plot_times", "animate", "plot_rattle_space", "save_figure"]

PUSHROD_COLOR = "#2b6cb0"
ARM_COLOR = "#dd8a1c"
HIGHLIGHT = "#d62728"
GHOST = "#9a9a9a"


class Configuration:
    """The geometry of one pose, ready to draw (H axes, ft, relative to home).

    Attributes
    ----------
    pose : ndarray (6,)
    q : ndarray (6n,)
    points : dict
        ``O``, ``A2``, ``F1``, ``A3``, ``Fo`` … → (n, 3); ``R_A``, ``R_P`` → (n, 3, 3).
    centre : ndarray (3,)
        Flotor mass centre.
    R : ndarray (3, 3)
        Flotor DCM in H (columns: F axes).
    margin : Margin
    """

    def __init__(self, kin: Kinematics, pose, q=None):
        self.kin = kin
        self.pose = np.asarray(pose, float)[:6].copy()
        if q is None:
            sol = kin.inverse(pose=self.pose)
            q, self.margin = sol.q, sol.margin
        else:
            self.margin = kin.margin(pose=self.pose)
        self.q = np.asarray(q, float)
        self.points = kin.points(self.q)
        self.centre, self.R = kin.flotor_frame(self.pose)

    def box_corners(self, half=None) -> np.ndarray:
        """(8, 3) corners of the flotor box (half extents ``half`` in F, ft)."""
        h = _box_half(self.kin) if half is None else np.asarray(half, float)
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return self.centre + (signs * h) @ self.R.T

    def angle_to_collinear(self, actuator: int) -> float:
        """Angle (rad) between the pushrod's line and the arm's line A2→F1 of ``actuator``:
        0 when collinear (fully extended or folded back along the pushrod)."""
        i = actuator - 1
        p = self.points["A2"][i] - self.points["O"][i]
        a = self.points["F1"][i] - self.points["A2"][i]
        c = abs(p @ a) / (np.linalg.norm(p) * np.linalg.norm(a))
        return float(np.arccos(min(1.0, c)))


def configuration(kin: Kinematics, pose, q=None) -> Configuration:
    """The :class:`Configuration` of ``pose`` (6-vector or 12-state)."""
    return Configuration(kin, pose, q)


def _box_half(kin: Kinematics) -> np.ndarray:
    return np.abs(kin.cross_flexures_in_flotor()).max(axis=0)


_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))
_EDGES = ((0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5),
          (2, 6), (3, 7))


def _resolve_highlight(cfg: Configuration, highlight):
    if highlight is None or highlight is False:
        return None
    if highlight == "nearest":
        tau = np.abs(cfg.margin.transmission)
        if cfg.margin.reachable and tau.max() - tau.min() < 1e-6:
            return None  # e.g. at home: every linkage equally far from its limit
        return cfg.margin.actuator
    a = int(highlight)
    if not 1 <= a <= cfg.kin.n_act:
        raise ValueError(f"highlight must be an actuator 1…{cfg.kin.n_act}")
    return a


def margin_label(cfg: Configuration, actuator: int | None = None) -> str:
    """One line: the margin of ``actuator`` (default the nearest) to its limit."""
    m = cfg.margin
    if actuator is None and _resolve_highlight(cfg, "nearest") is None:
        return (f"every linkage equally far from its limit: τ = {m.transmission.min():.3f}, "
                f"span margin {m.span_margin.min():.3g} ft")
    a = m.actuator if actuator is None else actuator
    i = a - 1
    word = "extended" if m.kind(a) == "extension" else "folded"
    if m.span_margin[i] < 0:
        return f"actuator {a}: beyond {word} limit by {-m.span_margin[i]:.3g} ft"
    return (f"actuator {a} nearest {word} limit: τ = {m.transmission[i]:.3f}, span "
            f"{m.span[i]:.5f} ft ({m.span_margin[i]:.2g} ft to go)")


def draw_configuration(ax, cfg: Configuration, *, highlight="nearest", ghost=None,
                       labels: bool = True, box: bool = True, axes_triad: bool = True,
                       legend: bool = True, margin_text: str | None = "corner"):
    """Draw ``cfg`` on a 3-D axes ``ax``.

    Parameters
    ----------
    highlight : "nearest", int or None
        The linkage drawn in red and labelled with its margin ("nearest": the one with the
        smallest transmission, none when all are equal, as at home).
    ghost : Configuration, optional
        Drawn in thin grey behind (e.g. home).
    margin_text : {"corner", None}
        Where to write the highlighted linkage's margin (``None``: not at all; the caller
        may use :func:`margin_label` in a title).
    """
    hi = _resolve_highlight(cfg, highlight)
    P = cfg.points
    if ghost is not None:
        G = ghost.points
        for i in range(cfg.kin.n_act):
            seg = np.array([G["O"][i], G["A2"][i], G["F1"][i]])
            ax.plot(*seg.T, color=GHOST, lw=0.8, ls="--", zorder=1)
        if box:
            C = ghost.box_corners()
            for e in _EDGES:
                ax.plot(*C[list(e)].T, color=GHOST, lw=0.6, ls=":", zorder=1)
    if box:
        C = cfg.box_corners()
        ax.add_collection3d(Poly3DCollection([C[list(f)] for f in _FACES], facecolor="#c8ccd2",
                                             edgecolor="#8a919c", linewidths=0.6, alpha=0.12))
    ax.scatter(*cfg.centre, color="k", marker="o", s=30, depthshade=False, zorder=5)
    if axes_triad:
        L = 0.6 * float(_box_half(cfg.kin).min())
        for j, name in enumerate(("F1", "F2", "F3")):
            tip = cfg.centre + L * cfg.R[:, j]
            ax.plot(*np.array([cfg.centre, tip]).T, color="k", lw=1.0)
            ax.text(*tip, name, fontsize=7, color="k")
    ax.scatter(*P["O"].T, marker="^", color="k", s=28, depthshade=False)
    for i in range(cfg.kin.n_act):
        a = i + 1
        red = a == hi
        pc, ac = (HIGHLIGHT, HIGHLIGHT) if red else (PUSHROD_COLOR, ARM_COLOR)
        lw = 3.6 if red else 2.6
        ax.plot(*np.array([P["O"][i], P["A2"][i]]).T, color=pc, lw=lw, solid_capstyle="round")
        ax.plot(*np.array([P["A2"][i], P["F1"][i]]).T, color=ac, lw=lw + 1.2,
                solid_capstyle="round")
        ax.plot(*np.array([P["A2"][i], P["A3"][i]]).T, color=ac, lw=1.0, ls="--")
        ax.scatter(*P["F1"][i], color=ac, s=12, depthshade=False)
        if labels:
            ax.text(*(P["O"][i] + 0.12 * (P["O"][i] - cfg.centre)
                      / np.linalg.norm(P["O"][i] - cfg.centre)), str(a),
                    fontsize=8, color=HIGHLIGHT if red else "k",
                    fontweight="bold" if red else "normal", ha="center", va="center")
    if hi is not None:
        i = hi - 1
        ax.scatter(*P["A2"][i], s=90, facecolor="none", edgecolor=HIGHLIGHT, lw=1.2,
                   depthshade=False)
        if margin_text == "corner":
            ax.text2D(0.99, 0.99, margin_label(cfg, hi), transform=ax.transAxes,
                      fontsize=8, color=HIGHLIGHT, ha="right", va="top")
    _equal_axes(ax, np.vstack([P["O"], cfg.box_corners() if box else P["F1"]]))
    ax.set_xlabel("x (ft)")
    ax.set_ylabel("y (ft)")
    ax.set_zlabel("z (ft)")
    if legend:  # proxies, so that the highlight colour never stands for every linkage
        ax.plot([], [], "ko", ms=5, label="flotor mass centre")
        ax.plot([], [], "k^", ms=5, label="lower stingers (stator)")
        ax.plot([], [], color=PUSHROD_COLOR, lw=2.6, label="pushrods")
        ax.plot([], [], color=ARM_COLOR, lw=3.8, label="arms (dashed: coil lever)")
        if hi is not None:
            ax.plot([], [], color=HIGHLIGHT, lw=3.6, label=f"actuator {hi}, nearest its limit")
        if ghost is not None:
            ax.plot([], [], color=GHOST, lw=0.8, ls="--", label="home")
        ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    return ax


def _equal_axes(ax, pts):
    lo, hi = pts.min(0), pts.max(0)
    c, r = 0.5 * (lo + hi), 0.5 * float((hi - lo).max()) * 1.05
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_box_aspect((1, 1, 1))


def draw_closeup(ax, cfg: Configuration, actuator: int, home: Configuration | None = None):
    """2-D close-up of one linkage: each configuration drawn in the plane of its own
    pushrod and arm, lower stinger O at the origin, pushrod along +x — so the angle at the
    upper stinger is true (90° at home; the lines become collinear at full extension, or
    the arm folds back along the pushrod)."""
    i = actuator - 1

    def plane(c):
        P = c.points
        O, A2, F1 = P["O"][i], P["A2"][i], P["F1"][i]
        e1 = (A2 - O) / np.linalg.norm(A2 - O)
        a = F1 - A2
        e2 = a - (a @ e1) * e1
        if np.linalg.norm(e2) < 1e-12 * np.linalg.norm(a):  # exactly collinear
            e2 = np.cross(e1, [1.0, 0.0, 0.0] if abs(e1[0]) < 0.9 else [0.0, 1.0, 0.0])
        e2 /= np.linalg.norm(e2)
        return {k: np.array([(P[k][i] - O) @ e1, (P[k][i] - O) @ e2])
                for k in ("O", "A2", "F1", "A3")}

    def linkage(c, color, lw, ls, label):
        q = plane(c)
        ax.plot(*np.array([q["O"], q["A2"]]).T, color=color, lw=lw, ls=ls,
                label=f"pushrod {label}")
        ax.plot(*np.array([q["A2"], q["F1"]]).T, color=color, lw=lw + 2.5, ls=ls, alpha=0.75,
                solid_capstyle="round", label=f"arm {label}")
        ax.plot(*q["O"], "k^", ms=8)
        ax.plot(*q["A2"], "o", color=color, ms=6)
        ax.plot(*q["F1"], "s", color=color, ms=6)
        return q

    if home is not None:
        qh = linkage(home, GHOST, 1.6, "--", "at home")
        ax.annotate("F1 at home", qh["F1"], xytext=(8, -4), textcoords="offset points",
                    fontsize=7, color="0.4")
    q = linkage(cfg, HIGHLIGHT, 2.4, "-", "now")
    m = cfg.margin
    word = "fully extended" if m.kind(actuator) == "extension" else "folded"
    txt = [f"actuator {actuator}, nearest its {word} limit",
           f"transmission cos Q2 cos Q3 = {m.transmission[i]:.4f}",
           f"span |O F1| = {m.span[i]:.5f} ft (limit {m.limit_span(actuator):.5f} ft)",
           f"pushrod and arm {np.degrees(cfg.angle_to_collinear(actuator)):.1f}° from "
           "collinear"]
    if home is not None:
        txt.append(f"(at home {np.degrees(home.angle_to_collinear(actuator)):.1f}°, "
                   f"span {home.margin.span[i]:.4f} ft)")
    ax.text(0.02, 0.02, "\n".join(txt), transform=ax.transAxes, fontsize=8, va="bottom",
            bbox=dict(boxstyle="round", fc="white", ec="0.7"))
    ax.annotate("O, lower stinger", q["O"], xytext=(4, 10), textcoords="offset points",
                fontsize=7.5)
    ax.annotate("A2, upper stinger", q["A2"], xytext=(-30, 12), textcoords="offset points",
                fontsize=7.5, color=HIGHLIGHT)
    ax.annotate("F1, cross flexure", q["F1"], xytext=(-40, -16), textcoords="offset points",
                fontsize=7.5, color=HIGHLIGHT)
    pts = np.array([v for c in ((cfg, home) if home is not None else (cfg,))
                    for v in plane(c).values()])
    lo, hi = pts.min(0), pts.max(0)
    pad = 0.08 * float((hi - lo).max())
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(min(lo[1], -0.35 * (hi[0] - lo[0])) - pad, max(hi[1], 0.1) + 2.5 * pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("along the pushrod, from the lower stinger (ft)")
    ax.set_ylabel("in the plane of pushrod and arm (ft)")
    ax.set_title(f"actuator {actuator} in the plane of its pushrod and arm", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=7)
    return ax


def save_figure(fig: Figure, path, dpi: int = 130) -> Path:
    """Save ``fig`` to ``path`` whole (temporary file in the same folder, then renamed)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    return path


def plot_pose(kin: Kinematics, pose, path=None, *, q=None, title: str | None = None,
              highlight="nearest", closeup: bool = True, ghost_home: bool = True,
              elev: float = 22.0, azim: float = -58.0, dpi: int = 130) -> Figure:
    """Figure of the configuration at ``pose`` (and, with ``closeup``, of the highlighted
    linkage in its plane, home ghosted); saved to ``path`` if given."""
    cfg = Configuration(kin, pose, q)
    home = Configuration(kin, np.zeros(6))
    hi = _resolve_highlight(cfg, highlight)
    fig = Figure(figsize=(13.5, 6.6) if closeup and hi else (8, 7.5), layout="constrained")
    if closeup and hi:
        gs = fig.add_gridspec(1, 2, width_ratios=(1.35, 1))
        ax = fig.add_subplot(gs[0], projection="3d")
        draw_closeup(fig.add_subplot(gs[1]), cfg, hi, home if ghost_home else None)
    else:
        ax = fig.add_subplot(projection="3d")
    draw_configuration(ax, cfg, highlight=hi, ghost=home if ghost_home else None)
    ax.view_init(elev=elev, azim=azim)
    p = cfg.pose
    fig.suptitle(title or (f"ARIS configuration: r = ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) ft, "
                           f"roll-pitch-yaw = ({p[3]:.4f}, {p[4]:.4f}, {p[5]:.4f}) rad"),
                 fontsize=11)
    if path is not None:
        save_figure(fig, path, dpi)
    return fig


def _state_at(result, t):
    k = int(np.argmin(np.abs(result.t - t)))
    return result.t[k], result.x[k]


def plot_times(kin: Kinematics, result, times=(), path=None, *, event: bool = True,
               columns: int = 3, elev: float = 22.0, azim: float = -58.0,
               dpi: int = 110) -> Figure:
    """The configuration at chosen times (s; the nearest output time) of a simulation,
    plus its full-extension event if it has one and ``event``."""
    frames = [(*_state_at(result, t), None) for t in times]
    if event and result.event is not None:
        frames.append((result.event.time, result.event.state, "event"))
    if not frames:
        raise ValueError("no times to show")
    n = len(frames)
    cols = min(columns, n)
    rows = -(-n // cols)
    fig = Figure(figsize=(5.2 * cols, 5.0 * rows), layout="constrained")
    home = Configuration(kin, np.zeros(6))
    for k, (t, x, tag) in enumerate(frames):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        cfg = Configuration(kin, x)
        draw_configuration(ax, cfg, ghost=home, legend=k == 0, axes_triad=False,
                           margin_text=None)
        ax.view_init(elev=elev, azim=azim)
        ax.set_title(f"t = {t:.3f} s" + (" (full-extension event)" if tag else "")
                     + f", |r| = {np.linalg.norm(x[:3]):.4f} ft\n" + margin_label(cfg),
                     fontsize=8.5)
    if path is not None:
        save_figure(fig, path, dpi)
    return fig


def animate(kin: Kinematics, result, path, *, fps: int = 15, max_frames: int = 120,
            elev: float = 22.0, azim: float = -58.0, dpi: int = 80) -> Path:
    """Animation of a simulation: ``.gif`` (Pillow) or ``.mp4`` (needs ffmpeg).

    At most ``max_frames`` frames, evenly spaced over the output times (the event state
    is the last frame when the run stopped at one)."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext == ".gif":
        writer = animation.PillowWriter(fps=fps)
    elif ext == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise ArisError(f"{path}: MP4 needs ffmpeg, which was not found; write a .gif")
        writer = animation.FFMpegWriter(fps=fps)
    else:
        raise ArisError(f"{path}: animations are .gif or .mp4")
    idx = np.unique(np.linspace(0, len(result.t) - 1, min(max_frames, len(result.t)))
                    .round().astype(int))
    frames = [(result.t[k], result.x[k]) for k in idx]
    if result.event is not None:
        frames.append((result.event.time, result.event.state))
    fig = Figure(figsize=(6.4, 6.0), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    home = Configuration(kin, np.zeros(6))

    def draw(k):
        t, x = frames[k]
        ax.clear()
        cfg = Configuration(kin, x)
        draw_configuration(ax, cfg, ghost=home, legend=False, axes_triad=False,
                           margin_text=None)
        ax.view_init(elev=elev, azim=azim)
        ax.set_title(f"t = {t:.2f} s   |r| = {np.linalg.norm(x[:3]):.4f} ft\n"
                     + margin_label(cfg), fontsize=8)
        return ()

    anim = animation.FuncAnimation(fig, draw, frames=len(frames), blit=False)
    with atomic_path(path) as tmp:
        anim.save(tmp, writer=writer, dpi=dpi)
    return path


def plot_rattle_space(rattle: RattleSpace, boundary: WorkspaceBoundary | None = None,
                      path=None, *, dpi: int = 120) -> Figure:
    """Bar charts of the per-axis limits (translation ft, rotation rad, both senses, with
    the linkages reaching their limits) and, if given, the sampled boundary of the
    translational workspace coloured by the linkage that limits it."""
    fig = Figure(figsize=(13, 5.4) if boundary is not None else (8, 5), layout="constrained")
    gs = fig.add_gridspec(2, 2 if boundary is not None else 1,
                          width_ratios=(1, 1.2) if boundary is not None else None)
    for row, (axes, unit) in enumerate(((("x", "y", "z"), "ft"),
                                        (("roll", "pitch", "yaw"), "rad"))):
        ax = fig.add_subplot(gs[row, 0])
        for k, name in enumerate(axes):
            for sign in (1, -1):
                a = rattle.get(name, sign)
                ax.barh(k, a.limit, color="#7aa6d6" if sign > 0 else "#e0a96d",
                        edgecolor="k", lw=0.5)
                acts = ",".join(map(str, a.actuators or (a.actuator,)))
                ax.text(a.limit, k, f" {a.limit:+.4f} ({acts}) " if sign > 0
                        else f" {a.limit:+.4f} ({acts}) ",
                        ha="left" if sign > 0 else "right", va="center", fontsize=7.5)
        lim = max(abs(rattle.get(n, s).limit) for n in axes for s in (1, -1)
                  if np.isfinite(rattle.get(n, s).limit))
        ax.set_xlim(-1.6 * lim, 1.6 * lim)
        ax.set_yticks(range(3), axes)
        ax.axvline(0, color="k", lw=0.6)
        ax.set_xlabel(f"limit ({unit}); actuator reaching its limit in brackets")
        ax.grid(axis="x", alpha=0.3)
    fig.axes[0].set_title("rattle space: largest motion along / about each flotor axis "
                          "before a linkage reaches its limit", fontsize=10)
    if boundary is not None:
        import matplotlib as mpl

        ax = fig.add_subplot(gs[:, 1], projection="3d")
        Pt = boundary.points
        act = boundary.actuator
        Pt = np.concatenate([Pt, Pt[:, :1]], axis=1)  # close in azimuth
        act = np.concatenate([act, act[:, :1]], axis=1)
        cmap = mpl.colormaps["tab10"]
        colors = cmap((act - 1) % 10)
        ax.plot_surface(Pt[..., 0], Pt[..., 1], Pt[..., 2], facecolors=colors,
                        rstride=1, cstride=1, linewidth=0.2, edgecolor="k", alpha=0.85,
                        shade=False)
        for a in np.unique(boundary.actuator):
            ax.plot([], [], "s", color=cmap((a - 1) % 10), label=f"actuator {a}")
        ax.legend(loc="upper left", fontsize=7, ncols=2)
        _equal_axes(ax, Pt.reshape(-1, 3))
        ax.set_xlabel("x (ft)")
        ax.set_ylabel("y (ft)")
        ax.set_zlabel("z (ft)")
        r = boundary.radius[np.isfinite(boundary.radius)]
        ax.set_title(f"translational workspace at zero rotation\n(first limit along rays "
                     f"from home; radius {r.min():.3f}…{r.max():.3f} ft)", fontsize=10)
    if path is not None:
        save_figure(fig, path, dpi)
    return fig
