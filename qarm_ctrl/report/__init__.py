"""Design reports: a document of blocks, typeset as a PDF (typst) and an HTML page (Jinja2).

The common path::

    from qarm_ctrl.report import build_report
    out = build_report()                    # the paper-reproduction report
    print(out.html, out.pdf, f"{out.elapsed:.1f} s")

A report is described by a small TOML file (:class:`ReportDefinition`; the shipped ones
are in the repository's ``reports/`` folder); with no definition the embedded
paper-reproduction report is rendered.  The content is data: a :class:`Document` of
:class:`Section` objects holding blocks (:class:`Paragraph`, :class:`Table`,
:class:`Equation`, :class:`FigureBlock`, ...), which :func:`render_document` renders;
other reports (a campaign's, say) can be built from the same blocks.  See docs/report.md.
"""

from qarm_ctrl._lazy import attach

__getattr__, __dir__, __all__ = attach("qarm_ctrl.report", {
    "build_report": "build", "ReportOutput": "build", "SECTIONS": "build",
    "DEFAULT_OUT_DIR": "build", "stderr_progress": "build", "report_document": "build",
    "ReportDefinition": "definition", "PAPER_REPRODUCTION_TOML": "definition",
    "Document": "document", "Section": "document", "Heading": "document",
    "Paragraph": "document", "BulletList": "document", "Table": "document",
    "Badge": "document", "Equation": "document", "FigureBlock": "document",
    "Preformatted": "document", "render_document": "document",
})
