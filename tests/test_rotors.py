"""Rotor dynamics (docs/assumptions.md §19): a first-order speed lag per rotor, in the
nonlinear loop (both engines) and in the linearisation, so that margins include it."""

import math
import tomllib
from importlib import resources

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from qarm_ctrl import closed_loop
from qarm_ctrl.analysis.margins import allmargin
from qarm_ctrl.controller.blocks import paper_controller
from qarm_ctrl.controller.loops import loop_transfer
from qarm_ctrl.controller.wiring import closed_loop_wiring
from qarm_ctrl.design import Design
from qarm_ctrl.linear.linearize import linearize_hover, linearize_rotors
from qarm_ctrl.model.rotors import rotor_iosys
from qarm_ctrl.params import PARAMS_PRESETS, QuadArmParams, params_preset
from qarm_ctrl.simulation import simulate

TAU = 0.025                       # the realistic set's value
LAG = QuadArmParams(tau_m=TAU)


def test_thrust_after_a_speed_step_is_the_first_order_response():
    # Analytic: omega_i(t) = w0_i + (w1_i - w0_i)(1 - exp(-t/tau)), T = k_T sum omega_i^2,
    # tau_y = d k_T (omega_3^2 - omega_1^2); integrated here by solve_ivp at 1e-13.
    p = LAG
    w0 = np.full(4, p.hover_rotor_speed)
    w1 = w0 + np.array([40.0, -15.0, 25.0, 5.0])
    t = np.linspace(0.0, 5 * TAU, 201)
    resp = control.input_output_response(
        rotor_iosys(p), t, np.tile(w1[:, None], (1, t.size)), w0,
        solve_ivp_kwargs={"rtol": 1e-13, "atol": 1e-10})
    w = w0[:, None] + (w1 - w0)[:, None] * (1.0 - np.exp(-t / TAU))[None, :]
    T_exact = p.k_T * np.sum(w * w, axis=0)
    tau_y_exact = p.d * p.k_T * (w[2] ** 2 - w[0] ** 2)
    T = resp.outputs[0]
    assert np.max(np.abs(T - T_exact)) <= 1e-9 * np.max(T_exact)
    assert np.max(np.abs(resp.outputs[2] - tau_y_exact)) <= 1e-9 * np.max(np.abs(tau_y_exact))
    np.testing.assert_allclose(resp.outputs[4:], w, rtol=1e-11)


def test_linearised_rotors_are_a_first_order_lag_on_every_channel():
    for q1 in (-math.pi / 2, 0.0):
        R = linearize_rotors(LAG, q1=q1)
        for s in 1j * np.array([0.1, 10.0, 40.0, 1e3]):
            np.testing.assert_allclose(R(s), np.eye(4) / (TAU * s + 1.0), atol=1e-12)
    G = linearize_hover(LAG, rotors=True)
    G0 = linearize_hover(QuadArmParams())
    assert G.nstates == G0.nstates + 4 and G.input_labels == G0.input_labels
    # The plant with its actuators: G_rot(s) = G(s) / (tau s + 1) on the wrench inputs.
    rows = [G.output_labels.index(o) for o in G0.output_labels]
    for s in 1j * np.array([0.3, 7.0, 90.0]):
        H, H0 = G(s)[rows, :4], G0(s)[:, :4]
        np.testing.assert_allclose(H, H0 / (TAU * s + 1.0), atol=1e-9 * np.max(np.abs(H0)))
    poles = np.sort_complex(G.poles())
    assert np.sum(np.isclose(poles, -1.0 / TAU, atol=1e-6)) == 4
    assert linearize_hover(QuadArmParams(), rotors=True).nstates == G0.nstates


def test_without_lag_there_is_no_rotor_block():
    # tau_m = 0 (the default) is today's instantaneous model: the same blocks.
    ctrl = paper_controller()
    for plant in ("linear", "nonlinear"):
        names = [b.name for b in closed_loop_wiring(ctrl, plant=plant).blocks]
        assert "rotors" not in names
        lagged = [b.name for b in closed_loop_wiring(paper_controller(LAG), plant=plant).blocks]
        assert lagged == names[:-7] + ["rotors"] + names[-7:]   # before the analysis points


def _crossover(L0, tau):
    """The hand calculation: L = L0 / (tau s + 1); its gain crossover and phase margin."""
    m0 = allmargin(L0)
    wc0 = float(m0.pm_frequency[0])
    wc = brentq(lambda w: abs(L0(1j * w) / (1 + 1j * w * tau)) - 1.0, 0.2 * wc0, wc0)
    pm = 180.0 + math.degrees(np.angle(L0(1j * wc) / (1 + 1j * wc * tau)))
    return m0, wc, pm


@pytest.mark.parametrize("point", ["T", "tau_y"])
def test_margins_fall_as_the_added_pole_predicts(point):
    L0 = loop_transfer(point, controller="baseline")
    # The loop broken at a wrench point goes round the rotors: L = L0 / (tau_m s + 1).
    # Exact only where the other wrench channels do not couple into the broken one, as at
    # the default arm angle q1 = -90 deg (hanging): there it holds to round-off.  At
    # q1 = 0 or 45 deg the other (also lagged) channels couple in and the identity is off
    # by 0.3-9 % (measured: T 1.7e-2 and 9.0e-2, tau_y 5.4e-3 and 2.8e-3).
    L = loop_transfer(point, LAG, controller="baseline")
    w = np.logspace(-2, 3, 40)
    np.testing.assert_allclose(L(1j * w) * (1 + 1j * w * TAU), L0(1j * w), rtol=1e-9)
    # Small tau: the phase margin falls by atan(w_c tau) at the unchanged crossover; the
    # crossover moves with the gain, 1/|1 + j w_c tau|, a second-order effect bounded by
    # (w_c tau)^2 rad (measured: 0.0012 deg at T, 0.028 deg at tau_y).
    small = 0.002 if point == "T" else 0.0002
    m0 = allmargin(L0)
    wc0 = float(m0.pm_frequency[0])
    m = allmargin(loop_transfer(point, QuadArmParams(tau_m=small), controller="baseline"))
    expected = float(m0.phase_margin[0]) - math.degrees(math.atan(wc0 * small))
    assert abs(float(m.phase_margin[0]) - expected) < math.degrees((wc0 * small) ** 2)
    # The realistic tau: the crossover moves; the hand calculation follows it.
    m0, wc, pm = _crossover(L0, TAU)
    m = allmargin(L)
    assert abs(float(m.pm_frequency[0]) - wc) < 1e-6 * wc
    assert abs(float(m.phase_margin[0]) - pm) < 1e-5
    assert abs(float(m.delay_margin[0]) - math.radians(pm) / wc) < 1e-8
    # The delay margin falls at T (87.2 -> 70.8 ms).  At tau_y it rises (6.0 -> 10.5 ms):
    # the lag pulls the crossover down from 297 to 88 rad/s faster than it takes phase
    # (PM 102.6 -> 52.9 deg), and DM = PM / w_c.
    assert float(m.delay_margin[0]) < float(m0.delay_margin[0]) or point == "tau_y"
    if point == "tau_y":
        assert float(m.pm_frequency[0]) < 0.5 * wc0 and m.delay_margin[0] > m0.delay_margin[0]
    assert float(m.phase_margin[0]) < float(m0.phase_margin[0]) - 20.0


def test_every_linear_consumer_sees_the_rotors():
    # The matrix assembly (controller/fast.py) and the sensitivity at a closed point
    # go round the rotors like loop_transfer: S = 1/(1 + L) at tau_y.
    from qarm_ctrl.controller.fast import closed_loop_matrices, loop_matrices, point_loops

    ctrl = paper_controller(LAG, variant="dob")
    w = 1j * np.array([0.5, 5.0, 50.0, 300.0])
    for point in ("T", "tau_y", "ax"):
        L = loop_transfer(point, ctrl=ctrl)(w).ravel()
        np.testing.assert_allclose(loop_matrices(point, ctrl).to_statespace()(w).ravel(), L,
                                   rtol=1e-7)
    G = point_loops(closed_loop_matrices(ctrl), ["tau_y"]).to_statespace()(w).ravel()
    np.testing.assert_allclose(1.0 + G, 1.0 / (1.0 + loop_transfer("tau_y", ctrl=ctrl)(w)),
                               rtol=1e-9)


def test_engines_agree_with_rotor_lag():
    kw = dict(controller="dob", params=LAG, duration=2.0, rtol=1e-10, atol=1e-12)
    ref = simulate("torque-step", engine="python-control", **kw)
    fast = simulate("torque-step", engine="fast", **kw)
    for name in ("x", "z"):
        np.testing.assert_allclose(fast[name], ref[name], atol=1e-9)
    for name in ("theta", "tau_y_cmd", "T", "tau_y", "omega_1", "omega_3", "tau_j"):
        np.testing.assert_allclose(fast[name], ref[name], atol=1e-7, rtol=1e-7)
    # The rotors start at the hover trim's speeds (arm hanging: all four equal).
    np.testing.assert_allclose([fast[f"omega_{i}"][0] for i in range(1, 5)],
                               LAG.hover_rotor_speed, rtol=1e-12)


def test_a_sampled_controller_does_not_hold_the_rotors():
    # The rotors are plant: their speeds move between controller samples.
    kw = dict(controller="dob", params=LAG, duration=0.2, output_dt=0.001)
    sampled = simulate("torque-step", sample_time=0.005, **kw)
    continuous = simulate("torque-step", **kw)
    # In the first interval the command is the trim's; in the second it is held while
    # the speeds approach it.
    assert np.ptp(sampled["tau_y_cmd"][5:10]) == 0.0
    assert np.all(np.abs(np.diff(sampled["omega_3"][5:10])) > 1e-3)
    # A 5 ms sample period changes the response by 6.5 % of its peak (measured).
    peak = np.max(np.abs(continuous["theta"]))
    assert np.max(np.abs(sampled["theta"] - continuous["theta"])) < 0.1 * peak


def _mismatch(cl, scenario, inp, amp, controller):
    key = "reference.position" if inp == "x_ref" else "disturbance.torque"
    value = [amp, 0.0, 5.0] if inp == "x_ref" else [0.0, amp, 0.0]
    r = simulate(scenario, controller=controller, params=LAG, duration=15.0,
                 overrides={key: value}, rtol=1e-11, atol=1e-14)
    out = []
    for o in ("x", "theta"):
        sub = cl[cl.output_labels.index(o), cl.input_labels.index(inp)]
        y = control.forced_response(sub, r.t, amp * np.ones_like(r.t)).outputs
        out.append(np.max(np.abs(r[o] - y)) / np.max(np.abs(y)))
    return out


@pytest.mark.parametrize("controller", ["baseline", "dob"])
def test_small_steps_match_the_linear_closed_loop_with_rotor_lag(controller):
    # As tests/test_simulation.py does without lag: within 1e-6 of the peaks.  The
    # lag acts on the speeds, so the wrench is no longer linear in the command
    # (T = k_T sum(omega^2) of lagged speeds); the 1 cm step's derivative kick moves
    # the rotors by +-10 rad/s and leaves a 1.5e-3 residual, falling as amp^2 (the
    # second check).  So: the 0.01 N m torque step as there, and a 0.05 mm step.
    cl = closed_loop(LAG, controller=controller)
    for scenario, inp, amp in (("position-step", "x_ref", 5e-5),
                               ("torque-step", "tau_y_dis", 0.01)):
        assert max(_mismatch(cl, scenario, inp, amp, controller)) < 1e-6
    if controller == "baseline":       # second-order residual: x100 per decade (measured)
        big = _mismatch(cl, "position-step", "x_ref", 1e-3, controller)
        small = _mismatch(cl, "position-step", "x_ref", 1e-4, controller)
        assert all(50.0 < b / s < 200.0 for b, s in zip(big, small, strict=True))


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf")])
def test_bad_tau_m_is_one_clear_error(bad):
    with pytest.raises(ValueError, match=r"tau_m = .*must be"):
        QuadArmParams(tau_m=bad)
    with pytest.raises(ValueError, match=r"params\.tau_m"):
        Design.paper("hover").replace("params.tau_m", bad)


def test_the_realistic_set_names_a_source_for_every_value():
    assert PARAMS_PRESETS == ("paper", "realistic")
    assert params_preset("paper") == QuadArmParams()
    p = QuadArmParams.preset("realistic")
    assert p.tau_m == TAU
    text = (resources.files("qarm_ctrl") / "data" / "params-realistic.toml").read_text("utf-8")
    keys = tomllib.loads(text)
    lines = [ln for ln in text.splitlines() if ln and not ln.startswith("#")]
    assert len(lines) == len(keys)
    for line in lines:
        assert "source:" in line.split("#", 1)[1], line
        assert "datasheet" in line or "paper" in line or "assumption" in line, line
    for key in keys:                          # each added value differs from the paper's
        assert getattr(p, key) != getattr(QuadArmParams(), key)
    with pytest.raises(ValueError, match="unknown parameter set 'fast'.*realistic"):
        params_preset("fast")
