"""The design report: offline HTML, a PDF with the same margin tables, determinism, atomicity.

Independent references: the HTML is parsed with the standard library's
``html.parser``; the PDF's text is extracted with ``pypdf`` (not with the renderer that
wrote it); the shipped TOML and the assumptions are checked against their repository files.
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

from qarm_ctrl.report import PAPER_REPRODUCTION_TOML, ReportDefinition, build_report
from qarm_ctrl.report import build as report_build
from qarm_ctrl.report.assumptions import ASSUMPTIONS_MARKDOWN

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
    result = build_report(out_dir=out, progress=lambda i, n, label: steps.append((i, n, label)))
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
    assert out.elapsed < 120.0, f"the default report took {out.elapsed:.0f} s"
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
    assert len(imgs) >= 7          # Bode, Nyquist, Nichols, S/T, 2 maps, 2 scenarios
    assert all(a["src"].startswith("data:image/png;base64,") for a in imgs)
    assert 'id="margin-table"' in text and "PM [deg]" in text
    assert 'id="table5"' in text and "Table 5 comparison" in text
    assert "DOES NOT HOLD" in text or "holds" in text
    assert "§13 Missing observer bandwidth" in text          # the assumptions
    for name in ("G_pitch", "G_n_pitch", "Q_pitch", "G_d_pitch"):
        assert name in text


def _observer_row_pm(html_text: str) -> str:
    """The PM cell of the margin-table row paper-hover / dob / -90 / tau_y."""
    table = html_text[html_text.index('id="margin-table"'):]
    table = table[:table.index("</table>")]
    for row in re.findall(r"<tr[^>]*>(.*?)</tr>", table, re.S):
        cells = dict(re.findall(r'<td class="([a-z_0-9]+)">([^<]*)</td>', row))
        if (cells.get("gains"), cells.get("controller"), cells.get("q1_deg"),
                cells.get("point")) == ("paper-hover", "dob", "-90", "tau_y"):
            return cells["pm_deg"]
    raise AssertionError("no paper-hover/dob/-90/tau_y row in the margin table")


@pytest.mark.slow
def test_pdf_pages_and_margin_table_text(default_report):
    pypdf = pytest.importorskip("pypdf")
    out, _ = default_report
    reader = pypdf.PdfReader(out.pdf)
    assert len(reader.pages) == out.pages >= 12
    text = "\n".join(page.extract_text() for page in reader.pages)
    assert "Margin table" in text
    for head in ("GM+ [dB]", "PM [deg]", "DM [ms]", "verdict"):
        assert head in text, head
    pm = _observer_row_pm(out.html.read_text(encoding="utf-8"))
    assert re.fullmatch(r"-?\d+\.\d", pm)
    row = [ln for ln in text.splitlines()
           if re.search(r"paper-hover\s+dob\s+error\s+-90\s+tau_y\s", ln)]
    assert row and pm in row[0].split(), (pm, row)
    # ... and it is the number of the observer loop's own allmargin.
    assert math.isclose(float(pm), out.numbers["observer_loop"]["phase_margin"][0], abs_tol=0.05)
    assert "Table 5 comparison" in text


@pytest.mark.slow
def test_two_builds_are_identical(tmp_path):
    d = ReportDefinition.from_toml_string(QUICK)
    a = build_report(d, out_dir=tmp_path / "a")
    b = build_report(d, out_dir=tmp_path / "b")
    assert a.html.read_bytes() == b.html.read_bytes()
    assert a.json.read_bytes() == b.json.read_bytes()
    assert a.pdf.read_bytes() == b.pdf.read_bytes()
    assert b"CreationDate" not in a.pdf.read_bytes()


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
window.addEventListener("error", e => window.__errors.push(String(e.message)));
window.addEventListener("load", () => {
  const imgs = Array.from(document.images);
  const bad = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).length;
  const p = document.createElement("pre");
  p.id = "probe";
  p.textContent = `images=${imgs.length} broken=${bad} errors=${window.__errors.length}`;
  document.body.appendChild(p);
});
</script>"""


@pytest.mark.browser
@pytest.mark.slow
def test_html_renders_in_headless_chromium(default_report, tmp_path):
    exe = _chromium()
    if exe is None:
        pytest.skip("chromium is not installed (CI installs it; see .ci/run)")
    out, _ = default_report
    text = out.html.read_text(encoding="utf-8")
    n_img = text.count("<img ")
    # The report has no scripts; a copy with a probe counts the decoded images.
    probe = tmp_path / "probe.html"
    probe.write_text(text.replace("</body>", _PROBE + "</body>"), encoding="utf-8")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=10000"]
    dom = subprocess.run([exe, *flags, "--dump-dom", probe.as_uri()], capture_output=True,
                         text=True, timeout=120, check=True).stdout
    found = re.search(r"images=(\d+) broken=(\d+) errors=(\d+)", dom)
    assert found, dom[-2000:]
    assert found.groups() == (str(n_img), "0", "0")
    # The report itself, unmodified, as a screenshot: not blank.
    shot = tmp_path / "shot.png"
    subprocess.run([exe, *flags, "--window-size=1280,2400", f"--screenshot={shot}",
                    out.html.as_uri()], capture_output=True, timeout=120, check=True)
    import matplotlib.image

    pixels = matplotlib.image.imread(shot)
    assert pixels.shape[0] > 100 and pixels.std() > 0.05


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
