r"""Linearisation of the coupled model about hover.

:func:`linearize_hover` returns the coupled Kane model linearised about the trim of
:func:`~qarm_ctrl.linear.trim.hover_trim` as a named-signal ``control.StateSpace`` in
deviation variables, with exact Jacobians (not finite differences) and the joint
``"locked"`` (the paper's setting), ``"free"`` or closed by a PD ``"servo"``.

See docs/linear.md, section '1. Linearisation about hover' (the joint treatments:
'Three treatments of the joint').
"""

from __future__ import annotations

import math
from typing import Literal

import control
import numpy as np

from qarm_ctrl.linear.trim import hover_trim
from qarm_ctrl.model.coupled import INPUT_NAMES, dynamics_jacobians
from qarm_ctrl.model.kinematics import STATE_NAMES
from qarm_ctrl.params import QuadArmParams

__all__ = ["linearize_hover", "JOINT_TREATMENTS"]

JOINT_TREATMENTS = ("locked", "free", "servo")
_EE = ("ee_x", "ee_y", "ee_z")


def linearize_hover(
    params: QuadArmParams | None = None,
    *,
    q1: float = -math.pi / 2,
    joint: Literal["locked", "free", "servo"] = "locked",
    servo_gains: tuple[float, float] | None = None,
    name: str = "plant_lin",
) -> control.StateSpace:
    """Linear model of the vehicle hovering level with the arm at ``q1``.

    Parameters
    ----------
    params : QuadArmParams, optional
        The paper's parameters (Table 2) by default.
    q1 : float
        Joint angle of the trim [rad] (``-pi/2``: arm hanging).
    joint : {"locked", "free", "servo"}
        Treatment of the joint (docs/linear.md §1, 'Three treatments of the joint').
    servo_gains : (k_p, k_d), optional
        Joint PD gains [N m/rad, N m s/rad]; required for ``joint="servo"``.
    name : str
        System name.

    Returns
    -------
    control.StateSpace
        With the plant's signal names: states as the plant's (less ``q1, dq1``
        when locked), inputs as the plant's (less ``tau_j`` when locked;
        ``q1_ref`` in its place for the servo), outputs the states then
        ``ee_x, ee_y, ee_z``.

    Examples
    --------
    >>> sys = linearize_hover(q1=-math.pi / 2)          # arm hanging, joint locked
    >>> sys.nstates, sys.ninputs, sys.noutputs
    (12, 7, 15)
    """
    if params is None:
        params = QuadArmParams()
    if joint not in JOINT_TREATMENTS:
        raise ValueError(
            f"joint = {joint!r}: must be one of {', '.join(map(repr, JOINT_TREATMENTS))}")
    if joint == "servo":
        if servo_gains is None:
            raise ValueError("joint = 'servo' needs servo_gains = (k_p, k_d) [N m/rad, N m s/rad]")
        kp, kd = (float(g) for g in servo_gains)
        if not (math.isfinite(kp) and math.isfinite(kd) and kp > 0 and kd >= 0):
            raise ValueError(f"servo_gains = {servo_gains!r}: need finite k_p > 0 and k_d >= 0")
    elif servo_gains is not None:
        raise ValueError(f"servo_gains are only used with joint = 'servo', not {joint!r}")

    op = hover_trim(params, q1=q1)
    A, B, C_ee = dynamics_jacobians(op.states, op.inputs, params,
                                    joint="locked" if joint == "locked" else "torque")
    states = list(STATE_NAMES)
    inputs = list(INPUT_NAMES)
    if joint == "locked":
        states = states[:12]
        inputs = [n for n in inputs if n != "tau_j"]
    elif joint == "servo":
        j = INPUT_NAMES.index("tau_j")
        b_j = B[:, j].copy()
        A = A - np.outer(b_j, np.eye(14)[12] * kp + np.eye(14)[13] * kd)
        B = B.copy()
        B[:, j] = b_j * kp
        inputs[j] = "q1_ref"
    n = len(states)
    C = np.vstack([np.eye(n), C_ee])
    D = np.zeros((C.shape[0], B.shape[1]))
    return control.ss(A, B, C, D, states=states, inputs=inputs,
                      outputs=states + list(_EE), name=name)
