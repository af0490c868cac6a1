"""The AD linearization against the nonlinear model it linearizes.

* A, B, C, D equal central differences of the nonlinear right-hand side and outputs to
  1e-7 relative (per column), at home and at a loaded equilibrium away from home, at
  moderate and at negligible stiffness, for the full and the reduced-mass model.
* The linear and nonlinear responses to a small input differ by a second-order error:
  halving the input quarters the error.
* The reduced-mass model's natural frequencies rise (Rayleigh: less mass, same
  stiffness), by no more than the link-mass fraction (≈ 1.5 %).
"""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from aris_ctrl.analysis import linearize as L
from aris_ctrl.analysis.simulate import simulate
from aris_ctrl.errors import ArisError, SingularConfigurationError

#: A loaded operating point: coil forces, direct disturbance and stator acceleration.
LOAD = {"fd_x": 1.0, "td_z": 0.3, "f_act2": 0.5, "f_act7": -0.4, "as_y": 0.01}


def central_differences(plant, op, h=1e-5):
    """∂[ẋ; y]/∂[x; w] of the nonlinear model by central differences (step h, O(h²))."""
    F = L.plant_functions(plant)
    z0 = np.r_[op.x, op.w]
    n = len(z0)
    Z = np.hstack([z0[:, None] + h * np.eye(n), z0[:, None] - h * np.eye(n)])
    xd, y = (np.array(v) for v in F.map(2 * n)(Z[:12], Z[12:],
                                               np.tile(op.params[:, None], (1, 2 * n))))
    out = np.vstack([xd, y])
    return (out[:, :n] - out[:, n:]) / (2 * h)


def check_against_differences(plant, x0=None, w0=None, stiffness=None):
    sys = L.linearize(plant, x0, w0, stiffness=stiffness)
    op = L.operating_point(plant, x0, w0, stiffness=stiffness)
    G = central_differences(plant, op)
    J = np.block([[sys.A, sys.B], [sys.C, sys.D]])
    col = np.abs(J).max(axis=0)
    assert np.all(col > 0), "every state and input acts on something"
    rel = np.abs(G - J).max(axis=0) / col
    assert rel.max() < 1e-7, (f"column {int(rel.argmax())} differs by {rel.max():.2e} "
                              f"relative")
    return sys


@pytest.mark.parametrize("stiffness", [1.0, 0.001], ids=["moderate", "low"])
def test_home_jacobians_equal_central_differences(nominal_plant, stiffness):
    sys = check_against_differences(nominal_plant, stiffness=stiffness)
    # the kinematic half: ṙ = v, θ̇ = ω at home
    assert np.array_equal(sys.A[0:6, 6:12], np.eye(6))


def test_loaded_equilibrium_jacobians_equal_central_differences(nominal_plant):
    x_e = L.find_equilibrium(nominal_plant, LOAD)
    assert np.abs(x_e[0:3]).max() > 1e-3, "the load moves the flotor away from home"
    check_against_differences(nominal_plant, x_e, LOAD)
    # low stiffness (the umbilicals then carry most of the load)
    small = {k: 0.05 * v for k, v in LOAD.items()}
    x_low = L.find_equilibrium(nominal_plant, small, stiffness=0.001)
    assert np.abs(x_low[0:3]).max() > 1e-3
    check_against_differences(nominal_plant, x_low, small, stiffness=0.001)


def test_reduced_mass_jacobians_equal_central_differences(reduced_plant):
    check_against_differences(reduced_plant)


def test_equilibrium_is_static_in_the_nonlinear_simulation(nominal_plant):
    x_e = L.find_equilibrium(nominal_plant, LOAD)
    res = simulate(nominal_plant, np.linspace(0, 2, 21), LOAD, x0=x_e)
    assert np.abs(res.x - x_e).max() < 1e-9


def test_not_an_equilibrium_is_refused(nominal_plant):
    with pytest.raises(ArisError, match="not an equilibrium"):
        L.linearize(nominal_plant, w0={"fd_x": 1.0})
    with pytest.raises(SingularConfigurationError, match="actuator"):
        L.linearize(nominal_plant, x0=[3.0] + [0.0] * 11)
    # 1 lbf against 0.001 lbf·ft/rad springs has no reachable static equilibrium
    with pytest.raises(SingularConfigurationError):
        L.find_equilibrium(nominal_plant, {"fd_x": 1.0}, stiffness=0.001)


def test_linear_and_nonlinear_responses_agree_to_second_order(nominal_plant):
    """|y_nonlinear − y_linear| = O(ε²): halving every input quarters every output's error."""
    sys = L.linearize(nominal_plant)
    F = L.plant_functions(nominal_plant)
    params = L.operating_point(nominal_plant).params
    t = np.linspace(0, 4, 401)
    errors, peaks = [], []
    for eps in (0.1, 0.05):
        u = {"fd_x": eps, "f_act3": -0.7 * eps, "td_z": 0.3 * eps, "as_y": 0.02 * eps}
        res = simulate(nominal_plant, t, u)
        assert res.event is None
        W = np.array([[u.get(n, 0.0) for n in nominal_plant.input_names]] * len(t)).T
        y = np.array(F.map(len(t))(res.x.T, W, np.tile(params[:, None], (1, len(t))))[1])
        lin = ct.forced_response(sys, t, W)  # exact for constant inputs
        errors.append(np.abs(np.asarray(lin.outputs) - y).max(axis=1))
        peaks.append(np.abs(y).max(axis=1))
    assert np.all(peaks[1] > 0)
    ratio = errors[0] / errors[1]
    assert np.all((ratio > 3.6) & (ratio < 4.4)), dict(zip(sys.output_labels, ratio.round(2),
                                                           strict=True))
    # and the deviation is small: at most 5 % of each output's peak at ε = 0.05
    assert (errors[1] / peaks[1]).max() < 0.05


def test_reduced_mass_frequencies_shift_by_about_the_link_mass_fraction(
        nominal_plant, reduced_plant, nominal_model):
    full = np.sort(np.abs(np.linalg.eigvals(L.linearize(nominal_plant).A)))[::2]
    red = np.sort(np.abs(np.linalg.eigvals(L.linearize(reduced_plant).A)))[::2]
    ratio = nominal_model.linkage_mass() / nominal_model.total_mass()
    assert 0.014 < ratio < 0.016  # the reference's "about 1.5 percent"
    shift = (red / full) ** 2 - 1  # relative change of ω² = stiffness / mass
    assert np.all(shift > 0), "removing mass raises every frequency (Rayleigh)"
    assert np.all(shift < ratio), "the links move less than the flotor"
    assert shift.max() > 0.2 * ratio


def test_joint_coordinates_are_actuator_1_angles_and_rates(nominal_plant):
    pose = L.linearize(nominal_plant)
    joint = L.linearize(nominal_plant, coordinates="joint")
    assert joint.state_labels == list(L.joint_state_names())
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(joint.A)),
                               np.sort_complex(np.linalg.eigvals(pose.A)), atol=1e-10)
    # T against central differences of the inverse kinematics
    T = L.joint_coordinate_transform(nominal_plant)
    h = 1e-6
    for j in range(6):
        e = np.zeros(12)
        e[j] = h
        dq = (np.array(nominal_plant.inverse(e)[0]).ravel()[:6]
              - np.array(nominal_plant.inverse(-e)[0]).ravel()[:6]) / (2 * h)
        np.testing.assert_allclose(T[0:6, j], dq, atol=1e-8)
    np.testing.assert_allclose(T[6:12, 6:12], T[0:6, 0:6], atol=1e-12)  # U = Q' at rest
    # the actuator-1 angle outputs are then the first six states
    rows = [joint.output_labels.index(f"Q{j + 1}") for j in range(6)]
    np.testing.assert_allclose(joint.C[rows], np.eye(6, 12), atol=1e-10)


def test_signal_names_and_units(nominal_plant, nominal_model):
    sys = L.linearize(nominal_plant)
    n_heads = len(nominal_model.accelerometers)
    assert n_heads == 3
    assert sys.nstates == 12 and sys.ninputs == 8 + 6 + 6
    assert sys.noutputs == 6 + 3 * n_heads + 8 + 6
    assert sys.input_labels[:9] == [f"f_act{i}" for i in range(1, 9)] + ["fd_x"]
    assert "gap8" in sys.output_labels and "Q6" in sys.output_labels
    full = L.linearize(nominal_plant, all_angles=True)
    assert full.output_labels[-48:] == [f"Q{j}" for j in range(1, 49)]
    units = dict(zip(sys.output_labels, L.signal_units(sys.output_labels), strict=True))
    assert units["head1_ax"] == "ft/s^2" and units["gap1"] == "ft" and units["yaw"] == "rad"
    assert L.signal_units(["td_x", "als_z"]) == ("lbf*ft", "rad/s^2")
