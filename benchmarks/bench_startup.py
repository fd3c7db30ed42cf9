"""Start-up time: ``import qarm_ctrl``, ``qarm-ctrl --help``, ``--version`` and ``model``.

Each command runs in a fresh interpreter, several times, round-robin (a slow spell of
the machine hits every case alike); the script prints medians and the ratio to a
baseline in the same run (``python -c pass`` and ``python -c "import numpy"``), with
the load average.  ``--src DIR`` times another checkout of the package (e.g. a
``git worktree`` of an older commit) in the same run, for a before/after figure::

    git worktree add /tmp/qarm-before 643d299
    python benchmarks/bench_startup.py --src /tmp/qarm-before
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

CASES = {
    "python -c pass": ["-c", "pass"],
    "import numpy": ["-c", "import numpy"],
    "import qarm_ctrl": ["-c", "import qarm_ctrl"],
    "qarm-ctrl --help": ["-m", "qarm_ctrl", "--help"],
    "qarm-ctrl --version": ["-m", "qarm_ctrl", "--version"],
    "qarm-ctrl model": ["-m", "qarm_ctrl", "model"],
}


def _time(argv: list[str], src: Path) -> float:
    env = dict(os.environ, PYTHONPATH=str(src))  # and cwd=src: "-c" puts the cwd first
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *argv], env=env, cwd=src, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, check=False)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--src", type=Path, default=None,
                    help="another checkout to time beside this one")
    args = ap.parse_args()
    trees = {"this": HERE} | ({"other": args.src.resolve()} if args.src else {})
    names = [n for n in CASES if n not in ("python -c pass", "import numpy")]
    times: dict[tuple[str, str], list[float]] = {}
    for src in trees.values():  # warm the caches (bytecode, numba) once
        for argv in CASES.values():
            _time(argv, src)
    for _ in range(args.repeat):
        for tree, src in trees.items():
            for name, argv in CASES.items():
                if tree != "this" and name not in names:
                    continue
                times.setdefault((tree, name), []).append(_time(argv, src))
    base = statistics.median(times[("this", "python -c pass")])
    numpy = statistics.median(times[("this", "import numpy")])
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}; "
          f"{args.repeat} runs each, medians")
    print(f"{'case':<22} {'tree':<6} {'median s':>9} {'x python':>9} {'x numpy':>8}")
    for (tree, name), ts in times.items():
        m = statistics.median(ts)
        print(f"{name:<22} {tree:<6} {m:>9.3f} {m / base:>9.1f} {m / numpy:>8.1f}")
    if args.src:
        for name in names:
            a = statistics.median(times[("this", name)])
            b = statistics.median(times[("other", name)])
            print(f"{name:<22} other/this = {b / a:.1f}")


if __name__ == "__main__":
    main()
