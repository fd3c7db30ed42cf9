r"""Closed-loop nonlinear simulation: a compiled engine and python-control's, one model.

Both engines run the same closed loop:

.. code-block:: text

    scenario --refs--> position PID --ax,ay,az--> attitude command (kernel) --T_d, phi_d, theta_d-->
    inner loop (attitude PID + observer + feed-forward) --tau_cmd--> mixer (kernel, saturation)
    --T, tau--> (+ external torque) --> plant (prescribed joint: ddq1 from the scenario)

built from the same definitions: the plant is
:func:`~qarm_ctrl.model.coupled.prescribed_state_derivative_kernel`, the
position PID and the inner loop are the ``A, B, C, D`` matrices of
:func:`~qarm_ctrl.controller.blocks.paper_controller`'s ``StateSpace`` blocks,
the attitude command is :func:`~qarm_ctrl.controller.blocks.attitude_command_kernel`
and the mixer is :func:`~qarm_ctrl.controller.mixer.mix_kernel`.

``engine="python-control"`` interconnects the python-control systems
(:func:`control.interconnect`) and integrates with
:func:`control.input_output_response` (``solve_ivp``; ``method``, ``rtol``,
``atol``).  It is the reference.

``engine="fast"`` compiles the closed loop's right-hand side (numba) and
integrates it with an adaptive Dormand--Prince 5(4) scheme with PI step-size
control (Hairer, Norsett & Wanner, *Solving ODEs I*, II.4-5, as in their DOPRI5),
also compiled; the uniform output times come from its fourth-order continuous
extension (dense output), and the steps land exactly on the controller samples
of a sampled run.

Every run watches for divergence: a non-finite state, |roll| or |pitch| above
80 degrees, or a position error above 100 m stops the run there; the histories
up to that time are kept and the result says where and when.
"""

from __future__ import annotations

import math
import time
import warnings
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
from qarm_ctrl.controller.mixer import mix_kernel, mixer_iosys
from qarm_ctrl.model.coupled import end_effector_kernel, prescribed_state_derivative_work
from qarm_ctrl.model.plant import plant_iosys
from qarm_ctrl.params import ControllerGains, QuadArmParams, gains_preset
from qarm_ctrl.simulation.result import SIGNALS, SimulationResult, compute_metrics
from qarm_ctrl.simulation.scenarios import Scenario, load_scenario

__all__ = ["simulate", "ENGINES", "DIVERGENCE_ANGLE", "SimulationDiverged"]

ENGINES = ("fast", "python-control")
#: |roll| or |pitch| beyond this [rad] stops a run as diverged (80 degrees).
DIVERGENCE_ANGLE = math.radians(80.0)
DIVERGENCE_POSITION = 100.0
_NSIG = len(SIGNALS)
_S = {name: k for k, name in enumerate(SIGNALS)}


class SimulationDiverged(RuntimeError):
    """Raised by callers that want an exception; :func:`simulate` returns a result."""


# -- the compiled closed loop -----------------------------------------------------------

@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _affine(M, x, N, u, out, offset):  # pragma: no cover - compiled
    """out[offset:offset+rows] = M x + N u (small dense blocks, no BLAS call)."""
    for i in range(M.shape[0]):
        acc = 0.0
        for k in range(M.shape[1]):
            acc += M[i, k] * x[k]
        for k in range(N.shape[1]):
            acc += N[i, k] * u[k]
        out[offset + i] = acc


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sparse_rows(ci, cv, r0, r1, z, out, offset):  # pragma: no cover - compiled
    """out[offset + r - r0] = (row r of the controller matrix) . z for r in [r0, r1)."""
    rows = 3                  # ci = [no, ni, nrows, rowptr (nrows + 1), cols]
    cols = 4 + ci[2]
    for r in range(r0, r1):
        acc = 0.0
        for k in range(ci[rows + r], ci[rows + r + 1]):
            acc += cv[k] * z[ci[cols + k]]
        out[offset + r - r0] = acc


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _controller_outputs(t, X, ci, cv, z, cmd, sc, w):  # pragma: no cover - compiled
    """The controller's outputs at (t, state): fills z (its states and block inputs)
    and w[0:3] (ax_d, ay_d, az_d), w[3:6] (tau_cmd); returns (T_d, phi_d, theta_d).

    ``ci, cv`` hold the controller as one sparse matrix over
    ``z = [x_outer, u_outer (12), x_inner, u_inner (11)]`` with rows
    ``[y_outer (3), y_inner (3), dx_outer, dx_inner]`` (:func:`_controller_matrix`).
    The one place the compiled loop wires the blocks (by the positions checked
    in ``_run_fast``); both the continuous and the sampled controller call it.
    """
    no, ni = ci[0], ci[1]
    o_u = no                  # offsets in z
    o_xi = no + 12
    o_ui = no + 12 + ni
    for k in range(no):
        z[k] = X[14 + k]
    for k in range(ni):
        z[o_xi + k] = X[14 + no + k]
    for k in range(3):
        z[o_u + k] = sc[k] + sc[3 + k] * t     # reference position r0 + v t
        z[o_u + 3 + k] = sc[3 + k]             # reference velocity
        z[o_u + 6 + k] = X[k]
        z[o_u + 9 + k] = X[6 + k]
    _sparse_rows(ci, cv, 0, 3, z, w, 0)
    T_d, phi_d, theta_d = attitude_command_kernel(w[0], w[1], w[2], X[5], cmd[0], cmd[1])
    z[o_ui] = phi_d
    z[o_ui + 1] = theta_d
    z[o_ui + 2] = sc[6]                        # psi_ref
    for k in range(3):
        z[o_ui + 3 + k] = X[3 + k]
        z[o_ui + 6 + k] = X[9 + k]
    z[o_ui + 9] = sc[8] + sc[11] * t           # fe_x, fe_y (feed-forward input)
    z[o_ui + 10] = sc[9] + sc[12] * t
    _sparse_rows(ci, cv, 3, 6, z, w, 3)
    return T_d, phi_d, theta_d


# _nrt=False: no reference counting in the right-hand side (it allocates nothing); with
# it, numba increfs and decrefs every array argument atomically on each call, because
# its pruning pass gives up on branching code (numba issue #2350).
@numba.njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
def _evaluate(t, X, pp, ci, cv, cmd, mixc, sc, dX, sig, record, held, z, w, up, Mw,
              F):  # pragma: no cover - compiled
    """Closed-loop derivative dX at (t, X), and the recorded signals sig if ``record``.

    With ``held[0] == 1`` (a sampled controller) the commands are the held values
    ``held[1:10]`` (T_d, tau_x, tau_y, tau_z, ax_d, ay_d, az_d, phi_d, theta_d) and
    the controller states do not move between samples.

    Scratch, owned by the caller: z (controller), w (6,), up (8,), Mw (7, 7), F (7,).
    Nothing is allocated; the kernels it calls are inlined into it.
    """
    # Scenario sc: refs r0 + v t, psi_ref, ddq1, force f0 + rate t, external torque.
    T_d, phi_d, theta_d = _controller_outputs(t, X, ci, cv, z, cmd, sc, w)
    ddq1 = sc[7]
    fe0 = sc[8] + sc[11] * t
    fe1 = sc[9] + sc[12] * t
    fe2 = sc[10] + sc[13] * t
    sampled = held[0] > 0.5
    if sampled:
        T_d, w[3], w[4], w[5] = held[1], held[2], held[3], held[4]
        w[0], w[1], w[2], phi_d, theta_d = held[5], held[6], held[7], held[8], held[9]
    if mixc[5] > 0.5:
        w1, w2, w3, w4, U1, U2, U3, U4, sat = mix_kernel(T_d, w[3], w[4], w[5], mixc[0],
                                                         mixc[1], mixc[2], mixc[3], mixc[4])
    else:
        w1 = w2 = w3 = w4 = 0.0
        U1, U2, U3, U4, sat = T_d, w[3], w[4], w[5], False
    up[0] = U1
    up[1] = U2 + sc[14]
    up[2] = U3 + sc[15]
    up[3] = U4 + sc[16]
    up[4] = ddq1
    up[5] = fe0
    up[6] = fe1
    up[7] = fe2
    tau_j = prescribed_state_derivative_work(X, up, pp, dX, Mw, F)
    if sampled:
        for k in range(14, X.size):
            dX[k] = 0.0
    else:
        _sparse_rows(ci, cv, 6, ci[2], z, dX, 14)
    if not record:
        return
    # Recorded signals, in SIGNALS order.
    no = ci[0]
    for k in range(14):
        sig[k] = X[k]
    for k in range(6):
        sig[14 + k] = z[no + k]   # reference position and velocity
    sig[20] = sc[6]
    for k in range(3):
        sig[21 + k] = w[k]        # ax_d, ay_d, az_d
    sig[24] = T_d
    sig[25] = phi_d
    sig[26] = theta_d
    for k in range(3):
        sig[27 + k] = w[3 + k]    # tau_cmd
    sig[30] = U1
    sig[31] = U2
    sig[32] = U3
    sig[33] = U4
    sig[34] = w1
    sig[35] = w2
    sig[36] = w3
    sig[37] = w4
    sig[38] = 1.0 if sat else 0.0
    sig[39] = fe0
    sig[40] = fe1
    sig[41] = fe2
    sig[42] = sc[14]
    sig[43] = sc[15]
    sig[44] = sc[16]
    sig[45] = ddq1
    sig[46] = tau_j
    end_effector_kernel(X, pp, up)  # (up is free again: the plant has read it)
    sig[47] = up[0]
    sig[48] = up[1]
    sig[49] = up[2]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sample_controller(t, X, ci, cv, z, w, Ado, Bdo, Adi, Bdi, cmd, sc, held, pending,
                       delay):  # pragma: no cover - compiled
    """One controller sample at t: outputs from the current states, then the ZOH update.

    The outputs are applied at once, or one sample later (``delay``: the
    computation delay), and held until the next sample.
    """
    no, ni = ci[0], ci[1]
    T_d, phi_d, theta_d = _controller_outputs(t, X, ci, cv, z, cmd, sc, w)
    new = np.array([1.0, T_d, w[3], w[4], w[5], w[0], w[1], w[2], phi_d, theta_d])
    if delay and pending[0] > 0.5:
        held[:] = pending
    else:
        held[:] = new
    pending[:] = new
    # z holds [x_outer, u_outer, x_inner, u_inner] at the sample.
    _affine(Ado, z[0:no], Bdo, z[no:no + 12], X, 14)
    _affine(Adi, z[no + 12:no + 12 + ni], Bdi, z[no + 12 + ni:], X, 14 + no)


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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _diverged(X, sc, t):  # pragma: no cover - compiled
    for k in range(X.size):
        if not np.isfinite(X[k]):
            return True
    if abs(X[3]) > 1.3962634015954636 or abs(X[4]) > 1.3962634015954636:  # 80 deg
        return True
    for k in range(3):
        if abs(X[k] - (sc[k] + sc[3 + k] * t)) > 100.0:  # DIVERGENCE_POSITION
            return True
    return False


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _next_stop(j, is_sample):  # pragma: no cover - compiled
    """The first index >= j the step must land on: a controller sample or the end."""
    m = is_sample.size
    while j < m - 1 and not is_sample[j]:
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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _stop_sample(j, t, X, t_out, sig_out, X_end, pp, ci, cv, cmd, mixc, sc, dX, sig, held,
                 z, w, up, Mw, F):  # pragma: no cover - compiled
    """A run stopping early at t in state X: the last sample, unless the output at t
    is already written (a step landed there); returns the number of samples written."""
    X_end[:] = X
    if j > 0 and t_out[j - 1] >= t:
        return j
    _evaluate(t, X, pp, ci, cv, cmd, mixc, sc, dX, sig, True, held, z, w, up, Mw, F)
    sig_out[j] = sig
    return j + 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _integrate(X0, t_out, pp, ci, cv, cmd, mixc, sc,
               rtol, atol, h0, hmin, max_steps, sig_out, X_end, counts,
               is_sample, Ado, Bdo, Adi, Bdi, held, pending, delay):  # pragma: no cover
    """Adaptive DP5(4) from t_out[0] through t_out[-1]; signals at each t_out.

    Steps land exactly on the controller samples (``is_sample``) and on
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
    """
    n = X0.size
    m = t_out.size
    X = X0.copy()
    K = np.empty((7, n))
    Xs = np.empty(n)
    Ek = np.empty(n)     # error estimate of a step
    Xd = np.empty(n)     # interpolated state at an output time
    dXd = np.empty(n)
    dK = np.empty(n)     # a stage's derivative, copied into its row of K
    nsig = sig_out.shape[1]
    sig = np.empty(nsig)
    z = np.empty(ci[0] + ci[1] + 23)  # [x_outer, u_outer, x_inner, u_inner]
    w = np.empty(6)
    up = np.empty(8)
    Mw = np.empty((7, 7))
    F = np.empty(7)
    t = t_out[0]
    if is_sample[0]:
        _sample_controller(t, X, ci, cv, z, w, Ado, Bdo, Adi, Bdi, cmd, sc,
                           held, pending, delay)
    _evaluate(t, X, pp, ci, cv, cmd, mixc, sc, K[0], sig, True, held,
              z, w, up, Mw, F)
    sig_out[0] = sig
    h = h0
    accepted = 0
    rejected = 0
    err_old = 1e-4
    after_rejection = False
    j = 1                          # the next output to write
    stop = _next_stop(j, is_sample)
    while j < m:
        t_stop = t_out[stop]
        hh = min(h, t_stop - t)
        lands = hh >= t_stop - t - 1e-12 * max(1.0, abs(t_stop))
        if lands:
            hh = t_stop - t
        counts[1] += 1
        if counts[1] > max_steps:
            return (_stop_sample(j, t, X, t_out, sig_out, X_end, pp, ci, cv, cmd, mixc, sc,
                                 dXd, sig, held, z, w, up, Mw, F), accepted, rejected, 3, t, h)
        for s in range(1, 7):
            for i in range(n):
                Xs[i] = X[i]
            for r in range(s):  # row by row: contiguous, vectorised
                c = hh * _A[s, r]
                if c != 0.0:
                    for i in range(n):
                        Xs[i] += c * K[r, i]
            _evaluate(t + _C[s] * hh, Xs, pp, ci, cv, cmd, mixc,
                      sc, dK, sig, False, held, z, w, up, Mw, F)
            for i in range(n):  # (not K[s] as the argument: a view costs more)
                K[s, i] = dK[i]
        # Xs now holds the 5th-order solution (FSAL: row 6 of A is B5).
        Ek[:] = 0.0
        for r in range(7):
            c = hh * _E[r]
            if c != 0.0:
                for i in range(n):
                    Ek[i] += c * K[r, i]
        err = 0.0
        for i in range(n):
            q = Ek[i] / (atol + rtol * max(abs(X[i]), abs(Xs[i])))
            err += q * q
        if not math.isfinite(err):  # a stage blew up: no step size would pass
            counts[2] = 1
            return (_stop_sample(j, t, X, t_out, sig_out, X_end, pp, ci, cv, cmd, mixc, sc,
                                 dXd, sig, held, z, w, up, Mw, F), accepted, rejected, 1, t, h)
        err = max(math.sqrt(err / n), 1e-10)  # (0.0 ** -0.2 would raise)
        forced = err > 1.0 and hh <= hmin
        if forced:
            counts[0] += 1
        if not (err <= 1.0 or forced):
            rejected += 1
            after_rejection = True
            h = max(hmin, hh / min(5.0, err ** _EXPO / _SAFE))
            continue
        t_new = t_stop if lands else t + hh
        # Outputs strictly inside the step, from the continuous extension.
        while j < stop and t_out[j] <= t_new:
            _dense_output(X, Xs, K, hh, (t_out[j] - t) / hh, Xd)
            _evaluate(t_out[j], Xd, pp, ci, cv, cmd, mixc, sc, dXd,
                      sig, True, held, z, w, up, Mw, F)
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
        if _diverged(X, sc, t):
            return (_stop_sample(j, t, X, t_out, sig_out, X_end, pp, ci, cv, cmd, mixc, sc,
                                 dXd, sig, held, z, w, up, Mw, F), accepted, rejected, 1, t, h)
        if lands:
            if is_sample[stop]:
                _sample_controller(t, X, ci, cv, z, w, Ado, Bdo, Adi, Bdi,
                                   cmd, sc, held, pending, delay)
            # Also refreshes K[0]: a sample changes the held commands and the
            # controller states.
            _evaluate(t, X, pp, ci, cv, cmd, mixc, sc, K[0], sig, True,
                      held, z, w, up, Mw, F)
            sig_out[stop] = sig
            j = stop + 1
            stop = _next_stop(j, is_sample)
    X_end[:] = X
    return m, accepted, rejected, 0, t, h


def _scenario_vector(sc: Scenario) -> np.ndarray:
    return np.concatenate([sc.reference_position, sc.reference_velocity, [sc.reference_psi],
                           [sc.ddq1], sc.force_start, sc.force_rate, sc.torque_disturbance])


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64))


def _matrices(sys: control.StateSpace):
    A, B, C, D = (_f64(m) for m in (sys.A, sys.B, sys.C, sys.D))
    if A.size == 0:  # numba needs 2-D arrays even for a static block
        A = np.zeros((0, 0))
        B = np.zeros((0, D.shape[1]))
        C = np.zeros((D.shape[0], 0))
    return A, B, C, D


def _controller_matrix(Ao, Bo, Co, Do, Ai, Bi, Ci, Di):
    """The two controller blocks as one sparse matrix (compressed rows) for the
    compiled loop: columns ``z = [x_outer, u_outer, x_inner, u_inner]``, rows
    ``[y_outer, y_inner, dx_outer, dx_inner]``.  Returns ``ci`` (int64:
    ``[no, ni, nrows, rowptr (nrows + 1), cols]``) and ``cv`` (the values): plain
    arrays, not a tuple, since numba counts references to tuple items atomically.

    The blocks' ``A, B, C, D`` are mostly zeros (about 20 % filled); the sparse
    product costs a third of the dense one in the right-hand side.
    """
    no, ni = Ao.shape[0], Ai.shape[0]
    nuo, nui = Bo.shape[1], Bi.shape[1]
    width = no + nuo + ni + nui
    rows = []
    for M, N, col in ((Co, Do, 0), (Ci, Di, no + nuo), (Ao, Bo, 0), (Ai, Bi, no + nuo)):
        for k in range(M.shape[0]):
            row = np.zeros(width)
            row[col:col + M.shape[1]] = M[k]
            row[col + M.shape[1]:col + M.shape[1] + N.shape[1]] = N[k]
            rows.append(row)
    dense = np.array(rows).reshape(-1, width)
    rowptr = np.concatenate([[0], np.cumsum(np.count_nonzero(dense, axis=1))])
    cols = np.nonzero(dense)[1]
    ci = np.concatenate([[no, ni, dense.shape[0]], rowptr, cols]).astype(np.int64)
    return ci, _f64(dense[dense != 0])


def _time_grid(duration: float, output_dt: float) -> np.ndarray:
    """Uniform samples from 0 to ``duration`` inclusive, spaced at most ``output_dt``."""
    n = max(1, math.ceil(duration / output_dt - 1e-9))
    return np.linspace(0.0, duration, n + 1)


def _check_positive(value, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} = {value!r}: must be a positive number") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{what} = {value!r}: must be a positive number")
    return v


_OUTER_INPUTS = ["x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref",
                 "x", "y", "z", "vx", "vy", "vz"]
_INNER_INPUTS = ["phi_d", "theta_d", "psi_d", "phi", "theta", "psi", "wx", "wy", "wz",
                 "fe_x", "fe_y"]


def _zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of x' = A x + B u (block exponential)."""
    from scipy.linalg import expm

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * Ts)
    return _f64(E[:n, :n]), _f64(E[:n, n:])


def _run_fast(ctrl: PaperController, sc: Scenario, t_out: np.ndarray, *, rtol: float,
              atol: float, saturate: bool, hmin: float, max_steps: int,
              sample_time: float | None = None, computation_delay: bool = False,
              progress=None):
    # The compiled loop wires the blocks by position: check the names it assumes.
    assert ctrl.outer.input_labels == _OUTER_INPUTS, ctrl.outer.input_labels
    assert ctrl.outer.output_labels == ["ax_d", "ay_d", "az_d"], ctrl.outer.output_labels
    assert ctrl.inner.input_labels == _INNER_INPUTS, ctrl.inner.input_labels
    assert ctrl.inner.output_labels == ["tau_x_cmd", "tau_y_cmd", "tau_z_cmd"]
    p = ctrl.params
    Ao, Bo, Co, Do = _matrices(ctrl.outer)
    Ai, Bi, Ci, Di = _matrices(ctrl.inner)
    ci, cv = _controller_matrix(Ao, Bo, Co, Do, Ai, Bi, Ci, Di)
    cmd = np.array([ctrl.command_mass, p.g])
    mixc = np.array([p.k_T, p.k_Q, p.d, p.omega_min, p.omega_max, 1.0 if saturate else 0.0])
    svec = _scenario_vector(sc)
    X = np.concatenate([sc.initial_state(), np.zeros(Ao.shape[0] + Ai.shape[0])])
    held = np.zeros(10)
    pending = np.zeros(10)
    if sample_time is None:
        grid, is_output = t_out, np.ones(t_out.size, dtype=bool)
        is_sample = np.zeros(t_out.size, dtype=np.bool_)
        Ado, Bdo, Adi, Bdi = Ao, Bo, Ai, Bi
    else:
        # Merge the output times with the sample instants k Ts.
        n_s = int(math.floor(t_out[-1] / sample_time + 1e-9))
        samples = np.arange(n_s + 1) * sample_time
        grid = np.unique(np.round(np.concatenate([t_out, samples]), 12))
        is_output = np.isin(grid, np.round(t_out, 12))
        is_sample = np.isin(grid, np.round(samples, 12))
        Ado, Bdo = _zoh(Ao, Bo, sample_time)
        Adi, Bdi = _zoh(Ai, Bi, sample_time)
    t_out = grid
    sig_out = np.full((t_out.size, _NSIG), np.nan)
    X_end = np.empty_like(X)
    pp = p.as_array()
    # Integrate in chunks so a progress callback can report between them.
    n_chunks = 50 if progress is not None else 1
    bounds = np.linspace(0, t_out.size - 1, n_chunks + 1).round().astype(int)
    accepted = rejected = 0
    written = 1
    status = 0
    h0 = 1e-3
    counts = np.zeros(3, dtype=np.int64)
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if b <= a:
            continue
        chunk = np.empty((b - a + 1, _NSIG))
        flags = is_sample[a:b + 1].copy()
        flags[0] = flags[0] and a == 0  # a chunk's first point was sampled by the last chunk
        k, acc, rej, status, t_stop, h0 = _integrate(
            X, t_out[a:b + 1], pp, ci, cv, cmd, mixc, svec, rtol, atol, h0, hmin, max_steps,
            chunk, X_end, counts, flags, Ado, Bdo, Adi, Bdi, held, pending, computation_delay)
        sig_out[a:a + k] = chunk[:k]
        written = a + k
        accepted += acc
        rejected += rej
        X = X_end.copy()
        if progress is not None:
            progress(t_out[a + k - 1], t_out[-1])
        if status:
            break
    t = t_out[:written].copy()
    if status:
        t[-1] = t_stop  # the last sample is where the run stopped
    keep = is_output[:written].copy()
    keep[-1] = True
    return sig_out[:written][keep], t[keep], status, {"accepted_steps": accepted,
                                          "rejected_steps": rejected,
                                          "forced_steps": int(counts[0]), "hmin": hmin,
                                          "nonfinite_derivative": bool(counts[2])}


def _python_control_system(ctrl: PaperController, *,
                           saturate: bool) -> control.InterconnectedSystem:
    """The closed loop as python-control systems, interconnected by name."""
    plant = plant_iosys(ctrl.params, joint="prescribed")
    mixer = mixer_iosys(ctrl.params, saturate=saturate,
                        wrench_names=("T", "tau_x_rot", "tau_y_rot", "tau_z_rot"))
    torque_sum = control.ss(np.zeros((0, 0)), np.zeros((0, 6)), np.zeros((3, 0)),
                            np.hstack([np.eye(3), np.eye(3)]),
                            inputs=["tau_x_rot", "tau_y_rot", "tau_z_rot",
                                    "tau_x_dis", "tau_y_dis", "tau_z_dis"],
                            outputs=["tau_x", "tau_y", "tau_z"], name="external_torque")
    acc = control.ss(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((3, 0)), np.eye(3),
                     inputs=["ax_d", "ay_d", "az_d"], outputs=["ax", "ay", "az"], name="acc")
    inputs = ["x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "psi_ref", "ddq1",
              "fe_x", "fe_y", "fe_z", "tau_x_dis", "tau_y_dis", "tau_z_dis"]
    outputs = (list(plant.output_labels)
               + ["ax_d", "ay_d", "az_d", "T_cmd", "phi_d", "theta_d",
                  "tau_x_cmd", "tau_y_cmd", "tau_z_cmd", "T", "tau_x_rot", "tau_y_rot",
                  "tau_z_rot", "omega_1", "omega_2", "omega_3", "omega_4"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        return control.interconnect(
            [plant, ctrl.outer, acc, ctrl.command, ctrl.inner, mixer, torque_sum],
            inplist=inputs, outlist=outputs, inputs=inputs, outputs=outputs,
            name=f"closed_loop_{ctrl.variant}")


def _run_python_control(ctrl: PaperController, sc: Scenario, t_out: np.ndarray, *,
                        rtol: float, atol: float, method: str, saturate: bool):
    sys = _python_control_system(ctrl, saturate=saturate)
    pos, vel = sc.reference(t_out)
    force = sc.force(t_out)
    n = t_out.size
    U = np.vstack([pos, vel, np.full(n, sc.reference_psi), np.full(n, sc.ddq1), force,
                   np.repeat(np.array(sc.torque_disturbance)[:, None], n, axis=1)])
    X0 = np.concatenate([sc.initial_state(), np.zeros(sys.nstates - 14)])

    def diverged_event(t, x, *args):
        if not np.all(np.isfinite(x[:14])):
            return -1.0
        err = np.max(np.abs(x[0:3] - sc.reference(t)[0][:, 0]))
        return min(DIVERGENCE_ANGLE - max(abs(x[3]), abs(x[4])), DIVERGENCE_POSITION - err)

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
    sig[:, _S["x_ref"]:_S["x_ref"] + 3] = pos[:, :m].T
    sig[:, _S["vx_ref"]:_S["vx_ref"] + 3] = vel[:, :m].T
    sig[:, _S["psi_ref"]] = sc.reference_psi
    for k, axis in enumerate("xyz"):
        sig[:, _S[f"tau_{axis}"]] = y[f"tau_{axis}_rot"] + sc.torque_disturbance[k]
        sig[:, _S[f"tau_{axis}_dis"]] = sc.torque_disturbance[k]
        sig[:, _S[f"fe_{axis}"]] = force[k, :m]
    sig[:, _S["ddq1"]] = sc.ddq1
    # Saturation flag from the same kernel the mixer used.
    p = ctrl.params
    for i in range(m):
        flag = mix_kernel(y["T_cmd"][i], y["tau_x_cmd"][i], y["tau_y_cmd"][i],
                          y["tau_z_cmd"][i], p.k_T, p.k_Q, p.d, p.omega_min, p.omega_max)[8]
        sig[i, _S["saturated"]] = 1.0 if (flag and saturate) else 0.0
    status = 0 if m == t_out.size and np.all(np.isfinite(sig[-1, :14])) else 1
    return sig, t, status, {"solver": method, "nfev": getattr(resp, "nfev", None)}


def simulate(
    scenario: str | Scenario,
    *,
    controller: str = "dob",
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
    controller : {"baseline", "dob", "feedforward", "dob+feedforward"}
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
    overrides : dict, optional
        Dotted-key scenario overrides (``{"arm.q1": 0.0}``).
    progress : callable(t, t_end), optional
        Called as the fast engine advances.

    Returns
    -------
    SimulationResult

    Examples
    --------
    >>> r = simulate("torque-step", controller="dob", duration=2.0)
    >>> r.metrics["max_abs_pitch_deg"] < 1.0
    True
    """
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
    if not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"max_steps = {max_steps!r}: must be a positive integer")
    rtol, atol = _check_positive(rtol, "rtol"), _check_positive(atol, "atol")
    params = params or QuadArmParams()
    if gains is None or isinstance(gains, str):
        gains = gains_preset(gains or sc.gains)
    config = config or ControllerConfig(design_q1=sc.q1)
    ctrl = paper_controller(params, gains, variant=controller, config=config)
    t_out = _time_grid(sc.duration, min(output_dt, sc.duration))
    start = time.perf_counter()
    if engine == "fast":
        sig, t, status, meta = _run_fast(ctrl, sc, t_out, rtol=rtol, atol=atol,
                                         saturate=saturate, hmin=hmin, max_steps=max_steps,
                                         sample_time=sample_time,
                                         computation_delay=computation_delay,
                                         progress=progress)
    else:
        sig, t, status, meta = _run_python_control(ctrl, sc, t_out, rtol=rtol, atol=atol,
                                                     method=method, saturate=saturate)
    meta.update({"wall_time_s": time.perf_counter() - start, "rtol": rtol, "atol": atol,
                 "output_dt": output_dt, "duration": sc.duration, "saturate": saturate,
                 "stopped_early": bool(status), "status": int(status),
                 "sample_time": sample_time, "computation_delay": computation_delay,
                 "gains": gains.to_dict(), "config": repr(config)})
    signals = {name: sig[:, k].copy() for k, name in enumerate(SIGNALS)}
    diverged_at = float(t[-1]) if status == 1 else None
    if status == 3:
        message = (f"stopped at t = {t[-1]:.2f} s: step budget of {max_steps} steps spent "
                   "(the loop chatters, e.g. in rotor saturation)")
    elif status:
        message = (f"diverged at t = {t[-1]:.2f} s: roll {math.degrees(sig[-1, 3]):.1f} deg, "
                   f"pitch {math.degrees(sig[-1, 4]):.1f} deg, position "
                   f"({sig[-1, 0]:.2f}, {sig[-1, 1]:.2f}, {sig[-1, 2]:.2f}) m")
        if meta.get("nonfinite_derivative"):
            message += " (the right-hand side is not finite there: an input out of range?)"
    else:
        message = "completed"
    if meta.get("forced_steps"):
        message += (f" ({meta['forced_steps']} steps at the minimum step {hmin:g} s: "
                    "reduced accuracy where the loop chatters in saturation)")
    metrics = compute_metrics(t, signals, omega_max=params.omega_max, diverged_at=diverged_at)
    return SimulationResult(t=t, signals=signals, metrics=metrics, scenario=sc.name,
                            controller=controller, engine=engine, diverged_at=diverged_at,
                            message=message, meta=meta)
