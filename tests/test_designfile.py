"""Design files: the shipped ones load; every error names the file, the table and the key."""

from __future__ import annotations

import pytest

from aris_ctrl.design.spec import METHODS, designs_dir, load_design
from aris_ctrl.errors import DesignFileError

MINIMAL = """
[design]
method = "hinf"
sample_rate_hz = 1000.0
"""


@pytest.mark.parametrize("name, hf_gain, effort_corner_hz", [("lqr_default", 100.0, 3.0),
                                                             ("hinf_default", 1000.0, 8.0)])
def test_shipped_designs_load(name, hf_gain, effort_corner_hz):
    spec = load_design(designs_dir() / f"{name}.toml")
    assert spec.name == name and spec.method in METHODS
    assert spec.stiffness == "low" and spec.umbilicals
    assert spec.sample_time == pytest.approx(1e-3)
    assert spec.model is not None and spec.model.is_file()
    assert len(spec.sha256) == 64
    w = spec.weights
    assert w.accel_hf_gain == hf_gain and w.effort_corner_hz == effort_corner_hz


def test_defaults(tmp_path):
    f = tmp_path / "d.toml"
    f.write_text(MINIMAL)
    spec = load_design(f)
    assert spec.name == "d" and spec.model is None and spec.stiffness is None
    assert spec.discretization == "tustin" and spec.validation.enabled


@pytest.mark.parametrize("text, table, key", [
    (MINIMAL + "[bogus]\n", None, "bogus"),
    (MINIMAL + "[actuators]\ncolour = 1\n", "actuators", "colour"),
    (MINIMAL + "[actuators]\nforce_limit = -2\n", "actuators", "force_limit"),
    (MINIMAL + "[actuators]\nbandwidth_hz = 'fast'\n", "actuators", "bandwidth_hz"),
    (MINIMAL + "[weights.acceleration]\norder = 1.5\n", "weights.acceleration", "order"),
    (MINIMAL + "[weights.acceleration]\ndc_gain = 2000.0\n", "weights.acceleration",
     "dc_gain"),
    (MINIMAL + "[weights.effort]\nweight = true\n", "weights.effort", "weight"),
    (MINIMAL + "[validation]\nfrequencies_hz = [1.0, -2.0]\n", "validation",
     "frequencies_hz"),
    (MINIMAL + "[synthesis]\nsuboptimality = 0.5\n", "synthesis", "suboptimality"),
    (MINIMAL.replace('"hinf"', '"magic"'), "design", "method"),
    (MINIMAL.replace("sample_rate_hz = 1000.0", ""), "design", "sample_rate_hz"),
    (MINIMAL + 'model = "nowhere.toml"\n', "design", "model"),
    ("[actuators]\nforce_limit = 1.0\n", None, "design"),
])
def test_errors_name_file_table_key(tmp_path, text, table, key):
    f = tmp_path / "bad.toml"
    # keys after [design] must stay in [design]: put the extra line right after its header
    if text.startswith(MINIMAL) and text.endswith('model = "nowhere.toml"\n'):
        text = MINIMAL.replace("[design]\n", '[design]\nmodel = "nowhere.toml"\n')
    f.write_text(text)
    with pytest.raises(DesignFileError) as e:
        load_design(f)
    err = e.value
    assert err.path == str(f) and err.key == key and err.table == table
    assert str(f) in str(err) and key in str(err)


def test_unreadable_and_bad_toml(tmp_path):
    with pytest.raises(DesignFileError, match="readable"):
        load_design(tmp_path / "missing.toml")
    f = tmp_path / "x.toml"
    f.write_text("[design\n")
    with pytest.raises(DesignFileError, match="valid TOML"):
        load_design(f)


def test_unknown_stiffness_variant_names_the_design_key(tmp_path):
    """A variant the model file does not define is the design file's error (its [design]
    stiffness key), not the model file's [variants] table (found by the property test)."""
    from aris_ctrl.design.spec import design_model

    f = tmp_path / "d.toml"
    f.write_text(MINIMAL + 'stiffness = "l0ow"\n')
    with pytest.raises(DesignFileError) as exc:
        design_model(load_design(f))
    msg = str(exc.value)
    assert str(f) in msg and "[design]" in msg and "stiffness" in msg and "low" in msg
