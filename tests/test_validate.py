"""Nonlinear closed loop (CasADi), transmissibility vs the linear prediction, gain files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aris_ctrl.design import synthesis as syn
from aris_ctrl.design.loop import closed_loop_matrices, discretize
from aris_ctrl.design.methods import method_options
from aris_ctrl.design.spec import design_plant, designs_dir, load_design
from aris_ctrl.design.validate import simulate_closed_loop, sine_dwell
from aris_ctrl.io.gains import GainFileExistsError, read_gain_file, write_gain_files

K_LOW = 0.001


def _weighted(spec) -> dict:
    """hinf_default's options for the weighted sb10ad problem (its [weights] at the
    suboptimality it shipped with before it became a loop-shaping design): the design these
    validation tests were written on, which meets the 10-Hz targets nominally."""
    return {**method_options("hinf", spec.synthesis), "loop_shaping": False,
            "suboptimality": 1.2}


@pytest.fixture(scope="module")
def design(nominal_plant, nominal_model):
    from aris_ctrl.analysis.linearize import linearize

    spec = load_design(designs_dir() / "hinf_default.toml")
    G = linearize(nominal_plant, stiffness=K_LOW, dist_point=(0.0, 0.0, 0.0))
    dp = design_plant(spec, G, nominal_model)
    res = syn.hinf(dp, **_weighted(spec))
    Kc = dp.to_physical(res.controller)
    Kd = discretize(Kc, spec.sample_time)
    return spec, dp, Kc, Kd


def test_linear_loop_matches_design_plant(design):
    """The validation's own linear loop (state order [x, x_K, f]) gives the design plant's
    closed-loop transmissibility."""
    _, dp, Kc, _ = design
    A, B, C, D = closed_loop_matrices(dp, Kc)
    assert np.max(np.linalg.eigvals(A).real) < 0
    for f in (0.1, 10.0):
        s = 2j * math.pi * f
        H = C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D
        np.testing.assert_allclose(np.abs(np.diag(H)), dp.transmissibility(Kc, [f])[0],
                                   rtol=1e-6)


def test_rest_stays_at_rest(nominal_plant, design):
    _, dp, Kc, _ = design
    t = np.linspace(0, 1.0, 11)
    run = simulate_closed_loop(nominal_plant, dp, Kc, t, np.zeros((11, 6)), stiffness=K_LOW)
    assert np.abs(run.z).max() < 1e-12 and run.min_transmission > 0.9


@pytest.mark.parametrize("axis", [0, 3])
def test_nonlinear_dwell_matches_linear_at_1hz(nominal_plant, design, axis):
    """Continuous loop, 1 Hz dwell: the nonlinear transmissibility is the linear one
    within 0.5 dB when the dwell's relative motion is small (0.5 mft; at −70 dB in roll, the
    plant's quadratic terms at 5 mft already move the measurement by several dB)."""
    _, dp, Kc, _ = design
    T, run = sine_dwell(nominal_plant, dp, Kc, 1.0, axis, periods=2.0, stiffness=K_LOW,
                        amplitude_ft=5e-4)
    lin = dp.transmissibility(Kc, [1.0])[0, axis]
    assert abs(20 * np.log10(abs(T)) - 20 * np.log10(lin)) < 0.5
    assert 20 * np.log10(abs(T)) < -50
    assert run.min_transmission > 0.9 and np.abs(run.forces).max() < 2.0


def test_sampled_loop_runs_without_python_per_step(nominal_plant, design):
    """Zero-order-hold loop (one mapaccum over the samples), 10 Hz dwell on x: isolates
    like the linear sampled prediction (within 3 dB)."""
    _, dp, Kc, Kd = design
    T, run = sine_dwell(nominal_plant, dp, Kd, 10.0, 0, periods=4.0, stiffness=K_LOW, Kc=Kc)
    assert run.sampled and len(run.t) == 401
    lin = 20 * np.log10(dp.transmissibility(Kd, [10.0])[0, 0])
    assert abs(20 * np.log10(abs(T)) - lin) < 3.0


def test_gain_files(design, tmp_path):
    _, dp, _, Kd = design
    import control as ct

    K = ct.ss(Kd.A, Kd.B, Kd.C, Kd.D, Kd.dt, inputs=list(dp.measurement_names),
              outputs=list(dp.command_names))
    files = write_gain_files(tmp_path, "g", K, {"gamma": 1.5, "x": np.float64(2.0)})
    assert [f.suffix for f in files] == [".npz", ".mat", ".json"]
    for f in (files[0], files[2]):
        K2, prov = read_gain_file(f)
        np.testing.assert_array_equal(K2.A, K.A)
        assert K2.dt == pytest.approx(1e-3) and prov["gamma"] == 1.5
        assert K2.input_labels == list(dp.measurement_names)
    before = files[0].read_bytes()
    with pytest.raises(GainFileExistsError):
        write_gain_files(tmp_path, "g", K, {"gamma": 9.0})
    assert files[0].read_bytes() == before
    write_gain_files(tmp_path, "g", K, {"gamma": 9.0}, force=True)
    assert read_gain_file(files[2])[1]["gamma"] == 9.0
    assert not list(tmp_path.glob("*.tmp"))


def test_run_design_writes_gain_files_once(nominal_plant, tmp_path):
    """The whole job without the (long) nonlinear validation; no silent overwrite."""
    from aris_ctrl.design.job import run_design

    rep = run_design(designs_dir() / "lqr_default.toml", tmp_path, validate=False,
                     plant=nominal_plant, robustness=False)
    assert [f.name for f in rep.files] == ["lqr_default.npz", "lqr_default.mat",
                                           "lqr_default.json", "lqr_default_plant.npz",
                                           "lqr_default_plant.mat", "lqr_default_loop.npz",
                                           "lqr_default_loop.mat"]
    K, prov = read_gain_file(rep.files[0])
    assert K.dt == pytest.approx(1e-3) and K.ninputs == 17 and K.noutputs == 8
    assert prov["method"] == "lqg" and len(prov["design_sha256"]) == 64
    assert prov["versions"]["control"] and prov["margins"]["sampled_spectral_radius"] < 1
    fom = rep.figures_of_merit()
    assert fom["norm"] == pytest.approx(fom["gamma_claimed"], rel=1e-5)
    T = np.array(fom["transmissibility_linear_db"]["discrete"])
    # 0.1 Hz: −20 dB on every axis; 10 Hz: the retuned LQG gives the −60-dB target up for a
    # ~20-Hz crossover that survives 2 extra samples of delay (its design file: roll −48.9)
    assert T.shape == (5, 6) and np.all(T[1] < -20) and np.all(T[3] < -45)
    with pytest.raises(GainFileExistsError):
        run_design(designs_dir() / "lqr_default.toml", tmp_path, validate=False,
                   plant=nominal_plant, robustness=False)


def test_dwell_runner_one_loop_many_dwells(nominal_plant, design):
    """One DwellRunner (one integrator) serves dwells at several frequencies and axes; each
    matches the linear loop where the isolation is moderate."""
    from aris_ctrl.design.validate import DwellRunner, dwell_amplitude

    _, dp, Kc, _ = design
    runner = DwellRunner(nominal_plant, dp, Kc, stiffness=K_LOW)
    for f, axis in ((0.1, 0), (0.1, 4), (0.01, 2)):
        T, run = runner(f, axis, dwell_amplitude(f, axis, 0.005))
        lin = 20 * np.log10(dp.transmissibility(Kc, [f])[0, axis])
        assert abs(20 * np.log10(abs(T)) - lin) < 0.5, (f, axis)
        assert run.t[-1] == pytest.approx(2.0 / f)


def test_inertial_start_of_a_sine_record():
    """For a = A sin(ωt) over whole periods the rack starts at minus the stator's periodic
    motion: relative velocity A/ω (the stator's is −A/ω cos ωt), displacement 0."""
    from aris_ctrl.design.validate import inertial_start

    A, w = 0.3, 2 * math.pi * 0.5
    t = np.linspace(0.0, 20.0, 20001)
    S = np.zeros((len(t), 6))
    S[:, 1] = A * np.sin(w * t)
    x0 = inertial_start(t, S)
    assert x0[7] == pytest.approx(A / w, rel=1e-5)  # trapezoid error, 1000 points/period
    assert abs(x0[1]) < 1e-6 * A / w ** 2 and np.abs(np.delete(x0, [1, 7])).max() == 0


def test_pose_robustness_tells_a_robust_design_from_a_fragile_one(nominal_plant,
                                                                  nominal_model, design):
    """The shipped design stays stable linearized across the rattle space; the same weights
    without the input-uncertainty channel give a controller that cancels the umbilicals'
    stiffness and is unstable a few millimetres off home."""
    import dataclasses

    from aris_ctrl.analysis.linearize import linearize
    from aris_ctrl.design.plant import build_design_plant
    from aris_ctrl.design.validate import pose_robustness

    spec, dp, Kc, _ = design
    rob = pose_robustness(nominal_plant, dp, Kc, stiffness=K_LOW, translation=0.02, rotation=0.01)
    assert rob["home"] < 0 and rob["max_real_part"] < 0 and len(rob["per_pose"]) == 12
    w = dataclasses.replace(spec.weights, input_uncertainty=(0.0, 0.0))
    G = linearize(nominal_plant, stiffness=K_LOW, dist_point=(0.0, 0.0, 0.0))
    dp0 = build_design_plant(G, nominal_model, spec.actuators, spec.sensors,
                             spec.disturbance, w, delay=spec.sample_time)
    K0 = dp0.to_physical(syn.hinf(dp0, **_weighted(spec)).controller)
    rob0 = pose_robustness(nominal_plant, dp0, K0, stiffness=K_LOW, translation=0.02, rotation=0.01)
    assert rob0["home"] < 0 < rob0["max_real_part"]


def test_validate_design_end_to_end(nominal_plant, design):
    """validate_design on two frequencies and two axes with a 5-s broadband run: the
    nonlinear dwells agree with the linear loop at 0.1 Hz, the targets hold, the broadband
    run (ISS-like stator, sensor noise, sampled loop) stays inside the rattle space and the
    force limit, and the robustness check is in the result."""
    import dataclasses

    from aris_ctrl.design.requirements import check_requirement
    from aris_ctrl.design.validate import validate_design

    spec, dp, Kc, Kd = design
    v = dataclasses.replace(spec.validation, frequencies_hz=(0.1, 10.0), duration_s=5.0)
    sp = dataclasses.replace(spec, validation=v)
    labels = []
    res = validate_design(nominal_plant, dp, Kc, Kd, sp, stiffness=K_LOW, axes=(0, 3),
                          progress=labels.append)
    assert labels[0].startswith("robustness") and labels[-1] == "broadband"
    Tn, Ts = res.transmissibility_db["continuous"], res.transmissibility_db["sampled"]
    lin = res.linear_db["continuous"]
    assert np.all(np.abs(Tn[0, [0, 3]] - lin[0, [0, 3]]) < 1.0)
    assert np.all(Tn[0, [0, 3]] < -20) and np.all(Tn[1, [0, 3]] < -60)
    assert np.all(Ts[1, [0, 3]] < -60) and np.isnan(Ts[0, 0])  # sampled dwells ≥ 1 Hz only
    bb = res.broadband
    assert bb.sampled and np.all(np.isfinite(bb.flotor_acc))
    m = res.broadband_margins
    assert 0 < m["rattle_margin"] < 1 and 0 < m["force_margin"] < 1 and not m["full_extension"]
    assert res.robustness["max_real_part"] < 0
    req = check_requirement(bb.t, bb.flotor_acc)
    assert req.margin_db.shape[1] == 3 and np.isfinite(req.worst_margin_db)
    s = res.summary()
    assert s["robustness"] and s["times_s"]["broadband_simulated_s"] == pytest.approx(5.0)


def test_sampled_loop_in_chunks_equals_one_mapaccum(nominal_plant, design, monkeypatch):
    """The broadband path (chunks of one mapaccum, each sample's record returned by the step)
    gives the same run, bit for bit, as one mapaccum over all samples and the outputs
    evaluated again afterwards (the way it was done before)."""
    import casadi as ca

    from aris_ctrl.design import validate as V
    from aris_ctrl.numerics import chunked

    _, dp, Kc, Kd = design
    h = float(Kd.dt)
    t = np.arange(251) * h
    S = np.zeros((len(t), 6))
    S[:, 0] = 0.01 * np.sin(2 * np.pi * 7.0 * t)
    S[:, 4] = 0.003 * np.cos(2 * np.pi * 3.0 * t)
    noise = np.random.default_rng(2).normal(scale=1e-6, size=(len(t) - 1,
                                                                len(dp.measurement_names)))
    # four chunks, the last a short one
    monkeypatch.setattr(V, "run_chunked", lambda *a, **k: chunked.run_chunked(*a, chunk=64))
    run = simulate_closed_loop(nominal_plant, dp, Kd, t, S, stiffness=K_LOW, noise=noise,
                               compiled=False)
    L = V.NonlinearLoop(nominal_plant, dp, Kd, K_LOW, None)
    a_fun = V.stator_function(S, t)
    z, tt = ca.MX.sym("z", L.N), ca.MX.sym("t")
    nz = ca.MX.sym("n", len(dp.measurement_names))
    step = ca.Function("s", [z, tt, nz], [L.zoh_step(z, tt, a_fun, nz)])
    Zs = np.array(step.mapaccum("all", len(t) - 1)(np.zeros(L.N), t[:-1].reshape(1, -1),
                                                    noise.T))
    ref = L.collect(t, np.hstack([np.zeros((L.N, 1)), Zs]).T, a_fun)
    assert np.abs(run.z).max() > 0  # it moved
    for name in ("z", "stator", "flotor_acc", "gaps", "forces"):
        assert np.array_equal(getattr(run, name), getattr(ref, name)), name
    assert run.min_transmission == ref.min_transmission


def test_continuous_dwell_of_an_unstable_loop_fails_at_once(nominal_plant, design):
    """A continuous dwell whose linearized loop grows past DWELL_GROWTH_LIMIT is refused
    before CVODES starts (it would grind at NaN for minutes): positive feedback, −K, is
    unstable by a wide margin; the stable loop's dwell still runs."""
    from aris_ctrl.design.loop import closed_loop_matrices
    from aris_ctrl.design.validate import DWELL_GROWTH_LIMIT, DwellRunner, dwell_amplitude
    from aris_ctrl.errors import ArisError

    _, dp, Kc, _ = design
    A = closed_loop_matrices(dp, -Kc)[0]
    sigma = np.linalg.eigvals(A).real.max()
    assert sigma * 2.0 / 0.01 > math.log(DWELL_GROWTH_LIMIT)  # the premise: it must diverge
    runner = DwellRunner(nominal_plant, dp, -Kc, stiffness=K_LOW)
    with pytest.raises(ArisError, match=r"0.01 Hz not run: the linearized closed loop is "
                                        r"unstable \(largest real part \+"):
        runner(0.01, 2, dwell_amplitude(0.01, 2, 0.005))


def test_compiled_step_equals_the_mapaccum_and_serves_every_controller_of_its_shape(
        nominal_plant, design, monkeypatch, tmp_path):
    """The whole zero-order-hold step compiled with its loop (one C call per run) gives the
    run of the step in CasADi's virtual machine (chunks of one mapaccum, the same compiled
    plant) to round-off, and the interpreted plant's to 1e-12 relative; a controller of
    other matrices but the same shape (a state-coordinate change of the first: the same
    loop) runs on the same library, which a second build loads instead of compiling."""
    import control as ct

    from aris_ctrl.design import validate as V
    from aris_ctrl.numerics import codegen

    monkeypatch.delenv("ARIS_CTRL_COMPILE", raising=False)
    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("ARIS_CTRL_CACHE", str(tmp_path))
    monkeypatch.setenv("ARIS_CTRL_CFLAGS", "-O0 -fPIC -shared")  # the plant's C in seconds
    _, dp, _, Kd = design
    h = float(Kd.dt)
    t = np.arange(301) * h
    S = np.zeros((len(t), 6))
    S[:, 1] = 0.02 * np.sin(2 * np.pi * 9.0 * t)
    S[:, 3] = 0.004 * np.cos(2 * np.pi * 4.0 * t)
    noise = np.random.default_rng(5).normal(scale=1e-6, size=(len(t) - 1,
                                                                len(dp.measurement_names)))
    z0 = np.zeros(12 + Kd.nstates + dp.n_act)
    z0[:6] = [0.003, -0.002, 0.001, 0.002, -0.001, 0.0015]
    T = np.eye(Kd.nstates) + 0.1 * np.random.default_rng(6).normal(size=(Kd.nstates,) * 2)
    Ti = np.linalg.inv(T)
    Kd2 = ct.ss(T @ Kd.A @ Ti, T @ Kd.B, Kd.C @ Ti, Kd.D, Kd.dt)
    runs, libs = {}, []
    for name, K in (("K", Kd), ("K2", Kd2)):
        L = V.NonlinearLoop(nominal_plant, dp, K, K_LOW, None, compiled=True)
        libs.append(L.compiled_run())
        zk = z0.copy()
        for loop in V.LOOPS:
            runs[name, loop] = simulate_closed_loop(nominal_plant, dp, K, t, S, zk,
                                                    stiffness=K_LOW, noise=noise, loop=loop)
    assert libs[0] is not None and libs[1] is libs[0]  # one library for both controllers
    runs["interpreted"] = simulate_closed_loop(nominal_plant, dp, Kd, t, S, z0,
                                               stiffness=K_LOW, noise=noise, compiled=False)
    def close(run, ref, tol):
        for field in ("flotor_acc", "gaps", "forces"):
            a, b = getattr(run, field), getattr(ref, field)
            assert np.abs(a - b).max() <= tol * np.abs(b).max(), field
        a, b = run.z[:, :12], ref.z[:, :12]
        assert np.abs(a - b).max() <= tol * np.abs(b).max(), "plant state"
    ref = runs["K", "mapaccum"]
    assert np.abs(ref.z[:, :12]).max() > 1e-3  # it moved
    close(runs["K", "compiled"], ref, 1e-14)  # the same arithmetic, not the same code
    close(runs["K2", "compiled"], runs["K2", "mapaccum"], 1e-14)  # K2's matrices are used
    close(runs["interpreted"], ref, 1e-12)
    # the same loop in other coordinates: equal to the rounding cond(T) amplifies
    close(runs["K2", "compiled"], ref, 1e-9)
    lib = libs[0].library
    mtime = lib.stat().st_mtime_ns
    nominal_plant.info.get("_codegen", {}).clear()  # forget this process's copies
    again = V.NonlinearLoop(nominal_plant, dp, Kd2, K_LOW, None, compiled=True).compiled_run()
    assert again.library == lib and not again.built and lib.stat().st_mtime_ns == mtime
