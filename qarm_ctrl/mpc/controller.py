r"""The linear MPC of the whole cascade: full state in, wrench ``U1..U4`` out.

Scope (docs/mpc.md §1): the MPC replaces the **whole cascade** (position PID,
attitude-command law, attitude PID, observer): it reads the 12 rigid-body states and
returns the wrench :math:`U = (T, \tau_x, \tau_y, \tau_z)` that the mixer turns into
rotor speeds.  Its prediction model is :func:`~qarm_ctrl.mpc.model.prediction_model`
(the hover linearisation, exact ZOH at the sample time).

Each step solves, in deviations :math:`\delta x = x - x_s`, :math:`\delta u = u - u_s`
from the steady-state target :math:`(x_s, u_s)` (which puts the position and yaw on
the reference under the estimated disturbance :math:`\hat d`),

.. math::

    \min \sum_{k=0}^{N-1} (\delta x_k - \Delta r_k)^T Q (\delta x_k - \Delta r_k)
         + \delta u_k^T R\, \delta u_k + (\delta x_N - \Delta r_N)^T P (\cdot)
         + \rho \sum_{k=1}^{N} (s_k^2 + s_k)

subject to :math:`\delta x_{k+1} = A\,\delta x_k + B\,\delta u_k`, the tilt
:math:`|\phi_k|, |\theta_k| \le \phi_{max} + s_k`, :math:`s_k \ge 0`, and the rotor
speeds :math:`\omega_{min}^2 \le \omega^2(u_k) \le \omega_{max}^2` (exact in the
wrench, :meth:`~qarm_ctrl.mpc.model.PredictionModel.rotor_map`).  :math:`P` is the
DARE's solution, so without active constraints the first move is the LQR law
:math:`\delta u_0 = -K\,\delta x_0` (:class:`LTILaw`).  :math:`\Delta r_k` carries a
velocity reference (the position moving along it over the horizon).

The QP is sparse (states and inputs both decision variables), built once and handed to
OSQP once; each step updates only ``q``, ``l`` and ``u`` and warm-starts from the
previous solution.  The rotor limits are hard (on the inputs only, always feasible);
the tilt limit is soft, so the QP is always feasible.  With ``config.shortcut`` the
unconstrained solution is evaluated first in closed form (:meth:`MPC._build_unconstrained`)
and OSQP is called only when a limit would bind over the horizon (docs/mpc.md §6).
A step whose tilt slack is used is counted (``soft``); a step OSQP does not solve
(its status, or the iteration limit reached whatever the status) falls back to the LTI
law (``config.fallback = "law"``) or to OSQP's last iterate (``"iterate"``), and is
counted (``fallback``; ``cap_hits`` for the iteration limit).  The applied rotor speeds
are clipped to their limits on every step (a solved step can exceed them by about the
tolerance).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from qarm_ctrl.linear.trim import hover_trim
from qarm_ctrl.mpc._osqp import outcome, setup_osqp
from qarm_ctrl.mpc.config import MPCConfig
from qarm_ctrl.mpc.model import STATES, PredictionModel, prediction_model, zoh
from qarm_ctrl.params import ControllerGains, QuadArmParams, gains_preset

__all__ = ["MPC", "MPCStats", "LTILaw", "Estimator", "REFERENCES"]

#: What the MPC tracks: the target puts these states on the reference.
REFERENCES = ("x", "y", "z", "psi")
_IPHI, _ITHETA = STATES.index("phi"), STATES.index("theta")
_IV = [STATES.index(n) for n in ("vx", "vy", "vz")]
_IW = [STATES.index(n) for n in ("wx", "wy", "wz")]
_IP = [STATES.index(n) for n in ("x", "y", "z")]


@dataclass(frozen=True, eq=False)
class Estimator:
    r"""A discrete LTI disturbance estimator, the one the MPC runs and the analysis uses.

    :math:`\xi_{k+1} = F\xi_k + G_x\,\delta x_k + G_u\,\delta u_k`,
    :math:`\hat d_k = H\xi_k + J_x\,\delta x_k`, with :math:`\hat d` entering the
    prediction through ``E`` (:math:`x_{k+1} = Ax_k + Bu_k + E\hat d`).
    """

    F: np.ndarray
    G_x: np.ndarray
    G_u: np.ndarray
    H: np.ndarray
    J_x: np.ndarray
    E: np.ndarray

    @property
    def nstates(self) -> int:
        return self.F.shape[0]


@dataclass(frozen=True, eq=False)
class LTILaw:
    r"""The unconstrained MPC as an LTI controller (docs/mpc.md §4).

    :math:`\delta u = -K\,\delta x + M_r\,r + M_d\,\hat d` with the estimator's
    :math:`\hat d` (none for ``disturbance="none"``); as a discrete state space from
    :math:`\delta x` (``r = 0``) to :math:`\delta u`:
    :math:`\xi^+ = A_c\xi + B_c\,\delta x`, :math:`\delta u = C_c\xi + D_c\,\delta x`.
    """

    K: np.ndarray
    M_r: np.ndarray
    M_d: np.ndarray
    A_c: np.ndarray
    B_c: np.ndarray
    C_c: np.ndarray
    D_c: np.ndarray
    sample_time: float


@dataclass
class MPCStats:
    """What the MPC did over a run (counted per step).

    ``fallback`` counts the QP steps not solved (OSQP's status, or its iteration cap
    reached whatever the status); ``cap_hits`` those stopped at ``max_iter`` (all of
    them fallbacks); ``inaccurate`` those OSQP reported ``solved inaccurate`` (applied
    only below the cap).  The applied rotor speeds are clipped to their limits on every
    step.
    """

    steps: int = 0
    qp_solves: int = 0
    soft: int = 0
    fallback: int = 0
    inaccurate: int = 0
    cap_hits: int = 0
    tilt_active: int = 0
    rotor_active: int = 0
    max_slack: float = 0.0

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _dob_estimator(model: PredictionModel, gains: ControllerGains, config, bw_t: float
                   ) -> Estimator:
    """The paper's DOB on the three torques, the same Q-filter observer on the three
    translational accelerations (nominal model: the prediction model's rows)."""
    from qarm_ctrl.controller.blocks import disturbance_observer
    from qarm_ctrl.linear.transfer import q_filter

    p = model.params
    nominal = config.nominal_inertia or (p.I_x, p.I_y, p.I_z)
    blocks_r = []
    for axis, J, g in zip(("roll", "pitch", "yaw"), nominal, (gains.g_1, gains.g_2, gains.g_3),
                          strict=True):
        Q = q_filter(g, config.q_order, config.q_relative_degree)
        blocks_r.append(disturbance_observer(Q, J, axis=axis, measurement="rate"))
    blocks_t = [disturbance_observer(q_filter(bw_t), 1.0, axis=a, measurement="rate")
                for a in ("roll", "pitch", "yaw")]
    # Continuous block diag: inputs [meas, cmd] per observer -> one estimate each.
    blocks = blocks_r + blocks_t
    ns = [b.nstates for b in blocks]
    n = sum(ns)
    Ac, Bc = np.zeros((n, n)), np.zeros((n, 12))        # inputs: w(3) tau(3) v(3) a_m(3)
    Cc, Dc = np.zeros((6, n)), np.zeros((6, 12))
    i0 = 0
    for k, b in enumerate(blocks):
        i1 = i0 + ns[k]
        meas, cmd = (k, 3 + k) if k < 3 else (6 + k - 3, 9 + k - 3)
        Ac[i0:i1, i0:i1] = b.A
        Bc[i0:i1, meas], Bc[i0:i1, cmd] = b.B[:, 0], b.B[:, 1]
        Cc[k, i0:i1] = b.C[0]
        Dc[k, meas], Dc[k, cmd] = b.D[0, 0], b.D[0, 1]
        i0 = i1
    if np.any(Dc[:, [3, 4, 5, 9, 10, 11]]):
        raise ValueError("the DOB's Q must be strictly proper (relative degree >= 1)")
    Ad, Bd = zoh(Ac, Bc, model.sample_time)
    # Wire it to (dx, du): w, v from the state; tau = du[1:]; a_m = A_c,v dx + B_c,v (du +
    # [0, tau_hat]) (the model's own acceleration, with the torque estimate in it).
    Acont, Bcont = np.asarray(model.continuous.A), np.asarray(model.continuous.B)
    Sw = np.zeros((3, 12))
    Sv = np.zeros((3, 12))
    Sw[range(3), _IW] = 1.0
    Sv[range(3), _IV] = 1.0
    St = np.zeros((4, 3))
    St[1:, :] = np.eye(3)
    # tau_hat = C_tau xi + D_tau,w w  (rows 0..2 of the output)
    H_tau = Cc[:3]
    Jx_tau = Dc[:3, :3] @ Sw
    Jx_v = Dc[3:, 6:9] @ Sv
    H = np.vstack([Cc[3:], H_tau])                      # d = [dv_hat (3); tau_hat (3)]
    J_x = np.vstack([Jx_v, Jx_tau])
    # xi+ = Ad xi + Bd [w; tau; v; a_m]
    Acv, Bcv = Acont[_IV], Bcont[_IV]
    B_w, B_tau, B_v, B_a = Bd[:, 0:3], Bd[:, 3:6], Bd[:, 6:9], Bd[:, 9:12]
    F = Ad + B_a @ Bcv @ St @ H_tau
    G_x = B_w @ Sw + B_v @ Sv + B_a @ (Acv + Bcv @ St @ Jx_tau)
    G_u = B_tau @ St.T + B_a @ Bcv
    E = np.hstack([model.E_acc[:, :3], model.E_tau])
    return Estimator(F, G_x, G_u, H, J_x, E)


def _augmented_estimator(model: PredictionModel, cfg: MPCConfig) -> Estimator:
    """Steady-state Kalman filter on the model augmented by six constant accelerations;
    full-state measurement (docs/mpc.md §5)."""
    A, B, E = model.A, model.B, model.E_acc
    nx, nd = A.shape[0], E.shape[1]
    Aa = np.block([[A, E], [np.zeros((nd, nx)), np.eye(nd)]])
    Ba = np.vstack([B, np.zeros((nd, B.shape[1]))])
    Ca = np.hstack([np.eye(nx), np.zeros((nx, nd))])
    W = np.diag([cfg.kalman_process] * nx + [cfg.kalman_disturbance_value] * nd)
    V = cfg.kalman_measurement * np.eye(nx)
    Pk = sla.solve_discrete_are(Aa.T, Ca.T, W, V)
    L = Pk @ Ca.T @ np.linalg.inv(Ca @ Pk @ Ca.T + V)    # filter gain (x_k|k)
    Sd = np.hstack([np.zeros((nd, nx)), np.eye(nd)])
    ImLC = np.eye(nx + nd) - L @ Ca
    return Estimator(F=Aa @ ImLC, G_x=Aa @ L, G_u=Ba, H=Sd @ ImLC, J_x=Sd @ L, E=E)


class MPC:
    """The linear MPC (module docstring); one object per run (it holds the observer and
    the warm start).

    Parameters
    ----------
    config : MPCConfig, optional
    params : QuadArmParams, optional
    gains : ControllerGains or preset name, optional
        Only the ``"dob"`` variant reads them (the observer bandwidths ``g_1..g_3``);
        ``"paper-hover"`` by default.
    controller_config : ControllerConfig, optional
        The observer's structure for ``"dob"`` (Q order, nominal inertias).
    osqp_settings : dict, optional
        Further OSQP settings passed to its ``setup`` (e.g. ``check_termination``,
        ``adaptive_rho_interval``, ``scaling``), over those the config sets; for
        measuring the solver's options (``benchmarks/bench_mpc.py --constrained``).

    Examples
    --------
    >>> mpc = MPC(MPCConfig(horizon=10))
    >>> u = mpc.step(np.zeros(12), position=(0.0, 0.0, 0.0))
    >>> bool(np.allclose(u, mpc.model.u_trim, atol=1e-6))     # at the target: the trim
    True
    """

    def __init__(self, config: MPCConfig | None = None, params: QuadArmParams | None = None,
                 *, gains: ControllerGains | str | None = None, controller_config=None,
                 osqp_settings: dict | None = None):
        from qarm_ctrl.controller.config import ControllerConfig

        cfg = config or MPCConfig()
        self.config = cfg
        self.params = params = params or QuadArmParams()
        self.model = model = prediction_model(params, q1=cfg.q1, sample_time=cfg.sample_time)
        A, B = model.A, model.B
        nx, nu, N = model.nx, model.nu, cfg.horizon
        self.x_trim = np.asarray(hover_trim(params, q1=cfg.q1).states[:nx], dtype=float)
        Q, R = cfg.Q_matrix, cfg.R_matrix
        try:
            P = sla.solve_discrete_are(A, B, Q, R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ValueError(f"MPCConfig.Q: the terminal weight (DARE) has no stabilising "
                             f"solution with this Q (undetectable mode?): {exc}") from None
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        if np.max(np.abs(np.linalg.eigvals(A - B @ K))) >= 1.0:
            raise ValueError("MPCConfig.Q: the LQR closed loop is not stable with this Q "
                             "(a mode of the model is not penalised)")
        self.P, self.K = P, K
        self._build_unconstrained(A, B, Q, P, K, N, cfg.sample_time)

        # Rotor-speed polytope in the wrench: w2 = s0 + M u (exact).
        M, s0 = model.rotor_map()
        wmin, wmax = model.rotor_limits(cfg.omega_min, cfg.omega_max)
        # Rows in squared speeds relative to omega_max^2 (values O(1), as the other rows:
        # OSQP's own scaling does not undo the 1e4 of 1/k_T and needs ~10x the iterations).
        self._rs = 1.0 / wmax**2
        self._M, self._s0 = M, s0
        self._w2 = (wmin**2, wmax**2)
        self.omega_limits = (float(wmin), float(wmax))

        # Disturbance estimator and the steady-state target map.
        if cfg.disturbance == "none":
            self.estimator = None
            E = np.zeros((nx, 0))
        elif cfg.disturbance == "augmented":
            self.estimator = _augmented_estimator(model, cfg)
            E = self.estimator.E
        else:
            g = gains_preset(gains) if isinstance(gains, str) else (
                gains or gains_preset("paper-hover"))
            self.estimator = _dob_estimator(model, g, controller_config or ControllerConfig(),
                                            cfg.dob_translation_bandwidth)
            E = self.estimator.E
        self._E = E
        Hs = np.zeros((len(REFERENCES), nx))
        Hs[range(len(REFERENCES)), [STATES.index(n) for n in REFERENCES]] = 1.0
        S = np.block([[A - np.eye(nx), B], [Hs, np.zeros((len(REFERENCES), nu))]])
        Sinv = np.linalg.inv(S)                       # square: 12 + 4 equations / unknowns
        self._T_r = Sinv[:, nx:]                      # r -> (x_s, u_s)
        self._T_d = -Sinv[:, :nx] @ E                 # d -> (x_s, u_s)
        self._Hs = Hs

        # The sparse QP: z = [dx_0..dx_N, du_0..du_{N-1}, s_1..s_N].
        nX, nU = nx * (N + 1), nu * N
        self._iu0 = nX
        self._is0 = nX + nU
        nz = nX + nU + N
        rho = cfg.slack_weight
        Pqp = sp.block_diag([sp.kron(sp.eye(N), 2 * Q), 2 * P, sp.kron(sp.eye(N), 2 * R),
                             2 * rho * sp.eye(N)], format="csc")
        Ax = sp.kron(sp.eye(N + 1), -sp.eye(nx)) + sp.kron(sp.eye(N + 1, k=-1), A)
        Bu = sp.kron(sp.vstack([sp.csc_matrix((1, N)), sp.eye(N)]), B)
        Aeq = sp.hstack([Ax, Bu, sp.csc_matrix((nX, N))])
        rows = []
        sel = sp.lil_matrix((4 * N, nz))
        for k in range(1, N + 1):
            r0 = 4 * (k - 1)
            for j, i in enumerate((_IPHI, _ITHETA)):
                sel[r0 + 2 * j, nx * k + i] = 1.0          # angle + s >= -tilt_max
                sel[r0 + 2 * j, self._is0 + k - 1] = 1.0
                sel[r0 + 2 * j + 1, nx * k + i] = 1.0      # angle - s <= tilt_max
                sel[r0 + 2 * j + 1, self._is0 + k - 1] = -1.0
        rows.append(sel.tocsc())
        if cfg.rotor_constraints:
            rows.append(sp.hstack([sp.csc_matrix((nu * N, nX)), sp.kron(sp.eye(N), self._rs * M),
                                   sp.csc_matrix((nu * N, N))]))
        rows.append(sp.hstack([sp.csc_matrix((N, nX + nU)), sp.eye(N)]))
        Aqp = sp.vstack([Aeq] + rows, format="csc")
        self._n_eq = nX
        self._n_tilt = 4 * N
        self._n_rot = nu * N if cfg.rotor_constraints else 0
        self._l = np.zeros(Aqp.shape[0])
        self._u = np.zeros(Aqp.shape[0])
        self._l[nX + 4 * N + self._n_rot:] = 0.0
        self._u[nX + 4 * N + self._n_rot:] = np.inf
        self._q = np.zeros(nz)
        self._q[self._is0:] = rho
        self._Pqp, self._Aqp = Pqp, Aqp
        self._set_bounds(np.zeros(nx), np.zeros(nx), np.zeros(nu))
        self._solver, self._max_iter = setup_osqp(Pqp, self._q, Aqp, self._l, self._u, cfg,
                                                  osqp_settings)
        self.reset()

    def _build_unconstrained(self, A, B, Q, P, K, N, Ts) -> None:
        r"""The unconstrained QP's whole solution as a linear map of ``z = (dx0, v)``.

        With the terminal weight ``P`` of the DARE the value function of the tracking
        problem is :math:`x^T P x + 2 s_k^T x + c_k` at every stage, with
        :math:`s_N = -P r_N`, :math:`s_k = -Q r_k + (A - BK)^T s_{k+1}` and the moves
        :math:`u_k = -K x_k - (R + B^T P B)^{-1} B^T s_{k+1}`; ``r_k`` (the velocity
        reference's drift of the position) is linear in ``v``.  Stacked, the predicted
        angles and inputs are ``T z``: checking them against the limits is a few
        small products, and when none binds this *is* the QP's solution.
        """
        nx, nu = B.shape
        G = np.linalg.inv(self.config.R_matrix + B.T @ P @ B)
        Lr = []
        for k in range(N + 1):
            L = np.zeros((nx, 3))
            L[_IP, :] = np.eye(3) * (k * Ts)
            L[_IV, :] = np.eye(3)
            Lr.append(L)
        S = [None] * (N + 1)
        S[N] = -P @ Lr[N]
        Acl_T = (A - B @ K).T
        for k in range(N - 1, 0, -1):
            S[k] = -Q @ Lr[k] + Acl_T @ S[k + 1]
        X = np.hstack([np.eye(nx), np.zeros((nx, 3))])        # x_k as a map of z
        Us, angs = [], []
        for k in range(N):
            Uk = -K @ X + np.hstack([np.zeros((nu, nx)), -G @ B.T @ S[k + 1]])
            Us.append(Uk)
            X = A @ X + B @ Uk
            angs.append(X[[_IPHI, _ITHETA]])
        self._Tu = np.vstack(Us)                               # (nu N, nx + 3)
        self._Tang = np.vstack(angs)                           # (2 N, nx + 3)

    def _unconstrained(self, dx0, v, x_s, u_s):
        """The unconstrained solution's first move, or None if a limit would bind."""
        z = np.concatenate([dx0, v])
        cfg = self.config
        ang = self._Tang @ z + np.tile((x_s + self.x_trim)[[_IPHI, _ITHETA]], cfg.horizon)
        if np.max(np.abs(ang)) >= cfg.tilt_max * (1 - 1e-6):
            return None
        U = self._Tu @ z
        if self._n_rot:
            nu = self.model.nu
            w2 = (self._s0 + self._M @ u_s)[None, :] + U.reshape(-1, nu) @ self._M.T
            lo, hi = self._w2
            if np.min(w2) <= lo + 1e-6 * hi or np.max(w2) >= hi * (1 - 1e-6):
                return None
        return U[:self.model.nu]

    # -- state ---------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the observer state, the warm start and the statistics."""
        self.stats = MPCStats()
        self.solve_times: list[float] = []
        self.solve_cpu_times: list[float] = []
        #: Per OSQP call: (step index, iterations, OSQP's solve time, polish time,
        #: update time [s], status); what the solve-time benchmark splits (docs/mpc.md §6).
        self.qp_log: list[tuple] = []
        self._xi = None if self.estimator is None else np.zeros(self.estimator.nstates)
        self._first = True
        self.last_info: dict = {}
        # Cold start: the same run gives the same iterations (reproducible timings).
        self._solver.warm_start(x=np.zeros(self._Aqp.shape[1]), y=np.zeros(self._Aqp.shape[0]))

    # -- the law -----------------------------------------------------------------------
    def targets(self, r_dev: np.ndarray, d_hat: np.ndarray | None) -> tuple[np.ndarray,
                                                                           np.ndarray]:
        """``(x_s, u_s)``: the model's steady state with ``x, y, z, psi`` at ``r_dev``
        (deviations from the trim) under the disturbance ``d_hat``.

        Parameters
        ----------
        r_dev : ndarray, shape (4,)
            Reference of ``x, y, z, psi`` less the trim's [m, rad].
        d_hat : ndarray or None
            The estimator's disturbance (its ``E`` channels); None: no disturbance.
        """
        t = self._T_r @ r_dev
        if d_hat is not None and d_hat.size:
            t = t + self._T_d @ d_hat
        nx = self.model.nx
        return t[:nx], t[nx:]

    def _set_bounds(self, dx0: np.ndarray, x_s: np.ndarray, u_s: np.ndarray) -> None:
        nx, N, tmax = self.model.nx, self.config.horizon, self.config.tilt_max
        l, u = self._l, self._u
        l[:nx] = u[:nx] = -dx0
        l[nx:self._n_eq] = u[nx:self._n_eq] = 0.0
        i = self._n_eq
        for j, ia in enumerate((_IPHI, _ITHETA)):
            lo, hi = -tmax - x_s[ia] - self.x_trim[ia], tmax - x_s[ia] - self.x_trim[ia]
            l[i + 2 * j:i + 4 * N:4], u[i + 2 * j:i + 4 * N:4] = lo, np.inf
            l[i + 2 * j + 1:i + 4 * N:4], u[i + 2 * j + 1:i + 4 * N:4] = -np.inf, hi
        i += self._n_tilt
        if self._n_rot:
            base = self._s0 + self._M @ u_s
            l[i:i + self._n_rot] = np.tile(self._rs * (self._w2[0] - base), N)
            u[i:i + self._n_rot] = np.tile(self._rs * (self._w2[1] - base), N)

    def disturbance_estimate(self, dx: np.ndarray) -> np.ndarray | None:
        """The estimator's :math:`\\hat d_k` for the measured deviation ``dx``.

        Parameters
        ----------
        dx : ndarray, shape (12,)
            Measured state less the trim.
        """
        if self.estimator is None:
            return None
        return self.estimator.H @ self._xi + self.estimator.J_x @ dx

    def step(self, x, position, psi: float = 0.0, velocity=None) -> np.ndarray:
        """One sample: the wrench ``U = (T, tau_x, tau_y, tau_z)`` [N, N m] to hold.

        Parameters
        ----------
        x : array_like, shape (12,)
            Measured state, :data:`~qarm_ctrl.mpc.model.STATES` [m, rad, m/s, rad/s].
        position : 3 floats
            Position reference [m].
        psi : float
            Yaw reference [rad].
        velocity : 3 floats, optional
            Velocity reference [m/s]; the predicted position reference moves along it
            over the horizon.
        """
        t0, c0 = time.perf_counter(), time.thread_time()
        cfg, nx = self.config, self.model.nx
        x = np.asarray(x, dtype=float)
        if x.shape != (nx,) or not np.all(np.isfinite(x)):
            raise ValueError(f"MPC.step: x must be {nx} finite states {STATES}, got "
                             f"shape {x.shape}")
        dx = x - self.x_trim
        r = np.array([*position, psi], dtype=float) - self._Hs @ self.x_trim
        if self.estimator is not None and self._first:
            if cfg.disturbance == "augmented":   # start the filter at the measurement
                self._xi[:nx] = dx
        d_hat = self.disturbance_estimate(dx)
        x_s, u_s = self.targets(r, d_hat)
        dx0 = dx - x_s
        v = np.zeros(3) if velocity is None else np.asarray(velocity, dtype=float)
        st = self.stats
        st.steps += 1
        du = self._unconstrained(dx0, v, x_s, u_s) if cfg.shortcut else None
        if du is not None:       # no limit binds: the QP's solution in closed form
            status, slack, iters = "unconstrained", 0.0, 0
            solved = True
        else:
            st.qp_solves += 1
            du, status, slack, iters, solved = self._solve_qp(dx0, v, x_s, u_s)
        u_dev = u_s + du
        if self._n_rot:
            w2 = self._s0 + self._M @ u_dev
            lo, hi = self._w2
            if np.any(w2 <= lo * (1 + 1e-6) + 1e-9) or np.any(w2 >= hi * (1 - 1e-6)):
                st.rotor_active += 1
            if np.any(w2 < lo) or np.any(w2 > hi):   # never beyond the hard limits
                u_dev = np.linalg.solve(self._M, np.clip(w2, lo, hi) - self._s0)
        if self.estimator is not None:
            est = self.estimator
            self._xi = est.F @ self._xi + est.G_x @ dx + est.G_u @ u_dev
        self._first = False
        self.last_info = {"status": str(status), "iterations": iters, "slack": slack,
                          "d_hat": d_hat, "x_s": x_s, "u_s": u_s}
        self.solve_times.append(time.perf_counter() - t0)
        self.solve_cpu_times.append(time.thread_time() - c0)
        return self.model.u_trim + u_dev

    def _solve_qp(self, dx0, v, x_s, u_s):
        """OSQP on the sparse QP: ``(du, status, slack, iterations, solved)``."""
        cfg, nx, nu, N = self.config, self.model.nx, self.model.nu, self.config.horizon
        self._set_bounds(dx0, x_s, u_s)
        q = self._q
        q[:self._iu0] = 0.0
        if np.any(v != 0.0):
            Q2, P2 = 2 * cfg.Q_matrix, 2 * self.P
            for k in range(N + 1):
                dr = np.zeros(nx)
                dr[_IP] = v * k * cfg.sample_time
                dr[_IV] = v
                q[nx * k:nx * (k + 1)] = -(P2 if k == N else Q2) @ dr
        self._solver.update(q=q, l=self._l, u=self._u)
        res = self._solver.solve(raise_error=False)
        st = self.stats
        status = res.info.status_val
        self.qp_log.append((st.steps - 1, int(res.info.iter), float(res.info.solve_time),
                            float(res.info.polish_time), float(res.info.update_time),
                            int(status)))
        solved, inaccurate, cap_hit = outcome(res, self._max_iter)
        st.inaccurate += inaccurate
        st.cap_hits += cap_hit
        iters = int(res.info.iter)
        if solved:
            du = res.x[self._iu0:self._iu0 + nu]
            slack = float(np.max(res.x[self._is0:], initial=0.0))
            if slack > 1e-6 * cfg.tilt_max:
                st.soft += 1
                st.max_slack = max(st.max_slack, slack)
            ang = res.x[nx:nx * (N + 1)].reshape(N, nx)[:, [_IPHI, _ITHETA]]
            ang = ang + (x_s + self.x_trim)[[_IPHI, _ITHETA]]
            if np.max(np.abs(ang)) >= cfg.tilt_max * (1 - 1e-4):
                st.tilt_active += 1
        else:          # fallback (counted; a cap hit whatever the status), clipped by step()
            st.fallback += 1
            slack = float("nan")
            x_it = res.x
            if (cfg.fallback == "iterate" and x_it is not None
                    and np.all(np.isfinite(x_it[self._iu0:self._iu0 + nu]))):
                du = x_it[self._iu0:self._iu0 + nu]     # OSQP's last ADMM iterate
            else:
                du = -self.K @ dx0                      # the LTI law
        return du, status, slack, iters, solved

    # -- one definition, two uses ------------------------------------------------------
    def lti_law(self) -> LTILaw:
        """The unconstrained MPC as an LTI controller (:class:`LTILaw`)."""
        nx, K = self.model.nx, self.K
        Tx_r, Tu_r = self._T_r[:nx], self._T_r[nx:]
        M_r = Tu_r + K @ Tx_r
        Ts = self.config.sample_time
        if self.estimator is None:
            return LTILaw(K, M_r, np.zeros((4, 0)), np.zeros((0, 0)), np.zeros((0, nx)),
                          np.zeros((4, 0)), -K, Ts)
        Tx_d, Tu_d = self._T_d[:nx], self._T_d[nx:]
        M_d = Tu_d + K @ Tx_d
        est = self.estimator
        C_c = M_d @ est.H
        D_c = M_d @ est.J_x - K
        A_c = est.F + est.G_u @ C_c
        B_c = est.G_x + est.G_u @ D_c
        return LTILaw(K, M_r, M_d, A_c, B_c, C_c, D_c, Ts)

    def qp_matrices(self):
        """``(P, q, A, l, u)`` of the QP as last set (for tests and inspection)."""
        return self._Pqp, self._q.copy(), self._Aqp, self._l.copy(), self._u.copy()
