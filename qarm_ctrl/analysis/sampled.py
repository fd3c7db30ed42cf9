r"""Margins of the sampled loop of a digital controller, single- and multi-rate.

A design whose ``[digital]`` table is sampled (``digital.attitude_rate > 0``) is judged on
its loop in discrete time (:func:`~qarm_ctrl.controller.loops.sampled_loop`, the one
wiring sampled).  With every rate group at one rate that loop is time-invariant and
:func:`~qarm_ctrl.analysis.margins.allmargin` of
:func:`~qarm_ctrl.controller.loops.loop_transfer` is exact.  With a slower position group,
or with the estimators stepped at the IMU rate (``digital.estimation = "estimators"``),
the loop is *periodic* (period :math:`T_p = N T`, :math:`T` the base period) and a loop
broken at a point whose command changes within the period has no frequency response.
Every margin is then defined by the perturbation that defines it for a time-invariant
loop: **a constant complex gain** :math:`f` applied at every base tick to the held
command at the break point (``plant side = f * command``).  The loop closed with
:math:`f` is still periodic; it is stable when its Floquet multipliers (the eigenvalues
of its monodromy over :math:`T_p`) lie inside the unit circle.  :math:`f` is
*critical* when a multiplier lies on it, equivalently when :math:`1/f` is an eigenvalue
of the lifted :math:`N \times N` loop :math:`H(e^{j\theta})` (its characteristic loci).
For a time-invariant loop these are the Nyquist condition :math:`1 + f L(z) = 0` on
:math:`|z| = 1` and every margin below is the classical one (tested against allmargin
for a single-rate loop lifted 2- and 5-fold).  Per point (:func:`multirate_margins`, a
:class:`SampledLoopMargins`), all exact:

* **stable**: the closed loop's lifted spectral radius below 1;
* **gain margins** (:math:`f = k` real): the gains nearest 1 either way at which the
  spectral radius reaches 1 (:func:`~qarm_ctrl.controller.loops.periodic_margins`'
  scan and bisection);
* **phase margins** (:math:`f = e^{-j\varphi}`): every :math:`\varphi \in (0, 180°]`
  at which a multiplier crosses the unit circle: the crossings of the unit circle by
  the characteristic loci, :math:`|\lambda_i(e^{j\theta})| = 1`,
  :math:`\varphi = \arg\lambda_i` (refined; each confirmed on the closed loop), with the
  number of multipliers outside along :math:`e^{-j\varphi}` (0.25° scan) kept as a
  check (a disagreeing cell is recounted finer and its changes added, else
  RuntimeError; :func:`_phase_margins`), signed and placed at the frequency of the mode
  that crosses (its mean rotation per base tick), as allmargin's for an LTI loop;
* **disk margin** (:math:`f` in the disk family of skew :math:`\sigma`,
  :math:`f = (2 + (1-\sigma)\delta)/(2 - (1+\sigma)\delta)`, :math:`|\delta| < \alpha`):
  the smallest :math:`|\delta|` of a critical :math:`f = 1/\lambda` over the loci,
  :math:`\alpha = \min_{\theta, i} |2(1 - \lambda_i)/((1-\sigma)\lambda_i + 1 + \sigma)|`;
* :math:`M_s`: :math:`1/\min_{\theta,i}|1 - \lambda_i(e^{j\theta})|` (the skew-1 disk:
  for an LTI loop :math:`\max|S|`).  The :math:`\ell_2` gain of the periodic
  sensitivity operator, :math:`\sup_\theta \bar\sigma((I - H)^{-1})`, is at least this
  and is not computed;
* **delay margin**: the largest whole number of base ticks of delay at the held command
  the loop tolerates, :math:`(n - 1)\,T`, ``n`` the fewest that destabilise (a
  fractional delay inside the hold is not a perturbation of the ticks; not computed).

Never "stable" for an unstable closed loop: :attr:`SampledLoopMargins.stable` is the
lifted closed loop's verdict; an unstable loop has disk margin 0 and no :math:`M_s`.
See docs/analysis.md §18.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy import linalg, optimize

from qarm_ctrl.analysis._frequency import dynamics_grid
from qarm_ctrl.analysis.margins import LoopMargins, _db, _disk_intercepts, _json_number
from qarm_ctrl.controller.digital import DigitalConfig

__all__ = ["SampledLoopMargins", "multirate_margins", "multirate_point_margins",
           "closed_loop_poles",
           "sampled_stability", "delay_search_ticks", "ZPLANE_TOLERANCE"]

#: Closed-loop eigenvalues with :math:`|z| \ge 1 - ` this count as unstable (marginal
#: within it of the unit circle), as :data:`~qarm_ctrl.analysis.margins.INTEGRATOR_TOLERANCE`
#: does for continuous poles.
ZPLANE_TOLERANCE = 1e-9

_EXACT = ("stable", "gain_margin", "delay_margin", "phase_margin", "disk_margin",
          "max_sensitivity")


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
    r"""Margins of one analysis point of a periodic sampled loop (:func:`multirate_margins`).

    A :class:`~qarm_ctrl.analysis.margins.LoopMargins` whose every field is the periodic
    loop's against a constant complex gain at the held command (module docstring):
    ``stable``, the gain margins, the phase margins (every critical
    :math:`\varphi`, signed as allmargin's), the disk margin and :math:`M_s`
    (:attr:`max_sensitivity`) exactly, the delay margin in whole base ticks.
    Frequencies are those of the closed loop's mode that reaches the unit circle: the
    alias of its Floquet multiplier's :math:`\arg\mu / T_p` nearest its mean rotation
    per base tick, in :math:`[0, \pi/T]` (for a time-invariant loop the crossover
    frequencies of its frequency response).  ``dt`` is the base period :math:`T`.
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
    max_sensitivity : float
        :math:`M_s = 1/\min|1 - \lambda|` over the characteristic loci (nan if unstable).
    ms_frequency : float
        The frequency of its critical mode [rad/s].
    exact : tuple of str
        The fields that are exact for the periodic loop (all of them; the delay margin
        in whole ticks).
    definition : str
        What each number means, in words.
    """

    point: str = ""
    period: float = 0.0
    base_dt: float = 0.0
    spectral_radius: float = math.nan
    delay_ticks: int | None = None
    max_delay_ticks: int = 0
    max_sensitivity: float = math.nan
    ms_frequency: float = math.nan
    exact: tuple[str, ...] = ()
    definition: str = ""

    def table(self) -> str:
        """A plain-text table of every margin of the periodic loop."""
        verdict = "STABLE" if self.stable else "NOT STABLE"
        lines = [f"Loop margins: periodic sampled loop at {self.point!r} (base period "
                 f"{self.base_dt:g} s, periodic over {self.period:g} s); every margin "
                 "against a constant complex gain at the held command (exact)",
                 f"Closed loop {verdict}: lifted spectral radius "
                 f"{self.spectral_radius:.6g} per {self.period:g} s; "
                 f"{self.unstable_closed_loop_poles} unstable, "
                 f"{self.marginal_closed_loop_poles} marginal eigenvalue(s)"]
        if not self.stable:
            lines.append("  (margins below are distances to the boundary, not guarantees)")
        lines.append("Gain margins:")
        if not self.gain_margin.size:
            lines.append("  (no destabilising gain within +/-60 dB)")
        for g, w in zip(self.gain_margin, self.gm_frequency, strict=True):
            lines.append(f"  GM {g:.6g} ({_db(g):+.4g} dB), mode at {w:.6g} rad/s")
        if self.delay_ticks is None:
            lines.append(f"Delay (whole ticks): no whole-tick delay up to "
                         f"{self.max_delay_ticks} ticks destabilises "
                         f"(DM >= {self.binding_delay_margin:.6g} s)")
        else:
            lines.append(f"Delay (whole ticks): tolerates {max(self.delay_ticks - 1, 0)} "
                         f"tick(s) ({self.binding_delay_margin:.6g} s); {self.delay_ticks} "
                         f"tick(s) ({self.delay_ticks * self.base_dt:.6g} s) destabilise")
        lines.append("Phase margins:")
        if not self.phase_margin.size:
            lines.append("  (no critical phase)")
        for p, w in zip(self.phase_margin, self.pm_frequency, strict=True):
            lines.append(f"  PM {p:+.6g} deg, mode at {w:.6g} rad/s")
        lo, hi = self.disk_gain_margin
        lines.append(f"Disk margin alpha {self.disk_margin:.6g} at {self.disk_frequency:.6g} "
                     f"rad/s; gain {_db(lo):+.4g}/{_db(hi):+.4g} dB; phase "
                     f"+/-{self.disk_phase_margin:.6g} deg; Ms {self.max_sensitivity:.6g} "
                     f"at {self.ms_frequency:.6g} rad/s")
        lines.append(f"Definition: {self.definition}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """A JSON-able dict (as :meth:`LoopMargins.to_dict`, plus the periodic fields)."""
        base = dataclasses.replace(self, exact=(), delay_ticks=0)
        out = LoopMargins.to_dict(base)
        out["exact"] = list(self.exact)
        out["delay_ticks"] = self.delay_ticks
        out["definition"] = self.definition
        for k in ("spectral_radius", "period", "base_dt", "max_sensitivity", "ms_frequency"):
            out[k] = _json_number(getattr(self, k))
        return out


# --------------------------------------------------------------------------------------
# The periodic loop broken at a point
# --------------------------------------------------------------------------------------
def _estimation(ctrl, digital: DigitalConfig, sensors, estimators) -> tuple[dict, dict]:
    """closed_loop_wiring's and sampled_wiring's estimator arguments (none unless the
    controller reads the estimators)."""
    from qarm_ctrl.controller.loops import _estimation as est_args
    from qarm_ctrl.controller.loops import _sampling

    est = est_args(digital, sensors, estimators)
    return est, _sampling(est, ctrl)


def _break_ticks(ctrl, digital: DigitalConfig, q1: float, point: str, sensors=None,
                 estimators=None):
    """Per base tick of one period: (A, b, c, d) of the loop opened at the held command
    (periodic_margins' construction)."""
    from qarm_ctrl.controller.loops import ANALYSIS_POINTS, open_at_command, sampled_wiring
    from qarm_ctrl.controller.wiring import closed_loop_wiring

    command, plant_side = ANALYSIS_POINTS[point]
    est, samp = _estimation(ctrl, digital, sensors, estimators)
    wiring = open_at_command(closed_loop_wiring(ctrl, plant="linear", q1=q1, **est), point)
    sw = sampled_wiring(wiring, digital, **samp)
    out = []
    for lp in sw.tick_loops():
        s = lp.select([command], [plant_side])
        out.append((np.asarray(s.A, float), np.asarray(s.B, float)[:, 0],
                    np.asarray(s.C, float)[0], float(np.asarray(s.D)[0, 0])))
    return out


def _closed_ticks(ticks, k, delay: int = 0) -> list[np.ndarray]:
    """Each base tick's closed-loop matrix with ``plant side = k * command`` delayed by
    ``delay`` base ticks (the construction of periodic_margins, as matrices); ``k`` may
    be complex."""
    out = []
    dtype = complex if np.iscomplexobj(k) else float
    for A, b, c, d in ticks:
        n = A.shape[0]
        if delay == 0:
            Acl = A + np.outer(b, c) * (k / (1.0 - k * d))
        else:
            Acl = np.zeros((n + delay, n + delay), dtype)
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
    (:math:`x_{i+1} = A_i x_i`, :math:`x_0 = v`); the per-tick multiplier is the
    least-squares :math:`\hat z = \sum x_i^H x_{i+1} / \sum x_i^H x_i` and the frequency
    the alias of the multiplier's :math:`\arg\mu / T_p` nearest :math:`\arg\hat z / T`,
    in :math:`[0, \pi/T]`.  For a time-invariant loop :math:`x_i = z^i v` exactly, so
    this is the phase-crossover frequency of its frequency response; for a periodic
    loop it is the mode's mean rotation per tick.
    """
    return abs(_signed_mode_frequency(_closed_ticks(ticks, k, delay), dt, largest=True))


# --------------------------------------------------------------------------------------
# Exact margins against a constant complex gain at the break point
# --------------------------------------------------------------------------------------
#: Phase-margin scan step [rad] (0.25 deg) of the perturbation f = e^{-j phi}; 1 deg for
#: a loop of more than _LARGE_LOOP gain-dependent states (the estimators' loops).
_PHASE_STEP = math.radians(0.25)
_PHASE_STEP_LARGE = math.radians(1.0)
_LARGE_LOOP = 40
#: Loci below this are structural zeros (critical gains beyond 1e9 are not perturbations).
_ZERO_LOCUS = 1e-9
#: Loci above this: H is evaluated next to an open-loop multiplier (its pencil instead).
_LARGE_LOCUS = 1e5
#: Uniform points in theta in [0, pi] added to the dynamics grid of the lifted loop.
_UNIFORM_THETA = 1000
#: Distance to a multiplier of the open loop within which the loci come from the pencil.
_NEAR_POLE = 1e-7
#: Next to an open-loop multiplier, the loci on every this-many-th grid point (pencil).
_PENCIL_THIN = 10
#: The few smallest local minima of a locus function refined (as allmargin's disk peaks).
_REFINED_MINIMA = 3
#: A grid-local minimum of |ln|lambda|| below this is searched for a grazing pair of
#: unit-circle crossings inside its cells (:meth:`_LiftedLoop.phase_crossings`).
_NEAR_CIRCLE = 0.05
#: A closed-loop multiplier within this of e^{j theta} confirms a locus crossing at theta.
_CROSSING_CHECK = 1e-6


class _LiftedLoop:
    r"""The loop opened at a point, lifted over one period of :math:`N` base ticks.

    From the ticks :math:`x_{k+1} = A_k x_k + b_k u_k`, :math:`y_k = c_k x_k + d_k u_k`
    (``u`` the plant side, ``y`` the held command; nominally :math:`u = y`):

    .. math::

        x_N = \Phi x_0 + Q\,\mathbf u,\qquad \mathbf y = C x_0 + D\,\mathbf u,

    :math:`\mathbf u, \mathbf y \in \mathbb C^N` the period's samples; :math:`H(z) = D + C
    (zI - \Phi)^{-1} Q` is the lifted :math:`N \times N` loop (from ``u`` to ``y``).
    Closed with ``u = f y`` at every tick, the monodromy is
    :math:`M(f) = \Phi + f\,Q (I - f D)^{-1} C`, and :math:`\det(zI - M(f)) = 0` with
    :math:`\det(zI - \Phi) \ne 0` iff :math:`1/f` is an eigenvalue of :math:`H(z)`.
    Built on the gain-dependent part of the loop (:func:`_coupled_ticks`).
    """

    def __init__(self, ticks, dt: float):
        self.ticks = _coupled_ticks(ticks)
        self.dt = float(dt)
        self.N = len(self.ticks)
        n = self.ticks[0][0].shape[0]
        P, Q = np.eye(n), np.zeros((n, self.N))
        C, D = np.zeros((self.N, n)), np.zeros((self.N, self.N))
        for k, (A, b, c, d) in enumerate(self.ticks):
            C[k], D[k] = c @ P, c @ Q
            D[k, k] += d
            P, Q = A @ P, A @ Q
            Q[:, k] += b
        self.Phi, self.Q, self.C, self.D = P, Q, C, D
        self.n = n
        # complex Schur form Phi = U T U^H: H(z) = D + (C U)(zI - T)^-1 (U^H Q), one
        # triangular solve per frequency (back substitution, stacked over frequencies)
        T, U = linalg.schur(P.astype(complex), output="complex") if n else (P, P)
        self._T, self._CU, self._UQ = T, C @ U, U.conj().T @ Q
        self.open_poles = np.diag(T).copy() if n else np.zeros(0, complex)

    # -- the closed loop with a constant gain f ---------------------------------------
    def monodromy(self, f) -> np.ndarray:
        """:math:`M(f)` for each gain of ``f`` (shape (m,); real or complex): shape
        (m, n, n)."""
        f = np.atleast_1d(np.asarray(f))
        if not np.iscomplexobj(f):
            f = f.astype(float)
        eye = np.eye(self.N)
        with np.errstate(all="ignore"):
            K = np.linalg.solve(eye[None] - f[:, None, None] * self.D[None],
                                np.broadcast_to(self.C.astype(f.dtype),
                                                (f.size, self.N, self.n)))
        return self.Phi[None] + f[:, None, None] * (self.Q[None] @ K)

    def multipliers(self, f) -> np.ndarray:
        """Floquet multipliers of the loop closed with each gain of ``f``: (m, n)."""
        if not self.n:
            return np.zeros((np.size(f), 0), complex)
        return np.linalg.eigvals(self.monodromy(f))

    def outside(self, f) -> np.ndarray:
        """How many multipliers lie outside the unit circle, per gain of ``f``."""
        return np.sum(np.abs(self.multipliers(f)) > 1.0, axis=-1)

    # -- the lifted loop's characteristic loci ----------------------------------------
    def loci(self, theta, thin: int = 1) -> np.ndarray:
        r"""Eigenvalues of :math:`H(e^{j\theta})`, shape (m, N); structural zeros
        (critical only for :math:`f = \infty`) as nan.  Next to the open loop's
        multipliers (integrators at :math:`z = 1`) :math:`H` is large and its finite
        eigenvalues lose digits: those rows come from the pencil (:meth:`_pencil_loci`,
        backward stable); with ``thin > 1`` only every ``thin``-th of them (and the first
        and last), the others all nan."""
        theta = np.atleast_1d(np.asarray(theta, float))
        z = np.exp(1j * theta)
        lam = np.full((z.size, self.N), np.nan, complex)
        near = (np.abs(z[:, None] - self.open_poles[None]) < _NEAR_POLE).any(axis=1)
        far = np.nonzero(~near)[0]
        if self.n and far.size:
            lam[far] = np.linalg.eigvals(self.D[None] + self._resolvent_product(z[far]))
        elif far.size:
            lam[far] = np.linalg.eigvals(self.D)[None]
        with np.errstate(invalid="ignore"):
            big = np.nanmax(np.abs(lam), axis=1, initial=0.0) > _LARGE_LOCUS
        rows = np.nonzero(near | big)[0]
        lam[rows] = np.nan
        if thin > 1 and rows.size > 2:
            rows = np.unique(np.concatenate([rows[::thin], rows[[0, -1]]]))
        for i in rows:
            lam[i] = self._pencil_loci(z[i])
        with np.errstate(invalid="ignore"):
            return np.where(np.abs(lam) > _ZERO_LOCUS, lam, np.nan)

    def _resolvent_product(self, z: np.ndarray) -> np.ndarray:
        r""":math:`C (zI - \Phi)^{-1} Q` for each ``z``, shape (m, N, N): back
        substitution in the Schur form, stacked over ``z``."""
        T, n = self._T, self.n
        X = np.zeros((z.size, n, self.N), complex)
        for i in range(n - 1, -1, -1):
            rhs = self._UQ[i][None] + np.einsum("j,mjk->mk", T[i, i + 1:], X[:, i + 1:])
            X[:, i] = rhs / (z - T[i, i])[:, None]
        return self._CU[None] @ X

    def radius(self, gains) -> np.ndarray:
        """Spectral radius of the loop closed with each real gain (lifted monodromy)."""
        return np.abs(self.multipliers(np.asarray(gains, float))).max(axis=-1)

    def _pencil_loci(self, z: complex) -> np.ndarray:
        r"""The loci at ``z`` on or next to a multiplier of :math:`\Phi` (an integrator
        at :math:`z = 1`): the finite eigenvalues of the pencil
        :math:`\left(\begin{smallmatrix} zI - \Phi & -Q \\ C & D\end{smallmatrix}\right)
        - \lambda \left(\begin{smallmatrix} 0 & 0 \\ 0 & I\end{smallmatrix}\right)`,
        the limits of the loci that stay finite (the rest, padded with nan)."""
        n, N = self.n, self.N
        A = np.block([[z * np.eye(n) - self.Phi, -self.Q], [self.C, self.D]]).astype(complex)
        B = np.zeros((n + N, n + N))
        B[n:, n:] = np.eye(N)
        ab = linalg.eigvals(A, B, homogeneous_eigvals=True)
        alpha, beta = ab[0], ab[1]
        finite = np.abs(beta) > 1e-9 * np.maximum(np.abs(alpha), 1.0)
        lam = alpha[finite] / beta[finite]
        out = np.full(N, np.nan, complex)
        lam = lam[np.argsort(np.abs(lam))][:N]
        out[:lam.size] = lam
        return out

    def theta_grid(self) -> np.ndarray:
        r""":math:`\theta = \omega T_p` in :math:`(0, \pi]`: the dynamics grid of the open
        loop's multipliers (as continuous-time equivalents :math:`\ln z / T_p`) cut at
        :math:`\pi`, plus a uniform grid, both ends included."""
        Tp = self.N * self.dt
        z = self.open_poles[np.abs(self.open_poles) > 1e-300]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.log(z.astype(complex)) / Tp
        w = dynamics_grid(s[np.isfinite(s)])
        theta = np.concatenate([w * Tp, np.linspace(0.0, math.pi, _UNIFORM_THETA + 1)[1:]])
        theta = theta[(theta > 0) & (theta < math.pi)]
        return np.unique(np.concatenate([theta, [0.0, math.pi]]))

    def grid_loci(self) -> tuple[np.ndarray, np.ndarray]:
        r"""``(theta, loci)`` on :meth:`theta_grid` (next to the open loop's multipliers
        every :data:`_PENCIL_THIN`-th point; rows without a finite locus dropped but the
        ends), evaluated once and shared by the disk margin, :math:`M_s` and the phase
        crossings."""
        if getattr(self, "_grid", None) is None:
            theta = self.theta_grid()
            lam = self.loci(theta, thin=_PENCIL_THIN)
            kept = ~np.all(np.isnan(lam), axis=1) | (theta == 0.0) | (theta == math.pi)
            self._grid = theta[kept], lam[kept]
        return self._grid

    def phase_crossings(self) -> list[tuple[float, complex]]:
        r"""``(theta, lambda)`` of every point where a characteristic locus crosses the
        unit circle, :math:`|\lambda_i(e^{j\theta})| = 1`, :math:`0 \le \theta \le \pi`
        (allmargin's gain crossovers, in the lifted loop's frequency).

        On the loci of :meth:`grid_loci`, per rank :math:`k` the :math:`k`-th largest
        finite modulus :math:`s_k(\theta)` (continuous between rows with as many finite
        loci): each sign change of :math:`\ln s_k` between neighbouring rows is refined
        by brentq (1e-14 rad); each grid-local minimum of :math:`|\ln s_k|` below
        :data:`_NEAR_CIRCLE` without a sign change beside it is minimised
        (bounded, 1e-13 rad) and, if it reaches the circle, split into its two
        crossings (a locus that grazes the circle inside one cell).
        """
        theta, lam = self.grid_loci()
        if not theta.size:
            return []
        mod = np.abs(lam)
        nfin = np.sum(np.isfinite(mod), axis=1)
        s = -np.sort(-np.where(np.isfinite(mod), mod, 0.0), axis=1)
        with np.errstate(divide="ignore"):
            g = np.log(s)

        def rank(k):
            def fun(t):
                m = np.abs(self.loci(np.array([t]))[0])
                m = -np.sort(-np.where(np.isfinite(m), m, 0.0))
                return math.log(m[k]) if m[k] > 0 else -745.0
            return fun

        roots = []
        for k in range(lam.shape[1]):
            gk, ok = g[:, k], k < nfin
            same = ok[:-1] & ok[1:] & (nfin[:-1] == nfin[1:])
            side = gk > 0.0
            change = same & (side[:-1] != side[1:])
            fun = rank(k)
            for i in np.nonzero(change)[0]:
                roots.append(optimize.brentq(fun, theta[i], theta[i + 1], xtol=1e-14))
            a = np.abs(gk)
            interior = np.nonzero(same[:-1] & same[1:] & ~change[:-1] & ~change[1:]
                                  & (a[1:-1] <= a[:-2]) & (a[1:-1] <= a[2:])
                                  & (a[1:-1] < _NEAR_CIRCLE))[0] + 1
            for i in interior:
                sign = 1.0 if gk[i] > 0 else -1.0
                lo, hi = theta[i - 1], theta[i + 1]
                res = optimize.minimize_scalar(lambda t, f=fun, sg=sign: sg * f(t),
                                               bounds=(lo, hi), method="bounded",
                                               options={"xatol": 1e-13})
                if res.fun < 0.0:
                    t = float(res.x)
                    roots += [optimize.brentq(fun, lo, t, xtol=1e-14),
                              optimize.brentq(fun, t, hi, xtol=1e-14)]
        out = []
        for t in sorted(roots):
            lam_t = self.loci(np.array([t]))[0]
            with np.errstate(invalid="ignore"):
                i = int(np.nanargmin(np.abs(np.log(np.abs(lam_t)))))
            out.append((float(t), complex(lam_t[i])))
        return out

    def locus_minima(self, funs) -> list[tuple[float, float, complex]]:
        r"""Per function of ``funs``, ``(min, theta, lambda)`` of ``fun(lambda)`` over
        the loci on the unit circle (:math:`0 \le \theta \le \pi`: the loci at
        :math:`-\theta` are the conjugates): on the grid of :meth:`theta_grid` (one
        evaluation of the loci; next to the open loop's multipliers every
        :data:`_PENCIL_THIN`-th point), its few smallest local minima refined."""
        theta, lam_grid = self.grid_loci()

        def best_of(fun, lam):
            with np.errstate(invalid="ignore"):
                v = np.where(np.isnan(lam), np.inf, fun(np.nan_to_num(lam, nan=0.0)))
            i = np.argmin(v, axis=1)
            rows = np.arange(v.shape[0])
            return v[rows, i], lam[rows, i]

        out = []
        for fun in funs:
            v, lam = best_of(fun, lam_grid)
            k = int(np.argmin(v))
            best = (float(v[k]), float(theta[k]), complex(lam[k]))
            interior = np.nonzero((v[1:-1] <= v[:-2]) & (v[1:-1] <= v[2:]))[0] + 1
            for i in interior[np.argsort(v[interior])[:_REFINED_MINIMA]]:
                res = optimize.minimize_scalar(
                    lambda t, fun=fun: min(float(best_of(fun, self.loci(np.array([t])))[0][0]),
                                           1e300),   # no finite locus there: not a minimum
                    bounds=(theta[i - 1], theta[i + 1]), method="bounded",
                    options={"xatol": 1e-13})
                if res.fun < best[0]:
                    t = float(res.x)
                    best = (float(res.fun), t,
                            complex(best_of(fun, self.loci(np.array([t])))[1][0]))
            out.append(best)
        return out

    # -- the frequency of a critical mode ---------------------------------------------
    def mode_frequency(self, f: complex, target: complex | None = None) -> float:
        r"""Signed frequency [rad/s] in :math:`[-\pi/T, \pi/T]` of the closed loop's mode
        (gain ``f``) whose multiplier is nearest ``target`` (nearest the unit circle by
        default): the alias of its multiplier's :math:`\arg\mu / T_p` nearest its mean
        rotation per base tick (:func:`_mode_frequency`)."""
        return _signed_mode_frequency(_closed_ticks(self.ticks, f), self.dt, target)


def _signed_mode_frequency(mats, dt: float, target=None, largest: bool = False) -> float:
    M = mats[0]
    for A in mats[1:]:
        M = A @ M
    z, V = np.linalg.eig(M)
    if largest:
        i = int(np.argmax(np.abs(z)))
    elif target is None:
        i = int(np.argmin(np.abs(np.abs(z) - 1.0)))
    else:
        i = int(np.argmin(np.abs(z - target)))
    x = V[:, i]
    num = den = 0j
    for A in mats:
        x1 = A @ x
        num += np.vdot(x, x1)
        den += np.vdot(x, x)
        x = x1
    rotation = float(np.angle(num / den)) / dt
    n, theta = len(mats), float(np.angle(z[i]))
    aliases = (theta + 2.0 * np.pi * np.arange(-n, n + 1)) / (n * dt)
    aliases = aliases[np.abs(aliases) <= np.pi / dt * (1 + 1e-12)]
    return float(aliases[np.argmin(np.abs(aliases - rotation))])


def _count_changes(count, grid: np.ndarray) -> list[float]:
    """Where the integer function ``count`` (vectorised) changes along the monotone
    ``grid``: each change bracketed by the grid and bisected to round-off."""
    c = count(grid)
    out = []
    for i in np.nonzero(np.diff(c))[0]:
        a, b, ca = float(grid[i]), float(grid[i + 1]), c[i]
        for _ in range(200):
            m = 0.5 * (a + b)
            if m in (a, b):
                break
            if count(np.array([m]))[0] == ca:
                a = m
            else:
                b = m
        out.append(0.5 * (a + b))
    return out


def _phase_margins(loop: _LiftedLoop) -> tuple[list[float], list[float]]:
    r"""Signed phase margins [rad] and their frequencies [rad/s] (module docstring).

    Each crossing of the unit circle by a characteristic locus
    (:meth:`_LiftedLoop.phase_crossings`, :math:`\lambda = e^{j\varphi}`) is a critical
    :math:`f = 1/\lambda = e^{-j\varphi}`: checked on the closed loop (a multiplier
    within :data:`_CROSSING_CHECK` of :math:`e^{j\theta}`, else RuntimeError),
    placed at the frequency :math:`w` of that mode and signed
    :math:`\varphi\,\mathrm{sign}(w)` (a crossing with :math:`\varphi < 0` is the
    conjugate of one at :math:`-\theta`), as allmargin's for an LTI loop.

    The number of multipliers outside the unit circle along :math:`f = e^{-j\varphi}`,
    :math:`\varphi \in [0, \pi]` (0.25 deg grid, 1 deg beyond :data:`_LARGE_LOOP`
    states), is kept as a check: a cell where it changes by :math:`\Delta` must hold a
    number of crossings :math:`m \ge |\Delta|` of the parity of :math:`\Delta`.  A cell
    that disagrees is refined: its count changes on a 64-fold finer grid, bisected to
    round-off, are added where no crossing lies (within 1e-7 rad); a disagreement left
    after that raises RuntimeError (never a silent drop).
    """
    found = []
    for t, lam in loop.phase_crossings():
        f = 1.0 / lam
        mu = loop.multipliers(np.array([f]))[0]
        if not mu.size or np.min(np.abs(mu - np.exp(1j * t))) > _CROSSING_CHECK:
            raise RuntimeError(f"a characteristic locus crosses the unit circle at theta = "
                               f"{t:.12g} (lambda = {lam:.12g}) but the loop closed with "
                               f"1/lambda has no multiplier at exp(j theta)")
        phi = float(np.angle(lam))
        # the mode's alias (sign, Nyquist band) from its eigenvector; its value from the
        # crossing's theta (exact on the circle; the eigenvector's is not, near-defective
        # lightly damped modes)
        w_mode = loop.mode_frequency(complex(f), complex(np.exp(1j * t)))
        aliases = (t + 2.0 * np.pi * np.arange(-loop.N, loop.N + 1)) / (loop.N * loop.dt)
        aliases = aliases[np.abs(aliases) <= np.pi / loop.dt * (1 + 1e-12)]
        w = float(aliases[np.argmin(np.abs(aliases - w_mode))])
        found.append((abs(phi), phi * (1.0 if w >= 0 else -1.0), abs(w)))

    def count(p):
        return loop.outside(np.exp(-1j * np.asarray(p, float)))

    step = _PHASE_STEP if loop.n <= _LARGE_LOOP else _PHASE_STEP_LARGE
    grid = np.linspace(0.0, math.pi, round(math.pi / step) + 1)
    c = count(grid)
    for i in range(grid.size - 1):
        a, b = float(grid[i]), float(grid[i + 1])
        delta = int(c[i + 1] - c[i])

        def inside(lo=a, hi=b):
            return sum(1 for p, _, _ in found if lo - 1e-12 <= p <= hi + 1e-12)

        def agrees(delta=delta):
            m = inside()
            return m >= abs(delta) and (m - delta) % 2 == 0

        if agrees():
            continue
        for phi in _count_changes(count, np.linspace(a, b, 65)):
            if all(abs(phi - p) > 1e-7 for p, _, _ in found):
                w = loop.mode_frequency(complex(np.exp(-1j * phi)))
                found.append((phi, phi * (1.0 if w >= 0 else -1.0), abs(w)))
        if not agrees():
            raise RuntimeError(
                f"phase margins: between phi = {math.degrees(a):.6g} and "
                f"{math.degrees(b):.6g} deg the number of multipliers outside the unit "
                f"circle changes by {delta} but {inside()} locus crossing(s) lie there")
    return [x[1] for x in found], [x[2] for x in found]


def _disk_delta(lam: np.ndarray, skew: float) -> np.ndarray:
    r""":math:`|\delta|` of the critical gain :math:`f = 1/\lambda` in the disk family
    :math:`f = (2 + (1-\sigma)\delta) / (2 - (1+\sigma)\delta)`."""
    return np.abs(2.0 * (1.0 - lam) / ((1.0 - skew) * lam + (1.0 + skew)))


def _complex_gain_margins(ticks, dt: float, stable: bool, skew: float = 0.0, *,
                          loop: _LiftedLoop | None = None) -> dict:
    """The phase margins, the disk margin and M_s of the loop at a point against a
    constant complex gain ``f`` at the held command (module docstring)."""
    loop = _LiftedLoop(ticks, dt) if loop is None else loop
    phis, pm_w = _phase_margins(loop)
    pms = [math.degrees(p) for p in phis]
    order = np.argsort(pm_w, kind="stable")
    out = dict(phase_margin=_frozen(np.array(pms)[order]),
               pm_frequency=_frozen(np.array(pm_w)[order]),
               integrators=int(np.sum(np.abs(loop.open_poles - 1.0) < 1e-9)),
               omega_range=(0.0, math.pi / dt), skew=float(skew))
    if not stable:
        return out | dict(disk_margin=0.0, disk_gain_margin=(1.0, 1.0), disk_phase_margin=0.0,
                          disk_frequency=math.nan, max_sensitivity=math.nan,
                          ms_frequency=math.nan)
    (alpha, t_d, lam_d), (inv_ms, t_s, lam_s) = loop.locus_minima(
        [lambda lam: _disk_delta(lam, skew), lambda lam: np.abs(1.0 - lam)])
    (g_lo, g_hi), dpm = _disk_intercepts(alpha, skew)
    out.update(
        disk_margin=float(alpha), disk_gain_margin=(g_lo, g_hi), disk_phase_margin=dpm,
        disk_frequency=abs(loop.mode_frequency(1.0 / lam_d, np.exp(1j * t_d))),
        max_sensitivity=1.0 / inv_ms if inv_ms > 0 else math.inf,
        ms_frequency=abs(loop.mode_frequency(1.0 / lam_s, np.exp(1j * t_s))))
    return out


def delay_search_ticks(digital: DigitalConfig, requirement_s: float = 0.020,
                       sensors=None) -> int:
    """How many base ticks of delay :func:`multirate_margins` searches by default: twice
    the delay-margin requirement, at least 10 (each tick adds a state to the loop, so the
    search costs about the cube of this).

    Parameters
    ----------
    digital : DigitalConfig
        Sampled.
    requirement_s : float
        The delay-margin requirement [s].
    sensors : SensorSuite, optional
        With ``digital.estimation = "estimators"``: the sensors, whose IMU rate is the
        base rate (the default suite if not given).
    """
    return max(10, math.ceil(2.0 * requirement_s * digital.base_rate(sensors) - 1e-9))


def _check_periodic(digital) -> None:
    if not (isinstance(digital, DigitalConfig) and digital.periodic):
        raise ValueError(f"digital = {digital!r}: multirate_margins needs a periodic "
                         "sampled loop: a multi-rate DigitalConfig (digital.position_rate "
                         "< digital.attitude_rate) or one reading the estimators "
                         "(digital.estimation = 'estimators')")


def multirate_margins(point: str, ctrl, digital: DigitalConfig, q1: float, *,
                      poles: tuple[np.ndarray, float] | None = None,
                      max_delay_ticks: int | None = None, sensors=None,
                      estimators=None) -> SampledLoopMargins:
    """Margins of the periodic sampled loop at ``point`` (module docstring).

    Parameters
    ----------
    point : str
        One of :data:`~qarm_ctrl.controller.loops.ANALYSIS_POINTS`.
    ctrl : PaperController
        The controller blocks.
    digital : DigitalConfig
        Multi-rate (``digital.multirate``), or reading the estimators.
    q1 : float
        Arm angle of the linearisation [rad].
    poles : (ndarray, float), optional
        :func:`closed_loop_poles` of the same loop, if already computed.
    max_delay_ticks : int, optional
        How many base ticks of delay to search (:func:`delay_search_ticks` by default:
        twice the default 20 ms requirement).  If none destabilises, the delay margin
        reported is ``max_delay_ticks`` ticks, a lower bound.
    sensors : SensorSuite, optional
        With ``digital.estimation = "estimators"``: the sensors (default suite).
    estimators : EstimatorConfig, optional
        With ``digital.estimation = "estimators"``: their settings (defaults).

    Returns
    -------
    SampledLoopMargins

    Raises
    ------
    ValueError
        For an unknown point, or a ``digital`` whose loop is not periodic.
    RuntimeError
        If the lifted closed loop and the loop reclosed at the point disagree about
        stability (they are the same loop).
    """
    from qarm_ctrl.controller.loops import ANALYSIS_POINTS

    if point not in ANALYSIS_POINTS:
        raise ValueError(f"point = {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    _check_periodic(digital)
    prep = _Prepared(ctrl, digital, q1, sensors=sensors, estimators=estimators)
    return _periodic(point, prep, poles=poles, max_delay_ticks=max_delay_ticks)


class _Prepared:
    """One sampled closed loop (controller blocks, digital, arm angle, sensors) and each
    point's loop opened from it: the wiring is sampled once, then opened at each point's
    held command by :func:`~qarm_ctrl.controller.loops.open_at_command` (the point's
    summing block acts on held signals, so opening the sampled wiring is sampling the
    opened one: equal to loop_transfer's and periodic_margins' ticks,
    tests/test_sampled_analysis.py).  With lagging rotors the wrench points' summing
    blocks are inside the held vehicle; those points fall back to sampling the opened
    wiring (:func:`_break_ticks`, loop_transfer)."""

    def __init__(self, ctrl, digital: DigitalConfig, q1: float, *, sensors=None,
                 estimators=None):
        from qarm_ctrl.controller.loops import sampled_wiring
        from qarm_ctrl.controller.wiring import closed_loop_wiring

        self.ctrl, self.digital, self.q1 = ctrl, digital, float(q1)
        self.sensors, self.estimators = sensors, estimators
        est, samp = _estimation(ctrl, digital, sensors, estimators)
        wiring = closed_loop_wiring(ctrl, plant="linear", q1=self.q1, **est)
        self.sw = sampled_wiring(wiring, digital, **samp)
        closed = self.sw.lifted()
        A = np.asarray(closed.A, float)
        self.poles = np.linalg.eigvals(A) if A.shape[0] else np.zeros(0, complex)
        self.period = float(closed.dt)
        self._names = {b.name for b in self.sw.wiring.blocks}

    def _opened(self, point: str):
        from qarm_ctrl.controller.loops import open_at_command

        if f"ap_{point}" not in self._names:
            return None
        return dataclasses.replace(self.sw, wiring=open_at_command(self.sw.wiring, point))

    def loop(self, point: str):
        """L at the point of a time-invariant (single-rate) loop."""
        import control

        from qarm_ctrl.controller.loops import ANALYSIS_POINTS, loop_transfer

        command, plant_side = ANALYSIS_POINTS[point]
        opened = self._opened(point)
        if opened is None:
            return loop_transfer(point, ctrl=self.ctrl, q1=self.q1, digital=self.digital,
                                 sensors=self.sensors, estimators=self.estimators)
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

        opened = self._opened(point)
        if opened is None:
            return _break_ticks(self.ctrl, self.digital, self.q1, point, self.sensors,
                                self.estimators)
        command, plant_side = ANALYSIS_POINTS[point]
        out = []
        for lp in opened.tick_loops():
            s = lp.select([command], [plant_side])
            out.append((np.asarray(s.A, float), np.asarray(s.B, float)[:, 0],
                        np.asarray(s.C, float)[0], float(np.asarray(s.D)[0, 0])))
        return out


def _periodic_gains(loop: _LiftedLoop, chunk: int = 40) -> tuple[float, float]:
    """(reduction, increase) margins [dB] as periodic_margins finds them: the first grid
    point of 0.25 dB steps to +-60 dB where the spectral radius is >= 1, refined by
    bisection (brentq, 1e-10 dB).  The grid is evaluated stacked, ``chunk`` points at a
    time outward from 0 dB, on the gain-dependent part of the loop lifted over the
    period (:class:`_LiftedLoop`: the other multipliers do not depend on the gain); the
    nominal loop must be stable."""
    out = []
    for grid in (np.arange(0.0, -60.0 - 1e-9, -0.25), np.arange(0.0, 60.0 + 1e-9, 0.25)):
        found = None
        for start in range(1, grid.size, chunk):
            sub = grid[start:start + chunk]
            hit = np.nonzero(loop.radius(10.0 ** (sub / 20.0)) >= 1.0)[0]
            if hit.size:
                found = start + int(hit[0])
                break
        if found is None:
            out.append(math.inf if grid[-1] > 0 else -math.inf)
            continue
        out.append(float(optimize.brentq(
            lambda v: float(loop.radius([10.0 ** (v / 20.0)])[0]) - 1.0,
            grid[found - 1], grid[found], xtol=1e-10)))
    return out[0], out[1]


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


def _unstable_gains(loop: _LiftedLoop) -> tuple[float, float]:
    """(reduction, increase) [dB] of an unstable loop: the gains nearest 0 dB either way
    on the same 0.25 dB grid to +-60 dB at which the number of multipliers outside the
    unit circle changes (distances to the boundary, as allmargin's crossovers of an
    unstable LTI loop), bisected."""
    def count(v):
        return loop.outside(10.0 ** (np.asarray(v, float) / 20.0))

    down = _count_changes(count, np.arange(-60.0, 0.0 + 1e-9, 0.25))
    up = _count_changes(count, np.arange(0.0, 60.0 + 1e-9, 0.25))
    return (down[-1] if down else -math.inf), (up[0] if up else math.inf)


def multirate_point_margins(ctrl, digital: DigitalConfig, q1: float, points=None, *,
                            max_delay_ticks: int | None = None, sensors=None,
                            estimators=None) -> dict[str, SampledLoopMargins]:
    """:func:`multirate_margins` at several points of one closed loop, its wiring sampled
    once.

    Parameters
    ----------
    ctrl : PaperController
        The controller blocks.
    digital : DigitalConfig
        Multi-rate, or reading the estimators.
    q1 : float
        Arm angle of the linearisation [rad].
    points : iterable of str, optional
        Analysis points (all by default).
    max_delay_ticks : int, optional
        As for :func:`multirate_margins`.
    sensors : SensorSuite, optional
        With ``digital.estimation = "estimators"``: the sensors (default suite).
    estimators : EstimatorConfig, optional
        With ``digital.estimation = "estimators"``: their settings (defaults).

    Returns
    -------
    dict of str to SampledLoopMargins
    """
    from qarm_ctrl.controller.loops import ANALYSIS_POINTS

    points = list(ANALYSIS_POINTS) if points is None else list(points)
    for p in points:
        if p not in ANALYSIS_POINTS:
            raise ValueError(f"point = {p!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    _check_periodic(digital)
    prep = _Prepared(ctrl, digital, q1, sensors=sensors, estimators=estimators)
    return {p: _periodic(p, prep, max_delay_ticks=max_delay_ticks) for p in points}


def _periodic(point: str, prep: _Prepared, *, poles=None,
              max_delay_ticks: int | None = None) -> SampledLoopMargins:
    """:func:`multirate_margins` of one point of a prepared loop."""
    from qarm_ctrl.controller.loops import _radius

    digital = prep.digital
    if max_delay_ticks is None:
        max_delay_ticks = delay_search_ticks(
            digital, sensors=prep.sensors if digital.uses_estimators else None)
    poles, period = (prep.poles, prep.period) if poles is None else poles
    stable, n_bad, n_marg, _ = sampled_stability(poles, period)
    rho = float(np.abs(poles).max()) if poles.size else 0.0
    ticks = prep.ticks(point)
    dt = prep.sw.dt
    loop = _LiftedLoop(ticks, dt)
    part = loop.ticks
    rho_point = _radius(ticks, 1.0)
    if (rho_point < 1.0) != (rho < 1.0) and abs(rho - 1.0) > 1e-9:
        raise RuntimeError(f"{point}: the lifted closed loop (spectral radius {rho:.9g}) and "
                           f"the loop reclosed at the point ({rho_point:.9g}) disagree")
    if stable:
        gains_db = _periodic_gains(loop)
        delay_ticks = next((n for n in range(1, max_delay_ticks + 1)
                            if _radius(part, 1.0, n) >= 1.0), None)
    else:
        gains_db = _unstable_gains(loop)
        delay_ticks = 0
    gains, freqs = [], []
    for g_db in gains_db:
        if math.isfinite(g_db):
            k = 10.0 ** (g_db / 20.0)
            gains.append(k)
            # just past it: the crossing mode is then the largest (stable) or the one
            # nearest the circle
            beyond = 10.0 ** (math.copysign(1e-6, g_db) / 20.0)
            freqs.append(_mode_frequency(part, k * beyond, dt) if stable else
                         abs(_signed_mode_frequency(_closed_ticks(part, k), dt)))
    if delay_ticks is None:
        dm, dm_w = [max_delay_ticks * dt], [math.nan]
    elif delay_ticks == 0:
        dm, dm_w = [0.0], [math.nan]
    else:
        dm = [(delay_ticks - 1) * dt]
        dm_w = [_mode_frequency(part, 1.0, dt, delay_ticks)]
    cx = _complex_gain_margins(ticks, dt, stable, loop=loop)
    ms, w_ms = cx.pop("max_sensitivity"), cx.pop("ms_frequency")
    definition = (
        "every margin against a constant complex gain f at the held command, applied at "
        f"every base tick ({dt:g} s) of the loop periodic over {period:g} s: stable: "
        "spectral radius of the closed loop lifted over the period below 1; gain margins: "
        "the real f nearest 1 where it reaches 1 (periodic_margins); phase margins: each "
        "phi where f = exp(-j phi) puts a Floquet multiplier on the unit circle; disk "
        "margin: the smallest |delta| of such an f in the disk family (characteristic "
        "loci of the loop lifted over the period); Ms: 1/min|1 - lambda| over the loci; "
        "delay margin: the largest whole number of base ticks of delay that keeps the "
        "loop stable (in ticks)")
    return SampledLoopMargins(
        gain_margin=_frozen(gains), gm_frequency=_frozen(freqs), delay_margin=_frozen(dm),
        dm_frequency=_frozen(dm_w), stable=stable, unstable_closed_loop_poles=n_bad,
        marginal_closed_loop_poles=n_marg, delay=0.0, dt=dt,
        stability_method="lifted eigenvalues", high_frequency_gain=math.nan,
        evaluation="periodic loop: monodromy and characteristic loci", **cx,
        point=point, period=period, base_dt=dt, spectral_radius=rho,
        delay_ticks=delay_ticks, max_delay_ticks=max_delay_ticks, max_sensitivity=ms,
        ms_frequency=w_ms, exact=_EXACT, definition=definition)


def _frozen(values) -> np.ndarray:
    a = np.array(values, dtype=float).reshape(-1)
    a.setflags(write=False)
    return a
