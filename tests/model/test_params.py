"""Tests of drake_flexloop.model.params: the model file, its validation, the helpers."""

import copy
import dataclasses
import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump, yaml_load_data

from drake_flexloop.model.params import Options, RigidSegment, effective_b5_stator
from drake_flexloop.model.rig_loading import DEFAULT_RIG_PATH, load_rig, load_rig_from_string
from drake_flexloop.model.rig_validation import validate_rig
from drake_flexloop.model.rig_variants import scale_EI, scale_payload, with_modes_per_link

DEFAULT_TEXT = DEFAULT_RIG_PATH.read_text(encoding="utf-8")

# Table 1 of the paper in its own units: l (m), m (kg), c (g m), J (g m^2).
TABLE_1_RIGID = {
    ("B1", "rotor"): (0.037, 2.657, 1.84, 0.232),
    ("B1", "stator"): (0.062, 1.924, 112.0, 8.43),
    ("B2", "rotor"): (0.082, 1.802, 15.8, 2.19),
    ("B2", "stator"): (0.067, 0.934, 54.6, 4.15),
    ("B4", "rotor"): (0.067, 0.934, 7.99, 1.02),
    ("B4", "stator"): (0.112, 2.100, 206.0, 24.3),
    ("B5", "rotor"): (0.077, 2.234, 10.2, 3.26),
    ("B5", "stator"): (0.037, 2.532, 92.5, 131.3),
}
# Table 1 links: l (m), m (kg), EI (N m^2).
TABLE_1_LINKS = {
    "B1": (0.406, 0.196, 39.3),
    "B2": (0.360, 0.177, 39.3),
    "B4": (0.327, 0.188, 39.3),
    "B5": (0.390, 0.157, 39.3),
}


def _default_data() -> dict:
    return copy.deepcopy(yaml_load_data(DEFAULT_TEXT))


def _edit(data: dict, path: str, value) -> None:
    """Set data[path] (dotted, with [i] for list entries); DELETE removes it."""
    keys = []
    for part in path.split("."):
        if "[" in part:
            name, index = part[:-1].split("[")
            keys += [name, int(index)]
        else:
            keys.append(part)
    node = data
    for key in keys[:-1]:
        node = node[key]
    if value is DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value


DELETE = object()


def _load_edited(*edits) -> object:
    data = _default_data()
    for path, value in edits:
        _edit(data, path, value)
    return load_rig_from_string(yaml_dump(data))


# --- The default file -------------------------------------------------------


def test_default_rigid_segments_match_table_1(rig_params):
    """Every rotor and stator holds Table 1's numbers converted to SI."""
    for (body, part), (l, m, c_gm, J_gm2) in TABLE_1_RIGID.items():
        segment = getattr(getattr(rig_params.bodies, body), part)
        assert segment == RigidSegment(
            length=pytest.approx(l, rel=1e-12),
            mass=pytest.approx(m, rel=1e-12),
            first_moment=pytest.approx(c_gm * 1e-3, rel=1e-12),
            second_moment=pytest.approx(J_gm2 * 1e-3, rel=1e-12),
        ), (body, part)


def test_default_links_match_table_1(rig_params):
    """Every link holds Table 1's length, mass and EI."""
    for body, (l, m, EI) in TABLE_1_LINKS.items():
        link = getattr(rig_params.bodies, body).link
        assert (link.length, link.mass, link.EI) == pytest.approx((l, m, EI), rel=1e-12)


def test_default_body_lengths_are_the_table_sums(rig_params):
    """Joint-to-joint body lengths are 0.505, 0.509, 0.506, 0.504 m (docs/model.md section 3)."""
    lengths = [body.length for body in rig_params.bodies.in_chain_order]
    assert lengths == pytest.approx([0.505, 0.509, 0.506, 0.504], abs=1e-12)


def test_default_payload_mass_centre_and_centroidal_inertia(rig_params):
    """The payload's mass centre is 0.2971 m from joint 3 and J_c = 0.5646 kg m^2."""
    payload = rig_params.payload
    assert (payload.length, payload.mass) == pytest.approx((0.598, 15.71))
    assert (payload.first_moment, payload.second_moment) == pytest.approx((4.667, 1.951))
    assert payload.com_offset == pytest.approx(0.2971, abs=1e-4)
    assert payload.centroidal_inertia == pytest.approx(0.5646, abs=1e-4)


def test_default_b5_stator_centroidal_part_equals_joint6_motor(rig_params):
    """The B5 stator's centroidal J is 127.9 g m^2, joint 6's motor inertia (docs/model.md section 3)."""
    assert rig_params.bodies.B5.stator.centroidal_inertia == pytest.approx(0.1279, abs=1e-4)
    assert rig_params.motors.rotor_inertia[5] == pytest.approx(0.1278)


def test_default_geometry_motors_and_options(rig_params):
    """Base, elbows, Table 2 motor inertias and the default option are docs/model.md's."""
    assert rig_params.base.length == 0.600
    assert rig_params.base.joint1_position == (0.0, 0.0)
    assert rig_params.base.joint6_position == pytest.approx((-0.600, 0.0))
    assert (rig_params.elbows.arm1, rig_params.elbows.arm2) == ("outward", "outward")
    assert rig_params.motors.rotor_inertia == pytest.approx(
        np.array([127.8, 150.4, 16.05, 16.05, 306.9, 127.8]) * 1e-3, rel=1e-12
    )
    assert rig_params.options.count_joint6_motor_in_b5_stator is False


def test_default_flexibility_sensors_controller_trajectories(rig_params):
    """Flexibility, sensor, controller and trajectory values are docs/model.md's."""
    flex = rig_params.flexibility
    assert (flex.basis, flex.modes_per_link, flex.analysis_modes_per_link) == (
        "clamped_free", 2, 10)
    assert flex.modal_damping_ratio == 0.0
    sensors = rig_params.sensors
    assert sensors.sample_period == 1.0e-3
    assert isinstance(sensors.encoder_counts_per_rev, int)
    assert len(sensors.gauge_positions_link4) == len(sensors.gauge_positions_link5) == 3
    ctrl = rig_params.controller
    assert ctrl.M_P == (15.7, 15.7, 0.537)
    assert (ctrl.Omega_c, ctrl.zeta_paper, ctrl.zeta) == (2.3, 0.4, 1.0)
    assert (ctrl.mu_line, ctrl.mu_circle) == (0.8, 0.92)
    assert ctrl.C1 + ctrl.C2 == 1.0
    assert rig_params.reference_pose == (-0.3, 0.8, 0.0)
    line, circle = rig_params.trajectories.line, rig_params.trajectories.circle
    assert (line.start, line.end, line.duration) == ((-0.6, 0.8, 0.0), (0.0, 0.8, 0.0), 2.0)
    assert (circle.center, circle.radius, circle.period) == ((-0.3, 0.75), 0.15, 2.0)


def test_loaded_types_are_canonical(rig_params):
    """Floats load as float even when written as ints, and vectors as tuples."""
    params = _load_edited(("bodies.B1.link.EI", 39))
    assert type(params.bodies.B1.link.EI) is float
    assert type(rig_params.motors.rotor_inertia) is tuple
    assert type(rig_params.flexibility.modes_per_link) is int


def test_load_rig_accepts_a_path_and_the_default(tmp_path):
    """load_rig(path) reads the given file, and load_rig() the default file."""
    path = tmp_path / "rig.yaml"
    path.write_text(DEFAULT_TEXT.replace("modes_per_link: 2 ", "modes_per_link: 4 "))
    assert load_rig(path).flexibility.modes_per_link == 4
    assert load_rig(str(path)) == load_rig(path)
    assert load_rig() == load_rig(DEFAULT_RIG_PATH)


# --- Invalid input ----------------------------------------------------------

INVALID_EDITS = [
    # Masses, lengths, EI and other strictly positive quantities.
    ("bodies.B1.rotor.mass", 0.0),
    ("bodies.B2.stator.mass", -0.934),
    ("bodies.B2.link.length", -0.36),
    ("bodies.B4.link.mass", 0.0),
    ("bodies.B1.link.EI", 0.0),
    ("bodies.B5.link.EI", -39.3),
    ("payload.mass", -15.71),
    ("payload.length", 0.0),
    ("base.length", 0.0),
    ("controller.M_P[2]", 0.0),
    ("controller.M_P[0]", -15.7),
    ("controller.Omega_c", 0.0),
    ("sensors.sample_period", 0.0),
    ("sensors.encoder_counts_per_rev", 0),
    ("sensors.gauge_distance_from_neutral_axis", 0.0),
    ("trajectories.line.duration", 0.0),
    ("trajectories.circle.radius", -0.15),
    ("trajectories.circle.period", 0.0),
    ("motors.rotor_inertia[4]", -0.3069),
    ("bodies.B1.link.EI", math.inf),
    ("bodies.B1.link.EI", math.nan),
    # J < c^2/m.
    ("bodies.B1.stator.second_moment", 0.005),
    ("bodies.B4.rotor.second_moment", 0.0),
    ("payload.second_moment", 1.0),
    # Wrong types and lengths.
    ("bodies.B1.link.EI", "abc"),
    ("bodies.B1.link.EI", "39.3"),
    ("bodies.B1.link.EI", [39.3]),
    ("bodies.B1.link.EI", {"value": 39.3}),
    ("bodies.B1.rotor.mass", True),
    ("flexibility.modes_per_link", 2.5),
    ("flexibility.modes_per_link", 2.0),
    ("flexibility.modes_per_link", True),
    ("options.count_joint6_motor_in_b5_stator", 1),
    ("options.count_joint6_motor_in_b5_stator", "yes please"),
    ("motors.rotor_inertia", [0.1278, 0.1504, 0.01605, 0.01605, 0.3069]),
    ("motors.rotor_inertia", 0.1278),
    ("reference_pose", [-0.3, 0.8]),
    ("trajectories.circle.center", [-0.3, 0.75, 0.0]),
    ("bodies.B2", [1, 2, 3]),
    # Choices and counts.
    ("elbows.arm1", "sideways"),
    ("elbows.arm2", 1),
    ("flexibility.basis", ""),
    ("flexibility.basis", "   "),
    ("flexibility.basis", 3),
    ("flexibility.modes_per_link", -1),
    ("flexibility.analysis_modes_per_link", -2),
    ("flexibility.modal_damping_ratio", -0.01),
    # Controller ranges.
    ("controller.C1", 0.0),
    ("controller.C1", 1.0),
    ("controller.C1", -0.5),
    ("controller.mu_line", 1.01),
    ("controller.mu_circle", -0.1),
    ("controller.zeta", 0.0),
    ("controller.zeta_paper", -0.4),
    # Gauges inside their own link and distinct.
    ("sensors.gauge_positions_link4[0]", 0.0),
    ("sensors.gauge_positions_link4[2]", 0.327),
    ("sensors.gauge_positions_link4[1]", 0.35),  # inside link 5, not link 4
    ("sensors.gauge_positions_link5[2]", 0.5),
    ("sensors.gauge_positions_link5[0]", -0.078),
    ("sensors.gauge_positions_link5", [0.1, 0.2, 0.1]),
]


@pytest.mark.parametrize(("path", "value"), INVALID_EDITS, ids=lambda x: str(x))
def test_invalid_value_raises_naming_the_field(path, value):
    """An invalid value raises ValueError whose message names the dotted field."""
    with pytest.raises(ValueError) as info:
        _load_edited((path, value))
    message = str(info.value)
    stem = path.split("[")[0]
    assert stem in message, message


def test_out_of_range_message_gives_value_and_valid_range():
    """The message of a range error shows the path, the bad value and the range."""
    with pytest.raises(ValueError) as info:
        load_rig_from_string(DEFAULT_TEXT.replace("EI: 39.3 ", "EI: -39.3 ", 1),
                             source="rig.yaml")
    assert str(info.value) == (
        "rig.yaml: bodies.B1.link.EI = -39.3 is out of range; valid: (0, inf)")


def test_segment_error_names_segment_and_both_numbers():
    """J < c^2/m names the segment and gives both J and c^2/m."""
    with pytest.raises(ValueError) as info:
        _load_edited(("bodies.B1.stator.second_moment", 0.005))
    message = str(info.value)
    assert "bodies.B1.stator.second_moment" in message
    assert "0.005 kg m^2" in message
    assert f"{0.112**2 / 1.924:.6g} kg m^2" in message


def test_file_error_message_names_the_file(tmp_path):
    """Errors from load_rig(path) start with the file name."""
    path = tmp_path / "bad.yaml"
    path.write_text(DEFAULT_TEXT.replace("C1: 0.5 ", "C1: 1.5 "))
    with pytest.raises(ValueError, match=r"bad\.yaml: controller\.C1 = 1\.5"):
        load_rig(path)


@pytest.mark.parametrize(
    ("path", "extra"),
    [("bodies.B1.link", "ei"), ("", "gravity"), ("controller", "K_d"),
     ("trajectories.circle", "phi")],
)
def test_unknown_key_raises_naming_it(path, extra):
    """A key the schema does not know raises ValueError naming its full path."""
    data = _default_data()
    node = data
    for key in filter(None, path.split(".")):
        node = node[key]
    node[extra] = 1.0
    with pytest.raises(ValueError, match="unknown key") as info:
        load_rig_from_string(yaml_dump(data))
    assert f"{path}.{extra}".lstrip(".") in str(info.value)


@pytest.mark.parametrize(
    "path",
    ["bodies.B4.stator.first_moment", "bodies.B5", "sensors", "payload.mass",
     "controller.zeta", "trajectories.line.end", "options.count_joint6_motor_in_b5_stator"],
)
def test_missing_key_raises_naming_it(path):
    """A key the schema needs and the file lacks raises ValueError naming it."""
    with pytest.raises(ValueError, match="missing key") as info:
        _load_edited((path, DELETE))
    assert path in str(info.value)


@pytest.mark.parametrize(
    "text",
    ["base: {length: 0.6", "bodies:\n  B1:\n rotor: 1\n   x: 2\n", "a: b: c",
     "key: [1, 2\nother: 3"],
)
def test_malformed_yaml_raises_value_error(text):
    """A YAML syntax error is reported as a ValueError, not a yaml exception."""
    with pytest.raises(ValueError, match="malformed YAML"):
        load_rig_from_string(text)


@pytest.mark.parametrize("text", ["", "[1, 2, 3]", "just a string"])
def test_non_mapping_document_raises(text):
    """A document that is not a mapping raises ValueError."""
    with pytest.raises(ValueError, match="expected a mapping"):
        load_rig_from_string(text)


def test_exponent_without_dot_gets_a_hint():
    """A PyYAML string-not-float like 1e-3 is rejected with a hint how to write it."""
    text = DEFAULT_TEXT.replace("sample_period: 1.0e-3 ", "sample_period: 1e-3 ")
    assert text != DEFAULT_TEXT
    with pytest.raises(ValueError, match=r"sensors\.sample_period = '1e-3'.*1\.0e-6"):
        load_rig_from_string(text)


@pytest.mark.parametrize(
    ("path", "value"),
    [("motors.rotor_inertia[0]", 0.0), ("controller.mu_line", 0.0),
     ("controller.mu_circle", 1.0), ("flexibility.modes_per_link", 0),
     ("controller.C1", 1e-9), ("sensors.strain_noise_std", 0.0),
     ("elbows.arm2", "inward"), ("bodies.B1.stator.first_moment", -0.112),
     ("sensors.gauge_positions_link4", [0.3, 0.1, 0.2])],
)
def test_boundary_values_that_are_valid_load(path, value):
    """Values on the closed side of a valid range (and unsorted gauges) load."""
    _load_edited((path, value))


def test_point_mass_segment_with_j_equal_c2_over_m_loads():
    """A segment with zero centroidal inertia (J = c^2/m exactly) is valid."""
    m, c = 2.1, 0.206
    params = _load_edited(("bodies.B4.stator.mass", m), ("bodies.B4.stator.first_moment", c),
                          ("bodies.B4.stator.second_moment", c * c / m))
    assert params.bodies.B4.stator.centroidal_inertia == pytest.approx(0.0, abs=1e-15)


# --- Joint 6's motor in the B5 stator ---------------------------------------


def test_effective_b5_stator_is_unchanged_by_default(rig_params):
    """With the option false, the effective B5 stator is Table 1's."""
    assert effective_b5_stator(rig_params) == rig_params.bodies.B5.stator


def test_effective_b5_stator_subtracts_joint6_motor(rig_params):
    """With the option true, the B5 stator's J loses joint 6's motor inertia."""
    params = _load_edited(("options.count_joint6_motor_in_b5_stator", True))
    stator = effective_b5_stator(params)
    assert stator.second_moment == pytest.approx(0.1313 - 0.1278, abs=1e-12)
    assert (stator.length, stator.mass, stator.first_moment) == (0.037, 2.532, 0.0925)
    assert stator.centroidal_inertia == pytest.approx(0.0035 - 0.0925**2 / 2.532, abs=1e-12)
    assert params.bodies.B5.stator.second_moment == pytest.approx(0.1313)


def test_option_true_rejects_b5_stator_too_light_for_the_motor():
    """With the option true, J - I_m6 < c^2/m is rejected and both numbers are named."""
    edits = [("options.count_joint6_motor_in_b5_stator", True),
             ("bodies.B5.stator.second_moment", 0.13)]
    with pytest.raises(ValueError) as info:
        _load_edited(*edits)
    message = str(info.value)
    assert "bodies.B5.stator.second_moment" in message
    assert "motors.rotor_inertia[5]" in message
    assert "options.count_joint6_motor_in_b5_stator" in message
    # The same stator is fine when the tables are read as printed.
    _load_edited(edits[1])


# --- Helpers ----------------------------------------------------------------


def test_scale_payload_scales_moments_and_keeps_the_mass_centre(rig_params):
    """scale_payload multiplies m, c, J by eps_P: same mass centre, eps_P times J_c."""
    before = copy.deepcopy(rig_params)
    scaled = scale_payload(rig_params, 3.0)
    assert rig_params == before  # not mutated
    assert scaled.payload.mass == pytest.approx(3.0 * 15.71)
    assert scaled.payload.com_offset == pytest.approx(rig_params.payload.com_offset)
    assert scaled.payload.centroidal_inertia == pytest.approx(
        3.0 * rig_params.payload.centroidal_inertia)
    assert scaled.payload.length == rig_params.payload.length
    assert dataclasses.replace(scaled, payload=rig_params.payload) == rig_params


def test_scale_payload_round_trip(rig_params):
    """Scaling the payload by eps and then 1/eps gives the original, and 1 is identity."""
    assert scale_payload(rig_params, 1.0) == rig_params
    back = scale_payload(scale_payload(rig_params, 4.0), 0.25)
    assert dataclasses.astuple(back.payload) == pytest.approx(
        dataclasses.astuple(rig_params.payload), rel=1e-15)


@pytest.mark.parametrize("eps", [0.0, -1.0, math.nan, math.inf, "2", True])
def test_scale_payload_rejects_bad_factor(rig_params, eps):
    """scale_payload raises ValueError for a factor that is not a finite number > 0."""
    with pytest.raises(ValueError, match="eps_P"):
        scale_payload(rig_params, eps)


def test_scale_EI_scales_every_link_only(rig_params):
    """scale_EI multiplies all four links' EI and changes nothing else."""
    stiff = scale_EI(rig_params, 2.0)
    for body, original in zip(stiff.bodies.in_chain_order, rig_params.bodies.in_chain_order):
        assert body.link.EI == pytest.approx(2.0 * original.link.EI)
        assert dataclasses.replace(body, link=original.link) == original
    assert dataclasses.replace(stiff, bodies=rig_params.bodies) == rig_params
    with pytest.raises(ValueError, match="factor"):
        scale_EI(rig_params, 0.0)


def test_with_modes_per_link_sets_only_the_simulation_count(rig_params):
    """with_modes_per_link changes modes_per_link, accepts NumPy ints, rejects bad n."""
    four = with_modes_per_link(rig_params, 4)
    assert four.flexibility.modes_per_link == 4
    assert four.flexibility.analysis_modes_per_link == 10
    assert rig_params.flexibility.modes_per_link == 2
    assert with_modes_per_link(rig_params, np.int64(3)).flexibility.modes_per_link == 3
    assert type(with_modes_per_link(rig_params, np.int64(3)).flexibility.modes_per_link) is int
    for bad in (-1, 2.0, True, "3"):
        with pytest.raises(ValueError, match="flexibility.modes_per_link"):
            with_modes_per_link(rig_params, bad)


def test_validate_rig_checks_objects_built_in_code(rig_params):
    """validate_rig rejects an invalid copy made with dataclasses.replace."""
    bad = dataclasses.replace(
        rig_params, payload=dataclasses.replace(rig_params.payload, mass=-1.0))
    with pytest.raises(ValueError, match=r"payload\.mass = -1\.0"):
        validate_rig(bad)
    swapped = dataclasses.replace(rig_params, options=Options(count_joint6_motor_in_b5_stator=1))
    with pytest.raises(ValueError, match="options.count_joint6_motor_in_b5_stator"):
        validate_rig(swapped)
    assert validate_rig(rig_params) == rig_params


# --- a rig file that amends another (models/rig.yaml extends testbed.yaml) ---------------------------

RIG_PATH = DEFAULT_RIG_PATH.parent / "rig.yaml"


def test_rig_file_is_the_testbed_with_only_its_own_fields_changed(rig_params):
    """models/rig.yaml = testbed.yaml but for the damping and the four sensor fields it names.

    A shallow merge (a whole ``sensors`` mapping replaced by the four
    fields) would be refused for the missing keys; one that dropped the
    base's values would change Tables 1 and 2; either fails here.
    """
    rig = load_rig(RIG_PATH)
    assert rig.flexibility.damping.model == "ratio" and rig.flexibility.damping.ratio == 0.01
    s = rig.sensors
    assert (s.gauge_filter_cutoff, s.gauge_filter_order, s.strain_rate_filter_cutoff,
            s.encoder_rate_filter_cutoff) == (200.0, 2, 50.0, 50.0)
    named = dict(gauge_filter_cutoff=None, strain_rate_filter_cutoff=None, encoder_rate_filter_cutoff=None)
    back = dataclasses.replace(rig, sensors=dataclasses.replace(s, **named),
                               flexibility=dataclasses.replace(rig.flexibility, damping=rig_params.flexibility.damping))
    assert back == rig_params


def test_extends_merges_mappings_and_replaces_lists(tmp_path):
    """Mappings merge key by key; a list replaces the base's list as a whole; the relative path is the file's folder."""
    (tmp_path / "sub").mkdir()
    (tmp_path / "base.yaml").write_text(DEFAULT_TEXT, encoding="utf-8")
    (tmp_path / "sub" / "child.yaml").write_text(
        "extends: ../base.yaml\nmotors:\n  rotor_inertia: [1, 2, 3, 4, 5, 6]\nsensors:\n  encoder_counts_per_rev: 1024\n",
        encoding="utf-8")
    child = load_rig(tmp_path / "sub" / "child.yaml")
    base = load_rig(tmp_path / "base.yaml")
    assert child.motors.rotor_inertia == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    assert child.sensors.encoder_counts_per_rev == 1024
    assert child.sensors.gauge_positions_link4 == base.sensors.gauge_positions_link4
    assert dataclasses.replace(child, motors=base.motors,
                               sensors=dataclasses.replace(child.sensors, encoder_counts_per_rev=4096)) == base


@pytest.mark.parametrize("text, needle", [
    ("extends: nothere.yaml\n", "cannot be read"),
    ("extends: 3\n", "is not a file name"),
    ("extends: loop.yaml\n", "makes a cycle"),
])
def test_bad_extends_names_the_key_and_the_value(tmp_path, text, needle):
    (tmp_path / "loop.yaml").write_text("extends: loop.yaml\n", encoding="utf-8")
    (tmp_path / "f.yaml").write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match="extends") as err:
        load_rig(tmp_path / "f.yaml")
    assert needle in str(err.value)


def test_extends_from_a_string_needs_the_folder():
    with pytest.raises(ValueError, match="needs the file's folder"):
        load_rig_from_string("extends: testbed.yaml\n")
    assert load_rig_from_string("extends: testbed.yaml\n", base_dir=DEFAULT_RIG_PATH.parent) == load_rig()


def test_the_guides_import_path_of_load_rig_still_works():
    """docs/guide.md gave drake_flexloop.model.params.load_rig: it is the loader of rig_loading."""
    from drake_flexloop.model import params

    assert params.load_rig is load_rig
    with pytest.raises(AttributeError, match="no attribute 'load_nothing'"):
        params.load_nothing  # noqa: B018
