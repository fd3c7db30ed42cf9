"""Estimators: the complementary filter's complementary property, bias rejection and
convergence; the Kalman filter's gain against the Riccati recursion and python-control's
dlqe, its error covariance against a Monte-Carlo run, its latency handling against the
filter without latency; each linear block against its nonlinear estimator for small
signals; the sensors' linear block against the nonlinear vehicle model; discretize
against the matrix exponential and python-control's sample_system."""

import math

import control
import numpy as np
import pytest

from qarm_ctrl.model.kinematics import STATE_NAMES, rotation_zyx
from qarm_ctrl.sensing.discrete import discretize
from qarm_ctrl.sensing.estimators import (
    ESTIMATED,
    ComplementaryFilter,
    PositionKalmanFilter,
    _rotation,
    accelerometer_angles,
    world_acceleration,
)
from qarm_ctrl.sensing.sensors import Accelerometer, PositionFix

G = 9.81


def _freq_response(sys, out, inp, w):
    i = list(sys.input_labels).index(inp)
    o = list(sys.output_labels).index(out)
    return np.array([sys(1j * wk)[o, i] for wk in w])


# -- complementary filter -------------------------------------------------------------
def test_complementary_filter_low_pass_plus_high_pass_is_one():
    cf = ComplementaryFilter(tilt_bandwidth=0.7, yaw_bandwidth=0.3, damping=0.8)
    lin = cf.linear_block()
    w = np.logspace(-3, 3, 25)
    s = 1j * w
    kp, ki = cf.gains
    for angle, rate, ref, ref_gain, k in (("theta_hat", "wy_gyro", "fx_acc", -G, 1),
                                          ("phi_hat", "wx_gyro", "fy_acc", G, 0),
                                          ("psi_hat", "wz_gyro", "psi_heading", 1.0, 2)):
        # a true angle theta seen by both: the gyro reads s*theta, the reference
        # ref_gain*theta (the accelerometer of an unaccelerated body: fx = -g theta)
        H = s * _freq_response(lin, angle, rate, w)
        L = ref_gain * _freq_response(lin, angle, ref, w)
        assert np.allclose(H + L, 1.0, rtol=0, atol=1e-12)
        # L is the low-pass (kp s + ki)/(s^2 + kp s + ki) (an independent formula)
        assert np.allclose(L, (kp[k] * s + ki[k]) / (s**2 + kp[k] * s + ki[k]), atol=1e-12)
        assert abs(L[0] - 1) < 1e-2 and abs(L[-1]) < 2e-3 and abs(H[0]) < 1e-2
    # a constant gyro bias moves neither the angle nor the rate estimate in steady state
    dc = lin(0)  # evaluated at s = 0
    gi = list(lin.input_labels).index("wy_gyro")
    for out in ("theta_hat", "wy_hat"):
        assert abs(dc[list(lin.output_labels).index(out), gi]) < 1e-12


def test_complementary_filter_linear_block_is_the_jacobian_of_its_equations():
    cf = ComplementaryFilter()
    lin = cf.linear_block()
    x0, u0 = cf.hover_state(), cf.hover_input()
    h = 1e-6
    A = np.column_stack([(cf.derivative(x0 + h * e, u0) - cf.derivative(x0 - h * e, u0))
                         / (2 * h) for e in np.eye(6)])
    B = np.column_stack([(cf.derivative(x0, u0 + h * e) - cf.derivative(x0, u0 - h * e))
                         / (2 * h) for e in np.eye(7)])
    assert np.allclose(A, lin.A, atol=1e-8) and np.allclose(B, lin.B, atol=1e-8)
    # the discrete step's Jacobian is the zero-order-hold discretisation, exactly
    d = discretize(lin, 1 / cf.rate)
    Ad = np.column_stack([(cf.step(x0 + h * e, u0) - cf.step(x0 - h * e, u0)) / (2 * h)
                          for e in np.eye(6)])
    Bd = np.column_stack([(cf.step(x0, u0 + h * e) - cf.step(x0, u0 - h * e)) / (2 * h)
                          for e in np.eye(7)])
    assert np.allclose(Ad, d.A, atol=1e-9) and np.allclose(Bd, d.B, atol=1e-9)


def test_complementary_filter_matches_its_linear_block_for_small_signals():
    cf = ComplementaryFilter(rate=500.0)
    d = discretize(cf.linear_block(), 1 / cf.rate)
    rng = np.random.default_rng(2)
    n, eps = 4000, 1e-7
    t = np.arange(n) / cf.rate
    du = np.column_stack([eps * np.sin((k + 1) * 0.9 * t + rng.uniform(0, 6)) for k in range(7)])
    du[:, 3:6] *= G                                          # specific-force scale
    _, y = cf.run(cf.hover_state(), cf.hover_input() + du)
    y_lin = control.forced_response(d, U=du.T, X0=np.zeros(6)).outputs.T
    assert np.max(np.abs(y - y_lin)) <= 1e-6 * np.max(np.abs(y_lin))


def test_complementary_filter_converges_to_a_large_tilt_and_the_gyro_bias():
    cf = ComplementaryFilter(tilt_bandwidth=2.0, yaw_bandwidth=2.0, rate=200.0)
    euler = np.array([0.4, -0.3, 2.9])
    bias = np.array([0.01, -0.02, 0.005])
    R = rotation_zyx(*euler)                                  # the model's own rotation
    f = R.T @ np.array([0.0, 0.0, G])                         # at rest: gravity only
    u = np.concatenate([bias, f, [euler[2]]])
    xs, ys = cf.run(np.zeros(6), np.tile(u, (200 * 30, 1)))  # 30 s
    assert np.allclose(xs[-1], np.concatenate([euler, bias]), atol=1e-8)
    assert np.allclose(ys[-1][3:], 0.0, atol=1e-8)            # rates: bias removed


def test_rotation_and_accelerometer_angles_agree_with_the_model():
    rng = np.random.default_rng(1)
    for _ in range(20):
        e = rng.uniform(-1.2, 1.2, 3)
        assert np.allclose(_rotation(*e), rotation_zyx(*e), atol=1e-14)
        f = rotation_zyx(*e).T @ np.array([0.0, 0.0, G])
        assert np.allclose(accelerometer_angles(f), e[:2], atol=1e-12)
        assert np.allclose(world_acceleration(f, e, G), 0.0, atol=1e-12)


def test_estimators_cover_the_states_the_controller_measures():
    from qarm_ctrl.controller.wiring import MEASURED
    assert set(ESTIMATED) == set(MEASURED)
    assert all(s in STATE_NAMES for s in ESTIMATED)


# -- Kalman filter --------------------------------------------------------------------
def test_kalman_gain_is_the_limit_of_the_riccati_recursion_and_dlqe():
    kf = PositionKalmanFilter(position=PositionFix.preset("rtk-gnss"))
    for axis in range(3):
        seq = kf.gain_sequence(axis, 400, P0=np.diag([1.0, 1.0, 0.1]))
        assert np.allclose(seq[-1], kf.gain[axis], rtol=1e-9, atol=0)
        # python-control's dlqe (predictor form: L = F K)
        L, P, _ = control.dlqe(kf.F_fix, np.eye(3), kf.H, kf.Q_fix, kf.R[axis])
        assert np.allclose(np.ravel(L), kf.F_fix @ kf.gain[axis], rtol=1e-8)
        assert np.allclose(P, kf.P_prior[axis], rtol=1e-8)


def test_kalman_error_covariance_matches_a_monte_carlo_run():
    acc = Accelerometer(rate=200.0)
    fix = PositionFix(rate=20.0, noise_horizontal=0.003, noise_vertical=0.009, latency=0.0)
    kf = PositionKalmanFilter(acc, fix)
    runs, seg = 500, 1000                   # independent runs; IMU samples per segment
    T = 1 / acc.rate
    sigma_a = acc.noise_density * math.sqrt(acc.rate / 2)
    walk = acc.bias_random_walk * math.sqrt(T)
    # Truth: at rest at the origin (world = body axes, yaw 0), so the accelerometer reads
    # its bias plus white noise -- the filter's model exactly.  The slowest error mode
    # decays with a 1.1 s time constant: sample every 2 s after 10 s; the correlation of
    # successive samples (< 0.16) inflates the variance estimates' variance by < 5 %.
    rng = np.random.default_rng(9)
    x = np.zeros((runs, 3, 3))
    b = np.zeros((runs, 3))
    take = set(range(int(10 / T), int(50 / T) + 1, int(2 / T)))
    errors = []
    for start in range(0, int(50 / T) + 1, seg):
        steps = np.arange(start, start + seg)
        bias = b + np.cumsum(walk * rng.standard_normal((seg, runs, 3)), axis=0)
        bias = np.concatenate([b[None], bias[:-1]])         # bias at each sample
        a = bias + sigma_a * rng.standard_normal((seg, runs, 3))
        fixes = fix.noise_std * rng.standard_normal((seg // kf.N, runs, 3))
        out = kf.run(x, a, fixes)
        for i, k in enumerate(steps):
            if k in take:
                e = out[i].copy()
                e[..., 2] -= bias[i]
                errors.append(e)
        x = np.einsum('ij,...j->...i', kf.F, out[-1]) + a[-1][..., None] * kf.G  # next start
        b = bias[-1] + walk * rng.standard_normal((runs, 3))
    err = np.array(errors)                                   # (instants, runs, 3, 3)
    samples = err.shape[0] * runs
    tol = 5 * math.sqrt(2 * 1.05 / samples)                  # 5 standard errors (7.1 %)
    for axis in range(3):
        e = err[:, :, axis, :].reshape(-1, 3)
        cov = e.T @ e / samples
        P = kf.P_post[axis]
        assert np.allclose(np.diag(cov) / np.diag(P), 1.0, atol=tol), (axis, cov, P)
        rho = P[0, 1] / math.sqrt(P[0, 0] * P[1, 1])
        rho_mc = cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])
        assert abs(rho_mc - rho) < 5 * (1 - rho**2) / math.sqrt(samples)


def _kf_data(kf, n, seed=0, scale=1.0):
    rng = np.random.default_rng(seed)
    a = scale * 0.3 * rng.standard_normal((n, 3))
    fixes = scale * rng.standard_normal((n // kf.N + 2, 3))
    return a, fixes


@pytest.mark.parametrize("latency", [0.003, 0.010, 0.027])
def test_late_fixes_give_the_filter_that_had_them_on_time(latency):
    fix = PositionFix(rate=100.0, noise_horizontal=0.01, noise_vertical=0.02, latency=latency)
    late = PositionKalmanFilter(position=fix)
    now = PositionKalmanFilter(position=fix.replace(latency=0.0))
    assert np.allclose(late.gain, now.gain)
    a, fixes = _kf_data(late, 600)
    x0 = late.initial_state((1.0, 2.0, 3.0))
    out_late = late.run(x0, a, fixes)
    for k in (150, 233, 305, 599):
        arrived = (k - late.delay) // late.N + 1            # fixes that have arrived by k
        ref = now.run(x0, a[: k + 1], fixes[:arrived])
        assert np.allclose(out_late[k], ref[k], rtol=0, atol=1e-12)


@pytest.mark.parametrize("rate, latency", [(100.0, 0.0), (100.0, 0.010), (100.0, 0.013),
                                           (10.0, 0.050), (50.0, 0.045)])
def test_kalman_linear_block_matches_the_filter(rate, latency):
    fix = PositionFix(rate=rate, noise_horizontal=0.02, noise_vertical=0.04, latency=latency)
    kf = PositionKalmanFilter(position=fix)
    block = kf.linear_block()
    assert block.dt == pytest.approx(1 / rate)
    frames = 60
    rng = np.random.default_rng(4)
    eps = 1e-7
    # held per fix period: specific-force and attitude deviations, fixes
    du = eps * rng.standard_normal((frames, 8))
    du[:, 0:3] *= G
    held = np.repeat(du, kf.N, axis=0)
    f = np.array([0.0, 0.0, G]) + held[:, 0:3]
    euler = np.column_stack([held[:, 3], held[:, 4], np.zeros(len(held))])
    a = np.array([world_acceleration(fk, ek, G) for fk, ek in zip(f, euler, strict=True)])
    out = kf.run(kf.initial_state((0.0, 0.0, 0.0)), a, du[:, 5:8])
    y = out[:: kf.N][:, :, 0:2].transpose(0, 2, 1).reshape(frames, 6)
    y_lin = control.forced_response(block, U=du.T, X0=np.zeros(block.nstates)).outputs.T
    assert np.max(np.abs(y - y_lin)) <= 1e-6 * np.max(np.abs(y_lin))


@pytest.mark.parametrize("rate, latency", [(100.0, 0.0), (100.0, 0.010), (100.0, 0.013),
                                           (10.0, 0.050), (1000.0, 0.002)])
def test_kalman_tick_blocks_are_the_filter_at_every_imu_sample(rate, latency):
    """The per-tick blocks of the sampled loop against ``run`` (and so the compiled step the
    engine runs): the filter is linear, so exactly, on random accelerations, attitude
    estimates and fixes at every IMU sample (fixes read only at their own samples)."""
    fix = PositionFix(rate=rate, noise_horizontal=0.02, noise_vertical=0.04, latency=latency)
    kf = PositionKalmanFilter(position=fix)
    blocks = kf.tick_blocks()
    assert len(blocks) == kf.N and blocks[0].dt == pytest.approx(kf.T)
    rng = np.random.default_rng(5)
    n = 40 * kf.N + kf.delay
    u = rng.standard_normal((n, 8))                  # f (3), phi_hat, theta_hat, fix (3)
    a = u[:, 0:3] + G * np.column_stack([u[:, 4], -u[:, 3], np.zeros(n)])
    x0 = rng.standard_normal((3, kf.nx))
    out = kf.run(x0, a, u[:: kf.N, 5:8])
    ref = out[:, :, 0:2].transpose(0, 2, 1).reshape(n, 6)
    # the blocks' state: the estimates at k - delay .. k, then the fixes of k-1 .. k-delay;
    # started with every stored estimate x0 and the fixes in flight equal to its
    # positions, so that before the first fix arrives (k < delay) no correction acts,
    # as in run
    X = np.concatenate([np.tile(x0.ravel(), kf.delay + 1), np.tile(x0[:, 0], kf.delay)])
    y = np.empty((n, 6))
    for k in range(n):
        b = blocks[k % kf.N]
        y[k] = b.C @ X + b.D @ u[k]
        X = b.A @ X + b.B @ u[k]
    assert np.max(np.abs(y - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_kalman_filter_refuses_rates_and_latencies_it_cannot_run():
    with pytest.raises(ValueError, match=r"sensors\.position\.rate"):
        PositionKalmanFilter(Accelerometer(rate=1000.0), PositionFix(rate=30.0))
    with pytest.raises(ValueError, match=r"sensors\.position\.latency"):
        PositionKalmanFilter(Accelerometer(rate=1000.0), PositionFix(latency=0.0105))
    with pytest.raises(ValueError, match=r"sensors\.position\.noise_vertical"):
        PositionKalmanFilter(Accelerometer(rate=1000.0), PositionFix(noise_vertical=0.0))
    with pytest.raises(ValueError, match=r"estimators\.attitude\.tilt_bandwidth"):
        ComplementaryFilter(tilt_bandwidth=-1.0)


# -- the sensors' linear block ---------------------------------------------------------
def test_measurement_block_matches_the_nonlinear_model_and_is_blind_to_tilt():
    from qarm_ctrl.linear.linearize import linearize_hover
    from qarm_ctrl.linear.trim import hover_trim
    from qarm_ctrl.model.coupled import prescribed_state_derivative
    from qarm_ctrl.params import QuadArmParams
    from qarm_ctrl.sensing.measurement import measurement_block

    p = QuadArmParams()
    plant = linearize_hover(p)                               # locked joint, arm hanging
    block = measurement_block(plant, p.g)
    trim = hover_trim(p)
    x_star = np.asarray(trim.states, float)
    u_star = np.asarray(trim.inputs, float)
    names_x = list(plant.state_labels)
    names_u = list(plant.input_labels)
    rng = np.random.default_rng(6)
    eps = 1e-6
    dx = eps * rng.standard_normal(len(names_x))
    du = eps * rng.standard_normal(len(names_u)) * np.array([10, 1, 1, 1, 1, 1, 1])
    # nonlinear: the joint held (ddq1 = 0), the specific force at the body origin
    x = x_star.copy()
    for i, s in enumerate(names_x):
        x[STATE_NAMES.index(s)] += dx[i]
    inputs = np.array([u_star[0], u_star[1], u_star[2], u_star[3], 0.0, 0.0, 0.0, 0.0])
    for i, s in enumerate(names_u):
        inputs[("T", "tau_x", "tau_y", "tau_z", "ddq1", "fe_x", "fe_y", "fe_z").index(s)] += du[i]
    xdot, _ = prescribed_state_derivative(x, inputs, p)
    R = rotation_zyx(*x[3:6])
    f = R.T @ (xdot[6:9] + np.array([0.0, 0.0, p.g]))
    y = block.D @ np.concatenate([dx, du, np.zeros(block.noutputs)])
    o = list(block.output_labels)
    df = f - np.array([0.0, 0.0, p.g])
    assert np.allclose(y[o.index("fx_acc"): o.index("fz_acc") + 1], df, rtol=0,
                       atol=1e-6 * np.max(np.abs(df)))
    assert np.allclose(y[o.index("wx_gyro"): o.index("wz_gyro") + 1], x[9:12] - x_star[9:12])
    # a tilt alone: the hovering quadrotor accelerates with it, the accelerometer reads 0
    tilt = np.zeros(len(names_x))
    tilt[names_x.index("theta")] = 1.0
    tilt[names_x.index("phi")] = -0.5
    y_tilt = block.D @ np.concatenate([tilt, np.zeros(len(names_u) + block.noutputs)])
    assert np.allclose(y_tilt[o.index("fx_acc"): o.index("fz_acc") + 1], 0.0, atol=1e-12)


# -- discretize ------------------------------------------------------------------------
def test_discretize_zoh_is_the_matrix_exponential_and_python_controls_sampling():
    from scipy.linalg import expm
    cf = ComplementaryFilter()
    lin = cf.linear_block()
    Ts = 2e-3
    d = discretize(lin, Ts)
    n, m = lin.nstates, lin.ninputs
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = lin.A, lin.B
    E = expm(aug * Ts)
    assert np.allclose(d.A, E[:n, :n], atol=1e-14) and np.allclose(d.B, E[:n, n:], atol=1e-14)
    assert list(d.input_labels) == list(lin.input_labels)
    assert list(d.output_labels) == list(lin.output_labels)
    assert list(d.state_labels) == list(lin.state_labels) and d.dt == Ts
    for method, ref in (("zoh", "zoh"), ("bilinear", "tustin"), ("foh", "foh")):
        ours = discretize(lin, Ts, method)
        theirs = control.sample_system(lin, Ts, method=ref)
        w = np.logspace(-2, 2.5, 9)
        z = np.exp(1j * w * Ts)
        assert np.allclose([ours(zk) for zk in z], [theirs(zk) for zk in z], atol=1e-10)


@pytest.mark.parametrize("kwargs, match", [
    ({"Ts": 0.0}, "Ts"), ({"Ts": float("nan")}, "Ts"), ({"Ts": 0.01, "method": "euler"},
                                                          "method"),
])
def test_discretize_refuses_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        discretize(ComplementaryFilter().linear_block(), **kwargs)
    with pytest.raises(ValueError, match="continuous"):
        discretize(discretize(ComplementaryFilter().linear_block(), 0.01), 0.01)


def test_kalman_continuous_block_is_the_limit_of_the_discrete_filter():
    errors = []
    for rate in (100.0, 1000.0, 10000.0):
        kf = PositionKalmanFilter(Accelerometer(rate=rate),
                                  PositionFix(rate=rate, noise_horizontal=0.01,
                                              noise_vertical=0.02, latency=0.0))
        block = kf.continuous_block()
        assert control.isctime(block, strict=True)
        assert list(block.input_labels) == list(kf.linear_block().input_labels)
        for axis in range(3):
            # python-control's lqe solves the same Kalman-Bucy problem independently
            n = kf.nx
            A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]])
            Qc = np.diag([0.0, kf.accel.noise_density**2 / 2, kf.accel.bias_random_walk**2])
            L, _, _ = control.lqe(A, np.eye(n), np.eye(1, n), Qc, kf.R[axis] / rate)
            assert np.allclose(np.ravel(L), kf.gain_continuous[axis], rtol=1e-8)
        # gain per second of the discrete filter -> the continuous gain, error ~ 1/rate
        errors.append(np.max(np.abs(kf.gain * rate / kf.gain_continuous - 1)))
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-3
    assert errors[1] / errors[2] > 5


def test_estimator_config_table():
    from qarm_ctrl.sensing.estimators import EstimatorConfig
    from qarm_ctrl.sensing.sensors import SensorSuite

    cfg = EstimatorConfig.from_dict({"estimators.attitude.yaw_bandwidth": 0.3,
                                     "position": {"estimate_bias": False}})
    assert EstimatorConfig.from_dict(cfg.to_dict()) == cfg
    assert EstimatorConfig() == EstimatorConfig.from_dict({})
    cf, kf = cfg.build(SensorSuite.from_dict({"gyro.rate": 500.0, "accel.rate": 500.0}), g=9.8)
    assert (cf.yaw_bandwidth, cf.rate, cf.g, kf.nx, kf.N) == (0.3, 500.0, 9.8, 2, 5)
    for values, key in (({"attitude.tilt_bandwidth": -0.1}, "estimators.attitude.tilt_bandwidth"),
                        ({"attitude": {"damping": float("nan")}}, "estimators.attitude.damping"),
                        ({"position.estimate_bias": "yes"}, "estimators.position.estimate_bias"),
                        ({"position.bias": True}, "estimators.position.bias")):
        with pytest.raises(ValueError, match=key.replace(".", r"\.")):
            EstimatorConfig.from_dict(values, source="design.toml")
