"""Hover trim: the inputs that hold the vehicle level and still at any arm angle.

At rest (all velocities zero) and level (:math:`\\phi = \\theta = 0`), the
accelerations vanish exactly when Kane's forcing vanishes,
:math:`F(q, 0, u) = 0`.  The forcing is affine in the inputs,
:math:`F = F_0(q) + B(q)\\,u`, so the trim is the solution of a small linear
system in the actuated inputs ``T, tau_x, tau_y, tau_z, tau_j`` (the
end-effector force is held at zero).  The equations are consistent for every
arm angle: thrust carries the total weight, the body pitch torque cancels the
arm's weight moment about the body origin, and the joint torque holds link 2
against gravity.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from qarm_ctrl.model.coupled import INPUT_NAMES, mass_matrix_forcing
from qarm_ctrl.model.kinematics import end_effector_position
from qarm_ctrl.params import QuadArmParams

if TYPE_CHECKING:  # pragma: no cover
    import control

__all__ = ["hover_trim", "ACTUATED_INPUTS"]

#: The inputs a trim solves for; the end-effector force stays zero.
ACTUATED_INPUTS = ("T", "tau_x", "tau_y", "tau_z", "tau_j")


def _finite(value, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} = {value!r}: must be a real number") from None
    if not math.isfinite(v):
        raise ValueError(f"{what} = {value!r}: must be finite")
    return v


def hover_trim(
    params: QuadArmParams | None = None,
    *,
    q1: float = -math.pi / 2,
    psi: float = 0.0,
    position=(0.0, 0.0, 0.0),
) -> control.OperatingPoint:
    """Trim of the vehicle hovering level and still with the arm held at ``q1``.

    Parameters
    ----------
    params : QuadArmParams, optional
        The paper's parameters (Table 2) by default.
    q1 : float
        Joint angle [rad]; ``-pi/2`` hangs the arm straight down, ``0`` points it
        forward.
    psi : float
        Yaw angle [rad] (the trim does not depend on it).
    position : sequence of 3 floats
        Position of the body origin [m] (the trim does not depend on it).

    Returns
    -------
    control.OperatingPoint
        ``states`` (14,) and ``inputs`` (8,) ordered as the plant's labels,
        ``outputs`` (17,) the plant's outputs there.

    Examples
    --------
    >>> p = QuadArmParams()
    >>> op = hover_trim(p, q1=0.0)                 # arm pointing forward
    >>> float(round(op.inputs[0] / (p.m_total * p.g), 12))   # thrust / weight
    1.0
    >>> float(round(op.inputs[4], 6))              # joint torque m_2 g L_2/2
    0.43164
    """
    import control

    x, u, y = trim_arrays(params, q1=q1, psi=psi, position=position)
    return control.OperatingPoint(x, u, outputs=y)


def trim_arrays(params: QuadArmParams | None = None, *, q1: float = -math.pi / 2,
                psi: float = 0.0, position=(0.0, 0.0, 0.0)
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`hover_trim` as ``(states, inputs, outputs)`` arrays, without python-control
    (for the command line's quick ``model`` and ``trim``).

    Parameters
    ----------
    params, q1, psi, position
        As for :func:`hover_trim`.
    """
    if params is None:
        params = QuadArmParams()
    q1 = _finite(q1, "q1")
    psi = _finite(psi, "psi")
    pos = np.asarray(position, dtype=float)
    if pos.shape != (3,) or not np.all(np.isfinite(pos)):
        raise ValueError(f"position = {position!r}: must be three finite numbers [m]")

    x = np.zeros(14)
    x[0:3] = pos
    x[5] = psi
    x[12] = q1
    actuated = [INPUT_NAMES.index(n) for n in ACTUATED_INPUTS]
    # Six evaluations: interpreted, they cost less than loading the compiled kernel.
    _, F0 = mass_matrix_forcing(x, np.zeros(8), params, compiled=False)
    B = np.empty((7, len(actuated)))
    for k, i in enumerate(actuated):
        e = np.zeros(8)
        e[i] = 1.0
        B[:, k] = mass_matrix_forcing(x, e, params, compiled=False)[1] - F0
    sol, *_ = np.linalg.lstsq(B, -F0, rcond=None)
    residual = np.abs(B @ sol + F0).max()
    scale = params.m_total * params.g * (params.L_1 + params.L_2) + 1.0
    if residual > 1e-9 * scale:  # pragma: no cover - guards the model, not the user
        raise RuntimeError(f"hover trim is inconsistent (residual {residual:.3g})")

    u = np.zeros(8)
    u[actuated] = sol
    y = np.concatenate([x, end_effector_position(x, params)])
    return x, u, y
