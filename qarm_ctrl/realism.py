r"""What realism does to a design (issue 12, item 8): each implementation effect added
to the ideal model one at a time, its margins and its nonlinear metrics, and the
observer bandwidth at which it makes the loop unstable.

:func:`realism_study` takes a design (the paper's hover design by default) and, for
each effect of :data:`EFFECTS` (a set of dotted-key changes of the design: rotor lag,
a sampled controller, a computation delay, all of them) and each controller
(baseline, DOB):

* the margins at the chosen analysis points with the arm hanging, from
  :meth:`Design.margins` (``allmargin`` on the full closed loop: continuous, or the
  sampled loop of a ``[digital]`` table);
* closed-loop stability over the design's arm angles (the poles of
  :meth:`Design.closed_loop`);
* the scenario's Table 5 metrics from the compiled engine (the same design: the same
  rotor lag, sampling and delay as the analysis, one definition);

and, for the DOB, the **bandwidth limit**: the observer bandwidths (``g_1, g_2, g_3``
together) scaled by a factor ``s`` until the closed loop with the arm hanging (the
paper's linearisation point) turns unstable, found on a doubling grid and refined by
bisection to 2 % — and confirmed by two nonlinear runs of the ``torque-step``
scenario, just below and just above it.

The last two effects put the estimators in the loop (the controller reads
``<state>_hat``; docs/sensing.md): the analysis studies their linear blocks, the engine
runs the compiled filters on sampled sensors, first error-free, then with the default
sensors' noise, biases, fix latency and encoder steps.  Effects a study leaves out are
listed in :data:`NOT_MODELLED` (none now).  docs/realism.md section 5
shows a run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["EFFECTS", "NOT_MODELLED", "RealismStudy", "realism_study", "BandwidthLimit"]

#: The effects, each a set of design changes added to the ideal design (the realistic
#: rotor time constant of ``QuadArmParams.preset("realistic")``; a 500 Hz controller,
#: both rate groups; one period of computation delay on top; all three together; the
#: controller reading the estimators (docs/sensing.md) from the default sensors without
#: their errors (the filters still designed for them; the run option
#: ``simulate.sensor_errors = False``), then with their noise, biases and walks, the
#: fix's latency, and the encoder's steps).  A key ``simulate.X`` is an option of the
#: run, not a design key.
EFFECTS: dict[str, dict[str, Any]] = {
    "ideal": {},
    "rotor lag 25 ms": {"params.tau_m": 0.025},
    "sampled 500 Hz": {"digital.attitude_rate": 500.0, "digital.position_rate": 500.0},
    "500 Hz + 1-tick delay": {"digital.attitude_rate": 500.0, "digital.position_rate": 500.0,
                              "digital.computation_delay": True},
    "all three": {"params.tau_m": 0.025, "digital.attitude_rate": 500.0,
                  "digital.position_rate": 500.0, "digital.computation_delay": True},
    "estimators": {"digital.estimation": "estimators", "simulate.sensor_errors": False},
    "estimators + sensor errors": {"digital.estimation": "estimators"},
}
#: Effects the issue names that the study does not model (none since the estimators and
#: sensors run in the loop).
NOT_MODELLED: tuple[str, ...] = ()
#: Metrics of the nonlinear run shown.
METRICS = ("rms_x_error", "rms_z_error", "max_abs_pitch_deg", "rms_torque")
#: Largest bandwidth factor searched.
MAX_FACTOR = 256.0


def _db(g: float) -> float:
    return 20.0 * math.log10(g) if g > 0 and math.isfinite(g) else math.inf


def _stable(design, q1: float) -> tuple[bool, float]:
    """Closed-loop stability at q1 and the rightmost pole's real part (continuous) or
    the largest pole magnitude (discrete)."""
    cl = design.closed_loop(q1)
    p = np.asarray(cl.poles())
    if cl.isdtime():
        r = float(np.abs(p).max())
        return r < 1.0, r
    r = float(p.real.max())
    return r < 0.0, r


@dataclass(frozen=True)
class BandwidthLimit:
    """The observer bandwidth factor at which an effect makes the loop unstable.

    Attributes
    ----------
    effect : str
    factor : float or None
        The smallest factor s (on g_1, g_2, g_3 together) found unstable, to 2 %, with
        the stable factor just below it (s < 1: the design's own bandwidths are past the
        limit); None when stable up to :data:`MAX_FACTOR`, 0 when unstable at every
        factor down to ``1 / MAX_FACTOR``.
    g_2 : float or None
        The pitch observer bandwidth at the limit [rad/s].
    arm_angle_deg : float or None
        The arm angle of the search (hanging, -90).
    below, above : dict or None
        The nonlinear check at ``0.9 s`` and ``1.1 s``: ``diverged`` and the peak pitch
        [deg] of the ``torque-step`` scenario with the arm held at ``arm_angle_deg``.
    """

    effect: str
    factor: float | None
    g_2: float | None
    arm_angle_deg: float | None
    below: dict | None = None
    above: dict | None = None

    @property
    def confirmed(self) -> bool | None:
        """The nonlinear runs agree with the linear verdict: stable below, diverged or
        growing above (None: not checked)."""
        if self.below is None or self.above is None:
            return None
        return (not self.below["diverged"]) and (
            self.above["diverged"] or self.above["max_abs_pitch_deg"]
            > 10.0 * self.below["max_abs_pitch_deg"])


@dataclass(frozen=True)
class RealismStudy:
    """:func:`realism_study`'s result.

    Attributes
    ----------
    design : str
        The design's name.
    rows : tuple of dict
        Per effect and controller: ``effect``, ``controller``, ``changes``, ``stable``
        (over the arm angles), ``unstable_angles_deg``, ``margins`` (point -> PM [deg],
        GM+ [dB], GM- [dB], DM [s]) and ``metrics`` (with ``diverged``).
    limits : tuple of BandwidthLimit
    not_modelled : tuple of str
    scenario : str
    points : tuple of str
        The analysis points of the margin columns.
    duration : float or None
        The scenario's length [s] (None: its own).
    """

    design: str
    rows: tuple
    limits: tuple
    not_modelled: tuple = NOT_MODELLED
    scenario: str = "hover-arm"
    points: tuple = field(default=())
    duration: float | None = None

    @property
    def effects(self) -> tuple[str, ...]:
        """The effects studied, in order."""
        return tuple(dict.fromkeys(r["effect"] for r in self.rows))

    def table(self) -> str:
        """The study as text."""
        out = [f"realism study of {self.design!r} (margins with the arm hanging; "
               f"{self.scenario} metrics)"]
        head = f"{'effect':28s}{'ctrl':>9s}{'stable':>8s}"
        for p in self.points:
            head += f"{p + ' PM':>12s}{'DM ms':>8s}"
        head += "".join(f"{m[:12]:>14s}" for m in METRICS)
        out.append(head)
        for r in self.rows:
            line = f"{r['effect']:28s}{r['controller']:>9s}{'yes' if r['stable'] else 'NO':>8s}"
            for p in self.points:
                m = r["margins"][p]
                line += f"{m['phase_margin_deg']:12.2f}{1e3 * m['delay_margin_s']:8.1f}"
            line += "".join(f"{r['metrics'].get(m, math.nan):14.4g}" for m in METRICS)
            if r["metrics"].get("diverged"):
                line += "  (diverged)"
            out.append(line)
        out += ["", "observer bandwidth limit (g_1, g_2, g_3 scaled together; DOB):"]
        for b in self.limits:
            if b.factor is None:
                out.append(f"  {b.effect:28s} stable up to {MAX_FACTOR:g}x")
                continue
            if b.factor == 0.0:
                out.append(f"  {b.effect:28s} unstable at every factor down to "
                           f"1/{MAX_FACTOR:g} (q1 = {b.arm_angle_deg:g} deg)")
                continue
            conf = {None: "not checked", True: "confirmed", False: "NOT confirmed"}[
                b.confirmed]
            out.append(f"  {b.effect:28s} unstable from {b.factor:.3g}x (g_2 = {b.g_2:.4g} "
                       f"rad/s) at q1 = {b.arm_angle_deg:g} deg; nonlinear: {conf}")
        if self.not_modelled:
            out.append("not modelled yet: " + ", ".join(self.not_modelled))
        return "\n".join(out)

    def to_dict(self) -> dict:
        """JSON-ready."""
        from qarm_ctrl.requirements import json_safe

        return json_safe({
            "design": self.design, "scenario": self.scenario, "points": list(self.points),
            "duration": self.duration,
            "rows": list(self.rows), "not_modelled": list(self.not_modelled),
            "limits": [{"effect": b.effect, "factor": b.factor, "g_2": b.g_2,
                        "arm_angle_deg": b.arm_angle_deg, "below": b.below,
                        "above": b.above, "confirmed": b.confirmed} for b in self.limits]})

    @classmethod
    def read(cls, path, *, source: str | None = None) -> RealismStudy:
        """The study saved in a JSON file (``qarm-ctrl realism --json``).

        Parameters
        ----------
        path : str or Path
        source : str, optional
            Named in the error (the path by default).

        Raises
        ------
        ValueError
            For a missing file, one that is not JSON, or not a study.
        """
        import json
        from pathlib import Path

        source = source or str(path)
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ValueError(f"{source}: no such file") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{source}: not a JSON realism study ({exc})") from None
        if not isinstance(data, dict):
            raise ValueError(f"{source}: not a JSON realism study (top level is not a "
                             "table)")
        return cls.from_dict(data, source=source)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "realism study"
                  ) -> RealismStudy:
        """The study :meth:`to_dict` wrote (a ``--json`` file read back).

        Parameters
        ----------
        data : mapping
        source : str
            Named in the error.

        Raises
        ------
        ValueError
            Naming the missing or malformed entry.
        """
        try:
            rows = tuple({**r, "margins": {p: {k: _number(v) for k, v in m.items()}
                                           for p, m in r["margins"].items()},
                          "metrics": {k: _number(v) for k, v in r["metrics"].items()}}
                         for r in data["rows"])
            limits = tuple(BandwidthLimit(b["effect"], b["factor"], b["g_2"],
                                          b["arm_angle_deg"], b["below"], b["above"])
                           for b in data["limits"])
            duration = data.get("duration")
            return cls(str(data["design"]), rows, limits, tuple(data["not_modelled"]),
                       str(data["scenario"]), tuple(data["points"]),
                       None if duration is None else float(duration))
        except (KeyError, TypeError, AttributeError, ValueError) as exc:
            raise ValueError(f"{source}: not a realism study written by qarm-ctrl realism "
                             f"--json (missing or malformed {exc})") from None


def _number(v):
    """A JSON value back to its number (``json_safe`` writes inf as a string, nan as
    null); a flag stays a flag."""
    if isinstance(v, bool):
        return v
    return math.nan if v is None else float(v)


def _scaled(design, s: float):
    g = design.gains
    return design.replace("gains.g_1", g.g_1 * s, "gains.g_2", g.g_2 * s,
                          "gains.g_3", g.g_3 * s)


def _first_unstable(design, angles_rad: Sequence[float]) -> tuple[bool, float | None]:
    for q in angles_rad:
        ok, _ = _stable(design, q)
        if not ok:
            return False, math.degrees(q)
    return True, None


def bandwidth_limit(design, *, angles_deg: Sequence[float], max_factor: float = MAX_FACTOR,
                    rel: float = 0.02) -> tuple[float | None, float | None]:
    """The smallest observer bandwidth factor (to ``rel``) at which the closed loop at
    one of ``angles_deg`` is unstable, with every smaller factor down to the stable one
    below it stable, and that angle.  From the design's own bandwidths (factor 1)
    upwards when the design is stable, downwards otherwise (a factor below 1: the
    design's bandwidths are already past the limit).  ``(None, None)`` if stable up to
    ``max_factor``; ``(0.0, angle)`` if unstable down to ``1 / max_factor``.
    """
    angles = [math.radians(a) for a in angles_deg]
    ok, where = _first_unstable(design, angles)
    if ok:                                  # double until unstable
        lo, hi = 1.0, 2.0
        while True:
            ok, where = _first_unstable(_scaled(design, hi), angles)
            if not ok:
                break
            lo, hi = hi, 2.0 * hi
            if lo >= max_factor:
                return None, None
    else:                                   # halve until stable
        lo, hi = 0.5, 1.0
        while True:
            ok, w = _first_unstable(_scaled(design, lo), angles)
            if ok:
                break
            hi, where, lo = lo, w, 0.5 * lo
            if lo < 1.0 / max_factor:
                return 0.0, where
    while hi / lo > 1.0 + rel:
        mid = math.sqrt(lo * hi)
        ok, w = _first_unstable(_scaled(design, mid), angles)
        if ok:
            lo = mid
        else:
            hi, where = mid, w
    return hi, where


def _nonlinear_check(design, s: float, duration: float, arm_angle_deg: float) -> dict:
    r = _scaled(design, s).simulate("torque-step", duration=duration,
                                    overrides={"arm.q1": math.radians(arm_angle_deg)})
    return {"factor": s, "diverged": bool(r.diverged),
            "max_abs_pitch_deg": float(r.metrics["max_abs_pitch_deg"])}


def realism_study(design=None, *, effects: Mapping[str, Mapping[str, Any]] | None = None,
                  points: Sequence[str] = ("tau_x", "tau_y", "tau_z"),
                  scenario: str = "hover-arm", duration: float | None = None,
                  bandwidth: bool = True, confirm_duration: float = 20.0,
                  progress: Callable[[str], None] | None = None,
                  resume: RealismStudy | None = None,
                  on_effect: Callable[[RealismStudy], None] | None = None) -> RealismStudy:
    """Each effect added to the design alone: margins, stability, nonlinear metrics,
    and the observer bandwidth limit (see the module notes).

    Parameters
    ----------
    design : Design, optional
        The ideal design (the paper's hover design by default); each effect's changes
        are applied to it with :meth:`Design.replace`.
    effects : mapping of str to mapping, optional
        Effect name -> dotted-key changes of the design, and ``simulate.X`` options of
        its runs (:data:`EFFECTS` by default).
    points : sequence of str
        Analysis points whose margins are shown.
    scenario : str
        The nonlinear scenario (its own duration unless ``duration``).
    duration : float, optional
        Shorten the scenario [s].
    bandwidth : bool
        Search each effect's observer bandwidth limit (DOB).
    confirm_duration : float
        Length [s] of the two ``torque-step`` runs confirming each limit (0: none).
    progress : callable(str), optional
        Called with a line before each step.
    resume : RealismStudy, optional
        A study of the same design, points, scenario and duration cut short (by
        Ctrl-C, say): its effects are kept and only the others computed.
    on_effect : callable(RealismStudy), optional
        Called with the study so far after each effect (the command line saves it, so
        an interrupted study resumes).

    Returns
    -------
    RealismStudy

    Raises
    ------
    ValueError
        For an unknown analysis point or a change key the design does not have (naming
        it), or a ``resume`` study of another design, points, scenario or duration.
    """
    from qarm_ctrl.controller.loops import ANALYSIS_POINTS
    from qarm_ctrl.design import Design

    design = design or Design.paper("hover")
    effects = dict(EFFECTS if effects is None else effects)
    bad = [p for p in points if p not in ANALYSIS_POINTS]
    if bad:
        raise ValueError(f"points: unknown analysis point {bad[0]!r}; allowed: "
                         f"{', '.join(ANALYSIS_POINTS)}")
    say = progress or (lambda _m: None)
    done_rows: dict[str, list] = {}
    done_limits: dict[str, BandwidthLimit] = {}
    if resume is not None:
        mine = (design.name, tuple(points), scenario, duration)
        theirs = (resume.design, tuple(resume.points), resume.scenario, resume.duration)
        if mine != theirs:
            raise ValueError(f"resume: the saved study is of (design, points, scenario, "
                             f"duration) = {theirs!r}, this one {mine!r}")
        for r in resume.rows:
            done_rows.setdefault(r["effect"], []).append(r)
        done_limits = {b.effect: b for b in resume.limits}
    hanging = -math.pi / 2
    angles = [math.radians(a) for a in design.arm_angles_deg]
    rows, limits = [], []

    def study() -> RealismStudy:
        return RealismStudy(design.name, tuple(rows), tuple(limits), NOT_MODELLED,
                            scenario, tuple(points), duration)

    for name, changes in effects.items():
        if name in done_rows and (not bandwidth or name in done_limits):
            say(f"{name}: kept from the saved study")
            rows += done_rows[name]
            if bandwidth:
                limits.append(done_limits[name])
            continue
        run = {k.removeprefix("simulate."): v for k, v in changes.items()
               if k.startswith("simulate.")}
        keys = {k: v for k, v in changes.items() if not k.startswith("simulate.")}
        base = design.replace(**keys) if keys else design
        for ctrl in ("baseline", "dob"):
            d = base.replace(controller=ctrl)
            say(f"{name}, {ctrl}: margins and stability")
            margins = {}
            for p in points:
                m = d.margins(p, hanging)
                gm = np.asarray(m.gain_margin, dtype=float)
                up, down = gm[gm > 1.0], gm[gm < 1.0]
                margins[p] = {
                    "phase_margin_deg": float(np.min(m.phase_margin)) if np.size(
                        m.phase_margin) else math.inf,
                    "gain_margin_db": _db(float(up.min())) if up.size else math.inf,
                    "gain_reduction_margin_db": _db(float(down.max())) if down.size
                    else -math.inf,
                    "delay_margin_s": float(np.min(m.delay_margin)) if np.size(
                        m.delay_margin) else math.inf,
                    "stable": bool(m.stable)}
            unstable = [math.degrees(q) for q in angles if not _stable(d, q)[0]]
            say(f"{name}, {ctrl}: {scenario}")
            res = d.simulate(scenario, duration=duration, **run)
            met = {k: float(res.metrics[k]) for k in METRICS if k in res.metrics}
            met["diverged"] = bool(res.diverged)
            rows.append({"effect": name, "controller": ctrl, "changes": dict(changes),
                         "stable": not unstable, "unstable_angles_deg": unstable,
                         "margins": margins, "metrics": met})
        if bandwidth:
            say(f"{name}: observer bandwidth limit")
            d = base.replace(controller="dob")
            s, where = bandwidth_limit(d, angles_deg=(-90.0,))
            below = above = None
            if s and confirm_duration > 0:
                below = _nonlinear_check(d, 0.9 * s, confirm_duration, where)
                above = _nonlinear_check(d, 1.1 * s, confirm_duration, where)
            limits.append(BandwidthLimit(name, s, None if s is None else d.gains.g_2 * s,
                                         where, below, above))
        if on_effect is not None:
            on_effect(study())
    return study()
