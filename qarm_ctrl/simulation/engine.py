r"""Closed-loop nonlinear simulation: a compiled engine and python-control's, one wiring.

Both engines run the closed loop of
:func:`~qarm_ctrl.controller.wiring.closed_loop_wiring` with the nonlinear plant
(prescribed joint: ``ddq1`` from the scenario), the nonlinear attitude-command law
and the mixer -- the blocks and the connection by signal name that the linear
analysis (:func:`~qarm_ctrl.controller.loops.closed_loop`) uses.
``engine="python-control"`` interconnects their python-control systems and integrates
with :func:`control.input_output_response`: the reference.  ``engine="fast"`` runs the
same blocks compiled (numba), every signal index generated from the wiring's names
(:func:`_layout`), with an adaptive Dormand--Prince 5(4) integrator, dense output, the
metrics' integrands as quadrature states and a divergence watch
(:data:`DIVERGENCE_ANGLE`, :data:`DIVERGENCE_POSITION`).

Sampled controllers: ``sample_time=`` (one task), ``digital=`` (the multi-rate digital
controller of controller/digital.py, on both engines: the python-control engine steps
the blocks in Python between ``input_output_response`` calls, because python-control
cannot interconnect a discrete controller with a continuous plant) and
``controller_hook=`` (a Python sampled controller, issue 16's MPC).

See docs/simulation.md (the engines, the integrator, divergence, §1.6 sampled
controllers) and docs/realism.md (rotor lag, the bumpless start, metrics from the
integrator).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

import control
import numba
import numpy as np

from qarm_ctrl.controller.blocks import (
    VARIANTS,
    ControllerConfig,
    PaperController,
    attitude_command_kernel,
    paper_controller,
)
from qarm_ctrl.controller.digital import DigitalConfig, rate_group
from qarm_ctrl.controller.mixer import (
    COMMAND_NAMES,
    _unsaturated_kernel,
    mix_kernel,
)
from qarm_ctrl.controller.start import bumpless_states
from qarm_ctrl.controller.wiring import Wiring, closed_loop_wiring
from qarm_ctrl.linear.trim import trim_arrays
from qarm_ctrl.model.coupled import (
    PRESCRIBED_INPUT_NAMES,
    STATE_NAMES,
    end_effector_kernel,
    pickup_jump,
    prescribed_state_derivative_force_work,
    prescribed_state_derivative_work,
    with_payload,
)
from qarm_ctrl.model.kinematics import end_effector_position
from qarm_ctrl.model.plant import PLANT_OUTPUT_NAMES
from qarm_ctrl.model.rotors import ROTOR_COMMAND_NAMES, ROTOR_STATE_NAMES, wrench_kernel
from qarm_ctrl.params import ControllerGains, QuadArmParams, gains_preset
from qarm_ctrl.sensing.estimators import ESTIMATED
from qarm_ctrl.sensing.kernels import TICK_INT, sensor_tick_kernel
from qarm_ctrl.simulation.contact import PACKED as _CONTACT_PACKED
from qarm_ctrl.simulation.contact import contact_force_kernel
from qarm_ctrl.simulation.result import SIGNALS, SimulationResult, compute_metrics
from qarm_ctrl.simulation.scenarios import Scenario, load_scenario
from qarm_ctrl.simulation.sensing_loop import SENSING_SIGNALS, SensingSetup, estimator_wiring
from qarm_ctrl.simulation.signals import (
    Signal,
    pack_signals,
    signal_rate,
    signal_value,
    signal_value_at,
)

__all__ = ["simulate", "ENGINES", "DIVERGENCE_ANGLE", "DIVERGENCE_POSITION",
           "SimulationDiverged", "history_limit", "HOOK_REFERENCE", "HOOK_OUTPUTS"]

ENGINES = ("fast", "python-control")
#: |roll| or |pitch| beyond this [rad] stops a run as diverged (80 degrees).
DIVERGENCE_ANGLE = math.radians(80.0)
#: A position farther than this [m] from its reference stops a run as diverged.
DIVERGENCE_POSITION = 100.0
_NSIG = len(SIGNALS)
_N_SENSING = len(SENSING_SIGNALS)
_S = {name: k for k, name in enumerate(SIGNALS)}


class SimulationDiverged(RuntimeError):
    """Raised by callers that want an exception; :func:`simulate` returns a result."""


# -- the compiled closed loop -----------------------------------------------------------
#
# The compiled right-hand side is a fixed pipeline of stages whose every signal index is
# generated from the wiring's names by :func:`_layout`.  The stages read and write slots
# of one signal vector ``src``:
#
#     src = [the state (the plant's, then the linear blocks'), the scenario's signals,
#            one slot that stays 0 (a loop input the scenario does not drive),
#            the outputs the blocks compute]
#
# The integrator writes the state it evaluates into ``src[:n]`` itself.  ``prog`` holds one
# row of ``_WIDTH`` integers per stage, ``[kind, arg, n_in, n_out, n_in input slots,
# n_out output slots]``:
#
#     scenario ramps | rotors' wrench | linear rows | command law | linear rows | (hold) |
#     linear rows | mixer | linear rows | plant | state derivatives of the linear blocks |
#     rotor-speed derivatives | end effector
#
# The linear blocks (controller blocks, sensors, analysis-point sums) are rows of one
# sparse matrix ``ci, cv`` (compressed rows, each with its destination); a sum whose
# other inputs the scenario does not drive is no row at all: its output is the slot of
# its one remaining input.  Lagging rotors (``params.tau_m > 0``) are a block of kind
# "rotors": their speeds are states, so their wrench is computed first, from the state,
# and their speed derivatives ``(omega_cmd - omega) / tau_m`` are linear rows computed
# last, also while a sampled controller holds its outputs.  No signal has a fixed
# position in this file.
_KIND, _ARG, _NIN, _NOUT, _PORTS = range(5)          # the fields of a program row
(_NONE, _RAMPS, _LTI, _COMMAND, _HOLD, _MIXER, _PLANT, _DERIV, _EE,
 _ROTORS, _QUAD) = range(11)                          # row kinds
#: The stages in evaluation order (kinds); the controller part is rows 2-4: the position
#: task (row 2: the linear rows before the command law) and the attitude task (rows 3-4:
#: the command law, the linear rows after it), the rate groups of
#: :func:`~qarm_ctrl.controller.digital.rate_group`.  The linear blocks' state derivatives
#: come in three rows: the position task's, the attitude task's, the other blocks'.
_PIPELINE = (_RAMPS, _ROTORS, _LTI, _COMMAND, _LTI, _HOLD, _LTI, _MIXER, _LTI, _PLANT, _DERIV,
             _DERIV, _DERIV, _DERIV, _QUAD, _EE)
(_ROW_RAMPS, _ROW_ROTORS, _ROW_CTRL_A, _ROW_COMMAND, _ROW_CTRL_B, _ROW_HOLD, _ROW_LOOP_A,
 _ROW_MIXER, _ROW_LOOP_B, _ROW_PLANT, _ROW_DERIV, _ROW_DERIV_ATT, _ROW_DERIV_REST,
 _ROW_ROTOR_DERIV, _ROW_QUAD, _ROW_EE) = range(len(_PIPELINE))
#: The held values of a sampled controller: ``held = [position part held, command law
#: held, attitude part held, the values of the hold row's slots]`` (flags 0 or 1).  The
#: hold row's slots are the position task's outputs (``prog[hold + _ARG]`` of them), the
#: command law's (``prog[hold + _NIN]``), then the attitude rows'.  ``pending`` likewise
#: (the values computed at the last sample, applied at the next one with a computation
#: delay).
_H0 = 3
#: Sample kinds of a grid point (bits): an attitude-task sample, a position-task sample,
#: a base (IMU) tick of the sensors and estimators (docs/simulation.md §1.7), and a base
#: tick between the ticks of a sampled controller: nothing the plant sees changes there,
#: so the steps do not land on it and the sensors are sampled on the continuous
#: extension (the dense output), as an output sample is.
_ATT_SAMPLE, _POS_SAMPLE, _IMU_SAMPLE, _IMU_DENSE = 1, 2, 4, 8
#: A grid point that is not an output time (set by runs with estimators only, whose grid
#: holds every base tick): its signals are not recorded.
_NOT_OUT = 16
_CTRL_SAMPLE = _ATT_SAMPLE | _POS_SAMPLE
_LANDS = _ATT_SAMPLE | _POS_SAMPLE | _IMU_SAMPLE      # the kinds a step lands on
_SENSE = _IMU_SAMPLE | _IMU_DENSE
#: The sensing stage's arguments of a run without estimators (never called).
_NO_SENSING = (np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 0)), np.zeros(0),
               np.zeros(0), np.zeros((0, 0)), np.zeros(0), np.zeros((0, 0)),
               np.zeros((0, 0, 0)), np.zeros((0, 0, 0)), np.zeros((0, 0)), np.zeros((0, 0)),
               np.zeros((0, 0)), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)), np.zeros(0),
               np.zeros(0))
#: The sampled controller's configuration ``cfg`` (int64): one task (the whole
#: controller, the ``sample_time=`` meaning), the attitude task's delay, the position
#: task's delay, what comes from Python (:data:`_EXT_POSITION`: the position task and the
#: command law; :data:`_EXT_CASCADE`: the whole controller).
_CFG_JOINT, _CFG_DELAY_ATT, _CFG_DELAY_POS, _CFG_EXTERNAL = range(4)
_EXT_NONE, _EXT_POSITION, _EXT_CASCADE = range(3)
#: The parts of the controller a call of :func:`_program` computes (bits; 0 = the whole
#: pipeline, each part held or computed by its flag).
_DO_POS, _DO_CMD, _DO_ATT = 1, 2, 4
#: Integrand kinds of the quadrature states and of the tracked peaks: (a - b)^2 or
#: |a - b|, a^2 + b^2 + c^2 or its root, a.
_SQ_DIFF, _SUM_SQ, _PLAIN = range(3)
_WIDTH = 32             # integers per row (rows are flat: fixed offsets compile to constants)
#: The ports of the attitude-command kernel, in its argument order (``Block.ports``:
#: the block itself may read ``psi_meas`` for ``psi``), and the counts of every kernel's.
_COMMAND_PORTS = (("ax", "ay", "az", "psi", "psi_ref"), ("T_cmd", "phi_d", "theta_d", "psi_d"))
_COMMAND_IN = len(_COMMAND_PORTS[0])
_MIXER_IN = len(COMMAND_NAMES)
_PLANT_IN = len(PRESCRIBED_INPUT_NAMES)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _rows(ci, cv, r0, r1, src, out):  # pragma: no cover - compiled
    """out[dest[r]] = (row r of the sparse matrix) . src for r in [r0, r1).

    ``ci = [nrows, rowptr (nrows + 1), dest (nrows), cols]`` (:func:`_csr`), ``cv``
    the values.
    """
    nrows = ci[0]
    dest = 2 + nrows
    cols = 2 + 2 * nrows
    for r in range(r0, r1):
        acc = 0.0
        for k in range(ci[1 + r], ci[2 + r]):
            acc += cv[k] * src[ci[cols + k]]
        out[ci[dest + r]] = acc


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _stage_rows(prog, row, ci, cv, src, out):  # pragma: no cover - compiled
    """The linear rows of a pipeline stage."""
    r0 = prog[row * _WIDTH + _ARG]
    _rows(ci, cv, r0, r0 + prog[row * _WIDTH + _NOUT], src, out)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _command(src, prog, kv):  # pragma: no cover - compiled
    """The attitude-command law (the first part of the attitude task)."""
    p = _ROW_COMMAND * _WIDTH           # attitude_command_iosys's ports
    if prog[p + _KIND] == _COMMAND:
        c, i, o = prog[p + _ARG], p + _PORTS, p + _PORTS + _COMMAND_IN
        a0, a1, a2, a3, a4 = prog[i], prog[i + 1], prog[i + 2], prog[i + 3], prog[i + 4]
        q0, q1, q2, q3 = prog[o], prog[o + 1], prog[o + 2], prog[o + 3]
        T_d, phi_d, theta_d = attitude_command_kernel(src[a0], src[a1], src[a2], src[a3],
                                                      kv[c], kv[c + 1])
        psi_d = src[a4]
        src[q0] = T_d
        src[q1] = phi_d
        src[q2] = theta_d
        src[q3] = psi_d


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _write_held(src, prog, held, k0, k1):  # pragma: no cover - compiled
    """The held values of the hold row's slots k0..k1-1 into the signal vector."""
    p = _ROW_HOLD * _WIDTH
    for k in range(k0, k1):
        src[prog[p + _PORTS + k]] = held[_H0 + k]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _controller(src, prog, ci, cv, kv, held, do_pos, do_cmd, do_att):  # pragma: no cover
    """The controller part: each of its three parts computed, or its held values."""
    ph = _ROW_HOLD * _WIDTH
    npos, ncmd, nheld = prog[ph + _ARG], prog[ph + _NIN], prog[ph + _NOUT]
    if do_pos:
        _stage_rows(prog, _ROW_CTRL_A, ci, cv, src, src)
    else:
        _write_held(src, prog, held, 0, npos)
    if do_cmd:
        _command(src, prog, kv)
    else:
        _write_held(src, prog, held, npos, npos + ncmd)
    if do_att:
        _stage_rows(prog, _ROW_CTRL_B, ci, cv, src, src)
    else:
        _write_held(src, prog, held, npos + ncmd, nheld)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _state_rows(prog, row, held_task, ci, cv, src, dX):  # pragma: no cover - compiled
    """A task's state derivatives: its linear rows, or zero while the task holds."""
    p = row * _WIDTH
    if held_task:
        dest = 2 + ci[0]
        for r in range(prog[p + _ARG], prog[p + _ARG] + prog[p + _NOUT]):
            dX[ci[dest + r]] = 0.0
    else:
        _stage_rows(prog, row, ci, cv, src, dX)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _exogenous(t, src, pp, prog, kv, sc, n, up):  # pragma: no cover - compiled
    """The pipeline's first stages at (t, state ``src[:n]``): the scenario signals that
    vary, a wall's force, the rotors' wrench from their speed states."""
    p = _ROW_RAMPS * _WIDTH                 # the scenario signals that vary (the
    for k in range(prog[p + _NOUT]):        # constant ones stay put): signals.py
        e = prog[p + _PORTS + k]
        src[n + e] = signal_value(sc, e, t)
    o = prog[p + _ARG]                      # a wall (contact.py): its force adds to the
    if o > 0:                               # end-effector force signals fe_x, fe_y, fe_z
        contact_force_kernel(src, pp, sc, o, up)
        for k in range(3):
            src[n + int(sc[o + _CONTACT_PACKED + k])] += up[6 + k]
    p = _ROW_ROTORS * _WIDTH                # the rotors' wrench, from their speed states
    if prog[p + _KIND] == _ROTORS:
        c, i, o = prog[p + _ARG], p + _PORTS, p + _PORTS + 4
        U1, U2, U3, U4 = wrench_kernel(src[prog[i]], src[prog[i + 1]], src[prog[i + 2]],
                                       src[prog[i + 3]], kv[c + 1], kv[c + 2], kv[c + 3])
        src[prog[o]] = U1
        src[prog[o + 1]] = U2
        src[prog[o + 2]] = U3
        src[prog[o + 3]] = U4


# Not inlined: :func:`_sample_controller` calls it up to four times a sample, and each
# inlined copy of the pipeline was compiled anew (half of the engine's cold compile,
# benchmarks/bench_compile.py).
@numba.njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def _controller_part(t, src, pp, prog, ci, cv, kv, sc, n, held, up,
                     part):  # pragma: no cover - compiled
    """A controller sample's outputs at (t, state ``src[:n]``): the parts of bits
    :data:`_DO_POS`, :data:`_DO_CMD`, :data:`_DO_ATT` of ``part`` computed into ``src``,
    the others' held values written; the plant side is not evaluated.  Callers pass
    ``part`` as ``np.int64(...)``, not a literal (one compiled version, not four)."""
    _exogenous(t, src, pp, prog, kv, sc, n, up)
    _controller(src, prog, ci, cv, kv, held, (part & _DO_POS) != 0, (part & _DO_CMD) != 0,
                (part & _DO_ATT) != 0)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _program(t, src, pp, prog, ci, cv, kv, sc, dX, record, held, up, Mw,
             F):  # pragma: no cover - compiled
    """Run the pipeline at (t, state ``src[:n]``): the blocks' outputs into ``src``, the
    derivative into ``dX`` (size n).

    A part of the controller whose flag is set (``held[0]`` the position task,
    ``held[1]`` the command law, ``held[2]`` the attitude rows: a sampled controller) is
    skipped and its outputs are the held values ``held[_H0:]``; its states do not move.
    A controller sample computes its parts with :func:`_controller_part`.
    """
    n = dX.size
    _exogenous(t, src, pp, prog, kv, sc, n, up)
    hold_pos = held[0] > 0.5
    hold_att = held[2] > 0.5
    _controller(src, prog, ci, cv, kv, held, not hold_pos, held[1] < 0.5, not hold_att)
    _stage_rows(prog, _ROW_LOOP_A, ci, cv, src, src)
    p = _ROW_MIXER * _WIDTH                 # mixer_iosys's ports, then the flag
    if prog[p + _KIND] == _MIXER:
        c, i, o = prog[p + _ARG], p + _PORTS, p + _PORTS + _MIXER_IN
        a0, a1, a2, a3 = prog[i], prog[i + 1], prog[i + 2], prog[i + 3]
        k_T, k_Q, d, w_lo, w_hi = kv[c], kv[c + 1], kv[c + 2], kv[c + 3], kv[c + 4]
        if kv[c + 5] > 0.5:
            w1, w2, w3, w4, U1, U2, U3, U4, sat = mix_kernel(src[a0], src[a1], src[a2],
                                                             src[a3], k_T, k_Q, d, w_lo, w_hi)
        else:                               # the request itself; nothing saturates
            w1, w2, w3, w4, U1, U2, U3, U4, sat = _unsaturated_kernel(
                src[a0], src[a1], src[a2], src[a3], k_T, k_Q, d, w_lo, w_hi)
            sat = False
        src[prog[o]] = U1
        src[prog[o + 1]] = U2
        src[prog[o + 2]] = U3
        src[prog[o + 3]] = U4
        src[prog[o + 4]] = w1
        src[prog[o + 5]] = w2
        src[prog[o + 6]] = w3
        src[prog[o + 7]] = w4
        src[prog[o + 8]] = 1.0 if sat else 0.0
    _stage_rows(prog, _ROW_LOOP_B, ci, cv, src, src)
    p = _ROW_PLANT * _WIDTH                 # the states' derivative into dX, tau_j out
    for k in range(_PLANT_IN):
        up[k] = src[prog[p + _PORTS + k]]
    o = prog[p + _ARG]                      # wind (wind.py): drag at the body origin
    if o > 0:
        kd = sc[o]
        rx = signal_value_at(sc, o + 1, np.int64(0), t) - src[6]   # air relative to the body
        ry = signal_value_at(sc, o + 1, np.int64(1), t) - src[7]
        rz = signal_value_at(sc, o + 1, np.int64(2), t) - src[8]
        sp = kd * math.sqrt(rx * rx + ry * ry + rz * rz)
        src[prog[p + _PORTS + _PLANT_IN]] = prescribed_state_derivative_force_work(
            src, up, pp, dX, Mw, F, sp * rx, sp * ry, sp * rz)
    else:
        src[prog[p + _PORTS + _PLANT_IN]] = prescribed_state_derivative_work(
            src, up, pp, dX, Mw, F)
    _state_rows(prog, _ROW_DERIV, hold_pos, ci, cv, src, dX)      # the linear blocks' states
    _state_rows(prog, _ROW_DERIV_ATT, hold_att, ci, cv, src, dX)
    _stage_rows(prog, _ROW_DERIV_REST, ci, cv, src, dX)
    _stage_rows(prog, _ROW_ROTOR_DERIV, ci, cv, src, dX)   # the rotors never hold
    p = _ROW_QUAD * _WIDTH                  # the metrics' integrands (quadrature states)
    q0 = prog[p + _ARG]
    for k in range(prog[p + _NOUT]):
        i = p + _PORTS + 4 * k
        kind, a, b, c = prog[i], prog[i + 1], prog[i + 2], prog[i + 3]
        if kind == _SQ_DIFF:
            e = src[a] - src[b]
            dX[q0 + k] = e * e
        elif kind == _SUM_SQ:
            dX[q0 + k] = src[a] * src[a] + src[b] * src[b] + src[c] * src[c]
        else:
            dX[q0 + k] = src[a]
    p = _ROW_EE * _WIDTH                    # recorded only
    if record and prog[p + _NOUT] > 0:
        end_effector_kernel(src, pp, up)
        for k in range(prog[p + _NOUT]):
            src[prog[p + _PORTS + k]] = up[k]


# _nrt=False: no reference counting in the right-hand side (it allocates nothing); with
# it, numba increfs and decrefs every array argument atomically on each call, because
# its pruning pass gives up on branching code (numba issue #2350).
@numba.njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def _evaluate(t, src, pp, prog, ci, cv, kv, sc, rec, dX, sig, record, held, up, Mw,
              F):  # pragma: no cover - compiled
    """Closed-loop derivative dX at (t, state ``src[:dX.size]``), and the recorded
    signals sig if ``record`` (``sig[k] = src[rec[k]]``).

    Scratch, owned by the caller: src (the signals, its state part written by the
    caller), up (>= every block's port count), Mw (7, 7), F (7,).  Nothing is
    allocated; the kernels it calls are inlined into it.
    """
    _program(t, src, pp, prog, ci, cv, kv, sc, dX, record, held, up, Mw, F)
    if record:
        for k in range(rec.size):
            sig[k] = src[rec[k]]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _load(X, src):  # pragma: no cover - compiled
    """The state X into the signal vector's state part."""
    for i in range(X.size):
        src[i] = X[i]


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _latch(src, prog, held, pending, k0, k1, delay, flag):  # pragma: no cover - compiled
    """A task's new outputs (the hold row's slots k0..k1-1, computed in ``src``): held
    at once, or, with ``delay``, the last sample's (``pending``) held and the new ones
    pending.  The first sample of a run is applied at once (nothing is pending)."""
    p = _ROW_HOLD * _WIDTH
    if delay and pending[flag] > 0.5:
        for k in range(k0, k1):
            held[_H0 + k] = pending[_H0 + k]
            pending[_H0 + k] = src[prog[p + _PORTS + k]]
    else:
        for k in range(k0, k1):
            v = src[prog[p + _PORTS + k]]
            held[_H0 + k] = v
            pending[_H0 + k] = v
    held[flag] = 1.0
    pending[flag] = 1.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sample_controller(t, X, pp, prog, ci, cv, kv, sc, dX, src, held, pending, up, Mw, F,
                       kind, cfg, zpi, zpv, zai, zav):  # pragma: no cover - compiled
    """The controller samples at t (``kind``: bits :data:`_ATT_SAMPLE`,
    :data:`_POS_SAMPLE`): outputs from the current states, then the ZOH update.

    One task (``cfg[_CFG_JOINT]``, ``sample_time=``): the whole controller, its outputs
    applied at once or one sample later (``cfg[_CFG_DELAY_ATT]``).  Two tasks: the
    position task first (unless its outputs come from Python, ``cfg[_CFG_EXTERNAL]``),
    then the attitude task (the command law and the attitude rows; only the attitude
    rows if the command law's outputs come from Python), which reads the position
    outputs in force; each task's outputs are applied at once or one of its samples
    later (``cfg[_CFG_DELAY_POS]``, ``cfg[_CFG_DELAY_ATT]``) and held until its next
    sample.  Each task's states in X advance by its rows ``zpi, zpv`` (position) or
    ``zai, zav`` (attitude): the ZOH of the same A, B at its own period, from the inputs
    it read at t.
    """
    _load(X, src)
    n = dX.size
    ph = _ROW_HOLD * _WIDTH
    npos, ncmd, nheld = prog[ph + _ARG], prog[ph + _NIN], prog[ph + _NOUT]
    ext = cfg[_CFG_EXTERNAL]
    if cfg[_CFG_JOINT]:
        _controller_part(t, src, pp, prog, ci, cv, kv, sc, n, held, up,
                         np.int64(_DO_POS | _DO_CMD | _DO_ATT))
        _latch(src, prog, held, pending, 0, nheld, cfg[_CFG_DELAY_ATT] != 0, 0)
        held[1] = held[2] = pending[1] = pending[2] = 1.0
        _rows(zpi, zpv, 0, zpi[0], src, X)      # src holds the states and inputs at t
        _rows(zai, zav, 0, zai[0], src, X)
        return
    pos = (kind & _POS_SAMPLE) != 0 and ext == _EXT_NONE
    att = (kind & _ATT_SAMPLE) != 0 and ext != _EXT_CASCADE
    if pos:
        _controller_part(t, src, pp, prog, ci, cv, kv, sc, n, held, up, np.int64(_DO_POS))
        _latch(src, prog, held, pending, 0, npos, cfg[_CFG_DELAY_POS] != 0, 0)
    if att:     # (writes the position outputs in force into src first)
        if ext == _EXT_NONE:
            _controller_part(t, src, pp, prog, ci, cv, kv, sc, n, held, up,
                             np.int64(_DO_CMD | _DO_ATT))
            _latch(src, prog, held, pending, npos, npos + ncmd, cfg[_CFG_DELAY_ATT] != 0, 1)
        else:
            _controller_part(t, src, pp, prog, ci, cv, kv, sc, n, held, up, np.int64(_DO_ATT))
        _latch(src, prog, held, pending, npos + ncmd, nheld, cfg[_CFG_DELAY_ATT] != 0, 2)
    if pos:     # the position rows read states, measurements and references only
        _rows(zpi, zpv, 0, zpi[0], src, X)
    if att:     # the attitude rows also read the position (command) outputs in force
        _rows(zai, zav, 0, zai[0], src, X)


# Dormand-Prince 5(4) tableau.
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
_A = np.array([
    [0, 0, 0, 0, 0, 0],
    [1 / 5, 0, 0, 0, 0, 0],
    [3 / 40, 9 / 40, 0, 0, 0, 0],
    [44 / 45, -56 / 15, 32 / 9, 0, 0, 0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0],
    [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
])
_B5 = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0])
_B4 = np.array([5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])
_E = _B5 - _B4
# Shampine's fourth-order continuous extension (Hairer's DOPRI5 ``CONTD5``).
_D = np.array([-12715105075 / 11282082432, 0.0, 87487479700 / 32700410799,
               -10690763975 / 1880347072, 701980252875 / 199316789632,
               -1453857185 / 822651844, 69997945 / 29380423])
# Step-size control: PI (Gustafsson) with Hairer's DOPRI5 constants.  Where the
# step is bounded by stability (the attitude loops' -387 rad/s poles bound DP5's
# step near 8.5 ms) a plain I controller alternates accepted and rejected steps.
_BETA = 0.04
_EXPO = 0.2 - 0.75 * _BETA
_SAFE = 0.9
#: A step may be stretched by up to this factor to land on the next sample (with noisy
#: sensors a 500 Hz controller's ticks otherwise took 1.4 steps each).
_STRETCH = 1.1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _diverged(X, sc, t, angles, positions, limits):  # pragma: no cover - compiled
    """A non-finite state, an angle ``X[angles[k]]`` beyond ``limits[0]``, or a position
    ``X[positions[k, 0]]`` farther than ``limits[1]`` from the scenario signal
    ``positions[k, 1]`` (its reference) at t.  The limits are
    :data:`DIVERGENCE_ANGLE` and :data:`DIVERGENCE_POSITION`."""
    for k in range(X.size):
        if not np.isfinite(X[k]):
            return True
    for k in range(angles.size):
        if abs(X[angles[k]]) > limits[0]:
            return True
    for k in range(positions.shape[0]):
        e = positions[k, 1]
        if abs(X[positions[k, 0]] - signal_value(sc, e, t)) > limits[1]:
            return True
    return False


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _next_stop(j, kinds):  # pragma: no cover - compiled
    """The first index >= j the step must land on: a controller sample or the end."""
    m = kinds.size
    while j < m - 1 and (kinds[j] & _LANDS) == 0:
        j += 1
    return j


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _dense_output(X, Xs, K, hh, th, out):  # pragma: no cover - compiled
    """The state at ``t + th * hh`` inside a DP5 step from X to Xs with stages K:
    Shampine's fourth-order continuous extension (Hairer's DOPRI5 ``CONTD5``)."""
    th1 = 1.0 - th
    for i in range(X.size):
        dy = Xs[i] - X[i]
        b = hh * K[0, i] - dy
        c = dy - hh * K[6, i] - b
        d = 0.0
        for r in range(7):
            d += _D[r] * K[r, i]
        out[i] = X[i] + th * (dy + th1 * (b + th * (c + th1 * hh * d)))


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _dense_rate(X, Xs, K, hh, th, i):  # pragma: no cover - compiled
    """d/dt of component i of :func:`_dense_output` at ``t + th * hh``: the continuous
    extension's own derivative (``K[0, i]`` at ``th = 0``)."""
    dy = Xs[i] - X[i]
    b = hh * K[0, i] - dy
    c = dy - hh * K[6, i] - b
    d = 0.0
    for r in range(7):
        d += _D[r] * K[r, i]
    th1 = 1.0 - th
    R = c + th1 * hh * d
    Q = b + th * R
    P = dy + th1 * Q
    dP = -Q + th1 * (R - th * hh * d)
    return (P + th * dP) / hh


#: Where the sensing tick's integer configuration holds the state indices of vx, vy, vz
#: (:data:`~qarm_ctrl.sensing.kernels.TICK_INT`, then phi ... wz, x, y, z, vx, ...).
_SI_V = len(TICK_INT) + 9


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _update_peaks(src, peaks, peak_val):  # pragma: no cover - compiled
    """Running maxima of the tracked signals at the point whose signals ``src`` holds."""
    for k in range(peaks.shape[0]):
        kind, a, b, c = peaks[k, 0], peaks[k, 1], peaks[k, 2], peaks[k, 3]
        if kind == _SQ_DIFF:
            v = abs(src[a] - src[b])
        elif kind == _SUM_SQ:
            v = math.sqrt(src[a] * src[a] + src[b] * src[b] + src[c] * src[c])
        else:
            v = src[a]
        if v > peak_val[k]:
            peak_val[k] = v


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _refine_peaks(t, X, Xs, K, hh, sc, peaks, peak_val):  # pragma: no cover - compiled
    """Interior extrema of the tracked state errors inside a step, on the continuous
    extension: where ``d(x_i - ref)/dt`` changes sign between the step's ends, a
    golden-section search for the extremum of the dense-output polynomial."""
    n = X.size
    ne = int(sc[0])                         # the scenario's signals (signals.py)
    g = 0.5 * (math.sqrt(5.0) - 1.0)
    for k in range(peaks.shape[0]):
        a, b = peaks[k, 1], peaks[k, 2]
        if peaks[k, 0] != _SQ_DIFF or a >= n:
            continue
        e = b - n
        driven = 0 <= e < ne                # else the reference is 0
        d0 = K[0, a] - (signal_rate(sc, e, t) if driven else 0.0)
        d1 = K[6, a] - (signal_rate(sc, e, t + hh) if driven else 0.0)
        if not d0 * d1 < 0.0:
            continue
        sgn = 1.0 if d0 > 0.0 else -1.0
        dy = Xs[a] - X[a]
        bb = hh * K[0, a] - dy
        cc = dy - hh * K[6, a] - bb
        dd = 0.0
        for r in range(7):
            dd += _D[r] * K[r, a]
        lo, hi = 0.0, 1.0
        best = 0.0
        for _ in range(48):
            th = hi - g * (hi - lo)
            th2 = lo + g * (hi - lo)
            r1 = signal_value(sc, e, t + th * hh) if driven else 0.0
            r2 = signal_value(sc, e, t + th2 * hh) if driven else 0.0
            v1 = sgn * (X[a] + th * (dy + (1.0 - th) * (bb + th * (cc + (1.0 - th) * hh * dd)))
                        - r1)
            v2 = sgn * (X[a] + th2 * (dy + (1.0 - th2) * (bb + th2 * (cc + (1.0 - th2) * hh
                                                                         * dd)))
                        - r2)
            if v1 > v2:
                hi = th2
                best = v1
            else:
                lo = th
                best = v2
        if abs(best) > peak_val[k]:
            peak_val[k] = abs(best)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _stop_sample(j, t, X, t_out, sig_out, X_end, pp, prog, ci, cv, kv, sc, rec, dX, sig,
                 held, src, up, Mw, F):  # pragma: no cover - compiled
    """A run stopping early at t in state X: the last sample, unless the output at t
    is already written (a step landed there); returns the number of samples written."""
    X_end[:] = X
    if j > 0 and t_out[j - 1] >= t:
        return j
    rec_on = np.bool_(True)     # (not a literal: see _integrate)
    _load(X, src)
    _evaluate(t, src, pp, prog, ci, cv, kv, sc, rec, dX, sig, rec_on, held, up, Mw, F)
    sig_out[j] = sig
    return j + 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _integrate(X0, t_out, pp, prog, ci, cv, kv, sc, rec, angles, positions, limits,
               rtol, atol, step, hmin, max_steps, sig_out, X_end, counts,
               kinds, zpi, zpv, zai, zav, held, pending, cfg, src0, peaks,
               peak_val, sn_si, sn_sf, cf_M, cf_x, cf_next, kf_F, kf_G, kf_K, kf_Fpow,
               kf_ring, kf_out, err_g, err_a, err_h, err_f, fixbuf, sn_u,
               sn_a):  # pragma: no cover
    """Adaptive DP5(4) from t_out[0] through t_out[-1]; signals at each t_out.

    Steps land exactly on the controller samples (``kinds != 0``: the sample kinds of
    :func:`_sample_controller`) and on
    ``t_out[-1]``; every other output time is filled from the step that spans it
    by the continuous extension (dense output), so the output grid does not
    shorten the steps.

    Returns (number of samples written, accepted steps, rejected steps, status,
    time reached, next step size: the next chunk starts with it) with status
    0 = completed, 1 = diverged (non-finite state or derivative, attitude or
    position bound), 3 = the step budget ``max_steps`` (accepted plus
    rejected, over the whole run: ``counts[1]``) is spent.  A step at the minimum
    size ``hmin`` is accepted even if it fails the error test (counted in
    ``counts[0]``): where the loop chatters in rotor saturation the error test
    would otherwise shrink the step without end.  ``counts[2] = 1`` marks a
    divergence found as a non-finite derivative (the state itself still finite).

    The metrics' quadrature states (the last ones, row ``_ROW_QUAD``) are integrated
    with the step but left out of its error test, so they do not change the steps.
    ``peak_val`` holds the running maxima of the signals of ``peaks`` at every
    accepted step's end, and at the interior extrema of the state errors on the
    continuous extension (:func:`_refine_peaks`).  ``step = [h, err_old,
    after_rejection]`` is the step controller's state, read at the start and written at
    a completed end, so a run integrated in several calls (chunks) takes the steps of
    one call.

    With estimators (``kinds`` bit :data:`_IMU_SAMPLE` at every base tick; ``sn_si``,
    ``sn_sf`` and the arrays after them: :func:`~qarm_ctrl.sensing.kernels.
    sensor_tick_kernel`'s), the sensors are sampled and the estimators stepped at each
    base tick, before the controller samples there (a tick between a sampled
    controller's ticks, :data:`_IMU_DENSE`, is not landed on: its state comes from the
    continuous extension, as an output sample's, and its derivative from the right-hand
    side there if it is recorded, else from the extension's own derivative, which
    spares an evaluation at four base ticks in five of a 1 kHz IMU under a 500 Hz
    controller recorded at 50 Hz); the estimates sit in
    their slots of the signal vector (written back into ``src0`` at the end, for the next
    chunk).
    """
    n = X0.size
    m = t_out.size
    # _evaluate's ``record`` as a bool value, never a literal True / False: numba
    # compiles a callee once per literal argument value (three _evaluate's, a third of
    # the cold compile; benchmarks/bench_compile.py).
    rec_on, rec_off = np.bool_(True), np.bool_(False)
    X = X0.copy()
    K = np.empty((7, n))
    Xs = np.empty(n)
    Ek = np.empty(n)     # error estimate of a step
    dXd = np.empty(n)
    dK = np.empty(n)     # a stage's derivative, copied into its row of K
    nsig = sig_out.shape[1]
    sig = np.empty(nsig)
    up = np.empty(_WIDTH)          # longer than any block's port list
    src = src0.copy()              # the signals (its own array: it aliases nothing)
    Mw = np.empty((7, 7))
    F = np.empty(7)
    t = t_out[0]
    if kinds[0] & _SENSE:
        sensor_tick_kernel(int(round(t * sn_sf[sn_sf.size - 1])), X, K[0], src, sn_si, sn_sf,
                           cf_M, cf_x, cf_next, kf_F, kf_G, kf_K, kf_Fpow, kf_ring, kf_out,
                           err_g, err_a, err_h, err_f, fixbuf, sn_u, sn_a)
    if kinds[0] & _CTRL_SAMPLE:
        _sample_controller(t, X, pp, prog, ci, cv, kv, sc, dXd, src, held, pending, up, Mw,
                           F, kinds[0], cfg, zpi, zpv, zai, zav)
    _load(X, src)
    _evaluate(t, src, pp, prog, ci, cv, kv, sc, rec, K[0], sig, rec_on, held, up, Mw, F)
    sig_out[0] = sig
    _update_peaks(src, peaks, peak_val)
    n_err = n - prog[_ROW_QUAD * _WIDTH + _NOUT]     # not the quadrature states
    h = step[0]                    # the step controller's state, carried between calls
    accepted = 0
    rejected = 0
    err_old = step[1]
    after_rejection = step[2] > 0.5
    j = np.int64(1)                # the next output to write (not a literal: see above)
    stop = _next_stop(j, kinds)
    while j < m:
        t_stop = t_out[stop]
        hh = min(h, t_stop - t)
        # A step within _STRETCH of the next landing point is stretched to land there
        # (MATLAB's ode45 rule), rather than followed by a sliver of a step.
        lands = _STRETCH * h >= t_stop - t - 1e-12 * max(1.0, abs(t_stop))
        if lands:
            hh = t_stop - t
        counts[1] += 1
        if counts[1] > max_steps:
            return (_stop_sample(j, t, X, t_out, sig_out, X_end, pp, prog, ci, cv, kv, sc,
                                 rec, dXd, sig, held, src, up, Mw, F), accepted, rejected, 3, t, h)
        for s in range(1, 7):  # each stage's state is built where _evaluate reads it
            for i in range(n):
                src[i] = X[i]
            for r in range(s):  # row by row: contiguous, vectorised
                c = hh * _A[s, r]
                if c != 0.0:
                    for i in range(n):
                        src[i] += c * K[r, i]
            _evaluate(t + _C[s] * hh, src, pp, prog, ci, cv, kv, sc, rec, dK, sig, rec_off,
                      held, up, Mw, F)
            for i in range(n):  # (not K[s] as the argument: a view costs more)
                K[s, i] = dK[i]
        for i in range(n):      # the 5th-order solution (FSAL: row 6 of A is B5)
            Xs[i] = src[i]
        Ek[:] = 0.0
        for r in range(7):
            c = hh * _E[r]
            if c != 0.0:
                for i in range(n):
                    Ek[i] += c * K[r, i]
        err = 0.0
        for i in range(n_err):
            q = Ek[i] / (atol + rtol * max(abs(X[i]), abs(Xs[i])))
            err += q * q
        if not math.isfinite(err):  # a stage blew up: no step size would pass
            counts[2] = 1
            return (_stop_sample(j, t, X, t_out, sig_out, X_end, pp, prog, ci, cv, kv, sc,
                                 rec, dXd, sig, held, src, up, Mw, F), accepted, rejected, 1, t, h)
        err = max(math.sqrt(err / n_err), 1e-10)  # (0.0 ** -0.2 would raise)
        forced = err > 1.0 and hh <= hmin
        if forced:
            counts[0] += 1
        if not (err <= 1.0 or forced):
            rejected += 1
            after_rejection = True
            h = max(hmin, hh / min(5.0, err ** _EXPO / _SAFE))
            continue
        t_new = t_stop if lands else t + hh
        _update_peaks(src, peaks, peak_val)   # src: the signals at the step's end
        _refine_peaks(t, X, Xs, K, hh, sc, peaks, peak_val)
        # Outputs strictly inside the step, from the continuous extension.
        while j < stop and t_out[j] <= t_new:
            th = (t_out[j] - t) / hh
            _dense_output(X, Xs, K, hh, th, src)
            out_here = (kinds[j] & _NOT_OUT) == 0
            if out_here or (kinds[j] & _IMU_DENSE) == 0:
                _evaluate(t_out[j], src, pp, prog, ci, cv, kv, sc, rec, dXd, sig, out_here,
                          held, up, Mw, F)
            else:   # a base tick between outputs: the accelerometer's dv/dt (all the tick
                for i in range(3):      # reads of dX) from the continuous extension
                    v = sn_si[_SI_V + i]
                    dXd[v] = _dense_rate(X, Xs, K, hh, th, v)
            if kinds[j] & _IMU_DENSE:   # a base tick inside the step (src: its state)
                sensor_tick_kernel(int(round(t_out[j] * sn_sf[sn_sf.size - 1])), src, dXd,
                                   src, sn_si, sn_sf, cf_M, cf_x, cf_next, kf_F, kf_G, kf_K,
                                   kf_Fpow, kf_ring, kf_out, err_g, err_a, err_h, err_f,
                                   fixbuf, sn_u, sn_a)
                if out_here:
                    for i in range(rec.size):
                        sig[i] = src[rec[i]]
            if out_here:
                sig_out[j] = sig
            j += 1
        t = t_new
        for i in range(n):
            X[i] = Xs[i]
            K[0, i] = K[6, i]
        accepted += 1
        fac = max(0.1, min(5.0, err ** _EXPO / err_old ** _BETA / _SAFE))  # h_new = hh / fac
        if after_rejection:
            fac = max(fac, 1.0)
        if not lands or fac > 1.0:  # a step shortened to land keeps h unless it must shrink
            h = max(hmin, hh / fac)
        err_old = max(err, 1e-4)
        after_rejection = False
        if _diverged(X, sc, t, angles, positions, limits):
            return (_stop_sample(j, t, X, t_out, sig_out, X_end, pp, prog, ci, cv, kv, sc,
                                 rec, dXd, sig, held, src, up, Mw, F), accepted, rejected, 1, t, h)
        if lands:
            if kinds[stop] & _SENSE:        # K[0]: the derivative at t from the left
                sensor_tick_kernel(int(round(t * sn_sf[sn_sf.size - 1])), X, K[0], src, sn_si,
                                   sn_sf, cf_M, cf_x, cf_next, kf_F, kf_G, kf_K, kf_Fpow,
                                   kf_ring, kf_out, err_g, err_a, err_h, err_f, fixbuf, sn_u,
                                   sn_a)
            if kinds[stop] & _CTRL_SAMPLE:
                _sample_controller(t, X, pp, prog, ci, cv, kv, sc, dXd, src, held, pending,
                                   up, Mw, F, kinds[stop], cfg, zpi, zpv, zai, zav)
            # Also refreshes K[0]: a sample changes the held commands and the
            # controller states.
            _load(X, src)
            out_here = (kinds[stop] & _NOT_OUT) == 0
            _evaluate(t, src, pp, prog, ci, cv, kv, sc, rec, K[0], sig, out_here, held, up,
                      Mw, F)
            if out_here:
                sig_out[stop] = sig
            _update_peaks(src, peaks, peak_val)
            j = stop + 1
            stop = _next_stop(j, kinds)
    X_end[:] = X
    if sn_si.size > 0:                # the estimates in force, for the next chunk
        for i in range(sn_si.size - _N_SENSING, sn_si.size):
            src0[sn_si[i]] = src[sn_si[i]]
    step[0] = h
    step[1] = err_old
    step[2] = 1.0 if after_rejection else 0.0
    return m, accepted, rejected, 0, t, h


# -- the compiled engine's layout, generated from the wiring's names ---------------------

#: The plant states the divergence test reads: attitude angles, and positions with the
#: scenario signal each is compared with.
_DIVERGENCE_ANGLES = ("phi", "theta")
_DIVERGENCE_POSITIONS = (("x", "x_ref"), ("y", "y_ref"), ("z", "z_ref"))
#: The recorded name of the mixer kernel's saturation flag (``mixer_iosys`` has no
#: such output; the python-control engine recomputes it).
_SATURATED = "saturated"
#: The integrals the fast engine integrates with the state (quadrature states): name,
#: integrand kind, the signals it reads.  :func:`compute_metrics` turns them into the
#: integral metrics, exact to the integrator's accuracy and independent of output_dt.
_QUADRATURES = (
    ("x_error_sq", _SQ_DIFF, ("x", "x_ref")),
    ("y_error_sq", _SQ_DIFF, ("y", "y_ref")),
    ("z_error_sq", _SQ_DIFF, ("z", "z_ref")),
    ("torque_sq", _SUM_SQ, ("tau_x_cmd", "tau_y_cmd", "tau_z_cmd")),
    ("saturated", _PLAIN, (_SATURATED,)),
)
#: The peaks it tracks at every step (and, for the state errors, inside the steps on the
#: continuous extension): name, kind, signals (None: zero).
_PEAKS = (
    ("max_abs_x_error", _SQ_DIFF, ("x", "x_ref")),
    ("max_abs_y_error", _SQ_DIFF, ("y", "y_ref")),
    ("max_abs_z_error", _SQ_DIFF, ("z", "z_ref")),
    ("max_abs_roll", _SQ_DIFF, ("phi", None)),
    ("max_abs_pitch", _SQ_DIFF, ("theta", None)),
    ("peak_torque", _SUM_SQ, ("tau_x_cmd", "tau_y_cmd", "tau_z_cmd")),
    *((f"peak_omega_{i}", _PLAIN, (f"omega_{i}",)) for i in range(1, 5)),
)


def _active(drive: dict[str, Signal]) -> list[str]:
    """The scenario signals that are not identically zero: the loop inputs it drives
    (:meth:`Wiring.driven`; a sum with a zero input is its other input)."""
    return [s for s, sig in drive.items() if not sig.is_zero]


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64))


def _matrices(sys: control.StateSpace):
    A, B, C, D = (_f64(m) for m in (sys.A, sys.B, sys.C, sys.D))
    if A.size == 0:  # a static block: keep the shapes two-dimensional
        A = np.zeros((0, 0))
        B = np.zeros((0, D.shape[1]))
        C = np.zeros((D.shape[0], 0))
    return A, B, C, D


def _csr(rows: list[tuple[int, list[tuple[float, int]]]]) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``(destination, [(value, column), ...])`` as the compressed arrays of
    :func:`_rows`: ``ci = [nrows, rowptr (nrows + 1), dest (nrows), cols]`` (int64)
    and the values.  Plain arrays, not a tuple: numba counts references to tuple
    items atomically."""
    rowptr = np.cumsum([0] + [len(terms) for _, terms in rows])
    dest = [d for d, _ in rows]
    cols = [c for _, terms in rows for _, c in terms]
    vals = [v for _, terms in rows for v, _ in terms]
    ci = np.array([len(rows), *rowptr, *dest, *cols], dtype=np.int64)
    return ci, np.array(vals, dtype=np.float64)


def _terms(row: np.ndarray, slots: list[int], zero: int) -> list[tuple[float, int]]:
    """The nonzero products of a matrix row with the signals in ``slots``, in column
    order; a signal held at zero (``zero``) drops out."""
    return [(float(v), s) for v, s in zip(row, slots, strict=True) if v != 0 and s != zero]


@dataclass(frozen=True, eq=False)
class _Layout:
    """The compiled engine's arrays, generated from a wiring's names by :func:`_layout`.

    ``prog`` (the pipeline, scenario ramps not yet bound: :meth:`bind`), ``ci, cv``
    (the linear blocks' rows), ``kv`` (the kernels' constants), ``pp`` (the plant's
    parameters), ``rec`` (the slot of each recorded signal), ``angles``/``positions``
    (what the divergence test reads); ``scenario`` (the scenario signals in ``src``,
    in order, from slot ``n_states``); ``n_states`` (the integrated state: the
    plant's, then the linear blocks'), ``n_src`` (the signal vector), ``n_held`` (the
    sampled controller's outputs); ``lti`` (each linear block with states: A, B, its
    state slots, its input slots) and ``zero`` (the slot that stays 0);
    ``rotor_states`` (the lagging rotors' speed states, if any) and their ``tau_m``;
    ``quad_first`` (the first of the :data:`_QUADRATURES` states) and ``peaks`` (the
    :data:`_PEAKS` table: kind and three slots a row); ``offsets`` (block name -> its
    first state in the integrated state).
    """

    prog: np.ndarray
    ci: np.ndarray
    cv: np.ndarray
    kv: np.ndarray
    pp: np.ndarray
    rec: np.ndarray
    angles: np.ndarray
    positions: np.ndarray
    scenario: tuple[str, ...]
    plant_states: tuple[str, ...]
    n_states: int
    n_src: int
    n_held: int
    lti: tuple
    zero: int
    rotor_states: tuple[int, ...] = ()
    tau_m: float = 0.0
    quad_first: int = 0
    peaks: np.ndarray | None = None
    offsets: dict | None = None
    n_pos_held: int = 0
    held_names: tuple[str, ...] = ()
    n_cmd_held: int = 0
    external: dict | None = None

    def bind(self, drive: dict[str, Signal], contact=None, wind=None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For a scenario's signals (name -> :class:`Signal`) and its wall (a
        :class:`~qarm_ctrl.simulation.contact.Contact` or None): the program with its
        ramps (the signals that vary, recomputed at each evaluation; with a wall, the
        end-effector force too, which the wall's force is added to), the scenario vector
        (:func:`~qarm_ctrl.simulation.signals.pack_signals`, then the wall's record and
        the indices of ``fe_x, fe_y, fe_z``; then the wind's :meth:`Wind.pack`) and the
        signal vector with the constant signals written."""
        sigs = [drive[s] for s in self.scenario]
        values = [sig.initial for sig in sigs]
        prog = self.prog.copy()
        fe = [self.scenario.index(f"fe_{a}") for a in "xyz"] if contact is not None else []
        ramps = [e for e, sig in enumerate(sigs) if not sig.is_constant or e in fe]
        prog[_ROW_RAMPS, _NOUT] = len(ramps)
        prog[_ROW_RAMPS, _PORTS:_PORTS + len(ramps)] = ramps
        svec = pack_signals(sigs)
        if contact is not None:
            prog[_ROW_RAMPS, _ARG] = svec.size
            svec = np.concatenate([svec, contact.pack(), np.array(fe, dtype=float)])
        if wind is not None:
            prog[_ROW_PLANT, _ARG] = svec.size
            svec = np.concatenate([svec, wind.pack()])
        src = np.zeros(self.n_src)
        src[self.n_states:self.n_states + len(values)] = values
        return np.ascontiguousarray(prog.ravel()), svec, src

    def zoh(self, sample_time: float | None, task: str | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
        """The controller blocks' state update over one sample (exact ZOH of their A, B):
        those of ``task`` ("position" or "attitude"), or all; no rows for
        ``sample_time=None``."""
        rows = []
        for A, B, xs, ins, group in self.lti:
            if sample_time is None or (task is not None and group != task):
                continue
            Ad, Bd = _zoh(A, B, sample_time)
            for k, dest in enumerate(xs):
                rows.append((dest, _terms(Ad[k], xs, self.zero) + _terms(Bd[k], ins, self.zero)))
        return _csr(rows)


def _known_group(name: str) -> str | None:
    """The rate group of a controller block of controller/digital.py, or None (sensors,
    analysis-point sums: the task they sit in)."""
    try:
        return rate_group(name)
    except ValueError:
        return None


def _layout(wiring: Wiring, scenario: Iterable[str], signals: tuple[str, ...] = SIGNALS,
            external: tuple[str, ...] = ()) -> _Layout:
    """Generate the compiled engine's arrays from the wiring's signal names.

    ``scenario``: the names of the signals the scenario gives (each gets a slot; a
    loop input not among them is held at zero); ``signals``: the names to record.
    Each block input becomes the slot of the signal of that name; each block output
    a new slot, or, for a linear row equal to one signal, that signal's slot.  The
    blocks go into the pipeline's stages in the wiring's schedule.  ``external``: signals
    no block computes, each given a slot of its own that a stage outside the pipeline
    writes (the estimates and measurements of the sensing stage); ``_Layout.external``
    maps them to their slots.

    Raises
    ------
    ValueError
        Naming the signal or block: no plant kernel, a kernel block whose ports
        are not the kernel's, a block the pipeline cannot place, a recorded signal
        no block produces, ...
    """
    where = f"compiled engine, wiring {wiring.name!r}"
    order, n_controller = wiring.schedule()
    plants = [b for b in wiring.blocks if b.kind == "plant"]
    if len(plants) != 1:
        raise ValueError(f"{where}: needs one block of kind 'plant' (the prescribed-joint "
                         f"plant kernel), found {[b.name for b in plants]}")
    plant = plants[0]
    expected = (PRESCRIBED_INPUT_NAMES, (*PLANT_OUTPUT_NAMES, "tau_j"), STATE_NAMES)
    for what, got, want in zip(("inputs", "outputs", "states"),
                               (plant.ports, plant.outputs, plant.states), expected,
                               strict=True):
        if tuple(got) != tuple(want):
            bad = next((g for g, w in zip(got, want, strict=False) if g != w), None)
            raise ValueError(f"{where}: block {plant.name!r}: the plant kernel's {what} are "
                             f"{', '.join(want)}; the block's differ"
                             + (f" at {bad!r}" if bad else f" ({len(got)} of them)"))
    # The integrated state: the plant's, then each linear block's, in schedule order.
    offset, n = {}, plant.nstates
    for b in order:
        if b.nstates and b is not plant:
            if b.kind not in ("lti", "rotors"):
                raise ValueError(f"{where}: block {b.name!r} ({b.kind}) has states; the "
                                 "compiled engine integrates the plant's, the rotors' and "
                                 "linear blocks'")
            offset[b.name] = n
            n += b.nstates
    quad_first = n                       # the metrics' quadrature states come last
    n += len(_QUADRATURES)
    n_states = n
    rotor_blocks = [b for b in wiring.blocks if b.kind == "rotors"]
    if len(rotor_blocks) > 1:
        raise ValueError(f"{where}: two rotor blocks, {[b.name for b in rotor_blocks]}")
    for b in rotor_blocks:
        if (b.ports != ROTOR_COMMAND_NAMES or b.states != ROTOR_STATE_NAMES
                or len(b.outputs) != 8 or b.outputs[4:] != ROTOR_STATE_NAMES):
            raise ValueError(f"{where}: block {b.name!r}: the rotor kernel reads "
                             f"{', '.join(ROTOR_COMMAND_NAMES)}, has the states "
                             f"{', '.join(ROTOR_STATE_NAMES)} and gives a wrench and them; the "
                             f"block has inputs {', '.join(b.ports)}, outputs "
                             f"{', '.join(b.outputs)}")
    scenario = tuple(scenario)
    slot = {s: k for k, s in enumerate(plant.states)}     # the plant's state outputs
    for e, s in enumerate(scenario):
        slot[s] = n_states + e
    zero = n_states + len(scenario)
    n_src = zero + 1
    for s in external:                                     # written by the sensing stage
        slot[s] = n_src
        n_src += 1
    for s in wiring.inputs:
        slot.setdefault(s, zero)                           # not driven: held at zero

    def new() -> int:
        nonlocal n_src
        n_src += 1
        return n_src - 1

    prog: list[list[int]] = [[kind, 0, 0, 0] for kind in _PIPELINE]
    for r, kind in enumerate(_PIPELINE):
        if kind in (_COMMAND, _MIXER, _ROTORS):
            prog[r][_KIND] = _NONE                         # until such a block comes
    kv: list[float] = []
    rotor_states: list[int] = []
    for b in rotor_blocks:      # outputs of the state alone: available from the start
        rotor_states = [offset[b.name] + k for k in range(b.nstates)]
        slot.update(zip(b.outputs[4:], rotor_states, strict=True))
        wrench = [new() for _ in range(4)]
        slot.update(zip(b.outputs[:4], wrench, strict=True))
        prog[_ROW_ROTORS] = [_ROTORS, len(kv), 4, 4, *rotor_states, *wrench]
        kv += b.constants

    def read(s: str, b) -> int:
        if s not in slot:
            raise ValueError(f"{where}: block {b.name!r} reads {s!r} before a block computes "
                             "it (a state-only output the compiled engine evaluates later?)")
        return slot[s]

    def misplaced(b, why: str) -> ValueError:
        return ValueError(f"{where}: block {b.name!r} ({b.kind}): {why}; the compiled "
                          "pipeline is: controller part (linear rows, the command law, "
                          "linear rows), linear rows, the mixer, linear rows, the plant")

    rows: list = []          # the linear blocks' output rows, stage after stage
    stage_rows: dict[int, list[int]] = {}
    held: list[int] = []     # the position task's outputs, then the attitude task's
    held_att: list[int] = []
    names: list[str] = []    # the signal each held slot carries
    names_att: list[str] = []
    held_cmd: list[int] = []  # the command law's outputs
    names_cmd: list[str] = []
    task: dict[str, str] = {}   # controller block -> "position" | "attitude"
    ee: list[int] = []
    arows: list = []         # the rotors' speed derivatives: (omega_cmd - omega) / tau_m
    plant_done = False
    for i, b in enumerate(order):
        in_controller = i < n_controller
        if b.kind == "rotors":
            if in_controller:
                raise misplaced(b, "the rotors cannot be in the controller part")
            rate = 1.0 / b.constants[0]
            for k, u in enumerate(b.inputs):
                arows.append((rotor_states[k], [(rate, read(u, b)), (-rate, rotor_states[k])]))
            continue
        if plant_done:
            raise misplaced(b, "it would come after the plant")
        computed: list[int] = []
        if b.kind == "lti":
            if in_controller:
                stage = (_ROW_CTRL_A if prog[_ROW_COMMAND][_KIND] == _NONE else _ROW_CTRL_B)
            else:
                stage = (_ROW_LOOP_A if prog[_ROW_MIXER][_KIND] == _NONE else _ROW_LOOP_B)
            A, B, C, D = _matrices(b.system)
            xs = [offset.get(b.name, 0) + k for k in range(b.nstates)]
            for k, s in enumerate(b.outputs):
                terms = _terms(C[k], xs, zero) + [
                    (float(v), read(u, b)) for v, u in zip(D[k], b.inputs, strict=True)
                    if v != 0 and read(u, b) != zero]
                if not terms:
                    slot[s] = zero
                elif len(terms) == 1 and terms[0][0] == 1.0:
                    slot[s] = terms[0][1]                  # the signal itself
                else:
                    slot[s] = new()
                    stage_rows.setdefault(stage, []).append(len(rows))
                    rows.append((slot[s], terms))
                    computed.append((s, slot[s]))
        elif b.kind == "command":
            if not in_controller or prog[_ROW_COMMAND][_KIND] != _NONE:
                raise misplaced(b, "a second command law" if in_controller
                                else "the command law must be in the controller part")
            for what, got, want in (("inputs", b.ports, _COMMAND_PORTS[0]),
                                    ("outputs", b.outputs, _COMMAND_PORTS[1])):
                if tuple(got) != want:
                    raise ValueError(f"{where}: block {b.name!r}: the attitude-command "
                                     f"kernel's {what} are {', '.join(want)}; the block has "
                                     f"{', '.join(got)}")
            ins = [read(u, b) for u in b.inputs]
            outs = [new() for _ in b.outputs]
            slot.update(zip(b.outputs, outs, strict=True))
            computed = list(zip(b.outputs, outs, strict=True))
            prog[_ROW_COMMAND] = [_COMMAND, len(kv), len(ins), len(outs), *ins, *outs]
            kv += b.constants
        elif b.kind == "mixer":
            if in_controller or prog[_ROW_MIXER][_KIND] != _NONE:
                raise misplaced(b, "the mixer must follow the controller part" if in_controller
                                else "a second mixer")
            # The achieved wrench and the speeds, or the speeds alone (commands of
            # lagging rotors, which make the wrench).
            if b.ports != COMMAND_NAMES or len(b.outputs) not in (4, 8):
                raise ValueError(f"{where}: block {b.name!r}: the mixer kernel reads "
                                 f"{', '.join(COMMAND_NAMES)} and gives the achieved wrench "
                                 f"(optional) and the four rotor speeds; the block has inputs "
                                 f"{', '.join(b.ports)}, outputs {', '.join(b.outputs)}")
            if _SATURATED in slot:
                raise ValueError(f"{where}: a signal is already named {_SATURATED!r}")
            ins = [read(u, b) for u in b.inputs]
            computed = [new() for _ in range(9)]
            slot.update(zip((*b.outputs, _SATURATED), computed[9 - len(b.outputs) - 1:],
                            strict=True))
            prog[_ROW_MIXER] = [_MIXER, len(kv), len(ins), len(computed), *ins, *computed]
            kv += b.constants
        else:                                              # the plant
            if in_controller:
                raise misplaced(b, "the plant cannot be in the controller part")
            ins = [read(u, b) for u in b.inputs]
            for s in b.outputs[b.nstates:]:
                slot[s] = new()
            ee = [slot[s] for s in b.outputs[b.nstates:-1]]
            prog[_ROW_PLANT] = [_PLANT, 0, len(ins), 1, *ins, slot[b.outputs[-1]]]
            plant_done = True
        if in_controller:   # before the command law: the position task
            position = b.kind != "command" and prog[_ROW_COMMAND][_KIND] == _NONE
            group = "position" if position else "attitude"
            known = _known_group(b.name)
            if known is not None and known != group:
                raise ValueError(f"{where}: block {b.name!r} is in the {known!r} rate group "
                                 "(controller/digital.py) but the compiled pipeline runs it in "
                                 f"the {group!r} task (the position blocks come before the "
                                 "command law, the attitude blocks from it on)")
            task[b.name] = group
            if b.kind == "command":
                names_cmd.extend(s for s, _ in computed)
                held_cmd.extend(k for _, k in computed)
            else:
                (names if position else names_att).extend(s for s, _ in computed)
                (held if position else held_att).extend(k for _, k in computed)
    for stage, idx in stage_rows.items():
        if idx != list(range(idx[0], idx[0] + len(idx))):  # (stages come in order)
            raise RuntimeError(f"{where}: the rows of stage {stage} are not contiguous")
        prog[stage] = [_LTI, idx[0], 0, len(idx)]
    n_pos_held = len(held)
    held += held_cmd + held_att
    names += names_cmd + names_att
    if len(held) > _WIDTH - _PORTS:
        raise ValueError(f"{where}: the controller has {len(held)} outputs; the compiled "
                         f"pipeline holds at most {_WIDTH - _PORTS}")
    prog[_ROW_HOLD] = [_HOLD, n_pos_held, len(held_cmd), len(held), *held]
    readers = {u: b.name for b in wiring.blocks for u in b.inputs}
    for s in plant.outputs[plant.nstates:-1]:
        if s in readers:
            raise ValueError(f"{where}: block {readers[s]!r} reads {s!r}; the compiled "
                             "engine computes the end-effector position for the record only")
    # The linear blocks' state derivatives, from every signal (all computed by now): the
    # position task's, the attitude task's, then the other blocks'.
    drows, lti = [], []
    first = len(rows)
    for group, row in (("position", _ROW_DERIV), ("attitude", _ROW_DERIV_ATT),
                       (None, _ROW_DERIV_REST)):
        start = len(drows)
        for b in order:
            if b.kind == "lti" and b.nstates and task.get(b.name) == group:
                A, B, _, _ = _matrices(b.system)
                xs = [offset[b.name] + k for k in range(b.nstates)]
                ins = [read(u, b) for u in b.inputs]
                for k, dest in enumerate(xs):
                    drows.append((dest, _terms(A[k], xs, zero) + _terms(B[k], ins, zero)))
                if group is not None:
                    lti.append((A, B, xs, ins, group))
        prog[row] = [_DERIV, first + start, 0, len(drows) - start]
    prog[_ROW_ROTOR_DERIV] = [_DERIV, len(rows) + len(drows), 0, len(arows)]
    prog[_ROW_EE] = [_EE, 0, 0, len(ee), *ee]
    ci, cv = _csr(rows + drows + arows)
    rec = []
    for s in signals:
        if wiring.carrier(s) not in slot:
            raise ValueError(f"{where}: the recorded signal {s!r} is produced by no block "
                             "and is not a scenario signal")
        rec.append(slot[wiring.carrier(s)])

    def table(entries) -> list[list[int]]:
        out = []
        for name, kind, names in entries:
            missing = [u for u in names if u is not None and wiring.carrier(u) not in slot]
            if missing:
                raise ValueError(f"{where}: the metric {name!r} reads {missing[0]!r}, which no "
                                 "block produces")
            ports = [slot[wiring.carrier(u)] if u is not None else zero for u in names]
            out.append([kind, *(ports + [zero] * (3 - len(ports)))])
        return out

    prog[_ROW_QUAD] = [_QUAD, quad_first, 0, len(_QUADRATURES),
                       *(v for row in table(_QUADRATURES) for v in row)]
    peaks = np.array(table(_PEAKS), dtype=np.int64).reshape(-1, 4)
    for s in _DIVERGENCE_ANGLES:
        if s not in plant.states:
            raise ValueError(f"{where}: the divergence test reads the plant state {s!r}")
    for s, ref in _DIVERGENCE_POSITIONS:
        if s not in plant.states or ref not in scenario:
            raise ValueError(f"{where}: the divergence test compares the plant state {s!r} "
                             f"with the scenario signal {ref!r}")
    for stage, (kind, r) in enumerate(zip(_PIPELINE, prog, strict=True)):
        need = len(scenario) if kind == _RAMPS else len(r) - _PORTS   # (ramps: bind's)
        if _PORTS + need > _WIDTH:
            raise ValueError(f"{where}: pipeline stage {stage} needs {need} slots; a row "
                             f"holds {_WIDTH - _PORTS}")
    prog_arr = np.zeros((len(prog), _WIDTH), dtype=np.int64)
    for k, r in enumerate(prog):
        prog_arr[k, :len(r)] = r
    return _Layout(
        prog=prog_arr, ci=ci, cv=cv, kv=_f64(kv), pp=_f64(plant.constants),
        rec=np.array(rec, dtype=np.int64),
        angles=np.array([slot[s] for s in _DIVERGENCE_ANGLES], dtype=np.int64),
        positions=np.array([[slot[s], scenario.index(r)] for s, r in _DIVERGENCE_POSITIONS],
                           dtype=np.int64).reshape(-1, 2),
        scenario=scenario, plant_states=plant.states, n_states=n_states, n_src=n_src,
        n_held=len(held), lti=tuple(lti), zero=zero, rotor_states=tuple(rotor_states),
        n_pos_held=n_pos_held, held_names=tuple(names), n_cmd_held=len(held_cmd),
        tau_m=rotor_blocks[0].constants[0] if rotor_blocks else 0.0, quad_first=quad_first,
        peaks=peaks, offsets={plant.name: 0, **offset},
        external={s: slot[s] for s in external})


def _time_grid(duration: float, output_dt: float) -> np.ndarray:
    """Uniform samples from 0 to ``duration`` inclusive, spaced at most ``output_dt``."""
    n = max(1, math.ceil(duration / output_dt - 1e-9))
    return np.linspace(0.0, duration, n + 1)


# The histories of one run may take at most half the machine's memory, and no
# more than 8 GiB (issue 11: ``duration = 1e9`` once asked numpy for 373 GiB).
def history_limit() -> int:
    """The most memory [bytes] a run's histories may take (see :func:`simulate`)."""
    try:
        physical = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, OSError, ValueError):
        physical = 16 * 2**30
    return int(min(8 * 2**30, physical // 2))


def _check_history_size(duration: float, output_dt: float, sample_time: float | None) -> None:
    """Refuse, before anything is allocated, a run whose histories would not fit."""
    samples = math.ceil(duration / min(output_dt, duration) - 1e-9) + 1
    if sample_time is not None:       # the grid merges the controller samples in
        samples += math.floor(duration / sample_time + 1e-9) + 1
    # Per sample: the signal table, the signals' copies in the result, times and masks.
    estimate = samples * (2 * _NSIG * 8 + 4 * 8)
    limit = history_limit()
    if estimate > limit:
        raise ValueError(
            f"duration = {duration:g} s at output_dt = {output_dt:g} s"
            + (f" (sample_time = {sample_time:g} s)" if sample_time is not None else "")
            + f": the histories would take {_bytes(estimate)} ({samples:.3g} samples of "
            f"{_NSIG} signals), more than the limit of {_bytes(limit)} (half this machine's "
            "memory, capped at 8 GiB); shorten the duration or raise output_dt")


def _bytes(n: float) -> str:
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


def _check_positive(value, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} = {value!r}: must be a positive number") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{what} = {value!r}: must be a positive number")
    return v


def _zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of x' = A x + B u (block exponential)."""
    from scipy.linalg import expm

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * Ts)
    return _f64(E[:n, :n]), _f64(E[:n, n:])


def _bumpless(ctrl: PaperController, sc: Scenario, drive: dict) -> dict[str, np.ndarray]:
    """The controller blocks' initial states for ``start = "bumpless"``
    (:func:`~qarm_ctrl.controller.start.bumpless_states`, docs/assumptions.md §23)."""
    return bumpless_states(ctrl, sc.initial_state(), {s: sig.initial for s, sig in drive.items()})


def _initial_rotor_speeds(params: QuadArmParams, state: np.ndarray) -> np.ndarray:
    """Speeds of lagging rotors at t = 0: those of the hover trim at the initial arm angle
    (the vehicle was hovering before the run; docs/assumptions.md §19), through the
    mixer's limits.  In deviation variables they are the linear loop's zero."""
    _, u, _ = trim_arrays(params, q1=float(state[STATE_NAMES.index("q1")]))
    return np.array(mix_kernel(u[0], u[1], u[2], u[3], params.k_T, params.k_Q, params.d,
                               params.omega_min, params.omega_max)[:4])


def _sample_grid(t_out: np.ndarray, period: float, every: int = 1
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The sample instants ``k * period`` up to ``t_out[-1]`` and whether each is also a
    slow sample (``k % every == 0``)."""
    n_s = int(math.floor(t_out[-1] / period + 1e-9))
    k = np.arange(n_s + 1)
    return k * period, (k % every) == 0


def _run_fast(ctrl: PaperController, sc: Scenario, t_out: np.ndarray, *, rtol: float,
              atol: float, saturate: bool, hmin: float, max_steps: int,
              sample_time: float | None = None, computation_delay: bool = False,
              digital: DigitalConfig | None = None, hook=None, progress=None,
              sensing: SensingSetup | None = None):
    drive = sc.signals()
    active = _active(drive)
    if sc.contact is not None:              # the wall's force rides on fe_*: keep them
        active += [f"fe_{a}" for a in "xyz" if f"fe_{a}" not in active]
    if sensing is None:
        wiring = closed_loop_wiring(ctrl, plant="nonlinear", saturate=saturate).driven(active)
        lay = _layout(wiring, tuple(drive))
    else:                                   # the controller reads <state>_hat
        wiring = estimator_wiring(ctrl, saturate=saturate).driven(active)
        lay = _layout(wiring, tuple(drive), SIGNALS + SENSING_SIGNALS, SENSING_SIGNALS)
        sensing.bind(lay.external)
    prog, svec, src = lay.bind(drive, sc.contact, sc.wind)
    if sensing is not None:
        for name, v in sensing.initial_values().items():
            src[lay.external[name]] = v
    nsig = lay.rec.size
    X = np.zeros(lay.n_states)
    X[:len(lay.plant_states)] = sc.initial_state()
    held = np.zeros(_H0 + lay.n_held)
    pending = np.zeros(_H0 + lay.n_held)
    if lay.rotor_states:
        X[list(lay.rotor_states)] = _initial_rotor_speeds(ctrl.params, X[:len(lay.plant_states)])
    if sc.start == "bumpless":
        for name, x in _bumpless(ctrl, sc, drive).items():
            X[lay.offsets[name]:lay.offsets[name] + x.size] = x
    limits = np.array([DIVERGENCE_ANGLE, DIVERGENCE_POSITION])
    cfg = np.zeros(4, dtype=np.int64)
    sampled = digital is not None and digital.sampled
    # The controller's sample instants and kinds (bits _ATT_SAMPLE, _POS_SAMPLE), and the
    # ZOH rows of each task at its own period.
    if sensing is not None:             # every base tick; the controller's on theirs
        samples, _ = _sample_grid(t_out, 1.0 / sensing.base_rate)
        k = np.arange(samples.size)
        kinds_s = np.full(samples.size, _IMU_SAMPLE, dtype=np.int64)
        if sampled:
            rate_a, rate_p = digital.rate("attitude"), digital.rate("position")
            n_a = int(round(sensing.base_rate / rate_a))
            n_p = int(round(sensing.base_rate / rate_p))
            kinds_s[k % n_a != 0] = _IMU_DENSE      # between the controller's ticks
            kinds_s |= np.where(k % n_a == 0, _ATT_SAMPLE, 0)
            kinds_s |= np.where(k % n_p == 0, _POS_SAMPLE, 0)
            cfg[_CFG_DELAY_ATT] = cfg[_CFG_DELAY_POS] = int(digital.computation_delay)
            (zpi, zpv), (zai, zav) = lay.zoh(1.0 / rate_p, "position"), lay.zoh(
                1.0 / rate_a, "attitude")
        else:
            (zpi, zpv), (zai, zav) = lay.zoh(None), lay.zoh(None)
    elif sample_time is not None:
        samples, _ = _sample_grid(t_out, sample_time)
        kinds_s = np.full(samples.size, _ATT_SAMPLE | _POS_SAMPLE, dtype=np.int64)
        cfg[_CFG_JOINT] = 1
        cfg[_CFG_DELAY_ATT] = int(computation_delay)
        (zpi, zpv), (zai, zav) = lay.zoh(sample_time, "position"), lay.zoh(sample_time,
                                                                            "attitude")
    elif sampled:
        rate_a, rate_p = digital.rate("attitude"), digital.rate("position")
        every = int(round(rate_a / rate_p))
        samples, slow = _sample_grid(t_out, 1.0 / rate_a, every)
        kinds_s = np.where(slow, _ATT_SAMPLE | _POS_SAMPLE, _ATT_SAMPLE).astype(np.int64)
        cfg[_CFG_DELAY_ATT] = cfg[_CFG_DELAY_POS] = int(digital.computation_delay)
        (zpi, zpv), (zai, zav) = lay.zoh(1.0 / rate_p, "position"), lay.zoh(1.0 / rate_a,
                                                                             "attitude")
    else:
        samples, kinds_s = np.zeros(0), np.zeros(0, dtype=np.int64)
        (zpi, zpv), (zai, zav) = lay.zoh(None), lay.zoh(None)
    if hook is not None:
        ext = _EXT_POSITION if hook.mode == "position" else _EXT_CASCADE
        cfg[_CFG_EXTERNAL] = ext
        hook_times, _ = _sample_grid(t_out, 1.0 / hook.rate)
        if ext == _EXT_CASCADE:       # the compiled controller is off
            if sensing is not None:   # the base ticks stay; nothing the plant sees changes
                kinds_s = np.full(samples.size, _IMU_DENSE, dtype=np.int64)  # there
            else:
                samples, kinds_s = np.zeros(0), np.zeros(0, dtype=np.int64)
            held[0:3] = pending[0:3] = 1.0
        else:
            kinds_s = kinds_s & (_ATT_SAMPLE | _SENSE)
            held[0:2] = pending[0:2] = 1.0
    else:
        hook_times = np.zeros(0)
    # Merge the output times with the sample instants.
    if samples.size or hook_times.size:
        r_out, r_s, r_h = (np.round(a, 12) for a in (t_out, samples, hook_times))
        grid = np.unique(np.concatenate([r_out, r_s, r_h]))
        is_output = np.isin(grid, r_out)
        kinds = np.zeros(grid.size, dtype=np.int64)
        kinds[np.searchsorted(grid, r_s)] = kinds_s
        if sensing is not None:              # not recorded: the ticks between outputs
            kinds[~is_output] |= _NOT_OUT
        grid_hooks = np.searchsorted(grid, r_h)
        t_grid = grid                    # (the rounded times, as sample_time= always used)
    else:
        t_grid, is_output = t_out, np.ones(t_out.size, dtype=bool)
        kinds = np.zeros(t_out.size, dtype=np.int64)
        grid_hooks = np.zeros(0, dtype=np.int64)
    # A payload grabbed mid-run (scenarios.Payload): a grid point at t_pick, where the
    # run is split, the plant's velocities jump (model.coupled.pickup_jump) and its
    # parameters switch (model.coupled.with_payload).  Not an output time unless it is one.
    pick = None
    pl = sc.payload
    if pl is not None and pl.mass > 0.0 and pl.time < t_grid[-1]:
        pick = int(np.searchsorted(t_grid, pl.time))
        if abs(t_grid[pick] - pl.time) > 1e-12 * max(1.0, pl.time):
            t_grid = np.insert(t_grid, pick, pl.time)
            is_output = np.insert(is_output, pick, False)
            kinds = np.insert(kinds, pick, 0)
            grid_hooks = grid_hooks + (grid_hooks >= pick)
    t_out = t_grid
    m = t_out.size
    X_end = np.empty_like(X)
    sn = (sensing.si, sensing.sf, *sensing.arrays) if sensing is not None else _NO_SENSING
    # Integrate in segments: between the hook's samples (the hook is called at each
    # segment's start; a hook sample at the run's end is a segment of one point), else in
    # chunks so a progress callback can report between them.  With estimators a hook
    # sample's base tick (sensors, estimators) is the end of the segment before it, so
    # the hook reads the tick's estimates, as the compiled controller does; the
    # controller's own sample there is the next segment's start, after the hook.
    hook_at = set(grid_hooks.tolist())
    if hook is not None:
        starts = sorted(hook_at | {m - 1})
        segments = list(zip(starts[:-1], starts[1:], strict=True))
        if m - 1 in hook_at:
            segments.append((m - 1, m - 1))
    else:
        n_chunks = 50 if progress is not None else 1
        bounds = np.linspace(0, m - 1, n_chunks + 1).round().astype(int)
        segments = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)
                    if b > a]
    accepted = rejected = 0
    status = 0
    step = np.array([1e-3, 1e-4, 0.0])     # the step controller's state (h, err_old, rejected)
    counts = np.zeros(3, dtype=np.int64)
    peak_val = np.full(lay.peaks.shape[0], -np.inf)
    hooked = (_HookDriver(hook, lay, drive, held, pending, hook_times,
                          estimates=sensing is not None) if hook is not None else None)
    shown = 0.0
    pp = lay.pp
    if pick is not None and pick > 0:
        segments = [piece for a, b in segments for piece in (
            ((a, pick), (pick, b)) if a < pick < b else ((a, b),))]
    # Each chunk's rows are kept only at the output times (a grid with every base tick
    # of a run with estimators is 20 times longer than the output grid: the chunk's rows
    # elsewhere are never written, nor touched); a row two chunks share is the later's.
    parts, rows = [], []
    for i_seg, (a, b) in enumerate(segments):
        if pick is not None and a == pick:
            n_plant = len(lay.plant_states)
            X[:n_plant] = pickup_jump(X[:n_plant], ctrl.params, mass=pl.mass,
                                      payload_velocity=pl.velocity, joint="prescribed")
            pp = with_payload(lay.pp, pl.mass)
        if hooked is not None and a in hook_at:
            if a == 0 and kinds[0] & _SENSE:    # the first base tick, before the first call
                sensor_tick_kernel(0, X, np.zeros(X.size), src, *sn)
            hooked.sample(t_out[a], X, src)
        flags = kinds[a:b + 1].copy()
        if a > 0 and a not in hook_at:
            flags[0] = 0                 # a chunk's first point was sampled by the last chunk
        elif a in hook_at:
            flags[0] &= ~_SENSE          # its base tick came before the hook (above, or at
        if b != a and b in hook_at:      # the last segment's end)
            flags[-1] &= _SENSE | _NOT_OUT   # the controller: the next segment, after the hook
        chunk = np.empty((b - a + 1, nsig))
        k, acc, rej, status, t_stop, _ = _integrate(
            X, t_out[a:b + 1], pp, prog, lay.ci, lay.cv, lay.kv, svec, lay.rec,
            lay.angles, lay.positions, limits, rtol, atol, step, hmin, max_steps, chunk, X_end,
            counts, flags, zpi, zpv, zai, zav, held, pending, cfg, src, lay.peaks,
            peak_val, *sn)
        sel = is_output[a:a + k].copy()
        if status:
            sel[-1] = True               # the last sample is where the run stopped
        elif i_seg + 1 < len(segments) and segments[i_seg + 1][0] == a + k - 1:
            sel[-1] = False              # the next chunk starts there and writes it
        parts.append(chunk[:k][sel])
        rows.append(np.arange(a, a + k)[sel])
        accepted += acc
        rejected += rej
        X = X_end.copy()
        if progress is not None and (hook is None or t_out[a + k - 1] >= shown
                                     + 0.01 * t_out[-1] or status or a + k == m):
            shown = t_out[a + k - 1]
            progress(t_out[a + k - 1], t_out[-1])
        if status:
            break
    t = t_out[np.concatenate(rows)]
    if status:
        t[-1] = t_stop  # the last sample is where the run stopped
    q = X[lay.quad_first:lay.quad_first + len(_QUADRATURES)]
    exact = {"integrals": {name: float(v) for (name, _, _), v in zip(_QUADRATURES, q,
                                                                    strict=True)},
             "peaks": {name: float(v) for (name, _, _), v in zip(_PEAKS, peak_val,
                                                                strict=True)}}
    meta = {"accepted_steps": accepted, "rejected_steps": rejected,
            "forced_steps": int(counts[0]), "hmin": hmin,
            "nonfinite_derivative": bool(counts[2]), "exact_metrics": exact}
    if hooked is not None:
        meta["controller_hook"] = hooked.summary()
    if sensing is not None:
        meta["sensing"] = sensing.summary()
        meta["recorded"] = SIGNALS + SENSING_SIGNALS
    return np.concatenate(parts), t, status, meta


#: The reference the hook reads, in this order.
HOOK_REFERENCE = ("x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "psi_ref")
#: What a hook returns in each mode: the signals it replaces.
HOOK_OUTPUTS = {"position": ("T_cmd", "phi_d", "theta_d", "psi_d"),
                "cascade": ("T_cmd", "tau_x_cmd", "tau_y_cmd", "tau_z_cmd")}


def _check_hook(hook, digital: DigitalConfig | None) -> None:
    """A ValueError naming ``controller_hook`` for a hook that breaks the contract of
    :func:`simulate`."""
    if not callable(hook):
        raise ValueError(f"controller_hook = {hook!r}: must be callable as hook(t, x, ref)")
    for attr in ("rate", "mode"):
        if not hasattr(hook, attr):
            raise ValueError(f"controller_hook.{attr}: missing (the hook needs .rate [Hz] "
                             "and .mode in ('position', 'cascade'))")
    rate = hook.rate
    if isinstance(rate, bool) or not isinstance(rate, int | float | np.floating | np.integer) \
            or not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"controller_hook.rate = {rate!r}: must be a positive finite rate "
                         "[Hz]")
    if hook.mode not in HOOK_OUTPUTS:
        raise ValueError(f"controller_hook.mode = {hook.mode!r}: must be one of "
                         f"{', '.join(map(repr, HOOK_OUTPUTS))}")
    if hook.mode == "position" and digital is not None and digital.sampled:
        ratio = digital.attitude_rate / float(rate)
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ValueError(f"controller_hook.rate = {rate!r}: must divide "
                             f"digital.attitude_rate = {digital.attitude_rate:g} Hz (the hook's "
                             f"samples are attitude ticks; got {ratio:.6g} ticks)")


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _signal_table(packed, times, n):  # pragma: no cover - compiled
    """``out[k, e] = signal_value(packed, e, times[k])``: the packed signals at times."""
    out = np.empty((times.size, n))
    for k in range(times.size):
        for e in range(n):
            out[k, e] = signal_value(packed, e, times[k])
    return out


class _HookDriver:
    """Calls a Python sampled controller at its samples and writes its outputs into the
    compiled engine's held values (see :func:`simulate`, ``controller_hook``).  The
    reference at every sample is evaluated once, up front, by the compiled signals."""

    def __init__(self, hook, lay: _Layout, drive: dict, held: np.ndarray,
                 pending: np.ndarray, times: np.ndarray, estimates: bool = False):
        self.hook, self.held, self.pending = hook, held, pending
        self.mode = hook.mode
        self.rate = float(hook.rate)
        self.delay = bool(getattr(hook, "computation_delay", False))
        names = list(lay.held_names)
        targets = HOOK_OUTPUTS[self.mode]
        missing = [s for s in targets if s not in names]
        if missing:
            raise ValueError(f"controller_hook.mode = {self.mode!r}: the compiled controller "
                             f"has no held output {missing[0]!r} to replace")
        self.index = np.array([_H0 + names.index(s) for s in targets])
        # What the hook replaces and does not give: not computed, recorded as NaN.
        off = (range(lay.n_pos_held) if self.mode == "position"
               else range(lay.n_held))
        for k in off:
            if names[k] not in targets:
                held[_H0 + k] = pending[_H0 + k] = np.nan
        self.reference = _signal_table(
            pack_signals([drive.get(s) or Signal.line(0.0) for s in HOOK_REFERENCE]),
            _f64(times), len(HOOK_REFERENCE))
        self.n_plant = len(lay.plant_states)
        # With estimators: the estimated states' places in x and their <state>_hat slots.
        self.estimates = estimates
        hats = ESTIMATED if estimates else ()
        self.hat_index = np.array([lay.plant_states.index(s) for s in hats], dtype=np.int64)
        self.hat_slots = np.array([lay.external[f"{s}_hat"] for s in hats], dtype=np.int64)
        self.calls = 0
        self.wall = 0.0
        self.last = None
        if hasattr(hook, "reset"):
            hook.reset()

    def sample(self, t: float, X: np.ndarray, src: np.ndarray) -> None:
        """The hook's sample at t (the next of its samples), X the engine's state, src
        its signal vector (with estimators: the estimates of the tick at t)."""
        x = X[:self.n_plant].copy()
        x[self.hat_index] = src[self.hat_slots]
        ref = self.reference[self.calls].copy()
        start = time.perf_counter()
        out = self.hook(float(t), x, ref)
        self.wall += time.perf_counter() - start
        self.calls += 1
        try:
            u = np.asarray(out, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            u = np.full(0, np.nan)
        if u.shape != (4,) or not all(map(math.isfinite, u)):
            raise ValueError(f"controller_hook returned {out!r} at t = {t:.6g} s: must be 4 "
                             f"finite values {HOOK_OUTPUTS[self.mode]}")
        apply = self.last if (self.delay and self.last is not None) else u
        self.last = u.copy()
        self.held[self.index] = apply
        self.pending[self.index] = apply

    def summary(self) -> dict:
        return {"mode": self.mode, "rate": self.rate, "calls": self.calls,
                "wall_time_s": self.wall, "computation_delay": self.delay,
                "reads": "estimates" if self.estimates else "true state"}


def _python_control_system(ctrl: PaperController, *, saturate: bool,
                           driven: Iterable[str] | None = None
                           ) -> tuple[control.InterconnectedSystem, Wiring]:
    """The closed loop as python-control systems, interconnected by name: the wiring of
    :func:`~qarm_ctrl.controller.wiring.closed_loop_wiring` with the nonlinear plant,
    command law and mixer, reduced to the ``driven`` inputs (:meth:`Wiring.driven`; all
    by default).  Its outputs are the recorded signals the blocks produce."""
    wiring = closed_loop_wiring(ctrl, plant="nonlinear", saturate=saturate)
    if driven is not None:
        wiring = wiring.driven(driven)
    return wiring.interconnect([s for s in SIGNALS if wiring.produces(s)]), wiring


def _run_python_control(ctrl: PaperController, sc: Scenario, t_out: np.ndarray, *,
                        rtol: float, atol: float, method: str, saturate: bool,
                        progress=None):
    drive = sc.signals()
    sys, wiring = _python_control_system(ctrl, saturate=saturate, driven=_active(drive))

    def driven(name, t):
        return drive[name](t) if np.ndim(t) else float(drive[name](t)[0])

    # Every loop input the scenario does not drive (noise, other disturbances) is zero.
    U = np.vstack([driven(s, t_out) if s in drive else np.zeros(t_out.size)
                   for s in sys.input_labels])
    plant = wiring.block("plant")
    first = wiring.state_offsets()[plant.name]
    X0 = np.zeros(sys.nstates)
    X0[first:first + plant.nstates] = sc.initial_state()
    offsets = wiring.state_offsets()
    if sc.start == "bumpless":
        for name, x in _bumpless(ctrl, sc, drive).items():
            X0[offsets[name]:offsets[name] + x.size] = x
    for b in wiring.blocks:
        if b.kind == "rotors":
            X0[offsets[b.name]:offsets[b.name] + b.nstates] = _initial_rotor_speeds(
                ctrl.params, X0[first:first + plant.nstates])
    i_states = [first + k for k in range(plant.nstates)]
    i_angles = [first + plant.states.index(s) for s in _DIVERGENCE_ANGLES]
    i_pos = [(first + plant.states.index(s), r) for s, r in _DIVERGENCE_POSITIONS]

    t_end, shown = float(t_out[-1]), [0.0]

    def diverged_event(t, x, *args):
        # solve_ivp evaluates the event after every step: the progress hook rides on it
        if progress is not None and t >= shown[0] + 0.01 * t_end:
            shown[0] = t
            progress(min(t, t_end), t_end)
        if not np.all(np.isfinite(x[i_states])):
            return -1.0
        err = max(abs(x[i] - driven(r, t)) for i, r in i_pos)
        return min(DIVERGENCE_ANGLE - max(abs(x[i]) for i in i_angles),
                   DIVERGENCE_POSITION - err)

    diverged_event.terminal = True
    resp = control.input_output_response(
        sys, t_out, U, X0, t_eval=t_out, solve_ivp_method=method,
        solve_ivp_kwargs={"rtol": rtol, "atol": atol, "events": diverged_event})
    t = np.asarray(resp.time)
    y = {name: np.asarray(resp.outputs[k]) for k, name in enumerate(sys.output_labels)}
    m = t.size
    sig = np.full((m, _NSIG), np.nan)
    for name in SIGNALS:
        if name in y:
            sig[:, _S[name]] = y[name]
        elif wiring.carrier(name) in drive:
            sig[:, _S[name]] = driven(wiring.carrier(name), t)
        elif name != _SATURATED:
            raise ValueError(f"python-control engine, wiring {wiring.name!r}: the recorded "
                             f"signal {name!r} is produced by no block and is not a scenario "
                             "signal")
    # Saturation flag from the same kernel the mixer used.
    p = ctrl.params
    commands = [y[c] for c in COMMAND_NAMES]
    for i in range(m):
        flag = mix_kernel(*(c[i] for c in commands), p.k_T, p.k_Q, p.d, p.omega_min,
                          p.omega_max)[8]
        sig[i, _S[_SATURATED]] = 1.0 if (flag and saturate) else 0.0
    final = [_S[s] for s in plant.states]
    status = 0 if m == t_out.size and np.all(np.isfinite(sig[-1, final])) else 1
    return sig, t, status, {"solver": method, "nfev": getattr(resp, "nfev", None)}


class _SampledBlock:
    """A controller block of the python-control engine's sampled controller: a linear
    block stepped by ``control.sample_system`` (ZOH) at its group's period, or a static
    nonlinear one (the command law) evaluated by its python-control system."""

    def __init__(self, block, period: float):
        self.block = block
        self.linear = isinstance(block.system, control.StateSpace)
        if self.linear:
            d = control.sample_system(block.system, period, method="zoh") if block.nstates \
                else block.system
            self.A, self.B, self.C, self.D = (np.asarray(m, dtype=float)
                                              for m in (d.A, d.B, d.C, d.D))
        self.x = np.zeros(block.nstates)

    def output(self, t: float, values: dict) -> None:
        """Its outputs into ``values`` from its inputs there, and its state update."""
        u = np.array([values[s] for s in self.block.inputs], dtype=float)
        if self.linear:
            y = self.C @ self.x + self.D @ u if self.block.nstates else self.D @ u
            if self.block.nstates:
                self.x = self.A @ self.x + self.B @ u
        else:
            y = np.asarray(self.block.system.output(t, np.zeros(0), u), dtype=float)
        values.update(zip(self.block.outputs, np.ravel(y), strict=True))


def _run_python_control_sampled(ctrl: PaperController, sc: Scenario, t_out: np.ndarray, *,
                                digital: DigitalConfig, rtol: float, atol: float, method: str,
                                saturate: bool, progress=None,
                                sensing: SensingSetup | None = None,
                                sensor_errors: bool = True):
    """The multi-rate digital controller on the python-control engine.

    python-control cannot interconnect a discrete-time controller with a continuous-time
    plant (:func:`control.interconnect` needs one timebase), so this runs the loop by
    hand: the wiring's controller blocks (the controller part of its schedule) are
    stepped in Python at their groups' ticks -- each linear block by
    :func:`control.sample_system` (ZOH) of its continuous system, the command law by its
    python-control system -- with the groups, holds and computation delays of the fast
    engine; the other blocks (mixer, rotors, plant) are the wiring's interconnection,
    integrated from one attitude tick to the next by :func:`control.input_output_response`
    with the held commands (the scenario's signals interpolated linearly inside a tick,
    as that engine does between its output samples: exact for straight-line signals).
    One ``input_output_response`` call per tick: slow (5-10 ms per tick on this machine
    under load), a reference, not a workhorse.

    With estimators (``sensing``) the ticks are the base (IMU) ticks: at each, the
    sensors are sampled and the estimators stepped in Python
    (:class:`~qarm_ctrl.simulation.sensing_loop.PythonSensing`, from the plant side's
    state and, for the accelerometer, the plant's derivative at the tick from the left:
    :func:`~qarm_ctrl.model.coupled.prescribed_state_derivative` of the wrench at the end
    of the last interval), and the controller blocks read the estimates; each group runs
    at its ticks.
    """
    from qarm_ctrl.controller.blocks import connect
    from qarm_ctrl.model.coupled import prescribed_state_derivative
    from qarm_ctrl.simulation.sensing_loop import PythonSensing

    drive = sc.signals()
    if sensing is None:
        wiring = closed_loop_wiring(ctrl, plant="nonlinear", saturate=saturate).driven(
            _active(drive))
    else:
        wiring = estimator_wiring(ctrl, saturate=saturate).driven(_active(drive))
    order, n_controller = wiring.schedule()
    ctrl_blocks, rest = order[:n_controller], order[n_controller:]
    period_a = 1.0 / digital.rate("attitude")
    every = int(round(digital.rate("attitude") / digital.rate("position")))
    if sensing is None:             # ticks: the attitude group's
        period, n_att, n_pos = period_a, 1, every
    else:                           # ticks: the base (IMU) ticks
        period = 1.0 / sensing.base_rate
        n_att = int(round(sensing.base_rate / digital.rate("attitude")))
        n_pos = n_att * every
    seen_command, groups = False, {}
    for b in ctrl_blocks:
        seen_command = seen_command or b.kind == "command"
        groups[b.name] = "attitude" if seen_command else "position"
    blocks = [_SampledBlock(b, period_a * (every if groups[b.name] == "position" else 1))
              for b in ctrl_blocks]
    pos_blocks = [sb for sb in blocks if groups[sb.block.name] == "position"]
    att_blocks = [sb for sb in blocks if groups[sb.block.name] == "attitude"]
    ctrl_out = [u for b in ctrl_blocks for u in b.outputs]
    held_in = [u for u in ctrl_out if any(u in b.inputs for b in rest)]
    ext_in = [u for u in wiring.inputs if any(u in b.inputs for b in rest)]
    rest_out = [u for b in rest for u in b.outputs]
    sys = connect([b.system for b in rest], inputs=held_in + ext_in, outputs=rest_out,
                  name="plant_side")
    offsets, first = {}, 0
    for b in rest:
        offsets[b.name] = first
        first += b.nstates
    plant = wiring.block("plant")
    X = np.zeros(sys.nstates)
    x0 = sc.initial_state()
    X[offsets[plant.name]:offsets[plant.name] + plant.nstates] = x0
    for b in rest:
        if b.kind == "rotors":
            X[offsets[b.name]:offsets[b.name] + b.nstates] = _initial_rotor_speeds(ctrl.params,
                                                                                   x0)
    if sc.start == "bumpless":
        start = _bumpless(ctrl, sc, drive)
        for sb in blocks:
            if sb.block.name in start:
                sb.x = np.array(start[sb.block.name], dtype=float)

    def scenario_at(t):
        return {name: float(sig(t)[0]) for name, sig in drive.items()}

    values = {u: 0.0 for u in wiring.inputs}
    pos_names = [u for sb in pos_blocks for u in sb.block.outputs]
    att_names = [u for sb in att_blocks for u in sb.block.outputs]
    held = dict.fromkeys(pos_names + att_names, 0.0)
    pending: dict[str, dict] = {}
    delay = digital.computation_delay

    def latch(group, names, new):
        if delay and group in pending:
            held.update(pending[group])
        else:
            held.update({u: new[u] for u in names})
        pending[group] = {u: new[u] for u in names}

    py_sensing = (PythonSensing(sensing, x0, sensor_errors) if sensing is not None
                  else None)
    p = ctrl.params
    i_plant = [rest_out.index(u) for u in plant.states]
    vdot_left = np.zeros(3)

    def tick(k, t, state_values):
        values.update(scenario_at(t))
        values.update(state_values)
        if py_sensing is not None:
            x_true = np.array([state_values[u] for u in plant.states])
            values.update(py_sensing.tick(k, x_true, vdot_left if k > 0 else np.zeros(3)))
        if k % n_pos == 0:
            for sb in pos_blocks:
                sb.output(t, values)
            latch("position", pos_names, values)
        if k % n_att == 0:
            values.update({u: held[u] for u in pos_names})    # the position outputs in force
            for sb in att_blocks:
                sb.output(t, values)
            latch("attitude", att_names, values)

    def left_derivative(t, out_rest):
        """dv/dt of the plant at t from the outputs there (the held commands)."""
        row = {**scenario_at(t), **dict(zip(rest_out, out_rest, strict=True))}
        u = np.array([row.get(s, 0.0) for s in plant.inputs])
        xdot, _ = prescribed_state_derivative(np.asarray(out_rest)[i_plant], u, p)
        return xdot[6:9]

    t_end = float(t_out[-1])
    n_ticks = int(math.floor(t_end / period + 1e-9))
    ticks = np.arange(n_ticks + 1) * period
    i_out = 0
    m = t_out.size
    names = SIGNALS + (SENSING_SIGNALS if sensing is not None else ())
    column = {name: k for k, name in enumerate(names)}
    sig = np.full((m, len(names)), np.nan)
    carriers = {name: wiring.carrier(name) for name in names}
    limits_pos = [(plant.outputs.index(s), r) for s, r in _DIVERGENCE_POSITIONS]
    limits_ang = [plant.outputs.index(s) for s in _DIVERGENCE_ANGLES]
    nfev = 0
    status = 0

    def record(j, t, out_rest):
        row = {**scenario_at(t), **dict(zip(rest_out, out_rest, strict=True)), **held}
        if py_sensing is not None:
            row.update(py_sensing.values)
        for name in names:
            c = carriers[name]
            if c in row:
                sig[j, column[name]] = row[c]
        flag = mix_kernel(*(row[c] for c in COMMAND_NAMES), p.k_T, p.k_Q, p.d, p.omega_min,
                          p.omega_max)[8]
        sig[j, _S[_SATURATED]] = 1.0 if (flag and saturate) else 0.0

    def plant_values(out_rest):
        """What the controller reads from the plant side: the plant's states."""
        return {u: v for u, v in zip(rest_out, out_rest, strict=True) if u in plant.states}

    U0 = np.zeros(sys.ninputs)
    out_now = np.asarray(sys.output(0.0, X, U0))
    for k, t in enumerate(ticks):
        tick(k, t, plant_values(out_now))
        t_next = min(ticks[k + 1], t_end) if k + 1 < ticks.size else t_end
        last = k + 1 >= ticks.size
        if t_next <= t + 1e-12 * max(1.0, t_end):      # the run ends on this tick
            out_now = np.asarray(sys.output(t, X, _inputs_at(held, held_in, ext_in,
                                                               scenario_at(t))))
            while i_out < m and t_out[i_out] <= t + 1e-12:
                record(i_out, t_out[i_out], out_now)
                i_out += 1
            break
        inside = t_out[(t_out >= t - 1e-12) & (t_out < t_next - 1e-12)] if not last else \
            t_out[t_out >= t - 1e-12]
        T_eval = np.unique(np.concatenate([[t], inside, [t_next]]))
        U = np.column_stack([_inputs_at(held, held_in, ext_in, scenario_at(tt))
                             for tt in (t, t_next)])
        resp = control.input_output_response(
            sys, np.array([t, t_next]), U, X, t_eval=T_eval, solve_ivp_method=method,
            solve_ivp_kwargs={"rtol": rtol, "atol": atol})
        nfev += int(getattr(resp, "nfev", 0) or 0)
        Y = np.asarray(resp.outputs)
        X = np.asarray(resp.states)[:, -1]
        for col, tt in enumerate(T_eval):
            if i_out < m and abs(t_out[i_out] - tt) <= 1e-12 and (tt < t_next - 1e-12
                                                                   or last):
                record(i_out, tt, Y[:, col])
                i_out += 1
        out_now = Y[:, -1]
        if py_sensing is not None:
            vdot_left = left_derivative(t_next, out_now)
        po = {u: v for u, v in zip(rest_out, out_now, strict=True) if u in plant.outputs}
        bad = not np.all(np.isfinite(X)) or any(
            abs(po[plant.outputs[i]]) > DIVERGENCE_ANGLE for i in limits_ang) or any(
            abs(po[plant.outputs[i]] - scenario_at(t_next)[r]) > DIVERGENCE_POSITION
            for i, r in limits_pos)
        if bad:
            status = 1
            sig = sig[:max(i_out, 1)]
            return sig, t_out[:max(i_out, 1)].copy(), status, {"solver": method,
                                                               "nfev": nfev, "recorded": names}
        if progress is not None:
            progress(t_next, t_end)
    meta = {"solver": method, "nfev": nfev, "ticks": int(ticks.size), "recorded": names}
    if sensing is not None:
        meta["sensing"] = sensing.summary()
    return sig[:i_out], t_out[:i_out].copy(), status, meta


def _sensing_config(design, sensors, estimators):
    """The sensors and estimators of a run with estimators: the arguments, else the
    design's (``design.sensors``, ``design.estimators``), else the defaults; a table
    (dict) is read as a design file's ``[sensors]`` / ``[estimators]``."""
    from qarm_ctrl.sensing.config import EstimatorConfig
    from qarm_ctrl.sensing.sensors import SensorSuite

    if sensors is None:
        sensors = getattr(design, "sensors", None) or SensorSuite()
    elif isinstance(sensors, dict):
        sensors = SensorSuite.from_dict(sensors)
    if estimators is None:
        estimators = getattr(design, "estimators", None) or EstimatorConfig()
    elif isinstance(estimators, dict):
        estimators = EstimatorConfig.from_dict(estimators)
    if not isinstance(sensors, SensorSuite):
        raise ValueError(f"sensors = {sensors!r}: must be a SensorSuite or a [sensors] table")
    if not isinstance(estimators, EstimatorConfig):
        raise ValueError(f"estimators = {estimators!r}: must be an EstimatorConfig or an "
                         "[estimators] table")
    return sensors, estimators


def _sensing_setup(sensors, estimators, digital, params, sc, errors: bool) -> SensingSetup:
    setup = SensingSetup.build(sensors, estimators, digital, g=params.g, duration=sc.duration,
                               initial_state=sc.initial_state())
    if not errors:
        for arr in setup.arrays[9:13]:
            arr[...] = 0.0
    return setup


def _inputs_at(held: dict, held_in: list, ext_in: list, scen: dict) -> np.ndarray:
    """The plant side's inputs: the held commands, then the scenario's signals."""
    return np.array([held[u] for u in held_in] + [scen.get(u, 0.0) for u in ext_in])


def simulate(
    scenario: str | Scenario,
    *,
    design=None,
    controller: str | None = None,
    params: QuadArmParams | None = None,
    gains: ControllerGains | str | None = None,
    config: ControllerConfig | None = None,
    duration: float | None = None,
    engine: Literal["fast", "python-control"] = "fast",
    output_dt: float = 0.02,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    method: str = "RK45",
    saturate: bool = True,
    hmin: float = 1e-5,
    max_steps: int = 2_000_000,
    sample_time: float | None = None,
    computation_delay: bool = False,
    digital: DigitalConfig | None = None,
    controller_hook=None,
    sensors=None,
    estimators=None,
    sensor_errors: bool = True,
    overrides: dict | None = None,
    progress=None,
) -> SimulationResult:
    """Simulate the closed loop of a scenario on the full nonlinear model.

    Parameters
    ----------
    scenario : str or Scenario
        A shipped scenario name (``"hover-arm"``, ``"force-track"``,
        ``"position-step"``, ``"torque-step"``), a scenario TOML path, or a
        :class:`Scenario`.
    design : Design, optional
        The design to fly (its params, gains, config and controller), instead of
        ``params``, ``gains`` and ``config``; recorded in ``meta["design"]``.
    controller : {"baseline", "dob", "feedforward", "dob+feedforward"}, optional
        The design's, else ``"dob"``.
    params : QuadArmParams, optional
    gains : ControllerGains or preset name, optional
        The scenario's preset (``"paper-hover"`` or ``"paper-force"``) by default.
    config : ControllerConfig, optional
        Controller structure; ``design_q1`` defaults to the scenario's arm angle.
    duration : float, optional
        Overrides the scenario's duration [s].
    engine : {"fast", "python-control"}
    output_dt : float
        Sampling interval of the recorded histories [s].
    rtol, atol : float
        Integration tolerances (both engines).
    method : str
        ``solve_ivp`` method for ``engine="python-control"``.
    saturate : bool
        Rotor-speed saturation in the mixer.
    hmin : float
        Smallest step of the fast engine [s]; a step this small is accepted even
        if it fails the error test (reported as ``meta["forced_steps"]``, and in
        the message).  Where the loop chatters in rotor saturation this keeps the
        run going at reduced accuracy instead of shrinking the step without end.
    max_steps : int
        Step budget of the fast engine (accepted plus rejected); a run that
        spends it stops there, histories kept, and says so.
    sample_time : float, optional
        Run the controller sampled at this period [s] (fast engine only): at each
        sample its outputs are computed from the measured state and held (zero-order
        hold) and its states advance by the exact ZOH discretisation of the same
        ``A, B`` matrices.  Continuous time (the paper's Simulink setting) by default.
    computation_delay : bool
        With ``sample_time``: apply each sample's output one sample later.
    digital : DigitalConfig or dict, optional
        The multi-rate digital controller (the design's ``design.digital`` by default,
        if it has one): the position group
        (:func:`~qarm_ctrl.controller.digital.rate_group`: the position PID) at
        ``position_rate``, the attitude group (the command law, the attitude PID, the
        observer, the feed-forward) at ``attitude_rate``, each with a zero-order hold of
        its outputs and its states advanced by the exact ZOH of the same continuous
        ``A, B`` at its own period; with ``computation_delay`` each group applies the
        output of its tick k at its tick k + 1.  The position group's outputs in force
        are what the attitude group reads.  A continuous-time controller if
        ``digital.attitude_rate == 0``.  Not with ``sample_time``.  On
        ``engine="python-control"`` the same groups run stepped in Python (each block
        by :func:`control.sample_system`) around the python-control plant side,
        integrated tick by tick (:func:`_run_python_control_sampled`; slow: a
        reference).
    controller_hook : callable, optional
        A Python sampled controller (fast engine only): ``hook.rate`` [Hz],
        ``hook.mode`` (``"position"`` or ``"cascade"``), optional
        ``hook.computation_delay`` and ``hook.reset()``.  At each ``t_k = k / rate``
        the engine calls ``hook(t_k, x, ref)`` with ``x`` the state the compiled
        controller reads, in the order of :data:`~qarm_ctrl.model.coupled.STATE_NAMES`
        (a new array at each call), and ``ref`` the reference :data:`HOOK_REFERENCE` at
        t_k; the four values it returns are held until the next sample.  ``x`` is the
        plant's true state, except with ``digital.estimation = "estimators"``: then
        the estimated states (:data:`~qarm_ctrl.sensing.estimators.ESTIMATED`) are
        their estimates ``<state>_hat`` after the base tick at t_k (the sensors
        sampled, both estimators stepped, as the compiled controller reads them there;
        ``hook.rate`` must divide the base rate), and ``q1``, ``dq1``, which no
        estimator estimates and the compiled controller does not read, stay true.
        ``"position"``: ``(T_cmd, phi_d, theta_d, psi_d)`` in place of the position
        PID and the command law (the attitude PID and observer stay compiled, sampled
        by ``digital`` if it is sampled);
        ``"cascade"``: ``(T_cmd, tau_x_cmd, tau_y_cmd, tau_z_cmd)`` to the mixer.
        The signals the hook replaces without giving are recorded as NaN;
        ``meta["controller_hook"]`` counts the calls and the time spent in them, and
        says what ``x`` was (``"reads"``: ``"estimates"`` or ``"true state"``).
    sensors : SensorSuite or dict, optional
        The sensors (a :class:`~qarm_ctrl.sensing.sensors.SensorSuite` or a
        ``[sensors]`` table), used when ``digital.estimation = "estimators"``: the
        design's ``design.sensors`` if it has them, else the default suite.
    estimators : EstimatorConfig or dict, optional
        The estimators' settings (an ``[estimators]`` table), likewise.
    sensor_errors : bool
        ``False``: the sensors without their errors (no noise, no bias; quantisation
        and range stay), the filters still designed for the suite -- the noise-off
        check.  With estimators only.
    overrides : dict, optional
        Dotted-key scenario overrides (``{"arm.q1": 0.0}``).
    progress : callable(t, t_end), optional
        Called as the run advances (the python-control engine: after its solver's
        steps, at most every 1 % of the duration).

    Returns
    -------
    SimulationResult

    Raises
    ------
    ValueError
        On a bad argument (naming it), and before anything is allocated if the
        histories of ``duration / output_dt`` samples would take more than
        :func:`history_limit` (the message gives the estimate and the limit).

    Examples
    --------
    >>> r = simulate("torque-step", controller="dob", duration=2.0)
    >>> r.metrics["max_abs_pitch_deg"] < 1.0
    True
    """
    from qarm_ctrl.design import resolve_design

    params, gains, config = resolve_design(design, params, gains, config)
    controller = controller or (design.controller if design is not None else "dob")
    sc = load_scenario(scenario)
    if overrides:
        sc = sc.with_overrides(overrides)
    if duration is not None:
        sc = sc.replace(duration=_check_positive(duration, "duration"))
    if controller not in VARIANTS:
        raise ValueError(f"unknown controller {controller!r}; available: {', '.join(VARIANTS)}")
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; available: {', '.join(ENGINES)}")
    output_dt = _check_positive(output_dt, "output_dt")
    hmin = _check_positive(hmin, "hmin")
    if sample_time is not None:
        sample_time = _check_positive(sample_time, "sample_time")
        if engine != "fast":
            raise ValueError("sample_time: a sampled controller runs on engine='fast' only")
    elif computation_delay:
        raise ValueError("computation_delay needs a sample_time")
    if digital is None:
        digital = getattr(design, "digital", None)
    elif isinstance(digital, dict):
        digital = DigitalConfig.from_dict(digital)
    if digital is not None and not isinstance(digital, DigitalConfig):
        raise ValueError(f"digital = {digital!r}: must be a DigitalConfig or a [digital] "
                         "table (dict)")
    estimating = digital is not None and digital.uses_estimators
    if estimating:
        sensors, estimators = _sensing_config(design, sensors, estimators)
        why = None
        if engine != "fast" and not digital.sampled:
            why = ("engine='python-control' runs the estimators with a sampled controller "
                   "only (digital.attitude_rate > 0: it steps the loop tick by tick); a "
                   "continuous-time controller with estimators runs on engine='fast'")
        elif sample_time is not None:
            why = "not with sample_time (give the rates as digital.attitude_rate)"
        if why:
            raise ValueError(f"digital.estimation = 'estimators': {why}")
    elif not sensor_errors:
        raise ValueError("sensor_errors = False: needs digital.estimation = 'estimators'")
    if digital is not None and digital.sampled:
        if sample_time is not None:
            raise ValueError("sample_time: give either sample_time (one rate) or a sampled "
                             "digital config (digital.attitude_rate > 0), not both")
    if controller_hook is not None:
        if engine != "fast":
            raise ValueError("controller_hook: a Python sampled controller runs on "
                             "engine='fast' only")
        if sample_time is not None:
            raise ValueError("controller_hook: not with sample_time (give the inner loop's "
                             "rate as digital.attitude_rate)")
        _check_hook(controller_hook, digital)
    if not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"max_steps = {max_steps!r}: must be a positive integer")
    rtol, atol = _check_positive(rtol, "rtol"), _check_positive(atol, "atol")
    params = params or QuadArmParams()
    if sc.payload is not None and engine != "fast":
        raise ValueError("payload: the payload is modelled by engine='fast' only "
                         "(docs/simulation.md, section 2.4)")
    if sc.wind is not None and engine != "fast":
        raise ValueError("wind: the wind is modelled by engine='fast' only "
                         "(docs/simulation.md, section 2.3)")
    if sc.contact is not None:
        if engine != "fast":
            raise ValueError("contact: the wall is modelled by engine='fast' only "
                             "(docs/simulation.md, section 2.2)")
        ee = end_effector_position(sc.initial_state(), params)
        depth = float(sc.contact.penetration(ee))
        if depth >= 0.0:
            raise ValueError(
                f"contact.position = {list(sc.contact.position)}: the end effector starts "
                f"{depth:.4g} m inside the wall (at {np.round(ee, 4).tolist()} m, normal "
                f"{list(np.round(sc.contact.normal, 4))}); the wall must be in front of it")
    if gains is None or isinstance(gains, str):
        gains = gains_preset(gains or sc.gains)
    config = config or ControllerConfig(design_q1=sc.q1)
    periods = [sample_time] if sample_time is not None else []
    if digital is not None and digital.sampled:
        periods.append(1.0 / digital.attitude_rate)
    if controller_hook is not None:
        periods.append(1.0 / float(controller_hook.rate))
    sensing = None
    if estimating:
        sensing = _sensing_setup(sensors, estimators, digital, params, sc, sensor_errors)
        periods.append(1.0 / sensing.base_rate)
        if controller_hook is not None:
            ticks = sensing.base_rate / float(controller_hook.rate)
            if abs(ticks - round(ticks)) > 1e-9 * ticks or round(ticks) < 1:
                raise ValueError(
                    f"controller_hook.rate = {controller_hook.rate!r}: must divide the base "
                    f"(IMU) rate {sensing.base_rate:g} Hz of a run with estimators (the hook "
                    f"reads the estimates of a base tick; got {ticks:.6g} ticks)")
    _check_history_size(sc.duration, output_dt, min(periods) if periods else None)
    ctrl = paper_controller(params, gains, variant=controller, config=config)
    t_out = _time_grid(sc.duration, min(output_dt, sc.duration))
    start = time.perf_counter()
    if engine == "fast":
        sig, t, status, meta = _run_fast(ctrl, sc, t_out, rtol=rtol, atol=atol,
                                         saturate=saturate, hmin=hmin, max_steps=max_steps,
                                         sample_time=sample_time,
                                         computation_delay=computation_delay,
                                         digital=digital, hook=controller_hook,
                                         progress=progress, sensing=sensing)
    elif digital is not None and digital.sampled:
        sig, t, status, meta = _run_python_control_sampled(
            ctrl, sc, t_out, digital=digital, rtol=rtol, atol=atol, method=method,
            saturate=saturate, progress=progress, sensing=sensing,
            sensor_errors=sensor_errors)
    else:
        sig, t, status, meta = _run_python_control(ctrl, sc, t_out, rtol=rtol, atol=atol,
                                                     method=method, saturate=saturate,
                                                     progress=progress)
    meta.update({"wall_time_s": time.perf_counter() - start, "rtol": rtol, "atol": atol,
                 "output_dt": output_dt, "duration": sc.duration, "saturate": saturate,
                 "stopped_early": bool(status), "status": int(status),
                 "sample_time": sample_time, "computation_delay": computation_delay,
                 "digital": digital.to_dict() if digital is not None else None,
                 "gains": gains.to_dict(), "config": repr(config), "start": sc.start,
                 "scenario_definition": sc.to_dict(), "params": params.to_dict()})
    if design is not None:
        meta["design"] = design.to_dict()
    recorded = meta.pop("recorded", SIGNALS)
    signals = {name: sig[:, k].copy() for k, name in enumerate(recorded)}
    diverged_at = float(t[-1]) if status == 1 else None
    if status == 3:
        message = (f"stopped at t = {t[-1]:.2f} s: step budget of {max_steps} steps spent "
                   "(the loop chatters, e.g. in rotor saturation)")
    elif status:
        last = {name: sig[-1, _S[name]] for name in ("phi", "theta", "x", "y", "z")}
        message = (f"diverged at t = {t[-1]:.2f} s: roll {math.degrees(last['phi']):.1f} deg, "
                   f"pitch {math.degrees(last['theta']):.1f} deg, position "
                   f"({last['x']:.2f}, {last['y']:.2f}, {last['z']:.2f}) m")
        if meta.get("nonfinite_derivative"):
            message += " (the right-hand side is not finite there: an input out of range?)"
    else:
        message = "completed"
    if meta.get("forced_steps"):
        message += (f" ({meta['forced_steps']} steps at the minimum step {hmin:g} s: "
                    "reduced accuracy where the loop chatters in saturation)")
    exact = meta.pop("exact_metrics", None)
    meta["metrics_from"] = "integrator" if exact is not None else "samples"
    metrics = compute_metrics(t, signals, omega_max=params.omega_max, diverged_at=diverged_at,
                              exact=exact)
    return SimulationResult(t=t, signals=signals, metrics=metrics, scenario=sc.name,
                            controller=controller, engine=engine, diverged_at=diverged_at,
                            message=message, meta=meta)
