"""``aris-design`` and its ``info`` subcommand, run in-process (plus one console-script call)."""

from __future__ import annotations

import json
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import aris_ctrl
from aris_ctrl import cli
from aris_ctrl.cli import main
from aris_ctrl.errors import ModelFileError, SynthesisError
from aris_ctrl.model.reader import nominal_model_path

REPO = Path(__file__).resolve().parents[1]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_version(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0
    assert out.strip() == f"aris-design {aris_ctrl.__version__}"


def test_help_lists_info(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "info" in out and "Exit codes" in out
    code, out, _ = run(capsys, "info", "--help")
    assert code == 0 and "--json" in out and "--stiffness" in out


def test_no_command_is_bad_input(capsys):
    code, _, err = run(capsys)
    assert code == 2 and "required" in err


def test_info_summary(capsys):
    code, out, err = run(capsys, "info")
    assert code == 0
    sha = __import__("hashlib").sha256(nominal_model_path().read_bytes()).hexdigest()
    for text in ("ARIS nominal", str(nominal_model_path()), sha, "length ft", "slug",
                 "actuators               8", "17 (8 pushrods, 8 arms, the flotor)",
                 "48 (6 per linkage)", "38.7 slug", "171.5", "1.51 %",
                 "1 lbf·ft/rad at every joint", "low: 0.001 lbf·ft/rad", "moderate",
                 "head1", "head3"):
        assert text in out, text
    # the repair of eq. (8)'s 0.8663 is reported on stderr, not as a traceback
    assert "aris-design: warning:" in err and "flotor_dcm" in err and "actuator 1" in err
    assert "Traceback" not in err


def test_info_single_linkage_with_options(capsys):
    code, out, _ = run(capsys, "info", str(REPO / "models" / "aris_single.toml"),
                       "--variant", "low", "--reduced-mass")
    assert code == 0
    assert "ARIS single linkage" in out and "3 (1 pushrod, 1 arm, the flotor)" in out
    assert "0.001 lbf·ft/rad at every joint" in out and "(variant 'low')" in out
    assert "zero (reduced-mass model)" in out


def _json(capsys, *argv):
    code, out, err = run(capsys, "info", "--json", *argv)
    assert code == 0, err
    return json.loads(out)


def test_info_json_round_trips(capsys):
    d = _json(capsys)
    assert d["units"]["internal"] == {"length": "ft", "mass": "slug", "force": "lbf",
                                      "time": "s", "angle": "rad"}
    assert d["units"]["file"]["length"] == "ft"
    assert d["n_actuators"] == 8 and d["n_bodies"] == 17 and d["n_coordinates"] == 48
    assert len(d["actuators"]) == 8
    for a in d["actuators"]:
        for key in ("stator_dcm", "flotor_dcm"):
            R = np.array(a[key])
            assert R.shape == (3, 3)
            assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
        for key in ("lower_stinger", "upper_stinger", "pushrod_com", "cross_flexure",
                    "arm_com", "flotor_com", "coil_point", "coil_direction"):
            assert len(a[key]) == 3
        assert len(a["stiffness"]) == 6 and len(a["damping"]) == 6
        assert np.array(a["pushrod"]["inertia"]).shape == (3, 3)
        assert a["force_limit"] is None  # unlimited
    assert d["flotor"]["mass"] == 38.7
    assert np.array(d["flotor"]["inertia"])[2, 2] == 171.5
    assert [h["name"] for h in d["accelerometers"]] == ["head1", "head2", "head3"]
    assert [u["name"] for u in d["umbilicals"]] == ["power", "data", "coolant"]
    assert all(u["stiffness"] == 0.5 and len(u["flotor_point"]) == 3 for u in d["umbilicals"])
    assert d["variants"] == {"low": 0.001, "moderate": 1.0}
    assert d["sha256"] and d["file"] == str(nominal_model_path())
    assert json.loads(json.dumps(d)) == d


def test_info_json_applies_the_options(capsys):
    assert all(a["stiffness"] == [0.001] * 6 for a in _json(capsys, "--variant", "low")
               ["actuators"])
    assert all(a["stiffness"] == [0.5] * 6 for a in _json(capsys, "--stiffness", "0.5")
               ["actuators"])
    per_joint = _json(capsys, "--stiffness", "1,2,3,4,5,6")
    assert per_joint["actuators"][7]["stiffness"] == [1, 2, 3, 4, 5, 6]
    reduced = _json(capsys, "--reduced-mass")
    assert reduced["reduced_mass"] and reduced["linkage_mass"] == 0


def test_bad_model_file_exits_2_naming_file_table_and_key(capsys, tmp_path):
    bad = tmp_path / "bad_model.toml"
    bad.write_text(nominal_model_path().read_text().replace("mass = 38.7", "mass = true", 1))
    code, out, err = run(capsys, "info", str(bad))
    assert code == 2 and out == ""
    assert err.startswith("aris-design: error: ")
    assert "bad_model.toml" in err and "[flotor]" in err and "key 'mass'" in err
    assert "a number, got boolean true" in err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["info", "/nonexistent/model.toml"], "a readable model file"),
        (["info", "--variant", "stiff"], "[variants] key 'stiff'"),
        (["info", "--stiffness", "-1"], "non-negative"),
        (["info", "--stiffness", "1,2"], "1 or 6 values"),
        (["info", "--bogus"], "unrecognized arguments"),
    ],
)
def test_bad_input_exits_2(capsys, argv, expected):
    code, _, err = run(capsys, *argv)
    assert code == 2 and expected in err and "Traceback" not in err


def test_subcommands_are_plugged_in_by_module_name(capsys, monkeypatch):
    """A module with register(subparsers) listed in SUBCOMMANDS becomes a subcommand."""
    fake = types.ModuleType("aris_ctrl.cli._fake_check")

    def register(subparsers):
        p = subparsers.add_parser("fake-check", help="a test subcommand")
        p.add_argument("--fail-with", choices=["check", "synthesis", "model"])
        p.set_defaults(func=run_fake)

    def run_fake(args):
        if args.fail_with == "check":
            return 1
        if args.fail_with == "synthesis":
            raise SynthesisError("gamma 3.2 > 1 (solver status: infeasible)")
        if args.fail_with == "model":
            raise ModelFileError("design.toml", "weights", "wp", "a positive number")
        return None

    fake.register = register
    monkeypatch.setitem(sys.modules, fake.__name__, fake)
    monkeypatch.setattr(cli, "SUBCOMMANDS", [*cli.SUBCOMMANDS, "_fake_check"])
    assert run(capsys, "fake-check")[0] == 0
    assert run(capsys, "fake-check", "--fail-with", "check")[0] == 1
    code, _, err = run(capsys, "fake-check", "--fail-with", "synthesis")
    assert code == 1 and err == "aris-design: error: gamma 3.2 > 1 (solver status: infeasible)\n"
    code, _, err = run(capsys, "fake-check", "--fail-with", "model")
    assert code == 2 and "design.toml: [weights] key 'wp'" in err


def test_installed_console_script():
    script = Path(sys.executable).parent / "aris-design"
    if not script.exists():
        pytest.skip(f"no console script next to {sys.executable}")
    proc = subprocess.run([str(script), "info", "--json"], capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(proc.stdout)["actuators"]) == 8
