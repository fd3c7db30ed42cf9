"""Nonlinear simulation: two engines agree, small steps match the linear loops,
scenarios and results behave, and bad input gets one clear error."""

import json

import control
import numpy as np
import pytest

from qarm_ctrl import closed_loop
from qarm_ctrl.simulation import (
    SCENARIO_NAMES,
    SIGNALS,
    Scenario,
    compute_metrics,
    load_scenario,
    simulate,
)


@pytest.mark.parametrize("scenario", ["position-step", "torque-step"])
@pytest.mark.parametrize("controller", ["baseline", "dob"])
def test_fast_engine_matches_python_control(scenario, controller):
    # Same model, two integrators (own DP5 vs solve_ivp RK45) at tight tolerance.
    kw = dict(controller=controller, duration=2.0, rtol=1e-10, atol=1e-12)
    ref = simulate(scenario, engine="python-control", **kw)
    fast = simulate(scenario, engine="fast", **kw)
    np.testing.assert_array_equal(ref.t, fast.t)
    for name in ("x", "y", "z"):
        np.testing.assert_allclose(fast[name], ref[name], atol=1e-9)
    # (tau_y is the achieved torque on the body: the mixer's plus the external one.)
    for name in ("phi", "theta", "q1", "tau_y_cmd", "T", "tau_y", "omega_1", "tau_j", "ee_x"):
        np.testing.assert_allclose(fast[name], ref[name], atol=1e-7, rtol=1e-7)


def test_engines_agree_without_saturation():
    # saturate=False: the same unsaturating mixer in both engines, rotor speeds included.
    kw = dict(controller="baseline", duration=0.5, rtol=1e-10, atol=1e-12, saturate=False)
    ref = simulate("torque-step", engine="python-control", **kw)
    fast = simulate("torque-step", **kw)
    assert np.all(fast["omega_1"] > 300.0) and not np.any(fast["saturated"])
    for name in ("theta", "tau_y", "omega_1", "omega_2", "omega_3", "omega_4", "saturated"):
        np.testing.assert_allclose(fast[name], ref[name], atol=1e-7, rtol=1e-9)


def test_feedforward_engines_agree_under_a_force():
    kw = dict(controller="dob+feedforward", duration=2.0, rtol=1e-10, atol=1e-12,
              overrides={"force.start": [0.0, 0.2, 0.0], "force.end": [0.0, 0.4, 0.0],
                         "reference.velocity": [0.0, 0.0, 0.0]})
    ref = simulate("force-track", engine="python-control", **kw)
    fast = simulate("force-track", **kw)
    np.testing.assert_allclose(fast["y"], ref["y"], atol=1e-9)
    np.testing.assert_allclose(fast["fe_y"], ref["fe_y"], atol=1e-12)


def _linear(cl, inp, outputs, t, amplitude):
    sub = cl[[cl.output_labels.index(o) for o in outputs], cl.input_labels.index(inp)]
    return control.forced_response(sub, t, amplitude * np.ones_like(t)).outputs


@pytest.mark.parametrize("controller", ["baseline", "dob"])
def test_small_steps_match_the_linear_closed_loop(controller):
    # 1 cm position step and 0.01 N m torque step: the nonlinear responses must
    # equal the linear closed loop's to 1e-6 of their peaks (second-order terms are
    # ~theta^2 ~ 3e-6 here).
    cl = closed_loop(controller=controller)
    for scenario, inp, amp in (("position-step", "x_ref", 0.01),
                               ("torque-step", "tau_y_dis", 0.01)):
        r = simulate(scenario, controller=controller, duration=15.0)
        x_lin, th_lin = _linear(cl, inp, ["x", "theta"], r.t, amp)
        assert np.max(np.abs(r["x"] - x_lin)) < 1e-6 * np.max(np.abs(x_lin))
        assert np.max(np.abs(r["theta"] - th_lin)) < 1e-6 * np.max(np.abs(th_lin))


def test_hover_is_an_equilibrium_of_the_closed_loop():
    r = simulate("hover-arm", controller="dob", duration=5.0, overrides={"arm.ddq1": 0.0})
    for name in ("x", "y", "phi", "theta", "psi"):
        assert np.max(np.abs(r[name] - (r[f"{name}_ref"] if f"{name}_ref" in r.signals
                                         else 0.0))) < 1e-9   # round-off only
    assert np.max(np.abs(r["z"] - 5.0)) < 1e-9


def test_observer_reduces_the_hover_arm_drift():
    # The paper's headline claim, on a 60 s slice of scenario 1: the observer cuts
    # the RMS x error (the full 200 s comparison is `qarm-ctrl reproduce`).
    base = simulate("hover-arm", controller="baseline", duration=60.0)
    dob = simulate("hover-arm", controller="dob", duration=60.0)
    assert dob.metrics["rms_x_error"] < 0.5 * base.metrics["rms_x_error"]
    # The imposed joint motion is followed exactly: q1 = q1(0) + ddq1 t^2 / 2.
    np.testing.assert_allclose(dob["q1"], -np.pi / 2 + 0.5 * 0.005 * dob.t**2, atol=1e-9)


def test_divergence_stops_the_run_and_keeps_the_histories(tmp_path):
    r = simulate("torque-step", controller="baseline", duration=20.0,
                 overrides={"disturbance.torque": [0.0, 50.0, 0.0]}, saturate=False)
    assert r.diverged and r.diverged_at < 20.0
    # The paper's theta_d = arctan(ax/(az + g)) jumps by pi when az + g changes sign,
    # so such a run may end as a collapsed step instead: either way it stops there.
    assert " at t = " in r.message and "pitch" in r.message
    # It stops at the first sample past the bound (80 degrees), not later or earlier.
    assert np.degrees(np.abs(r["theta"][-1])) > 80.0
    assert np.degrees(np.max(np.abs(r["theta"][:-1]))) < 80.0
    assert np.all(np.diff(r.t) > 0) and np.all(np.isfinite(r["theta"]))
    paths = r.save(tmp_path)
    assert {p.suffix for p in paths} == {".json", ".csv", ".npz"}
    assert not list(tmp_path.glob(".*"))        # no temporary files left behind


def test_result_export_round_trip(tmp_path):
    r = simulate("position-step", controller="dob", duration=1.0)
    assert set(r.signals) == set(SIGNALS)
    paths = {p.suffix: p for p in r.save(tmp_path)}
    data = json.loads(paths[".json"].read_text())
    np.testing.assert_allclose(data["signals"]["x"], r["x"])
    assert data["metrics"]["rms_x_error"] == r.metrics["rms_x_error"]
    npz = np.load(paths[".npz"])
    np.testing.assert_array_equal(npz["theta"], r["theta"])
    header = paths[".csv"].read_text().splitlines()[0].split(",")
    assert [h.split(" [")[0] for h in header[:3]] == ["t", "x", "y"]   # (units follow)
    with pytest.raises(KeyError, match="no signal 'thetta'"):
        r["thetta"]
    assert np.asarray(r.plot().axes).size      # a Figure's list or a ControlPlot's array


def test_metrics_against_hand_values():
    t = np.linspace(0, 10, 100001)
    s = {name: np.zeros_like(t) for name in SIGNALS}
    s["x"] = 0.3 * np.sin(2 * np.pi * t)               # RMS 0.3/sqrt(2)
    s["theta"] = np.radians(2.0) * np.cos(t)
    s["tau_x_cmd"], s["tau_y_cmd"] = 0.3 * np.ones_like(t), 0.4 * np.ones_like(t)
    s["omega_1"] = np.full_like(t, 400.0)
    s["saturated"][t < 1.0] = 1.0
    m = compute_metrics(t, s, omega_max=700.0, diverged_at=None)
    assert m["rms_x_error"] == pytest.approx(0.3 / np.sqrt(2), rel=1e-4)
    assert m["max_abs_x_error"] == pytest.approx(0.3, rel=1e-6)
    assert m["max_abs_pitch_deg"] == pytest.approx(2.0, rel=1e-9)
    assert m["rms_torque"] == pytest.approx(0.5) and m["peak_torque"] == pytest.approx(0.5)
    assert m["peak_rotor_speed"] == 400.0
    assert m["saturation_time"] == pytest.approx(1.0, abs=1e-3)


def test_scenarios_ship_and_round_trip():
    assert {"hover-arm", "force-track", "position-step", "torque-step"} <= set(SCENARIO_NAMES)
    hover = load_scenario("hover-arm")
    assert hover.duration == 200.0 and hover.ddq1 == 0.005
    assert hover.reference_position == (0.0, 0.0, 5.0) and hover.gains == "paper-hover"
    force = load_scenario("force-track")
    assert force.reference_velocity == (0.0, 0.1, 0.0) and force.gains == "paper-force"
    np.testing.assert_allclose(force.force([0.0, 200.0])[1], [0.001, 0.2])
    assert Scenario.from_dict(force.to_dict(), source="x") == force
    assert force.with_overrides({"arm.q1": 0.0}).q1 == 0.0


def test_bad_input_gets_one_clear_error(tmp_path):
    with pytest.raises(ValueError,
                       match=r"unknown scenario 'hover'; available: contact-push, force-track"):
        simulate("hover")
    with pytest.raises(ValueError, match=r"unknown controller 'pid'; available: baseline"):
        simulate("hover-arm", controller="pid")
    with pytest.raises(ValueError, match=r"unknown engine 'rk4'"):
        simulate("hover-arm", engine="rk4")
    with pytest.raises(ValueError, match=r"cannot set 'arm.speed': allowed keys are"):
        simulate("hover-arm", overrides={"arm.speed": 1.0})
    with pytest.raises(ValueError, match=r"duration = -1: must be a positive number"):
        simulate("hover-arm", duration=-1)
    bad = tmp_path / "s.toml"
    bad.write_text('name = "s"\n[arm]\nq2 = 1.0\n')
    with pytest.raises(ValueError, match=r"unknown key arm.q2; allowed in \[arm\]: q1"):
        load_scenario(bad)
    bad.write_text('name = "s"\nweather = 3\n')
    with pytest.raises(ValueError, match=r"unknown scenario key 'weather'"):
        load_scenario(bad)
    bad.write_text('name = "s"\ncontrollers = ["mpc"]\n')
    with pytest.raises(ValueError, match=r"controller 'mpc' unknown; available: baseline"):
        load_scenario(bad)


def test_sampled_controller_converges_to_the_continuous_one():
    # ZOH sampling of the same blocks: the deviation from the continuous loop is
    # first order in the sample time (halving Ts roughly halves it).
    cont = simulate("position-step", controller="dob", duration=5.0)
    errs = []
    for Ts in (2e-3, 1e-3):
        r = simulate("position-step", controller="dob", duration=5.0, sample_time=Ts)
        np.testing.assert_allclose(r.t, cont.t, atol=1e-9)
        errs.append(np.max(np.abs(r["x"] - cont["x"])))
    assert errs[1] < errs[0] < 1e-3 * 0.01 * 10          # << the 1 cm step
    assert 1.6 < errs[0] / errs[1] < 2.4
    delayed = simulate("position-step", controller="dob", duration=5.0, sample_time=1e-3,
                       computation_delay=True)
    assert np.max(np.abs(delayed["x"] - cont["x"])) > errs[1]   # a delay costs more


def test_slow_sampling_destabilises_the_attitude_loop():
    # The torque-point delay margin is ~6 ms with the derivative on the error
    # (docs/analysis.md); a 20 ms ZOH adds ~10 ms of lag: the loop diverges.
    r = simulate("position-step", controller="dob", duration=20.0, sample_time=0.02)
    assert r.diverged


def test_sampling_options_are_validated():
    with pytest.raises(ValueError, match="engine='fast' only"):
        simulate("position-step", sample_time=1e-3, engine="python-control")
    with pytest.raises(ValueError, match="computation_delay needs a sample_time"):
        simulate("position-step", computation_delay=True)
    with pytest.raises(ValueError, match="sample_time = 0"):
        simulate("position-step", sample_time=0)


def test_a_shortened_run_is_the_start_of_the_full_one():
    # The force ramps at the scenario's rate whatever the run's duration.
    full = load_scenario("force-track")
    for short in (full.replace(duration=20.0), full.with_overrides({"duration": 20.0})):
        np.testing.assert_allclose(short.force([20.0])[:, 0], full.force([20.0])[:, 0])
    r = simulate("force-track", controller="baseline", duration=20.0)
    assert r["fe_y"][-1] == pytest.approx(0.001 + 0.199 * 20.0 / 200.0)


def test_output_times_do_not_change_the_solution():
    # Dense output: the steps land only on controller samples and at the end, so the
    # output grid does not shorten them.  A 4x finer grid takes the same steps and
    # gives, at the shared times, the same signals to round-off.
    coarse = simulate("torque-step", controller="dob", duration=5.0, output_dt=0.02)
    fine = simulate("torque-step", controller="dob", duration=5.0, output_dt=0.005)
    assert fine.meta["accepted_steps"] == coarse.meta["accepted_steps"] > 100
    np.testing.assert_allclose(fine.t[::4], coarse.t, rtol=0, atol=1e-12)
    for name in ("x", "theta", "wy", "tau_y_cmd", "omega_1", "tau_j"):
        scale = np.abs(coarse[name]).max()
        np.testing.assert_allclose(fine[name][::4], coarse[name], rtol=0, atol=1e-11 * scale)


def test_progress_reports_advance_and_do_not_change_the_run():
    # With a callback the run goes in 50 chunks (a step lands on each chunk's end and
    # the next chunk keeps the step size): same trajectory at the tolerance's level.
    calls = []
    plain = simulate("hover-arm", controller="dob", duration=20.0)
    chunked = simulate("hover-arm", controller="dob", duration=20.0,
                       progress=lambda t, t_end: calls.append((t, t_end)))
    assert len(calls) == 50 and calls[-1] == (20.0, 20.0)
    assert all(np.diff([c[0] for c in calls]) > 0)
    # 47 extra steps (accepted + rejected) over 50 landings; 117 when each chunk
    # restarted at 1 ms.
    steps = {k: r.meta["accepted_steps"] + r.meta["rejected_steps"]
             for k, r in (("plain", plain), ("chunked", chunked))}
    assert 0 <= steps["chunked"] - steps["plain"] < 80
    np.testing.assert_allclose(chunked["x"], plain["x"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(chunked["theta"], plain["theta"], rtol=0, atol=1e-10)


def test_a_right_hand_side_that_blows_up_is_a_divergence_not_a_stall():
    # A stage that overflows gives a non-finite error estimate: no step size passes the
    # test, so the run must stop as diverged at once, not spend the step budget.
    r = simulate("torque-step", controller="baseline", duration=5.0, saturate=False,
                 overrides={"disturbance.torque": [0.0, 1e200, 0.0]})
    assert r.diverged and r.meta["rejected_steps"] < 10
    assert "right-hand side is not finite" in r.message


@pytest.mark.parametrize("sample_time", [None, 0.01])
def test_a_spent_step_budget_stops_with_increasing_times(sample_time):
    for max_steps in (1, 4, 17, 39):
        r = simulate("position-step", duration=0.3, max_steps=max_steps,
                     sample_time=sample_time)
        assert np.all(np.diff(r.t) > 0), (max_steps, r.t[-3:])
        if r.meta["status"] == 3:
            assert "step budget of" in r.message and r.t[-1] < 0.3
            assert r.meta["accepted_steps"] + r.meta["rejected_steps"] == max_steps
            assert np.all(np.isfinite(r["x"]))


def test_dense_output_is_fourth_order_accurate():
    # Shampine's continuous extension on y' = A y, against the exact solution: one DP5
    # step from y0 with the engine's tableau, the interpolant at interior points.  Its
    # error is O(h^5) per step (a cubic Hermite interpolant, _D = 0, gives O(h^4)).
    from scipy.linalg import expm

    from qarm_ctrl.simulation.engine import _A, _C, _dense_output

    A = np.array([[-0.5, 2.0], [-2.0, -0.5]])
    y0 = np.array([1.0, 0.3])
    errs = []
    for h in (0.1, 0.05, 0.025):
        K = np.zeros((7, 2))
        K[0] = A @ y0
        for s in range(1, 7):
            K[s] = A @ (y0 + h * _A[s, :s] @ K[:s])
        y1 = y0 + h * _A[6, :6] @ K[:6]
        assert _C[6] == 1.0
        worst = 0.0
        for th in (0.25, 0.5, 0.8):
            out = np.empty(2)
            _dense_output(y0, y1, K, h, th, out)
            worst = max(worst, np.max(np.abs(out - expm(A * th * h) @ y0)))
        errs.append(worst)
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 26) & (ratios < 40)), ratios      # 2^5 = 32
    assert errs[-1] < 1e-8


def test_a_run_too_large_for_memory_is_refused_before_it_starts():
    # issue 11: duration = 1e9 died in numpy (_ArrayMemoryError, 373 GiB).
    import subprocess
    import sys
    import time

    from qarm_ctrl.simulation.engine import history_limit

    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"duration = 1e\+09 s at output_dt = 0.02 s: the "
                       r"histories would take .* TiB .* more than the limit of"):
        simulate("hover-arm", duration=1e9)
    with pytest.raises(ValueError, match=r"output_dt = 1e-07 s"):
        simulate("hover-arm", output_dt=1e-7)
    assert time.perf_counter() - start < 5.0        # refused, not attempted
    assert 0 < history_limit() <= 8 * 2**30
    run = subprocess.run([sys.executable, "-m", "qarm_ctrl", "simulate", "hover-arm",
                          "--duration", "1e9"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert "more than the limit of" in run.stderr and len(run.stderr.strip().splitlines()) == 1


_INTEGRALS = ("rms_x_error", "rms_y_error", "rms_z_error", "rms_torque", "control_energy",
              "saturation_time")
_PEAK_METRICS = ("max_abs_x_error", "max_abs_y_error", "max_abs_z_error", "max_abs_roll_deg",
                 "max_abs_pitch_deg", "peak_torque", "peak_rotor_speed")


def test_metrics_come_from_the_integrator_not_the_output_grid():
    # issue 12 item 5: rms_torque moved 0.375 -> 0.215 N m between output_dt 0.02 and
    # 0.001 s on force-track (the t = 0 derivative kick sampled or not).  Quadrature
    # states leave the steps unchanged, and the steps do not depend on the grid.
    kw = dict(controller="baseline", duration=3.0)
    coarse = simulate("force-track", output_dt=0.02, **kw)
    fine = simulate("force-track", output_dt=0.001, **kw)
    assert coarse.meta["metrics_from"] == "integrator"
    assert coarse.metrics["saturation_time"] > 0.005         # the kick saturates the rotors
    for name in _INTEGRALS + _PEAK_METRICS:
        assert coarse.metrics[name] == pytest.approx(fine.metrics[name], rel=1e-6), name
    # Independent check: the trapezoid rule on a fine grid (1e-5 s over the kick and
    # its saturation, where the integrands change fastest) gives the same integrals.
    short = dict(controller="baseline", duration=0.05)
    r = simulate("force-track", output_dt=1e-5, **short)
    tau2 = r["tau_x_cmd"] ** 2 + r["tau_y_cmd"] ** 2 + r["tau_z_cmd"] ** 2
    assert r.metrics["control_energy"] == pytest.approx(np.trapezoid(tau2, r.t), rel=1e-4)
    ey2 = (r["y"] - r["y_ref"]) ** 2
    assert r.metrics["rms_y_error"] ** 2 * 0.05 == pytest.approx(np.trapezoid(ey2, r.t),
                                                                 rel=1e-6)
    # The flag switches once each way: the rectangle rule is within a sample of it.
    assert abs(r.metrics["saturation_time"] - np.sum(r["saturated"] > 0.5) * 1e-5) < 2e-5
    assert r.metrics["peak_torque"] >= np.max(np.sqrt(tau2)) - 1e-12


def test_peaks_are_found_between_the_samples():
    # A 1 s output grid misses the pitch extremum of a 1 cm step by a factor 4; the
    # peak metrics are the continuous extension's.  A 1 ms grid still misses it by
    # 1.3e-5 (measured), a 0.1 ms grid by 6e-8: the peak is that grid's to 1e-6.
    kw = dict(controller="baseline", duration=6.0)
    sparse = simulate("position-step", output_dt=1.0, **kw)
    dense = simulate("position-step", output_dt=1e-4, **kw)
    theta_dense = np.degrees(np.max(np.abs(dense["theta"])))
    assert np.degrees(np.max(np.abs(sparse["theta"]))) < 0.5 * theta_dense
    for name in ("max_abs_pitch_deg", "max_abs_x_error", "peak_torque"):
        assert sparse.metrics[name] == pytest.approx(dense.metrics[name], rel=1e-6), name
    assert sparse.metrics["max_abs_pitch_deg"] == pytest.approx(theta_dense, rel=1e-6)
    assert sparse.metrics["max_abs_pitch_deg"] >= theta_dense


def test_python_control_engine_reports_progress():
    """The python-control engine (which once ran > 400 s silently) calls progress as it
    integrates, monotonically, up to the end of the run."""
    seen = []
    simulate("torque-step", controller="dob", duration=0.5, engine="python-control",
             progress=lambda t, t_end: seen.append((t, t_end)))
    assert len(seen) >= 10
    times = [t for t, _ in seen]
    assert times == sorted(times) and seen[-1][1] == 0.5 and times[-1] > 0.45
