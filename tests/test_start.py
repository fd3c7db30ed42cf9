"""How the controllers start (docs/assumptions.md §23): cold (the paper's setting, the
default) or bumpless (integrators at the trim, the other states at rest)."""

import numpy as np
import pytest

from qarm_ctrl.controller.blocks import paper_controller
from qarm_ctrl.controller.start import bumpless_states
from qarm_ctrl.simulation import load_scenario, simulate

STILL = {"disturbance.torque": [0.0, 0.0, 0.0]}      # torque-step without its step


def _rows_at_rest(sys, x, u):
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    moving = ~np.all(A == 0.0, axis=1)
    return (A @ x + B @ u)[moving]


def test_bumpless_states_are_at_rest_and_hold_the_trim():
    # Arm level (q1 = 0): hovering needs a pitch torque (the link's weight on its lever).
    ctrl = paper_controller(variant="dob")
    sc = load_scenario("torque-step").with_overrides({**STILL, "arm.q1": 0.0})
    x0 = sc.initial_state()
    start = bumpless_states(ctrl, x0, {"z_ref": 5.0})
    inner = ctrl.inner
    u = np.array([{"phi": 0.0, "theta": 0.0}.get(n, 0.0) for n in inner.input_labels])
    # Every filter and observer state at rest for its t = 0 input ...
    np.testing.assert_allclose(_rows_at_rest(inner, start[inner.name], u), 0.0, atol=1e-12)
    # ... and the torque command is the trim's (independent: the Kane model's statics).
    from qarm_ctrl.linear.trim import trim_arrays

    tau = np.asarray(inner.C) @ start[inner.name] + np.asarray(inner.D) @ u
    np.testing.assert_allclose(tau, trim_arrays(ctrl.params, q1=0.0)[1][1:4], atol=1e-12)
    assert abs(tau[1]) > 0.1


@pytest.mark.parametrize("controller", ["baseline", "dob"])
def test_a_bumpless_start_in_hover_does_not_move(controller):
    kw = dict(controller=controller, duration=2.0)
    over = {**STILL, "arm.q1": 0.0}
    warm = simulate("torque-step", overrides={**over, "start": "bumpless"}, **kw)
    cold = simulate("torque-step", overrides=over, **kw)
    assert warm.meta["start"] == "bumpless" and cold.meta["start"] == "cold"
    assert np.max(np.abs(warm["theta"])) < 1e-9 and np.max(np.abs(warm["x"])) < 1e-9
    assert np.max(np.abs(cold["theta"])) > 1e-3          # the cold integrator must wind up


def test_python_control_engine_starts_bumpless_too():
    kw = dict(controller="dob", duration=0.3, overrides={**STILL, "arm.q1": 0.0,
                                                         "start": "bumpless"})
    ref = simulate("torque-step", engine="python-control", **kw)
    assert np.max(np.abs(ref["theta"])) < 1e-9


def test_force_track_kick_is_a_choice():
    kw = dict(controller="baseline", duration=2.0)
    cold = simulate("force-track", **kw)
    warm = simulate("force-track", overrides={"start": "bumpless"}, **kw)
    assert cold.metrics["peak_torque"] > 30.0 and cold.metrics["saturation_time"] > 0.005
    assert warm.metrics["peak_torque"] < 1.0 and warm.metrics["saturation_time"] == 0.0
    # From the arm hanging in hover at its reference both starts are the same run (the
    # trim's round-off, 3e-17 N m, is the only difference).
    hover = dict(controller="dob", duration=5.0)
    a = simulate("hover-arm", **hover)
    b = simulate("hover-arm", overrides={"start": "bumpless"}, **hover)
    np.testing.assert_allclose(b["theta"], a["theta"], rtol=0, atol=1e-15)
    for key in ("rms_x_error", "max_abs_pitch_deg", "rms_torque"):
        assert b.metrics[key] == pytest.approx(a.metrics[key], rel=1e-9)


def test_start_is_validated():
    with pytest.raises(ValueError, match=r"start = 'warm': must be one of 'cold', 'bumpless'"):
        load_scenario("hover-arm").with_overrides({"start": "warm"})
    assert load_scenario("hover-arm").start == "cold"
    sc = load_scenario("hover-arm").with_overrides({"start": "bumpless"})
    assert type(sc).from_dict(sc.to_dict()).start == "bumpless"
