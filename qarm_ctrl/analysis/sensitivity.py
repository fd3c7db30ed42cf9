r"""Sensitivity functions, disturbance and noise responses of the paper's closed loop.

On the linear closed loop of :func:`~qarm_ctrl.controller.loops.closed_loop`, returned
as frozen result objects: :func:`loop_sensitivities` (:math:`L, S, T`, the gang of four
and :math:`M_s, M_t` at one analysis point), :func:`disturbance_responses`,
:func:`noise_sensitivity` and :func:`sensitivity_table`.

See docs/analysis.md, section '15. Sensitivity functions at an analysis point
(`sensitivity.py`)'; results in sections '5. Sensitivity peaks' to '7. Noise'.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import control
import numpy as np

from qarm_ctrl.analysis._frequency import (
    Channels,
    check_omega,
    dynamics_grid,
    frozen,
    is_stable,
    peaks,
    unstable_count,
)
from qarm_ctrl.controller.blocks import (
    VARIANTS,
    ControllerConfig,
    PaperController,
    paper_controller,
)
from qarm_ctrl.controller.loops import ANALYSIS_POINTS, closed_loop
from qarm_ctrl.design import Design, resolve_design
from qarm_ctrl.params import ControllerGains, QuadArmParams, gains_preset

__all__ = [
    "LOOP_OUTPUTS",
    "DISTURBANCE_CHANNELS",
    "NOISE_CHANNELS",
    "default_omega",
    "LoopSensitivity",
    "loop_sensitivities",
    "DisturbanceResponses",
    "disturbance_responses",
    "NoiseSensitivity",
    "noise_sensitivity",
    "SensitivityRow",
    "SensitivityTable",
    "sensitivity_table",
]

#: Loop output ``y`` through which the gang of four splits the loop at each point.
LOOP_OUTPUTS = {"T": "z", "tau_x": "phi", "tau_y": "theta", "tau_z": "psi",
                "ax": "x", "ay": "y", "az": "z"}

#: Default channels of :func:`disturbance_responses`: (input, output).
DISTURBANCE_CHANNELS = (
    ("tau_y_dis", "theta"), ("tau_y_dis", "x"),
    ("tau_x_dis", "phi"), ("tau_x_dis", "y"),
    ("tau_z_dis", "psi"),
    ("fe_x", "x"), ("fe_x", "theta"),
    ("fe_y", "y"), ("fe_y", "phi"),
)

#: Default channels of :func:`noise_sensitivity`: (noise input, torque command).
NOISE_CHANNELS = (
    ("wx_noise", "tau_x_cmd"), ("wy_noise", "tau_y_cmd"), ("wz_noise", "tau_z_cmd"),
    ("phi_noise", "tau_x_cmd"), ("theta_noise", "tau_y_cmd"), ("psi_noise", "tau_z_cmd"),
    ("vy_noise", "tau_x_cmd"), ("vx_noise", "tau_y_cmd"),
)

_UNITS = {
    "x": "m", "y": "m", "z": "m", "ee_x": "m", "ee_y": "m", "ee_z": "m",
    "phi": "rad", "theta": "rad", "psi": "rad", "phi_d": "rad", "theta_d": "rad",
    "vx": "m/s", "vy": "m/s", "vz": "m/s",
    "wx": "rad/s", "wy": "rad/s", "wz": "rad/s",
    "T": "N", "T_cmd": "N", "fe_x": "N", "fe_y": "N", "fe_z": "N",
    "tau_x": "N m", "tau_y": "N m", "tau_z": "N m",
    "ax": "m/s^2", "ay": "m/s^2", "az": "m/s^2",
}



def default_omega() -> np.ndarray:
    """The default frequency grid: ``np.geomspace(1e-3, 1e3, 2000)`` [rad/s]."""
    return np.geomspace(1e-3, 1e3, 2000)


def _unit(signal: str) -> str:
    base = signal.removesuffix("_dis").removesuffix("_noise").removesuffix("_cmd")
    return _UNITS.get(signal, _UNITS.get(base, "-"))


def _channel_unit(inp: str, out: str) -> str:
    den = _unit(inp)
    return f"{_unit(out)}/({den})" if (" " in den or "/" in den) else f"{_unit(out)}/{den}"


def _grid(omega) -> np.ndarray:
    return frozen(default_omega() if omega is None else check_omega(omega))


def _gains(gains: ControllerGains | str | None) -> ControllerGains | None:
    return gains_preset(gains) if isinstance(gains, str) else gains


def _search_grid(omega: np.ndarray, poles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The caller's grid inside one spanning the closed-loop dynamics, and where it is."""
    w = dynamics_grid(poles, include=omega)
    return w, np.searchsorted(w, omega)


def _sup(evaluate: Callable[[np.ndarray], np.ndarray], w: np.ndarray, values: np.ndarray,
         ends: tuple[float, float]) -> tuple[float, float]:
    """``(sup |f|, frequency)`` over ``w`` (peaks refined) and the ends (``|f(0)|``,
    ``|f(inf)|``); ``values`` are ``f(w)``."""
    best, w_best = peaks(lambda x: np.abs(evaluate(x))[:, None], w,
                         np.abs(values)[:, None], ends=np.array(ends)[:, None])
    return float(best[0]), float(w_best[0])


def _controller(params, gains, controller, config) -> PaperController:
    if controller not in VARIANTS:
        raise ValueError(f"controller = {controller!r}: must be one of {', '.join(VARIANTS)}")
    return paper_controller(params, _gains(gains), variant=controller, config=config)


# --------------------------------------------------------------------------------------
# Loop-at-a-time sensitivities
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class LoopSensitivity:
    r"""Sensitivities at one analysis point, every other loop closed.

    Arrays are read-only complex frequency responses on :attr:`omega`, shape
    ``(n_w,)``.  Definitions (:math:`S = u_p/d`, :math:`T = -u_c/d`, the gang of four
    through the loop output) are in the notes of :mod:`qarm_ctrl.analysis.sensitivity`.

    Attributes
    ----------
    point : str
        The analysis point (``"tau_y"``, ``"ax"``, ...).
    output : str
        Loop output :math:`y` of the gang-of-four split.
    controller, derivative : str
        Controller variant and derivative placement.
    omega : ndarray, shape (n_w,)
        Frequencies [rad/s].
    L : ndarray
        Loop transfer (negative feedback) [-].
    S, T : ndarray
        Sensitivity :math:`1/(1+L)` and complementary sensitivity :math:`L/(1+L)` [-].
    P : ndarray
        :math:`y \leftarrow u_p` with the point open [unit of y per unit of u].
    PS, CS : ndarray
        :math:`PS = y \leftarrow d` (closed loop) and :math:`CS = T/P`.
    stable : bool
        The closed loop (all points closed) is asymptotically stable.
    closed_loop_poles : ndarray
        Its poles [rad/s].
    Ms, w_Ms : float
        :math:`\|S\|_\infty` [-] and where it is reached [rad/s] (``nan`` if unstable;
        ``0`` or ``inf`` for a limit).
    Mt, w_Mt : float
        :math:`\|T\|_\infty` [-] and its frequency [rad/s].
    """

    point: str
    output: str
    controller: str
    derivative: str
    omega: np.ndarray
    L: np.ndarray
    S: np.ndarray
    T: np.ndarray
    P: np.ndarray
    PS: np.ndarray
    CS: np.ndarray
    stable: bool
    closed_loop_poles: np.ndarray
    Ms: float
    w_Ms: float
    Mt: float
    w_Mt: float

    @property
    def C(self) -> np.ndarray:
        """The effective controller :math:`L/P` seen through :attr:`output`."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.L / self.P

    @property
    def gain_margin_bound(self) -> float:
        """Guaranteed gain-increase margin :math:`M_s/(M_s-1)` [-] (inf if Ms <= 1)."""
        return math.inf if self.Ms <= 1 else self.Ms / (self.Ms - 1)

    @property
    def gain_reduction_bound(self) -> float:
        """Every gain *reduction* margin is at most :math:`M_s/(M_s+1)` [-]."""
        return self.Ms / (self.Ms + 1)

    @property
    def phase_margin_bound(self) -> float:
        """Guaranteed phase margin :math:`2\\arcsin(1/(2M_s))` [deg]."""
        if math.isnan(self.Ms):
            return math.nan
        return math.degrees(2 * math.asin(min(1.0, 1 / (2 * self.Ms))))

    @property
    def mt_gain_margin_bound(self) -> float:
        """Guaranteed gain-increase margin from :math:`M_t`: :math:`1 + 1/M_t` [-]."""
        return 1 + 1 / self.Mt

    @property
    def mt_phase_margin_bound(self) -> float:
        """Guaranteed phase margin from :math:`M_t`: :math:`2\\arcsin(1/(2M_t))` [deg]."""
        if math.isnan(self.Mt):
            return math.nan
        return math.degrees(2 * math.asin(min(1.0, 1 / (2 * self.Mt))))


def _loop_sensitivity(ctrl: PaperController, point: str, output: str, q1: float,
                      omega: np.ndarray, closed: control.StateSpace,
                      poles: np.ndarray) -> LoopSensitivity:
    if point not in ANALYSIS_POINTS:
        raise ValueError(f"point = {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    ctrl_side, plant_side = ANALYSIS_POINTS[point]
    opened = Channels.of(closed_loop(ctrl=ctrl, q1=q1, open_at=point),
                             [ctrl_side, output], [plant_side])

    def loop(w):
        G = opened.response(w)
        return -G[:, 0, 0], G[:, 1, 0]

    stable = is_stable(poles)
    w, at = _search_grid(omega, poles)
    L_w, P_w = loop(w)
    S_w = 1.0 / (1.0 + L_w)
    T_w = L_w * S_w
    L, P, S, T = L_w[at], P_w[at], S_w[at], T_w[at]
    with np.errstate(divide="ignore", invalid="ignore"):
        CS = T / P
    Ms = w_Ms = Mt = w_Mt = math.nan
    if stable:
        # Exact ends: omega -> 0 from the (stable) closed loop, omega -> inf from D.
        G0 = float(Channels.of(closed, [ctrl_side], [f"{point}_dis"]).dc()[0, 0])
        S_inf = 1.0 / (1.0 - float(opened.D[0, 0]))
        Ms, w_Ms = _sup(lambda x: 1.0 / (1.0 + loop(x)[0]), w, S_w,
                        (abs(1.0 + G0), abs(S_inf)))
        Mt, w_Mt = _sup(lambda x: (lambda Lx: Lx / (1.0 + Lx))(loop(x)[0]), w, T_w,
                        (abs(G0), abs(1.0 - S_inf)))
    return LoopSensitivity(
        point=point, output=output, controller=ctrl.variant,
        derivative=ctrl.config.derivative, omega=omega, L=frozen(L), S=frozen(S),
        T=frozen(T), P=frozen(P), PS=frozen(P * S), CS=frozen(CS), stable=stable,
        closed_loop_poles=frozen(poles), Ms=Ms, w_Ms=w_Ms, Mt=Mt, w_Mt=w_Mt)


def loop_sensitivities(
    point: str,
    *,
    design: Design | None = None,
    params: QuadArmParams | None = None,
    gains: ControllerGains | str | None = None,
    controller: str | None = None,
    config: ControllerConfig | None = None,
    q1: float = -math.pi / 2,
    omega=None,
    output: str | None = None,
) -> LoopSensitivity:
    r"""Loop-at-a-time sensitivities at an analysis point, every other loop closed.

    Parameters
    ----------
    point : str
        One of :data:`~qarm_ctrl.controller.loops.ANALYSIS_POINTS`.
    design : Design, optional
        The design to analyse (its params, gains, config and controller), instead of
        the loose arguments below.
    params : QuadArmParams, optional
        Vehicle parameters (Table 2 by default).
    gains : ControllerGains or str, optional
        Gains or a preset name (``"paper-hover"``, Table 3, by default).
    controller : {"baseline", "dob", "feedforward", "dob+feedforward"}, optional
        The design's, else ``"dob"``.
    config : ControllerConfig, optional
        Derivative placement etc.
    q1 : float
        Arm angle of the linearisation [rad].
    omega : array_like, optional
        Frequencies [rad/s]; :func:`default_omega` by default.
    output : str, optional
        Loop output of the gang-of-four split; :data:`LOOP_OUTPUTS` by default.

    Returns
    -------
    LoopSensitivity
        :math:`L, S, T, P, PS, CS` on ``omega``, :math:`M_s, M_t` and the margins
        they guarantee; peaks are ``nan`` if the closed loop is not stable.

    Examples
    --------
    >>> r = loop_sensitivities("tau_y", controller="baseline")
    >>> r.stable, bool(np.allclose(r.S + r.T, 1.0))
    (True, True)
    >>> round(r.Ms, 3) >= 1.0
    True
    """
    params, gains, config = resolve_design(design, params, gains, config)
    controller = controller or (design.controller if design is not None else "dob")
    ctrl = _controller(params, gains, controller, config)
    closed = closed_loop(ctrl=ctrl, q1=q1)
    return _loop_sensitivity(ctrl, point, output or LOOP_OUTPUTS.get(point, ""), q1,
                             _grid(omega), closed, closed.poles())


# --------------------------------------------------------------------------------------
# Closed-loop channel responses (shared by the disturbance and noise results)
# --------------------------------------------------------------------------------------
def _channel_responses(ctrls: Sequence[PaperController], channels, q1, omega):
    """Per controller: response (n_ch, n_w), DC, feed-through, peaks, stability."""
    n_c, n_ch = len(ctrls), len(channels)
    resp = np.empty((n_c, n_ch, omega.size), complex)
    dc = np.full((n_c, n_ch), math.nan)
    hf = np.empty((n_c, n_ch))
    peak = np.full((n_c, n_ch), math.nan)
    w_peak = np.full((n_c, n_ch), math.nan)
    stable = np.empty(n_c, bool)
    models, poles_all = [], []
    ins = list(dict.fromkeys(i for i, _ in channels))
    outs = list(dict.fromkeys(o for _, o in channels))
    sel = [(outs.index(o), ins.index(i)) for i, o in channels]
    for k, ctrl in enumerate(ctrls):
        sys = closed_loop(ctrl=ctrl, q1=q1)
        model = Channels.of(sys, outs, ins)
        poles = sys.poles()
        w, at = _search_grid(omega, poles)
        Gw = model.response(w)
        resp[k] = np.stack([Gw[at, o, i] for o, i in sel])
        hf[k] = [model.D[o, i] for o, i in sel]
        stable[k] = is_stable(poles)
        if stable[k]:
            G0 = model.dc()
            dc[k] = [G0[o, i] for o, i in sel]
            for c, (o, i) in enumerate(sel):
                peak[k, c], w_peak[k, c] = _sup(
                    lambda x, o=o, i=i, m=model: m.response(x)[:, o, i], w, Gw[:, o, i],
                    (abs(dc[k, c]), abs(hf[k, c])))
        models.append(model)
        poles_all.append(poles)
    return resp, dc, hf, peak, w_peak, stable, models, poles_all, sel


def _table_lines(controllers, channels, units, dc, peak, w_peak, stable, extra=None) -> str:
    head = f"{'controller':<16} {'input':<12} {'output':<10} {'unit':<12} " \
           f"{'DC gain':>11} {'peak':>11} {'at [rad/s]':>11}"
    if extra is not None:
        head += f" {extra[0]:>11}"
    lines = [head, "-" * len(head)]
    for k, ctrl in enumerate(controllers):
        for c, (inp, out) in enumerate(channels):
            if stable[k]:
                row = f"{ctrl:<16} {inp:<12} {out:<10} {units[c]:<12} {dc[k, c]:>11.4g} " \
                      f"{peak[k, c]:>11.4g} {w_peak[k, c]:>11.4g}"
            else:
                row = f"{ctrl:<16} {inp:<12} {out:<10} {units[c]:<12} " \
                      f"{'closed loop not stable':>35}"
            if extra is not None:
                row += f" {extra[1][k, c]:>11.4g}"
            lines.append(row)
    return "\n".join(lines)


def _check_channels(channels) -> tuple[tuple[str, str], ...]:
    try:
        out = tuple((str(i), str(o)) for i, o in channels)
    except (TypeError, ValueError):
        raise ValueError(f"channels: must be (input, output) pairs; got {channels!r}") from None
    if not out:
        raise ValueError("channels: need at least one (input, output) pair")
    return out


# --------------------------------------------------------------------------------------
# Disturbance responses
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class DisturbanceResponses:
    """Closed-loop responses of attitude and position to torque and force disturbances.

    Attributes
    ----------
    omega : ndarray, shape (n_w,)
        Frequencies [rad/s].
    controllers : tuple of str
        Controller variants, axis 0 of the arrays.
    channels : tuple of (str, str)
        ``(input, output)`` pairs, axis 1: ``tau_*_dis`` [N m] is a torque added at
        the plant input (the reaction torque of the arm), ``fe_*`` [N] the
        end-effector force (world axes).
    units : tuple of str
        Unit of each channel's gain (e.g. ``rad/(N m)``).
    response : ndarray, shape (n_c, n_ch, n_w)
        Complex frequency responses.
    dc_gain : ndarray, shape (n_c, n_ch)
        Exact static gains ``D - C A^-1 B`` (nan if that closed loop is unstable).
    peak_gain, peak_frequency : ndarray, shape (n_c, n_ch)
        :math:`\\|G\\|_\\infty` and where it is reached [rad/s].
    stable : ndarray of bool, shape (n_c,)
    closed_loop_poles : tuple of ndarray
    """

    omega: np.ndarray
    controllers: tuple[str, ...]
    channels: tuple[tuple[str, str], ...]
    units: tuple[str, ...]
    response: np.ndarray
    dc_gain: np.ndarray
    peak_gain: np.ndarray
    peak_frequency: np.ndarray
    stable: np.ndarray
    closed_loop_poles: tuple[np.ndarray, ...]

    def _index(self, controller: str, inp: str, out: str) -> tuple[int, int]:
        try:
            return self.controllers.index(controller), self.channels.index((inp, out))
        except ValueError:
            raise KeyError(f"no channel {inp!r} -> {out!r} for controller {controller!r}; "
                           f"have {self.controllers} x {self.channels}") from None

    def get(self, controller: str, inp: str, out: str) -> np.ndarray:
        """The complex response of one channel, shape (n_w,)."""
        return self.response[self._index(controller, inp, out)]

    def dc(self, controller: str, inp: str, out: str) -> float:
        """The static gain of one channel."""
        return float(self.dc_gain[self._index(controller, inp, out)])

    def peak(self, controller: str, inp: str, out: str) -> tuple[float, float]:
        """``(peak gain, frequency [rad/s])`` of one channel."""
        k, c = self._index(controller, inp, out)
        return float(self.peak_gain[k, c]), float(self.peak_frequency[k, c])

    def table(self) -> str:
        """A plain-text table: DC gain, peak gain and its frequency per channel."""
        return _table_lines(self.controllers, self.channels, self.units, self.dc_gain,
                            self.peak_gain, self.peak_frequency, self.stable)


def disturbance_responses(
    *,
    design: Design | None = None,
    params: QuadArmParams | None = None,
    gains: ControllerGains | str | None = None,
    controllers: Sequence[str] = ("baseline", "dob", "dob+feedforward"),
    config: ControllerConfig | None = None,
    q1: float = -math.pi / 2,
    omega=None,
    channels: Sequence[tuple[str, str]] = DISTURBANCE_CHANNELS,
) -> DisturbanceResponses:
    r"""Closed-loop disturbance responses per controller variant.

    Parameters
    ----------
    design, params, gains, config, q1, omega
        As for :func:`loop_sensitivities`.
    controllers : sequence of str
        Variants to compare.
    channels : sequence of (input, output)
        Closed-loop input and output names (:data:`DISTURBANCE_CHANNELS` by default:
        reaction torque to attitude and position, end-effector force to position and
        attitude).

    Returns
    -------
    DisturbanceResponses

    Notes
    -----
    Static gains, by hand, for any variant with integral action in the position loop
    and the attitude loop (Tables 3 and 4), arm hanging: at rest every integrator's
    input is zero, so the position error, and (no angular acceleration) the net
    torque at the plant input, vanish.  A constant torque :math:`\tau_{dis}` is then
    cancelled by the command (:math:`\tau_{cmd} = -\tau_{dis}`), leaving no tilt and no
    position error: all ``tau_*_dis`` channels have DC gain 0 (a zero at the origin).
    A constant force :math:`F` must be held by tilting the thrust:
    :math:`\theta = -F_x/(m g)`, :math:`\phi = F_y/(m g)` with :math:`m` the total
    mass (:math:`\delta\dot v = g\,\delta\text{tilt} + F/m` with the torque command
    cancelling the force's moment), and no position error.

    Examples
    --------
    >>> r = disturbance_responses(controllers=("baseline",))
    >>> abs(r.dc("baseline", "fe_y", "y")) < 1e-9
    True
    """
    params, gains, config = resolve_design(design, params, gains, config)
    w = _grid(omega)
    channels = _check_channels(channels)
    ctrls = [_controller(params, gains, c, config) for c in controllers]
    resp, dc, _, peak, w_peak, stable, _, poles, _ = _channel_responses(ctrls, channels, q1, w)
    return DisturbanceResponses(
        omega=w, controllers=tuple(controllers), channels=channels,
        units=tuple(_channel_unit(i, o) for i, o in channels), response=frozen(resp),
        dc_gain=frozen(dc), peak_gain=frozen(peak), peak_frequency=frozen(w_peak),
        stable=frozen(stable), closed_loop_poles=tuple(frozen(p) for p in poles))


# --------------------------------------------------------------------------------------
# Noise sensitivity
# --------------------------------------------------------------------------------------
def _without_observer(variant: str) -> str:
    return {"dob": "baseline", "dob+feedforward": "feedforward"}.get(variant, variant)


def _with_observer(variant: str) -> str:
    return {"baseline": "dob", "feedforward": "dob+feedforward"}.get(variant, variant)


@dataclass(frozen=True, eq=False)
class NoiseSensitivity:
    r"""Closed-loop maps from measurement noise to the torque commands.

    Axis 0 of the arrays is :attr:`controllers`: the variant without the observer,
    then with it.

    Attributes
    ----------
    omega : ndarray, shape (n_w,)
        Frequencies [rad/s].
    controllers : tuple of str
        ``(without observer, with observer)``, e.g. ``("baseline", "dob")``.
    derivative : str
        Derivative placement.
    channels : tuple of (str, str)
        ``(noise input, torque command)``; noise is added to the measurement the
        controller reads (``<state>_meas = <state> + <state>_noise``).
    units : tuple of str
        Unit of each channel's gain (``N m/(rad/s)`` for gyro noise).
    response : ndarray, shape (2, n_ch, n_w)
        Complex frequency responses.
    high_frequency_gain : ndarray, shape (2, n_ch)
        The exact limit :math:`\omega\to\infty` (the closed loop's feed-through),
        defined whatever the stability.  Derivation, per axis with inertia
        :math:`J_n` and bandwidth :math:`g` of the observer, :math:`k_p, k_d` of the
        attitude PID, :math:`k_{d,x}` of the position PID and :math:`\tau_f` of the
        derivative filter (the plant is strictly proper, so only the controller's
        static paths survive):

        * gyro noise: :math:`-k_d` without the observer; with it
          :math:`\tau_{cmd} = \frac{s+g}{s}\tau_{des} - g J_n\,\omega_{meas}`
          (from :math:`\tau_{cmd} = \tau_{des} - Q(J_n s\,\omega_{meas} - \tau_{cmd})`,
          :math:`Q = g/(s+g)`), so :math:`-(k_d + g J_n)`.  The same for both
          derivative placements: either way the derivative acts on the gyro rate;
        * angle noise: :math:`-k_p` (both placements, with or without observer:
          the derivative on the error differentiates the *command*, not the angle);
        * velocity noise ``vx`` -> pitch torque: the position PID's :math:`-k_{d,x}`
          through :math:`\theta_d = \ddot x_d/g` and the attitude PID's feed-through
          from :math:`\theta_d`: :math:`-\frac{k_{d,x}}{g}(k_p + k_d/\tau_f)` with the
          derivative on the error, :math:`-\frac{k_{d,x}}{g}k_p` on the measurement
          (``vy`` -> roll: :math:`+\frac{k_{d,y}}{g}(\dots)`, since
          :math:`\phi_d = -\ddot y_d/g`).
    dc_gain : ndarray, shape (2, n_ch)
        Static gains (nan if unstable).
    peak_gain, peak_frequency : ndarray, shape (2, n_ch)
        :math:`\|G\|_\infty` (nan if unstable) and its frequency [rad/s].
    stable : ndarray of bool, shape (2,)
    """

    omega: np.ndarray
    controllers: tuple[str, str]
    derivative: str
    channels: tuple[tuple[str, str], ...]
    units: tuple[str, ...]
    response: np.ndarray
    high_frequency_gain: np.ndarray
    dc_gain: np.ndarray
    peak_gain: np.ndarray
    peak_frequency: np.ndarray
    stable: np.ndarray
    _models: tuple = dataclasses.field(repr=False, default=())
    _poles: tuple = dataclasses.field(repr=False, default=())
    _select: tuple = dataclasses.field(repr=False, default=())

    @property
    def magnitude(self) -> np.ndarray:
        """``abs(response)``, shape (2, n_ch, n_w)."""
        return np.abs(self.response)

    def rms(self, density, bandwidth: float) -> np.ndarray:
        r"""RMS torque command for band-limited white measurement noise.

        .. math::

            \sigma_\tau = n\,\sqrt{\int_0^{B} |G(j 2\pi f)|^2\,df}
            = n\,\sqrt{\frac{1}{2\pi}\int_0^{2\pi B} |G(j\omega)|^2\,d\omega},

        for noise with a flat one-sided amplitude spectral density :math:`n` up to
        :math:`B` and none above.

        Parameters
        ----------
        density : float or array_like, shape (n_ch,)
            One-sided amplitude spectral density of each channel's noise input, in its
            unit per :math:`\sqrt{\text{Hz}}`: rad/s/√Hz for gyro noise, rad/√Hz for
            angles, m/s/√Hz for velocities.
        bandwidth : float
            Noise bandwidth :math:`B` [Hz] (e.g. the gyro's output data rate / 2).

        Returns
        -------
        ndarray, shape (2, n_ch)
            RMS of each torque command [N m] (nan for an unstable closed loop).

        Notes
        -----
        Integrated by the trapezoidal rule on 4000 log-spaced points from
        :math:`10^{-8}\cdot 2\pi B` to :math:`2\pi B` plus 25 across each closed-loop
        pole with damping < 0.5, and :math:`|G(0)|^2` below.
        """
        n = np.broadcast_to(np.asarray(density, dtype=float), (len(self.channels),))
        if not (np.all(np.isfinite(n)) and np.all(n >= 0)):
            raise ValueError(f"density = {density!r}: must be finite and >= 0 [unit/sqrt(Hz)]")
        B = float(bandwidth)
        if not (math.isfinite(B) and B > 0):
            raise ValueError(f"bandwidth = {bandwidth!r}: must be a finite frequency > 0 [Hz]")
        wB = 2 * math.pi * B
        out = np.full((len(self.controllers), len(self.channels)), math.nan)
        for k, (model, poles) in enumerate(zip(self._models, self._poles, strict=True)):
            if not self.stable[k]:
                continue
            w = np.geomspace(1e-8 * wB, wB, 4000)
            bands = [w]
            for p in poles:
                if p.imag > 0 and -p.real / abs(p) < 0.5 and abs(p) < wB:
                    z = max(-p.real / abs(p), 1e-6)
                    bands.append(abs(p) * (1 + z * np.linspace(-6, 6, 25)))
            w = np.unique(np.concatenate(bands))
            w = w[(w > 0) & (w <= wB)]
            G = model.response(w)
            G0 = model.dc()
            for c, (o, i) in enumerate(self._select):
                power = np.trapezoid(np.abs(G[:, o, i]) ** 2, w) + G0[o, i] ** 2 * w[0]
                out[k, c] = n[c] * math.sqrt(power / (2 * math.pi))
        return out

    def table(self) -> str:
        """A plain-text table: DC, peak and high-frequency gain per channel."""
        return _table_lines(self.controllers, self.channels, self.units, self.dc_gain,
                            self.peak_gain, self.peak_frequency, self.stable,
                            extra=("HF gain", self.high_frequency_gain))


def noise_sensitivity(
    *,
    design: Design | None = None,
    params: QuadArmParams | None = None,
    gains: ControllerGains | str | None = None,
    controller: str | None = None,
    config: ControllerConfig | None = None,
    q1: float = -math.pi / 2,
    omega=None,
    channels: Sequence[tuple[str, str]] = NOISE_CHANNELS,
) -> NoiseSensitivity:
    r"""Measurement noise to torque commands, without and with the observer.

    Parameters
    ----------
    design, params, gains, config, q1, omega
        As for :func:`loop_sensitivities`.
    controller : str, optional
        A variant (the design's, else ``"dob"``); the result holds it and its
        counterpart with the observer toggled (``"dob"`` -> ``("baseline", "dob")``).
    channels : sequence of (noise input, output)
        :data:`NOISE_CHANNELS` by default: gyro, angle and horizontal-velocity noise to
        the torque command of the same axis.

    Returns
    -------
    NoiseSensitivity

    Examples
    --------
    >>> r = noise_sensitivity()
    >>> r.controllers
    ('baseline', 'dob')
    >>> r.high_frequency_gain[:, 1].round(6)      # wy_noise -> tau_y_cmd [N m/(rad/s)]
    array([-8.  , -8.21])
    """
    params, gains, config = resolve_design(design, params, gains, config)
    controller = controller or (design.controller if design is not None else "dob")
    if controller not in VARIANTS:
        raise ValueError(f"controller = {controller!r}: must be one of {', '.join(VARIANTS)}")
    w = _grid(omega)
    channels = _check_channels(channels)
    pair = (_without_observer(controller), _with_observer(controller))
    ctrls = [_controller(params, gains, c, config) for c in pair]
    resp, dc, hf, peak, w_peak, stable, models, poles, sel = _channel_responses(
        ctrls, channels, q1, w)
    return NoiseSensitivity(
        omega=w, controllers=pair, derivative=ctrls[0].config.derivative, channels=channels,
        units=tuple(_channel_unit(i, o) for i, o in channels), response=frozen(resp),
        high_frequency_gain=frozen(hf), dc_gain=frozen(dc), peak_gain=frozen(peak),
        peak_frequency=frozen(w_peak), stable=frozen(stable), _models=tuple(models),
        _poles=tuple(poles), _select=tuple(sel))


# --------------------------------------------------------------------------------------
# Ms, Mt over points, variants, gain tables and derivative placements
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SensitivityRow:
    """One analysis point of one closed loop.

    Attributes
    ----------
    gains, derivative, controller, point : str
    stable : bool
        The closed loop is asymptotically stable (all peaks nan otherwise).
    unstable_poles : int
        Closed-loop poles with ``Re >= 0`` (within tolerance).
    max_pole_real : float
        Largest real part of the closed-loop poles [1/s].
    Ms, w_Ms, Mt, w_Mt : float
        Peaks of S and T [-] and their frequencies [rad/s].
    """

    gains: str
    derivative: str
    controller: str
    point: str
    stable: bool
    unstable_poles: int
    max_pole_real: float
    Ms: float
    w_Ms: float
    Mt: float
    w_Mt: float

    @property
    def gain_margin_bound(self) -> float:
        """Guaranteed gain-increase margin :math:`M_s/(M_s-1)` [-]."""
        return math.inf if self.Ms <= 1 else self.Ms / (self.Ms - 1)

    @property
    def phase_margin_bound(self) -> float:
        """Guaranteed phase margin :math:`2\\arcsin(1/(2M_s))` [deg]."""
        if math.isnan(self.Ms):
            return math.nan
        return math.degrees(2 * math.asin(min(1.0, 1 / (2 * self.Ms))))


@dataclass(frozen=True)
class SensitivityTable:
    """:math:`M_s, M_t` for every combination asked for; :meth:`table` prints them."""

    rows: tuple[SensitivityRow, ...]

    def get(self, gains: str, derivative: str, controller: str, point: str) -> SensitivityRow:
        """The row of one combination."""
        for r in self.rows:
            if (r.gains, r.derivative, r.controller, r.point) == (gains, derivative,
                                                                    controller, point):
                return r
        raise KeyError(f"no row for gains={gains!r}, derivative={derivative!r}, "
                       f"controller={controller!r}, point={point!r}")

    def table(self) -> str:
        """A plain-text table, one line per point; unstable loops say so."""
        head = f"{'gains':<12} {'derivative':<12} {'controller':<16} {'point':<6} " \
               f"{'Ms':>7} {'w_Ms':>8} {'Mt':>7} {'w_Mt':>8} {'GM>=':>7} {'PM>=':>7}"
        lines = [head, "-" * len(head)]
        for r in self.rows:
            lead = f"{r.gains:<12} {r.derivative:<12} {r.controller:<16} {r.point:<6} "
            if r.stable:
                lines.append(lead + f"{r.Ms:>7.3f} {r.w_Ms:>8.3g} {r.Mt:>7.3f} "
                             f"{r.w_Mt:>8.3g} {r.gain_margin_bound:>7.3f} "
                             f"{r.phase_margin_bound:>6.1f}°")
            else:
                lines.append(lead + f"UNSTABLE: {r.unstable_poles} closed-loop poles with "
                             f"Re >= 0 (max Re = {r.max_pole_real:+.3f} 1/s)")
        return "\n".join(lines)


def sensitivity_table(
    *,
    params: QuadArmParams | None = None,
    gains: Sequence[ControllerGains | str] = ("paper-hover", "paper-force"),
    controllers: Sequence[str] = ("baseline", "dob", "dob+feedforward"),
    derivatives: Sequence[str] = ("error", "measurement"),
    points: Sequence[str] = tuple(ANALYSIS_POINTS),
    config: ControllerConfig | None = None,
    q1: float = -math.pi / 2,
    omega=None,
) -> SensitivityTable:
    """:math:`M_s, M_t` per analysis point, variant, gain set and derivative placement.

    Parameters
    ----------
    params, q1, omega
        As for :func:`loop_sensitivities`.
    gains : sequence of ControllerGains or str
        Gain sets; preset names label their rows, others are labelled ``gains[i]``.
    controllers, derivatives, points : sequence of str
        Variants, derivative placements (``ControllerConfig.derivative``) and analysis
        points.
    config : ControllerConfig, optional
        Other structural choices; its ``derivative`` is replaced by each of
        ``derivatives``.

    Returns
    -------
    SensitivityTable
        One :class:`SensitivityRow` per combination; rows of an unstable closed loop
        carry ``stable=False``, the count of unstable poles and nan peaks.
    """
    w = _grid(omega)
    base = config or ControllerConfig()
    rows = []
    for j, g in enumerate(gains):
        label = g if isinstance(g, str) else f"gains[{j}]"
        for d in derivatives:
            cfg = dataclasses.replace(base, derivative=d)
            for c in controllers:
                ctrl = _controller(params, g, c, cfg)
                closed = closed_loop(ctrl=ctrl, q1=q1)
                poles = closed.poles()
                stable = is_stable(poles)
                n_bad = unstable_count(poles)
                for p in points:
                    if stable:
                        r = _loop_sensitivity(ctrl, p, LOOP_OUTPUTS[p], q1, w, closed, poles)
                        peaks = (r.Ms, r.w_Ms, r.Mt, r.w_Mt)
                    else:
                        if p not in ANALYSIS_POINTS:
                            raise ValueError(f"point = {p!r}: must be one of "
                                             f"{', '.join(ANALYSIS_POINTS)}")
                        peaks = (math.nan,) * 4
                    rows.append(SensitivityRow(label, d, c, p, stable, n_bad,
                                               float(poles.real.max()), *peaks))
    return SensitivityTable(tuple(rows))
