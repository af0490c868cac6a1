"""The uncertainty model: the design file's [uncertainty] table, the parameter box, its
samples and corners, and the perturbed model."""

from __future__ import annotations

import numpy as np
import pytest

from aris_ctrl.design.spec import designs_dir, load_design
from aris_ctrl.design.uncertainty import UncertaintySet, perturb
from aris_ctrl.errors import DesignFileError

MINIMAL = """
[design]
method = "hinf"
sample_rate_hz = 1000.0
"""


@pytest.fixture(scope="module")
def hinf_spec():
    return load_design(designs_dir() / "hinf_default.toml")


@pytest.fixture(scope="module")
def uset(hinf_spec, low_model):
    return UncertaintySet.from_spec(hinf_spec, low_model)


def test_defaults_are_the_documented_ranges(tmp_path, low_model):
    f = tmp_path / "d.toml"
    f.write_text(MINIMAL)
    u = load_design(f).uncertainty
    assert u.ranges["payload_mass"] == (0.7, 1.0, 1.3)
    assert u.ranges["umbilical_stiffness"] == (0.5, 1.0, 2.0)
    assert u.ranges["coil_force_constant"] == (0.9, 1.0, 1.1)
    assert u.ranges["coil_bandwidth"] == (0.8, 1.0, 1.2)
    assert u.ranges["delay_samples"] == (0.0, 0.0, 2.0)
    assert u.ranges["accelerometer_scale"] == (0.98, 1.0, 1.02)
    assert (u.pose_translation, u.pose_rotation) == (0.02, 0.01)
    s = UncertaintySet.from_spec(u, low_model)
    # 2 payload + 3 umbilicals × (k, c) + coil k_F, bandwidth + delay + accelerometer + 6 pose
    assert len(s) == 2 + 2 * len(low_model.umbilicals) + 4 + 6 == 18
    nom = s.as_dict(s.nominal())
    assert nom["payload_mass"] == 1.0 and nom["delay_samples"] == 0.0 and nom["pose_x"] == 0.0
    assert s.parameters[s.index("pose_pitch")].high == 0.01
    assert s.parameters[s.index("pose_y")].unit == "ft"


def test_table_is_parsed(tmp_path, low_model):
    f = tmp_path / "d.toml"
    f.write_text(MINIMAL + """
[uncertainty]
payload_mass = [0.8, 1.0, 1.5]
umbilical_stiffness = [0.25, 4]
delay_samples = [1, 1]
pose_translation = 0.01
samples = 7
seed = 3
sequence = "halton"
vertices = ["payload_mass", "pose_translation"]
""")
    u = load_design(f).uncertainty
    assert u.ranges["payload_mass"] == (0.8, 1.0, 1.5)
    assert u.ranges["umbilical_stiffness"] == (0.25, 1.0, 4.0)
    assert u.ranges["delay_samples"] == (1.0, 1.0, 1.0)  # fixed at one sample
    s = UncertaintySet.from_spec(u, low_model)
    assert (s.samples, s.seed, s.sequence) == (7, 3, "halton")
    V = s.vertices()
    assert V.shape == (4, len(s))
    # the group moves its three members together
    px, pz = s.index("pose_x"), s.index("pose_z")
    assert np.array_equal(V[:, px], V[:, pz]) and set(V[:, px]) == {-0.01, 0.01}
    assert set(V[:, s.index("payload_mass")]) == {0.8, 1.5}
    assert np.all(V[:, s.index("delay_samples")] == 1.0)


@pytest.mark.parametrize("line, key", [
    ("payload_mass = 1.2", "payload_mass"),
    ("payload_mass = [1.2, 0.9]", "payload_mass"),
    ("payload_mass = [1.1, 1.3]", "payload_mass"),           # nominal 1 outside the range
    ("umbilical_stiffness = [0, 2]", "umbilical_stiffness"),  # a scale must be positive
    ("coil_bandwidth = [0.8, 'x']", "coil_bandwidth"),
    ("delay_samples = [-1, 0, 2]", "delay_samples"),
    ("accelerometer_scale = [0.9, nan]", "accelerometer_scale"),
    ("pose_rotation = -0.01", "pose_rotation"),
    ("samples = 2.5", "samples"),
    ("sequence = 'random'", "sequence"),
    ("vertices = ['colour']", "vertices"),
    ("vertices = 'payload_mass'", "vertices"),
    ("mass = [0.7, 1.3]", "mass"),
])
def test_bad_values_name_file_table_key(tmp_path, line, key):
    f = tmp_path / "bad.toml"
    f.write_text(MINIMAL + "[uncertainty]\n" + line + "\n")
    with pytest.raises(DesignFileError) as e:
        load_design(f)
    msg = str(e.value)
    assert str(f) in msg and "[uncertainty]" in msg and f"'{key}'" in msg


def test_unknown_vertex_member_is_a_design_file_error(tmp_path, low_model):
    f = tmp_path / "bad.toml"
    f.write_text(MINIMAL + "[uncertainty]\nvertices = ['umbilical_stiffness_nowhere']\n")
    spec = load_design(f)  # the umbilicals' names come with the model
    with pytest.raises(DesignFileError, match=r"\[uncertainty\] key 'vertices'"):
        UncertaintySet.from_spec(spec, low_model)


def test_samples_deterministic_per_index_and_in_the_box(uset):
    S = uset.sample(10, seed=5)
    for i in (0, 3, 9):
        assert np.array_equal(S[i], uset.sample(1, seed=5, start=i)[0])
    assert np.array_equal(S[4:7], uset.sample(3, seed=5, start=4))
    assert not np.array_equal(S, uset.sample(10, seed=6))
    assert np.all(S >= uset.lows()) and np.all(S <= uset.highs())
    # quasi-random: 64 points fill every parameter's range evenly (each half holds 32)
    U = uset.unit_sample(64, seed=5)
    assert np.all((U < 0.5).sum(axis=0) == 32)


def test_vertices_count_and_corners(uset):
    V = uset.vertices(["payload_mass", "coil_force_constant", "umbilical_stiffness"])
    assert V.shape == (8, len(uset))
    assert len({tuple(r) for r in V}) == 8
    k = [uset.index(f"umbilical_stiffness_{n}") for n in ("power", "data", "coolant")]
    assert set(V[:, k].ravel()) == {0.5, 2.0}
    untouched = [i for i, n in enumerate(uset.names)
                 if not n.startswith(("payload_mass", "coil_force", "umbilical_stiffness"))]
    assert np.array_equal(V[:, untouched], np.tile(uset.nominal()[untouched], (8, 1)))
    assert uset.vertices().shape == (2 ** len(uset.vertex_names), len(uset))


def test_to_dict_round_trip(uset):
    back = UncertaintySet.from_dict(uset.to_dict())
    assert back.names == uset.names
    assert np.array_equal(back.sample(5), uset.sample(5))


def test_perturb_changes_the_data(hinf_spec, low_model, uset):
    th = uset.nominal()
    th[uset.index("payload_mass")] = 1.3
    th[uset.index("payload_inertia")] = 0.7
    th[uset.index("umbilical_stiffness_data")] = 2.0
    th[uset.index("umbilical_damping_power")] = 0.5
    th[uset.index("coil_force_constant")] = 1.1
    th[uset.index("coil_bandwidth")] = 0.8
    th[uset.index("delay_samples")] = 1.5
    th[uset.index("pose_roll")] = -0.01
    pp = perturb(hinf_spec, low_model, th, uset)
    assert pp.model.flotor.mass == pytest.approx(1.3 * low_model.flotor.mass)
    assert np.allclose(pp.model.flotor.inertia, 0.7 * low_model.flotor.inertia)
    u0 = {u.name: u for u in low_model.umbilicals}
    u1 = {u.name: u for u in pp.model.umbilicals}
    assert u1["data"].stiffness == pytest.approx(2.0 * u0["data"].stiffness)
    assert u1["power"].stiffness == u0["power"].stiffness
    assert u1["power"].damping == pytest.approx(0.5 * u0["power"].damping)
    assert pp.actuators.force_per_ampere == pytest.approx(1.1 * hinf_spec.actuators
                                                          .force_per_ampere)
    assert pp.actuators.bandwidth_hz == pytest.approx(0.8 * hinf_spec.actuators.bandwidth_hz)
    assert pp.delay_samples == 1.5 and pp.pose[3] == -0.01
    # the nominal vector changes nothing
    p0 = perturb(hinf_spec, low_model, uset.nominal(), uset)
    assert p0.model.to_dict() == low_model.to_dict()
    with pytest.raises(ValueError, match="18 entries"):
        perturb(hinf_spec, low_model, th[:5], uset)


def test_perturbed_suspension_frequencies_scale_as_sqrt_k_over_m(hinf_spec, single_model,
                                                                   nominal_model):
    """With massless links and no joint stiffness the suspension is the umbilicals alone:
    every undamped frequency (the square roots of the eigenvalues of M⁻¹K, from the exact
    linearization of the perturbed model's plant) scales as √(k/m)."""
    from dataclasses import replace

    from aris_ctrl.analysis.linearize import linearize
    from aris_ctrl.mechanics.plant import build_plant

    base = replace(single_model.reduced_mass().with_stiffness(0.0),
                   umbilicals=nominal_model.umbilicals)
    s = UncertaintySet.from_spec(hinf_spec.uncertainty, base)
    th = s.nominal()
    th[s.index("payload_mass")] = th[s.index("payload_inertia")] = 1.25
    for n in ("power", "data", "coolant"):
        th[s.index(f"umbilical_stiffness_{n}")] = 0.5
    pert = perturb(hinf_spec, base, th, s).model

    def omega2(model):
        G = linearize(build_plant(model), stiffness=0.0, damping=0.0)
        return np.sort(np.linalg.eigvals(-G.A[6:12, 0:6]).real)
    w0, w1 = omega2(base), omega2(pert)
    assert np.all(w0 > 0)
    np.testing.assert_allclose(w1, w0 * 0.5 / 1.25, rtol=1e-9)
