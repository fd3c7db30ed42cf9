"""Tuning goals, the fast goal evaluation against the independent path, and ``tune``.

The independent path is :func:`~qarm_ctrl.tuning.evaluate.check_goals`: python-control's
interconnection of the one wiring (``closed_loop``), ``allmargin`` through
``margin_survey``, python-control's own frequency evaluation.  A tuned result must be met
there, and a missed hard goal must be reported as missed.
"""

import math
from pathlib import Path

import pytest

from qarm_ctrl.cli import main
from qarm_ctrl.design import Design
from qarm_ctrl.tuning import Goal, GoalSet, check_goals, load_goals, tune
from qarm_ctrl.tuning.evaluate import GoalEvaluator, vehicles_of
from qarm_ctrl.tuning.goals import _dump

PAPER = Design.paper("hover")


def _key(r):
    return (r.goal, r.vehicle, r.arm_angle_deg, r.point)


# -- goals ----------------------------------------------------------------------------------
def test_goal_file_round_trip_and_shipped_goals():
    gs = load_goals("goals/hover.toml")
    assert [g.kind for g in gs.hard] == ["phase_margin", "gain_margin", "gain_reduction_margin",
                                         "delay_margin", "max_sensitivity", "damping"]
    assert len(gs.samples) == 4 and gs.samples[0] == {"params.I_x": 1.2, "params.I_y": 1.2,
                                                      "params.I_z": 1.2}
    assert GoalSet.from_dict(__import__("tomllib").loads(gs.to_toml())) == gs
    assert Goal("phase_margin", min=45).violations(40.0) == [pytest.approx(5 / 45)]
    assert Goal("max_sensitivity", max=2).violations(1.0) == [-0.5]


@pytest.mark.parametrize("table, message", [
    ({"goal": [{"kind": "phase_margn", "min": 45}]}, "goal kind = 'phase_margn'"),
    ({"goal": [{"kind": "phase_margin", "min": 45, "points": ["tau_w"]}]},
     "unknown analysis point 'tau_w'"),
    ({"goal": [{"kind": "crossover", "min": 10, "max": 5}]}, "min = 10 must be < max = 5"),
    ({"goal": [{"kind": "phase_margin", "max": 45}]}, "takes 'min'"),
    ({"goal": [{"kind": "damping", "min": 0.3, "colour": 1}]}, "unknown key 'colour'"),
    ({"goal": [{"kind": "damping", "min": 0.3}], "sample": [{"params.m_x": 1.1}]},
     "must be 'params.<field>'"),
    ({"goal": [{"kind": "damping", "min": 0.3}], "sample": [{"params.I_x": -1}]},
     "a factor must be > 0"),
    ({"goal": [{"kind": "peak_gain", "max": 1}]}, "needs 'input' and 'output'"),
    ({"goal": []}, "need at least one goal"),
])
def test_bad_goals_are_one_clear_error(table, message):
    with pytest.raises(ValueError, match=message):
        GoalSet.from_dict(table, source="g.toml")


def test_samples_drawn_from_a_campaign_are_the_campaigns_own_draws(tmp_path):
    """``samples = {campaign = ..., n, seed}`` draws as the campaign draws: with the
    campaign's own n and seed, the vehicles are its sample table's (read by the campaign
    module itself), as factors on the design's values."""
    import tomllib

    from qarm_ctrl.campaign import load_campaign

    c = load_campaign("campaigns/payload-and-inertia.toml")
    (tmp_path / "goals").mkdir()
    f = tmp_path / "goals" / "g.toml"      # a campaign path is relative to the goals file
    f.write_text('samples = {campaign = "../camp.toml", n = 64}\n'
                 '[[goal]]\nkind = "damping"\nmin = 0.3\n')
    design = Path("designs/paper-hover.toml").resolve()
    (tmp_path / "camp.toml").write_text(open("campaigns/payload-and-inertia.toml").read()
                                        .replace('"../designs/paper-hover.toml"', f'"{design}"'))
    gs = load_goals(f)
    assert gs.drawn == {"campaign": "../camp.toml", "n": 64} and len(gs.samples) == 64
    vehicles = vehicles_of(PAPER, gs)
    for row, v in zip(c.sample_table(), vehicles[1:], strict=True):
        for k in c.keys():
            assert getattr(v, k.partition(".")[2]) == pytest.approx(row[k], rel=1e-14), k
    # the record round-trips: the draw, not 64 expanded tables
    text = gs.to_toml()
    assert "[[sample]]" not in text and "[samples]" in text
    assert GoalSet.from_dict(tomllib.loads(text), base=tmp_path / "goals") == gs
    # another seed draws other samples
    other = GoalSet.from_dict({"goal": [{"kind": "damping", "min": 0.3}],
                               "samples": {"campaign": "campaigns/payload-and-inertia.toml",
                                           "n": 4, "seed": 1}})
    assert len(other.samples) == 4 and other.samples[0] != gs.samples[0]


@pytest.mark.parametrize("spec, message", [
    ({"campaign": "campaigns/payload-and-inertia.toml", "n": 0}, "n = 0: must be an integer"),
    ({"campaign": "campaigns/payload-and-inertia.toml", "n": 2, "sed": 1}, "unknown key 'sed'"),
    ({"campaign": "campaigns/implementation.toml", "n": 2}, "varies 'simulate.sample_time'"),
    ({"campaign": "campaigns/nope.toml", "n": 2}, "samples.campaign"),
])
def test_bad_campaign_samples_are_one_clear_error(spec, message):
    with pytest.raises(ValueError, match=message):
        GoalSet.from_dict({"goal": [{"kind": "damping", "min": 0.3}], "samples": spec},
                          source="g.toml")


def test_toml_writer_quotes_dotted_keys():
    assert '"params.I_x" = 1.2' in _dump({"sample": [{"params.I_x": 1.2}]})


# -- fast against independent -----------------------------------------------------------------
@pytest.mark.slow
def test_fast_goal_values_equal_the_independent_check():
    gs = GoalSet((Goal("phase_margin", min=45), Goal("gain_margin", min=6),
                  Goal("gain_reduction_margin", max=-6), Goal("delay_margin", min=0.02),
                  Goal("disk_margin", min=0.4), Goal("max_sensitivity", max=2.0),
                  Goal("max_complementary_sensitivity", max=2.0),
                  Goal("crossover", min=0.1, points=("tau_x", "tau_y", "ax")),
                  Goal("damping", min=0.3),
                  Goal("peak_gain", max=1.0, input="tau_y_dis", output="x", band=(0.1, 10))),
                 arm_angles_deg=(0.0, 90.0),
                 samples=({"params.I_x": 1.2, "params.I_y": 1.2, "params.I_z": 1.2},))
    ev = GoalEvaluator(gs, vehicles_of(PAPER, gs), [0.0, math.pi / 2])
    fast = {_key(r): r for r in ev.records(ev.values(PAPER.controller_blocks()), (0.0, 90.0))}
    ind = check_goals(PAPER, gs)
    assert len(ind) == len(fast) == 2 * 2 * (7 * 7 + 3 + 2)
    for r in ind:
        f = fast[_key(r)]
        if math.isinf(r.value):
            assert f.value == r.value, _key(r)
        else:   # peaks: the independent search is a bounded scalar search, 1e-6
            assert f.value == pytest.approx(r.value, rel=1e-6, abs=1e-12), _key(r)
        assert f.met == r.met


def test_exact_gradients_equal_central_differences_of_the_values():
    """The tuner's gradients (tangents of the controller's blocks through the closed loop,
    the eigenvalues, crossovers moved by the implicit-function theorem, peaks by the
    envelope theorem) against central differences of the values themselves, for every
    kind of goal: within 1e-3 of the instance's largest derivative (measured <= 8e-5,
    the peaks' zoom resolution), floored at 1 % of the goal's largest."""
    import numpy as np

    from qarm_ctrl.tuning.tuner import _Problem, free_variables

    gs = GoalSet((Goal("phase_margin", min=45), Goal("gain_margin", min=6),
                  Goal("gain_reduction_margin", max=-6), Goal("delay_margin", min=0.02),
                  Goal("disk_margin", min=0.4), Goal("max_sensitivity", max=2.0),
                  Goal("max_complementary_sensitivity", max=2.0),
                  Goal("crossover", min=0.1, points=("tau_x", "tau_y", "ax")),
                  Goal("damping", min=0.3),
                  Goal("peak_gain", max=1.0, input="tau_y_dis", output="x", band=(0.1, 10)),
                  Goal("value", key="gains.g_2", min=100, hard=False)),
                 arm_angles_deg=(0.0, 90.0), samples=({"params.I_x": 1.2, "params.I_y": 0.8},))
    free = ["gains.kp_x", "gains.kd_z", "gains.kp_theta", "gains.kd_phi", "gains.g_2",
            "gains.ki_psi"]
    fv = free_variables(PAPER, free, {"gains.g_2": (0.3, 300.0)})
    ev = GoalEvaluator(gs, vehicles_of(PAPER, gs), [0.0, math.pi / 2])
    prob = _Problem(PAPER, gs, fv, {}, ev)
    x = np.array([f.to_unit(float(PAPER.get(f.key))) for f in fv])
    values = prob.values_of(x)
    ctrl = prob.controller(values)
    vals, jac = ev.values(ctrl, lambda k: values.get(k, PAPER.get(k)),
                          tangents=prob.tangents(values, ctrl),
                          value_gradient=lambda k: np.eye(len(fv))[free.index(k)] * values[k])
    h = 1e-6
    fd = {gi: np.zeros(jac[gi].shape) for gi in jac}
    for k in range(len(fv)):
        up, down = x.copy(), x.copy()
        up[k] += h
        down[k] -= h
        vp, vm = prob.raw(up), prob.raw(down)
        for gi in jac:
            with np.errstate(invalid="ignore"):
                fd[gi][..., k] = (vp[gi] - vm[gi]) / (2 * h)
    for gi, g in enumerate(gs.goals):
        ok = np.isfinite(vals[gi])
        a, f = jac[gi][ok], fd[gi][ok]
        assert a.size, g.name
        # relative to the instance's largest derivative, floored at 1 % of the goal's
        # (central differences of the refined values carry ~1e-7 of noise)
        scale = np.maximum(np.abs(f).max(axis=1, keepdims=True), 1e-2 * np.abs(f).max())
        assert (np.abs(a - f) / (scale + 1e-12)).max() < 1e-3, g.name
    assert np.abs(jac[3]).max() > 0 and np.abs(jac[0]).max() > 0


def test_a_payload_sample_flies_the_command_mass_it_carries():
    """A mass sample (a campaign's payload) changes the command law's mass, as in the
    campaign's run: the fast values equal the independent path's (python-control's
    closed loop of the controller built for that vehicle, allmargin) to 1e-9."""
    gs = GoalSet((Goal("phase_margin", min=45, points=("az", "tau_y")),
                  Goal("damping", min=0.3)), arm_angles_deg=(90.0,),
                 samples=({"params.m_2": 1.5, "params.I_y": 0.8},))
    ev = GoalEvaluator(gs, vehicles_of(PAPER, gs), [math.pi / 2])
    fast = {_key(r): r.value for r in ev.records(ev.values(PAPER.controller_blocks()), (90.0,))}
    ind = check_goals(PAPER, gs)
    assert len(ind) == len(fast) == 2 * 3
    for r in ind:
        assert fast[_key(r)] == pytest.approx(r.value, rel=1e-9), _key(r)
    # the payload changes the altitude loop: its PM differs from the nominal vehicle's
    assert fast[("phase_margin", 1, 90.0, "az")] != pytest.approx(
        fast[("phase_margin", 0, 90.0, "az")], rel=1e-3)


# -- tune -----------------------------------------------------------------------------------
def test_tune_the_altitude_loop_and_the_check_agrees():
    # The paper's altitude pair has damping 0.017, the x pair 0.136; the x and z gains fix
    # them.
    gs = GoalSet((Goal("damping", min=0.3), Goal("phase_margin", min=45, points=("az",)),
                  Goal("gain_margin", min=6, points=("az",))), arm_angles_deg=(-90.0, 30.0))
    res = tune(PAPER, gs, free=[f"gains.k{k}_{a}" for a in "xz" for k in "pid"], seed=1)
    assert res.met, res.verdict
    assert res.verdict.startswith("tuned")
    worst = res.worst("check")
    assert worst["damping"].value >= 0.3 and worst["phase_margin"].value >= 45
    assert res.worst("before")["damping"].value < 0.02
    # recomputed from scratch on the tuned design: python-control's closed-loop poles
    import numpy as np

    for a in (-90.0, 30.0):
        p = res.design.closed_loop(math.radians(a)).poles()
        assert np.min(-p.real / np.abs(p)) >= 0.3
    assert res.design.get("gains.kp_y") == PAPER.get("gains.kp_y")
    assert "damping >= 0.3" in res.header() and "seed 1" in res.header()


def res_before(gs):
    ev = GoalEvaluator(gs, vehicles_of(PAPER, gs), [math.radians(a) for a in gs.arm_angles_deg])
    return ev.records(ev.values(PAPER.controller_blocks()), gs.arm_angles_deg)


def test_tune_over_campaign_samples_is_met_on_the_check():
    """Goals over two of the payload-and-inertia campaign's draws (payload masses
    included): the tuned result is met on the independent path at every arm angle and
    sample, and the samples it was checked on are the drawn vehicles."""
    gs = GoalSet.from_dict({
        "arm_angles_deg": [-90.0, 90.0],
        "goal": [{"kind": "damping", "min": 0.05},
                 {"kind": "phase_margin", "min": 45.0, "points": ["az"]}],
        "samples": {"campaign": "campaigns/payload-and-inertia.toml", "n": 2, "seed": 1}})
    # the paper's gains: the payload draws are unstable with the arm up (the campaign's
    # divergences); the pitch and altitude gains make them stable, damped and the
    # altitude loop's PM 45 deg
    assert min(r.value for r in res_before(gs) if r.goal == "damping") < 0
    free = [f"gains.k{k}_{a}" for a in ("z", "theta") for k in "pid"] + ["gains.g_2"]
    res = tune(PAPER, gs, free=free, seed=0)
    assert res.met, res.verdict
    assert {r.vehicle for r in res.check} == {0, 1, 2}
    assert all(r.met for r in res.check)
    masses = [v.m_2 for v in vehicles_of(PAPER, gs)]
    assert masses[0] == PAPER.params.m_2 and all(m > PAPER.params.m_2 for m in masses[1:])
    assert "[samples]" in res.header() and "payload-and-inertia" in res.header()


def test_an_infeasible_hard_goal_is_reported_missed_with_its_margin():
    gs = GoalSet((Goal("phase_margin", min=89.0, points=("tau_y",)),),
                 arm_angles_deg=(90.0,))
    res = tune(PAPER, gs, free=["gains.kd_theta"], bounds={"gains.kd_theta": (7.9, 8.1)},
               max_iter=5)
    assert not res.met
    assert res.verdict.startswith("NOT met: phase_margin >= 89 deg missed by")
    (goal, rec, miss), = res.binding()
    assert goal.kind == "phase_margin" and rec.point == "tau_y" and miss > 10
    assert not any(r.met for r in res.check)


@pytest.mark.parametrize("free, bounds, message", [
    (["gains.kp_tehta"], None, "unknown key 'gains.kp_tehta'"),
    (["params.m_2"], None, "cannot be tuned"),
    (["gains.kp_z"], {"gains.kp_z": (2.0, 1.0)}, "need finite low < high"),
    (["gains.kp_z"], {"gains.kd_z": (2.0, 3.0)}, "is not a free key"),
    (["config.q_order"], {"config.q_order": [4]}, "allowed values"),
])
def test_bad_free_keys_and_bounds(free, bounds, message):
    gs = GoalSet((Goal("damping", min=0.3),), arm_angles_deg=(0.0,))
    with pytest.raises(ValueError, match=message):
        tune(PAPER, gs, free=free, bounds=bounds, check=False)


@pytest.mark.parametrize("extra, message", [
    (["--free", "gains.nope"], "unknown key 'gains.nope'"),
    (["--free", "gains.kp_z", "--bound", "gains.kp_z=3:1"], "need finite low < high"),
    (["--bound", "gains.kp_z"], "must be KEY=LOW:HIGH"),
])
def test_cli_bad_input_is_one_line_status_2(tmp_path, capsys, extra, message):
    goals = tmp_path / "g.toml"
    goals.write_text('[[goal]]\nkind = "damping"\nmin = 0.3\n')
    out = tmp_path / "t.toml"
    status = main(["tune", "designs/paper-hover.toml", "--goals", str(goals), "-o", str(out),
                   *extra])
    err = capsys.readouterr().err
    assert status == 2 and message in err and "Traceback" not in err
    assert not out.exists()


def test_cli_goal_at_an_unknown_point(tmp_path, capsys):
    goals = tmp_path / "g.toml"
    goals.write_text('[[goal]]\nkind = "phase_margin"\nmin = 45\npoints = ["tau_q"]\n')
    assert main(["tune", "designs/paper-hover.toml", "--goals", str(goals)]) == 2
    assert "unknown analysis point 'tau_q'" in capsys.readouterr().err


# -- compare --------------------------------------------------------------------------------
def test_compare_lists_what_differs_and_each_goals_worst_case():
    from qarm_ctrl.tuning import compare

    gs = GoalSet((Goal("phase_margin", min=45, points=("tau_y",)), Goal("damping", min=0.3)),
                 arm_angles_deg=(90.0,))
    tuned = PAPER.replace("gains.kd_theta", 4.0, name="softer")
    c = compare([PAPER, tuned], goals=gs, scenarios=())
    assert [k for k, _ in c.differences] == ["name", "gains.kd_theta"]
    pm = [w["phase_margin"] for w in c.worst]
    # each design's worst value is the one the fast evaluation gives at that point
    for d, r in zip((PAPER, tuned), pm, strict=True):
        ev = GoalEvaluator(gs, [d.params], [math.pi / 2])
        assert r.value == ev.values(d.controller_blocks(), d.get)[0][0, 0]
    assert "gains.kd_theta" in c.table() and "softer" in c.table()


def test_cli_compare_needs_two_designs(capsys):
    assert main(["compare", "designs/paper-hover.toml", "--no-scenarios"]) == 2
    assert "need at least two designs" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["tune", "compare"])
def test_help_has_an_example(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    assert f"example: qarm-ctrl {command}" in capsys.readouterr().out


def test_a_table_without_the_check_never_says_met():
    """The fast evaluation alone is "unchecked" in the table, never "met" (a goal is
    reported met only after the independent allmargin check)."""
    gs = GoalSet((Goal("damping", min=0.001),), arm_angles_deg=(0.0,))
    r = tune(PAPER, gs, free=["gains.kp_z"], check=False)
    assert not r.met
    row = [ln for ln in r.table().splitlines() if "damping" in ln][0]
    assert row.rstrip().endswith("unchecked") and " met" not in row
