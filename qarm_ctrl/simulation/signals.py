r"""A scenario's exogenous signals as piecewise polynomials in time.

Every signal a scenario drives (a reference coordinate, the joint acceleration, a
force component, a disturbance torque) is a :class:`Signal`: breakpoints
:math:`t_0 < t_1 < \dots < t_m` and, on each segment :math:`[t_k, t_{k+1})`, a
polynomial of degree at most 5 in the local time :math:`\tau = t - t_k`.  Before
:math:`t_0` the first segment is used, after :math:`t_m` the last one (extrapolated),
so a straight line (:meth:`Signal.line`) is one segment and holds for every ``t``.

Three builders cover the scenario file's forms (docs/simulation.md):

* :meth:`Signal.line` — ``value + slope * t`` (the paper's constant rates);
* :meth:`Signal.min_jerk` — rest-to-rest minimum-jerk segments through waypoints
  (Flash & Hogan's quintic :math:`p_a + \Delta\,(10 s^3 - 15 s^4 + 6 s^5)`,
  :math:`s = \tau / T`), held at the last waypoint; its :meth:`~Signal.derivative`
  is the velocity reference, its second derivative the joint acceleration of an arm
  that follows waypoints;
* :meth:`Signal.table` — linear interpolation of a time table, held after its last
  row.

The compiled engine evaluates the same numbers: :meth:`Signal.pack` lays a signal out
as ``[m, t_0 .. t_m, c_00 .. c_05, c_10 ..]`` and :func:`signal_value` /
:func:`signal_rate` evaluate it inside the integrator (Horner's rule), so the
python-control engine (which calls the signal) and the compiled one agree to
round-off.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

__all__ = ["Signal", "DEGREE", "pack_signals", "signal_value", "signal_rate",
           "signal_value_at"]

#: Highest power of a segment's polynomial (a quintic: minimum jerk).
DEGREE = 5
_NC = DEGREE + 1


def _increasing(times: Sequence[float], what: str) -> np.ndarray:
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)):
        raise ValueError(f"{what}: need at least two finite times, got {list(times)!r}")
    if np.any(np.diff(t) <= 0.0):
        k = int(np.argmax(np.diff(t) <= 0.0))
        raise ValueError(f"{what}: times must increase; row {k + 1} at t = {t[k + 1]:g} s "
                         f"does not come after t = {t[k]:g} s")
    return t


@dataclass(frozen=True)
class Signal:
    """A piecewise polynomial of time (see the module notes).

    Parameters
    ----------
    breaks : tuple of float
        :math:`t_0 < \\dots < t_m` [s], ``m >= 1``.
    coeffs : tuple of tuple of float
        ``m`` rows of ``DEGREE + 1`` coefficients, ascending powers of
        :math:`\\tau = t - t_k` on segment ``k``.

    Examples
    --------
    >>> s = Signal.min_jerk([0.0, 2.0], [0.0, 1.0])
    >>> [round(float(v), 12) for v in s([0.0, 1.0, 2.0, 5.0])]
    [0.0, 0.5, 1.0, 1.0]
    >>> round(float(s.derivative()(1.0)[0]), 12)        # peak speed 15/8 * 1 m / 2 s
    0.9375
    """

    breaks: tuple[float, ...]
    coeffs: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        if len(self.breaks) < 2 or len(self.coeffs) != len(self.breaks) - 1 or any(
                len(c) != _NC for c in self.coeffs):
            raise ValueError("Signal: need m + 1 breaks and m rows of "
                             f"{_NC} coefficients")

    # -- builders ---------------------------------------------------------------------
    @classmethod
    def line(cls, value: float, slope: float = 0.0) -> Signal:
        """``value + slope * t`` for every t."""
        return cls((0.0, 1.0), ((float(value), float(slope), 0.0, 0.0, 0.0, 0.0),))

    @classmethod
    def min_jerk(cls, times: Sequence[float], values: Sequence[float], *,
                 what: str = "waypoints") -> Signal:
        """Rest-to-rest minimum-jerk segments through ``(times[k], values[k])``, held
        at the first value before the first time and at the last after the last
        (velocity and acceleration zero at every waypoint).

        Raises
        ------
        ValueError
            Naming ``what``, for times that do not increase or values that are not
            finite.
        """
        t = _increasing(times, what)
        p = np.asarray(values, dtype=float)
        if p.shape != t.shape or not np.all(np.isfinite(p)):
            raise ValueError(f"{what}: need one finite value per time")
        rows = []
        for k in range(t.size - 1):
            T, d = t[k + 1] - t[k], p[k + 1] - p[k]
            rows.append((float(p[k]), 0.0, 0.0, 10.0 * d / T**3, -15.0 * d / T**4,
                         6.0 * d / T**5))
        rows.append((float(p[-1]), 0.0, 0.0, 0.0, 0.0, 0.0))
        breaks = [float(v) for v in t] + [float(t[-1]) + 1.0]
        if t[0] > 0.0:                     # at rest at the first value before it
            breaks.insert(0, 0.0)
            rows.insert(0, (float(p[0]), 0.0, 0.0, 0.0, 0.0, 0.0))
        return cls(tuple(breaks), tuple(rows))

    @classmethod
    def table(cls, times: Sequence[float], values: Sequence[float], *,
              what: str = "table") -> Signal:
        """Linear interpolation of ``(times[k], values[k])``, held after the last row
        (and at the first value before the first time).

        Raises
        ------
        ValueError
            Naming ``what``, as :meth:`min_jerk`.
        """
        t = _increasing(times, what)
        p = np.asarray(values, dtype=float)
        if p.shape != t.shape or not np.all(np.isfinite(p)):
            raise ValueError(f"{what}: need one finite value per time")
        breaks = [float(v) for v in t]
        rows = [(float(p[k]), float((p[k + 1] - p[k]) / (t[k + 1] - t[k])), 0.0, 0.0, 0.0,
                 0.0) for k in range(t.size - 1)]
        rows.append((float(p[-1]), 0.0, 0.0, 0.0, 0.0, 0.0))
        breaks.append(breaks[-1] + 1.0)
        if t[0] > 0.0:                     # held at the first value before it
            breaks.insert(0, 0.0)
            rows.insert(0, (float(p[0]), 0.0, 0.0, 0.0, 0.0, 0.0))
        return cls(tuple(breaks), tuple(rows))

    @classmethod
    def hermite(cls, times: Sequence[float], f, df, ddf) -> Signal:
        """Quintic Hermite interpolation of a smooth function: on each segment the
        quintic with ``f``, ``df``, ``ddf`` (callables of t) at both ends; extrapolated
        beyond the last time by the last segment's polynomial.

        Raises
        ------
        ValueError
            For times that do not increase.
        """
        t = _increasing(times, "hermite")
        rows = []
        for a, b in zip(t[:-1], t[1:], strict=True):
            h = b - a
            c0, c1, c2 = float(f(a)), float(df(a)), 0.5 * float(ddf(a))
            rhs = np.array([f(b) - (c0 + c1 * h + c2 * h * h), df(b) - (c1 + 2 * c2 * h),
                            ddf(b) - 2 * c2], dtype=float)
            A = np.array([[h**3, h**4, h**5], [3 * h**2, 4 * h**3, 5 * h**4],
                          [6 * h, 12 * h**2, 20 * h**3]])
            c3, c4, c5 = np.linalg.solve(A, rhs)
            rows.append((c0, c1, c2, float(c3), float(c4), float(c5)))
        return cls(tuple(float(v) for v in t), tuple(rows))

    @classmethod
    def joined(cls, pieces: Sequence[Signal]) -> Signal:
        """Signals joined in time: each piece's segments from its first break to the
        next piece's first break (the last piece's to its end)."""
        breaks: list[float] = []
        rows: list[tuple[float, ...]] = []
        for k, piece in enumerate(pieces):
            end = pieces[k + 1].breaks[0] if k + 1 < len(pieces) else math.inf
            for j, c in enumerate(piece.coeffs):
                if piece.breaks[j] < end:
                    breaks.append(piece.breaks[j])
                    rows.append(c)
        last = pieces[-1]
        breaks.append(max(last.breaks[-1], breaks[-1] + 1.0))
        return cls(tuple(breaks), tuple(rows))

    @classmethod
    def sum(cls, terms: Sequence[Signal]) -> Signal:
        """The pointwise sum of signals, exactly: each term's polynomial re-expanded
        about every breakpoint of the others (the breakpoints' union), so the sum is
        again one piecewise quintic, equal to the terms' sum everywhere (extrapolation
        included) to round-off."""
        if not terms:
            raise ValueError("Signal.sum: need at least one signal")
        starts = np.unique(np.concatenate([np.asarray(s.breaks[:-1]) for s in terms]))
        end = max(max(s.breaks[-1] for s in terms), float(starts[-1]) + 1.0)
        total = np.zeros((starts.size, _NC))
        binom = np.array([[math.comb(r, j) for r in range(_NC)] for j in range(_NC)],
                         dtype=float)                      # binom[j, r] = C(r, j)
        for s in terms:
            k = s._segments(starts)
            c = np.asarray(s.coeffs)[k]                    # (n, 6), about breaks[k]
            d = starts - np.asarray(s.breaks)[k]           # the shift of the origin
            # c'_j = sum_{r >= j} C(r, j) c_r d^(r - j)
            expo = np.arange(_NC)[None, :] - np.arange(_NC)[:, None]     # [j, r] = r - j
            powers = np.where(expo[None] >= 0, d[:, None, None] ** np.maximum(expo, 0)[None],
                              0.0)
            total += np.einsum("jr,njr,nr->nj", binom, powers, c)
        return cls(tuple(float(v) for v in starts) + (float(end),),
                   tuple(tuple(float(v) for v in row) for row in total))

    # -- evaluation -------------------------------------------------------------------
    def _segments(self, t: np.ndarray) -> np.ndarray:
        b = np.asarray(self.breaks)
        return np.clip(np.searchsorted(b, t, side="right") - 1, 0, len(self.coeffs) - 1)

    def __call__(self, t) -> np.ndarray:
        """The signal at times ``t`` (array of the same size, at least 1-d)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = self._segments(t)
        c = np.asarray(self.coeffs)[k]
        tau = t - np.asarray(self.breaks)[k]
        out = c[:, DEGREE].copy()
        for r in range(DEGREE - 1, -1, -1):
            out = out * tau + c[:, r]
        return out

    def derivative(self) -> Signal:
        """d/dt, as a :class:`Signal` on the same breakpoints."""
        rows = tuple(tuple(float(r * c[r]) for r in range(1, _NC)) + (0.0,)
                     for c in self.coeffs)
        return Signal(self.breaks, rows)

    @property
    def initial(self) -> float:
        """The value at t = 0."""
        return float(self(0.0)[0])

    @property
    def is_zero(self) -> bool:
        """Identically zero (no coefficient other than 0)."""
        return not any(v != 0.0 for c in self.coeffs for v in c)

    @property
    def is_constant(self) -> bool:
        """The same value at every t."""
        return all(v == 0.0 for c in self.coeffs for v in c[1:]) and len(
            {c[0] for c in self.coeffs}) == 1

    def pack(self) -> list[float]:
        """``[m, t_0 .. t_m, coefficients row by row]`` for :func:`signal_value`."""
        out = [float(len(self.coeffs)), *self.breaks]
        for c in self.coeffs:
            out.extend(c)
        return out


def pack_signals(signals: Sequence[Signal]) -> np.ndarray:
    """Signals laid out for the compiled evaluation: ``[n, offset_0 .. offset_{n-1},
    record_0, record_1, ...]`` with each record :meth:`Signal.pack`'s list."""
    n = len(signals)
    head, body = [float(n)], []
    for s in signals:
        head.append(float(1 + n + len(body)))
        body.extend(s.pack())
    return np.ascontiguousarray(head + body, dtype=np.float64)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _locate(sc, base, e, t):  # pragma: no cover - compiled
    off = base + int(sc[base + 1 + e])
    m = int(sc[off])
    # The last segment k with t >= t_k (k = 0 before t_1), by bisection: a turbulence
    # record has thousands of segments (wind.py).  Same segment as a search from the end.
    lo = 0
    hi = m - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if t < sc[off + 1 + mid]:
            hi = mid - 1
        else:
            lo = mid
    return off + 1 + (m + 1) + lo * 6, t - sc[off + 1 + lo]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def signal_value_at(sc, base, e, t):  # pragma: no cover - compiled
    """Signal ``e`` of a :func:`pack_signals` array stored from ``sc[base]`` on."""
    c, tau = _locate(sc, base, e, t)
    return sc[c] + tau * (sc[c + 1] + tau * (sc[c + 2] + tau * (
        sc[c + 3] + tau * (sc[c + 4] + tau * sc[c + 5]))))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def signal_value(sc, e, t):  # pragma: no cover - compiled
    """Signal ``e`` of :func:`pack_signals`'s array at time ``t`` (Horner's rule)."""
    return signal_value_at(sc, 0, e, t)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def signal_rate(sc, e, t):  # pragma: no cover - compiled
    """d/dt of signal ``e`` at time ``t``."""
    c, tau = _locate(sc, 0, e, t)
    return sc[c + 1] + tau * (2.0 * sc[c + 2] + tau * (3.0 * sc[c + 3] + tau * (
        4.0 * sc[c + 4] + tau * 5.0 * sc[c + 5])))


def _check_finite_rows(rows, width: int, what: str) -> np.ndarray:
    """``rows`` as an (n, width) float array of finite numbers, or one error naming
    ``what``."""
    try:
        a = np.asarray(rows, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} = {rows!r}: must be rows of {width} numbers") from None
    if a.ndim != 2 or a.shape[1] != width or a.shape[0] < 2 or not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: must be at least two rows of {width} finite numbers "
                         f"[{', '.join(['t'] + ['v'] * (width - 1))}], got {rows!r}")
    return a

