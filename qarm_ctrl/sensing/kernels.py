"""Compiled (numba) steps of the two estimators, for the compiled simulation engine.

Plain float64 arrays in and out, no allocation in the per-sample kernels, so the
engine can inline them into its own loop (docs/architecture.md, "How the simulator's
right-hand side stays cheap").  They compute what :meth:`ComplementaryFilter.step`
and :meth:`PositionKalmanFilter.run` compute -- ``tests/test_sensing_kernels.py``
checks that to 1e-12 -- and :func:`complementary_arrays`, :func:`kalman_arrays` give
their constant arguments from the Python objects.  Importing this module imports
numba; ``qarm_ctrl.sensing`` does not import it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from qarm_ctrl.sensing.estimators import ComplementaryFilter, PositionKalmanFilter

__all__ = [
    "complementary_arrays", "kalman_arrays", "complementary_step_kernel",
    "kalman_step_kernel", "complementary_run_kernel", "kalman_run_kernel",
]


def complementary_arrays(cf: ComplementaryFilter) -> tuple[np.ndarray, np.ndarray]:
    """``(gains, M)`` for :func:`complementary_step_kernel`.

    Parameters
    ----------
    cf : ComplementaryFilter

    Returns
    -------
    gains : ndarray, shape (6,)
        ``K_p`` (roll, pitch, yaw) then ``K_i``.
    M : ndarray, shape (6, 6)
        The step matrix of :meth:`ComplementaryFilter.step`.
    """
    kp, ki = cf.gains
    return np.concatenate([kp, ki]), np.ascontiguousarray(cf._step_matrix)


def kalman_arrays(kf: PositionKalmanFilter) -> tuple[np.ndarray, ...]:
    """``(F, G, K, Fpow)`` for :func:`kalman_step_kernel`.

    Parameters
    ----------
    kf : PositionKalmanFilter

    Returns
    -------
    F : ndarray, shape (nx, nx)
    G : ndarray, shape (nx,)
    K : ndarray, shape (3, nx)
        Steady-state gain per axis.
    Fpow : ndarray, shape (delay + 1, nx, nx)
        ``F**i``.
    """
    Fpow = np.array([np.linalg.matrix_power(kf.F, i) for i in range(kf.delay + 1)])
    return (np.ascontiguousarray(kf.F), np.ascontiguousarray(kf.G),
            np.ascontiguousarray(kf.gain), Fpow)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _wrap(a):  # pragma: no cover - compiled
    return math.pi - ((math.pi - a) % (2.0 * math.pi))


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def complementary_step_kernel(x, u, gains, M, out):  # pragma: no cover - compiled
    """One IMU period of the complementary filter: ``out = x + M f(x, u)``.

    ``x`` (6), ``u`` (7: gyro, specific force, heading), ``gains`` (6), ``M`` (6, 6),
    ``out`` (6; may not alias ``x``).
    """
    phi, theta = x[0], x[1]
    w0, w1, w2 = u[0] - x[3], u[1] - x[4], u[2] - x[5]
    fx, fy, fz = u[3], u[4], u[5]
    e0 = _wrap(math.atan2(fy, fz) - x[0])
    e1 = _wrap(math.atan2(-fx, math.hypot(fy, fz)) - x[1])
    e2 = _wrap(u[6] - x[2])
    sf, cf = math.sin(phi), math.cos(phi)
    ct = math.cos(theta)
    tt = math.sin(theta) / ct
    d0 = w0 + sf * tt * w1 + cf * tt * w2 + gains[0] * e0
    d1 = cf * w1 - sf * w2 + gains[1] * e1
    d2 = (sf * w1 + cf * w2) / ct + gains[2] * e2
    d3, d4, d5 = -gains[3] * e0, -gains[4] * e1, -gains[5] * e2
    for i in range(6):
        out[i] = x[i] + (M[i, 0] * d0 + M[i, 1] * d1 + M[i, 2] * d2
                         + M[i, 3] * d3 + M[i, 4] * d4 + M[i, 5] * d5)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def kalman_step_kernel(ring, k, a, fix, has_fix, delay, F, G, K, Fpow,
                       out):  # pragma: no cover - compiled
    """IMU sample ``k`` of the Kalman filter, on a ring of ``delay + 1`` estimates.

    ``ring[k % (delay + 1)]`` holds the estimate at sample ``k`` on entry.  If
    ``has_fix``, ``fix`` (3) is the fix taken at sample ``k - delay``: it corrects that
    sample's estimate and, through ``Fpow``, every one since.  Then ``out`` (3, nx)
    receives the estimate at ``k`` and the ring's next slot the prediction with the
    world acceleration ``a`` (3).
    """
    n = delay + 1
    nx = F.shape[0]
    if has_fix:
        old = (k - delay) % n
        for ax in range(3):
            nu = fix[ax] - ring[old, ax, 0]
            for i in range(delay + 1):
                slot = (k - delay + i) % n
                for r in range(nx):
                    acc = 0.0
                    for c in range(nx):
                        acc += Fpow[i, r, c] * K[ax, c]
                    ring[slot, ax, r] += acc * nu
    cur = k % n
    nxt = (k + 1) % n
    for ax in range(3):
        for r in range(nx):
            out[ax, r] = ring[cur, ax, r]
        for r in range(nx):
            acc = G[r] * a[ax]
            for c in range(nx):
                acc += F[r, c] * out[ax, c]
            ring[nxt, ax, r] = acc


@numba.njit(cache=True, nogil=True, error_model="numpy")
def complementary_run_kernel(x0, inputs, gains, M, states):  # pragma: no cover - compiled
    """:meth:`ComplementaryFilter.run`'s states, compiled: ``states[k]`` before step k."""
    x = x0.copy()
    nxt = np.empty(6)
    for k in range(inputs.shape[0]):
        states[k] = x
        complementary_step_kernel(x, inputs[k], gains, M, nxt)
        x[:] = nxt


@numba.njit(cache=True, nogil=True, error_model="numpy")
def kalman_run_kernel(x0, accel_world, fixes, N, delay, F, G, K, Fpow,
                      out):  # pragma: no cover - compiled
    """:meth:`PositionKalmanFilter.run` for one run, compiled."""
    ring = np.zeros((delay + 1, 3, F.shape[0]))
    ring[0] = x0
    dummy = np.zeros(3)
    for k in range(accel_world.shape[0]):
        j, rem = divmod(k - delay, N)
        has = k >= delay and rem == 0 and j < fixes.shape[0]
        kalman_step_kernel(ring, k, accel_world[k], fixes[j] if has else dummy, has, delay,
                           F, G, K, Fpow, out[k])
