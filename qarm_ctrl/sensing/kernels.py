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
    "world_acceleration_kernel", "sensor_tick_kernel", "TICK_INT", "TICK_FLOAT",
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


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def world_acceleration_kernel(f0, f1, f2, phi, theta, psi, g, out):  # pragma: no cover
    """:func:`~qarm_ctrl.sensing.estimators.world_acceleration`, compiled:
    ``out = R(phi, theta, psi) f - g e_3`` (``R`` body to world, Z-Y-X)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    out[0] = cp * ct * f0 + (cp * st * sf - sp * cf) * f1 + (cp * st * cf + sp * sf) * f2
    out[1] = sp * ct * f0 + (sp * st * sf + cp * cf) * f1 + (sp * st * cf - cp * sf) * f2
    out[2] = -st * f0 + ct * sf * f1 + ct * cf * f2 - g


#: The integer configuration of :func:`sensor_tick_kernel` (``si``): base ticks per
#: heading sample, per position fix, per encoder sample; the Kalman filter's latency
#: [base ticks]; the in-flight fix buffer's length; then the slots of the state (the
#: integrated state's indices of phi, theta, psi, wx, wy, wz, x, y, z, vx, vy, vz, q1),
#: of the estimates (:data:`~qarm_ctrl.sensing.estimators.ATTITUDE_OUTPUTS`, then
#: ``POSITION_OUTPUTS``) and of the measurements (gyro 3, accelerometer 3, heading,
#: fix 3, encoder) in the engine's signal vector.
TICK_INT = ("n_heading", "n_fix", "n_encoder", "delay", "n_buffer")
#: The float constants (``sf``): g, gyro range, accelerometer range, encoder count
#: [rad], then the complementary filter's gains (6).
TICK_FLOAT = ("g", "gyro_range", "accel_range", "encoder_lsb")
_TI_STATE = len(TICK_INT)
_TI_HAT = _TI_STATE + 13
_TI_MEAS = _TI_HAT + 12


@numba.njit(cache=True, nogil=True, error_model="numpy")
def sensor_tick_kernel(k, X, dX, src, si, sf, cf_M, cf_x, cf_next, kf_F, kf_G, kf_K,
                       kf_Fpow, kf_ring, kf_out, err_g, err_a, err_h, err_f, fixbuf, u,
                       a):  # pragma: no cover - compiled
    """Base (IMU) tick ``k`` of the sensors and the two estimators inside the engine.

    Samples the sensors from the true state ``X`` at ``t_k`` (the integrated state;
    ``dX`` its derivative at ``t_k`` from the left, the physical limit: the inputs held
    over the step that ends there, unused at ``k = 0``, where the vehicle is taken at
    rest before the run, ``dv/dt = 0``): gyro ``sat(w + e_g[k])``, accelerometer
    ``sat(R^T (dv/dt + g e_3) + e_a[k])``, heading (every ``n_heading`` ticks, held),
    encoder (quantised, every ``n_encoder`` ticks) and the position fix (taken every
    ``n_fix`` ticks into a buffer, used ``delay`` ticks later).  Then the estimates at
    ``k``: the complementary filter's output from its state before the step (as
    :meth:`~qarm_ctrl.sensing.estimators.ComplementaryFilter.run`) and its step; the
    Kalman filter (:func:`kalman_step_kernel`) with the world acceleration from the
    measured specific force and the attitude estimate at ``k``.  Writes the estimates
    and the measurements in force into their slots of ``src``.  Allocates nothing:
    ``cf_next`` (6), ``kf_out`` (3, nx), ``u`` (7: the filter's input, the heading held
    in ``u[6]``) and ``a`` (3) are scratch owned by the caller.
    """
    ns, nh, nm = _TI_STATE, _TI_HAT, _TI_MEAS
    g = sf[0]
    phi, theta, psi = X[si[ns]], X[si[ns + 1]], X[si[ns + 2]]
    # gyro
    rg = sf[1]
    for i in range(3):
        u[i] = min(rg, max(-rg, X[si[ns + 3 + i]] + err_g[k, i]))
    # accelerometer: the specific force R^T (dv/dt + g e3)
    if k > 0:
        a0, a1, a2 = dX[si[ns + 9]], dX[si[ns + 10]], dX[si[ns + 11]] + g
    else:
        a0, a1, a2 = 0.0, 0.0, g
    cf_, sf_ = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    f0 = cp * ct * a0 + sp * ct * a1 - st * a2
    f1 = (cp * st * sf_ - sp * cf_) * a0 + (sp * st * sf_ + cp * cf_) * a1 + ct * sf_ * a2
    f2 = (cp * st * cf_ + sp * sf_) * a0 + (sp * st * cf_ - cp * sf_) * a1 + ct * cf_ * a2
    ra = sf[2]
    u[3] = min(ra, max(-ra, f0 + err_a[k, 0]))
    u[4] = min(ra, max(-ra, f1 + err_a[k, 1]))
    u[5] = min(ra, max(-ra, f2 + err_a[k, 2]))
    # heading (held between its samples)
    if k % si[0] == 0:
        u[6] = _wrap(psi + err_h[k // si[0]])
    # encoder (quantised, held)
    if k % si[2] == 0:
        lsb = sf[3]
        src[si[nm + 10]] = lsb * math.floor(X[si[ns + 12]] / lsb + 0.5)
    for i in range(7):
        src[si[nm + i]] = u[i]
    # attitude: the output from the state before the step, then the step
    for i in range(3):
        src[si[nh + i]] = cf_x[i]
        src[si[nh + 3 + i]] = u[i] - cf_x[3 + i]
    world_acceleration_kernel(u[3], u[4], u[5], cf_x[0], cf_x[1], cf_x[2], g, a)
    complementary_step_kernel(cf_x, u, sf[4:10], cf_M, cf_next)
    for i in range(6):
        cf_x[i] = cf_next[i]
    # position fix: taken now into the buffer; the one taken `delay` ticks ago arrives
    n_f, delay, nbuf = si[1], si[3], si[4]
    if k % n_f == 0:
        j = (k // n_f) % nbuf
        for i in range(3):
            fixbuf[j, i] = X[si[ns + 6 + i]] + err_f[k // n_f, i]
    has = k >= delay and (k - delay) % n_f == 0
    jf = ((k - delay) // n_f) % nbuf if has else 0
    kalman_step_kernel(kf_ring, k, a, fixbuf[jf], has, delay, kf_F, kf_G, kf_K, kf_Fpow,
                       kf_out)
    for i in range(3):
        src[si[nh + 6 + i]] = kf_out[i, 0]
        src[si[nh + 9 + i]] = kf_out[i, 1]
        if has:
            src[si[nm + 7 + i]] = fixbuf[jf, i]
