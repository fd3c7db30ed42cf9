"""Sensor definitions: the sampled noise against its specification, the bias random
walk, the encoder's quantisation, reproducibility and independence of the steps that
consume the samples, and validation by dotted key.

Statistical tolerances are stated at each check as a multiple of the estimator's own
standard error (seeds are fixed, so the tests are deterministic; the multiples say
how unlikely a failure of a correct implementation would be)."""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal, stats

from qarm_ctrl.sensing.sensors import (
    POSITION_PRESETS,
    Accelerometer,
    Gyro,
    Heading,
    JointEncoder,
    PositionFix,
    SensorStream,
    SensorSuite,
    sensor_rng,
    white_noise_std,
)

QUIET = {"bias_random_walk": 0.0, "bias_initial_std": 0.0}
REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("rate", [200.0, 1000.0])
def test_white_noise_std_and_welch_psd_match_the_one_sided_density(rate):
    n_density = 2e-3
    gyro = Gyro(noise_density=n_density, rate=rate, range=1e9, **QUIET)
    N = 2**18
    white, bias = gyro.error_sequence(N, sensor_rng(3, "gyro"))
    assert not bias.any()
    # sigma = n sqrt(fs/2); the relative standard error of a sample std is 1/sqrt(2N)
    # (0.14 % per axis here): allow 5 of them.
    sigma = white.std(axis=0)
    assert np.all(np.abs(sigma / (n_density * math.sqrt(rate / 2)) - 1) < 5 / math.sqrt(2 * N))
    # Welch's one-sided density equals n^2 in every bin.  Hann windows, 50 % overlap,
    # K = 2N/nperseg - 1 segments: one bin's relative standard error is sqrt(1.06/K)
    # (Welch 1967: the overlapping segments' correlation; measured 1.037/sqrt(K)), and
    # the mean over the bins, whose neighbours are correlated (0.44), has about
    # sqrt(1.9/K) / sqrt(bins).
    nperseg = 1024
    f, P = signal.welch(white, fs=rate, nperseg=nperseg, axis=0)
    inner = P[1:-1]  # DC and Nyquist bins have half the degrees of freedom
    K = 2 * N / nperseg - 1
    se_bin, se_mean = math.sqrt(1.06 / K), math.sqrt(1.9 / K) / math.sqrt(len(f))
    assert np.all(np.abs(inner.mean(axis=0) / n_density**2 - 1) < 5 * se_mean)
    assert np.all(np.abs(inner / n_density**2 - 1) < 6 * se_bin)
    # flat: no trend with frequency beyond the same statistics
    slope = np.polyfit(f[1:-1] / f[-1], inner / n_density**2, 1)[0]
    assert np.all(np.abs(slope) < 5 * math.sqrt(1.9 / K) * math.sqrt(12 / len(f)))


def test_bias_random_walk_variance_grows_as_K_squared_t():
    K, b0 = 0.05, 0.2
    acc = Accelerometer(noise_density=0.0, bias_random_walk=K, bias_initial_std=b0,
                        rate=100.0)
    M, n = 3000, 501  # realisations, samples (5 s)
    runs = np.stack([acc.error_sequence(n, np.random.default_rng([11, m]))[1]
                     for m in range(M)])          # (M, n, 3)
    samples = 3 * M
    # A sample variance's relative standard error is sqrt(2/samples) (1.5 %): allow 5.
    tol = 5 * math.sqrt(2 / samples)
    initial = runs[:, 0, :].ravel()
    assert abs(initial.var() / b0**2 - 1) < tol
    for k in (10, 100, 500):
        t = k / acc.rate
        growth = (runs[:, k, :] - runs[:, 0, :]).ravel()
        assert abs(growth.var() / (K**2 * t) - 1) < tol
    # increments are independent: the covariance of two disjoint increments is ~ 0
    d1 = (runs[:, 100] - runs[:, 0]).ravel()
    d2 = (runs[:, 200] - runs[:, 100]).ravel()
    r = np.corrcoef(d1, d2)[0, 1]
    assert abs(r) < 5 / math.sqrt(samples)


def _consume(stream, steps, truth):
    """What a simulation with these steps reads: each new sample, measured once at its
    own instant (``truth`` is the dense output), then held."""
    read, t = {}, 0.0
    for h in steps:
        t += h
        k = stream.available(t)
        for j in range(max(read, default=-1) + 1, k + 1):
            read[j] = stream.measure(j, truth(stream.times[j] + 0.0))
    return read


def test_noise_is_drawn_per_sample_not_per_integrator_step():
    suite = SensorSuite(seed=5)
    truth = lambda t: np.array([np.sin(3 * t), np.cos(2 * t), 0.1 * t])  # noqa: E731
    duration = 2.0
    rng = np.random.default_rng(0)
    fine = np.full(20000, duration / 20000)                 # 0.1 ms steps
    coarse = rng.uniform(0.2e-3, 7e-3, 2000)                 # variable steps, up to 7 ms
    coarse = coarse[np.cumsum(coarse) <= duration]
    coarse = np.append(coarse, duration - coarse.sum())
    readings = []
    for steps in (fine, coarse):
        readings.append(_consume(suite.stream("gyro", duration), steps, truth))
    assert readings[0].keys() == readings[1].keys() == set(range(2001))
    for k in readings[0]:
        assert np.array_equal(readings[0][k], readings[1][k])
    # and the readings' noise is the specified one at 1 kHz whatever the step:
    g = suite.gyro
    errors = np.array([readings[1][k] - truth(k / g.rate) for k in readings[1]])
    detrended = np.diff(errors, axis=0) / math.sqrt(2)  # removes the slow bias
    sigma = white_noise_std(g.noise_density, g.rate)
    assert np.all(np.abs(detrended.std(axis=0) / sigma - 1) < 5 / math.sqrt(2 * len(errors)))


def test_streams_are_reproducible_and_independent_per_sensor():
    a = SensorSuite(seed=1).stream("accel", 1.0).errors
    assert np.array_equal(a, SensorSuite(seed=1).stream("accel", 1.0).errors)
    assert not np.array_equal(a, SensorSuite(seed=2).stream("accel", 1.0).errors)
    # a different gyro or position fix leaves the accelerometer's errors unchanged
    other = SensorSuite(seed=1, gyro=Gyro(rate=500.0), position=PositionFix.preset("gnss-like"))
    assert np.array_equal(a, other.stream("accel", 1.0).errors)
    # a longer run extends the sequences, it does not redraw them
    for sensor in ("position", "gyro", "accel", "heading"):
        longer = SensorSuite(seed=1).stream(sensor, 3.0)
        shorter = SensorSuite(seed=1).stream(sensor, 1.0)
        assert np.array_equal(longer.errors[: len(shorter)], shorter.errors), sensor


def test_position_fix_latency_delays_availability():
    fix = PositionFix(rate=10.0, latency=0.25)
    s = SensorStream(fix, 2.0, sensor_rng(0, "position"))
    assert len(s) == 21
    assert s.available(0.2499) == -1 and s.available(0.25) == 0
    assert s.available(0.3499) == 0 and s.available(0.35) == 1
    assert fix.delay_samples == 3
    assert s.available(100.0) == 20


def test_encoder_quantisation_is_bounded_by_half_an_lsb_and_uniform():
    enc = JointEncoder(counts=4096)
    q = np.random.default_rng(4).uniform(-10.0, 10.0, 100_000)
    err = enc.measure(q) - q
    assert np.max(np.abs(err)) <= enc.lsb / 2 * (1 + 1e-12)
    # uniform on [-lsb/2, lsb/2]: Kolmogorov-Smirnov at the 0.1 % level
    assert stats.kstest(err / enc.lsb + 0.5, "uniform").pvalue > 1e-3
    assert abs(err.var() / (enc.lsb**2 / 12) - 1) < 0.02   # 5 standard errors (0.4 %)
    k = np.arange(-5, 6)
    assert np.array_equal(enc.measure(k * enc.lsb), k * enc.lsb)  # a count reads exactly


def test_inertial_sensors_saturate_at_their_range():
    g = Gyro(range=2.0, **QUIET, noise_density=0.0)
    assert np.array_equal(g.measure(np.array([3.0, -5.0, 1.0]), np.zeros(3)), [2.0, -2.0, 1.0])


def test_heading_wraps_to_pi():
    h = Heading()
    assert np.allclose(h.measure(np.array([3.1, -3.1]), np.array([0.1, -0.1])),
                       [3.2 - 2 * np.pi, -3.2 + 2 * np.pi])


def test_position_presets_and_overrides():
    for name, values in POSITION_PRESETS.items():
        fix = PositionFix.preset(name)
        assert fix.to_dict() == values
    s = SensorSuite.from_dict({"position": {"preset": "gnss-like", "latency": 0.2}})
    assert s.position.rate == 10.0 and s.position.latency == 0.2
    assert s.position.noise_horizontal == POSITION_PRESETS["gnss-like"]["noise_horizontal"]


@pytest.mark.parametrize("values, key", [
    ({"gyro": {"noise_density": -1e-3}}, "sensors.gyro.noise_density"),
    ({"accel.noise_density": float("nan")}, "sensors.accel.noise_density"),
    ({"gyro.rate": 0.0}, "sensors.gyro.rate"),
    ({"sensors.accel.rate": -5.0}, "sensors.accel.rate"),
    ({"position": {"latency": -0.01}}, "sensors.position.latency"),
    ({"position.rate": float("inf")}, "sensors.position.rate"),
    ({"position.preset": "gps"}, "sensors.position.preset"),
    ({"gyro.range": 0.0}, "sensors.gyro.range"),
    ({"gyro.bias_random_walk": -1.0}, "sensors.gyro.bias_random_walk"),
    ({"heading.noise": "big"}, "sensors.heading.noise"),
    ({"encoder.counts": 100.5}, "sensors.encoder.counts"),
    ({"encoder.counts": 1}, "sensors.encoder.counts"),
    ({"gyro.noise_densty": 1e-3}, "sensors.gyro.noise_densty"),
    ({"magnetometer.rate": 10.0}, "sensors.magnetometer.rate"),
    ({"seed": -3}, "sensors.seed"),
])
def test_bad_values_raise_one_error_naming_the_dotted_key(values, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        SensorSuite.from_dict(values, source="design.toml")


@settings(max_examples=40, deadline=None)
@given(density=st.floats(0, 1, allow_nan=False), rate=st.floats(1e-3, 1e5),
       latency=st.floats(0, 10), counts=st.integers(2, 2**24), seed=st.integers(0, 2**31))
def test_dict_round_trip(density, rate, latency, counts, seed):
    s = SensorSuite.from_dict({"gyro.noise_density": density, "accel.rate": rate,
                               "position.latency": latency, "encoder.counts": counts,
                               "seed": seed})
    assert SensorSuite.from_dict(s.to_dict()) == s


@settings(max_examples=30, deadline=None)
@given(value=st.one_of(st.floats(max_value=-1e-300), st.just(float("nan"))),
       key=st.sampled_from(["gyro.noise_density", "accel.bias_random_walk",
                            "position.noise_vertical", "position.latency", "heading.noise",
                            "accel.bias_initial_std"]))
def test_negative_or_nan_is_refused(value, key):
    with pytest.raises(ValueError, match=f"sensors\\.{key.replace('.', '[.]')} = "):
        SensorSuite.from_dict({key: value})


def test_import_is_light():
    # the sensors need numpy only; the estimators add scipy and python-control, not numba
    code = ("import sys, qarm_ctrl.sensing as s; s.SensorSuite; a = sorted(m for m in "
            "('control', 'numba', 'scipy') if m in sys.modules); s.ComplementaryFilter; "
            "s.discretize; s.measurement_block; print(a, 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONPATH": str(REPO)}).stdout
    assert out.strip() == "[] False"


def test_noise_densities_match_the_sampled_errors():
    suite = SensorSuite(seed=8, position=PositionFix.preset("rtk-gnss"),
                        encoder=JointEncoder(counts=256, rate=200.0))
    dens = suite.noise_densities()
    assert dens["wy_gyro"] == suite.gyro.noise_density
    # one-sided Welch density of the fix's and the heading's errors (mean over the inner
    # bins; 5 standard errors of the mean as in the gyro test), and the total power of
    # the encoder's quantisation error on a joint turning at an irrational rate (a
    # sawtooth, not white: only its mean density is checked, to 2 %)
    fix = suite.stream("position", 2000.0)
    head = suite.stream("heading", 200.0)
    enc = suite.encoder
    t = np.arange(2**16) / enc.rate
    q = 0.37 * math.sqrt(2) * t
    for name, x, fs in (("x_fix", fix.errors[:, 0], fix.sensor.rate),
                        ("z_fix", fix.errors[:, 2], fix.sensor.rate),
                        ("psi_heading", head.errors, head.sensor.rate),
                        ("q1_enc", enc.measure(q) - q, enc.rate)):
        nperseg = 256
        f, P = signal.welch(x, fs=fs, nperseg=nperseg)
        K = 2 * len(x) / nperseg - 1
        tol = 5 * math.sqrt(1.9 / K) / math.sqrt(len(f) - 2)
        assert abs(P[1:-1].mean() / dens[name] ** 2 - 1) < max(tol, 0.02), name


def test_ticks_of_a_base_rate_and_rates_that_do_not_divide_it():
    s = SensorSuite.from_dict({"heading.rate": 40.0, "position": {"preset": "rtk-gnss"}})
    assert s.ticks(2000.0) == {"gyro": 2, "accel": 2, "position": 200, "heading": 50,
                               "encoder": 2}
    with pytest.raises(ValueError, match=r"sensors\.heading\.rate = 300\.0"):
        SensorSuite.from_dict({"heading.rate": 300.0}).ticks(1000.0)
    with pytest.raises(ValueError, match=r"sensors\.gyro\.rate"):
        SensorSuite.from_dict({"gyro.rate": 3000.0}).ticks(1000.0)
    with pytest.raises(ValueError, match=r"sensors\.position\.latency"):
        SensorSuite.from_dict({"position.latency": 0.0125}).ticks(1000.0)
    with pytest.raises(ValueError, match="base_rate"):
        s.ticks(0.0)


def test_the_toml_tables_in_the_docs_read():
    import re
    import tomllib

    from qarm_ctrl.sensing.estimators import EstimatorConfig

    doc = (REPO / "docs" / "sensing.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```toml\n(.*?)```", doc, re.S)
    data = tomllib.loads("\n".join(blocks))
    s = SensorSuite.from_dict(data["sensors"], source="docs/sensing.md")
    assert (s.seed, s.position.rate, s.position.latency, s.encoder.counts) == (7, 10.0, 0.15,
                                                                               16384)
    assert EstimatorConfig.from_dict(data["estimators"]) == EstimatorConfig()
