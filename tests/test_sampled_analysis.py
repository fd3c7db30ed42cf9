"""Margins, survey and checks of a sampled design judged on its sampled loop (issue 12).

Independent references: the lifted loop's own frequency response at a position point
(``L(-1)``, a real phase crossover at the lifted Nyquist frequency); allmargin's phase
crossovers of a time-invariant (single-rate) loop for the mode frequencies; the closed
loop's eigenvalues through python-control (``sample_system`` of the pieces, single
rate) and the lifted spectral radius (multi-rate) for the survey's verdicts.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from qarm_ctrl.analysis.margins import LoopMargins, allmargin
from qarm_ctrl.analysis.sampled import (
    SampledLoopMargins,
    _break_ticks,
    _mode_frequency,
    multirate_margins,
)
from qarm_ctrl.controller.loops import ANALYSIS_POINTS, loop_transfer, periodic_margins
from qarm_ctrl.design import Design

pytestmark = pytest.mark.filterwarnings("ignore:Unused output",
                                        "ignore:divide by zero", "ignore:invalid value")

Q1 = -math.pi / 2


@pytest.fixture(scope="module")
def hover():
    return Design.paper("hover")


@pytest.fixture(scope="module")
def m100(hover):
    d = hover.replace("digital.attitude_rate", 500.0, "digital.position_rate", 100.0)
    return d, d.margins()


@pytest.fixture(scope="module")
def m125(hover):
    d = hover.replace("digital.attitude_rate", 500.0, "digital.position_rate", 125.0)
    return d, d.margins()


def _db(g):
    return 20 * math.log10(g)


def test_the_unstable_500_100_design_is_unstable_at_every_point(m100):
    """The 500/100 Hz paper design: lifted spectral radius 1.034 (docs/sensing.md).  The
    single-rate approximation used to call every attitude point stable; now every point
    says unstable, with no disk margin, and every requirement fails."""
    d, margins = m100
    assert set(margins) == set(ANALYSIS_POINTS)
    rho = np.abs(np.linalg.eigvals(np.asarray(d.closed_loop().A))).max()
    assert rho == pytest.approx(1.03398, abs=1e-5)
    for p, m in margins.items():
        assert isinstance(m, SampledLoopMargins), p
        assert m.stable is False and m.unstable_closed_loop_poles >= 1, p
        assert m.spectral_radius == pytest.approx(rho, rel=1e-9), p
        assert m.disk_margin == 0.0, p
        checks = d.requirements.check(m, math.nan)
        assert not any(c.passed for c in checks), p
        assert "NOT STABLE" in m.table()
        json.dumps(m.to_dict(), allow_nan=False)
    # what the single-rate approximation says at an attitude point (the old answer)
    assert allmargin(d.loop("tau_y")).stable is True


def test_500_125_gain_and_delay_margins_are_the_periodic_loops(m125):
    """500/125 Hz (stable, radius 0.99993): the pitch gain margin is 0.96 dB
    (periodic_margins; the single-rate approximation said 9.5 dB), the roll 4.2 dB; at
    ``ax`` the exact gain margin from the eigenvalue scan equals the lifted loop's own
    frequency response, 1/|L(-1)| at pi/T_p (1e-6 dB), and its phase margins are the lifted
    loop's (exact, nothing approximate); the whole-tick delay margins."""
    d, margins = m125
    ty = margins["tau_y"]
    assert ty.stable and ty.spectral_radius == pytest.approx(0.99993, abs=1e-5)
    assert _db(max(ty.gain_margin)) == pytest.approx(0.962, abs=1e-3)
    ref = periodic_margins("tau_y", d)
    assert _db(max(ty.gain_margin)) == pytest.approx(ref.gain_margin_db, abs=1e-9)
    assert _db(min(ty.gain_margin)) == pytest.approx(ref.gain_reduction_margin_db, abs=1e-9)
    assert _db(max(margins["tau_x"].gain_margin)) == pytest.approx(4.209, abs=1e-3)
    assert ty.approximate == ("phase_margin", "disk_margin", "max_sensitivity")
    assert set(ty.exact) == {"stable", "gain_margin", "delay_margin"}
    # whole ticks: 3 ticks (6 ms) destabilise the pitch loop, 2 (4 ms) do not
    assert (ty.delay_ticks, ty.binding_delay_margin) == (3, pytest.approx(0.004, abs=1e-12))
    ax = margins["ax"]
    L = d.loop("ax")
    assert L.dt == pytest.approx(0.008)
    nyquist = complex(L(-1.0))
    assert abs(nyquist.imag) < 1e-12 and nyquist.real < 0
    assert _db(max(ax.gain_margin)) == pytest.approx(-_db(abs(nyquist)), abs=1e-6)
    assert ax.gm_frequency[np.argmax(ax.gain_margin)] == pytest.approx(math.pi / 0.008,
                                                                       rel=1e-9)
    lifted = allmargin(L)
    assert ax.approximate == ()
    assert np.allclose(ax.phase_margin, lifted.phase_margin, rtol=1e-12)
    assert ax.disk_margin == lifted.disk_margin > 0
    assert ax.delay_ticks == 4 and ax.binding_delay_margin == pytest.approx(0.006)
    # ay: no whole-tick delay up to the searched 20 ticks (40 ms) destabilises
    ay = margins["ay"]
    assert ay.delay_ticks is None and ay.binding_delay_margin == pytest.approx(0.040)
    checks = {c.name: c for c in d.requirements.check(ay, 1.5)}
    assert checks["delay_margin"].passed
    assert not {c.name: c for c in d.requirements.check(ty, 1.0)}["delay_margin"].passed
    assert "approximate" in ty.table() and "exact" in ax.table()
    json.dumps(ty.to_dict(), allow_nan=False)


def test_mode_frequencies_are_the_phase_crossovers_of_a_time_invariant_loop(hover):
    """At one rate the loop is time-invariant: the frequency of the mode that crosses the
    unit circle at a gain margin is allmargin's phase-crossover frequency (1e-6), both
    from the frequency response (T: 0.745 rad/s; tau_z: pi/T)."""
    d = hover.replace("digital.attitude_rate", 500.0)
    ctrl = d.controller_blocks()
    for point in ("T", "tau_z"):
        m = allmargin(d.loop(point))
        ticks = _break_ticks(ctrl, d.digital, Q1, point)
        for g, w in zip(m.gain_margin, m.gm_frequency, strict=True):
            beyond = g * 10 ** (math.copysign(1e-6, _db(g)) / 20)
            assert _mode_frequency(ticks * 4, beyond, 0.002) == pytest.approx(w, rel=1e-6)


def test_single_rate_and_continuous_margins_are_unchanged(hover):
    """Designs with one rate (or none) keep allmargin of loop_transfer, to the bit."""
    ctrl = hover.controller_blocks()
    for d in (hover, hover.replace("digital.attitude_rate", 500.0)):
        for p in ("tau_y", "ax"):
            m = d.margins(p)
            assert type(m) is LoopMargins
            ref = allmargin(loop_transfer(p, ctrl=ctrl, q1=Q1, digital=d.digital))
            assert m.to_dict() == ref.to_dict()


def test_bad_input(hover, m125):
    d, _ = m125
    with pytest.raises(ValueError, match="point = 'bogus'"):
        d.margins("bogus")
    with pytest.raises(ValueError, match="multi-rate"):
        multirate_margins("tau_y", hover.controller_blocks(),
                          hover.replace("digital.attitude_rate", 500.0).digital, Q1)
