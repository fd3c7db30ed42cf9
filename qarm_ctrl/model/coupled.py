r"""Exact coupled forward dynamics of the quadrotor with its arm (compiled).

The equations :math:`M(q)\,\dot u = F(q, u, \text{inputs})` come from Kane's
method (:mod:`qarm_ctrl.model.derivation`, generated into ``_kane_code.py``);
here they are solved for the accelerations (a 7x7 Cholesky factorisation; with
the joint acceleration imposed, a 3x3 Schur complement) and completed with the
kinematic equations (ZYX Euler rates,
:math:`\dot\Theta = W(\phi, \theta)\,\omega`, docs/assumptions.md §5).  The whole
vehicle is solved at once, so the arm's reaction on the quadrotor is exact and
there is no algebraic loop (docs/assumptions.md §3).

Two forms of the joint:

* **torque-driven** -- the motor torque ``tau_j`` is an input and ``q1, dq1``
  evolve with the dynamics (:func:`state_derivative`);
* **prescribed** -- the joint acceleration ``ddq1`` is imposed exactly (as in
  the paper's first scenario) and the torque this takes is returned
  (:func:`prescribed_state_derivative`).

The compiled kernels (``*_kernel``) take plain float64 arrays: the 14-state,
the 8-input vector and ``QuadArmParams.as_array()``; they allocate only a few
small work arrays and can be called from other compiled code.
"""

from __future__ import annotations

import numba
import numpy as np

from qarm_ctrl.model._kane_code import mass_forcing
from qarm_ctrl.model._kane_jacobian import jacobians as _generated_jacobians
from qarm_ctrl.model.kinematics import STATE_NAMES
from qarm_ctrl.params import QuadArmParams

__all__ = [
    "STATE_NAMES",
    "INPUT_NAMES",
    "PRESCRIBED_INPUT_NAMES",
    "mass_matrix_forcing",
    "state_derivative",
    "prescribed_state_derivative",
    "dynamics_jacobians",
    "state_derivative_kernel",
    "prescribed_state_derivative_kernel",
    "end_effector_kernel",
    "with_payload",
    "PAYLOAD_SLOT",
    "pickup_jump",
]

INPUT_NAMES = ("T", "tau_x", "tau_y", "tau_z", "tau_j", "fe_x", "fe_y", "fe_z")
PRESCRIBED_INPUT_NAMES = ("T", "tau_x", "tau_y", "tau_z", "ddq1", "fe_x", "fe_y", "fe_z")


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _kinematic_rates(state, out):  # pragma: no cover - compiled
    """Position and Euler-angle rates (rows 0-5 of the state derivative)."""
    phi, theta = state[3], state[4]
    wx, wy, wz = state[9], state[10], state[11]
    sphi, cphi = np.sin(phi), np.cos(phi)
    ctheta = np.cos(theta)
    ttheta = np.sin(theta) / ctheta
    out[0] = state[6]
    out[1] = state[7]
    out[2] = state[8]
    out[3] = wx + sphi * ttheta * wy + cphi * ttheta * wz
    out[4] = cphi * wy - sphi * wz
    out[5] = (sphi * wy + cphi * wz) / ctheta
    out[12] = state[13]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cholesky_solve(M, b, n, out):  # pragma: no cover - compiled
    """Solve the leading n x n block of the SPD matrix M for b; M is overwritten."""
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= M[j, k] * M[j, k]
        M[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= M[i, k] * M[j, k]
            M[i, j] = s / M[j, j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= M[i, k] * out[k]
        out[i] = s / M[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= M[k, i] * out[k]
        out[i] = s / M[i, i]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def state_derivative_kernel(state, inputs, p, out):  # pragma: no cover - compiled
    """Write d(state)/dt (14,) for the torque-driven joint into ``out``."""
    M = np.empty((7, 7))
    F = np.empty(7)
    acc = np.empty(7)
    mass_forcing(state, inputs, p, M, F)
    _cholesky_solve(M, F, 7, acc)
    _kinematic_rates(state, out)
    for k in range(6):
        out[6 + k] = acc[k]
    out[13] = acc[6]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def prescribed_state_derivative_work(state, inputs, p, out, M, F):  # pragma: no cover
    """:func:`prescribed_state_derivative_force_work` without a body force."""
    return prescribed_state_derivative_force_work(state, inputs, p, out, M, F, 0.0, 0.0, 0.0)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def prescribed_state_derivative_force_work(state, inputs, p, out, M, F, fb0, fb1,
                                           fb2):  # pragma: no cover
    r""":func:`prescribed_state_derivative_kernel` with caller-owned work space.

    ``M`` (7, 7) and ``F`` (7,) are float64 scratch arrays; nothing is allocated
    and no array view is made (numba counts references to views atomically, which
    showed in the simulator's profile), which matters inside the integrator loop.

    ``inputs[4]`` is ``ddq1``.  ``mass_forcing`` reads that slot as ``tau_j``,
    which enters ``F[6]`` alone with unit coefficient, so ``F[6] - ddq1`` is the
    joint-row forcing at ``tau_j = 0``.  ``fb0, fb1, fb2``: a force [N] at the body
    origin in world axes (the wind's, :mod:`qarm_ctrl.simulation.wind`); its
    generalised force is itself on the three translational rows and nothing on the
    others (the partial velocities of the body origin are the identity for the
    world-frame speeds and zero for the body rates and the joint rate).  The first six rows of
    :math:`M\dot u = F` are then solved for the body accelerations by block
    elimination: the translational block of ``M`` is the total mass times the
    identity (the generalised speeds are the world-frame velocity of the body
    origin; a test checks it), so only the 3 x 3 Schur complement
    :math:`S = J - C^T C / m` of the rotational block is solved, in closed form.
    """
    mass_forcing(state, inputs, p, M, F)
    ddq1 = inputs[4]
    m = M[0, 0]
    # Right-hand sides with the joint acceleration moved over: f (translation), r (rotation).
    f0 = F[0] + fb0 - M[0, 6] * ddq1
    f1 = F[1] + fb1 - M[1, 6] * ddq1
    f2 = F[2] + fb2 - M[2, 6] * ddq1
    r0 = F[3] - M[3, 6] * ddq1 - (M[0, 3] * f0 + M[1, 3] * f1 + M[2, 3] * f2) / m
    r1 = F[4] - M[4, 6] * ddq1 - (M[0, 4] * f0 + M[1, 4] * f1 + M[2, 4] * f2) / m
    r2 = F[5] - M[5, 6] * ddq1 - (M[0, 5] * f0 + M[1, 5] * f1 + M[2, 5] * f2) / m
    s00 = M[3, 3] - (M[0, 3] * M[0, 3] + M[1, 3] * M[1, 3] + M[2, 3] * M[2, 3]) / m
    s01 = M[3, 4] - (M[0, 3] * M[0, 4] + M[1, 3] * M[1, 4] + M[2, 3] * M[2, 4]) / m
    s02 = M[3, 5] - (M[0, 3] * M[0, 5] + M[1, 3] * M[1, 5] + M[2, 3] * M[2, 5]) / m
    s11 = M[4, 4] - (M[0, 4] * M[0, 4] + M[1, 4] * M[1, 4] + M[2, 4] * M[2, 4]) / m
    s12 = M[4, 5] - (M[0, 4] * M[0, 5] + M[1, 4] * M[1, 5] + M[2, 4] * M[2, 5]) / m
    s22 = M[5, 5] - (M[0, 5] * M[0, 5] + M[1, 5] * M[1, 5] + M[2, 5] * M[2, 5]) / m
    # Symmetric 3 x 3 solve by cofactors (S is SPD because M is).
    c00 = s11 * s22 - s12 * s12
    c01 = s02 * s12 - s01 * s22
    c02 = s01 * s12 - s02 * s11
    c11 = s00 * s22 - s02 * s02
    c12 = s01 * s02 - s00 * s12
    c22 = s00 * s11 - s01 * s01
    inv_det = 1.0 / (s00 * c00 + s01 * c01 + s02 * c02)
    w0 = (c00 * r0 + c01 * r1 + c02 * r2) * inv_det
    w1 = (c01 * r0 + c11 * r1 + c12 * r2) * inv_det
    w2 = (c02 * r0 + c12 * r1 + c22 * r2) * inv_det
    a0 = (f0 - M[0, 3] * w0 - M[0, 4] * w1 - M[0, 5] * w2) / m
    a1 = (f1 - M[1, 3] * w0 - M[1, 4] * w1 - M[1, 5] * w2) / m
    a2 = (f2 - M[2, 3] * w0 - M[2, 4] * w1 - M[2, 5] * w2) / m
    tau_j = (M[6, 0] * a0 + M[6, 1] * a1 + M[6, 2] * a2 + M[6, 3] * w0 + M[6, 4] * w1
             + M[6, 5] * w2 + M[6, 6] * ddq1 - (F[6] - ddq1))
    _kinematic_rates(state, out)
    out[6] = a0
    out[7] = a1
    out[8] = a2
    out[9] = w0
    out[10] = w1
    out[11] = w2
    out[13] = ddq1
    return tau_j


@numba.njit(cache=True, nogil=True, error_model="numpy")
def prescribed_state_derivative_kernel(state, inputs, p, out):  # pragma: no cover - compiled
    """Write d(state)/dt (14,) with the joint acceleration ``inputs[4]`` imposed.

    Returns the joint torque tau_j that imposes it.
    """
    return prescribed_state_derivative_work(state, inputs, p, out, np.empty((7, 7)),
                                            np.empty(7))


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def end_effector_kernel(state, p, out):  # pragma: no cover - compiled
    """Write the end-effector position in world axes (3,) into ``out``."""
    phi, theta, psi, q1 = state[3], state[4], state[5], state[12]
    L_1, L_2 = p[12], p[13]
    bx = L_2 * np.cos(q1)
    bz = -L_1 + L_2 * np.sin(q1)
    sf, cf = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    sp_, cp = np.sin(psi), np.cos(psi)
    # First and third columns of R = Rz(psi) Ry(theta) Rx(phi); by = 0.
    out[0] = state[0] + cp * ct * bx + (sf * sp_ + cf * cp * st) * bz
    out[1] = state[1] + ct * sp_ * bx + (cf * sp_ * st - sf * cp) * bz
    out[2] = state[2] - st * bx + cf * ct * bz


#: The kernel vector's slot of the payload mass (``QuadArmParams.KERNEL_EXTRA``).
PAYLOAD_SLOT = len(QuadArmParams.KERNEL_FIELDS)


def with_payload(p: np.ndarray, mass: float) -> np.ndarray:
    """A copy of the kernel parameter vector ``p`` with a point mass ``mass`` [kg] held
    at the end effector (docs/assumptions.md §27).

    Parameters
    ----------
    p : ndarray
        ``QuadArmParams.as_array()`` (or a vector from this function).
    mass : float
        The payload's mass [kg], finite and >= 0.
    """
    mass = float(mass)
    if not (np.isfinite(mass) and mass >= 0.0):
        raise ValueError(f"payload.mass = {mass!r}: must be a finite number >= 0 [kg]")
    out = np.array(p, dtype=np.float64)
    out[PAYLOAD_SLOT] = mass
    return out


def _param_array(params: QuadArmParams | None, payload: float = 0.0) -> np.ndarray:
    if params is None:
        params = QuadArmParams()
    if isinstance(params, QuadArmParams):
        return with_payload(params.as_array(), payload) if payload else params.as_array()
    raise TypeError(f"params must be a QuadArmParams, got {type(params).__name__}")


def _vector(value, n: int, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise ValueError(f"{what} must have shape ({n},), got {arr.shape}")
    return np.ascontiguousarray(arr)


def mass_matrix_forcing(state, inputs, params: QuadArmParams | None = None, *,
                        compiled: bool = True, payload: float = 0.0):
    """Evaluate Kane's mass matrix ``M`` (7, 7) and forcing ``F`` (7,).

    Parameters
    ----------
    state : array_like, shape (14,)
        ``x, y, z, phi, theta, psi, vx, vy, vz, wx, wy, wz, q1, dq1``.
    inputs : array_like, shape (8,)
        ``T, tau_x, tau_y, tau_z, tau_j, fe_x, fe_y, fe_z``.
    params : QuadArmParams, optional
        Defaults to the paper's (Table 2).
    compiled : bool
        ``False`` runs the same generated code interpreted (about 0.1 ms a call, with
        identical results): for a handful of evaluations, such as a trim, that is
        quicker than loading the compiled kernel from numba's cache (seconds).
    payload : float
        A point mass [kg] held at the end effector (docs/assumptions.md §27).
    """
    M = np.empty((7, 7))
    F = np.empty(7)
    kernel = mass_forcing if compiled else mass_forcing.py_func
    kernel(_vector(state, 14, "state"), _vector(inputs, 8, "inputs"),
           _param_array(params, payload), M, F)
    return M, F


def state_derivative(state, inputs, params: QuadArmParams | None = None, *,
                     payload: float = 0.0) -> np.ndarray:
    """Time derivative of the 14-state for the torque-driven joint.

    Rows 6-11 are the linear acceleration of the body origin in world axes and
    the angular acceleration in body axes; row 13 is the joint acceleration.

    Parameters
    ----------
    state : array_like, shape (14,)
        ``x, y, z, phi, theta, psi, vx, vy, vz, wx, wy, wz, q1, dq1``: body-origin
        position [m] and velocity [m/s] in world axes, ZYX Euler angles [rad], body
        angular velocity in body axes [rad/s], joint angle [rad] and rate [rad/s].
    inputs : array_like, shape (8,)
        ``T, tau_x, tau_y, tau_z, tau_j, fe_x, fe_y, fe_z``: total rotor thrust along
        +z_b [N], rotor torques about the body axes [N m], joint motor torque [N m]
        and the force applied to the end effector, world axes [N].
    params : QuadArmParams, optional
        Defaults to the paper's (Table 2).
    payload : float
        A point mass [kg] held at the end effector (docs/assumptions.md §27).

    Returns
    -------
    ndarray, shape (14,)
        d(state)/dt, in the units of ``state`` per second.

    Examples
    --------
    Hovering with the arm hanging, thrust equal to the total weight:

    >>> import numpy as np
    >>> p = QuadArmParams()
    >>> x = np.zeros(14); x[12] = -np.pi / 2
    >>> u = np.zeros(8); u[0] = p.m_total * p.g
    >>> bool(np.allclose(state_derivative(x, u, p), 0.0, atol=1e-12))
    True
    """
    out = np.empty(14)
    state_derivative_kernel(_vector(state, 14, "state"), _vector(inputs, 8, "inputs"),
                            _param_array(params, payload), out)
    return out


def prescribed_state_derivative(state, inputs, params: QuadArmParams | None = None, *,
                                payload: float = 0.0):
    """State derivative with the joint acceleration imposed, and the torque it takes.

    Parameters
    ----------
    state : array_like, shape (14,)
        ``x, y, z, phi, theta, psi, vx, vy, vz, wx, wy, wz, q1, dq1``, as for
        :func:`state_derivative` ([m], [m/s], [rad], [rad/s]).
    inputs : array_like, shape (8,)
        ``T, tau_x, tau_y, tau_z, ddq1, fe_x, fe_y, fe_z`` -- ``ddq1`` [rad/s^2]
        replaces the joint torque.
    params : QuadArmParams, optional
        Defaults to the paper's (Table 2).
    payload : float
        A point mass [kg] held at the end effector (docs/assumptions.md §27).

    Returns
    -------
    state_dot : ndarray, shape (14,)
    tau_j : float
        Joint motor torque [N m] that produces ``ddq1`` in this state.
    """
    out = np.empty(14)
    tau_j = prescribed_state_derivative_kernel(
        _vector(state, 14, "state"), _vector(inputs, 8, "inputs"),
        _param_array(params, payload), out)
    return out, float(tau_j)


# Rows of the 14-state derivative holding the kinematic rates (q-dot) and the
# accelerations (u-dot), in the order of Kane's q and u vectors.
_QDOT_ROWS = np.array([0, 1, 2, 3, 4, 5, 12])
_UDOT_ROWS = np.array([6, 7, 8, 9, 10, 11, 13])


def dynamics_jacobians(state, inputs, params: QuadArmParams | None = None, *,
                       joint: str = "torque", payload: float = 0.0):
    r"""Exact Jacobians of the state derivative and the end-effector position.

    From the symbolic model (``_kane_jacobian.py``): with :math:`a = M^{-1}F`,
    :math:`\partial a/\partial x = M^{-1}(\partial F/\partial x -
    \partial(M a)/\partial x)` and :math:`\partial a/\partial u =
    M^{-1}\partial F/\partial u`.

    Parameters
    ----------
    state : array_like, shape (14,)
    inputs : array_like, shape (8,)
        For ``joint="locked"`` the ``tau_j`` entry is ignored.
    joint : {"torque", "locked"}
        ``"torque"``: all 14 states and 8 inputs.  ``"locked"``: the joint is
        held at ``state[12]`` by an ideal servo (``dq1 = ddq1 = 0``); ``q1``,
        ``dq1`` and ``tau_j`` drop out, leaving 12 states and 7 inputs.
    payload : float
        A point mass [kg] held at the end effector (docs/assumptions.md §27).

    Returns
    -------
    A : ndarray, (14, 14) or (12, 12)
    B : ndarray, (14, 8) or (12, 7)
    C_ee : ndarray, (3, 14) or (3, 12)
        Jacobian of the end-effector position (world axes) with respect to the
        states.
    """
    x = _vector(state, 14, "state")
    u = _vector(inputs, 8, "inputs")
    if joint not in ("torque", "locked"):
        raise ValueError(f"joint = {joint!r}: must be 'torque' or 'locked'")
    if joint == "locked":
        x = x.copy()
        x[13] = 0.0
        u = u.copy()
        u[4] = 0.0
    M, F = mass_matrix_forcing(x, u, params, payload=payload)
    if joint == "torque":
        acc = np.linalg.solve(M, F)
    else:
        acc = np.zeros(7)
        acc[:6] = np.linalg.solve(M[:6, :6], F[:6])
    dF_dx, dF_du, dMa_dx, dqdot_dx, dee_dx = _generated_jacobians(
        x, u, acc, _param_array(params, payload))
    A = np.zeros((14, 14))
    B = np.zeros((14, 8))
    A[_QDOT_ROWS] = dqdot_dx
    if joint == "torque":
        A[_UDOT_ROWS] = np.linalg.solve(M, dF_dx - dMa_dx)
        B[_UDOT_ROWS] = np.linalg.solve(M, dF_du)
        return A, B, dee_dx
    A[_UDOT_ROWS[:6]] = np.linalg.solve(M[:6, :6], (dF_dx - dMa_dx)[:6])
    B[_UDOT_ROWS[:6]] = np.linalg.solve(M[:6, :6], dF_du[:6])
    keep_x = np.arange(12)
    keep_u = np.array([0, 1, 2, 3, 5, 6, 7])
    return A[np.ix_(keep_x, keep_x)], B[np.ix_(keep_x, keep_u)], dee_dx[:, keep_x]


def pickup_jump(state, params: QuadArmParams | None = None, *, mass: float,
                payload_velocity=(0.0, 0.0, 0.0), before: float = 0.0,
                joint: str = "prescribed") -> np.ndarray:
    r"""The state just after the end effector grabs a point mass (docs/assumptions.md §27).

    The grab is inelastic and instantaneous: the payload moves with the end effector
    from then on.  Only the contact impulse between end effector and payload acts
    impulsively (thrust, gravity and the joint's finite torque do not), so the
    generalised momentum of vehicle plus payload is conserved:

    .. math::  M^+ u^+ = M^- u^- + J_E^T\, m_p v_p,

    with :math:`M^-` the mass matrix before (holding ``before`` kg), :math:`M^+` after
    (``before + mass``), :math:`J_E = \partial v_E / \partial u` the end effector's
    velocity Jacobian and :math:`v_p` the payload's velocity before the grab (at rest:
    0).  With ``joint = "prescribed"`` the joint follows its imposed motion through
    the grab (the servo takes the joint row's impulse), so :math:`\dot q_1` is kept and
    only the six rigid-body rows are conserved; ``"torque"``: all seven.  Positions do
    not jump.

    Parameters
    ----------
    state : array_like, shape (14,)
        The state just before the grab.
    params : QuadArmParams, optional
        Defaults to the paper's (Table 2).
    mass : float
        The payload's mass [kg], >= 0.
    payload_velocity : array_like, shape (3,)
        Its velocity before the grab, world axes [m/s].
    before : float
        The payload already held before the grab [kg].
    joint : {"prescribed", "torque"}
        How the joint moves (see above).

    Returns
    -------
    ndarray, shape (14,)
        The state just after.
    """
    if joint not in ("prescribed", "torque"):
        raise ValueError(f"joint = {joint!r}: must be 'prescribed' or 'torque'")
    x = _vector(state, 14, "state").copy()
    p0 = _param_array(params)
    p_minus, p_plus = with_payload(p0, before), with_payload(p0, before + mass)
    zero = np.zeros(8)
    M_minus, M_plus = np.empty((7, 7)), np.empty((7, 7))
    F = np.empty(7)
    mass_forcing(x, zero, p_minus, M_minus, F)
    mass_forcing(x, zero, p_plus, M_plus, F)
    u = np.array([x[6], x[7], x[8], x[9], x[10], x[11], x[13]])
    J = _generated_jacobians(x, zero, np.zeros(7), p0)[4]   # d ee / d state
    # v_E = d ee/dt = (d ee/d q) q-dot, with q-dot = (v, W w, dq1): J_E = d ee/d u.
    W = np.empty(14)
    JE = np.empty((3, 7))
    for k, row in enumerate((6, 7, 8, 9, 10, 11, 13)):
        e = np.zeros(14)
        e[row] = 1.0
        _kinematic_rates_py(x, e, W)
        JE[:, k] = J @ W
    rhs = M_minus @ u + JE.T @ (float(mass) * np.asarray(payload_velocity, dtype=float))
    if joint == "torque":
        u_plus = np.linalg.solve(M_plus, rhs)
    else:
        u_plus = u.copy()
        u_plus[:6] = np.linalg.solve(M_plus[:6, :6], rhs[:6] - M_plus[:6, 6] * u[6])
    x[[6, 7, 8, 9, 10, 11, 13]] = u_plus
    return x


def _kinematic_rates_py(state, speeds, out):
    """d(q)/dt (rows 0-5, 12 of ``out``; others 0) at the configuration of ``state``
    for the generalised speeds in ``speeds`` (rows 6-11, 13): linear in the speeds."""
    s = state.copy()
    s[6:12] = speeds[6:12]
    s[13] = speeds[13]
    out[:] = 0.0
    _kinematic_rates.py_func(s, out)
