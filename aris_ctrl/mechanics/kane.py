"""A generic Kane's-method engine on CasADi symbolics (Autolev's vocabulary, no ARIS in it).

Every vector is a 3×1 CasADi ``SX`` column of components in the engine's base frame ``N``;
every frame carries its direction-cosine matrix ``R`` (columns: the frame's unit vectors in
N), its angular velocity ``omega`` and angular acceleration ``alpha`` in N.  Frames come from
simple rotations (Autolev ``SIMPROT``), constant rotations, or explicit kinematics; points
from the two-point formulas (``V2PTS``, ``A2PTS``) or explicit kinematics.

The system has generalized coordinates ``q`` (n), generalized speeds ``u`` (m) and
kinematic differential equations ``q̇ = K(q, u, t)``.  Velocity constraints ``B(q) u = 0``
(k rows) make k speeds dependent, ``u_r = Σ_s A_rs u_s``; Kane's equations are then the
p = m − k reduced equations of the reference's eq. (80),

    F̃_s + F̃*_s = 0,   F̃_s = F_s + Σ_r F_r A_rs,   F̃*_s = F*_s + Σ_r F*_r A_rs,

returned as ``M(q, t) u̇_s = f(q, u_s, t, inputs)``.  The base frame N may itself move
(a prescribed acceleration of its origin and an angular velocity/acceleration), which is how
a vibrating station under a rack enters.

Example
-------
>>> import casadi as ca
>>> q, u = ca.SX.sym("q"), ca.SX.sym("u")
>>> ks = KaneSystem(q, u)
>>> ks.kinematic_equations(u)
>>> A = ks.simprot(ks.N, "A", 3, q)
>>> P = ks.point_fixed_in(A, ks.origin, [1.0, 0, 0], "P")
>>> _ = ks.particle("P", P, 2.0)
>>> eq = ks.equations()
>>> float(ca.Function("M", [q], [eq.M])(0.3))
2.0
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

__all__ = [
    "Frame",
    "Point",
    "RigidBody",
    "KaneSystem",
    "KaneEquations",
    "rot",
    "cross",
    "block_solve",
]


def _col(v) -> ca.SX:
    """A 3-vector as an SX column."""
    if isinstance(v, ca.SX | ca.MX | ca.DM):
        return ca.SX(v) if isinstance(v, ca.DM) else v
    if isinstance(v, list | tuple) and any(isinstance(x, ca.SX | ca.MX) for x in v):
        col = ca.vertcat(*v)
        if col.shape != (3, 1):
            raise ValueError(f"a 3-vector needs 3 components, got {col.shape}")
        return col
    a = np.asarray(v, dtype=float).reshape(3, 1)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"non-finite vector components {a.ravel()}")
    return ca.SX(a)


def cross(a, b) -> ca.SX:
    """Cross product of two 3-vectors (N components)."""
    return ca.cross(_col(a), _col(b))


def rot(axis: int, angle) -> ca.SX:
    """Simple rotation matrix about body axis ``axis`` (1, 2 or 3) by ``angle``.

    The columns are the rotated frame's unit vectors in the original frame, i.e. with
    ``R_B = R_A @ rot(k, θ)`` frame B is A turned by +θ about A_k (= B_k).
    """
    c, s = ca.cos(angle), ca.sin(angle)
    if axis == 1:
        return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))
    if axis == 2:
        return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))
    if axis == 3:
        return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
    raise ValueError(f"axis must be 1, 2 or 3, got {axis!r}")


@dataclass(frozen=True)
class Frame:
    """A reference frame: DCM ``R`` (3×3, columns = unit vectors in N), ``omega`` and
    ``alpha`` (3×1, in N, relative to N)."""

    name: str
    R: ca.SX
    omega: ca.SX
    alpha: ca.SX

    def axis(self, k: int) -> ca.SX:
        """Unit vector k (1, 2, 3) in N components."""
        return self.R[:, k - 1]

    def express(self, components) -> ca.SX:
        """N components of the vector with components ``components`` in this frame."""
        return ca.mtimes(self.R, _col(components))

    def components(self, vec) -> ca.SX:
        """Components in this frame of a vector given in N."""
        return ca.mtimes(self.R.T, _col(vec))


@dataclass(frozen=True)
class Point:
    """A point: position, velocity and acceleration relative to N's origin, in N."""

    name: str
    pos: ca.SX
    vel: ca.SX
    acc: ca.SX


@dataclass(frozen=True)
class RigidBody:
    """A rigid body: its frame, mass centre, mass and central inertia (in its own frame)."""

    name: str
    frame: Frame
    masscenter: Point
    mass: float  # or an SX expression (a parameter)
    inertia: np.ndarray  # 3×3, body frame (or SX)


@dataclass(frozen=True)
class KaneEquations:
    """Kane's reduced equations ``M u̇_s = f`` and what they were built from.

    Attributes
    ----------
    M : SX, p × p
        Mass matrix (depends on q and t).
    f : SX, p × 1
        Forcing (q, u_s, t and the inputs).
    independent, dependent : tuple of int
        Indices into u.
    A : SX, (m − p) × p
        ``u_r = A u_s``.
    Fr, Fr_star : SX, m × 1
        Holonomic generalized active and inertia forces with u_r, u̇_r substituted.
    qdot : SX, n × 1
        Kinematic differential equations in terms of u_s.
    u_full : SX, m × 1
        Every speed in terms of u_s.
    """

    M: ca.SX
    f: ca.SX
    independent: tuple
    dependent: tuple
    A: ca.SX
    Fr: ca.SX
    Fr_star: ca.SX
    qdot: ca.SX
    u_full: ca.SX
    udot_s: ca.SX


def _nonzero(v) -> bool:
    """A body's mass or inertia can contribute: a nonzero number, or an expression that is
    not structurally zero."""
    if isinstance(v, ca.SX):
        return not v.is_zero()
    return bool(np.any(v))


def block_solve(Mat: ca.SX, rhs: ca.SX) -> ca.SX:
    """Solve ``Mat X = rhs`` block by block, using ``Mat``'s structural sparsity.

    A constraint matrix that decouples into independent square blocks (each ARIS linkage's
    6×6 chain Jacobian) is solved as that many small systems instead of one large one,
    which keeps the symbolic expressions small.  Falls back to one dense solve when the
    structure does not split into square blocks.
    """
    n = Mat.size1()
    if Mat.size2() != n:
        raise ValueError("block_solve needs a square matrix")
    sp = Mat.sparsity()
    rows, cols = sp.get_triplet()
    if len(rows) == 0:
        raise ValueError("block_solve: the matrix is structurally zero")
    g = coo_matrix((np.ones(len(rows)), (rows, np.asarray(cols) + n)), shape=(2 * n, 2 * n))
    ncomp, labels = connected_components(g, directed=False)
    row_lab, col_lab = labels[:n], labels[n:]
    X = ca.SX(n, rhs.size2())
    for lab in np.unique(row_lab):
        r = [int(i) for i in np.flatnonzero(row_lab == lab)]
        c = [int(i) for i in np.flatnonzero(col_lab == lab)]
        if len(r) != len(c):
            return ca.solve(Mat, rhs)
        X[c, :] = ca.solve(Mat[r, c], rhs[r, :])
    return X


class KaneSystem:
    """Kane's method for a system with coordinates ``q`` and speeds ``u``.

    Parameters
    ----------
    q : SX, n × 1
        Generalized coordinates.
    u : SX, m × 1
        Generalized speeds.
    t : SX scalar, optional
        Time, for explicitly time-dependent kinematics or loads.
    """

    def __init__(self, q: ca.SX, u: ca.SX, t: ca.SX | None = None):
        self.q = ca.SX(q)
        self.u = ca.SX(u)
        self.t = t if t is not None else ca.SX.sym("t")
        self.ud = ca.SX.sym("ud", self.u.size1())
        self.qdot: ca.SX | None = None
        self.qddot: ca.SX | None = None
        zero = ca.SX.zeros(3, 1)
        self.N = Frame("N", ca.SX.eye(3), zero, zero)
        self.origin = Point("N_o", zero, zero, zero)
        self.bodies: list[RigidBody] = []
        self._forces: list[tuple[Point, ca.SX]] = []
        self._torques: list[tuple[Frame, ca.SX]] = []
        self._generalized: list[ca.SX] = []
        self._dependent: tuple = ()
        self._B: ca.SX | None = None
        self._A: ca.SX | None = None
        self._solver = block_solve
        self._base = (zero, zero, zero)  # a_O, omega, alpha of N relative to inertial space

    # ------------------------------------------------------------------ kinematics
    def kinematic_equations(self, qdot, qddot=None) -> None:
        """Set ``q̇ = K(q, u, t)`` (an n × 1 expression).

        ``qddot`` optionally gives q̈ in terms of (q, u, u̇, t) in a cheaper form than
        ``dt(K)``: e.g. for ``W(q) q̇ = u``, ``q̈ = W⁻¹ (u̇ − Ẇ q̇)`` differentiates W instead
        of its inverse.  It is used for the angle rates of SIMPROT frames.
        """
        qdot = ca.SX(qdot)
        if qdot.shape != self.q.shape:
            raise ValueError(f"q̇ must have shape {self.q.shape}, got {qdot.shape}")
        self.qdot = qdot
        self.qddot = self.dt(qdot) if qddot is None else ca.SX(qddot)

    def dt(self, expr) -> ca.SX:
        """Total time derivative (Autolev ``DT``) with q̇ = K and u̇ = ``self.ud``."""
        if self.qdot is None:
            raise RuntimeError("call kinematic_equations() before taking time derivatives")
        expr = ca.SX(expr)
        d = ca.jtimes(expr, self.q, self.qdot) + ca.jtimes(expr, self.u, self.ud)
        return d + ca.jtimes(expr, self.t, ca.SX(1))

    def simprot(self, parent: Frame, name: str, axis: int, angle) -> Frame:
        """Frame ``name`` turned from ``parent`` by ``angle`` about ``parent``'s axis
        (Autolev ``SIMPROT(parent, name, axis, angle)``), with ω and α by differentiation
        of the angle only: ω = ω_p + θ̇ a, α = α_p + θ̈ a + θ̇ ω_p × a."""
        a = parent.axis(axis)
        angle = ca.SX(angle)
        thd = self.dt(angle)
        g = ca.jacobian(angle, self.q)
        if not ca.depends_on(g, ca.vertcat(self.q, self.u, self.t)):
            thdd = ca.mtimes(g, self.qddot)  # angle linear in q: use the given q̈
        else:
            thdd = self.dt(thd)
        R = ca.mtimes(parent.R, rot(axis, angle))
        omega = parent.omega + thd * a
        alpha = parent.alpha + thdd * a + thd * cross(parent.omega, a)
        return Frame(name, R, omega, alpha)

    def fixed_frame(self, parent: Frame, name: str, C) -> Frame:
        """Frame fixed in ``parent``; ``C`` (3×3): columns are its unit vectors in parent."""
        return Frame(name, ca.mtimes(parent.R, ca.SX(np.asarray(C, float))), parent.omega,
                     parent.alpha)

    def frame(self, name: str, R, omega, alpha=None) -> Frame:
        """Frame with explicit kinematics; ``alpha`` defaults to ``dt(omega)``."""
        omega = ca.SX(omega)
        return Frame(name, ca.SX(R), omega, self.dt(omega) if alpha is None else ca.SX(alpha))

    def point_fixed_in(self, frame: Frame, base: Point, offset, name: str = "") -> Point:
        """Point at ``offset`` (components in ``frame``) from ``base``, fixed in ``frame``:
        Autolev ``V2PTS`` and ``A2PTS``."""
        r = frame.express(offset)
        w, al = frame.omega, frame.alpha
        return Point(name, base.pos + r, base.vel + cross(w, r),
                     base.acc + cross(al, r) + cross(w, cross(w, r)))

    def point(self, name: str, pos, vel=None, acc=None) -> Point:
        """Point with explicit kinematics; velocity and acceleration default to ``dt``."""
        pos = ca.SX(pos)
        vel = self.dt(pos) if vel is None else ca.SX(vel)
        return Point(name, pos, vel, self.dt(vel) if acc is None else ca.SX(acc))

    # ------------------------------------------------------------------ system
    def body(self, name: str, frame: Frame, masscenter: Point, mass: float, inertia):
        """Add a rigid body (``inertia``: 3×3 central inertia in ``frame``).  Mass and
        inertia may be numbers or SX expressions (parameters of the equations)."""
        I = ca.SX(inertia) if isinstance(inertia, ca.SX) else np.asarray(inertia, dtype=float)
        if I.shape != (3, 3):
            raise ValueError(f"{name}: inertia must be 3×3")
        b = RigidBody(name, frame, masscenter,
                      mass if isinstance(mass, ca.SX) else float(mass), I)
        self.bodies.append(b)
        return b

    def particle(self, name: str, point: Point, mass: float):
        """Add a particle (a body with no rotational inertia)."""
        return self.body(name, self.N, point, mass, np.zeros((3, 3)))

    def force(self, point: Point, vec) -> None:
        """Apply a force (N components) at ``point``."""
        self._forces.append((point, _col(vec)))

    def torque(self, frame: Frame, vec) -> None:
        """Apply a torque (N components) to the body whose frame is ``frame``."""
        self._torques.append((frame, _col(vec)))

    def generalized_force(self, Q) -> None:
        """Add generalized forces conjugate to the coordinates (n × 1; e.g. a joint spring's
        −k q): they contribute ``Q · ∂q̇/∂u_r`` to F_r, so a potential V enters exactly as
        ``Q = −∂V/∂q``."""
        Q = ca.SX(Q)
        if Q.shape != self.q.shape:
            raise ValueError(f"generalized force must have shape {self.q.shape}")
        self._generalized.append(Q)

    def base_motion(self, acc_origin=None, omega=None, alpha=None) -> None:
        """Let N move relative to inertial space: acceleration of its origin, angular
        velocity and angular acceleration, all in N components (expressions of inputs)."""
        z = ca.SX.zeros(3, 1)
        self._base = tuple(z if v is None else _col(v) for v in (acc_origin, omega, alpha))

    def constrain(self, dependent, B=None, A=None, linear_solver=None) -> None:
        """Make the speeds ``dependent`` (indices into u) dependent.

        Give either the velocity constraints ``B`` (k × m, with B u = 0), from which
        ``A = −B_r⁻¹ B_s`` is solved by ``linear_solver(B_r, −B_s)`` (default
        :func:`block_solve`), or ``A`` (k × p) directly.
        """
        self._dependent = tuple(int(i) for i in dependent)
        if (B is None) == (A is None):
            raise ValueError("give exactly one of B and A")
        self._B = None if B is None else ca.SX(B)
        self._A = None if A is None else ca.SX(A)
        if linear_solver is not None:
            self._solver = linear_solver

    # ------------------------------------------------------------------ Kane
    def speeds_split(self):
        dep = self._dependent
        ind = tuple(i for i in range(self.u.size1()) if i not in dep)
        return ind, dep

    def constraint_matrix(self) -> ca.SX:
        """A_rs (k × p): ``u_r = A u_s``."""
        ind, dep = self.speeds_split()
        if not dep:
            return ca.SX(0, len(ind))
        if self._A is not None:
            return self._A
        B = self._B
        return self._solver(B[:, list(dep)], -B[:, list(ind)])

    def equations(self) -> KaneEquations:
        """Form Kane's reduced equations, eq. (80)."""
        if self.qdot is None:
            raise RuntimeError("kinematic_equations() not set")
        m = self.u.size1()
        ind, dep = self.speeds_split()
        p = len(ind)
        A = self.constraint_matrix()
        u_s = self.u[list(ind)]
        ud_s = self.ud[list(ind)]
        # every speed and its derivative in terms of the independent ones
        u_full = ca.SX(m, 1)
        u_full[list(ind)] = u_s
        if dep:
            u_full[list(dep)] = ca.mtimes(A, u_s)
        qdot_s = ca.substitute(self.qdot, self.u, u_full)
        ud_full = ca.SX(m, 1)
        ud_full[list(ind)] = ud_s
        if dep and self._B is not None:
            # B u̇ + Ḃ u = 0, differentiating B rather than its inverse
            B = self._B
            U = ca.SX.sym("U", m)
            BU = ca.mtimes(B, U)
            Bdot_u = ca.jtimes(BU, self.q, qdot_s) + ca.jtimes(BU, self.t, ca.SX(1))
            Bdot_u = ca.substitute(Bdot_u, U, u_full)
            rhs = -(ca.mtimes(B[:, list(ind)], ud_s) + Bdot_u)
            ud_full[list(dep)] = self._solver(B[:, list(dep)], rhs)
        elif dep:
            Au = ca.mtimes(A, u_s)  # Ȧ u_s = ∂(A u_s)/∂q · q̇ + ∂(A u_s)/∂t
            Adot_u = ca.jtimes(Au, self.q, qdot_s) + ca.jtimes(Au, self.t, ca.SX(1))
            ud_full[list(dep)] = ca.mtimes(A, ud_s) + Adot_u

        a0, w0, al0 = self._base
        Fr = ca.SX.zeros(m, 1)
        Fr_star = ca.SX.zeros(m, 1)
        for point, F in self._forces:
            Fr += ca.mtimes(ca.jacobian(point.vel, self.u).T, F)
        for frame, T in self._torques:
            Fr += ca.mtimes(ca.jacobian(frame.omega, self.u).T, T)
        if self._generalized:
            Qtot = sum(self._generalized[1:], self._generalized[0])
            Fr += ca.mtimes(ca.jacobian(self.qdot, self.u).T, Qtot)
        for b in self.bodies:
            P, fr = b.masscenter, b.frame
            if _nonzero(b.mass):
                a_abs = (P.acc + a0 + cross(al0, P.pos) + cross(w0, cross(w0, P.pos))
                         + 2 * cross(w0, P.vel))
                Fr_star -= ca.mtimes(ca.jacobian(P.vel, self.u).T, b.mass * a_abs)
            if _nonzero(b.inertia):
                I_N = ca.mtimes([fr.R, ca.SX(b.inertia), fr.R.T])
                w = fr.omega + w0
                al = fr.alpha + al0 + cross(w0, fr.omega)
                T_star = ca.mtimes(I_N, al) + cross(w, ca.mtimes(I_N, w))
                Fr_star -= ca.mtimes(ca.jacobian(fr.omega, self.u).T, T_star)

        sub_from = ca.vertcat(self.u, self.ud)
        sub_to = ca.vertcat(u_full, ud_full)
        Fr = ca.substitute(Fr, sub_from, sub_to)
        Fr_star = ca.substitute(Fr_star, sub_from, sub_to)
        Ft = Fr[list(ind)]
        Ft_star = Fr_star[list(ind)]
        if dep:
            Ft = Ft + ca.mtimes(A.T, Fr[list(dep)])
            Ft_star = Ft_star + ca.mtimes(A.T, Fr_star[list(dep)])
        M = -ca.jacobian(Ft_star, ud_s)
        f = Ft + ca.substitute(Ft_star, ud_s, ca.SX.zeros(p, 1))
        return KaneEquations(M=M, f=f, independent=ind, dependent=dep, A=A, Fr=Fr,
                             Fr_star=Fr_star, qdot=qdot_s, u_full=u_full, udot_s=ud_s)

    # ------------------------------------------------------------------ energy
    def kinetic_energy(self) -> ca.SX:
        """Kinetic energy relative to N (expression of q, u)."""
        T = ca.SX(0)
        for b in self.bodies:
            v = b.masscenter.vel
            T += 0.5 * b.mass * ca.dot(v, v)
            if _nonzero(b.inertia):
                w_b = b.frame.components(b.frame.omega)
                T += 0.5 * ca.dot(w_b, ca.mtimes(ca.SX(b.inertia), w_b))
        return T
