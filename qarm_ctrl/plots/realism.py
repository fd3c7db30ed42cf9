r"""What each implementation effect does to a design: :func:`realism_plot`.

A dot plot of :func:`qarm_ctrl.realism.realism_study`'s result (docs/realism.md,
section 5): one row per effect; on the left the phase margin at each analysis point
(the arm hanging), on the right the observer bandwidth factor at which the effect turns
the loop unstable (log scale; an arrow where it stays stable up to the largest factor
searched).  The report's realism section and ``qarm-ctrl realism --out`` draw it.
"""

from __future__ import annotations

import math

import control
import numpy as np

from qarm_ctrl.plots._common import (
    CRITICAL_COLOR,
    GRID_ALPHA,
    color,
    control_plot,
    line_counts,
    new_axes,
)

__all__ = ["realism_plot"]


def realism_plot(study, controller: str = "dob", *, ax=None,
                 title: str | None = None) -> control.ControlPlot:
    r"""Phase margins and observer bandwidth limits per effect of a realism study.

    Parameters
    ----------
    study : RealismStudy
        :func:`~qarm_ctrl.realism.realism_study`'s result.
    controller : {"dob", "baseline"}
        Whose margins the left panel shows (the limits are the DOB's).
    ax : sequence of two Axes, optional
    title : str, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` (1, 2). Left: point ``i``'s phase margins ``gid="pm-<point>"`` (an open
        marker where the closed loop is unstable somewhere over the arm's range).
        Right: the limits ``gid="limit"``, those stable up to the largest factor
        ``gid="limit-none"``, and factor 1 (the design's own bandwidths)
        ``gid="design"``.

    Raises
    ------
    ValueError
        For a controller the study has no row of.
    """
    from qarm_ctrl.realism import MAX_FACTOR

    effects = list(study.effects)
    rows = {r["effect"]: r for r in study.rows if r["controller"] == controller}
    if not rows:
        have = sorted({r["controller"] for r in study.rows})
        raise ValueError(f"controller = {controller!r}: the study has rows of "
                         f"{', '.join(have) or 'no controller'}")
    fig, (a, b) = new_axes(ax, 2, "realism_plot", nrows=1, ncols=2, sharey=True,
                           figsize=(8.0, 0.45 * len(effects) + 1.6))
    before = line_counts([a, b])
    y = np.arange(len(effects))[::-1].astype(float)
    npts = max(len(study.points), 1)
    for k, p in enumerate(study.points):
        off = (k - (npts - 1) / 2) * 0.18
        pm = np.array([rows[e]["margins"][p]["phase_margin_deg"] if e in rows else math.nan
                       for e in effects], dtype=float)
        stable = np.array([bool(rows[e]["stable"]) if e in rows else False
                           for e in effects])
        a.plot(np.where(stable, pm, np.nan), y + off, "o", color=color(k), ms=5,
               gid=f"pm-{p}", label=p)
        a.plot(np.where(stable, np.nan, pm), y + off, "o", mfc="none", color=color(k),
               ms=5, gid=f"pm-{p}-unstable")
    a.axvline(0.0, color=CRITICAL_COLOR, lw=0.6)
    a.set_xlabel("phase margin [deg] (arm hanging)")
    a.set_yticks(y, effects)
    a.grid(True, alpha=GRID_ALPHA)
    a.legend(fontsize="small", loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=npts,
             title=f"{controller} (open marker: unstable over the arm's range)",
             title_fontsize="x-small", frameon=False)
    limits = {lim.effect: lim for lim in study.limits}
    fac = np.array([limits[e].factor if e in limits and limits[e].factor else math.nan
                    for e in effects], dtype=float)
    none = np.array([e in limits and limits[e].factor is None for e in effects])
    b.plot(fac, y, "s", color="k", ms=5, gid="limit", label="unstable from")
    b.plot(np.where(none, MAX_FACTOR, np.nan), y, ">", color="0.5", ms=6,
           gid="limit-none", label=f"stable to {MAX_FACTOR:g}×")
    b.axvline(1.0, color=CRITICAL_COLOR, lw=0.8, ls="--", gid="design")
    b.set_xscale("log")
    b.set_xlim(1.0 / 4.0, 2.0 * MAX_FACTOR)
    b.set_xlabel("observer bandwidth factor (g₁, g₂, g₃ scaled)")
    b.grid(True, alpha=GRID_ALPHA)
    if limits:
        b.legend(fontsize="small", loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=2,
                 frameon=False)
    if title:
        fig.suptitle(title)
    return control_plot(fig, [a, b], before, shape=(1, 2))
