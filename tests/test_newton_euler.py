"""Tests of the paper's Newton-Euler recursion (qarm_ctrl.model.newton_euler).

References, all independent of the recursion itself:

* statics and simple motions worked by hand (lever arms, parallel-axis
  inertias, the gyroscopic torque of a rod spun about a vertical axis);
* free fall (no internal wrench in a rigidly moving, uniformly accelerated arm);
* Newton's second law and the angular-momentum theorem for the arm, for link 2
  alone and for the whole vehicle, with momenta from
  :mod:`qarm_ctrl.model.kinematics` differentiated by central differences
  along the motion (step h = 1e-5; truncation ~ h^2 |x'''| and round-off
  ~ 1e-16 |H| / h are both < 1e-8 for the bounded inputs used; tolerance
  1e-6 relative to the size of the terms);
* the work-energy theorem for the whole vehicle, with the joint motor's power
  tau_j dq1.
"""

from __future__ import annotations

import doctest
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qarm_ctrl.model import newton_euler as ne
from qarm_ctrl.model.kinematics import (
    arm_kinematics,
    euler_rate_matrix,
    inertia_tensors_body,
    kinetic_energy,
    potential_energy,
    rotation_zyx,
)
from qarm_ctrl.model.newton_euler import (
    newton_euler_wrench,
    quadrotor_residual,
    reaction_wrench,
)
from qarm_ctrl.params import QuadArmParams

HYP = settings(max_examples=60, deadline=None)
E3 = np.array([0.0, 0.0, 1.0])
Z3 = np.zeros(3)
I3 = np.eye(3)
Z3.setflags(write=False)
I3.setflags(write=False)

CHUNKY = QuadArmParams(
    m_1=0.3, I_x1=0.02, I_y1=0.03, I_z1=0.015,
    m_2=0.5, I_x2=0.01, I_y2=0.04, I_z2=0.045,
    L_1=0.2, L_2=0.6,
)
PARAM_SETS = [pytest.param(QuadArmParams(), id="paper"), pytest.param(CHUNKY, id="chunky")]
Q1S = [-math.pi / 2, -1.0, -0.3, 0.0, 0.4, 1.2, math.pi / 2, 2.5]


def still(R=I3, q1=0.0, dq1=0.0, ddq1=0.0, fe=Z3, p=None, Omega=Z3, dOmega=Z3, dV=Z3):
    """reaction_wrench with the body not accelerating unless told."""
    return reaction_wrench(R, Omega, dOmega, dV, q1, dq1, ddq1, fe, p)


def close(a, b, tol=1e-12):
    np.testing.assert_allclose(a, b, rtol=0, atol=tol)


# -- statics -------------------------------------------------------------------------


@pytest.mark.parametrize("p", PARAM_SETS)
def test_hover_arm_hanging(p):
    w = still(q1=-math.pi / 2, p=p)
    close(w.f, -(p.m_1 + p.m_2) * p.g * E3)
    close(w.n, Z3)
    close(w.n_body, Z3)
    assert abs(w.tau_j) < 1e-12


@pytest.mark.parametrize("p", PARAM_SETS)
def test_hover_arm_forward(p):
    """q1 = 0: the arm's weight pitches the nose down, n_y = +m2 g L2/2 (about +y_b)."""
    w = still(q1=0.0, p=p)
    close(w.f, -(p.m_1 + p.m_2) * p.g * E3)
    close(w.n_body, [0.0, p.m_2 * p.g * p.L_2 / 2, 0.0])
    assert math.isclose(w.tau_j, p.m_2 * p.g * p.L_2 / 2, rel_tol=1e-13)
    # Sign: a positive moment about +y_b rotates x_b towards -z: nose down.
    assert (np.cross([0, w.n_body[1], 0], [1, 0, 0]))[2] < 0


@pytest.mark.parametrize("p", PARAM_SETS)
@pytest.mark.parametrize("q1", Q1S)
def test_hover_general_pose(p, q1):
    w = still(q1=q1, p=p)
    tau = p.m_2 * p.g * p.L_2 / 2 * math.cos(q1)
    assert math.isclose(w.tau_j, tau, rel_tol=1e-12, abs_tol=1e-14)
    close(w.n_body, [0.0, tau, 0.0])
    close(w.f, -(p.m_1 + p.m_2) * p.g * E3)
    # Internal forces of the recursion: F2 holds link 2 up, F1 the whole arm.
    close(w.F2, p.m_2 * p.g * E3)
    close(w.F1, (p.m_1 + p.m_2) * p.g * E3)


@pytest.mark.parametrize("p", PARAM_SETS)
@pytest.mark.parametrize("seed", range(6))
def test_static_at_any_attitude(p, seed):
    """Still but tilted: n = sum r_ci x (-m_i g e3) + r_ee x fe, closed-form body positions."""
    rng = np.random.default_rng(seed)
    phi, theta, psi = rng.uniform(-1.2, 1.2, 3)
    q1 = rng.uniform(-math.pi, math.pi)
    fe = rng.uniform(-3, 3, 3)
    R = rotation_zyx(phi, theta, psi)
    c, s, L1, L2 = math.cos(q1), math.sin(q1), p.L_1, p.L_2
    r_c1 = R @ [0, 0, -L1 / 2]
    r_c2 = R @ [L2 / 2 * c, 0, -L1 + L2 / 2 * s]
    r_ee = R @ [L2 * c, 0, -L1 + L2 * s]
    r_j = R @ [0, 0, -L1]
    z1 = -R[:, 1]
    w = still(R=R, q1=q1, fe=fe, p=p)
    close(w.f, -(p.m_1 + p.m_2) * p.g * E3 + fe)
    n = np.cross(r_c1, -p.m_1 * p.g * E3) + np.cross(r_c2, -p.m_2 * p.g * E3) + np.cross(r_ee, fe)
    close(w.n, n)
    close(w.n_body, R.T @ n)
    # Joint torque: balance of link 2's moments about the joint.
    tau = -z1 @ (np.cross(r_c2 - r_j, -p.m_2 * p.g * E3) + np.cross(r_ee - r_j, fe))
    assert math.isclose(w.tau_j, tau, rel_tol=1e-12, abs_tol=1e-13)


@pytest.mark.parametrize("p", PARAM_SETS)
@pytest.mark.parametrize("q1", Q1S)
def test_end_effector_force_lever_arms(p, q1):
    """Hover, force applied TO the end effector: hand-worked components.

    tau_j = m2 g L2/2 c + L2 (s fx - c fz);  fy only loads the joint's bearings.
    At q1 = 0: n_b = (L1 fy, m2 g L2/2 - L1 fx - L2 fz, L2 fy).
    """
    fx, fy, fz = 0.3, -0.2, 0.5
    c, s, L1, L2 = math.cos(q1), math.sin(q1), p.L_1, p.L_2
    w = still(q1=q1, fe=np.array([fx, fy, fz]), p=p)
    tau = p.m_2 * p.g * L2 / 2 * c + L2 * (s * fx - c * fz)
    assert math.isclose(w.tau_j, tau, rel_tol=1e-12, abs_tol=1e-14)
    close(w.f, [fx, fy, fz - (p.m_1 + p.m_2) * p.g])
    # General pose: r_ee = (L2 c, 0, -L1 + L2 s).
    zee = -L1 + L2 * s
    close(w.n_body, [
        -zee * fy,
        zee * fx - L2 * c * fz + p.m_2 * p.g * L2 / 2 * c,
        L2 * c * fy,
    ])
    if q1 == 0.0:
        close(w.n_body, [L1 * fy, p.m_2 * p.g * L2 / 2 - L1 * fx - L2 * fz, L2 * fy])


def test_end_effector_force_signs(params):
    """Pushing the (forward) end effector up relieves the joint; pulling it back hanging
    needs a positive torque (the push would swing the arm back, towards q1 = -pi)."""
    p = params
    up = still(q1=0.0, fe=np.array([0, 0, 0.1]), p=p)
    assert math.isclose(up.tau_j, p.m_2 * p.g * p.L_2 / 2 - 0.1 * p.L_2, rel_tol=1e-13)
    back = still(q1=-math.pi / 2, fe=np.array([-0.1, 0, 0]), p=p)
    assert math.isclose(back.tau_j, 0.1 * p.L_2, rel_tol=1e-12)


# -- motion at hover -------------------------------------------------------------------


@pytest.mark.parametrize("p", PARAM_SETS)
@pytest.mark.parametrize("q1", Q1S)
def test_constant_joint_acceleration_from_rest(p, q1):
    """Body held still, arm starting from rest with ddq1 (scenario 1's start,
    docs/assumptions.md §16).

    tau_j = (I_y2 + m2 L2^2/4) ddq1 + m2 g L2/2 cos q1;
    n_y = tau_j - m2 ddq1 (L2/2) L1 sin q1 (the extra term: link 2's CoM acceleration
    has a lever arm L1 about the body origin); f = -(m1+m2) g e3 - m2 a_c2 with
    a_c2 = ddq1 (L2/2)(-sin q1, 0, cos q1).
    """
    a = 0.005 if p == QuadArmParams() else 3.0
    c, s, L1, L2, m2 = math.cos(q1), math.sin(q1), p.L_1, p.L_2, p.m_2
    w = still(q1=q1, ddq1=a, p=p)
    tau = (p.I_y2 + m2 * L2**2 / 4) * a + m2 * p.g * L2 / 2 * c
    assert math.isclose(w.tau_j, tau, rel_tol=1e-12, abs_tol=1e-14)
    close(w.n_body, [0.0, tau - m2 * a * (L2 / 2) * L1 * s, 0.0])
    a_c2 = a * L2 / 2 * np.array([-s, 0, c])
    close(w.f, -(p.m_1 + m2) * p.g * E3 - m2 * a_c2)


@pytest.mark.parametrize("p", PARAM_SETS)
@pytest.mark.parametrize("q1", Q1S)
def test_constant_joint_rate(p, q1):
    """Body still, joint turning steadily: no inertial torque, centripetal force only."""
    dq1 = 1.3
    c, s, L2, m2 = math.cos(q1), math.sin(q1), p.L_2, p.m_2
    w = still(q1=q1, dq1=dq1, p=p)
    assert math.isclose(w.tau_j, m2 * p.g * L2 / 2 * c, rel_tol=1e-12, abs_tol=1e-14)
    a_c2 = -dq1**2 * L2 / 2 * np.array([c, 0, s])
    close(w.f, -(p.m_1 + m2) * p.g * E3 - m2 * a_c2)


@pytest.mark.parametrize("p", PARAM_SETS)
@pytest.mark.parametrize("q1", Q1S)
def test_yaw_spin_holding_the_arm(p, q1):
    """Body spinning about the vertical at rate r, arm held (dq1 = 0).

    The joint is on the spin axis, so link 2 turns about a fixed point with
    M_J = Omega x (J Omega); in frame 2, Omega = r (s x_2 - c z_2), giving the
    classic rod result tau_j = m2 g L2/2 c + r^2 s c (I_z2 + m2 L2^2/4 - I_x2).
    """
    r = 2.0
    c, s, L2, m2 = math.cos(q1), math.sin(q1), p.L_2, p.m_2
    w = still(q1=q1, Omega=np.array([0.0, 0.0, r]), p=p)
    tau = m2 * p.g * L2 / 2 * c + r**2 * s * c * (p.I_z2 + m2 * L2**2 / 4 - p.I_x2)
    assert math.isclose(w.tau_j, tau, rel_tol=1e-12, abs_tol=1e-14)
    # The body feels the centripetal pull of link 2's CoM: f = -m_arm g e3 + m2 r^2 x_c2.
    close(w.f, -(p.m_1 + m2) * p.g * E3 + m2 * r**2 * np.array([L2 / 2 * c, 0, 0]))


@pytest.mark.parametrize("p", PARAM_SETS)
@pytest.mark.parametrize("seed", range(6))
def test_free_fall_has_no_reaction(p, seed):
    """Whole vehicle falling freely without rotation: the arm needs no wrench at all."""
    rng = np.random.default_rng(seed)
    R = rotation_zyx(*rng.uniform(-1.2, 1.2, 3))
    w = still(R=R, q1=rng.uniform(-3, 3), dV=-p.g * E3, p=p)
    close(w.f, Z3, 1e-13)
    close(w.n, Z3, 1e-13)
    assert abs(w.tau_j) < 1e-13


# -- Newton's laws for the arm, the link and the vehicle (property-based) -----------------


def _float(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


@st.composite
def motions(draw):
    """A 14-state, a state derivative consistent with its kinematics, and fe."""
    def vec(lo, hi, n=3):
        return np.array(draw(st.lists(_float(lo, hi), min_size=n, max_size=n)))
    pos = vec(-5, 5)
    euler = np.array([draw(_float(-3, 3)), draw(_float(-1.2, 1.2)), draw(_float(-3, 3))])
    v, w = vec(-3, 3), vec(-3, 3)
    q1, dq1 = draw(_float(-3.2, 3.2)), draw(_float(-3, 3))
    x = np.concatenate([pos, euler, v, w, [q1, dq1]])
    xd = np.concatenate([
        v, euler_rate_matrix(euler[0], euler[1]) @ w, vec(-10, 10), vec(-10, 10),
        [dq1, draw(_float(-10, 10))],
    ])
    return x, xd, vec(-5, 5)


def _ddt(fun, x, xd, h=1e-5):
    """d/dt fun(x(t)) at x, along dx/dt = xd (central difference)."""
    return (fun(x + h * xd) - fun(x - h * xd)) / (2 * h)


def _arm_momenta(p, which=("c1", "c2")):
    """Linear momentum and angular momentum about the world origin of some arm links."""
    def momenta(x):
        k = arm_kinematics(x, p)
        I = inertia_tensors_body(x[12], p)
        links = {
            "c1": (p.m_1, k.c1, k.v_c1, k.R @ I.link1 @ k.R.T, k.omega_body),
            "c2": (p.m_2, k.c2, k.v_c2, k.R @ I.link2 @ k.R.T, k.omega_link2),
        }
        P, H = np.zeros(3), np.zeros(3)
        for name in which:
            m, r, v, Iw, om = links[name]
            P += m * v
            H += np.cross(r, m * v) + Iw @ om
        return np.concatenate([P, H])
    return momenta


@pytest.mark.parametrize("p", PARAM_SETS)
@HYP
@given(motions())
def test_arm_obeys_newton_and_euler(p, motion):
    """d/dt (p_arm, H_arm,O) = external wrench on the arm (about the world origin)."""
    x, xd, fe = motion
    w = newton_euler_wrench(x, xd, fe, p)
    k = arm_kinematics(x, p)
    rate = _ddt(_arm_momenta(p), x, xd)
    grav1, grav2 = -p.m_1 * p.g * E3, -p.m_2 * p.g * E3
    force = w.F1 + fe + grav1 + grav2
    moment = (
        np.cross(k.origin, w.F1) + w.mu1 + np.cross(k.ee, fe)
        + np.cross(k.c1, grav1) + np.cross(k.c2, grav2)
    )
    expected = np.concatenate([force, moment])
    scale = 1.0 + np.abs(expected).max() + np.abs(rate).max()
    np.testing.assert_allclose(rate, expected, rtol=0, atol=1e-6 * scale)


@pytest.mark.parametrize("p", PARAM_SETS)
@HYP
@given(motions())
def test_link2_obeys_newton_and_euler(p, motion):
    """The same for link 2 alone: F2 at the joint, mu2 about it, fe at the end effector."""
    x, xd, fe = motion
    w = newton_euler_wrench(x, xd, fe, p)
    k = arm_kinematics(x, p)
    rate = _ddt(_arm_momenta(p, which=("c2",)), x, xd)
    grav = -p.m_2 * p.g * E3
    expected = np.concatenate([
        w.F2 + fe + grav,
        np.cross(k.joint, w.F2) + w.mu2 + np.cross(k.ee, fe) + np.cross(k.c2, grav),
    ])
    scale = 1.0 + np.abs(expected).max() + np.abs(rate).max()
    np.testing.assert_allclose(rate, expected, rtol=0, atol=1e-6 * scale)


def _system_momenta(p):
    def momenta(x):
        k = arm_kinematics(x, p)
        I = inertia_tensors_body(x[12], p)
        R = k.R
        bodies = (
            (p.m_q, k.origin, k.v_origin, R @ I.quadrotor @ R.T, k.omega_body),
            (p.m_1, k.c1, k.v_c1, R @ I.link1 @ R.T, k.omega_body),
            (p.m_2, k.c2, k.v_c2, R @ I.link2 @ R.T, k.omega_link2),
        )
        P = sum(m * v for m, _, v, _, _ in bodies)
        H = sum(np.cross(r, m * v) + Iw @ om for m, r, v, Iw, om in bodies)
        return np.concatenate([P, H])
    return momenta


@pytest.mark.parametrize("p", PARAM_SETS)
@HYP
@given(motions(), _float(0, 40), st.lists(_float(-2, 2), min_size=3, max_size=3))
def test_vehicle_momentum_and_energy_balance(p, motion, T, tau):
    """Whole vehicle: momentum, angular momentum and energy rates vs the applied wrench.

    With r = quadrotor_residual(...) = (r_f world, r_m body), for any accelerations:
    dP/dt = R T e3 - M g e3 + fe + r_f;
    dH_O/dt = r_o x (R T e3 + r_f) + R (tau + r_m) + r_ee x fe + sum r_ci x (-m_i g e3);
    dE/dt = (R T e3 + r_f).v_o + (tau + r_m).w + tau_j dq1 + fe.v_ee.
    """
    x, xd, fe = motion
    tau = np.array(tau)
    res = quadrotor_residual(x, xd, T, tau, fe, p)
    r_f, r_m = res[:3], res[3:]
    w = newton_euler_wrench(x, xd, fe, p)
    k = arm_kinematics(x, p)
    R = k.R
    thrust = R @ np.array([0.0, 0.0, T])
    rate = _ddt(_system_momenta(p), x, xd)
    grav = [-m * p.g * E3 for m in (p.m_q, p.m_1, p.m_2)]
    force = thrust + sum(grav) + fe + r_f
    moment = (
        np.cross(k.origin, thrust + r_f) + R @ (tau + r_m) + np.cross(k.ee, fe)
        + sum(np.cross(r, g) for r, g in zip((k.origin, k.c1, k.c2), grav, strict=True))
    )
    expected = np.concatenate([force, moment])
    scale = 1.0 + np.abs(expected).max() + np.abs(rate).max()
    np.testing.assert_allclose(rate, expected, rtol=0, atol=1e-6 * scale)

    def energy(x_):
        return np.array([kinetic_energy(x_, p) + potential_energy(x_, p)])

    dE = _ddt(energy, x, xd)[0]
    power = (thrust + r_f) @ k.v_origin + (tau + r_m) @ x[9:12] + w.tau_j * x[13] + fe @ k.v_ee
    assert abs(dE - power) < 1e-6 * (1.0 + abs(dE) + abs(power))


# -- the quadrotor's equations ------------------------------------------------------------


@pytest.mark.parametrize("p", PARAM_SETS)
def test_residual_at_trim(p):
    """Hover with the arm held forward: T = M g and tau = -n_b = (0, -m2 g L2/2, 0)."""
    x = np.zeros(14)
    x[2] = 5.0
    tau = np.array([0.0, -p.m_2 * p.g * p.L_2 / 2, 0.0])
    close(quadrotor_residual(x, np.zeros(14), p.m_total * p.g, tau, Z3, p), np.zeros(6), 1e-12)
    # Without the pitch torque the residual is the arm's moment; without thrust, the weight
    # of the quadrotor itself appears (the paper's combined equation omits it).
    r = quadrotor_residual(x, np.zeros(14), 0.0, Z3, Z3, p)
    close(r, [0, 0, p.m_total * p.g, 0, -p.m_2 * p.g * p.L_2 / 2, 0], 1e-12)


def test_residual_euler_equations(params):
    """The quadrotor's own terms I dw + w x I w match the paper's component form.

    I_x dw_x = tau_phi + w_y w_z (I_y - I_z), and cyclically.
    """
    p = params
    x = np.zeros(14)
    x[12] = -math.pi / 2
    x[9:12] = [0.3, -0.5, 0.8]
    xd = np.zeros(14)
    xd[9:12] = [1.0, 2.0, -1.5]
    # Remove the arm's (small) contribution using the recursion's own n_b.
    nb = newton_euler_wrench(x, xd, Z3, p).n_body
    r = quadrotor_residual(x, xd, 0.0, -nb, Z3, p)[3:]
    wx, wy, wz = x[9:12]
    expected = [
        p.I_x * xd[9] - wy * wz * (p.I_y - p.I_z),
        p.I_y * xd[10] - wz * wx * (p.I_z - p.I_x),
        p.I_z * xd[11] - wx * wy * (p.I_x - p.I_y),
    ]
    close(r, expected, 1e-13)


@pytest.mark.parametrize("seed", range(4))
def test_state_interface_matches_world_interface(params, seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, 14)
    xd = rng.uniform(-1, 1, 14)
    fe = rng.uniform(-1, 1, 3)
    R = rotation_zyx(*x[3:6])
    a = newton_euler_wrench(x, xd, fe, params)
    b = reaction_wrench(R, R @ x[9:12], R @ xd[9:12], xd[6:9], x[12], x[13], xd[13], fe, params)
    for name in ("f", "n", "n_body", "F1", "F2", "mu1", "mu2"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.tau_j == b.tau_j
    close(a.f, -a.F1, 0)
    close(a.n, -a.mu1, 0)
    close(a.n_body, R.T @ a.n, 1e-14)


def test_input_validation(params):
    R = np.eye(3)
    with pytest.raises(ValueError, match="R must"):
        reaction_wrench(np.eye(2), Z3, Z3, Z3, 0, 0, 0, Z3, params)
    with pytest.raises(ValueError, match="fe must"):
        reaction_wrench(R, Z3, Z3, Z3, 0, 0, 0, np.zeros(2), params)
    with pytest.raises(ValueError, match="dOmega must"):
        reaction_wrench(R, Z3, np.zeros(4), Z3, 0, 0, 0, Z3, params)
    with pytest.raises(ValueError, match="state_dot must"):
        newton_euler_wrench(np.zeros(14), np.zeros(13), Z3, params)
    with pytest.raises(ValueError, match="tau_body must"):
        quadrotor_residual(np.zeros(14), np.zeros(14), 1.0, np.zeros(2), Z3, params)


def test_doctests():
    result = doctest.testmod(ne, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 5
    assert result.failed == 0
