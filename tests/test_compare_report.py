"""The comparison report (issue 14 item 5): overlays checked against independent numbers,
the document's tables one row per design, the rendered files, and bad input.

The overlays' numbers are recomputed here without the project's batched response:
python-control's ``frequency_response`` on the figure's own frequencies (magnitude to
1e-9 dB), a crossover found by ``scipy.optimize.brentq`` on ``|L(jω)| = 1`` (phase
margin to the legend's 0.1 deg) and ``numpy.linalg.eigvals`` of the closed loop's A
(poles to 1e-9 relative).
"""

from __future__ import annotations

import math
import re

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from qarm_ctrl.design import Design
from qarm_ctrl.plots import bode_overlay_plot, nyquist_overlay_plot, pole_map_plot

PAPER = Design.paper("hover")
TUNED = Design.from_toml("designs/tuned-hover.toml")
HANGING = math.radians(-90.0)


def _line(cplt, gid):
    return next(ln for row in cplt.lines for cell in row for ln in cell
                if ln.get_gid() == gid)


def _smallest_pm_deg(L) -> float:
    """The smallest phase margin [deg] over every gain crossover, by bracketing
    |L(jω)| = 1 on a fine grid and refining each bracket with brentq."""
    w = np.logspace(-3, 4, 20001)
    mag = np.abs(control.frequency_response(L, w).complex.ravel())
    idx = np.nonzero(np.diff(np.sign(mag - 1.0)))[0]
    pms = []
    for i in idx:
        wc = brentq(lambda x: abs(complex(L(1j * x))) - 1.0, w[i], w[i + 1], xtol=1e-12)
        ph = math.degrees(np.angle(complex(L(1j * wc))))    # in (-180, 180]
        pms.append((ph + 360.0) % 360.0 - 180.0)            # 180 + phase, in [-180, 180)
    return min(pms)


@pytest.fixture(scope="module")
def pitch_loops():
    return [PAPER.loop("tau_y", HANGING), TUNED.loop("tau_y", HANGING)]


def test_bode_overlay_draws_each_loop_and_its_phase_margin(pitch_loops):
    cplt = bode_overlay_plot(pitch_loops, ["paper", "tuned"])
    for k, L in enumerate(pitch_loops):
        line = _line(cplt, f"L-magnitude-{k}")
        w, db = line.get_xdata(), line.get_ydata()
        ref = 20 * np.log10(np.abs(control.frequency_response(L, w).complex.ravel()))
        np.testing.assert_allclose(db, ref, atol=1e-9)
        label = line.get_label()
        pm = float(re.search(r"PM (-?[\d.]+)°", label).group(1))
        assert pm == pytest.approx(_smallest_pm_deg(L), abs=0.051), label


def test_nyquist_overlay_verdict_agrees_with_the_closed_loop_poles(pitch_loops):
    cplt = nyquist_overlay_plot(pitch_loops, ["paper", "tuned"])
    for k, L in enumerate(pitch_loops):
        closed = control.feedback(L, 1)           # negative feedback round the loop
        unstable = int(np.sum(np.linalg.eigvals(closed.A).real > 0))
        label = _line(cplt, f"nyquist-{k}").get_label()
        verdict = "stable" if unstable == 0 else f"{unstable} unstable"
        assert label.endswith(f"({verdict})"), label


def test_pole_map_plots_the_closed_loop_eigenvalues():
    systems = [PAPER.closed_loop(HANGING), TUNED.closed_loop(HANGING)]
    cplt = pole_map_plot(systems, ["paper", "tuned"], damping=0.3)
    for k, s in enumerate(systems):
        line = _line(cplt, f"poles-{k}")
        got = np.sort_complex(line.get_xdata() + 1j * line.get_ydata())
        ref = np.sort_complex(np.linalg.eigvals(s.A))
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9)
        zeta = -ref.real / np.abs(ref)
        assert f"ζ_min {zeta.min():.3f}" in line.get_label()


@pytest.mark.parametrize("make, message", [
    (lambda: bode_overlay_plot([], []), "need at least one"),
    (lambda: bode_overlay_plot([control.tf(1, [1, 1])], ["a", "b"]), "labels"),
    (lambda: pole_map_plot([], []), "need at least one"),
])
def test_overlay_bad_input(make, message):
    with pytest.raises(ValueError, match=message):
        make()


@pytest.fixture(scope="module")
def comparison():
    from qarm_ctrl.tuning.comparison import compare

    return compare([PAPER, TUNED], scenarios=())


def test_document_has_one_margin_row_per_design_against_its_own_requirements(comparison):
    from qarm_ctrl.report.document import Table
    from qarm_ctrl.tuning.compare_report import comparison_document

    doc = comparison_document(comparison, arm_angles_deg=(-90.0,), points=("tau_y", "ax"))
    tables = [b for s in doc.sections for b in s.blocks if isinstance(b, Table)]
    margins = [t for t in tables if t.caption.startswith("Margins at")]
    assert len(margins) == 2
    for t in margins:
        assert [r[0] for r in t.rows] == ["paper-hover", "tuned-hover"]
    # the paper's pitch loop with the arm hanging, from allmargin on its own loop
    from qarm_ctrl.analysis import allmargin

    pm = min(allmargin(PAPER.loop("tau_y", HANGING)).phase_margin)
    theta = next(t for t in margins if "`tau_y`" in t.caption)
    assert float(theta.rows[0][4]) == pytest.approx(pm, abs=0.051)
    ids = [t.table_id for t in tables]
    assert len(ids) == len(set(ids))


def test_a_periodic_design_is_compared_by_its_exact_margins_not_overlaid():
    """A multi-rate design has no frequency response at an attitude point (its loop is
    periodic): its margins row is Design.margins' exact one (28.1 deg at 500/125 Hz,
    not the single-rate 82 deg), and the overlays leave it out, saying so."""
    from qarm_ctrl.report.document import FigureBlock, Paragraph, Table
    from qarm_ctrl.tuning.compare_report import comparison_document
    from qarm_ctrl.tuning.comparison import compare

    m = PAPER.replace(**{"digital.attitude_rate": 500.0, "digital.position_rate": 125.0},
                      name="paper-500-125")
    doc = comparison_document(compare([PAPER, m], scenarios=()), arm_angles_deg=(-90.0,),
                              points=("tau_y",))
    blocks = [b for s in doc.sections for b in s.blocks]
    (t,) = [b for b in blocks if isinstance(b, Table) and b.caption.startswith("Margins at")]
    assert float(t.rows[1][4]) == pytest.approx(
        min(m.margins("tau_y", HANGING).phase_margin), abs=0.051)
    assert any(isinstance(b, Paragraph) and "Not overlaid" in b.text
               and "`paper-500-125`" in b.text for b in blocks)
    # (before: Design.sensitivity refused the periodic design's attitude point)
    assert [b.caption for b in blocks if isinstance(b, FigureBlock) and "overlay" in b.caption
            ] == ["Bode overlay at `tau_y`", "Nyquist overlay at `tau_y`",
                  "Sensitivity overlay at `tau_y`"]


@pytest.mark.parametrize("options, message", [
    ({"points": ("nope",)}, "unknown analysis point"),
    ({"arm_angles_deg": ()}, "at least one"),
    ({"arm_angles_deg": (math.nan,)}, "at least one finite"),
])
def test_document_bad_input(comparison, options, message):
    from qarm_ctrl.tuning.compare_report import comparison_document

    with pytest.raises(ValueError, match=message):
        comparison_document(comparison, **options)


TINY_CAMPAIGN = """
name = "tiny"
design = "{design}"
scenario = "hover-arm"
controllers = ["baseline", "dob"]
samples = 3
seed = 11
plan = "random"
metrics = ["rms_x_error", "max_abs_pitch_deg"]
[simulate]
duration = 2.0
[linear]
enabled = false
[uncertain."params.m_2"]
distribution = "uniform"
low = 0.0
high = 0.3
relative = "offset"
[requirements]
max_abs_pitch_deg = {{ max = 0.05 }}
"""


@pytest.fixture(scope="module")
def campaign_dir(tmp_path_factory):
    from concurrent.futures import ThreadPoolExecutor
    from pathlib import Path

    from qarm_ctrl.campaign import load_campaign, run_campaign

    design = Path("designs/paper-hover.toml").resolve().as_posix()
    c = load_campaign(text=TINY_CAMPAIGN.format(design=design), source="tiny.toml")
    out = tmp_path_factory.mktemp("campaign")
    with ThreadPoolExecutor(1) as ex:
        run_campaign(c, ex, out=out)
    return out


def test_campaign_yields_are_the_parquet_rows_counted(campaign_dir):
    """The yields shown are the rows on disk counted again here with pyarrow alone."""
    import pyarrow.dataset as ds

    from qarm_ctrl.report.document import Table
    from qarm_ctrl.tuning.compare_report import comparison_document
    from qarm_ctrl.tuning.comparison import compare

    rows = ds.dataset(sorted(map(str, campaign_dir.glob("part-*.parquet"))),
                      format="parquet").to_table().to_pylist()
    cmp = compare([PAPER, TUNED], scenarios=(), campaigns=[campaign_dir])
    (c,) = cmp.campaigns
    assert c["name"] == "tiny" and c["compared"] == 0 and c["samples"] == 3
    for ctrl in ("baseline", "dob"):
        ok = [r for r in rows if r["controller"] == ctrl and r["status"] == "ok"]
        for col, label in (("passed", "all"), ("ok_max_abs_pitch_deg", None)):
            y = next(y for y in c["yields"] if y["controller"] == ctrl
                     and (y["requirement"] == label if label else y["requirement"] != "all"))
            assert (y["passed"], y["n"]) == (sum(bool(r[col]) for r in ok), len(ok))
            assert 0.0 <= y["low"] <= y["passed"] / y["n"] <= y["high"] <= 1.0
    doc = comparison_document(cmp, arm_angles_deg=(-90.0,), points=("tau_y",))
    (t,) = [b for s in doc.sections for b in s.blocks
            if isinstance(b, Table) and b.caption.startswith("Campaign")]
    assert [(r[0], r[1], r[2]) for r in t.rows] == [
        (y["controller"], y["requirement"], f"{y['passed']}/{y['n']}") for y in c["yields"]]
    assert "campaign 'tiny'" in cmp.table()
    with pytest.raises(ValueError, match="not a campaign folder"):
        compare([PAPER, TUNED], scenarios=(), campaigns=[campaign_dir / "nope"])


@pytest.mark.slow
def test_cli_writes_the_report(tmp_path, capsys, campaign_dir):
    from pypdf import PdfReader

    from qarm_ctrl.cli import main

    out = tmp_path / "cmp"
    assert main(["compare", "designs/paper-hover.toml", "designs/tuned-hover.toml",
                 "--no-scenarios", "--campaign", str(campaign_dir), "--out", str(out)]) == 0
    assert "compare.pdf" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["compare.html", "compare.pdf"]
    html = (out / "compare.html").read_text(encoding="utf-8")
    assert "paper-hover" in html and "tuned-hover" in html
    assert html.count('<img src="data:image/svg+xml;base64,') == 3 * 7 + 1  # vector figures
    text = "".join(p.extract_text() for p in PdfReader(out / "compare.pdf").pages)
    assert "Bode overlay" in text and "Closed-loop poles" in text
    assert "Campaign yields" in text and "tiny" in text
