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
    discrete_dynamics_grid,
    dynamics_grid,
    frozen,
    is_stable,
    peaks,
    state_space_response,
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
    "SENSOR_NOISE_INPUTS",
    "SENSOR_NOISE_CHANNELS",
    "SENSOR_NOISE_OUTPUTS",
    "SensorNoise",
    "sensor_noise",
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
    "wx_gyro": "rad/s", "wy_gyro": "rad/s", "wz_gyro": "rad/s",
    "fx_acc": "m/s^2", "fy_acc": "m/s^2", "fz_acc": "m/s^2", "psi_heading": "rad",
    "x_fix": "m", "y_fix": "m", "z_fix": "m", "q1_enc": "rad",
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



def _responses_on_grid(loop, w: np.ndarray, at: np.ndarray):
    """L, P, S, T and CS at the grid points ``at`` of ``w`` (``loop(w)`` gives L and P),
    and S and T on the whole grid (the peak search's starting points)."""
    L_w, P_w = loop(w)
    S_w = 1.0 / (1.0 + L_w)
    T_w = L_w * S_w
    L, P, S, T = L_w[at], P_w[at], S_w[at], T_w[at]
    with np.errstate(divide="ignore", invalid="ignore"):
        CS = T / P
    return L, P, S, T, CS, S_w, T_w


def _peaks(loop, w, S_w, T_w, s_ends, t_ends) -> tuple[float, float, float, float]:
    """M_s, its frequency, M_t, its frequency: :func:`_sup` of |S| and |T| from the grid
    values, with the ends' exact values ``s_ends`` / ``t_ends`` (omega -> 0, the top)."""
    Ms, w_Ms = _sup(lambda x: 1.0 / (1.0 + loop(x)[0]), w, S_w, s_ends)
    Mt, w_Mt = _sup(lambda x: (lambda Lx: Lx / (1.0 + Lx))(loop(x)[0]), w, T_w, t_ends)
    return Ms, w_Ms, Mt, w_Mt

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
    dt : float
        0 for the continuous loop; for a sampled design the period of the discrete loop
        [s]: the arrays are then :math:`L(e^{j\omega\,dt})`, ... on :attr:`omega` up to the
        Nyquist frequency :math:`\pi/dt`, :attr:`closed_loop_poles` are in the z-plane
        (stable inside the unit circle), and a peak at ``w = pi/dt`` is the z = -1 end.
    definition : str
        Which loop the arrays are of: ``"continuous"``, ``"sampled"`` (single rate,
        exact), ``"lifted"`` (a position point of a multi-rate loop: lifted over the
        position period, exact there). An attitude point of a multi-rate loop is
        periodic and refused (its exact :math:`M_s` is
        ``design.margins(point).max_sensitivity``).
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
    dt: float = 0.0
    definition: str = "continuous"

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
                      poles: np.ndarray, loop_options: dict | None = None) -> LoopSensitivity:
    if point not in ANALYSIS_POINTS:
        raise ValueError(f"point = {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    ctrl_side, plant_side = ANALYSIS_POINTS[point]
    opened = Channels.of(closed_loop(ctrl=ctrl, q1=q1, open_at=point, **(loop_options or {})),
                             [ctrl_side, output], [plant_side])

    def loop(w):
        G = opened.response(w)
        return -G[:, 0, 0], G[:, 1, 0]

    stable = is_stable(poles)
    w, at = _search_grid(omega, poles)
    L, P, S, T, CS, S_w, T_w = _responses_on_grid(loop, w, at)
    Ms = w_Ms = Mt = w_Mt = math.nan
    if stable:
        # Exact ends: omega -> 0 from the (stable) closed loop, omega -> inf from D.
        G0 = float(Channels.of(closed, [ctrl_side], [f"{point}_dis"]).dc()[0, 0])
        S_inf = 1.0 / (1.0 - float(opened.D[0, 0]))
        Ms, w_Ms, Mt, w_Mt = _peaks(loop, w, S_w, T_w, (abs(1.0 + G0), abs(S_inf)),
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
    output = output or LOOP_OUTPUTS.get(point, "")
    options = {}
    if design is not None and design.digital.sampled:
        return _sampled_loop_sensitivity(ctrl, design, point, output, q1, omega)
    if design is not None and design.digital.uses_estimators:
        from qarm_ctrl.controller.digital import DigitalConfig

        options = {"digital": DigitalConfig(estimation="estimators"),
                   "sensors": design.sensors, "estimators": design.estimators}
    closed = closed_loop(ctrl=ctrl, q1=q1, **options)
    return _loop_sensitivity(ctrl, point, output, q1, _grid(omega), closed, closed.poles(),
                             options)


def _sampled_loop_sensitivity(ctrl: PaperController, design: Design, point: str,
                              output: str, q1: float, omega) -> LoopSensitivity:
    """:func:`loop_sensitivities` of a sampled design: on the discrete loop that
    :func:`~qarm_ctrl.controller.loops.loop_transfer` opens at the held command."""
    from qarm_ctrl.analysis.sampled import sampled_stability
    from qarm_ctrl.controller.digital import rate_group
    from qarm_ctrl.controller.loops import estimator_loop_is_lti, loop_dt, sampled_loop
    from qarm_ctrl.controller.wiring import closed_loop_wiring, controller_side

    if point not in ANALYSIS_POINTS:
        raise ValueError(f"point = {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    digital = design.digital
    sensing = ({"sensors": design.sensors, "estimators": design.estimators}
               if digital.uses_estimators else {})
    if digital.uses_estimators:
        lti, period, hold = estimator_loop_is_lti(point, ctrl, digital, design.sensors, q1)
        if not lti:
            raise ValueError(
                f"point = {point!r}: the sampled loop with the estimators repeats every "
                f"{period} base ticks while the command is held for {hold}: opened there it "
                "is periodic and has no sensitivity function S(z); its exact M_s against a "
                "constant complex gain is design.margins(point).max_sensitivity")
    ctrl_side, plant_side = ANALYSIS_POINTS[point]
    group_is_attitude = rate_group(closed_loop_wiring(ctrl, plant="linear", q1=q1).producer(
        ctrl_side)[0].name) == "attitude"
    if digital.multirate and group_is_attitude:
        raise ValueError(
            f"point = {point!r}: an attitude point of a multi-rate loop (digital."
            f"attitude_rate {digital.attitude_rate:g} Hz, digital.position_rate "
            f"{digital.position_rate:g} Hz) is periodic over the position period and has "
            "no sensitivity function S(z); its exact M_s against a constant complex gain "
            "is design.margins(point).max_sensitivity")
    definition = "lifted" if digital.multirate else "sampled"
    opened_loop = sampled_loop(ctrl, digital, q1=q1, open_at=point, **sensing)
    dt = loop_dt(opened_loop)
    read = controller_side(point, opened_loop.outputs)
    if output not in opened_loop.outputs:
        raise ValueError(f"output = {output!r}: the loop has no such output")
    sub = opened_loop.select([read, output], [plant_side])
    A, B, C, D = sub.A, sub.B, sub.C, sub.D
    closed = sampled_loop(ctrl, digital, q1=q1, **sensing)
    poles = np.linalg.eigvals(closed.A) if closed.A.size else np.zeros(0, complex)
    stable = sampled_stability(poles, dt)[0]
    nyquist = math.pi / dt
    if omega is None:
        w_user = np.geomspace(1e-3, nyquist, 2000)
    else:
        w_user = check_omega(omega)
        if w_user.max() > nyquist * (1 + 1e-12):
            raise ValueError(f"omega: must not exceed the sampled loop's Nyquist frequency "
                             f"pi/dt = {nyquist:.6g} rad/s (dt = {dt:g} s)")
    w_user = frozen(w_user)

    def loop(w):
        G = state_space_response(A, B, C, D, s=np.exp(1j * np.asarray(w) * dt))
        return -G[:, 0, 0], G[:, 1, 0]

    # a grid across the loop's dynamics (its z-poles mapped to s = log(z)/dt), to pi/dt
    w = discrete_dynamics_grid(poles, dt, include=w_user)
    at = np.searchsorted(w, w_user)
    L, P, S, T, CS, S_w, T_w = _responses_on_grid(loop, w, at)
    Ms = w_Ms = Mt = w_Mt = math.nan
    if stable:
        # z = 1 from the closed loop (L may have poles there): S(1) = 1 + G0 with G0 the
        # closed loop's controller side <- <point>_dis at z = 1
        cl = closed.select([read], [f"{point}_dis"])
        n = cl.A.shape[0]
        G0 = float((cl.D + cl.C @ np.linalg.solve(np.eye(n) - cl.A, cl.B))[0, 0]) if n \
            else float(cl.D[0, 0])
        Ms, w_Ms, Mt, w_Mt = _peaks(loop, w, S_w, T_w, (abs(1.0 + G0), 0.0), (abs(G0), 0.0))
    return LoopSensitivity(
        point=point, output=output, controller=ctrl.variant,
        derivative=ctrl.config.derivative, omega=w_user, L=frozen(L), S=frozen(S),
        T=frozen(T), P=frozen(P), PS=frozen(P * S), CS=frozen(CS), stable=stable,
        closed_loop_poles=frozen(poles), Ms=Ms, w_Ms=w_Ms, Mt=Mt, w_Mt=w_Mt, dt=dt,
        definition=definition)


# --------------------------------------------------------------------------------------
# Closed-loop channel responses (shared by the disturbance and noise results)
# --------------------------------------------------------------------------------------
def _channel_responses(ctrls: Sequence[PaperController], channels, q1, omega, loop=None):
    """Per controller: response (n_ch, n_w), DC, feed-through, peaks, stability;
    ``loop(ctrl)`` builds the closed loop (:func:`closed_loop` by default)."""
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
        sys = closed_loop(ctrl=ctrl, q1=q1) if loop is None else loop(ctrl)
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
    sensor_density, sensor_bandwidth : tuple of float or None
        For a design whose controller reads the estimators: each channel's noise density
        from the design's suite [unit/√Hz] and its sensor's Nyquist frequency [Hz], the
        defaults of :meth:`rms` (``None`` otherwise).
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
    sensor_density: tuple | None = None
    sensor_bandwidth: tuple | None = None

    @property
    def magnitude(self) -> np.ndarray:
        """``abs(response)``, shape (2, n_ch, n_w)."""
        return np.abs(self.response)

    def rms(self, density=None, bandwidth=None) -> np.ndarray:
        r"""RMS output for band-limited white measurement noise.

        .. math::

            \sigma_\tau = n\,\sqrt{\int_0^{B} |G(j 2\pi f)|^2\,df}
            = n\,\sqrt{\frac{1}{2\pi}\int_0^{2\pi B} |G(j\omega)|^2\,d\omega},

        for noise with a flat one-sided amplitude spectral density :math:`n` up to
        :math:`B` and none above.

        Parameters
        ----------
        density : float or array_like, shape (n_ch,), optional
            One-sided amplitude spectral density of each channel's noise input, in its
            unit per :math:`\sqrt{\text{Hz}}`: rad/s/√Hz for gyro noise, rad/√Hz for
            angles, m/s/√Hz for velocities.  For sensor channels (a design reading the
            estimators) the suite's own densities by default
            (:attr:`sensor_density`).
        bandwidth : float or array_like, shape (n_ch,), optional
            Noise bandwidth :math:`B` [Hz] (e.g. the gyro's output data rate / 2); for
            sensor channels each sensor's Nyquist frequency by default
            (:attr:`sensor_bandwidth`).

        Returns
        -------
        ndarray, shape (2, n_ch)
            RMS of each output [its unit] (nan for an unstable closed loop).

        Notes
        -----
        Integrated by the trapezoidal rule on 4000 log-spaced points from
        :math:`10^{-8}\cdot 2\pi B` to :math:`2\pi B` plus 25 across each closed-loop
        pole with damping < 0.5, and :math:`|G(0)|^2` below.
        """
        if density is None or bandwidth is None:
            if self.sensor_density is None:
                raise ValueError("density, bandwidth: give both (the channels are not a "
                                 "suite's sensor channels, which would supply them)")
            density = self.sensor_density if density is None else density
            bandwidth = self.sensor_bandwidth if bandwidth is None else bandwidth
        n = np.broadcast_to(np.asarray(density, dtype=float), (len(self.channels),))
        if not (np.all(np.isfinite(n)) and np.all(n >= 0)):
            raise ValueError(f"density = {density!r}: must be finite and >= 0 [unit/sqrt(Hz)]")
        Bs = np.broadcast_to(np.asarray(bandwidth, dtype=float), (len(self.channels),))
        if not (np.all(np.isfinite(Bs)) and np.all(Bs > 0)):
            raise ValueError(f"bandwidth = {bandwidth!r}: must be a finite frequency > 0 [Hz]")
        out = np.full((len(self.controllers), len(self.channels)), math.nan)
        for k, (model, poles) in enumerate(zip(self._models, self._poles, strict=True)):
            if not self.stable[k]:
                continue
            for B in np.unique(Bs):
                power = _band_power(model, poles, 2 * math.pi * float(B))
                for c, (o, i) in enumerate(self._select):
                    if Bs[c] == B:
                        out[k, c] = n[c] * math.sqrt(power[o, i])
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
    channels: Sequence[tuple[str, str]] | None = None,
) -> NoiseSensitivity:
    r"""Measurement noise to torque commands, without and with the observer.

    With a ``design`` whose controller reads the estimators (``digital.estimation =
    "estimators"``) the noise enters at the sensors, through the estimators' linear
    blocks (the continuous loop of :func:`~qarm_ctrl.controller.loops.closed_loop`
    with the estimators): the channels are the sensors' noise inputs
    (:data:`SENSOR_NOISE_CHANNELS` by default) and :meth:`NoiseSensitivity.rms` takes
    the suite's densities and Nyquist frequencies by default.  Such a design with a
    sampled controller is refused: its loop is periodic, without a frequency response;
    its RMS per sensor is :func:`sensor_noise`'s.  (A sampled design reading the true
    state is analysed on the continuous loop.)

    Parameters
    ----------
    design, params, gains, config, q1, omega
        As for :func:`loop_sensitivities`.
    controller : str, optional
        A variant (the design's, else ``"dob"``); the result holds it and its
        counterpart with the observer toggled (``"dob"`` -> ``("baseline", "dob")``).
    channels : sequence of (noise input, output), optional
        :data:`NOISE_CHANNELS` by default: gyro, angle and horizontal-velocity noise to
        the torque command of the same axis (with the estimators:
        :data:`SENSOR_NOISE_CHANNELS`).

    Returns
    -------
    NoiseSensitivity

    Raises
    ------
    ValueError
        For a design reading the estimators with a sampled controller
        (``digital.attitude_rate > 0``: use :func:`sensor_noise`), an unknown
        ``controller`` or channel.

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
    estimated = design is not None and design.digital.uses_estimators
    if estimated and design.digital.sampled:
        raise ValueError(
            f"design: digital.attitude_rate = {design.digital.attitude_rate:g} Hz with "
            "digital.estimation = 'estimators': noise_sensitivity analyses the continuous "
            "loop, not this sampled one (periodic with the sensors' cycles, it has no "
            "frequency response); use sensor_noise(design) for its exact RMS per sensor, "
            "or digital.attitude_rate = 0 for the continuous loop")
    w = _grid(omega)
    if channels is None:
        channels = SENSOR_NOISE_CHANNELS if estimated else NOISE_CHANNELS
    channels = _check_channels(channels)
    pair = (_without_observer(controller), _with_observer(controller))
    ctrls = [_controller(params, gains, c, config) for c in pair]
    loop, density, bandwidth = None, None, None
    if estimated:
        from qarm_ctrl.controller.digital import DigitalConfig

        def loop(ctrl):
            return closed_loop(ctrl=ctrl, q1=q1, digital=DigitalConfig(estimation="estimators"),
                               sensors=design.sensors, estimators=design.estimators)

        dens = {f"{k}_noise": v for k, v in design.sensors.noise_densities().items()}
        nyq = {u: getattr(design.sensors, k).rate / 2
               for k, ins in SENSOR_NOISE_INPUTS.items() for u in ins}
        if all(i in dens for i, _ in channels):
            density = tuple(dens[i] for i, _ in channels)
            bandwidth = tuple(nyq[i] for i, _ in channels)
    resp, dc, hf, peak, w_peak, stable, models, poles, sel = _channel_responses(
        ctrls, channels, q1, w, loop)
    return NoiseSensitivity(
        omega=w, controllers=pair, derivative=ctrls[0].config.derivative, channels=channels,
        units=tuple(_channel_unit(i, o) for i, o in channels), response=frozen(resp),
        high_frequency_gain=frozen(hf), dc_gain=frozen(dc), peak_gain=frozen(peak),
        peak_frequency=frozen(w_peak), stable=frozen(stable), _models=tuple(models),
        _poles=tuple(poles), _select=tuple(sel), sensor_density=density,
        sensor_bandwidth=bandwidth)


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


# --------------------------------------------------------------------------------------
# Sensor noise through the estimators
# --------------------------------------------------------------------------------------
#: Each sensor's noise inputs in the loop with the estimators: the sensors' own outputs
#: (docs/sensing.md, "Signals") plus ``_noise``.
SENSOR_NOISE_INPUTS = {
    "gyro": ("wx_gyro_noise", "wy_gyro_noise", "wz_gyro_noise"),
    "accel": ("fx_acc_noise", "fy_acc_noise", "fz_acc_noise"),
    "position": ("x_fix_noise", "y_fix_noise", "z_fix_noise"),
    "heading": ("psi_heading_noise",),
    "encoder": ("q1_enc_noise",),
}
#: Default channels of :func:`noise_sensitivity` for a design reading the estimators:
#: (sensor noise input, command) through the estimators.
SENSOR_NOISE_CHANNELS = (
    ("wx_gyro_noise", "tau_x_cmd"), ("wy_gyro_noise", "tau_y_cmd"),
    ("wz_gyro_noise", "tau_z_cmd"), ("fy_acc_noise", "tau_x_cmd"),
    ("fx_acc_noise", "tau_y_cmd"), ("fz_acc_noise", "T_cmd"),
    ("psi_heading_noise", "tau_z_cmd"), ("y_fix_noise", "tau_x_cmd"),
    ("x_fix_noise", "tau_y_cmd"), ("z_fix_noise", "T_cmd"),
)
#: Default outputs of :func:`sensor_noise`: the commands and the position.
SENSOR_NOISE_OUTPUTS = ("T_cmd", "tau_x_cmd", "tau_y_cmd", "tau_z_cmd", "x", "y", "z")


def _sample_std(suite) -> dict[str, float]:
    """Each noise input's standard deviation per sample of its sensor."""
    from qarm_ctrl.sensing.sensors import white_noise_std

    g = white_noise_std(suite.gyro.noise_density, suite.gyro.rate)
    a = white_noise_std(suite.accel.noise_density, suite.accel.rate)
    out = {f"w{c}_gyro_noise": g for c in "xyz"}
    out.update({f"f{c}_acc_noise": a for c in "xyz"})
    out.update({"x_fix_noise": suite.position.noise_horizontal,
                "y_fix_noise": suite.position.noise_horizontal,
                "z_fix_noise": suite.position.noise_vertical,
                "psi_heading_noise": suite.heading.noise,
                "q1_enc_noise": suite.encoder.lsb / math.sqrt(12.0)})
    return out


def _band_power(model: Channels, poles: np.ndarray, wB: float) -> np.ndarray:
    r""":math:`\frac{1}{2\pi}\int_0^{\omega_B}|G(j\omega)|^2 d\omega` of every channel,
    shape (n_out, n_in): the trapezoidal rule on 4000 log-spaced points from
    :math:`10^{-8}\omega_B` to :math:`\omega_B` plus 25 across each closed-loop pole with
    damping < 0.5 below :math:`\omega_B`, and :math:`|G(0)|^2` below the first point."""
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
    power = np.trapezoid(np.abs(G) ** 2, w, axis=0) + np.abs(G0) ** 2 * w[0]
    return power / (2 * math.pi)


def _periodic_mean_square(ticks, var: np.ndarray) -> tuple[np.ndarray, float]:
    r"""Time-averaged mean square of the outputs of a periodic discrete loop driven by
    white noise, in its periodic steady state, and the loop's spectral radius.

    ``ticks``: one ``(A, B, C, D)`` per base tick of the period; ``var``: the variance of
    each input per tick.  :math:`P_{k+1} = A_k P_k A_k^T + B_k \Sigma B_k^T`; the
    periodic solution from :math:`P_0 = \Phi P_0 \Phi^T + Q` (:math:`\Phi` the period's
    monodromy, :math:`Q` the covariance one period builds from rest), then
    :math:`E[y_k^2] = \mathrm{diag}(C_k P_k C_k^T + D_k \Sigma D_k^T)` averaged over the
    period."""
    from scipy.linalg import solve_discrete_lyapunov

    n = ticks[0][0].shape[0]
    P = np.zeros((n, n))
    Phi = np.eye(n)
    for A, B, _, _ in ticks:
        P = A @ P @ A.T + (B * var) @ B.T
        Phi = A @ Phi
    rho = float(np.abs(np.linalg.eigvals(Phi)).max()) if n else 0.0
    if rho >= 1.0:
        return np.full(ticks[0][2].shape[0], math.nan), rho
    P = solve_discrete_lyapunov(Phi, P)
    P = (P + P.T) / 2
    ms = np.zeros(ticks[0][2].shape[0])
    for A, B, C, D in ticks:
        ms += np.einsum("ij,jk,ik->i", C, P, C) + np.einsum("ij,j,ij->i", D, var, D)
        P = A @ P @ A.T + (B * var) @ B.T
    return ms / len(ticks), rho


@dataclass(frozen=True, eq=False)
class SensorNoise:
    r"""The sensors' white noise through the estimators to the commands and the position.

    For a design with ``digital.estimation = "estimators"``: the noise enters where it
    does on the vehicle, at each sensor's own output (``wy_gyro_noise``, ``fx_acc_noise``,
    ``psi_heading_noise``, ``x_fix_noise``, ...), and reaches the commands through the
    estimators and the controller.

    Attributes
    ----------
    sensors : tuple of str
        The sensors, axis 0 of :attr:`rms` (``gyro, accel, position, heading, encoder``).
    inputs : tuple of tuple of str
        Each sensor's noise inputs.
    outputs : tuple of str
        Axis 1 of :attr:`rms`.
    units : tuple of str
        Unit of each output.
    density : dict of str -> float
        Each noise input's one-sided white-noise density [unit/√Hz]
        (:meth:`~qarm_ctrl.sensing.sensors.SensorSuite.noise_densities`).
    sample_std : dict of str -> float
        Its standard deviation per sample of its sensor [unit] (:math:`n\sqrt{f_s/2}`).
    rate : dict of str -> float
        Each sensor's sample rate [Hz].
    rms : ndarray, shape (n_sensors, n_out)
        Predicted RMS of each output from that sensor's noise alone (nan if the loop is
        unstable); ``0`` for a sensor whose noise reaches no output (the encoder: the
        analysed loop locks the joint and the controller reads no joint angle).
    dt : float
        0 for the continuous loop; else the base (IMU) period [s].
    definition : str
        How :attr:`rms` was computed.
    stable : bool
    spectral_radius : float
        Of the sampled loop over its period (nan for the continuous loop).
    omega : ndarray or None
        Frequencies [rad/s] of :attr:`response` (to the Nyquist frequency for a sampled
        loop).
    response : ndarray or None, shape (n_in, n_out, n_w)
        Frequency responses from each noise input in the loop (the sensors' inputs
        concatenated in :attr:`inputs` order, :attr:`not_in_loop` left out) to each
        output; for a sampled loop :math:`G(e^{j\omega T})`.
        ``None`` when the sampled loop is periodic (a position fix or heading slower than
        the IMU): a periodic loop has no transfer function, and :attr:`rms` comes from its
        periodic covariance instead.
    not_in_loop : tuple of str
        Noise inputs the analysed loop does not have (``q1_enc_noise``).
    """

    sensors: tuple[str, ...]
    inputs: tuple[tuple[str, ...], ...]
    outputs: tuple[str, ...]
    units: tuple[str, ...]
    density: dict
    sample_std: dict
    rate: dict
    rms: np.ndarray
    dt: float
    definition: str
    stable: bool
    spectral_radius: float
    omega: np.ndarray | None
    response: np.ndarray | None
    not_in_loop: tuple[str, ...]

    @property
    def total_rms(self) -> np.ndarray:
        """RMS of each output with every sensor's noise (independent: root sum of
        squares over :attr:`rms`), shape (n_out,)."""
        return np.sqrt(np.sum(self.rms ** 2, axis=0))

    def get(self, sensor: str, output: str) -> float:
        """The predicted RMS of ``output`` from ``sensor``'s noise alone.

        Parameters
        ----------
        sensor : str
            One of :attr:`sensors`.
        output : str
            One of :attr:`outputs`.
        """
        if sensor not in self.sensors or output not in self.outputs:
            raise KeyError(f"no ({sensor!r}, {output!r}): sensors {self.sensors}, "
                           f"outputs {self.outputs}")
        return float(self.rms[self.sensors.index(sensor), self.outputs.index(output)])

    def table(self) -> str:
        """A plain-text table: RMS of each output per sensor, and all together."""
        head = f"{'sensor':<10}" + "".join(f"{o + ' [' + u + ']':>18}"
                                           for o, u in zip(self.outputs, self.units,
                                                           strict=True))
        lines = [head, "-" * len(head)]
        for k, s in enumerate(self.sensors):
            lines.append(f"{s:<10}" + "".join(f"{v:>18.4g}" for v in self.rms[k]))
        lines.append(f"{'all':<10}" + "".join(f"{v:>18.4g}" for v in self.total_rms))
        return "\n".join(lines)


def sensor_noise(design: Design, *, outputs: Sequence[str] = SENSOR_NOISE_OUTPUTS,
                 q1: float = -math.pi / 2, omega=None) -> SensorNoise:
    r"""Each sensor's white noise, at its own output, to the commands and the position.

    For a design whose controller reads the estimators (``digital.estimation =
    "estimators"``): the loop the design runs, with the sensors' and estimators' linear
    blocks (:func:`~qarm_ctrl.controller.wiring.closed_loop_wiring` with
    ``estimators=``), the noise inputs the sensors' ``<output>_noise``, weighted by the
    suite's own densities (``design.sensors``).

    * **Continuous controller** (``digital.attitude_rate = 0``): the continuous loop;
      each sensor's noise is band-limited white, density :math:`n` up to its Nyquist
      frequency :math:`f_s/2`: :math:`\sigma_y^2 = \sum_i n_i^2\int_0^{f_s/2}
      |G_{y i}(j2\pi f)|^2 df` over the sensor's inputs :math:`i`.
    * **Sampled controller**: the sampled loop the simulation runs, tick by tick at the
      IMU rate (:func:`~qarm_ctrl.controller.loops.sampled_wiring`), each sensor's error
      a white sequence of variance :math:`\sigma^2 = n^2 f_s/2` per sample (the fix's and
      the heading's :math:`\sigma` per fix); exact: the periodic steady-state covariance
      of the loop, the mean square of each output averaged over the loop's period (the
      commands are held between base ticks, so this is their time average).

    Parameters
    ----------
    design : Design
        With ``digital.estimation = "estimators"``.
    outputs : sequence of str
        Closed-loop outputs (:data:`SENSOR_NOISE_OUTPUTS` by default).
    q1 : float
        Arm angle of the linearisation [rad].
    omega : array_like, optional
        Frequencies of :attr:`SensorNoise.response` [rad/s] (:func:`default_omega`,
        clipped to the Nyquist frequency of a sampled loop).

    Returns
    -------
    SensorNoise

    Raises
    ------
    ValueError
        If the design's controller reads the true state (``digital.estimation =
        "true-state"``: use :func:`noise_sensitivity`), or an output the loop does not
        have.
    """
    from qarm_ctrl.controller.loops import sampled_wiring
    from qarm_ctrl.controller.wiring import closed_loop_wiring

    if not isinstance(design, Design):
        raise ValueError(f"design = {design!r}: must be a Design")
    if design.controller == "mpc":
        raise ValueError("controller = 'mpc': sensor_noise analyses the PID/DOB cascade")
    if not design.digital.uses_estimators:
        raise ValueError(f"digital.estimation = {design.digital.estimation!r}: sensor_noise "
                         "needs 'estimators' (the controller reading the estimates); for "
                         "noise on the true state use noise_sensitivity")
    outputs = tuple(str(o) for o in outputs)
    if not outputs:
        raise ValueError("outputs: need at least one output")
    suite, est = design.sensors, design.estimators
    density = {f"{k}_noise": v for k, v in suite.noise_densities().items()}
    std = _sample_std(suite)
    rate = {k: float(getattr(suite, k).rate) for k in SENSOR_NOISE_INPUTS}
    sensors = tuple(SENSOR_NOISE_INPUTS)
    ctrl = design.controller_blocks()
    p = design.params
    w = _grid(omega)
    units = tuple(_unit(o) for o in outputs)
    rms = np.zeros((len(sensors), len(outputs)))
    if not design.digital.sampled:
        from qarm_ctrl.controller.digital import DigitalConfig

        sys = closed_loop(ctrl=ctrl, q1=q1, digital=DigitalConfig(estimation="estimators"),
                          sensors=suite, estimators=est)
        present = [u for s in sensors for u in SENSOR_NOISE_INPUTS[s]
                   if u in sys.input_labels]
        _check_outputs(outputs, sys.output_labels)
        model = Channels.of(sys, list(outputs), present)
        poles = sys.poles()
        stable = is_stable(poles)
        resp = np.transpose(model.response(w), (2, 1, 0))
        for k, s in enumerate(sensors):
            cols = [present.index(u) for u in SENSOR_NOISE_INPUTS[s] if u in present]
            if not cols:
                continue
            if not stable:
                rms[k] = math.nan
                continue
            power = _band_power(Channels(model.A, model.B[:, cols], model.C,
                                         model.D[:, cols]), poles, math.pi * rate[s])
            n2 = np.array([density[present[c]] ** 2 for c in cols])
            rms[k] = np.sqrt(power @ n2)
        return SensorNoise(
            sensors, tuple(SENSOR_NOISE_INPUTS[s] for s in sensors), outputs, units,
            density, std, rate, frozen(rms), 0.0,
            "continuous loop; each sensor's noise band-limited white up to its Nyquist "
            "frequency, density from the suite", stable, math.nan, w,
            frozen(resp), tuple(u for s in sensors for u in SENSOR_NOISE_INPUTS[s]
                                if u not in present))
    wiring = closed_loop_wiring(ctrl, plant="linear", q1=q1, estimators=est, suite=suite)
    sw = sampled_wiring(wiring, design.digital, sensors=suite, estimators=est, g=p.g)
    loops = sw.tick_loops()
    first = loops[0]
    _check_outputs(outputs, first.outputs)
    present = [u for s in sensors for u in SENSOR_NOISE_INPUTS[s] if u in first.inputs]
    sel = [lp.select(list(outputs), present) for lp in loops]
    ticks = [(s.A, s.B, s.C, s.D) for s in sel]
    rho = math.nan
    for k, s in enumerate(sensors):
        var = np.array([std[u] ** 2 if u in SENSOR_NOISE_INPUTS[s] else 0.0
                        for u in present])
        if not var.any():
            continue
        ms, rho = _periodic_mean_square(ticks, var)
        rms[k] = np.sqrt(np.maximum(ms, 0.0))   # (round-off below 0 for a ~0 channel)
    if math.isnan(rho):
        rho = float(np.abs(np.linalg.eigvals(sw.lifted().A)).max())
    dt = sw.dt
    resp, w_out = None, None
    if sw.period == 1:
        w_out = w[w <= math.pi / dt]
        z = np.exp(1j * w_out * dt)
        A, B, C, D = ticks[0]
        resp = frozen(np.transpose(state_space_response(A, B, C, D, s=z), (2, 1, 0)))
        w_out = frozen(w_out)
    return SensorNoise(
        sensors, tuple(SENSOR_NOISE_INPUTS[s] for s in sensors), outputs, units, density,
        std, rate, frozen(rms), dt,
        f"sampled loop at the IMU rate ({1 / dt:g} Hz), periodic over {sw.period} ticks; "
        "exact periodic steady-state covariance, each sensor's error white per sample",
        bool(rho < 1.0), rho, w_out, resp,
        tuple(u for s in sensors for u in SENSOR_NOISE_INPUTS[s] if u not in present))


def _check_outputs(outputs, labels) -> None:
    missing = [o for o in outputs if o not in labels]
    if missing:
        raise ValueError(f"outputs: the loop has no output {missing[0]!r}; it has "
                         + ", ".join(labels))
