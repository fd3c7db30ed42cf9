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

A design selects it with ``controller = "mpc"`` and ``[mpc] scope = "position"``
(:meth:`~qarm_ctrl.design.Design.mpc_controller`).  Its unconstrained law is an LTI
controller (:meth:`PositionMPC.lti_law`, the matrices the step evaluates); the plant it
controls is the paper's attitude loop closed around the vehicle
(:func:`inner_plant`: the one wiring without the position PID and the command law,
discretised exactly with the set points held), so its margins at ``T``, ``phi_d``,
``theta_d`` come from the same ``allmargin`` and survey as the whole-cascade MPC's
(:mod:`qarm_ctrl.mpc.analysis`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from qarm_ctrl.mpc._osqp import outcome, setup_osqp
from qarm_ctrl.mpc.config import KALMAN_DISTURBANCE, MPCConfig
from qarm_ctrl.mpc.model import STATES, prediction_model, zoh

__all__ = ["POSITION_STATES", "POSITION_INPUTS", "INNER_INPUTS", "position_model",
           "PositionMPC", "PositionLaw", "inner_plant"]

POSITION_STATES = ("x", "y", "z", "vx", "vy", "vz")
#: The position MPC's outputs (deviations: thrust from the trim [N], set points [rad]);
#: also the analysis points of its loop.
POSITION_INPUTS = ("T", "phi_d", "theta_d")
#: The inner loop's inputs: the hook's held outputs (``psi_d`` is the yaw reference).
INNER_INPUTS = ("T_cmd", "phi_d", "theta_d", "psi_d")
_IXP = [STATES.index(k) for k in POSITION_STATES]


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
        ``disturbance`` (``"none"`` or ``"augmented"``), ``kalman_*``, ``Q``, ``R``,
        ``q1``, the OSQP settings and ``shortcut`` are used (``scope`` need not be
        ``"position"``: this object is the position scope).
    params : QuadArmParams, optional
    Q : 6 numbers, optional
        Diagonal weight on ``x, y, z, vx, vy, vz``; by default the config's ``Q``
        restricted to those states (:data:`~qarm_ctrl.mpc.config.DEFAULT_Q`: 40 x 3,
        10 x 3).
    R : 3 numbers, optional
        Diagonal weight on ``T`` [1/N^2] and the set points [1/rad^2]; by default the
        config's ``R`` restricted to its first three entries (0.5, 50, 50).
    kalman_disturbance : float, optional
        The augmented filter's disturbance intensity; by default the config's
        ``kalman_disturbance``, or when that is not given
        ``KALMAN_DISTURBANCE["position"]`` = 1e-8 (with 1e-4, the whole cascade's
        default, the filter reads the unmodelled attitude loop's lag as a disturbance
        and the nonlinear runs diverge; with 1e-7 the linear loop at the hanging arm
        is unstable, docs/mpc.md §1).
    gains : ControllerGains or preset name, optional
        The inner attitude PID + DOB's gains (for the analysis's :func:`inner_plant`;
        the engine flies the design's); ``"paper-hover"`` by default.
    controller_config : ControllerConfig, optional
        The inner loop's structure (Q order, nominal inertias).
    osqp_settings : dict, optional
        Further OSQP ``setup`` settings (as :class:`~qarm_ctrl.mpc.MPC`'s).
    """

    mode = "position"

    def __init__(self, config: MPCConfig | None = None, params=None, *, Q=None, R=None,
                 kalman_disturbance: float | None = None, gains=None,
                 controller_config=None, osqp_settings: dict | None = None):

        from qarm_ctrl.controller.config import ControllerConfig
        from qarm_ctrl.params import QuadArmParams, gains_preset

        cfg = config or MPCConfig()
        if cfg.disturbance not in ("none", "augmented"):
            raise ValueError(f"MPCConfig.disturbance = {cfg.disturbance!r}: the position "
                             "MPC offers 'none' or 'augmented' (the DOB runs inside)")
        self.config, self.params = cfg, params or QuadArmParams()
        self.gains = (gains_preset(gains) if isinstance(gains, str)
                      else gains or gains_preset("paper-hover"))
        self.controller_config = controller_config or ControllerConfig()
        A, B, E, self.T_trim, full = position_model(self.params, q1=cfg.q1,
                                                     sample_time=cfg.sample_time)
        self.A, self.B, self.E = A, B, E
        self.model = full
        Qc, Rc = cfg.Q_matrix, cfg.R_matrix
        Q = Qc[np.ix_(_IXP, _IXP)] if Q is None else np.diag(np.asarray(Q, float))
        R = Rc[:3, :3] if R is None else np.diag(np.asarray(R, float))
        if (Q.shape != (6, 6) or np.linalg.eigvalsh(Q).min() < -1e-12
                or R.shape != (3, 3) or np.linalg.eigvalsh(R).min() <= 0):
            raise ValueError("PositionMPC: Q must be 6 numbers >= 0 and R 3 numbers > 0")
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
        kd = (float(kalman_disturbance) if kalman_disturbance is not None
              else cfg.kalman_disturbance if cfg.kalman_disturbance is not None
              else KALMAN_DISTURBANCE["position"])
        self.kalman_disturbance = kd
        if cfg.disturbance == "augmented":
            Aa = np.block([[A, E], [np.zeros((3, nx)), np.eye(3)]])
            Ca = np.hstack([np.eye(nx), np.zeros((nx, 3))])
            W = np.diag([cfg.kalman_process] * nx + [kd] * 3)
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
        self._solver, self._max_iter = setup_osqp(Pqp, self._q, Aqp, self._l, self._u, cfg,
                                                  osqp_settings)
        self._Aqp = Aqp
        self.rate = 1.0 / cfg.sample_time
        self.computation_delay = False
        self.reset()

    def reset(self) -> None:
        """Forget the filter, the warm start and the counters."""
        from qarm_ctrl.mpc.controller import MPCStats

        #: The counters as the whole-cascade MPC's (:class:`~qarm_ctrl.mpc.MPCStats`):
        #: ``tilt_active`` counts the steps whose first roll or pitch set point is on its
        #: bound, ``rotor_active`` those whose thrust is on the rotors' collective range
        #: (``soft`` stays 0: the bounds are hard; ``fallback``, ``cap_hits`` and
        #: ``inaccurate`` as there, the applied set points clipped to the bounds on every
        #: step).
        self.stats = MPCStats()
        self.solve_times: list[float] = []
        self.solve_cpu_times: list[float] = []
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
        t0, c0 = time.perf_counter(), time.thread_time()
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
        st.steps += 1
        du = None
        if cfg.shortcut:
            U = (self._Tu @ np.concatenate([dx0, v])).reshape(N, nu) + u_s
            if np.all(U > self.u_lo + 1e-9) and np.all(U < self.u_hi - 1e-9):
                du = U[0] - u_s
        if du is None:
            st.qp_solves += 1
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
            solved, inaccurate, cap_hit = outcome(res, self._max_iter)
            st.inaccurate += inaccurate
            st.cap_hits += cap_hit
            x_it = res.x
            if solved:
                du = res.x[self._iu0:self._iu0 + nu]
            else:       # fallback (counted; a cap hit whatever the status)
                st.fallback += 1
                if (cfg.fallback == "iterate" and x_it is not None
                        and np.all(np.isfinite(x_it[self._iu0:self._iu0 + nu]))):
                    du = x_it[self._iu0:self._iu0 + nu]     # OSQP's last ADMM iterate
                else:
                    du = -self.K @ dx0                      # the LTI law
            # Never beyond the hard bounds (a solved step can exceed them by ~eps).
            du = np.clip(du, self.u_lo - u_s, self.u_hi - u_s)
            uu = du + u_s
            if uu[0] <= self.u_lo[0] + 1e-6 or uu[0] >= self.u_hi[0] - 1e-6:
                st.rotor_active += 1
            if np.any(uu[1:] <= self.u_lo[1:] + 1e-6) or np.any(uu[1:] >= self.u_hi[1:] - 1e-6):
                st.tilt_active += 1
        u_dev = du + u_s
        if cfg.disturbance == "augmented":
            self._xa = self._Aa @ xa + self._Ba @ u_dev
        self.solve_times.append(time.perf_counter() - t0)
        self.solve_cpu_times.append(time.thread_time() - c0)
        return np.array([self.T_trim + u_dev[0], u_dev[1], u_dev[2], ref[6]])

    # -- one definition, two uses ------------------------------------------------------
    def lti_law(self) -> PositionLaw:
        r"""The unconstrained step as an LTI controller (:class:`PositionLaw`).

        The same matrices :meth:`__call__` evaluates when no bound binds: the first
        move :math:`-K(\delta x_p - [r; 0]) + F_v v` of the closed-form solution, the
        target's :math:`u_s = -B_v^{-1}\hat d` and the filter's update
        :math:`\hat x^+ = A_a(\hat x + L(\delta x_p - C_a\hat x)) + B_a u`.
        """
        cfg, K = self.config, self.K
        nu = 3
        F_v = self._Tu[:nu, 6:]
        D_r = K[:, :3]
        if cfg.disturbance != "augmented":
            return PositionLaw(np.zeros((0, 0)), np.zeros((0, 6)), np.zeros((0, 3)),
                               np.zeros((0, 3)), np.zeros((nu, 0)), -K, D_r, F_v,
                               cfg.sample_time)
        L, Aa, Ba, Ca = self._L, self._Aa, self._Ba, self._Ca
        Sd = np.hstack([np.zeros((3, 6)), np.eye(3)])
        ImLC = np.eye(9) - L @ Ca
        C_c = -self._Binv_v @ Sd @ ImLC
        D_c = -K - self._Binv_v @ Sd @ L
        return PositionLaw(Aa @ ImLC + Ba @ C_c, Aa @ L + Ba @ D_c, Ba @ D_r, Ba @ F_v, C_c,
                           D_c, D_r, F_v, cfg.sample_time)


@dataclass(frozen=True, eq=False)
class PositionLaw:
    r"""The position MPC's unconstrained law as a discrete LTI controller.

    :math:`\xi^+ = A_c\xi + B_c\,\delta x_p + B_r r + B_v v`,
    :math:`\delta u = C_c\xi + D_c\,\delta x_p + D_r r + D_v v`, with
    :math:`\delta x_p` the deviations of ``x, y, z, vx, vy, vz`` from the trim, ``r``
    the position reference's and ``v`` the velocity reference; :math:`\delta u` the
    thrust deviation and the roll and pitch set points; :math:`\xi` the augmented
    filter's prior (none without a disturbance model).
    """

    A_c: np.ndarray
    B_c: np.ndarray
    B_r: np.ndarray
    B_v: np.ndarray
    C_c: np.ndarray
    D_c: np.ndarray
    D_r: np.ndarray
    D_v: np.ndarray
    sample_time: float


def inner_plant(mpc: PositionMPC, q1: float | None = None, params=None):
    """The plant the position MPC controls: the vehicle with the paper's attitude PID +
    DOB closed around it, linear, discretised with the set points held (exact ZOH).

    The one wiring (:func:`~qarm_ctrl.controller.wiring.closed_loop_wiring` of
    ``paper_controller(params, mpc.gains, variant="dob", config=mpc.controller_config)``,
    the rotor lag when ``params.tau_m > 0``) without the position PID and the
    attitude-command law, whose outputs (``T_cmd, phi_d, theta_d, psi_d``) become the
    loop's inputs, as the engine's hook mode ``"position"`` makes them.

    Parameters
    ----------
    mpc : PositionMPC
        Its ``gains``, ``controller_config``, ``config.q1`` and ``config.sample_time``.
    q1 : float, optional
        Arm angle [rad] of the plant's linearisation; ``config.q1`` by default.
    params : QuadArmParams, optional
        The plant's vehicle; ``mpc.params`` by default.

    Returns
    -------
    control.StateSpace
        Discrete; inputs :data:`INNER_INPUTS` (deviations from the trim; ``psi_d``
        [rad]); outputs the 12 rigid-body states (deviations); states the plant's,
        the inner controller's (and the rotors').
    """
    import control

    from qarm_ctrl.controller.blocks import paper_controller
    from qarm_ctrl.controller.wiring import Wiring, closed_loop_wiring

    p = mpc.params if params is None else params
    q = mpc.config.q1 if q1 is None else float(q1)
    ctrl = paper_controller(p, mpc.gains, variant="dob", config=mpc.controller_config)
    w = closed_loop_wiring(ctrl, plant="linear", sensors=False, q1=q)
    drop = {"position_pid", "attitude_command", "ap_ax", "ap_ay", "ap_az"}
    blocks = [b for b in w.blocks if b.name not in drop]
    read = {u for b in blocks for u in b.inputs}
    made = {y for b in blocks for y in b.outputs}
    inputs = [u for u in INNER_INPUTS] + [u for u in w.inputs if u in read and u not in made
                                          and u not in INNER_INPUTS]
    inner = Wiring(tuple(blocks), tuple(inputs), name="position_mpc_inner").driven(INNER_INPUTS)
    unread = [y for b in inner.blocks for y in b.outputs
              if y not in {u for c in inner.blocks for u in c.inputs} and y not in STATES]
    sys = control.ss(inner.interconnect(list(STATES) + unread))   # the others held at 0
    cols = [sys.input_labels.index(u) for u in INNER_INPUTS]
    sys = sys[:len(STATES), :]
    if np.any(np.asarray(sys.D)[:, cols]):
        raise ValueError("inner_plant: the inner loop has feedthrough to the states")
    Ad, Bd = zoh(np.asarray(sys.A), np.asarray(sys.B)[:, cols], mpc.config.sample_time)
    return control.ss(Ad, Bd, np.asarray(sys.C), np.zeros((12, 4)), mpc.config.sample_time,
                      inputs=list(INNER_INPUTS), outputs=list(STATES), name="inner_d")
