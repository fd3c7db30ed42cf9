r"""Several designs on one figure: Bode and Nyquist overlays of a loop, closed-loop poles.

Each function draws responses that :mod:`qarm_ctrl.analysis.responses` computed (or
computes them of the loops given) and returns a :class:`control.ControlPlot`; design
``i`` is drawn in colour ``C{i}``.  :func:`qarm_ctrl.tuning.compare` and its report
(``qarm-ctrl compare --out``) use them; :func:`~qarm_ctrl.plots.sensitivity_plot` and
:func:`~qarm_ctrl.plots.time_history_plot` already overlay several results.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import control
import numpy as np

from qarm_ctrl.plots._common import (
    CRITICAL_COLOR,
    GRID_ALPHA,
    color,
    control_plot,
    line_counts,
    new_axes,
    plain_log_ticks,
)

__all__ = ["bode_overlay_plot", "nyquist_overlay_plot", "pole_map_plot"]


def _labels(labels, n: int, what: str) -> list[str]:
    if labels is None:
        return [f"{what} {k + 1}" for k in range(n)]
    labels = [str(s) for s in labels]
    if len(labels) != n:
        raise ValueError(f"labels: need one per {what} ({n}), got {len(labels)}")
    return labels


def _pm_label(label: str, margins) -> str:
    if margins.phase_margin.size == 0:
        return f"{label} (no gain crossover)"
    k = int(np.argmin(margins.phase_margin))
    return (f"{label}: PM {margins.phase_margin[k]:.1f}° at "
            f"{margins.pm_frequency[k]:.3g} rad/s")


def bode_overlay_plot(loops: Sequence, labels: Sequence[str] | None = None, *,
                      omega=None, ax=None, title: str | None = None) -> control.ControlPlot:
    r"""Bode plots of several SISO loops on one pair of axes.

    Parameters
    ----------
    loops : sequence of BodeResponse, control.StateSpace or control.TransferFunction
        The loops (e.g. one analysis point of each design); a system's response is
        :func:`~qarm_ctrl.analysis.responses.bode_response` of it.
    labels : sequence of str, optional
        Legend label per loop; each gets its smallest phase margin appended.
    omega : array_like, optional
        Frequencies [rad/s] for the systems given (their automatic grids by default).
    ax : (Axes, Axes), optional
        Magnitude and phase axes.
    title : str, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` (2, 1): ``|L|`` [dB] and the unwrapped phase [deg]; loop ``i``'s lines
        have ``gid="L-magnitude-i"`` and ``"L-phase-i"``, its gain crossovers
        ``"gain-crossover-i"``.

    Raises
    ------
    ValueError
        For no loop, or labels that do not match the loops.

    Examples
    --------
    >>> import control
    >>> cplt = bode_overlay_plot([control.tf(25, [1, 10, 10, 10]), control.tf(5, [1, 1])],
    ...                          ["a", "b"])
    >>> cplt.legend[0, 0].get_texts()[0].get_text()
    'a: PM 29.1° at 1.78 rad/s'
    """
    from qarm_ctrl.analysis.responses import BodeResponse, bode_response

    loops = list(loops)
    if not loops:
        raise ValueError("loops: need at least one loop")
    labels = _labels(labels, len(loops), "loop")
    data = [L if isinstance(L, BodeResponse) else bode_response(L, omega=omega) for L in loops]
    fig, axes = new_axes(ax, 2, "bode_overlay_plot", nrows=2, ncols=1, sharex=True)
    before = line_counts(axes)
    a_mag, a_ph = axes
    for k, (d, label) in enumerate(zip(data, labels, strict=True)):
        c = color(k)
        a_mag.semilogx(d.omega, d.magnitude_db, color=c, gid=f"L-magnitude-{k}",
                       label=_pm_label(label, d.margins))
        a_ph.semilogx(d.omega, d.phase_deg, color=c, gid=f"L-phase-{k}")
        for i in d.gc_index:
            a_mag.plot(d.omega[i], d.magnitude_db[i], "o", color=c, ms=4,
                       gid=f"gain-crossover-{k}")
            a_ph.plot(d.omega[i], d.phase_deg[i], "o", color=c, ms=4,
                      gid=f"gain-crossover-{k}")
    a_mag.axhline(0.0, color="k", lw=0.6)
    lo = min(float(np.min(d.phase_deg)) for d in data)
    hi = max(float(np.max(d.phase_deg)) for d in data)
    for n in range(math.floor((lo + 180.0) / 360.0), math.ceil((hi + 180.0) / 360.0) + 1):
        level = -180.0 + 360.0 * n
        if lo - 1 <= level <= hi + 1:
            a_ph.axhline(level, color=CRITICAL_COLOR, lw=0.6, ls="--")
    a_mag.set_ylabel("|L| [dB]")
    a_ph.set_ylabel("∠L [deg]")
    a_ph.set_xlabel("ω [rad/s]")
    for a in axes:
        a.grid(True, which="both", alpha=GRID_ALPHA)
        plain_log_ticks(a.xaxis)
    a_mag.legend(fontsize=7)
    if title:
        a_mag.set_title(title)
    return control_plot(fig, axes, before, (2, 1))


def nyquist_overlay_plot(loops: Sequence, labels: Sequence[str] | None = None, *,
                         compression: str = "rational", ax=None,
                         title: str | None = None) -> control.ControlPlot:
    r"""Nyquist curves of several SISO loops, radially compressed, on one axes.

    Parameters
    ----------
    loops : sequence of NyquistResponse, control.StateSpace or control.TransferFunction
        Continuous-time loops; a system's response is
        :func:`~qarm_ctrl.analysis.responses.nyquist_response` of it.
    labels : sequence of str, optional
        Legend label per loop; each gets its closed-loop verdict ``Z = N + P``.
    compression : {"rational", "log", "none"}
        As :meth:`~qarm_ctrl.analysis.responses.NyquistResponse.compressed`.
    ax : Axes, optional
    title : str, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` (1, 1); loop ``i``'s curve has ``gid="nyquist-i"``, the critical point
        ``gid="critical-point"``.

    Raises
    ------
    ValueError
        For no loop, or labels that do not match the loops.
    """
    from qarm_ctrl.analysis.responses import NyquistResponse, nyquist_response

    loops = list(loops)
    if not loops:
        raise ValueError("loops: need at least one loop")
    labels = _labels(labels, len(loops), "loop")
    data = [L if isinstance(L, NyquistResponse) else nyquist_response(L) for L in loops]
    fig, (a,) = new_axes(ax, 1, "nyquist_overlay_plot", nrows=1, ncols=1)
    before = line_counts([a])
    for k, (d, label) in enumerate(zip(data, labels, strict=True)):
        z = d.compressed(compression)
        unstable = d.encirclements + d.open_loop_rhp_poles
        verdict = "stable" if unstable == 0 else f"{unstable} unstable"
        a.plot(z.real, z.imag, color=color(k), lw=1.0, gid=f"nyquist-{k}",
               label=f"{label} ({verdict})")
    crit = -1.0 + 0.0j      # every compression keeps radius 1 at 1
    a.plot(crit.real, crit.imag, "+", color=CRITICAL_COLOR, ms=10, mew=1.5,
           gid="critical-point")
    if compression == "rational":
        t = np.linspace(0, 2 * np.pi, 241)
        a.plot(np.cos(t), np.sin(t), color="0.6", lw=0.5, ls=":", gid="unit-circle")
    a.set_aspect("equal", adjustable="datalim")
    a.set_xlabel(f"Re L ({compression} radius)" if compression != "none" else "Re L")
    a.set_ylabel("Im L")
    a.grid(True, alpha=GRID_ALPHA)
    a.legend(fontsize=7)
    if title:
        a.set_title(title)
    return control_plot(fig, [a], before, (1, 1))


def pole_map_plot(systems: Sequence, labels: Sequence[str] | None = None, *,
                  damping: float | None = None, ax=None,
                  title: str | None = None) -> control.ControlPlot:
    r"""Closed-loop poles of several systems in the s-plane, with a damping line.

    Parameters
    ----------
    systems : sequence of control.StateSpace (or arrays of poles)
        Continuous-time closed loops (e.g. :meth:`Design.closed_loop`), or their poles.
    labels : sequence of str, optional
        Legend label per system; each gets its smallest damping ratio appended.
    damping : float, optional
        Draw the lines of this damping ratio (a requirement, e.g. 0.3).
    ax : Axes, optional
    title : str, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` (1, 1); system ``i``'s poles ``gid="poles-i"``. The real axis is
        symmetric-log so poles from -0.01 to -1000 rad/s are all visible.

    Raises
    ------
    ValueError
        For no system, or labels that do not match them.

    Examples
    --------
    >>> import control
    >>> cplt = pole_map_plot([control.tf(1, [1, 0.2, 1])], ["lightly damped"])
    >>> cplt.legend.get_texts()[0].get_text()
    'lightly damped: ζ_min 0.100'
    """
    systems = list(systems)
    if not systems:
        raise ValueError("systems: need at least one system")
    labels = _labels(labels, len(systems), "system")
    fig, (a,) = new_axes(ax, 1, "pole_map_plot", nrows=1, ncols=1)
    before = line_counts([a])
    reach = 1.0
    for k, (s, label) in enumerate(zip(systems, labels, strict=True)):
        p = np.asarray(s.poles() if hasattr(s, "poles") else s, dtype=complex).ravel()
        mag = np.abs(p)
        zeta = np.where(mag > 0, -p.real / np.where(mag > 0, mag, 1.0), 1.0)
        zmin = float(np.min(zeta)) if p.size else math.nan
        a.plot(p.real, p.imag, "x", color=color(k), ms=5, gid=f"poles-{k}",
               label=f"{label}: ζ_min {zmin:.3f}")
        if p.size:
            reach = max(reach, float(np.max(mag)))
    if damping is not None and 0 < damping < 1:
        r = np.linspace(0.0, reach, 50)
        slope = math.sqrt(1 - damping ** 2) / damping
        for sign in (1, -1):
            a.plot(-r, sign * slope * r, color=CRITICAL_COLOR, lw=0.6, ls="--",
                   gid="damping-line")
    a.axvline(0.0, color="k", lw=0.6)
    a.set_xscale("symlog", linthresh=0.1)
    a.set_yscale("symlog", linthresh=0.1)
    a.set_xlabel("Re s [rad/s]")
    a.set_ylabel("Im s [rad/s]")
    a.grid(True, alpha=GRID_ALPHA)
    a.legend(fontsize=7)
    if title:
        a.set_title(title)
    return control_plot(fig, [a], before, (1, 1))
