"""The MPC section of the design report (issue 16, part 2, item 3).

One build of an MPC design's report (short runs); the numbers in its tables are
recomputed here by other routes: the offset-free MPC's metrics by the independent
sampled simulation, the PID + DOB's by the paper's design, the margins by ``allmargin``
on the loop, the campaign yields by counting the Parquet rows with pyarrow alone, the
verdicts from the table's own cells.
"""

import dataclasses
import math
from concurrent.futures import ThreadPoolExecutor

import pyarrow.dataset as ds
import pytest

from qarm_ctrl.analysis.margins import allmargin
from qarm_ctrl.campaign import load_campaign, run_campaign, wilson_interval
from qarm_ctrl.design import Design
from qarm_ctrl.mpc.analysis import loop_at
from qarm_ctrl.mpc.simulate import simulate_sampled
from qarm_ctrl.report.build import _definition, _for_design, build_report
from qarm_ctrl.report.definition import MPCSpec, ReportDefinition
from qarm_ctrl.report.document import BulletList, Table

CAMPAIGN = """
name = "mpc-yields"
design = "paper-hover"
scenario = "torque-step"
controllers = ["dob", "mpc"]
samples = 3
seed = 3
metrics = ["max_abs_pitch_deg"]
[simulate]
duration = 0.5
[linear]
enabled = false
[uncertain."params.m_2"]
distribution = "uniform"
low = 0.0
high = 0.3
relative = "offset"
[requirements]
max_abs_pitch_deg = { max = 0.05 }
"""


REALISTIC = ("designs/realistic-hover.toml", "designs/mpc-realistic-hover.toml")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    camp = tmp_path_factory.mktemp("camp")
    with ThreadPoolExecutor(1) as ex:
        run_campaign(load_campaign(text=CAMPAIGN, source="y.toml"), ex, out=camp)
    design = Design.from_toml("designs/mpc-hover.toml")
    d = _for_design(_definition(None), design, explicit=False)
    d = dataclasses.replace(d, mpc=MPCSpec(scenarios=("hover-arm",), duration=2.0,
                                           arm_angles_deg=(-90.0, 90.0),
                                           campaigns=(str(camp),), realistic=REALISTIC))
    out = build_report(d, out_dir=tmp_path_factory.mktemp("rep"), design=design,
                       figure_workers=0)
    sec = next(s for s in out.document.sections if s.key == "mpc")
    tables = {b.table_id: b for b in sec.blocks if isinstance(b, Table)}
    bullets = next(b for b in sec.blocks if isinstance(b, BulletList))
    return design, out, tables, bullets, camp


def _cell(table, label, column, scenario="hover-arm (2 s)"):
    j = table.header.index(column)
    for r in table.rows:
        if r[0] == scenario and r[1] == label:
            return str(r[j])
    raise KeyError(label)


def test_an_mpc_designs_report_is_the_mpc_section(built):
    design, out, tables, _, _ = built
    assert [s.key for s in out.document.sections] == ["parameters", "trim", "mpc",
                                                      "assumptions"]
    assert "MPC against the paper" in out.html.read_text(encoding="utf-8")
    assert out.pdf.stat().st_size > 0
    assert out.numbers["mpc"]["design"] == "mpc-hover"


def test_metrics_equal_independent_runs(built):
    design, _, tables, _, _ = built
    t = tables["tab-mpc-metrics"]
    aug = design.replace("mpc.disturbance", "augmented")
    a = simulate_sampled("hover-arm", aug.mpc_controller(), duration=2.0)
    for m, col in (("rms_x_error", "RMS x [m]"), ("max_abs_pitch_deg", "max pitch [deg]")):
        assert float(_cell(t, "offset-free MPC", col)) == pytest.approx(a["metrics"][m],
                                                                         rel=1e-3)
    pid = Design.paper("hover").simulate("hover-arm", duration=2.0)
    assert float(_cell(t, "PID + DOB", "RMS x [m]")) == pytest.approx(
        pid.metrics["rms_x_error"], rel=5e-4)
    act = tables["tab-mpc-activity"]
    assert [r[3] for r in act.rows] == ["0", "0"] and [r[2] for r in act.rows] == ["201"] * 2


def test_margins_are_allmargin_of_the_loop_worst_over_the_angles(built):
    design, _, tables, _, _ = built
    t = tables["tab-mpc-margins"]
    row = next(r for r in t.rows if r[0] == "MPC" and r[1] == "tau_y")
    mpc = design.replace("mpc.disturbance", "none").mpc_controller()
    pm = min(float(allmargin(loop_at(mpc, "tau_y", q1)).phase_margin.min())
             for q1 in (-math.pi / 2, math.pi / 2))
    assert float(row[t.header.index("PM [deg]")]) == pytest.approx(pm, abs=0.051)


def test_yields_are_the_parquet_rows_counted(built):
    *_, tables, _, camp = built
    rows = ds.dataset(sorted(map(str, camp.glob("part-*.parquet"))),
                      format="parquet").to_table().to_pylist()
    t = tables["tab-mpc-campaign-0"]
    for ctrl in ("dob", "mpc"):
        ok = [r for r in rows if r["controller"] == ctrl and r["status"] == "ok"]
        k = sum(bool(r["passed"]) for r in ok)
        cell = next(r for r in t.rows if r[0] == ctrl and r[1] == "all")
        assert cell[2] == f"{k}/{len(ok)}"
        lo, hi = wilson_interval(k, len(ok))
        assert cell[3] == f"{100 * lo:.0f} to {100 * hi:.0f}"


def test_verdict_follows_the_table(built):
    _, _, tables, bullets, _ = built
    t = tables["tab-mpc-metrics"]

    def err(label):
        return math.sqrt(sum(float(_cell(t, label, c)) ** 2
                             for c in ("RMS x [m]", "RMS y [m]", "RMS z [m]")))
    holds = err("offset-free MPC") < min(err("PID"), err("PID + DOB"))
    text = next(i for i in bullets.items if i.startswith("**hover-arm"))
    assert ("claim holds" in text) == holds and ("does not hold" in text) == (not holds)
    assert "does not test the constraint handling" in text      # 0 QP solves


def test_realistic_rows_are_the_design_files_runs(built):
    # Each row is its design file flown on realistic-hover (2 s) with its own controller,
    # recomputed by other entry points: the engine's simulate for the PID + DOB design,
    # simulate_mpc with the design's MPC object for the MPC design (on the estimates).
    from qarm_ctrl.mpc.simulate import simulate_mpc
    from qarm_ctrl.simulation import simulate

    _, out, tables, _, _ = built
    t = tables["tab-mpc-realistic"]
    assert [r[0] for r in t.rows] == ["realistic-hover", "mpc-realistic-hover"]
    assert [r[2] for r in t.rows] == ["estimates", "estimates"]
    pid, mpcd = (Design.from_toml(p) for p in REALISTIC)
    r_pid = simulate("realistic-hover", design=pid, duration=2.0)
    r_mpc = simulate_mpc("realistic-hover", mpcd.mpc_controller(), design=mpcd, duration=2.0)
    assert r_mpc.meta["controller_hook"]["reads"] == "estimates"
    j = t.header.index("RMS x [m]")
    for row, r in zip(t.rows, (r_pid, r_mpc), strict=True):
        assert float(row[j]) == pytest.approx(r.metrics["rms_x_error"], rel=1e-3)
    assert [r[t.header.index("diverged")] for r in t.rows] == ["no", "no"]
    # the time column is the runs' wall clock, labelled so (review 2, finding 9)
    assert "wall [s]" in t.header and "run [s]" not in t.header
    assert all(float(r[t.header.index("wall [s]")]) > 0 for r in t.rows)


def test_bad_mpc_spec_names_the_key():
    with pytest.raises(ValueError, match=r"mpc\.duration"):
        ReportDefinition.from_toml_string('sections = ["mpc"]\n[mpc]\nduration = -1.0\n')
    with pytest.raises(ValueError, match=r"mpc\.arm_angles_deg"):
        ReportDefinition.from_toml_string('[mpc]\narm_angles_deg = []\n')
    with pytest.raises(ValueError, match=r"mpc\.realistic = 'x\.toml': must be a list"):
        ReportDefinition.from_toml_string('[mpc]\nrealistic = "x.toml"\n')
    # A missing design file is refused when the definition is read, not at the end of
    # the section's build.
    with pytest.raises(ValueError, match=r"mpc\.realistic: no design file \['designs/no"):
        ReportDefinition.from_toml_string(
            '[mpc]\nrealistic = ["designs/realistic-hover.toml", "designs/no.toml"]\n')
    assert MPCSpec(realistic=REALISTIC).realistic == REALISTIC
