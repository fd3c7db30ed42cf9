"""The MPC as a controller variant of a Design (issue 16, part 2, item 1).

``Design(controller="mpc")``: the ``[mpc]`` table in the design file, dotted keys,
bad input naming the key; ``margins`` / ``survey`` of the unconstrained law over the arm
range checked against an independent assembly of the loop; ``simulate`` checked against
the independent sampled simulation.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from qarm_ctrl.design import Design
from qarm_ctrl.mpc import MPCConfig
from qarm_ctrl.mpc.analysis import discrete_plant, lti_system
from qarm_ctrl.mpc.simulate import simulate_sampled

ROOT = Path(__file__).resolve().parents[1]


def test_mpc_design_file_round_trip_and_keys():
    d = Design.from_toml(ROOT / "designs" / "mpc-hover.toml")
    assert d.controller == "mpc" and d.mpc.horizon == 20 and not d.is_paper()
    assert Design.from_toml_string(d.to_toml()) == d
    e = d.replace("mpc.disturbance", "augmented", "mpc.Q", [1.0] * 12)
    assert e.get("mpc.disturbance") == "augmented" and e.mpc.Q[0][0] == 1.0
    assert e.source_of("mpc.disturbance") == "Design.replace()"
    assert Design.from_toml_string(e.to_toml()) == e
    # The table is kept, not used, by a PID design (a campaign switches the variant).
    pid = e.replace(controller="dob")
    assert pid.mpc == e.mpc and "[mpc]" in pid.to_toml()
    assert "[mpc]" not in Design.paper("hover").to_toml()
    with pytest.raises(ValueError, match="controller_blocks.* PID controllers only"):
        d.controller_blocks()


@pytest.mark.parametrize("text, match", [
    ("[mpc]\nhorizon = 0\n", r"bad\.toml: mpc\.horizon = 0: must be an integer >= 1"),
    ("[mpc]\nR = [1.0, 1.0, 1.0, 0.0]\n", r"bad\.toml: mpc\.R: must be positive definite"),
    ("[mpc]\nomega_max = 300.0\n", r"bad\.toml: mpc\.omega_max: .*exclude the hover trim"),
    ("[mpc]\nhorizn = 3\n", r"bad\.toml: unknown key 'mpc\.horizn' \(did you mean "
                            r"'mpc\.horizon'"),
    ("[mpc]\ntilt_max = 0.0\n", r"bad\.toml: mpc\.tilt_max = 0\.0: must be in \(0, pi/2\)"),
])
def test_bad_mpc_table_names_the_key(tmp_path, text, match):
    bad = tmp_path / "bad.toml"
    bad.write_text('controller = "mpc"\n' + text)
    with pytest.raises(ValueError, match=match):
        Design.from_toml(bad)


def test_bad_controller_lists_mpc():
    with pytest.raises(ValueError, match="Design.controller = 'lqr'.*dob\\+feedforward, mpc"):
        Design(controller="lqr")


@pytest.mark.parametrize("point", ["tau_x", "T"])
def test_survey_margins_away_from_the_design_angle_are_the_loops_boundary(point):
    # The law is designed with the arm hanging; the plant at q1 = 0 (arm level) is a
    # different linearisation.  Independent of loop_at: the closed loop assembled here
    # from the plant and the law with the channel's gain scaled by the reported gain
    # margins (increase and reduction) has an eigenvalue on the unit circle (1e-6).
    d = Design(controller="mpc", arm_angles_deg=(0.0,))
    row = next(r for r in d.survey(points=[point]) if r.point == point)
    assert row.stable
    mpc = d.mpc_controller()
    G, K = discrete_plant(mpc, q1=0.0), lti_system(mpc)
    Ag, Bg, Cg = np.asarray(G.A), np.asarray(G.B)[:, :4], np.asarray(G.C)
    Ak, Bk, Ck, Dk = (np.asarray(K.A), np.asarray(K.B)[:, :12], np.asarray(K.C),
                      np.asarray(K.D)[:, :12])
    i = ["T", "tau_x", "tau_y", "tau_z"].index(point)

    def radius(k):
        S = np.eye(4)
        S[i, i] = k
        A = np.block([[Ag + Bg @ S @ Dk @ Cg, Bg @ S @ Ck], [Bk @ Cg, Ak]])
        return np.abs(np.linalg.eigvals(A)).max()

    assert radius(1.0) < 1.0
    lm = row.margins
    gms = [g for g in np.atleast_1d(lm.gain_margin) if np.isfinite(g) and g > 0]
    assert gms, "no finite gain margin"
    for g in gms:
        assert radius(g) == pytest.approx(1.0, abs=1e-6)
    # The design's margins at that angle are the survey's (the same one law).
    assert d.margins(point, q1=0.0).phase_margin == pytest.approx(lm.phase_margin)
    # and differ from the hanging arm's (the plant really moved).
    assert d.margins(point).phase_margin[0] != pytest.approx(lm.phase_margin[0], rel=1e-3)


def test_design_simulate_runs_the_mpc_equal_to_the_independent_run():
    d = Design(controller="mpc", mpc=MPCConfig(disturbance="augmented"))
    r = d.simulate("hover-arm", duration=2.0)
    assert r.controller == "mpc" and r.meta["mpc"]["steps"] == 201
    assert r.meta["mpc"]["config"]["disturbance"] == "augmented"
    a = simulate_sampled("hover-arm", d.mpc_controller(), duration=2.0)
    idx = np.rint(r.t / 0.01).astype(int)
    x = np.column_stack([r.signals[n] for n in ("x", "theta", "vx")])
    ref = a["x"][idx][:, [0, 4, 6]]
    peak = np.abs(ref - a["x"][0, [0, 4, 6]]).max(axis=0)
    assert np.all(np.abs(x - ref).max(axis=0) <= 1e-6 * peak)
    # The PID on the same design is the paper's controller, not the MPC.
    assert "mpc" not in d.simulate("hover-arm", duration=0.5, controller="dob").meta


def test_design_simulate_sample_time_sets_the_mpc_rate():
    d = Design(controller="mpc")
    r = d.simulate("hover-arm", duration=0.5, sample_time=0.005, computation_delay=True)
    assert r.meta["mpc"]["config"]["sample_time"] == 0.005
    assert r.meta["mpc"]["steps"] == 101
    assert r.meta["controller_hook"]["calls"] == 101
    assert math.isfinite(r.metrics["rms_x_error"])


def test_an_mpc_design_takes_only_digital_estimation():
    """The MPC's rate is mpc.sample_time: a [digital] rate on an MPC design is one error
    naming the key, not silently ignored; digital.estimation is taken (the MPC reads the
    estimates, docs/mpc.md §12), and then its linear analysis (of the law on the true
    state) is refused, naming the setting."""
    from qarm_ctrl.design import Design

    d = Design.paper("hover")
    with pytest.raises(ValueError, match=r"digital\.attitude_rate = 500\.0: an MPC design "
                                         r".* only digital\.estimation .* mpc\.sample_time"):
        d.replace("digital.attitude_rate", 500.0).replace(controller="mpc")
    e = d.replace("digital.estimation", "estimators").replace(controller="mpc")
    assert e.digital.uses_estimators
    for call in (lambda: e.margins("T"), lambda: e.survey(), lambda: e.loop("T"),
                 lambda: e.sensitivity("T"), lambda: e.closed_loop()):
        with pytest.raises(ValueError, match=r"digital\.estimation = 'estimators': the "
                                             r"MPC's linear loop with the estimators is not"):
            call()


@pytest.mark.parametrize("scope, point", [("full", "tau_y"), ("full", "T"),
                                          ("position", "phi_d")])
def test_mpc_sensitivity_is_one_plus_the_closed_loop(scope, point):
    # S = u_p / d at the point = 1 + (u_c / d) of the closed loop with every point
    # closed (Design.closed_loop, python-control's frequency response), independent of
    # the loop-at-a-time L the sensitivity is computed from; T = 1 - S; PS = y / d.
    import control

    d = Design(controller="mpc").replace("mpc.scope", scope, "mpc.disturbance",
                                         "augmented")
    s = d.sensitivity(point)
    assert s.stable and s.controller == "mpc" and s.omega.max() < math.pi / 0.01
    assert s.dt == 0.01 and s.definition == "sampled"
    cl = d.closed_loop()
    w = s.omega[::7]
    G = control.frequency_response(cl[[point, s.output], f"{point}_dis"], w)
    Gc = np.asarray(G.complex).reshape(2, -1)
    np.testing.assert_allclose(s.S[::7], 1.0 + Gc[0], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(s.T[::7], -Gc[0], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(s.PS[::7], Gc[1], rtol=1e-7, atol=1e-12)
    assert s.Ms >= np.abs(s.S).max() - 1e-12 and s.Mt >= np.abs(s.T).max() - 1e-12
    with pytest.raises(ValueError, match="point = 'ax'"):
        d.sensitivity("ax")


def _reference_loop(mpc, point):
    """``(P, K, L)``: python-control's loop of the whole-cascade MPC assembled here from
    ``discrete_plant`` and ``lti_system`` (``u = K y``), broken at the input ``point``
    with the other three inputs closed: ``S = 1 / (1 + L)``."""
    import control

    P, K = discrete_plant(mpc)[:, :4], lti_system(mpc)[:, :12]
    j = P.input_labels.index(point)
    E = np.eye(4)
    E[j, j] = 0.0
    others = control.feedback(P, control.ss([], [], [], E, dt=P.dt) * K, sign=1)
    return P, K, -(K[j, :] * others[:, j])


def _fr(sys, w):
    import control

    return np.asarray(control.frequency_response(sys, w).complex).ravel()


@pytest.mark.parametrize("point", ["tau_y", "T"])
def test_mpc_sensitivity_against_the_loop_assembled_here(point):
    # S, PS and M_s against the loop broken at the point, built here with
    # python-control's feedback (not the analysis's _open_loop): S = 1/(1 + L) to 1e-9,
    # PS = y/d of feedback(P, K) to 1e-9 of its peak, M_s >= sup |S| on 20001 frequencies
    # up to the Nyquist frequency and within 1e-6 of it (measured 1.7e-8 at tau_y).
    import control

    d = Design(controller="mpc").replace("mpc.disturbance", "augmented")
    s = d.sensitivity(point)
    P, K, L = _reference_loop(d.mpc_controller(), point)
    j, y = P.input_labels.index(point), P.output_labels.index(s.output)
    np.testing.assert_allclose(s.S, 1.0 / (1.0 + _fr(L, s.omega)), rtol=1e-9, atol=1e-12)
    PS = _fr(control.feedback(P, K, sign=1)[y, j], s.omega)
    assert np.abs(s.PS - PS).max() <= 1e-9 * np.abs(PS).max()
    sup = np.abs(1.0 / (1.0 + _fr(L, np.linspace(1e-3, math.pi / P.dt, 20001)))).max()
    assert sup - 1e-12 <= s.Ms <= sup * (1 + 1e-6)


def test_the_mpc_reads_the_estimates():
    """With digital.estimation = "estimators" the MPC flies on the estimators' output:
    a fresh MPC replayed on the recorded estimates at the sample instants gives the
    recorded wrench commands (1e-9), replayed on the true state it does not (the
    realistic sensors' biases and noise: > 1e-3 N m)."""
    from qarm_ctrl.mpc.model import STATES

    d = Design.from_toml(ROOT / "designs" / "mpc-realistic-hover.toml")
    assert d.digital.uses_estimators and d.params.tau_m > 0
    r = d.simulate("realistic-hover", duration=1.0, output_dt=0.01)
    assert r.meta["controller_hook"]["reads"] == "estimates" and not r.diverged
    cmd = np.column_stack([r[k] for k in ("T_cmd", "tau_x_cmd", "tau_y_cmd", "tau_z_cmd")])
    runs = {}
    for label, names in (("estimates", [f"{s}_hat" for s in STATES]), ("truth", STATES)):
        x = np.column_stack([r[s] for s in names])
        mpc = d.mpc_controller()
        runs[label] = np.array([mpc.step(xk, position=(0.0, 0.0, 5.0)) for xk in x])
    scale = np.abs(cmd - cmd[0]).max(axis=0)
    assert np.all(np.abs(runs["estimates"] - cmd).max(axis=0) <= 1e-9 * np.maximum(scale, 1))
    assert np.abs(runs["truth"][:, 1:] - cmd[:, 1:]).max() > 1e-3


def test_mpc_robustness_map_against_its_definitions():
    # The map's nominal row against the loop broken at the point, assembled here
    # (python-control's feedback): at the crossover wc = PM / DM |L| = 1 and
    # arg L = PM - 180 deg (1e-9), the point's gain scaled by the upper gain margin puts
    # a closed-loop pole on the unit circle (1e-9); one sample of delay
    # takes exactly one sample time off the delay margin (the same crossover, L z^-1);
    # its spectral radius is that of python-control's positive feedback of the scaled
    # plant (discrete_plant) and the law (lti_system), assembled here; an inertia that is
    # no rigid body's is a NaN row.
    import control

    d = Design(controller="mpc").replace("mpc.disturbance", "augmented")
    m = d.robustness_map("pitch", ratios=(0.5, 1.0, 1.6))
    assert list(m.valid) == [False, True, True] and not m.stable[0].any()
    assert np.all(np.isnan(m.phase_margin[0]))
    P, K, L = _reference_loop(d.mpc_controller(), "tau_y")
    pm, dm, gu = m.phase_margin[1, 0], m.delay_margin[1, 0], m.gain_margin_upper[1, 0]
    Lc = _fr(L, [math.radians(pm) / dm])[0]
    assert abs(Lc) == pytest.approx(1.0, abs=1e-9)
    assert math.degrees(np.angle(Lc)) + 180.0 == pytest.approx(pm, abs=1e-9)
    Kg = np.eye(4)
    Kg[P.input_labels.index("tau_y")] *= gu
    cl = control.feedback(P, control.ss([], [], [], Kg, dt=P.dt) * K, sign=1)
    assert np.abs(cl.poles()).max() == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(m.delay_margin[1:, 0] - m.delay_margin[1:, 1], 0.01,
                               atol=1e-9)
    mpc = d.mpc_controller()
    K = lti_system(mpc)[:, :12]
    for i in (1, 2):
        p = mpc.params.replace(I_y=m.ratios[i] * mpc.params.I_y)
        cl = control.feedback(discrete_plant(mpc, params=p)[:, :4], K, sign=1)
        rho = np.abs(cl.poles()).max()
        assert m.spectral_radius[i, 0] == pytest.approx(rho, abs=1e-9)
        assert m.stable[i, 0] == (rho < 1 - 1e-9)
    assert m.stable_ratios(0) == (1.0, 1.6)
    with pytest.raises(ValueError, match="axis = 'yaw'"):
        d.replace("mpc.scope", "position", "mpc.kalman_disturbance", 1e-8).robustness_map(
            "yaw")
