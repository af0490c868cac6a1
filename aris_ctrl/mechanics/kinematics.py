"""Inverse kinematics of all the linkages, their singular (full-extension) limits, and the
flotor's rattle space — the role the reference gave its CAD package, ENVISION (§2, fig. 3).

Everything here is built from the one definition of a linkage in :mod:`aris_ctrl.mechanics.linkage`:
the closed-form inverse :func:`~aris_ctrl.mechanics.linkage.chain_inverse` is the analytic start and
the forward kinematics :func:`~aris_ctrl.mechanics.linkage.chain_kinematics` (which interprets
:data:`~aris_ctrl.mechanics.linkage.CHAIN`) is the closure that Newton's method refines and that the
reported residual measures.  The numeric CasADi Functions are built once per model by
:class:`Kinematics`.

Pose
----
A flotor pose is the 6-vector ``[r, theta]`` of the simulation state
(:mod:`aris_ctrl.mechanics.plant`): ``r`` the mass centre's displacement from home, ft, in the home
frame H (the rack's own axes at home); ``theta`` body-fixed 1-2-3 angles (roll, pitch,
yaw) from H to the flotor frame F, rad.

Full extension and the margin to it
-----------------------------------
Linkage *i* reaches the flotor through a pushrod of length ``Lp`` (lower stinger O to
upper stinger A2) and an arm that swings about the flotor-fixed cross-flexure axis
``F_i3``, so the upper stinger lies on a circle about the cross flexure F1.  The pose is
reachable when the sphere of radius ``Lp`` about O meets that circle; the linkage is
*singular* where the two are tangent: arm and pushrod then lie in one plane with the
flexure axis (collinear when the pushrod is square to the axis), the chain Jacobian loses
rank, and the linkage can push the flotor no further.  Two measures, both reported:

* **transmission** ``τ = cos Q2 cos Q3`` (= P2 · A2, the cosine of the angle between the
  pushrod and the direction in which the arm swings): 1 at home, 0 at the limit.  The
  simulator stops a run when some ``τ`` falls below 0.05
  (:data:`DEFAULT_TRANSMISSION_LIMIT`, about 3° from the limit).
* **span margin**, ft: the linkage's span ``s = |O F1|`` measured against its extremes
  along the same direction (O→F1 fixed in F_i, flotor orientation unchanged).  With
  ``u`` the unit span direction in F_i axes, ``c`` the cross-flexure vector (A2→F1, arm
  axes) and ``k± = u3 c3 ± |c_xy| √(u1² + u2²)``, the span is singular at
  ``s_ext = k+ + √(k+² + Lp² − |c|²)`` (**fully extended**, ``reach = +1``) and at
  ``s_fold = k− + √(k−² + Lp² − |c|²)`` (**folded**, ``reach = −1``).  When the span is
  square to the flexure axis these are ``Lp + La`` and ``Lp − La`` (``La = |c|``): the
  text-book "span = pushrod + arm" and "span = |pushrod − arm|".  The span margin is
  ``min(s_ext − s, s − s_fold)``: positive inside, 0 at the limit, and negative — the
  distance beyond the extreme, ft — for a pose the linkage cannot reach (``|reach| > 1``
  in :func:`~aris_ctrl.mechanics.linkage.chain_inverse`).

Close to the limit the span margin goes as ``τ²`` (a double root): ``τ = 0.05`` is a span
within a few 1e-4 ft of its extreme.  The *nearest* linkage of a pose is the one with the
smallest transmission (the simulator's event criterion); for an unreachable pose, the one
furthest beyond its extreme.

Rattle space
------------
:meth:`Kinematics.axis_limits` finds, along and about each flotor (H) axis in both
senses, the largest translation or rotation before a linkage reaches its limit (span margin
0, found on a grid and refined by Brent's method), and the one at the simulator's threshold
``τ = 0.05``; :meth:`Kinematics.workspace_boundary` samples the boundary of the
translational workspace at zero rotation along rays from home (the boundary as seen from
home: the first limit along each ray).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from ..conventions import AXES, JOINT_NAMES, TRANSMISSION_LIMIT
from ..errors import ArisError, SingularConfigurationError
from ..model.data import Model
from .linkage import chain_inverse, chain_kinematics, euler123, home_branch, pose_kinematics

__all__ = [
    "AXIS_NAMES",
    "CONVERGED",
    "DEFAULT_TRANSMISSION_LIMIT",
    "HOME_STEP",
    "AxisLimit",
    "Kinematics",
    "Margin",
    "PoseSolution",
    "RattleSpace",
    "UnreachablePoseError",
    "WorkspaceBoundary",
    "dcm_to_euler123",
    "pose_vector",
]

#: The full-extension limit on the transmission (:data:`~aris_ctrl.conventions.TRANSMISSION_LIMIT`).
DEFAULT_TRANSMISSION_LIMIT = TRANSMISSION_LIMIT

#: Largest closure residual (ft, DCM elements) accepted as a solution.
CONVERGED = 1e-9

#: Continuation steps (ft, rad) of Newton's method started at home.
HOME_STEP = (0.02, 0.01)

#: Names of the six pose components (H axes), with their units.
AXIS_NAMES = AXES
AXIS_UNITS = ("ft", "ft", "ft", "rad", "rad", "rad")

#: Points of a linkage returned by :meth:`Kinematics.points` (see plant.chain_kinematics).
POINT_NAMES = ("O", "A2", "Po", "F1", "Ao", "A3", "Fo")


class UnreachablePoseError(SingularConfigurationError):
    """A pose that some linkages cannot reach.

    Attributes
    ----------
    pose : ndarray (6,)
    actuators : list of int
        1-based numbers of the linkages that cannot reach the pose.
    excess : dict
        actuator → how far its span lies beyond its extreme, ft (> 0).
    kinds : dict
        actuator → ``"extension"`` (too long) or ``"fold"`` (too short).
    """

    def __init__(self, pose, actuators, excess, kinds, spans, limits):
        self.pose = np.asarray(pose, float)
        self.actuators = list(actuators)
        self.excess = dict(excess)
        self.kinds = dict(kinds)
        parts = []
        for a in self.actuators:
            what = ("beyond full extension" if kinds[a] == "extension"
                    else "short of its folded length")
            parts.append(f"actuator {a} span {spans[a]:.6f} ft is {excess[a]:.3g} ft {what} "
                         f"({limits[a]:.6f} ft)")
        super().__init__(f"pose {_fmt_pose(self.pose)} is out of reach: " + "; ".join(parts))


def _fmt_pose(pose) -> str:
    p = np.asarray(pose, float)
    return (f"r = ({p[0]:.6g}, {p[1]:.6g}, {p[2]:.6g}) ft, "
            f"θ = ({p[3]:.6g}, {p[4]:.6g}, {p[5]:.6g}) rad")


def pose_vector(translate=(0.0, 0.0, 0.0), rotate=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The pose 6-vector from a translation (ft, H axes) and 1-2-3 angles (rad)."""
    return np.concatenate([np.asarray(translate, float).ravel(),
                           np.asarray(rotate, float).ravel()])


def dcm_to_euler123(R) -> np.ndarray:
    """Body-fixed 1-2-3 angles of a DCM (columns: turned axes in the original frame) —
    the inverse of :func:`aris_ctrl.mechanics.linkage.euler123` for |pitch| < 90°."""
    R = np.asarray(R, float)
    return np.array([np.arctan2(-R[1, 2], R[2, 2]),
                     np.arctan2(R[0, 2], np.hypot(R[0, 0], R[0, 1])),
                     np.arctan2(-R[0, 1], R[0, 0])])


# --------------------------------------------------------------------------- results
@dataclass
class Margin:
    """How far a pose is from the nearest singular (full-extension or folded) linkage.

    Arrays have one entry per linkage (index 0 = actuator 1).

    Attributes
    ----------
    pose : ndarray (6,)
    transmission : ndarray
        ``cos Q2 cos Q3`` on the home branch (1 at home, 0 at the limit; 0 when out of reach).
    reach : ndarray
        ``c/√(a² + b²)`` of :func:`~aris_ctrl.mechanics.linkage.chain_inverse`: +1 fully extended,
        −1 folded, beyond ±1 out of reach.
    span : ndarray
        ``|O F1|``, ft.
    span_extended, span_folded : ndarray
        The span's extremes along its current direction, ft (see the module docstring).
    span_margin : ndarray
        ``min(span_extended − span, span − span_folded)``, ft; negative when out of reach.
    actuator : int
        1-based number of the nearest linkage (smallest transmission; if some are out of
        reach, the one furthest beyond its extreme).
    """

    pose: np.ndarray
    transmission: np.ndarray
    reach: np.ndarray
    span: np.ndarray
    span_extended: np.ndarray
    span_folded: np.ndarray
    span_margin: np.ndarray
    actuator: int = field(init=False)

    def __post_init__(self):
        if np.any(self.span_margin < 0):
            self.actuator = int(np.argmin(self.span_margin)) + 1
        else:
            self.actuator = int(np.argmin(np.abs(self.transmission))) + 1

    @property
    def reachable(self) -> bool:
        return bool(np.all(self.span_margin >= -1e-12))

    def kind(self, actuator: int | None = None) -> str:
        """``"extension"`` or ``"fold"``: the limit linkage ``actuator`` is nearer to."""
        a = self.actuator if actuator is None else actuator
        return "extension" if self.reach[a - 1] >= 0 else "fold"

    def limit_span(self, actuator: int | None = None) -> float:
        a = self.actuator if actuator is None else actuator
        return float(self.span_extended[a - 1] if self.kind(a) == "extension"
                     else self.span_folded[a - 1])

    @property
    def min_transmission(self) -> float:
        return float(self.transmission[self.actuator - 1])

    @property
    def min_span_margin(self) -> float:
        """The smallest span margin over the linkages, ft (may belong to another linkage
        than :attr:`actuator` when two are close to their limits)."""
        return float(np.min(self.span_margin))

    def describe(self, actuator: int | None = None) -> str:
        a = self.actuator if actuator is None else actuator
        i = a - 1
        word = "full extension" if self.kind(a) == "extension" else "the folded limit"
        if self.span_margin[i] < 0:
            return (f"actuator {a} cannot reach: span {self.span[i]:.6f} ft is "
                    f"{-self.span_margin[i]:.4g} ft beyond {word} ({self.limit_span(a):.6f} ft)")
        return (f"actuator {a} nearest {word}: transmission {self.transmission[i]:.4g}, "
                f"span {self.span[i]:.6f} ft, {self.span_margin[i]:.4g} ft from its limit "
                f"{self.limit_span(a):.6f} ft")

    def __str__(self):
        return self.describe()


@dataclass
class PoseSolution:
    """The 6n joint angles of a flotor pose.

    Attributes
    ----------
    pose : ndarray (6,)
        ``[r (ft, H), theta (rad)]``.
    q : ndarray (6n,)
        Joint angles, rad, the reference's order Q1 … Q(6n) (linkage i: Q(1+6n) … Q(6+6n)).
    residual : ndarray (n,)
        Forward-kinematics closure residual of each chain: the largest of |ΔFo| (ft) and
        |ΔR_F| (DCM elements) between the pose and the chain's flotor.
    iterations : int
        Newton steps taken after the start.
    margin : Margin
    """

    pose: np.ndarray
    q: np.ndarray
    residual: np.ndarray
    iterations: int
    margin: Margin

    @property
    def angles(self) -> np.ndarray:
        """The angles as an (n, 6) array: row = linkage, columns = :data:`JOINT_NAMES`."""
        return self.q.reshape(-1, 6)

    def table(self) -> str:
        """The angles, transmissions, spans and margins as a text table."""
        m = self.margin
        head = (f"{'act':>3}  " + "  ".join(f"{f'Q{j + 1}+6n':>10}" for j in range(6))
                + f"  {'transm.':>8}  {'span ft':>9}  {'margin ft':>10}  {'limit':>9}")
        rows = [head, f"{'':>3}  " + "  ".join(f"{n[:10]:>10}" for n in JOINT_NAMES)]
        for i, qi in enumerate(self.angles):
            a = i + 1
            mark = " *" if a == m.actuator else ""
            rows.append(f"{a:>3}  " + "  ".join(f"{v:>10.6f}" for v in qi)
                        + f"  {m.transmission[i]:>8.5f}  {m.span[i]:>9.6f}"
                        f"  {m.span_margin[i]:>10.3e}  {m.kind(a):>9}{mark}")
        return "\n".join(rows)


@dataclass
class AxisLimit:
    """The largest motion along (or about) one flotor axis in one sense.

    Attributes
    ----------
    axis : str
        ``x``, ``y``, ``z`` (translation, ft) or ``roll``, ``pitch``, ``yaw`` (rotation, rad).
    sign : int
        +1 or −1.
    limit : float
        Signed displacement (ft) or angle (rad) at which the first linkage reaches its
        singular limit (span margin 0, transmission 0); ``inf`` if none within the search.
    actuator : int
        1-based number of that linkage (the lowest-numbered of :attr:`actuators`).
    kind : str
        ``"extension"`` or ``"fold"``.
    at_threshold : float
        Signed displacement or angle at which the smallest transmission first reaches the
        threshold (the simulator's event, 0.05 by default).
    actuator_at_threshold : int
    actuators, actuators_at_threshold : tuple of int
        Every linkage reaching the limit (threshold) there: the symmetric nominal layout
        often brings two to it at once (span margins equal to 1e-9 ft, transmissions to
        1e-9).
    """

    axis: str
    sign: int
    limit: float
    actuator: int
    kind: str
    at_threshold: float
    actuator_at_threshold: int
    actuators: tuple = ()
    actuators_at_threshold: tuple = ()

    @property
    def unit(self) -> str:
        return AXIS_UNITS[AXIS_NAMES.index(self.axis)]


@dataclass
class RattleSpace:
    """Per-axis limits of the flotor's motion (12 entries: six axes, both senses)."""

    limits: list
    threshold: float

    def get(self, axis: str, sign: int) -> AxisLimit:
        for a in self.limits:
            if a.axis == axis and a.sign == sign:
                return a
        raise KeyError((axis, sign))

    def table(self) -> str:
        head = (f"{'axis':>5} {'sense':>5}  {'limit':>10} {'unit':>4}  {'actuator':>9}  "
                f"{'kind':>9}  {f'at τ={self.threshold:g}':>10}  {'actuator':>9}")
        rows = [head]
        for a in self.limits:
            acts = ",".join(map(str, a.actuators or (a.actuator,)))
            acts_t = ",".join(map(str, a.actuators_at_threshold or (a.actuator_at_threshold,)))
            rows.append(f"{a.axis:>5} {'+' if a.sign > 0 else '-':>5}  {a.limit:>10.5f} "
                        f"{a.unit:>4}  {acts:>9}  {a.kind:>9}  {a.at_threshold:>10.5f}  "
                        f"{acts_t:>9}")
        return "\n".join(rows)


@dataclass
class WorkspaceBoundary:
    """Sampled boundary of the translational workspace at zero rotation.

    Attributes
    ----------
    elevation, azimuth : ndarray (n_el,), (n_az,)
        Ray directions, rad: ``d = (cos el cos az, cos el sin az, sin el)`` in H axes.
    radius : ndarray (n_el, n_az)
        Distance from home to the first singular pose along each ray, ft.
    actuator : ndarray (n_el, n_az) of int
        1-based linkage reaching its limit there.
    kind : ndarray (n_el, n_az) of str
    """

    elevation: np.ndarray
    azimuth: np.ndarray
    radius: np.ndarray
    actuator: np.ndarray
    kind: np.ndarray

    @property
    def directions(self) -> np.ndarray:
        el, az = np.meshgrid(self.elevation, self.azimuth, indexing="ij")
        return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)

    @property
    def points(self) -> np.ndarray:
        """(n_el, n_az, 3) boundary points, ft, H axes relative to home."""
        return self.directions * self.radius[..., None]


# --------------------------------------------------------------------------- the solver
class Kinematics:
    """Inverse and forward kinematics of every linkage of a model, as CasADi Functions
    built once (construction takes a fraction of a second; a pose then takes tens of µs).

    Parameters
    ----------
    model : params.Model
    """

    def __init__(self, model: Model):
        self.model = model
        self.n_act = n = model.n_actuators
        self.home_position, self.R_S_H = p0, R_H = model.home_pose()
        links = model.linkages
        self.branches = tuple(home_branch(lk, p0, R_H) for lk in links)

        pose = ca.SX.sym("pose", 6)
        p, R_F, _ = pose_kinematics(ca.vertcat(pose, ca.SX.zeros(6)), R_H, p0)
        inv = [chain_inverse(lk, p, R_F, b) for lk, b in zip(links, self.branches, strict=True)]
        q_c = ca.vertcat(*[v[0] for v in inv])
        reach, tau, span = (ca.vertcat(*[v[j] for v in inv]) for j in (1, 2, 3))
        s_ext, s_fold = (ca.vertcat(*e) for e in zip(*[_span_extremes(lk, p, R_F)
                                                       for lk in links], strict=True))
        margin = ca.fmin(s_ext - span, span - s_fold)
        self._margin = ca.Function("span_margin", [pose], [margin, tau])

        # Newton on the forward-kinematics closure, every chain at once (block diagonal)
        q = ca.SX.sym("q", 6 * n)
        steps, resid = [], []
        for i, lk in enumerate(links):
            qi = q[6 * i:6 * i + 6]
            fk = chain_kinematics(lk, qi)
            Rc = fk["R_F"]
            skew = ca.mtimes(R_F.T, Rc) - ca.mtimes(Rc.T, R_F)
            e = ca.vertcat(fk["Fo"] - p, 0.5 * ca.vertcat(skew[2, 1], skew[0, 2], skew[1, 0]))
            step = qi - ca.solve(ca.jacobian(e, qi), e)
            steps.append(ca.atan2(ca.sin(step), ca.cos(step)))
            resid.append(ca.fmax(ca.norm_inf(fk["Fo"] - p), ca.norm_inf(ca.vec(Rc - R_F))))
        self._step = ca.Function("ik_newton_step", [pose, q], [ca.vertcat(*steps)],
                                 ["pose", "q"], ["q_next"])
        self._residual = ca.Function("ik_closure", [pose, q], [ca.vertcat(*resid)],
                                     ["pose", "q"], ["residual"])
        # the closed form and its closure residual in one call (one Python round trip)
        self._closed = ca.Function(
            "ik_closed_form", [pose],
            [q_c, reach, tau, span, s_ext, s_fold, margin, self._residual(pose, q_c)],
            ["pose"], ["q", "reach", "transmission", "span", "span_extended", "span_folded",
                       "span_margin", "residual"])
        # the same as one flat vector: a single DM → numpy conversion per pose
        self._closed_flat = ca.Function("ik_closed_form_flat", [pose],
                                        [ca.vertcat(*self._closed(pose))])
        self._split = np.cumsum([6 * n] + [n] * 6)

        # forward kinematics: points of every linkage (S), and the pose through any chain
        fks = [chain_kinematics(lk, q[6 * i:6 * i + 6]) for i, lk in enumerate(links)]
        self._points = ca.Function(
            "linkage_points", [q], [ca.horzcat(*[f[k] for f in fks]) for k in POINT_NAMES]
            + [ca.horzcat(*[f["R_A"] for f in fks]), ca.horzcat(*[f["R_P"] for f in fks])],
            ["q"], list(POINT_NAMES) + ["R_A", "R_P"])
        q6 = ca.SX.sym("q6", 6)
        self._chain_pose = []
        for lk in links:
            f = chain_kinematics(lk, q6)
            self._chain_pose.append(ca.Function(f"pose_through_{lk.index}", [q6],
                                                [f["Fo"], f["R_F"]]))

    # ------------------------------------------------------------------ evaluation
    def _eval_closed(self, pose):
        flat = self._closed_flat(np.asarray(pose, float)).full().ravel()
        return np.split(flat, self._split)

    def margin(self, translate=None, rotate=None, *, pose=None) -> Margin:
        """The pose's distance to the nearest singular linkage (see :class:`Margin`).

        Give the pose either as ``translate`` (ft, H) and ``rotate`` (rad, 1-2-3) or as
        the 6-vector ``pose`` (also accepts a 12-state; the twist is ignored)."""
        pose = self._pose(translate, rotate, pose)
        _, reach, tau, span, s_ext, s_fold, marg, _ = self._eval_closed(pose)
        return Margin(pose, tau, reach, span, s_ext, s_fold, marg)

    @staticmethod
    def _pose(translate, rotate, pose):
        if pose is None:
            pose = pose_vector(translate if translate is not None else (0, 0, 0),
                               rotate if rotate is not None else (0, 0, 0))
        pose = np.asarray(pose, float).ravel()
        if pose.shape not in ((6,), (12,)):
            raise ValueError(f"a pose has 6 components (or a state 12), got {pose.shape}")
        if not np.all(np.isfinite(pose)):
            raise ValueError(f"non-finite pose {pose}")
        return pose[:6].copy()

    def _unreachable(self, m: Margin) -> UnreachablePoseError:
        bad = [i + 1 for i in np.argsort(m.span_margin) if m.span_margin[i] < -1e-12]
        return UnreachablePoseError(
            m.pose, bad, {a: -float(m.span_margin[a - 1]) for a in bad},
            {a: m.kind(a) for a in bad}, {a: float(m.span[a - 1]) for a in bad},
            {a: m.limit_span(a) for a in bad})

    def inverse(self, translate=None, rotate=None, *, pose=None, start: str = "analytic",
                tol: float = 1e-13, max_iter: int = 30) -> PoseSolution:
        """All 6n joint angles of a flotor pose, on the branch continuous from home.

        Parameters
        ----------
        translate : (3,) ft, H axes;  rotate : (3,) rad, body 1-2-3 from H
            Or ``pose``, the 6-vector (or a 12-state).
        start : {"analytic", "home"}
            Newton's start: the closed-form solution
            (:func:`~aris_ctrl.mechanics.linkage.chain_inverse`,
            normally exact to round-off, so Newton only verifies it), or all angles zero,
            continued along the straight path from home in steps of at most
            :data:`HOME_STEP` (independent of the closed form; ~2 ms a pose).
        tol : float
            Closure residual (ft, DCM elements) at which Newton stops.

        Raises
        ------
        UnreachablePoseError
            If some linkage cannot reach the pose; names the linkages and how far (ft)
            their spans lie beyond their extremes.
        ArisError
            If Newton leaves a closure residual above :data:`CONVERGED` (names the linkages).
        """
        pose = self._pose(translate, rotate, pose)
        if start not in ("analytic", "home"):
            raise ValueError("start must be 'analytic' or 'home'")
        q0, reach, tau, span, s_ext, s_fold, marg, res0 = self._eval_closed(pose)
        m = Margin(pose, tau, reach, span, s_ext, s_fold, marg)
        if not m.reachable:
            raise self._unreachable(m)
        it = 0
        if start == "analytic":
            q, res = q0, res0
        else:
            # continuation from home along s·pose, s: 0 → 1, so that Newton follows the
            # branch continuous from home (started far away it can converge to a linkage's
            # other assembly, the arm swung to the far side of the pushrod)
            n_sub = int(np.ceil(max(np.abs(pose[:3]).max() / HOME_STEP[0],
                                    np.abs(pose[3:]).max() / HOME_STEP[1], 1.0)))
            q = np.zeros(6 * self.n_act)
            for s in np.linspace(0.0, 1.0, n_sub + 1)[1:-1]:
                ps = s * pose
                q, _, k = self._newton(ps, q, np.array(self._residual(ps, q)).ravel(),
                                       1e-10, max_iter)
                it += k
            res = np.array(self._residual(pose, q)).ravel()
        q, res, k = self._newton(pose, q, res, tol, max_iter)
        it += k
        if not np.max(res) < CONVERGED:
            bad = [f"actuator {i + 1} ({r:.2g})" for i, r in enumerate(res)
                   if not r < CONVERGED]
            raise ArisError(f"inverse kinematics of {_fmt_pose(pose)} did not converge "
                            f"(start {start!r}): closure residual of " + ", ".join(bad))
        return PoseSolution(pose=pose, q=q, residual=res, iterations=it, margin=m)

    def _newton(self, pose, q, res, tol, max_iter):
        it = 0
        while np.max(res) > tol and it < max_iter:
            q_new = np.array(self._step(pose, q)).ravel()
            res_new = np.array(self._residual(pose, q_new)).ravel()
            it += 1
            if not np.all(np.isfinite(res_new)) or np.max(res_new) >= np.max(res):
                break  # at round-off (or stalled next to a singular pose): keep the best
            q, res = q_new, res_new
        return q, res, it

    def inverse_many(self, poses, *, start: str = "analytic", newton_steps: int = 1,
                     tol: float = 1e-13, check: bool = True):
        """Vectorized :meth:`inverse` of N poses (rows; 6-vectors or 12-states).

        Returns
        -------
        q : ndarray (N, 6n)
        residual : ndarray (N, n)
            Closure residual after at most ``newton_steps`` Newton steps (none once every
            residual is below ``tol``; a step is kept only where it lowers the residual).
        """
        P = np.atleast_2d(np.asarray(poses, float))[:, :6]
        N = len(P)
        out = [np.array(v).T for v in self._closed.map(N)(P.T)]
        q = out[0] if start == "analytic" else np.zeros((N, 6 * self.n_act))
        if check:
            bad = np.flatnonzero(np.any(out[6] < -1e-12, axis=1))
            if len(bad):
                b = bad[0]
                raise self._unreachable(Margin(P[b], out[2][b], out[1][b], out[3][b],
                                               out[4][b], out[5][b], out[6][b]))
        step, resf = self._step.map(N), self._residual.map(N)
        res = out[7] if start == "analytic" else np.array(resf(P.T, q.T)).T
        for _ in range(newton_steps):
            if np.max(res) <= tol:
                break
            q_new = np.array(step(P.T, q.T)).T
            res_new = np.array(resf(P.T, q_new.T)).T
            better = np.all(np.isfinite(res_new), axis=1) & (res_new.max(1) < res.max(1))
            q[better], res[better] = q_new[better], res_new[better]
        return q, res

    def forward(self, q6, actuator: int = 1) -> np.ndarray:
        """The flotor pose (6-vector) given one linkage's six angles (reference order)."""
        Fo, R_F = self._chain_pose[actuator - 1](np.asarray(q6, float))
        Fo, R_F = np.array(Fo).ravel(), np.array(R_F)
        r = self.R_S_H.T @ (Fo - self.home_position)
        return pose_vector(r, dcm_to_euler123(self.R_S_H.T @ R_F))

    def from_actuator(self, q6, actuator: int = 1, **kw) -> PoseSolution:
        """The reference's kinematical model (ENVISION, §2): actuator ``actuator``'s six
        angles give the flotor pose, and the pose the other linkages' angles.

        The given six angles are kept for their own linkage (even on the other branch);
        the others are solved on their home branches.  Raises
        :class:`UnreachablePoseError` if another linkage cannot follow.
        """
        q6 = np.asarray(q6, float).ravel()
        if q6.shape != (6,):
            raise ValueError(f"expected the six angles of one linkage, got {q6.shape}")
        if not 1 <= actuator <= self.n_act:
            raise ValueError(f"actuator must be 1…{self.n_act}, got {actuator}")
        pose = self.forward(q6, actuator)
        sol = self.inverse(pose=pose, **kw)
        k = actuator - 1
        sol.q[6 * k:6 * k + 6] = q6
        sol.residual = np.array(self._residual(pose, sol.q)).ravel()
        return sol

    def closure(self, pose, q) -> np.ndarray:
        """Closure residual of every chain (ft / DCM elements) for angles ``q`` at ``pose``."""
        return np.array(self._residual(np.asarray(pose, float)[:6], np.asarray(q, float))).ravel()

    def points(self, q) -> dict:
        """Linkage points for the angles ``q`` (6n): name → (n, 3) array in H axes, ft,
        relative to the flotor's home mass centre; plus ``R_A``, ``R_P`` (n, 3, 3), the arm
        and pushrod DCMs in H axes (columns: unit vectors)."""
        out = self._points(np.asarray(q, float))
        pts = {}
        for name, v in zip(list(POINT_NAMES) + ["R_A", "R_P"], out, strict=True):
            v = np.array(v)
            if name in ("R_A", "R_P"):
                pts[name] = np.stack([self.R_S_H.T @ v[:, 3 * i:3 * i + 3]
                                      for i in range(self.n_act)])
            else:
                pts[name] = (v.T - self.home_position) @ self.R_S_H
        return pts

    def flotor_frame(self, pose):
        """Mass centre (H axes, relative to home, ft) and DCM (columns: F axes in H)."""
        pose = np.asarray(pose, float)[:6]
        return pose[:3].copy(), np.array(ca.evalf(euler123(ca.DM(pose[3:6]))))

    def cross_flexures_in_flotor(self) -> np.ndarray:
        """(n, 3) cross-flexure points F1 in flotor axes relative to the mass centre, ft."""
        return np.array([-lk.flotor_dcm @ lk.flotor_com for lk in self.model.linkages])

    # ------------------------------------------------------------------ rattle space
    def _min_margin(self, poses):
        """(N,) smallest span margin, (N,) its linkage, (N,) smallest |τ| for N poses."""
        P = np.atleast_2d(poses)
        marg, tau = (np.array(v).T for v in self._margin.map(len(P))(P.T))
        return marg.min(1), marg.argmin(1), np.abs(tau).min(1)

    def _first_crossing(self, direction, s_max, n_grid, fun):
        """Smallest s in (0, s_max] where fun(s·direction) first changes sign (from > 0)."""
        s = np.linspace(0.0, s_max, n_grid + 1)
        vals = fun(s[:, None] * direction[None, :])
        neg = np.flatnonzero(vals <= 0)
        if len(neg) == 0:
            return None
        j = int(neg[0])
        if vals[j] == 0:
            return float(s[j])
        return brentq(lambda t: float(fun((t * direction)[None, :])[0]), s[j - 1], s[j],
                      xtol=1e-14, rtol=4 * np.finfo(float).eps, maxiter=200)

    def axis_limits(self, threshold: float = DEFAULT_TRANSMISSION_LIMIT, *,
                    max_translation: float = 2.0, max_rotation: float = 1.0,
                    n_grid: int = 2000) -> RattleSpace:
        """Largest translation along and rotation about each flotor (H) axis, both senses,
        before a linkage reaches its singular limit, and before the smallest transmission
        reaches ``threshold``.  The search runs up to ``max_translation`` ft and
        ``max_rotation`` rad (``inf`` when no linkage reaches its limit within them)."""
        out = []
        for k, name in enumerate(AXIS_NAMES):
            for sign in (1, -1):
                d = np.zeros(6)
                d[k] = sign
                s_max = max_translation if k < 3 else max_rotation
                lim = self._first_crossing(d, s_max, n_grid,
                                           lambda P: self._min_margin(P)[0])
                if lim is None:
                    out.append(AxisLimit(name, sign, sign * np.inf, 0, "", sign * np.inf, 0))
                    continue
                m = self.margin(pose=lim * d)
                acts = tuple(int(i) + 1 for i in
                             np.flatnonzero(m.span_margin <= m.span_margin.min() + 1e-9))
                thr = self._first_crossing(d, lim, n_grid,
                                           lambda P: self._min_margin(P)[2] - threshold)
                thr = lim if thr is None else thr
                mt = self.margin(pose=thr * d)
                tau = np.abs(mt.transmission)
                acts_t = tuple(int(i) + 1 for i in np.flatnonzero(tau <= tau.min() + 1e-9))
                out.append(AxisLimit(name, sign, sign * lim, acts[0], m.kind(acts[0]),
                                     sign * thr, acts_t[0], acts, acts_t))
        return RattleSpace(out, threshold)

    def workspace_boundary(self, n_elevation: int = 19, n_azimuth: int = 36, *,
                           max_radius: float = 2.0, n_grid: int = 200,
                           iterations: int = 48) -> WorkspaceBoundary:
        """Boundary of the translational workspace at zero rotation, sampled along
        ``n_elevation × n_azimuth`` rays from home (elevation −90°…90°, azimuth
        0…360° exclusive): the first singular pose along each ray, by a grid search and
        simultaneous bisection (to ``max_radius · 2^-iterations``)."""
        el = np.linspace(-np.pi / 2, np.pi / 2, n_elevation)
        az = np.linspace(0.0, 2 * np.pi, n_azimuth, endpoint=False)
        E, A = np.meshgrid(el, az, indexing="ij")
        D = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1)
        D = D.reshape(-1, 3)
        nd = len(D)
        s = np.linspace(0.0, max_radius, n_grid + 1)
        P = np.zeros((nd * len(s), 6))
        P[:, :3] = (D[:, None, :] * s[None, :, None]).reshape(-1, 3)
        vals = self._min_margin(P)[0].reshape(nd, len(s))
        neg = vals <= 0
        has = neg.any(1)
        j = np.where(has, neg.argmax(1), len(s) - 1)
        lo, hi = s[np.maximum(j - 1, 0)], s[j]
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            Q = np.zeros((nd, 6))
            Q[:, :3] = D * mid[:, None]
            inside = self._min_margin(Q)[0] > 0
            lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
        radius = np.where(has, 0.5 * (lo + hi), np.inf)
        Q = np.zeros((nd, 6))
        Q[:, :3] = D * np.where(has, radius, 0.0)[:, None]
        _, reach, *_rest, marg, _ = (np.array(v).T for v in self._closed.map(nd)(Q.T))
        act = marg.argmin(1)
        kind = np.where(reach[np.arange(nd), act] >= 0, "extension", "fold")
        shape = (n_elevation, n_azimuth)
        return WorkspaceBoundary(el, az, radius.reshape(shape), (act + 1).reshape(shape),
                                 kind.reshape(shape))


def _span_extremes(lk, p_Fo, R_F):
    """The span's singular lengths along its current direction (module docstring).

    The cross flexure F1 and the O→F1 vector in F_i axes are formed as in
    :func:`~aris_ctrl.mechanics.linkage.chain_inverse` (the pose's flexure point, not a chain's)."""
    R_Fi = ca.mtimes(R_F, ca.SX(lk.flotor_dcm))
    F1 = p_Fo - ca.mtimes(R_Fi, ca.SX(lk.flotor_com.reshape(3, 1)))
    w = ca.mtimes(R_Fi.T, F1 - ca.SX(lk.lower_stinger.reshape(3, 1)))
    u = w / ca.norm_2(w)
    c = np.asarray(lk.cross_flexure, float)
    c_xy, c2 = float(np.hypot(c[0], c[1])), float(c @ c)
    Lp2 = lk.pushrod_length ** 2
    rho_u = ca.sqrt(u[0] ** 2 + u[1] ** 2)
    ext = []
    for sgn in (1.0, -1.0):
        k = u[2] * float(c[2]) + sgn * c_xy * rho_u
        ext.append(k + ca.sqrt(k * k + Lp2 - c2))
    return ext[0], ext[1]
