r"""Time histories of :class:`~qarm_ctrl.simulation.result.SimulationResult` objects.

:meth:`SimulationResult.plot <qarm_ctrl.simulation.result.SimulationResult.plot>`
delegates here.
"""

from __future__ import annotations

from collections.abc import Sequence

import control
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from qarm_ctrl.plots._common import GRID_ALPHA, color, control_plot, line_counts, new_axes
from qarm_ctrl.simulation.result import SimulationResult

__all__ = ["time_history_plot"]

_ANGLES = {"phi", "theta", "psi", "q1", "phi_d", "theta_d", "psi_ref"}
_SYMBOL = {"phi": "φ", "theta": "θ", "psi": "ψ", "q1": "q₁", "phi_d": "φ_d",
           "theta_d": "θ_d", "psi_ref": "ψ_ref"}
_SIGNAL_UNITS = {
    "x": "m", "y": "m", "z": "m", "vx": "m/s", "vy": "m/s", "vz": "m/s",
    "wx": "rad/s", "wy": "rad/s", "wz": "rad/s", "dq1": "rad/s", "ddq1": "rad/s²",
    "ax_d": "m/s²", "ay_d": "m/s²", "az_d": "m/s²", "T": "N", "T_cmd": "N",
    "tau_x": "N m", "tau_y": "N m", "tau_z": "N m", "tau_x_cmd": "N m", "tau_y_cmd": "N m",
    "tau_z_cmd": "N m", "tau_x_dis": "N m", "tau_y_dis": "N m", "tau_z_dis": "N m",
    "tau_j": "N m", "fe_x": "N", "fe_y": "N", "fe_z": "N", "ee_x": "m", "ee_y": "m",
    "ee_z": "m", "omega_1": "rad/s", "omega_2": "rad/s", "omega_3": "rad/s",
    "omega_4": "rad/s", "saturated": "-",
}


#: The smallest span [unit of the axis] a panel shows: a signal that stays within
#: round-off of a constant (an error of 1e-14 m) is drawn flat, not magnified.
_MIN_SPAN = {"m": 1e-3, "m/s": 1e-3, "m/s²": 1e-2, "deg": 0.1, "rad/s": 1e-2,
             "rad/s²": 1e-2, "N": 1e-2, "N m": 1e-3, "-": 1.0}


def _unit_of(ylabel: str) -> str:
    return ylabel.rsplit("[", 1)[-1].rstrip("]") if "[" in ylabel else "-"


def _history(r: SimulationResult, name: str, errors: bool) -> tuple[np.ndarray, str]:
    v = np.asarray(r[name], dtype=float)
    if errors and f"{name}_ref" in r.signals:
        e = v - np.asarray(r[f"{name}_ref"], dtype=float)
        if name in _ANGLES:       # psi: its error in degrees too
            return np.degrees(e), f"{_SYMBOL[name]} − {_SYMBOL[name]}_ref [deg]"
        return e, f"{name} − {name}_ref [{_SIGNAL_UNITS.get(name, '-')}]"
    if name in _ANGLES:
        return np.degrees(v), f"{_SYMBOL[name]} [deg]"
    return v, f"{name} [{_SIGNAL_UNITS.get(name, '-')}]"


def time_history_plot(
    results: SimulationResult | Sequence[SimulationResult],
    signals: Sequence[str] = ("x", "y", "z", "theta", "phi"),
    *,
    errors: bool = True,
    labels: Sequence[str] | None = None,
    ax: Sequence[Axes] | None = None,
    fig: Figure | None = None,
    title: str | None = None,
) -> control.ControlPlot:
    r"""Time histories of one or several simulations overlaid, one axes per signal.

    Parameters
    ----------
    results : SimulationResult or sequence of SimulationResult
        E.g. the same scenario with ``controller="baseline"`` and ``"dob"``; result
        ``i`` in colour ``C{i}``.
    signals : sequence of str
        Names of :data:`~qarm_ctrl.simulation.result.SIGNALS`.
    errors : bool
        Draw a signal with a reference (``x``, ``y``, ``z``) as its error
        ``x - x_ref`` [m].
    labels : sequence of str, optional
        Legend label per result (default: the controller, with the scenario if the
        results are of different scenarios).
    ax : sequence of Axes, optional
        One axes per signal to draw into.
    fig : Figure, optional
        Draw into this figure instead: its axes if it has one per signal, new ones if
        it has none.
    title : str, optional

    Returns
    -------
    control.ControlPlot
        ``axes`` of shape (n_signals, 1) sharing the time axis [s]; ``lines[i, 0]`` the
        lines drawn for signal ``i``.  Angles (``phi``, ``theta``, ``psi``, ``q1``, their
        references) in degrees; lines ``gid="<label>:<signal>"``; a run stopped as
        diverging gets a dashed vertical line at
        :attr:`~qarm_ctrl.simulation.result.SimulationResult.diverged_at` in its colour
        (``gid="diverged"``), labelled with the time.

    Examples
    --------
    >>> from qarm_ctrl.simulation import simulate
    >>> runs = [simulate("torque-step", controller=c, duration=1.0) for c in ("baseline", "dob")]
    >>> cplt = time_history_plot(runs, ("x", "theta"))
    >>> [a.get_ylabel() for a in cplt.axes[:, 0]]
    ['x − x_ref [m]', 'θ [deg]']
    """
    runs = [results] if isinstance(results, SimulationResult) else list(results)
    if not runs or not all(isinstance(r, SimulationResult) for r in runs):
        raise TypeError("results: a SimulationResult or a non-empty sequence of them")
    signals = [signals] if isinstance(signals, str) else list(signals)
    if not signals:
        raise ValueError("signals: need at least one signal name")
    for r in runs:
        for s in signals:
            r[s]  # noqa: B018 -- raises KeyError naming the signals available
    if labels is None:
        mixed = len({r.scenario for r in runs}) > 1
        labels = [f"{r.scenario}: {r.controller}" if mixed else r.controller for r in runs]
    labels = list(labels)
    if len(labels) != len(runs):
        raise ValueError(f"labels: {len(labels)} given for {len(runs)} results")
    n = len(signals)
    if ax is not None and fig is not None:
        raise ValueError("time_history_plot: give ax or fig, not both")
    if ax is not None:
        fig, axes = new_axes(ax, n, f"time_history_plot with {n} signal(s)")
    elif fig is None:
        fig, axs = plt.subplots(n, 1, sharex=True, figsize=(7.5, 1.7 * n + 0.8), squeeze=False,
                                layout="constrained")
        axes = list(axs[:, 0])
    elif not isinstance(fig, Figure):
        raise TypeError(f"fig must be a matplotlib Figure; got {type(fig).__name__}")
    elif len(fig.axes) == n:
        axes = list(fig.axes)
    elif not fig.axes:
        axes = list(fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0])
    else:
        raise ValueError(f"fig has {len(fig.axes)} axes; time_history_plot needs none or "
                         f"{n} (one per signal)")
    before = line_counts(axes)
    for a, name in zip(axes, signals, strict=True):
        ylabel = name
        lo, hi = np.inf, -np.inf
        for k, (r, lab) in enumerate(zip(runs, labels, strict=True)):
            v, ylabel = _history(r, name, errors)
            a.plot(r.t, v, color=color(k), lw=1.2, gid=f"{lab}:{name}", label=lab,
                   drawstyle="steps-post" if name == "saturated" else "default")
            finite = v[np.isfinite(v)]
            if finite.size:
                lo, hi = min(lo, float(finite.min())), max(hi, float(finite.max()))
            if r.diverged_at is not None:
                a.axvline(r.diverged_at, color=color(k), ls="--", lw=1.0, gid="diverged",
                          label=f"{lab} diverged at {r.diverged_at:.3g} s")
        span = _MIN_SPAN.get(_unit_of(ylabel), 0.0)
        if name == "saturated":         # a 0/1 flag
            a.set_ylim(-0.1, 1.1)
        elif np.isfinite(lo) and hi - lo < span:
            mid = 0.5 * (lo + hi)
            a.set_ylim(mid - 0.55 * span, mid + 0.55 * span)
        a.set_ylabel(ylabel)
        a.grid(True, alpha=GRID_ALPHA)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    scen = ", ".join(dict.fromkeys(r.scenario for r in runs))
    fig.suptitle(title if title is not None else f"{scen}: {' vs '.join(labels)}")
    return control_plot(fig, axes, before)
