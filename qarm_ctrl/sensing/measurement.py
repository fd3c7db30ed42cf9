r"""The sensors as a linear block: the measured signals as functions of the plant's
states and inputs at hover, for the analysis.

The gyro reads :math:`\omega`, the accelerometer the specific force
:math:`f = R^\mathsf{T}(\dot v + g e_3)`, whose hover linearisation (yaw 0) is
:math:`\delta f = \delta\dot v + g(-\delta\theta, \delta\phi, 0)` with
:math:`\delta\dot v` the velocity rows of the linearised plant, so the block has
feedthrough from the plant's inputs; the heading reads :math:`\psi`, the position fix
:math:`(x, y, z)`, the encoder :math:`q_1`.  Each output has an additive noise input
``<output>_noise``.  Sampling, latency and quantisation are not linear-block
properties: docs/sensing.md says where they enter.
"""

from __future__ import annotations

import control
import numpy as np

from qarm_ctrl.sensing.estimators import ACCEL, FIX, GYRO, HEADING

__all__ = ["ENCODER", "measurement_block"]

ENCODER = "q1_enc"


def measurement_block(plant: control.StateSpace, g: float = 9.81, *,
                      name: str = "sensors_lin") -> control.StateSpace:
    """The sensors' hover linearisation from the linearised plant's named signals.

    Parameters
    ----------
    plant : control.StateSpace
        A hover linearisation with states named as the plant's (``x, ..., wz``, and
        ``q1`` if the joint is free) and its inputs (``T, tau_x, ...``).
    g : float
        Gravitational acceleration [m/s²]; the plant's.
    name : str

    Returns
    -------
    control.StateSpace
        Static (no states); inputs the plant's states, then its inputs, then one
        ``<output>_noise`` per output; outputs ``wx_gyro .. wz_gyro``,
        ``fx_acc .. fz_acc``, ``psi_heading``, ``x_fix .. z_fix`` (and ``q1_enc``).

    Raises
    ------
    ValueError
        If the plant lacks a state the sensors read (naming it).
    """
    states = list(plant.state_labels)
    inputs = list(plant.input_labels)
    need = ("x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "wx", "wy", "wz")
    missing = [s for s in need if s not in states]
    if missing:
        raise ValueError(f"plant {plant.name!r}: no state {missing[0]!r}; the sensors read "
                         + ", ".join(need))
    ix = {s: i for i, s in enumerate(states)}
    A, B = np.asarray(plant.A, float), np.asarray(plant.B, float)
    outputs = [*GYRO, *ACCEL, HEADING, *FIX] + ([ENCODER] if "q1" in ix else [])
    nx, nu, ny = len(states), len(inputs), len(outputs)
    Cx, Du = np.zeros((ny, nx)), np.zeros((ny, nu))
    for r, s in enumerate(("wx", "wy", "wz")):
        Cx[r, ix[s]] = 1.0
    for r, s in enumerate(("vx", "vy", "vz")):
        Cx[3 + r] = A[ix[s]]
        Du[3 + r] = B[ix[s]]
    Cx[3, ix["theta"]] -= g
    Cx[4, ix["phi"]] += g
    Cx[6, ix["psi"]] = 1.0
    for r, s in enumerate(("x", "y", "z")):
        Cx[7 + r, ix[s]] = 1.0
    if "q1" in ix:
        Cx[10, ix["q1"]] = 1.0
    D = np.hstack([Cx, Du, np.eye(ny)])
    return control.ss(np.zeros((0, 0)), np.zeros((0, nx + nu + ny)), np.zeros((ny, 0)), D,
                      inputs=states + inputs + [f"{o}_noise" for o in outputs],
                      outputs=outputs, name=name)
