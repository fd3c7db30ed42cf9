"""The compiled estimator steps against the Python estimators (1e-12), on sensor
streams with large attitudes, a moving heading and late fixes."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from qarm_ctrl.model.kinematics import rotation_zyx
from qarm_ctrl.sensing.estimators import ComplementaryFilter, PositionKalmanFilter
from qarm_ctrl.sensing.kernels import (
    complementary_arrays,
    complementary_run_kernel,
    complementary_step_kernel,
    kalman_arrays,
    kalman_run_kernel,
)
from qarm_ctrl.sensing.sensors import PositionFix, SensorSuite

G = 9.81


def test_compiled_complementary_filter_equals_the_python_one():
    cf = ComplementaryFilter(tilt_bandwidth=1.5, yaw_bandwidth=0.7)
    suite = SensorSuite(seed=3)
    n = 3000
    t = np.arange(n) / cf.rate
    euler = np.column_stack([0.5 * np.sin(1.3 * t), 0.4 * np.cos(0.7 * t), 3.0 * np.sin(0.2 * t)])
    gyro = suite.stream("gyro", t[-1])
    accel = suite.stream("accel", t[-1])
    u = np.empty((n, 7))
    u[:, 0:3] = gyro.measure(slice(None), np.gradient(euler, t, axis=0))
    f = np.array([rotation_zyx(*e).T @ [0.0, 0.0, G] for e in euler])
    u[:, 3:6] = accel.measure(slice(None), f)
    u[:, 6] = euler[:, 2] + 0.01                                  # heading, crosses ±π
    xs_py, _ = cf.run(np.array([0.1, -0.1, 3.1, 0.0, 0.0, 0.0]), u)
    gains, M = complementary_arrays(cf)
    xs = np.empty((n, 6))
    complementary_run_kernel(np.array([0.1, -0.1, 3.1, 0.0, 0.0, 0.0]), u, gains, M, xs)
    assert np.max(np.abs(xs - xs_py)) < 1e-12


@pytest.mark.parametrize("latency", [0.0, 0.010, 0.013])
def test_compiled_kalman_filter_equals_the_python_one(latency):
    fix = PositionFix(rate=100.0, noise_horizontal=0.01, noise_vertical=0.02, latency=latency)
    kf = PositionKalmanFilter(position=fix)
    rng = np.random.default_rng(1)
    n = 2500
    a = 0.5 * rng.standard_normal((n, 3))
    fixes = rng.standard_normal((n // kf.N + 1, 3))
    x0 = kf.initial_state((1.0, -2.0, 5.0))
    ref = kf.run(x0, a, fixes)
    out = np.empty_like(ref)
    kalman_run_kernel(x0, a, fixes, kf.N, kf.delay, *kalman_arrays(kf), out)
    assert np.max(np.abs(out - ref)) < 1e-12


@settings(max_examples=60, deadline=None)
@given(x=arrays(np.float64, 6, elements=st.floats(-1.4, 1.4)),
       u=arrays(np.float64, 7, elements=st.floats(-20.0, 20.0)),
       wc=st.floats(0.05, 20.0), zeta=st.floats(0.3, 2.0))
def test_one_compiled_step_equals_the_python_step(x, u, wc, zeta):
    cf = ComplementaryFilter(tilt_bandwidth=wc, yaw_bandwidth=wc / 2, damping=zeta)
    gains, M = complementary_arrays(cf)
    out = np.empty(6)
    complementary_step_kernel(x, u, gains, M, out)
    ref = cf.step(x, u, M)
    assert np.allclose(out, ref, rtol=1e-12, atol=1e-12 * (1 + np.abs(ref).max()))
