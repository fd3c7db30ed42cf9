"""What the estimators do to the paper's *sampled* loops (docs/sensing.md, "The sampled
loop with the estimators"): the exact margins of the periodic loop at every analysis
point, the controller reading the true state and reading the estimators (the default
sensors at 1 kHz, the fix at 100 Hz with 10 ms latency, the heading at 50 Hz), at 500 Hz
and at 500/100 Hz.

    python examples/estimators_in_the_sampled_loop.py [--points tau_y,ay]
"""

import argparse
import os
import time

import numpy as np

from qarm_ctrl.controller.loops import ANALYSIS_POINTS, periodic_margins
from qarm_ctrl.design import Design


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", default=",".join(ANALYSIS_POINTS))
    args = ap.parse_args()
    points = args.points.split(",")
    t0 = time.perf_counter()
    paper = Design.paper("hover")
    cases = {}
    for rates in ((500.0, 0.0), (500.0, 100.0)):
        for est in ("true-state", "estimators"):
            cases[rates, est] = paper.replace("digital.attitude_rate", rates[0],
                                              "digital.position_rate", rates[1],
                                              "digital.estimation", est)
    print("each cell: gain increase / reduction margin [dB], fewest whole base ticks of "
          "delay that destabilise (base tick: 2 ms true state, 1 ms with estimators)")
    for (rates, est), d in cases.items():
        rho = np.abs(np.linalg.eigvals(d.closed_loop().A)).max()
        dt = d.closed_loop().dt
        print(f"\n{rates[0]:g}/{rates[1] or rates[0]:g} Hz, {est}: closed loop spectral "
              f"radius {rho:.6f} per {dt * 1e3:g} ms")
        for p in points:
            m = periodic_margins(p, d, max_delay_ticks=60)
            print(f"  {p:6s} {m.gain_margin_db:+7.2f} / {m.gain_reduction_margin_db:+7.2f} dB,"
                  f" {m.delay_ticks} ticks")
    print(f"\n{time.perf_counter() - t0:.1f} s, load average "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
