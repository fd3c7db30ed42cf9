"""The MPC's QP, its unconstrained LTI law and that law's margins (issue 16 item 1).

Independent checks: the QP's closed loop against the LTI law's (the DARE's ``K``, a
different computation from OSQP's iterations) on the same discrete plant, 1e-6 of the
peak; the margins of :func:`allmargin` against the eigenvalues of the closed loop with
the loop gain scaled by each gain margin (a pole on the unit circle, 1e-6); the limits
checked on the simulated trajectory, not on the QP's own prediction.
"""

import math

import numpy as np
import pytest

from qarm_ctrl.mpc import MPC, MPCConfig, loop_at, margins, simulate_linear
from qarm_ctrl.mpc.analysis import POINTS, _open_loop, closed_loop_matrix
from qarm_ctrl.mpc.model import STATES

REF = dict(position=(0.1, 0.05, -0.05), psi=0.02)


@pytest.fixture(scope="module")
def mpc():
    return MPC(MPCConfig())


def test_undetectable_state_weight_is_refused():
    # No weight on x and vx: the x double integrator is undetectable, the DARE's
    # closed loop does not stabilise it.
    Q = list(MPCConfig().Q_matrix.diagonal())
    Q[STATES.index("x")] = Q[STATES.index("vx")] = 0.0
    with pytest.raises(ValueError, match=r"MPCConfig\.Q"):
        MPC(MPCConfig(Q=Q))


def test_at_the_target_the_mpc_holds_the_trim(mpc):
    mpc.reset()
    u = mpc.step(mpc.x_trim, position=(0.0, 0.0, 0.0))
    np.testing.assert_allclose(u, mpc.model.u_trim, atol=1e-9)


@pytest.mark.parametrize("disturbance", ["none", "augmented", "dob"])
def test_small_step_qp_equals_its_lti_law(disturbance):
    m = MPC(MPCConfig(disturbance=disturbance, shortcut=False))    # OSQP at every step
    a = simulate_linear(m, 300, **REF)
    b = simulate_linear(m, 300, **REF, law="lti")
    dx = a["x"] - a["x"][0]
    peak = np.abs(dx).max(axis=0)
    assert peak[STATES.index("x")] > 0.09              # the step was made
    err = np.abs(a["x"] - b["x"]).max(axis=0)
    assert np.all(err <= 1e-6 * np.maximum(peak, peak.max() * 1e-3)), err / peak
    du = np.abs(a["u"] - b["u"]).max()
    assert du <= 1e-6 * np.abs(b["u"] - m.model.u_trim).max()
    s = a["stats"]
    assert s["soft"] == s["fallback"] == s["tilt_active"] == s["rotor_active"] == 0
    assert s["qp_solves"] == 300


@pytest.mark.parametrize("case", ["velocity", "tilt"])
def test_closed_form_shortcut_equals_osqp(case):
    # The unconstrained solution in closed form (Riccati recursion of the tracking
    # term) against OSQP's, with a velocity reference; and on a step where the tilt
    # limit binds (then the shortcut hands over to OSQP and must not change a thing).
    from qarm_ctrl.mpc.analysis import discrete_plant

    runs = []
    for shortcut in (True, False):
        m = MPC(MPCConfig(shortcut=shortcut, disturbance="augmented"))
        G = discrete_plant(m)
        A, B = np.asarray(G.A), np.asarray(G.B)
        x, X = np.zeros(12), []
        for k in range(250):
            if case == "velocity":
                ref = dict(position=(0.0, 0.1 * k * 0.01, 0.0), velocity=(0.0, 0.1, 0.0))
            else:
                ref = dict(position=(20.0, 0.0, 0.0))
            du = m.step(x + m.x_trim, **ref) - m.model.u_trim
            x = A @ x + B @ np.concatenate([du, [0.5, 0, 0, 0.01, 0, 0]])
            X.append(x.copy())
        runs.append((np.array(X), m.stats.to_dict()))
    (Xa, sa), (Xb, sb) = runs
    # Unconstrained: both exact (1e-6).  With the tilt limit binding both runs solve
    # with OSQP, from different warm starts: equal to OSQP's accuracy (eps 1e-5, its
    # polishing when the active set is guessed right): 1e-3 of each state's peak.
    tol = 1e-6 if case == "velocity" else 1e-3
    assert np.all(np.abs(Xa - Xb).max(axis=0) <= tol * np.abs(Xb).max(axis=0) + 1e-12)
    assert sb["qp_solves"] == 250
    if case == "velocity":
        assert sa["qp_solves"] == 0
    else:
        assert 0 < sa["qp_solves"] < 250 and sa["tilt_active"] == sb["tilt_active"] > 0


@pytest.mark.parametrize("disturbance", ["none", "augmented"])
def test_margins_agree_with_the_closed_loop_eigenvalues(disturbance):
    m = MPC(MPCConfig(disturbance=disturbance))
    A, B, C = _open_loop(m)
    rho = np.abs(np.linalg.eigvals(closed_loop_matrix(m))).max()
    assert rho < 1.0
    res = margins(m)
    for i, pt in enumerate(POINTS):
        lm = res[pt]
        assert lm.stable and lm.unstable_closed_loop_poles == 0
        assert loop_at(m, pt).dt == m.config.sample_time
        assert lm.gain_margin.size >= 1
        for gm in lm.gain_margin:
            k = np.ones(4)
            k[i] = gm
            r = np.abs(np.linalg.eigvals(A + B @ np.diag(k) @ C)).max()
            assert r == pytest.approx(1.0, abs=1e-6), (pt, gm, r)
        assert 0.3 < lm.disk_margin < 2.5 and min(lm.phase_margin) > 30.0


def test_large_step_keeps_the_tilt_limit():
    # A 20 m step in x: the unconstrained law tilts far beyond 30 deg; the QP keeps the
    # simulated pitch within the limit (soft: to 1e-3 of it) and counts the activity.
    m = MPC(MPCConfig(tilt_max=math.radians(30.0)))
    ref = dict(position=(20.0, 0.0, 0.0))
    a = simulate_linear(m, 400, **ref)
    b = simulate_linear(m, 400, **ref, law="lti")
    ith = STATES.index("theta")
    assert np.abs(b["x"][:, ith]).max() > math.radians(45.0)
    assert np.abs(a["x"][:, ith]).max() <= math.radians(30.0) * (1 + 1e-3)
    assert a["stats"]["tilt_active"] > 10 and a["stats"]["fallback"] == 0


def test_climb_keeps_the_rotor_speeds():
    # A 10 m climb: full thrust, every rotor at omega_max while the QP asks; the speeds
    # of the applied wrench (the mixer's inverse allocation, unsaturated) stay inside.
    from qarm_ctrl.controller.mixer import mix

    m = MPC(MPCConfig())
    zsign = -1.0 if m.model.B[STATES.index("z"), 0] < 0 else 1.0   # z up or down
    a = simulate_linear(m, 200, position=(0.0, 0.0, 10.0 * zsign))
    w = np.array([mix(u, m.params, saturate=False).omega for u in a["u"]])
    lo, hi = m.omega_limits
    assert w.max() <= hi * (1 + 1e-5) and w.min() >= lo - 1e-6
    assert w.max() >= hi * (1 - 1e-3)                      # the limit was reached
    assert a["stats"]["rotor_active"] > 5 and a["stats"]["fallback"] == 0


def test_unsolved_qp_falls_back_and_is_counted():
    m = MPC(MPCConfig(max_iter=1))
    a = simulate_linear(m, 20, position=(5.0, 0.0, 0.0))
    assert a["stats"]["fallback"] == 20
    assert np.all(np.isfinite(a["u"]))
    from qarm_ctrl.controller.mixer import mix
    w = np.array([mix(u, m.params, saturate=False).omega for u in a["u"]])
    assert w.max() <= m.omega_limits[1] * (1 + 1e-9)


def test_warm_start_cuts_the_iterations(mpc):
    mpc.reset()
    its = []
    x = mpc.x_trim.copy()
    x[STATES.index("x")] = -0.05
    for _ in range(5):
        mpc.step(x, position=(0.0, 0.0, 0.0))
        its.append(mpc.last_info["iterations"])
    assert its[-1] <= its[0]


def test_a_cap_hit_is_a_counted_fallback_and_the_rotor_limits_hold():
    # OSQP 1.1.3 reports "solved inaccurate" when it stops at max_iter with residuals
    # within 10 eps: such a step must be a fallback (counted from OSQP's own log: every
    # step stopped at the cap without "solved", or not solved at all), and the applied
    # rotor speeds (the mixer's unsaturated inverse) never beyond their limits.
    import osqp

    from qarm_ctrl.controller.mixer import mix

    n = 50
    m = MPC(MPCConfig(max_iter=n, eps_abs=1e-4, eps_rel=1e-4, polish=False,
                      tilt_max=math.radians(30.0)), osqp_settings={"check_termination": 1})
    a = simulate_linear(m, 80, position=(20.0, 0.0, 0.0))
    ok, inacc = osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE
    log = [(it, s) for (_, it, *_r, s) in m.qp_log]
    st = a["stats"]
    assert sum(it >= n and s == inacc for it, s in log) > 10     # the case is exercised
    assert st["fallback"] == sum(s != ok and (it >= n or s != inacc) for it, s in log)
    assert st["cap_hits"] == sum(it >= n for it, _ in log)
    assert st["inaccurate"] == sum(s == inacc for _, s in log)
    w2 = np.array([mix(u, m.params, saturate=False).omega for u in a["u"]]) ** 2
    lo, hi = np.array(m.omega_limits) ** 2
    assert w2.max() <= hi * (1 + 1e-12) and w2.min() >= lo - 1e-12 * hi


def test_solved_steps_keep_the_rotor_limits_exactly():
    # A solved step at eps 1e-4 exceeds the box by about eps (1.1e-5 of omega_max^2
    # here before the projection): the applied speeds are projected onto the limits.
    from qarm_ctrl.controller.mixer import mix

    m = MPC(MPCConfig(eps_abs=1e-4, eps_rel=1e-4, polish=False))
    zsign = -1.0 if m.model.B[STATES.index("z"), 0] < 0 else 1.0
    a = simulate_linear(m, 60, position=(0.0, 0.0, 10.0 * zsign))
    w2 = np.array([mix(u, m.params, saturate=False).omega for u in a["u"]]) ** 2
    hi = m.omega_limits[1] ** 2
    assert a["stats"]["rotor_active"] > 5 and w2.max() <= hi * (1 + 1e-12)
    assert w2.max() >= hi * (1 - 1e-9)                     # on the limit, not inside it
