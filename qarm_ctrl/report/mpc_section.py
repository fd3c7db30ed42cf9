"""The MPC against the paper's PID and PID + DOB, as report blocks (issue 16, item 4).

:func:`mpc_comparison` flies one design's vehicle with four controllers -- PID, PID + DOB
(the paper's, with the scenario's Table 3 or Table 4 gains), the design's MPC without a
disturbance model ("MPC") and with the augmented one ("offset-free MPC") -- on the same
scenarios, and collects Table 5's metrics, the MPC's constraint activity, the margins of
each linear law over arm angles (for the MPCs: the unconstrained law, the one the QP is
when no limit binds), campaign yields read from campaign folders, and the cost per step.
:func:`mpc_blocks` turns that into the report's blocks, with the verdicts on the
paper's claim ("MPC ... potentially yielding better accuracy", Conclusion) computed from
the numbers.  The design report's ``mpc`` section (``report/build.py``) and
:func:`mpc_document` use them; docs/mpc.md, section 11.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["MPCComparison", "mpc_comparison", "realistic_runs", "mpc_blocks",
           "mpc_document", "LABELS", "METRICS"]

#: The rows of every table, in order: the paper's two controllers and the two MPCs.
LABELS = ("PID", "PID + DOB", "MPC", "offset-free MPC")
#: Table 5's metrics shown (docs/simulation.md).
METRICS = ("rms_x_error", "rms_y_error", "rms_z_error", "max_abs_pitch_deg",
           "max_abs_roll_deg", "rms_torque", "peak_rotor_speed", "saturation_time")
_MPC_DIST = {"MPC": "none", "offset-free MPC": "augmented"}
_MARGIN_POINTS = ("T", "tau_x", "tau_y", "tau_z")


def _pid_variants(scenario) -> tuple[str, str]:
    """(PID, PID + DOB) for a scenario: with the force feed-forward where the scenario
    pushes the end effector (the paper's force design), else without."""
    force = scenario.gains == "paper-force"
    return ("feedforward", "dob+feedforward") if force else ("baseline", "dob")


@dataclass
class MPCComparison:
    """What :func:`mpc_comparison` computed (every number of the section).

    Attributes
    ----------
    design : str
        The design's name.
    runs : dict
        ``{scenario: {label: {"controller", "metrics", "diverged", "wall_s", "mpc"}}}``;
        ``"mpc"``: the counters and per-step times [s] (None for the PIDs).
    margins : dict
        ``{label: {point: {"stable", "pm_deg", "dm_s", "gm_up_db", "gm_down_db",
        "disk_alpha", "q1_deg"}}}``: the worst over :attr:`arm_angles_deg`.
    campaigns : list of dict
        ``{"name", "path", "samples", "yields": [{"controller", "requirement",
        "passed", "n", "low", "high"}]}``.
    arm_angles_deg : tuple of float
    durations : dict
        ``{scenario: seconds flown}``.
    notes : list of str
    realistic : list of dict
        :func:`realistic_runs`' rows (empty unless asked for).
    """

    design: str
    runs: dict
    margins: dict
    campaigns: list
    arm_angles_deg: tuple
    durations: dict
    notes: list = field(default_factory=list)
    realistic: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """JSON-able (NaN as None)."""
        from qarm_ctrl.requirements import json_safe

        def clean(v):
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            if isinstance(v, list | tuple):
                return [clean(x) for x in v]
            return json_safe(v) if isinstance(v, float) else v

        return clean({"design": self.design, "runs": self.runs, "margins": self.margins,
                      "campaigns": self.campaigns, "arm_angles_deg": self.arm_angles_deg,
                      "durations": self.durations, "notes": self.notes,
                      "realistic": self.realistic})


def _times(values) -> dict:
    a = np.asarray(values, dtype=float)
    if not a.size:
        return {"median": math.nan, "p99": math.nan, "worst": math.nan}
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "worst": float(a.max())}


def _worst_margins(survey) -> dict:
    out = {}
    for p in _MARGIN_POINTS:
        rows = [r for r in survey.rows if r.point == p]
        if not rows:
            continue
        bind = min(rows, key=lambda r: (r.stable, r.pm_deg))
        out[p] = {"stable": all(r.stable for r in rows),
                  "pm_deg": min(r.pm_deg for r in rows),
                  "dm_s": min(r.dm_s for r in rows),
                  "gm_up_db": min(r.gm_increase_db for r in rows),
                  "gm_down_db": max(r.gm_reduction_db for r in rows),
                  "disk_alpha": min(r.disk_alpha for r in rows),
                  "q1_deg": math.degrees(bind.q1)}
    return out


def realistic_runs(designs, scenario="realistic-hover", *,
                   duration: float | None = None) -> list[dict]:
    """Each design flown with its own controller, vehicle, sensors and estimators.

    The realistic-vehicle rows of the section (docs/mpc.md, section 13): e.g.
    ``designs/realistic-hover.toml`` (PID + DOB, 500/100 Hz, on the estimates) next to
    ``designs/mpc-realistic-hover.toml`` (the MPC on the same estimates).

    Parameters
    ----------
    designs : sequence of Design or path
        Design objects or design files.
    scenario : str or Scenario
    duration : float, optional
        Seconds flown (the scenario's own by default).

    Returns
    -------
    list of dict
        ``{"design", "controller", "reads", "tau_m", "metrics", "diverged", "wall_s",
        "mpc"}`` per design; ``"wall_s"`` the wall-clock seconds of the whole
        ``Design.simulate`` call (``time.perf_counter``: on a shared machine it grows with
        the load, it is not the run's CPU time); ``"mpc"`` the counters (None for a PID
        design).
    """
    from qarm_ctrl.design import Design

    out = []
    for spec in designs:
        d = spec if isinstance(spec, Design) else Design.from_toml(Path(spec))
        opts = {} if duration is None else {"duration": float(duration)}
        t0 = time.perf_counter()
        r = d.simulate(scenario, **opts)
        wall = time.perf_counter() - t0
        ctl = d.controller if d.controller != "mpc" else (
            f"mpc ({d.mpc.scope}, {d.mpc.disturbance})")
        reads = "estimates" if d.digital.uses_estimators else "true state"
        mpc = r.meta.get("mpc")
        out.append({"design": d.name, "controller": ctl, "reads": reads,
                    "tau_m": float(d.params.tau_m), "metrics": dict(r.metrics),
                    "diverged": bool(r.diverged), "wall_s": wall,
                    "mpc": None if mpc is None else {k: mpc[k] for k in (
                        "steps", "qp_solves", "soft", "fallback")}})
    return out


def mpc_comparison(design, *, scenarios=("hover-arm", "force-track"),
                   duration: float | None = None, arm_angles_deg=(-90.0, 0.0, 90.0),
                   campaigns=(), realistic=(), realistic_scenario="realistic-hover"
                   ) -> MPCComparison:
    """PID, PID + DOB, MPC and offset-free MPC on one design's vehicle.

    Parameters
    ----------
    design : Design
        Its vehicle and ``[mpc]`` table (any controller): the MPC rows use its MPC
        settings with ``mpc.disturbance`` ``"none"`` and ``"augmented"``; the PID rows
        the scenario's gains (Table 3, or Table 4 for ``force-track``), the design's
        config, the paper's variant for the scenario (with the feed-forward where the
        scenario pushes the end effector).
    scenarios : sequence of str or Scenario
    duration : float, optional
        Seconds flown per scenario (the scenario's own by default).
    arm_angles_deg : sequence of float
        Where the margins are taken (the worst over them is shown).
    campaigns : sequence of path
        Campaign result folders (``qarm-ctrl campaign``) whose yields to show.
    realistic : sequence of Design or path
        Designs flown with their own controllers on ``realistic_scenario``
        (:func:`realistic_runs`, ``duration`` as above).
    realistic_scenario : str or Scenario

    Returns
    -------
    MPCComparison
    """
    from qarm_ctrl.campaign.result import CampaignResult
    from qarm_ctrl.mpc.simulate import simulate_mpc
    from qarm_ctrl.params import gains_preset
    from qarm_ctrl.simulation.scenarios import load_scenario

    angles = tuple(float(a) for a in arm_angles_deg)
    if not angles or not all(math.isfinite(a) for a in angles):
        raise ValueError(f"arm_angles_deg = {arm_angles_deg!r}: need finite angles [deg]")
    runs: dict[str, dict] = {}
    durations: dict[str, float] = {}
    mpc_designs = {lab: design.replace(controller="mpc", **{"mpc.disturbance": d})
                   for lab, d in _MPC_DIST.items()}
    for spec in scenarios:
        sc = load_scenario(spec)
        if duration is not None:
            sc = sc.replace(duration=float(duration))
        durations[sc.name] = sc.duration
        per: dict[str, Any] = {}
        pid = design.replace(controller="dob", gains=gains_preset(sc.gains))
        for lab, variant in zip(LABELS[:2], _pid_variants(sc), strict=True):
            t0 = time.perf_counter()
            r = pid.simulate(sc, controller=variant)
            per[lab] = {"controller": variant, "metrics": dict(r.metrics),
                        "diverged": bool(r.diverged), "wall_s": time.perf_counter() - t0,
                        "mpc": None}
        for lab, d in mpc_designs.items():
            mpc = d.mpc_controller()
            t0 = time.perf_counter()
            r = simulate_mpc(sc, mpc, design=d)
            wall = time.perf_counter() - t0
            info = {k: v for k, v in mpc.stats.to_dict().items()}
            info["wall"] = _times(mpc.solve_times)
            info["cpu"] = _times(mpc.solve_cpu_times)
            per[lab] = {"controller": f"mpc ({d.mpc.disturbance})",
                        "metrics": dict(r.metrics), "diverged": bool(r.diverged),
                        "wall_s": wall, "mpc": info}
        runs[sc.name] = per
    margins = {}
    pid = design.replace(controller="dob")
    for lab, variant in zip(LABELS[:2], ("baseline", "dob"), strict=True):
        margins[lab] = _worst_margins(pid.replace(controller=variant).survey(
            points=_MARGIN_POINTS, arm_angles_deg=angles))
    for lab, d in mpc_designs.items():
        margins[lab] = _worst_margins(d.survey(arm_angles_deg=angles))
    camp = []
    for path in campaigns:
        res = CampaignResult.load(Path(path))
        camp.append({"name": res.campaign.name, "path": str(path),
                     "samples": res.campaign.samples,
                     "yields": [{"controller": y.controller, "requirement": y.requirement,
                                 "passed": y.passed, "n": y.n, "low": y.low, "high": y.high}
                                for y in res.yields()]})
    real = realistic_runs(realistic, realistic_scenario, duration=duration) if realistic else []
    return MPCComparison(design.name, runs, margins, camp, angles, durations,
                         realistic=real)


# -- the blocks --------------------------------------------------------------------------------

def _f(v, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if isinstance(v, float) and abs(v) < 1e-12:   # below round-off: a symmetric axis
        return "0"
    return format(v, spec)


def tracking_error(metrics: dict) -> float:
    """The verdicts' accuracy measure: the norm of the RMS position errors
    :math:`\\sqrt{e_x^2 + e_y^2 + e_z^2}` [m] (Table 5's RMS x of hover-arm, RMS y of
    force-track, and whatever else a scenario moves).

    Parameters
    ----------
    metrics : dict
        A run's metrics.
    """
    return math.sqrt(sum(metrics.get(k, 0.0) ** 2
                         for k in ("rms_x_error", "rms_y_error", "rms_z_error")))


def _verdicts(comp: MPCComparison) -> list[str]:
    out = []
    for sc, per in comp.runs.items():
        e = {lab: (math.inf if per[lab]["diverged"] else tracking_error(per[lab]["metrics"]))
             for lab in LABELS}
        best_pid = min(("PID", "PID + DOB"), key=lambda k: e[k])
        of, pl = e["offset-free MPC"], e["MPC"]
        qp = sum(per[lab]["mpc"]["qp_solves"] for lab in ("MPC", "offset-free MPC"))
        holds = of < e[best_pid]
        ratio = e[best_pid] / of if of > 0 and math.isfinite(of) else math.inf
        text = (f"**{sc}: the claim {'holds' if holds else 'does not hold'} for the "
                f"offset-free MPC**: RMS position error {_f(of)} m against the {best_pid}'s "
                f"{_f(e[best_pid])} m ("
                + (f"{ratio:.2g} times smaller" if holds else
                   f"{1 / ratio:.2g} times larger" if math.isfinite(ratio) and ratio > 0
                   else "diverged")
                + "). ")
        text += (f"The plain MPC (no disturbance model) "
                 f"{'beats' if pl < e[best_pid] else 'does not beat'} it ({_f(pl)} m). ")
        if qp == 0:
            text += ("No limit came near binding (0 QP solves: both MPCs flew as their "
                     "unconstrained LTI laws), so this scenario does not test the "
                     "constraint handling, only the control law and the estimator.")
        else:
            soft = sum(per[lab]["mpc"]["soft"] for lab in ("MPC", "offset-free MPC"))
            text += (f"The limits were active: {qp} QP solves, {soft} steps with the tilt "
                     "slack used, in the two MPC runs.")
        out.append(text)
    for c in comp.campaigns:
        ys = {y["controller"]: y for y in c["yields"] if y["requirement"] == "all"}
        if "mpc" in ys and "dob" in ys:
            m, d = ys["mpc"], ys["dob"]
            sep = m["low"] > d["high"] or d["low"] > m["high"]
            better = "higher" if m["passed"] / max(m["n"], 1) > d["passed"] / max(d["n"], 1) \
                else "not higher"
            out.append(f"**Campaign `{c['name']}`**: the MPC's yield {m['passed']}/{m['n']} "
                       f"is {better} than PID + DOB's {d['passed']}/{d['n']}; the 95 % "
                       f"intervals {'do not overlap' if sep else 'overlap'}"
                       + (" (a real difference)." if sep else
                          " (not resolved at this sample size)."))
    return out


def mpc_blocks(comp: MPCComparison) -> list:
    """The report blocks of a comparison: verdicts, Table 5's metrics, constraint
    activity, margins, campaign yields, cost per step.

    Parameters
    ----------
    comp : MPCComparison
    """
    from qarm_ctrl.report.document import BulletList, Paragraph, Table

    blocks: list = [Paragraph(
        f"Four controllers on the vehicle of design `{comp.design}`: the paper's PID and "
        "PID + disturbance observer (the scenario's Table 3 or Table 4 gains, with the "
        "force feed-forward where the scenario pushes the end effector), the linear MPC of "
        "the whole cascade without a disturbance model (MPC) and with the augmented "
        "disturbance model and its Kalman filter (offset-free MPC), both with the design's "
        "[mpc] settings (docs/mpc.md). Each flies the same nonlinear model in the fast "
        "engine; the MPCs through its sampled-controller hook. Verdicts on the paper's "
        "claim (\"MPC ... potentially yielding better accuracy\", Conclusion), from the "
        "numbers below:"), BulletList(tuple(_verdicts(comp)))]
    rows = tuple((f"{sc} ({comp.durations[sc]:g} s)", lab, per[lab]["controller"],
                  *(_f(per[lab]["metrics"].get(m)) for m in METRICS),
                  _f(per[lab]["diverged"])) for sc, per in comp.runs.items() for lab in LABELS)
    blocks.append(Table(
        "Table 5's metrics of each scenario",
        ("scenario", "controller", "variant", "RMS x [m]", "RMS y [m]", "RMS z [m]",
         "max pitch [deg]", "max roll [deg]", "RMS torque [N m]", "peak rotor [rad/s]",
         "saturated [s]", "diverged"), rows, size="wide", table_id="tab-mpc-metrics"))
    arows = []
    for sc, per in comp.runs.items():
        for lab in LABELS[2:]:
            i = per[lab]["mpc"]
            arows.append((sc, lab, str(i["steps"]), str(i["qp_solves"]), str(i["soft"]),
                          str(i["fallback"]), str(i["tilt_active"]), str(i["rotor_active"]),
                          _f(i["max_slack"])))
    blocks.append(Table(
        "Constraint activity of the MPCs (steps: samples; QP solves: steps where a limit "
        "would bind over the horizon; soft: tilt slack used; fallback: OSQP unsolved, the "
        "LTI law with clipped rotor speeds)",
        ("scenario", "controller", "steps", "QP solves", "soft", "fallback", "tilt active",
         "rotor active", "max slack [rad]"), tuple(arows), table_id="tab-mpc-activity"))
    mrows = []
    for lab in LABELS:
        for p, m in comp.margins[lab].items():
            mrows.append((lab, p, _f(m["stable"]), _f(m["gm_up_db"], ".2f"),
                          _f(m["gm_down_db"], ".2f"), _f(m["pm_deg"], ".1f"),
                          _f(1e3 * m["dm_s"], ".1f"), _f(m["disk_alpha"], ".3f")))
    blocks.append(Paragraph(
        "Margins at the wrench points, the worst over the arm at "
        + ", ".join(f"{a:g}°" for a in comp.arm_angles_deg)
        + " (the design's vehicle; the PIDs with the design's gains, continuous time; the "
          "MPCs' unconstrained laws, discrete at their sample time, designed with the arm "
          "at mpc.q1 and judged on the plant linearised at each angle; `allmargin`)."))
    blocks.append(Table("Margins of the linear laws (worst over the arm angles)",
                        ("controller", "point", "stable", "GM up [dB]", "GM down [dB]",
                         "PM [deg]", "DM [ms]", "disk α"), tuple(mrows),
                        table_id="tab-mpc-margins"))
    for i, c in enumerate(comp.campaigns):
        yrows = tuple((y["controller"], y["requirement"], f"{y['passed']}/{y['n']}",
                       f"{100 * y['low']:.0f} to {100 * y['high']:.0f}" if y["n"] else "-")
                      for y in c["yields"])
        blocks.append(Table(f"Campaign {c['name']} ({c['samples']} samples): yields",
                            ("controller", "requirement", "passed / valid",
                             "95 % interval [%]"), yrows, table_id=f"tab-mpc-campaign-{i}"))
    if comp.realistic:
        rrows = tuple((x["design"], x["controller"], x["reads"], _f(x["tau_m"]),
                       *(_f(x["metrics"].get(m)) for m in METRICS[:6]),
                       _f(x["diverged"]), _f(x["wall_s"], ".3g"))
                      for x in comp.realistic)
        blocks.append(Table(
            "On the realistic vehicle: each design with its own controller, rotor lag, "
            "sensors and estimators (the MPC reading the estimates at its samples)",
            ("design", "controller", "reads", "tau_m [s]", "RMS x [m]", "RMS y [m]",
             "RMS z [m]", "max pitch [deg]", "max roll [deg]", "RMS torque [N m]",
             "diverged", "wall [s]"), rrows, size="wide", table_id="tab-mpc-realistic"))
    crows = []
    for sc, per in comp.runs.items():
        for lab in LABELS:
            i = per[lab]["mpc"]
            if i is None:
                crows.append((sc, lab, _f(per[lab]["wall_s"], ".3g"), "compiled", "-", "-",
                              "-", "-", "-"))
            else:
                w, c = i["wall"], i["cpu"]
                crows.append((sc, lab, _f(per[lab]["wall_s"], ".3g"),
                              _f(1e3 * w["median"], ".3f"), _f(1e3 * w["p99"], ".3f"),
                              _f(1e3 * w["worst"], ".3f"), _f(1e3 * c["median"], ".3f"),
                              _f(1e3 * c["p99"], ".3f"), _f(1e3 * c["worst"], ".3f")))
    blocks.append(Table(
        "Cost: the run's wall time, and the time per step inside MPC.step (wall and the "
        "thread's CPU time); the PIDs are compiled into the integrator, their cost per "
        "step is not measured apart",
        ("scenario", "controller", "run [s]", "wall median [ms]", "wall p99 [ms]",
         "wall worst [ms]", "CPU median [ms]", "CPU p99 [ms]", "CPU worst [ms]"),
        tuple(crows), size="wide", table_id="tab-mpc-cost"))
    return blocks


def mpc_document(comp: MPCComparison):
    """A document of the comparison alone (:class:`qarm_ctrl.report.Document`).

    Parameters
    ----------
    comp : MPCComparison
    """
    from qarm_ctrl import __version__
    from qarm_ctrl.provenance import output_date
    from qarm_ctrl.report.document import Document, Section

    return Document(title=f"MPC against PID + DOB: {comp.design}",
                    description="Issue 16: the MPC next to the paper's controllers.",
                    sections=[Section("mpc", "MPC against the paper's controllers",
                                      mpc_blocks(comp))],
                    subject=f"mpc {comp.design}", date=output_date().date(),
                    version=f"qarm_ctrl {__version__}", source=comp.design)
