r"""How the controller starts: cold (every state zero) or bumpless.

A cold start (the paper's Simulink setting, every initial condition zero) leaves the
attitude PID's derivative filter at zero while the attitude command may start
elsewhere: the force-track scenario's velocity reference asks for a roll at t = 0 and
the filtered derivative turns that step into a 37 N m torque request.  A bumpless
start (docs/assumptions.md §23) puts each linear controller block where it would be
had the vehicle been hovering at trim with that controller in the loop:

* its **integrating states** (the PID integrals, and the observer's states, which
  integrate once the observer's loop through the command is closed) hold the trim:
  the block's equilibrium with every error zero and the trim output (the hover
  wrench at the initial arm angle);
* its **settling states** (a decay of their own: the derivative filters, the
  feed-forward filters) are at rest for the inputs the block sees at t = 0 (the
  initial state, the references and forces at t = 0, and the attitude command the
  outer loop and the command law give from them).

So a run that starts in hover at its reference does not move at all, and a
reference step still acts through its proportional path (no derivative kick).
"""

from __future__ import annotations

import numpy as np

from qarm_ctrl.controller.blocks import PaperController, attitude_command_kernel
from qarm_ctrl.linear.trim import trim_arrays
from qarm_ctrl.model.kinematics import STATE_NAMES

__all__ = ["bumpless_states"]

_RATES = ("vx", "vy", "vz", "wx", "wy", "wz")


def _settling(A: np.ndarray) -> np.ndarray:
    """States with a decay of their own (a negative diagonal entry: derivative and
    feed-forward filters); the others integrate (the PID integrals, and the observer's
    states, which integrate once its loop through the command is closed)."""
    return np.diag(A) < 0.0 if A.size else np.zeros(0, dtype=bool)


def _at_trim(sys, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The block's equilibrium for the trim input ``u`` with the output ``y``."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    M = np.vstack([A, C])
    rhs = np.concatenate([-B @ u, y - D @ u])
    x, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    if np.linalg.norm(M @ x - rhs) > 1e-9 * max(1.0, np.linalg.norm(rhs)):
        raise ValueError(f"bumpless start: block {sys.name!r} has no equilibrium with the trim "
                         f"output {np.round(y, 6).tolist()}")
    return x


def _settled(sys, u: np.ndarray, x_trim: np.ndarray) -> np.ndarray:
    """The integrating states kept at ``x_trim``; the settling ones at rest for ``u``."""
    A, B = np.asarray(sys.A, dtype=float), np.asarray(sys.B, dtype=float)
    f = _settling(A)
    x = x_trim.copy()
    if np.any(f):
        x[f] = np.linalg.solve(A[np.ix_(f, f)], -(A[np.ix_(f, ~f)] @ x[~f] + B[f] @ u))
    return x


def bumpless_states(ctrl: PaperController, state: np.ndarray, signals: dict[str, float]
                    ) -> dict[str, np.ndarray]:
    """Initial states of the controller's linear blocks for a bumpless start.

    Parameters
    ----------
    ctrl : PaperController
        The controller (its parameters give the trim).
    state : ndarray, shape (14,)
        The plant's initial state (:data:`~qarm_ctrl.model.kinematics.STATE_NAMES`).
    signals : dict of str -> float
        The loop inputs at t = 0 (references ``x_ref .. psi_ref``, forces ``fe_*``);
        absent ones are zero.

    Returns
    -------
    dict of str -> ndarray
        Block name (``ctrl.outer.name``, ``ctrl.inner.name``) -> its initial state.

    Raises
    ------
    ValueError
        If a block cannot hold the trim output at rest (no integrator to carry it).

    Examples
    --------
    >>> import numpy as np
    >>> from qarm_ctrl.controller.blocks import paper_controller
    >>> x0 = np.zeros(14); x0[2] = 5.0; x0[12] = -np.pi / 2
    >>> start = bumpless_states(paper_controller(), x0, {"z_ref": 5.0})
    >>> [bool(np.abs(v).max() < 1e-12) for v in start.values()]  # hover: all at rest
    [True, True]
    """
    p = ctrl.params
    now = {n: float(v) for n, v in zip(STATE_NAMES, state, strict=True)}
    now.update({k: float(v) for k, v in signals.items()})
    # The trim: hovering where it starts, at rest, every error zero, no force.
    trim = {n: float(v) for n, v in zip(STATE_NAMES, state, strict=True)}
    trim.update({r: 0.0 for r in _RATES})
    for axis in "xyz":
        trim[f"{axis}_ref"] = trim[axis]
        trim[f"v{axis}_ref"] = 0.0
    trim["psi_ref"] = trim["psi"]
    wrench = trim_arrays(p, q1=now["q1"])[1][:4]

    def inputs(sys, values) -> np.ndarray:
        return np.array([values.get(u, 0.0) for u in sys.input_labels])

    def command(values, acc) -> dict[str, float]:
        T, phi_d, theta_d = attitude_command_kernel(acc[0], acc[1], acc[2], values["psi"],
                                                    ctrl.command_mass, p.g)
        return {"T_cmd": T, "phi_d": phi_d, "theta_d": theta_d,
                "psi_d": values.get("psi_ref", 0.0)}

    outer, inner = ctrl.outer, ctrl.inner
    out = {}
    x_outer_trim = _at_trim(outer, inputs(outer, trim), np.zeros(outer.noutputs))
    u_outer = inputs(outer, now)
    x_outer = _settled(outer, u_outer, x_outer_trim)
    acc = np.asarray(outer.C, float) @ x_outer + np.asarray(outer.D, float) @ u_outer
    out[outer.name] = x_outer
    trim.update(command(trim, np.zeros(3)))
    now.update(command(now, acc))
    x_inner_trim = _at_trim(inner, inputs(inner, trim), wrench[1:4])
    out[inner.name] = _settled(inner, inputs(inner, now), x_inner_trim)
    return out
