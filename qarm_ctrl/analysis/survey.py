r"""Margin survey of the paper's design, and the MIMO disk margin at the plant input.

:func:`margin_survey` opens every analysis point of
:func:`~qarm_ctrl.controller.loops.closed_loop` one at a time (every other loop closed)
for each combination of gain table, controller variant, derivative placement and arm
angle, and judges each loop against :class:`Requirements` (a :class:`MarginSurvey` of
:class:`SurveyRow`); :func:`mimo_disk_margins` breaks several points simultaneously and
bounds the multiloop disk margin.

See docs/analysis.md, section '14. The survey: loops, verdicts, MIMO disk margin
(`survey.py`)'; requirements and results in sections '2. Requirements' to '4. What the
margins say'.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import control
import numpy as np
from scipy import linalg, optimize

from qarm_ctrl.analysis._frequency import (
    Channels,
    check_omega,
    discrete_dynamics_grid,
    dynamics_grid,
    frozen,
    is_stable,
    peaks,
    state_space_response,
    unstable_count,
)
from qarm_ctrl.analysis.margins import LoopMargins, _disk_intercepts, allmargin
from qarm_ctrl.controller.blocks import VARIANTS, ControllerConfig, paper_controller
from qarm_ctrl.controller.digital import DigitalConfig
from qarm_ctrl.controller.fast import closed_loop_matrices
from qarm_ctrl.controller.loops import ANALYSIS_POINTS, closed_loop
from qarm_ctrl.controller.wiring import controller_side
from qarm_ctrl.design import Design, resolve_design
from qarm_ctrl.params import ControllerGains, QuadArmParams, gains_preset
from qarm_ctrl.requirements import (
    REQUIREMENT_LABELS,
    RequirementCheck,
    Requirements,
    _one_sided,
    db,
    json_safe,
)

__all__ = [
    "PLANT_INPUT_POINTS",
    "Requirements",
    "RequirementCheck",
    "SurveyRow",
    "WorstCase",
    "MarginSurvey",
    "margin_survey",
    "MimoDiskMargins",
    "mimo_disk_margins",
]

#: The four plant inputs (rotor thrust and body torques), broken together by
#: :func:`mimo_disk_margins`.
PLANT_INPUT_POINTS = ("T", "tau_x", "tau_y", "tau_z")

_REFINED_MAXIMA = 3
_DERIVATIVES = ("error", "measurement")
_EPS = float(np.finfo(float).eps)


# --------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------
# --------------------------------------------------------------------------------------
# Requirements
# --------------------------------------------------------------------------------------
# --------------------------------------------------------------------------------------
# Survey rows and result
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SurveyRow:
    """One loop: a point of one closed loop (gains, controller, derivative, q1).

    Frequencies in rad/s; ``nan`` where undefined (no crossover of that kind).

    Attributes
    ----------
    gains, controller, derivative : str
        Gain-table label, controller variant, derivative placement.
    q1 : float
        Arm angle of the linearisation [rad].
    point : str
        Analysis point.
    stable : bool
        The closed loop (every point closed) is asymptotically stable.
    unstable_poles : int
        Closed-loop poles with ``Re >= 0`` (within tolerance).
    max_pole_real : float
        Largest real part of the closed-loop poles [1/s].
    gm_db, gm_frequency : float
        Binding gain margin [dB] (closest to 0 dB; inf if no phase crossover).
    gm_increase_db, gm_increase_frequency : float
        Smallest gain-increase margin [dB] (inf if none).
    gm_reduction_db, gm_reduction_frequency : float
        Largest gain-reduction margin [dB] (``-inf`` if none).
    pm_deg, pm_frequency : float
        Binding phase margin [deg] (closest to 0, signed; inf if no gain crossover).
    dm_s, dm_frequency : float
        Smallest delay margin [s] (inf if no gain crossover).
    disk_alpha : float
        Balanced disk margin :math:`\\alpha` [-] (0 if unstable).
    disk_gain_db : tuple of float
        Disk-based gain interval [dB], ``(low, high)``.
    disk_phase_deg : float
        Disk-based phase margin [deg].
    disk_frequency : float
        Frequency of the disk-margin peak.
    ms, ms_frequency : float
        :math:`M_s` [-] and where it peaks (nan if unstable).
    n_gain_crossovers, n_phase_crossovers : int
    checks : tuple of RequirementCheck
    margins : LoopMargins
        The full ``allmargin`` result (every crossover).
    """

    gains: str
    controller: str
    derivative: str
    q1: float
    point: str
    stable: bool
    unstable_poles: int
    max_pole_real: float
    gm_db: float
    gm_frequency: float
    gm_increase_db: float
    gm_increase_frequency: float
    gm_reduction_db: float
    gm_reduction_frequency: float
    pm_deg: float
    pm_frequency: float
    dm_s: float
    dm_frequency: float
    disk_alpha: float
    disk_gain_db: tuple[float, float]
    disk_phase_deg: float
    disk_frequency: float
    ms: float
    ms_frequency: float
    n_gain_crossovers: int
    n_phase_crossovers: int
    checks: tuple[RequirementCheck, ...]
    margins: LoopMargins = dataclasses.field(repr=False, compare=False)

    @property
    def passed(self) -> bool:
        """Every requirement met."""
        return all(c.passed for c in self.checks)

    @property
    def failed(self) -> tuple[str, ...]:
        """Names of the requirements not met."""
        return tuple(c.name for c in self.checks if not c.passed)

    @property
    def verdict(self) -> str:
        """``"pass"``, ``"UNSTABLE"`` or ``"FAIL PM,DM"`` (:data:`REQUIREMENT_LABELS`)."""
        if self.passed:
            return "pass"
        if not self.stable:
            return "UNSTABLE"
        return "FAIL " + ",".join(REQUIREMENT_LABELS[n] for n in self.failed)

    def check(self, name: str) -> RequirementCheck:
        """The verdict on one requirement."""
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(f"no requirement {name!r}; have {', '.join(c.name for c in self.checks)}")

    def to_dict(self) -> dict:
        """A flat JSON-able dict (inf as ``"inf"``, nan as ``None``), checks included."""
        out = {}
        for f in dataclasses.fields(self):
            if f.name in ("checks", "margins"):
                continue
            v = getattr(self, f.name)
            out[f.name] = [json_safe(x) for x in v] if isinstance(v, tuple) else json_safe(v)
        out["passed"] = self.passed
        out["checks"] = {c.name: c.to_dict() for c in self.checks}
        return out


# Which way is worse, per requirement: the check's value that binds over a set of loops.
_WORSE_IS_LOWER = {"gain_margin": True, "gain_reduction_margin": False, "phase_margin": True,
                   "delay_margin": True, "max_sensitivity": False, "stable": False}


@dataclass(frozen=True)
class WorstCase:
    """The binding loop of one requirement at one analysis point over a set of arm angles.

    Attributes
    ----------
    point, requirement : str
    passed : bool
        The requirement holds at *every* arm angle surveyed.
    value, limit : float
        The worst value over the angles and the requirement (units of
        :class:`~qarm_ctrl.requirements.RequirementCheck`).
    q1 : float
        The arm angle where it binds [rad] (the first failing angle's worst, else the
        closest to the limit).
    failed_angles : tuple of float
        Every angle where it fails [rad].
    n_angles : int
    reason : str
        The binding check's reason.
    """

    point: str
    requirement: str
    passed: bool
    value: float
    limit: float
    q1: float
    failed_angles: tuple[float, ...]
    n_angles: int
    reason: str

    def to_dict(self) -> dict:
        """JSON-able dict (angles also in degrees)."""
        return {"point": self.point, "requirement": self.requirement, "passed": self.passed,
                "value": json_safe(self.value), "limit": json_safe(self.limit),
                "q1": self.q1, "q1_deg": math.degrees(self.q1),
                "failed_angles_deg": [math.degrees(q) for q in self.failed_angles],
                "n_angles": self.n_angles, "reason": self.reason}


def _fmt(x: float, spec: str, width: int) -> str:
    if math.isnan(x):
        return f"{'-':>{width}}"
    if math.isinf(x):
        return f"{('inf' if x > 0 else '-inf'):>{width}}"
    return f"{x:>{width}{spec}}"


@dataclass(frozen=True)
class MarginSurvey:
    """Loop-at-a-time margins over points and design combinations.

    Attributes
    ----------
    rows : tuple of SurveyRow
    requirements : Requirements
    elapsed : float
        Wall-clock time of the survey [s] (0 for a filtered copy).
    """

    rows: tuple[SurveyRow, ...]
    requirements: Requirements
    elapsed: float = 0.0

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self) -> Iterator[SurveyRow]:
        return iter(self.rows)

    def select(self, *, gains: str | None = None, controller: str | None = None,
               derivative: str | None = None, q1: float | None = None,
               point: str | None = None, stable: bool | None = None,
               passed: bool | None = None, failing: str | None = None) -> MarginSurvey:
        """The rows matching every given criterion (``q1`` to 1e-9 rad).

        A criterion left at ``None`` matches every row.

        Parameters
        ----------
        gains : str, optional
            Gain-table label of the rows (e.g. ``"paper-hover"``, ``"gains[0]"``).
        controller : str, optional
            Controller variant (:data:`~qarm_ctrl.controller.blocks.VARIANTS`, e.g.
            ``"dob"``).
        derivative : {"error", "measurement"}, optional
            Attitude-PID derivative placement.
        q1 : float, optional
            Arm angle of the linearisation [rad], matched to within 1e-9 rad.
        point : str, optional
            Analysis point (:data:`~qarm_ctrl.controller.loops.ANALYSIS_POINTS`).
        stable : bool, optional
            Keep the rows whose closed loop is (``True``) or is not (``False``) stable.
        passed : bool, optional
            Keep the rows that meet every requirement (``True``) or fail at least one
            (``False``).
        failing : str, optional
            Keep the rows that fail this requirement, by its
            :class:`~qarm_ctrl.requirements.RequirementCheck` name: ``"stable"``,
            ``"gain_margin"``, ``"gain_reduction_margin"``, ``"phase_margin"``,
            ``"delay_margin"`` or ``"max_sensitivity"``.

        Returns
        -------
        MarginSurvey
            The matching rows, same requirements, ``elapsed`` 0.
        """
        def keep(r: SurveyRow) -> bool:
            return ((gains is None or r.gains == gains)
                    and (controller is None or r.controller == controller)
                    and (derivative is None or r.derivative == derivative)
                    and (q1 is None or abs(r.q1 - q1) <= 1e-9)
                    and (point is None or r.point == point)
                    and (stable is None or r.stable == stable)
                    and (passed is None or r.passed == passed)
                    and (failing is None or failing in r.failed))
        return MarginSurvey(tuple(r for r in self.rows if keep(r)), self.requirements)

    def failures(self) -> MarginSurvey:
        """The rows that fail at least one requirement."""
        return self.select(passed=False)

    def get(self, *, gains: str, controller: str, derivative: str, q1: float,
            point: str) -> SurveyRow:
        """The single row of one loop.

        Parameters
        ----------
        gains : str
            Gain-table label of the row (e.g. ``"paper-hover"``).
        controller : str
            Controller variant (:data:`~qarm_ctrl.controller.blocks.VARIANTS`).
        derivative : {"error", "measurement"}
            Attitude-PID derivative placement.
        q1 : float
            Arm angle of the linearisation [rad], matched to within 1e-9 rad.
        point : str
            Analysis point (:data:`~qarm_ctrl.controller.loops.ANALYSIS_POINTS`).

        Raises
        ------
        KeyError
            If not exactly one row matches.
        """
        found = self.select(gains=gains, controller=controller, derivative=derivative,
                            q1=q1, point=point).rows
        if len(found) != 1:
            raise KeyError(f"{len(found)} rows for gains={gains!r}, controller={controller!r}, "
                           f"derivative={derivative!r}, q1={q1!r}, point={point!r}")
        return found[0]

    def worst_case(self) -> tuple[WorstCase, ...]:
        """Per analysis point and requirement, the binding loop over the arm angles.

        A requirement holds only if it holds at every angle of the rows (one gain set,
        controller and derivative placement expected: select first otherwise).

        Raises
        ------
        ValueError
            If the rows mix designs (gain sets, controllers or derivative placements).
        """
        designs = {(r.gains, r.controller, r.derivative) for r in self.rows}
        if len(designs) > 1:
            raise ValueError(f"worst_case() needs the rows of one design; these hold "
                             f"{len(designs)}: select(gains=..., controller=..., "
                             "derivative=...) first")
        out = []
        points = list(dict.fromkeys(r.point for r in self.rows))
        for point in points:
            rows = [r for r in self.rows if r.point == point]
            for name in (c.name for c in rows[0].checks):
                checks = [(r.q1, r.check(name)) for r in rows]
                failing = [(q, c) for q, c in checks if not c.passed]
                pool = failing or checks

                def key(item, name=name):
                    v = item[1].value
                    v = -math.inf if math.isnan(v) and _WORSE_IS_LOWER[name] else v
                    v = math.inf if math.isnan(v) else v
                    return v if _WORSE_IS_LOWER[name] else -v
                q, c = min(pool, key=key)
                out.append(WorstCase(point, name, not failing, c.value, c.limit, q,
                                     tuple(q for q, _ in failing), len(checks), c.reason))
        return tuple(out)

    def failure_counts(self) -> dict[str, int]:
        """Number of rows failing each requirement."""
        names = [c.name for c in self.rows[0].checks] if self.rows else []
        return {n: sum(n in r.failed for r in self.rows) for n in names}

    def to_rows(self) -> list[dict]:
        """One JSON-able dict per row (:meth:`SurveyRow.to_dict`)."""
        return [r.to_dict() for r in self.rows]

    def summary(self) -> str:
        """Counts: rows, closed loops, stable ones, failures per requirement."""
        combos = {(r.gains, r.controller, r.derivative, r.q1) for r in self.rows}
        stable = {(r.gains, r.controller, r.derivative, r.q1) for r in self.rows if r.stable}
        n_fail = sum(not r.passed for r in self.rows)
        counts = ", ".join(f"{k} {v}" for k, v in self.failure_counts().items())
        return (f"{len(self.rows)} loops in {len(combos)} closed loops ({len(stable)} stable); "
                f"{n_fail} fail at least one requirement ({counts})")

    def table(self) -> str:
        """A plain-text table, one line per loop."""
        head = (f"{'gains':<12} {'controller':<15} {'deriv':<6} {'q1':>5} {'point':<6} "
                f"{'GM dB':>7} {'@rad/s':>7} {'GM+ dB':>7} {'GM- dB':>7} {'PM deg':>7} "
                f"{'@rad/s':>7} {'DM ms':>8} {'disk a':>7} {'disk GM dB':>14} {'Ms':>6} "
                f"{'xo':>4}  verdict")
        lines = [head, "-" * len(head)]
        for r in self.rows:
            lead = (f"{r.gains:<12} {r.controller:<15} {r.derivative[:6]:<6} "
                    f"{math.degrees(r.q1):>5.0f} {r.point:<6} ")
            lo, hi = r.disk_gain_db
            disk = (f"{lo:+.1f}/{'+inf' if math.isinf(hi) else f'{hi:+.1f}'}"
                    if r.stable else "-")
            body = (f"{_fmt(r.gm_db, '.2f', 7)} {_fmt(r.gm_frequency, '.3g', 7)} "
                    f"{_fmt(r.gm_increase_db, '.2f', 7)} {_fmt(r.gm_reduction_db, '.2f', 7)} "
                    f"{_fmt(r.pm_deg, '.1f', 7)} {_fmt(r.pm_frequency, '.3g', 7)} "
                    f"{_fmt(1e3 * r.dm_s, '.4g', 8)} {_fmt(r.disk_alpha, '.3f', 7)} "
                    f"{disk:>14} {_fmt(r.ms, '.2f', 6)} "
                    f"{r.n_gain_crossovers:>2}/{r.n_phase_crossovers:<1}  ")
            verdict = (f"UNSTABLE (max Re {r.max_pole_real:+.3f})" if not r.stable
                       else r.verdict)
            lines.append(lead + body + verdict)
        lines.append(f"requirements: GM >= {self.requirements.gain_margin_db:g} dB, "
                     + (f"GM- <= {self.requirements.gain_reduction_margin_db:g} dB, "
                        if self.requirements.gain_reduction_margin_db is not None else "")
                     + f"|PM| >= {self.requirements.phase_margin_deg:g} deg, "
                     f"DM >= {1e3 * self.requirements.delay_margin_s:g} ms, "
                     f"Ms <= {self.requirements.max_sensitivity:g}; xo = gain/phase "
                     "crossovers")
        return "\n".join(lines)


# --------------------------------------------------------------------------------------
# Numerics shared by the survey and the MIMO margin
# --------------------------------------------------------------------------------------
def _structural_mask(A: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """States reachable from ``b`` and reaching ``c`` along non-zero entries of ``A``."""
    G = A != 0
    reach = b != 0
    while True:
        new = reach | G[:, reach].any(axis=1)
        if np.array_equal(new, reach):
            break
        reach = new
    seen = c != 0
    while True:
        new = seen | G[seen, :].any(axis=0)
        if np.array_equal(new, seen):
            break
        seen = new
    return reach & seen


def _loop_realisation(A, b, c, d: float, name: str):
    """(A_L, b_L, c_L, d_L) of L = -G/(1 + G), G = (A, b, c, d); cleaned and reduced.

    Entries of :math:`A_L = A - bc/(1+d)` at the round-off level of that subtraction
    (16 eps times the magnitudes of its terms) are set to exactly 0: they are the
    structural zeros of the open loop, which the closed loop had filled in.  Then the
    states structurally disconnected from ``b`` or ``c`` are dropped (exact).
    """
    if 1.0 + d == 0:
        raise ValueError(f"{name}: 1 + G(inf) = 0, the loop is ill-posed")
    k = 1.0 / (1.0 + d)
    bc = np.outer(b, c) * k
    AL = A - bc
    AL[np.abs(AL) <= 16 * _EPS * (np.abs(A) + np.abs(bc))] = 0.0
    BL, CL, DL = b * k, -c * k, -d * k
    keep = _structural_mask(AL, BL, CL)
    return AL[np.ix_(keep, keep)], BL[keep], CL[keep], DL


def _loop_transfer_function(A, b, c, d: float, name: str) -> control.TransferFunction:
    r"""The loop as a transfer function built from its poles, zeros and gain.

    Why not the state-space model: a loop opened at a torque point with the
    derivative on the measurement and the observer has seven integrators in series
    (rate, angle, velocity, position, two PID integrators, the observer's), and a
    dense solve of :math:`(j\omega I - A)x = b` then has a backward error that moves
    a seven-fold defective eigenvalue by :math:`\sim\epsilon^{1/7}`: the computed
    response is noise at low frequency, and ``allmargin``'s adaptive bisection never
    settles.  In
    factored form the integrators are exact factors :math:`s^k` and the response is
    accurate.  Poles: eigenvalues of the (cleaned, reduced) state matrix; zeros: the
    finite generalised eigenvalues of the system pencil (those beyond
    :math:`10^8` times the loop scale are round-off at infinity); gain: matched to the
    state-space response at mid frequency, where it is well conditioned, and checked
    at three more frequencies (relative 1e-7, else ``RuntimeError``).
    """
    AL, BL, CL, DL = _loop_realisation(A, b, c, d, name)
    n = AL.shape[0]
    if n == 0:
        return control.tf([DL], [1.0], name=name)
    poles = linalg.eigvals(AL)
    M = np.block([[AL, BL[:, None]], [CL[None, :], np.array([[DL]])]])
    N = np.zeros((n + 1, n + 1))
    N[:n, :n] = np.eye(n)
    with np.errstate(all="ignore"):
        zeros = linalg.eigvals(M, N)
    scale = max(1.0, float(np.abs(poles).max()))
    zeros = zeros[np.isfinite(zeros) & (np.abs(zeros) <= 1e8 * scale)]
    den = np.real(np.poly(poles))
    num = np.real(np.poly(zeros)) if zeros.size else np.ones(1)

    def ss_value(s: complex) -> complex:
        return complex(CL @ np.linalg.solve(s * np.eye(n) - AL, BL) + DL)

    mags = np.abs(poles[np.abs(poles) > 1e-6 * scale])
    mid = math.sqrt(mags.min() * mags.max()) if mags.size else 1.0
    probes = 1j * mid * np.array([1.0, 0.31, 3.7, 11.0])
    ref = np.array([ss_value(s) for s in probes])
    shape = np.polyval(num, probes) / np.polyval(den, probes)
    gain = complex(ref[0] / shape[0])
    if DL == 0 and not np.any(ref):
        return control.tf([0.0], [1.0], name=name)
    err = np.abs(gain * shape - ref) / np.maximum(np.abs(ref), 1e-300)
    if abs(gain.imag) > 1e-7 * abs(gain) or err.max() > 1e-7:
        raise RuntimeError(f"{name}: the factored loop transfer does not reproduce the "
                           f"state-space response (relative error {err.max():.2e})")
    return control.tf(gain.real * num, den, name=name)


def _gains(g, j: int) -> tuple[str, ControllerGains]:
    if isinstance(g, str):
        return g, gains_preset(g)
    if isinstance(g, ControllerGains):
        return f"gains[{j}]", g
    raise ValueError(f"gains[{j}] = {g!r}: must be a preset name or a ControllerGains")


def _choices(values, allowed, what: str) -> tuple:
    vals = tuple(values)
    if not vals:
        raise ValueError(f"{what}: need at least one")
    bad = [v for v in vals if v not in allowed]
    if bad:
        raise ValueError(f"{what}: {bad[0]!r} is not one of {', '.join(map(str, allowed))}")
    return vals


# --------------------------------------------------------------------------------------
# The survey
# --------------------------------------------------------------------------------------
def _survey_closed_loop(label, ctrl, q1, points, requirements) -> list[SurveyRow]:
    # closed_loop's matrices, assembled from the same wiring without python-control's
    # interconnect (equal to round-off: tests/test_fast.py)
    cl = closed_loop_matrices(ctrl, q1)
    ins = [cl.inputs.index(f"{p}_dis") for p in points]
    outs = [cl.outputs.index(controller_side(p, cl.outputs)) for p in points]
    A = np.asarray(cl.A, float)
    ch = Channels(A, np.asarray(cl.B, float)[:, ins], np.asarray(cl.C, float)[outs],
                   np.asarray(cl.D, float)[np.ix_(outs, ins)])
    poles = np.linalg.eigvals(A)
    stable = is_stable(poles)
    n_bad = unstable_count(poles)
    max_re = float(poles.real.max()) if poles.size else -math.inf
    m = len(points)
    diag = np.arange(m)

    def s_diag(w):
        return 1.0 + ch.response(w)[:, diag, diag]           # S_i = 1 + G_i

    if stable:
        def both(S):   # |S| and |S - 1/2| side by side: columns 0..m-1 and m..2m-1
            return np.hstack([np.abs(S), np.abs(S - 0.5)])

        w = dynamics_grid(poles)
        ends = both(np.stack([1.0 + np.diag(ch.dc()), 1.0 + np.diag(ch.D)]))
        peak, w_peak = peaks(lambda x: both(s_diag(x)), w, both(s_diag(w)),
                             maxima=_REFINED_MAXIMA, ends=ends)
    rows = []
    for k, p in enumerate(points):
        L = _loop_transfer_function(A, ch.B[:, k], ch.C[k], float(ch.D[k, k]), f"L_{p}")
        lm = allmargin(L)
        if stable and not lm.stable:
            raise RuntimeError(f"L_{p}: allmargin finds the loop unstable although every "
                               f"closed-loop pole is stable (numerical inconsistency)")
        ms, w_ms, alpha, g, dpm, w_disk = _disk_and_ms(lm, (
            float(peak[k]), float(w_peak[k]), float(peak[m + k]), float(w_peak[m + k]))
            if stable else None)
        rows.append(_row(label, ctrl.variant, ctrl.config.derivative, q1, p, stable, n_bad,
                         max_re, lm, ms, w_ms, alpha, g, dpm, w_disk, requirements))
    return rows


def _sensitivity_peaks_discrete(L) -> tuple[float, float, float, float]:
    r"""``(M_s, its frequency, sup|S - 1/2|, its frequency)`` of a stable discrete loop.

    :math:`S = 1/(1 + L(e^{j\omega T}))` on the dynamics grid of the loop's poles (as
    continuous-time equivalents :math:`\ln z / T`) cut at the Nyquist frequency
    :math:`\pi/T`, which is on the grid, with the three largest maxima zoomed in on
    (:func:`~qarm_ctrl.analysis._frequency.peaks`).
    """
    A, B, C, D = (np.asarray(m, float) for m in (L.A, L.B, L.C, L.D))
    dt = float(L.dt)
    top = math.pi / dt
    w = discrete_dynamics_grid(np.linalg.eigvals(A) if A.shape[0] else np.zeros(0), dt)

    def both(x):
        S = 1.0 / (1.0 + state_space_response(A, B, C, D, s=np.exp(1j * x * dt))[:, 0, 0])
        return np.stack([np.abs(S), np.abs(S - 0.5)], axis=1)

    peak, w_peak = peaks(both, w, both(w), maxima=_REFINED_MAXIMA)
    w_peak = np.minimum(w_peak, top)
    return float(peak[0]), float(w_peak[0]), float(peak[1]), float(w_peak[1])


def _disk_and_ms(lm, peaks):
    """``(M_s, its frequency, disk alpha, disk gains, disk phase, disk frequency)`` of a
    row: ``peaks`` is ``(M_s, w, sup|S - 1/2|, w)`` of a stable loop (the balanced disk
    margin the smaller of ``1 / sup|S - 1/2|`` and allmargin's), ``None`` for an unstable
    one (no margin)."""
    if peaks is None:
        return math.nan, math.nan, 0.0, (1.0, 1.0), 0.0, math.nan
    ms, w_ms, half, w_half = peaks
    alpha, w_disk = 1.0 / half, w_half
    if lm.disk_margin < alpha:
        alpha, w_disk = lm.disk_margin, lm.disk_frequency
    g, dpm = _disk_intercepts(alpha, 0.0)
    return ms, w_ms, alpha, g, dpm, w_disk


def _row(label, controller, derivative, q1, p, stable, n_bad, max_re, lm, ms, w_ms, alpha, g,
         dpm, w_disk, requirements) -> SurveyRow:
    """One :class:`SurveyRow` from a loop's margins and its disk margin and M_s."""
    up, w_up, lo, w_lo = _one_sided(lm)
    checks = requirements.check(lm, ms, stable=stable, max_pole_real=max_re)
    return SurveyRow(
        gains=label, controller=controller, derivative=derivative,
        q1=float(q1), point=p, stable=stable, unstable_poles=int(n_bad), max_pole_real=max_re,
        gm_db=lm.binding_gain_margin_db, gm_frequency=lm.binding_gm_frequency,
        gm_increase_db=db(up), gm_increase_frequency=w_up,
        gm_reduction_db=db(lo), gm_reduction_frequency=w_lo,
        pm_deg=lm.binding_phase_margin, pm_frequency=lm.binding_pm_frequency,
        dm_s=lm.binding_delay_margin, dm_frequency=lm.binding_dm_frequency,
        disk_alpha=float(alpha), disk_gain_db=(db(g[0]), db(g[1])),
        disk_phase_deg=float(dpm), disk_frequency=float(w_disk), ms=ms,
        ms_frequency=w_ms, n_gain_crossovers=int(lm.phase_margin.size),
        n_phase_crossovers=int(lm.gain_margin.size), checks=checks, margins=lm)


def _survey_sampled_closed_loop(label, ctrl, q1, points, requirements, digital, *,
                                sensors=None, estimators=None,
                                delay_ticks: int | None = None) -> list[SurveyRow]:
    r"""The rows of one closed loop of a sampled design, judged on its sampled loop.

    One rate: allmargin of the discrete :func:`~qarm_ctrl.controller.loops.loop_transfer`
    and :math:`M_s` on the unit circle (exact).  Periodic (a slower position group, or
    the estimators at the IMU rate):
    :func:`~qarm_ctrl.analysis.sampled.multirate_margins` (every margin exact against a
    constant complex gain at the point, :math:`M_s` and the disk margin from the
    characteristic loci).  The verdict is the closed loop's (lifted) eigenvalues;
    ``max_pole_real`` is :math:`\ln\max|z| / T_p` [1/s], the continuous-time equivalent.
    """
    from qarm_ctrl.analysis.sampled import (
        _periodic,
        _Prepared,
        delay_search_ticks,
        sampled_stability,
    )

    # Each point's loop is opened at its held command from the one sampled wiring
    # (_Prepared: equal to loop_transfer's), not -G/(1 + G) of the closed loop as in the
    # continuous survey: the ZOH's integrators are not structural zeros, so that
    # subtraction would leave round-off poles near z = 1 and spurious phase crossovers.
    prep = _Prepared(ctrl, digital, q1, sensors=sensors, estimators=estimators)
    poles, period = prep.poles, prep.period
    stable, n_bad, _, max_re = sampled_stability(poles, period)
    periodic = digital.multirate or digital.uses_estimators
    if delay_ticks is None:
        delay_ticks = delay_search_ticks(digital, requirements.delay_margin_s,
                                         sensors=sensors if digital.uses_estimators
                                         else None)
    rows = []
    for p in points:
        if periodic:
            lm = _periodic(p, prep, max_delay_ticks=delay_ticks)
            peaks = ((lm.max_sensitivity, lm.ms_frequency, 1.0 / lm.disk_margin,
                      lm.disk_frequency) if stable else None)
        else:
            L = prep.loop(p)
            with np.errstate(divide="ignore", invalid="ignore"):
                lm = allmargin(L)
            if lm.stable != stable:
                raise RuntimeError(f"L_{p}: allmargin's verdict ({lm.stable}) is not the "
                                   f"sampled closed loop's ({stable}) (numerical "
                                   "inconsistency)")
            peaks = _sensitivity_peaks_discrete(L) if stable else None
        ms, w_ms, alpha, g, dpm, w_disk = _disk_and_ms(lm, peaks)
        rows.append(_row(label, ctrl.variant, ctrl.config.derivative, q1, p, stable, n_bad,
                         max_re, lm, ms, w_ms, alpha, g, dpm, w_disk, requirements))
    return rows


def margin_survey(
    *,
    design: Design | None = None,
    params: QuadArmParams | None = None,
    gains: Sequence[ControllerGains | str] | None = None,
    controllers: Sequence[str] | None = None,
    derivatives: Sequence[str] | None = None,
    q1s: Sequence[float] | None = None,
    points: Sequence[str] = tuple(ANALYSIS_POINTS),
    requirements: Requirements | None = None,
    config: ControllerConfig | None = None,
    labels: Sequence[str] | None = None,
    progress: Callable[[int, int], None] | None = None,
    digital: DigitalConfig | None = None,
) -> MarginSurvey:
    r"""Loop-at-a-time margins at every analysis point, for every design combination.

    For each gain set, derivative placement and controller variant the controller is
    built once (:func:`~qarm_ctrl.controller.blocks.paper_controller`); for each arm
    angle the closed loop is built once (:func:`~qarm_ctrl.controller.loops.closed_loop`)
    and every point's loop transfer taken from it (docs/analysis.md §14).

    Parameters
    ----------
    design : Design, optional
        Survey one design: its vehicle, gains (labelled with its name), controller,
        derivative placement, config, requirements and arm angles are the defaults of
        the arguments below (``params``, ``gains`` and ``config`` may not be given).
    params : QuadArmParams, optional
        Vehicle parameters (Table 2 by default).
    gains : sequence of ControllerGains or str, optional
        Gain sets; preset names (``"paper-hover"``: Table 3, ``"paper-force"``: Table 4)
        label their rows, others are labelled ``gains[i]``.  Both presets by default.
    controllers : sequence of str, optional
        Variants (:data:`~qarm_ctrl.controller.blocks.VARIANTS`); ``baseline``, ``dob``
        and ``dob+feedforward`` by default.
    derivatives : sequence of str, optional
        Attitude-PID derivative placements, ``"error"`` and/or ``"measurement"`` (both
        by default).
    q1s : sequence of float, optional
        Arm angles of the linearisation [rad] (``-pi/2``: hanging; ``0``: horizontal);
        ``(-pi/2, -pi/4, 0)`` by default.
    points : sequence of str
        Analysis points (:data:`~qarm_ctrl.controller.loops.ANALYSIS_POINTS`).
    requirements : Requirements, optional
        ``Requirements()`` by default.
    config : ControllerConfig, optional
        Other structural choices; its ``derivative`` is replaced by each of
        ``derivatives``.
    labels : sequence of str, optional
        The rows' labels of the gain sets (one per entry of ``gains``); by default a
        preset's name, else ``gains[i]``.
    progress : callable(done, total), optional
        Called after each closed loop (one per gain set, derivative, controller, angle).
    digital : DigitalConfig, optional
        The digital controller; the design's by default, else the continuous-time one.
        Sampled: every loop is judged on the sampled loop (docs/analysis.md §18): one
        rate, allmargin of the discrete loop and :math:`M_s` on the unit circle; a
        periodic loop (a slower position group, or the estimators at the IMU rate),
        :func:`~qarm_ctrl.analysis.sampled.multirate_margins` (every margin exact
        against a constant complex gain at the point).  ``max_pole_real`` is then
        :math:`\ln\max|z| / T` [1/s].

    Returns
    -------
    MarginSurvey
        One :class:`SurveyRow` per (gains, derivative, controller, q1, point), in that
        nesting order, with :attr:`MarginSurvey.elapsed` the wall-clock time [s].

    Raises
    ------
    ValueError
        For an unknown preset, variant, derivative placement or point, an empty
        selection, or a non-finite arm angle.

    Examples
    --------
    >>> s = margin_survey(gains=("paper-hover",), controllers=("baseline",),
    ...                   derivatives=("error",), q1s=(-math.pi / 2,), points=("az",))
    >>> r = s.rows[0]
    >>> r.stable, round(r.gm_reduction_db, 2)     # s^3 + 18 s^2 + s + 10: k > 10/18
    (True, -5.11)
    >>> r.failed
    ('gain_reduction_margin',)
    """
    t0 = time.perf_counter()
    if design is not None:
        params, _, config = resolve_design(design, params, gains, config)
        gains, labels = (design.gains,), (labels or (design.name,))
        controllers = controllers or (design.controller,)
        derivatives = derivatives or (design.config.derivative,)
        q1s = q1s if q1s is not None else tuple(math.radians(a) for a in design.arm_angles_deg)
        requirements = requirements or design.requirements
        digital = design.digital if digital is None else digital
    if digital is not None and not isinstance(digital, DigitalConfig):
        raise ValueError(f"digital = {digital!r}: must be a DigitalConfig (a design's "
                         "[digital] table)")
    sampled = digital is not None and digital.sampled
    gains = ("paper-hover", "paper-force") if gains is None else gains
    controllers = ("baseline", "dob", "dob+feedforward") if controllers is None else controllers
    derivatives = _DERIVATIVES if derivatives is None else derivatives
    q1s = (-math.pi / 2, -math.pi / 4, 0.0) if q1s is None else q1s
    requirements = Requirements() if requirements is None else requirements
    if not isinstance(requirements, Requirements):
        raise ValueError(f"requirements = {requirements!r}: must be a Requirements")
    gain_sets = [_gains(g, j) for j, g in enumerate(gains)]
    if not gain_sets:
        raise ValueError("gains: need at least one")
    if labels is not None:
        labels = [str(x) for x in labels]
        if len(labels) != len(gain_sets):
            raise ValueError(f"labels: {len(labels)} given for {len(gain_sets)} gain sets")
        gain_sets = [(lab, g) for lab, (_, g) in zip(labels, gain_sets, strict=True)]
    controllers = _choices(controllers, VARIANTS, "controllers")
    derivatives = _choices(derivatives, _DERIVATIVES, "derivatives")
    points = _choices(points, tuple(ANALYSIS_POINTS), "points")
    angles = tuple(float(q) for q in q1s)
    if not angles or not all(math.isfinite(q) for q in angles):
        raise ValueError(f"q1s = {q1s!r}: need at least one finite arm angle [rad]")
    base = config or ControllerConfig()
    rows: list[SurveyRow] = []
    est = ({"sensors": design.sensors, "estimators": design.estimators}
           if sampled and digital.uses_estimators and design is not None else {})
    total, done = len(gain_sets) * len(derivatives) * len(controllers) * len(angles), 0
    for label, g in gain_sets:
        for d in derivatives:
            cfg = dataclasses.replace(base, derivative=d)
            for c in controllers:
                ctrl = paper_controller(params, g, variant=c, config=cfg)
                for q1 in angles:
                    if sampled and digital.uses_estimators and design is None:
                        raise ValueError("digital.estimation = 'estimators': the "
                                         "survey needs design= (its [sensors] and "
                                         "[estimators] tables)")
                    if sampled:
                        rows += _survey_sampled_closed_loop(label, ctrl, q1, points,
                                                            requirements, digital, **est)
                    else:
                        rows += _survey_closed_loop(label, ctrl, q1, points, requirements)
                    done += 1
                    if progress is not None:
                        progress(done, total)
    return MarginSurvey(tuple(rows), requirements, time.perf_counter() - t0)


# --------------------------------------------------------------------------------------
# MIMO disk margin
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class MimoDiskMargins:
    r"""Multiloop disk margin of loops broken simultaneously (docs/analysis.md §14).

    Every ``alpha`` is a lower bound on the true multiloop disk margin
    :math:`\alpha_\mu` (on the evaluated frequencies); 0 if the closed loop is
    unstable.

    Attributes
    ----------
    points : tuple of str
        The loops broken together (for a user loop: ``("u0", "u1", ...)``).
    label : str
        What was analysed (gains, controller, derivative, q1), or ``"user loop"``.
    skew : float
        Disk skew :math:`\sigma` [-].
    stable : bool
        The nominal closed loop is asymptotically stable.
    closed_loop_poles : ndarray
    alpha_unstructured, frequency_unstructured : float
        :math:`1/\sup\bar\sigma(M)`, :math:`M = S + \frac{\sigma-1}{2}I` [-], and where
        it is reached [rad/s] (0 and inf are the exact ends).
    alpha_scaled, frequency_scaled : float or None
        :math:`1/\sup\inf_D\bar\sigma(DMD^{-1})` [-] (``None`` if not computed).
    alpha_mu : float or None
        python-control's ``disk_margins`` (SLICOT AB13MD), where slycot is
        installed; ``None`` otherwise.
    loop_alpha, loop_frequency : tuple of float
        Loop-at-a-time disk margins :math:`1/\sup|M_{kk}|` of each loop with every
        other loop closed, and their peak frequencies.
    omega : ndarray, shape (n_w,)
        Frequencies evaluated [rad/s] (grid, refinements, loop peaks).
    sigma_max : ndarray, shape (n_w,)
        :math:`\bar\sigma(M(j\omega))` on ``omega``.
    loop_magnitude : ndarray, shape (n_w, m)
        :math:`|M_{kk}(j\omega)|`.
    note : str
        What was and was not computed, and why.
    """

    points: tuple[str, ...]
    label: str
    skew: float
    stable: bool
    closed_loop_poles: np.ndarray
    alpha_unstructured: float
    frequency_unstructured: float
    alpha_scaled: float | None
    frequency_scaled: float
    alpha_mu: float | None
    loop_alpha: tuple[float, ...]
    loop_frequency: tuple[float, ...]
    omega: np.ndarray
    sigma_max: np.ndarray
    loop_magnitude: np.ndarray
    note: str

    @property
    def alpha(self) -> float:
        """The tightest certified lower bound: the largest of the computed alphas."""
        vals = [a for a in (self.alpha_unstructured, self.alpha_scaled, self.alpha_mu)
                if a is not None]
        return float(max(vals))

    def disk(self, alpha: float | None = None) -> tuple[tuple[float, float], float]:
        """``((g_min, g_max) [dB], phase [deg])`` guaranteed by a disk of size ``alpha``.

        Every loop may change its gain by any factor in the interval, or its phase by
        up to the angle, simultaneously and independently (default: :attr:`alpha`).
        """
        a = self.alpha if alpha is None else float(alpha)
        if a == 0:
            return (0.0, 0.0), 0.0
        (lo, hi), phase = _disk_intercepts(a, self.skew)
        return (db(lo), db(hi)), float(phase)

    def summary(self) -> str:
        """A plain-text summary."""
        def line(name, a, w):
            if a is None:
                return f"  {name:<34} not computed"
            (lo, hi), ph = self.disk(a)
            at = "" if w is None or math.isnan(w) else f" at {w:.4g} rad/s"
            return (f"  {name:<34} alpha {a:.4f}{at}: gain {lo:+.2f}/{hi:+.2f} dB, "
                    f"phase +/-{ph:.1f} deg")
        out = [f"MIMO disk margin, loops {', '.join(self.points)} broken together "
               f"({self.label}; skew {self.skew:g}); closed loop "
               + ("stable" if self.stable else "UNSTABLE")]
        if not self.stable:
            return "\n".join(out + ["  note: " + self.note])
        out.append(line("unstructured (full complex Delta)", self.alpha_unstructured,
                        self.frequency_unstructured))
        out.append(line("D-scaled (diagonal Delta bound)", self.alpha_scaled,
                        self.frequency_scaled))
        out.append(line("mu, AB13MD (slycot)", self.alpha_mu, None))
        for p, a, w in zip(self.points, self.loop_alpha, self.loop_frequency, strict=True):
            out.append(line(f"loop-at-a-time {p}", a, w))
        out.append("  note: " + self.note)
        return "\n".join(out)


def _sigma_max(M: np.ndarray) -> np.ndarray:
    return np.linalg.svd(M, compute_uv=False)[..., 0]


def _scaled_sigma(M: np.ndarray) -> float:
    """``inf_D sigma_max(D M D^-1)`` over positive diagonal D (an upper bound on mu)."""
    m = M.shape[0]
    base = float(_sigma_max(M))
    if m == 1:
        return base

    def f(x):
        d = np.exp(np.concatenate([[0.0], x]))
        return float(_sigma_max(M * d[:, None] / d[None, :]))

    # Start from the balancing of |M| (Osborne's iteration), then Nelder-Mead:
    # sigma_max(e^X M e^-X) is convex in the diagonal X, and any D is a valid bound.
    A = np.abs(M) + 1e-300
    x = np.zeros(m)
    for _ in range(20):
        for i in range(m):
            r = np.sum(A[i] * np.exp(x[i] - x)) - A[i, i]
            c = np.sum(A[:, i] * np.exp(x - x[i])) - A[i, i]
            if r > 0 and c > 0:
                x[i] += 0.5 * math.log(c / r)
    x0 = np.clip(x[1:] - x[0], -50.0, 50.0)
    best = min(base, f(x0))
    res = optimize.minimize(f, x0, method="Nelder-Mead",
                            options={"xatol": 1e-7, "fatol": 1e-12 * max(best, 1e-300),
                                     "maxiter": 400 * m})
    return float(min(best, res.fun))


def _slycot_alpha(L_ss, omega: np.ndarray, skew: float) -> tuple[float | None, str]:
    if not control.exception.slycot_check():
        return None, ("slycot is not installed, so the structured-singular-value disk "
                      "margin of control.disk_margins (SLICOT AB13MD) is not computed; "
                      "alpha_unstructured <= alpha_scaled bound it from below")
    try:
        dm, _, _ = control.disk_margins(L_ss, np.asarray(omega[np.isfinite(omega)
                                                            & (omega > 0)]), skew=skew)
    except Exception as exc:  # pragma: no cover - depends on slycot
        return None, f"control.disk_margins failed ({exc}); slycot-free bounds only"
    return float(dm), "alpha_mu from control.disk_margins (slycot, AB13MD upper bound on mu)"


def _mimo(A, B, C, D_S, *, points, label, skew, omega, scaled, loop_builder,
          extra=(), dt: float = 0.0, note: str = "") -> MimoDiskMargins:
    r"""Shared core: S = C (sI - A)^-1 B + D_S (all loops closed); with ``dt > 0`` a
    discrete-time S on the unit circle, :math:`z = e^{j\omega T}`, up to
    :math:`\pi/T` (``loop_builder`` None: no slycot bound)."""
    m = len(points)
    poles = np.linalg.eigvals(A) if A.shape[0] else np.zeros(0, complex)
    ch = Channels(A, B, C, D_S)
    shift = 0.5 * (skew - 1.0) * np.eye(m)
    if dt > 0:
        stable = bool(np.all(np.abs(poles) < 1.0 - 1e-9))
        top = math.pi / dt
        if omega is None:
            w = discrete_dynamics_grid(poles, dt)
        else:
            w = check_omega(omega)
            w = np.unique(np.concatenate([w[w < top], [top]]))
    else:
        stable = is_stable(poles)
        w = dynamics_grid(poles, extra=extra) if omega is None else check_omega(omega)
    if not stable:
        return MimoDiskMargins(
            tuple(points), label, float(skew), False, frozen(poles, complex), 0.0,
            math.nan, 0.0 if scaled else None, math.nan, None, (0.0,) * m,
            (math.nan,) * m, frozen(w), frozen(np.full(w.size, math.nan)),
            frozen(np.full((w.size, m), math.nan)),
            "closed loop unstable: no disk margin (alpha = 0)")

    def Mw(x):
        if dt > 0:
            x = np.minimum(np.asarray(x, float), top)
            return state_space_response(ch.A, ch.B, ch.C, ch.D, s=np.exp(1j * x * dt)) + shift
        return ch.response(x) + shift

    Mg = Mw(w)
    diag = np.abs(np.diagonal(Mg, axis1=1, axis2=2))
    if dt > 0:   # z = 1 (omega = 0); pi/T is on the grid
        dc = ch.D - ch.C @ np.linalg.solve(ch.A - np.eye(ch.A.shape[0]), ch.B) \
            if ch.A.shape[0] else ch.D.copy()
        ends = {0.0: dc + shift}
        peak, w_peak = peaks(lambda x: np.abs(np.diagonal(Mw(x), axis1=1, axis2=2)), w,
                             diag, maxima=_REFINED_MAXIMA)
        d0 = np.abs(np.diag(ends[0.0]))
        w_peak = np.where(d0 > peak, 0.0, np.minimum(w_peak, top))
        peak = np.maximum(peak, d0)
    else:
        ends = {0.0: ch.dc() + shift, math.inf: ch.D.astype(complex) + shift}
        peak, w_peak = peaks(lambda x: np.abs(np.diagonal(Mw(x), axis1=1, axis2=2)), w,
                             diag, maxima=_REFINED_MAXIMA,
                             ends=np.abs([np.diag(Me) for Me in ends.values()]))
    # Evaluate sigma_max on the grid, its refined peaks and every loop's peak.
    sig = _sigma_max(Mg)
    s_peak, s_w = peaks(lambda x: _sigma_max(Mw(x))[:, None], w, sig[:, None],
                        maxima=_REFINED_MAXIMA)
    extra = np.unique(np.concatenate([[s_w[0]], w_peak[np.isfinite(w_peak) & (w_peak > 0)]]))
    extra = extra[np.isfinite(extra) & (extra > 0)]
    omega_all = np.unique(np.concatenate([w, extra]))
    M_all = Mw(omega_all)
    sig_all = _sigma_max(M_all)
    cand = [(float(sig_all.max()), float(omega_all[np.argmax(sig_all)])), (float(s_peak[0]),
                                                                          float(s_w[0]))]
    cand += [(float(_sigma_max(Me)), we) for we, Me in ends.items()]
    sup_u, w_u = max(cand)
    alpha_u = 1.0 / sup_u

    alpha_s, w_s = None, math.nan
    if scaled:
        # Prune: a frequency whose unscaled sigma_max is below the running maximum of
        # the scaled bound cannot raise that maximum.
        pts = [(float(s), float(x), M_all[i]) for i, (s, x) in
               enumerate(zip(sig_all, omega_all, strict=True))]
        pts += [(float(_sigma_max(Me)), we, Me) for we, Me in ends.items()]
        pts.sort(key=lambda t: -t[0])
        best, w_best = 0.0, math.nan
        for s, x, Mx in pts:
            if s <= best:
                break
            v = _scaled_sigma(Mx)
            if v > best:
                best, w_best = v, x
        if math.isfinite(w_best) and w_best > 0:
            i = int(np.searchsorted(omega_all, w_best))
            lo = omega_all[max(i - 1, 0)]
            hi = omega_all[min(i + 1, omega_all.size - 1)]
            if hi > lo:
                res = optimize.minimize_scalar(
                    lambda t: -_scaled_sigma(Mw(np.array([math.exp(t)]))[0]),
                    bounds=(math.log(lo), math.log(hi)), method="bounded",
                    options={"xatol": 1e-6})
                if -res.fun > best:
                    best, w_best = float(-res.fun), math.exp(res.x)
        # A diagonal entry is a lower bound on mu, whatever D: keep the loop peaks.
        k = int(np.argmax(peak))
        if peak[k] > best:
            best, w_best = float(peak[k]), float(w_peak[k])
        alpha_s, w_s = 1.0 / best, w_best
        # sigma_max >= the scaled bound at every frequency: keep alpha_u <= alpha_s.
        if math.isfinite(w_s) and w_s > 0:
            s_here = float(_sigma_max(Mw(np.array([w_s]))[0]))
            if s_here > sup_u:
                sup_u, w_u = s_here, w_s
                alpha_u = 1.0 / sup_u
    if loop_builder is None:
        alpha_mu = None
    else:
        alpha_mu, note = _slycot_alpha(loop_builder(), omega_all, skew)
    return MimoDiskMargins(
        tuple(points), label, float(skew), True, frozen(poles, complex), float(alpha_u),
        float(w_u), alpha_s, float(w_s), alpha_mu, tuple(float(1.0 / p) for p in peak),
        tuple(float(x) for x in w_peak), frozen(omega_all), frozen(sig_all),
        frozen(np.abs(np.diagonal(M_all, axis1=1, axis2=2))), note)


def _lift_mimo(ticks) -> tuple[np.ndarray, ...]:
    r"""``(Phi, Q, C, D)`` of per-tick ``(A_k, B_k, C_k, D_k)`` lifted over the period:
    :math:`x_N = \Phi x_0 + Q\,\mathbf d`, :math:`\mathbf y = C x_0 + D\,\mathbf d`,
    the channels ordered tick by tick (tick ``k``'s ``m`` channels at ``k m ... ``)."""
    n = ticks[0][0].shape[0]
    m_in, m_out, N = ticks[0][1].shape[1], ticks[0][2].shape[0], len(ticks)
    P, Q = np.eye(n), np.zeros((n, m_in * N))
    C, D = np.zeros((m_out * N, n)), np.zeros((m_out * N, m_in * N))
    for k, (Ak, Bk, Ck, Dk) in enumerate(ticks):
        rows, cols = slice(k * m_out, (k + 1) * m_out), slice(k * m_in, (k + 1) * m_in)
        C[rows], D[rows] = Ck @ P, Ck @ Q
        D[rows, cols] += Dk
        P, Q = Ak @ P, Ak @ Q
        Q[:, cols] += Bk
    return P, Q, C, D


def _sampled_mimo(design: Design, ctrl, q1: float, pts, *, skew, omega, scaled
                  ) -> MimoDiskMargins:
    """mimo_disk_margins of a sampled design: its sampled closed loop per base tick
    (the one wiring sampled, as Design.margins), from the points' disturbances to
    their controller sides; lifted over the period when it is periodic."""
    from qarm_ctrl.analysis.sampled import _estimation
    from qarm_ctrl.controller.loops import sampled_wiring
    from qarm_ctrl.controller.wiring import closed_loop_wiring

    digital = design.digital
    est, samp = _estimation(ctrl, digital, design.sensors, design.estimators)
    sw = sampled_wiring(closed_loop_wiring(ctrl, plant="linear", q1=q1, **est), digital,
                        **samp)
    loops = sw.tick_loops()
    outs = [controller_side(p, loops[0].outputs) for p in pts]
    ins = [f"{p}_dis" for p in pts]
    ticks = []
    for lp in loops:
        sub = lp.select(outs, ins)
        ticks.append(tuple(np.asarray(x, float) for x in (sub.A, sub.B, sub.C, sub.D)))
    N, m = len(ticks), len(pts)
    label = (f"{design.name}, {design.controller}, derivative on the "
             f"{ctrl.config.derivative}, q1 = {math.degrees(q1):.0f} deg, sampled at "
             f"{1.0 / sw.dt:g} Hz")
    if N == 1:
        A, B, C, D = ticks[0]
        return _mimo(A, B, C, D + np.eye(m), points=pts, label=label, skew=skew,
                     omega=omega, scaled=scaled, loop_builder=None, dt=sw.dt,
                     note="discrete-time loop at the base period; alpha_mu (slycot) not "
                          "computed for a sampled loop")
    A, B, C, D = _lift_mimo(ticks)
    channels = tuple(f"{p}@{k}" for k in range(N) for p in pts)
    return _mimo(A, B, C, D + np.eye(m * N), points=channels,
                 label=f"{label}, periodic over {N} ticks (lifted)", skew=skew,
                 omega=omega, scaled=scaled, loop_builder=None, dt=N * sw.dt,
                 note=(f"periodic loop lifted over {N} base ticks: each point's "
                       "disturbance at each tick of the period is a channel; the "
                       "unstructured and D-scaled alphas bound every perturbation in "
                       "the disk at each channel; the loop-at-a-time alphas are of one "
                       "channel (one tick of the period) alone; alpha_mu not computed"))


def mimo_disk_margins(
    L: control.StateSpace | control.TransferFunction | None = None,
    *,
    params: QuadArmParams | None = None,
    gains: ControllerGains | str = "paper-hover",
    controller: str = "dob",
    config: ControllerConfig | None = None,
    q1: float = -math.pi / 2,
    points: Sequence[str] = PLANT_INPUT_POINTS,
    skew: float = 0.0,
    omega=None,
    scaled: bool = True,
    design: Design | None = None,
) -> MimoDiskMargins:
    r"""Disk margin of several loops broken at once (the plant input by default).

    Parameters
    ----------
    L : control.StateSpace or control.TransferFunction, optional
        A square loop transfer (negative feedback, :math:`S = (I + L)^{-1}`) to
        analyse instead of the vehicle.  Then the vehicle arguments are ignored.
    params, gains, config, q1
        As for :func:`margin_survey` (one gain set, one arm angle).
    controller : str
        Controller variant.
    points : sequence of str
        Analysis points broken simultaneously; :data:`PLANT_INPUT_POINTS`
        (``T, tau_x, tau_y, tau_z``) by default, any of
        :data:`~qarm_ctrl.controller.loops.ANALYSIS_POINTS`.  With every point closed
        the map from the disturbances at the points to the plant sides is the
        multiloop sensitivity :math:`S = I + G`, :math:`G = u_c \leftarrow d`.
    skew : float
        Disk skew :math:`\sigma` (0: balanced).
    omega : array_like, optional
        Frequencies [rad/s] instead of the automatic grid (docs/analysis.md §14).
    scaled : bool
        Compute the D-scaled bound (a few hundred small SVDs per frequency near the
        peak).
    design : Design, optional
        Its vehicle, gains, variant and configuration instead of ``params, gains,
        controller, config``; with a sampled ``[digital]`` table the margins are of its
        sampled loop (docs/analysis.md §18.5): one rate, the discrete-time
        :math:`S(e^{j\omega T})` up to :math:`\pi/T`; periodic (a slower position group
        or the estimators), the loop lifted over its period, every point's disturbance
        at each base tick of the period a channel of its own (``"tau_x@0"``, ...), whose
        unstructured and D-scaled bounds hold for any perturbation in the disk at each
        channel (constant or periodic over the period).

    Returns
    -------
    MimoDiskMargins
        ``alpha_unstructured`` and ``alpha_scaled`` always (slycot-free);
        ``alpha_mu`` from python-control's ``disk_margins``, slycot, where installed,
        else ``None`` with the reason in ``note``.

    Raises
    ------
    ValueError
        For a non-square or ill-posed ``L``, an unknown point or variant, repeated
        points, or a non-finite skew or arm angle.

    Examples
    --------
    A decoupled loop: the multiloop margin is the worst single loop's.

    >>> L1, L2 = control.tf(4, [1, 2, 0]), control.tf(2, [1, 1])
    >>> r = mimo_disk_margins(control.append(control.ss(L1), control.ss(L2)))
    >>> siso = [allmargin(L).disk_margin for L in (L1, L2)]
    >>> bool(np.isclose(r.alpha_unstructured, min(siso), rtol=1e-9))
    True
    """
    skew = float(skew)
    if not math.isfinite(skew):
        raise ValueError(f"skew = {skew!r}: must be finite")
    if L is not None:
        if not isinstance(L, control.StateSpace | control.TransferFunction):
            raise ValueError(f"L: must be a control.StateSpace or TransferFunction; "
                             f"got {type(L).__name__}")
        Ls = control.ss(L)
        if Ls.ninputs != Ls.noutputs:
            raise ValueError(f"L must be square; got {Ls.noutputs} x {Ls.ninputs}")
        if Ls.isdtime(strict=True):
            raise ValueError("L must be continuous-time")
        m = Ls.ninputs
        A, B, C, D = (np.asarray(x, float) for x in (Ls.A, Ls.B, Ls.C, Ls.D))
        E = np.eye(m) + D
        if abs(np.linalg.det(E)) < 1e-12:
            raise ValueError("I + L(inf) is singular: the feedback loop is ill-posed")
        Ei = np.linalg.inv(E)
        # S = (I + L)^-1: u = d - y, y = L u.
        return _mimo(A - B @ Ei @ C, B @ Ei, -Ei @ C, Ei, points=tuple(f"u{k}" for k in
                     range(m)), label="user loop", skew=skew, omega=omega, scaled=scaled,
                     loop_builder=lambda: Ls,
                     extra=np.abs(np.linalg.eigvals(A)) if A.shape[0] else ())
    pts = _choices(points, tuple(ANALYSIS_POINTS), "points")
    if len(set(pts)) != len(pts):
        raise ValueError(f"points = {points!r}: each point at most once")
    if controller not in VARIANTS:
        raise ValueError(f"controller = {controller!r}: must be one of {', '.join(VARIANTS)}")
    q1 = float(q1)
    if not math.isfinite(q1):
        raise ValueError(f"q1 = {q1!r}: must be a finite arm angle [rad]")
    if design is not None:
        if not isinstance(design, Design):
            raise ValueError(f"design = {design!r}: must be a Design")
        if design.controller == "mpc":
            raise ValueError("design.controller = 'mpc': mimo_disk_margins analyses the "
                             "cascade's wiring; the MPC's loops are qarm_ctrl.mpc's")
        ctrl = design.controller_blocks()
        label_g, controller = design.name, design.controller
        if design.digital.sampled:
            return _sampled_mimo(design, ctrl, q1, pts, skew=skew, omega=omega,
                                 scaled=scaled)
    else:
        label_g, g = _gains(gains, 0)
        ctrl = paper_controller(params, g, variant=controller, config=config)
    cl = closed_loop(ctrl=ctrl, q1=q1)
    ins = [cl.input_labels.index(f"{p}_dis") for p in pts]
    outs = [cl.output_labels.index(controller_side(p, cl.output_labels)) for p in pts]
    A = np.asarray(cl.A, float)
    B = np.asarray(cl.B, float)[:, ins]
    C = np.asarray(cl.C, float)[outs]
    D = np.asarray(cl.D, float)[np.ix_(outs, ins)]
    m = len(pts)

    def loop_builder():
        # L = -G (I + G)^-1 from G = u_c <- d (only for slycot's disk_margins).
        G = control.ss(A, B, C, D)
        return control.feedback(-G, control.ss([], [], [], np.eye(m)), sign=1)

    label = (f"{label_g}, {controller}, derivative on the {ctrl.config.derivative}, "
             f"q1 = {math.degrees(q1):.0f} deg")
    return _mimo(A, B, C, D + np.eye(m), points=pts, label=label, skew=skew, omega=omega,
                 scaled=scaled, loop_builder=loop_builder)
