"""Speed and accuracy of the two simulation engines, from one process.

1. The fast engine at its default tolerance (rtol 1e-8, atol 1e-10: the setting
   of the report and the CLI) on the paper's two 200 s scenarios, nine rounds over
   the four cases: median and minimum of the integration time, median of the whole
   ``simulate`` call, steps, right-hand-side evaluations and the median time per
   evaluation.
2. Fast vs python-control engine at tight tolerance (rtol 1e-9, atol 1e-11):
   wall times, the ratio, and the largest position difference.
3. A batch of runs on one thread vs two (the compiled integrator releases the GIL).
4. Rotor lag: the ``realistic`` parameter set (tau_m = 25 ms, four more states) vs
   Table 2's instantaneous rotors on force-track (arm hanging, where the lagged loop
   is stable), alternating, same process: median integration times, their ratio,
   steps and the time per step.

The machine is shared: the load average is printed before and after, and the
medians are the figures to quote (the minimum shows what the code does when
nothing else runs).

    python benchmarks/bench_simulation.py            # full (python-control runs ~2-4 min each)
    python benchmarks/bench_simulation.py --quick    # 20 s scenarios
    python benchmarks/bench_simulation.py --fast-only   # parts 1 and 3 (no python-control)
"""

import os
import statistics
import sys
import time

import numpy as np

from qarm_ctrl.simulation import simulate
from qarm_ctrl.simulation.reproduce import simulate_batch

CASES = [("hover-arm", "baseline"), ("hover-arm", "dob"),
         ("force-track", "baseline"), ("force-track", "dob+feedforward")]


def _load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def _times(fn, repeats):
    """Wall times of the whole call and the integration (``meta['wall_time_s']``)."""
    total, integration = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        total.append(time.perf_counter() - t0)
        integration.append(out.meta["wall_time_s"])
    return total, integration, out


def main(quick: bool, reference: bool = True) -> None:
    duration = 20.0 if quick else None
    simulate("torque-step", duration=0.5)  # compile / load the numba cache
    print(f"start: {_load()}")

    print("\n1. Fast engine, default tolerance (rtol 1e-8, atol 1e-10), 9 rounds")
    # Round-robin over the cases, so that a slow spell of the shared machine falls on
    # all of them alike instead of on whichever case was running.
    runs = {case: ([], []) for case in CASES}
    last = {}
    for _ in range(9):
        for scenario, controller in CASES:
            t0 = time.perf_counter()
            r = simulate(scenario, controller=controller, duration=duration)
            runs[scenario, controller][0].append(time.perf_counter() - t0)
            runs[scenario, controller][1].append(r.meta["wall_time_s"])
            last[scenario, controller] = r
    print(f"{'scenario':<12} {'controller':<16} {'integrate med/min [s]':>22} "
          f"{'simulate() med [s]':>19} {'x real time':>11} {'steps':>7} {'rejected':>8} "
          f"{'RHS evals':>9} {'ns/eval':>8}")
    for (scenario, controller), (total, integ) in runs.items():
        r = last[scenario, controller]
        steps = r.meta["accepted_steps"] + r.meta["rejected_steps"]
        evals = 6 * steps + r.t.size  # six stages per step (FSAL) + one per output sample
        med = statistics.median(integ)
        print(f"{scenario:<12} {controller:<16} {med:12.3f} / {min(integ):.3f}  "
              f"{statistics.median(total):19.3f} {r.t[-1] / med:11.0f} "
              f"{r.meta['accepted_steps']:7d} {r.meta['rejected_steps']:8d} {evals:9d} "
              f"{med / evals * 1e9:8.0f}")

    if reference:
        _reference(duration)
    _batch(duration)
    _rotor_lag(duration)
    print(f"\nend: {_load()}")


def _reference(duration) -> None:
    print("\n2. Fast vs python-control at matched tolerance (rtol 1e-9, atol 1e-11)")
    print(f"{'scenario':<12} {'controller':<16} {'fast med [s]':>12} "
          f"{'python-control [s]':>18} {'ratio':>7} {'max |dpos| [m]':>15}")
    for scenario, controller in CASES:
        kw = dict(controller=controller, duration=duration, rtol=1e-9, atol=1e-11)
        total, _, fast = _times(lambda kw=kw, s=scenario: simulate(s, **kw), 5)
        t0 = time.perf_counter()
        ref = simulate(scenario, engine="python-control", **kw)
        t_ref = time.perf_counter() - t0
        n = min(fast.t.size, ref.t.size)
        dpos = max(np.max(np.abs(fast[k][:n] - ref[k][:n])) for k in ("x", "y", "z"))
        t_fast = statistics.median(total)
        print(f"{scenario:<12} {controller:<16} {t_fast:12.3f} {t_ref:18.2f} "
              f"{t_ref / t_fast:7.0f} {dpos:15.2e}")


def _batch(duration) -> None:
    jobs = [dict(scenario="hover-arm", controller=c, duration=duration)
            for c in ("baseline", "dob") * 4]

    def batch(workers):
        t0 = time.perf_counter()
        simulate_batch(jobs, workers=workers)
        return time.perf_counter() - t0

    t1 = statistics.median(batch(1) for _ in range(3))
    t2 = statistics.median(batch(2) for _ in range(3))
    print(f"\n3. Batch of {len(jobs)} runs: 1 thread {t1:.2f} s, 2 threads {t2:.2f} s "
          f"(speed-up {t1 / t2:.2f}x on this 2-core machine)")


def _rotor_lag(duration) -> None:
    from qarm_ctrl.params import QuadArmParams

    sets = {"Table 2 (tau_m = 0)": QuadArmParams(),
            "realistic (tau_m = 25 ms)": QuadArmParams.preset("realistic")}
    times = {k: [] for k in sets}
    last = {}
    for _ in range(5):
        for name, p in sets.items():
            r = simulate("force-track", controller="dob+feedforward", params=p,
                         duration=duration)
            times[name].append(r.meta["wall_time_s"])
            last[name] = r
    base = statistics.median(times["Table 2 (tau_m = 0)"])
    print("\n4. Rotor lag, force-track with observer and feed-forward, 5 rounds")
    for name, ts in times.items():
        r = last[name]
        steps = r.meta["accepted_steps"] + r.meta["rejected_steps"]
        print(f"{name:<28} integrate med {statistics.median(ts):.3f} s "
              f"(x{statistics.median(ts) / base:.2f}), steps {steps}, "
              f"{statistics.median(ts) / steps * 1e6:.2f} us/step, {r.message}, RMS y "
              f"{r.metrics['rms_y_error']:.4g} m, peak |tau| {r.metrics['peak_torque']:.3g} N m")


if __name__ == "__main__":
    main("--quick" in sys.argv, reference="--fast-only" not in sys.argv)
