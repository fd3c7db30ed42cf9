"""Offset-free MPC (issue 16 item 2): the disturbance-augmented Kalman filter and the
MPC fed by the paper's disturbance observer, against plain MPC.

The truth is the injected disturbance: a constant end-effector force and body torque in
the linear plant (:func:`~qarm_ctrl.mpc.analysis.discrete_plant`).  The estimates are
compared with that force and torque mapped through the *continuous* linearisation
(python-control's ``linearize_hover``), not through the estimator's own matrices.
"""

import numpy as np
import pytest

from qarm_ctrl.linear.linearize import linearize_hover
from qarm_ctrl.mpc import MPC, MPCConfig, simulate_linear
from qarm_ctrl.mpc.model import STATES

FORCE, TORQUE = (0.8, -0.4, 0.5), (0.03, -0.02, 0.01)
TRACKED = [STATES.index(k) for k in ("x", "y", "z", "psi")]


@pytest.fixture(scope="module")
def runs():
    out = {}
    for d in ("none", "augmented", "dob"):
        m = MPC(MPCConfig(disturbance=d))
        # 150 s: the paper's yaw observer is slow (g_3 = 0.1 rad/s, Table 3).
        out[d] = (m, simulate_linear(m, 15000, force=FORCE, torque=TORQUE, law="lti"))
    return out


def test_plain_mpc_keeps_an_offset(runs):
    m, r = runs["none"]
    assert np.abs(r["x"][-1, TRACKED]).max() > 0.05          # metres: the known weakness


@pytest.mark.parametrize("d", ["augmented", "dob"])
def test_offset_free_variants_remove_it(runs, d):
    m, r = runs[d]
    assert np.abs(r["x"][-1, TRACKED]).max() < 1e-6
    assert np.all(np.isfinite(r["x"]))


def test_estimates_explain_the_injected_disturbance():
    # The accelerations the estimate stands for (through the continuous model's
    # channels) equal those of the injected force and torque: rows vx..wz of
    # B_c [fe; tau] of python-control's linearisation.
    lin = linearize_hover(q1=MPCConfig().q1)
    B = np.asarray(lin.B)
    cols = [lin.input_labels.index(k) for k in ("fe_x", "fe_y", "fe_z", "tau_x", "tau_y",
                                                 "tau_z")]
    rows = [STATES.index(k) for k in ("vx", "vy", "vz", "wx", "wy", "wz")]
    acc = B[np.ix_(rows, cols)] @ np.concatenate([FORCE, TORQUE])
    for d in ("augmented", "dob"):
        m = MPC(MPCConfig(disturbance=d))
        simulate_linear(m, 1500, force=FORCE, torque=TORQUE)          # the QP, every step
        dh = m.last_info["d_hat"]
        if d == "augmented":                       # six accelerations
            implied = dh
            check = slice(0, 6)
        else:                                      # 3 accelerations, 3 torques (the DOB's)
            implied = np.concatenate([np.eye(3), B[np.ix_(rows[:3], cols[3:])]], axis=1) @ dh
            implied = np.concatenate([implied, B[np.ix_(rows[3:], cols[3:])] @ dh[3:]])
            check = slice(0, 5)     # yaw's observer (g_3 = 0.1 rad/s) is still converging
        np.testing.assert_allclose(implied[check], acc[check], rtol=1e-5, atol=1e-9)
