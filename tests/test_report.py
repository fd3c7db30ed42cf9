"""The design report as a reader meets it: the PDF's glyphs, drawings, images and fonts, the
HTML in a real browser, determinism, atomicity, the definition.

Independent references: the PDF is read with pdfminer.six (glyph positions, fonts, images;
not with typst, which wrote it); the HTML is parsed with the standard library's
``html.parser`` and rendered by headless Chromium; the margin row is checked against
``allmargin``; the shipped TOML and the assumptions against their repository files.
"""

from __future__ import annotations

import io
import math
import os
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

from qarm_ctrl.analysis import allmargin
from qarm_ctrl.controller import loop_transfer
from qarm_ctrl.report import PAPER_REPRODUCTION_TOML, SECTIONS, ReportDefinition, build_report
from qarm_ctrl.report import build as report_build
from qarm_ctrl.report.assumptions import ASSUMPTIONS_MARKDOWN
from qarm_ctrl.report.definition import OPTIONAL_SECTIONS

REPO = Path(__file__).resolve().parents[1]

#: A quick definition (short runs, small grid, no reruns) for the tests that build twice.
QUICK = """
title = "quick report"
[robustness]
ratios = 9
bandwidths = 9
[margins]
gains = ["paper-hover"]
controllers = ["baseline", "dob"]
q1_deg = [-90.0]
[[scenarios]]
name = "torque-step"
controllers = ["baseline", "dob"]
duration = 3.0
[table5]
include = false
[output]
html = "quick.html"
pdf = "quick.pdf"
json = "quick.json"
"""


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.attrs: list[tuple[str, dict]] = []

    def handle_starttag(self, tag, attrs):
        self.attrs.append((tag, dict(attrs)))


def _tags(text: str) -> list[tuple[str, dict]]:
    p = _Tags()
    p.feed(text)
    return p.attrs


@pytest.fixture(scope="module")
def default_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    steps = []
    old = os.environ.get("SOURCE_DATE_EPOCH")
    os.environ["SOURCE_DATE_EPOCH"] = "1767225600"          # a fixed date: 2026-01-01
    try:
        result = build_report(out_dir=out,
                              progress=lambda i, n, label: steps.append((i, n, label)))
    finally:
        if old is None:
            del os.environ["SOURCE_DATE_EPOCH"]
        else:
            os.environ["SOURCE_DATE_EPOCH"] = old
    return result, steps


# -- the definition ---------------------------------------------------------------------
def test_shipped_definition_is_the_embedded_default():
    path = REPO / "reports" / "paper-reproduction.toml"
    assert path.read_text(encoding="utf-8") == PAPER_REPRODUCTION_TOML
    assert ReportDefinition.from_toml(path) == ReportDefinition.default()


def test_assumptions_match_the_doc():
    doc = REPO / "docs" / "assumptions.md"
    assert ASSUMPTIONS_MARKDOWN == doc.read_text(encoding="utf-8"), (
        "qarm_ctrl/report/assumptions.py is out of date: paste docs/assumptions.md into it")


def test_unknown_key_names_it_and_lists_the_allowed_ones():
    with pytest.raises(ValueError) as exc:
        ReportDefinition.from_toml_string("[requirements]\npm = 45\n", source="r.toml")
    msg = str(exc.value)
    assert msg.count("\n") == 0
    assert "r.toml" in msg and "'requirements.pm'" in msg
    for key in ("phase_margin_deg", "gain_margin_db", "max_sensitivity", "delay_margin_s"):
        assert key in msg
    with pytest.raises(ValueError, match="unknown key 'colour'; allowed top-level keys"):
        ReportDefinition.from_toml_string("colour = 1\n")


@pytest.mark.parametrize("text, field", [
    ("[requirements]\nphase_margin_deg = 200", "requirements.phase_margin_deg"),
    ("[requirements]\nmax_sensitivity = 0.5", "requirements.max_sensitivity"),
    ("[requirements]\ndelay_margin_s = 'x'", "requirements.delay_margin_s"),
    ("[margins]\ncontrollers = ['pid']", "margins.controllers"),
    ("[margins]\nq1_deg = []", "margins.q1_deg"),
    ("[robustness]\nratios = 1", "robustness.ratios"),
    ("[[scenarios]]\nname = 'moon-landing'", "scenarios.name"),
    ("[[scenarios]]\nduration = -1.0", "scenarios.duration"),
    ("[output]\nhtml = '../evil.html'", "output.html"),
    ("[table5]\ninclude = 'yes'", "table5.include"),
])
def test_bad_value_names_the_field(text, field):
    with pytest.raises(ValueError, match=re.escape(field)):
        ReportDefinition.from_toml_string(text)


def test_absent_keys_keep_the_defaults():
    d = ReportDefinition.from_toml_string("[requirements]\nphase_margin_deg = 50\n")
    base = ReportDefinition.default()
    assert d.requirements.phase_margin_deg == 50.0
    assert d.requirements.gain_margin_db == base.requirements.gain_margin_db
    assert d.scenarios == base.scenarios and d.margins == base.margins


def test_report_figures_are_the_plots_packages():
    """One definition, two uses: the report's figure of a loop is the plot function's,
    drawing the response object of that loop (no fallback drawing of its own)."""
    import numpy as np

    import qarm_ctrl as qc
    from qarm_ctrl.analysis import allmargin, bode_response, nyquist_response
    from qarm_ctrl.report import figures

    assert not hasattr(figures, "plots_module")
    L = qc.loop_transfer("tau_y", controller="dob")
    m = allmargin(L)
    fig = figures.bode(L, m, "t")
    (mag,) = [ln for ln in fig.axes[0].lines if ln.get_gid() == "L-magnitude"]
    want = bode_response(L, margins=m)
    np.testing.assert_array_equal(mag.get_xdata(), want.omega)
    np.testing.assert_array_equal(mag.get_ydata(), want.magnitude_db)
    assert fig.axes[0].get_title() == "t"
    fig.clear()
    fig = figures.nyquist(L, m, "t")
    r = nyquist_response(L, margins=m)
    assert fig.axes[0].get_title() == f"t\nN = {r.N}, P = {r.P}, Z = N + P = {r.Z}"
    fig.clear()
    fig = figures.nichols(L, m, "t")
    assert any(ln.get_gid() == "nichols" for ln in fig.axes[0].lines)
    fig.clear()


# -- the default report -----------------------------------------------------------------
@pytest.mark.slow
def test_default_report_files_and_progress(default_report):
    out, steps = default_report
    assert out.html.is_file() and out.pdf.is_file() and out.json.is_file()
    assert out.html.name == "paper-reproduction.html"
    assert [s[0] for s in steps] == list(range(1, len(steps) + 1))
    assert steps[-1][2] == "render" and all(s[1] == len(steps) for s in steps)
    # The summary reads the others: computed last.
    assert [s[2] for s in steps[:-1]] == [k for k, _ in SECTIONS if k != "summary"
                                          and k not in OPTIONAL_SECTIONS] + ["summary"]
    print(f"default report: {out.elapsed:.1f} s; per section "
          + ", ".join(f"{k} {v:.1f}" for k, v in out.section_times.items()))


@pytest.mark.slow
def test_html_is_offline_and_complete(default_report):
    out, _ = default_report
    text = out.html.read_text(encoding="utf-8")
    tags = _tags(text)
    for tag, attrs in tags:
        for key in ("src", "href"):
            value = attrs.get(key) or ""
            assert not re.match(r"\s*(https?:)?//", value), (tag, key, value[:80])
        assert tag not in ("script", "link", "iframe"), tag
    imgs = [a for t, a in tags if t == "img"]
    assert len(imgs) >= 8          # Bode, Nyquist, Nichols, S/T, 2 maps, 2 scenarios
    assert all(a["src"].startswith("data:image/svg+xml;base64,") for a in imgs)
    ids = [a.get("id") for _, a in tags]
    for ident in ("margin-table", "table5", "claims", "tab-requirements", "sec-summary",
                  "sec-assumptions", "eq-dob"):
        assert ident in ids, ident
    assert "PM [deg]" in text and "Table 5 comparison" in text
    assert "§13 Missing observer bandwidth" in text          # the assumptions
    assert text.count("<math") >= 15                           # typeset equations
    # Every section is in the sticky contents, the appendix after the body.
    toc = text[text.index('<nav class="toc"'):text.index("</nav>")]
    hrefs = re.findall(r'href="#sec-([a-z_0-9]+)"', toc)
    assert hrefs == [k for k, _ in SECTIONS if k not in OPTIONAL_SECTIONS]


def _observer_row_pm(html_text: str) -> str:
    """The PM cell of the margin-table row paper-hover / dob / -90 / tau_y."""
    table = html_text[html_text.index('id="margin-table"'):]
    table = table[:table.index("</table>")]
    for row in re.findall(r"<tr[^>]*>(.*?)</tr>", table, re.S):
        cells = dict(re.findall(r'<td class="([a-z_0-9]+) (?:left|right)">([^<]*)</td>', row))
        if (cells.get("gains"), cells.get("controller"), cells.get("q1_deg"),
                cells.get("point")) == ("paper-hover", "dob", "-90", "tau_y"):
            return cells["pm_deg"]
    raise AssertionError("no paper-hover/dob/-90/tau_y row in the margin table")


# -- the PDF as a reader sees it (pdfminer.six: glyph positions, fonts, images) ------------
#: The template's page margins [pt] left and right (2 cm).
_MARGIN_X = 20.0 / 25.4 * 72.0
#: An image on a page larger than this [pt^2] (2 square inches) must be a marked figure.
_IMAGE_AREA_LIMIT = 2 * 72.0 * 72.0


def _pdf_layout(path: Path) -> list[dict]:
    """Per page: its box, the glyphs ``(x0, y0, x1, y1, text, font)``, the vector items'
    boxes and the images' boxes, read with pdfminer.six (no layout analysis)."""
    pdfminer = pytest.importorskip("pdfminer")
    del pdfminer
    from pdfminer.converter import PDFPageAggregator
    from pdfminer.layout import LTChar, LTCurve, LTFigure, LTImage
    from pdfminer.pdfinterp import PDFPageInterpreter, PDFResourceManager
    from pdfminer.pdfpage import PDFPage

    rm = PDFResourceManager(caching=True)
    dev = PDFPageAggregator(rm, laparams=None)
    interp = PDFPageInterpreter(rm, dev)
    pages = []
    with open(path, "rb") as f:
        for page in PDFPage.get_pages(f):
            interp.process_page(page)
            layout = dev.get_result()
            info = {"box": layout.bbox, "chars": [], "curves": [], "images": []}

            def walk(o, info=info):
                if isinstance(o, LTChar):
                    info["chars"].append((o.x0, o.y0, o.x1, o.y1, o.get_text(), o.fontname))
                elif isinstance(o, LTImage):
                    info["images"].append(o.bbox)
                elif isinstance(o, LTCurve):
                    info["curves"].append(o.bbox)
                if isinstance(o, LTFigure):
                    for c in o:
                        walk(c)

            for o in layout:
                walk(o)
            pages.append(info)
    return pages


def _lines(page: dict) -> list[str]:
    """The page's text as lines: glyphs grouped by baseline, a gap of more than 2 pt
    between glyphs read as a space."""
    rows: dict[int, list] = {}
    for x0, y0, x1, _, t, _ in page["chars"]:
        rows.setdefault(round(y0), []).append((x0, x1, t))
    out = []
    for y in sorted(rows, reverse=True):
        text, last = "", None
        for x0, x1, t in sorted(rows[y]):
            if last is not None and x0 - last > 2.0:
                text += " "
            text += t
            last = x1
        out.append(text)
    return out


@pytest.fixture(scope="module")
def pdf_pages(default_report):
    out, _ = default_report
    return _pdf_layout(out.pdf)


@pytest.mark.slow
def test_pdf_every_glyph_lies_inside_its_page_and_text_block(pdf_pages):
    assert len(pdf_pages) >= 12
    for k, page in enumerate(pdf_pages, start=1):
        x0, y0, x1, y1 = page["box"]
        assert page["chars"], f"page {k} has no text"
        for cx0, cy0, cx1, cy1, t, _ in page["chars"]:
            assert x0 <= cx0 and cx1 <= x1 and y0 <= cy0 and cy1 <= y1, (k, t, cx0, cx1)
            # ... and inside the text block: no table (or line) runs into the margin (a
            # space that ends a line may hang over: it is not drawn).
            assert not t.strip() or x0 + _MARGIN_X - 1.0 <= cx0 and cx1 <= x1 - _MARGIN_X + 1.0, (
                f"page {k}: {t!r} at x = {cx0:.1f}-{cx1:.1f} pt outside the text block")


@pytest.mark.slow
def test_pdf_no_table_or_figure_is_wider_than_the_text_block(pdf_pages):
    n = 0
    for k, page in enumerate(pdf_pages, start=1):
        x0, _, x1, _ = page["box"]
        for cx0, _, cx1, _ in page["curves"]:       # table rules and figure paths
            n += 1
            assert x0 + _MARGIN_X - 1.0 <= cx0 and cx1 <= x1 - _MARGIN_X + 1.0, (
                f"page {k}: a drawing spans x = {cx0:.1f}-{cx1:.1f} pt")
    assert n > 1000                                  # the figures are drawn as vectors


@pytest.mark.slow
def test_pdf_figures_are_vector(pdf_pages, default_report):
    out, _ = default_report
    assert not any(f.raster for f in out.document.figures())   # nothing marked raster
    for k, page in enumerate(pdf_pages, start=1):
        for bx0, by0, bx1, by1 in page["images"]:
            area = (bx1 - bx0) * (by1 - by0)
            assert area <= _IMAGE_AREA_LIMIT, f"page {k}: an image of {area:.0f} pt^2"
    captions = [ln for p in pdf_pages for ln in _lines(p) if re.match(r"Figure\s\d+:", ln)]
    assert len(captions) == len(out.document.figures()) >= 8


@pytest.mark.slow
def test_pdf_contents_equations_fonts_and_footer(pdf_pages, default_report):
    out, _ = default_report
    first = "\n".join(_lines(pdf_pages[0]))
    assert "Contents" in first and "Executive summary" in first
    assert re.search(r"A Conventions and assumptions", "\n".join(
        ln for p in pdf_pages[:2] for ln in _lines(p)))
    fonts = {c[5].split("+")[-1] for p in pdf_pages for c in p["chars"]}
    # Bundled fonts only: DejaVu (matplotlib's) for text, New Computer Modern Math for
    # the equations (typst's own).
    assert fonts and all(f.startswith(("DejaVuSans", "NewCM")) for f in fonts), fonts
    assert any(f.startswith("NewCMMath") for f in fonts)
    n = len(pdf_pages)
    date = out.document.date.isoformat()
    for k, page in enumerate(pdf_pages, start=1):
        foot = _lines(page)[-2:]
        assert foot[0].startswith(out.document.subject), foot
        assert foot[0].endswith(f"Page {k} of {n}"), foot
        assert foot[1].startswith(date) and "qarm_ctrl" in foot[1], foot


@pytest.mark.slow
def test_pdf_margin_row_is_allmargins(pdf_pages, default_report):
    out, _ = default_report
    pm = _observer_row_pm(out.html.read_text(encoding="utf-8"))
    assert re.fullmatch(r"-?\d+\.\d", pm)
    lines = [ln for p in pdf_pages for ln in _lines(p)]
    row = [ln for ln in lines if re.match(r"paper-hover dob error -90 tau_y ", ln)]
    assert len(row) == 1 and pm in row[0].split(), (pm, row)
    # ... and it is the number of the observer loop's own allmargin.
    assert math.isclose(float(pm), out.numbers["observer_loop"]["phase_margin"][0], abs_tol=0.05)
    assert any("Table 5 comparison" in ln for ln in lines)


@pytest.mark.slow
def test_readme_page_image(default_report):
    """docs/img/report-page.png: page 1 of the PDF as typst renders it (regenerated into
    the repository when QARM_REGENERATE_IMAGES=1)."""
    from qarm_ctrl.report.typeset import render_png

    out, _ = default_report
    png = render_png(out.document, page=1, ppi=80)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    pixels = matplotlib.image.imread(io.BytesIO(png))
    assert pixels.shape[0] > pixels.shape[1] > 500 and pixels.std() > 0.05
    if os.environ.get("QARM_REGENERATE_IMAGES") == "1":
        (REPO / "docs" / "img").mkdir(exist_ok=True)
        (REPO / "docs" / "img" / "report-page.png").write_bytes(png)


@pytest.mark.slow
def test_two_builds_are_identical(tmp_path, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1767225600")    # 2026-01-01
    d = ReportDefinition.from_toml_string(QUICK)
    # Same inputs, same bytes, with the figure workers (a) and without (b).  In the workers
    # the figures are drawn from pickles; before load_figure repaired the unpickled
    # transforms' parent links, a marker's clip box could be stale in some builds (a
    # different SVG clip path, so HTML and PDF differed; see
    # test_unpickled_figure_draws_as_the_original).
    a = build_report(d, out_dir=tmp_path / "a")
    b = build_report(d, out_dir=tmp_path / "b", figure_workers=0)
    for x, y in ((a.json, b.json), (a.html, b.html), (a.pdf, b.pdf)):
        one, two = x.read_bytes(), y.read_bytes()
        if one != two:
            i = next((k for k, (p, q) in enumerate(zip(one, two, strict=False)) if p != q),
                     min(len(one), len(two)))
            raise AssertionError(f"{x.name} differs at byte {i}: {one[i - 120:i + 40]!r} "
                                 f"vs {two[i - 120:i + 40]!r}")
    assert b"2026-01-01" in a.html.read_bytes() and a.document.date.isoformat() == "2026-01-01"


def test_unpickled_figure_draws_as_the_original():
    """load_figure keys every transform's parents by their ids (matplotlib's invariant,
    which plain unpickling breaks: the keys are the pickling process's ids, and a later
    transform that gets one of them evicts a live parent, which then draws from a stale
    cache), and the figure it loads draws the same SVG as the original."""
    import gc
    import pickle

    import matplotlib
    import matplotlib.pyplot as plt
    from matplotlib.transforms import TransformNode

    from qarm_ctrl.report.document import FIGURE_RC, draw_svg, load_figure

    def stale() -> int:
        return sum(1 for o in gc.get_objects() if isinstance(o, TransformNode)
                   for k, r in o._parents.items() if r() is not None and k != id(r()))

    with matplotlib.rc_context(FIGURE_RC):
        fig, ax = plt.subplots(layout="constrained", figsize=(4, 3))
        ax.semilogx([1, 10, 100], [0, -3, 2], label="S")
        ax.plot([10], [2], "s", mfc="white", label="Mt")
        ax.legend(loc="best")
        data = pickle.dumps(fig)
        plain = pickle.loads(data)           # matplotlib's own unpickling
        assert stale() > 0
        loaded = load_figure(data)
        assert stale() == 0                  # every transform in the process, re-keyed
        assert draw_svg(loaded) == draw_svg(fig) == draw_svg(data)
    for f in (fig, plain, loaded):
        plt.close(f)


def test_a_definition_asking_for_some_sections_renders_only_those(tmp_path):
    d = ReportDefinition.from_toml_string(
        'sections = ["margins", "summary", "margin_table"]\n' + QUICK, source="some.toml")
    out = build_report(d, out_dir=tmp_path)
    text = out.html.read_text(encoding="utf-8")
    assert re.findall(r'<section id="sec-([a-z_0-9]+)"', text) == [
        "summary", "margins", "margin_table"]          # report order, not the list's
    assert [s.key for s in out.document.sections] == ["summary", "margins", "margin_table"]
    assert "scenarios" not in out.numbers and "observer_loop" not in out.numbers
    assert out.pages >= 2
    with pytest.raises(ValueError, match="sections"):
        ReportDefinition.from_toml_string('sections = ["summary", "appendix"]')


def test_html_escapes_what_the_definition_says(tmp_path):
    from qarm_ctrl.report import Document, Paragraph, Section, render_document

    doc = Document("<script>alert(1)</script> & co", "a `<b>` and **bold**",
                   [Section("one", "One <i>", [Paragraph("x < y & @[sec-one]")])])
    render_document(doc, html=tmp_path / "x.html")
    text = (tmp_path / "x.html").read_text(encoding="utf-8")
    assert "<script>" not in text and "&lt;script&gt;" in text
    assert "<code>&lt;b&gt;</code>" in text and "<strong>bold</strong>" in text
    assert 'x &lt; y &amp; <a class="ref" href="#sec-one">Section 1</a>' in text
    with pytest.raises(ValueError, match=r"@\[nowhere\]"):
        render_document(Document("t", "see @[nowhere]"), html=tmp_path / "y.html")


def test_values_below_round_off_are_zero_and_text_columns_left():
    from qarm_ctrl.report.build import _g, _roots
    from qarm_ctrl.report.document import Table

    assert _g(3.2e-17) == "0" and _g(-1e-13, ".6g") == "0" and _g(1e-6) == "1e-06"
    assert _roots([-3.0 + 1e-15j, 2e-16]) == "-3, 0"
    t = Table("t", ("name", "value", "note"), (("a", "1.5", "x"), ("b", "-inf", "y y")))
    assert t.align == ("left", "right", "left")


@pytest.mark.slow
def test_failed_build_leaves_the_previous_report(default_report, monkeypatch):
    out, _ = default_report
    folder = out.html.parent
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in folder.iterdir()}
    assert sorted(before) == sorted([out.html.name, out.pdf.name, out.json.name])

    def boom(ctx):
        raise RuntimeError("section failed midway")

    monkeypatch.setattr(report_build, "section_observer_loop", boom)
    with pytest.raises(RuntimeError, match="midway"):
        build_report(out_dir=folder)
    after = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in folder.iterdir()}
    assert after == before          # untouched, and no temporary folder left behind


def test_failed_first_build_leaves_nothing(tmp_path, monkeypatch):
    def boom(ctx):
        raise KeyboardInterrupt

    monkeypatch.setattr(report_build, "section_trim", boom)
    with pytest.raises(KeyboardInterrupt):
        build_report(ReportDefinition.from_toml_string(QUICK), out_dir=tmp_path / "new")
    assert list((tmp_path / "new").iterdir()) == []


# -- a real browser -----------------------------------------------------------------------
def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


_PROBE = """<script>
window.__errors = [];
window.addEventListener("error", e => window.__errors.push(String(e.message)), true);
const _err = console.error;
console.error = (...a) => { window.__errors.push(a.join(" ")); _err(...a); };
window.addEventListener("load", () => {
  const imgs = Array.from(document.images);
  const bad = imgs.filter(i => !(i.complete && i.naturalWidth > 0 &&
                                 i.getBoundingClientRect().width > 0)).length;
  const wide = document.documentElement.scrollWidth;
  const nav = getComputedStyle(document.querySelector("nav.toc")).position;
  const p = document.createElement("pre");
  p.id = "probe";
  p.textContent = `images=${imgs.length} broken=${bad} errors=${window.__errors.length} ` +
                  `scrollWidth=${wide} innerWidth=${window.innerWidth} nav=${nav} ` +
                  `math=${document.querySelectorAll("math").length}`;
  document.body.appendChild(p);
});
</script>"""

_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
          "--disable-component-update", "--disable-sync", "--no-first-run",
          "--hide-scrollbars", "--enable-logging=stderr", "--v=0")


def _run_chromium(exe: str, tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    profile = tmp_path / f"profile-{len(list(tmp_path.glob('profile-*')))}"
    return subprocess.run([exe, *_FLAGS, f"--user-data-dir={profile}", *args],
                          capture_output=True, text=True, timeout=180, check=True)


@pytest.mark.browser
@pytest.mark.slow
def test_html_renders_in_headless_chromium(default_report, tmp_path):
    exe = _chromium()
    if exe is None:
        pytest.skip("chromium is not installed (CI installs it; see .ci/run)")
    out, _ = default_report
    text = out.html.read_text(encoding="utf-8")
    n_img = text.count("<img ")
    # The report has no scripts; a copy with a probe counts the decoded images, the
    # console errors and the width of the page.
    probe = tmp_path / "probe.html"
    probe.write_text(text.replace("</body>", _PROBE + "</body>"), encoding="utf-8")
    run = _run_chromium(exe, tmp_path, "--window-size=1280,900",
                        "--virtual-time-budget=15000", "--dump-dom", probe.as_uri())
    found = re.search(r"images=(\d+) broken=(\d+) errors=(\d+) scrollWidth=(\d+) "
                      r"innerWidth=(\d+) nav=(\w+) math=(\d+)", run.stdout)
    assert found, run.stdout[-2000:]
    images, broken, errors, scroll, inner, nav, maths = found.groups()
    assert (int(images), int(broken), int(errors)) == (n_img, 0, 0)
    assert int(inner) == 1280 and int(scroll) <= 1280, "the body scrolls sideways at 1280 px"
    assert nav == "sticky" and int(maths) >= 15
    console = [ln for ln in run.stderr.splitlines() if "CONSOLE" in ln]
    assert not console, console
    # The report itself, unmodified, as a screenshot for the README: not blank.
    shot = tmp_path / "report.png"
    _run_chromium(exe, tmp_path, "--window-size=1280,900", f"--screenshot={shot}",
                  out.html.as_uri())
    import matplotlib.image

    pixels = matplotlib.image.imread(shot)
    assert pixels.shape[:2] == (900, 1280) and pixels.std() > 0.05
    if os.environ.get("QARM_REGENERATE_IMAGES") == "1":
        (REPO / "docs" / "img").mkdir(exist_ok=True)
        shutil.copyfile(shot, REPO / "docs" / "img" / "report.png")


# -- a design's report --------------------------------------------------------------------
def test_the_default_definition_becomes_the_designs_report():
    from qarm_ctrl.design import Design
    from qarm_ctrl.report.build import _for_design

    d = Design.paper("hover").replace("gains.g_2", 10.0, name="fast observer",
                                      description="Pitch observer at 10 rad/s.")
    out = _for_design(ReportDefinition.default(), d, explicit=False)
    assert out.title == "Design report: fast observer"
    assert out.description == "Pitch observer at 10 rad/s."
    assert out.margins.gains == ("design",) and out.observer_loop.gains == "design"
    assert out.margins.controllers == ("baseline", "dob")
    assert out.output.html == "fast-observer.html" and out.requirements == d.requirements
    paper = _for_design(ReportDefinition.default(), Design.paper("hover"), explicit=False)
    assert paper.title == ReportDefinition.default().title       # the paper's: unchanged
    mine = ReportDefinition.from_toml_string(QUICK)
    assert _for_design(mine, d, explicit=True) is mine            # a user's definition


def test_a_design_report_analyses_the_design(tmp_path):
    from qarm_ctrl.design import Design

    d = Design.paper("hover").replace("gains.g_2", 10.0, "params.m_2", 0.3, name="fast",
                                      source="my.toml")
    definition = ReportDefinition.from_toml_string(
        QUICK.replace('gains = ["paper-hover"]', 'gains = ["design"]')
        + '\n[observer_loop]\ngains = "design"\n')
    out = d.report(tmp_path, definition=definition)
    text = out.html.read_text(encoding="utf-8")
    rows = [r for r in out.numbers["margins"] if r["point"] == "tau_y"
            and r["controller"] == "dob"]
    assert rows and all(r["gains"] == "fast" for r in rows)
    # The observer loop is the design's: its phase margin is allmargin's of design.loop().
    want = d.margins("tau_y").to_dict()
    assert out.numbers["observer_loop"]["phase_margin"] == want["phase_margin"]
    assert out.numbers["parameters"]["m_2"] == 0.3
    assert "my.toml" in text                      # the footer names where values came from
    assert ("design 'fast'" in text) or ("design &#x27;fast&#x27;" in text)
    with pytest.raises(ValueError, match="names gains 'design' but no design"):
        build_report(definition, out_dir=tmp_path / "none")


def test_default_report_shows_the_arm_up_weakness_allmargin_gives(default_report):
    """The arm-range section's worst pitch loop is the one allmargin gives, computed here
    independently on loop_transfer at q1 = +90 deg (baseline PM 21.8 deg < 45 deg)."""
    out, _ = default_report
    rows = [r for r in out.numbers["arm_range"]["baseline"] if r["point"] == "tau_y"]
    worst = min((r for r in rows if r["stable"]), key=lambda r: abs(r["pm_deg"]))
    assert worst["q1_deg"] == pytest.approx(90.0)
    m = allmargin(loop_transfer("tau_y", controller="baseline", q1=math.pi / 2))
    assert abs(worst["pm_deg"]) == pytest.approx(m.binding_phase_margin, rel=1e-6)
    assert worst["verdict"] != "pass"
    assert "Margins over the arm" in out.html.read_text(encoding="utf-8")
