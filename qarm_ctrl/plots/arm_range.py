r"""Margins against the arm angle: a :class:`~qarm_ctrl.analysis.survey.MarginSurvey`
drawn over :math:`q_1` (``Design.survey()`` surveys the design's arm angles)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import control
import numpy as np
from matplotlib.axes import Axes

from qarm_ctrl.analysis.survey import MarginSurvey
from qarm_ctrl.plots._common import (
    CRITICAL_COLOR,
    GRID_ALPHA,
    color,
    control_plot,
    line_counts,
    new_axes,
)

__all__ = ["arm_range_plot"]

#: (row attribute, axis label, scale, requirement attribute) per panel.
_PANELS = (
    ("pm_deg", "PM [deg]", 1.0, "phase_margin_deg"),
    ("gm_increase_db", "GM, gain up [dB]", 1.0, "gain_margin_db"),
    ("gm_reduction_db", "GM, gain down [dB]", -1.0, "gain_reduction_margin_db"),
    ("dm_s", "DM [ms]", 1e3, "delay_margin_s"),
    ("ms", "$M_s$", 1.0, "max_sensitivity"),
)


def arm_range_plot(survey: MarginSurvey, *, points: Sequence[str] | None = None,
                   controller: str | None = None, ax: Sequence[Axes] | None = None,
                   title: str | None = None) -> control.ControlPlot:
    r"""Phase, gain (both ways) and delay margins and :math:`M_s` against the arm angle.

    One line per analysis point, the requirement as a dashed red line, and the arm
    angles at which the closed loop is not stable shaded (there the margins of a loop
    mean nothing).  Gain-reduction margins are drawn as positive dB (how far the gain
    may drop).

    Parameters
    ----------
    survey : MarginSurvey
        E.g. ``design.survey()`` (every analysis point at the design's arm angles).
    points : sequence of str, optional
        Analysis points to draw (default: every point in ``survey``).
    controller : str, optional
        The controller variant to draw when ``survey`` holds several (default: the
        first).
    ax : sequence of 5 Axes, optional
        Axes to draw into (one per panel).
    title : str, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` of shape (5, 1) sharing the :math:`q_1` axis [deg]; lines
        ``gid="<point>:<row attribute>"``, requirement lines ``gid="requirement"``.

    Raises
    ------
    ValueError
        If ``survey`` has no rows for ``controller`` or ``points``.

    Examples
    --------
    >>> from qarm_ctrl import Design
    >>> s = Design.paper("hover").survey(points=["tau_y"], arm_angles_deg=[-90, 0, 90])
    >>> cp = arm_range_plot(s)
    >>> cp.axes.shape
    (5, 1)
    """
    controllers = list(dict.fromkeys(r.controller for r in survey))
    if not controllers:
        raise ValueError("survey: has no rows")
    controller = controller or controllers[0]
    rows = survey.select(controller=controller).rows
    if not rows:
        raise ValueError(f"controller = {controller!r}: the survey has "
                         f"{', '.join(controllers)}")
    available = list(dict.fromkeys(r.point for r in rows))
    points = available if points is None else list(points)
    missing = [p for p in points if p not in available]
    if missing:
        raise ValueError(f"points: {', '.join(map(repr, missing))} not in the survey "
                         f"(it has {', '.join(available)})")
    fig, axes = new_axes(ax, len(_PANELS), "arm_range_plot", nrows=len(_PANELS), ncols=1,
                         sharex=True, figsize=(7.5, 9.0))
    before = line_counts(axes)
    req = survey.requirements
    for k, p in enumerate(points):
        pr = sorted((r for r in rows if r.point == p), key=lambda r: r.q1)
        q1 = np.degrees([r.q1 for r in pr])
        stable = np.array([r.stable for r in pr])
        for a, (attr, _label, scale, _req) in zip(axes, _PANELS, strict=True):
            v = np.array([getattr(r, attr) for r in pr], dtype=float) * scale
            v[~stable] = np.nan
            a.plot(q1, v, "o-", ms=3, lw=1.2, color=color(k), gid=f"{p}:{attr}", label=p)
        if k == 0:
            for a in axes:
                for x, s in zip(q1, stable, strict=True):
                    if not s:
                        a.axvspan(x - 0.5 * _step(q1), x + 0.5 * _step(q1),
                                  color=CRITICAL_COLOR, alpha=0.12, lw=0, gid="unstable")
    for a, (_attr, label, scale, req_attr) in zip(axes, _PANELS, strict=True):
        limit = getattr(req, req_attr, None)
        if limit is not None and math.isfinite(limit):
            a.axhline(limit * scale,
                      color=CRITICAL_COLOR, ls="--", lw=1.0, gid="requirement",
                      label="requirement")
        a.set_ylabel(label)
        a.grid(True, alpha=GRID_ALPHA)
    axes[0].legend(loc="best", fontsize=8, ncols=min(4, len(points) + 1))
    axes[-1].set_xlabel("arm angle $q_1$ [deg]")
    fig.suptitle(title if title is not None else
                 f"margins over the arm's range ({controller}; shaded: closed loop unstable)")
    return control_plot(fig, axes, before)


def _step(q1: np.ndarray) -> float:
    return float(np.min(np.diff(q1))) if q1.size > 1 else 10.0
