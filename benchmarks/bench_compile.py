"""Cold compile of the fast engine (numba): what the first run on a fresh install pays.

Each round runs a child process with a fresh, empty ``NUMBA_CACHE_DIR`` (so every
compiled kernel of the package compiles, as on a fresh clone or in CI) that times, in
turn: ``import qarm_ctrl.simulation.engine``; the first ``simulate`` of the paper's
scenario (torque-step, 0.05 s: compiles ``_integrate`` and what it calls); the first run
with estimators (realistic-hover's design, 0.05 s: anything the sensing stage still
needs); and then a second child on the now-warm cache (loading, not compiling).  It
prints wall and CPU seconds of each, and numba's own compile events
(``numba.core.event``, "numba:compile") per function: how many times it compiled (numba
compiles a callee once per *literal* argument value it is called with), inclusive
seconds (a function's compile includes those of the functions it calls that were
compiled for it) and exclusive seconds, the largest first, with the load average before and after
(``os.getloadavg()``; the machine is shared: read the wall times with it, the CPU
times are steadier).

    python benchmarks/bench_compile.py [--rounds N] [--top K] [--cache DIR]

With ``--baseline OLD --baseline-cache OLD_CACHE --cache CACHE --runs N`` it compares
instead the warm run times of this tree with those of an older checkout OLD (both
caches compiled first by a ``--cache`` run): realistic-hover and the paper's hover-arm,
200 s each, medians, minima and the ratio, child processes alternating; each run timed
both by the wall clock (``time.perf_counter``, what a user waits, and what the other
jobs on a shared machine stretch) and by the process's CPU time (``time.process_time``,
steadier under load: it does not count the time the process waits for a core).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child() -> None:
    """One cold (or warm) start, printed as one JSON line."""
    from numba.core import event

    out: dict = {"phases": {}, "events": []}
    with event.install_recorder("numba:compile") as rec:
        t0, c0 = time.perf_counter(), time.process_time()
        from qarm_ctrl.simulation.engine import simulate
        t1, c1 = time.perf_counter(), time.process_time()
        out["phases"]["import"] = (t1 - t0, c1 - c0)
        simulate("torque-step", duration=0.05)
        t2, c2 = time.perf_counter(), time.process_time()
        out["phases"]["first run"] = (t2 - t1, c2 - c1)
        from qarm_ctrl.design import Design

        design = Design.from_toml(ROOT / "designs" / "realistic-hover.toml")
        design.simulate("realistic-hover", duration=0.05)
        t3, c3 = time.perf_counter(), time.process_time()
        out["phases"]["first run with estimators"] = (t3 - t2, c3 - c2)
    # pair START/END events (nested compiles are properly bracketed)
    stack: list = []
    for ts, ev in rec.buffer:
        name = ev.data["dispatcher"].py_func.__module__.rsplit(".", 1)[-1] + "." + \
            ev.data["dispatcher"].py_func.__name__
        if ev.is_start:
            lits = [str(a) for a in ev.data["args"] if "Literal" in str(a)]
            stack.append([name, ts, 0.0, ",".join(lits)])
        else:
            nm, start, inner, lits = stack.pop()
            dur = ts - start
            out["events"].append((nm, dur, dur - inner, lits))
            if stack:
                stack[-1][2] += dur
    print(json.dumps(out))


def child_runs(rounds: int) -> None:
    """Warm run times (the cache already holds the code): realistic-hover (200 s, its
    design: rotor lag, sensors, estimators, 500/100 Hz) and the paper's hover-arm (200 s,
    DOB, continuous), one warm-up each, then ``rounds`` alternating timed runs."""
    from qarm_ctrl.design import Design
    from qarm_ctrl.simulation.engine import simulate

    design = Design.from_toml(ROOT / "designs" / "realistic-hover.toml")
    cases = {"realistic-hover 200 s": lambda: design.simulate("realistic-hover"),
             "hover-arm 200 s (paper, dob)": lambda: simulate("hover-arm", controller="dob")}
    out: dict[str, dict[str, list[float]]] = {k: {"wall": [], "cpu": []} for k in cases}
    for run in cases.values():
        run()
    for _ in range(rounds):
        for name, run in cases.items():
            t0, c0 = time.perf_counter(), time.process_time()
            run()
            out[name]["cpu"].append(time.process_time() - c0)
            out[name]["wall"].append(time.perf_counter() - t0)
    print(json.dumps(out))


def run_child(cache: str, root: Path = ROOT, runs: int = 0) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    env["PYTHONPATH"] = str(root) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, __file__, "--child"] + (["--runs", str(runs)] if runs else [])
    if root != ROOT:
        cmd += ["--root", str(root)]
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def compare_runs(baseline: Path, base_cache: str, cache: str, rounds: int) -> None:
    """Warm run medians of this tree and of ``baseline`` (a checkout of the code before),
    alternating child processes so that both see the same load."""
    times: dict[str, dict[str, dict[str, list[float]]]] = {"before": {}, "after": {}}
    for _ in range(2):
        for label, root, c in (("before", baseline, base_cache), ("after", ROOT, cache)):
            for name, ts in run_child(c, root, rounds).items():
                per = times[label].setdefault(name, {"wall": [], "cpu": []})
                for clock in per:
                    per[clock].extend(ts[clock])
    print(f"warm runs, {2 * rounds} per case and tree (two alternating child processes "
          "each); wall = time.perf_counter, cpu = time.process_time:")
    for name in times["after"]:
        for clock in ("wall", "cpu"):
            bt, at = times["before"][name][clock], times["after"][name][clock]
            b, a = statistics.median(bt), statistics.median(at)
            print(f"  {name:30s} {clock:4s} before median {b:.3f} s (min {min(bt):.3f})  "
                  f"after median {a:.3f} s (min {min(at):.3f})  after/before {a / b:.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=1, help="cold starts (each minutes)")
    ap.add_argument("--top", type=int, default=12, help="functions listed")
    ap.add_argument("--cache", help="an empty directory to compile into and keep (one "
                    "round; then NUMBA_CACHE_DIR=it runs warm), instead of a temporary one")
    ap.add_argument("--baseline", help="a checkout of the code before (e.g. git archive "
                    "of an older commit) to compare warm run times with")
    ap.add_argument("--baseline-cache", help="its warm NUMBA_CACHE_DIR (compiled by "
                    "running this script there with --cache)")
    ap.add_argument("--runs", type=int, default=0, help="with --baseline (and --cache, "
                    "this tree's warm cache): timed warm runs per case and child")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--root", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        if args.root:
            global ROOT
            ROOT = Path(args.root)
        child_runs(args.runs) if args.runs else child()
        return
    if args.baseline:
        load0 = os.getloadavg()
        print(f"load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
        compare_runs(Path(args.baseline), args.baseline_cache, args.cache, args.runs or 3)
        load1 = os.getloadavg()
        print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
        return
    load0 = os.getloadavg()
    print(f"load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    colds, warms = [], []
    if args.cache:
        Path(args.cache).mkdir(parents=True, exist_ok=True)
        if any(Path(args.cache).iterdir()):
            raise SystemExit(f"--cache {args.cache}: not empty (a cold start needs it empty)")
        colds.append(run_child(args.cache))
        warms.append(run_child(args.cache))
    for _ in range(0 if args.cache else args.rounds):
        with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
            colds.append(run_child(cache))
            warms.append(run_child(cache))
    for label, runs in (("cold", colds), ("warm", warms)):
        for phase in runs[0]["phases"]:
            wall = [r["phases"][phase][0] for r in runs]
            cpu = [r["phases"][phase][1] for r in runs]
            print(f"{label:4s} {phase:28s} wall median {statistics.median(wall):7.1f} s "
                  f"(min {min(wall):.1f})  cpu median {statistics.median(cpu):7.1f} s")
        total = [sum(v[1] for v in r["phases"].values()) for r in runs]
        print(f"{label:4s} {'total cpu':28s} median {statistics.median(total):.1f} s over "
              f"{len(runs)} start(s)")
    agg: dict[str, list] = {}
    for nm, inc, exc, lits in colds[0]["events"]:
        a = agg.setdefault(nm, [0.0, 0.0, 0, set()])
        a[0] += inc
        a[1] += exc
        a[2] += 1
        if lits:
            a[3].add(lits)
    print(f"numba compile events of the first cold start ({len(colds[0]['events'])} "
          "compilations), by exclusive time:")
    print(f"  {'function':44s} {'n':>3s} {'inclusive':>10s} {'exclusive':>10s}  "
          "literal arguments (one compilation per value)")
    for nm, (inc, exc, n, lits) in sorted(agg.items(), key=lambda kv: -kv[1][1])[:args.top]:
        print(f"  {nm:44s} {n:3d} {inc:9.1f}s {exc:9.1f}s  {'; '.join(sorted(lits))[:60]}")
    load1 = os.getloadavg()
    print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")


if __name__ == "__main__":
    main()
