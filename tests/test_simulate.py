"""Simulator signals, results and CSV output, checked against closed-form motions."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from aris_ctrl.analysis.simulate import Signal, initial_state, simulate
from aris_ctrl.mechanics.plant import build_plant


@pytest.fixture(scope="module")
def bare_plant(nominal_model):
    """Reduced mass, no umbilicals: with k = 0 and a force through the mass centre the
    flotor is a free particle of mass m."""
    return build_plant(nominal_model.without_umbilicals().reduced_mass())


def test_signal_values():
    t = np.array([0.0, 0.5, 1.0, 2.0, 3.0])
    assert np.allclose(Signal.constant(2.0)(t), 2.0)
    assert np.allclose(Signal.sine(2.0, 3.0, 0.1, 1.0)(t), 1.0 + 2.0 * np.sin(3.0 * t + 0.1))
    assert np.allclose(Signal.step(1.0, 5.0, -1.0)(t), [-1, -1, 5, 5, 5])
    assert np.allclose(Signal.table([0, 2], [0, 4])(t), [0, 1, 2, 4, 4])
    assert np.allclose((Signal.constant(1.0) + Signal.step(1.0, 1.0))(t), [1, 1, 2, 2, 2])
    with pytest.raises(ValueError):
        Signal.table([0, 0], [1, 2])


@pytest.mark.parametrize("signal, x_of_t", [
    (Signal.step(1.0, 0.6), lambda t, m: np.where(t > 1, 0.6 * (t - 1) ** 2 / (2 * m), 0)),
    (Signal.table([0.0, 2.0], [0.0, 1.0]), lambda t, m: 0.5 * t**3 / (6 * m)),
])
def test_inputs_drive_a_free_particle(bare_plant, nominal_model, signal, x_of_t):
    t = np.linspace(0, 2.0, 81)
    res = simulate(bare_plant, t, {"fd_x": signal}, stiffness=0.0, dist_point=(0, 0, 0))
    m = nominal_model.flotor.mass
    assert np.allclose(res.r[:, 0], x_of_t(t, m), atol=1e-10)
    assert np.abs(res.r[:, 1:]).max() < 1e-12 and np.abs(res.theta).max() < 1e-12


def test_initial_twist_coasts(bare_plant):
    t = np.linspace(0, 1.0, 11)
    x0 = initial_state(r=(0.01, 0, 0), v=(0.02, -0.01, 0.005))
    res = simulate(bare_plant, t, {}, x0=x0, stiffness=0.0)
    assert np.allclose(res.r, x0[0:3] + np.outer(t, x0[6:9]), atol=1e-11)


def test_unknown_input_and_bad_grid(bare_plant):
    with pytest.raises(ValueError, match="unknown input"):
        simulate(bare_plant, [0, 1], {"fd_q": 1.0})
    with pytest.raises(ValueError, match="increasing"):
        simulate(bare_plant, [0, 1, 1], {})


def test_csv_written_whole(bare_plant, tmp_path):
    res = simulate(bare_plant, np.linspace(0, 1, 11), {"fd_x": 0.5})
    path = res.to_csv(tmp_path / "run.csv")
    rows = list(csv.reader(path.open()))
    assert rows[0][:4] == ["t", "x", "y", "z"] and "Q48" in rows[0] and "closure" in rows[0]
    assert len(rows) == 12 and not list(tmp_path.glob("*.tmp"))
