r"""Figures of the workbench's result objects: compute, then draw.

Every ``*_plot`` function draws a result that an analysis or simulation function
computed (python-control's ``ctrlplot`` split) and returns a
:class:`control.ControlPlot` -- ``cplt.figure``, ``cplt.axes`` (a 2-D array of
matplotlib ``Axes``), ``cplt.lines`` (an array of the same shape, each entry the list
of ``Line2D`` drawn into that axes) and ``cplt.legend`` -- as python-control's own plot
functions do.  None of them computes anything, calls ``plt.show()`` or writes a file;
pass ``ax`` to draw into existing axes.  Colours follow the default property cycle by
position (``C0``, ``C1``, ...), so a figure is the same on every run.

One module per concept: ``loop`` (Bode, Nichols), ``nyquist``, ``sensitivity``,
``robustness``, ``time``, ``arm_range`` (margins against the arm angle), ``compare``
(several designs' loops and poles overlaid) and ``realism`` (a realism study's margins
and bandwidth limits per effect).  The
numerics behind them are in :mod:`qarm_ctrl.analysis` (docs/analysis.md, section 17).
"""

from qarm_ctrl.analysis.responses import nyquist_encirclements
from qarm_ctrl.plots.arm_range import arm_range_plot
from qarm_ctrl.plots.compare import bode_overlay_plot, nyquist_overlay_plot, pole_map_plot
from qarm_ctrl.plots.loop import bode_margins_plot, nichols_plot
from qarm_ctrl.plots.nyquist import nyquist_plot
from qarm_ctrl.plots.realism import realism_plot
from qarm_ctrl.plots.robustness import robustness_map_plot
from qarm_ctrl.plots.sensitivity import disturbance_plot, noise_plot, sensitivity_plot
from qarm_ctrl.plots.time import time_history_plot

__all__ = [
    "bode_margins_plot",
    "nyquist_encirclements",
    "nyquist_plot",
    "nichols_plot",
    "sensitivity_plot",
    "disturbance_plot",
    "noise_plot",
    "robustness_map_plot",
    "time_history_plot",
    "arm_range_plot",
    "bode_overlay_plot",
    "nyquist_overlay_plot",
    "pole_map_plot",
    "realism_plot",
]
