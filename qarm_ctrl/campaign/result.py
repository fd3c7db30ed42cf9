"""A campaign's results, read from its Parquet dataset: yields, the confusion table, the
worst samples.

:class:`CampaignResult` reads what :func:`~qarm_ctrl.campaign.run_campaign` wrote (or
any folder of a campaign, complete or not) and answers a design review's questions:

* :meth:`CampaignResult.yields`: per controller and requirement, the fraction of valid
  samples that pass with a Wilson score interval;
* :meth:`CampaignResult.confusion`: per controller, linear says stable / unstable (the
  closed-loop poles, or the observer robustness map) against nonlinear diverged / not,
  with the samples behind each cell;
* :meth:`CampaignResult.worst`: the worst samples of a metric with a one-line command
  that re-runs each.
"""

from __future__ import annotations

import json
import math
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["CampaignResult", "wilson_interval", "Yield", "rerun_command"]


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    r"""Wilson score interval of a proportion ``k / n``.

    .. math:: \frac{\hat p + z^2/2n \pm z\sqrt{\hat p(1-\hat p)/n + z^2/4n^2}}{1 + z^2/n}

    Parameters
    ----------
    k, n : int
        Successes and trials (``n = 0`` gives ``(0, 1)``).
    confidence : float
        Two-sided level.

    Examples
    --------
    >>> lo, hi = wilson_interval(10, 10)
    >>> round(lo, 3), round(hi, 12)
    (0.722, 1.0)
    """
    from scipy.stats import norm

    if n <= 0:
        return 0.0, 1.0
    z = float(norm.ppf(0.5 + confidence / 2))
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass(frozen=True)
class Yield:
    """The fraction of valid samples meeting one requirement (or all: ``"all"``)."""

    controller: str
    requirement: str
    passed: int
    n: int
    low: float
    high: float

    @property
    def fraction(self) -> float:
        return self.passed / self.n if self.n else math.nan


def _toml_literal(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        try:
            parsed = json.loads(value)
        except ValueError:
            return json.dumps(value)
        if isinstance(parsed, list):
            return json.dumps(parsed)
        return json.dumps(value)
    return json.dumps(value)


def rerun_command(source: str, controller: str, values: dict[str, Any]) -> str:
    """The one-line command that re-runs a sample: its campaign file, its controller and
    each key's value (exact: floats by ``repr``)."""
    parts = ["qarm-ctrl", "campaign", "rerun", source or "CAMPAIGN.toml",
             "--controller", controller]
    for k, v in values.items():
        parts += ["--set", f"{k}={_toml_literal(v)}"]
    return " ".join(shlex.quote(p) for p in parts)


@dataclass(frozen=True)
class CampaignResult:
    """The rows of a campaign (one per sample and controller) and what they say.

    Attributes
    ----------
    out : Path
        The folder of the Parquet dataset.
    table : pyarrow.Table
        Every row on disk, sorted by sample and controller.
    metadata : dict
        The schema's metadata: campaign file, design file, seed, versions, ...
    campaign : Campaign or None
        The definition, when known (read back from the metadata otherwise).
    """

    out: Path
    table: Any
    metadata: dict[str, str] = field(repr=False)
    campaign: Any = field(default=None, repr=False)

    @classmethod
    def load(cls, out: str | Path, campaign=None) -> CampaignResult:
        """Read a campaign's folder (complete or not).

        Raises
        ------
        ValueError
            If the folder holds no campaign.
        """
        from qarm_ctrl.campaign.run import read_rows, schema

        out = Path(out)
        manifest = out / "campaign.json"
        if not manifest.exists():
            raise ValueError(f"{out}: not a campaign folder (no campaign.json)")
        info = json.loads(manifest.read_text(encoding="utf-8"))
        if campaign is None:
            from qarm_ctrl.campaign.definition import load_campaign
            from qarm_ctrl.design import Design

            design = Design.from_toml_string(info["design_file"], source=f"{out}/design.toml")
            src = info["definition"].get("source") or str(out / "campaign.toml")
            campaign = load_campaign(text=info["campaign_file"], source=src, design=design,
                                     path=src if Path(src).exists() else None)
        table = read_rows(out)
        sch = schema(campaign)
        if table is None:
            import pyarrow as pa

            table = pa.Table.from_pylist([], schema=sch)
        meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
        return cls(out, table, meta, campaign)

    # -- views ------------------------------------------
    def to_pandas(self):
        """The rows as a pandas DataFrame (one per sample and controller)."""
        return self.table.to_pandas()

    def rows(self) -> list[dict[str, Any]]:
        return self.table.to_pylist()

    @property
    def total(self) -> int:
        """Rows a complete campaign has."""
        return self.campaign.samples * len(self.campaign.controllers)

    @property
    def complete(self) -> bool:
        return self.table.num_rows == self.total

    def missing(self) -> list[tuple[int, str]]:
        """(sample, controller) pairs not on disk."""
        have = {(r["sample"], r["controller"]) for r in self.rows()}
        return [(i, c) for i in range(self.campaign.samples) for c in self.campaign.controllers
                if (i, c) not in have]

    def counts(self) -> dict[str, dict[str, int]]:
        """Per controller: rows ``ok``, ``invalid``, ``failed`` and ``diverged``."""
        out: dict[str, dict[str, int]] = {}
        for r in self.rows():
            c = out.setdefault(r["controller"], {"ok": 0, "invalid": 0, "failed": 0,
                                                 "diverged": 0})
            c[r["status"]] += 1
            c["diverged"] += bool(r["diverged"])
        return out

    # -- yields ------------------------------------------
    def yields(self, confidence: float = 0.95) -> list[Yield]:
        """Per controller and requirement (and ``"all"``): passed / valid samples with a
        Wilson interval.  Invalid and failed samples are left out (counted in
        :meth:`counts`); a diverged run counts as failing."""
        out = []
        for c in self.campaign.controllers:
            rows = [r for r in self.rows() if r["controller"] == c and r["status"] == "ok"]
            names = [(f"ok_{q.metric}", q.describe()) for q in self.campaign.requirements]
            names.append(("passed", "all"))
            for col, label in names:
                k = sum(bool(r[col]) for r in rows)
                lo, hi = wilson_interval(k, len(rows), confidence)
                out.append(Yield(c, label, k, len(rows), lo, hi))
        return out

    # -- linear against nonlinear ------------------------------------------
    def confusion(self, by: str = "poles") -> dict[str, dict[tuple[bool, bool], list[int]]]:
        """Per controller: ``{(linear_stable, nonlinear_diverged): [samples]}`` over the
        valid samples (needs ``[linear] enabled``).

        Parameters
        ----------
        by : {"poles", "map"}
            The linear verdict: the closed loop's poles at the campaign's arm angles
            (``lin_stable``), or the observer robustness map at the sample's point
            (``map_stable``; controllers with the observer only, the others' cells are
            empty).
        """
        column = {"poles": "lin_stable", "map": "map_stable"}.get(by)
        if column is None:
            raise ValueError(f"by = {by!r}: must be 'poles' or 'map'")
        out: dict[str, dict[tuple[bool, bool], list[int]]] = {}
        for c in self.campaign.controllers:
            cells: dict[tuple[bool, bool], list[int]] = {
                (s, d): [] for s in (True, False) for d in (False, True)}
            for r in self.rows():
                if r["controller"] == c and r["status"] == "ok" and r.get(column) \
                        is not None:
                    cells[(bool(r[column]), bool(r["diverged"]))].append(r["sample"])
            out[c] = cells
        return out

    # -- worst samples ------------------------------------------
    def worst(self, metric: str | None = None, n: int = 5, controller: str | None = None
              ) -> list[dict[str, Any]]:
        """The ``n`` worst valid rows of a metric (largest, or smallest for a requirement
        with only a ``min``); diverged runs first.  Each with ``"command"``: the line that
        re-runs it.

        Parameters
        ----------
        metric : str, optional
            A column; the first requirement's metric by default.
        n : int
        controller : str, optional
            Only this controller's rows.
        """
        if metric is None:
            metric = (self.campaign.requirements[0].metric if self.campaign.requirements
                      else self.campaign.metrics[0])
        req = next((q for q in self.campaign.requirements if q.metric == metric), None)
        largest = not (req is not None and req.max is None)
        rows = [r for r in self.rows() if r["status"] == "ok"
                and (controller is None or r["controller"] == controller)]

        def badness(r):
            v = r.get(metric)
            v = math.nan if v is None else float(v)
            return (0 if r["diverged"] or not r["completed"] else 1,
                    -v if largest else v if not math.isnan(v) else math.inf)

        out = []
        for r in sorted(rows, key=badness)[:n]:
            values = {k: r[k] for k in self.campaign.keys()}
            out.append({"sample": r["sample"], "controller": r["controller"],
                        metric: r.get(metric), "diverged": r["diverged"],
                        "values": values,
                        "command": rerun_command(self.campaign.source, r["controller"],
                                                 values)})
        return out

    # -- text ------------------------------------------
    def summary(self, n_worst: int = 3) -> str:
        """Plain text: counts, yields with intervals, the confusion table, worst samples."""
        c = self.campaign
        lines = [f"campaign {c.name!r}: {self.table.num_rows} of {self.total} runs on disk "
                 f"({c.samples} samples x {len(c.controllers)} controllers, plan {c.plan}, "
                 f"seed {c.seed}){'' if self.complete else ' -- INCOMPLETE'}"]
        for ctrl, k in self.counts().items():
            lines.append(f"  {ctrl:<16} ok {k['ok']}, diverged {k['diverged']}, "
                         f"invalid {k['invalid']}, failed {k['failed']}")
        lines.append("yield (valid samples; Wilson 95 % interval):")
        for y in self.yields():
            lines.append(f"  {y.controller:<16} {y.requirement:<36} {y.passed:>5}/{y.n:<5} "
                         f"{100 * y.fraction:5.1f} %  [{100 * y.low:5.1f}, {100 * y.high:5.1f}]"
                         if y.n else f"  {y.controller:<16} {y.requirement:<36} no valid run")
        for by, what in (("poles", "closed-loop poles"), ("map", "observer robustness map")):
            if not c.linear_enabled:
                break
            confusion = self.confusion(by)
            if not any(s for cells in confusion.values() for s in cells.values()):
                continue
            lines.append(f"linear prediction ({what}) vs nonlinear outcome (samples):")
            for ctrl, cells in confusion.items():
                if not any(cells.values()):
                    continue
                for (stable, div), samples in cells.items():
                    shown = ", ".join(map(str, samples[:12])) + (" ..." if len(samples) > 12
                                                                  else "")
                    lines.append(f"  {ctrl:<16} linear {'stable' if stable else 'UNSTABLE':<8}"
                                 f" nonlinear {'diverged' if div else 'held':<8} "
                                 f"{len(samples):>5}  {shown}")
        if c.requirements or c.metrics:
            metric = c.requirements[0].metric if c.requirements else c.metrics[0]
            for ctrl in c.controllers:
                worst = self.worst(metric, n_worst, ctrl)
                if worst:
                    lines.append(f"worst {metric} ({ctrl}):")
                for w in worst:
                    v = w[metric]
                    lines.append(f"  sample {w['sample']}: {metric} = "
                                 f"{'-' if v is None else format(v, '.4g')}"
                                 f"{' (diverged)' if w['diverged'] else ''}")
                    lines.append(f"    {w['command']}")
        return "\n".join(lines)
