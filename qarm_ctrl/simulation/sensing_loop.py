r"""The sensors and the two estimators inside the simulation (issue 12, items 2-3).

With ``digital.estimation = "estimators"`` the controller reads ``<state>_hat`` from
the estimators instead of the plant's states.  At every base tick (the IMU's rate,
``sensors.gyro.rate``) the compiled engine samples the sensors from the true state,
with the errors of each sensor's seeded stream (:class:`~qarm_ctrl.sensing.sensors.
SensorStream`, drawn once per run, up front, so they do not depend on the integrator's
steps), and steps the compiled complementary filter and Kalman filter
(:func:`~qarm_ctrl.sensing.kernels.sensor_tick_kernel`); the estimates are held until
the next tick.  This module builds what that needs:

* :func:`estimator_wiring` -- the one wiring of
  :func:`~qarm_ctrl.controller.wiring.closed_loop_wiring` with the controller blocks
  reading ``<state>_hat`` (the renaming docs/sensing.md plans, ``<state>_meas`` ->
  ``<state>_hat``), the hats inputs of the loop that the sensing stage drives;
* :class:`SensingSetup` -- the filters designed for the suite
  (:meth:`~qarm_ctrl.sensing.config.EstimatorConfig.build`), the pre-drawn errors and
  the arrays of the compiled tick;
* :data:`SENSING_SIGNALS` -- what a run records besides
  :data:`~qarm_ctrl.simulation.result.SIGNALS`: the estimates and the measurements in
  force (ZOH between their samples; ``x_fix`` is the newest fix that has *arrived*,
  NaN before the first).

See docs/simulation.md §1.7.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from qarm_ctrl.controller.wiring import MEASURED, Wiring, closed_loop_wiring
from qarm_ctrl.sensing.config import EstimatorConfig
from qarm_ctrl.sensing.estimators import (
    ACCEL,
    ATTITUDE_OUTPUTS,
    ESTIMATED,
    FIX,
    GYRO,
    HEADING,
    POSITION_OUTPUTS,
)
from qarm_ctrl.sensing.sensors import SensorSuite

__all__ = ["SENSING_SIGNALS", "ESTIMATES", "MEASUREMENTS", "estimator_wiring",
           "SensingSetup", "PythonSensing", "check_sensing"]

#: The estimates the controller reads, in the compiled tick's order.
ESTIMATES = ATTITUDE_OUTPUTS + POSITION_OUTPUTS
#: The measurements in force, in the compiled tick's order.
MEASUREMENTS = (*GYRO, *ACCEL, HEADING, *FIX, "q1_enc")
#: Recorded by a run with estimators, besides SIGNALS.
SENSING_SIGNALS = ESTIMATES + MEASUREMENTS
#: The plant states the tick reads, in its order.
_TICK_STATES = ("phi", "theta", "psi", "wx", "wy", "wz", "x", "y", "z", "vx", "vy", "vz",
                "q1")

if set(ESTIMATED) != set(MEASURED):  # pragma: no cover - a definition check
    raise RuntimeError("the estimators must estimate every state the controller measures")


def estimator_wiring(ctrl, *, saturate: bool = True) -> Wiring:
    """The closed loop with the controller reading the estimates ``<state>_hat``.

    :func:`~qarm_ctrl.controller.wiring.closed_loop_wiring` (nonlinear plant, mixer,
    rotors) with ``estimates="inputs"``: no ``sensors`` block, the controller blocks
    reading the estimates by :func:`~qarm_ctrl.controller.wiring.estimate_names`, the
    hats inputs of the loop, driven at the base ticks by the engine's sensing stage
    (the compiled sensors and estimators).

    Parameters
    ----------
    ctrl : PaperController
    saturate : bool
        The mixer's rotor-speed saturation.

    Returns
    -------
    Wiring
    """
    return closed_loop_wiring(ctrl, plant="nonlinear", saturate=saturate,
                              estimates="inputs")


def check_sensing(sensors: SensorSuite, digital) -> float:
    """The base rate [Hz] of a run with estimators, or one ValueError naming the key.

    Every sensor rate, the controller's rates and the fix latency must be whole base
    ticks (:meth:`~qarm_ctrl.controller.digital.DigitalConfig.base_rate`); the
    accelerometer must sample at the gyro's rate (the complementary filter steps on
    both at every tick).

    Parameters
    ----------
    sensors : SensorSuite
    digital : DigitalConfig

    Returns
    -------
    float
    """
    base = digital.base_rate(sensors)
    if abs(sensors.accel.rate - sensors.gyro.rate) > 1e-9 * sensors.gyro.rate:
        raise ValueError(f"sensors.accel.rate = {sensors.accel.rate!r}: must equal "
                         f"sensors.gyro.rate = {sensors.gyro.rate:g} Hz in the simulation (the "
                         "complementary filter steps on both at every IMU tick)")
    return base


@dataclass
class SensingSetup:
    """What the compiled engine's sensing stage needs for one run.

    Build with :meth:`build`.  The arrays are the arguments of
    :func:`~qarm_ctrl.sensing.kernels.sensor_tick_kernel` after its state and signal
    vectors (``bind`` fills the slots).

    Attributes
    ----------
    sensors : SensorSuite
    estimators : EstimatorConfig
    base_rate : float
        [Hz].
    cf, kf : ComplementaryFilter, PositionKalmanFilter
        The filters, designed for ``sensors``.
    streams : dict
        Sensor key -> its :class:`~qarm_ctrl.sensing.sensors.SensorStream` (drawn for the
        run's duration and two base periods more: a stream's prefix does not depend on
        its length).
    arrays : tuple of ndarray
        :func:`~qarm_ctrl.sensing.kernels.sensor_tick_kernel`'s arrays after ``sf``: the
        filters' constants, their states (mutated by the run), scratch, and the errors
        of the gyro, accelerometer, heading and fix (indices 9-12).
    si, sf : ndarray
        Its integer configuration (:data:`~qarm_ctrl.sensing.kernels.TICK_INT`, the state
        indices, the signal slots written by :meth:`bind`) and float constants (g, the
        ranges, the encoder count, the filter's gains, the base rate last).
    """

    sensors: SensorSuite
    estimators: EstimatorConfig
    base_rate: float
    cf: object
    kf: object
    streams: dict
    arrays: tuple
    si: np.ndarray
    sf: np.ndarray

    @classmethod
    def build(cls, sensors: SensorSuite, estimators: EstimatorConfig, digital, *, g: float,
              duration: float, initial_state: np.ndarray) -> SensingSetup:
        """The filters, the errors drawn for ``duration`` and the tick's arrays.

        Parameters
        ----------
        sensors : SensorSuite
        estimators : EstimatorConfig
        digital : DigitalConfig
            With ``estimation = "estimators"`` (its rates are checked against the
            base rate, :func:`check_sensing`).
        g : float
            The plant's gravitational acceleration [m/s²].
        duration : float
            The run's length [s].
        initial_state : ndarray, shape (14,)
            The plant's state at t = 0: the estimators start there (attitude and
            position known, velocity zero, no bias estimated), as a vehicle started
            from a known hover would.

        Returns
        -------
        SensingSetup
        """
        from qarm_ctrl.model.kinematics import STATE_NAMES
        from qarm_ctrl.sensing.kernels import TICK_INT

        base = check_sensing(sensors, digital)
        cf, kf, gains, M, F, G, K, Fpow = _filters(dataclasses.replace(sensors, seed=0),
                                                   estimators, float(g))
        # one period more than the run: a stream's prefix does not depend on its length
        streams = {k: sensors.stream(k, duration + 2.0 / base)
                   for k in ("gyro", "accel", "heading", "position")}
        ticks = sensors.ticks(base)
        n_fix = ticks["position"]
        delay = kf.delay
        si = np.zeros(len(TICK_INT) + len(_TICK_STATES) + len(SENSING_SIGNALS),
                      dtype=np.int64)
        si[:5] = (ticks["heading"], n_fix, ticks["encoder"], delay, delay // n_fix + 2)
        si[5:5 + len(_TICK_STATES)] = [STATE_NAMES.index(s) for s in _TICK_STATES]
        sf = np.concatenate([[g, sensors.gyro.range, sensors.accel.range,
                              sensors.encoder.lsb], gains, [base]])   # (the engine reads base)
        x0 = np.asarray(initial_state, dtype=float)
        cf_x = np.concatenate([x0[3:6], np.zeros(3)])
        ring = np.zeros((delay + 1, 3, kf.nx))
        ring[0] = kf.initial_state(x0[0:3])
        arrays = (M, cf_x, np.empty(6), F, G, K, Fpow, ring, np.empty((3, kf.nx)),
                  np.array(streams["gyro"].errors, dtype=float, order="C"),
                  np.array(streams["accel"].errors, dtype=float, order="C"),
                  np.array(streams["heading"].errors, dtype=float, order="C"),
                  np.array(streams["position"].errors, dtype=float, order="C"),
                  np.zeros((int(si[4]), 3)), np.zeros(7), np.zeros(3))
        return cls(sensors, estimators, base, cf, kf, streams, arrays, si, sf)

    def bind(self, slots: dict[str, int]) -> None:
        """Write the signal vector's slots of the estimates and measurements.

        Parameters
        ----------
        slots : dict
            Name (:data:`SENSING_SIGNALS`) -> slot.
        """
        first = 5 + len(_TICK_STATES)
        self.si[first:] = [slots[s] for s in SENSING_SIGNALS]

    def initial_values(self) -> dict[str, float]:
        """The recorded values before the first tick (x_fix: NaN until a fix arrives)."""
        out = dict.fromkeys(SENSING_SIGNALS, 0.0)
        out.update(dict.fromkeys(FIX, math.nan))
        return out

    def summary(self) -> dict:
        """What ``meta["sensing"]`` records."""
        return {"base_rate": self.base_rate, "sensors": self.sensors.to_dict(),
                "estimators": self.estimators.to_dict(), "fix_delay_ticks": int(self.kf.delay),
                "fix_ticks": int(self.si[1])}


class PythonSensing:
    """The sensors and the two estimators tick by tick in Python: the python-control
    engine's sensing stage, written independently of the compiled one
    (:func:`~qarm_ctrl.sensing.kernels.sensor_tick_kernel`) from the Python filters --
    :meth:`~qarm_ctrl.sensing.estimators.ComplementaryFilter.step`,
    :func:`~qarm_ctrl.sensing.estimators.world_acceleration` and the Kalman filter's
    correction of late fixes as :meth:`~qarm_ctrl.sensing.estimators.
    PositionKalmanFilter.run` makes it -- and the same pre-drawn errors.

    Parameters
    ----------
    setup : SensingSetup
        The filters, the streams (errors zeroed if the run has none) and the rates.
    initial_state : ndarray, shape (14,)
        The plant's state at t = 0 (the estimators start there).
    errors : bool
        The sensors' errors, or none.
    """

    def __init__(self, setup: SensingSetup, initial_state: np.ndarray, errors: bool = True):
        self.cf, self.kf, self.suite = setup.cf, setup.kf, setup.sensors
        self.M = self.cf._step_matrix
        scale = 1.0 if errors else 0.0
        self.err = {k: scale * np.asarray(s.errors, float) for k, s in setup.streams.items()}
        self.n_h, self.n_f, self.n_e = (int(v) for v in setup.si[[0, 1, 2]])
        x0 = np.asarray(initial_state, float)
        self.x_cf = np.concatenate([x0[3:6], np.zeros(3)])
        self.hist = {0: self.kf.initial_state(x0[0:3])}
        self.fixes: dict[int, np.ndarray] = {}
        self.values = {**dict.fromkeys(SENSING_SIGNALS, 0.0), **dict.fromkeys(FIX, math.nan)}
        self.heading = 0.0

    def tick(self, k: int, state: np.ndarray, vdot: np.ndarray) -> dict[str, float]:
        """Base tick ``k``: sample, estimate; the estimates and measurements in force.

        Parameters
        ----------
        k : int
        state : ndarray, shape (14,)
            The true state at ``t_k``.
        vdot : ndarray, shape (3,)
            The world-frame acceleration of the body origin at ``t_k`` from the left.
        """
        s, g = self.suite, self.cf.g
        phi, theta, psi = state[3:6]
        R = _rotation(phi, theta, psi)
        gyro = np.clip(state[9:12] + self.err["gyro"][k], -s.gyro.range, s.gyro.range)
        f = R.T @ (np.asarray(vdot, float) + [0.0, 0.0, g])
        acc = np.clip(f + self.err["accel"][k], -s.accel.range, s.accel.range)
        if k % self.n_h == 0:
            a = psi + self.err["heading"][k // self.n_h]
            self.heading = math.pi - (math.pi - a) % (2 * math.pi)
        v = self.values
        if k % self.n_e == 0:
            v["q1_enc"] = float(s.encoder.measure(state[12]))
        u = np.concatenate([gyro, acc, [self.heading]])
        v.update(zip((*GYRO, *ACCEL, HEADING), u.tolist(), strict=True))
        y = self.cf.output(self.x_cf, u)
        v.update(zip(ATTITUDE_OUTPUTS, y.tolist(), strict=True))
        a_world = _world_acceleration(acc, self.x_cf[0:3], g)
        self.x_cf = self.cf.step(self.x_cf, u, self.M)
        kf, d, N = self.kf, self.kf.delay, self.n_f
        if k % N == 0:
            self.fixes[k // N] = state[0:3] + self.err["position"][k // N]
        if k >= d and (k - d) % N == 0:
            m = k - d                         # the fix's own sample: correct from there on
            fix = self.fixes.pop(m // N)
            corr = kf.gain * (fix - self.hist[m][:, 0])[:, None]
            for i in range(d + 1):
                self.hist[m + i] = self.hist[m + i] + corr @ kf._Fpow[i].T
            v.update(zip(FIX, fix.tolist(), strict=True))
        est = self.hist[k]
        v.update(zip(POSITION_OUTPUTS, [*est[:, 0], *est[:, 1]], strict=True))
        self.hist[k + 1] = est @ kf.F.T + a_world[:, None] * kf.G
        self.hist.pop(k - d, None)            # no fix will correct it any more
        return v


@functools.lru_cache(maxsize=32)
def _filters(sensors: SensorSuite, estimators: EstimatorConfig, g: float):
    """The filters designed for a suite (its seed set to 0: the design does not depend on
    it) and their kernels' constant arrays, computed once per suite and settings (the
    Riccati solutions and matrix exponentials cost about 0.1 s a run under load); the
    arrays are shared between runs and only read."""
    from qarm_ctrl.sensing.kernels import complementary_arrays, kalman_arrays

    cf, kf = estimators.build(sensors, g=g)
    return (cf, kf, *complementary_arrays(cf), *kalman_arrays(kf))


def _rotation(phi, theta, psi):
    from qarm_ctrl.model.kinematics import rotation_zyx

    return np.asarray(rotation_zyx(phi, theta, psi), dtype=float)


def _world_acceleration(f, euler, g):
    from qarm_ctrl.sensing.estimators import world_acceleration

    return world_acceleration(f, euler, g)
