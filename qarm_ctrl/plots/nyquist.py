r"""The Nyquist plot of a SISO loop with its encirclement count.

The data are a :class:`~qarm_ctrl.analysis.responses.NyquistResponse` (the indented
contour, its image and :math:`N, P, Z`; see :mod:`qarm_ctrl.analysis.responses`);
given a system, :func:`nyquist_plot` computes it first.  The count alone, without
drawing: :func:`~qarm_ctrl.analysis.responses.nyquist_encirclements` (re-exported
here).
"""

from __future__ import annotations

import math

import control
import numpy as np
from matplotlib.axes import Axes

from qarm_ctrl.analysis.margins import LoopMargins
from qarm_ctrl.analysis.responses import (
    NyquistResponse,
    _compress,
    nyquist_encirclements,
    nyquist_response,
)
from qarm_ctrl.plots._common import (
    CRITICAL_COLOR,
    GC_COLOR,
    GRID_ALPHA,
    PC_COLOR,
    color,
    control_plot,
    line_counts,
    loop_name,
    new_axes,
)

__all__ = ["nyquist_plot", "nyquist_encirclements"]

_COMPRESSION_LABEL = {"rational": "radius 2|L|/(1+|L|)", "log": "radius log₂(1+|L|)",
                      "none": "linear"}


def _arrows(ax: Axes, pts: np.ndarray, fractions, color: str, reverse: bool) -> None:
    """Arrowheads along a polyline at fractions of its length, in traversal direction."""
    seg = np.abs(np.diff(pts))
    if seg.size == 0 or not np.any(seg > 0):
        return
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    for fr in fractions:
        i = int(np.clip(np.searchsorted(cum, fr * cum[-1]), 1, pts.size - 1)) - 1
        while i < seg.size - 1 and seg[i] == 0:
            i += 1
        a, b = (pts[i + 1], pts[i]) if reverse else (pts[i], pts[i + 1])
        ax.annotate("", xy=(b.real, b.imag), xytext=(a.real, a.imag),
                    arrowprops=dict(arrowstyle="-|>", color=color, lw=1.2,
                                    shrinkA=0, shrinkB=0, mutation_scale=14),
                    gid="direction-arrow")


def nyquist_plot(
    data: NyquistResponse | control.TransferFunction | control.StateSpace,
    margins: LoopMargins | None = None,
    *,
    compression: str = "rational",
    indent_radius: float | None = None,
    arrows: int = 2,
    ax: Axes | None = None,
    title: str | None = None,
) -> control.ControlPlot:
    r"""Nyquist plot of a SISO loop with the encirclement count of -1.

    Parameters
    ----------
    data : NyquistResponse, or control.TransferFunction or control.StateSpace
        A :func:`~qarm_ctrl.analysis.responses.nyquist_response`, or the
        continuous-time SISO loop transfer (negative unity feedback) to compute it of
        with ``margins`` and ``indent_radius``.
    margins : LoopMargins, optional
        ``allmargin(L)`` or ``allmargin(L, delay=T)`` (computed if not given, only with
        a system): its crossovers are marked, its delay is drawn, and its closed-loop
        verdict is checked against :math:`Z`.
    compression : {"rational", "log", "none"}
        Radial compression of the drawing
        (:meth:`~qarm_ctrl.analysis.responses.NyquistResponse.compressed`):
        ``"rational"`` draws :math:`|L|` at radius :math:`2|L|/(1+|L|)` (the whole
        plane inside radius 2, :math:`-1` and the unit circle in place).
    indent_radius : float, optional
        Indentation radius :math:`\varepsilon` [rad/s] (only with a system;
        :func:`~qarm_ctrl.analysis.responses.nyquist_response`).
    arrows : int
        Arrowheads per branch, showing the direction of increasing :math:`\omega`.
    ax : Axes, optional
        Axes to draw into.
    title : str, optional
        First title line (default: the loop's name); the second line always gives
        :math:`N, P, Z`.

    Returns
    -------
    control.ControlPlot
        One axes: the curve for :math:`\omega > 0` (solid, ``gid="nyquist-positive"``)
        and :math:`\omega < 0` (dashed, ``gid="nyquist-negative"``), the images of the
        indentation arcs (dotted, ``gid="nyquist-indentation"``), :math:`-1`
        (``gid="critical-point"``), the unit circle (``gid="unit-circle"``),
        gain and phase crossovers, direction arrows and the title
        ``"... N = -1, P = 1, Z = N + P = 0"``.

    Warns
    -----
    RuntimeWarning
        From :func:`~qarm_ctrl.analysis.responses.nyquist_response`, if :math:`Z`
        disagrees with ``margins.unstable_closed_loop_poles``.

    Examples
    --------
    >>> import control
    >>> cplt = nyquist_plot(control.tf(2, [1, -1]))
    >>> cplt.axes[0, 0].get_title().splitlines()[-1]
    'N = -1, P = 1, Z = N + P = 0'
    """
    if compression not in _COMPRESSION_LABEL:
        raise ValueError(f"compression = {compression!r}: must be one of "
                         f"{', '.join(_COMPRESSION_LABEL)}")
    if isinstance(data, NyquistResponse):
        if margins is not None or indent_radius is not None:
            raise ValueError("nyquist_plot: margins and indent_radius belong to the "
                             "computation; the NyquistResponse was computed with its own")
        c = data
    else:
        c = nyquist_response(data, margins=margins, indent_radius=indent_radius)
    m = c.margins
    fig, (a,) = new_axes(ax, 1, "nyquist_plot", nrows=1, ncols=1, figsize=(6.4, 7.4))
    before = line_counts((a,))
    up = c.compressed(compression)
    a.plot(up.real, up.imag, color=color(0), lw=1.5, gid="nyquist-positive", label="ω > 0")
    a.plot(up.real, -up.imag, color=color(0), lw=1.2, ls="--", gid="nyquist-negative",
           label="ω < 0")
    if c.indentation.any():
        ind = np.where(c.indentation, up, np.nan)
        eps = c.indent_radius
        what = (f"indentation, |s| = {eps:.2g} rad/s ({c.integrators} integrator"
                f"{'s' if c.integrators != 1 else ''})" if math.isfinite(eps)
                else "indentation (imaginary-axis poles)")
        a.plot(np.concatenate([ind.real, [np.nan], ind.real]),
               np.concatenate([ind.imag, [np.nan], -ind.imag]), color=color(1), lw=2.0,
               ls=":", gid="nyquist-indentation", label=what)
    if arrows > 0:
        fr = (np.arange(arrows) + 0.5) / arrows
        _arrows(a, up, fr, color(0), reverse=False)
        _arrows(a, np.conj(up), fr, color(0), reverse=True)
    th = np.linspace(0, 2 * np.pi, 361)
    a.plot(np.cos(th), np.sin(th), color="0.5", lw=0.8, ls="--", gid="unit-circle",
           label="|L| = 1")
    if compression == "rational":
        a.plot(2 * np.cos(th), 2 * np.sin(th), color="0.75", lw=0.8, gid="infinity-circle",
               label="|L| = ∞")
    a.axhline(0, color="0.6", lw=0.5)
    a.axvline(0, color="0.6", lw=0.5)
    if m.pm_frequency.size:
        g = _compress(c.gc_response, compression)
        a.plot(g.real, g.imag, "o", color=GC_COLOR, ms=6, gid="gain-crossovers",
               label="gain crossover")
    if m.gain_margin.size:
        p = _compress(c.pc_response, compression)
        a.plot(p.real, p.imag, "s", color=PC_COLOR, ms=6, gid="phase-crossovers",
               label="phase crossover")
    a.plot([-1.0], [0.0], "+", color=CRITICAL_COLOR, ms=14, mew=2.5, gid="critical-point",
           label="−1")
    if compression == "rational":
        a.set_xlim(-2.15, 2.15)
        a.set_ylim(-2.15, 2.15)
        a.set_aspect("equal", adjustable="box")
    else:
        a.set_aspect("equal", adjustable="datalim")
    note = "Re L" if compression == "none" else f"Re L  ({_COMPRESSION_LABEL[compression]})"
    a.set_xlabel(note)
    a.set_ylabel("Im L")
    a.grid(True, alpha=GRID_ALPHA)
    # Below the x label (which reaches about -0.12 of the axes height), not over it.
    a.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=8,
             frameon=False)

    check = f"allmargin: {m.unstable_closed_loop_poles} unstable"
    agrees = c.agrees_with_eigenvalues
    if agrees is not None:
        check += " (agrees)" if agrees else " (DISAGREES)"
    a.text(0.99, 0.01, f"N = {c.N} clockwise encirclements of −1\nP = {c.P} open-loop "
           f"RHP poles\nZ = N + P = {c.Z} closed-loop RHP poles\n{check}",
           transform=a.transAxes, ha="right", va="bottom", fontsize=8, gid="nyquist-count",
           bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.9))
    head = title if title is not None else f"Nyquist: {loop_name(c.sysname)}"
    a.set_title(f"{head}\nN = {c.N}, P = {c.P}, Z = N + P = {c.Z}")
    return control_plot(fig, (a,), before)
