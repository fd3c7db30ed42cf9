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

__all__ = ["SampledLoopMargins", "multirate_margins", "closed_loop_poles",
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
        tag = ("approximate: the single-rate loop, position PID at the attitude rate"
               if "phase_margin" in self.approximate else "exact: the loop lifted over "
               f"{self.period:g} s")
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


def _multirate(point: str, ctrl, digital: DigitalConfig, q1: float, *, poles=None,
               max_delay_ticks: int | None = None):
    """:func:`multirate_margins` and the loop its phase margins are allmargin's of."""
    from qarm_ctrl.controller.loops import ANALYSIS_POINTS, loop_transfer, periodic_margins

    if point not in ANALYSIS_POINTS:
        raise ValueError(f"point = {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    if not (isinstance(digital, DigitalConfig) and digital.multirate):
        raise ValueError(f"digital = {digital!r}: multirate_margins needs a multi-rate "
                         "DigitalConfig (digital.position_rate < digital.attitude_rate)")
    q1 = float(q1)
    if max_delay_ticks is None:
        max_delay_ticks = delay_search_ticks(digital)
    poles, period = closed_loop_poles(ctrl, digital, q1) if poles is None else poles
    stable, n_bad, n_marg, _ = sampled_stability(poles, period)
    rho = float(np.abs(poles).max()) if poles.size else 0.0
    per = periodic_margins(point, ctrl=ctrl, digital=digital, q1=q1,
                           max_delay_ticks=max_delay_ticks)
    if (per.spectral_radius < 1.0) != (rho < 1.0) and abs(rho - 1.0) > 1e-9:
        raise RuntimeError(f"{point}: the lifted closed loop (spectral radius {rho:.9g}) and "
                           f"the loop reclosed at the point ({per.spectral_radius:.9g}) "
                           "disagree")
    loop = loop_transfer(point, ctrl=ctrl, q1=q1, digital=digital)
    lm = _quiet(allmargin, loop)
    command = ANALYSIS_POINTS[point][0]
    lifted = _command_group(ctrl, point, q1, command) == "position"
    approximate = () if lifted else ("phase_margin", "disk_margin", "max_sensitivity")
    gm, gm_w, dm, dm_w = lm.gain_margin, lm.gm_frequency, lm.delay_margin, lm.dm_frequency
    if stable:
        ticks = _break_ticks(ctrl, digital, q1, point)
        gains, freqs = [], []
        for g_db in (per.gain_reduction_margin_db, per.gain_margin_db):
            if math.isfinite(g_db):
                k = 10.0 ** (g_db / 20.0)
                gains.append(k)
                beyond = 10.0 ** (math.copysign(1e-6, g_db) / 20.0)   # 1e-6 dB past it
                freqs.append(_mode_frequency(ticks, k * beyond, per.dt))
        gm, gm_w = np.array(gains), np.array(freqs)
        n = per.delay_ticks
        if n is None:
            dm, dm_w = np.array([max_delay_ticks * per.dt]), np.array([math.nan])
        else:
            dm = np.array([(n - 1) * per.dt])
            dm_w = np.array([_mode_frequency(ticks, 1.0, per.dt, n)])
        exact = _EXACT
    else:
        approximate = tuple(dict.fromkeys(approximate + ("gain_margin", "delay_margin")))
        exact = ("stable",)
    disk = {}
    if not stable:
        disk = dict(disk_margin=0.0, disk_gain_margin=(1.0, 1.0), disk_phase_margin=0.0,
                    disk_frequency=math.nan)
    where = (f"the loop lifted over the position period {per.period:g} s (exact: ax_d is "
             "held over it)" if lifted else
             "the single-rate approximation (position PID at the attitude rate; "
             "approximate)")
    definition = (
        "stable: spectral radius of the closed loop lifted over the period (exact); gain "
        "margins: the constant gains at the held command where the lifted loop's "
        "spectral radius reaches 1 (exact, periodic_margins); delay margin: the largest "
        "whole number of base ticks of delay at the held command that keeps it below 1 "
        f"(exact, in ticks of {per.dt:g} s); phase and disk margins: allmargin of {where}")
    fields = {f.name: getattr(lm, f.name) for f in dataclasses.fields(LoopMargins)}
    fields.update(
        gain_margin=_frozen(gm), gm_frequency=_frozen(gm_w), delay_margin=_frozen(dm),
        dm_frequency=_frozen(dm_w), stable=stable, unstable_closed_loop_poles=n_bad,
        marginal_closed_loop_poles=n_marg, stability_method="lifted eigenvalues", **disk)
    return SampledLoopMargins(
        **fields, point=point, period=per.period, base_dt=per.dt, spectral_radius=rho,
        delay_ticks=per.delay_ticks, max_delay_ticks=per.max_delay_ticks, exact=exact,
        approximate=approximate, definition=definition), loop


def _frozen(values) -> np.ndarray:
    a = np.array(values, dtype=float).reshape(-1)
    a.setflags(write=False)
    return a


def _command_group(ctrl, point: str, q1: float, command: str) -> str:
    """The rate group of the block that writes ``command``."""
    from qarm_ctrl.controller.wiring import closed_loop_wiring

    wiring = closed_loop_wiring(ctrl, plant="linear", q1=q1)
    return rate_group(wiring.producer(command)[0].name)
