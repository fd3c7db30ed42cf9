"""Confirmation by campaigns (issue 14 item 4): the shipped campaigns on the tuned design
next to the paper's.

    python benchmarks/bench_tune_confirm.py [--samples 16] [--workers 2]
        [--campaign campaigns/payload-and-inertia.toml ...] [--out DIR]

Each campaign runs with its own plan and seed, cut to ``--samples`` samples (the first
``--samples`` of a fresh draw of that size, not the first rows of the full table), with
the observer variant (``dob``) of designs/paper-hover.toml and of designs/tuned-hover.toml
on the same samples.  Prints each requirement's yield with its Wilson interval, the
medians of the requirements' metrics, how many runs diverged, the wall time and the load
average (docs/tuning.md §7 quotes a run of it).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import tempfile
import time
from pathlib import Path

from qarm_ctrl.campaign import load_campaign, run_campaign
from qarm_ctrl.design import Design

ROOT = Path(__file__).resolve().parent.parent
DESIGNS = {"paper": ROOT / "designs" / "paper-hover.toml",
           "tuned": ROOT / "designs" / "tuned-hover.toml"}


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--campaign", action="append", default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    campaigns = args.campaign or [str(ROOT / "campaigns" / "payload-and-inertia.toml"),
                                  str(ROOT / "campaigns" / "implementation.toml")]
    out = Path(args.out or tempfile.mkdtemp(prefix="tune-confirm-"))
    print(f"load average before: {_load()}; {args.samples} samples, dob, "
          f"{args.workers} workers; rows in {out}")
    for path in campaigns:
        for label, dpath in DESIGNS.items():
            c = load_campaign(path, design=Design.from_toml(dpath))
            c = dataclasses.replace(c, samples=args.samples, controllers=("dob",))
            t = time.perf_counter()
            res = run_campaign(c, out=out / f"{c.name}-{label}", workers=args.workers,
                               progress=False)
            wall = time.perf_counter() - t
            rows = [r for r in res.rows() if r["status"] == "ok"]
            diverged = sum(1 for r in rows if r["diverged"])
            print(f"\n{c.name} / {label} ({Design.from_toml(dpath).name}): {len(rows)} ok "
                  f"of {res.total}, {diverged} diverged, {wall:.0f} s, load {_load()}")
            for y in res.yields():
                print(f"  {y.requirement:32s} {y.passed:3d}/{y.n:<3d} "
                      f"[{y.low:.2f}, {y.high:.2f}]")
            for q in c.requirements:
                vals = [r[q.metric] for r in rows if r.get(q.metric) is not None]
                if vals:
                    print(f"  median {q.metric:24s} {statistics.median(vals):.4g} "
                          f"(max {max(vals):.4g})")
    print(f"\nload average after: {_load()}")


if __name__ == "__main__":
    main()
