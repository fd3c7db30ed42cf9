r"""Goals evaluated fast (the tuner's inner loop) and independently (the final check).

:class:`GoalEvaluator` computes every goal of a :class:`~qarm_ctrl.tuning.goals.GoalSet`
for a controller at every (vehicle, arm angle, point) from the numpy closed loop
(:class:`~qarm_ctrl.controller.fast.LoopFamily`): one eigendecomposition per closed
loop gives the poles (damping) and every point's :math:`S = 1 + G` on a grid
(:func:`~qarm_ctrl.controller.fast.point_loops`), from which the crossovers are
refined by regula falsi and the peaks by zooming.  :func:`check_goals` recomputes the
goals on the independent path: python-control's interconnection
(:func:`~qarm_ctrl.controller.loops.closed_loop`) and
:func:`~qarm_ctrl.analysis.margins.allmargin` through
:func:`~qarm_ctrl.analysis.survey.margin_survey`.  See docs/tuning.md, section '3'.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from qarm_ctrl.controller.fast import point_loops
from qarm_ctrl.tuning.goals import POINT_GOALS, Goal, GoalSet

__all__ = ["GoalValue", "GoalEvaluator", "vehicles_of", "check_goals", "worst_records",
           "badness"]

_PER_DECADE = 30
_W_LO, _W_HI = 1e-3, 1e4
_ZOOM = 9
_ZOOM_ROUNDS = 8
_NEWTON_STEPS = 30
_BAD = {"phase_margin": 0.0, "gain_margin": 0.0, "gain_reduction_margin": 0.0,
        "delay_margin": 0.0, "disk_margin": 0.0, "max_sensitivity": 1e3,
        "max_complementary_sensitivity": 1e3, "crossover": math.nan}


@dataclass(frozen=True)
class GoalValue:
    """One goal's value at one (vehicle, arm angle, point).

    Attributes
    ----------
    goal : str
        The goal's name.
    vehicle : int
        Index of the vehicle (0: nominal, then the goal set's samples).
    arm_angle_deg : float
        nan for a goal that does not depend on the operating point (``value``).
    point : str
        Analysis point, or ``""``.
    value : float
    met : bool
    """

    goal: str
    vehicle: int
    arm_angle_deg: float
    point: str
    value: float
    met: bool

    def to_dict(self) -> dict:
        """JSON-ready."""
        from qarm_ctrl.requirements import json_safe

        return json_safe(dataclasses.asdict(self))


def badness(goal: Goal, value: float) -> float:
    """The largest normalised violation of ``value`` (inf for nan).

    Parameters
    ----------
    goal : Goal
    value : float
    """
    return math.inf if math.isnan(value) else max(goal.violations(value))


def worst_records(goals: GoalSet, records: Sequence[GoalValue]) -> dict[str, GoalValue]:
    """Goal name -> its worst record (the largest violation).

    Parameters
    ----------
    goals : GoalSet
    records : sequence of GoalValue
    """
    by = {g.name: g for g in goals.goals}
    out: dict[str, GoalValue] = {}
    for r in records:
        g = by[r.goal]
        if r.goal not in out or badness(g, r.value) > badness(g, out[r.goal].value):
            out[r.goal] = r
    return out


def vehicles_of(design, goals: GoalSet) -> list:
    """The nominal vehicle and one per sample (factors applied to the design's values).

    Parameters
    ----------
    design : Design
    goals : GoalSet
    """
    out = [design.params]
    for s in goals.samples:
        out.append(design.params.replace(**{k.partition(".")[2]: design.get(k) * f
                                            for k, f in s.items()}))
    return out


def _grid(poles: np.ndarray) -> np.ndarray:
    n = int(math.ceil(_PER_DECADE * math.log10(_W_HI / _W_LO))) + 1
    parts = [np.geomspace(_W_LO, _W_HI, n)]
    lightly = poles[(poles.imag > 0) & (-poles.real < 0.7 * np.abs(poles))]
    if lightly.size:
        parts.append(np.abs(lightly))
        parts.append(lightly.imag)
    return np.unique(np.concatenate(parts))


class _Modal:
    """Channels ``C (sI - A)^-1 B + D`` of one closed loop in modal form."""

    def __init__(self, sub, lam, V, Vinv):
        self.lam = lam
        self.Ct = sub.C @ V                  # (p, n)
        self.Bt = Vinv @ sub.B               # (n, m)
        self.D = sub.D
        self.res = self.Ct * self.Bt.T       # residues of the diagonal channels (p, n)
        self.d = np.diag(self.D).copy()

    def diag(self, w: np.ndarray) -> np.ndarray:
        """Diagonal channels at ``w``: (n_w, p)."""
        R = 1.0 / (1j * w[:, None] - self.lam[None, :])
        return R @ self.res.T + self.d

    def diag_at(self, w: np.ndarray, cols: np.ndarray, derivative: bool = False):
        """Diagonal channel ``cols[i]`` at ``w[i]`` (and its derivative in ``w``)."""
        R = 1.0 / (1j * w[:, None] - self.lam[None, :])
        res = self.res[cols]
        G = np.einsum("ij,ij->i", R, res) + self.d[cols]
        if not derivative:
            return G
        return G, np.einsum("ij,ij->i", -1j * R * R, res)

    def dc_diag(self) -> np.ndarray:
        return self.d - (self.res / self.lam[None, :]).sum(axis=1)


class _Dense:
    """As :class:`_Modal` by batched solves (a near-defective closed loop)."""

    def __init__(self, sub):
        self.A, self.B, self.C, self.D = sub.A, sub.B, sub.C, sub.D
        self.d = np.diag(self.D).copy()
        self.n = self.A.shape[0]

    def _solve(self, w, rhs):
        M = 1j * w[:, None, None] * np.eye(self.n) - self.A
        return np.linalg.solve(M, rhs)

    def diag(self, w):
        X = self._solve(w, np.broadcast_to(self.B.astype(complex), (w.size, *self.B.shape)))
        H = self.C @ X + self.D
        k = np.arange(self.d.size)
        return H[:, k, k]

    def diag_at(self, w, cols, derivative=False):
        b = self.B.T[cols][:, :, None].astype(complex)          # (k, n, 1)
        X = self._solve(w, b)
        G = np.einsum("in,in->i", self.C[cols], X[:, :, 0]) + self.d[cols]
        if not derivative:
            return G
        Y = self._solve(w, X)
        return G, -1j * np.einsum("in,in->i", self.C[cols], Y[:, :, 0])

    def dc_diag(self):
        return np.diag(self.D - self.C @ np.linalg.solve(self.A, self.B))


def _roots(ch, cols: np.ndarray, a: np.ndarray, b: np.ndarray, fa: np.ndarray,
           fb: np.ndarray, part: str) -> np.ndarray:
    """Roots in [a, b] of ``Re G + 1/2`` (``part="re"``) or ``Im G`` (``"im"``) of the
    diagonal channels ``cols``: Newton steps with the exact derivative, kept inside
    the bracket (bisection when a step leaves it)."""
    w = np.exp(np.log(a) - fa * (np.log(b) - np.log(a)) / (fb - fa))
    sa = np.sign(fa)
    for _ in range(_NEWTON_STEPS):
        G, dG = ch.diag_at(w, cols, derivative=True)
        f, df = (G.real + 0.5, dG.real) if part == "re" else (G.imag, dG.imag)
        left = np.sign(f) == sa
        a, b = np.where(left, w, a), np.where(left, b, w)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = w - f / df
        bad = ~np.isfinite(new) | (new < a * (1 - 1e-9)) | (new > b * (1 + 1e-9))
        new = np.where(bad, np.sqrt(a * b), np.clip(new, a, b))
        done = (np.abs(new - w) <= 1e-10 * w) | (f == 0)
        w = new
        if done.all():
            break
    return w


def _zoom_max(F, w: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Sup over frequency of each column of ``V = F(w)`` (real, (n_w, k)), zooming on
    the largest sampled maximum of each column (golden-section-like shrinking of a
    bracket of 9 points, then a parabola through the best three)."""
    best = V.max(axis=0)
    i = V.argmax(axis=0)
    inner = (i > 0) & (i < w.size - 1)
    if not inner.any():
        return best
    cols = np.nonzero(inner)[0]
    lo, hi = np.log(w[i[cols] - 1]), np.log(w[i[cols] + 1])
    grid = np.linspace(0, 1, _ZOOM)
    for _ in range(_ZOOM_ROUNDS):
        x = lo[:, None] + (hi - lo)[:, None] * grid[None, :]
        vals = F(np.exp(x.ravel()), np.repeat(cols, _ZOOM)).reshape(cols.size, _ZOOM)
        j = np.clip(vals.argmax(axis=1), 1, _ZOOM - 2)
        best[cols] = np.maximum(best[cols], vals.max(axis=1))
        lo, hi = x[np.arange(cols.size), j - 1], x[np.arange(cols.size), j + 1]
    return best


class GoalEvaluator:
    """Every goal of a goal set, for controllers, at fixed (vehicle, arm angle) pairs.

    Parameters
    ----------
    goals : GoalSet
    vehicles : sequence of QuadArmParams
        The nominal vehicle first (:func:`vehicles_of`).
    q1s : sequence of float
        Arm angles [rad].
    configs : sequence of (int, int), optional
        (vehicle index, angle index) pairs to evaluate; every pair by default.
    """

    def __init__(self, goals: GoalSet, vehicles: Sequence, q1s: Sequence[float],
                 configs: Sequence[tuple[int, int]] | None = None) -> None:
        from qarm_ctrl.controller.fast import LoopFamily

        self.goals = goals
        self.vehicles = tuple(vehicles)
        self.q1s = tuple(float(q) for q in q1s)
        self.configs = tuple((int(v), int(a)) for v, a in configs) if configs is not None \
            else tuple((v, a) for v in range(len(self.vehicles)) for a in range(len(self.q1s)))
        self._families = {}
        for v in sorted({v for v, _ in self.configs}):
            angles = sorted({a for vv, a in self.configs if vv == v})
            self._families[v] = (LoopFamily([self.q1s[a] for a in angles],
                                            [self.vehicles[v]]), angles)
        pts: list[str] = []
        for g in goals.goals:
            if g.kind in POINT_GOALS:
                pts += [p for p in g.points if p not in pts]
        self.points = tuple(pts)

    def values(self, ctrl, design_values=None) -> dict[int, np.ndarray]:
        """Goal index -> values, shape (n_configs, n_points_of_goal) (1 column for a goal
        without points; (1, 1) for a ``value`` goal).

        Parameters
        ----------
        ctrl : PaperController
            Built for the nominal vehicle.
        design_values : callable(str) -> float, optional
            The value at a dotted key, for ``value`` goals.
        """
        from qarm_ctrl.controller.wiring import ANALYSIS_POINTS

        loops = {}
        for v, (fam, angles) in self._families.items():
            for a, loop in zip(angles, fam.closed_loops(ctrl), strict=True):
                loops[(v, a)] = loop
        loops = [loops[c] for c in self.configs]
        eigs = [np.linalg.eig(loop.A) for loop in loops]
        per = [self._one(loop, lam, V, ANALYSIS_POINTS)
               for loop, (lam, V) in zip(loops, eigs, strict=True)]
        out: dict[int, np.ndarray] = {}
        for gi, g in enumerate(self.goals.goals):
            if g.kind == "value":
                v = design_values(g.key) if design_values is not None else math.nan
                out[gi] = np.full((1, 1), float(v))
            elif g.kind in POINT_GOALS:
                cols = [self.points.index(p) for p in g.points]
                out[gi] = np.array([r[g.kind][cols] for r in per])
            elif g.kind == "damping":
                out[gi] = np.array([r["damping"] for r in per])
            else:   # peak_gain
                out[gi] = np.array([[self._peak(loop, g, lam, V)]
                                    for loop, (lam, V) in zip(loops, eigs, strict=True)])
        return out

    def _one(self, loop, lam, V, ANALYSIS_POINTS) -> dict[str, np.ndarray]:
        scale = max(1.0, float(np.abs(lam).max()))
        mod = np.abs(lam)
        zeta = np.where(mod > 1e-12 * scale, -lam.real / np.maximum(mod, 1e-300), 0.0)
        res: dict[str, np.ndarray] = {"damping": np.array([zeta.min()]),
                                      "stable": np.array([lam.real.max() < -1e-9 * scale])}
        m = len(self.points)
        if not m:
            return res
        if not res["stable"][0] or np.linalg.cond(V) > 1e10:
            for k in POINT_GOALS:
                res[k] = np.full(m, _BAD[k])
            if res["stable"][0]:            # near-defective: fall back to a dense solve
                return self._dense(loop, res)
            return res
        Vinv = np.linalg.inv(V)
        ch = _Modal(point_loops(loop, self.points), lam, V, Vinv)
        return self._margins(ch, ch.dc_diag(), ch.d, lam, res)

    def _dense(self, loop, res):

        ch = _Dense(point_loops(loop, self.points))
        return self._margins(ch, ch.dc_diag(), ch.d, np.linalg.eigvals(ch.A), res)

    def _margins(self, ch, G0, Ginf, lam, res):
        diag, diag_at = ch.diag, ch.diag_at
        w = _grid(lam)
        G = diag(w)                                       # (n_w, m), G = -L/(1+L)
        m = G.shape[1]
        # |S|, |T| = |G| and |S - 1/2| = |G + 1/2| side by side, zoomed together
        shift = np.array([1.0, 0.0, 0.5])

        def peaks(x, c):
            return np.abs(shift[c // m] + diag_at(x, c % m))

        V = np.abs(np.hstack([1.0 + G, G, 0.5 + G]))
        ends = np.maximum(np.abs(np.concatenate([1.0 + G0, G0, 0.5 + G0])),
                          np.abs(np.concatenate([1.0 + Ginf, Ginf, 0.5 + Ginf])))
        top = np.maximum(_zoom_max(peaks, w, V), ends)
        res["max_sensitivity"] = top[:m]
        res["max_complementary_sensitivity"] = top[m:2 * m]
        res["disk_margin"] = 1.0 / top[2 * m:]
        pm = np.full(m, math.inf)
        dm = np.full(m, math.inf)
        wc = np.full(m, 0.0)
        up = np.full(m, math.inf)           # smallest GM >= 1
        lo = np.full(m, 0.0)                # largest GM < 1
        # gain crossovers |L| = 1  <=>  Re G = -1/2
        f = G.real + 0.5
        ci, cj = np.nonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)
        if ci.size:
            r = _roots(ch, cj, w[ci], w[ci + 1], f[ci, cj], f[ci + 1, cj], "re")
            g = diag_at(r, cj)
            phase = np.degrees(np.angle(g / (1.0 + g)))         # angle(-L) = PM
            delay = np.radians(np.mod(phase, 360.0)) / r
            for k in range(m):
                sel = cj == k
                if sel.any():
                    pm[k] = np.abs(phase[sel]).min()
                    dm[k] = delay[sel].min()
                    wc[k] = r[sel].max()
        # phase crossovers: L real <=> Im G = 0; L < 0 <=> G > 0 or G < -1
        f = G.imag
        # sign changes of round-off (|Im G| ~ 1e-17 where G -> -1 at low frequency) are not
        # crossings
        loud = np.maximum(np.abs(f[:-1]), np.abs(f[1:])) > 1e-10 * np.maximum(1.0, np.abs(G[:-1]))
        ci, cj = np.nonzero((np.sign(f[:-1]) * np.sign(f[1:]) < 0) & loud)
        gm_vals, gm_cols = [], []
        if ci.size:
            r = _roots(ch, cj, w[ci], w[ci + 1], f[ci, cj], f[ci + 1, cj], "im")
            g = diag_at(r, cj).real
            neg = ((g > 0) | (g < -1)) & (np.abs(g) > 1e-10)   # |L| ~ round-off: no crossing
            gm_vals.append(np.abs(1.0 + g[neg]) / np.maximum(np.abs(g[neg]), 1e-300))
            gm_cols.append(cj[neg])
        for ends in (G0, Ginf):               # the ends of the Nyquist curve
            e = np.real(ends)
            neg = ((e > 0) | (e < -1)) & (np.abs(1.0 + e) > 1e-9) & (np.abs(e) > 1e-10)
            gm_vals.append(np.abs(1.0 + e[neg]) / np.maximum(np.abs(e[neg]), 1e-300))
            gm_cols.append(np.nonzero(neg)[0])
        gv, gc = np.concatenate(gm_vals), np.concatenate(gm_cols)
        for k in range(m):
            v = gv[gc == k]
            if (v >= 1).any():
                up[k] = v[v >= 1].min()
            if (v < 1).any():
                lo[k] = v[v < 1].max()
        with np.errstate(divide="ignore"):
            res["gain_margin"] = 20 * np.log10(up)
            res["gain_reduction_margin"] = 20 * np.log10(lo)
        res["phase_margin"] = pm
        res["delay_margin"] = dm
        res["crossover"] = wc
        return res

    def _peak(self, loop, goal: Goal, lam, V) -> float:
        from qarm_ctrl.controller.fast import frequency_response

        if lam.real.max() >= -1e-9 * max(1.0, float(np.abs(lam).max())):
            return 1e3
        sub = loop.select([goal.output], [goal.input])
        lo, hi = goal.band
        w = _grid(lam)
        w = np.unique(np.concatenate([w[(w > lo) & (w < hi)],
                                      [x for x in (lo, hi) if 0 < x < math.inf]]))
        if np.linalg.cond(V) < 1e10:
            Ct, Bt = sub.C @ V, np.linalg.solve(V, sub.B)
            res, d = Ct[0] * Bt[:, 0], sub.D[0, 0]

            def H(x, _cols=None):
                return np.abs((1.0 / (1j * x[:, None] - lam[None, :])) @ res + d)
        else:
            def H(x, _cols=None):
                return np.abs(frequency_response(sub.A, sub.B, sub.C, sub.D, x)[:, 0, 0])
        vals = H(w)[:, None]
        best = float(_zoom_max(lambda x, c: H(x), w, vals)[0]) if w.size else 0.0
        if lo == 0:
            dc = sub.D - sub.C @ np.linalg.solve(sub.A, sub.B)
            best = max(best, float(abs(dc[0, 0])))
        return best

    def records(self, values: dict[int, np.ndarray], angles_deg: Sequence[float]
                ) -> list[GoalValue]:
        """The values as :class:`GoalValue` records.

        Parameters
        ----------
        values : dict
            From :meth:`values`.
        angles_deg : sequence of float
            Every arm angle [deg] (labels, indexed like ``q1s``).
        """
        out = []
        for gi, g in enumerate(self.goals.goals):
            arr = values[gi]
            if g.kind == "value":
                v = float(arr.ravel()[0])
                out.append(GoalValue(g.name, 0, math.nan, "", v, g.met(v)))
                continue
            pts = g.points if g.kind in POINT_GOALS else ("",)
            for c, (vi, ai) in enumerate(self.configs):
                for k, p in enumerate(pts):
                    v = float(arr[c, k])
                    out.append(GoalValue(g.name, vi, float(angles_deg[ai]), p, v, g.met(v)))
        return out


def check_goals(design, goals: GoalSet, *, vehicles: Sequence[int] | None = None,
                arm_angles_deg: Sequence[float] | None = None, progress=None
                ) -> list[GoalValue]:
    """Every goal recomputed on the independent path.

    Margins (gain both ways, phase, delay, disk) from
    :func:`~qarm_ctrl.analysis.margins.allmargin` and Ms from
    :func:`~qarm_ctrl.analysis.survey.margin_survey` (python-control's interconnection
    of the one wiring, every other loop closed); damping, Mt, crossover and peak gains
    from :func:`~qarm_ctrl.controller.loops.closed_loop` and python-control's own
    frequency evaluation.  Each vehicle sample flies the nominal controller: the
    design's observer keeps the nominal inertias (``config.nominal_inertia``).

    Parameters
    ----------
    design : Design
    goals : GoalSet
    vehicles : sequence of int, optional
        Indices into :func:`vehicles_of` (all by default).
    arm_angles_deg : sequence of float, optional
        The goal set's (else the design's) arm angles by default.
    progress : callable(done, total), optional

    Returns
    -------
    list of GoalValue
    """
    from qarm_ctrl.analysis.survey import margin_survey
    from qarm_ctrl.controller.loops import ANALYSIS_POINTS, closed_loop

    angles = tuple(arm_angles_deg if arm_angles_deg is not None else
                   (goals.arm_angles_deg or design.arm_angles_deg))
    all_vehicles = vehicles_of(design, goals)
    which = range(len(all_vehicles)) if vehicles is None else vehicles
    pinned = design.config if design.config.nominal_inertia is not None else \
        dataclasses.replace(design.config, nominal_inertia=(design.params.I_x,
                                                              design.params.I_y,
                                                              design.params.I_z))
    nominal_ctrl = design.controller_blocks()
    points = sorted({p for g in goals.goals if g.kind in POINT_GOALS for p in g.points},
                    key=list(ANALYSIS_POINTS).index)
    need_cl = any(g.kind in ("damping", "peak_gain", "max_complementary_sensitivity",
                             "crossover") for g in goals.goals)
    out: list[GoalValue] = []
    total, done = len(which) * len(angles), 0
    for vi in which:
        params = all_vehicles[vi]
        ctrl = nominal_ctrl if vi == 0 else dataclasses.replace(nominal_ctrl, params=params)
        if vi:
            _same_controller(nominal_ctrl, params, design, pinned)
        for a in angles:
            q1 = math.radians(a)
            rows = {}
            if points:
                survey = margin_survey(params=params, gains=(design.gains,),
                                       controllers=(design.controller,),
                                       derivatives=(design.config.derivative,),
                                       config=pinned, q1s=(q1,), points=tuple(points))
                rows = {r.point: r for r in survey.rows}
            cl = closed_loop(ctrl=ctrl, q1=q1) if need_cl else None
            for g in goals.goals:
                if g.kind == "value":
                    continue
                if g.kind in POINT_GOALS:
                    for p in g.points:
                        v = _independent_point_value(g, rows[p], cl, p, ANALYSIS_POINTS)
                        out.append(GoalValue(g.name, vi, float(a), p, v, g.met(v)))
                else:
                    v = _independent_value(g, cl)
                    out.append(GoalValue(g.name, vi, float(a), "", v, g.met(v)))
            done += 1
            if progress is not None:
                progress(done, total)
    for g in goals.goals:
        if g.kind == "value":
            v = float(design.get(g.key))
            out.append(GoalValue(g.name, 0, math.nan, "", v, g.met(v)))
    return out


def _same_controller(nominal_ctrl, params, design, pinned) -> None:
    """The independent path builds the controller for a sample's vehicle with the
    observer's nominal inertias pinned: it must be the nominal controller."""
    from qarm_ctrl.controller.blocks import paper_controller

    other = paper_controller(params, design.gains, variant=design.controller, config=pinned)
    for name in ("outer", "command_linear", "inner"):
        a, b = getattr(nominal_ctrl, name), getattr(other, name)
        for x, y in zip((a.A, a.B, a.C, a.D), (b.A, b.B, b.C, b.D), strict=True):
            if np.shape(x) != np.shape(y) or not np.allclose(x, y, rtol=1e-12, atol=0):
                raise ValueError("a vehicle sample changes what the controller knows (its "
                                 f"{name} block): sample only parameters the controller "
                                 "does not use (the inertias), not masses")


def _independent_point_value(g: Goal, row, cl, point, ANALYSIS_POINTS) -> float:
    if not row.stable:
        return _BAD[g.kind]
    if g.kind == "phase_margin":
        return float(abs(row.pm_deg))
    if g.kind == "gain_margin":
        return float(row.gm_increase_db)
    if g.kind == "gain_reduction_margin":
        return float(row.gm_reduction_db)
    if g.kind == "delay_margin":
        return float(row.dm_s)
    if g.kind == "disk_margin":
        return float(row.disk_alpha)
    if g.kind == "max_sensitivity":
        return float(row.ms)
    if g.kind == "crossover":
        w = np.asarray(row.margins.pm_frequency, float)
        return float(w.max()) if w.size else 0.0
    # Mt: |T| = |controller side <- <point>_dis| on a dense grid, python-control's evaluation
    from qarm_ctrl.controller.wiring import controller_side

    ctrl_side = controller_side(point, cl.output_labels)
    sub = cl[cl.output_labels.index(ctrl_side), cl.input_labels.index(f"{point}_dis")]
    return _sup(sub, 1e-3, 1e4)


def _sup(sub, lo: float, hi: float) -> float:
    """max |sub(jw)| over [lo, hi]: a dense grid, then a bounded scalar search around the
    best sample (python-control's evaluation of the system)."""
    from scipy.optimize import minimize_scalar

    w = np.geomspace(lo, hi, 2000)
    H = np.abs(sub(1j * w))
    i = int(H.argmax())
    best = float(H[i])
    if 0 < i < w.size - 1:
        r = minimize_scalar(lambda x: -abs(complex(sub(1j * math.exp(x)))),
                            bounds=(math.log(w[i - 1]), math.log(w[i + 1])), method="bounded",
                            options={"xatol": 1e-12})
        best = max(best, -float(r.fun))
    return best


def _independent_value(g: Goal, cl) -> float:
    poles = cl.poles()
    if g.kind == "damping":
        mod = np.abs(poles)
        return float(np.min(np.where(mod > 0, -poles.real / np.maximum(mod, 1e-300), 0.0)))
    # peak gain over the band, python-control's evaluation on a dense grid
    if poles.real.max() >= 0:
        return 1e3
    sub = cl[cl.output_labels.index(g.output), cl.input_labels.index(g.input)]
    lo, hi = g.band
    best = _sup(sub, max(lo, 1e-4), min(hi, 1e5))
    if lo == 0:
        best = max(best, float(abs(complex(sub(0j)))))
    return best
