"""The position-loop MPC over the compiled attitude PID + DOB (docs/mpc.md §1).

Checks: the closed-form unconstrained step against OSQP on the linear translational
model (1e-6 of the peak); in the fast engine (hook mode "position") the set points stay
within the tilt bound and the thrust within the rotors' collective range on a 20 m
step; the offset-free variant removes most of hover-arm's x error.
"""

import math

import numpy as np
import pytest

from qarm_ctrl.mpc import MPCConfig
from qarm_ctrl.mpc.position import PositionMPC
from qarm_ctrl.simulation import simulate
from qarm_ctrl.simulation.scenarios import load_scenario


def _linear_run(h, steps=300):
    x = np.zeros(6)
    X = []
    for k in range(steps):
        t = k * 0.01
        ref = np.array([0.05, 0.1 * t, 0.02, 0.0, 0.1, 0.0, 0.0])
        s = np.zeros(14)
        s[0:3], s[6:9] = x[0:3], x[3:6]
        out = h(t, s, ref)
        du = np.array([out[0] - h.T_trim, out[1], out[2]])
        x = h.A @ x + h.B @ du
        X.append(x.copy())
    return np.array(X)


def test_shortcut_equals_osqp_on_the_linear_model():
    a = PositionMPC(MPCConfig(disturbance="augmented"))
    b = PositionMPC(MPCConfig(disturbance="augmented", shortcut=False))
    Xa, Xb = _linear_run(a), _linear_run(b)
    assert a.stats["qp_solves"] == 0 and b.stats["qp_solves"] == 300
    assert np.abs(Xa - Xb).max() <= 1e-6 * np.abs(Xb).max()


def test_set_points_within_the_bounds_on_a_large_step():
    h = PositionMPC(MPCConfig(tilt_max=math.radians(20.0)))
    sc = load_scenario("position-step").replace(reference_position=(20.0, 0.0, 5.0),
                                                duration=4.0)
    r = simulate(sc, controller="dob", controller_hook=h)
    assert not r.diverged and h.stats["bound_active"] > 50
    tilt = max(np.abs(r.signals["theta_d"]).max(), np.abs(r.signals["phi_d"]).max())
    assert math.radians(19.9) < tilt <= math.radians(20.0) * (1 + 1e-6)
    T = r.signals["T_cmd"]
    assert T.min() >= h.T_limits[0] - 1e-6 and T.max() <= h.T_limits[1] + 1e-6


def test_offset_free_position_mpc_in_hover_arm():
    res = {}
    for d in ("none", "augmented"):
        h = PositionMPC(MPCConfig(disturbance=d))
        r = simulate("hover-arm", controller="dob", controller_hook=h, duration=20.0)
        assert not r.diverged
        res[d] = r.metrics["rms_x_error"]
    assert res["augmented"] < res["none"] / 5


def test_dob_variant_is_refused():
    with pytest.raises(ValueError, match=r"MPCConfig\.disturbance"):
        PositionMPC(MPCConfig(disturbance="dob"))
