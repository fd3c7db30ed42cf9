"""The MPC in the nonlinear simulation (issue 16 item 3).

Two sampled simulations of the same closed loop: the fast engine's Python hook
(compiled DP5(4) between samples) and :func:`simulate_sampled` (RK4 at 1 ms on the
plant's prescribed-joint derivative, the mixer from ``mix``), compared at the sample
instants; the tilt limit checked on the nonlinear trajectory of a 20 m step.
"""

import math

import numpy as np
import pytest

from qarm_ctrl.mpc import MPC, MPCConfig
from qarm_ctrl.mpc.simulate import MPCHook, simulate_mpc, simulate_sampled
from qarm_ctrl.simulation.scenarios import load_scenario


@pytest.mark.parametrize("scenario, disturbance", [("hover-arm", "augmented"),
                                                   ("force-track", "dob"),
                                                   ("waypoints", "augmented")])
def test_engine_hook_equals_an_independent_sampled_run(scenario, disturbance):
    m = MPC(MPCConfig(disturbance=disturbance))
    r = simulate_mpc(scenario, m, duration=4.0)
    a = simulate_sampled(scenario, m, duration=4.0)
    assert r.meta["controller_hook"]["calls"] == 401 and r.meta["mpc"]["steps"] == 401
    # Engine histories every output_dt = 0.02 s: every other sample.
    names = ["x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "wx", "wy", "wz"]
    X = np.column_stack([r.signals[n] for n in names])
    idx = np.rint(r.t / 0.01).astype(int)
    ref = a["x"][idx, :12]
    dev = ref - a["x"][0, :12]
    peak = np.abs(dev).max(axis=0)
    err = np.abs(X - ref).max(axis=0)
    assert np.all(err <= 1e-6 * np.maximum(peak, 1e-3 * peak.max())), err / peak
    for k in ("rms_x_error", "rms_y_error", "max_abs_pitch_deg"):
        assert r.metrics[k] == pytest.approx(a["metrics"][k], rel=1e-3, abs=1e-9)


def test_tilt_limit_holds_in_the_nonlinear_run():
    m = MPC(MPCConfig(tilt_max=math.radians(20.0)))
    sc = load_scenario("position-step").replace(reference_position=(20.0, 0.0, 5.0),
                                                duration=6.0)
    r = simulate_mpc(sc, m)
    pitch = np.degrees(np.abs(r.signals["theta"]).max())
    assert 19.0 < pitch <= 20.0 * (1 + 5e-3)             # reached, and held
    st = r.meta["mpc"]
    assert st["tilt_active"] > 20 and st["fallback"] == 0 and st["qp_solves"] > 0
    assert not r.diverged


def test_hook_contract():
    m = MPC(MPCConfig(sample_time=0.02))
    h = MPCHook(m)
    assert h.rate == pytest.approx(50.0) and h.mode == "cascade"
    x = np.zeros(14)
    x[:12] = m.x_trim
    x[12] = m.config.q1
    u = h(0.0, x, np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(u, m.model.u_trim, atol=1e-9)
    with pytest.raises(ValueError, match="substeps"):
        simulate_sampled("hover-arm", m, duration=0.1, substeps=0)
    with pytest.raises(ValueError, match=r"\[contact\] table, not modelled here"):
        simulate_sampled("contact-push", m, duration=0.1)
