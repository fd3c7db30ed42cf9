r"""The digital controller's rates, computation delay and what it reads: ``[digital]``.

:class:`DigitalConfig` is the contract between the design, the analysis and the
simulation engines for issue 12, item 4.  Its defaults are today's ideal model: a
continuous-time controller reading the true state, so the paper's designs (and
Table 5) are unchanged.

**Rate groups.**  The controller's blocks run in two groups
(:func:`rate_group`): the position PID in ``"position"``, at
:attr:`DigitalConfig.position_rate`; the attitude-command law, the attitude PID,
the disturbance observer and the force feed-forward in ``"attitude"``, at
:attr:`DigitalConfig.attitude_rate`.  The feed-forward is in the attitude group
because its output is added to the torque command (``tau_cmd = tau_com + tau_ff``,
paper Sec. 4) inside the attitude loop's one block
(:func:`~qarm_ctrl.controller.blocks.inner_loop`), and it reads the end-effector
force, a fast signal.

**Base rate.**  Everything sampled steps on one clock, the base rate
(:meth:`DigitalConfig.base_rate`): the IMU's (``sensors.gyro.rate``) when the
controller reads the estimators, else the attitude rate.  Every rate must divide
it (whole base ticks per sample); the error names the key.

**Computation delay.**  With ``computation_delay = true`` each group applies the
output it computed at its tick ``k`` at its tick ``k + 1`` (one of its own periods
later), the standard model of a controller whose computation takes a whole period.

This module is light (no numpy, no python-control): a design reads and checks it
without loading the analysis.  See docs/design.md (``[digital]``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:  # pragma: no cover
    from qarm_ctrl.sensing.sensors import SensorSuite

__all__ = ["DigitalConfig", "DIGITAL_KEYS", "ESTIMATION", "RATE_GROUPS", "rate_group"]

#: What the controller reads: the plant's states (``"true-state"``) or the
#: estimators' outputs ``<state>_hat`` (``"estimators"``).
ESTIMATION = ("true-state", "estimators")
#: The rate groups, fastest first.
RATE_GROUPS = ("attitude", "position")
#: Keys of the ``[digital]`` table (``digital.<key>`` in a design).
DIGITAL_KEYS = ("attitude_rate", "position_rate", "computation_delay", "estimation")

#: Controller block name -> its rate group.  The names are those of the blocks of
#: :func:`~qarm_ctrl.controller.blocks.paper_controller` and of their parts.
_GROUPS = {
    "position_pid": "position",
    "attitude_command": "attitude",
    "inner": "attitude",
    "attitude_pid": "attitude",
    "dob_roll": "attitude", "dob_pitch": "attitude", "dob_yaw": "attitude",
    "observer_sum": "attitude",
    "feedforward": "attitude", "feedforward_sum": "attitude",
    "ff_roll": "attitude", "ff_pitch": "attitude", "ff_yaw": "attitude",
}

_DOC = {
    "attitude_rate": ("Hz", "attitude group's rate: command law, attitude PID, observer, "
                            "feed-forward (0: continuous-time controller)"),
    "position_rate": ("Hz", "position PID's rate (0: the attitude rate); must divide "
                            "attitude_rate"),
    "computation_delay": ("-", "each rate group applies its output one of its own ticks "
                               "later"),
    "estimation": ("-", "the controller reads the 'true-state' or the 'estimators' "
                        "(<state>_hat)"),
}


def rate_group(block_name: str) -> Literal["attitude", "position"]:
    """The rate group a controller block runs in.

    Parameters
    ----------
    block_name : str
        A controller block's name: ``"position_pid"``, ``"attitude_command"``,
        ``"inner"`` (attitude PID + observer + feed-forward), or one of its parts
        (``"attitude_pid"``, ``"dob_roll"``, ``"feedforward"``, ...).

    Returns
    -------
    {"attitude", "position"}

    Raises
    ------
    ValueError
        For a name that is not a controller block.

    Examples
    --------
    >>> rate_group("position_pid"), rate_group("inner"), rate_group("feedforward")
    ('position', 'attitude', 'attitude')
    """
    try:
        return _GROUPS[block_name]  # type: ignore[return-value]
    except (KeyError, TypeError):
        near = difflib.get_close_matches(str(block_name), list(_GROUPS), n=1, cutoff=0.6)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise ValueError(f"block_name = {block_name!r}: not a controller block{hint}; "
                         f"known: {', '.join(_GROUPS)}") from None


def _whole_ticks(rate: float, base: float) -> int | None:
    """``base / rate`` if it is a whole number >= 1, else None."""
    ratio = base / rate
    n = round(ratio)
    return int(n) if n >= 1 and abs(ratio - n) <= 1e-9 * ratio else None


@dataclass(frozen=True)
class DigitalConfig:
    """The digital controller: rates, computation delay, and what it reads.

    Attributes
    ----------
    attitude_rate : float
        Rate of the attitude group [Hz] (:func:`rate_group`); ``0`` is the
        continuous-time controller (the default, the paper's).
    position_rate : float
        Rate of the position PID [Hz]; ``0`` is the attitude rate.  Must be
        ``attitude_rate / N`` for a whole ``N``.
    computation_delay : bool
        Each group applies the output of its tick ``k`` at its tick ``k + 1``.
        Needs ``attitude_rate > 0``.
    estimation : {"true-state", "estimators"}
        The controller reads the plant's states, or the estimators' ``<state>_hat``
        (the ``[sensors]`` and ``[estimators]`` tables of the design).

    Examples
    --------
    >>> d = DigitalConfig(attitude_rate=500.0, position_rate=100.0)
    >>> d.rate("position"), d.base_rate(), d.ticks()
    (100.0, 500.0, {'attitude': 1, 'position': 5})
    >>> DigitalConfig.from_dict({"attitude_rate": 500.0, "position_rate": 300.0})
    Traceback (most recent call last):
    ...
    ValueError: digital: digital.position_rate = 300.0: must divide digital.attitude_rate = \
500 Hz (whole attitude ticks per position tick; got 1.66667)
    """

    attitude_rate: float = 0.0
    position_rate: float = 0.0
    computation_delay: bool = False
    estimation: str = "true-state"

    def __post_init__(self) -> None:
        for name in ("attitude_rate", "position_rate"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ValueError(f"digital.{name} = {v!r}: must be a rate >= 0 [Hz]")
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"digital.{name} = {v!r}: must be finite and >= 0 [Hz] "
                                 "(0: continuous time)")
            object.__setattr__(self, name, float(v))
        if not isinstance(self.computation_delay, bool):
            raise ValueError(f"digital.computation_delay = {self.computation_delay!r}: must "
                             "be true or false")
        if self.estimation not in ESTIMATION:
            raise ValueError(f"digital.estimation = {self.estimation!r}: must be one of "
                             f"{', '.join(map(repr, ESTIMATION))}")
        fast, slow = self.attitude_rate, self.position_rate
        if slow > 0 and fast == 0:
            raise ValueError(f"digital.position_rate = {slow!r}: needs digital.attitude_rate > 0 "
                             "(a sampled position loop around a continuous attitude loop is "
                             "not modelled)")
        if slow > 0 and _whole_ticks(slow, fast) is None:
            raise ValueError(f"digital.position_rate = {slow!r}: must divide "
                             f"digital.attitude_rate = {fast:g} Hz (whole attitude ticks per "
                             f"position tick; got {fast / slow:.6g})")
        if self.computation_delay and fast == 0:
            raise ValueError("digital.computation_delay = True: needs digital.attitude_rate > 0 "
                             "(a delay of one tick of a sampled controller)")

    # -- the table ---------------------------------------------------------------------
    @classmethod
    def from_dict(cls, values: Mapping[str, Any], *, source: str = "digital") -> DigitalConfig:
        """Build from the ``[digital]`` table; absent keys keep their defaults.

        Parameters
        ----------
        values : mapping
            ``{"attitude_rate": 500.0, ...}`` (a leading ``"digital."`` is accepted).
        source : str
            Prefix of error messages (a file name).

        Raises
        ------
        ValueError
            Naming the dotted key ``digital.<key>`` of an unknown key or a bad value.
        """
        if not isinstance(values, Mapping):
            raise ValueError(f"{source}: 'digital' must be a table ([digital])")
        kwargs = {}
        allowed = [f"digital.{k}" for k in DIGITAL_KEYS]
        for key, value in values.items():
            k = key[len("digital."):] if key.startswith("digital.") else key
            if k not in DIGITAL_KEYS:
                near = difflib.get_close_matches(f"digital.{k}", allowed, n=1, cutoff=0.6)
                hint = f" (did you mean {near[0]!r}?)" if near else ""
                raise ValueError(f"{source}: unknown key 'digital.{k}'{hint}; allowed: "
                                 + ", ".join(allowed))
            kwargs[k] = value
        try:
            return cls(**kwargs)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        """The ``[digital]`` table (``from_dict(to_dict())`` is equal).

        Returns
        -------
        dict
        """
        return dataclasses.asdict(self)

    @staticmethod
    def describe(key: str) -> tuple[str, str]:
        """``(unit, meaning)`` of a key of the table, for files and help texts.

        Parameters
        ----------
        key : str
            One of :data:`DIGITAL_KEYS`.
        """
        return _DOC[key]

    # -- rates -------------------------------------------------------------------------
    @property
    def sampled(self) -> bool:
        """The controller is digital (``attitude_rate > 0``)."""
        return self.attitude_rate > 0.0

    @property
    def multirate(self) -> bool:
        """The position group runs slower than the attitude group."""
        return self.sampled and self.rate("position") < self.attitude_rate

    @property
    def uses_estimators(self) -> bool:
        """The controller reads ``<state>_hat`` from the estimators."""
        return self.estimation == "estimators"

    @property
    def periodic(self) -> bool:
        """The sampled loop is periodic, not time-invariant: multi-rate, or stepping the
        estimators at the IMU rate.  Such a loop broken at a point has no frequency
        response; its margins are the exact ones of
        :mod:`qarm_ctrl.analysis.sampled` (docs/analysis.md §18)."""
        return self.sampled and (self.multirate or self.uses_estimators)

    def rate(self, group: str) -> float:
        """The rate of a group [Hz]; 0 for a continuous-time controller.

        Parameters
        ----------
        group : {"attitude", "position"}
        """
        if group not in RATE_GROUPS:
            raise ValueError(f"group = {group!r}: must be one of {', '.join(RATE_GROUPS)}")
        if group == "position" and self.position_rate > 0:
            return self.position_rate
        return self.attitude_rate

    def block_rate(self, block_name: str) -> float:
        """The rate of a controller block [Hz] (:func:`rate_group`, then :meth:`rate`).

        Parameters
        ----------
        block_name : str
        """
        return self.rate(rate_group(block_name))

    def base_rate(self, sensors: SensorSuite | None = None) -> float:
        """The one clock every sampled part steps on [Hz].

        The IMU's rate (``sensors.gyro.rate``) when the controller reads the
        estimators, else the attitude rate (0 for a continuous-time controller that
        reads the true state).

        Parameters
        ----------
        sensors : SensorSuite, optional
            The design's sensors (the default suite if not given); used only with
            ``estimation = "estimators"``.

        Raises
        ------
        ValueError
            Naming ``digital.attitude_rate`` or ``digital.position_rate`` when it does
            not divide the base rate, or ``sensors.<sensor>.rate`` /
            ``sensors.position.latency`` when a sensor's sampling is not whole base
            ticks (:meth:`~qarm_ctrl.sensing.sensors.SensorSuite.ticks`).
        """
        if not self.uses_estimators:
            return self.attitude_rate
        if sensors is None:
            from qarm_ctrl.sensing.sensors import SensorSuite

            sensors = SensorSuite()
        base = float(sensors.gyro.rate)
        sensors.ticks(base)
        for key in ("attitude_rate", "position_rate"):
            rate = getattr(self, key)
            if rate > 0 and _whole_ticks(rate, base) is None:
                raise ValueError(f"digital.{key} = {rate!r}: must divide the base rate, the "
                                 f"IMU's sensors.gyro.rate = {base:g} Hz (whole ticks per "
                                 f"sample; got {base / rate:.6g})")
        return base

    def ticks(self, sensors: SensorSuite | None = None) -> dict[str, int]:
        """Base ticks per sample of each rate group (:meth:`base_rate`).

        Parameters
        ----------
        sensors : SensorSuite, optional
            As for :meth:`base_rate`.

        Returns
        -------
        dict
            ``{"attitude": n_a, "position": n_p}``; empty for a continuous-time
            controller.

        Raises
        ------
        ValueError
            As :meth:`base_rate`.
        """
        base = self.base_rate(sensors)
        if not self.sampled:
            return {}
        return {g: _whole_ticks(self.rate(g), base) for g in RATE_GROUPS}  # type: ignore
