"""Controller blocks: rotor mixer, position and attitude PID, attitude-command law,
disturbance observer, force feed-forward, and the closed loops with analysis points."""

from qarm_ctrl._lazy import attach

# Public name -> the submodule defining it; imported on first use (qarm_ctrl/_lazy.py).
__getattr__, __dir__, __all__ = attach(__name__, {
    "MixResult": "mixer",
    "allocation_matrix": "mixer",
    "mix": "mixer",
    "mixer_iosys": "mixer",
    "rotor_wrench": "mixer",
    "VARIANTS": "config",
    "ControllerConfig": "config",
    "PaperController": "blocks",
    "paper_controller": "blocks",
    "position_pid": "blocks",
    "attitude_pid": "blocks",
    "attitude_command_iosys": "blocks",
    "attitude_command_linear": "blocks",
    "disturbance_observer": "blocks",
    "force_feedforward": "blocks",
    "inner_loop": "blocks",
    "ANALYSIS_POINTS": "loops",
    "closed_loop": "loops",
    "loop_transfer": "loops",
})
