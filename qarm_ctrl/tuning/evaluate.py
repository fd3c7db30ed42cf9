r"""Goals evaluated fast (the tuner's inner loop) and independently (the final check).

:class:`GoalEvaluator` computes every goal of a :class:`~qarm_ctrl.tuning.goals.GoalSet`
for a controller at every (vehicle, arm angle, point) from the numpy closed loop of the
one wiring (:class:`~qarm_ctrl.controller.fast.Connection`, as
:class:`~qarm_ctrl.controller.fast.LoopFamily` closes it): one eigendecomposition per
closed loop gives the poles (damping) and every point's :math:`S = 1 + G` on a grid
(the channels of :func:`~qarm_ctrl.controller.fast.point_loops`), from which the
crossovers are refined by Newton steps and the peaks by zooming.  With tangents of the
controller's blocks it also returns the first derivatives of every value (the tuner's
gradients: analytic through the loop, the blocks' tangents by a forward difference).
:func:`check_goals` recomputes the goals on the independent path: python-control's interconnection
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
        self.V, self.Vinv = V, Vinv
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

    def xy(self, w: np.ndarray, cols: np.ndarray):
        """``x = (jw - A)^-1 B[:, k]`` and ``y = C[k] (jw - A)^-1`` for ``k = cols[i]`` at
        ``w[i]`` (rows; zero at ``w = inf``)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            R = np.where(np.isinf(w)[:, None], 0.0,
                         1.0 / (1j * np.where(np.isinf(w), 0.0, w)[:, None] - self.lam[None, :]))
        return (R * self.Bt[:, cols].T) @ self.V.T, (self.Ct[cols] * R) @ self.Vinv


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

    def xy(self, w, cols):
        inf = np.isinf(w)
        wf = np.where(inf, 0.0, w)
        M = 1j * wf[:, None, None] * np.eye(self.n) - self.A
        x = np.linalg.solve(M, self.B.T[cols][:, :, None].astype(complex))[:, :, 0]
        y = np.linalg.solve(np.swapaxes(M, 1, 2),
                            self.C[cols][:, :, None].astype(complex))[:, :, 0]
        x[inf] = 0.0
        y[inf] = 0.0
        return x, y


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


def _zoom_max(F, w: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sup over frequency of each column of ``V = F(w)`` (real, (n_w, k)), zooming on
    the largest sampled maximum of each column (golden-section-like shrinking of a
    bracket of 9 points, then a parabola through the best three); and where it is."""
    best = V.max(axis=0)
    i = V.argmax(axis=0)
    where = w[i].astype(float)
    inner = (i > 0) & (i < w.size - 1)
    if not inner.any():
        return best, where
    cols = np.nonzero(inner)[0]
    lo, hi = np.log(w[i[cols] - 1]), np.log(w[i[cols] + 1])
    grid = np.linspace(0, 1, _ZOOM)
    rows = np.arange(cols.size)
    for _ in range(_ZOOM_ROUNDS):
        x = lo[:, None] + (hi - lo)[:, None] * grid[None, :]
        vals = F(np.exp(x.ravel()), np.repeat(cols, _ZOOM)).reshape(cols.size, _ZOOM)
        jm = vals.argmax(axis=1)
        better = vals[rows, jm] > best[cols]
        best[cols] = np.where(better, vals[rows, jm], best[cols])
        where[cols] = np.where(better, np.exp(x[rows, jm]), where[cols])
        j = np.clip(jm, 1, _ZOOM - 2)
        lo, hi = x[rows, j - 1], x[rows, j + 1]
    return best, where


# --------------------------------------------------------------------------------------
# Exact first derivatives of the goal values (the tuner's gradients)
# --------------------------------------------------------------------------------------
def _close_tangent(conn, mats, dmats: dict[int, tuple], nv: int):
    r"""The closed loop of :meth:`~qarm_ctrl.controller.fast.Connection.close` and its
    derivatives along ``nv`` directions of some blocks' matrices.

    With :math:`M = (I - DK)^{-1} [C, DE]`, :math:`dM = (I - DK)^{-1}(dD\,K M + [dC, dD\,E])`
    and :math:`A_{cl} = A + BKM_C`, :math:`B_{cl} = BKM_{DE} + BE`, :math:`C_{cl} = M_C`,
    :math:`D_{cl} = M_{DE}` differentiated term by term.

    Parameters
    ----------
    conn : Connection
    mats : list of (A, B, C, D)
        Every block's matrices, in the connection's block order.
    dmats : dict
        Block index -> (dA, dB, dC, dD), each stacked over the directions (first axis).
    nv : int
        Number of directions.

    Returns
    -------
    (dA, dB, dC, dD) of the closed loop, each (nv, ...).
    """
    n, m, p = sum(conn.nstates), sum(conn.ninputs), sum(conn.noutputs)
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    C = np.zeros((p, n))
    D = np.zeros((p, m))
    dA = np.zeros((nv, n, n))
    dB = np.zeros((nv, n, m))
    dC = np.zeros((nv, p, n))
    dD = np.zeros((nv, p, m))
    i = j = k = 0
    for bi, (ns, ni, no, mat) in enumerate(zip(conn.nstates, conn.ninputs, conn.noutputs,
                                               mats, strict=True)):
        a, b, c, d = mat
        A[i:i + ns, i:i + ns] = a
        B[i:i + ns, j:j + ni] = b
        C[k:k + no, i:i + ns] = c
        D[k:k + no, j:j + ni] = d
        if bi in dmats:
            da, db, dc, dd = dmats[bi]
            dA[:, i:i + ns, i:i + ns] = da
            dB[:, i:i + ns, j:j + ni] = db
            dC[:, k:k + no, i:i + ns] = dc
            dD[:, k:k + no, j:j + ni] = dd
        i, j, k = i + ns, j + ni, k + no
    K, E = conn.K, conn.E
    IDKinv = np.linalg.inv(np.eye(p) - D @ K)
    M = IDKinv @ np.hstack([C, D @ E])
    dM = IDKinv @ (dD @ K @ M + np.concatenate([dC, dD @ E], axis=2))
    MC, MDE = M[:, :n], M[:, n:]
    dMC, dMDE = dM[:, :, :n], dM[:, :, n:]
    BK, dBK = B @ K, dB @ K
    return (dA + dBK @ MC + BK @ dMC, dBK @ MDE + BK @ dMDE + dB @ E, dMC, dMDE)


def _channel_tangent(ch, dsub, w: np.ndarray, cols: np.ndarray, rows: np.ndarray | None = None):
    """Values ``G``, frequency derivatives ``G'`` and tangents ``dG`` (nv, Q) of the
    channels ``rows[i] <- cols[i]`` (diagonal by default) at ``w[i]`` (0 and inf allowed).
    ``dG = dD + dC x + y dB + y dA x`` with ``x = (jw - A)^-1 B``, ``y = C (jw - A)^-1``."""
    dA, dB, dC, dD = dsub
    rows = cols if rows is None else rows
    inf = np.isinf(w)
    wf = np.where(inf, 1.0, w)
    G, Gp = ch.diag_at(wf, cols, derivative=True)
    G = np.where(inf, ch.d[cols], G)
    Gp = np.where(inf, 0.0, Gp)
    x, y = ch.xy(w, cols)
    dG = (dD[:, rows, cols] + np.einsum("vqn,qn->vq", dC[:, rows, :], x)
          + np.einsum("qn,vnq->vq", y, dB[:, :, cols])
          + np.einsum("qa,vaq->vq", y, dA @ x.T))
    return G, Gp, dG


def _margin_tangents(ch, dsub, wit: dict, nv: int) -> dict[str, np.ndarray]:
    """Derivatives (m, nv) of every point goal's value from its witness (where the value
    is attained): peaks by the envelope theorem at their frequency, crossovers moved by
    the implicit-function theorem (``Re G = -1/2`` or ``Im G = 0`` held)."""
    m = ch.d.size
    out = {k: np.zeros((m, nv)) for k in POINT_GOALS}
    ln10 = math.log(10.0)
    for kind, shift in (("max_sensitivity", 1.0), ("max_complementary_sensitivity", 0.0),
                        ("disk_margin", 0.5)):
        w = wit[kind]
        cols = np.nonzero(~np.isnan(w))[0]
        if cols.size:
            G, _, dG = _channel_tangent(ch, dsub, w[cols], cols)
            h = shift + G
            dabs = (np.conj(h)[None, :] * dG).real / np.abs(h)[None, :]
            if kind == "disk_margin":
                dabs = -dabs / np.abs(h)[None, :] ** 2
            out[kind][cols] = dabs.T
    for kind in ("phase_margin", "delay_margin", "crossover"):
        w = wit[kind]
        cols = np.nonzero(np.isfinite(w) & (w > 0))[0]
        if not cols.size:
            continue
        G, Gp, dG = _channel_tangent(ch, dsub, w[cols], cols)
        dw = -dG.real / Gp.real[None, :]
        if kind == "crossover":
            out[kind][cols] = dw.T
            continue
        dg = dG + Gp[None, :] * dw
        dphase = (dg / (G * (1.0 + G))[None, :]).imag            # [rad]
        phase = np.angle(G / (1.0 + G))
        if kind == "phase_margin":
            out[kind][cols] = (np.degrees(np.sign(phase))[None, :] * dphase).T
        else:
            dm = np.mod(phase, 2 * math.pi) / w[cols]
            out[kind][cols] = ((dphase - dm[None, :] * dw) / w[cols][None, :]).T
    for kind in ("gain_margin", "gain_reduction_margin"):
        w = wit[kind]
        cols = np.nonzero(~np.isnan(w))[0]
        if not cols.size:
            continue
        G, Gp, dG = _channel_tangent(ch, dsub, w[cols], cols)
        moving = np.isfinite(w[cols]) & (w[cols] > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            dw = np.where(moving[None, :], -dG.imag / Gp.imag[None, :], 0.0)
        g = G.real
        dg = (dG + Gp[None, :] * dw).real
        out[kind][cols] = (20.0 / ln10 * dg * (1.0 / (1.0 + g) - 1.0 / g)[None, :]).T
    return out


def _damping_tangent(lam, V, Vinv, dA, i: int) -> np.ndarray:
    """d zeta of the pole ``lam[i]``: ``d lam = (V^-1 dA V)_ii``."""
    dl = np.einsum("a,vab,b->v", Vinv[i], dA, V[:, i])
    li = lam[i]
    r = abs(li)
    return -dl.real / r + li.real * (np.conj(li) * dl).real / r ** 3


class GoalEvaluator:
    """Every goal of a goal set, for controllers, at fixed (vehicle, arm angle) pairs.

    Each vehicle sample flies the controller built for that vehicle with the observer's
    nominal inertias kept (as a campaign with ``nominal_model = "pinned"`` does): for an
    inertia sample that is the nominal controller; a mass sample changes the
    attitude-command law's mass (``command_linear``), which does not depend on the gains.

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
        self.goals = goals
        self.vehicles = tuple(vehicles)
        self.q1s = tuple(float(q) for q in q1s)
        self.configs = tuple((int(v), int(a)) for v, a in configs) if configs is not None \
            else tuple((v, a) for v in range(len(self.vehicles)) for a in range(len(self.q1s)))
        self._templates: dict = {}
        self._commands: dict = {}
        pts: list[str] = []
        for g in goals.goals:
            if g.kind in POINT_GOALS:
                pts += [p for p in g.points if p not in pts]
        self.points = tuple(pts)

    # -- the closed loops -----------------------------------------------------------------
    def _vehicle_blocks(self, ctrl, v: int) -> dict:
        """The controller's LTI blocks by system name for vehicle ``v``."""
        systems = {s.name: s for s in (ctrl.outer, ctrl.command_linear, ctrl.inner)}
        params = self.vehicles[v]
        if v == 0 or params == ctrl.params:
            return systems
        key = (v, ctrl.config)
        cmd = self._commands.get(key)
        if cmd is None:
            from qarm_ctrl.controller.blocks import attitude_command_linear

            cmd = self._commands[key] = attitude_command_linear(params, ctrl.config)
            if "feedforward" in ctrl.variant:
                from qarm_ctrl.controller.blocks import paper_controller

                config = ctrl.config if ctrl.config.nominal_inertia is not None else \
                    dataclasses.replace(ctrl.config, nominal_inertia=(
                        ctrl.params.I_x, ctrl.params.I_y, ctrl.params.I_z))
                other = paper_controller(params, ctrl.gains, variant=ctrl.variant,
                                         config=config)
                if not _same_matrices(other.inner, ctrl.inner):
                    raise ValueError("a vehicle sample changes the feed-forward's model (the "
                                     "controller's inner block): the fast evaluation flies "
                                     "one inner block for every vehicle; sample a variant "
                                     "without feed-forward")
        systems[cmd.name] = cmd
        return systems

    def _template(self, ctrl, c: int):
        from qarm_ctrl.controller.fast import Connection
        from qarm_ctrl.controller.wiring import closed_loop_wiring, controller_side

        v, a = self.configs[c]
        key = (c, ctrl.variant, ctrl.config,
               tuple((s.nstates, s.ninputs, s.noutputs)
                     for s in (ctrl.outer, ctrl.command_linear, ctrl.inner)))
        t = self._templates.get(key)
        if t is None:
            wiring = closed_loop_wiring(dataclasses.replace(ctrl, params=self.vehicles[v]),
                                        plant="linear", q1=self.q1s[a])
            conn = Connection.from_wiring(wiring)
            slots = {b.system.name: i for i, b in enumerate(wiring.blocks)
                     if b.role == "controller"}
            mats = [tuple(np.asarray(x, dtype=float) for x in
                          (b.system.A, b.system.B, b.system.C, b.system.D))
                    for b in wiring.blocks]
            signals, inputs = list(conn.signals), list(conn.inputs)
            rows = [signals.index(controller_side(p, signals)) for p in self.points]
            cols = [inputs.index(f"{p}_dis") for p in self.points]
            t = self._templates[key] = (conn, slots, mats, rows, cols)
        return t

    def _loops(self, ctrl, tangents):
        out = []
        for c, (v, _) in enumerate(self.configs):
            conn, slots, base, rows, cols = self._template(ctrl, c)
            systems = self._vehicle_blocks(ctrl, v)
            mats = list(base)
            for name, i in slots.items():
                if name not in systems:
                    raise ValueError(f"the controller has no LTI block {name!r}")
                s = systems[name]
                mats[i] = tuple(np.asarray(x, dtype=float) for x in (s.A, s.B, s.C, s.D))
            loop = conn.close(mats)
            d = None
            if tangents is not None:
                nv = len(tangents)
                dm = {}
                for name, i in slots.items():
                    if any(name in t for t in tangents):
                        dm[i] = tuple(np.stack([np.asarray(t[name][q], float) if name in t
                                                else np.zeros_like(mats[i][q])
                                                for t in tangents]) for q in range(4))
                d = _close_tangent(conn, mats, dm, nv)
            out.append((loop, d, rows, cols))
        return out

    # -- the goals --------------------------------------------------------------------------
    def values(self, ctrl, design_values=None, *, tangents=None, value_gradient=None):
        """Goal index -> values, shape (n_configs, n_points_of_goal) (1 column for a goal
        without points; (1, 1) for a ``value`` goal).

        Parameters
        ----------
        ctrl : PaperController
            Built for the nominal vehicle.
        design_values : callable(str) -> float, optional
            The value at a dotted key, for ``value`` goals.
        tangents : sequence of dict, optional
            Directions (e.g. one per solver variable): each a mapping of the controller's
            system names (``"position_pid"``, ``"attitude_command"``, ``"inner"``) to
            the derivatives ``(dA, dB, dC, dD)`` of that block's matrices; a block not
            named does not change.
        value_gradient : callable(str) -> ndarray, optional
            The derivative of the value at a dotted key along each direction (``value``
            goals; zero if not given).

        Returns
        -------
        dict, or (dict, dict) with ``tangents``
            The values, and with ``tangents`` also their derivatives: goal index ->
            array (n_configs, n_points_of_goal, n_directions) -- exact first derivatives
            of the values as computed (where a value is attained at a kink, the
            derivative of the branch attaining it).  Key -1: each closed loop's smallest
            damping ratio (n_configs, 1); key -2: 1.0 where the loop is stable, else 0.0.
        """
        from qarm_ctrl.controller.fast import LinearLoop

        nv = None if tangents is None else len(tangents)
        loops = self._loops(ctrl, tangents)
        per, eigs = [], []
        for loop, d, rows, cols in loops:
            lam, V = np.linalg.eig(loop.A)
            eigs.append((lam, V))
            dsub = None if d is None else (d[0], d[1][:, :, cols], d[2][:, rows, :],
                                           d[3][:, rows][:, :, cols])
            sub = LinearLoop(loop.A, loop.B[:, cols], loop.C[rows], loop.D[np.ix_(rows, cols)],
                             loop.states, tuple(loop.inputs[i] for i in cols),
                             tuple(loop.outputs[i] for i in rows))
            per.append(self._one(sub, lam, V, None if d is None else d[0], dsub, nv))
        out: dict[int, np.ndarray] = {}
        jac: dict[int, np.ndarray] = {}
        for gi, g in enumerate(self.goals.goals):
            if g.kind == "value":
                val = design_values(g.key) if design_values is not None else math.nan
                out[gi] = np.full((1, 1), float(val))
                if nv is not None:
                    grad = np.zeros(nv) if value_gradient is None else \
                        np.asarray(value_gradient(g.key), float)
                    jac[gi] = grad.reshape(1, 1, nv)
            elif g.kind in POINT_GOALS:
                cols = [self.points.index(p) for p in g.points]
                out[gi] = np.array([r[g.kind][cols] for r in per])
                if nv is not None:
                    jac[gi] = np.array([r["d_" + g.kind][cols] for r in per])
            elif g.kind == "damping":
                out[gi] = np.array([r["damping"] for r in per])
                if nv is not None:
                    jac[gi] = np.array([r["d_damping"] for r in per])
            else:   # peak_gain
                pk = [self._peak(loop, g, lam, V, d) for (loop, d, _, _), (lam, V)
                      in zip(loops, eigs, strict=True)]
                out[gi] = np.array([[p[0]] for p in pk])
                if nv is not None:
                    jac[gi] = np.array([[p[1]] for p in pk])
        # per closed loop, for the solver's stability term: the smallest damping ratio
        # (key -1) and whether the loop is stable (key -2; 1 or 0)
        out[-1] = np.array([r["damping"] for r in per])
        out[-2] = np.array([[float(r["stable"][0])] for r in per])
        if nv is not None:
            jac[-1] = np.array([r["d_damping"] for r in per])
            jac[-2] = np.zeros((len(per), 1, nv))
        return out if nv is None else (out, jac)

    def _one(self, loop, lam, V, dA, dsub, nv) -> dict[str, np.ndarray]:
        scale = max(1.0, float(np.abs(lam).max()))
        mod = np.abs(lam)
        zeta = np.where(mod > 1e-12 * scale, -lam.real / np.maximum(mod, 1e-300), 0.0)
        res: dict[str, np.ndarray] = {"damping": np.array([zeta.min()]),
                                      "stable": np.array([lam.real.max() < -1e-9 * scale])}
        m = len(self.points)
        Vinv = None
        if nv is not None:
            i = int(zeta.argmin())
            Vinv = np.linalg.inv(V)
            res["d_damping"] = (np.zeros((1, nv)) if mod[i] <= 1e-12 * scale else
                                _damping_tangent(lam, V, Vinv, dA, i)[None, :])
            for k in POINT_GOALS:
                res["d_" + k] = np.zeros((m, nv))
        if not m:
            return res
        if not res["stable"][0] or np.linalg.cond(V) > 1e10:
            for k in POINT_GOALS:
                res[k] = np.full(m, _BAD[k])
            if res["stable"][0]:            # near-defective: fall back to a dense solve
                ch = _Dense(loop)
                self._margins(ch, ch.dc_diag(), ch.d, np.linalg.eigvals(ch.A), res, dsub, nv)
            return res
        Vinv = np.linalg.inv(V) if Vinv is None else Vinv
        ch = _Modal(loop, lam, V, Vinv)
        return self._margins(ch, ch.dc_diag(), ch.d, lam, res, dsub, nv)

    def _margins(self, ch, G0, Ginf, lam, res, dsub=None, nv=None):
        diag, diag_at = ch.diag, ch.diag_at
        w = _grid(lam)
        G = diag(w)                                       # (n_w, m), G = -L/(1+L)
        m = G.shape[1]
        wit: dict[str, np.ndarray] = {}
        # |S|, |T| = |G| and |S - 1/2| = |G + 1/2| side by side, zoomed together
        shift = np.array([1.0, 0.0, 0.5])

        def peaks(x, c):
            return np.abs(shift[c // m] + diag_at(x, c % m))

        V = np.abs(np.hstack([1.0 + G, G, 0.5 + G]))
        e0 = np.abs(np.concatenate([1.0 + G0, G0, 0.5 + G0]))
        einf = np.abs(np.concatenate([1.0 + Ginf, Ginf, 0.5 + Ginf]))
        top, where = _zoom_max(peaks, w, V)
        where = np.where(e0 > top, 0.0, where)
        top = np.maximum(top, e0)
        where = np.where(einf > top, np.inf, where)
        top = np.maximum(top, einf)
        res["max_sensitivity"] = top[:m]
        res["max_complementary_sensitivity"] = top[m:2 * m]
        res["disk_margin"] = 1.0 / top[2 * m:]
        wit["max_sensitivity"] = where[:m]
        wit["max_complementary_sensitivity"] = where[m:2 * m]
        wit["disk_margin"] = where[2 * m:]
        pm = np.full(m, math.inf)
        dm = np.full(m, math.inf)
        wc = np.full(m, 0.0)
        up = np.full(m, math.inf)           # smallest GM >= 1
        lo = np.full(m, 0.0)                # largest GM < 1
        for k in ("phase_margin", "delay_margin", "crossover", "gain_margin",
                  "gain_reduction_margin"):
            wit[k] = np.full(m, math.nan)
        # gain crossovers |L| = 1  <=>  Re G = -1/2
        f = G.real + 0.5
        ci, cj = np.nonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)
        if ci.size:
            r = _roots(ch, cj, w[ci], w[ci + 1], f[ci, cj], f[ci + 1, cj], "re")
            g = diag_at(r, cj)
            phase = np.degrees(np.angle(g / (1.0 + g)))         # angle(-L) = PM
            delay = np.radians(np.mod(phase, 360.0)) / r
            for k in range(m):
                sel = np.nonzero(cj == k)[0]
                if sel.size:
                    i = sel[np.abs(phase[sel]).argmin()]
                    pm[k], wit["phase_margin"][k] = abs(phase[i]), r[i]
                    i = sel[delay[sel].argmin()]
                    dm[k], wit["delay_margin"][k] = delay[i], r[i]
                    i = sel[r[sel].argmax()]
                    wc[k], wit["crossover"][k] = r[i], r[i]
        # phase crossovers: L real <=> Im G = 0; L < 0 <=> G > 0 or G < -1
        f = G.imag
        # sign changes of round-off (|Im G| ~ 1e-17 where G -> -1 at low frequency) are not
        # crossings
        loud = np.maximum(np.abs(f[:-1]), np.abs(f[1:])) > 1e-10 * np.maximum(1.0, np.abs(G[:-1]))
        ci, cj = np.nonzero((np.sign(f[:-1]) * np.sign(f[1:]) < 0) & loud)
        gm_vals, gm_cols, gm_w = [], [], []
        if ci.size:
            r = _roots(ch, cj, w[ci], w[ci + 1], f[ci, cj], f[ci + 1, cj], "im")
            g = diag_at(r, cj).real
            neg = ((g > 0) | (g < -1)) & (np.abs(g) > 1e-10)   # |L| ~ round-off: no crossing
            gm_vals.append(np.abs(1.0 + g[neg]) / np.maximum(np.abs(g[neg]), 1e-300))
            gm_cols.append(cj[neg])
            gm_w.append(r[neg])
        for ends, at in ((G0, 0.0), (Ginf, math.inf)):     # the ends of the Nyquist curve
            e = np.real(ends)
            neg = ((e > 0) | (e < -1)) & (np.abs(1.0 + e) > 1e-9) & (np.abs(e) > 1e-10)
            gm_vals.append(np.abs(1.0 + e[neg]) / np.maximum(np.abs(e[neg]), 1e-300))
            gm_cols.append(np.nonzero(neg)[0])
            gm_w.append(np.full(int(neg.sum()), at))
        gv, gc, gw = np.concatenate(gm_vals), np.concatenate(gm_cols), np.concatenate(gm_w)
        for k in range(m):
            sel = np.nonzero(gc == k)[0]
            hi, low = sel[gv[sel] >= 1], sel[gv[sel] < 1]
            if hi.size:
                i = hi[gv[hi].argmin()]
                up[k], wit["gain_margin"][k] = gv[i], gw[i]
            if low.size:
                i = low[gv[low].argmax()]
                lo[k], wit["gain_reduction_margin"][k] = gv[i], gw[i]
        with np.errstate(divide="ignore"):
            res["gain_margin"] = 20 * np.log10(up)
            res["gain_reduction_margin"] = 20 * np.log10(lo)
        res["phase_margin"] = pm
        res["delay_margin"] = dm
        res["crossover"] = wc
        if nv is not None:
            for k, v in _margin_tangents(ch, dsub, wit, nv).items():
                res["d_" + k] = v
        return res

    def _peak(self, loop, goal: Goal, lam, V, d=None) -> tuple[float, np.ndarray | None]:
        nv = None if d is None else d[0].shape[0]
        zero = None if nv is None else np.zeros(nv)
        if lam.real.max() >= -1e-9 * max(1.0, float(np.abs(lam).max())):
            return 1e3, zero
        io = loop.outputs.index(goal.output)
        ii = loop.inputs.index(goal.input)
        sub = loop.select([goal.output], [goal.input])
        lo, hi = goal.band
        w = _grid(lam)
        w = np.unique(np.concatenate([w[(w > lo) & (w < hi)],
                                      [x for x in (lo, hi) if 0 < x < math.inf]]))
        if np.linalg.cond(V) < 1e10:
            Vinv = np.linalg.inv(V)
            ch = _Modal(sub, lam, V, Vinv)
        else:
            ch = _Dense(sub)

        def H(x, _cols=None):
            return np.abs(ch.diag_at(x, np.zeros(x.size, dtype=int)))
        vals = H(w)[:, None]
        if w.size:
            best, where = _zoom_max(lambda x, c: H(x), w, vals)
            best, where = float(best[0]), float(where[0])
        else:
            best, where = 0.0, math.nan
        if lo == 0:
            dc = float(abs(sub.D[0, 0] - (sub.C @ np.linalg.solve(sub.A, sub.B))[0, 0]))
            if dc > best:
                best, where = dc, 0.0
        if nv is None or math.isnan(where):
            return best, zero
        dsub = (d[0], d[1][:, :, [ii]], d[2][:, [io], :], d[3][:, [io]][:, :, [ii]])
        G, _, dG = _channel_tangent(ch, dsub, np.array([where]), np.array([0]))
        return best, ((np.conj(G)[None, :] * dG).real / np.abs(G)[None, :])[:, 0]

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


def _same_matrices(a, b) -> bool:
    return all(np.shape(x) == np.shape(y) and np.allclose(x, y, rtol=1e-12, atol=0)
               for x, y in zip((a.A, a.B, a.C, a.D), (b.A, b.B, b.C, b.D), strict=True))


def check_goals(design, goals: GoalSet, *, vehicles: Sequence[int] | None = None,
                arm_angles_deg: Sequence[float] | None = None, progress=None
                ) -> list[GoalValue]:
    """Every goal recomputed on the independent path.

    Margins (gain both ways, phase, delay, disk) from
    :func:`~qarm_ctrl.analysis.margins.allmargin` and Ms from
    :func:`~qarm_ctrl.analysis.survey.margin_survey` (python-control's interconnection
    of the one wiring, every other loop closed); damping, Mt, crossover and peak gains
    from :func:`~qarm_ctrl.controller.loops.closed_loop` and python-control's own
    frequency evaluation.  Each vehicle sample flies the controller built for its
    vehicle with the observer's nominal inertias pinned to the design's
    (``config.nominal_inertia``), as :class:`GoalEvaluator` does.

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
    from qarm_ctrl.controller.blocks import paper_controller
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
        # the controller built for the sample's vehicle, the observer's inertias pinned:
        # what margin_survey builds too (and a campaign with nominal_model = "pinned")
        ctrl = nominal_ctrl if vi == 0 else paper_controller(
            params, design.gains, variant=design.controller, config=pinned)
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
