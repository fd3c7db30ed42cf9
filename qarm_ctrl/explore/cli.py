"""``qarm-ctrl explore [DESIGN.toml]``: the DOB explorer in the browser.

:func:`add_parser` adds the subcommand to the main command line (``qarm_ctrl/cli.py``)
without importing Panel; :func:`run` starts the local server, prints the URL and serves
until Ctrl-C.  Mistakes raise ``ValueError`` (one line, status 2).
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["add_parser", "run"]


def add_parser(subparsers, design_options: argparse.ArgumentParser | None = None):
    """Add ``explore`` to the main parser's subparsers.

    Parameters
    ----------
    subparsers
        ``parser.add_subparsers(...)``'s result.
    design_options : argparse.ArgumentParser, optional
        The parent parser of ``--design``, ``--params``, ``--set``.
    """
    parents = [design_options] if design_options is not None else []
    p = subparsers.add_parser(
        "explore", parents=parents,
        help="explore a design's observer loop in the browser (Bode, Nyquist, margins)",
        description="Start a local web application (127.0.0.1) for exploring the DOB loop "
                    "of a design: observer bandwidths, Q filter, nominal inertia, every "
                    "gain, arm angle, delay, sample time and analysis point, with live "
                    "Bode, Nyquist, Nichols, margins and requirement badges, sensitivity, "
                    "disturbance and time responses; simulate, save the design, render its "
                    "report. Ctrl-C stops it. See docs/explore.md.",
        epilog="example: qarm-ctrl explore designs/paper-hover.toml --port 5006 --no-browser")
    p.add_argument("design_file", nargs="?", metavar="DESIGN.toml",
                   help="the design to explore (default: the paper's hover design)")
    p.add_argument("--port", type=int, default=0,
                   help="TCP port on 127.0.0.1 (default: a free one)")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser")
    return p


def run(args: argparse.Namespace) -> tuple[str, int]:
    """Carry out ``qarm-ctrl explore``: serve until Ctrl-C; returns ``(text, status)``.

    Raises
    ------
    ValueError
        A bad design file, key or port (one line for the user).
    """
    from qarm_ctrl.design import Design

    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port {args.port}: must be in 0..65535 (0: a free port)")
    path = args.design_file or getattr(args, "design", None)
    if args.design_file and getattr(args, "design", None):
        raise ValueError("give the design once: DESIGN.toml or --design FILE")
    design = Design.from_toml(path) if path else Design.paper("hover")
    if getattr(args, "params", None):
        from qarm_ctrl.params import QuadArmParams

        design = design.replace(params=QuadArmParams.from_toml(args.params), source=args.params)
    sets = list(getattr(args, "set", None) or [])
    if sets:
        design = design.replace(*[x for kv in sets for x in kv], source="--set")
    try:
        import panel  # noqa: F401
    except ImportError:
        raise ValueError("the explorer needs Panel: pip install 'qarm-ctrl[explore]'") from None
    from qarm_ctrl.explore.server import serve

    def announce(url: str) -> None:
        print(f"qarm-ctrl explore: design {design.name!r} at {url} (Ctrl-C stops)", flush=True)

    try:
        serve(design, port=args.port, open_browser=not args.no_browser, source=path,
              announce=announce)
    except KeyboardInterrupt:
        pass
    return "qarm-ctrl explore: stopped", 0


if __name__ == "__main__":  # pragma: no cover
    from qarm_ctrl.cli import main

    sys.exit(main(["explore", *sys.argv[1:]]))
