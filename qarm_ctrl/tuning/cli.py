"""``qarm-ctrl tune``: tune a design against a goals file.

.. code-block:: text

    qarm-ctrl tune DESIGN.toml --goals GOALS.toml [--free KEY ...] [--bound KEY=LOW:HIGH ...]
                   [--seed N] [--starts N] [--max-iter N] [--no-check] [--name NAME]
                   [-o tuned.toml]
                   [--json FILE]

Progress goes to stderr, one line per solver iteration.  The tuned file (``-o``) starts
with a comment block recording the goals, the free keys, the solver settings, the seed and
the verdict; it is written atomically at the end, so Ctrl-C (exit 130) leaves nothing
half-written.  Exit status: 0 tuned (every hard goal met on the independent check), 1 not
met (the report says which goals bind and by how much), 2 a mistake in the input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(subparsers, design_options: argparse.ArgumentParser | None = None):
    """Add ``tune`` to the main parser's subparsers.

    Parameters
    ----------
    subparsers
        ``parser.add_subparsers(...)``'s result.
    design_options : argparse.ArgumentParser, optional
        The parent parser of ``--params``, ``--set`` (not used by ``tune``: the design is
        the positional file).
    """
    p = subparsers.add_parser(
        "tune", help="tune a design's gains against goals (margins, damping, Ms, ...)",
        description="Tune the free gains of a design against the goals of a goals file, "
                    "worst case over the arm angles and vehicle samples it lists, with an "
                    "epigraph minimax (SLSQP); the result is checked independently "
                    "(python-control, allmargin). See docs/tuning.md.",
        epilog="example: qarm-ctrl tune designs/paper-hover.toml --goals goals/hover.toml "
               "--bound gains.g_1=0.3:300 --bound gains.g_2=0.3:300 --name tuned-hover "
               "-o tuned-hover.toml")
    p.add_argument("design_file", metavar="DESIGN.toml",
                   help="the starting design (a file, or paper-hover / paper-force)")
    p.add_argument("--goals", required=True, metavar="GOALS.toml", help="the goals file")
    p.add_argument("--free", nargs="+", metavar="KEY", default=None,
                   help="free dotted keys (default: the 18 PID gains and the observer "
                        "bandwidths)")
    p.add_argument("--bound", action="append", default=[], metavar="KEY=LOW:HIGH",
                   help="bounds of a free key (default: a decade either side); "
                        "KEY=V1,V2,... for a discrete key")
    p.add_argument("--seed", type=int, default=0, help="seed of the extra starts")
    p.add_argument("--starts", type=int, default=1, help="solver starts (default 1)")
    p.add_argument("--max-iter", type=int, default=40, help="SLSQP iterations per phase")
    p.add_argument("--no-check", action="store_true",
                   help="skip the independent check (the result is then never 'tuned')")
    p.add_argument("--name", help="name of the tuned design (default: <start>-tuned)")
    p.add_argument("-o", "--out", metavar="tuned.toml", help="write the tuned design here")
    p.add_argument("--json", metavar="FILE", help="write the full result as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return p


def _bounds(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, sep, spec = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--bound {item!r}: must be KEY=LOW:HIGH or KEY=V1,V2,...")
        if ":" in spec:
            lo, _, hi = spec.partition(":")
            try:
                out[key] = (float(lo), float(hi))
            except ValueError:
                raise ValueError(f"--bound {item!r}: LOW and HIGH must be numbers") from None
        else:
            vals = []
            for v in spec.split(","):
                try:
                    vals.append(int(v))
                except ValueError:
                    vals.append(v)
            out[key] = vals
    return out


def _design(path: str):
    from qarm_ctrl.design import Design

    if not Path(path).exists() and path in ("paper-hover", "paper-force"):
        return Design.paper(path.partition("-")[2])
    return Design.from_toml(path)


def run(args: argparse.Namespace) -> tuple[str, int]:
    """Carry out ``qarm-ctrl tune``; returns ``(text, status)``.

    Parameters
    ----------
    args : argparse.Namespace

    Raises
    ------
    ValueError
        A mistake in the input (the main command line prints it in one line, status 2).
    """
    from qarm_ctrl.tuning.goals import load_goals
    from qarm_ctrl.tuning.tuner import tune

    design = _design(args.design_file)
    goals = load_goals(args.goals)
    bounds = _bounds(args.bound)
    out = Path(args.out) if args.out else None
    if out is not None and not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise ValueError(f"-o {args.out}: the folder {str(out.parent)!r} does not exist")

    def progress(rec: dict) -> None:
        if args.quiet or "hard" not in rec:
            return
        print(f"phase {rec['phase']} iteration {rec['iteration']:3d}: worst hard "
              f"{rec['hard']:+.4f}  soft {rec['soft']:+.4f}  {rec['evaluations']} "
              f"evaluations  {rec['elapsed']:.1f} s", file=sys.stderr, flush=True)

    result = tune(design, goals, args.free, bounds, seed=args.seed, starts=args.starts,
                  max_iter=args.max_iter, check=not args.no_check, name=args.name,
                  progress=progress)
    if out is not None:
        result.write(out)
    if args.json:
        from qarm_ctrl._io import write_text_atomic

        write_text_atomic(args.json, json.dumps(result.to_dict(), indent=1) + "\n")
    text = result.table() + (f"\nwrote {out}" if out is not None else "") + \
        f"\nsolve {result.elapsed['solve']:.1f} s, check {result.elapsed['check']:.1f} s, " \
        f"{result.solver['evaluations']} evaluations"
    return text, 0 if result.met else 1
