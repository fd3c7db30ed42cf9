"""Physical parameters of the vehicle and the controller gains of the paper.

Two frozen dataclasses carry every number the workbench uses:

* :class:`QuadArmParams` -- masses, inertias, geometry and rotor coefficients
  (reference paper, Table 2, plus the assumptions of ``docs/assumptions.md``);
* :class:`ControllerGains` -- the cascaded-PID, observer and feed-forward gains
  (Tables 3 and 4), with the named presets ``"paper-hover"`` and
  ``"paper-force"``.

Each field documents its unit and source in ``dataclasses.field(metadata=...)``;
:func:`describe` prints them as a table.  Every value is validated when the
object is built: a bad value raises :class:`ValueError` naming the field and
the rule it breaks.  Both classes read and write flat TOML files
(:meth:`QuadArmParams.from_toml`, :meth:`QuadArmParams.to_toml`); a key that is
not a field raises :class:`ValueError` naming the key.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from qarm_ctrl._toml import parse, read_text

__all__ = [
    "QuadArmParams",
    "PARAMS_PRESETS",
    "params_preset",
    "ControllerGains",
    "GAIN_PRESETS",
    "gains_preset",
    "describe",
]

RotorReading = Literal["nondimensional", "dimensional"]


def _f(default: Any, unit: str, source: str, doc: str) -> Any:
    """A dataclass field with unit, source and a one-line description."""
    return field(default=default, metadata={"unit": unit, "source": source, "doc": doc})


class _FlatTomlMixin:
    """Validation helpers and flat-TOML I/O shared by the parameter classes."""

    _positive: ClassVar[tuple[str, ...]] = ()
    _nonnegative: ClassVar[tuple[str, ...]] = ()
    _choices: ClassVar[dict[str, tuple[str, ...]]] = {}

    def _check_numbers(self) -> None:
        name = type(self).__name__
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if f.name in self._choices:
                allowed = self._choices[f.name]
                if value not in allowed:
                    raise ValueError(
                        f"{name}.{f.name} = {value!r}: must be one of "
                        + ", ".join(repr(a) for a in allowed)
                    )
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise ValueError(
                    f"{name}.{f.name} = {value!r}: must be a real number "
                    f"[{f.metadata.get('unit', '')}]"
                )
            # Store plain floats so equality, hashing and TOML output are uniform.
            object.__setattr__(self, f.name, float(value))
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f"{name}.{f.name} = {value!r}: must be finite")
            if f.name in self._positive and not value > 0.0:
                raise ValueError(f"{name}.{f.name} = {value!r}: must be > 0")
            if f.name in self._nonnegative and not value >= 0.0:
                raise ValueError(f"{name}.{f.name} = {value!r}: must be >= 0")

    # -- TOML --------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain ``{name: value}`` dict."""
        return dataclasses.asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_dict(cls, values: dict[str, Any], *, source: str = "input"):
        """Build from a mapping; missing keys keep their documented defaults.

        Raises
        ------
        ValueError
            If a key is not a field (the message names it and lists the
            allowed keys) or a value breaks a validation rule.
        """
        allowed = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
        unknown = [k for k in values if k not in allowed]
        if unknown:
            raise ValueError(
                f"{source}: unknown {cls.__name__} key {unknown[0]!r}; "
                f"allowed keys: {', '.join(allowed)}"
            )
        try:
            return cls(**values)
        except ValueError as exc:
            if source in ("input", "replace()"):
                raise
            raise ValueError(f"{source}: {exc}") from None

    @classmethod
    def from_toml(cls, path: str | Path):
        """Read a flat TOML file of ``key = value`` lines (keys are field names).

        Keys that are absent keep their documented defaults.
        """
        return cls.from_toml_string(read_text(path, f"{cls.__name__} file"), source=str(path))

    @classmethod
    def from_toml_string(cls, text: str, *, source: str = "<string>"):
        """Like :meth:`from_toml`, from TOML text."""
        data = parse(text, source)
        nested = [k for k, v in data.items() if isinstance(v, dict)]
        if nested:
            raise ValueError(
                f"{source}: unknown {cls.__name__} key {nested[0]!r} (a table); "
                "the file holds flat 'key = value' lines"
            )
        return cls.from_dict(data, source=source)

    def to_toml(self) -> str:
        """Flat TOML text, one commented ``key = value`` line per field.

        ``from_toml_string(p.to_toml()) == p`` for every valid ``p``.
        """
        lines = [f"# {type(self).__name__} (qarm_ctrl)"]
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            text = f'"{value}"' if isinstance(value, str) else repr(float(value))
            unit = f.metadata.get("unit", "")
            lines.append(f"{f.name} = {text}  # [{unit}] {f.metadata.get('doc', '')}")
        return "\n".join(lines) + "\n"

    def replace(self, **changes: Any):
        """A copy with some fields changed (validated like a new object)."""
        return self.from_dict({**self.to_dict(), **changes}, source="replace()")


@dataclass(frozen=True)
class QuadArmParams(_FlatTomlMixin):
    r"""Physical parameters of the quadrotor with a single-joint arm.

    Defaults are the reference paper's Table 2; the link lengths, which the paper
    does not give, follow from Table 2's link inertias read as slender rods
    (:math:`L = \sqrt{12 I / m}`, docs/assumptions.md §6).  All inertias are principal
    moments about the body's own centre of mass: the quadrotor's in body axes;
    link 1's with the small moment ``I_z1`` about its long axis (along
    :math:`-z_b`); link 2's in its D-H frame 2, the small moment ``I_x2`` about
    the link's long axis.

    Rotor coefficients (docs/assumptions.md §7): with ``rotor_coefficients =
    "nondimensional"`` (default) Table 2's ``k_t`` and ``k_d`` are read as the
    thrust and torque coefficients :math:`C_T, C_Q` of
    :math:`T_i = C_T \rho \pi r^4 \omega_i^2`,
    :math:`Q_i = C_Q \rho \pi r^5 \omega_i^2`, giving about 400 rad/s per rotor
    at hover; with ``"dimensional"`` they are taken literally as
    :math:`T_i = k_t \omega_i^2`, :math:`Q_i = k_d \omega_i^2` (about 30 rad/s
    at hover).  The control channels U1..U4 do not depend on the reading; only
    rotor speeds and the speed limit do.

    Rotor dynamics (docs/assumptions.md §19): each rotor's speed follows its
    command with the time constant ``tau_m`` [s]; ``tau_m = 0`` (default) is the
    paper's instantaneous model.  :meth:`preset` gives the shipped sets
    (``"paper"``, ``"realistic"``: :data:`PARAMS_PRESETS`).

    Raises
    ------
    ValueError
        Naming the field and the rule, if a value is not finite, a mass, length
        or inertia is not positive, ``g`` is negative (``g = 0`` is allowed for
        gravity-free studies), ``tau_m`` is negative, a body's principal moments
        break the triangle inequality, or the rotors cannot lift the vehicle.

    Examples
    --------
    >>> p = QuadArmParams()
    >>> round(p.m_total, 3)
    1.679
    >>> QuadArmParams(m_q=-1.0)
    Traceback (most recent call last):
    ...
    ValueError: QuadArmParams.m_q = -1.0: must be > 0
    """

    m_q: float = _f(1.44, "kg", "Table 2", "quadrotor mass (without the arm)")
    I_x: float = _f(0.05, "kg m^2", "Table 2", "quadrotor roll inertia about its CoM")
    I_y: float = _f(0.07, "kg m^2", "Table 2", "quadrotor pitch inertia about its CoM")
    I_z: float = _f(0.1, "kg m^2", "Table 2", "quadrotor yaw inertia about its CoM")
    m_1: float = _f(0.019, "kg", "Table 2", "link 1 mass")
    I_x1: float = _f(2.4e-6, "kg m^2", "Table 2", "link 1 inertia about x_b (CoM)")
    I_y1: float = _f(2.4e-6, "kg m^2", "Table 2", "link 1 inertia about y_b (CoM)")
    I_z1: float = _f(0.6e-6, "kg m^2", "Table 2", "link 1 inertia about its long axis z_b (CoM)")
    m_2: float = _f(0.22, "kg", "Table 2", "link 2 mass")
    I_x2: float = _f(0.6e-6, "kg m^2", "Table 2", "link 2 inertia about its long axis x_2 (CoM)")
    I_y2: float = _f(2.9e-3, "kg m^2", "Table 2", "link 2 inertia about y_2 = joint axis (CoM)")
    I_z2: float = _f(2.9e-3, "kg m^2", "Table 2", "link 2 inertia about z_2 (CoM)")
    d: float = _f(0.32, "m", "Table 2", "rotor arm: body CoM to each rotor axis")
    r: float = _f(0.195, "m", "Table 2", "propeller radius")
    k_t: float = _f(0.0047, "see rotor_coefficients", "Table 2", "thrust coefficient")
    k_d: float = _f(0.000228, "see rotor_coefficients", "Table 2", "drag-torque coefficient")
    L_1: float = _f(0.04, "m", "assumption (docs/assumptions.md §6)",
                    "link 1 length, body origin to joint")
    L_2: float = _f(0.4, "m", "assumption (docs/assumptions.md §6)",
                    "link 2 length, joint to end effector")
    g: float = _f(9.81, "m/s^2", "assumption", "gravitational acceleration")
    rotor_coefficients: RotorReading = _f(
        "nondimensional", "-", "assumption (docs/assumptions.md §7)",
        "reading of k_t, k_d: 'nondimensional' (C_T, C_Q) or 'dimensional' (N s^2, N m s^2)",
    )
    rho: float = _f(1.225, "kg/m^3", "ISA sea level", "air density (nondimensional reading only)")
    omega_max: float = _f(
        700.0, "rad/s", "assumption",
        "rotor speed limit (~6,700 rpm; thrust/weight ~3.1 in the nondimensional reading)",
    )
    omega_min: float = _f(0.0, "rad/s", "assumption", "lowest rotor speed (rotors do not reverse)")
    tau_m: float = _f(
        0.0, "s", "assumption (docs/assumptions.md §19)",
        "rotor time constant: first-order lag from commanded to actual speed (0: instantaneous)",
    )

    _positive: ClassVar[tuple[str, ...]] = (
        "m_q", "I_x", "I_y", "I_z", "m_1", "I_x1", "I_y1", "I_z1", "m_2", "I_x2",
        "I_y2", "I_z2", "d", "r", "k_t", "k_d", "L_1", "L_2", "rho", "omega_max",
    )
    # g = 0 is allowed: gravity-free runs are how momentum conservation is tested.
    _nonnegative: ClassVar[tuple[str, ...]] = ("g", "omega_min", "tau_m")
    _choices: ClassVar[dict[str, tuple[str, ...]]] = {
        "rotor_coefficients": ("nondimensional", "dimensional"),
    }
    _bodies: ClassVar[tuple[tuple[str, tuple[str, str, str]], ...]] = (
        ("quadrotor", ("I_x", "I_y", "I_z")),
        ("link 1", ("I_x1", "I_y1", "I_z1")),
        ("link 2", ("I_x2", "I_y2", "I_z2")),
    )

    def __post_init__(self) -> None:
        self._check_numbers()
        for body, names in self._bodies:
            moments = [getattr(self, n) for n in names]
            for i in range(3):
                a, b, c = moments[i], moments[(i + 1) % 3], moments[(i + 2) % 3]
                if b + c < a:
                    raise ValueError(
                        f"QuadArmParams: {body} inertia ({', '.join(names)}) = "
                        f"({', '.join(repr(m) for m in moments)}) breaks the triangle "
                        f"inequality {names[(i + 1) % 3]} + {names[(i + 2) % 3]} >= {names[i]}"
                    )
        if self.omega_min >= self.omega_max:
            raise ValueError(
                f"QuadArmParams.omega_min = {self.omega_min!r}: must be < omega_max "
                f"= {self.omega_max!r}"
            )
        if 4.0 * self.k_T * self.omega_max**2 <= self.m_total * self.g:
            raise ValueError(
                f"QuadArmParams.omega_max = {self.omega_max!r}: the four rotors at this speed "
                f"give {4.0 * self.k_T * self.omega_max**2:.4g} N, less than the weight "
                f"{self.m_total * self.g:.4g} N; must exceed "
                f"{math.sqrt(self.m_total * self.g / (4.0 * self.k_T)):.4g} rad/s"
            )

    # -- derived quantities -------------------------------------------------
    @property
    def m_total(self) -> float:
        """Mass of the whole vehicle, quadrotor and both links [kg]."""
        return self.m_q + self.m_1 + self.m_2

    @property
    def k_T(self) -> float:
        """Thrust per rotor per (rad/s)^2 [N s^2], after the chosen reading."""
        if self.rotor_coefficients == "dimensional":
            return self.k_t
        return self.k_t * self.rho * math.pi * self.r**4

    @property
    def k_Q(self) -> float:
        """Drag torque per rotor per (rad/s)^2 [N m s^2], after the chosen reading."""
        if self.rotor_coefficients == "dimensional":
            return self.k_d
        return self.k_d * self.rho * math.pi * self.r**5

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed at which four equal rotors hold the whole vehicle up [rad/s]."""
        return math.sqrt(self.m_total * self.g / (4.0 * self.k_T))

    @classmethod
    def preset(cls, name: str) -> QuadArmParams:
        """A shipped parameter set; see :func:`params_preset`.

        Parameters
        ----------
        name : str
            A name of :data:`PARAMS_PRESETS` (``"paper"``, ``"realistic"``).
        """
        return params_preset(name)

    # The order in which compiled kernels receive the parameters (see as_array).
    KERNEL_FIELDS: ClassVar[tuple[str, ...]] = (
        "m_q", "I_x", "I_y", "I_z", "m_1", "I_x1", "I_y1", "I_z1",
        "m_2", "I_x2", "I_y2", "I_z2", "L_1", "L_2", "g",
    )

    #: The kernel vector's entries after :attr:`KERNEL_FIELDS`: ``m_p``, a payload held
    #: at the end effector [kg] -- not a vehicle parameter: 0 here, set by a scenario's
    #: ``[payload]`` from its pick-up time (``model.coupled.with_payload``,
    #: docs/assumptions.md §27).
    KERNEL_EXTRA: ClassVar[tuple[str, ...]] = ("m_p",)

    def as_array(self) -> np.ndarray:
        """The mechanical parameters as a float64 vector in :attr:`KERNEL_FIELDS` order,
        then :attr:`KERNEL_EXTRA` (the payload mass, 0).

        This is the only form the compiled dynamics kernels accept.
        """
        return np.array([getattr(self, n) for n in self.KERNEL_FIELDS] + [0.0],
                        dtype=np.float64)


#: Shipped parameter sets: ``"paper"`` (the defaults: Table 2 and the assumptions) and
#: ``"realistic"`` (``qarm_ctrl/data/params-realistic.toml``: the paper's vehicle with a
#: rotor lag, docs/assumptions.md §20), each a flat TOML file like any ``--params`` file.
PARAMS_PRESETS = ("paper", "realistic")


def params_preset(name: str) -> QuadArmParams:
    """A shipped parameter set.

    Parameters
    ----------
    name : str
        ``"paper"`` (Table 2, the defaults) or ``"realistic"`` (the file
        ``qarm_ctrl/data/params-realistic.toml``, read by
        :meth:`QuadArmParams.from_toml_string`).

    Raises
    ------
    ValueError
        If ``name`` is not a preset; the message lists them.

    Examples
    --------
    >>> params_preset("realistic").tau_m
    0.025
    """
    if name not in PARAMS_PRESETS:
        raise ValueError(f"unknown parameter set {name!r}; available: "
                         f"{', '.join(PARAMS_PRESETS)}")
    if name == "paper":
        return QuadArmParams()
    path = resources.files("qarm_ctrl") / "data" / f"params-{name}.toml"
    return QuadArmParams.from_toml_string(path.read_text(encoding="utf-8"),
                                          source=f"parameter set {name!r}")


_POS = "position PID"
_ATT = "attitude PID"


@dataclass(frozen=True)
class ControllerGains(_FlatTomlMixin):
    r"""Gains of the paper's cascaded PID, disturbance observer and feed-forward.

    The position loop (paper, eq. for :math:`\ddot x_d`) is
    :math:`\ddot x_d = k_{p_x} e_x + k_{i_x}\int e_x\,dt + k_{d_x}\dot e_x`,
    likewise for y and z; the attitude loop is a PID per Euler angle with the
    same naming.  ``g_1, g_2, g_3`` are the observer bandwidths of
    :math:`Q(s) = g_i/(s+g_i)` for roll, pitch and yaw; ``K_x, K_y`` the
    force feed-forward gains.  Defaults are Table 3 (``"paper-hover"``); see
    :data:`GAIN_PRESETS` for the sources of the values the paper omits.

    Raises
    ------
    ValueError
        Naming the field, if a gain is not finite, a PID gain or a feed-forward
        gain is negative, or an observer bandwidth is not positive.

    Examples
    --------
    >>> gains_preset("paper-force").ki_x
    10.0
    """

    kp_x: float = _f(2.0, "1/s^2", "Table 3", f"{_POS}, x proportional")
    ki_x: float = _f(4.0, "1/s^3", "Table 3", f"{_POS}, x integral")
    kd_x: float = _f(7.0, "1/s", "Table 3", f"{_POS}, x derivative")
    kp_y: float = _f(6.0, "1/s^2", "Table 3", f"{_POS}, y proportional")
    ki_y: float = _f(4.0, "1/s^3", "Table 3", f"{_POS}, y integral")
    kd_y: float = _f(4.0, "1/s", "Table 3", f"{_POS}, y derivative")
    kp_z: float = _f(1.0, "1/s^2", "Table 3", f"{_POS}, z proportional")
    ki_z: float = _f(10.0, "1/s^3", "Table 3", f"{_POS}, z integral")
    kd_z: float = _f(18.0, "1/s", "Table 3", f"{_POS}, z derivative")
    kp_phi: float = _f(12.0, "N m/rad", "Table 3", f"{_ATT}, roll proportional")
    ki_phi: float = _f(0.1, "N m/(rad s)", "Table 3", f"{_ATT}, roll integral")
    kd_phi: float = _f(9.0, "N m s/rad", "Table 3", f"{_ATT}, roll derivative")
    kp_theta: float = _f(5.0, "N m/rad", "Table 3", f"{_ATT}, pitch proportional")
    ki_theta: float = _f(0.1, "N m/(rad s)", "Table 3", f"{_ATT}, pitch integral")
    kd_theta: float = _f(8.0, "N m s/rad", "Table 3", f"{_ATT}, pitch derivative")
    kp_psi: float = _f(5.0, "N m/rad", "Table 3", f"{_ATT}, yaw proportional")
    ki_psi: float = _f(0.8, "N m/(rad s)", "Table 3", f"{_ATT}, yaw integral")
    kd_psi: float = _f(8.0, "N m s/rad", "Table 3", f"{_ATT}, yaw derivative")
    g_1: float = _f(3.0, "rad/s", "assumption (docs/assumptions.md §13): = g_2",
                     "observer bandwidth, roll")
    g_2: float = _f(3.0, "rad/s", "Table 3", "observer bandwidth, pitch")
    g_3: float = _f(0.1, "rad/s", "Table 3", "observer bandwidth, yaw")
    K_x: float = _f(1.0, "-", "Table 4", "force feed-forward gain, x")
    K_y: float = _f(1.0, "-", "Table 4", "force feed-forward gain, y")

    _positive: ClassVar[tuple[str, ...]] = ("g_1", "g_2", "g_3")
    _nonnegative: ClassVar[tuple[str, ...]] = (
        "kp_x", "ki_x", "kd_x", "kp_y", "ki_y", "kd_y", "kp_z", "ki_z", "kd_z",
        "kp_phi", "ki_phi", "kd_phi", "kp_theta", "ki_theta", "kd_theta",
        "kp_psi", "ki_psi", "kd_psi", "K_x", "K_y",
    )

    def __post_init__(self) -> None:
        self._check_numbers()

    @classmethod
    def preset(cls, name: str) -> ControllerGains:
        """The named preset (see :data:`GAIN_PRESETS`).

        Parameters
        ----------
        name : str
            A key of :data:`GAIN_PRESETS`: ``"paper-hover"`` (Table 3) or
            ``"paper-force"`` (Table 4).

        Raises
        ------
        ValueError
            If ``name`` is not a preset; the message lists the presets.
        """
        return gains_preset(name)


#: Named gain sets.  ``"paper-hover"`` is Table 3; ``"paper-force"`` is Table 4,
#: whose only differences from Table 3 are ``ki_x = 10`` and the feed-forward
#: gains.  Table 4 lists no observer bandwidths and Table 3 none for roll
#: (docs/assumptions.md §13): both presets use ``g_1 = g_2 = 3 rad/s`` and ``g_3 = 0.1 rad/s``
#: so that a controller with the observer can run in either scenario.  Table 3
#: lists no feed-forward gains; ``K_x = K_y = 1`` (Table 4) is kept there, unused
#: by the hover scenario, which has no end-effector force.
GAIN_PRESETS: dict[str, ControllerGains] = {
    "paper-hover": ControllerGains(),
    "paper-force": ControllerGains(ki_x=10.0),
}


def gains_preset(name: str) -> ControllerGains:
    """Return the named gain preset.

    Parameters
    ----------
    name : str
        A key of :data:`GAIN_PRESETS`: ``"paper-hover"`` (Table 3) or
        ``"paper-force"`` (Table 4).

    Raises
    ------
    ValueError
        If ``name`` is not a preset; the message lists the presets.
    """
    try:
        return GAIN_PRESETS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown gain preset {name!r}; available: {', '.join(GAIN_PRESETS)}"
        ) from None


def describe(obj: QuadArmParams | ControllerGains, sources: dict[str, str] | None = None
             ) -> str:
    """A plain-text table of every field: name, value, unit, source, meaning.

    Parameters
    ----------
    obj : QuadArmParams or ControllerGains
    sources : dict of str to str, optional
        Field name -> where its value came from, shown instead of the documented source
        (e.g. :meth:`qarm_ctrl.design.Design.source_of` for values a file changed).
    """
    sources = sources or {}
    rows = [("name", "value", "unit", "source", "meaning")]
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        rows.append((f.name, f"{value:.6g}" if isinstance(value, float) else str(value),
                     f.metadata["unit"], sources.get(f.name, f.metadata["source"]),
                     f.metadata["doc"]))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    return "\n".join(
        "  ".join(c.ljust(w) for c, w in zip(r[:4], widths, strict=True)) + "  " + r[4]
        for r in rows
    )
