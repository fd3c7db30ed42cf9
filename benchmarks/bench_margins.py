"""Speed of ``allmargin``: median wall times, before and after, from one run.

"Before" is ``qarm_ctrl/analysis/margins.py`` as of commit ``BEFORE`` (read with
``git show``, loaded as a separate module); "after" is the installed package.  Both are
timed in this process, interleaved call by call, so that the machine's load (printed
at the start and the end with ``os.getloadavg()``) weighs on both alike.  Medians,
because the machines here are shared and noisy; "after" also as CPU (process) time,
which a load average above the number of CPUs inflates less than the wall time.

Cases:

* a joint-like servo of 10 states (a rigid inertia with two lightly damped flexible
  modes, an actuator lag and a sensor filter, under a filtered PID), as a
  ``StateSpace``, as a ``TransferFunction``, with a 20 ms loop delay (Nyquist
  stability) and with a skewed disk margin;
* two of the vehicle's loops from ``loop_transfer``: ``tau_x``, Table 3, baseline,
  derivative on the error, arm hanging (21 states); and ``tau_y``, Table 4, observer,
  derivative on the measurement, arm hanging: seven integrators in series, where the
  old evaluation returned noise below ~1e-3 rad/s (docs/analysis.md §10, §12);
* with ``--sweep``: every loop the margin survey meets (252: 7 points, Tables 3 and 4,
  baseline / dob / dob+feedforward, both derivative placements, q1 = -90, -45, 0 deg),
  "after" only (the old code needs 5-90 s on each of 24 of them); ``--sweep-before``
  times "before" on them too (tens of minutes).

    python benchmarks/bench_margins.py [--repeats N] [--sweep] [--sweep-before]
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import control
import numpy as np

from qarm_ctrl.analysis import allmargin

#: The last commit of margins.py before the factored evaluation (issue 10, item 7).
BEFORE = "b4d4536"
ROOT = Path(__file__).resolve().parents[1]


def ten_state_loop() -> control.StateSpace:
    J = 0.02  # inertia [kg m^2]
    rigid = control.tf(1, [J, 0, 0])
    modes = [(30.0, 0.02), (80.0, 0.01)]  # (natural frequency [rad/s], damping [-])
    flex = control.tf(1, 1)
    for wn, zeta in modes:
        flex = flex * control.tf([wn**2], [1, 2 * zeta * wn, wn**2])
    actuator = control.tf(1, [0.005, 1])
    sensor = control.tf(1, [0.002, 1])
    kp, ki, kd, tf_ = 0.05, 0.02, 0.02, 0.01  # crossover ~1.5 rad/s, below the modes
    pid = control.tf([kd + kp * tf_, kp + ki * tf_, ki], [tf_, 1, 0])
    plant = control.ss(rigid * flex * actuator * sensor)
    return control.series(control.ss(pid), plant)


def load_before():
    """margins.py at BEFORE as a module, or None (no git, or not this repository)."""
    try:
        src = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{BEFORE}:qarm_ctrl/analysis/margins.py"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = Path(tempfile.mkdtemp()) / "margins_before.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("margins_before", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["margins_before"] = module  # dataclasses resolve annotations through it
    spec.loader.exec_module(module)
    return module


def timed(fn) -> float:
    """Wall time [s] of one call."""
    return timed2(fn)[0]


def timed2(fn) -> tuple[float, float]:
    """(wall, CPU) time [s] of one call; CPU = this process's, all threads."""
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def interleaved(before, after, repeats: int, repeats_before: int):
    """Median wall times [s] of two callables, alternated (after first), and the median
    CPU time of ``after``; after a warm-up of ``after`` (``before`` was warmed up by
    the caller's probe)."""
    after()
    ta, ca, tb = [], [], []
    for i in range(repeats):
        w, c = timed2(after)
        ta.append(w)
        ca.append(c)
        if before is not None and i < repeats_before:
            tb.append(timed(before))
    t_before = statistics.median(tb) if tb else math.nan
    return statistics.median(ta), t_before, len(tb), statistics.median(ca)


def vehicle_loops():
    from qarm_ctrl import ControllerConfig, gains_preset, loop_transfer

    return {
        "tau_x, T3, baseline, error (21 states)": loop_transfer(
            "tau_x", gains=gains_preset("paper-hover"), controller="baseline"
        ),
        "tau_y, T4, dob, measurement (7 integrators)": loop_transfer(
            "tau_y",
            gains=gains_preset("paper-force"),
            controller="dob",
            config=ControllerConfig(derivative="measurement"),
        ),
    }


def survey_loops():
    from qarm_ctrl import ControllerConfig, gains_preset, loop_transfer, paper_controller

    out = {}
    for g in ("paper-hover", "paper-force"):
        for c in ("baseline", "dob", "dob+feedforward"):
            for d in ("error", "measurement"):
                ctrl = paper_controller(
                    None, gains_preset(g), variant=c, config=ControllerConfig(derivative=d)
                )
                for q1 in (-math.pi / 2, -math.pi / 4, 0.0):
                    for p in ("T", "tau_x", "tau_y", "tau_z", "ax", "ay", "az"):
                        out[(g, c, d, round(math.degrees(q1)), p)] = loop_transfer(
                            p, ctrl=ctrl, q1=q1
                        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--sweep", action="store_true", help="time every survey loop (after)")
    ap.add_argument("--sweep-before", action="store_true", help="... and before (slow)")
    args = ap.parse_args()
    load0 = os.getloadavg()
    old = load_before()
    print(
        f"allmargin: before = margins.py at {BEFORE}"
        + ("" if old else " (unavailable: git show failed; after only)")
        + f", after = {allmargin.__module__} (installed)"
    )
    print(
        f"numpy {np.__version__}, control {control.__version__}, "
        f"OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', 'unset')}, "
        f"{os.cpu_count()} CPUs; load average at start " + ", ".join(f"{x:.2f}" for x in load0)
    )
    L = ten_state_loop()
    L_tf = control.tf(L)
    assert L.nstates == 10
    cases = {
        "StateSpace, 10 states": (L, {}),
        "TransferFunction, order 10": (L_tf, {}),
        "StateSpace + 20 ms delay (Nyquist)": (L, {"delay": 0.02}),
        "StateSpace, skew 0.5": (L, {"skew": 0.5}),
    }
    cases.update({k: (v, {}) for k, v in vehicle_loops().items()})
    print(
        f"\nmedian wall time over {args.repeats} calls (before: fewer where it takes "
        f"seconds); ratio = before/after; CPU = median process time of after"
    )
    print(f"  {'case':<46} {'before':>11} {'after':>10} {'ratio':>8} {'CPU':>9}")
    for name, (sys_, kw) in cases.items():
        probe = timed(lambda s=sys_, k=kw: old.allmargin(s, **k)) if old else 0.0
        n_before = args.repeats if probe < 0.5 else 3
        before = (lambda s=sys_, k=kw: old.allmargin(s, **k)) if old else None
        t_after, t_before, nb, c_after = interleaved(
            before, lambda s=sys_, k=kw: allmargin(s, **k), args.repeats, n_before
        )
        ratio = t_before / t_after
        tb = f"{1e3 * t_before:9.2f}ms" if nb else f"{'-':>11}"
        print(
            f"  {name:<46} {tb:>11} {1e3 * t_after:8.2f}ms {ratio:7.1f}x "
            f"{1e3 * c_after:7.2f}ms"
            + (f"  (before: {nb} calls)" if nb and nb < args.repeats else "")
        )
    if args.sweep or args.sweep_before:
        loops = survey_loops()
        per_after, cpu_after, per_before = [], [], []
        for sys_ in loops.values():
            allmargin(sys_)
            runs = [timed2(lambda s=sys_: allmargin(s)) for _ in range(3)]
            per_after.append(statistics.median(r[0] for r in runs))
            cpu_after.append(statistics.median(r[1] for r in runs))
            if args.sweep_before and old:
                per_before.append(timed(lambda s=sys_: old.allmargin(s)))
        a, ac = np.array(per_after), np.array(cpu_after)
        print(f"\nsurvey sweep, {a.size} loops from loop_transfer (median of 3 calls each):")
        print(
            f"  after:  wall median {1e3 * np.median(a):.2f} ms, max {1e3 * a.max():.2f} ms, "
            f"{int(np.sum(a > 0.05))} above 50 ms; CPU median {1e3 * np.median(ac):.2f} ms, "
            f"max {1e3 * ac.max():.2f} ms, {int(np.sum(ac > 0.05))} above 50 ms"
        )
        if per_before:
            b = np.array(per_before)
            print(
                f"  before: median {1e3 * np.median(b):.2f} ms, max {1e3 * b.max():.2f} ms, "
                f"{int(np.sum(b > 0.05))} above 50 ms; total {b.sum():.1f} s vs "
                f"{a.sum():.2f} s (ratio {b.sum() / a.sum():.0f}x)"
            )
    print("\nload average at end " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))


if __name__ == "__main__":
    main()
