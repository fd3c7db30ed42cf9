"""Model predictive control of the whole cascade (issue 16; docs/mpc.md).

``model.py`` (the prediction model: hover linearisation, exact ZOH), ``config.py``
(:class:`MPCConfig`, light; :func:`load_mpc_design`).
"""

from qarm_ctrl.mpc.config import DISTURBANCE_MODELS, MPCConfig, load_mpc_design

__all__ = ["MPCConfig", "DISTURBANCE_MODELS", "load_mpc_design", "prediction_model"]


def __getattr__(name):  # PEP 562: OSQP and python-control load on first use
    if name == "prediction_model":
        from qarm_ctrl.mpc.model import prediction_model
        return prediction_model
    raise AttributeError(f"module 'qarm_ctrl.mpc' has no attribute {name!r}")
