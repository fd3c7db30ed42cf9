"""The estimators in the analysed loop (issue 12, items 2-4): the continuous loop with the
sensors' and the two filters' linear blocks, and the sampled loop with their discrete
twins at the IMU rate."""

import math

import control
import numpy as np
import pytest

from qarm_ctrl.controller.blocks import paper_controller
from qarm_ctrl.controller.wiring import MEASURED, closed_loop_wiring
from qarm_ctrl.design import Design
from qarm_ctrl.linear.linearize import linearize_hover
from qarm_ctrl.params import QuadArmParams
from qarm_ctrl.sensing.config import EstimatorConfig
from qarm_ctrl.sensing.estimators import ComplementaryFilter, PositionKalmanFilter
from qarm_ctrl.sensing.measurement import measurement_block
from qarm_ctrl.sensing.sensors import SensorSuite

Q1 = -math.pi / 2
COMMANDS = {"ax_d": "ax", "ay_d": "ay", "az_d": "az", "T_cmd": "T", "tau_x_cmd": "tau_x",
            "tau_y_cmd": "tau_y", "tau_z_cmd": "tau_z"}


def _relabel(sys, inputs=None, outputs=None):
    ins = [inputs.get(u, u) for u in sys.input_labels] if inputs else list(sys.input_labels)
    outs = [outputs.get(y, y) for y in sys.output_labels] if outputs else list(sys.output_labels)
    return control.ss(sys.A, sys.B, sys.C, sys.D, inputs=ins, outputs=outs, name=sys.name)


def _independent_closed_loop(controller: str, cf: ComplementaryFilter,
                             kf: PositionKalmanFilter) -> control.StateSpace:
    """The same loop from the separately built blocks, connected by python-control's own
    name matching (no Wiring, no analysis-point blocks: the commands drive the plant)."""
    p = QuadArmParams()
    from qarm_ctrl.params import gains_preset

    ctrl = paper_controller(p, gains_preset("paper-hover"), variant=controller)
    plant = linearize_hover(p, q1=Q1, joint="locked", name="plant")
    hats = {s: f"{s}_hat" for s in MEASURED}
    blocks = [plant, measurement_block(plant, p.g, name="meas"), cf.linear_block(),
              kf.continuous_block()]
    blocks += [_relabel(ctrl.outer, hats, COMMANDS),
               _relabel(ctrl.command_linear, {"psi": "psi_hat"}, COMMANDS),
               _relabel(ctrl.inner, hats, COMMANDS)]
    noise = [u for u in blocks[1].input_labels if u.endswith("_noise")]
    return control.interconnect(blocks, inplist=["x_ref", *noise],
                                outlist=list(plant.output_labels), check_unused=False,
                                inputs=["x_ref", *noise], outputs=list(plant.output_labels))


def _match(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance from a pole of ``a`` to its partner in ``b`` (greedy nearest),
    relative to max(1, |pole|)."""
    b = list(b)
    worst = 0.0
    for z in sorted(a, key=lambda z: (-abs(z.real), z.imag)):
        k = int(np.argmin([abs(z - w) for w in b]))
        worst = max(worst, abs(z - b[k]) / max(1.0, abs(z)))
        b.pop(k)
    return worst


@pytest.mark.parametrize("controller", ["baseline", "dob"])
def test_continuous_closed_loop_is_the_interconnection_of_the_separate_blocks(controller):
    suite = SensorSuite()
    g = QuadArmParams().g
    cf = ComplementaryFilter(0.2, 0.2, 1.0, g, suite.gyro.rate)
    kf = PositionKalmanFilter(suite.accel, suite.position, g=g)
    design = Design.paper("hover").replace("controller", controller,
                                           "digital.estimation", "estimators")
    mine = design.closed_loop()
    theirs = _independent_closed_loop(controller, cf, kf)
    assert mine.nstates == theirs.nstates == 12 + 6 + 9 + ctrl_states(controller)
    p_mine = np.linalg.eigvals(mine.A)
    p_theirs = np.linalg.eigvals(theirs.A)
    assert _match(p_mine, p_theirs) < 1e-8
    assert max(p_mine.real) < 0
    # the controller reads the estimates, and the sensors' noise enters there
    assert {"theta_hat", "x_hat", "wy_hat"} <= set(mine.output_labels)
    assert {"wy_gyro_noise", "fx_acc_noise", "x_fix_noise"} <= set(mine.input_labels)
    assert not any(u in mine.input_labels for u in ("theta_noise", "x_noise"))
    # the reference-to-position map: the same response (a second check of the whole map)
    i, j = mine.input_labels.index("x_ref"), mine.output_labels.index("x")
    w = np.array([0.05, 0.5, 3.0, 30.0])
    h_mine = np.array([control.ss(mine.A, mine.B[:, [i]], mine.C[[j]], mine.D[[j]][:, [i]])(
        1j * x) for x in w]).ravel()
    k, m = theirs.input_labels.index("x_ref"), theirs.output_labels.index("x")
    h_theirs = np.array([control.ss(theirs.A, theirs.B[:, [k]], theirs.C[[m]],
                                    theirs.D[[m]][:, [k]])(1j * x) for x in w]).ravel()
    assert np.allclose(h_mine, h_theirs, rtol=1e-8, atol=1e-12)


def ctrl_states(controller: str) -> int:
    from qarm_ctrl.params import gains_preset

    c = paper_controller(QuadArmParams(), gains_preset("paper-hover"), variant=controller)
    return c.outer.nstates + c.inner.nstates


def test_the_margins_table_of_docs_sensing():
    """CF + KF, DOB, arm hanging: docs/sensing.md's table (examples/estimators_in_the_loop.py,
    which builds its own wiring), to its 3 decimals."""
    d = Design.paper("hover").replace("digital.estimation", "estimators")
    m = d.margins()
    table = {"tau_x": 1.837, "tau_y": 1.754, "ax": 0.994, "ay": 0.876}
    for point, disk in table.items():
        assert m[point].disk_margin == pytest.approx(disk, abs=6e-4), point
    assert np.min(m["ay"].phase_margin) == pytest.approx(58.3, abs=0.05)


def test_a_vanishing_tilt_bandwidth_leaves_the_attitude_loops_unchanged():
    """As the complementary filter's crossovers go to 0 its estimate is the integrated gyro
    (theta_hat = theta), so the attitude points' margins tend to the true-state ones."""
    true = Design.paper("hover")
    est = true.replace("digital.estimation", "estimators",
                       "estimators.attitude.tilt_bandwidth", 1e-4,
                       "estimators.attitude.yaw_bandwidth", 1e-4)
    for point in ("tau_x", "tau_y", "tau_z"):
        a, b = true.margins(point), est.margins(point)
        assert b.stable
        assert b.disk_margin == pytest.approx(a.disk_margin, rel=1e-3), point
        assert np.min(b.phase_margin) == pytest.approx(np.min(a.phase_margin), rel=1e-3)
        assert np.min(b.delay_margin) == pytest.approx(np.min(a.delay_margin), rel=1e-3)
        gm_a = np.min(a.gain_margin) if len(a.gain_margin) else math.inf
        gm_b = np.min(b.gain_margin) if len(b.gain_margin) else math.inf
        assert gm_b == pytest.approx(gm_a, rel=1e-3), point


def test_estimator_wiring_errors():
    from qarm_ctrl.params import gains_preset

    ctrl = paper_controller(QuadArmParams(), gains_preset("paper-hover"), variant="dob")
    with pytest.raises(ValueError, match="plant='linear' and sensors=True"):
        closed_loop_wiring(ctrl, plant="nonlinear", estimators=EstimatorConfig())
    with pytest.raises(ValueError, match="plant='linear' and sensors=True"):
        closed_loop_wiring(ctrl, sensors=False, estimators=EstimatorConfig())
    w = closed_loop_wiring(ctrl, estimators=EstimatorConfig())
    assert {b.role for b in w.blocks if b.name.endswith("estimator")} == {"estimator"}
    assert w.block("sensors").nstates == 0
