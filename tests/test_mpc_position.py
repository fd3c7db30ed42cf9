"""The position-loop MPC over the compiled attitude PID + DOB (docs/mpc.md §1).

Checks: the closed-form unconstrained step against OSQP on the linear translational
model (1e-6 of the peak); in the fast engine (hook mode "position") the set points stay
within the tilt bound and the thrust within the rotors' collective range on a 20 m
step; the offset-free variant removes most of hover-arm's x error.  As a design
(``[mpc] scope = "position"``): small steps of the nonlinear run equal the linear
closed loop of its unconstrained law on the linearised attitude loop (1e-6 of each
peak); its margins' gain margins put a separately assembled closed loop on the unit
circle; a bad scope is one error naming the key.
"""

import math

import numpy as np
import pytest

from qarm_ctrl.design import Design
from qarm_ctrl.mpc import MPCConfig
from qarm_ctrl.mpc.position import _IXP, PositionMPC, inner_plant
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
    assert a.stats.qp_solves == 0 and b.stats.qp_solves == 300
    assert np.abs(Xa - Xb).max() <= 1e-6 * np.abs(Xb).max()


def test_set_points_within_the_bounds_on_a_large_step():
    h = PositionMPC(MPCConfig(tilt_max=math.radians(20.0)))
    sc = load_scenario("position-step").replace(reference_position=(20.0, 0.0, 5.0),
                                                duration=4.0)
    r = simulate(sc, controller="dob", controller_hook=h)
    assert not r.diverged and h.stats.tilt_active > 50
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


def _position_design(disturbance="none"):
    return Design(controller="mpc").replace("mpc.scope", "position",
                                            "mpc.disturbance", disturbance)


def _linear_reference_run(mpc, ref_dev, steps):
    """The unconstrained law (lti_law) on the linearised attitude loop (inner_plant),
    a constant position reference ``ref_dev`` (deviation from the trim) from t = 0."""
    G, law = inner_plant(mpc), mpc.lti_law()
    Ag, Bg, Cg = np.asarray(G.A), np.asarray(G.B)[:, :3], np.asarray(G.C)
    xg, xi = np.zeros(Ag.shape[0]), np.zeros(law.A_c.shape[0])
    r = np.asarray(ref_dev, float)
    X = [Cg @ xg]
    for _ in range(steps):
        dxp = Cg[_IXP] @ xg
        du = law.C_c @ xi + law.D_c @ dxp + law.D_r @ r
        xi = law.A_c @ xi + law.B_c @ dxp + law.B_r @ r
        xg = Ag @ xg + Bg @ du
        X.append(Cg @ xg)
    return np.array(X)


@pytest.mark.parametrize("disturbance", ["none", "augmented"])
def test_position_design_small_steps_match_its_linear_closed_loop(disturbance):
    # 0.1 mm steps: the engine's nonlinear run (the hook's own step: closed form,
    # filter; the compiled attitude PID + DOB) equals the LTI law's linear loop on the
    # linearised attitude loop at every sample to 1e-6 of each state's peak (measured
    # 1e-10 .. 3e-8).  The horizontal and vertical steps are separate runs: their
    # product terms (thrust deviation x tilt, tilt^2 in z) are second order and, with
    # both at 1e-5 m, reach 1e-6 of x's and 4e-6 of the angles' peaks.  (A 1 cm step
    # does not match at all: its first pitch set point, 0.0087 rad held for 10 ms,
    # makes the inner PID saturate the rotors.)
    d = _position_design(disturbance)
    mpc = d.mpc_controller()
    names = ("x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz")
    for ref, checked in (((1e-4, 1e-4, 0.0), ("x", "y", "phi", "theta", "vx", "vy")),
                         ((0.0, 0.0, 1e-4), ("z", "vz"))):
        sc = load_scenario("position-step").replace(
            reference_position=(ref[0], ref[1], 5.0 + ref[2]), duration=5.0)
        r = d.simulate(sc, output_dt=0.01, rtol=1e-10, atol=1e-13)
        assert r.meta["mpc"]["qp_solves"] == 0
        assert r.meta["controller_hook"]["mode"] == "position"
        assert not np.any(r["saturated"])
        X = _linear_reference_run(mpc, ref, 500)
        t = np.asarray(r.t)
        assert t.size == 501 and np.allclose(t, np.arange(501) * 0.01, atol=1e-9)
        for name in checked:
            nl = np.asarray(r[name]) - (5.0 if name == "z" else 0.0)
            lin = X[:, names.index(name)]
            assert np.max(np.abs(nl - lin)) <= 1e-6 * np.max(np.abs(lin)), name


def test_position_design_margins_are_the_loops_boundary():
    # Scaling the loop's channel by each reported gain margin puts an eigenvalue of the
    # closed loop assembled here (law and inner plant, not analysis._open_loop) on the
    # unit circle.
    d = _position_design()
    m = d.mpc_controller()
    lm = d.margins("theta_d")
    G, law = inner_plant(m), m.lti_law()
    Ag, Bg, Cg = np.asarray(G.A), np.asarray(G.B)[:, :3], np.asarray(G.C)[_IXP]
    assert law.A_c.shape == (0, 0)

    def radius(k):
        Dk = law.D_c.copy()
        Dk[2] *= k                          # theta_d's channel
        return np.abs(np.linalg.eigvals(Ag + Bg @ Dk @ Cg)).max()

    assert radius(1.0) < 1.0 and lm.stable
    for g in lm.gain_margin:
        assert abs(radius(g) - 1.0) < 1e-6
    assert set(d.margins()) == {"T", "phi_d", "theta_d"}
    rows = d.survey(arm_angles_deg=(-90.0,)).rows
    assert {r.point for r in rows} == {"T", "phi_d", "theta_d"}
    assert [r.pm_deg for r in rows if r.point == "theta_d"][0] == pytest.approx(
        min(lm.phase_margin), rel=1e-9)


def test_bad_scope_is_one_error_naming_the_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('controller = "mpc"\n[mpc]\nscope = "attitude"\n')
    with pytest.raises(ValueError, match=r"bad\.toml: mpc\.scope = 'attitude': must be one "
                                         r"of 'full', 'position'"):
        Design.from_toml(bad)
    with pytest.raises(ValueError, match=r"mpc\.disturbance = 'dob': not with scope"):
        Design(controller="mpc").replace("mpc.scope", "position", "mpc.disturbance", "dob")


def test_shipped_position_design_file():
    from pathlib import Path

    d = Design.from_toml(Path(__file__).resolve().parents[1] / "designs" /
                         "mpc-position-hover.toml")
    assert d.mpc.scope == "position" and d.mpc.kalman_disturbance == 1e-8
    assert Design.from_toml_string(d.to_toml()) == d
    m = d.mpc_controller()
    assert isinstance(m, PositionMPC) and m.kalman_disturbance == 1e-8
    # The scope's default intensity is written nowhere and read as the scope's.
    assert MPCConfig(scope="position").kalman_disturbance_value == 1e-8
    assert MPCConfig().kalman_disturbance_value == 1e-4
    assert "kalman_disturbance" not in MPCConfig().to_dict()


def _capped_run(fallback, n=20, steps=60):
    """A 20 m step with OSQP capped at ``n`` iterations: (set points, stats, log)."""
    h = PositionMPC(MPCConfig(max_iter=n, eps_abs=1e-4, eps_rel=1e-4, polish=False,
                              fallback=fallback, tilt_max=math.radians(20.0)),
                    osqp_settings={"check_termination": 1})
    log, solve = [], h._solver.solve

    def logged(**kw):
        r = solve(**kw)
        log.append((int(r.info.iter), r.info.status_val))
        return r

    h._solver.solve = logged
    x, U = np.zeros(6), []
    for k in range(steps):
        s = np.zeros(14)
        s[0:3], s[6:9] = x[0:3], x[3:6]
        out = h(k * 0.01, s, np.array([20.0, 0.0, 5.0, 0.0, 0.0, 0.0, 0.0]))
        du = np.array([out[0] - h.T_trim, out[1], out[2]])
        U.append(du)
        x = h.A @ x + h.B @ du
    return h, np.array(U), log


def test_capped_position_steps_are_fallbacks_within_the_bounds():
    # Every step stopped at the cap (OSQP's own count) is a fallback, including those
    # OSQP reports "solved inaccurate"; the applied thrust and set points stay within
    # their bounds on every path; fallback = "iterate" is honoured (not the law's run).
    import osqp

    inacc = osqp.SolverStatus.OSQP_SOLVED_INACCURATE
    runs = {}
    for fb in ("law", "iterate"):
        h, U, log = _capped_run(fb)
        assert sum(s == inacc for _, s in log) > 5                 # the case is exercised
        assert h.stats.fallback == h.stats.cap_hits == sum(it >= 20 for it, _ in log) == 60
        assert np.all(U >= h.u_lo - 1e-12) and np.all(U <= h.u_hi + 1e-12)
        runs[fb] = U
    assert np.abs(runs["law"] - runs["iterate"]).max() > 1e-3
