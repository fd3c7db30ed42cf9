"""The estimators' settings, the ``[estimators]`` table of a design.

A light module (no numpy, scipy or python-control) so that a design can be read,
checked and written without loading the estimators; :meth:`EstimatorConfig.build`
imports :mod:`qarm_ctrl.sensing.estimators` when it is called.  The settings and why
they are what they are: docs/sensing.md.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from qarm_ctrl.sensing.estimators import ComplementaryFilter, PositionKalmanFilter

__all__ = ["EstimatorConfig", "ESTIMATOR_KEYS"]

#: Keys of the ``[estimators]`` table (``estimators.<key>`` in a design).
ESTIMATOR_KEYS = ("attitude.tilt_bandwidth", "attitude.yaw_bandwidth", "attitude.damping",
                  "position.estimate_bias")


@dataclass(frozen=True)
class EstimatorConfig:
    """The estimators' settings: the ``[estimators]`` table of a design.

    Attributes
    ----------
    tilt_bandwidth, yaw_bandwidth : float
        The complementary filter's crossovers [rad/s] (``estimators.attitude.*``).
    damping : float
        Its damping ratio [-].
    estimate_bias : bool
        The Kalman filter estimates the accelerometer bias
        (``estimators.position.estimate_bias``).

    Examples
    --------
    >>> cfg = EstimatorConfig.from_dict({"attitude": {"tilt_bandwidth": 0.1}})
    >>> cf, kf = cfg.build()
    >>> cf.tilt_bandwidth, kf.nx
    (0.1, 3)
    >>> EstimatorConfig.from_dict({"attitude.tilt_bandwith": 0.1})
    Traceback (most recent call last):
    ...
    ValueError: estimators: unknown key 'estimators.attitude.tilt_bandwith' (did you mean \
'estimators.attitude.tilt_bandwidth'?); allowed: estimators.attitude.tilt_bandwidth, \
estimators.attitude.yaw_bandwidth, estimators.attitude.damping, \
estimators.position.estimate_bias
    """

    tilt_bandwidth: float = 0.2
    yaw_bandwidth: float = 0.2
    damping: float = 1.0
    estimate_bias: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.estimate_bias, bool):
            raise ValueError(f"estimators.position.estimate_bias = {self.estimate_bias!r}: "
                             "must be true or false")
        for name in ("tilt_bandwidth", "yaw_bandwidth", "damping"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    math.isfinite(v) and v > 0):
                raise ValueError(f"estimators.attitude.{name} = {v!r}: must be finite and > 0")
            object.__setattr__(self, name, float(v))

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], *, source: str = "estimators"
                  ) -> EstimatorConfig:
        """Build from the ``[estimators]`` table (sub-tables or dotted keys).

        Parameters
        ----------
        values : mapping
            ``{"attitude": {...}, "position": {...}}`` or ``{"attitude.damping": ...}``
            (a leading ``"estimators."`` is accepted).
        source : str
            Prefix of error messages.

        Raises
        ------
        ValueError
            Naming the dotted key of an unknown key or a bad value.
        """
        flat = {}
        for key, value in values.items():
            k = key[len("estimators."):] if key.startswith("estimators.") else key
            if k in ("attitude", "position") and isinstance(value, Mapping):
                flat.update({f"{k}.{sub}": v for sub, v in value.items()})
            else:
                flat[k] = value
        allowed = [f"estimators.{k}" for k in ESTIMATOR_KEYS]
        for k in flat:
            if k not in ESTIMATOR_KEYS:
                near = difflib.get_close_matches(f"estimators.{k}", allowed, n=1, cutoff=0.6)
                hint = f" (did you mean {near[0]!r}?)" if near else ""
                raise ValueError(f"{source}: unknown key 'estimators.{k}'{hint}; allowed: "
                                 + ", ".join(allowed))
        kwargs = {k.split(".")[1]: v for k, v in flat.items()}
        try:
            return cls(**kwargs)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The ``[estimators]`` table as nested dicts.

        Returns
        -------
        dict
        """
        return {"attitude": {"tilt_bandwidth": self.tilt_bandwidth,
                             "yaw_bandwidth": self.yaw_bandwidth, "damping": self.damping},
                "position": {"estimate_bias": self.estimate_bias}}

    def build(self, sensors=None, g: float = 9.81
              ) -> tuple[ComplementaryFilter, PositionKalmanFilter]:
        """The two estimators for a sensor suite.

        Parameters
        ----------
        sensors : SensorSuite, optional
            The default suite if not given.
        g : float
            The plant's gravitational acceleration [m/s²].

        Returns
        -------
        ComplementaryFilter, PositionKalmanFilter
        """
        from qarm_ctrl.sensing.estimators import ComplementaryFilter, PositionKalmanFilter
        from qarm_ctrl.sensing.sensors import SensorSuite

        sensors = sensors or SensorSuite()
        cf = ComplementaryFilter(self.tilt_bandwidth, self.yaw_bandwidth, self.damping, g,
                                 sensors.gyro.rate)
        kf = PositionKalmanFilter(sensors.accel, sensors.position, g=g,
                                  estimate_bias=self.estimate_bias)
        return cf, kf
