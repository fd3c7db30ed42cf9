"""A report as data: a :class:`Document` of :class:`Section` objects holding blocks.

The blocks (:class:`Heading`, :class:`Paragraph`, :class:`BulletList`, :class:`Table`
with :class:`Badge` cells, :class:`Equation` built from the small math vocabulary
:class:`Sym`, :class:`Num`, :class:`Frac`, ..., :class:`FigureBlock`,
:class:`Preformatted`) say what the report holds, not how it looks: the typst template
(:mod:`qarm_ctrl.report.typeset`) and the Jinja2 templates (:mod:`qarm_ctrl.report.html_page`)
draw the same blocks, so the PDF and the HTML cannot drift apart.  Anyone can build a
:class:`Document` (a campaign report, say) and render it with :func:`render_document`.
See docs/report.md, section '4. The document model'.
"""

from __future__ import annotations

import datetime as _dt
import io
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
from matplotlib.figure import Figure

__all__ = [
    "Document", "Section", "Heading", "Paragraph", "BulletList", "Table", "Badge",
    "Equation", "FigureBlock", "Preformatted", "Sym", "Num", "Frac", "Row", "Op", "Sup",
    "Hat", "Text", "draw_svg", "load_figure", "inline_spans", "number_parts", "section_numbers",
    "check_references", "markdown_blocks", "number_items", "FIGURE_RC",
    "render_document",
]

#: Matplotlib settings of the report's figures: the document's typeface (DejaVu Sans,
#: also the PDF's body font), text drawn as paths (no font needed to show a figure,
#: identical in every viewer), no timestamps, fixed SVG ids.
FIGURE_RC = {
    "font.family": "DejaVu Sans",
    "mathtext.fontset": "dejavusans",
    "font.size": 9,
    "svg.fonttype": "path",
    "svg.hashsalt": "qarm_ctrl-report",
    "pdf.fonttype": 42,
    "figure.dpi": 100,
    "savefig.dpi": 150,
}

#: What a :class:`Badge` (or a table row's class) can say.
STATUSES = ("pass", "fail", "skip", "info")


# -- inline text --------------------------------------------------------------------
_INLINE = re.compile(r"`([^`]+)`|\*\*([^*]+)\*\*|@\[([A-Za-z0-9_:.-]+)\]")


def inline_spans(text: str) -> tuple[tuple[str, str], ...]:
    """Split inline markup into ``(kind, text)`` spans.

    ``kind`` is ``"text"``, ``"code"`` (written ```x```), ``"strong"`` (``**x**``) or
    ``"ref"`` (``@[id]``: a cross-reference to the table, figure or equation with that
    id, or to section ``key`` as ``@[sec-key]``, shown as e.g. "Table 3").

    Examples
    --------
    >>> inline_spans("see @[margins], the `allmargin` **worst** case")
    (('text', 'see '), ('ref', 'margins'), ('text', ', the '), ('code', 'allmargin'), \
('text', ' '), ('strong', 'worst'), ('text', ' case'))
    """
    spans: list[tuple[str, str]] = []
    pos = 0
    for m in _INLINE.finditer(text):
        if m.start() > pos:
            spans.append(("text", text[pos:m.start()]))
        code, strong, ref = m.groups()
        spans.append(("code", code) if code is not None else
                     ("strong", strong) if strong is not None else ("ref", ref))
        pos = m.end()
    if pos < len(text):
        spans.append(("text", text[pos:]))
    return tuple(spans)


# -- math ---------------------------------------------------------------------------
_GREEK = {"alpha": "α", "beta": "β", "gamma": "γ", "delta": "δ", "eta": "η", "theta": "θ",
          "lambda": "λ", "mu": "μ", "phi": "φ", "psi": "ψ", "omega": "ω", "tau": "τ",
          "Delta": "Δ", "Omega": "Ω"}


@dataclass(frozen=True)
class Sym:
    """A symbol, italic if one letter (or Greek, ``"tau"``), with an optional subscript."""

    name: str
    sub: str | None = None


@dataclass(frozen=True)
class Num:
    """A number, shown as :func:`format` ``spec`` gives it (``1e-05`` as 1×10⁻⁵)."""

    value: float
    spec: str = ".6g"


def number_parts(value: float, spec: str = ".6g") -> tuple[bool, str, int | None]:
    """``(negative, mantissa, exponent or None)`` of ``format(value, spec)``: how both
    renderings typeset a :class:`Num` (``-1.5e-05`` is ``(True, "1.5", -5)``).

    >>> number_parts(-1.5e-05), number_parts(2.0)
    ((True, '1.5', -5), (False, '2', None))
    """
    text = format(float(value), spec)
    negative = text.startswith("-")
    text = text.lstrip("-")
    if "e" in text:
        mant, exp = text.split("e")
        return negative, mant, int(exp)
    return negative, text, None


@dataclass(frozen=True)
class Text:
    """Upright words inside an equation."""

    text: str


@dataclass(frozen=True)
class Op:
    """An operator or delimiter: ``=``, ``+``, ``-``, ``(``, ``)``, ``,``."""

    text: str


@dataclass(frozen=True)
class Row:
    """A sequence of math items."""

    items: tuple

    def __init__(self, *items):
        object.__setattr__(self, "items", tuple(items))


@dataclass(frozen=True)
class Frac:
    """A fraction."""

    num: Any
    den: Any


@dataclass(frozen=True)
class Sup:
    """``base`` raised to ``exp``."""

    base: Any
    exp: Any


@dataclass(frozen=True)
class Hat:
    """An estimate: ``base`` with a hat."""

    base: Any


# -- blocks -------------------------------------------------------------------------
@dataclass(frozen=True)
class Heading:
    """A sub-heading inside a section (``level`` 2 or 3; sections are level 1)."""

    text: str
    level: int = 2
    id: str = ""


@dataclass(frozen=True)
class Paragraph:
    """Prose with inline markup (:func:`inline_spans`)."""

    text: str


@dataclass(frozen=True)
class BulletList:
    """An unordered list; each item is inline markup."""

    items: tuple


@dataclass(frozen=True)
class Badge:
    """A verdict shown at a glance: ``text`` in the colour of ``status``
    (``"pass"``, ``"fail"``, ``"skip"`` or ``"info"``)."""

    text: str
    status: str = "info"

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"Badge status = {self.status!r}: must be one of "
                             + ", ".join(STATUSES))

    def __str__(self) -> str:
        return self.text


@dataclass(frozen=True)
class Table:
    """A captioned table.

    Parameters
    ----------
    caption : str
        Shown above the table ("Table n: caption").
    header : tuple of str
        Column headings (repeated on every page the table spans, in the PDF).
    rows : tuple of tuples
        Cells: ``str`` or :class:`Badge`.
    row_classes : tuple of str, optional
        One of :data:`STATUSES` (or ``""``) per row: failing rows are tinted.
    cell_classes : tuple of str, optional
        A name per column for the HTML (``<td class="pm_deg">``), so a reader (or a test)
        can find a value by column.
    table_id : str, optional
        Anchor and cross-reference target (``@[table_id]``).
    align : tuple of str, optional
        ``"left"`` or ``"right"`` per column; by default text columns are left-aligned
        and columns of numbers right-aligned.
    size : str
        ``"normal"``, ``"small"`` (a smaller font) or ``"wide"`` (a smaller font, and
        landscape pages of its own in the PDF).
    """

    caption: str
    header: tuple
    rows: tuple
    row_classes: tuple = ()
    cell_classes: tuple = ()
    table_id: str = ""
    align: tuple = ()
    size: str = "normal"

    def __post_init__(self) -> None:
        n = len(self.header)
        for i, r in enumerate(self.rows):
            if len(r) != n:
                raise ValueError(f"Table {self.caption!r}: row {i} has {len(r)} cells, "
                                 f"the header {n}")
        if self.size not in ("normal", "small", "wide"):
            raise ValueError(f"Table size = {self.size!r}: must be 'normal', 'small' or "
                             "'wide'")
        if self.row_classes and len(self.row_classes) != len(self.rows):
            raise ValueError(f"Table {self.caption!r}: row_classes needs one entry per row")
        if not self.align:
            object.__setattr__(self, "align", tuple(
                "right" if _numeric_column([r[j] for r in self.rows]) else "left"
                for j in range(n)))

    def column(self, j: int) -> list[str]:
        """The text of column ``j``."""
        return [str(r[j]) for r in self.rows]


_NUMBER = re.compile(r"^[-+−]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?$|^[-+]?inf$|^-$")


def _numeric_column(cells: Sequence) -> bool:
    texts = [str(c).strip() for c in cells]
    return bool(texts) and all(_NUMBER.match(t) for t in texts) and any(
        t not in ("-",) for t in texts)


@dataclass(frozen=True)
class Equation:
    """A displayed (numbered) equation, built from :class:`Sym`, :class:`Frac`, ...;
    ``id`` makes it a cross-reference target."""

    math: Any
    id: str = ""


@dataclass(frozen=True)
class Preformatted:
    """Monospaced text (a text table a function prints, for example)."""

    text: str


def load_figure(data: bytes) -> Figure:
    """Unpickle a figure and repair its transforms' links to their parents.

    Matplotlib keeps, in every transform, its parents (the transforms computed from it,
    invalidated when it changes) in a dict keyed by ``id(parent)``.  Unpickling restores
    those keys as they were in the process that pickled the figure, so they no longer
    match the new objects' ids.  When a transform created later (at every draw) happens
    to get one of those old ids, it overwrites the entry of a live parent, which then
    misses its invalidations and draws from a stale cache: in a report's figure worker
    (forked, so old ids are free there), a marker of the sensitivity figure in one build
    of three was clipped to the axes box of an earlier layout pass (a second
    ``clipPath`` 0.12 pt off: a different SVG, HTML and PDF).
    Here every unpickled transform's parents are keyed again by their present ids (the
    invariant matplotlib's ``set_children`` keeps), so no later id can collide.

    Parameters
    ----------
    data : bytes
        ``pickle.dumps`` of a :class:`matplotlib.figure.Figure`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import gc
    import pickle
    import weakref

    from matplotlib.transforms import TransformNode

    figure = pickle.loads(data)
    for node in gc.get_objects():
        if not isinstance(node, TransformNode):
            continue
        old = node._parents
        if all(r() is not None and k == id(r()) for k, r in old.items()):
            continue
        parents: dict = {}
        for ref in old.values():
            p = ref()
            if p is not None:
                key = id(p)
                parents[key] = weakref.ref(p, lambda _, pop=parents.pop, k=key: pop(k, None))
        node._parents = parents
    return figure


def draw_svg(figure: Figure | bytes) -> bytes:
    """A figure (or a pickled one) as SVG with :data:`FIGURE_RC`: a tight box, so that
    legends and titles placed outside the axes are kept whole."""
    if isinstance(figure, bytes):
        figure = load_figure(figure)
    buf = io.BytesIO()
    with matplotlib.rc_context(FIGURE_RC):
        figure.savefig(buf, format="svg", metadata={"Date": None}, bbox_inches="tight",
                       pad_inches=0.04)
    return buf.getvalue()


@dataclass(eq=False)
class FigureBlock:
    """A matplotlib figure and its caption, drawn once as SVG for both renderings.

    ``raster`` marks a figure that really is an image (a dense map): the PDF test allows
    an image inside it.  :meth:`submit` draws it in another process (the report does
    while it computes the next sections); :attr:`svg` waits for that drawing, or draws
    it here.
    """

    caption: str
    figure: Figure | None
    id: str = ""
    raster: bool = False
    _svg: bytes = b""
    _future: Any = None

    def submit(self, executor) -> None:
        """Draw the SVG on ``executor`` (a :class:`concurrent.futures.Executor` of
        processes); the figure is pickled and released here."""
        import pickle

        if self._svg or self._future is not None or self.figure is None:
            return
        try:
            data = pickle.dumps(self.figure)
        except (pickle.PicklingError, AttributeError, TypeError):
            return  # not picklable (a lambda formatter, say): drawn here, on first use
        self._future = executor.submit(draw_svg, data)
        self.release()

    @property
    def svg(self) -> bytes:
        """The figure as SVG (drawn on first use, then kept; the figure is released)."""
        if not self._svg:
            if self._future is not None:
                self._svg = self._future.result()
                self._future = None
            elif self.figure is None:
                raise ValueError(f"figure {self.caption!r}: no figure to draw")
            else:
                self._svg = draw_svg(self.figure)
                self.release()
        return self._svg

    def release(self) -> None:
        """Close the matplotlib figure (its SVG, once drawn, is kept)."""
        if self.figure is not None:
            import matplotlib.pyplot as plt

            self.figure.clear()
            plt.close(self.figure)
            self.figure = None

    def size_pt(self) -> tuple[float, float]:
        """Width and height [pt] of the SVG."""
        m = re.search(rb'width="([\d.]+)pt" height="([\d.]+)pt"', self.svg[:2000])
        return (float(m.group(1)), float(m.group(2))) if m else (504.0, 360.0)


@dataclass
class Section:
    """A numbered section (lettered in the appendix)."""

    key: str
    title: str
    blocks: list = field(default_factory=list)
    appendix: bool = False


@dataclass
class Document:
    """A whole report: title, one-paragraph description, sections, and what goes in the
    footer.

    Attributes
    ----------
    title, description : str
        ``description`` is inline markup.
    sections : list of Section
        In order; appendix sections (``appendix=True``) after the others.
    subject : str
        What the report is about (the design's name), in the footer of every page.
    date : datetime.date
        The report's date (``SOURCE_DATE_EPOCH`` when set, see
        :func:`qarm_ctrl.provenance.output_date`), in the footer.
    version : str
        What generated it (``qarm_ctrl 0.1.0``), in the footer.
    source : str
        Where its values came from (design file, report definition), in the footer.
    colophon : str
        A closing line (package versions).
    """

    title: str
    description: str = ""
    sections: list = field(default_factory=list)
    subject: str = ""
    date: _dt.date = _dt.date(1970, 1, 1)
    version: str = ""
    source: str = ""
    colophon: str = ""

    def blocks(self) -> Iterable[tuple[Section, Any]]:
        """Every ``(section, block)`` in order."""
        for s in self.sections:
            for b in s.blocks:
                yield s, b

    def figures(self) -> list[FigureBlock]:
        """The figure blocks, in order."""
        return [b for _, b in self.blocks() if isinstance(b, FigureBlock)]


def section_numbers(doc: Document) -> dict[str, str]:
    """``{section key: "3"}`` (``"A"``, ``"B"`` in the appendix), as both renderings
    number them."""
    out, n, a = {}, 0, 0
    for s in doc.sections:
        if s.appendix:
            out[s.key] = chr(ord("A") + a)
            a += 1
        else:
            n += 1
            out[s.key] = str(n)
    return out


def number_items(doc: Document) -> dict[str, str]:
    """``{id: "Table 3"}`` for every table, figure, equation and section with an id, in
    the order the typst template numbers them (one counter per kind)."""
    refs = {f"sec-{k}": f"Section {v}" if v.isdigit() else f"Appendix {v}"
            for k, v in section_numbers(doc).items()}
    counts = {"Table": 0, "Figure": 0, "Equation": 0}
    for _, b in doc.blocks():
        kind = ("Table" if isinstance(b, Table) else "Figure" if isinstance(b, FigureBlock)
                else "Equation" if isinstance(b, Equation) else None)
        if kind is None:
            continue
        counts[kind] += 1
        ident = b.table_id if kind == "Table" else b.id
        if ident:
            if ident in refs:
                raise ValueError(f"id {ident!r} is used twice in the document")
            refs[ident] = f"{kind} {counts[kind]}"
    return refs


def check_references(doc: Document) -> None:
    """Raise :class:`ValueError` naming any ``@[id]`` that points nowhere."""
    refs = number_items(doc)
    texts = [doc.description]
    for _, b in doc.blocks():
        if isinstance(b, Paragraph):
            texts.append(b.text)
        elif isinstance(b, BulletList):
            texts.extend(b.items)
    for t in texts:
        for kind, ident in inline_spans(t):
            if kind == "ref" and ident not in refs:
                raise ValueError(f"cross-reference @[{ident}] names no table, figure, "
                                 f"equation or section; known ids: {', '.join(sorted(refs))}")


# -- Markdown (the assumptions) -----------------------------------------------------
def markdown_blocks(text: str, *, level: int = 2) -> list:
    """Blocks of a small Markdown subset: ``#`` headings (the first level maps to
    ``level``), paragraphs and ``- `` lists, with inline ``code`` and **bold**.

    Examples
    --------
    >>> markdown_blocks("# A\\n\\nSome `x`.\\n\\n- one\\n- two")
    [Heading(text='A', level=2, id=''), Paragraph(text='Some `x`.'), \
BulletList(items=('one', 'two'))]
    """
    out: list = []
    for block in re.split(r"\n\s*\n", text.strip()):
        lines = block.strip("\n").split("\n")
        head = re.match(r"^(#{1,6})\s+(.*)$", lines[0])
        if head and len(lines) == 1:
            out.append(Heading(head.group(2), min(len(head.group(1)) - 1 + level, 3)))
        elif all(ln.lstrip().startswith("- ") or ln.startswith("  ") for ln in lines) \
                and lines[0].lstrip().startswith("- "):
            items: list[str] = []
            for ln in lines:
                if ln.lstrip().startswith("- "):
                    items.append(ln.lstrip()[2:].strip())
                else:
                    items[-1] += " " + ln.strip()
            out.append(BulletList(tuple(items)))
        else:
            out.append(Paragraph(" ".join(ln.strip() for ln in lines)))
    return out


# -- rendering ----------------------------------------------------------------------
def render_document(doc: Document, *, html: str | Path | None = None,
                    pdf: str | Path | None = None) -> int:
    """Render ``doc`` to an HTML file and/or a PDF file.

    Parameters
    ----------
    doc : Document
        The report.
    html, pdf : path, optional
        Where to write each rendering (not written when ``None``).

    Returns
    -------
    int
        Pages of the PDF (0 if no PDF was asked for).
    """
    check_references(doc)
    pages = 0
    if pdf is not None:
        from qarm_ctrl.report import typeset

        data = typeset.render_pdf(doc)
        Path(pdf).write_bytes(data)
        pages = typeset.page_count(data)
    if html is not None:
        from qarm_ctrl.report import html_page

        Path(html).write_text(html_page.render_html(doc), encoding="utf-8")
    return pages


def write_document(doc: Document, out: str | Path, stem: str) -> tuple[Path, Path, int]:
    """Render ``doc`` as ``out/STEM.html`` and ``out/STEM.pdf`` (``out`` created), each
    written to a temporary name and renamed, so a failed build leaves no half-written
    file and an earlier good one in place.

    Parameters
    ----------
    doc : Document
    out : str or Path
        The folder.
    stem : str
        The files' name without suffix.

    Returns
    -------
    html, pdf : Path
    pages : int
    """
    import os

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    html, pdf = out / f"{stem}.html", out / f"{stem}.pdf"
    tmp_html, tmp_pdf = out / f".{stem}.html.tmp", out / f".{stem}.pdf.tmp"
    try:
        pages = render_document(doc, html=tmp_html, pdf=tmp_pdf)
        os.replace(tmp_html, html)
        os.replace(tmp_pdf, pdf)
    finally:
        tmp_html.unlink(missing_ok=True)
        tmp_pdf.unlink(missing_ok=True)
    return html, pdf, pages
