"""Build a design report: compute every section, render the PDF and the HTML, write atomically.

:func:`report_document` runs the section functions the definition asks for (each takes a
:class:`_Context` -- the definition, the parameters, the numbers so far -- and returns a
:class:`~qarm_ctrl.report.document.Section`); :func:`build_report` renders the resulting
:class:`~qarm_ctrl.report.document.Document` and writes the numbers as JSON beside it.
Everything is written into a temporary folder next to the output and moved into place
with :func:`os.replace` only once all files are complete, so a failed or interrupted build
leaves the previous report untouched and no temporary files behind.  See docs/report.md.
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
import matplotlib
import numpy as np

from qarm_ctrl.analysis import allmargin, loop_sensitivities, margin_survey, robustness_map
from qarm_ctrl.controller import loop_transfer
from qarm_ctrl.controller.config import ControllerConfig
from qarm_ctrl.design import Design
from qarm_ctrl.linear import hover_trim, transfer_functions
from qarm_ctrl.model.coupled import INPUT_NAMES
from qarm_ctrl.params import QuadArmParams, gains_preset
from qarm_ctrl.provenance import output_date
from qarm_ctrl.report import figures
from qarm_ctrl.report.assumptions import ASSUMPTIONS_MARKDOWN
from qarm_ctrl.report.definition import GAIN_LABELS, SECTION_KEYS, ReportDefinition
from qarm_ctrl.report.document import (
    FIGURE_RC,
    Badge,
    BulletList,
    Document,
    Equation,
    FigureBlock,
    Frac,
    Hat,
    Heading,
    Num,
    Op,
    Paragraph,
    Row,
    Section,
    Sup,
    Sym,
    Table,
    Text,
    markdown_blocks,
    render_document,
)
from qarm_ctrl.requirements import REQUIREMENT_LABELS, db, json_safe

__all__ = ["build_report", "report_document", "ReportOutput", "SECTIONS", "stderr_progress",
           "DEFAULT_OUT_DIR"]

#: Where reports go unless ``out_dir`` is given (relative to the working directory).
DEFAULT_OUT_DIR = Path("reports") / "out"

#: Section keys and titles, in report order (the appendix last); section ``k`` is built
#: by ``section_<k>``.  A definition's ``sections`` list picks some of them.
SECTIONS = (
    ("summary", "Executive summary"),
    ("model", "The model"),
    ("parameters", "Parameters"),
    ("trim", "Hover trim"),
    ("transfer", "Transfer functions G, G_n, Q, G_d"),
    ("margins", "Margins at every analysis point"),
    ("arm_range", "Margins over the arm's range"),
    ("observer_loop", "The observer loop: Bode, Nyquist, Nichols"),
    ("robustness", "Sensitivity and robustness"),
    ("scenarios", "Nonlinear scenarios"),
    ("table5", "Table 5 of the paper, side by side"),
    ("realism", "What realism does to the design"),
    ("mpc", "MPC against the paper's controllers"),
    ("assumptions", "Conventions and assumptions"),
    ("margin_table", "The full margin table"),
)
assert tuple(k for k, _ in SECTIONS) == SECTION_KEYS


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
        Time per section [s]; waiting for the figures as ``"figures"``, the rendering
        as ``"render"`` (``"render_pdf"`` and ``"render_html"`` inside it).
    document : Document
        The rendered document (its figures drawn): render it again, e.g. one page as PNG
        with :func:`qarm_ctrl.report.typeset.render_png`.
    """

    html: Path
    pdf: Path
    json: Path
    numbers: dict
    pages: int
    elapsed: float
    section_times: dict = field(default_factory=dict)
    document: Document | None = field(default=None, repr=False, compare=False)


@dataclass
class _Context:
    definition: ReportDefinition
    params: QuadArmParams
    numbers: dict = field(default_factory=dict)
    table5: Any = None
    design: Design | None = None
    _survey: Any = None
    _arm_range: Any = None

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

    def _survey_jobs(self) -> list[dict]:
        """The margin survey as one job per gain table (the survey's outermost loop, so
        the rows of the jobs, concatenated, are the survey's rows in its order)."""
        spec = self.definition.margins
        return [dict(params=self.params, gains=[self.gains(g)], labels=[self.label(g)],
                     controllers=spec.controllers, derivatives=spec.derivatives,
                     q1s=tuple(math.radians(q) for q in spec.q1_deg), points=spec.points,
                     requirements=self.definition.requirements, config=self.config)
                for g in spec.gains]

    def prefetch_survey(self, pool) -> None:
        """Start the survey's jobs on ``pool`` (processes) while other sections compute."""
        if self._survey is None:
            self._survey = [pool.submit(_survey_rows, job) for job in self._survey_jobs()]

    def prefetch_arm_range(self, pool) -> None:
        """Start the arm-range surveys on ``pool`` while other sections compute."""
        if self._arm_range is None:
            self._arm_range = {c: pool.submit(_design_survey, d)
                               for c, d in self._arm_range_designs().items()}

    def _arm_range_designs(self) -> dict[str, Design]:
        controllers = [c for c in ("baseline", "dob") if c in self.definition.margins.controllers]
        return {c: _arm_range_design(self, c) for c in controllers or ["dob"]}

    def arm_range(self) -> dict:
        """Controller -> (design, its survey over the design's arm angles)."""
        designs = self._arm_range_designs()
        if self._arm_range is None:
            self._arm_range = {c: _design_survey(d) for c, d in designs.items()}
        return {c: (designs[c], s.result() if hasattr(s, "result") else s)
                for c, s in self._arm_range.items()}

    def survey(self):
        """The margin survey's rows, computed once per build (summary, margins, appendix)."""
        if self._survey is None:
            self._survey = [_survey_rows(job) for job in self._survey_jobs()]
        if not isinstance(self._survey, tuple):
            self._survey = tuple(row for part in self._survey for row in (
                part.result() if hasattr(part, "result") else part))
        return self._survey

    def reproduction(self):
        """:func:`reproduce_table5`, run once per build (its runs also serve the scenarios)."""
        from qarm_ctrl.simulation.reproduce import reproduce_table5

        if self.table5 is None:
            self.table5 = reproduce_table5(self.params,
                                           alternatives=self.definition.table5.alternatives)
        return self.table5


def _design_survey(design: Design):
    """``design.survey()`` (module level: it runs in the figure workers too)."""
    return design.survey()


def _survey_rows(job: dict) -> tuple:
    """:func:`margin_survey`'s rows for one job (a module-level function: it runs in the
    figure workers' processes too)."""
    return margin_survey(**job).rows


def stderr_progress(step: int, total: int, label: str) -> None:
    """Progress printer for the command line: ``[3/11] margins...`` on stderr."""
    print(f"[{step}/{total}] {label}...", file=sys.stderr, flush=True)


# -- formatting ---------------------------------------------------------------------
#: Magnitudes below this print as 0: round-off of quantities that are exactly zero
#: (a level vehicle's roll torque, a pole's real part at the origin), not measurements.
ROUND_OFF = 1e-12


def _g(x: float, spec: str = ".4g") -> str:
    """A number for a table: ``inf``, ``-inf``, ``-`` for nan, 0 below round-off
    (:data:`ROUND_OFF`), else ``format(spec)``."""
    x = float(x)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if abs(x) < ROUND_OFF:
        return "0"
    return format(x, spec)


def _clean(x: float, scale: float = 1.0) -> float:
    """``x`` with round-off relative to ``scale`` set to 0."""
    return 0.0 if abs(x) <= 1e-9 * max(abs(scale), 1.0) else float(x)


def _poly_math(coeffs, var: str = "s") -> Row:
    """A polynomial in ``var`` (highest power first) as an equation row."""
    c = np.trim_zeros(np.asarray(coeffs, dtype=float), "f")
    scale = float(np.max(np.abs(c))) if c.size else 1.0
    c = np.array([0.0 if abs(a) <= 1e-12 * scale else a for a in c])
    if c.size == 0 or not np.any(c):
        return Row(Num(0.0))
    n = c.size - 1
    items: list = []
    for k, a in enumerate(c):
        p = n - k
        if a == 0:
            continue
        if items:
            items.append(Op("-" if a < 0 else "+"))
        elif a < 0:
            items.append(Op("-"))
        mag = abs(a)
        if not (mag == 1 and p > 0):
            items.append(Num(mag))
        if p == 1:
            items.append(Sym(var))
        elif p > 1:
            items.append(Sup(Sym(var), Num(p, "g")))
    return Row(*items)


def _tf_equation(key: str, axis: str, tf, ident: str) -> Equation:
    name, _, sub = key.partition("_")
    num, den = tf.num[0][0], np.trim_zeros(np.asarray(tf.den[0][0], dtype=float), "f")
    rhs = (_poly_math(np.asarray(num) / den[0]) if den.size == 1
           else Frac(_poly_math(num), _poly_math(den)))
    return Equation(Row(Sym(name, f"{sub},{axis}" if sub else axis),
                        Op("("), Sym("s"), Op(")"), Op("="), rhs), id=ident)


def _roots(r) -> str:
    r = np.sort_complex(np.asarray(r, dtype=complex))
    if r.size == 0:
        return "none"
    parts = []
    for z in r:
        scale = abs(z)
        re_, im = _clean(z.real, scale), _clean(z.imag, scale)
        if im == 0:
            parts.append(_g(re_, ".6g"))
        else:
            parts.append(f"{_g(re_, '.6g')} {'+' if im >= 0 else '-'} {_g(abs(im), '.6g')}j")
    return ", ".join(parts)


def _badge(passed: bool | None, text: str | None = None) -> Badge:
    if passed is None:
        return Badge(text or "not judged", "skip")
    return Badge(text or ("PASS" if passed else "FAIL"), "pass" if passed else "fail")


# -- sections -----------------------------------------------------------------------
def section_model(ctx: _Context) -> Section:
    p = ctx.params
    s = Section("model", "The model")
    s.blocks.append(Paragraph(
        "A quadrotor carrying a single-joint arm (link 1 fixed below the body, link 2 on "
        "the joint), modelled as one coupled multibody system derived with Kane's method "
        "and solved with its 7×7 mass matrix (docs/assumptions.md §3; the paper's "
        "Newton–Euler recursion serves as an independent check). States: position x, y, "
        "z, ZYX Euler angles φ, θ, ψ, their rates, the joint angle q1 and its rate. "
        "Inputs: thrust T, body torques τx, τy, τz, joint torque τj and the force fe on "
        "the end effector. The controller is the paper's cascade: position PID → attitude "
        "command → attitude PID, with the disturbance observer of @[eq-dob] on each "
        "attitude axis and a force feed-forward G_d(s); the linear analysis and the "
        "nonlinear simulation are built from the same blocks."))
    rows = [("total mass m_q + m_1 + m_2", f"{p.m_total:.6g}", "kg"),
            ("thrust per rotor per (rad/s)², k_T", f"{p.k_T:.6g}", "N s²"),
            ("drag torque per rotor per (rad/s)², k_Q", f"{p.k_Q:.6g}", "N m s²"),
            ("rotor speed at hover", f"{p.hover_rotor_speed:.6g}", "rad/s"),
            ("rotor reading (docs/assumptions.md §7)", p.rotor_coefficients, "-"),
            ("reach L_1 + L_2", f"{p.L_1 + p.L_2:.6g}", "m")]
    s.blocks.append(Table("Derived quantities", ("quantity", "value", "unit"), tuple(rows),
                          align=("left", "right", "left")))
    ctx.numbers["model"] = {"m_total": p.m_total, "k_T": p.k_T, "k_Q": p.k_Q,
                            "hover_rotor_speed": p.hover_rotor_speed}
    return s


def section_assumptions(ctx: _Context) -> Section:
    s = Section("assumptions", "Conventions and assumptions", appendix=True)
    s.blocks.append(Paragraph(
        "Every gap and slip of the reference paper and how it was decided, as "
        "in docs/assumptions.md. Conventions: world z up, body axes x forward, y left, "
        "z up; ZYX Euler angles; q1 = 0 arm forward along +x_b, q1 = −π/2 hanging; loop "
        "transfers in the negative-feedback convention, L = −(controller side ← plant "
        "side) at the broken point."))
    s.blocks.extend(markdown_blocks(ASSUMPTIONS_MARKDOWN, level=2))
    return s


def _field_rows(obj, sources: dict | None = None) -> tuple:
    sources = sources or {}
    rows = []
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        rows.append((f.name, _g(v, ".6g") if isinstance(v, float) else str(v),
                     f.metadata.get("unit", ""),
                     sources.get(f.name, f.metadata.get("source", "")),
                     f.metadata.get("doc", "")))
    return tuple(rows)


_FIELD_ALIGN = ("left", "right", "left", "left", "left")


def section_parameters(ctx: _Context) -> Section:
    s = Section("parameters", "Parameters")
    head = ("name", "value", "unit", "source", "meaning")
    sources = ({k: ctx.design.source_of(f"params.{k}") for k in ctx.params.to_dict()}
               if ctx.design is not None else {})
    s.blocks.append(Table("Vehicle parameters (QuadArmParams)", head,
                          _field_rows(ctx.params, sources), align=_FIELD_ALIGN,
                          size="small", table_id="tab-params"))
    used = sorted(set(ctx.definition.margins.gains) | {ctx.definition.observer_loop.gains},
                  key=list(GAIN_LABELS).index)
    for name in used:
        g = ctx.gains(name)
        what = (f"design {ctx.label(name)!r}" if name == "design" else f"preset {name!r}")
        gsources = ({k: ctx.design.source_of(f"gains.{k}") for k in g.to_dict()}
                    if name == "design" else {})
        s.blocks.append(Table(f"Controller gains, {what} (ControllerGains)", head,
                              _field_rows(g, gsources), align=_FIELD_ALIGN, size="small"))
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
        "arm's weight moment about the body origin and the joint torque holds link 2. "
        f"Values below round-off ({ROUND_OFF:g}) are shown as 0."))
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
                          ("q1 [deg]", "T [N]", "T/(m g)", "τx [N m]", "τy [N m]",
                           "τz [N m]", "τj [N m]"), tuple(rows)))
    ctx.numbers["trim"] = numbers
    return s


def _dob_equations() -> list:
    """The observer law and the torque sum (docs/controller.md, 'Disturbance observer')."""
    return [
        Equation(Row(Sym("G", "n"), Op("("), Sym("s"), Op(")"), Op("="),
                     Frac(Num(1, "g"), Row(Sym("J", "n"), Sup(Sym("s"), Num(2, "g"))))),
                 id="eq-gn"),
        Equation(Row(Sym("Q"), Op("("), Sym("s"), Op(")"), Op("="),
                     Frac(Sym("g"), Row(Sym("s"), Op("+"), Sym("g")))), id="eq-q"),
        Equation(Row(Hat(Sym("tau", "dis")), Op("="), Sym("Q"), Op("("), Sym("s"), Op(")"),
                     Op("("), Sup(Sym("G", "n"), Row(Op("-"), Num(1, "g"))), Op("("),
                     Sym("s"), Op(")"), Sym("y"), Op("-"), Sym("tau", "cmd"), Op(")"),
                     Op(","), Text("   "), Sym("tau", "cmd"), Op("="), Sym("tau", "des"),
                     Op("-"), Hat(Sym("tau", "dis")), Op("+"), Sym("tau", "ff")),
                 id="eq-dob"),
    ]


def section_transfer(ctx: _Context) -> Section:
    s = Section("transfer", "Transfer functions G, G_n, Q, G_d")
    gains = ctx.gains(ctx.definition.observer_loop.gains)
    cfg = ctx.config
    tfs = transfer_functions(ctx.params, gains, nominal_inertia=cfg.nominal_inertia,
                             q_order=cfg.q_order, q_relative_degree=cfg.q_relative_degree)
    s.blocks.append(Paragraph(
        f"Linearised at hover with the arm hanging (q1 = {math.degrees(tfs.q1):.0f}°), "
        f"gains {ctx.label(ctx.definition.observer_loop.gains)!r}. G: torque → angle of "
        "the vehicle (about the system centre of mass); G_n: the observer's nominal model "
        "@[eq-gn] with the bare quadrotor's inertia; Q: the observer filter @[eq-q] "
        "(first order unless the design says otherwise); G_d: end-effector force → "
        "equivalent torque (docs/assumptions.md §15). The observer estimates the "
        "disturbance torque from the measured rate or angle y and the commanded torque, "
        "@[eq-dob] (docs/controller.md, 'Disturbance observer')."))
    s.blocks.extend(_dob_equations())
    rows, numbers = [], {}
    for axis in ("roll", "pitch", "yaw"):
        s.blocks.append(Heading(f"{axis.capitalize()} axis", 2))
        s.blocks.append(Paragraph(
            f"J = {tfs.inertia[axis]:.6g} kg m², J_n = {tfs.nominal_inertia[axis]:.6g} "
            f"kg m², J/J_n = {tfs.inertia[axis] / tfs.nominal_inertia[axis]:.4f}."))
        for key in ("G", "G_n", "Q", "G_d"):
            tf = getattr(tfs, key)[axis]
            name = f"{key}_{axis}"
            s.blocks.append(_tf_equation(key, axis, tf, f"eq-{key.lower()}-{axis}"))
            rows.append((name, _roots(tf.poles()), _roots(tf.zeros()),
                         _g(float(np.real(tf(0.0))) if key in ("Q", "G_d") else math.nan,
                            ".6g")))
            numbers[name] = {"num": list(tf.num[0][0]), "den": list(tf.den[0][0]),
                             "poles": [[z.real, z.imag] for z in np.sort_complex(tf.poles())],
                             "zeros": [[z.real, z.imag] for z in np.sort_complex(tf.zeros())]}
    s.blocks.append(Table("Poles and zeros (DC gain where finite)",
                          ("transfer", "poles [rad/s]", "zeros [rad/s]", "DC gain"),
                          tuple(rows), align=("left", "left", "left", "right")))
    crows = tuple((k, _g(c.size, ".4g"), c.unit, c.description)
                  for k, c in tfs.couplings.items())
    s.blocks.append(Table("Couplings the per-axis picture neglects (|equivalent| at 1 rad/s)",
                          ("coupling", "size", "unit", "what"), crows,
                          align=("left", "right", "left", "left")))
    ctx.numbers["transfer"] = {"inertia": dict(tfs.inertia),
                               "nominal_inertia": dict(tfs.nominal_inertia),
                               "functions": numbers,
                               "couplings": {k: c.size for k, c in tfs.couplings.items()}}
    return s


MARGIN_HEADER = ("gains", "controller", "deriv", "q1 [deg]", "point", "GM+ [dB]", "GM- [dB]",
                 "PM [deg]", "w_pm [rad/s]", "DM [ms]", "Ms", "verdict")
MARGIN_CLASSES = ("gains", "controller", "derivative", "q1_deg", "point", "gm_increase_db",
                  "gm_reduction_db", "pm_deg", "pm_frequency", "dm_ms", "ms", "verdict")

#: requirement -> (label, unit, scale to the shown unit, the worse direction is lower)
_REQUIREMENTS = (
    ("stable", "closed loop stable", "", 1.0, None),
    ("gain_margin", "gain-increase margin GM+", "dB", 1.0, True),
    ("gain_reduction_margin", "gain-reduction margin GM-", "dB", 1.0, False),
    ("phase_margin", "phase margin |PM|", "deg", 1.0, True),
    ("delay_margin", "delay margin DM", "ms", 1e3, True),
    ("max_sensitivity", "peak sensitivity Ms", "-", 1.0, False),
)


def _where(r) -> str:
    return f"{r.gains} / {r.controller} / q1 {math.degrees(r.q1):.0f}° / {r.point}"


def _rollup(rows) -> list[dict]:
    """Per requirement: loops judged and failing, the worst value and where it binds."""
    out = []
    for name, label, unit, scale, lower in _REQUIREMENTS:
        checks = [(r, r.check(name)) for r in rows]
        fails = [(r, c) for r, c in checks if not c.passed]
        judged = [(r, c) for r, c in checks if r.stable and math.isfinite(c.value)] \
            if lower is not None else []
        worst = None
        if judged:
            key = (lambda rc: rc[1].value) if lower else (lambda rc: -rc[1].value)
            pool = [rc for rc in fails if rc[0].stable] or judged
            worst = min(pool, key=key)
        limit = checks[0][1].limit if checks else math.nan
        out.append({"requirement": name, "label": label, "unit": unit, "scale": scale,
                    "limit": limit, "n": len(checks), "failed": len(fails),
                    "worst": worst, "passed": not fails})
    return out


def _rollup_table(rows, caption: str) -> Table:
    body, classes = [], []
    for r in _rollup(rows):
        lim = r["limit"]
        limit = ("-" if r["requirement"] == "stable" else "off" if math.isnan(lim)
                 else ("≥ " if r["requirement"] in ("gain_margin", "phase_margin",
                                                     "delay_margin") else "≤ ")
                 + _g(lim * r["scale"], ".4g") + (f" {r['unit']}" if r["unit"] != "-" else ""))
        if r["worst"] is None and r["requirement"] == "gain_margin" and r["n"] \
                and not r["failed"]:
            worst, where = "inf", "no phase crossover limits a gain increase"
        elif r["worst"] is None:
            worst, where = ("-", "-") if r["requirement"] != "stable" else (
                f"{r['n'] - r['failed']} of {r['n']} stable", "-")
            if r["requirement"] == "stable" and r["failed"]:
                unstable = [x for x in rows if not x.stable]
                where = "; ".join(_where(x) for x in unstable[:3]) + (
                    f" (+{len(unstable) - 3} more)" if len(unstable) > 3 else "")
        else:
            row, check = r["worst"]
            worst = _g(check.value * r["scale"], ".4g")
            where = _where(row)
        body.append((r["label"], limit, worst, where, f"{r['failed']} of {r['n']}",
                     _badge(r["passed"])))
        classes.append("pass" if r["passed"] else "fail")
    return Table(caption, ("requirement", "limit", "worst case", "where it binds",
                           "loops failing", "verdict"), tuple(body), tuple(classes),
                 align=("left", "left", "right", "left", "right", "left"),
                 table_id="tab-requirements")


def _margin_intro(ctx: _Context) -> str:
    judged = ctx.definition.requirements.summary()
    return ("Loop at a time: each analysis point is broken with every other loop closed "
            "(points T, tau_x, tau_y, tau_z at the plant input; ax, ay, az at the "
            "acceleration commands), the arm locked at q1. GM+ is the smallest gain-increase "
            "margin, GM- the largest gain-reduction margin (a conditionally stable loop "
            "fails if the loop gain drops by it), PM the binding phase margin, DM the "
            f"smallest delay margin. Requirements: {judged}; an unstable closed loop fails "
            "every requirement. Method: margin_survey (one closed loop per combination, "
            "allmargin at each point).")


def section_margins(ctx: _Context) -> Section:
    rows = ctx.survey()
    s = Section("margins", "Margins at every analysis point")
    s.blocks.append(Paragraph(_margin_intro(ctx) + (
        " The worst loop per analysis point is below; every loop is in @[margin-table]."
        if "margin_table" in ctx.definition.sections else "")))
    body, classes = [], []
    for point in dict.fromkeys(r.point for r in rows):
        sel = [r for r in rows if r.point == point]
        n_fail = sum(not r.passed for r in sel)
        stable = [r for r in sel if r.stable]

        def worst(attr, lower=True, pool=stable):
            vals = [r for r in pool if math.isfinite(getattr(r, attr))]
            if not vals:
                return None
            return (min if lower else max)(vals, key=lambda r: getattr(r, attr))
        pm = worst("pm_deg")
        pm = min(stable, key=lambda r: abs(r.pm_deg)) if stable else None
        gm, dm, ms = worst("gm_increase_db"), worst("dm_s"), worst("ms", lower=False)
        gm_text = ("-" if not stable else "inf" if gm is None
                   else _g(gm.gm_increase_db, ".2f"))
        bad = sorted({REQUIREMENT_LABELS[n] for r in sel for n in r.failed})
        body.append((point, str(len(sel)), str(len(sel) - n_fail), str(n_fail),
                     gm_text,
                     "-" if pm is None else _g(abs(pm.pm_deg), ".1f"),
                     "-" if pm is None else f"{pm.gains} / {pm.controller} / "
                                            f"{math.degrees(pm.q1):.0f}°",
                     "-" if dm is None else _g(1e3 * dm.dm_s, ".4g"),
                     "-" if ms is None else _g(ms.ms, ".3f"),
                     _badge(n_fail == 0, "PASS" if n_fail == 0 else "FAIL " + ",".join(bad))))
        classes.append("pass" if n_fail == 0 else "fail")
    n_fail = sum(not r.passed for r in rows)
    s.blocks.append(Table(
        f"Worst loop per analysis point: {len(rows)} loops, {n_fail} fail",
        ("point", "loops", "pass", "fail", "min GM+ [dB]", "min |PM| [deg]",
         "PM binds at", "min DM [ms]", "max Ms", "verdict"), tuple(body), tuple(classes),
        align=("left", "right", "right", "right", "right", "right", "left", "right", "right",
               "left"), table_id="tab-margin-rollup"))
    ctx.numbers["requirements"] = ctx.definition.requirements.to_dict()
    ctx.numbers["margins"] = [{**r.to_dict(), "q1_deg": round(math.degrees(r.q1), 9),
                               "verdict": r.verdict} for r in rows]
    return s


def section_margin_table(ctx: _Context) -> Section:
    rows = ctx.survey()
    s = Section("margin_table", "The full margin table", appendix=True)
    s.blocks.append(Paragraph(_margin_intro(ctx)))
    body, classes = [], []
    for r in rows:
        body.append((r.gains, r.controller, r.derivative, _g(math.degrees(r.q1), ".0f"),
                     r.point,
                     _g(r.gm_increase_db, ".2f"), _g(r.gm_reduction_db, ".2f"),
                     _g(r.pm_deg, ".1f"), _g(r.pm_frequency, ".4g"), _g(1e3 * r.dm_s, ".4g"),
                     _g(r.ms, ".3f"), _badge(r.passed, r.verdict.upper()
                                             if not r.passed else "pass")))
        classes.append("pass" if r.passed else "fail")
    n_fail = sum(not r.passed for r in rows)
    s.blocks.append(Table(
        f"Margin table: {len(rows)} loops, {n_fail} fail "
        f"({ctx.definition.requirements.summary()})", MARGIN_HEADER, tuple(body),
        tuple(classes), MARGIN_CLASSES, "margin-table", size="wide"))
    ctx.numbers.setdefault("margins", [{**r.to_dict(), "q1_deg": round(math.degrees(r.q1), 9),
                                        "verdict": r.verdict} for r in rows])
    return s


def _arm_range_design(ctx: _Context, controller: str) -> Design:
    """The design whose margins are swept over the arm angles: the report's design, or
    the vehicle with the first gain table of the margin survey."""
    req = ctx.definition.requirements
    if ctx.design is not None:
        return ctx.design.replace(controller=controller, requirements=req)
    label = ctx.definition.margins.gains[0]
    return Design.paper("force" if label == "paper-force" else "hover").replace(
        params=ctx.params, gains=ctx.gains(label), config=ctx.config, controller=controller,
        requirements=req)


def section_arm_range(ctx: _Context) -> Section:
    """Margins at every point against the arm angle, for the baseline and the observer:
    the survey over the design's arm angles (``hover-arm`` turns the arm through all of
    them), the worst case per point and where it binds."""
    s = Section("arm_range", "Margins over the arm's range")
    body, classes, numbers, weak = [], [], {}, []
    for c, (d, survey) in ctx.arm_range().items():
        angles = ", ".join(f"{a:g}" for a in (d.arm_angles_deg[0], d.arm_angles_deg[-1]))
        for point in dict.fromkeys(r.point for r in survey):
            sel = [r for r in survey if r.point == point]
            stable = [r for r in sel if r.stable]
            unstable = [math.degrees(r.q1) for r in sel if not r.stable]
            pm = min(stable, key=lambda r: abs(r.pm_deg)) if stable else None
            dm = min(stable, key=lambda r: r.dm_s) if stable else None
            ms = max(stable, key=lambda r: r.ms) if stable else None
            n_fail = sum(not r.passed for r in sel)
            if pm is not None and not pm.passed:
                weak.append((abs(pm.pm_deg), c, point, math.degrees(pm.q1)))
            body.append((
                c, point, f"{n_fail} of {len(sel)}",
                "-" if pm is None else f"{_g(abs(pm.pm_deg), '.1f')} at "
                                       f"{math.degrees(pm.q1):+.0f}°",
                "-" if dm is None else f"{_g(1e3 * dm.dm_s, '.3g')} at "
                                       f"{math.degrees(dm.q1):+.0f}°",
                "-" if ms is None else f"{_g(ms.ms, '.3f')} at {math.degrees(ms.q1):+.0f}°",
                ", ".join(f"{a:+.0f}°" for a in unstable) or "none",
                _badge(n_fail == 0, "PASS" if n_fail == 0 else "FAIL " + ",".join(
                    sorted({REQUIREMENT_LABELS[n] for r in sel for n in r.failed})))))
            classes.append("pass" if n_fail == 0 else "fail")
        numbers[c] = [{**r.to_dict(), "q1_deg": round(math.degrees(r.q1), 9),
                       "verdict": r.verdict} for r in survey]
        s.blocks.append(FigureBlock(
            f"Margins of {d.name!r} with controller {c!r} at every analysis point "
            f"against the arm angle ({angles}° in steps of "
            f"{d.arm_angles_deg[1] - d.arm_angles_deg[0]:g}°); requirements dashed, "
            f"angles where the closed loop is unstable shaded.",
            figures.arm_range(survey, f"{d.name}: {c}"), id=f"fig-arm-range-{c}"))
    ref = "@[sec-margins]" if "margins" in ctx.definition.sections else "the margins section"
    intro = (f"The survey of {ref} looks at the arm angles of the report definition; "
             f"`hover-arm` turns the arm through every angle, and a requirement is met "
             f"only if it holds over the whole range. Here every analysis point is "
             f"surveyed at the design's arm angles, all other loops closed "
             f"(`Design.survey()`); @[tab-arm-range] gives the worst case per point and "
             f"the angle where it binds.")
    if weak:
        pm, c, point, q1 = min(weak)
        intro += (f" The weakest loop is {point} with controller {c!r} at q1 = {q1:+.0f}°: "
                  f"PM {_g(pm, '.1f')}°, below the "
                  f"{_g(ctx.definition.requirements.phase_margin_deg, '.0f')}° required.")
    s.blocks.insert(0, Paragraph(intro))
    s.blocks.insert(1, Table(
        "Worst case over the arm's range per controller and analysis point",
        ("controller", "point", "loops failing", "min |PM| [deg] at q1", "min DM [ms] at q1",
         "max Ms at q1", "unstable at", "verdict"), tuple(body), tuple(classes),
        align=("left", "left", "right", "left", "left", "left", "left", "left"),
        table_id="tab-arm-range"))
    ctx.numbers["arm_range"] = numbers
    return s


def _crossover_table(m, what: str) -> Table:
    rows = [(float(w), "phase crossover", f"GM {_g(db(g), '+.4g')} dB", "-")
            for g, w in zip(m.gain_margin, m.gm_frequency, strict=True)]
    rows += [(float(w), "gain crossover", f"PM {_g(p, '+.4g')}°", _g(1e3 * d, ".4g"))
             for p, d, w in zip(m.phase_margin, m.delay_margin, m.pm_frequency, strict=True)]
    rows.sort(key=lambda r: r[0])
    body = tuple((_g(w, ".6g"), kind, margin, dm) for w, kind, margin, dm in rows) or (
        ("-", "no crossover", "-", "-"),)
    return Table(f"Every crossover of {what}", ("ω [rad/s]", "crossover", "margin",
                                                "DM [ms]"), body,
                 align=("right", "left", "left", "right"), table_id="tab-crossovers")


def section_observer_loop(ctx: _Context) -> Section:
    spec = ctx.definition.observer_loop
    s = Section("observer_loop", "The observer loop: Bode, Nyquist, Nichols")
    L = loop_transfer(spec.point, ctx.params, ctx.gains(spec.gains),
                      controller=spec.controller, config=ctx.config)
    m = allmargin(L)
    what = f"L_{spec.point}, controller {spec.controller}, gains {ctx.label(spec.gains)}"
    lo, hi = m.disk_gain_margin
    s.blocks.append(Paragraph(
        f"The loop broken at {spec.point} (controller {spec.controller!r}, gains "
        f"{ctx.label(spec.gains)!r}, arm hanging), every other loop closed: "
        f"`loop_transfer({spec.point!r}, controller={spec.controller!r})`. Closed loop "
        f"{'stable' if m.stable else 'NOT stable'} ({m.unstable_closed_loop_poles} unstable "
        f"pole(s)). Every crossover is in @[tab-crossovers] and marked in @[fig-bode], "
        f"@[fig-nyquist] and @[fig-nichols]. Binding margins: GM "
        f"{_g(m.binding_gain_margin_db, '+.4g')} dB, PM {_g(m.binding_phase_margin, '.4g')}° at "
        f"{_g(m.binding_pm_frequency, '.4g')} rad/s, DM "
        f"{_g(1e3 * m.binding_delay_margin, '.4g')} ms; disk margin α = "
        f"{_g(m.disk_margin, '.4g')} (gain {_g(db(lo), '+.3g')}/{_g(db(hi), '+.3g')} dB, phase "
        f"±{_g(m.disk_phase_margin, '.3g')}°)."))
    s.blocks.append(_crossover_table(m, what))
    s.blocks.append(FigureBlock(f"Bode diagram of {what}, margins marked.",
                                figures.bode(L, m, f"Bode: {what}"), id="fig-bode"))
    s.blocks.append(FigureBlock(f"Nyquist diagram of {what}.",
                                figures.nyquist(L, m, f"Nyquist: {what}"), id="fig-nyquist"))
    s.blocks.append(FigureBlock(f"Nichols chart of {what}.",
                                figures.nichols(L, m, f"Nichols: {what}"), id="fig-nichols"))
    ctx.numbers["observer_loop"] = m.to_dict()
    return s


def section_robustness(ctx: _Context) -> Section:
    d = ctx.definition
    sp, rb = d.sensitivity, d.robustness
    gains = ctx.gains(d.observer_loop.gains)
    s = Section("robustness", "Sensitivity and robustness")
    results = [loop_sensitivities(sp.point, params=ctx.params, gains=gains, controller=c,
                                  config=ctx.config) for c in sp.controllers]
    ms_limit = d.requirements.max_sensitivity
    rows = tuple((c, _badge(r.stable, "stable" if r.stable else "UNSTABLE"), _g(r.Ms, ".4g"),
                  _g(r.w_Ms, ".4g"), _g(r.Mt, ".4g"), _g(r.w_Mt, ".4g"),
                  _badge(bool(r.stable and r.Ms <= ms_limit)))
                 for c, r in zip(sp.controllers, results, strict=True))
    s.blocks.append(Table(f"Peak sensitivities at {sp.point}",
                          ("controller", "closed loop", "Ms", "ω_Ms [rad/s]", "Mt",
                           "ω_Mt [rad/s]", f"Ms ≤ {ms_limit:g}"),
                          rows, align=("left", "left", "right", "right", "right", "right",
                                       "left")))
    s.blocks.append(FigureBlock(
        f"Sensitivity S and complementary sensitivity T at {sp.point}.",
        figures.sensitivity(results, sp.controllers, f"S and T at {sp.point}"),
        id="fig-sensitivity"))
    rm = robustness_map(rb.axis, ratios=np.geomspace(*rb.ratio_range, rb.ratios),
                        bandwidths=np.geomspace(*rb.bandwidth_range, rb.bandwidths),
                        delays=(rb.delay_s,), params=ctx.params, gains=gains,
                        config=ctx.config)
    st = rm.stable[:, :, 0, 0, 0]
    dm = rm.delay_margin[:, :, 0, 0, 0][st]
    pm = rm.phase_margin[:, :, 0, 0, 0][st]
    s.blocks.append(Paragraph(
        f"Robustness of the {rb.axis} axis (PID + observer) to a wrong nominal inertia "
        "(J/J_n) and to the observer bandwidth g: closed-loop stability and the delay "
        f"margin over a {rb.ratios} × {rb.bandwidths} grid"
        + (f", input delay {1e3 * rb.delay_s:g} ms" if rb.delay_s else "")
        + f" (J/J_n {rb.ratio_range[0]:g} to {rb.ratio_range[1]:g}, g "
        f"{rb.bandwidth_range[0]:g} to {rb.bandwidth_range[1]:g} rad/s): stable on "
        f"{st.mean():.1%} of the grid"
        + (f"; where stable, DM {1e3 * dm.min():.4g} to {1e3 * dm.max():.4g} ms and PM "
           f"{pm.min():.4g} to {pm.max():.4g}°" if st.any() else "")
        + " (@[fig-map-delay], @[fig-map-phase])."))
    dense = rb.ratios * rb.bandwidths > 120 * 120
    for quantity, ident in (("delay_margin", "fig-map-delay"), ("phase_margin",
                                                                "fig-map-phase")):
        label = quantity.replace("_", " ")
        s.blocks.append(FigureBlock(
            f"Robustness map, {rb.axis} axis: {label} over (g, J/J_n).",
            figures.robustness(rm, quantity, f"{rb.axis}: {label}", raster=dense),
            id=ident, raster=dense))
    ctx.numbers["sensitivity"] = [{"controller": c, "stable": r.stable, "Ms": r.Ms,
                                   "w_Ms": r.w_Ms, "Mt": r.Mt, "w_Mt": r.w_Mt}
                                  for c, r in zip(sp.controllers, results, strict=True)]
    ctx.numbers["robustness"] = {"axis": rb.axis, "stable_fraction": float(st.mean()),
                                 "delay_margin_min_stable": float(dm.min())
                                 if st.any() else None}
    return s


_METRICS = (("rms_x_error", "RMS x err [m]", ".4g"), ("rms_y_error", "RMS y err [m]", ".4g"),
            ("max_abs_x_error", "max |x err| [m]", ".4g"),
            ("max_abs_y_error", "max |y err| [m]", ".4g"),
            ("max_abs_pitch_deg", "max |pitch| [deg]", ".4g"),
            ("rms_torque", "RMS |τ| [N m]", ".4g"), ("peak_torque", "peak |τ| [N m]", ".4g"))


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
    if ctx.definition.table5.include and "table5" in ctx.definition.sections \
            and design is None:
        # Table 5's runs are the paper's scenarios at their own durations: reuse them.
        shared = dict(ctx.reproduction().results)
    for k, spec in enumerate(ctx.definition.scenarios):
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
        s.blocks.append(Heading(spec.name, 2))
        s.blocks.append(Paragraph(f"{sc.description} (simulated {spec.run_duration:g} s, "
                                  f"gains {gains_used}; @[fig-scenario-{k}])."))
        rows = tuple((c, *(_g(r.metrics[key], f) for key, _, f in _METRICS), r.message)
                     for c, r in zip(spec.controllers, results, strict=True))
        s.blocks.append(Table(f"Metrics, {spec.name}",
                              ("controller", *(h for _, h, _ in _METRICS), "end"), rows,
                              size="small"))
        s.blocks.append(FigureBlock(
            f"Time histories, {spec.name}: position errors and attitude per controller.",
            figures.time_history(results, spec.controllers, spec.signals,
                                 f"{spec.name}: time histories"), id=f"fig-scenario-{k}"))
        numbers[spec.name] = {c: {key: r.metrics[key] for key, _, _ in _METRICS} | {
            "message": r.message} for c, r in zip(spec.controllers, results, strict=True)}
    if not ctx.definition.scenarios:
        s.blocks.append(Paragraph("(No scenario in this report definition.)"))
    ctx.numbers["scenarios"] = numbers
    return s


_CLAIM_STATUS = {"holds": "pass", "does not hold": "fail"}


def section_table5(ctx: _Context) -> Section:
    s = Section("table5", "Table 5 of the paper, side by side")
    spec = ctx.definition.table5
    if not spec.include:
        s.blocks.append(Paragraph("(Not included in this report definition.)"))
        return s
    rep = ctx.reproduction()
    s.blocks.append(Paragraph(
        f"The paper's Table 5 next to this model's numbers (exact coupled dynamics, "
        f"{rep.vehicle}, Tables 3/4 gains; nothing tuned) in @[table5], then every claim of "
        "the paper's text with its verdict here (@[claims]). A claim whose runs did not "
        "complete is not judged, unless the divergence itself decides it."))

    def fmt(v, stop=None):
        text = v if isinstance(v, str) else _g(v, ".4g")
        return text if stop is None else f"{text} (truncated: {stop})"

    rows = tuple((r.scenario, r.metric, fmt(r.paper_baseline),
                  fmt(r.model_baseline, r.baseline_stop), fmt(r.paper_proposed),
                  fmt(r.model_proposed, r.proposed_stop), r.proposed) for r in rep.rows)
    s.blocks.append(Table("Table 5 comparison",
                          ("scenario", "metric", "paper baseline", "model baseline",
                           "paper proposed", "model proposed", "proposed"),
                          rows, table_id="table5",
                          align=("left", "left", "right", "right", "right", "right", "left")))
    crow = tuple((Badge(c.verdict.upper() if c.verdict == "does not hold" else c.verdict,
                        _CLAIM_STATUS.get(c.verdict, "skip")), c.text,
                  c.measured, c.reason or "-") for c in rep.claims)
    s.blocks.append(Table("Claims of the paper and their verdicts",
                          ("verdict", "claim", "measured", "why"), crow,
                          tuple(_CLAIM_STATUS.get(c.verdict, "skip") for c in rep.claims),
                          ("verdict", "claim", "measured", "why"), "claims", size="small",
                          align=("left", "left", "left", "left")))
    if rep.alternatives:
        arow = tuple((a["choice"], a.get("baseline", "-"), a.get("dob", "-"))
                     for a in rep.alternatives)
        s.blocks.append(Table("Choices the paper leaves open, hover-arm "
                              "(RMS x error, max pitch)",
                              ("choice", "baseline", "observer"), arow, size="small",
                              align=("left", "left", "left")))
    ctx.numbers["table5"] = {"rows": [{k: v for k, v in r.__dict__.items()} for r in rep.rows],
                             "claims": [c.to_dict() for c in rep.claims],
                             "alternatives": list(rep.alternatives),
                             "vehicle": rep.vehicle,
                             "explanations": list(rep.explanations)}
    for text in rep.explanations:
        s.blocks.append(Paragraph(text))
    return s


def section_realism(ctx: _Context) -> Section:
    """The realism study (optional: minutes of computing; docs/realism.md, section 5):
    computed on the report's design, or read from ``[realism] study``."""
    from qarm_ctrl.realism import RealismStudy, realism_study
    from qarm_ctrl.report.realism_section import realism_blocks

    spec = ctx.definition.realism
    if spec.study:
        study = RealismStudy.read(spec.study, source=f"realism.study = {spec.study!r}")
    else:
        design = ctx.design if ctx.design is not None else Design.paper("hover")
        study = realism_study(design, points=spec.points, duration=spec.duration,
                              bandwidth=spec.bandwidth)
    ctx.numbers["realism"] = study.to_dict()
    return Section("realism", "What realism does to the design", realism_blocks(study))


def section_mpc(ctx: _Context) -> Section:
    """PID, PID + DOB, MPC and offset-free MPC on the report's design (optional: minutes
    of computing; docs/mpc.md, section 11; :mod:`qarm_ctrl.report.mpc_section`)."""
    from qarm_ctrl.report.mpc_section import mpc_blocks, mpc_comparison

    spec = ctx.definition.mpc
    design = ctx.design if ctx.design is not None else Design.paper("hover")
    comp = mpc_comparison(design, scenarios=spec.scenarios, duration=spec.duration,
                          arm_angles_deg=spec.arm_angles_deg, campaigns=spec.campaigns,
                          realistic=spec.realistic,
                          realistic_scenario=spec.realistic_scenario)
    ctx.numbers["mpc"] = comp.to_dict()
    return Section("mpc", "MPC against the paper's controllers", mpc_blocks(comp))


def section_summary(ctx: _Context) -> Section:
    """The executive summary: run last (it reads the other sections' numbers), shown
    first."""
    d = ctx.definition
    s = Section("summary", "Executive summary")
    rows = ctx.survey()
    n_fail = sum(not r.passed for r in rows)
    if ctx.design is not None:
        what = (f"Design {ctx.design.name!r} ({ctx.design.controller} controller"
                + (f", values from {', '.join(sorted(set(ctx.design.sources.values())))}"
                   if ctx.design.sources else "") + ").")
    else:
        what = ("The paper's vehicle (Table 2) with the Tables 3/4 gains, as printed: "
                "nothing tuned.")
    s.blocks.append(Paragraph(
        f"{what} Requirements: {d.requirements.summary()}. "
        + (f"**All {len(rows)} loops meet them.**" if n_fail == 0 else
           f"**{n_fail} of {len(rows)} loops fail at least one requirement.**")
        + " The verdict per requirement, over every loop surveyed (gains "
        + ", ".join(ctx.label(g) for g in d.margins.gains) + "; controllers "
        + ", ".join(d.margins.controllers) + "; q1 "
        + ", ".join(f"{q:g}°" for q in d.margins.q1_deg) + "), is in @[tab-requirements]."))
    s.blocks.append(_rollup_table(rows, "Verdict per requirement, rolled up over every loop"))
    findings = []
    ol = ctx.numbers.get("observer_loop")
    if ol is not None:
        spec = d.observer_loop
        pm = ol.get("phase_margin") or []
        dm = ol.get("delay_margin") or []
        findings.append(
            f"Observer loop ({spec.point}, {spec.controller}, gains "
            f"{ctx.label(spec.gains)}): closed loop "
            f"{'stable' if ol.get('stable') else 'NOT stable'}"
            + (f", binding PM {min(abs(float(p)) for p in pm):.1f}°" if pm else "")
            + (f", DM {1e3 * min(float(x) for x in dm):.4g} ms" if dm else "") + ".")
    worst_pm = min((r for r in rows if r.stable), key=lambda r: abs(r.pm_deg), default=None)
    if worst_pm is not None:
        findings.append(f"Smallest phase margin: {abs(worst_pm.pm_deg):.1f}° at "
                        f"{_where(worst_pm)}.")
    unstable = [r for r in rows if not r.stable]
    if unstable:
        findings.append(f"{len(unstable)} loop(s) with an unstable closed loop, e.g. "
                        f"{_where(unstable[0])}.")
    rb = ctx.numbers.get("robustness")
    if rb is not None:
        findings.append(f"Robustness map ({rb['axis']} axis): closed loop stable on "
                        f"{rb['stable_fraction']:.1%} of the (J/J_n, g) grid.")
    sens = ctx.numbers.get("sensitivity")
    if sens:
        findings.append("Peak sensitivity at " + d.sensitivity.point + ": "
                        + ", ".join(f"{x['controller']} Ms = {_g(x['Ms'], '.4g')}"
                                    for x in sens) + ".")
    t5 = ctx.numbers.get("table5")
    if t5 is not None and t5.get("claims"):
        verdicts = [c["verdict"] for c in t5["claims"]]
        held, failed = verdicts.count("holds"), verdicts.count("does not hold")
        findings.append(f"Claims of the paper: {held} of {len(verdicts)} hold here, "
                        f"{failed} do not, {len(verdicts) - held - failed} not judged "
                        "(@[claims]).")
    sc = ctx.numbers.get("scenarios") or {}
    for name, per in sc.items():
        # The scenario's own error: the axis along which its errors are largest.
        key = max(("rms_x_error", "rms_y_error"),
                  key=lambda k: max(abs(float(m[k])) for m in per.values()))
        parts = ", ".join(f"{c} {_g(m[key], '.3g')} m" for c, m in per.items())
        findings.append(f"{name}: RMS {key[4]} error {parts}.")
    if findings:
        s.blocks.append(Heading("Headline findings", 2))
        s.blocks.append(BulletList(tuple(findings)))
    ctx.numbers["summary"] = {"loops": len(rows), "failing": n_fail,
                              "requirements": [{k: v for k, v in r.items() if k != "worst"}
                                               | {"worst_value": None if r["worst"] is None
                                                  else r["worst"][1].value,
                                                  "where": None if r["worst"] is None
                                                  else _where(r["worst"][0])}
                                               for r in _rollup(rows)]}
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
    paper = design.is_paper()
    if design.controller == "mpc":  # the PID's sections do not apply: the MPC section
        d = dataclasses.replace(d, sections=("parameters", "trim", "mpc", "assumptions"))
        design = design.replace(controller="dob")  # the comparison's PID structure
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
    if not paper:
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


def _effective(definition, design: Design | None) -> ReportDefinition:
    """The definition a build renders: the given one, turned into the design's report."""
    d = _definition(definition)
    return d if design is None else _for_design(d, design, explicit=definition is not None)


def _subject(d: ReportDefinition, design: Design | None) -> str:
    if design is not None:
        return f"Design {design.name!r}"
    return "Paper reproduction (Table 2 vehicle, Tables 3/4 gains)"


def _source(d: ReportDefinition, design: Design | None) -> str:
    defn = Path(d.source).name if d.source.endswith(".toml") else d.source
    if design is not None and design.sources:
        return (f"design values from {', '.join(sorted(set(design.sources.values())))}; "
                f"definition {defn}")
    return f"definition {defn}"


def _colophon() -> str:
    import qarm_ctrl

    return (f"Generated by qarm_ctrl {qarm_ctrl.__version__} (python-control "
            f"{control.__version__}, numpy {np.__version__}, matplotlib "
            f"{matplotlib.__version__}). Self-contained: no remote resources.")


def report_document(
    definition: ReportDefinition | str | os.PathLike | None = None,
    *,
    params: QuadArmParams | None = None,
    design: Design | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    figure_workers: int = 2,
) -> tuple[Document, dict, dict]:
    """Compute a report's sections: the :class:`~qarm_ctrl.report.document.Document`,
    its numbers and the time per section.

    Parameters
    ----------
    definition, params, design, progress, figure_workers
        As :func:`build_report`; ``progress`` is called with ``total`` counting one more
        step, the rendering, which :func:`build_report` does.

    Returns
    -------
    (Document, dict, dict)
        The document, its JSON-able numbers and ``{section key: seconds}``.
    """
    if design is not None:
        if params is not None:
            raise TypeError("build_report(): give either design or params, not both")
        params = design.params
    d = _effective(definition, design)
    ctx = _Context(d, params or QuadArmParams(), design=design)
    if ctx.params != QuadArmParams():
        ctx.numbers["note"] = "non-default vehicle parameters"
    keys = list(d.sections)
    # The summary reads the numbers of the other sections: computed last, shown first.
    order = [k for k in keys if k != "summary"] + (["summary"] if "summary" in keys else [])
    total = len(keys) + 1
    module = sys.modules[__name__]
    built: dict[str, Section] = {}
    times: dict[str, float] = {}
    pool = _figure_pool(figure_workers)
    try:
        if pool is not None and {"summary", "margins", "margin_table"} & set(keys):
            ctx.prefetch_survey(pool)   # the survey runs apart while the others compute
        if pool is not None and "arm_range" in keys:
            ctx.prefetch_arm_range(pool)
        with matplotlib.rc_context(FIGURE_RC):
            for step, key in enumerate(order, start=1):
                if progress is not None:
                    progress(step, total, key)
                ts = time.perf_counter()
                built[key] = getattr(module, f"section_{key}")(ctx)
                times[key] = time.perf_counter() - ts
                if pool is not None:       # drawn while the next sections compute
                    for b in built[key].blocks:
                        if isinstance(b, FigureBlock):
                            b.submit(pool)
        ts = time.perf_counter()
        for sec in built.values():
            for b in sec.blocks:
                if isinstance(b, FigureBlock):
                    b.svg  # noqa: B018 - waits for (or does) the drawing
        times["figures"] = time.perf_counter() - ts
    finally:
        for sec in built.values():
            for b in sec.blocks:
                if isinstance(b, FigureBlock):
                    b.release()
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    doc = Document(d.title, d.description, [built[k] for k in keys],
                   subject=_subject(d, design), date=output_date().date(),
                   version=f"qarm_ctrl {_version()}", source=_source(d, design),
                   colophon=_colophon())
    return doc, ctx.numbers, times


def _draw_nothing() -> None:
    return None


def _figure_pool(workers: int):
    """Processes that draw the figures while the sections compute (``None``: draw here).

    Linux only, forked at once, before the build starts any thread of its own (the
    simulations' threads); a forked worker re-imports nothing, so a user's script needs
    no ``if __name__ == "__main__"`` guard.  A process that already runs other Python
    threads (a notebook kernel, a Dask client) is not forked: a lock one of them holds
    would stay held in the copy.  Then, and on other platforms, the figures are drawn in
    this process.
    """
    import threading

    if workers <= 0 or not sys.platform.startswith("linux") or threading.active_count() > 1:
        return None
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    try:
        pool = ProcessPoolExecutor(max_workers=workers,
                                   mp_context=multiprocessing.get_context("fork"))
        pool.submit(_draw_nothing).result()      # start the workers now
        return pool
    except (OSError, NotImplementedError, RuntimeError):  # pragma: no cover
        return None


def _version() -> str:
    import qarm_ctrl

    return qarm_ctrl.__version__


def build_report(
    definition: ReportDefinition | str | os.PathLike | None = None,
    *,
    out_dir: str | os.PathLike | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    params: QuadArmParams | None = None,
    design: Design | None = None,
    figure_workers: int = 2,
) -> ReportOutput:
    """Compute and render a design report as PDF, HTML and JSON, written atomically.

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
        :func:`stderr_progress` prints ``[3/13] trim...``.
    params : QuadArmParams, optional
        Vehicle parameters (Table 2 by default).
    design : Design, optional
        The design to report on (its vehicle, gains, controller and requirements; see
        docs/report.md, section '3. A design's report').
    figure_workers : int
        Processes that draw the figures (as SVG) and run the margin survey while the
        other sections compute; 0 does everything in this process.  The files are the
        same either way.

    Returns
    -------
    ReportOutput

    Notes
    -----
    The outputs are rendered into a temporary folder inside ``out_dir`` and moved into
    place with :func:`os.replace` once all three are complete; on any error (or
    interruption) the temporary folder is removed and the previous report is left as it
    was.  Deterministic: the same definition, parameters and date (``SOURCE_DATE_EPOCH``
    when set, else today) give byte-identical PDF, HTML and JSON; the build time is not
    in the files.
    """
    t0 = time.perf_counter()
    out = Path(DEFAULT_OUT_DIR if out_dir is None else out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".report-tmp-", dir=out))
    doc = None
    try:
        doc, numbers, times = report_document(definition, params=params, design=design,
                                              progress=progress,
                                              figure_workers=figure_workers)
        names = _effective(definition, design).output
        total = len(doc.sections) + 1
        if progress is not None:
            progress(total, total, "render")
        ts = time.perf_counter()
        pages = render_document(doc, pdf=tmp / names.pdf)
        times["render_pdf"] = time.perf_counter() - ts
        th = time.perf_counter()
        render_document(doc, html=tmp / names.html)
        times["render_html"] = time.perf_counter() - th
        numbers["pdf_pages"] = pages
        (tmp / names.json).write_text(
            json.dumps(json_safe(numbers), indent=1, sort_keys=True) + "\n", encoding="utf-8")
        times["render"] = time.perf_counter() - ts
        for name in (names.json, names.pdf, names.html):
            os.replace(tmp / name, out / name)
    finally:
        for fig in (doc.figures() if doc is not None else ()):
            fig.release()
        shutil.rmtree(tmp, ignore_errors=True)
    return ReportOutput(out / names.html, out / names.pdf, out / names.json,
                        json_safe(numbers), pages, time.perf_counter() - t0, times, doc)
