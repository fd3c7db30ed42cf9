"""What the figures of :mod:`qarm_ctrl.plots` share: axes, colours, labels, the return."""

from __future__ import annotations

import math
from collections.abc import Sequence

import control
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from qarm_ctrl.analysis.margins import LoopMargins

GRID_ALPHA = 0.3
CRITICAL_COLOR = "tab:red"
GC_COLOR = "tab:green"    # gain crossovers (PM, DM)
PC_COLOR = "tab:purple"   # phase crossovers (GM)


def color(k: int) -> str:
    """Colour ``k`` of the default property cycle (``C0``, ``C1``, ...)."""
    return f"C{k % 10}"


def db(x) -> np.ndarray:
    """Magnitude in dB (display units)."""
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(x))


def db_scalar(g: float) -> float:
    if g <= 0:
        return -math.inf
    return 20.0 * math.log10(g) if math.isfinite(g) else math.inf


def new_axes(ax, n: int, what: str, **subplots) -> tuple[Figure, list[Axes]]:
    """``n`` axes: new ones in a new figure, or the ``ax`` given (one or a sequence)."""
    if ax is None:
        fig, axes = plt.subplots(**subplots, squeeze=False, layout="constrained")
        return fig, list(np.ravel(axes))[:n]
    axes = [ax] if isinstance(ax, Axes) else list(np.ravel(np.asarray(ax, dtype=object)))
    if len(axes) != n or not all(isinstance(a, Axes) for a in axes):
        raise ValueError(f"ax: {what} needs {n} matplotlib Axes; got {ax!r}")
    return axes[0].figure, axes


def line_counts(axes: Sequence[Axes]) -> list[int]:
    """How many lines each axes holds before a plot function draws into it."""
    return [len(a.lines) for a in axes]


def control_plot(fig: Figure, axes: Sequence[Axes], before: Sequence[int],
                 shape: tuple[int, int] | None = None) -> control.ControlPlot:
    """The :class:`control.ControlPlot` of what a plot function drew.

    ``axes`` in row-major order of ``shape`` (default one column); ``lines[i, j]`` is the
    list of the ``Line2D`` drawn into ``axes[i, j]`` by this call (those it held before,
    ``before``, are left out), ``legend`` the axes' legend (an array of them, ``None``
    where there is none, for more than one axes), as python-control's plot functions
    return.
    """
    shape = (len(axes), 1) if shape is None else shape
    ax_arr = np.empty(shape, dtype=object)
    lines = np.empty(shape, dtype=object)
    legends = np.empty(shape, dtype=object)
    for k, (a, n0) in enumerate(zip(axes, before, strict=True)):
        idx = np.unravel_index(k, shape)
        ax_arr[idx] = a
        lines[idx] = list(a.lines[n0:])
        legends[idx] = a.get_legend()
    legend = legends[0, 0] if legends.size == 1 else legends
    return control.ControlPlot(lines, ax_arr, fig, legend)


def degree_step(span: float) -> float:
    """A tick step [deg], a multiple of 45, giving at most 8 intervals over ``span``."""
    for step in (45.0, 90.0, 180.0, 360.0, 720.0):
        if span / step <= 8:
            return step
    return 360.0 * math.ceil(span / 360.0 / 8)


def _plain(v: float, _pos=None) -> str:
    return f"{v:g}"


def _plain_2_5(v: float, _pos=None) -> str:
    return f"{v:g}" if round(v / 10 ** math.floor(math.log10(v)), 6) in (2, 5) else ""


def db_label(v: float) -> str:
    """A contour label in dB."""
    return f"{v:g} dB"


def plain_log_ticks(axis) -> None:
    """Log-axis tick labels as plain numbers (0.5, 1, 2) rather than 5x10^-1.

    The formatters are module-level functions, so a figure can be pickled (the report
    draws its figures in other processes).
    """
    lo, hi = sorted(axis.get_view_interval())
    if lo > 0 and hi / lo <= 1e3:
        axis.set_major_formatter(plt.FuncFormatter(_plain))
        axis.set_minor_formatter(plt.FuncFormatter(_plain_2_5))


def loop_name(sysname: str) -> str:
    """The loop's name for a title: ``"L"`` for python-control's generic ``sys[3]``."""
    name = sysname or ""
    return "L" if name.startswith("sys[") or not name else name


def pm_text(pm: float, dm: float) -> str:
    return f"PM {pm:.1f}°\nDM {dm * 1e3:.4g} ms"


def gm_text(gm: float) -> str:
    return f"GM {db_scalar(gm):+.1f} dB"


def where_text(w: float) -> str:
    return "ω = 0" if w == 0 else ("ω = ∞" if math.isinf(w) else f"ω = {w:.4g} rad/s")


def stability_text(m: LoopMargins) -> str:
    if m.stable:
        return "closed loop stable"
    extra = (f", {m.marginal_closed_loop_poles} marginal"
             if m.marginal_closed_loop_poles else "")
    return f"closed loop NOT stable ({m.unstable_closed_loop_poles} unstable{extra})"
