"""Build a design report: compute every section, render HTML and PDF, write atomically.

:func:`build_report` runs the sections of :data:`SECTIONS` in order.  Each section
function takes a :class:`_Context` (the definition, the parameters, the numbers so far)
and returns a :class:`~qarm_ctrl.report.document.Section`; the numbers it used go into
``ctx.numbers``, which is returned and written as JSON next to the HTML and PDF.

Everything is rendered into a temporary directory next to the output and moved into
place with :func:`os.replace` only once all files are complete, so a failed or
interrupted build leaves the previous report untouched and no temporary files behind.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np

from qarm_ctrl.analysis import allmargin, loop_sensitivities, margin_survey, robustness_map
from qarm_ctrl.controller import loop_transfer
from qarm_ctrl.controller.config import ControllerConfig
from qarm_ctrl.design import Design
from qarm_ctrl.linear import hover_trim, transfer_functions
from qarm_ctrl.model.coupled import INPUT_NAMES
from qarm_ctrl.params import QuadArmParams, gains_preset
from qarm_ctrl.report import figures
from qarm_ctrl.report.assumptions import ASSUMPTIONS_MARKDOWN
from qarm_ctrl.report.definition import GAIN_LABELS, ReportDefinition
from qarm_ctrl.report.document import (
    FigureBlock,
    Markdown,
    Paragraph,
    Preformatted,
    Section,
    Table,
    render_html,
    render_pdf,
)
from qarm_ctrl.requirements import json_safe

__all__ = ["build_report", "ReportOutput", "SECTIONS", "stderr_progress", "DEFAULT_OUT_DIR"]

#: Where reports go unless ``out_dir`` is given (relative to the working directory).
DEFAULT_OUT_DIR = Path("reports") / "out"

#: Section keys and titles, in report order; section ``k`` is built by ``section_<k>``.
SECTIONS = (
    ("model", "The model"),
    ("assumptions", "Conventions and assumptions"),
    ("parameters", "Parameters"),
    ("trim", "Hover trim"),
    ("transfer", "Transfer functions G, G_n, Q, G_d"),
    ("margins", "Margins at every analysis point"),
    ("observer_loop", "The observer loop: Bode, Nyquist, Nichols"),
    ("robustness", "Sensitivity and robustness"),
    ("scenarios", "Nonlinear scenarios"),
    ("table5", "Table 5 of the paper, side by side"),
)


@dataclass(frozen=True)
class ReportOutput:
    """What :func:`build_report` wrote and the numbers it used.

    Attributes
    ----------
    html, pdf, json : Path
        The files written.
    numbers : dict
        JSON-able numbers of every section (margin rows, trim, Table 5, ...).
    pages : int
        Pages of the PDF.
    elapsed : float
        Wall-clock time of the build [s].
    section_times : dict of str -> float
        Time per section [s] (rendering included as ``"render"``).
    """

    html: Path
    pdf: Path
    json: Path
    numbers: dict
    pages: int
    elapsed: float
    section_times: dict = field(default_factory=dict)


@dataclass
class _Context:
    definition: ReportDefinition
    params: QuadArmParams
    numbers: dict = field(default_factory=dict)
    table5: Any = None
    design: Design | None = None

    def gains(self, label: str):
        """The gains a definition's label names: a preset, or ``"design"``."""
        if label == "design":
            if self.design is None:
                raise ValueError("the report definition names gains 'design' but no design "
                                 "was given (build_report(design=...), qarm-ctrl report "
                                 "--design FILE)")
            return self.design.gains
        return gains_preset(label)

    def label(self, label: str) -> str:
        """How a gains label is shown: the design's name for ``"design"``."""
        return self.design.name if label == "design" and self.design is not None else label

    @property
    def config(self) -> ControllerConfig:
        """The controller structure: the design's, else the defaults."""
        return self.design.config if self.design is not None else ControllerConfig()

    def reproduction(self):
        """:func:`reproduce_table5`, run once per build (its runs also serve the scenarios)."""
        from qarm_ctrl.simulation.reproduce import reproduce_table5

        if self.table5 is None:
            self.table5 = reproduce_table5(self.params,
                                           alternatives=self.definition.table5.alternatives)
        return self.table5


def stderr_progress(step: int, total: int, label: str) -> None:
    """Progress printer for the command line: ``[3/11] margins...`` on stderr."""
    print(f"[{step}/{total}] {label}...", file=sys.stderr, flush=True)


# -- formatting ---------------------------------------------------------------------
def _g(x: float, spec: str = ".4g") -> str:
    """A number for a table: ``inf``, ``-inf``, ``-`` for nan, else ``format(spec)``."""
    x = float(x)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return format(x, spec)


def _poly(coeffs) -> str:
    c = np.trim_zeros(np.asarray(coeffs, dtype=float), "f")
    if c.size == 0:
        return "0"
    n = c.size - 1
    terms = []
    for k, a in enumerate(c):
        p = n - k
        if a == 0:
            continue
        mag = abs(a)
        coef = "" if (mag == 1 and p > 0) else f"{mag:.6g}"
        var = "" if p == 0 else ("s" if p == 1 else f"s^{p}")
        sep = " " if coef and var else ""
        sign = "-" if a < 0 else "+"
        terms.append((sign, f"{coef}{sep}{var}"))
    text = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    for sign, t in terms[1:]:
        text += f" {sign} {t}"
    return text


def _roots(r) -> str:
    r = np.sort_complex(np.asarray(r, dtype=complex))
    if r.size == 0:
        return "none"
    parts = []
    for z in r:
        if abs(z.imag) <= 1e-9 * max(1.0, abs(z)):
            parts.append(f"{z.real:.6g}")
        else:
            parts.append(f"{z.real:.6g}{'+' if z.imag >= 0 else '-'}{abs(z.imag):.6g}j")
    return ", ".join(parts)


def _tf_equation(name: str, tf) -> str:
    num, den = _poly(tf.num[0][0]), _poly(tf.den[0][0])
    width = max(len(num), len(den))
    lead = f"{name}(s) = "
    pad = " " * len(lead)
    return (f"{pad}{num.center(width)}\n{lead}{'-' * width}\n{pad}{den.center(width)}")


# -- sections -----------------------------------------------------------------------
def section_model(ctx: _Context) -> Section:
    p = ctx.params
    s = Section("model", "The model")
    s.blocks.append(Paragraph(
        "A quadrotor carrying a single-joint arm (link 1 fixed below the body, link 2 on "
        "the joint), modelled as one coupled multibody system derived with Kane's method "
        "and solved with its 7x7 mass matrix (docs/assumptions.md §3; the paper's Newton-Euler "
        "recursion serves as an independent check). States: position x, y, z, ZYX Euler "
        "angles phi, theta, psi, their velocities and the joint angle q1 and rate. Inputs: "
        "thrust T, body torques tau_x, tau_y, tau_z, joint torque tau_j and the force "
        "fe on the end effector. The controller is the paper's cascade: position PID -> "
        "attitude command -> attitude PID, with the disturbance observer "
        "Q(s)(G_n^-1 theta - tau) on each attitude axis and a force feed-forward G_d(s); "
        "the linear analysis and the nonlinear simulation are built from the same "
        "blocks."))
    rows = [("total mass m_q + m_1 + m_2", f"{p.m_total:.6g}", "kg"),
            ("thrust per rotor per (rad/s)^2, k_T", f"{p.k_T:.6g}", "N s^2"),
            ("drag torque per rotor per (rad/s)^2, k_Q", f"{p.k_Q:.6g}", "N m s^2"),
            ("rotor speed at hover", f"{p.hover_rotor_speed:.6g}", "rad/s"),
            ("rotor reading (docs/assumptions.md §7)", p.rotor_coefficients, "-"),
            ("reach L_1 + L_2", f"{p.L_1 + p.L_2:.6g}", "m")]
    s.blocks.append(Table("Derived quantities", ("quantity", "value", "unit"), tuple(rows)))
    ctx.numbers["model"] = {"m_total": p.m_total, "k_T": p.k_T, "k_Q": p.k_Q,
                            "hover_rotor_speed": p.hover_rotor_speed}
    return s


def section_assumptions(ctx: _Context) -> Section:
    s = Section("assumptions", "Conventions and assumptions")
    s.blocks.append(Paragraph(
        "Every gap and slip of the reference paper and how it was decided, as "
        "in docs/assumptions.md. Conventions: world z up, body axes x forward, y left, "
        "z up; ZYX Euler angles; q1 = 0 arm forward along +x_b, q1 = -pi/2 hanging; loop "
        "transfers in the negative-feedback convention, L = -(controller side <- plant "
        "side) at the broken point."))
    s.blocks.append(Markdown(ASSUMPTIONS_MARKDOWN))
    return s


def _field_rows(obj, sources: dict | None = None) -> tuple:
    import dataclasses

    sources = sources or {}
    rows = []
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        rows.append((f.name, f"{v:.6g}" if isinstance(v, float) else str(v),
                     f.metadata.get("unit", ""),
                     sources.get(f.name, f.metadata.get("source", "")),
                     f.metadata.get("doc", "")))
    return tuple(rows)


def section_parameters(ctx: _Context) -> Section:
    s = Section("parameters", "Parameters")
    head = ("name", "value", "unit", "source", "meaning")
    sources = ({k: ctx.design.source_of(f"params.{k}") for k in ctx.params.to_dict()}
               if ctx.design is not None else {})
    s.blocks.append(Table("Vehicle parameters (QuadArmParams)", head,
                          _field_rows(ctx.params, sources)))
    used = sorted(set(ctx.definition.margins.gains) | {ctx.definition.observer_loop.gains},
                  key=list(GAIN_LABELS).index)
    for name in used:
        g = ctx.gains(name)
        what = (f"design {ctx.label(name)!r}" if name == "design" else f"preset {name!r}")
        gsources = ({k: ctx.design.source_of(f"gains.{k}") for k in g.to_dict()}
                    if name == "design" else {})
        s.blocks.append(Table(f"Controller gains, {what} (ControllerGains)", head,
                              _field_rows(g, gsources)))
    ctx.numbers["parameters"] = ctx.params.to_dict()
    ctx.numbers["gains"] = {ctx.label(n): ctx.gains(n).to_dict() for n in used}
    if ctx.design is not None:
        ctx.numbers["design"] = ctx.design.to_dict()
    return s


def section_trim(ctx: _Context) -> Section:
    p = ctx.params
    s = Section("trim", "Hover trim")
    s.blocks.append(Paragraph(
        "Inputs that hold the vehicle level and still with the arm at q1 (end-effector "
        "force zero): the thrust carries the total weight, the pitch torque cancels the "
        "arm's weight moment about the body origin and the joint torque holds link 2."))
    rows, numbers = [], []
    for q in ctx.definition.margins.q1_deg:
        op = hover_trim(p, q1=math.radians(q))
        u = dict(zip(INPUT_NAMES, np.asarray(op.inputs, dtype=float), strict=True))
        rows.append((_g(q, ".1f"), _g(u["T"], ".6g"), _g(u["T"] / (p.m_total * p.g), ".6g"),
                     _g(u["tau_x"], ".4g"), _g(u["tau_y"], ".6g"), _g(u["tau_z"], ".4g"),
                     _g(u["tau_j"], ".6g")))
        numbers.append({"q1_deg": q, **{k: u[k] for k in ("T", "tau_x", "tau_y", "tau_z",
                                                          "tau_j")}})
    s.blocks.append(Table("Hover trim per arm angle",
                          ("q1 [deg]", "T [N]", "T/(m g)", "tau_x [N m]", "tau_y [N m]",
                           "tau_z [N m]", "tau_j [N m]"), tuple(rows)))
    ctx.numbers["trim"] = numbers
    return s


def section_transfer(ctx: _Context) -> Section:
    s = Section("transfer", "Transfer functions G, G_n, Q, G_d")
    gains = ctx.gains(ctx.definition.observer_loop.gains)
    cfg = ctx.config
    tfs = transfer_functions(ctx.params, gains, nominal_inertia=cfg.nominal_inertia,
                             q_order=cfg.q_order, q_relative_degree=cfg.q_relative_degree)
    s.blocks.append(Paragraph(
        f"Linearised at hover with the arm hanging (q1 = {math.degrees(tfs.q1):.0f} deg), "
        f"gains {ctx.label(ctx.definition.observer_loop.gains)!r}. G: torque -> angle of "
        "the vehicle (about the system centre of mass); G_n: the observer's nominal model "
        "1/(J_n s^2) with the bare quadrotor's inertia; Q: the observer filter g/(s + g); G_d: "
        "end-effector force -> equivalent torque (docs/assumptions.md §15)."))
    rows, numbers = [], {}
    for axis in ("roll", "pitch", "yaw"):
        eqs = []
        for key in ("G", "G_n", "Q", "G_d"):
            tf = getattr(tfs, key)[axis]
            name = f"{key}_{axis}"
            eqs.append(_tf_equation(name, tf))
            rows.append((name, _roots(tf.poles()), _roots(tf.zeros()),
                         _g(float(np.real(tf(0.0))) if key in ("Q", "G_d") else math.nan,
                            ".6g")))
            numbers[name] = {"num": list(tf.num[0][0]), "den": list(tf.den[0][0]),
                             "poles": [[z.real, z.imag] for z in np.sort_complex(tf.poles())],
                             "zeros": [[z.real, z.imag] for z in np.sort_complex(tf.zeros())]}
        s.blocks.append(Preformatted(
            f"{axis}: J = {tfs.inertia[axis]:.6g} kg m^2, J_n = "
            f"{tfs.nominal_inertia[axis]:.6g} kg m^2, J/J_n = "
            f"{tfs.inertia[axis] / tfs.nominal_inertia[axis]:.4f}\n\n" + "\n\n".join(eqs)))
    s.blocks.append(Table("Poles and zeros (DC gain where finite)",
                          ("transfer", "poles [rad/s]", "zeros [rad/s]", "DC gain"),
                          tuple(rows)))
    crows = tuple((k, _g(c.size, ".4g"), c.unit, c.description)
                  for k, c in tfs.couplings.items())
    s.blocks.append(Table("Couplings the per-axis picture neglects (|equivalent| at 1 rad/s)",
                          ("coupling", "size", "unit", "what"), crows))
    ctx.numbers["transfer"] = {"inertia": dict(tfs.inertia),
                               "nominal_inertia": dict(tfs.nominal_inertia),
                               "functions": numbers,
                               "couplings": {k: c.size for k, c in tfs.couplings.items()}}
    return s


MARGIN_HEADER = ("gains", "controller", "deriv", "q1 [deg]", "point", "GM+ [dB]", "GM- [dB]",
                 "PM [deg]", "w_pm [rad/s]", "DM [ms]", "Ms", "verdict")
MARGIN_CLASSES = ("gains", "controller", "derivative", "q1_deg", "point", "gm_increase_db",
                  "gm_reduction_db", "pm_deg", "pm_frequency", "dm_ms", "ms", "verdict")


def section_margins(ctx: _Context) -> Section:
    d = ctx.definition
    req, spec = d.requirements, d.margins
    s = Section("margins", "Margins at every analysis point")
    rows = margin_survey(params=ctx.params, gains=[ctx.gains(g) for g in spec.gains],
                         labels=[ctx.label(g) for g in spec.gains],
                         controllers=spec.controllers, derivatives=spec.derivatives,
                         q1s=tuple(math.radians(q) for q in spec.q1_deg), points=spec.points,
                         requirements=req, config=ctx.config).rows
    judged = req.summary()
    s.blocks.append(Paragraph(
        "Loop at a time: each analysis point is broken with every other loop closed "
        "(points T, tau_x, tau_y, tau_z at the plant input; ax, ay, az at the "
        "acceleration commands), the arm locked at q1. GM+ is the smallest gain-increase "
        "margin, GM- the largest gain-reduction margin (a conditionally stable loop "
        "fails if the loop gain drops by it), PM the binding phase margin, DM the "
        f"smallest delay margin. Requirements: {judged}; an unstable closed loop fails "
        "every requirement. Method: margin_survey (one closed loop per combination, "
        "allmargin at each point)."))
    body, classes = [], []
    for r in rows:
        body.append((r.gains, r.controller, r.derivative, _g(math.degrees(r.q1), ".0f"),
                     r.point,
                     _g(r.gm_increase_db, ".2f"), _g(r.gm_reduction_db, ".2f"),
                     _g(r.pm_deg, ".1f"), _g(r.pm_frequency, ".4g"), _g(1e3 * r.dm_s, ".4g"),
                     _g(r.ms, ".3f"), r.verdict))
        classes.append("pass" if r.passed else "fail")
    n_fail = sum(not r.passed for r in rows)
    s.blocks.append(Table(f"Margin table: {len(rows)} loops, {n_fail} fail ({judged})",
                          MARGIN_HEADER, tuple(body), tuple(classes), MARGIN_CLASSES,
                          "margin-table"))
    ctx.numbers["requirements"] = req.to_dict()
    ctx.numbers["margins"] = [{**r.to_dict(), "q1_deg": round(math.degrees(r.q1), 9),
                               "verdict": r.verdict} for r in rows]
    return s


def section_observer_loop(ctx: _Context) -> Section:
    spec = ctx.definition.observer_loop
    s = Section("observer_loop", "The observer loop: Bode, Nyquist, Nichols")
    L = loop_transfer(spec.point, ctx.params, ctx.gains(spec.gains),
                      controller=spec.controller, config=ctx.config)
    m = allmargin(L)
    s.blocks.append(Paragraph(
        f"The loop broken at {spec.point} (controller {spec.controller!r}, gains "
        f"{ctx.label(spec.gains)!r}, arm hanging), every other loop closed: "
        f"loop_transfer({spec.point!r}, controller={spec.controller!r}). Every crossover "
        "and the disk margin:"))
    s.blocks.append(Preformatted(m.table()))
    what = f"L_{spec.point}, controller {spec.controller}, gains {ctx.label(spec.gains)}"
    s.blocks.append(FigureBlock(f"Bode diagram of {what}, margins marked.",
                                figures.bode(L, m, f"Bode: {what}")))
    s.blocks.append(FigureBlock(f"Nyquist diagram of {what}.",
                                figures.nyquist(L, m, f"Nyquist: {what}")))
    s.blocks.append(FigureBlock(f"Nichols chart of {what}.",
                                figures.nichols(L, m, f"Nichols: {what}")))
    ctx.numbers["observer_loop"] = m.to_dict()
    return s


def section_robustness(ctx: _Context) -> Section:
    d = ctx.definition
    sp, rb = d.sensitivity, d.robustness
    gains = ctx.gains(d.observer_loop.gains)
    s = Section("robustness", "Sensitivity and robustness")
    results = [loop_sensitivities(sp.point, params=ctx.params, gains=gains, controller=c,
                                  config=ctx.config) for c in sp.controllers]
    rows = tuple((c, "yes" if r.stable else "NO", _g(r.Ms, ".4g"), _g(r.w_Ms, ".4g"),
                  _g(r.Mt, ".4g"), _g(r.w_Mt, ".4g"))
                 for c, r in zip(sp.controllers, results, strict=True))
    s.blocks.append(Table(f"Peak sensitivities at {sp.point}",
                          ("controller", "stable", "Ms", "w_Ms [rad/s]", "Mt", "w_Mt [rad/s]"),
                          rows))
    s.blocks.append(FigureBlock(
        f"Sensitivity S and complementary sensitivity T at {sp.point}.",
        figures.sensitivity(results, sp.controllers, f"S and T at {sp.point}")))
    rm = robustness_map(rb.axis, ratios=np.geomspace(*rb.ratio_range, rb.ratios),
                        bandwidths=np.geomspace(*rb.bandwidth_range, rb.bandwidths),
                        delays=(rb.delay_s,), params=ctx.params, gains=gains,
                        config=ctx.config)
    s.blocks.append(Paragraph(
        f"Robustness of the {rb.axis} axis (PID + observer) to a wrong nominal inertia "
        "(J/J_n) and to the observer bandwidth g: closed-loop stability and the delay "
        f"margin over a {rb.ratios} x {rb.bandwidths} grid"
        + (f", input delay {1e3 * rb.delay_s:g} ms" if rb.delay_s else "") + "."))
    s.blocks.append(Preformatted(rm.summary()))
    for quantity in ("delay_margin", "phase_margin"):
        label = quantity.replace("_", " ")
        s.blocks.append(FigureBlock(
            f"Robustness map, {rb.axis} axis: {label} over (g, J/J_n).",
            figures.robustness(rm, quantity, f"{rb.axis}: {label}")))
    st = rm.stable[:, :, 0, 0, 0]
    ctx.numbers["sensitivity"] = [{"controller": c, "stable": r.stable, "Ms": r.Ms,
                                   "w_Ms": r.w_Ms, "Mt": r.Mt, "w_Mt": r.w_Mt}
                                  for c, r in zip(sp.controllers, results, strict=True)]
    ctx.numbers["robustness"] = {"axis": rb.axis, "stable_fraction": float(st.mean()),
                                 "delay_margin_min_stable": float(
                                     rm.delay_margin[:, :, 0, 0, 0][st].min())
                                 if st.any() else None}
    return s


_METRICS = (("rms_x_error", "RMS x err [m]", ".4g"), ("rms_y_error", "RMS y err [m]", ".4g"),
            ("max_abs_x_error", "max |x err| [m]", ".4g"),
            ("max_abs_y_error", "max |y err| [m]", ".4g"),
            ("max_abs_pitch_deg", "max |pitch| [deg]", ".4g"),
            ("rms_torque", "RMS |tau| [N m]", ".4g"), ("peak_torque", "peak |tau| [N m]", ".4g"))


def section_scenarios(ctx: _Context) -> Section:
    from qarm_ctrl.simulation.reproduce import simulate_batch
    from qarm_ctrl.simulation.scenarios import load_scenario

    s = Section("scenarios", "Nonlinear scenarios")
    s.blocks.append(Paragraph(
        "The closed loop on the full nonlinear coupled model (rotor-speed saturation in "
        "the mixer), per scenario and controller; errors are against the reference."))
    numbers = {}
    shared = {}
    design = ctx.design if ctx.design is not None and not ctx.design.is_paper() else None
    if ctx.definition.table5.include and design is None:
        # Table 5's runs are the paper's scenarios at their own durations: reuse them.
        shared = dict(ctx.reproduction().results)
    for spec in ctx.definition.scenarios:
        sc = load_scenario(spec.name)
        own = math.isclose(spec.run_duration, sc.duration)
        todo = [c for c in spec.controllers if not (own and (spec.name, c) in shared)]
        with_design = ({} if design is None else
                       {"gains": design.gains, "config": design.config})
        jobs = [dict(scenario=spec.name, controller=c, params=ctx.params,
                     duration=spec.run_duration, **with_design) for c in todo]
        ran = dict(zip(todo, simulate_batch(jobs, workers=2) if jobs else [], strict=True))
        results = [ran[c] if c in ran else shared[(spec.name, c)] for c in spec.controllers]
        gains_used = repr(sc.gains) if design is None else f"design {design.name!r}"
        s.blocks.append(Paragraph(f"{spec.name}: {sc.description} "
                                  f"(simulated {spec.run_duration:g} s, gains {gains_used})."))
        rows = tuple((c, *(_g(r.metrics[k], f) for k, _, f in _METRICS), r.message)
                     for c, r in zip(spec.controllers, results, strict=True))
        s.blocks.append(Table(f"Metrics, {spec.name}",
                              ("controller", *(h for _, h, _ in _METRICS), "end"), rows))
        signals = spec.signals
        s.blocks.append(FigureBlock(
            f"Time histories, {spec.name}: position errors and attitude per controller.",
            figures.time_history(results, spec.controllers, signals,
                                 f"{spec.name}: time histories")))
        numbers[spec.name] = {c: {k: r.metrics[k] for k, _, _ in _METRICS} | {
            "message": r.message} for c, r in zip(spec.controllers, results, strict=True)}
    if not ctx.definition.scenarios:
        s.blocks.append(Paragraph("(No scenario in this report definition.)"))
    ctx.numbers["scenarios"] = numbers
    return s


def section_table5(ctx: _Context) -> Section:
    s = Section("table5", "Table 5 of the paper, side by side")
    spec = ctx.definition.table5
    if not spec.include:
        s.blocks.append(Paragraph("(Not included in this report definition.)"))
        return s
    rep = ctx.reproduction()
    s.blocks.append(Paragraph(
        f"The paper's Table 5 next to this model's numbers (exact coupled dynamics, "
        f"{rep.vehicle}, Tables 3/4 gains; nothing tuned), then every claim of the paper's "
        "text with its verdict here. A claim whose runs did not complete is not judged, "
        "unless the divergence itself decides it."))

    def fmt(v, stop=None):
        text = v if isinstance(v, str) else _g(v, ".4g")
        return text if stop is None else f"{text} (truncated: {stop})"

    rows = tuple((r.scenario, r.metric, fmt(r.paper_baseline),
                  fmt(r.model_baseline, r.baseline_stop), fmt(r.paper_proposed),
                  fmt(r.model_proposed, r.proposed_stop), r.proposed) for r in rep.rows)
    s.blocks.append(Table("Table 5 comparison",
                          ("scenario", "metric", "paper baseline", "model baseline",
                           "paper proposed", "model proposed", "proposed"),
                          rows, table_id="table5"))
    crow = tuple((c.verdict if c.verdict != "does not hold" else "DOES NOT HOLD", c.text,
                  c.measured, c.reason or "-") for c in rep.claims)
    s.blocks.append(Table("Claims of the paper and their verdicts",
                          ("verdict", "claim", "measured", "why"), crow,
                          tuple({"holds": "pass", "does not hold": "fail"}.get(c.verdict, "skip")
                                for c in rep.claims),
                          ("verdict", "claim", "measured", "why"), "claims"))
    if rep.alternatives:
        arow = tuple((a["choice"], a.get("baseline", "-"), a.get("dob", "-"))
                     for a in rep.alternatives)
        s.blocks.append(Table("Choices the paper leaves open, hover-arm "
                              "(RMS x error, max pitch)",
                              ("choice", "baseline", "observer"), arow))
    ctx.numbers["table5"] = {"rows": [{k: v for k, v in r.__dict__.items()} for r in rep.rows],
                             "claims": [c.to_dict() for c in rep.claims],
                             "alternatives": list(rep.alternatives),
                             "vehicle": rep.vehicle,
                             "explanations": list(rep.explanations)}
    for text in rep.explanations:
        s.blocks.append(Paragraph(text))
    return s


# -- the build ----------------------------------------------------------------------
def _for_design(d: ReportDefinition, design: Design, *, explicit: bool) -> ReportDefinition:
    """The definition for a design's report.

    A definition the user wrote (``explicit``) is kept: its ``"design"`` gains labels name
    the design.  The default definition is turned into the design's report: its title and
    description (unless it is one of the paper's designs), its requirements, and its gains,
    controller and derivative placement in the margin, observer-loop and sensitivity
    sections.
    """
    if explicit:
        return d
    controllers = tuple(dict.fromkeys(("baseline", design.controller)))
    changes: dict[str, Any] = {
        "requirements": design.requirements,
        "margins": dataclasses.replace(d.margins, gains=("design",),
                                       controllers=controllers,
                                       derivatives=(design.config.derivative,)),
        "observer_loop": dataclasses.replace(d.observer_loop, gains="design",
                                             controller=design.controller),
        "sensitivity": dataclasses.replace(d.sensitivity, controllers=controllers),
    }
    if not design.is_paper():
        import re

        from qarm_ctrl.report.definition import OutputSpec

        slug = re.sub(r"[^A-Za-z0-9._-]+", "-", design.name).strip("-.") or "design"
        changes["output"] = OutputSpec(html=f"{slug}.html", pdf=f"{slug}.pdf",
                                       json=f"{slug}.json")
        changes["title"] = f"Design report: {design.name}"
        changes["description"] = (design.description or
                                  f"Design {design.name!r}: vehicle, gains and controller as "
                                  "in its design file; the paper's Table 5 is run with this "
                                  "vehicle and the paper's gains for comparison.")
    return dataclasses.replace(d, **changes)


def _definition(definition) -> ReportDefinition:
    if definition is None:
        return ReportDefinition.default()
    if isinstance(definition, ReportDefinition):
        return definition
    if isinstance(definition, (str, os.PathLike)):
        return ReportDefinition.from_toml(definition)
    raise ValueError(f"definition = {definition!r}: give a ReportDefinition, a TOML path "
                     "or None (the paper-reproduction report)")


def _footer(d: ReportDefinition, design: Design | None = None) -> str:
    import matplotlib

    import qarm_ctrl

    what = "" if design is None else (
        f"design {design.name!r}"
        + (f" (values from {', '.join(sorted(set(design.sources.values())))})"
           if design.sources else "") + ", ")
    return (f"Generated by qarm_ctrl {qarm_ctrl.__version__} (python-control "
            f"{control.__version__}, numpy {np.__version__}, matplotlib "
            f"{matplotlib.__version__}) for {what}from the report definition "
            f"{Path(d.source).name if d.source.endswith('.toml') else d.source}. "
            "Self-contained: no remote resources.")


def build_report(
    definition: ReportDefinition | str | os.PathLike | None = None,
    *,
    out_dir: str | os.PathLike | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    params: QuadArmParams | None = None,
    design: Design | None = None,
) -> ReportOutput:
    """Compute and render a design report as HTML, PDF and JSON, written atomically.

    Parameters
    ----------
    definition : ReportDefinition or path or None
        What to render; a TOML path is read with :meth:`ReportDefinition.from_toml`;
        ``None`` is the paper-reproduction report (:meth:`ReportDefinition.default`).
    out_dir : path, optional
        Folder of the outputs, created if needed; :data:`DEFAULT_OUT_DIR`
        (``reports/out`` under the working directory) by default.  The files are named
        by the definition's ``[output]`` table; other files in the folder are left alone.
    progress : callable(step, total, label), optional
        Called before each step (the sections, then ``"render"``);
        :func:`stderr_progress` prints ``[3/11] trim...``.
    params : QuadArmParams, optional
        Vehicle parameters (Table 2 by default).
    design : Design, optional
        The design to report on; today its vehicle parameters are used (the report's
        gains and controllers still come from the definition).

    Returns
    -------
    ReportOutput

    Notes
    -----
    The outputs are rendered into a temporary folder inside ``out_dir`` and moved into
    place with :func:`os.replace` once all three are complete; on any error (or
    interruption) the temporary folder is removed and the previous report is left as it
    was.  Deterministic: the same definition and parameters give byte-identical HTML
    (and PDF, where matplotlib's output allows); the build time is not in the files.
    """
    t0 = time.perf_counter()
    d = _definition(definition)
    if design is not None:
        if params is not None:
            raise TypeError("build_report(): give either design or params, not both")
        params = design.params
        d = _for_design(d, design, explicit=definition is not None)
    ctx = _Context(d, params or QuadArmParams(), design=design)
    if ctx.params != QuadArmParams():
        ctx.numbers["note"] = "non-default vehicle parameters"
    out = Path(DEFAULT_OUT_DIR if out_dir is None else out_dir)
    out.mkdir(parents=True, exist_ok=True)
    total = len(SECTIONS) + 1
    module = sys.modules[__name__]
    sections: list[Section] = []
    times: dict[str, float] = {}
    tmp = Path(tempfile.mkdtemp(prefix=".report-tmp-", dir=out))
    try:
        for step, (key, _title) in enumerate(SECTIONS, start=1):
            if progress is not None:
                progress(step, total, key)
            ts = time.perf_counter()
            sections.append(getattr(module, f"section_{key}")(ctx))
            times[key] = time.perf_counter() - ts
        if progress is not None:
            progress(total, total, "render")
        ts = time.perf_counter()
        footer = _footer(d, design)
        html_text = render_html(d.title, d.description, sections, footer)
        names = d.output
        (tmp / names.html).write_text(html_text, encoding="utf-8")
        pages = render_pdf(tmp / names.pdf, d.title, d.description, sections, footer)
        ctx.numbers["pdf_pages"] = pages
        (tmp / names.json).write_text(
            json.dumps(json_safe(ctx.numbers), indent=1, sort_keys=True) + "\n", encoding="utf-8")
        times["render"] = time.perf_counter() - ts
        for name in (names.json, names.pdf, names.html):
            os.replace(tmp / name, out / name)
    finally:
        for sec in sections:
            for b in sec.blocks:
                if isinstance(b, FigureBlock):
                    b.figure.clear()
        shutil.rmtree(tmp, ignore_errors=True)
    return ReportOutput(out / names.html, out / names.pdf, out / names.json,
                        json_safe(ctx.numbers), pages, time.perf_counter() - t0, times)
