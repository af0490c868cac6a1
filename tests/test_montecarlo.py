"""Monte-Carlo campaigns on Dask: the real engine (LocalCluster, a scheduler and workers
started as separate processes), determinism, a worker killed mid-campaign, interrupt and
resume, refusals, failed samples, the summary.

The campaign design is ``hinf_default`` with a 0.5-s broadband run, dwells at 100 Hz only
and an uncertainty set that keeps the model data nominal (coils, delay, accelerometer scale
and operating pose vary), so that a sample costs ~2 s; one test perturbs the payload and
umbilicals (a new plant per sample).
"""

from __future__ import annotations

import json
import math
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from aris_ctrl.cli import main
from aris_ctrl.design import montecarlo as mc

ROOT = Path(__file__).resolve().parents[1]
FIXED_MODEL = """
[uncertainty]
payload_mass = [1.0, 1.0]
payload_inertia = [1.0, 1.0]
umbilical_stiffness = [1.0, 1.0]
umbilical_damping = [1.0, 1.0]
delay_samples = [0.0, 1.0]
"""
SEED = 7
N = 3


def _design_text(uncertainty: str) -> str:
    s = (ROOT / "designs" / "hinf_default.toml").read_text()
    s = re.sub(r"(?m)^frequencies_hz = .*$", "frequencies_hz = [100.0]", s)
    s = re.sub(r"(?m)^duration_s = .*$", "duration_s = 0.5", s)
    return s + uncertainty


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    """A design folder laid out like the repository's (designs/, models/, relative model
    path) with the gain file of a synthesis (no validation)."""
    from aris_ctrl.design.job import run_design
    from aris_ctrl.design.spec import design_model, load_design
    from aris_ctrl.mechanics.plant_cache import load_or_build

    root = tmp_path_factory.mktemp("mc")
    (root / "models").mkdir()
    shutil.copy(ROOT / "models" / "aris_nominal.toml", root / "models")
    (root / "designs").mkdir()
    design = root / "designs" / "mc.toml"
    design.write_text(_design_text(FIXED_MODEL))
    plant = load_or_build(design_model(load_design(design)))
    rep = run_design(design, out_dir=root / "designs" / "out", validate=False, plant=plant,
                     robustness=False)
    return {"root": root, "design": design, "gains": rep.files[0]}


@pytest.fixture(scope="module")
def serial(bundle):
    """The reference: N samples run in this process, without Dask."""
    out = bundle["root"] / "serial"
    res = mc.run_campaign(bundle["design"], N, out, seed=SEED, serial=True, progress=False)
    assert res.ran == list(range(N)) and not res.interrupted
    return {"out": out, "records": _by_index(mc.read_records(out))}


def _by_index(table) -> dict:
    return {r["index"]: r for r in table.to_pylist()}


def _same(a: dict, b: dict) -> None:
    """Two records of one sample agree in everything but where and how long it ran."""
    keys = [k for k in a if k not in mc.TIMING_COLUMNS]
    assert keys == [k for k in b if k not in mc.TIMING_COLUMNS]
    for k in keys:
        x, y = a[k], b[k]
        if isinstance(x, float) and math.isnan(x):
            assert isinstance(y, float) and math.isnan(y), k
        else:
            assert x == y, (k, x, y)


def _pid(rec) -> int:
    return int(rec["worker"].rsplit(":", 1)[1])


# --------------------------------------------------------------------------- controllers
def test_continuous_controller_round_trip():
    """Undoing Tustin or the zero-order hold gives the controller back (same states)."""
    import control as ct

    from aris_ctrl.design.loop import discretize

    rng = np.random.default_rng(0)
    A = rng.standard_normal((5, 5))
    A -= (np.abs(np.linalg.eigvals(A)).max() + 1.0) * np.eye(5)
    K = ct.ss(A, rng.standard_normal((5, 3)), rng.standard_normal((2, 5)),
              rng.standard_normal((2, 3)))
    for method in ("tustin", "zoh"):
        Kc = mc.continuous_from_discrete(discretize(K, 1e-3, method), method)
        for M, N_ in zip((Kc.A, Kc.B, Kc.C, Kc.D), (K.A, K.B, K.C, K.D), strict=True):
            np.testing.assert_allclose(M, N_, rtol=1e-8, atol=1e-8 * np.abs(N_).max())


def test_sample_controller_delay_and_scale(bundle):
    """Nominal data give the gain file's controller back; an integer loop delay d is
    exactly z⁻ᵈ and the accelerometer scale multiplies the heads' columns."""
    from aris_ctrl.io.gains import read_gain_file

    Kd, _ = read_gain_file(bundle["gains"])
    h = float(Kd.dt)
    Kc = mc.continuous_from_discrete(Kd)
    _, K0 = mc.sample_controllers(Kc, h, "tustin")
    for M, N_ in zip((K0.A, K0.B, K0.C, K0.D), (Kd.A, Kd.B, Kd.C, Kd.D), strict=True):
        np.testing.assert_allclose(M, N_, rtol=1e-7, atol=1e-9 * np.abs(N_).max())
    _, K2 = mc.sample_controllers(Kc, h, "tustin", delay_samples=2, accelerometer_scale=1.5,
                                  n_accel=3)
    scale = np.ones(Kd.ninputs)
    scale[:3] = 1.5
    for f in (0.1, 10.0, 200.0):
        z = np.exp(2j * np.pi * f * h)
        H0 = Kd(z) * scale[None, :]
        np.testing.assert_allclose(K2(z), H0 * z ** -2, rtol=1e-6,
                                   atol=1e-9 * np.abs(H0).max())


# --------------------------------------------------------------------------- engines
def test_samples_are_deterministic_per_index(bundle, serial):
    """θ_i is row i of the design's sequence; the records' parameters are those, and two
    samples differ in their noise realisation (different broadband results)."""
    from aris_ctrl.design.spec import load_design
    from aris_ctrl.design.uncertainty import UncertaintySet

    uset = UncertaintySet.from_spec(load_design(bundle["design"]))
    theta = uset.sample(N, SEED)
    recs = serial["records"]
    for i in range(N):
        assert [recs[i][f"p_{n}"] for n in uset.names] == theta[i].tolist()
        assert recs[i]["status"] == "ok" and recs[i]["broadband_s"] == pytest.approx(0.5)
    assert recs[0]["band_margin_db"] != recs[1]["band_margin_db"]
    assert mc.sample_seed(SEED, 0) != mc.sample_seed(SEED, 1)


def test_local_cluster_equals_serial(bundle, serial, tmp_path):
    """A LocalCluster of 2 worker processes gives every sample the record of the serial
    run, whatever worker ran it and in which order."""
    res = mc.run_campaign(bundle["design"], N, tmp_path, seed=SEED, workers=2, progress=False)
    assert res.engine.startswith("LocalCluster of 2") and sorted(res.ran) == list(range(N))
    got = _by_index(mc.read_records(tmp_path))
    for i in range(N):
        _same(got[i], serial["records"][i])
    assert all(r["t_worker_setup_s"] >= 0 for r in got.values())


@pytest.fixture(scope="module")
def external_cluster(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1 (scheduler file,
    random port), stopped however the tests end."""
    from distributed import Client

    d = tmp_path_factory.mktemp("dask")
    sf = d / "scheduler.json"
    dask = str(Path(sys.executable).parent / "dask")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    procs, logs = [], []

    def start(*args):
        log = open(d / f"p{len(procs)}.log", "w")  # noqa: SIM115 - closed below
        logs.append(log)
        procs.append(subprocess.Popen([dask, *args], stdout=log, stderr=subprocess.STDOUT,
                                      cwd=d, env=env, start_new_session=True))
    try:
        start("scheduler", "--host", "127.0.0.1", "--port", "0", "--scheduler-file", str(sf),
              "--no-dashboard")
        t0 = time.monotonic()
        while not sf.exists():
            assert time.monotonic() - t0 < 60, "the scheduler did not start"
            assert procs[0].poll() is None, (d / "p0.log").read_text()
            time.sleep(0.1)
        for _ in range(2):
            start("worker", "--scheduler-file", str(sf), "--nthreads", "1", "--no-dashboard",
                  "--memory-limit", "0", "--death-timeout", "60")
        address = json.loads(sf.read_text())["address"]
        with Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            try:
                os.killpg(p.pid, signal.SIGTERM)
                p.wait(timeout=15)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait(timeout=15)
        for log in logs:
            log.close()


def test_external_scheduler_equals_serial(bundle, serial, external_cluster, tmp_path):
    """``--scheduler ADDRESS``: the campaign runs on workers started apart (separate
    processes, as on a cluster) and gives the serial records."""
    rc = main(["montecarlo", str(bundle["design"]), "--samples", str(N), "--seed", str(SEED),
               "--out", str(tmp_path), "--scheduler", external_cluster, "--quiet",
               "--no-plots"])
    assert rc == 0
    got = _by_index(mc.read_records(tmp_path))
    assert sorted(got) == list(range(N))
    for i in range(N):
        _same(got[i], serial["records"][i])
    assert os.getpid() not in {_pid(r) for r in got.values()}


def test_killed_worker_campaign_completes(bundle, serial, external_cluster, tmp_path):
    """SIGKILL to the worker process running a sample: Dask re-runs that sample on a worker
    that lives (the nanny restarts the dead one) and the campaign completes with the same
    records."""
    from distributed import Client

    box = {}

    def campaign():
        box["res"] = mc.run_campaign(bundle["design"], N, tmp_path, seed=SEED,
                                     scheduler=external_cluster, progress=False)
    th = threading.Thread(target=campaign, daemon=True)
    th.start()
    killed = None
    with Client(external_cluster, timeout=30) as c:
        t0 = time.monotonic()
        while killed is None and time.monotonic() - t0 < 60 and th.is_alive():
            busy = {w: [k for k in ks if str(k).startswith("aris-mc-")]
                    for w, ks in c.processing().items()}
            busy = {w: ks for w, ks in busy.items() if ks}
            if busy:
                w, keys = next(iter(busy.items()))
                pid = c.run(os.getpid, workers=[w])[w]
                os.kill(pid, signal.SIGKILL)
                killed = (pid, int(str(keys[0]).rsplit("-", 1)[1]))
            else:
                time.sleep(0.05)
    th.join(timeout=150)
    assert not th.is_alive(), "the campaign did not finish after a worker died"
    assert killed is not None, "no sample was running to kill"
    res = box["res"]
    assert not res.lost and not res.interrupted and sorted(res.ran) == list(range(N))
    got = _by_index(mc.read_records(tmp_path))
    for i in range(N):
        _same(got[i], serial["records"][i])
    assert _pid(got[killed[1]]) != killed[0]  # the killed sample finished elsewhere


def test_interrupt_then_resume(bundle, serial, tmp_path):
    """SIGTERM to a running campaign (a LocalCluster) keeps every finished sample (exit
    143); resuming runs only the missing ones (here in this process, where the model is
    loaded already), and the result is the serial one."""
    out = tmp_path / "campaign"
    cmd = [sys.executable, "-c", "import sys; from aris_ctrl.cli import main; "
           "sys.exit(main())", "montecarlo", str(bundle["design"]), "--samples", str(N),
           "--seed", str(SEED), "--out", str(out), "--workers", "1", "--no-plots"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    try:
        t0 = time.monotonic()
        while not list((out / "samples").glob("sample-*.parquet")):
            assert p.poll() is None, p.communicate()
            assert time.monotonic() - t0 < 90, "no sample finished"
            time.sleep(0.05)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 143, err
    assert "interrupted" in err and "--resume" in err and str(out) in err
    kept = {f.name: f.read_bytes() for f in (out / "samples").glob("sample-*.parquet")}
    assert 1 <= len(kept) < N
    assert not list((out / "samples").glob(".*"))  # no half-written file
    res = mc.run_campaign(bundle["design"], N, out, seed=SEED, serial=True, resume=True,
                          progress=False)
    assert sorted(res.ran) == sorted(set(range(N)) - {int(k[7:13]) for k in kept})
    assert len(res.skipped) == len(kept)
    for name, data in kept.items():  # finished samples were not re-run
        assert (out / "samples" / name).read_bytes() == data
    got = _by_index(mc.read_records(out))
    for i in range(N):
        _same(got[i], serial["records"][i])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_bad_scheduler_address_is_a_clear_error(bundle, tmp_path, capsys):
    rc = main(["montecarlo", str(bundle["design"]), "--samples", "2", "--out", str(tmp_path),
               "--scheduler", f"tcp://127.0.0.1:{_free_port()}", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "cannot reach the Dask scheduler" in err and "127.0.0.1" in err
    assert "Traceback" not in err


def test_results_of_another_campaign_are_refused(bundle, serial, capsys):
    """Another seed (or design, model, gain file) on the same folder: exit 2, nothing
    written; the same campaign without --resume: exit 2 too."""
    out = serial["out"]
    before = sorted(p.name for p in (out / "samples").iterdir())
    manifest = (out / "manifest.json").read_bytes()
    rc = main(["montecarlo", str(bundle["design"]), "--samples", str(N), "--seed",
               str(SEED + 1), "--out", str(out), "--serial", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "different campaign" in err and "seed" in err
    rc = main(["montecarlo", str(bundle["design"]), "--samples", str(N), "--seed", str(SEED),
               "--out", str(out), "--serial", "--quiet"])
    assert rc == 2 and "--resume" in capsys.readouterr().err
    other = bundle["root"] / "designs" / "other.toml"
    other.write_text(bundle["design"].read_text().replace("spectrum_factor = 10.0",
                                                          "spectrum_factor = 5.0"))
    rc = main(["montecarlo", str(other), "--gains", str(bundle["gains"]), "--samples",
               str(N), "--seed", str(SEED), "--out", str(out), "--resume", "--serial",
               "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "design_sha256" in err
    assert sorted(p.name for p in (out / "samples").iterdir()) == before
    assert (out / "manifest.json").read_bytes() == manifest


def test_summary_failed_samples_and_rerun_command(bundle, serial, tmp_path, capsys):
    """The summary's fractions and percentiles are those of the records; a failed sample
    is listed with its parameters and a command that re-runs it alone to the same record."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = tmp_path / "campaign"
    shutil.copytree(serial["out"], out)
    bad = dict(serial["records"][2])  # make sample 2 one that diverged
    bad.update(status="diverged", error="broadband run: non-finite values",
               worst_band_margin_db=math.nan, max_gap_ft=math.nan)
    manifest = mc.read_manifest(out)
    schema = mc.record_schema(manifest["parameters"], manifest["frequencies_hz"])
    pq.write_table(pa.Table.from_pylist([bad], schema=schema),
                   out / "samples" / "sample-000002.parquet")
    s = mc.write_summary(out)
    recs = [serial["records"][i] for i in range(N)]
    margins = np.array([r["worst_band_margin_db"] for i, r in enumerate(recs) if i != 2])
    row = next(r for r in s["metrics"] if r["metric"] == "worst_band_margin_db")
    assert row["worst"] == margins.min()
    assert row["p50"] == pytest.approx(np.median(margins), rel=1e-12)
    assert row["fraction_met"] == (margins >= 0).sum() / N  # the diverged one meets nothing
    assert s["diverged"] == 1 and s["ok"] == N - 1
    failed = {f["index"]: f for f in s["failed"]}
    assert 2 in failed and failed[2]["status"] == "diverged"
    assert failed[2]["parameters"]["delay_samples"] == recs[2]["p_delay_samples"]
    for name in ("margins_histograms", "transmissibility_envelope",
                 "worst_margin_vs_parameters"):
        assert (out / "plots" / f"{name}.png").stat().st_size > 1000
    assert "sample 2 (diverged)" in (out / "summary.md").read_text()
    argv = shlex.split(failed[2]["command"])
    assert argv[:2] == ["aris-design", "montecarlo"] and "--only" in argv
    rerun = tmp_path / "rerun"
    rc = main(argv[1:] + ["--out", str(rerun)])
    assert rc == 0 and "sample 2" in capsys.readouterr().out
    _same(_by_index(mc.read_records(rerun))[2], serial["records"][2])


def test_perturbed_model_and_divergence_are_records(bundle, tmp_path):
    """A payload/umbilical perturbation runs the design model's plant (compiled where C
    is on) at the sample's physical parameters, no rebuild; a loop made unstable (coil
    force constant × 30) is a 'diverged' record, not a crash.  (The delay stays below 1.2
    samples: beyond, this design's sampled loop is unstable.)"""
    heavy = bundle["root"] / "designs" / "heavy.toml"
    heavy.write_text(_design_text("[uncertainty]\npayload_mass = [1.25, 1.25]\n"
                                  "umbilical_stiffness = [2.0, 2.0]\n"
                                  "delay_samples = [0.0, 0.5]\n"))
    unstable = bundle["root"] / "designs" / "unstable.toml"
    unstable.write_text(_design_text(FIXED_MODEL + "coil_force_constant = [30.0, 30.0]\n"))
    r1 = mc.run_campaign(heavy, out=tmp_path / "heavy", gains=bundle["gains"], only=[0],
                         seed=SEED, progress=False).records[0]
    assert r1["status"] == "ok" and r1["compiled"] and r1["p_payload_mass"] == 1.25
    r2 = mc.run_campaign(unstable, out=tmp_path / "unstable", gains=bundle["gains"],
                         only=[0], seed=SEED, progress=False).records[0]
    assert r2["status"] == "diverged" and "non-finite" in r2["error"]
    assert math.isnan(r2["worst_band_margin_db"])


def test_a_station_record_drives_every_broadband_run(bundle, serial, tmp_path):
    """``stator=`` (``--stator FILE``): the sample's broadband run is the record's 12 s (the
    design's is 0.5 s) on the worker's copy of the record, its ⅓-octave check starts at the
    band that length allows; the record is part of the campaign's identity (a folder of
    runs on the design's spectrum is refused)."""
    record = ROOT / "designs" / "examples" / "stator_synthetic.csv"
    rec = mc.run_campaign(bundle["design"], out=tmp_path / "rec", only=[0], seed=SEED,
                          progress=False, stator=record).records[0]
    assert rec["status"] == "ok", rec["error"]
    assert rec["broadband_s"] == pytest.approx(12.0, abs=2e-3)
    assert serial["records"][0]["broadband_s"] == pytest.approx(0.5)
    assert 4.0 / 12.0 / 2 ** (1 / 6) <= rec["band_centres_hz"][0] <= 4.0 / 12.0 * 2 ** (1 / 3)
    assert mc.read_manifest(tmp_path / "rec")["stator_sha256"] is not None
    assert "--stator" in mc.rerun_command(mc.read_manifest(tmp_path / "rec"), 0)
    with pytest.raises(mc.CampaignMismatchError, match="stator_sha256"):
        mc.run_campaign(bundle["design"], N, serial["out"], seed=SEED, resume=True,
                        progress=False, stator=record)
