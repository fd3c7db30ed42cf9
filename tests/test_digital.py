"""The digital controller's settings (``[digital]``) and the light estimator settings.

Checks: every bad value raises one ``ValueError`` naming the dotted key; rate groups,
base rate and ticks against hand-counted values; ``from_dict(to_dict())`` round trips;
the light modules load neither numpy nor python-control.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from qarm_ctrl.controller.digital import (
    DIGITAL_KEYS,
    RATE_GROUPS,
    DigitalConfig,
    rate_group,
)
from qarm_ctrl.sensing.config import ESTIMATOR_KEYS, EstimatorConfig
from qarm_ctrl.sensing.sensors import SensorSuite


def test_default_is_the_ideal_continuous_controller():
    d = DigitalConfig()
    assert (d.sampled, d.multirate, d.uses_estimators) == (False, False, False)
    assert d.base_rate() == 0.0 and d.ticks() == {}
    assert d.rate("attitude") == d.rate("position") == 0.0
    assert DigitalConfig.from_dict({}) == d


@pytest.mark.parametrize("values, key", [
    ({"attitude_rate": -1.0}, "digital.attitude_rate"),
    ({"attitude_rate": float("nan")}, "digital.attitude_rate"),
    ({"attitude_rate": float("inf")}, "digital.attitude_rate"),
    ({"attitude_rate": "500"}, "digital.attitude_rate"),
    ({"attitude_rate": True}, "digital.attitude_rate"),
    ({"attitude_rate": 500.0, "position_rate": -100.0}, "digital.position_rate"),
    ({"attitude_rate": 500.0, "position_rate": 300.0}, "digital.position_rate"),
    ({"attitude_rate": 500.0, "position_rate": 1000.0}, "digital.position_rate"),
    ({"position_rate": 100.0}, "digital.position_rate"),
    ({"computation_delay": True}, "digital.computation_delay"),
    ({"attitude_rate": 500.0, "computation_delay": 1}, "digital.computation_delay"),
    ({"estimation": "kalman"}, "digital.estimation"),
    ({"atitude_rate": 500.0}, "digital.atitude_rate"),
])
def test_bad_values_name_the_key(values, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")) as info:
        DigitalConfig.from_dict(values, source="mine.toml")
    assert str(info.value).startswith("mine.toml: ")


def test_misspelt_key_suggests_the_right_one():
    with pytest.raises(ValueError, match=r"did you mean 'digital\.attitude_rate'"):
        DigitalConfig.from_dict({"digital.atitude_rate": 500.0})
    with pytest.raises(ValueError, match="must be a table"):
        DigitalConfig.from_dict(500.0)


def test_rate_groups_of_the_controller_blocks():
    assert RATE_GROUPS == ("attitude", "position")
    assert rate_group("position_pid") == "position"
    for name in ("attitude_command", "inner", "attitude_pid", "dob_pitch", "feedforward"):
        assert rate_group(name) == "attitude"
    with pytest.raises(ValueError,
                       match=r"block_name = 'position_pd'.*did you mean 'position_pid'"):
        rate_group("position_pd")


def test_rates_base_rate_and_ticks_true_state():
    d = DigitalConfig(attitude_rate=500, position_rate=100, computation_delay=True)
    assert isinstance(d.attitude_rate, float)
    assert (d.sampled, d.multirate) == (True, True)
    assert d.block_rate("position_pid") == 100.0 and d.block_rate("inner") == 500.0
    # reading the true state: the attitude group's clock is the base clock
    assert d.base_rate() == 500.0
    assert d.ticks() == {"attitude": 1, "position": 5}
    single = DigitalConfig(attitude_rate=250.0)
    assert single.rate("position") == 250.0 and not single.multirate
    assert single.ticks() == {"attitude": 1, "position": 1}
    with pytest.raises(ValueError, match="group = 'arm'"):
        d.rate("arm")


def test_base_rate_with_estimators_is_the_imu_rate():
    d = DigitalConfig(attitude_rate=500.0, position_rate=100.0, estimation="estimators")
    assert d.base_rate() == 1000.0                       # the default gyro: 1 kHz
    assert d.ticks() == {"attitude": 2, "position": 10}
    fast_imu = SensorSuite.from_dict({"gyro.rate": 2000.0, "accel.rate": 2000.0})
    assert d.ticks(fast_imu) == {"attitude": 4, "position": 20}
    # 400 Hz does not divide the 1 kHz IMU clock (2.5 ticks)
    with pytest.raises(ValueError, match=r"digital\.attitude_rate = 400\.0.*sensors\.gyro\.rate"):
        DigitalConfig(attitude_rate=400.0, estimation="estimators").ticks()
    # a sensor that is not whole IMU ticks: named by the sensor suite
    odd = SensorSuite.from_dict({"position.rate": 300.0})
    with pytest.raises(ValueError, match=r"sensors\.position\.rate"):
        d.base_rate(odd)


def test_round_trip_and_describe():
    for d in (DigitalConfig(), DigitalConfig(500.0, 100.0, True, "estimators"),
              DigitalConfig(attitude_rate=200.0)):
        assert DigitalConfig.from_dict(d.to_dict()) == d
        assert set(d.to_dict()) == set(DIGITAL_KEYS)
    dotted = DigitalConfig.from_dict({"digital.attitude_rate": 500, "digital.estimation":
                                      "estimators"})
    assert dotted == DigitalConfig(attitude_rate=500.0, estimation="estimators")
    for key in DIGITAL_KEYS:
        unit, meaning = DigitalConfig.describe(key)
        assert unit and meaning


def test_estimator_config_round_trip_and_errors():
    cfg = EstimatorConfig.from_dict({"attitude": {"tilt_bandwidth": 0.5, "damping": 0.7},
                                     "estimators.position.estimate_bias": False})
    assert (cfg.tilt_bandwidth, cfg.yaw_bandwidth, cfg.damping, cfg.estimate_bias) == \
        (0.5, 0.2, 0.7, False)
    assert EstimatorConfig.from_dict(cfg.to_dict()) == cfg
    flat = {f"{t}.{k}": v for t, sub in cfg.to_dict().items() for k, v in sub.items()}
    assert tuple(flat) == ESTIMATOR_KEYS
    for values, key in (({"attitude.yaw_bandwidth": 0}, "estimators.attitude.yaw_bandwidth"),
                        ({"attitude.damping": "1"}, "estimators.attitude.damping"),
                        ({"attitude.tilt_bandwidth": True},
                         "estimators.attitude.tilt_bandwidth")):
        with pytest.raises(ValueError, match=key.replace(".", r"\.")):
            EstimatorConfig.from_dict(values)


def test_estimator_config_defaults_are_the_filters():
    """One definition: the complementary filter's defaults are the config's."""
    from qarm_ctrl.sensing.estimators import ComplementaryFilter

    cf, _ = EstimatorConfig().build()
    assert cf == ComplementaryFilter()
    assert ComplementaryFilter().tilt_bandwidth == EstimatorConfig().tilt_bandwidth


@pytest.mark.parametrize("variant", ["baseline", "dob+feedforward"])
def test_controller_blocks_sampled_exactly_at_their_group_rate(variant):
    """ZOH of each controller block at its group's rate: the matrix exponential of the
    augmented matrix [[A, B], [0, 0]] T (Van Loan), computed here with scipy's expm, and
    python-control's own sampling, both independent of ``discretize``'s cont2discrete."""
    import control
    import numpy as np
    from scipy.linalg import expm

    from qarm_ctrl.controller.blocks import paper_controller
    from qarm_ctrl.sensing.discrete import discretize

    d = DigitalConfig(attitude_rate=500.0, position_rate=100.0)
    ctrl = paper_controller(variant=variant)
    for block, name in ((ctrl.outer, "position_pid"), (ctrl.inner, "inner"),
                        (ctrl.command_linear, "attitude_command")):
        Ts = 1.0 / d.block_rate(name)
        sampled = discretize(block, Ts)
        n, m = block.nstates, block.ninputs
        aug = np.zeros((n + m, n + m))
        aug[:n, :n], aug[:n, n:] = block.A, block.B
        E = expm(aug * Ts)
        assert sampled.dt == Ts == {"position_pid": 0.01}.get(name, 0.002)
        assert np.allclose(sampled.A, E[:n, :n], rtol=0, atol=1e-12)
        assert np.allclose(sampled.B, E[:n, n:], rtol=0, atol=1e-12)
        assert np.array_equal(sampled.C, block.C) and np.array_equal(sampled.D, block.D)
        assert list(sampled.input_labels) == list(block.input_labels)
        assert list(sampled.output_labels) == list(block.output_labels)
        theirs = control.sample_system(block, Ts, method="zoh")
        for w in (0.1, 10.0, 200.0):
            z = np.exp(1j * w * Ts)
            assert np.allclose(sampled(z), theirs(z), rtol=1e-10, atol=1e-12)


def test_light_modules_load_no_numerics():
    code = ("import sys, qarm_ctrl.controller.digital, qarm_ctrl.sensing.config as c;"
            "c.EstimatorConfig.from_dict({});"
            "print(sorted(m for m in ('numpy', 'control', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


# -- the [digital] table of a design ---------------------------------------------------------

def test_design_default_is_continuous_and_the_paper_file_is_unchanged():
    from pathlib import Path

    from qarm_ctrl.design import Design

    root = Path(__file__).resolve().parents[1]
    hover = Design.paper("hover")
    assert hover.digital == DigitalConfig() and not hover.digital.sampled
    # a design without the table writes no table: the shipped file byte for byte
    assert hover.to_toml() == (root / "designs" / "paper-hover.toml").read_text()
    assert "[digital]" not in Design.paper("force").to_toml()
    assert "digital" not in hover.to_dict()
    assert Design.from_toml(root / "designs" / "paper-force.toml").digital == DigitalConfig()


def test_design_digital_table_round_trip_replace_and_sources():
    from qarm_ctrl.design import Design

    d = Design.paper("hover").replace("digital.attitude_rate", 500.0,
                                      "digital.position_rate", 100.0)
    assert d.digital == DigitalConfig(attitude_rate=500.0, position_rate=100.0)
    assert d.get("digital.position_rate") == 100.0
    assert d.source_of("digital.attitude_rate") == "Design.replace()"
    assert not d.is_paper() and Design.paper("hover").is_paper()
    text = d.to_toml()
    assert "[digital]" in text
    back = Design.from_toml_string(text, source="sampled.toml")
    assert back == d and back.source_of("digital.position_rate") == "sampled.toml"
    assert {f"digital.{k}" for k in DIGITAL_KEYS} <= set(Design.keys())
    for key in DIGITAL_KEYS:
        assert d.replace(f"digital.{key}", d.get(f"digital.{key}")) == d, key
    whole = Design.paper("hover").replace(digital=DigitalConfig(250.0, 50.0, True))
    assert whole.digital.ticks() == {"attitude": 1, "position": 5}
    assert Design.from_toml_string(whole.to_toml()) == whole


@pytest.mark.parametrize("text, message", [
    ("[digital]\natitude_rate = 500.0\n",
     "unknown key 'digital.atitude_rate' (did you mean 'digital.attitude_rate'"),
    ("[digital]\nattitude_rate = -1.0\n", "digital.attitude_rate = -1.0"),
    ("[digital]\nattitude_rate = 500.0\nposition_rate = 300.0\n",
     "digital.position_rate = 300.0: must divide digital.attitude_rate"),
    ("[digital]\ncomputation_delay = true\n", "digital.computation_delay"),
    ("digital = 500.0\n", "'digital' must be a table"),
])
def test_design_digital_table_errors_name_the_key(text, message):
    from qarm_ctrl.design import Design

    with pytest.raises(ValueError) as info:
        Design.from_toml_string(text, source="f.toml")
    assert message in str(info.value) and str(info.value).startswith("f.toml: ")


def test_design_replace_digital_errors_name_the_key():
    from qarm_ctrl.design import Design

    d = Design.paper("hover")
    with pytest.raises(ValueError, match=r"unknown key 'digital\.atitude_rate' \(did you mean "
                                         r"'digital\.attitude_rate'"):
        d.replace("digital.atitude_rate", 500.0)
    with pytest.raises(ValueError, match=r"digital\.position_rate = 7\.0: must divide"):
        d.replace("digital.attitude_rate", 500.0, "digital.position_rate", 7.0)
    with pytest.raises(ValueError, match="Design.digital"):
        Design(digital={"attitude_rate": 500.0})
