"""``compare``: designs side by side -- what differs, the goals' worst cases, the scenarios.

See docs/tuning.md, section '6. Comparing designs'.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from qarm_ctrl.tuning.goals import Goal, GoalSet

__all__ = ["Comparison", "campaign_summary", "compare", "requirement_goals", "SCENARIO_METRICS"]

#: Metrics of a scenario run shown side by side (the Table 5 ones first).
SCENARIO_METRICS = ("rms_x_error", "rms_y_error", "max_abs_pitch_deg", "rms_torque",
                    "peak_torque")


def requirement_goals(design) -> GoalSet:
    """A design's own margin requirements as goals (every point, its arm angles).

    Parameters
    ----------
    design : Design
    """
    r = design.requirements
    goals = [Goal("phase_margin", min=r.phase_margin_deg), Goal("gain_margin",
                                                                min=r.gain_margin_db),
             Goal("delay_margin", min=r.delay_margin_s),
             Goal("max_sensitivity", max=r.max_sensitivity), Goal("damping", min=0.0)]
    if r.gain_reduction_margin_db is not None:
        goals.insert(2, Goal("gain_reduction_margin", max=r.gain_reduction_margin_db))
    return GoalSet(tuple(goals), tuple(design.arm_angles_deg), name="requirements")


@dataclass(frozen=True, eq=False)
class Comparison:
    """Designs side by side.

    Attributes
    ----------
    designs : tuple of Design
    goals : GoalSet
    differences : tuple of (str, tuple)
        Dotted key and its value in each design, for every key that differs.
    worst : tuple of dict
        Per design: goal name -> its worst :class:`~qarm_ctrl.tuning.evaluate.GoalValue`
        (fast evaluation over the goal set's arm angles and vehicles).
    scenarios : dict
        Scenario name -> per design a dict of :data:`SCENARIO_METRICS` and ``diverged``.
    runs : dict
        Scenario name -> per design its :class:`~qarm_ctrl.simulation.SimulationResult`
        (the histories the comparison report overlays; not in :meth:`to_dict`).
    campaigns : tuple of dict
        Per campaign result given to :func:`compare`: :func:`campaign_summary`'s dict
        (name, design, which compared design it is, row counts, yields).
    """

    designs: tuple
    goals: GoalSet
    differences: tuple
    worst: tuple
    scenarios: dict
    runs: dict = field(default_factory=dict, repr=False)
    campaigns: tuple = ()

    def table(self) -> str:
        """The comparison as text: differing keys, goal verdicts, scenario metrics."""
        names = [d.name for d in self.designs]
        w = max(12, *(len(n) for n in names),
                *(len(_fmt(v)) for _, vals in self.differences for v in vals))
        head = f"{'':34s}" + "".join(f"{n:>{w + 1}s}" for n in names)
        out = ["keys that differ", head]
        for key, vals in self.differences:
            out.append(f"{key:34s}" + "".join(f"{_fmt(v):>{w + 1}s}" for v in vals))
        if not self.differences:
            out.append("  (none)")
        out += ["", f"goals ({self.goals.name}): worst case over arm angles and vehicles, "
                f"fast evaluation (ok/NO: not the independent check of qarm-ctrl tune)", head]
        for g in self.goals.goals:
            cells = []
            for wd in self.worst:
                r = wd.get(g.name)
                cells.append("-" if r is None else
                             f"{_fmt(r.value)} {'ok' if r.met else 'NO'}")
            out.append(f"{g.requirement()[:34]:34s}" + "".join(f"{c:>{w + 1}s}" for c in cells))
        for scen, per in self.scenarios.items():
            out += ["", f"scenario {scen!r}", head]
            for m in (*SCENARIO_METRICS, "diverged"):
                out.append(f"{m:34s}" + "".join(f"{_fmt(p.get(m)):>{w + 1}s}" for p in per))
        for c in self.campaigns:
            out += ["", f"campaign {c['name']!r} ({c['out']}): design {c['design']!r}"
                    + ("" if c["compared"] is not None else " (not one of the compared "
                       "designs)") + f", {c['samples']} samples"]
            for y in c["yields"]:
                out.append(f"  {y['controller']:10s} {y['requirement'][:40]:40s} "
                           f"{y['passed']:>4d}/{y['n']:<4d} {_pct(y)}")
        return "\n".join(out)

    def to_dict(self) -> dict:
        """JSON-ready."""
        from qarm_ctrl.requirements import json_safe

        return json_safe({
            "designs": [d.name for d in self.designs], "goals": self.goals.to_dict(),
            "differences": [{"key": k, "values": list(v)} for k, v in self.differences],
            "worst": [{k: r.to_dict() for k, r in wd.items()} for wd in self.worst],
            "scenarios": self.scenarios, "campaigns": list(self.campaigns)})


def _pct(y: dict) -> str:
    """A yield as 'f % [low, high] %' (95 % Wilson interval), '-' with no valid row."""
    if not y["n"]:
        return "-"
    return (f"{100 * y['passed'] / y['n']:.0f} % "
            f"[{100 * y['low']:.0f}, {100 * y['high']:.0f}] %")


def campaign_summary(result, designs: Sequence = ()) -> dict:
    """What a comparison shows of one campaign: its yields, read from its rows.

    Parameters
    ----------
    result : CampaignResult or str or Path
        A campaign's result or its output folder (``qarm-ctrl campaign --out DIR``).
    designs : sequence of Design
        The compared designs: ``compared`` is the index of the one equal to the
        campaign's nominal design, or None.

    Returns
    -------
    dict
        ``name``, ``out``, ``design`` (its name), ``compared``, ``samples`` (of the
        definition), ``complete``, ``counts`` (per controller: ok, invalid, failed,
        diverged) and ``yields`` (per controller and requirement, and ``"all"``:
        passed, n valid rows, 95 % Wilson interval ``low``/``high``).

    Raises
    ------
    ValueError
        If a folder holds no campaign.
    """
    from qarm_ctrl.campaign.result import CampaignResult

    if not isinstance(result, CampaignResult):
        result = CampaignResult.load(result)
    c = result.campaign
    compared = next((i for i, d in enumerate(designs) if d == c.design), None)
    return {"name": c.name, "out": str(result.out), "design": c.design.name,
            "compared": compared, "samples": c.samples, "complete": result.complete,
            "counts": result.counts(),
            "yields": [{"controller": y.controller, "requirement": y.requirement,
                        "passed": y.passed, "n": y.n, "low": y.low, "high": y.high}
                       for y in result.yields()]}


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else str(v)
    return "-" if v is None else str(v)


def compare(designs: Sequence, *, goals: GoalSet | None = None,
            scenarios: Sequence[str] = ("hover-arm", "force-track"), campaigns: Sequence = (),
            progress=None) -> Comparison:
    """Compare designs: differing keys, each goal's worst case, scenario metrics.

    Parameters
    ----------
    designs : sequence of Design
        Two or more.
    goals : GoalSet, optional
        The first design's requirements (:func:`requirement_goals`) by default.
    scenarios : sequence of str
        Scenarios each design flies with its own controller (none: ``()``).
    campaigns : sequence of CampaignResult or path
        Campaign results (or their folders) whose yields the comparison shows
        (:func:`campaign_summary`); they are read, not run.
    progress : callable(str), optional
        Called with a line before each step.

    Returns
    -------
    Comparison

    Raises
    ------
    ValueError
        For fewer than two designs.
    """
    from qarm_ctrl.tuning.evaluate import GoalEvaluator, vehicles_of, worst_records

    designs = tuple(designs)
    if len(designs) < 2:
        raise ValueError(f"compare: need at least two designs, got {len(designs)}")
    goals = goals or requirement_goals(designs[0])
    keys = [k for k in designs[0].keys() if k != "description"]
    diffs = tuple((k, tuple(d.get(k) for d in designs)) for k in keys
                  if len({repr(d.get(k)) for d in designs}) > 1)
    worst = []
    for d in designs:
        if progress is not None:
            progress(f"goals of {d.name!r}")
        angles = goals.arm_angles_deg or d.arm_angles_deg
        ev = GoalEvaluator(goals, vehicles_of(d, goals), [math.radians(a) for a in angles])
        worst.append(worst_records(goals, ev.records(ev.values(d.controller_blocks(), d.get),
                                                     angles)))
    metrics: dict = {}
    runs: dict = {}
    for s in scenarios:
        per, results = [], []
        for d in designs:
            if progress is not None:
                progress(f"scenario {s!r} with {d.name!r}")
            res = d.simulate(s)
            m = {k: float(res.metrics[k]) for k in SCENARIO_METRICS if k in res.metrics}
            m["diverged"] = bool(res.diverged)
            per.append(m)
            results.append(res)
        metrics[s], runs[s] = per, results
    camps = tuple(campaign_summary(c, designs) for c in campaigns)
    return Comparison(designs, goals, diffs, tuple(worst), metrics, runs, camps)
