r"""What the explorer shows, computed with the library's own analysis (no drawing here).

:func:`linear_views` takes a :class:`~qarm_ctrl.design.Design`, an analysis point, an
arm angle, a loop delay and a sample time and returns :class:`LinearViews`: the loop
:math:`L` (``Design.loop``'s, the same wiring closed by
:mod:`qarm_ctrl.controller.fast`), its margins (``allmargin``), the requirement verdicts
(``Requirements.check``), the Bode, Nichols and Nyquist responses and the closed-loop
poles.  :func:`response_views` adds the sensitivity functions
(``loop_sensitivities``), the disturbance responses (``disturbance_responses``) and the
step and disturbance-step time responses of the linear closed loop.  With a sample
time, or a design whose ``[digital]`` table is sampled, the loop is the sampled-data
one of the analysis itself (:func:`~qarm_ctrl.controller.loops.sampled_loop`: the
continuous part of the one wiring held and sampled, each controller block discretised
at its rate; docs/sensing.md, "The sampled loop's analysis"); a sample time here is a
single-rate controller at ``1 / sample_time`` without computation delay.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from qarm_ctrl.analysis.margins import LoopMargins, allmargin
from qarm_ctrl.analysis.responses import (
    BodeResponse,
    NicholsResponse,
    NyquistResponse,
    bode_response,
    nyquist_response,
)
from qarm_ctrl.analysis.sensitivity import (
    LOOP_OUTPUTS,
    DisturbanceResponses,
    LoopSensitivity,
    disturbance_responses,
)
from qarm_ctrl.controller.digital import DigitalConfig
from qarm_ctrl.controller.fast import assemble
from qarm_ctrl.controller.loops import loop_transfer, sampled_loop, sampled_wiring
from qarm_ctrl.controller.wiring import ANALYSIS_POINTS, Wiring, closed_loop_wiring
from qarm_ctrl.design import Design
from qarm_ctrl.requirements import RequirementCheck

__all__ = ["LinearViews", "ResponseViews", "linear_views", "with_nyquist", "response_views",
           "sampled_closed_loop", "nominal_inertia_scale",
           "DISTURBANCE_CHANNELS_AT", "STEP_REFERENCE_AT"]

#: Disturbance channels shown for each analysis point: (input, output).
DISTURBANCE_CHANNELS_AT = {
    "T": (("T_dis", "z"), ("fe_z", "z")),
    "tau_x": (("tau_x_dis", "phi"), ("tau_x_dis", "y"), ("fe_y", "y")),
    "tau_y": (("tau_y_dis", "theta"), ("tau_y_dis", "x"), ("fe_x", "x")),
    "tau_z": (("tau_z_dis", "psi"),),
    "ax": (("ax_dis", "x"), ("fe_x", "x")),
    "ay": (("ay_dis", "y"), ("fe_y", "y")),
    "az": (("az_dis", "z"), ("fe_z", "z")),
}
#: The reference stepped for each analysis point's step response.
STEP_REFERENCE_AT = {"T": "z_ref", "tau_x": "y_ref", "tau_y": "x_ref", "tau_z": "psi_ref",
                     "ax": "x_ref", "ay": "y_ref", "az": "z_ref"}
_STEP_OUTPUT = {"x_ref": "x", "y_ref": "y", "z_ref": "z", "psi_ref": "psi"}
_AXIS_OF = {"tau_x": 0, "tau_y": 1, "tau_z": 2}


def _check_point(point: str) -> None:
    if point not in ANALYSIS_POINTS:
        raise ValueError(f"analysis point {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")


def _check_time(value: float, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} = {value!r}: must be a number [s]") from None
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"{what} = {value!r}: must be >= 0 s (0: none)")
    return v


def nominal_inertia_scale(design: Design, scale: float) -> Design:
    r"""The design with the observer's nominal inertias :math:`J_n` multiplied by ``scale``.

    The nominal inertias are ``config.nominal_inertia`` if the design sets them, else the
    bare quadrotor's :math:`I_x, I_y, I_z` (docs/assumptions.md §11); ``scale = 1``
    returns the design unchanged.

    Parameters
    ----------
    design : Design
    scale : float
        Factor [-], ``> 0``.

    Raises
    ------
    ValueError
        If ``scale`` is not a positive finite number.
    """
    s = float(scale)
    if not math.isfinite(s) or s <= 0:
        raise ValueError(f"nominal inertia scale = {scale!r}: must be > 0")
    if s == 1.0:
        return design
    p = design.params
    base = design.config.nominal_inertia or (p.I_x, p.I_y, p.I_z)
    return design.replace("config.nominal_inertia", [s * j for j in base],
                          source="explorer")


def _sampled_wiring(wiring: Wiring, dt: float) -> Wiring:
    """``wiring`` with a single-rate digital controller at ``1 / dt``
    (:func:`~qarm_ctrl.controller.loops.sampled_wiring`'s wiring)."""
    return sampled_wiring(wiring, DigitalConfig(attitude_rate=1.0 / dt)).wiring


def _digital(design: Design, dt: float) -> DigitalConfig:
    """The digital controller shown: single rate at ``1 / dt`` for a sample time, else
    the design's own (continuous for the paper's designs)."""
    return DigitalConfig(attitude_rate=1.0 / dt) if dt > 0 else design.digital


@functools.lru_cache(maxsize=16)
def _controller_blocks(params, gains, controller: str, config):
    """``Design.controller_blocks`` by value: a change of the point, the arm angle, the
    delay or the sample time reuses the blocks (they are frozen python-control systems)."""
    from qarm_ctrl.controller.blocks import paper_controller

    return paper_controller(params, gains, variant=controller, config=config)


def _blocks(design: Design):
    return _controller_blocks(design.params, design.gains, design.controller, design.config)


def _loop(design: Design, point: str, q1: float, dt: float) -> control.StateSpace:
    """``Design.loop``'s :math:`L` (``loop_transfer``: the one wiring opened at ``point``)
    closed by :mod:`qarm_ctrl.controller.fast` (the same blocks and rule, numpy's
    algebra); sampled (``dt > 0`` or the design's ``[digital]``): ``loop_transfer``'s
    sampled loop."""
    digital = _digital(design, dt)
    if digital.sampled:
        L = loop_transfer(point, ctrl=_blocks(design), q1=q1, digital=digital)
        return control.ss(L.A, L.B, L.C, L.D, L.dt, inputs=L.input_labels,
                          outputs=L.output_labels, name=f"L_{point}_sampled")
    wiring = closed_loop_wiring(_blocks(design), plant="linear", q1=q1, open_at=point)
    plant_side = ANALYSIS_POINTS[point][1]
    sub = assemble(wiring).select([wiring.controller_side(point)], [plant_side])
    return control.ss(sub.A, sub.B, -sub.C, -sub.D, dt, inputs=[plant_side],
                      outputs=list(sub.outputs),
                      name=f"L_{point}" + ("_sampled" if dt > 0 else ""))


def sampled_closed_loop(design: Design, q1: float | None = None, dt: float = 0.0,
                        *, inputs: Sequence[str] | None = None,
                        outputs: Sequence[str] | None = None) -> control.StateSpace:
    """Channels of the linear closed loop (every point closed) of ``Design.closed_loop``,
    closed by :mod:`qarm_ctrl.controller.fast`; with a sample time ``dt`` [s] > 0 (or a
    sampled ``[digital]`` table) the sampled loop of
    :func:`~qarm_ctrl.controller.loops.sampled_loop`.

    Parameters
    ----------
    design : Design
    q1 : float, optional
        Arm angle [rad]; hanging by default.
    dt : float
        Sample time [s]; 0 for continuous time.
    inputs, outputs : sequence of str, optional
        The channels (every loop input and every signal by default).
    """
    dt = _check_time(dt, "sample time")
    digital = _digital(design, dt)
    if digital.sampled:
        sub = sampled_loop(_blocks(design), digital, q1=design._q1(q1)).select(outputs, inputs)
        dt = sub.dt
    else:
        wiring = closed_loop_wiring(_blocks(design), plant="linear", q1=design._q1(q1))
        sub = assemble(wiring).select(outputs, inputs)
    return control.ss(sub.A, sub.B, sub.C, sub.D, dt, inputs=list(sub.inputs),
                      outputs=list(sub.outputs), name=f"closed_loop_{design.controller}")


@dataclass(frozen=True, eq=False)
class LinearViews:
    """The loop at one analysis point of a design and everything drawn from it.

    Attributes
    ----------
    design : Design
    point : str
    q1 : float
        Arm angle [rad].
    delay : float
        Loop delay [s] (exact, :math:`e^{-s\\tau}`; a whole number of samples when
        sampled).
    sample_time : float
        Sample time [s]; 0 for continuous time.
    loop : control.StateSpace
        :math:`L` (negative-feedback convention), discrete when sampled.
    margins : LoopMargins
        ``allmargin(L, delay=...)``.
    max_sensitivity : float
        :math:`M_s = 1/\\alpha` with :math:`\\alpha` the disk margin of skew 1
        (``allmargin(L, skew=1)``), delay included; nan if unstable.
    checks : tuple of RequirementCheck
        ``design.requirements.check(margins, max_sensitivity)``.
    bode, nichols : BodeResponse, NicholsResponse
    nyquist : NyquistResponse or None
        None for a delayed or sampled loop (then :attr:`nyquist_note` says why), or
        not computed yet (:func:`with_nyquist`).
    nyquist_note : str
    poles : ndarray of complex
        Closed-loop poles with the point closed [rad/s] (continuous) or [-] (z-plane).
    """

    design: Design
    point: str
    q1: float
    delay: float
    sample_time: float
    loop: control.StateSpace
    margins: LoopMargins
    max_sensitivity: float
    checks: tuple[RequirementCheck, ...]
    bode: BodeResponse
    nichols: NicholsResponse
    nyquist: NyquistResponse | None
    nyquist_note: str
    poles: np.ndarray

    @property
    def passed(self) -> bool:
        """Every requirement holds at this point."""
        return all(c.passed for c in self.checks)

    def summary(self) -> dict[str, Any]:
        """The margins table as numbers (what the browser shows, before formatting)."""
        m = self.margins
        return {"point": self.point, "stable": m.stable,
                "gain_margin_db": m.binding_gain_margin_db,
                "gm_frequency": m.binding_gm_frequency,
                "phase_margin_deg": m.binding_phase_margin,
                "pm_frequency": m.binding_pm_frequency,
                "delay_margin_s": m.binding_delay_margin,
                "disk_margin": m.disk_margin, "max_sensitivity": self.max_sensitivity}


def linear_views(design: Design, point: str = "tau_y", q1: float | None = None, *,
                 delay: float = 0.0, sample_time: float = 0.0,
                 nyquist: bool = True) -> LinearViews:
    """The loop at an analysis point, its margins, verdicts, responses and poles.

    Parameters
    ----------
    design : Design
    point : str
        One of :data:`~qarm_ctrl.controller.loops.ANALYSIS_POINTS`.
    q1 : float, optional
        Arm angle [rad]; hanging by default.
    delay : float
        Loop delay [s], ``>= 0``; with a sample time a whole number of samples.
    sample_time : float
        Sample time [s], ``>= 0`` (0: continuous time).
    nyquist : bool
        Compute the Nyquist response too (else later with :func:`with_nyquist`).

    Returns
    -------
    LinearViews

    Raises
    ------
    ValueError
        For an unknown point, a negative delay or sample time, or a delay that is not a
        whole number of samples.

    Examples
    --------
    >>> v = linear_views(Design.paper("hover"), "tau_y")
    >>> v.margins.stable, round(v.margins.binding_delay_margin * 1e3, 2)
    (True, 5.93)
    """
    _check_point(point)
    delay = _check_time(delay, "delay")
    dt = _check_time(sample_time, "sample time")
    q = design._q1(q1)
    L = _loop(design, point, q, dt)
    dt = float(L.dt or 0.0)          # a sampled [digital] table: its period
    # A sampled loop has poles at z = 0 (s = -inf): allmargin maps them with ln(z)/dt,
    # which numpy reports as a division warning (docs/explore.md §3).
    with np.errstate(divide="ignore", invalid="ignore"):
        if dt > 0 and delay > 0:
            n = delay / dt
            if abs(n - round(n)) > 1e-9 * max(1.0, n):
                raise ValueError(f"delay = {delay * 1e3:g} ms with a sample time of "
                                 f"{dt * 1e3:g} ms: a sampled loop's delay must be a whole "
                                 "number of samples")
            k = int(round(n))
            z_n = control.ss(np.eye(k, k=-1), np.eye(k, 1), np.eye(1, k, k - 1), 0, dt)
            L = control.ss(control.series(z_n, L), inputs=L.input_labels,
                           outputs=L.output_labels, name=L.name)
            margins = allmargin(L)
            ms_disk = allmargin(L, skew=1.0)
        else:
            margins = allmargin(L, delay=delay)
            ms_disk = allmargin(L, delay=delay, skew=1.0)
        bode = bode_response(L, margins=margins)
    # nichols_response(L, margins=margins) is the same grid and phase (one function of
    # the loop and margins): taken from the Bode data, not computed twice.
    nichols = NicholsResponse(**{f.name: getattr(bode, f.name)
                                 for f in dataclasses.fields(NicholsResponse)})
    ms = 1.0 / ms_disk.disk_margin if ms_disk.stable and ms_disk.disk_margin > 0 else math.nan
    A, B, C, D = (np.asarray(M, float) for M in (L.A, L.B, L.C, L.D))
    poles = np.linalg.eigvals(A - B @ C / (1.0 + D[0, 0])) if A.size else np.zeros(0, complex)
    checks = design.requirements.check(margins, ms)
    views = LinearViews(design=design, point=point, q1=q, delay=delay, sample_time=dt, loop=L,
                        margins=margins, max_sensitivity=ms, checks=checks, bode=bode,
                        nichols=nichols, nyquist=None, nyquist_note="", poles=poles)
    return with_nyquist(views) if nyquist else views


def with_nyquist(views: LinearViews) -> LinearViews:
    """``views`` with its Nyquist response (``nyquist_response`` of the loop), or the
    note saying why a delayed or sampled loop has none.

    Parameters
    ----------
    views : LinearViews
    """
    m = views.margins
    if views.sample_time > 0:
        nyq, note = None, "sampled loop: the stability verdict is from the z-plane poles"
    elif views.delay > 0:
        nyq, note = None, (f"delay {views.delay * 1e3:g} ms: the delayed curve spirals into "
                           "the origin; the verdict is allmargin's Nyquist count of the "
                           f"delayed loop ({m.unstable_closed_loop_poles} unstable pole(s))")
    else:
        nyq, note = nyquist_response(views.loop, margins=m), ""
    return dataclasses.replace(views, nyquist=nyq, nyquist_note=note)


@dataclass(frozen=True, eq=False)
class ResponseViews:
    """Sensitivities, disturbance responses and time responses of the linear closed loop.

    Attributes
    ----------
    sensitivity : LoopSensitivity
        At the analysis point (continuous, delay-free: ``loop_sensitivities``).
    disturbances : DisturbanceResponses
        The channels of :data:`DISTURBANCE_CHANNELS_AT` for the point, for the baseline
        controller and the design's (continuous, delay-free).
    step_time, step : ndarray
        Time [s] and output of a unit step of :data:`STEP_REFERENCE_AT`'s reference.
    step_label : str
    disturbance_time, disturbance_step : ndarray
        Time [s] and the loop output after a unit step of ``<point>_dis``.
    disturbance_label : str
    sample_time : float
        Of the time responses [s] (0: continuous).
    """

    sensitivity: LoopSensitivity
    disturbances: DisturbanceResponses
    step_time: np.ndarray
    step: np.ndarray
    step_label: str
    disturbance_time: np.ndarray
    disturbance_step: np.ndarray
    disturbance_label: str
    sample_time: float


def _step(sys: control.StateSpace, inp: str, out: str, t_final: float):
    sub = sys[sys.output_labels.index(out), sys.input_labels.index(inp)]
    if sub.dt:
        T = np.arange(0.0, t_final + sub.dt / 2, sub.dt)
    else:
        T = np.linspace(0.0, t_final, 1001)
    r = control.step_response(sub, T=T)
    return np.asarray(r.time, float), np.asarray(r.outputs, float).reshape(-1)


def response_views(design: Design, point: str = "tau_y", q1: float | None = None, *,
                   sample_time: float = 0.0, t_final: float = 10.0) -> ResponseViews:
    """Sensitivity, disturbance and time responses at an analysis point.

    Parameters
    ----------
    design : Design
    point : str
    q1 : float, optional
        Arm angle [rad]; hanging by default.
    sample_time : float
        Sample time of the time responses [s] (0: continuous).
    t_final : float
        Length of the time responses [s].

    Returns
    -------
    ResponseViews
    """
    _check_point(point)
    dt = _check_time(sample_time, "sample time")
    q = design._q1(q1)
    sens = design.sensitivity(point, q1=q)
    controllers = tuple(dict.fromkeys(("baseline", design.controller)))
    dist = disturbance_responses(design=design, controllers=controllers, q1=q,
                                 channels=DISTURBANCE_CHANNELS_AT[point])
    cl = sampled_closed_loop(design, q, dt)
    ref = STEP_REFERENCE_AT[point]
    out = _STEP_OUTPUT[ref]
    t_s, y_s = _step(cl, ref, out, t_final)
    y = LOOP_OUTPUTS[point]
    t_d, y_d = _step(cl, f"{point}_dis", y, t_final)
    return ResponseViews(sensitivity=sens, disturbances=dist, step_time=t_s, step=y_s,
                         step_label=f"{out} after a unit step of {ref}", disturbance_time=t_d,
                         disturbance_step=y_d,
                         disturbance_label=f"{y} after a unit step of {point}_dis",
                         sample_time=float(cl.dt or 0.0))


def apply_changes(design: Design, changes: Mapping[str, Any]) -> Design:
    """``design.replace`` with the explorer's values (dotted keys), recorded as from the
    explorer; ``"nominal_inertia_scale"`` goes through :func:`nominal_inertia_scale`.

    Parameters
    ----------
    design : Design
    changes : mapping of str to value
        Dotted design keys (``"gains.g_2"``, ``"config.q_order"``, ...) and optionally
        ``"nominal_inertia_scale"``.

    Raises
    ------
    ValueError
        The design's own message for a bad key or value.
    """
    changes = dict(changes)
    scale = changes.pop("nominal_inertia_scale", 1.0)
    new = design.replace(**changes, source="explorer") if changes else design
    return nominal_inertia_scale(new, scale)
