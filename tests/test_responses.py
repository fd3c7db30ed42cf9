"""Frequency-response data objects (qarm_ctrl.analysis.responses) against independent numbers.

Independent references: the closed-loop eigenvalues of ``control.feedback(L, 1)`` for
the Nyquist count (Z), the open-loop poles of ``control.poles`` for P, python-control's
``frequency_response`` and ``L(s)`` for the Bode data and the Nyquist image, the
margins of ``allmargin`` for the crossovers, and the closed form
:math:`|T|^2 = r^2/(1 + 2r\\cos\\varphi + r^2)` for the Nichols grid.  Nothing here
draws: computing a response must not create a figure.
"""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from matplotlib.figure import Figure

import qarm_ctrl as qc
from qarm_ctrl.analysis import (
    BodeResponse,
    NicholsResponse,
    NyquistResponse,
    allmargin,
    bode_response,
    nichols_response,
    nyquist_encirclements,
    nyquist_response,
)

s = control.tf("s")
MATLAB_L = control.tf(25, [1, 10, 10, 10])  # allmargin's documented example


def _closed_loop_unstable(L) -> int:
    """Closed-loop poles with Re > 0: eigenvalues of the feedback interconnection."""
    p = control.feedback(L, 1).poles()
    return int(np.sum(p.real > 1e-9 * max(1.0, float(np.abs(p).max()))))


def _open_loop_unstable(L) -> int:
    p = np.asarray(control.poles(L))
    return int(np.sum(p.real > 1e-9 * max(1.0, float(np.abs(p).max(initial=0.0)))))


def _wrap(deg):
    return np.mod(np.asarray(deg) + 180.0, 360.0) - 180.0


# name: (L, (N, P, Z)) -- Z from the closed-loop characteristic polynomial by hand
NYQUIST_CASES = {
    "1/(s+1)": (1 / (s + 1), (0, 0, 0)),
    "2/(s-1)": (2 / (s - 1), (-1, 1, 0)),
    "0.5/(s-1)": (0.5 / (s - 1), (0, 1, 1)),
    "3/(s(s+1)(s+2)), K < 6": (3 / (s * (s + 1) * (s + 2)), (0, 0, 0)),
    "10/(s(s+1)(s+2)), K > 6": (10 / (s * (s + 1) * (s + 2)), (2, 0, 2)),
    "(s+1)/(s^2(s+10))": ((s + 1) / (s**2 * (s + 10)), (0, 0, 0)),
    "10(s+2)/(s^2(s+1))": (10 * (s + 2) / (s**2 * (s + 1)), (2, 0, 2)),
    "2(s+1)^2/s^3": (2 * (s + 1) ** 2 / s**3, (0, 0, 0)),
    "0.25(s+1)^2/s^3": (0.25 * (s + 1) ** 2 / s**3, (2, 0, 2)),
    "2(s+1)/(s(s-1))": (2 * (s + 1) / (s * (s - 1)), (-1, 1, 0)),
    "0.5(s+1)/(s(s-1))": (0.5 * (s + 1) / (s * (s - 1)), (1, 1, 2)),
    "(s+1)/(s^2+4), poles on the axis": ((s + 1) / (s**2 + 4), (0, 0, 0)),
    "-(s+1)/(s^2+4)": (-(s + 1) / (s**2 + 4), (2, 0, 2)),
    "3(1-s)/(s+1), RHP zero": (3 * (1 - s) / (s + 1), (1, 0, 1)),
    "-0.5(s+2)/(s+1), biproper": (-0.5 * (s + 2) / (s + 1), (0, 0, 0)),
    "6(s+1)/((s-1)(s-2)), two RHP poles": (6 * (s + 1) / ((s - 1) * (s - 2)), (-2, 2, 0)),
}


@pytest.fixture(scope="module")
def qarm_loops():
    """The workbench's loops at every analysis point: both controllers with the paper's
    configuration, and the baseline with the derivative on the measurement (unstable:
    Z = 2, reached with P = 0 or P = 2).  The observer loops with the derivative on the
    measurement are left to the count-only test below: their realisation is so
    ill-conditioned near the origin that allmargin takes half a minute on them."""
    loops = {}
    for controller, derivative in (("baseline", "error"), ("dob", "error"),
                                   ("baseline", "measurement")):
        cfg = qc.ControllerConfig(derivative=derivative)
        for point in qc.ANALYSIS_POINTS:
            L = qc.loop_transfer(point, controller=controller, config=cfg)
            loops[f"{point} {controller} {derivative}"] = (L, allmargin(L))
    return loops


# -- Nyquist: Z = N + P against the closed-loop eigenvalues ----------------------------
@pytest.mark.parametrize("name", list(NYQUIST_CASES))
@pytest.mark.parametrize("form", ["tf", "ss"])
def test_nyquist_response_count_matches_closed_loop_eigenvalues(name, form):
    L, want = NYQUIST_CASES[name]
    sys = L if form == "tf" else control.ss(L)
    r = nyquist_response(sys)
    assert isinstance(r, NyquistResponse)
    assert (r.N, r.P, r.Z) == want
    assert r.Z == _closed_loop_unstable(L)
    assert r.P == _open_loop_unstable(L)
    # -0.5(s+2)/(s+1) has a closed-loop pole at s = 0 (1 + L = 0.5 s/(s+1)): marginal,
    # outside the indented contour and not comparable with allmargin's strict count.
    assert r.agrees_with_eigenvalues is (None if "biproper" in name else True)
    assert r.count == r.encirclements == r.N and r.closed_loop_rhp_poles == r.Z
    assert nyquist_encirclements(sys) == want


def test_nyquist_response_of_every_workbench_loop(qarm_loops):
    seen = set()
    for name, (L, m) in qarm_loops.items():
        r = nyquist_response(L, margins=m)
        assert r.Z == _closed_loop_unstable(L) == m.unstable_closed_loop_poles, name
        assert r.P == _open_loop_unstable(L), name
        assert r.N == r.Z - r.P and r.agrees_with_eigenvalues, name
        assert r.integrators == m.integrators > 0, name
        seen.add((r.N, r.P, r.Z))
    # The set covers stable loops and unstable ones reached both ways.
    assert seen == {(0, 0, 0), (2, 0, 2), (0, 2, 2)}


@settings(max_examples=40, deadline=None)
@given(poles=st.lists(st.floats(-6, 6), min_size=1, max_size=4),
       pair=st.lists(st.tuples(st.floats(-3, 3), st.floats(0.2, 5)), max_size=1),
       zeros=st.lists(st.floats(-6, 6), max_size=3),
       integrators=st.integers(0, 2), log_gain=st.floats(-2, 2), negative=st.booleans())
def test_nyquist_count_property(poles, pair, zeros, integrators, log_gain, negative):
    """Random poles (real, a complex pair, possibly on the axis), zeros, integrators.

    The count alone (nyquist_encirclements: the contour of nyquist_response, without
    allmargin, whose crossover search can meet an axis pole exactly)."""
    p = [complex(x) for x in poles if abs(x) > 0.05] + [0j] * integrators
    pair = [(a if abs(a) > 0.05 else 0.0, b) for a, b in pair]
    p += [complex(a, b) for a, b in pair] + [complex(a, -b) for a, b in pair]
    z = [x for x in zeros if abs(x) > 0.05][: max(0, len(p) - 1)]
    assume(len(p) >= 1)
    assume(all(abs(b - a) > 0.05 for a in p for b in z))   # no near pole-zero cancellation
    K = (-1 if negative else 1) * 10.0**log_gain
    L = control.tf(K * np.poly(z) if z else [K], np.real(np.poly(p)))
    cl = control.feedback(L, 1).poles()
    assume(np.min(np.abs(cl.real)) > 1e-3 * max(1.0, float(np.abs(cl).max())))
    N, P, Z = nyquist_encirclements(L)
    assert P == sum(x.real > 0 for x in p)
    assert Z == _closed_loop_unstable(L)
    assert N == Z - P


def test_nyquist_contour_and_image_against_python_control():
    """The contour is the indented imaginary axis and its image is L(s) there."""
    L = (s + 1) / (s * (s**2 + 4))                          # integrator and an axis pair
    r = nyquist_response(L)
    c, ind = r.contour, r.indentation
    assert np.all(np.diff(c.imag) >= 0) and c.imag[0] == 0.0 and c.imag[-1] > 1e3
    # Off the indentations: the imaginary axis itself; on them: circles around the poles.
    np.testing.assert_array_equal(c.real[~ind], 0.0)
    origin = ind & (np.abs(c) < 1.0)
    np.testing.assert_allclose(np.abs(c[origin]), r.indent_radius, rtol=1e-12)
    axis = ind & ~origin
    assert axis.any()
    assert np.all(c[ind].real >= 0)                          # indented to the right
    np.testing.assert_allclose(np.abs(c[axis] - 2j), np.abs(c[axis][0] - 2j), rtol=0, atol=1e-14)
    ref = np.array([complex(L(x)) for x in c])
    np.testing.assert_allclose(r.response, ref, rtol=1e-10)
    # Gain crossovers: on the unit circle, at python-control's L(j w_gc).
    m = r.margins
    np.testing.assert_allclose(np.abs(r.gc_response), 1.0, rtol=1e-9)
    np.testing.assert_allclose(r.gc_response, [complex(L(1j * w)) for w in m.pm_frequency],
                               rtol=1e-10)
    np.testing.assert_allclose(r.pc_response, -1.0 / m.gain_margin)


@pytest.mark.parametrize("point", ["tau_x", "tau_y", "ay"])
def test_nyquist_count_survives_an_ill_conditioned_realisation(point):
    """derivative="measurement" observer loops carry a five-fold zero eigenvalue: the
    solve near the origin has no accurate digit left at |s| = 1e-5, so the indentation
    is widened until two independent evaluations agree (module notes)."""
    L = qc.loop_transfer(point, controller="dob",
                         config=qc.ControllerConfig(derivative="measurement"))
    N, P, Z = nyquist_encirclements(L)
    assert Z == _closed_loop_unstable(L) == 2
    assert P == _open_loop_unstable(L) and N == Z - P


@pytest.mark.parametrize("point", ["ax", "ay"])
def test_nyquist_count_of_a_loop_reading_the_estimators(point):
    """With the estimators the position loops have five integrators, three of them split
    by round-off to a 1.2e-5 rad/s triangle: an indentation inside that spread counted
    one encirclement of -1 (Z = 1) for a stable closed loop.  Against the closed loop's
    eigenvalues."""
    from qarm_ctrl.design import Design

    L = Design.paper("hover").replace("digital.estimation", "estimators").loop(point)
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # no "count disagrees" warning either
        N, P, Z = nyquist_encirclements(L)
    assert Z == _closed_loop_unstable(L) == 0
    # (the open-loop eigenvalue at +1.2e-5 is one of the split integrators: P = 0)
    assert P == 0 and N == Z - P


def test_nyquist_count_independent_of_indent_radius():
    L = 10 * (s + 2) / (s**2 * (s + 1))
    for eps in (1e-6, 1e-3, 1e-2):
        r = nyquist_response(L, indent_radius=eps)
        assert (r.N, r.P, r.Z) == (2, 0, 2) and r.indent_radius == eps


def test_nyquist_indentation_does_not_swallow_a_nearby_closed_loop_pole():
    """A small residue at an axis pole puts a closed-loop pole 8.7e-4 from it (found by a
    randomised search): the default indentation must stay clear of it."""
    p = [1.6338271953330423, -1.5112288700312408, -4.4052517860453, 5.558152626215406j,
         -5.558152626215406j, 0, 0, 0]
    z = [-0.5412779753065604 + 7.780103511062839j, -0.5412779753065604 - 7.780103511062839j]
    L = control.tf(np.real(12.94044038111436 * np.poly(z)), np.real(np.poly(p)))
    assert _closed_loop_unstable(L) == 4
    assert nyquist_encirclements(L) == (3, 1, 4)
    assert nyquist_encirclements(control.ss(L)) == (3, 1, 4)


def test_nyquist_response_draws_nothing(monkeypatch, qarm_loops):
    """The counts come from the data: no figure is made to get them."""
    def refuse(*args, **kwargs):
        raise AssertionError("a response function created a figure")

    monkeypatch.setattr(Figure, "__init__", refuse)
    L, m = qarm_loops["tau_y dob error"]
    assert nyquist_response(L, margins=m).Z == 0
    assert nyquist_encirclements(2 / (s - 1)) == (-1, 1, 0)
    bode_response(L, margins=m)
    nichols_response(MATLAB_L).closed_loop_grid()


@pytest.mark.parametrize("L, delays", [
    (2 / (s - 1), (0.3, 0.7, 2.0)),                   # DM = 0.6046 s; P = 1
    (MATLAB_L, (0.05, 0.2, 0.6)),                      # DM = 0.2847 s... per crossover
    (10 / (s * (s + 1) * (s + 2)) * 0.5, (0.1, 1.0)),  # an integrator, indented
])
def test_delayed_nyquist_count_matches_pade_and_allmargin(L, delays):
    """One counter: the contour of L(s)exp(-sT) gives the unstable closed-loop poles that
    a 10th-order Pade approximation of the delay gives (an independent count), and
    allmargin's count of the same delayed loop is this contour's."""
    for tau in delays:
        num, den = control.pade(tau, 10)
        pade = int(np.sum(control.feedback(L * control.tf(num, den), 1).poles().real > 0))
        m = allmargin(L, delay=tau)
        r = nyquist_response(L, margins=m)
        assert (r.Z, m.unstable_closed_loop_poles) == (pade, pade), tau
        # the drawn image is the delayed loop's
        k = r.response.size // 2
        w = r.contour[k].imag
        assert r.response[k] == pytest.approx(
            complex(L(r.contour[k])) * np.exp(-r.contour[k] * tau), rel=1e-9), w


def test_nyquist_response_warns_on_disagreeing_margins_and_rejects_bad_input():
    with pytest.warns(RuntimeWarning, match="disagrees"):
        r = nyquist_response(2 / (s - 1), margins=allmargin(0.5 / (s - 1)))
    assert r.agrees_with_eigenvalues is False
    with pytest.raises(ValueError, match="passes through -1"):
        nyquist_response(1 / s**2)                          # closed-loop poles at +-j
    with pytest.raises(ValueError, match="continuous-time"):
        nyquist_response(control.c2d(1 / (s + 1), 0.1))
    with pytest.raises(TypeError, match="LoopMargins"):
        nyquist_response(MATLAB_L, margins="margins")
    with pytest.raises(ValueError, match="compression"):
        nyquist_response(MATLAB_L).compressed("sqrt")


def test_nyquist_compression_keeps_the_winding_and_the_unit_circle():
    L, (N, _P, _Z) = NYQUIST_CASES["0.5(s+1)/(s(s-1))"]
    r = nyquist_response(L)
    for mode in ("rational", "log", "none"):
        z = r.compressed(mode)
        np.testing.assert_allclose(np.angle(z / r.response), 0.0, atol=1e-12)   # radial
        closed = np.concatenate([np.conj(z[::-1]), z, np.conj(z[-1:])])
        turns = np.angle((closed[1:] + 1) / (closed[:-1] + 1)).sum() / (2 * math.pi)
        assert round(turns) == -N
    z = r.compressed("rational")
    np.testing.assert_allclose(np.abs(z), 2 * np.abs(r.response) / (1 + np.abs(r.response)))
    assert np.abs(z).max() <= 2.0
    np.testing.assert_array_equal(r.compressed("none"), r.response)


# -- Bode: the response is python-control's, margins on the grid -----------------------
BODE_CASES = {
    "matlab": MATLAB_L,
    "matlab ss": control.ss(MATLAB_L),
    "10(s+2)/(s^2(s+1))": 10 * (s + 2) / (s**2 * (s + 1)),
    "2/(s-1)": 2 / (s - 1),
    "lightly damped": 4 * (s + 1) / (s * (s**2 + 0.02 * s + 25)),
    "discrete": control.c2d(MATLAB_L, 0.05),
}


@pytest.mark.parametrize("name", list(BODE_CASES))
def test_bode_response_equals_python_control_frequency_response(name):
    L = BODE_CASES[name]
    r = bode_response(L)
    assert isinstance(r, BodeResponse)
    assert np.all(np.diff(r.omega) > 0)
    ref = np.asarray(control.frequency_response(L, r.omega).complex).reshape(-1)
    np.testing.assert_allclose(r.response, ref, rtol=1e-10)
    np.testing.assert_allclose(10 ** (r.magnitude_db / 20), np.abs(ref), rtol=1e-10)
    np.testing.assert_allclose(_wrap(r.phase_deg - np.degrees(np.angle(ref))), 0.0,
                               atol=1e-8)
    # Unwrapped (no jump of 180 deg or more between neighbours), anchored at -90 k.
    assert np.max(np.abs(np.diff(r.phase_deg))) < 90.0
    k = r.margins.integrators
    assert abs(r.phase_deg[0] - (-90.0 * k - (180.0 if name == "2/(s-1)" else 0.0))) < 90.0
    if L.dt:
        assert r.omega[-1] <= math.pi / L.dt * (1 + 1e-12)


def test_bode_response_of_every_workbench_loop(qarm_loops):
    """Within +-60 dB (every crossover of these loops) 1e-10 relative.  Beyond, the
    response is either at the integrators snapped onto the origin (allmargin's rule:
    |p|/w relative) or beside lightly damped zeros at -200 to -300 dB, where two
    evaluations of the same realisation disagree in their leading digits."""
    for name, (L, m) in qarm_loops.items():
        r = bode_response(L, margins=m)
        ref = np.asarray(control.frequency_response(L, r.omega).complex).reshape(-1)
        band = np.abs(r.magnitude_db) <= 60.0
        assert band.sum() > 200, name
        np.testing.assert_allclose(r.response[band], ref[band], rtol=1e-10, err_msg=name)
        np.testing.assert_allclose(_wrap(r.phase_deg[band] - np.degrees(np.angle(ref[band]))),
                                   0.0, atol=1e-8, err_msg=name)
        _check_crossovers(r, name)


def _check_crossovers(r, name=""):
    m = r.margins
    on = r.gc_index >= 0
    np.testing.assert_array_equal(r.omega[r.gc_index[on]], m.pm_frequency[on])
    np.testing.assert_allclose(r.magnitude_db[r.gc_index[on]], 0.0, atol=1e-8, err_msg=name)
    # PM = 180 + phase, wrapped: the phase's distance from its nearest -180 + 360 n line.
    np.testing.assert_allclose(r.phase_deg[r.gc_index[on]] - r.gc_critical_phase,
                               m.phase_margin[on], atol=1e-8, err_msg=name)
    assert np.all(np.mod(r.gc_critical_phase + 180.0, 360.0) == 0.0)
    on = r.pc_index >= 0
    np.testing.assert_array_equal(r.omega[r.pc_index[on]], m.gm_frequency[on])
    np.testing.assert_allclose(r.phase_deg[r.pc_index[on]], r.pc_critical_phase, atol=1e-6,
                               err_msg=name)
    np.testing.assert_allclose(r.magnitude_db[r.pc_index[on]],
                               -20 * np.log10(m.gain_margin[on]), atol=1e-8, err_msg=name)
    off = ~on
    assert np.all((m.gm_frequency[off] == 0) | np.isinf(m.gm_frequency[off])
                  | (m.gm_frequency[off] < r.omega[0]) | (m.gm_frequency[off] > r.omega[-1]))


def test_bode_response_crossovers_of_the_matlab_example():
    r = bode_response(MATLAB_L)
    (i,) = r.gc_index
    (j,) = r.pc_index
    assert r.omega[i] == pytest.approx(1.7844, abs=5e-5)
    assert r.phase_deg[i] + 180.0 == pytest.approx(29.1104, abs=5e-5)
    assert r.omega[j] == pytest.approx(math.sqrt(10), rel=1e-12)
    assert -r.magnitude_db[j] == pytest.approx(20 * math.log10(3.6), abs=1e-9)
    assert list(r.critical_phases) == [-180.0]
    _check_crossovers(r)


def test_bode_response_with_delay_and_user_grid():
    tau = 0.05
    m = allmargin(MATLAB_L, delay=tau)
    r = bode_response(MATLAB_L, margins=m)
    ref = np.asarray(control.frequency_response(MATLAB_L, r.omega).complex).reshape(-1)
    np.testing.assert_allclose(r.response, ref * np.exp(-1j * r.omega * tau), rtol=1e-10)
    assert r.delay == tau
    _check_crossovers(r)
    w = np.geomspace(0.1, 10, 7)
    r = bode_response(MATLAB_L, w)
    want = np.union1d(w, np.concatenate([r.margins.pm_frequency, r.margins.gm_frequency]))
    np.testing.assert_array_equal(r.omega, want)
    with pytest.raises(ValueError, match="omega"):
        bode_response(MATLAB_L, [1.0, -2.0])


def test_bode_response_negative_static_gain_lists_w0_crossover_off_grid():
    r = bode_response(2 / (s - 1))                 # L(0) = -2: GM 1/2 at w = 0
    assert list(r.margins.gm_frequency) == [0.0] and list(r.pc_index) == [-1]
    assert abs(r.phase_deg[0] + 180.0) < 10.0


def test_responses_are_frozen():
    for r in (bode_response(MATLAB_L), nichols_response(MATLAB_L),
              nyquist_response(MATLAB_L)):
        with pytest.raises(AttributeError):
            r.margins = None
        arrays = [v for v in vars(r).values() if isinstance(v, np.ndarray)]
        assert len(arrays) >= 4
        for a in arrays:
            assert not a.flags.writeable


# -- Nichols ----------------------------------------------------------------------------
def test_nichols_response_is_the_bode_data_with_its_chart():
    L = BODE_CASES["10(s+2)/(s^2(s+1))"]
    b, n = bode_response(L), nichols_response(L)
    assert isinstance(n, NicholsResponse)
    for f in ("omega", "response", "magnitude_db", "phase_deg", "gc_index", "pc_index"):
        np.testing.assert_array_equal(getattr(n, f), getattr(b, f))
    X, Y, T_db = n.closed_loop_grid()
    assert X.shape == Y.shape == T_db.shape == (241, 361)
    r, phi = 10 ** (Y / 20), np.radians(X)
    want = 10 * np.log10(r**2 / (1 + 2 * r * np.cos(phi) + r**2))
    ok = np.isfinite(T_db)
    np.testing.assert_allclose(T_db[ok], want[ok], atol=1e-9)
    # The chart spans the critical points and the locus, -60 to 60 dB at most.
    assert X.min() <= n.critical_phases.min() - 90 and X.max() >= n.critical_phases.max() + 90
    assert Y.min() >= -60.0 and Y.max() <= 60.0
    np.testing.assert_array_equal(np.mod(n.critical_phases + 180, 360), 0.0)
