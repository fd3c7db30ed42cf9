"""Design synthesis: goals over operating points and vehicle samples, ``tune`` (an epigraph
minimax on SLSQP, goals evaluated by the numpy closed loop) and its independent check.
See docs/tuning.md."""

from qarm_ctrl._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "GOAL_KINDS": "goals",
    "Goal": "goals",
    "GoalSet": "goals",
    "load_goals": "goals",
    "draw_samples": "goals",
    "GoalValue": "evaluate",
    "GoalEvaluator": "evaluate",
    "check_goals": "evaluate",
    "vehicles_of": "evaluate",
    "FreeVariable": "tuner",
    "TuningResult": "tuner",
    "free_variables": "tuner",
    "tune": "tuner",
    "DEFAULT_FREE": "tuner",
    "Comparison": "comparison",
    "compare": "comparison",
    "requirement_goals": "comparison",
})
