"""Robustness campaigns: the definition, the sampling, the runs on real executors, the
Parquet dataset, resume, failures, the yields and the worst-case search."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from qarm_ctrl.campaign import CampaignResult, load_campaign, run_campaign, wilson_interval
from qarm_ctrl.campaign.run import TIMING_COLUMNS, evaluate_sample, read_rows
from qarm_ctrl.campaign.sampling import Distribution, unit_table

ROOT = Path(__file__).resolve().parent.parent
CI = ROOT / "campaigns" / "ci.toml"

# A campaign of short runs for the machinery: 2 s of the torque step, no linear analysis.
QUICK = """
name = "quick"
design = "paper-hover"
scenario = "torque-step"
controllers = ["dob"]
samples = 5
seed = 7
plan = "random"
metrics = ["rms_x_error", "max_abs_pitch_deg"]
[simulate]
duration = 2.0
[linear]
enabled = false
[uncertain."params.m_2"]
distribution = "uniform"
low = 0.0
high = 0.2
relative = "offset"
[uncertain."disturbance.torque[1]"]
distribution = "normal"
mean = 0.01
std = 0.002
[requirements]
max_abs_pitch_deg = { max = 0.5 }
"""


def quick(**replace: str):
    text = QUICK
    for old, new in replace.items():
        text = text.replace(old, new)
    return load_campaign(text=text, source="quick.toml")


def canonical(result_or_table) -> list[dict]:
    """Rows without the wall-time columns, floats as their exact hex form."""
    table = getattr(result_or_table, "table", result_or_table)
    rows = table.drop_columns(list(TIMING_COLUMNS)).to_pylist()
    return [{k: (v.hex() if isinstance(v, float) else v) for k, v in r.items()} for r in rows]


# -- the definition ---------------------------------------------------------------------------

@pytest.mark.parametrize("change, key", [
    (("samples = 5", "samples = 0"), "samples"),
    (("samples = 5", "samples = -3"), "samples"),
    (("plan = \"random\"", "plan = \"grid\""), "plan"),
    (("std = 0.002", "std = -0.002"), "uncertain.disturbance.torque[1].std"),
    (("low = 0.0\nhigh = 0.2", "low = 0.2\nhigh = 0.2"), "uncertain.params.m_2"),
    (("distribution = \"uniform\"", "distribution = \"gaussian\""),
     "uncertain.params.m_2.distribution"),
    (("[uncertain.\"params.m_2\"]", "[uncertain.\"params.m_22\"]"), "params.m_22"),
    (("max_abs_pitch_deg = { max", "max_pitch = { max"), "requirements.max_pitch"),
    (("enabled = false", "enabeld = false"), "linear.enabeld"),
    (("duration = 2.0", "durration = 2.0"), "simulate.durration"),
    (("seed = 7", "seed = 7\nsamlpes = 3"), "samlpes"),
    (("controllers = [\"dob\"]", "controllers = [\"pid\"]"), "controllers"),
])
def test_bad_definition_names_the_key(change, key):
    with pytest.raises(ValueError) as err:
        quick(**{change[0]: change[1]})
    msg = str(err.value)
    assert msg.startswith("quick.toml: ") and key in msg, msg
    assert "\n" not in msg


def test_bad_distributions_each_one_error():
    cases = {
        'distribution = "log_uniform"\nlow = 0.0\nhigh = 1.0': "0 < low < high",
        'distribution = "truncated_normal"\nmean = 0.0\nstd = 1.0\nlow = 40.0\nhigh = 50.0':
            "holds no probability",
        'distribution = "choice"\nvalues = []': "non-empty list",
        'distribution = "choice"\nvalues = [1, 2]\nweights = [1, -1]': "weights",
        'distribution = "uniform"\nlow = 0.0': "needs 'high'",
        'distribution = "uniform"\nlow = 0.0\nhigh = 1.0\nmean = 3.0': "unknown key 'mean'",
        'distribution = "uniform"\nlow = 0.0\nhigh = 1.0\nrelative = "ratio"': "relative",
    }
    for body, words in cases.items():
        text = f'design = "paper-hover"\nscenario = "torque-step"\nsamples = 2\n' \
               f'[uncertain."params.m_2"]\n{body}\n'
        with pytest.raises(ValueError, match="uncertain.params.m_2") as err:
            load_campaign(text=text)
        assert words in str(err.value), str(err.value)


def test_shipped_campaigns_load():
    for path in sorted((ROOT / "campaigns").glob("*.toml")):
        c = load_campaign(path)
        assert c.samples >= 1 and c.uncertain, path


# -- sampling ---------------------------------------------------------------------------------

def test_table_is_made_from_the_seed_alone():
    a, b = quick().sample_table(), quick().sample_table()
    assert a == b
    assert quick(**{"seed = 7": "seed = 8"}).sample_table() != a


def test_plans_lhs_stratifies_and_sobol_is_balanced():
    n, d = 16, 3
    lhs = unit_table("lhs", n, d, 1)
    for j in range(d):  # one point in each of the n strata of every column
        assert sorted(np.floor(lhs[:, j] * n).astype(int)) == list(range(n))
    sob = unit_table("sobol", n, d, 1)
    for j in range(d):  # a scrambled Sobol set of 2^m points is also stratified
        assert sorted(np.floor(sob[:, j] * n).astype(int)) == list(range(n))
    rnd = unit_table("random", n, d, 1)
    assert not np.array_equal(rnd, lhs) and rnd.min() >= 0 and rnd.max() < 1


def test_distributions_against_their_definitions():
    u = unit_table("random", 20000, 1, 3)[:, 0]
    norm = np.array(Distribution.from_dict({"distribution": "normal", "mean": 2.0,
                                            "std": 0.5}, "x").ppf(u))
    assert abs(norm.mean() - 2.0) < 0.02 and abs(norm.std() - 0.5) < 0.02
    tn = np.array(Distribution.from_dict({"distribution": "truncated_normal", "mean": 0.0,
                                          "std": 1.0, "low": 0.0, "high": 1.0}, "x").ppf(u))
    assert tn.min() >= 0.0 and tn.max() <= 1.0
    # mean of the standard normal truncated to [0, 1]: (phi(0) - phi(1)) / (Phi(1) - 1/2)
    phi = lambda x: math.exp(-x * x / 2) / math.sqrt(2 * math.pi)  # noqa: E731
    expected = (phi(0) - phi(1)) / (0.5 * math.erf(1 / math.sqrt(2)))
    assert abs(tn.mean() - expected) < 0.01
    lu = np.array(Distribution.from_dict({"distribution": "log_uniform", "low": 1e-3,
                                          "high": 1e-1}, "x").ppf(u))
    assert abs(np.median(lu) - 1e-2) < 1e-3  # the geometric mean of the bounds
    ch = Distribution.from_dict({"distribution": "choice", "values": ["a", "b"],
                                 "weights": [3, 1]}, "x").ppf(u)
    assert abs(ch.count("a") / len(ch) - 0.75) < 0.02


def test_relative_values_and_component_keys():
    c = quick()
    for row in c.sample_table():
        assert 0.22 <= row["params.m_2"] <= 0.42  # Table 2's 0.22 kg + U(0, 0.2)
        assert row["draw.params.m_2"] == pytest.approx(row["params.m_2"] - 0.22, abs=1e-15)
    ctx = c.context(c.sample_table()[0], "dob")
    assert ctx.scenario.torque_disturbance[1] == c.sample_table()[0]["disturbance.torque[1]"]
    assert ctx.scenario.torque_disturbance[0] == 0.0  # the other components stay nominal


def test_observer_nominal_model_is_pinned_when_inertias_vary():
    c = load_campaign(CI)
    row = c.sample_table()[0]
    ctx = c.context(row, "dob")
    nominal = c.design.params
    assert ctx.design.params.I_y == row["params.I_y"] != nominal.I_y
    assert ctx.design.config.nominal_inertia == (nominal.I_x, nominal.I_y, nominal.I_z)


# -- yields -----------------------------------------------------------------------------------

def test_wilson_interval_closed_forms():
    z2 = 1.959963984540054 ** 2
    assert wilson_interval(0, 10) == pytest.approx((0.0, z2 / (10 + z2)))  # k = 0: z^2/(n+z^2)
    assert wilson_interval(10, 10) == pytest.approx((10 / (10 + z2), 1.0))
    lo, hi = wilson_interval(50, 100)
    assert (lo + hi) / 2 == pytest.approx(0.5) and hi - lo == pytest.approx(0.1924, abs=1e-4)


# -- runs, failures, resume -------------------------------------------------------------------

def test_run_writes_parquet_with_metadata_and_judges(tmp_path):
    c = quick()
    with ThreadPoolExecutor(1) as ex:
        r = run_campaign(c, ex, out=tmp_path)
    assert r.complete and r.table.num_rows == 5
    meta = pq.read_schema(next(tmp_path.glob("part-*.parquet"))).metadata
    assert meta[b"qarm_ctrl.seed"] == b"7"
    assert b"torque-step" in meta[b"qarm_ctrl.campaign"]
    assert b"[params]" in meta[b"qarm_ctrl.design"]
    assert "numpy" in json.loads(meta[b"qarm_ctrl.versions"])
    df = r.to_pandas()
    assert (df["status"] == "ok").all() and not df["diverged"].any()
    # the verdict is the bound applied to the metric, row by row
    assert (df["ok_max_abs_pitch_deg"] == (df["max_abs_pitch_deg"] <= 0.5)).all()
    y = next(y for y in r.yields() if y.requirement == "all")
    assert y.passed == int(df["passed"].sum()) and y.n == 5
    # the folder without the campaign object gives the same result
    again = CampaignResult.load(tmp_path)
    assert canonical(again) == canonical(r)
    with pytest.raises(ValueError, match="already holds campaign results"):
        run_campaign(c, out=tmp_path)


def test_worker_cache_is_keyed_by_the_campaign_a_pickled_copy_carries():
    import pickle

    from qarm_ctrl.campaign import run as run_module

    run_module._PREPARED.clear()
    a = quick(**{"duration = 2.0": "duration = 0.2"})
    b = quick(**{"duration = 2.0": "duration = 0.2", "seed = 7": "seed = 8"})
    copy = pickle.loads(pickle.dumps(a))   # what a worker receives with each task
    assert copy.__dict__["_fingerprint"] == a.fingerprint() != b.fingerprint()
    ra = evaluate_sample(copy, 3, "dob", a.sample_table()[3])
    rb = evaluate_sample(b, 3, "dob", b.sample_table()[3])
    # each campaign its own seeds, whatever ran before in this process
    assert ra["sample_seed"] == a.sample_seeds()[3] != rb["sample_seed"] == b.sample_seeds()[3]
    assert len(run_module._PREPARED) == 2
    # a warm cache gives the row a cold one gives
    warm = evaluate_sample(a, 3, "dob", a.sample_table()[3])
    run_module._PREPARED.clear()
    cold = evaluate_sample(a, 3, "dob", a.sample_table()[3])
    strip = lambda r: {k: v for k, v in r.items() if k not in TIMING_COLUMNS}  # noqa: E731
    assert strip(warm) == strip(cold) == strip(ra)


def test_resume_after_a_stop_gives_the_uninterrupted_table(tmp_path):
    c = quick(**{"samples = 5": "samples = 6"})
    with ThreadPoolExecutor(1) as ex:
        full = run_campaign(c, ex, out=tmp_path / "full")
        part = run_campaign(c, ex, out=tmp_path / "cut", stop_after=2, flush_rows=1)
        assert not part.complete and part.table.num_rows == 2
        assert len(part.missing()) == 4
        seen = []
        resumed = run_campaign(c, ex, out=tmp_path / "cut", resume=True,
                               progress=lambda d, f, t: seen.append(d))
    assert seen == [3, 4, 5, 6]  # only the missing four ran
    assert canonical(resumed) == canonical(full)
    other = quick(**{"seed = 7": "seed = 9"})
    with pytest.raises(ValueError, match="another campaign"):
        run_campaign(other, out=tmp_path / "cut", resume=True)


def test_invalid_sample_is_recorded_and_the_campaign_goes_on(tmp_path):
    # I_y scaled to 0.3: I_x + I_y < I_z, not a rigid body (triangle inequality)
    c = quick(**{'[requirements]': '[uncertain."params.I_y"]\ndistribution = "choice"\n'
                                   'values = [0.07, 0.021]\n[requirements]'})
    with ThreadPoolExecutor(1) as ex:
        r = run_campaign(c, ex, out=tmp_path)
    df = r.to_pandas()
    bad = df[df["params.I_y"] == 0.021]
    assert len(bad) > 0 and (bad["status"] == "invalid").all()
    assert bad["error"].str.contains("triangle").all()
    good = df[df["params.I_y"] == 0.07]
    assert (good["status"] == "ok").all()
    assert r.counts()["dob"]["invalid"] == len(bad)
    assert next(y for y in r.yields() if y.requirement == "all").n == len(good)


def raising_task(campaign, index, controller, values):
    if index == 1:
        raise RuntimeError("boom at sample 1")
    return evaluate_sample(campaign, index, controller, values)


def nan_task(campaign, index, controller, values):
    row = evaluate_sample(campaign, index, controller, values)
    if index == 2:
        row["rms_x_error"] = math.nan
    return row


def dying_task(campaign, index, controller, values):
    if index == 3:
        os._exit(7)  # the worker dies, as on a segfault or the OOM killer
    return evaluate_sample(campaign, index, controller, values)


def test_raising_and_nan_samples_are_failed_with_their_error(tmp_path):
    c = quick()
    with ThreadPoolExecutor(2) as ex:
        r1 = run_campaign(c, ex, out=tmp_path / "raise", task=raising_task)
        r2 = run_campaign(c, ex, out=tmp_path / "nan", task=nan_task)
    rows = {r["sample"]: r for r in r1.rows()}
    assert rows[1]["status"] == "failed" and rows[1]["attempts"] == 2
    assert "boom at sample 1" in rows[1]["error"]
    assert all(rows[i]["status"] == "ok" for i in (0, 2, 3, 4))
    rows = {r["sample"]: r for r in r2.rows()}
    assert rows[2]["status"] == "failed" and "rms_x_error" in rows[2]["error"]
    assert sum(r["status"] == "failed" for r in rows.values()) == 1


@pytest.mark.slow
def test_dead_worker_is_retried_once_then_failed(tmp_path):
    c = quick()
    r = run_campaign(c, out=tmp_path, task=dying_task, workers=2)
    rows = {x["sample"]: x for x in r.rows()}
    assert r.complete
    assert rows[3]["status"] == "failed" and rows[3]["attempts"] == 2
    assert "BrokenProcessPool" in rows[3]["error"]
    assert all(rows[i]["status"] == "ok" for i in (0, 1, 2, 4)), {
        i: (x["status"], x["error"]) for i, x in rows.items()}


# -- determinism on real executors ------------------------------------------------------------

@pytest.mark.slow
def test_same_rows_on_one_and_two_processes_and_a_dask_cluster(tmp_path):
    from dask.distributed import Client, LocalCluster

    c = load_campaign(CI)
    with ProcessPoolExecutor(1) as ex:
        one = run_campaign(c, ex, out=tmp_path / "p1")
    two = run_campaign(c, out=tmp_path / "p2", workers=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        dask = run_campaign(c, client.get_executor(), out=tmp_path / "dask")
    assert one.complete and one.table.num_rows == 12
    assert canonical(two) == canonical(one)
    assert canonical(dask) == canonical(one)
    df = one.to_pandas()
    assert (df["status"] == "ok").all() and df["lin_stable"].all()
    # the observer's point: with a heavier arm and wrong inertias it keeps x closer
    by = df.pivot(index="sample", columns="controller", values="rms_x_error")
    assert (by["dob"] < by["baseline"]).all()


@pytest.mark.slow
def test_sigkill_then_resume_gives_the_uninterrupted_table(tmp_path):
    c = quick(**{"samples = 5": "samples = 40"})
    path = tmp_path / "quick.toml"
    path.write_text(c.text)
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "qarm_ctrl.campaign", str(path),
                             "--workers", "1", "--out", str(out), "--no-progress"],
                            cwd=ROOT, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and not list(out.glob("part-*.parquet")):
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = read_rows(out)
    assert before is not None and 0 < before.num_rows < 40
    c2 = load_campaign(path)
    with ThreadPoolExecutor(1) as ex:
        resumed = run_campaign(c2, ex, out=out, resume=True)
        full = run_campaign(c2, ex, out=tmp_path / "full")
    assert canonical(resumed) == canonical(full)


# -- worst case -------------------------------------------------------------------------------

def test_worst_case_search_finds_the_bound_and_its_rerun(tmp_path):
    from qarm_ctrl.campaign import worst_case_search

    # One quantity whose worst value is known: the largest pitch torque gives the largest
    # pitch excursion (the loop is linear in this range).
    text = QUICK.replace('[uncertain."params.m_2"]\ndistribution = "uniform"\nlow = 0.0\n'
                         'high = 0.2\nrelative = "offset"\n', "")
    text = text.replace('distribution = "normal"\nmean = 0.01\nstd = 0.002',
                        'distribution = "uniform"\nlow = 0.0\nhigh = 0.02')
    c = load_campaign(text=text, source="quick.toml")
    with ThreadPoolExecutor(2) as ex:
        w = worst_case_search(c, "max_abs_pitch_deg", executor=ex, maxiter=4, popsize=4)
    assert w.values["disturbance.torque[1]"] == pytest.approx(0.02, rel=0.05)
    assert w.evaluations > 4
    assert "campaign rerun quick.toml --controller dob --set" in w.command
    row = evaluate_sample(c, -1, "dob", {"disturbance.torque[1]": 0.02})
    assert w.value <= row["max_abs_pitch_deg"] * (1 + 1e-12)
