"""realistic-hover (issue 12): 200 s of scenario 1 on the realistic vehicle -- 25 ms rotor
lag, the default sensors, the complementary and Kalman filters, a 500 Hz attitude /
100 Hz position digital controller (designs/realistic-hover.toml) -- on the fast engine,
and the python-control engine on the same run.

Prints, for the fast engine, the median (and minimum) wall time of whole ``simulate()``
calls after one warm-up (compilation) run; for reference the same design reading the
true state (no sensing stage); the python-control engine on a shorter window of the same
run (it steps the loop at every 1 ms IMU tick in Python, about 5-10 ms a tick), scaled to
200 s, and the fast engine on that window, with the agreement of the two; and the load
average before and after (``os.getloadavg()``: the machine is shared, so read the
figures with it).  Targets (issue 12): <= 1 s per 200 s run on one core; >= 50x the
python-control engine.

    python benchmarks/bench_realistic.py [--rounds N] [--window S]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np

from qarm_ctrl.design import Design

DESIGN = Path(__file__).resolve().parents[1] / "designs" / "realistic-hover.toml"


def timed(design, **kw):
    t0 = time.perf_counter()
    r = design.simulate("realistic-hover", **kw)
    return time.perf_counter() - t0, r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5, help="timed fast-engine runs (>= 3)")
    ap.add_argument("--window", type=float, default=2.0,
                    help="seconds of the run on the python-control engine")
    args = ap.parse_args()
    load0 = os.getloadavg()
    design = Design.from_toml(DESIGN)
    print(f"design {design.name}: tau_m = {design.params.tau_m} s, digital "
          f"{design.digital.attitude_rate:g}/{design.digital.position_rate:g} Hz, "
          f"estimation = {design.digital.estimation}, IMU {design.sensors.gyro.rate:g} Hz")
    print(f"load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    w, r = timed(design)                       # warm-up (compiles on a fresh cache)
    print(f"warm-up: {w:.2f} s, {r.message}")
    times, steps = [], None
    for _ in range(max(3, args.rounds)):
        w, r = timed(design)
        times.append(w)
        steps = r.meta["accepted_steps"], r.meta["rejected_steps"]
    med = statistics.median(times)
    print(f"fast engine, 200 s: median {med:.3f} s, min {min(times):.3f} s over {len(times)} "
          f"runs ({'met' if med <= 1.0 else 'NOT met'}: target <= 1 s); {r.message}; "
          f"accepted/rejected steps {steps[0]}/{steps[1]}")
    m = r.metrics
    print(f"  metrics: rms x/y/z error {m['rms_x_error']:.4f}/{m['rms_y_error']:.4f}/"
          f"{m['rms_z_error']:.4f} m, max |y| {m['max_abs_y_error']:.3f} m, max roll/pitch "
          f"{m['max_abs_roll_deg']:.2f}/{m['max_abs_pitch_deg']:.2f} deg, saturation "
          f"{m['saturation_time']:.3f} s")
    truth = design.replace("digital.estimation", "true-state")
    timed(truth)
    tt = [timed(truth)[0] for _ in range(3)]
    print(f"same design on the true state (no sensing stage): median "
          f"{statistics.median(tt):.3f} s; sensing costs x{med / statistics.median(tt):.2f}")
    # the python-control engine on a window of the same run
    win = args.window
    fw = [timed(design, duration=win, output_dt=0.01)[0] for _ in range(3)]
    f_win, fr = timed(design, duration=win, output_dt=0.01)
    fw.append(f_win)
    t0 = time.perf_counter()
    pr = design.simulate("realistic-hover", duration=win, output_dt=0.01,
                         engine="python-control")
    p_win = time.perf_counter() - t0
    diff = max(float(np.max(np.abs(fr[s] - pr[s]))) for s in ("x", "y", "z"))
    dang = max(float(np.max(np.abs(fr[s] - pr[s]))) for s in ("phi", "theta", "psi"))
    p200 = p_win * 200.0 / win
    print(f"python-control engine, first {win:g} s: {p_win:.2f} s ({pr.meta['ticks']} ticks, "
          f"{1e3 * p_win / pr.meta['ticks']:.2f} ms a tick); scaled to 200 s: {p200:.0f} s "
          f"(estimated, not run)")
    print(f"  fast engine on the same {win:g} s: median {statistics.median(fw):.4f} s; "
          f"ratio on the window x{p_win / statistics.median(fw):.0f}")
    print(f"  ratio, 200 s fast median vs python-control scaled to 200 s: x{p200 / med:.0f} "
          f"(target >= 50x)")
    print(f"  agreement on the window: positions {diff:.2e} m, angles {dang:.2e} rad")
    load1 = os.getloadavg()
    print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")


if __name__ == "__main__":
    main()
