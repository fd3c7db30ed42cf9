r"""Wind: a steady component plus a 1-cosine gust, as a drag force on the vehicle
(issue 12, item 7).

The wind velocity :math:`w(t)` (world axes) is the steady ``velocity`` plus, from
``gust_start`` over ``gust_duration`` :math:`T`, the classic 1-cosine gust

.. math::  w_g(t) = \tfrac{A}{2}\Bigl(1 - \cos\frac{2\pi (t - t_0)}{T}\Bigr),

with ``gust_amplitude`` :math:`A` (a vector: the gust's peak velocity).  The air
pushes the vehicle with the quadratic drag of its velocity relative to the air,

.. math::  F_w = \tfrac12 \rho\, C_D A_{ref}\, |w - v|\,(w - v),

applied at the body origin (docs/assumptions.md §25), with ``drag_area``
:math:`C_D A_{ref}` and ``air_density`` :math:`\rho`.  :meth:`Wind.signals` gives
:math:`w` as three :class:`~qarm_ctrl.simulation.signals.Signal` (the gust by quintic
Hermite interpolation on 32 segments, within 1e-9 of its amplitude), which the compiled
engine evaluates inside its right-hand side.  Turbulence (Dryden) is not modelled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qarm_ctrl.simulation.signals import Signal, pack_signals

__all__ = ["Wind", "WIND_KEYS", "GUST_SEGMENTS"]

#: Keys of a scenario's ``[wind]`` table.
WIND_KEYS = ("velocity", "gust_start", "gust_duration", "gust_amplitude", "drag_area",
             "air_density")
#: Quintic Hermite segments of the gust.
GUST_SEGMENTS = 32


def _vec(value, key: str) -> tuple[float, float, float]:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        a = np.full(1, np.nan)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"wind.{key} = {value!r}: must be three finite numbers [m/s]")
    return tuple(float(v) for v in a)


def _num(value, key: str, low: float, strict: bool, unit: str) -> float:
    ok = (isinstance(value, (int, float)) and not isinstance(value, bool)
          and math.isfinite(value) and (value > low if strict else value >= low))
    if not ok:
        raise ValueError(f"wind.{key} = {value!r}: must be a finite number "
                         f"{'>' if strict else '>='} {low:g} [{unit}]")
    return float(value)


@dataclass(frozen=True)
class Wind:
    """Steady wind and a 1-cosine gust (see the module notes).

    Parameters
    ----------
    velocity : tuple of 3 float
        Steady wind [m/s], world axes.
    gust_start, gust_duration : float
        t0 >= 0 [s] and T > 0 [s] of the gust (no gust: ``gust_amplitude`` zero).
    gust_amplitude : tuple of 3 float
        The gust's peak velocity A [m/s].
    drag_area : float
        C_D A_ref [m^2], >= 0 (docs/assumptions.md §25: 0.05 m^2 by default).
    air_density : float
        rho [kg/m^3], > 0 (ISA sea level by default).
    """

    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_start: float = 0.0
    gust_duration: float = 1.0
    gust_amplitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drag_area: float = 0.05
    air_density: float = 1.225

    def __post_init__(self) -> None:
        object.__setattr__(self, "velocity", _vec(self.velocity, "velocity"))
        object.__setattr__(self, "gust_amplitude", _vec(self.gust_amplitude,
                                                        "gust_amplitude"))
        object.__setattr__(self, "gust_start", _num(self.gust_start, "gust_start", 0.0,
                                                    False, "s"))
        object.__setattr__(self, "gust_duration", _num(self.gust_duration, "gust_duration",
                                                       0.0, True, "s"))
        object.__setattr__(self, "drag_area", _num(self.drag_area, "drag_area", 0.0, False,
                                                   "m^2"))
        object.__setattr__(self, "air_density", _num(self.air_density, "air_density", 0.0,
                                                     True, "kg/m^3"))

    @classmethod
    def from_dict(cls, data: dict) -> Wind:
        """From a ``[wind]`` table; unknown keys raise, naming the key."""
        for k in data:
            if k not in WIND_KEYS:
                raise ValueError(f"unknown key wind.{k}; allowed in [wind]: "
                                 f"{', '.join(WIND_KEYS)}")
        return cls(**data)

    def to_dict(self) -> dict:
        return {"velocity": list(self.velocity), "gust_start": self.gust_start,
                "gust_duration": self.gust_duration,
                "gust_amplitude": list(self.gust_amplitude), "drag_area": self.drag_area,
                "air_density": self.air_density}

    @property
    def drag_coefficient(self) -> float:
        """k = rho C_D A / 2 [kg/m]: F = k |w - v| (w - v)."""
        return 0.5 * self.air_density * self.drag_area

    def gust(self, t) -> np.ndarray:
        """The gust alone (3, n) at times t, from its closed form."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s = (t - self.gust_start) / self.gust_duration
        shape = np.where((s >= 0.0) & (s <= 1.0), 0.5 * (1.0 - np.cos(2 * np.pi * s)), 0.0)
        return np.multiply.outer(self.gust_amplitude, shape)

    def signals(self) -> tuple[Signal, Signal, Signal]:
        """w_x, w_y, w_z as signals (steady + gust)."""
        t0, T = self.gust_start, self.gust_duration
        w = 2 * math.pi / T
        out = []
        for k in range(3):
            v, A = self.velocity[k], self.gust_amplitude[k]
            if A == 0.0:
                out.append(Signal.line(v))
                continue
            times = np.linspace(t0, t0 + T, GUST_SEGMENTS + 1)
            bump = Signal.hermite(
                times, lambda t, v=v, A=A: v + 0.5 * A * (1 - math.cos(w * (t - t0))),
                lambda t, A=A: 0.5 * A * w * math.sin(w * (t - t0)),
                lambda t, A=A: 0.5 * A * w * w * math.cos(w * (t - t0)))
            pieces = [bump, Signal((t0 + T, t0 + T + 1.0), ((v, 0, 0, 0, 0, 0),))]
            if t0 > 0.0:
                pieces.insert(0, Signal((0.0, t0), ((v, 0, 0, 0, 0, 0),)))
            out.append(Signal.joined(pieces))
        return tuple(out)

    def pack(self) -> np.ndarray:
        """``[k, pack_signals(w_x, w_y, w_z)]`` for the compiled engine."""
        return np.concatenate([[self.drag_coefficient], pack_signals(self.signals())])

    def force(self, t, v) -> np.ndarray:
        """The drag force [N] (3, n) at times t on a vehicle moving at v (3, n) (the
        Python reference, from :meth:`gust`'s closed form)."""
        w = np.asarray(self.velocity)[:, None] + self.gust(t)
        r = w - np.asarray(v, dtype=float).reshape(3, -1)
        return self.drag_coefficient * np.linalg.norm(r, axis=0) * r
