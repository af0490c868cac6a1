"""Every argument of every subcommand is checked before the model is built, and no argument
list ends in a traceback.

Property (hypothesis): for any argument list made of a subcommand, its own option strings
and a pool of good and bad values (missing, unreadable, wrong-suffix and uncreatable paths;
nan, inf, negative, huge and non-numeric numbers; unknown names), ``aris-design`` either
reaches its heavy step (the model build, the figures, the design job — replaced here by a
marker) or returns an exit code, and a code of 2 comes with exactly one error line.  Nothing
else may escape.  A table of faults pins the message for each."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aris_ctrl.cli import build_parser, main

REPO = Path(__file__).resolve().parents[1]
DESIGN = str(REPO / "designs" / "hinf_default.toml")
MODEL = str(REPO / "models" / "aris_nominal.toml")
STATOR = str(REPO / "designs" / "examples" / "stator_synthetic.csv")


class Reached(Exception):
    """The command got past its argument checks to the heavy step."""


@pytest.fixture
def heavy_steps_stubbed(monkeypatch, tmp_path):
    """The steps that take seconds to minutes raise :class:`Reached` instead."""
    import aris_ctrl.design.job as job
    import aris_ctrl.design.montecarlo as montecarlo
    import aris_ctrl.mechanics.kinematics as kinematics
    import aris_ctrl.mechanics.plant as plant
    import aris_ctrl.mechanics.plant_cache as plant_cache
    import aris_ctrl.paper as paper

    def reached(*args, **kwargs):
        raise Reached

    for mod, name in ((plant, "build_plant"), (plant, "build_truth"),
                      (plant_cache, "load_or_build"), (paper, "run_figures"),
                      (kinematics, "Kinematics"), (job, "run_design"),
                      (montecarlo, "run_campaign")):
        monkeypatch.setattr(mod, name, reached)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("not a folder")
    (tmp_path / "gains.json").write_text("{not json")
    (tmp_path / "short.csv").write_text("Time (s), X-Axis (ug), Y-Axis (ug), Z-Axis (ug)\n"
                                        + "".join(f"{0.1 * i:.1f}, 1, 2, 3\n"
                                                  for i in range(30)))
    return tmp_path


def _subcommands() -> dict[str, list[str]]:
    """Subcommand → its option strings (argparse's own tables; read, not changed)."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {name: [s for a in p._actions for s in a.option_strings if s not in ("-h",
                                                                              "--help")]
            for name, p in sub.choices.items()}


SUBCOMMANDS = _subcommands()
VALUES = [DESIGN, MODEL, STATOR, "afile", "afile/sub", "afile/x.png", "/proc/aris/out",
          "missing.toml", "missing.csv", "gains.json", "out", "out.mat", "out.npz", "x.txt",
          "v.png", ".", "", "nan", "inf", "-inf", "-1", "0", "1", "2", "1e999", "0.5",
          "1,2", "1,1,1,1,1,1", "low", "moderate", "bogus", "fig1", "fig10", "fd_x=1",
          "x=y", "9", "-", "--", "é"]


def _run(capsys, argv):
    try:
        code = main(argv)
    except Reached:
        return "reached", ""
    err = capsys.readouterr().err
    return code, err


@settings(max_examples=60, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_argument_list_is_checked_or_reaches_the_work(heavy_steps_stubbed, capsys, data):
    name = data.draw(st.sampled_from(sorted(SUBCOMMANDS)), label="subcommand")
    tokens = st.sampled_from(SUBCOMMANDS[name] + VALUES) | st.text(max_size=6)
    argv = [name, *data.draw(st.lists(tokens, max_size=6), label="arguments")]
    code, err = _run(capsys, argv)
    if code == "reached":
        return
    assert code in (0, 1, 2), (argv, code)
    errors = [line for line in err.splitlines() if ": error: " in line]
    if code == 2:
        assert len(errors) == 1 and "Traceback" not in err, (argv, err)


# (arguments, exit code, what the one error line must say)
FAULTS = [
    (["design", DESIGN, "--out", "afile/sub"], "argument --out: afile/sub: cannot be created "
     "(afile is not a folder)"),
    (["design", DESIGN, "--out", "/proc/aris/out"], "argument --out: /proc/aris/out: cannot "
     "create it in /proc"),
    (["design", DESIGN, "--report", "afile/r"], "argument --report: afile/r: cannot be "
     "created"),
    (["design", "missing.toml"], "argument DESIGN.toml: 'missing.toml': no such file"),
    (["design", MODEL + ".bak"], "expected a design file ending in .toml"),
    (["design", "."], "expected a design file ending in .toml"),
    (["validate", DESIGN, "--stator", "missing.csv"], "argument --stator: 'missing.csv': no "
     "such file"),
    (["validate", DESIGN, "--stator", "afile"], "argument --stator: 'afile': expected a "
     "station acceleration record (CSV) ending in .csv"),
    (["robustness", DESIGN, "--stator", "missing.csv"], "argument --stator: 'missing.csv': "
     "no such file"),
    (["robustness", DESIGN, "--stator", "short.csv"], "argument --stator: short.csv: the "
     "record is"),
    (["montecarlo", DESIGN, "--samples", "2", "--stator", "short.csv"], "argument --stator: "
     "short.csv: the record is"),
    (["montecarlo", DESIGN, "--samples", "2", "--stator", "afile"], "argument --stator: "
     "'afile': expected a station acceleration record (CSV) ending in .csv"),
    (["robustness", DESIGN, "--samples", "-1"], "argument --samples: expected an integer "
     "≥ 0"),
    (["robustness", DESIGN, "--gains", "gains.json"], "argument --gains: gains.json: not a "
     "readable gain file"),
    (["robustness", DESIGN, "--out", "afile/r"], "argument --out: afile/r: cannot be "
     "created"),
    (["report", "missing.json", "--out", "r"], "argument NAME.json: 'missing.json': no such"),
    (["report", "gains.json", "--out", "afile/r"], "argument --out: afile/r: cannot be "
     "created"),
    (["paper", "fig10", "--out", "figs"], "unknown figure 'fig10' (did you mean 'fig1'?)"),
    (["paper", "fig1", "--out", "afile/figs"], "argument --out: afile/figs"),
    (["linearize", "--out", "x.txt"], "expected a linear-model file ending in .mat or .npz"),
    (["linearize", "--out", "afile/x.mat"], "argument --out: afile: exists and is not a "
     "folder"),
    (["linearize", "--stiffness", "1,2", "--out", "a.mat"], "argument --stiffness: expected "
     "1 or 6 values"),
    (["pose", "--translate", "0", "nan", "0"], "argument --translate: expected a finite "
     "number ft, got 'nan'"),
    (["pose", "--view", "v.txt"], "argument --view: 'v.txt': expected a PNG file ending in "
     ".png"),
    (["pose", "--actuator", "0"], "argument --actuator: expected an integer ≥ 1, got '0'"),
    (["rattle-space", "--rays", "1", "5"], "argument --rays: expected an integer ≥ 2 and "
     "≤ 1000, got '1'"),
    (["rattle-space", "--plot", "afile/p.png"], "argument --plot: afile: exists and is not a "
     "folder"),
    (["info", "--stiffness", "-1"], "argument --stiffness: expected finite, non-negative"),
    (["info", "--variant", "nope"], "[variants] key 'nope': a defined variant"),
    (["info", "--model", "missing.toml"], "missing.toml"),
    (["design", DESIGN, "--bogus"], "unrecognized arguments: --bogus"),
]


@pytest.mark.parametrize(("argv", "words"), FAULTS, ids=[" ".join(a[:2]).replace(str(REPO),
                                                                                   "")
                                                         for a, _ in FAULTS])
def test_each_fault_exits_2_with_one_line_naming_it(heavy_steps_stubbed, capsys, argv, words):
    code, err = _run(capsys, argv)
    lines = [line for line in err.splitlines() if ": error: " in line]
    print(f"aris-design {' '.join(argv).replace(str(REPO) + '/', '')}\n    -> {code}: "
          f"{lines[0] if lines else err!r}")
    assert code == 2 and len(lines) == 1 and words in lines[0], err
    assert not (heavy_steps_stubbed / "out").exists()  # nothing written


def test_good_arguments_reach_the_work(heavy_steps_stubbed, capsys):
    for argv in (["design", DESIGN, "--out", "out"], ["validate", DESIGN, "--stator", STATOR],
                 ["robustness", DESIGN, "--stator", STATOR, "--out", "rob"],
                 ["montecarlo", DESIGN, "--samples", "2", "--stator", STATOR],
                 ["paper", "fig1", "--out", "figs"], ["linearize", "--out", "a.npz"],
                 ["pose", "--translate", "0.01", "0", "0"], ["rattle-space"]):
        assert _run(capsys, argv)[0] == "reached", argv
