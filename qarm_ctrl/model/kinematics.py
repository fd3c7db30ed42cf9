r"""Kinematics of the quadrotor carrying a single-joint arm.

Rotations (:func:`rotation_zyx`, body to world, ZYX), Euler-rate kinematics
(:func:`euler_rate_matrix`, which the paper omits: docs/assumptions.md §5), the D-H
transforms of the paper's Table 1 (:func:`dh_transform`, :func:`dh_parameters`), the
arm's positions and inertias in body axes (:func:`inertia_tensors_body`), and the
three bodies' momentum and energy, built from the kinematics alone so that they can
check the dynamics independently (conservation laws).  The plant state (14) is
:data:`STATE_NAMES`.  Frames, signs and the arm's angle convention
(:math:`q_1 = -\pi/2` hangs it straight down) are in docs/conventions.md and
docs/assumptions.md §9.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from qarm_ctrl.params import QuadArmParams

__all__ = [
    "STATE_NAMES",
    "N_STATES",
    "R_B_BM",
    "Q_BM",
    "DH_TABLE",
    "DHEntry",
    "DHRow",
    "ArmTransforms",
    "ArmPoints",
    "InertiaTensors",
    "ArmKinematics",
    "skew",
    "rotation_zyx",
    "euler_rate_matrix",
    "dh_transform",
    "dh_parameters",
    "arm_transforms",
    "arm_points",
    "inertia_tensors_body",
    "arm_kinematics",
    "end_effector_position",
    "system_com",
    "linear_momentum",
    "angular_momentum",
    "kinetic_energy",
    "potential_energy",
]

FloatArray = NDArray[np.float64]

#: Names of the 14 plant states, in order.  Positions and velocities of the body
#: origin are in world axes [m, m/s]; Euler angles [rad]; angular velocity in
#: body axes [rad/s]; joint angle [rad] and rate [rad/s].
STATE_NAMES: tuple[str, ...] = (
    "x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "wx", "wy", "wz", "q1", "dq1",
)
N_STATES: int = len(STATE_NAMES)

def _frozen(a: ArrayLike) -> FloatArray:
    out = np.array(a, dtype=np.float64)
    out.setflags(write=False)
    return out


#: Rotation from the manipulator base frame to the body frame [-], (3, 3):
#: :math:`x_{bm} = x_b`, :math:`z_{bm} = -z_b` (the arm hangs beneath the body).
R_B_BM: FloatArray = _frozen(np.diag([1.0, -1.0, -1.0]))

#: The fixed "joint angle" :math:`q_{bm}` of Table 1's first row [rad]: link 1
#: is rigid with the body, so the arm has one degree of freedom.
Q_BM: float = 0.0


class DHEntry(NamedTuple):
    """One row of the paper's Table 1, as printed (symbols, not numbers)."""

    link: str
    theta: str
    d: str
    a: str
    alpha: str


#: The paper's Table 1 (D-H parameters) as data.  Numeric rows for a given
#: joint angle and parameter set come from :func:`dh_parameters`.
DH_TABLE: tuple[DHEntry, DHEntry] = (
    DHEntry(link="1", theta="q_bm (= 0, fixed)", d="L_1", a="0", alpha="-90 deg"),
    DHEntry(link="2", theta="q_1", d="0", a="L_2", alpha="+90 deg"),
)


class DHRow(NamedTuple):
    """Numeric D-H parameters of one link: angles [rad], lengths [m]."""

    theta: float
    d: float
    a: float
    alpha: float


class ArmTransforms(NamedTuple):
    r"""Homogeneous transforms (4, 4) of the arm frames, in body axes.

    ``T_b_bm`` is :math:`\Sigma_{bm}`, ``T_b_1 = T_b_bm @ A1`` is
    :math:`\Sigma_1` (origin at the joint), ``T_b_2 = T_b_1 @ A2`` is
    :math:`\Sigma_2` (origin at the end effector).
    """

    T_b_bm: FloatArray
    T_b_1: FloatArray
    T_b_2: FloatArray


class ArmPoints(NamedTuple):
    """Points and axes of the arm in body axes (positions relative to the body origin).

    Attributes
    ----------
    joint, c1, c2, ee : ndarray, shape (3,)
        Joint, link-1 and link-2 centres of mass, end effector [m].
    z1 : ndarray, shape (3,)
        Unit joint axis :math:`z_1` (:math:`= -y_b`) [-].
    R_b_2 : ndarray, shape (3, 3)
        Rotation from the D-H frame 2 to the body frame [-].
    """

    joint: FloatArray
    c1: FloatArray
    c2: FloatArray
    ee: FloatArray
    z1: FloatArray
    R_b_2: FloatArray


class InertiaTensors(NamedTuple):
    """Inertia tensors (3, 3) about each body's own centre of mass [kg m^2]."""

    quadrotor: FloatArray
    link1: FloatArray
    link2: FloatArray


@dataclass(frozen=True)
class ArmKinematics:
    """Positions, velocities and orientations of the three bodies, world axes.

    Attributes
    ----------
    R : ndarray, shape (3, 3)
        Body-to-world rotation [-].
    R_w_2 : ndarray, shape (3, 3)
        D-H frame 2 to world rotation [-].
    origin, joint, c1, c2, ee : ndarray, shape (3,)
        World positions of the body origin (quadrotor CoM), the joint, the
        link centres of mass and the end effector [m].
    z1 : ndarray, shape (3,)
        Joint axis in world axes [-].
    v_origin, v_joint, v_c1, v_c2, v_ee : ndarray, shape (3,)
        Their velocities in world axes [m/s].
    omega_body : ndarray, shape (3,)
        Angular velocity of the quadrotor and link 1 in world axes [rad/s].
    omega_link2 : ndarray, shape (3,)
        Angular velocity of link 2 in world axes [rad/s].
    """

    R: FloatArray
    R_w_2: FloatArray
    origin: FloatArray
    joint: FloatArray
    c1: FloatArray
    c2: FloatArray
    ee: FloatArray
    z1: FloatArray
    v_origin: FloatArray
    v_joint: FloatArray
    v_c1: FloatArray
    v_c2: FloatArray
    v_ee: FloatArray
    omega_body: FloatArray
    omega_link2: FloatArray


# -- rotations -------------------------------------------------------------------


def skew(v: ArrayLike) -> FloatArray:
    r"""The cross-product matrix :math:`[v]_\times`, with :math:`[v]_\times u = v \times u`.

    Parameters
    ----------
    v : array_like, shape (3,)

    Returns
    -------
    ndarray, shape (3, 3)
        Skew-symmetric matrix, in the units of ``v``.

    Examples
    --------
    >>> import numpy as np
    >>> bool(np.allclose(skew([1, 2, 3]) @ [4, 5, 6], np.cross([1, 2, 3], [4, 5, 6])))
    True
    """
    x, y, z = _vec3(v, "v")
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotation_zyx(phi: float, theta: float, psi: float) -> FloatArray:
    r"""Body-to-world rotation :math:`R = R_z(\psi) R_y(\theta) R_x(\phi)`.

    This is the paper's matrix :math:`R^g_b` entry by entry.  (The paper calls
    it the rotation "from :math:`\Sigma_g` to :math:`\Sigma_b`"; it maps body
    components to world components: its columns are the body axes in world
    axes.)

    .. math::

        R = \begin{bmatrix}
        c_\psi c_\theta & c_\psi s_\phi s_\theta - c_\phi s_\psi
            & s_\phi s_\psi + c_\phi c_\psi s_\theta \\
        c_\theta s_\psi & c_\phi c_\psi + s_\phi s_\psi s_\theta
            & c_\phi s_\psi s_\theta - s_\phi c_\psi \\
        -s_\theta & c_\theta s_\phi & c_\phi c_\theta
        \end{bmatrix}

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch and yaw (ZYX Euler angles) [rad].

    Returns
    -------
    ndarray, shape (3, 3)
        Proper orthogonal matrix [-].

    Examples
    --------
    >>> import numpy as np
    >>> R = rotation_zyx(0.1, -0.2, 0.3)
    >>> bool(np.allclose(R.T @ R, np.eye(3))), round(float(np.linalg.det(R)), 12)
    (True, 1.0)
    >>> np.round(rotation_zyx(0.0, 0.0, np.pi / 2) @ [1.0, 0.0, 0.0], 12)  # x_b -> y_g
    array([0., 1., 0.])
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [cp * ct, cp * sf * st - cf * sp, sf * sp + cf * cp * st],
            [ct * sp, cf * cp + sf * sp * st, cf * sp * st - sf * cp],
            [-st, ct * sf, cf * ct],
        ]
    )


#: Below this :math:`|\cos\theta|` the ZYX Euler rates are undefined (gimbal lock).
_COS_THETA_MIN = 1e-9


def euler_rate_matrix(phi: float, theta: float) -> FloatArray:
    r"""ZYX Euler-rate matrix :math:`W` with :math:`\dot\Theta = W(\phi, \theta)\,\omega`.

    .. math::

        W = \begin{bmatrix}
        1 & s_\phi t_\theta & c_\phi t_\theta \\
        0 & c_\phi & -s_\phi \\
        0 & s_\phi / c_\theta & c_\phi / c_\theta
        \end{bmatrix}

    The paper does not state this relation (docs/assumptions.md §5); near hover
    :math:`W \approx I`.

    Parameters
    ----------
    phi, theta : float
        Roll and pitch [rad].

    Returns
    -------
    ndarray, shape (3, 3)
        Maps body-axis angular velocity [rad/s] to Euler-angle rates [rad/s].

    Raises
    ------
    ValueError
        At gimbal lock, :math:`|\cos\theta| < 10^{-9}` (:math:`\theta = \pm 90°`),
        where the ZYX angles cannot represent the attitude's rate.  Close to
        it the entries grow as :math:`1/\cos\theta`; they are returned as is.

    Examples
    --------
    >>> import numpy as np
    >>> bool(np.allclose(euler_rate_matrix(0.0, 0.0), np.eye(3)))
    True
    """
    ct = math.cos(theta)
    if abs(ct) < _COS_THETA_MIN:
        raise ValueError(
            f"euler_rate_matrix: theta = {theta!r} rad is at the ZYX gimbal lock "
            f"(|cos theta| = {abs(ct):.3g} < {_COS_THETA_MIN:g}); Euler rates are undefined"
        )
    cf, sf = math.cos(phi), math.sin(phi)
    tt = math.sin(theta) / ct
    return np.array(
        [
            [1.0, sf * tt, cf * tt],
            [0.0, cf, -sf],
            [0.0, sf / ct, cf / ct],
        ]
    )


# -- Denavit-Hartenberg ----------------------------------------------------------


def dh_transform(theta: float, d: float, a: float, alpha: float) -> FloatArray:
    r"""Standard D-H transform :math:`A = R_z(\theta) T_z(d) T_x(a) R_x(\alpha)`.

    .. math::

        A = \begin{bmatrix}
        c_\theta & -s_\theta c_\alpha & s_\theta s_\alpha & a c_\theta \\
        s_\theta & c_\theta c_\alpha & -c_\theta s_\alpha & a s_\theta \\
        0 & s_\alpha & c_\alpha & d \\
        0 & 0 & 0 & 1
        \end{bmatrix}

    Parameters
    ----------
    theta : float
        Joint angle about :math:`z_{i-1}` [rad].
    d : float
        Offset along :math:`z_{i-1}` [m].
    a : float
        Link length along :math:`x_i` [m].
    alpha : float
        Twist about :math:`x_i` [rad].

    Returns
    -------
    ndarray, shape (4, 4)
        Homogeneous transform of frame i in frame i-1.

    Examples
    --------
    >>> import numpy as np
    >>> A = dh_transform(np.pi / 2, 0.0, 2.0, 0.0)
    >>> np.round(A[:3, 3], 12)
    array([0., 2., 0.])
    """
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


_T_B_BM = np.eye(4)
_T_B_BM[:3, :3] = R_B_BM
_T_B_BM.setflags(write=False)


def dh_parameters(q1: float, params: QuadArmParams) -> tuple[DHRow, DHRow]:
    """Numeric rows of the paper's Table 1 (see :data:`DH_TABLE`).

    Parameters
    ----------
    q1 : float
        Joint angle [rad].
    params : QuadArmParams
        Supplies ``L_1`` and ``L_2`` [m].

    Returns
    -------
    (DHRow, DHRow)
        Link 1: ``(Q_BM, L_1, 0, -pi/2)``; link 2: ``(q1, 0, L_2, +pi/2)``.

    Examples
    --------
    >>> from qarm_ctrl.params import QuadArmParams
    >>> dh_parameters(0.3, QuadArmParams())[1]
    DHRow(theta=0.3, d=0.0, a=0.4, alpha=1.5707963267948966)
    """
    return (
        DHRow(Q_BM, params.L_1, 0.0, -math.pi / 2),
        DHRow(float(q1), 0.0, params.L_2, math.pi / 2),
    )


def arm_transforms(q1: float, params: QuadArmParams) -> ArmTransforms:
    r"""Body-frame transforms of :math:`\Sigma_{bm}, \Sigma_1, \Sigma_2`.

    :math:`T^b_1 = T^b_{bm} A_1`, :math:`T^b_2 = T^b_{bm} A_1 A_2` with the
    rows of :func:`dh_parameters`.

    Parameters
    ----------
    q1 : float
        Joint angle [rad].
    params : QuadArmParams

    Returns
    -------
    ArmTransforms
        Three (4, 4) homogeneous transforms; translations in [m].

    Examples
    --------
    >>> from qarm_ctrl.params import QuadArmParams
    >>> T = arm_transforms(0.0, QuadArmParams())
    >>> T.T_b_1[:3, 3], T.T_b_2[:3, 3]
    (array([ 0.  ,  0.  , -0.04]), array([ 0.4 ,  0.  , -0.04]))
    """
    row1, row2 = dh_parameters(q1, params)
    T_b_1 = _T_B_BM @ dh_transform(*row1)
    T_b_2 = T_b_1 @ dh_transform(*row2)
    return ArmTransforms(_T_B_BM.copy(), T_b_1, T_b_2)


def arm_points(q1: float, params: QuadArmParams) -> ArmPoints:
    r"""Joint, centres of mass, end effector and joint axis in body axes.

    Positions are relative to the body origin (= :math:`\Sigma_{bm}` origin).
    The centres of mass are at mid-length, :math:`d_{bm,c1} = \tfrac12 d_{bm,1}`
    (paper) and likewise for link 2.

    Parameters
    ----------
    q1 : float
        Joint angle [rad].
    params : QuadArmParams

    Returns
    -------
    ArmPoints

    Examples
    --------
    >>> import numpy as np
    >>> from qarm_ctrl.params import QuadArmParams
    >>> pts = arm_points(-np.pi / 2, QuadArmParams())  # hanging straight down
    >>> np.round(pts.ee, 12) + 0.0, np.round(pts.z1, 12) + 0.0
    (array([ 0.  ,  0.  , -0.44]), array([ 0., -1.,  0.]))
    """
    T = arm_transforms(q1, params)
    joint = T.T_b_1[:3, 3].copy()
    ee = T.T_b_2[:3, 3].copy()
    return ArmPoints(
        joint=joint,
        c1=0.5 * joint,
        c2=0.5 * (joint + ee),
        ee=ee,
        z1=T.T_b_1[:3, 2].copy(),
        R_b_2=T.T_b_2[:3, :3].copy(),
    )


def inertia_tensors_body(q1: float, params: QuadArmParams) -> InertiaTensors:
    r"""Inertia tensors of the three bodies about their own CoMs, in body axes.

    Quadrotor: :math:`\mathrm{diag}(I_x, I_y, I_z)`.  Link 1:
    :math:`\mathrm{diag}(I_{x1}, I_{y1}, I_{z1})` in body axes (the small
    :math:`I_{z1}` about the link's long axis :math:`\mp z_b`).  Link 2:
    :math:`R^b_2\,\mathrm{diag}(I_{x2}, I_{y2}, I_{z2})\,R^{b\,T}_2`, the small
    :math:`I_{x2}` about the link's long axis :math:`x_2`.

    Parameters
    ----------
    q1 : float
        Joint angle [rad].
    params : QuadArmParams

    Returns
    -------
    InertiaTensors
        Three symmetric (3, 3) tensors [kg m^2].

    Examples
    --------
    >>> import numpy as np
    >>> from qarm_ctrl.params import QuadArmParams
    >>> p = QuadArmParams()
    >>> I2 = inertia_tensors_body(0.0, p).link2  # arm forward: long axis = x_b
    >>> bool(np.allclose(np.diag(I2), [p.I_x2, p.I_y2, p.I_z2]))
    True
    """
    R_b_2 = arm_points(q1, params).R_b_2
    return InertiaTensors(
        quadrotor=np.diag([params.I_x, params.I_y, params.I_z]),
        link1=np.diag([params.I_x1, params.I_y1, params.I_z1]),
        link2=R_b_2 @ np.diag([params.I_x2, params.I_y2, params.I_z2]) @ R_b_2.T,
    )


# -- kinematics of the whole vehicle --------------------------------------------


def _vec3(v: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {a.shape}")
    return a


def _as_state(state: ArrayLike) -> FloatArray:
    s = np.asarray(state, dtype=np.float64)
    if s.shape != (N_STATES,):
        raise ValueError(
            f"state must have shape ({N_STATES},) ordered {', '.join(STATE_NAMES)}; got {s.shape}"
        )
    return s


def arm_kinematics(state: ArrayLike, params: QuadArmParams) -> ArmKinematics:
    r"""World-axis positions and velocities of the three bodies for a 14-state.

    Velocities follow the rigid-body formulas of the paper's outward recursion
    (docs/assumptions.md §1), in world axes with :math:`\Omega = R\,\omega`:

    .. math::

        v_1 = V_q + \Omega \times d_{bm,1}, \quad
        \omega_2 = \Omega + \dot q_1 z_1, \quad
        v_{c2} = v_1 + \omega_2 \times d_{1,c2}, \quad
        v_{ee} = v_1 + \omega_2 \times d_{1,2}.

    Parameters
    ----------
    state : array_like, shape (14,)
        Plant state, ordered as :data:`STATE_NAMES`.
    params : QuadArmParams

    Returns
    -------
    ArmKinematics
        Positions [m], velocities [m/s], angular velocities [rad/s],
        rotations [-], all in world axes.

    Raises
    ------
    ValueError
        If ``state`` does not have shape (14,).

    Examples
    --------
    >>> import numpy as np
    >>> from qarm_ctrl.params import QuadArmParams
    >>> x = np.zeros(14); x[2] = 5.0; x[12] = -np.pi / 2; x[13] = 1.0
    >>> k = arm_kinematics(x, QuadArmParams())
    >>> np.round(k.ee, 12) + 0.0, np.round(k.v_ee, 12) + 0.0  # hanging, swinging forward
    (array([0.  , 0.  , 4.56]), array([0.4, 0. , 0. ]))
    """
    s = _as_state(state)
    origin = s[0:3].copy()
    v_origin = s[6:9].copy()
    R = rotation_zyx(s[3], s[4], s[5])
    dq1 = s[13]
    pts = arm_points(s[12], params)

    omega_body = R @ s[9:12]
    r_joint = R @ pts.joint  # d_bm,1
    r_c1 = R @ pts.c1  # d_bm,c1
    z1 = R @ pts.z1
    d_1c2 = R @ (pts.c2 - pts.joint)
    d_12 = R @ (pts.ee - pts.joint)
    omega_link2 = omega_body + dq1 * z1
    v_joint = v_origin + np.cross(omega_body, r_joint)
    return ArmKinematics(
        R=R,
        R_w_2=R @ pts.R_b_2,
        origin=origin,
        joint=origin + r_joint,
        c1=origin + r_c1,
        c2=origin + r_joint + d_1c2,
        ee=origin + r_joint + d_12,
        z1=z1,
        v_origin=v_origin,
        v_joint=v_joint,
        v_c1=v_origin + np.cross(omega_body, r_c1),
        v_c2=v_joint + np.cross(omega_link2, d_1c2),
        v_ee=v_joint + np.cross(omega_link2, d_12),
        omega_body=omega_body,
        omega_link2=omega_link2,
    )


def end_effector_position(state: ArrayLike, params: QuadArmParams) -> FloatArray:
    """World position of the end effector [m], shape (3,).

    Parameters
    ----------
    state : array_like, shape (14,)
        Plant state, ordered as :data:`STATE_NAMES`.
    params : QuadArmParams

    Examples
    --------
    >>> import numpy as np
    >>> from qarm_ctrl.params import QuadArmParams
    >>> end_effector_position(np.zeros(14), QuadArmParams())  # q1 = 0: forward
    array([ 0.4 ,  0.  , -0.04])
    """
    s = _as_state(state)
    R = rotation_zyx(s[3], s[4], s[5])
    return s[0:3] + R @ arm_points(s[12], params).ee


class _Body(NamedTuple):
    mass: float
    com: FloatArray  # world [m]
    v_com: FloatArray  # world [m/s]
    inertia: FloatArray  # about own CoM, world axes [kg m^2]
    omega: FloatArray  # world [rad/s]


def _bodies(state: ArrayLike, params: QuadArmParams) -> tuple[_Body, _Body, _Body]:
    """Quadrotor, link 1, link 2: mass, CoM, CoM velocity, world inertia, angular velocity."""
    s = _as_state(state)
    k = arm_kinematics(s, params)
    I = inertia_tensors_body(s[12], params)
    R = k.R
    return (
        _Body(params.m_q, k.origin, k.v_origin, R @ I.quadrotor @ R.T, k.omega_body),
        _Body(params.m_1, k.c1, k.v_c1, R @ I.link1 @ R.T, k.omega_body),
        _Body(params.m_2, k.c2, k.v_c2, R @ I.link2 @ R.T, k.omega_link2),
    )


def system_com(state: ArrayLike, params: QuadArmParams) -> FloatArray:
    r"""Centre of mass of the whole vehicle in world axes [m], shape (3,).

    :math:`r_G = (m_q r_o + m_1 r_{c1} + m_2 r_{c2}) / (m_q + m_1 + m_2)`.

    Examples
    --------
    >>> import numpy as np
    >>> from qarm_ctrl.params import QuadArmParams
    >>> x = np.zeros(14); x[12] = -np.pi / 2
    >>> bool(system_com(x, QuadArmParams())[2] < 0.0)  # hanging arm lowers the CoM
    True
    """
    bodies = _bodies(state, params)
    return sum(b.mass * b.com for b in bodies) / sum(b.mass for b in bodies)


def linear_momentum(state: ArrayLike, params: QuadArmParams) -> FloatArray:
    r"""Total linear momentum :math:`\sum_i m_i v_{ci}` in world axes [kg m/s], shape (3,).

    Examples
    --------
    >>> import numpy as np
    >>> from qarm_ctrl.params import QuadArmParams
    >>> p = QuadArmParams()
    >>> x = np.zeros(14); x[6] = 2.0
    >>> bool(np.allclose(linear_momentum(x, p), [2.0 * p.m_total, 0.0, 0.0]))
    True
    """
    return sum(b.mass * b.v_com for b in _bodies(state, params))


def angular_momentum(
    state: ArrayLike,
    params: QuadArmParams,
    about: Literal["com", "origin"] | ArrayLike = "com",
) -> FloatArray:
    r"""Total angular momentum of the three bodies in world axes [kg m^2/s], shape (3,).

    .. math::

        H_P = \sum_i \left[(r_{ci} - r_P) \times m_i v_{ci} + I_i^g \omega_i\right],

    with :math:`I_i^g` each body's inertia about its own CoM rotated into world
    axes and :math:`v_{ci}` absolute (world-frame) velocities.

    Parameters
    ----------
    state : array_like, shape (14,)
    params : QuadArmParams
    about : {"com", "origin"} or array_like, shape (3,)
        ``"com"``: the system centre of mass (:func:`system_com`), the
        default; ``"origin"``: the world origin; or a point fixed in the world
        frame, world coordinates [m].

    Examples
    --------
    >>> import numpy as np
    >>> from qarm_ctrl.params import QuadArmParams
    >>> p = QuadArmParams()
    >>> x = np.zeros(14); x[11] = 1.0; x[12] = -np.pi / 2  # yaw spin, arm hanging
    >>> h = angular_momentum(x, p)
    >>> bool(np.isclose(h[2], p.I_z + p.I_z1 + p.I_x2))
    True
    """
    bodies = _bodies(state, params)
    if isinstance(about, str):
        if about == "com":
            r_P = sum(b.mass * b.com for b in bodies) / sum(b.mass for b in bodies)
        elif about == "origin":
            r_P = np.zeros(3)
        else:
            raise ValueError(f"about must be 'com', 'origin' or a point (3,); got {about!r}")
    else:
        r_P = _vec3(about, "about")
    return sum(
        np.cross(b.com - r_P, b.mass * b.v_com) + b.inertia @ b.omega for b in bodies
    )


def kinetic_energy(state: ArrayLike, params: QuadArmParams) -> float:
    r"""Total kinetic energy of the three bodies [J].

    .. math::

        K = \sum_i \tfrac12 m_i |v_{ci}|^2 + \tfrac12 \omega_i^T I_i^g \omega_i

    Examples
    --------
    >>> import numpy as np
    >>> from qarm_ctrl.params import QuadArmParams
    >>> p = QuadArmParams()
    >>> x = np.zeros(14); x[8] = 1.0
    >>> bool(np.isclose(kinetic_energy(x, p), 0.5 * p.m_total))
    True
    """
    return float(
        sum(
            0.5 * b.mass * (b.v_com @ b.v_com) + 0.5 * (b.omega @ b.inertia @ b.omega)
            for b in _bodies(state, params)
        )
    )


def potential_energy(state: ArrayLike, params: QuadArmParams) -> float:
    r"""Gravitational potential energy :math:`g \sum_i m_i z_{ci}` [J], zero at z = 0.

    Examples
    --------
    >>> import numpy as np
    >>> from qarm_ctrl.params import QuadArmParams
    >>> p = QuadArmParams()
    >>> x = np.zeros(14); x[2] = 1.0; x[12] = np.pi / 2  # arm straight up
    >>> bool(np.isclose(potential_energy(x, p),
    ...                 p.g * (p.m_q + p.m_1 * (1 - p.L_1 / 2)
    ...                        + p.m_2 * (1 - p.L_1 + p.L_2 / 2))))
    True
    """
    return float(sum(params.g * b.mass * b.com[2] for b in _bodies(state, params)))
