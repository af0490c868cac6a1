"""One home per convention: the method registry, renamed spellings, the shared writers."""

from __future__ import annotations

import inspect
import json

import numpy as np
import pytest

from aris_ctrl.cli import main
from aris_ctrl.conventions import TRANSMISSION_LIMIT, renamed_keywords
from aris_ctrl.design import synthesis as syn
from aris_ctrl.design.methods import REGISTRY, SYNTHESIS_KEYS, method_options
from aris_ctrl.design.spec import designs_dir, load_design
from aris_ctrl.errors import DesignFileError
from aris_ctrl.files import atomic_files, atomic_path, jsonable


def test_registry_defaults_are_the_functions_defaults():
    """Every registered option is a keyword of its synthesis function, with that default."""
    assert set(syn.METHODS) == set(REGISTRY)
    for name, method in REGISTRY.items():
        params = inspect.signature(syn.METHODS[name]).parameters
        for opt in method.options:
            assert opt.name in params, (name, opt.name)
            assert params[opt.name].default == opt.default, (name, opt.name)


def _design_with(tmp_path, extra: str, method: str | None = None, drop=()):
    """hinf_default.toml with the ``key = value`` lines of ``extra`` in its [synthesis]
    (replacing the file's own lines for those keys) and the keys ``drop`` left out."""
    text = (designs_dir() / "hinf_default.toml").read_text()
    if method:
        text = text.replace('method = "hinf"', f'method = "{method}"', 1)
    gone = {ln.split("=")[0].strip() for ln in extra.splitlines() if "=" in ln} | set(drop)
    text = "".join(ln for ln in text.splitlines(keepends=True)
                   if ln.split("=")[0].strip() not in gone)
    text = text.replace("[synthesis]\n", f"[synthesis]\n{extra}\n", 1)
    text = text.replace('model = "../models/', f'model = "{designs_dir().parent}/models/', 1)
    f = tmp_path / "d.toml"
    f.write_text(text)
    return f


def test_an_option_of_another_method_is_an_error_naming_file_and_key(tmp_path):
    f = _design_with(tmp_path, "time_limit = 60.0")  # an LMI option; the design is hinf
    with pytest.raises(DesignFileError) as e:
        load_design(f)
    assert e.value.path == str(f) and e.value.table == "synthesis"
    assert e.value.key == "time_limit" and "hinf_lmi" in str(e.value)


def test_method_options_rejects_an_unknown_key_and_keeps_the_methods_own(tmp_path):
    spec = load_design(designs_dir() / "hinf_default.toml")
    assert method_options("hinf", spec.synthesis) == {
        "suboptimality": 1.02, "loop_shaping": True, "acceleration_gain": 11.6,
        "acceleration_gain_rotation": 11.6, "acceleration_rolloff_hz": 4.0,
        "acceleration_zeros_hz": (0.1, 31.0, 150.0), "acceleration_poles_hz": (0.7, 3.6, 3.6),
        "acceleration_zeros_hz_rotation": (0.1, 31.0, 150.0),
        "acceleration_poles_hz_rotation": (0.7, 3.6, 3.6), "velocity_gain": 2.5,
        "velocity_gain_rotation": 2.7, "position_gain": 0.09, "position_gain_rotation": 0.085,
        "blend_hz": 0.005}
    assert method_options("lqg", spec.synthesis) == {}
    with pytest.raises(DesignFileError, match="colour"):
        method_options("hinf", {**spec.synthesis, "colour": 1}, "x.toml")
    assert set(spec.synthesis) <= set(SYNTHESIS_KEYS)


def test_renamed_keywords_warn_and_pass_through():
    @renamed_keywords(k="stiffness")
    def f(*, stiffness=None):
        return stiffness

    with pytest.warns(DeprecationWarning, match="k= is deprecated"):
        assert f(k=2.0) == 2.0
    assert f(stiffness=3.0) == 3.0
    with pytest.raises(TypeError):
        f(k=1.0, stiffness=2.0)


def test_positional_model_still_works_with_a_deprecation_message(capsys):
    from aris_ctrl.model.reader import nominal_model_path

    assert main(["info", "--json", "--model", str(nominal_model_path())]) == 0
    new = json.loads(capsys.readouterr().out)
    assert main(["info", "--json", str(nominal_model_path())]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out) == new
    assert "deprecated: use --model" in captured.err


def test_rattle_space_old_threshold_spelling(capsys):
    assert main(["rattle-space", "--json", "--rays", "3", "4", "--threshold",
                 repr(TRANSMISSION_LIMIT)]) == 0
    old = json.loads(capsys.readouterr().out)
    assert main(["rattle-space", "--json", "--rays", "3", "4"]) == 0
    assert json.loads(capsys.readouterr().out) == old
    assert old["threshold"] == TRANSMISSION_LIMIT


def test_atomic_writers_leave_nothing_on_failure(tmp_path):
    target = tmp_path / "a.txt"
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    targets = [tmp_path / "x.npz", tmp_path / "x.json"]
    with pytest.raises(RuntimeError), atomic_files(targets) as (a, b):
        a.write_text("1")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    with atomic_path(target) as tmp:
        tmp.write_text("whole")
    assert target.read_text() == "whole" and list(tmp_path.iterdir()) == [target]
    with pytest.raises(FileExistsError), atomic_path(target, overwrite=False) as tmp:
        tmp.write_text("again")
    assert target.read_text() == "whole"


def test_jsonable_numpy_and_non_finite():
    v = jsonable({1: np.array([1.0, np.inf]), "n": np.int64(3), "b": np.bool_(True),
                  "t": (np.float32(0.5),)})
    assert v == {"1": [1.0, None], "n": 3, "b": True, "t": [0.5]}
    json.dumps(v, allow_nan=False)


@pytest.mark.parametrize("extra, key, expect", [
    ("acceleration_zeros_hz_rotation = [0.1, 1.0, 30.0, 150.0]",
     "acceleration_zeros_hz_rotation", "at most as many zeros"),  # 4 zeros, 3 poles: improper
    ("acceleration_poles_hz = [3.6, -1.0]", "acceleration_poles_hz", "positive frequencies"),
    ("acceleration_poles_hz = 3.6", "acceleration_poles_hz", "a list of positive"),
    ("acceleration_zeros_hz = [true]", "acceleration_zeros_hz", "positive frequencies"),
])
def test_a_bad_acceleration_filter_is_an_error_naming_file_and_key(tmp_path, extra, key,
                                                                   expect):
    f = _design_with(tmp_path, extra)
    with pytest.raises(DesignFileError, match=expect) as e:
        load_design(f)
    assert e.value.path == str(f) and e.value.table == "synthesis" and e.value.key == key


def test_the_acceleration_filter_reaches_the_controller(tmp_path):
    """Poles and zeros read from the file are what the synthesis gets (as tuples)."""
    f = _design_with(tmp_path, "acceleration_poles_hz_rotation = [0.8, 3, 3.5]\n"
                               "acceleration_zeros_hz_rotation = [0.2, 25, 120]",
                     drop=("acceleration_poles_hz", "acceleration_zeros_hz"))
    opts = method_options("hinf", load_design(f).synthesis)
    assert opts["acceleration_poles_hz_rotation"] == (0.8, 3.0, 3.5)
    assert opts["acceleration_zeros_hz_rotation"] == (0.2, 25.0, 120.0)
    assert "acceleration_poles_hz" not in opts  # absent keys keep the function's default
