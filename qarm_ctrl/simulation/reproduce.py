"""The paper's Table 5 and its claims, side by side with what this model gives.

:func:`reproduce_table5` runs both scenarios with the controllers the paper
compares (``"hover-arm"``: baseline vs observer; ``"force-track"``: baseline vs
feed-forward, and observer + feed-forward, the paper's "integrated approach")
and returns, for every entry of Table 5, the paper's value and this model's,
and for every claim of the paper's text whether it holds here, with a one-line
reason when it does not, pointing at the analysis that explains it.

Nothing is tuned to match the paper: the model, the parameters (Table 2 and
the documented assumptions) and the gains (Tables 3, 4) are used as they are.
"""

from __future__ import annotations

import json
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qarm_ctrl.controller.loops import closed_loop
from qarm_ctrl.params import QuadArmParams, gains_preset
from qarm_ctrl.simulation.engine import simulate
from qarm_ctrl.simulation.result import SimulationResult
from qarm_ctrl.simulation.scenarios import load_scenario

__all__ = ["Table5Row", "Claim", "Table5Reproduction", "reproduce_table5", "simulate_batch",
           "PAPER_TABLE5"]

#: The paper's Table 5, as printed ("High, unstable" / "Stable, moderate" are words).
PAPER_TABLE5 = (
    ("hover-arm", "RMS x-error (m)", "rms_x_error", 1.2, 0.3),
    ("hover-arm", "Max pitch deviation (deg)", "max_abs_pitch_deg", 8.5, 2.1),
    ("force-track", "RMS y-error (m)", "rms_y_error", 0.5, 0.05),
    ("force-track", "Control effort (norm of tau)", "rms_torque", "High, unstable",
     "Stable, moderate"),
)
PROPOSED = {"hover-arm": "dob", "force-track": "dob+feedforward"}


def simulate_batch(jobs: list[dict[str, Any]], *, workers: int = 2) -> list[SimulationResult]:
    """Run several :func:`simulate` calls on ``workers`` threads.

    The compiled integrator releases the GIL (``nogil``), so threads run the
    simulations on separate cores.  ``jobs`` are keyword-argument dicts for
    :func:`simulate` (each needs ``scenario``).
    """
    if workers < 1:
        raise ValueError(f"workers = {workers!r}: must be >= 1")
    if workers == 1 or len(jobs) == 1:
        return [simulate(**job) for job in jobs]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(lambda job: simulate(**job), jobs))


@dataclass(frozen=True)
class Table5Row:
    """One entry of Table 5: the paper's value and this model's, per controller."""

    scenario: str
    metric: str
    key: str
    paper_baseline: Any
    paper_proposed: Any
    model_baseline: float
    model_proposed: float
    proposed: str
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Claim:
    """A claim of the paper's text and whether it holds in this model."""

    text: str
    holds: bool
    measured: str
    reason: str = ""


@dataclass(frozen=True)
class Table5Reproduction:
    """Table 5 side by side, the claims, and the simulation results behind them."""

    rows: tuple[Table5Row, ...]
    claims: tuple[Claim, ...]
    results: dict[tuple[str, str], SimulationResult]
    alternatives: tuple[dict, ...] = ()

    def table(self) -> str:
        """Plain-text comparison: every Table 5 entry and every claim."""
        def fmt(v):
            if isinstance(v, str):
                return v
            return f"{v:.4g}"

        lines = ["Table 5 of the reference paper, side by side with this model",
                 "(model: exact coupled dynamics, Table 2 parameters, Tables 3/4 gains; "
                 "nothing tuned)", ""]
        head = (f"{'scenario':<12} {'metric':<30} {'paper base':>14} {'model base':>11}"
                f" {'paper prop.':>17} {'model prop.':>12}  proposed")
        lines += [head, "-" * len(head)]
        for r in self.rows:
            lines.append(f"{r.scenario:<12} {r.metric:<30} {fmt(r.paper_baseline):>14} "
                         f"{fmt(r.model_baseline):>11} {fmt(r.paper_proposed):>17} "
                         f"{fmt(r.model_proposed):>12}  {r.proposed}")
            for k, v in r.extra.items():
                lines.append(f"{'':<12}   {k}: {v}")
        if self.alternatives:
            lines += ["", "How the choices the paper leaves open move the hover-arm numbers "
                      "(RMS x error, m; max pitch, deg; max roll, deg):"]
            for a in self.alternatives:
                lines.append(f"  {a['choice']:<48} baseline {a['baseline']:<26} "
                             f"observer {a['dob']}")
        lines += ["", "Claims of the paper's text:"]
        for c in self.claims:
            mark = "holds   " if c.holds else "DOES NOT"
            lines.append(f"  [{mark}] {c.text}")
            lines.append(f"             measured: {c.measured}")
            if c.reason:
                lines.append(f"             why: {c.reason}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: rows, claims and each run's metrics."""
        return {
            "rows": [r.__dict__ for r in self.rows],
            "claims": [c.__dict__ for c in self.claims],
            "runs": {f"{s}/{c}": {"metrics": r.metrics, "message": r.message}
                     for (s, c), r in self.results.items()},
            "alternatives": list(self.alternatives),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, default=_json_default)


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def _window_rms(r: SimulationResult, key: str, t0: float, t1: float) -> float:
    mask = (r.t >= t0) & (r.t <= t1)
    e = r[key][mask] - r[f"{key}_ref"][mask]
    return float(np.sqrt(np.mean(e * e))) if mask.any() else math.nan


def _max_real_pole(gains: str, controller: str, params: QuadArmParams) -> float:
    return float(closed_loop(params, gains_preset(gains), controller=controller).poles().real.max())


def reproduce_table5(params: QuadArmParams | None = None, *, workers: int = 2,
                     alternatives: bool = True, **options) -> Table5Reproduction:
    """Run the paper's scenarios and compare with Table 5 and the text's claims.

    Parameters
    ----------
    params : QuadArmParams, optional
    workers : int
        Threads for the runs (the compiled engine releases the GIL).
    alternatives : bool
        Also rerun the hover scenario under the choices the paper leaves open
        (arm pose at t = 0, mass in T_d, derivative placement) to show how far
        they move the numbers.
    **options
        Passed to :func:`simulate` (e.g. ``engine``, ``rtol``, ``config``).
    """
    params = params or QuadArmParams()
    runs = [("hover-arm", "baseline"), ("hover-arm", "dob"), ("force-track", "baseline"),
            ("force-track", "feedforward"), ("force-track", "dob+feedforward")]
    jobs = [dict(scenario=s, controller=c, params=params, **options) for s, c in runs]
    results = dict(zip(runs, simulate_batch(jobs, workers=workers), strict=True))

    rows = []
    for scenario, metric, key, paper_b, paper_p in PAPER_TABLE5:
        base = results[(scenario, "baseline")]
        prop = results[(scenario, PROPOSED[scenario])]
        extra = {}
        if key == "rms_torque":
            extra = {
                "model baseline": f"RMS |tau| {base.metrics['rms_torque']:.3g} N m, peak "
                                  f"{base.metrics['peak_torque']:.3g} N m, "
                                  + ("diverged" if base.diverged else "stable to the end"),
                "model proposed": f"RMS |tau| {prop.metrics['rms_torque']:.3g} N m, peak "
                                  f"{prop.metrics['peak_torque']:.3g} N m, "
                                  + ("diverged" if prop.diverged else "stable to the end"),
            }
        if scenario == "force-track":
            ff = results[(scenario, "feedforward")]
            extra[f"model feed-forward only: {key}"] = f"{ff.metrics[key]:.4g}"
        rows.append(Table5Row(scenario, metric, key, paper_b, paper_p, base.metrics[key],
                              prop.metrics[key], PROPOSED[scenario], extra))

    claims = _claims(results, params)
    alternatives = _alternatives(params, workers, options) if alternatives else ()
    return Table5Reproduction(tuple(rows), tuple(claims), results, alternatives)


#: Choices the paper leaves open (docs/assumptions.md §9, §10, §14), varied one at a time.
ALTERNATIVES = (
    ("as chosen (arm hanging at t=0, total mass, D on error)", {}, {}),
    ("q1(0) = 0: arm starts pointing forward (docs/assumptions.md §9)", {"arm.q1": 0.0}, {}),
    ("T_d with the quadrotor mass m_q (docs/assumptions.md §10)", {},
     {"command_mass": "quadrotor"}),
    ("attitude derivative on the measurement (docs/assumptions.md §14)", {},
     {"derivative": "measurement"}),
)


def _alternatives(params, workers, options) -> tuple[dict, ...]:
    from qarm_ctrl.controller.blocks import ControllerConfig

    jobs, labels = [], []
    for label, overrides, config in ALTERNATIVES:
        sc = load_scenario("hover-arm").with_overrides(overrides)
        for controller in ("baseline", "dob"):
            cfg = ControllerConfig(design_q1=sc.q1, **config)
            jobs.append(dict(scenario=sc, controller=controller, params=params, config=cfg,
                             **{k: v for k, v in options.items() if k != "config"}))
            labels.append((label, controller))
    out: dict[str, dict] = {}
    for (label, controller), r in zip(labels, simulate_batch(jobs, workers=workers),
                                      strict=True):
        text = (f"{r.metrics['rms_x_error']:.3g} m, {r.metrics['max_abs_pitch_deg']:.3g} deg"
                f" (roll {r.metrics['max_abs_roll_deg']:.3g} deg)")
        if r.meta.get("status"):
            text = ("diverged" if r.diverged else "stopped (chattering)") + \
                f" at {r.t[-1]:.0f} s; before: {text}"
        out.setdefault(label, {"choice": label})[controller] = text
    return tuple(out.values())


def _claims(results, params) -> list[Claim]:
    hb, hd = results[("hover-arm", "baseline")], results[("hover-arm", "dob")]
    fb = results[("force-track", "baseline")]
    ff = results[("force-track", "feedforward")]
    fdf = results[("force-track", "dob+feedforward")]
    claims = []

    T = load_scenario("hover-arm").duration
    early, late = _window_rms(hb, "x", 0, 0.25 * T), _window_rms(hb, "x", 0.75 * T, T)
    drift = late > early and hb.metrics["max_abs_x_error"] > hd.metrics["max_abs_x_error"]
    claims.append(Claim(
        "Baseline: significant drift in x; the position error grows over time.",
        drift,
        f"baseline RMS x error {early:.3g} m in the first quarter, {late:.3g} m in the last; "
        f"max |x error| {hb.metrics['max_abs_x_error']:.3g} m (observer: "
        f"{hd.metrics['max_abs_x_error']:.3g} m)",
        "" if drift else "the error does not grow: the reaction torque oscillates with the "
        "arm's rotation and the attitude integrator bounds it (docs/simulation.md).",
    ))
    reduction = 1 - hd.metrics["rms_x_error"] / hb.metrics["rms_x_error"]
    claims.append(Claim(
        "The observer reduces the RMS x error by over 70 %.",
        reduction > 0.70,
        f"{100 * reduction:.1f} % ({hb.metrics['rms_x_error']:.3g} m -> "
        f"{hd.metrics['rms_x_error']:.3g} m)",
        "" if reduction > 0.70 else "see the observer's disturbance rejection, tau_dis -> x "
        "(analysis.disturbance_responses, docs/analysis.md).",
    ))
    claims.append(Claim(
        "With the observer the x overshoot stays below 0.5 m.",
        hd.metrics["max_abs_x_error"] < 0.5,
        f"max |x error| with the observer {hd.metrics['max_abs_x_error']:.3g} m",
        "" if hd.metrics["max_abs_x_error"] < 0.5 else "see docs/simulation.md.",
    ))
    claims.append(Claim(
        "The observer minimises the pitch fluctuations.",
        hd.metrics["max_abs_pitch_deg"] < hb.metrics["max_abs_pitch_deg"],
        f"max |pitch| {hb.metrics['max_abs_pitch_deg']:.3g} deg baseline, "
        f"{hd.metrics['max_abs_pitch_deg']:.3g} deg observer",
    ))
    pole = _max_real_pole("paper-force", "baseline", params)
    if fb.diverged:
        force_at = float(np.interp(fb.diverged_at, fb.t, fb["fe_y"]))
        diverged_claim = abs(force_at - 0.19) < 0.02
        measured = f"baseline diverged at t = {fb.diverged_at:.1f} s, F_y = {force_at:.3f} N"
        reason = "" if diverged_claim else "diverges, but at another force level."
    else:
        diverged_claim = False
        lever = float(np.max(np.abs(fb["fe_y"]))) * (params.L_1 + params.L_2)
        measured = (f"baseline stays stable to t = {fb.t[-1]:.0f} s; max |y error| "
                    f"{fb.metrics['max_abs_y_error']:.3g} m; F_y reaches "
                    f"{np.max(fb['fe_y']):.3g} N")
        reason = (f"the closed loop with Table 4 gains is stable at hover (rightmost linear "
                  f"pole {pole:.4f} rad/s) and the force's moment, < {lever:.3g} N m, is far "
                  "inside the rotors' authority: a stable loop does not diverge under a "
                  "slowly ramping, bounded force (qarm-ctrl margins; docs/analysis.md).")
    claims.append(Claim(
        "Without feed-forward the vehicle oscillates and diverges as F_y nears 0.19 N.",
        diverged_claim, measured, reason))
    worst = max(ff.metrics["max_abs_y_error"], ff.metrics["max_abs_x_error"])
    worst_both = max(fdf.metrics["max_abs_y_error"], fdf.metrics["max_abs_x_error"])
    within = worst < 0.1 and worst_both < 0.1
    claims.append(Claim(
        "With feed-forward the position error stays within 0.1 m throughout.",
        within,
        f"max position error {worst:.3g} m (feed-forward), {worst_both:.3g} m "
        "(observer + feed-forward)",
        "" if within else "see docs/simulation.md.",
    ))
    better = fdf.metrics["rms_y_error"] < fb.metrics["rms_y_error"]
    claims.append(Claim(
        "Feed-forward improves tracking under the force (Table 5: RMS y 0.5 -> 0.05 m).",
        better and fdf.metrics["rms_y_error"] < 0.5 * fb.metrics["rms_y_error"],
        f"RMS y error {fb.metrics['rms_y_error']:.3g} m baseline, "
        f"{ff.metrics['rms_y_error']:.3g} m feed-forward, "
        f"{fdf.metrics['rms_y_error']:.3g} m observer + feed-forward",
        "" if better and fdf.metrics["rms_y_error"] < 0.5 * fb.metrics["rms_y_error"] else
        "the y error is the ramp-tracking transient, not the force; cancelling the force's "
        "moment even removes the thrust tilt that opposes it (fe_y -> y, "
        "analysis.disturbance_responses; docs/analysis.md).",
    ))
    return claims
