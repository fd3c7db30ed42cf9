"""The shipped tuned design (designs/tuned-hover.toml) against the independent path.

Its header reports every hard goal met; recomputed here with python-control's
interconnection and ``allmargin`` (``check_goals``) on the nominal vehicle every 45 deg
of arm angle and on every vehicle sample at the two arm angles that bind most.
"""

import math
import re

import pytest

from qarm_ctrl.design import Design
from qarm_ctrl.tuning import Goal, GoalSet, check_goals, load_goals, tune
from qarm_ctrl.tuning.evaluate import badness, worst_records

SHIPPED = "designs/tuned-hover.toml"


def test_the_shipped_file_loads_and_records_how_it_was_made():
    text = open(SHIPPED, encoding="utf-8").read()
    d = Design.from_toml(SHIPPED)
    assert d.name == "tuned-hover"
    assert "# verdict: tuned: every hard goal met on the independent check" in text
    assert "# tuned by qarm-ctrl tune from design 'paper-hover', seed 0" in text
    assert re.search(r"# solver: method=epigraph minimax, SLSQP", text)
    # the goals in the header are the shipped goals file
    block = "\n".join(line[4:] for line in text.splitlines()
                      if line.startswith("#   ") or line == "#")
    assert 'kind = "damping"' in block and '"params.I_x" = 1.2' in block
    for key in ("gains.kp_theta", "gains.g_2"):
        assert d.get(key) != Design.paper("hover").get(key)


@pytest.mark.slow
def test_every_goal_reported_met_is_met_on_the_independent_path():
    d = Design.from_toml(SHIPPED)
    goals = load_goals("goals/hover.toml")
    every_45 = [a for a in d.arm_angles_deg if a % 45 == 0]
    records = check_goals(d, goals, vehicles=[0], arm_angles_deg=every_45)
    worst = worst_records(goals, records)
    by = {g.name: g for g in goals.goals}
    # the two angles where some hard goal is closest to its bound, for every vehicle
    close = sorted(records, key=lambda r: -badness(by[r.goal], r.value)
                   if by[r.goal].hard else math.inf)
    binding = list(dict.fromkeys(r.arm_angle_deg for r in close))[:2]
    records += check_goals(d, goals, vehicles=range(1, 5), arm_angles_deg=binding)
    for g in goals.hard:
        assert all(r.met for r in records if r.goal == g.name), (g.name, worst[g.name])


def test_a_third_goal_set_tuned_is_met_on_the_check():
    # pitch at the arm up (the paper's PM 21.8 deg, GM 5.3 dB there): disk margin and Mt
    gs = GoalSet((Goal("disk_margin", min=0.5, points=("tau_y",)),
                  Goal("max_complementary_sensitivity", max=1.5, points=("tau_y",))),
                 arm_angles_deg=(90.0,))
    res = tune(Design.paper("hover"), gs, free=["gains.kp_theta", "gains.kd_theta"], seed=2)
    assert res.met, res.verdict
    assert res.worst("before")["disk_margin"].value < 0.5
    assert res.worst("check")["disk_margin"].value >= 0.5
