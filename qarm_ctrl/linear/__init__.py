"""The linear stage: hover trim, linearisation and the observer design's transfer functions."""

from qarm_ctrl._lazy import attach

# Public name -> the submodule defining it; imported on first use (qarm_ctrl/_lazy.py).
__getattr__, __dir__, __all__ = attach(__name__, {
    "hover_trim": "trim",
    "linearize_hover": "linearize",
    "linearize_rotors": "linearize",
    "transfer_functions": "transfer",
    "force_transfer_functions": "transfer",
    "TransferFunctions": "transfer",
    "Coupling": "transfer",
    "q_filter": "transfer",
    "nominal_model": "transfer",
    "siso_transfer": "transfer",
    "minimal_realization": "transfer",
    "AXES": "transfer",
})
