"""The DOB explorer: its numbers against independent computations, its page in Chromium."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from qarm_ctrl.analysis.margins import allmargin
from qarm_ctrl.design import Design
from qarm_ctrl.explore.compute import linear_views

ROOT = Path(__file__).resolve().parent.parent
#: The docs' screenshot; the browser test rewrites it only when this variable is "1"
#: (a deliberate act: ``QARM_CTRL_EXPLORER_SCREENSHOT=1 pytest tests/test_explore.py -m
#: browser``, docs/explore.md §6); otherwise it saves its screenshot under tmp_path.
DOCS_SCREENSHOT = ROOT / "docs" / "img" / "explorer.png"


@pytest.fixture(scope="module")
def hover():
    return Design.paper("hover")


# -- the numbers ------------------------------------------------------------------------------

@pytest.mark.parametrize("point, key, value", [("tau_y", "gains.g_2", 10.0),
                                               ("ax", "gains.g_2", 10.0),
                                               ("tau_y", "params.tau_m", 0.005)])
def test_loop_is_design_loop(hover, point, key, value):
    """The explorer's L (the wiring closed by controller/fast.py) has Design.loop's
    margins (python-control's interconnect, whose matrices come from a numerical
    linearisation) to 1e-7; with lagging rotors too (the loop is then opened at the
    rotors' wrench; there the gain margin at 5 rad/s differs by 6e-9 relative)."""
    d = hover.replace(key, value)
    m, v = allmargin(d.loop(point)), linear_views(d, point).margins
    for k in ("binding_gain_margin_db", "binding_phase_margin", "binding_delay_margin",
              "disk_margin"):
        assert getattr(v, k) == pytest.approx(getattr(m, k), rel=1e-7), k


def test_sampled_wiring_closes_as_python_control_does(hover):
    """The sampled wiring (every block ZOH) closed by controller/fast.py against
    python-control's interconnect of the same discrete blocks: to round-off."""
    import numpy as np

    from qarm_ctrl.controller.fast import assemble
    from qarm_ctrl.controller.wiring import closed_loop_wiring
    from qarm_ctrl.explore.compute import _sampled_wiring

    wiring = _sampled_wiring(closed_loop_wiring(hover.controller_blocks(), plant="linear",
                                                q1=-math.pi / 2, open_at="T"), 2e-3)
    outputs = [*wiring.block("plant").outputs, "T_cmd", "tau_x_cmd", "tau_y_cmd",
               "tau_z_cmd", "ax_d", "ay_d", "az_d", "phi_d", "theta_d"]
    slow = wiring.interconnect(outputs)
    fast = assemble(wiring).select(outputs, slow.input_labels)
    assert slow.dt == 2e-3
    for name in "ABCD":
        a, b = np.asarray(getattr(fast, name)), np.asarray(getattr(slow, name))
        assert np.allclose(a, b, rtol=0, atol=1e-12 * max(1.0, np.abs(b).max())), name


@pytest.mark.parametrize("point", ["tau_y", "ax"])
def test_peak_sensitivity_agrees_with_loop_sensitivities(hover, point):
    """Ms = 1/(disk margin of skew 1) from allmargin against the sup of |S| that
    loop_sensitivities finds on the closed loop (another realisation, another search)."""
    v = linear_views(hover, point)
    ms = hover.sensitivity(point).Ms
    assert v.max_sensitivity == pytest.approx(ms, rel=1e-6)


def test_continuous_loop_with_the_estimators_is_the_designs(hover):
    """A continuous design reading the estimators: the explorer's margins are
    Design.margins' (python-control's interconnect of the wiring with the estimators'
    blocks; here the wiring closed by controller/fast.py) and its Ms, 1/(disk margin of
    skew 1), Design.sensitivity's peak of |S| on its grid, both to 1e-9 (observed
    ~1e-13).  The loop without the estimators has Ms 1.052 at ay, against 1.037."""
    d = hover.replace("digital.estimation", "estimators")
    v, m = linear_views(d, "ay"), d.margins("ay")
    for k in ("binding_gain_margin_db", "binding_phase_margin", "binding_delay_margin",
              "disk_margin"):
        assert getattr(v.margins, k) == pytest.approx(getattr(m, k), rel=1e-9), k
    assert v.max_sensitivity == pytest.approx(d.sensitivity("ay").Ms, rel=1e-9)
    assert [(c.name, c.passed) for c in v.checks] == [
        (c.name, c.passed) for c in d.requirements.check(m, v.max_sensitivity)]
    assert abs(v.max_sensitivity - linear_views(hover, "ay").max_sensitivity) > 1e-3


@pytest.fixture(scope="module")
def realistic():
    """realistic-hover (500/100 Hz, estimators: a periodic loop) in the Explorer as a
    browser session builds it, with every Design.margins call it makes recorded: its
    exact margins at tau_y, the arm hanging, take about a minute, so they are computed
    once."""
    from qarm_ctrl.explore.app import Explorer
    from qarm_ctrl.explore.compute import _clear_margins

    design = Design.from_toml(ROOT / "designs" / "realistic-hover.toml")
    calls, real = [], Design.margins

    def recorded(self, point=None, q1=None):
        out = real(self, point, q1)
        calls.append((self, point, q1, out))
        return out

    _clear_margins()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Design, "margins", recorded)
        # defer: the page's path for a periodic loop (outside a server Panel runs the
        # onload callback and the worker's compute at once)
        explorer = Explorer(design, defer=True)
    return design, explorer, calls


def _table_values(text: str) -> dict[str, float]:
    return {k: float(v) for k, v in re.findall(r'data-key="(\w+)" data-value="([^"]+)"', text)}


@pytest.mark.slow
def test_periodic_loop_shows_design_margins(realistic):
    """A periodic loop: the table shows Design.margins' exact margins (the
    SampledLoopMargins of analysis/sampled.py) and its Ms, to 1e-9, the verdicts are the
    requirements' on them, and the explorer's z-plane poles (its own sampled_loop,
    lifted over 20 ms) have the margins' spectral radius."""
    import numpy as np

    from qarm_ctrl.analysis.sampled import SampledLoopMargins

    design, explorer, calls = realistic
    [(seen, point, q1, m)] = calls
    assert seen == design and point == "tau_y" and q1 == pytest.approx(-math.pi / 2)
    assert isinstance(m, SampledLoopMargins) and m.period == pytest.approx(0.02)
    v = explorer.views
    assert v.periodic and v.loop is None and v.bode is None
    shown = _table_values(explorer.table.object)
    want = {"gain_margin_db": m.binding_gain_margin_db,
            "phase_margin_deg": m.binding_phase_margin,
            "delay_margin_ms": 1e3 * m.binding_delay_margin, "disk_margin": m.disk_margin,
            "max_sensitivity": m.max_sensitivity}
    for k, value in want.items():
        assert shown[k] == pytest.approx(value, rel=1e-9), k
    assert v.checks == design.requirements.check(m, m.max_sensitivity)
    assert np.abs(v.poles).max() == pytest.approx(m.spectral_radius, rel=1e-9)
    assert "periodic sampled loop" in explorer.table.object


@pytest.mark.slow
def test_periodic_loop_views_have_the_note(realistic):
    """No frequency response for a periodic loop: the Bode, Nichols, Nyquist and
    sensitivity views are empty with the note, the time responses are drawn, there is
    no error message; a loop delay is refused with a message and the views stay."""
    from qarm_ctrl.explore.compute import PERIODIC_NOTE

    design, explorer, _ = realistic
    assert explorer.views.nyquist_note == PERIODIC_NOTE
    assert explorer.note.visible and PERIODIC_NOTE in explorer.note.object
    assert not explorer.message.visible
    r = explorer.responses
    assert r is not None and r.sensitivity is None and r.note == PERIODIC_NOTE
    assert r.sample_time == pytest.approx(0.02) and len(r.step) > 100
    assert len(explorer.src["bode_mag"].data["x"]) == 0
    assert len(explorer.src["sens_S"].data["x"]) == 0
    for f in (explorer.f_mag, explorer.f_nich, explorer.f_sens):
        assert "periodic loop: no frequency response" in f.title.text
    table = explorer.table.object
    explorer.delay.value = 2.0
    assert explorer.message.visible and "is periodic" in explorer.message.object
    assert explorer.table.object == table
    explorer.delay.value = 0.0


def test_sampled_loop_tends_to_the_continuous_one(hover):
    """Every block of the wiring sampled (ZOH) at 10 us: the margins of the continuous
    loop to 0.2 % (the ZOH costs about half a sample, 5 us against a 5.9 ms margin)."""
    c = linear_views(hover, "tau_y").margins
    d = linear_views(hover, "tau_y", sample_time=1e-5).margins
    assert d.dt == 1e-5 and d.stable
    assert d.binding_delay_margin == pytest.approx(c.binding_delay_margin, rel=2e-3)
    assert d.binding_pm_frequency == pytest.approx(c.binding_pm_frequency, rel=2e-3)
    assert d.binding_phase_margin == pytest.approx(c.binding_phase_margin, abs=0.2)


def test_sampled_loop_delay_is_whole_samples(hover):
    """z^-n leaves |L| alone: the crossover stays, the delay margin drops by n Ts exactly
    and the phase margin by omega_c n Ts."""
    ts = 1e-3
    a = linear_views(hover, "tau_y", sample_time=ts).margins
    b = linear_views(hover, "tau_y", sample_time=ts, delay=2 * ts).margins
    assert b.binding_pm_frequency == pytest.approx(a.binding_pm_frequency, rel=1e-9)
    assert b.binding_delay_margin == pytest.approx(a.binding_delay_margin - 2 * ts, rel=1e-9)
    assert b.binding_phase_margin == pytest.approx(
        a.binding_phase_margin - math.degrees(a.binding_pm_frequency * 2 * ts), abs=1e-6)
    with pytest.raises(ValueError, match="whole number of samples"):
        linear_views(hover, "tau_y", sample_time=ts, delay=1.5 * ts)


def test_continuous_delay_costs_exactly_the_delay(hover):
    """An exact delay tau: the same gain crossover, the delay margin less tau."""
    a = linear_views(hover, "tau_y").margins
    b = linear_views(hover, "tau_y", delay=2e-3).margins
    assert b.binding_pm_frequency == pytest.approx(a.binding_pm_frequency, rel=1e-9)
    assert b.binding_delay_margin == pytest.approx(a.binding_delay_margin - 2e-3, rel=1e-7)


@pytest.mark.parametrize("bad, match", [({"delay": -1.0}, "delay"),
                                        ({"sample_time": -1e-3}, "sample time"),
                                        ({"point": "tau_q"}, "analysis point")])
def test_bad_view_arguments(hover, bad, match):
    kw = {"point": "tau_y"} | bad
    with pytest.raises(ValueError, match=match):
        linear_views(hover, **kw)


def test_nominal_inertia_scale_changes_the_observer(hover):
    from qarm_ctrl.explore.compute import nominal_inertia_scale

    d = nominal_inertia_scale(hover, 1.5)
    p = hover.params
    assert d.config.nominal_inertia == pytest.approx((1.5 * p.I_x, 1.5 * p.I_y, 1.5 * p.I_z))
    assert nominal_inertia_scale(hover, 1.0) is hover
    with pytest.raises(ValueError, match="must be > 0"):
        nominal_inertia_scale(hover, 0.0)


# -- the explorer object (no browser) --------------------------------------------------------

@pytest.fixture(scope="module")
def explorer(hover):
    from qarm_ctrl.explore.app import Explorer

    return Explorer(hover)


def test_invalid_entry_keeps_the_last_valid_state(explorer):
    explorer.keys["gains.g_2"].value = 10.0
    assert explorer.design.gains.g_2 == 10.0
    table = explorer.table.object
    explorer.keys["gains.g_2"].value = -1.0
    assert explorer.message.visible and "gains.g_2 = -1.0: must be > 0" in explorer.message.object
    assert explorer.design.gains.g_2 == 10.0 and explorer.table.object == table
    explorer.delay.value = None  # an emptied field
    assert "loop delay [ms]: enter a number" in explorer.message.object
    explorer.delay.value = 0.0
    explorer.keys["gains.g_2"].value = 3.0
    assert not explorer.message.visible and explorer.design.gains.g_2 == 3.0


def test_every_gain_and_the_observer_structure_reach_the_design(explorer, hover):
    from qarm_ctrl.explore.app import GAIN_KEYS, OBSERVER_KEYS

    assert len(OBSERVER_KEYS + GAIN_KEYS) == len(hover.gains.to_dict())
    explorer.keys["gains.kd_theta"].value = 6.0
    explorer.keys["config.q_order"].value = 2
    assert explorer.design.gains.kd_theta == 6.0
    assert explorer.design.config.q_order == 2 and explorer.design.config.q_relative_degree is None
    assert explorer.views.loop.nstates == linear_views(hover, "tau_y").loop.nstates + 3
    explorer.keys["config.q_order"].value = 1
    explorer.keys["gains.kd_theta"].value = 8.0
    assert explorer.design == hover


def test_changes_are_the_keys_that_differ_and_nichols_is_bode_data(explorer, hover):
    """The explorer passes Design.replace only the keys that differ from its starting
    design, and the design is the one every key would give; its Nichols data is
    nichols_response's (the same grid and phase as bode_response), exactly."""
    import numpy as np

    from qarm_ctrl.analysis.responses import nichols_response
    from qarm_ctrl.explore.compute import apply_changes

    explorer.keys["gains.g_2"].value = 10.0
    explorer.keys["gains.kd_theta"].value = 6.0
    assert explorer.changes() == {"gains.g_2": 10.0, "gains.kd_theta": 6.0}
    assert explorer.design == apply_changes(hover, explorer._widget_values())
    v = explorer.views
    ref = nichols_response(v.loop, margins=v.margins)
    for name in ("omega", "response", "magnitude_db", "phase_deg", "gc_index", "pc_index"):
        assert np.array_equal(getattr(v.nichols, name), getattr(ref, name)), name
    assert explorer.timings["linear_cpu"] > 0
    explorer.keys["gains.kd_theta"].value = 8.0
    explorer.keys["gains.g_2"].value = 3.0
    assert explorer.changes() == {} and explorer.design == hover


def test_margins_html_escapes_the_design_name(hover):
    from qarm_ctrl.explore.app import margins_html

    text = margins_html(linear_views(hover.replace(name="<b>x</b>"), "tau_y"))
    assert "<b>x</b>" not in text and "&lt;b&gt;x&lt;/b&gt;" in text


def test_save_design_round_trips(explorer, tmp_path):
    explorer.keys["gains.g_1"].value = 5.0
    path = tmp_path / "d.toml"
    explorer.save_path.value = str(path)
    assert explorer.save() == path
    assert Design.from_toml(path) == explorer.design
    explorer.keys["gains.g_1"].value = 4.0
    assert explorer.save() is None and "exists" in explorer.message.object
    assert Design.from_toml(path).gains.g_1 == 5.0
    explorer.overwrite.value = True
    assert explorer.save() == path and Design.from_toml(path).gains.g_1 == 4.0
    explorer.keys["gains.g_1"].value = 3.0


def test_report_renders_the_last_valid_design(explorer, monkeypatch, tmp_path):
    seen = {}

    def fake_report(self, out=None, **options):
        seen["design"], seen["out"] = self, Path(out)
        raise OSError("disk full")

    monkeypatch.setattr(Design, "report", fake_report)
    explorer.report_dir.value = str(tmp_path)
    explorer.keys["gains.g_3"].value = 0.5
    explorer.keys["gains.g_3"].value = -0.5  # invalid: the report is of g_3 = 0.5
    explorer.report(wait=True)
    assert seen["design"].gains.g_3 == 0.5 and seen["out"] == tmp_path
    assert "report: disk full" in explorer.message.object
    explorer.keys["gains.g_3"].value = 0.1


@pytest.mark.slow
def test_simulate_plots_the_nonlinear_run(explorer):
    explorer.duration.value = 1.0
    r = explorer.simulate()
    assert r is not None and r.message == "completed"
    data = explorer.src["sim"].data
    assert data["label"][0].startswith("pitch") and len(data["xs"][0]) == r.t.size


# -- the command line ---------------------------------------------------------------------------

def _stop(server):
    """Ctrl-C to the explorer's server (kill it if it does not stop in 30 s): its output."""
    if server.poll() is None:
        server.send_signal(signal.SIGINT)
    try:
        return server.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        server.kill()
        return server.communicate()


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def test_help_lists_explore_without_importing_panel():
    code = ("import sys; from qarm_ctrl.cli import _parser; h = _parser().format_help(); "
            "print('explore' in h, 'panel' in sys.modules, 'bokeh' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=_env(), timeout=120, check=True)
    assert out.stdout.split() == ["True", "False", "False"]


@pytest.mark.parametrize("argv, match", [
    (["explore", "no-such-design.toml"], "no-such-design.toml"),
    (["explore", "--set", "gains.g_2=-1"], "gains.g_2"),
    (["explore", "--port", "70000", "--no-browser"], "--port 70000"),
])
def test_cli_mistakes_are_one_line(argv, match):
    out = subprocess.run([sys.executable, "-m", "qarm_ctrl", *argv], capture_output=True,
                         text=True, env=_env(), timeout=300)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0] and "Traceback" not in out.stderr


# -- in the browser ------------------------------------------------------------------------

_FIND = """
function all(root, sel, out) {
  root.querySelectorAll(sel).forEach(e => out.push(e));
  root.querySelectorAll('*').forEach(e => { if (e.shadowRoot) all(e.shadowRoot, sel, out); });
  return out;
}
"""
_CELLS = _FIND + """return all(document, 'td[data-key]', []).map(
  e => [e.getAttribute('data-key'), e.getAttribute('data-value'), e.textContent]);"""
_INPUT = _FIND + """
const host = all(document, '.' + arguments[0], [])[0];
return host ? all(host.shadowRoot || host, 'input', [])[0] : null;"""
_MESSAGE = _FIND + """
const m = all(document, '.qx-message', [])[0];
if (!m) return null;
const s = getComputedStyle(m);
return s.display === 'none' || s.visibility === 'hidden' ? '' :
  (m.shadowRoot || m).textContent;"""


def _browser(profile: Path):
    chromium = shutil.which("chromium")
    driver = shutil.which("chromedriver")
    if not (chromium and driver):
        pytest.skip("needs Debian's chromium and chromium-driver (.ci/run installs them)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for a in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
              "--disable-component-update", "--disable-sync", "--no-first-run",
              "--window-size=1500,1150"):
        opts.add_argument(a)
    opts.add_argument(f"--user-data-dir={profile}")  # a fresh profile
    opts.binary_location = chromium
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver), options=opts)


def _wait(fn, timeout=60.0, what="condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = fn()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


def _table(driver) -> dict[str, tuple[float, str]]:
    return {k: (float(v), t) for k, v, t in driver.execute_script(_CELLS)
            if k in ("gain_margin_db", "phase_margin_deg", "delay_margin_ms", "disk_margin")}


def _expected(design: Design, point: str = "tau_y") -> dict[str, float]:
    m = allmargin(design.loop(point))
    return {"gain_margin_db": m.binding_gain_margin_db, "phase_margin_deg": m.binding_phase_margin,
            "delay_margin_ms": 1e3 * m.binding_delay_margin, "disk_margin": m.disk_margin}


def _enter(driver, css: str, text: str) -> None:
    from selenium.webdriver.common.keys import Keys

    box = _wait(lambda: driver.execute_script(_INPUT, css), what=f"the {css} input")
    box.send_keys(Keys.END, Keys.BACKSPACE * len(box.get_attribute("value") or ""), text,
                  Keys.ENTER)
    assert box.get_attribute("value") == text


@pytest.mark.browser
@pytest.mark.slow
def test_explorer_in_chromium(hover, tmp_path):
    """The page from `qarm-ctrl explore`: local resources only, the margins table follows
    the observer bandwidth as allmargin computes it, a negative bandwidth is refused with
    a message, no console error; the server stops on Ctrl-C."""
    (tmp_path / "cwd").mkdir()
    driver = _browser(tmp_path / "chromium-profile")
    server = subprocess.Popen([sys.executable, "-m", "qarm_ctrl", "explore", "--no-browser"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=_env(), cwd=tmp_path / "cwd")
    try:
        url = None
        end = time.monotonic() + 300
        while url is None and time.monotonic() < end:
            line = server.stdout.readline()
            assert line or server.poll() is None, server.stderr.read()
            found = re.search(r"at (http://127\.0\.0\.1:\d+/)", line)
            url = found.group(1) if found else None
        assert url, "the explorer printed no URL"
        driver.get(url)
        first = _wait(lambda: _table(driver), 120, "the margins table")
        for key, value in _expected(hover).items():
            assert first[key][0] == pytest.approx(value, rel=1e-9, abs=1e-12), key

        _enter(driver, "qx-g_2", "10")
        want = _expected(hover.replace("gains.g_2", 10.0))
        got = _wait(lambda: (t := _table(driver)) and t["phase_margin_deg"][0] != first[
            "phase_margin_deg"][0] and t, 60, "the table to follow g_2 = 10")
        for key, value in want.items():
            assert got[key][0] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        assert got["phase_margin_deg"][1].startswith(f"{want['phase_margin_deg']:.2f}°")
        assert got["delay_margin_ms"][1].startswith(f"{want['delay_margin_ms']:.3f} ms")

        _enter(driver, "qx-g_2", "-1")
        message = _wait(lambda: driver.execute_script(_MESSAGE), 30, "the error message")
        assert "gains.g_2 = -1.0: must be > 0" in message
        assert "last valid design" in message
        time.sleep(1.0)
        assert _table(driver) == got  # still the last valid design

        _enter(driver, "qx-g_2", "3")
        _wait(lambda: _table(driver) == first, 60, "the table back at g_2 = 3")
        assert not driver.execute_script(_MESSAGE)

        _enter(driver, "qx-delay", "2")  # an exact loop delay of 2 ms
        delayed = allmargin(hover.loop("tau_y"), delay=2e-3)
        got = _wait(lambda: (t := _table(driver)) != first and t, 60, "the delayed loop")
        assert got["delay_margin_ms"][0] == pytest.approx(1e3 * delayed.binding_delay_margin,
                                                          rel=1e-9)
        _enter(driver, "qx-delay", "0")
        _wait(lambda: _table(driver) == first, 60, "the table back without the delay")
        time.sleep(3.0)  # let the response views arrive before the screenshot
        shot = tmp_path / "explorer.png"
        assert driver.save_screenshot(str(shot))
        assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        if os.environ.get("QARM_CTRL_EXPLORER_SCREENSHOT") == "1":
            DOCS_SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(shot, DOCS_SCREENSHOT)

        resources = driver.execute_script(
            "return performance.getEntriesByType('resource').map(e => e.name)")
        assert resources and all(r.startswith(url) for r in resources), \
            [r for r in resources if not r.startswith(url)]
        severe = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        assert not severe, json.dumps(severe, indent=1)
    finally:
        driver.quit()
        out, err = _stop(server)
    assert server.returncode == 0, err
    assert "stopped" in out


_NOTE = _FIND + """
const m = all(document, '.qx-note', [])[0];
return m ? (m.shadowRoot || m).textContent : null;"""


@pytest.mark.browser
@pytest.mark.slow
def test_periodic_design_in_chromium(hover, tmp_path):
    """A periodic design (the paper's at 1000/250 Hz: its exact margins take about a
    second) in the page: the table is Design.margins' (to 1e-9), the note replaces the
    frequency-response views, a loop delay is refused with a message, no console
    error."""
    design = hover.replace(**{"digital.attitude_rate": 1000.0, "digital.position_rate": 250.0})
    (tmp_path / "cwd").mkdir()
    driver = _browser(tmp_path / "chromium-profile")
    server = subprocess.Popen(
        [sys.executable, "-m", "qarm_ctrl", "explore", "--no-browser",
         "--set", "digital.attitude_rate=1000", "--set", "digital.position_rate=250"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
        cwd=tmp_path / "cwd")
    try:
        url = None
        end = time.monotonic() + 300
        while url is None and time.monotonic() < end:
            line = server.stdout.readline()
            assert line or server.poll() is None, server.stderr.read()
            found = re.search(r"at (http://127\.0\.0\.1:\d+/)", line)
            url = found.group(1) if found else None
        assert url, "the explorer printed no URL"
        driver.get(url)
        m = design.margins("tau_y")
        got = _wait(lambda: _table(driver), 180, "the periodic loop's margins table")
        want = {"gain_margin_db": m.binding_gain_margin_db,
                "phase_margin_deg": m.binding_phase_margin,
                "delay_margin_ms": 1e3 * m.binding_delay_margin, "disk_margin": m.disk_margin}
        for key, value in want.items():
            assert got[key][0] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        _wait(lambda: "periodic loop: no frequency response" in (
            driver.execute_script(_NOTE) or ""), 60, "the periodic loop's note")
        _enter(driver, "qx-delay", "2")
        message = _wait(lambda: driver.execute_script(_MESSAGE), 30, "the error message")
        assert "is periodic" in message and "last valid design" in message
        assert _table(driver) == got
        severe = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        assert not severe, json.dumps(severe, indent=1)
    finally:
        driver.quit()
        out, err = _stop(server)
    assert server.returncode == 0, err
    assert "Traceback" not in err, err
