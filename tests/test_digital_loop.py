"""The sampled loop's analysis (issue 12 item 4): ``closed_loop`` / ``loop_transfer`` of a
design whose ``[digital]`` table is sampled.

Independent references: python-control's ``sample_system`` of the continuous pieces and
its ``interconnect`` (single rate); a tick-by-tick simulation written here from the
pieces (multi-rate lifting); the continuous loop as the rate grows; the half-sample
delay of a zero-order hold, and the one-tick computation delay, by hand.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from qarm_ctrl.analysis.margins import allmargin
from qarm_ctrl.controller.digital import DigitalConfig
from qarm_ctrl.controller.loops import (
    ANALYSIS_POINTS,
    closed_loop,
    loop_transfer,
    periodic_margins,
    sampled_loop,
)
from qarm_ctrl.design import Design
from qarm_ctrl.linear.linearize import linearize_hover, linearize_rotors

pytestmark = pytest.mark.filterwarnings("ignore:Unused output")   # ee_x, ... of the vehicle

Q1 = -math.pi / 2
_WRENCH = ("T", "tau_x", "tau_y", "tau_z")
_CMD = ("T_cmd", "tau_x_cmd", "tau_y_cmd", "tau_z_cmd")


@pytest.fixture(scope="module")
def hover():
    return Design.paper("hover")


def _quiet(fn, *args, **kwargs):
    # allmargin maps z = 0 poles with ln(z)/dt (-inf): numpy's division warning
    with np.errstate(divide="ignore", invalid="ignore"):
        return fn(*args, **kwargs)


def _independent_loop(design: Design, point: str, rate: float, delay: bool):
    """L(z) of the single-rate sampled loop, built here from python-control alone:
    sample_system (ZOH) of the vehicle (with its rotors) and of each controller block,
    a one-sample delay after each command with computation delay, interconnect by name,
    opened after the command (the held signal)."""
    dt = 1.0 / rate
    ctrl = design.controller_blocks()
    p = design.params
    held = {c: f"{w}_u" for c, w in zip(_CMD, _WRENCH, strict=True)}
    plant = linearize_hover(p, q1=Q1, joint="locked")
    if p.tau_m > 0:
        rot = linearize_rotors(p, q1=Q1, inputs=tuple(held.values()), outputs=_WRENCH)
        veh = control.interconnect([rot, plant], inputs=[*held.values(), "fe_x", "fe_y",
                                                         "fe_z"],
                                   outputs=list(plant.output_labels), name="veh")
    else:
        veh = control.ss(plant.A, plant.B, plant.C, plant.D,
                         inputs=[held.get(f"{u}_cmd", u) if u in _WRENCH else u
                                 for u in plant.input_labels],
                         outputs=list(plant.output_labels), name="veh")
    systems = [control.sample_system(veh, dt, "zoh"),
               control.sample_system(ctrl.outer, dt, "zoh"),
               control.sample_system(ctrl.inner, dt, "zoh")]
    cmd = ctrl.command_linear
    systems.append(control.ss(np.zeros((0, 0)), np.zeros((0, cmd.ninputs)),
                              np.zeros((cmd.noutputs, 0)), cmd.D, dt,
                              inputs=list(cmd.input_labels), outputs=list(cmd.output_labels),
                              name="cmd"))
    links = {**held, "ax_d": "ax", "ay_d": "ay", "az_d": "az"}
    command = ANALYSIS_POINTS[point][0]
    for src, dst in links.items():
        if src == command:
            dst = "opened"                    # the cut: after the command (and its delay)
        a = np.zeros((1, 1)) if delay else np.zeros((0, 0))
        b = np.ones((1, 1)) if delay else np.zeros((0, 1))
        c = np.ones((1, 1)) if delay else np.zeros((1, 0))
        d = np.zeros((1, 1)) if delay else np.ones((1, 1))
        systems.append(control.ss(a, b, c, d, dt, inputs=[src], outputs=[dst],
                                  name=f"link_{src}"))
    consumer = links[command]
    # what read the command's consumer now reads the loop input
    for k, s in enumerate(systems):
        if consumer in s.input_labels:
            labels = [("u_in" if u == consumer else u) for u in s.input_labels]
            systems[k] = control.ss(s.A, s.B, s.C, s.D, dt, inputs=labels,
                                    outputs=list(s.output_labels),
                                    states=list(s.state_labels) if s.nstates else None,
                                    name=s.name)
    ext = ["x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "psi_ref", "fe_x", "fe_y",
           "fe_z"]
    sys = control.interconnect(systems, inputs=["u_in", *ext], outputs=["opened"])
    return -control.ss(sys[0, 0])


@pytest.mark.parametrize("tau_m, delay, point", [
    (0.0, False, "tau_y"), (0.0, True, "T"), (0.02, False, "tau_x"), (0.02, True, "ax"),
])
def test_sampled_loop_is_sample_system_of_the_pieces(hover, tau_m, delay, point):
    """Single rate, 500 Hz: L(e^{jwT}) against the loop python-control builds from
    sample_system of the vehicle (rotors included) and of each controller block, to
    1e-8 relative; the margins of both through allmargin to 1e-7."""
    d = hover.replace("params.tau_m", tau_m, "digital.attitude_rate", 500.0,
                      "digital.computation_delay", delay)
    L = d.loop(point)
    ref = _independent_loop(d, point, 500.0, delay)
    assert L.dt == ref.dt == 0.002
    w = np.geomspace(0.05, 0.99 * math.pi / L.dt, 40)
    z = np.exp(1j * w * L.dt)
    mine = np.array([complex(L(zk)) for zk in z])
    theirs = np.array([complex(ref(zk)) for zk in z])
    assert np.allclose(mine, theirs, rtol=1e-8, atol=1e-12)
    a, b = _quiet(allmargin, L), _quiet(allmargin, ref)
    assert a.stable == b.stable
    for k in ("binding_phase_margin", "binding_pm_frequency", "binding_delay_margin"):
        assert getattr(a, k) == pytest.approx(getattr(b, k), rel=1e-7), k


def _tick_simulation(design: Design, fa: float, fp: float, delay: bool, x0, ticks: int,
                     tau_y_gain: float = 1.0):
    """The multi-rate controller stepped tick by tick, written from the pieces: the
    vehicle ZOH at 1/fa, the position PID ZOH at 1/fp (updated every N ticks, output held),
    the command law and attitude blocks every tick; with computation delay each group's
    outputs are applied one of its ticks later; ``tau_y_gain`` multiplies the pitch
    torque command.  Returns the plant state at every tick."""
    ctrl = design.controller_blocks()
    dt, n = 1.0 / fa, round(fa / fp)
    P = control.sample_system(linearize_hover(design.params, q1=Q1, joint="locked"), dt, "zoh")
    O = control.sample_system(ctrl.outer, n * dt, "zoh")
    inner = control.sample_system(ctrl.inner, dt, "zoh")
    cmd = ctrl.command_linear
    xp, xo, xi = np.array(x0, float), np.zeros(O.nstates), np.zeros(inner.nstates)
    applied_a, pending_a = np.zeros(3), np.zeros(3)
    pending_w = np.zeros(4)
    out = []

    def vec(names, env):
        return np.array([env.get(s, 0.0) for s in names])

    for k in range(ticks):
        out.append(xp.copy())
        env = dict(zip(P.output_labels, P.C @ xp, strict=True))
        if k % n == 0:                                   # the position group's tick
            u = vec(O.input_labels, env)
            new = O.C @ xo + O.D @ u
            xo = O.A @ xo + O.B @ u
            applied_a, pending_a = (pending_a, new) if delay else (new, new)
        env.update(zip(("ax", "ay", "az"), applied_a, strict=True))
        env.update(zip(cmd.output_labels, cmd.D @ vec(cmd.input_labels, env), strict=True))
        u = vec(inner.input_labels, env)
        tau = inner.C @ xi + inner.D @ u
        xi = inner.A @ xi + inner.B @ u
        tau[1] *= tau_y_gain
        wrench = np.r_[env["T_cmd"], tau]
        if delay:
            wrench, pending_w = pending_w, wrench
        env.update(zip(_WRENCH, wrench, strict=True))
        xp = P.A @ xp + P.B @ vec(P.input_labels, env)
    return np.array(out)


@pytest.mark.parametrize("fp, delay", [(100.0, False), (100.0, True), (125.0, True)])
def test_lifted_multirate_loop_is_the_tick_by_tick_simulation(hover, fp, delay):
    """500 Hz attitude, 100 or 125 Hz position: the closed loop lifted over the position
    period propagates the plant state exactly as the tick-by-tick simulation does
    (1e-9 of the state's size over 60 position periods)."""
    d = hover.replace("digital.attitude_rate", 500.0, "digital.position_rate", fp,
                      "digital.computation_delay", delay)
    cl = d.closed_loop()
    n = round(500.0 / fp)
    assert cl.dt == pytest.approx(1.0 / fp, rel=1e-15)
    rng = np.random.default_rng(1)
    x0 = rng.normal(scale=0.01, size=12)
    sim = _tick_simulation(d, 500.0, fp, delay, x0, 60 * n + 1)
    plant = [k for k, s in enumerate(cl.state_labels) if s.startswith("plant_")]
    X = np.zeros(cl.nstates)
    X[plant] = x0
    A = np.asarray(cl.A)
    for j in range(61):
        assert np.allclose(X[plant], sim[j * n], rtol=0, atol=1e-9 * np.abs(sim[j * n]).max())
        X = A @ X


def test_the_paper_hover_design_with_a_100hz_position_loop_is_unstable(hover):
    """A finding, from the lifted loop and the tick simulation above alike: with the
    attitude group at 500 Hz and the position PID at 100 Hz (held), the paper's hover
    design has a closed-loop pole at z = -1.034 (per 10 ms: a 50 Hz oscillation growing
    at 3.3 1/s) in pitch rate, the pitch observer and the held ax_d.  It needs the arm:
    with a 0.1 g arm and link the same rates are stable, as are 125 Hz and 1 kHz/100 Hz."""
    def radius(design, fa, fp):
        cl = design.replace("digital.attitude_rate", fa, "digital.position_rate", fp
                            ).closed_loop()
        return np.abs(np.linalg.eigvals(np.asarray(cl.A))).max()

    assert radius(hover, 500.0, 100.0) == pytest.approx(1.03398, abs=1e-5)
    assert radius(hover, 500.0, 125.0) < 1.0 and radius(hover, 1000.0, 100.0) < 1.0
    light = hover.replace("params.m_2", 1e-4, "params.m_1", 1e-4)
    assert radius(light, 500.0, 100.0) < 1.0
    # the exact (lifted) loop at a position point says so too; the attitude points are
    # analysed at the attitude rate and do not see it (docs/sensing.md)
    d = hover.replace("digital.attitude_rate", 500.0, "digital.position_rate", 100.0)
    ax, tau_y = _quiet(allmargin, d.loop("ax")), _quiet(allmargin, d.loop("tau_y"))
    assert (ax.stable, ax.dt) == (False, 0.01)
    assert (tau_y.stable, tau_y.dt) == (True, 0.002)


@pytest.mark.parametrize("point", ["tau_y", "T"])
def test_sampled_margins_tend_to_the_continuous_ones(hover, point):
    """As the rate grows the sampled loop's margins approach the continuous loop's, at
    first order in T: the delay-margin loss is within [T/2, 1.5 T] (the hold's T/2, plus
    up to T/2 more where the ZOH-discretised controller's dynamics act at crossover),
    the phase-margin loss within omega_c times that, and ten times the rate gives ten
    times less (within 10 %)."""
    c = allmargin(hover.loop(point))
    losses = []
    for rate in (5e3, 5e4):
        T = 1.0 / rate
        s = _quiet(allmargin, hover.replace("digital.attitude_rate", rate).loop(point))
        assert s.stable and s.dt == T
        dm_loss = c.binding_delay_margin - s.binding_delay_margin
        pm_loss = math.radians(c.binding_phase_margin - s.binding_phase_margin)
        assert 0.5 * T * 0.97 <= dm_loss <= 1.5 * T
        assert 0.0 < pm_loss <= c.binding_pm_frequency * 1.5 * T * 1.03
        losses.append(dm_loss)
    assert losses[0] / losses[1] == pytest.approx(10.0, rel=0.1)


def test_a_zoh_costs_half_a_sample_and_the_computation_delay_a_sample(hover):
    """Hand calculation at the yaw loop (tau_z), whose loop holds only the attitude group:
    at 500 Hz (T = 2 ms, crossover 80 rad/s, omega_c T = 0.16) the hold delays by T/2,
    so the phase margin falls by omega_c T/2 = 4.59 deg and the delay margin by
    T/2 = 1 ms; a computation delay adds T: 3 omega_c T/2 and 3 T/2.  Within 3 % (the
    crossover moves by 0.1 %, the controller's own ZOH adds a little).  The thrust loop
    (T) goes through both groups (position PID -> command law), so with computation
    delay it loses T/2 + 2 T."""
    T = 0.002
    c = allmargin(hover.loop("tau_z"))
    wc = c.binding_pm_frequency
    for delay, n_half in ((False, 1), (True, 3)):
        s = _quiet(allmargin, hover.replace("digital.attitude_rate", 500.0,
                                            "digital.computation_delay", delay).loop("tau_z"))
        assert c.binding_delay_margin - s.binding_delay_margin == pytest.approx(
            n_half * T / 2, rel=0.03)
        assert math.radians(c.binding_phase_margin - s.binding_phase_margin) == \
            pytest.approx(wc * n_half * T / 2, rel=0.03)
    c = allmargin(hover.loop("T"))
    s = _quiet(allmargin, hover.replace("digital.attitude_rate", 500.0,
                                        "digital.computation_delay", True).loop("T"))
    assert c.binding_delay_margin - s.binding_delay_margin == pytest.approx(2.5 * T, rel=0.03)


def test_functions_take_the_digital_config_and_refuse_the_estimators(hover):
    d = DigitalConfig(attitude_rate=500.0, position_rate=100.0)
    ctrl = hover.controller_blocks()
    a = loop_transfer("ax", ctrl=ctrl, digital=d)
    b = hover.replace(digital=d).loop("ax")
    assert a.dt == b.dt == 0.01
    assert np.allclose(a.A, b.A) and np.allclose(a.C, b.C)
    cl = closed_loop(hover.replace(digital=d))
    assert cl.dt == 0.01 and "theta" in cl.output_labels and "tau_y_dis" in cl.input_labels
    # the continuous design is unchanged: closed_loop is python-control's interconnect
    assert closed_loop(hover).dt == 0
    assert sampled_loop(ctrl, DigitalConfig(500.0), open_at="tau_y").dt == 0.002
    # with the estimators the default sensors' cycles make the loop periodic over 20 ms:
    # opened at a point it has no loop transfer (tests/test_estimators_loop.py)
    with pytest.raises(ValueError, match=r"repeats every 20 base ticks"):
        hover.replace("digital.attitude_rate", 500.0, "digital.estimation", "estimators"
                      ).loop("tau_y")
    with pytest.raises(ValueError, match="must be a DigitalConfig"):
        loop_transfer("tau_y", ctrl=ctrl, digital={"attitude_rate": 500.0})


def _gain_margins_db(m):
    g = np.asarray(m.gain_margin)
    up = 20 * np.log10(g[g > 1].min()) if (g > 1).any() else math.inf
    down = 20 * np.log10(g[g < 1].max()) if (g < 1).any() else -math.inf
    return up, down


@pytest.mark.parametrize("delay, point", [(False, "tau_y"), (False, "T"), (True, "tau_z"),
                                          (True, "ax")])
def test_periodic_margins_at_one_rate_are_allmargins(hover, delay, point):
    """Single rate (500 Hz), where the loop is time-invariant: the gains at which the
    closed loop's eigenvalues leave the unit circle are allmargin's gain margins (from
    the frequency response's phase crossovers) to 1e-6 dB, and the fewest whole ticks of
    added delay that destabilise are ceil(delay margin / T)."""
    d = hover.replace("digital.attitude_rate", 500.0, "digital.computation_delay", delay)
    p = periodic_margins(point, d)
    m = _quiet(allmargin, d.loop(point))
    up, down = _gain_margins_db(m)
    assert p.stable and p.period == p.dt == 0.002
    assert p.gain_margin_db == pytest.approx(up, abs=1e-6)
    assert p.gain_reduction_margin_db == pytest.approx(down, abs=1e-6)
    assert p.delay_ticks == math.ceil(m.binding_delay_margin / 0.002)


def test_periodic_margins_of_the_multirate_loop(hover):
    """500 Hz attitude / 125 Hz position (stable).  At a position point the lifted loop is
    exact and SISO: its gain margin is where the eigenvalues leave the unit circle and
    also 1/|L(-1)| of the lifted loop's frequency response (a real phase crossover at the
    lifted Nyquist frequency), 1e-6 dB.  At the pitch point the periodic loop's margin,
    0.96 dB, is far below the 9.5 dB of loop_transfer's single-rate approximation; the
    tick-by-tick simulation (written here) with the pitch torque scaled 0.5 dB above it
    diverges and 0.5 dB below it does not."""
    d = hover.replace("digital.attitude_rate", 500.0, "digital.position_rate", 125.0)
    ax = periodic_margins("ax", d)
    assert ax.stable and ax.period == pytest.approx(0.008) and ax.dt == 0.002
    L = d.loop("ax")
    nyquist = complex(L(-1.0))
    assert abs(nyquist.imag) < 1e-12 and nyquist.real < 0
    assert ax.gain_margin_db == pytest.approx(-20 * math.log10(abs(nyquist)), abs=1e-6)
    assert ax.gain_margin_db == pytest.approx(0.885, abs=1e-3)
    tau_y = periodic_margins("tau_y", d)
    approx_up, _ = _gain_margins_db(_quiet(allmargin, d.loop("tau_y")))
    assert tau_y.gain_margin_db == pytest.approx(0.962, abs=1e-3)
    assert approx_up == pytest.approx(9.493, abs=1e-3)
    x0 = np.random.default_rng(2).normal(scale=0.01, size=12)
    for db, diverges in ((tau_y.gain_margin_db + 0.5, True), (tau_y.gain_margin_db - 0.5,
                                                                False)):
        x = _tick_simulation(d, 500.0, 125.0, False, x0, 801, tau_y_gain=10 ** (db / 20))
        growth = np.abs(x[800]).max() / np.abs(x[400]).max()   # over 100 position periods
        assert (growth > 10.0) if diverges else (growth < 1.5), (db, growth)
    # unstable loops have no margins
    bad = periodic_margins("tau_y", hover.replace("digital.attitude_rate", 500.0,
                                                  "digital.position_rate", 100.0))
    assert not bad.stable and bad.spectral_radius == pytest.approx(1.03398, abs=1e-5)
    assert (bad.gain_margin_db, bad.delay_ticks) == (0.0, 0)


def test_the_explorer_shows_the_sampled_loop_of_the_analysis(hover):
    """One definition, two uses: the explorer's loop of a sampled design, and its sample
    time on the paper's design, are loop_transfer's sampled loop (same margins, 1e-9)."""
    from qarm_ctrl.explore.compute import linear_views, sampled_closed_loop

    d = hover.replace("digital.attitude_rate", 500.0, "digital.computation_delay", True)
    v = _quiet(linear_views, d, "tau_z", nyquist=False)
    m = _quiet(allmargin, d.loop("tau_z"))
    assert v.sample_time == 0.002
    assert v.margins.binding_delay_margin == pytest.approx(m.binding_delay_margin, rel=1e-9)
    w = _quiet(linear_views, hover, "tau_x", sample_time=0.002, nyquist=False)
    n = _quiet(allmargin, hover.replace("digital.attitude_rate", 500.0).loop("tau_x"))
    assert w.margins.binding_phase_margin == pytest.approx(n.binding_phase_margin, rel=1e-9)
    cl = sampled_closed_loop(d.replace("digital.position_rate", 100.0))
    assert cl.dt == 0.01
