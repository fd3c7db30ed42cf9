r"""Closed loops of the linearised vehicle with the paper's controller, with analysis points.

:func:`closed_loop` interconnects, by signal name, the locked-joint linearisation of
the vehicle (:func:`~qarm_ctrl.linear.linearize.linearize_hover`) with the blocks of
:func:`~qarm_ctrl.controller.blocks.paper_controller`, through the one wiring
(:func:`~qarm_ctrl.controller.wiring.closed_loop_wiring`) that the simulation engines
run with the nonlinear plant.  Analysis points (``T``, ``tau_x``, ``tau_y``, ``tau_z``
at the plant inputs; ``ax``, ``ay``, ``az`` at the acceleration commands) are summing
blocks ``plant side = controller side + <point>_dis``; ``open_at=point`` leaves one
open and :func:`loop_transfer` returns :math:`L = -(\text{controller side} \leftarrow
\text{plant side})`, so that :math:`S = 1/(1 + L)`.  Measurement noise enters at
``<state>_noise``.  See docs/controller.md.

**The sampled loop.**  With a sampled digital controller (``digital.attitude_rate >
0``, a design's ``[digital]`` table) both functions return the loop in discrete time
(:func:`sampled_wiring`): the continuous part of the wiring (plant, lagging rotors,
sensors, analysis points) discretised as one system with a zero-order hold at the base
period, each controller block discretised (ZOH, :func:`~qarm_ctrl.sensing.discrete.discretize`)
at its rate group's period, its output held between its ticks and, with
``computation_delay``, applied one of its own ticks later.  A loop is opened at the
held command (the ZOH's input), where a sampled loop's signal is a sequence.  With a
position group slower than the attitude group the loop is periodic; it is lifted over
one position period (exact, :math:`T_p`) for the closed loop and the position points
``ax, ay, az``, and the attitude points are analysed at the attitude rate with the
position PID run at that rate too, an approximation; :func:`periodic_margins` gives the
exact gain and delay margins of the periodic loop at any point (docs/sensing.md, "The
sampled loop's analysis").
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import control
import numpy as np

from qarm_ctrl.controller.blocks import (
    VARIANTS,
    ControllerConfig,
    PaperController,
    paper_controller,
)
from qarm_ctrl.controller.digital import DigitalConfig, rate_group
from qarm_ctrl.controller.fast import LinearLoop, assemble
from qarm_ctrl.controller.wiring import (
    ANALYSIS_POINTS,
    FORCE_INPUTS,
    MEASURED,
    MIXED,
    REFERENCE_INPUTS,
    Block,
    Wiring,
    closed_loop_wiring,
    controller_side,
)
from qarm_ctrl.design import Design, resolve_design
from qarm_ctrl.params import ControllerGains, QuadArmParams

__all__ = ["ANALYSIS_POINTS", "REFERENCE_INPUTS", "FORCE_INPUTS", "MEASURED", "closed_loop",
           "loop_transfer", "SampledWiring", "sampled_wiring", "open_at_command",
           "sampled_loop", "PeriodicMargins", "periodic_margins", "estimator_loop_is_lti"]

#: The controller signals every closed loop reports besides the plant's outputs.
CONTROLLER_OUTPUTS = ("T_cmd", "tau_x_cmd", "tau_y_cmd", "tau_z_cmd", "ax_d", "ay_d", "az_d",
                      "phi_d", "theta_d")


def closed_loop(
    params: QuadArmParams | Design | None = None,
    gains: ControllerGains | None = None,
    *,
    controller: str | None = None,
    config: ControllerConfig | None = None,
    q1: float = -math.pi / 2,
    open_at: str | None = None,
    ctrl: PaperController | None = None,
    digital: DigitalConfig | None = None,
    sensors=None,
    estimators=None,
) -> control.LinearICSystem | control.StateSpace:
    """The linear closed loop of the vehicle (arm locked at ``q1``) and the controller.

    Continuous time for the paper's continuous controller; discrete time for a sampled
    one (``digital``, or the design's ``[digital]`` table): see :func:`sampled_loop`.

    Parameters
    ----------
    params, gains, config
        As for :func:`~qarm_ctrl.controller.blocks.paper_controller`; ``params`` may be a
        :class:`~qarm_ctrl.design.Design` instead (then not ``gains`` or ``config``).
    controller : {"baseline", "dob", "feedforward", "dob+feedforward"}, optional
        The design's, else ``"dob"``.
    q1 : float
        Arm angle of the linearisation [rad].
    open_at : str, optional
        One of :data:`ANALYSIS_POINTS` to leave open.
    ctrl : PaperController, optional
        Prebuilt controller blocks (then ``params``, ``gains``, ``controller`` and
        ``config`` are taken from it).
    digital : DigitalConfig, optional
        The digital controller; the design's (``params`` a Design), else the
        continuous-time one.  Sampled: the result is discrete-time, with ``dt`` the
        base period, or with a slower position group the position period (the loop
        lifted over it: inputs held over the period, outputs at its start).
        With ``estimation = "estimators"`` the controller reads the estimators
        (:func:`~qarm_ctrl.controller.wiring.estimator_blocks`).
    sensors : SensorSuite, optional
        The sensors the estimators read; the design's, else the default suite.
    estimators : EstimatorConfig, optional
        The estimators' settings; the design's, else the defaults.

    Returns
    -------
    control.LinearICSystem or control.StateSpace
        Inputs: the references :data:`REFERENCE_INPUTS`, the end-effector force
        ``fe_x, fe_y, fe_z`` (acting on the plant and, with feed-forward, read by
        the controller), the disturbance inputs ``<point>_dis`` of every closed
        point, the measurement-noise inputs ``<state>_noise``, and for an open
        point its plant-side signal.  Outputs: the plant's
        outputs (states and end-effector position), the controller signals
        ``T_cmd, tau_*_cmd, ax_d, ay_d, az_d, phi_d, theta_d`` and, with lagging
        rotors (``params.tau_m > 0``), their wrench ``T_rot, tau_*_rot`` (the
        controller side of the wrench points:
        :func:`~qarm_ctrl.controller.wiring.controller_side`).  All in deviation
        variables about the hover trim.  With the estimators also their estimates
        ``<state>_hat``, and the noise inputs are the sensors' ``<sensor output>_noise``
        (``wx_gyro_noise``, ..., ``z_fix_noise``).
    """
    if isinstance(params, Design):
        design = params
        params, gains, config = resolve_design(design, None, gains, config)
        controller = controller or design.controller
        digital = design.digital if digital is None else digital
        sensors = design.sensors if sensors is None else sensors
        estimators = design.estimators if estimators is None else estimators
    controller = controller or "dob"
    if ctrl is None:
        if controller not in VARIANTS:
            raise ValueError(f"controller = {controller!r}: must be one of {', '.join(VARIANTS)}")
        ctrl = paper_controller(params, gains, variant=controller, config=config)
    if digital is not None and _check_digital(digital).sampled:
        loop = sampled_loop(ctrl, digital, q1=q1, open_at=open_at, sensors=sensors,
                            estimators=estimators)
        return _named(loop, _closed_outputs(loop, open_at), None,
                      f"closed_loop_{ctrl.variant}_sampled")
    wiring = closed_loop_wiring(ctrl, plant="linear", q1=q1, open_at=open_at,
                                **_estimation(digital, sensors, estimators))
    outputs = list(wiring.block("plant").outputs) + list(CONTROLLER_OUTPUTS)
    outputs += [f"{s}_hat" for s in MEASURED if wiring.produces(f"{s}_hat")]
    # Lagging rotors: their wrench, the controller side of the wrench points.
    outputs += [s for s in MIXED.values() if wiring.produces(s)]
    if open_at is not None:
        ctrl_side = wiring.controller_side(open_at)
        if ctrl_side not in outputs:
            outputs.append(ctrl_side)
    return wiring.interconnect(outputs)


def estimator_loop_is_lti(point: str, ctrl: PaperController, digital: DigitalConfig,
                          sensors=None, q1: float = -math.pi / 2) -> tuple[bool, int, int]:
    """Whether the sampled loop with the estimators, opened at ``point``, lifted over its
    period is the loop itself: its command is held over the whole period.

    Parameters
    ----------
    point : str
    ctrl : PaperController
    digital : DigitalConfig
        Sampled, ``estimation = "estimators"``.
    sensors : SensorSuite, optional
    q1 : float
        Arm angle [rad].

    Returns
    -------
    (bool, int, int)
        The verdict, the period and the command's hold [base ticks].
    """
    from qarm_ctrl.sensing.sensors import SensorSuite

    sensors = SensorSuite() if sensors is None else sensors
    command = ANALYSIS_POINTS[point][0]
    wiring = closed_loop_wiring(ctrl, plant="linear", q1=q1)
    group = rate_group(wiring.producer(command)[0].name)
    ticks = digital.ticks(sensors)
    if group == "attitude" and digital.multirate:
        ticks["position"] = ticks["attitude"]      # as sampled_loop analyses it
    cycles = sensors.ticks(digital.base_rate(sensors))
    period = math.lcm(*ticks.values(), cycles["position"],
                      cycles["heading"] if cycles["heading"] > 1 else 1)
    return period == ticks[group], period, ticks[group]


def _check_lifted(loop, point, ctrl, digital, sensors, q1) -> None:
    ok, period, hold = estimator_loop_is_lti(point, ctrl, digital, sensors, q1)
    if not ok:
        raise ValueError(
            f"point = {point!r}: the sampled loop with the estimators repeats every {period} "
            f"base ticks (the fix and heading cycles) while {ANALYSIS_POINTS[point][0]} is "
            f"held for {hold}: opened there it is periodic, not LTI, and has no loop "
            "transfer; periodic_margins (Design.margins) gives its exact gain and "
            "whole-tick delay margins, and closed_loop its lifted stability")


def _estimation(digital: DigitalConfig | None, sensors, estimators) -> dict:
    """``closed_loop_wiring``'s estimator arguments for ``digital``: none unless it reads
    the estimators (then the given or default sensors and settings)."""
    if digital is None or not digital.uses_estimators:
        return {}
    from qarm_ctrl.sensing.config import EstimatorConfig
    from qarm_ctrl.sensing.sensors import SensorSuite

    suite = SensorSuite() if sensors is None else sensors
    digital.base_rate(suite)           # the rates must divide the IMU's (names the key)
    return {"estimators": EstimatorConfig() if estimators is None else estimators,
            "suite": suite}



def loop_transfer(point: str, params: QuadArmParams | Design | None = None,
                  gains: ControllerGains | None = None, *, controller: str | None = None,
                  config: ControllerConfig | None = None, q1: float = -math.pi / 2,
                  ctrl: PaperController | None = None,
                  digital: DigitalConfig | None = None, sensors=None,
                  estimators=None) -> control.StateSpace:
    """Loop transfer at an analysis point with every other loop closed.

    In discrete time for a sampled controller (``digital``, or the design's
    ``[digital]`` table), opened at the held command: :func:`sampled_loop`.

    Returns the SISO :math:`L(s) = -(\\text{controller side} \\leftarrow
    \\text{plant side})` as a state-space model, so that the loop closed at the
    point is stable exactly when :math:`1 + L` has no zeros in the right half plane
    given L's unstable poles (negative-feedback convention).

    Parameters
    ----------
    point : str
        One of :data:`ANALYSIS_POINTS`: where the loop is opened.
    params, gains, config
        As for :func:`closed_loop` (``params`` may be a Design).
    controller : {"baseline", "dob", "feedforward", "dob+feedforward"}, optional
    q1 : float
        Arm angle of the linearisation [rad].
    ctrl : PaperController, optional
        Prebuilt controller blocks (then ``params``, ``gains``, ``controller`` and
        ``config`` are taken from it).
    digital : DigitalConfig, optional
        As for :func:`closed_loop`.
    sensors : SensorSuite, optional
        As for :func:`closed_loop`.
    estimators : EstimatorConfig, optional
        As for :func:`closed_loop`.

    Returns
    -------
    control.StateSpace
        :math:`L`, from the plant side (input) to the controller side (output);
        discrete-time (``dt`` the period of the point's rate group) when sampled.

    Examples
    --------
    >>> L = loop_transfer("tau_y", controller="baseline")
    >>> L.ninputs, L.noutputs
    (1, 1)
    """
    if isinstance(params, Design):
        digital = params.digital if digital is None else digital
        sensors = params.sensors if sensors is None else sensors
        estimators = params.estimators if estimators is None else estimators
    if digital is not None and _check_digital(digital).sampled:
        if point not in ANALYSIS_POINTS:
            raise ValueError(f"point = {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
        if ctrl is None:
            if isinstance(params, Design):
                ctrl = params.controller_blocks() if controller is None else paper_controller(
                    params.params, params.gains, variant=controller, config=params.config)
            else:
                ctrl = paper_controller(params, gains, variant=controller or "dob",
                                        config=config)
        ctrl_side, plant_side = ANALYSIS_POINTS[point]
        loop = sampled_loop(ctrl, digital, q1=q1, open_at=point, sensors=sensors,
                            estimators=estimators).select([ctrl_side],
                                                                        [plant_side])
        if digital.uses_estimators:
            _check_lifted(loop, point, ctrl, digital, sensors, q1)
        return control.ss(loop.A, loop.B, -loop.C, -loop.D, loop_dt(loop),
                          inputs=[plant_side], outputs=[ctrl_side], name=f"L_{point}")
    continuous = (DigitalConfig(estimation="estimators")
                  if digital is not None and digital.uses_estimators else DigitalConfig())
    sys = closed_loop(params, gains, controller=controller, config=config, q1=q1,
                      open_at=point, ctrl=ctrl, digital=continuous, sensors=sensors,
                      estimators=estimators)
    ctrl_side, plant_side = ANALYSIS_POINTS[point]
    # With lagging rotors the loop's controller side is the rotors' wrench (T_rot, ...);
    # L keeps the command's name.
    read = controller_side(point, sys.output_labels)
    sub = sys[sys.output_labels.index(read), sys.input_labels.index(plant_side)]
    L = control.ss(-control.ss(sub))
    return control.ss(L.A, L.B, L.C, L.D, inputs=[plant_side], outputs=[ctrl_side],
                      name=f"L_{point}")


# --------------------------------------------------------------------------------------
# The sampled loop
# --------------------------------------------------------------------------------------
def _check_digital(digital) -> DigitalConfig:
    if not isinstance(digital, DigitalConfig):
        raise ValueError(f"digital = {digital!r}: must be a DigitalConfig (a design's "
                         "[digital] table)")
    return digital


def loop_dt(loop: LinearLoop) -> float:
    """The sample period of a loop from :func:`sampled_loop` [s]."""
    return float(getattr(loop, "dt", 0.0))


@dataclass(frozen=True, eq=False)
class SampledLoop(LinearLoop):
    """A :class:`~qarm_ctrl.controller.fast.LinearLoop` in discrete time.

    Attributes
    ----------
    dt : float
        Its sample period [s].
    plant_outputs : tuple of str
        The vehicle's outputs among :attr:`outputs` (states, end-effector position).
    """

    dt: float = 0.0
    plant_outputs: tuple = ()

    def select(self, outputs=None, inputs=None) -> SampledLoop:
        """The channels from ``inputs`` to ``outputs``, still sampled.

        Parameters
        ----------
        outputs, inputs : iterable of str, optional
        """
        sub = LinearLoop.select(self, outputs, inputs)
        return SampledLoop(sub.A, sub.B, sub.C, sub.D, sub.states, sub.inputs, sub.outputs,
                           self.dt, self.plant_outputs)


@dataclass(frozen=True, eq=False)
class SampledWiring:
    """A wiring sampled on the base clock, and how its controller blocks tick.

    Attributes
    ----------
    wiring : Wiring
        Discrete-time at :attr:`dt`: the continuous part as one block ``"plant"``
        (zero-order hold), each controller block in its *update* form (what it does
        on a tick of its group).
    dt : float
        The base period [s].
    ticks : dict of str to int
        Controller block -> base ticks per tick of its group.
    hold : dict of str to tuple of ndarray
        Controller block -> its *hold* form ``(A, B, C, D)`` (state frozen, output
        the held value), for the base ticks on which its group does not tick.
    phases : dict of str to list of tuple of ndarray
        Block -> its ``(A, B, C, D)`` on base tick ``k`` at ``phases[name][k % n]``: the
        blocks that change from tick to tick on the sensors' own cycle (the position
        Kalman filter, correcting when a fix arrives; the held heading).
    """

    wiring: Wiring
    dt: float
    ticks: dict
    hold: dict
    phases: dict = dataclasses.field(default_factory=dict)

    @property
    def period(self) -> int:
        """Base ticks after which the tick pattern repeats (the least common multiple of
        the groups' ticks and the sensors' cycles)."""
        return math.lcm(*self.ticks.values(), *(len(v) for v in self.phases.values()), 1)

    def tick_loops(self) -> list[LinearLoop]:
        """The closed loop of each base tick of one :attr:`period` (tick 0: every
        group ticks and every sensor samples)."""
        out = []
        for k in range(self.period):
            held = {n: m for n, m in self.hold.items() if k % self.ticks[n]}
            held.update({n: m[k % len(m)] for n, m in self.phases.items()})
            out.append(assemble(self.wiring, held))
        return out

    def lifted(self) -> SampledLoop:
        r"""The loop over one :attr:`period` :math:`P`: inputs held over it, outputs at
        its first tick; exact, since the tick pattern repeats with it.

        .. math::

            X_{j+1} = \Phi X_j + \Gamma w_j,\quad y_j = C_0 X_j + D_0 w_j,\qquad
            \Phi = A_{P-1}\cdots A_0,\quad
            \Gamma = \sum_k A_{P-1}\cdots A_{k+1} B_k
        """
        loops = self.tick_loops()
        first = loops[0]
        Phi, Gam = first.A, first.B
        for lp in loops[1:]:
            Phi, Gam = lp.A @ Phi, lp.A @ Gam + lp.B
        return SampledLoop(Phi, Gam, first.C, first.D, first.states, first.inputs,
                           first.outputs, self.dt * self.period)


def _zoh(A, B, C, D, Ts: float, inputs, outputs, states, name: str) -> control.StateSpace:
    from qarm_ctrl.sensing.discrete import discretize

    cont = control.ss(A, B, C, D, inputs=list(inputs), outputs=list(outputs),
                      states=list(states) or None, name=name)
    if not cont.nstates:
        return control.ss(np.zeros((0, 0)), np.zeros((0, len(inputs))),
                          np.zeros((len(outputs), 0)), D, Ts, inputs=list(inputs),
                          outputs=list(outputs), name=name)
    return discretize(cont, Ts, "zoh", name=name)


def _continuous_part(wiring: Wiring) -> list[Block]:
    """The blocks that see continuous signals: every non-controller block with states,
    and the static ones between them (a summing point between the lagging rotors and
    the plant).  The rest of the static blocks (sensors, the points at held commands)
    act on sampled signals only."""
    other = [b for b in wiring.blocks if b.role not in ("controller", "estimator")]
    part = {b.name for b in other if b.nstates}
    grown = True
    while grown:
        grown = False
        out_of = {s for b in other if b.name in part for s in b.outputs}
        read_by = {u for b in other if b.name in part for u in b.inputs}
        for b in other:
            if b.name not in part and set(b.inputs) & out_of and set(b.outputs) & read_by:
                part.add(b.name)
                grown = True
    return [b for b in wiring.blocks if b.name in part]


def sampled_wiring(wiring: Wiring, digital: DigitalConfig, *, sensors=None, estimators=None,
                   g: float | None = None) -> SampledWiring:
    """The wiring with the digital controller ``digital``: every part sampled exactly.

    The continuous part (the plant, lagging rotors, and the static blocks between
    them) becomes one block ``"plant"``, its closed interconnection discretised with a
    zero-order hold at the base period (its inputs, the controller's commands and the
    loop's inputs, held between base ticks); the other static blocks (sensors, the
    analysis points at held commands) stay as they are, on sampled signals;
    each controller block is discretised (ZOH) at its rate group's period
    (:func:`~qarm_ctrl.controller.digital.rate_group`) and, when that is more than one
    base tick or with ``computation_delay``, gets hold states ``h`` for its outputs:

    * tick of its group: ``x+ = Ad x + Bd u``, ``h+ = C x + D u``, output ``C x + D u``
      (or ``h``, the previous tick's, with ``computation_delay``, for the outputs that
      leave the group: the group's blocks read each other's outputs of the same tick);
      with computation delay and more than one base tick per tick, ``a+ = h`` too;
    * other base ticks: ``x+ = x``, ``h+ = h``, ``a+ = a``, output ``h`` (``a``,
      the value applied since the group's last tick, for a delayed output).

    **With the estimators** (``digital.estimation = "estimators"``, a wiring built with
    ``closed_loop_wiring(estimators=...)``) the base rate is the IMU's and each sensor
    and estimator runs as the simulation's sensing stage does
    (:func:`~qarm_ctrl.sensing.kernels.sensor_tick_kernel`), on every base tick ``k``:
    the sensors read the plant at ``t_k`` (the specific force from the left: its
    feedthrough from the commands is the previous tick's, the input held over the step
    that ends at ``t_k``); the heading is sampled every ``sensors.heading`` period and
    held (block ``heading_hold``); the complementary filter is
    :func:`~qarm_ctrl.sensing.discrete.discretize` of its linear block at the base
    period (the Jacobian of its step); the position Kalman filter is
    :meth:`~qarm_ctrl.sensing.estimators.PositionKalmanFilter.tick_blocks` (a fix every
    ``N`` ticks, used ``delay`` ticks after it is taken), in :attr:`SampledWiring.phases`.

    Parameters
    ----------
    wiring : Wiring
        A linear wiring (:func:`~qarm_ctrl.controller.wiring.closed_loop_wiring` with
        ``plant="linear"``), continuous time.
    digital : DigitalConfig
        Sampled (``attitude_rate > 0``).
    sensors : SensorSuite, optional
        With estimator blocks in the wiring: the suite they were built for (the default
        suite if not given).
    estimators : EstimatorConfig, optional
        With estimator blocks: their settings (the defaults if not given).
    g : float, optional
        With estimator blocks: the plant's gravitational acceleration [m/s²].

    Returns
    -------
    SampledWiring

    Raises
    ------
    ValueError
        For a continuous-time ``digital``; a wiring with estimator blocks and a
        ``digital`` that does not read them, or the other way round; a sensor rate
        that is not whole base ticks (naming the key).
    """
    digital = _check_digital(digital)
    if not digital.sampled:
        raise ValueError("digital.attitude_rate = 0: a continuous-time controller has no "
                         "sampled wiring")
    has_estimators = any(b.role == "estimator" for b in wiring.blocks)
    if has_estimators != digital.uses_estimators:
        raise ValueError(f"digital.estimation = {digital.estimation!r} but the wiring "
                         f"{wiring.name!r} " + ("has" if has_estimators else "has no")
                         + " estimator blocks: build it with closed_loop_wiring(estimators=...)"
                         " for 'estimators', without for 'true-state'")
    if has_estimators:
        from qarm_ctrl.sensing.config import EstimatorConfig
        from qarm_ctrl.sensing.sensors import SensorSuite

        sensors = SensorSuite() if sensors is None else sensors
        estimators = EstimatorConfig() if estimators is None else estimators
        if g is None:
            raise ValueError("sampled_wiring: give g= (the plant's) with estimator blocks")
        wiring, phases = _sampled_sensing(wiring, digital, sensors, estimators, float(g))
    base = digital.base_rate(sensors)
    dt = 1.0 / base
    group_ticks = digital.ticks(sensors)
    cont = _continuous_part(wiring)
    produced = {s for b in cont for s in b.outputs}
    inputs = tuple(dict.fromkeys(u for b in cont for u in b.inputs if u not in produced))
    part = assemble(Wiring(tuple(cont), inputs, wiring.name + "_continuous_part"))
    delim = control.config.defaults["iosys.state_name_delim"]
    states = [s.removeprefix("plant" + delim) for s in part.states]
    plant = _zoh(part.A, part.B, part.C, part.D, dt, part.inputs, part.outputs, states,
                 "plant")
    blocks = [Block(plant, "lti", "plant")]
    names = {b.name for b in cont}
    for b in wiring.blocks:          # static blocks between sampled signals: as they are
        if b.role == "estimator":       # the sensing stage: discrete at the base period
            blocks.append(b)
            continue
        if b.role != "controller" and b.name not in names:
            blocks.append(Block(control.ss(np.zeros((0, 0)), np.zeros((0, len(b.inputs))),
                                           np.zeros((len(b.outputs), 0)),
                                           np.asarray(b.system.D, float), dt,
                                           inputs=list(b.inputs), outputs=list(b.outputs),
                                           name=b.name), "lti", b.role))
    ticks, hold = {}, {}
    group_of = {b.name: rate_group(b.name) for b in wiring.blocks if b.role == "controller"}
    for b in wiring.blocks:
        if b.role != "controller":
            continue
        n = group_ticks[group_of[b.name]]
        sysd = _zoh(*(np.asarray(m, float) for m in (b.system.A, b.system.B, b.system.C,
                                                      b.system.D)),
                    n * dt, b.inputs, b.outputs, b.states, b.name)
        ticks[b.name] = n
        # With computation delay, what leaves the group (read by another group, the
        # vehicle, a point, or nobody: an output of the loop) is the previous tick's;
        # what the group's own blocks read is of this tick.
        delayed = np.array([digital.computation_delay and not (
            (readers := [r for r in wiring.blocks if y in r.inputs])
            and all(group_of.get(r.name) == group_of[b.name] for r in readers))
            for y in b.outputs], dtype=bool)
        if n == 1 and not delayed.any():
            sysd = control.ss(sysd.A, sysd.B, sysd.C, sysd.D, dt, inputs=list(b.inputs),
                              outputs=list(b.outputs), states=list(b.states) or None,
                              name=b.name)
            blocks.append(Block(sysd, "lti", "controller"))
            continue
        Ad, Bd, C, D = (np.asarray(m, float) for m in (sysd.A, sysd.B, sysd.C, sysd.D))
        nx, ny, nu = Ad.shape[0], C.shape[0], Bd.shape[1]
        # states [x, h, a]: h the outputs computed at the group's last tick (every
        # output if the group skips base ticks, else the delayed ones), a the delayed
        # outputs' values applied since that tick (only if the group skips base ticks)
        h_of = list(range(ny)) if n > 1 else [i for i in range(ny) if delayed[i]]
        a_of = [i for i in range(ny) if delayed[i]] if n > 1 else []
        nh, na = len(h_of), len(a_of)
        Z, eye = np.zeros, np.eye
        Sh, Sa = eye(ny)[h_of], eye(ny)[a_of]            # output -> its h / a row
        Au = np.block([[Ad, Z((nx, nh)), Z((nx, na))],
                       [Sh @ C, Z((nh, nh)), Z((nh, na))],
                       [Z((na, nx)), Sa @ Sh.T, Z((na, na))]])
        Bu = np.vstack([Bd, Sh @ D, Z((na, nu))])
        h_out = np.hstack([Z((ny, nx)), Sh.T, Z((ny, na))])     # y_i = h_i (if kept)
        Cu = np.where(delayed[:, None], h_out, np.hstack([C, Z((ny, nh + na))]))
        Du = np.where(delayed[:, None], 0.0, D)
        names = [*b.states, *(f"{b.outputs[i]}_held" for i in h_of),
                 *(f"{b.outputs[i]}_applied" for i in a_of)]
        sysu = control.ss(Au, Bu, Cu, Du, dt, inputs=list(b.inputs), outputs=list(b.outputs),
                          states=names, name=b.name)
        blocks.append(Block(sysu, "lti", "controller"))
        if n > 1:
            a_out = np.hstack([Z((ny, nx + nh)), Sa.T])
            Ch = np.where(delayed[:, None], a_out, h_out)
            m = nx + nh + na
            hold[b.name] = (eye(m), Z((m, nu)), Ch, Z((ny, nu)))
    return SampledWiring(Wiring(tuple(blocks), wiring.inputs, wiring.name + "_sampled"),
                         dt, ticks, hold, phases if has_estimators else {})


def _sampled_sensing(wiring: Wiring, digital: DigitalConfig, sensors, estimators,
                     g: float) -> tuple[Wiring, dict]:
    """The wiring's sensors and estimators as they run at the base rate
    (:func:`sampled_wiring`): the wiring with the estimators discrete, the sensors'
    held and previous-tick blocks added, and the blocks that change with the tick."""
    from qarm_ctrl.sensing.discrete import discretize

    base = digital.base_rate(sensors)
    if abs(sensors.accel.rate - sensors.gyro.rate) > 1e-9 * sensors.gyro.rate:
        raise ValueError(f"sensors.accel.rate = {sensors.accel.rate!r}: must equal "
                         f"sensors.gyro.rate = {sensors.gyro.rate:g} Hz (the complementary "
                         "filter steps on both at every IMU tick)")
    dt = 1.0 / base
    ticks = sensors.ticks(base)
    cf, kf = estimators.build(sensors, g)
    cont = {s for b in _continuous_part(wiring) for s in b.outputs}
    plant_inputs = set(wiring.block("plant").inputs)
    meas = wiring.block("sensors")
    # the specific force at t_k from the left: the inputs held over the step that ends
    # there, for those the sampled part writes (a held command; not the lagging rotors'
    # wrench, which is continuous)
    late = [u for u in meas.inputs if u in plant_inputs and u not in cont]
    blocks, phases = [], {}
    for b in wiring.blocks:
        if b is meas:
            blocks.append(b.renamed({u: f"{u}_prev" for u in late}))
        elif b.name == "attitude_estimator":
            sysd = discretize(cf.linear_block(), dt)
            if ticks["heading"] > 1:
                b2 = Block(sysd, "lti", "estimator").renamed(
                    {"psi_heading": "psi_heading_held"})
                blocks.append(b2)
            else:
                blocks.append(Block(sysd, "lti", "estimator"))
        elif b.name == "position_estimator":
            tb = kf.tick_blocks()
            blocks.append(Block(tb[0], "lti", "estimator"))
            phases[b.name] = [tuple(np.asarray(m, float) for m in (t.A, t.B, t.C, t.D))
                              for t in tb]
        else:
            blocks.append(b)
    if late:
        n = len(late)
        prev = control.ss(np.zeros((n, n)), np.eye(n), np.eye(n), np.zeros((n, n)), dt,
                          inputs=late, outputs=[f"{u}_prev" for u in late],
                          states=[f"{u}_prev" for u in late], name="sensor_prev")
        blocks.append(Block(prev, "lti", "estimator"))
    nh = ticks["heading"]
    if nh > 1:
        sample = tuple(np.array(m, float) for m in ([[0.0]], [[1.0]], [[0.0]], [[1.0]]))
        keep = tuple(np.array(m, float) for m in ([[1.0]], [[0.0]], [[1.0]], [[0.0]]))
        hold = control.ss(*sample, dt, inputs=["psi_heading"], outputs=["psi_heading_held"],
                          states=["psi_heading_held"], name="heading_hold")
        blocks.append(Block(hold, "lti", "estimator"))
        phases["heading_hold"] = [sample] + [keep] * (nh - 1)
    return Wiring(tuple(blocks), wiring.inputs, wiring.name), phases


def open_at_command(wiring: Wiring, point: str) -> Wiring:
    """The closed ``wiring`` opened at the command of ``point``, the held signal a
    sampled controller writes (``T_cmd``, ``tau_y_cmd``, ``ax_d``, ...).

    Its summing block ``ap_<point>`` is left out: the loop input named for the point's
    plant side (``tau_y``, ``ax``, ...) drives what read the command, and what read the
    plant side reads what the summing block added (the command itself, or with lagging
    rotors their wrench, ``tau_y_rot``).  Without rotors this is the wiring of
    ``closed_loop_wiring(open_at=point)``; with them the rotors are inside the loop
    opened here, as they are in the continuous loop opened at their wrench.

    Parameters
    ----------
    wiring : Wiring
        With every analysis point closed.
    point : str
        One of :data:`ANALYSIS_POINTS`.
    """
    if point not in ANALYSIS_POINTS:
        raise ValueError(f"point = {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    command, plant_side = ANALYSIS_POINTS[point]
    ap = wiring.block(f"ap_{point}")
    summed = ap.inputs[0]                     # the command, or the rotors' wrench
    blocks = []
    for b in wiring.blocks:
        if b is ap:
            continue
        mapping = {}
        if summed != command and command in b.inputs and b.role != "controller":
            mapping[command] = plant_side
        if summed != command and plant_side in b.inputs:
            mapping[plant_side] = summed
        blocks.append(b.renamed(mapping))
    inputs = [s for s in wiring.inputs if s != f"{point}_dis"] + [plant_side]
    return Wiring(tuple(blocks), tuple(inputs), f"{wiring.name}_open_{point}")


def sampled_loop(ctrl: PaperController, digital: DigitalConfig, *,
                 q1: float = -math.pi / 2, open_at: str | None = None, sensors=None,
                 estimators=None) -> SampledLoop:
    """The linear loop with the digital controller ``digital``, in discrete time.

    * Every group at one rate (``position_rate`` 0 or equal to ``attitude_rate``):
      exact, at the base period.
    * A slower position group: the loop repeats every position period :math:`T_p`;
      the closed loop (``open_at=None``) and the loops opened at the position points
      (``ax, ay, az``: the held ``ax_d`` is constant over :math:`T_p`) are lifted over
      it (:meth:`SampledWiring.lifted`), exact at the position ticks.  A loop opened at
      an attitude point (``T, tau_*``) is analysed at the attitude rate with the
      position PID run at the attitude rate as well (its own hold and delay replaced
      by the attitude group's).  That is an approximation, and a poor one for the
      paper's design (its 500/125 Hz pitch loop has 0.96 dB of gain margin, the
      approximation 9.5 dB): :func:`periodic_margins` gives the exact gain and delay
      margins of the periodic loop (docs/sensing.md).

    Parameters
    ----------
    ctrl : PaperController
        The controller blocks.
    digital : DigitalConfig
        Sampled.
    q1 : float
        Arm angle of the linearisation [rad].
    open_at : str, optional
        An analysis point to open, at its held command (:func:`open_at_command`).
    sensors : SensorSuite, optional
        With ``digital.estimation = "estimators"``: the sensors (default suite).
    estimators : EstimatorConfig, optional
        With ``digital.estimation = "estimators"``: their settings (defaults).  The
        loop then repeats over the least common period of the groups and the
        sensors' cycles (:attr:`SampledWiring.period`) and is lifted over it.

    Returns
    -------
    SampledLoop
        Every signal as an output; ``dt`` the period it steps at.
    """
    digital = _check_digital(digital)
    est = _estimation(digital, sensors, estimators)
    wiring = closed_loop_wiring(ctrl, plant="linear", q1=q1, **est)
    plant_outputs = wiring.block("plant").outputs
    if open_at is not None:
        wiring = open_at_command(wiring, open_at)
        command = ANALYSIS_POINTS[open_at][0]
        group = rate_group(wiring.producer(command)[0].name)
        if group == "attitude" and digital.multirate:
            digital = dataclasses.replace(digital, position_rate=0.0)
    sw = sampled_wiring(wiring, digital, **_sampling(est, ctrl))
    return dataclasses.replace(sw.lifted(), plant_outputs=plant_outputs)


def _sampling(est: dict, ctrl: PaperController) -> dict:
    """:func:`sampled_wiring`'s estimator arguments from :func:`_estimation`'s."""
    if not est:
        return {}
    return {"sensors": est["suite"], "estimators": est["estimators"], "g": ctrl.params.g}


def _closed_outputs(loop: SampledLoop, open_at: str | None) -> list[str]:
    outputs = list(loop.plant_outputs) + list(CONTROLLER_OUTPUTS)
    outputs += [s for s in MIXED.values() if s in loop.outputs]
    outputs += [f"{s}_hat" for s in MEASURED if f"{s}_hat" in loop.outputs]
    if open_at is not None and ANALYSIS_POINTS[open_at][0] not in outputs:
        outputs.append(ANALYSIS_POINTS[open_at][0])
    return outputs


def _named(loop: SampledLoop, outputs, inputs, name: str) -> control.StateSpace:
    sub = loop.select(outputs, inputs)
    return control.ss(sub.A, sub.B, sub.C, sub.D, sub.dt, inputs=list(sub.inputs),
                      outputs=list(sub.outputs), states=list(sub.states) or None, name=name)


# --------------------------------------------------------------------------------------
# Exact margins of the periodic (multi-rate) loop
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PeriodicMargins:
    """Margins of a sampled loop at one analysis point that hold for the periodic
    (multi-rate) loop exactly: a constant gain and a whole number of base ticks of delay
    at the held command are time-invariant perturbations, so the loop they make is
    still periodic and its stability is the lifted loop's spectral radius.

    Attributes
    ----------
    point : str
    period : float
        The lifted period [s] (the slowest group's).
    dt : float
        The base period [s], the unit of :attr:`delay_ticks`.
    spectral_radius : float
        Of the closed loop over one period (< 1: stable).
    gain_margin_db : float
        The smallest gain increase at the point [dB] that makes the loop unstable
        (``inf`` if none up to 60 dB; 0 if unstable).
    gain_reduction_margin_db : float
        The smallest gain reduction [dB, negative] that does (``-inf`` if none down
        to -60 dB; 0 if unstable).
    delay_ticks : int or None
        The fewest base ticks of added delay that make the loop unstable (0 if it is;
        None if none up to :attr:`max_delay_ticks`).  The delay margin lies in
        ``((delay_ticks - 1) dt, delay_ticks dt]``.
    max_delay_ticks : int
        How far the delay was searched.
    """

    point: str
    period: float
    dt: float
    spectral_radius: float
    gain_margin_db: float
    gain_reduction_margin_db: float
    delay_ticks: int | None
    max_delay_ticks: int

    @property
    def stable(self) -> bool:
        """The closed loop is stable (:attr:`spectral_radius` < 1)."""
        return self.spectral_radius < 1.0


def _break_ticks(sw: SampledWiring, point: str) -> list[tuple[np.ndarray, ...]]:
    command, plant_side = ANALYSIS_POINTS[point]
    out = []
    for lp in sw.tick_loops():
        s = lp.select([command], [plant_side])
        out.append((s.A, s.B[:, 0], s.C[0], float(s.D[0, 0])))
    return out


def _radius(ticks, k: float, delay: int = 0) -> float:
    """Spectral radius over one period with ``plant side = k * command`` delayed by
    ``delay`` base ticks (a shift register ``d``: ``plant side = d_n``, ``d_1+ =
    command``)."""
    M = None
    for A, b, c, d in ticks:
        n = A.shape[0]
        if delay == 0:
            if abs(1.0 - k * d) < 1e-14:
                return math.inf
            Acl = A + np.outer(b, c) * (k / (1.0 - k * d))
        else:
            Acl = np.zeros((n + delay, n + delay))
            Acl[:n, :n] = A
            Acl[:n, n + delay - 1] = k * b                 # the oldest value drives it
            Acl[n, :n] = c
            Acl[n, n + delay - 1] += k * d
            Acl[n + 1:, n:n + delay - 1] = np.eye(delay - 1)
        M = Acl if M is None else Acl @ M
    return float(np.abs(np.linalg.eigvals(M)).max())


def _first_unstable(f, grid) -> float:
    """The first x of ``grid`` (monotone from 0) where f(x) >= 1, refined by bisection."""
    from scipy.optimize import brentq

    prev = grid[0]
    for x in grid[1:]:
        if f(x) >= 1.0:
            return float(brentq(lambda v: f(v) - 1.0, prev, x, xtol=1e-10))
        prev = x
    return math.inf if grid[-1] > 0 else -math.inf


def periodic_margins(point: str, design: Design | None = None, *,
                     ctrl: PaperController | None = None,
                     digital: DigitalConfig | None = None, q1: float = -math.pi / 2,
                     max_delay_ticks: int = 200, sensors=None,
                     estimators=None) -> PeriodicMargins:
    """Exact gain and delay margins of the sampled loop at ``point``, multi-rate included.

    :func:`loop_transfer` analyses an attitude point of a multi-rate loop at the attitude
    rate with the position PID run at that rate (an approximation); these margins are of
    the true periodic loop, opened at the same held command: the gain ``k`` (or ``n``
    base ticks of delay) at the point, the closed loop lifted over one period, stable
    when its spectral radius is below 1.  Gains are scanned every 0.25 dB to +-60 dB and
    the first crossing is refined by bisection.

    Parameters
    ----------
    point : str
        One of :data:`ANALYSIS_POINTS`.
    design : Design, optional
        Its controller blocks and ``[digital]`` table (else ``ctrl`` and ``digital``).
    ctrl : PaperController, optional
    digital : DigitalConfig, optional
        Sampled; the design's by default.
    q1 : float
        Arm angle of the linearisation [rad].
    max_delay_ticks : int
        How many base ticks of delay to search.
    sensors : SensorSuite, optional
        With ``digital.estimation = "estimators"``: the sensors (the design's, else the
        default suite).
    estimators : EstimatorConfig, optional
        With ``digital.estimation = "estimators"``: their settings (the design's, else
        the defaults).

    Returns
    -------
    PeriodicMargins
    """
    if point not in ANALYSIS_POINTS:
        raise ValueError(f"point = {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    if design is not None:
        ctrl = design.controller_blocks() if ctrl is None else ctrl
        digital = design.digital if digital is None else digital
        sensors = design.sensors if sensors is None else sensors
        estimators = design.estimators if estimators is None else estimators
    if ctrl is None or digital is None:
        raise ValueError("periodic_margins: give a design, or ctrl= and digital=")
    digital = _check_digital(digital)
    est = _estimation(digital, sensors, estimators)
    wiring = open_at_command(closed_loop_wiring(ctrl, plant="linear", q1=q1, **est), point)
    sw = sampled_wiring(wiring, digital, **_sampling(est, ctrl))
    ticks = _break_ticks(sw, point)
    rho = _radius(ticks, 1.0)
    if rho >= 1.0:
        up = down = 0.0
        delay = 0
    else:
        up = _first_unstable(lambda db: _radius(ticks, 10 ** (db / 20)),
                             np.arange(0.0, 60.0 + 1e-9, 0.25))
        down = _first_unstable(lambda db: _radius(ticks, 10 ** (db / 20)),
                               np.arange(0.0, -60.0 - 1e-9, -0.25))
        delay = next((n for n in range(1, max_delay_ticks + 1)
                      if _radius(ticks, 1.0, n) >= 1.0), None)
    return PeriodicMargins(point, sw.dt * sw.period, sw.dt, rho, up, down, delay,
                           max_delay_ticks)
