"""A design as one value: the vehicle, the controller, its requirements and where it is judged.

:class:`Design` is what the analysis, the simulation, the report and the command line
take: ``design.margins("tau_y")``, ``design.simulate("hover-arm")``,
``design.report()``.  It reads and writes one TOML file (``designs/*.toml`` ship the
paper's two designs) and changes by dotted keys (``design.replace("gains.g_2", 10.0)``).
See ``docs/design.md`` for the file format, key by key.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from qarm_ctrl._toml import parse, read_text
from qarm_ctrl.controller.config import VARIANTS, ControllerConfig
from qarm_ctrl.controller.digital import DIGITAL_KEYS, DigitalConfig
from qarm_ctrl.mpc.config import MPCConfig
from qarm_ctrl.params import GAIN_PRESETS, ControllerGains, QuadArmParams, gains_preset
from qarm_ctrl.requirements import Requirements
from qarm_ctrl.sensing.config import ESTIMATOR_KEYS, EstimatorConfig
from qarm_ctrl.sensing.sensors import SENSOR_KEYS, SensorSuite

if TYPE_CHECKING:  # pragma: no cover
    import control

    from qarm_ctrl.analysis.margins import LoopMargins
    from qarm_ctrl.analysis.robustness import RobustnessMap
    from qarm_ctrl.analysis.sensitivity import LoopSensitivity
    from qarm_ctrl.analysis.survey import MarginSurvey, WorstCase
    from qarm_ctrl.report.build import ReportOutput
    from qarm_ctrl.simulation.result import SimulationResult

__all__ = ["Design", "DesignCheck", "DEFAULT_ARM_ANGLES_DEG", "NOMINAL_Q1", "CONTROLLERS",
           "resolve_design"]

#: The arm angle of the analysis when none is given [rad]: hanging straight down, the
#: pose both of the paper's scenarios start in and the observer's design point.
NOMINAL_Q1 = -math.pi / 2
#: The arm's whole range, every 15 degrees: the angles a design is judged at by default
#: (``hover-arm`` turns the arm through all of them).
DEFAULT_ARM_ANGLES_DEG = tuple(float(a) for a in range(-180, 180, 15))

#: The controllers a design can have: the paper's PID variants
#: (:data:`~qarm_ctrl.controller.config.VARIANTS`) and ``"mpc"``, the linear MPC of the
#: whole cascade (docs/mpc.md), whose settings are the ``[mpc]`` table (:attr:`Design.mpc`).
CONTROLLERS = VARIANTS + ("mpc",)

_TOP = ("name", "description", "controller", "arm_angles_deg")
_SECTIONS = ("params", "gains", "config", "requirements", "digital", "mpc", "sensors",
             "estimators")
#: Keys of a file that start from a preset; not values of the design (not in keys()).
_PRESET_KEYS = ("preset", "position.preset")

# ControllerConfig fields: (TOML type check, unit, meaning) for the file and its errors.
_CONFIG_DOC = {
    "derivative": ("-", "attitude-PID derivative on the 'error' (filtered command "
                        "derivative minus the gyro rate) or the 'measurement' "
                        "(docs/assumptions.md §14)"),
    "derivative_filter": ("s", "time constant of the command-derivative filter "
                               "(derivative = 'error' only)"),
    "command_mass": ("-", "mass in the thrust command T_d: 'total' or 'quadrotor' "
                          "(docs/assumptions.md §10)"),
    "observer_measurement": ("-", "the observer inverts the body 'rate' (gyro) or the "
                                  "Euler 'angle' (docs/assumptions.md §11)"),
    "q_order": ("-", "order of the observer's Q filter"),
    "q_relative_degree": ("-", "relative degree of Q (absent: equal to q_order)"),
    "nominal_inertia": ("kg m^2", "observer's nominal inertias [roll, pitch, yaw] "
                                  "(absent: the bare quadrotor's I_x, I_y, I_z)"),
    "design_q1": ("rad", "arm angle at which the feed-forward's G_d is derived"),
}
_REQUIREMENT_DOC = {
    "gain_margin_db": ("dB", "gain-increase margin >= this"),
    "gain_reduction_margin_db": ("dB", "gain-reduction margin <= this ('off': report only)"),
    "phase_margin_deg": ("deg", "|phase margin| >= this"),
    "max_sensitivity": ("-", "peak sensitivity Ms <= this"),
    "delay_margin_s": ("s", "delay margin >= this"),
}
_PAPER = {
    "hover": dict(name="paper-hover", gains="paper-hover", controller="dob",
                  description="The reference paper's hover design: Table 2 vehicle, Table 3 "
                              "gains, PID + disturbance observer (scenario 1)."),
    "force": dict(name="paper-force", gains="paper-force", controller="dob+feedforward",
                  description="The reference paper's force design: Table 2 vehicle, Table 4 "
                              "gains, PID + disturbance observer + force feed-forward "
                              "(scenario 2)."),
}


def _fields(cls) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def _allowed(section: str) -> tuple[str, ...]:
    return {"params": _fields(QuadArmParams), "gains": ("preset",) + _fields(ControllerGains),
            "config": _fields(ControllerConfig), "requirements": _fields(Requirements),
            "digital": DIGITAL_KEYS, "mpc": _fields(MPCConfig), "sensors": _sensor_keys(),
            "estimators": ESTIMATOR_KEYS}[section]


def _sensor_keys() -> tuple[str, ...]:
    """The ``[sensors]`` table's keys: ``seed``, ``<sensor>.<field>``, ``position.preset``."""
    keys = ["seed"]
    for name, cls in SENSOR_KEYS.items():
        if name == "position":
            keys.append("position.preset")
        keys += [f"{name}.{f.name}" for f in dataclasses.fields(cls)]
    return tuple(keys)


def _unknown(key: str, allowed: Iterable[str], source: str) -> ValueError:
    """The error for an unknown key: the closest allowed ones, and the keys of its section."""
    import difflib

    allowed = list(allowed)
    section = key.partition(".")[0] + "."
    near = difflib.get_close_matches(key, allowed, n=3, cutoff=0.6)
    same = [a for a in allowed if a.startswith(section)] if "." in key else []
    if same:
        listed = f"allowed in [{section[:-1]}]: {', '.join(same)}"
    else:
        listed = "allowed: " + ", ".join(dict.fromkeys(
            a.partition(".")[0] + (".*" if "." in a else "") for a in allowed))
    hint = f" (did you mean {' or '.join(map(repr, near))}?)" if near else ""
    return ValueError(f"{source}: unknown key {key!r}{hint}; {listed}")


def _all_keys() -> tuple[str, ...]:
    return _TOP + tuple(f"{s}.{k}" for s in _SECTIONS for k in _allowed(s)
                        if k not in _PRESET_KEYS)


def _leaves(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested table (sub-tables or dotted keys) as ``{"a.b": value}``."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        if isinstance(v, Mapping):
            out.update(_leaves(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _nest(leaves: Mapping[str, Any]) -> dict[str, Any]:
    """``{"a.b": value}`` as nested dicts (the inverse of :func:`_leaves`)."""
    out: dict[str, Any] = {}
    for key, v in leaves.items():
        *heads, last = key.split(".")
        node = out
        for h in heads:
            node = node.setdefault(h, {})
        node[last] = v
    return out


def _sensor_field(name: str):
    """The dataclass field behind a ``[sensors]`` key ``<sensor>.<field>``."""
    sensor, _, fname = name.partition(".")
    return next(f for f in dataclasses.fields(SENSOR_KEYS[sensor]) if f.name == fname)


_ESTIMATOR_DOC = {
    "attitude.tilt_bandwidth": ("rad/s", "complementary filter's roll/pitch crossover"),
    "attitude.yaw_bandwidth": ("rad/s", "complementary filter's yaw crossover"),
    "attitude.damping": ("-", "complementary filter's damping ratio"),
    "position.estimate_bias": ("-", "the position Kalman filter estimates the "
                                    "accelerometer bias"),
}


# -- ControllerConfig and Requirements as TOML tables ----------------------------------------

def _config_from_dict(values: Mapping[str, Any], source: str) -> ControllerConfig:
    allowed = _fields(ControllerConfig)
    for k in values:
        if k not in allowed:
            raise _unknown(f"config.{k}", [f"config.{a}" for a in allowed], source)
    v = dict(values)
    for k in ("q_order", "q_relative_degree"):
        if k in v and (isinstance(v[k], bool) or not isinstance(v[k], int) or v[k] < 1):
            raise ValueError(f"{source}: config.{k} = {v[k]!r}: must be an integer >= 1")
    if "q_relative_degree" in v and v["q_relative_degree"] > v.get("q_order", 1):
        raise ValueError(f"{source}: config.q_relative_degree = {v['q_relative_degree']!r}: "
                         f"must be <= config.q_order = {v.get('q_order', 1)!r}")
    for k in ("derivative_filter", "design_q1"):
        if k in v and (isinstance(v[k], bool) or not isinstance(v[k], int | float)):
            raise ValueError(f"{source}: config.{k} = {v[k]!r}: must be a number "
                             f"[{_CONFIG_DOC[k][0]}]")
        if k in v:
            v[k] = float(v[k])
    if "nominal_inertia" in v and v["nominal_inertia"] is not None:
        J = v["nominal_inertia"]
        ok = (isinstance(J, list | tuple) and len(J) == 3
              and all(isinstance(j, int | float) and not isinstance(j, bool)
                      and math.isfinite(j) and j > 0 for j in J))
        if not ok:
            raise ValueError(f"{source}: config.nominal_inertia = {J!r}: must be three "
                             "positive inertias [roll, pitch, yaw] in kg m^2")
        v["nominal_inertia"] = tuple(float(j) for j in J)
    try:
        return ControllerConfig(**v)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{source}: {exc}") from None


def _mpc_from_dict(values: Mapping[str, Any], source: str) -> MPCConfig:
    allowed = _fields(MPCConfig)
    for k in values:
        if k not in allowed:
            raise _unknown(f"mpc.{k}", [f"mpc.{a}" for a in allowed], source)
    try:
        return MPCConfig(**dict(values))
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{source}: " + str(exc).replace("MPCConfig.", "mpc.")) from None


def _check_mpc_hover(params: QuadArmParams, mpc: MPCConfig, source: str) -> None:
    """The ``[mpc]`` table's rotor limits must admit the hover trim at its ``q1``
    (a ValueError naming ``mpc.omega_min`` or ``mpc.omega_max``)."""
    if not mpc.rotor_constraints:
        return
    from qarm_ctrl.mpc.model import prediction_model

    model = prediction_model(params, q1=mpc.q1, sample_time=mpc.sample_time)
    try:
        model.rotor_limits(mpc.omega_min, mpc.omega_max, q1_key="mpc.q1")
    except ValueError as exc:
        raise ValueError(f"{source}: " + str(exc).replace("MPCConfig.", "mpc.")) from None


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")  # pragma: no cover


def _line(key: str, value: Any, unit: str, doc: str) -> str:
    text = f"{key} = {_toml_value(value)}"
    return f"{text:<40} # [{unit}] {doc}" if unit else f"{text:<40} # {doc}"


# -- the design ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Design:
    """A control design: vehicle, controller, requirements, and the arm angles it is judged at.

    A frozen value (like python-control's ``OperatingPoint``): analysis and simulation
    take it; :meth:`replace` returns a new, validated design.

    Attributes
    ----------
    name : str
        Short name (used in file names and report titles).
    description : str
        One paragraph for the report.
    params : QuadArmParams
        The vehicle (paper, Table 2, by default).
    gains : ControllerGains
        PID, observer and feed-forward gains (paper, Table 3, by default).
    config : ControllerConfig
        Structural choices of the controller (derivative placement, Q order, nominal
        model, ...).
    controller : {"baseline", "dob", "feedforward", "dob+feedforward", "mpc"}
        Which of the observer and the feed-forward are active, or ``"mpc"``: the linear
        MPC of the whole cascade (docs/mpc.md) with the settings :attr:`mpc`, in place of
        the PID; :meth:`simulate` runs it, :meth:`margins` and :meth:`survey` give its
        unconstrained LTI law's margins (the law the QP reduces to when no limit binds).
    requirements : Requirements
        Stability-margin requirements at every analysis point.
    arm_angles_deg : tuple of float
        Arm angles the design is judged at [deg]; the arm's whole range every 15
        degrees by default (:data:`DEFAULT_ARM_ANGLES_DEG`).
    digital : DigitalConfig
        The digital controller: rate groups, computation delay, what it reads (the
        ``[digital]`` table); the default is the paper's continuous-time controller
        reading the true state, and a design file without the table has it.
    mpc : MPCConfig
        The MPC's settings (the ``[mpc]`` table: horizon, weights, limits, disturbance
        model, solver); used when :attr:`controller` is ``"mpc"``, kept otherwise (so a
        campaign can switch a design's controller to the MPC).
    sensors : SensorSuite
        The sensors (the ``[sensors]`` table, dotted keys ``sensors.gyro.noise_density``;
        docs/sensing.md); today's default suite when the table is absent.  They enter
        the controller's loop only with ``digital.estimation = "estimators"``.
    estimators : EstimatorConfig
        The complementary filter's and the position Kalman filter's settings (the
        ``[estimators]`` table, ``estimators.attitude.tilt_bandwidth``, ...).
    sources : mapping of str to str
        Where values that differ from the paper came from, by dotted key (a file name,
        ``"--set"``, ``"Design.replace()"``); not part of the design's value (equality
        ignores it).  :meth:`source_of` reads it.

    Examples
    --------
    >>> d = Design.paper("hover")
    >>> d.controller, d.gains.g_2
    ('dob', 3.0)
    >>> d.replace("gains.g_2", 10.0).gains.g_2
    10.0
    >>> d.replace("gains.kp_tehta", 1.0)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: Design.replace(): unknown key 'gains.kp_tehta' (did you mean 'gains.kp_theta'...
    """

    name: str = "paper-hover"
    description: str = ""
    params: QuadArmParams = field(default_factory=QuadArmParams)
    gains: ControllerGains = field(default_factory=lambda: gains_preset("paper-hover"))
    config: ControllerConfig = field(default_factory=ControllerConfig)
    controller: str = "dob"
    requirements: Requirements = field(default_factory=Requirements)
    arm_angles_deg: tuple[float, ...] = DEFAULT_ARM_ANGLES_DEG
    digital: DigitalConfig = field(default_factory=DigitalConfig)
    mpc: MPCConfig = field(default_factory=MPCConfig)
    sensors: SensorSuite = field(default_factory=SensorSuite)
    estimators: EstimatorConfig = field(default_factory=EstimatorConfig)
    sources: Mapping[str, str] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        for attr, cls in (("params", QuadArmParams), ("gains", ControllerGains),
                          ("config", ControllerConfig), ("requirements", Requirements),
                          ("digital", DigitalConfig), ("mpc", MPCConfig),
                          ("sensors", SensorSuite), ("estimators", EstimatorConfig)):
            if not isinstance(getattr(self, attr), cls):
                raise ValueError(f"Design.{attr} = {getattr(self, attr)!r}: must be a "
                                 f"{cls.__name__}")
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"Design.name = {self.name!r}: must be a non-empty string")
        if not isinstance(self.description, str):
            raise ValueError(f"Design.description = {self.description!r}: must be a string")
        if self.controller not in CONTROLLERS:
            raise ValueError(f"Design.controller = {self.controller!r}: must be one of "
                             f"{', '.join(CONTROLLERS)}")
        if self.controller == "mpc":
            _check_mpc_hover(self.params, self.mpc, "Design")
            changed = [k for k in DIGITAL_KEYS if k != "estimation" and
                       getattr(self.digital, k) != getattr(DigitalConfig(), k)]
            if changed:
                raise ValueError(
                    f"digital.{changed[0]} = {getattr(self.digital, changed[0])!r}: an MPC "
                    "design (controller = 'mpc') takes only digital.estimation from the "
                    "[digital] table: its rate is mpc.sample_time, its delay the run's "
                    "computation_delay (docs/mpc.md)")
        angles = self.arm_angles_deg
        if isinstance(angles, str) or not isinstance(angles, Iterable):
            raise ValueError(f"Design.arm_angles_deg = {angles!r}: must be a list of angles "
                             "[deg]")
        try:
            angles = tuple(float(a) for a in angles)
        except (TypeError, ValueError):
            raise ValueError(f"Design.arm_angles_deg = {self.arm_angles_deg!r}: must be "
                             "numbers [deg]") from None
        if not angles or not all(math.isfinite(a) for a in angles):
            raise ValueError(f"Design.arm_angles_deg = {self.arm_angles_deg!r}: must be at "
                             "least one finite angle [deg]")
        object.__setattr__(self, "arm_angles_deg", angles)
        object.__setattr__(self, "sources", dict(self.sources))
        if self.digital.uses_estimators:
            # every sampled part steps on the IMU's clock: the rates and the fix's
            # latency must be whole base ticks (names the key that is not)
            self.digital.base_rate(self.sensors)

    # -- construction ----------------------------------------------------------------------
    @classmethod
    def paper(cls, which: str = "hover") -> Design:
        """The reference paper's design.

        Parameters
        ----------
        which : {"hover", "force"}
            ``"hover"``: Tables 2, 3, PID + observer (scenario 1); ``"force"``: Tables 2,
            4, PID + observer + feed-forward (scenario 2).

        Raises
        ------
        ValueError
            For another name.
        """
        if which not in _PAPER:
            raise ValueError(f"Design.paper({which!r}): must be one of "
                             f"{', '.join(map(repr, _PAPER))}")
        spec = _PAPER[which]
        gains = gains_preset(spec["gains"])
        table3 = gains_preset("paper-hover")
        sources = {f"gains.{k}": "Table 4" for k, v in gains.to_dict().items()
                   if v != getattr(table3, k)}
        return cls(name=spec["name"], description=spec["description"], gains=gains,
                   controller=spec["controller"], sources=sources)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "input") -> Design:
        """Build from the nested mapping of a design file (absent keys keep the paper's
        values; ``[gains] preset = "paper-force"`` starts from a preset).

        Parameters
        ----------
        data : mapping
            Top-level keys and the tables ``params``, ``gains``, ``config``, ``digital``,
            ``sensors``, ``estimators``,
            ``requirements`` (see ``docs/design.md``).
        source : str
            Where the data came from, for error messages (a file name).

        Raises
        ------
        ValueError
            Naming the dotted key, for an unknown key (with the allowed ones) or a bad
            value.
        """
        for k, v in data.items():
            if k not in _TOP + _SECTIONS:
                raise _unknown(k, _TOP + _SECTIONS, source)
            if k in _SECTIONS and not isinstance(v, Mapping):
                raise ValueError(f"{source}: {k!r} must be a table ([{k}])")
            if k not in _SECTIONS and isinstance(v, Mapping):
                raise ValueError(f"{source}: {k!r} is a value, not a table")
        params_d = dict(data.get("params", {}))
        gains_d = dict(data.get("gains", {}))
        for k in params_d:
            if k not in _allowed("params"):
                raise _unknown(f"params.{k}", [f"params.{a}" for a in _allowed("params")],
                               source)
        for k in gains_d:
            if k not in _allowed("gains"):
                raise _unknown(f"gains.{k}", [f"gains.{a}" for a in _allowed("gains")],
                               source)
        preset = gains_d.pop("preset", "paper-hover")
        if preset not in GAIN_PRESETS:
            raise ValueError(f"{source}: gains.preset = {preset!r}: must be one of "
                             f"{', '.join(GAIN_PRESETS)}")
        try:
            params = QuadArmParams.from_dict(params_d, source=source)
            gains = ControllerGains.from_dict({**gains_preset(preset).to_dict(), **gains_d},
                                              source=source)
        except ValueError as exc:
            raise ValueError(str(exc).replace("QuadArmParams.", "params.")
                             .replace("ControllerGains.", "gains.")) from None
        config = _config_from_dict(data.get("config", {}), source)
        requirements = Requirements.from_dict(data.get("requirements", {}), source=source)
        digital = DigitalConfig.from_dict(data.get("digital", {}), source=source)
        mpc = _mpc_from_dict(data.get("mpc", {}), source)
        sensors = SensorSuite.from_dict(data.get("sensors", {}), source=source)
        estimators = EstimatorConfig.from_dict(data.get("estimators", {}), source=source)
        top = {k: data[k] for k in _TOP if k in data}
        sources = {f"{s}.{k.removeprefix(s + '.')}": source for s in _SECTIONS
                   for k in (_leaves(data.get(s, {})) if s in ("sensors", "estimators")
                             else data.get(s, {})) if k not in _PRESET_KEYS}
        position = _leaves(data.get("sensors", {})).get("position.preset")
        if isinstance(position, str):
            for k in (f.name for f in dataclasses.fields(type(sensors.position))):
                key = f"sensors.position.{k}"
                if key not in sources and getattr(sensors.position, k) != getattr(
                        SensorSuite().position, k):
                    sources[key] = f"preset {position!r}"
        sources.update({k: source for k in top})
        if preset != "paper-hover":
            table3, chosen = gains_preset("paper-hover"), gains_preset(preset)
            for k, v in chosen.to_dict().items():
                if v != getattr(table3, k) and k not in gains_d:
                    sources[f"gains.{k}"] = f"preset {preset!r}"
        try:
            return cls(params=params, gains=gains, config=config,
                       requirements=requirements, digital=digital, mpc=mpc, sensors=sensors,
                       estimators=estimators, sources=sources, **top)
        except ValueError as exc:
            raise ValueError(f"{source}: {str(exc).removeprefix('Design: ')}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> Design:
        """Read a design file (see ``docs/design.md``).

        Parameters
        ----------
        path : str or Path

        Raises
        ------
        ValueError
            If the file cannot be read, is not TOML, or holds an unknown key or a bad
            value (the message names the file and the dotted key).
        """
        return cls.from_toml_string(read_text(path, "design file"), source=str(path))

    @classmethod
    def from_toml_string(cls, text: str, *, source: str = "<string>") -> Design:
        """Like :meth:`from_toml`, from TOML text.

        Parameters
        ----------
        text : str
        source : str
            Named in error messages.
        """
        return cls.from_dict(parse(text, source), source=source)

    def to_dict(self) -> dict[str, Any]:
        """The nested mapping of the design file (every value explicit; the ``digital``,
        ``sensors`` and ``estimators`` tables only when they are not the defaults, so
        that the paper's designs map, and write, exactly as before they existed)."""
        config = {}
        for f in dataclasses.fields(self.config):
            v = getattr(self.config, f.name)
            if v is not None:
                config[f.name] = list(v) if isinstance(v, tuple) else v
        requirements = self.requirements.to_dict()
        return {"name": self.name, "description": self.description,
                "controller": self.controller, "arm_angles_deg": list(self.arm_angles_deg),
                "params": self.params.to_dict(), "gains": self.gains.to_dict(),
                "config": config, "requirements": requirements,
                **({"digital": self.digital.to_dict()} if self.digital != DigitalConfig()
                   else {}),
                **({"mpc": self.mpc.to_dict()} if self._has_mpc_table() else {}),
                **({"sensors": self.sensors.to_dict()} if self.sensors != SensorSuite()
                   else {}),
                **({"estimators": self.estimators.to_dict()}
                   if self.estimators != EstimatorConfig() else {})}

    def _has_mpc_table(self) -> bool:
        return self.controller == "mpc" or self.mpc != MPCConfig()

    def to_toml(self) -> str:
        """The design file: every value, each commented with its unit and meaning.

        ``Design.from_toml_string(d.to_toml()) == d`` for every design ``d``.
        """
        out = [
            f"# qarm_ctrl design {self.name!r}. Every key is optional: an absent key keeps the",
            "# paper's value (Table 2 vehicle, Table 3 gains). See docs/design.md.",
            _line("name", self.name, "", "short name: file names, report titles"),
            _line("description", self.description, "", "one paragraph for the report"),
            _line("controller", self.controller, "",
                  "baseline | dob | feedforward | dob+feedforward | mpc"),
            _line("arm_angles_deg", list(self.arm_angles_deg), "deg",
                  "arm angles the design is judged at"),
            "",
            "[params]  # the vehicle: QuadArmParams",
        ]
        for f in dataclasses.fields(self.params):
            out.append(_line(f.name, getattr(self.params, f.name), f.metadata["unit"],
                             f"{f.metadata['doc']} ({self.source_of('params.' + f.name)})"))
        out += ["", "[gains]  # ControllerGains; 'preset = \"paper-force\"' starts from Table 4"]
        for f in dataclasses.fields(self.gains):
            out.append(_line(f.name, getattr(self.gains, f.name), f.metadata["unit"],
                             f"{f.metadata['doc']} ({self.source_of('gains.' + f.name)})"))
        out += ["", "[config]  # ControllerConfig: structure where the paper is silent"]
        for f in dataclasses.fields(self.config):
            v = getattr(self.config, f.name)
            unit, doc = _CONFIG_DOC[f.name]
            if v is None:
                out.append(f"# {f.name} = ...{'':<28} # [{unit}] {doc}")
            else:
                out.append(_line(f.name, list(v) if isinstance(v, tuple) else v, unit, doc))
        out += ["", "[requirements]  # at every analysis point and arm angle"]
        for k, v in self.to_dict()["requirements"].items():
            unit, doc = _REQUIREMENT_DOC[k]
            out.append(_line(k, v, unit, doc))
        if self.digital != DigitalConfig():
            out += ["", "[digital]  # DigitalConfig: the sampled controller (absent: continuous "
                        "time, the paper's)"]
            for k, v in self.digital.to_dict().items():
                unit, doc = DigitalConfig.describe(k)
                out.append(_line(k, v, unit, doc))
        if self._has_mpc_table():
            out += ["", "[mpc]  # MPCConfig: the linear MPC (controller = \"mpc\"; docs/mpc.md)"]
            for k, v in self.mpc.to_dict().items():
                unit, doc = MPCConfig.describe(k)
                out.append(_line(k, v, unit, doc))
        if self.sensors != SensorSuite():
            out += ["", "[sensors]  # SensorSuite: the sensors (absent: the default suite, "
                        "docs/sensing.md)"]
            out.append(_line("seed", self.sensors.seed, "", "seed of every sensor's errors"))
            for key in _allowed("sensors"):
                if key in _PRESET_KEYS or key == "seed":
                    continue
                f = _sensor_field(key)
                sensor = getattr(self.sensors, key.partition(".")[0])
                out.append(_line(key, getattr(sensor, f.name), f.metadata["unit"],
                                 f"{f.metadata['doc']} ({self.source_of('sensors.' + key)})"))
        if self.estimators != EstimatorConfig():
            out += ["", "[estimators]  # EstimatorConfig: the state estimators (absent: the "
                        "defaults, docs/sensing.md)"]
            for key in ESTIMATOR_KEYS:
                unit, doc = _ESTIMATOR_DOC[key]
                out.append(_line(key, self.get("estimators." + key), unit, doc))
        return "\n".join(out) + "\n"

    def write_toml(self, path: str | Path) -> Path:
        """Write :meth:`to_toml` to ``path`` atomically (a temporary file, then a rename).

        Parameters
        ----------
        path : str or Path
            The file; its folder must exist.  Created with the user's umask.
        """
        from qarm_ctrl._io import write_text_atomic

        return write_text_atomic(path, self.to_toml())

    # -- dotted keys -----------------------------------------------------------------------
    @staticmethod
    def keys() -> tuple[str, ...]:
        """Every dotted key a design has (``"gains.g_2"``, ``"params.m_2"``, ``"name"``, ...)."""
        return _all_keys()

    def get(self, key: str) -> Any:
        """The value at a dotted key.

        Parameters
        ----------
        key : str
            ``"gains.g_2"``, ``"params.m_2"``, ``"controller"``, ... (:meth:`keys`).

        Raises
        ------
        ValueError
            For an unknown key.
        """
        section, _, name = key.partition(".")
        if not name and section in _TOP:
            return getattr(self, section)
        if section in _SECTIONS and name in _allowed(section) and name not in _PRESET_KEYS:
            if section == "sensors" and name != "seed":
                sensor, _, fname = name.partition(".")
                return getattr(getattr(self.sensors, sensor), fname)
            if section == "estimators":
                return getattr(self.estimators, name.partition(".")[2])
            return getattr(getattr(self, section), name)
        raise _unknown(key, _all_keys(), "Design.get()")

    def replace(self, *pairs: Any, source: str = "Design.replace()", **changes: Any) -> Design:
        """A new, validated design with some values changed.

        ``design.replace("params.m_2", 0.44, "gains.g_2", 10.0)``, or
        ``design.replace(**{"params.m_2": 0.44})``, or whole objects:
        ``design.replace(params=QuadArmParams(m_2=0.44), name="heavy")``.

        Parameters
        ----------
        *pairs
            Alternating dotted keys and values.
        source : str
            Where the changes come from, recorded in :attr:`sources` for every value that
            changes (``"--set"``, a file name, ...).
        **changes
            Dotted keys (through ``**{...}``), top-level fields or whole objects
            (``params=``, ``gains=``, ``config=``, ``requirements=``).

        Raises
        ------
        ValueError
            For an unknown dotted key (naming it and the allowed ones), an odd number of
            positional arguments, or a value that breaks validation.
        """
        if len(pairs) % 2:
            raise ValueError("Design.replace(): positional arguments come in key, value "
                             f"pairs; got {len(pairs)}")
        items = list(zip(pairs[::2], pairs[1::2], strict=True)) + list(changes.items())
        whole: dict[str, Any] = {}
        nested: dict[str, dict[str, Any]] = {s: {} for s in _SECTIONS}
        for key, value in items:
            if not isinstance(key, str):
                raise ValueError(f"Design.replace(): key {key!r} must be a string")
            section, _, name = key.partition(".")
            if not name and section in _TOP + _SECTIONS:
                whole[section] = value
            elif section in _SECTIONS and name in _allowed(section) and (
                    name not in _PRESET_KEYS or (section, name) == ("sensors", "position.preset")):
                nested[section][name] = value
            else:
                raise _unknown(key, _all_keys(), "Design.replace()")
        if any(nested.values()):
            data = self.to_dict()
            for s in _SECTIONS:
                if s in whole:
                    data[s] = (_section_dict(self.replace(**{s: whole.pop(s)}), s))
                if s in ("sensors", "estimators"):
                    table = _leaves(data.get(s, {}))
                    if "position.preset" in nested[s]:  # start the fix again from the preset
                        table = {k: v for k, v in table.items()
                                 if not k.startswith("position.")}
                    data[s] = _nest({**table, **nested[s]})
                else:
                    data.setdefault(s, {}).update(nested[s])
            for k in list(whole):
                data[k] = whole.pop(k)
            new = Design.from_dict(data, source="Design.replace()")
        else:
            try:
                new = dataclasses.replace(self, **whole)
            except ValueError as exc:
                raise ValueError(f"Design.replace(): {exc}") from None
        sources = dict(self.sources)
        for key in _all_keys():
            if new.get(key) != self.get(key):
                sources[key] = source
        object.__setattr__(new, "sources", sources)
        return new

    def source_of(self, key: str) -> str:
        """Where the value at a dotted key came from: the paper's table (or the documented
        assumption) when it has the paper's value, else the file, ``--set`` or API call
        recorded in :attr:`sources`.

        Parameters
        ----------
        key : str
            A dotted key (:meth:`keys`).
        """
        value = self.get(key)
        if value != Design().get(key):
            return self.sources.get(key, "set in Python")
        section, _, name = key.partition(".")
        if section in ("params", "gains"):
            cls = QuadArmParams if section == "params" else ControllerGains
            return next(f.metadata["source"] for f in dataclasses.fields(cls)
                        if f.name == name)
        if section == "sensors" and name != "seed":
            return "docs/assumptions.md " + _sensor_field(name).metadata["source"]
        return "default"

    def is_paper(self) -> bool:
        """The vehicle, gains and structure are exactly one of the paper's designs
        (:meth:`paper`); the name, description, requirements and angles may differ (an
        MPC design is not)."""
        mine = (self.params, self.gains, self.config, self.digital, self.sensors,
                self.estimators)
        return self.controller != "mpc" and any(
            mine == (p.params, p.gains, p.config, p.digital, p.sensors, p.estimators)
            for p in (Design.paper("hover"), Design.paper("force")))

    # -- analysis ---------------------------------------------------------------------------
    def _q1(self, q1: float | None) -> float:
        return NOMINAL_Q1 if q1 is None else float(q1)

    def _no_mpc(self, what: str) -> None:
        if self.controller == "mpc":
            raise ValueError(f"Design.controller = 'mpc': {what} is of the PID controllers "
                             "only (the MPC's: mpc_controller(), loop(), margins(), survey(), "
                             "check(), sensitivity(), robustness_map(), simulate(); "
                             "docs/mpc.md)")

    def _mpc_analysis(self, what: str) -> None:
        """The MPC's linear analysis is of its loop on the true state: refuse a design
        whose MPC reads the estimators (that loop is not built)."""
        if self.controller == "mpc" and self.digital.uses_estimators:
            raise ValueError(f"Design.{what}: digital.estimation = 'estimators': the MPC's "
                             "linear loop with the estimators is not built (its analysis is "
                             "of the law on the true state; docs/mpc.md §10); use "
                             "design.replace('digital.estimation', 'true-state') for that")

    def mpc_controller(self):
        """A fresh :class:`~qarm_ctrl.mpc.MPC` of this design: its :attr:`mpc` settings on
        its vehicle, with its gains and config for the ``"dob"`` disturbance model (the
        observer's bandwidths and structure); with ``mpc.scope = "position"`` a
        :class:`~qarm_ctrl.mpc.PositionMPC`, its gains and config those of the attitude
        PID + DOB inside.  One object per run (it holds the observer state and the warm
        start)."""
        if self.mpc.scope == "position":
            from qarm_ctrl.mpc.position import PositionMPC

            return PositionMPC(self.mpc, self.params, gains=self.gains,
                               controller_config=self.config)
        from qarm_ctrl.mpc.controller import MPC

        return MPC(self.mpc, self.params, gains=self.gains, controller_config=self.config)

    def controller_blocks(self):
        """The controller's blocks (:func:`~qarm_ctrl.controller.blocks.paper_controller`).

        Raises
        ------
        ValueError
            For an MPC design (it has no PID blocks: :meth:`mpc_controller`).
        """
        from qarm_ctrl.controller.blocks import paper_controller

        self._no_mpc("controller_blocks()")
        return paper_controller(self.params, self.gains, variant=self.controller,
                                config=self.config)

    def closed_loop(self, q1: float | None = None, *, open_at: str | None = None
                    ) -> control.LinearICSystem:
        """The linear closed loop at hover (:func:`~qarm_ctrl.controller.loops.closed_loop`);
        discrete-time when :attr:`digital` is sampled.  For an MPC design, the discrete
        closed loop of its unconstrained law and the ZOH plant
        (:func:`qarm_ctrl.mpc.analysis.closed_loop`; ``open_at`` not supported).

        Parameters
        ----------
        q1 : float, optional
            Arm angle of the linearisation [rad]; hanging (:data:`NOMINAL_Q1`) by default.
        open_at : str, optional
            An analysis point to leave open.
        """
        from qarm_ctrl.controller.loops import closed_loop

        if self.controller == "mpc":
            self._mpc_analysis("closed_loop()")
            from qarm_ctrl.mpc.analysis import closed_loop as mpc_closed_loop

            if open_at is not None:
                raise ValueError("Design.closed_loop(open_at=...): not for an MPC design; "
                                 "use Design.loop(point)")
            return mpc_closed_loop(self.mpc_controller(), q1=self._q1(q1))
        return closed_loop(ctrl=self.controller_blocks(), q1=self._q1(q1), open_at=open_at,
                           digital=self.digital, sensors=self.sensors,
                           estimators=self.estimators)

    def loop(self, point: str, q1: float | None = None) -> control.StateSpace:
        """The loop transfer at an analysis point, every other loop closed
        (:func:`~qarm_ctrl.controller.loops.loop_transfer`); discrete-time when
        :attr:`digital` is sampled.  For an MPC design, the discrete loop of its
        unconstrained law broken at one wrench input (:func:`qarm_ctrl.mpc.loop_at`).

        Parameters
        ----------
        point : str
            One of :data:`~qarm_ctrl.controller.loops.ANALYSIS_POINTS` (an MPC design:
            ``T``, ``tau_x``, ``tau_y``, ``tau_z``).
        q1 : float, optional
            Arm angle [rad] of the plant; hanging by default.
        """
        from qarm_ctrl.controller.loops import loop_transfer

        if self.controller == "mpc":
            self._mpc_analysis("loop()")
            from qarm_ctrl.mpc.analysis import loop_at

            return loop_at(self.mpc_controller(), point, q1=self._q1(q1))
        return loop_transfer(point, ctrl=self.controller_blocks(), q1=self._q1(q1),
                             digital=self.digital, sensors=self.sensors,
                             estimators=self.estimators)

    def margins(self, point: str | None = None, q1: float | None = None
                ) -> LoopMargins | dict[str, LoopMargins]:
        """:func:`~qarm_ctrl.analysis.margins.allmargin` at one analysis point (of the
        sampled loop when :attr:`digital` is sampled; of the unconstrained law's discrete
        loop for an MPC design, :func:`qarm_ctrl.mpc.margins`).

        With a multi-rate :attr:`digital` (a position group slower than the attitude
        group) the loop is periodic: each point's margins are a
        :class:`~qarm_ctrl.analysis.sampled.SampledLoopMargins`
        (:func:`~qarm_ctrl.analysis.sampled.multirate_margins`), every margin exact
        against a constant complex gain at the point's held command: stability from
        the lifted closed loop, gain margins as
        :func:`~qarm_ctrl.controller.loops.periodic_margins`, phase and disk margins
        and :math:`M_s` from its Floquet multipliers and characteristic loci, the delay
        margin in whole ticks (docs/analysis.md §18); the same with the estimators
        (``digital.estimation = "estimators"``), whose loop is periodic over the
        sensors' cycles.

        Parameters
        ----------
        point : str, optional
            An analysis point; None gives a dict of every point's margins.
        q1 : float, optional
            Arm angle [rad] of the plant; hanging by default.
        """
        from qarm_ctrl.analysis.margins import allmargin
        from qarm_ctrl.controller.loops import ANALYSIS_POINTS, loop_transfer

        if self.controller == "mpc":
            self._mpc_analysis("margins()")
            from qarm_ctrl.mpc.analysis import margins

            out = margins(self.mpc_controller(), None if point is None else (point,),
                          q1=self._q1(q1))
            return out if point is None else out[point]
        ctrl = self.controller_blocks()
        points = list(ANALYSIS_POINTS) if point is None else [point]
        q = self._q1(q1)
        if self.digital.sampled and self.digital.uses_estimators:
            if point is not None and point not in ANALYSIS_POINTS:
                raise ValueError(f"point = {point!r}: must be one of "
                                 f"{', '.join(ANALYSIS_POINTS)}")
            out = _estimator_margins(self, ctrl, points, q)
        elif self.digital.multirate:
            from qarm_ctrl.analysis.sampled import delay_search_ticks, multirate_point_margins

            n = delay_search_ticks(self.digital, self.requirements.delay_margin_s)
            out = multirate_point_margins(ctrl, self.digital, q, points, max_delay_ticks=n)
        else:
            out = {p: allmargin(loop_transfer(p, ctrl=ctrl, q1=q, digital=self.digital,
                                              sensors=self.sensors,
                                              estimators=self.estimators))
                   for p in points}
        return out if point is None else out[point]

    def survey(self, *, points: Iterable[str] | None = None,
               arm_angles_deg: Iterable[float] | None = None, progress=None) -> MarginSurvey:
        """Margins at every analysis point and arm angle against the requirements
        (:func:`~qarm_ctrl.analysis.survey.margin_survey` with ``design=self``); of the
        sampled loop when :attr:`digital` is sampled, as :meth:`margins` (multi-rate
        or with the estimators: the periodic loop's margins, docs/analysis.md §18).  For an MPC
        design, the discrete loops of its unconstrained law at its four wrench points
        on the plant linearised at each arm angle (:func:`qarm_ctrl.mpc.survey`).

        Parameters
        ----------
        points : iterable of str, optional
            Analysis points (all by default).
        arm_angles_deg : iterable of float, optional
            Arm angles [deg]; :attr:`arm_angles_deg` by default.
        progress : callable(done, total), optional
            Called after each arm angle.
        """
        from qarm_ctrl.analysis.survey import margin_survey
        from qarm_ctrl.controller.loops import ANALYSIS_POINTS

        if self.controller == "mpc":
            self._mpc_analysis("survey()")
            from qarm_ctrl.mpc.analysis import survey

            return survey(self, points=points, arm_angles_deg=arm_angles_deg,
                          progress=progress)
        q1s = None if arm_angles_deg is None else [math.radians(a) for a in arm_angles_deg]
        return margin_survey(design=self, q1s=q1s, progress=progress,
                             points=tuple(ANALYSIS_POINTS) if points is None else tuple(points))

    def check(self, *, points: Iterable[str] | None = None, progress=None) -> DesignCheck:
        """Each requirement at each analysis point, worst case over :attr:`arm_angles_deg`
        (of the sampled loop when :attr:`digital` is sampled, as :meth:`survey`).

        Parameters
        ----------
        points : iterable of str, optional
            Analysis points (all by default).
        progress : callable(done, total), optional
            Called after each arm angle.
        """
        survey = self.survey(points=points, progress=progress)
        return DesignCheck(self, survey.worst_case(), survey)

    def sensitivity(self, point: str, q1: float | None = None, **options) -> LoopSensitivity:
        """Loop-at-a-time sensitivities at an analysis point
        (:func:`~qarm_ctrl.analysis.sensitivity.loop_sensitivities`).  For an MPC
        design, those of its unconstrained law's discrete loop at one of its points
        (:func:`qarm_ctrl.mpc.analysis.sensitivity`: the loop of :meth:`loop` on the
        unit circle, up to the Nyquist frequency).

        Parameters
        ----------
        point : str
        q1 : float, optional
            Arm angle [rad]; hanging by default.
        **options
            ``omega``, ``output`` as there.
        """
        from qarm_ctrl.analysis.sensitivity import loop_sensitivities

        if self.controller == "mpc":
            self._mpc_analysis("sensitivity()")
            from qarm_ctrl.mpc.analysis import sensitivity

            return sensitivity(self.mpc_controller(), point, q1=self._q1(q1), **options)
        return loop_sensitivities(point, design=self, q1=self._q1(q1), **options)

    def robustness_map(self, axis: str = "pitch", **options) -> RobustnessMap:
        """The observer's robustness map for one axis
        (:func:`~qarm_ctrl.analysis.robustness.robustness_map`); of the sampled axis
        loop (the attitude group's period and computation delay) when :attr:`digital`
        is sampled, unless ``sample_times`` is given.  For an MPC design, the
        unconstrained law's map over the plant's inertia ratio and 0 or 1 sample of
        computation delay, an :class:`~qarm_ctrl.mpc.analysis.MPCRobustnessMap`
        (:func:`qarm_ctrl.mpc.analysis.robustness_map`; options ``ratios``,
        ``delays``, ``q1``).

        Parameters
        ----------
        axis : {"roll", "pitch", "yaw"}
        **options
            ``ratios``, ``bandwidths``, ``q_orders``, ``delays``, ... as there.
        """
        from qarm_ctrl.analysis.robustness import robustness_map

        if self.controller == "mpc":
            self._mpc_analysis("robustness_map()")
            from qarm_ctrl.mpc.analysis import robustness_map as mpc_map

            return mpc_map(self.mpc_controller(), axis, **options)
        return robustness_map(axis, design=self, **options)

    # -- simulation and report ------------------------------------------------------------------
    def simulate(self, scenario, **options) -> SimulationResult:
        """Run a nonlinear scenario with this design (:func:`~qarm_ctrl.simulation.simulate`).

        Parameters
        ----------
        scenario : str or Scenario
            A shipped scenario name, a scenario file or a :class:`Scenario`.
        **options
            As for :func:`~qarm_ctrl.simulation.simulate`, e.g. ``duration=20.0``,
            ``controller="baseline"`` (the design's controller by default).  For an MPC
            design (:func:`qarm_ctrl.mpc.simulate_mpc`: the fast engine calls the MPC
            through its sampled-controller hook), ``sample_time`` sets the MPC's sample
            time and ``computation_delay`` the hook's one-sample delay; the result's
            ``meta["mpc"]`` holds the QP's counters and solve times.
        """
        from qarm_ctrl.simulation.engine import simulate

        for k in ("params", "gains", "config", "design"):
            if k in options:
                raise TypeError(f"Design.simulate() got {k!r}: change the design instead "
                                f"(design.replace({k}=...))")
        if self.controller == "mpc" and options.get("controller") in (None, "mpc"):
            from qarm_ctrl.mpc.simulate import simulate_mpc

            options.pop("controller", None)
            return simulate_mpc(scenario, design=self, **options)
        return simulate(scenario, design=self, **options)

    def report(self, out: str | Path | None = None, **options) -> ReportOutput:
        """Render the design report (HTML + PDF + JSON)
        (:func:`~qarm_ctrl.report.build_report`).

        Parameters
        ----------
        out : str or Path, optional
            Output folder (``reports/out`` by default).
        **options
            ``definition``, ``progress`` as there.
        """
        from qarm_ctrl.report.build import build_report

        return build_report(options.pop("definition", None), out_dir=out, design=self,
                            **options)


def _estimator_margins(design: Design, ctrl, points: list[str], q1: float) -> dict:
    """Design.margins of a sampled loop with the estimators: the periodic loop's exact
    margins against a constant complex gain at each point's held command
    (:func:`~qarm_ctrl.analysis.sampled.multirate_point_margins`; docs/analysis.md §18),
    the delay searched to twice the requirement in IMU ticks."""
    from qarm_ctrl.analysis.sampled import delay_search_ticks, multirate_point_margins

    n = delay_search_ticks(design.digital, design.requirements.delay_margin_s,
                           sensors=design.sensors)
    return multirate_point_margins(ctrl, design.digital, q1, points, max_delay_ticks=n,
                                   sensors=design.sensors, estimators=design.estimators)


def _section_dict(design: Design, section: str) -> dict[str, Any]:
    return design.to_dict().get(section, {})



@dataclass(frozen=True)
class DesignCheck:
    """A design's requirements judged at every analysis point over its arm angles.

    Attributes
    ----------
    design : Design
    worst : tuple of WorstCase
        Per analysis point and requirement, the binding arm angle.
    survey : MarginSurvey
        Every loop (point x angle).
    """

    design: Design
    worst: tuple[WorstCase, ...]
    survey: MarginSurvey = field(repr=False)

    @property
    def passed(self) -> bool:
        """Every requirement holds at every point and arm angle."""
        return all(w.passed for w in self.worst)

    def failures(self) -> tuple[WorstCase, ...]:
        """The (point, requirement) pairs that fail somewhere."""
        return tuple(w for w in self.worst if not w.passed)

    def table(self) -> str:
        """Plain text: one line per analysis point and requirement, the worst case and where."""
        from qarm_ctrl.requirements import REQUIREMENT_NAMES

        n = len(self.design.arm_angles_deg)
        lo, hi = min(self.design.arm_angles_deg), max(self.design.arm_angles_deg)
        lines = [f"design {self.design.name!r} ({self.design.controller}): requirements at "
                 f"every analysis point, worst over {n} arm angles {lo:g}..{hi:g} deg",
                 f"{'point':<6} {'requirement':<22} {'verdict':<8} {'worst':>12} "
                 f"{'limit':>10} {'at q1':>8}  fails at q1 [deg]"]
        units = {"gain_margin": ("dB", 1.0, "+.2f"), "gain_reduction_margin": ("dB", 1.0, "+.2f"),
                 "phase_margin": ("deg", 1.0, ".1f"), "delay_margin": ("ms", 1e3, ".2f"),
                 "max_sensitivity": ("", 1.0, ".2f"), "stable": ("1/s", 1.0, "+.3g")}
        order = {name: k for k, name in enumerate(REQUIREMENT_NAMES)}
        points = list(dict.fromkeys(w.point for w in self.worst))
        grid = self.design.arm_angles_deg
        for w in sorted(self.worst, key=lambda w: (points.index(w.point),
                                                   order.get(w.requirement, 99))):
            unit, scale, spec = units[w.requirement]
            value = _fmt_value(w.value * scale, spec) + (f" {unit}" if unit else "")
            limit = "-" if math.isnan(w.limit) else _fmt_value(w.limit * scale, spec)
            fails = _angle_ranges([math.degrees(q) for q in w.failed_angles], grid)
            name = "stable (max Re p)" if w.requirement == "stable" else w.requirement
            lines.append(f"{w.point:<6} {name:<22} {'pass' if w.passed else 'FAIL':<8} "
                         f"{value:>12} {limit:>10} {math.degrees(w.q1):>8g}  {fails}")
        n_fail = len(self.failures())
        lines.append("every requirement holds at every point and arm angle" if self.passed else
                     f"{n_fail} of {len(self.worst)} (point, requirement) pairs fail")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: the design file's mapping and the worst cases."""
        return {"design": self.design.to_dict(), "passed": self.passed,
                "worst": [w.to_dict() for w in self.worst]}


def _angle_ranges(angles: list[float], grid: tuple[float, ...]) -> str:
    """``"all"``, ``"-"`` or runs of neighbouring grid angles: ``"45..135, -90"``."""
    if not angles:
        return "-"
    if len(angles) == len(grid):
        return "all"
    index = {round(a, 9): k for k, a in enumerate(grid)}
    ks = sorted(index.get(round(a, 9), -1) for a in angles)
    if -1 in ks:  # not on the grid: list them
        return ", ".join(f"{a:g}" for a in angles)
    runs, start = [], ks[0]
    for prev, k in zip(ks, ks[1:] + [None], strict=True):
        if k != prev + 1:
            runs.append(f"{grid[start]:g}" if start == prev else f"{grid[start]:g}..{grid[prev]:g}")
            start = k
    return ", ".join(runs)


def _fmt_value(x: float, spec: str) -> str:
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return format(x, spec)


def resolve_design(design: Design | None, params=None, gains=None, config=None):
    """``(params, gains, config)`` from a :class:`Design` or from the loose arguments.

    The analysis and simulation functions take ``design=`` or ``params, gains, config`` as
    before; giving both is an error.  (The controller variant is resolved by each caller:
    an explicit ``controller=`` wins over the design's.)

    Raises
    ------
    TypeError
        If ``design`` is not a Design, or is given with params, gains or config.
    """
    if design is None:
        return params, gains, config
    if not isinstance(design, Design):
        raise TypeError(f"design = {design!r}: must be a qarm_ctrl.Design")
    given = [n for n, v in (("params", params), ("gains", gains), ("config", config))
             if v is not None]
    if given:
        raise TypeError(f"give either design= or {', '.join(given)}, not both "
                        "(change the design instead: design.replace(...))")
    return design.params, design.gains, design.config
