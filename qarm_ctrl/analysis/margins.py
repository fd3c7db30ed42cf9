r"""Classical and disk stability margins of a SISO loop, at every crossover.

:func:`allmargin` is the workbench's counterpart of MATLAB's ``allmargin`` for a SISO
loop transfer (python-control ``TransferFunction`` or ``StateSpace``, optionally with an
exact loop delay); it returns a frozen :class:`LoopMargins` with every gain, phase and
delay margin, the nominal stability verdict and the disk margin.

See docs/analysis.md, section '13. `allmargin`: definitions and numerics (`margins.py`)'
(and §12 for the corrections of issue 10, item 7).
"""

from __future__ import annotations

import cmath
import json
import math
from dataclasses import dataclass

import control
import numpy as np
from scipy import linalg, optimize

from qarm_ctrl.analysis._frequency import state_space_response
from qarm_ctrl.requirements import json_safe

__all__ = ["INTEGRATOR_TOLERANCE", "LoopMargins", "allmargin"]

#: Relative tolerance [-] under which poles (zeros) count as exact integrators
#: (differentiators) and closed-loop poles as on the imaginary axis; relative to the
#: loop scale (the largest open- or closed-loop pole modulus).  See docs/analysis.md §13.2.
INTEGRATOR_TOLERANCE = 1e-8

_POINTS_PER_DECADE = 60
_DECADES_BEYOND = 3.0
_SPURIOUS_ZERO_FACTOR = 1e8  # zeros this far beyond the loop scale are "at infinity"
_LIGHT_DAMPING = 0.3
_DELAY_GM_CUTOFF = 100.0  # phase crossovers of a delayed loop reported while GM <= 100
_DELAY_STEP = 0.2  # [rad] phase turned by the delay between linear grid points
_MAX_LINEAR_POINTS = 20000
_MAX_REFINE_ROUNDS = 60
_MAX_GRID_POINTS = 20_000
_ROOT_RESIDUAL = 1e-8
#: |L(j inf)| >= 1 - this counts as |L(j inf)| >= 1 (a round-off-level feedthrough of 1).
_NEUTRAL_TOLERANCE = 1e-9
_PROBE_TRUST = 1e-10  # estimated relative error of the realisation's value at a probe
_FACTOR_MATCH = 1e-7  # factored form vs realisation at the trusted probes (relative)
_MIN_TRUSTED_PROBES = 3
_PROBES = 17  # candidate probe frequencies for the factored form's check
_CLUSTER_CLEARANCE = 100.0  # discrete probes: |z - 1| over the snapped cluster's radius


# --------------------------------------------------------------------------------------
# Result object
# --------------------------------------------------------------------------------------
def _frozen_array(values) -> np.ndarray:
    a = np.array(values, dtype=float).reshape(-1)
    a.setflags(write=False)
    return a


def _json_number(x):
    """A float for JSON: inf as "inf"/"-inf", nan as None (the package's json_safe)."""
    return json_safe(float(x))


@dataclass(frozen=True)
class LoopMargins:
    r"""Every classical margin of a SISO loop, its stability and its disk margin.

    Arrays are read-only, ordered by frequency; an empty array means no crossover of
    that kind.  All frequencies in rad/s.

    Attributes
    ----------
    gain_margin : ndarray, shape (n_pc,)
        Gain margin [-] (absolute ratio, ``1/|L|``) at each phase crossover.
    gm_frequency : ndarray, shape (n_pc,)
        Phase-crossover frequencies [rad/s]; may hold ``0``, ``pi/dt`` or ``inf`` for
        the ends of the Nyquist curve (see docs/analysis.md §13.1).
    phase_margin : ndarray, shape (n_gc,)
        Phase margin [deg] in (-180, 180] at each gain crossover.
    pm_frequency : ndarray, shape (n_gc,)
        Gain-crossover frequencies [rad/s].
    delay_margin : ndarray, shape (n_gc,)
        Delay margin [s], ``mod(PM, 360) * pi / 180 / omega`` at each gain crossover.
    dm_frequency : ndarray, shape (n_gc,)
        Frequencies of the delay margins [rad/s] (the gain crossovers).
    stable : bool
        The nominal closed loop ``L/(1+L)``, including ``delay``, is asymptotically
        stable.
    unstable_closed_loop_poles : int
        Closed-loop poles in the open right half-plane (outside the unit circle).
    marginal_closed_loop_poles : int
        Closed-loop poles on the imaginary axis (unit circle) within tolerance.
    disk_margin : float
        Disk size ``alpha`` [-] for the given ``skew`` (0 if the loop is unstable).
    disk_gain_margin : tuple of float
        ``(g_min, g_max)`` [-]: every gain in this interval keeps the loop stable.
    disk_phase_margin : float
        Disk-based phase margin [deg]: every phase change within ``±`` it does too.
    disk_frequency : float
        Frequency [rad/s] of the peak of ``|S + (skew - 1)/2|`` (nan if unstable).
    skew : float
        Disk skew ``sigma`` [-] used.
    delay : float
        Loop delay [s] included in every result.
    dt : float
        Sample time [s]; 0 for a continuous-time loop.
    integrators : int
        Net integrators (poles minus zeros treated as exactly at the origin).
    stability_method : str
        ``"eigenvalues"`` (delay-free) or ``"nyquist"`` (with a delay).
    omega_range : tuple of float
        ``(omega_min, omega_max)`` [rad/s] searched for crossovers.
    high_frequency_gain : float
        :math:`|L(j\infty)|` [-], the feedthrough's modulus (0 for a strictly proper
        loop); nan for a discrete-time loop.
    delay_tolerant : bool
        False when no loop delay :math:`T > 0` keeps the closed loop exponentially
        stable whatever its margins: a continuous-time loop with
        :math:`|L(j\infty)| \ge 1` (within 1e-9).  Then every :attr:`delay_margin`
        and :attr:`binding_delay_margin` is 0, at frequency ``inf``, and
        :attr:`delay_margin_note` says why (docs/analysis.md §13.1, "Delay margin").
    delay_margin_note : str
        Why the delay margins are not the :math:`\operatorname{mod}(PM, 360^\circ)/\omega`
        formula's values; empty when they are.
    evaluation : str
        How :math:`L(j\omega)` was evaluated: ``"factored"`` (the validated
        pole/zero form), ``"state space"`` or ``"polynomial"`` (the realisation itself,
        the fallback; always for a discrete-time loop or a static gain).
    """

    gain_margin: np.ndarray
    gm_frequency: np.ndarray
    phase_margin: np.ndarray
    pm_frequency: np.ndarray
    delay_margin: np.ndarray
    dm_frequency: np.ndarray
    stable: bool
    unstable_closed_loop_poles: int
    marginal_closed_loop_poles: int
    disk_margin: float
    disk_gain_margin: tuple[float, float]
    disk_phase_margin: float
    disk_frequency: float
    skew: float
    delay: float
    dt: float
    integrators: int
    stability_method: str
    omega_range: tuple[float, float]
    high_frequency_gain: float = 0.0
    delay_tolerant: bool = True
    delay_margin_note: str = ""
    evaluation: str = ""

    # -- binding values ---------------------------------------------------------------
    def _binding_gm_index(self) -> int | None:
        if self.gain_margin.size == 0:
            return None
        with np.errstate(divide="ignore"):
            return int(np.argmin(np.abs(np.log(self.gain_margin))))

    @property
    def binding_gain_margin(self) -> float:
        """Gain margin [-] closest to 1 (0 dB), MATLAB ``margin``'s choice; inf if none."""
        i = self._binding_gm_index()
        return math.inf if i is None else float(self.gain_margin[i])

    @property
    def binding_gain_margin_db(self) -> float:
        """:attr:`binding_gain_margin` in dB (``20 log10``); negative for a reduction."""
        g = self.binding_gain_margin
        return math.inf if math.isinf(g) else (-math.inf if g == 0 else 20 * math.log10(g))

    @property
    def binding_gm_frequency(self) -> float:
        """Frequency [rad/s] of :attr:`binding_gain_margin`; nan if none."""
        i = self._binding_gm_index()
        return math.nan if i is None else float(self.gm_frequency[i])

    @property
    def binding_phase_margin(self) -> float:
        """Phase margin [deg] closest to 0; inf if there is no gain crossover."""
        if self.phase_margin.size == 0:
            return math.inf
        return float(self.phase_margin[np.argmin(np.abs(self.phase_margin))])

    @property
    def binding_pm_frequency(self) -> float:
        """Frequency [rad/s] of :attr:`binding_phase_margin`; nan if none."""
        if self.phase_margin.size == 0:
            return math.nan
        return float(self.pm_frequency[np.argmin(np.abs(self.phase_margin))])

    @property
    def binding_delay_margin(self) -> float:
        r"""Smallest delay margin [s] over all gain crossovers; inf if none.

        0 when the loop is not :attr:`delay_tolerant` (:math:`|L(j\infty)| \ge 1`),
        with or without a gain crossover.
        """
        if not self.delay_tolerant:
            return 0.0
        return math.inf if self.delay_margin.size == 0 else float(self.delay_margin.min())

    @property
    def binding_dm_frequency(self) -> float:
        """Frequency [rad/s] of :attr:`binding_delay_margin`; nan if none.

        ``inf`` when the loop is not :attr:`delay_tolerant`: the roots a delay brings
        into the right half-plane come from infinite frequency.
        """
        if not self.delay_tolerant:
            return math.inf
        if self.delay_margin.size == 0:
            return math.nan
        return float(self.dm_frequency[np.argmin(self.delay_margin)])

    # -- presentation -----------------------------------------------------------------
    def table(self) -> str:
        """A plain-text table of every crossover, the stability verdict and the disk margin."""
        domain = "continuous-time" if self.dt == 0 else f"discrete-time (dt = {self.dt:g} s)"
        verdict = "STABLE" if self.stable else "NOT STABLE"
        lines = [
            f"Loop margins: {domain} loop, delay {self.delay:g} s, "
            f"{self.integrators} integrator(s)",
            f"Closed loop {verdict}: {self.unstable_closed_loop_poles} unstable, "
            f"{self.marginal_closed_loop_poles} marginal pole(s) ({self.stability_method})",
        ]
        if not self.stable:
            lines.append("  (margins below are distances to the boundary, not guarantees)")
        rows = [
            (w, "phase crossover", f"GM {g:.6g} ({_db(g):+.4g} dB)")
            for g, w in zip(self.gain_margin, self.gm_frequency, strict=True)
        ]
        rows += [
            (w, "gain crossover", f"PM {p:+.6g} deg   DM {d:.6g} s")
            for p, d, w in zip(self.phase_margin, self.delay_margin, self.pm_frequency, strict=True)
        ]
        rows.sort(key=lambda r: r[0])
        lines.append(f"  {'crossover':<16} {'frequency [rad/s]':>18}   margin")
        if not rows:
            lines.append("  (no crossover)")
        lines += [f"  {kind:<16} {w:>18.8g}   {text}" for w, kind, text in rows]
        lo, hi = self.disk_gain_margin
        lines.append(
            f"Disk margin (skew {self.skew:g}): alpha {self.disk_margin:.6g} at "
            f"{self.disk_frequency:.6g} rad/s; gain [{lo:.6g}, {hi:.6g}] "
            f"({_db(lo):+.4g}/{_db(hi):+.4g} dB); phase +/-{self.disk_phase_margin:.6g} deg"
        )
        lines.append(
            f"Binding: GM {self.binding_gain_margin_db:+.6g} dB at "
            f"{self.binding_gm_frequency:.6g} rad/s; PM {self.binding_phase_margin:.6g} deg "
            f"at {self.binding_pm_frequency:.6g} rad/s; DM {self.binding_delay_margin:.6g} s "
            f"at {self.binding_dm_frequency:.6g} rad/s"
        )
        if self.delay_margin_note:
            lines.append(f"Delay margin 0 s: {self.delay_margin_note}")
        if self.evaluation:
            lines.append(f"Evaluation of L(jw): {self.evaluation}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """A JSON-able dict of every field and binding value.

        Arrays become lists; ``inf`` becomes the string ``"inf"`` (``"-inf"``) and
        ``nan`` (an undefined frequency) becomes ``None``, so ``json.dumps`` works with
        ``allow_nan=False`` and the two cases stay distinct.
        """
        out: dict = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if isinstance(v, np.ndarray):
                out[name] = [_json_number(x) for x in v]
            elif isinstance(v, tuple):
                out[name] = [_json_number(x) for x in v]
            elif isinstance(v, bool | str):
                out[name] = v
            elif isinstance(v, int):
                out[name] = int(v)
            else:
                out[name] = _json_number(v)
        for name in (
            "binding_gain_margin",
            "binding_gain_margin_db",
            "binding_gm_frequency",
            "binding_phase_margin",
            "binding_pm_frequency",
            "binding_delay_margin",
            "binding_dm_frequency",
        ):
            out[name] = _json_number(getattr(self, name))
        json.dumps(out, allow_nan=False)  # guard: always serialisable
        return out


def _db(g: float) -> float:
    if g <= 0:
        return -math.inf
    return 20 * math.log10(g) if math.isfinite(g) else math.inf


# --------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------
def _finite(value, what: str, *, nonnegative: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} = {value!r}: must be a real number") from None
    if not math.isfinite(v) or (nonnegative and v < 0):
        rule = "a finite real number >= 0" if nonnegative else "a finite real number"
        raise ValueError(f"{what} = {value!r}: must be {rule}")
    return v


def _origin_cluster(values: np.ndarray, scale: float) -> np.ndarray:
    """Mask of the values that form an exact k-fold root at 0 within tolerance.

    The ``k`` values of smallest modulus qualify when the monic polynomial they form,
    in ``s/scale``, has every coefficient below ``INTEGRATOR_TOLERANCE``; the largest
    qualifying ``k`` is returned (see docs/analysis.md §13.2).
    """
    mask = np.zeros(values.size, dtype=bool)
    if values.size == 0:
        return mask
    if not scale > 0:
        mask[values == 0] = True
        return mask
    order = np.argsort(np.abs(values))
    best = 0
    # The monic polynomial of the k smallest, built up one factor at a time (the
    # convolutions of np.poly, without rebuilding it for every k; plain Python complex
    # arithmetic, as the arrays are short).
    c = [1.0 + 0.0j]
    for k, v in enumerate((np.asarray(values, dtype=complex)[order] / scale).tolist(), 1):
        c = [c[0]] + [c[i] - v * c[i - 1] for i in range(1, len(c))] + [-v * c[-1]]
        if all(abs(x) <= INTEGRATOR_TOLERANCE for x in c[1:]):
            best = k
    mask[order[:best]] = True
    return mask


# --------------------------------------------------------------------------------------
# The loop as the algorithms see it
# --------------------------------------------------------------------------------------
class _Loop:
    """Exact evaluation, poles, integrators and characteristic frequencies of ``L``."""

    def __init__(self, L, delay: float):
        if not isinstance(L, control.TransferFunction | control.StateSpace):
            raise TypeError(
                f"L must be a control.TransferFunction or control.StateSpace (a linear, "
                f"time-invariant SISO loop transfer); got {type(L).__name__}. Linearise "
                f"nonlinear systems first; frequency-response data (FRD) is not supported."
            )
        if L.ninputs != 1 or L.noutputs != 1:
            raise ValueError(
                f"L must be SISO (1 input, 1 output); got {L.ninputs} input(s) and "
                f"{L.noutputs} output(s). For a MIMO loop, analyse one loop at a time with "
                f"the others closed."
            )
        self.delay = _finite(delay, "delay [s]", nonnegative=True)
        # Where |L| is below this, the phase need not be resolved: with a delay, phase
        # crossovers there have GM > 2 * _DELAY_GM_CUTOFF and are not reported.
        self.phase_floor = 0.5 / _DELAY_GM_CUTOFF if self.delay > 0 else 0.0
        dt = L.dt
        if dt is True:
            raise ValueError(
                "L is discrete-time with an unspecified sample time (dt=True): give dt in "
                "seconds, e.g. control.tf(num, den, 0.01)."
            )
        self.dt = 0.0 if dt is None or dt is False or dt == 0 else float(dt)
        if self.dt > 0 and self.delay > 0:
            raise ValueError(
                f"delay = {delay!r} s with a discrete-time L: the delay argument is for "
                f"continuous-time loops only; include it in L as z**-d instead."
            )

        if isinstance(L, control.TransferFunction):
            num = np.trim_zeros(np.atleast_1d(np.asarray(L.num[0][0], dtype=float)), "f")
            den = np.trim_zeros(np.atleast_1d(np.asarray(L.den[0][0], dtype=float)), "f")
            if num.size == 0:
                num = np.zeros(1)
            if num.size > den.size:
                raise ValueError(
                    f"L is improper (numerator degree {num.size - 1} > denominator degree "
                    f"{den.size - 1}): a loop transfer must be proper."
                )
            self.kind = "tf"
            self.num, self.den = num / den[0], den / den[0]
            self.d_inf = self.num[0] if num.size == den.size else 0.0
            poles = np.roots(self.den)
            zeros = np.roots(self.num) if np.any(self.num) else np.zeros(0)
            # The controllable canonical realisation keeps every root of the
            # denominator, cancelled or not (python-control's ss() may minimise).
            self._realisation = _controllable_canonical(self.num, self.den)
        else:
            self.kind = "ss"
            self.A = np.asarray(L.A, dtype=float)
            self.B = np.asarray(L.B, dtype=float).reshape(-1, 1)
            self.C = np.asarray(L.C, dtype=float).reshape(1, -1)
            self.d_inf = float(np.asarray(L.D, dtype=float).reshape(()))
            n = self.A.shape[0]
            poles = linalg.eigvals(self.A) if n else np.zeros(0, complex)
            zeros = self._ss_zeros() if n else np.zeros(0, complex)
            self._realisation = (self.A, self.B, self.C)
        if 1.0 + self.d_inf == 0.0:
            raise ValueError(
                "L(inf) = -1 (D = -1): the unity feedback loop is ill-posed (1 + D = 0)."
            )
        if self.delay > 0 and abs(self.d_inf) >= 1 - _NEUTRAL_TOLERANCE:
            raise ValueError(
                f"|L(inf)| = {abs(self.d_inf):g} >= 1 with delay = {self.delay:g} s: the "
                f"closed loop is a neutral delay system with infinitely many crossovers "
                f"at |L| >= 1 and no exponential stability for any delay > 0 (allmargin "
                f"of the delay-free loop reports a delay margin of 0); only loops with "
                f"|L(inf)| < 1 are supported with a delay."
            )
        self.poles = np.asarray(poles, dtype=complex)
        A, B, C = self._realisation
        n = A.shape[0]
        self.closed_loop_poles = (
            linalg.eigvals(A - B @ C / (1.0 + self.d_inf)) if n else np.zeros(0, complex)
        )
        self._characterise(np.asarray(zeros, dtype=complex))

    # -- construction helpers ---------------------------------------------------------
    def _ss_zeros(self) -> np.ndarray:
        n = self.A.shape[0]
        M = np.empty((n + 1, n + 1))  # [[A, B], [C, D]] (np.block costs ~1 ms here)
        M[:n, :n], M[:n, n:], M[n:, :n], M[n, n] = self.A, self.B, self.C, self.d_inf
        N = np.zeros((n + 1, n + 1))
        N[:n, :n] = np.eye(n)
        with np.errstate(divide="ignore", invalid="ignore"):
            ev = linalg.eigvals(M, N)
        return ev[np.isfinite(ev)]

    def to_s(self, values: np.ndarray) -> np.ndarray:
        """Native poles/zeros to the s-plane (identity, or ln(z)/dt); z = 0 gives -inf."""
        if self.dt == 0:
            return values
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log(values.astype(complex)) / self.dt

    def _characterise(self, zeros: np.ndarray) -> None:
        ps = self.to_s(self.poles)
        zs = self.to_s(zeros)
        cl = self.to_s(self.closed_loop_poles)
        keep_p = np.isfinite(ps)  # z = 0 poles (pure delays) have no frequency
        # The loop's scale: the largest open- or closed-loop pole modulus.  The closed
        # loop carries the gain (a double integrator's poles are all ~0), and round-off
        # zeros from tiny leading coefficients (python-control #784) never enter it.
        scale = float(
            max(
                np.max(np.abs(ps[keep_p]), initial=0.0),
                np.max(np.abs(cl[np.isfinite(cl)]), initial=0.0),
            )
        )
        if scale == 0:
            scale = 1.0 / self.dt if self.dt else 1.0
        self.scale = scale
        keep_z = np.isfinite(zs) & (np.abs(zs) <= _SPURIOUS_ZERO_FACTOR * scale)
        delay_zeros = zeros[np.isneginf(zs.real)]   # discrete time: zeros at z = 0
        zeros, zs = zeros[keep_z], zs[keep_z]
        self.zeros = zeros
        mags = np.concatenate([np.abs(ps[keep_p]), np.abs(zs)])
        hi_ref = float(max(mags.max(initial=0.0), scale))
        self.rel_degree = self.poles.size - zeros.size
        self._corr_p = np.zeros(0, complex)
        self._corr_z = np.zeros(0, complex)

        # High-frequency unity-gain frequency |K|^(1/r) (continuous time).
        self.w_unity_hf = math.nan
        if self.dt == 0 and self.rel_degree != 0:
            wb = 10.0 * hi_ref
            lb = abs(self.raw(np.array([wb]))[0])
            if lb > 0 and math.isfinite(lb):
                self.w_unity_hf = math.exp(math.log(lb) / self.rel_degree + math.log(wb))

        # Integrators (and differentiators) snapped to the origin.
        snap_p = np.zeros(ps.size, dtype=bool)
        snap_p[keep_p] = _origin_cluster(ps[keep_p], self.scale)
        snap_z = _origin_cluster(zs, self.scale)
        self._corr_p, self._corr_z = self.poles[snap_p], zeros[snap_z]
        self.n_int_poles, self.n_int_zeros = int(snap_p.sum()), int(snap_z.sum())
        self.integrators = self.n_int_poles - self.n_int_zeros
        self.hidden_origin_pairs = min(self.n_int_poles, self.n_int_zeros)

        # Open-loop poles for the Nyquist count: RHP, and on the axis (indented).
        tol = INTEGRATOR_TOLERANCE * self.scale
        free = keep_p & ~snap_p
        self.rhp_poles = int(np.sum(ps[free].real > tol))
        on_axis = free & (np.abs(ps.real) <= tol) & (ps.imag > 0)
        zs_free = zs[~snap_z]
        self.axis_poles = []
        for w0 in np.sort(ps[on_axis].imag):
            if self.axis_poles and abs(w0 - self.axis_poles[-1][0]) <= 1e-6 * w0:
                self.axis_poles[-1][1] += 1
                continue
            self.axis_poles.append([float(w0), 1])
        for entry in self.axis_poles:
            near = np.abs(zs_free - 1j * entry[0]) <= 1e-6 * entry[0]
            entry[1] -= int(near.sum())
        self.axis_poles = [(w0, m) for w0, m in self.axis_poles if m > 0]

        # Characteristic frequencies of the dynamics that are not integrators.
        dyn = np.concatenate([ps[free], zs[~snap_z]])
        dyn = dyn[np.isfinite(dyn) & (np.abs(dyn) > 0)]
        self.dynamics = dyn

        # The factored form k s^-integrators prod(s - z) / prod(s - p), checked against
        # the realisation where that is well conditioned (docs/analysis.md §13.2, "Evaluation").
        if self.dt:   # the poles and zeros at z = 0 are factors too
            self._setup_factored(self.poles[~snap_p],
                                 np.concatenate([zeros[~snap_z], delay_zeros]))
        else:
            self._setup_factored(self.poles[free], zeros[~snap_z])
        freqs = list(np.abs(dyn))
        self.w_unity_lf = math.nan
        if self.integrators != 0:
            wa = (min(freqs) if freqs else self.scale) / 10.0
            la = abs(self.response(np.array([wa]), with_delay=False)[0])
            if la > 0 and math.isfinite(la):
                self.w_unity_lf = math.exp(math.log(la) / self.integrators + math.log(wa))
                freqs.append(self.w_unity_lf)
        if math.isfinite(self.w_unity_hf):
            freqs.append(self.w_unity_hf)
        self.rational_freqs = [f for f in freqs if math.isfinite(f) and f > 0] or [self.scale]
        if self.delay > 0:
            freqs.append(1.0 / self.delay)
        self.char_freqs = [f for f in freqs if math.isfinite(f) and f > 0] or [self.scale]
        self.delay_top = self._delay_grid_top() if self.delay > 0 else math.inf

    def _setup_factored(self, p_free: np.ndarray, z_free: np.ndarray) -> None:
        """Build and validate the factored form; fall back to the realisation if it fails.

        Sets ``evaluation`` (``"factored"``, or ``"state space"``/``"polynomial"`` for
        the fallback), ``evaluation_error`` (largest relative mismatch at the trusted
        probes; nan when not checked) and the private ``_fact_*`` arrays.
        """
        self._fact_gain = None
        self.evaluation = "state space" if self.kind == "ss" else "polynomial"
        self.evaluation_error = math.nan
        if p_free.size + z_free.size == 0 and self.integrators == 0:
            return  # a static gain: the realisation is exact
        # Pair each zero with the pole nearest in modulus so that the running product
        # stays near 1 at both ends of the frequency axis (no overflow at 1e9 rad/s
        # with forty poles, nor at 1e-9 rad/s with seven integrators).
        # (discrete time: by the modulus of the continuous equivalent, ln(z)/dt)
        def order(r):
            if not self.dt:
                return np.argsort(np.abs(r), kind="stable")
            with np.errstate(divide="ignore"):
                return np.argsort(np.abs(np.log(r.astype(complex))), kind="stable")

        p = p_free[order(p_free)]
        z = z_free[order(z_free)]
        m = min(p.size, z.size)
        self._fact_pair_list = [(complex(a), complex(b)) for a, b in zip(z[:m], p[:m], strict=True)]
        self._fact_rest_p_list = [complex(x) for x in p[m:]]
        self._fact_rest_z_list = [complex(x) for x in z[m:]]
        # Probes: log-spaced over the loop's dynamics, a decade below and two above,
        # not within 2 % of a pole or zero (where both evaluations lose digits).
        roots = np.concatenate([p_free, z_free])
        if self.dt:
            # discrete time: probes up to the Nyquist frequency, not within 2 % (of
            # omega T) of a pole or zero on the z-plane
            sr = self.to_s(roots)
            mags = np.abs(sr[np.isfinite(sr) & (np.abs(sr) > 0)])
            top = math.pi / self.dt
            f_lo = min(float(mags.min()) if mags.size else self.scale, top / 10.0)
            w = np.logspace(math.log10(f_lo) - 1.0, math.log10(top), _PROBES)
            w[-1] = top * (1.0 - 1e-9)
            if roots.size:
                dist = np.min(np.abs(self._s(w)[:, None] - roots[None, :]), axis=1)
                w = w[dist >= 0.02 * w * self.dt]
            # nor next to the snapped integrators at z = 1: a k-fold defective
            # eigenvalue's computed copies spread over a radius r, and the solve there
            # is wrong by ~(r / |z - 1|)^k although primal and dual agree (60-digit
            # check, docs/analysis.md §13.2): the probes keep |z - 1| >= max(100 r, 1e-4)
            if self._corr_p.size:
                r = float(np.max(np.abs(self._corr_p - 1.0)))
                w = w[np.abs(self._s(w) - 1.0) >= max(_CLUSTER_CLEARANCE * r, 1e-4)]
        else:
            mags = np.abs(roots[np.abs(roots) > 0])
            f_lo = float(mags.min()) if mags.size else self.scale
            f_hi = float(max(mags.max(initial=0.0), self.scale))
            if math.isfinite(self.w_unity_hf):
                f_hi = max(f_hi, self.w_unity_hf)
            w = np.logspace(math.log10(f_lo) - 1.0, math.log10(f_hi) + 2.0, _PROBES)
            if roots.size:
                near = np.min(np.abs(1j * w[:, None] - roots[None, :]), axis=1) < 0.02 * w
                w = w[~near]
        ref, err = self._native_with_error(w)
        shape = self._factored_shape(self._s(w))
        ok = np.isfinite(ref) & np.isfinite(shape) & (np.abs(ref) > 0) & (np.abs(shape) > 0)
        ok &= err <= _PROBE_TRUST
        if int(ok.sum()) < _MIN_TRUSTED_PROBES:
            return
        ratio = ref[ok] / shape[ok]
        gain = float(np.median(ratio.real))
        mismatch = np.abs(gain * shape[ok] - ref[ok]) / np.abs(ref[ok])
        worst = float(mismatch.max())
        self.evaluation_error = worst
        if gain == 0 or not worst <= _FACTOR_MATCH:
            return
        self._fact_gain = gain
        self.evaluation = "factored"

    # -- evaluation -------------------------------------------------------------------
    def _s(self, w: np.ndarray) -> np.ndarray:
        return 1j * w if self.dt == 0 else np.exp(1j * w * self.dt)

    def _factored_shape(self, s: np.ndarray) -> np.ndarray:
        """prod(s - z)/prod(s - p) over the free roots, times s^-integrators (no gain).

        One factor at a time, in the same order as :meth:`scalar`'s loop, so that the
        grid and the refinement see the same function.
        """
        s = np.asarray(s, dtype=complex).reshape(-1)
        out = np.ones(s.shape, dtype=complex)
        # an integrator: 1/s, or 1/(z - 1) in discrete time
        si = s - 1.0 if self.dt else s
        with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
            for z, p in self._fact_pair_list:
                out = out * ((s - z) / (s - p))
            for p in self._fact_rest_p_list:
                out = out / (s - p)
            for z in self._fact_rest_z_list:
                out = out * (s - z)
            for _ in range(max(self.integrators, 0)):
                out = out / si
            for _ in range(max(-self.integrators, 0)):
                out = out * si
        return out

    def _factored_scalar(self, w: float) -> complex:
        s = cmath.exp(complex(0.0, w * self.dt)) if self.dt else complex(0.0, w)
        si = s - 1.0 if self.dt else s
        out = complex(self._fact_gain)
        for z, p in self._fact_pair_list:
            out = out * ((s - z) / (s - p))
        for p in self._fact_rest_p_list:
            out = out / (s - p)
        for z in self._fact_rest_z_list:
            out = out * (s - z)
        for _ in range(max(self.integrators, 0)):
            out = out / si
        for _ in range(max(-self.integrators, 0)):
            out = out * si
        return out

    def _native(self, w: np.ndarray) -> np.ndarray:
        """The realisation's value (:meth:`raw`) with the snapped roots moved to 0."""
        return self._corrected(w, self.raw(w))

    def _corrected(self, w: np.ndarray, out: np.ndarray) -> np.ndarray:
        if self._corr_p.size or self._corr_z.size:
            s = self._s(w)
            origin = 0.0 if self.dt == 0 else 1.0
            with np.errstate(divide="ignore", invalid="ignore"):
                for p in self._corr_p:
                    out = out * ((s - p) / (s - origin))
                for z in self._corr_z:
                    out = out * ((s - origin) / (s - z))
        return out

    def _native_with_error(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r""":meth:`_native` and an estimate of its relative rounding error at ``w``.

        State space: the disagreement of the primal solve :math:`C(sI - A)^{-1}B` with
        the dual :math:`B^T(sI - A^T)^{-1}C^T` (two backward-stable solves whose
        errors are independent).  Polynomial: Horner's running error bound
        :math:`2n\epsilon\sum|a_i||s|^i/|p(s)|` for numerator and denominator.
        """
        w = np.asarray(w, dtype=float)
        primal = self.raw(w)
        ref = self._corrected(w, primal)
        s = self._s(w)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if self.kind == "tf":
                eps = np.finfo(float).eps
                err = np.zeros(w.shape)
                for c in (self.num, self.den):
                    bound = np.polyval(np.abs(c), np.abs(s))
                    err = err + 2 * c.size * eps * bound / np.abs(np.polyval(c, s))
            else:
                n = self.A.shape[0]
                M = s[:, None, None] * np.eye(n) - self.A.T
                try:
                    x = np.linalg.solve(M, np.broadcast_to(self.C.T, (s.size, n, 1)))
                    dual = (self.B.T @ x)[:, 0, 0] + self.d_inf
                except np.linalg.LinAlgError:
                    dual = np.full(s.shape, np.nan + 0j)
                err = np.abs(primal - dual) / np.abs(primal)
        return ref, np.where(np.isfinite(err), err, np.inf)

    def raw(self, w: np.ndarray) -> np.ndarray:
        """L at the frequencies ``w`` [rad/s], as the object defines it, vectorised."""
        s = self._s(np.asarray(w, dtype=float))
        if self.kind == "tf":
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                return np.polyval(self.num, s) / np.polyval(self.den, s)
        return state_space_response(self.A, self.B, self.C, np.array([[self.d_inf]]),
                                    s=s)[:, 0, 0]

    def at(self, s, *, second: bool = False) -> np.ndarray:
        r"""L at complex ``s`` (continuous time), integrators snapped, no delay.

        ``second=True`` evaluates it a second, independent way: the dual solve
        :math:`B^T (sI - A)^{-T} C^T` for a state space, the factored form
        :math:`k\prod(s - z)/\prod(s - p)` for a transfer function.
        """
        s = np.asarray(s, dtype=complex).reshape(-1)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if self.kind == "tf" and not second:
                out = np.polyval(self.num, s) / np.polyval(self.den, s)
            elif self.kind == "tf":
                z = np.roots(self.num) if self.num.size > 1 else np.zeros(0)
                p = np.where(np.isin(self.poles, self._corr_p), 0.0, self.poles)
                z = np.where(np.isin(z, self._corr_z), 0.0, z)
                # the snapped integrators are exact factors already
                return self.num[0] * np.prod(s[:, None] - z, axis=1) \
                    / np.prod(s[:, None] - p, axis=1)
            else:
                A, B, C = (self.A.T, self.C.T, self.B.T) if second else \
                    (self.A, self.B, self.C)
                out = state_space_response(A, B, C, np.array([[self.d_inf]]), s=s)[:, 0, 0]
            for p in self._corr_p:
                out = out * ((s - p) / s)
            for z in self._corr_z:
                out = out * (s / (s - z))
        return out

    def response(self, w: np.ndarray, *, with_delay: bool = True) -> np.ndarray:
        """L with integrators snapped to the origin, times the loop delay, at ``w``.

        From the factored form when it was validated (:attr:`evaluation` is
        ``"factored"``), else from the realisation with the snapped roots corrected.
        """
        w = np.asarray(w, dtype=float)
        if getattr(self, "_fact_gain", None) is not None:
            out = self._fact_gain * self._factored_shape(self._s(w)).reshape(w.shape)
        else:
            out = self._native(w)
        if with_delay and self.delay > 0:
            out = out * np.exp(-1j * w * self.delay)
        return out

    def scalar(self, w: float) -> complex:
        """:meth:`response` at one frequency (a scalar loop for the factored form)."""
        if getattr(self, "_fact_gain", None) is not None:
            try:
                out = self._factored_scalar(float(w))
                if self.delay > 0:
                    out = out * cmath.exp(complex(0.0, -float(w) * self.delay))
                return out
            except (ZeroDivisionError, OverflowError):
                pass  # exactly on a pole, or out of range: numpy's inf/nan semantics
        return complex(self.response(np.array([w]))[0])

    def dc_value(self) -> complex:
        """L(0) (finite only without net integrators), from the snapped response."""
        w0 = 1e-9 * min(self.char_freqs)
        return complex(self.response(np.array([w0]), with_delay=False)[0])

    # -- grid -------------------------------------------------------------------------
    def top(self) -> float:
        if self.dt > 0:
            return math.pi / self.dt
        return max(self.char_freqs) * 10**_DECADES_BEYOND

    def auto_grid(self) -> np.ndarray:
        hi = self.top()
        lo = min(self.char_freqs) * 10**-_DECADES_BEYOND
        if not lo < hi:
            lo = hi * 1e-6
        n = int(math.ceil(_POINTS_PER_DECADE * math.log10(hi / lo))) + 1
        parts = [np.logspace(math.log10(lo), math.log10(hi), n)]
        for d in self.dynamics:
            wn = abs(d)
            zeta = abs(d.real) / wn
            if d.imag > 0 and zeta < _LIGHT_DAMPING:
                z_eff = max(zeta, 1e-7)
                parts.append(wn * (1.0 + z_eff * np.linspace(-12.0, 12.0, 48)))
        if self.delay > 0:
            top_lin = self.delay_top
            n_lin = int(min(_MAX_LINEAR_POINTS, math.ceil(top_lin * self.delay / _DELAY_STEP)))
            n_lin = max(n_lin, 2)
            parts.append(np.linspace(top_lin / n_lin, top_lin, n_lin))
        w = np.unique(np.concatenate(parts))
        # Repeated poles give band grids that agree to round-off: drop such twins
        # (they made a local maximum's bracket [w[i-1], w[i+1]] one-sided).
        w = w[np.concatenate([[True], np.diff(w) > 1e-12 * w[1:]])]
        return w[(w >= lo) & (w <= hi)]

    def _delay_grid_top(self) -> float:
        """Top of the linear grid: beyond it |L| < 1/_DELAY_GM_CUTOFF for good."""
        wmax = 10.0 * max(self.rational_freqs)
        if self.rel_degree >= 1:
            lb = abs(self.raw(np.array([wmax]))[0])
            if lb > 0 and math.isfinite(lb):
                w_cut = math.exp(
                    (math.log(lb) + math.log(_DELAY_GM_CUTOFF)) / self.rel_degree + math.log(wmax)
                )
                wmax = max(wmax, 2.0 * w_cut)
        else:
            wmax = 100.0 * max(self.char_freqs)
        return min(wmax, self.top())


def _controllable_canonical(num: np.ndarray, den: np.ndarray):
    """(A, B, C) of num/den (den monic, deg num <= deg den) in controllable form."""
    n = den.size - 1
    A = np.zeros((n, n))
    if n:
        A[0, :] = -den[1:]
        A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    if n:
        B[0, 0] = 1.0
    b = np.concatenate([np.zeros(den.size - num.size), num])
    C = (b[1:] - b[0] * den[1:]).reshape(1, n)
    return A, B, C


# --------------------------------------------------------------------------------------
# Algorithms
# --------------------------------------------------------------------------------------
def _sample(loop: _Loop, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate on ``w`` and bisect until phase and magnitude are resolved.

    Rounds of bisection, each evaluating the midpoints of every unresolved interval at
    once; only the halves of the intervals bisected are tested again.
    """
    Lw = loop.response(w)
    ok = np.isfinite(Lw)
    w, Lw = w[ok], Lw[ok]
    if w.size < 2:
        return w, Lw
    floor = loop.phase_floor
    all_w, all_L, total = [w], [Lw], w.size
    wa, wb, a, b = w[:-1], w[1:], Lw[:-1], Lw[1:]
    for _ in range(_MAX_REFINE_ROUNDS):
        # A response that is noisy at round-off level (an ill-conditioned
        # realisation) looks unresolved everywhere; cap the grid rather than
        # doubling it without end.
        if total > _MAX_GRID_POINTS:
            break
        with np.errstate(divide="ignore", invalid="ignore"):
            bad = (
                (
                    (np.abs(np.angle(b / a)) > math.pi / 4)
                    & (np.maximum(np.abs(a), np.abs(b)) >= floor)
                )
                | (np.abs(np.angle((1 + b) / (1 + a))) > math.pi / 4)
                | (np.abs(np.log(np.abs(b) / np.abs(a))) > 0.5)
            )
        bad &= (wb - wa) > 1e-12 * wb
        if not bad.any():
            break
        wa, wb, a, b = wa[bad], wb[bad], a[bad], b[bad]
        wm = np.sqrt(wa * wb)
        Lm = loop.response(wm)
        good = np.isfinite(Lm)
        if not good.any():
            break
        wa, wb, a, b, wm, Lm = wa[good], wb[good], a[good], b[good], wm[good], Lm[good]
        all_w.append(wm)
        all_L.append(Lm)
        total += wm.size
        wa, wb = np.concatenate([wa, wm]), np.concatenate([wm, wb])
        a, b = np.concatenate([a, Lm]), np.concatenate([Lm, b])
    w, Lw = np.concatenate(all_w), np.concatenate(all_L)
    order = np.argsort(w, kind="stable")
    return w[order], Lw[order]


def _refine_root(f_raw, a: float, b: float) -> float:
    def f(x):
        v = f_raw(x)
        if math.isnan(v):  # exactly on a pole on the axis: step off it
            v = f_raw(x * (1 + 4 * np.finfo(float).eps))
        return 0.0 if math.isnan(v) else v  # the caller's residual check rejects it

    fa, fb = f(a), f(b)
    if fa == 0 or fb == 0 or (fa > 0) == (fb > 0):
        # The bracket came from the vectorised grid; at round-off level the scalar
        # evaluation may put an end point on the other side: keep the closer end.
        return a if abs(fa) <= abs(fb) else b
    return optimize.brentq(f, a, b, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=200)


def _exact_roots(w: np.ndarray, values: np.ndarray) -> list[float]:
    """Grid points where ``values`` is exactly 0 between neighbours of opposite sign.

    A response identically on the crossing line (a negative static gain, the real
    response of an undamped loop, an all-pass) has no crossing and gives no root.
    """
    i = np.nonzero(values[1:-1] == 0)[0] + 1
    return list(w[i[values[i - 1] * values[i + 1] < 0]])


def _phase_crossovers(loop: _Loop, w, Lw) -> list[float]:
    theta = np.angle(-Lw)
    mag = np.abs(Lw)
    theta[mag == 0] = np.nan  # the phase of a zero response is undefined
    roots = _exact_roots(w, theta)
    sa, sb = np.sign(theta[:-1]), np.sign(theta[1:])
    big = np.maximum(mag[:-1], mag[1:]) >= loop.phase_floor
    if loop.delay > 0:  # beyond the linear grid the delay's phase is not resolved
        big &= w[1:] <= loop.delay_top
    idx = np.nonzero((sa * sb < 0) & (np.abs(theta[:-1]) + np.abs(theta[1:]) < math.pi) & big)[0]

    def f(x):
        return float(np.angle(-loop.scalar(x)))

    for i in idx:
        r = _refine_root(f, w[i], w[i + 1])
        if abs(f(r)) <= _ROOT_RESIDUAL:  # not a jump across an axis pole or zero
            roots.append(r)
    return roots


def _gain_crossovers(loop: _Loop, w, Lw) -> list[float]:
    with np.errstate(divide="ignore"):
        g = np.log(np.abs(Lw))
    roots = _exact_roots(w, g)
    idx = np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]

    def f(x):
        return float(np.log(abs(loop.scalar(x))))

    for i in idx:
        r = _refine_root(f, w[i], w[i + 1])
        if abs(f(r)) <= _ROOT_RESIDUAL:
            roots.append(r)
    return roots


def _nyquist(loop: _Loop) -> tuple[int, int]:
    """(unstable, marginal) closed-loop pole counts of the delayed loop by the Nyquist
    criterion, on the one indented contour (:mod:`qarm_ctrl.analysis._nyquist`)."""
    from qarm_ctrl.analysis._nyquist import contour  # imports this module

    c = contour(loop)
    marginal = loop.hidden_origin_pairs
    if c.N is None:  # the image passes through -1: a closed-loop pole on the axis
        eps = abs(c.s[0])  # the contour leaves the origin on an arc of this radius
        marginal += 1 if abs(c.closest) <= eps * (1 + 1e-9) else 2  # at 0, or a pair
    unstable = c.P + (c.N or 0)
    if unstable < 0:
        raise RuntimeError(
            f"Nyquist count gave {unstable} unstable closed-loop poles (P = {c.P}, "
            f"N = {c.N}): numerical failure"
        )
    return unstable, marginal


def _eigen_stability(loop: _Loop) -> tuple[int, int]:
    """(unstable, marginal) closed-loop pole counts from the closed-loop realisation."""
    if loop.closed_loop_poles.size == 0:
        return 0, 0
    s = loop.to_s(loop.closed_loop_poles)
    finite = np.isfinite(s)
    s = s[finite]
    scale = max(loop.scale, float(np.max(np.abs(s), initial=0.0)))
    at_origin = _origin_cluster(s, scale)
    rest = s[~at_origin]
    tol = INTEGRATOR_TOLERANCE * scale
    unstable = int(np.sum(rest.real > tol))
    marginal = int(at_origin.sum()) + int(np.sum(np.abs(rest.real) <= tol))
    return unstable, marginal


def _disk(loop: _Loop, w, Lw, skew: float) -> tuple[float, tuple[float, float], float, float]:
    """(alpha, (g_min, g_max), phase margin [deg], peak frequency [rad/s])."""
    a = 0.5 * (1.0 - skew)

    def peak_fn(Lv):
        return np.abs(1.0 / (1.0 + Lv) - a)

    fw = peak_fn(Lw)
    # Ends of the frequency axis.
    k = loop.integrators
    if k > 0:
        f0 = abs(a)
    elif k < 0:
        f0 = abs(1.0 - a)
    else:
        f0 = abs(1.0 / (1.0 + loop.dc_value().real) - a)
    ends = [(f0, 0.0)]
    if loop.dt == 0:
        D = loop.d_inf
        if loop.delay == 0:
            ends.append((abs(1.0 / (1.0 + D) - a), math.inf))
        else:  # 1/(1 + D e^{j theta}) traces a circle: centre 1/(1-D^2), radius |D|/(1-D^2)
            ends.append((abs(1.0 / (1 - D * D) - a) + abs(D) / (1 - D * D), math.inf))
    else:
        # The Nyquist frequency pi/dt, z = -1: the grid need not reach it (a peak there
        # was missed for the lifted multi-rate loops, docs/analysis.md §18).
        wn = math.pi / loop.dt
        ends.append((float(peak_fn(complex(loop.scalar(wn)))), wn))
    best_f, best_w = max(ends, key=lambda e: e[0])
    # Interior peaks: refine the three largest local maxima of the sampled curve.
    if fw.size >= 3:
        interior = np.nonzero((fw[1:-1] >= fw[:-2]) & (fw[1:-1] >= fw[2:]))[0] + 1
        for i in interior[np.argsort(fw[interior])[::-1][:3]]:
            res = optimize.minimize_scalar(
                lambda x: -float(peak_fn(loop.scalar(math.exp(x)))),
                bounds=(math.log(w[i - 1]), math.log(w[i + 1])),
                method="bounded",
                options={"xatol": 1e-12},
            )
            cand = [(-float(res.fun), math.exp(res.x)), (float(fw[i]), float(w[i]))]
            f_i, w_i = max(cand)
            if f_i > best_f:
                best_f, best_w = f_i, w_i
    if fw.size and fw.max() > best_f:  # a grid end point
        i = int(np.argmax(fw))
        best_f, best_w = float(fw[i]), float(w[i])
    alpha = math.inf if best_f == 0 else 1.0 / best_f
    return (alpha, *_disk_intercepts(alpha, skew), best_w)


def _disk_intercepts(alpha: float, skew: float) -> tuple[tuple[float, float], float]:
    """Gain interval and phase margin [deg] of the disk D(alpha, skew) (docs/analysis.md §13.1)."""
    a = 0.5 * (1.0 - skew)
    b = 0.5 * (1.0 + skew)
    if math.isinf(alpha):
        return (0.0, math.inf), 180.0
    g_lo = (1.0 - a * alpha) / (1.0 + b * alpha)
    g_far = (1.0 + a * alpha) / (1.0 - b * alpha) if b * alpha != 1 else math.inf
    g_hi = g_far if b * alpha < 1 else math.inf
    if math.isinf(g_far):  # half-plane Re f > g_lo
        c = g_lo
    elif g_lo + g_far == 0:
        c = math.inf  # circle centred at the origin: unit circle wholly in D
    else:
        c = (1.0 + g_lo * g_far) / (g_lo + g_far)
    phase = 180.0 if abs(c) > 1 else math.degrees(math.acos(c))
    return (max(g_lo, 0.0), g_hi), phase


def _user_grid(omega, loop: _Loop) -> np.ndarray:
    try:
        w = np.asarray(omega, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(
            f"omega: must be a 1-D array of frequencies [rad/s]; got {omega!r}"
        ) from None
    if w.size < 2 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ValueError("omega: must hold at least 2 finite, positive frequencies [rad/s]")
    w = np.unique(w)
    if loop.dt > 0 and w[-1] > math.pi / loop.dt * (1 + 1e-12):
        raise ValueError(
            f"omega: frequencies above the Nyquist frequency pi/dt = "
            f"{math.pi / loop.dt:g} rad/s are not allowed for a discrete-time loop"
        )
    return w


def _dedupe(values: list[float], rel: float = 1e-9) -> np.ndarray:
    out: list[float] = []
    for v in sorted(values):
        if out and (v == out[-1] or (math.isfinite(v) and abs(v - out[-1]) <= rel * v)):
            continue
        out.append(v)
    return np.array(out, dtype=float)


# --------------------------------------------------------------------------------------
# Public entry point
# --------------------------------------------------------------------------------------
def allmargin(
    L: control.TransferFunction | control.StateSpace,
    *,
    delay: float = 0.0,
    omega=None,
    skew: float = 0.0,
) -> LoopMargins:
    r"""Gain, phase, delay and disk margins of a SISO loop at every crossover.

    Parameters
    ----------
    L : control.TransferFunction or control.StateSpace
        SISO loop transfer, negative unity feedback (closed loop :math:`L/(1+L)`).
        Continuous time, or discrete time with a numeric ``dt`` [s] (then without
        ``delay``).  Must be proper; with a delay, :math:`|L(\infty)| < 1`.
    delay : float, optional
        Pure loop delay :math:`\tau` [s], ``>= 0``: the loop analysed is
        :math:`L(s)e^{-s\tau}`, exactly (no Padé approximation).
    omega : array_like, shape (n,), optional
        Frequencies [rad/s], ``> 0``, to search for crossovers and the disk-margin peak
        instead of the automatic grid (crossovers outside their range are not
        searched).  The stability verdict always uses the automatic grid.
    skew : float, optional
        Disk-margin skew :math:`\sigma` [-]: 0 balanced (:math:`S - T`), 1 for
        :math:`S`, -1 for :math:`T`; positive biases the disk toward gain increase.

    Returns
    -------
    LoopMargins
        Every crossover with its margin, the stability verdict and the disk margin.

    Raises
    ------
    TypeError
        If ``L`` is not a python-control ``TransferFunction`` or ``StateSpace``.
    ValueError
        If ``L`` is MIMO, improper, ill-posed in feedback (``D = -1``), discrete with
        ``dt=True`` or with a delay; if ``delay`` is negative or not finite; if
        ``skew`` is not finite; if ``omega`` is not a set of positive frequencies.

    Notes
    -----
    Definitions, tolerances, the grid and the stability tests are in the module
    docstring of :mod:`qarm_ctrl.analysis.margins`.

    Examples
    --------
    MATLAB's documented ``allmargin`` example, :math:`L = 25/(s^3 + 10s^2 + 10s + 10)`
    (GainMargin 3.6000 at 3.1623, PhaseMargin 29.1104 at 1.7844, DelayMargin 0.2847):

    >>> import control
    >>> m = allmargin(control.tf(25, [1, 10, 10, 10]))
    >>> m.gain_margin.round(4), m.gm_frequency.round(4)
    (array([3.6]), array([3.1623]))
    >>> m.phase_margin.round(4), m.pm_frequency.round(4), m.delay_margin.round(4)
    (array([29.1104]), array([1.7844]), array([0.2847]))
    >>> m.stable
    True
    """
    loop = _Loop(L, delay)
    skew = _finite(skew, "skew")
    auto = loop.auto_grid()
    w_auto, L_auto = _sample(loop, auto)
    if omega is None:
        w, Lw = w_auto, L_auto
    else:
        w, Lw = _sample(loop, _user_grid(omega, loop))

    # Phase crossovers, including the ends of the Nyquist curve on the negative axis.
    pc = _phase_crossovers(loop, w, Lw)
    if loop.integrators == 0:
        L0 = loop.dc_value()
        if L0.real < 0 and abs(L0.imag) <= 1e-6 * abs(L0):
            pc.append(0.0)
    if loop.dt == 0 and loop.delay == 0 and loop.d_inf < 0 and loop.poles.size:
        pc.append(math.inf)  # (a static gain's Nyquist "curve" is the single point L(0))
    if loop.dt > 0 and (omega is None or w[-1] >= math.pi / loop.dt * (1 - 1e-12)):
        # The Nyquist curve of a discrete loop ends on the real axis at z = -1: a phase
        # crossover there whenever L(-1) < 0 (the grid need not reach pi/dt).
        wn = math.pi / loop.dt
        Ln = complex(loop.scalar(wn))
        if Ln.real < 0 and abs(Ln.imag) <= 1e-9 * abs(Ln):
            pc.append(wn)
    pc_w = _dedupe(pc)
    gm = np.empty(pc_w.size)
    for i, x in enumerate(pc_w):
        if x == 0:
            gm[i] = 1.0 / abs(loop.dc_value().real)
        elif math.isinf(x):
            gm[i] = 1.0 / abs(loop.d_inf)
        else:
            gm[i] = 1.0 / abs(loop.scalar(x))
    if loop.delay > 0:
        keep = gm <= _DELAY_GM_CUTOFF
        pc_w, gm = pc_w[keep], gm[keep]

    # Gain crossovers, phase and delay margins.
    gc_w = _dedupe(_gain_crossovers(loop, w, Lw))
    pm = np.array([math.degrees(np.angle(-loop.scalar(x))) for x in gc_w], dtype=float)
    dm = np.radians(np.mod(pm, 360.0)) / gc_w if gc_w.size else np.zeros(0)
    dm_w = gc_w
    hf_gain = abs(loop.d_inf) if loop.dt == 0 else math.nan
    tolerant = not (loop.dt == 0 and hf_gain >= 1 - _NEUTRAL_TOLERANCE)
    note = "" if tolerant else _delay_intolerance_note(hf_gain)
    if not tolerant:
        dm, dm_w = np.zeros(gc_w.size), np.full(gc_w.size, math.inf)

    # Nominal stability.
    if loop.delay == 0:
        unstable, marginal = _eigen_stability(loop)
        method = "eigenvalues"
    else:
        unstable, marginal = _nyquist(loop)
        method = "nyquist"
    stable = unstable == 0 and marginal == 0

    # Disk margin.
    if stable:
        alpha, dgm, dpm, wd = _disk(loop, w, Lw, skew)
    else:
        alpha, dgm, dpm, wd = 0.0, (1.0, 1.0), 0.0, math.nan

    return LoopMargins(
        gain_margin=_frozen_array(gm),
        gm_frequency=_frozen_array(pc_w),
        phase_margin=_frozen_array(pm),
        pm_frequency=_frozen_array(gc_w),
        delay_margin=_frozen_array(dm),
        dm_frequency=_frozen_array(dm_w),
        stable=bool(stable),
        unstable_closed_loop_poles=int(unstable),
        marginal_closed_loop_poles=int(marginal),
        disk_margin=float(alpha),
        disk_gain_margin=(float(dgm[0]), float(dgm[1])),
        disk_phase_margin=float(dpm),
        disk_frequency=float(wd),
        skew=float(skew),
        delay=float(loop.delay),
        dt=float(loop.dt),
        integrators=int(loop.integrators),
        stability_method=method,
        omega_range=(float(w[0]), float(w[-1])),
        high_frequency_gain=float(hf_gain),
        delay_tolerant=bool(tolerant),
        delay_margin_note=note,
        evaluation=loop.evaluation,
    )


def _delay_intolerance_note(hf_gain: float) -> str:
    """Why a loop with |L(j inf)| >= 1 has a delay margin of 0 (docs/analysis.md §12.1)."""
    if hf_gain > 1 + _NEUTRAL_TOLERANCE:
        return (
            f"|L(j inf)| = {hf_gain:.6g} > 1: with any delay T > 0 the Nyquist curve of "
            f"L(jw)exp(-jwT) circles the origin at radius -> |L(j inf)| > 1 infinitely "
            f"often as w -> inf and encircles -1; the closed loop has infinitely many "
            f"roots with Re s -> ln|L(j inf)|/T > 0 (the mod(PM, 360)/w formula does not "
            f"apply)"
        )
    return (
        f"|L(j inf)| = 1 (|L(j inf)| - 1 = {hf_gain - 1:.3g}, tolerance "
        f"{_NEUTRAL_TOLERANCE:g}): with any delay "
        f"T > 0 the closed loop has infinitely many roots with Re s -> 0 as |s| -> inf "
        f"(right of the imaginary axis for some loops, e.g. (s + 2)/(s + 1)), so no delay "
        f"keeps it exponentially stable and any gain increase at high frequency "
        f"destabilises it (the mod(PM, 360)/w formula does not apply)"
    )
