"""Figures of qarm_ctrl.plots: what is drawn equals what was computed.

Every plot returns a ``control.ControlPlot``; its drawn lines are checked against the
data object it was given (exactly), against python-control's own evaluation ``L(1j*w)``
for the Bode curves, the margins of ``allmargin`` for every annotation (to the printed
precision), and the result objects' arrays for the sensitivity, disturbance, noise,
robustness and time-history plots.  The robustness map's nominal point is checked
against a hand computation of the vehicle's inertia (parallel-axis theorem).  The
numbers of the response objects themselves are tested in ``test_responses.py``.
"""

import dataclasses
import doctest
import importlib
import math
import re
import warnings

import control
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure

import qarm_ctrl as qc
from qarm_ctrl import plots
from qarm_ctrl.analysis import (
    BodeResponse,
    NicholsResponse,
    NyquistResponse,
    allmargin,
    bode_response,
    disturbance_responses,
    loop_sensitivities,
    nichols_response,
    noise_sensitivity,
    nyquist_response,
    robustness_map,
)
from qarm_ctrl.linear import transfer_functions
from qarm_ctrl.simulation import SIGNALS, SimulationResult

s = control.tf("s")
MATLAB_L = control.tf(25, [1, 10, 10, 10])  # allmargin's documented example


@pytest.fixture(autouse=True)
def _never_show_or_save(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("plot functions must neither show nor save a figure")

    monkeypatch.setattr(plt, "show", refuse)
    monkeypatch.setattr(plt, "savefig", refuse)
    monkeypatch.setattr(Figure, "savefig", refuse)
    monkeypatch.setattr(Figure, "show", refuse)


def _lines(ax, gid):
    return [ln for ln in ax.lines if ln.get_gid() == gid]


def _texts(ax, gid):
    return [t for t in ax.texts if t.get_gid() == gid]


def _check_control_plot(cplt, shape):
    """python-control's return: figure, axes of ``shape``, lines per axes, legend."""
    assert isinstance(cplt, control.ControlPlot)
    assert cplt.axes.shape == cplt.lines.shape == shape
    for ax, lines in zip(cplt.axes.flat, cplt.lines.flat, strict=True):
        assert isinstance(ax, Axes) and ax.figure is cplt.figure
        assert lines and all(ln in ax.lines for ln in lines)
    legends = [cplt.legend] if cplt.axes.size == 1 else list(cplt.legend.flat)
    assert legends == [a.get_legend() for a in cplt.axes.flat]
    return cplt


@pytest.fixture(scope="module")
def workbench():
    """The workbench loops the brief names, and a third with three gain crossovers."""
    loops = {
        "tau_y dob": qc.loop_transfer("tau_y", controller="dob"),
        "ay baseline measurement": qc.loop_transfer(
            "ay", controller="baseline",
            config=qc.ControllerConfig(derivative="measurement")),
        "ax dob": qc.loop_transfer("ax", controller="dob"),
    }
    return {k: (L, allmargin(L)) for k, L in loops.items()}


# -- Bode ------------------------------------------------------------------------------
def _check_bode_annotations(cplt, m):
    ax_mag, ax_ph = cplt.axes[:, 0]
    # Gain crossovers: one marker per crossover on both axes, at 0 dB.
    for ax in (ax_mag, ax_ph):
        (gc,) = _lines(ax, "gain-crossovers") if m.pm_frequency.size else [None]
        if gc is not None:
            np.testing.assert_array_equal(gc.get_xdata(), m.pm_frequency)
    if m.pm_frequency.size:
        (gc_mag,) = _lines(ax_mag, "gain-crossovers")
        np.testing.assert_allclose(gc_mag.get_ydata(), 0.0, atol=1e-6)
        (gc_ph,) = _lines(ax_ph, "gain-crossovers")
        # the drawn phase is 180 deg + PM away from a -180 + 360 n line ... (mod 360)
        off = np.mod(np.asarray(gc_ph.get_ydata()) + 180.0 - m.phase_margin + 180.0,
                     360.0) - 180.0
        np.testing.assert_allclose(off, 0.0, atol=1e-6)
    pm_texts = _texts(ax_ph, "pm-text")
    assert len(pm_texts) == m.pm_frequency.size
    for t, pm, dm in zip(pm_texts, m.phase_margin, m.delay_margin, strict=True):
        got = re.fullmatch(r"PM (-?\d+\.\d)°\nDM (\S+) ms", t.get_text())
        assert got, t.get_text()
        assert got[1] == f"{pm:.1f}"
        assert got[2] == f"{dm * 1e3:.4g}"
    # Phase crossovers at 0 < w < inf: marker on -180 + 360 n, GM in dB.
    finite = (m.gm_frequency > 0) & np.isfinite(m.gm_frequency)
    gm_texts = _texts(ax_mag, "gm-text")
    assert len(gm_texts) == int(finite.sum())
    for t, gm in zip(gm_texts, m.gain_margin[finite], strict=True):
        assert t.get_text() == f"GM {20 * math.log10(gm):+.1f} dB"
    if finite.any():
        (pc,) = _lines(ax_ph, "phase-crossovers")
        np.testing.assert_array_equal(pc.get_xdata(), m.gm_frequency[finite])
        ph = np.asarray(pc.get_ydata())
        np.testing.assert_allclose(np.mod(ph + 180.0 + 1e-3, 360.0) - 1e-3, 0.0, atol=1e-6)
        (pc_mag,) = _lines(ax_mag, "phase-crossovers")
        np.testing.assert_allclose(pc_mag.get_ydata(), -20 * np.log10(m.gain_margin[finite]),
                                   rtol=1e-9, atol=1e-9)
    else:
        assert not _lines(ax_ph, "phase-crossovers")


def test_bode_marks_matlab_example_margins():
    m = allmargin(MATLAB_L)
    cplt = _check_control_plot(plots.bode_margins_plot(MATLAB_L, m), (2, 1))
    assert isinstance(cplt.figure, Figure) and len(cplt.figure.axes) == 2
    _check_bode_annotations(cplt, m)
    ax_mag, ax_ph = cplt.axes[:, 0]
    assert [t.get_text() for t in _texts(ax_ph, "pm-text")] == ["PM 29.1°\nDM 284.7 ms"]
    assert [t.get_text() for t in _texts(ax_mag, "gm-text")] == ["GM +11.1 dB"]
    assert ax_mag.get_xscale() == "log"
    assert ax_mag.get_ylabel() == "|L| [dB]" and ax_ph.get_ylabel() == "∠L [deg]"


@pytest.mark.parametrize("name", ["tau_y dob", "ay baseline measurement", "ax dob"])
def test_bode_marks_every_crossover_of_workbench_loops(workbench, name):
    L, m = workbench[name]
    cplt = plots.bode_margins_plot(L, m)
    _check_bode_annotations(cplt, m)
    if name == "ax dob":
        assert m.pm_frequency.size == 3  # several gain crossovers, each marked
    if name == "tau_y dob":
        assert m.gm_frequency.size == 2
    assert ("NOT stable" in cplt.axes[0, 0].get_title()) == (not m.stable)


@pytest.mark.parametrize("name", ["matlab", "tau_y dob"])
def test_bode_curves_equal_the_frequency_response(workbench, name):
    L, m = (MATLAB_L, allmargin(MATLAB_L)) if name == "matlab" else workbench[name]
    cplt = plots.bode_margins_plot(L, m)
    (mag,) = _lines(cplt.axes[0, 0], "L-magnitude")
    (ph,) = _lines(cplt.axes[1, 0], "L-phase")
    w = np.asarray(mag.get_xdata())
    np.testing.assert_array_equal(w, ph.get_xdata())
    assert np.all(np.diff(w) > 0)
    # A few frequencies above 0.1 rad/s: the integrators snapped onto the origin
    # (allmargin's rule) move |L| by |p|/w ~ 5e-7 there, below the tolerance.
    pick = np.nonzero(w > 0.1)[0][:: max(1, int(np.sum(w > 0.1)) // 6)]
    ref = np.array([complex(L(1j * x)) for x in w[pick]])
    np.testing.assert_allclose(np.asarray(mag.get_ydata())[pick], 20 * np.log10(np.abs(ref)),
                               atol=1e-4)
    dphi = np.asarray(ph.get_ydata())[pick] - np.degrees(np.angle(ref))
    np.testing.assert_allclose(np.mod(dphi + 180.0, 360.0) - 180.0, 0.0, atol=1e-4)
    # Anchored at the low-frequency asymptote, -90 deg per integrator.
    k = m.integrators
    assert abs(ph.get_ydata()[0] - (-90.0 * k)) < 90.0
    # The phase is continuous: no jump above 90 deg between neighbours.
    assert np.max(np.abs(np.diff(ph.get_ydata()))) < 90.0


def test_bode_phase_starts_at_minus_180_for_negative_static_gain_and_lists_w0_margin():
    L = control.tf(2, [1, -1])               # L(0) = -2: GM 1/2 at w = 0
    m = allmargin(L)
    cplt = plots.bode_margins_plot(L, m)
    (ph,) = _lines(cplt.axes[1, 0], "L-phase")
    assert abs(ph.get_ydata()[0] + 180.0) < 10.0
    assert not _lines(cplt.axes[1, 0], "phase-crossovers")      # w = 0 is not on a log axis
    (box,) = _texts(cplt.axes[0, 0], "off-axis-margins")
    assert "GM -6.0 dB at ω = 0" in box.get_text()
    _check_bode_annotations(cplt, m)


def test_bode_includes_the_margins_loop_delay_and_discrete_loops():
    tau = 0.05
    m = allmargin(MATLAB_L, delay=tau)
    cplt = plots.bode_margins_plot(MATLAB_L, m)
    (ph,) = _lines(cplt.axes[1, 0], "L-phase")
    w = np.asarray(ph.get_xdata())[::50]
    want = np.degrees(np.angle(np.array([complex(MATLAB_L(1j * x)) for x in w])
                               * np.exp(-1j * w * tau)))
    d = np.asarray(ph.get_ydata())[::50] - want
    np.testing.assert_allclose(np.mod(d + 180, 360) - 180, 0.0, atol=1e-6)
    _check_bode_annotations(cplt, m)
    Ld = control.c2d(MATLAB_L, 0.05)
    cplt = plots.bode_margins_plot(Ld)
    (mag,) = _lines(cplt.axes[0, 0], "L-magnitude")
    assert mag.get_xdata()[-1] <= math.pi / 0.05 * (1 + 1e-12)
    _check_bode_annotations(cplt, allmargin(Ld))


def test_bode_user_grid_is_drawn_as_given_plus_crossovers():
    w = np.geomspace(0.1, 10, 7)
    m = allmargin(MATLAB_L)
    cplt = plots.bode_margins_plot(MATLAB_L, m, omega=w)
    (mag,) = _lines(cplt.axes[0, 0], "L-magnitude")
    want = np.union1d(w, np.concatenate([m.pm_frequency, m.gm_frequency]))
    np.testing.assert_array_equal(mag.get_xdata(), want)


# -- Nyquist plot ----------------------------------------------------------------------
# The counts of these loops (and many more) against the closed-loop eigenvalues are in
# test_responses.py; here: that the plot draws and reports the same winding.
NYQUIST_CASES = {
    # name: (L, (N, P, Z)) -- Z from the closed-loop characteristic polynomial by hand
    "2/(s-1)": (2 / (s - 1), (-1, 1, 0)),
    "0.5(s+1)/(s(s-1))": (0.5 * (s + 1) / (s * (s - 1)), (1, 1, 2)),
    "10/(s(s+1)(s+2)), K > 6": (10 / (s * (s + 1) * (s + 2)), (2, 0, 2)),
    "(s+1)/(s^2+4), poles on the axis": ((s + 1) / (s**2 + 4), (0, 0, 0)),
}


def _drawn_winding(ax) -> int:
    """Counter-clockwise turns about -1 of the drawn closed curve (both branches)."""
    (pos,) = _lines(ax, "nyquist-positive")
    z = np.asarray(pos.get_xdata()) + 1j * np.asarray(pos.get_ydata())
    closed = np.concatenate([np.conj(z[::-1]), z, np.conj(z[-1:])])
    turns = np.angle((closed[1:] + 1) / (closed[:-1] + 1)).sum()
    return round(turns / (2 * math.pi))


@pytest.mark.parametrize("compression", ["rational", "log", "none"])
@pytest.mark.parametrize("name", ["2/(s-1)", "0.5(s+1)/(s(s-1))", "10/(s(s+1)(s+2)), K > 6",
                                  "(s+1)/(s^2+4), poles on the axis"])
def test_nyquist_plot_counts_and_draws_the_same_winding(name, compression):
    L, (N, P, Z) = NYQUIST_CASES[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        cplt = _check_control_plot(plots.nyquist_plot(L, compression=compression), (1, 1))
    ax = cplt.axes[0, 0]
    assert ax.get_title().splitlines()[-1] == f"N = {N}, P = {P}, Z = N + P = {Z}"
    # The radial compression keeps the winding about -1: the drawn curve has it too.
    assert _drawn_winding(ax) == -N
    (crit,) = _lines(ax, "critical-point")
    assert (crit.get_xdata()[0], crit.get_ydata()[0]) == (-1.0, 0.0)
    (unit,) = _lines(ax, "unit-circle")
    np.testing.assert_allclose(np.hypot(unit.get_xdata(), unit.get_ydata()), 1.0)
    has_indent = bool(_lines(ax, "nyquist-indentation"))
    assert has_indent == (name != "2/(s-1)")
    arrows = [t for t in ax.texts if t.get_gid() == "direction-arrow"]
    assert len(arrows) == 4                                 # 2 per branch by default
    if compression == "rational":
        (pos,) = _lines(ax, "nyquist-positive")
        assert np.max(np.hypot(pos.get_xdata(), pos.get_ydata())) <= 2.0
    m = allmargin(L)
    if m.pm_frequency.size:
        (gc,) = _lines(ax, "gain-crossovers")
        assert len(gc.get_xdata()) == m.pm_frequency.size
        np.testing.assert_allclose(np.hypot(gc.get_xdata(), gc.get_ydata()), 1.0, rtol=1e-8)


@pytest.mark.parametrize("name, Z", [("tau_y dob", 0), ("ay baseline measurement", 2)])
def test_nyquist_plot_of_workbench_loops_agrees_with_allmargin(workbench, name, Z):
    L, m = workbench[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        cplt = plots.nyquist_plot(L, m)
    ax = cplt.axes[0, 0]
    assert ax.get_title().endswith(f"Z = N + P = {Z}")
    (count,) = _texts(ax, "nyquist-count")
    assert f"allmargin: {Z} unstable (agrees)" in count.get_text()
    assert _drawn_winding(ax) == -Z           # P = 0 for these loops
    (ind,) = _lines(ax, "nyquist-indentation")
    assert f"({m.integrators} integrators)" in ind.get_label()


def test_nyquist_plot_warns_when_margins_disagree_and_draws_delayed_loops():
    with pytest.warns(RuntimeWarning, match="disagrees"):
        plots.nyquist_plot(2 / (s - 1), allmargin(0.5 / (s - 1)))
    # DM = 0.2847 s: with 0.4 s of delay the loop is unstable, and the plot says so
    m = allmargin(MATLAB_L, delay=0.4)
    cp = plots.nyquist_plot(MATLAB_L, m)
    (count,) = _texts(cp.axes[0, 0], "nyquist-count")
    assert f"allmargin: {m.unstable_closed_loop_poles} unstable (agrees)" in count.get_text()
    assert m.unstable_closed_loop_poles == 2
    with pytest.raises(ValueError, match="compression"):
        plots.nyquist_plot(MATLAB_L, compression="sqrt")


# -- Nichols ---------------------------------------------------------------------------
def test_nichols_plot_marks_critical_point_margins_and_m_circles(workbench):
    m = allmargin(MATLAB_L)
    cplt = _check_control_plot(plots.nichols_plot(MATLAB_L, m), (1, 1))
    ax = cplt.axes[0, 0]
    (crit,) = _lines(ax, "critical-points")
    assert -180.0 in list(crit.get_xdata()) and set(crit.get_ydata()) == {0.0}
    (gc,) = _lines(ax, "gain-crossovers")
    assert len(gc.get_xdata()) == m.pm_frequency.size
    np.testing.assert_allclose(gc.get_ydata(), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(gc.get_xdata()) + 180.0, m.phase_margin, atol=1e-6)
    assert [t.get_text() for t in _texts(ax, "pm-text")] == ["PM 29.1°\nDM 284.7 ms"]
    assert [t.get_text() for t in _texts(ax, "gm-text")] == ["GM +11.1 dB"]
    assert any(c.get_gid() == "m-circles" for c in ax.collections)
    cplt = plots.nichols_plot(MATLAB_L, m, m_circles=None)
    assert not any(c.get_gid() == "m-circles" for c in cplt.axes[0, 0].collections)
    L, m = workbench["ax dob"]
    cplt = plots.nichols_plot(L, m, db_limits=(-40, 40))
    assert len(_lines(cplt.axes[0, 0], "gain-crossovers")[0].get_xdata()) == 3
    assert cplt.axes[0, 0].get_ylim() == (-40, 40)


# -- Sensitivity, disturbance, noise ---------------------------------------------------
@pytest.fixture(scope="module")
def sensitivities():
    return {c: loop_sensitivities("tau_y", controller=c) for c in ("baseline", "dob")}


def test_sensitivity_plot_overlays_results_and_marks_peaks(sensitivities):
    rs = [sensitivities["baseline"], sensitivities["dob"]]
    cplt = _check_control_plot(plots.sensitivity_plot(rs), (1, 1))
    (ax,) = cplt.figure.axes
    S, T = _lines(ax, "S"), _lines(ax, "T")
    assert len(S) == len(T) == 2
    for line, r in zip(S, rs, strict=True):
        np.testing.assert_allclose(line.get_ydata(), 20 * np.log10(np.abs(r.S)))
    Ms, Mt = _lines(ax, "Ms"), _lines(ax, "Mt")
    assert len(Ms) == len(Mt) == 2
    for mk, r in zip(Mt, rs, strict=True):
        assert mk.get_xdata()[0] == r.w_Mt
        assert mk.get_ydata()[0] == pytest.approx(20 * math.log10(r.Mt))
        assert f"Mt = {r.Mt:.3g}" in mk.get_label()
    for mk, r in zip(Ms, rs, strict=True):    # Ms = 1 reached as w -> inf: at the grid end
        assert math.isinf(r.w_Ms) and mk.get_xdata()[0] == r.omega[-1]
        assert "ω → ∞" in mk.get_label()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "baseline (error): |S|" in labels and "dob (error): |T|" in labels
    assert S[0].get_color() != S[1].get_color()


def test_sensitivity_plot_gang_of_four_and_unstable_loop(sensitivities):
    r = sensitivities["dob"]
    cplt = _check_control_plot(plots.sensitivity_plot(r, gang_of_four=True), (2, 2))
    assert len(cplt.figure.axes) == 4
    (ps,) = _lines(cplt.axes[0, 1], "PS")
    np.testing.assert_allclose(ps.get_ydata(), 20 * np.log10(np.abs(r.PS)))
    assert "rad/(N m)" in cplt.axes[0, 1].get_ylabel()
    assert len(_lines(cplt.axes[1, 1], "Ms")) == 1 and len(_lines(cplt.axes[0, 0], "Mt")) == 1
    bad = loop_sensitivities("ay", controller="baseline",
                             config=qc.ControllerConfig(derivative="measurement"))
    cplt = plots.sensitivity_plot(bad)
    assert not _lines(cplt.axes[0, 0], "Ms")
    assert "(closed loop unstable)" in _lines(cplt.axes[0, 0], "S")[0].get_label()
    with pytest.raises(TypeError):
        plots.sensitivity_plot([r, "dob"])


@pytest.fixture(scope="module")
def disturbances():
    return disturbance_responses(controllers=("baseline", "dob"))


def test_disturbance_plot_one_channel_and_all(disturbances):
    r = disturbances
    cplt = _check_control_plot(plots.disturbance_plot(r, ("tau_y_dis", "theta")), (1, 1))
    (ax,) = cplt.figure.axes
    for ctrl in r.controllers:
        (line,) = _lines(ax, f"{ctrl}:tau_y_dis->theta")
        np.testing.assert_allclose(line.get_ydata(), np.abs(r.get(ctrl, "tau_y_dis", "theta")))
    peaks = _lines(ax, "peak")
    assert len(peaks) == 2
    for mk, ctrl in zip(peaks, r.controllers, strict=True):
        pk, wpk = r.peak(ctrl, "tau_y_dis", "theta")
        assert (mk.get_xdata()[0], mk.get_ydata()[0]) == (wpk, pk)
    assert ax.get_ylabel() == "|theta / tau_y_dis| [rad/(N m)]"
    assert ax.get_xscale() == ax.get_yscale() == "log"
    cplt = _check_control_plot(plots.disturbance_plot(r), (len(r.channels), 1))
    assert len(cplt.figure.axes) == len(r.channels)
    for k, (inp, out) in enumerate(r.channels):
        assert cplt.axes[k, 0].get_title() == f"{inp} → {out}"
    cplt = plots.disturbance_plot(r, [("fe_x", "x"), 0], controllers=["dob"])
    assert len(cplt.figure.axes) == 2 and len(cplt.lines[0, 0]) == 2      # curve + peak
    with pytest.raises(ValueError, match="not in the result"):
        plots.disturbance_plot(r, ("tau_y_dis", "psi"))


@pytest.fixture(scope="module")
def noise():
    return noise_sensitivity()


def test_noise_plot_draws_high_frequency_gains(noise):
    r = noise
    cplt = _check_control_plot(plots.noise_plot(r, ("wy_noise", "tau_y_cmd")), (1, 1))
    (ax,) = cplt.figure.axes
    hf = sorted(ln.get_ydata()[0] for ln in _lines(ax, "hf-gain"))
    np.testing.assert_allclose(hf, sorted(np.abs(r.high_frequency_gain[:, 1])))
    np.testing.assert_allclose(hf, [8.0, 8.21], rtol=1e-9)
    (line,) = _lines(ax, "dob:wy_noise->tau_y_cmd")
    np.testing.assert_allclose(line.get_ydata(), np.abs(r.response[1, 1]))


# -- Robustness map --------------------------------------------------------------------
@pytest.fixture(scope="module")
def rmap():
    return robustness_map("pitch", ratios=np.geomspace(0.2, 5, 9),
                          bandwidths=np.geomspace(0.3, 300, 9), delays=[0.0, 0.01])


def test_robustness_map_plot_delay_margin(rmap):
    cplt = _check_control_plot(
        plots.robustness_map_plot(rmap, quantity="delay_margin", delay=0.01, nominal=True),
        (1, 1))
    ax, cax = cplt.figure.axes
    assert ax is cplt.axes[0, 0]
    assert ax.get_xscale() == ax.get_yscale() == "log"
    assert cax.get_ylabel() == "delay margin [ms]"
    (mesh,) = [c for c in ax.collections if c.get_gid() == "robustness-map"]
    shown = np.ma.asarray(mesh.get_array()).reshape(9, 9)
    st_ = rmap.sel("stable", delay=0.01)
    dm = rmap.sel("delay_margin", delay=0.01)
    assert st_.any() and not st_.all()
    np.testing.assert_array_equal(np.ma.getmaskarray(shown), ~st_)
    np.testing.assert_allclose(shown[st_], 1e3 * dm[st_])
    assert any(c.get_gid() == "stability-boundary" for c in ax.collections)
    (star,) = _lines(ax, "nominal")
    J = transfer_functions().inertia["pitch"]
    assert star.get_xdata()[0] == rmap.gains.g_2 == 3.0
    assert star.get_ydata()[0] == pytest.approx(J / rmap.nominal_inertia)
    assert star.get_ydata()[0] == pytest.approx(1.1985, abs=5e-4)
    assert "delay 10 ms" in ax.get_title()
    with pytest.warns(FutureWarning, match="nominal=True"):
        old = plots.robustness_map_plot(rmap, nominal="paper")
    (old_star,) = _lines(old.axes[0, 0], "nominal")
    assert (old_star.get_xdata()[0], old_star.get_ydata()[0]) == (star.get_xdata()[0],
                                                                  star.get_ydata()[0])


def _inertia_about_com(p: qc.QuadArmParams, q1: float) -> np.ndarray:
    """Hand computation of the vehicle's inertia tensor about the system CoM (body axes):
    the three bodies' inertias plus the parallel-axis terms (conventions.md: link 1 along
    -z_b from the body origin, link 2 from its end at the angle q1)."""
    c, s_ = math.cos(q1), math.sin(q1)
    r1 = np.array([0.0, 0.0, -p.L_1 / 2])
    r2 = np.array([p.L_2 / 2 * c, 0.0, -p.L_1 + p.L_2 / 2 * s_])
    com = (p.m_1 * r1 + p.m_2 * r2) / p.m_total
    R2 = np.column_stack([[c, 0.0, s_], [0.0, -1.0, 0.0], [s_, 0.0, -c]])
    I2 = R2 @ np.diag([p.I_x2, p.I_y2, p.I_z2]) @ R2.T

    def shift(m, r):
        d = r - com
        return m * (d @ d * np.eye(3) - np.outer(d, d))

    return (np.diag([p.I_x, p.I_y, p.I_z]) + shift(p.m_q, np.zeros(3))
            + np.diag([p.I_x1, p.I_y1, p.I_z1]) + shift(p.m_1, r1) + I2 + shift(p.m_2, r2))


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_robustness_map_keeps_its_vehicle_and_marks_its_nominal_point(axis):
    """A doubled link-2 mass moves the nominal point: the star sits at the J/J_n of the
    vehicle the map was computed for, not at the paper's."""
    heavy = qc.QuadArmParams(m_2=0.44)
    gains = qc.gains_preset("paper-hover")
    m = robustness_map(axis, ratios=np.geomspace(0.5, 4, 5), bandwidths=[1.0, 3.0, 10.0],
                       params=heavy, gains=gains)
    assert m.params is heavy and m.gains is gains and m.config == qc.ControllerConfig()
    assert m.design is None
    k = {"roll": 0, "pitch": 1}[axis]
    J_n = (heavy.I_x, heavy.I_y)[k]
    assert m.nominal_inertia == J_n
    J = _inertia_about_com(heavy, -math.pi / 2)[k, k]   # arm hanging
    assert transfer_functions(heavy).inertia[axis] == pytest.approx(J, rel=1e-9)
    ratio, g = m.nominal_point()
    assert ratio == pytest.approx(J / J_n, rel=1e-9)
    assert g == getattr(gains, ("g_1", "g_2")[k])
    paper = robustness_map(axis, ratios=[1.0], bandwidths=[3.0]).nominal_point()[0]
    assert ratio > paper + 0.1             # the heavier arm is a real move on the map
    cplt = plots.robustness_map_plot(m, quantity="stable", nominal=True)
    (star,) = _lines(cplt.axes[0, 0], "nominal")
    assert star.get_xdata()[0] == g
    assert star.get_ydata()[0] == pytest.approx(J / J_n, rel=1e-9)
    assert f"J/J_n = {J / J_n:.4g}" in star.axes.get_legend().get_texts()[-1].get_text()


@pytest.mark.parametrize("quantity", list(plots.robustness._MAP_QUANTITIES))
def test_robustness_map_plot_every_quantity(rmap, quantity):
    cplt = plots.robustness_map_plot(rmap, quantity=quantity, nominal=(1.2, 3.0))
    cax = cplt.figure.axes[1]
    if quantity == "stable":
        assert [t.get_text() for t in cax.get_yticklabels()] == ["unstable", "stable"]
    else:
        assert cax.get_ylabel().endswith("]")
    assert _lines(cplt.axes[0, 0], "nominal")[0].get_xdata()[0] == 3.0


def test_robustness_map_plot_rejects_unknown_quantity(rmap):
    with pytest.raises(ValueError, match="quantity"):
        plots.robustness_map_plot(rmap, quantity="margin")
    with pytest.raises(ValueError, match="nominal"):
        plots.robustness_map_plot(rmap, nominal="nominal")


# -- Time histories --------------------------------------------------------------------
def _synthetic(controller: str, diverged_at=None) -> SimulationResult:
    t = np.linspace(0.0, 2.0, 101)
    sig = {k: np.zeros_like(t) for k in SIGNALS}
    sig["x"] = 0.1 * np.sin(t)
    sig["x_ref"] = np.full_like(t, 0.05)
    sig["theta"] = 0.2 * t
    sig["phi"] = -0.1 * t
    return SimulationResult(t=t, signals=sig, metrics={}, scenario="synthetic",
                            controller=controller, engine="fast", diverged_at=diverged_at)


def test_time_history_plot_overlays_errors_degrees_and_divergence():
    runs = [_synthetic("baseline", diverged_at=1.5), _synthetic("dob")]
    cplt = _check_control_plot(plots.time_history_plot(runs), (5, 1))
    axes = list(cplt.axes[:, 0])
    assert axes == cplt.figure.axes
    assert [a.get_ylabel() for a in axes] == [
        "x − x_ref [m]", "y − y_ref [m]", "z − z_ref [m]", "θ [deg]", "φ [deg]"]
    (x0,) = _lines(axes[0], "baseline:x")
    np.testing.assert_allclose(x0.get_ydata(), runs[0]["x"] - 0.05)
    (th,) = _lines(axes[3], "dob:theta")
    np.testing.assert_allclose(th.get_ydata(), np.degrees(runs[1]["theta"]))
    for a in axes:
        (div,) = _lines(a, "diverged")
        assert div.get_xdata()[0] == 1.5 and div.get_color() == "C0"
    labels = [t.get_text() for t in cplt.legend[0, 0].get_texts()]
    assert labels == ["baseline", "baseline diverged at 1.5 s", "dob"]
    cplt = plots.time_history_plot(runs[1], ("x", "vx"), errors=False)
    assert [a.get_ylabel() for a in cplt.axes[:, 0]] == ["x [m]", "vx [m/s]"]
    with pytest.raises(KeyError, match="no signal"):
        plots.time_history_plot(runs, ("x", "bogus"))


def test_time_history_plot_fig_and_ax_arguments():
    fig = plt.figure()
    out = plots.time_history_plot(_synthetic("dob"), ("x", "theta"), fig=fig)
    assert out.figure is fig and len(fig.axes) == 2
    again = plots.time_history_plot(_synthetic("baseline"), ("x", "theta"), fig=fig)
    assert again.figure is fig and len(fig.axes[0].lines) == 2       # overlaid on its axes
    assert [ln.get_gid() for ln in again.lines[0, 0]] == ["baseline:x"]   # only its own
    with pytest.raises(ValueError, match="axes"):
        plots.time_history_plot(_synthetic("dob"), ("x", "y", "z"), fig=fig)
    fig2, axs = plt.subplots(2, 1)
    out = plots.time_history_plot(_synthetic("dob"), ("x", "theta"), ax=axs)
    assert out.figure is fig2 and list(out.axes[:, 0]) == list(axs)
    with pytest.raises(ValueError, match="not both"):
        plots.time_history_plot(_synthetic("dob"), ("x", "theta"), ax=axs, fig=fig2)


def test_simulation_result_plot_delegates_to_the_time_history_plot():
    r = _synthetic("dob", diverged_at=1.0)
    cplt = r.plot(("x", "theta"), errors=False, title="t")
    want = plots.time_history_plot(r, ("x", "theta"), errors=False, title="t")
    assert isinstance(cplt, control.ControlPlot) and cplt.axes.shape == (2, 1)
    for got, ref in zip(cplt.lines.flat, want.lines.flat, strict=True):
        assert [ln.get_gid() for ln in got] == [ln.get_gid() for ln in ref]
        for a, b in zip(got, ref, strict=True):
            np.testing.assert_array_equal(a.get_xydata(), b.get_xydata())
    assert cplt.figure.get_suptitle() == "t"
    assert [a.get_ylabel() for a in r.plot().axes[:, 0]] == [
        "x − x_ref [m]", "y − y_ref [m]", "z − z_ref [m]", "φ [deg]", "θ [deg]",
        "ψ − ψ_ref [deg]"]


# -- What is drawn is the data it was given --------------------------------------------
def _xy(line):
    return np.asarray(line.get_xdata(), dtype=float), np.asarray(line.get_ydata(), dtype=float)


@pytest.mark.parametrize("name", ["matlab", "tau_y dob", "ax dob"])
def test_loop_plots_draw_exactly_the_response_given(workbench, name):
    L, m = (MATLAB_L, allmargin(MATLAB_L)) if name == "matlab" else workbench[name]
    b = bode_response(L, margins=m)
    cplt = plots.bode_margins_plot(b)
    (mag,) = _lines(cplt.axes[0, 0], "L-magnitude")
    (ph,) = _lines(cplt.axes[1, 0], "L-phase")
    assert mag in cplt.lines[0, 0] and ph in cplt.lines[1, 0]
    for line, y in ((mag, b.magnitude_db), (ph, b.phase_deg)):
        x, yd = _xy(line)
        np.testing.assert_array_equal(x, b.omega)
        np.testing.assert_array_equal(yd, y)
    gi = b.gc_index[b.gc_index >= 0]
    (gc,) = _lines(cplt.axes[1, 0], "gain-crossovers")
    np.testing.assert_array_equal(_xy(gc)[0], b.omega[gi])
    np.testing.assert_array_equal(_xy(gc)[1], b.phase_deg[gi])
    levels = sorted({float(ln.get_ydata()[0])
                     for ln in _lines(cplt.axes[1, 0], "critical-phase-line")})
    np.testing.assert_array_equal(levels, b.critical_phases)

    n = nichols_response(L, margins=m)
    cplt = plots.nichols_plot(n)
    (locus,) = _lines(cplt.axes[0, 0], "nichols")
    np.testing.assert_array_equal(_xy(locus)[0], n.phase_deg)
    np.testing.assert_array_equal(_xy(locus)[1], n.magnitude_db)
    (crit,) = _lines(cplt.axes[0, 0], "critical-points")
    np.testing.assert_array_equal(_xy(crit)[0], n.critical_phases)
    # A Bode response holds the same data: the Nichols plot draws it alike.
    (again,) = _lines(plots.nichols_plot(b).axes[0, 0], "nichols")
    np.testing.assert_array_equal(again.get_xydata(), locus.get_xydata())


@pytest.mark.parametrize("compression", ["rational", "none"])
def test_nyquist_plot_draws_exactly_the_response_given(workbench, compression):
    L, m = workbench["tau_y dob"]
    r = nyquist_response(L, margins=m)
    cplt = plots.nyquist_plot(r, compression=compression)
    ax = cplt.axes[0, 0]
    z = r.compressed(compression)
    (pos,) = _lines(ax, "nyquist-positive")
    (neg,) = _lines(ax, "nyquist-negative")
    np.testing.assert_array_equal(_xy(pos)[0], z.real)
    np.testing.assert_array_equal(_xy(pos)[1], z.imag)
    np.testing.assert_array_equal(_xy(neg)[1], -z.imag)
    (ind,) = _lines(ax, "nyquist-indentation")
    xi = _xy(ind)[0][: z.size]
    np.testing.assert_array_equal(np.isfinite(xi), r.indentation)
    np.testing.assert_array_equal(xi[r.indentation], z.real[r.indentation])
    (gc,) = _lines(ax, "gain-crossovers")
    g = r.gc_response if compression == "none" else \
        2 * r.gc_response / (1 + np.abs(r.gc_response))
    np.testing.assert_allclose(_xy(gc)[0], g.real, rtol=1e-12)
    assert ax.get_title().endswith(f"N = {r.N}, P = {r.P}, Z = N + P = {r.Z}")


def test_plots_of_a_system_draw_its_response(workbench):
    L, m = workbench["tau_y dob"]
    pairs = [(plots.bode_margins_plot(L, m), bode_response(L, margins=m).plot(), "L-phase", 1),
             (plots.nichols_plot(L, m), nichols_response(L, margins=m).plot(), "nichols", 0),
             (plots.nyquist_plot(L, m), nyquist_response(L, margins=m).plot(),
              "nyquist-positive", 0)]
    for from_system, from_data, gid, row in pairs:
        (a,) = _lines(from_system.axes[row, 0], gid)
        (b,) = _lines(from_data.axes[row, 0], gid)
        np.testing.assert_array_equal(a.get_xydata(), b.get_xydata())
        assert from_system.axes[0, 0].get_title() == from_data.axes[0, 0].get_title()


def test_a_response_carries_its_computation_arguments():
    b = bode_response(MATLAB_L)
    with pytest.raises(ValueError, match="margins and omega"):
        plots.bode_margins_plot(b, allmargin(MATLAB_L))
    with pytest.raises(ValueError, match="margins and omega"):
        plots.nichols_plot(nichols_response(MATLAB_L), omega=[1.0, 2.0])
    with pytest.raises(ValueError, match="indent_radius"):
        plots.nyquist_plot(nyquist_response(MATLAB_L), indent_radius=1e-3)
    with pytest.raises(TypeError):
        plots.bode_margins_plot(nyquist_response(MATLAB_L))


# -- Every function draws into the axes it is given ------------------------------------
def test_plot_functions_honour_the_given_axes(sensitivities, disturbances, noise, rmap):
    cases = [
        (lambda a: plots.bode_margins_plot(MATLAB_L, ax=a), dict(nrows=2)),
        (lambda a: plots.nyquist_plot(MATLAB_L, ax=a), {}),
        (lambda a: plots.nichols_plot(MATLAB_L, ax=a), {}),
        (lambda a: plots.sensitivity_plot(sensitivities["dob"], ax=a), {}),
        (lambda a: plots.sensitivity_plot(sensitivities["dob"], gang_of_four=True, ax=a),
         dict(nrows=2, ncols=2)),
        (lambda a: plots.disturbance_plot(disturbances, ("fe_x", "x"), ax=a), {}),
        (lambda a: plots.noise_plot(noise, [0, 1], ax=a), dict(nrows=2)),
        (lambda a: plots.robustness_map_plot(rmap, ax=a), {}),
        (lambda a: plots.time_history_plot(_synthetic("dob"), ("x", "theta"), ax=a),
         dict(nrows=2)),
    ]
    for draw, shape in cases:
        fig, axes = plt.subplots(**shape)
        out = draw(axes)
        assert isinstance(out, control.ControlPlot) and out.figure is fig
        assert list(out.axes.flat) == list(np.ravel(axes))
        for a in np.ravel(axes):
            assert a.lines or a.collections
        plt.close(fig)
    fig, a = plt.subplots()
    with pytest.raises(ValueError, match="needs 2"):
        plots.bode_margins_plot(MATLAB_L, ax=a)
    with pytest.raises(TypeError, match="LoopMargins"):
        plots.bode_margins_plot(MATLAB_L, margins="not margins")
    assert isinstance(a, Axes)


SUBMODULES = ("loop", "nyquist", "sensitivity", "robustness", "time", "arm_range",
              "compare")


def test_public_api_and_doctests():
    assert set(plots.__all__) == {
        "bode_margins_plot", "nyquist_encirclements", "nyquist_plot", "nichols_plot",
        "sensitivity_plot", "disturbance_plot", "noise_plot", "robustness_map_plot",
        "time_history_plot", "arm_range_plot", "bode_overlay_plot", "nyquist_overlay_plot",
        "pole_map_plot", "realism_plot"}
    for name in plots.__all__:
        assert getattr(plots, name).__doc__
    from qarm_ctrl.plots import bode_margins_plot, nyquist_encirclements  # noqa: F401
    attempted = 0
    for sub in SUBMODULES:
        mod = importlib.import_module(f"qarm_ctrl.plots.{sub}")
        for name in mod.__all__:
            assert getattr(plots, name) is getattr(mod, name)
        result = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
        assert result.failed == 0, sub
        attempted += result.attempted
    assert attempted > 10


def test_response_objects_are_plain_data():
    """The data objects hold arrays and margins, nothing drawn (no matplotlib object)."""
    for r in (bode_response(MATLAB_L), nichols_response(MATLAB_L),
              nyquist_response(MATLAB_L)):
        assert isinstance(r, BodeResponse | NicholsResponse | NyquistResponse)
        for f in dataclasses.fields(r):
            v = getattr(r, f.name)
            assert not type(v).__module__.startswith("matplotlib"), f.name


def test_time_history_panels_do_not_magnify_round_off():
    """A signal within round-off of a constant (y error ~1e-22 m in a pitch-only
    scenario) is drawn flat on a span of at least 1 mm, not stretched to fill the axes;
    the saturation flag keeps its 0..1 axis."""
    from qarm_ctrl.simulation import simulate

    r = simulate("torque-step", controller="dob", duration=0.5)
    assert float(np.max(np.abs(r["y"]))) < 1e-12
    cp = plots.time_history_plot(r, ("y", "theta", "saturated"))
    lo, hi = cp.axes[0, 0].get_ylim()
    assert hi - lo >= 1e-3
    assert cp.axes[2, 0].get_ylim() == (-0.1, 1.1)
    assert cp.axes[1, 0].get_ylabel() == "θ [deg]"


def test_arm_range_plot_draws_the_margins_allmargin_gives_at_each_angle():
    """The arm-up weakness of the paper's baseline (PM 21.8 deg at tau_y, q1 = +90 deg)
    as the plot draws it equals allmargin of loop_transfer at that angle (computed
    here independently of the survey), and the heavy vehicle's unstable angles are
    shaded with no margins drawn there."""
    d = qc.Design.paper("hover").replace(controller="baseline")
    cp = plots.arm_range_plot(d.survey(points=["tau_y"], arm_angles_deg=[-90, 0, 90]))
    (pm_line,) = [ln for ln in cp.lines[0, 0] if ln.get_gid() == "tau_y:pm_deg"]
    q1, pm = pm_line.get_data()
    assert list(q1) == [-90, 0, 90]
    m = allmargin(d.loop("tau_y", q1=math.pi / 2))
    assert pm[2] == pytest.approx(m.binding_phase_margin, abs=1e-6)
    assert pm[2] == pytest.approx(21.8, abs=0.05)
    (req,) = [ln for ln in cp.axes[0, 0].lines if ln.get_gid() == "requirement"]
    assert req.get_ydata()[0] == d.requirements.phase_margin_deg
    (red,) = [ln for ln in cp.lines[2, 0] if ln.get_gid() == "tau_y:gm_reduction_db"]
    assert np.all(red.get_ydata()[np.isfinite(red.get_ydata())] > 0)

    heavy = d.replace(**{"params.m_2": 0.44})
    cp = plots.arm_range_plot(heavy.survey(points=["tau_y"], arm_angles_deg=[0, 90]))
    (pm_line,) = [ln for ln in cp.lines[0, 0] if ln.get_gid() == "tau_y:pm_deg"]
    assert math.isfinite(pm_line.get_ydata()[0]) and math.isnan(pm_line.get_ydata()[1])
    assert any(p.get_gid() == "unstable" for p in cp.axes[0, 0].patches)
