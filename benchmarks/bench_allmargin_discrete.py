"""allmargin of a sampled loop: the factored form against the state-space path (issue 12).

The paper's hover design at 500 Hz with a one-tick computation delay, loop ``tau_x``
(seven poles at z = 1, two at z = 0; ``--point`` for another).  ``allmargin`` as it runs
now (the factored form: z-plane poles and zeros, the integrators exactly at z = 1,
docs/analysis.md §13.2) against the state-space path every discrete loop took before
(the same code with the factored form refused, ``_FACTOR_MATCH = -1``), in the same
process, interleaved round by round; medians of ``--repeats`` rounds (the slow path at
most ``--slow-repeats`` times, it takes tens of seconds), their ratio, the phase-crossover
count of each, and the load average (``os.getloadavg()``) at the start and the end.

    python benchmarks/bench_allmargin_discrete.py [--repeats N] [--slow-repeats N]
        [--point P]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import warnings

import numpy as np

import qarm_ctrl.analysis.margins as margins
from qarm_ctrl import Design


def _timed(L, *, slow: bool):
    saved = margins._FACTOR_MATCH
    margins._FACTOR_MATCH = -1.0 if slow else saved
    try:
        t0 = time.perf_counter()
        with np.errstate(divide="ignore", invalid="ignore"):
            m = margins.allmargin(L)
        return time.perf_counter() - t0, m
    finally:
        margins._FACTOR_MATCH = saved


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--slow-repeats", type=int, default=3)
    ap.add_argument("--point", default="tau_x")
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    d = Design.paper("hover").replace("digital.attitude_rate", 500.0,
                                      "digital.computation_delay", True)
    L = d.loop(args.point)
    print(f"load average at start: {os.getloadavg()}")
    fast, slow, mf, ms = [], [], None, None
    for r in range(args.repeats):
        t, mf = _timed(L, slow=False)
        fast.append(t)
        if r < args.slow_repeats:
            t, ms = _timed(L, slow=True)
            slow.append(t)
    f, s = statistics.median(fast), statistics.median(slow)
    print(f"allmargin, 500 Hz + computation delay, {args.point} ({L.nstates} states)")
    print(f"  factored form ({mf.evaluation}): median {f * 1e3:.1f} ms over {len(fast)}; "
          f"{mf.gain_margin.size} phase crossovers")
    print(f"  state-space path ({ms.evaluation}): median {s:.2f} s over {len(slow)}; "
          f"{ms.gain_margin.size} phase crossovers")
    print(f"  ratio slow / fast: {s / f:.0f}")
    print(f"  binding GM {mf.binding_gain_margin_db:+.6f} / {ms.binding_gain_margin_db:+.6f} dB,"
          f" PM {mf.binding_phase_margin:.6f} / {ms.binding_phase_margin:.6f} deg, disk "
          f"{mf.disk_margin:.6f} / {ms.disk_margin:.6f}")
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
