"""The design as one value: paper designs, the TOML file, dotted keys, and its methods."""

import dataclasses
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qarm_ctrl.analysis.margins import allmargin
from qarm_ctrl.controller.blocks import ControllerConfig
from qarm_ctrl.controller.loops import loop_transfer
from qarm_ctrl.design import Design
from qarm_ctrl.params import ControllerGains, QuadArmParams, gains_preset
from qarm_ctrl.requirements import Requirements

ROOT = Path(__file__).resolve().parents[1]


def test_paper_designs_are_tables_2_to_4():
    hover, force = Design.paper("hover"), Design.paper("force")
    assert hover.params == QuadArmParams() and force.params == QuadArmParams()
    assert hover.gains == gains_preset("paper-hover")          # Table 3
    assert force.gains.ki_x == 10.0 and force.gains.K_y == 1.0  # Table 4
    assert (hover.controller, force.controller) == ("dob", "dob+feedforward")
    with pytest.raises(ValueError, match="must be one of 'hover', 'force'"):
        Design.paper("table-9")


@pytest.mark.parametrize("which", ["hover", "force"])
def test_shipped_design_files_are_the_paper_designs(which):
    assert Design.from_toml(ROOT / "designs" / f"paper-{which}.toml") == Design.paper(which)


def _odd_design() -> Design:
    return Design(
        name="odd", description='quotes " and \\ and\na newline',
        params=QuadArmParams(m_2=0.44, rotor_coefficients="dimensional", k_t=4e-3, k_d=1e-4,
                             omega_max=100.0),
        gains=ControllerGains(g_2=0.1 + 0.2, kp_theta=1e-7),
        config=ControllerConfig(q_order=3, q_relative_degree=2,
                                nominal_inertia=(0.05, 0.0711, 0.1), derivative="measurement"),
        controller="baseline",
        requirements=Requirements(gain_reduction_margin_db=None, delay_margin_s=0.0),
        arm_angles_deg=(-90.0, 12.345678901234567),
    )


def test_round_trip_is_exact_for_every_kind_of_value():
    d = _odd_design()
    text = d.to_toml()
    back = Design.from_toml_string(text)
    assert back == d
    # The same file again, up to the comments (which name where changed values came from).
    assert tomllib.loads(back.to_toml()) == tomllib.loads(text)
    assert back.gains.g_2 == 0.1 + 0.2          # not 0.3: repr keeps every bit
    assert back.requirements.gain_reduction_margin_db is None


@settings(max_examples=30, deadline=None)
@given(st.floats(1e-6, 1e3), st.floats(1e-3, 1e3), st.integers(1, 4),
       st.lists(st.floats(-720, 720), min_size=1, max_size=5))
def test_round_trip_property(kp, g2, order, angles):
    d = Design(gains=ControllerGains(kp_theta=kp, g_2=g2),
               config=ControllerConfig(q_order=order), arm_angles_deg=tuple(angles))
    assert Design.from_toml_string(d.to_toml()) == d


def test_a_partial_file_keeps_the_paper_values_and_a_preset_starts_from_table_4():
    d = Design.from_toml_string('[gains]\npreset = "paper-force"\ng_2 = 10.0\n')
    assert d.gains == dataclasses.replace(gains_preset("paper-force"), g_2=10.0)
    assert d.params == QuadArmParams()


@pytest.mark.parametrize("text, key", [
    ("[gains]\nkp_tehta = 1.0\n", "'gains.kp_tehta' (did you mean 'gains.kp_theta'"),
    ("[params]\nmass = 1.0\n", "'params.mass'"),
    ("[config]\nq_ordr = 2\n", "'config.q_ordr'"),
    ("[requirements]\npm = 30\n", "'requirements.pm'"),
    ("controler = 'dob'\n", "'controller'"),
    ("[gainz]\nkp_x = 1\n", "'gainz'"),
])
def test_an_unknown_key_is_named_with_the_allowed_ones(text, key):
    with pytest.raises(ValueError) as exc:
        Design.from_toml_string(text, source="my.toml")
    msg = str(exc.value)
    assert msg.startswith("my.toml: unknown key") and key in msg and "allowed" in msg


@pytest.mark.parametrize("text, message", [
    ("[params]\nm_q = -1.0\n", "params.m_q = -1.0: must be > 0"),
    ("[config]\nq_order = 1.5\n", "config.q_order = 1.5: must be an integer >= 1"),
    ("[config]\nq_order = 1\nq_relative_degree = 2\n", "must be <= config.q_order"),
    ("[config]\nnominal_inertia = [1, 2]\n", "config.nominal_inertia"),
    ("[config]\nderivative = 'both'\n", "derivative = 'both'"),
    ("controller = 'lqr'\n", "Design.controller = 'lqr'"),
    ("arm_angles_deg = []\n", "arm_angles_deg"),
    ("[requirements]\nmax_sensitivity = 0.5\n", "max_sensitivity = 0.5"),
    ("[gains]\npreset = 'table-9'\n", "gains.preset = 'table-9'"),
    ("name = ", "not valid TOML"),
])
def test_bad_values_are_named(text, message):
    with pytest.raises(ValueError, match=None) as exc:
        Design.from_toml_string(text, source="f.toml")
    assert message in str(exc.value) and str(exc.value).startswith("f.toml: ")


def test_replace_by_dotted_keys_pairs_and_objects():
    d = Design.paper("hover")
    a = d.replace("params.m_2", 0.44, "gains.g_2", 10.0)
    b = d.replace(**{"params.m_2": 0.44, "gains.g_2": 10.0})
    assert a == b and a.params.m_2 == 0.44 and a.gains.g_2 == 10.0 and a.name == d.name
    c = d.replace(params=QuadArmParams(m_2=0.44), name="heavy")
    assert c.params.m_2 == 0.44 and c.name == "heavy"
    # A whole object and a dotted key of the same section: the key wins on top of it.
    e = d.replace(params=QuadArmParams(m_2=0.44), **{"params.m_1": 0.02})
    assert (e.params.m_2, e.params.m_1) == (0.44, 0.02)
    assert d.get("gains.g_2") == 3.0 and a.get("params.m_2") == 0.44
    assert d.gains.g_2 == 3.0                           # the original is unchanged
    with pytest.raises(ValueError, match="unknown key 'gains.kp_tehta'"):
        d.replace("gains.kp_tehta", 1.0)
    with pytest.raises(ValueError, match="params.m_q = -1.0: must be > 0"):
        d.replace("params.m_q", -1.0)
    with pytest.raises(ValueError, match="key, value pairs"):
        d.replace("gains.g_2")
    with pytest.raises(ValueError, match="Design.controller"):
        d.replace(controller="pid")


def test_every_dotted_key_reads_back():
    d = _odd_design()
    for key in Design.keys():
        assert d.replace(key, d.get(key)) == d, key


def test_the_design_methods_analyse_the_design_not_the_paper():
    d = Design.paper("hover").replace("gains.g_2", 10.0)
    L = d.loop("tau_y")
    ref = loop_transfer("tau_y", gains=dataclasses.replace(gains_preset("paper-hover"),
                                                           g_2=10.0), controller="dob")
    paper = loop_transfer("tau_y", controller="dob")
    w = 3.0
    assert abs(L(1j * w) - ref(1j * w)) <= 1e-10 * abs(ref(1j * w))
    assert abs(L(1j * w) - paper(1j * w)) > 1e-3 * abs(paper(1j * w))
    m = d.margins("tau_y")
    assert m.binding_delay_margin == pytest.approx(allmargin(ref).binding_delay_margin,
                                                   rel=1e-9)
    assert set(d.margins()) == {"T", "tau_x", "tau_y", "tau_z", "ax", "ay", "az"}


def test_check_binds_where_an_independent_allmargin_says():
    # The paper's design with the arm up (q1 = +90 deg) has the weakest pitch loop.
    d = Design.paper("hover").replace(arm_angles_deg=(-90.0, 0.0, 90.0))
    check = d.check(points=["tau_y"])
    worst = {w.requirement: w for w in check.worst}
    pm = worst["phase_margin"]
    assert not pm.passed and math.degrees(pm.q1) == pytest.approx(90.0)
    up = allmargin(loop_transfer("tau_y", controller="dob", q1=math.pi / 2))
    assert pm.value == pytest.approx(abs(up.binding_phase_margin), rel=1e-6)
    assert pm.value < 45.0 and pm.limit == 45.0
    assert not check.passed and pm in check.failures()
    assert "tau_y" in check.table() and "FAIL" in check.table()


def test_design_check_exit_status_and_new_template(tmp_path):
    path = tmp_path / "mine.toml"
    run = [sys.executable, "-m", "qarm_ctrl"]
    proc = subprocess.run(run + ["design", "new", "--from", "paper-force", "--set",
                                 "gains.g_2=10", "-o", str(path)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    d = Design.from_toml(path)
    assert d.gains.g_2 == 10.0 and d.gains.ki_x == 10.0
    again = subprocess.run(run + ["design", "new", "-o", str(path)], capture_output=True,
                           text=True)
    assert again.returncode == 2 and "exists" in again.stderr
    loose = ["--set", "arm_angles_deg=[-90]",
             "--set", 'requirements.gain_reduction_margin_db="off"',
             "--set", "requirements.delay_margin_s=0.004", "--set",
             "requirements.gain_margin_db=2", "--set", "requirements.max_sensitivity=5",
             "--set", "requirements.phase_margin_deg=20"]
    ok = subprocess.run(run + ["design", "check", str(path)] + loose, capture_output=True,
                        text=True)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "every requirement holds" in ok.stdout
    strict = subprocess.run(run + ["design", "check", str(path), "--set", "arm_angles_deg=[90]",
                                   "--set", "config.q_order=1"], capture_output=True, text=True)
    assert strict.returncode == 1 and "FAIL" in strict.stdout and "Traceback" not in strict.stderr


def test_analysis_functions_take_a_design():
    from qarm_ctrl.analysis import loop_sensitivities, margin_survey, noise_sensitivity

    d = Design.paper("hover").replace("gains.g_2", 10.0, "controller", "baseline",
                                      name="fast")
    r = loop_sensitivities("tau_y", design=d)
    ref = loop_sensitivities("tau_y", gains=d.gains, controller="baseline")
    assert r.Ms == pytest.approx(ref.Ms, rel=1e-12)
    n = noise_sensitivity(design=d.replace(controller="dob"))
    assert n.controllers == ("baseline", "dob")
    s = margin_survey(design=d, q1s=[-math.pi / 2], points=["tau_y"])
    assert [(row.gains, row.controller, row.point) for row in s] == [("fast", "baseline",
                                                                      "tau_y")]
    with pytest.raises(TypeError, match="either design= or params"):
        loop_sensitivities("tau_y", design=d, params=QuadArmParams())
    with pytest.raises(TypeError, match="must be a qarm_ctrl.Design"):
        loop_sensitivities("tau_y", design="paper-hover")


def test_values_that_differ_from_the_paper_are_labelled_with_their_source(tmp_path):
    heavy = Design.from_toml_string("[params]\nm_2 = 0.44\n", source="heavy.toml")
    assert heavy.source_of("params.m_2") == "heavy.toml"
    assert heavy.source_of("params.m_q") == "Table 2"
    assert Design.paper("force").source_of("gains.ki_x") == "Table 4"
    assert Design.paper("force").source_of("gains.kp_x") == "Table 3"
    d = heavy.replace("gains.g_2", 10.0, source="--set")
    assert d.source_of("gains.g_2") == "--set" and d.source_of("params.m_2") == "heavy.toml"
    assert d == heavy.replace("gains.g_2", 10.0)        # provenance is not the value
    assert Design(params=QuadArmParams(m_2=0.44)).source_of("params.m_2") == "set in Python"
    assert "m_2 = 0.44" in heavy.to_toml() and "(heavy.toml)" in heavy.to_toml()
    assert Design.paper("hover").is_paper() and not heavy.is_paper()
    # The command line: `model` labels a value from --params with the file, not "Table 2".
    path = tmp_path / "heavy.toml"
    path.write_text("m_2 = 0.44\n")
    out = subprocess.run([sys.executable, "-m", "qarm_ctrl", "model", "--params", str(path),
                          "--set", "params.m_1=0.02"], capture_output=True, text=True).stdout
    m2 = next(line for line in out.splitlines() if line.startswith("m_2 "))
    m1 = next(line for line in out.splitlines() if line.startswith("m_1 "))
    assert str(path) in m2 and "Table 2" not in m2 and "--set" in m1


def test_simulation_outputs_record_what_produced_them(tmp_path):
    import json
    import os

    d = Design.paper("hover").replace("gains.g_2", 5.0, name="five")
    r = d.simulate("torque-step", duration=0.5)
    stale = tmp_path / ".torque-step_dob.abc123.csv.part"   # left by a killed run
    stale.write_text("half a file")
    old = os.umask(0o022)
    try:
        paths = r.save(tmp_path)
    finally:
        os.umask(old)
    assert not stale.exists()
    data = json.loads((tmp_path / "torque-step_dob.json").read_text())
    assert data["provenance"]["schema_version"] >= 2
    assert data["provenance"]["packages"]["numpy"]
    design = data["meta"]["design"]
    assert design["gains"]["g_2"] == 5.0 and design["name"] == "five"
    header = (tmp_path / "torque-step_dob.csv").read_text().splitlines()[0]
    assert header.startswith("t [s],x [m],") and "theta [rad]" in header
    assert all((p.stat().st_mode & 0o777) == 0o644 for p in paths)


def test_a_loop_any_delay_destabilises_fails_the_delay_requirement():
    import control

    m = allmargin(control.tf([2.0, 0.0], [1.0, 1.0]))      # |L(j inf)| = 2
    dm = next(c for c in Requirements().check(m, 1.5) if c.name == "delay_margin")
    assert dm.value == 0.0 and not dm.passed and "any delay destabilises" in dm.reason
    loose = next(c for c in Requirements(delay_margin_s=0.0).check(m, 1.5)
                 if c.name == "delay_margin")
    assert loose.passed                                     # 0 s >= 0 s: no requirement


def test_a_robustness_map_keeps_its_design():
    heavy = Design.paper("hover").replace("params.m_2", 0.44, name="heavy")
    m = heavy.robustness_map("pitch", ratios=[1.0, 2.0], bandwidths=[3.0])
    assert m.design is heavy and m.params == heavy.params
    ref = __import__("qarm_ctrl").robustness_map("pitch", ratios=[1.0, 2.0], bandwidths=[3.0],
                                                 params=heavy.params)
    assert (m.delay_margin == ref.delay_margin).all()


def test_closed_loop_loop_transfer_and_simulate_take_a_design():
    from qarm_ctrl.controller.loops import closed_loop
    from qarm_ctrl.simulation import simulate

    d = Design.paper("hover").replace("gains.g_2", 10.0, "controller", "baseline")
    a, b = closed_loop(d), d.closed_loop()
    assert (a.A == b.A).all() and (a.B == b.B).all()
    L = loop_transfer("tau_y", d)
    assert abs(L(2j) - d.loop("tau_y")(2j)) == 0.0
    r = simulate("torque-step", design=d, duration=0.3)
    assert r.controller == "baseline" and r.meta["design"]["gains"]["g_2"] == 10.0
    assert r.meta["scenario_definition"]["name"] == "torque-step"
    with pytest.raises(TypeError, match="either design= or params"):
        simulate("torque-step", design=d, params=QuadArmParams(), duration=0.3)
    with pytest.raises(TypeError, match="either design= or gains"):
        closed_loop(d, gains_preset("paper-force"))
