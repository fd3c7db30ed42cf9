"""The sensors and estimators in the simulation (issue 12 items 2-3, docs/simulation.md
§1.7): the compiled engine's sensing stage checked against independent computations --
the measurements against the true state plus each sensor's own stream (drawn here, by
SensorSuite.stream) and the model's own state derivative; the estimates against the
Python filters (ComplementaryFilter.run, PositionKalmanFilter.run) stepping on those
measurements; the noise's standard deviation against its density; and the samples'
independence of the integrator's steps and output grid.
"""

import math

import numpy as np
import pytest

from qarm_ctrl.controller.digital import DigitalConfig
from qarm_ctrl.model.coupled import STATE_NAMES, prescribed_state_derivative
from qarm_ctrl.model.kinematics import rotation_zyx
from qarm_ctrl.params import QuadArmParams
from qarm_ctrl.sensing.config import EstimatorConfig
from qarm_ctrl.sensing.estimators import world_acceleration
from qarm_ctrl.sensing.sensors import SensorSuite, white_noise_std
from qarm_ctrl.simulation.engine import simulate
from qarm_ctrl.simulation.sensing_loop import SENSING_SIGNALS

DIGITAL = DigitalConfig(attitude_rate=500.0, position_rate=250.0, estimation="estimators")
#: The realistic rotor lag: the wrench is then a function of the rotor states, so it is
#: continuous and the recorded wrench at a tick is the one the accelerometer saw.
LAGGED = QuadArmParams(tau_m=0.025)
DURATION = 1.0


@pytest.fixture(scope="module")
def run():
    """position-step with rotor lag, 500/250 Hz, estimators, every base tick recorded."""
    suite = SensorSuite(seed=3)
    r = simulate("position-step", params=LAGGED, digital=DIGITAL, sensors=suite,
                 duration=DURATION, output_dt=1e-3)
    assert r.message == "completed"
    return r, suite


def _ticks(r, base=1000.0):
    k = np.rint(r.t * base).astype(int)
    assert np.allclose(k / base, r.t, atol=1e-12) and np.all(np.diff(k) == 1)
    return k


def test_recorded_signals_and_meta(run):
    r, suite = run
    for s in SENSING_SIGNALS:
        assert r[s].shape == r.t.shape
    assert r.meta["sensing"]["base_rate"] == 1000.0
    assert r.meta["sensing"]["fix_delay_ticks"] == 10
    # no fix has arrived before the first one's latency (10 ms)
    assert np.all(np.isnan(r["x_fix"][r.t < 0.01 - 1e-9]))
    assert np.all(np.isfinite(r["x_fix"][r.t >= 0.01 - 1e-9]))
    d = r.to_dict()
    assert d["units"]["phi_hat"] == "rad" and d["units"]["fx_acc"] == "m/s^2"


def test_measurements_are_the_true_state_plus_the_streams_errors(run):
    """Gyro, heading, fix and encoder from the recorded true state and the sensor's own
    stream (drawn again here); the accelerometer from the model's own derivative."""
    r, suite = run
    k = _ticks(r)
    X = np.column_stack([r[s] for s in STATE_NAMES])
    gyro = suite.stream("gyro", DURATION)
    w_true = X[:, 9:12]
    meas = np.column_stack([r[f"w{a}_gyro"] for a in "xyz"])
    assert np.max(np.abs(meas - (w_true + gyro.errors[k]))) < 1e-12
    # heading: every 20 ticks, held
    head = suite.stream("heading", DURATION)
    j = k // 20
    psi_at = X[j * 20, 5]
    expect = np.pi - np.mod(np.pi - (psi_at + head.errors[j]), 2 * np.pi)
    assert np.max(np.abs(r["psi_heading"] - expect)) < 1e-12
    # encoder: the quantised angle
    lsb = suite.encoder.lsb
    assert np.max(np.abs(r["q1_enc"] - lsb * np.floor(X[:, 12] / lsb + 0.5))) < 1e-12
    # the fix: taken every 10 ticks, arriving 10 ticks later
    fix = suite.stream("position", DURATION)
    arrived = k >= 10
    jf = (k[arrived] - 10) // 10
    taken = X[jf * 10, 0:3] + fix.errors[jf]
    got = np.column_stack([r[f"{a}_fix"] for a in "xyz"])[arrived]
    assert np.max(np.abs(got - taken)) < 1e-12
    # accelerometer: R^T (dv/dt + g e3), dv/dt from the model at the tick (k >= 1;
    # k = 0: the vehicle at rest before the run, f = R^T g e3)
    p = LAGGED
    acc = suite.stream("accel", DURATION)
    U = np.column_stack([r[s] for s in ("T", "tau_x", "tau_y", "tau_z", "ddq1",
                                         "fe_x", "fe_y", "fe_z")])
    f_meas = np.column_stack([r[f"f{a}_acc"] for a in "xyz"])
    worst = 0.0
    for i in range(0, len(k), 7):
        R = rotation_zyx(*X[i, 3:6])
        if k[i] == 0:
            vdot = np.zeros(3)
        else:
            xdot, _ = prescribed_state_derivative(X[i], U[i], p)
            vdot = xdot[6:9]
        f = R.T @ (vdot + [0.0, 0.0, p.g]) + acc.errors[k[i]]
        worst = max(worst, float(np.max(np.abs(f - f_meas[i]))))
    assert worst < 1e-9, worst


def test_estimates_equal_the_python_filters_on_the_same_samples(run):
    """The compiled filters in the loop = ComplementaryFilter.run and
    PositionKalmanFilter.run on the recorded samples (1e-9)."""
    r, suite = run
    k = _ticks(r)
    cf, kf = EstimatorConfig().build(suite, g=LAGGED.g)
    u = np.column_stack([r[s] for s in ("wx_gyro", "wy_gyro", "wz_gyro", "fx_acc", "fy_acc",
                                         "fz_acc", "psi_heading")])
    X0 = np.array([r[s][0] for s in STATE_NAMES])
    xs, ys = cf.run(np.concatenate([X0[3:6], np.zeros(3)]), u)
    hats = np.column_stack([r[s] for s in ("phi_hat", "theta_hat", "psi_hat", "wx_hat",
                                            "wy_hat", "wz_hat")])
    assert np.max(np.abs(ys - hats)) < 1e-9
    a = np.array([world_acceleration(u[i, 3:6], xs[i, 0:3], LAGGED.g) for i in range(len(k))])
    fix = suite.stream("position", DURATION)
    X = np.column_stack([r[s] for s in ("x", "y", "z")])
    n_fix = len(range(0, len(k), 10))
    fixes = X[0:len(k):10] + fix.errors[:n_fix]
    out = kf.run(kf.initial_state(X0[0:3]), a, fixes)
    pos = np.column_stack([r[s] for s in ("x_hat", "y_hat", "z_hat")])
    vel = np.column_stack([r[s] for s in ("vx_hat", "vy_hat", "vz_hat")])
    assert np.max(np.abs(out[:, :, 0] - pos)) < 1e-9
    assert np.max(np.abs(out[:, :, 1] - vel)) < 1e-9
    # and the estimates track the truth (the run is a 1 cm step)
    assert np.max(np.abs(pos - X)) < 5e-3


def test_gyro_noise_sigma_and_independence_of_the_integrator():
    """The recorded gyro's white error has sigma = n sqrt(f_s/2) (within 4 standard
    errors of the estimate), and the samples' errors do not move with rtol or
    output_dt (to round-off)."""
    suite = SensorSuite(seed=11)
    runs = [simulate("torque-step", digital=DIGITAL, sensors=suite, duration=2.0,
                     output_dt=dt, rtol=rtol, atol=atol)
            for dt, rtol, atol in ((1e-3, 1e-8, 1e-10), (5e-4, 1e-13, 1e-15))]
    errs = []
    for r in runs:
        keep = np.isclose(np.rint(r.t * 1000) / 1000, r.t, atol=1e-12)
        k = np.rint(r.t[keep] * 1000).astype(int)
        e = np.column_stack([r[f"w{a}_gyro"][keep] - r[f"w{a}"][keep] for a in "xyz"])
        errs.append((k, e))
    (k0, e0), (k1, e1) = errs
    assert np.array_equal(k0, k1) and k0.size == 2001
    assert np.max(np.abs(e0 - e1)) < 1e-12
    # (each run lands on every 1 ms tick; its states move with rtol at round-off
    # level only, the errors not at all: they are drawn per sample, up front)
    stream = suite.stream("gyro", 2.0)
    white = e0 - stream.bias[k0]
    sigma = white_noise_std(suite.gyro.noise_density, suite.gyro.rate)
    n = white.size
    assert abs(white.std() / sigma - 1.0) < 4.0 / math.sqrt(2 * n)


def test_bad_input_names_the_key():
    with pytest.raises(ValueError, match=r"digital\.estimation.*python-control"):
        simulate("torque-step", digital=DigitalConfig(estimation="estimators"), duration=0.01,
                 engine="python-control")
    with pytest.raises(ValueError, match=r"sensors\.heading\.rate"):
        simulate("torque-step", digital=DIGITAL, duration=0.01,
                 sensors={"heading.rate": 300.0})
    with pytest.raises(ValueError, match=r"digital\.attitude_rate"):
        simulate("torque-step", duration=0.01, digital=DigitalConfig(
            attitude_rate=300.0, estimation="estimators"))
    with pytest.raises(ValueError, match=r"sensors\.accel\.rate"):
        simulate("torque-step", digital=DIGITAL, duration=0.01,
                 sensors={"accel.rate": 500.0})
    with pytest.raises(ValueError, match=r"sensors\.position\.latency"):
        simulate("torque-step", digital=DIGITAL, duration=0.01,
                 sensors={"position.latency": 0.0105})
    with pytest.raises(ValueError, match="sensor_errors"):
        simulate("torque-step", duration=0.01, sensor_errors=False)


def test_python_control_engine_runs_the_same_sampled_loop():
    """The python-control engine's loop (Python sensors and filters, the controller
    blocks by control.sample_system, the plant side by input_output_response tick by
    tick) against the compiled one: every recorded signal to 1e-8 of its peak
    excursion, rotor lag, 500/250 Hz with a computation delay, default sensor errors."""
    digital = DigitalConfig(attitude_rate=500.0, position_rate=250.0, computation_delay=True,
                            estimation="estimators")
    suite = SensorSuite(seed=5)
    kw = dict(params=LAGGED, digital=digital, sensors=suite, duration=0.3, output_dt=2e-3,
              rtol=1e-10, atol=1e-12)
    fast = simulate("position-step", **kw)
    ref = simulate("position-step", engine="python-control", **kw)
    assert fast.message == ref.message == "completed"
    assert np.allclose(fast.t, ref.t, atol=1e-12)
    worst = {}
    for name in fast.signals:
        a, b = fast[name], ref[name]
        ok = np.isfinite(a) & np.isfinite(b)
        assert np.array_equal(ok, np.isfinite(a)), name
        if not ok.any():
            continue
        scale = max(np.ptp(a[ok]), 1e-12 * max(1.0, np.max(np.abs(a[ok]))), 1e-300)
        worst[name] = float(np.max(np.abs(a[ok] - b[ok])) / scale)
    bad = {k: v for k, v in worst.items() if v > 1e-8}
    assert not bad, bad
    assert ref.meta["ticks"] == 301


@pytest.mark.slow          # (27 s at load 5: four lifted loops)
def test_realistic_hover_design_and_scenario():
    """The shipped design and scenario: they load and fly (2 s); the linear analysis the
    design file's header cites -- with the design's gains the lifted 500/100 Hz loop
    (true state) and the continuous loop with the continuous estimators are stable at
    every 15 degrees of arm angle, and the sampled loop with the estimators at -90 and
    +90 degrees, while the paper's Table 3 gains with the same rotor lag are not at
    q1 = +90 degrees (continuous, and sampled with the estimators: spectral radius 1.165
    per 20 ms, measured)."""
    from pathlib import Path

    from qarm_ctrl.design import Design
    from qarm_ctrl.simulation.scenarios import load_scenario

    root = Path(__file__).resolve().parents[1]
    d = Design.from_toml(root / "designs" / "realistic-hover.toml")
    assert (d.params.tau_m, d.digital.attitude_rate, d.digital.position_rate) == (
        0.025, 500.0, 100.0)
    assert d.digital.uses_estimators and Design.from_toml_string(d.to_toml()) == d
    sc = load_scenario("realistic-hover")
    assert sc.duration == 200.0 and sc.name == "realistic-hover"
    r = d.simulate("realistic-hover", duration=2.0)
    assert r.message == "completed" and "theta_hat" in r.signals
    angles = np.radians(np.arange(-180.0, 180.0, 15.0))
    truth = d.replace("digital.estimation", "true-state")
    rho = [np.max(np.abs(np.linalg.eigvals(np.asarray(truth.closed_loop(float(q)).A))))
           for q in angles]
    assert max(rho) < 1.0
    # the sampled loop with the estimators (lifted over 20 ms; 2-3 s each: two angles,
    # the hanging arm, where its spectral radius is largest, and +90 degrees)
    for q in (-math.pi / 2, math.pi / 2):
        A = np.asarray(d.closed_loop(q).A)
        assert np.max(np.abs(np.linalg.eigvals(A))) < 1.0
    cont = d.replace("digital.attitude_rate", 0.0, "digital.position_rate", 0.0)
    re = [np.max(np.linalg.eigvals(np.asarray(cont.closed_loop(float(q)).A)).real)
          for q in angles]
    assert max(re) < 0.0
    paper = Design.paper("hover").replace("params.tau_m", 0.025)
    assert np.max(np.linalg.eigvals(np.asarray(paper.closed_loop(math.pi / 2).A)).real) > 0.0
    paper = paper.replace("digital.attitude_rate", 500.0, "digital.position_rate", 100.0,
                          "digital.estimation", "estimators")
    assert np.max(np.abs(np.linalg.eigvals(np.asarray(paper.closed_loop(math.pi / 2).A)))) > 1.1


def _linear_tick_loop(p, digital, n_ticks, step, suite):
    """The loop with estimators linearised at hover (arm hanging) and stepped tick by
    tick, written from independent pieces: the plant with its rotors
    (``linearize_hover(rotors=True)``) ZOH-sampled at the IMU period by
    ``control.sample_system``; the sensors' hover linearisation (gyro = w, specific force
    = dv/dt + g(-theta, phi, 0), heading = psi, fix = position, late by the latency);
    the complementary filter's linear block sampled by ``control.sample_system``; the
    Kalman filter (linear already) with the world acceleration's hover linearisation
    f + g(theta_hat, -phi_hat, 0); the controller blocks (position PID, the command law's
    linearisation, attitude PID + observer) by ``control.sample_system`` at their groups'
    periods, reading the estimates.  Returns the plant states at every tick."""
    import control

    from qarm_ctrl.controller.blocks import ControllerConfig, paper_controller
    from qarm_ctrl.linear.linearize import linearize_hover
    from qarm_ctrl.params import gains_preset

    q1 = -math.pi / 2
    T = 1.0 / suite.gyro.rate
    n_a = round(suite.gyro.rate / digital.attitude_rate)
    n_p = round(suite.gyro.rate / digital.position_rate)
    ctrl = paper_controller(p, gains_preset("paper-hover"), variant="dob",
                            config=ControllerConfig(design_q1=q1))
    P = linearize_hover(p, q1=q1, rotors=True)
    states = list(P.state_labels)
    Pd = control.sample_system(P, T, method="zoh")
    cols = [list(P.input_labels).index(s) for s in ("T", "tau_x", "tau_y", "tau_z")]
    Ap, Bp = np.asarray(Pd.A), np.asarray(Pd.B)[:, cols]
    Ac = np.asarray(P.A)
    iv = [states.index(s) for s in ("vx", "vy", "vz")]
    cf, kf = EstimatorConfig().build(suite, g=p.g)
    CF = control.sample_system(cf.linear_block(), T, method="zoh")
    O = control.sample_system(ctrl.outer, n_p * T, method="zoh")
    In = control.sample_system(ctrl.inner, n_a * T, method="zoh")
    Cl = np.asarray(ctrl.command_linear.D)
    g = p.g
    x = np.zeros(len(states))
    xc, xo, xi = np.zeros(6), np.zeros(O.nstates), np.zeros(In.nstates)
    refs = {"x_ref": step, "y_ref": 0.0, "z_ref": 0.0, "vx_ref": 0.0, "vy_ref": 0.0,
            "vz_ref": 0.0, "psi_ref": 0.0, "fe_x": 0.0, "fe_y": 0.0}
    hist = {0: np.zeros((3, kf.nx))}
    fixes = {}
    heading, a_held, cmd, tau = 0.0, np.zeros(3), np.zeros(4), np.zeros(3)
    out = np.empty((n_ticks, len(states)))
    d_lat, n_f = kf.delay, kf.N
    for k in range(n_ticks):
        out[k] = x
        s = dict(zip(states, x, strict=True))
        vdot = Ac[iv] @ x                        # (no input feedthrough: the rotors)
        f = vdot + g * np.array([-s["theta"], s["phi"], 0.0])
        if k % 20 == 0:
            heading = s["psi"]
        u = np.concatenate([[s["wx"], s["wy"], s["wz"]], f, [heading]])
        y_cf = np.asarray(CF.C) @ xc + np.asarray(CF.D) @ u
        xc = np.asarray(CF.A) @ xc + np.asarray(CF.B) @ u
        a_world = f + g * np.array([y_cf[1], -y_cf[0], 0.0])
        if k % n_f == 0:
            fixes[k // n_f] = x[[states.index(a) for a in ("x", "y", "z")]].copy()
        if k >= d_lat and (k - d_lat) % n_f == 0:
            m = k - d_lat
            corr = kf.gain * (fixes.pop(m // n_f) - hist[m][:, 0])[:, None]
            for i in range(d_lat + 1):
                hist[m + i] = hist[m + i] + corr @ np.linalg.matrix_power(kf.F, i).T
        est = hist[k]
        hist[k + 1] = est @ kf.F.T + a_world[:, None] * kf.G
        hat = dict(zip(("phi", "theta", "psi", "wx", "wy", "wz"), y_cf, strict=True))
        hat.update(zip(("x", "y", "z"), est[:, 0], strict=True))
        hat.update(zip(("vx", "vy", "vz"), est[:, 1], strict=True))
        d = {**refs, **hat}
        if k % n_p == 0:
            uo = np.array([d[v] for v in ctrl.outer.input_labels])
            a_held = np.asarray(O.C) @ xo + np.asarray(O.D) @ uo
            xo = np.asarray(O.A) @ xo + np.asarray(O.B) @ uo
        if k % n_a == 0:
            d.update(zip(("ax", "ay", "az"), a_held, strict=True))
            c = Cl @ np.array([d[v] for v in ctrl.command_linear.input_labels])
            d.update(zip(ctrl.command_linear.output_labels, c, strict=True))
            ui = np.array([d[v] for v in ctrl.inner.input_labels])
            tau = np.asarray(In.C) @ xi + np.asarray(In.D) @ ui
            xi = np.asarray(In.A) @ xi + np.asarray(In.B) @ ui
            cmd = np.concatenate([[d["T_cmd"]], tau])
        x = Ap @ x + Bp @ cmd
    return states, out


def test_small_step_with_estimators_and_rotor_lag_matches_the_linear_loop():
    """Issue 12's linear-vs-nonlinear check with the rotor lag and the estimators in the
    loop: a noise-free 0.05 mm position step of the nonlinear run (500/250 Hz, IMU 1 kHz,
    motion-capture fix 10 ms late, 25 ms rotor lag) equals the linear tick-by-tick loop
    of :func:`_linear_tick_loop` to 1e-6 of the peak (x, theta and the pitch rate).  The
    rotors' wrench is quadratic in the speeds: a 1 mm step leaves 5e-6 (x) to 1.6e-4
    (pitch rate), falling as the amplitude squared (measured)."""
    suite = SensorSuite()
    step, dur = 5e-5, 3.0
    r = simulate("position-step", params=LAGGED, digital=DIGITAL, sensors=suite,
                 sensor_errors=False, duration=dur, output_dt=1e-3, rtol=1e-11, atol=1e-13,
                 overrides={"reference.position": [step, 0.0, 5.0]})
    assert r.message == "completed"
    states, lin = _linear_tick_loop(LAGGED, DIGITAL, r.t.size, step, suite)
    for name in ("x", "theta", "wy", "z"):
        nl = r[name] - (5.0 if name == "z" else 0.0)
        li = lin[:, states.index(name)]
        peak = np.max(np.abs(li))
        if name == "z":             # second order in the step: no linear response
            assert np.max(np.abs(nl)) < 1e-3 * step
            continue
        assert np.max(np.abs(nl - li)) < 1e-6 * peak, (name, np.max(np.abs(nl - li)) / peak)
    # and the analysis's sampled loop with the estimators (Design.closed_loop: lifted over
    # the least common period, 20 ms), at its period boundaries
    import control

    from qarm_ctrl.design import Design

    d = Design.paper("hover").replace("params.tau_m", LAGGED.tau_m, "digital.attitude_rate",
                                      DIGITAL.attitude_rate, "digital.position_rate",
                                      DIGITAL.position_rate, "digital.estimation", "estimators")
    cl = d.closed_loop(-math.pi / 2)
    t = np.arange(int(round(dur / cl.dt)) + 1) * cl.dt
    sub = cl[[cl.output_labels.index(o) for o in ("x", "theta")], cl.input_labels.index("x_ref")]
    y = control.forced_response(sub, t, step * np.ones_like(t)).outputs
    idx = np.rint(t / 1e-3).astype(int)
    for k, name in enumerate(("x", "theta")):
        assert np.max(np.abs(r[name][idx] - y[k])) < 1e-6 * np.max(np.abs(y[k])), name


def test_progress_chunks_carry_the_estimators_and_a_continuous_controller_runs():
    """A run split into chunks for a progress callback carries the estimators' state from
    one chunk to the next (same histories, bit for bit: every chunk boundary is a grid
    point the steps land on); a continuous-time controller reading the held estimates
    runs too."""
    kw = dict(digital=DIGITAL, params=LAGGED, duration=1.0, output_dt=0.01)
    a = simulate("position-step", **kw)
    calls = []
    b = simulate("position-step", progress=lambda t, end: calls.append(t), **kw)
    assert len(calls) == 50
    for s in ("x", "theta", "phi_hat", "theta_hat", "x_hat", "vx_hat", "x_fix"):
        np.testing.assert_array_equal(a[s], b[s], err_msg=s)
    c = simulate("position-step", params=LAGGED, duration=1.0, output_dt=0.01,
                 digital=DigitalConfig(estimation="estimators"))
    assert c.message == "completed" and c.meta["accepted_steps"] >= 1000
    assert np.max(np.abs(c["x"] - a["x"])) < 2e-3        # the same 1 cm step, roughly
