"""Every sensor's noise as the compiled engine samples it inside the loop with the
estimators (issue 12 item 2): the recorded measurement minus the truth (from the
recorded states, the scenario's joint angle and the model's own state derivative) is the
suite's pre-drawn stream at the samples taken (1e-12), whose sigma -- n sqrt(f_s/2) for
the inertial sensors (one-sided density n), the specified sigma per sample for the
position fix and the heading -- is checked on long draws without simulation; the
encoder's quantisation of a turning joint has Delta/sqrt(12); and the errors do not move
with the integrator's tolerances or the output grid.  (The gyro's sigma is checked in
tests/test_sim_estimators.py.)"""

import math

import numpy as np
import pytest

from qarm_ctrl.controller.digital import DigitalConfig
from qarm_ctrl.model.coupled import STATE_NAMES, prescribed_state_derivative
from qarm_ctrl.model.kinematics import rotation_zyx
from qarm_ctrl.params import QuadArmParams
from qarm_ctrl.sensing.sensors import SensorSuite, white_noise_std
from qarm_ctrl.simulation.engine import simulate
from qarm_ctrl.simulation.scenarios import load_scenario

DIGITAL = DigitalConfig(attitude_rate=500.0, position_rate=250.0, estimation="estimators")
#: Rotor lag: the wrench is continuous, so the recorded wrench at a tick is what the
#: accelerometer saw (no held command switching at the tick).
LAGGED = QuadArmParams(tau_m=0.025)
DURATION = 3.0
SUITE = SensorSuite(seed=5)


@pytest.fixture(scope="module")
def runs():
    """Hover with the joint turning at 0.7 rad/s (0.46 encoder counts per IMU tick), at two
    integrator tolerances and output grids, every base tick recorded."""
    sc = load_scenario("position-step").with_overrides(
        {"reference.position": [0.0, 0.0, 5.0], "arm.dq1": 0.7, "arm.ddq1": 0.0})
    out = []
    for dt, rtol, atol in ((1e-3, 1e-8, 1e-10), (5e-4, 1e-12, 1e-14)):
        r = simulate(sc, params=LAGGED, digital=DIGITAL, sensors=SUITE, duration=DURATION,
                     output_dt=dt, rtol=rtol, atol=atol)
        assert r.message == "completed"
        keep = np.isclose(np.rint(r.t * 1000) / 1000, r.t, atol=1e-12)
        out.append((r, keep, np.rint(r.t[keep] * 1000).astype(int)))
    assert np.array_equal(out[0][2], out[1][2]) and out[0][2].size == 3001
    return out


def _errors(r, keep, k):
    """Per sensor: its errors at its own samples, from the recorded run."""
    X = np.column_stack([r[s][keep] for s in STATE_NAMES])
    U = np.column_stack([r[s][keep] for s in ("T", "tau_x", "tau_y", "tau_z", "ddq1",
                                               "fe_x", "fe_y", "fe_z")])
    # accelerometer: f = R^T (dv/dt + g e3), dv/dt from the model at the tick (k >= 1)
    acc = []
    for i in range(1, len(k)):
        xdot, _ = prescribed_state_derivative(X[i], U[i], LAGGED)
        f = rotation_zyx(*X[i, 3:6]).T @ (xdot[6:9] + [0.0, 0.0, LAGGED.g])
        acc.append([r[f"f{a}_acc"][keep][i] for a in "xyz"] - f)
    acc = np.array(acc)
    # heading: sampled every 20 ticks (50 Hz) and held; wrapped error
    j = np.nonzero(k % 20 == 0)[0]
    head = r["psi_heading"][keep][j] - X[j, 5]
    head = (head + math.pi) % (2 * math.pi) - math.pi
    # position fix: taken every 10 ticks, arriving 10 ticks (its latency) later
    arrive = np.nonzero((k >= 10) & (k % 10 == 0))[0]
    taken = np.searchsorted(k, k[arrive] - 10)
    fix = np.column_stack([r[f"{a}_fix"][keep][arrive] for a in "xyz"]) - X[taken, 0:3]
    enc = r["q1_enc"][keep] - X[:, 12]
    return {"accel": acc, "heading": head, "position": fix, "encoder": enc}


def test_the_errors_in_the_loop_are_the_pre_drawn_streams(runs):
    """The recorded errors are the suite's pre-drawn streams (SensorSuite.stream, same
    seed) at the samples the loop took, to 1e-12: the accelerometer's white + bias at
    every tick, the heading's at every 20th, the fix's taken 10 ticks before it arrives."""
    (r, keep, k), _ = runs
    e = _errors(r, keep, k)
    acc = SUITE.stream("accel", DURATION)
    assert np.max(np.abs(e["accel"] - acc.errors[k[1:]])) < 1e-12
    heading = SUITE.stream("heading", DURATION)
    j = k[k % 20 == 0] // 20
    assert j.size == 151 and np.max(np.abs(e["heading"] - heading.errors[j])) < 1e-12
    fix = SUITE.stream("position", DURATION)
    arrive = k[(k >= 10) & (k % 10 == 0)]
    assert np.max(np.abs(e["position"] - fix.errors[(arrive - 10) // 10])) < 1e-12
    # encoder: uniform on [-D/2, D/2) for a turning joint: sigma = D/sqrt(12); the
    # relative standard error of a uniform sample's std is sqrt(0.2/N) (kurtosis 1.8)
    lsb = SUITE.encoder.lsb
    enc = e["encoder"]
    assert np.all((enc >= -lsb / 2 - 1e-12) & (enc < lsb / 2 + 1e-12))
    assert abs(enc.std() / (lsb / math.sqrt(12)) - 1.0) < 4.0 * math.sqrt(0.2 / enc.size)


def test_the_streams_have_their_specified_sigma():
    """Long draws of the same streams, no simulation: the accelerometer's white part has
    sigma = n sqrt(fs/2), the fix and the heading their sigma per sample, within 4
    standard errors of the sample std (sqrt(1/(2N)) relative for a Gaussian: 1.3 % for
    the 1e5-sample heading)."""
    acc = SUITE.stream("accel", 100.0)
    sigma = white_noise_std(SUITE.accel.noise_density, SUITE.accel.rate)
    assert abs(acc.white.std() / sigma - 1.0) < 4.0 / math.sqrt(2 * acc.white.size)
    fix = SUITE.stream("position", 1000.0).errors
    h, v = fix[:, :2], fix[:, 2]
    assert abs(h.std() / SUITE.position.noise_horizontal - 1.0) < 4.0 / math.sqrt(2 * h.size)
    assert abs(v.std() / SUITE.position.noise_vertical - 1.0) < 4.0 / math.sqrt(2 * v.size)
    head = SUITE.stream("heading", 2000.0).errors
    assert head.size == 100_001
    assert abs(head.std() / SUITE.heading.noise - 1.0) < 4.0 / math.sqrt(2 * head.size)


def test_the_errors_do_not_depend_on_the_integrator_or_the_output_grid(runs):
    (r0, keep0, k0), (r1, keep1, k1) = runs
    e0, e1 = _errors(r0, keep0, k0), _errors(r1, keep1, k1)
    for name in ("heading", "position", "encoder"):
        assert np.max(np.abs(e0[name] - e1[name])) < 1e-12, name
    # the accelerometer's truth comes from the integrated state, which moves with rtol
    assert np.max(np.abs(e0["accel"] - e1["accel"])) < 1e-6 * np.abs(e0["accel"]).max()
