"""The margin survey and the MIMO disk margin against independent references.

References: ``allmargin`` on the loop built directly by ``loop_transfer`` (a second
interconnection with the point left open, not the closed-loop identity the survey
uses), ``loop_sensitivities``'s peak of S, the altitude loop's transfer function
written by hand from Table 3, the closed loop's poles computed here, hand-made
margin records for the pass/fail logic, a decoupled loop whose SISO disk margins
``allmargin`` gives, and Doyle's spinning satellite, whose two-block structured
singular value is computed here by brute force (mu = max over diagonal unitary Q of
rho(QM), exact for complex scalar blocks).
"""

import dataclasses
import doctest
import json
import math
from types import SimpleNamespace

import control
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from qarm_ctrl.analysis import allmargin, loop_sensitivities, survey
from qarm_ctrl.analysis.survey import (
    PLANT_INPUT_POINTS,
    MarginSurvey,
    Requirements,
    margin_survey,
    mimo_disk_margins,
)
from qarm_ctrl.controller.blocks import ControllerConfig, paper_controller
from qarm_ctrl.controller.loops import closed_loop, loop_transfer
from qarm_ctrl.params import gains_preset

HANG = -math.pi / 2


@pytest.fixture(scope="module")
def hanging() -> MarginSurvey:
    """Every gain table, variant, derivative placement and point, arm hanging."""
    return margin_survey(q1s=(HANG,))


@pytest.fixture(scope="module")
def level() -> MarginSurvey:
    """Table 3, derivative on the error, arm horizontal (q1 = 0)."""
    return margin_survey(gains=("paper-hover",), derivatives=("error",), q1s=(0.0,))


def _margins(**kw):
    """A LoopMargins-like record for the pass/fail logic."""
    base = dict(gain_margin=[], gm_frequency=[], phase_margin=[], pm_frequency=[],
                delay_margin=[], dm_frequency=[], stable=True)
    base.update(kw)
    return SimpleNamespace(**{k: np.asarray(v, float) if isinstance(v, list) else v
                              for k, v in base.items()})


# -- the survey's margins are allmargin's on the loop built directly ---------------------
@pytest.mark.parametrize("gains, controller, point", [
    ("paper-hover", "dob", "tau_y"),
    ("paper-hover", "dob", "ax"),
    ("paper-hover", "baseline", "tau_x"),
    ("paper-force", "baseline", "ax"),
    ("paper-force", "dob+feedforward", "ay"),
])
def test_survey_equals_allmargin_of_loop_transfer(hanging, gains, controller, point):
    row = hanging.get(gains=gains, controller=controller, derivative="error", q1=HANG,
                      point=point)
    ctrl = paper_controller(None, gains_preset(gains), variant=controller)
    direct = allmargin(loop_transfer(point, ctrl=ctrl, q1=HANG))
    assert direct.stable and row.stable
    for name in ("gain_margin", "gm_frequency", "phase_margin", "pm_frequency",
                 "delay_margin"):
        np.testing.assert_allclose(getattr(row.margins, name), getattr(direct, name),
                                   rtol=1e-7, err_msg=name)
    assert row.gm_db == pytest.approx(direct.binding_gain_margin_db, rel=1e-7)
    assert row.pm_deg == pytest.approx(direct.binding_phase_margin, rel=1e-7)
    assert row.dm_s == pytest.approx(direct.binding_delay_margin, rel=1e-7)
    # Disk margin: the smaller of allmargin's and the survey's own peak search (both
    # can only under-estimate a supremum); see the next test for where they differ.
    assert row.disk_alpha == pytest.approx(direct.disk_margin, rel=2e-4)
    # (to round-off: the survey's loop is the fast assembly's matrices, the direct one
    # python-control's interconnect of the same wiring; they agree to ~1e-12)
    assert row.disk_alpha <= direct.disk_margin * (1 + 1e-9)
    # Ms from a different evaluation (the opened interconnection), 1e-6.
    ref = loop_sensitivities(point, gains=gains, controller=controller)
    assert row.ms == pytest.approx(ref.Ms, rel=1e-6)


def test_disk_margin_is_the_true_peak(hanging):
    """x loop, Table 3, observer: |S - 1/2| has two close peaks near 0.78 rad/s.

    A 20001-point grid of loop_sensitivities' S (0.7-0.9 rad/s) finds the higher
    one, alpha 1.0906483 at 0.7825 rad/s, and the survey reports it.  allmargin on
    the loop_transfer realisation refined the lower one (alpha 1.09077 at 0.7805
    rad/s) with the libraries of 2026-12-14 and finds the higher one with those of
    2026-12-17 (control 0.10.2, numpy 2.4, scipy 1.17): it must never report a
    *smaller* margin than the true one, and the survey must not depend on which.
    """
    row = hanging.get(gains="paper-hover", controller="dob", derivative="error", q1=HANG,
                      point="ax")
    w = np.geomspace(0.7, 0.9, 20001)
    S = loop_sensitivities("ax", gains="paper-hover", controller="dob", omega=w).S
    peak = np.abs(S - 0.5)
    assert row.disk_alpha == pytest.approx(1 / peak.max(), rel=1e-8)
    assert row.disk_frequency == pytest.approx(w[peak.argmax()], rel=1e-3)
    direct = allmargin(loop_transfer("ax", ctrl=paper_controller(variant="dob"), q1=HANG))
    assert direct.disk_margin >= row.disk_alpha * (1 - 1e-9)
    assert direct.disk_margin < row.disk_alpha * (1 + 1e-3)


def test_altitude_loop_matches_its_hand_written_transfer_function(hanging):
    """Arm hanging, the z loop is L = (18 s^2 + s + 10)/s^3 exactly (Table 3).

    Closed loop s^3 + 18k s^2 + k s + 10k: Routh gives stability iff k > 10/18, the
    reduction margin, at w^2 = 10/18.  The gain crossover solves
    (10 - 18x)^2 + x = x^3, x = w^2; PM, DM and Ms follow from L itself (1e-7).
    """
    x = np.roots([1.0, -324.0, 359.0, -100.0])          # x^3 - (10-18x)^2 - x = 0
    wc = math.sqrt(max(r.real for r in x if abs(r.imag) < 1e-9 and r.real > 0))

    def L(w):
        s = 1j * w
        return (18 * s**2 + s + 10) / s**3

    pm = 180 + math.degrees(np.angle(L(wc)))
    w = np.geomspace(0.01, 100, 400001)
    ms = np.abs(1 / (1 + L(w))).max()
    for point in ("az", "T"):
        for controller in ("baseline", "dob"):
            r = hanging.get(gains="paper-hover", controller=controller, derivative="error",
                            q1=HANG, point=point)
            assert r.gm_reduction_db == pytest.approx(20 * math.log10(10 / 18), rel=1e-7)
            assert r.gm_reduction_frequency == pytest.approx(math.sqrt(10 / 18), rel=1e-7)
            assert math.isinf(r.gm_increase_db)
            assert r.pm_frequency == pytest.approx(wc, rel=1e-7)
            assert r.pm_deg == pytest.approx(pm, rel=1e-7)
            assert r.dm_s == pytest.approx(math.radians(pm) / wc, rel=1e-7)
            assert r.ms == pytest.approx(ms, rel=1e-6)
            assert r.failed == ("gain_reduction_margin",)


def test_table4_integral_gain_pushes_the_x_loop_past_ms_2(hanging):
    for controller in ("baseline", "dob", "dob+feedforward"):
        hover = hanging.get(gains="paper-hover", controller=controller, derivative="error",
                            q1=HANG, point="ax")
        force = hanging.get(gains="paper-force", controller=controller, derivative="error",
                            q1=HANG, point="ax")
        assert hover.ms < 1.1 and force.ms > 2.5
        assert "max_sensitivity" in force.failed and "max_sensitivity" not in hover.failed


def test_feedforward_is_outside_every_loop(hanging):
    """The feed-forward reads the force, not the state: same loops as without it."""
    for g in ("paper-hover", "paper-force"):
        for d in ("error", "measurement"):
            a = hanging.select(gains=g, derivative=d, controller="dob").rows
            b = hanging.select(gains=g, derivative=d, controller="dob+feedforward").rows
            assert len(a) == len(b) == 7
            for ra, rb in zip(a, b, strict=True):
                for f in ("gm_db", "pm_deg", "dm_s", "disk_alpha", "ms", "max_pole_real"):
                    x, y = getattr(ra, f), getattr(rb, f)
                    assert (x == y or math.isclose(x, y, rel_tol=1e-9)
                            or (math.isnan(x) and math.isnan(y))), (g, d, ra.point, f)


# -- derivative on the measurement ------------------------------------------------------
def test_derivative_on_measurement_rows_are_unstable(hanging):
    """Table 3 with the derivative on the measurement: a pair near +0.205 +/- 2.197j."""
    cfg = ControllerConfig(derivative="measurement")
    poles = np.linalg.eigvals(closed_loop(ctrl=paper_controller(config=cfg,
                                                                variant="baseline"),
                                          q1=HANG).A)
    top = poles[np.argmax(poles.real)]
    assert top.real == pytest.approx(0.2053, abs=5e-4)
    assert abs(top.imag) == pytest.approx(2.1972, abs=5e-4)
    rows = hanging.select(derivative="measurement").rows
    assert len(rows) == 2 * 3 * 7
    for r in rows:
        assert not r.stable and r.unstable_poles >= 2 and r.max_pole_real > 0.2
        assert r.disk_alpha == 0 and math.isnan(r.ms)
        assert all(not c.passed for c in r.checks)
    base = hanging.get(gains="paper-hover", controller="baseline", derivative="measurement",
                       q1=HANG, point="tau_x")
    assert base.max_pole_real == pytest.approx(top.real, rel=1e-9)
    assert all(r.stable for r in hanging.select(derivative="error").rows)


# -- pass / fail logic ------------------------------------------------------------------
def test_conditionally_stable_loop_is_judged_on_both_gain_margins():
    req = Requirements()
    ok = req.check(_margins(gain_margin=[0.4, 3.0], gm_frequency=[0.1, 20.0],
                            phase_margin=[60.0], pm_frequency=[2.0], delay_margin=[0.5],
                            dm_frequency=[2.0]), 1.5)
    assert all(c.passed for c in ok)
    v = {c.name: c for c in ok}
    assert v["gain_margin"].value == pytest.approx(20 * math.log10(3.0))
    assert v["gain_reduction_margin"].value == pytest.approx(20 * math.log10(0.4))
    bad = {c.name: c for c in req.check(_margins(gain_margin=[0.6, 3.0],
                                                 gm_frequency=[0.1, 20.0]), 1.5)}
    assert not bad["gain_reduction_margin"].passed
    assert "conditionally stable" in bad["gain_reduction_margin"].reason
    assert bad["gain_margin"].passed
    # Reported only when the reduction margin is not required.
    loose = {c.name: c for c in Requirements(gain_reduction_margin_db=None).check(
        _margins(gain_margin=[0.6, 3.0], gm_frequency=[0.1, 20.0]), 1.5)}
    assert loose["gain_reduction_margin"].passed
    assert "reported only" in loose["gain_reduction_margin"].reason


@pytest.mark.parametrize("kw, ms, failing, text", [
    (dict(gain_margin=[1.8], gm_frequency=[10.0]), 1.2, "gain_margin", "< 6 dB"),
    (dict(phase_margin=[30.0, 120.0], pm_frequency=[1.0, 5.0]), 1.2, "phase_margin",
     "30.00 deg"),
    (dict(delay_margin=[0.015, 0.3], dm_frequency=[80.0, 1.0]), 1.2, "delay_margin",
     "15 ms"),
    (dict(), 2.1, "max_sensitivity", "Ms 2.100 > 2"),
])
def test_each_requirement_fails_alone(kw, ms, failing, text):
    checks = Requirements().check(_margins(**kw), ms)
    failed = [c for c in checks if not c.passed]
    assert [c.name for c in failed] == [failing]
    assert text in failed[0].reason


def test_phase_margin_is_judged_in_magnitude():
    """-50 deg: a 50 deg phase *lead* destabilises; |PM| >= 45 deg passes."""
    c = {x.name: x for x in Requirements().check(
        _margins(phase_margin=[-50.0], pm_frequency=[3.0]), 1.2)}["phase_margin"]
    assert c.passed and c.value == 50.0 and "lead" in c.reason


def test_no_crossover_passes_and_instability_fails_everything():
    assert all(c.passed for c in Requirements().check(_margins(), 1.0))
    checks = Requirements().check(_margins(gain_margin=[5.0], gm_frequency=[1.0]), 1.0,
                                  stable=False, max_pole_real=0.3)
    assert [c.passed for c in checks] == [False] * 6
    assert checks[0].value == 0.3 and "UNSTABLE" in checks[0].reason
    # allmargin's own verdict is used when the caller gives none.
    assert not Requirements().check(_margins(stable=False), 1.0)[0].passed


# -- Requirements validation ------------------------------------------------------------
@pytest.mark.parametrize("kw, match", [
    (dict(gain_margin_db=0.0), r"gain_margin_db = 0.0: must be > 0 dB"),
    (dict(gain_margin_db=-6), r"gain_margin_db = -6: must be > 0 dB"),
    (dict(gain_reduction_margin_db=3.0), r"gain_reduction_margin_db = 3.0: must be < 0 dB"),
    (dict(phase_margin_deg=180.0), r"phase_margin_deg = 180.0: must be in \(0, 180\)"),
    (dict(phase_margin_deg=math.nan), r"phase_margin_deg = nan: must be finite"),
    (dict(max_sensitivity=1.0), r"max_sensitivity = 1.0: must be > 1"),
    (dict(delay_margin_s=-0.01), r"delay_margin_s = -0.01: must be >= 0 s"),
    (dict(delay_margin_s=math.inf), r"delay_margin_s = inf: must be finite"),
    (dict(max_sensitivity="2"), r"max_sensitivity = '2': must be a real number"),
    (dict(phase_margin_deg=True), r"phase_margin_deg = True: must be a real number"),
])
def test_requirements_validation(kw, match):
    with pytest.raises(ValueError, match=match):
        Requirements(**kw)


@given(gm=st.floats(1e-3, 60), gr=st.floats(-60, -1e-3), pm=st.floats(1e-3, 179.9),
       ms=st.floats(1.0001, 10), dm=st.floats(0, 10))
def test_valid_requirements_are_stored_as_floats(gm, gr, pm, ms, dm):
    r = Requirements(gm, gr, pm, ms, dm)
    assert (r.gain_margin_db, r.gain_reduction_margin_db, r.phase_margin_deg,
            r.max_sensitivity, r.delay_margin_s) == (gm, gr, pm, ms, dm)
    assert Requirements(phase_margin_deg=30).phase_margin_deg == 30.0
    assert isinstance(Requirements(phase_margin_deg=30).phase_margin_deg, float)


# -- result object ----------------------------------------------------------------------
def test_rows_are_json_and_the_helpers_filter(hanging, level):
    rows = hanging.to_rows()
    assert len(rows) == 2 * 3 * 2 * 7
    text = json.dumps(rows, allow_nan=False)
    assert '"inf"' in text
    assert rows[0]["checks"]["phase_margin"]["limit"] == 45.0
    fails = hanging.failures()
    assert len(fails) == sum(not r.passed for r in hanging)
    assert all(not r.passed for r in fails)
    counts = hanging.failure_counts()
    assert counts["stable"] == 42
    ms_fail = hanging.select(failing="max_sensitivity", stable=True)
    assert {r.point for r in ms_fail} == {"ax"}
    assert {r.gains for r in ms_fail} == {"paper-force"}
    table = hanging.table()
    assert len(table.splitlines()) == len(hanging) + 3
    assert "UNSTABLE (max Re +0.205)" in table
    with pytest.raises(KeyError):
        level.get(gains="paper-hover", controller="dob", derivative="error", q1=HANG,
                  point="ax")
    assert len(level) == 21 and all(r.q1 == 0.0 for r in level)


def test_survey_validation():
    with pytest.raises(ValueError, match="unknown gain preset"):
        margin_survey(gains=("table-9",))
    with pytest.raises(ValueError, match="controllers: 'pid' is not one of"):
        margin_survey(controllers=("pid",))
    with pytest.raises(ValueError, match="points: 'tau_w' is not one of"):
        margin_survey(points=("tau_w",))
    with pytest.raises(ValueError, match="derivatives: need at least one"):
        margin_survey(derivatives=())
    with pytest.raises(ValueError, match="q1s"):
        margin_survey(q1s=(math.nan,))
    custom = dataclasses.replace(gains_preset("paper-hover"), kp_z=4.0)
    s = margin_survey(gains=(custom,), controllers=("baseline",), derivatives=("error",),
                      q1s=(HANG,), points=("az",))
    # s^3 + 18 s^2 + 4 s + 10: reduction margin 10/(18*4)
    assert s.rows[0].gains == "gains[0]"
    assert s.rows[0].gm_reduction_db == pytest.approx(20 * math.log10(10 / 72), rel=1e-7)


# -- MIMO disk margin -------------------------------------------------------------------
def test_mimo_margin_of_a_decoupled_loop_is_the_worst_siso_margin():
    L1, L2 = control.tf(4, [1, 2, 0]), control.tf(2, [1, 3, 1])
    r = mimo_disk_margins(control.append(control.ss(L1), control.ss(L2)))
    siso = [allmargin(L).disk_margin for L in (L1, L2)]
    assert r.stable
    np.testing.assert_allclose(r.loop_alpha, siso, rtol=1e-7)
    assert r.alpha_unstructured == pytest.approx(min(siso), rel=1e-7)
    assert r.alpha_scaled == pytest.approx(min(siso), rel=1e-7)


def test_mimo_margin_of_the_spinning_satellite():
    """Doyle's example: each loop alone has alpha = 2, together about 0.1.

    For two complex scalar blocks mu equals its D-scaled bound and equals
    max over Q = diag(1, e^{j theta}) of rho(QM): brute force over theta and omega.
    """
    a = 10.0
    A, C = np.array([[0, a], [-a, 0]]), np.array([[1, a], [-a, 1]])
    r = mimo_disk_margins(control.ss(A, np.eye(2), C, np.zeros((2, 2))))
    np.testing.assert_allclose(r.loop_alpha, [2.0, 2.0], rtol=1e-9)
    theta = np.linspace(0, 2 * np.pi, 1441)
    Q = np.exp(1j * theta)
    mu = 0.0
    for w in np.geomspace(0.005, 0.5, 301):
        M = np.linalg.inv(np.eye(2) + C @ np.linalg.inv(1j * w * np.eye(2) - A)) \
            - 0.5 * np.eye(2)
        QM = np.stack([M[0] * np.ones_like(Q)[:, None], M[1] * Q[:, None]], axis=1)
        mu = max(mu, float(np.abs(np.linalg.eigvals(QM)).max()))
    assert 1 / r.alpha_scaled >= mu * (1 - 1e-9)           # an upper bound on mu
    assert r.alpha_scaled == pytest.approx(1 / mu, rel=1e-4)
    assert r.alpha_unstructured <= r.alpha_scaled * (1 + 1e-12)


@pytest.mark.parametrize("q1", [HANG, 0.0])
def test_vehicle_mimo_margin_is_below_every_loop_at_a_time_margin(hanging, level, q1):
    s = hanging if q1 == HANG else level
    r = mimo_disk_margins(q1=q1)
    loops = [s.get(gains="paper-hover", controller="dob", derivative="error", q1=q1,
                   point=p) for p in PLANT_INPUT_POINTS]
    # The diagonal of the multiloop S is each loop's S with the others closed.
    np.testing.assert_allclose(r.loop_alpha, [x.disk_alpha for x in loops], rtol=1e-6)
    assert r.alpha_unstructured <= r.alpha_scaled * (1 + 1e-12)
    assert r.alpha_scaled <= min(r.loop_alpha) * (1 + 1e-12)
    assert r.alpha <= min(x.disk_alpha for x in loops) * (1 + 1e-6)
    (lo, hi), phase = r.disk()
    assert lo < 0 < hi and 0 < phase < 90


def test_mimo_margin_reports_slycot_and_instability():
    r = mimo_disk_margins(scaled=False, points=("tau_x", "tau_y"))
    assert r.alpha_scaled is None and r.alpha == r.alpha_unstructured
    if control.exception.slycot_check():  # pragma: no cover - slycot not in the venv
        assert r.alpha_mu is not None and r.alpha_mu >= r.alpha_unstructured * (1 - 1e-6)
    else:
        assert r.alpha_mu is None and "slycot is not installed" in r.note
    bad = mimo_disk_margins(config=ControllerConfig(derivative="measurement"))
    assert not bad.stable and bad.alpha == 0 and "unstable" in bad.note
    assert "UNSTABLE" in bad.summary()
    with pytest.raises(ValueError, match="each point at most once"):
        mimo_disk_margins(points=("tau_x", "tau_x"))
    with pytest.raises(ValueError, match="must be square"):
        mimo_disk_margins(control.ss(np.zeros((1, 1)), np.ones((1, 2)), np.ones((1, 1)),
                                     np.zeros((1, 2))))


def test_doctests():
    assert doctest.testmod(survey, optionflags=doctest.ELLIPSIS).failed == 0


def test_the_loop_handed_to_slycot_closes_to_the_same_sensitivity(monkeypatch):
    """The L given to control.disk_margins (slycot path) has (I + L)^-1 = I + G."""
    seen = {}

    def fake(L, omega, skew):
        seen["L"] = L
        return 1.0, "fake"

    monkeypatch.setattr(survey, "_slycot_alpha", fake)
    r = mimo_disk_margins(q1=-math.pi / 4, scaled=False)
    assert r.alpha_mu == 1.0 and r.note == "fake"
    L = seen["L"]
    for w in (0.3, 0.746, 7.0, 150.0):
        k = int(np.argmin(np.abs(r.omega - w)))
        Lw = control.frequency_response(L, [r.omega[k]]).complex[:, :, 0]
        S = np.linalg.inv(np.eye(4) + Lw)
        np.testing.assert_allclose(np.abs(np.diag(S) - 0.5), r.loop_magnitude[k], rtol=1e-7)
        assert np.linalg.svd(S - 0.5 * np.eye(4), compute_uv=False)[0] == pytest.approx(
            r.sigma_max[k], rel=1e-7)


def test_survey_rows_agree_with_allmargin_on_loop_transfer():
    # Two formulations of the same loop: the survey takes every point's loop from one
    # closed loop (factored transfer functions); here each loop is built on its own with
    # loop_transfer and measured by allmargin, M_s by loop_sensitivities (1e-6 dB/deg).
    from qarm_ctrl.analysis import loop_sensitivities
    from qarm_ctrl.controller.loops import loop_transfer
    from qarm_ctrl.requirements import _one_sided, db

    s = margin_survey(gains=("paper-hover",), controllers=("baseline", "dob"),
                      derivatives=("error",), q1s=(-math.pi / 2,), points=("tau_y", "ax", "T"))
    assert len(s) == 6
    for r in s:
        L = loop_transfer(r.point, controller=r.controller, q1=r.q1)
        m = allmargin(L)
        up, _, lo, _ = _one_sided(m)
        assert r.stable == m.stable
        for mine, theirs in ((r.gm_increase_db, db(up)), (r.gm_reduction_db, db(lo)),
                             (abs(r.pm_deg), abs(m.binding_phase_margin))):
            assert (math.isinf(mine) and mine == theirs) or abs(mine - theirs) < 1e-6
        assert math.isclose(r.dm_s, m.binding_delay_margin, rel_tol=1e-6)
        ms = loop_sensitivities(r.point, controller=r.controller, q1=r.q1).Ms
        assert math.isclose(r.ms, ms, rel_tol=1e-6)


# --------------------------------------------------------------------------------------
# The MIMO disk margin of a sampled design
# --------------------------------------------------------------------------------------
def _sampled_sensitivity_by_hand(design, q1: float, dt: float):
    """(A, B, C, D) of one 500 Hz tick of the sampled closed loop, written here from
    python-control's sample_system (ZOH) of the vehicle and of the controller blocks
    and the command law's static linearisation: state [vehicle, position PID, attitude
    blocks], input the disturbances at T, tau_x, tau_y, tau_z, output the four commands
    (G = u_c <- d, so S = I + G)."""
    from qarm_ctrl.linear.linearize import linearize_hover

    ctrl = design.controller_blocks()
    P = control.sample_system(linearize_hover(design.params, q1=q1, joint="locked"), dt,
                              "zoh")
    O = control.sample_system(ctrl.outer, dt, "zoh")
    inner = control.sample_system(ctrl.inner, dt, "zoh")
    cmd = ctrl.command_linear
    cuts = np.cumsum([0, P.nstates, O.nstates, inner.nstates])

    def vec(names, env):
        return np.array([env.get(s, 0.0) for s in names])

    def step(s, dis):
        xp, xo, xi = (s[cuts[i]:cuts[i + 1]] for i in range(3))
        env = dict(zip(P.output_labels, P.C @ xp, strict=True))
        u = vec(O.input_labels, env)
        held = dict(zip(O.output_labels, O.C @ xo + O.D @ u, strict=True))
        env.update({k[:-2]: v for k, v in held.items()})      # ax = ax_d (no dis there)
        xo = O.A @ xo + O.B @ u
        env.update(zip(cmd.output_labels, cmd.D @ vec(cmd.input_labels, env), strict=True))
        u = vec(inner.input_labels, env)
        env.update(zip(inner.output_labels, inner.C @ xi + inner.D @ u, strict=True))
        xi = inner.A @ xi + inner.B @ u
        cmds = vec(("T_cmd", "tau_x_cmd", "tau_y_cmd", "tau_z_cmd"), env)
        env.update(zip(("T", "tau_x", "tau_y", "tau_z"), cmds + dis, strict=True))
        xp = P.A @ xp + P.B @ vec(P.input_labels, env)
        return np.concatenate([xp, xo, xi]), cmds

    n = cuts[-1]
    cols = [step(e, np.zeros(4)) for e in np.eye(n)]
    dcols = [step(np.zeros(n), e) for e in np.eye(4)]
    A = np.column_stack([c[0] for c in cols])
    C = np.column_stack([c[1] for c in cols])
    B = np.column_stack([c[0] for c in dcols])
    D = np.column_stack([c[1] for c in dcols])
    return A, B, C, D


@pytest.mark.filterwarnings("ignore:divide by zero", "ignore:invalid value")
def test_mimo_disk_margin_of_a_sampled_design_is_its_discrete_loops():
    """500 Hz, arm hanging: mimo_disk_margins(design=) of the sampled design against
    the discrete loop assembled here from sample_system (ZOH) of the pieces: the
    unstructured alpha is 1/sup sigma_max(S - I/2) on the unit circle (a dense grid of
    40,000 frequencies to pi/T, and 2,001 across +-1 % of the reported peak, can only
    miss it from below: within 1e-6), the
    loop-at-a-time alphas are allmargin's disk margins of the design's discrete loops
    (1e-7), and the continuous design's differ (the hold moves the attitude peaks to
    pi/T)."""
    from qarm_ctrl.design import Design

    hover = Design.paper("hover")
    d = hover.replace("digital.attitude_rate", 500.0)
    r = mimo_disk_margins(design=d)
    assert r.stable and r.alpha_mu is None
    A, B, C, D = _sampled_sensitivity_by_hand(d, -math.pi / 2, 0.002)
    assert np.abs(np.linalg.eigvals(A)).max() < 1.0
    f = r.frequency_unstructured
    w = np.concatenate([np.geomspace(1e-3, math.pi / 0.002, 20_001),
                        np.linspace(1.0, math.pi / 0.002, 20_001),
                        np.linspace(0.99 * f, 1.01 * f, 2_001)])
    z = np.exp(1j * w * 0.002)
    X = np.linalg.solve(z[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(
        B.astype(complex), (z.size, *B.shape)))
    M = C @ X + D + 0.5 * np.eye(4)                     # S - I/2 = I + G - I/2
    sup = np.linalg.svd(M, compute_uv=False)[:, 0].max()
    assert r.alpha_unstructured <= 1.0 / sup * (1 + 1e-9)
    assert r.alpha_unstructured == pytest.approx(1.0 / sup, rel=1e-6)
    for p, a in zip(r.points, r.loop_alpha, strict=True):
        assert a == pytest.approx(allmargin(d.loop(p)).disk_margin, abs=1e-7), p
    cont = mimo_disk_margins(design=hover)
    assert cont.loop_alpha[1] > 1.8 > 1.0 > r.loop_alpha[1]


@pytest.mark.filterwarnings("ignore:divide by zero", "ignore:invalid value")
def test_mimo_disk_margin_of_a_multirate_design_is_of_its_lifted_loop():
    """500/125 Hz: the loop lifted over the 4-tick period, 16 channels (each point's
    disturbance at each tick); its verdict is the lifted closed loop's, and the
    simultaneous unstructured bound is below every point's exact periodic disk margin
    (a perturbation of one loop at every tick is one of the perturbations it covers)."""
    from qarm_ctrl.design import Design

    d = Design.paper("hover").replace("digital.attitude_rate", 500.0,
                                      "digital.position_rate", 125.0)
    r = mimo_disk_margins(design=d, scaled=False)
    assert len(r.points) == 16 and r.points[:2] == ("T@0", "tau_x@0")
    rho = np.abs(np.linalg.eigvals(np.asarray(d.closed_loop().A))).max()
    assert r.stable and np.abs(r.closed_loop_poles).max() == pytest.approx(rho, rel=1e-9)
    exact = d.margins()
    assert r.alpha_unstructured < min(exact[p].disk_margin for p in PLANT_INPUT_POINTS)
    assert "lifted" in r.note and "lifted" in r.label
