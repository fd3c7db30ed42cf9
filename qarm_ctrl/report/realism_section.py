r"""The realism study as a report section and a document of its own.

:func:`realism_blocks` turns :func:`qarm_ctrl.realism.realism_study`'s result into
report blocks: what it found (sentences computed from the study's numbers), the table
of each effect's margins, stability over the arm's range and scenario metrics, the
observer bandwidth limits with their nonlinear confirmation, and a dot plot
(:func:`qarm_ctrl.plots.realism.realism_plot`).  The design report's optional
``realism`` section and ``qarm-ctrl realism --out DIR`` (:func:`realism_document`) both
use them (docs/realism.md, section 5).
"""

from __future__ import annotations

import math

__all__ = ["realism_blocks", "realism_document"]

_METRIC_COLUMNS = (("rms_x_error", "RMS x err [m]"), ("max_abs_pitch_deg", "max |pitch| [deg]"),
                   ("rms_torque", "RMS |τ| [N m]"))


def _g(x, spec: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return format(float(x), spec)


def _findings(study) -> list[str]:
    """Plain sentences, each computed from the study (no number typed in)."""
    out = []
    unstable = [e for e in study.effects
                if any(not r["stable"] for r in study.rows if r["effect"] == e)]
    if unstable:
        which = {e: ", ".join(r["controller"] for r in study.rows
                              if r["effect"] == e and not r["stable"]) for e in unstable}
        out.append("The closed loop is unstable somewhere over the arm's range with: "
                   + "; ".join(f"{e} ({c})" for e, c in which.items()) + ".")
    else:
        out.append("No effect makes the closed loop unstable at any of the design's arm "
                   "angles.")
    diverged = [f"{r['effect']} ({r['controller']})" for r in study.rows
                if r["metrics"].get("diverged")]
    out.append(f"The {study.scenario} run diverged with: " + "; ".join(diverged) + "."
               if diverged else f"No {study.scenario} run diverged.")
    ideal = {r["controller"]: r for r in study.rows if r["effect"] == study.effects[0]}
    for p in study.points:
        worst = min((r for r in study.rows), key=lambda r: r["margins"][p]["phase_margin_deg"])
        base = ideal.get(worst["controller"])
        if base is not None:
            pm_worst = _g(worst["margins"][p]["phase_margin_deg"], ".1f")
            pm_base = _g(base["margins"][p]["phase_margin_deg"], ".1f")
            out.append(f"At `{p}` the smallest phase margin is {pm_worst}° "
                       f"({worst['effect']}, {worst['controller']}), against {pm_base}° "
                       f"for {study.effects[0]}.")
    found = [b for b in study.limits if b.factor]
    if found:
        lo, hi = min(b.factor for b in found), max(b.factor for b in found)
        out.append(f"The observer's bandwidth limit lies {_g(lo)}× to {_g(hi)}× above the "
                   f"design's own bandwidths ({len(found)} of {len(study.limits)} effects "
                   "set one within the search)." if lo >= 1.0 else
                   f"With at least one effect the design's own observer bandwidths are "
                   f"past the limit (factor {_g(lo)}).")
    if study.not_modelled:
        out.append("Not modelled in this study: " + ", ".join(study.not_modelled) + ".")
    return out


def realism_blocks(study) -> list:
    """The study's report blocks: findings, the effects table, the limits table, the plot.

    Parameters
    ----------
    study : RealismStudy
        :func:`~qarm_ctrl.realism.realism_study`'s result.

    Returns
    -------
    list
        :class:`~qarm_ctrl.report.document.Paragraph`, ``BulletList``, ``Table`` and
        ``FigureBlock`` blocks.
    """
    from qarm_ctrl.plots.realism import realism_plot
    from qarm_ctrl.realism import MAX_FACTOR
    from qarm_ctrl.report.document import Badge, BulletList, FigureBlock, Paragraph, Table

    length = (f"{_g(study.duration)} s of `{study.scenario}`" if study.duration
              else f"the `{study.scenario}` scenario")
    blocks = [Paragraph(
        f"Each implementation effect is added to the design `{study.design}` alone. "
        "For the baseline and the observer (DOB): the margins with the arm hanging, "
        "closed-loop stability at every arm angle of the design, and the metrics of "
        f"{length} flown by the compiled engine with the same design (one definition, "
        "two uses). For the DOB: the observer bandwidth factor at which the effect turns "
        "the loop unstable, confirmed by two nonlinear `torque-step` runs at 0.9× and "
        "1.1× (docs/realism.md, section 5)."),
        BulletList(tuple(_findings(study)))]
    head = ["effect", "controller", "stable over arm range"]
    for p in study.points:
        head += [f"PM {p} [deg]", f"DM {p} [ms]"]
    head += [label for _, label in _METRIC_COLUMNS]
    rows, classes = [], []
    for r in study.rows:
        cells = [r["effect"], r["controller"],
                 Badge("yes", "pass") if r["stable"] else Badge(
                     "NO at " + ", ".join(f"{a:g}°" for a in r["unstable_angles_deg"][:4])
                     + ("…" if len(r["unstable_angles_deg"]) > 4 else ""), "fail")]
        for p in study.points:
            m = r["margins"][p]
            cells += [_g(m["phase_margin_deg"], ".1f"), _g(1e3 * m["delay_margin_s"], ".3g")]
        if r["metrics"].get("diverged"):
            cells += ["diverged"] + ["-"] * (len(_METRIC_COLUMNS) - 1)
        else:
            cells += [_g(r["metrics"].get(k)) for k, _ in _METRIC_COLUMNS]
        rows.append(tuple(cells))
        classes.append("" if r["stable"] and not r["metrics"].get("diverged") else "fail")
    blocks.append(Table("Each effect alone: margins (arm hanging), stability, metrics",
                        tuple(head), tuple(rows), row_classes=tuple(classes),
                        table_id="tab-realism", size="wide"))
    if study.limits:
        lrows = []
        for b in study.limits:
            if b.factor is None:
                lim, conf = f"stable up to {MAX_FACTOR:g}×", "-"
            elif b.factor == 0.0:
                lim, conf = f"unstable down to 1/{MAX_FACTOR:g}×", "-"
            else:
                lim = f"{_g(b.factor)}× (g₂ = {_g(b.g_2, '.4g')} rad/s)"
                conf = {None: "not checked", True: Badge("confirmed", "pass"),
                        False: Badge("NOT confirmed", "fail")}[b.confirmed]
            lrows.append((b.effect, lim, "-" if b.arm_angle_deg is None
                          else f"{b.arm_angle_deg:g}", conf))
        blocks.append(Table("Observer bandwidth limit per effect (DOB)",
                            ("effect", "unstable from", "arm angle [deg]", "nonlinear check"),
                            tuple(lrows), table_id="tab-realism-limits"))
    blocks.append(FigureBlock(
        "Phase margin per effect and analysis point (arm hanging), and the observer "
        "bandwidth factor at which each effect turns the loop unstable.",
        realism_plot(study).figure, id="fig-realism"))
    return blocks


def realism_document(study, *, source: str = ""):
    """The study as a document of its own (``qarm-ctrl realism --out DIR``).

    Parameters
    ----------
    study : RealismStudy
    source : str
        Where it came from (the design file), in the footer.

    Returns
    -------
    qarm_ctrl.report.document.Document
    """
    from qarm_ctrl import __version__
    from qarm_ctrl.provenance import output_date
    from qarm_ctrl.report.document import Document, Section

    return Document(
        title=f"What realism does to the design {study.design!r}",
        description="Rotor lag, sampling and computation delay added to the ideal model "
                    "one at a time: margins, stability over the arm's range, nonlinear "
                    "metrics and the observer's bandwidth limit.",
        sections=[Section("realism", "Implementation effects, one at a time",
                          realism_blocks(study))],
        subject=study.design, date=output_date().date(), version=f"qarm_ctrl {__version__}",
        source=source or "qarm-ctrl realism")
