"""Sensitivity of a sampled design on its sampled loop (issue 12): S(e^{jwT}) up to the
Nyquist frequency, against the discrete loop built here from python-control's
``sample_system`` (ZOH) of the continuous pieces, connected by python-control's own
``interconnect`` (1e-8); the labels of the multi-rate and periodic cases."""

import math

import control
import numpy as np
import pytest

from qarm_ctrl.analysis.sensitivity import loop_sensitivities
from qarm_ctrl.controller.blocks import paper_controller
from qarm_ctrl.controller.loops import ANALYSIS_POINTS, sampled_loop
from qarm_ctrl.controller.wiring import controller_side
from qarm_ctrl.design import Design
from qarm_ctrl.linear.linearize import linearize_hover
from qarm_ctrl.params import QuadArmParams, gains_preset

Q1 = -math.pi / 2
RATE = 500.0
COMMANDS = {"ax_d": "ax", "ay_d": "ay", "az_d": "az", "T_cmd": "T", "tau_x_cmd": "tau_x",
            "tau_y_cmd": "tau_y", "tau_z_cmd": "tau_z"}


def _relabel(sys, outputs):
    outs = [outputs.get(y, y) for y in sys.output_labels]
    return control.ss(sys.A, sys.B, sys.C, sys.D, sys.dt, inputs=list(sys.input_labels),
                      outputs=outs, name=sys.name)


def _sampled_pieces_loop(controller: str, command: str, plant_side: str, output: str):
    """The loop opened at ``command``: the plant, the position PID and the attitude PID +
    observer each sampled with a ZOH at 2 ms by python-control, the static attitude-command
    law, connected by name; input ``plant_side``, outputs ``command`` and ``output``."""
    p = QuadArmParams()
    T = 1.0 / RATE
    ctrl = paper_controller(p, gains_preset("paper-hover"), variant=controller)
    plant = control.sample_system(linearize_hover(p, q1=Q1, joint="locked", name="plant"),
                                  T, "zoh")
    law = ctrl.command_linear
    law = control.ss(np.zeros((0, 0)), np.zeros((0, law.ninputs)), np.zeros((law.noutputs, 0)),
                     law.D, T, inputs=list(law.input_labels), outputs=list(law.output_labels),
                     name="law")
    closing = {k: v for k, v in COMMANDS.items() if k != command}
    blocks = [plant, _relabel(control.sample_system(ctrl.outer, T, "zoh"), closing),
              _relabel(law, closing), _relabel(control.sample_system(ctrl.inner, T, "zoh"),
                                                closing)]
    return control.interconnect(blocks, inplist=[plant_side], outlist=[command, output],
                                inputs=[plant_side], outputs=[command, output],
                                check_unused=False)


@pytest.mark.parametrize("point, command, output", [("tau_y", "tau_y_cmd", "theta"),
                                                    ("ax", "ax_d", "x")])
@pytest.mark.parametrize("controller", ["baseline", "dob"])
def test_single_rate_sensitivity_is_the_sampled_pieces_loop(point, command, output,
                                                            controller):
    d = Design.paper("hover").replace("controller", controller, "digital.attitude_rate", RATE)
    T = 1.0 / RATE
    w = np.array([0.05, 2.0, 30.0, 400.0, math.pi / T])
    r = loop_sensitivities(point, design=d, omega=w)
    assert r.dt == T and r.definition == "sampled" and r.stable
    ref = _sampled_pieces_loop(controller, command, point, output)
    G = np.array([ref(z) for z in np.exp(1j * w * T)])       # (n_w, 2, 1)
    L, P = -G[:, 0, 0], G[:, 1, 0]
    S = 1.0 / (1.0 + L)
    assert np.allclose(r.L, L, rtol=1e-8, atol=0)
    assert np.allclose(r.S, S, rtol=1e-8, atol=0)
    assert np.allclose(r.P, P, rtol=1e-8, atol=1e-14)
    assert np.allclose(r.T, L * S, rtol=1e-8, atol=0)
    # Ms: the sup over [0, pi/T] of the reference's |S| on a dense grid (5e-4 relative)
    wd = np.concatenate([np.geomspace(1e-3, math.pi / T, 20000), [math.pi / T]])
    z = np.exp(1j * wd * T)
    A, B, C, D = (np.asarray(m) for m in (ref.A, ref.B, ref.C, ref.D))
    X = np.linalg.solve(z[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(
        B.astype(complex), (z.size, *B.shape)))
    Sd = np.abs(1.0 / (1.0 - (C[0] @ X[:, :, 0].T + D[0, 0])))
    assert r.Ms == pytest.approx(Sd.max(), rel=5e-4)
    assert r.Ms >= Sd.max() * (1 - 1e-9)
    assert 0 < r.w_Ms <= math.pi / T


def test_multirate_and_periodic_loops_are_labelled():
    d = Design.paper("hover").replace("digital.attitude_rate", RATE,
                                      "digital.position_rate", 125.0)
    ax = loop_sensitivities("ax", design=d, omega=[0.1, 1.0])
    assert ax.definition == "lifted" and ax.dt == pytest.approx(8e-3)
    # Ms at the lifted x loop's phase crossover z = -1 (w = pi/T_p): 1/|1 + L(-1)| with
    # L(-1) = -G(-1) of the lifted loop opened at the held ax_d (ax_d <- ax), evaluated here
    lifted = sampled_loop(d.controller_blocks(), d.digital, open_at="ax")
    g = lifted.select([controller_side("ax", lifted.outputs)], [ANALYSIS_POINTS["ax"][1]])
    A, B, C, D = (np.asarray(m, float) for m in (g.A, g.B, g.C, g.D))
    L_m1 = -float((D + C @ np.linalg.solve(-np.eye(A.shape[0]) - A, B))[0, 0])
    assert -1 < L_m1 < -0.8                                  # docs/sensing.md: -0.903
    assert ax.Ms == pytest.approx(1 / abs(1 + L_m1), rel=1e-9) and ax.w_Ms == pytest.approx(
        math.pi / 8e-3)
    # an attitude point of the multi-rate loop is periodic: refused, as the estimators' case
    with pytest.raises(ValueError, match=r"point = 'tau_y'.*periodic.*margins\(point\)"):
        loop_sensitivities("tau_y", design=d, omega=[0.1, 1.0])
    with pytest.raises(ValueError, match="omega: must not exceed the sampled loop's Nyquist"):
        loop_sensitivities("ax", design=d, omega=[1.0, 1000.0])
    e = Design.paper("hover").replace("digital.attitude_rate", RATE,
                                      "digital.estimation", "estimators")
    with pytest.raises(ValueError, match="periodic and has no sensitivity function"):
        loop_sensitivities("tau_y", design=e)


def test_a_continuous_design_reading_the_estimators_is_analysed_with_them():
    """Ms at ay = 1/min|1 + L(jw)| of Design.loop (loop_transfer with the estimators'
    blocks) on a dense grid, and not the true-state loop's."""
    d = Design.paper("hover").replace("digital.estimation", "estimators")
    r = loop_sensitivities("ay", design=d)
    L = d.loop("ay")
    w = np.geomspace(1e-3, 1e3, 40000)
    A, B, C, D = (np.asarray(m) for m in (L.A, L.B, L.C, L.D))
    X = np.linalg.solve(1j * w[:, None, None] * np.eye(A.shape[0]) - A,
                        np.broadcast_to(B.astype(complex), (w.size, *B.shape)))
    Lw = C[0] @ X[:, :, 0].T + D[0, 0]
    assert r.Ms == pytest.approx(1 / np.abs(1 + Lw).min(), rel=1e-6)
    assert abs(r.Ms - loop_sensitivities("ay", design=Design.paper("hover")).Ms) > 1e-3


def test_stability_is_judged_as_the_margins_judge_it(monkeypatch):
    """The sampled loop's `stable` is sampled_stability's (the margins' rule, poles
    within ZPLANE_TOLERANCE of the unit circle marginal), not |z| < 1: widen the
    tolerance past the 500 Hz loop's largest |z| and the loop is reported not stable."""
    import qarm_ctrl.analysis.sampled as sampled_mod

    d = Design.paper("hover").replace("digital.attitude_rate", RATE)
    r = loop_sensitivities("ax", design=d, omega=[1.0, 2.0])
    assert r.stable and math.isfinite(r.Ms)
    rho = float(np.abs(r.closed_loop_poles).max())
    assert rho < 1.0
    monkeypatch.setattr(sampled_mod, "ZPLANE_TOLERANCE", 1.0 - rho * (1 - 1e-6))
    assert not sampled_mod.sampled_stability(r.closed_loop_poles, r.dt)[0]
    r2 = loop_sensitivities("ax", design=d, omega=[1.0, 2.0])
    assert not r2.stable and math.isnan(r2.Ms)
