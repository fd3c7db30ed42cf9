r"""The paper's controller as python-control blocks, one definition for two uses.

The cascade of the paper (section "Position Controller Design") as named-signal blocks:
:func:`position_pid`, the attitude-command law (:func:`attitude_command_kernel`, compiled,
wrapped by :func:`attitude_command_iosys`, linearised exactly by
:func:`attitude_command_linear`), :func:`attitude_pid`, :func:`disturbance_observer`,
:func:`force_feedforward` and the torque sum in :func:`inner_loop`;
:func:`paper_controller` assembles them into a :class:`PaperController` for one
variant and :class:`ControllerConfig`.  The linear analysis and the nonlinear
simulation run the same blocks.

See docs/controller.md, section '2. The blocks' (the cascade: '1. The cascade'; the
choices where the paper is silent: '3. Choices where the paper is silent
(`ControllerConfig`)').
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Literal

import control
import numba
import numpy as np
from scipy.signal import tf2ss

from qarm_ctrl.controller.config import VARIANTS, ControllerConfig
from qarm_ctrl.linear.transfer import AXES, force_transfer_functions, q_filter
from qarm_ctrl.params import ControllerGains, QuadArmParams, gains_preset

__all__ = [
    "ControllerConfig",
    "VARIANTS",
    "position_pid",
    "attitude_pid",
    "attitude_command_kernel",
    "attitude_command_iosys",
    "attitude_command_linear",
    "disturbance_observer",
    "force_feedforward",
    "inner_loop",
    "PaperController",
    "paper_controller",
    "connect",
]

_POS = ("x", "y", "z")
_ANGLE = {"roll": "phi", "pitch": "theta", "yaw": "psi"}
_RATE = {"roll": "wx", "pitch": "wy", "yaw": "wz"}
_TORQUE = {"roll": "tau_x", "pitch": "tau_y", "yaw": "tau_z"}
_GAIN_SUFFIX = {"roll": "phi", "pitch": "theta", "yaw": "psi"}



def connect(syslist, *, inputs, outputs, name: str, **kwargs) -> control.InterconnectedSystem:
    """``control.interconnect`` by signal name, failing on any unconnected signal.

    python-control only warns about an unconnected subsystem input or output;
    here that is an error, since index and name bookkeeping is where
    block-diagram code breaks.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        try:
            return control.interconnect(syslist, inplist=list(inputs), outlist=list(outputs),
                                        inputs=list(inputs), outputs=list(outputs),
                                        name=name, check_unused=True, **kwargs)
        except UserWarning as exc:
            raise ValueError(f"interconnection {name!r}: {exc}") from None


# -- position loop ---------------------------------------------------------------

def position_pid(gains: ControllerGains, *, name: str = "position_pid") -> control.StateSpace:
    r"""The outer PID per axis (paper, eq. for :math:`\ddot x_d`):

    .. math::

        \ddot x_d = k_{p_x}(x_r - x) + k_{i_x}\int (x_r - x)\,dt + k_{d_x}(\dot x_r - \dot x),

    likewise y and z.  The error's derivative uses the reference velocity and
    the measured velocity, so no filter is needed.

    Inputs ``x_ref, y_ref, z_ref, vx_ref, vy_ref, vz_ref, x, y, z, vx, vy, vz``;
    outputs ``ax_d, ay_d, az_d`` [m/s^2]; states the three error integrals.
    """
    A = np.zeros((3, 3))
    B = np.zeros((3, 12))
    C = np.zeros((3, 3))
    D = np.zeros((3, 12))
    for k, axis in enumerate(_POS):
        kp, ki, kd = (getattr(gains, f"{g}_{axis}") for g in ("kp", "ki", "kd"))
        B[k, k], B[k, 6 + k] = 1.0, -1.0                      # integral of x_r - x
        C[k, k] = ki
        D[k, k], D[k, 6 + k] = kp, -kp                        # kp (x_r - x)
        D[k, 3 + k], D[k, 9 + k] = kd, -kd                    # kd (v_r - v)
    inputs = [f"{a}_ref" for a in _POS] + [f"v{a}_ref" for a in _POS] + list(_POS) \
        + [f"v{a}" for a in _POS]
    return control.ss(A, B, C, D, inputs=inputs, outputs=["ax_d", "ay_d", "az_d"],
                      states=[f"int_e{a}" for a in _POS], name=name)


# -- attitude command (nonlinear, static) -------------------------------------------

@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def attitude_command_kernel(ax, ay, az, psi, mass, g):  # pragma: no cover - compiled
    r"""The paper's thrust and attitude commands from desired accelerations.

    .. math::

        T_d = m\sqrt{\ddot x_d^2 + \ddot y_d^2 + (\ddot z_d + g)^2},\quad
        \phi_d = \arcsin\frac{m(\ddot x_d \sin\psi - \ddot y_d\cos\psi)}{T_d},\quad
        \theta_d = \arctan\frac{\ddot x_d\cos\psi + \ddot y_d\sin\psi}{\ddot z_d + g}.

    Returns ``(T_d, phi_d, theta_d)``.  The arcsin argument is clipped to
    [-1, 1] against round-off, and ``T_d = 0`` gives level angles.
    """
    T = mass * np.sqrt(ax * ax + ay * ay + (az + g) * (az + g))
    if T <= 0.0:
        return 0.0, 0.0, 0.0
    s = mass * (ax * np.sin(psi) - ay * np.cos(psi)) / T
    s = min(1.0, max(-1.0, s))
    phi_d = np.arcsin(s)
    theta_d = np.arctan((ax * np.cos(psi) + ay * np.sin(psi)) / (az + g))
    return T, phi_d, theta_d


def _command_mass(params: QuadArmParams, config: ControllerConfig) -> float:
    return params.m_total if config.command_mass == "total" else params.m_q


_CMD_INPUTS = ["ax", "ay", "az", "psi", "psi_ref"]
_CMD_OUTPUTS = ["T_cmd", "phi_d", "theta_d", "psi_d"]


def attitude_command_iosys(params: QuadArmParams, config: ControllerConfig,
                           *, name: str = "attitude_command") -> control.NonlinearIOSystem:
    """The attitude-command law as a static python-control system.

    Inputs ``ax, ay, az`` (desired accelerations after the analysis points),
    ``psi`` (measured yaw, used by the formulas) and ``psi_ref``; outputs
    ``T_cmd, phi_d, theta_d, psi_d`` (``psi_d = psi_ref``).
    """
    mass, g = _command_mass(params, config), params.g

    def output(t, x, u, _params):
        T, phi_d, theta_d = attitude_command_kernel(u[0], u[1], u[2], u[3], mass, g)
        return np.array([T, phi_d, theta_d, u[4]])

    return control.nlsys(None, output, inputs=_CMD_INPUTS, outputs=_CMD_OUTPUTS,
                         name=name, dt=None)


def attitude_command_linear(params: QuadArmParams, config: ControllerConfig, *,
                            psi: float = 0.0, name: str = "attitude_command"
                            ) -> control.StateSpace:
    r"""Exact linearisation of :func:`attitude_command_kernel` about hover.

    At :math:`\ddot x_d = \ddot y_d = \ddot z_d = 0`:
    :math:`\delta T_d = m\,\delta\ddot z_d`,
    :math:`\delta\phi_d = (\delta\ddot x_d\sin\psi - \delta\ddot y_d\cos\psi)/g`,
    :math:`\delta\theta_d = (\delta\ddot x_d\cos\psi + \delta\ddot y_d\sin\psi)/g`
    (the formulas do not depend on ``psi`` itself at hover).  In deviation
    variables: the output ``T_cmd`` is the deviation from the hover thrust.
    """
    mass, g = _command_mass(params, config), params.g
    s, c = math.sin(psi), math.cos(psi)
    D = np.zeros((4, 5))
    D[0, 2] = mass
    D[1, 0], D[1, 1] = s / g, -c / g
    D[2, 0], D[2, 1] = c / g, s / g
    D[3, 4] = 1.0
    return control.ss(np.zeros((0, 0)), np.zeros((0, 5)), np.zeros((4, 0)), D,
                      inputs=_CMD_INPUTS, outputs=_CMD_OUTPUTS, name=name)


# -- attitude loop -------------------------------------------------------------------

def attitude_pid(gains: ControllerGains, config: ControllerConfig, *,
                 name: str = "attitude_pid") -> control.StateSpace:
    r"""The inner PID per Euler angle, giving the desired body torques.

    .. math::

        \tau_{des} = k_p e + k_i \int e\,dt + k_d
        \begin{cases}
            \dfrac{s}{\tau_f s + 1}\phi_d - \omega & \text{derivative on the error}\\
            -\omega & \text{derivative on the measurement}
        \end{cases},
        \qquad e = \phi_d - \phi,

    with :math:`\omega` the body rate about the same axis (gyro).  Inputs
    ``phi_d, theta_d, psi_d, phi, theta, psi, wx, wy, wz``; outputs
    ``tau_x_des, tau_y_des, tau_z_des`` [N m].  The yaw error is not wrapped.
    """
    on_error = config.derivative == "error"
    tau = config.derivative_filter
    n_axis = 2 if on_error else 1
    n = 3 * n_axis
    A, B = np.zeros((n, n)), np.zeros((n, 9))
    C, D = np.zeros((3, n)), np.zeros((3, 9))
    states = []
    for k, axis in enumerate(AXES):
        suffix = _GAIN_SUFFIX[axis]
        kp, ki, kd = (getattr(gains, f"{g}_{suffix}") for g in ("kp", "ki", "kd"))
        i_int = n_axis * k
        B[i_int, k], B[i_int, 3 + k] = 1.0, -1.0                  # integral of the error
        C[k, i_int] = ki
        D[k, k], D[k, 3 + k] = kp, -kp
        D[k, 6 + k] = -kd                                         # -kd * body rate
        states.append(f"int_e{suffix}")
        if on_error:
            i_f = i_int + 1                                       # eta' = (cmd - eta)/tau
            A[i_f, i_f] = -1.0 / tau
            B[i_f, k] = 1.0 / tau
            C[k, i_f] = -kd / tau                                 # kd (cmd - eta)/tau
            D[k, k] += kd / tau
            states.append(f"dfilt_{suffix}")
    inputs = ["phi_d", "theta_d", "psi_d", "phi", "theta", "psi", "wx", "wy", "wz"]
    return control.ss(A, B, C, D, inputs=inputs, outputs=[f"{_TORQUE[a]}_des" for a in AXES],
                      states=states, name=name)


def _relative_degree(tf: control.TransferFunction) -> int:
    num = np.trim_zeros(tf.num[0][0], "f")
    return (len(tf.den[0][0]) - 1) - (len(num) - 1)


def disturbance_observer(Q: control.TransferFunction, nominal_inertia: float, *,
                         axis: str = "pitch", measurement: Literal["rate", "angle"] = "rate",
                         command: str | None = None,
                         name: str | None = None) -> control.StateSpace:
    r"""The disturbance observer of one axis (paper, Fig. 1; docs/assumptions.md §11, §12).

    With the nominal model :math:`G_n = 1/(J_n s^2)` (torque -> angle) the
    estimate is

    .. math::

        \hat\tau_{dis} = Q(s)\,\bigl(G_n^{-1}\,y - \tau_{cmd}\bigr)
        = Q(s)\,J_n s^k\,y - Q(s)\,\tau_{cmd},

    with :math:`y` the body rate (``measurement="rate"``, :math:`k = 1`) or the
    Euler angle (``"angle"``, :math:`k = 2`), and :math:`\tau_{cmd}` the torque
    the controller commands (input ``command``, default ``<torque>_cmd``).
    :math:`Q J_n s^k` must be proper: ``Q`` needs relative degree >= k.
    Realised with ``deg Q`` states.

    Parameters
    ----------
    Q : control.TransferFunction
        SISO low-pass filter :math:`Q(s)` of the observer, unit DC gain, e.g.
        :func:`~qarm_ctrl.linear.transfer.q_filter`; relative degree >= 1 for
        ``measurement="rate"``, >= 2 for ``"angle"``.
    nominal_inertia : float
        :math:`J_n` of the nominal model :math:`G_n = 1/(J_n s^2)`, the inertia about
        the axis [kg m^2]; must be > 0.
    axis : {"roll", "pitch", "yaw"}
        Which axis: fixes the signal names (``wx``/``phi``/``tau_x`` for roll,
        ``wy``/``theta``/``tau_y`` for pitch, ``wz``/``psi``/``tau_z`` for yaw).
    measurement : {"rate", "angle"}
        The observer's measurement :math:`y`: the body rate [rad/s] (input ``wx``,
        ``wy`` or ``wz``) or the Euler angle [rad] (``phi``, ``theta`` or ``psi``).
    command : str, optional
        Name of the torque-command input :math:`\tau_{cmd}` [N m]; ``<torque>_cmd``
        (e.g. ``tau_y_cmd``) by default.
    name : str, optional
        Name of the system; ``dob_<axis>`` by default.

    Returns
    -------
    control.StateSpace
        Inputs ``(measurement, command)``, output ``<torque>_hat``, the estimate
        :math:`\hat\tau_{dis}` [N m]; states ``dob_<axis>_<i>``.

    Raises
    ------
    ValueError
        If ``Q`` is not proper enough for the measurement, naming the relative
        degree needed; if ``axis`` or ``measurement`` is not one of the choices or
        ``nominal_inertia`` is not positive and finite.
    """
    if axis not in AXES:
        raise ValueError(f"axis = {axis!r}: must be one of {', '.join(AXES)}")
    if measurement not in ("rate", "angle"):
        raise ValueError(f"measurement = {measurement!r}: must be 'rate' or 'angle'")
    k = 1 if measurement == "rate" else 2
    r = _relative_degree(Q)
    if r < k:
        raise ValueError(
            f"the {measurement}-based disturbance observer needs Q of relative degree >= {k}: "
            f"Q(s) G_n(s)^-1 = Q(s) J_n s^{k} is improper for Q of relative degree {r}. "
            + ("Use measurement='rate' (the gyro's body rate) or a Q of order >= 2."
               if k == 2 else "")
        )
    J = float(nominal_inertia)
    if not (math.isfinite(J) and J > 0):
        raise ValueError(f"nominal_inertia = {nominal_inertia!r}: must be > 0 [kg m^2]")
    num_q, den_q = np.trim_zeros(Q.num[0][0], "f"), np.asarray(Q.den[0][0], dtype=float)
    num_y = np.polymul(num_q, [J] + [0.0] * k)           # Q J s^k
    n = len(den_q)
    nums = np.vstack([np.pad(num_y, (n - len(num_y), 0)), np.pad(-num_q, (n - len(num_q), 0))])
    while nums.shape[1] > 1 and not np.any(nums[:, 0]):  # strictly proper: drop the zero column
        nums = nums[:, 1:]
    # Realise the single-input, two-output dual [Q J s^k; -Q] and transpose it.
    a, b, c, d = tf2ss(nums, den_q)
    meas = _RATE[axis] if measurement == "rate" else _ANGLE[axis]
    torque = _TORQUE[axis]
    return control.ss(a.T, c.T, b.T, d.T, inputs=[meas, command or f"{torque}_cmd"],
                      outputs=[f"{torque}_hat"], states=[f"dob_{axis}_{i}" for i in range(n - 1)],
                      name=name or f"dob_{axis}")


def force_feedforward(G_d: dict, gains: ControllerGains, *,
                      name: str = "feedforward") -> control.StateSpace:
    r"""The force feed-forward :math:`\tau_{ff} = -K\,G_d(s)\,F_{ext}` (paper, Table 4 gains).

    Inputs ``fe_x, fe_y`` [N] (the end-effector force, world axes, yaw ~ 0);
    outputs ``tau_x_ff, tau_y_ff, tau_z_ff`` [N m].  ``G_d["roll"]`` and
    ``G_d["yaw"]`` act on ``fe_y`` with gain ``K_y``; ``G_d["pitch"]`` on
    ``fe_x`` with ``K_x``.
    """
    blocks = []
    for axis, force, K in (("roll", "fe_y", gains.K_y), ("pitch", "fe_x", gains.K_x),
                           ("yaw", "fe_y", gains.K_y)):
        gd = G_d[axis]
        if _relative_degree(gd) < 0:
            raise ValueError(f"G_d[{axis!r}] is improper; the feed-forward cannot realise it")
        sys = control.ss(control.tf(-K * gd.num[0][0], gd.den[0][0]))
        blocks.append(control.ss(sys.A, sys.B, sys.C, sys.D, inputs=[force],
                                 outputs=[f"{_TORQUE[axis]}_ff"], name=f"ff_{axis}"))
    return connect(blocks, inputs=["fe_x", "fe_y"],
                   outputs=[f"{_TORQUE[a]}_ff" for a in AXES], name=name)


def _sum(inputs: list[list[str]], signs: list[float], outputs: list[str],
         name: str) -> control.StateSpace:
    """Static per-axis sum: outputs = sum_k signs[k] * inputs[k] (each a list of 3)."""
    D = np.hstack([sign * np.eye(3) for sign in signs])
    flat = [n for group in inputs for n in group]
    return control.ss(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((3, 0)), D,
                      inputs=flat, outputs=outputs, name=name)


def inner_loop(params: QuadArmParams, gains: ControllerGains, config: ControllerConfig,
               variant: str, *, name: str = "inner",
               assembly: Literal["fast", "interconnect"] = "fast") -> control.StateSpace:
    """Attitude PID, observer and feed-forward interconnected into one LTI block.

    Inputs ``phi_d, theta_d, psi_d, phi, theta, psi, wx, wy, wz, fe_x, fe_y``
    (the observer reads the body rates, or the angles); outputs
    ``tau_x_cmd, tau_y_cmd, tau_z_cmd``.

    ``assembly="fast"`` closes the blocks with the connection algebra of
    :func:`~qarm_ctrl.controller.fast.interconnect_lti` (well under 1 ms);
    ``"interconnect"`` with python-control's :func:`connect` (about 25 ms: it builds a
    nonlinear interconnection and linearises it), the reference
    ``tests/test_controller.py`` compares the two with.
    """
    if variant not in VARIANTS:
        raise ValueError(f"controller = {variant!r}: must be one of {', '.join(VARIANTS)}")
    if assembly not in ("fast", "interconnect"):
        raise ValueError(f"assembly = {assembly!r}: must be 'fast' or 'interconnect'")
    observer = "dob" in variant
    feedforward = "feedforward" in variant
    # tau_com = tau_des - tau_hat is what the observer reads as the command; the
    # feed-forward is added after it, tau_cmd = tau_com + tau_ff (the paper: "added
    # to tau_com").  Were the observer to read tau_cmd, it would see the force's
    # torque as a disturbance while the feed-forward also cancels it: twice.
    des = [f"{_TORQUE[a]}_des" for a in AXES]
    com = [f"{_TORQUE[a]}_com" for a in AXES]
    cmd = [f"{_TORQUE[a]}_cmd" for a in AXES]
    blocks = [attitude_pid(gains, config)]
    if observer:
        blocks.append(_sum([des, [f"{_TORQUE[a]}_hat" for a in AXES]], [1.0, -1.0], com,
                           "observer_sum"))
    else:
        blocks.append(_sum([des], [1.0], com, "observer_sum"))
    if feedforward:
        blocks.append(_sum([com, [f"{_TORQUE[a]}_ff" for a in AXES]], [1.0, 1.0], cmd,
                           "feedforward_sum"))
    else:
        blocks.append(_sum([com], [1.0], cmd, "feedforward_sum"))
    ignore = []
    if observer:
        nominal = config.nominal_inertia or (params.I_x, params.I_y, params.I_z)
        for axis, J in zip(AXES, nominal, strict=True):
            bandwidth = getattr(gains, {"roll": "g_1", "pitch": "g_2", "yaw": "g_3"}[axis])
            Q = q_filter(bandwidth, config.q_order, config.q_relative_degree)
            blocks.append(disturbance_observer(Q, J, axis=axis,
                                               measurement=config.observer_measurement,
                                               command=f"{_TORQUE[axis]}_com"))
    if feedforward:
        blocks.append(force_feedforward(force_transfer_functions(params, q1=config.design_q1),
                                        gains))
    else:
        ignore = ["fe_x", "fe_y"]
    inputs = ["phi_d", "theta_d", "psi_d", "phi", "theta", "psi", "wx", "wy", "wz",
              "fe_x", "fe_y"]
    outputs = [f"{_TORQUE[a]}_cmd" for a in AXES]
    if assembly == "fast":      # the connection algebra of controller/fast.py
        from qarm_ctrl.controller.fast import interconnect_lti

        ss = interconnect_lti(blocks, inputs=[i for i in inputs if i not in ignore],
                              outputs=outputs, name=name)
    else:                       # python-control's, the reference
        ss = control.ss(connect(blocks, inputs=[i for i in inputs if i not in ignore],
                                outputs=outputs, name=name))
    if ignore:  # keep one input signature for every variant: force inputs unused
        ss = control.ss(ss.A, np.hstack([ss.B, np.zeros((ss.nstates, 2))]), ss.C,
                        np.hstack([ss.D, np.zeros((3, 2))]), inputs=inputs, outputs=outputs,
                        states=ss.state_labels, name=name)
    else:
        ss = control.ss(ss.A, ss.B, ss.C, ss.D, inputs=inputs, outputs=outputs,
                        states=ss.state_labels, name=name)
    return ss


@dataclass(frozen=True)
class PaperController:
    """The paper's controller, as blocks shared by the analysis and the simulation.

    Attributes
    ----------
    outer : control.StateSpace
        :func:`position_pid`.
    command : control.NonlinearIOSystem
        :func:`attitude_command_iosys` (nonlinear).
    command_linear : control.StateSpace
        :func:`attitude_command_linear` (its linearisation about hover).
    inner : control.StateSpace
        :func:`inner_loop` for the variant.
    variant : str
    params, gains, config
        What it was built from.
    """

    outer: control.StateSpace
    command: control.NonlinearIOSystem
    command_linear: control.StateSpace
    inner: control.StateSpace
    variant: str
    params: QuadArmParams
    gains: ControllerGains
    config: ControllerConfig

    @property
    def command_mass(self) -> float:
        """The mass used in :math:`T_d` [kg]."""
        return _command_mass(self.params, self.config)


def paper_controller(params: QuadArmParams | None = None, gains: ControllerGains | None = None,
                     *, variant: str = "dob", config: ControllerConfig | None = None
                     ) -> PaperController:
    """Build the paper's cascaded controller for a variant.

    Parameters
    ----------
    params : QuadArmParams, optional
    gains : ControllerGains, optional
        ``"paper-hover"`` (Table 3) by default.
    variant : {"baseline", "dob", "feedforward", "dob+feedforward"}
    config : ControllerConfig, optional

    Examples
    --------
    >>> ctrl = paper_controller(variant="dob")
    >>> ctrl.inner.nstates     # 3 integrators, 3 derivative filters, 3 observer states
    9
    """
    params = params or QuadArmParams()
    gains = gains or gains_preset("paper-hover")
    config = config or ControllerConfig()
    if variant not in VARIANTS:
        raise ValueError(f"controller = {variant!r}: must be one of {', '.join(VARIANTS)}")
    return PaperController(
        outer=position_pid(gains),
        command=attitude_command_iosys(params, config),
        command_linear=attitude_command_linear(params, config),
        inner=inner_loop(params, gains, config, variant),
        variant=variant, params=params, gains=gains, config=config,
    )
