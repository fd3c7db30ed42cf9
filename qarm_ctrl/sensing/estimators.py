r"""State estimators: attitude from gyro + accelerometer (+ heading), position and
velocity from position fixes + accelerometer; each also a linear block.

* :class:`ComplementaryFilter` -- a complementary filter with gyro-bias estimation
  (Mahony's explicit filter, written per Euler angle).  Defined in continuous time
  (:meth:`ComplementaryFilter.derivative`); it runs at the IMU rate by the
  exponential-Euler step :meth:`ComplementaryFilter.step`, whose hover linearisation
  is *exactly* the zero-order-hold discretisation of :meth:`~ComplementaryFilter.
  linear_block`.
* :class:`PositionKalmanFilter` -- a discrete Kalman filter per world axis (position,
  velocity, accelerometer bias), predicting at the IMU rate and correcting at each
  position fix with the steady-state gain of the fix-rate model
  (:func:`scipy.linalg.solve_discrete_are`); the fix's latency is handled exactly by
  re-propagating the correction through the steps it arrived late by.  Its linear
  block (:meth:`~PositionKalmanFilter.linear_block`) is the filter over one fix
  period, with the IMU inputs held over it.

Signals (docs/sensing.md): the sensors give ``wx_gyro, wy_gyro, wz_gyro`` [rad/s],
``fx_acc, fy_acc, fz_acc`` [m/s²] (specific force, body axes), ``psi_heading`` [rad],
``x_fix, y_fix, z_fix`` [m]; the estimators give ``<state>_hat`` for the plant's
states (:data:`ESTIMATED`), so that the controller can read them in place of
``<state>_meas``.  Why these two filters: docs/sensing.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from qarm_ctrl.model.kinematics import STATE_NAMES
from qarm_ctrl.sensing.config import ESTIMATOR_KEYS, EstimatorConfig
from qarm_ctrl.sensing.sensors import Accelerometer, PositionFix, white_noise_std

__all__ = [
    "GYRO", "ACCEL", "HEADING", "FIX", "ATTITUDE_OUTPUTS", "POSITION_OUTPUTS", "ESTIMATED",
    "accelerometer_angles", "world_acceleration", "ComplementaryFilter",
    "PositionKalmanFilter", "EstimatorConfig", "ESTIMATOR_KEYS",
]

GYRO = ("wx_gyro", "wy_gyro", "wz_gyro")
ACCEL = ("fx_acc", "fy_acc", "fz_acc")
HEADING = "psi_heading"
FIX = ("x_fix", "y_fix", "z_fix")
ATTITUDE_OUTPUTS = ("phi_hat", "theta_hat", "psi_hat", "wx_hat", "wy_hat", "wz_hat")
POSITION_OUTPUTS = ("x_hat", "y_hat", "z_hat", "vx_hat", "vy_hat", "vz_hat")
#: Plant states the two estimators estimate (``<name>_hat``), in STATE_NAMES order.
ESTIMATED = tuple(s for s in STATE_NAMES
                  if f"{s}_hat" in ATTITUDE_OUTPUTS + POSITION_OUTPUTS)


def _wrap(a):
    """Angle(s) wrapped to ``(-π, π]``."""
    return np.pi - np.mod(np.pi - np.asarray(a, float), 2.0 * np.pi)


def accelerometer_angles(f: np.ndarray) -> tuple[float, float]:
    r"""Roll and pitch whose gravity direction is the specific force ``f`` (body axes).

    For an unaccelerated body :math:`f = R^\mathsf{T} g e_3 = g(-\sin\theta,
    \sin\phi\cos\theta, \cos\phi\cos\theta)`, so

    .. math:: \phi_a = \operatorname{atan2}(f_y, f_z), \qquad
              \theta_a = \operatorname{atan2}(-f_x, \sqrt{f_y^2 + f_z^2}).

    Parameters
    ----------
    f : array_like, shape (3,)
        Specific force [m/s²].

    Returns
    -------
    phi, theta : float
        [rad].

    Examples
    --------
    >>> import numpy as np
    >>> phi, theta = accelerometer_angles(9.81 * np.array([-np.sin(0.2), 0.0, np.cos(0.2)]))
    >>> round(phi, 12), round(theta, 12)
    (0.0, 0.2)
    """
    fx, fy, fz = (float(v) for v in f)
    return math.atan2(fy, fz), math.atan2(-fx, math.hypot(fy, fz))


def _rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body-to-world rotation R = Rz(psi) Ry(theta) Rx(phi) (docs/conventions.md)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ])


def world_acceleration(f: np.ndarray, euler: np.ndarray, g: float) -> np.ndarray:
    r"""Acceleration of the body origin in world axes from the specific force:
    :math:`a = R(\hat\Theta)\,f - g e_3`.

    Parameters
    ----------
    f : array_like, shape (3,)
        Measured specific force, body axes [m/s²].
    euler : array_like, shape (3,)
        Estimated ZYX Euler angles ``(phi, theta, psi)`` [rad].
    g : float
        Gravitational acceleration [m/s²].

    Returns
    -------
    ndarray, shape (3,)
        [m/s²].
    """
    a = _rotation(*(float(e) for e in euler)) @ np.asarray(f, float)
    a[2] -= g
    return a


# ---------------------------------------------------------------------------------------
# Attitude
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ComplementaryFilter:
    r"""Attitude and gyro bias from gyro, accelerometer and heading.

    Per Euler angle :math:`\Theta_i` with measured angle :math:`\Theta_{a,i}`
    (roll and pitch from the accelerometer, :func:`accelerometer_angles`; yaw from
    the heading) and error :math:`e_i = \Theta_{a,i} - \hat\Theta_i` (wrapped):

    .. math::

        \dot{\hat\Theta} = W(\hat\phi, \hat\theta)\,(\omega_m - \hat b) + K_p e,
        \qquad \dot{\hat b} = -K_i e, \qquad \hat\omega = \omega_m - \hat b,

    with :math:`K_p = 2\zeta\omega_c`, :math:`K_i = \omega_c^2` per axis
    (:math:`\omega_c` the tilt or yaw bandwidth).  At hover, per axis,
    :math:`\hat\Theta = H(s)\,\omega_m/s + L(s)\,\Theta_a` with
    :math:`L = (K_p s + K_i)/(s^2 + K_p s + K_i)` and :math:`H = 1 - L`: the gyro
    above the bandwidth, the reference below it, a gyro bias removed exactly.

    Parameters
    ----------
    tilt_bandwidth : float
        :math:`\omega_c` of roll and pitch [rad/s] (docs/sensing.md: the choice).
    yaw_bandwidth : float
        :math:`\omega_c` of yaw [rad/s].
    damping : float
        :math:`\zeta` [-].
    g : float
        Gravitational acceleration [m/s²] (the hover specific force).
    rate : float
        IMU rate of :meth:`step` [Hz].
    """

    tilt_bandwidth: float = EstimatorConfig.tilt_bandwidth
    yaw_bandwidth: float = EstimatorConfig.yaw_bandwidth
    damping: float = EstimatorConfig.damping
    g: float = 9.81
    rate: float = 1000.0

    STATES = ("cf_phi", "cf_theta", "cf_psi", "cf_bx", "cf_by", "cf_bz")
    INPUTS = (*GYRO, *ACCEL, HEADING)
    OUTPUTS = ATTITUDE_OUTPUTS

    def __post_init__(self) -> None:
        for name in ("tilt_bandwidth", "yaw_bandwidth", "damping", "g", "rate"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not (
                    math.isfinite(v) and v > 0):
                raise ValueError(f"estimators.attitude.{name} = {v!r}: must be finite and > 0")
            object.__setattr__(self, name, float(v))

    @property
    def gains(self) -> tuple[np.ndarray, np.ndarray]:
        """``(K_p, K_i)`` per axis (roll, pitch, yaw), shape (3,) each."""
        w = np.array([self.tilt_bandwidth, self.tilt_bandwidth, self.yaw_bandwidth])
        return 2.0 * self.damping * w, w**2

    @staticmethod
    def hover_state() -> np.ndarray:
        """The state at level hover with no bias, shape (6,)."""
        return np.zeros(6)

    def hover_input(self, psi: float = 0.0) -> np.ndarray:
        """The measurements at hover (no noise): ``(0, 0, 0, 0, 0, g, psi)``.

        Parameters
        ----------
        psi : float
            Heading [rad].
        """
        return np.array([0.0, 0.0, 0.0, 0.0, 0.0, self.g, psi])

    def derivative(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The filter's continuous-time right-hand side.

        Parameters
        ----------
        x : array_like, shape (6,)
            ``(phi, theta, psi, b_x, b_y, b_z)`` estimates [rad, rad/s].
        u : array_like, shape (7,)
            :attr:`INPUTS`: gyro [rad/s], specific force [m/s²], heading [rad].

        Returns
        -------
        ndarray, shape (6,)
        """
        x = np.asarray(x, float)
        u = np.asarray(u, float)
        phi, theta = x[0], x[1]
        w = u[0:3] - x[3:6]
        phi_a, theta_a = accelerometer_angles(u[3:6])
        e = _wrap(np.array([phi_a, theta_a, u[6]]) - x[0:3])
        kp, ki = self.gains
        sf, cf = math.sin(phi), math.cos(phi)
        ct, tt = math.cos(theta), math.tan(theta)
        euler_rates = np.array([
            w[0] + sf * tt * w[1] + cf * tt * w[2],
            cf * w[1] - sf * w[2],
            (sf * w[1] + cf * w[2]) / ct,
        ])
        return np.concatenate([euler_rates + kp * e, -ki * e])

    def output(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``(phi_hat, theta_hat, psi_hat, wx_hat, wy_hat, wz_hat)``.

        Parameters
        ----------
        x : array_like, shape (6,)
        u : array_like, shape (7,)
        """
        x = np.asarray(x, float)
        return np.concatenate([x[0:3], np.asarray(u, float)[0:3] - x[3:6]])

    def linear_block(self, name: str = "attitude_estimator") -> control.StateSpace:
        """The hover linearisation of :meth:`derivative` and :meth:`output`.

        Inputs are deviations from :meth:`hover_input` (so ``fz_acc`` is the change of
        the specific force from ``g``), named :attr:`INPUTS`; outputs :attr:`OUTPUTS`.

        Parameters
        ----------
        name : str

        Returns
        -------
        control.StateSpace
            Continuous-time, 6 states, 7 inputs, 6 outputs.
        """
        kp, ki = self.gains
        A = np.block([[-np.diag(kp), -np.eye(3)], [np.diag(ki), np.zeros((3, 3))]])
        # measured angles: d(phi_a)/d(fy) = 1/g, d(theta_a)/d(fx) = -1/g, psi_a = psi_heading
        S = np.zeros((3, 4))
        S[0, 1] = 1.0 / self.g
        S[1, 0] = -1.0 / self.g
        S[2, 3] = 1.0
        B = np.zeros((6, 7))
        B[0:3, 0:3] = np.eye(3)
        B[0:3, 3:7] = np.diag(kp) @ S
        B[3:6, 3:7] = -np.diag(ki) @ S
        C = np.block([[np.eye(3), np.zeros((3, 3))], [np.zeros((3, 3)), -np.eye(3)]])
        D = np.zeros((6, 7))
        D[3:6, 0:3] = np.eye(3)
        return control.ss(A, B, C, D, inputs=list(self.INPUTS), outputs=list(self.OUTPUTS),
                          states=list(self.STATES), name=name)

    @property
    def _step_matrix(self) -> np.ndarray:
        r""":math:`M = \int_0^{T_s} e^{A\tau}\,d\tau` of the hover linearisation."""
        A = np.asarray(self.linear_block().A)
        n = A.shape[0]
        aug = np.zeros((2 * n, 2 * n))
        aug[:n, :n] = A
        aug[:n, n:] = np.eye(n)
        return expm(aug / self.rate)[:n, n:]

    def step(self, x: np.ndarray, u: np.ndarray, M: np.ndarray | None = None) -> np.ndarray:
        r"""One IMU period: :math:`x_{k+1} = x_k + M\,f(x_k, u_k)`,
        :math:`M = \int_0^{T_s} e^{A\tau}d\tau` (exponential Euler with the hover
        Jacobian :math:`A`).

        Its linearisation at hover is :math:`e^{AT_s}\,\delta x + M B\,\delta u`: the
        zero-order-hold discretisation of :meth:`linear_block`, exactly.

        Parameters
        ----------
        x : array_like, shape (6,)
        u : array_like, shape (7,)
            The samples at :math:`t_k`, held over the period.
        M : ndarray, optional
            :math:`M` (computed if not given; pass it when stepping many times).

        Returns
        -------
        ndarray, shape (6,)
        """
        if M is None:
            M = self._step_matrix
        return np.asarray(x, float) + M @ self.derivative(x, u)

    def run(self, x0: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step through a sequence of IMU samples.

        Parameters
        ----------
        x0 : array_like, shape (6,)
        inputs : array_like, shape (n, 7)

        Returns
        -------
        states, outputs : ndarray, shapes (n, 6)
            The state and the output at each sample (before its step).
        """
        M = self._step_matrix
        inputs = np.asarray(inputs, float)
        xs = np.empty((len(inputs), 6))
        ys = np.empty((len(inputs), 6))
        x = np.asarray(x0, float)
        for k, u in enumerate(inputs):
            xs[k] = x
            ys[k] = self.output(x, u)
            x = self.step(x, u, M)
        return xs, ys


# ---------------------------------------------------------------------------------------
# Position and velocity
# ---------------------------------------------------------------------------------------
def _times(X: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``M`` applied to each state (last axis) of ``X``: one matrix product, not a
    stacked one (numpy's stacked matmul of small matrices is ~50 times slower)."""
    return (X.reshape(-1, X.shape[-1]) @ M.T).reshape(X.shape)


class PositionKalmanFilter:
    r"""Position, velocity and accelerometer bias per world axis, from the
    accelerometer (at the IMU rate) and position fixes (at their rate, late by their
    latency).

    Model per axis, IMU period :math:`T`, state :math:`(p, v, b)`, input the measured
    acceleration :math:`a_m = a + b + w` (:func:`world_acceleration`) held over
    :math:`T`:

    .. math::

        F = \begin{bmatrix} 1 & T & -T^2/2 \\ 0 & 1 & -T \\ 0 & 0 & 1 \end{bmatrix},\quad
        G = \begin{bmatrix} T^2/2 \\ T \\ 0 \end{bmatrix},\quad
        Q = \sigma_a^2 G G^\mathsf{T} + \operatorname{diag}(0, 0, K^2 T),

    :math:`\sigma_a = n\sqrt{f_s/2}` and :math:`K` from the :class:`~qarm_ctrl.
    sensing.sensors.Accelerometer`; a fix every :math:`N` IMU periods measures
    :math:`p` with variance :math:`\sigma_p^2`.  The gain is the steady-state gain of
    the fix-rate model :math:`(F^N, \sum_{j<N} F^j Q F^{j\mathsf{T}}, H, \sigma_p^2)`
    from :func:`scipy.linalg.solve_discrete_are` -- the limit the time-varying filter
    reaches after a few fixes -- so the filter is time-invariant and has a linear
    block.

    Parameters
    ----------
    accel : Accelerometer
    position : PositionFix
        Its rate must divide the accelerometer's rate and its latency must be a whole
        number of IMU periods.
    g : float
        Gravitational acceleration [m/s²].
    estimate_bias : bool
        Estimate the accelerometer bias (3 states per axis) or not (2).

    Raises
    ------
    ValueError
        Naming ``sensors.position.rate``, ``sensors.position.latency`` or a zero
        ``sensors.position.noise_*``.
    """

    def __init__(self, accel: Accelerometer | None = None, position: PositionFix | None = None,
                 *, g: float = 9.81, estimate_bias: bool = True) -> None:
        self.accel = accel = accel or Accelerometer()
        self.position = position = position or PositionFix()
        self.g = float(g)
        self.estimate_bias = bool(estimate_bias)
        ratio = accel.rate / position.rate
        N = round(ratio)
        if N < 1 or abs(ratio - N) > 1e-9 * ratio:
            raise ValueError(f"sensors.position.rate = {position.rate!r}: must divide the "
                             f"accelerometer's rate {accel.rate!r} Hz (IMU periods per fix "
                             f"must be whole, got {ratio:.6g})")
        d = round(position.latency * accel.rate)
        if abs(position.latency * accel.rate - d) > 1e-6:
            raise ValueError(f"sensors.position.latency = {position.latency!r}: must be a whole "
                             f"number of IMU periods (1/{accel.rate:g} s)")
        for key in ("noise_horizontal", "noise_vertical"):
            if not getattr(position, key) > 0:
                raise ValueError(f"sensors.position.{key} = {getattr(position, key)!r}: must "
                                 "be > 0 for the Kalman filter (a noiseless fix has no "
                                 "steady-state gain)")
        self.N, self.delay = int(N), int(d)
        self.T = T = 1.0 / accel.rate
        n = 3 if self.estimate_bias else 2
        self.nx = n
        F = np.array([[1.0, T, -T * T / 2], [0.0, 1.0, -T], [0.0, 0.0, 1.0]])[:n, :n]
        G = np.array([T * T / 2, T, 0.0])[:n]
        sigma_a = white_noise_std(accel.noise_density, accel.rate)
        Q = sigma_a**2 * np.outer(G, G)
        if self.estimate_bias:
            Q[2, 2] = accel.bias_random_walk**2 * T
        self.F, self.G, self.Q = F, G, Q
        self.H = np.eye(1, n)
        FN, QN = np.eye(n), np.zeros((n, n))
        for _ in range(self.N):
            QN = F @ QN @ F.T + Q
            FN = F @ FN
        self.F_fix, self.Q_fix = FN, QN
        self.R = position.noise_std**2                      # per axis (x, y, z)
        self.P_prior = np.empty((3, n, n))
        self.P_post = np.empty((3, n, n))
        self.gain = np.empty((3, n))
        for i in range(3):
            P = solve_discrete_are(FN.T, self.H.T, QN, np.array([[self.R[i]]]))
            K = (P @ self.H.T / (self.H @ P @ self.H.T + self.R[i])).ravel()
            self.P_prior[i] = P
            self.P_post[i] = (np.eye(n) - np.outer(K, self.H)) @ P
            self.gain[i] = K
        self._Fpow = [np.linalg.matrix_power(F, j) for j in range(self.delay + 1)]

    @property
    def STATES(self) -> tuple[str, ...]:
        """Names of the per-axis states, axis-major (``kf_x_p, kf_x_v, kf_x_b, ...``)."""
        parts = ("p", "v", "b")[: self.nx]
        return tuple(f"kf_{a}_{p}" for a in "xyz" for p in parts)

    def gain_sequence(self, axis: int, n_fixes: int, P0: np.ndarray) -> np.ndarray:
        """Gains of the time-varying filter for the first ``n_fixes`` fixes (the Riccati
        recursion of the fix-rate model from the prior covariance ``P0``).

        Parameters
        ----------
        axis : int
            0, 1, 2 for x, y, z.
        n_fixes : int
        P0 : array_like, shape (nx, nx)

        Returns
        -------
        ndarray, shape (n_fixes, nx)
        """
        P = np.asarray(P0, float)
        out = np.empty((n_fixes, self.nx))
        H, R = self.H, self.R[axis]
        for j in range(n_fixes):
            K = (P @ H.T / (H @ P @ H.T + R)).ravel()
            out[j] = K
            P = (np.eye(self.nx) - np.outer(K, H)) @ P
            P = self.F_fix @ P @ self.F_fix.T + self.Q_fix
        return out

    def initial_state(self, position=(0.0, 0.0, 5.0)) -> np.ndarray:
        """The state at rest at ``position`` with no bias, shape (3, nx).

        Parameters
        ----------
        position : sequence of 3 float
            [m].
        """
        x = np.zeros((3, self.nx))
        x[:, 0] = position
        return x

    def run(self, x0: np.ndarray, accel_world: np.ndarray, fixes: np.ndarray) -> np.ndarray:
        """Filter a run: the estimate at every IMU sample.

        IMU sample ``k`` is at ``t_k = k T``; fix ``j`` is taken at ``t_{jN}`` and
        arrives ``delay`` samples later.  At each sample: a fix that arrives corrects
        the stored estimate at the fix's own time and, through ``F``, every stored
        estimate since (the same as re-running the prediction from there); then the
        estimate is output; then it is predicted with the held acceleration.

        Parameters
        ----------
        x0 : array_like, shape (..., 3, nx)
            Estimate at ``t_0`` (leading dimensions: independent runs at once).
        accel_world : array_like, shape (n, ..., 3)
            :func:`world_acceleration` at each IMU sample [m/s²].
        fixes : array_like, shape (m, ..., 3)
            Position fixes [m]; fix ``j`` is used if it arrives before the end.

        Returns
        -------
        ndarray, shape (n, ..., 3, nx)
            The estimate output at each IMU sample.
        """
        a = np.asarray(accel_world, float)
        fixes = np.asarray(fixes, float)
        n, d, N = len(a), self.delay, self.N
        x0 = np.asarray(x0, float)
        hist = np.empty((n + 1, *x0.shape))
        hist[0] = x0
        out = np.empty((n, *x0.shape))
        for k in range(n):
            j, rem = divmod(k - d, N)
            if k >= d and rem == 0 and j < len(fixes):
                m = k - d                                    # the fix's own sample
                nu = fixes[j] - hist[m, ..., 0]
                corr = self.gain * nu[..., None]             # (..., 3, nx)
                for i in range(d + 1):
                    hist[m + i] += _times(corr, self._Fpow[i])
            out[k] = hist[k]
            hist[k + 1] = _times(hist[k], self.F) + a[k][..., None] * self.G
        return out

    # -- the linear block ------------------------------------------------------------
    def _frame_layout(self) -> tuple[int, int]:
        """``(m, r)``: a fix arrives ``m`` whole fix periods and ``r`` IMU periods late."""
        return divmod(self.delay, self.N)

    def _frame(self, mem: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One fix period of the filter as a map of (memory, held inputs): linear in both.

        Memory: the estimates at the last ``m + 1`` fix instants (the oldest is the one
        whose fix arrives in this period; the newest is now), then the ``m`` fixes
        taken but not yet arrived.  Inputs: world acceleration (3), fix taken now (3).
        """
        m, r = self._frame_layout()
        nx, N = self.nx, self.N
        nstate = (m + 1) * 3 * nx
        S = mem[:nstate].reshape(m + 1, 3, nx).copy()
        pending = mem[nstate:].reshape(m, 3)
        a, y_now = u[0:3], u[3:6]
        y_arriving = pending[0] if m else y_now
        c = S[m].copy()
        FN = self.F_fix
        out = None
        for i in range(N):
            if i == r:
                corr = self.gain * (y_arriving - S[0, :, 0])[:, None]
                for level in range(m + 1):
                    S[level] += corr @ np.linalg.matrix_power(FN, level).T
                c += corr @ np.linalg.matrix_power(self.F, m * N + i).T
            if i == 0:
                out = c[:, 0:2].T.ravel()            # (x, y, z, vx, vy, vz)
            c = c @ self.F.T + a[:, None] * self.G
        S = np.concatenate([S[1:], c[None]])
        new_pending = np.concatenate([pending[1:], y_now[None]]) if m else pending
        return np.concatenate([S.ravel(), new_pending.ravel()]), out

    def _input_map(self) -> np.ndarray:
        """(world acceleration, fix) from the blocks' inputs (f, phi_hat, theta_hat,
        fix) at hover, yaw 0: a = f + g (theta, -phi, 0)."""
        L = np.zeros((6, 8))
        L[0:3, 0:3] = np.eye(3)
        L[0, 4] = self.g
        L[1, 3] = -self.g
        L[3:6, 5:8] = np.eye(3)
        return L

    def linear_block(self, name: str = "position_estimator") -> control.StateSpace:
        r"""The filter over one fix period as a discrete-time block (``dt`` = the fix
        period), inputs held over the period.

        The world acceleration enters through its hover linearisation,
        :math:`\delta a = \delta f + g(\hat\theta, -\hat\phi, 0)` (yaw 0), so the
        inputs are ``fx_acc, fy_acc, fz_acc, phi_hat, theta_hat`` (deviations from
        hover) and ``x_fix, y_fix, z_fix``; the outputs are :data:`POSITION_OUTPUTS`
        at the fix instants.  The state is the filter's memory: the estimates at the
        fix instants whose fixes are still in flight, and those fixes.

        Parameters
        ----------
        name : str

        Returns
        -------
        control.StateSpace
        """
        m, _ = self._frame_layout()
        nmem = (m + 1) * 3 * self.nx + 3 * m
        # The frame map is linear: its matrices are its values on the unit vectors.
        E = np.eye(nmem)
        cols_x = [self._frame(E[j], np.zeros(6)) for j in range(nmem)]
        cols_u = [self._frame(np.zeros(nmem), np.eye(6)[j]) for j in range(6)]
        A = np.column_stack([c[0] for c in cols_x])
        C = np.column_stack([c[1] for c in cols_x])
        Bw = np.column_stack([c[0] for c in cols_u])
        Dw = np.column_stack([c[1] for c in cols_u])
        L = self._input_map()
        states = [f"kf{lvl}_{s}" for lvl in range(m + 1) for s in self.STATES]
        states += [f"kf_fix{lvl}_{a}" for lvl in range(m) for a in "xyz"]
        return control.ss(A, Bw @ L, C, Dw @ L, 1.0 / self.position.rate,
                          inputs=[*ACCEL, "phi_hat", "theta_hat", *FIX],
                          outputs=list(POSITION_OUTPUTS), states=states, name=name)

    def tick_blocks(self, name: str = "position_estimator") -> list[control.StateSpace]:
        r"""The filter at the IMU rate as one discrete-time block per phase of the fix
        cycle: ``blocks[k % N]`` is IMU sample ``k`` (``N`` IMU periods per fix), in the
        steady state (``k >= delay``).

        Sample ``k`` does what :meth:`run` (and the compiled
        :func:`~qarm_ctrl.sensing.kernels.kalman_step_kernel`) do: if the fix taken at
        ``k - delay`` arrives (``(k - delay) % N == 0``) it corrects the stored estimate
        of that sample and, through ``F``, each one since; the estimate at ``k`` is the
        output; it is predicted with the world acceleration, which enters through its
        hover linearisation as in :meth:`linear_block`.  The state: per axis the
        estimates at samples ``k - delay .. k`` (before this sample's correction), then
        the fixes measured at ``k - 1 .. k - delay`` (a delay line of the fix inputs, so
        the block reads the plant's position at every sample, as the sensors' block
        gives it; only the samples a fix is taken at are ever used).

        Parameters
        ----------
        name : str

        Returns
        -------
        list of control.StateSpace
            ``N`` blocks, ``dt`` the IMU period, the same states, inputs and outputs as
            :meth:`linear_block`'s signals (states ``kf<i>_...``, ``kf_fix<j>_x``).
        """
        d, N, nx = self.delay, self.N, self.nx
        ns = (d + 1) * 3 * nx
        nmem = ns + 3 * d
        Fpow = [np.linalg.matrix_power(self.F, i) for i in range(d + 1)]

        def tick(mem: np.ndarray, u: np.ndarray, has: bool) -> tuple[np.ndarray, np.ndarray]:
            S = mem[:ns].reshape(d + 1, 3, nx).copy()
            line = mem[ns:].reshape(d, 3)
            a, y_now = u[0:3], u[3:6]
            if has:
                y = line[d - 1] if d else y_now            # measured at k - delay
                corr = self.gain * (y - S[0, :, 0])[:, None]
                for i in range(d + 1):
                    S[i] += corr @ Fpow[i].T
            out = S[d][:, 0:2].T.ravel()                  # (x, y, z, vx, vy, vz)
            nxt = S[d] @ self.F.T + a[:, None] * self.G
            S = np.concatenate([S[1:], nxt[None]])
            line = np.concatenate([y_now[None], line[:-1]]) if d else line
            return np.concatenate([S.ravel(), line.ravel()]), out

        L = self._input_map()
        states = [f"kf{lvl}_{st}" for lvl in range(d + 1) for st in self.STATES]
        states += [f"kf_fix{j + 1}_{ax}" for j in range(d) for ax in "xyz"]
        E, Eu = np.eye(nmem), np.eye(6)
        blocks = []
        for phase in range(N):
            has = (phase - d) % N == 0
            cols_x = [tick(E[j], np.zeros(6), has) for j in range(nmem)]
            cols_u = [tick(np.zeros(nmem), Eu[j], has) for j in range(6)]
            A = np.column_stack([c[0] for c in cols_x]).reshape(nmem, nmem)
            C = np.column_stack([c[1] for c in cols_x]).reshape(6, nmem)
            Bw = np.column_stack([c[0] for c in cols_u])
            Dw = np.column_stack([c[1] for c in cols_u])
            blocks.append(control.ss(A, Bw @ L, C, Dw @ L, self.T,
                                     inputs=[*ACCEL, "phi_hat", "theta_hat", *FIX],
                                     outputs=list(POSITION_OUTPUTS), states=states,
                                     name=name))
        return blocks

    def continuous_block(self, name: str = "position_estimator") -> control.StateSpace:
        r"""The continuous-time counterpart for the continuous-time analysis: the
        steady-state Kalman-Bucy filter of the same model and noise.

        Per axis :math:`\dot{\hat x} = A\hat x + B a + K_c(p_{fix} - \hat p)` with
        :math:`A = [[0, 1, 0], [0, 0, -1], [0, 0, 0]]`, :math:`B = (0, 1, 0)`, process
        intensities :math:`n^2/2` (the accelerometer's one-sided density made
        two-sided) on :math:`v` and :math:`K^2` on :math:`b`, and measurement intensity
        :math:`\sigma_p^2 / f_{fix}` (a white sequence of variance :math:`\sigma_p^2`
        every :math:`1/f_{fix}` seconds); :math:`K_c = P C^\mathsf{T} R^{-1}` from
        :func:`scipy.linalg.solve_continuous_are`.  It is the limit of the discrete
        filter as both rates grow; the fix's latency is not in it (a delay
        :math:`e^{-sL}` at the fix inputs, for the analysis to add).

        Parameters
        ----------
        name : str

        Returns
        -------
        control.StateSpace
            Inputs and outputs as :meth:`linear_block`; ``dt = 0``.
        """
        n = self.nx
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]])[:n, :n]
        B = np.array([0.0, 1.0, 0.0])[:n]
        Qc = np.zeros((n, n))
        Qc[1, 1] = self.accel.noise_density**2 / 2
        if self.estimate_bias:
            Qc[2, 2] = self.accel.bias_random_walk**2
        C = np.eye(1, n)
        Ac = np.zeros((3 * n, 3 * n))
        Bc = np.zeros((3 * n, 8))
        Cc = np.zeros((6, 3 * n))
        self.gain_continuous = np.empty((3, n))
        L = self._input_map()
        for i in range(3):
            r = self.R[i] / self.position.rate
            P = solve_continuous_are(A.T, C.T, Qc, np.array([[r]]))
            K = (P @ C.T / r).ravel()
            self.gain_continuous[i] = K
            sl = slice(i * n, (i + 1) * n)
            Ac[sl, sl] = A - np.outer(K, C)
            Bc[sl] = np.outer(B, L[i]) + np.outer(K, L[3 + i])
            Cc[i, i * n] = 1.0
            Cc[3 + i, i * n + 1] = 1.0
        return control.ss(Ac, Bc, Cc, np.zeros((6, 8)),
                          inputs=[*ACCEL, "phi_hat", "theta_hat", *FIX],
                          outputs=list(POSITION_OUTPUTS), states=list(self.STATES), name=name)
