"""What a design report contains: :class:`ReportDefinition`, read from a TOML file.

:class:`ReportDefinition` (built with :meth:`ReportDefinition.from_toml`,
:meth:`~ReportDefinition.from_toml_string` or :meth:`~ReportDefinition.default`) holds
one validated section value per table: :class:`~qarm_ctrl.requirements.Requirements`,
:class:`MarginSpec`, :class:`ObserverLoopSpec`, :class:`SensitivitySpec`,
:class:`RobustnessSpec`, :class:`ScenarioSpec`, :class:`Table5Spec` and
:class:`OutputSpec`; absent keys keep the paper-reproduction report
(:data:`PAPER_REPRODUCTION_TOML`), unknown keys and bad values raise :class:`ValueError`
naming them.

See docs/report.md, section '2. The tables' (and '1. Reading rules').
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qarm_ctrl._toml import parse, read_text
from qarm_ctrl.controller import ANALYSIS_POINTS, VARIANTS
from qarm_ctrl.params import GAIN_PRESETS
from qarm_ctrl.requirements import Requirements
from qarm_ctrl.simulation.result import SIGNALS
from qarm_ctrl.simulation.scenarios import load_scenario, scenario_names

__all__ = [
    "ReportDefinition", "MarginSpec", "ObserverLoopSpec",
    "SensitivitySpec", "RobustnessSpec", "ScenarioSpec", "Table5Spec", "RealismSpec", "MPCSpec",
    "OutputSpec", "PAPER_REPRODUCTION_TOML", "SECTION_KEYS", "OPTIONAL_SECTIONS",
]

#: Gain labels a definition may name: the presets, and ``"design"``, the gains of the
#: design the report is built for (``build_report(design=...)``, ``--design FILE``).
GAIN_LABELS = (*GAIN_PRESETS, "design")

#: The sections a report can hold, in report order (the appendix last):
#: ``qarm_ctrl.report.SECTIONS`` pairs them with their titles.
SECTION_KEYS = ("summary", "model", "parameters", "trim", "transfer", "margins",
                "arm_range", "observer_loop", "robustness", "scenarios", "table5",
                "realism", "mpc", "assumptions", "margin_table")
#: Sections a definition must ask for by name: the realism study takes minutes
#: (docs/realism.md, section 5), so a definition without a ``sections`` list leaves it out.
OPTIONAL_SECTIONS = ("realism", "mpc")
#: The sections of a definition that does not list them.
DEFAULT_SECTIONS = tuple(k for k in SECTION_KEYS if k not in OPTIONAL_SECTIONS)

#: The paper-reproduction report: the default definition, verbatim the content of the
#: repository's ``reports/paper-reproduction.toml`` (a test checks they agree).
PAPER_REPRODUCTION_TOML = '''\
# The paper-reproduction design report: qarm-ctrl report (no argument) renders this.
# Every key is optional; docs/report.md describes every table and key.
title = "Quadrotor with a single-joint arm: reproduction of the reference paper"
description = """\
Exact coupled model, Table 2 parameters and the Tables 3/4 gains, used as they are: \
nothing is tuned to match the paper. Linear analysis at hover, loop-at-a-time margins \
against the requirements below, the observer loop, sensitivity and robustness, and the \
two nonlinear scenarios of the paper with its Table 5 side by side."""
# The sections rendered, in this order (docs/report.md lists them); all but the optional
# "realism" (minutes of computing; its [realism] table says what it runs) by default.
sections = ["summary", "model", "parameters", "trim", "transfer", "margins", "arm_range",
            "observer_loop", "robustness", "scenarios", "table5", "assumptions",
            "margin_table"]

[requirements]
gain_margin_db = 6.0
gain_reduction_margin_db = -6.0
phase_margin_deg = 45.0
max_sensitivity = 2.0
delay_margin_s = 0.020

[margins]
gains = ["paper-hover", "paper-force"]
controllers = ["baseline", "dob", "dob+feedforward"]
derivatives = ["error"]
q1_deg = [-90.0, 0.0]
points = ["T", "tau_x", "tau_y", "tau_z", "ax", "ay", "az"]

[observer_loop]
point = "tau_y"
controller = "dob"
gains = "paper-hover"

[sensitivity]
point = "tau_y"
controllers = ["baseline", "dob"]

[robustness]
axis = "pitch"
ratios = 41
bandwidths = 41
ratio_range = [0.2, 5.0]
bandwidth_range = [0.3, 300.0]
delay_s = 0.0

[[scenarios]]
name = "hover-arm"
controllers = ["baseline", "dob"]
duration = 200.0
signals = ["x", "z", "theta", "q1"]

[[scenarios]]
name = "force-track"
controllers = ["baseline", "feedforward", "dob+feedforward"]
duration = 200.0
signals = ["y", "x", "phi", "theta", "fe_y"]

[table5]
include = true
alternatives = true

[output]
html = "paper-reproduction.html"
pdf = "paper-reproduction.pdf"
json = "paper-reproduction.json"
'''


# -- value checks -------------------------------------------------------------------
def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{what} = {value!r}: must be a number")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{what} = {value!r}: must be finite")
    return v


def _positive(value: Any, what: str) -> float:
    v = _number(value, what)
    if v <= 0:
        raise ValueError(f"{what} = {value!r}: must be > 0")
    return v


def _count(value: Any, what: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ValueError(f"{what} = {value!r}: must be an integer from {lo} to {hi}")
    return int(value)


def _text(value: Any, what: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{what} = {value!r}: must be a non-empty string")
    return value


def _flag(value: Any, what: str) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"{what} = {value!r}: must be true or false")
    return value


def _choice(value: Any, allowed, what: str) -> str:
    if value not in tuple(allowed):
        raise ValueError(f"{what} = {value!r}: must be one of {', '.join(map(repr, allowed))}")
    return value


def _choices(value: Any, allowed, what: str) -> tuple:
    if isinstance(value, str) or not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"{what} = {value!r}: must be a non-empty list")
    for v in value:
        _choice(v, allowed, what)
    if len(set(value)) != len(value):
        raise ValueError(f"{what} = {value!r}: has a repeated entry")
    return tuple(value)


def _numbers(value: Any, what: str) -> tuple[float, ...]:
    if isinstance(value, str) or not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"{what} = {value!r}: must be a non-empty list of numbers")
    return tuple(_number(v, what) for v in value)


def _range(value: Any, what: str) -> tuple[float, float]:
    r = _numbers(value, what)
    if len(r) != 2 or not 0 < r[0] < r[1]:
        raise ValueError(f"{what} = {value!r}: must be [low, high] with 0 < low < high")
    return r


def _filename(value: Any, what: str, suffix: str) -> str:
    name = _text(value, what)
    if "/" in name or "\\" in name or name.startswith(".") or not name.endswith(suffix):
        raise ValueError(f"{what} = {value!r}: must be a plain file name ending in {suffix} "
                         "(no directories: the folder is build_report's out_dir)")
    return name


# -- sections -----------------------------------------------------------------------
@dataclass(frozen=True)
class MarginSpec:
    """Which loops the margin tables cover."""

    gains: tuple = ("paper-hover", "paper-force")
    controllers: tuple = ("baseline", "dob", "dob+feedforward")
    derivatives: tuple = ("error",)
    q1_deg: tuple = (-90.0, 0.0)
    points: tuple = tuple(ANALYSIS_POINTS)

    def __post_init__(self) -> None:
        object.__setattr__(self, "gains", _choices(self.gains, GAIN_LABELS, "margins.gains"))
        object.__setattr__(self, "controllers",
                           _choices(self.controllers, VARIANTS, "margins.controllers"))
        object.__setattr__(self, "derivatives", _choices(
            self.derivatives, ("error", "measurement"), "margins.derivatives"))
        object.__setattr__(self, "q1_deg", _numbers(self.q1_deg, "margins.q1_deg"))
        object.__setattr__(self, "points",
                           _choices(self.points, tuple(ANALYSIS_POINTS), "margins.points"))


@dataclass(frozen=True)
class ObserverLoopSpec:
    """The loop drawn as Bode, Nyquist and Nichols (arm hanging)."""

    point: str = "tau_y"
    controller: str = "dob"
    gains: str = "paper-hover"

    def __post_init__(self) -> None:
        _choice(self.point, tuple(ANALYSIS_POINTS), "observer_loop.point")
        _choice(self.controller, VARIANTS, "observer_loop.controller")
        _choice(self.gains, GAIN_LABELS, "observer_loop.gains")


@dataclass(frozen=True)
class SensitivitySpec:
    """Sensitivity functions at one point, one curve per controller."""

    point: str = "tau_y"
    controllers: tuple = ("baseline", "dob")

    def __post_init__(self) -> None:
        _choice(self.point, tuple(ANALYSIS_POINTS), "sensitivity.point")
        object.__setattr__(self, "controllers",
                           _choices(self.controllers, VARIANTS, "sensitivity.controllers"))


@dataclass(frozen=True)
class RobustnessSpec:
    """The (inertia ratio, observer bandwidth) robustness map of one axis."""

    axis: str = "pitch"
    ratios: int = 41
    bandwidths: int = 41
    ratio_range: tuple = (0.2, 5.0)
    bandwidth_range: tuple = (0.3, 300.0)
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        _choice(self.axis, ("roll", "pitch", "yaw"), "robustness.axis")
        _count(self.ratios, "robustness.ratios", 2, 400)
        _count(self.bandwidths, "robustness.bandwidths", 2, 400)
        object.__setattr__(self, "ratio_range", _range(self.ratio_range,
                                                       "robustness.ratio_range"))
        object.__setattr__(self, "bandwidth_range", _range(self.bandwidth_range,
                                                           "robustness.bandwidth_range"))
        if _number(self.delay_s, "robustness.delay_s") < 0:
            raise ValueError(f"robustness.delay_s = {self.delay_s!r}: must be >= 0")


@dataclass(frozen=True)
class ScenarioSpec:
    """One nonlinear scenario, run once per controller."""

    name: str = "hover-arm"
    controllers: tuple = ("baseline", "dob")
    duration: float | None = None
    signals: tuple = ("x", "y", "z", "theta", "phi")

    def __post_init__(self) -> None:
        _choice(self.name, scenario_names(), "scenarios.name")
        object.__setattr__(self, "signals",
                           _choices(self.signals, SIGNALS, "scenarios.signals"))
        object.__setattr__(self, "controllers",
                           _choices(self.controllers, VARIANTS, "scenarios.controllers"))
        if self.duration is not None:
            _positive(self.duration, "scenarios.duration")
            object.__setattr__(self, "duration", float(self.duration))

    @property
    def run_duration(self) -> float:
        """The duration simulated [s]: this one's, else the scenario's own."""
        return self.duration if self.duration is not None else load_scenario(self.name).duration


@dataclass(frozen=True)
class Table5Spec:
    """Whether the Table 5 comparison is rendered, and with the open-choice reruns."""

    include: bool = True
    alternatives: bool = True

    def __post_init__(self) -> None:
        _flag(self.include, "table5.include")
        _flag(self.alternatives, "table5.alternatives")


@dataclass(frozen=True)
class RealismSpec:
    """The realism study of the optional ``realism`` section (docs/realism.md, section 5).

    ``study`` names a study saved by ``qarm-ctrl realism --json`` to render instead of
    computing one (relative paths from the working directory); otherwise the study runs
    on the report's design with this ``duration`` of ``hover-arm`` (the scenario's 200 s
    when absent), the observer bandwidth search if ``bandwidth``, and the margins at
    ``points``.
    """

    duration: float | None = None
    bandwidth: bool = True
    points: tuple = ("tau_x", "tau_y", "tau_z")
    study: str = ""

    def __post_init__(self) -> None:
        if self.duration is not None:
            object.__setattr__(self, "duration", _positive(self.duration,
                                                           "realism.duration"))
        _flag(self.bandwidth, "realism.bandwidth")
        object.__setattr__(self, "points", _choices(self.points, tuple(ANALYSIS_POINTS),
                                                    "realism.points"))
        if not isinstance(self.study, str):
            raise ValueError(f"realism.study = {self.study!r}: must be a file name (or "
                             "\"\" to compute the study)")


@dataclass(frozen=True)
class MPCSpec:
    """The optional ``mpc`` section (docs/mpc.md, section 11): PID, PID + DOB, MPC and
    offset-free MPC on the report's design's vehicle, with its ``[mpc]`` settings.

    ``scenarios`` are flown for ``duration`` seconds each (the scenario's own when
    absent); the margins are the worst over ``arm_angles_deg``; ``campaigns`` names
    campaign result folders (``qarm-ctrl campaign``, relative to the working directory)
    whose yields are shown; ``realistic`` names design files (relative to the working
    directory, each checked to exist here; e.g.
    ``designs/realistic-hover.toml`` and ``designs/mpc-realistic-hover.toml``), each
    flown with its own controller, vehicle, sensors and estimators on
    ``realistic_scenario`` (docs/mpc.md, section 13).
    """

    scenarios: tuple = ("hover-arm", "force-track")
    duration: float | None = None
    arm_angles_deg: tuple = (-90.0, 0.0, 90.0)
    campaigns: tuple = ()
    realistic: tuple = ()
    realistic_scenario: str = "realistic-hover"

    def __post_init__(self) -> None:
        if not isinstance(self.realistic_scenario, str) or not self.realistic_scenario:
            raise ValueError(f"mpc.realistic_scenario = {self.realistic_scenario!r}: must be "
                             "a scenario name")
        for key in ("scenarios", "campaigns", "realistic"):
            v = getattr(self, key)
            if isinstance(v, str) or not all(isinstance(x, str) and x for x in v):
                raise ValueError(f"mpc.{key} = {v!r}: must be a list of names")
            object.__setattr__(self, key, tuple(v))
        if not self.scenarios:
            raise ValueError("mpc.scenarios = []: need at least one scenario")
        missing = [f for f in self.realistic if not Path(f).is_file()]
        if missing:
            raise ValueError(f"mpc.realistic: no design file {missing} (paths relative to "
                             f"the working directory {str(Path.cwd())!r})")
        if self.duration is not None:
            object.__setattr__(self, "duration", _positive(self.duration, "mpc.duration"))
        a = self.arm_angles_deg
        ok = (not isinstance(a, str) and len(a) > 0
              and all(isinstance(x, int | float) and not isinstance(x, bool)
                      and math.isfinite(x) for x in a))
        if not ok:
            raise ValueError(f"mpc.arm_angles_deg = {a!r}: must be a list of finite angles "
                             "[deg]")
        object.__setattr__(self, "arm_angles_deg", tuple(float(x) for x in a))


@dataclass(frozen=True)
class OutputSpec:
    """File names of the outputs (written into ``build_report``'s ``out_dir``)."""

    html: str = "report.html"
    pdf: str = "report.pdf"
    json: str = "report.json"

    def __post_init__(self) -> None:
        _filename(self.html, "output.html", ".html")
        _filename(self.pdf, "output.pdf", ".pdf")
        _filename(self.json, "output.json", ".json")
        if len({self.html, self.pdf, self.json}) != 3:
            raise ValueError("output: html, pdf and json must be different file names")


_TABLES = {
    "requirements": Requirements, "margins": MarginSpec, "observer_loop": ObserverLoopSpec,
    "sensitivity": SensitivitySpec, "robustness": RobustnessSpec, "table5": Table5Spec,
    "realism": RealismSpec, "mpc": MPCSpec, "output": OutputSpec,
}
_TOP = ("title", "description", "sections", *_TABLES, "scenarios")


def _table(cls, data: Any, where: str, defaults=None):
    """Build a section dataclass from a TOML table, unknown keys refused by name."""
    if not isinstance(data, dict):
        raise ValueError(f"{where} = {data!r}: must be a table")
    if cls is Requirements:  # the package's one reading of a [requirements] table
        base = defaults.to_dict() if defaults is not None else {}
        return Requirements.from_dict({**base, **data}, source=f"[{where}]")
    allowed = [f.name for f in dataclasses.fields(cls)]
    for key in data:
        if key not in allowed:
            raise ValueError(f"unknown key {where}.{key!r}; allowed keys in [{where}]: "
                             + ", ".join(allowed))
    base = dataclasses.asdict(defaults) if defaults is not None else {}
    values = {**base, **data}
    try:
        return cls(**values)
    except TypeError as exc:  # pragma: no cover - keys are checked above
        raise ValueError(f"[{where}]: {exc}") from None


@dataclass(frozen=True)
class ReportDefinition:
    """Everything a design report renders, validated.

    Build it with :meth:`from_toml` / :meth:`from_toml_string` (absent keys keep the
    paper-reproduction defaults) or :meth:`default`.

    Examples
    --------
    >>> d = ReportDefinition.from_toml_string('[requirements]\\nphase_margin_deg = 50.0')
    >>> d.requirements.phase_margin_deg, d.requirements.gain_margin_db
    (50.0, 6.0)
    >>> ReportDefinition.from_toml_string('[margins]\\nfoo = 1')
    Traceback (most recent call last):
    ...
    ValueError: <string>: unknown key margins.'foo'; allowed keys in [margins]: gains, \
controllers, derivatives, q1_deg, points
    """

    title: str = "qarm_ctrl design report"
    description: str = ""
    sections: tuple = DEFAULT_SECTIONS
    requirements: Requirements = field(default_factory=Requirements)
    margins: MarginSpec = field(default_factory=MarginSpec)
    observer_loop: ObserverLoopSpec = field(default_factory=ObserverLoopSpec)
    sensitivity: SensitivitySpec = field(default_factory=SensitivitySpec)
    robustness: RobustnessSpec = field(default_factory=RobustnessSpec)
    scenarios: tuple = ()
    table5: Table5Spec = field(default_factory=Table5Spec)
    realism: RealismSpec = field(default_factory=RealismSpec)
    mpc: MPCSpec = field(default_factory=MPCSpec)
    output: OutputSpec = field(default_factory=OutputSpec)
    source: str = field(default="<default>", compare=False)

    def __post_init__(self) -> None:
        _text(self.title, "title")
        if not isinstance(self.description, str):
            raise ValueError(f"description = {self.description!r}: must be a string")
        chosen = _choices(self.sections, SECTION_KEYS, "sections")
        # Rendered in report order whatever order the list has.
        object.__setattr__(self, "sections", tuple(k for k in SECTION_KEYS if k in chosen))
        for s in self.scenarios:
            if not isinstance(s, ScenarioSpec):
                raise ValueError(f"scenarios: {s!r} is not a ScenarioSpec")

    @classmethod
    def default(cls) -> ReportDefinition:
        """The paper-reproduction report (:data:`PAPER_REPRODUCTION_TOML`)."""
        return cls._from_data(tomllib.loads(PAPER_REPRODUCTION_TOML), "<paper-reproduction>",
                              base=cls())

    @classmethod
    def from_toml(cls, path: str | Path) -> ReportDefinition:
        """Read a definition file; absent keys keep the paper-reproduction defaults."""
        return cls.from_toml_string(read_text(path, "report definition"), source=str(path))

    @classmethod
    def from_toml_string(cls, text: str, *, source: str = "<string>") -> ReportDefinition:
        """Like :meth:`from_toml`, from TOML text."""
        return cls._from_data(parse(text, source), source, base=cls.default())

    @classmethod
    def _from_data(cls, data: dict, source: str, *, base: ReportDefinition) -> ReportDefinition:
        try:
            for key in data:
                if key not in _TOP:
                    raise ValueError(f"unknown key {key!r}; allowed top-level keys: "
                                     + ", ".join(_TOP))
            values: dict[str, Any] = {}
            for key in ("title", "description", "sections"):
                values[key] = data.get(key, getattr(base, key))
            for key, spec in _TABLES.items():
                values[key] = _table(spec, data.get(key, {}), key, getattr(base, key))
            if "scenarios" in data:
                runs = data["scenarios"]
                if not isinstance(runs, list):
                    raise ValueError("scenarios: must be an array of tables [[scenarios]]")
                values["scenarios"] = tuple(_table(ScenarioSpec, r, "scenarios") for r in runs)
            else:
                values["scenarios"] = base.scenarios
            return cls(**values, source=source)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None
