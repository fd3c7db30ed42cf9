"""What realism does to a design (issue 12 item 8): the study's rows and its observer
bandwidth limit, against a hand calculation and the nonlinear engine."""

from __future__ import annotations

import pytest

from qarm_ctrl.design import Design
from qarm_ctrl.realism import realism_study

DELAY = {"digital.attitude_rate": 500.0, "digital.position_rate": 500.0,
         "digital.computation_delay": True}


def test_delay_costs_the_yaw_loop_three_half_periods():
    """A ZOH at T costs about T/2 of delay margin and a whole-period computation delay
    another T (docs/sensing.md): at 500 Hz the yaw loop's 19.5 ms fall by about 3 ms
    (within 10 %, the ZOH'd blocks' own lag aside)."""
    st = realism_study(effects={"ideal": {}, "delay": DELAY}, points=("tau_z",),
                       scenario="torque-step", duration=2.0, bandwidth=False)
    assert [(r["effect"], r["controller"]) for r in st.rows] == [
        ("ideal", "baseline"), ("ideal", "dob"), ("delay", "baseline"), ("delay", "dob")]
    for ideal, late in ((st.rows[0], st.rows[2]), (st.rows[1], st.rows[3])):
        loss = ideal["margins"]["tau_z"]["delay_margin_s"] - late["margins"]["tau_z"][
            "delay_margin_s"]
        assert loss == pytest.approx(1.5 / 500.0, rel=0.1)
        assert not late["metrics"]["diverged"]
    assert "not modelled yet" not in st.table()


@pytest.mark.slow
def test_bandwidth_limit_is_where_the_nonlinear_run_turns_unstable():
    """The linear limit (closed-loop poles of the sampled loop) against the compiled
    engine flying the sampled controller: stable 10 % below, growing 10 % above."""
    d = Design.paper("hover").replace(**DELAY)
    st = realism_study(d, effects={"delay": {}}, points=("tau_y",), scenario="torque-step",
                       duration=1.0)
    (b,) = st.limits                                        # bandwidth_limit's result
    assert b.arm_angle_deg == -90.0 and 20.0 < b.factor < 40.0   # measured 28.1x
    assert b.g_2 == pytest.approx(d.gains.g_2 * b.factor, rel=1e-12)
    assert b.confirmed and not b.below["diverged"]


def test_bad_point_is_named():
    with pytest.raises(ValueError, match="unknown analysis point 'tau_q'"):
        realism_study(points=("tau_q",), bandwidth=False)


def test_cli_prints_the_study(capsys, tmp_path):
    import json

    from qarm_ctrl.cli import main

    out = tmp_path / "r.json"
    assert main(["realism", "--duration", "0.5", "--point", "tau_z", "--no-bandwidth",
                 "--effect", "rotor lag 25 ms", "--effect", "estimators + sensor errors",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "rotor lag 25 ms" in text and "estimators + sensor errors" in text
    data = json.loads(out.read_text())
    assert len(data["rows"]) == 4 and data["limits"] == [] and data["points"] == ["tau_z"]
    assert main(["realism", "--duration", "-1"]) == 2
    assert "--duration -1.0: must be > 0 s" in capsys.readouterr().err


def test_saved_study_reads_back_and_resumes_where_it_stopped():
    """A study cut short after its first effect (the command line saves it after each)
    resumes with only the other effects computed, and ends equal to the study run in
    one go; the JSON round trip keeps every number (inf and nan included)."""
    from qarm_ctrl.realism import RealismStudy

    kw = dict(effects={"ideal": {}, "delay": DELAY}, points=("tau_z",),
              scenario="torque-step", duration=1.0, bandwidth=False)
    whole = realism_study(**kw)
    back = RealismStudy.from_dict(whole.to_dict())
    assert back.to_dict() == whole.to_dict()
    for a, b in zip(back.rows, whole.rows, strict=True):      # types kept, not only values
        for p, m in a["margins"].items():
            assert {k: type(v) for k, v in m.items()} == {
                k: type(v) for k, v in b["margins"][p].items()}
    saved = []

    def stop_after_first(st):
        saved.append(RealismStudy.from_dict(st.to_dict()))
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        realism_study(**kw, on_effect=stop_after_first)
    (partial,) = saved
    assert partial.effects == ("ideal",)
    said = []
    resumed = realism_study(**kw, resume=partial, progress=said.append)
    assert said[0] == "ideal: kept from the saved study"
    assert not any(m.startswith("ideal,") for m in said)
    assert resumed.to_dict() == whole.to_dict()
    with pytest.raises(ValueError, match="resume: the saved study is of"):
        realism_study(**{**kw, "duration": 2.0}, resume=partial)
    with pytest.raises(ValueError, match="not a realism study"):
        RealismStudy.from_dict({"rows": []}, source="x.json")


def test_rendered_study_shows_the_margins_design_margins_gives(tmp_path, capsys):
    """``--from`` renders a saved study; the HTML table's phase margin at the yaw point
    equals allmargin's, recomputed here with Design.margins; a bad file is one line."""
    import math
    import re

    from qarm_ctrl.cli import main

    js = tmp_path / "r.json"
    assert main(["realism", "--duration", "0.5", "--point", "tau_z", "--effect", "ideal",
                 "--effect", "500 Hz + 1-tick delay", "--no-bandwidth",
                 "--json", str(js)]) == 0
    capsys.readouterr()
    assert main(["realism", "--from", str(js), "--out", str(tmp_path / "out")]) == 0
    assert "realism.pdf" in capsys.readouterr().out
    html = (tmp_path / "out" / "realism.html").read_text()
    assert (tmp_path / "out" / "realism.pdf").read_bytes()[:5] == b"%PDF-"
    for effect, changes in (("ideal", {}), ("500 Hz + 1-tick delay", DELAY)):
        d = Design.paper("hover").replace(controller="dob", **changes)
        pm = float(min(d.margins("tau_z", -math.pi / 2).phase_margin))
        row = re.search(rf"<tr[^>]*>\s*<td[^>]*>{re.escape(effect)}</td>\s*<td[^>]*>dob</td>"
                        r"(.*?)</tr>", html, re.S)
        assert row is not None, effect
        assert f">{pm:.1f}<" in row.group(1)
    assert main(["realism", "--effect", "wind"]) == 2
    assert "--effect 'wind': unknown; allowed: 'ideal'" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text("[1]")
    assert main(["realism", "--from", str(tmp_path / "bad.json")]) == 2
    assert "not a JSON realism study" in capsys.readouterr().err


def test_design_report_realism_section_from_a_saved_study(tmp_path):
    """The optional ``realism`` section: from ``[realism] study`` (a saved study: its
    numbers in the report's JSON unchanged). Left out of a definition that does not list
    it; a bad study file is one error naming the key."""
    from qarm_ctrl.report import ReportDefinition, build_report

    kw = dict(effects={"ideal": {}}, points=("tau_z",), duration=0.5, bandwidth=False)
    saved = realism_study(**kw)
    js = tmp_path / "r.json"
    js.write_text(__import__("json").dumps(saved.to_dict()))
    d = ReportDefinition.from_toml_string(
        f'sections = ["realism"]\n[realism]\nstudy = {str(js)!r}\n', source="r.toml")
    out = build_report(d, out_dir=tmp_path / "a")
    assert [s.key for s in out.document.sections] == ["realism"]
    assert out.numbers["realism"] == saved.to_dict()
    assert "What realism does to the design" in out.html.read_text(encoding="utf-8")
    assert "realism" not in ReportDefinition.from_toml_string("").sections
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    d_bad = ReportDefinition.from_toml_string(
        f'sections = ["realism"]\n[realism]\nstudy = {str(bad)!r}\n')
    with pytest.raises(ValueError, match="realism.study"):
        build_report(d_bad, out_dir=tmp_path / "b")
    with pytest.raises(ValueError, match="realism.points"):
        ReportDefinition.from_toml_string('[realism]\npoints = ["tau_q"]\n')


@pytest.mark.slow
def test_design_report_realism_section_computed(tmp_path):
    """Computed on the report's design with the keys of ``[realism]`` (the default
    effects, shortened to the yaw point and 0.5 s): every effect, and the rows' margins
    those Design.margins gives for two of them, recomputed here."""
    import math

    from qarm_ctrl.realism import EFFECTS
    from qarm_ctrl.report import ReportDefinition, build_report

    d2 = ReportDefinition.from_toml_string(
        'sections = ["realism"]\n[realism]\nduration = 0.5\nbandwidth = false\n'
        'points = ["tau_z"]\n')
    study = build_report(d2, out_dir=tmp_path / "c").numbers["realism"]
    assert [r["effect"] for r in study["rows"][::2]] == list(EFFECTS)
    assert study["duration"] == 0.5 and study["points"] == ["tau_z"] and not study["limits"]
    for r in study["rows"]:
        if r["effect"] in ("rotor lag 25 ms", "estimators") and r["controller"] == "dob":
            keys = {k: v for k, v in EFFECTS[r["effect"]].items()
                    if not k.startswith("simulate.")}
            m = Design.paper("hover").replace(controller="dob", **keys).margins(
                "tau_z", -math.pi / 2)
            assert r["margins"]["tau_z"]["phase_margin_deg"] == pytest.approx(
                float(min(m.phase_margin)), rel=1e-12)


def test_realism_plot_draws_the_study_it_is_given():
    """Each point's phase margins are drawn at the study's values, filled where the
    effect leaves the loop stable over the arm's range and open where not; the limits
    panel puts each limit at its factor (a hand-made study: no computation)."""
    import math

    import matplotlib.pyplot as plt
    import numpy as np

    from qarm_ctrl.plots import realism_plot
    from qarm_ctrl.realism import BandwidthLimit, RealismStudy

    def row(effect, pm, stable):
        return {"effect": effect, "controller": "dob", "changes": {}, "stable": stable,
                "unstable_angles_deg": [] if stable else [90.0],
                "margins": {"tau_y": {"phase_margin_deg": pm, "gain_margin_db": 10.0,
                                      "gain_reduction_margin_db": -10.0,
                                      "delay_margin_s": 0.005, "stable": True}},
                "metrics": {"diverged": False}}

    st = RealismStudy("d", (row("a", 80.0, True), row("b", 30.0, False)),
                      (BandwidthLimit("a", None, None, None), BandwidthLimit(
                          "b", 12.5, 37.5, -90.0)), (), "hover-arm", ("tau_y",))
    cplt = realism_plot(st)
    a, b = cplt.axes[0, 0], cplt.axes[0, 1]
    filled = next(ln for ln in a.lines if ln.get_gid() == "pm-tau_y")
    opened = next(ln for ln in a.lines if ln.get_gid() == "pm-tau_y-unstable")
    assert np.allclose(filled.get_xdata(), [80.0, math.nan], equal_nan=True)
    assert np.allclose(opened.get_xdata(), [math.nan, 30.0], equal_nan=True)
    lim = next(ln for ln in b.lines if ln.get_gid() == "limit")
    assert np.allclose(lim.get_xdata(), [math.nan, 12.5], equal_nan=True)
    with pytest.raises(ValueError, match="controller = 'baseline'"):
        realism_plot(st, "baseline")
    plt.close(cplt.figure)
