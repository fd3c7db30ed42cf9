"""Running a campaign: one pure task per (sample, controller), any Executor, rows to Parquet.

:func:`evaluate_sample` is the task: a pure function of the campaign, the sample's index,
the controller and the sample's values, returning one row (a dict).  :func:`run_campaign`
submits the tasks to any :class:`concurrent.futures.Executor` -- a process pool by
default (one worker per core), or Dask's ``Client(...).get_executor()`` -- and streams
the rows, as they finish, to a Parquet dataset of part files in the output folder (each
part written to a temporary name and renamed, so a part on disk is always whole).  The
schema's metadata holds the campaign file, the design file, the seed, the fingerprint
and the package versions.  ``resume=True`` runs only the (sample, controller) pairs not
on disk yet; the table then equals an uninterrupted run's.

Rows are bit-identical whatever the executor, the number of workers and the order the
runs finish in, except the two wall-time columns ``wall_linear_s`` and ``wall_sim_s``
(:data:`TIMING_COLUMNS`), which measure.
"""

from __future__ import annotations

import json
import math
import os
import time
import uuid
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from pathlib import Path
from typing import Any

from qarm_ctrl.campaign.definition import Campaign
from qarm_ctrl.campaign.linear import (
    LinearLoops,
    MapVerdicts,
    linear_columns,
    linear_prediction,
)

__all__ = ["run_campaign", "evaluate_sample", "schema", "TIMING_COLUMNS", "MPC_COLUMNS",
           "MPC_TIMING_COLUMNS", "CampaignStopped", "warm_worker", "simulate_sample"]

#: Columns that measure wall time (they differ between runs; every other column does not).
TIMING_COLUMNS = ("wall_linear_s", "wall_sim_s")
#: The MPC's counters of a run (a campaign with ``"mpc"`` among its controllers; None on
#: the PID's rows): steps, QP solves, soft (tilt slack used), fallback, tilt and rotor
#: limits active (docs/mpc.md §4).
MPC_COLUMNS = ("mpc_steps", "mpc_qp_solves", "mpc_soft", "mpc_fallback", "mpc_tilt_active",
               "mpc_rotor_active")
#: The MPC's solve times per step [s] (median, 99th percentile, worst): wall time, so they
#: differ between runs as :data:`TIMING_COLUMNS` do.
MPC_TIMING_COLUMNS = ("mpc_solve_median_s", "mpc_solve_p99_s", "mpc_solve_max_s")
_PART_PREFIX = "part-"
_MANIFEST = "campaign.json"


class CampaignStopped(Exception):
    """Raised inside :func:`run_campaign` by ``stop_after`` (an interruption on purpose)."""


# -- the row -------------------------------------------------------------------------------

def _key_kind(campaign: Campaign, key: str) -> str:
    """The Parquet type of a key's column: float64, int64, bool, string or json."""
    q = next(q for q in campaign.uncertain if key in q.keys)
    nominal = campaign.nominal_values()[key]
    d = q.distribution
    if isinstance(nominal, list):
        return "json"
    if d.kind != "choice" or d.relative != "absolute":
        return "float64"
    values = d.parameters["values"]
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int64"
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return "float64"
    if all(isinstance(v, str) for v in values):
        return "string"
    return "json"


def _draw_columns(campaign: Campaign) -> list[str]:
    return [f"draw.{q.name}" for q in campaign.uncertain
            if q.distribution.relative != "absolute" or q.keys != (q.name,)]


def columns(campaign: Campaign) -> list[tuple[str, str]]:
    """Every column of the table and its type, in order."""
    cols = [("sample", "int64"), ("controller", "string"), ("status", "string"),
            ("error", "string"), ("attempts", "int64"), ("sample_seed", "int64")]
    cols += [(k, _key_kind(campaign, k)) for k in campaign.keys()]
    cols += [(c, "float64" if next(q for q in campaign.uncertain
                                   if c == f"draw.{q.name}").distribution.numeric
              else "json") for c in _draw_columns(campaign)]
    if campaign.linear_enabled:
        cols += linear_columns(campaign.linear_points)
    cols += [(m, "float64") for m in campaign.metrics]
    cols += [("completed", "bool"), ("diverged", "bool"), ("diverged_at", "float64"),
             ("sim_status", "int64"), ("message", "string")]
    cols += [(f"ok_{r.metric}", "bool") for r in campaign.requirements]
    cols += [("passed", "bool")]
    cols += [(c, "float64") for c in TIMING_COLUMNS]
    if "mpc" in campaign.controllers:
        cols += [(c, "int64") for c in MPC_COLUMNS]
        cols += [(c, "float64") for c in MPC_TIMING_COLUMNS]
    return cols


class _Prepared:
    """What every sample of one campaign shares, built once per process: the columns and
    their types, the per-sample seeds, the nominal context of each controller, the
    robustness maps and the linear loops' wirings."""

    def __init__(self, campaign: Campaign) -> None:
        self.columns = columns(campaign)
        self.kinds = dict(self.columns)
        self.draw_columns = _draw_columns(campaign)
        self.seeds = campaign.sample_seeds()
        self._campaign = campaign
        self._contexts: dict[str, Any] = {}
        self._mpcs: dict[Any, Any] = {}
        self.maps = MapVerdicts()
        self.loops = LinearLoops()
        for c in campaign.controllers:  # the nominal structure's map is read from a grid
            if "dob" in c:
                self.maps.use_grid_for(self.nominal_context(c).design,
                                       campaign.simulate.get("sample_time"),
                                       bool(campaign.simulate.get("computation_delay")))

    def nominal_context(self, controller: str):
        if controller not in self._contexts:
            self._contexts[controller] = self._campaign.nominal_context(controller)
        return self._contexts[controller]

    def mpc_for(self, design, options: Mapping[str, Any]):
        """The MPC of a sample (``controller = "mpc"``), reset: its settings are the
        sample's ``[mpc]`` table (and ``simulate.sample_time`` when given), its
        prediction model the nominal design's vehicle when the campaign pins the nominal
        model (``nominal_model = "pinned"``: the sampled vehicle is a wrong model for
        it, as for the observer), else the sample's.  One per process and settings
        (building one solves a DARE and sets up OSQP)."""
        camp = self._campaign
        if camp.nominal_model == "pinned":
            model = design.replace(params=self.nominal_context("mpc").design.params,
                                   source="campaign")
        else:
            model = design
        if options.get("sample_time") is not None:
            model = model.replace(**{"mpc.sample_time": float(options["sample_time"])},
                                  source="campaign")
        key = (model.mpc, model.params, model.gains, model.config)
        mpc = self._mpcs.get(key)
        if mpc is None:
            if len(self._mpcs) >= 8:
                self._mpcs.pop(next(iter(self._mpcs)))
            mpc = self._mpcs[key] = model.mpc_controller()
        mpc.reset()
        return mpc

    def empty_row(self, index: int, controller: str) -> dict[str, Any]:
        row: dict[str, Any] = dict.fromkeys(self.kinds)
        row.update(sample=int(index), controller=controller, attempts=1,
                   sample_seed=self.seeds[index] if 0 <= index < len(self.seeds) else None)
        return row


_PREPARED: dict[str, _Prepared] = {}
_PREPARED_KEEP = 4


def _prepared(campaign: Campaign) -> _Prepared:
    """This process's :class:`_Prepared` of a campaign, keyed by its fingerprint (a
    worker of a process pool or of Dask receives a fresh copy of the campaign with each
    task; the fingerprint travels with it).  The few most recent campaigns are kept."""
    key = campaign.fingerprint()
    prep = _PREPARED.get(key)
    if prep is None:
        prep = _Prepared(campaign)
        while len(_PREPARED) >= _PREPARED_KEEP:
            _PREPARED.pop(next(iter(_PREPARED)))
        _PREPARED[key] = prep
    return prep


def _jsonish(value: Any, kind: str) -> Any:
    if value is None:
        return None
    if kind == "json":
        return json.dumps(value)
    if kind == "float64":
        return float(value)
    return value


def evaluate_sample(campaign: Campaign, index: int, controller: str,
                    values: Mapping[str, Any]) -> dict[str, Any]:
    """One sample, one controller: the linear prediction and the nonlinear outcome.

    A pure function of its arguments (safe to run anywhere, in any order).  A value the
    design or the scenario rejects gives ``status = "invalid"`` (not a vehicle: left out
    of the yields); an exception in the analysis or the simulation gives
    ``status = "failed"``; both with the error.  A run that diverged (or spent its step
    budget) is ``"ok"`` with ``completed = False`` and fails every requirement.

    Parameters
    ----------
    campaign : Campaign
    index : int
        The sample's index in the table (0-based).
    controller : str
    values : mapping
        Key -> value of this sample (:meth:`Campaign.sample_table`).

    Returns
    -------
    dict
        One row: every column of :func:`columns`.
    """
    prep = _prepared(campaign)
    row = prep.empty_row(index, controller)
    kinds = prep.kinds
    for k in campaign.keys():
        row[k] = _jsonish(values.get(k), kinds[k])
    for k in prep.draw_columns:
        row[k] = _jsonish(values.get(k), kinds[k])
    try:
        ctx = campaign.context(values, controller, nominal=prep.nominal_context(controller))
    except (ValueError, TypeError) as exc:
        row.update(status="invalid", error=f"{type(exc).__name__}: {exc}")
        return row
    stage = "linear analysis"
    try:
        if controller == "mpc":
            stage = "MPC set-up"
            mpc = prep.mpc_for(ctx.design, ctx.options)
            stage = "linear analysis"
        if campaign.linear_enabled:
            t0 = time.perf_counter()
            if controller == "mpc":
                from qarm_ctrl.mpc.analysis import campaign_prediction

                row.update(campaign_prediction(
                    mpc, ctx.design.params, campaign.linear_q1, campaign.linear_points,
                    ctx.design.requirements,
                    delay=bool(ctx.options.get("computation_delay"))))
            else:
                row.update(linear_prediction(
                    ctx.design, campaign.linear_q1, campaign.linear_points,
                    sample_time=ctx.options.get("sample_time"),
                    computation_delay=bool(ctx.options.get("computation_delay")),
                    maps=prep.maps, loops=prep.loops))
            row["wall_linear_s"] = time.perf_counter() - t0
        stage = "simulation"
        t0 = time.perf_counter()
        if controller == "mpc":
            r = _simulate_mpc(ctx, mpc)
            st = r.meta["mpc"]
            row.update({c: int(st[c.removeprefix("mpc_")]) for c in MPC_COLUMNS})
            row.update(mpc_solve_median_s=st["solve_time_median_s"],
                       mpc_solve_p99_s=st["solve_time_p99_s"],
                       mpc_solve_max_s=st["solve_time_max_s"])
        else:
            r = ctx.design.simulate(ctx.scenario, **dict(ctx.options))
        row["wall_sim_s"] = time.perf_counter() - t0
    except Exception as exc:  # noqa: BLE001 - recorded in the row, the campaign goes on
        row.update(status="failed", error=f"{stage}: {type(exc).__name__}: {exc}")
        return row
    status = int(r.meta.get("status", 1 if r.diverged else 0))
    completed = status == 0
    row.update(completed=completed, diverged=bool(r.diverged),
               diverged_at=None if r.diverged_at is None else float(r.diverged_at),
               sim_status=status, message=r.message)
    for m in campaign.metrics:
        v = r.metrics.get(m)
        row[m] = None if v is None else float(v)
    for req in campaign.requirements:
        row[f"ok_{req.metric}"] = req.passed(row[req.metric], completed)
    row["passed"] = all(row[f"ok_{req.metric}"] for req in campaign.requirements) \
        if campaign.requirements else completed
    row["status"] = "ok"
    return row


def _simulate_mpc(ctx, mpc):
    from qarm_ctrl.mpc.simulate import simulate_mpc

    opts = {k: v for k, v in ctx.options.items() if k != "sample_time"}  # the MPC's own
    return simulate_mpc(ctx.scenario, mpc, design=ctx.design, **opts)


def simulate_sample(campaign: Campaign, values: Mapping[str, Any], controller: str):
    """The nonlinear run of one sample as :func:`evaluate_sample` flies it (the MPC with
    the campaign's prediction model), for ``qarm-ctrl campaign rerun``.

    Parameters
    ----------
    campaign : Campaign
    values : mapping
        Key -> value of the sample.
    controller : str

    Returns
    -------
    SimulationResult
    """
    ctx = campaign.context(values, controller)
    if controller == "mpc":
        return _simulate_mpc(ctx, _prepared(campaign).mpc_for(ctx.design, ctx.options))
    return ctx.design.simulate(ctx.scenario, **dict(ctx.options))


def _check_row(row: dict[str, Any], campaign: Campaign) -> dict[str, Any]:
    """A completed run with a NaN metric is a failed sample, not a result."""
    if row.get("status") == "ok" and row.get("completed"):
        bad = [m for m in campaign.metrics
               if row.get(m) is None or (isinstance(row[m], float) and math.isnan(row[m]))]
        if bad:
            row = dict(row, status="failed", error=f"metric {bad[0]!r} is NaN on a "
                                                    "completed run")
    return row


def _failed_row(campaign: Campaign, index: int, controller: str, values, error: str,
                attempts: int) -> dict[str, Any]:
    prep = _prepared(campaign)
    kinds = prep.kinds
    row = prep.empty_row(index, controller)
    row.update(status="failed", error=error, attempts=attempts)
    for k in list(campaign.keys()) + prep.draw_columns:
        row[k] = _jsonish(values.get(k), kinds[k])
    return row


# -- Parquet --------------------------------------------------------------------------------

def _versions() -> dict[str, str]:
    from importlib import metadata

    out = {}
    for pkg in ("qarm-ctrl", "numpy", "scipy", "control", "numba", "pyarrow", "pandas",
                "dask", "distributed"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    import platform

    out["python"] = platform.python_version()
    return out


def schema(campaign: Campaign):
    """The pyarrow schema of the table, its metadata holding what produced it."""
    import pyarrow as pa

    types = {"float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_(),
             "string": pa.string(), "json": pa.string()}
    fields = [pa.field(name, types[kind]) for name, kind in columns(campaign)]
    meta = {"qarm_ctrl.campaign": campaign.text, "qarm_ctrl.design": campaign.design_text,
            "qarm_ctrl.scenario": json.dumps(campaign.scenario.to_dict()),
            "qarm_ctrl.seed": str(campaign.seed), "qarm_ctrl.fingerprint": campaign.fingerprint(),
            "qarm_ctrl.definition": json.dumps(campaign.to_dict(), default=str),
            "qarm_ctrl.versions": json.dumps(_versions()),
            "qarm_ctrl.columns": json.dumps(dict(columns(campaign)))}
    return pa.schema(fields, metadata=meta)


def _write_part(out: Path, rows: list[dict[str, Any]], sch) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(rows, schema=sch)
    name = f"{_PART_PREFIX}{time.time_ns():020d}-{uuid.uuid4().hex[:8]}.parquet"
    tmp = out / f".{name}.tmp"
    pq.write_table(table, tmp)
    os.replace(tmp, out / name)
    return out / name


def read_rows(out: str | Path):
    """Every row on disk in ``out`` as a pyarrow Table (parts concatenated, sorted by
    sample and controller; None if there are none)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out)
    parts = sorted(out.glob(f"{_PART_PREFIX}*.parquet"))
    if not parts:
        return None
    tables = [pq.read_table(p) for p in parts]
    table = pa.concat_tables(tables, promote_options="none")
    return table.sort_by([("sample", "ascending"), ("controller", "ascending")])


def _prepare_out(campaign: Campaign, out: Path, resume: bool) -> set[tuple[int, str]]:
    out.mkdir(parents=True, exist_ok=True)
    for tmp in out.glob(f".{_PART_PREFIX}*.tmp"):  # a part killed while being written
        tmp.unlink(missing_ok=True)
    manifest = out / _MANIFEST
    done: set[tuple[int, str]] = set()
    existing = list(out.glob(f"{_PART_PREFIX}*.parquet"))
    if existing or manifest.exists():
        if not resume:
            raise ValueError(f"{out} already holds campaign results; resume them "
                             "(--resume) or choose another --out")
        if manifest.exists():
            info = json.loads(manifest.read_text(encoding="utf-8"))
            if info.get("fingerprint") != campaign.fingerprint():
                raise ValueError(f"{out} holds the results of another campaign "
                                 f"({info.get('name')!r}, a different definition, design or "
                                 "scenario); give another --out")
        table = read_rows(out)
        if table is not None:
            done = set(zip(table.column("sample").to_pylist(),
                           table.column("controller").to_pylist(), strict=True))
    tmp = out / f".{_MANIFEST}.tmp"
    tmp.write_text(json.dumps({"name": campaign.name, "fingerprint": campaign.fingerprint(),
                               "definition": campaign.to_dict(), "versions": _versions(),
                               "campaign_file": campaign.text,
                               "design_file": campaign.design_text}, indent=1, default=str),
                   encoding="utf-8")
    os.replace(tmp, manifest)
    (out / "campaign.toml").write_text(campaign.text, encoding="utf-8")
    (out / "design.toml").write_text(campaign.design_text, encoding="utf-8")
    return done


# -- the run --------------------------------------------------------------------------------

def _default_executor(workers: int | None):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    n = workers or os.cpu_count() or 1
    # Workers fork from a fork server that imported the simulator and loaded its compiled
    # code once (qarm_ctrl/campaign/_warm.py): a clean process holding no thread or
    # progress bar of ours, warm from the start, and cheap to replace after a crash.
    # Where there is no fork server (Windows, macOS spawn-only builds): spawn.
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["qarm_ctrl.campaign._warm"])
    else:  # pragma: no cover
        ctx = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(max_workers=n, mp_context=ctx)


def warm_worker() -> None:
    """Load the simulator's compiled code in this process (a worker's first task would
    otherwise spend seconds on it).  For Dask: ``client.run(warm_worker)`` warms every
    worker; the default process pool's workers fork from a warm fork server."""
    import qarm_ctrl.campaign._warm  # noqa: F401 - its import does the work


def _progress_callable(progress, total: int, already: int, label: str):
    if progress is None or progress is False:
        return None, None
    if callable(progress):
        return progress, None
    from tqdm import tqdm

    bar = tqdm(total=total, initial=already, desc=label, unit="run", dynamic_ncols=True,
               smoothing=0.1)

    def update(done: int, failed: int, total_: int) -> None:
        bar.n = done
        bar.set_postfix(failed=failed, refresh=False)
        bar.refresh()

    return update, bar


def run_campaign(campaign: Campaign, executor: Executor | None = None, out: str | Path = ...,
                 *, resume: bool = False, progress: Any = None, workers: int | None = None,
                 flush_rows: int = 32, flush_seconds: float = 2.0,
                 stop_after: int | None = None,
                 task: Callable[..., dict[str, Any]] | None = None):
    """Run every (sample, controller) of a campaign and stream the rows to Parquet.

    Parameters
    ----------
    campaign : Campaign
        From :func:`~qarm_ctrl.campaign.load_campaign`.
    executor : concurrent.futures.Executor, optional
        Where the tasks run: any Executor (``ProcessPoolExecutor``,
        ``dask.distributed.Client(...).get_executor()``).  Default: a process pool with
        ``workers`` processes (one per core), shut down at the end.  A given executor is
        left running.
    out : str or Path
        The output folder: ``part-*.parquet`` (the rows), ``campaign.json`` (what
        produced them), ``campaign.toml`` and ``design.toml``.
    resume : bool
        Run only the pairs not on disk; without it a folder that holds results is an
        error.
    progress : bool or callable(done, failed, total), optional
        True: a tqdm bar (done, failed, rate, ETA) on stderr.
    workers : int, optional
        Processes of the default pool.
    flush_rows, flush_seconds : int, float
        A part file is written when this many rows wait or this long has passed.
    stop_after : int, optional
        Stop (as an interruption would) once this many rows are on disk in this call;
        the result then has ``complete = False``.
    task : callable, optional
        Replaces :func:`evaluate_sample` (same signature; a module-level function, so it
        pickles): for tests and extensions.

    Returns
    -------
    CampaignResult

    Notes
    -----
    A task that raises (rather than returning a failed row) or whose worker dies
    (``BrokenProcessPool``, Dask's ``KilledWorker``) is retried once, alone in a fresh
    pool where the pool is ours, then recorded as failed.  On ``KeyboardInterrupt`` the
    rows finished so far are written, the pool is shut down without waiting for running
    tasks, and the interrupt is raised again.
    """
    from concurrent.futures.process import BrokenProcessPool

    from qarm_ctrl.campaign.result import CampaignResult

    if out is ...:
        raise TypeError("run_campaign() needs out=: the folder of the Parquet dataset")
    out = Path(out)
    task = task or evaluate_sample
    done_pairs = _prepare_out(campaign, out, resume)
    sch = schema(campaign)
    table = campaign.sample_table()
    todo = [(i, c) for i in range(campaign.samples) for c in campaign.controllers
            if (i, c) not in done_pairs]
    total = campaign.samples * len(campaign.controllers)
    own = executor is None
    if own:
        executor = _default_executor(workers)
    report, bar = _progress_callable(progress, total, total - len(todo),
                                     f"{campaign.name}")
    buffer: list[dict[str, Any]] = []
    n_done, n_failed = total - len(todo), 0
    written = 0
    last_flush = time.monotonic()
    retries: list[tuple[int, str, str]] = []

    def flush() -> None:
        nonlocal buffer, last_flush, written
        if buffer:
            _write_part(out, buffer, sch)
            written += len(buffer)
            buffer = []
        last_flush = time.monotonic()

    def accept(row: dict[str, Any]) -> None:
        nonlocal n_done, n_failed
        row = _check_row(row, campaign)
        buffer.append(row)
        n_done += 1
        n_failed += row["status"] != "ok"
        if len(buffer) >= flush_rows or time.monotonic() - last_flush >= flush_seconds:
            flush()
        if report:
            report(n_done, n_failed, total)
        if stop_after is not None and written + len(buffer) >= stop_after:
            flush()
            raise CampaignStopped

    # Submit in a window so an interruption leaves little queued work behind.
    window = max(4, 4 * (workers or os.cpu_count() or 1))
    pending: dict[Future, tuple[int, str]] = {}
    queue = list(todo)
    stopped = False
    try:
        try:
            while queue or pending:
                while queue and len(pending) < window:
                    i, c = queue.pop(0)
                    try:
                        f = executor.submit(task, campaign, i, c, table[i])
                    except BrokenProcessPool as exc:
                        if not own:
                            raise
                        executor.shutdown(wait=False, cancel_futures=True)
                        executor = _default_executor(workers)
                        retries.append((i, c, f"{type(exc).__name__}: {exc}"))
                        continue
                    pending[f] = (i, c)
                finished, _ = wait(list(pending), timeout=1.0, return_when=FIRST_COMPLETED)
                broken = False
                for f in finished:
                    i, c = pending.pop(f)
                    exc = f.exception()
                    if exc is None:
                        accept(f.result())
                    else:
                        broken = broken or isinstance(exc, BrokenProcessPool)
                        retries.append((i, c, f"{type(exc).__name__}: {exc}"))
                if broken and own:  # every task in flight failed with the pool: retry later
                    for i, c in pending.values():
                        retries.append((i, c, "BrokenProcessPool: a worker died"))
                    pending.clear()
                    executor.shutdown(wait=False, cancel_futures=True)
                    executor = _default_executor(workers)
                if not finished and time.monotonic() - last_flush >= flush_seconds:
                    flush()
            # Retries: each alone, so a sample that kills its worker cannot take others.
            for i, c, first in retries:
                try:
                    row = executor.submit(task, campaign, i, c, table[i]).result()
                    row = dict(row, attempts=2)
                except Exception as exc:  # noqa: BLE001 - recorded, the campaign goes on
                    row = _failed_row(campaign, i, c, table[i],
                                      f"{first}; retried: {type(exc).__name__}: {exc}", 2)
                    if isinstance(exc, BrokenProcessPool) and own:
                        executor.shutdown(wait=False, cancel_futures=True)
                        executor = _default_executor(workers)
                accept(row)
            flush()
        except CampaignStopped:
            stopped = True
    except BaseException:
        # Ctrl-C (or any error of ours): keep what finished, drop what did not.
        try:
            flush()
        finally:
            if own:
                executor.shutdown(wait=False, cancel_futures=True)
            if bar is not None:
                bar.close()
        raise
    if own:
        executor.shutdown(wait=not stopped, cancel_futures=True)
    else:
        for f in pending:
            f.cancel()
    if bar is not None:
        bar.close()
    return CampaignResult.load(out, campaign=campaign)
