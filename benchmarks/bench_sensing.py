"""Cost of the estimators per IMU sample: the Python reference against the compiled
kernels (what the compiled engine will call), and what 200 s at 1 kHz would add to a run.

Prints medians over repeats, the ratio Python / compiled measured in the same process,
and the load average (the machines here are shared and noisy).

    python benchmarks/bench_sensing.py
"""

import os
import statistics
import time

import numpy as np

from qarm_ctrl.sensing.estimators import ComplementaryFilter, PositionKalmanFilter
from qarm_ctrl.sensing.kernels import (
    complementary_arrays,
    complementary_run_kernel,
    kalman_arrays,
    kalman_run_kernel,
)
from qarm_ctrl.sensing.sensors import SensorSuite


def _median_time(fn, repeats=5):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main():
    n_py, n_c = 2_000, 200_000
    suite = SensorSuite(seed=0)
    cf = ComplementaryFilter()
    g = suite.stream("gyro", n_c / cf.rate)
    a = suite.stream("accel", n_c / cf.rate)
    u = np.zeros((len(g), 7))
    u[:, 0:3] = g.measure(slice(None), np.zeros((len(g), 3)))
    u[:, 3:6] = a.measure(slice(None), np.tile([0.0, 0.0, cf.g], (len(a), 1)))
    x0 = cf.hover_state()
    gains, M = complementary_arrays(cf)
    xs = np.empty((len(u), 6))
    complementary_run_kernel(x0, u[:10], gains, M, xs[:10])          # compile / load
    t_py = _median_time(lambda: cf.run(x0, u[:n_py]), 3) / n_py
    t_c = _median_time(lambda: complementary_run_kernel(x0, u, gains, M, xs)) / len(u)

    kf = PositionKalmanFilter(suite.accel, suite.position)
    acc = np.zeros((len(u), 3))
    fixes = np.zeros((len(u) // kf.N + 1, 3))
    z0 = kf.initial_state()
    arrays = kalman_arrays(kf)
    out = np.empty((len(u), 3, kf.nx))
    kalman_run_kernel(z0, acc[:10], fixes, kf.N, kf.delay, *arrays, out[:10])
    k_py = _median_time(lambda: kf.run(z0, acc[:n_py], fixes), 3) / n_py
    k_c = _median_time(lambda: kalman_run_kernel(z0, acc, fixes, kf.N, kf.delay, *arrays,
                                                 out)) / len(u)
    print(f"load average {os.getloadavg()[0]:.2f} (2 cores)")
    print(f"complementary filter: Python {t_py * 1e6:8.2f} us/sample, compiled "
          f"{t_c * 1e6:6.3f} us/sample, ratio {t_py / t_c:6.0f}")
    print(f"Kalman filter ({suite.position.rate:g} Hz fixes, delay {kf.delay}): Python "
          f"{k_py * 1e6:8.2f} us/sample, compiled {k_c * 1e6:6.3f} us/sample, "
          f"ratio {k_py / k_c:6.0f}")
    print(f"200 s at {cf.rate:g} Hz, both compiled: {(t_c + k_c) * 200 * cf.rate:.3f} s")


if __name__ == "__main__":
    main()
