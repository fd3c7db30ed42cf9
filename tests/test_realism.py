"""What realism does to a design (issue 12 item 8): the study's rows and its observer
bandwidth limit, against a hand calculation and the nonlinear engine."""

from __future__ import annotations

import pytest

from qarm_ctrl.design import Design
from qarm_ctrl.realism import bandwidth_limit, realism_study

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
    assert "not modelled yet: sensor noise" in st.table()


@pytest.mark.slow
def test_bandwidth_limit_is_where_the_nonlinear_run_turns_unstable():
    """The linear limit (closed-loop poles of the sampled loop) against the compiled
    engine flying the sampled controller: stable 10 % below, growing 10 % above."""
    d = Design.paper("hover").replace(**DELAY)
    s, where = bandwidth_limit(d, angles_deg=(-90.0,))
    assert where == -90.0 and 20.0 < s < 40.0               # measured 28.1x
    st = realism_study(d, effects={"delay": {}}, points=("tau_y",), scenario="torque-step",
                       duration=1.0)
    (b,) = st.limits
    assert b.factor == pytest.approx(s, rel=1e-12) and b.confirmed
    assert not b.below["diverged"]


def test_bad_point_is_named():
    with pytest.raises(ValueError, match="unknown analysis point 'tau_q'"):
        realism_study(points=("tau_q",), bandwidth=False)


def test_cli_prints_the_study(capsys, tmp_path):
    import json

    from qarm_ctrl.cli import main

    out = tmp_path / "r.json"
    assert main(["realism", "--duration", "0.5", "--point", "tau_z", "--no-bandwidth",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "rotor lag 25 ms" in text and "not modelled yet" in text
    data = json.loads(out.read_text())
    assert len(data["rows"]) == 10 and data["limits"] == [] and data["points"] == ["tau_z"]
    assert main(["realism", "--duration", "-1"]) == 2
    assert "--duration -1.0: must be > 0 s" in capsys.readouterr().err
