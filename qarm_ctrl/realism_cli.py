"""``qarm-ctrl realism``: what rotor lag, sampling and delay do to a design.

.. code-block:: text

    qarm-ctrl realism [--design FILE.toml] [--set KEY=VALUE ...] [--duration S]
                      [--point P ...] [--no-bandwidth] [--json FILE]

Prints :func:`qarm_ctrl.realism.realism_study`'s table: each effect added to the
design alone (margins at the torque points with the arm hanging, stability over the
arm's range, the ``hover-arm`` metrics) and the observer's bandwidth limit per effect,
confirmed by nonlinear runs (docs/realism.md, section 5).  A mistake in the input is
one line, status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(subparsers, design_options: argparse.ArgumentParser | None = None):
    """Add ``realism`` to the main parser's subparsers.

    Parameters
    ----------
    subparsers
        ``parser.add_subparsers(...)``'s result.
    design_options : argparse.ArgumentParser, optional
        The shared ``--design``, ``--params``, ``--set`` options.
    """
    p = subparsers.add_parser(
        "realism", parents=[design_options] if design_options is not None else [],
        help="what rotor lag, sampling and delay do to a design, one effect at a time",
        description="Each implementation effect (25 ms rotor lag, a 500 Hz controller, "
                    "a one-period computation delay, all three) added to the design alone: "
                    "margins, stability over the arm's range, hover-arm metrics, and the "
                    "observer bandwidth at which it turns the loop unstable. See "
                    "docs/realism.md.",
        epilog="example: qarm-ctrl realism --duration 20 --json realism.json")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="shorten the hover-arm runs [s] (default: the scenario's 200 s)")
    p.add_argument("--point", action="append", default=None, metavar="P",
                   help="analysis point of the margin columns (repeatable; default "
                        "tau_x, tau_y, tau_z)")
    p.add_argument("--no-bandwidth", action="store_true",
                   help="skip the observer bandwidth limits")
    p.add_argument("--json", metavar="FILE", help="also write the study as JSON")
    return p


def run(args: argparse.Namespace) -> tuple[str, int]:
    """Carry out ``qarm-ctrl realism``; returns ``(text, status)``.

    Parameters
    ----------
    args : argparse.Namespace

    Raises
    ------
    ValueError
        A mistake in the input.
    """
    from qarm_ctrl.cli import _design
    from qarm_ctrl.realism import realism_study

    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration {args.duration!r}: must be > 0 s")
    design = _design(args)[0]
    points = tuple(args.point) if args.point else ("tau_x", "tau_y", "tau_z")
    study = realism_study(design, points=points, duration=args.duration,
                          bandwidth=not args.no_bandwidth,
                          progress=lambda m: print(m, file=sys.stderr, flush=True))
    if args.json:
        Path(args.json).write_text(json.dumps(study.to_dict(), indent=1) + "\n",
                                   encoding="utf-8")
    return study.table(), 0
