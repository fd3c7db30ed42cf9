r"""The MPC's settings: horizon, weights, constraints, disturbance model, solver.

A light module (NumPy only) so that a :class:`~qarm_ctrl.design.Design` can carry an
``[mpc]`` table (:attr:`Design.mpc`; :meth:`MPCConfig.from_dict`,
:meth:`MPCConfig.to_dict`, :meth:`MPCConfig.describe`) without loading OSQP.
See docs/mpc.md §3.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

import numpy as np

__all__ = ["MPCConfig", "DISTURBANCE_MODELS", "SCOPES", "KALMAN_DISTURBANCE", "DEFAULT_Q",
           "DEFAULT_R"]

#: What the MPC replaces (docs/mpc.md §1): ``"full"``, the whole cascade (the wrench out,
#: :class:`~qarm_ctrl.mpc.MPC`), or ``"position"``, the position loop only (thrust and
#: attitude set points out, the paper's attitude PID + DOB inside,
#: :class:`~qarm_ctrl.mpc.PositionMPC`).
SCOPES = ("full", "position")

#: The augmented filter's disturbance intensity when ``kalman_disturbance`` is not given,
#: per scope: the position scope's filter must be slower (at 1e-4 it reads the
#: unmodelled attitude loop's lag as a disturbance and the nonlinear runs diverge; at
#: 1e-7 the linear loop with the arm hanging has a mode at z = -1.00015, a 50 Hz
#: oscillation growing e-fold in 67 s; docs/mpc.md §1).
KALMAN_DISTURBANCE = {"full": 1e-4, "position": 1e-8}

#: The disturbance models (docs/mpc.md §5): ``"none"`` (plain MPC), ``"augmented"``
#: (constant accelerations estimated by a Kalman filter on the augmented model, the
#: classical offset-free MPC), ``"dob"`` (the paper's disturbance observer's torque
#: estimate, with the same Q-filter observer on the translational channels).
DISTURBANCE_MODELS = ("none", "augmented", "dob")

#: Default state weights, per state of :data:`qarm_ctrl.mpc.model.STATES`:
#: x, y, z [1/m^2]; phi, theta, psi [1/rad^2]; vx, vy, vz [s^2/m^2]; wx, wy, wz [s^2/rad^2].
DEFAULT_Q = (40.0, 40.0, 40.0, 4.0, 4.0, 10.0, 10.0, 10.0, 10.0, 0.2, 0.2, 0.5)
#: Default input weights: T [1/N^2]; tau_x, tau_y, tau_z [1/(N m)^2].
DEFAULT_R = (0.5, 50.0, 50.0, 50.0)


def _weight(value, n: int, key: str, *, definite: bool) -> np.ndarray:
    """A weight given as ``n`` diagonal entries or an ``n x n`` matrix, checked."""
    try:
        W = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"MPCConfig.{key}: must be {n} numbers (diagonal) or an {n}x{n} "
                         "matrix") from None
    if W.shape == (n,):
        W = np.diag(W)
    if W.shape != (n, n) or not np.all(np.isfinite(W)):
        raise ValueError(f"MPCConfig.{key}: must be {n} finite numbers (diagonal) or a finite "
                         f"{n}x{n} matrix, got shape {np.shape(value)}")
    if not np.allclose(W, W.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(W).max())):
        raise ValueError(f"MPCConfig.{key}: must be symmetric")
    lam = np.linalg.eigvalsh(W)
    tol = 1e-12 * max(1.0, np.abs(lam).max())
    if definite and lam.min() <= tol:
        raise ValueError(f"MPCConfig.{key}: must be positive definite (smallest eigenvalue "
                         f"{lam.min():.3g})")
    if not definite and lam.min() < -tol:
        raise ValueError(f"MPCConfig.{key}: must be positive semidefinite (smallest "
                         f"eigenvalue {lam.min():.3g})")
    return W


def _positive(value, key: str, *, allow_inf: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"MPCConfig.{key} = {value!r}: must be a number > 0") from None
    if not (v > 0 and (math.isfinite(v) or (allow_inf and v == math.inf))):
        raise ValueError(f"MPCConfig.{key} = {value!r}: must be " +
                         ("> 0 (inf: no limit)" if allow_inf else "finite and > 0"))
    return v


#: Unit and meaning of each key of the ``[mpc]`` table (the design file's comments).
_DOC = {
    "scope": ("-", "full (the whole cascade) | position (position loop; attitude PID + DOB "
                   "inside)"),
    "horizon": ("samples", "prediction horizon N, integer >= 1"),
    "sample_time": ("s", "controller sample time (100 Hz: 0.01)"),
    "Q": ("-", "state weight: 12 diagonal entries (x y z, phi theta psi, v, rates) or 12x12"),
    "R": ("-", "input weight: 4 diagonal entries (T, tau_x, tau_y, tau_z) or 4x4, PD"),
    "tilt_max": ("rad", "limit on |phi|, |theta| over the horizon (soft), in (0, pi/2)"),
    "omega_min": ("rad/s", "rotor-speed lower limit of the constraint (absent: params')"),
    "omega_max": ("rad/s", "rotor-speed upper limit of the constraint (absent: params')"),
    "rotor_constraints": ("-", "constrain the rotor speeds (hard, on the inputs)"),
    "slack_weight": ("-", "rho of the tilt slack: cost rho (s^2 + s) per step"),
    "disturbance": ("-", "none | augmented (offset-free, Kalman) | dob (the DOB's estimate)"),
    "kalman_process": ("-", "augmented filter: state process variance per sample"),
    "kalman_disturbance": ("-", "augmented filter: disturbance random-walk variance "
                                "(absent: 1e-4, position scope 1e-8)"),
    "kalman_measurement": ("-", "augmented filter: measurement variance"),
    "dob_translation_bandwidth": ("rad/s", "'dob' variant: translational Q-filter corner"),
    "q1": ("rad", "arm angle of the prediction model's linearisation"),
    "eps_abs": ("-", "OSQP absolute tolerance"),
    "eps_rel": ("-", "OSQP relative tolerance"),
    "max_iter": ("-", "OSQP iteration limit per step (reaching it without 'solved': a "
                      "counted fallback)"),
    "fallback": ("-", "a fallback step applies: law (the LTI law) | iterate (OSQP's last "
                      "iterate); applied rotor speeds always clipped"),
    "polish": ("-", "OSQP solution polishing"),
    "shortcut": ("-", "closed-form step when no limit binds (exact; OSQP otherwise)"),
}


@dataclass(frozen=True)
class MPCConfig:
    r"""Settings of the linear MPC (docs/mpc.md §3).

    Attributes
    ----------
    scope : {"full", "position"}
        What the MPC replaces (:data:`SCOPES`): the whole cascade (default) or the
        position loop only.  In the position scope the weights are ``Q``'s entries of
        ``x, y, z, vx, vy, vz`` (the others unused) and ``R``'s first three, read as
        the weights of the thrust [1/N^2] and of the roll and pitch set points
        [1/rad^2]; ``disturbance = "dob"`` is refused there (the DOB runs inside).
    horizon : int
        Prediction horizon :math:`N` [samples], >= 1.
    sample_time : float
        Controller sample time [s], > 0 (100 Hz by default).
    Q : 12 numbers or 12x12
        State weight (positive semidefinite), states of
        :data:`~qarm_ctrl.mpc.model.STATES`; :data:`DEFAULT_Q` by default.
    R : 4 numbers or 4x4
        Input weight (positive definite) on the wrench ``T, tau_x, tau_y, tau_z``;
        :data:`DEFAULT_R` by default.  The terminal weight is the DARE's solution
        (not a setting): the unconstrained MPC is then the infinite-horizon LQR.
    tilt_max : float
        Limit on :math:`|\phi|` and :math:`|\theta|` [rad] over the horizon, in
        ``(0, pi/2)``; softened by a slack (``slack_weight``).
    omega_min, omega_max : float, optional
        Rotor-speed limits [rad/s] of the constraint (hard, on the inputs); the
        vehicle's ``params.omega_min`` / ``omega_max`` when ``None``.  They must admit
        the hover trim.  ``rotor_constraints=False`` drops them.
    rotor_constraints : bool
    slack_weight : float
        :math:`\rho` > 0 of the tilt slack :math:`s \ge 0`: the cost adds
        :math:`\rho\,(s^2 + s)` per step (the linear term makes the penalty exact
        for small violations).
    disturbance : {"none", "augmented", "dob"}
        See :data:`DISTURBANCE_MODELS`.
    kalman_process, kalman_disturbance, kalman_measurement : float
        Noise intensities of the ``"augmented"`` observer's steady-state Kalman
        filter: state process, disturbance random walk and measurement variances
        (per sample); only their ratios matter.  ``kalman_disturbance = None`` (the
        default) is the scope's value, :data:`KALMAN_DISTURBANCE`
        (:attr:`kalman_disturbance_value`).
    dob_translation_bandwidth : float
        Corner [rad/s] of the ``"dob"`` variant's translational observer filter
        (first order, as the paper's ``Q``); the rotational channels use the
        design's ``g_1, g_2, g_3``.
    q1 : float
        Arm angle [rad] of the linearisation.
    eps_abs, eps_rel : float
        OSQP tolerances.
    max_iter : int
        OSQP iteration limit per step; a step stopped there is a fallback (counted in
        ``fallback`` and ``cap_hits``) unless OSQP reports "solved" ("solved
        inaccurate" at the cap is a fallback).
    fallback : {"law", "iterate"}
        What a fallback step applies, in both scopes: the unconstrained LTI law
        (default), or OSQP's last ADMM iterate, which respects the limits approximately
        where the law ignores them (docs/mpc.md §6).  The applied rotor speeds (the
        position scope: thrust and set points) are clipped to their limits on every
        step.
    polish : bool
        OSQP's solution polishing (one more factorisation per step: the active set's
        exact solution; needed for the LTI-law match to 1e-6 on the lightly weighted
        yaw, docs/mpc.md §6).
    shortcut : bool
        First evaluate the unconstrained solution in closed form (the DARE's ``K`` and
        the velocity reference's feed-forward, precomputed) and call OSQP only if a
        limit would bind over the horizon: exact, and ~20x cheaper on the steps where
        no limit binds (docs/mpc.md §6).  ``False``: OSQP at every step.

    Examples
    --------
    >>> MPCConfig(horizon=0)
    Traceback (most recent call last):
    ...
    ValueError: MPCConfig.horizon = 0: must be an integer >= 1 [samples]
    >>> MPCConfig.from_dict({"horizon": 30, "disturbance": "augmented"}).horizon
    30
    """

    scope: str = "full"
    horizon: int = 20
    sample_time: float = 0.01
    Q: tuple = field(default=DEFAULT_Q)
    R: tuple = field(default=DEFAULT_R)
    tilt_max: float = math.radians(30.0)
    omega_min: float | None = None
    omega_max: float | None = None
    rotor_constraints: bool = True
    slack_weight: float = 1e5
    disturbance: str = "none"
    kalman_process: float = 1e-8
    kalman_disturbance: float | None = None
    kalman_measurement: float = 1e-6
    dob_translation_bandwidth: float = 3.0
    q1: float = -math.pi / 2
    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    max_iter: int = 4000
    fallback: str = "law"
    polish: bool = True
    shortcut: bool = True

    def __post_init__(self) -> None:
        if self.scope not in SCOPES:
            raise ValueError(f"MPCConfig.scope = {self.scope!r}: must be one of "
                             f"{', '.join(map(repr, SCOPES))} (the whole cascade or the "
                             "position loop)")
        N = self.horizon
        if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
            raise ValueError(f"MPCConfig.horizon = {N!r}: must be an integer >= 1 [samples]")
        _positive(self.sample_time, "sample_time")
        object.__setattr__(self, "Q", tuple(map(tuple, _weight(self.Q, 12, "Q",
                                                                definite=False))))
        object.__setattr__(self, "R", tuple(map(tuple, _weight(self.R, 4, "R",
                                                                definite=True))))
        t = self.tilt_max
        if not (isinstance(t, (int, float)) and 0 < t < math.pi / 2):
            raise ValueError(f"MPCConfig.tilt_max = {t!r}: must be in (0, pi/2) [rad] (0 or "
                             "less excludes the level hover)")
        for key in ("omega_min", "omega_max"):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v)
                                      and v >= 0):
                raise ValueError(f"MPCConfig.{key} = {v!r}: must be None (the vehicle's) or "
                                 "a finite speed >= 0 [rad/s]")
        if (self.omega_min is not None and self.omega_max is not None
                and self.omega_min >= self.omega_max):
            raise ValueError(f"MPCConfig.omega_min = {self.omega_min!r}: must be < "
                             f"omega_max = {self.omega_max!r}")
        _positive(self.slack_weight, "slack_weight")
        if self.disturbance not in DISTURBANCE_MODELS:
            raise ValueError(f"MPCConfig.disturbance = {self.disturbance!r}: must be one of "
                             f"{', '.join(map(repr, DISTURBANCE_MODELS))}")
        if self.scope == "position" and self.disturbance == "dob":
            raise ValueError("MPCConfig.disturbance = 'dob': not with scope = 'position' "
                             "(the paper's DOB already runs inside); use 'none' or "
                             "'augmented'")
        for key in ("kalman_process", "kalman_disturbance", "kalman_measurement",
                    "dob_translation_bandwidth", "eps_abs", "eps_rel"):
            if key != "kalman_disturbance" or self.kalman_disturbance is not None:
                _positive(getattr(self, key), key)
        if not math.isfinite(self.q1):
            raise ValueError(f"MPCConfig.q1 = {self.q1!r}: must be finite [rad]")
        for key in ("polish", "shortcut", "rotor_constraints"):
            if not isinstance(getattr(self, key), bool):
                raise ValueError(f"MPCConfig.{key} = {getattr(self, key)!r}: must be true or "
                                 "false")
        if self.fallback not in ("law", "iterate"):
            raise ValueError(f"MPCConfig.fallback = {self.fallback!r}: must be 'law' (the "
                             "LTI law) or 'iterate' (OSQP's last iterate)")
        it = self.max_iter
        if isinstance(it, bool) or not isinstance(it, (int, np.integer)) or it < 1:
            raise ValueError(f"MPCConfig.max_iter = {it!r}: must be an integer >= 1")

    @property
    def kalman_disturbance_value(self) -> float:
        """``kalman_disturbance``, or the scope's default (:data:`KALMAN_DISTURBANCE`)."""
        return (KALMAN_DISTURBANCE[self.scope] if self.kalman_disturbance is None
                else float(self.kalman_disturbance))

    @property
    def Q_matrix(self) -> np.ndarray:
        return np.array(self.Q)

    @property
    def R_matrix(self) -> np.ndarray:
        return np.array(self.R)

    def replace(self, **changes) -> MPCConfig:
        """A copy with ``changes`` (validated).

        Parameters
        ----------
        **changes
            Attributes to change; an unknown one is a ``ValueError`` listing the allowed.
        """
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        unknown = set(changes) - set(d)
        if unknown:
            raise ValueError(f"MPCConfig: unknown key(s) {', '.join(sorted(unknown))}; "
                             f"allowed: {', '.join(d)}")
        d.update(changes)
        return MPCConfig(**d)

    @classmethod
    def from_dict(cls, data: dict) -> MPCConfig:
        """From an ``[mpc]`` table (keys as the attributes; weights as lists).

        Parameters
        ----------
        data : dict
            The table; absent keys keep the defaults.
        """
        if not isinstance(data, dict):
            raise ValueError(f"[mpc]: must be a table, got {type(data).__name__}")
        return cls().replace(**data)

    def to_dict(self) -> dict:
        """A TOML-ready table: diagonal weights as lists of 12 / 4, else nested lists;
        ``None`` limits and intensity left out."""
        d = asdict(self)
        for key in ("Q", "R"):
            W = np.array(d[key])
            d[key] = (np.diag(W).tolist() if np.count_nonzero(W - np.diag(np.diag(W))) == 0
                      else W.tolist())
        return {k: v for k, v in d.items() if v is not None}

    @staticmethod
    def describe(key: str) -> tuple[str, str]:
        """``(unit, meaning)`` of a key of the ``[mpc]`` table.

        Parameters
        ----------
        key : str
            An attribute of :class:`MPCConfig`.
        """
        return _DOC[key]
