"""``qarm-ctrl realism``: what rotor lag, sampling and delay do to a design.

.. code-block:: text

    qarm-ctrl realism [--design FILE.toml] [--set KEY=VALUE ...] [--duration S]
                      [--point P ...] [--effect NAME ...] [--no-bandwidth]
                      [--json FILE [--resume]]
                      [--out DIR] [--from FILE.json]

Prints :func:`qarm_ctrl.realism.realism_study`'s table: each effect added to the
design alone (margins at the torque points with the arm hanging, stability over the
arm's range, the ``hover-arm`` metrics) and the observer's bandwidth limit per effect,
confirmed by nonlinear runs (docs/realism.md, section 5).  ``--json`` is rewritten
(atomically) after each effect, so a study stopped with Ctrl-C resumes with
``--resume``; ``--out`` renders it as ``realism.html`` and ``realism.pdf``;
``--from`` renders or prints a saved study without computing.  A mistake in the input
is one line, status 2.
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
    from qarm_ctrl.realism import EFFECTS

    p = subparsers.add_parser(
        "realism", parents=[design_options] if design_options is not None else [],
        help="what rotor lag, sampling, delay, estimators and sensor errors do to a "
             "design, one effect at a time",
        description="Each implementation effect (" + ", ".join(
            e for e in EFFECTS if e != "ideal") + ") added to the design alone: "
                    "margins, stability over the arm's range, hover-arm metrics, and the "
                    "observer bandwidth at which it turns the loop unstable. See "
                    "docs/realism.md.",
        epilog="example: qarm-ctrl realism --duration 20 --json realism.json")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="shorten the hover-arm runs [s] (default: the scenario's 200 s)")
    p.add_argument("--point", action="append", default=None, metavar="P",
                   help="analysis point of the margin columns (repeatable; default "
                        "tau_x, tau_y, tau_z)")
    p.add_argument("--effect", action="append", default=None, metavar="NAME",
                   help="study only this effect (repeatable; default all: "
                        "qarm_ctrl.realism.EFFECTS)")
    p.add_argument("--no-bandwidth", action="store_true",
                   help="skip the observer bandwidth limits")
    p.add_argument("--json", metavar="FILE",
                   help="also write the study as JSON (rewritten after each effect)")
    p.add_argument("--resume", action="store_true",
                   help="keep the effects already in --json FILE and compute the rest")
    p.add_argument("--out", metavar="DIR",
                   help="render the study as DIR/realism.html and DIR/realism.pdf")
    p.add_argument("--from", dest="from_json", metavar="FILE.json",
                   help="read a saved study (--json) instead of computing one")
    return p


def _write_json(path: str, study) -> None:
    """``path`` written to a temporary name and renamed: never half a file."""
    from qarm_ctrl._io import write_text_atomic

    write_text_atomic(path, json.dumps(study.to_dict(), indent=1) + "\n")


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
    from qarm_ctrl.realism import RealismStudy, realism_study

    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration {args.duration!r}: must be > 0 s")
    if args.resume and not args.json:
        raise ValueError("--resume: needs --json FILE (the study to resume)")
    if args.from_json and (args.resume or args.json):
        raise ValueError("--from: renders a saved study; it takes no --json or --resume")
    if args.from_json:
        study = RealismStudy.read(args.from_json)
        source = args.from_json
    else:
        design, source = _design(args)[0], getattr(args, "design", None) or ""
        points = tuple(args.point) if args.point else ("tau_x", "tau_y", "tau_z")
        effects = None
        if args.effect:
            from qarm_ctrl.realism import EFFECTS

            bad = [e for e in args.effect if e not in EFFECTS]
            if bad:
                raise ValueError(f"--effect {bad[0]!r}: unknown; allowed: "
                                 + ", ".join(repr(e) for e in EFFECTS))
            effects = {e: EFFECTS[e] for e in args.effect}
        resume = RealismStudy.read(args.json) if args.resume and Path(args.json).exists() else None
        say = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
        save = (lambda st: _write_json(args.json, st)) if args.json else None
        try:
            study = realism_study(design, effects=effects, points=points,
                                  duration=args.duration,
                                  bandwidth=not args.no_bandwidth, progress=say,
                                  resume=resume, on_effect=save)
        except KeyboardInterrupt:
            if args.json and Path(args.json).exists():
                say(f"the effects finished so far are saved in {args.json}; the same "
                    "command with --resume computes only the others")
            raise
    text = study.table()
    if args.out:
        from qarm_ctrl.report.document import write_document
        from qarm_ctrl.report.realism_section import realism_document

        html, pdf, pages = write_document(realism_document(study, source=str(source)),
                                          args.out, "realism")
        text += f"\nwrote {html} and {pdf} ({pages} pages)"
    return text, 0
