"""The campaign report: the report's blocks filled from a campaign's rows, rendered as HTML
and PDF by the report's own renderers, read back as a reader would."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import pytest

from qarm_ctrl.campaign import CampaignResult, load_campaign, run_campaign

SMALL = """
name = "small"
description = "Four samples of a heavier link 2 on a short torque step."
design = "paper-hover"
scenario = "torque-step"
controllers = ["baseline", "dob"]
samples = 4
seed = 3
plan = "lhs"
metrics = ["max_abs_pitch_deg", "rms_x_error"]
[simulate]
duration = 0.5
[linear]
q1 = "initial"
[uncertain."params.m_2"]
distribution = "uniform"
low = 0.0
high = 0.2
relative = "offset"
[requirements]
max_abs_pitch_deg = { max = 0.05 }
"""


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("small")
    c = load_campaign(text=SMALL, source="small.toml")
    with ThreadPoolExecutor(1) as ex:
        return run_campaign(c, ex, out=out / "rows")


def test_document_holds_the_yields_confusion_figures_and_worst(small):
    from qarm_ctrl.campaign.report import campaign_document
    from qarm_ctrl.report.document import FigureBlock, Preformatted, Table

    doc = campaign_document(small, n_worst=2)
    tables = {b.table_id: b for _, b in doc.blocks() if isinstance(b, Table)}
    yields = tables["tab-yields"]
    # one row per controller and requirement (and "all"), the counts of result.yields()
    assert len(yields.rows) == len(small.yields())
    for row, y in zip(yields.rows, small.yields(), strict=True):
        assert row[0] == y.controller and row[2] == f"{y.passed} / {y.n}"
    assert "tab-confusion-poles" in tables and "tab-confusion-map" in tables
    # the map's table has only the observer's rows: the baseline has no map verdict
    assert {r[0] for r in tables["tab-confusion-map"].rows} == {"dob"}
    captions = [b.caption for _, b in doc.blocks() if isinstance(b, FigureBlock)]
    assert any("Histograms" in c for c in captions)
    assert any("uncertain quantities" in c for c in captions)
    commands = [b.text for _, b in doc.blocks() if isinstance(b, Preformatted)]
    worst = small.worst("max_abs_pitch_deg", 2, "dob")
    assert any(w["command"] in text for w in worst for text in commands)


@pytest.mark.slow
def test_report_renders_html_and_pdf_that_say_the_same(small, tmp_path):
    from pdfminer.high_level import extract_text

    from qarm_ctrl.campaign.report import build_campaign_report

    html, pdf, pages = build_campaign_report(small, tmp_path / "rep", n_worst=2)
    assert html.exists() and pdf.exists() and pages >= 1
    assert not list((tmp_path / "rep").glob(".*.tmp"))   # nothing half-written left
    page = html.read_text(encoding="utf-8")
    text = " ".join(extract_text(str(pdf)).split())
    y = next(y for y in small.yields() if y.controller == "dob" and y.requirement == "all")
    for reader in (page, text):
        assert "Campaign small" in reader
        assert f"{y.passed} / {y.n}" in reader
        assert "qarm-ctrl campaign rerun small.toml" in reader


@pytest.mark.slow
def test_command_line_report_writes_the_files_or_only_prints(small, tmp_path, capsys):
    from qarm_ctrl.campaign.cli import main

    assert main(["report", str(small.out), "--text"]) == 0
    assert "yield" in capsys.readouterr().out
    assert not (small.out / "report").exists()
    assert main(["report", str(small.out), "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "campaign.html" in out and (tmp_path / "r" / "campaign.pdf").exists()
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert "not a campaign folder" in capsys.readouterr().err
    again = CampaignResult.load(small.out)
    assert again.table.num_rows == small.table.num_rows
