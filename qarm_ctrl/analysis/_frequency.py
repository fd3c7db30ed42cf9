"""Frequency-domain primitives shared by the analysis modules.

One batched state-space response (:func:`state_space_response`, at real frequencies or
complex ``s``), one selection of closed-loop channels (:class:`Channels`), one
validation of a user's frequency grid (:func:`check_omega`), one grid that spans a
system's dynamics (:func:`dynamics_grid`) and one refiner of response peaks
(:func:`peaks`).  ``margins``, ``responses``, ``sensitivity`` and ``survey`` use these
and nothing of their own (docs/analysis.md, section 14).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import control
import numpy as np

#: Closed-loop poles with ``Re p < -STABILITY_TOLERANCE * max(1, max|p|)`` are stable.
STABILITY_TOLERANCE = 1e-9

_PER_DECADE = 100
_SPAN = (1e-3, 1e3)         # the grid covers at least this [rad/s] ...
_SPAN_FACTOR = 100.0        # ... and 100x beyond the slowest and fastest pole
_DAMPED_BAND = 0.5          # closed-loop poles below this damping get a dense band
_BAND_POINTS = 25
_ZOOM_POINTS = 21
_ZOOM_WIDTH = 1e-6          # zoom until a bracket is this narrow (relative): the
#                             peak value is then exact to ~(1e-6 / zeta)^2 relative
_ZOOM_ROUNDS = 12
_CHUNK = 2_000_000          # elements of the (N, n, n) work array per solve


def frozen(a, dtype=None) -> np.ndarray:
    """A read-only copy of ``a`` (result objects hold these)."""
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


def is_stable(poles: np.ndarray) -> bool:
    """Every pole strictly in the left half-plane (:data:`STABILITY_TOLERANCE`)."""
    poles = np.asarray(poles)
    if poles.size == 0:
        return True
    scale = max(1.0, float(np.max(np.abs(poles))))
    return bool(np.all(poles.real < -STABILITY_TOLERANCE * scale))


def unstable_count(poles: np.ndarray) -> int:
    """Poles not strictly in the left half-plane (:data:`STABILITY_TOLERANCE`)."""
    poles = np.asarray(poles)
    scale = max(1.0, float(np.max(np.abs(poles), initial=0.0)))
    return int(np.sum(poles.real >= -STABILITY_TOLERANCE * scale))


def _solve_or_inf(M: np.ndarray, B: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(M, B)
    except np.linalg.LinAlgError:  # exactly on a pole: infinite there
        return np.full(B.shape, np.inf + 0j)


def state_space_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                         omega=None, *, s=None) -> np.ndarray:
    r""":math:`C (sI - A)^{-1} B + D` at every :math:`s = j\omega` (or the given complex
    ``s``): one batched solve in chunks, shape ``(n_s, n_out, n_in)``.

    A point exactly on a pole gives ``inf`` there instead of an error.
    """
    pts = np.asarray(s, dtype=complex).reshape(-1) if s is not None \
        else 1j * np.asarray(omega, dtype=float).reshape(-1)
    A, B, C, D = (np.asarray(x) for x in (A, B, C, D))
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D.astype(complex), (pts.size, *D.shape)).copy()
    out = np.empty((pts.size, *D.shape), dtype=complex)
    eye = np.eye(n)
    chunk = max(1, _CHUNK // (n * n))
    Bc = B.astype(complex)
    for i in range(0, pts.size, chunk):
        si = pts[i:i + chunk]
        M = si[:, None, None] * eye - A
        try:
            X = np.linalg.solve(M, np.broadcast_to(Bc, (si.size, *B.shape)))
        except np.linalg.LinAlgError:
            X = np.stack([_solve_or_inf(Mi, Bc) for Mi in M])
        with np.errstate(invalid="ignore"):
            out[i:i + chunk] = C @ X + D
    return out


@dataclass(frozen=True, eq=False)
class Channels:
    """A state-space model restricted to some inputs and outputs."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()

    @classmethod
    def of(cls, sys: control.StateSpace, outputs: Sequence[str], inputs: Sequence[str]
           ) -> Channels:
        """The channels ``inputs -> outputs`` of ``sys``, by signal name."""
        for kind, names, labels in (("output", outputs, sys.output_labels),
                                    ("input", inputs, sys.input_labels)):
            missing = [n for n in names if n not in labels]
            if missing:
                raise ValueError(f"{sys.name}: no {kind} {', '.join(map(repr, missing))}")
        io = [sys.output_labels.index(n) for n in outputs]
        ii = [sys.input_labels.index(n) for n in inputs]
        return cls(np.asarray(sys.A, float), np.asarray(sys.B, float)[:, ii],
                   np.asarray(sys.C, float)[io], np.asarray(sys.D, float)[np.ix_(io, ii)],
                   tuple(inputs), tuple(outputs))

    def response(self, omega: np.ndarray) -> np.ndarray:
        """:func:`state_space_response` on ``omega``: shape (n_w, n_out, n_in).

        (Not modal: the disturbance channels' low-frequency values are differences of
        modal terms many orders larger, and lose up to 1 % that way.)
        """
        return state_space_response(self.A, self.B, self.C, self.D, omega)

    def dc(self) -> np.ndarray:
        """:math:`D - C A^{-1} B` (the model must be stable, so ``A`` invertible)."""
        if self.A.shape[0] == 0:
            return self.D.copy()
        return self.D - self.C @ np.linalg.solve(self.A, self.B)


def check_omega(omega) -> np.ndarray:
    """A user's frequency grid [rad/s]: 1-D, at least 2 finite positive values; sorted,
    duplicates removed."""
    try:
        w = np.asarray(omega, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(
            f"omega: must be a 1-D array of frequencies [rad/s]; got {omega!r}") from None
    if w.size < 2 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ValueError("omega: must hold at least 2 finite, positive frequencies [rad/s]")
    return np.unique(w)


def dynamics_grid(poles: np.ndarray, *, include=None, extra=()) -> np.ndarray:
    r"""Frequencies [rad/s] that span a system's dynamics (docs/analysis.md §14).

    A log grid of 100 points per decade from :math:`\min(10^{-3}, 0.01\,\omega_{min})`
    to :math:`\max(10^3, 100\,\omega_{max})` over the moduli of ``poles`` and ``extra``
    (more characteristic frequencies), widened to cover ``include`` (a user's grid,
    whose points are kept), plus a dense band of 25 points across
    :math:`|p|(1 \pm 6\zeta)` around every pole with damping :math:`\zeta < 0.5`.
    """
    poles = np.asarray(poles, dtype=complex).reshape(-1)
    wn = np.concatenate([np.abs(poles), np.abs(np.asarray(extra, float)).reshape(-1)])
    wn = wn[np.isfinite(wn) & (wn > 0)]
    lo, hi = _SPAN
    if wn.size:
        lo, hi = min(lo, wn.min() / _SPAN_FACTOR), max(hi, wn.max() * _SPAN_FACTOR)
    parts = []
    if include is not None:
        include = np.asarray(include, dtype=float).reshape(-1)
        lo, hi = min(lo, float(include.min())), max(hi, float(include.max()))
        parts.append(include)
    n = int(math.ceil(_PER_DECADE * math.log10(hi / lo))) + 1
    parts.append(np.geomspace(lo, hi, n))
    for p in poles:
        if p.imag > 0:
            zeta = -p.real / abs(p)
            if zeta < _DAMPED_BAND:
                band = abs(p) * (1.0 + max(abs(zeta), 1e-6)
                                 * np.linspace(-6.0, 6.0, _BAND_POINTS))
                parts.append(band[band > 0])
    return np.unique(np.concatenate(parts))


def discrete_dynamics_grid(z_poles: np.ndarray, dt: float, *, include=None) -> np.ndarray:
    r"""Frequencies [rad/s] spanning a discrete system's dynamics, up to and ending on the
    Nyquist frequency :math:`\pi/T`: :func:`dynamics_grid` of its poles as
    continuous-time equivalents :math:`\ln z / T` (poles at :math:`z = 0`, pure
    delays, have none), cut at :math:`\pi/T`, which is added."""
    z = np.asarray(z_poles, dtype=complex).reshape(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_eq = np.log(z[np.abs(z) > 1e-300]) / dt
    w = dynamics_grid(s_eq[np.isfinite(s_eq)], include=include)
    top = math.pi / dt
    return np.unique(np.concatenate([w[w < top], [top]]))


def peaks(f: Callable[[np.ndarray], np.ndarray], w: np.ndarray, F: np.ndarray, *,
          maxima: int = 5, ends: np.ndarray | None = None
          ) -> tuple[np.ndarray, np.ndarray]:
    r"""Per column of ``F = f(w)`` (shape (n_w, n_col), real): (sup, frequency of it).

    The ``maxima`` largest interior local maxima of each column are zoomed in on
    (21 log-spaced points across the bracket, all brackets of a round in one call of
    ``f``) until a bracket is :math:`10^{-6}` wide relative to its frequency; ``f``
    maps a 1-D array of frequencies to an (n, n_col) array.  ``ends``, shape
    (2, n_col), are the exact values at :math:`\omega = 0` and :math:`\infty`: a larger
    end wins, with frequency 0 or ``inf``.
    """
    F = np.asarray(F, dtype=float)
    n_col = F.shape[1]
    best = F.max(axis=0).copy()
    w_best = w[F.argmax(axis=0)].astype(float)
    brackets = []   # (column, lo, hi)
    if w.size >= 3:
        for k in range(n_col):
            col = F[:, k]
            interior = np.nonzero((col[1:-1] >= col[:-2]) & (col[1:-1] >= col[2:]))[0] + 1
            for i in interior[np.argsort(col[interior])[::-1][:maxima]]:
                brackets.append((k, w[i - 1], w[i + 1]))
    for _ in range(_ZOOM_ROUNDS):
        if not brackets:
            break
        subs = [np.geomspace(lo, hi, _ZOOM_POINTS) for _, lo, hi in brackets]
        values = np.asarray(f(np.concatenate(subs)), dtype=float)
        new = []
        for j, (k, _, _) in enumerate(brackets):
            v = values[j * _ZOOM_POINTS:(j + 1) * _ZOOM_POINTS, k]
            i = int(np.argmax(v))
            if v[i] > best[k]:
                best[k], w_best[k] = v[i], subs[j][i]
            a, b = subs[j][max(i - 1, 0)], subs[j][min(i + 1, _ZOOM_POINTS - 1)]
            if b - a > _ZOOM_WIDTH * b:
                new.append((k, a, b))
        brackets = new
    if ends is not None:
        for end, w_end in zip(np.asarray(ends, dtype=float), (0.0, math.inf), strict=True):
            bigger = end > best
            best[bigger], w_best[bigger] = end[bigger], w_end
    return best, w_best
