"""Stability-margin requirements and their verdicts: one definition for the whole package.

A :class:`Requirements` value says what a loop must have (gain margins both ways,
phase, delay and peak sensitivity); :meth:`Requirements.check` judges one loop's
:class:`~qarm_ctrl.analysis.margins.LoopMargins` and returns one
:class:`RequirementCheck` per requirement.  The margin survey, the design report and
``qarm-ctrl design check`` all judge with it.  See ``docs/analysis.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from qarm_ctrl.analysis.margins import LoopMargins

__all__ = ["Requirements", "RequirementCheck", "REQUIREMENT_NAMES", "REQUIREMENT_LABELS",
           "json_safe", "db"]

#: The requirements in the order :meth:`Requirements.check` returns them.
REQUIREMENT_NAMES = ("stable", "gain_margin", "gain_reduction_margin", "phase_margin",
                     "delay_margin", "max_sensitivity")
#: Short labels for tables (a failed ``stable`` reads "unstable").
REQUIREMENT_LABELS = {"stable": "unstable", "gain_margin": "GM", "gain_reduction_margin": "GM-",
                      "phase_margin": "PM", "delay_margin": "DM", "max_sensitivity": "Ms"}


def db(g: float) -> float:
    """A gain in decibels (0 -> -inf, inf -> inf, nan -> nan)."""
    if math.isnan(g):
        return math.nan
    if g <= 0:
        return -math.inf
    return math.inf if math.isinf(g) else 20.0 * math.log10(g)


def json_safe(x: Any) -> Any:
    """A JSON-safe value: inf as ``"inf"``/``"-inf"``, nan as ``None``, numpy scalars and
    arrays as Python numbers and lists, tuples as lists, dicts recursively.

    The one JSON sanitiser of the package (margins, survey, report, simulation results).
    """
    if isinstance(x, bool | str) or x is None:
        return x
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        x = float(x)
        if math.isnan(x):
            return None
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return x
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple | np.ndarray):
        return [json_safe(v) for v in (x.tolist() if isinstance(x, np.ndarray) else x)]
    if isinstance(x, complex | np.complexfloating):
        return {"re": json_safe(x.real), "im": json_safe(x.imag)}
    return str(x)  # anything else (a path, an enum) by its text


def _number(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValueError(f"Requirements.{what} = {value!r}: must be a real number")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"Requirements.{what} = {value!r}: must be finite")
    return v


@dataclass(frozen=True)
class RequirementCheck:
    """The verdict on one requirement for one loop.

    Attributes
    ----------
    name : str
        ``"stable"``, ``"gain_margin"``, ``"gain_reduction_margin"``,
        ``"phase_margin"``, ``"delay_margin"`` or ``"max_sensitivity"``.
    passed : bool
    value : float
        What was measured, in the unit of the requirement (dB, deg, s, -); for
        ``"stable"`` the largest real part of the closed-loop poles [1/s].
    limit : float
        The requirement (same unit); nan for ``"stable"``.
    reason : str
        One line saying why it passed or failed.
    """

    name: str
    passed: bool
    value: float
    limit: float
    reason: str

    def to_dict(self) -> dict:
        """JSON-able dict (inf as ``"inf"``, nan as ``None``)."""
        return {"name": self.name, "passed": self.passed, "value": json_safe(self.value),
                "limit": json_safe(self.limit), "reason": self.reason}


@dataclass(frozen=True)
class Requirements:
    r"""Stability-margin requirements of one loop at one analysis point.

    Defaults are the customary classical figures of flight-control practice
    (:math:`\pm 6` dB, 45°) plus a peak-sensitivity and a delay requirement.

    Attributes
    ----------
    gain_margin_db : float
        Required gain-*increase* margin [dB], ``> 0``: the smallest margin above
        0 dB over all phase crossovers must be at least this (6 dB: the loop gain
        may double).
    gain_reduction_margin_db : float or None
        Required gain-*reduction* margin [dB], ``< 0``, or ``None`` to report it
        without judging it.  A conditionally stable loop (one with a phase crossover
        where :math:`|L| > 1`, e.g. a PID around a double integrator with a small
        :math:`k_p`) goes unstable if its gain *drops*; the largest margin below
        0 dB must be at most this (-6 dB: the loop gain may halve).  Default
        ``-6.0``: a control engineer reads "6 dB gain margin" as :math:`\pm 6` dB,
        because actuator effectiveness, battery voltage and mass errors move the loop
        gain both ways; one-sided requirements hide exactly the conditionally stable
        loops.
    phase_margin_deg : float
        Required phase margin [deg], in (0, 180): :math:`\min |PM|` over all gain
        crossovers.
    max_sensitivity : float
        Largest allowed :math:`M_s = \|S\|_\infty` [-], ``> 1``.  (:math:`M_s \le 2`
        alone guarantees :math:`GM \ge 6` dB, a reduction margin below -3.5 dB and
        :math:`PM \ge 29°`.)
    delay_margin_s : float
        Required delay margin [s], ``>= 0``.

    Raises
    ------
    ValueError
        Naming the field, if a value is not a finite number of the right sign.

    Examples
    --------
    >>> Requirements().gain_margin_db, Requirements(phase_margin_deg=30).phase_margin_deg
    (6.0, 30.0)
    >>> Requirements(max_sensitivity=0.5)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: Requirements.max_sensitivity = 0.5: must be > 1 ...
    """

    gain_margin_db: float = 6.0
    gain_reduction_margin_db: float | None = -6.0
    phase_margin_deg: float = 45.0
    max_sensitivity: float = 2.0
    delay_margin_s: float = 0.020

    def __post_init__(self) -> None:
        gm = _number(self.gain_margin_db, "gain_margin_db")
        if gm <= 0:
            raise ValueError(f"Requirements.gain_margin_db = {self.gain_margin_db!r}: must be "
                             "> 0 dB (a gain-increase margin)")
        if self.gain_reduction_margin_db is not None:
            gr = _number(self.gain_reduction_margin_db, "gain_reduction_margin_db")
            if gr >= 0:
                raise ValueError(
                    f"Requirements.gain_reduction_margin_db = "
                    f"{self.gain_reduction_margin_db!r}: must be < 0 dB (a gain-reduction "
                    "margin), or None to report it without a requirement")
        pm = _number(self.phase_margin_deg, "phase_margin_deg")
        if not 0 < pm < 180:
            raise ValueError(f"Requirements.phase_margin_deg = {self.phase_margin_deg!r}: "
                             "must be in (0, 180) degrees")
        ms = _number(self.max_sensitivity, "max_sensitivity")
        if ms <= 1:
            raise ValueError(f"Requirements.max_sensitivity = {self.max_sensitivity!r}: must "
                             "be > 1 (M_s >= 1 for every loop that rolls off, S(inf) = 1)")
        dm = _number(self.delay_margin_s, "delay_margin_s")
        if dm < 0:
            raise ValueError(f"Requirements.delay_margin_s = {self.delay_margin_s!r}: must be "
                             ">= 0 s")
        # Store plain floats whatever numeric type was given.
        object.__setattr__(self, "gain_margin_db", gm)
        if self.gain_reduction_margin_db is not None:
            object.__setattr__(self, "gain_reduction_margin_db", gr)
        object.__setattr__(self, "phase_margin_deg", pm)
        object.__setattr__(self, "max_sensitivity", ms)
        object.__setattr__(self, "delay_margin_s", dm)

    @classmethod
    def from_dict(cls, values: dict[str, Any], *, source: str = "input",
                  prefix: str = "requirements.") -> Requirements:
        """Build from a TOML table: the field names as keys, ``"off"`` for no
        gain-reduction requirement; absent keys keep the defaults.

        Parameters
        ----------
        values : dict
        source : str
            Named in error messages (a file name).
        prefix : str
            How the keys are named in error messages.

        Raises
        ------
        ValueError
            Naming the key, for an unknown key (with the allowed ones) or a bad value.
        """
        allowed = [f.name for f in dataclasses.fields(cls)]
        for k in values:
            if k not in allowed:
                raise ValueError(f"{source}: unknown key {prefix + k!r}; allowed in "
                                 f"[{prefix.rstrip('.')}]: "
                                 + ", ".join(prefix + a for a in allowed))
        v = dict(values)
        off = v.get("gain_reduction_margin_db")
        if off == "off":
            v["gain_reduction_margin_db"] = None
        elif isinstance(off, str):
            raise ValueError(f"{source}: {prefix}gain_reduction_margin_db = {off!r}: must be a "
                             "number of dB < 0, or 'off'")
        try:
            return cls(**v)
        except ValueError as exc:
            raise ValueError(f"{source}: {str(exc).replace('Requirements.', prefix)}") from None

    def to_dict(self) -> dict[str, Any]:
        """The TOML table of :meth:`from_dict` (``"off"`` for no gain-reduction requirement)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if out["gain_reduction_margin_db"] is None:
            out["gain_reduction_margin_db"] = "off"
        return out

    def summary(self) -> str:
        """One line: ``GM >= 6 dB, GM- <= -6 dB, |PM| >= 45 deg, DM >= 20 ms, Ms <= 2``."""
        return (f"GM >= {self.gain_margin_db:g} dB, "
                + (f"GM- <= {self.gain_reduction_margin_db:g} dB, "
                   if self.gain_reduction_margin_db is not None else "")
                + f"|PM| >= {self.phase_margin_deg:g} deg, "
                f"DM >= {1e3 * self.delay_margin_s:g} ms, Ms <= {self.max_sensitivity:g}")

    def check(self, margins: LoopMargins, max_sensitivity: float, *,
              stable: bool | None = None, max_pole_real: float = math.nan
              ) -> tuple[RequirementCheck, ...]:
        """Judge one loop.

        Parameters
        ----------
        margins : LoopMargins
            Or any object with ``gain_margin, gm_frequency, phase_margin,
            pm_frequency, delay_margin, dm_frequency`` arrays and ``stable``.
        max_sensitivity : float
            :math:`M_s` [-] (nan if unknown, which fails).
        stable : bool, optional
            Closed-loop verdict overriding ``margins.stable`` (the survey passes the
            verdict from the closed loop's poles).
        max_pole_real : float
            Largest real part of the closed-loop poles [1/s], for the message.

        Returns
        -------
        tuple of RequirementCheck
            ``stable``, ``gain_margin``, ``gain_reduction_margin``, ``phase_margin``,
            ``delay_margin``, ``max_sensitivity``, in that order.
        """
        ok = bool(margins.stable if stable is None else stable)
        up, w_up, lo, w_lo = _one_sided(margins)
        pm = np.asarray(margins.phase_margin, float)
        pm_w = np.asarray(margins.pm_frequency, float)
        dm = np.asarray(margins.delay_margin, float)
        dm_w = np.asarray(margins.dm_frequency, float)
        out = [RequirementCheck(
            "stable", ok, float(max_pole_real), math.nan,
            "closed loop stable" if ok else
            "closed loop UNSTABLE: the margins are distances to the boundary, not guarantees")]
        unstable = "closed loop unstable"

        # Gain increase.
        need = self.gain_margin_db
        v = db(up)
        if not ok:
            out.append(RequirementCheck("gain_margin", False, v, need, unstable))
        elif math.isinf(up):
            out.append(RequirementCheck("gain_margin", True, v, need,
                                        "no phase crossover with |L| < 1: any gain increase"))
        else:
            p = v >= need
            out.append(RequirementCheck(
                "gain_margin", p, v, need,
                f"GM {v:+.2f} dB at {w_up:.4g} rad/s {'>=' if p else '<'} {need:g} dB"))

        # Gain reduction.
        need_r = self.gain_reduction_margin_db
        v = db(lo)
        limit = math.nan if need_r is None else need_r
        if need_r is None:
            text = ("no gain-reduction crossover" if lo == 0 else
                    f"gain-reduction margin {v:+.2f} dB at {w_lo:.4g} rad/s (reported only)")
            out.append(RequirementCheck("gain_reduction_margin", ok, v, limit,
                                        text if ok else unstable))
        elif not ok:
            out.append(RequirementCheck("gain_reduction_margin", False, v, limit, unstable))
        elif lo == 0:
            out.append(RequirementCheck("gain_reduction_margin", True, v, limit,
                                        "no phase crossover with |L| > 1: any gain reduction"))
        else:
            p = v <= need_r
            out.append(RequirementCheck(
                "gain_reduction_margin", p, v, limit,
                f"gain-reduction margin {v:+.2f} dB at {w_lo:.4g} rad/s "
                f"{'<=' if p else '>'} {need_r:g} dB"
                + ("" if p else " (conditionally stable: a gain drop destabilises)")))

        # Phase.
        need = self.phase_margin_deg
        if pm.size == 0:
            out.append(RequirementCheck("phase_margin", ok, math.inf, need,
                                        "no gain crossover" if ok else unstable))
        else:
            i = int(np.argmin(np.abs(pm)))
            v = float(abs(pm[i]))
            if not ok:
                out.append(RequirementCheck("phase_margin", False, v, need, unstable))
            else:
                p = v >= need
                lead = " (a phase lead)" if pm[i] < 0 else ""
                out.append(RequirementCheck(
                    "phase_margin", p, v, need,
                    f"|PM| {v:.2f} deg{lead} at {pm_w[i]:.4g} rad/s "
                    f"{'>=' if p else '<'} {need:g} deg"))

        # Delay.  A loop that any delay destabilises (|L(j inf)| >= 1) has margin 0.
        need = self.delay_margin_s
        if not getattr(margins, "delay_tolerant", True):
            hf = float(getattr(margins, "high_frequency_gain", math.nan))
            out.append(RequirementCheck("delay_margin", ok and need <= 0.0, 0.0, need,
                                        f"DM 0: |L(j inf)| = {hf:.4g} >= 1, any delay "
                                        "destabilises"))
        elif dm.size == 0:
            out.append(RequirementCheck("delay_margin", ok, math.inf, need,
                                        "no gain crossover: no delay destabilises"
                                        if ok else unstable))
        else:
            i = int(np.argmin(dm))
            v = float(dm[i])
            if not ok:
                out.append(RequirementCheck("delay_margin", False, v, need, unstable))
            else:
                p = v >= need
                out.append(RequirementCheck(
                    "delay_margin", p, v, need,
                    f"DM {1e3 * v:.4g} ms at {dm_w[i]:.4g} rad/s "
                    f"{'>=' if p else '<'} {1e3 * need:g} ms"))

        # Peak sensitivity.
        need = self.max_sensitivity
        ms = float(max_sensitivity)
        if not ok or math.isnan(ms):
            out.append(RequirementCheck("max_sensitivity", False, ms, need,
                                        unstable if not ok else "M_s unknown"))
        else:
            p = ms <= need
            out.append(RequirementCheck("max_sensitivity", p, ms, need,
                                        f"Ms {ms:.3f} {'<=' if p else '>'} {need:g}"))
        return tuple(out)


def _one_sided(margins) -> tuple[float, float, float, float]:
    """(smallest GM >= 1, its frequency, largest GM < 1, its frequency); inf/0 if none."""
    gm = np.asarray(margins.gain_margin, float)
    w = np.asarray(margins.gm_frequency, float)
    up_mask, lo_mask = gm >= 1.0, gm < 1.0
    up, w_up = math.inf, math.nan
    if up_mask.any():
        i = np.nonzero(up_mask)[0][np.argmin(gm[up_mask])]
        up, w_up = float(gm[i]), float(w[i])
    lo, w_lo = 0.0, math.nan
    if lo_mask.any():
        i = np.nonzero(lo_mask)[0][np.argmax(gm[lo_mask])]
        lo, w_lo = float(gm[i]), float(w[i])
    return up, w_up, lo, w_lo
