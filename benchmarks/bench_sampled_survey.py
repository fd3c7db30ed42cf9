"""Speed of a sampled design's margin survey against the continuous one (issue 12).

``Design.survey()`` of the paper's hover design over ``--angles`` arm angles (24 by
default, every point): continuous (the baseline), single-rate 500 Hz, and multi-rate
500/125 Hz (on fewer angles, ``--multirate-angles``, since each loop needs the periodic
loop's gain scan and whole-tick delay search).  Runs interleaved round by round, so the
machine's load (printed at the start and the end with ``os.getloadavg()``) weighs on all
alike; medians of ``--repeats`` rounds, and each sampled survey's ratio to the
continuous one in the same round, per arm angle.

    python benchmarks/bench_sampled_survey.py [--repeats N] [--angles N]
        [--multirate-angles N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import warnings

import numpy as np

from qarm_ctrl import Design


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--angles", type=int, default=24)
    ap.add_argument("--multirate-angles", type=int, default=4)
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    angles = list(np.linspace(-180.0, 180.0, args.angles, endpoint=False))
    few = angles[:: max(1, args.angles // args.multirate_angles)][: args.multirate_angles]
    hover = Design.paper("hover")
    cases = {
        "continuous": (hover, angles),
        "500 Hz": (hover.replace("digital.attitude_rate", 500.0), angles),
        "500/125 Hz": (hover.replace("digital.attitude_rate", 500.0,
                                     "digital.position_rate", 125.0), few),
    }
    print(f"load average at start: {os.getloadavg()}")
    for d, a in cases.values():                      # warm up (imports, numba caches)
        d.survey(arm_angles_deg=a[:1])
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.repeats):
        for name, (d, a) in cases.items():
            t0 = time.perf_counter()
            s = d.survey(arm_angles_deg=a)
            times[name].append((time.perf_counter() - t0) / len(a))
            assert len(s) == 7 * len(a)
    base = times["continuous"]
    for name, ts in times.items():
        ratios = [t / b for t, b in zip(ts, base, strict=True)]
        n = len(cases[name][1])
        print(f"{name:<12} {n:>3} angles: median {statistics.median(ts) * 1e3:8.1f} ms per "
              f"angle ({statistics.median(ts) * n:6.2f} s per survey); ratio to "
              f"continuous (same round, per angle) {statistics.median(ratios):.2f}")
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
