"""The fast engine's Python sampled-controller hook (issue 16, item 3).

The checks fly the paper's own controller as a hook -- its blocks discretised by
``control.sample_system`` and its command law evaluated by python-control, in Python --
and compare the run with the compiled sampled controller of the same rate: the hook's
plumbing (sample instants, ZOH, computation delay, the segment-by-segment integration)
must not change the flight.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from qarm_ctrl.controller.blocks import paper_controller
from qarm_ctrl.controller.config import ControllerConfig
from qarm_ctrl.controller.digital import DigitalConfig
from qarm_ctrl.model.kinematics import STATE_NAMES
from qarm_ctrl.params import QuadArmParams, gains_preset
from qarm_ctrl.sensing.estimators import ESTIMATED
from qarm_ctrl.sensing.sensors import Accelerometer, SensorSuite
from qarm_ctrl.simulation.engine import HOOK_REFERENCE, simulate
from qarm_ctrl.simulation.scenarios import load_scenario

#: The hook run against the compiled run: 1e-9 of each state group's peak excursion.
TOL = 1e-9
RATE = 250.0


class PaperHook:
    """The paper's controller as a Python sampled controller (the reference for the
    hook's plumbing): position PID, command law and, in "cascade" mode, the attitude PID
    + observer, each stepped by its ZOH discretisation at ``1 / rate``."""

    def __init__(self, scenario, mode, rate=RATE, delay=False, variant="dob"):
        sc = load_scenario(scenario)
        self.ctrl = paper_controller(QuadArmParams(), gains_preset(sc.gains), variant=variant,
                                     config=ControllerConfig(design_q1=sc.q1))
        self.mode, self.rate, self.computation_delay = mode, rate, delay
        self.outer = control.sample_system(self.ctrl.outer, 1.0 / rate, method="zoh")
        self.inner = control.sample_system(self.ctrl.inner, 1.0 / rate, method="zoh")
        self.fe = np.asarray(sc.force_start), np.asarray(sc.force_rate)
        self.resets = 0
        self.times: list[float] = []
        self.refs: list[np.ndarray] = []
        self.reset()

    def reset(self):
        self.resets += 1
        self.xo = np.zeros(self.outer.nstates)
        self.xi = np.zeros(self.inner.nstates)
        self.times.clear()
        self.refs.clear()

    def __call__(self, t, x, ref):
        self.times.append(t)
        self.refs.append(ref.copy())
        sig = dict(zip(STATE_NAMES, x, strict=True))
        sig.update(zip(HOOK_REFERENCE, ref, strict=True))
        fe = self.fe[0] + self.fe[1] * t
        sig.update({"fe_x": fe[0], "fe_y": fe[1], "fe_z": fe[2]})
        u = np.array([sig[s] for s in self.ctrl.outer.input_labels])
        a = (self.outer.C @ self.xo + self.outer.D @ u).ravel()
        self.xo = (self.outer.A @ self.xo + self.outer.B @ u).ravel()
        sig.update(zip(("ax", "ay", "az"), a, strict=True))
        cmd = np.asarray(self.ctrl.command.output(
            t, np.zeros(0), [sig[s] for s in self.ctrl.command.input_labels]))
        sig.update(zip(self.ctrl.command.output_labels, cmd, strict=True))
        if self.mode == "position":
            return np.array([sig["T_cmd"], sig["phi_d"], sig["theta_d"], sig["psi_d"]])
        u = np.array([sig[s] for s in self.ctrl.inner.input_labels])
        tau = (self.inner.C @ self.xi + self.inner.D @ u).ravel()
        self.xi = (self.inner.A @ self.xi + self.inner.B @ u).ravel()
        return np.concatenate([[sig["T_cmd"]], tau])


def _max_rel_error(a, b):
    """Worst error of the plant's states, each group over its peak excursion in b."""
    worst = 0.0
    for group in (("x", "y", "z"), ("phi", "theta", "psi"), ("vx", "vy", "vz"),
                  ("wx", "wy", "wz")):
        A = np.column_stack([a.signals[s] for s in group])
        B = np.column_stack([b.signals[s] for s in group])
        peak = max(np.abs(B - B[0]).max(), 1e-12)
        worst = max(worst, np.abs(A - B).max() / peak)
    return worst


@pytest.mark.parametrize("scenario", ["position-step", "force-track"])
def test_position_hook_flies_as_the_compiled_position_task(scenario):
    """The position PID + command law from Python at 250 Hz, the attitude PID + DOB
    compiled at 250 Hz == the compiled controller with both groups at 250 Hz."""
    hook = PaperHook(scenario, "position")
    digital = DigitalConfig(attitude_rate=RATE, position_rate=RATE)
    r = simulate(scenario, duration=1.0, digital=digital, controller_hook=hook, rtol=1e-10,
                 atol=1e-12)
    c = simulate(scenario, duration=1.0, digital=digital, rtol=1e-10, atol=1e-12)
    assert r.message == "completed"
    assert _max_rel_error(r, c) < TOL
    tau = [f"tau_{a}_cmd" for a in "xyz"]
    peak = max(np.abs(c.signals[s]).max() for s in tau)
    for s in tau:
        np.testing.assert_allclose(r.signals[s], c.signals[s], rtol=0, atol=TOL * peak,
                                   err_msg=s)
    # the position PID did not run: its outputs are not recorded
    assert np.all(np.isnan(r.signals["ax_d"]))
    np.testing.assert_allclose(r.signals["phi_d"], c.signals["phi_d"], rtol=0, atol=1e-12)


@pytest.mark.parametrize("delay", [False, True])
def test_cascade_hook_flies_as_the_single_rate_controller(delay):
    """The whole controller from Python == ``sample_time=`` (one task), also with a
    computation delay of one sample."""
    hook = PaperHook("torque-step", "cascade", delay=delay)
    r = simulate("torque-step", duration=1.0, controller_hook=hook, rtol=1e-10, atol=1e-12)
    c = simulate("torque-step", duration=1.0, sample_time=1.0 / RATE,
                 computation_delay=delay, rtol=1e-10, atol=1e-12)
    assert _max_rel_error(r, c) < TOL
    peak = max(np.abs(c.signals[f"tau_{a}_cmd"]).max() for a in "xyz")
    for s in ("tau_x_cmd", "tau_y_cmd", "tau_z_cmd"):
        np.testing.assert_allclose(r.signals[s], c.signals[s], rtol=0, atol=TOL * peak,
                                   err_msg=s)
    np.testing.assert_allclose(r.signals["T_cmd"], c.signals["T_cmd"], rtol=TOL)
    for s in ("ax_d", "phi_d", "theta_d"):
        assert np.all(np.isnan(r.signals[s])), s
    # The metrics come from the integrator in both.
    assert r.metrics["rms_torque"] == pytest.approx(c.metrics["rms_torque"], rel=1e-8)


def test_hook_is_called_at_its_samples_with_the_reference():
    hook = PaperHook("force-track", "position", rate=100.0)
    r = simulate("force-track", duration=0.5, controller_hook=hook)
    t = np.array(hook.times)
    np.testing.assert_allclose(t, np.arange(51) / 100.0, rtol=0, atol=1e-12)
    assert hook.resets == 2               # at construction and by the run
    meta = r.meta["controller_hook"]
    assert meta["calls"] == 51 and meta["mode"] == "position" and meta["rate"] == 100.0
    assert meta["wall_time_s"] > 0
    sc = load_scenario("force-track")
    want = np.column_stack([*(np.asarray(sc.reference_position)[k]
                              + np.asarray(sc.reference_velocity)[k] * t for k in range(3)),
                            *(np.full_like(t, v) for v in sc.reference_velocity),
                            np.full_like(t, sc.reference_psi)])
    np.testing.assert_allclose(np.array(hook.refs), want, rtol=0, atol=1e-12)
    # a second run with the same object starts over
    simulate("force-track", duration=0.1, controller_hook=hook)
    assert len(hook.times) == 11 and hook.resets == 3


def test_position_hook_around_a_continuous_attitude_loop_holds_its_outputs():
    hook = PaperHook("position-step", "position", rate=50.0)
    r = simulate("position-step", duration=0.4, output_dt=0.005, controller_hook=hook)
    k = np.round(r.t / 0.005).astype(int)
    changes = k[1:][np.abs(np.diff(r.signals["theta_d"])) > 0]
    assert changes.size > 5 and np.all(changes % 4 == 0)      # only at t = j / 50
    assert np.count_nonzero(np.diff(r.signals["tau_y_cmd"])) > 0.9 * (k.size - 1)


class _Fixed:
    def __init__(self, out, rate=100.0, mode="cascade"):
        self.out, self.rate, self.mode = out, rate, mode

    def __call__(self, t, x, ref):
        return self.out


def test_hook_contract_is_checked():
    hover = [16.47, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="controller_hook.rate"):
        simulate("torque-step", duration=0.1, controller_hook=_Fixed(hover, rate=0.0))
    with pytest.raises(ValueError, match="controller_hook.mode"):
        simulate("torque-step", duration=0.1, controller_hook=_Fixed(hover, mode="attitude"))
    with pytest.raises(ValueError, match="controller_hook.rate: missing"):
        simulate("torque-step", duration=0.1, controller_hook=lambda t, x, r: hover)
    with pytest.raises(ValueError, match="engine='fast' only"):
        simulate("torque-step", duration=0.1, controller_hook=_Fixed(hover),
                 engine="python-control")
    with pytest.raises(ValueError, match="not with sample_time"):
        simulate("torque-step", duration=0.1, controller_hook=_Fixed(hover),
                 sample_time=0.01)
    with pytest.raises(ValueError, match="must divide digital.attitude_rate"):
        simulate("torque-step", duration=0.1, controller_hook=_Fixed(hover, 300.0, "position"),
                 digital=DigitalConfig(attitude_rate=500.0))
    with pytest.raises(ValueError, match="must be 4 finite values"):
        simulate("torque-step", duration=0.1, controller_hook=_Fixed([1.0, 2.0]))
    with pytest.raises(ValueError, match="at t = 0.05 s"):
        class Late(_Fixed):
            def __call__(self, t, x, ref):
                return [np.nan] * 4 if t > 0.045 else hover
        simulate("torque-step", duration=0.1, controller_hook=Late(hover))

    class Boom(_Fixed):
        def __call__(self, t, x, ref):
            raise ZeroDivisionError("inside the hook")
    with pytest.raises(ZeroDivisionError, match="inside the hook"):
        simulate("torque-step", duration=0.1, controller_hook=Boom(hover))


# -- the hook on estimates (digital.estimation = "estimators") ------------------------------

#: A large accelerometer turn-on bias (1 m/s², about 6 degrees of apparent tilt), so the
#: estimates and the true state differ visibly.
BIASED = SensorSuite(accel=Accelerometer(bias_initial_std=1.0), seed=1)
ESTIMATING = DigitalConfig(attitude_rate=RATE, position_rate=RATE, estimation="estimators")


class RecordingHook(PaperHook):
    """The paper's controller as a hook, recording the state it is given."""

    def reset(self):
        super().reset()
        self.xs: list[np.ndarray] = []

    def __call__(self, t, x, ref):
        self.xs.append(x.copy())
        return super().__call__(t, x, ref)


@pytest.mark.parametrize("mode", ["position", "cascade"])
def test_hook_on_estimates_flies_as_the_compiled_controller_on_estimates(mode):
    """With estimators, the paper's controller as a hook (position PID + command law, or
    the whole cascade, at 250 Hz) == the compiled 250/250 Hz controller reading the same
    estimates: the hook reads each base tick's estimates after the sensors and the
    estimators stepped there, as the compiled controller does."""
    hook = RecordingHook("position-step", mode)
    kw = dict(duration=1.0, digital=ESTIMATING, sensors=BIASED, rtol=1e-10, atol=1e-12)
    r = simulate("position-step", controller_hook=hook, **kw)
    c = simulate("position-step", **kw)
    assert r.message == "completed" and r.meta["controller_hook"]["reads"] == "estimates"
    assert _max_rel_error(r, c) < TOL
    for group in (("phi_hat", "theta_hat", "psi_hat"), ("x_hat", "y_hat", "z_hat")):
        peak = max(np.abs(c[s] - c[s][0]).max() for s in group)
        for s in group:
            np.testing.assert_allclose(r[s], c[s], rtol=0, atol=TOL * peak, err_msg=s)
    tau = [f"tau_{a}_cmd" for a in "xyz"]
    peak = max(np.abs(c.signals[s]).max() for s in tau)
    for s in tau:
        np.testing.assert_allclose(r.signals[s], c.signals[s], rtol=0, atol=TOL * peak,
                                   err_msg=s)


def test_hook_receives_the_ticks_estimates_not_the_true_state():
    """What the hook is given at t_k: the estimates recorded at t_k (those after the
    tick's update; the recorded estimates are checked against the Python filters in
    test_sim_estimators.py) where estimated, the true q1, dq1; the biased accelerometer
    makes them differ visibly from the true state."""
    hook = RecordingHook("position-step", "position", rate=125.0)
    r = simulate("position-step", duration=1.0, output_dt=0.008,
                 digital=DigitalConfig(attitude_rate=RATE, position_rate=125.0,
                                       estimation="estimators"),
                 sensors=BIASED, controller_hook=hook)
    assert r.message == "completed"
    xs = np.array(hook.xs)
    np.testing.assert_allclose(hook.times, r.t, rtol=0, atol=1e-12)   # 126 samples
    for i, s in enumerate(STATE_NAMES):
        seen = r[f"{s}_hat"] if s in ESTIMATED else r[s]
        np.testing.assert_allclose(xs[:, i], seen, rtol=0, atol=1e-12, err_msg=s)
    # the true state is not what the hook got: the tilt estimate is off by ~0.1 degrees
    # after 1 s (the complementary filter's 0.2 rad/s crossover), the rates by the gyro's
    # noise and bias
    k = STATE_NAMES.index
    assert np.abs(xs[:, k("theta")] - r["theta"]).max() > np.radians(0.05)
    assert np.abs(xs[:, k("wy")] - r["wy"]).max() > 1e-3


def test_hook_on_estimates_must_sample_at_base_ticks():
    with pytest.raises(ValueError, match="controller_hook.rate = 300.0: must divide the base"):
        simulate("torque-step", duration=0.1, controller_hook=_Fixed([16.47, 0, 0, 0], 300.0),
                 digital=DigitalConfig(estimation="estimators", attitude_rate=0.0))
