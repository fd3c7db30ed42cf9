"""The fast engine's continuous extension and its derivative (the accelerometer's
dv/dt at a base tick between outputs, docs/simulation.md §1.7): the derivative
against a central difference of the extension itself and against the Hermite end
conditions it must meet (the stage derivatives at both ends of the step)."""

from pathlib import Path

import numpy as np
import pytest

from qarm_ctrl.simulation.engine import _dense_output, _dense_rate


def test_dense_rate_is_the_derivative_of_the_dense_output():
    rng = np.random.default_rng(7)
    n, hh = 5, 2e-3
    X, Xs = rng.standard_normal(n), rng.standard_normal(n)
    K = rng.standard_normal((7, n))
    lo, hi = np.empty(n), np.empty(n)
    for th in (0.0, 0.2, 0.5, 0.77, 1.0):
        e = 1e-6
        _dense_output(X, Xs, K, hh, th - e, lo)
        _dense_output(X, Xs, K, hh, th + e, hi)
        fd = (hi - lo) / (2 * e * hh)
        got = np.array([_dense_rate(X, Xs, K, hh, th, i) for i in range(n)])
        np.testing.assert_allclose(got, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    # Hermite: the stage derivatives at the step's ends
    for i in range(n):
        assert abs(_dense_rate(X, Xs, K, hh, 0.0, i) - K[0, i]) < 1e-12 * (1 + abs(K[0, i]))
        assert abs(_dense_rate(X, Xs, K, hh, 1.0, i) - K[6, i]) < 1e-9 * (1 + abs(K[6, i]))


def test_a_run_with_estimators_does_not_depend_on_the_output_grid():
    """Between outputs a base tick takes the accelerometer's dv/dt from the continuous
    extension, at an output from the right-hand side: a recording grid of 1 ms (every
    tick exact) and one of 20 ms give the same flight to 1e-6 of each group's peak and
    the same integral metrics to 1e-6 (issue 12's standard for output_dt); measured
    ~1e-8 on 5 s of realistic-hover."""
    from qarm_ctrl.design import Design

    d = Design.from_toml(Path(__file__).resolve().parents[1] / "designs"
                         / "realistic-hover.toml")
    a = d.simulate("realistic-hover", duration=2.0, output_dt=0.02)
    b = d.simulate("realistic-hover", duration=2.0, output_dt=0.001)
    k = np.searchsorted(np.round(b.t, 9), np.round(a.t, 9))
    np.testing.assert_allclose(b.t[k], a.t, rtol=0, atol=1e-12)
    for group in (("x", "y", "z"), ("phi", "theta", "psi"), ("wx", "wy", "wz"),
                  ("fx_acc", "fy_acc", "fz_acc"), ("x_hat", "y_hat", "z_hat")):
        A = np.column_stack([a[s] for s in group])
        B = np.column_stack([b[s][k] for s in group])
        assert np.abs(A - B).max() < 1e-6 * np.abs(B - B[0]).max(), group
    for m in ("rms_x_error", "rms_y_error", "rms_torque"):
        assert a.metrics[m] == pytest.approx(b.metrics[m], rel=1e-6), m
