"""Margins, survey and checks of a sampled design judged on its sampled loop (issue 12).

Independent references: the lifted loop's own frequency response at a position point
(``L(-1)``, a real phase crossover at the lifted Nyquist frequency; allmargin of the
lifted SISO loop); allmargin of a time-invariant (single-rate) loop lifted N-fold for
the periodic definitions (phase, disk margins, M_s, mode frequencies); the Floquet
multipliers of the tick loops closed in the test with the reported complex gain; the
closed loop's eigenvalues through python-control (``sample_system`` of the pieces,
single rate) and the lifted spectral radius (multi-rate) for the survey's verdicts.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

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
    loop's allmargin (every crossover, 1e-7 deg); the whole-tick delay margins."""
    d, margins = m125
    ty = margins["tau_y"]
    assert ty.stable and ty.spectral_radius == pytest.approx(0.99993, abs=1e-5)
    assert _db(max(ty.gain_margin)) == pytest.approx(0.962, abs=1e-3)
    ref = periodic_margins("tau_y", d)
    assert _db(max(ty.gain_margin)) == pytest.approx(ref.gain_margin_db, abs=1e-9)
    assert _db(min(ty.gain_margin)) == pytest.approx(ref.gain_reduction_margin_db, abs=1e-9)
    assert _db(max(margins["tau_x"].gain_margin)) == pytest.approx(4.209, abs=1e-3)
    assert set(ty.exact) == {"stable", "gain_margin", "delay_margin", "phase_margin",
                             "disk_margin", "max_sensitivity"}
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
    assert np.allclose(ax.phase_margin, lifted.phase_margin, rtol=0, atol=1e-7)
    assert np.allclose(ax.pm_frequency, lifted.pm_frequency, rtol=1e-7)
    # the disk margin's peak is at the lifted Nyquist frequency (allmargin's grid stopped
    # short of it before; a dense evaluation gives 0.10179 there)
    assert ax.disk_margin == pytest.approx(lifted.disk_margin, rel=1e-9)
    assert ax.disk_margin == pytest.approx(0.101786, abs=1e-6)
    assert ax.disk_frequency == pytest.approx(math.pi / 0.008, rel=1e-9)
    assert ax.delay_ticks == 4 and ax.binding_delay_margin == pytest.approx(0.006)
    # ay: no whole-tick delay up to the searched 20 ticks (40 ms) destabilises
    ay = margins["ay"]
    assert ay.delay_ticks is None and ay.binding_delay_margin == pytest.approx(0.040)
    checks = {c.name: c for c in d.requirements.check(ay, 1.5)}
    assert checks["delay_margin"].passed
    assert not {c.name: c for c in d.requirements.check(ty, 1.0)}["delay_margin"].passed
    assert "exact" in ty.table() and "approximate" not in ty.table()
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


@pytest.mark.parametrize("n, skew", [(2, 0.0), (5, 0.5), (2, -0.5)])
def test_periodic_margins_of_a_time_invariant_loop_lifted_n_fold_are_allmargins(hover, n,
                                                                                skew):
    """A single-rate (500 Hz) loop repeated as an n-tick period is time-invariant: the
    periodic definitions (a constant complex gain at every tick; Floquet multipliers,
    characteristic loci of the n x n lifted loop) give allmargin's phase margins and
    gain-crossover frequencies (1e-7 deg, 1e-7 relative), its disk margin and disk gain
    margins at the same skew (1e-7) and the M_s of the survey's unit-circle search
    (1e-7 relative).  For n = 2 the
    Nyquist-frequency peak (z = -1 per tick) sits at z = 1 per period, on the
    integrators of the lifted loop."""
    from qarm_ctrl.analysis.sampled import _complex_gain_margins
    from qarm_ctrl.analysis.survey import _sensitivity_peaks_discrete

    d = hover.replace("digital.attitude_rate", 500.0)
    ctrl = d.controller_blocks()
    for point in ("T", "tau_x", "ax"):
        L = d.loop(point)
        ref = allmargin(L, skew=skew)
        ms = _sensitivity_peaks_discrete(L)[0]
        cx = _complex_gain_margins(_break_ticks(ctrl, d.digital, Q1, point) * n, 0.002, True,
                                   skew)
        assert cx["phase_margin"].size == ref.phase_margin.size >= 1, point
        assert np.allclose(cx["phase_margin"], ref.phase_margin, rtol=0, atol=1e-7), point
        assert np.allclose(cx["pm_frequency"], ref.pm_frequency, rtol=1e-7), point
        assert cx["disk_margin"] == pytest.approx(ref.disk_margin, abs=1e-7), point
        assert np.allclose(cx["disk_gain_margin"], ref.disk_gain_margin, rtol=1e-7), point
        assert cx["max_sensitivity"] == pytest.approx(ms, rel=1e-7), point


def _two_mode_loop(T: float):
    """The review's loop (finding 1): 1/(s (s/16.8 + 1)) with two lightly damped notches
    (zeta 0.02) near 20 and 36.645 rad/s, ZOH at T: (A, B, C, D)."""
    import control

    zeta = 0.02
    s = control.tf("s")
    L0 = 1.0 / (s * (s / 16.8 + 1))

    def bump(wn, depth):
        g0 = abs(complex(L0(1j * wn)))
        return (s**2 + 2 * zeta * wn * s + wn**2) / (s**2 + 2 * (zeta * g0 / depth) * wn * s
                                                     + wn**2)

    Lc = L0 * bump(20.0, 1.0154) * bump(36.64512401911145, 1.0154)
    ss = control.ss(control.c2d(control.ss(Lc), T, "zoh"))
    return tuple(np.asarray(x, float) for x in (ss.A, ss.B, ss.C, ss.D))


def test_phase_margins_cancelled_in_one_scan_cell_are_found():
    """Review finding 1: a discrete (2 ms) LTI loop with two lightly damped modes
    (near 20 and 36.6 rad/s) whose gain crossovers give phase margins 30.891 and 30.791
    deg, 0.1 deg apart and crossing in opposite directions (the number of multipliers
    outside does not change across them).  Lifted 1- and 2-fold, every crossing is found:
    equal to an independent root-find of |L(e^{j w T})| = 1 on the transfer function's
    state-space frequency response C (zI - A)^-1 B + D (geometric grid of 2e5 points,
    brentq; PM = 180 deg + arg L)
    to 1e-6 deg (the resonances turn the phase fast: measured 2e-7) and 1e-7 relative
    in frequency."""
    from scipy.optimize import brentq

    from qarm_ctrl.analysis.sampled import _complex_gain_margins

    T = 0.002
    A, B, C, D = _two_mode_loop(T)

    def resp(w):
        z = np.exp(1j * np.atleast_1d(w) * T)
        X = np.linalg.solve(z[:, None, None] * np.eye(A.shape[0]) - A, B[None])
        out = (C[None] @ X)[:, 0, 0] + D[0, 0]
        return out if np.ndim(w) else complex(out[0])

    w = np.geomspace(1e-2, 0.999 * math.pi / T, 200_001)
    g = np.abs(resp(w)) - 1.0
    roots = [brentq(lambda x: abs(resp(x)) - 1.0, w[i], w[i + 1], xtol=1e-14)
             for i in np.nonzero(np.diff(np.sign(g)))[0]]
    pm_ref = np.array([(180.0 + math.degrees(np.angle(resp(r)))) % 360.0 for r in roots])
    pm_ref = np.where(pm_ref > 180.0, pm_ref - 360.0, pm_ref)
    pair = np.sort(pm_ref[np.abs(pm_ref - 30.84) < 0.1])
    assert pair.size == 2 and 0.0 < pair[1] - pair[0] < 0.25     # inside one scan cell
    for n in (1, 2):
        cx = _complex_gain_margins([(A, B[:, 0], -C[0], -float(D[0, 0]))] * n, T, True)
        assert cx["phase_margin"].size == len(roots) == 5, n
        assert np.allclose(cx["pm_frequency"], roots, rtol=1e-7, atol=0), n
        assert np.allclose(cx["phase_margin"], pm_ref, rtol=0, atol=1e-6), n


def test_the_multiplier_count_checks_the_loci_crossings(monkeypatch):
    """The count of multipliers outside is the loci crossings' check: with the loci
    crossings withheld, the count's changes are bisected and added (the three
    crossings it sees on the review's loop: 86.7, 50.5, 10.9 deg; the cancelled pair
    it cannot see); a locus crossing the closed loop does not confirm raises."""
    from qarm_ctrl.analysis import sampled

    T = 0.002
    A, B, C, D = _two_mode_loop(T)
    ticks = [(A, B[:, 0], -C[0], -float(D[0, 0]))]
    full = sampled._complex_gain_margins(ticks, T, True)["phase_margin"]
    monkeypatch.setattr(sampled._LiftedLoop, "phase_crossings", lambda self: [])
    seen = sampled._complex_gain_margins(ticks, T, True)["phase_margin"]
    assert np.allclose(np.sort(seen), np.sort(full[[0, 1, 4]]), rtol=0, atol=1e-6)
    monkeypatch.setattr(sampled._LiftedLoop, "phase_crossings",
                        lambda self: [(0.05, complex(np.exp(1j)))])
    with pytest.raises(RuntimeError, match="no multiplier at"):
        sampled._complex_gain_margins(ticks, T, True)


def _tick_parts(design: Design, point: str, q1: float = Q1):
    """The loop opened at the point's held command, per base tick: (A, b, c, d) from
    the sampled wiring's own tick loops, built as loops.periodic_margins builds them
    (open the closed-loop wiring, sample it, select; with the design's sensors and
    estimators when it reads them)."""
    from qarm_ctrl.controller.loops import (
        _estimation,
        _sampling,
        open_at_command,
        sampled_wiring,
    )
    from qarm_ctrl.controller.wiring import closed_loop_wiring

    command, plant_side = ANALYSIS_POINTS[point]
    ctrl = design.controller_blocks()
    est = _estimation(design.digital, design.sensors, design.estimators)
    wiring = open_at_command(closed_loop_wiring(ctrl, plant="linear", q1=q1, **est), point)
    parts = []
    for lp in sampled_wiring(wiring, design.digital, **_sampling(est, ctrl)).tick_loops():
        s = lp.select([command], [plant_side])
        parts.append((np.asarray(s.A), np.asarray(s.B)[:, 0], np.asarray(s.C)[0],
                      float(np.asarray(s.D)[0, 0])))
    return parts


def _tick_closed(design: Design, point: str, q1: float = Q1):
    """f (scalar or array) -> the Floquet multipliers of the loop of :func:`_tick_parts`
    closed with plant side = f * command at every tick (shape (..., n))."""
    parts = _tick_parts(design, point, q1)

    def multipliers(f) -> np.ndarray:
        f = np.asarray(f, complex)
        M = np.broadcast_to(np.eye(parts[0][0].shape[0], dtype=complex),
                            f.shape + parts[0][0].shape)
        for A, b, c, dd in parts:
            M = (A + (f / (1.0 - f * dd))[..., None, None] * np.outer(b, c)) @ M
        return np.linalg.eigvals(M)

    return multipliers


def _inside_up_to(mult, pm: float, alpha: float, step_deg: float = 0.02,
                  n_psi: int = 72, n_r: int = 10) -> None:
    """Every multiplier inside the unit circle for f = exp(-j phi) on a step_deg grid
    over [0, 0.999 |PM|] and on a polar grid of the disk |delta| <= 0.999 alpha
    (n_r radii, n_psi angles)."""
    phi = np.arange(0.0, 0.999 * pm, math.radians(step_deg))
    assert np.abs(mult(np.exp(-1j * phi))).max() < 1.0
    delta = (np.linspace(0.999 / n_r, 0.999, n_r)[:, None] * alpha
             * np.exp(1j * np.linspace(0.0, 2.0 * np.pi, n_psi + 1)[:-1])[None])
    assert np.abs(mult((2.0 + delta) / (2.0 - delta))).max() < 1.0


def _check_critical_gains(d: Design, point: str, m, n_psi: int = 360) -> None:
    """At f = exp(-j PM) a multiplier of the tick loops closed in the test is on the unit
    circle (1e-8), and up to it all are inside (0.02 deg grid to 0.999 PM); the largest
    multiplier over the boundary of D(alpha) peaks at 1 (1e-8, maximised over arg
    delta) and inside D(0.999 alpha) every multiplier is inside (polar grid)."""
    psi = np.linspace(0.0, 2.0 * np.pi, n_psi + 1)[:-1]
    mult = _tick_closed(d, point)
    pm = math.radians(abs(m.binding_phase_margin))
    assert np.min(np.abs(np.abs(mult(np.exp(-1j * pm))) - 1.0)) < 1e-8, point

    def rho(angle, alpha):
        delta = alpha * np.exp(1j * angle)
        return float(np.abs(mult((2.0 + delta) / (2.0 - delta))).max())

    a = m.disk_margin
    r = np.array([rho(x, a) for x in psi])
    k = int(np.argmax(r))
    step = 2.0 * np.pi / n_psi
    res = minimize_scalar(lambda x: -rho(x, a), bounds=(psi[k] - step, psi[k] + step),
                          method="bounded", options={"xatol": 1e-12})
    assert -res.fun == pytest.approx(1.0, abs=1e-8), point
    _inside_up_to(mult, pm, a)


def test_at_the_phase_and_disk_margins_a_floquet_multiplier_is_on_the_unit_circle(m125):
    """500/125 Hz, the periodic attitude points: closed with f = exp(-j PM) at every
    tick a multiplier is on the unit circle (1e-8) and below it all are inside; on
    the boundary of the disk D(alpha) (f = (2 + delta)/(2 - delta), |delta| = alpha) the
    largest multiplier's modulus peaks at 1 (1e-8, maximised here over arg delta) and on
    D(0.999 alpha) every multiplier is inside (_check_critical_gains).  The exact pitch
    margins differ from the single-rate approximation's (82.0 deg, 0.996)."""
    d, margins = m125
    for point in ("T", "tau_x", "tau_y"):
        _check_critical_gains(d, point, margins[point])
    assert margins["tau_y"].binding_phase_margin == pytest.approx(28.10, abs=0.01)
    assert margins["tau_y"].disk_margin == pytest.approx(0.1106, abs=1e-4)


@pytest.mark.slow
def test_exact_margins_of_a_loop_reading_the_estimators(hover):
    """The estimators at the 1 kHz IMU rate with the default sensors (fix 100 Hz with 10
    ms latency, heading 50 Hz): the loop is periodic over 20 ms and its phase and disk
    margins were NaN ("not defined"); now a multiplier of the tick loops built in the
    test (with the sensors and estimators) is on the unit circle at f = exp(-j PM) and
    at the disk's critical gain (|delta| = alpha, 1e-9), and none outside for phi up to
    0.999 PM (0.25 deg grid: 174 states make the 0.02 deg grid cost minutes) nor inside
    D(0.999 alpha) (polar grid, 4 x 24)
    (baseline variant, pitch point; 47 s at load 8: 174 states per tick)."""
    d = hover.replace(controller="baseline").replace(
        "digital.estimation", "estimators", "digital.attitude_rate", 500.0,
        "requirements.delay_margin_s", 0.004)
    m = d.margins("tau_y")
    assert m.stable and m.period == pytest.approx(0.02) and m.base_dt == pytest.approx(1e-3)
    assert np.isfinite(m.phase_margin).all() and m.phase_margin.size >= 1
    assert 0.0 < m.disk_margin < 2.0 and m.max_sensitivity > 1.0
    mult = _tick_closed(d, "tau_y")
    pm = math.radians(abs(m.binding_phase_margin))
    assert np.min(np.abs(np.abs(mult(np.exp(-1j * pm))) - 1.0)) < 1e-8
    # the disk's critical gain (a slow mode, 0.34 rad/s, whose peak over arg delta is
    # too narrow for a coarse search): located by the loci, verified on the test's loop
    from qarm_ctrl.analysis.sampled import _break_ticks, _disk_delta, _LiftedLoop

    ticks = _break_ticks(d.controller_blocks(), d.digital, Q1, "tau_y", d.sensors,
                         d.estimators)
    (alpha, _, lam), = _LiftedLoop(ticks, 1e-3).locus_minima([lambda x: _disk_delta(x, 0.0)])
    f = 1.0 / lam
    assert abs(2.0 * (f - 1.0) / (1.0 + f)) == pytest.approx(m.disk_margin, rel=1e-9)
    assert np.min(np.abs(np.abs(mult(f)) - 1.0)) < 1e-8
    _inside_up_to(mult, pm, m.disk_margin, step_deg=0.25, n_psi=24, n_r=4)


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


# --------------------------------------------------------------------------------------
# The survey and the check of a sampled design
# --------------------------------------------------------------------------------------
def _tick_maps(design: Design, q1: float, fa: float, fp: float, gain: tuple = ()):
    """Each base tick of the sampled closed loop as a matrix, written here from
    python-control's sample_system (ZOH) of the vehicle and of the controller blocks
    (the position PID at 1/fp, updated every N ticks and held; the rest every tick) and
    the command law's static linearisation; state [vehicle, position PID, attitude
    blocks, held ax_d, ay_d, az_d].  ``gain = (signal, k)`` scales one held command."""
    import control

    from qarm_ctrl.linear.linearize import linearize_hover

    ctrl = design.controller_blocks()
    dt, n = 1.0 / fa, round(fa / fp)
    P = control.sample_system(linearize_hover(design.params, q1=q1, joint="locked"), dt,
                              "zoh")
    O = control.sample_system(ctrl.outer, n * dt, "zoh")
    inner = control.sample_system(ctrl.inner, dt, "zoh")
    cmd = ctrl.command_linear
    sizes = [P.nstates, O.nstates, inner.nstates, 3]
    cuts = np.cumsum([0, *sizes])
    name, k_gain = gain if gain else ("", 1.0)

    def vec(names, env):
        return np.array([env.get(s, 0.0) for s in names])

    def step(s, tick):
        xp, xo, xi, a = (s[cuts[i]:cuts[i + 1]] for i in range(4))
        env = dict(zip(P.output_labels, P.C @ xp, strict=True))
        if tick % n == 0:
            u = vec(O.input_labels, env)
            a = O.C @ xo + O.D @ u
            xo = O.A @ xo + O.B @ u
        applied = a * np.array([k_gain if s == name else 1.0 for s in ("ax_d", "ay_d",
                                                                        "az_d")])
        env.update(zip(("ax", "ay", "az"), applied, strict=True))
        env.update(zip(cmd.output_labels, cmd.D @ vec(cmd.input_labels, env), strict=True))
        u = vec(inner.input_labels, env)
        tau = inner.C @ xi + inner.D @ u
        xi = inner.A @ xi + inner.B @ u
        wrench = np.r_[env["T_cmd"], tau]
        for i, cmd_name in enumerate(("T_cmd", "tau_x_cmd", "tau_y_cmd", "tau_z_cmd")):
            if cmd_name == name:
                wrench[i] *= k_gain
        env.update(zip(("T", "tau_x", "tau_y", "tau_z"), wrench, strict=True))
        xp = P.A @ xp + P.B @ vec(P.input_labels, env)
        return np.concatenate([xp, xo, xi, a])

    eye = np.eye(cuts[-1])
    return [np.column_stack([step(e, t) for e in eye]) for t in range(n)]


def _radius(maps) -> float:
    M = maps[0]
    for A in maps[1:]:
        M = A @ M
    return float(np.abs(np.linalg.eigvals(M)).max())


@pytest.mark.parametrize("fp", [500.0, 125.0])
def test_survey_of_a_sampled_design_is_the_sampled_loop(hover, fp):
    """Single rate (500 Hz) and 500/125 Hz, arm hanging and horizontal: every row's
    verdict and growth rate ln(rho)/T_p are those of the closed loop assembled here from
    sample_system of the pieces (1e-8 relative on rho), and scaling the pitch torque
    command (or the held ax_d) by the row's gain margin puts that loop's spectral radius
    on 1 (1e-6)."""
    d = hover.replace("digital.attitude_rate", 500.0, "digital.position_rate", fp)
    s = d.survey(points=["tau_y", "ax"], arm_angles_deg=[-90.0, 0.0])
    period = 1.0 / fp
    assert len(s) == 4
    for q1 in (Q1, 0.0):
        rho = _radius(_tick_maps(d, q1, 500.0, fp))
        for point, signal in (("tau_y", "tau_y_cmd"), ("ax", "ax_d")):
            r = s.get(gains=d.name, controller=d.controller, derivative="error", q1=q1,
                      point=point)
            assert r.stable == (rho < 1.0)
            assert math.exp(r.max_pole_real * period) == pytest.approx(rho, rel=1e-8)
            k = 10 ** (r.gm_increase_db / 20)
            assert _radius(_tick_maps(d, q1, 500.0, fp, (signal, k))) == pytest.approx(
                1.0, abs=1e-6), (q1, point)
            assert r.margins.dt == 0.002
            assert isinstance(r.margins, SampledLoopMargins) == (fp != 500.0)
    # the single-rate rows are allmargin of the design's own discrete loop
    r = s.get(gains=d.name, controller=d.controller, derivative="error", q1=0.0,
              point="tau_y")
    if fp == 500.0:
        ref = allmargin(d.loop("tau_y", 0.0))
        for k in ("binding_gain_margin", "binding_phase_margin", "binding_pm_frequency",
                  "binding_delay_margin", "disk_margin"):
            assert getattr(r.margins, k) == pytest.approx(getattr(ref, k), rel=1e-9), k
        # M_s = max |1/(1 + L)| on the unit circle, on a dense grid of its own (200,001
        # frequencies up to Nyquist; a grid can only miss the peak from below).
        L = d.loop("tau_y", 0.0)
        w = np.linspace(1e-3, math.pi / L.dt, 200_001)
        ms_grid = float(np.max(np.abs(1.0 / (1.0 + L(np.exp(1j * w * L.dt)).ravel()))))
        assert ms_grid <= r.ms * (1 + 1e-9) and r.ms == pytest.approx(ms_grid, rel=1e-5)


@pytest.mark.parametrize("changes, points, fallback", [
    ({"digital.computation_delay": True}, ("T", "tau_x", "ay"), ()),
    ({"digital.position_rate": 125.0}, ("tau_y", "ax"), ()),
    ({"params.tau_m": 0.02, "digital.position_rate": 250.0}, ("T", "tau_y", "az"),
     ("T", "tau_y")),
])
def test_the_survey_opens_the_sampled_wiring_as_loop_transfer_does(hover, changes, points,
                                                                    fallback):
    """The survey samples the wiring once and opens it at each point (_Prepared): at one
    rate L(z) equals loop_transfer's on the unit circle (1e-10 relative); multi-rate, the
    tick loops equal those built in the test as loops.periodic_margins builds them
    (_tick_parts; 1e-12).  With lagging rotors the wrench points (here T, tau_y) fall
    back to opening before sampling; the others, and every point without the lag, are
    opened from the sampled wiring."""
    from qarm_ctrl.analysis.sampled import _Prepared

    d = hover.replace("digital.attitude_rate", 500.0, *[x for kv in changes.items()
                                                       for x in kv])
    ctrl = d.controller_blocks()
    prep = _Prepared(ctrl, d.digital, Q1)
    assert tuple(p for p in points if prep._opened(p) is None) == fallback
    for p in points:
        if not d.digital.multirate:
            mine, ref = prep.loop(p), loop_transfer(p, ctrl=ctrl, q1=Q1, digital=d.digital)
            assert mine.dt == ref.dt
            z = np.exp(1j * np.geomspace(0.01, 0.99 * math.pi, 25))
            a = np.array([complex(mine(x)) for x in z])
            b = np.array([complex(ref(x)) for x in z])
            assert np.allclose(a, b, rtol=1e-10, atol=0), p
        else:
            for t1, t2 in zip(prep.ticks(p), _tick_parts(d, p), strict=True):
                for m1, m2 in zip(t1, t2, strict=True):
                    assert np.allclose(m1, m2, rtol=0, atol=1e-12), p


def test_check_of_the_unstable_multirate_design_fails_stability(m100):
    """Design.check of the 500/100 Hz design: the closed loop is unstable with the arm
    hanging (what the continuous check could not see), each point's 'stable' fails."""
    d, _ = m100
    c = d.replace(arm_angles_deg=(-90.0,)).check(points=["T", "tau_y"])
    assert not c.passed
    stable = [w for w in c.worst if w.requirement == "stable"]
    assert len(stable) == 2 and not any(w.passed for w in stable)
    # growth ln(1.03398) / 10 ms = 3.34 1/s
    assert all(w.value == pytest.approx(3.3426, abs=1e-3) for w in stable)
    assert "FAIL" in c.table()
    # the continuous design's check at the same pose: stable
    continuous = Design.paper("hover").replace(arm_angles_deg=(-90.0,))
    assert continuous.check(points=["tau_y"]).worst[0].passed


def test_robustness_map_of_a_sampled_design_is_its_sampled_axis_loop(hover):
    """A sampled design's map is of its sampled axis loop (the attitude period and
    computation delay; a slower position group does not enter the axis loop).  By hand,
    at a low observer bandwidth (3 rad/s, nominal inertia): the hold costs T/2 of delay
    margin (2 %), and a computation delay one more T exactly (a pure delay in the loop,
    1e-9)."""
    kw = dict(ratios=[1.0], bandwidths=[3.0])
    cont = hover.robustness_map("pitch", **kw)
    fast = hover.replace("digital.attitude_rate", 500.0)
    late = fast.replace("digital.computation_delay", True)
    multi = fast.replace("digital.position_rate", 100.0)
    m, md, mm = (d.robustness_map("pitch", **kw) for d in (fast, late, multi))
    assert (m.sample_times, m.computation_delay) == ((0.002,), False)
    assert (md.sample_times, md.computation_delay) == ((0.002,), True)
    dm, dmd, dmc = (float(x.delay_margin.ravel()[0]) for x in (m, md, cont))
    assert dmc - dm == pytest.approx(0.001, rel=0.02)
    assert dm - dmd == pytest.approx(0.002, abs=1e-9)
    assert np.array_equal(mm.delay_margin, m.delay_margin)
    # an explicit choice wins
    assert fast.robustness_map("pitch", sample_times=(None,), **kw).sample_times == (None,)


@pytest.mark.slow
@pytest.mark.parametrize("fp, delay, q1", [(125.0, False, Q1), (250.0, True, 0.5),
                                           (100.0, False, 0.5)])
def test_the_survey_gain_scan_is_periodic_margins(hover, fp, delay, q1):
    """The survey's gain margins (stacked scan on the gain-dependent part of the loop)
    and whole-tick delay margins are periodic_margins' own (its grid, its bisection:
    the same numbers, 1e-9 dB after the round trip through a ratio), at every point."""
    from qarm_ctrl.analysis.sampled import multirate_point_margins

    d = hover.replace("digital.attitude_rate", 500.0, "digital.position_rate", fp,
                      "digital.computation_delay", delay)
    ctrl = d.controller_blocks()
    mine = multirate_point_margins(ctrl, d.digital, q1, ("T", "tau_y", "ax", "ay"),
                                   max_delay_ticks=8)
    for p, m in mine.items():
        ref = periodic_margins(p, ctrl=ctrl, digital=d.digital, q1=q1, max_delay_ticks=8)
        assert m.stable == ref.stable and m.spectral_radius == pytest.approx(
            ref.spectral_radius, rel=1e-12)
        g = np.asarray(m.gain_margin)
        assert _db(g.max()) == pytest.approx(ref.gain_margin_db, abs=1e-9)
        assert _db(g.min()) == pytest.approx(ref.gain_reduction_margin_db, abs=1e-9)
        assert m.delay_ticks == ref.delay_ticks, p
