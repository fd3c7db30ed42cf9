"""Honest verdicts: claims and Table 5 cells of runs that diverged, and of another vehicle."""

import math

import pytest

from qarm_ctrl.params import QuadArmParams
from qarm_ctrl.simulation.reproduce import reproduce_table5

HEAVY = QuadArmParams(m_2=0.44)       # examples/heavy.toml: both hover runs diverge


@pytest.fixture(scope="module")
def heavy():
    return reproduce_table5(HEAVY, alternatives=False)


@pytest.mark.slow
def test_claims_on_diverged_runs_are_not_judged_or_decided_by_the_divergence(heavy):
    hb = heavy.results[("hover-arm", "baseline")]
    hd = heavy.results[("hover-arm", "dob")]
    assert hb.diverged and hd.diverged            # the premise: both stop near 33-34 s
    assert 30.0 < hd.diverged_at < 40.0
    by_text = {c.text: c for c in heavy.claims}
    rms = by_text["The observer reduces the RMS x error by over 70 %."]
    pitch = by_text["The observer minimises the pitch fluctuations."]
    bound = by_text["With the observer the x overshoot stays below 0.5 m."]
    assert rms.verdict == "not judged" and not rms.holds
    assert pitch.verdict == "not judged" and "diverged at t = " in pitch.measured
    assert bound.verdict == "does not hold"       # a diverging run is not bounded
    assert "[holds      ] The observer" not in heavy.table()
    # No "nan" shown as a measurement, no paper-specific prose for another vehicle.
    text = heavy.table()
    assert "nan" not in text.lower().replace("nanm", "")
    assert "attitude integrator bounds it" not in text


@pytest.mark.slow
def test_truncated_table5_cells_are_marked_and_the_vehicle_is_named(heavy):
    rows = {(r.scenario, r.key): r for r in heavy.rows}
    x = rows[("hover-arm", "rms_x_error")]
    assert x.baseline_stop.startswith("diverged at t = 3")
    assert x.proposed_stop.startswith("diverged at t = 3")
    assert rows[("force-track", "rms_y_error")].baseline_stop is None
    text = heavy.table()
    assert "over a truncated run: diverged at t = " in text
    assert "m_2 = 0.44" in text and "Table 2 parameters" not in text
    data = heavy.to_dict()
    assert data["vehicle"].startswith("vehicle NOT the paper's")
    assert {c["verdict"] for c in data["claims"]} <= {"holds", "does not hold", "not judged"}


@pytest.mark.slow
def test_the_linear_analysis_explains_the_divergence(heavy):
    # The divergence is the closed loop going unstable as the arm rises, which an
    # independent linear check confirms: unstable at the angle reached, stable hanging.
    from qarm_ctrl.controller.loops import closed_loop
    from qarm_ctrl.params import gains_preset

    assert len(heavy.explanations) == 2
    for e in heavy.explanations:
        assert "(unstable)" in e and "unstable for 55..125 deg" in e
    up = closed_loop(HEAVY, gains_preset("paper-hover"), controller="dob", q1=math.radians(90))
    hanging = closed_loop(HEAVY, gains_preset("paper-hover"), controller="dob")
    assert up.poles().real.max() > 0 > hanging.poles().real.max()


@pytest.mark.slow
def test_a_stable_other_vehicle_misses_claims_without_the_papers_prose():
    rep = reproduce_table5(QuadArmParams(m_2=0.25), alternatives=False)
    assert not any(r.diverged for r in rep.results.values())
    assert all(c.verdict in ("holds", "does not hold") for c in rep.claims)
    missed = [c for c in rep.claims if c.verdict == "does not hold"]
    assert missed                                  # e.g. the force-track claims
    # The explanations written for the paper's vehicle are not reused; the one left is
    # computed from this vehicle's linear closed loop.
    assert all(c.reason == "" for c in missed if not c.text.startswith("Without feed-forward"))
    assert "docs/analysis.md" not in "".join(c.reason for c in missed
                                             if not c.text.startswith("Without"))
    assert "m_2 = 0.25" in rep.vehicle


def test_the_effort_row_is_reported_from_both_starts(heavy):
    # docs/assumptions.md §23: the cold runs are Table 5's; two bumpless force-track runs
    # give the effort row's other reading, with the text built from their numbers.
    row = next(r for r in heavy.rows if r.key == "rms_torque")
    assert {"model baseline, cold start", "model proposed, cold start",
            "model baseline, bumpless start", "model proposed, bumpless start",
            "reading"} <= set(row.extra)
    base = heavy.results[("force-track", "baseline")]
    assert base.meta["start"] == "cold" and row.model_baseline == base.metrics["rms_torque"]
    assert f"peak {base.metrics['peak_torque']:.3g} N m" in row.extra["reading"]
    assert "rotors saturated 0 ms" in row.extra["model baseline, bumpless start"]
