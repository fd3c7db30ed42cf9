r"""Sensor definitions and their seeded, per-sample errors.

Five sensors, each a frozen dataclass that reads and writes one sub-table of a
future ``[sensors]`` table of a design (dotted keys ``sensors.gyro.noise_density``):
:class:`Gyro`, :class:`Accelerometer` (white noise, bias random walk, turn-on bias,
range, rate), :class:`PositionFix` (rate, noise, latency; presets
``"motion-capture"``, ``"gnss-like"``, ``"rtk-gnss"``), :class:`Heading` and
:class:`JointEncoder` (resolution -> quantisation).  :class:`SensorSuite` holds one
of each.  Values and their sources: docs/assumptions.md §21; conventions:
docs/sensing.md.

**Density convention.**  ``noise_density`` is the *one-sided* amplitude spectral
density :math:`n` of the white measurement noise [unit/√Hz]: its power spectral
density is :math:`n^2` on :math:`0 \le f \le f_s/2`, so one sample has
:math:`\sigma = n\sqrt{f_s/2}`.  (Allan-variance "random walk" coefficients and
Kalibr / rotors_simulator densities are two-sided, :math:`\sigma = N\sqrt{f_s}`:
:math:`n = \sqrt2\,N`.)  ``bias_random_walk`` :math:`K` is the diffusion of the bias,
:math:`\operatorname{Var}[b(t) - b(0)] = K^2 t` (IEEE Std 952's rate random walk).

**Errors are drawn per sensor sample**, from a generator seeded by ``(seed,
sensor)`` (:func:`sensor_rng`): sample :math:`k` at :math:`t_k = k / f_s` always gets
the same error, whatever steps the integrator takes (:class:`SensorStream`).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

__all__ = [
    "Gyro", "Accelerometer", "PositionFix", "Heading", "JointEncoder", "SensorSuite",
    "POSITION_PRESETS", "SENSOR_KEYS", "SensorStream", "sensor_rng", "white_noise_std",
]

G0 = 9.80665  # standard gravity [m/s^2], for the "g" in datasheet units


def _f(default: Any, unit: str, source: str, doc: str) -> Any:
    return field(default=default, metadata={"unit": unit, "source": source, "doc": doc})


def white_noise_std(noise_density: float, rate: float) -> float:
    r"""Standard deviation of one sample of white noise of one-sided density ``n``.

    Parameters
    ----------
    noise_density : float
        One-sided amplitude spectral density :math:`n` [unit/√Hz].
    rate : float
        Sample rate :math:`f_s` [Hz].

    Returns
    -------
    float
        :math:`\sigma = n\sqrt{f_s/2}` [unit].

    Examples
    --------
    >>> round(white_noise_std(1e-3, 200.0), 12)
    0.01
    """
    return float(noise_density) * math.sqrt(float(rate) / 2.0)


def _unknown(key: str, allowed: list[str], source: str) -> ValueError:
    near = difflib.get_close_matches(key, allowed, n=2, cutoff=0.6)
    hint = f" (did you mean {' or '.join(map(repr, near))}?)" if near else ""
    return ValueError(f"{source}: unknown key {key!r}{hint}; allowed: {', '.join(allowed)}")


class _Sensor:
    """Validation and dict I/O shared by the sensor dataclasses."""

    KEY: ClassVar[str] = ""
    _positive: ClassVar[tuple[str, ...]] = ("rate",)
    _integer: ClassVar[tuple[str, ...]] = ()

    def _check(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            key = f"sensors.{self.KEY}.{f.name}"
            unit = f.metadata.get("unit", "")
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise ValueError(f"{key} = {value!r}: must be a real number [{unit}]")
            if f.name in self._integer:
                if not (math.isfinite(value) and value == int(value) and value >= 2):
                    raise ValueError(f"{key} = {value!r}: must be a whole number >= 2 [{unit}]")
                object.__setattr__(self, f.name, int(value))
                continue
            value = float(value)
            object.__setattr__(self, f.name, value)
            if not math.isfinite(value):
                raise ValueError(f"{key} = {value!r}: must be finite [{unit}]")
            if f.name in self._positive and not value > 0.0:
                raise ValueError(f"{key} = {value!r}: must be > 0 [{unit}]")
            if not value >= 0.0:
                raise ValueError(f"{key} = {value!r}: must be >= 0 [{unit}]")

    def __post_init__(self) -> None:
        self._check()

    @property
    def period(self) -> float:
        """Sample period ``1 / rate`` [s]."""
        return 1.0 / self.rate  # type: ignore[attr-defined]

    def to_dict(self) -> dict[str, Any]:
        """The fields as ``{name: value}`` (the sensor's sub-table of ``[sensors]``).

        Returns
        -------
        dict
        """
        return dataclasses.asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], *, source: str = "sensors"):
        """Build from a mapping of field names; absent fields keep their defaults.

        Parameters
        ----------
        values : mapping
            ``{field: value}`` (the sensor's sub-table).
        source : str
            Prefix of error messages (a file name).

        Raises
        ------
        ValueError
            Naming the dotted key (``sensors.<sensor>.<field>``) of an unknown field
            or a bad value.
        """
        allowed = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
        for k in values:
            if k not in allowed:
                raise _unknown(f"sensors.{cls.KEY}.{k}",
                               [f"sensors.{cls.KEY}.{a}" for a in allowed], source)
        try:
            return cls(**values)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None

    def replace(self, **changes: Any):
        """A copy with some fields changed, validated like a new sensor.

        Parameters
        ----------
        **changes
            Field name -> new value.
        """
        return type(self).from_dict({**self.to_dict(), **changes}, source="replace()")


@dataclass(frozen=True)
class _Inertial(_Sensor):
    """White noise + bias random walk + turn-on bias, saturated at ``±range``."""

    _positive: ClassVar[tuple[str, ...]] = ("rate", "range")

    def error_sequence(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        r"""The white noise and the bias of ``n`` consecutive samples, three axes.

        .. math::

            w_k \sim \mathcal N(0, n^2 f_s/2), \qquad
            b_0 \sim \mathcal N(0, \sigma_{b0}^2), \quad
            b_{k+1} = b_k + K\sqrt{1/f_s}\;\eta_k,\ \eta_k \sim \mathcal N(0, 1)

        Parameters
        ----------
        n : int
            Number of samples (sample ``k`` is at ``t_k = k / rate``).
        rng : numpy.random.Generator
            The sensor's generator (:func:`sensor_rng`).

        Returns
        -------
        white, bias : ndarray, shape (n, 3)
        """
        sigma = white_noise_std(self.noise_density, self.rate)  # type: ignore[attr-defined]
        # white noise and bias from two child streams, each read in sample order, so a
        # longer run extends both sequences instead of redrawing them
        rng_white, rng_bias = rng.spawn(2)
        white = rng_white.standard_normal((n, 3)) * sigma
        b0 = rng_bias.standard_normal(3) * self.bias_initial_std  # type: ignore[attr-defined]
        steps = rng_bias.standard_normal((n, 3)) * (
            self.bias_random_walk * math.sqrt(self.period))  # type: ignore[attr-defined]
        steps[0] = 0.0
        bias = b0 + np.cumsum(steps, axis=0)
        return white, bias

    def measure(self, true: np.ndarray, error: np.ndarray) -> np.ndarray:
        """``true + error`` clipped to ``±range`` (the sensor's saturation).

        Parameters
        ----------
        true : array_like, shape (..., 3)
        error : array_like, shape (..., 3)
        """
        r = self.range  # type: ignore[attr-defined]
        return np.clip(np.asarray(true, float) + error, -r, r)


@dataclass(frozen=True)
class Gyro(_Inertial):
    """Three-axis rate gyro at the body origin, body axes.

    Measures :math:`\\omega_m = \\operatorname{sat}(\\omega + b + w)` (the plant's
    ``wx, wy, wz``).  Defaults: the ADIS16448 values used by rotors_simulator,
    converted to one-sided densities (docs/assumptions.md §21).
    """

    KEY: ClassVar[str] = "gyro"
    noise_density: float = _f(math.sqrt(2) * 2.0 * 35.0 / 3600.0 * math.pi / 180.0,
                              "rad/s/√Hz", "§21 (ADIS16448 via rotors_simulator, one-sided)",
                              "one-sided white-noise density")
    bias_random_walk: float = _f(2.0 * 4.0 / 3600.0 * math.pi / 180.0, "rad/s/√s",
                                 "§21 (ADIS16448 via rotors_simulator)",
                                 "bias diffusion: Var[b(t)-b(0)] = K² t")
    bias_initial_std: float = _f(0.5 * math.pi / 180.0, "rad/s", "§21",
                                 "turn-on bias standard deviation")
    range: float = _f(1000.0 * math.pi / 180.0, "rad/s", "§21 (ADIS16448)", "saturation ±range")
    rate: float = _f(1000.0, "Hz", "§21 (assumption)", "sample rate")


@dataclass(frozen=True)
class Accelerometer(_Inertial):
    r"""Three-axis accelerometer at the body origin, body axes.

    Measures the specific force :math:`f = R^\mathsf{T}(\dot v + g e_3)` (z up: at
    hover :math:`f = (0, 0, g)`), plus bias and white noise, saturated.  Defaults:
    ADIS16448 via rotors_simulator, one-sided (docs/assumptions.md §21).
    """

    KEY: ClassVar[str] = "accel"
    noise_density: float = _f(math.sqrt(2) * 2.0 * 2.0e-3, "m/s²/√Hz",
                              "§21 (ADIS16448 via rotors_simulator, one-sided)",
                              "one-sided white-noise density")
    bias_random_walk: float = _f(2.0 * 3.0e-3, "m/s²/√s", "§21 (ADIS16448 via rotors_simulator)",
                                 "bias diffusion: Var[b(t)-b(0)] = K² t")
    bias_initial_std: float = _f(20.0e-3 * G0, "m/s²", "§21", "turn-on bias standard deviation")
    range: float = _f(18.0 * G0, "m/s²", "§21 (ADIS16448)", "saturation ±range")
    rate: float = _f(1000.0, "Hz", "§21 (assumption)", "sample rate")


#: Position-fix presets: name -> field values (docs/assumptions.md §21 gives each source).
POSITION_PRESETS: dict[str, dict[str, float]] = {
    "motion-capture": {"rate": 100.0, "noise_horizontal": 1.0e-3, "noise_vertical": 1.0e-3,
                       "latency": 0.010},
    "gnss-like": {"rate": 10.0, "noise_horizontal": 1.5, "noise_vertical": 3.0,
                  "latency": 0.100},
    "rtk-gnss": {"rate": 10.0, "noise_horizontal": 0.02, "noise_vertical": 0.04,
                 "latency": 0.050},
}


@dataclass(frozen=True)
class PositionFix(_Sensor):
    """A position fix of the body origin in world axes, taken at ``t_k = k / rate`` and
    delivered ``latency`` later, with white noise of standard deviation ``noise_*`` per
    fix and axis (a per-fix σ, as receivers and tracking systems specify it; its
    one-sided density is ``σ / sqrt(rate / 2)``).  Default: the ``"motion-capture"``
    preset; ``PositionFix.preset("gnss-like")`` or ``from_dict({"preset": ...})``.
    """

    KEY: ClassVar[str] = "position"
    rate: float = _f(100.0, "Hz", "§21 motion-capture (assumption)", "fix rate")
    noise_horizontal: float = _f(1.0e-3, "m", "§21 motion-capture (assumption)",
                                 "σ per fix, x and y")
    noise_vertical: float = _f(1.0e-3, "m", "§21 motion-capture (assumption)", "σ per fix, z")
    latency: float = _f(0.010, "s", "§21 motion-capture (assumption)",
                        "delay from the fix's time to its use")

    @classmethod
    def preset(cls, name: str) -> PositionFix:
        """The named preset (:data:`POSITION_PRESETS`).

        Parameters
        ----------
        name : {"motion-capture", "gnss-like", "rtk-gnss"}

        Raises
        ------
        ValueError
            For an unknown name, listing the presets.
        """
        if name not in POSITION_PRESETS:
            raise ValueError(f"sensors.position.preset = {name!r}: must be one of "
                             + ", ".join(map(repr, POSITION_PRESETS)))
        return cls(**POSITION_PRESETS[name])

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], *, source: str = "sensors"):
        """Like :meth:`_Sensor.from_dict`; a ``preset`` key starts from that preset.

        Parameters
        ----------
        values : mapping
            ``{field: value}``, optionally ``preset = "<name>"``.
        source : str
            Prefix of error messages.
        """
        values = dict(values)
        if "preset" in values:
            name = values.pop("preset")
            if not isinstance(name, str) or name not in POSITION_PRESETS:
                raise ValueError(f"{source}: sensors.position.preset = {name!r}: must be one "
                                 "of " + ", ".join(map(repr, POSITION_PRESETS)))
            values = {**POSITION_PRESETS[name], **values}
        return _Sensor.from_dict.__func__(cls, values, source=source)  # type: ignore

    @property
    def noise_std(self) -> np.ndarray:
        """Per-axis σ ``(h, h, v)`` [m]."""
        h, v = self.noise_horizontal, self.noise_vertical
        return np.array([h, h, v])

    @property
    def delay_samples(self) -> int:
        """Latency in whole fix periods, rounded up (how many fixes are in flight)."""
        return int(math.ceil(self.latency * self.rate - 1e-9))

    def error_sequence(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """White errors of ``n`` fixes, shape ``(n, 3)`` [m].

        Parameters
        ----------
        n : int
        rng : numpy.random.Generator
        """
        return rng.standard_normal((n, 3)) * self.noise_std

    def measure(self, true: np.ndarray, error: np.ndarray) -> np.ndarray:
        """``true + error`` (no saturation).

        Parameters
        ----------
        true, error : array_like, shape (..., 3)
        """
        return np.asarray(true, float) + error


@dataclass(frozen=True)
class Heading(_Sensor):
    """A heading (yaw) reference: a magnetometer's or the tracking system's yaw, with
    white noise ``noise`` per sample [rad] (docs/assumptions.md §21: an assumption)."""

    KEY: ClassVar[str] = "heading"
    rate: float = _f(50.0, "Hz", "§21 (assumption)", "sample rate")
    noise: float = _f(math.radians(1.0), "rad", "§21 (assumption)", "σ per sample")

    def error_sequence(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """White errors of ``n`` samples, shape ``(n,)`` [rad].

        Parameters
        ----------
        n : int
        rng : numpy.random.Generator
        """
        return rng.standard_normal(n) * self.noise

    def measure(self, true: np.ndarray, error: np.ndarray) -> np.ndarray:
        """``true + error`` wrapped to ``(-π, π]``.

        Parameters
        ----------
        true, error : array_like
        """
        a = np.asarray(true, float) + error
        return np.pi - np.mod(np.pi - a, 2 * np.pi)


@dataclass(frozen=True)
class JointEncoder(_Sensor):
    r"""The joint's angle encoder: ``counts`` per revolution, quantised to the nearest
    count (mid-tread), :math:`\hat q = \Delta\,\lfloor q/\Delta + 1/2\rfloor`,
    :math:`\Delta = 2\pi/\text{counts}`; the error lies in :math:`[-\Delta/2, \Delta/2)`.
    """

    KEY: ClassVar[str] = "encoder"
    _integer: ClassVar[tuple[str, ...]] = ("counts",)
    counts: int = _f(4096, "1/rev", "§21 (assumption: a 12-bit absolute encoder)",
                     "counts per revolution")
    rate: float = _f(1000.0, "Hz", "§21 (assumption)", "sample rate")

    @property
    def lsb(self) -> float:
        """One count, ``2π / counts`` [rad]."""
        return 2.0 * math.pi / self.counts

    def measure(self, true: np.ndarray, error: np.ndarray | None = None) -> np.ndarray:
        """The quantised angle (``error`` is unused: the encoder has no noise).

        Parameters
        ----------
        true : array_like
            Joint angle ``q1`` [rad].
        error : None
        """
        q = self.lsb
        return q * np.floor(np.asarray(true, float) / q + 0.5)


#: Sub-table name -> sensor class, in the order of their generator streams.
SENSOR_KEYS: dict[str, type[_Sensor]] = {
    "gyro": Gyro, "accel": Accelerometer, "position": PositionFix, "heading": Heading,
    "encoder": JointEncoder,
}
_STREAM_ID = {k: i + 1 for i, k in enumerate(SENSOR_KEYS)}


def sensor_rng(seed: int, sensor: str) -> np.random.Generator:
    """The generator of one sensor's errors: ``default_rng([seed, id(sensor)])``.

    Each sensor has its own stream, so changing one sensor's rate or adding a sensor
    leaves the others' errors unchanged.

    Parameters
    ----------
    seed : int
        The run's seed (>= 0).
    sensor : str
        One of :data:`SENSOR_KEYS`.

    Examples
    --------
    >>> a = sensor_rng(7, "gyro").standard_normal(2)
    >>> bool((a == sensor_rng(7, "gyro").standard_normal(2)).all())
    True
    """
    if sensor not in _STREAM_ID:
        raise ValueError(f"sensor = {sensor!r}: must be one of {', '.join(_STREAM_ID)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"sensors.seed = {seed!r}: must be a whole number >= 0")
    return np.random.default_rng([int(seed), _STREAM_ID[sensor]])


@dataclass(frozen=True)
class SensorSuite:
    """One of each sensor and the seed of their errors: the ``[sensors]`` table.

    Attributes
    ----------
    gyro : Gyro
    accel : Accelerometer
    position : PositionFix
    heading : Heading
    encoder : JointEncoder
    seed : int
        Seed of every sensor's error stream (:func:`sensor_rng`).

    Examples
    --------
    >>> s = SensorSuite.from_dict({"gyro.noise_density": 1e-3,
    ...                            "position": {"preset": "gnss-like"}})
    >>> s.gyro.noise_density, s.position.rate
    (0.001, 10.0)
    >>> SensorSuite.from_dict({"gyro": {"noise_density": -1.0}})
    Traceback (most recent call last):
    ...
    ValueError: sensors: sensors.gyro.noise_density = -1.0: must be >= 0 [rad/s/√Hz]
    """

    gyro: Gyro = field(default_factory=Gyro)
    accel: Accelerometer = field(default_factory=Accelerometer)
    position: PositionFix = field(default_factory=PositionFix)
    heading: Heading = field(default_factory=Heading)
    encoder: JointEncoder = field(default_factory=JointEncoder)
    seed: int = 0

    def __post_init__(self) -> None:
        for key, cls in SENSOR_KEYS.items():
            if not isinstance(getattr(self, key), cls):
                raise ValueError(f"sensors.{key}: must be a {cls.__name__}, got "
                                 f"{type(getattr(self, key)).__name__}")
        sensor_rng(self.seed, "gyro")  # validates the seed

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], *, source: str = "sensors") -> SensorSuite:
        """Build from the ``[sensors]`` table: nested sub-tables or dotted keys.

        Parameters
        ----------
        values : mapping
            ``{"gyro": {"noise_density": ...}, ...}`` or ``{"gyro.noise_density": ...}``
            (a leading ``"sensors."`` is accepted), and ``seed``.
        source : str
            Prefix of error messages (a file name).

        Raises
        ------
        ValueError
            Naming the dotted key of an unknown sensor or field or a bad value.
        """
        nested: dict[str, dict[str, Any]] = {k: {} for k in SENSOR_KEYS}
        seed = 0
        allowed = [*SENSOR_KEYS, "seed"]
        for key, value in values.items():
            parts = key.split(".")
            if parts[0] == "sensors":
                parts = parts[1:]
            head = parts[0] if parts else ""
            if head == "seed" and len(parts) == 1:
                seed = value
                continue
            if head not in SENSOR_KEYS:
                raise _unknown(f"sensors.{'.'.join(parts)}",
                               [f"sensors.{a}" for a in allowed], source)
            if len(parts) == 1:
                if not isinstance(value, Mapping):
                    raise ValueError(f"{source}: sensors.{head} = {value!r}: must be a table")
                nested[head].update(value)
            else:
                nested[head][".".join(parts[1:])] = value
        kwargs = {k: SENSOR_KEYS[k].from_dict(v, source=source) for k, v in nested.items()}
        try:
            return cls(**kwargs, seed=seed)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        """The ``[sensors]`` table as nested dicts (``from_dict(to_dict())`` is equal).

        Returns
        -------
        dict
        """
        return {**{k: getattr(self, k).to_dict() for k in SENSOR_KEYS}, "seed": self.seed}

    def ticks(self, base_rate: float) -> dict[str, int]:
        """How many ticks of a base rate each sensor's sample period is, for a
        multi-rate loop that steps at ``base_rate``.

        Parameters
        ----------
        base_rate : float
            The loop's base rate [Hz] (the fastest, e.g. the IMU's).

        Returns
        -------
        dict
            Sensor key -> whole number of base ticks per sample.

        Raises
        ------
        ValueError
            Naming ``sensors.<sensor>.rate`` if it does not divide ``base_rate``, or the
            position fix's latency if it is not a whole number of ticks.

        Examples
        --------
        >>> SensorSuite().ticks(1000.0)
        {'gyro': 1, 'accel': 1, 'position': 10, 'heading': 20, 'encoder': 1}
        """
        if isinstance(base_rate, bool) or not isinstance(base_rate, (int, float, np.floating)) \
                or not (math.isfinite(base_rate) and base_rate > 0):
            raise ValueError(f"base_rate = {base_rate!r}: must be finite and > 0 [Hz]")
        out = {}
        for key in SENSOR_KEYS:
            rate = getattr(self, key).rate
            ratio = base_rate / rate
            n = round(ratio)
            if n < 1 or abs(ratio - n) > 1e-9 * ratio:
                raise ValueError(f"sensors.{key}.rate = {rate!r}: must divide the base rate "
                                 f"{base_rate:g} Hz (whole ticks per sample; got {ratio:.6g})")
            out[key] = int(n)
        lat = self.position.latency * base_rate
        if abs(lat - round(lat)) > 1e-6:
            raise ValueError(f"sensors.position.latency = {self.position.latency!r}: must be a "
                             f"whole number of base ticks (1/{base_rate:g} s)")
        return out

    def noise_densities(self) -> dict[str, float]:
        r"""One-sided white-noise density of each measured signal [unit/√Hz], for
        weighting the noise inputs ``<signal>_noise`` of the linear analysis.

        Gyro and accelerometer: their ``noise_density``.  Heading and position fix:
        :math:`\sigma/\sqrt{f_s/2}`.  Encoder: its quantisation as white noise of
        variance :math:`\Delta^2/12`, :math:`\Delta/\sqrt{12}/\sqrt{f_s/2}` -- its total
        power; a joint turning at constant speed makes it a sawtooth (tones at
        multiples of speed/Δ), not white.  Biases are not white and are not included.

        Returns
        -------
        dict
            Signal name (``wx_gyro``, ..., ``fz_acc``, ``psi_heading``, ``x_fix``, ...,
            ``q1_enc``) -> density.
        """
        def per_sample(sigma: float, rate: float) -> float:
            return sigma / math.sqrt(rate / 2.0)

        h = per_sample(self.position.noise_horizontal, self.position.rate)
        v = per_sample(self.position.noise_vertical, self.position.rate)
        out = {f"w{a}_gyro": self.gyro.noise_density for a in "xyz"}
        out.update({f"f{a}_acc": self.accel.noise_density for a in "xyz"})
        out["psi_heading"] = per_sample(self.heading.noise, self.heading.rate)
        out.update({"x_fix": h, "y_fix": h, "z_fix": v})
        out["q1_enc"] = per_sample(self.encoder.lsb / math.sqrt(12.0), self.encoder.rate)
        return out

    def stream(self, sensor: str, duration: float) -> SensorStream:
        """The samples of one sensor over ``[0, duration]`` with this suite's seed.

        Parameters
        ----------
        sensor : str
            One of :data:`SENSOR_KEYS`.
        duration : float
            Length of the run [s].
        """
        if sensor not in SENSOR_KEYS:
            raise ValueError(f"sensor = {sensor!r}: must be one of {', '.join(SENSOR_KEYS)}")
        return SensorStream(getattr(self, sensor), duration, sensor_rng(self.seed, sensor))


class SensorStream:
    """The samples of one sensor along a run, errors drawn once per sample.

    Sample ``k`` is taken at ``t_k = k / rate`` (``k = 0 .. n-1``, ``t_{n-1} <=
    duration``) and becomes available at ``t_k + latency`` (position fix) or at
    ``t_k``; between samples the consumer holds the last one (ZOH).  Its error is
    ``errors[k]`` however the simulation steps (:meth:`available`).

    Parameters
    ----------
    sensor : Gyro, Accelerometer, PositionFix, Heading or JointEncoder
    duration : float
        Length of the run [s] (>= 0).
    rng : numpy.random.Generator
        The sensor's generator (:func:`sensor_rng`).

    Attributes
    ----------
    times : ndarray, shape (n,)
        Sample instants ``t_k`` [s].
    errors : ndarray
        Per-sample error: white + bias for the inertial sensors, white for the
        position fix and the heading, zeros for the encoder.
    white, bias : ndarray or None
        The inertial sensors' two parts.
    """

    def __init__(self, sensor: _Sensor, duration: float, rng: np.random.Generator) -> None:
        if not (math.isfinite(duration) and duration >= 0):
            raise ValueError(f"duration = {duration!r}: must be finite and >= 0 [s]")
        self.sensor = sensor
        n = int(math.floor(duration * sensor.rate + 1e-9)) + 1  # type: ignore[attr-defined]
        self.times = np.arange(n) * sensor.period
        self.white = self.bias = None
        if isinstance(sensor, _Inertial):
            self.white, self.bias = sensor.error_sequence(n, rng)
            self.errors = self.white + self.bias
        elif isinstance(sensor, JointEncoder):
            self.errors = np.zeros(n)
        else:
            self.errors = sensor.error_sequence(n, rng)  # type: ignore[attr-defined]
        self.latency = float(getattr(sensor, "latency", 0.0))

    def __len__(self) -> int:
        return len(self.times)

    def available(self, t: float) -> int:
        """Index of the newest sample available at time ``t`` (``-1`` before the first).

        Parameters
        ----------
        t : float
            Simulation time [s].
        """
        # Guard the floor against t_k computed as k * period landing just below k / rate.
        k = int(math.floor((t - self.latency) * self.sensor.rate + 1e-9))  # type: ignore
        return min(k, len(self.times) - 1) if k >= 0 else -1

    def measure(self, k: int, true: np.ndarray) -> np.ndarray:
        """Measurement ``k`` given the true value at ``times[k]``.

        Parameters
        ----------
        k : int
            Sample index.
        true : array_like
            The measured quantity at ``times[k]``.
        """
        return self.sensor.measure(true, self.errors[k])  # type: ignore[attr-defined]
