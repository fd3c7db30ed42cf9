"""Speed of the fast engine's sampled controllers on hover-arm (200 s, DOB), one process.

Cases, run round-robin (so a slow spell of the shared machine falls on all alike),
5 rounds each, medians of the whole ``simulate`` call:

- ``continuous``: the paper's continuous-time controller (the baseline of the ratios);
- ``single 500 Hz``: ``sample_time = 2 ms`` (one task);
- ``multi 500/250 Hz``: ``digital = DigitalConfig(500, 250)`` (issue 12's target for a
  500 Hz controller: at most 1 s per run on one core of this machine);
- ``multi 500/100 Hz``: the rates the brief names; the paper's gains are unstable there
  (the lifted linear loop's spectral radius is 1.034 per 10 ms), so the run stops at the
  divergence and its time is not a 200 s run's;
- ``multi 1000/100 Hz`` (stable), with and without a one-tick computation delay per group;
- ``hook 100 Hz + ...``: the position PID and command law as a Python
  ``controller_hook`` at 100 Hz (numpy, the paper's blocks discretised) around the
  continuous or the 1000 Hz compiled attitude PID + DOB: the plumbing cost of issue 16's
  MPC hook, without a QP.

Then the fast engine against the python-control engine on the same sampled run (2 s at
500/250 Hz; the python-control engine steps the controller in Python and integrates the
plant side tick by tick, so only short runs).  The load average is printed before and
after (2 cores shared by several sessions).

    python benchmarks/bench_multirate.py            # 200 s runs
    python benchmarks/bench_multirate.py --quick    # 20 s runs
"""

import os
import statistics
import sys
import time

import control
import numpy as np

from qarm_ctrl.controller.blocks import paper_controller
from qarm_ctrl.controller.config import ControllerConfig
from qarm_ctrl.controller.digital import DigitalConfig
from qarm_ctrl.model.kinematics import STATE_NAMES
from qarm_ctrl.params import QuadArmParams, gains_preset
from qarm_ctrl.simulation import simulate
from qarm_ctrl.simulation.engine import HOOK_REFERENCE
from qarm_ctrl.simulation.scenarios import load_scenario

SCENARIO = "hover-arm"


def _load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


class PositionHook:
    """The paper's position PID (ZOH at 1 / rate) and command law, in Python."""

    mode = "position"

    def __init__(self, rate: float):
        sc = load_scenario(SCENARIO)
        self.rate = rate
        self.ctrl = paper_controller(QuadArmParams(), gains_preset(sc.gains), variant="dob",
                                     config=ControllerConfig(design_q1=sc.q1))
        d = control.sample_system(self.ctrl.outer, 1.0 / rate, method="zoh")
        self.A, self.B, self.C, self.D = (np.asarray(m) for m in (d.A, d.B, d.C, d.D))
        names = dict(zip(STATE_NAMES, range(14), strict=True))
        names.update({s: 14 + k for k, s in enumerate(HOOK_REFERENCE)})
        self.iu = np.array([names[s] for s in self.ctrl.outer.input_labels])
        self.ipsi = (names["psi"], names["psi_ref"])
        self.reset()

    def reset(self):
        self.x = np.zeros(self.A.shape[0])

    def __call__(self, t, x, ref):
        v = np.concatenate([x, ref])
        u = v[self.iu]
        a = self.C @ self.x + self.D @ u
        self.x = self.A @ self.x + self.B @ u
        cmd = self.ctrl.command.output(t, np.zeros(0), [a[0], a[1], a[2], v[self.ipsi[0]],
                                                         v[self.ipsi[1]]])
        return np.asarray(cmd)


def main(quick: bool) -> None:
    duration = 20.0 if quick else None
    cases = {
        "continuous": {},
        "single 500 Hz": {"sample_time": 0.002},
        "multi 500/250 Hz": {"digital": DigitalConfig(500.0, 250.0)},
        "multi 500/100 Hz": {"digital": DigitalConfig(500.0, 100.0)},
        "multi 1000/100 Hz": {"digital": DigitalConfig(1000.0, 100.0)},
        "multi 1000/100 Hz + delay": {"digital": DigitalConfig(1000.0, 100.0, True)},
        "hook 100 Hz + continuous": {"controller_hook": PositionHook(100.0)},
        "hook 100 Hz + 1000 Hz": {"digital": DigitalConfig(1000.0, 100.0),
                                  "controller_hook": PositionHook(100.0)},
    }
    for kw in cases.values():                     # compile / load the numba cache
        simulate(SCENARIO, controller="dob", duration=0.5, **kw)
    print(f"start: {_load()}")
    walls = {name: [] for name in cases}
    last = {}
    for _ in range(5):
        for name, kw in cases.items():
            t0 = time.perf_counter()
            r = simulate(SCENARIO, controller="dob", duration=duration, **kw)
            walls[name].append(time.perf_counter() - t0)
            last[name] = r
    base = statistics.median(walls["continuous"])
    T = last["continuous"].t[-1]
    print(f"\n{SCENARIO}, DOB, {T:g} s, 5 rounds (wall of simulate(), median / min)")
    print(f"{'case':<26} {'median [s]':>10} {'min [s]':>8} {'x continuous':>12} "
          f"{'steps':>7} {'rejected':>8} {'message':<10}")
    for name, w in walls.items():
        r = last[name]
        med = statistics.median(w)
        print(f"{name:<26} {med:10.3f} {min(w):8.3f} {med / base:12.2f} "
              f"{r.meta['accepted_steps']:7d} {r.meta['rejected_steps']:8d} {r.message[:30]}")
    h = last["hook 100 Hz + 1000 Hz"].meta["controller_hook"]
    m = statistics.median(walls["multi 1000/100 Hz"])
    hk = statistics.median(walls["hook 100 Hz + 1000 Hz"])
    print(f"\nhook: {h['calls']} calls, {1e6 * h['wall_time_s'] / h['calls']:.1f} us inside "
          f"the hook per call (last run); the hook run costs {1e6 * (hk - m) / h['calls']:.1f} "
          "us per call more than the compiled 1000/100 Hz run (medians)")
    for name in ("single 500 Hz", "multi 500/250 Hz"):
        med = statistics.median(walls[name])
        target = "met" if med <= 1.0 else "NOT met"
        print(f"issue 12 target (500 Hz controller, <= 1 s per run): {name}: median "
              f"{med:.3f} s, {target} at this load")
    r = last["multi 500/100 Hz"]
    print(f"multi 500/100 Hz (the brief's rates): {r.message[:60]} -- the paper's gains are "
          "unstable there (tests/test_engine_multirate.py, lifted linear loop)")
    # Fast vs python-control engine on the same sampled run (the latter is a loop over the
    # ticks around input_output_response: short runs only).
    d = DigitalConfig(500.0, 250.0)
    short = 2.0
    fast, slow = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        a = simulate(SCENARIO, controller="dob", duration=short, digital=d, rtol=1e-9,
                     atol=1e-11)
        fast.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    b = simulate(SCENARIO, controller="dob", duration=short, digital=d, rtol=1e-9, atol=1e-11,
                 engine="python-control")
    slow.append(time.perf_counter() - t0)
    dx = max(np.abs(a.signals[s] - b.signals[s]).max() for s in ("x", "y", "z"))
    f_med = statistics.median(fast)
    print(f"\n{SCENARIO} {short:g} s at 500/250 Hz, rtol 1e-9: fast {f_med:.4f} s "
          f"(median of 3), python-control {slow[0]:.2f} s (one run, {b.meta['ticks']} ticks), "
          f"ratio {slow[0] / f_med:.0f}x, max |dposition| {dx:.1e} m "
          "(issue 12: >= 50x)")
    print(f"end: {_load()}")


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
