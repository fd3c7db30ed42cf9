"""``qarm-ctrl campaign``: run, resume, report, re-run and search a campaign.

Two functions for the main command line (``qarm_ctrl/cli.py``): :func:`add_parser` adds
the ``campaign`` subcommand, :func:`run` carries it out and returns ``(text, status)``.
``python -m qarm_ctrl.campaign`` runs the same parser on its own.

.. code-block:: text

    qarm-ctrl campaign FILE.toml [--workers N] [--dask ADDRESS|local] [--resume] [--out DIR]
    qarm-ctrl campaign report DIR [--out DIR] [--text]   # HTML + PDF (DIR/report), summary
    qarm-ctrl campaign rerun FILE.toml (--sample N | --set KEY=VALUE ...) [--controller C]
    qarm-ctrl campaign worst FILE.toml [--workers N] [--dask ADDRESS|local]

Exit status: 0 done (every requirement's yield is reported, not judged), 1 a rerun whose
requirements fail, 3 a rerun that did not complete; mistakes raise ``ValueError`` (the
main command line prints them in one line, status 2).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

__all__ = ["add_parser", "run", "main"]

_ACTIONS = ("report", "rerun", "worst")


def add_parser(subparsers, design_options: argparse.ArgumentParser | None = None):
    """Add ``campaign`` to the main parser's subparsers.

    Parameters
    ----------
    subparsers
        ``parser.add_subparsers(...)``'s result.
    design_options : argparse.ArgumentParser, optional
        The parent parser of ``--design``, ``--params``, ``--set`` (they change the
        campaign's design; for ``rerun``, ``--set`` gives the sample's values).
    """
    parents = [design_options] if design_options is not None else []
    p = subparsers.add_parser(
        "campaign", parents=parents,
        help="run a robustness campaign (Monte-Carlo over a design), report, rerun, worst",
        description="Run a robustness campaign: sample the uncertain keys of a campaign "
                    "file, run the linear analysis and the nonlinear scenario at each "
                    "sample, stream the rows to a Parquet dataset. 'campaign report DIR' "
                    "summarises a folder and writes its HTML and PDF report; "
                    "'campaign rerun FILE --sample N' re-runs one sample and writes its "
                    "histories; 'campaign worst FILE' searches the "
                    "bounds for the worst value of a metric (differential evolution). "
                    "See docs/campaigns.md.")
    p.add_argument("target", metavar="FILE.toml|report|rerun|worst",
                   help="a campaign file to run, or report / rerun / worst")
    p.add_argument("path", nargs="?", metavar="DIR|FILE.toml",
                   help="the folder (report) or the campaign file (rerun, worst)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: one per core)")
    p.add_argument("--dask", default=None, metavar="ADDRESS|local",
                   help="run on Dask: 'local' starts a LocalCluster with --workers "
                        "processes; an address (tcp://host:8786) joins a running scheduler")
    p.add_argument("--resume", action="store_true",
                   help="run only the samples not yet in --out")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default: reports/out/campaigns/<name>)")
    p.add_argument("--controller", default=None, help="rerun / worst: the controller")
    p.add_argument("--sample", type=int, default=None, metavar="N",
                   help="rerun: the sample's index in the table")
    p.add_argument("--metric", default=None, help="worst: the metric (default: [worst])")
    p.add_argument("--direction", default=None, choices=["max", "min"],
                   help="worst: search for the largest or the smallest value")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print as JSON")
    p.add_argument("--text", action="store_true",
                   help="report: print the summary only (no HTML and PDF)")
    if not parents:
        p.add_argument("--set", action="append", default=None, type=_setting,
                       metavar="KEY=VALUE")
        p.add_argument("--design", default=None, metavar="FILE")
        p.add_argument("--params", default=None, metavar="FILE")
    return p


def _setting(text: str) -> tuple[str, object]:
    """``key=value`` as the main command line reads it (the value read as TOML)."""
    from qarm_ctrl.cli import _setting as setting

    return setting(text)


def _campaign(path: str, args, *, apply_sets: bool = True):
    from qarm_ctrl.campaign.definition import load_campaign

    campaign = load_campaign(path)
    design_file = getattr(args, "design", None)
    params_file = getattr(args, "params", None)
    sets = list(getattr(args, "set", None) or []) if apply_sets else []
    if design_file or params_file or sets:
        from qarm_ctrl.design import Design
        from qarm_ctrl.params import QuadArmParams

        design = Design.from_toml(design_file) if design_file else campaign.design
        if params_file:
            design = design.replace(params=QuadArmParams.from_toml(params_file),
                                    source=params_file)
        if sets:
            design = design.replace(*[x for kv in sets for x in kv], source="--set")
        campaign = load_campaign(path, design=design)
    return campaign


def _executor(args):
    """(executor or None, closer)."""
    if args.dask is None:
        return None, lambda: None
    from dask.distributed import Client, LocalCluster

    if args.dask == "local":
        cluster = LocalCluster(n_workers=args.workers or os.cpu_count() or 1,
                               threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)

        def close():
            client.close()
            cluster.close()
    else:
        client = Client(args.dask)
        close = client.close
    from qarm_ctrl.campaign.run import warm_worker

    client.run(warm_worker)  # every worker loads the compiled simulator before the first run
    return client.get_executor(), close


def _out(campaign, args) -> Path:
    out = Path(args.out) if args.out else Path("reports/out/campaigns") / campaign.name
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} is a file; give a folder for the results")
    return out


def run(args: argparse.Namespace) -> tuple[str, int]:
    """Carry out ``qarm-ctrl campaign ...``; returns ``(text, status)``.

    Raises
    ------
    ValueError
        A mistake in the input (one line for the user).
    KeyboardInterrupt
        On Ctrl-C, after the rows finished so far are on disk and the workers are let go.
    """
    target = args.target
    if target == "report":
        return _report(args)
    if target == "rerun":
        return _rerun(args)
    if target == "worst":
        return _worst(args)
    if args.path is not None:
        raise ValueError(f"campaign {target}: unexpected {args.path!r} (a campaign file runs "
                         "alone; or use report DIR, rerun FILE, worst FILE)")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers {args.workers}: must be >= 1")
    from qarm_ctrl.campaign.run import run_campaign

    campaign = _campaign(target, args)
    out = _out(campaign, args)
    executor, close = _executor(args)
    progress = (not args.no_progress) and sys.stderr.isatty()
    try:
        result = run_campaign(campaign, executor, out=out, resume=args.resume,
                              progress=progress, workers=args.workers)
    finally:
        close()
    if args.json:
        return json.dumps(_result_json(result), indent=2, default=str), 0
    return result.summary() + f"\nresults in {out}/ (read with CampaignResult.load)", 0


def _result_json(result) -> dict[str, Any]:
    return {"out": str(result.out), "rows": result.table.num_rows, "total": result.total,
            "counts": result.counts(),
            "yields": [y.__dict__ | {"fraction": y.fraction} for y in result.yields()],
            **{key: {c: {f"linear_{'stable' if s else 'unstable'}_"
                         f"{'diverged' if d else 'held'}": v
                         for (s, d), v in cells.items()}
                     for c, cells in result.confusion(by).items()}
               for key, by in (("confusion", "poles"), ("confusion_map", "map"))}}


def _report(args) -> tuple[str, int]:
    from qarm_ctrl.campaign.result import CampaignResult

    if not args.path:
        raise ValueError("campaign report: give the campaign's folder (campaign report DIR)")
    result = CampaignResult.load(args.path)
    if args.json:
        return json.dumps(_result_json(result), indent=2, default=str), 0
    text = result.summary(n_worst=5)
    if args.text:
        return text, 0
    from qarm_ctrl.campaign.report import build_campaign_report

    html, pdf, pages = build_campaign_report(result, args.out)
    return text + f"\nreport: {html}\n        {pdf} ({pages} pages)", 0


def _rerun(args) -> tuple[str, int]:
    if not args.path:
        raise ValueError("campaign rerun: give the campaign file (campaign rerun FILE.toml "
                         "--sample N)")
    campaign = _campaign(args.path, args, apply_sets=False)
    controller = args.controller or campaign.controllers[0]
    if controller not in campaign.controllers:
        raise ValueError(f"--controller {controller!r}: the campaign runs "
                         f"{', '.join(campaign.controllers)}")
    if args.sample is not None:
        if not 0 <= args.sample < campaign.samples:
            raise ValueError(f"--sample {args.sample}: must be in 0..{campaign.samples - 1}")
        values = dict(campaign.sample_table()[args.sample])
    else:
        values = {}
    from qarm_ctrl.campaign.keys import resolve_key

    for k, v in getattr(args, "set", None) or []:
        resolve_key(k)  # an unknown key raises, naming it
        values[k] = v
    if not values:
        raise ValueError("campaign rerun: give --sample N or the values (--set KEY=VALUE)")
    from qarm_ctrl.campaign.run import simulate_sample

    r = simulate_sample(campaign, values, controller)  # as the campaign flew it (MPC too)
    out = Path(args.out) if args.out else Path("reports/out/campaigns") / campaign.name / \
        "reruns"
    stem = f"sample-{args.sample}-{controller}" if args.sample is not None else \
        f"rerun-{controller}"
    paths = r.save(out, stem=stem.replace("+", "-"))
    failed = [q.describe() for q in campaign.requirements
              if not q.passed(r.metrics.get(q.metric), r.meta.get("status", 0) == 0)]
    lines = [f"{campaign.name}: {controller}, {r.message}"]
    lines += [f"  {k} = {v!r}" for k, v in values.items() if not k.startswith("draw.")]
    lines += [f"  {m:<20} {r.metrics.get(m)!r}" for m in campaign.metrics]
    lines += [f"  requirement fails: {f}" for f in failed]
    lines += [f"  wrote {p}" for p in paths]
    status = 3 if r.meta.get("status", 0) else (1 if failed else 0)
    return "\n".join(lines), status


def _worst(args) -> tuple[str, int]:
    if not args.path:
        raise ValueError("campaign worst: give the campaign file (campaign worst FILE.toml)")
    from qarm_ctrl.campaign.worst import worst_case_search

    campaign = _campaign(args.path, args)
    executor, close = _executor(args)
    own = None
    if executor is None and (args.workers or os.cpu_count() or 1) > 1:
        from qarm_ctrl.campaign.run import _default_executor

        own = executor = _default_executor(args.workers)
    try:
        w = worst_case_search(campaign, args.metric, direction=args.direction,
                              controller=args.controller, executor=executor)
    finally:
        if own is not None:
            own.shutdown(wait=False, cancel_futures=True)
        close()
    if args.json:
        return json.dumps({"metric": w.metric, "direction": w.direction, "value": w.value,
                           "diverged": w.diverged, "values": w.values,
                           "command": w.command, "evaluations": w.evaluations},
                          indent=2, default=str), 0
    return w.summary(), 0


def main(argv=None) -> int:
    """``python -m qarm_ctrl.campaign ...`` (the same as ``qarm-ctrl campaign ...``)."""
    parser = argparse.ArgumentParser(prog="python -m qarm_ctrl.campaign")
    sub = parser.add_subparsers(dest="command")
    add_parser(sub)
    args = parser.parse_args(["campaign", *(sys.argv[1:] if argv is None else argv)])
    try:
        text, status = run(args)
    except ValueError as exc:
        print(f"qarm-ctrl campaign: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\nqarm-ctrl campaign: interrupted; the rows finished so far are on disk "
              "(--resume runs the rest)", file=sys.stderr)
        return 130
    print(text)
    return status
