"""The complementary filter's bandwidth trade-off with the default sensors: the tilt
estimate's standard deviation from the white noise (its linear block and the
densities, integrated over 0..f_s/2) and the error left after 1 s of a 5 deg tilt the
accelerometer cannot see; then a run of the full sensor model (bias walks, turn-on
biases) at rest, 200 s at 1 kHz (docs/sensing.md).

    python examples/complementary_filter_noise.py
"""

import os

import control
import numpy as np
from scipy.integrate import quad

from qarm_ctrl.sensing import ComplementaryFilter, SensorSuite
from qarm_ctrl.sensing.kernels import complementary_arrays, complementary_run_kernel

G = 9.81


def main():
    suite = SensorSuite(seed=1)
    ng, na = suite.gyro.noise_density, suite.accel.noise_density
    print("tilt bandwidth [rad/s] | sigma(theta_hat) white [deg] | 5 deg unseen for 1 s [deg]")
    for wc in (0.1, 0.2, 0.5, 1.0, 2.0, 5.0):
        lin = ComplementaryFilter(tilt_bandwidth=wc, g=G).linear_block()
        i_w = list(lin.input_labels).index("wy_gyro")
        i_f = list(lin.input_labels).index("fx_acc")
        o = list(lin.output_labels).index("theta_hat")

        def psd(f, lin=lin, i_w=i_w, i_f=i_f, o=o):
            H = lin(2j * np.pi * f)
            return abs(H[o, i_w]) ** 2 * ng**2 + abs(H[o, i_f]) ** 2 * na**2

        var = quad(psd, 0.0, suite.gyro.rate / 2, limit=400, points=[wc / 2 / np.pi])[0]
        low_pass = -G * control.ss2tf(lin[o, i_f])
        _, y = control.step_response(low_pass, T=np.linspace(0.0, 1.0, 101))
        print(f"{wc:22.1f} | {np.degrees(np.sqrt(var)):28.4f} | {5 * y[-1]:26.2f}")

    cf = ComplementaryFilter(g=G, rate=suite.gyro.rate)
    duration = 200.0
    gy, ac, hd = (suite.stream(s, duration) for s in ("gyro", "accel", "heading"))
    n = len(gy)
    u = np.zeros((n, 7))
    u[:, 0:3] = gy.measure(slice(None), np.zeros((n, 3)))
    u[:, 3:6] = ac.measure(slice(None), np.tile([0.0, 0.0, G], (n, 1)))
    per = round(suite.gyro.rate / suite.heading.rate)
    u[:, 6] = hd.measure(slice(None), np.zeros(len(hd)))[np.arange(n) // per]
    xs = np.empty((n, 6))
    complementary_run_kernel(cf.hover_state(), u, *complementary_arrays(cf), xs)
    late = slice(n // 2, None)
    print(f"\nat rest, default sensors (seed 1), {duration:g} s at {cf.rate:g} Hz, "
          f"tilt bandwidth {cf.tilt_bandwidth} rad/s, second half:")
    print("  std  phi, theta, psi [deg]:", np.round(np.degrees(xs[late, 0:3].std(axis=0)), 4))
    print("  mean phi, theta, psi [deg]:", np.round(np.degrees(xs[late, 0:3].mean(axis=0)), 4))
    print("  accelerometer bias / g, mean (roll: b_y/g, pitch: -b_x/g) [deg]:",
          np.round(np.degrees(np.array([ac.bias[late, 1].mean(), -ac.bias[late, 0].mean()])
                              / G), 4))
    print("  gyro-bias estimate error at the end [deg/s]:",
          np.round(np.degrees(xs[-1, 3:6] - gy.bias[-1]), 4),
          " true bias:", np.round(np.degrees(gy.bias[-1]), 3))
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
