"""Parameter and gain objects: defaults, validation, TOML round trip, unknown keys."""

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qarm_ctrl import GAIN_PRESETS, ControllerGains, QuadArmParams, describe, gains_preset

PHYSICAL = [f.name for f in dataclasses.fields(QuadArmParams) if f.name != "rotor_coefficients"]
GAINS = [f.name for f in dataclasses.fields(ControllerGains)]


def test_defaults_are_table_2_and_documented_assumptions(params):
    assert (params.m_q, params.I_x, params.I_y, params.I_z) == (1.44, 0.05, 0.07, 0.1)
    assert (params.m_1, params.I_x1, params.I_y1, params.I_z1) == (0.019, 2.4e-6, 2.4e-6, 0.6e-6)
    assert (params.m_2, params.I_x2, params.I_y2, params.I_z2) == (0.22, 0.6e-6, 2.9e-3, 2.9e-3)
    assert (params.d, params.r, params.k_t, params.k_d) == (0.32, 0.195, 0.0047, 0.000228)
    assert (params.L_1, params.L_2, params.g) == (0.04, 0.4, 9.81)


def test_link_lengths_fit_table_2_inertias_as_slender_rods(params):
    # docs/assumptions.md §6: I = m L^2 / 12 gives 0.039 m and 0.398 m; the defaults
    # round them.
    assert math.sqrt(12 * params.I_x1 / params.m_1) == pytest.approx(params.L_1, rel=0.03)
    assert math.sqrt(12 * params.I_y2 / params.m_2) == pytest.approx(params.L_2, rel=0.01)


def test_rotor_readings_match_assumption_7(params):
    # docs/assumptions.md §7: k_T = C_T rho pi r^4 ~ 2.6e-5 N s^2, k_Q ~ 2.5e-7 N m s^2,
    # ~400 rad/s at hover.
    assert params.k_T == pytest.approx(2.6e-5, rel=0.01)
    assert params.k_Q == pytest.approx(2.5e-7, rel=0.02)
    assert params.hover_rotor_speed == pytest.approx(400, rel=0.01)
    literal = params.replace(rotor_coefficients="dimensional")
    assert literal.k_T == 0.0047
    assert literal.hover_rotor_speed == pytest.approx(30, rel=0.02)
    # Four rotors at hover speed carry the whole vehicle in either reading.
    for p in (params, literal):
        assert 4 * p.k_T * p.hover_rotor_speed**2 == pytest.approx(p.m_total * p.g, rel=1e-12)


def test_every_field_documents_unit_and_source():
    for cls in (QuadArmParams, ControllerGains):
        for f in dataclasses.fields(cls):
            assert f.metadata["unit"] and f.metadata["source"] and f.metadata["doc"], f.name
    assert "Table 2" in describe(QuadArmParams())


@pytest.mark.parametrize("name", ["m_q", "I_y", "m_2", "I_x2", "L_1", "L_2", "d", "k_t", "r"])
@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_nonpositive_physical_values_are_rejected_by_name(name, bad):
    with pytest.raises(ValueError, match=rf"QuadArmParams\.{name} = .*must be > 0"):
        QuadArmParams(**{name: bad})


@given(name=st.sampled_from(PHYSICAL), bad=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_nonfinite_values_are_rejected_by_name(name, bad):
    with pytest.raises(ValueError, match=rf"QuadArmParams\.{name} = .*must be finite"):
        QuadArmParams(**{name: bad})


@given(name=st.sampled_from(PHYSICAL), bad=st.one_of(st.text(max_size=3), st.booleans(),
                                                     st.none(), st.lists(st.floats(), max_size=2)))
def test_non_numbers_are_rejected_by_name(name, bad):
    with pytest.raises(ValueError, match=rf"QuadArmParams\.{name} = .*must be a real number"):
        QuadArmParams(**{name: bad})


@given(st.tuples(*[st.floats(1e-6, 1.0) for _ in range(3)]))
def test_triangle_inequality_is_the_rule(moments):
    a, b, c = moments
    ok = a + b >= c and b + c >= a and c + a >= b
    if ok:
        QuadArmParams(I_x=a, I_y=b, I_z=c)
    else:
        with pytest.raises(ValueError, match=r"quadrotor inertia .*triangle inequality"):
            QuadArmParams(I_x=a, I_y=b, I_z=c)


def test_triangle_inequality_names_the_link():
    with pytest.raises(ValueError, match=r"link 2 inertia \(I_x2, I_y2, I_z2\).*I_y2 \+ I_z2 >= "):
        QuadArmParams(I_x2=1.0)


def test_rotors_that_cannot_lift_the_vehicle_are_rejected(params):
    too_slow = 0.99 * params.hover_rotor_speed
    with pytest.raises(ValueError, match=r"omega_max = .*less than the weight"):
        QuadArmParams(omega_max=too_slow)
    with pytest.raises(ValueError, match=r"omega_min = .*must be < omega_max"):
        QuadArmParams(omega_min=800.0)
    with pytest.raises(ValueError, match=r"rotor_coefficients = 'literal': must be one of"):
        QuadArmParams(rotor_coefficients="literal")


positive = st.floats(1e-3, 1e3, allow_nan=False)


@settings(max_examples=60)
@given(m_q=positive, m_2=positive, L_2=positive, g=st.floats(0.0, 20.0),
       reading=st.sampled_from(["nondimensional", "dimensional"]))
def test_toml_round_trip(m_q, m_2, L_2, g, reading):
    p = QuadArmParams(m_q=m_q, m_2=m_2, L_2=L_2, g=g, rotor_coefficients=reading,
                      omega_max=1e6)
    assert QuadArmParams.from_toml_string(p.to_toml()) == p


def test_toml_file_round_trip_and_partial_file(tmp_path, params):
    path = tmp_path / "p.toml"
    path.write_text(params.to_toml())
    assert QuadArmParams.from_toml(path) == params
    path.write_text("m_q = 1.5\nL_2 = 0.5\n")
    assert QuadArmParams.from_toml(path) == params.replace(m_q=1.5, L_2=0.5)


def test_toml_unknown_key_and_bad_values_name_the_key(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("m_q = 1.5\nmass = 2.0\n")
    with pytest.raises(ValueError, match=r"unknown QuadArmParams key 'mass'; allowed keys: m_q"):
        QuadArmParams.from_toml(path)
    path.write_text("[params]\nm_q = 1.5\n")
    with pytest.raises(ValueError, match=r"unknown QuadArmParams key 'params'"):
        QuadArmParams.from_toml(path)
    path.write_text('m_q = "heavy"\n')
    with pytest.raises(ValueError, match=r"p.toml: QuadArmParams.m_q = 'heavy'"):
        QuadArmParams.from_toml(path)
    path.write_text("m_q = \n")
    with pytest.raises(ValueError, match=r"not valid TOML"):
        QuadArmParams.from_toml(path)
    with pytest.raises(ValueError, match=r"cannot read QuadArmParams file"):
        QuadArmParams.from_toml(tmp_path / "missing.toml")


def test_params_are_frozen(params):
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.m_q = 2.0


def test_gain_presets_are_tables_3_and_4():
    hover, force = gains_preset("paper-hover"), gains_preset("paper-force")
    assert (hover.kp_x, hover.ki_x, hover.kd_x) == (2.0, 4.0, 7.0)
    assert (hover.kp_y, hover.ki_y, hover.kd_y) == (6.0, 4.0, 4.0)
    assert (hover.kp_z, hover.ki_z, hover.kd_z) == (1.0, 10.0, 18.0)
    assert (hover.kp_phi, hover.ki_phi, hover.kd_phi) == (12.0, 0.1, 9.0)
    assert (hover.kp_theta, hover.ki_theta, hover.kd_theta) == (5.0, 0.1, 8.0)
    assert (hover.kp_psi, hover.ki_psi, hover.kd_psi) == (5.0, 0.8, 8.0)
    assert (hover.g_2, hover.g_3) == (3.0, 0.1)
    # Table 4 differs from Table 3 only in ki_x and in listing K_x, K_y.
    assert force == hover.replace(ki_x=10.0)
    assert (force.K_x, force.K_y) == (1.0, 1.0)
    assert set(GAIN_PRESETS) == {"paper-hover", "paper-force"}
    assert ControllerGains.preset("paper-force") == force


def test_unknown_preset_lists_the_presets():
    with pytest.raises(ValueError, match=r"unknown gain preset 'table-3'; available: paper-hover"):
        gains_preset("table-3")


@given(name=st.sampled_from(GAINS), bad=st.floats(max_value=-1e-9))
def test_negative_gains_are_rejected_by_name(name, bad):
    with pytest.raises(ValueError, match=rf"ControllerGains\.{name} = "):
        ControllerGains(**{name: bad})


@pytest.mark.parametrize("name", ["g_1", "g_2", "g_3"])
def test_observer_bandwidth_must_be_positive(name):
    with pytest.raises(ValueError, match=rf"ControllerGains\.{name} = 0.0: must be > 0"):
        ControllerGains(**{name: 0.0})


def test_gains_toml_round_trip_and_unknown_key():
    g = gains_preset("paper-force")
    assert ControllerGains.from_toml_string(g.to_toml()) == g
    with pytest.raises(ValueError, match=r"unknown ControllerGains key 'kp_q'"):
        ControllerGains.from_toml_string("kp_q = 1.0")
