r"""The position-loop MPC: thrust and attitude set points over the compiled attitude loop.

The second scope of docs/mpc.md §1: the MPC replaces the position PID and the
attitude-command law only; the paper's attitude PID + DOB stay inside (compiled, in the
fast engine's ``controller_hook`` mode ``"position"``).  Its prediction model is the
translational part of the hover linearisation (:func:`position_model`): states
``x, y, z, vx, vy, vz``, inputs the thrust deviation and the roll and pitch set points,
the attitude taken as following its set point (the inner loop is not modelled; its
effect on the closed loop is what the nonlinear runs show).  The tilt limit is a hard
bound on the set points, the rotor limits a bound on the collective thrust
(``4 k_T omega^2``, no allowance for the torques).  The QP is sparse (OSQP,
warm-started), built once; the unconstrained solution (LQR with the DARE's terminal
weight) is evaluated first in closed form and OSQP called only when a bound would bind.
``disturbance="augmented"`` adds three constant accelerations and a steady-state
Kalman filter (offset-free); ``"dob"`` is not offered here (the attitude DOB already
runs inside).
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from qarm_ctrl.mpc.config import MPCConfig
from qarm_ctrl.mpc.model import STATES, prediction_model, zoh

__all__ = ["POSITION_STATES", "POSITION_INPUTS", "position_model", "PositionMPC"]

POSITION_STATES = ("x", "y", "z", "vx", "vy", "vz")
POSITION_INPUTS = ("T", "phi_d", "theta_d")


def position_model(params=None, *, q1: float = -math.pi / 2, sample_time: float = 0.01):
    """``(A, B, E, u_trim_T)``: the translational hover model, exact ZOH at the sample
    time.

    Parameters
    ----------
    params : QuadArmParams, optional
    q1 : float
        Arm angle of the linearisation [rad].
    sample_time : float
        [s], > 0.

    Returns
    -------
    tuple
        ``A`` (6, 6), ``B`` (6, 3) (inputs :data:`POSITION_INPUTS`, deviations),
        ``E`` (6, 3) (constant accelerations on ``vx, vy, vz``), the trim thrust [N].
    """
    m = prediction_model(params, q1=q1, sample_time=sample_time)
    Ac, Bc = np.asarray(m.continuous.A), np.asarray(m.continuous.B)
    iv = [STATES.index(k) for k in ("vx", "vy", "vz")]
    ia = [STATES.index("phi"), STATES.index("theta")]
    A = np.zeros((6, 6))
    A[0:3, 3:6] = np.eye(3)
    B = np.zeros((6, 3))
    B[3:6, 0] = Bc[iv, 0]
    B[3:6, 1:3] = Ac[np.ix_(iv, ia)]
    E = np.vstack([np.zeros((3, 3)), np.eye(3)])
    Ad, BE = zoh(A, np.hstack([B, E]), sample_time)
    return Ad, BE[:, :3], BE[:, 3:], float(m.u_trim[0]), m


class PositionMPC:
    """The position-loop MPC (module docstring), for ``controller_hook`` mode
    ``"position"``.

    Parameters
    ----------
    config : MPCConfig, optional
        ``horizon``, ``sample_time``, ``tilt_max``, ``omega_min/max``,
        ``disturbance`` (``"none"`` or ``"augmented"``), ``kalman_*``, the OSQP settings
        and ``shortcut`` are used; ``Q`` and ``R`` are not (see ``Q``, ``R`` here).
    params : QuadArmParams, optional
    Q : 6 numbers, optional
        Diagonal weight on ``x, y, z, vx, vy, vz``; the translational entries of
        :data:`~qarm_ctrl.mpc.config.DEFAULT_Q` by default.
    R : 3 numbers, optional
        Diagonal weight on ``T`` [1/N^2] and the set points [1/rad^2]; (0.5, 50, 50).
    kalman_disturbance : float
        The augmented filter's disturbance intensity, in place of the config's: with
        the config's 1e-4 the filter reads the unmodelled attitude loop's lag as a
        disturbance and the loop diverges in the nonlinear runs; 1e-7 is stable
        (docs/mpc.md §1).
    """

    mode = "position"

    def __init__(self, config: MPCConfig | None = None, params=None, *, Q=None, R=None,
                 kalman_disturbance: float = 1e-7):
        import osqp

        from qarm_ctrl.params import QuadArmParams

        cfg = config or MPCConfig()
        if cfg.disturbance not in ("none", "augmented"):
            raise ValueError(f"MPCConfig.disturbance = {cfg.disturbance!r}: the position "
                             "MPC offers 'none' or 'augmented' (the DOB runs inside)")
        self.config, self.params = cfg, params or QuadArmParams()
        A, B, E, self.T_trim, full = position_model(self.params, q1=cfg.q1,
                                                     sample_time=cfg.sample_time)
        self.A, self.B, self.E = A, B, E
        Qd = np.array([40.0, 40.0, 40.0, 10.0, 10.0, 10.0] if Q is None else Q, float)
        Rd = np.array([0.5, 50.0, 50.0] if R is None else R, float)
        if Qd.shape != (6,) or np.any(Qd < 0) or Rd.shape != (3,) or np.any(Rd <= 0):
            raise ValueError("PositionMPC: Q must be 6 numbers >= 0 and R 3 numbers > 0")
        Q, R = np.diag(Qd), np.diag(Rd)
        self.Q, self.R = Q, R
        P = sla.solve_discrete_are(A, B, Q, R)
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        if np.max(np.abs(np.linalg.eigvals(A - B @ K))) >= 1.0:
            raise ValueError("PositionMPC: Q leaves a mode undetectable")
        self.P, self.K = P, K
        N, nx, nu = cfg.horizon, 6, 3
        wmin, wmax = full.rotor_limits(cfg.omega_min, cfg.omega_max)
        kT = self.params.k_T
        self.T_limits = (4 * kT * wmin**2, 4 * kT * wmax**2)
        self.u_lo = np.array([self.T_limits[0] - self.T_trim, -cfg.tilt_max, -cfg.tilt_max])
        self.u_hi = np.array([self.T_limits[1] - self.T_trim, cfg.tilt_max, cfg.tilt_max])
        # Offset-free: augmented Kalman filter on three constant accelerations.
        if cfg.disturbance == "augmented":
            Aa = np.block([[A, E], [np.zeros((3, nx)), np.eye(3)]])
            Ca = np.hstack([np.eye(nx), np.zeros((nx, 3))])
            W = np.diag([cfg.kalman_process] * nx + [float(kalman_disturbance)] * 3)
            V = cfg.kalman_measurement * np.eye(nx)
            Pk = sla.solve_discrete_are(Aa.T, Ca.T, W, V)
            self._L = Pk @ Ca.T @ np.linalg.inv(Ca @ Pk @ Ca.T + V)
            self._Aa, self._Ba, self._Ca = Aa, np.vstack([B, np.zeros((3, nu))]), Ca
        self._Binv_v = np.linalg.inv(B[3:6] / cfg.sample_time)    # for the target u_s
        # Closed form of the unconstrained solution: U = Tu [dx0; v].
        G = np.linalg.inv(R + B.T @ P @ B)
        Lr = []
        for k in range(N + 1):
            L = np.zeros((nx, 3))
            L[0:3] = np.eye(3) * (k * cfg.sample_time)
            L[3:6] = np.eye(3)
            Lr.append(L)
        S = [None] * (N + 1)
        S[N] = -P @ Lr[N]
        for k in range(N - 1, 0, -1):
            S[k] = -Q @ Lr[k] + (A - B @ K).T @ S[k + 1]
        X = np.hstack([np.eye(nx), np.zeros((nx, 3))])
        Us = []
        for k in range(N):
            Uk = -K @ X + np.hstack([np.zeros((nu, nx)), -G @ B.T @ S[k + 1]])
            Us.append(Uk)
            X = A @ X + B @ Uk
        self._Tu = np.vstack(Us)
        self._S = S
        # Sparse QP: z = [dx_0..dx_N, du_0..du_{N-1}].
        nX, nU = nx * (N + 1), nu * N
        self._iu0 = nX
        Pqp = sp.block_diag([sp.kron(sp.eye(N), 2 * Q), 2 * P, sp.kron(sp.eye(N), 2 * R)],
                            format="csc")
        Ax = sp.kron(sp.eye(N + 1), -sp.eye(nx)) + sp.kron(sp.eye(N + 1, k=-1), A)
        Bu = sp.kron(sp.vstack([sp.csc_matrix((1, N)), sp.eye(N)]), B)
        Aqp = sp.vstack([sp.hstack([Ax, Bu]),
                         sp.hstack([sp.csc_matrix((nU, nX)), sp.eye(nU)])], format="csc")
        self._nX, self._nU = nX, nU
        self._l, self._u = np.zeros(Aqp.shape[0]), np.zeros(Aqp.shape[0])
        self._q = np.zeros(nX + nU)
        self._solver = osqp.OSQP()
        self._solver.setup(Pqp, self._q, Aqp, self._l, self._u, eps_abs=cfg.eps_abs,
                           eps_rel=cfg.eps_rel, max_iter=cfg.max_iter,
                           polishing=cfg.polish, warm_starting=True, verbose=False)
        self._ok = {osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE}
        self._Aqp = Aqp
        self.rate = 1.0 / cfg.sample_time
        self.computation_delay = False
        self.reset()

    def reset(self) -> None:
        """Forget the filter, the warm start and the counters."""
        self.stats = {"steps": 0, "qp_solves": 0, "fallback": 0, "bound_active": 0}
        self.solve_times: list[float] = []
        self._xa = None
        self.d_hat = np.zeros(3)
        self._solver.warm_start(x=np.zeros(self._Aqp.shape[1]),
                                y=np.zeros(self._Aqp.shape[0]))

    def __call__(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """One sample: ``(T, phi_d, theta_d, psi_d)`` for the hook's state and reference.

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray, shape (14,)
            The plant state (engine order).
        ref : ndarray, shape (7,)
            ``(x, y, z, vx, vy, vz, psi)`` reference [m, m/s, rad].
        """
        t0 = time.perf_counter()
        cfg, N, nx, nu = self.config, self.config.horizon, 6, 3
        xp = np.concatenate([x[0:3], x[6:9]])
        if cfg.disturbance == "augmented":
            if self._xa is None:
                self._xa = np.concatenate([xp, np.zeros(3)])
            xa = self._xa + self._L @ (xp - self._Ca @ self._xa)       # x_k|k
            self.d_hat = xa[nx:]
        # Target: position on the reference, at rest, accelerations cancelled.
        u_s = -self._Binv_v @ self.d_hat
        x_s = np.concatenate([ref[0:3], np.zeros(3)])
        dx0 = xp - x_s
        v = np.asarray(ref[3:6], dtype=float)
        st = self.stats
        st["steps"] += 1
        du = None
        if cfg.shortcut:
            U = (self._Tu @ np.concatenate([dx0, v])).reshape(N, nu) + u_s
            if np.all(U > self.u_lo + 1e-9) and np.all(U < self.u_hi - 1e-9):
                du = U[0] - u_s
        if du is None:
            st["qp_solves"] += 1
            l, u = self._l, self._u
            l[:nx] = u[:nx] = -dx0
            l[nx:self._nX] = u[nx:self._nX] = 0.0
            l[self._nX:] = np.tile(self.u_lo - u_s, N)
            u[self._nX:] = np.tile(self.u_hi - u_s, N)
            q = self._q
            q[:] = 0.0
            if np.any(v):
                for k in range(N + 1):
                    dr = np.concatenate([v * k * cfg.sample_time, v])
                    q[nx * k:nx * (k + 1)] = -2 * (self.P if k == N else self.Q) @ dr
            self._solver.update(q=q, l=l, u=u)
            res = self._solver.solve(raise_error=False)
            if res.info.status_val in self._ok:
                du = res.x[self._iu0:self._iu0 + nu]
            else:
                st["fallback"] += 1
                du = np.clip(-self.K @ dx0, self.u_lo - u_s, self.u_hi - u_s)
            uu = du + u_s
            if np.any(uu <= self.u_lo + 1e-6) or np.any(uu >= self.u_hi - 1e-6):
                st["bound_active"] += 1
        u_dev = du + u_s
        if cfg.disturbance == "augmented":
            self._xa = self._Aa @ xa + self._Ba @ u_dev
        self.solve_times.append(time.perf_counter() - t0)
        return np.array([self.T_trim + u_dev[0], u_dev[1], u_dev[2], ref[6]])
