"""The noise analysis of a design whose controller reads the estimators (issue 12): each
sensor's noise enters at its own output (gyro, accelerometer, heading, position fix,
encoder) and reaches the commands through the estimators' linear blocks.  Checked against
python-control's interconnection of the separately built blocks (one frequency, 1e-8), an
H2 norm from the controllability Gramian (the density convention and the band integral), the
reported discrete response integrated over the Nyquist band (the periodic covariance),
and the nonlinear engine run with only that sensor's noise (within the statistical
error of several seeds)."""

import math

import control
import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from qarm_ctrl.analysis.sensitivity import (
    SENSOR_NOISE_INPUTS,
    noise_sensitivity,
    sensor_noise,
)
from qarm_ctrl.controller.blocks import paper_controller
from qarm_ctrl.controller.wiring import MEASURED
from qarm_ctrl.design import Design
from qarm_ctrl.linear.linearize import linearize_hover
from qarm_ctrl.params import QuadArmParams, gains_preset
from qarm_ctrl.sensing.estimators import ComplementaryFilter, PositionKalmanFilter
from qarm_ctrl.sensing.measurement import measurement_block
from qarm_ctrl.sensing.sensors import SensorSuite

Q1 = -math.pi / 2
COMMANDS = {"ax_d": "ax", "ay_d": "ay", "az_d": "az", "T_cmd": "T", "tau_x_cmd": "tau_x",
            "tau_y_cmd": "tau_y", "tau_z_cmd": "tau_z"}
NOISE = [u for ins in SENSOR_NOISE_INPUTS.values() for u in ins if u != "q1_enc_noise"]


def _relabel(sys, inputs=None, outputs=None):
    ins = [inputs.get(u, u) for u in sys.input_labels] if inputs else list(sys.input_labels)
    outs = [outputs.get(y, y) for y in sys.output_labels] if outputs else list(sys.output_labels)
    return control.ss(sys.A, sys.B, sys.C, sys.D, inputs=ins, outputs=outs, name=sys.name)


def _separate_blocks_loop(controller: str) -> control.StateSpace:
    """Plant, sensors, the two filters built directly and the controller blocks relabelled,
    connected by python-control's own name matching (no Wiring, no analysis points: the
    commands drive the plant, so the torque command is the plant's input ``tau_y``)."""
    p = QuadArmParams()
    suite = SensorSuite()
    ctrl = paper_controller(p, gains_preset("paper-hover"), variant=controller)
    plant = linearize_hover(p, q1=Q1, joint="locked", name="plant")
    cf = ComplementaryFilter(0.2, 0.2, 1.0, p.g, suite.gyro.rate)
    kf = PositionKalmanFilter(suite.accel, suite.position, g=p.g)
    hats = {s: f"{s}_hat" for s in MEASURED}
    blocks = [plant, measurement_block(plant, p.g, name="meas"), cf.linear_block(),
              kf.continuous_block(),
              _relabel(ctrl.outer, hats, COMMANDS),
              _relabel(ctrl.command_linear, {"psi": "psi_hat"}, COMMANDS),
              _relabel(ctrl.inner, hats, COMMANDS)]
    outs = ["T", "tau_x", "tau_y", "tau_z", "x", "y", "z"]
    return control.interconnect(blocks, inplist=NOISE, outlist=outs, check_unused=False,
                                inputs=NOISE, outputs=outs)


@pytest.mark.parametrize("controller", ["baseline", "dob"])
def test_continuous_responses_are_the_interconnection_of_the_separate_blocks(controller):
    d = Design.paper("hover").replace("controller", controller,
                                      "digital.estimation", "estimators")
    w = 3.7
    r = sensor_noise(d, omega=[w, 40.0])
    theirs = _separate_blocks_loop(controller)
    H = theirs(1j * w)                                   # (n_out, n_in)
    out_map = {"T_cmd": "T", "tau_x_cmd": "tau_x", "tau_y_cmd": "tau_y",
               "tau_z_cmd": "tau_z", "x": "x", "y": "y", "z": "z"}
    names = [u for ins in r.inputs for u in ins if u not in r.not_in_loop]
    assert r.not_in_loop == ("q1_enc_noise",)
    for a, u in enumerate(names):
        for b, o in enumerate(r.outputs):
            mine = r.response[a, b, 0]
            ref = H[theirs.output_labels.index(out_map[o]), theirs.input_labels.index(u)]
            assert abs(mine - ref) <= 1e-8 * max(abs(ref), 1e-6), (u, o, mine, ref)
    # the gyro -> pitch torque channel is noise_sensitivity's too, through the same loop
    ns = noise_sensitivity(design=d, omega=[w, 40.0])
    c = ns.channels.index(("wy_gyro_noise", "tau_y_cmd"))
    k = ns.controllers.index(controller)
    assert ns.response[k, c, 0] == pytest.approx(
        r.response[names.index("wy_gyro_noise"), r.outputs.index("tau_y_cmd"), 0], rel=1e-10)


def test_continuous_rms_of_a_strictly_proper_channel_is_its_h2_norm():
    """Gyro noise -> position (strictly proper, negligible above the gyro's 500 Hz
    Nyquist frequency): sigma = n ||G||_2 / sqrt(2) for a one-sided density n, with the
    H2 norm from the channel's controllability Gramian (scipy's Lyapunov solver)."""
    d = Design.paper("hover").replace("digital.estimation", "estimators")
    r = sensor_noise(d, outputs=("x", "y"))
    cl = d.closed_loop()
    n = d.sensors.gyro.noise_density
    total, each = [], {}
    for o in ("x", "y"):
        power = 0.0
        for u in SENSOR_NOISE_INPUTS["gyro"]:
            i, j = cl.input_labels.index(u), cl.output_labels.index(o)
            sub = control.ss(cl.A, cl.B[:, [i]], cl.C[[j]], cl.D[[j]][:, [i]])
            W = solve_continuous_lyapunov(sub.A, -sub.B @ sub.B.T)
            each[u, o] = float((sub.C @ W @ sub.C.T)[0, 0])
            power += each[u, o]
        total.append(n * math.sqrt(power / 2))
    assert r.rms[r.sensors.index("gyro")] == pytest.approx(total, rel=1e-3)
    # noise_sensitivity's one channel (the design's dob, row 1): the wy gyro axis alone
    ns = noise_sensitivity(design=d, channels=[("wy_gyro_noise", "x")])
    assert ns.controllers[1] == "dob"
    assert ns.rms()[1, 0] == pytest.approx(n * math.sqrt(each["wy_gyro_noise", "x"] / 2),
                                           rel=1e-3)


def test_lti_sampled_rms_is_the_reported_response_integrated_over_the_nyquist_band():
    """Every sensor and the controller at 1 kHz, no latency: the sampled loop is LTI, its
    response G(e^{jwT}) is reported, and sigma_y^2 = sigma^2 (T/pi) int_0^{pi/T}
    |G(e^{jwT})|^2 dw per white input of variance sigma^2 per sample (Parseval) -- the
    periodic-covariance RMS computed independently."""
    d = Design.paper("hover").replace(
        "digital.estimation", "estimators", "digital.attitude_rate", 1000.0,
        "sensors.position.rate", 1000.0, "sensors.position.latency", 0.0,
        "sensors.heading.rate", 1000.0)
    T = 1e-3
    w = np.linspace(1e-4, math.pi / T, 40_001)
    r = sensor_noise(d, outputs=("tau_y_cmd", "x"), omega=w)
    assert r.dt == T and r.response is not None and r.stable
    names = [u for ins in r.inputs for u in ins if u not in r.not_in_loop]
    for s in ("gyro", "accel", "position", "heading"):
        for b, o in enumerate(r.outputs):
            ms = 0.0
            for u in SENSOR_NOISE_INPUTS[s]:
                G2 = np.abs(r.response[names.index(u), b]) ** 2
                ms += r.sample_std[u] ** 2 * T / math.pi * np.trapezoid(G2, r.omega)
            assert math.sqrt(ms) == pytest.approx(r.get(s, o), rel=2e-4, abs=1e-12), (s, o)


def test_bad_input():
    with pytest.raises(ValueError, match="digital.estimation = 'true-state'"):
        sensor_noise(Design.paper("hover"))
    d = Design.paper("hover").replace("digital.estimation", "estimators")
    with pytest.raises(ValueError, match="no output 'tau_q'"):
        sensor_noise(d, outputs=("tau_q",))
    with pytest.raises(ValueError, match="density, bandwidth: give both"):
        noise_sensitivity().rms()
    sampled = d.replace("digital.attitude_rate", 500.0)
    with pytest.raises(ValueError, match=r"digital.attitude_rate = 500 Hz .*sensor_noise"):
        noise_sensitivity(design=sampled)


@pytest.mark.slow
def test_sampled_rms_per_sensor_is_the_nonlinear_engines_with_only_that_sensors_noise(
        monkeypatch):
    """500 Hz controller, the default suite (IMU 1 kHz, fix 100 Hz 10 ms late, heading
    50 Hz: periodic over 20 ms), hovering at rest: the predicted RMS of each command from
    one sensor's white noise against the compiled engine's runs with only that sensor's
    white error (the others' and every bias zeroed in the run's pre-drawn streams, the
    filters unchanged), minus the noise-free run; 6 seeds of 12 s, the last 6 s (the
    complementary filter's 0.2 rad/s modes settled).  Within 4 standard errors of the
    seeds' mean square (the error is the spread of the seeds, computed here)."""
    from qarm_ctrl.simulation import engine
    from qarm_ctrl.simulation.scenarios import load_scenario

    d = Design.paper("hover").replace("digital.estimation", "estimators",
                                      "digital.attitude_rate", 500.0)
    cmds = ("T_cmd", "tau_x_cmd", "tau_y_cmd", "tau_z_cmd")
    pred = sensor_noise(d, outputs=cmds)
    hover = load_scenario("position-step").with_overrides({"reference.position": [0, 0, 5.0]})
    orig = engine._sensing_setup
    index = {"gyro": 9, "accel": 10, "heading": 11, "position": 12}    # SensingSetup.arrays
    only = {}

    def setup(*args, **kwargs):
        s = orig(*args, **kwargs)
        for name, i in index.items():
            st = s.streams[name]
            white = st.errors if st.white is None else st.white
            s.arrays[i][...] = white if name == only.get("sensor") else 0.0
        return s

    monkeypatch.setattr(engine, "_sensing_setup", setup)
    T_end, T_from = 12.0, 6.0
    quiet = d.simulate(hover, duration=T_end, output_dt=1e-3, sensor_errors=False)
    checks = {"gyro": ("tau_x_cmd", "tau_y_cmd", "tau_z_cmd"), "accel": ("T_cmd", "tau_y_cmd"),
              "position": ("T_cmd", "tau_x_cmd", "tau_y_cmd"), "heading": ("tau_z_cmd",)}
    for sensor, outs in checks.items():
        only["sensor"] = sensor
        ms = []
        for seed in range(6):
            r = d.replace("sensors.seed", seed).simulate(hover, duration=T_end, output_dt=1e-3)
            keep = r.t >= T_from
            ms.append([np.mean((r[o] - quiet[o])[keep] ** 2) for o in outs])
        ms = np.array(ms)
        mean, se = ms.mean(axis=0), ms.std(axis=0, ddof=1) / math.sqrt(len(ms))
        expect = np.array([pred.get(sensor, o) for o in outs]) ** 2
        assert np.all(np.abs(mean - expect) < 4 * se), (sensor, outs, np.sqrt(mean),
                                                        np.sqrt(expect), se / mean)
        assert np.all(se < 0.1 * mean)            # the test can tell a 40 % error
