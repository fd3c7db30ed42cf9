"""The numpy closed loop (controller/fast.py) against python-control's interconnection.

    python benchmarks/bench_fast.py [--repeat 15]

Prints medians of each step of one loop evaluation (controller blocks, plant
linearisation, wiring, python-control ``closed_loop``, the numpy assembly) and the
ratios, with the load average (the machine is shared: read the figures with it).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from qarm_ctrl.analysis.margins import allmargin
from qarm_ctrl.controller import fast
from qarm_ctrl.controller.loops import ANALYSIS_POINTS, closed_loop, loop_transfer
from qarm_ctrl.controller.wiring import closed_loop_wiring
from qarm_ctrl.design import Design
from qarm_ctrl.linear.linearize import linearize_hover


def median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    n = ap.parse_args().repeat
    d = Design.paper("hover")
    q1 = 0.3
    ctrl = d.controller_blocks()
    d.margins("tau_y", q1=q1)                      # warm: compiled kernels, imports
    family = fast.LoopFamily([q1])
    family.closed_loops(ctrl)
    loop = family.closed_loops(ctrl)[0]
    points = fast.point_loops(loop, ANALYSIS_POINTS)
    w = np.geomspace(1e-3, 1e3, 400)
    rows = [
        ("controller blocks (paper_controller)", lambda: d.controller_blocks()),
        ("plant linearisation (linearize_hover)",
         lambda: linearize_hover(d.params, q1=q1, joint="locked")),
        ("wiring (closed_loop_wiring)", lambda: closed_loop_wiring(ctrl, q1=q1)),
        ("python-control closed_loop(ctrl=...)", lambda: closed_loop(ctrl=ctrl, q1=q1)),
        ("python-control loop_transfer, 7 points",
         lambda: [loop_transfer(p, ctrl=ctrl, q1=q1) for p in ANALYSIS_POINTS]),
        ("allmargin of 7 loops (python-control loops)",
         lambda: [allmargin(loop_transfer(p, ctrl=ctrl, q1=q1)) for p in ANALYSIS_POINTS]),
        ("fast.closed_loop_matrices(ctrl, q1)", lambda: fast.closed_loop_matrices(ctrl, q1)),
        ("fast.loop_matrices, 7 points",
         lambda: [fast.loop_matrices(p, ctrl, q1) for p in ANALYSIS_POINTS]),
        ("LoopFamily.closed_loops (wiring cached)", lambda: family.closed_loops(ctrl)),
        ("7 point channels on 400 frequencies (modal)", lambda: points.response(w)),
        ("closed-loop poles (eigvals 24x24)", lambda: loop.poles()),
    ]
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    results = {}
    for label, fn in rows:
        results[label] = median_ms(fn, n)
        print(f"{label:48s} {results[label]:9.3f} ms")
    base = results["python-control closed_loop(ctrl=...)"]
    for label in ("fast.closed_loop_matrices(ctrl, q1)",
                  "LoopFamily.closed_loops (wiring cached)"):
        print(f"ratio closed_loop / {label}: {base / results[label]:.0f}")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
