"""The explorer's page: Panel widgets and Bokeh figures around one :class:`Explorer`.

:class:`Explorer` holds the design being explored and the widgets that change it; each
change makes a new design (``Design.replace``), computes
:func:`~qarm_ctrl.explore.compute.linear_views` and updates the margins table and the
Bode, Nichols, Nyquist and pole views at once, then the sensitivity, disturbance and
time responses (:func:`~qarm_ctrl.explore.compute.response_views`).  An invalid entry
shows its message and leaves every view at the last valid design.  See docs/explore.md.
"""

from __future__ import annotations

import dataclasses
import html
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource, Range1d, Span
from bokeh.plotting import figure

from qarm_ctrl.controller.config import VARIANTS
from qarm_ctrl.controller.wiring import ANALYSIS_POINTS
from qarm_ctrl.design import Design
from qarm_ctrl.explore.compute import (
    PERIODIC_NOTE,
    LinearViews,
    ResponseViews,
    apply_changes,
    linear_views,
    periodic_pending,
    response_views,
    with_nyquist,
)
from qarm_ctrl.params import ControllerGains
from qarm_ctrl.requirements import db

__all__ = ["Explorer", "OBSERVER_KEYS", "GAIN_KEYS"]

#: Seconds between a change and the start of the response views (phase 2) in a browser
#: session: the linear views' message leaves the server first (a thread computing the
#: responses holds the interpreter half of the time and slowed it down), and a newer
#: change within this time (typing, a drag) skips the stale responses.
RESPONSE_DELAY = 0.25
#: The observer's keys, first in the sidebar.
OBSERVER_KEYS = ("gains.g_1", "gains.g_2", "gains.g_3")
#: Every other gain (PID and feed-forward), in the order of ControllerGains.
GAIN_KEYS = tuple(f"gains.{f.name}" for f in dataclasses.fields(ControllerGains)
                  if f"gains.{f.name}" not in OBSERVER_KEYS)
_UNITS = {f.name: f.metadata["unit"] for f in dataclasses.fields(ControllerGains)}
_SCENARIOS = ("torque-step", "position-step", "hover-arm", "force-track")
_SIM_SIGNALS = (("theta", "pitch θ [rad]"), ("phi", "roll φ [rad]"), ("x", "x [m]"),
                ("z", "z [m]"), ("q1", "arm q1 [rad]"))
_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
_REQ_LABEL = {"stable": "closed loop stable", "gain_margin": "gain margin (increase)",
              "gain_reduction_margin": "gain margin (reduction)",
              "phase_margin": "phase margin", "delay_margin": "delay margin",
              "max_sensitivity": "peak sensitivity Ms"}


def _fmt(x: float, spec: str, unit: str = "") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if math.isinf(x):
        return ("∞" if x > 0 else "−∞") + (f" {unit}" if unit else "")
    return format(x, spec) + (f" {unit}" if unit else "")


def margins_rows(v: LinearViews) -> list[tuple[str, str, float, str]]:
    """The margins table: ``(key, label, value, text)`` per row (value as computed).

    Parameters
    ----------
    v : LinearViews
    """
    m = v.margins
    rows = [
        ("gain_margin_db", "binding gain margin", m.binding_gain_margin_db,
         _fmt(m.binding_gain_margin_db, "+.2f", "dB")
         + f" at {_fmt(m.binding_gm_frequency, '.4g', 'rad/s')}"),
        ("phase_margin_deg", "binding phase margin", m.binding_phase_margin,
         _fmt(m.binding_phase_margin, ".2f") + "°"
         + f" at {_fmt(m.binding_pm_frequency, '.4g', 'rad/s')}"),
        ("delay_margin_ms", "delay margin", 1e3 * m.binding_delay_margin,
         _fmt(1e3 * m.binding_delay_margin, ".3f", "ms")
         + f" at {_fmt(m.binding_dm_frequency, '.4g', 'rad/s')}"),
        ("disk_margin", "disk margin α (skew 0)", m.disk_margin,
         _fmt(m.disk_margin, ".4f") + f"  (±{_fmt(db(m.disk_gain_margin[1]), '.2f', 'dB')}, "
         f"±{_fmt(m.disk_phase_margin, '.1f')}°)"),
        ("max_sensitivity", "peak sensitivity Ms", v.max_sensitivity,
         _fmt(v.max_sensitivity, ".4f")),
    ]
    for g, w in zip(m.gain_margin, m.gm_frequency, strict=True):
        rows.append(("gm_crossover", "phase crossover", float(db(g)),
                     f"GM {_fmt(float(db(g)), '+.2f', 'dB')} at {_fmt(float(w), '.4g', 'rad/s')}"))
    if v.periodic:
        # a periodic loop's phase margins are the critical phases of a constant complex
        # gain, each at the frequency of the mode that crosses; its one delay margin is
        # in whole ticks (the row above)
        for p, w in zip(m.phase_margin, m.pm_frequency, strict=True):
            rows.append(("pm_crossover", "critical phase", float(p),
                         f"PM {_fmt(float(p), '+.2f')}°, mode at "
                         f"{_fmt(float(w), '.4g', 'rad/s')}"))
        return rows
    for p, d, w in zip(m.phase_margin, m.delay_margin, m.pm_frequency, strict=True):
        rows.append(("pm_crossover", "gain crossover", float(p),
                     f"PM {_fmt(float(p), '+.2f')}°, DM {_fmt(1e3 * float(d), '.3f', 'ms')} "
                     f"at {_fmt(float(w), '.4g', 'rad/s')}"))
    return rows


def margins_html(v: LinearViews) -> str:
    """The margins table and the requirement badges as HTML (every value escaped).

    Each value cell carries ``data-key`` and ``data-value`` (``repr`` of the float), so a
    test can compare it with ``allmargin`` exactly.

    Parameters
    ----------
    v : LinearViews
    """
    m = v.margins
    where = (f"{html.escape(v.point)}, q1 = {math.degrees(v.q1):g}°"
             + (f", delay {v.delay * 1e3:g} ms" if v.delay else "")
             + (", periodic" if v.periodic else
                f", sampled at {v.sample_time * 1e3:g} ms" if v.sample_time else ", continuous"))
    verdict = "stable" if m.stable else (f"UNSTABLE ({m.unstable_closed_loop_poles} unstable, "
                                         f"{m.marginal_closed_loop_poles} marginal)")
    out = [f'<div class="qx-margins" data-design="{html.escape(v.design.name)}" '
           f'data-point="{html.escape(v.point)}" data-stable="{str(m.stable).lower()}">',
           f"<h3>Margins of L at {where}: closed loop {verdict}</h3>",
           f'<p class="qx-source">{html.escape(v.source)}</p>' if v.source else "",
           '<table class="qx-table"><tbody>']
    for key, label, value, text in margins_rows(v):
        out.append(f'<tr><th>{html.escape(label)}</th><td data-key="{key}" '
                   f'data-value="{value!r}">{html.escape(text)}</td></tr>')
    out.append("</tbody></table>")
    out.append('<div class="qx-badges">')
    for c in v.checks:
        cls = "qx-pass" if c.passed else "qx-fail"
        out.append(f'<span class="qx-badge {cls}" data-requirement="{c.name}" '
                   f'data-passed="{str(c.passed).lower()}" title="{html.escape(c.reason)}">'
                   f'{"✔" if c.passed else "✘"} {html.escape(_REQ_LABEL[c.name])}</span>')
    out.append("</div>")
    out.append(f'<p class="qx-reasons">{"<br>".join(html.escape(c.reason) for c in v.checks)}'
               "</p></div>")
    return "\n".join(out)


def _pending_html(point: str, q1: float) -> str:
    """The table's place while a periodic loop's exact margins are computed."""
    return ('<div class="qx-margins qx-pending" data-pending="true"><h3>Margins at '
            f"{html.escape(point)}, q1 = {math.degrees(q1):g}°, periodic: computing the "
            "periodic loop's exact margins (Design.margins; up to a minute)...</h3></div>")


_CSS = """
.qx-table { border-collapse: collapse; font-size: 13px; }
.qx-table th { text-align: left; font-weight: normal; color: #444; padding: 2px 12px 2px 0; }
.qx-table td { font-family: monospace; padding: 2px 0; }
.qx-badge { display: inline-block; margin: 4px 6px 0 0; padding: 2px 8px; border-radius: 10px;
            font-size: 12px; }
.qx-pass { background: #d8f0d8; color: #145214; }
.qx-fail { background: #f8d4d4; color: #7a1010; font-weight: bold; }
.qx-reasons { font-size: 11px; color: #555; }
.qx-source { font-size: 11px; color: #555; margin: 0 0 4px 0; }
h3 { font-size: 15px; margin: 4px 0; }
"""


def _widget(cls, label: str, **kw):
    """A Panel widget with its label (``label`` from Panel 1.9 on, ``name`` before)."""
    return cls(**{"label" if "label" in cls.param else "name": label}, **kw)


def _primary() -> dict:
    """A primary button's colour, as this Panel version spells it."""
    return {"color" if "color" in pn.widgets.Button.param else "button_type": "primary"}


def _fig(title: str, *, x_log: bool = False, x_label: str = "", y_label: str = "",
         width: int = 470, height: int = 290):
    f = figure(title=title, x_axis_type="log" if x_log else "linear", width=width,
               height=height, tools="pan,wheel_zoom,box_zoom,reset,save",
               toolbar_location="above")
    f.xaxis.axis_label, f.yaxis.axis_label = x_label, y_label
    return f


class Explorer:
    """One browser session's explorer: the design, its widgets and its figures.

    Parameters
    ----------
    design : Design
        The design to start from (``Design.paper("hover")`` by default).
    source : str, optional
        Where it came from (shown on the page, the default file name for saving).
    defer : bool
        Compute the response views on the next tick of the server's event loop (a
        browser session) instead of at once (tests, benchmarks).

    Attributes
    ----------
    design : Design
        The last valid design (what the views show, what "save" writes).
    views : LinearViews
    responses : ResponseViews or None
    message : panel.pane.Alert
    timings : dict of str -> float
        Of the last change [s]: ``linear_compute`` (the design and its linear views),
        ``linear_total`` (and shown: table, Bode, Nichols), both wall-clock,
        ``linear_cpu`` (this process's CPU time for the same) and ``responses`` (the
        second phase, wall-clock).
    """

    def __init__(self, design: Design | None = None, *, source: str | None = None,
                 defer: bool = False) -> None:
        self.base = design if design is not None else Design.paper("hover")
        self.source = source
        self.defer = defer
        self.design = self.base
        self.generation = 0
        self.responses: ResponseViews | None = None
        self.timings: dict[str, float] = {}
        self._build_widgets()
        self._start = self._widget_values()
        self._build_figures()
        self.message = pn.pane.Alert("", alert_type="light", sizing_mode="stretch_width",
                                     css_classes=["qx-message"], visible=False)
        self.table = pn.pane.HTML("", stylesheets=[_CSS], sizing_mode="stretch_width",
                                  css_classes=["qx-margins-pane"])
        self.note = pn.pane.Markdown("", visible=False, css_classes=["qx-note"])
        q1 = math.radians(self.q1.value)
        if self.defer and periodic_pending(self.design, self.point.value, q1):
            # a periodic loop's exact margins take up to a minute: off the page's thread,
            # once the page is loaded (at once outside a server)
            self.views = None
            self.table.object = _pending_html(self.point.value, q1)
            pn.state.onload(lambda: self._compute_periodic(self.design, self.point.value, q1,
                                                           0.0, 0.0))
        else:
            self.views = linear_views(self.design, self.point.value, q1)
            self._show_linear(self.views)
            self._show_nyquist(self.views)
            self._show_responses(self._compute_responses(self.generation))
        for w in self._all_widgets():
            w.param.watch(self._changed, "value")
            # Panel holds a change from the page for 50 ms (its private ``_debounce``),
            # to merge bursts of events; an entry here is one event: act at once.
            w._debounce = 0

    # -- widgets -------------------------------------------------------------------------
    def _build_widgets(self) -> None:
        d = self.base

        def fi(label, **kw):
            return _widget(pn.widgets.FloatInput, label, **kw)

        sel = pn.widgets.Select
        self.point = _widget(sel, "analysis point", options=list(ANALYSIS_POINTS),
                             value="tau_y", css_classes=["qx-point"])
        self.controller = _widget(sel, "controller", options=list(VARIANTS),
                                  value=d.controller, css_classes=["qx-controller"])
        self.q1 = fi("arm angle q1 [deg]", value=-90.0, step=15.0, css_classes=["qx-q1"],
                     width=140)
        self.delay = fi("loop delay [ms]", value=0.0, step=0.5, css_classes=["qx-delay"],
                        width=140)
        self.sample = fi("sample time [ms] (0: continuous)", value=0.0, step=0.5,
                         css_classes=["qx-sample"])
        self.keys: dict[str, Any] = {}
        for key in OBSERVER_KEYS + GAIN_KEYS:
            name = key.split(".", 1)[1]
            unit = _UNITS[name]
            self.keys[key] = fi(f"{name} [{unit}]", value=float(d.get(key)),
                                css_classes=[f"qx-{name}"], width=140)
        ii = pn.widgets.IntInput
        self.keys["config.q_order"] = _widget(ii, "Q order", value=d.config.q_order,
                                              css_classes=["qx-q_order"], width=140)
        self.keys["config.q_relative_degree"] = _widget(
            ii, "Q rel. degree (0: = order)", value=d.config.q_relative_degree or 0,
            css_classes=["qx-q_relative_degree"], width=140)
        self.inertia = fi("J_n × (nominal inertia)", value=1.0, step=0.05,
                          css_classes=["qx-inertia"], width=140)
        # actions
        self.scenario = _widget(sel, "scenario", options=list(_SCENARIOS), value="torque-step")
        self.duration = fi("duration [s]", value=5.0, width=140)
        self.simulate_button = _widget(pn.widgets.Button, "simulate", **_primary(),
                                       css_classes=["qx-simulate"])
        self.save_path = _widget(pn.widgets.TextInput, "save design to",
                                 value=f"{self.base.name}-explored.toml")
        self.overwrite = _widget(pn.widgets.Checkbox, "overwrite an existing file", value=False)
        self.save_button = _widget(pn.widgets.Button, "save design", css_classes=["qx-save"])
        self.report_dir = _widget(pn.widgets.TextInput, "report folder",
                                  value=f"reports/out/{self.base.name}-explored")
        self.report_button = _widget(pn.widgets.Button, "report", css_classes=["qx-report"])
        self.simulate_button.on_click(lambda _e: self.simulate())
        self.save_button.on_click(lambda _e: self.save())
        self.report_button.on_click(lambda _e: self.report())

    def _all_widgets(self):
        return [self.point, self.controller, self.q1, self.delay, self.sample, self.inertia,
                *self.keys.values()]

    def _widget_values(self) -> dict[str, Any]:
        out: dict[str, Any] = {k: w.value for k, w in self.keys.items()}
        if out["config.q_relative_degree"] == 0:  # equal to the order
            if self.base.config.q_relative_degree is None:
                del out["config.q_relative_degree"]
            else:
                out["config.q_relative_degree"] = out["config.q_order"]
        out["controller"] = self.controller.value
        out["nominal_inertia_scale"] = self.inertia.value
        return out

    def changes(self) -> dict[str, Any]:
        """The dotted design keys (and the nominal-inertia scale) whose widgets differ from
        the starting design: the design is ``apply_changes(base, changes())``.  (Passing
        every key would cost ``Design.replace`` a validation of each, about 10 ms a
        change; the keys left out keep the starting design's values, as they are.)"""
        return {k: v for k, v in self._widget_values().items()
                if k not in self._start or self._start[k] != v}

    # -- figures -------------------------------------------------------------------------
    def _build_figures(self) -> None:
        self.src: dict[str, ColumnDataSource] = {}

        def src(name, **cols):
            self.src[name] = ColumnDataSource({k: [] for k in cols} or {"x": [], "y": []},
                                              name=f"qx-{name}")
            return self.src[name]

        self.f_mag = _fig("Bode: |L|", x_log=True, y_label="|L| [dB]", height=230)
        self.f_phase = _fig("∠L", x_log=True, x_label="ω [rad/s]", y_label="phase [deg]",
                            height=230)
        self.f_phase.x_range = self.f_mag.x_range
        self.f_mag.line("x", "y", source=src("bode_mag"), line_width=2)
        self.f_phase.line("x", "y", source=src("bode_phase"), line_width=2)
        self.f_mag.add_layout(Span(location=0, dimension="width", line_dash="dashed",
                                   line_color="gray"))
        for f, mark in ((self.f_mag, "gc_mag"), (self.f_phase, "gc_phase")):
            f.segment("x0", "y0", "x1", "y1", source=src(mark, x0=0, y0=0, x1=0, y1=0),
                      line_color="#2ca02c", line_width=2)
            f.scatter("x1", "y1", source=self.src[mark], color="#2ca02c", size=7,
                      legend_label="gain crossover (PM)")
        for f, mark in ((self.f_mag, "pc_mag"), (self.f_phase, "pc_phase")):
            f.segment("x0", "y0", "x1", "y1", source=src(mark, x0=0, y0=0, x1=0, y1=0),
                      line_color="#d62728", line_width=2)
            f.scatter("x1", "y1", source=self.src[mark], color="#d62728", size=7,
                      marker="square", legend_label="phase crossover (GM)")
        self.f_phase.segment("x0", "y0", "x1", "y1", source=src("crit", x0=0, y0=0, x1=0, y1=0),
                             line_dash="dotted", line_color="gray")
        self.f_mag.legend.location = "top_right"
        self.f_mag.legend.label_text_font_size = "9px"
        self.f_phase.legend.visible = False
        self.f_nyq = _fig("Nyquist", x_label="Re", y_label="Im", width=380, height=380,
                          )
        self.f_nyq.match_aspect = True
        t = np.linspace(0, 2 * np.pi, 200)
        self.f_nyq.line(np.cos(t), np.sin(t), line_color="lightgray")
        self.f_nyq.line("x", "y", source=src("nyq"), line_width=2)
        self.f_nyq.line("x", "y", source=src("nyq_mirror"), line_width=1, line_dash="dashed")
        self.f_nyq.scatter([-1], [0], marker="x", size=12, color="#d62728", line_width=3)
        self.f_nyq.scatter("x", "y", source=src("nyq_gc"), color="#2ca02c", size=7)
        self.f_nyq.x_range, self.f_nyq.y_range = Range1d(-2.2, 2.2), Range1d(-2.2, 2.2)
        self.f_nich = _fig("Nichols", x_label="phase [deg]", y_label="|L| [dB]", width=380,
                           height=380)
        self.f_nich.line("x", "y", source=src("nich"), line_width=2)
        self.f_nich.scatter("x", "y", source=src("nich_crit"), marker="x", size=12,
                            color="#d62728", line_width=3)
        self.f_nich.scatter("x", "y", source=src("nich_gc"), color="#2ca02c", size=7)
        self.f_poles = _fig("closed-loop poles", x_label="Re", y_label="Im", width=380,
                            height=380)
        self.f_poles.scatter("x", "y", source=src("poles"), marker="x", size=9, line_width=2)
        self.f_poles.line("x", "y", source=src("unit"), line_color="lightgray")
        self.f_poles.add_layout(Span(location=0, dimension="height", line_color="gray"))
        self.f_sens = _fig("sensitivity (continuous, delay-free)", x_log=True,
                           x_label="ω [rad/s]", y_label="[dB]")
        for name, color, label in (("S", _COLORS[0], "|S|"), ("T", _COLORS[1], "|T|"),
                                   ("PS", _COLORS[2], "|PS|"), ("CS", _COLORS[3], "|CS|")):
            self.f_sens.line("x", "y", source=src(f"sens_{name}"), color=color, line_width=2,
                             legend_label=label)
        self.f_sens.add_layout(Span(location=0, dimension="width", line_dash="dashed",
                                    line_color="gray"))
        self.f_sens.legend.location = "bottom_left"
        self.f_dist = _fig("disturbance responses (continuous)", x_log=True,
                           x_label="ω [rad/s]", y_label="gain [dB]")
        self.f_dist.multi_line("xs", "ys", source=src("dist", xs=0, ys=0, color=0, label=0),
                               line_color="color", line_width=2, legend_field="label")
        self.f_dist.legend.location = "bottom_left"
        self.f_dist.legend.label_text_font_size = "9px"
        self.f_step = _fig("step response", x_label="t [s]")
        self.f_step.line("x", "y", source=src("step"), line_width=2)
        self.f_dstep = _fig("disturbance step", x_label="t [s]")
        self.f_dstep.line("x", "y", source=src("dstep"), line_width=2)
        self.f_sim = _fig("nonlinear simulation (press simulate)", x_label="t [s]",
                          width=950, height=300)
        self.f_sim.multi_line("xs", "ys", source=src("sim", xs=0, ys=0, color=0, label=0),
                              line_color="color", line_width=2, legend_field="label")

    # -- updates -------------------------------------------------------------------------
    def _say(self, text: str, kind: str = "danger") -> None:
        self.message.object = text
        self.message.alert_type = kind
        self.message.visible = bool(text)

    def _changed(self, _event=None) -> None:
        self.update()

    def update(self) -> bool:
        """Recompute from the widgets; True if the values were valid (else the message
        says why and every view keeps the last valid design)."""
        t0, c0 = time.perf_counter(), time.process_time()
        empty = [getattr(w, "label", None) or w.name for w in self._all_widgets()
                 if w.value is None]
        if empty:
            self._say(f"{empty[0]}: enter a number. The views show the last valid design.")
            return False
        point, q1 = self.point.value, math.radians(self.q1.value)
        delay, dt = 1e-3 * self.delay.value, 1e-3 * self.sample.value
        try:
            design = apply_changes(self.base, self.changes())
            if self._session() is not None and periodic_pending(design, point, q1,
                                                                sample_time=dt):
                if delay > 0:    # refused at once, as linear_views does
                    linear_views(design, point, q1, delay=delay, sample_time=dt,
                                 nyquist=False)
                self._compute_periodic(design, point, q1, delay, dt)
                return True
            views = linear_views(design, point, q1, delay=delay, sample_time=dt,
                                 nyquist=False)
        except (ValueError, TypeError) as exc:
            self._say(f"{exc}. The views show the last valid design.")
            return False
        t1 = time.perf_counter()
        self.design, self.views = design, views
        self.generation += 1
        with pn.io.hold():   # one message to the page, not one per property
            self._say("", "light")
            self._show_linear(views)
        self.timings = {"linear_compute": t1 - t0, "linear_total": time.perf_counter() - t0,
                        "linear_cpu": time.process_time() - c0}
        gen = self.generation
        self._in_background(lambda: self._compute_responses(gen), self._show_responses,
                            delay=RESPONSE_DELAY)
        return True

    def _session(self):
        """The browser session's document if the work is deferred (``defer`` and a
        session), else None."""
        doc = pn.state.curdoc
        if self.defer and doc is not None and doc.session_context is not None:
            return doc
        return None

    def _compute_periodic(self, design: Design, point: str, q1: float, delay: float,
                          dt: float) -> None:
        """A periodic loop's views off the page's thread (its exact margins take up to a
        minute): the table says so meanwhile; a newer change drops the result."""
        self.design = design
        self.generation += 1
        gen = self.generation
        with pn.io.hold():
            self._say("", "light")
            self.table.object = _pending_html(point, q1)

        def compute():
            if gen != self.generation:
                return None
            try:
                return gen, linear_views(design, point, q1, delay=delay, sample_time=dt,
                                         nyquist=False)
            except (ValueError, TypeError, RuntimeError) as exc:
                return gen, f"{exc}. The views show the last valid design."

        def show(result):
            if result is None or result[0] != self.generation:
                return
            if isinstance(result[1], str):
                self._say(result[1])
                return
            self.views = result[1]
            self._show_linear(self.views)
            self._in_background(lambda: self._compute_responses(gen), self._show_responses,
                                delay=RESPONSE_DELAY)

        self._in_background(compute, show)

    def _in_background(self, compute, show, delay: float = 0.0) -> None:
        """``show(compute())``: in a browser session ``compute`` runs in a worker thread
        (after ``delay`` seconds) and ``show`` on the server's next tick (the page stays
        live); else at once."""
        doc = self._session()
        if doc is None:
            show(compute())
            return

        def shown(result):
            with pn.io.hold(doc):
                show(result)

        def work():
            if delay:
                time.sleep(delay)
            result = compute()
            doc.add_next_tick_callback(lambda: shown(result))

        threading.Thread(target=work, daemon=True).start()

    def _show_linear(self, v: LinearViews) -> None:
        m = v.margins
        self.table.object = margins_html(v)
        if v.bode is None:       # a periodic loop: no frequency response
            for k in ("bode_mag", "bode_phase", "nich", "nich_crit", "nich_gc"):
                self.src[k].data = {"x": [], "y": []}
            for k in ("gc_mag", "gc_phase", "pc_mag", "pc_phase", "crit"):
                self.src[k].data = dict(x0=[], y0=[], x1=[], y1=[])
            self.f_mag.title.text = f"Bode of L at {v.point}: {PERIODIC_NOTE.split(' (')[0]}"
            self.f_nich.title.text = f"Nichols: {PERIODIC_NOTE.split(' (')[0]}"
            return
        self.f_nich.title.text = "Nichols"
        b = v.bode
        self.src["bode_mag"].data = {"x": b.omega, "y": b.magnitude_db}
        self.src["bode_phase"].data = {"x": b.omega, "y": b.phase_deg}
        gc = b.gc_index[b.gc_index >= 0]
        w_gc = b.omega[gc]
        self.src["gc_mag"].data = dict(x0=w_gc, y0=np.zeros(gc.size), x1=w_gc,
                                       y1=np.zeros(gc.size))
        self.src["gc_phase"].data = dict(x0=w_gc, y0=b.gc_critical_phase, x1=w_gc,
                                         y1=b.phase_deg[gc])
        pc = b.pc_index[b.pc_index >= 0]
        w_pc = b.omega[pc]
        self.src["pc_mag"].data = dict(x0=w_pc, y0=np.zeros(pc.size), x1=w_pc,
                                       y1=b.magnitude_db[pc])
        self.src["pc_phase"].data = dict(x0=w_pc, y0=b.pc_critical_phase, x1=w_pc,
                                         y1=b.phase_deg[pc])
        crit = b.critical_phases
        lo, hi = float(b.omega[0]), float(b.omega[-1])
        self.src["crit"].data = dict(x0=np.full(crit.size, lo), y0=crit,
                                     x1=np.full(crit.size, hi), y1=crit)
        self.f_mag.title.text = (f"Bode of L at {v.point}: PM "
                                 f"{_fmt(m.binding_phase_margin, '.1f')}°, "
                                 f"DM {_fmt(1e3 * m.binding_delay_margin, '.2f')} ms")
        n = v.nichols
        self.src["nich"].data = {"x": n.phase_deg, "y": n.magnitude_db}
        self.src["nich_crit"].data = {"x": n.critical_phases,
                                      "y": np.zeros(n.critical_phases.size)}
        ngc = n.gc_index[n.gc_index >= 0]
        self.src["nich_gc"].data = {"x": n.phase_deg[ngc], "y": n.magnitude_db[ngc]}

    def _show_nyquist(self, v: LinearViews) -> None:
        if v.nyquist is not None:
            q = v.nyquist
            z = q.compressed("rational")
            zg = np.asarray(2 * q.gc_response / (1 + np.abs(q.gc_response)))
            self.src["nyq"].data = {"x": z.real, "y": z.imag}
            self.src["nyq_mirror"].data = {"x": z.real, "y": -z.imag}
            self.src["nyq_gc"].data = {"x": zg.real, "y": zg.imag}
            self.f_nyq.title.text = f"Nyquist: N = {q.N}, P = {q.P}, Z = N + P = {q.Z}"
        else:
            for k in ("nyq", "nyq_mirror", "nyq_gc"):
                self.src[k].data = {"x": [], "y": []}
            self.f_nyq.title.text = "Nyquist not drawn (see the note above)"
        if v.nyquist_note:
            self.note.object = f"Nyquist: {v.nyquist_note}"
        self.note.visible = bool(v.nyquist_note)
        p = v.poles
        self.src["poles"].data = {"x": p.real, "y": p.imag}
        if v.pole_period:
            t = np.linspace(0, 2 * np.pi, 200)
            self.src["unit"].data = {"x": np.cos(t), "y": np.sin(t)}
            per = f" per {v.pole_period * 1e3:g} ms" if v.periodic else ""
            self.f_poles.title.text = (f"closed-loop poles (z{per}), max |z| "
                                       f"{np.abs(p).max():.4f}" if p.size else "no poles")
        else:
            self.src["unit"].data = {"x": [], "y": []}
            self.f_poles.title.text = (f"closed-loop poles ({p.size}), max Re "
                                       f"{p.real.max():+.3g} 1/s" if p.size else "no poles")

    def _compute_responses(self, generation: int):
        """``(generation, ResponseViews or the error's text)``; None if a newer change
        came first."""
        if generation != self.generation:
            return None
        v = self.views
        t0 = time.perf_counter()
        try:
            v = with_nyquist(v) if v.nyquist is None and not v.nyquist_note else v
            r = response_views(v.design, v.point, v.q1,
                               sample_time=v.explorer_sample_time)
        except (ValueError, TypeError) as exc:
            return generation, f"response views: {exc}"
        self.timings["responses"] = time.perf_counter() - t0
        return generation, (v, r)

    def _show_responses(self, result) -> None:
        if result is None or result[0] != self.generation:
            return
        if isinstance(result[1], str):
            self._say(result[1])
            return
        self.views, r = result[1]
        self._show_nyquist(self.views)
        self.responses = r
        s = r.sensitivity
        if s is None:            # a periodic loop: no frequency response
            for name in ("S", "T", "PS", "CS"):
                self.src[f"sens_{name}"].data = {"x": [], "y": []}
            self.f_sens.title.text = (f"sensitivity: {PERIODIC_NOTE.split(' (')[0]} (Ms "
                                      f"{_fmt(self.views.max_sensitivity, '.3f')}: the table)")
        else:
            for name in ("S", "T", "PS", "CS"):
                self.src[f"sens_{name}"].data = {"x": s.omega,
                                                 "y": _db_array(getattr(s, name))}
            kind = "sampled" if self.views.design.digital.sampled else "continuous"
            self.f_sens.title.text = (f"sensitivity at {s.point} (the design's {kind} loop, "
                                      "delay-free): "
                                      f"Ms {_fmt(s.Ms, '.3f')}, Mt {_fmt(s.Mt, '.3f')}")
        dr = r.disturbances
        xs, ys, colors, labels = [], [], [], []
        k = 0
        for ci, c in enumerate(dr.controllers):
            for ch, (i, o) in enumerate(dr.channels):
                xs.append(dr.omega)
                ys.append(_db_array(dr.response[ci, ch]))
                colors.append(_COLORS[k % len(_COLORS)])
                labels.append(f"{c}: {o} ← {i} [{dr.units[ch]}]")
                k += 1
        self.src["dist"].data = dict(xs=xs, ys=ys, color=colors, label=labels)
        self.src["step"].data = {"x": r.step_time, "y": r.step}
        self.f_step.title.text = r.step_label + (" (sampled)" if r.sample_time else "")
        self.src["dstep"].data = {"x": r.disturbance_time, "y": r.disturbance_step}
        self.f_dstep.title.text = r.disturbance_label + (" (sampled)" if r.sample_time else "")

    # -- actions -------------------------------------------------------------------------
    def simulate(self) -> Any:
        """Run the chosen scenario on the nonlinear model with the fast engine (the
        design's controller; sampled at the sample time if one is set) and plot it.

        In a browser session it runs in a worker thread; otherwise it returns the
        ``SimulationResult`` (or None after a message)."""
        d, scenario, duration = self.design, self.scenario.value, self.duration.value
        ts = 1e-3 * self.sample.value if self.sample.value else None
        self._say(f"simulating {scenario} ({duration:g} s, {d.controller}; the first run of a "
                  "fresh install compiles the engine, a few minutes)...", "info")
        self.simulate_button.disabled = True

        def compute():
            try:
                return d.simulate(scenario, duration=duration, sample_time=ts)
            except (ValueError, TypeError) as exc:
                return f"simulate: {exc}"

        out = []
        self._in_background(compute, lambda r: out.append(self._show_simulation(r, scenario)))
        return out[0] if out else None

    def _show_simulation(self, r, scenario: str):
        self.simulate_button.disabled = False
        if isinstance(r, str):
            self._say(r)
            return None
        xs, ys, colors, labels = [], [], [], []
        for k, (sig, label) in enumerate(_SIM_SIGNALS):
            if sig in r.signals:
                xs.append(r.t)
                ys.append(np.asarray(r.signals[sig], float))
                colors.append(_COLORS[k % len(_COLORS)])
                labels.append(label)
        self.src["sim"].data = dict(xs=xs, ys=ys, color=colors, label=labels)
        self.f_sim.title.text = (f"{scenario}, {r.controller}, nonlinear model "
                                 f"(fast engine): {r.message}")
        self._say(f"simulated {scenario}: {r.message}",
                  "success" if not r.diverged_at else "warning")
        return r

    def save(self) -> Path | None:
        """Write the last valid design to the chosen file (``Design.write_toml``)."""
        path = Path(self.save_path.value.strip() or f"{self.design.name}.toml")
        if path.suffix != ".toml":
            self._say(f"save design: {str(path)!r}: give a .toml file name")
            return None
        if path.exists() and not self.overwrite.value:
            self._say(f"save design: {path} exists; tick 'overwrite' to replace it")
            return None
        if not path.parent.is_dir():
            self._say(f"save design: no such folder {str(path.parent)!r}")
            return None
        self.design.write_toml(path)
        self._say(f"wrote {path} (design {self.design.name!r})", "success")
        return path

    def report(self, *, wait: bool = False):
        """Render the design report of the last valid design (``Design.report``) in a
        background thread; the message says where it went.

        Parameters
        ----------
        wait : bool
            Render in this thread and return the ``ReportOutput`` (tests).
        """
        design, out = self.design, Path(self.report_dir.value.strip() or "reports/out")
        doc = pn.state.curdoc

        def run():
            try:
                result = design.report(out)
            except (ValueError, OSError) as exc:
                text, kind = f"report: {exc}", "danger"
                result = None
            else:
                text, kind = (f"report of {design.name!r}: {result.html} and {result.pdf} "
                              f"({result.elapsed:.0f} s)"), "success"
            if doc is not None and doc.session_context is not None and not wait:
                doc.add_next_tick_callback(lambda: self._say(text, kind))
            else:
                self._say(text, kind)
            return result

        self._say(f"rendering the report of {design.name!r} into {out}/ ...", "info")
        if wait:
            return run()
        threading.Thread(target=run, daemon=True).start()
        return None

    # -- the page ------------------------------------------------------------------------
    def panel(self) -> pn.viewable.Viewable:
        """The page: the controls on the left, the table and the views on the right."""
        src = f" ({html.escape(self.source)})" if self.source else ""
        head = pn.pane.HTML(f"<h2>qarm-ctrl explore: design {html.escape(self.base.name)}"
                            f"{src}</h2>", sizing_mode="stretch_width")
        observer = pn.Column(pn.pane.Markdown("**Disturbance observer**"),
                             pn.GridBox(*[self.keys[k] for k in OBSERVER_KEYS],
                                        self.keys["config.q_order"],
                                        self.keys["config.q_relative_degree"], self.inertia,
                                        ncols=2))
        gains = pn.Card(pn.GridBox(*[self.keys[k] for k in GAIN_KEYS], ncols=2),
                        title="PID and feed-forward gains", collapsed=True, width=320)
        loop = pn.Column(pn.pane.Markdown("**The loop**"), self.point, self.controller,
                         pn.Row(self.q1, self.delay), self.sample, width=320)
        actions = pn.Column(pn.pane.Markdown("**Actions**"),
                            pn.Row(self.scenario, self.duration), self.simulate_button,
                            self.save_path, self.overwrite, self.save_button, self.report_dir,
                            self.report_button, width=320)
        side = pn.Column(loop, observer, gains, actions, width=330)
        views = pn.GridBox(pn.Column(self.f_mag, self.f_phase), self.f_nyq, self.f_nich,
                           self.f_poles, self.f_sens, self.f_dist, self.f_step, self.f_dstep,
                           ncols=2)
        main = pn.Column(self.message, self.table, self.note, views, self.f_sim,
                         sizing_mode="stretch_width")
        return pn.Column(head, pn.Row(side, main), sizing_mode="stretch_width")


def _db_array(z) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(np.asarray(z)))
