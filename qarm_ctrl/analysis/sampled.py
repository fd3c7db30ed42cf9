r"""Margins of the sampled loop of a digital controller, single- and multi-rate.

A design whose ``[digital]`` table is sampled (``digital.attitude_rate > 0``) is judged on
its loop in discrete time (:func:`~qarm_ctrl.controller.loops.sampled_loop`, the one
wiring sampled).  With every rate group at one rate that loop is time-invariant and
:func:`~qarm_ctrl.analysis.margins.allmargin` of
:func:`~qarm_ctrl.controller.loops.loop_transfer` is exact.  With a slower position group
the loop is *periodic* (period :math:`T_p`, the position period) and a loop broken at an
attitude point (``T``, ``tau_*``) is not LTI, so its Bode picture is not defined; this
module reports, per point (:func:`multirate_margins`, a :class:`SampledLoopMargins`):

* **exact**: stability, from the spectral radius of the closed loop lifted over
  :math:`T_p`; the gain-increase and gain-reduction margins, and the fewest whole base
  ticks of added delay that destabilise, from
  :func:`~qarm_ctrl.controller.loops.periodic_margins` (a constant gain or a whole-tick
  delay at the held command is a time-invariant perturbation, so the perturbed loop is
  still periodic); the *delay margin* reported is the largest whole-tick delay the loop
  tolerates, :math:`(n - 1)\,T`, ``n`` those fewest ticks;
* **the lifted loop's own** (exact in the lifted sense) at the position points
  ``ax, ay, az``: the held ``ax_d`` is constant over :math:`T_p`, so the loop lifted
  over the period is SISO and LTI at :math:`T_p`; its phase and disk margins are
  allmargin's of that loop;
* **approximate** at the attitude points: the phase margin, the disk margin and
  :math:`M_s` of :func:`~qarm_ctrl.controller.loops.loop_transfer`'s single-rate
  approximation (the position PID run at the attitude rate), named in
  :attr:`SampledLoopMargins.approximate`.

Never "stable" for an unstable closed loop: :attr:`SampledLoopMargins.stable` is the
lifted closed loop's verdict whatever the approximation says.  See docs/analysis.md
§18.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from qarm_ctrl.analysis.margins import LoopMargins, _db, _json_number, allmargin
from qarm_ctrl.controller.digital import DigitalConfig, rate_group

__all__ = ["SampledLoopMargins", "multirate_margins", "multirate_point_margins",
           "closed_loop_poles",
           "sampled_stability", "delay_search_ticks", "ZPLANE_TOLERANCE"]

#: Closed-loop eigenvalues with :math:`|z| \ge 1 - ` this count as unstable (marginal
#: within it of the unit circle), as :data:`~qarm_ctrl.analysis.margins.INTEGRATOR_TOLERANCE`
#: does for continuous poles.
ZPLANE_TOLERANCE = 1e-9

_EXACT = ("stable", "gain_margin", "delay_margin")


def _quiet(fn, *args, **kwargs):
    # allmargin maps z = 0 poles of a sampled loop with ln(z)/dt = -inf (a numpy warning)
    with np.errstate(divide="ignore", invalid="ignore"):
        return fn(*args, **kwargs)


def closed_loop_poles(ctrl, digital: DigitalConfig, q1: float) -> tuple[np.ndarray, float]:
    """Eigenvalues of the sampled closed loop (lifted over the slowest period) and that
    period [s].

    Parameters
    ----------
    ctrl : PaperController
        The controller blocks.
    digital : DigitalConfig
        Sampled.
    q1 : float
        Arm angle of the linearisation [rad].

    Returns
    -------
    (ndarray, float)
        The eigenvalues :math:`z` (per period) and the period.
    """
    from qarm_ctrl.controller.loops import sampled_loop

    loop = sampled_loop(ctrl, digital, q1=q1)
    A = np.asarray(loop.A, float)
    return (np.linalg.eigvals(A) if A.shape[0] else np.zeros(0, complex)), float(loop.dt)


def sampled_stability(poles: np.ndarray, period: float) -> tuple[bool, int, int, float]:
    r"""``(stable, unstable, marginal, growth)`` of discrete closed-loop eigenvalues.

    Parameters
    ----------
    poles : ndarray
        Eigenvalues :math:`z` per ``period``.
    period : float
        Their step [s].

    Returns
    -------
    tuple
        Stable (every :math:`|z| < 1 - 10^{-9}`); the numbers of eigenvalues outside
        and on (within :data:`ZPLANE_TOLERANCE`) the unit circle; the growth rate
        :math:`\ln\max|z| / T` [1/s], the continuous-time equivalent of the largest real
        part of a pole (``-inf`` without poles).
    """
    r = np.abs(np.asarray(poles, complex))
    unstable = int(np.sum(r > 1.0 + ZPLANE_TOLERANCE))
    marginal = int(np.sum(np.abs(r - 1.0) <= ZPLANE_TOLERANCE))
    growth = math.log(r.max()) / period if r.size and r.max() > 0 else -math.inf
    return unstable == 0 and marginal == 0, unstable, marginal, float(growth)


@dataclass(frozen=True)
class SampledLoopMargins(LoopMargins):
    r"""Margins of one analysis point of a multi-rate sampled loop (:func:`multirate_margins`).

    A :class:`~qarm_ctrl.analysis.margins.LoopMargins` whose fields hold, for the names in
    :attr:`exact`, the exact values of the periodic loop (``stable``, the gain margins,
    the delay margin) and, for those in :attr:`approximate`, the single-rate
    approximation's (phase and disk margins at an attitude point).  ``gm_frequency`` is
    the frequency of the mode that reaches the unit circle at that gain, its mean
    rotation per base tick in :math:`[0, \pi/T]` (for a time-invariant loop, the
    phase-crossover frequency).
    ``delay_margin`` holds one value: the largest whole-tick delay at the held command
    that the loop tolerates, :math:`(n - 1) T` (``dm_frequency``: the frequency of the
    mode ``n`` ticks destabilise).

    Attributes
    ----------
    point : str
        The analysis point.
    period : float
        The lifted period :math:`T_p` [s].
    base_dt : float
        The base period :math:`T` [s], the unit of :attr:`delay_ticks`.
    spectral_radius : float
        Of the closed loop lifted over :math:`T_p` (< 1: stable).
    delay_ticks : int or None
        Fewest whole base ticks of added delay that destabilise (0 if unstable; None if
        none up to :attr:`max_delay_ticks`).
    max_delay_ticks : int
        How far the delay was searched.
    exact : tuple of str
        Fields that are exact for the periodic loop.
    approximate : tuple of str
        Fields taken from the single-rate approximation (empty at a position point).
    definition : str
        What each number means, in words.
    """

    point: str = ""
    period: float = 0.0
    base_dt: float = 0.0
    spectral_radius: float = math.nan
    delay_ticks: int | None = None
    max_delay_ticks: int = 0
    exact: tuple[str, ...] = ()
    approximate: tuple[str, ...] = ()
    definition: str = ""

    def table(self) -> str:
        """A plain-text table: exact values first, then the labelled approximate ones."""
        verdict = "STABLE" if self.stable else "NOT STABLE"
        lines = [f"Loop margins: multi-rate sampled loop at {self.point!r} (base period "
                 f"{self.base_dt:g} s, periodic over {self.period:g} s)",
                 f"Closed loop {verdict} (exact): lifted spectral radius "
                 f"{self.spectral_radius:.6g} per {self.period:g} s; "
                 f"{self.unstable_closed_loop_poles} unstable, "
                 f"{self.marginal_closed_loop_poles} marginal eigenvalue(s)"]
        if not self.stable:
            lines.append("  (margins below are distances to the boundary, not guarantees)")
        tag = "approximate" if "gain_margin" in self.approximate else "exact"
        lines.append(f"Gain margins ({tag}):")
        if not self.gain_margin.size:
            lines.append("  (no destabilising gain within +/-60 dB)")
        for g, w in zip(self.gain_margin, self.gm_frequency, strict=True):
            lines.append(f"  GM {g:.6g} ({_db(g):+.4g} dB), mode at {w:.6g} rad/s")
        tag = "approximate" if "delay_margin" in self.approximate else "exact, whole ticks"
        if self.delay_ticks is None:
            lines.append(f"Delay ({tag}): no whole-tick delay up to {self.max_delay_ticks} "
                         f"ticks destabilises (DM >= {self.binding_delay_margin:.6g} s)")
        elif "delay_margin" in self.approximate:
            lines.append(f"Delay ({tag}): DM {self.binding_delay_margin:.6g} s")
        else:
            lines.append(f"Delay ({tag}): tolerates {self.delay_ticks - 1} tick(s) "
                         f"({self.binding_delay_margin:.6g} s); {self.delay_ticks} tick(s) "
                         f"({self.delay_ticks * self.base_dt:.6g} s) destabilise")
        if "phase_margin" in self.approximate:
            tag = "approximate: the single-rate loop, position PID at the attitude rate"
        elif "phase_margin" in self.exact or math.isfinite(self.disk_margin):
            tag = f"exact: the loop lifted over {self.period:g} s"
        else:
            tag = "not defined: the opened loop is periodic, see the definition"
        lines.append(f"Phase and disk margins ({tag}):")
        if not self.phase_margin.size:
            lines.append("  (no gain crossover)")
        for p, w in zip(self.phase_margin, self.pm_frequency, strict=True):
            lines.append(f"  PM {p:+.6g} deg at {w:.6g} rad/s")
        lo, hi = self.disk_gain_margin
        lines.append(f"  disk margin alpha {self.disk_margin:.6g} at {self.disk_frequency:.6g} "
                     f"rad/s; gain {_db(lo):+.4g}/{_db(hi):+.4g} dB; phase "
                     f"+/-{self.disk_phase_margin:.6g} deg")
        lines.append(f"Definition: {self.definition}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """A JSON-able dict (as :meth:`LoopMargins.to_dict`, plus the periodic fields)."""
        base = dataclasses.replace(self, exact=(), approximate=(), delay_ticks=0)
        out = LoopMargins.to_dict(base)
        out["exact"], out["approximate"] = list(self.exact), list(self.approximate)
        out["delay_ticks"] = self.delay_ticks
        out["definition"] = self.definition
        for k in ("spectral_radius", "period", "base_dt"):
            out[k] = _json_number(getattr(self, k))
        return out


# --------------------------------------------------------------------------------------
# The periodic loop broken at a point
# --------------------------------------------------------------------------------------
def _break_ticks(ctrl, digital: DigitalConfig, q1: float, point: str):
    """Per base tick of one period: (A, b, c, d) of the loop opened at the held command."""
    from qarm_ctrl.controller.loops import ANALYSIS_POINTS, open_at_command, sampled_wiring
    from qarm_ctrl.controller.wiring import closed_loop_wiring

    command, plant_side = ANALYSIS_POINTS[point]
    wiring = open_at_command(closed_loop_wiring(ctrl, plant="linear", q1=q1), point)
    sw = sampled_wiring(wiring, digital)
    out = []
    for lp in sw.tick_loops():
        s = lp.select([command], [plant_side])
        out.append((np.asarray(s.A, float), np.asarray(s.B, float)[:, 0],
                    np.asarray(s.C, float)[0], float(np.asarray(s.D)[0, 0])))
    return out


def _closed_ticks(ticks, k: float, delay: int = 0) -> list[np.ndarray]:
    """Each base tick's closed-loop matrix with ``plant side = k * command`` delayed by
    ``delay`` base ticks (the construction of periodic_margins, as matrices)."""
    out = []
    for A, b, c, d in ticks:
        n = A.shape[0]
        if delay == 0:
            Acl = A + np.outer(b, c) * (k / (1.0 - k * d))
        else:
            Acl = np.zeros((n + delay, n + delay))
            Acl[:n, :n] = A
            Acl[:n, n + delay - 1] = k * b
            Acl[n, :n] = c
            Acl[n, n + delay - 1] += k * d
            Acl[n + 1:, n:n + delay - 1] = np.eye(delay - 1)
        out.append(Acl)
    return out


def _mode_frequency(ticks, k: float, dt: float, delay: int = 0) -> float:
    r"""Frequency [rad/s] of the mode that crosses the unit circle just beyond a margin.

    The largest Floquet multiplier of the closed loop (gain ``k``, ``delay`` ticks) and
    its eigenvector :math:`v`, stepped through the period's ticks
    (:math:`x_{i+1} = A_i x_i`, :math:`x_0 = v`); the per-tick multiplier is the least-squares
    :math:`\hat z = \sum x_i^H x_{i+1} / \sum x_i^H x_i` and the frequency
    :math:`|rg\hat z| / T` in :math:`[0, \pi/T]`.  For a time-invariant loop
    :math:`x_i = z^i v` exactly, so this is the phase-crossover frequency of its
    frequency response; for a periodic loop it is the mode's mean rotation per tick.
    """
    mats = _closed_ticks(ticks, k, delay)
    M = mats[0]
    for A in mats[1:]:
        M = A @ M
    z, V = np.linalg.eig(M)
    i = int(np.argmax(np.abs(z)))
    x = V[:, i]
    num = den = 0j
    for A in mats:
        x1 = A @ x
        num += np.vdot(x, x1)
        den += np.vdot(x, x)
        x = x1
    rotation = abs(np.angle(num / den)) / dt
    # the multiplier's own frequency is exact modulo 2 pi / T_p: the alias nearest the
    # mode's rotation per tick
    n, theta = len(mats), float(np.angle(z[i]))
    aliases = np.abs(theta + 2.0 * np.pi * np.arange(-n, n + 1)) / (n * dt)
    aliases = aliases[aliases <= np.pi / dt * (1 + 1e-12)]
    return float(aliases[np.argmin(np.abs(aliases - rotation))])


def delay_search_ticks(digital: DigitalConfig, requirement_s: float = 0.020) -> int:
    """How many base ticks of delay :func:`multirate_margins` searches by default: twice
    the delay-margin requirement, at least 10 (each tick adds a state to the loop, so the
    search costs about the cube of this).

    Parameters
    ----------
    digital : DigitalConfig
        Sampled.
    requirement_s : float
        The delay-margin requirement [s].
    """
    return max(10, math.ceil(2.0 * requirement_s * digital.base_rate() - 1e-9))


def multirate_margins(point: str, ctrl, digital: DigitalConfig, q1: float, *,
                      poles: tuple[np.ndarray, float] | None = None,
                      max_delay_ticks: int | None = None) -> SampledLoopMargins:
    """Margins of the multi-rate sampled loop at ``point`` (module docstring).

    Parameters
    ----------
    point : str
        One of :data:`~qarm_ctrl.controller.loops.ANALYSIS_POINTS`.
    ctrl : PaperController
        The controller blocks.
    digital : DigitalConfig
        Multi-rate (``digital.multirate``).
    q1 : float
        Arm angle of the linearisation [rad].
    poles : (ndarray, float), optional
        :func:`closed_loop_poles` of the same loop, if already computed.
    max_delay_ticks : int, optional
        How many base ticks of delay to search (:func:`delay_search_ticks` by default:
        twice the default 20 ms requirement).  If none destabilises, the delay margin
        reported is ``max_delay_ticks`` ticks, a lower bound.

    Returns
    -------
    SampledLoopMargins

    Raises
    ------
    ValueError
        For an unknown point, or a ``digital`` that is not multi-rate.
    RuntimeError
        If the lifted closed loop and the loop reclosed at the point disagree about
        stability (they are the same loop).
    """
    return _multirate(point, ctrl, digital, q1, poles=poles,
                      max_delay_ticks=max_delay_ticks)[0]


class _Prepared:
    """One sampled closed loop (controller blocks, digital, arm angle) and each point's
    loop opened from it: the wiring is sampled once (and once more at the attitude rate
    for the single-rate approximation of a multi-rate loop), then opened at each point's
    held command by :func:`~qarm_ctrl.controller.loops.open_at_command` (the point's
    summing block acts on held signals, so opening the sampled wiring is sampling the
    opened one: equal to loop_transfer's, tests/test_sampled_analysis.py).  With lagging
    rotors the wrench points' summing blocks are inside the held vehicle; those points
    fall back to loop_transfer and periodic_margins."""

    def __init__(self, ctrl, digital: DigitalConfig, q1: float):
        from qarm_ctrl.controller.loops import sampled_wiring
        from qarm_ctrl.controller.wiring import closed_loop_wiring

        self.ctrl, self.digital, self.q1 = ctrl, digital, float(q1)
        wiring = closed_loop_wiring(ctrl, plant="linear", q1=self.q1)
        self.groups = {b.name: rate_group(b.name) for b in wiring.blocks
                       if b.role == "controller"}
        self.producer = {y: b.name for b in wiring.blocks for y in b.outputs}
        self.sw = sampled_wiring(wiring, digital)
        closed = self.sw.lifted()
        A = np.asarray(closed.A, float)
        self.poles = np.linalg.eigvals(A) if A.shape[0] else np.zeros(0, complex)
        self.period = float(closed.dt)
        self.sw1 = (sampled_wiring(wiring, dataclasses.replace(digital, position_rate=0.0))
                    if digital.multirate else self.sw)
        self._names = {b.name for b in self.sw.wiring.blocks}

    def group(self, point: str) -> str:
        """The rate group that writes the point's command."""
        from qarm_ctrl.controller.loops import ANALYSIS_POINTS

        return self.groups[self.producer[ANALYSIS_POINTS[point][0]]]

    def _opened(self, sw, point: str):
        from qarm_ctrl.controller.loops import open_at_command

        if f"ap_{point}" not in self._names:
            return None
        return dataclasses.replace(sw, wiring=open_at_command(sw.wiring, point))

    def loop(self, point: str):
        """L at the point: exact at one rate and at a position point (lifted), the
        single-rate approximation at an attitude point of a multi-rate loop."""
        import control

        from qarm_ctrl.controller.loops import ANALYSIS_POINTS, loop_transfer

        command, plant_side = ANALYSIS_POINTS[point]
        sw = self.sw if self.group(point) == "position" else self.sw1
        opened = self._opened(sw, point)
        if opened is None:
            return loop_transfer(point, ctrl=self.ctrl, q1=self.q1, digital=self.digital)
        lifted = opened.lifted()
        sub = lifted.select([command], [plant_side])
        # (all the opened loop's states, as loop_transfer's: dropping the structurally
        # disconnected ones is exact but changed the round-off of L at 1e-5 rad/s enough
        # for allmargin to find thousands of spurious phase crossovers there)
        return control.ss(np.asarray(sub.A, float), np.asarray(sub.B, float),
                          -np.asarray(sub.C, float), -np.asarray(sub.D, float),
                          float(lifted.dt), inputs=[plant_side], outputs=[command],
                          name=f"L_{point}")

    def ticks(self, point: str):
        """Per base tick of one period: (A, b, c, d) of the loop opened at the point."""
        from qarm_ctrl.controller.loops import ANALYSIS_POINTS

        opened = self._opened(self.sw, point)
        if opened is None:
            return _break_ticks(self.ctrl, self.digital, self.q1, point)
        command, plant_side = ANALYSIS_POINTS[point]
        out = []
        for lp in opened.tick_loops():
            s = lp.select([command], [plant_side])
            out.append((np.asarray(s.A, float), np.asarray(s.B, float)[:, 0],
                        np.asarray(s.C, float)[0], float(np.asarray(s.D)[0, 0])))
        return out


def _batched_radius(ticks, gains: np.ndarray) -> np.ndarray:
    """Spectral radius over one period for each gain (the delay-free case of
    periodic_margins' ``_radius``, stacked)."""
    M = None
    for A, b, c, d in ticks:
        with np.errstate(divide="ignore"):
            f = gains / (1.0 - gains * d)
        Acl = A[None] + f[:, None, None] * np.outer(b, c)[None]
        M = Acl if M is None else Acl @ M
    return np.abs(np.linalg.eigvals(M)).max(axis=1)


def _coupled_ticks(ticks):
    """The ticks restricted to the states structurally reachable from the loop's input
    and observable at its output in some tick.  The span of the reachable states and of
    the unobservable ones is invariant under every tick's matrix, and the feedback at
    the point only adds edges from observable to reachable states, so the closed loop's
    other eigenvalues do not depend on the gain: for a stable nominal loop, the radius
    reaches 1 exactly when this part's does."""
    G = np.zeros(ticks[0][0].shape, dtype=bool)
    b = np.zeros(G.shape[0], dtype=bool)
    c = np.zeros(G.shape[0], dtype=bool)
    for A, bi, ci, _ in ticks:
        G |= A != 0
        b |= bi != 0
        c |= ci != 0
    reach, seen = b.copy(), c.copy()
    while True:
        new = reach | G[:, reach].any(axis=1)
        if np.array_equal(new, reach):
            break
        reach = new
    while True:
        new = seen | G[seen, :].any(axis=0)
        if np.array_equal(new, seen):
            break
        seen = new
    keep = reach & seen
    return [(A[np.ix_(keep, keep)], bi[keep], ci[keep], d) for A, bi, ci, d in ticks]


def _periodic_gains(ticks, chunk: int = 40) -> tuple[float, float]:
    """(reduction, increase) margins [dB] exactly as periodic_margins finds them: the
    first grid point of 0.25 dB steps to +-60 dB where the spectral radius is >= 1,
    refined by bisection on its ``_radius``.  The grid is evaluated stacked, ``chunk``
    points at a time outward from 0 dB, on the gain-dependent part of the loop
    (:func:`_coupled_ticks`); the nominal loop must be stable."""
    from scipy.optimize import brentq

    from qarm_ctrl.controller.loops import _radius

    part = _coupled_ticks(ticks)
    out = []
    for grid in (np.arange(0.0, -60.0 - 1e-9, -0.25), np.arange(0.0, 60.0 + 1e-9, 0.25)):
        found = None
        for start in range(1, grid.size, chunk):
            sub = grid[start:start + chunk]
            hit = np.nonzero(_batched_radius(part, 10.0 ** (sub / 20.0)) >= 1.0)[0]
            if hit.size:
                found = start + int(hit[0])
                break
        if found is None:
            out.append(math.inf if grid[-1] > 0 else -math.inf)
            continue
        out.append(float(brentq(lambda v: _radius(ticks, 10 ** (v / 20)) - 1.0,
                                grid[found - 1], grid[found], xtol=1e-10)))
    return out[0], out[1]


def multirate_point_margins(ctrl, digital: DigitalConfig, q1: float, points=None, *,
                            max_delay_ticks: int | None = None
                            ) -> dict[str, SampledLoopMargins]:
    """:func:`multirate_margins` at several points of one closed loop, its wiring sampled
    once.

    Parameters
    ----------
    ctrl : PaperController
        The controller blocks.
    digital : DigitalConfig
        Multi-rate.
    q1 : float
        Arm angle of the linearisation [rad].
    points : iterable of str, optional
        Analysis points (all by default).
    max_delay_ticks : int, optional
        As for :func:`multirate_margins`.

    Returns
    -------
    dict of str to SampledLoopMargins
    """
    from qarm_ctrl.controller.loops import ANALYSIS_POINTS

    points = list(ANALYSIS_POINTS) if points is None else list(points)
    for p in points:
        if p not in ANALYSIS_POINTS:
            raise ValueError(f"point = {p!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    if not (isinstance(digital, DigitalConfig) and digital.multirate):
        raise ValueError(f"digital = {digital!r}: multirate_margins needs a multi-rate "
                         "DigitalConfig (digital.position_rate < digital.attitude_rate)")
    prep = _Prepared(ctrl, digital, q1)
    return {p: _multirate(p, ctrl, digital, q1, max_delay_ticks=max_delay_ticks,
                          prepared=prep)[0] for p in points}


def _multirate(point: str, ctrl, digital: DigitalConfig, q1: float, *, poles=None,
               max_delay_ticks: int | None = None, prepared: _Prepared | None = None):
    """:func:`multirate_margins` and the loop its phase margins are allmargin's of."""
    from qarm_ctrl.controller.loops import ANALYSIS_POINTS, _radius

    if point not in ANALYSIS_POINTS:
        raise ValueError(f"point = {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    if not (isinstance(digital, DigitalConfig) and digital.multirate):
        raise ValueError(f"digital = {digital!r}: multirate_margins needs a multi-rate "
                         "DigitalConfig (digital.position_rate < digital.attitude_rate)")
    q1 = float(q1)
    if max_delay_ticks is None:
        max_delay_ticks = delay_search_ticks(digital)
    prep = _Prepared(ctrl, digital, q1) if prepared is None else prepared
    poles, period = (prep.poles, prep.period) if poles is None else poles
    stable, n_bad, n_marg, _ = sampled_stability(poles, period)
    rho = float(np.abs(poles).max()) if poles.size else 0.0
    ticks = prep.ticks(point)
    dt = prep.sw.dt
    rho_point = _radius(ticks, 1.0)
    if (rho_point < 1.0) != (rho < 1.0) and abs(rho - 1.0) > 1e-9:
        raise RuntimeError(f"{point}: the lifted closed loop (spectral radius {rho:.9g}) and "
                           f"the loop reclosed at the point ({rho_point:.9g}) disagree")
    loop = prep.loop(point)
    lm = _quiet(allmargin, loop)
    lifted = prep.group(point) == "position"
    approximate = () if lifted else ("phase_margin", "disk_margin", "max_sensitivity")
    gm, gm_w, dm, dm_w = lm.gain_margin, lm.gm_frequency, lm.delay_margin, lm.dm_frequency
    delay_ticks = 0
    if stable:
        gains, freqs = [], []
        for g_db in _periodic_gains(ticks):
            if math.isfinite(g_db):
                k = 10.0 ** (g_db / 20.0)
                gains.append(k)
                beyond = 10.0 ** (math.copysign(1e-6, g_db) / 20.0)   # 1e-6 dB past it
                freqs.append(_mode_frequency(ticks, k * beyond, dt))
        gm, gm_w = np.array(gains), np.array(freqs)
        delay_ticks = next((n for n in range(1, max_delay_ticks + 1)
                            if _radius(ticks, 1.0, n) >= 1.0), None)
        if delay_ticks is None:
            dm, dm_w = np.array([max_delay_ticks * dt]), np.array([math.nan])
        else:
            dm = np.array([(delay_ticks - 1) * dt])
            dm_w = np.array([_mode_frequency(ticks, 1.0, dt, delay_ticks)])
        exact = _EXACT
    else:
        approximate = tuple(dict.fromkeys(approximate + ("gain_margin", "delay_margin")))
        exact = ("stable",)
    disk = {}
    if not stable:
        disk = dict(disk_margin=0.0, disk_gain_margin=(1.0, 1.0), disk_phase_margin=0.0,
                    disk_frequency=math.nan)
    where = (f"the loop lifted over the position period {period:g} s (exact: ax_d is "
             "held over it)" if lifted else
             "the single-rate approximation (position PID at the attitude rate; "
             "approximate)")
    definition = (
        "stable: spectral radius of the closed loop lifted over the period (exact); gain "
        "margins: the constant gains at the held command where the lifted loop's "
        "spectral radius reaches 1 (exact, as periodic_margins); delay margin: the "
        "largest whole number of base ticks of delay at the held command that keeps it "
        f"below 1 (exact, in ticks of {dt:g} s); phase and disk margins: allmargin of "
        f"{where}")
    fields = {f.name: getattr(lm, f.name) for f in dataclasses.fields(LoopMargins)}
    fields.update(
        gain_margin=_frozen(gm), gm_frequency=_frozen(gm_w), delay_margin=_frozen(dm),
        dm_frequency=_frozen(dm_w), stable=stable, unstable_closed_loop_poles=n_bad,
        marginal_closed_loop_poles=n_marg, stability_method="lifted eigenvalues", **disk)
    return SampledLoopMargins(
        **fields, point=point, period=period, base_dt=dt, spectral_radius=rho,
        delay_ticks=delay_ticks, max_delay_ticks=max_delay_ticks, exact=exact,
        approximate=approximate, definition=definition), loop


def _frozen(values) -> np.ndarray:
    a = np.array(values, dtype=float).reshape(-1)
    a.setflags(write=False)
    return a
