r"""Rotor dynamics: a first-order lag from commanded to actual rotor speed.

Each rotor's speed follows its command with the time constant ``tau_m``
(:attr:`~qarm_ctrl.params.QuadArmParams.tau_m`, docs/assumptions.md §19),

.. math::

    \dot\omega_i = (\omega_{i,\mathrm{cmd}} - \omega_i) / \tau_m ,

and the wrench on the body is that of the *actual* speeds,
:math:`U = A\,\omega^2` (:func:`wrench_kernel`, the allocation of
docs/conventions.md §6).  The speed limits are the mixer's: they act on the
command, so a speed inside the limits stays inside them.  :func:`rotor_iosys` is
the block the nonlinear closed loop runs (four states ``omega_1 .. omega_4``);
its linearisation about a trim is
:func:`~qarm_ctrl.linear.linearize.linearize_rotors`.  ``tau_m = 0`` (the
default) is the instantaneous model: no rotor block at all.
"""

from __future__ import annotations

import control
import numba
import numpy as np

from qarm_ctrl.params import QuadArmParams

__all__ = ["ROTOR_STATE_NAMES", "ROTOR_COMMAND_NAMES", "wrench_kernel", "rotor_iosys",
           "has_rotor_lag"]

#: The rotor block's states and speed outputs [rad/s].
ROTOR_STATE_NAMES = ("omega_1", "omega_2", "omega_3", "omega_4")
#: The rotor block's inputs: the commanded speeds [rad/s] (the mixer's outputs).
ROTOR_COMMAND_NAMES = ("omega_1_cmd", "omega_2_cmd", "omega_3_cmd", "omega_4_cmd")
_WRENCH = ("T", "tau_x", "tau_y", "tau_z")


def has_rotor_lag(params: QuadArmParams) -> bool:
    """Whether the rotors lag their command (``params.tau_m > 0``)."""
    return params.tau_m > 0.0


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def wrench_kernel(w1, w2, w3, w4, k_T, k_Q, d):  # pragma: no cover - compiled
    """Thrust [N] and roll, pitch, yaw torques [N m] of four rotor speeds [rad/s].

    The "+" layout of docs/conventions.md §6: ``T = k_T sum(w_i^2)``,
    ``tau_x = d k_T (w4^2 - w2^2)``, ``tau_y = d k_T (w3^2 - w1^2)``,
    ``tau_z = k_Q (w1^2 - w2^2 + w3^2 - w4^2)``.
    """
    q1 = w1 * w1
    q2 = w2 * w2
    q3 = w3 * w3
    q4 = w4 * w4
    return (k_T * (q1 + q2 + q3 + q4), d * k_T * (q4 - q2), d * k_T * (q3 - q1),
            k_Q * (q1 - q2 + q3 - q4))


def rotor_iosys(params: QuadArmParams, *, name: str = "rotors",
                wrench_names: tuple[str, str, str, str] = _WRENCH) -> control.NonlinearIOSystem:
    r"""The four rotors as a python-control system: speed lag and the wrench they make.

    Parameters
    ----------
    params : QuadArmParams
        Uses ``tau_m`` [s] (must be > 0), ``k_T``, ``k_Q`` and ``d``.
    name : str
        System name.
    wrench_names : 4 str
        Names of the wrench outputs (the plant's input names by default).

    Returns
    -------
    control.NonlinearIOSystem
        States ``omega_1 .. omega_4`` [rad/s]; inputs ``omega_1_cmd ..
        omega_4_cmd`` [rad/s]; outputs the wrench ``T, tau_x, tau_y, tau_z``
        [N, N m] of the actual speeds, then ``omega_1 .. omega_4``.  The outputs
        depend on the state alone.

    Raises
    ------
    ValueError
        If ``params.tau_m`` is 0 (the instantaneous model has no rotor states).

    Examples
    --------
    >>> p = QuadArmParams(tau_m=0.02)
    >>> sys = rotor_iosys(p)
    >>> w = np.full(4, 400.0)
    >>> sys.dynamics(0.0, w, w + 10.0).tolist()      # (cmd - omega) / tau_m
    [500.0, 500.0, 500.0, 500.0]
    """
    if not has_rotor_lag(params):
        raise ValueError(f"params.tau_m = {params.tau_m!r}: the rotor block needs a time "
                         "constant > 0 [s] (0 is the instantaneous model, without rotor states)")
    tau, k_T, k_Q, d = params.tau_m, params.k_T, params.k_Q, params.d

    def updfcn(t, x, u, _params):
        return (np.asarray(u, dtype=float) - np.asarray(x, dtype=float)) / tau

    def outfcn(t, x, u, _params):
        w = np.asarray(x, dtype=float)
        return np.array([*wrench_kernel(w[0], w[1], w[2], w[3], k_T, k_Q, d), *w])

    return control.nlsys(updfcn, outfcn, states=list(ROTOR_STATE_NAMES),
                         inputs=list(ROTOR_COMMAND_NAMES),
                         outputs=list(wrench_names) + list(ROTOR_STATE_NAMES), name=name)
