r"""``tune``: the design's free gains against goals, worst case over operating points.

The solver is an epigraph minimax on :func:`scipy.optimize.minimize` (SLSQP), the way
systune frames it: phase 1 minimises :math:`t` subject to every hard goal's normalised
violation :math:`h_i(x) \le t` at every (vehicle, arm angle, point) of the active set;
once :math:`t \le 0` phase 2 minimises :math:`s` subject to the soft goals'
:math:`w_j v_j(x) \le s` and :math:`h_i(x) \le 0`.  Each instance is its own smooth
constraint, so the max over instances -- where the nonsmoothness is -- is handled by
SLSQP's active set.  Gradients are forward differences in scaled variables.  The
active arm angles are the binding ones of a sweep over all of them, re-swept after
each solve.  A result is called tuned only after :func:`~qarm_ctrl.tuning.evaluate.check_goals`
(python-control and ``allmargin``) finds every hard goal met.  See docs/tuning.md §4.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qarm_ctrl.tuning.evaluate import (
    GoalEvaluator,
    GoalValue,
    check_goals,
    vehicles_of,
    worst_records,
)
from qarm_ctrl.tuning.goals import Goal, GoalSet

__all__ = ["FreeVariable", "TuningResult", "tune", "free_variables", "DEFAULT_FREE"]

#: Free keys when none are given: the 18 PID gains and the observer bandwidths.
DEFAULT_FREE = tuple(f"gains.{k}{a}" for a in ("_x", "_y", "_z", "_phi", "_theta", "_psi")
                     for k in ("kp", "ki", "kd")) + ("gains.g_1", "gains.g_2", "gains.g_3")
_DISCRETE = {"config.q_order": (1, 2, 3), "config.derivative": ("error", "measurement"),
             "config.observer_measurement": ("rate", "angle"),
             "config.command_mass": ("total", "quadrotor")}
_CONTINUOUS_CONFIG = ("config.derivative_filter",)
_FD_STEP = 1e-5          # forward differences of the whole evaluation (gradient="fd")
_TANGENT_STEP = 1e-7     # relative step of the block-matrix tangents (gradient="exact")
_UNSTABLE = 1.0          # an unstable loop's margin goals: violation 1 - zeta_min (>= 1)
_HARD_MARGIN = 0.02      # phase 1 stops at t = -margin: every hard goal met with 2 % of its
                         # scale to spare, so the independent check's round-off cannot flip it
_STALL_WINDOW, _STALL_TOL = 5, 1e-3
_SOFT_PHASE_MARGIN = 0.005   # phase 2 keeps every hard goal met with 0.5 % to spare


@dataclass(frozen=True)
class FreeVariable:
    """One free dotted key: continuous in ``[low, high]`` or discrete in ``values``.

    Attributes
    ----------
    key : str
    low, high : float
        Bounds of a continuous key (nan for a discrete one).
    values : tuple
        Allowed values of a discrete key (empty for a continuous one).
    log : bool
        Scaled logarithmically (``low > 0``) or linearly.
    """

    key: str
    low: float = math.nan
    high: float = math.nan
    values: tuple = ()
    log: bool = True

    @property
    def discrete(self) -> bool:
        """Whether the key takes values from a set."""
        return bool(self.values)

    def to_unit(self, v: float) -> float:
        """The value on the solver's scale."""
        return math.log(v) if self.log else (v - self.low) / (self.high - self.low)

    def from_unit(self, x: float) -> float:
        """The value of a solver variable."""
        return math.exp(x) if self.log else self.low + x * (self.high - self.low)

    def unit_bounds(self) -> tuple[float, float]:
        """Bounds on the solver's scale."""
        return (self.to_unit(self.low), self.to_unit(self.high))


def free_variables(design, free: Iterable[str] | None = None,
                   bounds: Mapping[str, Any] | None = None) -> tuple[FreeVariable, ...]:
    """Validate free keys and their bounds.

    Parameters
    ----------
    design : Design
    free : iterable of str, optional
        Dotted keys (:data:`DEFAULT_FREE` by default; the observer bandwidths only for a
        variant with the observer).
    bounds : mapping, optional
        Key -> ``(low, high)`` (continuous) or a list of allowed values (discrete keys:
        ``config.q_order``, ``config.derivative``, ...).  Default: a decade either side of
        the design's value; every allowed value for a discrete key.

    Raises
    ------
    ValueError
        For an unknown or untunable key, a bound with ``low >= high``, a negative bound of
        a gain, a bound for a key that is not free, or a zero value without bounds.
    """
    if free is None:
        free = [k for k in DEFAULT_FREE if "dob" in design.controller or ".g_" not in k]
    free = list(dict.fromkeys(free))
    if not free:
        raise ValueError("free: need at least one free key")
    bounds = dict(bounds or {})
    extra = set(bounds) - set(free)
    if extra:
        raise ValueError(f"bounds: key {sorted(extra)[0]!r} is not a free key")
    out = []
    for key in free:
        design.get(key)               # unknown key: Design's message with a suggestion
        section = key.partition(".")[0]
        if key in _DISCRETE:
            values = tuple(bounds.get(key, _DISCRETE[key]))
            bad = [v for v in values if v not in _DISCRETE[key]]
            if not values or bad:
                raise ValueError(f"bounds[{key!r}]: allowed values are "
                                 f"{', '.join(map(repr, _DISCRETE[key]))}")
            out.append(FreeVariable(key, values=values))
            continue
        if section != "gains" and key not in _CONTINUOUS_CONFIG:
            raise ValueError(f"free key {key!r} cannot be tuned: tunable are 'gains.*', "
                             f"{', '.join(_CONTINUOUS_CONFIG + tuple(_DISCRETE))}")
        v = float(design.get(key))
        if key in bounds:
            b = bounds[key]
            if isinstance(b, str) or len(b) != 2:
                raise ValueError(f"bounds[{key!r}] = {b!r}: must be [low, high]")
            lo, hi = float(b[0]), float(b[1])
        elif v > 0:
            lo, hi = v / 10.0, v * 10.0
        else:
            raise ValueError(f"free key {key!r} is {v:g}: give its bounds (--bound "
                             f"{key}=LOW:HIGH)")
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
            raise ValueError(f"bounds[{key!r}] = ({lo:g}, {hi:g}): need finite low < high")
        if lo < 0:
            raise ValueError(f"bounds[{key!r}]: low = {lo:g} must be >= 0")
        if key.startswith("gains.g_") and lo <= 0:
            raise ValueError(f"bounds[{key!r}]: an observer bandwidth needs low > 0")
        out.append(FreeVariable(key, lo, hi, log=lo > 0))
    return tuple(out)


@dataclass(frozen=True, eq=False)
class TuningResult:
    """What :func:`tune` found, and how it knows.

    Attributes
    ----------
    design : Design
        The tuned design (the start if nothing better was found).
    start : Design
    goals : GoalSet
    free : tuple of FreeVariable
    seed : int
    solver : dict
        Method and settings.
    arm_angles_deg : tuple of float
        Every operating point.
    active_angles_deg : tuple of float
        The arm angles the solver kept (binding in the sweeps, for some vehicle).
    before, after : list of GoalValue
        Fast evaluation at every vehicle and arm angle, start and result.
    check : list of GoalValue or None
        The independent check of the result (python-control, ``allmargin``).
    history : list of dict
        Per solver iteration: phase, iteration, worst hard violation, soft objective,
        elapsed time [s].
    verdict : str
    met : bool
        Every hard goal met on the independent check.
    elapsed : dict
        ``solve`` and ``check`` wall time [s].
    """

    design: Any
    start: Any
    goals: GoalSet
    free: tuple[FreeVariable, ...]
    seed: int
    solver: dict
    arm_angles_deg: tuple[float, ...]
    active_angles_deg: tuple[float, ...]
    before: list
    after: list
    check: list | None
    history: list
    verdict: str
    met: bool
    elapsed: dict = field(default_factory=dict)

    def worst(self, which: str = "after") -> dict[str, GoalValue]:
        """Goal name -> its worst value (``"before"``, ``"after"`` or ``"check"``).

        Parameters
        ----------
        which : {"before", "after", "check"}
        """
        records = getattr(self, which)
        return {} if records is None else worst_records(self.goals, records)

    def binding(self) -> list[tuple[Goal, GoalValue, float]]:
        """Hard goals missed on the check (else on the fast evaluation): (goal, worst
        record, by how much in the goal's unit)."""
        return _binding(self.goals, self.check if self.check is not None else self.after)

    def table(self) -> str:
        """Each goal: requirement, worst value before, after, on the check, verdict."""
        before, after, chk = self.worst("before"), self.worst("after"), self.worst("check")
        lines = [f"{'goal':34s} {'before':>10s} {'after':>10s} {'check':>10s}  where (worst)"]
        for g in self.goals.goals:
            def fmt(r):
                return f"{r.value:10.4g}" if r is not None else f"{'-':>10s}"
            r = chk.get(g.name) or after.get(g.name)
            where = "" if r is None or math.isnan(r.arm_angle_deg) else \
                f"v{r.vehicle} {r.arm_angle_deg:+.0f} deg {r.point}".rstrip()
            # "met" only from the independent check; the fast evaluation alone is
            # "unchecked" (never reported as met: tests/test_tuning.py)
            ok = "" if r is None else ("unchecked" if g.name not in chk
                                       else ("met" if r.met else "MISSED"))
            lines.append(f"{(('' if g.hard else '(soft) ') + g.requirement())[:34]:34s} "
                         f"{fmt(before.get(g.name))} {fmt(after.get(g.name))} "
                         f"{fmt(chk.get(g.name))}  {where} {ok}")
        changed = [(f.key, self.start.get(f.key), self.design.get(f.key)) for f in self.free
                   if self.start.get(f.key) != self.design.get(f.key)]
        lines.append("")
        lines.append("changed: " + (", ".join(f"{k} {_v(a)} -> {_v(b)}" for k, a, b in changed)
                                    or "nothing"))
        lines.append(f"verdict: {self.verdict}")
        return "\n".join(lines)

    def header(self) -> str:
        """The comment block a tuned design file starts with: goals, free keys, solver
        settings, seed, verdict (``#`` lines a design loader ignores)."""
        lines = [f"tuned by qarm-ctrl tune from design {self.start.name!r}, seed {self.seed}",
                 f"verdict: {self.verdict}",
                 "solver: " + ", ".join(f"{k}={v}" for k, v in self.solver.items()),
                 "free: " + ", ".join(
                     f"{f.key} in {list(f.values)}" if f.discrete else
                     f"{f.key} in [{f.low:g}, {f.high:g}]" for f in self.free),
                 f"active arm angles [deg]: {list(self.active_angles_deg)}",
                 "goals (the goals file, as TOML):"]
        lines += ["  " + x if x else "" for x in self.goals.to_toml().splitlines()]
        lines += ["", "result:"] + ["  " + x for x in self.table().splitlines()]
        return "".join(f"# {x}".rstrip() + "\n" for x in lines)

    def write(self, path: str | Path) -> Path:
        """Write the tuned design with :meth:`header` atomically.

        Parameters
        ----------
        path : str or Path
        """
        from qarm_ctrl._io import write_text_atomic

        return write_text_atomic(path, self.header() + "\n" + self.design.to_toml())

    def to_dict(self) -> dict:
        """JSON-ready summary."""
        from qarm_ctrl.requirements import json_safe

        return json_safe({
            "start": self.start.name, "design": self.design.to_dict(), "seed": self.seed,
            "solver": self.solver, "verdict": self.verdict, "met": self.met,
            "free": [dataclasses.asdict(f) for f in self.free],
            "active_angles_deg": list(self.active_angles_deg),
            "goals": self.goals.to_dict(), "history": self.history, "elapsed": self.elapsed,
            "before": [r.to_dict() for r in self.before],
            "after": [r.to_dict() for r in self.after],
            "check": None if self.check is None else [r.to_dict() for r in self.check]})


def _v(x) -> str:
    return f"{x:.4g}" if isinstance(x, float) else repr(x)


# --------------------------------------------------------------------------------------
class _Problem:
    """Hard and soft violation vectors of a candidate on an evaluator, cached."""

    def __init__(self, design, goals: GoalSet, cont: Sequence[FreeVariable],
                 fixed: Mapping[str, Any], evaluator: GoalEvaluator, counter=None,
                 gradient: str = "exact"):
        self.design, self.goals, self.cont, self.fixed = design, goals, tuple(cont), fixed
        self.evaluator = evaluator
        self._cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self.counter = [0] if counter is None else counter    # shared across problems
        self._outer_only: frozenset | None = None
        self._rest_cache: dict = {}
        self._jac_cache: dict = {}
        self.gradient = gradient

    def values_of(self, x: np.ndarray) -> dict[str, Any]:
        out = dict(self.fixed)
        for f, xi in zip(self.cont, x, strict=True):
            out[f.key] = f.from_unit(float(xi))
        return out

    def _build(self, values: Mapping[str, Any]):
        from qarm_ctrl.controller.blocks import paper_controller

        gains = {k.partition(".")[2]: v for k, v in values.items() if k.startswith("gains.")}
        config = {k.partition(".")[2]: v for k, v in values.items() if k.startswith("config.")}
        g = dataclasses.replace(self.design.gains, **gains)
        c = dataclasses.replace(self.design.config, **config)
        return g, c, paper_controller(self.design.params, g, variant=self.design.controller,
                                      config=c)

    def controller(self, values: Mapping[str, Any]):
        """The controller blocks for ``values``.

        The position PID is the only block most gains do not reach: keys that (by a
        probe at the start, :meth:`_probe`) change only it rebuild only it with
        :func:`~qarm_ctrl.controller.blocks.position_pid` (checked there to give
        ``paper_controller``'s block); any other change builds the whole controller.
        """
        from qarm_ctrl.controller.blocks import position_pid

        if self._outer_only is None:
            self._probe(values)
        rest = tuple(sorted((k, v) for k, v in values.items() if k not in self._outer_only))
        base = self._rest_cache.get(rest)
        if base is None:
            g, _, ctrl = self._build(values)
            self._rest_cache = {rest: ctrl}          # keep one: the FD base point
            return ctrl
        gains = dataclasses.replace(base.gains, **{k.partition(".")[2]: v
                                                   for k, v in values.items()
                                                   if k in self._outer_only})
        return dataclasses.replace(base, gains=gains, outer=position_pid(gains))

    def _probe(self, values: Mapping[str, Any]) -> None:
        from qarm_ctrl.controller.blocks import position_pid

        _, _, ref = self._build(values)
        outer_only = set()
        same = _same_system(position_pid(ref.gains), ref.outer)
        for f in self.cont if same else ():
            if not f.key.startswith("gains."):
                continue
            v = dict(values)
            v[f.key] = values[f.key] * 1.1 + 1e-3
            _, _, other = self._build(v)
            if all(_same_system(getattr(other, n), getattr(ref, n))
                   for n in ("command_linear", "inner")):
                outer_only.add(f.key)
        self._outer_only = frozenset(outer_only)

    def raw(self, x: np.ndarray) -> dict[int, np.ndarray]:
        values = self.values_of(x)
        self.counter[0] += 1
        return self.evaluator.values(self.controller(values),
                                     lambda k: values[k] if k in values else self.design.get(k))

    def vectors(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = np.asarray(x, float).tobytes()
        hit = self._cache.get(key)
        if hit is None:
            hit = self._cache[key] = violation_vectors(self.goals, self.raw(x))
            if len(self._cache) > 4096:
                self._cache.clear()
        return hit

    def tangents(self, values: Mapping[str, Any], ctrl) -> list[dict]:
        """Per continuous variable, the derivatives of the controller's LTI blocks'
        matrices in the solver's scale: a forward difference of the block build, 1e-7
        relative in the key's value (the blocks are computed to round-off and nearly
        linear in the gains), chained with ``d value / d x``; a position-PID-only key
        rebuilds only :func:`~qarm_ctrl.controller.blocks.position_pid`."""
        from qarm_ctrl.controller.blocks import position_pid

        base = {s.name: s for s in (ctrl.outer, ctrl.command_linear, ctrl.inner)}
        out = []
        for f in self.cont:
            v = float(values[f.key])
            dvdx = v if f.log else (f.high - f.low)
            eps = _TANGENT_STEP * (abs(v) if v != 0 else (f.high - f.low))
            if f.key in self._outer_only:
                g = dataclasses.replace(ctrl.gains, **{f.key.partition(".")[2]: v + eps})
                other = {"position_pid": position_pid(g)}
            else:
                vals = dict(values)
                vals[f.key] = v + eps
                c2 = self._build(vals)[2]
                other = {s.name: s for s in (c2.outer, c2.command_linear, c2.inner)}
            t = {}
            for name, s2 in other.items():
                s1 = base[name]
                t[name] = tuple((np.asarray(b, float) - np.asarray(a, float)) * (dvdx / eps)
                                for a, b in zip((s1.A, s1.B, s1.C, s1.D),
                                                (s2.A, s2.B, s2.C, s2.D), strict=True))
            out.append(t)
        return out

    def jacobians(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.gradient == "fd":
            return self._fd_jacobians(x)
        key = np.asarray(x, float).tobytes()
        hit = self._jac_cache.get(key)
        if hit is not None:
            return hit
        values = self.values_of(x)
        ctrl = self.controller(values)
        self.counter[0] += 1
        keys = [f.key for f in self.cont]

        def grad(k):
            g = np.zeros(len(keys))
            if k in keys:
                f = self.cont[keys.index(k)]
                g[keys.index(k)] = float(values[k]) if f.log else (f.high - f.low)
            return g

        vals, jac = self.evaluator.values(
            ctrl, lambda k: values[k] if k in values else self.design.get(k),
            tangents=self.tangents(values, ctrl), value_gradient=grad)
        h, s, Jh, Js = violation_jacobians(self.goals, vals, jac)
        self._cache.setdefault(key, (h, s))
        if len(self._jac_cache) > 64:
            self._jac_cache.clear()
        hit = self._jac_cache[key] = (Jh, Js)
        return hit

    def _fd_jacobians(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forward differences of the whole evaluation (the path before exact gradients,
        kept for comparison: ``tune(..., gradient="fd")``)."""
        h0, s0 = self.vectors(x)
        Jh = np.zeros((h0.size, x.size))
        Js = np.zeros((s0.size, x.size))
        for k in range(x.size):
            xk = x.copy()
            xk[k] += _FD_STEP
            h, s = self.vectors(xk)
            Jh[:, k] = (h - h0) / _FD_STEP
            Js[:, k] = (s - s0) / _FD_STEP
        return Jh, Js


def _same_system(a, b) -> bool:
    return all(np.shape(x) == np.shape(y) and np.array_equal(x, y)
               for x, y in zip((a.A, a.B, a.C, a.D), (b.A, b.B, b.C, b.D), strict=True))


def violation_vectors(goals: GoalSet, values: dict[int, np.ndarray]
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(hard, soft) normalised violations of every goal instance (<= 0 met); soft ones
    weighted."""
    return _violations(goals, values, None)[:2]


def violation_jacobians(goals: GoalSet, values: dict[int, np.ndarray],
                        jac: dict[int, np.ndarray]):
    """(hard, soft) violations as :func:`violation_vectors` and their Jacobians (rows in
    the same order; zero where a violation is clipped at -1 or the value is not finite)."""
    return _violations(goals, values, jac)


def _violations(goals: GoalSet, values: dict[int, np.ndarray], jac):
    """The violations, and with ``jac`` their Jacobians.

    A margin, sensitivity or peak goal of an unstable closed loop has a stand-in value
    (PM 0, Ms 1e3, ...) with no slope; its violation there is ``1 - zeta_min`` instead
    (zeta_min < 0: the loop's least damped pole, :data:`_UNSTABLE`), so the solver is
    pulled towards stability rather than resting on a flat violation of 1 (it is >= 1,
    as the stand-ins' violations are)."""
    from qarm_ctrl.tuning.goals import POINT_GOALS

    stable = values.get(-2)
    zeta = values.get(-1)
    dzeta = None if jac is None or -1 not in jac else jac[-1]
    hard, soft, jh, js = [], [], [], []
    for gi, g in enumerate(goals.goals):
        vals = values[gi].ravel()
        d = None if jac is None else jac[gi].reshape(vals.size, -1)
        per = max(1, vals.size // max(1, values[gi].shape[0]))
        by_loop = stable is not None and (g.kind in POINT_GOALS or g.kind == "peak_gain")
        for i, val in enumerate(vals):
            val = float(val)
            c = i // per
            unstable = by_loop and stable[c, 0] == 0.0
            for sign, bound in ((-1.0, g.min), (1.0, g.max)):
                if bound is None:
                    continue
                if unstable:
                    v = _UNSTABLE * (1.0 - min(0.0, float(zeta[c, 0])))
                    grad = None if d is None else (
                        -_UNSTABLE * dzeta[c, 0] if zeta[c, 0] < 0 else np.zeros_like(d[i]))
                else:
                    raw = sign * (val - bound) / g.scale
                    clipped = math.isnan(raw) or raw < -1.0 or not math.isfinite(val)
                    v = 10.0 if math.isnan(raw) else max(-1.0, raw)
                    grad = None if d is None else (
                        np.zeros_like(d[i]) if clipped else sign * d[i] / g.scale)
                if g.hard:
                    hard.append(v)
                    jh.append(grad)
                else:
                    soft.append(g.weight * v)
                    js.append(None if grad is None else g.weight * grad)
    h, s = np.asarray(hard, float), np.asarray(soft, float)
    if jac is None:
        return h, s, None, None
    nv = next(iter(jac.values())).shape[-1] if jac else 0
    return h, s, np.array(jh).reshape(len(hard), nv), np.array(js).reshape(len(soft), nv)


def _slsqp(problem: _Problem, x0: np.ndarray, lb: np.ndarray, ub: np.ndarray, phase: int,
           max_iter: int, history: list, t0: float, progress) -> np.ndarray:
    from scipy.optimize import minimize

    n = x0.size
    h0, s0 = problem.vectors(x0)
    if phase == 1:
        start = max(float(h0.max()), -_HARD_MARGIN)
        cons = [{"type": "ineq",
                 "fun": lambda z: z[n] - problem.vectors(z[:n])[0],
                 "jac": lambda z: np.hstack([-problem.jacobians(z[:n])[0],
                                             np.ones((h0.size, 1))])}]
        tb = (-_HARD_MARGIN, None)
    else:
        start = float(s0.max())
        cons = [{"type": "ineq",
                 "fun": lambda z: z[n] - problem.vectors(z[:n])[1],
                 "jac": lambda z: np.hstack([-problem.jacobians(z[:n])[1],
                                             np.ones((s0.size, 1))])},
                {"type": "ineq",
                 "fun": lambda z: -_SOFT_PHASE_MARGIN - problem.vectors(z[:n])[0],
                 "jac": lambda z: np.hstack([-problem.jacobians(z[:n])[0],
                                             np.zeros((h0.size, 1))])}]
        tb = (None, None)
    it = [0]
    stall = {"best": math.inf, "since": 0}

    def callback(z):
        it[0] += 1
        h, s = problem.vectors(z[:n])
        rec = {"phase": phase, "iteration": it[0], "hard": float(h.max()) if h.size else 0.0,
               "soft": float(s.max()) if s.size else 0.0,
               "evaluations": problem.counter[0], "elapsed": time.perf_counter() - t0}
        history.append(rec)
        if progress is not None:
            progress(rec)
        # phase 2 stalls on the soft objective once a hard goal binds: stop after
        # _STALL_WINDOW iterates that meet the hard goals without bettering the best such
        # soft value by _STALL_TOL (iterates outside the hard goals do not count)
        if phase == 2 and rec["hard"] <= 0:
            if rec["soft"] < stall["best"] - _STALL_TOL:
                stall["best"], stall["since"] = rec["soft"], 0
            else:
                stall["since"] += 1
            if stall["since"] >= _STALL_WINDOW:
                raise StopIteration

    z0 = np.append(x0, start)
    res = minimize(lambda z: z[n], z0, jac=lambda z: np.eye(n + 1)[n], method="SLSQP",
                   bounds=[*zip(lb, ub, strict=True), tb], constraints=cons,
                   callback=callback, options={"maxiter": max_iter, "ftol": 1e-6})
    history.append({"phase": phase, "iteration": it[0], "message": str(res.message),
                    "status": int(res.status), "elapsed": time.perf_counter() - t0})
    return np.clip(res.x[:n], lb, ub)


def _score(problem: _Problem, x: np.ndarray) -> tuple[float, float]:
    h, s = problem.vectors(x)
    hmax = float(h.max()) if h.size else -1.0
    return (max(hmax, 0.0), float(s.max()) if s.size else 0.0) if hmax <= 0 else (hmax, math.inf)


def _active(goals: GoalSet, values: dict[int, np.ndarray], nv: int, na: int
            ) -> set[tuple[int, int]]:
    """(vehicle, angle) pairs where some hard goal instance has its worst value over the
    angles (of a full sweep: configs in vehicle-major product order)."""
    act: set[tuple[int, int]] = set()
    for gi, g in enumerate(goals.goals):
        if not g.hard or g.kind == "value":
            continue
        arr = values[gi].reshape(nv, na, -1)
        bad = np.vectorize(lambda v, g=g: max(g.violations(float(v))))(arr)
        j = np.argmax(bad, axis=1)          # (nv, np): the worst angle per vehicle and point
        worst = np.max(bad, axis=1)
        for v in range(nv):
            for k in range(j.shape[1]):
                if worst[v, k] > -0.5:
                    act.add((v, int(j[v, k])))
    return act or {(0, 0)}


def tune(design, goals: GoalSet, free: Iterable[str] | None = None,
         bounds: Mapping[str, Any] | None = None, *, seed: int = 0, starts: int = 1,
         max_iter: int = 40, rounds: int = 3, check: bool = True, name: str | None = None,
         progress: Callable[[dict], None] | None = None, gradient: str = "exact"
         ) -> TuningResult:
    """Tune a design's free keys against goals, worst case over arm angles and vehicles.

    Parameters
    ----------
    design : Design
        The start (a tuned design is a :class:`~qarm_ctrl.design.Design`).
    goals : GoalSet
    free : iterable of str, optional
        Free dotted keys (:data:`DEFAULT_FREE` by default).
    bounds : mapping, optional
        As for :func:`free_variables`.
    seed : int
        Seed of the extra starts (``numpy.random.default_rng``); the result is a
        function of the inputs and the seed.
    starts : int
        Starts: the design's values, then ``starts - 1`` random log-uniform
        perturbations (factor 2) within the bounds.
    max_iter : int
        SLSQP iterations per phase and start.
    rounds : int
        Re-sweeps of every arm angle (an angle newly violated joins the active set).
    check : bool
        Run the independent check (:func:`~qarm_ctrl.tuning.evaluate.check_goals`);
        without it the result is never called tuned.
    name : str, optional
        Name of the tuned design (``"<start>-tuned"`` by default).
    progress : callable(dict), optional
        Called after each solver iteration with its history record.
    gradient : {"exact", "fd"}
        ``"exact"``: first derivatives of every goal value from the tangents of the
        controller's blocks (docs/tuning.md §4); ``"fd"``: forward differences of the
        whole evaluation (slower; kept for comparison).

    Returns
    -------
    TuningResult

    Raises
    ------
    ValueError
        For bad free keys or bounds (:func:`free_variables`), or goals at unknown points.
    """
    t0 = time.perf_counter()
    if not isinstance(goals, GoalSet):
        raise ValueError(f"goals = {goals!r}: must be a GoalSet (load_goals)")
    if int(starts) < 1 or int(max_iter) < 1 or int(rounds) < 1:
        raise ValueError("starts, max_iter and rounds must be >= 1")
    if gradient not in ("exact", "fd"):
        raise ValueError(f"gradient = {gradient!r}: must be 'exact' or 'fd'")
    fv = free_variables(design, free, bounds)
    for g in goals.goals:
        if g.kind == "value":
            design.get(g.key)
    angles = tuple(goals.arm_angles_deg or design.arm_angles_deg)
    q1s = [math.radians(a) for a in angles]
    vehicles = vehicles_of(design, goals)
    cont = [f for f in fv if not f.discrete]
    disc = [f for f in fv if f.discrete]
    lb = np.array([f.unit_bounds()[0] for f in cont])
    ub = np.array([f.unit_bounds()[1] for f in cont])
    x_start = np.clip(np.array([f.to_unit(float(design.get(f.key))) for f in cont]), lb, ub)
    rng = np.random.default_rng(seed)
    sweep = GoalEvaluator(goals, vehicles, q1s)
    history: list[dict] = []
    best = None                                   # (score, x, fixed)
    start_fixed = {f.key: design.get(f.key) for f in disc}
    starts_x = [x_start] + [np.clip(x_start + rng.uniform(-math.log(2), math.log(2),
                                                          x_start.size)
                                    * np.array([1.0 if f.log else 0.3 for f in cont]), lb, ub)
                            for _ in range(int(starts) - 1)]
    combos = [dict(zip([f.key for f in disc], c, strict=True))
              for c in itertools.product(*[f.values for f in disc])] or [{}]
    combos.sort(key=lambda c: c != start_fixed)   # the design's own structure first
    nv, na = len(vehicles), len(angles)
    counter = [0]
    full0 = _Problem(design, goals, cont, start_fixed if disc else {}, sweep, counter)
    before_vals = full0.raw(x_start)
    active = _active(goals, before_vals, nv, na)
    for fixed in combos:
        full = _Problem(design, goals, cont, fixed, sweep, counter)
        for x0 in starts_x:
            act = set(active)
            x = x0.copy()
            for _ in range(int(rounds)):
                ev = GoalEvaluator(goals, vehicles, q1s, configs=sorted(act))
                prob = _Problem(design, goals, cont, fixed, ev, counter, gradient)
                x = _slsqp(prob, x, lb, ub, 1, int(max_iter), history, t0, progress)
                if goals.soft and prob.vectors(x)[0].max() <= 0:
                    x2 = _slsqp(prob, x, lb, ub, 2, int(max_iter), history, t0, progress)
                    if prob.vectors(x2)[0].max() <= 0:    # phase 2 may end infeasible
                        x = x2
                vals = full.raw(x)
                h, _ = violation_vectors(goals, vals)
                new = _active(goals, vals, nv, na) - act
                if not new or h.max() <= 0:
                    break
                act |= new
            sc = _score(full, x)
            if best is None or sc < best[0]:
                best = (sc, x.copy(), dict(fixed), sorted(act))
    _, x, fixed, act = best
    values = _Problem(design, goals, cont, fixed, sweep, counter).values_of(x)
    about = (f"Tuned by qarm-ctrl tune from {design.name!r} against the goals "
             f"{goals.name!r} (seed {int(seed)}); see the comment header of its file.")
    tuned = design.replace(**{k: (float(f"{v:.6g}") if isinstance(v, float) else v)
                              for k, v in values.items()}, source="qarm-ctrl tune",
                           name=name or f"{design.name}-tuned", description=about)
    # values rounded to 6 significant digits so the file reads well: evaluated as rounded
    final = _Problem(tuned, goals, [], {}, sweep)
    after_vals = final.raw(np.zeros(0))
    after = sweep.records(after_vals, angles)
    before = sweep.records(before_vals, angles)
    solve_s = time.perf_counter() - t0
    checked = None
    if check:
        checked = check_goals(tuned, goals, arm_angles_deg=angles)
    check_s = time.perf_counter() - t0 - solve_s
    hard_names = {g.name for g in goals.hard}
    fast_ok = all(r.met for r in after if r.goal in hard_names)
    if checked is None:
        met = False
        verdict = ("not checked: the fast evaluation finds every hard goal "
                   + ("met" if fast_ok else "NOT met") + "; tuned only after the check")
    else:
        met = all(r.met for r in checked if r.goal in hard_names)
        verdict = "tuned: every hard goal met on the independent check" if met else \
            "NOT met: " + "; ".join(
                f"{g.requirement()} missed by {abs(miss):.4g} {g.unit} (worst {r.value:.4g} at "
                f"vehicle {r.vehicle}, {r.arm_angle_deg:+.0f} deg"
                f"{(' ' + r.point) if r.point else ''})"
                for g, r, miss in _binding(goals, checked))
        if met and not fast_ok:
            verdict += " (the fast evaluation disagreed)"
    solver = {"method": "epigraph minimax, SLSQP", "starts": int(starts),
              "max_iter": int(max_iter), "rounds": int(rounds), "gradient": gradient,
              **({"fd_step": _FD_STEP} if gradient == "fd" else
                 {"tangent_step": _TANGENT_STEP}),
              "hard_margin": _HARD_MARGIN, "stall": f"{_STALL_TOL:g} in {_STALL_WINDOW} iterations",
              "evaluations": counter[0]}
    return TuningResult(tuned, design, goals, fv, int(seed), solver, angles,
                        tuple(sorted({angles[a] for _, a in act})), before, after, checked,
                        history,
                        verdict, met, {"solve": solve_s, "check": check_s})


def _binding(goals: GoalSet, records: list[GoalValue]):
    worst = worst_records(goals, records)
    out = []
    for g in goals.hard:
        r = worst.get(g.name)
        if r is not None and not r.met:
            miss = (g.min - r.value) if g.min is not None and r.value < g.min else \
                (r.value - (g.max if g.max is not None else r.value))
            out.append((g, r, float(miss)))
    return out
