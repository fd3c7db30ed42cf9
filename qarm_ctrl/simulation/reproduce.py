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
import threading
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


def simulate_batch(jobs: list[dict[str, Any]], *, workers: int = 2,
                   progress=None) -> list[SimulationResult]:
    """Run several :func:`simulate` calls on ``workers`` threads.

    The compiled integrator releases the GIL (``nogil``), so threads run the
    simulations on separate cores.

    Parameters
    ----------
    jobs : list of dict
        Keyword arguments of :func:`simulate` (each needs ``scenario``).
    workers : int
        Threads.
    progress : callable(done, total), optional
        Called as each run finishes.
    """
    if workers < 1:
        raise ValueError(f"workers = {workers!r}: must be >= 1")
    done, lock = [0], threading.Lock()

    def run(job):
        r = simulate(**job)
        with lock:
            done[0] += 1
            if progress is not None:
                progress(done[0], len(jobs))
        return r

    if workers == 1 or len(jobs) == 1:
        return [run(job) for job in jobs]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(run, jobs))


def stop_note(r: SimulationResult) -> str | None:
    """How a run ended early (``"diverged at t = 33.4 s"``), or None if it completed."""
    status = r.meta.get("status", 0)
    if r.diverged:
        return f"diverged at t = {r.diverged_at:.1f} s"
    if status:
        return f"stopped at t = {r.t[-1]:.1f} s (step budget spent)"
    if not np.all(np.isfinite(r.t)):  # pragma: no cover - the engines stop on NaN
        return "NaN in the histories"
    return None


@dataclass(frozen=True)
class Table5Row:
    """One entry of Table 5: the paper's value and this model's, per controller.

    ``baseline_stop`` / ``proposed_stop`` say how a run that did not complete ended
    (:func:`stop_note`): its cell is a metric over a truncated run and is marked.
    """

    scenario: str
    metric: str
    key: str
    paper_baseline: Any
    paper_proposed: Any
    model_baseline: float
    model_proposed: float
    proposed: str
    extra: dict = field(default_factory=dict)
    baseline_stop: str | None = None
    proposed_stop: str | None = None


#: The verdicts a claim can get.
VERDICTS = ("holds", "does not hold", "not judged")


@dataclass(frozen=True)
class Claim:
    """A claim of the paper's text and its verdict in this model.

    Attributes
    ----------
    text : str
    verdict : {"holds", "does not hold", "not judged"}
        ``"not judged"`` when a run the claim needs diverged or stopped early and the
        divergence does not itself decide the claim.
    measured : str
        The numbers behind the verdict.
    reason : str
        Why it does not hold (or is not judged), from the runs' own numbers.
    """

    text: str
    verdict: str
    measured: str
    reason: str = ""

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"Claim.verdict = {self.verdict!r}: must be one of {VERDICTS}")

    @property
    def holds(self) -> bool:
        """The claim holds (False for both "does not hold" and "not judged")."""
        return self.verdict == "holds"

    def to_dict(self) -> dict[str, Any]:
        return {"text": self.text, "verdict": self.verdict, "holds": self.holds,
                "measured": self.measured, "reason": self.reason}


@dataclass(frozen=True)
class Table5Reproduction:
    """Table 5 side by side, the claims, and the simulation results behind them."""

    rows: tuple[Table5Row, ...]
    claims: tuple[Claim, ...]
    results: dict[tuple[str, str], SimulationResult]
    alternatives: tuple[dict, ...] = ()
    vehicle: str = "Table 2 parameters"
    explanations: tuple[str, ...] = ()

    def table(self) -> str:
        """Plain-text comparison: every Table 5 entry and every claim."""
        def fmt(v):
            if isinstance(v, str):
                return v
            return f"{v:.4g}"

        lines = ["Table 5 of the reference paper, side by side with this model",
                 f"(model: exact coupled dynamics, {self.vehicle}, Tables 3/4 gains; "
                 "nothing tuned)", ""]
        head = (f"{'scenario':<12} {'metric':<30} {'paper base':>14} {'model base':>11}"
                f" {'paper prop.':>17} {'model prop.':>12}  proposed")
        lines += [head, "-" * len(head)]
        notes: dict[str, str] = {}

        def mark(value, stop):
            if stop is None:
                return fmt(value)
            key = notes.setdefault(stop, "*" * (len(notes) + 1))
            return fmt(value) + key

        for r in self.rows:
            lines.append(f"{r.scenario:<12} {r.metric:<30} {fmt(r.paper_baseline):>14} "
                         f"{mark(r.model_baseline, r.baseline_stop):>11} "
                         f"{fmt(r.paper_proposed):>17} "
                         f"{mark(r.model_proposed, r.proposed_stop):>12}  {r.proposed}")
            for k, v in r.extra.items():
                lines.append(f"{'':<12}   {k}: {v}")
        for stop, key in notes.items():
            lines.append(f"{key} over a truncated run: {stop}")
        if self.explanations:
            lines += ["", "What the linear analysis says about the runs that diverged:"]
            lines += [f"  {e}" for e in self.explanations]
        if self.alternatives:
            lines += ["", "How the choices the paper leaves open move the hover-arm numbers "
                      "(RMS x error, m; max pitch, deg; max roll, deg):"]
            for a in self.alternatives:
                lines.append(f"  {a['choice']:<48} baseline {a['baseline']:<26} "
                             f"observer {a['dob']}")
        lines += ["", "Claims of the paper's text:"]
        labels = {"holds": "holds      ", "does not hold": "DOES NOT   ",
                  "not judged": "NOT JUDGED "}
        for c in self.claims:
            lines.append(f"  [{labels[c.verdict]}] {c.text}")
            lines.append(f"             measured: {c.measured}")
            if c.reason:
                lines.append(f"             why: {c.reason}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: rows, claims and each run's metrics."""
        return {
            "vehicle": self.vehicle,
            "rows": [r.__dict__ for r in self.rows],
            "claims": [c.to_dict() for c in self.claims],
            "runs": {f"{s}/{c}": {"metrics": r.metrics, "message": r.message}
                     for (s, c), r in self.results.items()},
            "alternatives": list(self.alternatives),
            "explanations": list(self.explanations),
        }

    def to_json(self) -> str:
        """:meth:`to_dict` as JSON (nan as null, inf as "inf"), with its provenance."""
        from qarm_ctrl.provenance import provenance
        from qarm_ctrl.requirements import json_safe

        return json.dumps(json_safe({"provenance": provenance(), **self.to_dict()}), indent=2)


def _window_rms(r: SimulationResult, key: str, t0: float, t1: float) -> float:
    mask = (r.t >= t0) & (r.t <= t1)
    e = r[key][mask] - r[f"{key}_ref"][mask]
    return float(np.sqrt(np.mean(e * e))) if mask.any() else math.nan


def _effort_reading(cold: SimulationResult, warm: SimulationResult) -> str:
    """How Table 5's effort words are read against the model's numbers (both starts)."""
    c, w = cold.metrics, warm.metrics
    return (
        "the paper's 'High, unstable' / 'Stable, moderate' is read as the torque command "
        "over the whole run; the paper does not say how its controllers start.  A cold "
        "start (every controller state zero, the Simulink default and this reproduction's) "
        "turns the reference's attitude command at t = 0 into a derivative kick through "
        f"the attitude PID's filter (baseline: peak {c['peak_torque']:.3g} N m, rotors "
        f"saturated {c['saturation_time'] * 1e3:.3g} ms); a bumpless start (filters and "
        "observer at rest, integrators at the trim) removes it (peak "
        f"{w['peak_torque']:.3g} N m, {w['saturation_time'] * 1e3:.3g} ms saturated); "
        f"the RMS moves from {c['rms_torque']:.3g} to {w['rms_torque']:.3g} N m.")


def _effort(r: SimulationResult) -> str:
    m = r.metrics
    return (f"RMS |tau| {m['rms_torque']:.3g} N m, peak {m['peak_torque']:.3g} N m, "
            f"rotors saturated {m['saturation_time'] * 1e3:.3g} ms, "
            + ("diverged" if r.diverged else "stable to the end"))


def _max_real_pole(gains: str, controller: str, params: QuadArmParams) -> float:
    return float(closed_loop(params, gains_preset(gains), controller=controller).poles().real.max())


def reproduce_table5(params: QuadArmParams | None = None, *, workers: int = 2,
                     alternatives: bool = True, progress=None, **options) -> Table5Reproduction:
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
    progress : callable(done, total), optional
        Called as each run finishes (7 runs: the five of Table 5 and force-track's
        two from a bumpless start for the effort row; 8 more with ``alternatives``).
    **options
        Passed to :func:`simulate` (e.g. ``engine``, ``rtol``, ``config``).
    """
    params = params or QuadArmParams()
    runs = [("hover-arm", "baseline"), ("hover-arm", "dob"), ("force-track", "baseline"),
            ("force-track", "feedforward"), ("force-track", "dob+feedforward")]
    jobs = [dict(scenario=s, controller=c, params=params, **options) for s, c in runs]
    # Table 5's control-effort row both ways (docs/assumptions.md §23): the runs above
    # start cold, as the paper's Simulink model would; these start bumpless.
    bumpless = [("force-track", "baseline"), ("force-track", PROPOSED["force-track"])]
    warm = {**options, "overrides": {**options.get("overrides", {}), "start": "bumpless"}}
    jobs += [dict(scenario=s, controller=c, params=params, **warm) for s, c in bumpless]
    n_runs = len(jobs) + (2 * len(ALTERNATIVES) if alternatives else 0)

    def step(done, _total, offset=0):
        if progress is not None:
            progress(offset + done, n_runs)

    batch = simulate_batch(jobs, workers=workers, progress=step)
    results = dict(zip(runs, batch[:len(runs)], strict=True))
    started_bumpless = dict(zip(bumpless, batch[len(runs):], strict=True))

    rows = []
    for scenario, metric, key, paper_b, paper_p in PAPER_TABLE5:
        base = results[(scenario, "baseline")]
        prop = results[(scenario, PROPOSED[scenario])]
        extra = {}
        if key == "rms_torque":
            extra = {}
            for start, runs_of in (("cold start", results), ("bumpless start",
                                                             {**results, **started_bumpless})):
                for who, c in (("baseline", "baseline"), ("proposed", PROPOSED[scenario])):
                    r = runs_of[(scenario, c)]
                    extra[f"model {who}, {start}"] = _effort(r)
            extra["reading"] = _effort_reading(base, started_bumpless[(scenario, "baseline")])
        if scenario == "force-track":
            ff = results[(scenario, "feedforward")]
            extra[f"model feed-forward only: {key}"] = f"{ff.metrics[key]:.4g}"
        rows.append(Table5Row(scenario, metric, key, paper_b, paper_p, base.metrics[key],
                              prop.metrics[key], PROPOSED[scenario], extra,
                              stop_note(base), stop_note(prop)))

    paper = params == QuadArmParams() and "config" not in options
    claims = _claims(results, params, paper=paper)
    alternatives = (_alternatives(params, workers, options,
                                  lambda d, t: step(d, t, len(runs))) if alternatives else ())
    return Table5Reproduction(tuple(rows), tuple(claims), results, alternatives,
                              _vehicle(params), _divergence_explanations(results, params))


def _unstable_arm_ranges(params: QuadArmParams, gains: str, controller: str,
                         step_deg: float = 5.0) -> list[tuple[float, float]]:
    """Arm-angle intervals [deg] (on a ``step_deg`` grid over the whole circle) where the
    linear closed loop at hover is unstable."""
    grid = np.arange(-180.0, 180.0, step_deg)
    bad = [float(closed_loop(params, gains_preset(gains), controller=controller,
                             q1=math.radians(q)).poles().real.max()) > 0 for q in grid]
    ranges, start = [], None
    for q, b in zip(list(grid) + [None], bad + [False], strict=True):
        if b and start is None:
            start = q
        if not b and start is not None:
            ranges.append((start, q - step_deg))
            start = None
    return ranges


def _divergence_explanations(results, params: QuadArmParams) -> tuple[str, ...]:
    """For each run that diverged: the arm angle it reached, and whether the linear closed
    loop at hover is unstable there (the arm's whole circle, every 5 degrees)."""
    out = []
    for (scenario, controller), r in results.items():
        if not r.diverged:
            continue
        gains = load_scenario(scenario).gains
        q = float(np.interp(r.diverged_at, r.t, r["q1"]))
        q_deg = math.degrees(math.remainder(q, 2 * math.pi))
        pole = float(closed_loop(params, gains_preset(gains), controller=controller,
                                 q1=q).poles().real.max())
        ranges = _unstable_arm_ranges(params, gains, controller)
        where = (", ".join(f"{a:g}..{b:g} deg" for a, b in ranges) if ranges
                 else "no arm angle")
        out.append(f"{scenario} / {controller}: diverged at t = {r.diverged_at:.1f} s with "
                   f"the arm at q1 = {q_deg:.0f} deg; the linear closed loop there has its "
                   f"rightmost pole at {pole:+.3g} rad/s ({'unstable' if pole > 0 else 'stable'}"
                   f"); unstable for {where} (qarm-ctrl design check).")
    return tuple(out)


def _vehicle(params: QuadArmParams) -> str:
    """``"Table 2 parameters"``, or the values that differ from Table 2."""
    base = QuadArmParams()
    changed = [f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
               for k, v in params.to_dict().items() if v != getattr(base, k)]
    if not changed:
        return "Table 2 parameters"
    return "vehicle NOT the paper's: " + ", ".join(changed) + " (else Table 2)"


def _verdict(holds: bool) -> str:
    return "holds" if holds else "does not hold"


def _not_judged(text: str, *runs: tuple[str, SimulationResult]) -> Claim | None:
    """The claim "not judged", naming the runs that did not complete; None if all did."""
    stops = [f"{name} {stop_note(r)}" for name, r in runs if stop_note(r) is not None]
    if not stops:
        return None
    return Claim(text, "not judged", "; ".join(stops),
                 "a run it compares did not complete, so its metrics cover a different, "
                 "shorter run")


#: Choices the paper leaves open (docs/assumptions.md §9, §10, §14), varied one at a time.
ALTERNATIVES = (
    ("as chosen (arm hanging at t=0, total mass, D on error)", {}, {}),
    ("q1(0) = 0: arm starts pointing forward (docs/assumptions.md §9)", {"arm.q1": 0.0}, {}),
    ("T_d with the quadrotor mass m_q (docs/assumptions.md §10)", {},
     {"command_mass": "quadrotor"}),
    ("attitude derivative on the measurement (docs/assumptions.md §14)", {},
     {"derivative": "measurement"}),
)


def _alternatives(params, workers, options, progress=None) -> tuple[dict, ...]:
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
    for (label, controller), r in zip(labels, simulate_batch(jobs, workers=workers,
                                                             progress=progress), strict=True):
        text = (f"{r.metrics['rms_x_error']:.3g} m, {r.metrics['max_abs_pitch_deg']:.3g} deg"
                f" (roll {r.metrics['max_abs_roll_deg']:.3g} deg)")
        if r.meta.get("status"):
            text = ("diverged" if r.diverged else "stopped (chattering)") + \
                f" at {r.t[-1]:.0f} s; before: {text}"
        out.setdefault(label, {"choice": label})[controller] = text
    return tuple(out.values())


def _claims(results, params, *, paper: bool) -> list[Claim]:
    """Each claim of the paper's text, judged on the runs.

    A claim whose runs did not all complete is "not judged", unless the divergence
    decides it: a baseline that diverges does show a growing error, and a run that
    diverges does not keep its error bounded.  The explanations of a claim that does not
    hold cite this model's analysis of the paper's vehicle only when the vehicle is the
    paper's (``paper``); otherwise the measured numbers speak for themselves.
    """
    hb, hd = results[("hover-arm", "baseline")], results[("hover-arm", "dob")]
    fb = results[("force-track", "baseline")]
    ff = results[("force-track", "feedforward")]
    fdf = results[("force-track", "dob+feedforward")]
    claims = []

    def why(text: str) -> str:
        return text if paper else ""

    # 1. Baseline drift.  A diverging baseline decides it; a diverging observer run
    #    leaves nothing to compare with.
    text = "Baseline: significant drift in x; the position error grows over time."
    T = load_scenario("hover-arm").duration
    if hb.diverged and stop_note(hd) is None:
        claims.append(Claim(text, "holds", f"baseline {stop_note(hb)}; the observer run "
                            f"completed (max |x error| {hd.metrics['max_abs_x_error']:.3g} m)"))
    else:
        early, late = _window_rms(hb, "x", 0, 0.25 * T), _window_rms(hb, "x", 0.75 * T, T)
        drift = late > early and hb.metrics["max_abs_x_error"] > hd.metrics["max_abs_x_error"]
        claims.append(_not_judged(text, ("baseline", hb), ("observer", hd)) or Claim(
            text, _verdict(drift),
            f"baseline RMS x error {early:.3g} m in the first quarter, {late:.3g} m in the "
            f"last; max |x error| {hb.metrics['max_abs_x_error']:.3g} m (observer: "
            f"{hd.metrics['max_abs_x_error']:.3g} m)",
            "" if drift else why("the error does not grow: the reaction torque oscillates "
                                 "with the arm's rotation and the attitude integrator bounds "
                                 "it (docs/simulation.md)."),
        ))

    # 2. RMS reduction by the observer.
    text = "The observer reduces the RMS x error by over 70 %."
    reduction = 1 - hd.metrics["rms_x_error"] / hb.metrics["rms_x_error"]
    claims.append(_not_judged(text, ("baseline", hb), ("observer", hd)) or Claim(
        text, _verdict(reduction > 0.70),
        f"{100 * reduction:.1f} % ({hb.metrics['rms_x_error']:.3g} m -> "
        f"{hd.metrics['rms_x_error']:.3g} m)",
        "" if reduction > 0.70 else why("see the observer's disturbance rejection, "
                                        "tau_dis -> x (analysis.disturbance_responses, "
                                        "docs/analysis.md)."),
    ))

    # 3. Overshoot bound with the observer: a diverging run does not stay bounded.
    text = "With the observer the x overshoot stays below 0.5 m."
    if stop_note(hd) is not None:
        claims.append(Claim(text, "does not hold", f"observer run {stop_note(hd)}",
                            "the run diverged: its error is not bounded"))
    else:
        ok = hd.metrics["max_abs_x_error"] < 0.5
        claims.append(Claim(text, _verdict(ok), f"max |x error| with the observer "
                            f"{hd.metrics['max_abs_x_error']:.3g} m",
                            "" if ok else why("see docs/simulation.md.")))

    # 4. Pitch fluctuations.
    text = "The observer minimises the pitch fluctuations."
    ok = hd.metrics["max_abs_pitch_deg"] < hb.metrics["max_abs_pitch_deg"]
    claims.append(_not_judged(text, ("baseline", hb), ("observer", hd)) or Claim(
        text, _verdict(ok),
        f"max |pitch| {hb.metrics['max_abs_pitch_deg']:.3g} deg baseline, "
        f"{hd.metrics['max_abs_pitch_deg']:.3g} deg observer"))

    # 5. Divergence of the baseline under the force: decided by the run itself.
    text = "Without feed-forward the vehicle oscillates and diverges as F_y nears 0.19 N."
    pole = _max_real_pole("paper-force", "baseline", params)
    if fb.diverged:
        force_at = float(np.interp(fb.diverged_at, fb.t, fb["fe_y"]))
        ok = abs(force_at - 0.19) < 0.02
        claims.append(Claim(text, _verdict(ok), f"baseline diverged at t = "
                            f"{fb.diverged_at:.1f} s, F_y = {force_at:.3f} N",
                            "" if ok else "diverges, but at another force level."))
    elif stop_note(fb) is not None:
        claims.append(Claim(text, "not judged", f"baseline {stop_note(fb)}",
                            "the run stopped before the force ramp ended"))
    else:
        lever = float(np.max(np.abs(fb["fe_y"]))) * (params.L_1 + params.L_2)
        stable = pole < 0
        claims.append(Claim(
            text, "does not hold",
            f"baseline stays stable to t = {fb.t[-1]:.0f} s; max |y error| "
            f"{fb.metrics['max_abs_y_error']:.3g} m; F_y reaches {np.max(fb['fe_y']):.3g} N",
            (f"the closed loop with Table 4 gains is {'stable' if stable else 'UNSTABLE'} at "
             f"hover (rightmost linear pole {pole:.4f} rad/s) and the force's moment, "
             f"< {lever:.3g} N m, is far inside the rotors' authority"
             + (": a stable loop does not diverge under a slowly ramping, bounded force "
                "(qarm-ctrl margins; docs/analysis.md)." if stable else ".")),
        ))

    # 6. Position bound with feed-forward: a diverging run does not stay within it.
    text = "With feed-forward the position error stays within 0.1 m throughout."
    stopped = [f"{n} {stop_note(r)}" for n, r in (("feed-forward", ff),
                                                   ("observer + feed-forward", fdf))
               if stop_note(r) is not None]
    if stopped:
        claims.append(Claim(text, "does not hold", "; ".join(stopped),
                            "a run diverged: its error is not bounded"))
    else:
        worst = max(ff.metrics["max_abs_y_error"], ff.metrics["max_abs_x_error"])
        worst_both = max(fdf.metrics["max_abs_y_error"], fdf.metrics["max_abs_x_error"])
        within = worst < 0.1 and worst_both < 0.1
        claims.append(Claim(text, _verdict(within),
                            f"max position error {worst:.3g} m (feed-forward), "
                            f"{worst_both:.3g} m (observer + feed-forward)",
                            "" if within else why("see docs/simulation.md.")))

    # 7. Tracking improvement under the force.
    text = "Feed-forward improves tracking under the force (Table 5: RMS y 0.5 -> 0.05 m)."
    ok = (fdf.metrics["rms_y_error"] < fb.metrics["rms_y_error"]
          and fdf.metrics["rms_y_error"] < 0.5 * fb.metrics["rms_y_error"])
    claims.append(_not_judged(text, ("baseline", fb), ("feed-forward", ff),
                              ("observer + feed-forward", fdf)) or Claim(
        text, _verdict(ok),
        f"RMS y error {fb.metrics['rms_y_error']:.3g} m baseline, "
        f"{ff.metrics['rms_y_error']:.3g} m feed-forward, "
        f"{fdf.metrics['rms_y_error']:.3g} m observer + feed-forward",
        "" if ok else why("the y error is the ramp-tracking transient, not the force; "
                          "cancelling the force's moment even removes the thrust tilt that "
                          "opposes it (fe_y -> y, analysis.disturbance_responses; "
                          "docs/analysis.md)."),
    ))
    return claims
