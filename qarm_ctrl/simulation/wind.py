r"""Wind: a steady component plus a 1-cosine gust, as a drag force on the vehicle
(issue 12, item 7).

The wind velocity :math:`w(t)` (world axes) is the steady ``velocity`` plus, from
``gust_start`` over ``gust_duration`` :math:`T`, the classic 1-cosine gust

.. math::  w_g(t) = \tfrac{A}{2}\Bigl(1 - \cos\frac{2\pi (t - t_0)}{T}\Bigr),

with ``gust_amplitude`` :math:`A` (a vector: the gust's peak velocity).  The air
pushes the vehicle with the quadratic drag of its velocity relative to the air,

.. math::  F_w = \tfrac12 \rho\, C_D A_{ref}\, |w - v|\,(w - v),

applied at the body origin (docs/assumptions.md §25), with ``drag_area``
:math:`C_D A_{ref}` and ``air_density`` :math:`\rho`.  :meth:`Wind.signals` gives
:math:`w` as three :class:`~qarm_ctrl.simulation.signals.Signal` (the gust by quintic
Hermite interpolation on 32 segments, within 1e-9 of its amplitude), which the compiled
engine evaluates inside its right-hand side.

**Dryden turbulence** (``turbulence = "dryden"``, docs/assumptions.md §26): the
MIL-F-8785C low-altitude Dryden forms (the continuous spectra also in MIL-HDBK-1797),
frozen turbulence carried past the vehicle at the airspeed :math:`V` (for a hovering
vehicle, the steady wind's speed).  The one-sided spectra in the temporal frequency
:math:`\omega` [rad/s] are

.. math::

    \Phi_u(\omega) = \frac{2\sigma_u^2 L_u}{\pi V}\,\frac{1}{1 + (L_u\omega/V)^2},\qquad
    \Phi_{v,w}(\omega) = \frac{\sigma^2 L}{\pi V}\,
        \frac{1 + 3(L\omega/V)^2}{\bigl(1 + (L\omega/V)^2\bigr)^2},

each integrating to :math:`\sigma^2` over :math:`0 \le \omega < \infty`
(:func:`dryden_psd`); :math:`u` is along the steady wind's horizontal direction
(world :math:`x` in still air), :math:`v` horizontal across it, :math:`w` vertical.
Each component is the output of its forming filter (:func:`dryden_filter`, driven by
unit white noise) sampled **exactly** on a fixed grid ``turbulence_dt``: the filter's
state is drawn from its stationary covariance at t = 0 and propagated by the exact
discretisation :math:`x_{k+1} = \Phi x_k + w_k`, :math:`w_k \sim N(0, Q_d)`
(:math:`\Phi = e^{A\,dt}`, :math:`Q_d` by Van Loan's method), with one seeded stream
per component (``turbulence_seed``).  The samples are joined linearly into a
:class:`~qarm_ctrl.simulation.signals.Signal` the engine reads like the gust, so the
field is a function of time alone, whatever steps the integrator takes; a longer run
with the same seed starts with the same field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numba
import numpy as np
import scipy.linalg

from qarm_ctrl.simulation.signals import Signal, pack_signals

__all__ = ["Wind", "WIND_KEYS", "GUST_SEGMENTS", "TURBULENCE_MODELS", "INTENSITY_PRESETS",
           "dryden_psd", "dryden_filter", "low_altitude_scales", "dryden_samples"]

#: Keys of a scenario's ``[wind]`` table.
WIND_KEYS = ("velocity", "gust_start", "gust_duration", "gust_amplitude", "drag_area",
             "air_density", "turbulence", "turbulence_intensity", "turbulence_length",
             "turbulence_altitude", "turbulence_airspeed", "turbulence_seed",
             "turbulence_dt")
#: Quintic Hermite segments of the gust.
GUST_SEGMENTS = 32
#: Values of ``turbulence``.
TURBULENCE_MODELS = ("none", "dryden")
#: MIL-F-8785C's wind speed at 20 ft, W20 [m/s], of its low-altitude intensities
#: (15, 30, 45 knots).
INTENSITY_PRESETS = {"light": 15 * 0.514444, "moderate": 30 * 0.514444,
                     "severe": 45 * 0.514444}
_FT = 0.3048
#: MIL-F-8785C's low-altitude range: 10 ft to 1000 ft [m].
LOW_ALTITUDE_RANGE = (10 * _FT, 1000 * _FT)
#: The longest grid step of the turbulence record [s] (the default is this, or a
#: twentieth of the shortest L/V if that is shorter).
TURBULENCE_DT_MAX = 0.01
#: The seed sequence's tag of the turbulence streams ``[seed, tag, component]`` (the
#: sensors' streams are ``[seed, id]``: a shared seed gives unrelated numbers).
_STREAM_TAG = 0x44525944


def low_altitude_scales(altitude: float, w20: float) -> tuple[tuple[float, float, float],
                                                                 tuple[float, float, float]]:
    r"""MIL-F-8785C's low-altitude Dryden scales at ``altitude`` [m] for the wind speed at
    20 ft ``w20`` [m/s]: ``((sigma_u, sigma_v, sigma_w), (L_u, L_v, L_w))`` [m/s, m].

    With h in feet, :math:`L_w = h`, :math:`L_u = L_v = h / (0.177 + 0.000823 h)^{1.2}`,
    :math:`\sigma_w = 0.1 W_{20}`, :math:`\sigma_u = \sigma_v = \sigma_w / (0.177 +
    0.000823 h)^{0.4}` (valid for 10 ft <= h <= 1000 ft).

    Parameters
    ----------
    altitude : float
        Height above ground [m], within :data:`LOW_ALTITUDE_RANGE`.
    w20 : float
        Wind speed at 20 ft [m/s] (:data:`INTENSITY_PRESETS`).
    """
    h = altitude / _FT
    a = 0.177 + 0.000823 * h
    L_w, L_uv = h * _FT, h / a ** 1.2 * _FT
    s_w = 0.1 * w20
    s_uv = s_w / a ** 0.4
    return (s_uv, s_uv, s_w), (L_uv, L_uv, L_w)


def dryden_psd(omega, sigma: float, length: float, airspeed: float, component: str
               ) -> np.ndarray:
    r"""The one-sided Dryden spectrum :math:`\Phi(\omega)` [(m/s)^2/(rad/s)] of one
    component (module notes): ``component`` ``"u"`` (longitudinal) or ``"v"``/``"w"``.

    Parameters
    ----------
    omega : array_like
        Temporal frequency [rad/s], >= 0.
    sigma, length, airspeed : float
        :math:`\sigma` [m/s], :math:`L` [m], :math:`V` [m/s].
    component : str
        ``"u"``, ``"v"`` or ``"w"``.
    """
    x = length * np.asarray(omega, dtype=float) / airspeed
    if component == "u":
        return 2 * sigma**2 * length / (math.pi * airspeed) / (1 + x * x)
    return sigma**2 * length / (math.pi * airspeed) * (1 + 3 * x * x) / (1 + x * x) ** 2


def dryden_filter(sigma: float, length: float, airspeed: float, component: str
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The forming filter ``(A, B, C)`` of one component, driven by unit white noise
    (:math:`E[n(t)n(s)] = \delta(t - s)`), with :math:`\tau = L/V`:

    * u: :math:`H(s) = \sigma\sqrt{2\tau} / (1 + \tau s)`;
    * v, w: :math:`H(s) = \sigma\sqrt{\tau}\,(1 + \sqrt3\,\tau s)/(1 + \tau s)^2`,

    so that :math:`|H(j\omega)|^2 / \pi` is :func:`dryden_psd` and the output's
    variance is :math:`\sigma^2`.

    Parameters
    ----------
    sigma, length, airspeed : float
        :math:`\sigma` [m/s], :math:`L` [m], :math:`V` [m/s].
    component : str
        ``"u"``, ``"v"`` or ``"w"``.
    """
    tau = length / airspeed
    if component == "u":
        return (np.array([[-1.0 / tau]]), np.array([[1.0 / tau]]),
                np.array([[sigma * math.sqrt(2 * tau)]]))
    k = sigma * math.sqrt(tau)
    A = np.array([[0.0, 1.0], [-1.0 / tau**2, -2.0 / tau]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[k / tau**2, k * math.sqrt(3.0) / tau]])
    return A, B, C


@numba.njit(cache=True, nogil=True)
def _propagate(Phi, Ld, x0, xi, C):  # pragma: no cover - compiled
    n = xi.shape[0]
    out = np.empty(n + 1)
    x = x0.copy()
    out[0] = np.dot(C, x)
    for k in range(n):
        x = Phi @ x + Ld @ xi[k]
        out[k + 1] = np.dot(C, x)
    return out


def dryden_samples(sigma: float, length: float, airspeed: float, component: str,
                   dt: float, n: int, rng: np.random.Generator) -> np.ndarray:
    r"""``n + 1`` exact samples (at 0, dt, ..., n dt) of one stationary Dryden component.

    The filter state starts from its stationary covariance :math:`P` (the Lyapunov
    equation :math:`AP + PA^T + BB^T = 0`) and steps by :math:`\Phi = e^{A\,dt}` plus
    noise of covariance :math:`Q_d = \int_0^{dt} e^{As}BB^Te^{A^Ts}ds` (Van Loan), so
    the samples have the continuous process's statistics exactly, whatever ``dt``.

    Parameters
    ----------
    sigma, length, airspeed : float
        :math:`\sigma` [m/s], :math:`L` [m], :math:`V` [m/s].
    component : str
        ``"u"``, ``"v"`` or ``"w"``.
    dt : float
        Grid step [s].
    n : int
        Number of steps.
    rng : numpy.random.Generator
        The component's stream: the state at t = 0 first, then one draw per step, so
        a longer record with the same stream starts with the same samples.
    """
    A, B, C = dryden_filter(sigma, length, airspeed, component)
    m = A.shape[0]
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    big = np.zeros((2 * m, 2 * m))
    big[:m, :m], big[:m, m:], big[m:, m:] = -A, B @ B.T, A.T
    E = scipy.linalg.expm(big * dt)
    Phi = E[m:, m:].T
    Qd = Phi @ E[:m, m:]
    Qd = 0.5 * (Qd + Qd.T)
    x0 = np.linalg.cholesky(P) @ rng.standard_normal(m)
    xi = rng.standard_normal((n, m))
    return _propagate(np.ascontiguousarray(Phi), np.linalg.cholesky(Qd), x0, xi,
                      np.ascontiguousarray(C[0]))


def _vec(value, key: str) -> tuple[float, float, float]:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        a = np.full(1, np.nan)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"wind.{key} = {value!r}: must be three finite numbers [m/s]")
    return tuple(float(v) for v in a)


def _num(value, key: str, low: float, strict: bool, unit: str) -> float:
    ok = (isinstance(value, (int, float)) and not isinstance(value, bool)
          and math.isfinite(value) and (value > low if strict else value >= low))
    if not ok:
        raise ValueError(f"wind.{key} = {value!r}: must be a finite number "
                         f"{'>' if strict else '>='} {low:g} [{unit}]")
    return float(value)


@dataclass(frozen=True)
class Wind:
    """Steady wind, a 1-cosine gust and Dryden turbulence (see the module notes).

    Parameters
    ----------
    velocity : tuple of 3 float
        Steady wind [m/s], world axes.
    gust_start, gust_duration : float
        t0 >= 0 [s] and T > 0 [s] of the gust (no gust: ``gust_amplitude`` zero).
    gust_amplitude : tuple of 3 float
        The gust's peak velocity A [m/s].
    drag_area : float
        C_D A_ref [m^2], >= 0 (docs/assumptions.md §25: 0.05 m^2 by default).
    air_density : float
        rho [kg/m^3], > 0 (ISA sea level by default).
    turbulence : str
        ``"none"`` (default) or ``"dryden"`` (:data:`TURBULENCE_MODELS`).
    turbulence_intensity : str or tuple of 3 float
        ``(sigma_u, sigma_v, sigma_w)`` [m/s], or a MIL-F-8785C low-altitude level
        ``"light"`` (default), ``"moderate"``, ``"severe"`` (:data:`INTENSITY_PRESETS`,
        the sigmas of :func:`low_altitude_scales` at the altitude).
    turbulence_length : tuple of 3 float or None
        ``(L_u, L_v, L_w)`` [m] > 0; None: MIL-F-8785C's low-altitude scales at the
        altitude.
    turbulence_altitude : float or None
        Height above ground [m] of the low-altitude forms (10 ft to 1000 ft); None:
        the scenario's initial altitude.
    turbulence_airspeed : float or None
        V [m/s] > 0, the speed at which the frozen field passes the vehicle; None: the
        steady wind's horizontal speed (which must then be > 0).
    turbulence_seed : int
        >= 0; one stream per component.
    turbulence_dt : float or None
        The record's grid step [s], at most a fifth of the shortest L/V; None:
        :data:`TURBULENCE_DT_MAX` or a twentieth of the shortest L/V if shorter.
    context : tuple of 2 float or None
        ``(horizon, altitude)``, set by the :class:`~qarm_ctrl.simulation.scenarios.
        Scenario` that holds the wind: the run's duration (how long a record to draw)
        and its initial altitude (the default ``turbulence_altitude``).  Not part of
        the ``[wind]`` table, not compared.
    """

    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_start: float = 0.0
    gust_duration: float = 1.0
    gust_amplitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drag_area: float = 0.05
    air_density: float = 1.225
    turbulence: str = "none"
    turbulence_intensity: str | tuple[float, float, float] = "light"
    turbulence_length: tuple[float, float, float] | None = None
    turbulence_altitude: float | None = None
    turbulence_airspeed: float | None = None
    turbulence_seed: int = 0
    turbulence_dt: float | None = None
    context: tuple[float, float] | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "velocity", _vec(self.velocity, "velocity"))
        object.__setattr__(self, "gust_amplitude", _vec(self.gust_amplitude,
                                                        "gust_amplitude"))
        object.__setattr__(self, "gust_start", _num(self.gust_start, "gust_start", 0.0,
                                                    False, "s"))
        object.__setattr__(self, "gust_duration", _num(self.gust_duration, "gust_duration",
                                                       0.0, True, "s"))
        object.__setattr__(self, "drag_area", _num(self.drag_area, "drag_area", 0.0, False,
                                                   "m^2"))
        object.__setattr__(self, "air_density", _num(self.air_density, "air_density", 0.0,
                                                     True, "kg/m^3"))
        if self.turbulence not in TURBULENCE_MODELS:
            raise ValueError(f"wind.turbulence = {self.turbulence!r}: must be one of "
                             f"{', '.join(map(repr, TURBULENCE_MODELS))}")
        ti = self.turbulence_intensity
        if isinstance(ti, str):
            if ti not in INTENSITY_PRESETS:
                raise ValueError(f"wind.turbulence_intensity = {ti!r}: must be three numbers "
                                 "(sigma_u, sigma_v, sigma_w) [m/s] >= 0 or one of "
                                 f"{', '.join(map(repr, INTENSITY_PRESETS))}")
        else:
            v = _vec(ti, "turbulence_intensity")
            if min(v) < 0.0:
                raise ValueError(f"wind.turbulence_intensity = {list(v)}: must be >= 0 [m/s]")
            object.__setattr__(self, "turbulence_intensity", v)
        if self.turbulence_length is not None:
            v = _vec(self.turbulence_length, "turbulence_length")
            if min(v) <= 0.0:
                raise ValueError(f"wind.turbulence_length = {list(v)}: must be > 0 [m]")
            object.__setattr__(self, "turbulence_length", v)
        for key, unit in (("turbulence_altitude", "m"), ("turbulence_airspeed", "m/s"),
                          ("turbulence_dt", "s")):
            if getattr(self, key) is not None:
                object.__setattr__(self, key, _num(getattr(self, key), key, 0.0, True, unit))
        seed = self.turbulence_seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"wind.turbulence_seed = {seed!r}: must be a whole number >= 0")
        object.__setattr__(self, "turbulence_seed", int(seed))
        if self.turbulence == "dryden" and (self.context is not None or (
                self.turbulence_altitude is not None or (
                    self.turbulence_length is not None
                    and not isinstance(self.turbulence_intensity, str)))):
            self.turbulence_scales()          # every remaining error, at construction

    @classmethod
    def from_dict(cls, data: dict) -> Wind:
        """From a ``[wind]`` table; unknown keys raise, naming the key, and so do
        ``turbulence_*`` keys without ``turbulence = "dryden"``."""
        for k in data:
            if k not in WIND_KEYS:
                raise ValueError(f"unknown key wind.{k}; allowed in [wind]: "
                                 f"{', '.join(WIND_KEYS)}")
        extra = [k for k in data if k.startswith("turbulence_")]
        if extra and data.get("turbulence", "none") == "none":
            raise ValueError(f"wind.{extra[0]} is given but wind.turbulence is 'none'; "
                             "set turbulence = \"dryden\" or remove it")
        data = dict(data)
        for k in ("turbulence_intensity", "turbulence_length"):
            if isinstance(data.get(k), list):
                data[k] = tuple(data[k])
        return cls(**data)

    def to_dict(self) -> dict:
        """The ``[wind]`` table (the turbulence keys only with turbulence, and only the
        ones set)."""
        out = {"velocity": list(self.velocity), "gust_start": self.gust_start,
               "gust_duration": self.gust_duration,
               "gust_amplitude": list(self.gust_amplitude), "drag_area": self.drag_area,
               "air_density": self.air_density}
        if self.turbulence != "none":
            out["turbulence"] = self.turbulence
            ti = self.turbulence_intensity
            out["turbulence_intensity"] = ti if isinstance(ti, str) else list(ti)
            out["turbulence_seed"] = self.turbulence_seed
            for k in ("turbulence_length", "turbulence_altitude", "turbulence_airspeed",
                      "turbulence_dt"):
                v = getattr(self, k)
                if v is not None:
                    out[k] = list(v) if isinstance(v, tuple) else v
        return out

    def bound(self, horizon: float, altitude: float) -> Wind:
        """This wind in a scenario of duration ``horizon`` [s] starting at ``altitude``
        [m] (:attr:`context`; validates the turbulence there).

        Parameters
        ----------
        horizon : float
            The run's duration [s].
        altitude : float
            The initial altitude [m] (the default ``turbulence_altitude``).
        """
        if self.turbulence == "none":
            return self
        return dataclasses.replace(self, context=(float(horizon), float(altitude)))

    @property
    def drag_coefficient(self) -> float:
        """k = rho C_D A / 2 [kg/m]: F = k |w - v| (w - v)."""
        return 0.5 * self.air_density * self.drag_area

    # -- turbulence ------------------------------------------------------------------
    def axes(self) -> np.ndarray:
        """The turbulence components' directions in world axes, rows u, v, w: u along
        the steady wind's horizontal part (world x if there is none), v = e_z x u, w =
        e_z."""
        h = np.array([self.velocity[0], self.velocity[1], 0.0])
        n = float(np.linalg.norm(h))
        u = h / n if n > 0.0 else np.array([1.0, 0.0, 0.0])
        return np.array([u, [-u[1], u[0], 0.0], [0.0, 0.0, 1.0]])

    def turbulence_scales(self) -> dict:
        """The Dryden parameters in use: ``sigma`` (3) [m/s], ``length`` (3) [m],
        ``airspeed`` [m/s], ``dt`` [s], ``altitude`` [m] (None if not used).

        Raises
        ------
        ValueError
            Naming the key: no altitude where the low-altitude forms need one, or one
            outside 10-1000 ft; no airspeed and no horizontal steady wind; a grid step
            longer than a fifth of the shortest L/V.
        """
        ti, L = self.turbulence_intensity, self.turbulence_length
        altitude = None
        if isinstance(ti, str) or L is None:
            altitude = self.turbulence_altitude
            if altitude is None and self.context is not None:
                altitude = self.context[1]
            lo, hi = LOW_ALTITUDE_RANGE
            if altitude is None or not lo <= altitude <= hi:
                raise ValueError(
                    f"wind.turbulence_altitude = {altitude!r}: MIL-F-8785C's low-altitude "
                    f"Dryden scales hold from {lo:g} m (10 ft) to {hi:g} m (1000 ft); give "
                    "an altitude there, or turbulence_intensity and turbulence_length as "
                    "numbers")
            w20 = INTENSITY_PRESETS[ti] if isinstance(ti, str) else 0.0
            sig_alt, len_alt = low_altitude_scales(altitude, w20)
            sigma = sig_alt if isinstance(ti, str) else ti
            length = len_alt if L is None else L
        else:
            sigma, length = ti, L
        V = self.turbulence_airspeed
        if V is None:
            V = float(math.hypot(self.velocity[0], self.velocity[1]))
            if V <= 0.0:
                raise ValueError(
                    "wind.turbulence_airspeed: not given, and the steady wind "
                    f"{list(self.velocity)} has no horizontal part to carry the frozen "
                    "turbulence past a hovering vehicle; give turbulence_airspeed > 0 [m/s]")
        tmin = min(length) / V
        dt = self.turbulence_dt
        if dt is None:
            dt = min(TURBULENCE_DT_MAX, tmin / 20.0)
        elif dt > tmin / 5.0:
            raise ValueError(f"wind.turbulence_dt = {dt!r}: must be at most a fifth of the "
                             f"shortest L/V = {tmin:.4g} s (the record is joined linearly "
                             "between its samples)")
        return {"sigma": tuple(float(v) for v in sigma),
                "length": tuple(float(v) for v in length), "airspeed": float(V),
                "dt": float(dt), "altitude": altitude}

    def turbulence_record(self, horizon: float | None = None
                          ) -> tuple[np.ndarray, np.ndarray]:
        """The turbulence samples: ``(t, w)`` with t (n,) on the grid from 0 past the
        horizon and w (3, n) [m/s] in world axes (:meth:`axes` times the exact samples of
        the u, v, w components, :func:`dryden_samples`, each from its stream
        ``default_rng([seed, tag, component])``).  Cached per horizon.

        Parameters
        ----------
        horizon : float or None
            How long a record [s]; None: the scenario's duration (:attr:`context`).
        """
        if horizon is None:
            if self.context is None:
                raise ValueError("wind.turbulence: the record's length is the run's; use "
                                 "the wind in a Scenario or pass horizon")
            horizon = self.context[0]
        cache = self.__dict__.setdefault("_records", {})
        if horizon not in cache:
            sc = self.turbulence_scales()
            dt = sc["dt"]
            n = int(math.ceil(horizon / dt)) + 2
            comp = np.empty((3, n + 1))
            for k, name in enumerate("uvw"):
                rng = np.random.default_rng([self.turbulence_seed, _STREAM_TAG, k])
                comp[k] = dryden_samples(sc["sigma"][k], sc["length"][k], sc["airspeed"],
                                         name, dt, n, rng)
            cache[horizon] = (np.arange(n + 1) * dt, self.axes().T @ comp)
        return cache[horizon]

    # -- signals ----------------------------------------------------------------------
    def gust(self, t) -> np.ndarray:
        """The gust alone (3, n) at times t, from its closed form."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s = (t - self.gust_start) / self.gust_duration
        shape = np.where((s >= 0.0) & (s <= 1.0), 0.5 * (1.0 - np.cos(2 * np.pi * s)), 0.0)
        return np.multiply.outer(self.gust_amplitude, shape)

    def _steady_and_gust(self) -> list[Signal]:
        t0, T = self.gust_start, self.gust_duration
        w = 2 * math.pi / T
        out = []
        for k in range(3):
            v, A = self.velocity[k], self.gust_amplitude[k]
            if A == 0.0:
                out.append(Signal.line(v))
                continue
            times = np.linspace(t0, t0 + T, GUST_SEGMENTS + 1)
            bump = Signal.hermite(
                times, lambda t, v=v, A=A: v + 0.5 * A * (1 - math.cos(w * (t - t0))),
                lambda t, A=A: 0.5 * A * w * math.sin(w * (t - t0)),
                lambda t, A=A: 0.5 * A * w * w * math.cos(w * (t - t0)))
            pieces = [bump, Signal((t0 + T, t0 + T + 1.0), ((v, 0, 0, 0, 0, 0),))]
            if t0 > 0.0:
                pieces.insert(0, Signal((0.0, t0), ((v, 0, 0, 0, 0, 0),)))
            out.append(Signal.joined(pieces))
        return out

    def signals(self, horizon: float | None = None) -> tuple[Signal, Signal, Signal]:
        """w_x, w_y, w_z as signals: steady + gust, plus with turbulence the record of
        :meth:`turbulence_record` joined linearly (:meth:`Signal.sum`).

        Parameters
        ----------
        horizon : float or None
            With turbulence: how long a record [s] (None: the scenario's duration).
        """
        out = self._steady_and_gust()
        if self.turbulence == "dryden":
            t, w = self.turbulence_record(horizon)
            out = [Signal.sum([s, Signal.table(t, w[k], what="turbulence")])
                   for k, s in enumerate(out)]
        return tuple(out)

    def pack(self) -> np.ndarray:
        """``[k, pack_signals(w_x, w_y, w_z)]`` for the compiled engine."""
        return np.concatenate([[self.drag_coefficient], pack_signals(self.signals())])

    def velocity_at(self, t) -> np.ndarray:
        """The wind (3, n) [m/s] at times t: steady + the gust's closed form + the
        turbulence record interpolated linearly (numpy.interp)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w = np.asarray(self.velocity)[:, None] + self.gust(t)
        if self.turbulence == "dryden":
            tt, rec = self.turbulence_record()
            w = w + np.array([np.interp(t, tt, rec[k]) for k in range(3)])
        return w

    def force(self, t, v) -> np.ndarray:
        """The drag force [N] (3, n) at times t on a vehicle moving at v (3, n) (the
        Python reference, from :meth:`velocity_at`)."""
        r = self.velocity_at(t) - np.asarray(v, dtype=float).reshape(3, -1)
        return self.drag_coefficient * np.linalg.norm(r, axis=0) * r
