"""A robustness campaign as data: the TOML file, validated where it enters.

A campaign names a design and a scenario, the uncertain quantities (dotted keys of the
design, the scenario and ``simulate()``'s options, each with a distribution), how many
samples to draw with which plan and seed, what the linear analysis computes at each
sample, and the requirements on the nonlinear metrics.  ``docs/campaigns.md`` documents
the file key by key; ``campaigns/*.toml`` ship examples.

Every mistake is one :class:`ValueError` naming the file and the dotted key: an unknown
key (with the closest allowed ones), an impossible distribution (``std < 0``,
``low >= high``), ``samples <= 0``, an unknown metric or analysis point.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qarm_ctrl._toml import parse, read_text
from qarm_ctrl.campaign.keys import SampleContext, apply_values, nominal_value, resolve_key
from qarm_ctrl.campaign.sampling import PLANS, Distribution, sample_seeds, unit_table

__all__ = ["Campaign", "Uncertain", "Requirement", "load_campaign", "METRIC_NAMES",
           "SIMULATE_OPTIONS", "LINEAR_COLUMNS"]

_TOP = ("name", "description", "design", "scenario", "controllers", "samples", "seed",
        "plan", "metrics", "nominal_model")
_TABLES = ("simulate", "linear", "uncertain", "requirements", "worst")
#: ``[simulate]``: options of :func:`~qarm_ctrl.simulation.simulate` a campaign fixes.
SIMULATE_OPTIONS = {"duration": "number", "output_dt": "number", "rtol": "number",
                    "atol": "number", "hmin": "number", "max_steps": "integer",
                    "sample_time": "number", "computation_delay": "boolean",
                    "saturate": "boolean"}
_LINEAR = ("enabled", "q1", "points")
_WORST = ("metric", "direction", "controller", "maxiter", "popsize", "tol", "seed")
#: The per-requirement columns of a linear margin analysis at a point.
LINEAR_COLUMNS = ("gain_margin", "gain_reduction_margin", "phase_margin", "delay_margin",
                  "max_sensitivity")
_NOT_METRICS = ("diverged_at", "omega_max")


def _metric_names() -> tuple[str, ...]:
    """The nonlinear metrics of :func:`~qarm_ctrl.simulation.result.compute_metrics`
    (asked of the function itself, on two samples of zeros)."""
    from qarm_ctrl.simulation.result import SIGNALS, compute_metrics

    s = {k: np.zeros(2) for k in SIGNALS}
    m = compute_metrics(np.array([0.0, 1.0]), s, omega_max=1.0, diverged_at=None)
    return tuple(k for k, v in m.items() if k not in _NOT_METRICS
                 and isinstance(v, int | float) and not isinstance(v, bool))


METRIC_NAMES = _metric_names()


@dataclass(frozen=True)
class Uncertain:
    """One uncertain quantity: a name (its column), the keys it sets, its distribution.

    A quantity named by a dotted key sets that key; one with ``keys = [...]`` sets every
    key listed from one draw (e.g. a common factor on three inertias).
    """

    name: str
    keys: tuple[str, ...]
    distribution: Distribution

    def values(self, draw: Any, nominal: Mapping[str, Any]) -> dict[str, Any]:
        """The value of each key for one draw (``relative`` applied to the nominal)."""
        rel = self.distribution.relative
        out = {}
        for k in self.keys:
            if rel == "absolute":
                out[k] = draw
                continue
            nom = nominal[k]
            op = (lambda a: a + draw) if rel == "offset" else (lambda a: a * draw)
            out[k] = [op(float(a)) for a in nom] if isinstance(nom, list) else op(float(nom))
        return out


@dataclass(frozen=True)
class Requirement:
    """A bound on a nonlinear metric: ``min <= value <= max`` (either may be absent).

    A run that did not complete (diverged, or stopped on its step budget) fails every
    requirement: a truncated run does not pass.
    """

    metric: str
    min: float | None = None
    max: float | None = None

    def passed(self, value: float | None, completed: bool) -> bool:
        if not completed or value is None or not math.isfinite(value):
            return False
        return ((self.min is None or value >= self.min)
                and (self.max is None or value <= self.max))

    def describe(self) -> str:
        if self.min is not None and self.max is not None:
            return f"{self.min:g} <= {self.metric} <= {self.max:g}"
        return f"{self.metric} {'<=' if self.max is not None else '>='} " \
               f"{self.max if self.max is not None else self.min:g}"


@dataclass(frozen=True)
class Campaign:
    """A validated campaign definition (:func:`load_campaign`).

    Attributes
    ----------
    name, description : str
    design : qarm_ctrl.Design
        The nominal design (its file's text is kept in :attr:`design_text`).
    scenario : qarm_ctrl.simulation.Scenario
    controllers : tuple of str
        Each sample is run with each (paired samples: the same vehicle for each).
    samples : int
    seed : int
    plan : {"random", "lhs", "sobol"}
    uncertain : tuple of Uncertain
    metrics : tuple of str
        Nonlinear metrics recorded (every requirement's metric among them).
    requirements : tuple of Requirement
    simulate : mapping
        Options of :meth:`Design.simulate`.
    linear_enabled : bool
    linear_q1 : tuple of float
        Arm angles [rad] of the closed-loop stability check and the margins
        (``"initial"``: the scenario's initial angle; ``"design"``: the design's angles).
    linear_points : tuple of str
        Analysis points whose margins are computed at each sample.
    nominal_model : {"pinned", "sampled"}
        ``"pinned"``: the observer's nominal inertias stay the nominal design's
        (``config.nominal_inertia`` set to them unless the campaign varies it), so a
        sampled vehicle is a wrong model for the observer; ``"sampled"``: they follow the
        sampled vehicle (the design file's meaning of an absent ``nominal_inertia``).
    worst : mapping
        The ``[worst]`` table (worst-case search settings).
    text : str
        The campaign file's text; ``source`` its path.
    """

    name: str
    description: str
    design: Any
    scenario: Any
    controllers: tuple[str, ...]
    samples: int
    seed: int
    plan: str
    uncertain: tuple[Uncertain, ...]
    metrics: tuple[str, ...]
    requirements: tuple[Requirement, ...]
    simulate: Mapping[str, Any]
    linear_enabled: bool
    linear_q1: tuple[float, ...]
    linear_points: tuple[str, ...]
    nominal_model: str
    worst: Mapping[str, Any]
    text: str = field(repr=False, default="")
    source: str = ""
    design_source: str = ""

    # -- the nominal run and the sample table -------------------------------------------------
    def nominal_context(self, controller: str | None = None) -> SampleContext:
        """The design, scenario and options every sample starts from."""
        design = self.design
        if controller is not None:
            design = design.replace(controller=controller, source="campaign")
        return SampleContext(design, self.scenario, dict(self.simulate))

    def nominal_values(self) -> dict[str, Any]:
        """The nominal value of every key a quantity sets."""
        ctx = self.nominal_context()
        return {k: nominal_value(ctx, k) for q in self.uncertain for k in q.keys}

    def keys(self) -> tuple[str, ...]:
        """Every key the campaign varies, in file order."""
        return tuple(dict.fromkeys(k for q in self.uncertain for k in q.keys))

    def draws(self) -> list[dict[str, Any]]:
        """The sample table's draws: one dict of quantity name -> draw per sample."""
        u = unit_table(self.plan, self.samples, len(self.uncertain), self.seed)
        cols = [q.distribution.ppf(u[:, j]) for j, q in enumerate(self.uncertain)]
        return [{q.name: cols[j][i] for j, q in enumerate(self.uncertain)}
                for i in range(self.samples)]

    def values_of(self, draws: Mapping[str, Any]) -> dict[str, Any]:
        """Key -> value for one sample's draws."""
        nominal = self.nominal_values()
        out: dict[str, Any] = {}
        for q in self.uncertain:
            out.update(q.values(draws[q.name], nominal))
        return out

    def sample_table(self) -> list[dict[str, Any]]:
        """Every sample's key -> value, made up front from the seed; a quantity that is
        relative or sets several keys also gives its draw as ``"draw.<name>"``."""
        nominal = self.nominal_values()
        table = []
        for d in self.draws():
            row: dict[str, Any] = {}
            for q in self.uncertain:
                row.update(q.values(d[q.name], nominal))
            for q in self.uncertain:
                if q.distribution.relative != "absolute" or q.keys != (q.name,):
                    row[f"draw.{q.name}"] = d[q.name]
            table.append(row)
        return table

    def sample_seeds(self) -> list[int]:
        return sample_seeds(self.seed, self.samples)

    def context(self, values: Mapping[str, Any], controller: str, *,
                nominal: SampleContext | None = None) -> SampleContext:
        """The run of one sample: the nominal context with the values applied (and the
        observer's nominal model pinned, see :attr:`nominal_model`).

        Parameters
        ----------
        values : mapping
            Key -> value (a row of :meth:`sample_table`; ``draw.*`` entries are ignored).
        controller : str
        nominal : SampleContext, optional
            ``nominal_context(controller)`` when the caller holds it already (a worker
            keeps it for every sample of the campaign).

        Raises
        ------
        ValueError
            If a value is rejected (the vehicle breaks a physical rule, ...).
        """
        values = {k: v for k, v in values.items() if not k.startswith("draw.")}
        if (self.nominal_model == "pinned" and "config.nominal_inertia" not in values
                and self.design.config.nominal_inertia is None
                and any(k in values for k in ("params.I_x", "params.I_y", "params.I_z"))):
            p = self.design.params
            values["config.nominal_inertia"] = [p.I_x, p.I_y, p.I_z]
        return apply_values(nominal or self.nominal_context(controller), values)

    # -- identity ----------------------------------------------------------------------------
    @property
    def design_text(self) -> str:
        return self.design.to_toml()

    def fingerprint(self) -> str:
        """SHA-256 of what decides the rows: the campaign's parsed definition, the
        design's file and the scenario (not the file's comments or layout).

        Computed once per object and kept on it, so copies pickled to the workers carry
        it (it keys each worker's cache of what does not depend on the sample)."""
        known = self.__dict__.get("_fingerprint")
        if known is None:
            blob = json.dumps({"campaign": _canonical(self), "design": self.design_text,
                               "scenario": self.scenario.to_dict()}, sort_keys=True,
                              default=str)
            known = hashlib.sha256(blob.encode()).hexdigest()
            object.__setattr__(self, "_fingerprint", known)  # frozen: a memo, not a field
        return known

    def __getstate__(self) -> dict[str, Any]:
        self.fingerprint()  # a pickled copy (a task's) carries it: no re-hashing per task
        return self.__dict__

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (for the Parquet metadata and reports)."""
        return {**_canonical(self), "source": self.source, "design_source": self.design_source,
                "fingerprint": self.fingerprint()}


def _canonical(c: Campaign) -> dict[str, Any]:
    return {
        "name": c.name, "description": c.description, "scenario": c.scenario.name,
        "controllers": list(c.controllers), "samples": c.samples, "seed": c.seed,
        "plan": c.plan, "metrics": list(c.metrics), "nominal_model": c.nominal_model,
        "simulate": dict(c.simulate),
        "linear": {"enabled": c.linear_enabled, "q1": list(c.linear_q1),
                   "points": list(c.linear_points)},
        "uncertain": {q.name: {"keys": list(q.keys), "distribution": q.distribution.kind,
                               "relative": q.distribution.relative,
                               **q.distribution.parameters} for q in c.uncertain},
        "requirements": {r.metric: {k: v for k, v in (("min", r.min), ("max", r.max))
                                    if v is not None} for r in c.requirements},
        "worst": dict(c.worst),
    }


def _unknown(key: str, allowed, source: str) -> ValueError:
    import difflib

    near = difflib.get_close_matches(key, list(allowed), n=3, cutoff=0.6)
    hint = f" (did you mean {' or '.join(map(repr, near))}?)" if near else ""
    return ValueError(f"{source}: unknown key {key!r}{hint}; allowed: {', '.join(allowed)}")


def _resolve_design(value: Any, base: Path, source: str):
    from qarm_ctrl.design import Design

    if not isinstance(value, str) or not value:
        raise ValueError(f"{source}: design = {value!r}: must be a design file's path or "
                         "'paper-hover' / 'paper-force'")
    if value in ("paper-hover", "paper-force"):
        return Design.paper(value.split("-")[1]), value
    path = Path(value)
    if not path.is_absolute():
        path = base / path
    return Design.from_toml(path), str(path)


def load_campaign(path: str | Path | None = None, *, text: str | None = None,
                  source: str | None = None, design=None) -> Campaign:
    """Read and validate a campaign file (see ``docs/campaigns.md``).

    Parameters
    ----------
    path : str or Path, optional
        The campaign file; relative design and scenario paths are read from its folder.
    text : str, optional
        The file's text instead of a path (paths then relative to the working folder).
    source : str, optional
        Named in error messages (the path by default).
    design : qarm_ctrl.Design, optional
        Use this design instead of the file's ``design`` (the command line's
        ``--design``/``--set``).

    Raises
    ------
    ValueError
        One per mistake, naming the file and the dotted key.

    Examples
    --------
    >>> c = load_campaign(text='''
    ... design = "paper-hover"
    ... scenario = "torque-step"
    ... samples = 4
    ... [uncertain."params.m_2"]
    ... distribution = "uniform"
    ... low = 0.0
    ... high = 0.3
    ... relative = "offset"
    ... ''')
    >>> c.samples, c.keys()
    (4, ('params.m_2',))
    >>> load_campaign(text='samples = 0')  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: <string>: samples = 0: must be an integer >= 1
    """
    from qarm_ctrl.controller.loops import ANALYSIS_POINTS
    from qarm_ctrl.design import CONTROLLERS as VARIANTS  # the PID variants and "mpc"
    from qarm_ctrl.simulation.scenarios import load_scenario

    if text is None:
        if path is None:
            raise ValueError("load_campaign(): give a path or text")
        path = Path(path)
        text = read_text(path, "campaign file")
        base = path.resolve().parent
        source = source or str(path)
    else:
        base = Path.cwd() if path is None else Path(path).resolve().parent
        source = source or (str(path) if path else "<string>")
    data = parse(text, source)
    for k, v in data.items():
        if k not in _TOP + _TABLES:
            raise _unknown(k, _TOP + tuple(f"[{t}]" for t in _TABLES), source)
        if k in _TABLES and not isinstance(v, Mapping):
            raise ValueError(f"{source}: {k!r} must be a table ([{k}])")
        if k in _TOP and isinstance(v, Mapping):
            raise ValueError(f"{source}: {k!r} is a value, not a table")

    samples = data.get("samples")
    if samples is None:
        raise ValueError(f"{source}: samples: missing; how many samples to draw (>= 1)")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ValueError(f"{source}: samples = {samples!r}: must be an integer >= 1")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"{source}: seed = {seed!r}: must be an integer >= 0")
    plan = data.get("plan", "random")
    if plan not in PLANS:
        raise ValueError(f"{source}: plan = {plan!r}: must be one of {', '.join(PLANS)}")
    nominal_model = data.get("nominal_model", "pinned")
    if nominal_model not in ("pinned", "sampled"):
        raise ValueError(f"{source}: nominal_model = {nominal_model!r}: must be 'pinned' "
                         "or 'sampled'")
    for k in ("name", "description"):
        if k in data and not isinstance(data[k], str):
            raise ValueError(f"{source}: {k} = {data[k]!r}: must be a string")

    if design is None:
        if "design" not in data:
            raise ValueError(f"{source}: design: missing; a design file's path or "
                             "'paper-hover' / 'paper-force'")
        try:
            design, design_source = _resolve_design(data["design"], base, source)
        except ValueError as exc:
            raise ValueError(f"{source}: design: {exc}") from None
    else:
        design_source = "given"
    if "scenario" not in data:
        raise ValueError(f"{source}: scenario: missing; a shipped scenario's name "
                         "(hover-arm, torque-step, ...) or a scenario file")
    sc = data["scenario"]
    if not isinstance(sc, str):
        raise ValueError(f"{source}: scenario = {sc!r}: must be a name or a path")
    if sc.endswith(".toml") and not Path(sc).is_absolute():
        sc = str(base / sc)
    try:
        scenario = load_scenario(sc)
    except ValueError as exc:
        raise ValueError(f"{source}: scenario: {exc}") from None

    controllers = data.get("controllers", [design.controller])
    if (isinstance(controllers, str) or not isinstance(controllers, list) or not controllers
            or len(set(controllers)) != len(controllers)):
        raise ValueError(f"{source}: controllers = {controllers!r}: must be a list of "
                         f"distinct names among {', '.join(VARIANTS)}")
    for c in controllers:
        if c not in VARIANTS:
            raise ValueError(f"{source}: controllers: {c!r} unknown; allowed: "
                             f"{', '.join(VARIANTS)}")

    simulate = dict(data.get("simulate", {}))
    for k, v in simulate.items():
        if k not in SIMULATE_OPTIONS:
            raise _unknown(f"simulate.{k}", [f"simulate.{o}" for o in SIMULATE_OPTIONS],
                           source)
        kind = SIMULATE_OPTIONS[k]
        ok = {"number": isinstance(v, int | float) and not isinstance(v, bool)
              and math.isfinite(v) and v > 0,
              "integer": isinstance(v, int) and not isinstance(v, bool) and v >= 1,
              "boolean": isinstance(v, bool)}[kind]
        if not ok:
            what = {"number": "a number > 0", "integer": "an integer >= 1",
                    "boolean": "true or false"}[kind]
            raise ValueError(f"{source}: simulate.{k} = {v!r}: must be {what}")
    if simulate.get("computation_delay") and "sample_time" not in simulate:
        raise ValueError(f"{source}: simulate.computation_delay = true needs "
                         "simulate.sample_time")

    linear = dict(data.get("linear", {}))
    for k in linear:
        if k not in _LINEAR:
            raise _unknown(f"linear.{k}", [f"linear.{o}" for o in _LINEAR], source)
    enabled = linear.get("enabled", True)
    if not isinstance(enabled, bool):
        raise ValueError(f"{source}: linear.enabled = {enabled!r}: must be true or false")
    q1 = linear.get("q1", "initial")
    if q1 == "initial":
        q1s = (float(scenario.q1),)
    elif q1 == "design":
        q1s = tuple(math.radians(a) for a in design.arm_angles_deg)
    elif (isinstance(q1, list) and q1 and all(isinstance(a, int | float)
                                               and not isinstance(a, bool)
                                               and math.isfinite(a) for a in q1)):
        q1s = tuple(math.radians(a) for a in q1)
    else:
        raise ValueError(f"{source}: linear.q1 = {q1!r}: must be 'initial' (the scenario's "
                         "initial arm angle), 'design' (the design's arm_angles_deg) or a "
                         "list of angles [deg]")
    points = linear.get("points", [])
    if isinstance(points, str) or not isinstance(points, list):
        raise ValueError(f"{source}: linear.points = {points!r}: must be a list of "
                         f"analysis points ({', '.join(ANALYSIS_POINTS)})")
    for p in points:
        if p not in ANALYSIS_POINTS:
            raise ValueError(f"{source}: linear.points: {p!r} unknown; allowed: "
                             f"{', '.join(ANALYSIS_POINTS)}")

    uncertain = []
    table = data.get("uncertain", {})
    if not table:
        raise ValueError(f"{source}: [uncertain]: a campaign needs at least one uncertain "
                         "quantity ([uncertain.\"params.m_2\"] distribution = ...)")
    ctx = SampleContext(design, scenario, simulate)
    for name, spec in table.items():
        where = f"uncertain.{name}"
        if not isinstance(spec, Mapping):
            raise ValueError(f"{source}: {where} must be a table (distribution = ...)")
        spec = dict(spec)
        keys = spec.pop("keys", None)
        if keys is None:
            keys = [name]
        elif (isinstance(keys, str) or not isinstance(keys, list) or not keys
              or not all(isinstance(k, str) for k in keys)):
            raise ValueError(f"{source}: {where}.keys = {keys!r}: must be a list of "
                             "dotted keys")
        for k in keys:
            try:
                resolve_key(k)
                nominal = nominal_value(ctx, k)
            except ValueError as exc:
                raise ValueError(f"{source}: {where}: {exc}") from None
        try:
            dist = Distribution.from_dict(spec, where)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None
        if dist.relative != "absolute":
            for k in keys:
                nominal = nominal_value(ctx, k)
                numeric = (isinstance(nominal, int | float) and not isinstance(nominal, bool)
                           ) or (isinstance(nominal, list) and all(
                               isinstance(a, int | float) for a in nominal))
                if not numeric:
                    raise ValueError(f"{source}: {where}.relative = {dist.relative!r}: the "
                                     f"nominal value of {k!r} ({nominal!r}) is not a number")
        uncertain.append(Uncertain(str(name), tuple(keys), dist))
    seen: dict[str, str] = {}
    for q in uncertain:
        for k in q.keys:
            if k in seen:
                raise ValueError(f"{source}: key {k!r} is set by both uncertain.{seen[k]} "
                                 f"and uncertain.{q.name}")
            seen[k] = q.name

    requirements = []
    for metric, bound in data.get("requirements", {}).items():
        where = f"requirements.{metric}"
        if metric not in METRIC_NAMES:
            raise _unknown(where, [f"requirements.{m}" for m in METRIC_NAMES], source)
        if not isinstance(bound, Mapping) or not bound or set(bound) - {"min", "max"}:
            raise ValueError(f"{source}: {where} = {bound!r}: must be {{max = ...}}, "
                             "{min = ...} or both")
        for k, v in bound.items():
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{source}: {where}.{k} = {v!r}: must be a finite number")
        if "min" in bound and "max" in bound and not bound["min"] <= bound["max"]:
            raise ValueError(f"{source}: {where}: min = {bound['min']!r} must be <= max = "
                             f"{bound['max']!r}")
        requirements.append(Requirement(metric, *(float(bound[k]) if k in bound else None
                                                  for k in ("min", "max"))))

    metrics = data.get("metrics")
    if metrics is None:
        metrics = list(METRIC_NAMES)
    elif isinstance(metrics, str) or not isinstance(metrics, list):
        raise ValueError(f"{source}: metrics = {metrics!r}: must be a list of metric names")
    for m in metrics:
        if m not in METRIC_NAMES:
            raise _unknown(f"metrics: {m}", METRIC_NAMES, source)
    metrics = list(dict.fromkeys(list(metrics) + [r.metric for r in requirements]))

    worst = dict(data.get("worst", {}))
    for k in worst:
        if k not in _WORST:
            raise _unknown(f"worst.{k}", [f"worst.{o}" for o in _WORST], source)
    if "metric" in worst and worst["metric"] not in _worst_metrics(metrics, points):
        raise ValueError(f"{source}: worst.metric = {worst['metric']!r}: must be a recorded "
                         f"column: {', '.join(_worst_metrics(metrics, points))}")
    if worst.get("direction", "max") not in ("max", "min"):
        raise ValueError(f"{source}: worst.direction = {worst['direction']!r}: must be "
                         "'max' or 'min'")
    if "controller" in worst and worst["controller"] not in controllers:
        raise ValueError(f"{source}: worst.controller = {worst['controller']!r}: must be one "
                         f"of controllers ({', '.join(controllers)})")
    for k in ("maxiter", "popsize"):
        if k in worst and (isinstance(worst[k], bool) or not isinstance(worst[k], int)
                           or worst[k] < 1):
            raise ValueError(f"{source}: worst.{k} = {worst[k]!r}: must be an integer >= 1")

    return Campaign(
        name=str(data.get("name", Path(source).stem if source != "<string>" else "campaign")),
        description=str(data.get("description", "")), design=design, scenario=scenario,
        controllers=tuple(controllers), samples=samples, seed=seed, plan=plan,
        uncertain=tuple(uncertain), metrics=tuple(metrics), requirements=tuple(requirements),
        simulate=simulate, linear_enabled=enabled, linear_q1=q1s, linear_points=tuple(points),
        nominal_model=nominal_model, worst=worst, text=text, source=source,
        design_source=design_source)


def _worst_metrics(metrics, points) -> list[str]:
    lin = ["lin_max_real_pole", "map_delay_margin"] + [
        f"lin_{p}_{c}" for p in points for c in LINEAR_COLUMNS]
    return list(metrics) + lin
