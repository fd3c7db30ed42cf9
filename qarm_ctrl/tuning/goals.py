"""Tuning goals: requirements on a design, as TOML and objects.

A :class:`Goal` is one requirement (phase margin >=, Ms <=, damping >=, ...) at named
analysis points, hard (a constraint) or soft (an objective); a :class:`GoalSet` holds
goals with the operating points (arm angles) and vehicle samples over which the worst
case counts.  See docs/tuning.md, section '2. Goals'.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from qarm_ctrl import _toml

__all__ = ["GOAL_KINDS", "POINT_GOALS", "Goal", "GoalSet", "load_goals", "draw_samples"]

#: Goal kind -> (sense, unit, default scale of the normalised violation, what it is).
GOAL_KINDS: dict[str, tuple[str, str, float, str]] = {
    "phase_margin": ("min", "deg", 45.0, "smallest |PM| over the gain crossovers"),
    "gain_margin": ("min", "dB", 6.0, "smallest gain-increase margin"),
    "gain_reduction_margin": ("max", "dB", 6.0, "largest gain-reduction margin (< 0 dB)"),
    "delay_margin": ("min", "s", 0.02, "smallest delay margin over the gain crossovers"),
    "disk_margin": ("min", "-", 0.5, "balanced disk margin alpha = 1/max|S - 1/2|"),
    "max_sensitivity": ("max", "-", 2.0, "Ms = max |S|"),
    "max_complementary_sensitivity": ("max", "-", 2.0, "Mt = max |T|"),
    "crossover": ("range", "rad/s", 1.0, "highest gain-crossover frequency"),
    "damping": ("min", "-", 0.3, "smallest damping ratio of the closed-loop poles"),
    "peak_gain": ("max", "-", 1.0, "max |input -> output| over a frequency band"),
    "value": ("range", "-", 1.0, "a design key's value (e.g. an observer bandwidth)"),
}
#: Kinds evaluated at analysis points.
POINT_GOALS = ("phase_margin", "gain_margin", "gain_reduction_margin", "delay_margin",
               "disk_margin", "max_sensitivity", "max_complementary_sensitivity", "crossover")
_ALL_POINTS = ("T", "tau_x", "tau_y", "tau_z", "ax", "ay", "az")
_GOAL_KEYS = {"kind", "name", "min", "max", "points", "hard", "weight", "scale", "input",
              "output", "band", "key"}


def _num(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{what} = {value!r}: must be a finite number")
    return float(value)


@dataclass(frozen=True)
class Goal:
    """One requirement.

    Attributes
    ----------
    kind : str
        One of :data:`GOAL_KINDS`.
    min, max : float or None
        Bounds on the value (units of the kind: deg, dB, s, rad/s, -); a ``"min"`` kind
        needs ``min``, a ``"max"`` kind ``max``, a ``"range"`` kind one or both.
    points : tuple of str
        Analysis points (point kinds; all seven by default).
    hard : bool
        A constraint (``True``) or a weighted objective.
    weight : float
        Weight of a soft goal.
    scale : float
        The violation is ``(bound - value) / scale`` (min) or ``(value - bound) / scale``
        (max); the kind's default scale unless given.
    name : str
        Label in tables (``kind`` by default).
    input, output : str
        Signals of a ``"peak_gain"`` goal (e.g. ``"tau_y_dis"``, ``"x"``).
    band : (float, float)
        Frequency band [rad/s] of a ``"peak_gain"`` goal.
    key : str
        Dotted design key of a ``"value"`` goal.
    """

    kind: str
    min: float | None = None
    max: float | None = None
    points: tuple[str, ...] = ()
    hard: bool = True
    weight: float = 1.0
    scale: float = math.nan
    name: str = ""
    input: str = ""
    output: str = ""
    band: tuple[float, float] = (0.0, math.inf)
    key: str = ""

    def __post_init__(self) -> None:
        if self.kind not in GOAL_KINDS:
            raise ValueError(f"goal kind = {self.kind!r}: must be one of "
                             f"{', '.join(GOAL_KINDS)}")
        sense, _, scale, _ = GOAL_KINDS[self.kind]
        where = f"goal {self.name or self.kind!r}"
        lo = None if self.min is None else _num(self.min, f"{where}: min")
        hi = None if self.max is None else _num(self.max, f"{where}: max")
        if sense == "min" and (lo is None or hi is not None):
            raise ValueError(f"{where}: a {self.kind} goal takes 'min' (a lower bound) only")
        if sense == "max" and (hi is None or lo is not None):
            raise ValueError(f"{where}: a {self.kind} goal takes 'max' (an upper bound) only")
        if sense == "range" and lo is None and hi is None:
            raise ValueError(f"{where}: give 'min', 'max' or both")
        if lo is not None and hi is not None and lo >= hi:
            raise ValueError(f"{where}: min = {lo:g} must be < max = {hi:g}")
        object.__setattr__(self, "min", lo)
        object.__setattr__(self, "max", hi)
        if self.kind in POINT_GOALS:
            pts = tuple(self.points) or _ALL_POINTS
            bad = [p for p in pts if p not in _ALL_POINTS]
            if bad:
                raise ValueError(f"{where}: unknown analysis point {bad[0]!r}; points: "
                                 f"{', '.join(_ALL_POINTS)}")
            object.__setattr__(self, "points", pts)
        elif self.points:
            raise ValueError(f"{where}: a {self.kind} goal has no analysis points")
        if not isinstance(self.hard, bool):
            raise ValueError(f"{where}: hard = {self.hard!r}: must be true or false")
        w = _num(self.weight, f"{where}: weight")
        if w <= 0:
            raise ValueError(f"{where}: weight = {w:g}: must be > 0")
        object.__setattr__(self, "weight", w)
        s = scale if isinstance(self.scale, float) and math.isnan(self.scale) else \
            _num(self.scale, f"{where}: scale")
        if s <= 0:
            raise ValueError(f"{where}: scale = {s:g}: must be > 0")
        if sense == "range" and (isinstance(self.scale, float) and math.isnan(self.scale)):
            s = max(abs(v) for v in (lo, hi) if v is not None) or 1.0
        object.__setattr__(self, "scale", float(s))
        object.__setattr__(self, "name", self.name or self.kind)
        if self.kind == "peak_gain":
            if not self.input or not self.output:
                raise ValueError(f"{where}: a peak_gain goal needs 'input' and 'output' "
                                 "(closed-loop signals, e.g. 'tau_y_dis' and 'x')")
            band = tuple(self.band)
            if len(band) != 2:
                raise ValueError(f"{where}: band = {self.band!r}: must be [low, high] [rad/s]")
            b0, b1 = (float(x) for x in band)
            if not (0 <= b0 < b1):
                raise ValueError(f"{where}: band = {list(band)!r}: need 0 <= low < high")
            object.__setattr__(self, "band", (b0, b1))
        if self.kind == "value" and not self.key:
            raise ValueError(f"{where}: a value goal needs 'key' (a dotted design key)")

    @property
    def unit(self) -> str:
        """Unit of the goal's value."""
        return GOAL_KINDS[self.kind][1]

    def violations(self, value: float) -> list[float]:
        """Normalised violations of ``value`` (<= 0 met), one per bound, clipped below
        at -1.

        Parameters
        ----------
        value : float
        """
        out = []
        if self.min is not None:
            out.append((self.min - value) / self.scale)
        if self.max is not None:
            out.append((value - self.max) / self.scale)
        return [max(-1.0, v) if not math.isnan(v) else 10.0 for v in out]

    def met(self, value: float) -> bool:
        """Whether ``value`` meets the goal.

        Parameters
        ----------
        value : float
        """
        if math.isnan(value):
            return False
        return ((self.min is None or value >= self.min)
                and (self.max is None or value <= self.max))

    def requirement(self) -> str:
        """``"phase_margin >= 45 deg"`` and the like."""
        parts = []
        if self.min is not None:
            parts.append(f">= {self.min:g}")
        if self.max is not None:
            parts.append(f"<= {self.max:g}")
        return f"{self.name} {' and '.join(parts)} {self.unit}".rstrip(" -")

    def to_dict(self) -> dict[str, Any]:
        """The TOML table of the goal."""
        d: dict[str, Any] = {"kind": self.kind}
        if self.name != self.kind:
            d["name"] = self.name
        for k in ("min", "max"):
            if getattr(self, k) is not None:
                d[k] = getattr(self, k)
        if self.kind in POINT_GOALS:
            d["points"] = list(self.points)
        d["hard"] = self.hard
        if not self.hard:
            d["weight"] = self.weight
        if self.kind == "peak_gain":
            d.update(input=self.input, output=self.output, band=list(self.band))
        if self.kind == "value":
            d["key"] = self.key
        return d


@dataclass(frozen=True)
class GoalSet:
    """Goals with the operating points and vehicle samples they apply over.

    Attributes
    ----------
    goals : tuple of Goal
    arm_angles_deg : tuple of float or None
        Arm angles [deg]; ``None``: the design's :attr:`~qarm_ctrl.design.Design.arm_angles_deg`.
    samples : tuple of dict
        Vehicle samples: each a mapping ``"params.<field>" -> factor`` on the design's
        value; the nominal vehicle is always included first.  With ``drawn``, the last
        ``drawn["n"]`` of them are the campaign's draws.
    name : str
    drawn : dict or None
        Where drawn samples came from: ``{"campaign": path, "n": n, "seed": seed}`` (the
        goals file's ``samples`` table, see :func:`draw_samples`).
    """

    goals: tuple[Goal, ...]
    arm_angles_deg: tuple[float, ...] | None = None
    samples: tuple[Mapping[str, float], ...] = ()
    name: str = "goals"
    drawn: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        goals = tuple(self.goals)
        if not goals:
            raise ValueError("goals: need at least one goal")
        for g in goals:
            if not isinstance(g, Goal):
                raise ValueError(f"goals: {g!r} is not a Goal")
        object.__setattr__(self, "goals", goals)
        if self.arm_angles_deg is not None:
            a = tuple(_num(x, "arm_angles_deg") for x in self.arm_angles_deg)
            if not a:
                raise ValueError("arm_angles_deg: need at least one angle [deg]")
            object.__setattr__(self, "arm_angles_deg", a)
        from qarm_ctrl.params import QuadArmParams

        fields = set(QuadArmParams().to_dict())
        samples = []
        for i, s in enumerate(self.samples):
            if not isinstance(s, Mapping) or not s:
                raise ValueError(f"samples[{i}]: must be a table of 'params.<field>' = factor")
            clean = {}
            for k, v in s.items():
                sec, _, f = str(k).partition(".")
                if sec != "params" or f not in fields:
                    raise ValueError(f"samples[{i}]: key {k!r}: must be 'params.<field>' of a "
                                     "numeric vehicle parameter")
                v = _num(v, f"samples[{i}].{k}")
                if v <= 0:
                    raise ValueError(f"samples[{i}].{k} = {v:g}: a factor must be > 0")
                clean[k] = v
            samples.append(clean)
        object.__setattr__(self, "samples", tuple(samples))

    @property
    def hard(self) -> tuple[Goal, ...]:
        """The hard goals."""
        return tuple(g for g in self.goals if g.hard)

    @property
    def soft(self) -> tuple[Goal, ...]:
        """The soft goals."""
        return tuple(g for g in self.goals if not g.hard)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "goals",
                  base: str | Path | None = None) -> GoalSet:
        """Build from the TOML layout (docs/tuning.md §2).

        Parameters
        ----------
        data : mapping
            ``name``, ``arm_angles_deg``, ``[[goal]]`` tables, ``[[sample]]`` tables, a
            ``samples = {campaign = ..., n = ..., seed = ...}`` table.
        source : str
            For messages.
        base : str or Path, optional
            Folder a relative campaign path is read from (the goals file's; the working
            folder by default).
        """
        allowed = {"name", "arm_angles_deg", "goal", "sample", "samples", "tuning"}
        unknown = set(data) - allowed
        if unknown:
            raise ValueError(f"{source}: unknown key {sorted(unknown)[0]!r}; allowed: "
                             f"{', '.join(sorted(allowed))}")
        if "tuning" in data:      # a tuned design's record: its goals section
            return cls.from_dict(data["tuning"].get("goals", {}), source=source, base=base)
        goals = []
        for i, g in enumerate(data.get("goal", [])):
            if not isinstance(g, Mapping):
                raise ValueError(f"{source}: goal[{i}] must be a table")
            bad = set(g) - _GOAL_KEYS
            if bad:
                raise ValueError(f"{source}: goal[{i}]: unknown key {sorted(bad)[0]!r}; "
                                 f"allowed: {', '.join(sorted(_GOAL_KEYS))}")
            if "kind" not in g:
                raise ValueError(f"{source}: goal[{i}]: needs 'kind' (one of "
                                 f"{', '.join(GOAL_KINDS)})")
            kw = dict(g)
            if "points" in kw:
                kw["points"] = tuple(kw["points"])
            if "band" in kw:
                kw["band"] = tuple(kw["band"])
            try:
                goals.append(Goal(**kw))
            except ValueError as exc:
                raise ValueError(f"{source}: goal[{i}]: {exc}") from None
        angles = data.get("arm_angles_deg")
        samples = list(data.get("sample", ()))
        drawn = None
        if "samples" in data:
            drawn, extra = draw_samples(data["samples"], base=base, source=source)
            samples += extra
        try:
            return cls(tuple(goals), None if angles is None else tuple(angles),
                       tuple(samples), str(data.get("name", "goals")), drawn)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{source}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        """The TOML layout."""
        d: dict[str, Any] = {"name": self.name}
        if self.arm_angles_deg is not None:
            d["arm_angles_deg"] = list(self.arm_angles_deg)
        d["goal"] = [g.to_dict() for g in self.goals]
        explicit = self.samples[:len(self.samples) - (self.drawn["n"] if self.drawn else 0)]
        if explicit:
            d["sample"] = [dict(s) for s in explicit]
        if self.drawn:
            d["samples"] = dict(self.drawn)
        return d

    def to_toml(self) -> str:
        """As TOML text (what :func:`load_goals` reads)."""
        return _dump(self.to_dict())

    def table(self) -> str:
        """One line per goal."""
        return "\n".join(f"{'hard' if g.hard else 'soft'}  {g.requirement()}"
                         + (f" at {', '.join(g.points)}" if g.points else "")
                         for g in self.goals)


def draw_samples(spec: Mapping[str, Any], *, base: str | Path | None = None,
                 source: str = "goals") -> tuple[dict[str, Any], list[dict[str, float]]]:
    """Vehicle samples drawn from a campaign's distributions.

    ``samples = {campaign = "campaigns/payload-and-inertia.toml", n = 4, seed = 1}``: the
    campaign's plan (``random``, ``lhs``, ``sobol``) draws ``n`` samples of its uncertain
    quantities from ``seed`` (the campaign's own seed if absent), as the campaign draws its
    own; each sample becomes factors on the campaign design's values of its ``params.*``
    keys (an offset such as a payload mass too: ``(0.22 + 0.1) / 0.22``).  As in a campaign
    with ``nominal_model = "pinned"``, the observer keeps the nominal inertias while the
    command law's mass follows the sample.

    Parameters
    ----------
    spec : mapping
        ``campaign`` (a campaign file; relative to ``base``), ``n`` (>= 1), ``seed`` (>= 0).
    base : str or Path, optional
        Folder of a relative campaign path (the working folder by default).
    source : str
        For messages.

    Returns
    -------
    (dict, list of dict)
        The spec as given (for the record) and the samples.

    Raises
    ------
    ValueError
        For an unknown key, a bad ``n`` or ``seed``, a campaign that cannot be read, a
        campaign that varies anything but vehicle parameters, or one whose observer
        follows the sample (``nominal_model = "sampled"``).
    """
    where = f"{source}: samples"
    if not isinstance(spec, Mapping):
        raise ValueError(f"{where} must be a table: {{campaign = \"...toml\", n = 4, seed = 1}}")
    bad = set(spec) - {"campaign", "n", "seed"}
    if bad:
        raise ValueError(f"{where}: unknown key {sorted(bad)[0]!r}; allowed: campaign, n, seed")
    path = spec.get("campaign")
    if not isinstance(path, str) or not path:
        raise ValueError(f"{where}.campaign = {path!r}: must be a campaign file's path")
    n = spec.get("n")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"{where}.n = {n!r}: must be an integer >= 1")
    from qarm_ctrl.campaign.definition import load_campaign
    from qarm_ctrl.campaign.sampling import unit_table

    full = Path(path) if Path(path).is_absolute() or base is None else Path(base) / path
    try:
        c = load_campaign(full)
    except ValueError as exc:
        raise ValueError(f"{where}.campaign: {exc}") from None
    seed = spec.get("seed", c.seed)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"{where}.seed = {seed!r}: must be an integer >= 0")
    if c.nominal_model != "pinned":
        raise ValueError(f"{where}.campaign {path!r}: nominal_model = {c.nominal_model!r}; goal "
                         "samples keep the observer's nominal model (nominal_model = 'pinned')")
    for k in c.keys():
        if not k.startswith("params."):
            raise ValueError(f"{where}.campaign {path!r} varies {k!r}: only vehicle "
                             "parameters ('params.*') can be goal samples")
    u = unit_table(c.plan, n, len(c.uncertain), seed)
    cols = [q.distribution.ppf(u[:, j]) for j, q in enumerate(c.uncertain)]
    out = []
    for i in range(n):
        values = c.values_of({q.name: cols[j][i] for j, q in enumerate(c.uncertain)})
        out.append({k: float(v) / float(c.design.get(k)) for k, v in values.items()})
    record = {"campaign": path, "n": n}
    if "seed" in spec:
        record["seed"] = seed
    return record, out


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return "inf" if v == math.inf else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, Sequence):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def _dump(d: Mapping[str, Any], prefix: str = "") -> str:
    """A small TOML writer for the goal layout (scalars, arrays, arrays of tables)."""
    lines, tables = [], []
    for k, v in d.items():
        if isinstance(v, Mapping):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, Mapping) for x in v):
            tables.append((k, v))
        else:
            key = k if k.replace("_", "").isalnum() else _value(k)
            lines.append(f"{key} = {_value(v)}")
    for k, v in tables:
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            lines += ["", f"[{name}]", _dump(v, prefix=f"{name}.")]
        else:
            for item in v:
                lines += ["", f"[[{name}]]", _dump(item, prefix=f"{name}.")]
    return "\n".join(x for x in lines if x is not None).strip("\n") + ("\n" if not prefix else "")


def load_goals(path: str | Path) -> GoalSet:
    """Read a goals file (docs/tuning.md §2; ``goals/*.toml``).

    Parameters
    ----------
    path : str or Path

    Raises
    ------
    ValueError
        For a file that cannot be read, is not TOML, or holds an invalid goal (naming it).
    """
    text = _toml.read_text(path, "goals file")
    return GoalSet.from_dict(_toml.parse(text, str(path)), source=str(path),
                             base=Path(path).resolve().parent)
