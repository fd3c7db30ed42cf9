"""Sensitivities, disturbance and noise responses against independent references.

References: the closed loop with every point closed (a second interconnection, not
the opened one the module evaluates), python-control's own frequency response,
H-infinity norm (Hamiltonian bisection), margins and gang of four, the repository's
``allmargin``, and static and asymptotic values derived by hand in each test.
"""

import doctest
import math

import control
import numpy as np
import pytest
from scipy import integrate

from qarm_ctrl import gains_preset
from qarm_ctrl.analysis import margins, sensitivity
from qarm_ctrl.analysis.sensitivity import (
    LOOP_OUTPUTS,
    disturbance_responses,
    loop_sensitivities,
    noise_sensitivity,
    sensitivity_table,
)
from qarm_ctrl.controller.blocks import ControllerConfig, paper_controller
from qarm_ctrl.controller.loops import ANALYSIS_POINTS, closed_loop, loop_transfer
from qarm_ctrl.linear.linearize import linearize_hover

VARIANTS = ("baseline", "dob")
POINTS = tuple(ANALYSIS_POINTS)


@pytest.fixture(scope="module")
def loops():
    return {(v, p): loop_sensitivities(p, controller=v) for v in VARIANTS for p in POINTS}


@pytest.fixture(scope="module")
def table():
    return sensitivity_table()


def _fr(sys, out, inp, omega):
    """python-control's frequency response of one channel (independent evaluation)."""
    sub = sys[sys.output_labels.index(out), sys.input_labels.index(inp)]
    return control.frequency_response(sub, omega).complex.reshape(-1)


def _unit_ss():
    return control.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0]])


def _yaw_inertia(params):
    plant = linearize_hover(params)
    return 1.0 / plant.B[plant.state_labels.index("wz"), plant.input_labels.index("tau_z")]


# -- loop-at-a-time sensitivities -------------------------------------------------------

@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("point", POINTS)
def test_sensitivity_identities(loops, variant, point):
    r = loops[variant, point]
    assert r.stable
    np.testing.assert_allclose(r.S + r.T, 1.0, rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.S * (1 + r.L), 1.0, rtol=0, atol=1e-10)
    # The gang of four belongs to the split L = P C: PS = P S, CS P = T.
    np.testing.assert_allclose(r.PS, r.P * r.S, rtol=1e-12)
    np.testing.assert_allclose(r.CS * r.P, r.T, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(r.P * r.C, r.L, rtol=1e-10)
    assert r.output == LOOP_OUTPUTS[point]


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("point", POINTS)
def test_sensitivity_equals_the_closed_loop_injection(loops, variant, point):
    # Second construction: the loop with *every* point closed, evaluated by
    # python-control.  u_p = u_c + d, so u_p/d = 1 + u_c/d must be S, -u_c/d must
    # be T, and y/d the gang of four's PS.  The module works on the opened loop.
    r = loops[variant, point]
    w = r.omega[::50]
    cl = closed_loop(controller=variant)
    ctrl_side, _ = ANALYSIS_POINTS[point]
    G = _fr(cl, ctrl_side, f"{point}_dis", w)
    np.testing.assert_allclose(1 + G, r.S[::50], rtol=0, atol=1e-9)
    np.testing.assert_allclose(-G, r.T[::50], rtol=0, atol=1e-9)
    PS = _fr(cl, r.output, f"{point}_dis", w)
    scale = np.abs(PS).max()
    assert np.all(np.abs(PS - r.PS[::50]) <= 1e-7 * np.abs(PS) + 1e-12 * scale)
    # and L is loop_transfer's, evaluated by python-control.
    L = loop_transfer(point, controller=variant)
    np.testing.assert_allclose(r.L[::50], control.frequency_response(L, w).complex.reshape(-1),
                               rtol=1e-9)


def test_gang_of_four_is_python_controls_for_the_split(loops):
    r = loops["dob", "tau_y"]
    w = r.omega[::40]
    g4 = control.gangof4_response(control.frd(r.P[::40], w), control.frd(r.C[::40], w),
                                  omega=w).frdata          # [[T, PS], [CS, S]]
    # (python-control's S is off by ~2e-7 relative where |S| ~ 1e-22: absolute floor.)
    for got, want in ((g4[0, 0], r.T), (g4[0, 1], r.PS), (g4[1, 0], r.CS), (g4[1, 1], r.S)):
        np.testing.assert_allclose(got, want[::40], rtol=1e-10,
                                   atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("point", POINTS)
def test_peaks_are_the_hinf_norms(loops, variant, point):
    # python-control's Hamiltonian bisection (scipy method) on state-space S and T.
    # Its value can fall *below* a modulus that is attained: for ax with the observer,
    # 1.0419540 against |S(j w_Ms)| = 1.0419580 (3.8e-6 relative; control 0.10.2,
    # scipy 1.17.1), which a supremum cannot do.  So the refined peak must be within
    # 1e-5 of it, never below it by more than 1e-9, and attained at w_Ms (below).
    r = loops[variant, point]
    L = loop_transfer(point, controller=variant)
    Ms = control.norm(control.feedback(_unit_ss(), L), "inf", method="scipy", tol=1e-10)
    Mt = control.norm(control.feedback(L, 1), "inf", method="scipy", tol=1e-10)
    assert r.Ms == pytest.approx(Ms, rel=1e-5) and r.Ms >= Ms * (1 - 1e-9)
    assert r.Mt == pytest.approx(Mt, rel=1e-5) and r.Mt >= Mt * (1 - 1e-9)
    assert r.Ms >= 1.0 - 1e-12                      # S(inf) = 1 for a strictly proper L
    assert r.Ms >= np.abs(r.S).max() and r.Mt >= np.abs(r.T).max()
    if math.isfinite(r.w_Ms) and r.w_Ms > 0:        # the reported frequency is the peak's
        assert abs(1 / (1 + L(1j * r.w_Ms))) == pytest.approx(r.Ms, rel=1e-9)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("point", POINTS)
def test_guaranteed_margins_hold(loops, variant, point):
    r = loops[variant, point]
    L = loop_transfer(point, controller=variant)
    m = margins.allmargin(L)
    gm, pm, _, _, _, _ = control.stability_margins(L, returnall=True)
    for gms, pms in ((m.gain_margin, m.phase_margin), (np.asarray(gm), np.asarray(pm))):
        for g in gms:
            if g > 1:
                assert g >= r.gain_margin_bound * (1 - 1e-9)
                assert g >= r.mt_gain_margin_bound * (1 - 1e-9)
            elif g < 1:
                assert g <= r.gain_reduction_bound * (1 + 1e-9)
        for p in pms:                       # |1 + L| = 2 sin(|PM|/2) at a gain crossover
            assert abs(p) >= r.phase_margin_bound - 1e-7
            assert abs(p) >= r.mt_phase_margin_bound - 1e-7
    # Disk margin with skew 1 is 1/||S||inf (the margins module's own peak search).
    assert margins.allmargin(L, skew=1.0).disk_margin == pytest.approx(1 / r.Ms, rel=1e-6)


def test_bounds_of_a_known_peak():
    r = loop_sensitivities("ax", controller="baseline")
    assert r.gain_margin_bound == pytest.approx(r.Ms / (r.Ms - 1))
    assert r.phase_margin_bound == pytest.approx(math.degrees(2 * math.asin(1 / (2 * r.Ms))))
    # Torque points: |S| < 1 at every finite frequency (PD on an inertia, kd^2 > 2 kp J),
    # so Ms = 1 is reached as omega -> inf and guarantees PM >= 60 deg.
    r = loop_sensitivities("tau_z", controller="baseline")
    assert (r.Ms, r.w_Ms) == (pytest.approx(1.0, abs=1e-12), math.inf)
    assert r.phase_margin_bound == pytest.approx(60.0)


def test_altitude_loop_peak_is_at_its_lightly_damped_pair(loops):
    # T and az break the same (z) loop; its peak sits at the 0.746 rad/s pair.
    a, b = loops["baseline", "T"], loops["baseline", "az"]
    assert a.Ms == pytest.approx(b.Ms, rel=1e-9) and a.Mt == pytest.approx(b.Mt, rel=1e-9)
    assert a.w_Ms == pytest.approx(0.746, abs=5e-3)


# -- the table and the unstable placement ---------------------------------------------

def test_measurement_derivative_is_reported_unstable(table):
    # Table 3 with the derivative on the measurement: a pair near +0.2 +/- 2.2j.
    for c in ("baseline", "dob", "dob+feedforward"):
        for p in POINTS:
            row = table.get("paper-hover", "measurement", c, p)
            assert not row.stable and row.unstable_poles == 2
            assert row.max_pole_real == pytest.approx(0.2, abs=0.01)
            assert math.isnan(row.Ms) and math.isnan(row.Mt)
            assert math.isnan(row.phase_margin_bound)
    assert table.get("paper-force", "measurement", "baseline", "ax").unstable_poles == 4
    assert "UNSTABLE: 2 closed-loop poles" in table.table()
    r = loop_sensitivities("tau_y", config=ControllerConfig(derivative="measurement"))
    assert not r.stable and math.isnan(r.Ms) and np.all(np.isfinite(r.S))


def test_table_rows_are_the_loop_sensitivities(table, loops):
    for v in VARIANTS:
        for p in POINTS:
            row = table.get("paper-hover", "error", v, p)
            assert row.stable
            assert row.Ms == loops[v, p].Ms and row.Mt == loops[v, p].Mt
    # Table 4's ki_x = 10 costs the x loop robustness (Ms 1.04 -> 2.55).
    assert table.get("paper-force", "error", "dob", "ax").Ms > 2.0
    assert table.get("paper-hover", "error", "dob", "ax").Ms < 1.1
    with pytest.raises(KeyError, match="no row"):
        table.get("paper-hover", "error", "dob", "tau_q")


# -- disturbance responses -------------------------------------------------------------

@pytest.fixture(scope="module")
def disturbances():
    return disturbance_responses(
        controllers=("baseline", "dob", "dob+feedforward"),
        channels=sensitivity.DISTURBANCE_CHANNELS + (("tau_z_dis", "tau_z_cmd"),))


def test_static_gains_by_hand(disturbances, params):
    # At rest every integrator input is zero: no position error, no angular
    # acceleration (net plant torque 0).  A constant torque is then cancelled by the
    # command and leaves no tilt; a constant force is held by tilting the thrust,
    # theta = -F_x/(m g), phi = +F_y/(m g), m the total mass (module notes).
    mg = params.m_total * params.g
    r = disturbances
    for c in r.controllers:
        assert r.stable[list(r.controllers).index(c)]
        for inp, out in (("tau_y_dis", "theta"), ("tau_y_dis", "x"), ("tau_x_dis", "phi"),
                         ("tau_x_dis", "y"), ("tau_z_dis", "psi"), ("fe_x", "x"),
                         ("fe_y", "y")):
            assert abs(r.dc(c, inp, out)) < 1e-12
        assert r.dc(c, "fe_x", "theta") == pytest.approx(-1 / mg, rel=1e-9)
        assert r.dc(c, "fe_y", "phi") == pytest.approx(1 / mg, rel=1e-9)
        assert r.dc(c, "tau_z_dis", "tau_z_cmd") == pytest.approx(-1.0, rel=1e-9)
    assert "rad/(N m)" in r.units and "m/N" in r.units
    assert "tau_y_dis" in r.table() and "-0.06071" in r.table()


@pytest.mark.parametrize("preset", ["paper-hover", "paper-force"])
def test_zero_at_the_origin_with_the_hand_slopes(params, preset):
    # Quasi-static position loop: ki * integral(y) balances the force's net acceleration
    # F/m (the torque command cancels the force's moment, whose translational part is
    # included in F/m), so y ~ s F / (ki_y m) as s -> 0; likewise x.  Yaw, arm hanging
    # (decoupled, J s^2 psi = tau + d): psi ~ s d / ki_psi; with the observer the
    # command is (s+g)/s tau_des - g J_n wz, so psi ~ s^2 d / (g ki_psi).
    gains = gains_preset(preset)
    m = params.m_total
    w = np.array([1e-7, 1e-6])
    s = 1j * w
    r = disturbance_responses(gains=gains, controllers=("baseline", "dob"), omega=w)
    for c in r.controllers:
        np.testing.assert_allclose(r.get(c, "fe_y", "y"), s / (gains.ki_y * m), rtol=1e-4)
        np.testing.assert_allclose(r.get(c, "fe_x", "x"), s / (gains.ki_x * m), rtol=1e-4)
    np.testing.assert_allclose(r.get("baseline", "tau_z_dis", "psi"), s / gains.ki_psi,
                               rtol=1e-4)
    # (At 1e-7 rad/s |psi/d| ~ 1e-13 is at the solve's round-off floor: use 1e-6 only.)
    np.testing.assert_allclose(r.get("dob", "tau_z_dis", "psi")[1],
                               s[1] ** 2 / (gains.g_3 * gains.ki_psi), rtol=1e-4)


def test_the_yaw_integrator_absorbs_the_disturbance(params):
    # The static state under a unit tau_z_dis: without the observer the attitude
    # integrator holds ki_psi * int(e) = -1, with it the observer holds the torque
    # and the integrator returns to zero.
    for variant, expected in (("baseline", -1 / gains_preset("paper-hover").ki_psi),
                              ("dob", 0.0)):
        cl = closed_loop(params, controller=variant)
        x = -np.linalg.solve(cl.A, cl.B[:, cl.input_labels.index("tau_z_dis")])
        assert x[cl.state_labels.index("inner_attitude_pid_int_epsi")] == pytest.approx(
            expected, abs=1e-9)


def test_observer_reduces_the_torque_response_by_one_minus_q(disturbances):
    # Paper: with G = G_n the observer multiplies the disturbance response by 1 - Q.
    # Yaw with the arm hanging is nominal to 1.2e-5 (J = 0.1000012 vs J_n = 0.1):
    # the ratio is 1 - Q everywhere on the grid; pitch and roll (J/J_n = 1.2, 1.28)
    # keep it in magnitude at low frequency.
    r = disturbances
    w = r.omega
    gains = gains_preset("paper-hover")
    for axis, inp, out, g, tol in (("yaw", "tau_z_dis", "psi", gains.g_3, 1e-7),
                                   ("pitch", "tau_y_dis", "theta", gains.g_2, 1e-3),
                                   ("roll", "tau_x_dis", "phi", gains.g_1, 1e-3)):
        ratio = r.get("dob", inp, out) / r.get("baseline", inp, out)
        one_minus_q = 1j * w / (1j * w + g)
        low = w <= 1.0
        if axis == "yaw":
            np.testing.assert_allclose(ratio, one_minus_q, rtol=tol)
        assert np.all(np.abs(np.abs(ratio[low]) / np.abs(one_minus_q[low]) - 1) < tol), axis
    assert r.peak("dob", "tau_y_dis", "theta")[0] < 0.3 * r.peak("baseline", "tau_y_dis",
                                                                   "theta")[0]


# -- noise sensitivity -----------------------------------------------------------------

@pytest.mark.parametrize("derivative", ["error", "measurement"])
def test_noise_high_frequency_asymptotes_by_hand(params, derivative):
    # The plant is strictly proper, so at high frequency only the controller's static
    # paths remain (derivation in NoiseSensitivity.high_frequency_gain).
    g_ = gains_preset("paper-hover")
    cfg = ControllerConfig(derivative=derivative)
    tau_f = cfg.derivative_filter
    w = np.array([1e5, 1e6])
    r = noise_sensitivity(config=cfg, omega=w)
    assert r.controllers == ("baseline", "dob")
    J_n = (params.I_x, params.I_y, params.I_z)
    bw = (g_.g_1, g_.g_2, g_.g_3)
    kd = (g_.kd_phi, g_.kd_theta, g_.kd_psi)
    kp = (g_.kp_phi, g_.kp_theta, g_.kp_psi)
    on_error = derivative == "error"
    ref_x = g_.kp_theta + (g_.kd_theta / tau_f if on_error else 0.0)
    ref_y = g_.kp_phi + (g_.kd_phi / tau_f if on_error else 0.0)
    for k, observer in enumerate((False, True)):
        hand = [-(kd[a] + (bw[a] * J_n[a] if observer else 0.0)) for a in range(3)]
        hand += [-kp[a] for a in range(3)]
        hand += [g_.kd_y / params.g * ref_y, -g_.kd_x / params.g * ref_x]
        np.testing.assert_allclose(r.high_frequency_gain[k], hand, rtol=1e-12)
        # ... and the response tends to it (1/omega corrections: < 1e-3 at 1e6 rad/s).
        np.testing.assert_allclose(r.response[k, :, -1], hand, rtol=1e-3)
    # The observer adds exactly g J_n per rad/s of gyro noise.
    np.testing.assert_allclose(r.high_frequency_gain[1, :3] - r.high_frequency_gain[0, :3],
                               [-b * j for b, j in zip(bw, J_n, strict=True)], rtol=1e-12)
    assert np.all(r.stable) == on_error


def _yaw_noise_tf(params, observer):
    """tau_z_cmd <- wz_noise of the decoupled yaw axis, by hand (derivative on the error,
    psi_ref = 0): tau_des = -(kp + ki/s) psi - kd (wz + n); with the observer
    tau_cmd = (s+g)/s tau_des - g J_n (wz + n); plant J s wz = tau_cmd."""
    g_ = gains_preset("paper-hover")
    s = control.tf("s")
    J = _yaw_inertia(params)
    K = g_.kp_psi + g_.ki_psi / s
    if not observer:
        return -g_.kd_psi * J * s ** 3 / (J * s ** 3 + g_.kd_psi * s ** 2 + g_.kp_psi * s
                                         + g_.ki_psi)
    g, Jn = g_.g_3, params.I_z
    a = (s + g) / s * (K / s + g_.kd_psi) + g * Jn
    b = (s + g) / s * g_.kd_psi + g * Jn
    return control.minreal(-b * J * s / (J * s + a), verbose=False)


def test_noise_response_and_rms_against_the_hand_yaw_loop(params):
    r = noise_sensitivity(channels=[("wz_noise", "tau_z_cmd")])
    density, bandwidth = math.radians(0.005), 100.0           # rad/s/sqrt(Hz), Hz
    rms = r.rms(density, bandwidth)
    for k, observer in enumerate((False, True)):
        G = _yaw_noise_tf(params, observer)
        # (rtol 1e-5: below 1e-2 rad/s, where |G| ~ kd J w^3/ki is 1e-9 of its peak,
        # the two evaluations agree to ~1.5e-6, the round-off of either.)
        np.testing.assert_allclose(r.response[k, 0], G(1j * r.omega), rtol=1e-5)
        # sigma^2 = n^2 * int_0^B |G(j 2 pi f)|^2 df, by adaptive quadrature.
        power, _ = integrate.quad(lambda f, G=G: abs(G(2j * math.pi * f)) ** 2, 0, bandwidth,
                                  limit=200, epsrel=1e-10)
        assert rms[k, 0] == pytest.approx(density * math.sqrt(power), rel=1e-4)
    assert rms[1, 0] > rms[0, 0]
    np.testing.assert_allclose(r.rms(2 * density, bandwidth), 2 * rms, rtol=1e-12)


def test_unstable_noise_rms_is_nan():
    r = noise_sensitivity(config=ControllerConfig(derivative="measurement"),
                          omega=[1.0, 10.0])
    assert not r.stable.any()
    assert np.all(np.isnan(r.rms(1e-4, 50.0))) and np.all(np.isnan(r.peak_gain))
    assert np.all(np.isfinite(r.high_frequency_gain))
    assert "closed loop not stable" in r.table()


# -- validation, immutability, doctests --------------------------------------------------

def test_input_validation():
    with pytest.raises(ValueError, match="omega: must hold at least 2"):
        loop_sensitivities("tau_y", omega=[1.0])
    with pytest.raises(ValueError, match="omega: must hold at least 2 finite, positive"):
        disturbance_responses(omega=[0.0, 1.0])
    with pytest.raises(ValueError, match="controller = 'mpc'"):
        noise_sensitivity(controller="mpc")
    with pytest.raises(ValueError, match="point = 'tau_q'"):
        loop_sensitivities("tau_q")
    with pytest.raises(ValueError, match="no output 'ee_q'"):
        loop_sensitivities("tau_y", output="ee_q")
    with pytest.raises(ValueError, match="no input 'tau_q_dis'"):
        disturbance_responses(channels=[("tau_q_dis", "theta")])
    r = noise_sensitivity(omega=[1.0, 2.0])
    with pytest.raises(ValueError, match="density"):
        r.rms(-1.0, 10.0)
    with pytest.raises(ValueError, match="bandwidth"):
        r.rms(1.0, 0.0)
    with pytest.raises(KeyError, match="no channel"):
        disturbance_responses(omega=[1.0, 2.0], controllers=("dob",)).get("dob", "fe_z", "x")


def test_results_are_frozen(loops):
    r = loops["dob", "tau_y"]
    with pytest.raises(ValueError):
        r.S[0] = 0.0
    with pytest.raises(AttributeError):
        r.Ms = 0.0


def test_doctests():
    result = doctest.testmod(sensitivity, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0 and result.attempted > 0


def test_paper_controller_shared(params):
    # The analysis studies the blocks paper_controller builds (one definition).
    ctrl = paper_controller(params, variant="dob")
    L = loop_transfer("tau_y", ctrl=ctrl)
    r = loop_sensitivities("tau_y", params=params, controller="dob", omega=[0.5, 5.0])
    np.testing.assert_allclose(r.L, control.frequency_response(L, r.omega).complex.reshape(-1),
                               rtol=1e-10)
