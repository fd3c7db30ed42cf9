"""How fast the explorer's linear views follow a change of the observer bandwidth.

In-process: the same sequence of ``gains.g_2`` values is given (round-robin) to

* the baseline, ``Design.replace`` + ``Design.margins("tau_y")``: the library's own cost
  of the margins alone (loop transfer + ``allmargin``);
* the explorer's linear update (``Explorer.update`` up to the table, Bode, Nichols and
  poles updated; ``timings["linear_total"]``, wall-clock, and ``timings["linear_cpu"]``,
  the process's CPU time, which the load of the machine does not inflate), and its
  second phase (Nyquist, sensitivity, disturbance and time responses;
  ``timings["responses"]``).

With ``--browser`` (needs chromium and chromedriver) also end to end: a local server,
headless Chromium, the bandwidth typed into its input (a ``change`` event) and the time
until the margins table in the page changes, and until every linear view has (the table
and the data of the Bode magnitude, Bode phase and Nichols curves in the page's Bokeh
document), polled on every animation frame.

Prints medians, the ratio to the baseline and the load average::

    python benchmarks/bench_explore.py --repeat 5 --browser
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
VALUES = (2.0, 3.0, 5.0, 10.0, 20.0, 30.0, 1.0)

_LATENCY = """
function all(root, sel, out) {
  root.querySelectorAll(sel).forEach(e => out.push(e));
  root.querySelectorAll('*').forEach(e => { if (e.shadowRoot) all(e.shadowRoot, sel, out); });
  return out;
}
const done = arguments[arguments.length - 1];
const host = all(document, '.qx-g_2', [])[0];
const input = all(host.shadowRoot || host, 'input', [])[0];
const table = all(document, '.qx-margins', [])[0];
const before = table.outerHTML;
const names = ['qx-bode_mag', 'qx-bode_phase', 'qx-nich'];
const doc = Bokeh.documents[0];
const curves = () => names.map(n => doc.get_model_by_name(n).data.y);
const old = curves();
const t0 = performance.now();
let tTable = -1;
const poll = () => {
  const now = all(document, '.qx-margins', [])[0];
  const t = performance.now() - t0;
  if (tTable < 0 && now && now.outerHTML !== before) { tTable = t; }
  const moved = curves().every((y, k) => y !== old[k]);
  if (tTable >= 0 && moved) { done([tTable, t]); }
  else if (t > 30000) { done([-1, -1]); }
  else { requestAnimationFrame(poll); }
};
input.value = arguments[0];
input.dispatchEvent(new Event('change', {bubbles: true}));
requestAnimationFrame(poll);
"""


def _median_ms(values: list[float]) -> str:
    return f"{1e3 * statistics.median(values):8.1f} ms"


def in_process(repeat: int) -> None:
    from qarm_ctrl.design import Design
    from qarm_ctrl.explore.app import Explorer

    base = Design.paper("hover")
    explorer = Explorer(base)
    explorer.keys["gains.g_2"].value = 4.0  # warm every path once
    base.replace("gains.g_2", 4.0).margins("tau_y")
    times: dict[str, list[float]] = {"baseline": [], "linear": [], "linear_cpu": [],
                                     "responses": []}
    for _ in range(repeat):
        for g in VALUES:
            t0 = time.perf_counter()
            base.replace("gains.g_2", g).margins("tau_y")
            times["baseline"].append(time.perf_counter() - t0)
            explorer.keys["gains.g_2"].value = g
            times["linear"].append(explorer.timings["linear_total"])
            times["linear_cpu"].append(explorer.timings["linear_cpu"])
            times["responses"].append(explorer.timings["responses"])
    n = len(times["baseline"])
    base_med = statistics.median(times["baseline"])
    print(f"in process, {n} changes of gains.g_2 (tau_y, arm hanging):")
    print(f"  baseline Design.margins        {_median_ms(times['baseline'])}   1.00")
    for key, label in (("linear", "explorer linear views"),
                       ("linear_cpu", "  the same, CPU time"),
                       ("responses", "explorer phase 2")):
        med = statistics.median(times[key])
        print(f"  {label:<30} {_median_ms(times[key])}   {med / base_med:.2f}")


def in_browser(repeat: int, wait: float = 6.0) -> None:
    chromium, driver_path = shutil.which("chromium"), shutil.which("chromedriver")
    if not (chromium and driver_path):
        print("browser: skipped (needs chromium and chromedriver)")
        return
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    env = dict(os.environ, PYTHONPATH=str(HERE))
    server = subprocess.Popen([sys.executable, "-m", "qarm_ctrl", "explore", "--no-browser"],
                              stdout=subprocess.PIPE, text=True, env=env)
    opts = webdriver.ChromeOptions()
    for a in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
              "--disable-component-update", "--disable-sync", "--no-first-run"):
        opts.add_argument(a)
    profile = tempfile.TemporaryDirectory(prefix="qx-bench-")
    opts.add_argument(f"--user-data-dir={profile.name}")
    opts.binary_location = chromium
    driver = webdriver.Chrome(service=Service(driver_path), options=opts)
    try:
        url = None
        while url is None:
            line = server.stdout.readline()
            if not line:
                raise RuntimeError("the explorer exited before printing its URL")
            found = re.search(r"at (http://127\.0\.0\.1:\d+/)", line)
            url = found.group(1) if found else None
        driver.get(url)
        driver.set_script_timeout(60)
        ready = _LATENCY.split("const done")[0] + (
            "return all(document, '.qx-margins', []).length > 0 && "
            "all(document, '.qx-g_2', []).length > 0 && window.Bokeh !== undefined && "
            "Bokeh.documents.length > 0 && "
            "Bokeh.documents[0].get_model_by_name('qx-nich') !== null;")
        end = time.monotonic() + 120
        while not driver.execute_script(ready):
            if time.monotonic() > end:
                raise RuntimeError("the page did not load")
            time.sleep(0.5)
        time.sleep(5.0)  # the first session's response views
        driver.execute_async_script(_LATENCY, "4")
        time.sleep(wait)
        table, views = [], []
        for _ in range(repeat):
            for g in VALUES:
                t_table, t_all = driver.execute_async_script(_LATENCY, str(g))
                if t_all < 0:
                    raise RuntimeError(f"the linear views did not change for g_2 = {g}")
                table.append(t_table / 1e3)
                views.append(t_all / 1e3)
                time.sleep(wait)  # let the second phase finish, as a user would wait
        print(f"in the browser, {len(views)} changes typed into g_2 ({wait:g} s apart):")
        for label, xs in (("margins table changed", table),
                          ("every linear view changed", views)):
            print(f"  {label:<30} {_median_ms(xs)}   "
                  f"(min {1e3 * min(xs):.1f} ms, max {1e3 * max(xs):.1f} ms)")
    finally:
        driver.quit()
        server.send_signal(2)
        server.wait(timeout=30)
        profile.cleanup()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--browser", action="store_true", help="also time it end to end")
    ap.add_argument("--browser-only", action="store_true", help="skip the in-process timing")
    ap.add_argument("--wait", type=float, default=6.0,
                    help="seconds between changes in the browser (phase 2 finishes)")
    args = ap.parse_args()
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if not args.browser_only:
        in_process(args.repeat)
    if args.browser or args.browser_only:
        in_browser(args.repeat, args.wait)
    print(f"load average after:  {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
