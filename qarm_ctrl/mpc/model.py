r"""The MPC's prediction model: the hover linearisation discretised at the sample time.

:func:`prediction_model` takes the locked-joint hover linearisation
(:func:`~qarm_ctrl.linear.linearize.linearize_hover`), keeps its 12 rigid-body states
and its four wrench inputs ``T, tau_x, tau_y, tau_z`` (deviations from the trim) and
discretises it with an exact zero-order hold at the controller's sample time, together
with two disturbance channels:

* ``E_acc``: six constant generalised accelerations on the rows ``vx, vy, vz, wx, wy,
  wz`` (the classical offset-free disturbance model; every constant force or torque on
  the rigid body lies in its span);
* ``E_tau``: the three torque columns of ``B`` (what the disturbance observer
  estimates).

It also holds the rotor-speed constraint as a linear map of the wrench: with
:math:`U = A_\omega\,\omega^2` (:func:`~qarm_ctrl.controller.mixer.allocation_matrix`)
the squared speeds are :math:`\omega^2 = A_\omega^{-1}(U_0 + \delta U)`, so
:math:`\omega_{min} \le \omega \le \omega_{max}` is exactly the polytope
:math:`\omega_{min}^2 \le A_\omega^{-1}(U_0 + \delta U) \le \omega_{max}^2` (linear in
the wrench, no approximation).  See docs/mpc.md §2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from scipy.linalg import expm

from qarm_ctrl.controller.mixer import allocation_matrix
from qarm_ctrl.linear.linearize import linearize_hover
from qarm_ctrl.linear.trim import hover_trim
from qarm_ctrl.params import QuadArmParams

__all__ = ["STATES", "INPUTS", "ACC_DISTURBANCES", "PredictionModel", "prediction_model",
           "zoh"]

#: The prediction model's states (the locked-joint plant's, deviations from the trim).
STATES = ("x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "wx", "wy", "wz")
#: Its inputs: the wrench deviations from the trim [N, N m, N m, N m].
INPUTS = ("T", "tau_x", "tau_y", "tau_z")
#: The offset-free model's disturbances: constant accelerations on these state rows.
ACC_DISTURBANCES = ("d_vx", "d_vy", "d_vz", "d_wx", "d_wy", "d_wz")
_ACC_ROWS = ("vx", "vy", "vz", "wx", "wy", "wz")
_TORQUES = ("tau_x", "tau_y", "tau_z")


def zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``x' = A x + B u`` over ``Ts`` [s].

    The same block exponential as the simulation engine's sampled controller.
    """
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * Ts)
    return E[:n, :n], E[:n, n:]


@dataclass(frozen=True, eq=False)
class PredictionModel:
    r"""The discrete prediction model :math:`x_{k+1} = A x_k + B u_k + E d`.

    Attributes
    ----------
    A : ndarray, shape (12, 12)
    B : ndarray, shape (12, 4)
        Wrench deviations ``T, tau_x, tau_y, tau_z`` [N, N m].
    E_acc : ndarray, shape (12, 6)
        Constant accelerations ``d_vx .. d_wz`` [m/s^2, rad/s^2] (ZOH, like ``B``).
    E_tau : ndarray, shape (12, 3)
        Constant body torques [N m] (the torque columns of ``B``).
    E_force : ndarray, shape (12, 3)
        The end-effector force ``fe_x, fe_y, fe_z`` [N], world axes (for analysis:
        the MPC itself does not read the force).
    sample_time : float
        [s].
    q1 : float
        Arm angle of the linearisation [rad].
    u_trim : ndarray, shape (4,)
        The trim wrench [N, N m] that ``u = 0`` stands for.
    continuous : control.StateSpace
        The continuous model (states :data:`STATES`, inputs :data:`INPUTS`), the one
        the ZOH was taken of.
    params : QuadArmParams
    """

    A: np.ndarray
    B: np.ndarray
    E_acc: np.ndarray
    E_tau: np.ndarray
    E_force: np.ndarray
    sample_time: float
    q1: float
    u_trim: np.ndarray
    continuous: control.StateSpace
    params: QuadArmParams

    @property
    def nx(self) -> int:
        return self.A.shape[0]

    @property
    def nu(self) -> int:
        return self.B.shape[1]

    def rotor_map(self) -> tuple[np.ndarray, np.ndarray]:
        r"""``(M, s0)``: squared rotor speeds :math:`\omega^2 = s_0 + M\,\delta U`
        [(rad/s)^2] of a wrench deviation :math:`\delta U`."""
        Ainv = np.linalg.inv(allocation_matrix(self.params))
        return Ainv, Ainv @ self.u_trim

    def rotor_limits(self, omega_min: float | None = None, omega_max: float | None = None,
                     *, q1_key: str = "q1") -> tuple[float, float]:
        """The rotor-speed limits ``(omega_min, omega_max)`` [rad/s] of the constraint.

        Parameters
        ----------
        omega_min, omega_max : float, optional
            The settings (``MPCConfig.omega_min`` / ``omega_max``); the vehicle's
            ``params`` limits when ``None``.
        q1_key : str
            How the arm angle is named in the error message.

        Raises
        ------
        ValueError
            Naming ``MPCConfig.omega_min`` or ``omega_max`` when the limits exclude
            the hover trim (the MPC's steady state).
        """
        p = self.params
        wmin = p.omega_min if omega_min is None else float(omega_min)
        wmax = p.omega_max if omega_max is None else float(omega_max)
        s0 = self.rotor_map()[1]
        w = np.sqrt(np.maximum(s0, 0.0))
        low, high = np.any(w <= wmin), np.any(w >= wmax)
        if np.any(s0 <= 0) or low or high:
            key = "omega_min" if (low or np.any(s0 <= 0)) else "omega_max"
            raise ValueError(
                f"MPCConfig.{key}: the rotor limits [{wmin:g}, {wmax:g}] rad/s exclude the "
                f"hover trim at {q1_key} = {self.q1:g} rad (rotor speeds "
                f"{', '.join(f'{v:.1f}' for v in w)} rad/s)")
        return float(wmin), float(wmax)

    def discrete(self, name: str = "mpc_model") -> control.StateSpace:
        """``(A, B)`` as a discrete ``control.StateSpace`` (outputs: the states).

        Parameters
        ----------
        name : str
            System name.
        """
        return control.ss(self.A, self.B, np.eye(self.nx), np.zeros((self.nx, self.nu)),
                          self.sample_time, states=list(STATES), inputs=list(INPUTS),
                          outputs=list(STATES), name=name)


def prediction_model(params: QuadArmParams | None = None, *, q1: float = -math.pi / 2,
                     sample_time: float = 0.01) -> PredictionModel:
    """The MPC's prediction model at hover with the arm locked at ``q1``.

    Parameters
    ----------
    params : QuadArmParams, optional
        The paper's by default.  The rotor lag ``tau_m`` is not in the model (the
        controller does not measure rotor speeds); the analysis of the closed loop
        puts it in the plant (docs/mpc.md §2).
    q1 : float
        Arm angle [rad] of the linearisation.
    sample_time : float
        Controller sample time [s], > 0.

    Returns
    -------
    PredictionModel

    Examples
    --------
    >>> m = prediction_model(sample_time=0.01)
    >>> m.A.shape, m.B.shape, m.E_acc.shape
    ((12, 12), (12, 4), (12, 6))
    """
    params = params or QuadArmParams()
    Ts = float(sample_time)
    if not (math.isfinite(Ts) and Ts > 0):
        raise ValueError(f"sample_time = {sample_time!r}: must be > 0 [s]")
    lin = linearize_hover(params, q1=q1, joint="locked")
    A_c = np.asarray(lin.A)
    iu = [lin.input_labels.index(n) for n in INPUTS]
    ife = [lin.input_labels.index(n) for n in ("fe_x", "fe_y", "fe_z")]
    B_c = np.asarray(lin.B)[:, iu]
    F_c = np.asarray(lin.B)[:, ife]
    E_c = np.zeros((12, 6))
    for j, row in enumerate(_ACC_ROWS):
        E_c[STATES.index(row), j] = 1.0
    cont = control.ss(A_c, B_c, np.eye(12), np.zeros((12, 4)), states=list(STATES),
                      inputs=list(INPUTS), outputs=list(STATES), name="mpc_model_c")
    A, BEF = zoh(A_c, np.hstack([B_c, E_c, F_c]), Ts)
    B, E_acc, E_force = BEF[:, :4], BEF[:, 4:10], BEF[:, 10:13]
    E_tau = B[:, [INPUTS.index(n) for n in _TORQUES]]
    u_trim = np.asarray(hover_trim(params, q1=q1).inputs[:4], dtype=float)
    for a in (A, B, E_acc, E_tau, E_force, u_trim):
        a.setflags(write=False)
    return PredictionModel(A, B, E_acc, E_tau, E_force, Ts, float(q1), u_trim, cont, params)
