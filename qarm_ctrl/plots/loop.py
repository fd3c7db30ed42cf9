r"""Bode and Nichols plots of a SISO loop with every margin of ``allmargin`` marked.

The data are :class:`~qarm_ctrl.analysis.responses.BodeResponse` and
:class:`~qarm_ctrl.analysis.responses.NicholsResponse` (grid, phase anchoring and
crossover indices are described in :mod:`qarm_ctrl.analysis.responses`); given a
system, the plot functions compute them first.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import control
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from qarm_ctrl.analysis.margins import LoopMargins
from qarm_ctrl.analysis.responses import (
    BodeResponse,
    NicholsResponse,
    _LoopFrequencyResponse,
    bode_response,
    nichols_response,
)
from qarm_ctrl.plots._common import (
    CRITICAL_COLOR,
    GC_COLOR,
    GRID_ALPHA,
    PC_COLOR,
    color,
    control_plot,
    db_label,
    degree_step,
    gm_text,
    line_counts,
    loop_name,
    new_axes,
    pm_text,
    stability_text,
    where_text,
)

__all__ = ["bode_margins_plot", "nichols_plot"]


def _response(data, margins, omega, cls, compute, what: str):
    """``data`` as a ``cls`` response: as given, converted, or computed from a system."""
    if isinstance(data, _LoopFrequencyResponse):
        if margins is not None or omega is not None:
            raise ValueError(f"{what}: margins and omega belong to the computation; "
                             f"{type(data).__name__} was computed with its own")
        if isinstance(data, cls):
            return data
        return cls(**{f.name: getattr(data, f.name) for f in dataclasses.fields(data)})
    return compute(data, omega, margins=margins)


def bode_margins_plot(
    data: BodeResponse | control.TransferFunction | control.StateSpace,
    margins: LoopMargins | None = None,
    *,
    omega=None,
    ax: Sequence[Axes] | None = None,
    title: str | None = None,
) -> control.ControlPlot:
    r"""Bode plot of a SISO loop with every gain and phase crossover marked.

    Parameters
    ----------
    data : BodeResponse, or control.TransferFunction or control.StateSpace
        A :func:`~qarm_ctrl.analysis.responses.bode_response`, or the SISO loop
        transfer (negative unity feedback, continuous or discrete time) to compute it
        of with ``margins`` and ``omega``.
    margins : LoopMargins, optional
        ``allmargin(L)`` (computed if not given; only with a system).  If it was
        computed with a loop delay, the curves include :math:`e^{-j\omega\tau}`.
    omega : array_like, optional
        Frequencies [rad/s] to draw (only with a system), as given plus the crossover
        frequencies inside their range; the automatic grid by default.
    ax : (Axes, Axes), optional
        Magnitude and phase axes to draw into.
    title : str, optional
        Title above the magnitude axes (default: the loop's name and its stability).

    Returns
    -------
    control.ControlPlot
        ``axes`` of shape (2, 1): magnitude [dB] (line ``gid="L-magnitude"``) and
        unwrapped phase [deg] (``gid="L-phase"``) against :math:`\omega` [rad/s] on
        log axes; ``lines[i, 0]`` the lines drawn into each.  Every gain crossover
        has a marker on both axes (lines ``gid="gain-crossovers"``, one point each), a
        bar from the nearest :math:`-180^\circ + 360^\circ n` line to the phase and
        the text ``"PM 29.1°\nDM 284.7 ms"`` (``gid="pm-text"``); every phase
        crossover a marker on both (``gid="phase-crossovers"``), a bar from
        :math:`|L|` to 0 dB and ``"GM +11.1 dB"`` (``gid="gm-text"``).  Crossovers at
        :math:`\omega = 0` or :math:`\infty` (or outside ``omega``) cannot be marked
        on a log axis: they are listed in a box (``gid="off-axis-margins"``).

    Examples
    --------
    >>> import control
    >>> cplt = bode_margins_plot(control.tf(25, [1, 10, 10, 10]))    # MATLAB's example
    >>> [a.get_ylabel() for a in cplt.axes[:, 0]]
    ['|L| [dB]', '∠L [deg]']
    >>> sorted(t.get_text() for t in cplt.axes[1, 0].texts if t.get_gid() == "pm-text")
    ['PM 29.1°\nDM 284.7 ms']
    """
    d = _response(data, margins, omega, BodeResponse, bode_response, "bode_margins_plot")
    m = d.margins
    fig, (ax_mag, ax_ph) = new_axes(ax, 2, "bode_margins_plot (magnitude, phase)",
                                    nrows=2, ncols=1, sharex=True, figsize=(7, 6))
    before = line_counts((ax_mag, ax_ph))
    w = d.omega
    ax_mag.semilogx(w, d.magnitude_db, color=color(0), lw=1.5, gid="L-magnitude",
                    label="|L|")
    ax_ph.semilogx(w, d.phase_deg, color=color(0), lw=1.5, gid="L-phase", label="∠L")
    ax_mag.axhline(0.0, color="0.4", lw=0.8, ls="--", gid="0dB-line")

    # Every -180 + 360 n line the phase reaches, and those of the crossovers.
    lo, hi = float(np.min(d.phase_deg)), float(np.max(d.phase_deg))
    for lev in d.critical_phases:
        ax_ph.axhline(lev, color="0.4", lw=0.8, ls="--", gid="critical-phase-line")

    # Gain crossovers: PM (deg) and DM (ms).
    gc_ok, pc_ok = d.gc_index >= 0, d.pc_index >= 0
    gi = d.gc_index[gc_ok]
    if gi.size:
        wg, phg = w[gi], d.phase_deg[gi]
        ax_mag.plot(wg, d.magnitude_db[gi], "o", color=GC_COLOR, ms=6, gid="gain-crossovers",
                    label="gain crossover (PM, DM)")
        ax_ph.plot(wg, phg, "o", color=GC_COLOR, ms=6, gid="gain-crossovers")
        ax_ph.vlines(wg, d.gc_critical_phase, phg, color=GC_COLOR, lw=2, gid="pm-bars")
        for wi, ph, pm, dm in zip(wg, phg, m.phase_margin[gc_ok], m.delay_margin[gc_ok],
                                  strict=True):
            ax_ph.annotate(pm_text(pm, dm), (wi, ph), xytext=(6, -6 if pm >= 0 else 6),
                           textcoords="offset points", fontsize=8, color=GC_COLOR,
                           va="top" if pm >= 0 else "bottom", gid="pm-text")
    # Phase crossovers: GM (dB).
    pi_ = d.pc_index[pc_ok]
    if pi_.size:
        wp, mg = w[pi_], d.magnitude_db[pi_]
        ax_ph.plot(wp, d.phase_deg[pi_], "s", color=PC_COLOR, ms=6, gid="phase-crossovers")
        ax_mag.plot(wp, mg, "s", color=PC_COLOR, ms=6, gid="phase-crossovers",
                    label="phase crossover (GM)")
        ax_mag.vlines(wp, mg, 0.0, color=PC_COLOR, lw=2, gid="gm-bars")
        for wi, mi, gm in zip(wp, mg, m.gain_margin[pc_ok], strict=True):
            ax_mag.annotate(gm_text(gm), (wi, mi), xytext=(6, 6 if mi < 0 else -6),
                            textcoords="offset points", fontsize=8, color=PC_COLOR,
                            va="bottom" if mi < 0 else "top", gid="gm-text")
    off = [f"{gm_text(g)} at {where_text(x)}"
           for g, x, i in zip(m.gain_margin, m.gm_frequency, d.pc_index, strict=True) if i < 0]
    off += [f"PM {p:.1f}° (DM {dm * 1e3:.4g} ms) at {where_text(x)}"
            for p, dm, x, i in zip(m.phase_margin, m.delay_margin, m.pm_frequency,
                                   d.gc_index, strict=True) if i < 0]
    if off:
        ax_mag.text(0.01, 0.02, "not on the axis:\n" + "\n".join(off), fontsize=8,
                    transform=ax_mag.transAxes, va="bottom", ha="left", gid="off-axis-margins",
                    bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.9))

    ax_mag.set_ylabel("|L| [dB]")
    ax_ph.set_ylabel("∠L [deg]")
    ax_ph.set_xlabel("ω [rad/s]")
    ax_ph.yaxis.set_major_locator(plt.MultipleLocator(degree_step(hi - lo)))
    for a in (ax_mag, ax_ph):
        a.grid(True, which="both", alpha=GRID_ALPHA)
    if gi.size or pi_.size:
        ax_mag.legend(loc="upper right", fontsize=8)
    delay = f", delay {m.delay * 1e3:.4g} ms" if m.delay else ""
    ax_mag.set_title(title if title is not None else
                     f"Bode: {loop_name(d.sysname)}{delay} ({stability_text(m)})")
    return control_plot(fig, (ax_mag, ax_ph), before)


def nichols_plot(
    data: NicholsResponse | control.TransferFunction | control.StateSpace,
    margins: LoopMargins | None = None,
    *,
    omega=None,
    m_circles: Sequence[float] | None = (-6.0, -3.0, -1.0, 0.0, 1.0, 3.0, 6.0),
    db_limits: tuple[float | None, float | None] | None = None,
    ax: Axes | None = None,
    title: str | None = None,
) -> control.ControlPlot:
    r"""Nichols plot: open-loop gain [dB] against unwrapped phase [deg].

    Parameters
    ----------
    data : NicholsResponse, or control.TransferFunction or control.StateSpace
        A :func:`~qarm_ctrl.analysis.responses.nichols_response` (a
        :class:`~qarm_ctrl.analysis.responses.BodeResponse` holds the same data), or
        the SISO loop transfer (negative unity feedback) to compute it of.
    margins : LoopMargins, optional
        ``allmargin(L)`` (computed if not given; only with a system).
    omega : array_like, optional
        Frequencies [rad/s] (only with a system); as for :func:`bode_margins_plot`.
    m_circles : sequence of float or None
        Levels [dB] of the constant-:math:`|T|` contours, :math:`T = L/(1+L)`, drawn
        faintly (``None``: none).
    db_limits : (float or None, float or None), optional
        Limits of the gain axis [dB] (``None``: the whole locus, which for a loop with
        many integrators spans hundreds of dB).
    ax : Axes, optional
    title : str, optional

    Returns
    -------
    control.ControlPlot
        One axes: the locus (``gid="nichols"``, phase as in :func:`bode_margins_plot`),
        the critical points :math:`(-180^\circ + 360^\circ n, 0\,\mathrm{dB})` in range
        (``gid="critical-points"``), the gain crossovers (``gid="gain-crossovers"``,
        with PM bars and text ``gid="pm-text"``), the phase crossovers
        (``gid="phase-crossovers"``, GM bars, ``gid="gm-text"``) and the
        :math:`M` contours (a contour set with ``gid="m-circles"``).

    Examples
    --------
    >>> import control
    >>> cplt = nichols_plot(control.tf(25, [1, 10, 10, 10]))
    >>> cplt.axes[0, 0].get_xlabel(), cplt.axes[0, 0].get_ylabel()
    ('∠L [deg]', '|L| [dB]')
    """
    d = _response(data, margins, omega, NicholsResponse, nichols_response, "nichols_plot")
    m = d.margins
    fig, (a,) = new_axes(ax, 1, "nichols_plot", nrows=1, ncols=1, figsize=(7, 5.5))
    before = line_counts((a,))
    x, y = d.phase_deg, d.magnitude_db
    a.plot(x, y, color=color(0), lw=1.5, gid="nichols", label="L")
    xlo, xhi = float(x.min()), float(x.max())
    crit = d.critical_phases
    if m_circles is not None and len(m_circles):
        X, Y, T_db = d.closed_loop_grid()
        cs = a.contour(X, Y, T_db, levels=sorted(float(v) for v in m_circles), colors="0.6",
                       linewidths=0.6, linestyles=":")
        cs.set_gid("m-circles")
        a.clabel(cs, fmt=db_label, fontsize=7)
    a.plot(crit, np.zeros_like(crit), "+", color=CRITICAL_COLOR, ms=12, mew=2.5,
           gid="critical-points", label="critical point")
    gc_ok, pc_ok = d.gc_index >= 0, d.pc_index >= 0
    gi, pi_ = d.gc_index[gc_ok], d.pc_index[pc_ok]
    if gi.size:
        a.plot(x[gi], y[gi], "o", color=GC_COLOR, ms=6, gid="gain-crossovers",
               label="gain crossover (PM, DM)")
        a.hlines(y[gi], d.gc_critical_phase, x[gi], color=GC_COLOR, lw=2, gid="pm-bars")
        for xi, yi, pm, dm in zip(x[gi], y[gi], m.phase_margin[gc_ok], m.delay_margin[gc_ok],
                                  strict=True):
            right = xi > 0.5 * (xlo + xhi)   # keep the text inside the axes
            a.annotate(pm_text(pm, dm), (xi, yi), xytext=(-6 if right else 6, 6),
                       textcoords="offset points", ha="right" if right else "left",
                       fontsize=8, color=GC_COLOR, gid="pm-text")
    if pi_.size:
        a.plot(x[pi_], y[pi_], "s", color=PC_COLOR, ms=6, gid="phase-crossovers",
               label="phase crossover (GM)")
        a.vlines(d.pc_critical_phase, y[pi_], 0.0, color=PC_COLOR, lw=2, gid="gm-bars")
        for xi, yi, gm in zip(x[pi_], y[pi_], m.gain_margin[pc_ok], strict=True):
            a.annotate(gm_text(gm), (xi, yi), xytext=(6, -10), textcoords="offset points",
                       fontsize=8, color=PC_COLOR, gid="gm-text")
    if db_limits is not None:
        a.set_ylim(*db_limits)
    a.set_xlabel("∠L [deg]")
    a.set_ylabel("|L| [dB]")
    a.xaxis.set_major_locator(plt.MultipleLocator(degree_step(xhi - xlo)))
    a.grid(True, alpha=GRID_ALPHA)
    a.legend(loc="best", fontsize=8)
    a.set_title(title if title is not None else
                f"Nichols: {loop_name(d.sysname)} ({stability_text(m)})")
    return control_plot(fig, (a,), before)
