r"""One wiring of the closed loop, by signal name, for every consumer.

:func:`closed_loop_wiring` lists the blocks of the closed loop -- plant,
sensors, the controller blocks of
:func:`~qarm_ctrl.controller.blocks.paper_controller`, the mixer and the
analysis-point summing blocks -- and :class:`Wiring` connects them by one rule:
**every block input is the one signal of the same name**, either the output of
exactly one block or an input of the loop.  Three things are built from it:

* the linear closed loop (:func:`~qarm_ctrl.controller.loops.closed_loop`):
  linearised plant, linearised attitude-command law, no mixer, through
  :meth:`Wiring.interconnect` (:func:`control.interconnect`);
* the python-control simulation engine: the nonlinear plant
  (prescribed joint), the nonlinear command law and the mixer, through the same
  :meth:`Wiring.interconnect`;
* the compiled simulation engine (:mod:`qarm_ctrl.simulation.engine`), which
  generates its signal offsets from the same blocks' names
  (:meth:`Wiring.schedule` gives the evaluation order).

.. code-block:: text

    refs ─► position PID ─ax_d─► (ax) ─ax─► command law ─T_cmd, phi_d, theta_d, psi_d─►
    inner loop ─tau_*_cmd─► [mixer ─T_rot, tau_*_rot─►] (T, tau_*) ─► plant
    (rotor lag, params.tau_m > 0: mixer ─omega_*_cmd─► rotors ─T_rot, tau_*_rot─►)
       ▲  the controller blocks read <state>_meas = <state> + <state>_noise (sensors)

``(p)`` is the analysis point ``p``: a summing block ``plant side =
controller side + <p>_dis``.  Without the mixer the controller side of the
wrench points is the command (``T_cmd``, ``tau_x_cmd``, ...); with it, the
mixer's achieved wrench (``T_rot``, ``tau_x_rot``, ...), so that a torque
disturbance ``tau_*_dis`` acts after the rotor saturation, on the body.  With a
rotor lag (``params.tau_m > 0``, docs/assumptions.md §19) a rotor block sits
between: in the nonlinear loop the mixer commands the speeds ``omega_*_cmd`` and
:func:`~qarm_ctrl.model.rotors.rotor_iosys` (four speed states) makes ``T_rot``,
``tau_*_rot``; in the linear loop
:func:`~qarm_ctrl.linear.linearize.linearize_rotors` maps ``T_cmd``, ... to them.

A name that does not match is an error that names the signal (a
:class:`ValueError`, not an ``assert``): a block reading a signal nobody
produces, two blocks producing one signal, a loop input nobody reads.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal

import control
import numpy as np

from qarm_ctrl.controller.blocks import PaperController, connect
from qarm_ctrl.controller.mixer import COMMAND_NAMES, mixer_iosys
from qarm_ctrl.linear.linearize import linearize_hover, linearize_rotors
from qarm_ctrl.model.plant import plant_iosys
from qarm_ctrl.model.rotors import ROTOR_COMMAND_NAMES, has_rotor_lag, rotor_iosys

__all__ = [
    "ANALYSIS_POINTS", "REFERENCE_INPUTS", "FORCE_INPUTS", "JOINT_INPUTS", "MEASURED",
    "MIXED", "BLOCK_KINDS", "ROLES", "Block", "Wiring", "closed_loop_wiring", "controller_side",
    "estimator_blocks", "estimate_names",
]

#: Analysis point -> (controller-side signal, plant-side signal).
ANALYSIS_POINTS = {
    "T": ("T_cmd", "T"),
    "tau_x": ("tau_x_cmd", "tau_x"),
    "tau_y": ("tau_y_cmd", "tau_y"),
    "tau_z": ("tau_z_cmd", "tau_z"),
    "ax": ("ax_d", "ax"),
    "ay": ("ay_d", "ay"),
    "az": ("az_d", "az"),
}
REFERENCE_INPUTS = ("x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "psi_ref")
FORCE_INPUTS = ("fe_x", "fe_y", "fe_z")
#: Joint inputs a plant may have: imposed acceleration, joint torque, servo reference.
JOINT_INPUTS = ("ddq1", "tau_j", "q1_ref")
#: The states the controller measures (through the sensor block).
MEASURED = ("x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "wx", "wy", "wz")
#: Command -> the mixer's achieved-wrench output for it.
MIXED = {"T_cmd": "T_rot", "tau_x_cmd": "tau_x_rot", "tau_y_cmd": "tau_y_rot",
         "tau_z_cmd": "tau_z_rot"}

#: ``"lti"``: a ``control.StateSpace`` (used through its matrices); the others are
#: the nonlinear blocks with a compiled kernel: the prescribed-joint plant
#: (:func:`~qarm_ctrl.model.plant.plant_iosys`), the attitude-command law
#: (:func:`~qarm_ctrl.controller.blocks.attitude_command_iosys`), the mixer
#: (:func:`~qarm_ctrl.controller.mixer.mixer_iosys`) and the lagging rotors
#: (:func:`~qarm_ctrl.model.rotors.rotor_iosys`, with ``params.tau_m > 0``).
BLOCK_KINDS = ("lti", "plant", "command", "mixer", "rotors")
#: What a block is in the loop; ``"controller"`` blocks form the sampled part;
#: ``"estimator"`` blocks (the complementary filter, the position Kalman filter) run
#: on the sensors' clock, the base rate.
ROLES = ("plant", "sensors", "controller", "actuator", "point", "estimator")


@dataclass(frozen=True, eq=False)
class Block:
    """One block of the closed loop: a python-control system and what it is.

    Attributes
    ----------
    system : control.InputOutputSystem
        With named signals; its input and output labels are the wiring.
    kind : {"lti", "plant", "command", "mixer"}
        See :data:`BLOCK_KINDS`.
    role : {"plant", "sensors", "controller", "actuator", "point"}
    constants : tuple of float
        The compiled kernel's constants (kinds other than ``"lti"``), taken from
        the same parameters as ``system``: the plant's parameter array, the
        command law's ``(mass, g)``, the mixer's ``(k_T, k_Q, d, omega_min,
        omega_max, saturate)``, the rotors' ``(tau_m, k_T, k_Q, d)``.
    state_outputs : tuple of str
        Outputs that depend on the state only (no feedthrough); they are
        available before the block is evaluated, which breaks the loop's cycle
        at the plant.
    ports : tuple of str
        The names its own definition gives its inputs, in order (the system's
        input labels by default).  :meth:`renamed` changes the signals a block
        reads, not its ports: a compiled kernel checks its arguments by them.
    """

    system: control.InputOutputSystem
    kind: str = "lti"
    role: str = "controller"
    constants: tuple[float, ...] = ()
    state_outputs: tuple[str, ...] = ()
    ports: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in BLOCK_KINDS:
            raise ValueError(f"block {self.name!r}: kind = {self.kind!r}: must be one of "
                             f"{', '.join(BLOCK_KINDS)}")
        if self.role not in ROLES:
            raise ValueError(f"block {self.name!r}: role = {self.role!r}: must be one of "
                             f"{', '.join(ROLES)}")
        if self.kind == "lti" and not isinstance(self.system, control.StateSpace):
            raise ValueError(f"block {self.name!r}: kind 'lti' needs a control.StateSpace, "
                             f"got {type(self.system).__name__}")
        unknown = [s for s in self.state_outputs if s not in self.outputs]
        if unknown:
            raise ValueError(f"block {self.name!r}: state output {unknown[0]!r} is not one of "
                             "its outputs")
        object.__setattr__(self, "constants", tuple(float(c) for c in self.constants))
        object.__setattr__(self, "state_outputs", tuple(self.state_outputs))
        object.__setattr__(self, "ports", tuple(self.ports) or self.inputs)
        if len(self.ports) != len(self.inputs):
            raise ValueError(f"block {self.name!r}: {len(self.ports)} ports for "
                             f"{len(self.inputs)} inputs")

    def renamed(self, mapping: dict[str, str]) -> Block:
        """The same block reading ``mapping.get(u, u)`` for each input ``u``."""
        inputs = [mapping.get(u, u) for u in self.inputs]
        if inputs == list(self.inputs):
            return self
        return Block(_relabelled(self.system, inputs=inputs), self.kind, self.role,
                     self.constants, self.state_outputs, self.ports)

    @property
    def name(self) -> str:
        return self.system.name

    @property
    def inputs(self) -> tuple[str, ...]:
        return tuple(self.system.input_labels)

    @property
    def outputs(self) -> tuple[str, ...]:
        return tuple(self.system.output_labels)

    @property
    def states(self) -> tuple[str, ...]:
        return tuple(self.system.state_labels) if self.system.nstates else ()

    @property
    def nstates(self) -> int:
        return int(self.system.nstates)

    def feedthrough_inputs(self) -> tuple[str, ...]:
        """Inputs that reach an output directly (all of them for a nonlinear block)."""
        if self.kind != "lti":
            return self.inputs
        D = np.asarray(self.system.D)
        return tuple(s for k, s in enumerate(self.inputs) if np.any(D[:, k] != 0))


def controller_side(point: str, signals: Iterable[str]) -> str:
    """The controller side of the analysis point ``point`` among ``signals`` (e.g. a
    closed loop's output labels): for a wrench point the actuators' wrench
    (``T_rot``, ``tau_x_rot``, ...) if it is among them -- a mixer or lagging rotors
    make it, and they belong to the loop opened there -- else the command
    (``T_cmd``, ..., ``ax_d``, ...).

    Parameters
    ----------
    point : str
        One of :data:`ANALYSIS_POINTS`.
    signals : iterable of str
        The signals available.
    """
    if point not in ANALYSIS_POINTS:
        raise ValueError(f"point = {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    command = ANALYSIS_POINTS[point][0]
    achieved = MIXED.get(command)
    return achieved if achieved is not None and achieved in set(signals) else command


def _duplicate(names: Iterable[str]) -> str | None:
    seen = set()
    for n in names:
        if n in seen:
            return n
        seen.add(n)
    return None


@dataclass(frozen=True, eq=False)
class Wiring:
    """Blocks connected by signal name.

    Attributes
    ----------
    blocks : tuple of Block
        In the order :meth:`interconnect` gives them to python-control (which
        orders the closed loop's states by it); nothing else depends on it.
    inputs : tuple of str
        The loop's inputs: the signals that no block produces.
    name : str
    aliases : dict of str -> str
        Signals of blocks that :meth:`driven` left out -> the signal that carries
        each now (``{}`` for a full wiring).

    Raises
    ------
    ValueError
        If the names do not connect: naming the signal and the block.
    """

    blocks: tuple[Block, ...]
    inputs: tuple[str, ...]
    name: str = "closed_loop"
    aliases: dict = field(default_factory=dict)
    _producer: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "blocks", tuple(self.blocks))
        object.__setattr__(self, "inputs", tuple(self.inputs))
        object.__setattr__(self, "aliases", dict(self.aliases))
        where = f"wiring {self.name!r}"
        dup = _duplicate(b.name for b in self.blocks)
        if dup is not None:
            raise ValueError(f"{where}: two blocks are named {dup!r}")
        dup = _duplicate(self.inputs)
        if dup is not None:
            raise ValueError(f"{where}: the loop input {dup!r} is listed twice")
        producer: dict[str, tuple[Block, int]] = {}
        for b in self.blocks:
            for what, labels in (("inputs", b.inputs), ("outputs", b.outputs)):
                dup = _duplicate(labels)
                if dup is not None:
                    raise ValueError(f"{where}: block {b.name!r} has two {what} named {dup!r}")
            for k, s in enumerate(b.outputs):
                if s in producer:
                    raise ValueError(f"{where}: signal {s!r} is an output of both block "
                                     f"{producer[s][0].name!r} and block {b.name!r}; "
                                     "a signal has one source")
                if s in self.inputs:
                    raise ValueError(f"{where}: signal {s!r} is both an input of the loop and "
                                     f"an output of block {b.name!r}")
                producer[s] = (b, k)
        read = {s for b in self.blocks for s in b.inputs}
        for b in self.blocks:
            for s in b.inputs:
                if s not in producer and s not in self.inputs:
                    unread = [o for o in producer if o not in read]
                    hint = (difflib.get_close_matches(s, unread, n=1, cutoff=0.5)
                            or difflib.get_close_matches(s, [*producer, *self.inputs], n=1))
                    raise ValueError(
                        f"{where}: block {b.name!r} reads {s!r}, which no block produces and "
                        "which is not an input of the loop"
                        + (f" (did you mean {hint[0]!r}?)" if hint else ""))
        for s in self.inputs:
            if s not in read:
                raise ValueError(f"{where}: the loop input {s!r} is read by no block")
        object.__setattr__(self, "_producer", producer)

    # -- lookup ------------------------------------------------------------------------
    def block(self, name: str) -> Block:
        """The block called ``name``."""
        for b in self.blocks:
            if b.name == name:
                return b
        raise KeyError(f"wiring {self.name!r} has no block {name!r}; blocks: "
                       f"{', '.join(b.name for b in self.blocks)}")

    def producer(self, signal: str) -> tuple[Block, int] | None:
        """(block, output index) of the block producing ``signal``; ``None`` for a loop
        input."""
        if signal in self._producer:
            return self._producer[signal]
        if signal in self.inputs:
            return None
        raise KeyError(f"wiring {self.name!r}: no block produces {signal!r} and it is not an "
                       "input of the loop")

    @property
    def signals(self) -> tuple[str, ...]:
        """Every block output, in block order, then the aliases."""
        return (*self._producer, *self.aliases)

    def produces(self, signal: str) -> bool:
        """Whether a block output carries ``signal``."""
        return self.carrier(signal) in self._producer

    def carrier(self, signal: str) -> str:
        """The block output or loop input that carries ``signal`` (itself, or what
        :meth:`driven` made of it)."""
        return self.aliases.get(signal, signal)

    def controller_side(self, point: str) -> str:
        """The signal on the controller side of the analysis point ``point``: the
        command (``T_cmd``, ``tau_x_cmd``, ``ax_d``, ...), or for a wrench point the
        actuators' wrench where a mixer or lagging rotors make it (``T_rot``, ...), so
        that a loop opened there goes round them too."""
        return controller_side(point, [s for s in MIXED.values() if self.produces(s)])

    def state_offsets(self) -> dict[str, int]:
        """Block name -> offset of its states in :meth:`interconnect`'s state vector."""
        offsets, n = {}, 0
        for b in self.blocks:
            offsets[b.name] = n
            n += b.nstates
        return offsets

    def reordered(self, order: Iterable[str]) -> Wiring:
        """The same wiring with its blocks listed in ``order`` (block names)."""
        order = list(order)
        if sorted(order) != sorted(b.name for b in self.blocks):
            raise ValueError(f"wiring {self.name!r}: order {order!r} is not a permutation of the "
                             f"blocks {[b.name for b in self.blocks]!r}")
        return Wiring(tuple(self.block(n) for n in order), self.inputs, self.name, self.aliases)

    def driven(self, inputs: Iterable[str]) -> Wiring:
        """The same loop when only ``inputs`` of its inputs are driven and the others
        are zero.

        A static linear block each of whose outputs is then one of its inputs with
        unit gain (the sensors without noise, an analysis point without its
        disturbance) is left out, and the blocks that read its outputs read that
        input instead; :attr:`aliases` records the substitution.  The other blocks
        are kept as they are; an undriven input that a kept block still reads stays
        an input of the loop (held at zero by the caller).
        """
        zero = set(self.inputs) - set(inputs)
        aliases = dict(self.aliases)
        kept = []
        for b in self.blocks:
            if b.kind == "lti" and b.nstates == 0:
                D = np.asarray(b.system.D)
                carriers = []
                for row in D:
                    terms = [(v, u) for v, u in zip(row, b.inputs, strict=True)
                             if v != 0 and u not in zero]
                    if len(terms) != 1 or terms[0][0] != 1.0:
                        break
                    carriers.append(terms[0][1])
                else:
                    aliases.update(zip(b.outputs, carriers, strict=True))
                    continue
            kept.append(b)

        def carrier(s: str) -> str:
            while s in aliases:
                s = aliases[s]
            return s

        aliases = {s: carrier(s) for s in aliases}
        blocks = [b.renamed(aliases) for b in kept]
        read = {u for b in blocks for u in b.inputs}
        return Wiring(tuple(blocks), tuple(s for s in self.inputs if s in read), self.name,
                      aliases)

    # -- consumers ------------------------------------------------------------------------
    def interconnect(self, outputs: Iterable[str], *, inputs: Iterable[str] | None = None,
                     name: str | None = None) -> control.InterconnectedSystem:
        """The closed loop as one python-control system (:func:`control.interconnect`
        by name through :func:`~qarm_ctrl.controller.blocks.connect`, which makes an
        unconnected signal an error).  ``inputs`` default to :attr:`inputs`; an
        output may be an alias (:meth:`driven`), and keeps its name."""
        outputs = list(outputs)
        for s in outputs:
            if not self.produces(s):
                raise ValueError(f"wiring {self.name!r}: the requested output {s!r} is produced "
                                 "by no block")
        carriers = [self.carrier(s) for s in outputs]
        sys = connect([b.system for b in self.blocks],
                      inputs=list(self.inputs if inputs is None else inputs),
                      outputs=carriers, name=name or self.name)
        if carriers != outputs:
            sys.update_names(outputs=outputs)
        return sys

    def schedule(self) -> tuple[tuple[Block, ...], int]:
        """The blocks in an order in which each one's feedthrough inputs are computed
        before it, and how many of them come first as the controller part.

        The controller part is every ``"controller"`` block with every block it
        depends on; a sampled controller holds its outputs.  The order is a
        function of the names alone (ties broken by block name), not of the
        order of :attr:`blocks`.  Outputs in a block's ``state_outputs`` (the
        plant's states) are available from the start.

        Raises
        ------
        ValueError
            On an algebraic loop, naming the blocks in it.
        """
        deps: dict[str, set[str]] = {}
        for b in self.blocks:
            deps[b.name] = set()
            for s in b.feedthrough_inputs():
                src = self._producer.get(s)
                if src is not None and s not in src[0].state_outputs:
                    deps[b.name].add(src[0].name)
        part: set[str] = set()
        todo = [b.name for b in self.blocks if b.role == "controller"]
        while todo:
            n = todo.pop()
            if n not in part:
                part.add(n)
                todo.extend(deps[n])
        rest = {b.name for b in self.blocks} - part
        order: list[str] = []
        for group in (part, rest):
            group = set(group)
            while group:
                ready = sorted(n for n in group if deps[n] <= set(order))
                if not ready:
                    raise ValueError(f"wiring {self.name!r}: algebraic loop through the blocks "
                                     f"{', '.join(sorted(group))}: none can be evaluated first")
                order.append(ready[0])
                group.discard(ready[0])
        return tuple(self.block(n) for n in order), len(part)


def _relabelled(sys: control.InputOutputSystem, inputs: list[str] | None = None,
                outputs: list[str] | None = None) -> control.InputOutputSystem:
    """A copy of ``sys`` with new signal names (same name, same maths)."""
    inputs = list(sys.input_labels) if inputs is None else inputs
    outputs = list(sys.output_labels) if outputs is None else outputs
    if isinstance(sys, control.StateSpace):
        return control.ss(sys.A, sys.B, sys.C, sys.D, inputs=inputs, outputs=outputs,
                          states=sys.state_labels, name=sys.name)
    new = sys.copy(name=sys.name)
    new.update_names(inputs=inputs, outputs=outputs)
    return new


def _sensors() -> control.StateSpace:
    n = len(MEASURED)
    return control.ss(np.zeros((0, 0)), np.zeros((0, 2 * n)), np.zeros((n, 0)),
                      np.hstack([np.eye(n), np.eye(n)]),
                      inputs=list(MEASURED) + [f"{s}_noise" for s in MEASURED],
                      outputs=[f"{s}_meas" for s in MEASURED], name="sensors")


def _point_block(point: str, controller_side: str) -> control.StateSpace:
    plant_side = ANALYSIS_POINTS[point][1]
    return control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[1.0, 1.0]],
                      inputs=[controller_side, f"{point}_dis"], outputs=[plant_side],
                      name=f"ap_{point}")


def estimator_blocks(plant: control.StateSpace, g: float, suite=None, config=None
                     ) -> tuple[Block, Block, Block]:
    """The sensors and the two estimators as linear blocks of the continuous loop.

    * ``sensors``: :func:`~qarm_ctrl.sensing.measurement.measurement_block` of the
      linearised ``plant`` (gyro, specific force, heading, position fix, each with an
      additive ``<output>_noise`` input), role ``"sensors"``;
    * ``attitude_estimator``:
      :meth:`~qarm_ctrl.sensing.estimators.ComplementaryFilter.linear_block` (outputs
      ``phi_hat .. wz_hat``), role ``"estimator"``;
    * ``position_estimator``:
      :meth:`~qarm_ctrl.sensing.estimators.PositionKalmanFilter.continuous_block`
      (outputs ``x_hat .. vz_hat``; the fix's latency is not in it), role
      ``"estimator"``.

    The filters are :meth:`~qarm_ctrl.sensing.config.EstimatorConfig.build` of
    ``config`` for ``suite``: the ones the simulation runs (their compiled steps'
    Jacobians are :func:`~qarm_ctrl.sensing.discrete.discretize` of these blocks).

    Parameters
    ----------
    plant : control.StateSpace
        The linearised plant (states ``x .. wz``, inputs ``T, tau_*, fe_*``).
    g : float
        Gravitational acceleration [m/s²], the plant's.
    suite : SensorSuite, optional
        The sensors (the default suite if not given).
    config : EstimatorConfig, optional
        The estimators' settings (the defaults if not given).

    Returns
    -------
    tuple of Block
        ``(sensors, attitude_estimator, position_estimator)``.
    """
    from qarm_ctrl.sensing.config import EstimatorConfig
    from qarm_ctrl.sensing.measurement import measurement_block
    from qarm_ctrl.sensing.sensors import SensorSuite

    suite = SensorSuite() if suite is None else suite
    config = EstimatorConfig() if config is None else config
    cf, kf = config.build(suite, g)
    return (Block(measurement_block(plant, g, name="sensors"), "lti", "sensors"),
            Block(cf.linear_block(), "lti", "estimator"),
            Block(kf.continuous_block(), "lti", "estimator"))


def estimate_names() -> dict[str, str]:
    """The one renaming by which the controller blocks read the estimates: each state of
    :data:`MEASURED` -> ``<state>_hat`` (the signals the estimators produce, in the
    analysis's linear blocks and in the simulation's sensing stage alike)."""
    return {s: f"{s}_hat" for s in MEASURED}


def closed_loop_wiring(
    ctrl: PaperController,
    *,
    plant: Literal["linear", "nonlinear"] = "linear",
    command: Literal["linear", "nonlinear"] | None = None,
    mixer: bool | None = None,
    saturate: bool = True,
    sensors: bool = True,
    open_at: str | None = None,
    q1: float = -math.pi / 2,
    estimators=None,
    suite=None,
    estimates: Literal["blocks", "inputs"] | None = None,
) -> Wiring:
    """The closed loop of the vehicle and the controller ``ctrl`` as one wiring.

    Parameters
    ----------
    ctrl : PaperController
        The controller blocks (and the parameters of the plant and mixer).
    plant : {"linear", "nonlinear"}
        ``"linear"``: :func:`~qarm_ctrl.linear.linearize.linearize_hover` with the
        arm locked at ``q1`` (deviation variables about hover); ``"nonlinear"``:
        :func:`~qarm_ctrl.model.plant.plant_iosys` with the joint acceleration
        prescribed (input ``ddq1``, output ``tau_j``).
    command : {"linear", "nonlinear"}, optional
        The attitude-command law or its hover linearisation; like ``plant`` by
        default.
    mixer : bool, optional
        Insert :func:`~qarm_ctrl.controller.mixer.mixer_iosys` between the
        commands and the wrench analysis points (outputs ``T_rot``,
        ``tau_*_rot``, ``omega_1..4``); by default with the nonlinear plant only.
        With a rotor lag (``ctrl.params.tau_m > 0``) a rotor block follows it
        (:func:`~qarm_ctrl.model.rotors.rotor_iosys`; without the mixer, in the
        linear loop, :func:`~qarm_ctrl.linear.linearize.linearize_rotors`), and
        the wrench points read the rotors' wrench.
    saturate : bool
        The mixer's rotor-speed saturation.
    sensors : bool
        Let the controller blocks read ``<state>_meas = <state> + <state>_noise``
        (default), or the plant's states directly.
    open_at : str, optional
        An analysis point to leave out: its plant side becomes an input of the
        loop and its controller side an output.
    q1 : float
        Arm angle of the linear plant [rad].
    estimators : EstimatorConfig, optional
        The controller reads the estimators' ``<state>_hat`` instead of
        ``<state>_meas``: the ``sensors`` block is replaced by the three blocks of
        :func:`estimator_blocks` (linear plant only; with ``sensors``).
    suite : SensorSuite, optional
        The sensors the estimators are designed for (with ``estimators``; the default
        suite if not given).
    estimates : {"blocks", "inputs"}, optional
        Where the estimates ``<state>_hat`` that the controller reads come from:
        ``"blocks"`` (the default with ``estimators``), the estimators' linear blocks;
        ``"inputs"``, inputs of the loop, driven by the simulation's sensing stage (the
        compiled sensors and estimators at every IMU tick), for either plant and with no
        ``sensors`` block or noise inputs.  Both make the controller read the
        estimates by the one renaming ``<state>`` -> ``<state>_hat`` of its blocks'
        inputs (:func:`estimate_names`).

    Returns
    -------
    Wiring
        Inputs, in this order: :data:`REFERENCE_INPUTS`, :data:`FORCE_INPUTS`, the
        plant's joint input if any (``ddq1``), ``<point>_dis`` of every closed
        point, ``<state>_noise`` (with sensors; with ``estimators`` the sensors'
        ``<sensor output>_noise``: ``wx_gyro_noise .. z_fix_noise``; with ``estimates =
        "inputs"`` the estimates ``<state>_hat`` of :data:`MEASURED` instead), and the
        open point's plant side.
    """
    if plant not in ("linear", "nonlinear"):
        raise ValueError(f"plant = {plant!r}: must be 'linear' or 'nonlinear'")
    command = plant if command is None else command
    if command not in ("linear", "nonlinear"):
        raise ValueError(f"command = {command!r}: must be 'linear' or 'nonlinear'")
    mixer = (plant == "nonlinear") if mixer is None else bool(mixer)
    if open_at is not None and open_at not in ANALYSIS_POINTS:
        raise ValueError(f"open_at = {open_at!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    if estimates not in (None, "blocks", "inputs"):
        raise ValueError(f"estimates = {estimates!r}: must be 'blocks' or 'inputs'")
    if estimates == "blocks" and estimators is None:
        raise ValueError("estimates = 'blocks': give estimators= (the estimators' settings)")
    if estimates == "inputs" and estimators is not None:
        raise ValueError("estimates = 'inputs': the estimates are inputs of the loop, so "
                         "estimators= (their linear blocks) cannot be given too")
    if estimators is not None and (plant != "linear" or not sensors):
        raise ValueError("estimators: the estimators' linear blocks need plant='linear' and "
                         "sensors=True (the simulation runs their nonlinear steps)")
    reads_estimates = estimators is not None or estimates == "inputs"
    p = ctrl.params
    rotors = has_rotor_lag(p)
    if rotors and plant == "nonlinear" and not mixer:
        raise ValueError(f"params.tau_m = {p.tau_m!r}: the nonlinear loop's rotor lag acts on "
                         "the mixer's speed commands; it needs mixer=True")
    if plant == "linear":
        sys = linearize_hover(p, q1=q1, joint="locked", name="plant")
        blocks = [Block(sys, "lti", "plant")]
    else:
        sys = plant_iosys(p, joint="prescribed", name="plant")
        # Its one output with feedthrough is the joint torque; the states and the
        # end-effector position depend on the state alone.
        state_outputs = [s for s in sys.output_labels if s != "tau_j"]
        blocks = [Block(sys, "plant", "plant", tuple(p.as_array()), tuple(state_outputs))]
    plant_inputs = blocks[0].inputs
    noise_inputs: list[str] = []
    if estimators is not None:
        est = estimator_blocks(blocks[0].system, p.g, suite, estimators)
        blocks += est
        noise_inputs = [u for u in est[0].inputs if u.endswith("_noise")]
    elif estimates == "inputs":
        noise_inputs = list(estimate_names().values())
    elif sensors:
        blocks.append(Block(_sensors(), "lti", "sensors"))
        noise_inputs = [f"{s}_noise" for s in MEASURED]
    controllers = [Block(ctrl.outer, "lti", "controller")]
    if command == "linear":
        controllers.append(Block(ctrl.command_linear, "lti", "controller"))
    else:
        controllers.append(Block(ctrl.command, "command", "controller",
                                 (ctrl.command_mass, p.g)))
    controllers.append(Block(ctrl.inner, "lti", "controller"))
    # With the sensors the controller blocks read the measurements <state>_meas, with
    # the estimators (blocks or inputs) their estimates <state>_hat.
    measured = (estimate_names() if reads_estimates
                else {s: f"{s}_meas" for s in MEASURED} if sensors else {})
    blocks += [b.renamed(measured) for b in controllers]
    achieved = tuple(MIXED[c] for c in COMMAND_NAMES)
    if mixer:
        mix = mixer_iosys(p, saturate=saturate, wrench_names=None if rotors else achieved,
                          **({"speed_names": ROTOR_COMMAND_NAMES} if rotors else {}))
        blocks.append(Block(mix, "mixer", "actuator",
                            (p.k_T, p.k_Q, p.d, p.omega_min, p.omega_max,
                             1.0 if saturate else 0.0)))
    if rotors and mixer:
        rot = rotor_iosys(p, wrench_names=achieved)
        blocks.append(Block(rot, "rotors", "actuator", (p.tau_m, p.k_T, p.k_Q, p.d),
                            tuple(rot.output_labels)))
    elif rotors:
        blocks.append(Block(linearize_rotors(p, q1=q1, inputs=COMMAND_NAMES, outputs=achieved),
                            "lti", "actuator"))
    closed = [pt for pt in ANALYSIS_POINTS if pt != open_at]
    for pt in closed:
        ctrl_side = ANALYSIS_POINTS[pt][0]
        blocks.append(Block(_point_block(pt, MIXED.get(ctrl_side, ctrl_side)
                                         if (mixer or rotors) else ctrl_side), "lti", "point"))
    inputs = [*REFERENCE_INPUTS, *FORCE_INPUTS]
    inputs += [s for s in JOINT_INPUTS if s in plant_inputs]
    inputs += [f"{pt}_dis" for pt in closed]
    inputs += noise_inputs
    if open_at is not None:
        inputs.append(ANALYSIS_POINTS[open_at][1])
    name = (f"closed_loop_{ctrl.variant}" + ("_estimators" if reads_estimates else "")
            + (f"_open_{open_at}" if open_at else ""))
    return Wiring(tuple(blocks), tuple(inputs), name)
