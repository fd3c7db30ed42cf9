r"""The reference paper's recursive Newton-Euler model of the arm's reaction.

The recursion of the paper's section "System Description and Dynamics Modeling", term
by term and corrected where it slips (docs/assumptions.md §1-§5):
:func:`reaction_wrench` returns the arm's wrench on the quadrotor and the joint torque
for given quadrotor accelerations, :func:`quadrotor_residual` states the coupled
equations as a residual, and :func:`newton_euler_wrench` evaluates the wrench on a
state and its derivative.
The end-effector force input ``fe`` is the force *on* the end effector (the paper's
:math:`F_e = -f_e`).

See docs/model.md, section '2. The paper's Newton–Euler recursion, as implemented'.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qarm_ctrl.model.kinematics import (
    N_STATES,
    R_B_BM,
    STATE_NAMES,
    dh_parameters,
    dh_transform,
    rotation_zyx,
)
from qarm_ctrl.params import QuadArmParams

__all__ = [
    "ReactionWrench",
    "reaction_wrench",
    "newton_euler_wrench",
    "quadrotor_residual",
]

FloatArray = NDArray[np.float64]

_E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class ReactionWrench:
    r"""Result of the Newton-Euler recursion (all vectors world axes unless noted).

    Attributes
    ----------
    f : ndarray, shape (3,)
        Reaction force of the arm on the quadrotor, :math:`f = -F_1` [N].
    n : ndarray, shape (3,)
        Reaction moment of the arm on the quadrotor about the body origin
        (the quadrotor's CoM), :math:`n = -\mu_1` [N m].
    n_body : ndarray, shape (3,)
        ``n`` in body axes, :math:`R^T n` [N m]; this is what enters Euler's
        equations of the quadrotor (docs/assumptions.md §4).
    tau_j : float
        Joint motor torque the motion requires [N m]: the component of
        :math:`\mu_2` along :math:`z_1` (:math:`= -y_b`).  Positive tau_j drives
        :math:`q_1` up; its reaction :math:`-\tau_j z_1` acts on link 1 and so on
        the body.
    F1 : ndarray, shape (3,)
        Force of the quadrotor on link 1, at the body origin [N].
    F2 : ndarray, shape (3,)
        Force of link 1 on link 2, at the joint [N].
    mu1 : ndarray, shape (3,)
        Moment of the quadrotor on link 1 about the body origin [N m].
    mu2 : ndarray, shape (3,)
        Moment of link 1 on link 2 about the joint (motor torque plus the
        joint's constraint moments) [N m].
    """

    f: FloatArray
    n: FloatArray
    n_body: FloatArray
    tau_j: float
    F1: FloatArray
    F2: FloatArray
    mu1: FloatArray
    mu2: FloatArray


def _vec3(v: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {a.shape}")
    return a


def _as_state(x: ArrayLike, name: str) -> FloatArray:
    s = np.asarray(x, dtype=np.float64)
    if s.shape != (N_STATES,):
        raise ValueError(
            f"{name} must have shape ({N_STATES},) ordered {', '.join(STATE_NAMES)}; "
            f"got {s.shape}"
        )
    return s


def reaction_wrench(
    R: ArrayLike,
    Omega: ArrayLike,
    dOmega: ArrayLike,
    dV: ArrayLike,
    q1: float,
    dq1: float,
    ddq1: float,
    fe: ArrayLike,
    params: QuadArmParams,
    payload: float = 0.0,
) -> ReactionWrench:
    r"""Reaction wrench of the arm on the quadrotor, by the paper's Newton-Euler recursion.

    Outward (docs/assumptions.md §1), world axes:

    .. math::

        \omega_1 &= \Omega_q, \quad \dot\omega_1 = \dot\Omega_q, \\
        \dot v_1 &= \dot V_q + \dot\omega_1 \times d_{bm,1}
                    + \omega_1 \times (\omega_1 \times d_{bm,1}), \\
        \omega_2 &= \omega_1 + \dot q_1 z_1, \quad
        \dot\omega_2 = \dot\omega_1 + \ddot q_1 z_1 + \omega_1 \times (\dot q_1 z_1)
        \quad \text{(docs/assumptions.md §2)}.

    Inward, with :math:`F_e = -f_e` and :math:`I_i` rotated into world axes:

    .. math::

        F_2 &= F_e + m_2\left(\dot v_1 + \dot\omega_2 \times d_{1,c2}
              + \omega_2 \times (\omega_2 \times d_{1,c2}) + g e_3\right), \\
        \mu_2 &= -F_2 \times d_{1,c2} + F_e \times d_{2,c2}
                 + I_2 \dot\omega_2 + \omega_2 \times I_2 \omega_2, \\
        F_1 &= F_2 + m_1\left(\dot V_q + \dot\omega_1 \times d_{bm,c1}
              + \omega_1 \times (\omega_1 \times d_{bm,c1}) + g e_3\right), \\
        \mu_1 &= -F_1 \times d_{bm,c1} + F_2 \times d_{1,c1}
                 + I_1 \dot\omega_1 + \omega_1 \times I_1 \omega_1 + \mu_2,

    and :math:`f = -F_1`, :math:`n = -\mu_1`, :math:`\tau_j = z_1 \cdot \mu_2`.

    A payload (docs/assumptions.md §27), a point mass :math:`m_p` held at the end
    effector, is one more body at the end of the chain: the end effector pushes it
    with :math:`m_p(\dot v_E + g e_3)`, :math:`\dot v_E = \dot v_1 + \dot\omega_2
    \times d_{1,2} + \omega_2 \times (\omega_2 \times d_{1,2})`, which adds to
    :math:`F_e` (both act at the end effector).

    Parameters
    ----------
    R : array_like, shape (3, 3)
        Body-to-world rotation [-].
    Omega : array_like, shape (3,)
        Angular velocity of the body, WORLD axes [rad/s].
    dOmega : array_like, shape (3,)
        Angular acceleration of the body, WORLD axes [rad/s^2].
    dV : array_like, shape (3,)
        Linear acceleration of the body origin, world axes [m/s^2].
    q1, dq1, ddq1 : float
        Joint angle [rad], rate [rad/s] and acceleration [rad/s^2].
    fe : array_like, shape (3,)
        Force applied TO the end effector by the environment, world axes [N]
        (the paper's :math:`F_e` is :math:`-f_e`).
    params : QuadArmParams
    payload : float
        A point mass [kg] held at the end effector.

    Returns
    -------
    ReactionWrench

    Examples
    --------
    Hovering, arm held forward: the arm's weight pulls the nose down
    (positive moment about :math:`+y_b`) by :math:`m_2 g L_2 / 2`.

    >>> import numpy as np
    >>> from qarm_ctrl.params import QuadArmParams
    >>> p = QuadArmParams()
    >>> w = reaction_wrench(np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3),
    ...                     0.0, 0.0, 0.0, np.zeros(3), p)
    >>> bool(np.allclose(w.n_body, [0.0, p.m_2 * p.g * p.L_2 / 2, 0.0]))
    True
    >>> bool(np.isclose(w.tau_j, p.m_2 * p.g * p.L_2 / 2))
    True
    """
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"R must have shape (3, 3), got {R.shape}")
    Omega = _vec3(Omega, "Omega")
    dOmega = _vec3(dOmega, "dOmega")
    dV = _vec3(dV, "dV")
    Fe = -_vec3(fe, "fe")  # the paper's F_e: force of the end effector ON the environment
    q1, dq1, ddq1 = float(q1), float(dq1), float(ddq1)
    m1, m2, g = params.m_1, params.m_2, params.g

    # Frames of Table 1 in world axes: R^g_bm = R R^b_bm, R^g_1 = R^g_bm R^bm_1,
    # R^g_2 = R^g_1 R^1_2, with R^bm_1, R^1_2 the rotations of the D-H transforms.
    row1, row2 = dh_parameters(q1, params)
    A1 = dh_transform(*row1)
    A2 = dh_transform(*row2)
    R_g_bm = R @ R_B_BM
    R_g_1 = R_g_bm @ A1[:3, :3]
    R_g_2 = R_g_1 @ A2[:3, :3]
    z1 = R_g_1 @ _E3  # z_1 = R^g_bm R^bm_1 [0, 0, 1]^T (paper, omega_2 recursion)

    # Displacement vectors (docs/model.md §2); the paper defines d_bm,1 and
    # d_bm,c1 = d_bm,1 / 2 and leaves the others implicit.
    d_bm1 = R_g_bm @ np.array([0.0, 0.0, params.L_1])  # = R^g_bm (A1 translation)
    d_bmc1 = 0.5 * d_bm1
    d_1c1 = d_bmc1 - d_bm1
    d_12 = R_g_1 @ A2[:3, 3]  # = R^g_1 [L_2 cos q1, L_2 sin q1, 0]^T
    d_1c2 = 0.5 * d_12
    d_2c2 = d_1c2 - d_12

    # Inertias about each link's CoM, rotated into world axes (the paper's I_1,
    # I_2 are used in world-axis equations without saying so; docs/assumptions.md
    # §4).  Link 1's principal axes are the body axes (small I_z1 about its long
    # axis z_b): in D-H frame 1 the long axis is y_1 and z_1 is the joint axis, so reading
    # Table 2's I_z1 in frame 1 would put the small moment about the wrong axis.
    # Link 2's are those of D-H frame 2 (small I_x2 about the long axis x_2).
    I1 = R @ np.diag([params.I_x1, params.I_y1, params.I_z1]) @ R.T
    I2 = R_g_2 @ np.diag([params.I_x2, params.I_y2, params.I_z2]) @ R_g_2.T

    # Outward recursion (docs/assumptions.md §1; the paper's velocity/acceleration equations):
    # link 1 is rigid with the body, so omega_1 = Omega_q.
    w1 = Omega
    dw1 = dOmega
    dv1 = dV + np.cross(dw1, d_bm1) + np.cross(w1, np.cross(w1, d_bm1))
    w2 = w1 + dq1 * z1
    dw2 = dw1 + ddq1 * z1 + np.cross(w1, dq1 * z1)  # docs/assumptions.md §2
    if payload:   # the payload at the end effector: its inertial force and weight
        a_e = dv1 + np.cross(dw2, d_12) + np.cross(w2, np.cross(w2, d_12))
        Fe = Fe + float(payload) * (a_e + g * _E3)

    # Inward recursion (docs/assumptions.md §1), link 2: the paper's F_2 and mu_2 equations.
    # F_2 is the force of link 1 on link 2 at the joint, mu_2 the moment about
    # the joint; g e_3 (z up) enters as a_c - (-g e_3).
    a_c2 = dv1 + np.cross(dw2, d_1c2) + np.cross(w2, np.cross(w2, d_1c2))
    F2 = Fe + m2 * (a_c2 + g * _E3)
    mu2 = -np.cross(F2, d_1c2) + np.cross(Fe, d_2c2) + I2 @ dw2 + np.cross(w2, I2 @ w2)

    # Link 1: the paper's F_1 and mu_1 equations; mu_1 is about the body origin,
    # which is the quadrotor's CoM, so n = -mu_1 enters Euler's equations
    # without a further lever arm (docs/assumptions.md §4).
    a_c1 = dV + np.cross(dw1, d_bmc1) + np.cross(w1, np.cross(w1, d_bmc1))
    F1 = F2 + m1 * (a_c1 + g * _E3)
    mu1 = (
        -np.cross(F1, d_bmc1)
        + np.cross(F2, d_1c1)
        + I1 @ dw1
        + np.cross(w1, I1 @ w1)
        + mu2
    )

    n = -mu1
    return ReactionWrench(
        f=-F1,
        n=n,
        n_body=R.T @ n,
        tau_j=float(z1 @ mu2),
        F1=F1,
        F2=F2,
        mu1=mu1,
        mu2=mu2,
    )


def newton_euler_wrench(
    state: ArrayLike,
    state_dot: ArrayLike,
    fe: ArrayLike,
    params: QuadArmParams,
    payload: float = 0.0,
) -> ReactionWrench:
    r""":func:`reaction_wrench` for a 14-state and its time derivative.

    Uses ``state[3:6]`` (Euler angles) for :math:`R`, ``state[9:12]`` (body
    rates :math:`\omega`), ``state[12:14]`` (:math:`q_1, \dot q_1`),
    ``state_dot[6:9]`` (:math:`\dot V_q`, world axes), ``state_dot[9:12]``
    (:math:`\dot\omega`, BODY axes) and ``state_dot[13]`` (:math:`\ddot q_1`).
    World-axis rates follow from :math:`\Omega = R\omega` and
    :math:`\dot\Omega = \dot R\omega + R\dot\omega = R[\omega]_\times\omega + R\dot\omega
    = R\dot\omega`.  The other entries of ``state_dot`` are not used.

    Parameters
    ----------
    state : array_like, shape (14,)
        Plant state (:data:`~qarm_ctrl.model.kinematics.STATE_NAMES`).
    state_dot : array_like, shape (14,)
        Its time derivative.
    fe : array_like, shape (3,)
        Force applied TO the end effector, world axes [N].
    params : QuadArmParams
    payload : float
        A point mass [kg] held at the end effector (:func:`reaction_wrench`).

    Returns
    -------
    ReactionWrench

    Examples
    --------
    >>> import numpy as np
    >>> from qarm_ctrl.params import QuadArmParams
    >>> p = QuadArmParams()
    >>> x = np.zeros(14); x[12] = -np.pi / 2  # hover, arm hanging
    >>> w = newton_euler_wrench(x, np.zeros(14), np.zeros(3), p)
    >>> bool(np.allclose(w.f, [0.0, 0.0, -(p.m_1 + p.m_2) * p.g]))
    True
    """
    x = _as_state(state, "state")
    xd = _as_state(state_dot, "state_dot")
    R = rotation_zyx(x[3], x[4], x[5])
    return reaction_wrench(
        R, R @ x[9:12], R @ xd[9:12], xd[6:9], x[12], x[13], xd[13], fe, params, payload
    )


def quadrotor_residual(
    state: ArrayLike,
    state_dot: ArrayLike,
    T: float,
    tau_body: ArrayLike,
    fe: ArrayLike,
    params: QuadArmParams,
    payload: float = 0.0,
) -> FloatArray:
    r"""Residual of the quadrotor's own Newton-Euler equations with the arm's reaction.

    .. math::

        r = \begin{bmatrix}
            m_q \dot V_q - \left(R [0, 0, T]^T - m_q g e_3 + f\right) \\
            I \dot\omega + \omega \times I \omega - (\tau + n_b)
        \end{bmatrix}

    with :math:`(f, n_b)` from :func:`newton_euler_wrench` evaluated at the
    same ``state_dot``; :math:`r = 0` when the accelerations are consistent
    (the coupled system of docs/assumptions.md §3).  The paper's combined equation
    :math:`[m_q\,0; 0\,I][\dot V; \dot\Omega] + [0; \Omega \times I\Omega] = [F; \tau] + [f; n]`
    omits the quadrotor's weight :math:`-m_q g e_3` (present in its
    "quadrotor alone" equations); it is included here.  The moment is the body-axis
    :math:`n_b = R^T n` about the quadrotor's CoM (docs/assumptions.md §4).

    Parameters
    ----------
    state, state_dot : array_like, shape (14,)
        Plant state and its time derivative (see :func:`newton_euler_wrench`).
    T : float
        Total rotor thrust along :math:`+z_b` [N].
    tau_body : array_like, shape (3,)
        Rotor torques about the body axes [N m].
    fe : array_like, shape (3,)
        Force applied TO the end effector, world axes [N].
    params : QuadArmParams
    payload : float
        A point mass [kg] held at the end effector (:func:`reaction_wrench`).

    Returns
    -------
    ndarray, shape (6,)
        Force residual, world axes [N]; moment residual, body axes [N m].

    Examples
    --------
    >>> import numpy as np
    >>> from qarm_ctrl.params import QuadArmParams
    >>> p = QuadArmParams()
    >>> x = np.zeros(14); x[12] = -np.pi / 2  # hover, arm hanging
    >>> r = quadrotor_residual(x, np.zeros(14), p.m_total * p.g, np.zeros(3), np.zeros(3), p)
    >>> bool(np.allclose(r, 0.0))
    True
    """
    x = _as_state(state, "state")
    xd = _as_state(state_dot, "state_dot")
    tau_body = _vec3(tau_body, "tau_body")
    w = newton_euler_wrench(x, xd, fe, params, payload)
    R = rotation_zyx(x[3], x[4], x[5])
    I = np.diag([params.I_x, params.I_y, params.I_z])
    omega, domega = x[9:12], xd[9:12]
    force = params.m_q * xd[6:9] - (
        R @ np.array([0.0, 0.0, float(T)]) - params.m_q * params.g * _E3 + w.f
    )
    moment = I @ domega + np.cross(omega, I @ omega) - (tau_body + w.n_body)
    return np.concatenate([force, moment])
