"""The linear stage: hover trim, linearisation and the observer design's transfer functions."""

from qarm_ctrl.linear.linearize import linearize_hover
from qarm_ctrl.linear.transfer import (
    AXES,
    Coupling,
    TransferFunctions,
    force_transfer_functions,
    minimal_realization,
    nominal_model,
    q_filter,
    siso_transfer,
    transfer_functions,
)
from qarm_ctrl.linear.trim import hover_trim

__all__ = [
    "hover_trim", "linearize_hover", "transfer_functions", "force_transfer_functions",
    "TransferFunctions", "Coupling",
    "q_filter", "nominal_model", "siso_transfer", "minimal_realization", "AXES",
]
