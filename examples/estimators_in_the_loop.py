"""What the estimators do to the paper's loops: margins at every analysis point with
the true state measured (today's loop) and with the sensors' hover linearisation, the
complementary filter and the position Kalman filter (its continuous-time block) in the
loop, for the baseline and the observer controllers (docs/sensing.md).

It swaps the wiring's ``sensors`` block for the three blocks of ``qarm_ctrl.sensing``
and lets the controller read ``<state>_hat``: a preview of issue 12 item 4's wiring,
built from the public names, not a change to it.

    python examples/estimators_in_the_loop.py
"""

import math
import os
import time

import control
import numpy as np

from qarm_ctrl.analysis.margins import allmargin
from qarm_ctrl.controller.blocks import paper_controller
from qarm_ctrl.controller.loops import CONTROLLER_OUTPUTS
from qarm_ctrl.controller.wiring import (
    ANALYSIS_POINTS,
    MEASURED,
    Block,
    Wiring,
    closed_loop_wiring,
)
from qarm_ctrl.params import QuadArmParams, gains_preset
from qarm_ctrl.sensing import ComplementaryFilter, PositionKalmanFilter, measurement_block
from qarm_ctrl.sensing.sensors import SensorSuite

ATTITUDE = ("phi", "theta", "psi", "wx", "wy", "wz")
POSITION = ("x", "y", "z", "vx", "vy", "vz")


def loop_transfer_with_estimators(ctrl, point, cf=None, kf=None, q1=-math.pi / 2):
    """L at ``point`` (negative-feedback convention) with the attitude estimator ``cf``
    and/or the position estimator ``kf`` in the loop; the states neither estimates are
    read directly."""
    w = closed_loop_wiring(ctrl, plant="linear", sensors=True, open_at=point, q1=q1)
    plant = w.block("plant").system
    estimated = (ATTITUDE if cf else ()) + (POSITION if kf else ())
    reads = {f"{s}_meas": (f"{s}_hat" if s in estimated else s) for s in MEASURED}
    blocks = [b.renamed(reads) if b.role == "controller" else b
              for b in w.blocks if b.role != "sensors"]
    inputs = [s for s in w.inputs if not s.endswith("_noise")]
    if cf or kf:
        meas = measurement_block(plant, ctrl.params.g, name="sensors")
        blocks.append(Block(meas, "lti", "sensors"))
        inputs += [s for s in meas.input_labels if s.endswith("_noise")]
    if kf and not cf:
        # the Kalman filter rotates the specific force with the true attitude
        reads_kf = {"phi_hat": "phi", "theta_hat": "theta"}
        blocks.append(Block(kf.continuous_block(), "lti", "sensors").renamed(reads_kf))
    elif kf:
        blocks.append(Block(kf.continuous_block(), "lti", "sensors"))
    if cf:
        blocks.append(Block(cf.linear_block(), "lti", "sensors"))
    wiring = Wiring(tuple(blocks), tuple(inputs), f"{w.name}_estimated")
    return _siso(wiring, point)


def ideal_loop_transfer(ctrl, point, q1=-math.pi / 2):
    return _siso(closed_loop_wiring(ctrl, plant="linear", sensors=False, open_at=point, q1=q1),
                 point)


def _siso(wiring, point):
    ctrl_side, plant_side = ANALYSIS_POINTS[point]
    read = {u for b in wiring.blocks for u in b.inputs}
    unread = [o for b in wiring.blocks for o in b.outputs if o not in read]
    outputs = list(dict.fromkeys([*wiring.block("plant").outputs, *CONTROLLER_OUTPUTS,
                                  *unread, ctrl_side]))
    sys = wiring.interconnect(outputs)
    sub = sys[outputs.index(ctrl_side), list(sys.input_labels).index(plant_side)]
    return control.ss(-control.ss(sub))


def _summary(m):
    pm = np.min(m.phase_margin) if len(m.phase_margin) else math.inf
    dm = np.min(m.delay_margin) if len(m.delay_margin) else math.inf
    if not m.stable:
        return f"{'unstable':>22s}"
    return f"{m.disk_margin:5.3f} {pm:7.1f} {dm * 1e3:7.1f}"


def main():
    t0 = time.perf_counter()
    p = QuadArmParams()
    suite = SensorSuite()
    cf = ComplementaryFilter(g=p.g, rate=suite.gyro.rate)
    kf = PositionKalmanFilter(suite.accel, suite.position, g=p.g)
    print(f"complementary filter: tilt {cf.tilt_bandwidth} rad/s, yaw {cf.yaw_bandwidth} "
          f"rad/s; Kalman filter: {suite.position.rate:g} Hz motion-capture fixes, its "
          "continuous block (latency not in it)")
    print("each cell: disk margin, smallest phase margin [deg], smallest delay margin [ms]")
    cases = (("true state", None, None), ("attitude CF", cf, None), ("position KF", None, kf),
             ("CF + KF", cf, kf))
    for variant in ("baseline", "dob"):
        ctrl = paper_controller(p, gains_preset("paper-hover"), variant=variant)
        print(f"\n{variant:8s}" + "".join(f"{c[0]:>24s}" for c in cases))
        for point in ANALYSIS_POINTS:
            cells = []
            for _, c, k in cases:
                L = (ideal_loop_transfer(ctrl, point) if c is None and k is None
                     else loop_transfer_with_estimators(ctrl, point, c, k))
                cells.append(_summary(allmargin(L)))
            print(f"  {point:6s}" + "".join(f"{c:>24s}" for c in cells))
    print("\nCF + KF, dob: disk margin at ax / ay against the tilt bandwidth")
    ctrl = paper_controller(p, gains_preset("paper-hover"), variant="dob")
    for wc in (0.1, 0.2, 0.5, 1.0, 2.0, 5.0):
        c = ComplementaryFilter(tilt_bandwidth=wc, g=p.g, rate=suite.gyro.rate)
        dms = [allmargin(loop_transfer_with_estimators(ctrl, pt, c, kf)) for pt in ("ax", "ay")]
        print(f"  {wc:4.1f} rad/s: " + "  ".join(
            f"{pt} {_summary(m)}" for pt, m in zip(("ax", "ay"), dms, strict=True)))
    print(f"\n{time.perf_counter() - t0:.1f} s, load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
