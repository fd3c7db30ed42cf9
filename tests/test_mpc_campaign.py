"""Campaigns with the MPC (issue 16, part 2, item 2).

A campaign lists ``"mpc"`` among its controllers: each sample's nonlinear run flies the
MPC through the engine's hook, its prediction model the nominal vehicle when the campaign
pins the nominal model; the linear columns come from the unconstrained law on the
sample's plant.  Checked against the same runs rebuilt by hand and against the design's
own survey.
"""

import math
from concurrent.futures import ThreadPoolExecutor

import pytest

from qarm_ctrl.campaign import load_campaign, run_campaign, wilson_interval
from qarm_ctrl.campaign.run import MPC_COLUMNS, evaluate_sample
from qarm_ctrl.design import Design
from qarm_ctrl.mpc.simulate import simulate_mpc

TEXT = """
name = "mpc-quick"
design = "paper-hover"
scenario = "torque-step"
controllers = ["dob", "mpc"]
samples = 3
seed = 5
plan = "lhs"
nominal_model = "{model}"
metrics = ["rms_x_error", "max_abs_pitch_deg"]
[simulate]
duration = 1.0
[linear]
q1 = [-90.0, 0.0]
points = ["tau_y", "ax"]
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
[requirements]
max_abs_pitch_deg = {{ max = 0.5 }}
"""


def campaign(model="pinned"):
    return load_campaign(text=TEXT.format(model=model), source="mpc-quick.toml")


def test_campaign_runs_the_mpc_next_to_the_pid(tmp_path):
    c = campaign()
    with ThreadPoolExecutor(1) as ex:
        r = run_campaign(c, ex, out=tmp_path)
    df = r.to_pandas()
    assert (df["status"] == "ok").all(), df["error"].tolist()
    mpc, dob = df[df.controller == "mpc"], df[df.controller == "dob"]
    assert len(mpc) == 3 and len(dob) == 3
    assert (mpc["mpc_steps"] == 101).all() and mpc["mpc_solve_median_s"].gt(0).all()
    assert dob[list(MPC_COLUMNS)].isna().all().all()
    # The MPC's rows: stable linear loops, margins at its point, none at 'ax'.
    assert mpc["lin_stable"].all() and (mpc["lin_max_real_pole"] < 0).all()
    assert mpc["lin_tau_y_phase_margin"].gt(30).all()
    assert mpc["lin_ax_phase_margin"].isna().all() and mpc["lin_ax_passed"].isna().all()
    # Yields with Wilson intervals, per controller.
    y = next(y for y in r.yields() if y.controller == "mpc" and y.requirement == "all")
    n_pass = int(mpc["passed"].sum())
    assert (y.passed, y.n) == (n_pass, 3)
    assert (y.low, y.high) == pytest.approx(wilson_interval(n_pass, 3))


def test_pinned_model_is_the_nominal_vehicle_and_sampled_the_sample():
    rows, runs = {}, {}
    values = campaign().sample_table()[1]
    for model in ("pinned", "sampled"):
        c = campaign(model)
        rows[model] = evaluate_sample(c, 1, "mpc", values)
        assert rows[model]["status"] == "ok", rows[model]["error"]
        ctx = c.context(values, "mpc")
        nominal = c.nominal_context("mpc").design
        plant = ctx.design
        law = plant.replace(params=nominal.params) if model == "pinned" else plant
        runs[model] = simulate_mpc(c.scenario, law.mpc_controller(), design=plant,
                                   duration=1.0)
        assert rows[model]["rms_x_error"] == runs[model].metrics["rms_x_error"]
        # The linear columns: the sampled-model law is the design's own survey.
        if model == "sampled":
            s = plant.survey(points=["tau_y"], arm_angles_deg=[-90.0, 0.0])
            worst = min(r.pm_deg for r in s)
            assert rows[model]["lin_tau_y_phase_margin"] == pytest.approx(worst, rel=1e-9)
    # The vehicle differs from the nominal one, so the two models fly differently.
    assert rows["pinned"]["rms_x_error"] != rows["sampled"]["rms_x_error"]
    assert not math.isclose(rows["pinned"]["lin_tau_y_phase_margin"],
                            rows["sampled"]["lin_tau_y_phase_margin"], rel_tol=1e-6)


def test_an_mpc_design_campaign_and_its_controllers():
    with pytest.raises(ValueError, match="controllers: 'lqr' unknown; allowed: .*mpc"):
        load_campaign(text=TEXT.format(model="pinned").replace(
            'controllers = ["dob", "mpc"]', 'controllers = ["mpc", "lqr"]'),
            source="mpc-quick.toml")
    # An MPC design's [mpc] table is the campaign's MPC (here the offset-free one).
    d = Design(controller="mpc").replace("mpc.disturbance", "augmented")
    c = load_campaign(text=TEXT.format(model="pinned"), source="mpc-quick.toml", design=d)
    row = evaluate_sample(c, 0, "mpc", c.sample_table()[0])
    assert row["status"] == "ok" and row["mpc_steps"] == 101
    assert c.nominal_context("mpc").design.mpc.disturbance == "augmented"


def test_computation_delay_loop_is_python_controls_interconnection():
    # The campaign's linear prediction with simulate.computation_delay: the law's wrench
    # reaches the plant one sample late.  Independent assembly with python-control:
    # plant (wrench inputs) after a one-sample delay block, the law's state feedback
    # closed around them with positive sign (its output is the wrench itself).
    import control
    import numpy as np

    from qarm_ctrl.mpc.analysis import closed_loop_matrix, discrete_plant, lti_system

    mpc = Design(controller="mpc", mpc=Design().mpc.replace(disturbance="augmented")
                 ).mpc_controller()
    Ts = mpc.config.sample_time
    G = discrete_plant(mpc, 0.0)
    G = control.ss(G.A, np.asarray(G.B)[:, :4], G.C, np.asarray(G.D)[:, :4], Ts)
    K = lti_system(mpc)
    K = control.ss(K.A, np.asarray(K.B)[:, :12], K.C, np.asarray(K.D)[:, :12], Ts)
    delay = control.ss(np.zeros((4, 4)), np.eye(4), np.eye(4), np.zeros((4, 4)), Ts)
    ref = np.sort_complex(control.feedback(control.series(delay, G), K, sign=1).poles())
    ours = np.sort_complex(np.linalg.eigvals(closed_loop_matrix(mpc, 0.0, delay=True)))
    assert ours.size == ref.size
    assert np.abs(ours).max() == pytest.approx(np.abs(ref).max(), abs=1e-9)
    assert np.allclose(np.sort(np.abs(ours)), np.sort(np.abs(ref)), atol=1e-8)
    # and the delay costs margin: the undelayed loop's spectral radius is smaller
    assert np.abs(np.linalg.eigvals(closed_loop_matrix(mpc, 0.0))).max() < np.abs(ours).max()


def test_rerun_flies_the_sample_as_the_campaign_did():
    from qarm_ctrl.campaign.run import simulate_sample

    c = campaign()
    values = c.sample_table()[2]
    row = evaluate_sample(c, 2, "mpc", values)
    r = simulate_sample(c, values, "mpc")
    assert r.metrics["rms_x_error"] == row["rms_x_error"]
    assert simulate_sample(c, values, "dob").metrics["rms_x_error"] == \
        evaluate_sample(c, 2, "dob", values)["rms_x_error"]
