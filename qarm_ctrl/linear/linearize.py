r"""Linearisation of the coupled model about hover.

:func:`linearize_hover` returns the coupled Kane model linearised about the trim of
:func:`~qarm_ctrl.linear.trim.hover_trim` as a named-signal ``control.StateSpace`` in
deviation variables, with exact Jacobians (not finite differences) and the joint
``"locked"`` (the paper's setting), ``"free"`` or closed by a PD ``"servo"``; with
``rotors=True`` and a rotor lag (``params.tau_m > 0``) it adds the four rotor-speed
states.  :func:`linearize_rotors` is the rotors' lag linearised about the same trim,
the block the linear closed loop inserts before the wrench analysis points.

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
from qarm_ctrl.model.rotors import ROTOR_STATE_NAMES, has_rotor_lag, wrench_kernel
from qarm_ctrl.params import QuadArmParams

__all__ = ["linearize_hover", "linearize_rotors", "JOINT_TREATMENTS"]

JOINT_TREATMENTS = ("locked", "free", "servo")
_EE = ("ee_x", "ee_y", "ee_z")
_WRENCH = ("T", "tau_x", "tau_y", "tau_z")
_WRENCH_CMD = ("T_cmd", "tau_x_cmd", "tau_y_cmd", "tau_z_cmd")


def _rotor_matrices(params: QuadArmParams, q1: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A_l, M)``: the wrench of small rotor-speed deviations, ``dU = A_l d omega``, at
    the trim of ``q1``, and its inverse (the speed deviations a wrench command asks for)."""
    # The allocation U = A omega^2, column by column from the one wrench kernel.
    A = np.array([wrench_kernel(*np.eye(4)[i], params.k_T, params.k_Q, params.d)
                  for i in range(4)]).T
    U = hover_trim(params, q1=q1).inputs[:4]
    w2 = np.linalg.solve(A, U)
    if np.any(w2 <= 0.0):
        raise ValueError(f"linearize_rotors: the trim at q1 = {q1!r} rad needs a rotor at zero "
                         "or reversed speed; the rotors cannot be linearised there")
    A_l = A * (2.0 * np.sqrt(w2))[None, :]
    return A_l, np.linalg.inv(A_l)


def linearize_rotors(
    params: QuadArmParams,
    *,
    q1: float = -math.pi / 2,
    inputs: tuple[str, str, str, str] = _WRENCH_CMD,
    outputs: tuple[str, str, str, str] = _WRENCH,
    name: str = "rotors",
) -> control.StateSpace:
    r"""The rotors' speed lag linearised about the hover trim at ``q1``.

    The wrench command ``dU_cmd`` asks for the speed deviations
    :math:`M\,dU_\mathrm{cmd}` (:math:`M = A_l^{-1}`, :math:`A_l = 2 A\,
    \mathrm{diag}(\omega_\mathrm{trim})` the allocation's Jacobian); each speed lags
    its command, :math:`d\dot\omega = (M\,dU_\mathrm{cmd} - d\omega)/	au_m`, and the
    wrench is :math:`dU = A_l\,d\omega`.  So every wrench channel is
    :math:`1/(	au_m s + 1)` and the block adds four poles at :math:`-1/	au_m`.

    Parameters
    ----------
    params : QuadArmParams
        ``tau_m`` must be > 0.
    q1 : float
        Arm angle of the trim [rad].
    inputs, outputs : 4 str
        Names of the wrench command (inputs) and of the achieved wrench (outputs).
    name : str

    Returns
    -------
    control.StateSpace
        States ``omega_1 .. omega_4`` (deviations from the trim speeds) [rad/s];
        inputs ``inputs``, outputs ``outputs`` [N, N m].

    Examples
    --------
    >>> R = linearize_rotors(QuadArmParams(tau_m=0.02))
    >>> sorted({float(p) for p in np.round(R.poles().real, 9)})
    [-50.0]
    """
    if not has_rotor_lag(params):
        raise ValueError(f"params.tau_m = {params.tau_m!r}: the rotor block needs a time "
                         "constant > 0 [s]")
    A_l, M = _rotor_matrices(params, q1)
    tau = params.tau_m
    return control.ss(-np.eye(4) / tau, M / tau, A_l, np.zeros((4, 4)),
                      states=list(ROTOR_STATE_NAMES), inputs=list(inputs),
                      outputs=list(outputs), name=name)


def linearize_hover(
    params: QuadArmParams | None = None,
    *,
    q1: float = -math.pi / 2,
    joint: Literal["locked", "free", "servo"] = "locked",
    servo_gains: tuple[float, float] | None = None,
    rotors: bool = False,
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
    rotors : bool
        With a rotor lag (``params.tau_m > 0``): add the four rotor-speed states of
        :func:`linearize_rotors`; the inputs ``T, tau_x, tau_y, tau_z`` are then the
        commanded wrench.  No effect when ``tau_m = 0``.
    name : str
        System name.

    Returns
    -------
    control.StateSpace
        With the plant's signal names: states as the plant's (less ``q1, dq1``
        when locked; then ``omega_1 .. omega_4`` with ``rotors``), inputs as the
        plant's (less ``tau_j`` when locked; ``q1_ref`` in its place for the servo),
        outputs the states then ``ee_x, ee_y, ee_z``.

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
    if rotors and has_rotor_lag(params):
        # The wrench inputs become the rotors' commands: x' = A x + B_w A_l w + B_o u_o,
        # w' = (M u_w - w) / tau_m.
        A_l, M = _rotor_matrices(params, q1)
        iw = [inputs.index(n) for n in _WRENCH]
        Bw = B[:, iw]
        n0 = A.shape[0]
        A = np.block([[A, Bw @ A_l], [np.zeros((4, n0)), -np.eye(4) / params.tau_m]])
        B_rot = np.zeros((4, B.shape[1]))
        B_rot[:, iw] = M / params.tau_m
        B = np.vstack([B.copy(), B_rot])
        B[:n0, iw] = 0.0
        C_ee = np.hstack([C_ee, np.zeros((C_ee.shape[0], 4))])
        states = states + list(ROTOR_STATE_NAMES)
    n = len(states)
    C = np.vstack([np.eye(n), C_ee])
    D = np.zeros((C.shape[0], B.shape[1]))
    return control.ss(A, B, C, D, states=states, inputs=inputs,
                      outputs=states + list(_EE), name=name)
