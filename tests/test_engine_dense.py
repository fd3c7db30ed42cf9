"""The fast engine's continuous extension and its derivative (the accelerometer's
dv/dt at a base tick between outputs, docs/simulation.md §1.7): the derivative
against a central difference of the extension itself and against the Hermite end
conditions it must meet (the stage derivatives at both ends of the step), and against
the ODE's own right-hand side at the extension's state (how far the accelerometer's
dv/dt between outputs is from the true f(t, y))."""

from pathlib import Path

import numpy as np
import pytest

from qarm_ctrl.simulation.engine import _A, _C, _dense_output, _dense_rate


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


def _lag(t, y):
    """A known ODE like the rotors' 25 ms lag with a forcing (the reviewer's case):
    y0' = (1 - y0) / tau, y1' = y0**2 + sin(40 t)."""
    return np.array([(1.0 - y[0]) / 0.025, y[0] * y[0] + np.sin(40.0 * t)])


def _dense_rate_error(hh):
    """One DP5 step of ``_lag`` from t = 0, y = (0.3, 0): the largest
    |_dense_rate - f(t, y_dense)| over 11 points of the step, relative to the largest
    |f| over the step's stages (of either component: the lag's, 28 at the start)."""
    t0, X = 0.0, np.array([0.3, 0.0])
    K = np.empty((7, 2))
    K[0] = _lag(t0, X)
    for s in range(1, 7):
        ys = X + hh * (_A[s, :s] @ K[:s])
        K[s] = _lag(t0 + _C[s] * hh, ys)
    Xs = ys                              # FSAL: the last stage's state is the solution
    scale = np.abs(K).max()
    out, worst = np.empty(2), 0.0
    for th in np.linspace(0.0, 1.0, 11):
        _dense_output(X, Xs, K, hh, th, out)
        rate = np.array([_dense_rate(X, Xs, K, hh, th, i) for i in range(2)])
        worst = max(worst, (np.abs(rate - _lag(t0 + th * hh, out)) / scale).max())
    return worst


def test_dense_rate_is_the_right_hand_side_at_the_dense_state():
    """Between outputs the accelerometer's dv/dt is the extension's derivative, not
    f(t, y_dense(t)): at the engine's typical 2 ms step on a 25 ms lag the two differ by
    less than 1e-6 of |f| (measured 5.1e-8), and the gap falls as h^4, the derivative of
    a fourth-order extension (measured /16.8 from 2 ms to 1 ms, asked > 12: a cubic
    Hermite derivative would give /8)."""
    e2, e1 = _dense_rate_error(2e-3), _dense_rate_error(1e-3)
    assert e2 < 1e-6, e2
    assert e2 / e1 > 12.0, (e2, e1)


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
