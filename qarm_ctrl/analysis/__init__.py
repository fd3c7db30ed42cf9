"""Frequency-domain analysis of the loops: margins, sensitivity, observer robustness.

The common path::

    import qarm_ctrl as qc
    from qarm_ctrl.analysis import allmargin, nyquist_response
    L = qc.loop_transfer("tau_y", controller="dob")
    m = allmargin(L)                     # every crossover
    print(m.table())
    r = nyquist_response(L, margins=m)   # N, P, Z = N + P; r.plot() draws it
"""

from qarm_ctrl.analysis.margins import INTEGRATOR_TOLERANCE, LoopMargins, allmargin
from qarm_ctrl.analysis.responses import (
    BodeResponse,
    NicholsResponse,
    NyquistResponse,
    bode_response,
    nichols_response,
    nyquist_encirclements,
    nyquist_response,
)
from qarm_ctrl.analysis.robustness import AxisLoop, RobustnessMap, axis_loop, robustness_map
from qarm_ctrl.analysis.sensitivity import (
    DISTURBANCE_CHANNELS,
    NOISE_CHANNELS,
    DisturbanceResponses,
    LoopSensitivity,
    NoiseSensitivity,
    SensitivityTable,
    SensorNoise,
    disturbance_responses,
    loop_sensitivities,
    noise_sensitivity,
    sensitivity_table,
    sensor_noise,
)
from qarm_ctrl.analysis.survey import (
    PLANT_INPUT_POINTS,
    MarginSurvey,
    MimoDiskMargins,
    RequirementCheck,
    Requirements,
    SurveyRow,
    margin_survey,
    mimo_disk_margins,
)

__all__ = [
    "INTEGRATOR_TOLERANCE", "LoopMargins", "allmargin",
    "BodeResponse", "NicholsResponse", "NyquistResponse", "bode_response",
    "nichols_response", "nyquist_response", "nyquist_encirclements",
    "AxisLoop", "RobustnessMap", "axis_loop", "robustness_map",
    "DISTURBANCE_CHANNELS", "NOISE_CHANNELS", "DisturbanceResponses", "LoopSensitivity",
    "NoiseSensitivity", "SensitivityTable", "disturbance_responses", "loop_sensitivities",
    "noise_sensitivity", "sensitivity_table", "SensorNoise", "sensor_noise",
    "PLANT_INPUT_POINTS", "MarginSurvey", "MimoDiskMargins", "RequirementCheck", "Requirements",
    "SurveyRow", "margin_survey", "mimo_disk_margins",
]
