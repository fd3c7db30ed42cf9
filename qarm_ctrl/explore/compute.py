r"""What the explorer shows, computed with the library's own analysis (no drawing here).

:func:`linear_views` takes a :class:`~qarm_ctrl.design.Design`, an analysis point, an
arm angle, a loop delay and a sample time and returns :class:`LinearViews`: the loop
:math:`L` (``Design.loop``'s, the same wiring closed by
:mod:`qarm_ctrl.controller.fast`), its margins (``allmargin``), the requirement verdicts
(``Requirements.check``), the Bode, Nichols and Nyquist responses and the closed-loop
poles.  :func:`response_views` adds the sensitivity functions
(``loop_sensitivities``), the disturbance responses (``disturbance_responses``) and the
step and disturbance-step time responses of the linear closed loop.

One definition: for the design's own ``[digital]`` table (no sample time or delay set
here) the margins, :math:`M_s` and verdicts are those of ``Design.margins`` and
``Design.sensitivity``: the loop of ``Design.loop`` (with the estimators when the
controller reads them), or, for a *periodic* sampled loop (a multi-rate controller, or
a sampled one reading the estimators, as ``Design.margins`` and the survey judge it),
``Design.margins`` itself (:mod:`qarm_ctrl.analysis.sampled`: exact against a constant
complex gain at the held command).  A periodic loop has no frequency response: its
Bode, Nichols, Nyquist and sensitivity views are a note (:data:`PERIODIC_NOTE`).  A
sample time set here is the explorer's own single-rate controller at
``1 / sample_time`` on the true state, without computation delay (``loop_transfer``'s
sampled loop; labelled so), whatever the design's ``[digital]``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import threading
import warnings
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
           "sampled_closed_loop", "nominal_inertia_scale", "is_periodic", "periodic_pending",
           "DISTURBANCE_CHANNELS_AT", "STEP_REFERENCE_AT", "PERIODIC_NOTE"]

#: The note shown instead of a periodic loop's frequency-response views.
PERIODIC_NOTE = ("periodic loop: no frequency response (the loop opened at the point "
                 "repeats over several ticks; its exact margins, M_s and verdicts are "
                 "Design.margins', against a constant complex gain at the held command)")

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


def is_periodic(design: Design, sample_time: float = 0.0) -> bool:
    """Whether the loop shown is the design's own periodic sampled loop: no sample time
    set here, and a ``[digital]`` table that is multi-rate or sampled with the estimators
    (as ``Design.margins`` and the survey decide).

    Parameters
    ----------
    design : Design
    sample_time : float
        The explorer's sample time [s] (0: the design's own ``[digital]``).
    """
    return sample_time == 0 and design.digital.periodic


def _wiring_estimation(design: Design) -> dict:
    """``closed_loop_wiring``'s estimator arguments of a design reading the estimators
    (its settings and sensors, the defaults if absent), else none."""
    if not design.digital.uses_estimators:
        return {}
    from qarm_ctrl.sensing.config import EstimatorConfig
    from qarm_ctrl.sensing.sensors import SensorSuite

    return {"estimators": EstimatorConfig() if design.estimators is None else design.estimators,
            "suite": SensorSuite() if design.sensors is None else design.sensors}


def _sampled_estimation(design: Design) -> dict:
    """``sampled_loop``'s estimator arguments for the design's own ``[digital]``."""
    if not design.digital.uses_estimators:
        return {}
    return {"sensors": design.sensors, "estimators": design.estimators}


_MARGINS: dict = {}
_MARGINS_LOCK = threading.Lock()
_MARGINS_KEPT = 32


def _design_margins(design: Design, point: str, q1: float):
    """``Design.margins(point, q1)`` by value, the last :data:`_MARGINS_KEPT` kept: a
    periodic loop's exact margins take seconds to a minute, and a return to an earlier
    value reuses them."""
    key = (design, point, float(q1))
    with _MARGINS_LOCK:
        if key in _MARGINS:
            return _MARGINS[key]
    m = design.margins(point, q1)
    with _MARGINS_LOCK:
        _MARGINS[key] = m
        while len(_MARGINS) > _MARGINS_KEPT:
            del _MARGINS[next(iter(_MARGINS))]
    return m


def _clear_margins() -> None:
    """Forget the kept margins (tests)."""
    with _MARGINS_LOCK:
        _MARGINS.clear()


def periodic_pending(design: Design, point: str, q1: float | None = None, *,
                     sample_time: float = 0.0) -> bool:
    """Whether :func:`linear_views` of these arguments has a periodic loop's exact
    margins still to compute (seconds to a minute; the explorer then computes them off
    the page's thread).

    Parameters
    ----------
    design : Design
    point : str
    q1 : float, optional
        Arm angle [rad]; hanging by default.
    sample_time : float
        The explorer's sample time [s].
    """
    if not is_periodic(design, sample_time):
        return False
    with _MARGINS_LOCK:
        return (design, point, float(design._q1(q1))) not in _MARGINS


@functools.lru_cache(maxsize=16)
def _controller_blocks(params, gains, controller: str, config):
    """``Design.controller_blocks`` by value: a change of the point, the arm angle, the
    delay or the sample time reuses the blocks (they are frozen python-control systems)."""
    from qarm_ctrl.controller.blocks import paper_controller

    return paper_controller(params, gains, variant=controller, config=config)


def _blocks(design: Design):
    return _controller_blocks(design.params, design.gains, design.controller, design.config)


def _loop(design: Design, point: str, q1: float, dt: float) -> control.StateSpace:
    """``Design.loop``'s :math:`L` (``loop_transfer``: the one wiring opened at ``point``,
    with the estimators when the design reads them) closed by
    :mod:`qarm_ctrl.controller.fast` (the same blocks and rule, numpy's algebra);
    sampled (``dt > 0``: single rate, true state; or the design's time-invariant sampled
    ``[digital]``): ``loop_transfer``'s sampled loop.  Not for a periodic loop
    (:func:`is_periodic`), which has none."""
    digital = _digital(design, dt)
    if digital.sampled:
        L = loop_transfer(point, ctrl=_blocks(design), q1=q1, digital=digital)
        return control.ss(L.A, L.B, L.C, L.D, L.dt, inputs=L.input_labels,
                          outputs=L.output_labels, name=f"L_{point}_sampled")
    wiring = closed_loop_wiring(_blocks(design), plant="linear", q1=q1, open_at=point,
                                **_wiring_estimation(design))
    plant_side = ANALYSIS_POINTS[point][1]
    sub = assemble(wiring).select([wiring.controller_side(point)], [plant_side])
    return control.ss(sub.A, sub.B, -sub.C, -sub.D, dt, inputs=[plant_side],
                      outputs=list(sub.outputs),
                      name=f"L_{point}" + ("_sampled" if dt > 0 else ""))


def sampled_closed_loop(design: Design, q1: float | None = None, dt: float = 0.0,
                        *, inputs: Sequence[str] | None = None,
                        outputs: Sequence[str] | None = None) -> control.StateSpace:
    """Channels of the linear closed loop (every point closed) of ``Design.closed_loop``,
    closed by :mod:`qarm_ctrl.controller.fast`, with the estimators when the design reads
    them; with a sample time ``dt`` [s] > 0 (single rate, true state) or a sampled
    ``[digital]`` table (the design's own, lifted over its period when periodic) the
    sampled loop of :func:`~qarm_ctrl.controller.loops.sampled_loop`.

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
    own = dt == 0
    if digital.sampled:
        sub = sampled_loop(_blocks(design), digital, q1=design._q1(q1),
                           **(_sampled_estimation(design) if own else {})
                           ).select(outputs, inputs)
        dt = sub.dt
    else:
        wiring = closed_loop_wiring(_blocks(design), plant="linear", q1=design._q1(q1),
                                    **_wiring_estimation(design))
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
        Sample time [s] of the margins (a periodic loop's base period); 0 for continuous
        time.
    loop : control.StateSpace or None
        :math:`L` (negative-feedback convention), discrete when sampled; None for a
        periodic loop (:attr:`periodic`), which has no loop transfer.
    margins : LoopMargins
        ``allmargin(L, delay=...)``; for the design's own ``[digital]`` without a delay
        equal to ``Design.margins(point, q1)`` (for a periodic loop that very
        :class:`~qarm_ctrl.analysis.sampled.SampledLoopMargins`).
    max_sensitivity : float
        :math:`M_s = 1/\\alpha` with :math:`\\alpha` the disk margin of skew 1
        (``allmargin(L, skew=1)``), delay included (``Design.sensitivity``'s
        :math:`M_s` without one); a periodic loop's exact
        ``margins.max_sensitivity``; nan if unstable.
    checks : tuple of RequirementCheck
        ``design.requirements.check(margins, max_sensitivity)``.
    bode, nichols : BodeResponse or NicholsResponse or None
        None for a periodic loop.
    nyquist : NyquistResponse or None
        None for a delayed, sampled or periodic loop (then :attr:`nyquist_note` says
        why), or not computed yet (:func:`with_nyquist`).
    nyquist_note : str
    poles : ndarray of complex
        Closed-loop poles with the point closed [rad/s] (continuous) or [-] (z-plane,
        per :attr:`pole_period`).
    periodic : bool
        The design's own periodic sampled loop (:func:`is_periodic`).
    pole_period : float
        The step of the z-plane poles [s]: the sample time, or a periodic loop's period
        (its closed loop lifted over it); 0 in continuous time.
    source : str
        What the margins are of, in words (shown above the table).
    explorer_sample_time : float
        The sample time set in the explorer [s]; 0: the design's own ``[digital]``
        (pass it on to :func:`response_views`).
    """

    design: Design
    point: str
    q1: float
    delay: float
    sample_time: float
    loop: control.StateSpace | None
    margins: LoopMargins
    max_sensitivity: float
    checks: tuple[RequirementCheck, ...]
    bode: BodeResponse | None
    nichols: NicholsResponse | None
    nyquist: NyquistResponse | None
    nyquist_note: str
    poles: np.ndarray
    periodic: bool = False
    pole_period: float = 0.0
    source: str = ""
    explorer_sample_time: float = 0.0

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


def _source(design: Design, dt: float, own_dt: float) -> str:
    """The words above the margins table: which loop and whose definition."""
    if dt > 0:
        return (f"the explorer's sample time {dt * 1e3:g} ms: a single-rate controller on "
                "the true state, no computation delay (loop_transfer's sampled loop), not "
                "the design's [digital]")
    if own_dt > 0:
        return (f"the design's [digital], sampled at {own_dt * 1e3:g} ms "
                "(Design.margins' loop)")
    est = " reading the estimators" if design.digital.uses_estimators else ""
    return f"the design's continuous loop{est} (Design.margins' loop)"


def _periodic_views(design: Design, point: str, q: float, delay: float) -> LinearViews:
    """A periodic loop's views: ``Design.margins``' exact margins, the lifted closed
    loop's poles, no frequency response."""
    if delay > 0:
        raise ValueError(f"loop delay = {delay * 1e3:g} ms: the design's [digital] loop is "
                         "periodic (multi-rate or with the estimators); its delay margin is "
                         "the whole-tick one in the table. Set the delay to 0, or a sample "
                         "time for the explorer's single-rate loop")
    m = _design_margins(design, point, q)
    loop = sampled_loop(_blocks(design), design.digital, q1=q, **_sampled_estimation(design))
    A = np.asarray(loop.A, float)
    poles = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
    ms = float(m.max_sensitivity) if m.stable else math.nan
    src = (f"the design's [digital]: periodic sampled loop (base period "
           f"{m.base_dt * 1e3:g} ms, periodic over {m.period * 1e3:g} ms), exact margins "
           "against a constant complex gain at the held command (Design.margins)")
    return LinearViews(design=design, point=point, q1=q, delay=0.0, sample_time=m.base_dt,
                       loop=None, margins=m, max_sensitivity=ms,
                       checks=design.requirements.check(m, ms), bode=None, nichols=None,
                       nyquist=None, nyquist_note=PERIODIC_NOTE, poles=poles, periodic=True,
                       pole_period=float(loop.dt), source=src)


def linear_views(design: Design, point: str = "tau_y", q1: float | None = None, *,
                 delay: float = 0.0, sample_time: float = 0.0,
                 nyquist: bool = True) -> LinearViews:
    """The loop at an analysis point, its margins, verdicts, responses and poles.

    For the design's own ``[digital]`` (``sample_time = 0``) and no delay the margins
    and :math:`M_s` are ``Design.margins``' and ``Design.sensitivity``'s; for a periodic
    loop (:func:`is_periodic`) ``Design.margins`` itself, and no frequency response.

    Parameters
    ----------
    design : Design
    point : str
        One of :data:`~qarm_ctrl.controller.loops.ANALYSIS_POINTS`.
    q1 : float, optional
        Arm angle [rad]; hanging by default.
    delay : float
        Loop delay [s], ``>= 0``; with a sample time a whole number of samples; not with
        a periodic loop.
    sample_time : float
        Sample time [s], ``>= 0`` (0: the design's own ``[digital]``, continuous for the
        paper's designs); else the explorer's single-rate controller on the true state.
    nyquist : bool
        Compute the Nyquist response too (else later with :func:`with_nyquist`).

    Returns
    -------
    LinearViews

    Raises
    ------
    ValueError
        For an unknown point, a negative delay or sample time, a delay that is not a
        whole number of samples, or a delay with a periodic loop.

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
    if is_periodic(design, dt):
        return _periodic_views(design, point, q, delay)
    L = _loop(design, point, q, dt)
    given_dt = dt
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
                        nichols=nichols, nyquist=None, nyquist_note="", poles=poles,
                        pole_period=dt, source=_source(design, given_dt, dt),
                        explorer_sample_time=given_dt)
    return with_nyquist(views) if nyquist else views


def with_nyquist(views: LinearViews) -> LinearViews:
    """``views`` with its Nyquist response (``nyquist_response`` of the loop), or the
    note saying why a delayed, sampled or periodic loop has none.

    Parameters
    ----------
    views : LinearViews
    """
    m = views.margins
    if views.periodic:
        nyq, note = None, PERIODIC_NOTE
    elif views.sample_time > 0:
        nyq, note = None, "sampled loop: the stability verdict is from the z-plane poles"
    elif views.delay > 0:
        nyq, note = None, (f"delay {views.delay * 1e3:g} ms: the delayed curve spirals into "
                           "the origin; the verdict is allmargin's Nyquist count of the "
                           f"delayed loop ({m.unstable_closed_loop_poles} unstable pole(s))")
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # said in the note below
            nyq, note = nyquist_response(views.loop, margins=m), ""
        if nyq.Z != m.unstable_closed_loop_poles:
            note = (f"the drawn contour's count Z = {nyq.Z} disagrees with the closed-loop "
                    f"eigenvalues ({m.unstable_closed_loop_poles} unstable): the verdict is "
                    "allmargin's, from the eigenvalues")
    return dataclasses.replace(views, nyquist=nyq, nyquist_note=note)


@dataclass(frozen=True, eq=False)
class ResponseViews:
    """Sensitivities, disturbance responses and time responses of the linear closed loop.

    Attributes
    ----------
    sensitivity : LoopSensitivity or None
        At the analysis point (``Design.sensitivity``: delay-free, of the design's own
        ``[digital]``); None for a periodic loop (:attr:`note`).
    disturbances : DisturbanceResponses
        The channels of :data:`DISTURBANCE_CHANNELS_AT` for the point, for the baseline
        controller and the design's (continuous, delay-free, on the true state:
        ``disturbance_responses``).
    step_time, step : ndarray
        Time [s] and output of a unit step of :data:`STEP_REFERENCE_AT`'s reference.
    step_label : str
    disturbance_time, disturbance_step : ndarray
        Time [s] and the loop output after a unit step of ``<point>_dis``.
    disturbance_label : str
    sample_time : float
        Of the time responses [s] (0: continuous; a periodic loop's period).
    note : str
        Why the sensitivity is absent (a periodic loop), else empty.
    """

    sensitivity: LoopSensitivity | None
    disturbances: DisturbanceResponses
    step_time: np.ndarray
    step: np.ndarray
    step_label: str
    disturbance_time: np.ndarray
    disturbance_step: np.ndarray
    disturbance_label: str
    sample_time: float
    note: str = ""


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
        Sample time of the time responses [s] (0: the design's own ``[digital]``).
    t_final : float
        Length of the time responses [s].

    Returns
    -------
    ResponseViews
        For a periodic loop (:func:`is_periodic`) without the sensitivity (it has no
        frequency response: :data:`PERIODIC_NOTE`).
    """
    _check_point(point)
    dt = _check_time(sample_time, "sample time")
    q = design._q1(q1)
    periodic = is_periodic(design, dt)
    sens = None if periodic else design.sensitivity(point, q1=q)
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
                         sample_time=float(cl.dt or 0.0),
                         note=PERIODIC_NOTE if periodic else "")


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
