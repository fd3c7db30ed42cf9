"""Model predictive control of the whole cascade (issue 16; docs/mpc.md).

``model.py`` (the prediction model: hover linearisation, exact ZOH), ``config.py``
(:class:`MPCConfig`, light: a design's ``[mpc]`` table, ``Design(controller="mpc")``),
``controller.py`` (:class:`MPC`: the sparse QP in OSQP, the offset-free estimators, the
LTI law), ``analysis.py`` (the LTI law's loops, margins and survey over the arm's range,
the linear discrete simulation),
``simulate.py`` (the fast engine's sampled-controller hook, an independent sampled
nonlinear simulation), ``position.py`` (:class:`PositionMPC`: the position loop only,
over the compiled attitude PID + DOB).
"""

from qarm_ctrl.mpc.config import DISTURBANCE_MODELS, MPCConfig

__all__ = ["MPCConfig", "DISTURBANCE_MODELS", "prediction_model", "MPC",
           "loop_at", "margins", "survey", "simulate_linear", "lti_system", "discrete_plant",
           "MPCHook", "simulate_mpc", "simulate_sampled", "PositionMPC"]
_SIMULATE = ("MPCHook", "simulate_mpc", "simulate_sampled")
_ANALYSIS = ("loop_at", "margins", "survey", "simulate_linear", "lti_system", "discrete_plant")


def __getattr__(name):  # PEP 562: OSQP and python-control load on first use
    if name == "prediction_model":
        from qarm_ctrl.mpc.model import prediction_model
        return prediction_model
    if name == "PositionMPC":
        from qarm_ctrl.mpc.position import PositionMPC
        return PositionMPC
    if name == "MPC":
        from qarm_ctrl.mpc.controller import MPC
        return MPC
    if name in _SIMULATE:
        from qarm_ctrl.mpc import simulate
        return getattr(simulate, name)
    if name in _ANALYSIS:
        from qarm_ctrl.mpc import analysis
        return getattr(analysis, name)
    raise AttributeError(f"module 'qarm_ctrl.mpc' has no attribute {name!r}")
