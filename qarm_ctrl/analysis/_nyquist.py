"""The Nyquist contour of a loop and its encirclement count: the one counter.

:func:`contour` indents the upper half of the Nyquist contour around the integrators
and the imaginary-axis poles, evaluates :math:`L(s)e^{-sT}` on it (refined until the
image and :math:`1 + L` are resolved) and counts the winding of :math:`1 + L` about 0.
:func:`~qarm_ctrl.analysis.responses.nyquist_response` draws it and
:func:`~qarm_ctrl.analysis.margins.allmargin` counts a delayed loop's unstable
closed-loop poles with it (docs/analysis.md, section 17).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qarm_ctrl.analysis.margins import INTEGRATOR_TOLERANCE, _Loop

__all__ = ["CRITICAL_DISTANCE", "Contour", "contour", "refine", "trusted"]

_NYQ_PER_DECADE = 40
_NYQ_ARC_POINTS = 25
_NYQ_STEP = math.pi / 8
_NYQ_LOG_STEP = 0.25
_MAX_ROUNDS = 40
_MAX_POINTS = 400_000
_INDENT_FACTOR = 1e-3
_TRUST = 1e-6                # relative agreement of the two evaluations of L required
#: min |1 + L| on the contour below which the image passes through -1: a closed-loop
#: pole on the imaginary axis, and no encirclement count.
CRITICAL_DISTANCE = 1e-8


def _positive(value, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} = {value!r}: must be a finite number > 0") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{what} = {value!r}: must be a finite number > 0")
    return v


def _discrepancy(loop: _Loop, s) -> np.ndarray:
    """Relative disagreement of the two evaluations of L(s): a rounding-error estimate.

    Near a cluster of integrators of a non-minimal realisation (the workbench's loops
    carry several, some with hidden modes) the solve loses accuracy like
    :math:`|s|^{-k}`; the two evaluations then disagree by about their error.
    """
    a, b = loop.at(s), loop.at(s, second=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.abs(a - b) / np.abs(a)
    return np.where(np.isfinite(d), d, np.inf)


def trusted(loop: _Loop, candidates: np.ndarray, points) -> int:
    """Index of the first of the increasing ``candidates`` from which every one is
    evaluated to :data:`_TRUST`; ``points(c)`` gives the test points of a candidate."""
    pts = np.stack([points(c) for c in candidates])
    ok = _discrepancy(loop, pts.ravel()).reshape(pts.shape).max(axis=1) <= _TRUST
    bad = np.nonzero(~ok)[0]
    return 0 if bad.size == 0 else min(int(bad[-1]) + 1, candidates.size - 1)



def refine(evaluate, u: np.ndarray, Lu: np.ndarray, piece: np.ndarray | None,
            max_phase: float, max_log: float, *, geometric: bool = False,
            with_one_plus: bool = False, floor: float = 0.0):
    """Bisect the intervals of ``u`` where L turns or changes too much (vectorised).

    Rounds of bisection, each evaluating every new midpoint at once: geometric
    midpoints for frequencies (``geometric=True``), arithmetic ones for a parameter.
    Existing points are never moved.  Intervals between different ``piece`` s are
    junctions of the contour and never bisected.  The phase of L need not be resolved
    where ``|L| < floor`` (``with_one_plus`` still resolves that of 1 + L).
    """
    piece = np.zeros(u.size, dtype=int) if piece is None else piece
    for _ in range(_MAX_ROUNDS):
        if u.size < 2 or u.size > _MAX_POINTS:
            break
        a, b = Lu[:-1], Lu[1:]
        with np.errstate(divide="ignore", invalid="ignore"):
            bad = ((np.abs(np.angle(b / a)) > max_phase)
                   & (np.maximum(np.abs(a), np.abs(b)) >= floor)) | \
                  (np.abs(np.log(np.abs(b) / np.abs(a))) > max_log)
            if with_one_plus:
                bad |= np.abs(np.angle((1 + b) / (1 + a))) > max_phase
        width = np.abs(u[1:] - u[:-1])
        scale = np.abs(u[1:]) if geometric else np.maximum(1.0, np.abs(u[1:]))
        bad &= (piece[1:] == piece[:-1]) & (width > 1e-10 * scale)
        if not bad.any():
            break
        idx = np.nonzero(bad)[0]
        um = np.sqrt(u[idx] * u[idx + 1]) if geometric else 0.5 * (u[idx] + u[idx + 1])
        Lm = evaluate(um, piece[idx])
        ok = np.isfinite(Lm)
        if not ok.any():
            break
        u = np.insert(u, idx[ok] + 1, um[ok])
        Lu = np.insert(Lu, idx[ok] + 1, Lm[ok])
        piece = np.insert(piece, idx[ok] + 1, piece[idx[ok]])
    return u, Lu, piece



@dataclass(frozen=True)
class Contour:
    """Upper half of the Nyquist contour (s from the origin side up to j*inf)."""

    s: np.ndarray
    L: np.ndarray
    indentation: np.ndarray     # bool: the point is on an indentation arc
    origin_radius: float        # radius of the origin indentation (nan if none)
    integrators: int
    N: int | None               # clockwise encirclements of -1 (None: passes through it)
    P: int                      # open-loop poles inside the contour
    distance: float             # min |1 + L| along the contour
    closest: complex            # where it is reached



def contour(loop: _Loop, indent_radius=None) -> Contour:
    """The indented contour of ``loop`` (with its delay), its image and the count."""
    if loop.dt != 0:
        raise ValueError("the Nyquist contour here is for continuous-time loops; L is "
                         f"discrete (dt = {loop.dt:g} s)")
    f = np.asarray(loop.char_freqs, dtype=float)
    fmin, fmax = float(f.min()), float(f.max())
    # What an indentation must not swallow: the other open-loop poles and zeros and the
    # closed-loop poles (one sits |residue| from an open-loop pole on the axis, which can
    # be far closer than the loop's own frequencies).  Points within the integrator
    # tolerance of the centre are the indented pole itself or a hidden (marginal) mode.
    dyn = np.asarray(loop.dynamics, dtype=complex)
    k = loop.integrators
    avoid = np.concatenate([dyn, np.asarray(loop.closed_loop_poles, dtype=complex),
                            [0j] if k > 0 else []])
    tiny = INTEGRATOR_TOLERANCE * loop.scale

    def clearance(centre: complex, closed_rhp: bool = False) -> float:
        pts = avoid[avoid.real >= -tiny] if closed_rhp else avoid
        d = np.abs(pts - centre)
        d = d[d > max(tiny, 1e-6 * abs(centre))]
        return float(d.min()) if d.size else math.inf

    def radius_for(centre: complex, preferred: float) -> float:
        # Widen the preferred radius until L is evaluated accurately on the arc, but
        # keep clear of the closed right half-plane's poles (the only ones an
        # indentation could wrongly exclude from the count).
        limit = min(0.4 * clearance(centre, closed_rhp=True), 0.1 * fmax)
        ladder = preferred * 10.0 ** np.arange(0.0, 16.0, 0.5)
        ladder = np.concatenate([ladder[ladder < limit], [limit]]) if limit > preferred \
            else np.array([preferred])
        th = np.linspace(-math.pi / 2, math.pi / 2, 5)
        return float(ladder[trusted(loop, ladder, lambda r: centre + r * np.exp(1j * th))])

    if indent_radius is None:
        # Poles snapped to the origin as integrators lie within the integrator tolerance
        # of it but not on it (a k-fold root splits like tol**(1/k): 1e-5 rad/s for three
        # with the estimators); an arc inside that spread sees the split poles, not the
        # k integrators the count assumes, and both evaluations of L agree on the wrong
        # value.  The indentation keeps ten spreads clear of them.
        spread = float(np.max(np.abs(loop._corr_p), initial=0.0))
        eps0 = radius_for(0j, max(_INDENT_FACTOR * min(fmin, clearance(0j)), 10.0 * spread))
    else:
        eps0 = _positive(indent_radius, "indent_radius [rad/s]")
    # pieces: (is_arc, centre, radius, u0, u1); u = log(w) on the axis, angle on an arc.
    # The contour always leaves the origin on an arc: around the integrators it is the
    # indentation; without them L is analytic there and the arc costs nothing, but it
    # keeps the closing step between -j eps and j eps exact whatever eps is.
    pieces: list[tuple[bool, complex, float, float, float]] = [
        (True, 0j, eps0, 0.0, math.pi / 2)]
    cur = eps0
    for w0, _mult in loop.axis_poles:
        eps = radius_for(1j * w0, min(eps0, _INDENT_FACTOR * clearance(1j * w0))) \
            if indent_radius is None else eps0
        if not (cur < w0 - eps):
            raise ValueError(f"indent_radius = {eps:g} rad/s is too large for the pole on "
                             f"the imaginary axis at {w0:g} rad/s")
        pieces.append((False, 0j, 0.0, math.log(cur), math.log(w0 - eps)))
        pieces.append((True, 1j * w0, eps, -math.pi / 2, math.pi / 2))
        cur = w0 + eps
    w_hi = max(1e3 * fmax, 10 * cur)
    pieces.append((False, 0j, 0.0, math.log(cur), math.log(w_hi)))
    is_arc = np.array([p[0] for p in pieces])
    centre = np.array([p[1] for p in pieces], dtype=complex)
    radius = np.array([p[2] for p in pieces], dtype=float)

    def to_s(u, piece):
        return np.where(is_arc[piece], centre[piece] + radius[piece] * np.exp(1j * u),
                        1j * np.exp(np.where(is_arc[piece], 0.0, u)))

    us, ids = [], []
    for i, (arc, _c, _r, u0, u1) in enumerate(pieces):
        n = _NYQ_ARC_POINTS if arc else max(
            2, int(math.ceil(_NYQ_PER_DECADE * (u1 - u0) / math.log(10))) + 1)
        us.append(np.linspace(u0, u1, n))
        ids.append(np.full(n, i))
    u, piece = np.concatenate(us), np.concatenate(ids)

    def evaluate(x, p):
        s = to_s(x, p)
        out = loop.at(s)
        return out * np.exp(-s * loop.delay) if loop.delay > 0 else out

    Lu = evaluate(u, piece)
    ok = np.isfinite(Lu)
    u, piece, Lu = u[ok], piece[ok], Lu[ok]
    u, Lu, piece = refine(evaluate, u, Lu, piece, _NYQ_STEP, _NYQ_LOG_STEP,
                           with_one_plus=True, floor=loop.phase_floor)
    s = to_s(u, piece)

    # Winding of 1 + L along the closed image: mirror half, this half, closing step.
    F = 1.0 + np.concatenate([np.conj(Lu[::-1]), Lu])
    closest = int(np.argmin(np.abs(F[Lu.size:])))
    distance = float(abs(F[Lu.size + closest]))
    N = None    # undefined when the image passes through -1
    if distance >= CRITICAL_DISTANCE:
        with np.errstate(invalid="ignore"):
            turns = np.angle(F[1:] / F[:-1])
        ccw = float(turns.sum() + np.angle(F[0] / F[-1])) / (2 * math.pi)
        if abs(ccw - round(ccw)) > 0.05:
            raise RuntimeError(f"Nyquist winding number {ccw:.3f} is not an integer: the "
                               "contour image could not be resolved")
        N = -round(ccw)
    indent = is_arc & ((np.abs(centre) > 0) | (k > 0))   # drawn as indentations
    return Contour(s=s, L=Lu, indentation=indent[piece],
                    origin_radius=eps0 if k > 0 else math.nan, integrators=k,
                   N=N, P=int(loop.rhp_poles), distance=distance,
                   closest=complex(s[closest]))


