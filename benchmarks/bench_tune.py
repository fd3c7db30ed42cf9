"""``tune`` of the paper's hover design against goals/hover.toml: wall time of the solve.

    python benchmarks/bench_tune.py [--max-iter 40] [--check]

The issue's target: <= 60 s on this 2-core machine for the hover design (21 free gains,
the binding arm angles as the active set, 4 vehicle samples, the reviewer's goals).
Prints the solve time, the evaluations, the time per evaluation, the cost of one
controller build and of one closed loop's goal evaluation in the same process as a
baseline, and the load average (the machine is shared: read the figures with it).
``--check`` adds the independent check (python-control, allmargin at every arm angle
and vehicle), reported separately.
"""

from __future__ import annotations

import argparse
import math
import os
import time

from bench_fast import median_ms  # benchmarks/ is on sys.path when run as a script

from qarm_ctrl.design import Design
from qarm_ctrl.tuning import DEFAULT_FREE, GoalEvaluator, load_goals, tune, vehicles_of


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-iter", type=int, default=40)
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    d = Design.paper("hover")
    goals = load_goals(os.path.join(os.path.dirname(__file__), "..", "goals", "hover.toml"))
    ctrl = d.controller_blocks()
    ev = GoalEvaluator(goals, vehicles_of(d, goals)[:1], [math.radians(30.0)])
    ev.values(ctrl)
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    build = median_ms(d.controller_blocks, 7)
    one = median_ms(lambda: ev.values(ctrl), 7)
    print(f"baseline: controller blocks {build:.1f} ms, goals of one closed loop {one:.1f} ms")
    t = time.perf_counter()
    # the bounds of the shipped run (docs/tuning.md §5)
    bounds = {"gains.g_1": (0.3, 300.0), "gains.g_2": (0.3, 300.0)}
    free = list(DEFAULT_FREE)
    res = tune(d, goals, free, bounds, max_iter=args.max_iter, check=args.check)
    wall = time.perf_counter() - t
    n = res.solver["evaluations"]
    print(f"tune: solve {res.elapsed['solve']:.1f} s (target <= 60 s), {n} evaluations, "
          f"{1e3 * res.elapsed['solve'] / n:.0f} ms each, active arm angles "
          f"{list(res.active_angles_deg)}")
    if args.check:
        print(f"independent check {res.elapsed['check']:.1f} s; total {wall:.1f} s")
    print(f"verdict: {res.verdict}")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
