"""Simulation scenarios as data: shipped TOML files, selectable by name.

A scenario fixes everything exogenous to the closed loop, each a
:class:`~qarm_ctrl.simulation.signals.Signal` of time (:meth:`Scenario.signals`,
the one definition both engines read):

* the initial state (position, yaw, arm angle and rate; the vehicle at rest);
* the position reference ``r(t) = position + velocity * t`` and the yaw reference,
  or waypoints ``[reference] waypoints = [[t, x, y, z, psi], ...]`` joined by
  rest-to-rest minimum-jerk segments (the velocity reference is their derivative);
* the arm motion: the joint acceleration ``ddq1`` imposed exactly (the plant's
  prescribed-joint form, as the paper's first scenario reads), or waypoints
  ``[arm] waypoints = [[t, q1], ...]`` (minimum jerk: ``ddq1`` is the second
  derivative, so q1 passes through each waypoint at rest);
* the end-effector force, ramping linearly from ``force_start`` to
  ``force_end`` over ``duration`` (world axes, applied *to* the end effector), or a
  time table ``[force] table = [[t, fx, fy, fz], ...]`` interpolated linearly and
  held after its last row;
* a constant external body torque ``torque_disturbance`` (for the small-step
  agreement tests);
* how the controllers start, ``start``: ``"cold"`` (every state zero, the default)
  or ``"bumpless"`` (:data:`STARTS`, docs/assumptions.md §23);
* a wall to push (``[contact]``), wind (``[wind]``: steady, a 1-cosine gust, Dryden
  turbulence; docs/assumptions.md §25-§26) and a payload the end effector grabs
  mid-run (``[payload] mass, time, velocity``: :class:`Payload`, §27);
* the gain preset and the controllers the paper compares.

Shipped scenarios (``qarm_ctrl/data/scenarios``): ``"hover-arm"``,
``"force-track"`` (the paper's two) and ``"position-step"``,
``"torque-step"`` (small steps for the linear-vs-nonlinear checks).
Overrides use dotted keys, e.g. ``{"arm.q1": 0.0}`` or the CLI's
``--set arm.q1=0``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from qarm_ctrl.controller.blocks import VARIANTS
from qarm_ctrl.params import GAIN_PRESETS
from qarm_ctrl.simulation.contact import CONTACT_KEYS, Contact
from qarm_ctrl.simulation.signals import Signal, _check_finite_rows
from qarm_ctrl.simulation.wind import WIND_KEYS, Wind

__all__ = ["Scenario", "SCENARIO_NAMES", "STARTS", "load_scenario", "scenario_names",
           "Payload", "PAYLOAD_KEYS"]

#: Keys of a scenario's ``[payload]`` table.
PAYLOAD_KEYS = ("mass", "time", "velocity")


@dataclass(frozen=True)
class Payload:
    """A point mass the end effector grabs at ``time`` and holds to the end of the run
    (docs/assumptions.md §27; the engine: docs/simulation.md §2.4).

    Parameters
    ----------
    mass : float
        m_p [kg], finite and >= 0.
    time : float
        The pick-up time t_pick [s], >= 0 (and, in a scenario file, before its end).
    velocity : tuple of 3 float
        The payload's velocity just before the grab, world axes [m/s] (default at rest).
    """

    mass: float
    time: float
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for key in ("mass", "time"):
            v = getattr(self, key)
            if (isinstance(v, bool) or not isinstance(v, (int, float))
                    or not math.isfinite(v) or v < 0.0):
                unit = "kg" if key == "mass" else "s"
                raise ValueError(f"payload.{key} = {v!r}: must be a finite number >= 0 "
                                 f"[{unit}]")
            object.__setattr__(self, key, float(v))
        object.__setattr__(self, "velocity", _vec3(self.velocity, "payload.velocity"))

    def to_dict(self) -> dict[str, Any]:
        """The ``[payload]`` table."""
        return {"mass": self.mass, "time": self.time, "velocity": list(self.velocity)}

_SECTIONS = {
    "initial": ("position", "psi"),
    "reference": ("position", "velocity", "psi", "waypoints"),
    "arm": ("q1", "dq1", "ddq1", "waypoints"),
    "force": ("start", "end", "table"),
    "disturbance": ("torque",),
    "contact": CONTACT_KEYS,
    "wind": WIND_KEYS,
    "payload": PAYLOAD_KEYS,
}
_TOP = ("name", "description", "duration", "gains", "controllers", "start")
#: How the controllers start (docs/assumptions.md §23): ``"cold"`` (every controller
#: state at zero, as Simulink starts them: the paper's setting, the default) or
#: ``"bumpless"`` (integrators at the trim, filters and observer at the steady state of
#: the inputs they see at t = 0).
STARTS = ("cold", "bumpless")


def _vec3(value, what: str) -> tuple[float, float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} = {value!r}: must be three numbers") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} = {value!r}: must be three finite numbers")
    return tuple(float(v) for v in arr)


def _real(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{what} = {value!r}: must be a number")
    if not math.isfinite(value):
        raise ValueError(f"{what} = {value!r}: must be finite")
    return float(value)


@dataclass(frozen=True)
class Scenario:
    """One simulation scenario (see the module notes for the meaning of each field).

    Units: m, m/s, rad, rad/s, rad/s^2, N, N m, s.
    """

    name: str
    description: str = ""
    duration: float = 10.0
    gains: str = "paper-hover"
    controllers: tuple[str, ...] = ("baseline", "dob")
    initial_position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_psi: float = 0.0
    q1: float = -math.pi / 2
    dq1: float = 0.0
    ddq1: float = 0.0
    reference_position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    reference_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    reference_psi: float = 0.0
    force_start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    force_end: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_disturbance: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: Time over which the force ramps from force_start to force_end [s]; the
    #: scenario's own duration unless set, and kept when a run is shortened, so a
    #: shorter run is the start of the full one.
    ramp_duration: float | None = None
    start: str = "cold"
    #: Rows ``(t, x, y, z, psi)`` [s, m, rad] of the reference's waypoints (minimum jerk
    #: between them); None: the straight line of reference_position / velocity / psi.
    reference_waypoints: tuple[tuple[float, ...], ...] | None = None
    #: Rows ``(t, q1)`` [s, rad] of the arm's waypoints, the first at t = 0 and q1;
    #: None: the constant ``ddq1``.
    arm_waypoints: tuple[tuple[float, ...], ...] | None = None
    #: Rows ``(t, fx, fy, fz)`` [s, N] of the end-effector force; None: the ramp.
    force_table: tuple[tuple[float, ...], ...] | None = None
    #: A wall the end effector can push (:class:`~qarm_ctrl.simulation.contact.Contact`);
    #: None: free space.
    contact: Contact | None = None
    #: Steady wind, a 1-cosine gust and Dryden turbulence
    #: (:class:`~qarm_ctrl.simulation.wind.Wind`); None: still air.
    wind: Wind | None = None
    #: A payload grabbed mid-run (:class:`Payload`); None: none.
    payload: Payload | None = None
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration)
                and self.duration > 0):
            raise ValueError(f"scenario {self.name!r}: duration = {self.duration!r}: must be > 0 s")
        if self.gains not in GAIN_PRESETS:
            raise ValueError(f"scenario {self.name!r}: gains = {self.gains!r}: must be one of "
                             f"{', '.join(GAIN_PRESETS)}")
        if self.start not in STARTS:
            raise ValueError(f"scenario {self.name!r}: start = {self.start!r}: must be one of "
                             f"{', '.join(map(repr, STARTS))}")
        for c in self.controllers:
            if c not in VARIANTS:
                raise ValueError(f"scenario {self.name!r}: controller {c!r} unknown; "
                                 f"available: {', '.join(VARIANTS)}")
        for table, what, lines in (
                ("reference_waypoints", "reference.waypoints",
                 ("reference_position", "reference_velocity", "reference_psi")),
                ("force_table", "force.table", ("force_start", "force_end"))):
            if getattr(self, table) is not None:
                given = [f for f in lines if any(v != 0.0 for v in np.atleast_1d(
                    getattr(self, f)))]
                if given:
                    raise ValueError(f"scenario {self.name!r}: {what} and {given[0]} are "
                                     "two definitions of the same signal; give one")
        for attr, key, width in (("reference_waypoints", "reference.waypoints", 5),
                                 ("arm_waypoints", "arm.waypoints", 2),
                                 ("force_table", "force.table", 4)):
            rows = getattr(self, attr)
            if rows is None:
                continue
            a = _check_finite_rows(rows, width, key)
            if np.any(np.diff(a[:, 0]) <= 0.0):
                k = int(np.argmax(np.diff(a[:, 0]) <= 0.0))
                raise ValueError(f"scenario {self.name!r}: {key}: the times must increase; "
                                 f"row {k + 2} (t = {a[k + 1, 0]:g} s) does not come after "
                                 f"row {k + 1} (t = {a[k, 0]:g} s)")
            if a[0, 0] < 0.0:
                raise ValueError(f"scenario {self.name!r}: {key}: the first time is "
                                 f"{a[0, 0]:g} s; must be >= 0")
            object.__setattr__(self, attr, tuple(tuple(float(v) for v in r) for r in a))
        if self.wind is not None:       # the turbulence record spans the run (wind.py)
            object.__setattr__(self, "wind", self.wind.bound(self.duration,
                                                             self.initial_position[2]))
        if self.arm_waypoints is not None:
            t0, q0 = self.arm_waypoints[0]
            if t0 != 0.0 or q0 != self.q1 or self.dq1 != 0.0 or self.ddq1 != 0.0:
                raise ValueError(
                    f"scenario {self.name!r}: arm.waypoints must start at t = 0 at rest at "
                    f"the initial angle (arm.q1 = {self.q1:g} rad, arm.dq1 = 0, arm.ddq1 = 0)"
                    f"; got the first waypoint ({t0:g} s, {q0:g} rad), dq1 = {self.dq1:g}, "
                    f"ddq1 = {self.ddq1:g}")

    def signals(self) -> dict[str, Signal]:
        """Every signal the scenario drives (:meth:`_signals`, built once per scenario:
        a Scenario is frozen)."""
        cached = self.__dict__.get("_signals_cache")
        if cached is None:
            cached = self._signals()
            object.__setattr__(self, "_signals_cache", cached)
        return dict(cached)

    def _signals(self) -> dict[str, Signal]:
        """Every signal the scenario drives, by the wiring's input names: the reference
        (``x_ref``, ``y_ref``, ``z_ref``, ``vx_ref``, ``vy_ref``, ``vz_ref``,
        ``psi_ref``), the joint acceleration ``ddq1``, the end-effector force
        (``fe_x``, ``fe_y``, ``fe_z``) and the disturbance torque (``tau_x_dis``, ...).
        Both engines take their inputs from it.

        Returns
        -------
        dict of str to Signal
        """
        out: dict[str, Signal] = {}
        if self.reference_waypoints is None:
            pos, vel = self.reference_position, self.reference_velocity
            for k, axis in enumerate("xyz"):
                out[f"{axis}_ref"] = Signal.line(pos[k], vel[k])
            for k, axis in enumerate("xyz"):
                out[f"v{axis}_ref"] = Signal.line(vel[k])
            out["psi_ref"] = Signal.line(self.reference_psi)
        else:
            w = np.array(self.reference_waypoints)
            paths = [Signal.min_jerk(w[:, 0], w[:, 1 + k], what="reference.waypoints")
                     for k in range(4)]
            for k, axis in enumerate("xyz"):
                out[f"{axis}_ref"] = paths[k]
            for k, axis in enumerate("xyz"):
                out[f"v{axis}_ref"] = paths[k].derivative()
            out["psi_ref"] = paths[3]
        if self.arm_waypoints is None:
            out["ddq1"] = Signal.line(self.ddq1)
        else:
            w = np.array(self.arm_waypoints)
            out["ddq1"] = Signal.min_jerk(w[:, 0], w[:, 1], what="arm.waypoints"
                                          ).derivative().derivative()
        if self.force_table is None:
            f0, rate = self.force_start, self.force_rate
            for k, axis in enumerate("xyz"):
                out[f"fe_{axis}"] = Signal.line(f0[k], rate[k])
        else:
            w = np.array(self.force_table)
            for k, axis in enumerate("xyz"):
                out[f"fe_{axis}"] = Signal.table(w[:, 0], w[:, 1 + k], what="force.table")
        for k, axis in enumerate("xyz"):
            out[f"tau_{axis}_dis"] = Signal.line(self.torque_disturbance[k])
        return out

    def reference(self, t):
        """Reference position (3, n) and velocity (3, n) at times ``t`` [s].

        Parameters
        ----------
        t : float or array_like of float, shape (n,)
            Times from the start of the run [s].

        Returns
        -------
        position : ndarray, shape (3, n)
            :math:`r(t)` [m], world axes: ``reference_position + reference_velocity * t``,
            or the minimum-jerk path through the waypoints.
        velocity : ndarray, shape (3, n)
            :math:`\\dot r(t)` [m/s].
        """
        sig = self.signals()
        return (np.array([sig[f"{a}_ref"](t) for a in "xyz"]),
                np.array([sig[f"v{a}_ref"](t) for a in "xyz"]))

    def force(self, t):
        """End-effector force (3, n) at times ``t`` [N], linear over :attr:`ramp_time`.

        Parameters
        ----------
        t : float or array_like of float, shape (n,)
            Times from the start of the run [s].

        Returns
        -------
        ndarray, shape (3, n)
            Force applied to the end effector in world axes [N]: ``force_start`` at
            t = 0, ``force_end`` at t = :attr:`ramp_time`, linear in ``t`` (continued
            at the same rate beyond it); or the time table interpolated.
        """
        sig = self.signals()
        return np.array([sig[f"fe_{a}"](t) for a in "xyz"])

    @property
    def force_rate(self) -> np.ndarray:
        """d(force)/dt [N/s]."""
        return (np.array(self.force_end) - np.array(self.force_start)) / self.ramp_time

    @property
    def ramp_time(self) -> float:
        """The force ramp's duration [s] (see ``ramp_duration``)."""
        return self.duration if self.ramp_duration is None else self.ramp_duration

    def initial_state(self) -> np.ndarray:
        """The plant's 14-state at t = 0 (at rest, level)."""
        x = np.zeros(14)
        x[0:3] = self.initial_position
        x[5] = self.initial_psi
        x[12], x[13] = self.q1, self.dq1
        return x

    # -- data -------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Nested dict in the TOML layout."""
        out = {
            "name": self.name, "description": self.description, "duration": self.duration,
            "gains": self.gains, "controllers": list(self.controllers), "start": self.start,
            "initial": {"position": list(self.initial_position), "psi": self.initial_psi},
            "reference": {"position": list(self.reference_position),
                          "velocity": list(self.reference_velocity), "psi": self.reference_psi},
            "arm": {"q1": self.q1, "dq1": self.dq1, "ddq1": self.ddq1},
            "force": {"start": list(self.force_start), "end": list(self.force_end)},
            "disturbance": {"torque": list(self.torque_disturbance)},
        }
        if self.reference_waypoints is not None:
            out["reference"] = {"waypoints": [list(r) for r in self.reference_waypoints]}
        if self.arm_waypoints is not None:
            out["arm"]["waypoints"] = [list(r) for r in self.arm_waypoints]
        if self.force_table is not None:
            out["force"] = {"table": [list(r) for r in self.force_table]}
        if self.contact is not None:
            out["contact"] = self.contact.to_dict()
        if self.wind is not None:
            out["wind"] = self.wind.to_dict()
        if self.payload is not None:
            out["payload"] = self.payload.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "input") -> Scenario:
        """Build from the nested TOML layout; unknown keys raise, naming the key.

        Parameters
        ----------
        data : dict
            The scenario as :meth:`to_dict` writes it: top-level ``name`` (required),
            ``description``, ``duration`` [s], ``gains`` (a preset name) and
            ``controllers`` (list of variant names), ``start`` (``"cold"`` or
            ``"bumpless"``: :data:`STARTS`), and the tables ``initial``
            (``position`` [m], ``psi`` [rad]), ``reference`` (``position`` [m],
            ``velocity`` [m/s], ``psi`` [rad]; or ``waypoints``: rows ``[t, x, y, z,
            psi]``), ``arm`` (``q1`` [rad], ``dq1`` [rad/s], ``ddq1`` [rad/s^2]; or
            ``waypoints``: rows ``[t, q1]``, the first at t = 0), ``force`` (``start``,
            ``end`` [N]; or ``table``: rows ``[t, fx, fy, fz]``) and
            ``disturbance`` (``torque`` [N m]); vectors are three numbers.  Missing
            keys keep the :class:`Scenario` defaults.
        source : str
            Where the data came from (a file name, ...): prefixes every error message
            and is kept as :attr:`source`.

        Raises
        ------
        ValueError
            Naming ``source`` and the key, for an unknown key, a missing name or a bad
            value.
        """
        for key, value in data.items():
            if key in _SECTIONS:
                if not isinstance(value, dict):
                    raise ValueError(f"{source}: [{key}] must be a table")
                for sub in value:
                    if sub not in _SECTIONS[key]:
                        raise ValueError(f"{source}: unknown key {key}.{sub!s}; allowed in "
                                         f"[{key}]: {', '.join(_SECTIONS[key])}")
            elif key not in _TOP:
                allowed = list(_TOP) + [f"[{s}]" for s in _SECTIONS]
                raise ValueError(f"{source}: unknown scenario key {key!r}; allowed: "
                                 f"{', '.join(allowed)}")
        if "name" not in data:
            raise ValueError(f"{source}: a scenario needs a name")
        sec = {s: data.get(s, {}) for s in _SECTIONS}
        kw: dict[str, Any] = {"name": str(data["name"]), "source": source}
        if "description" in data:
            kw["description"] = str(data["description"])
        if "duration" in data:
            kw["duration"] = _real(data["duration"], "duration")
        if "gains" in data:
            kw["gains"] = str(data["gains"])
        if "start" in data:
            kw["start"] = str(data["start"])
        if "controllers" in data:
            c = data["controllers"]
            if isinstance(c, str) or not all(isinstance(v, str) for v in c):
                raise ValueError(f"{source}: controllers must be a list of names")
            kw["controllers"] = tuple(c)
        vec = {("initial", "position"): "initial_position",
               ("reference", "position"): "reference_position",
               ("reference", "velocity"): "reference_velocity",
               ("force", "start"): "force_start", ("force", "end"): "force_end",
               ("disturbance", "torque"): "torque_disturbance"}
        num = {("initial", "psi"): "initial_psi", ("reference", "psi"): "reference_psi",
               ("arm", "q1"): "q1", ("arm", "dq1"): "dq1", ("arm", "ddq1"): "ddq1"}
        rows = {("reference", "waypoints"): "reference_waypoints",
                ("arm", "waypoints"): "arm_waypoints", ("force", "table"): "force_table"}
        for (s, k), clash in ((("reference", "waypoints"), ("position", "velocity", "psi")),
                              (("force", "table"), ("start", "end"))):
            both = [c for c in clash if c in sec[s]]
            if k in sec[s] and both:
                raise ValueError(f"{source}: {s}.{k} and {s}.{both[0]} are two definitions "
                                 f"of the same signal; give one")
        for (s, k), attr in vec.items():
            if k in sec[s]:
                kw[attr] = _vec3(sec[s][k], f"{s}.{k}")
        for (s, k), attr in num.items():
            if k in sec[s]:
                kw[attr] = _real(sec[s][k], f"{s}.{k}")
        for (s, k), attr in rows.items():
            if k in sec[s]:
                kw[attr] = sec[s][k]
        if "contact" in data:
            c = sec["contact"]
            missing = [k for k in ("position", "normal", "stiffness") if k not in c]
            if missing:
                raise ValueError(f"{source}: [contact] needs {', '.join(missing)} "
                                 f"(keys: {', '.join(CONTACT_KEYS)})")
            try:
                kw["contact"] = Contact(c["position"], c["normal"], c["stiffness"],
                                        c.get("damping", 0.0))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{source}: {exc}") from None
        if "wind" in data:
            try:
                kw["wind"] = Wind.from_dict(sec["wind"])
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{source}: {exc}") from None
        if "payload" in data:
            pl = sec["payload"]
            missing = [k for k in ("mass", "time") if k not in pl]
            if missing:
                raise ValueError(f"{source}: [payload] needs {', '.join(missing)} "
                                 f"(keys: {', '.join(PAYLOAD_KEYS)})")
            try:
                kw["payload"] = Payload(pl["mass"], pl["time"],
                                        pl.get("velocity", (0.0, 0.0, 0.0)))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{source}: {exc}") from None
            end = kw.get("duration", cls.duration)
            if not kw["payload"].time < end:
                raise ValueError(f"{source}: payload.time = {kw['payload'].time:g}: the "
                                 f"pick-up must be inside the run, 0 <= time < duration "
                                 f"= {end:g} s")
        if "waypoints" in sec["arm"] and "q1" not in sec["arm"]:
            try:
                kw["q1"] = _real(sec["arm"]["waypoints"][0][1], "arm.waypoints")
            except (TypeError, IndexError, KeyError):
                pass                        # the row check names the key
        try:
            return cls(**kw)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Read a scenario TOML file.

        Parameters
        ----------
        path : str or pathlib.Path
            The file, in the layout of :meth:`from_dict`.

        Raises
        ------
        ValueError
            If the file cannot be read, is not valid TOML, or :meth:`from_dict` rejects
            its content.
        """
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ValueError(f"cannot read scenario file {str(path)!r}: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not valid TOML: {exc}") from None
        return cls.from_dict(data, source=str(path))

    def with_overrides(self, overrides: dict[str, Any]) -> Scenario:
        """A copy with dotted-key overrides, e.g. ``{"arm.q1": 0.0, "duration": 20}``.

        Parameters
        ----------
        overrides : dict of str to object
            Key -> new value, the keys those of :meth:`from_dict`: a top-level key
            other than ``name`` (``"duration"``) or ``"table.key"`` (``"arm.q1"``,
            ``"force.end"``), values in the units there.  Changing ``duration`` keeps
            the force ramp's rate (as :meth:`replace`).

        Raises
        ------
        ValueError
            Naming the key, if a key cannot be set or a value is invalid.
        """
        data = self.to_dict()
        for key, value in overrides.items():
            parts = key.split(".")
            if len(parts) == 1:
                if parts[0] not in _TOP or parts[0] == "name":
                    raise ValueError(f"cannot set {key!r}: allowed keys are "
                                     + ", ".join([k for k in _TOP if k != "name"]
                                                 + [f"{s}.{k}" for s, ks in _SECTIONS.items()
                                                    for k in ks]))
                data[parts[0]] = value
            elif len(parts) == 2 and parts[0] in _SECTIONS and parts[1] in _SECTIONS[parts[0]]:
                data.setdefault(parts[0], {})[parts[1]] = value
            else:
                raise ValueError(f"cannot set {key!r}: allowed keys are "
                                 + ", ".join([k for k in _TOP if k != "name"]
                                             + [f"{s}.{k}" for s, ks in _SECTIONS.items()
                                                for k in ks]))
        out = Scenario.from_dict(data, source=f"{self.name} with overrides")
        if "duration" in overrides:  # keep the force ramp's rate (see replace)
            out = dataclasses.replace(out, ramp_duration=self.ramp_time)
        return out

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed.

        Changing ``duration`` keeps the force ramp's rate (``ramp_duration`` is
        pinned to the original duration), so a shortened run is the start of the
        full one.

        Parameters
        ----------
        **changes
            Field name -> new value (the attributes of :class:`Scenario`, in its
            units), e.g. ``duration=2.0``, ``q1=0.0``.
        """
        if "duration" in changes and self.ramp_duration is None and "ramp_duration" not in changes:
            changes["ramp_duration"] = self.duration
        return dataclasses.replace(self, **changes)


def _scenario_dir():
    return resources.files("qarm_ctrl") / "data" / "scenarios"


def scenario_names() -> tuple[str, ...]:
    """Names of the shipped scenarios."""
    return tuple(sorted(p.name[:-5] for p in _scenario_dir().iterdir()
                        if p.name.endswith(".toml")))


SCENARIO_NAMES = scenario_names()


def load_scenario(scenario: str | Path | Scenario) -> Scenario:
    """A shipped scenario by name, a scenario TOML file by path, or a Scenario as is.

    Parameters
    ----------
    scenario : str, pathlib.Path or Scenario
        A name of :data:`SCENARIO_NAMES` (``"hover-arm"``, ``"force-track"``, ...),
        the path of a scenario ``.toml`` file (:meth:`Scenario.from_toml`), or a
        :class:`Scenario`, returned unchanged.

    Raises
    ------
    ValueError
        If the name is neither shipped nor a file; the message lists the names.
    """
    if isinstance(scenario, Scenario):
        return scenario
    text = str(scenario)
    if text in SCENARIO_NAMES:
        path = _scenario_dir() / f"{text}.toml"
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        return Scenario.from_dict(data, source=f"scenario {text!r}")
    if text.endswith(".toml") or Path(text).is_file():
        return Scenario.from_toml(text)
    raise ValueError(f"unknown scenario {text!r}; available: {', '.join(SCENARIO_NAMES)} "
                     "(or the path of a scenario .toml file)")
