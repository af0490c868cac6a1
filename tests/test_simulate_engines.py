"""The simulator's fused engine (a few CasADi calls per run) against the earlier Python
engine, kept selectable as ``engine="python"``: the same event (actuator, time to Brent's
tolerance, message), the same trajectories and the same outputs, on figure 2's and figure 1's
scenarios (the paper's model, both stopped by actuator 6's full extension) and on a run with
no event; the fused engine's helpers (block sizes, chunk ends) against their definitions."""

from __future__ import annotations

import numpy as np
import pytest

from aris_ctrl.analysis import simulate as sim
from aris_ctrl.analysis.simulate import Signal, simulate
from aris_ctrl.mechanics.plant import build_plant

FIELDS = ("x", "inputs", "position_S", "q", "transmission", "length", "energy", "kinetic",
          "closure")


@pytest.fixture(scope="module")
def paper_plant(low_model):
    """The paper's model: low stiffness, no umbilicals."""
    return build_plant(low_model.without_umbilicals())


def _both(plant, grid, inputs, **kw):
    return {e: simulate(plant, grid, inputs, engine=e, **kw) for e in ("python", "fused")}


def _relative(a, b) -> float:
    return float(np.abs(a - b).max() / max(np.abs(a).max(), 1e-300))


def _assert_same_run(runs):
    old, new = runs["python"], runs["fused"]
    assert len(old.t) == len(new.t) and np.array_equal(old.t, new.t)
    for name in FIELDS:
        a, b = getattr(old, name), getattr(new, name)
        assert a.shape == b.shape, name
        assert _relative(a, b) <= 1e-12, name
    assert old.closure.max() < 1e-12  # the chains close to round-off in both


@pytest.mark.parametrize("inputs, actuator, t_event", [
    ({"fd_x": Signal.constant(1.0)}, 6, 4.3832),   # figure 2
    ({"fd_x": Signal.sine(1.0, 0.2)}, 6, 6.8243),  # figure 1
])
def test_fused_engine_reproduces_the_python_engine_to_the_event(paper_plant, k_low, inputs,
                                                                 actuator, t_event):
    runs = _both(paper_plant, np.linspace(0.0, 10.0, 1001), inputs, stiffness=k_low)
    old, new = runs["python"].event, runs["fused"].event
    assert old is not None and new is not None
    assert (old.actuator, new.actuator) == (actuator, actuator) and old.extended and new.extended
    assert abs(old.time - t_event) < 1e-4  # the figures' event (RESULTS.md, "Simulation")
    assert abs(new.time - old.time) <= 2e-10 * max(1.0, old.time)  # Brent's xtol, both runs
    assert str(new) == str(old)
    assert abs(new.transmission - 0.05) < 1e-6 and abs(old.transmission - 0.05) < 1e-6
    assert np.abs(new.state - old.state).max() <= 1e-12 * np.abs(old.state).max()
    _assert_same_run(runs)
    assert runs["fused"].t[-1] < old.time <= runs["fused"].t[-1] + 0.01  # stops at the grid


def test_fused_engine_without_an_event_and_across_breakpoints(paper_plant):
    """Moderate stiffness, a small step and a table: no event; chunks split at the signals'
    breakpoints and a chunk size smaller than the grid (several chunks, several blocks)."""
    grid = np.linspace(0.0, 2.0, 701)
    inputs = {"fd_y": Signal.step(0.37, 0.2), "td_z": Signal.table([0.0, 1.1, 2.0],
                                                                    [0.0, 0.05, -0.02])}
    runs = _both(paper_plant, grid, inputs, stiffness=1.0, chunk=300)
    assert runs["python"].event is None and runs["fused"].event is None
    _assert_same_run(runs)
    assert np.abs(runs["fused"].x[:, 1]).max() > 1e-4  # the step moved the flotor


def test_unknown_engine_is_refused(paper_plant):
    with pytest.raises(ValueError, match="engine"):
        simulate(paper_plant, [0.0, 1.0], {}, engine="rust")


@pytest.mark.parametrize("n", [1, 15, 16, 17, 438, 512, 513, 1000, 2049])
def test_output_blocks_cover_the_run_with_less_than_a_small_block_of_padding(n):
    sizes = sim._blocks(n)
    assert sum(sizes) >= n and sum(sizes) - n < sim._BLOCK_MIN
    assert all(s in {2 ** k for k in range(4, 10)} for s in sizes)


def test_vectorized_chunk_end_equals_the_loop():
    rng = np.random.default_rng(3)
    grids = [np.linspace(0, 10, 1001), np.r_[np.linspace(0, 1, 11), 1.05, 1.3, 2.0],
             np.cumsum(rng.uniform(0.01, 0.02, 300))]
    for t in grids:
        for breaks in (set(), {0.55, 1.2}, {t[7]}):
            for chunk in (1, 5, 2000):
                for i in range(0, len(t) - 1, 7):
                    assert (sim._chunk_end_vectorized(t, i, chunk, breaks)
                            == sim._chunk_end(t, i, chunk, breaks))
