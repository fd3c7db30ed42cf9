r"""The transfer functions of the paper's observer design, from the linearisation.

:func:`transfer_functions` returns, per attitude axis (``"roll"``, ``"pitch"``,
``"yaw"``), the actual torque -> angle dynamics ``G`` of the locked-joint hover
linearisation, the observer's nominal model ``G_n`` (:func:`nominal_model`), its filter
``Q`` (:func:`q_filter`) and the force -> equivalent torque ``G_d`` (also
:func:`force_transfer_functions`), with the open-loop force -> position paths and the
neglected couplings (:class:`TransferFunctions`, :class:`Coupling`);
:func:`clean_transfer`, :func:`minimal_realization` and :func:`siso_transfer` are the
numerical helpers.

See docs/linear.md, section '2. The transfer functions at a glance' (and sections 3-8,
one per transfer function).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from math import comb

import control
import numpy as np
from scipy.signal import BadCoefficients

from qarm_ctrl.linear.linearize import linearize_hover
from qarm_ctrl.params import ControllerGains, QuadArmParams, gains_preset

__all__ = [
    "AXES",
    "TransferFunctions",
    "Coupling",
    "transfer_functions",
    "force_transfer_functions",
    "q_filter",
    "nominal_model",
    "siso_transfer",
    "minimal_realization",
    "clean_transfer",
]

AXES = ("roll", "pitch", "yaw")
_ANGLE = {"roll": "phi", "pitch": "theta", "yaw": "psi"}
_RATE = {"roll": "wx", "pitch": "wy", "yaw": "wz"}
_TORQUE = {"roll": "tau_x", "pitch": "tau_y", "yaw": "tau_z"}
_FORCE = {"roll": "fe_y", "pitch": "fe_x", "yaw": "fe_y"}
_BANDWIDTH = {"roll": "g_1", "pitch": "g_2", "yaw": "g_3"}


def _trim(poly: np.ndarray, rel: float = 1e-12) -> np.ndarray:
    """Drop leading coefficients that are round-off relative to the largest."""
    poly = np.atleast_1d(np.asarray(poly, dtype=float))
    big = np.abs(poly).max(initial=0.0)
    keep = np.nonzero(np.abs(poly) > rel * big)[0]
    return poly[keep[0]:] if keep.size else np.zeros(1)


def _root_scale(monic: np.ndarray) -> float:
    """A bound on the root magnitudes of a monic polynomial (Fujiwara-like)."""
    k = np.arange(1, monic.size)
    return float(np.max(np.abs(monic[1:]) ** (1.0 / k), initial=0.0))


def _snap_coefficients(num: np.ndarray, den: np.ndarray, tol: float):
    """Zero the coefficients that are round-off on the frequency scale of the system.

    Coefficient :math:`c_k` of :math:`s^{n-k}` in a monic polynomial is compared
    with :math:`\\rho^k`, :math:`\\rho` the root scale of numerator and
    denominator: a multiple root at the origin perturbed by round-off (the
    :math:`\\epsilon^{1/k}` sensitivity of a k-fold root) becomes exactly zero.
    """
    n0, d0 = num[0], den[0]
    num_m, den_m = num / n0, den / d0
    rho = max(1.0, _root_scale(num_m), _root_scale(den_m))
    for poly in (num_m, den_m):
        k = np.arange(poly.size)
        poly[np.abs(poly) < tol * rho**k] = 0.0
    return num_m * n0, den_m * d0


def clean_transfer(sys, *, tol: float = 1e-7) -> control.TransferFunction:
    """A SISO transfer function with round-off removed from its poles and zeros.

    Poles and zeros within ``tol`` (relative to the largest pole/zero magnitude,
    at least 1) of the origin are snapped to it, imaginary parts below ``tol``
    are dropped, and pole-zero pairs closer than ``tol`` cancel.  This is what
    turns a numerically computed :math:`1/(J s^2)` back into a clean double
    integrator (python-control issues #784, #1191).
    """
    tf = control.tf(sys)
    num, den = _trim(tf.num[0][0]), _trim(tf.den[0][0])
    if not np.any(num):
        return control.tf([0.0], [1.0], inputs=tf.input_labels, outputs=tf.output_labels,
                          name=tf.name)
    num, den = _snap_coefficients(num, den, 1e-9)
    zeros, poles = np.roots(num), np.roots(den)
    scale = max(1.0, float(np.abs(np.concatenate([zeros, poles])).max(initial=0.0)))

    def snap(r):
        r = np.where(np.abs(r) < tol * scale, 0.0, r)
        return np.where(np.abs(np.imag(r)) < tol * scale, np.real(r), r)

    zeros, poles = list(snap(zeros)), list(snap(poles))
    for z in list(zeros):
        match = [k for k, p in enumerate(poles) if abs(p - z) < tol * scale]
        if match:
            poles.pop(match[0])
            zeros.remove(z)
    gain = num[0] / den[0]  # high-frequency gain: leading coefficients
    num = np.real(gain * np.poly(zeros)) if zeros else np.array([gain])
    den = np.real(np.poly(poles)) if poles else np.array([1.0])
    num, den = _snap_coefficients(num, den, 1e-9)
    return control.tf(num, den, inputs=tf.input_labels, outputs=tf.output_labels, name=tf.name)


def _reachable_basis(A: np.ndarray, B: np.ndarray, tol: float) -> np.ndarray:
    """Orthonormal basis of the reachable subspace of (A, B) (orthogonal staircase)."""
    n = A.shape[0]
    V = np.zeros((n, 0))
    W = B
    scale = max(1.0, np.linalg.norm(A, 2), np.linalg.norm(B, 2))
    while V.shape[1] < n:
        W = W - V @ (V.T @ W)
        U, sv, _ = np.linalg.svd(W, full_matrices=False)
        rank = int(np.sum(sv > tol * scale))
        if rank == 0:
            break
        new = U[:, :rank]
        new = new - V @ (V.T @ new)          # re-orthogonalise against round-off
        new, _ = np.linalg.qr(new)
        V = np.hstack([V, new])
        W = A @ new
    return V


def minimal_realization(sys: control.StateSpace, *, tol: float = 1e-10) -> control.StateSpace:
    """Controllable and observable part of a state-space model (no slycot needed).

    An orthogonal staircase keeps the reachable subspace, then, on the dual
    system, the observable part of that.  Used for the small SISO paths of the
    linearised vehicle, whose many uncontrollable or unobservable modes at the
    origin would otherwise turn into ill-conditioned multiple roots.
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    V = _reachable_basis(A, B, tol)
    A, B, C = V.T @ A @ V, V.T @ B, C @ V
    W = _reachable_basis(A.T, C.T, tol)
    A, B, C = W.T @ A @ W, W.T @ B, C @ W
    return control.ss(A, B, C, D)


def siso_transfer(sys: control.StateSpace, output: str, input: str,
                  *, name: str | None = None) -> control.TransferFunction:
    """The clean SISO transfer function ``output <- input`` of a named state-space model."""
    sub = sys[sys.output_labels.index(output), sys.input_labels.index(input)]
    sub = minimal_realization(sub)
    if sub.nstates == 0:
        tf = control.tf([float(sub.D[0, 0])], [1.0])
    else:
        with warnings.catch_warnings():
            # Tiny numerator coefficients are round-off; clean_transfer removes them.
            warnings.simplefilter("ignore", BadCoefficients)
            tf = clean_transfer(control.ss2tf(sub))
    return control.tf(tf.num[0][0], tf.den[0][0], inputs=[input], outputs=[output],
                      name=name or f"{output}<-{input}")


def _positive(value, what: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{what} = {value!r}: must be a finite number > 0")
    return v


def q_filter(bandwidth: float, order: int = 1, relative_degree: int | None = None,
             *, name: str = "Q") -> control.TransferFunction:
    r"""The observer filter :math:`Q(s)`, a binomial low-pass with :math:`Q(0) = 1`.

    .. math::

        Q(s) = \frac{\sum_{k=0}^{n-r} \binom{n}{k} (\tau s)^k}{(\tau s + 1)^n},
        \qquad \tau = 1/g,

    with order :math:`n` and relative degree :math:`r` (default :math:`r = n`,
    i.e. :math:`(g/(s+g))^n`).  ``order=1`` is the paper's :math:`g/(s+g)`.

    Parameters
    ----------
    bandwidth : float
        :math:`g` [rad/s] (the corner frequency of each factor).
    order : int
        :math:`n \ge 1`.
    relative_degree : int, optional
        :math:`1 \le r \le n`.
    name : str
        Name of the returned system.

    Examples
    --------
    >>> Q = q_filter(3.0)
    >>> float(Q(0).real), Q.poles().tolist()
    (1.0, [(-3+0j)])
    """
    g = _positive(bandwidth, "observer bandwidth")
    if not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"Q order = {order!r}: must be an integer >= 1")
    r = order if relative_degree is None else relative_degree
    if not isinstance(r, (int, np.integer)) or not 1 <= r <= order:
        raise ValueError(f"Q relative degree = {relative_degree!r}: must be an integer "
                         f"from 1 to the order {order}")
    # Multiplied through by g^n: monic denominator (s + g)^n, printed as g/(s + g).
    num = np.zeros(order - r + 1)
    for k in range(order - r + 1):
        num[order - r - k] = comb(order, k) * g ** (order - k)
    den = np.poly([-g] * order)
    return control.tf(num, den, name=name)


def nominal_model(inertia: float, *, name: str = "G_n") -> control.TransferFunction:
    """The nominal torque -> angle model :math:`1/(J_n s^2)` [rad/(N m)]."""
    J = _positive(inertia, "nominal inertia")
    return control.tf([1.0], [J, 0.0, 0.0], name=name)


@dataclass(frozen=True)
class Coupling:
    """A cross-coupling the per-axis picture neglects.

    Attributes
    ----------
    transfer : control.TransferFunction
        The coupling path (``output <- input``).
    equivalent : control.TransferFunction
        The coupling expressed as an equivalent torque on the affected axis:
        coupling path divided by that axis's own torque -> angle path.
    size : float
        ``|equivalent(j)|`` at 1 rad/s, in the unit of ``unit``.
    unit : str
    description : str
    """

    transfer: control.TransferFunction
    equivalent: control.TransferFunction
    size: float
    unit: str
    description: str


@dataclass(frozen=True)
class TransferFunctions:
    """G, G_n, Q, G_d per axis, plus force -> position paths and couplings.

    Attributes
    ----------
    G, G_n, Q, G_d : dict of str -> control.TransferFunction
        Keyed ``"roll"``, ``"pitch"``, ``"yaw"`` (docs/linear.md §2-§6).
    force_to_position : dict of str -> control.TransferFunction
        ``"x"``: ``fe_x -> x``; ``"y"``: ``fe_y -> y`` of the open-loop vehicle.
    couplings : dict of str -> Coupling
    inertia : dict of str -> float
        :math:`J` of ``G`` per axis (about the system centre of mass) [kg m^2].
    nominal_inertia : dict of str -> float
        :math:`J_n` of ``G_n`` per axis [kg m^2].
    q1 : float
        Arm angle of the linearisation [rad].
    plant : control.StateSpace
        The locked-joint linearisation they come from.
    """

    G: dict
    G_n: dict
    Q: dict
    G_d: dict
    force_to_position: dict
    couplings: dict
    inertia: dict
    nominal_inertia: dict
    q1: float
    plant: control.StateSpace

    def summary(self) -> str:
        """A plain-text table of the transfer functions and couplings."""
        lines = [f"transfer functions at hover, arm at q1 = {self.q1:.4f} rad"]
        for axis in AXES:
            lines.append(
                f"  {axis:<5}  J = {self.inertia[axis]:.6g} kg m^2 (G = 1/(J s^2)),  "
                f"J_n = {self.nominal_inertia[axis]:.6g},  J/J_n = "
                f"{self.inertia[axis] / self.nominal_inertia[axis]:.4f},  "
                f"G_d(0) = {_dc(self.G_d[axis]):.6g} N m/N")
        lines.append("  couplings neglected by the per-axis picture (|equivalent| at 1 rad/s):")
        for key, c in self.couplings.items():
            lines.append(f"    {key:<14} {c.size:<8.4g} {c.unit:<8} {c.description}")
        return "\n".join(lines)


def _dc(tf) -> float:
    value = tf(0.0)
    return float(np.real(value))


def _double_integrator_inertia(tf: control.TransferFunction) -> float:
    """J of a clean 1/(J s^2); NaN if ``tf`` is not of that form."""
    num = np.trim_zeros(tf.num[0][0], "f")
    den = np.trim_zeros(tf.den[0][0], "f")
    if num.size == 1 and den.size == 3 and den[1] == 0 and den[2] == 0:
        return float(den[0] / num[0])
    return math.nan


def _ratio(a: control.TransferFunction, b: control.TransferFunction, name: str):
    ratio = clean_transfer(a / b)
    return control.tf(ratio.num[0][0], ratio.den[0][0], name=name)


def _axis_transfers(plant: control.StateSpace, axis: str):
    """G (torque -> angle) and G_d (end-effector force -> equivalent torque) of one axis."""
    angle, torque, force = _ANGLE[axis], _TORQUE[axis], _FORCE[axis]
    G = siso_transfer(plant, angle, torque, name=f"G_{axis}")
    gd = _ratio(siso_transfer(plant, angle, force), G, f"G_d_{axis}")
    G_d = control.tf(*_coeffs(gd), inputs=[force], outputs=[f"{torque}_eq"],
                     name=f"G_d_{axis}")
    return G, G_d


def force_transfer_functions(params: QuadArmParams | None = None, *,
                             q1: float = -math.pi / 2) -> dict[str, control.TransferFunction]:
    """``G_d`` per axis alone (what the force feed-forward needs): the end-effector
    force seen as an equivalent attitude torque, as in :func:`transfer_functions`.

    Examples
    --------
    >>> round(_dc(force_transfer_functions()["roll"]), 4)   # lever arm of fe_y [m]
    0.4083
    """
    plant = linearize_hover(params or QuadArmParams(), q1=q1, joint="locked")
    return {axis: _axis_transfers(plant, axis)[1] for axis in AXES}


def transfer_functions(
    params: QuadArmParams | None = None,
    gains: ControllerGains | None = None,
    *,
    q1: float = -math.pi / 2,
    nominal_inertia: dict | tuple | None = None,
    q_order: int = 1,
    q_relative_degree: int | None = None,
) -> TransferFunctions:
    """G, G_n, Q and G_d per attitude axis for the vehicle with the arm at ``q1``.

    Parameters
    ----------
    params : QuadArmParams, optional
        The paper's parameters by default.
    gains : ControllerGains, optional
        Observer bandwidths ``g_1, g_2, g_3`` [rad/s]; the ``"paper-hover"``
        preset (Table 3, ``g_1 = g_2``) by default.
    q1 : float
        Arm angle [rad] (``-pi/2``: hanging).
    nominal_inertia : (J_roll, J_pitch, J_yaw) or dict, optional
        Inertias of ``G_n`` [kg m^2]; the bare quadrotor's ``(I_x, I_y, I_z)``
        by default.
    q_order, q_relative_degree : int
        Order and relative degree of ``Q`` (see :func:`q_filter`).

    Examples
    --------
    >>> tfs = transfer_functions()
    >>> round(tfs.inertia["pitch"], 5)          # about the system centre of mass
    0.0839
    >>> round(_dc(tfs.G_d["roll"]), 4)          # lever arm of fe_y [m]
    0.4083
    """
    params = params or QuadArmParams()
    gains = gains or gains_preset("paper-hover")
    if nominal_inertia is None:
        nominal = {"roll": params.I_x, "pitch": params.I_y, "yaw": params.I_z}
    elif isinstance(nominal_inertia, dict):
        unknown = set(nominal_inertia) - set(AXES)
        if unknown or len(nominal_inertia) != 3:
            raise ValueError(f"nominal_inertia keys must be {', '.join(AXES)}; "
                             f"got {', '.join(map(str, nominal_inertia))}")
        nominal = {a: _positive(nominal_inertia[a], f"nominal_inertia[{a!r}]") for a in AXES}
    else:
        values = tuple(nominal_inertia)
        if len(values) != 3:
            raise ValueError(f"nominal_inertia = {nominal_inertia!r}: give three inertias "
                             "(roll, pitch, yaw) in kg m^2")
        nominal = {a: _positive(v, f"nominal_inertia[{a!r}]")
                   for a, v in zip(AXES, values, strict=True)}

    plant = linearize_hover(params, q1=q1, joint="locked")
    G, G_n, Q, G_d, J = {}, {}, {}, {}, {}
    for axis in AXES:
        angle, torque = _ANGLE[axis], _TORQUE[axis]
        G[axis], G_d[axis] = _axis_transfers(plant, axis)
        J[axis] = _double_integrator_inertia(G[axis])
        G_n[axis] = control.tf(*_coeffs(nominal_model(nominal[axis])), inputs=[torque],
                               outputs=[angle], name=f"G_n_{axis}")
        q = q_filter(getattr(gains, _BANDWIDTH[axis]), q_order, q_relative_degree)
        Q[axis] = control.tf(*_coeffs(q), inputs=[f"{torque}_dis"],
                             outputs=[f"{torque}_hat"], name=f"Q_{axis}")

    force_to_position = {
        "x": siso_transfer(plant, "x", "fe_x", name="x<-fe_x"),
        "y": siso_transfer(plant, "y", "fe_y", name="y<-fe_y"),
    }
    free = linearize_hover(params, q1=q1, joint="free")
    couplings = {}

    def add(key, sys, out, inp, own_axis, unit, description):
        path = siso_transfer(sys, out, inp)
        eq = _ratio(path, G[own_axis], f"{key}_equivalent")
        size = float(abs(eq(1j)))
        couplings[key] = Coupling(path, eq, size, unit, description)

    add("yaw->roll", plant, "phi", "tau_z", "roll", "N m/N m",
        "yaw torque seen on roll (arm's product of inertia I_xz)")
    add("roll->yaw", plant, "psi", "tau_x", "yaw", "N m/N m",
        "roll torque seen on yaw (arm's product of inertia I_xz)")
    add("thrust->pitch", plant, "theta", "T", "pitch", "N m/N",
        "thrust change seen as pitch torque (centre-of-mass offset along x)")
    add("joint->pitch", free, "theta", "tau_j", "pitch", "N m/N m",
        "joint motor torque seen as pitch torque (reaction through the arm)")
    return TransferFunctions(G, G_n, Q, G_d, force_to_position, couplings, J, nominal,
                             float(q1), plant)


def _coeffs(tf: control.TransferFunction):
    return tf.num[0][0], tf.den[0][0]
