"""Each sensor's white noise through the estimators to the commands and the position
(docs/sensing.md, "Sensor noise in the analysed loop"): the paper's hover design (DOB,
arm hanging) reading the estimators with the default suite, continuous and at 500 Hz;
the predicted RMS per sensor, and for the 500 Hz loop the compiled engine's RMS with only
that sensor's white error (6 seeds x 12 s at hover, the last 6 s), as
tests/test_sensitivity_sensors.py checks it; then the sampled loop's sensitivity peaks.

    python examples/sensor_noise.py [--seeds 6]
"""

import argparse
import math
import os
import time

import numpy as np

from qarm_ctrl.analysis.sensitivity import loop_sensitivities, sensor_noise
from qarm_ctrl.design import Design


def engine_rms(d, sensor, outs, seeds, T_end=12.0, T_from=6.0):
    """Mean square of each output over [T_from, T_end] with only ``sensor``'s white error
    (the others' and the biases zeroed in the run's pre-drawn streams), minus the
    noise-free run; mean and standard error over the seeds."""
    from qarm_ctrl.simulation import engine
    from qarm_ctrl.simulation.scenarios import load_scenario

    hover = load_scenario("position-step").with_overrides({"reference.position": [0, 0, 5.0]})
    orig = engine._sensing_setup
    index = {"gyro": 9, "accel": 10, "heading": 11, "position": 12}

    def setup(*args, **kwargs):
        s = orig(*args, **kwargs)
        for name, i in index.items():
            st = s.streams[name]
            s.arrays[i][...] = (st.errors if st.white is None else st.white) \
                if name == sensor else 0.0
        return s

    quiet = d.simulate(hover, duration=T_end, output_dt=1e-3, sensor_errors=False)
    engine._sensing_setup = setup           # (after the noise-free run: it stays noise-free)
    try:
        ms = []
        for seed in range(seeds):
            r = d.replace("sensors.seed", seed).simulate(hover, duration=T_end, output_dt=1e-3)
            keep = r.t >= T_from
            ms.append([np.mean((r[o] - quiet[o])[keep] ** 2) for o in outs])
    finally:
        engine._sensing_setup = orig
    ms = np.array(ms)
    return ms.mean(axis=0), ms.std(axis=0, ddof=1) / math.sqrt(len(ms))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=6)
    args = ap.parse_args()
    t0 = time.perf_counter()
    paper = Design.paper("hover").replace("digital.estimation", "estimators")
    sampled = paper.replace("digital.attitude_rate", 500.0)
    for name, d in (("continuous", paper), ("500 Hz", sampled)):
        r = sensor_noise(d)
        print(f"\n== {name}: {r.definition}")
        print(r.table())
    pred = sensor_noise(sampled, outputs=("T_cmd", "tau_x_cmd", "tau_y_cmd", "tau_z_cmd"))
    print("\n== 500 Hz: predicted vs the compiled engine (only that sensor's white error)")
    print(f"{'sensor':<10} {'output':<10} {'predicted':>11} {'engine':>11} {'rel. SE':>8} "
          f"{'z':>6}")
    checks = {"gyro": ("tau_x_cmd", "tau_y_cmd", "tau_z_cmd"), "accel": ("T_cmd", "tau_y_cmd"),
              "position": ("T_cmd", "tau_x_cmd", "tau_y_cmd"), "heading": ("tau_z_cmd",)}
    for sensor, outs in checks.items():
        m, se = engine_rms(sampled, sensor, outs, args.seeds)
        for o, mi, si in zip(outs, m, se, strict=True):
            p = pred.get(sensor, o)
            print(f"{sensor:<10} {o:<10} {p:>11.4g} {math.sqrt(mi):>11.4g} "
                  f"{si / mi / 2:>8.2%} {(mi - p * p) / si:>+6.2f}")
    print("\n== sensitivity peaks, paper hover design (DOB), true state: continuous / 500 Hz")
    true = Design.paper("hover")
    for point in ("tau_y", "ax", "T"):
        c = loop_sensitivities(point, design=true)
        s = loop_sensitivities(point, design=true.replace("digital.attitude_rate", 500.0))
        print(f"{point:<6} Ms {c.Ms:.4f} at {c.w_Ms:.4g} rad/s  |  {s.Ms:.4f} at {s.w_Ms:.4g} "
              f"rad/s ({s.definition}, Nyquist {math.pi / s.dt:.4g} rad/s)")
    print(f"\n{time.perf_counter() - t0:.0f} s, load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
