"""SIGINT and SIGTERM during ``design`` and ``validate``: exit 130 / 143, no partial output,
no temporary file, and a line saying what was kept.

Two real runs of the command line get the signal mid-run (after the model step, while the
synthesis runs), side by side; a unit test interrupts the gain-file writer between two of
its three files."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from aris_ctrl.cli import interrupt

REPO = Path(__file__).resolve().parents[1]
DESIGN = REPO / "designs" / "hinf_default.toml"
MAIN = "import sys; from aris_ctrl.cli import main; sys.exit(main())"


def _start(args, tmp: Path, tag: str):
    tmpdir = tmp / f"tmpdir_{tag}"  # the process's TMPDIR: must be empty at the end
    tmpdir.mkdir()
    env = {**os.environ, "TMPDIR": str(tmpdir), "ARIS_CTRL_COMPILE": "0",
           "OPENBLAS_NUM_THREADS": "1"}
    err = (tmp / f"{tag}.err").open("w")
    proc = subprocess.Popen([sys.executable, "-c", MAIN, *args], stdout=subprocess.PIPE,
                            stderr=err, text=True, env=env, cwd=tmp)
    return proc, tmp / f"{tag}.err", tmpdir


def _wait_for(path: Path, text: str, proc, timeout=240.0) -> None:
    deadline = time.monotonic() + timeout
    while text not in path.read_text():
        assert proc.poll() is None, f"ended early ({proc.returncode}): {path.read_text()}"
        assert time.monotonic() < deadline, path.read_text()
        time.sleep(0.05)


def test_signals_mid_run_exit_130_and_143_and_leave_nothing_behind(tmp_path):
    out = tmp_path / "out"
    runs = {"design": _start(["design", str(DESIGN), "--out", str(out)], tmp_path, "design"),
            "validate": _start(["validate", str(DESIGN)], tmp_path, "validate")}
    sig = {"design": signal.SIGTERM, "validate": signal.SIGINT}
    for name, (proc, err, _) in runs.items():
        _wait_for(err, "[1/", proc)  # the model step is done: the synthesis is running
        proc.send_signal(sig[name])
    for name, (proc, err, tmpdir) in runs.items():
        proc.communicate(timeout=240)
        text = err.read_text()
        print(f"{name} ({signal.Signals(sig[name]).name}): exit {proc.returncode}; "
              f"stderr: {text.strip().splitlines()[-1]}")
        assert proc.returncode == interrupt.SIGNALS[sig[name]]
        assert f"interrupted by {signal.Signals(sig[name]).name}" in text
        assert "no output was written" in text and "Traceback" not in text
        assert list(tmpdir.iterdir()) == []  # no temporary file or folder left
    assert not out.exists() or list(out.iterdir()) == []  # no partial output


def test_an_interrupt_between_two_gain_files_leaves_none(tmp_path, monkeypatch):
    import control as ct
    import numpy as np

    from aris_ctrl.io import gains

    K = ct.ss(np.eye(2) * 0.5, np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1)), 0.001)
    real = gains.write_mat

    def interrupted(fh, data, **kw):  # the .npz is written, the .mat half-way
        real(fh, data, **kw)
        raise interrupt.Interrupted(signal.SIGTERM)

    monkeypatch.setattr(gains, "write_mat", interrupted)
    with pytest.raises(interrupt.Interrupted):
        gains.write_gain_files(tmp_path, "probe", K, {"design": "probe"})
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setattr(gains, "write_mat", real)
    files = gains.write_gain_files(tmp_path, "probe", K, {"design": "probe"})
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in files)


def test_a_signal_a_library_swallows_stops_the_command_at_the_next_step():
    """CasADi's SWIG conversions and python-control have bare ``except:`` clauses: a
    SIGTERM landing in one is caught there.  The command still stops, at its next progress
    step, and the exit code is 143."""
    import io

    from aris_ctrl.cli.progress import Progress

    prog = Progress(False, 3, stream=io.StringIO())
    with interrupt.handled_signals():
        prog.step("one")
        prog.done()
        try:  # what a bare except inside a library does to the signal
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)
        except:  # noqa: E722
            pass
        assert interrupt.received() == signal.SIGTERM
        with pytest.raises(interrupt.Interrupted):
            prog.step("two")
    assert interrupt.exit_code() == 143
