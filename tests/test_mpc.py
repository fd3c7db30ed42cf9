"""The MPC's settings and prediction model (issue 16 item 1; docs/mpc.md §2-§3).

Independent checks: the exact ZOH against python-control's ``sample_system`` and
against the integral of the matrix exponential by quadrature; the double integrator's
analytic ``Ts^2 / 2m``; the rotor map against the compiled mixer's inverse allocation.
"""

import math
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm

from qarm_ctrl.controller.mixer import mix
from qarm_ctrl.design import Design
from qarm_ctrl.mpc import MPCConfig
from qarm_ctrl.mpc.model import STATES, prediction_model
from qarm_ctrl.params import QuadArmParams

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("changes, key", [
    ({"horizon": 0}, "horizon"), ({"horizon": -3}, "horizon"), ({"horizon": 2.5}, "horizon"),
    ({"horizon": True}, "horizon"),
    ({"R": [1.0, 1.0, 0.0, 1.0]}, "R"),                     # semidefinite: not enough
    ({"R": [[1, 2, 0, 0], [2, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "R"),  # indefinite
    ({"R": [[1, 1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "R"),  # not symmetric
    ({"Q": [-1.0] + [1.0] * 11}, "Q"), ({"Q": [1.0] * 11}, "Q"),
    ({"tilt_max": 0.0}, "tilt_max"), ({"tilt_max": 2.0}, "tilt_max"),
    ({"sample_time": 0.0}, "sample_time"), ({"slack_weight": -1.0}, "slack_weight"),
    ({"disturbance": "integral"}, "disturbance"),
    ({"omega_min": 500.0, "omega_max": 400.0}, "omega_min"),
    ({"max_iter": 0}, "max_iter"), ({"bogus": 1}, "bogus"),
])
def test_bad_settings_name_the_key(changes, key):
    with pytest.raises(ValueError, match=rf"MPCConfig\.{key}|{key}"):
        MPCConfig().replace(**changes)


@pytest.mark.parametrize("changes, key", [({"omega_max": 300.0}, "omega_max"),
                                          ({"omega_min": 450.0}, "omega_min")])
def test_rotor_limits_that_exclude_hover_are_refused(changes, key):
    # The paper's vehicle hovers at about 397 rad/s per rotor (checked below).
    cfg = MPCConfig(**changes)
    m = prediction_model(q1=cfg.q1, sample_time=cfg.sample_time)
    with pytest.raises(ValueError, match=rf"MPCConfig\.{key}: .*exclude the hover trim"):
        m.rotor_limits(cfg.omega_min, cfg.omega_max)
    assert m.rotor_limits() == (0.0, 700.0)


def test_config_round_trip_and_design_file(tmp_path):
    cfg = MPCConfig(horizon=7, disturbance="augmented", Q=[2.0] * 12)
    assert MPCConfig.from_dict(cfg.to_dict()) == cfg
    design = Design.from_toml(ROOT / "designs" / "mpc-hover.toml")
    mcfg = design.mpc
    assert design.name == "mpc-hover" and design.controller == "mpc"
    assert mcfg.horizon == 20 and mcfg.sample_time == 0.01
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[mpc]\nhorizon = 0\n')
    with pytest.raises(ValueError, match=r"bad\.toml: mpc\.horizon = 0"):
        Design.from_toml(bad)


@pytest.mark.parametrize("q1, Ts", [(-math.pi / 2, 0.01), (0.0, 0.004)])
def test_zoh_matches_sample_system_and_quadrature(q1, Ts):
    m = prediction_model(q1=q1, sample_time=Ts)
    d = control.sample_system(m.continuous, Ts, method="zoh")
    np.testing.assert_allclose(m.A, d.A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.B, d.B, rtol=0, atol=1e-12)
    # E_acc: the integral of exp(A s) E over one sample, by adaptive quadrature.
    Ac = np.asarray(m.continuous.A)
    E = np.zeros((12, 6))
    for j, row in enumerate(("vx", "vy", "vz", "wx", "wy", "wz")):
        E[STATES.index(row), j] = 1.0
    G, _ = quad_vec(lambda s: expm(Ac * s) @ E, 0.0, Ts, epsabs=1e-14)
    np.testing.assert_allclose(m.E_acc, G, rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.A, expm(Ac * Ts), rtol=0, atol=1e-12)


def test_thrust_moves_the_total_mass_as_a_double_integrator():
    # A thrust step dT held over one sample at hover moves z by dT Ts^2 / (2 m_total)
    # and vz by dT Ts / m_total (analytic); z is down in the body-down convention
    # or up: only the magnitude is convention-free.
    p, Ts = QuadArmParams(), 0.01
    m = prediction_model(p, sample_time=Ts)
    iT = 0
    assert abs(m.B[STATES.index("z"), iT]) == pytest.approx(Ts**2 / (2 * p.m_total),
                                                            rel=1e-9)
    assert abs(m.B[STATES.index("vz"), iT]) == pytest.approx(Ts / p.m_total, rel=1e-9)
    assert m.u_trim[0] == pytest.approx(p.m_total * p.g, rel=1e-12)


def test_rotor_map_is_the_mixers_inverse_allocation():
    p = QuadArmParams()
    m = prediction_model(p)
    M, s0 = m.rotor_map()
    np.testing.assert_allclose(np.sqrt(s0), mix(m.u_trim, p).omega, rtol=1e-12)
    np.testing.assert_allclose(np.sqrt(s0), p.hover_rotor_speed, rtol=1e-9)
    rng = np.random.default_rng(0)
    for _ in range(5):
        du = rng.normal(scale=[2.0, 0.2, 0.2, 0.05])
        np.testing.assert_allclose(s0 + M @ du, mix(m.u_trim + du, p).omega ** 2,
                                   rtol=1e-10)
