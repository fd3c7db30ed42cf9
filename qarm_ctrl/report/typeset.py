"""The PDF rendering: a :class:`~qarm_ctrl.report.document.Document` typeset by typst.

The blocks become one JSON file (:func:`typst_content`), the figures SVG files, and the
template ``templates/report.typ`` lays them out; :func:`render_pdf` compiles it with the
``typst`` package.  Only fonts that ship with the packages are used (typst's own and
matplotlib's DejaVu family; system fonts are ignored), and the date comes from the
document, so the same document gives the same bytes.  See docs/report.md, section '5.
Rendering'.
"""

from __future__ import annotations

import json
import math
import re
import tempfile
from importlib import resources
from pathlib import Path

import matplotlib

from qarm_ctrl.report.document import (
    _GREEK,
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
    Preformatted,
    Row,
    Sup,
    Sym,
    Table,
    Text,
    inline_spans,
    number_parts,
)

__all__ = ["render_pdf", "render_png", "typst_content", "typst_math", "font_paths",
           "page_count", "TEXT_WIDTH_PT"]

#: Width of the text block of the template's A4 page [pt] (21 cm less 2 x 2 cm).
TEXT_WIDTH_PT = (210.0 - 40.0) / 25.4 * 72.0


def font_paths() -> list[str]:
    """The font folders typst may use besides its own: matplotlib's (DejaVu, STIX)."""
    return [str(Path(matplotlib.get_data_path()) / "fonts" / "ttf")]


# -- math ---------------------------------------------------------------------------
def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _sub(text: str) -> str:
    if text in _GREEK:
        return text
    if len(text) == 1 and text.isalnum():
        return text
    return "(" + _quote(text) + ")"


def typst_math(node) -> str:
    """typst math markup of a math item.

    Examples
    --------
    >>> typst_math(Row(Sym("G", "n"), Op("="), Frac(Num(1), Row(Sym("J", "n"),
    ...            Sup(Sym("s"), Num(2))))))
    'G_n = (1)/(J_n s^(2))'
    """
    if isinstance(node, Sym):
        name = node.name if (node.name in _GREEK or len(node.name) == 1) else _quote(node.name)
        return name + ("" if node.sub is None else "_" + _sub(node.sub))
    if isinstance(node, Num):
        if not math.isfinite(node.value):
            return "infinity" if node.value > 0 else "-infinity"
        negative, mant, exp = number_parts(node.value, node.spec)
        return ("-" if negative else "") + (mant if exp is None else f"{mant} times 10^({exp})")
    if isinstance(node, Text):
        return _quote(node.text)
    if isinstance(node, Op):
        return {"(": "(", ")": ")", ",": ",", "=": "=", "+": "+", "-": "-"}.get(
            node.text, _quote(node.text))
    if isinstance(node, Row):
        return " ".join(typst_math(i) for i in node.items)
    if isinstance(node, Frac):
        return f"({typst_math(node.num)})/({typst_math(node.den)})"
    if isinstance(node, Sup):
        return f"{typst_math(node.base)}^({typst_math(node.exp)})"
    if isinstance(node, Hat):
        if isinstance(node.base, Sym) and node.base.sub is not None:
            return f"hat({typst_math(Sym(node.base.name))})_{_sub(node.base.sub)}"
        return f"hat({typst_math(node.base)})"
    raise TypeError(f"not a math item: {node!r}")


# -- content ------------------------------------------------------------------------
def _widths(t: Table) -> list:
    """Column widths: ``"auto"`` (the natural width) for numbers and for words that cannot
    break; a share of the rest (a weight, typst's ``fr``) for text that can wrap."""
    out = []
    for j, h in enumerate(t.header):
        cells = t.column(j)
        avg = sum(len(c) for c in cells) / max(len(cells), 1)
        longest = max([len(c) for c in cells] + [len(str(h))])
        wraps = t.align[j] == "left" and longest > 16 and any(" " in c for c in cells)
        out.append(round(max(avg, 8.0), 1) if wraps else "auto")
    return out


def _cell(c) -> dict:
    if isinstance(c, Badge):
        return {"t": c.text, "badge": c.status}
    return {"t": str(c)}


def _block(b, figures: dict) -> dict:
    if isinstance(b, Heading):
        return {"kind": "heading", "spans": inline_spans(b.text), "level": b.level,
                "id": b.id}
    if isinstance(b, Paragraph):
        return {"kind": "paragraph", "spans": inline_spans(b.text)}
    if isinstance(b, BulletList):
        return {"kind": "list", "items": [inline_spans(i) for i in b.items]}
    if isinstance(b, Table):
        return {"kind": "table", "caption": b.caption, "header": [str(h) for h in b.header],
                "rows": [[_cell(c) for c in r] for r in b.rows],
                "classes": list(b.row_classes), "align": list(b.align),
                "widths": _widths(b), "size": b.size, "id": b.table_id}
    if isinstance(b, Equation):
        return {"kind": "equation", "math": typst_math(b.math), "id": b.id}
    if isinstance(b, Preformatted):
        return {"kind": "pre", "text": b.text}
    if isinstance(b, FigureBlock):
        name = f"figure-{len(figures) + 1}.svg"
        figures[name] = b.svg
        w, h = b.size_pt()
        scale = min(0.9, TEXT_WIDTH_PT / w, 440.0 / h)
        return {"kind": "figure", "file": name, "caption": b.caption, "id": b.id,
                "width": round(w * scale, 2)}
    raise TypeError(f"unknown block {type(b).__name__}")


def typst_content(doc: Document) -> tuple[dict, dict[str, bytes]]:
    """The JSON the template reads, and the figure files ``{name: svg bytes}``."""
    figures: dict[str, bytes] = {}
    sections = [{"key": s.key, "title": s.title, "appendix": s.appendix,
                 "blocks": [_block(b, figures) for b in s.blocks]} for s in doc.sections]
    meta = {"title": doc.title, "description": inline_spans(doc.description),
            "subject": doc.subject, "date": [doc.date.year, doc.date.month, doc.date.day],
            "date_text": doc.date.isoformat(), "version": doc.version, "source": doc.source,
            "colophon": doc.colophon}
    return {"meta": meta, "sections": sections}, figures


def _compile(doc: Document, fmt: str, ppi: float | None = None):
    import typst

    content, figures = typst_content(doc)
    template = resources.files("qarm_ctrl.report").joinpath("templates", "report.typ")
    with tempfile.TemporaryDirectory(prefix="qarm-typst-") as tmp:
        root = Path(tmp)
        (root / "report.typ").write_text(template.read_text(encoding="utf-8"),
                                         encoding="utf-8")
        (root / "content.json").write_text(json.dumps(content, ensure_ascii=False),
                                           encoding="utf-8")
        for name, data in figures.items():
            (root / name).write_bytes(data)
        kwargs = {"format": fmt, "ppi": ppi} if fmt == "png" else {}
        try:
            return typst.compile(str(root / "report.typ"), root=str(root),
                                 font_paths=font_paths(), ignore_system_fonts=True, **kwargs)
        except RuntimeError as exc:  # typst reports layout/markup errors this way
            raise ValueError(f"typst could not typeset the report: {exc}") from None


def render_pdf(doc: Document) -> bytes:
    """The PDF of ``doc`` (bytes): deterministic for a given document."""
    return _compile(doc, "pdf")


def render_png(doc: Document, page: int = 1, ppi: float = 110.0) -> bytes:
    """One page of ``doc`` as PNG (what the README shows), 1-based ``page``."""
    pages = _compile(doc, "png", ppi)
    pages = pages if isinstance(pages, list) else [pages]
    if not 1 <= page <= len(pages):
        raise ValueError(f"page = {page}: the report has pages 1 to {len(pages)}")
    return pages[page - 1]


def page_count(pdf: bytes) -> int:
    """Pages of a PDF typst wrote (its page tree's ``/Count``)."""
    counts = [int(n) for n in re.findall(rb"/Type\s*/Pages\b[^>]*?/Count\s+(\d+)", pdf)]
    counts += [int(n) for n in re.findall(rb"/Count\s+(\d+)[^>]*?/Type\s*/Pages\b", pdf)]
    if counts:
        return max(counts)
    return len(re.findall(rb"/Type\s*/Page\b", pdf))
