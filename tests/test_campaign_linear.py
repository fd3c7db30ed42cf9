"""The campaign's linear prediction: fast closed loops against python-control's, the axis
inertias against a linearisation, the robustness-map lookup against the exact map, and
the map verdict of samples known to hold and to diverge."""

from __future__ import annotations

import json
import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from qarm_ctrl.analysis.robustness import robustness_map
from qarm_ctrl.campaign import CampaignResult, load_campaign, run_campaign
from qarm_ctrl.campaign.definition import LINEAR_COLUMNS
from qarm_ctrl.campaign.linear import MapVerdicts, axis_inertias, linear_prediction
from qarm_ctrl.campaign.run import evaluate_sample
from qarm_ctrl.design import Design
from qarm_ctrl.linear.transfer import transfer_functions
from qarm_ctrl.params import QuadArmParams

LINEAR = """
name = "linear"
design = "paper-hover"
scenario = "hover-arm"
controllers = ["dob"]
samples = 3
seed = 4
plan = "lhs"
metrics = ["rms_x_error"]
[simulate]
duration = 0.5
[linear]
q1 = [-90.0, 60.0]
points = ["tau_y", "T"]
[uncertain."params.m_2"]
distribution = "uniform"
low = 0.0
high = 0.3
relative = "offset"
[uncertain."params.I_y"]
distribution = "uniform"
low = 0.7
high = 1.3
relative = "factor"
"""


@pytest.mark.parametrize("m_2", [0.22, 0.44])
def test_axis_inertias_equal_the_linearised_plant(m_2):
    p = QuadArmParams(m_2=m_2)
    for q1 in (-math.pi / 2, 0.0, 0.7, math.pi / 2):
        tf = transfer_functions(p, q1=q1).inertia
        want = np.array([tf["roll"], tf["pitch"], tf["yaw"]])
        np.testing.assert_allclose(axis_inertias(p, q1), want, rtol=1e-9)


def _check_linear_columns(c, i, row, d):
    """Every linear column of ``row`` against ``d``'s python-control loops and margins."""
    omega = np.logspace(-3, 4, 400)
    poles = max(float(np.max(np.real(d.closed_loop(q1).poles()))) for q1 in c.linear_q1)
    assert row["lin_max_real_pole"] == pytest.approx(poles, rel=1e-7, abs=1e-9)
    for p in c.linear_points:
        want: dict[str, list[float]] = {}
        passed = True
        for q1 in c.linear_q1:
            L = d.loop(p, q1)
            resp = np.squeeze(L.frequency_response(omega).complex)
            ms = float(np.max(np.abs(1.0 / (1.0 + resp))))
            for chk in d.requirements.check(d.margins(p, q1), ms):
                want.setdefault(chk.name, []).append(float(chk.value))
                passed = passed and chk.passed
        for col in LINEAR_COLUMNS:
            pick = max if col in ("gain_reduction_margin", "max_sensitivity") else min
            assert row[f"lin_{p}_{col}"] == pytest.approx(pick(want[col]), rel=1e-7), \
                (i, p, col)
        assert row[f"lin_{p}_passed"] == passed


def test_linear_columns_equal_design_margins_and_poles():
    """The campaign's columns (fast closed loops) against Design.margins and
    Design.closed_loop (python-control's interconnection), judged by the same
    requirements: every column to 1e-7 relative."""
    c = load_campaign(text=LINEAR)
    for i, values in enumerate(c.sample_table()[:2]):
        row = evaluate_sample(c, i, "dob", values)
        _check_linear_columns(c, i, row, c.context(values, "dob").design)


def test_linear_columns_equal_python_control_with_the_old_inner_loop(monkeypatch):
    """The whole new path (the inner loop closed by fast.interconnect_lti, the loops by
    fast.py) against the whole old one: the reference's controller blocks have the
    inner loop interconnected by python-control (assembly="interconnect"), its loops and
    margins are python-control's; every column to 1e-7 relative, on two samples."""
    import dataclasses

    from qarm_ctrl.controller.blocks import inner_loop

    c = load_campaign(text=LINEAR)
    rows = [(i, values, evaluate_sample(c, i, "dob", values))
            for i, values in enumerate(c.sample_table()[1:3], start=1)]
    original = Design.controller_blocks
    calls = []

    def old_blocks(self):
        calls.append(1)
        ctrl = original(self)
        return dataclasses.replace(ctrl, inner=inner_loop(
            self.params, self.gains, self.config, self.controller, assembly="interconnect"))

    monkeypatch.setattr(Design, "controller_blocks", old_blocks)
    for i, values, row in rows:
        _check_linear_columns(c, i, row, c.context(values, "dob").design)
    assert calls    # the reference did build the old inner loop


@pytest.mark.parametrize("axis, sample_time, delay", [
    ("roll", None, False), ("roll", 0.01, False), ("pitch", 0.01, True),
    ("yaw", 0.004, True)])
def test_map_lookup_equals_the_exact_map(axis, sample_time, delay):
    """The cached grid with exact evaluation at boundary cells: the same stability verdict
    as robustness_map at each ratio, the delay margin to 0.5 % (linear in log ratio
    between grid ratios 0.58 % apart)."""
    d = Design.paper("hover")
    maps = MapVerdicts()
    maps.use_grid_for(d, sample_time, delay)
    J_n = maps._key(d, axis, sample_time, delay)[3]
    rho = np.exp(np.random.default_rng(3).uniform(math.log(0.15), math.log(8.0), 40))
    got_rho, stable, dm = maps.evaluate(d, axis, rho * J_n, sample_time, delay)
    g = {"roll": d.gains.g_1, "pitch": d.gains.g_2, "yaw": d.gains.g_3}[axis]
    m = robustness_map(axis, ratios=rho, bandwidths=[g], sample_times=(sample_time,),
                       computation_delay=delay, design=d)
    np.testing.assert_allclose(got_rho, rho, rtol=1e-12)
    np.testing.assert_array_equal(stable, m.stable[:, 0, 0, 0, 0])
    ok = stable & np.isfinite(dm)
    np.testing.assert_allclose(dm[ok], m.delay_margin[:, 0, 0, 0, 0][ok], rtol=5e-3)
    assert (dm[~stable] == 0).all()
    # a structure not registered (another sample time) is evaluated exactly
    other = MapVerdicts()
    _, s2, dm2 = other.evaluate(d, axis, rho * J_n, sample_time, delay)
    np.testing.assert_array_equal(s2, m.stable[:, 0, 0, 0, 0])
    np.testing.assert_array_equal(dm2, m.delay_margin[:, 0, 0, 0, 0])


@pytest.mark.slow
def test_map_verdict_of_samples_that_hold_and_diverge(tmp_path, capsys):
    """Samples of three known kinds: the nominal vehicle (map stable, holds); a controller
    sampled at 100 Hz with one sample of computation delay (the map's roll axis is
    unstable there, docs/analysis.md §8: PM -45.9 deg; the run diverges); link 2 at
    0.44 kg with the arm swinging up (the closed-loop poles at q1 = 90 deg are unstable,
    the rigid single-axis map says stable, the run diverges: the confusion table's
    'linear stable / diverged' cell by the map, not by the poles)."""
    text = """
name = "verdicts"
design = "paper-hover"
scenario = "hover-arm"
controllers = ["dob", "baseline"]
samples = 10
seed = 5
plan = "random"
metrics = ["rms_x_error"]
[simulate]
duration = 36.0
[linear]
q1 = [-90.0, 90.0]
[uncertain."params.m_2"]
distribution = "choice"
values = [0.22, 0.44]
[uncertain."simulate.sample_time"]
distribution = "choice"
values = [0.0, 0.01]
[uncertain."simulate.computation_delay"]
distribution = "choice"
values = [false, true]
"""
    c = load_campaign(text=text, source=str(tmp_path / "verdicts.toml"))
    with ThreadPoolExecutor(1) as ex:
        result = run_campaign(c, ex, out=tmp_path / "out")
    kinds: dict[tuple, list[int]] = {}
    for i, v in enumerate(c.sample_table()):
        kinds.setdefault((v["params.m_2"], v["simulate.sample_time"],
                          v["simulate.computation_delay"]), []).append(i)
    nominal, sampled, heavy = kinds[(0.22, 0.0, False)], kinds[(0.22, 0.01, True)], \
        kinds[(0.44, 0.0, False)]
    assert nominal and sampled and heavy, "the seed must draw each kind"
    rows = {(r["sample"], r["controller"]): r for r in result.rows()}
    for i in nominal:
        r = rows[i, "dob"]
        assert r["map_stable"] and r["lin_stable"] and not r["diverged"]
        # the binding angle is the arm up: the lower ratio, nearer the map's lower bound
        # on the ratio (docs/analysis.md §8); hanging it is 1.278
        up = transfer_functions(QuadArmParams(), q1=math.pi / 2).inertia["roll"] / 0.05
        assert r["map_roll_ratio"] == pytest.approx(up, rel=1e-9)
    for i in sampled:
        r = rows[i, "dob"]
        assert not r["map_stable"] and r["map_worst_axis"] == "roll"
        assert r["map_delay_margin"] == 0.0 and r["diverged"]
    for i in heavy:
        r = rows[i, "dob"]
        assert r["map_stable"] and not r["lin_stable"] and r["diverged"]
        assert r["lin_worst_q1_deg"] == pytest.approx(90.0)
    # the baseline has no observer: no map verdict, but the poles' verdict
    assert all(rows[i, "baseline"]["map_stable"] is None for i in nominal + heavy)
    assert all(rows[i, "baseline"]["lin_stable"] is not None for i in nominal + heavy)
    # the confusion tables by the map and by the poles
    by_map, by_poles = result.confusion("map")["dob"], result.confusion("poles")["dob"]
    assert set(heavy) <= set(by_map[(True, True)])
    assert set(sampled) <= set(by_map[(False, True)])
    assert set(heavy) <= set(by_poles[(False, True)])
    assert set(nominal) <= set(by_map[(True, False)]) & set(by_poles[(True, False)])
    assert not any(result.confusion("map")["baseline"].values())
    assert "observer robustness map" in CampaignResult.load(tmp_path / "out").summary()
    # the command line's JSON report carries both tables
    from qarm_ctrl.campaign.cli import main

    assert main(["report", str(tmp_path / "out"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["confusion_map"]["dob"]["linear_stable_diverged"] == by_map[(True, True)]
    assert report["confusion"]["dob"]["linear_unstable_diverged"] == by_poles[(False, True)]
    with pytest.raises(ValueError, match="'poles' or 'map'"):
        result.confusion("nyquist")


def test_linear_prediction_without_points_builds_the_blocks_once(monkeypatch):
    """One controller build per sample, whatever the number of angles (the old path
    built the blocks once per angle and once more per point and angle)."""
    d = Design.paper("hover")
    calls = []
    original = Design.controller_blocks
    monkeypatch.setattr(Design, "controller_blocks",
                        lambda self: calls.append(1) or original(self))
    linear_prediction(d, [-math.pi / 2, 0.0, math.pi / 2], ["tau_y"], maps=MapVerdicts())
    assert len(calls) == 1


def test_kept_wirings_give_bit_identical_loops():
    """LinearLoops (a process's wirings, each sample's plant, rotors and controller put in
    by name) against closed_loop_matrices / loop_matrices wired afresh: bit for bit, for
    vehicles and controllers in any order (the first sample of a structure builds its
    wiring), with and without rotor lag, closed and open at a point; and the same row."""
    from qarm_ctrl.campaign.linear import LinearLoops
    from qarm_ctrl.controller import fast

    base = Design.paper("hover")
    p = base.params
    pinned = [p.I_x, p.I_y, p.I_z]
    designs = [base.replace("params.m_2", m, "params.I_y", p.I_y * f, "config.nominal_inertia",
                            pinned, "controller", c, "params.tau_m", tau)
               for m, f, c, tau in [(0.22, 1.0, "dob", 0.0), (0.4, 1.2, "dob", 0.0),
                                    (0.3, 0.8, "baseline", 0.0), (0.5, 1.1, "dob", 0.004),
                                    (0.25, 0.9, "dob", 0.002), (0.35, 1.3, "baseline", 0.0)]]
    loops = LinearLoops()
    for d in designs + designs[::-1]:
        ctrl = d.controller_blocks()
        for q1 in (-math.pi / 2, 1.0):
            got, want = loops.closed_loop(ctrl, q1), fast.closed_loop_matrices(ctrl, q1)
            assert (got.states, got.inputs, got.outputs) == (want.states, want.inputs,
                                                             want.outputs)
            for x, y in zip((got.A, got.B, got.C, got.D), (want.A, want.B, want.C, want.D),
                            strict=True):
                np.testing.assert_array_equal(x, y)
        for point in ("tau_y", "T"):
            got, want = loops.loop(point, ctrl, 1.0), fast.loop_matrices(point, ctrl, 1.0)
            for x, y in zip((got.A, got.B, got.C, got.D), (want.A, want.B, want.C, want.D),
                            strict=True):
                np.testing.assert_array_equal(x, y)
    assert all(w is not False for w in loops._wirings.values())   # every one was reused
    maps = MapVerdicts()
    d = designs[1]
    row = linear_prediction(d, [-math.pi / 2, 1.0], ["tau_y"], maps=maps, loops=loops)
    assert row == linear_prediction(d, [-math.pi / 2, 1.0], ["tau_y"], maps=maps)
