"""Structural choices of the controller where the paper is silent, and its variants.

A light module (no python-control, no numba) so that a design can be read, checked and
written without loading the analysis; :mod:`qarm_ctrl.controller.blocks` builds the
controller from it.  See ``docs/controller.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

__all__ = ["ControllerConfig", "VARIANTS"]

#: Controller variants: which of observer and feed-forward are active.
VARIANTS = ("baseline", "dob", "feedforward", "dob+feedforward")


@dataclass(frozen=True)
class ControllerConfig:
    """Structural choices of the controller where the paper is silent.

    Attributes
    ----------
    derivative : {"error", "measurement"}
        Attitude-PID derivative placement (docs/assumptions.md §14).
    derivative_filter : float
        Time constant :math:`\\tau_f` [s] of the filtered derivative of the
        attitude command (``derivative="error"`` only).
    command_mass : {"total", "quadrotor"}
        Mass in :math:`T_d` (docs/assumptions.md §10).
    observer_measurement : {"rate", "angle"}
        What the disturbance observer inverts (docs/assumptions.md §11).
    q_order, q_relative_degree : int
        Order and relative degree of ``Q`` (default: the paper's first order).
    nominal_inertia : (J_roll, J_pitch, J_yaw) or None
        Inertias of the observer's nominal model [kg m^2]; ``None`` uses the bare
        quadrotor's ``I_x, I_y, I_z``.
    design_q1 : float
        Arm angle [rad] at which ``G_d`` of the feed-forward is derived.
    """

    derivative: Literal["error", "measurement"] = "error"
    derivative_filter: float = 0.01
    command_mass: Literal["total", "quadrotor"] = "total"
    observer_measurement: Literal["rate", "angle"] = "rate"
    q_order: int = 1
    q_relative_degree: int | None = None
    nominal_inertia: tuple[float, float, float] | None = None
    design_q1: float = -math.pi / 2

    def __post_init__(self) -> None:
        choices = {"derivative": ("error", "measurement"),
                   "command_mass": ("total", "quadrotor"),
                   "observer_measurement": ("rate", "angle")}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"ControllerConfig.{name} = {getattr(self, name)!r}: must be "
                                 f"one of {', '.join(map(repr, allowed))}")
        tau = self.derivative_filter
        if not (isinstance(tau, (int, float)) and math.isfinite(tau) and tau > 0):
            raise ValueError(f"ControllerConfig.derivative_filter = {tau!r}: must be a finite "
                             "time constant > 0 [s]")
        if not math.isfinite(self.design_q1):
            raise ValueError(f"ControllerConfig.design_q1 = {self.design_q1!r}: must be finite")
