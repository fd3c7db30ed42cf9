r"""Closed loops of the linearised vehicle with the paper's controller, with analysis points.

:func:`closed_loop` interconnects, by signal name, the locked-joint linearisation of
the vehicle (:func:`~qarm_ctrl.linear.linearize.linearize_hover`) with the blocks of
:func:`~qarm_ctrl.controller.blocks.paper_controller`, through the one wiring
(:func:`~qarm_ctrl.controller.wiring.closed_loop_wiring`) that the simulation engines
run with the nonlinear plant.  Analysis points (``T``, ``tau_x``, ``tau_y``, ``tau_z``
at the plant inputs; ``ax``, ``ay``, ``az`` at the acceleration commands) are summing
blocks ``plant side = controller side + <point>_dis``; ``open_at=point`` leaves one
open and :func:`loop_transfer` returns :math:`L = -(\text{controller side} \leftarrow
\text{plant side})`, so that :math:`S = 1/(1 + L)`.  Measurement noise enters at
``<state>_noise``.  See docs/controller.md.
"""

from __future__ import annotations

import math

import control

from qarm_ctrl.controller.blocks import (
    VARIANTS,
    ControllerConfig,
    PaperController,
    paper_controller,
)
from qarm_ctrl.controller.wiring import (
    ANALYSIS_POINTS,
    FORCE_INPUTS,
    MEASURED,
    MIXED,
    REFERENCE_INPUTS,
    closed_loop_wiring,
    controller_side,
)
from qarm_ctrl.design import Design, resolve_design
from qarm_ctrl.params import ControllerGains, QuadArmParams

__all__ = ["ANALYSIS_POINTS", "REFERENCE_INPUTS", "FORCE_INPUTS", "MEASURED", "closed_loop",
           "loop_transfer"]

#: The controller signals every closed loop reports besides the plant's outputs.
CONTROLLER_OUTPUTS = ("T_cmd", "tau_x_cmd", "tau_y_cmd", "tau_z_cmd", "ax_d", "ay_d", "az_d",
                      "phi_d", "theta_d")


def closed_loop(
    params: QuadArmParams | Design | None = None,
    gains: ControllerGains | None = None,
    *,
    controller: str | None = None,
    config: ControllerConfig | None = None,
    q1: float = -math.pi / 2,
    open_at: str | None = None,
    ctrl: PaperController | None = None,
) -> control.LinearICSystem:
    """The linear closed loop of the vehicle (arm locked at ``q1``) and the controller.

    Parameters
    ----------
    params, gains, config
        As for :func:`~qarm_ctrl.controller.blocks.paper_controller`; ``params`` may be a
        :class:`~qarm_ctrl.design.Design` instead (then not ``gains`` or ``config``).
    controller : {"baseline", "dob", "feedforward", "dob+feedforward"}, optional
        The design's, else ``"dob"``.
    q1 : float
        Arm angle of the linearisation [rad].
    open_at : str, optional
        One of :data:`ANALYSIS_POINTS` to leave open.
    ctrl : PaperController, optional
        Prebuilt controller blocks (then ``params``, ``gains``, ``controller`` and
        ``config`` are taken from it).

    Returns
    -------
    control.LinearICSystem
        Inputs: the references :data:`REFERENCE_INPUTS`, the end-effector force
        ``fe_x, fe_y, fe_z`` (acting on the plant and, with feed-forward, read by
        the controller), the disturbance inputs ``<point>_dis`` of every closed
        point, the measurement-noise inputs ``<state>_noise``, and for an open
        point its plant-side signal.  Outputs: the plant's
        outputs (states and end-effector position), the controller signals
        ``T_cmd, tau_*_cmd, ax_d, ay_d, az_d, phi_d, theta_d`` and, with lagging
        rotors (``params.tau_m > 0``), their wrench ``T_rot, tau_*_rot`` (the
        controller side of the wrench points:
        :func:`~qarm_ctrl.controller.wiring.controller_side`).  All in deviation
        variables about the hover trim.
    """
    if isinstance(params, Design):
        design = params
        params, gains, config = resolve_design(design, None, gains, config)
        controller = controller or design.controller
    controller = controller or "dob"
    if ctrl is None:
        if controller not in VARIANTS:
            raise ValueError(f"controller = {controller!r}: must be one of {', '.join(VARIANTS)}")
        ctrl = paper_controller(params, gains, variant=controller, config=config)
    wiring = closed_loop_wiring(ctrl, plant="linear", q1=q1, open_at=open_at)
    outputs = list(wiring.block("plant").outputs) + list(CONTROLLER_OUTPUTS)
    # Lagging rotors: their wrench, the controller side of the wrench points.
    outputs += [s for s in MIXED.values() if wiring.produces(s)]
    if open_at is not None:
        ctrl_side = wiring.controller_side(open_at)
        if ctrl_side not in outputs:
            outputs.append(ctrl_side)
    return wiring.interconnect(outputs)



def loop_transfer(point: str, params: QuadArmParams | Design | None = None,
                  gains: ControllerGains | None = None, *, controller: str | None = None,
                  config: ControllerConfig | None = None, q1: float = -math.pi / 2,
                  ctrl: PaperController | None = None) -> control.StateSpace:
    """Loop transfer at an analysis point with every other loop closed.

    Returns the SISO :math:`L(s) = -(\\text{controller side} \\leftarrow
    \\text{plant side})` as a state-space model, so that the loop closed at the
    point is stable exactly when :math:`1 + L` has no zeros in the right half plane
    given L's unstable poles (negative-feedback convention).

    Parameters
    ----------
    point : str
        One of :data:`ANALYSIS_POINTS`: where the loop is opened.
    params, gains, config
        As for :func:`closed_loop` (``params`` may be a Design).
    controller : {"baseline", "dob", "feedforward", "dob+feedforward"}, optional
    q1 : float
        Arm angle of the linearisation [rad].
    ctrl : PaperController, optional
        Prebuilt controller blocks (then ``params``, ``gains``, ``controller`` and
        ``config`` are taken from it).

    Returns
    -------
    control.StateSpace
        :math:`L`, from the plant side (input) to the controller side (output).

    Examples
    --------
    >>> L = loop_transfer("tau_y", controller="baseline")
    >>> L.ninputs, L.noutputs
    (1, 1)
    """
    sys = closed_loop(params, gains, controller=controller, config=config, q1=q1,
                      open_at=point, ctrl=ctrl)
    ctrl_side, plant_side = ANALYSIS_POINTS[point]
    # With lagging rotors the loop's controller side is the rotors' wrench (T_rot, ...);
    # L keeps the command's name.
    read = controller_side(point, sys.output_labels)
    sub = sys[sys.output_labels.index(read), sys.input_labels.index(plant_side)]
    L = control.ss(-control.ss(sub))
    return control.ss(L.A, L.B, L.C, L.D, inputs=[plant_side], outputs=[ctrl_side],
                      name=f"L_{point}")
