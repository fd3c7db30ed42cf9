"""Scenarios beyond constant rates (issue 12 item 7): waypoints with minimum-jerk
segments for the reference and the arm, a force time table.

References independent of the implementation: Flash and Hogan's minimum-jerk
closed form written out here (position, speed, acceleration), ``numpy.interp`` for
the time table, the python-control engine (solve_ivp on the same model, inputs
interpolated on its output grid) for the compiled engine's evaluation of the same
signals, and the arm angle the integrator reaches against the closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from qarm_ctrl.simulation import Scenario, load_scenario, simulate
from qarm_ctrl.simulation.signals import Signal, pack_signals, signal_rate, signal_value


def min_jerk(t, t0, t1, p0, p1):
    """Flash & Hogan: position, speed and acceleration of a rest-to-rest move."""
    T = t1 - t0
    s = np.clip((np.asarray(t, float) - t0) / T, 0.0, 1.0)
    d = p1 - p0
    inside = (np.asarray(t) >= t0) & (np.asarray(t) <= t1)
    pos = p0 + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
    vel = np.where(inside, d / T * (30 * s**2 - 60 * s**3 + 30 * s**4), 0.0)
    acc = np.where(inside, d / T**2 * (60 * s - 180 * s**2 + 120 * s**3), 0.0)
    return pos, vel, acc


def test_min_jerk_is_flash_and_hogan_with_its_derivatives():
    t = np.linspace(0.0, 9.0, 901)
    s = Signal.min_jerk([0.0, 2.0, 5.0], [1.0, 3.0, -0.5])
    a_pos, a_vel, a_acc = min_jerk(t, 0.0, 2.0, 1.0, 3.0)
    b_pos, b_vel, b_acc = min_jerk(t, 2.0, 5.0, 3.0, -0.5)
    first = t <= 2.0
    np.testing.assert_allclose(s(t), np.where(first, a_pos, b_pos), atol=1e-12)
    np.testing.assert_allclose(s.derivative()(t), np.where(first, a_vel, b_vel), atol=1e-12)
    np.testing.assert_allclose(s.derivative().derivative()(t),
                               np.where(first, a_acc, b_acc), atol=1e-12)
    assert s(9.0)[0] == -0.5                      # held after the last waypoint
    late = Signal.min_jerk([2.0, 4.0], [1.0, 3.0])     # held at rest before the first
    np.testing.assert_allclose(late([0.0, 1.0, 2.0]), 1.0, atol=1e-15)
    np.testing.assert_allclose(late.derivative()([0.0, 1.0]), 0.0, atol=1e-15)
    np.testing.assert_allclose(late([3.0]), min_jerk(3.0, 2.0, 4.0, 1.0, 3.0)[0], atol=1e-12)


def test_table_is_numpy_interp_held_at_both_ends():
    times, values = [1.0, 2.0, 2.5, 4.0], [0.0, 3.0, -1.0, 2.0]
    s = Signal.table(times, values)
    t = np.linspace(0.0, 6.0, 601)
    np.testing.assert_allclose(s(t), np.interp(t, times, values), atol=1e-12)


def test_compiled_evaluation_matches_the_signal():
    sigs = [Signal.line(2.0, -0.5), Signal.min_jerk([0.0, 1.5, 3.0], [0.0, 1.0, 0.2]),
            Signal.table([0.5, 1.0, 2.0], [1.0, -1.0, 4.0])]
    sc = pack_signals(sigs)
    for e, s in enumerate(sigs):
        for t in np.linspace(0.0, 4.0, 81):
            assert signal_value(sc, e, t) == pytest.approx(s(t)[0], abs=1e-13)
            assert signal_rate(sc, e, t) == pytest.approx(s.derivative()(t)[0], abs=1e-12)


@pytest.mark.parametrize("make, message", [
    (lambda: Signal.min_jerk([0.0, 1.0, 1.0], [0, 1, 2]), "row 2 at t = 1 s"),
    (lambda: Signal.table([0.0], [1.0]), "at least two"),
    (lambda: Signal.min_jerk([0.0, 1.0], [0.0, math.nan]), "finite value"),
])
def test_signal_bad_input(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def _scenario(**sections):
    data = {"name": "t", "duration": 3.0, "initial": {"position": [0.0, 0.0, 5.0]}}
    data.update(sections)
    return Scenario.from_dict(data, source="t.toml")


@pytest.mark.parametrize("sections, message", [
    ({"reference": {"waypoints": [[0, 0, 0, 5, 0], [2, 1, 0, 5, 0], [1, 0, 0, 5, 0]]}},
     r"reference.waypoints: the times must increase; row 3 \(t = 1 s\)"),
    ({"reference": {"waypoints": [[0, 0, 0, 5, 0], [2, 1, 0, 5]]}},
     "reference.waypoints.*rows of 5"),
    ({"reference": {"waypoints": [[0, 0, 0, 5, 0], [2, 1, 0, 5, 0]],
                    "position": [0, 0, 5]}}, "two definitions of the same signal"),
    ({"force": {"table": [[0, 0, 0, 0], [1, 1, 0, 0]], "end": [1, 0, 0]}},
     "force.table and force.end"),
    ({"arm": {"waypoints": [[0.5, -1.0], [2.0, 0.0]]}}, "must start at t = 0"),
    ({"arm": {"waypoints": [[0.0, -1.0], [2.0, 0.0]], "q1": -1.5}}, "initial angle"),
    ({"arm": {"waypoints": [[0.0, -1.5707963267948966], [2.0, 0.0]], "ddq1": 0.1}},
     "ddq1 = 0.1"),
    ({"force": {"table": [[0, 0, 0, 0], [-1, 1, 0, 0]]}}, "times must increase"),
])
def test_scenario_tables_bad_input_names_the_key(sections, message):
    with pytest.raises(ValueError, match=message):
        _scenario(**sections)


def test_shipped_waypoints_scenario_round_trips_and_its_signals():
    sc = load_scenario("waypoints")
    again = Scenario.from_dict(sc.to_dict(), source="again")
    assert again == sc and again.signals().keys() == sc.signals().keys()
    assert sc.q1 == sc.arm_waypoints[0][1]
    pos, vel = sc.reference([4.0, 8.0])
    np.testing.assert_allclose(pos[:, 0], [1.0, 0.0, 5.0], atol=1e-12)
    np.testing.assert_allclose(pos[:, 1], [1.0, 1.0, 5.5], atol=1e-12)
    np.testing.assert_allclose(vel, 0.0, atol=1e-12)       # at rest at each waypoint
    np.testing.assert_allclose(sc.force([10.0, 18.0, 30.0])[0], [0.0, 0.5, 0.0], atol=1e-12)
    # an override keeps the tables
    assert sc.with_overrides({"duration": 5.0}).reference_waypoints == sc.reference_waypoints


def test_arm_follows_its_waypoints_in_the_simulation():
    """The integrated arm angle is the minimum-jerk path through the waypoints."""
    sc = _scenario(arm={"waypoints": [[0.0, -math.pi / 2], [1.0, -math.pi / 2],
                                      [2.5, 0.3]]})
    r = simulate(sc, controller="dob", rtol=1e-10, atol=1e-12, output_dt=0.01)
    pos, vel, _ = min_jerk(r.t, 1.0, 2.5, -math.pi / 2, 0.3)
    np.testing.assert_allclose(r["q1"], pos, atol=1e-8)
    np.testing.assert_allclose(r["dq1"], vel, atol=1e-8)


def test_engines_agree_on_waypoints_and_a_force_table():
    """The compiled engine evaluates the packed polynomials inside its integrator; the
    python-control engine interpolates the same signals on its output grid (1 ms), so
    they agree to the interpolation's error, not to round-off."""
    sc = _scenario(reference={"waypoints": [[0, 0, 0, 5, 0], [1.5, 0.3, -0.2, 5.1, 0.1]]},
                   arm={"waypoints": [[0.0, -math.pi / 2], [2.0, -1.0]]},
                   force={"table": [[0, 0, 0, 0], [1.0, 0.0, 0.3, 0.0], [2.0, 0.2, 0.3, 0]]})
    kw = dict(controller="dob", duration=2.5, rtol=1e-10, atol=1e-12, output_dt=0.001)
    ref = simulate(sc, engine="python-control", **kw)
    fast = simulate(sc, **kw)
    assert abs(fast["x"]).max() > 0.25 and abs(fast["y"]).max() > 0.15
    for name in ("x", "y", "z", "psi"):
        np.testing.assert_allclose(fast[name], ref[name], atol=2e-6)
    for name in ("x_ref", "fe_y"):                          # the signals themselves
        np.testing.assert_allclose(fast[name], ref[name], atol=1e-9)
    # q1 integrates ddq1 twice: the interpolated input costs python-control ~1e-6 rad
    # (the compiled engine's q1 is the closed form to 1e-8: the test above)
    np.testing.assert_allclose(fast["q1"], ref["q1"], atol=2e-6)


# -- a wall: spring-damper contact --------------------------------------------------------

def test_end_effector_velocity_is_the_derivative_of_its_position():
    """The closed-form v_e against a central difference of the kinematics module's
    end-effector position along the state's own rates (5e-9 m/s)."""
    from qarm_ctrl.model.coupled import _kinematic_rates
    from qarm_ctrl.model.kinematics import end_effector_position
    from qarm_ctrl.params import QuadArmParams
    from qarm_ctrl.simulation.contact import end_effector_velocity_kernel

    p = QuadArmParams()
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.normal(size=14) * np.r_[1, 1, 1, 0.3, 0.3, 1, 1, 1, 1, 1, 1, 1, 2, 1]
        rates = np.zeros(14)
        _kinematic_rates(x, rates)
        h = 1e-6
        fd = (end_effector_position(x + h * rates, p)
              - end_effector_position(x - h * rates, p)) / (2 * h)
        out = np.empty(6)
        end_effector_velocity_kernel(x, p.as_array(), out)
        np.testing.assert_allclose(out[:3], end_effector_position(x, p), atol=1e-14)
        np.testing.assert_allclose(out[3:], fd, atol=5e-9)


def _push(hold: float, **contact):
    wall = {"position": [1.0, 0.0, 0.0], "normal": [-1.0, 0.0, 0.0], "stiffness": 200.0,
            "damping": 10.0}
    wall.update(contact)
    return _scenario(duration=hold,
                     reference={"waypoints": [[0, 0, 0, 5, 0], [3, 0, 0, 5, 0],
                                              [8, 0.618, 0, 5, 0]]},
                     arm={"waypoints": [[0.0, -math.pi / 2], [3.0, 0.0]]}, contact=wall)


def test_wall_push_reaches_the_static_balance():
    """Held against the wall, the vehicle is at rest: thrust balances weight and the
    wall's push (Newton on the whole vehicle), and with the position integral the body
    sits at the reference, so the push is k times the penetration that this x and the
    balance's tilt give -- solved here from geometry and statics alone."""
    from scipy.optimize import brentq

    from qarm_ctrl.params import QuadArmParams

    p = QuadArmParams()
    r = simulate(_push(120.0), controller="dob")
    F = -r["fe_x"][-1]
    assert np.abs(r["fe_x"][r["ee_x"] < 1.0]).max() == 0.0 and abs(r["fe_y"]).max() == 0.0
    assert r["fe_x"].max() == 0.0                         # it pushes, never pulls

    def residual(f):
        th = math.atan2(f, p.m_total * p.g)
        ee = 0.618 + p.L_2 * math.cos(th) - p.L_1 * math.sin(th)
        return f - 200.0 * (ee - 1.0)

    F_static = brentq(residual, 0.1, 10.0, xtol=1e-12)
    assert F == pytest.approx(F_static, rel=2e-3)           # measured 6e-4 (still settling)
    th = r["theta"][-1]                                     # Newton, x and z
    assert r["T"][-1] * math.sin(th) == pytest.approx(F, rel=2e-3)
    assert r["T"][-1] * math.cos(th) == pytest.approx(p.m_total * p.g, rel=1e-3)


def test_shipped_contact_push_and_wall_errors():
    sc = load_scenario("contact-push")
    assert Scenario.from_dict(sc.to_dict(), source="again") == sc
    with pytest.raises(ValueError, match="starts 0.5 m inside the wall"):
        simulate(_push(1.0, position=[-0.5, 0.0, 0.0]))      # the vehicle is behind it
    with pytest.raises(ValueError, match="engine='fast' only"):
        simulate(_push(1.0), engine="python-control")
    for change, message in (({"normal": "abc"}, "contact.normal"),
                            ({"normal": ["a", 0, 0]}, "contact.normal"),
                            ({"stiffness": 0.0}, "contact.stiffness = 0.0: must be"),
                            ({"damping": -1.0}, "contact.damping = -1.0"),
                            ({"normal": [0, 0, 0]}, "contact.normal"),
                            ({"position": [1, 2]}, "contact.position")):
        with pytest.raises(ValueError, match=message):
            _push(1.0, **change)
    with pytest.raises(ValueError, match=r"\[contact\] needs normal"):
        _scenario(contact={"position": [1, 0, 0], "stiffness": 1.0})


# -- wind: steady plus a 1-cosine gust, as drag ------------------------------------------

def test_gust_signal_is_the_one_minus_cosine():
    """The gust's quintic Hermite pieces against the closed form (1e-9 of A)."""
    from qarm_ctrl.simulation.wind import Wind

    w = Wind(velocity=(2.0, 0.0, -0.5), gust_start=5.0, gust_duration=2.0,
             gust_amplitude=(3.0, -1.0, 0.0))
    t = np.linspace(0.0, 10.0, 20001)
    closed = np.array([2.0, 0.0, -0.5])[:, None] + np.array([3.0, -1.0, 0.0])[:, None] * (
        np.where((t >= 5) & (t <= 7), 0.5 * (1 - np.cos(np.pi * (t - 5))), 0.0))
    for k, s in enumerate(w.signals()):
        np.testing.assert_allclose(s(t), closed[k], atol=3e-9)


def test_steady_wind_is_held_by_tilting_into_it():
    """Hovering in a steady 5 m/s wind, the vehicle is at rest, so the drag
    k |w|^2 = rho C_D A w^2 / 2 is balanced by the thrust's tilt: T sin(-theta) = F,
    T cos(theta) = m g (Newton on the whole vehicle; 1e-3, measured 2e-4)."""
    from qarm_ctrl.params import QuadArmParams

    p = QuadArmParams()
    sc = _scenario(duration=60.0, reference={"position": [0.0, 0.0, 5.0]},
                   wind={"velocity": [5.0, 0.0, 0.0], "drag_area": 0.05})
    r = simulate(sc, controller="dob")
    F = 0.5 * 1.225 * 0.05 * 25.0
    T, th = r["T"][-1], r["theta"][-1]
    assert -T * math.sin(th) == pytest.approx(F, rel=1e-3)
    assert T * math.cos(th) == pytest.approx(p.m_total * p.g, rel=1e-4)
    assert abs(r["x"][-1]) < 1e-3 and abs(r["phi"]).max() < 1e-9


def test_drag_of_a_moving_vehicle_in_still_air():
    """Flying at a steady 0.2 m/s in still air (a ramp reference, tracked by the
    integral), the drag -k |v| v is balanced by the tilt: T sin(theta) = k v^2 (2e-3,
    the speed still settling by 3e-4); it checks the vehicle's own velocity in the
    drag, which the steady-wind test (vehicle at rest) cannot.  (A 0.5 m/s ramp from
    rest makes the paper's cold-started controller diverge.)"""
    from qarm_ctrl.params import QuadArmParams

    p = QuadArmParams()
    sc = _scenario(duration=60.0, reference={"position": [0.0, 0.0, 5.0],
                                             "velocity": [0.2, 0.0, 0.0]},
                   wind={"drag_area": 5.0})
    r = simulate(sc, controller="dob")
    k = 0.5 * 1.225 * 5.0
    # (means over the last 20 s: the paper's altitude pair, damping 0.017, still rings
    # from the start at 1e-4 of the thrust)
    last = r.t > 40.0
    T, th, vx = r["T"][last], r["theta"][last], r["vx"][last]
    assert vx.mean() == pytest.approx(0.2, rel=2e-3)
    assert np.mean(T * np.sin(th)) == pytest.approx(k * np.mean(vx * vx), rel=2e-3)
    assert np.mean(T * np.cos(th)) == pytest.approx(p.m_total * p.g, rel=3e-4)


def test_a_table_and_a_line_of_the_same_signal_are_refused():
    with pytest.raises(ValueError, match="reference.waypoints and reference_velocity"):
        Scenario(name="x", reference_velocity=(1.0, 0.0, 0.0),
                 reference_waypoints=((0, 0, 0, 5, 0), (1, 1, 0, 5, 0)))
    with pytest.raises(ValueError, match="force.table and force_end"):
        Scenario(name="x", force_end=(1.0, 0.0, 0.0),
                 force_table=((0, 0, 0, 0), (1, 1, 0, 0)))


def test_gust_pushes_during_the_gust_only():
    """(The observer estimates torques, not a force at the body: both controllers see
    the gust alike -- docs/simulation.md 2.3.)"""
    sc = _scenario(duration=12.0, reference={"position": [0.0, 0.0, 5.0]},
                   wind={"gust_start": 2.0, "gust_duration": 3.0,
                         "gust_amplitude": [0.0, 6.0, 0.0]})
    base = simulate(sc, controller="baseline")
    dob = simulate(sc, controller="dob")
    for r in (base, dob):
        i = np.argmax(np.abs(r["y"]))
        assert 2.0 < r.t[i] < 8.0 and r["y"][i] > 0.0          # pushed along +y, in the gust
        assert abs(r["y"][r.t < 2.0]).max() < 1e-9             # nothing before it


@pytest.mark.parametrize("wind, message", [
    ({"speed": 3.0}, "unknown key wind.speed"),
    ({"drag_area": -0.1}, r"wind.drag_area = -0.1: must be a finite number >= 0"),
    ({"gust_duration": 0.0}, "wind.gust_duration = 0.0"),
    ({"velocity": [1.0, 2.0]}, "wind.velocity"),
])
def test_wind_bad_input_names_the_key(wind, message):
    with pytest.raises(ValueError, match=message):
        _scenario(wind=wind)


def test_wind_needs_the_fast_engine():
    with pytest.raises(ValueError, match="wind: the wind is modelled by engine='fast' only"):
        simulate(_scenario(wind={"velocity": [1.0, 0, 0]}), engine="python-control")
