"""The comparison report: designs side by side as the report's blocks (HTML and PDF).

:func:`comparison_document` turns a :class:`~qarm_ctrl.tuning.comparison.Comparison`
into a :class:`qarm_ctrl.report.Document`: what differs, the goals' worst cases with
their verdicts, the margin tables against each design's requirements at chosen arm
angles, Bode / Nyquist / sensitivity overlays at every analysis point, the closed-loop
poles, and the scenarios' histories overlaid with their Table 5 metrics.
:func:`build_comparison_report` renders it with the design report's renderers
(``render_document``: Jinja2 HTML and typst PDF), as the campaign report does.  See
docs/tuning.md, section '6. Comparing designs'.
"""

from __future__ import annotations

import math
from pathlib import Path

__all__ = ["comparison_document", "build_comparison_report", "COMPARE_ARM_ANGLES_DEG"]

#: Arm angles of the margin tables and overlays [deg]: hanging (the paper's
#: linearisation) and straight up (where the paper's pitch loop binds, PM 21.8 deg).
COMPARE_ARM_ANGLES_DEG = (-90.0, 90.0)

_MARGIN_COLUMNS = ("design", "stable", "GM up [dB]", "GM down [dB]", "PM [deg]", "DM [ms]",
                   "Ms", "disk α", "verdict")


def _fmt(v, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
        return format(v, spec)
    return str(v)


def _origin(design) -> str:
    source = design.source_of("name")
    return "built in, Design.paper" if source == "default" else source


def _margin_rows(surveys: list, names: list[str], point: str, q1: float):
    from qarm_ctrl.report.document import Badge

    rows, classes = [], []
    for name, survey in zip(names, surveys, strict=True):
        row = next(r for r in survey.rows if r.point == point and math.isclose(r.q1, q1))
        status = "pass" if row.passed else "fail"
        rows.append((name, _fmt(row.stable), _fmt(row.gm_increase_db, ".2f"),
                     _fmt(row.gm_reduction_db, ".2f"), _fmt(row.pm_deg, ".1f"),
                     _fmt(1e3 * row.dm_s, ".1f"), _fmt(row.ms, ".3f"),
                     _fmt(row.disk_alpha, ".3f"), Badge(row.verdict, status)))
        classes.append("" if row.passed else "fail")
    return tuple(rows), tuple(classes)


def comparison_document(comparison, *, arm_angles_deg=COMPARE_ARM_ANGLES_DEG,
                        points=None):
    """The comparison as a :class:`qarm_ctrl.report.Document`.

    Parameters
    ----------
    comparison : Comparison
        :func:`~qarm_ctrl.tuning.comparison.compare`'s result (its scenario runs are
        overlaid when it kept them).
    arm_angles_deg : sequence of float
        Arm angles of the margin tables [deg]; the overlays are drawn at the first.
    points : sequence of str, optional
        Analysis points (all by default).

    Returns
    -------
    qarm_ctrl.report.Document

    Raises
    ------
    ValueError
        For no arm angle, or an unknown analysis point.
    """
    from qarm_ctrl import __version__
    from qarm_ctrl.controller.loops import ANALYSIS_POINTS
    from qarm_ctrl.plots.compare import bode_overlay_plot, nyquist_overlay_plot, pole_map_plot
    from qarm_ctrl.plots.sensitivity import sensitivity_plot
    from qarm_ctrl.plots.time import time_history_plot
    from qarm_ctrl.provenance import output_date
    from qarm_ctrl.report.document import (
        Badge,
        Document,
        FigureBlock,
        Paragraph,
        Section,
        Table,
    )
    from qarm_ctrl.tuning.comparison import SCENARIO_METRICS

    angles = [float(a) for a in arm_angles_deg]
    if not angles or not all(math.isfinite(a) for a in angles):
        raise ValueError(f"arm_angles_deg = {arm_angles_deg!r}: need at least one finite "
                         "angle [deg]")
    points = tuple(ANALYSIS_POINTS) if points is None else tuple(points)
    unknown = [p for p in points if p not in ANALYSIS_POINTS]
    if unknown:
        raise ValueError(f"points: unknown analysis point(s) {', '.join(unknown)}; allowed: "
                         f"{', '.join(ANALYSIS_POINTS)}")
    designs = comparison.designs
    names = [d.name for d in designs]
    sections = []

    # -- what differs --
    rows = tuple((key, *(_fmt(v) for v in vals)) for key, vals in comparison.differences)
    sections.append(Section("differences", "What differs", [
        Paragraph(f"{len(designs)} designs: " + ", ".join(
            f"`{d.name}` ({d.controller}, from {_origin(d)})" for d in designs)
            + ". Every dotted key whose value differs between them:"),
        Table("Keys that differ", ("key", *names), rows or (("(none)",) + ("",) * len(names),),
              table_id="tab-differences")]))

    # -- goals --
    grows, gclasses = [], []
    for g in comparison.goals.goals:
        cells = []
        bad = False
        for wd in comparison.worst:
            r = wd.get(g.name)
            if r is None:
                cells.append("-")
                continue
            bad = bad or not r.met
            where = f" ({r.point}, {r.arm_angle_deg:g}°)" if r.point else ""
            cells.append(Badge(f"{_fmt(r.value)}{where}", "pass" if r.met else "fail"))
        grows.append((g.requirement(), *cells))
        gclasses.append("fail" if bad else "")
    sections.append(Section("goals", "Goals: worst case over the arm angles and vehicles", [
        Paragraph(f"Goal set `{comparison.goals.name}`, evaluated by the tuner's fast path "
                  "(controller/fast.py) over its arm angles and vehicle samples; each cell "
                  "is the worst value and where it binds. `qarm-ctrl tune` confirms a design "
                  "with the independent check (allmargin on the python-control closed "
                  "loop)."),
        Table("Each goal's worst case per design", ("goal", *names), tuple(grows),
              row_classes=tuple(gclasses), table_id="tab-goals")]))

    # -- margins at chosen arm angles --
    surveys = [d.survey(points=points, arm_angles_deg=angles) for d in designs]
    mblocks: list = [Paragraph(
        "Every analysis point at the arm angles "
        + ", ".join(f"{a:g}°" for a in angles)
        + ", each design against its own requirements (`allmargin` on the full closed "
          "loop, Ms from the sensitivity).")]
    for a in angles:
        for p in points:
            r, c = _margin_rows(surveys, names, p, math.radians(a))
            mblocks.append(Table(f"Margins at `{p}`, arm at {a:g}°", _MARGIN_COLUMNS, r,
                                 row_classes=c, size="small",
                                 table_id=f"tab-margins-{p}-{'m' if a < 0 else ''}"
                                          f"{abs(a):g}".replace(".", "_")))
    sections.append(Section("margins", "Margins at the analysis points", mblocks))

    # -- overlays --
    q1 = math.radians(angles[0])
    oblocks: list = [Paragraph(
        f"Each analysis point with the arm at {angles[0]:g}°: the loop transfer of each "
        "design (every other loop closed), its Nyquist curve (radius compressed to "
        "2|L|/(1+|L|), so -1 and the unit circle stay in place) and its sensitivities.")]
    # A periodic sampled loop (multi-rate, or the estimators at the IMU rate) has no
    # frequency response to overlay: its exact margins are in the tables above.
    shown = [(d, n) for d, n in zip(designs, names, strict=True) if not d.digital.periodic]
    if len(shown) < len(designs):
        oblocks.append(Paragraph(
            "Not overlaid (periodic sampled loop, no frequency response; its margins "
            "above are the exact ones of the periodic loop): "
            + ", ".join(f"`{n}`" for d, n in zip(designs, names, strict=True)
                        if d.digital.periodic) + "."))
    for p in points if shown else ():
        loops = [d.loop(p, q1) for d, _ in shown]
        labels = [n for _, n in shown]
        oblocks.append(FigureBlock(f"Bode overlay at `{p}`", bode_overlay_plot(
            loops, labels, title=f"{p}, arm {angles[0]:g}°").figure,
            id=f"fig-bode-{p}"))
        oblocks.append(FigureBlock(f"Nyquist overlay at `{p}`", nyquist_overlay_plot(
            loops, labels, title=f"{p}, arm {angles[0]:g}°").figure,
            id=f"fig-nyquist-{p}"))
        oblocks.append(FigureBlock(f"Sensitivity overlay at `{p}`", sensitivity_plot(
            [d.sensitivity(p, q1) for d, _ in shown], labels=labels,
            title=f"{p}, arm {angles[0]:g}°").figure, id=f"fig-sensitivity-{p}"))
    sections.append(Section("overlays", "Loops overlaid", oblocks))

    # -- poles --
    damping = next((g.min for g in comparison.goals.goals
                    if g.name == "damping" and g.min is not None and g.min > 0), None)
    sections.append(Section("poles", "Closed-loop poles", [
        Paragraph(f"The closed loop's poles with the arm at {angles[0]:g}° (both axes "
                  "symmetric-log)"
                  + (f"; dashed: damping ratio {damping:g}, the goal." if damping else ".")),
        FigureBlock("Closed-loop poles", pole_map_plot(
            [d.closed_loop(q1) for d in designs], names, damping=damping).figure,
            id="fig-poles")]))

    # -- scenarios --
    runs = getattr(comparison, "runs", None) or {}
    sblocks: list = []
    for scen, per in comparison.scenarios.items():
        mrows = tuple((m, *(_fmt(p.get(m)) for p in per)) for m in (*SCENARIO_METRICS,
                                                                     "diverged"))
        sblocks.append(Table(f"Scenario `{scen}`: metrics", ("metric", *names), mrows,
                             table_id=f"tab-scenario-{scen}"))
        if scen in runs:
            sblocks.append(FigureBlock(
                f"Scenario `{scen}`: histories overlaid", time_history_plot(
                    runs[scen], ("x", "y", "z", "theta", "phi"), labels=names).figure,
                id=f"fig-scenario-{scen}"))
    if sblocks:
        sections.append(Section("scenarios", "Scenarios", [Paragraph(
            "Each design flies each scenario with its own controller (the compiled engine); "
            "Table 5's metrics side by side.")] + sblocks))

    # -- campaign yields --
    cblocks: list = []
    for i, c in enumerate(getattr(comparison, "campaigns", ()) or ()):
        which = (f"the compared design `{names[c['compared']]}`" if c["compared"] is not None
                 else f"design `{c['design']}`, not one of the compared designs")
        counts = "; ".join(f"{ctrl}: {n['ok']} valid, {n['failed']} failed, "
                           f"{n['invalid']} invalid, {n['diverged']} diverged"
                           for ctrl, n in c["counts"].items())
        cblocks.append(Paragraph(
            f"Campaign `{c['name']}` (`{c['out']}`) on {which}: {c['samples']} samples"
            + ("" if c["complete"] else " (incomplete: only the rows on disk)")
            + f". Rows: {counts or 'none'}."))
        yrows, yclasses = [], []
        for y in c["yields"]:
            frac = y["passed"] / y["n"] if y["n"] else math.nan
            yrows.append((y["controller"], y["requirement"], f"{y['passed']}/{y['n']}",
                          _fmt(100 * frac, ".0f"),
                          f"{100 * y['low']:.0f} to {100 * y['high']:.0f}"
                          if y["n"] else "-"))
            yclasses.append("" if y["n"] and y["passed"] == y["n"] else "fail")
        cblocks.append(Table(f"Campaign `{c['name']}`: yields", (
            "controller", "requirement", "passed / valid", "yield [%]", "95 % interval [%]"),
            tuple(yrows), row_classes=tuple(yclasses), table_id=f"tab-campaign-{i}"))
    if cblocks:
        sections.append(Section("campaigns", "Campaign yields", [Paragraph(
            "The fraction of valid samples of each campaign that meets each requirement "
            "(a diverged run fails), with a 95 % Wilson interval; read from the campaign's "
            "Parquet rows, not re-run (docs/campaigns.md).")] + cblocks))
    return Document(
        title="Designs compared: " + " / ".join(names),
        description="The designs " + ", ".join(f"`{n}`" for n in names)
        + " side by side: what differs, the goals, the margins, the loops, the "
          "scenarios and the campaign yields given.",
        sections=sections, subject="compare " + " / ".join(names),
        date=output_date().date(), version=f"qarm_ctrl {__version__}",
        source=", ".join(_origin(d) for d in designs))


def build_comparison_report(comparison, out: str | Path, **options
                            ) -> tuple[Path, Path, int]:
    """Render the comparison as ``compare.html`` and ``compare.pdf`` in ``out``.

    Parameters
    ----------
    comparison : Comparison
    out : str or Path
        Folder of the two files (created); each is written to a temporary name and
        renamed, so a failed build leaves no half-written file.
    **options
        Passed to :func:`comparison_document` (``arm_angles_deg``, ``points``).

    Returns
    -------
    html, pdf : Path
    pages : int
        Pages of the PDF.
    """
    import matplotlib

    from qarm_ctrl.report.document import write_document

    with matplotlib.rc_context({"figure.max_open_warning": 0}):  # closed when rendered
        doc = comparison_document(comparison, **options)
    return write_document(doc, out, "compare")
