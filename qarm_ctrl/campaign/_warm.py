"""Imported once by the campaign's fork server: loads the simulator's compiled code so
each worker forked from it starts warm (a spawned worker spends seconds on it)."""

from qarm_ctrl.campaign import run as _run  # noqa: F401
from qarm_ctrl.design import Design

try:
    Design.paper("hover").simulate("torque-step", duration=0.02)
except Exception:  # pragma: no cover - a cold worker is slower, not wrong
    pass
