"""Inverse kinematics of the eight linkages, margins to full extension, rattle space, and the
`pose` / `rattle-space` commands.

The cross-check with the simulator uses Newton's method on the forward-kinematics closure
from the home configuration as well as the closed form, so it does not rest on the closed
form alone; the round trips run through chain_kinematics (forward) and chain_inverse
(inverse) at random reachable poses.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from aris_ctrl.analysis.simulate import Signal, simulate
from aris_ctrl.cli import main
from aris_ctrl.errors import SingularConfigurationError
from aris_ctrl.mechanics.kinematics import (
    AXIS_NAMES,
    Kinematics,
    UnreachablePoseError,
    dcm_to_euler123,
    pose_vector,
)

ANGLE_TOL = 1e-9  # rad: IK against the simulator's angles, and round trips
CLOSURE_TOL = 1e-12  # ft / DCM elements


@pytest.fixture(scope="module")
def kin(nominal_model):
    return Kinematics(nominal_model)


@pytest.fixture(scope="module")
def rattle(kin):
    return kin.axis_limits()


@pytest.fixture(scope="module")
def tumbling_run(nominal_plant, k_low):
    """A nonlinear run with translation and rotation on every axis: a force and a torque
    on the rack at negligible stiffness (stops at the first full extension)."""
    inputs = {"fd_x": Signal.sine(1.0, 0.8), "fd_y": Signal.constant(-0.6),
              "fd_z": Signal.constant(0.4), "td_x": Signal.constant(0.4),
              "td_y": Signal.sine(-0.5, 1.1), "td_z": Signal.constant(0.3)}
    return simulate(nominal_plant, np.linspace(0.0, 6.0, 301), inputs, stiffness=k_low)

# --------------------------------------------------------------------------- basics
def test_home(kin):
    sol = kin.inverse()
    assert np.abs(sol.q).max() < 1e-12
    assert sol.residual.max() < CLOSURE_TOL
    assert np.allclose(sol.margin.transmission, 1.0, atol=1e-12)
    assert sol.angles.shape == (8, 6)


def test_euler_extraction_inverts_euler123():
    import casadi as ca

    from aris_ctrl.mechanics.linkage import euler123

    th = np.array([0.3, -0.7, 1.1])
    assert np.abs(dcm_to_euler123(np.array(ca.evalf(euler123(ca.DM(th))))) - th).max() < 1e-14


# --------------------------------------------------------------------------- vs simulation
def test_ik_reproduces_simulated_angles(kin, tumbling_run):
    """The 48 angles of every output time of a nonlinear run (translation and rotation on
    all axes, up to a full-extension event) from the pose alone, to 1e-9 rad."""
    res = tumbling_run
    assert len(res.t) > 50 and np.abs(res.theta).max() > 0.01
    q, residual = kin.inverse_many(res.x)
    assert np.abs(q - res.q).max() < ANGLE_TOL
    assert residual.max() < CLOSURE_TOL


def test_newton_from_home_reproduces_simulated_angles(kin, tumbling_run, figure2_run,
                                                     paper_ctx):
    """Independent of the closed form: Newton on the closure started at all angles zero
    lands on the simulator's angles (the home branch), including at the full-extension
    event of figure 2 (transmission 0.05)."""
    res = tumbling_run
    for k in range(0, len(res.t), 25):
        sol = kin.inverse(pose=res.x[k], start="home")
        assert np.abs(sol.q - res.q[k]).max() < ANGLE_TOL, f"t = {res.t[k]}"
        assert sol.residual.max() < CLOSURE_TOL
    ev = figure2_run.event
    sol = kin.inverse(pose=ev.state, start="home")
    q_sim = np.array(paper_ctx.plant("low").inverse(ev.state)[0]).ravel()
    assert np.abs(sol.q - q_sim).max() < ANGLE_TOL
    assert sol.residual.max() < CLOSURE_TOL


def test_margin_at_event_is_the_simulators(kin, figure2_run):
    ev = figure2_run.event
    assert ev is not None
    m = kin.margin(pose=ev.state)
    assert m.actuator == ev.actuator
    assert abs(m.min_transmission - ev.transmission) < 1e-9
    assert abs(m.span[ev.actuator - 1] - ev.length) < 1e-12
    assert m.kind() == ("extension" if ev.length > 1.375 else "fold")
    # τ = 0.05 is a span within a few 1e-4 ft of its extreme
    assert 0 < m.span_margin[ev.actuator - 1] < 1e-3


def test_from_actuator_1_gives_pose_and_other_seven(kin, tumbling_run):
    """The reference's ENVISION use: actuator 1's six angles drive the rest."""
    res = tumbling_run
    k = len(res.t) - 1
    sol = kin.from_actuator(res.q[k, :6])
    assert np.abs(sol.pose - res.x[k, :6]).max() < ANGLE_TOL
    assert np.abs(sol.q - res.q[k]).max() < ANGLE_TOL
    assert sol.residual.max() < CLOSURE_TOL


# --------------------------------------------------------------------------- round trips
POSE = st.tuples(*([st.floats(-0.25, 0.25)] * 3 + [st.floats(-0.09, 0.09)] * 3))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(p=POSE)
def test_round_trip_pose_inverse_forward(kin, p):
    """pose → 48 angles (inverse) → the pose through every chain (forward)."""
    pose = np.array(p)
    m = kin.margin(pose=pose)
    assume(m.reachable and m.min_transmission > 0.05)
    sol = kin.inverse(pose=pose)
    assert sol.residual.max() < CLOSURE_TOL
    for a in range(1, 9):
        back = kin.forward(sol.q[6 * a - 6:6 * a], a)
        assert np.abs(back - pose).max() < CLOSURE_TOL, f"through actuator {a}"


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(p=POSE)
def test_round_trip_actuator_angles(kin, p):
    """Actuator 1's angles → pose (forward) → all 48 angles (inverse): the six come back,
    and the others agree with the pose's own inverse."""
    m = kin.margin(pose=np.array(p))
    assume(m.reachable and m.min_transmission > 0.05)
    q_ref = kin.inverse(pose=np.array(p)).q
    sol = kin.from_actuator(q_ref[:6])
    assert np.abs(kin.inverse(pose=sol.pose).q - q_ref).max() < ANGLE_TOL
    assert np.abs(sol.q - q_ref).max() < ANGLE_TOL


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(p=POSE)
def test_newton_from_home_follows_the_home_branch(kin, p):
    """Newton on the closure, continued from home, finds the closed form's branch (a far
    start alone may land on a linkage's other assembly)."""
    pose = np.array(p)
    m = kin.margin(pose=pose)
    assume(m.reachable and m.min_transmission > 0.05)
    sol = kin.inverse(pose=pose, start="home")
    assert np.abs(sol.q - kin.inverse(pose=pose).q).max() < ANGLE_TOL
    assert sol.residual.max() < CLOSURE_TOL


# --------------------------------------------------------------------------- limits
def test_unreachable_pose_names_linkages(kin):
    with pytest.raises(UnreachablePoseError) as info:
        kin.inverse((0.40, 0.0, 0.0))
    e = info.value
    assert isinstance(e, SingularConfigurationError)  # the CLI's "bad input"
    assert 6 in e.actuators and e.kinds[6] == "extension"
    m = kin.margin((0.40, 0.0, 0.0))
    for a in e.actuators:
        assert f"actuator {a} " in str(e)
        assert e.excess[a] == pytest.approx(-m.span_margin[a - 1], rel=1e-12)
        assert e.excess[a] > 0
    reachable = [a for a in range(1, 9) if a not in e.actuators]
    assert all(m.span_margin[a - 1] >= 0 for a in reachable)
    with pytest.raises(UnreachablePoseError):
        kin.inverse_many(np.array([[0.0] * 6, [0.4, 0, 0, 0, 0, 0]]))


def test_span_margin_is_a_distance_along_the_span(kin):
    """Moving the flotor (orientation fixed) by a linkage's span margin along that
    linkage's O→F1 direction brings exactly that linkage to its limit (|reach| = 1)."""
    pose = pose_vector((0.05, -0.08, 0.03), (0.02, -0.01, 0.03))
    m = kin.margin(pose=pose)
    pts = kin.points(kin.inverse(pose=pose).q)
    for i in range(8):
        u = pts["F1"][i] - pts["O"][i]
        u /= np.linalg.norm(u)
        for sign, target in ((1.0, m.span_extended[i]), (-1.0, m.span_folded[i])):
            d = abs(target - m.span[i])
            moved = kin.margin(pose=pose + np.r_[sign * d * u, 0, 0, 0])
            assert abs(abs(moved.reach[i]) - 1) < 1e-9
            assert moved.span_margin[i] == pytest.approx(0.0, abs=1e-9)


def test_axis_limits_are_limits(kin, rattle):
    """At each per-axis limit a named linkage's transmission is 0; just inside every linkage
    reaches, just outside the named linkage cannot; the threshold limit lies inside."""
    assert len(rattle.limits) == 12
    for a in rattle.limits:
        assert np.isfinite(a.limit) and np.sign(a.limit) == a.sign
        d = np.zeros(6)
        d[AXIS_NAMES.index(a.axis)] = 1.0
        m = kin.margin(pose=a.limit * d)
        for act in a.actuators:
            assert abs(m.span_margin[act - 1]) < 1e-10
            assert abs(m.transmission[act - 1]) < 1e-4
        kin.inverse(pose=0.999 * a.limit * d)
        with pytest.raises(UnreachablePoseError) as info:
            kin.inverse(pose=1.001 * a.limit * d)
        assert set(info.value.actuators) & set(a.actuators)
        assert 0 < a.at_threshold / a.limit < 1
        assert kin.margin(pose=a.at_threshold * d).min_transmission == pytest.approx(
            rattle.threshold, abs=1e-9)


def test_axis_limits_bracket_the_figure2_event(kin, rattle, figure2_run):
    """Each pose component of the figure-2 event lies within its per-axis limit (at the
    simulator's threshold), and the event lies outside the polytope spanned by those
    limits, Σ|p_k|/L_k ≥ 1: the event is where the rattle space runs out."""
    ev = figure2_run.event
    p = ev.state[:6]
    ratios = [abs(p[k]) / abs(rattle.get(name, 1 if p[k] >= 0 else -1).at_threshold)
              for k, name in enumerate(AXIS_NAMES)]
    assert max(ratios) < 1.0
    assert sum(ratios) >= 1.0
    # and its displacement lies within the translational workspace boundary's range
    wb = kin.workspace_boundary(7, 12)
    assert wb.radius.min() < ev.displacement < wb.radius.max()


def test_workspace_boundary_on_axes(kin, rattle):
    """The boundary's rays along ±z (the poles) meet the per-axis z limits."""
    wb = kin.workspace_boundary(5, 8)
    assert np.all(np.isfinite(wb.radius))
    assert wb.radius[-1, 0] == pytest.approx(rattle.get("z", 1).limit, rel=1e-9)
    assert wb.radius[0, 0] == pytest.approx(-rattle.get("z", -1).limit, rel=1e-9)
    assert wb.radius[2, 0] == pytest.approx(rattle.get("x", 1).limit, rel=1e-9)  # el 0, az 0
    pts = wb.points.reshape(-1, 3)
    for k in range(0, len(pts), 7):
        m = kin.margin(pose=np.r_[pts[k], 0, 0, 0])
        assert abs(m.min_span_margin) < 1e-9


# --------------------------------------------------------------------------- CLI
def test_cli_pose(capsys):
    code = main(["pose", "--translate", "0.1", "0.05", "-0.02", "--rotate", "0.01", "0",
                 "0.02"])
    out, _ = capsys.readouterr()
    assert code == 0
    rows = [line for line in out.splitlines() if line[:3].strip().isdigit()]
    # actuator, 6 angles, transmission, span, margin, kind (and * on the nearest)
    assert len(rows) == 8 and all(len(r.split()) in (11, 12) for r in rows)
    assert "margin: actuator" in out and "ft from its limit" in out


def test_cli_pose_unreachable(capsys):
    code = main(["pose", "--translate", "0.4", "0", "0"])
    _, err = capsys.readouterr()
    assert code == 2
    assert "out of reach" in err and "actuator 6" in err


def test_cli_pose_from_actuator_json(capsys, kin):
    import json

    q1 = kin.inverse((0.05, 0.0, 0.02), (0.0, 0.01, 0.0)).q[:6]
    code = main(["pose", "--json", "--from-actuator", *(repr(float(v)) for v in q1)])
    out, _ = capsys.readouterr()
    assert code == 0
    d = json.loads(out)
    assert np.abs(np.array(d["pose"]["translate_ft"]) - [0.05, 0.0, 0.02]).max() < 1e-9
    assert len(d["q_rad"]) == 48


def test_cli_rattle_space(capsys, rattle):
    code = main(["rattle-space"])
    out, _ = capsys.readouterr()
    assert code == 0
    for name in AXIS_NAMES:
        assert sum(1 for line in out.splitlines() if line.split()[:1] == [name]) == 2
    assert f"{rattle.get('x', 1).limit:.5f}" in out
