"""Worst-case search: the worst value of one metric over a campaign's bounds.

:func:`worst_case_search` runs :func:`scipy.optimize.differential_evolution` over the
draws of the campaign's uncertain quantities (each bounded: ``[low, high]``, a normal's
mean ± 3 std, a choice's smallest to largest value, snapped to the nearest choice), each
evaluation one :func:`~qarm_ctrl.campaign.run.evaluate_sample`.  The population of each
generation is evaluated through an executor's ``map`` (``workers=``, with
``updating="deferred"``), so a process pool or a Dask cluster spreads it; the search is
seeded, so the same seed gives the same path whatever the executor.

A run that diverged (or did not complete) is worse than any finite value of a metric
searched for its largest value, and the earlier it diverged the worse; a sample the
design rejects (invalid) or whose run failed is never the worst.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qarm_ctrl.campaign.definition import Campaign
from qarm_ctrl.campaign.result import rerun_command
from qarm_ctrl.campaign.run import evaluate_sample

__all__ = ["worst_case_search", "WorstCase"]

_PENALTY = 1e6


@dataclass(frozen=True)
class WorstCase:
    """The worst sample a search found.

    Attributes
    ----------
    metric, direction, controller : str
    value : float
        The metric there (nan if the run diverged before it could be judged).
    diverged : bool
    values : dict
        Key -> value of the worst sample.
    row : dict
        Its full row (:func:`evaluate_sample`).
    command : str
        The line that re-runs it.
    evaluations : int
    message : str
        The optimiser's.
    """

    metric: str
    direction: str
    controller: str
    value: float
    diverged: bool
    values: dict[str, Any]
    row: dict[str, Any] = field(repr=False)
    command: str = ""
    evaluations: int = 0
    message: str = ""

    def summary(self) -> str:
        state = " (diverged)" if self.diverged else ""
        return (f"worst {self.direction} of {self.metric} ({self.controller}) after "
                f"{self.evaluations} runs: {self.value:.6g}{state}\n"
                + "\n".join(f"  {k} = {v!r}" for k, v in self.values.items())
                + f"\n  re-run: {self.command}")


class _Objective:
    """Picklable objective: draws -> (signed) metric, lower is worse-found."""

    def __init__(self, campaign: Campaign, controller: str, metric: str, direction: str):
        self.campaign, self.controller = campaign, controller
        self.metric, self.direction = metric, direction

    def draws(self, x: np.ndarray) -> dict[str, Any]:
        return {q.name: q.distribution.snap(float(v))
                for q, v in zip(self.campaign.uncertain, x, strict=True)}

    def __call__(self, x: np.ndarray) -> float:
        row = evaluate_sample(self.campaign, -1, self.controller,
                              self.campaign.values_of(self.draws(x)))
        return score(row, self.metric, self.direction, self.campaign)


def score(row: dict[str, Any], metric: str, direction: str, campaign: Campaign) -> float:
    """What the search minimises for one row (see the module notes)."""
    if row["status"] != "ok":
        return _PENALTY * 10
    v = row.get(metric)
    nonlinear = metric in campaign.metrics
    if nonlinear and not row["completed"]:
        if direction == "max":
            t_end = float(campaign.simulate.get("duration", campaign.scenario.duration))
            at = row["diverged_at"] if row["diverged_at"] is not None else t_end
            return -_PENALTY - (t_end - at)
        return _PENALTY  # a truncated run's minimum is not a value
    if v is None or not math.isfinite(v):
        return _PENALTY * 10 if v is None or math.isnan(v) else (
            -_PENALTY if (v > 0) == (direction == "max") else _PENALTY)
    return -v if direction == "max" else v


def worst_case_search(campaign: Campaign, metric: str | None = None, *,
                      direction: str | None = None, controller: str | None = None,
                      executor=None, maxiter: int | None = None, popsize: int | None = None,
                      seed: int | None = None, tol: float | None = None) -> WorstCase:
    """Search the campaign's bounds for the worst value of one metric.

    Parameters
    ----------
    campaign : Campaign
    metric : str, optional
        A nonlinear metric or a linear column (``lin_tau_y_delay_margin``); the
        ``[worst]`` table's, else the first requirement's.
    direction : {"max", "min"}, optional
        Search for the largest (an error) or the smallest (a margin) value.
    controller : str, optional
        The first of the campaign's controllers by default.
    executor : concurrent.futures.Executor, optional
        Its ``map`` evaluates each generation (``differential_evolution(workers=...)``);
        in this process by default.
    maxiter, popsize, seed, tol
        As for :func:`scipy.optimize.differential_evolution` (defaults 8, 5, the
        campaign's seed, 0.01).

    Returns
    -------
    WorstCase
    """
    from scipy.optimize import differential_evolution

    w = dict(campaign.worst)
    metric = metric or w.get("metric") or (campaign.requirements[0].metric
                                           if campaign.requirements else campaign.metrics[0])
    direction = direction or w.get("direction", "max")
    if direction not in ("max", "min"):
        raise ValueError(f"direction = {direction!r}: must be 'max' or 'min'")
    controller = controller or w.get("controller") or campaign.controllers[0]
    columns = dict(__import__("qarm_ctrl.campaign.run", fromlist=["columns"])
                   .columns(campaign))
    if metric not in columns or columns[metric] != "float64":
        raise ValueError(f"metric = {metric!r}: not a numeric column of this campaign")
    bounds = [q.distribution.bounds() for q in campaign.uncertain]
    objective = _Objective(campaign, controller, metric, direction)
    workers = executor.map if executor is not None else 1
    res = differential_evolution(
        objective, bounds, maxiter=maxiter or w.get("maxiter", 8),
        popsize=popsize or w.get("popsize", 5), tol=tol or w.get("tol", 0.01),
        rng=np.random.default_rng(campaign.seed if seed is None else seed),
        workers=workers, updating="deferred" if executor is not None else "immediate",
        polish=False, init="sobol")
    draws = objective.draws(res.x)
    values = campaign.values_of(draws)
    row = evaluate_sample(campaign, -1, controller, values)
    keys = {k: row[k] for k in campaign.keys()}
    v = row.get(metric)
    return WorstCase(metric=metric, direction=direction, controller=controller,
                     value=math.nan if v is None else float(v),
                     diverged=bool(row.get("diverged")) or not row.get("completed", True),
                     values=keys, row=row,
                     command=rerun_command(campaign.source, controller, keys),
                     evaluations=int(res.nfev), message=str(res.message))
