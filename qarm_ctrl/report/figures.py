"""The report's figures, drawn by :mod:`qarm_ctrl.plots` (one definition, two uses).

Each function takes the computed result and returns the
:class:`matplotlib.figure.Figure` of the plot function's
:class:`control.ControlPlot`: the report embeds figures (a
:class:`~qarm_ctrl.report.document.FigureBlock` holds one), so the report's figure is
exactly what a user gets from the plot function with the same arguments.
"""

from __future__ import annotations

from collections.abc import Sequence

from matplotlib.figure import Figure

from qarm_ctrl import plots

__all__ = ["bode", "nyquist", "nichols", "sensitivity", "robustness", "time_history",
           "arm_range"]


def bode(L, margins, title: str) -> Figure:
    """Bode magnitude and phase of ``L`` with every crossover of ``margins`` marked."""
    return plots.bode_margins_plot(L, margins, title=title).figure


def nyquist(L, margins, title: str) -> Figure:
    """Nyquist plot of ``L`` with its encirclement count, checked against ``margins``."""
    return plots.nyquist_plot(L, margins, title=title).figure


def nichols(L, margins, title: str) -> Figure:
    """Nichols chart of ``L``: gain [dB] against phase [deg], margins marked."""
    return plots.nichols_plot(L, margins, title=title).figure


def sensitivity(results, labels: Sequence[str], title: str) -> Figure:
    """|S| and |T| of several :class:`~qarm_ctrl.analysis.LoopSensitivity` results."""
    return plots.sensitivity_plot(list(results), labels=list(labels), title=title).figure


def robustness(result, quantity: str, title: str, *, raster: bool = False) -> Figure:
    """A (g, J/J_n) map of one :class:`~qarm_ctrl.analysis.RobustnessMap` quantity.

    ``raster``: draw the map's cells as an image inside the vector axes (for dense grids,
    whose cells would otherwise be tens of thousands of vector quads).
    """
    fig = plots.robustness_map_plot(result, quantity=quantity, title=title).figure
    # matplotlib rasterises a colour bar of 50 colours or more; the report keeps it vector
    # (and the map too) unless the map is dense.
    for ax in fig.axes:
        for c in ax.collections:
            if type(c).__name__ == "QuadMesh":
                c.set_rasterized(raster)
    return fig


def time_history(results, labels: Sequence[str], signals: Sequence[str],
                 title: str) -> Figure:
    """Time histories of several runs of one scenario (errors against the reference)."""
    return plots.time_history_plot(list(results), tuple(signals), labels=list(labels),
                                   title=title).figure


def arm_range(survey, title: str) -> Figure:
    """PM, GM both ways, DM and Ms of a :class:`~qarm_ctrl.analysis.MarginSurvey`
    against the arm angle, one line per analysis point."""
    return plots.arm_range_plot(survey, title=title).figure
