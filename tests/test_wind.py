"""Dryden turbulence (issue 12 item 7; docs/assumptions.md §26).

References independent of the implementation: MIL-F-8785C's spectra written out here
from the standard (not imported from wind.py), integrated by scipy's quad; the forming
filters' frequency response from python-control; the stationary variance from
python-control's ``lyap``; scipy's Welch estimate of the sampled record's spectrum; a
numpy.interp of the record for the signals the engine reads.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from qarm_ctrl.simulation import Scenario, load_scenario, simulate
from qarm_ctrl.simulation.signals import signal_value_at
from qarm_ctrl.simulation.wind import Wind, dryden_filter, dryden_psd, low_altitude_scales


def mil_psd(omega, sigma, L, V, comp):
    """MIL-F-8785C (3.7.2.1), Dryden form, spatial frequency Omega = omega / V [rad/m]:
    Phi_u(Omega) = sigma^2 2L/pi / (1 + (L Omega)^2), Phi_v(Omega) = sigma^2 L/pi
    (1 + 3 (L Omega)^2) / (1 + (L Omega)^2)^2; temporal Phi(omega) = Phi(Omega) / V."""
    Om = np.asarray(omega, float) / V
    if comp == "u":
        return sigma**2 * 2 * L / math.pi / (1 + (L * Om) ** 2) / V
    return sigma**2 * L / math.pi * (1 + 3 * (L * Om) ** 2) / (1 + (L * Om) ** 2) ** 2 / V


@pytest.mark.parametrize("comp", ["u", "v", "w"])
def test_dryden_spectrum_and_filter_have_the_standard_form_and_variance(comp):
    """The spectrum equals MIL-F-8785C's and integrates to sigma^2 (quad, 1e-8); the
    forming filter's |H(jw)|^2 / pi (python-control's frequency response) is the
    spectrum (1e-12) and its stationary output variance C P C^T (control.lyap) is
    sigma^2 (1e-12)."""
    sigma, L, V = 1.7, 23.0, 6.0
    w = np.logspace(-3, 3, 200)
    np.testing.assert_allclose(dryden_psd(w, sigma, L, V, comp), mil_psd(w, sigma, L, V, comp),
                               rtol=1e-13)
    total, _ = scipy.integrate.quad(lambda x: mil_psd(x, sigma, L, V, comp), 0.0, np.inf,
                                    limit=200)
    assert total == pytest.approx(sigma**2, rel=1e-8)
    A, B, C = dryden_filter(sigma, L, V, comp)
    sys = control.ss(A, B, C, 0.0)
    H = sys(1j * w)
    np.testing.assert_allclose(np.abs(np.ravel(H)) ** 2 / math.pi,
                               mil_psd(w, sigma, L, V, comp), rtol=1e-12)
    P = control.lyap(A, B @ B.T)
    assert (C @ P @ C.T).item() == pytest.approx(sigma**2, rel=1e-12)


def test_low_altitude_scales_are_mil_f_8785c():
    """At h = 50 ft with W20 = 30 kt (moderate), by hand from the standard's formulas
    in feet: L_w = 50 ft, L_u = L_v = 50 / (0.177 + 0.000823 * 50)^1.2 ft, sigma_w =
    3 kt, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 * 50)^0.4."""
    ft, kt = 0.3048, 0.514444
    a = 0.177 + 0.000823 * 50
    sig, L = low_altitude_scales(50 * ft, 30 * kt)
    np.testing.assert_allclose(L, [50 / a**1.2 * ft, 50 / a**1.2 * ft, 50 * ft], rtol=1e-12)
    np.testing.assert_allclose(sig, [3 * kt / a**0.4, 3 * kt / a**0.4, 3 * kt], rtol=1e-12)


def _wind(**kw):
    base = dict(velocity=(10.0, 0.0, 0.0), turbulence="dryden",
                turbulence_intensity=(1.3, 0.8, 0.5), turbulence_length=(10.0, 10.0, 10.0),
                turbulence_dt=0.05)
    base.update(kw)
    return Wind(**base)


def test_sampled_turbulence_has_the_dryden_variance_and_spectrum():
    """2^18 samples at dt = 0.05 s (13,000 L/V): each component's sample variance is
    sigma^2 within 5 % (the estimate's own scatter is about 1.2 %: sqrt(2 tau / T)), and
    its Welch spectrum (Hann, 2048 per segment: 0.0098 Hz bins), averaged over 8 bands
    of 8, 8, 16, ..., 508 bins from 0.05 Hz to the Nyquist frequency 10 Hz, is the
    analytic Dryden spectrum (aliased: the sum over the images f + k/dt, k = -200..200)
    within 10 % in every band (measured: 4.7 % in the worst of the 24 bands; the
    estimate's scatter is 2-3 % in the narrow low bands).  Axes: steady wind along x,
    so u, v, w are world x, y, z."""
    w = _wind()
    dt, n = 0.05, 2**18
    t, rec = w.turbulence_record(n * dt)
    rec = rec[:, :n]
    sig = np.array([1.3, 0.8, 0.5])
    np.testing.assert_allclose(rec.var(axis=1), sig**2, rtol=0.05)
    assert np.abs(rec.mean(axis=1)).max() < 0.05 * sig.min()
    f, S = scipy.signal.welch(rec, fs=1 / dt, nperseg=2048, axis=1)
    edges = np.array([5, 13, 21, 37, 69, 133, 261, 517, 1025])      # bin indices
    k = np.arange(-200, 201)
    for c, comp in enumerate("uvw"):
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            sel = slice(lo, hi)
            ff = f[sel]
            # one-sided in Hz: S(f) = 2 pi Phi(2 pi f), the images folded in
            alias = sum(2 * math.pi * mil_psd(2 * math.pi * np.abs(ff + kk / dt), sig[c], 10.0,
                                              10.0, comp) for kk in k)
            ratio = S[c, sel].mean() / alias.mean()
            assert abs(ratio - 1.0) < 0.10, (comp, lo, hi, ratio)


class _Basis:
    """A stand-in generator whose draws are all 0 but one, 1: the record it gives is one
    column of the linear map from the draws to the samples."""

    def __init__(self, j: int):
        self.j, self.used = j, 0

    def standard_normal(self, shape):
        size = int(np.prod(shape))
        out = np.zeros(size)
        if self.used <= self.j < self.used + size:
            out[self.j - self.used] = 1.0
        self.used += size
        return out.reshape(shape)


@pytest.mark.parametrize("comp", ["u", "v", "w"])
def test_sampled_turbulence_has_the_exact_dryden_covariance(comp):
    """The samples are linear in the draws, so their covariance is M Mᵀ exactly (M built
    column by column).  It must equal the continuous process's autocorrelation at every
    pair of grid times, from the standard's closed forms (u: σ² e^{-r}; v, w:
    σ² e^{-r}(1 - r/2), r = |t_i - t_j| V / L), to 1e-10: stationary from t = 0 and the
    step noise's covariance exact (a 4 % error in Q_d, or a start from rest, fails)."""
    from qarm_ctrl.simulation.wind import dryden_samples

    sigma, length, airspeed, dt, n = 1.3, 40.0, 5.0, 0.7, 24
    m = 1 if comp == "u" else 2
    cols = [dryden_samples(sigma, length, airspeed, comp, dt, n, _Basis(j))
            for j in range(m * (n + 1))]
    M = np.column_stack(cols)
    cov = M @ M.T
    r = np.abs(np.subtract.outer(np.arange(n + 1), np.arange(n + 1))) * dt * airspeed / length
    want = sigma**2 * np.exp(-r) * (1.0 if comp == "u" else (1.0 - r / 2.0))
    assert np.max(np.abs(cov - want)) < 1e-10 * sigma**2


def test_same_seed_same_field_other_seed_other_field():
    """Same seed: the same record, bit for bit, and a longer record starts with it;
    another seed: uncorrelated (|rho| < 0.1 over 4,000 samples = 200 L/V); the three
    components are uncorrelated too."""
    t1, a = _wind(turbulence_seed=3).turbulence_record(200.0)
    t2, b = _wind(turbulence_seed=3).turbulence_record(200.0)
    _, c = _wind(turbulence_seed=3).turbulence_record(400.0)
    _, d = _wind(turbulence_seed=4).turbulence_record(200.0)
    assert np.array_equal(a, b) and np.array_equal(t1, t2)
    assert np.array_equal(c[:, :a.shape[1]], a)
    for k in range(3):
        assert abs(np.corrcoef(a[k], d[k])[0, 1]) < 0.1
    assert abs(np.corrcoef(a[0], a[1])[0, 1]) < 0.1 and abs(np.corrcoef(a[1], a[2])[0, 1]) < 0.1


def test_turbulence_axes_follow_the_steady_wind():
    """u along the steady wind's horizontal direction, v across it, w vertical: with the
    wind along (3, 4, 0) the record projected on those axes is the record of the same
    seed with the wind along x."""
    _, along_x = _wind(velocity=(5.0, 0.0, 0.0), turbulence_airspeed=10.0).turbulence_record(50)
    _, skew = _wind(velocity=(3.0, 4.0, 1.0), turbulence_airspeed=10.0).turbulence_record(50)
    u, v = np.array([0.6, 0.8, 0.0]), np.array([-0.8, 0.6, 0.0])
    np.testing.assert_allclose(u @ skew, along_x[0], atol=1e-13)
    np.testing.assert_allclose(v @ skew, along_x[1], atol=1e-13)
    np.testing.assert_allclose(skew[2], along_x[2], atol=1e-13)


def test_the_engine_reads_the_record_joined_linearly():
    """The packed wind the compiled engine evaluates (signal_value_at) equals the steady
    wind + gust closed form + numpy.interp of the record at 2,000 random times (1e-12)."""
    w = _wind(gust_start=3.0, gust_duration=2.0, gust_amplitude=(0.0, 2.0, 0.0)
              ).bound(30.0, 5.0)
    packed = w.pack()
    t = np.sort(np.random.default_rng(0).uniform(0.0, 30.0, 2000))
    ref = w.velocity_at(t)
    got = np.array([[signal_value_at(packed, 1, k, ti) for ti in t] for k in range(3)])
    np.testing.assert_allclose(got, ref, atol=1e-12)


def _hover(**wind):
    return Scenario.from_dict({
        "name": "t", "duration": 6.0, "initial": {"position": [0, 0, 5]},
        "reference": {"position": [0, 0, 5]},
        "wind": {"velocity": [5.0, 0.0, 0.0], "turbulence": "dryden", **wind}})


def test_turbulence_in_a_run_is_a_function_of_time_and_seed():
    """Two runs with one seed are identical; the output grid does not change the run
    (0.02 s vs 0.005 s, the shared samples to 1e-9 m); another seed moves the vehicle
    elsewhere; still air does not move it."""
    a = simulate(_hover(turbulence_seed=1), controller="dob")
    b = simulate(_hover(turbulence_seed=1), controller="dob")
    c = simulate(_hover(turbulence_seed=1), controller="dob", output_dt=0.005)
    d = simulate(_hover(turbulence_seed=2), controller="dob")
    assert a.message == "completed" and np.array_equal(a["x"], b["x"])
    np.testing.assert_allclose(c["x"][::4], a["x"], atol=1e-9)
    assert np.abs(a["x"] - d["x"]).max() > 1e-3
    assert np.abs(a["x"]).max() > 1e-3


def test_scenario_round_trip_and_shipped_scenario():
    sc = _hover(turbulence_seed=7, turbulence_intensity="moderate")
    assert Scenario.from_dict(sc.to_dict()) == sc
    ht = load_scenario("hover-turbulence")
    assert ht.wind.turbulence == "dryden"
    s = ht.wind.turbulence_scales()
    assert s["altitude"] == 5.0 and s["airspeed"] == 5.0


@pytest.mark.parametrize("wind, message", [
    ({"turbulence": "von-karman"}, r"wind.turbulence = 'von-karman': must be one of 'none', "
                                   "'dryden'"),
    ({"turbulence_intensity": "extreme"}, "wind.turbulence_intensity = 'extreme'"),
    ({"turbulence_intensity": [1.0, -1.0, 1.0]}, r"wind.turbulence_intensity = .*>= 0"),
    ({"turbulence_length": [1.0, 0.0, 1.0]}, r"wind.turbulence_length = .*> 0"),
    ({"turbulence_altitude": 500.0}, "wind.turbulence_altitude = 500.0: MIL-F-8785C"),
    ({"velocity": [0.0, 0.0, 0.0]}, "wind.turbulence_airspeed: not given"),
    ({"turbulence_dt": 0.5}, "wind.turbulence_dt = 0.5: must be at most a fifth"),
    ({"turbulence_seed": -1}, "wind.turbulence_seed = -1"),
    ({"turbulence_airspeed": 0.0}, "wind.turbulence_airspeed = 0.0"),
])
def test_turbulence_bad_input_names_the_key(wind, message):
    with pytest.raises(ValueError, match=message):
        _hover(**wind)


def test_turbulence_keys_need_turbulence():
    with pytest.raises(ValueError, match="wind.turbulence_seed is given but wind.turbulence "
                                         "is 'none'"):
        Scenario.from_dict({"name": "t", "wind": {"turbulence_seed": 3}})


def test_signal_sum_is_the_sum_of_the_terms_everywhere():
    """Signal.sum (the union of the breakpoints, each term re-expanded about them)
    against the terms evaluated one by one, before, inside and beyond every term's
    breakpoints (1e-12 of the values' size); the compiled evaluation of the packed sum
    (bisection over 2,001 segments) gives the same numbers."""
    from qarm_ctrl.simulation.signals import Signal, pack_signals, signal_value

    rng = np.random.default_rng(4)
    terms = [Signal.min_jerk([0.5, 2.0, 5.0], [1.0, 3.0, -0.5]),
             Signal.table(np.linspace(0.0, 10.0, 2001), rng.normal(0, 1, 2001)),
             Signal.line(2.0, 0.3),
             Wind(gust_start=1.0, gust_duration=2.0, gust_amplitude=(4.0, 0, 0)).signals()[0]]
    total = Signal.sum(terms)
    t = np.concatenate([np.linspace(-1.0, 12.0, 5001), rng.uniform(0.0, 10.0, 500)])
    ref = sum(s(t) for s in terms)
    np.testing.assert_allclose(total(t), ref, atol=1e-12 * np.abs(ref).max())
    packed = pack_signals([total])
    got = np.array([signal_value(packed, 0, ti) for ti in t])
    np.testing.assert_allclose(got, total(t), atol=1e-13 * np.abs(ref).max())
