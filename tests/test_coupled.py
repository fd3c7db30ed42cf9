"""The coupled model against hand-computed statics and analytic special cases.

Each expected value is written out from first principles (lever arms, total
mass, free fall), not taken from the model.  Tolerances: 1e-12 absolute on
accelerations whose exact value is zero or analytic; 1e-10 where two solves of
the model are compared.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qarm_ctrl import QuadArmParams
from qarm_ctrl.linear.trim import hover_trim
from qarm_ctrl.model.coupled import (
    mass_matrix_forcing,
    prescribed_state_derivative,
    state_derivative,
)
from qarm_ctrl.model.kinematics import end_effector_position
from qarm_ctrl.model.plant import plant_iosys

ATOL = 1e-12


def _state(q1=-math.pi / 2, psi=0.0, phi=0.0, theta=0.0, pos=(0.0, 0.0, 5.0)):
    x = np.zeros(14)
    x[0:3] = pos
    x[3:6] = phi, theta, psi
    x[12] = q1
    return x


def _inputs(T=0.0, tau=(0.0, 0.0, 0.0), tau_j=0.0, fe=(0.0, 0.0, 0.0)):
    return np.array([T, *tau, tau_j, *fe], dtype=float)


@pytest.mark.parametrize("psi", [0.0, 0.7, -2.0])
def test_hover_with_arm_hanging_is_an_equilibrium(params, psi):
    # Arm straight down: every centre of mass on the thrust axis, so thrust =
    # total weight and no torque hold the vehicle still.
    xdot = state_derivative(_state(psi=psi), _inputs(T=params.m_total * params.g), params)
    np.testing.assert_allclose(xdot, 0.0, atol=ATOL)


@pytest.mark.parametrize("q1", [0.0, 0.4, -0.3, -1.2, 1.0, 2.6, -math.pi / 2])
def test_holding_torques_equal_the_lever_arm_values(params, q1):
    # Link 2's centre of mass is (L2/2) cos q1 ahead of the body origin; its
    # weight m2 g pitches the nose down (+y torque in z-up axes) by
    # m2 g (L2/2) cos q1, which the rotors must cancel, and the joint must hold
    # link 2 up with the same torque about -y_b.  Link 1 lies on the z axis.
    lever = params.m_2 * params.g * params.L_2 / 2 * math.cos(q1)
    u = _inputs(T=params.m_total * params.g, tau=(0.0, -lever, 0.0), tau_j=lever)
    np.testing.assert_allclose(state_derivative(_state(q1=q1), u, params), 0.0, atol=ATOL)
    op = hover_trim(params, q1=q1)
    np.testing.assert_allclose(op.inputs, u, atol=ATOL)
    np.testing.assert_allclose(op.states, _state(q1=q1, pos=(0, 0, 0)), atol=0)


def test_end_effector_force_lever_arm(params):
    # Arm hanging, a horizontal force F on the end effector at depth L1 + L2 below
    # the body origin.  The whole vehicle can translate at a = F / m_total without
    # turning only if the body torque cancels the force's moment about the
    # system centre of mass (depth h_c below the origin), and the joint torque
    # keeps link 2 from swinging: about the joint, the tip force (lever L2)
    # against link 2's inertial force m2 a (lever L2/2).
    F = 0.2
    m, L1, L2 = params.m_total, params.L_1, params.L_2
    h_c = (params.m_1 * L1 / 2 + params.m_2 * (L1 + L2 / 2)) / m
    h = L1 + L2 - h_c
    a = F / m
    tau_j = -L2 * F + params.m_2 * a * L2 / 2
    # Force along +y: moment about the CoM (h F, 0, 0); it does not load the joint.
    u = _inputs(T=m * params.g, tau=(-h * F, 0.0, 0.0), fe=(0.0, F, 0.0))
    xdot = state_derivative(_state(), u, params)
    assert xdot[7] == pytest.approx(a, abs=ATOL)
    np.testing.assert_allclose(np.delete(xdot, 7), 0.0, atol=ATOL)
    # Force along +x: moment about the CoM (0, -h F, 0); joint loaded.
    u = _inputs(T=m * params.g, tau=(0.0, h * F, 0.0), tau_j=tau_j, fe=(F, 0.0, 0.0))
    xdot = state_derivative(_state(), u, params)
    assert xdot[6] == pytest.approx(a, abs=ATOL)
    np.testing.assert_allclose(np.delete(xdot, 6), 0.0, atol=ATOL)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1.2, 1.2), min_size=4, max_size=4))
def test_free_fall_without_thrust(angles):
    # No thrust, no torques: every body falls at g with no relative motion,
    # whatever the attitude and arm angle (zero initial velocities).
    p = QuadArmParams()
    phi, theta, psi, q1 = angles
    xdot = state_derivative(_state(q1=q1, phi=phi, theta=theta, psi=psi), _inputs(), p)
    expected = np.zeros(14)
    expected[8] = -p.g
    np.testing.assert_allclose(xdot, expected, atol=ATOL)


def test_thrust_accelerates_the_total_mass(params):
    a = 1.7
    xdot = state_derivative(_state(), _inputs(T=params.m_total * (params.g + a)), params)
    assert xdot[8] == pytest.approx(a, rel=1e-13)


def test_yaw_torque_with_arm_hanging(params):
    # Arm along -z_b: the yaw inertia is the quadrotor's plus each link's moment
    # about its own axis parallel to z_b (link 1: I_z1; link 2: I_x2, its long axis).
    tau = 0.01
    xdot = state_derivative(_state(), _inputs(T=params.m_total * params.g, tau=(0, 0, tau)),
                            params)
    assert xdot[11] == pytest.approx(tau / (params.I_z + params.I_z1 + params.I_x2), rel=1e-12)


def test_joint_torque_on_a_free_arm_in_zero_g():
    # Gravity off, joint torque alone, from rest: the vehicle and the arm turn
    # against each other.  Check total linear momentum stays zero initially:
    # sum of m_i a_ci = 0 (no external force).
    p = QuadArmParams(g=0.0)
    x = _state(q1=-0.4)
    xdot = state_derivative(x, _inputs(tau_j=0.05), p)
    # a_c = a_o + alpha x r for each body at rest (no velocity terms).
    alpha_b = xdot[9:12]
    a_o = xdot[6:9]
    q1, ddq1 = x[12], xdot[13]
    c1 = np.array([0.0, 0.0, -p.L_1 / 2])
    c2 = np.array([p.L_2 / 2 * math.cos(q1), 0.0, -p.L_1 + p.L_2 / 2 * math.sin(q1)])
    r2 = c2 - np.array([0.0, 0.0, -p.L_1])
    alpha_2 = alpha_b + ddq1 * np.array([0.0, -1.0, 0.0])
    a_c1 = a_o + np.cross(alpha_b, c1)
    a_c2 = a_o + np.cross(alpha_b, np.array([0.0, 0.0, -p.L_1])) + np.cross(alpha_2, r2)
    total = p.m_q * a_o + p.m_1 * a_c1 + p.m_2 * a_c2
    np.testing.assert_allclose(total, 0.0, atol=ATOL)
    assert abs(ddq1) > 1.0  # the arm does move


def test_prescribed_joint_returns_the_torque_that_produces_the_motion(params):
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.uniform(-1, 1, 14)
        u = rng.uniform(-2, 2, 8)
        u[0] += params.m_total * params.g
        xdot_p, tau_j = prescribed_state_derivative(x, u, params)  # u[4] is ddq1 here
        u_t = u.copy()
        u_t[4] = tau_j
        xdot_t = state_derivative(x, u_t, params)
        np.testing.assert_allclose(xdot_t, xdot_p, rtol=1e-10, atol=1e-10)
        assert xdot_p[13] == u[4]


def test_prescribed_constant_joint_acceleration_from_rest_at_hover(params):
    # Scenario 1 at t = 0: arm hanging, at rest, ddq1 = 0.005 rad/s^2.  With the
    # body free the joint torque is less than (I_y2 + m2 (L2/2)^2) ddq1 (the body
    # recoils), but of that order; the body's pitch acceleration opposes the arm's.
    ddq1 = 0.005
    xdot, tau_j = prescribed_state_derivative(
        _state(), _inputs(T=params.m_total * params.g, tau_j=ddq1), params)
    rigid = (params.I_y2 + params.m_2 * (params.L_2 / 2) ** 2) * ddq1
    assert 0.5 * rigid < tau_j < rigid
    # Positive ddq1 (about -y_b) pushes the body the other way: +y angular acceleration.
    assert xdot[10] > 0


def test_mass_matrix_is_symmetric_positive_definite(params):
    rng = np.random.default_rng(7)
    for _ in range(20):
        M, _ = mass_matrix_forcing(rng.uniform(-3, 3, 14), np.zeros(8), params)
        np.testing.assert_allclose(M, M.T, atol=0)
        assert np.linalg.eigvalsh(M).min() > 0
        # The translational block is the total mass (generalised speeds are the
        # world-frame velocity of the body origin).
        np.testing.assert_allclose(M[:3, :3], params.m_total * np.eye(3), rtol=1e-14)


def test_plant_end_effector_output_closed_form(params):
    # The compiled kernel behind the plant's ee outputs, against the closed form.
    x = _state(q1=0.3, psi=0.5, pos=(1.0, 2.0, 3.0))
    ee = plant_iosys(params).output(0.0, x, np.zeros(8))[14:]
    body = np.array([params.L_2 * math.cos(0.3), 0.0, -params.L_1 + params.L_2 * math.sin(0.3)])
    c, s = math.cos(0.5), math.sin(0.5)
    expected = np.array([1.0, 2.0, 3.0]) + np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ body
    np.testing.assert_allclose(ee, expected, atol=1e-15)


def test_plant_iosys_signals_and_dynamics(params):
    sys = plant_iosys(params)
    assert sys.state_labels == ["x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz",
                                "wx", "wy", "wz", "q1", "dq1"]
    assert sys.input_labels == ["T", "tau_x", "tau_y", "tau_z", "tau_j", "fe_x", "fe_y", "fe_z"]
    assert sys.output_labels == sys.state_labels + ["ee_x", "ee_y", "ee_z"]
    x, u = _state(q1=0.2), _inputs(T=10.0, tau=(0.1, -0.2, 0.05), tau_j=0.3, fe=(0.1, 0, 0))
    np.testing.assert_array_equal(sys.dynamics(0.0, x, u), state_derivative(x, u, params))
    np.testing.assert_allclose(sys.output(0.0, x, u)[14:], end_effector_position(x, params),
                               atol=1e-15)

    pre = plant_iosys(params, joint="prescribed")
    assert pre.input_labels[4] == "ddq1" and pre.output_labels[-1] == "tau_j"
    xdot, tau_j = prescribed_state_derivative(x, u, params)
    assert pre.output(0.0, x, u)[-1] == tau_j
    np.testing.assert_array_equal(pre.dynamics(0.0, x, u), xdot)


def test_plant_rejects_bad_arguments(params):
    with pytest.raises(ValueError, match=r"joint = 'locked': must be one of 'torque', 'pre"):
        plant_iosys(params, joint="locked")
    with pytest.raises(TypeError, match="params must be a QuadArmParams"):
        plant_iosys({"m_q": 1.0})
    with pytest.raises(ValueError, match=r"state must have shape \(14,\)"):
        state_derivative(np.zeros(12), np.zeros(8), params)


def test_interpreted_kernel_is_the_compiled_one():
    # mass_matrix_forcing(compiled=False) runs the generated code as Python (the CLI's
    # quick trim); it must be the same arithmetic as the compiled kernel.
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = rng.normal(size=14)
        u = rng.normal(size=8)
        M1, F1 = mass_matrix_forcing(x, u)
        M2, F2 = mass_matrix_forcing(x, u, compiled=False)
        np.testing.assert_allclose(M2, M1, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(F2, F1, rtol=1e-13, atol=1e-13)
