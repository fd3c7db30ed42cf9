"""``tune`` of the paper's hover design against goals/hover.toml: wall time of the solve.

    python benchmarks/bench_tune.py [--repeat 3] [--old] [--max-iter 40] [--check]

The issue's target: <= 60 s on this 2-core machine for the hover design (21 free gains,
the binding arm angles as the active set, 4 vehicle samples, the reviewer's goals) --
the documented run of docs/tuning.md §5 without its check.  Prints the median solve time
of ``--repeat`` runs (exact gradients, the default), the evaluations and the time per
evaluation, the cost of one controller build and of one closed loop's goal evaluation
(without and with the 21 tangents) in the same process as a baseline, and the load
average before and after (the machine is shared: read the figures with it).  ``--old``
adds one run of the path before exact gradients (``gradient="fd"``: forward differences
of the whole evaluation, 22 evaluations a gradient) in the same process and prints the
ratio.  ``--check`` adds the independent check (python-control, allmargin at every arm
angle and vehicle) of the last run, reported separately.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics

import numpy as np
from bench_fast import median_ms  # benchmarks/ is on sys.path when run as a script

from qarm_ctrl.design import Design
from qarm_ctrl.tuning import DEFAULT_FREE, GoalEvaluator, load_goals, tune, vehicles_of
from qarm_ctrl.tuning.tuner import _Problem, free_variables

# the bounds of the shipped run (docs/tuning.md §5)
BOUNDS = {"gains.g_1": (0.3, 300.0), "gains.g_2": (0.3, 300.0)}


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--old", action="store_true")
    ap.add_argument("--max-iter", type=int, default=40)
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    d = Design.paper("hover")
    goals = load_goals(os.path.join(os.path.dirname(__file__), "..", "goals", "hover.toml"))
    free = list(DEFAULT_FREE)
    ctrl = d.controller_blocks()
    ev = GoalEvaluator(goals, vehicles_of(d, goals)[:1], [math.radians(30.0)])
    prob = _Problem(d, goals, free_variables(d, free, BOUNDS), {}, ev)
    x = np.array([f.to_unit(float(d.get(f.key))) for f in prob.cont])
    prob.jacobians(x)
    print(f"load average before: {_load()}")
    build = median_ms(d.controller_blocks, 7)
    one = median_ms(lambda: ev.values(ctrl), 7)

    def with_tangents():
        prob._jac_cache.clear()
        prob.jacobians(x)
    grad = median_ms(with_tangents, 7)
    print(f"baseline: controller blocks {build:.1f} ms; one closed loop's goals {one:.1f} ms, "
          f"with the 21 tangents (12 block builds) {grad:.1f} ms")
    walls, res = [], None
    for i in range(args.repeat):
        res = tune(d, goals, free, BOUNDS, max_iter=args.max_iter, check=args.check
                   and i == args.repeat - 1)
        walls.append(res.elapsed["solve"])
        n = res.solver["evaluations"]
        print(f"  run {i + 1}: solve {walls[-1]:.1f} s, {n} evaluations "
              f"({1e3 * walls[-1] / n:.0f} ms each), active arm angles "
              f"{list(res.active_angles_deg)}, load {_load()}", flush=True)
    med = statistics.median(walls)
    print(f"tune (exact gradients): median solve {med:.1f} s of {len(walls)} "
          f"(target <= 60 s); min {min(walls):.1f}, max {max(walls):.1f}")
    if args.check:
        print(f"independent check {res.elapsed['check']:.1f} s")
    print(f"verdict: {res.verdict}")
    if args.old:
        old = tune(d, goals, free, BOUNDS, max_iter=args.max_iter, check=False, gradient="fd")
        t = old.elapsed["solve"]
        print(f"old path (gradient='fd'): solve {t:.1f} s, {old.solver['evaluations']} "
              f"evaluations; ratio old / exact median {t / med:.1f}")
    print(f"load average after: {_load()}")


if __name__ == "__main__":
    main()
