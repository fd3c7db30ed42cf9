"""Controller blocks and closed loops against independent references."""


import control
import numpy as np
import pytest

from qarm_ctrl import gains_preset
from qarm_ctrl.controller.blocks import (
    ControllerConfig,
    attitude_command_iosys,
    attitude_command_kernel,
    attitude_command_linear,
    attitude_pid,
    connect,
    disturbance_observer,
    paper_controller,
    position_pid,
)
from qarm_ctrl.controller.loops import ANALYSIS_POINTS, closed_loop, loop_transfer
from qarm_ctrl.linear.transfer import q_filter, transfer_functions
from qarm_ctrl.model.kinematics import rotation_zyx

FREQS = 1j * np.array([0.01, 0.1, 0.7, 3.0, 20.0, 150.0])


def _freq(sys, out, inp, s):
    return complex(sys[sys.output_labels.index(out), sys.input_labels.index(inp)](s))


@pytest.mark.parametrize("psi", [0.0, 0.4, -2.0])
def test_attitude_command_realises_the_desired_acceleration(params, psi):
    # The paper's formulas invert the thrust direction: with the total mass,
    # T_d R(phi_d, theta_d, psi) e_z / m = (ax, ay, az + g).  (Independent of the
    # formulas' algebra: it is the physics they are meant to solve.)
    rng = np.random.default_rng(4)
    m, g = params.m_total, params.g
    for _ in range(20):
        a = rng.uniform(-3, 3, 3)
        T, phi_d, theta_d = attitude_command_kernel(a[0], a[1], a[2], psi, m, g)
        thrust = T * rotation_zyx(phi_d, theta_d, psi)[:, 2] / m
        np.testing.assert_allclose(thrust, a + [0.0, 0.0, g], atol=1e-12)


def test_attitude_command_linearisation_matches_finite_differences(params):
    config = ControllerConfig()
    nl = attitude_command_iosys(params, config)
    for psi in (0.0, 0.8):
        lin = attitude_command_linear(params, config, psi=psi)
        u0 = np.array([0.0, 0.0, 0.0, psi, psi])
        h = 1e-6
        J = np.column_stack([(nl.output(0, [], u0 + h * e) - nl.output(0, [], u0 - h * e))
                             / (2 * h) for e in np.eye(5)])
        np.testing.assert_allclose(lin.D, J, atol=1e-8)
    # The paper's literal mass changes only the thrust channel.
    lit = attitude_command_linear(params, ControllerConfig(command_mass="quadrotor"))
    assert lit.D[0, 2] == params.m_q
    assert attitude_command_linear(params, config).D[0, 2] == params.m_total


def test_position_pid_is_the_papers_law():
    # Constant errors e_x = 0.1, e_vx = -0.2 for 2 s: a_d(t) = kp e + ki e t + kd e_v.
    gains = gains_preset("paper-hover")
    pid = position_pid(gains)
    t = np.linspace(0, 2, 201)
    u = np.zeros((12, t.size))
    u[0] = 0.1          # x_ref
    u[9] = 0.2          # vx measured, vx_ref = 0
    resp = control.forced_response(pid, t, u)
    expected = gains.kp_x * 0.1 + gains.ki_x * 0.1 * t + gains.kd_x * (-0.2)
    np.testing.assert_allclose(resp.outputs[0], expected, atol=1e-9)


def _single_axis_plant(J, name="plant"):
    """Rigid axis: tau_y + tau_y_dis -> theta, wy (1/(J s^2) and 1/(J s))."""
    return control.ss([[0, 1], [0, 0]], [[0, 0], [1 / J, 1 / J]], np.eye(2), np.zeros((2, 2)),
                      inputs=["tau_y_cmd", "tau_y_dis"], outputs=["theta", "wy"],
                      states=["theta", "wy"], name=name)


def _axis_loop(J_plant, J_nominal, observer, Q=None, measurement="rate"):
    gains = gains_preset("paper-hover")
    pid = attitude_pid(gains, ControllerConfig())
    pid_pitch = control.ss(pid.A, pid.B, pid.C[1:2], pid.D[1:2], inputs=pid.input_labels,
                           outputs=["tau_y_des"], states=pid.state_labels, name="pid")
    blocks = [_single_axis_plant(J_plant), pid_pitch]
    tau_sum = [[1.0, -1.0]] if observer else [[1.0]]
    blocks.append(control.ss(np.zeros((0, 0)), np.zeros((0, len(tau_sum[0]))),
                             np.zeros((1, 0)), tau_sum,
                             inputs=["tau_y_des", "tau_y_hat"][:len(tau_sum[0])],
                             outputs=["tau_y_cmd"], name="sum"))
    if observer:
        blocks.append(disturbance_observer(Q or q_filter(3.0), J_nominal, axis="pitch",
                                           measurement=measurement))
    return control.interconnect(
        blocks, inplist=["theta_d", "tau_y_dis", "phi_d", "psi_d", "phi", "psi", "wx", "wz"],
        outlist=["theta"], inputs=["theta_d", "tau_y_dis", "phi_d", "psi_d", "phi", "psi",
                                   "wx", "wz"], outputs=["theta"], check_unused=False)


@pytest.mark.parametrize("Q, measurement", [(q_filter(3.0), "rate"),
                                            (q_filter(3.0, 2), "angle"),
                                            (q_filter(5.0, 3, 2), "rate")])
def test_dob_nominal_property(Q, measurement):
    # With G = G_n the observer leaves reference tracking alone and multiplies the
    # disturbance response by (1 - Q)  (paper: "If G_n = G, tau_hat = Q tau_dis").
    J = 0.07
    base = _axis_loop(J, J, observer=False)
    dob = _axis_loop(J, J, observer=True, Q=Q, measurement=measurement)
    for s in FREQS:
        assert _freq(dob, "theta", "theta_d", s) == pytest.approx(
            _freq(base, "theta", "theta_d", s), rel=1e-9)
        assert _freq(dob, "theta", "tau_y_dis", s) == pytest.approx(
            _freq(base, "theta", "tau_y_dis", s) * (1 - complex(Q(s))), rel=1e-9)
    # With the arm's inertia (G != G_n) the property no longer holds exactly.
    off = _axis_loop(1.2 * J, J, observer=True, Q=Q, measurement=measurement)
    s = FREQS[2]
    assert abs(_freq(off, "theta", "theta_d", s) - _freq(base, "theta", "theta_d", s)) > 1e-6


def test_improper_observer_is_rejected_with_the_needed_relative_degree():
    with pytest.raises(ValueError, match=r"angle-based disturbance observer needs Q of relative "
                                         r"degree >= 2.*relative degree 1"):
        disturbance_observer(q_filter(3.0), 0.07, measurement="angle")
    with pytest.raises(ValueError, match=r"needs Q of relative degree >= 2"):
        paper_controller(variant="dob", config=ControllerConfig(observer_measurement="angle"))
    # A second-order Q of relative degree 1 is still improper on the angle.
    with pytest.raises(ValueError, match=r"relative degree 1"):
        disturbance_observer(q_filter(3.0, 2, 1), 0.07, measurement="angle")


def test_controller_config_and_variant_errors():
    with pytest.raises(ValueError, match=r"ControllerConfig.derivative = 'pid'"):
        ControllerConfig(derivative="pid")
    with pytest.raises(ValueError, match=r"derivative_filter = 0"):
        ControllerConfig(derivative_filter=0)
    with pytest.raises(ValueError, match=r"controller = 'mpc': must be one of baseline, dob"):
        paper_controller(variant="mpc")
    with pytest.raises(ValueError, match=r"open_at = 'tau_q'"):
        closed_loop(open_at="tau_q")


def test_connect_fails_on_an_unconnected_signal():
    a = control.ss([[-1]], [[1]], [[1]], [[0]], inputs=["u"], outputs=["y"], name="a")
    b = control.ss([[-1]], [[1, 1]], [[1]], [[0, 0]], inputs=["y", "w"], outputs=["z"], name="b")
    with pytest.raises(ValueError, match=r"interconnection 'ab'.*w"):
        connect([a, b], inputs=["u"], outputs=["z"], name="ab")


@pytest.mark.parametrize("controller", ["baseline", "dob", "dob+feedforward"])
@pytest.mark.parametrize("point", list(ANALYSIS_POINTS))
def test_loop_transfer_closes_back_to_the_closed_loop(controller, point):
    # Closing L(s) with unit negative feedback must give the closed loop's poles.
    ctrl = paper_controller(variant=controller)
    L = loop_transfer(point, ctrl=ctrl)
    closed = control.feedback(L, 1)
    ref = np.sort_complex(closed_loop(ctrl=ctrl).poles())
    np.testing.assert_allclose(np.sort_complex(closed.poles()), ref, rtol=1e-6, atol=1e-8)


def test_closed_loop_signals(params):
    cl = closed_loop(params, controller="dob+feedforward")
    for name in ("x_ref", "psi_ref", "fe_y", "tau_x_dis", "ay_dis", "T_dis"):
        assert name in cl.input_labels
    for name in ("x", "theta", "ee_y", "tau_y_cmd", "ax_d", "phi_d"):
        assert name in cl.output_labels
    opened = closed_loop(params, controller="dob", open_at="tau_y")
    assert "tau_y" in opened.input_labels and "tau_y_dis" not in opened.input_labels


def test_feedforward_cancels_the_force_torque(params):
    # With feed-forward, fe_y acts on the attitude as if it pushed through the
    # centre of mass: TF(ff: fe_y -> y) = TF(no ff: fe_y -> y) - K_y G_d TF(tau_x_dis -> y).
    # (Without the observer: the observer reads the command, feed-forward included,
    # so a plant-side injection is not equivalent with it.)
    gains = gains_preset("paper-force")
    with_ff = closed_loop(params, gains, controller="feedforward")
    without = closed_loop(params, gains, controller="baseline")
    G_d = transfer_functions(params, gains).G_d["roll"]
    for s in FREQS:
        expected = (_freq(without, "y", "fe_y", s)
                    - gains.K_y * complex(G_d(s)) * _freq(without, "y", "tau_x_dis", s))
        assert _freq(with_ff, "y", "fe_y", s) == pytest.approx(expected, rel=1e-8)
    # and at DC the attitude loop's torque command is the same (the rotors must
    # still cancel h * fe_y), but without feed-forward it comes from the integrator.
    h = float(G_d(0).real)
    assert _freq(with_ff, "tau_x_cmd", "fe_y", 1e-6j).real == pytest.approx(-h, rel=1e-3)
    assert _freq(without, "tau_x_cmd", "fe_y", 1e-6j).real == pytest.approx(-h, rel=1e-3)


def test_derivative_placement_changes_the_closed_loop(params):
    # docs/assumptions.md §14: the two placements give different closed loops.  With Table 3's
    # gains only the derivative on the error (which adds k_d * d(phi_d)/dt) is
    # stable; on the measurement the x/y cascade has an unstable pair near 2.2 rad/s.
    on_error = closed_loop(params, controller="baseline").poles()
    on_meas = closed_loop(params, controller="baseline",
                          config=ControllerConfig(derivative="measurement")).poles()
    assert on_error.real.max() < 0
    unstable = on_meas[on_meas.real > 0]
    assert unstable.size == 2 and abs(unstable[0].imag) == pytest.approx(2.2, abs=0.1)


def test_altitude_loop_of_table_3_is_lightly_damped(params):
    # Table 3's z gains (kd = 18, kp = 1, ki = 10) on the total mass give
    # s^3 + 18 s^2 + s + 10: a pair near -0.0154 +/- 0.745j (damping ~0.02).
    expected = np.roots([1.0, 18.0, 1.0, 10.0])
    poles = closed_loop(params, controller="baseline").poles()
    for r in expected:
        assert np.min(np.abs(poles - r)) < 1e-6
