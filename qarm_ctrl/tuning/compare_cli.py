"""``qarm-ctrl compare``: designs side by side.

.. code-block:: text

    qarm-ctrl compare A.toml B.toml [C.toml ...] [--goals GOALS.toml] [--scenario NAME ...]
                      [--no-scenarios] [--campaign DIR ...] [--json FILE] [--out DIR]

Prints the keys that differ, each goal's worst case per design with its verdict (the
first design's requirements when no goals file is given) and the scenario metrics
(hover-arm and force-track by default, each design with its own controller), and the
yields of the campaign results given with ``--campaign DIR`` (read, not run).  With
``--out DIR``: also the comparison report, ``DIR/compare.html`` and ``DIR/compare.pdf``
(margin tables, Bode / Nyquist / sensitivity overlays, poles, histories overlaid;
docs/tuning.md, section 6).  Exit 0;
a mistake in the input is one line, status 2.
"""

from __future__ import annotations

import argparse
import json
import sys

__all__ = ["add_parser", "run"]


def add_parser(subparsers, design_options: argparse.ArgumentParser | None = None):
    """Add ``compare`` to the main parser's subparsers.

    Parameters
    ----------
    subparsers
        ``parser.add_subparsers(...)``'s result.
    design_options : argparse.ArgumentParser, optional
        Not used (the designs are the positional files).
    """
    p = subparsers.add_parser(
        "compare", help="designs side by side: differing keys, goal verdicts, scenarios",
        description="Compare two or more design files: the keys that differ, each goal's "
                    "worst case over the arm angles and vehicles with its verdict, and the "
                    "scenario metrics. See docs/tuning.md.",
        epilog="example: qarm-ctrl compare designs/paper-hover.toml designs/tuned-hover.toml "
               "--goals goals/hover.toml")
    p.add_argument("designs", nargs="+", metavar="DESIGN.toml",
                   help="design files (or paper-hover / paper-force)")
    p.add_argument("--goals", metavar="GOALS.toml", help="goals (default: the first "
                   "design's requirements)")
    p.add_argument("--scenario", action="append", default=None, metavar="NAME",
                   help="scenario to fly (repeatable; default hover-arm and force-track)")
    p.add_argument("--no-scenarios", action="store_true", help="no simulation")
    p.add_argument("--campaign", action="append", default=[], metavar="DIR",
                   help="a campaign's output folder whose yields to show (repeatable; "
                        "from qarm-ctrl campaign --out DIR)")
    p.add_argument("--json", metavar="FILE", help="write the comparison as JSON")
    p.add_argument("--out", metavar="DIR", help="write the comparison report "
                   "(compare.html, compare.pdf) into DIR")
    return p


def run(args: argparse.Namespace) -> tuple[str, int]:
    """Carry out ``qarm-ctrl compare``; returns ``(text, status)``.

    Parameters
    ----------
    args : argparse.Namespace

    Raises
    ------
    ValueError
        A mistake in the input.
    """
    from qarm_ctrl.tuning.cli import _design
    from qarm_ctrl.tuning.comparison import compare
    from qarm_ctrl.tuning.goals import load_goals

    designs = [_design(p) for p in args.designs]
    goals = load_goals(args.goals) if args.goals else None
    scenarios = () if args.no_scenarios else tuple(args.scenario or ("hover-arm",
                                                                     "force-track"))
    result = compare(designs, goals=goals, scenarios=scenarios, campaigns=args.campaign,
                     progress=lambda m: print(m, file=sys.stderr, flush=True))
    if args.json:
        from qarm_ctrl._io import write_text_atomic

        write_text_atomic(args.json, json.dumps(result.to_dict(), indent=1) + "\n")
    text = result.table()
    if args.out:
        from qarm_ctrl.tuning.compare_report import build_comparison_report

        print("rendering the comparison report", file=sys.stderr, flush=True)
        html, pdf, pages = build_comparison_report(result, args.out)
        text += f"\nreport: {html} and {pdf} ({pages} pages)"
    return text, 0
