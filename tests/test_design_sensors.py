"""The ``[sensors]`` and ``[estimators]`` tables of a design (issue 12, items 2-3)."""

import dataclasses
import tomllib
from pathlib import Path

import pytest

from qarm_ctrl.controller.digital import DigitalConfig
from qarm_ctrl.design import Design
from qarm_ctrl.sensing.config import ESTIMATOR_KEYS, EstimatorConfig
from qarm_ctrl.sensing.sensors import SENSOR_KEYS, Gyro, PositionFix, SensorSuite

ROOT = Path(__file__).resolve().parents[1]


def test_defaults_are_todays_suite_and_the_paper_files_are_unchanged():
    for which in ("hover", "force"):
        d = Design.paper(which)
        assert d.sensors == SensorSuite() and d.estimators == EstimatorConfig()
        # default tables are omitted: the shipped files' values, no new tables or keys
        text = d.to_toml()
        assert "[sensors]" not in text and "[estimators]" not in text
        shipped = (ROOT / "designs" / f"paper-{which}.toml").read_text()
        assert tomllib.loads(text) == tomllib.loads(shipped)
        assert "sensors" not in d.to_dict() and "estimators" not in d.to_dict()
        assert Design.from_toml(ROOT / "designs" / f"paper-{which}.toml") == d


def test_dotted_keys_cover_every_sensor_field_and_read_the_objects():
    keys = set(Design.keys())
    want = {"sensors.seed"} | {f"sensors.{s}.{f}" for s, cls in SENSOR_KEYS.items()
                               for f in (x.name for x in dataclasses.fields(cls))}
    want |= {f"estimators.{k}" for k in ESTIMATOR_KEYS}
    assert want <= keys and "sensors.position.preset" not in keys
    d = Design.paper("hover")
    assert d.get("sensors.gyro.noise_density") == Gyro().noise_density
    assert d.get("sensors.position.latency") == 0.010
    assert d.get("estimators.attitude.tilt_bandwidth") == 0.2
    assert d.get("estimators.position.estimate_bias") is True


def _changed() -> Design:
    return Design.paper("hover").replace(
        "sensors.gyro.noise_density", 1e-3, "sensors.seed", 7,
        "sensors.position.preset", "rtk-gnss", "sensors.position.latency", 0.02,
        "sensors.encoder.counts", 16384,
        "estimators.attitude.tilt_bandwidth", 0.1, "estimators.position.estimate_bias", False)


def test_replace_round_trip_and_sources(tmp_path):
    d = _changed()
    assert d.sensors.gyro.noise_density == 1e-3 and d.sensors.seed == 7
    # the preset restarts the fix; a key given with it wins
    assert d.sensors.position == PositionFix.preset("rtk-gnss").replace(latency=0.02)
    assert d.sensors.encoder.counts == 16384
    assert d.estimators == EstimatorConfig(tilt_bandwidth=0.1, estimate_bias=False)
    assert Design.paper("hover").sensors == SensorSuite()       # the original is unchanged
    assert d.source_of("sensors.gyro.noise_density") == "Design.replace()"
    assert d.source_of("sensors.accel.noise_density").startswith("docs/assumptions.md §21")
    assert d.source_of("estimators.attitude.damping") == "default"
    assert not d.is_paper()
    text = d.to_toml()
    parsed = tomllib.loads(text)
    assert parsed["sensors"]["gyro"]["noise_density"] == 1e-3
    assert parsed["estimators"]["attitude"]["tilt_bandwidth"] == 0.1
    back = Design.from_toml_string(text, source="mine.toml")
    assert back == d and back.source_of("sensors.gyro.noise_density") == "mine.toml"
    assert tomllib.loads(back.to_toml()) == parsed
    path = d.write_toml(tmp_path / "d.toml")
    assert Design.from_toml(path) == d
    for key in Design.keys():
        if key.startswith(("sensors.", "estimators.")):
            assert d.replace(key, d.get(key)) == d, key
    # whole objects
    w = Design.paper("hover").replace(sensors=d.sensors, estimators=d.estimators)
    assert (w.sensors, w.estimators) == (d.sensors, d.estimators)


def test_a_file_with_a_preset_names_it_as_the_source():
    d = Design.from_toml_string('[sensors]\nposition.preset = "gnss-like"\n'
                                'position.latency = 0.2\n', source="gnss.toml")
    assert d.sensors.position == PositionFix.preset("gnss-like").replace(latency=0.2)
    assert d.source_of("sensors.position.rate") == "preset 'gnss-like'"
    assert d.source_of("sensors.position.latency") == "gnss.toml"
    # nested sub-tables read the same
    n = Design.from_toml_string('[sensors.position]\npreset = "gnss-like"\nlatency = 0.2\n')
    assert n == d


@pytest.mark.parametrize("text, message", [
    ("[sensors]\ngyro.noise_density = -1.0\n",
     "sensors.gyro.noise_density = -1.0: must be >= 0 [rad/s/√Hz]"),
    ("[sensors]\ngyro.noise_densty = 1.0\n",
     "unknown key 'sensors.gyro.noise_densty' (did you mean 'sensors.gyro.noise_density'"),
    ("[sensors]\nlidar.rate = 10.0\n", "unknown key 'sensors.lidar'"),
    ("[sensors]\naccel.rate = nan\n", "sensors.accel.rate = nan"),
    ("[sensors]\nencoder.counts = 100.5\n", "sensors.encoder.counts = 100.5"),
    ("[sensors]\nposition.preset = 'gps'\n", "sensors.position.preset = 'gps'"),
    ("[sensors]\nseed = -1\n", "sensors.seed = -1"),
    ("sensors = 3\n", "'sensors' must be a table"),
    ("[estimators]\nattitude.damping = 0.0\n", "estimators.attitude.damping = 0.0"),
    ("[estimators]\nattitude.dampin = 1.0\n",
     "unknown key 'estimators.attitude.dampin' (did you mean 'estimators.attitude.damping'"),
    ("[estimators]\nposition.estimate_bias = 1\n", "estimators.position.estimate_bias = 1"),
    # reading the estimators: every rate must divide the IMU's
    ("[digital]\nestimation = 'estimators'\nattitude_rate = 300.0\n",
     "digital.attitude_rate = 300.0: must divide the base rate, the IMU's sensors.gyro.rate"),
    ("[digital]\nestimation = 'estimators'\n[sensors]\nheading.rate = 300.0\n",
     "sensors.heading.rate = 300.0: must divide the base rate 1000 Hz"),
    ("[digital]\nestimation = 'estimators'\n[sensors]\nposition.latency = 0.0105\n",
     "sensors.position.latency = 0.0105: must be a whole number of base ticks"),
])
def test_bad_values_name_the_key(text, message):
    with pytest.raises(ValueError) as info:
        Design.from_toml_string(text, source="f.toml")
    assert message in str(info.value) and str(info.value).startswith("f.toml: ")


def test_estimation_is_checked_against_the_sensors_at_construction():
    # the same sensors are fine while the controller reads the true state
    odd = SensorSuite(heading=SensorSuite().heading.replace(rate=300.0))
    assert Design(sensors=odd).sensors == odd
    with pytest.raises(ValueError, match=r"sensors\.heading\.rate = 300\.0: must divide"):
        Design(sensors=odd, digital=DigitalConfig(estimation="estimators"))
    d = Design.paper("hover").replace("digital.estimation", "estimators",
                                      "digital.attitude_rate", 500.0,
                                      "digital.position_rate", 100.0)
    assert d.digital.base_rate(d.sensors) == 1000.0
    assert d.digital.ticks(d.sensors) == {"attitude": 2, "position": 10}
    with pytest.raises(ValueError, match=r"^Design\.replace\(\): digital\.attitude_rate = "
                                         r"500\.0: must divide the base rate"):
        d.replace("sensors.gyro.rate", 1200.0, "sensors.accel.rate", 1200.0,
                  "sensors.encoder.rate", 1200.0)
    with pytest.raises(ValueError, match=r"unknown key 'sensors\.gyro\.noise_densty'"):
        d.replace("sensors.gyro.noise_densty", 1.0)
    with pytest.raises(ValueError, match=r"Design\.sensors = .*must be a SensorSuite"):
        Design(sensors={"gyro": {}})
    with pytest.raises(ValueError, match=r"Design\.estimators = .*must be a EstimatorConfig"):
        Design(estimators=None)
