"""The estimators on a flight of the nonlinear model: ``hover-arm`` (the paper's first
scenario, observer controller on the true state) flown by the compiled engine at a
1 kHz output grid; its states give the sensors' true inputs (the specific force from
the model's own state derivative), the sensors add their errors, and the two
estimators (compiled kernels) run on the samples.  Printed: the estimation errors with
perfect sensors (what the estimators' structure costs: the accelerometer's blindness
to accelerated tilt) and with the default sensors (docs/sensing.md).

    python examples/estimators_offline.py [duration_s]
"""

import os
import sys
import time

import numpy as np

from qarm_ctrl.model.coupled import prescribed_state_derivative
from qarm_ctrl.model.kinematics import STATE_NAMES, rotation_zyx
from qarm_ctrl.params import QuadArmParams
from qarm_ctrl.sensing import ComplementaryFilter, PositionKalmanFilter, world_acceleration
from qarm_ctrl.sensing.kernels import (
    complementary_arrays,
    complementary_run_kernel,
    kalman_arrays,
    kalman_run_kernel,
)
from qarm_ctrl.sensing.sensors import Accelerometer, Gyro, Heading, PositionFix, SensorSuite
from qarm_ctrl.simulation.engine import simulate

PERFECT = SensorSuite(
    gyro=Gyro(noise_density=0.0, bias_random_walk=0.0, bias_initial_std=0.0),
    accel=Accelerometer(noise_density=0.0, bias_random_walk=0.0, bias_initial_std=0.0),
    position=PositionFix(noise_horizontal=0.0, noise_vertical=0.0),
    heading=Heading(noise=0.0))


def truth(duration, p):
    r = simulate("hover-arm", duration=duration, output_dt=0.001)
    X = np.column_stack([r[s] for s in STATE_NAMES])
    U = np.column_stack([r[s] for s in ("T", "tau_x", "tau_y", "tau_z", "ddq1",
                                         "fe_x", "fe_y", "fe_z")])
    f = np.empty((len(X), 3))
    for k in range(len(X)):
        xdot, _ = prescribed_state_derivative(X[k], U[k], p)
        f[k] = rotation_zyx(*X[k, 3:6]).T @ (xdot[6:9] + [0.0, 0.0, p.g])
    return r.t, X, f


def estimate(t, X, f, suite, p):
    # the filters are designed for the default sensors whatever errors the samples carry
    design = SensorSuite()
    cf = ComplementaryFilter(g=p.g, rate=design.gyro.rate)
    kf = PositionKalmanFilter(design.accel, design.position, g=p.g)
    n = len(t)
    gy, ac = suite.stream("gyro", t[-1]), suite.stream("accel", t[-1])
    hd, fx = suite.stream("heading", t[-1]), suite.stream("position", t[-1])
    u = np.empty((n, 7))
    u[:, 0:3] = gy.measure(slice(None), X[:, 9:12])
    u[:, 3:6] = ac.measure(slice(None), f)
    step_h = round(suite.gyro.rate / suite.heading.rate)
    u[:, 6] = hd.measure(slice(None), X[::step_h, 5][: len(hd)])[np.arange(n) // step_h]
    xs = np.empty((n, 6))
    x0 = np.concatenate([X[0, 3:6], [0.0, 0.0, 0.0]])
    complementary_run_kernel(x0, u, *complementary_arrays(cf), xs)
    a = np.array([world_acceleration(u[k, 3:6], xs[k, 0:3], p.g) for k in range(n)])
    fixes = fx.measure(slice(None), X[:: kf.N, 0:3][: len(fx)])
    out = np.empty((n, 3, kf.nx))
    kalman_run_kernel(kf.initial_state(X[0, 0:3]), a, fixes, kf.N, kf.delay,
                      *kalman_arrays(kf), out)
    return xs, out


def report(label, t, X, xs, out, window):
    sel = t >= window
    err_att = np.degrees(xs[sel, 0:3] - X[sel, 3:6])
    err_p = out[sel, :, 0] - X[sel, 0:3]
    err_v = out[sel, :, 1] - X[sel, 6:9]
    rms = lambda e: np.sqrt(np.mean(e**2, axis=0))  # noqa: E731
    print(f"{label}: t >= {window:g} s")
    print("  attitude error [deg]  RMS", np.round(rms(err_att), 4),
          " max", np.round(np.max(np.abs(err_att), axis=0), 4),
          " mean", np.round(err_att.mean(axis=0), 4), " std", np.round(err_att.std(axis=0), 4))
    print("  position error [mm]   RMS", np.round(1e3 * rms(err_p), 3),
          " max", np.round(1e3 * np.max(np.abs(err_p), axis=0), 3))
    print("  velocity error [mm/s] RMS", np.round(1e3 * rms(err_v), 3))


def main():
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 200.0
    t0 = time.perf_counter()
    p = QuadArmParams()
    t, X, f = truth(duration, p)
    print(f"hover-arm, dob, {duration:g} s: max |theta| {np.degrees(np.abs(X[:, 4]).max()):.3f} "
          f"deg, max |f_x| {np.abs(f[:, 0]).max():.4f} m/s^2 (the accelerometer's tilt "
          "signal is -g theta + the accelerations)")
    for label, suite in (("perfect sensors", PERFECT), ("default sensors, seed 0",
                                                        SensorSuite(seed=0))):
        xs, out = estimate(t, X, f, suite, p)
        report(label, t, X, xs, out, window=duration / 2)
    print(f"{time.perf_counter() - t0:.1f} s, load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
