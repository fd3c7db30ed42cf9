"""Cost of the MPC (issue 16): solve time per step and a 200 s hover-arm run, one process.

Horizon 20 at 100 Hz (designs/mpc-hover.toml's settings).  Cases, round-robin over
``--rounds`` rounds (a slow spell of the shared machine falls on all alike):

- ``PID + DOB``: the paper's continuous controller, ``simulate("hover-arm")``: the
  baseline of the ratios;
- ``MPC`` / ``MPC augmented`` / ``MPC dob``: the three disturbance models through the
  fast engine's hook (:func:`qarm_ctrl.mpc.simulate_mpc`), closed-form shortcut on
  (OSQP only on the steps where a limit would bind);
- ``MPC augmented, OSQP every step``: ``shortcut = False``, the QP's own cost;
- ``tilt-bound step``: a 20 m step (position-step, 8 s), the tilt limit binding for
  several seconds: OSQP's cost where it is needed.

Per case: the wall time of the whole run (median over rounds, issue 16's target for a
200 s hover-arm run with MPC: <= 10 s) and, over every MPC step of every round, the
solve time per step (median, 99th percentile, worst; targets <= 1 ms and <= 3 ms),
measured inside :meth:`MPC.step` (the QP or shortcut plus the observer and target),
as wall time (``perf_counter``: what a real-time loop sees, including the time the
shared machine's scheduler takes the core away) and as the thread's CPU time
(``thread_time``: the computation alone).
The load average is printed before and after (2 cores shared by several sessions).

    python benchmarks/bench_mpc.py                 # 200 s runs, 3 rounds
    python benchmarks/bench_mpc.py --quick         # 20 s runs, 2 rounds
    python benchmarks/bench_mpc.py --compare       # also docs/mpc.md's comparison table
    python benchmarks/bench_mpc.py --realism       # and the realism scenarios (§8)
    python benchmarks/bench_mpc.py --campaigns [--samples 16] [--duration 40] [--workers 2]
                                                   # yields on the shipped campaigns (§11)
    python benchmarks/bench_mpc.py --constrained [--rounds 2]
                                   [--options osqp|fallback|polish|chosen]
                                   [--tilt-only]   # solve time with the limits binding (§6);
                                                   # --options osqp: OSQP's own settings,
                                                   # fallback: an iteration cap;
                                                   # polish: the cap, polish off;
                                                   # chosen: §6's real-time settings
"""

import math
import os
import statistics
import sys
import time

import numpy as np

from qarm_ctrl.mpc import MPC, MPCConfig, PositionMPC, simulate_mpc
from qarm_ctrl.simulation import simulate
from qarm_ctrl.simulation.scenarios import load_scenario


def _load():
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def _cases(duration):
    step = load_scenario("position-step").replace(reference_position=(20.0, 0.0, 5.0),
                                                  duration=min(8.0, duration))
    return [
        ("PID + DOB", None, "hover-arm"),
        ("MPC", MPCConfig(), "hover-arm"),
        ("MPC augmented", MPCConfig(disturbance="augmented"), "hover-arm"),
        ("MPC dob", MPCConfig(disturbance="dob"), "hover-arm"),
        ("MPC augmented, OSQP every step", MPCConfig(disturbance="augmented",
                                                     shortcut=False), "hover-arm"),
        ("tilt-bound step (MPC augmented)", MPCConfig(disturbance="augmented"), step),
    ]


def bench(duration, rounds):
    cases = _cases(duration)
    walls = {c[0]: [] for c in cases}
    solves = {c[0]: [] for c in cases}
    cpus = {c[0]: [] for c in cases}
    info = {}
    simulate("hover-arm", controller="dob", duration=1.0)          # compile / load caches
    simulate_mpc("hover-arm", MPC(MPCConfig()), duration=0.1)
    for _ in range(rounds):
        for name, cfg, sc in cases:
            t0 = time.perf_counter()
            if cfg is None:
                r = simulate(sc, controller="dob", duration=duration)
                walls[name].append(time.perf_counter() - t0)
                continue
            m = MPC(cfg)
            r = simulate_mpc(sc, m, duration=None if not isinstance(sc, str) else duration)
            walls[name].append(time.perf_counter() - t0)
            solves[name].extend(m.solve_times)
            cpus[name].extend(m.solve_cpu_times)
            info[name] = r.meta["mpc"]
    base = statistics.median(walls["PID + DOB"])
    print(f"\nhover-arm {duration:g} s, horizon 20 at 100 Hz, {rounds} rounds")
    print(f"{'case':34s} {'wall [s]':>9s} {'x base':>7s} {'median':>8s} {'p99':>8s} "
          f"{'worst':>8s} [ms/step, wall]  cpu: {'median':>6s} {'p99':>6s} {'worst':>6s}"
          "  QP solves / steps")
    for name, *_ in cases:
        w = statistics.median(walls[name])
        st = np.array(solves[name]) * 1e3
        if st.size:
            i = info[name]
            ct = np.array(cpus[name]) * 1e3
            print(f"{name:34s} {w:9.2f} {w / base:7.1f} {np.median(st):8.3f} "
                  f"{np.percentile(st, 99):8.3f} {st.max():8.3f}{'':17s}"
                  f"{np.median(ct):6.3f} {np.percentile(ct, 99):6.3f} {ct.max():6.3f}"
                  f"  {i['qp_solves']} / {i['steps']}")
        else:
            print(f"{name:34s} {w:9.2f} {1.0:7.1f}")


def compare(duration):
    """docs/mpc.md's table: Table 5's metrics for the PID variants and the MPCs."""
    print(f"\nComparison, {duration:g} s runs (Table 5's metrics)")
    rows = []
    for sc, pids in (("hover-arm", ("baseline", "dob")),
                     ("force-track", ("baseline", "feedforward", "dob+feedforward"))):
        for c in pids:
            r = simulate(sc, controller=c, duration=duration)
            rows.append((sc, c, r.metrics, None, r))
        for label, d in (("MPC", "none"), ("MPC augmented", "augmented"),
                         ("MPC dob", "dob")):
            m = MPC(MPCConfig(disturbance=d))
            r = simulate_mpc(sc, m, duration=duration)
            rows.append((sc, label, r.metrics, r.meta["mpc"], r))
        for label, d in (("pos-MPC", "none"), ("pos-MPC augm.", "augmented")):
            h = PositionMPC(MPCConfig(disturbance=d))
            inner = "dob" if sc == "hover-arm" else "dob+feedforward"
            r = simulate(sc, controller=inner, controller_hook=h, duration=duration)
            rows.append((sc, label, r.metrics, {**h.stats, "soft": 0}, r))
    keys = ("rms_x_error", "rms_y_error", "max_abs_pitch_deg", "max_abs_roll_deg",
            "rms_torque", "peak_rotor_speed")
    print(f"{'scenario':12s} {'controller':18s} " + " ".join(f"{k:>17s}" for k in keys)
          + "  diverged  QP/steps soft")
    for sc, c, mt, mi, r in rows:
        vals = " ".join(f"{mt.get(k, math.nan):17.4g}" for k in keys)
        extra = f"  {mi['qp_solves']}/{mi['steps']} {mi['soft']}" if mi else ""
        div = "yes" if r.diverged else "no"
        print(f"{sc:12s} {c:18s} {vals}  {div:8s}{extra}")


def realism():
    """The realism issue's scenarios, paper vehicle and rotor lag 25 ms (docs/mpc.md §8)."""
    from qarm_ctrl.design import Design
    from qarm_ctrl.mpc import margins
    from qarm_ctrl.params import QuadArmParams

    print("\nRealism scenarios, full durations; PID + DOB vs the MPCs")
    keys = ("rms_x_error", "rms_y_error", "rms_z_error", "max_abs_pitch_deg",
            "max_abs_roll_deg", "rms_torque")
    print(f"{'tau_m':>6s} {'scenario':13s} {'controller':14s} "
          + " ".join(f"{k:>17s}" for k in keys) + "  diverged  QP/steps soft fallback")
    for tau in (0.0, 0.025):
        p = QuadArmParams(tau_m=tau)
        design = Design(params=p)
        for sc in ("torque-step", "waypoints", "contact-push"):
            runs = [("PID + DOB", simulate(sc, design=design, controller="dob"), None)]
            for label, d in (("MPC", "none"), ("MPC augmented", "augmented"),
                             ("MPC dob", "dob")):
                m = MPC(MPCConfig(disturbance=d), p)
                r = simulate_mpc(sc, m, design=design)
                runs.append((label, r, r.meta["mpc"]))
            for label, r, mi in runs:
                vals = " ".join(f"{r.metrics.get(k, math.nan):17.4g}" for k in keys)
                extra = (f"  {mi['qp_solves']}/{mi['steps']} {mi['soft']} {mi['fallback']}"
                         if mi else "")
                div = f"at {r.diverged_at:.1f} s" if r.diverged else "no"
                print(f"{tau:6.3f} {sc:13s} {label:14s} {vals}  {div:8s}{extra}")
        print(f"margins of the unconstrained law, tau_m = {tau:g} s (min PM [deg], "
              "min DM [ms], disk margin):")
        for d in ("none", "augmented", "dob"):
            res = margins(MPC(MPCConfig(disturbance=d), p))
            print(f"  {d:10s} " + "; ".join(
                f"{k} {min(v.phase_margin):.1f} / {1e3 * min(v.delay_margin):.0f} / "
                f"{v.disk_margin:.3f}" for k, v in res.items()))


def constrained(rounds, options=None):
    """Solve time where the limits bind (issue 16 part 2, item 4; docs/mpc.md §6).

    Two scenarios in which the QP's limits bind: ``tilt``, a 20 m step (position-step
    to x = 20 m, 8 s; the 30 deg tilt limit binds for seconds) and ``rotor``, a 15 m
    climb (position-step to z = 20 m, 6 s; the rotor-speed limit binds).  The
    offset-free (augmented) MPC, horizon 20 at 100 Hz, under OSQP settings varied one
    at a time from the design's (polish on, eps 1e-5, warm start from the previous
    solution, max_iter 4000).  Per setting: over every step of ``rounds`` runs, the
    time inside ``MPC.step`` (CPU time of the thread, and wall) median / p99 / worst;
    over the QP steps, OSQP's iterations and the share of its time spent polishing;
    the counters; the peak pitch [deg] and rotor speed [rad/s] of the run and how far
    the pitch history departs from the default setting's [deg] (over the samples both
    have, when a run diverged).  "warm start off" is OSQP's ``update_settings(
    warm_starting=False)`` after the MPC's reset (OSQP's ``warm_start()``, which the
    reset calls, turns warm starting back on).
    """
    from qarm_ctrl.mpc import MPC, MPCConfig

    tilt = load_scenario("position-step").replace(reference_position=(20.0, 0.0, 5.0),
                                                  duration=8.0)
    rotor = load_scenario("position-step").replace(reference_position=(0.0, 0.0, 20.0),
                                                   duration=6.0)
    base = MPCConfig(disturbance="augmented")
    variants = [
        ("default (polish, eps 1e-5, warm)", {}, True, {}),
        ("polish off", {"polish": False}, True, {}),
        ("eps 1e-4", {"eps_abs": 1e-4, "eps_rel": 1e-4}, True, {}),
        ("eps 1e-4, polish off", {"eps_abs": 1e-4, "eps_rel": 1e-4, "polish": False}, True,
         {}),
        ("eps 1e-3", {"eps_abs": 1e-3, "eps_rel": 1e-3}, True, {}),
        ("eps 1e-3, polish off", {"eps_abs": 1e-3, "eps_rel": 1e-3, "polish": False}, True,
         {}),
        ("warm start off", {}, False, {}),
        ("max_iter 100", {"max_iter": 100}, True, {}),
        ("max_iter 25", {"max_iter": 25}, True, {}),
    ]
    if options == "osqp":   # OSQP's own settings, passed to its setup (osqp_settings)
        variants = [variants[0]] + [
            (f"{k} {v}", {}, True, {k: v}) for k, v in (
                ("check_dualgap", 0), ("check_termination", 5), ("check_termination", 1),
                ("adaptive_rho_interval", 25), ("adaptive_rho_interval", 10),
                ("adaptive_rho_tolerance", 2.0), ("adaptive_rho", 0), ("alpha", 1.0),
                ("scaling", 0), ("scaling", 25), ("polish_refine_iter", 0))] + [
            ("check_dualgap 0, check_termination 5", {}, True,
             {"check_dualgap": 0, "check_termination": 5}),
            ("check_dualgap 0, check_termination 1", {}, True,
             {"check_dualgap": 0, "check_termination": 1}),
            ("eps 1e-4", {"eps_abs": 1e-4, "eps_rel": 1e-4}, True, {}),
            ("eps 1e-4, check_dualgap 0, check_termination 5",
             {"eps_abs": 1e-4, "eps_rel": 1e-4}, True,
             {"check_dualgap": 0, "check_termination": 5}),
        ]
    elif options == "fallback":   # an iteration cap with OSQP's last iterate applied
        e4 = {"eps_abs": 1e-4, "eps_rel": 1e-4}
        variants = [variants[0], variants[2]] + [
            (f"max_iter {n}, fallback iterate", {"max_iter": n, "fallback": "iterate"},
             True, {}) for n in (50, 100, 200)] + [
            (f"eps 1e-4, max_iter {n}, fallback iterate",
             {**e4, "max_iter": n, "fallback": "iterate"}, True, {}) for n in (50, 100)] + [
            ("scaling 0", {}, True, {"scaling": 0}),
            ("eps 1e-4, scaling 0", e4, True, {"scaling": 0}),
            ("max_iter 100, fallback iterate, scaling 0",
             {"max_iter": 100, "fallback": "iterate"}, True, {"scaling": 0}),
        ]
    elif options == "polish":    # the cap without polishing (polish's fixed cost)
        e4 = {"eps_abs": 1e-4, "eps_rel": 1e-4, "polish": False}
        variants = [variants[0], variants[2], variants[3]] + [
            (f"eps 1e-4, polish off, max_iter {n}, fallback iterate",
             {**e4, "max_iter": n, "fallback": "iterate"}, True, {}) for n in (50, 100)] + [
            ("polish off, max_iter 100, fallback iterate",
             {"polish": False, "max_iter": 100, "fallback": "iterate"}, True, {})]
    elif options == "chosen":    # docs/mpc.md §6's real-time settings against the default
        variants = [variants[0], (
            "eps 1e-4, polish off, max_iter 50, fallback iterate",
            {"eps_abs": 1e-4, "eps_rel": 1e-4, "polish": False, "max_iter": 50,
             "fallback": "iterate"}, True, {})]
    simulate_mpc("hover-arm", MPC(base), duration=0.1)                # load caches
    print(f"\nSolve time with the limits active (augmented MPC, N = 20, 100 Hz, "
          f"{rounds} rounds); {_load()}")
    head = (f"{'scenario':6s} {'setting':34s} {'cpu med':>7s} {'p99':>6s} {'worst':>6s} "
            f"{'wall med':>8s} {'p99':>6s} {'worst':>6s} [ms] {'QP/steps':>9s} "
            f"{'iter med':>8s} {'p99':>5s} {'max':>5s} {'polish%':>7s} {'soft':>4s} "
            f"{'fallbk':>6s} {'cap':>4s} {'inacc':>5s} {'pitch':>6s} {'rotor':>6s} {'dpitch':>7s}")
    scenarios = (("tilt", tilt),) if "--tilt-only" in sys.argv else (("tilt", tilt),
                                                                     ("rotor", rotor))
    for sc_name, sc in scenarios:
        print(head)
        ref_pitch = None
        for label, changes, warm, osqp_settings in variants:
            cpu, wall, its, sol, pol = [], [], [], [], []
            for _ in range(rounds):
                m = MPC(base.replace(**changes), osqp_settings=osqp_settings)
                if not warm:   # after each reset: OSQP's warm_start() turns it back on
                    reset = m.reset

                    def cold(m=m, reset=reset):
                        reset()
                        m._solver.update_settings(warm_starting=False)
                    m.reset = cold
                r = simulate_mpc(sc, m)
                cpu += m.solve_cpu_times
                wall += m.solve_times
                its += [q[1] for q in m.qp_log]
                sol += [q[2] for q in m.qp_log]
                pol += [q[3] for q in m.qp_log]
            i = r.meta["mpc"]
            pitch = np.degrees(np.asarray(r.signals["theta"]))
            if ref_pitch is None:
                ref_pitch = pitch
            c, w = np.array(cpu) * 1e3, np.array(wall) * 1e3
            it = np.array(its) if its else np.zeros(1)
            rotor_peak = r.metrics.get("peak_rotor_speed", math.nan)
            share = 100 * sum(pol) / max(sum(sol) + sum(pol), 1e-12)
            print(f"{sc_name:6s} {label:34s} {np.median(c):7.3f} {np.percentile(c, 99):6.2f} "
                  f"{c.max():6.2f} {np.median(w):8.3f} {np.percentile(w, 99):6.2f} "
                  f"{w.max():6.2f}      {i['qp_solves']:4d}/{i['steps']:<4d} "
                  f"{np.median(it):8.0f} {np.percentile(it, 99):5.0f} {it.max():5.0f} "
                  f"{share:7.1f} {i['soft']:4d} {i['fallback']:6d} {i['cap_hits']:4d} "
                  f"{i['inaccurate']:5d} "
                  f"{np.abs(pitch).max():6.2f} {rotor_peak:6.1f} "
                  f"{np.abs(pitch - ref_pitch[:pitch.size]).max():7.3f}"
                  + (f"  diverged at {r.diverged_at:.2f} s" if r.diverged else ""))
    print(_load())


def _arg(name, default, cast=float):
    if name in sys.argv:
        return cast(sys.argv[sys.argv.index(name) + 1])
    return default


def campaigns(samples, duration, workers=2):
    """The shipped campaigns with the MPC next to the PID and PID + DOB (docs/mpc.md §11).

    Each campaign file as shipped (its design: the paper's hover design, its samples,
    seed, requirements, nominal model), with ``samples`` samples and, when given, runs
    of ``duration`` seconds; controllers ``baseline, dob, mpc`` with the design's
    ``[mpc]`` table the offset-free (augmented) MPC, then ``mpc`` alone with the plain
    MPC (disturbance "none") on the same samples (same seed and table).
    """
    import dataclasses
    import tempfile
    from pathlib import Path

    from qarm_ctrl.campaign import load_campaign, run_campaign

    root = Path(__file__).resolve().parents[1] / "campaigns"
    for name in ("ci", "payload-and-inertia", "implementation"):
        base = load_campaign(root / f"{name}.toml")
        n = min(samples, base.samples)
        sim = dict(base.simulate)
        if duration is not None and name != "ci":
            sim["duration"] = duration
        runs = (("offset-free", ("baseline", "dob", "mpc"), "augmented"),
                ("plain", ("mpc",), "none"))
        print(f"\ncampaign {name!r}: {n} of {base.samples} samples, scenario "
              f"{base.scenario.name} {sim.get('duration', base.scenario.duration):g} s, "
              f"{workers} workers; {_load()}")
        for label, controllers, dist in runs:
            design = base.design.replace("mpc.disturbance", dist)
            c = load_campaign(root / f"{name}.toml", design=design)
            c = dataclasses.replace(c, controllers=controllers, samples=n, simulate=sim)
            t0 = time.perf_counter()
            r = run_campaign(c, out=tempfile.mkdtemp(prefix=f"mpc-{name}-"), workers=workers)
            wall = time.perf_counter() - t0
            df = r.to_pandas()
            print(f"  [{label} MPC run] {wall:.1f} s wall; {_load()}")
            for y in r.yields():
                if label == "plain" or y.controller != "mpc":
                    who = y.controller
                else:
                    who = "mpc (offset-free)"
                if label == "plain":
                    who = "mpc (plain)"
                print(f"    {who:20s} {y.requirement:28s} {y.passed:3d}/{y.n:<3d} "
                      f"[{y.low:.3f}, {y.high:.3f}]")
            for ctl in controllers:
                d = df[df.controller == ctl]
                extra = ""
                if ctl == "mpc":
                    extra = (f"; QP solves {int(d.mpc_qp_solves.sum())} of "
                             f"{int(d.mpc_steps.sum())} steps, soft {int(d.mpc_soft.sum())}, "
                             f"fallback {int(d.mpc_fallback.sum())}; solve median of "
                             f"medians {1e3 * d.mpc_solve_median_s.median():.3f} ms, worst "
                             f"{1e3 * d.mpc_solve_max_s.max():.2f} ms")
                lin = ""
                if "lin_stable" in d and d.lin_stable.notna().any():
                    lin = (f"; linear stable {int(d.lin_stable.sum())}/{len(d)}")
                print(f"    {ctl:8s} status ok {int((d.status == 'ok').sum())}/{len(d)}, "
                      f"diverged {int(d.diverged.sum())}, median run "
                      f"{d.wall_sim_s.median():.2f} s{lin}{extra}")


if __name__ == "__main__":
    if "--constrained" in sys.argv:
        constrained(_arg("--rounds", 2, int), options=_arg("--options", None, str))
        sys.exit(0)
    if "--campaigns" in sys.argv:
        print(_load())
        campaigns(_arg("--samples", 16, int), _arg("--duration", None),
                  _arg("--workers", 2, int))
        print(_load())
        sys.exit(0)
    quick = "--quick" in sys.argv
    print(_load())
    if "--only-compare" in sys.argv:
        compare(20.0 if quick else 200.0)
        print(_load())
        sys.exit(0)
    if "--only-realism" in sys.argv:
        realism()
        print(_load())
        sys.exit(0)
    bench(20.0 if quick else 200.0, 2 if quick else 3)
    print(_load())
    if "--compare" in sys.argv:
        compare(20.0 if quick else 200.0)
        print(_load())
    if "--realism" in sys.argv:
        realism()
        print(_load())
