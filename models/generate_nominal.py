"""Write ``aris_nominal.toml`` and ``aris_single.toml`` from the reference's actuator 1.

The reference (NASA/TM-2004-213552) gives the geometry of actuator 1 only.  Actuators 2–8
are rotated copies of actuator 1 about the flotor's mass centre: linkage k has the flotor-side
frame F_k = G_k F_1 for a proper rotation G_k of the rack's principal axes (one of the 24
rotations of a cube), and its stator side follows from the requirement that all 48 angles
zero give one and the same flotor home pose.  Of the C(23, 7) choices of seven further
rotations, the script keeps the one whose 6×8 map from coil forces to the rack's force and
torque (torque scaled by 1/3 ft, the rack's half-height) has the smallest condition number.
32 layouts tie; among them the script takes the one that best reproduces the reference's
figure 2 kinematically: along the truth model's trajectory under the figure-2 force, its
first linkage to reach a singular pose does so fully *extended* (not folded) and nearest
4.4 s.  Run ``python models/generate_nominal.py`` to regenerate.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

# ---- the reference's actuator 1 (eq. 7, 8, 32-36, 62-65), ft / slug / lbf / s / rad
SA_S = [[0, -0.7071, 0.7071], [0, 0.7071, 0.7071], [-1, 0, 0]]          # eq. (7)
F_FA = [[0, 0, 1], [0.86603, -0.5, 0], [0.5, 0.8663, 0]]                # eq. (8), 0.8663 sic
UPPER_STINGER = [0.0, 1.375, 0.0]        # P_Oa_A2a = 1.375 Pa2            eq. (32)
PUSHROD_COM = [0.0, 0.6875, 0.0]         # P_Oa_Pao = 0.6875 Pa2           eq. (33)
CROSS_FLEXURE = [-0.25, 0.0, 0.0]        # P_A2a_F1a = -0.25 Aa1           eq. (34)
ARM_COM = [0.2375, 0.07917, 0.0]         # P_A2a_Aao                       eq. (35)
FLOTOR_COM = [2.122, 1.578, -1.494]      # P_F1a_Fo                        eq. (36)
COIL_POINT = [0.475, 0.15834, 0.0]       # assumed: A3 on the arm's far end, 2 × arm CoM
ARM_INERTIA = [7e-5, 7e-5, 7e-5, 0, 0, 0]            # eq. (62)
PUSHROD_INERTIA = [7e-4, 7e-4, 7e-4, 0, 0, 0]        # eq. (63)
FLOTOR_INERTIA = [66.8, 166.8, 171.5, -0.03, 0.02, 1.17]   # eq. (64), I33 corrected
STATOR_INERTIA = [6875, 36875, 36875, -6, 4, 234]          # eq. (65)
FLOTOR_MASS = 38.7       # slug, from figure 2: 1 lbf moves the CoM 0.25 ft in 4.4 s
PUSHROD_MASS = 0.0673    # slug, assumed: link masses in the ratio of eq. (62):(63) inertias,
ARM_MASS = 0.00673       # slug   1:10, and 8 × (0.0673 + 0.00673) = 1.51 % of the total
TORQUE_SCALE = 3.0       # ft: torque / this length makes forces and torques comparable
FIG2_TIME = 4.4          # s: the reference's full-extension time in figure 2


def nearest_rotation(M):
    U, _, Vt = np.linalg.svd(np.asarray(M, float))
    return U @ Vt


def cube_rotations():
    """The 24 proper rotations that map the coordinate axes onto themselves."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            G = np.zeros((3, 3))
            for i, j in enumerate(perm):
                G[i, j] = signs[i]
            if np.linalg.det(G) > 0:
                out.append(G)
    identity = next(i for i, G in enumerate(out) if np.allclose(G, np.eye(3)))
    out.insert(0, out.pop(identity))
    return out


def linkage_for(G, R_S_F0, p0):
    """Stator DCM, flotor DCM and lower-stinger point of the copy rotated by G."""
    F_Fa = G @ nearest_rotation(F_FA)       # columns: F_k unit vectors in F
    R_S_Sk = R_S_F0 @ F_Fa                  # at home S_k coincides with F_k
    r = np.add(np.add(UPPER_STINGER, CROSS_FLEXURE), FLOTOR_COM)
    lower = p0 - R_S_Sk @ r
    return R_S_Sk.T, F_Fa, lower


def wrench_column(F_Fa):
    """Rack force and torque (in F, about its CoM) of a unit coil force at home."""
    f1 = -(F_Fa @ np.asarray(FLOTOR_COM))                 # cross flexure F1 rel. CoM
    a2 = f1 - F_Fa @ np.asarray(CROSS_FLEXURE)           # upper stinger A2
    a3 = a2 + F_Fa @ np.asarray(COIL_POINT)              # coil point A3
    e = F_Fa[:, 2]                                        # coil force along S_k3 = F_k3
    return np.r_[e, np.cross(a3, e)]


def choose_layout():
    """Best-conditioned layouts first; among the ties, the one that reproduces figure 2."""
    Gs = cube_rotations()
    cols = [wrench_column(G @ nearest_rotation(F_FA)) for G in Gs]
    scored = []
    for rest in itertools.combinations(range(1, len(Gs)), 7):
        idx = (0, *rest)
        B = np.array([cols[k] for k in idx]).T
        B[3:] /= TORQUE_SCALE
        scored.append((np.linalg.cond(B), idx))
    best = min(c for c, _ in scored)
    ties = [idx for c, idx in scored if c < best + 1e-9]
    t_sing, extended = fig2_singular_times(Gs)

    def miss(idx):  # first singular linkage of the layout along the figure-2 path
        k = min(idx, key=lambda j: t_sing[j])
        return (not extended[k], abs(t_sing[k] - FIG2_TIME), idx)

    chosen = min(ties, key=miss)
    k = min(chosen, key=lambda j: t_sing[j])
    print(f"{len(ties)} layouts share the best condition number {best:.4f}; chosen: linkage "
          f"{chosen.index(k) + 1} {'extends' if extended[k] else 'folds'} first, at "
          f"{t_sing[k]:.3f} s along the truth model's figure-2 path")
    return best, [Gs[k] for k in chosen]


def fig2_singular_times(Gs):
    """For each of the 24 candidate linkages: when it first reaches its singular pose
    (transmission 0.05) along the *truth model's* figure-2 trajectory, and whether there it
    is fully extended (else folded).  Kinematics only: no linkage dynamics involved."""
    import tempfile
    import warnings

    import casadi as ca

    from aris_ctrl.analysis.simulate import Signal, simulate_truth
    from aris_ctrl.mechanics.linkage import chain_inverse, home_branch, pose_kinematics
    from aris_ctrl.mechanics.plant import build_truth
    from aris_ctrl.model.reader import load_model

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "candidates.toml"
        write(path, len(Gs), float("nan"), Gs)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = load_model(path)
    t = np.linspace(0.0, 10.0, 4001)
    res = simulate_truth(build_truth(model), t, {"fd_x": Signal.constant(1.0)})
    p0, R_H = model.home_pose()
    x = ca.SX.sym("x", 12)
    p, R, _ = pose_kinematics(x, R_H, p0)
    times, extended = [], []
    for lk in model.linkages:
        _, _, tau, span = chain_inverse(lk, p, R, home_branch(lk, p0, R_H))
        tau, span = (np.array(v).ravel()
                     for v in ca.Function("f", [x], [tau, span]).map(len(t))(res.x.T))
        hit = np.flatnonzero(np.abs(tau) < 0.05)
        times.append(t[hit[0]] if len(hit) else np.inf)
        extended.append(bool(len(hit)) and span[hit[0]] > lk.pushrod_length)
    return times, extended


def fmt(x):
    return repr(float(x)) if abs(x) > 1e-15 else "0.0"


def vec(v):
    return "[" + ", ".join(fmt(x) for x in v) + "]"


def mat(M):
    return "[" + ", ".join(vec(r) for r in M) + "]"


HEADER = '''# ARIS model file: the Active Rack Isolation System, {what}.
# Generated by models/generate_nominal.py; regenerate rather than edit the linkages by hand.
#
# Units: declared below and converted once at load (aris_ctrl.model.reader).
# Conventions (reference NASA/TM-2004-213552, Autolev):
#   stator_dcm  = Autolev Sa_S: rows are the linkage's stator frame S_i unit vectors in S
#   flotor_dcm  = Autolev F_Fa: columns are the flotor frame F_i unit vectors in F
#   lower_stinger: point O_i in S (S's origin is the flotor mass centre at home)
#   upper_stinger, pushrod_com in the pushrod frame P_i; cross_flexure, arm_com, coil_point
#   in the arm frame A_i; flotor_com (P_F1_Fo) in F_i; coil_direction in S.
#   Inertias: [I11, I22, I33, I12, I23, I31] about the mass centre, in the body frame.
#   Joint stiffness/damping lists: [cross flexure Q1, upper stinger Q2, Q3,
#   lower stinger Q4, Q5, Q6] (the reference's Q(1+6n)..Q(6+6n)).
#
# Actuator 1 is the reference's, eq. (7), (8), (32)-(36), (62)-(65), numbers as printed
# (0.7071 and eq. 8's 0.8663 are re-orthonormalized at load, with a warning).
# Assumptions where the reference is silent:
#   * flotor mass 38.7 slug: figure 2 (1 lbf moves the CoM 0.25 ft in 4.4 s);
#   * flotor I33 = 171.5 slug ft^2, not eq. (64)'s 71.5: the printed moments 66.8, 166.8,
#     71.5 violate the triangle inequality (66.8 + 71.5 < 166.8), which no body can; 171.5
#     is what a 38.7-slug box of the ISPR's envelope (6.5 x 3.3 x 3.1 ft) has;
#   * pushrod 0.0673 slug, arm 0.00673 slug (1:10, as the inertias of eq. 62, 63): the
#     16 link bodies are 1.5 % of the total (sec. 8);
#   * the Lorentz coil acts at A3 = 0.475 A1 + 0.15834 A2 from the upper stinger (the arm's
#     far end, twice its mass-centre offset), along the stator-fixed S_i3 axis (the cross
#     flexure's axis at home, so a coil force passes to the rack without loading the pushrod);
#   * actuators 2-8: rotated copies of actuator 1 about the rack's mass centre, the
#     best-conditioned of the 24-rotation choices (the 6x8 force/torque map has condition
#     number {cond:.3f}, torque scaled by 1/3 ft) and, among the 32 that tie, the one whose
#     first linkage to reach full extension under figure 2's force does so nearest 4.4 s
#     (see the generator's docstring).
'''


def write(path, n_actuators, cond, Gs):
    """Write the model file: the shared tables, the actuators, the accelerometer heads and
    (eight actuators only) the umbilicals."""
    lines = (_shared_tables(n_actuators, cond) + _actuator_tables(n_actuators, Gs)
             + _accelerometer_tables())
    if n_actuators == 8:  # the single-linkage file is a bare chain, for checks
        lines += _umbilical_tables()
    path.write_text("\n".join(lines))


def _shared_tables(n_actuators, cond) -> list:
    """Header, [model], [units], [flotor], [stator], [joints], [variants], [linkage]."""
    lines = [HEADER.format(what="nominal eight-actuator model" if n_actuators == 8
                           else "a single linkage (an unconstrained 6-DOF chain, for checks)",
                           cond=cond)]
    lines += [
        "[model]",
        f'name = "{"ARIS nominal" if n_actuators == 8 else "ARIS single linkage"}"',
        'description = "Reference actuator 1 geometry; actuators 2-8 by rotated copies"',
        "",
        "[units]",
        'length = "ft"', 'mass = "slug"', 'force = "lbf"', 'time = "s"', 'angle = "rad"',
        "",
        "[flotor]",
        f"mass = {FLOTOR_MASS}",
        f"inertia = {vec(FLOTOR_INERTIA)}",
        "",
        "[stator]   # the station: its motion is prescribed, so these are for reference only",
        f"inertia = {vec(STATOR_INERTIA)}",
        "",
        "[joints]   # nominal: 1 lbf-ft/rad at every joint (reference sec. 7)",
        "stiffness = 1.0",
        "damping = 0.0",
        "",
        "[variants.low]        # 'negligible': reference sec. 5, figures 1, 2, 4, 5, 6",
        "stiffness = 0.001",
        "[variants.moderate]   # reference sec. 7, figures 4, 7, 8, 9",
        "stiffness = 1.0",
        "",
        "[linkage]   # shared by every actuator unless an [[actuator]] table overrides it",
        f"upper_stinger = {vec(UPPER_STINGER)}",
        f"pushrod_com = {vec(PUSHROD_COM)}",
        f"cross_flexure = {vec(CROSS_FLEXURE)}",
        f"arm_com = {vec(ARM_COM)}",
        f"flotor_com = {vec(FLOTOR_COM)}",
        f"coil_point = {vec(COIL_POINT)}",
        f"pushrod_mass = {PUSHROD_MASS}",
        f"pushrod_inertia = {vec(PUSHROD_INERTIA)}",
        f"arm_mass = {ARM_MASS}",
        f"arm_inertia = {vec(ARM_INERTIA)}",
        "",
    ]
    return lines


def _actuator_tables(n_actuators, Gs) -> list:
    """One [[actuator]] per rotation G: actuator 1 as the reference prints it, the others
    rotated copies."""
    R_S_F0 = nearest_rotation(SA_S).T @ nearest_rotation(F_FA).T
    p0 = np.zeros(3)
    lines = []
    for k, G in enumerate(Gs[:n_actuators]):
        if k == 0:
            Sa_S, F_Fa = SA_S, F_FA
            _, _, lower = linkage_for(G, R_S_F0, p0)
            direction = nearest_rotation(SA_S)[2]
        else:
            Sa_S, F_Fa, lower = linkage_for(G, R_S_F0, p0)
            direction = Sa_S[2]
        lines += [
            "[[actuator]]",
            f'name = "{k + 1}"' + ("   # the reference's actuator" if k == 0 else
                                   f"   # actuator 1 rotated by G = {mat(G.astype(int))}"),
            f"stator_dcm = {mat(Sa_S)}",
            f"flotor_dcm = {mat(F_Fa)}",
            f"lower_stinger = {vec(lower)}",
            f"coil_direction = {vec(direction)}",
            "",
        ]
    return lines


def _accelerometer_tables() -> list:
    """Three triaxial heads on the rack."""
    lines = []
    lines += [
        "# Triaxial accelerometer heads on the rack, relative to its mass centre, in F (ft);",
        "# noise in (ft/s^2)/sqrt(Hz) (3.2e-5 is about 1 micro-g/sqrt(Hz)).",
    ]
    for name, pos in (("head1", [2.0, 1.0, 0.8]), ("head2", [-2.0, 1.0, -0.8]),
                      ("head3", [0.0, -1.2, 1.0])):
        lines += ["[[accelerometer]]", f'name = "{name}"', f"position = {vec(pos)}",
                  "noise = 3.2e-5", ""]
    return lines


def _umbilical_tables() -> list:
    """Three umbilicals on the rack's back face (assumed defaults)."""
    lines = []
    lines += [
        "# Umbilicals (reference Part Three): parallel spring-dampers between a stator point",
        "# (S, ft) and a flotor point (F, relative to the mass centre, ft). Assumed defaults:",
        "# three umbilicals (power, data, coolant) on the rack's back face, each 0.5 lbf/ft",
        "# and 0.01 lbf s/ft. The reference's figures are all without umbilicals.",
    ]
    R_F0 = nearest_rotation(SA_S).T @ nearest_rotation(F_FA).T
    for name, r in (("power", [2.0, 0.8, -1.5]), ("data", [2.0, -0.8, -1.5]),
                    ("coolant", [-1.0, 0.0, -1.5])):
        stator = R_F0 @ (np.asarray(r) + [0.0, 0.0, -0.5])
        lines += ["[[umbilical]]", f'name = "{name}"', f"stator_point = {vec(stator)}",
                  f"flotor_point = {vec(r)}", "stiffness = 0.5", "damping = 0.01", ""]
    return lines


def main():
    cond, Gs = choose_layout()
    write(HERE / "aris_nominal.toml", 8, cond, Gs)
    write(HERE / "aris_single.toml", 1, cond, Gs)
    print(f"condition number of the 6x8 actuation map: {cond:.4f}")


if __name__ == "__main__":
    main()
