"""The ARIS nonlinear model built independently with ``sympy.physics.mechanics``.

This is the benchmark's yardstick and the agreement test's second opinion: the same physics
as :func:`aris_ctrl.mechanics.plant.build_plant`, written the way a SymPy user would write it,
with no code shared with aris-ctrl beyond the model file's numbers.

Kinematics (reference §4.1 with the prose and eq. 12–17, as in ``plant.py``'s docstring)
------------------------------------------------------------------------------------------
Linkage i:  S_i (fixed in the stator S, ``stator_dcm``) → R (Q4 about 3) → Q (Q5 about 2)
→ P (Q6 about 1, pushrod) → T (Q2 about 1) → A (Q3 about 3, arm) → F_i (−Q1 about 3) →
F (``flotor_dcm`` transposed, the flotor), all with ``ReferenceFrame.orient_axis`` /
``orient_explicit``.  Points: O_i fixed in S, A2 = O + P·upper_stinger, Po = O +
P·pushrod_com, F1 = A2 + A·cross_flexure, Ao = A2 + A·arm_com, A3 = A2 + A·coil_point,
Fo = F1 + F_i·flotor_com; velocities by ``v2pt_theory``.

Generalized speeds: SymPy's natural choice, the reference's: u_j = q̇_j for all 6n angles;
the independent speeds are linkage 1's six joint rates (``u_ind``), the dependent ones the
joint rates of linkages 2…n (``u_dependent``), and ``velocity_constraints`` say that every
chain gives the flotor the velocity (of its mass centre) and the angular velocity that
chain 1 gives it (6(n − 1) scalar equations, S components).  The flotor body is carried by
chain 1.  (aris-ctrl instead takes the flotor twist as its independent speeds; the two sets
are related by the flotor-twist Jacobian of chain 1, see :meth:`SympyAris.evaluate`.)

Loads: the coil force f_i along the stator-fixed ``coil_direction`` at A3; the direct
disturbance, a force at the flotor point r_d (F axes) plus a torque, with components in F
(d_frame = 0) or in H (d_frame = 1); joint springs and dampers as the generalized forces
Q_j = −k_j q_j − c_j q̇_j, entered as *equal and opposite torque pairs*: a joint that turns
child C from parent B by s·q about the unit vector a has ω_C − ω_B = s q̇ a, so the torques
τ s a on C and −τ s a on B contribute exactly τ ∂q̇/∂u_r to F_r; the stator's translational
and angular acceleration (a_S, α_S, H axes, its angular velocity neglected), as d'Alembert
loads −m (a_S + α_S × r) at every mass centre r and −I·α_S on every body; each umbilical
(the model file's ``[[umbilical]]``), a force −k δ − c v at its flotor attachment point,
δ its displacement from home and v its velocity relative to the stator.
"""

from __future__ import annotations

import cmath
import math
import time
from dataclasses import dataclass, field

import numpy as np
import sympy as sm
from sympy.physics.mechanics import (
    KanesMethod,
    Point,
    ReferenceFrame,
    RigidBody,
    dynamicsymbols,
    inertia,
)

__all__ = ["SympyAris", "build_sympy_model"]

#: (child, parent, axis, joint index within the linkage, sign): the SIMPROT chain.
CHAIN = (
    ("R", "S", 3, 3, 1),
    ("Q", "R", 2, 4, 1),
    ("P", "Q", 1, 5, 1),
    ("T", "P", 1, 1, 1),
    ("A", "T", 3, 2, 1),
    ("Fi", "A", 3, 0, -1),
)


def _mat(a) -> sm.Matrix:
    return sm.Matrix(np.asarray(a, dtype=float).tolist())


def _vec(frame: ReferenceFrame, comps) -> object:
    c = [sm.Float(float(v)) for v in np.asarray(comps, dtype=float).ravel()]
    return c[0] * frame.x + c[1] * frame.y + c[2] * frame.z


def _axis(frame: ReferenceFrame, k: int):
    return (frame.x, frame.y, frame.z)[k - 1]


def _inertia(frame: ReferenceFrame, I: np.ndarray):
    I = np.asarray(I, dtype=float)
    return inertia(frame, I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[1, 2], I[2, 0])


@dataclass
class SympyAris:
    """The SymPy model: the KanesMethod object, its symbols and build timings.

    Attributes
    ----------
    kane : KanesMethod
    n_act : int
    q, u : list of dynamicsymbols
        6n angles and their rates (``u[:6]`` independent).
    params : dict of name → list of Symbols
        ``f_act`` (n), ``f_d``, ``t_d``, ``a_s``, ``al_s``, ``r_d`` (3 each), ``d_frame``
        (1), ``k``, ``c`` (6n).
    twist : sympy.Matrix (6 × 1)
        The flotor twist through chain 1 — [v_Fo in H axes; ω_F in F axes] — in q and u.
    constraints : sympy.Matrix (6(n − 1) × 1)
        The velocity constraints (linear in u).
    timings : dict
        ``kinematics`` (frames, points, loads), ``kane`` (``kanes_equations``), s.
    """

    kane: KanesMethod
    n_act: int
    q: list
    u: list
    params: dict
    twist: sm.Matrix
    constraints: sm.Matrix
    timings: dict = field(default_factory=dict)

    def param_symbols(self) -> list:
        p = self.params
        return (p["f_act"] + p["f_d"] + p["t_d"] + p["a_s"] + p["al_s"] + p["k"] + p["c"]
                + p["r_d"] + p["d_frame"])

    def _env(self, q, u, p) -> dict:
        t = dynamicsymbols._t
        env = {}
        for j, (qj, uj) in enumerate(zip(self.q, self.u, strict=True)):
            env[qj] = float(q[j])
            if u is not None:
                env[uj] = env[qj.diff(t)] = float(u[j])
        if p is not None:
            env.update(zip(self.param_symbols(), (float(v) for v in p), strict=True))
        return env

    def evaluate(self, q, u_s, p) -> dict:
        """SymPy's answer at a closed configuration, in aris-ctrl's terms.

        Parameters
        ----------
        q : array (6n,)
            Angles on the constraint manifold (e.g. from ``ArisPlant.inverse``).
        u_s : array (6,)
            Flotor twist [v in H axes; ω in F axes].
        p : array
            ``[w; k; c; r_d; d_frame]`` as aris-ctrl's Functions take them.

        Returns
        -------
        dict
            ``M`` and ``f`` (SymPy's reduced mass matrix and forcing, 6 × 6 and 6, in
            linkage 1's joint rates; for n > 1 with the dependent accelerations eliminated
            through SymPy's own acceleration constraints),
            ``J`` (twist = J u[:6]), ``Jdot_u`` (the twist rate at u̇ = 0), ``u`` (all 6n
            joint rates: u[:6] = J⁻¹ u_s, the dependent ones from SymPy's own velocity
            constraints), ``udot_s`` (the flotor twist rate J u̇_1 + J̇ u_1 with
            u̇_1 = M⁻¹ f).
        """
        q = np.asarray(q, float).ravel()
        p = np.asarray(p, float).ravel()
        n = 6 * self.n_act
        if q.shape != (n,) or len(p) != len(self.param_symbols()):
            raise ValueError(f"q needs {n} and p {len(self.param_symbols())} entries")
        t = dynamicsymbols._t
        # the twist is linear in linkage 1's rates: J is its Jacobian, found numerically
        # from six unit rates (no symbolic differentiation needed)
        env = self._env(q, None, None)
        J = np.zeros((6, 6))
        for j in range(6):
            e = dict(env)
            for i, (qi, ui) in enumerate(zip(self.q[:6], self.u[:6], strict=True)):
                e[ui] = e[qi.diff(t)] = float(i == j)
            J[:, j] = evaluate_dag(list(self.twist), e)
        u = np.zeros(n)
        u[:6] = np.linalg.solve(J, np.asarray(u_s, float).ravel())
        if self.n_act > 1:
            # B u = 0, linear in u: its columns from unit rates, as J's
            B = np.zeros((n - 6, n))
            for j in range(n):
                e = dict(env)
                for i, (qi, ui) in enumerate(zip(self.q, self.u, strict=True)):
                    e[ui] = e[qi.diff(t)] = float(i == j)
                B[:, j] = evaluate_dag(list(self.constraints), e)
            u[6:] = np.linalg.solve(B[:, 6:], -B[:, :6] @ u[:6])
        env = self._env(q, u, p)
        Mf = evaluate_dag(list(self.kane.mass_matrix) + list(self.kane.forcing), env)
        M = np.array(Mf[:n * n], float).reshape(n, n)
        f = np.array(Mf[n * n:], float)
        if self.n_act > 1:
            # KanesMethod's mass matrix is the (6n × 6n) system [K_d; K_dnh] u̇ = [f_d; f_dnh]:
            # the 6 reduced Kane equations (in every u̇) stacked on the differentiated
            # velocity constraints.  Eliminating u̇_dep = A u̇_1 + b gives the reduced
            # equations in the independent accelerations.
            Kd, Kc, fd, fc = M[:6], M[6:], f[:6], f[6:]
            A = -np.linalg.solve(Kc[:, 6:], Kc[:, :6])
            b = np.linalg.solve(Kc[:, 6:], fc)
            M, f = Kd[:, :6] + Kd[:, 6:] @ A, fd - Kd[:, 6:] @ b
        # J̇ u_1 = ∂(twist)/∂q · q̇ at u̇ = 0, by the complex step (exact to round-off):
        # twist(q + i h q̇, u) = twist + i h J̇ u_1 + O(h²)
        h = 1e-30
        env_c = {k: complex(v) for k, v in env.items()}
        for qj, uj in zip(self.q[:6], self.u[:6], strict=True):
            env_c[qj] = complex(env[qj], h * env[uj])
        Jdu = np.array([v.imag / h for v in evaluate_dag(list(self.twist), env_c)])
        ud1 = np.linalg.solve(M, f)
        return {"M": M, "f": f, "J": J, "Jdot_u": Jdu, "u": u, "udot_s": J @ ud1 + Jdu}


_FUNCS = {"sin": math.sin, "cos": math.cos, "tan": math.tan, "exp": math.exp,
          "log": math.log, "Abs": abs, "sign": lambda v: math.copysign(1.0, v)}
_CFUNCS = {"sin": cmath.sin, "cos": cmath.cos, "tan": cmath.tan, "exp": cmath.exp,
           "log": cmath.log}


def evaluate_dag(exprs, env: dict) -> list:
    """Evaluate SymPy expressions numerically (floats), walking each expression DAG once.

    KanesMethod's mass matrix and forcing are large trees with much sharing; ``lambdify``
    with ``cse`` spends minutes finding that sharing, ``xreplace`` rebuilds every node.
    This evaluator memoizes on object identity, so a sub-expression object shared between
    branches is computed once, and evaluates in double precision.

    Parameters
    ----------
    exprs : list of sympy expressions
    env : dict
        Atom (Symbol, dynamicsymbol, Derivative) → float, or complex (for complex-step
        derivatives: every operation used here is analytic).
    """
    memo: dict = {}
    out = []
    for root in exprs:
        stack = [(root, False)]
        while stack:
            node, ready = stack.pop()
            k = id(node)
            if k in memo:
                continue
            if node.is_Number:
                memo[k] = float(node)
                continue
            if node in env:
                memo[k] = env[node]
                continue
            if not ready:
                stack.append((node, True))
                stack.extend((a, False) for a in node.args if id(a) not in memo)
                continue
            vals = [memo[id(a)] for a in node.args]
            if node.is_Add:
                r = vals[0]
                for v in vals[1:]:
                    r += v
            elif node.is_Mul:
                r = vals[0]
                for v in vals[1:]:
                    r *= v
            elif node.is_Pow:
                r = vals[0] ** vals[1]
            else:
                fns = _CFUNCS if any(isinstance(v, complex) for v in vals) else _FUNCS
                try:
                    r = fns[type(node).__name__](*vals)
                except KeyError:
                    raise ValueError(f"cannot evaluate {type(node).__name__} "
                                     f"(unknown atom or function {node})") from None
            memo[k] = r
        out.append(memo[id(root)])
    return out


def build_sympy_model(model, constraint_solver: str = "LU") -> SympyAris:
    """Derive the ARIS equations of motion for ``model`` (any number of linkages) with
    ``sympy.physics.mechanics.KanesMethod``.

    Parameters
    ----------
    model : aris_ctrl.model.data.Model
    constraint_solver : str
        Passed to KanesMethod (its default "LU").

    Returns
    -------
    SympyAris
    """
    t0 = time.perf_counter()
    links = model.linkages
    n = len(links)
    q = dynamicsymbols(f"q1:{6 * n + 1}")
    u = dynamicsymbols(f"u1:{6 * n + 1}")
    params = {
        "f_act": list(sm.symbols(f"f_act1:{n + 1}")),
        "f_d": list(sm.symbols("fd_x fd_y fd_z")),
        "t_d": list(sm.symbols("td_x td_y td_z")),
        "a_s": list(sm.symbols("as_x as_y as_z")),
        "al_s": list(sm.symbols("als_x als_y als_z")),
        "k": list(sm.symbols(f"k1:{6 * n + 1}")),
        "c": list(sm.symbols(f"c1:{6 * n + 1}")),
        "r_d": list(sm.symbols("rd_x rd_y rd_z")),
        "d_frame": [sm.Symbol("d_frame")],
    }
    S = ReferenceFrame("S")
    So = Point("So")
    So.set_vel(S, 0)
    _, R_H = model.home_pose()
    H = ReferenceFrame("H")
    H.orient_explicit(S, _mat(R_H))
    a_S = sum((c * b for c, b in zip(params["a_s"], (H.x, H.y, H.z), strict=True)),
              0 * S.x)
    al_S = sum((c * b for c, b in zip(params["al_s"], (H.x, H.y, H.z), strict=True)),
               0 * S.x)

    bodies, loads = [], []

    def add_body(name, frame, point, mass, I):
        body = RigidBody(name, point, frame, sm.Float(float(mass)), (_inertia(frame, I), point))
        bodies.append(body)
        # d'Alembert loads of the stator's acceleration (its angular velocity neglected)
        r = point.pos_from(So)
        loads.append((point, -sm.Float(float(mass)) * (a_S + al_S.cross(r))))
        if np.any(I):
            loads.append((frame, -(_inertia(frame, I).dot(al_S))))

    chains = []
    for i, lk in enumerate(links):
        qi, ui = q[6 * i:6 * i + 6], u[6 * i:6 * i + 6]
        ki, ci = params["k"][6 * i:6 * i + 6], params["c"][6 * i:6 * i + 6]
        fr = {"S": ReferenceFrame(f"S{i + 1}")}
        fr["S"].orient_explicit(S, _mat(lk.stator_dcm.T))
        for child, parent, axis, j, sign in CHAIN:
            C = ReferenceFrame(f"{child}{i + 1}")
            a = _axis(fr[parent], axis)
            C.orient_axis(fr[parent], a, sign * qi[j])
            C.set_ang_vel(fr[parent], sign * ui[j] * a)
            fr[child] = C
            # joint spring and damper as an equal and opposite torque pair (exact Q_j)
            tau = -ki[j] * qi[j] - ci[j] * ui[j]
            loads.append((C, tau * sign * a))
            loads.append((fr[parent], -tau * sign * a))
        Fk = ReferenceFrame(f"F_{i + 1}")
        Fk.orient_explicit(fr["Fi"], _mat(lk.flotor_dcm.T))
        Fk.set_ang_vel(fr["Fi"], 0)
        O = So.locatenew(f"O{i + 1}", _vec(S, lk.lower_stinger))
        O.set_vel(S, 0)
        A2 = O.locatenew(f"A2_{i + 1}", _vec(fr["P"], lk.upper_stinger))
        Po = O.locatenew(f"Po_{i + 1}", _vec(fr["P"], lk.pushrod_com))
        F1 = A2.locatenew(f"F1_{i + 1}", _vec(fr["A"], lk.cross_flexure))
        Ao = A2.locatenew(f"Ao_{i + 1}", _vec(fr["A"], lk.arm_com))
        A3 = A2.locatenew(f"A3_{i + 1}", _vec(fr["A"], lk.coil_point))
        Fo = F1.locatenew(f"Fo_{i + 1}", _vec(fr["Fi"], lk.flotor_com))
        A2.v2pt_theory(O, S, fr["P"])
        Po.v2pt_theory(O, S, fr["P"])
        F1.v2pt_theory(A2, S, fr["A"])
        Ao.v2pt_theory(A2, S, fr["A"])
        A3.v2pt_theory(A2, S, fr["A"])
        Fo.v2pt_theory(F1, S, fr["Fi"])
        if lk.pushrod.mass or np.any(lk.pushrod.inertia):
            add_body(f"pushrod{i + 1}", fr["P"], Po, lk.pushrod.mass, lk.pushrod.inertia)
        if lk.arm.mass or np.any(lk.arm.inertia):
            add_body(f"arm{i + 1}", fr["A"], Ao, lk.arm.mass, lk.arm.inertia)
        loads.append((A3, params["f_act"][i] * _vec(S, lk.coil_direction)))
        chains.append({"F": Fk, "Fo": Fo})

    # the flotor, carried by chain 1
    F, Fo = chains[0]["F"], chains[0]["Fo"]
    add_body("flotor", F, Fo, model.flotor.mass, model.flotor.inertia)
    d = params["d_frame"][0]
    fF = sum((c * b for c, b in zip(params["f_d"], (F.x, F.y, F.z), strict=True)), 0 * S.x)
    fH = sum((c * b for c, b in zip(params["f_d"], (H.x, H.y, H.z), strict=True)), 0 * S.x)
    tF = sum((c * b for c, b in zip(params["t_d"], (F.x, F.y, F.z), strict=True)), 0 * S.x)
    tH = sum((c * b for c, b in zip(params["t_d"], (H.x, H.y, H.z), strict=True)), 0 * S.x)
    rd = sum((c * b for c, b in zip(params["r_d"], (F.x, F.y, F.z), strict=True)), 0 * S.x)
    Pd = Fo.locatenew("P_d", rd)
    Pd.v2pt_theory(Fo, S, F)
    loads.append((Pd, (1 - d) * fF + d * fH))
    loads.append((F, (1 - d) * tF + d * tH))
    # umbilicals: a linear spring-damper on each flotor attachment point's displacement
    p0, _ = model.home_pose()
    for umb in model.umbilicals:
        Pu = Fo.locatenew(f"U_{umb.name}", _vec(F, umb.flotor_point))
        Pu.v2pt_theory(Fo, S, F)
        delta = Pu.pos_from(So) - _vec(S, p0 + R_H @ umb.flotor_point)
        loads.append((Pu, -sm.Float(float(umb.stiffness)) * delta
                      - sm.Float(float(umb.damping)) * Pu.vel(S)))

    # the flotor twist through chain 1 and the velocity constraints
    vFo, wF = Fo.vel(S), F.ang_vel_in(S)
    twist = sm.Matrix([vFo.dot(H.x), vFo.dot(H.y), vFo.dot(H.z),
                       wF.dot(F.x), wF.dot(F.y), wF.dot(F.z)])
    cons = []
    for ch in chains[1:]:
        dv = ch["Fo"].vel(S) - vFo
        dw = ch["F"].ang_vel_in(S) - wF
        cons += [dv.dot(S.x), dv.dot(S.y), dv.dot(S.z), dw.dot(S.x), dw.dot(S.y), dw.dot(S.z)]
    t = dynamicsymbols._t
    kd = [qj.diff(t) - uj for qj, uj in zip(q, u, strict=True)]
    t1 = time.perf_counter()
    kw = {}
    if n > 1:
        kw = {"u_dependent": u[6:], "velocity_constraints": cons,
              "constraint_solver": constraint_solver}
    kane = KanesMethod(S, q_ind=q, u_ind=u[:6], kd_eqs=kd, **kw)
    kane.kanes_equations(bodies, loads)
    t2 = time.perf_counter()
    return SympyAris(kane=kane, n_act=n, q=list(q), u=list(u), params=params, twist=twist,
                     constraints=sm.Matrix(cons), timings={"kinematics": t1 - t0,
                                                           "kane": t2 - t1})


