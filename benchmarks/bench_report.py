"""Render time of the default (paper-reproduction) report: median wall times, before/after.

"Before" is ``qarm_ctrl/report/`` as of commit ``BEFORE`` (monospace-text PDF drawn with
matplotlib, PNG figures), read with ``git show`` into a temporary package and imported
next to the installed one; "after" is the installed package (typst PDF, SVG figures
drawn in worker processes while the sections compute).  Both build the same report in
this process, interleaved, so the machine's load (printed at the start and the end with
``os.getloadavg()``) weighs on both alike.  Medians, because the machines here are
shared and noisy.  A warm-up build (not timed) compiles the numba kernels first.

Printed: the median total of each, their ratio, and per section the median time of
"after" (where the time goes: the analysis, the figures, the typesetting).  The target
is a default report within 30 s on this machine.

    python benchmarks/bench_report.py [--repeats N] [--no-before]
"""

from __future__ import annotations

import argparse
import importlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The last commit of qarm_ctrl/report/ before the typeset report (issue 15).
BEFORE = "379111e"
ROOT = Path(__file__).resolve().parents[1]
_FILES = ("__init__", "assumptions", "build", "definition", "document", "figures")


def load_before(tmp: Path):
    """The old ``qarm_ctrl.report`` as the package ``_report_before``."""
    pkg = tmp / "_report_before"
    pkg.mkdir()
    for name in _FILES:
        text = subprocess.run(["git", "show", f"{BEFORE}:qarm_ctrl/report/{name}.py"],
                              cwd=ROOT, capture_output=True, text=True, check=True).stdout
        text = text.replace("qarm_ctrl.report.", "_report_before.").replace(
            "from qarm_ctrl.report import", "from _report_before import")
        (pkg / f"{name}.py").write_text(text, encoding="utf-8")
    sys.path.insert(0, str(tmp))
    return importlib.import_module("_report_before")


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} ({os.cpu_count()} CPUs)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed builds of each (3)")
    ap.add_argument("--no-before", action="store_true", help="time the new report only")
    args = ap.parse_args()

    from qarm_ctrl.report import ReportDefinition, build_report

    print(f"bench_report: {load()}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        before = None if args.no_before else load_before(tmp)
        warm = ReportDefinition.from_toml_string(
            '[[scenarios]]\nname = "torque-step"\nduration = 1.0\n[table5]\ninclude = false\n'
            '[robustness]\nratios = 3\nbandwidths = 3\n')
        t = time.perf_counter()
        build_report(warm, out_dir=tmp / "warm")
        print(f"warm-up (numba kernels, fonts): {time.perf_counter() - t:.1f} s")
        after_t, before_t, sections = [], [], {}
        for k in range(args.repeats):
            out = build_report(out_dir=tmp / f"after-{k}")
            after_t.append(out.elapsed)
            for key, v in out.section_times.items():
                sections.setdefault(key, []).append(v)
            line = f"  run {k + 1}: after {out.elapsed:6.1f} s ({out.pages} pages)"
            if before is not None:
                old = before.build_report(out_dir=tmp / f"before-{k}")
                before_t.append(old.elapsed)
                line += f", before {old.elapsed:6.1f} s ({old.pages} pages)"
            print(line + f"; {load()}", flush=True)
    med = statistics.median(after_t)
    print(f"default report, after:  median {med:.1f} s over {len(after_t)} builds "
          f"(target <= 30 s)")
    if before_t:
        old = statistics.median(before_t)
        print(f"default report, before: median {old:.1f} s; after/before = {med / old:.2f}")
    print("where the time goes (after, median per step):")
    for key, v in sections.items():
        print(f"  {key:<14} {statistics.median(v):6.2f} s")
    print(f"bench_report: {load()}")


if __name__ == "__main__":
    main()
