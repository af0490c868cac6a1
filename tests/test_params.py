"""Model-file loading: every fault gets one exception type naming file, table and key.

Faulty files are the nominal model's text with one edit, written to ``tmp_path``.  No CasADi.
"""

from __future__ import annotations

import math
import tomllib
import warnings

import numpy as np
import pytest

from aris_ctrl.conventions import INTERNAL_UNITS, JOINT_NAMES
from aris_ctrl.errors import ModelFileError, ModelFileWarning
from aris_ctrl.model.data import Model
from aris_ctrl.model.reader import load_model, nominal_model_path

NOMINAL = nominal_model_path().read_text()

FT = 0.3048  # m
SLUG = 14.593902937206364  # kg
LBF = 4.4482216152605  # N


def edit(text: str, old: str, new: str, *, after: str | None = None) -> str:
    """Replace the first ``old`` (after the first ``after``, if given) by ``new``."""
    start = 0
    if after is not None:
        assert after in text, after
        start = text.index(after)
    i = text.find(old, start)
    assert i >= 0, f"{old!r} not in the nominal file"
    return text[:i] + new + text[i + len(old):]


def write(tmp_path, text: str, name: str = "faulty_model.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def load_quietly(path, **kw) -> Model:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelFileWarning)
        return load_model(path, **kw)


ACT1 = 'name = "1"'
ACT3 = 'name = "3"'


def _act3_lower_stinger(shift: float = 0.0) -> str:
    """Actuator 3's lower_stinger line of the nominal file, its x shifted by ``shift`` ft."""
    block = NOMINAL[NOMINAL.index(ACT3):]
    line = next(ln for ln in block.splitlines() if ln.startswith("lower_stinger = ["))
    xyz = [float(v) for v in line.split("[", 1)[1].rstrip("]").split(",")]
    xyz[0] += shift
    return line if shift == 0 else f"lower_stinger = [{xyz[0]!r}, {xyz[1]!r}, {xyz[2]!r}]"
S_DCM_1 = "stator_dcm = [[0.0, -0.7071, 0.7071], [0.0, 0.7071, 0.7071], [-1.0, 0.0, 0.0]]"
F_DCM_1 = "flotor_dcm = [[0.0, 0.0, 1.0], [0.86603, -0.5, 0.0], [0.5, 0.8663, 0.0]]"
LOWER_1 = "lower_stinger = [-1.4940000000000004, -0.7643824304626581, -3.4117902192250904]"
FLOTOR_INERTIA = "inertia = [66.8, 166.8, 171.5, -0.03, 0.02, 1.17]"

# (id, (old, new, after) edit or a callable text → text, load kwargs, table, key, expected)
FAULTS = [
    ("missing-key", ("mass = 38.7\n", "", "[flotor]"), {}, "flotor", "mass", "missing"),
    ("missing-unit", ('angle = "rad"\n', "", "[units]"), {}, "units", "angle", "missing"),
    ("unknown-key", ("mass = 38.7", 'mass = 38.7\ncolour = "white"', "[flotor]"), {},
     "flotor", "colour", "unknown key"),
    ("unknown-actuator-key", (LOWER_1, LOWER_1 + "\nlower_stingr = [0, 0, 0]", None), {},
     "actuator.1", "lower_stingr", "unknown key"),
    ("string-for-number", ("pushrod_mass = 0.0673", 'pushrod_mass = "0.0673"', None), {},
     "linkage", "pushrod_mass", "a number, got string"),
    ("boolean-for-number", ("mass = 38.7", "mass = true", "[flotor]"), {},
     "flotor", "mass", "a number, got boolean"),
    ("boolean-in-array", ("coil_direction = [-1.0, 0.0, 0.0]", "coil_direction = [true, 0, 0]",
                          ACT1), {}, "actuator.1", "coil_direction", "boolean"),
    ("string-in-array", ("upper_stinger = [0.0, 1.375, 0.0]",
                         'upper_stinger = [0.0, "1.375", 0.0]', None), {},
     "linkage", "upper_stinger", "string"),
    ("wrong-shape-vector", (LOWER_1, "lower_stinger = [-1.494, -0.764382430463]", None), {},
     "actuator.1", "lower_stinger", "shape (2,)"),
    ("wrong-shape-dcm", (S_DCM_1, "stator_dcm = [[0.0, -0.7071, 0.7071], [0.0, 0.7071, 0.7071]]",
                         None), {}, "actuator.1", "stator_dcm", "3 × 3"),
    ("wrong-shape-inertia", (FLOTOR_INERTIA, "inertia = [66.8, 166.8, 171.5]", None), {},
     "flotor", "inertia", "6 numbers"),
    ("infinite-number", ("mass = 38.7", "mass = inf", "[flotor]"), {},
     "flotor", "mass", "finite"),
    ("nan-in-array", ("arm_com = [0.2375, 0.07917, 0.0]", "arm_com = [nan, 0.07917, 0.0]", None),
     {}, "linkage", "arm_com", "finite"),
    ("negative-flotor-mass", ("mass = 38.7", "mass = -38.7", "[flotor]"), {},
     "flotor", "mass", "positive"),
    ("negative-link-mass", ("arm_mass = 0.00673", "arm_mass = -0.00673", None), {},
     "linkage", "arm_mass", "non-negative"),
    ("unknown-unit", ('length = "ft"', 'length = "furlong"', "[units]"), {},
     "units", "length", "one of ft, in, m, mm"),
    ("inertia-not-positive-definite", (FLOTOR_INERTIA, "inertia = [66.8, -166.8, 171.5, 0, 0, 0]",
                                       None), {}, "flotor", "inertia", "positive-definite"),
    ("inertia-asymmetric", ("arm_inertia = [7e-05, 7e-05, 7e-05, 0.0, 0.0, 0.0]",
                            "arm_inertia = [[7e-05, 1e-6, 0], [0, 7e-05, 0], [0, 0, 7e-05]]",
                            None), {}, "linkage", "arm_inertia", "symmetric"),
    # The reference's eq. (64) as printed: 66.8 + 71.5 < 166.8.
    ("inertia-triangle-literal-71.5", (FLOTOR_INERTIA,
                                       "inertia = [66.8, 166.8, 71.5, -0.03, 0.02, 1.17]", None),
     {}, "flotor", "inertia", "triangle inequality"),
    ("dcm-far-from-rotation", (S_DCM_1, S_DCM_1.replace("[0.0, 0.7071, 0.7071]",
                                                        "[0.0, 0.75, 0.7071]"), None), {},
     "actuator.1", "stator_dcm", "orthonormal"),
    ("dcm-improper", (S_DCM_1, S_DCM_1.replace("[-1.0, 0.0, 0.0]", "[1.0, 0.0, 0.0]"), None), {},
     "actuator.1", "stator_dcm", "det +1"),
    ("coil-direction-not-unit", ("coil_direction = [-1.0, 0.0, 0.0]",
                                 "coil_direction = [-1.01, 0.0, 0.0]", ACT1), {},
     "actuator.1", "coil_direction", "unit vector"),
    ("upper-stinger-off-axis", ("upper_stinger = [0.0, 1.375, 0.0]",
                                "upper_stinger = [0.1, 1.375, 0.0]", None), {},
     "linkage", "upper_stinger", "P_i2 axis"),
    ("upper-stinger-negative", (LOWER_1, LOWER_1 + "\nupper_stinger = [0, -1.375, 0]", None), {},
     "actuator.1", "upper_stinger", "L > 0"),
    ("chain-not-closed", (_act3_lower_stinger(), _act3_lower_stinger(0.01), ACT3), {},
     "actuator.3", "lower_stinger", "closes at home"),
    ("unknown-variant", None, {"variant": "stiff"}, "variants", "stiff", "a defined variant"),
    ("negative-variant", ("stiffness = 0.001", "stiffness = -0.001", "[variants.low]"), {},
     "variants.low", "stiffness", "non-negative"),
    ("joint-stiffness-string", ("stiffness = 1.0", 'stiffness = "stiff"', "[joints]"), {},
     "joints", "stiffness", "a number or an array of 6"),
    ("joint-stiffness-shape", ("stiffness = 1.0", "stiffness = [1, 1, 1]", "[joints]"), {},
     "joints", "stiffness", "shape (3,)"),
    ("duplicate-actuator-name", ('name = "2"', 'name = "1"', None), {},
     "actuator.2", "name", "unique"),
    ("invalid-toml", ("mass = 38.7", "mass = 38.7.1", "[flotor]"), {},
     "flotor", "mass", "valid TOML"),
    ("invalid-toml-unclosed-array", ("cross_flexure = [-0.25, 0.0, 0.0]",
                                     "cross_flexure = [-0.25, 0.0, 0.0", None), {},
     "linkage", "cross_flexure", "valid TOML"),
]


@pytest.mark.parametrize(
    ("change", "kwargs", "table", "key", "expected"),
    [f[1:] for f in FAULTS],
    ids=[f[0] for f in FAULTS],
)
def test_fault_is_reported_with_file_table_and_key(tmp_path, change, kwargs, table, key,
                                                   expected):
    text = NOMINAL if change is None else edit(NOMINAL, change[0], change[1], after=change[2])
    path = write(tmp_path, text)
    with pytest.raises(ModelFileError) as info:
        load_quietly(path, **kwargs)
    msg = str(info.value)
    assert path.name in msg
    assert f"[{table}]" in msg
    assert f"key '{key}'" in msg
    assert expected in msg
    assert (info.value.table, info.value.key) == (table, key)


def test_there_are_at_least_14_distinct_faults():
    assert len({f[0] for f in FAULTS}) == len(FAULTS) >= 14


def test_literal_reference_inertia_message_explains_the_violation(tmp_path):
    path = write(tmp_path, edit(NOMINAL, FLOTOR_INERTIA,
                                "inertia = [66.8, 166.8, 71.5, 0, 0, 0]"))
    with pytest.raises(ModelFileError, match=r"66\.8 \+ 71\.5 = 138\.3 < 166\.8"):
        load_quietly(path)


def test_unknown_top_level_table(tmp_path):
    path = write(tmp_path, NOMINAL + "\n[extras]\nx = 1\n")
    with pytest.raises(ModelFileError, match=r"top level key 'extras': unknown table"):
        load_quietly(path)


def test_unreadable_file(tmp_path):
    missing = tmp_path / "no_such_model.toml"
    with pytest.raises(ModelFileError, match=r"no_such_model\.toml: .*a readable model file"):
        load_model(missing)
    with pytest.raises(ModelFileError, match="a readable model file"):
        load_model(tmp_path)  # a directory


def test_not_utf8(tmp_path):
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe[model]\n")
    with pytest.raises(ModelFileError, match=r"binary\.toml: .*UTF-8"):
        load_model(path)


# --------------------------------------------------------------------------- the nominal


def test_nominal_model_loads_with_the_reference_dimensions():
    m = load_quietly(None)
    assert m.n_actuators == 8 and m.n_bodies == 17 and m.n_coordinates == 48
    assert m.units == INTERNAL_UNITS
    assert m.flotor.mass == 38.7
    lk = m.linkages[0]
    assert lk.pushrod_length == 1.375 and lk.arm_length == 0.25
    assert np.allclose(np.linalg.eigvalsh(m.flotor.inertia).sum(), 66.8 + 166.8 + 171.5)
    assert [lk.name for lk in m.linkages] == [str(i) for i in range(1, 9)]
    assert np.all(m.linkages[4].stiffness == 1.0) and np.all(m.linkages[4].damping == 0.0)
    # 16 link bodies are 1.5 % of the total mass (reference §8)
    assert m.linkage_mass() / m.total_mass() == pytest.approx(0.0151, abs=1e-4)
    assert len(m.sha256) == 64 and len(m.accelerometers) == 3


def test_every_chain_gives_the_same_home_pose():
    m = load_quietly(None)
    p0, R0 = m.home_pose()
    assert np.linalg.norm(p0) < 1e-9  # S's origin is the flotor mass centre at home
    assert np.allclose(R0 @ R0.T, np.eye(3), atol=1e-12)
    from aris_ctrl.model.data import home_through

    for lk in m.linkages:
        p, R = home_through(lk)
        assert np.linalg.norm(p - p0) < 1e-9 and np.abs(R - R0).max() < 1e-9
        assert lk.upper_stinger[0] == 0 and lk.upper_stinger[2] == 0


def test_eq8_dcm_is_repaired_with_a_warning_naming_actuator_and_key():
    with pytest.warns(ModelFileWarning) as record:
        m = load_model()
    messages = [str(w.message) for w in record]
    flotor = [s for s in messages if "'flotor_dcm'" in s]
    assert len(flotor) == 1 and "actuator 1" in flotor[0] and "[actuator.1]" in flotor[0]
    assert all("actuator 1" in s for s in messages)  # actuators 2-8 are exact
    F = m.linkages[0].flotor_dcm
    printed = np.array([[0, 0, 1], [0.86603, -0.5, 0], [0.5, 0.8663, 0]])
    assert np.allclose(F @ F.T, np.eye(3), atol=1e-14) and np.linalg.det(F) == pytest.approx(1)
    assert np.abs(F - printed).max() < 1e-3
    assert np.abs(F - printed).max() > 1e-5  # it was changed: 0.8663 → ≈ 0.86603
    # the warning points at the caller, not at params.py
    assert record[0].filename == __file__


def _nearest_rotation_text(line: str) -> str:
    key, value = line.split(" = ")
    U, _, Vt = np.linalg.svd(np.array(tomllib.loads(f"x = {value}")["x"], float))
    return f"{key} = {_toml_value((U @ Vt).tolist())}"


def test_exact_dcms_load_without_warnings(tmp_path):
    # actuators 2-8 were generated from the nearest rotations of eq. (7) and (8): writing
    # those for actuator 1 gives a file that needs no repair (and still closes)
    text = edit(NOMINAL, S_DCM_1, _nearest_rotation_text(S_DCM_1))
    text = edit(text, F_DCM_1, _nearest_rotation_text(F_DCM_1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = load_model(write(tmp_path, text))
    assert m.n_actuators == 8


def test_exact_but_inconsistent_dcm_breaks_closure(tmp_path):
    # eq. (8) with the exact 0.866025… is a rotation, but not the one actuators 2-8 copy
    c = "0.866025403784439"
    exact = f"flotor_dcm = [[0.0, 0.0, 1], [{c}, -0.5, 0.0], [0.5, {c}, 0.0]]"
    text = edit(NOMINAL, F_DCM_1, exact)
    with pytest.raises(ModelFileError, match=r"\[actuator\.2\] key 'flotor_dcm': a linkage "
                                             r"that closes at home"):
        load_quietly(write(tmp_path, text))


def test_model_is_immutable():
    m = load_quietly(None)
    with pytest.raises(ValueError):
        m.linkages[0].stator_dcm[0, 0] = 1.0
    with pytest.raises(AttributeError):
        m.flotor = None


# --------------------------------------------------------------------------- variants


def test_stiffness_variants():
    low = load_quietly(None, variant="low")
    assert low.variant == "low"
    assert all(np.all(lk.stiffness == 0.001) for lk in low.linkages)
    half = load_quietly(None, stiffness=0.5)
    assert all(np.all(lk.stiffness == 0.5) for lk in half.linkages) and half.variant is None
    moderate = low.with_stiffness("moderate")
    assert moderate.variant == "moderate"
    assert all(np.all(lk.stiffness == 1.0) for lk in moderate.linkages)
    per_joint = [1, 2, 3, 4, 5, 6]
    pj = low.with_stiffness(per_joint, damping=0.01)
    assert all(np.array_equal(lk.stiffness, per_joint) for lk in pj.linkages)
    assert all(np.all(lk.damping == 0.01) for lk in pj.linkages)
    assert len(JOINT_NAMES) == 6
    # the original is untouched
    assert all(np.all(lk.stiffness == 0.001) for lk in low.linkages)


def test_bad_stiffness_overrides():
    m = load_quietly(None)
    for bad in (-1.0, math.nan, [1, 2, 3], "0.5x"):
        with pytest.raises((ValueError, ModelFileError)):
            m.with_stiffness(bad)
    with pytest.raises(ModelFileError, match=r"\[variants\] key 'stiff': a defined variant "
                                             r"\(low, moderate\)"):
        m.with_stiffness("stiff")


def test_per_joint_values_in_the_file(tmp_path):
    text = edit(NOMINAL, "stiffness = 0.001", "stiffness = [0.001, 0.002, 0, 0, 0, 0.006]",
                after="[variants.low]")
    text = edit(text, LOWER_1, LOWER_1 + "\ndamping = [0, 0, 0, 0.1, 0.1, 0.1]")
    m = load_quietly(write(tmp_path, text), variant="low")
    assert np.array_equal(m.linkages[3].stiffness, [0.001, 0.002, 0, 0, 0, 0.006])
    assert np.array_equal(m.linkages[0].damping, [0, 0, 0, 0.1, 0.1, 0.1])
    assert np.all(m.linkages[1].damping == 0)


def test_reduced_mass():
    m = load_quietly(None, reduced_mass=True)
    assert m.is_reduced_mass() and m.total_mass() == m.flotor.mass
    assert not load_quietly(None).is_reduced_mass()


# --------------------------------------------------------------------------- units


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(v)


def _toml_dump(doc: dict) -> str:
    """A TOML writer for the model-file structure (tables, sub-tables, arrays of tables)."""
    out = []

    def table(name, tab):
        scalars = {k: v for k, v in tab.items() if not isinstance(v, dict)}
        out.append(f"[{name}]")
        out.extend(f"{k} = {_toml_value(v)}" for k, v in scalars.items())
        for k, v in tab.items():
            if isinstance(v, dict):
                table(f"{name}.{k}", v)

    for name, tab in doc.items():
        if isinstance(tab, list):
            for t in tab:
                out.append(f"[[{name}]]")
                out.extend(f"{k} = {_toml_value(v)}" for k, v in t.items())
        else:
            table(name, tab)
    return "\n".join(out) + "\n"


def _scale(v, f):
    return [_scale(x, f) for x in v] if isinstance(v, list) else v * f


def _nominal_in_si() -> str:
    """The nominal file's numbers converted to m, kg, N (its DCMs and unit vectors as they are)."""
    doc = tomllib.loads(NOMINAL)
    doc["units"] = {"length": "m", "mass": "kg", "force": "N", "time": "s", "angle": "rad"}
    inertia, torsion = SLUG * FT**2, LBF * FT
    doc["flotor"]["mass"] *= SLUG
    doc["flotor"]["inertia"] = _scale(doc["flotor"]["inertia"], inertia)
    doc["stator"]["inertia"] = _scale(doc["stator"]["inertia"], inertia)
    doc["joints"] = {k: v * torsion for k, v in doc["joints"].items()}
    for v in doc["variants"].values():
        v["stiffness"] *= torsion
    lk = doc["linkage"]
    for k in ("upper_stinger", "pushrod_com", "cross_flexure", "arm_com", "flotor_com",
              "coil_point"):
        lk[k] = _scale(lk[k], FT)
    for k in ("pushrod_mass", "arm_mass"):
        lk[k] *= SLUG
    for k in ("pushrod_inertia", "arm_inertia"):
        lk[k] = _scale(lk[k], inertia)
    for a in doc["actuator"]:
        a["lower_stinger"] = _scale(a["lower_stinger"], FT)
    for a in doc["accelerometer"]:
        a["position"] = _scale(a["position"], FT)
        a["noise"] *= FT
    return _toml_dump(doc)


def _assert_same_numbers(a: Model, b: Model):
    def close(x, y):
        np.testing.assert_allclose(np.asarray(x, float), np.asarray(y, float),
                                   rtol=1e-12, atol=1e-12)

    close(a.flotor.mass, b.flotor.mass)
    close(a.flotor.inertia, b.flotor.inertia)
    close(a.stator.inertia, b.stator.inertia)
    assert a.variants.keys() == b.variants.keys()
    for k in a.variants:
        close(a.variants[k], b.variants[k])
    for la, lb in zip(a.linkages, b.linkages, strict=True):
        for f in ("stator_dcm", "flotor_dcm", "lower_stinger", "upper_stinger", "pushrod_com",
                  "cross_flexure", "arm_com", "flotor_com", "coil_point", "coil_direction",
                  "stiffness", "damping"):
            close(getattr(la, f), getattr(lb, f))
        for body in ("pushrod", "arm"):
            close(getattr(la, body).mass, getattr(lb, body).mass)
            close(getattr(la, body).inertia, getattr(lb, body).inertia)
    for xa, xb in zip(a.accelerometers, b.accelerometers, strict=True):
        close(xa.position, xb.position)
        close(xa.noise, xb.noise)


def test_si_file_loads_to_the_same_internal_numbers(tmp_path):
    si_path = write(tmp_path, _nominal_in_si(), "aris_si.toml")
    si = load_quietly(si_path)
    nominal = load_quietly(None)
    assert si.units["length"] == "m" and si.units["mass"] == "kg" and si.units["force"] == "N"
    assert si.flotor.mass == pytest.approx(38.7, rel=1e-14)
    _assert_same_numbers(si, nominal)
    low_si, low = load_quietly(si_path, variant="low"), load_quietly(None, variant="low")
    np.testing.assert_allclose(low_si.linkages[0].stiffness, low.linkages[0].stiffness,
                               rtol=1e-12)


def test_the_dump_round_trips_in_internal_units(tmp_path):
    # the test's own TOML writer reproduces the nominal numbers exactly
    m = load_quietly(write(tmp_path, _toml_dump(tomllib.loads(NOMINAL)), "rt.toml"))
    _assert_same_numbers(m, load_quietly(None))


def test_stiffness_per_degree_and_lengths_in_inches(tmp_path):
    text = edit(NOMINAL, 'angle = "rad"', 'angle = "deg"')
    text = edit(text, "stiffness = 1.0", f"stiffness = {math.pi / 180!r}", after="[joints]")
    m = load_quietly(write(tmp_path, text))
    np.testing.assert_allclose(m.linkages[0].stiffness, 1.0, rtol=1e-14)
    # every length scaled alike: the chains still close, the numbers are 1/12
    text = edit(NOMINAL, 'length = "ft"', 'length = "in"')
    m_in = load_quietly(write(tmp_path, text, "inches.toml"))
    assert m_in.linkages[0].pushrod_length == pytest.approx(1.375 / 12, rel=1e-14)
    assert m_in.accelerometers[0].noise == pytest.approx(3.2e-5 / 12, rel=1e-14)
