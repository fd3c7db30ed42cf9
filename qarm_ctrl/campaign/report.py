"""A campaign's report: yields, the linear prediction against the outcome, the metrics'
distributions, what drives them, and the worst samples -- as the report's blocks.

:func:`campaign_document` builds a :class:`qarm_ctrl.report.Document` from a
:class:`~qarm_ctrl.campaign.result.CampaignResult`; :func:`build_campaign_report` renders
it with the design report's :func:`~qarm_ctrl.report.render_document` (HTML by Jinja2,
PDF by typst): the same blocks and renderers as every report, no second one.  See
docs/campaigns.md, "Reading".
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

__all__ = ["campaign_document", "build_campaign_report"]

_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")


def _fmt(v: Any, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


def _numeric_keys(result) -> list[str]:
    """The varied keys (or their draws) with numeric values, for the scatter plots."""
    c = result.campaign
    out = []
    for q in c.uncertain:
        col = q.keys[0] if q.keys == (q.name,) and q.distribution.relative == "absolute" \
            else f"draw.{q.name}"
        vals = [r.get(col) for r in result.rows()]
        if vals and all(isinstance(v, int | float) and not isinstance(v, bool) or v is None
                        for v in vals) and any(v is not None for v in vals):
            out.append(col)
    return out


def _panels(n: int, width: float = 7.0, height: float = 2.1):
    """A figure of ``n`` panels, two a row (spare ones hidden), and the ``n`` axes."""
    from matplotlib.figure import Figure

    nrows = max(1, math.ceil(n / 2))
    fig = Figure(figsize=(width, height * nrows))
    flat = list(fig.subplots(nrows, 2, squeeze=False).ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def _histograms(result, metrics: list[str]):
    c = result.campaign
    fig, axes = _panels(len(metrics))
    rows = [r for r in result.rows() if r["status"] == "ok"]
    for ax, m in zip(axes, metrics, strict=True):
        held = [r for r in rows if r["completed"] and r.get(m) is not None]
        values = [float(r[m]) for r in held if math.isfinite(float(r[m]))]
        if values:
            lo, hi = min(values), max(values)
            bins = 20 if hi > lo else 1
            for j, ctrl in enumerate(c.controllers):
                v = [float(r[m]) for r in held if r["controller"] == ctrl]
                ax.hist(v, bins=bins, range=(lo, hi) if hi > lo else None, alpha=0.55,
                        color=_COLOURS[j % len(_COLOURS)], label=ctrl)
        req = next((q for q in c.requirements if q.metric == m), None)
        if req is not None:
            for bound in (req.max, req.min):
                if bound is not None:
                    ax.axvline(bound, color="k", lw=0.8, ls="--")
        ax.set_xlabel(m)
        ax.set_ylabel("runs")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def _scatter(result, pairs: list[tuple[str, str]]):
    c = result.campaign
    fig, axes = _panels(len(pairs))
    rows = [r for r in result.rows() if r["status"] == "ok"]
    for ax, (x, y) in zip(axes, pairs, strict=True):
        for j, ctrl in enumerate(c.controllers):
            colour = _COLOURS[j % len(_COLOURS)]
            mine = [r for r in rows if r["controller"] == ctrl and r.get(x) is not None]
            held = [r for r in mine if r["completed"] and r.get(y) is not None]
            ax.scatter([r[x] for r in held], [r[y] for r in held], s=9, color=colour,
                       label=ctrl)
            gone = [r for r in mine if not r["completed"]]
            if gone:  # a run that did not complete has no value to plot: marked below
                ax.scatter([r[x] for r in gone], [0.0] * len(gone), s=14, marker="x",
                           color=colour, label=f"{ctrl}: diverged")
        ax.set_xlabel(x)
        ax.set_ylabel(y)
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    return fig


def campaign_document(result, *, n_worst: int = 5):
    """The report of a campaign as a :class:`qarm_ctrl.report.Document`.

    Parameters
    ----------
    result : CampaignResult
        :meth:`CampaignResult.load` of the campaign's folder (complete or not).
    n_worst : int
        Worst samples listed per controller.

    Returns
    -------
    qarm_ctrl.report.Document
    """
    from qarm_ctrl import __version__
    from qarm_ctrl.provenance import output_date
    from qarm_ctrl.report.document import (
        Badge,
        BulletList,
        Document,
        FigureBlock,
        Paragraph,
        Preformatted,
        Section,
        Table,
    )

    c = result.campaign
    counts = result.counts()
    sections = []

    # -- yields --
    rows, classes = [], []
    for y in result.yields():
        status = "info" if not y.n else ("pass" if y.passed == y.n else
                                         "fail" if y.passed == 0 else "info")
        rows.append((y.controller, y.requirement, f"{y.passed} / {y.n}",
                     Badge(f"{100 * y.fraction:.1f} %" if y.n else "-", status),
                     f"{100 * y.low:.1f}–{100 * y.high:.1f} %"))
        classes.append(status if status != "info" else "")
    state = "complete" if result.complete else \
        f"INCOMPLETE: {result.table.num_rows} of {result.total} runs on disk"
    intro = [Paragraph(
        f"{c.samples} samples × {len(c.controllers)} controllers "
        f"({', '.join(f'`{x}`' for x in c.controllers)}), plan `{c.plan}`, seed {c.seed}, "
        f"scenario `{c.scenario.name}`; {state}.")]
    intro.append(BulletList(tuple(
        f"`{ctrl}`: {k['ok']} valid, {k['diverged']} diverged, {k['invalid']} invalid, "
        f"{k['failed']} failed" for ctrl, k in counts.items())))
    intro.append(Table(
        "Yield per requirement: passed / valid samples, Wilson 95 % interval "
        "(a run that diverged fails every requirement)",
        ("controller", "requirement", "passed", "yield", "95 % interval"), tuple(rows),
        row_classes=tuple(classes), table_id="tab-yields"))
    sections.append(Section("yields", "Yields", intro))

    # -- linear against nonlinear --
    if c.linear_enabled:
        blocks: list = [Paragraph(
            "Each sample's linear prediction against its nonlinear outcome: the "
            "closed-loop poles at the campaign's arm angles "
            f"({', '.join(f'{math.degrees(q):g}°' for q in c.linear_q1)}), and the "
            "observer robustness map at the sample's inertia ratios, bandwidths and sample "
            "time (controllers with the observer).")]
        for by, what in (("poles", "closed-loop poles"), ("map", "robustness map")):
            cells = result.confusion(by)
            trows = []
            for ctrl, cell in cells.items():
                if not any(cell.values()):
                    continue
                for (stable, div), samples in cell.items():
                    shown = ", ".join(map(str, samples[:10])) + (" …" if len(samples) > 10
                                                                  else "")
                    trows.append((ctrl, "stable" if stable else "unstable",
                                  "diverged" if div else "held", str(len(samples)), shown))
            if trows:
                blocks.append(Table(
                    f"Linear prediction ({what}) against the nonlinear outcome",
                    ("controller", "linear says", "nonlinear", "samples", "which"),
                    tuple(trows), row_classes=tuple(
                        "fail" if (r[1] == "stable") == (r[2] == "diverged") else ""
                        for r in trows), table_id=f"tab-confusion-{by}"))
        lin = [col for col in ("map_delay_margin", "lin_max_real_pole")
               if any(r.get(col) is not None for r in result.rows())]
        lin += [f"lin_{p}_delay_margin" for p in c.linear_points]
        target = c.requirements[0].metric if c.requirements else c.metrics[0]
        if lin:
            blocks.append(FigureBlock(
                f"Linear prediction against the nonlinear {target} (crosses on the axis: "
                "runs that diverged)", _scatter(result, [(x, target) for x in lin]),
                id="fig-linear-vs-nonlinear"))
        sections.append(Section("prediction", "Linear prediction and nonlinear outcome",
                                blocks))

    # -- metrics --
    metrics = list(c.metrics)
    sections.append(Section("metrics", "Metrics", [
        Paragraph("Distribution of each metric over the runs that completed, per "
                  "controller (dashed: the requirement's bound)."),
        FigureBlock("Histograms of the metrics", _histograms(result, metrics),
                    id="fig-histograms")]))

    # -- what drives them --
    keys = _numeric_keys(result)
    judged = [q.metric for q in c.requirements] or metrics[:2]
    pairs = [(k, m) for m in judged for k in keys]
    if pairs:
        sections.append(Section("quantities", "Metrics against the uncertain quantities", [
            Paragraph("Each judged metric against each uncertain quantity (a relative or "
                      "shared quantity as its draw, `draw.<name>`)."),
            FigureBlock("Metrics against the uncertain quantities", _scatter(result, pairs),
                        id="fig-scatter")]))

    # -- worst --
    wblocks: list = []
    if c.requirements or c.metrics:
        metric = c.requirements[0].metric if c.requirements else c.metrics[0]
        for ctrl in c.controllers:
            worst = result.worst(metric, n_worst, ctrl)
            if not worst:
                continue
            trows = tuple((str(w["sample"]), _fmt(w[metric]), _fmt(w["diverged"]),
                           "; ".join(f"{k} = {_fmt(v, '.6g')}" for k, v in w["values"].items()))
                          for w in worst)
            wblocks.append(Table(f"Worst {metric}, {ctrl}",
                                 ("sample", metric, "diverged", "values"), trows,
                                 table_id=f"tab-worst-{ctrl.replace('+', '-')}"))
            wblocks.append(Preformatted("\n".join(w["command"] for w in worst)))
        if wblocks:
            wblocks.insert(0, Paragraph(
                f"The worst samples of `{metric}` (diverged runs first), each with the "
                "command that re-runs it (values exact)."))
            sections.append(Section("worst", "Worst samples", wblocks))

    sections.append(Section("definition", "The campaign file",
                            [Preformatted(c.text or "(no file text)")], appendix=True))
    return Document(
        title=f"Campaign {c.name}",
        description=c.description or f"Robustness campaign `{c.name}`.",
        sections=sections, subject=f"campaign {c.name}", date=output_date().date(),
        version=f"qarm_ctrl {__version__}", source=c.source or str(result.out))


def build_campaign_report(result, out: str | Path | None = None, *, n_worst: int = 5
                          ) -> tuple[Path, Path, int]:
    """Render a campaign's report as ``campaign.html`` and ``campaign.pdf``.

    Parameters
    ----------
    result : CampaignResult
    out : str or Path, optional
        Folder of the two files; ``<campaign folder>/report`` by default.  Each file is
        written to a temporary name and renamed.
    n_worst : int
        Worst samples listed per controller.

    Returns
    -------
    html, pdf : Path
    pages : int
        Pages of the PDF.
    """

    from qarm_ctrl.report.document import write_document

    out = Path(out) if out is not None else Path(result.out) / "report"
    return write_document(campaign_document(result, n_worst=n_worst), out, "campaign")
