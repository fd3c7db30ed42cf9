"""Campaign speed: per-sample costs and throughput on 1 and 2 workers and a LocalCluster.

    python benchmarks/bench_campaign.py            # N = 16 hover-arm samples (~2-4 min)
    python benchmarks/bench_campaign.py --n 64
    python benchmarks/bench_campaign.py --profile  # cProfile split of one sample
    python benchmarks/bench_campaign.py --full     # the issue's target: 1,000 samples of
                                                   # hover-arm (200 s), default executor

Prints medians, ratios and the load average (the machine is shared: read the figures
with it).  The issue's targets: linear prediction <= 20 ms per sample; 1,000 hover-arm
samples <= 90 s wall on 2 cores.  The baseline in the same process is the old path of
the controller's inner loop (python-control's interconnect, ``assembly="interconnect"``),
which every sample's linear prediction and simulation built before.
"""

from __future__ import annotations

import argparse
import cProfile
import math
import os
import pstats
import statistics
import sys
import tempfile
import time

from qarm_ctrl.campaign import evaluate_sample, load_campaign, run_campaign
from qarm_ctrl.campaign.linear import LinearLoops, MapVerdicts, linear_prediction
from qarm_ctrl.campaign.run import warm_worker
from qarm_ctrl.controller.blocks import inner_loop
from qarm_ctrl.design import Design

CAMPAIGN = """
name = "bench"
design = "paper-hover"
scenario = "hover-arm"
controllers = ["dob"]
samples = {n}
seed = 1
plan = "lhs"
[linear]
enabled = {linear}
[uncertain."params.m_2"]
distribution = "uniform"
low = 0.0
high = 0.3
relative = "offset"
[uncertain."params.I_y"]
distribution = "uniform"
low = 0.8
high = 1.2
relative = "factor"
"""


def median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def per_sample(repeat: int) -> dict[str, float]:
    d = Design.paper("hover")
    d.simulate("hover-arm", duration=0.1)  # compiled code loaded
    d.closed_loop().poles()
    q1 = -math.pi / 2
    out = {
        "Design.replace (2 keys)": median_time(
            lambda: d.replace("params.m_2", 0.3, "params.I_y", 0.08), repeat),
        "closed_loop(q1).poles() (linear stability, 1 angle)": median_time(
            lambda: d.closed_loop(q1).poles(), repeat),
        "margins('tau_y', q1) (1 point, 1 angle)": median_time(
            lambda: d.margins("tau_y", q1), repeat),
    }
    # The campaign's linear prediction (qarm_ctrl/campaign/linear.py: fast closed loops,
    # the blocks built once per sample, the robustness map read from a per-process cache).
    # A sample as a campaign makes it: the observer's nominal model pinned to the design's.
    p = d.params
    s = d.replace("params.m_2", 0.3, "params.I_y", 0.08,
                  "config.nominal_inertia", [p.I_x, p.I_y, p.I_z])
    maps = MapVerdicts()
    maps.use_grid_for(d)                   # as a campaign's worker does for its design
    linear_prediction(s, [q1], maps=maps)  # the map of this controller structure, once
    three = [-math.pi / 2, 0.0, math.pi / 2]
    loops = LinearLoops()                  # the worker's kept wirings, as a campaign's
    for angles in ([q1], three):
        linear_prediction(d, angles, ["tau_y"], maps=maps, loops=loops)   # built once
    out["campaign linear: poles + map, 1 angle"] = median_time(
        lambda: linear_prediction(s, [q1], maps=maps, loops=loops), repeat)
    out["  the same, each loop wired afresh (no LinearLoops: the old path)"] = median_time(
        lambda: linear_prediction(s, [q1], maps=maps), repeat)
    out["campaign linear: poles only, 1 angle"] = median_time(
        lambda: linear_prediction(s, [q1], loops=loops), repeat)
    out["campaign linear: poles + map evaluated exactly (a sampled period), 1 angle"] = \
        median_time(lambda: linear_prediction(s, [q1], maps=MapVerdicts(), loops=loops),
                    repeat)
    out["  of which controller_blocks (paper_controller)"] = median_time(
        s.controller_blocks, repeat)
    args = (s.params, s.gains, s.config, s.controller)
    out["inner_loop, connection algebra (now)"] = median_time(lambda: inner_loop(*args),
                                                             repeat)
    out["inner_loop, python-control interconnect (the old path)"] = median_time(
        lambda: inner_loop(*args, assembly="interconnect"), repeat)
    out["campaign linear: poles + map, 3 angles"] = median_time(
        lambda: linear_prediction(s, three, maps=maps, loops=loops), repeat)
    out["  the same, each loop wired afresh (the old path)"] = median_time(
        lambda: linear_prediction(s, three, maps=maps), repeat)
    out["campaign linear: poles + map + margins at tau_y, 1 angle"] = median_time(
        lambda: linear_prediction(s, [q1], ["tau_y"], maps=maps, loops=loops), repeat)
    walls, integ = [], []
    for _ in range(repeat):
        t = time.perf_counter()
        r = d.simulate("hover-arm")
        walls.append(time.perf_counter() - t)
        integ.append(r.meta["wall_time_s"])
    out["simulate('hover-arm') 200 s, whole call"] = statistics.median(walls)
    out["  of which integration (meta wall_time_s)"] = statistics.median(integ)
    out["  of which set-up (interconnections, trim, result)"] = (
        statistics.median(walls) - statistics.median(integ))
    c = load_campaign(text=CAMPAIGN.format(n=4, linear="true"))
    row = c.sample_table()[0]
    nominal = c.nominal_context("dob")
    out["campaign.context (the sample's design; nominal kept)"] = median_time(
        lambda: c.context(row, "dob", nominal=nominal), repeat)
    out["evaluate_sample (linear at 1 angle + simulate)"] = median_time(
        lambda: evaluate_sample(c, 0, "dob", row), repeat)
    return out


def row_medians(result) -> str:
    """Medians of the rows' own timings (inside the workers) and the diverged count."""
    df = result.to_pandas()
    parts = [f"{col[5:-2]} median {1e3 * df[col].median():.1f} ms"
             for col in ("wall_linear_s", "wall_sim_s") if df[col].notna().any()]
    return ", ".join(parts) + f"; {int(df['diverged'].sum())}/{len(df)} diverged"


def throughput(n: int, linear: bool, dask: bool) -> dict[str, float]:
    c = load_campaign(text=CAMPAIGN.format(n=n, linear="true" if linear else "false"))
    out = {}
    warm = load_campaign(text=CAMPAIGN.format(n=2, linear="false"))
    with tempfile.TemporaryDirectory() as tmp:
        run_campaign(warm, out=f"{tmp}/warm", workers=2)  # starts the warm fork server
        for workers in (1, 2):
            t = time.perf_counter()
            r = run_campaign(c, out=f"{tmp}/p{workers}", workers=workers)
            out[f"process pool, {workers} worker(s)"] = time.perf_counter() - t
            assert r.complete
            print(f"  ({workers} worker(s): {row_medians(r)}; load {os.getloadavg()[0]:.1f})")
        if dask:
            from dask.distributed import Client, LocalCluster

            t = time.perf_counter()
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster, Client(cluster) as client:
                client.run(warm_worker)  # as `qarm-ctrl campaign --dask` does
                t_up = time.perf_counter() - t
                t = time.perf_counter()
                r = run_campaign(c, client.get_executor(), out=f"{tmp}/dask")
                out["Dask LocalCluster, 2 workers (after start-up)"] = time.perf_counter() - t
                print(f"  (LocalCluster: {row_medians(r)}; load {os.getloadavg()[0]:.1f})")
                out["  LocalCluster start-up and warm-up"] = t_up
    return out


def profile_sample(top: int = 12) -> None:
    """cProfile of one sample's linear prediction and simulation, as a worker runs them
    (the campaign's second sample, after a first one warmed the caches)."""
    from qarm_ctrl.campaign.run import _prepared

    c = load_campaign(text=CAMPAIGN.format(n=4, linear="true"))
    table = c.sample_table()
    evaluate_sample(c, 0, "dob", table[0])
    prep = _prepared(c)
    ctx = c.context(table[1], "dob", nominal=prep.nominal_context("dob"))
    parts = {
        "linear prediction (poles + map, 1 angle)": lambda: linear_prediction(
            ctx.design, c.linear_q1, c.linear_points, maps=prep.maps, loops=prep.loops),
        "simulate (hover-arm, 200 s)": lambda: ctx.design.simulate(ctx.scenario,
                                                                    **dict(ctx.options)),
    }
    for name, fn in parts.items():
        prof = cProfile.Profile()
        prof.enable()
        for _ in range(3):
            fn()
        prof.disable()
        st = pstats.Stats(prof)
        total = st.total_tt / 3
        print(f"\n{name}: {1e3 * total:.1f} ms per call under cProfile; cumulative "
              "per call of the largest parts:")
        rows = sorted(((v[3] / 3, f"{os.path.basename(k[0])}:{k[2]}")
                       for k, v in st.stats.items() if "qarm_ctrl" in k[0]), reverse=True)
        for t, label in rows[:top]:
            print(f"  {label:<50} {1e3 * t:8.1f} ms  ({100 * t / total:4.1f} %)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=16, help="samples of the throughput runs")
    ap.add_argument("--repeat", type=int, default=5, help="repeats of the per-sample timings")
    ap.add_argument("--linear", action="store_true",
                    help="include the linear prediction in the throughput runs")
    ap.add_argument("--no-dask", action="store_true", help="skip the LocalCluster run")
    ap.add_argument("--full", action="store_true",
                    help="also the 1,000-sample hover-arm campaign on the default executor")
    ap.add_argument("--full-only", action="store_true",
                    help="the 1,000-sample campaign alone")
    ap.add_argument("--profile", action="store_true",
                    help="the cProfile split of one sample, then stop")
    args = ap.parse_args()
    print(f"cores {os.cpu_count()}, load average at start {os.getloadavg()}")
    if args.profile:
        profile_sample()
        print(f"\nload average at end {os.getloadavg()}")
        return 0
    if args.full_only:
        full(args.linear)
        print(f"\nload average at end {os.getloadavg()}")
        return 0
    print("\nper sample (medians of", args.repeat, "runs):")
    for k, v in per_sample(args.repeat).items():
        print(f"  {k:<58} {v * 1e3:9.1f} ms")
    print(f"\nthroughput: {args.n} hover-arm samples (200 s each), "
          f"linear {'on (1 angle)' if args.linear else 'off'}:")
    res = throughput(args.n, args.linear, not args.no_dask)
    for k, v in res.items():
        per = "" if k.startswith("  ") else f"  ({v / args.n:.3f} s per sample)"
        print(f"  {k:<46} {v:8.1f} s{per}")
    one, two = res["process pool, 1 worker(s)"], res["process pool, 2 worker(s)"]
    print(f"  speed-up 1 -> 2 workers: {one / two:.2f}")
    if "Dask LocalCluster, 2 workers (after start-up)" in res:
        print(f"  speed-up 1 worker -> LocalCluster(2): "
              f"{one / res['Dask LocalCluster, 2 workers (after start-up)']:.2f}")
    if args.full:
        full(args.linear)
    print(f"\nload average at end {os.getloadavg()}")
    return 0


def full(linear: bool) -> None:
    """The issue's target: 1,000 hover-arm samples on the default executor."""
    c = load_campaign(text=CAMPAIGN.format(n=1000, linear="true" if linear else "false"))
    with tempfile.TemporaryDirectory() as tmp:
        run_campaign(load_campaign(text=CAMPAIGN.format(n=2, linear="false")),
                     out=f"{tmp}/warm")          # the warm fork server, as in throughput
        load0 = os.getloadavg()
        t = time.perf_counter()
        r = run_campaign(c, out=f"{tmp}/full", progress=True)
        wall = time.perf_counter() - t
        print(f"\n1,000 hover-arm samples, linear {'on (1 angle)' if linear else 'off'}, "
              f"default executor ({os.cpu_count()} workers): {wall:.1f} s wall "
              f"(target 90 s; ratio {wall / 90:.2f}); {row_medians(r)}; load average "
              f"{load0[0]:.1f} at start, {os.getloadavg()[0]:.1f} at end")


if __name__ == "__main__":
    sys.exit(main())
