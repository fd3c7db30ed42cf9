r"""The robustness-map plot: one quantity of a
:class:`~qarm_ctrl.analysis.robustness.RobustnessMap` over (observer bandwidth, inertia
ratio), which :func:`~qarm_ctrl.analysis.robustness.robustness_map` computes.
"""

from __future__ import annotations

import math
import warnings

import control
import matplotlib.pyplot as plt
import numpy as np
from matplotlib import colors as mcolors
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from qarm_ctrl.analysis.robustness import RobustnessMap
from qarm_ctrl.plots._common import control_plot, db, line_counts, new_axes, plain_log_ticks

__all__ = ["robustness_map_plot"]

#: quantity -> (label, unit, scale, norm kind, masked where unstable)
_MAP_QUANTITIES = {
    "stable": ("closed loop", "", 1.0, "bool", False),
    "delay_margin": ("delay margin", "ms", 1e3, "log", True),
    "small_gain_delay": ("small-gain delay bound", "ms", 1e3, "log", True),
    "phase_margin": ("phase margin", "deg", 1.0, "linear", True),
    "gain_margin": ("binding gain margin", "dB", "dB", "linear", True),
    "gain_margin_lower": ("gain-reduction margin", "dB", "dB", "linear", True),
    "gain_margin_upper": ("gain-increase margin", "dB", "dB", "linear", True),
    "crossover_frequency": ("gain crossover", "rad/s", 1.0, "log", True),
    "max_real_pole": ("largest real part of the closed-loop poles", "1/s", 1.0, "linear",
                      False),
    "max_abs_pole": ("largest |pole| (sampled loop)", "-", 1.0, "linear", False),
}


def _edges(v: np.ndarray) -> np.ndarray:
    lv = np.log(v)
    if v.size == 1:
        return np.exp(lv[0] + np.array([-0.2, 0.2]))
    mid = 0.5 * (lv[1:] + lv[:-1])
    return np.exp(np.concatenate([[2 * lv[0] - mid[0]], mid, [2 * lv[-1] - mid[-1]]]))


def _nominal(result: RobustnessMap, nominal) -> tuple[float, float] | None:
    """The point to mark: none, the map's own (:meth:`RobustnessMap.nominal_point`), or
    the one given."""
    if nominal is None or nominal is False:
        return None
    if isinstance(nominal, str):
        if nominal != "paper":
            raise ValueError(f"nominal = {nominal!r}: give (ratio, bandwidth), True or None")
        warnings.warn("robustness_map_plot(nominal='paper') is now nominal=True: the point "
                      "of the vehicle the map was computed for (its params), whichever it "
                      "is", FutureWarning, stacklevel=3)
        return result.nominal_point()
    if nominal is True:
        return result.nominal_point()
    rho, g = nominal
    return float(rho), float(g)


def robustness_map_plot(
    result: RobustnessMap,
    *,
    quantity: str = "delay_margin",
    q_order: int | None = None,
    delay: float | None = None,
    sample_time: float | None = None,
    nominal: tuple[float, float] | bool | str | None = None,
    cmap: str | None = None,
    ax: Axes | None = None,
    title: str | None = None,
) -> control.ControlPlot:
    r"""A 2-D map of one robustness quantity over inertia ratio and observer bandwidth.

    Parameters
    ----------
    result : RobustnessMap
        From :func:`~qarm_ctrl.analysis.robustness.robustness_map`.
    quantity : str
        A field of the map: ``"delay_margin"`` and ``"small_gain_delay"`` (drawn in
        ms, log colour scale), ``"stable"``, ``"phase_margin"`` [deg],
        ``"gain_margin"``, ``"gain_margin_lower"``, ``"gain_margin_upper"`` [dB],
        ``"crossover_frequency"`` [rad/s], ``"max_real_pole"`` [1/s],
        ``"max_abs_pole"`` [-].
    q_order, delay, sample_time
        The slice of the other axes, as for :meth:`RobustnessMap.sel` (defaults: the
        first Q order and delay, continuous time if on the grid).
    nominal : (ratio, bandwidth), True or None
        A point to mark (star); ``True``: the vehicle the map was computed for,
        :meth:`RobustnessMap.nominal_point` (the inertia ratio :math:`J/J_n` of its
        parameters with the arm hanging, and its gains' observer bandwidth of the
        axis).  ``"paper"``, the former spelling, means the same (with a
        ``FutureWarning``).
    cmap : str, optional
        Colour map (default ``"viridis"``; ``"stable"`` uses red/green).
    ax : Axes, optional
    title : str, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` of shape (1, 1) (the colour bar is the figure's second axes).  Cells
        coloured by the quantity (a ``QuadMesh``, ``gid="robustness-map"``)
        with the bandwidth :math:`g` [rad/s] on x and :math:`J/J_n` [-] on y (log
        axes), a colour bar labelled with the unit, margins of unstable cells greyed
        out (``"unstable"``), infinite margins in the colour bar's "over" colour, the
        stability boundary as a black contour (``gid="stability-boundary"``) and the
        nominal point (``gid="nominal"``).

    Examples
    --------
    >>> import numpy as np
    >>> from qarm_ctrl.analysis import robustness_map
    >>> m = robustness_map("pitch", ratios=np.geomspace(0.5, 2, 4),
    ...                    bandwidths=np.geomspace(1, 100, 4), delays=[0.01])
    >>> cplt = robustness_map_plot(m, nominal=True)
    >>> cplt.figure.axes[1].get_ylabel()
    'delay margin [ms]'
    >>> star = [ln for ln in cplt.lines[0, 0] if ln.get_gid() == "nominal"][0]
    >>> round(float(star.get_ydata()[0]), 4)        # J/J_n of Table 2's vehicle
    1.1985
    """
    if not isinstance(result, RobustnessMap):
        raise TypeError(f"result must be a RobustnessMap; got {type(result).__name__}")
    if quantity not in _MAP_QUANTITIES:
        raise ValueError(f"quantity = {quantity!r}: must be one of {', '.join(_MAP_QUANTITIES)}")
    label, unit, scale, kind, mask_unstable = _MAP_QUANTITIES[quantity]
    point = _nominal(result, nominal)
    io, idl, it = result._where(q_order, delay, sample_time)
    raw = np.asarray(getattr(result, quantity)[:, :, io, idl, it])
    stable = np.asarray(result.stable[:, :, io, idl, it], dtype=bool)
    ro, bo = np.argsort(result.ratios), np.argsort(result.bandwidths)
    ratios, bws = result.ratios[ro], result.bandwidths[bo]
    raw, stable = raw[np.ix_(ro, bo)], stable[np.ix_(ro, bo)]

    fig, (a,) = new_axes(ax, 1, "robustness_map_plot", nrows=1, ncols=1, figsize=(7, 5.5))
    before = line_counts((a,))
    xe, ye = _edges(bws), _edges(ratios)
    if kind == "bool":
        cm = mcolors.ListedColormap(["#e8a09a", "#9fd3a8"])
        norm = mcolors.BoundaryNorm([-0.5, 0.5, 1.5], cm.N)
        mesh = a.pcolormesh(xe, ye, raw.astype(float), cmap=cm, norm=norm, gid="robustness-map")
        cb = fig.colorbar(mesh, ax=a, ticks=[0, 1])
        cb.ax.set_yticklabels(["unstable", "stable"])
        cb.set_label("closed loop")
        extend = "neither"
    else:
        vals = raw.astype(float)
        with np.errstate(divide="ignore", invalid="ignore"):
            vals = db(vals) if scale == "dB" else vals * scale
        bad = ~np.isfinite(vals) & ~np.isinf(vals)
        if mask_unstable:
            bad |= ~stable
        fin = vals[np.isfinite(vals) & ~bad]
        over = bool(np.any(np.isposinf(vals) & ~bad))
        under = bool(np.any(np.isneginf(vals) & ~bad))
        base = plt.get_cmap(cmap or "viridis")
        cm = base.with_extremes(bad="0.82", over="#e377c2", under="0.3")
        if fin.size == 0:
            vmin, vmax = 0.0, 1.0
        else:
            vmin, vmax = float(fin.min()), float(fin.max())
            if vmin == vmax:
                vmin, vmax = vmin - 0.5 * max(abs(vmin), 1.0), vmax + 0.5 * max(abs(vmax), 1.0)
        if kind == "log" and fin.size and fin.min() > 0 and vmax / vmin > 10:
            norm = mcolors.LogNorm(vmin=vmin, vmax=vmax)
        else:
            norm = mcolors.Normalize(vmin=vmin, vmax=vmax)
        # Infinite values drawn in the colour bar's over/under colours.
        shown = np.where(np.isposinf(vals), vmax + 10 * (abs(vmax) + 1), vals)
        shown = np.where(np.isneginf(shown),
                         vmin / 10 if vmin > 0 else vmin - 10 * (abs(vmin) + 1), shown)
        mesh = a.pcolormesh(xe, ye, np.ma.masked_array(shown, bad), cmap=cm, norm=norm,
                            gid="robustness-map")
        extend = {(True, True): "both", (True, False): "max", (False, True): "min",
                  (False, False): "neither"}[(over, under)]
        cb = fig.colorbar(mesh, ax=a, extend=extend)
        cb.set_label(f"{label} [{unit}]")
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlim(xe[0], xe[-1])
    a.set_ylim(ye[0], ye[-1])
    handles = []
    if kind != "bool" and mask_unstable and not stable.all():
        handles.append(Patch(color="0.82", label="unstable"))
    if kind != "bool" and extend in ("max", "both"):
        handles.append(Patch(color=cm.get_over(), label="∞"))
    if stable.shape[0] >= 2 and stable.shape[1] >= 2 and stable.any() and not stable.all():
        # Cell centres padded with the outer cell edges, so the boundary reaches them.
        xs = np.concatenate([[xe[0]], bws, [xe[-1]]])
        ys = np.concatenate([[ye[0]], ratios, [ye[-1]]])
        st = np.pad(stable.astype(float), 1, mode="edge")
        cs = a.contour(xs, ys, st, levels=[0.5], colors="k", linewidths=1.8)
        cs.set_gid("stability-boundary")
        handles.append(Line2D([], [], color="k", lw=1.8, label="stability boundary"))
    if point is not None:
        rho, g = point
        a.plot([g], [rho], "*", color="white", mec="k", ms=15, mew=1.2, gid="nominal")
        text = f"nominal: J/J_n = {rho:.4g}, g = {g:.4g} rad/s"
        if xe[0] <= g <= xe[-1] and ye[0] <= rho <= ye[-1]:
            i = int(np.argmin(np.abs(np.log(ratios / rho))))
            j = int(np.argmin(np.abs(np.log(bws / g))))
            if kind == "bool":
                text += f" ({'stable' if stable[i, j] else 'unstable'})"
            elif mask_unstable and not stable[i, j]:
                text += " (unstable)"
            else:
                v = float(vals[i, j])
                text += f" ({v:.3g} {unit})" if math.isfinite(v) else f" ({v} {unit})"
        handles.append(Line2D([], [], ls="", marker="*", color="white", mec="k", ms=12,
                              label=text))
    if handles:
        a.legend(handles=handles, loc="best", fontsize=8, framealpha=0.9)
    a.set_xlabel("observer bandwidth g [rad/s]")
    a.set_ylabel("inertia ratio J/J_n [-]")
    plain_log_ticks(a.xaxis)
    plain_log_ticks(a.yaxis)
    T = result.sample_times[it]
    where = "continuous" if T is None else f"T_s = {T * 1e3:.4g} ms"
    head = title if title is not None else (
        f"{result.axis} axis ({result.loop}): {label}")
    a.set_title(f"{head}\nQ order {result.q_orders[io]}, delay "
                f"{result.delays[idl] * 1e3:.4g} ms, {where}", fontsize=10)
    return control_plot(fig, (a,), before)
