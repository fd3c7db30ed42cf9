"""One renaming path for the controller reading the estimates (issue 12): the wiring the
simulation's sensing stage drives (estimates as loop inputs, nonlinear plant) and the
analysis's wiring (the estimators' linear blocks, linear plant) rename the controller
blocks' inputs by the same map, and the simulation's ``estimator_wiring`` is the former."""

import numpy as np
import pytest

from qarm_ctrl.controller.blocks import paper_controller
from qarm_ctrl.controller.wiring import MEASURED, closed_loop_wiring, estimate_names
from qarm_ctrl.params import QuadArmParams, gains_preset
from qarm_ctrl.sensing.config import EstimatorConfig
from qarm_ctrl.simulation.sensing_loop import estimator_wiring


def _ctrl(variant="dob", params=None):
    return paper_controller(params or QuadArmParams(), gains_preset("paper-hover"),
                            variant=variant)


def _same(a, b):
    """Same blocks (names, roles, kinds, signals, constants, matrices), same inputs."""
    assert a.inputs == b.inputs
    assert a.name == b.name
    assert [x.name for x in a.blocks] == [x.name for x in b.blocks]
    for x, y in zip(a.blocks, b.blocks, strict=True):
        assert (x.kind, x.role, x.inputs, x.outputs, x.ports, x.constants,
                x.state_outputs) == (y.kind, y.role, y.inputs, y.outputs, y.ports,
                                     y.constants, y.state_outputs), x.name
        if x.kind == "lti":
            for m in "ABCD":
                assert np.array_equal(np.asarray(getattr(x.system, m)),
                                      np.asarray(getattr(y.system, m))), (x.name, m)


@pytest.mark.parametrize("variant, tau_m, saturate", [("dob", 0.0, True),
                                                      ("dob+feedforward", 0.025, False),
                                                      ("baseline", 0.0, True)])
def test_the_simulations_estimator_wiring_is_closed_loop_wiring_with_estimate_inputs(
        variant, tau_m, saturate):
    ctrl = _ctrl(variant, QuadArmParams(tau_m=tau_m))
    mine = closed_loop_wiring(ctrl, plant="nonlinear", saturate=saturate, estimates="inputs")
    _same(mine, estimator_wiring(ctrl, saturate=saturate))
    hats = [f"{s}_hat" for s in MEASURED]
    assert set(hats) <= set(mine.inputs)
    assert not any(u.endswith("_noise") or u.endswith("_meas") for b in mine.blocks
                   for u in b.inputs)


def test_the_linear_loop_with_estimate_inputs_reads_what_the_estimator_blocks_produce():
    """The same renaming for the analysis's loop: the controller blocks of the wiring with
    the estimators' blocks read exactly the signals that the wiring with estimate inputs
    takes as inputs, and everything else is the same."""
    ctrl = _ctrl()
    blocks = closed_loop_wiring(ctrl, estimators=EstimatorConfig())
    inputs = closed_loop_wiring(ctrl, estimates="inputs")
    ctl = {b.name: b for b in blocks.blocks if b.role == "controller"}
    for b in inputs.blocks:
        if b.role == "controller":
            assert b.inputs == ctl[b.name].inputs
    read = {u for b in ctl.values() for u in b.inputs}
    assert {u for u in read if u.endswith("_hat")} <= set(estimate_names().values())
    assert not {u for u in read if u in MEASURED}
    assert all(blocks.produces(f"{s}_hat") for s in MEASURED)
    assert blocks.name == inputs.name == "closed_loop_dob_estimators"
    # open at a point: the point's plant side is the last input, after the estimates
    w = closed_loop_wiring(ctrl, plant="nonlinear", estimates="inputs", open_at="tau_y")
    assert w.inputs[-1] == "tau_y" and w.inputs[-2] == "wz_hat"


def test_estimates_bad_input():
    ctrl = _ctrl()
    with pytest.raises(ValueError, match="estimates = 'nope': must be 'blocks' or 'inputs'"):
        closed_loop_wiring(ctrl, estimates="nope")
    with pytest.raises(ValueError, match="estimates = 'blocks': give estimators="):
        closed_loop_wiring(ctrl, estimates="blocks")
    with pytest.raises(ValueError, match="estimates = 'inputs'"):
        closed_loop_wiring(ctrl, estimates="inputs", estimators=EstimatorConfig())


def test_one_renaming_and_one_construction(monkeypatch):
    """Change the one renaming: the loop's estimate inputs follow it (they are
    estimate_names()'s values, not a list of their own), and the simulation's
    estimator_wiring is closed_loop_wiring(estimates="inputs") called once."""
    import qarm_ctrl.controller.wiring as wiring_mod
    import qarm_ctrl.simulation.sensing_loop as sensing_mod

    monkeypatch.setattr(wiring_mod, "estimate_names",
                        lambda: {s: f"{s}_est" for s in MEASURED})
    w = closed_loop_wiring(_ctrl(), plant="nonlinear", estimates="inputs")
    read = {u for b in w.blocks if b.role == "controller" for u in b.inputs}
    assert {f"{s}_est" for s in MEASURED} <= read
    assert {f"{s}_est" for s in MEASURED} <= set(w.inputs)
    assert not any(u.endswith("_hat") for u in w.inputs)
    calls = []

    def spy(ctrl, **kw):
        calls.append(kw)
        return "the wiring"

    monkeypatch.setattr(sensing_mod, "closed_loop_wiring", spy)
    assert estimator_wiring(_ctrl(), saturate=False) == "the wiring"
    assert calls == [{"plant": "nonlinear", "saturate": False, "estimates": "inputs"}]
