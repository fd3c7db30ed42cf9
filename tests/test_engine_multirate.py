"""The fast engine's multi-rate digital controller (issue 12, item 4) against a second,
independent sampled implementation, and against its own single-rate path.

The reference (:func:`_reference_run`) shares only the definitions of the blocks with the
engine -- the controller's ``control.StateSpace`` blocks, the attitude-command law and
the mixer as python-control systems, the plant's ``plant_iosys`` -- and none of its
machinery: the controller matrices are ``control.sample_system`` (ZOH) of the continuous
blocks at each group's period, the loop is a Python loop over the attitude ticks with
the position PID stepped every N-th tick, and the plant is integrated between the ticks by
``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-11) with the held commands.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from qarm_ctrl.controller.blocks import paper_controller
from qarm_ctrl.controller.config import ControllerConfig
from qarm_ctrl.controller.digital import DigitalConfig
from qarm_ctrl.controller.mixer import mixer_iosys
from qarm_ctrl.controller.start import bumpless_states
from qarm_ctrl.model.kinematics import STATE_NAMES
from qarm_ctrl.model.plant import plant_iosys
from qarm_ctrl.params import QuadArmParams, gains_preset
from qarm_ctrl.simulation.engine import simulate
from qarm_ctrl.simulation.scenarios import load_scenario

#: Agreement of the engine with the reference: 1e-9 of each compared group's peak (the
#: brief asks 1e-6; measured 9e-12 or less on 2026-12-23).
TOL = 1e-9
_IX = {s: k for k, s in enumerate(STATE_NAMES)}


def _scenario_inputs(sc, t):
    """The scenario's signals at t, from its own fields (not the engine's table)."""
    pos, vel = np.asarray(sc.reference_position), np.asarray(sc.reference_velocity)
    f = np.asarray(sc.force_start) + np.asarray(sc.force_rate) * t
    out = {f"{a}_ref": pos[k] + vel[k] * t for k, a in enumerate("xyz")}
    out.update({f"v{a}_ref": vel[k] for k, a in enumerate("xyz")})
    out.update({f"fe_{a}": f[k] for k, a in enumerate("xyz")})
    out["psi_ref"] = sc.reference_psi
    out["ddq1"] = sc.ddq1
    out.update({f"tau_{a}_dis": sc.torque_disturbance[k] for k, a in enumerate("xyz")})
    return out


def _reference_run(scenario, variant, digital, duration):
    """The sampled closed loop stepped by hand: returns (tick times, plant states at the
    ticks, the torque commands applied from each tick)."""
    sc = load_scenario(scenario).replace(duration=duration)
    params = QuadArmParams()
    ctrl = paper_controller(params, gains_preset(sc.gains), variant=variant,
                            config=ControllerConfig(design_q1=sc.q1))
    Ta = 1.0 / digital.rate("attitude")
    N = round(digital.rate("attitude") / digital.rate("position"))
    outer = control.sample_system(ctrl.outer, N * Ta, method="zoh")
    inner = control.sample_system(ctrl.inner, Ta, method="zoh")
    mixer = mixer_iosys(params, saturate=True)
    plant = plant_iosys(params, joint="prescribed")
    x = np.array(sc.initial_state(), dtype=float)
    xo, xi = np.zeros(outer.nstates), np.zeros(inner.nstates)
    if sc.start == "bumpless":
        start = bumpless_states(ctrl, x, _scenario_inputs(sc, 0.0))
        xo, xi = start[ctrl.outer.name].copy(), start[ctrl.inner.name].copy()
    delay = digital.computation_delay
    pos_out = pos_pending = None          # (ax_d, ay_d, az_d) in force / pending
    att_out = att_pending = None          # (T, tau_x, tau_y, tau_z) in force / pending
    n_ticks = int(np.floor(duration / Ta + 1e-9))
    T, Xs, U = [], [], []
    for k in range(n_ticks + 1):
        t = k * Ta
        sig = _scenario_inputs(sc, t)
        sig.update({s: x[_IX[s]] for s in STATE_NAMES})
        if k % N == 0:                    # the position group
            u = np.array([sig[s] for s in ctrl.outer.input_labels])
            y = (outer.C @ xo + outer.D @ u).ravel()
            xo = (outer.A @ xo + outer.B @ u).ravel()
            if delay and pos_pending is not None:
                pos_out, pos_pending = pos_pending, y
            else:
                pos_out = pos_pending = y
        sig.update(dict(zip(("ax", "ay", "az"), pos_out, strict=True)))
        # the attitude group: command law, then the attitude PID + observer (+ ff)
        cmd = np.asarray(ctrl.command.output(t, np.zeros(0),
                                             [sig[s] for s in ctrl.command.input_labels]))
        sig.update(dict(zip(ctrl.command.output_labels, cmd, strict=True)))
        u = np.array([sig[s] for s in ctrl.inner.input_labels])
        tau = (inner.C @ xi + inner.D @ u).ravel()
        xi = (inner.A @ xi + inner.B @ u).ravel()
        y = np.concatenate([[sig["T_cmd"]], tau])
        if delay and att_pending is not None:
            att_out, att_pending = att_pending, y
        else:
            att_out = att_pending = y
        T.append(t)
        Xs.append(x.copy())
        U.append(att_out.copy())
        if k == n_ticks:
            break
        wrench = np.asarray(mixer.output(t, np.zeros(0), att_out))[:4]

        def rhs(tt, xx, wrench=wrench):
            s = _scenario_inputs(sc, tt)
            u = [*wrench, s["ddq1"], s["fe_x"], s["fe_y"], s["fe_z"]]
            u[1] += s["tau_x_dis"]
            u[2] += s["tau_y_dis"]
            u[3] += s["tau_z_dis"]
            return plant.dynamics(tt, xx, np.asarray(u))

        sol = solve_ivp(rhs, (t, t + Ta), x, method="DOP853", rtol=1e-11, atol=1e-13)
        x = sol.y[:, -1]
    return np.array(T), np.array(Xs), np.array(U)


def _compare(r, T, Xs, U):
    """Max error of each group over its peak: position error, angles, torque commands."""
    idx = np.searchsorted(r.t, T - 1e-12)
    assert np.allclose(r.t[idx], T, atol=1e-9)
    out = {}
    eng = np.column_stack([r.signals[s][idx] for s in STATE_NAMES])
    for name, cols in (("position", [0, 1, 2]), ("angles", [3, 4, 5]),
                       ("velocity", [6, 7, 8]), ("rates", [9, 10, 11])):
        peak = max(np.abs(Xs[:, cols] - Xs[0, cols]).max(), 1e-9)
        out[name] = np.abs(eng[:, cols] - Xs[:, cols]).max() / peak
    tau = np.column_stack([r.signals[s][idx] for s in ("tau_x_cmd", "tau_y_cmd",
                                                       "tau_z_cmd")])
    out["torque"] = np.abs(tau - U[:, 1:]).max() / max(np.abs(U[:, 1:]).max(), 1e-9)
    out["thrust"] = np.abs(r.signals["T_cmd"][idx] - U[:, 0]).max() / np.abs(U[:, 0]).max()
    return out


@pytest.mark.parametrize("scenario, variant, delay", [
    ("position-step", "dob", False),
    ("torque-step", "dob", True),
    ("force-track", "dob+feedforward", False),
])
def test_multirate_engine_matches_an_independent_sampled_loop(scenario, variant, delay):
    digital = DigitalConfig(attitude_rate=500.0, position_rate=100.0,
                            computation_delay=delay)
    duration = 1.5
    T, Xs, U = _reference_run(scenario, variant, digital, duration)
    r = simulate(scenario, controller=variant, duration=duration, digital=digital,
                 output_dt=0.002, rtol=1e-11, atol=1e-13)
    assert r.message == "completed"
    err = _compare(r, T, Xs, U)
    assert max(err.values()) < TOL, err
    # ... and sampling matters at this scale: the continuous loop is farther away.
    c = simulate(scenario, controller=variant, duration=duration, output_dt=0.002,
                 rtol=1e-11, atol=1e-13)
    assert max(_compare(c, T, Xs, U).values()) > 100 * TOL


def test_equal_rates_equal_the_single_rate_path():
    """Both groups at one rate, no delay: the two-task path takes the identical steps and
    values as ``sample_time=`` (one task) -- bit for bit."""
    a = simulate("position-step", duration=2.0, sample_time=0.004)
    b = simulate("position-step", duration=2.0,
                 digital=DigitalConfig(attitude_rate=250.0, position_rate=250.0))
    for s in a.signals:
        np.testing.assert_array_equal(a.signals[s], b.signals[s], err_msg=s)
    assert a.meta["accepted_steps"] == b.meta["accepted_steps"]
    assert b.meta["digital"]["attitude_rate"] == 250.0


def test_position_group_holds_between_its_ticks():
    """At 500/100 Hz the position PID's outputs change only at every fifth attitude tick,
    the attitude commands at every tick."""
    r = simulate("position-step", duration=0.2, output_dt=0.002,
                 digital=DigitalConfig(attitude_rate=500.0, position_rate=100.0))
    ax = r.signals["ax_d"]
    k = np.round(r.t / 0.002).astype(int)
    changes = k[1:][np.abs(np.diff(ax)) > 0]
    assert changes.size > 10 and np.all(changes % 5 == 0)
    tau = r.signals["tau_y_cmd"]
    assert np.count_nonzero(np.abs(np.diff(tau)) > 0) > 0.9 * (k.size - 1)


def test_a_continuous_digital_config_is_the_continuous_run():
    a = simulate("torque-step", duration=1.0)
    b = simulate("torque-step", duration=1.0, digital=DigitalConfig())
    for s in a.signals:
        np.testing.assert_array_equal(a.signals[s], b.signals[s], err_msg=s)


def test_digital_options_are_validated():
    d = DigitalConfig(attitude_rate=500.0)
    with pytest.raises(ValueError, match="not both"):
        simulate("torque-step", duration=0.1, digital=d, sample_time=0.002)
    with pytest.raises(ValueError, match="digital.estimation"):   # (fast engine: runs)
        simulate("torque-step", duration=0.1, engine="python-control",
                 digital=DigitalConfig(estimation="estimators"))
    with pytest.raises(ValueError, match="digital.position_rate"):
        simulate("torque-step", duration=0.1,
                 digital={"attitude_rate": 500.0, "position_rate": 300.0})
    with pytest.raises(ValueError, match="digital = "):
        simulate("torque-step", duration=0.1, digital=500.0)


def _lifted_spectral_radius(attitude_rate, position_rate, variant="dob"):
    """Spectral radius of the multi-rate loop linearised at hover (arm hanging), lifted
    over one position period: the plant ``linearize_hover`` ZOH-discretised at the
    attitude period, the command law's linearisation, the blocks sampled by
    ``control.sample_system`` -- linear algebra only, no simulation."""
    import math

    from qarm_ctrl.linear.linearize import linearize_hover

    q1 = -math.pi / 2
    p = QuadArmParams()
    ctrl = paper_controller(p, gains_preset("paper-hover"), variant=variant,
                            config=ControllerConfig(design_q1=q1))
    P = linearize_hover(p, q1=q1)
    states, inputs = list(P.state_labels), list(P.input_labels)
    Ta, N = 1.0 / attitude_rate, round(attitude_rate / position_rate)
    Pd = control.sample_system(P, Ta, method="zoh")
    Ap = np.asarray(Pd.A)
    Bp = np.asarray(Pd.B)[:, [inputs.index(s) for s in ("T", "tau_x", "tau_y", "tau_z")]]
    O = control.sample_system(ctrl.outer, N * Ta, method="zoh")
    In = control.sample_system(ctrl.inner, Ta, method="zoh")
    Cl = ctrl.command_linear
    n, no = len(states), O.nstates
    zero = dict.fromkeys(("x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref",
                          "psi_ref", "fe_x", "fe_y"), 0.0)

    def lifted(z):
        x, xo, xi = z[:n], z[n:n + no], z[n + no:]
        d = {**zero, **dict(zip(states, x, strict=True))}
        u = np.array([d[s] for s in ctrl.outer.input_labels])
        a = O.C @ xo + O.D @ u
        xo = O.A @ xo + O.B @ u
        for _ in range(N):
            d = {**zero, **dict(zip(states, x, strict=True)),
                 **dict(zip(("ax", "ay", "az"), a, strict=True))}
            c = np.asarray(Cl.D) @ np.array([d[s] for s in Cl.input_labels])
            d.update(zip(Cl.output_labels, c, strict=True))
            ui = np.array([d[s] for s in ctrl.inner.input_labels])
            tau = In.C @ xi + In.D @ ui
            xi = In.A @ xi + In.B @ ui
            x = Ap @ x + Bp @ np.concatenate([[d["T_cmd"]], tau])
        return np.concatenate([x, xo, xi])

    m = n + no + In.nstates
    M = np.column_stack([lifted(e) for e in np.eye(m)])
    return float(np.abs(np.linalg.eigvals(M)).max())


@pytest.mark.parametrize("rates, stable", [((500.0, 100.0), False), ((1000.0, 100.0), True),
                                           ((500.0, 250.0), True)])
def test_multirate_divergence_is_the_lifted_linear_loops(rates, stable):
    """The paper's hover design with the attitude group at 500 Hz is stable with the
    position PID at 500 or 250 Hz but not at 100 Hz (lifted spectral radius 1.034 per
    10 ms, measured): the position PID's held steps every 10 ms excite the 500 Hz pitch
    loop near its crossover.  At 1000/100 Hz it is stable again.  The nonlinear run does
    what the lifted linear loop says."""
    rho = _lifted_spectral_radius(*rates)
    assert (rho < 1.0) == stable, rho
    if not stable:
        assert rho > 1.01                      # clearly, not by round-off
    r = simulate("position-step", duration=8.0, digital=DigitalConfig(*rates))
    assert (r.diverged_at is None) == stable, r.message


def test_the_design_carries_its_digital_controller():
    """``simulate(design=...)`` flies the design's ``[digital]`` table; an explicit
    ``digital=`` overrides it."""
    from qarm_ctrl.design import Design

    d = Design().replace("digital.attitude_rate", 500.0).replace("digital.position_rate",
                                                                  250.0)
    a = simulate("torque-step", design=d, duration=0.5)
    b = simulate("torque-step", duration=0.5, digital=DigitalConfig(500.0, 250.0),
                 controller=d.controller, params=d.params, gains=d.gains, config=d.config)
    for s in a.signals:
        np.testing.assert_array_equal(a.signals[s], b.signals[s], err_msg=s)
    assert a.meta["digital"] == d.digital.to_dict()
    c = simulate("torque-step", design=d, duration=0.5, digital=DigitalConfig())
    assert c.meta["digital"]["attitude_rate"] == 0.0
    p = simulate("torque-step", design=d, duration=0.05, engine="python-control")
    assert p.meta["digital"] == d.digital.to_dict() and p.meta["ticks"] == 26


@pytest.mark.parametrize("scenario, digital, params", [
    ("position-step", DigitalConfig(500.0, 100.0), None),
    ("torque-step", DigitalConfig(500.0, 250.0, True), None),
    ("hover-arm", DigitalConfig(1000.0, 100.0), QuadArmParams().replace(tau_m=0.02)),
])
def test_python_control_engine_flies_the_same_sampled_controller(scenario, digital, params):
    """The python-control engine's sampled loop (blocks by control.sample_system stepped
    in Python, the plant side by input_output_response from tick to tick) equals the
    fast engine's, every recorded signal, to 1e-8 of its peak excursion (+ 1e-13 in its
    units, for signals that are round-off about zero; measured <= 4e-12 of the peak on
    2026-12-23)."""
    kw = dict(duration=0.3, digital=digital, rtol=1e-10, atol=1e-12, output_dt=0.01)
    if params is not None:
        kw["params"] = params
    a = simulate(scenario, engine="python-control", **kw)
    b = simulate(scenario, **kw)
    assert a.message == b.message == "completed"
    np.testing.assert_allclose(a.t, b.t, rtol=0, atol=1e-12)
    for s in b.signals:
        peak = np.abs(b.signals[s] - b.signals[s][0]).max()
        np.testing.assert_allclose(a.signals[s], b.signals[s], rtol=0,
                                   atol=1e-8 * peak + 1e-13 * max(1.0, np.abs(b.signals[s]).max()),
                                   err_msg=s)
