r"""Sensitivity, disturbance and noise plots of the result objects of
:mod:`qarm_ctrl.analysis.sensitivity` (which computes them; nothing is computed here).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import control
import numpy as np
from matplotlib.axes import Axes

from qarm_ctrl.analysis.sensitivity import (
    DisturbanceResponses,
    LoopSensitivity,
    NoiseSensitivity,
)
from qarm_ctrl.plots._common import (
    GRID_ALPHA,
    color,
    control_plot,
    db,
    db_scalar,
    line_counts,
    new_axes,
    where_text,
)

__all__ = ["sensitivity_plot", "disturbance_plot", "noise_plot"]

_UNITS = {"x": "m", "y": "m", "z": "m", "phi": "rad", "theta": "rad", "psi": "rad",
          "T": "N", "tau_x": "N m", "tau_y": "N m", "tau_z": "N m",
          "ax": "m/s²", "ay": "m/s²", "az": "m/s²"}


def _result_label(r: LoopSensitivity) -> str:
    return f"{r.controller} ({r.derivative})"


def _mark_peak(a: Axes, omega: np.ndarray, w: float, value: float, marker: str, color: str,
               gid: str, name: str) -> None:
    """Marker at a peak; a peak reached as w -> 0 (inf) is drawn at the grid's end."""
    if not (math.isfinite(value) and value > 0):
        return
    if w == 0:
        x, at, marker = float(omega[0]), "ω → 0", "<"
    elif math.isinf(w):
        x, at, marker = float(omega[-1]), "ω → ∞", ">"
    else:
        x, at = w, f"{w:.3g} rad/s"
    a.plot([x], [db_scalar(value)], marker, color=color, ms=7, mfc="white", mew=1.5,
           gid=gid, label=f"{name} = {value:.3g} ({db_scalar(value):.1f} dB) at {at}")


def sensitivity_plot(
    result: LoopSensitivity | Sequence[LoopSensitivity],
    *,
    gang_of_four: bool = False,
    labels: Sequence[str] | None = None,
    db_limits: tuple[float | None, float | None] | None = (-80.0, None),
    ax: Axes | Sequence[Axes] | None = None,
    title: str | None = None,
) -> control.ControlPlot:
    r"""Sensitivity :math:`|S|` and complementary sensitivity :math:`|T|` [dB] with peaks.

    Parameters
    ----------
    result : LoopSensitivity or sequence of LoopSensitivity
        From :func:`~qarm_ctrl.analysis.sensitivity.loop_sensitivities`; several
        (e.g. baseline and dob) are overlaid, result ``i`` in colour ``C{i}``.
    gang_of_four : bool
        Draw python-control's gang of four :math:`[T, PS; CS, S]` on a 2 x 2 grid
        instead of :math:`|S|, |T|` on one axes.
    labels : sequence of str, optional
        Legend label per result (default ``"controller (derivative)"``).
    db_limits : (float or None, float or None), optional
        Limits of the dB axes; by default from -80 dB (the integrators drive
        :math:`|S|` to hundreds of dB below 0 at low frequency), ``None``: the data's.
    ax : Axes, or 4 Axes for the gang of four, optional
    title : str, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` of shape (1, 1), or (2, 2) for the gang of four
        (:math:`[T, PS; CS, S]`).  :math:`|S|` solid (``gid="S"``) and :math:`|T|`
        dashed (``gid="T"``) per result, :math:`M_s` (circle, ``gid="Ms"``) and
        :math:`M_t` (square, ``gid="Mt"``) marked with their values in the legend (a peak reached as
        :math:`\omega \to \infty` or :math:`0`, e.g. :math:`M_s = 1` of a strictly
        proper loop, is drawn at the end of the grid as a triangle); an unstable closed
        loop has no peaks and says so in its label.

    Examples
    --------
    >>> from qarm_ctrl.analysis import loop_sensitivities
    >>> r = [loop_sensitivities("tau_y", controller=c) for c in ("baseline", "dob")]
    >>> cplt = sensitivity_plot(r)
    >>> len([ln for ln in cplt.lines[0, 0] if ln.get_gid() == "Ms"])
    2
    """
    results = [result] if isinstance(result, LoopSensitivity) else list(result)
    if not results or not all(isinstance(r, LoopSensitivity) for r in results):
        raise TypeError("result: a LoopSensitivity or a non-empty sequence of them")
    labels = [_result_label(r) for r in results] if labels is None else list(labels)
    if len(labels) != len(results):
        raise ValueError(f"labels: {len(labels)} given for {len(results)} results")
    if gang_of_four:
        fig, axes = new_axes(ax, 4, "sensitivity_plot(gang_of_four=True)", nrows=2, ncols=2,
                             sharex=True, figsize=(9, 6.5))
        panels = [("T", "|T| [dB]"), ("PS", None), ("CS", None), ("S", "|S| [dB]")]
        shape = (2, 2)
    else:
        fig, axes = new_axes(ax, 1, "sensitivity_plot", nrows=1, ncols=1, figsize=(7, 4.5))
        panels = [("ST", "|S|, |T| [dB]")]
        shape = (1, 1)
    before = line_counts(axes)
    for k, (r, lab) in enumerate(zip(results, labels, strict=True)):
        col = color(k)
        note = "" if r.stable else " (closed loop unstable)"
        u_out, u_in = _UNITS.get(r.output, "-"), _UNITS.get(r.point, "-")
        for a, (what, ylabel) in zip(axes, panels, strict=True):
            if what == "ST":
                a.semilogx(r.omega, db(r.S), color=col, lw=1.5, gid="S",
                           label=f"{lab}: |S|{note}")
                a.semilogx(r.omega, db(r.T), color=col, lw=1.2, ls="--", gid="T",
                           label=f"{lab}: |T|")
            else:
                data = getattr(r, what)
                a.semilogx(r.omega, db(data), color=col, lw=1.5, gid=what,
                           label=f"{lab}{note}" if what == "T" else lab)
                if ylabel is None:
                    unit = f"{u_out}/({u_in})" if what == "PS" else f"{u_in}/{u_out}"
                    a.set_ylabel(f"|{what}| [dB re 1 {unit}]")
                a.set_title({"T": "T = PC/(1+PC)", "PS": f"PS: {r.point} dist. → {r.output}",
                             "CS": "CS = C/(1+PC)", "S": "S = 1/(1+PC)"}[what], fontsize=9)
            if what in ("ST", "S"):
                _mark_peak(a, r.omega, r.w_Ms, r.Ms, "o", col, "Ms", "Ms")
            if what in ("ST", "T"):
                _mark_peak(a, r.omega, r.w_Mt, r.Mt, "s", col, "Mt", "Mt")
            if ylabel is not None:
                a.set_ylabel(ylabel)
    for a in axes:
        a.axhline(0.0, color="0.5", lw=0.6)
        if db_limits is not None:
            lo, hi = a.get_ylim()
            new = (lo if db_limits[0] is None else max(lo, db_limits[0]),
                   hi if db_limits[1] is None else min(hi, db_limits[1]))
            if new[0] < new[1]:
                a.set_ylim(*new)
        a.grid(True, which="both", alpha=GRID_ALPHA)
        a.legend(loc="best", fontsize=7)
    for a in axes[-2:] if gang_of_four else axes:
        a.set_xlabel("ω [rad/s]")
    head = title if title is not None else (
        f"Sensitivities at {results[0].point} (loop output {results[0].output})")
    (fig.suptitle if gang_of_four else axes[0].set_title)(head)
    return control_plot(fig, axes, before, shape)


def _channel_keys(result, channel) -> list[int]:
    if channel is None:
        return list(range(len(result.channels)))
    if isinstance(channel, int | np.integer):
        if not 0 <= channel < len(result.channels):
            raise ValueError(f"channel = {channel}: index out of range for "
                             f"{len(result.channels)} channels")
        return [int(channel)]
    chans = [channel] if (len(channel) == 2 and all(isinstance(c, str) for c in channel)) \
        else list(channel)
    out = []
    for ch in chans:
        if isinstance(ch, int | np.integer):
            out.extend(_channel_keys(result, int(ch)))
            continue
        key = tuple(ch)
        if key not in result.channels:
            raise ValueError(f"channel = {ch!r}: not in the result; have "
                             f"{', '.join(f'{i}->{o}' for i, o in result.channels)}")
        out.append(result.channels.index(key))
    return out


def _channel_plot(result, channel, controllers, floor, ax, title,
                  kind: str) -> control.ControlPlot:
    idx = _channel_keys(result, channel)
    ctrl = list(result.controllers) if controllers is None else list(controllers)
    for c in ctrl:
        if c not in result.controllers:
            raise ValueError(f"controllers: {c!r} not in the result {result.controllers}")
    n = len(idx)
    ncols = 1 if n == 1 else 2
    nrows = math.ceil(n / ncols)
    fig, axes = new_axes(ax, n, f"{kind}_plot with {n} channel(s)", nrows=nrows, ncols=ncols,
                         sharex=True, figsize=(6.5 * ncols if n > 1 else 7, 3.2 * nrows + 0.6))
    if ax is None:
        for extra in fig.axes[n:]:
            extra.remove()
    before = line_counts(axes)
    for a, c in zip(axes, idx, strict=True):
        inp, out = result.channels[c]
        top = 0.0
        for j, name in enumerate(ctrl):
            k = result.controllers.index(name)
            col = color(j)
            stable = bool(result.stable[k])
            mag = np.abs(result.response[k, c])
            pk, wpk = float(result.peak_gain[k, c]), float(result.peak_frequency[k, c])
            if not stable:
                lab = f"{name} (unstable)"
            elif math.isfinite(pk):
                lab = f"{name}: peak {pk:.3g} at {where_text(wpk)[4:]}"
            else:
                lab = name
            a.loglog(result.omega, mag, color=col, lw=1.5, ls="-" if stable else "--",
                     gid=f"{name}:{inp}->{out}", label=lab)
            if stable and math.isfinite(pk) and 0 < wpk < math.inf and pk > 0:
                a.plot([wpk], [pk], "o", color=col, ms=6, mfc="white", mew=1.5, gid="peak",
                       label="_peak")
            top = max(top, float(np.nanmax(mag, initial=0.0)))
            if kind == "noise":
                hf = abs(float(result.high_frequency_gain[k, c]))
                if hf > 0:
                    a.axhline(hf, color=col, lw=0.8, ls=":", gid="hf-gain",
                              label=f"HF gain {hf:.3g}")
        if floor is not None and top > 0:
            lo, hi = a.get_ylim()
            if lo < floor * top < hi:
                a.set_ylim(floor * top, hi)
        a.set_ylabel(f"|{out} / {inp}| [{result.units[c]}]")
        a.grid(True, which="both", alpha=GRID_ALPHA)
        a.legend(loc="best", fontsize=7)
        a.set_title(f"{inp} → {out}", fontsize=9)
    for a in axes[-ncols:]:
        a.set_xlabel("ω [rad/s]")
    if title is not None or n > 1:
        fig.suptitle(title if title is not None else (
            "Disturbance responses" if kind == "disturbance" else
            f"Measurement noise → torque command (derivative on {result.derivative})"))
    return control_plot(fig, axes, before)


def disturbance_plot(
    result: DisturbanceResponses,
    channel: tuple[str, str] | int | Sequence | None = None,
    *,
    controllers: Sequence[str] | None = None,
    floor: float | None = 1e-8,
    ax: Axes | Sequence[Axes] | None = None,
    title: str | None = None,
) -> control.ControlPlot:
    r"""Magnitude of closed-loop disturbance responses, one curve per controller variant.

    Parameters
    ----------
    result : DisturbanceResponses
        From :func:`~qarm_ctrl.analysis.sensitivity.disturbance_responses`.
    channel : (input, output), int, sequence of them, or None
        The channel(s) to draw, e.g. ``("tau_y_dis", "theta")``; ``None``: all, one
        axes each.
    controllers : sequence of str, optional
        Variants to draw (default all), variant ``i`` of this list in ``C{i}``.
    floor : float or None
        The magnitude axis starts at ``floor`` times the largest magnitude drawn on it
        (integral action sends static gains to 0; far below the peak a response is
        rounding noise); ``None``: the data's range.
    ax : Axes, or one Axes per channel, optional
    title : str, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` of shape (n_channels, 1), channel ``k`` in row ``k`` (drawn on a
        two-column grid when there are several).  :math:`|G(j\omega)|` in the
        channel's unit on log-log axes (``gid="<controller>:<input>-><output>"``;
        dashed and labelled unstable for an unstable closed loop; the peak value in the
        label) and the :math:`H_\infty` peak (``gid="peak"``).

    Examples
    --------
    >>> from qarm_ctrl.analysis import disturbance_responses
    >>> r = disturbance_responses(controllers=("baseline", "dob"))
    >>> cplt = disturbance_plot(r, ("tau_y_dis", "theta"))
    >>> cplt.axes[0, 0].get_ylabel()
    '|theta / tau_y_dis| [rad/(N m)]'
    """
    if not isinstance(result, DisturbanceResponses):
        raise TypeError(f"result must be a DisturbanceResponses; got {type(result).__name__}")
    return _channel_plot(result, channel, controllers, floor, ax, title, "disturbance")


def noise_plot(
    result: NoiseSensitivity,
    channel: tuple[str, str] | int | Sequence | None = None,
    *,
    controllers: Sequence[str] | None = None,
    floor: float | None = 1e-8,
    ax: Axes | Sequence[Axes] | None = None,
    title: str | None = None,
) -> control.ControlPlot:
    r"""Magnitude of measurement-noise to torque-command responses, without and with DOB.

    Parameters
    ----------
    result : NoiseSensitivity
        From :func:`~qarm_ctrl.analysis.sensitivity.noise_sensitivity`.
    channel, controllers, floor, ax, title
        As for :func:`disturbance_plot`, e.g. ``("wy_noise", "tau_y_cmd")``.

    Returns
    -------
    control.ControlPlot
        As :func:`disturbance_plot`, plus the exact high-frequency gain of each
        variant as a dotted line (``gid="hf-gain"``).

    Examples
    --------
    >>> from qarm_ctrl.analysis import noise_sensitivity
    >>> cplt = noise_plot(noise_sensitivity(), ("wy_noise", "tau_y_cmd"))
    >>> sorted(round(ln.get_ydata()[0], 3) for ln in cplt.lines[0, 0]
    ...        if ln.get_gid() == "hf-gain")
    [8.0, 8.21]
    """
    if not isinstance(result, NoiseSensitivity):
        raise TypeError(f"result must be a NoiseSensitivity; got {type(result).__name__}")
    return _channel_plot(result, channel, controllers, floor, ax, title, "noise")
