"""The linear prediction at one campaign sample: closed-loop poles, margins at analysis
points, and where the sample falls on the observer robustness map.

The closed loops come from :mod:`qarm_ctrl.controller.fast` (the one wiring assembled by
numpy, equal to :func:`~qarm_ctrl.controller.loops.closed_loop` to round-off), built from
the sample's controller blocks once for every arm angle and point.  The margins are
:func:`~qarm_ctrl.analysis.margins.allmargin` of the loop it assembles, judged by the
design's requirements as :meth:`Design.margins` would be.  The robustness-map verdict
places the sample's point -- the inertia ratio :math:`J/J_n` of each attitude axis at each
arm angle, the axis's observer bandwidth, the campaign's sample time -- on
:func:`~qarm_ctrl.analysis.robustness.robustness_map`; see docs/campaigns.md.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from qarm_ctrl.campaign.definition import LINEAR_COLUMNS

__all__ = ["linear_columns", "linear_prediction", "axis_inertias", "MapVerdicts",
           "LinearLoops"]

_AXES = ("roll", "pitch", "yaw")
_OMEGA = np.logspace(-3, 4, 400)   # the max-sensitivity grid [rad/s]
_BETTER = {"gain_margin": min, "gain_reduction_margin": max, "phase_margin": min,
           "delay_margin": min, "max_sensitivity": max}
# The map's ratio grid, computed once per process and controller structure; a ratio off
# it, or in a cell whose two ends disagree on stability, is evaluated exactly.
_MAP_RATIOS = np.geomspace(0.1, 10.0, 801)


def linear_columns(points, robustness_map: bool = True) -> list[tuple[str, str]]:
    """The linear columns of a campaign's table and their types, in order.

    Parameters
    ----------
    points : sequence of str
        Analysis points whose margins are computed.
    robustness_map : bool
        Include the robustness-map verdict.
    """
    cols = [("lin_max_real_pole", "float64"), ("lin_stable", "bool"),
            ("lin_worst_q1_deg", "float64")]
    for p in points:
        cols += [(f"lin_{p}_{c}", "float64") for c in LINEAR_COLUMNS]
        cols += [(f"lin_{p}_passed", "bool")]
    if robustness_map:
        cols += [("map_stable", "bool"), ("map_delay_margin", "float64"),
                 ("map_worst_axis", "string")]
        for a in _AXES:
            cols += [(f"map_{a}_ratio", "float64"), (f"map_{a}_delay_margin", "float64")]
    return cols


def axis_inertias(params, q1: float) -> np.ndarray:
    r"""Roll, pitch and yaw inertia [kg m^2] of the vehicle with the arm locked at ``q1``,
    about the system centre of mass: the :math:`J` of each axis's :math:`1/(J s^2)`.

    From Kane's mass matrix at hover: the Schur complement of the translational block,
    :math:`S = M_{rr} - M_{rt} M_{tt}^{-1} M_{tr}`, and :math:`J_i = 1/(S^{-1})_{ii}`
    (the other two axes free).  ``tests/test_campaign_linear.py`` checks it against
    :func:`~qarm_ctrl.linear.transfer.transfer_functions` (a linearisation) to 1e-9.

    Parameters
    ----------
    params : QuadArmParams
    q1 : float
        Arm angle [rad].
    """
    from qarm_ctrl.model.coupled import mass_matrix_forcing

    x = np.zeros(14)
    x[12] = q1
    # Interpreted: 0.1 ms, where loading the compiled kernel in a fresh worker takes seconds.
    M, _ = mass_matrix_forcing(x, np.zeros(8), params, compiled=False)
    S = M[3:6, 3:6] - M[3:6, :3] @ np.linalg.solve(M[:3, :3], M[:3, 3:6])
    return 1.0 / np.diag(np.linalg.inv(S))


class MapVerdicts:
    r"""Robustness-map evaluations of one process.

    For a given axis the map depends on the sample only through the inertia ratio once
    the gains, the controller configuration, the observer's nominal inertia and the
    sample time are fixed -- the usual case of a campaign over the vehicle, where the
    observer's nominal model is pinned.  For the structures registered with
    :meth:`use_grid_for` (a campaign registers its nominal design) the map is computed
    once on :data:`_MAP_RATIOS` and read by interpolation (delay margin linear in
    :math:`\log\rho` between grid ratios that are both stable); a ratio off the grid or
    between a stable and an unstable grid ratio, and every sample of another structure
    (sampled gains, sample time, ...), is evaluated exactly.  Which of the two a sample
    gets depends on the sample alone, so rows do not depend on what a worker ran before.
    """

    def __init__(self) -> None:
        self._grid_keys: set = set()
        self._maps: dict[Any, Any] = {}

    @staticmethod
    def _key(design, axis, sample_time, computation_delay):
        import dataclasses

        cfg = design.config
        J_n = (cfg.nominal_inertia[_AXES.index(axis)] if cfg.nominal_inertia is not None
               else getattr(design.params, {"roll": "I_x", "pitch": "I_y", "yaw": "I_z"}[axis]))
        return (axis, design.gains, dataclasses.replace(cfg, nominal_inertia=None),
                float(J_n), sample_time, bool(computation_delay))

    def use_grid_for(self, design, sample_time: float | None = None,
                     computation_delay: bool = False) -> None:
        """Read the map of this design's structure from a grid (each axis's map is
        computed on first use).

        Parameters
        ----------
        design : Design
        sample_time : float, optional
        computation_delay : bool
        """
        for axis in _AXES:
            self._grid_keys.add(self._key(design, axis, sample_time, computation_delay))

    def _exact(self, design, axis, ratios, sample_time, computation_delay):
        from qarm_ctrl.analysis.robustness import robustness_map

        m = robustness_map(axis, ratios=ratios, bandwidths=[_bandwidth(design, axis)],
                           sample_times=(sample_time,), computation_delay=computation_delay,
                           design=design)
        return m.stable[:, 0, 0, 0, 0].copy(), m.delay_margin[:, 0, 0, 0, 0].copy()

    def evaluate(self, design, axis: str, J: np.ndarray, sample_time: float | None,
                 computation_delay: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(ratio, stable, delay_margin)`` of the axis at each inertia ``J`` [kg m^2].

        Parameters
        ----------
        design : Design
            The sample's design (its gains, configuration, nominal inertia).
        axis : {"roll", "pitch", "yaw"}
        J : ndarray
            The axis's inertia at each arm angle.
        sample_time : float or None
        computation_delay : bool
        """
        key = self._key(design, axis, sample_time, computation_delay)
        rho = np.asarray(J, float) / key[3]
        if key not in self._grid_keys:
            stable, dm = self._exact(design, axis, rho, sample_time, computation_delay)
            return rho, stable, dm
        grid = self._maps.get(key)
        if grid is None:
            grid = self._maps[key] = self._exact(design, axis, _MAP_RATIOS, sample_time,
                                                 computation_delay)
        stable_g, dm_g = grid
        lr, lg = np.log(rho), np.log(_MAP_RATIOS)
        i = np.clip(np.searchsorted(lg, lr) - 1, 0, lg.size - 2)
        inside = (rho >= _MAP_RATIOS[0]) & (rho <= _MAP_RATIOS[-1])
        agree = stable_g[i] == stable_g[i + 1]
        stable = stable_g[i].copy()
        w = (lr - lg[i]) / (lg[i + 1] - lg[i])
        with np.errstate(invalid="ignore"):
            dm = np.where(stable, (1 - w) * dm_g[i] + w * dm_g[i + 1], 0.0)
        exact = ~(inside & agree)
        if exact.any():
            stable[exact], dm[exact] = self._exact(design, axis, rho[exact], sample_time,
                                                   computation_delay)
        return rho, stable, dm


class LinearLoops:
    r"""The linear closed loops of one process's samples, from wirings kept per structure.

    :func:`~qarm_ctrl.controller.wiring.closed_loop_wiring` builds about fifteen
    python-control blocks per loop (3-5 ms at the campaign's load, most of a sample's
    per-angle cost).  For samples of one structure -- the controller blocks' names and
    signals, the rotor lag or none -- at one arm angle and open point, the wiring is
    built once (from the first sample) and each later sample's own blocks are put in by
    name (:func:`~qarm_ctrl.controller.fast.wiring_loop`): its plant linearised at the
    angle (``linearize_hover``, as the wiring makes it), its rotors' linearisation when
    they lag, its controller blocks.  The other blocks (sensors, analysis-point sums) are
    constants.  On first use of a structure the substitute matrices of that first sample
    are checked equal, bit for bit, to the wiring's own; a structure that fails the check
    or holds a block of another role is always wired afresh.  The loops are therefore
    bit-identical to :func:`~qarm_ctrl.controller.fast.closed_loop_matrices` and
    :func:`~qarm_ctrl.controller.fast.loop_matrices` (``tests/test_campaign_linear.py``),
    and a row does not depend on what its worker ran before.
    """

    _FIXED = ("sensors", "point")
    _SAMPLED = ("plant", "controller", "actuator")

    def __init__(self) -> None:
        self._wirings: dict[Any, Any] = {}

    @staticmethod
    def _controller_systems(ctrl) -> dict[str, Any]:
        return {s.name: s for s in (ctrl.outer, ctrl.command_linear, ctrl.inner)}

    def _own(self, ctrl, q1: float, wiring) -> dict[str, tuple]:
        """The sample's matrices of every block that depends on it, by block name."""
        from qarm_ctrl.controller.mixer import COMMAND_NAMES
        from qarm_ctrl.controller.wiring import MIXED
        from qarm_ctrl.linear.linearize import linearize_hover, linearize_rotors

        systems = self._controller_systems(ctrl)
        out = {}
        for b in wiring.blocks:
            if b.role == "plant":
                sys = linearize_hover(ctrl.params, q1=q1, joint="locked", name="plant")
            elif b.role == "controller":
                sys = systems[b.name]
            elif b.role == "actuator":
                sys = linearize_rotors(ctrl.params, q1=q1, inputs=COMMAND_NAMES,
                                       outputs=tuple(MIXED[c] for c in COMMAND_NAMES))
            else:
                continue
            out[b.name] = tuple(np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C,
                                                                     sys.D))
        return out

    def closed_loop(self, ctrl, q1: float, open_at: str | None = None):
        """:func:`~qarm_ctrl.controller.fast.closed_loop_matrices` of ``ctrl`` at ``q1``.

        Parameters
        ----------
        ctrl : PaperController
        q1 : float
            Arm angle [rad].
        open_at : str, optional
            An analysis point to leave open.
        """
        from qarm_ctrl.controller.fast import wiring_loop
        from qarm_ctrl.controller.wiring import closed_loop_wiring
        from qarm_ctrl.model.rotors import has_rotor_lag

        key = (float(q1), open_at, has_rotor_lag(ctrl.params),
               tuple((s.name, tuple(s.input_labels), tuple(s.output_labels),
                      tuple(s.state_labels))
                     for s in self._controller_systems(ctrl).values()))
        wiring = self._wirings.get(key)
        if wiring is None:
            wiring = closed_loop_wiring(ctrl, plant="linear", q1=q1, open_at=open_at)
            usable = all(b.role in self._FIXED + self._SAMPLED and b.kind == "lti"
                         for b in wiring.blocks)
            if usable:
                own = self._own(ctrl, q1, wiring)
                for b in wiring.blocks:
                    if b.name in own:
                        s = b.system
                        usable = usable and all(
                            np.array_equal(np.asarray(m, dtype=float), o)
                            for m, o in zip((s.A, s.B, s.C, s.D), own[b.name], strict=True))
            self._wirings[key] = wiring if usable else False
            return wiring_loop(wiring, open_at)
        if wiring is False:
            return wiring_loop(closed_loop_wiring(ctrl, plant="linear", q1=q1,
                                                  open_at=open_at), open_at)
        return wiring_loop(wiring, open_at, self._own(ctrl, q1, wiring))

    def loop(self, point: str, ctrl, q1: float):
        """:func:`~qarm_ctrl.controller.fast.loop_matrices` of ``ctrl`` at ``q1``.

        Parameters
        ----------
        point : str
            An analysis point.
        ctrl : PaperController
        q1 : float
            Arm angle [rad].
        """
        from qarm_ctrl.controller.fast import open_loop
        from qarm_ctrl.controller.wiring import ANALYSIS_POINTS

        if point not in ANALYSIS_POINTS:
            raise ValueError(f"point = {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
        return open_loop(self.closed_loop(ctrl, q1, open_at=point), point)


def _bandwidth(design, axis: str) -> float:
    return float(getattr(design.gains, {"roll": "g_1", "pitch": "g_2", "yaw": "g_3"}[axis]))


def _margins_at(ctrl, requirements, point: str, q1s, loops: LinearLoops) -> dict[str, Any]:
    from qarm_ctrl.analysis.margins import allmargin

    vals: dict[str, float] = {}
    ok = True
    for q1 in q1s:
        L = loops.loop(point, ctrl, q1)
        lm = allmargin(L.to_statespace())
        ms = float(np.max(np.abs(1.0 / (1.0 + L.response(_OMEGA)[:, 0, 0]))))
        for c in requirements.check(lm, ms):
            if c.name in _BETTER:
                v = float(c.value)
                vals[c.name] = v if c.name not in vals else _BETTER[c.name](vals[c.name], v)
            ok = ok and c.passed
    row = {f"lin_{point}_{c}": vals.get(c, math.nan) for c in LINEAR_COLUMNS}
    row[f"lin_{point}_passed"] = ok
    return row


def linear_prediction(design, q1s, points=(), *, sample_time: float | None = None,
                      computation_delay: bool = False, maps: MapVerdicts | None = None,
                      loops: LinearLoops | None = None) -> dict[str, Any]:
    """The linear columns of one sample (:func:`linear_columns`).

    Parameters
    ----------
    design : Design
        The sample's design (vehicle, gains, configuration, controller).
    q1s : sequence of float
        Arm angles [rad]; poles, margins and map points are taken at each, the worst kept.
    points : sequence of str
        Analysis points whose margins are computed (``allmargin``, the design's
        requirements).
    sample_time : float, optional
        The controller's sample time [s] (the map's sampled loop); continuous by default.
    computation_delay : bool
        One sample of computation delay (with ``sample_time``).
    maps : MapVerdicts, optional
        A process's cache of maps; ``None``: no robustness-map columns.
    loops : LinearLoops, optional
        A process's wirings of the linear loop (the same loops, faster); a fresh one by
        default.

    Returns
    -------
    dict
        ``lin_max_real_pole``, ``lin_stable``, ``lin_worst_q1_deg``, per point the
        margins and ``_passed``; with ``maps``: ``map_stable``, ``map_delay_margin``,
        ``map_worst_axis`` and per axis ``map_<axis>_ratio`` and
        ``map_<axis>_delay_margin`` -- all None for a controller without the observer.
    """
    loops = LinearLoops() if loops is None else loops
    ctrl = design.controller_blocks()  # once, for every angle and point
    row: dict[str, Any] = {}
    worst, worst_q1 = -math.inf, math.nan
    for q1 in q1s:
        re = float(np.max(np.real(loops.closed_loop(ctrl, q1).poles())))
        if re > worst or math.isnan(re):
            worst, worst_q1 = re, q1
    row["lin_max_real_pole"] = worst
    row["lin_stable"] = bool(worst < 0)
    row["lin_worst_q1_deg"] = math.degrees(worst_q1)
    for p in points:
        row.update(_margins_at(ctrl, design.requirements, p, q1s, loops))
    if maps is not None and "dob" in design.controller:
        J = np.array([axis_inertias(design.params, q1) for q1 in q1s])   # (n_q1, 3)
        binding = (math.inf, None)
        all_stable = True
        for k, axis in enumerate(_AXES):
            rho, stable, dm = maps.evaluate(design, axis, J[:, k], sample_time,
                                            computation_delay)
            j = int(np.argmin(np.where(stable, dm, -1.0)))   # an unstable angle binds
            row[f"map_{axis}_ratio"] = float(rho[j])
            row[f"map_{axis}_delay_margin"] = float(dm[j]) if stable[j] else 0.0
            all_stable = all_stable and bool(stable.all())
            if row[f"map_{axis}_delay_margin"] < binding[0]:
                binding = (row[f"map_{axis}_delay_margin"], axis)
        row["map_stable"] = all_stable
        row["map_delay_margin"] = float(binding[0])
        row["map_worst_axis"] = binding[1]
    return row
