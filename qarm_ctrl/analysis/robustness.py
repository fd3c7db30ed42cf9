r"""Robustness maps of one attitude axis with the paper's PID and disturbance observer.

:func:`axis_loop` builds one attitude axis (rigid plant on a true inertia
:math:`J = \rho J_n`, the axis's PID, the disturbance observer on :math:`J_n`, an input
delay) from the controller blocks; :func:`robustness_map` evaluates its stability and
margins over a grid of inertia ratio, Q bandwidth, Q order, delay and sample time
(:class:`RobustnessMap`).

See docs/analysis.md, section '16. The single-axis robustness map: loop, delay,
sampling (`robustness.py`)'; the results are in section '8. Observer robustness'.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from math import comb
from typing import Any, Literal

import control
import numpy as np

from qarm_ctrl.controller.blocks import (
    ControllerConfig,
    attitude_pid,
    connect,
    disturbance_observer,
)
from qarm_ctrl.linear.transfer import AXES, q_filter, transfer_functions
from qarm_ctrl.params import ControllerGains, QuadArmParams, gains_preset

__all__ = ["AxisLoop", "RobustnessMap", "axis_loop", "robustness_map"]

_ANGLE = {"roll": "phi", "pitch": "theta", "yaw": "psi"}
_RATE = {"roll": "wx", "pitch": "wy", "yaw": "wz"}
_TORQUE = {"roll": "tau_x", "pitch": "tau_y", "yaw": "tau_z"}
_BANDWIDTH = {"roll": "g_1", "pitch": "g_2", "yaw": "g_3"}
_NOMINAL = {"roll": "I_x", "pitch": "I_y", "yaw": "I_z"}

#: Gain margins above this (40 dB) are not resolved for delayed loops.
GM_RESOLVED = 100.0
_REAL_ROOT = 1e-6          # |Im x| <= this |x|: a real root of a crossover polynomial
_STABLE_TOL = 1e-9         # |Re p| <= this * spectral radius: marginal
_CHUNK = 2048              # rows per chunk of the sampled-data (rows x frequency) arrays
_CELLS = 2_000_000         # complex numbers per chunk of the continuous (rows x frequency)
_N_LOG = 480               # log-spaced frequencies per row (60 a decade over 8 decades)
_PHASE_STEP = 0.2          # rad of delay phase per grid step


# --------------------------------------------------------------------------------------
# The axis: gains read from the blocks, checked against them
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Axis:
    axis: str
    loop: str
    kp: float
    ki: float
    kd: float
    J_n: float
    tau_f: float | None        # derivative filter (derivative="error"), None otherwise
    measurement: str
    relative_degree: int | None
    bandwidth: float           # the gains' g for this axis
    gains: ControllerGains
    config: ControllerConfig
    params: QuadArmParams


def _axis_pid_block(gains: ControllerGains, config: ControllerConfig,
                    axis: str) -> control.StateSpace:
    """The axis's rows and states of :func:`attitude_pid` (its realisation is block diagonal)."""
    pid = attitude_pid(gains, config)
    k = AXES.index(axis)
    suffix = _ANGLE[axis]
    mine = [i for i, s in enumerate(pid.state_labels) if s in (f"int_e{suffix}",
                                                                f"dfilt_{suffix}")]
    other = [i for i in range(pid.nstates) if i not in mine]
    cols = [k, 3 + k, 6 + k]
    other_in = [j for j in range(9) if j not in cols]
    A, B, C, D = (np.asarray(m, dtype=float) for m in (pid.A, pid.B, pid.C, pid.D))
    coupled = (np.any(A[np.ix_(mine, other)]) or np.any(A[np.ix_(other, mine)])
               or np.any(B[np.ix_(mine, other_in)]) or np.any(C[np.ix_([k], other)])
               or np.any(D[np.ix_([k], other_in)]))
    if coupled:
        raise RuntimeError("attitude_pid is no longer block diagonal per axis; "
                           "the single-axis analysis does not apply")
    return control.ss(A[np.ix_(mine, mine)], B[np.ix_(mine, cols)], C[np.ix_([k], mine)],
                      D[np.ix_([k], cols)], inputs=[pid.input_labels[j] for j in cols],
                      outputs=[pid.output_labels[k]],
                      states=[pid.state_labels[i] for i in mine], name=f"pid_{axis}")


def _setup(axis: str, params, gains, config, loop: str) -> _Axis:
    if axis not in AXES:
        raise ValueError(f"axis = {axis!r}: must be one of {', '.join(AXES)}")
    if loop not in ("pid+dob", "dob"):
        raise ValueError(f"loop = {loop!r}: must be 'pid+dob' (the axis) or 'dob' "
                         "(the observer loop alone)")
    params = params or QuadArmParams()
    gains = gains or gains_preset("paper-hover")
    config = config or ControllerConfig()
    suffix = _ANGLE[axis]
    kp, ki, kd = (float(getattr(gains, f"{g}_{suffix}")) for g in ("kp", "ki", "kd"))
    # One definition: the map's formulas assume the block's feedback part is
    # -(kp + ki/s) on the angle and -kd on the rate.  Check it on the block itself.
    blk = _axis_pid_block(gains, config, axis)
    for w in (0.37, 2.9, 41.0):
        resp = np.asarray(blk(1j * w)).reshape(-1)
        want = np.array([-(kp + ki / (1j * w)), -kd])
        if not np.allclose(resp[1:], want, rtol=1e-10, atol=1e-12 * (1 + abs(kp + kd))):
            raise RuntimeError("attitude_pid's feedback part is not kp + ki/s + kd s on "
                               "(angle, rate); the robustness formulas do not apply")
    if config.nominal_inertia is not None:
        J_n = float(config.nominal_inertia[AXES.index(axis)])
    else:
        J_n = float(getattr(params, _NOMINAL[axis]))
    if loop == "dob" and config.observer_measurement != "rate":
        raise ValueError("loop='dob' (the observer loop alone on J s w = u + d) needs "
                         "ControllerConfig(observer_measurement='rate')")
    tau_f = config.derivative_filter if (config.derivative == "error" and loop != "dob") \
        else None
    return _Axis(axis, loop, kp, ki, kd, J_n, tau_f, config.observer_measurement,
                 config.q_relative_degree, float(getattr(gains, _BANDWIDTH[axis])),
                 gains, config, params)


def _relative_degree(ax: _Axis, order: int) -> int:
    r = order if ax.relative_degree is None else ax.relative_degree
    q_filter(1.0, order, r)                                   # validates order and r
    disturbance_observer(q_filter(1.0, order, r), ax.J_n, axis=ax.axis,
                         measurement=ax.measurement)          # validates properness
    return r


# --------------------------------------------------------------------------------------
# Batched polynomials: ascending coefficients, shape (rows, degree + 1)
# --------------------------------------------------------------------------------------
def _pmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    batch = np.broadcast_shapes(a.shape[:-1], b.shape[:-1])
    out = np.zeros(batch + (a.shape[-1] + b.shape[-1] - 1,))
    for j in range(b.shape[-1]):
        out[..., j:j + a.shape[-1]] += a * b[..., j:j + 1]
    return out


def _padd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    n = max(a.shape[-1], b.shape[-1])

    def pad(p):
        return np.concatenate([p, np.zeros(p.shape[:-1] + (n - p.shape[-1],))], axis=-1)

    return pad(a) + pad(b)


def _shift(p: np.ndarray, k: int) -> np.ndarray:
    """p(s) * s^k."""
    return np.concatenate([np.zeros(p.shape[:-1] + (k,)), p], axis=-1)


def _pder(p: np.ndarray) -> np.ndarray:
    if p.shape[-1] == 1:
        return np.zeros_like(p)
    return p[..., 1:] * np.arange(1, p.shape[-1])


def _pval(p: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Horner, pointwise: p (..., m) at s (...) -> (...)."""
    acc = np.zeros(np.broadcast_shapes(p.shape[:-1], s.shape), dtype=complex)
    for k in range(p.shape[-1] - 1, -1, -1):
        acc = acc * s + p[..., k]
    return acc


def _peval(p: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Horner on a grid: p (rows, m) at s (rows, F) -> (rows, F)."""
    return _pval(p[:, None, :], s)


def _jw_split(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Even and odd parts of p(jw) as real polynomials in x = w^2: p(jw) = E + j w O."""
    return _in_x(p, odd=False), _in_x(p, odd=True)


def _jw_val(E: np.ndarray, O: np.ndarray, w: np.ndarray) -> np.ndarray:
    """p(jw), pointwise: E, O (..., m) at w (...), in real arithmetic."""
    x = w * w
    e = np.zeros(np.broadcast_shapes(E.shape[:-1], w.shape))
    for k in range(E.shape[-1] - 1, -1, -1):
        e = e * x + E[..., k]
    o = np.zeros_like(e)
    for k in range(O.shape[-1] - 1, -1, -1):
        o = o * x + O[..., k]
    return e + 1j * (w * o)


def _mirror_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a(s) b(-s)."""
    return _pmul(a, b * (-1.0) ** np.arange(b.shape[-1]))


def _in_x(c: np.ndarray, odd: bool) -> np.ndarray:
    """Real polynomial in x = w^2 of the even (odd, divided by w) part of c(jw)."""
    start = 1 if odd else 0
    even = c[:, start::2]
    m = np.arange(even.shape[-1])
    return even * (-1.0) ** m


def _roots(p: np.ndarray) -> np.ndarray:
    """Roots of each row (batched companion eigenvalues, scaled variable).

    Columns that are zero in every row are dropped; a row whose leading coefficient
    vanishes gets roots at (numerical) infinity, which the callers ignore.
    """
    p = np.asarray(p, dtype=float)
    rows = p.shape[0]
    while p.shape[-1] > 1 and not np.any(p[:, -1]):
        p = p[:, :-1]
    n = p.shape[-1] - 1
    if n == 0:
        return np.empty((rows, 0), dtype=complex)
    # Strip roots at the origin common to every row (exact zeros), scale s -> rho s.
    lead = p[:, -1].copy()
    lead[lead == 0] = np.finfo(float).tiny
    nz = p != 0
    low = np.argmax(nz, axis=1)
    c0 = np.abs(p[np.arange(rows), low])
    rho = np.where(n > low, (c0 / np.abs(lead)) ** (1.0 / np.maximum(n - low, 1)), 1.0)
    rho = np.where(np.isfinite(rho) & (rho > 0), rho, 1.0)
    q = p * rho[:, None] ** np.arange(n + 1)
    q = q / q[:, -1:]
    comp = np.zeros((rows, n, n))
    comp[:, 0, :] = -q[:, n - 1::-1]
    if n > 1:
        comp[:, 1:, :-1] = np.eye(n - 1)
    with np.errstate(all="ignore"):
        r = np.linalg.eigvals(np.nan_to_num(comp, nan=0.0, posinf=1e300, neginf=-1e300))
    return r * rho[:, None]


def _positive_real(r: np.ndarray) -> np.ndarray:
    """Positive real roots (NaN elsewhere), shape kept."""
    ok = (np.abs(r.imag) <= _REAL_ROOT * np.abs(r)) & (r.real > 0) & np.isfinite(r)
    return np.where(ok, r.real, np.nan)


def _q_coeffs(g: np.ndarray, n: int, r: int) -> tuple[np.ndarray, np.ndarray]:
    """Ascending coefficients of :func:`q_filter`'s numerator and denominator."""
    k = np.arange(n + 1)
    binom = np.array([comb(n, i) for i in k], dtype=float)
    dq = binom * g[:, None] ** (n - k)
    nq = np.where(k <= n - r, dq, 0.0)
    return nq, dq


def _check_q(n: int, r: int) -> None:
    """The vectorised Q is q_filter's (one definition)."""
    g = 1.7
    Q = q_filter(g, n, r)
    nq, dq = _q_coeffs(np.array([g]), n, r)
    num = np.trim_zeros(np.asarray(Q.num[0][0], float), "f")[::-1]
    den = np.asarray(Q.den[0][0], float)[::-1]
    if not (np.allclose(nq[0, :num.size], num, rtol=1e-12) and not np.any(nq[0, num.size:])
            and np.allclose(dq[0], den, rtol=1e-12)):
        raise RuntimeError("q_filter changed; the vectorised Q coefficients are stale")


# --------------------------------------------------------------------------------------
# Batched realisations
# --------------------------------------------------------------------------------------
def _ocf(nums: list[np.ndarray], den: np.ndarray):
    """Observer canonical form of [num_j / den], den monic ascending (rows, n + 1).

    Balanced by the diagonal similarity diag(rho^-(n-1), ..., rho^-1, 1), rho the root
    scale of den, so that every entry is O(rho) rather than O(rho^n) (a binomial Q of
    bandwidth g has a_0 = g^n).
    """
    rows, n = den.shape[0], den.shape[1] - 1
    m = len(nums)
    A = np.zeros((rows, n, n))
    B = np.zeros((rows, n, m))
    D = np.zeros((rows, 1, m))
    C = np.zeros((rows, 1, n))
    k = np.arange(n)
    if n:
        rho = np.max(np.abs(den[:, :n]) ** (1.0 / (n - k)), axis=1)
        rho = np.where(rho > 0, rho, 1.0)
        sc = rho[:, None] ** -(n - 1 - k)[None, :]          # s_i
        A[:, 1:, :-1] = np.eye(n - 1) * (sc[:, 1:, None] / sc[:, None, :-1])
        A[:, :, -1] = -den[:, :n] * sc
        C[:, 0, -1] = 1.0
    for j, num in enumerate(nums):
        if num.shape[-1] > n + 1 and np.any(num[:, n + 1:]):
            raise ValueError("improper transfer function")
        num = np.concatenate([num, np.zeros((rows, max(0, n + 1 - num.shape[-1])))],
                             axis=-1)[:, :n + 1]
        D[:, 0, j] = num[:, n]
        if n:
            B[:, :, j] = (num[:, :n] - num[:, n:n + 1] * den[:, :n]) * sc
    return A, B, C, D


def _controller(ax: _Axis, g: np.ndarray, n: int, r: int):
    """Batched controller (measurements -> tau_cmd), internal tau_cmd loop closed.

    ``pid+dob``: states (PID integral, observer), inputs (angle, rate).
    ``dob``: the observer loop alone, input the rate, reduced by the integrator on
    tau_des that it cannot excite (see docs/analysis.md §16.5, check 1).
    """
    nq, dq = _q_coeffs(g, n, r)
    rows = g.shape[0]
    if ax.loop == "dob":
        # K(s) = -J_n n_Q / ((d_Q - n_Q)/s): d_Q - n_Q has no constant term.
        h = (dq - nq)[:, 1:]
        A, B, C, D = _ocf([-ax.J_n * nq], h)
        return A, B, C, D
    k = 1 if ax.measurement == "rate" else 2
    Ao, Bo, Co, Do = _ocf([ax.J_n * _shift(nq, k), -nq], dq)
    by, bu = Bo[:, :, 0:1], Bo[:, :, 1:2]
    dy, du = Do[:, 0, 0], Do[:, 0, 1]
    My = np.array([0.0, 1.0]) if ax.measurement == "rate" else np.array([1.0, 0.0])
    scale = 1.0 / (1.0 + du)
    Ck = np.concatenate([np.full((rows, 1, 1), ax.ki), -Co], axis=2) * scale[:, None, None]
    Dk = (np.array([-ax.kp, -ax.kd])[None, None, :]
          - dy[:, None, None] * My[None, None, :]) * scale[:, None, None]
    nk = n + 1
    Ak = np.zeros((rows, nk, nk))
    Ak[:, 1:, 1:] = Ao
    Ak[:, 1:, :] += bu @ Ck
    Bk = np.zeros((rows, nk, 2))
    Bk[:, 0, 0] = -1.0                                    # integral of e = -angle
    Bk[:, 1:, :] = by * My[None, None, :] + bu @ Dk
    return Ak, Bk, Ck, Dk


def _loop_polys(ax: _Axis, J: np.ndarray, g: np.ndarray, n: int, r: int):
    """N, D of L = N/D (ascending), rows matching J and g."""
    nq, dq = _q_coeffs(g, n, r)
    if ax.loop == "dob":
        return ax.J_n * nq, J[:, None] * (dq - nq)
    pid = np.array([ax.ki, ax.kp, ax.kd])[None, :]
    N = _padd(_pmul(np.broadcast_to(pid, dq.shape[:1] + (3,)), dq),
              ax.J_n * _shift(nq, 3))
    D = J[:, None] * _shift(dq - nq, 3)
    return N, D


def _plant_dim(ax: _Axis) -> int:
    return 1 if ax.loop == "dob" else 2


def _continuous_closed_loop(ax: _Axis, J: np.ndarray, Ak, Bk, Ck, Dk) -> np.ndarray:
    rows = J.shape[0]
    p = _plant_dim(ax)
    Ap = np.zeros((rows, p, p))
    if p == 2:
        Ap[:, 0, 1] = 1.0
    Bp = np.zeros((rows, p, 1))
    Bp[:, -1, 0] = 1.0 / J
    nk = Ak.shape[-1]
    A = np.zeros((rows, p + nk, p + nk))
    A[:, :p, :p] = Ap + Bp @ Dk
    A[:, :p, p:] = Bp @ Ck
    A[:, p:, :p] = Bk
    A[:, p:, p:] = Ak
    return A


# --------------------------------------------------------------------------------------
# Crossovers
# --------------------------------------------------------------------------------------
def _gain_crossovers(N: np.ndarray, D: np.ndarray):
    """All gain crossovers (rows, K): frequency, L there, and crossing direction.

    Positive real roots of F(x) = |D(j w)|^2 - |N(j w)|^2 in x = w^2, polished by
    Newton on ln|L(j w)| in ln w.  ``direction`` is +1 where |L| decreases through 1
    (a delay makes roots cross to the right there), -1 where it increases.
    """
    F = _in_x(_padd(_mirror_product(D, D), -_mirror_product(N, N)), odd=False)
    x = _positive_real(_roots(F))
    w = np.sqrt(x)
    dN, dD = _pder(N), _pder(D)
    for _ in range(6):
        s = 1j * np.nan_to_num(w, nan=1.0)
        n_, d_ = _peval(N, s), _peval(D, s)
        f = np.log(np.abs(n_)) - np.log(np.abs(d_))
        fp = np.real(1j * _peval(dN, s) / n_) - np.real(1j * _peval(dD, s) / d_)
        step = f / (fp * np.nan_to_num(w, nan=1.0))       # Newton in u = ln w
        w = w * np.exp(-np.clip(step, -0.5, 0.5))
    s = 1j * np.nan_to_num(w, nan=1.0)
    n_, d_ = _peval(N, s), _peval(D, s)
    fp = np.real(1j * _peval(dN, s) / n_) - np.real(1j * _peval(dD, s) / d_)
    L = np.where(np.isnan(w), np.nan, n_ / d_)
    direction = np.where(np.isnan(w), 0, np.where(fp < 0, 1, -1))
    # Merge duplicates (a double root of F split by round-off).
    w = _dedupe_rows(w)
    L = np.where(np.isnan(w), np.nan, L)
    direction = np.where(np.isnan(w), 0, direction)
    return w, L, direction


def _dedupe_rows(w: np.ndarray) -> np.ndarray:
    if w.shape[1] < 2:
        return w
    order = np.argsort(np.where(np.isnan(w), np.inf, w), axis=1)
    ws = np.take_along_axis(w, order, axis=1)
    dup = np.zeros_like(ws, dtype=bool)
    dup[:, 1:] = np.abs(ws[:, 1:] - ws[:, :-1]) <= 1e-9 * np.abs(ws[:, 1:])
    ws[dup] = np.nan
    out = np.empty_like(w)
    np.put_along_axis(out, order, ws, axis=1)
    return out


def _phase_crossovers_poly(N: np.ndarray, D: np.ndarray):
    """Delay-free phase crossovers (negative real axis), (rows, K): w and L."""
    c = _in_x(_mirror_product(N, D), odd=True)            # Im(N(jw) D(-jw)) / w
    x = _positive_real(_roots(c))
    w = np.sqrt(x)
    dN, dD = _pder(N), _pder(D)
    for _ in range(6):                                    # Newton on arg(-L) in ln w
        s = 1j * np.nan_to_num(w, nan=1.0)
        n_, d_ = _peval(N, s), _peval(D, s)
        a = np.angle(-n_ / d_)
        ap = np.imag(1j * _peval(dN, s) / n_) - np.imag(1j * _peval(dD, s) / d_)
        a = np.where(np.abs(a) > math.pi / 2, 0.0, a)     # positive real axis: leave
        w = w * np.exp(-np.clip(a / (ap * np.nan_to_num(w, nan=1.0)), -0.5, 0.5))
    s = 1j * np.nan_to_num(w, nan=1.0)
    L = _peval(N, s) / _peval(D, s)
    neg = np.real(L) < 0
    w = np.where(neg & np.isfinite(w), w, np.nan)
    return _dedupe_rows(w), np.where(neg, L, np.nan)


def _wrap_pm(phase: np.ndarray) -> np.ndarray:
    """180 deg + phase, wrapped to (-180, 180] [deg]."""
    pm = np.degrees(phase) + 180.0
    return 180.0 - np.mod(180.0 - pm, 360.0)


def _binding_pm(pm: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.where(np.isnan(pm), np.inf, np.abs(pm))
    i = np.argmin(a, axis=1) if pm.shape[1] else np.zeros(pm.shape[0], dtype=int)
    if pm.shape[1] == 0:
        return np.full(pm.shape[0], np.inf), np.full(pm.shape[0], np.nan)
    rows = np.arange(pm.shape[0])
    none = np.isinf(a[rows, i])
    return (np.where(none, np.inf, pm[rows, i]), np.where(none, np.nan, w[rows, i]))


def _gm_bounds(gm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lower, upper, binding) from per-row candidate margins (NaN = none)."""
    with np.errstate(invalid="ignore"):
        up = np.where(gm > 1, gm, np.inf).min(axis=1, initial=np.inf)
        lo = np.where(gm < 1, gm, 0.0).max(axis=1, initial=0.0)
    with np.errstate(divide="ignore"):
        bind = np.where(np.abs(np.log(up)) <= np.abs(np.log(lo)), up, lo)
    return lo, up, bind


def _bisect(f, lo: np.ndarray, hi: np.ndarray, iters: int = 40) -> np.ndarray:
    """Vectorised Illinois (safeguarded regula falsi) in ln w on brackets of f's sign change.

    Converges superlinearly on smooth f; 40 steps bound the worst case.
    """
    ua, ub = np.log(lo), np.log(hi)
    fa, fb = f(lo), f(hi)
    for _ in range(iters):
        width = np.abs(ub - ua)
        if not np.any(width > 1e-14 * np.maximum(1.0, np.abs(ub))):
            break
        denom = fb - fa
        with np.errstate(divide="ignore", invalid="ignore"):
            uc = np.where(denom != 0, (ua * fb - ub * fa) / denom, 0.5 * (ua + ub))
        bad = ~np.isfinite(uc) | (uc <= np.minimum(ua, ub)) | (uc >= np.maximum(ua, ub))
        uc = np.where(bad, 0.5 * (ua + ub), uc)
        fc = f(np.exp(uc))
        cross = np.sign(fc) != np.sign(fb)
        ua, fa = np.where(cross, ub, ua), np.where(cross, fb, 0.5 * fa)
        ub, fb = uc, fc
    return np.exp(ub)


def _grid_phase_crossings(ev, rows: np.ndarray, w: np.ndarray, Lw: np.ndarray, keep=None):
    """Crossings of the negative real axis on a grid, refined: (row, w, L)."""
    a = np.angle(-Lw)
    # a sign change of arg(-L) by less than 90 deg: through the negative real axis
    # (the grid turns the phase by far less per step), not through the +-180 deg wrap
    change = (np.sign(a[:, 1:]) != np.sign(a[:, :-1])) & (np.abs(a[:, 1:] - a[:, :-1]) < np.pi / 2)
    if keep is not None:
        change &= keep
    ri, ci = np.nonzero(change)
    if ri.size == 0:
        return ri, np.empty(0), np.empty(0, complex)
    lo, hi = w[ri, ci], w[ri, ci + 1]
    sel = rows[ri]
    wc = _bisect(lambda x: np.angle(-ev(sel, x)), lo, hi)
    return ri, wc, ev(sel, wc)


def _grid_gain_crossings(ev, rows: np.ndarray, w: np.ndarray, Lw: np.ndarray):
    """Gain crossovers on a grid, refined: (row, w, L, direction)."""
    f = np.log(np.abs(Lw))
    change = np.sign(f[:, 1:]) != np.sign(f[:, :-1])
    ri, ci = np.nonzero(change)
    if ri.size == 0:
        return ri, np.empty(0), np.empty(0, complex), np.empty(0, int)
    lo, hi = w[ri, ci], w[ri, ci + 1]
    sel = rows[ri]
    direction = np.where(f[ri, ci] > 0, 1, -1)            # |L| decreasing: destabilising
    wc = _bisect(lambda x: np.log(np.abs(ev(sel, x))), lo, hi)
    return ri, wc, ev(sel, wc), direction


def _per_row(n_rows: int, ri: np.ndarray, values: np.ndarray, fill=np.nan) -> np.ndarray:
    """Scatter crossings (row index, value) into a padded (rows, K) array."""
    if ri.size == 0:
        return np.full((n_rows, 0), fill, dtype=values.dtype)
    order = np.argsort(ri, kind="stable")
    ri, values = ri[order], values[order]
    counts = np.bincount(ri, minlength=n_rows)
    K = int(counts.max())
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    col = np.arange(ri.size) - start[ri]
    out = np.full((n_rows, K), fill, dtype=values.dtype)
    out[ri, col] = values
    return out


# --------------------------------------------------------------------------------------
# The continuous-time engine
# --------------------------------------------------------------------------------------
def _scales(N: np.ndarray, D: np.ndarray, wgc: np.ndarray):
    """Per-row (slowest, fastest) characteristic frequency of L."""
    feats = [np.abs(_roots(N)), np.abs(_roots(D)), wgc]
    f = np.concatenate(feats, axis=1)
    big = np.nanmax(np.where(np.isfinite(f), f, np.nan), axis=1, initial=1e-300)
    f = np.where((f > 1e-9 * big[:, None]) & np.isfinite(f) & (f < 1e12 * big[:, None]),
                 f, np.nan)
    lo = np.nanmin(f, axis=1, initial=np.inf)
    hi = np.nanmax(f, axis=1, initial=0.0)
    lo = np.where(np.isfinite(lo), lo, 1.0)
    hi = np.where(hi > 0, hi, 1.0)
    return lo, np.maximum(hi, lo)


def _row_grid(lo: np.ndarray, hi: np.ndarray, delay: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-row frequencies, and the top of the phase-resolved range (inf: all of it)."""
    t = np.linspace(0.0, 1.0, _N_LOG)
    a, b = np.log(lo / 100.0), np.log(hi * 100.0)
    w = np.exp(a[:, None] + (b - a)[:, None] * t[None, :])
    top = np.full(lo.shape, np.inf)
    if delay > 0:
        # Linear part: the delay turns the phase by _PHASE_STEP per step, from the low
        # end to one and a fifth turns past the top of the dynamics (beyond which |L|
        # only falls, so the first crossing there bounds every later gain margin).
        top = 10.0 * hi + 2.4 * math.pi / delay
        n_lin = max(16, math.ceil(float(np.max(top)) * delay / _PHASE_STEP))
        lin = np.linspace(0.0, 1.0, n_lin + 1)[1:][None, :] * top[:, None]
        w = np.sort(np.concatenate([w, lin], axis=1), axis=1)
    return w, top


def _tail_gain(N: np.ndarray, D: np.ndarray) -> np.ndarray:
    """lim w|L(jw)| as w -> inf (0 for relative degree >= 2)."""
    degN = N.shape[1] - 1 - np.argmax(N[:, ::-1] != 0, axis=1)
    degD = D.shape[1] - 1 - np.argmax(D[:, ::-1] != 0, axis=1)
    rows = np.arange(N.shape[0])
    lim = np.abs(N[rows, degN] / D[rows, degD])
    return np.where(degD - degN == 1, lim, 0.0)


def _continuous_block(ax: _Axis, J: np.ndarray, g: np.ndarray, n: int, r: int,
                      delays: np.ndarray) -> dict:
    """Every quantity for rows (J, g) of one Q order, every delay (last axis)."""
    rows = J.shape[0]
    nd = delays.size
    Ak, Bk, Ck, Dk = _controller(ax, g, n, r)
    A = _continuous_closed_loop(ax, J, Ak, Bk, Ck, Dk)
    lam = np.linalg.eigvals(A)
    radius = np.max(np.abs(lam), axis=1)
    tol = _STABLE_TOL * np.maximum(radius, 1e-300)
    re = lam.real
    z0 = np.sum(re > tol[:, None], axis=1)
    marginal = np.sum(np.abs(re) <= tol[:, None], axis=1)
    max_re = re.max(axis=1)
    if ax.tau_f is not None:
        max_re = np.maximum(max_re, -1.0 / ax.tau_f)

    N, D = _loop_polys(ax, J, g, n, r)
    wgc, Lgc, direc = _gain_crossovers(N, D)
    lo, hi = _scales(N, D, wgc)
    tail = _tail_gain(N, D)
    EN, ON = _jw_split(N)
    ED, OD = _jw_split(D)

    def ev(sel, x, tau):
        return _jw_val(EN[sel], ON[sel], x) / _jw_val(ED[sel], OD[sel], x) * np.exp(-1j * x * tau)

    out = {k: np.full((rows, nd), np.nan) for k in _FIELDS if k != "stable"}
    out["stable"] = np.zeros((rows, nd), dtype=bool)

    # -- phase and delay margins, exact stability by crossing counting ------------
    phase0 = np.angle(Lgc)
    theta = np.mod(np.radians(_wrap_pm(phase0)), 2 * math.pi)   # delay phase of crossing 0
    for j, tau in enumerate(delays):
        pm = _wrap_pm(phase0 - wgc * tau)
        pmb, wb = _binding_pm(pm, wgc)
        with np.errstate(invalid="ignore"):
            count = np.where(wgc * tau > theta,
                             np.floor((wgc * tau - theta) / (2 * math.pi)) + 1, 0)
        z = z0 + 2 * np.sum(direc * np.nan_to_num(count), axis=1).astype(int)
        if np.any(z < 0):   # a stabilising crossing with no root to move: lost crossover
            warnings.warn(f"{int(np.sum(z < 0))} grid point(s) with an inconsistent "
                          f"crossing count at delay {tau:g} s; reported unstable",
                          RuntimeWarning, stacklevel=3)
        stable = (marginal == 0) & (z == 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            extra = np.where(direc > 0, np.mod(np.radians(pm), 2 * math.pi) / wgc, np.inf)
        dm = np.min(np.where(np.isnan(extra), np.inf, extra), axis=1, initial=np.inf)
        out["stable"][:, j] = stable
        out["delay_margin"][:, j] = np.where(stable, dm, 0.0)
        out["phase_margin"][:, j] = pmb
        out["crossover_frequency"][:, j] = wb
        out["max_real_pole"][:, j] = max_re if tau == 0 else np.nan

    # -- gain margins and the small-gain bound: (rows x frequency) arrays -----------
    gm = {}
    if np.any(delays == 0):
        wpc, Lpc = _phase_crossovers_poly(N, D)
        with np.errstate(divide="ignore", invalid="ignore"):
            gm0 = np.where(np.isnan(wpc), np.nan, 1.0 / np.abs(Lpc))
    tau_max = float(np.max(delays))
    sg = np.full((rows, nd), np.nan)
    crossings = {j: ([], []) for j in range(nd)}
    # rows per chunk: keep the (rows x frequency) arrays near _CELLS complex numbers
    n_freq = _N_LOG + (math.ceil(float(np.max(10 * hi)) * tau_max / _PHASE_STEP) + 80
                       if tau_max else 0)
    chunk = max(8, _CELLS // n_freq)
    for start in range(0, rows, chunk):
        idx = np.arange(start, min(rows, start + chunk))
        w, top = _row_grid(lo[idx], hi[idx], tau_max)
        L0 = _jw_val(EN[idx][:, None, :], ON[idx][:, None, :], w) / _jw_val(
            ED[idx][:, None, :], OD[idx][:, None, :], w)
        for j, tau in enumerate(delays):
            tau = float(tau)
            Lw = L0 * np.exp(-1j * w * tau) if tau else L0
            evj = lambda sel, x, tau=tau: ev(sel, x, tau)  # noqa: E731
            if tau:
                # only brackets where the margin could be <= GM_RESOLVED
                near = np.abs(Lw) >= 0.9 / GM_RESOLVED
                keep = (near[:, 1:] | near[:, :-1]) & (w[:, 1:] <= top[:, None])
                ri, wc, Lc = _grid_phase_crossings(evj, idx, w, Lw, keep)
                g_ = 1.0 / np.abs(Lc)
                ok = g_ <= GM_RESOLVED
                crossings[j][0].append(idx[ri[ok]])
                crossings[j][1].append(g_[ok])
            # small-gain delay bound: 1 / sup w|T(jw)|, T = L/(1 + L)
            wT = w * np.abs(Lw / (1.0 + Lw))
            k = np.argmax(wT, axis=1)
            peak = np.maximum(_refine_peak(evj, idx, w, k), tail[idx])
            with np.errstate(divide="ignore"):
                sg[idx, j] = np.where(peak > 0, 1.0 / peak, np.inf)
    for j, tau in enumerate(delays):
        if tau == 0:
            gm[j] = gm0
        else:
            ri = np.concatenate(crossings[j][0])
            gm[j] = _per_row(rows, ri, np.concatenate(crossings[j][1]))
        glo, gup, gb = _gm_bounds(gm[j])
        out["gain_margin"][:, j] = gb
        out["gain_margin_lower"][:, j] = glo
        out["gain_margin_upper"][:, j] = gup
        out["small_gain_delay"][:, j] = np.where(out["stable"][:, j], sg[:, j], np.nan)
    return out


def _refine_peak(ev, idx: np.ndarray, w: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Golden-section refinement of max w|T| on the grid cells either side of index k."""
    rows = np.arange(w.shape[0])
    a = np.log(w[rows, np.maximum(k - 1, 0)])
    b = np.log(w[rows, np.minimum(k + 1, w.shape[1] - 1)])

    def f(u):
        x = np.exp(u)
        L = ev(idx, x)
        return x * np.abs(L / (1.0 + L))

    gr = (math.sqrt(5) - 1) / 2
    c, d = b - gr * (b - a), a + gr * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(30):
        left = fc > fd                     # the maximum is in [a, d]
        a, b = np.where(left, a, c), np.where(left, d, b)
        c_new = np.where(left, b - gr * (b - a), d)
        d_new = np.where(left, c, a + gr * (b - a))
        f_new = f(np.where(left, c_new, d_new))
        fc, fd = np.where(left, f_new, fd), np.where(left, fc, f_new)
        c, d = c_new, d_new
    return np.maximum(np.maximum(fc, fd), f(np.log(w[rows, k])))


# --------------------------------------------------------------------------------------
# The sampled-data engine
# --------------------------------------------------------------------------------------
def _expm1(M: np.ndarray) -> np.ndarray:
    """Batched :math:`e^M - I`, accurate for small M (the ZOH of a sampled controller sits
    near the identity): Taylor series of degree 18 after scaling to 1-norm <= 1/2, then
    squaring as :math:`F \\leftarrow F^2 + 2F` (the scaling is shared by the batch)."""
    norm = float(np.max(np.sum(np.abs(M), axis=-2), initial=0.0))
    sq = max(0, math.ceil(math.log2(norm)) + 1) if norm > 0 else 0
    X = M / 2.0 ** sq
    F = X.copy()
    term = X
    for k in range(2, 19):
        term = term @ X / k
        F = F + term
    for _ in range(sq):
        F = F @ F + 2.0 * F
    return F


def _zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Batched ZOH from [[A, B], [0, 0]] T (valid for singular A): (Phi - I, Gamma)."""
    rows, n, m = B.shape
    M = np.zeros((rows, n + m, n + m))
    M[:, :n, :n] = A
    M[:, :n, n:] = B
    F = _expm1(M * T)
    return F[:, :n, :n], F[:, :n, n:]


def _transfer_polys(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray):
    """C (zI - A)^-1 B + D as polynomials (Faddeev-LeVerrier, batched, ascending):
    numerators (rows, n + 1, inputs) and the monic denominator det(zI - A) (rows, n + 1).
    Used for the small (n <= 4) discrete controllers only, in the variable
    :math:`\\delta = z - 1` (A = Phi - I), where the poles do not cluster at z = 1."""
    rows, n, _ = A.shape
    c = np.zeros((rows, n + 1))
    c[:, n] = 1.0
    num = np.zeros((rows, n + 1, B.shape[-1]))
    Mk = np.zeros_like(A)
    eye = np.eye(n)
    for k in range(1, n + 1):
        Mk = A @ Mk + c[:, n - k + 1, None, None] * eye
        num[:, n - k, :] = (C @ Mk @ B)[:, 0, :]
        c[:, n - k] = -np.trace(A @ Mk, axis1=1, axis2=2) / k
    num = num + D[:, 0, None, :] * c[:, :, None]
    return num, c


def _split_delay(tau: float, T: float) -> tuple[int, float]:
    d = math.floor(tau / T + 1e-9)
    eps = tau - d * T
    if eps <= 1e-9 * T:
        eps = 0.0
    return d, eps


def _plant_zoh(p: int, T: float, eps: float):
    """Phi, Gamma0, Gamma1 of the ZOH plant (J = 1) with a fractional input delay eps."""
    if p == 1:
        return np.eye(1), np.array([[T - eps]]), np.array([[eps]])
    h = T - eps
    Phi = np.array([[1.0, T], [0.0, 1.0]])
    G0 = np.array([[h * h / 2], [h]])
    G1 = np.array([[eps * eps / 2 + h * eps], [eps]])
    return Phi, G0, G1


def _discrete_closed_loop(ax: _Axis, J: np.ndarray, Phk, Gk, Ck, Dk, T: float,
                          tau: float) -> np.ndarray:
    rows = J.shape[0]
    p = _plant_dim(ax)
    nk = Phk.shape[-1]
    d, eps = _split_delay(tau, T)
    Phi, G0, G1 = _plant_zoh(p, T, eps)
    nb = d + (1 if eps > 0 else 0)
    S = p + nk + nb
    A = np.zeros((rows, S, S))
    urow = np.zeros((rows, 1, S))                     # u_k as a function of the state
    urow[:, :, :p] = Dk
    urow[:, :, p:p + nk] = Ck
    invJ = (1.0 / J)[:, None, None]
    A[:, :p, :p] = Phi
    buf = p + nk                                      # w_j = u_{k-1-j} at buf + j
    if d == 0:
        A[:, :p, :] += (G0[None] * invJ) @ urow
    else:
        A[:, :p, buf + d - 1] += G0[:, 0] * invJ[:, :, 0]
    if eps > 0:
        A[:, :p, buf + d] += G1[:, 0] * invJ[:, :, 0]
    A[:, p:p + nk, :p] = Gk
    A[:, p:p + nk, p:p + nk] = Phk
    if nb:
        A[:, buf, :] = urow[:, 0, :]
        for j in range(1, nb):
            A[:, buf + j, buf + j - 1] = 1.0
    return A


def _discrete_block(ax: _Axis, J: np.ndarray, g: np.ndarray, n: int, r: int, T: float,
                    delays: np.ndarray, computation_delay: bool) -> dict:
    rows = J.shape[0]
    nd = delays.size
    p = _plant_dim(ax)
    # The controller depends on g only: discretise once per distinct bandwidth.
    gu, inv = np.unique(g, return_inverse=True)
    Ak, Bk, Ck, Dk = _controller(ax, gu, n, r)
    dPhk, Gk = _zoh(Ak, Bk, T)                          # Phi - I and Gamma
    Phk = dPhk + np.eye(dPhk.shape[-1])
    filt = math.exp(-T / ax.tau_f) if ax.tau_f is not None else 0.0

    # Common frequency grid (0, pi/T]: log part from well below the slowest dynamics,
    # plus a linear part for the delay's phase.
    Nc, Dc = _loop_polys(ax, J, g, n, r)
    lo_c, _ = _scales(Nc, Dc, _gain_crossovers(Nc, Dc)[0])
    wN = math.pi / T
    w_lo = min(float(np.min(lo_c)) / 100.0, wN / 1e4)
    w = np.unique(np.concatenate([np.geomspace(w_lo, wN, 2 * _N_LOG),
                                  np.linspace(wN / 400, wN, 400)]))

    out = {k: np.full((rows, nd), np.nan) for k in
           ("delay_margin", "phase_margin", "gain_margin", "gain_margin_lower",
            "gain_margin_upper", "crossover_frequency", "small_gain_delay",
            "max_real_pole", "max_abs_pole")}
    out["stable"] = np.zeros((rows, nd), dtype=bool)
    knum, kden = _transfer_polys(dPhk, Gk, Ck, Dk)      # K_d in delta = z - 1

    def k_resp(gi, dz):
        """K_d (1 x p) for controller indices gi (any shape) at delta = z - 1."""
        den = _pval(kden[gi], dz)
        return np.stack([_pval(knum[gi][..., i], dz) for i in range(p)], axis=-1) \
            / den[..., None]

    def unit_circle(x):
        """z = exp(j x T) and z - 1 without cancellation."""
        return np.exp(1j * x * T), np.expm1(1j * x * T)

    for j, tau0 in enumerate(delays):
        tau = float(tau0) + (T if computation_delay else 0.0)
        d, eps = _split_delay(tau, T)
        Phi, G0, G1 = _plant_zoh(p, T, eps)

        def plant_resp(z, dz, d=d, G0=G0, G1=G1):
            """(zI - Phi)^-1 (G0 + G1/z) z^-d for J = 1, shape z.shape + (p,)."""
            v = G0[:, 0] + G1[:, 0] / z[..., None]
            if p == 1:
                h = v / dz[..., None]
            else:
                zm = dz[..., None]
                h = np.stack([v[..., 0] / zm[..., 0] + T * v[..., 1] / zm[..., 0] ** 2,
                              v[..., 1] / zm[..., 0]], axis=-1)
            return h * z[..., None] ** (-d)

        A = _discrete_closed_loop(ax, J, Phk[inv], Gk[inv], Ck[inv], Dk[inv], T, tau)
        lam = np.abs(np.linalg.eigvals(A))
        mx = np.maximum(lam.max(axis=1), filt)
        stable = mx < 1.0 - _STABLE_TOL
        out["max_abs_pole"][:, j] = mx
        out["stable"][:, j] = stable

        zg, dzg = unit_circle(w)
        L1 = -np.sum(k_resp(np.arange(gu.size)[:, None] * np.ones(w.size, int),
                            np.broadcast_to(dzg, (gu.size, w.size)))
                     * plant_resp(zg, dzg)[None], axis=-1)     # (n_gu, F), J = 1

        def ev(sel, x):
            z, dz = unit_circle(x)
            gi = np.broadcast_to(inv[sel], z.shape)
            return -np.sum(k_resp(gi, dz) * plant_resp(z, dz), axis=-1) / np.broadcast_to(
                J[sel], z.shape)

        gc_r, gc_w, gc_L, gc_d, pc_r, pc_g = [], [], [], [], [], []
        for start in range(0, rows, _CHUNK):
            idx = np.arange(start, min(rows, start + _CHUNK))
            Lw = L1[inv[idx]] / J[idx, None]
            ww = np.broadcast_to(w, Lw.shape)
            ri, wc, Lc, dc = _grid_gain_crossings(ev, idx, ww, Lw)
            gc_r.append(idx[ri])
            gc_w.append(wc)
            gc_L.append(Lc)
            gc_d.append(dc)
            ri, wp, Lp = _grid_phase_crossings(ev, idx, ww, Lw)
            gmv = 1.0 / np.abs(Lp)
            # the Nyquist end z = -1, where L_d is real
            end = np.real(Lw[:, -1]) < 0
            pc_r += [idx[ri], idx[end]]
            pc_g += [gmv, 1.0 / np.abs(Lw[end, -1])]
        ri = np.concatenate(gc_r)
        wgc = _per_row(rows, ri, np.concatenate(gc_w))
        Lgc = _per_row(rows, ri, np.concatenate(gc_L).astype(complex), fill=np.nan + 0j)
        dgc = _per_row(rows, ri, np.concatenate(gc_d).astype(float), fill=0.0)
        pm = _wrap_pm(np.angle(Lgc))
        pmb, wb = _binding_pm(pm, wgc)
        extra = np.where(dgc > 0, np.mod(np.radians(pm), 2 * math.pi) / wgc, np.inf)
        dm = np.min(np.where(np.isnan(extra), np.inf, extra), axis=1, initial=np.inf)
        gm = _per_row(rows, np.concatenate(pc_r), np.concatenate(pc_g))
        glo, gup, gb = _gm_bounds(gm)
        out["delay_margin"][:, j] = np.where(stable, dm, 0.0)
        out["phase_margin"][:, j] = pmb
        out["crossover_frequency"][:, j] = wb
        out["gain_margin"][:, j] = gb
        out["gain_margin_lower"][:, j] = glo
        out["gain_margin_upper"][:, j] = gup
    return out


# --------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------
def _frozen(a) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


_FIELDS = ("stable", "delay_margin", "phase_margin", "gain_margin", "gain_margin_lower",
           "gain_margin_upper", "crossover_frequency", "small_gain_delay", "max_real_pole",
           "max_abs_pole")


@dataclass(frozen=True)
class RobustnessMap:
    r"""Stability and margins of one attitude axis over a parameter grid.

    Every result array has shape ``(n_ratio, n_bandwidth, n_q_order, n_delay,
    n_sample_time)`` and is read-only.  Definitions are in docs/analysis.md §16.

    Attributes
    ----------
    axis : str
    loop : {"pid+dob", "dob"}
        The axis loop, or the observer loop alone.
    ratios : ndarray, shape (n_ratio,)
        Inertia ratios :math:`J/J_n` [-].
    bandwidths : ndarray, shape (n_bandwidth,)
        Q bandwidths :math:`g` [rad/s].
    q_orders : tuple of int
    delays : ndarray, shape (n_delay,)
        Input delays :math:`\tau_d` [s].
    sample_times : tuple of (float or None)
        ``None``: continuous time.
    computation_delay : bool
        One sample of computation delay in the sampled loops.
    nominal_inertia : float
        :math:`J_n` [kg m^2].
    gains : ControllerGains
    config : ControllerConfig
    params : QuadArmParams
        The vehicle the map was computed for (:math:`J_n` comes from it unless
        ``config.nominal_inertia`` gives it); :meth:`nominal_point` uses it.
    stable : ndarray of bool
        Closed loop asymptotically stable (exact, delay included).
    delay_margin : ndarray
        Smallest extra input delay [s] that destabilises; 0 if unstable, inf if none.
    phase_margin : ndarray
        Binding phase margin [deg] in (-180, 180] (closest to 0); inf if no crossover.
    gain_margin : ndarray
        Binding gain margin [-] (the closer to 1 in dB of ``gain_margin_lower`` and
        ``gain_margin_upper``).
    gain_margin_lower, gain_margin_upper : ndarray
        Largest margin below 1 (0 if none), smallest above 1 (inf if none) [-].
    crossover_frequency : ndarray
        Gain crossover of the binding phase margin [rad/s].
    small_gain_delay : ndarray
        Small-gain bound on the extra delay, :math:`1/\sup\omega|T|` [s]
        (continuous stable loops; NaN otherwise).
    max_real_pole : ndarray
        Largest real part of the closed-loop poles [1/s] (continuous, delay-free;
        NaN otherwise).
    max_abs_pole : ndarray
        Largest modulus of the discrete closed-loop poles [-] (sampled; NaN otherwise).
    design : object or None
        The design the map was computed for, when it was computed from one (``None``
        otherwise).
    """

    axis: str
    loop: str
    ratios: np.ndarray
    bandwidths: np.ndarray
    q_orders: tuple
    delays: np.ndarray
    sample_times: tuple
    computation_delay: bool
    nominal_inertia: float
    gains: ControllerGains
    config: ControllerConfig
    params: QuadArmParams
    stable: np.ndarray
    delay_margin: np.ndarray
    phase_margin: np.ndarray
    gain_margin: np.ndarray
    gain_margin_lower: np.ndarray
    gain_margin_upper: np.ndarray
    crossover_frequency: np.ndarray
    small_gain_delay: np.ndarray
    max_real_pole: np.ndarray
    max_abs_pole: np.ndarray
    design: Any = None

    @property
    def shape(self) -> tuple[int, ...]:
        """``(n_ratio, n_bandwidth, n_q_order, n_delay, n_sample_time)``."""
        return self.stable.shape

    @property
    def size(self) -> int:
        """Number of grid points."""
        return int(self.stable.size)

    def _where(self, q_order, delay, sample_time) -> tuple[int, int, int]:
        io = 0 if q_order is None else self.q_orders.index(q_order)
        idl = 0 if delay is None else int(np.argmin(np.abs(self.delays - delay)))
        if sample_time is None and None in self.sample_times:
            it = self.sample_times.index(None)
        elif sample_time is None:
            it = 0
        else:
            ts = [np.inf if t is None else t for t in self.sample_times]
            it = int(np.argmin(np.abs(np.array(ts) - sample_time)))
        return io, idl, it

    def sel(self, name: str, *, q_order: int | None = None, delay: float | None = None,
            sample_time: float | None = None) -> np.ndarray:
        """One result, shape ``(n_ratio, n_bandwidth)``, at a Q order, delay, sample time.

        Defaults: the first Q order and delay, continuous time if on the grid.

        Parameters
        ----------
        name : str
            The result: ``"stable"``, ``"delay_margin"``, ``"phase_margin"``,
            ``"gain_margin"``, ``"gain_margin_lower"``, ``"gain_margin_upper"``,
            ``"crossover_frequency"``, ``"small_gain_delay"``, ``"max_real_pole"`` or
            ``"max_abs_pole"`` (the attributes of the same name).
        q_order : int, optional
            Order of Q, one of :attr:`q_orders` (the first by default).
        delay : float, optional
            Input delay :math:`\\tau_d` [s]; the nearest of :attr:`delays` is taken (the
            first by default).
        sample_time : float, optional
            Sample time [s]; the nearest sampled entry of :attr:`sample_times` is taken.
            By default continuous time if the grid has it, else the first entry.

        Raises
        ------
        ValueError
            If ``name`` is not a result or ``q_order`` is not on the grid.
        """
        if name not in _FIELDS:
            raise ValueError(f"name = {name!r}: must be one of {', '.join(_FIELDS)}")
        io, idl, it = self._where(q_order, delay, sample_time)
        return getattr(self, name)[:, :, io, idl, it]

    def nominal_point(self) -> tuple[float, float]:
        r"""``(J/J_n, g)``: where the vehicle of :attr:`params` sits on the map.

        :math:`J` is its inertia about the system centre of mass with the arm hanging
        (:func:`~qarm_ctrl.linear.transfer.transfer_functions` of :attr:`params`),
        :math:`J_n` the map's :attr:`nominal_inertia`, :math:`g` [rad/s] the observer
        bandwidth of the axis in :attr:`gains` (Table 3's :math:`g_1, g_2, g_3` for
        the paper's gains).

        Examples
        --------
        >>> m = robustness_map("pitch", ratios=[1.0], bandwidths=[3.0])
        >>> tuple(round(v, 4) for v in m.nominal_point())    # Table 2's vehicle
        (1.1985, 3.0)
        """
        J = float(transfer_functions(self.params).inertia[self.axis])
        return J / self.nominal_inertia, float(getattr(self.gains, _BANDWIDTH[self.axis]))

    def stable_ratio_range(self, bandwidth: float, **where) -> tuple[float, float]:
        """Smallest and largest grid ratio that is stable at the grid bandwidth nearest
        ``bandwidth`` (NaN, NaN if none).

        Parameters
        ----------
        bandwidth : float
            Q bandwidth :math:`g` [rad/s]; the grid bandwidth nearest it on a log scale
            is used.
        **where
            ``q_order``, ``delay``, ``sample_time``: the slice, as for :meth:`sel`.

        Returns
        -------
        low, high : float
            Inertia ratios :math:`J/J_n` [-].
        """
        ib = int(np.argmin(np.abs(np.log(self.bandwidths / bandwidth))))
        ok = self.sel("stable", **where)[:, ib]
        if not ok.any():
            return math.nan, math.nan
        return float(self.ratios[ok].min()), float(self.ratios[ok].max())

    def summary(self) -> str:
        """A plain-text overview: stable share and margin ranges per slice."""
        lines = [f"robustness map: {self.axis} axis, loop {self.loop}, J_n = "
                 f"{self.nominal_inertia:g} kg m^2, ratios {self.ratios.min():g}-"
                 f"{self.ratios.max():g} ({self.ratios.size}), bandwidths "
                 f"{self.bandwidths.min():g}-{self.bandwidths.max():g} rad/s "
                 f"({self.bandwidths.size}), derivative {self.config.derivative}, "
                 f"observer on {self.config.observer_measurement}"]
        for io, n in enumerate(self.q_orders):
            for idl, tau in enumerate(self.delays):
                for it, T in enumerate(self.sample_times):
                    st = self.stable[:, :, io, idl, it]
                    dm = self.delay_margin[:, :, io, idl, it][st]
                    pm = self.phase_margin[:, :, io, idl, it][st]
                    where = "continuous" if T is None else f"T_s = {T:g} s"
                    lines.append(
                        f"  Q order {n}, delay {tau:g} s, {where}: stable {st.mean():6.1%}"
                        + (f"; DM {dm.min():.4g}-{dm.max():.4g} s, PM {pm.min():.4g}-"
                           f"{pm.max():.4g} deg" if st.any() else ""))
        return "\n".join(lines)


@dataclass(frozen=True)
class AxisLoop:
    """One axis's loop as python-control blocks (the reference construction).

    Attributes
    ----------
    loop : control.StateSpace
        :math:`L` at the plant input, input ``u`` (torque into the plant) to output
        ``-tau_cmd`` (negative-feedback convention); discrete with the sample time if
        sampled (delay, when whole samples, and computation delay included).
        A continuous delay is *not* in it: see :attr:`delay` and :meth:`response`.
    closed_loop : control.StateSpace
        Reference angle to (angle, rate, tau_cmd), delay-free (with the delay's whole
        samples if sampled).  For ``loop="dob"``: disturbance torque ``d`` to rate.
    controller : control.StateSpace
        PID (axis rows) and observer interconnected: measurements to ``tau_cmd``.
    plant : control.StateSpace
    axis, loop_kind : str
    inertia, nominal_inertia : float
        :math:`J, J_n` [kg m^2].
    bandwidth : float
        [rad/s].
    q_order, q_relative_degree : int
    delay : float
        Continuous input delay [s] (``e^{-s tau}``, applied by :meth:`response`).
    sample_time : float or None
    """

    loop: control.StateSpace
    closed_loop: control.StateSpace
    controller: control.StateSpace
    plant: control.StateSpace
    axis: str
    loop_kind: str
    inertia: float
    nominal_inertia: float
    bandwidth: float
    q_order: int
    q_relative_degree: int
    delay: float
    sample_time: float | None

    def response(self, omega) -> np.ndarray:
        """:math:`L(j\\omega)e^{-j\\omega\\tau}` (continuous) or :math:`L_d(e^{j\\omega T_s})`."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        resp = np.asarray(self.loop(np.exp(1j * w * self.sample_time)
                                    if self.sample_time else 1j * w)).reshape(-1)
        if not self.sample_time:
            resp = resp * np.exp(-1j * w * self.delay)
        return resp


# --------------------------------------------------------------------------------------
# Public functions
# --------------------------------------------------------------------------------------
def _positive(x, what: str) -> float:
    v = float(x)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{what} = {x!r}: must be a finite number > 0")
    return v


def _vector(values, what: str, *, allow_zero: bool = False) -> np.ndarray:
    a = np.atleast_1d(np.asarray(values, dtype=float))
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{what}: must be a non-empty 1-D sequence")
    bad = ~np.isfinite(a) | ((a < 0) if allow_zero else (a <= 0))
    if bad.any():
        rule = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{what}: every value must be finite and {rule}; got {a[bad][0]!r}")
    return a


def axis_loop(axis: str = "pitch", *, params: QuadArmParams | None = None,
              gains: ControllerGains | None = None, config: ControllerConfig | None = None,
              ratio: float = 1.0, bandwidth: float | None = None, q_order: int | None = None,
              delay: float = 0.0, sample_time: float | None = None,
              computation_delay: bool = False,
              loop: Literal["pid+dob", "dob"] = "pid+dob") -> AxisLoop:
    r"""One axis's loop at the plant input, built from the controller blocks.

    Parameters
    ----------
    axis : {"roll", "pitch", "yaw"}
    params, gains, config
        Defaults: the paper's parameters, ``gains_preset("paper-hover")`` (Table 3),
        ``ControllerConfig()``.
    ratio : float
        :math:`J/J_n` [-]; the plant is :math:`1/(\rho J_n s^2)`.
    bandwidth : float, optional
        Q bandwidth :math:`g` [rad/s]; the gains' ``g_1, g_2, g_3`` by default.
    q_order : int, optional
        ``config.q_order`` by default (relative degree ``config.q_relative_degree``).
    delay : float
        Input delay [s]; continuous: kept exact (:meth:`AxisLoop.response`); sampled:
        must be a whole number of samples (folded in as :math:`z^{-k}`).
    sample_time : float, optional
        Controller discretised with ZOH (``control.c2d``), plant with ZOH.
    computation_delay : bool
        One extra sample of delay (sampled loops).
    loop : {"pid+dob", "dob"}
        The axis, or the observer loop alone on :math:`J s\omega = u + d` (rate
        observer, :math:`\tau_{des} = 0`).

    Returns
    -------
    AxisLoop

    Examples
    --------
    >>> ax = axis_loop("pitch", ratio=1.0)
    >>> bool(np.all(control.poles(ax.closed_loop).real < 0))
    True
    >>> L = axis_loop("pitch", ratio=1.2)
    >>> L.loop.nstates    # plant 2, PID integral and derivative filter 2, observer 1
    5
    """
    ax = _setup(axis, params, gains, config, loop)
    rho = _positive(ratio, "ratio")
    g = ax.bandwidth if bandwidth is None else _positive(bandwidth, "bandwidth")
    n = ax.config.q_order if q_order is None else int(q_order)
    r = _relative_degree(ax, n)
    tau = float(delay)
    if not (math.isfinite(tau) and tau >= 0):
        raise ValueError(f"delay = {delay!r}: must be finite and >= 0 [s]")
    J = rho * ax.J_n
    angle, rate, torque = _ANGLE[axis], _RATE[axis], _TORQUE[axis]
    cmd, des, hat = f"{torque}_cmd", f"{torque}_des", f"{torque}_hat"
    dob = disturbance_observer(q_filter(g, n, r), ax.J_n, axis=axis,
                               measurement=ax.measurement)
    if loop == "dob":
        neg = control.ss([], [], [], [[-1.0]], inputs=[hat], outputs=[cmd], name="minus")
        controller = connect([dob, neg], inputs=[rate], outputs=[cmd], name="controller")
        plant = control.ss([[0.0]], [[1.0 / J, 1.0 / J]], [[1.0]], [[0.0, 0.0]],
                           inputs=["u", "d"], outputs=[rate], name="plant")
        meas = [rate]
        ref = "d"
    else:
        pid = _axis_pid_block(ax.gains, ax.config, axis)
        total = control.summing_junction(inputs=[des, f"-{hat}"], output=cmd, name="sum")
        controller = connect([pid, dob, total], inputs=[f"{angle}_d", angle, rate],
                             outputs=[cmd], name="controller")
        plant = control.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0 / J]], np.eye(2),
                           np.zeros((2, 1)), inputs=["u"], outputs=[angle, rate],
                           name="plant")
        meas = [angle, rate]
        ref = f"{angle}_d"
    ctrl = controller
    plant_used = plant
    blocks_extra = []
    u_in = "u"
    if sample_time is not None:
        T = _positive(sample_time, "sample_time")
        d, eps = _split_delay(tau + (T if computation_delay else 0.0), T)
        if eps:
            raise ValueError("axis_loop: a sampled loop's delay must be a whole number of "
                             "samples (robustness_map handles fractional delays)")
        ctrl = control.c2d(controller, T, "zoh")
        plant_used = control.c2d(plant, T, "zoh")
        if d:
            zd = control.ss(control.tf([1.0], [1.0] + [0.0] * d, dt=T))
            blocks_extra.append(control.ss(zd.A, zd.B, zd.C, zd.D, dt=T, inputs=["u_cmd"],
                                           outputs=["u_del"], name="delay"))
            u_in = "u_cmd"
        tau_cont = 0.0
    else:
        if computation_delay:
            raise ValueError("computation_delay needs a sample_time")
        tau_cont = tau
    ctrl = control.ss(ctrl.A, ctrl.B, ctrl.C, ctrl.D, dt=ctrl.dt, inputs=ctrl.input_labels,
                      outputs=ctrl.output_labels, name="controller")
    # open loop at the plant input: u (into the delay / plant) -> -tau_cmd
    if blocks_extra:
        plant_in = control.ss(plant_used.A, plant_used.B, plant_used.C, plant_used.D,
                              dt=plant_used.dt, inputs=["u_del"] + plant.input_labels[1:],
                              outputs=plant.output_labels, name="plant")
    else:
        plant_in = plant_used
    ol = connect([ctrl, plant_in] + blocks_extra,
                 inputs=[u_in] + ([ref] if loop != "dob" else []) + plant.input_labels[1:],
                 outputs=[cmd], name="open_loop")
    L = -control.ss(ol)[0, 0]
    L = control.ss(L.A, L.B, L.C, L.D, dt=L.dt, inputs=["u"], outputs=[f"-{cmd}"], name="L")
    # closed loop: tau_cmd drives the plant (through the delay's whole samples)
    sumc = control.ss([], [], [], [[1.0]], inputs=[cmd], outputs=[u_in], name="wire",
                      dt=ctrl.dt)
    cl_in = [ref]
    cl = control.ss(connect([ctrl, plant_in, sumc] + blocks_extra, inputs=cl_in,
                            outputs=meas + [cmd], name="closed_loop"))
    cl = control.ss(cl.A, cl.B, cl.C, cl.D, dt=cl.dt, inputs=cl_in, outputs=meas + [cmd],
                    name="closed_loop")
    return AxisLoop(L, cl, ctrl, plant_used, axis, loop, J, ax.J_n, g, n, r, tau_cont,
                    sample_time)


def robustness_map(
    axis: str = "pitch",
    *,
    ratios=None,
    bandwidths=None,
    q_orders=(1,),
    delays=(0.0,),
    sample_times=None,
    computation_delay: bool | None = None,
    params: QuadArmParams | None = None,
    gains: ControllerGains | None = None,
    config: ControllerConfig | None = None,
    loop: Literal["pid+dob", "dob"] = "pid+dob",
    design=None,
) -> RobustnessMap:
    r"""Stability, delay, phase and gain margins over a grid of one axis's parameters.

    Parameters
    ----------
    axis : {"roll", "pitch", "yaw"}
    ratios : array_like, optional
        Inertia ratios :math:`J/J_n` [-]; ``np.geomspace(0.2, 5, 41)`` by default.
    bandwidths : array_like, optional
        Q bandwidths [rad/s]; ``np.geomspace(0.3, 300, 41)`` by default.
    q_orders : sequence of int
        Q orders (relative degree ``config.q_relative_degree``, default = order).
    delays : sequence of float
        Input delays :math:`\tau_d \ge 0` [s], exact.
    sample_times : sequence of (float or None), optional
        ``None`` for continuous time; else the controller's sample time [s].  By
        default the design's: its attitude group's period when its ``[digital]`` table
        is sampled (the axis's loop is the attitude group's: a slower position group
        does not enter it), else continuous, ``(None,)``.
    computation_delay : bool, optional
        One sample of computation delay in every sampled loop; by default the
        design's ``digital.computation_delay`` when the sample times are the design's,
        else False.
    params, gains, config
        As for :func:`axis_loop`.
    loop : {"pid+dob", "dob"}
        The axis, or the observer loop alone (analytic check 1 and 2).
    design : Design, optional
        Map this design's axis (its params, gains and config; not with those three).
        The map keeps it (:attr:`RobustnessMap.design`).

    Returns
    -------
    RobustnessMap
        Arrays of shape ``(n_ratio, n_bandwidth, n_q_order, n_delay, n_sample_time)``.

    Notes
    -----
    Continuous and delay-free: closed-loop state matrices stacked over the grid
    (batched ``np.linalg.eigvals``), gain and phase crossovers as the positive real
    roots of polynomials in :math:`\omega^2` (batched companion eigenvalues), the
    small-gain bound from a (grid x frequency) array.  Delays reuse the
    delay-independent gain crossovers (exact crossing counting, docs/analysis.md §16.3); only the
    gain margins of delayed loops need a (grid x frequency) search.  Sampled loops:
    stacked discrete closed-loop matrices, and the frequency response of the controller
    computed once per bandwidth on the unit circle, then scaled by :math:`1/J`.

    Examples
    --------
    >>> m = robustness_map("pitch", ratios=[1.2], bandwidths=[3.0], delays=[0.0, 0.01])
    >>> m.shape
    (1, 1, 1, 2, 1)
    >>> bool(m.delay_margin[0, 0, 0, 0, 0] > m.delay_margin[0, 0, 0, 1, 0])
    True
    >>> m = robustness_map("pitch", ratios=[0.5, 1.0, 2.0], bandwidths=[3.0])
    >>> bool(m.stable.all())
    True
    """
    from qarm_ctrl.design import resolve_design

    params, gains, config = resolve_design(design, params, gains, config)
    digital = getattr(design, "digital", None)
    own = sample_times is None and digital is not None and digital.sampled
    if sample_times is None:
        sample_times = (1.0 / digital.attitude_rate,) if own else (None,)
    if computation_delay is None:
        computation_delay = bool(own and digital.computation_delay)
    ax = _setup(axis, params, gains, config, loop)
    rat = _vector(np.geomspace(0.2, 5, 41) if ratios is None else ratios, "ratios")
    bws = _vector(np.geomspace(0.3, 300, 41) if bandwidths is None else bandwidths,
                  "bandwidths")
    orders = tuple(int(o) for o in q_orders)
    if not orders or any(o != q for o, q in zip(orders, q_orders, strict=True)):
        raise ValueError(f"q_orders = {q_orders!r}: must be a non-empty sequence of integers")
    dls = _vector(delays, "delays", allow_zero=True)
    sts = tuple(None if t is None else _positive(t, "sample_times") for t in sample_times)
    if not sts:
        raise ValueError("sample_times: must be a non-empty sequence (None = continuous)")
    if computation_delay and None in sts and len(sts) == 1:
        raise ValueError("computation_delay needs a sample time")

    nr, nb = rat.size, bws.size
    J = np.repeat(rat * ax.J_n, nb)
    g = np.tile(bws, nr)
    shape = (nr, nb, len(orders), dls.size, len(sts))
    res = {k: np.full(shape, np.nan) for k in _FIELDS}
    res["stable"] = np.zeros(shape, dtype=bool)
    for io, n in enumerate(orders):
        r = _relative_degree(ax, n)
        _check_q(n, r)
        for it, T in enumerate(sts):
            if T is None:
                block = _continuous_block(ax, J, g, n, r, dls)
            else:
                block = _discrete_block(ax, J, g, n, r, T, dls, computation_delay)
            for k in _FIELDS:
                res[k][:, :, io, :, it] = block[k].reshape(nr, nb, dls.size)
    return RobustnessMap(
        axis=axis, loop=loop, ratios=_frozen(rat), bandwidths=_frozen(bws), q_orders=orders,
        delays=_frozen(dls), sample_times=sts, computation_delay=bool(computation_delay),
        nominal_inertia=ax.J_n, gains=ax.gains, config=ax.config, params=ax.params,
        design=design, **{k: _frozen(v) for k, v in res.items()})
