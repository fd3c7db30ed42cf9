"""The fast engine's speed with the world models of issue 12 item 7 (turbulence, payload).

1. ``hover-arm``, 200 s, DOB, fast engine, default tolerances: the median of the whole
   ``simulate`` call and of its integration (``meta['wall_time_s']``) over the rounds,
   and the steps -- the figure to compare before and after a change to the engine or
   the signals (run it on each commit, same machine, and compare the medians).
2. If the scenarios exist: ``hover-turbulence`` and ``payload-pickup`` (their shipped
   durations), baseline and DOB, alternating with hover-arm in the same process, so
   each median comes with its ratio to hover-arm measured under the same load.

The machine is shared: the load average (``os.getloadavg()``) is printed before and
after; quote medians.

    python benchmarks/bench_world.py            # 7 rounds
    python benchmarks/bench_world.py --rounds 3
"""

import os
import statistics
import sys
import time

from qarm_ctrl.simulation import simulate
from qarm_ctrl.simulation.scenarios import SCENARIO_NAMES


def _load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def _run(scenario: str, controller: str):
    t0 = time.perf_counter()
    r = simulate(scenario, controller=controller)
    return time.perf_counter() - t0, r.meta["wall_time_s"], r


def main(rounds: int) -> None:
    cases = [("hover-arm", "dob")]
    for name in ("hover-turbulence", "payload-pickup"):
        if name in SCENARIO_NAMES:
            cases += [(name, "baseline"), (name, "dob")]
    for sc, c in cases:                       # compile / load the numba cache
        simulate(sc, controller=c, duration=0.5)
    print(f"start: {_load()}")
    total = {k: [] for k in cases}
    integ = {k: [] for k in cases}
    steps = {}
    for _ in range(rounds):
        for k in cases:
            a, b, r = _run(*k)
            total[k].append(a)
            integ[k].append(b)
            steps[k] = (r.meta["accepted_steps"], r.meta["rejected_steps"], r.message)
    base = statistics.median(total[cases[0]])
    print(f"\n{rounds} rounds, fast engine, rtol 1e-8, atol 1e-10, output_dt 0.02 s")
    print(f"{'case':32s} {'simulate [s]':>13s} {'integrate [s]':>14s} {'x hover-arm':>12s}"
          f" {'accepted':>9s} {'rejected':>9s}")
    for k in cases:
        med = statistics.median(total[k])
        print(f"{k[0] + ' / ' + k[1]:32s} {med:13.3f} {statistics.median(integ[k]):14.3f} "
              f"{med / base:12.2f} {steps[k][0]:9d} {steps[k][1]:9d}  {steps[k][2]}")
    print(f"\nend: {_load()}")


if __name__ == "__main__":
    n = 7
    if "--rounds" in sys.argv:
        n = int(sys.argv[sys.argv.index("--rounds") + 1])
    main(n)
