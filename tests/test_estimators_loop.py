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


# -- the sampled loop -----------------------------------------------------------------------
class _TickLoop:
    """The sampled loop with estimators tick by tick, written from the pieces: the plant
    and the controller blocks sampled by python-control's ``sample_system``, the sensors'
    hover block (specific force from the left: the previous tick's commands), the heading
    held between its samples, the complementary filter's ZOH twin and the compiled Kalman
    step the simulation runs (``kernels.kalman_step_kernel``, on its ring of estimates and
    the engine's buffer of fixes).  State: one flat vector; ``step(X, k)`` is tick k."""

    def __init__(self, design: Design):
        from qarm_ctrl.sensing.kernels import kalman_arrays

        p, s, dig = design.params, design.sensors, design.digital
        base = dig.base_rate(s)
        self.dt = dt = 1.0 / base
        self.g = p.g
        ctrl = design.controller_blocks()
        plant = linearize_hover(p, q1=Q1, joint="locked", name="plant")
        self.Pd = control.sample_system(plant, dt, "zoh")
        self.meas = measurement_block(plant, p.g)
        cf, kf = design.estimators.build(s, p.g)
        self.cf = control.sample_system(cf.linear_block(), dt, "zoh")
        self.kf = kf
        self.F, self.G, self.K, self.Fpow = kalman_arrays(kf)
        tk = dig.ticks(s)
        self.na, self.np_ = tk["attitude"], tk["position"]
        st = s.ticks(base)
        self.nh, self.nf, self.delay = st["heading"], st["position"], kf.delay
        self.nbuf = self.delay // self.nf + 2
        self.outer = control.sample_system(ctrl.outer, self.np_ * dt, "zoh")
        self.inner = control.sample_system(ctrl.inner, self.na * dt, "zoh")
        self.law = ctrl.command_linear
        sizes = {"x": 12, "u_prev": 7, "cf": 6, "head": 1,
                 "ring": (self.delay + 1) * 3 * kf.nx, "fixbuf": self.nbuf * 3,
                 "outer": self.outer.nstates, "inner": self.inner.nstates,
                 "ax_d": 3, "law": 4, "tau": 3}
        self.sl, n = {}, 0
        for k, m in sizes.items():
            self.sl[k] = slice(n, n + m)
            n += m
        self.n = n

    def step(self, X: np.ndarray, k: int) -> np.ndarray:
        from qarm_ctrl.sensing.kernels import kalman_step_kernel

        sl, kf = self.sl, self.kf
        X = X.copy()
        x = X[sl["x"]]
        # sensors at t_k: states, and the inputs held over the step that ends at t_k
        nmeas = len(self.meas.input_labels) - 11
        y = self.meas.D[:, :19] @ np.concatenate([x, X[sl["u_prev"]]])
        del nmeas
        gyro, acc, head, fix = y[0:3], y[3:6], y[6], y[7:10]
        if k % self.nh == 0:
            X[sl["head"]] = head
        u_cf = np.concatenate([gyro, acc, X[sl["head"]]])
        xc = X[sl["cf"]]
        cf_out = self.cf.C @ xc + self.cf.D @ u_cf           # phi, theta, psi, w hats
        X[sl["cf"]] = self.cf.A @ xc + self.cf.B @ u_cf
        # the Kalman filter: the world acceleration a = f + g (theta_hat, -phi_hat, 0)
        a = acc + self.g * np.array([cf_out[1], -cf_out[0], 0.0])
        ring = X[sl["ring"]].reshape(self.delay + 1, 3, kf.nx).copy()
        buf = X[sl["fixbuf"]].reshape(self.nbuf, 3).copy()
        if k % self.nf == 0:
            buf[(k // self.nf) % self.nbuf] = fix
        has = k >= self.delay and (k - self.delay) % self.nf == 0
        jf = ((k - self.delay) // self.nf) % self.nbuf if has else 0
        out = np.empty((3, kf.nx))
        kalman_step_kernel(ring, k, a, buf[jf].copy(), has, self.delay, self.F, self.G,
                           self.K, self.Fpow, out)
        X[sl["ring"]], X[sl["fixbuf"]] = ring.ravel(), buf.ravel()
        hat = {"phi": cf_out[0], "theta": cf_out[1], "psi": cf_out[2], "wx": cf_out[3],
               "wy": cf_out[4], "wz": cf_out[5], "x": out[0, 0], "y": out[1, 0],
               "z": out[2, 0], "vx": out[0, 1], "vy": out[1, 1], "vz": out[2, 1]}
        # the controller groups, references zero
        if k % self.np_ == 0:
            u = np.array([0.0] * 6 + [hat[s] for s in ("x", "y", "z", "vx", "vy", "vz")])
            xo = X[sl["outer"]]
            X[sl["ax_d"]] = self.outer.C @ xo + self.outer.D @ u
            X[sl["outer"]] = self.outer.A @ xo + self.outer.B @ u
        if k % self.na == 0:
            ax = X[sl["ax_d"]]
            X[sl["law"]] = np.asarray(self.law.D) @ np.array([*ax, hat["psi"], 0.0])
            T, phi_d, theta_d, psi_d = X[sl["law"]]
            u = np.array([phi_d, theta_d, psi_d, hat["phi"], hat["theta"], hat["psi"],
                          hat["wx"], hat["wy"], hat["wz"], 0.0, 0.0])
            xi = X[sl["inner"]]
            X[sl["tau"]] = self.inner.C @ xi + self.inner.D @ u
            X[sl["inner"]] = self.inner.A @ xi + self.inner.B @ u
        wrench = np.concatenate([X[sl["law"]][:1], X[sl["tau"]], np.zeros(3)])
        X[sl["x"]] = self.Pd.A @ x + self.Pd.B @ wrench
        X[sl["u_prev"]] = wrench
        return X


def _sampled_design(**keys) -> Design:
    return Design.paper("hover").replace("digital.estimation", "estimators",
                                         "digital.attitude_rate", 500.0,
                                         "digital.position_rate", 100.0, *sum(
                                             keys.items(), ()))


def test_sampled_closed_loop_with_estimators_is_the_tick_by_tick_loop():
    # latency 9 ms: the tick loop's ring (10 estimates) and fix buffer (2) repeat with the
    # loop's period (20 ticks: the 50 Hz heading), so its own period map is comparable
    d = _sampled_design(**{"sensors.position.latency": 0.009})
    cl = d.closed_loop()
    assert cl.dt == pytest.approx(0.020)
    tl = _TickLoop(d)
    P = round(cl.dt / tl.dt)
    # the free response from a plant state: the lifted loop against the tick loop
    rng = np.random.default_rng(3)
    x0 = rng.standard_normal(12) * 1e-2
    X = np.zeros(tl.n)
    X[tl.sl["x"]] = x0
    Z = np.zeros(cl.nstates)
    Z[:12] = x0
    assert list(cl.state_labels[:12]) == [f"plant_{s}" for s in MEASURED]
    worst = 0.0
    for j in range(60):
        worst = max(worst, np.abs(Z[:12] - X[tl.sl["x"]]).max())
        for i in range(P):
            X = tl.step(X, j * P + i)
        Z = cl.A @ Z
    assert worst < 1e-9 * np.abs(x0).max()
    # the period map of the tick loop, built from unit vectors: the same spectral radius
    M = np.column_stack([_period(tl, e, P) for e in np.eye(tl.n)])
    rho_tick = np.abs(np.linalg.eigvals(M)).max()
    rho = np.abs(np.linalg.eigvals(cl.A)).max()
    assert rho_tick == pytest.approx(rho, rel=1e-9)


def _period(tl: _TickLoop, X: np.ndarray, P: int) -> np.ndarray:
    for k in range(P):
        X = tl.step(X, k + P)     # a steady-state period (k >= the fix latency)
    return X


def _fast_sensors(rate: float) -> dict:
    """Every sensor at ``rate``, the fix without latency: the sampled loop is LTI."""
    return {f"sensors.{s}.rate": rate for s in ("gyro", "accel", "heading", "position",
                                                "encoder")} | {"sensors.position.latency": 0.0}


@pytest.mark.slow
def test_the_sampled_loop_with_estimators_tends_to_the_continuous_one():
    """Every rate f (sensors, estimators, controller) rising: the margins of the sampled loop
    approach the continuous loop's (the same suite: the Kalman-Bucy filter of the same
    rates) at first order.  Measured once: tau_y's phase margin misses by 21.9, 5.3, 1.3 deg
    at 1, 4, 16 kHz, its delay margin by 1.5 T; ay's by 2.4, 0.58, 0.14 deg."""
    errors = {}
    for f in (1000.0, 4000.0):
        cont = Design.paper("hover").replace("digital.estimation", "estimators",
                                             *sum(_fast_sensors(f).items(), ()))
        samp = cont.replace("digital.attitude_rate", f)
        for p in ("tau_y", "ay"):
            mc, ms = cont.margins(p), samp.margins(p)
            assert ms.dt == pytest.approx(1.0 / f)
            errors[f, p] = (abs(np.min(ms.phase_margin) - np.min(mc.phase_margin)),
                            np.min(mc.delay_margin) - np.min(ms.delay_margin))
        # the pitch loop's delay margin: within a few ticks (1.5 T at 1, 4 and 16 kHz,
        # 2.5 T at 8 kHz: measured)
        assert 0.0 < errors[f, "tau_y"][1] <= 3.0 / f, f
    for p in ("tau_y", "ay"):
        assert errors[4000.0, p][0] < errors[1000.0, p][0] / 3.0, p   # ~1/f
    assert errors[4000.0, "tau_y"][0] < 6.0


@pytest.mark.slow
def test_margins_with_estimators_exact_where_the_loop_is_lti_and_periodic_otherwise():
    from qarm_ctrl.analysis.margins import allmargin
    from qarm_ctrl.controller.loops import loop_transfer, periodic_margins

    # every sensor and the controller at 1 kHz: the loop is LTI, allmargin is exact, and
    # the periodic margins are its gain margins and ceil(DM / T) ticks
    lti = Design.paper("hover").replace("digital.estimation", "estimators",
                                        "digital.attitude_rate", 1000.0,
                                        *sum(_fast_sensors(1000.0).items(), ()))
    L = lti.loop("tau_x")
    assert L.dt == pytest.approx(1e-3)
    m = allmargin(L)
    per = periodic_margins("tau_x", lti, max_delay_ticks=20)
    gm = 20 * np.log10(m.gain_margin)            # the closest crossings either side of 0 dB
    assert per.gain_reduction_margin_db == pytest.approx(max(gm[gm < 0]), abs=1e-6)
    assert per.gain_margin_db == pytest.approx(min(gm[gm > 0]), abs=1e-6)
    assert per.delay_ticks == math.ceil(np.min(m.delay_margin) / 1e-3)
    # the default suite (fix 100 Hz with 10 ms latency, heading 50 Hz) at 500 Hz: periodic
    # over 20 ms; no loop transfer: the periodic loop's margins against a constant
    # complex gain at the held command (docs/analysis.md §18; tests/test_sampled_analysis.py)
    d = Design.paper("hover").replace("digital.estimation", "estimators",
                                      "digital.attitude_rate", 500.0,
                                      "requirements.delay_margin_s", 0.004)  # 10 ticks
    with pytest.raises(ValueError, match=r"repeats every 20 base ticks.*periodic_margins"):
        loop_transfer("tau_x", d)
    dm = d.margins("ax")
    assert dm.stable and dm.period == pytest.approx(0.02) and dm.base_dt == 1e-3
    assert dm.spectral_radius == pytest.approx(
        np.abs(np.linalg.eigvals(d.closed_loop().A)).max(), rel=1e-12)
    assert len(dm.gain_margin) == 2 and dm.gain_margin.min() < 1 < dm.gain_margin.max()
    assert dm.delay_margin[0] == pytest.approx((dm.delay_ticks - 1) * 1e-3)
    assert np.isfinite(dm.phase_margin).all() and "phase_margin" in dm.exact
