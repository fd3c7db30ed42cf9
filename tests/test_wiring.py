"""One wiring of the closed loop: the linear analysis, the python-control engine and the
compiled engine are built from the same blocks by signal name, whatever their order, and
a name that does not connect is a ValueError that names it."""

import ast
import dataclasses
import inspect

import control
import numpy as np
import pytest

from qarm_ctrl.controller import loops, wiring
from qarm_ctrl.controller.blocks import paper_controller
from qarm_ctrl.controller.loops import CONTROLLER_OUTPUTS, closed_loop
from qarm_ctrl.controller.wiring import Wiring, closed_loop_wiring
from qarm_ctrl.simulation import SIGNALS, engine, simulate
from qarm_ctrl.simulation.scenarios import load_scenario

FREQS = 1j * np.array([0.01, 0.3, 2.0, 15.0, 120.0])


def _permuted(w: Wiring, seed: int) -> Wiring:
    names = [b.name for b in w.blocks]
    order = names[::-1] if seed == 0 else list(np.random.default_rng(seed).permutation(names))
    return w.reordered(order)


def _relabelled(sys, **names):
    return control.ss(sys.A, sys.B, sys.C, sys.D, name=sys.name, states=sys.state_labels,
                      inputs=names.get("inputs", sys.input_labels),
                      outputs=names.get("outputs", sys.output_labels))


@pytest.mark.parametrize("controller", ["baseline", "dob+feedforward"])
def test_reordered_blocks_give_the_same_linear_closed_loop(controller):
    ctrl = paper_controller(variant=controller)
    full = closed_loop_wiring(ctrl)
    outputs = list(full.block("plant").outputs) + list(CONTROLLER_OUTPUTS)
    ref = full.interconnect(outputs)
    # closed_loop is this wiring's interconnection, matrix for matrix.
    for m in "ABCD":
        np.testing.assert_array_equal(getattr(closed_loop(ctrl=ctrl), m), getattr(ref, m))
    for seed in (0, 1, 2):
        cl = _permuted(full, seed).interconnect(outputs)
        assert cl.state_labels != ref.state_labels          # really another order
        assert cl.input_labels == ref.input_labels and cl.output_labels == ref.output_labels
        # The same system with its states permuted, to the bit ...
        P = [ref.state_labels.index(x) for x in cl.state_labels]
        np.testing.assert_array_equal(cl.A, ref.A[np.ix_(P, P)])
        np.testing.assert_array_equal(cl.B, ref.B[P])
        np.testing.assert_array_equal(cl.C, ref.C[:, P])
        np.testing.assert_array_equal(cl.D, ref.D)
        # ... so the same transfers from the references to the states.
        for out, inp in (("x", "x_ref"), ("y", "y_ref"), ("z", "z_ref"), ("theta", "x_ref"),
                         ("phi", "y_ref")):
            i, j = ref.output_labels.index(out), ref.input_labels.index(inp)
            for s in FREQS:
                a, b = complex(ref[i, j](s)), complex(cl[i, j](s))
                assert abs(b - a) <= 1e-10 * abs(a), (out, inp, s, a, b)


@pytest.mark.parametrize("seed", [0, 3])
def test_reordered_blocks_give_the_identical_simulation(monkeypatch, seed):
    plain = {key: simulate(key[0], controller=key[1], duration=5.0, **kw)
             for key, kw in _CASES.items()}
    real = engine.closed_loop_wiring
    monkeypatch.setattr(engine, "closed_loop_wiring",
                        lambda ctrl, **kw: _permuted(real(ctrl, **kw), seed))
    for key, kw in _CASES.items():
        r = simulate(key[0], controller=key[1], duration=5.0, **kw)
        assert r.meta["accepted_steps"] == plain[key].meta["accepted_steps"]
        for name in SIGNALS:                                   # bit for bit
            np.testing.assert_array_equal(r[name], plain[key][name], err_msg=f"{key} {name}")


_CASES = {("force-track", "dob+feedforward"): {},
          ("torque-step", "dob"): {"sample_time": 2e-3, "computation_delay": True},
          ("torque-step", "baseline"): {"saturate": False}}


def test_reordered_blocks_give_the_same_python_control_run(monkeypatch):
    kw = dict(controller="dob", duration=0.5, engine="python-control", rtol=1e-10, atol=1e-12)
    plain = simulate("torque-step", **kw)
    real = engine.closed_loop_wiring
    monkeypatch.setattr(engine, "closed_loop_wiring",
                        lambda ctrl, **k: _permuted(real(ctrl, **k), 0))
    r = simulate("torque-step", **kw)
    for name in ("x", "theta", "wy", "tau_y_cmd", "tau_y", "omega_1", "tau_j"):
        scale = max(np.max(np.abs(plain[name])), 1e-3)
        np.testing.assert_allclose(r[name], plain[name], rtol=0, atol=1e-9 * scale)


@pytest.mark.parametrize("controller, saturate", [("baseline", True), ("dob", True),
                                                   ("dob+feedforward", True),
                                                   ("feedforward", False)])
def test_compiled_and_python_control_right_hand_sides_agree(controller, saturate):
    # The compiled program generated from the wiring's names against python-control's
    # interconnection of the same wiring, at random states: derivative and every
    # recorded signal.
    sc = load_scenario("force-track").with_overrides({"disturbance.torque": [0.02, -0.01, 0.03]})
    ctrl = paper_controller(variant=controller)
    drive = sc.signals()
    active = engine._active(drive)
    w = closed_loop_wiring(ctrl, plant="nonlinear", saturate=saturate).driven(active)
    lay = engine._layout(w, tuple(drive))
    sys, w_pc = engine._python_control_system(ctrl, saturate=saturate, driven=active)
    offsets = w_pc.state_offsets()
    # python-control orders the states by the wiring's block list, the compiled engine
    # the plant's first, then the linear blocks' in its schedule: map them by block name.
    plant = w.block("plant")
    stateful = [plant] + [b for b in w.schedule()[0] if b.nstates and b is not plant]
    rng = np.random.default_rng(7)
    for t in (0.0, 1.3, 57.0):
        X = np.zeros(lay.n_states)
        X[:14] = sc.initial_state() + rng.normal(0, [0.1] * 3 + [0.05] * 3 + [0.2] * 6 + [1, 1])
        X[14:] = rng.normal(0, 0.05, lay.n_states - 14)
        x_pc = np.zeros(sys.nstates)
        k = 0
        for b in stateful:
            o = offsets[b.name]
            x_pc[o:o + b.nstates] = X[k:k + b.nstates]
            k += b.nstates
        u = np.array([float(drive[s](t)[0]) if s in drive else 0.0
                      for s in sys.input_labels])
        dX, sig = np.zeros_like(X), np.zeros(len(SIGNALS))
        prog, svec, src = lay.bind(drive)
        src[:X.size] = X
        engine._evaluate(t, src, lay.pp, prog, lay.ci, lay.cv, lay.kv, svec, lay.rec, dX, sig,
                         True, np.zeros(1 + lay.n_held), np.empty(engine._WIDTH),
                         np.empty((7, 7)), np.empty(7))
        dx_pc = sys.dynamics(t, x_pc, u)
        k = 0
        for b in stateful:
            o = offsets[b.name]
            np.testing.assert_allclose(dX[k:k + b.nstates], dx_pc[o:o + b.nstates],
                                       rtol=1e-12, atol=1e-12, err_msg=b.name)
            k += b.nstates
        y = dict(zip(sys.output_labels, sys.output(t, x_pc, u), strict=True))
        for j, name in enumerate(SIGNALS):
            if name in y:
                np.testing.assert_allclose(sig[j], y[name], rtol=1e-12, atol=1e-12,
                                           err_msg=name)
            elif w.carrier(name) in drive:
                want = float(drive[w.carrier(name)](t)[0])
                assert sig[j] == pytest.approx(want, rel=1e-14, abs=1e-15), name


def _renamed_inner_input(ctrl, old, new):
    inner = _relabelled(ctrl.inner, inputs=[new if s == old else s
                                            for s in ctrl.inner.input_labels])
    return dataclasses.replace(ctrl, inner=inner)


def test_a_signal_name_mismatch_is_a_value_error_naming_the_signal(monkeypatch):
    ctrl = paper_controller(variant="dob")
    bad = _renamed_inner_input(ctrl, "theta_d", "theta_des")
    msg = r"block 'inner' reads 'theta_des', which no block produces.*did you mean 'theta_d'"
    with pytest.raises(ValueError, match=msg):
        closed_loop(ctrl=bad)
    with pytest.raises(ValueError, match=msg):
        loops.loop_transfer("tau_y", ctrl=bad)
    # Both engines build the same wiring.
    monkeypatch.setattr(engine, "paper_controller", lambda *a, **k: bad)
    for eng in engine.ENGINES:
        with pytest.raises(ValueError, match=msg):
            simulate("torque-step", duration=0.1, engine=eng)
    # An output renamed onto another block's signal: two sources.
    outer = _relabelled(ctrl.outer, outputs=["ax_d", "ay_d", "T_cmd"])
    with pytest.raises(ValueError, match=r"signal 'T_cmd' is an output of both block "
                                         r"'position_pid' and block 'attitude_command'"):
        closed_loop_wiring(dataclasses.replace(ctrl, outer=outer), plant="nonlinear")
    # A loop input nobody reads.
    w = closed_loop_wiring(ctrl)
    with pytest.raises(ValueError, match=r"the loop input 'wind' is read by no block"):
        Wiring(w.blocks, (*w.inputs, "wind"), "w")


def test_the_compiled_engine_names_what_it_cannot_wire():
    ctrl = paper_controller(variant="dob")
    drive = tuple(load_scenario("torque-step").signals())
    # No mixer: no rotor speeds to record.
    w = closed_loop_wiring(ctrl, plant="nonlinear", mixer=False)
    with pytest.raises(ValueError, match=r"the recorded signal 'omega_1' is produced by no "
                                         r"block"):
        engine._layout(w, drive)
    # The linear plant is no compiled plant kernel.
    with pytest.raises(ValueError, match=r"needs one block of kind 'plant'"):
        engine._layout(closed_loop_wiring(ctrl), drive)
    # A command block whose ports are not the kernel's (same signals, another order).
    w = closed_loop_wiring(ctrl, plant="nonlinear")
    cmd = w.block("attitude_command")
    swapped = wiring.Block(cmd.system, cmd.kind, cmd.role, cmd.constants,
                           ports=("ay", "ax", "az", "psi", "psi_ref"))
    w2 = Wiring(tuple(swapped if b is cmd else b for b in w.blocks), w.inputs, w.name)
    with pytest.raises(ValueError, match=r"'attitude_command': the attitude-command kernel's "
                                         r"inputs are ax, ay, az, psi, psi_ref"):
        engine._layout(w2, drive)


def test_the_divergence_bounds_reach_the_compiled_test(monkeypatch):
    # DIVERGENCE_POSITION is passed to the compiled _diverged, not repeated there: a
    # bound below the 1 cm step stops the run at its first step.
    assert not simulate("position-step", duration=0.2).diverged
    monkeypatch.setattr(engine, "DIVERGENCE_POSITION", 0.005)
    r = simulate("position-step", duration=0.2)
    assert r.diverged and r.t[-1] < 0.05
    monkeypatch.setattr(engine, "DIVERGENCE_POSITION", 100.0)
    monkeypatch.setattr(engine, "DIVERGENCE_ANGLE", 1e-9)
    assert simulate("torque-step", duration=0.2).diverged


@pytest.mark.parametrize("module", [engine, wiring, loops])
def test_no_assert_guards(module):
    # `python -O` strips asserts: the wiring's checks must be real errors.
    tree = ast.parse(inspect.getsource(module))
    assert not [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Assert)]
