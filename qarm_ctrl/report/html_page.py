"""The HTML rendering: a :class:`~qarm_ctrl.report.document.Document` through Jinja2.

``templates/report.html.j2`` (autoescaping) lays out the same blocks the PDF typesets:
a sticky table of contents, an anchor per section, tables that scroll sideways on narrow
screens, figures as SVG, equations as MathML, print CSS.  The page is one self-contained
file: no scripts, no remote resources.  See docs/report.md, section '5. Rendering'.
"""

from __future__ import annotations

import base64
import math
from html import escape

from jinja2 import Environment, PackageLoader, select_autoescape
from markupsafe import Markup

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
    number_items,
    number_parts,
    section_numbers,
)

__all__ = ["render_html", "mathml"]


def _mi(name: str) -> str:
    if name in _GREEK:
        return f"<mi>{_GREEK[name]}</mi>"
    if len(name) == 1:
        return f"<mi>{escape(name)}</mi>"
    return f'<mi mathvariant="normal">{escape(name)}</mi>'


def _msub_text(sub: str) -> str:
    if sub in _GREEK or len(sub) == 1:
        return _mi(sub)
    return f"<mtext>{escape(sub)}</mtext>"


def _mml(node) -> str:
    if isinstance(node, Sym):
        base = _mi(node.name)
        return base if node.sub is None else f"<msub>{base}{_msub_text(node.sub)}</msub>"
    if isinstance(node, Num):
        if not math.isfinite(node.value):
            return ("" if node.value > 0 else "<mo>−</mo>") + "<mi>∞</mi>"
        negative, mant, e = number_parts(node.value, node.spec)
        sign = "<mo>−</mo>" if negative else ""
        if e is not None:
            ex = f"<mrow><mo>−</mo><mn>{-e}</mn></mrow>" if e < 0 else f"<mn>{e}</mn>"
            return f"{sign}<mn>{mant}</mn><mo>×</mo><msup><mn>10</mn>{ex}</msup>"
        return f"{sign}<mn>{mant}</mn>"
    if isinstance(node, Text):
        return f"<mtext>{escape(node.text)}</mtext>"
    if isinstance(node, Op):
        t = {"-": "−"}.get(node.text, node.text)
        fence = ' stretchy="false"' if t in "()" else ""   # G(s), not a tall bracket
        return f"<mo{fence}>{escape(t)}</mo>"
    if isinstance(node, Row):
        return "<mrow>" + "".join(_mml(i) for i in node.items) + "</mrow>"
    if isinstance(node, Frac):
        return f"<mfrac><mrow>{_mml(node.num)}</mrow><mrow>{_mml(node.den)}</mrow></mfrac>"
    if isinstance(node, Sup):
        b = node.base
        if isinstance(b, Sym) and b.sub is not None:
            return (f"<msubsup>{_mi(b.name)}{_msub_text(b.sub)}<mrow>{_mml(node.exp)}</mrow>"
                    "</msubsup>")
        return f"<msup><mrow>{_mml(b)}</mrow><mrow>{_mml(node.exp)}</mrow></msup>"
    if isinstance(node, Hat):
        if isinstance(node.base, Sym) and node.base.sub is not None:
            hat = f'<mover accent="true">{_mi(node.base.name)}<mo>^</mo></mover>'
            return f"<msub>{hat}{_msub_text(node.base.sub)}</msub>"
        return f'<mover accent="true"><mrow>{_mml(node.base)}</mrow><mo>^</mo></mover>'
    raise TypeError(f"not a math item: {node!r}")


def mathml(node, *, display: bool = True) -> Markup:
    """MathML of a math item (what a browser draws without scripts)."""
    mode = ' display="block"' if display else ""
    return Markup(f'<math{mode}><mrow>{_mml(node)}</mrow></math>')


def _env() -> Environment:
    env = Environment(loader=PackageLoader("qarm_ctrl.report", "templates"),
                      autoescape=select_autoescape(["html", "j2"]), trim_blocks=True,
                      lstrip_blocks=True, keep_trailing_newline=True)
    return env


def render_html(doc: Document) -> str:
    """The whole report as one self-contained HTML page."""
    refs = number_items(doc)
    numbers = section_numbers(doc)

    def spans(text: str) -> Markup:
        out = []
        for kind, t in inline_spans(text):
            if kind == "code":
                out.append(f"<code>{escape(t)}</code>")
            elif kind == "strong":
                out.append(f"<strong>{escape(t)}</strong>")
            elif kind == "ref":
                out.append(f'<a class="ref" href="#{escape(t)}">{escape(refs[t])}</a>')
            else:
                out.append(escape(t, quote=False))
        return Markup("".join(out))

    counts = {"table": 0, "figure": 0, "equation": 0}

    def item(b, anchor: str) -> dict:
        if isinstance(b, Heading):
            return {"kind": "heading", "b": b, "anchor": b.id or anchor}
        if isinstance(b, Paragraph):
            return {"kind": "paragraph", "b": b}
        if isinstance(b, BulletList):
            return {"kind": "list", "b": b}
        if isinstance(b, Table):
            counts["table"] += 1
            cells = [[{"text": str(c), "badge": c.status if isinstance(c, Badge) else None}
                      for c in r] for r in b.rows]
            return {"kind": "table", "b": b, "n": counts["table"], "cells": cells}
        if isinstance(b, Equation):
            counts["equation"] += 1
            return {"kind": "equation", "b": b, "n": counts["equation"],
                    "mathml": mathml(b.math)}
        if isinstance(b, Preformatted):
            return {"kind": "pre", "b": b}
        if isinstance(b, FigureBlock):
            counts["figure"] += 1
            w, h = b.size_pt()
            return {"kind": "figure", "b": b, "n": counts["figure"],
                    "src": "data:image/svg+xml;base64,"
                           + base64.b64encode(b.svg).decode("ascii"),
                    "width": round(w * 4 / 3), "height": round(h * 4 / 3)}
        raise TypeError(f"unknown block {type(b).__name__}")

    sections = []
    for s in doc.sections:
        items = [item(b, f"{s.key}-{k}") for k, b in enumerate(s.blocks)]
        sections.append({"key": s.key, "title": s.title, "number": numbers[s.key],
                         "appendix": s.appendix, "blocks": items,
                         "subs": [i for i in items
                                  if i["kind"] == "heading" and i["b"].level == 2]})
    template = _env().get_template("report.html.j2")
    return template.render(doc=doc, sections=sections, spans=spans,
                           css=_env().loader.get_source(_env(), "report.css")[0])
