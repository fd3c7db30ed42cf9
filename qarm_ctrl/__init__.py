"""qarm_ctrl -- control-systems workbench for a quadrotor carrying a single-joint arm.

The common path needs one import::

    import qarm_ctrl as qc
    design = qc.Design.from_toml("designs/paper-hover.toml")   # or qc.Design.paper("hover")
    print(design.margins("tau_y").table())
    result = design.simulate("hover-arm")

Names are imported on first use (PEP 562), so ``import qarm_ctrl`` is quick; the stages
and how data flows between them are in ``docs/architecture.md``.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# Public name -> the module that defines it.  Stages, in the order imports flow:
# parameters -> model -> linear -> controller -> design -> analysis -> simulation ->
# presentation (plots, report, CLI).
_PUBLIC = {
    # parameters, requirements, design
    "QuadArmParams": "qarm_ctrl.params", "ControllerGains": "qarm_ctrl.params",
    "GAIN_PRESETS": "qarm_ctrl.params", "gains_preset": "qarm_ctrl.params",
    "describe": "qarm_ctrl.params",
    "Requirements": "qarm_ctrl.requirements", "RequirementCheck": "qarm_ctrl.requirements",
    "Design": "qarm_ctrl.design", "DesignCheck": "qarm_ctrl.design",
    # model
    "plant_iosys": "qarm_ctrl.model.plant", "STATE_NAMES": "qarm_ctrl.model",
    "state_derivative": "qarm_ctrl.model",
    "prescribed_state_derivative": "qarm_ctrl.model",
    "newton_euler_wrench": "qarm_ctrl.model", "end_effector_position": "qarm_ctrl.model",
    # linear
    "hover_trim": "qarm_ctrl.linear", "linearize_hover": "qarm_ctrl.linear",
    "transfer_functions": "qarm_ctrl.linear", "q_filter": "qarm_ctrl.linear",
    # controller
    "mix": "qarm_ctrl.controller", "mixer_iosys": "qarm_ctrl.controller",
    "allocation_matrix": "qarm_ctrl.controller", "rotor_wrench": "qarm_ctrl.controller",
    "ControllerConfig": "qarm_ctrl.controller", "VARIANTS": "qarm_ctrl.controller",
    "paper_controller": "qarm_ctrl.controller",
    "disturbance_observer": "qarm_ctrl.controller", "closed_loop": "qarm_ctrl.controller",
    "loop_transfer": "qarm_ctrl.controller", "ANALYSIS_POINTS": "qarm_ctrl.controller",
    # analysis
    "allmargin": "qarm_ctrl.analysis", "LoopMargins": "qarm_ctrl.analysis",
    "margin_survey": "qarm_ctrl.analysis", "MarginSurvey": "qarm_ctrl.analysis",
    "mimo_disk_margins": "qarm_ctrl.analysis",
    "loop_sensitivities": "qarm_ctrl.analysis",
    "disturbance_responses": "qarm_ctrl.analysis", "noise_sensitivity": "qarm_ctrl.analysis",
    "sensor_noise": "qarm_ctrl.analysis", "SensorNoise": "qarm_ctrl.analysis",
    "robustness_map": "qarm_ctrl.analysis", "RobustnessMap": "qarm_ctrl.analysis",
    "axis_loop": "qarm_ctrl.analysis",
    "bode_response": "qarm_ctrl.analysis", "nyquist_response": "qarm_ctrl.analysis",
    "nichols_response": "qarm_ctrl.analysis", "nyquist_encirclements": "qarm_ctrl.analysis",
    "BodeResponse": "qarm_ctrl.analysis", "NyquistResponse": "qarm_ctrl.analysis",
    "NicholsResponse": "qarm_ctrl.analysis",
    # simulation
    "simulate": "qarm_ctrl.simulation", "SimulationResult": "qarm_ctrl.simulation",
    "load_scenario": "qarm_ctrl.simulation", "Scenario": "qarm_ctrl.simulation",
    "reproduce_table5": "qarm_ctrl.simulation.reproduce",
    # presentation
    "bode_margins_plot": "qarm_ctrl.plots", "nyquist_plot": "qarm_ctrl.plots",
    "nichols_plot": "qarm_ctrl.plots", "sensitivity_plot": "qarm_ctrl.plots",
    "robustness_map_plot": "qarm_ctrl.plots", "time_history_plot": "qarm_ctrl.plots",
    "build_report": "qarm_ctrl.report",
}
_SUBPACKAGES = ("params", "requirements", "design", "model", "linear", "controller",
                "analysis", "simulation", "plots", "report", "cli")

__all__ = list(_PUBLIC)


def __getattr__(name: str) -> Any:
    """Import a public name (or a stage's subpackage) on first use."""
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f"qarm_ctrl.{name}")
    else:
        raise AttributeError(f"module 'qarm_ctrl' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__) | set(_SUBPACKAGES))
