"""A payload at the end effector, picked up mid-run (issue 12 item 7; docs/assumptions.md
§27).

Independent references: the paper's Newton--Euler recursion (written separately, the
payload as one more body at the end of the chain) against the Kane model derived with
the payload particle (1e-10); total energy with gravity and no inputs, computed by the
kinematics module plus the payload's own 1/2 m v_E^2 + m g z_E, along DOP853
integrations; statics by hand; at the pick-up, the linear and angular momentum of
vehicle plus payload computed from each body's velocity (kinematics module), not from
the mass matrix the jump is solved with.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from qarm_ctrl import QuadArmParams
from qarm_ctrl.model.coupled import pickup_jump, prescribed_state_derivative, state_derivative
from qarm_ctrl.model.kinematics import (
    angular_momentum,
    arm_kinematics,
    kinetic_energy,
    linear_momentum,
    potential_energy,
)
from qarm_ctrl.model.newton_euler import newton_euler_wrench, quadrotor_residual
from qarm_ctrl.simulation import Scenario, load_scenario, simulate

HEAVY_ARM = QuadArmParams(m_1=0.3, I_x1=0.004, I_y1=0.004, I_z1=0.002, m_2=0.8,
                          I_x2=0.006, I_y2=0.03, I_z2=0.025, L_1=0.15, L_2=0.6)


def _random_case(rng, params):
    x = rng.uniform(-1, 1, 14) * np.array([5, 5, 5, 1.2, 1.2, 3, 2, 2, 2, 3, 3, 3, 3, 3])
    u = rng.uniform(-1, 1, 8) * np.array([10, 1, 1, 1, 1, 1, 1, 1])
    u[0] += params.m_total * params.g
    return x, u


@pytest.mark.parametrize("params", [QuadArmParams(), HEAVY_ARM], ids=["paper", "heavy"])
@pytest.mark.parametrize("mass", [0.05, 0.7])
def test_newton_euler_with_the_payload_reproduces_the_kane_model(params, mass):
    """Kane's accelerations with the payload particle, fed to the recursion with the
    payload as a body at the tip: the quadrotor's residual vanishes and the joint
    torque is the one applied (1e-10 of the terms' size), for the torque-driven joint
    and for the prescribed one (whose torque the Kane solve reports)."""
    rng = np.random.default_rng(5)
    for _ in range(40):
        x, u = _random_case(rng, params)
        xdot = state_derivative(x, u, params, payload=mass)
        fe = u[5:8]
        scale = (params.m_total + mass) * (params.g + np.abs(xdot[6:9]).max()) + np.abs(
            u).max() + 1.0
        r = quadrotor_residual(x, xdot, u[0], u[1:4], fe, params, payload=mass)
        np.testing.assert_allclose(r, 0.0, atol=1e-10 * scale)
        w = newton_euler_wrench(x, xdot, fe, params, payload=mass)
        assert w.tau_j == pytest.approx(u[4], abs=1e-10 * scale)
        up = u.copy()
        up[4] = rng.uniform(-2, 2)                   # ddq1 imposed
        xdot_p, tau_j = prescribed_state_derivative(x, up, params, payload=mass)
        r = quadrotor_residual(x, xdot_p, up[0], up[1:4], fe, params, payload=mass)
        np.testing.assert_allclose(r, 0.0, atol=1e-10 * scale)
        assert newton_euler_wrench(x, xdot_p, fe, params, payload=mass).tau_j == \
            pytest.approx(tau_j, abs=1e-10 * scale)
        # and the payload changes the answer (it is not a term that vanishes)
        assert np.abs(state_derivative(x, u, params) - xdot).max() > 1e-3


def test_jacobians_with_a_payload_are_central_differences():
    """The generated exact Jacobians with 0.3 kg at the end effector against central
    differences of the state derivative with it (step 1e-6; 1e-6 of the entries' scale)
    -- and they differ from the Jacobians without it."""
    from qarm_ctrl.model.coupled import dynamics_jacobians

    p, mass = HEAVY_ARM, 0.3
    rng = np.random.default_rng(8)
    x, u = _random_case(rng, p)
    A, B, _ = dynamics_jacobians(x, u, p, payload=mass)
    h = 1e-6
    A_fd = np.column_stack([(state_derivative(x + h * e, u, p, payload=mass)
                             - state_derivative(x - h * e, u, p, payload=mass)) / (2 * h)
                            for e in np.eye(14)])
    B_fd = np.column_stack([(state_derivative(x, u + h * e, p, payload=mass)
                             - state_derivative(x, u - h * e, p, payload=mass)) / (2 * h)
                            for e in np.eye(8)])
    np.testing.assert_allclose(A, A_fd, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(B, B_fd, atol=1e-6 * np.abs(B).max())
    assert np.abs(A - dynamics_jacobians(x, u, p)[0]).max() > 1e-3


def _energy(x, params, mass):
    k = arm_kinematics(x, params)
    return (kinetic_energy(x, params) + potential_energy(x, params)
            + 0.5 * mass * float(k.v_ee @ k.v_ee) + mass * params.g * float(k.ee[2]))


@pytest.mark.parametrize("params", [QuadArmParams(), HEAVY_ARM], ids=["paper", "heavy"])
def test_free_motion_with_a_payload_conserves_energy_with_gravity(params):
    """No inputs, gravity on, a tumbling vehicle with a swinging arm carrying 0.3 kg:
    kinetic + potential energy of the three bodies and the payload is constant to 1e-9
    of its scale over 4 s (DOP853, rtol = atol = 1e-12); it does drift without the
    payload's own terms."""
    rng = np.random.default_rng(3)
    x0 = np.zeros(14)
    x0[3:6] = rng.uniform(-0.6, 0.6, 3)
    x0[6:9] = rng.normal(0, 0.5, 3)
    x0[9:12] = rng.normal(0, 1.0, 3)
    x0[12], x0[13] = rng.uniform(-np.pi, np.pi), 2.0
    mass = 0.3
    sol = solve_ivp(lambda t, x: state_derivative(x, np.zeros(8), params, payload=mass),
                    (0.0, 4.0), x0, method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=np.linspace(0.0, 4.0, 41))
    assert sol.success
    e = np.array([_energy(x, params, mass) for x in sol.y.T])
    scale = abs(e[0]) + (params.m_total + mass) * params.g
    np.testing.assert_allclose(e, e[0], atol=1e-9 * scale)
    e_without = np.array([_energy(x, params, 0.0) for x in sol.y.T])
    assert np.ptp(e_without) > 1e-3 * scale
    assert np.ptp(sol.y[13]) > 0.1                # the joint swings


def test_statics_with_a_payload_by_hand():
    """Hovering level with the arm level (q1 = 0) and held (ddq1 = 0): with thrust
    (m_tot + m_p) g and the body torque that balances the arm, the vehicle is at rest
    when the pitch torque is (m_2 L_2/2 + m_p L_2) g and the joint holds the same
    torque (docs/conventions.md: the level arm's weight pitches the nose down)."""
    p = QuadArmParams()
    mp = 0.2
    x = np.zeros(14)
    arm = (p.m_2 * p.L_2 / 2 + mp * p.L_2) * p.g
    u = np.array([(p.m_total + mp) * p.g, 0.0, -arm, 0.0, 0.0, 0.0, 0.0, 0.0])
    xdot, tau_j = prescribed_state_derivative(x, u, p, payload=mp)
    np.testing.assert_allclose(xdot, 0.0, atol=1e-12)
    assert tau_j == pytest.approx(arm, rel=1e-12)


def _momenta(x, params, mass, v_payload):
    """Linear momentum and angular momentum about the world origin of the vehicle and
    the payload (a point at the end effector moving at v_payload)."""
    k = arm_kinematics(x, params)
    P = linear_momentum(x, params) + mass * np.asarray(v_payload)
    H = angular_momentum(x, params, about=np.zeros(3)) + mass * np.cross(k.ee, v_payload)
    return P, H


@pytest.mark.parametrize("joint", ["prescribed", "torque"])
@pytest.mark.parametrize("v_payload", [(0.0, 0.0, 0.0), (0.3, -0.2, 0.5)])
def test_pickup_conserves_the_momenta_of_vehicle_and_payload(joint, v_payload):
    """Grabbing 0.4 kg (at rest, or moving) conserves the linear and the angular
    momentum of vehicle plus payload (1e-12: the joint's impulse is internal), the
    payload leaves with the end effector's velocity, the positions do not move, and
    with the prescribed joint dq1 is kept."""
    p = HEAVY_ARM
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, 14) * np.array([2, 2, 5, 0.5, 0.5, 3, 1, 1, 1, 2, 2, 2, 3, 2])
    mass = 0.4
    y = pickup_jump(x, p, mass=mass, payload_velocity=v_payload, joint=joint)
    P0, H0 = _momenta(x, p, mass, v_payload)
    P1, H1 = _momenta(y, p, mass, arm_kinematics(y, p).v_ee)
    np.testing.assert_allclose(P1, P0, atol=1e-12)
    np.testing.assert_allclose(H1, H0, atol=1e-12)
    np.testing.assert_array_equal(y[:6], x[:6])
    assert y[12] == x[12]
    if joint == "prescribed":
        assert y[13] == x[13]
    else:
        assert y[13] != x[13]
    assert np.abs(y[6:12] - x[6:12]).max() > 1e-3


def test_a_payload_at_rest_under_a_resting_end_effector_changes_nothing():
    x = np.zeros(14)
    x[12] = 0.3
    np.testing.assert_array_equal(pickup_jump(x, QuadArmParams(), mass=0.5), x)


# -- the engine -----------------------------------------------------------------------

def _sc(duration=12.0, **payload):
    return Scenario.from_dict({
        "name": "p", "duration": duration, "initial": {"position": [0, 0, 5]},
        "reference": {"position": [0, 0, 5]},
        "arm": {"waypoints": [[0.0, -np.pi / 2], [3.0, 0.0]]},
        **({"payload": payload} if payload else {})})


def test_the_run_switches_at_the_pickup():
    """Before t_pick the run is the run without a payload (1e-12 m); just after it the
    velocities are pickup_jump's of the state just before (the sample at t_pick is
    the state after); the arm motion is unchanged (the joint is prescribed)."""
    a = simulate(_sc(), controller="dob")
    b = simulate(_sc(mass=0.2, time=5.01), controller="dob", output_dt=0.01)
    a01 = simulate(_sc(), controller="dob", output_dt=0.01)
    before = b.t < 5.01 - 1e-9
    for name in ("x", "z", "theta", "vx", "wy"):
        np.testing.assert_allclose(b[name][before], a01[name][before], atol=1e-12)
    assert np.abs(b["z"] - a01["z"]).max() > 1e-3
    np.testing.assert_allclose(b["q1"], a01["q1"], atol=1e-9)
    assert np.array_equal(a.t, a01.t[::2])


def test_the_engine_carries_the_payload_newton_on_vehicle_and_payload():
    """After grabbing 0.2 kg, Newton's second law for vehicle plus payload holds along
    the run: the central difference of the total linear momentum (kinematics module:
    each body's velocity, plus m_p v_E) equals the thrust R e_z T minus the weight
    (m_tot + m_p) g, within 2e-4 of the weight (the difference's own error, 0.005 s
    samples); the vehicle alone, with its own weight only, misses by about m_p g."""
    from qarm_ctrl.model.kinematics import STATE_NAMES, rotation_zyx

    p, mp = QuadArmParams(), 0.2
    r = simulate(_sc(duration=16.0, mass=mp, time=10.0), controller="dob", output_dt=0.005,
                 rtol=1e-10, atol=1e-12)
    X = np.column_stack([r[n] for n in STATE_NAMES])
    after = np.flatnonzero(r.t > 10.02)
    P = np.array([linear_momentum(x, p) + mp * arm_kinematics(x, p).v_ee for x in X])
    P0 = np.array([linear_momentum(x, p) for x in X])
    weight = (p.m_total + mp) * p.g
    k = after[1:-1]
    dP = (P[k + 1] - P[k - 1]) / (r.t[k + 1] - r.t[k - 1])[:, None]
    thrust = np.array([rotation_zyx(*X[i, 3:6])[:, 2] * r["T"][i] for i in k])
    force = thrust - np.array([0.0, 0.0, weight])
    np.testing.assert_allclose(dP, force, atol=2e-4 * weight)
    dP0 = (P0[k + 1] - P0[k - 1]) / (r.t[k + 1] - r.t[k - 1])[:, None]
    alone = thrust[:, 2] - p.m_total * p.g     # Newton for the vehicle without the payload
    assert np.abs(dP0[:, 2] - alone).mean() > 0.5 * mp * p.g
    assert r["T"][k].mean() > p.m_total * p.g + 0.5 * mp * p.g     # it lifts the payload


def test_shipped_payload_scenario_round_trips():
    sc = load_scenario("payload-pickup")
    assert sc.payload.mass == 0.2 and sc.payload.time == 10.0
    assert Scenario.from_dict(sc.to_dict()) == sc


@pytest.mark.parametrize("payload, message", [
    ({"mass": -0.1, "time": 1.0}, r"payload.mass = -0.1: must be a finite number >= 0"),
    ({"mass": 0.1, "time": 20.0}, r"payload.time = 20: the pick-up must be inside the run"),
    ({"mass": 0.1, "time": -1.0}, r"payload.time = -1.0: must be a finite number >= 0"),
    ({"mass": 0.1}, r"\[payload\] needs time"),
    ({"mass": 0.1, "time": 1.0, "velocity": [1, 2]}, "payload.velocity"),
    ({"mass": 0.1, "time": 1.0, "speed": 1.0}, "unknown key payload.speed"),
])
def test_payload_bad_input_names_the_key(payload, message):
    with pytest.raises(ValueError, match=message):
        _sc(**payload)


def test_payload_needs_the_fast_engine():
    with pytest.raises(ValueError, match="payload: the payload is modelled by engine='fast'"):
        simulate(_sc(mass=0.1, time=1.0), engine="python-control")
