r"""Control allocation ("mixer"): wrench commands to rotor speeds, with saturation.

:func:`mix` maps a wrench request ``U = [T, tau_x, tau_y, tau_z]`` to the four rotor
speeds of the "+" layout (a :class:`MixResult`: speeds, achieved wrench, ``saturated``),
keeping roll/pitch torque first, then thrust, then yaw; :func:`mix_kernel` is the
compiled scalar kernel it and :func:`mixer_iosys` share, :func:`allocation_matrix` and
:func:`rotor_wrench` the forward allocation U1-U4.

See docs/controller.md, section '7. The mixer's saturation policy' (the layout and the
allocation: docs/conventions.md, section '6. Rotors').
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numba
import numpy as np
from numpy.typing import ArrayLike

from qarm_ctrl.model.rotors import wrench_kernel
from qarm_ctrl.params import QuadArmParams

__all__ = [
    "WRENCH_NAMES",
    "COMMAND_NAMES",
    "ROTOR_SPEED_NAMES",
    "MixResult",
    "allocation_matrix",
    "rotor_wrench",
    "mix",
    "mix_kernel",
    "mixer_iosys",
]

#: Names of the achieved wrench, matching the plant's inputs.
WRENCH_NAMES = ("T", "tau_x", "tau_y", "tau_z")
#: Names of the mixer's inputs (the commanded wrench).
COMMAND_NAMES = ("T_cmd", "tau_x_cmd", "tau_y_cmd", "tau_z_cmd")
#: Names of the rotor-speed outputs [rad/s].
ROTOR_SPEED_NAMES = ("omega_1", "omega_2", "omega_3", "omega_4")

# Changes to s_i below this fraction of the problem's scale count as round-off.
_ROUNDOFF = 1.0e-12


@dataclass(frozen=True, eq=False)
class MixResult:
    """Rotor speeds and the wrench they achieve.

    Attributes
    ----------
    omega : ndarray, shape (4,)
        Rotor speeds [rad/s], rotors 1..4.  Within ``[omega_min, omega_max]``
        when the mixer saturates; ``saturate=False``: docs/controller.md §7.3.
    U : ndarray, shape (4,)
        Achieved wrench ``[T, tau_x, tau_y, tau_z]`` [N, N m, N m, N m],
        computed from ``omega`` (the request itself when ``saturate=False``).
    saturated : bool
        True if the request is outside what the speed limits allow (beyond
        round-off), i.e. the saturation policy changed it.
    """

    omega: np.ndarray
    U: np.ndarray
    saturated: bool


def allocation_matrix(params: QuadArmParams | None = None) -> np.ndarray:
    r"""The allocation matrix :math:`A` with :math:`U = A\,\omega^2`.

    Parameters
    ----------
    params : QuadArmParams, optional
        Uses ``d`` [m], ``k_T`` [N s^2] and ``k_Q`` [N m s^2]; the paper's by default.

    Returns
    -------
    ndarray, shape (4, 4)
        Rows ``T, tau_x, tau_y, tau_z``; columns rotors 1..4.  Units
        [N s^2] (row 0), [N m s^2] (rows 1--3).

    Examples
    --------
    >>> from qarm_ctrl.params import QuadArmParams
    >>> A = allocation_matrix(QuadArmParams(rotor_coefficients="dimensional"))
    >>> np.round(A / 0.0047, 3)[:3]
    array([[ 1.  ,  1.  ,  1.  ,  1.  ],
           [ 0.  , -0.32,  0.  ,  0.32],
           [-0.32,  0.  ,  0.32,  0.  ]])
    """
    params = params or QuadArmParams()
    kT, kQ, d = params.k_T, params.k_Q, params.d
    return np.array(
        [
            [kT, kT, kT, kT],
            [0.0, -d * kT, 0.0, d * kT],
            [-d * kT, 0.0, d * kT, 0.0],
            [kQ, -kQ, kQ, -kQ],
        ]
    )


def rotor_wrench(omega: ArrayLike, params: QuadArmParams | None = None) -> np.ndarray:
    r"""The wrench of given rotor speeds (forward map, :math:`U = A\,\omega^2`).

    Parameters
    ----------
    omega : array_like, shape (4,) or (n, 4)
        Rotor speeds [rad/s], rotors 1..4 (last axis).
    params : QuadArmParams

    Returns
    -------
    ndarray, shape (4,) or (n, 4)
        ``[T, tau_x, tau_y, tau_z]`` [N, N m, N m, N m].
    """
    w = np.asarray(omega, dtype=float)
    if w.shape[-1:] != (4,):
        raise ValueError(f"omega: expected shape (4,) or (n, 4), got {w.shape}")
    return (w * w) @ allocation_matrix(params).T


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rotor_squares(U1, U2, U3, U4, k_T, k_Q, d):  # pragma: no cover - compiled
    """Collective, pitch, roll and yaw parts (m, p, r, y) of the request [(rad/s)^2]."""
    return U1 / (4.0 * k_T), U3 / (2.0 * d * k_T), U2 / (2.0 * d * k_T), U4 / (4.0 * k_Q)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def mix_kernel(U1, U2, U3, U4, k_T, k_Q, d, omega_min, omega_max):  # pragma: no cover - compiled
    """Saturating mixer on scalars (the policy of docs/controller.md §7); no allocation.

    Parameters
    ----------
    U1, U2, U3, U4 : float
        Requested thrust [N] and roll, pitch, yaw torques [N m]; finite.
    k_T : float
        Thrust per rotor per (rad/s)^2 [N s^2].
    k_Q : float
        Drag torque per rotor per (rad/s)^2 [N m s^2].
    d : float
        Rotor arm [m].
    omega_min, omega_max : float
        Rotor speed limits [rad/s], ``0 <= omega_min < omega_max``.

    Returns
    -------
    tuple
        ``(w1, w2, w3, w4, U1a, U2a, U3a, U4a, saturated)``: rotor speeds
        [rad/s], the achieved wrench [N, N m, N m, N m] and a bool flag.
    """
    lo = omega_min * omega_min
    hi = omega_max * omega_max
    W = hi - lo
    m0, p0, r0, y0 = _rotor_squares(U1, U2, U3, U4, k_T, k_Q, d)
    m, p, r, y = m0, p0, r0, y0
    a = abs(p)
    b = abs(r)
    c = max(a, b)
    if 2.0 * c > W:
        # Step 2: roll/pitch alone do not fit; keep their direction, drop yaw.
        k = W / (2.0 * c)
        p *= k
        r *= k
        a *= k
        b *= k
        y = 0.0
    # Step 3: allowed yaw t = lambda*y, lambda in [0, 1], |t| <= t_max (spread <= W).
    t_max = max(0.5 * (W - a - b), 0.0)
    t_far = min(max(y, -t_max), t_max)
    t_lo = min(t_far, 0.0)
    t_hi = max(t_far, 0.0)
    # Step 4a: reachable collectives.  lo + max(a - t, b + t) is least at
    # t = (a - b)/2 and hi - max(a + t, b - t) greatest at t = (b - a)/2.
    t = min(max(0.5 * (a - b), t_lo), t_hi)
    m_lo = lo + max(a - t, b + t)
    t = min(max(0.5 * (b - a), t_lo), t_hi)
    m_hi = hi - max(a + t, b - t)
    m = min(max(m, m_lo), m_hi)
    # Step 4b: the yaw nearest the request at that collective.
    t_lo = max(t_lo, max(lo + a - m, m - hi + b))
    t_hi = min(t_hi, min(hi - a - m, m - lo - b))
    y = min(max(y, t_lo), t_hi)
    e1 = -p + y
    e2 = -r - y
    e3 = p + y
    e4 = r - y
    # Step 5: clip for round-off only.
    s1 = min(max(m + e1, lo), hi)
    s2 = min(max(m + e2, lo), hi)
    s3 = min(max(m + e3, lo), hi)
    s4 = min(max(m + e4, lo), hi)
    tol = _ROUNDOFF * (hi + abs(m0) + abs(p0) + abs(r0) + abs(y0))
    saturated = (
        abs(s1 - (m0 - p0 + y0)) > tol
        or abs(s2 - (m0 - r0 - y0)) > tol
        or abs(s3 - (m0 + p0 + y0)) > tol
        or abs(s4 - (m0 + r0 - y0)) > tol
    )
    w1 = math.sqrt(s1)
    w2 = math.sqrt(s2)
    w3 = math.sqrt(s3)
    w4 = math.sqrt(s4)
    U1a, U2a, U3a, U4a = wrench_kernel(w1, w2, w3, w4, k_T, k_Q, d)
    return w1, w2, w3, w4, U1a, U2a, U3a, U4a, saturated


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _signed_root(s):  # pragma: no cover - compiled
    return math.copysign(math.sqrt(abs(s)), s)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _unsaturated_kernel(U1, U2, U3, U4, k_T, k_Q, d, omega_min, omega_max):  # pragma: no cover
    """Exact inverse allocation (no limits): signed speeds, request, would-saturate flag."""
    lo = omega_min * omega_min
    hi = omega_max * omega_max
    m, p, r, y = _rotor_squares(U1, U2, U3, U4, k_T, k_Q, d)
    s1 = m - p + y
    s2 = m - r - y
    s3 = m + p + y
    s4 = m + r - y
    tol = _ROUNDOFF * (hi + abs(m) + abs(p) + abs(r) + abs(y))
    smin = min(min(s1, s2), min(s3, s4))
    smax = max(max(s1, s2), max(s3, s4))
    saturated = smin < lo - tol or smax > hi + tol
    return (
        _signed_root(s1), _signed_root(s2), _signed_root(s3), _signed_root(s4),
        U1, U2, U3, U4, saturated,
    )


def _kernel_constants(params: QuadArmParams | None) -> tuple[float, float, float, float, float]:
    """The trailing arguments of :func:`mix_kernel`: ``(k_T, k_Q, d, omega_min, omega_max)``."""
    params = params or QuadArmParams()
    return (params.k_T, params.k_Q, params.d, params.omega_min, params.omega_max)


def mix(
    U: ArrayLike, params: QuadArmParams | None = None, *, saturate: bool = True
) -> MixResult:
    """Rotor speeds for a wrench command, with the saturation policy of docs/controller.md §7.

    Parameters
    ----------
    U : array_like, shape (4,)
        Requested ``[T, tau_x, tau_y, tau_z]`` [N, N m, N m, N m]; finite.
    params : QuadArmParams
        Uses ``d, k_T, k_Q, omega_min, omega_max``.
    saturate : bool, default True
        Apply the speed limits.  With False the exact inverse allocation is
        returned (signed speeds for rotors that would have to reverse).

    Returns
    -------
    MixResult
        Speeds [rad/s], the achieved wrench and the saturation flag.

    Raises
    ------
    ValueError
        If ``U`` does not have shape (4,) or is not finite.

    Examples
    --------
    >>> from qarm_ctrl.params import QuadArmParams
    >>> p = QuadArmParams()
    >>> res = mix([p.m_total * p.g, 0.0, 0.0, 0.0], p)
    >>> bool(np.allclose(res.omega, p.hover_rotor_speed)), res.saturated
    (True, False)
    >>> res = mix([p.m_total * p.g, 0.0, 0.0, 1.0e3], p)   # far too much yaw
    >>> res.saturated, bool(np.isclose(res.U[0], p.m_total * p.g)), round(float(res.U[3]), 3)
    (True, True, 0.156)
    """
    u = np.asarray(U, dtype=float)
    if u.shape != (4,):
        raise ValueError(f"U: expected shape (4,) [T, tau_x, tau_y, tau_z], got {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ValueError(f"U = {u!r}: must be finite")
    kernel = mix_kernel if saturate else _unsaturated_kernel
    out = kernel(u[0], u[1], u[2], u[3], *_kernel_constants(params))
    omega = np.array(out[0:4])
    achieved = np.array(out[4:8])
    omega.setflags(write=False)
    achieved.setflags(write=False)
    return MixResult(omega=omega, U=achieved, saturated=bool(out[8]))


def mixer_iosys(
    params: QuadArmParams | None = None, *, saturate: bool = True, name: str = "mixer",
    wrench_names: tuple[str, str, str, str] | None = WRENCH_NAMES,
    speed_names: tuple[str, str, str, str] = ROTOR_SPEED_NAMES,
) -> control.NonlinearIOSystem:
    """The mixer as a static python-control system (no states).

    Parameters
    ----------
    params : QuadArmParams
    saturate : bool, default True
        As in :func:`mix`.
    name : str, default "mixer"
        System name.
    wrench_names : 4 str or None, optional
        Names of the achieved-wrench outputs (default the plant's input names);
        rename them to add something, e.g. a disturbance, before the plant.
        ``None``: no wrench outputs (the rotor block makes the wrench when the
        rotors lag, :func:`~qarm_ctrl.model.rotors.rotor_iosys`).
    speed_names : 4 str, optional
        Names of the rotor-speed outputs (``omega_1 .. omega_4`` by default; the
        rotor block's commands ``omega_1_cmd ..`` when the rotors lag).

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``T_cmd, tau_x_cmd, tau_y_cmd, tau_z_cmd`` [N, N m, N m, N m];
        outputs ``T, tau_x, tau_y, tau_z`` (the achieved wrench, named like the
        plant's inputs so :func:`control.interconnect` connects them by name) and
        ``omega_1 .. omega_4`` [rad/s].  Static, so its timebase is ``dt=None``
        (python-control's convention for memoryless systems) and it combines
        with continuous or discrete systems.

    Examples
    --------
    >>> from qarm_ctrl.params import QuadArmParams
    >>> sys = mixer_iosys(QuadArmParams())
    >>> sys.nstates, sys.input_labels[0], sys.output_labels[:2]
    (0, 'T_cmd', ['T', 'tau_x'])
    """
    kernel = mix_kernel if saturate else _unsaturated_kernel
    consts = _kernel_constants(params)

    first = 4 if wrench_names is None else 0

    def output(t, x, u, _params):
        out = kernel(float(u[0]), float(u[1]), float(u[2]), float(u[3]), *consts)
        return np.array(out[4:8] + out[0:4])[first:]

    return control.nlsys(
        None,
        output,
        inputs=list(COMMAND_NAMES),
        outputs=list(wrench_names or ()) + list(speed_names),
        dt=None,
        name=name,
    )
