"""Exact discretisation of a continuous block, keeping its signal names.

The multi-rate controller of issue 12 item 4 samples the same continuous blocks the
analysis studies; :func:`discretize` is the one place where a block becomes its
sampled twin (docs/sensing.md, "How this enters the closed loop").
"""

from __future__ import annotations

import math

import control
import numpy as np
from scipy.signal import cont2discrete

__all__ = ["DISCRETIZATION_METHODS", "discretize"]

#: Methods :func:`discretize` accepts (scipy.signal.cont2discrete's names).
DISCRETIZATION_METHODS = ("zoh", "foh", "bilinear")


def discretize(block: control.StateSpace, Ts: float, method: str = "zoh",
               *, name: str | None = None) -> control.StateSpace:
    r"""The sampled twin of a continuous ``control.StateSpace``, same signal names.

    ``"zoh"`` is exact for inputs held between samples:
    :math:`A_d = e^{A T_s}`, :math:`B_d = \int_0^{T_s} e^{A\tau}\,d\tau\,B`,
    :math:`C_d = C`, :math:`D_d = D`.  ``"foh"`` is exact for inputs linear between
    samples, ``"bilinear"`` is Tustin's rule.

    Parameters
    ----------
    block : control.StateSpace
        Continuous-time (``dt = 0``), or a static gain with ``dt = None`` (the
        linearised attitude-command law).
    Ts : float
        Sample period [s], > 0.
    method : {"zoh", "foh", "bilinear"}
    name : str, optional
        Name of the result (default: the block's name).

    Returns
    -------
    control.StateSpace
        With ``dt = Ts`` and the block's input, output and state labels.

    Raises
    ------
    ValueError
        For a discrete block, ``Ts <= 0`` or an unknown method.

    Examples
    --------
    >>> import control
    >>> lag = control.ss([[-2.0]], [[2.0]], [[1.0]], [[0.0]], inputs="u", outputs="y",
    ...                  name="lag")
    >>> d = discretize(lag, 0.1)
    >>> round(float(d.A[0, 0]), 6), d.input_labels, d.dt
    (0.818731, ['u'], 0.1)
    """
    if not isinstance(block, control.StateSpace):
        raise ValueError(f"block: must be a control.StateSpace, got {type(block).__name__}")
    if not (control.isctime(block, strict=True) or (block.dt is None and not block.nstates)):
        raise ValueError(f"block {block.name!r}: must be continuous-time (dt = 0), "
                         f"has dt = {block.dt!r}")
    if isinstance(Ts, bool) or not isinstance(Ts, (int, float, np.floating)) or not (
            math.isfinite(Ts) and Ts > 0):
        raise ValueError(f"Ts = {Ts!r}: must be a finite sample period > 0 [s]")
    if method not in DISCRETIZATION_METHODS:
        raise ValueError(f"method = {method!r}: must be one of "
                         + ", ".join(map(repr, DISCRETIZATION_METHODS)))
    A, B, C, D = (np.asarray(M, float) for M in (block.A, block.B, block.C, block.D))
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, C, D), float(Ts), method=method)
    kwargs = {"inputs": list(block.input_labels), "outputs": list(block.output_labels),
              "name": name or block.name}
    if block.nstates:
        kwargs["states"] = list(block.state_labels)
    return control.ss(Ad, Bd, Cd, Dd, float(Ts), **kwargs)
