"""The numpy closed loop (controller/fast.py) against python-control's interconnection.

The independent path is :func:`~qarm_ctrl.controller.loops.closed_loop` /
:func:`~qarm_ctrl.controller.loops.loop_transfer` (``control.interconnect`` of the same
wiring); they must agree to 1e-10 relative (max-abs error over max-abs entry), with the
same names and state order, on the paper's two designs and a modified one.
"""

import dataclasses
import math

import control
import numpy as np
import pytest

from qarm_ctrl.controller import fast
from qarm_ctrl.controller.loops import ANALYSIS_POINTS, closed_loop, loop_transfer
from qarm_ctrl.controller.wiring import closed_loop_wiring
from qarm_ctrl.design import Design

TOL = 1e-10


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    if b.size == 0:
        return 0.0
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def _modified() -> Design:
    return Design.paper("hover").replace(
        "gains.kp_theta", 9.0, "gains.kd_phi", 4.5, "gains.g_2", 12.0, "gains.ki_x", 7.0,
        "config.derivative", "measurement", "config.q_order", 2, "params.m_2", 0.3)


DESIGNS = {"paper-hover": Design.paper("hover"), "paper-force": Design.paper("force"),
           "modified": _modified()}


def _same(f: fast.LinearLoop, ref: control.StateSpace, *, states: bool = True) -> None:
    if states:  # loop_transfer's L has unnamed states
        assert f.states == tuple(ref.state_labels)
    assert f.inputs == tuple(ref.input_labels)
    assert f.outputs == tuple(ref.output_labels)
    for x, y in zip((f.A, f.B, f.C, f.D), (ref.A, ref.B, ref.C, ref.D), strict=True):
        assert _rel(x, y) <= TOL


@pytest.mark.parametrize("name", sorted(DESIGNS))
def test_closed_loop_and_every_loop_transfer_equal_python_control(name):
    ctrl = DESIGNS[name].controller_blocks()
    for q1 in (-math.pi / 2, 0.3, 2.5):
        _same(fast.closed_loop_matrices(ctrl, q1), closed_loop(ctrl=ctrl, q1=q1))
    q1s = (0.3, -math.pi / 2) if name == "paper-hover" else (0.3,)
    for q1 in q1s:
        for point in ANALYSIS_POINTS:
            _same(fast.loop_matrices(point, ctrl, q1), loop_transfer(point, ctrl=ctrl, q1=q1),
                  states=False)


def test_an_open_point_and_a_design_argument():
    d = DESIGNS["modified"]
    _same(fast.closed_loop_matrices(d, -1.0, open_at="ay"), d.closed_loop(-1.0, open_at="ay"))


def test_point_channels_give_each_points_sensitivity():
    # S = 1/(1 + L) at each point from the closed loop, L from python-control's open loop.
    d = DESIGNS["paper-hover"]
    ctrl = d.controller_blocks()
    w = np.geomspace(1e-2, 1e3, 60)
    G = fast.point_loops(fast.closed_loop_matrices(ctrl, 0.3), ANALYSIS_POINTS).response(w)
    for k, p in enumerate(ANALYSIS_POINTS):
        L = loop_transfer(p, ctrl=ctrl, q1=0.3)(1j * w)
        # absolute (max |S| is O(1)): at low frequency S ~ 1e-7 is 1 + G, G ~ -1, and
        # python-control evaluates an L with several integrators there
        assert np.abs(1.0 + G[:, k, k] - 1.0 / (1.0 + L)).max() <= TOL


def test_family_with_vehicle_samples_equals_closed_loop_of_that_plant():
    # A vehicle sample changes the plant only: the controller is the nominal one.
    d = DESIGNS["paper-hover"]
    ctrl = d.controller_blocks()
    heavy = d.params.replace(I_x=0.06, I_y=0.084, m_2=0.25)
    fam = fast.LoopFamily([-1.0, 0.5], vehicles=[d.params, heavy])
    loops = fam.closed_loops(ctrl)
    assert len(loops) == 4
    sample_ctrl = dataclasses.replace(ctrl, params=heavy)
    ref = closed_loop(ctrl=sample_ctrl, q1=0.5)
    got = loops[3].select(ref.output_labels, ref.input_labels)
    _same(got, ref)
    # a new controller goes in by name: equal to the loop built from scratch
    other = d.replace("gains.kp_theta", 11.0, "gains.g_1", 7.0).controller_blocks()
    ref = closed_loop(ctrl=other, q1=-1.0)
    _same(fam.closed_loops(other)[0].select(ref.output_labels, ref.input_labels), ref)


def test_frequency_response_equals_python_control_and_batches():
    cl = fast.closed_loop_matrices(DESIGNS["paper-force"], 0.0)
    sub = cl.select(["x", "theta", "tau_y_cmd"], ["x_ref", "tau_y_dis", "wy_noise"])
    w = np.geomspace(1e-3, 1e3, 50)
    ref = sub.to_statespace()(1j * w)           # (p, m, n_w), python-control's own evaluation
    got = sub.response(w)
    assert np.abs(got - np.moveaxis(ref, -1, 0)).max() <= 1e-9 * np.abs(ref).max()
    stack = fast.frequency_response(np.stack([sub.A, sub.A]), np.stack([sub.B, sub.B]),
                                    np.stack([sub.C, sub.C]), np.stack([sub.D, sub.D]), w)
    assert stack.shape == (2, w.size, 3, 3)
    assert np.array_equal(stack[1], got)
    # a defective A (a chain of integrators) goes through the batched solve
    A = np.diag(np.ones(3), 1)
    B, C = np.eye(4)[:, [3]], np.eye(4)[[0]]
    H = fast.frequency_response(A, B, C, np.zeros((1, 1)), w)[:, 0, 0]
    assert np.abs(H * (1j * w) ** 4 - 1.0).max() <= 1e-9


def test_a_nonlinear_wiring_and_a_wrong_block_are_clear_errors():
    ctrl = DESIGNS["paper-hover"].controller_blocks()
    with pytest.raises(ValueError, match="'plant' is 'plant', not linear"):
        fast.assemble(closed_loop_wiring(ctrl, plant="nonlinear"))
    wiring = closed_loop_wiring(ctrl, q1=0.0)
    with pytest.raises(ValueError, match="unknown block"):
        fast.assemble(wiring, {"nope": (np.zeros((0, 0)),) * 4})
    with pytest.raises(ValueError, match="block 'position_pid': matrices of shapes"):
        fast.assemble(wiring, {"position_pid": (np.zeros((1, 1)), np.zeros((1, 1)),
                                                np.zeros((1, 1)), np.zeros((1, 1)))})
    with pytest.raises(ValueError, match="no output 'nope'"):
        fast.assemble(wiring).select(["nope"])
    with pytest.raises(ValueError, match="point = 'q'"):
        fast.loop_matrices("q", ctrl)


@pytest.mark.parametrize("name", sorted(DESIGNS))
def test_inner_loop_by_the_connection_algebra_equals_python_controls(name):
    """blocks.inner_loop closes its blocks with fast.interconnect_lti; python-control's
    interconnect (which linearises the interconnection by finite differences) is the
    reference: the same names and state order, matrices to 1e-12 relative, every variant;
    and the paper controller's closed loop from either inner loop has the same poles."""
    from qarm_ctrl.controller.blocks import VARIANTS, inner_loop

    d = DESIGNS[name]
    for variant in VARIANTS:
        got = inner_loop(d.params, d.gains, d.config, variant)
        ref = inner_loop(d.params, d.gains, d.config, variant, assembly="interconnect")
        assert got.state_labels == ref.state_labels
        assert got.input_labels == ref.input_labels
        assert got.output_labels == ref.output_labels
        for x, y in zip((got.A, got.B, got.C, got.D), (ref.A, ref.B, ref.C, ref.D),
                        strict=True):
            assert _rel(x, y) <= 1e-12, variant
    ctrl = d.controller_blocks()
    slow = dataclasses.replace(ctrl, inner=inner_loop(d.params, d.gains, d.config,
                                                      d.controller, assembly="interconnect"))
    for q1 in (-math.pi / 2, 0.3):
        a = np.sort_complex(fast.closed_loop_matrices(ctrl, q1).poles())
        b = np.sort_complex(closed_loop(ctrl=slow, q1=q1).poles())
        np.testing.assert_allclose(a, b, rtol=1e-8)


def test_interconnect_lti_names_what_is_wrong():
    a = control.ss(-1.0, 1.0, 1.0, 0.0, inputs="u", outputs="y", name="a")
    b = control.ss([], [], [], 2.0, inputs="y", outputs="z", name="b")
    c = control.ss([], [], [], 1.0, inputs="w", outputs="z2", name="c")
    with pytest.raises(ValueError, match="input 'w' of block 'c' is connected to nothing"):
        fast.interconnect_lti([a, b, c], inputs=["u"], outputs=["z"], name="t")
    with pytest.raises(ValueError, match="input 'v' is read by no block"):
        fast.interconnect_lti([a, b], inputs=["u", "v"], outputs=["z"], name="t")
    with pytest.raises(ValueError, match="output 'y' of block 'a' is read by no block"):
        fast.interconnect_lti([a], inputs=["u"], outputs=[], name="t")
    with pytest.raises(ValueError, match="signal 'y' is an output of 'a' and of 'a2'"):
        fast.interconnect_lti([a, a.copy(name="a2"), b], inputs=["u"], outputs=["z"],
                              name="t")
    with pytest.raises(ValueError, match="'fast' or 'interconnect'"):
        from qarm_ctrl.controller.blocks import inner_loop

        d = Design.paper("hover")
        inner_loop(d.params, d.gains, d.config, "dob", assembly="numpy")
    # the example's answer by hand: 1/(s + 1) then 2
    sys = fast.interconnect_lti([a, b], inputs=["u"], outputs=["z"], name="ab")
    assert complex(sys(1j)) == pytest.approx(2.0 / (1j + 1.0), rel=1e-14)
