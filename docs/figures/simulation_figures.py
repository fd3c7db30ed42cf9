"""Figures of the nonlinear simulations of the paper's two scenarios (docs/simulation.md).

Writes next to this file:

* ``simulation_hover_arm.png``: scenario 1 (``hover-arm``), baseline vs observer;
* ``simulation_force_track.png``: scenario 2 (``force-track``), baseline,
  feed-forward, observer + feed-forward;
* ``simulation_kick.png``: the first 0.3 s of scenario 2 (the derivative kick);
* ``simulation_derivative_measurement.png``: scenario 1 with the attitude
  derivative on the measurement (docs/assumptions.md §14), where the y/roll cascade
  is unstable.

Deterministic: every curve comes from ``qarm_ctrl.simulation.simulate`` (fast
engine, default tolerances) or from ``qarm_ctrl.closed_loop``; matplotlib's Agg
backend, no metadata.  Prints the numbers quoted in docs/simulation.md.

Run::

    python docs/figures/simulation_figures.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import control  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from qarm_ctrl import closed_loop  # noqa: E402
from qarm_ctrl.controller.blocks import ControllerConfig, disturbance_observer  # noqa: E402
from qarm_ctrl.linear.transfer import q_filter  # noqa: E402
from qarm_ctrl.params import QuadArmParams  # noqa: E402
from qarm_ctrl.simulation import simulate  # noqa: E402

HERE = Path(__file__).resolve().parent
COLORS = {"baseline": "#D55E00", "dob": "#0072B2", "feedforward": "#009E73",
          "dob+feedforward": "#0072B2"}
P = QuadArmParams()
GRAVITY_TORQUE = P.m_2 * P.g * P.L_2 / 2          # amplitude of the arm's gravity moment
M_TOTAL = P.m_q + P.m_1 + P.m_2
# Lever arm of an end-effector force about the system centre of mass, arm hanging.
LEVER = (P.L_1 + P.L_2) - (P.m_1 * P.L_1 / 2 + P.m_2 * (P.L_1 + P.L_2 / 2)) / M_TOTAL


def _save(fig, name: str) -> None:
    fig.savefig(HERE / name, dpi=110, metadata={"Software": None})
    plt.close(fig)
    print(f"wrote {name}")


def _err(r, axis):
    return r[axis] - r[f"{axis}_ref"]


def hover_arm() -> None:
    runs = {c: simulate("hover-arm", controller=c) for c in ("baseline", "dob")}
    t = runs["dob"].t
    fig, ax = plt.subplots(4, 2, figsize=(11, 10.5), sharex=True, constrained_layout=True)
    # Quasi-static prediction: the reaction torque is a sinusoid of amplitude
    # m2 g L2/2 at the arm's instantaneous rate 0.005 t; the linear closed loop
    # (hover, arm hanging) maps it to x with |x <- tau_y_dis (j w)|.
    w = 0.005 * t
    for c, r in runs.items():
        cl = closed_loop(controller=c)
        g = cl[cl.output_labels.index("x"), cl.input_labels.index("tau_y_dis")]
        env = GRAVITY_TORQUE * np.abs(g(1j * np.maximum(w, 1e-4)))
        ax[0, 0].plot(t, _err(r, "x"), color=COLORS[c], lw=0.6, label=c)
        ax[0, 0].plot(t, env, color=COLORS[c], lw=1.2, ls="--",
                      label=f"{c}: linear |x/tau_y_dis(j 0.005t)| x m2 g L2/2")
        ax[0, 1].plot(t, 1e3 * _err(r, "z"), color=COLORS[c], lw=0.8, label=f"{c} z")
        ax[1, 0].plot(t, np.degrees(r["theta"]), color=COLORS[c], lw=0.6, label=f"{c} pitch")
        ax[2, 0].plot(t, r["tau_y_cmd"], color=COLORS[c], lw=0.6, label=f"{c} tau_y_cmd")
        ax[3, 1].plot(t, r["tau_j"], color=COLORS[c], lw=0.6, label=f"{c} tau_j")
        print(f"hover-arm/{c}: {r.message}; " + ", ".join(
            f"{k} {r.metrics[k]:.4g}" for k in ("rms_x_error", "max_abs_x_error",
                                                 "max_abs_pitch_deg", "max_abs_z_error",
                                                 "peak_torque", "peak_rotor_speed")))
        print(f"   max |y error| {np.max(np.abs(_err(r, 'y'))):.1e} m, max |roll| "
              f"{r.metrics['max_abs_roll_deg']:.1e} deg, max |tau_x_cmd| "
              f"{np.max(np.abs(r['tau_x_cmd'])):.1e} N m; peak of linear envelope "
              f"{env.max():.3f} m at t = {t[env.argmax()]:.0f} s")
    ax[0, 0].set_ylabel("x - x_ref [m]")
    ax[0, 0].legend(fontsize=7, loc="upper left")
    ax[0, 1].set_ylabel("z - z_ref [mm]")
    ax[0, 1].legend(fontsize=7)
    ax[0, 1].set_title("y error and roll: round-off only (< 1e-13 m, < 1e-10 deg)", fontsize=8)
    ax[1, 0].set_ylabel("pitch [deg]")
    ax[1, 0].legend(fontsize=7, loc="upper left")
    ax[0, 0].set_ylim(-0.45, 0.62)
    # What the observer estimates (dob run): replay its pitch block on the recorded
    # gyro rate and torque command (dob without feed-forward: tau_com = tau_cmd).
    r = runs["dob"]
    obs = disturbance_observer(q_filter(3.0), P.I_y, axis="pitch", command="tau_y_cmd")
    est = np.squeeze(control.forced_response(obs, t, np.vstack([r["wy"], r["tau_y_cmd"]]))
                     .outputs)
    d_eq = P.I_y * np.gradient(r["wy"], t) - r["tau_y"]
    grav = GRAVITY_TORQUE * np.cos(r["q1"])
    ax[1, 1].plot(t, grav, color="0.6", lw=2.0, label="m2 g (L2/2) cos q1")
    ax[1, 1].plot(t, d_eq, color="k", lw=0.5, label="I_y dw_y/dt - tau_y")
    ax[1, 1].plot(t, est, color=COLORS["dob"], lw=0.6, label="estimate, Q = 3/(s+3)")
    ax[1, 1].plot(t, d_eq - est, color=COLORS["baseline"], lw=0.6,
                  label="left to the PID (I_y dw/dt - tau_y - estimate)")
    ax[1, 1].set_ylim(-0.5, 0.85)
    ax[1, 1].set_ylabel("pitch disturbance [N m]")
    ax[1, 1].legend(fontsize=7, loc="upper left", ncol=2)
    ax[1, 1].set_title("what the observer sees and estimates (dob run, replayed)", fontsize=8)
    for a, b in ((0, 50), (150, 200)):
        m = (t >= a) & (t <= b)
        print(f"   observer {a}-{b} s: rms(estimate - gravity torque) "
              f"{np.sqrt(np.mean((est[m] - grav[m]) ** 2)):.3f} N m, rms(I_y dw/dt - tau_y "
              f"- gravity torque) {np.sqrt(np.mean((d_eq[m] - grav[m]) ** 2)):.1e} N m")
    print(f"   rms(tau_y_cmd + gravity torque) "
          f"{np.sqrt(np.mean((r['tau_y_cmd'] + grav) ** 2)):.1e} N m")
    ax[2, 0].set_ylabel("pitch torque command [N m]")
    ax[2, 0].set_ylim(-0.5, 0.7)
    ax[2, 0].legend(fontsize=7, loc="upper left", ncol=2)
    ax[2, 0].set_title("the two commands coincide (both hold the arm's moment)", fontsize=8)
    for i in range(1, 5):
        ax[2, 1].plot(t, r[f"omega_{i}"], lw=0.6, label=f"rotor {i}")
    ax[2, 1].set_ylabel("rotor speed, dob [rad/s]")
    ax[2, 1].set_ylim(355, 445)
    ax[2, 1].legend(fontsize=7, ncol=4, loc="upper left")
    ax[2, 1].set_title("rotors 2 and 4 coincide (no roll, yaw torque)", fontsize=8)
    ax[3, 0].plot(t, r["q1"], color="k", lw=1.0, label="q1 [rad]")
    ax3 = ax[3, 0].twinx()
    ax3.plot(t, r["dq1"], color="#CC79A7", lw=1.0, label="dq1 [rad/s]")
    ax3.set_ylabel("dq1 [rad/s]", color="#CC79A7")
    ax[3, 0].set_ylabel("q1 [rad] (imposed, from -pi/2)")
    ax[3, 0].legend(fontsize=7, loc="upper left")
    ax[3, 1].set_ylabel("joint torque tau_j [N m]")
    ax[3, 1].set_ylim(-0.5, 0.7)
    ax[3, 1].legend(fontsize=7, loc="upper left", ncol=2)
    for a in ax[3]:
        a.set_xlabel("t [s]")
    for a in ax.flat:
        a.grid(True, alpha=0.3)
    fig.suptitle("hover-arm: hover at (0, 0, 5) m while the joint accelerates at "
                 "0.005 rad/s^2 (Table 3 gains)")
    _save(fig, "simulation_hover_arm.png")


def force_track() -> None:
    ctrls = ("baseline", "feedforward", "dob+feedforward")
    runs = {c: simulate("force-track", controller=c) for c in ctrls}
    nof = simulate("force-track", controller="baseline",
                   overrides={"force.start": [0.0, 0.0, 0.0], "force.end": [0.0, 0.0, 0.0]})
    t = runs["baseline"].t
    fig, ax = plt.subplots(4, 2, figsize=(11, 10.5), constrained_layout=True)
    early, late = t <= 10, t >= 10
    styles = {"baseline": "-", "feedforward": "--", "dob+feedforward": ":"}
    for c, r in runs.items():
        kw = dict(color=COLORS[c], ls=styles[c], lw=1.0, label=c)
        ey = _err(r, "y")
        ax[0, 0].plot(t[early], 1e3 * ey[early], **kw)
        ax[0, 1].plot(t[late], 1e3 * ey[late], **kw)
        ax[1, 0].plot(t, 1e3 * _err(r, "z"), **kw)
        ax[1, 1].plot(t, np.degrees(r["phi"]), **kw)
        ax[2, 0].plot(t, np.abs(r["tau_x_cmd"]), **kw)
        m = t >= 1.0
        tau = np.sqrt(r["tau_x_cmd"] ** 2 + r["tau_y_cmd"] ** 2 + r["tau_z_cmd"] ** 2)
        print(f"force-track/{c}: {r.message}; " + ", ".join(
            f"{k} {r.metrics[k]:.4g}" for k in ("rms_y_error", "max_abs_y_error",
                                                 "max_abs_x_error", "max_abs_z_error",
                                                 "max_abs_roll_deg", "rms_torque",
                                                 "peak_torque", "saturation_time")))
        print(f"   rms y error over t >= 10 s {np.sqrt(np.mean(ey[late] ** 2)):.3g} m; "
              f"y error at 200 s {ey[-1]:.3g} m; roll at 200 s {np.degrees(r['phi'][-1]):.4f}"
              f" deg; tau_x_cmd at 200 s {r['tau_x_cmd'][-1]:.4f} N m; rms |tau| over "
              f"t >= 1 s {np.sqrt(np.mean(tau[m] ** 2)):.4f} N m, peak {tau[m].max():.4f}; "
              f"max |tau_j| {np.max(np.abs(r['tau_j'])):.1e} N m")
    ey0 = _err(nof, "y")
    ax[0, 0].plot(t[early], 1e3 * ey0[early], color="0.5", lw=2.5, alpha=0.5,
                  label="baseline, no force")
    ax[0, 1].plot(t[late], 1e3 * ey0[late], color="0.5", lw=2.5, alpha=0.5,
                  label="baseline, no force")
    print(f"force-track/baseline without the force: rms y error {nof.metrics['rms_y_error']:.4g}"
          f" m, max {nof.metrics['max_abs_y_error']:.4g} m, y error at 200 s {ey0[-1]:.3g} m")
    T_hover = M_TOTAL * P.g
    ax[1, 1].plot(t, np.degrees(np.arcsin(runs["baseline"]["fe_y"] / T_hover)), color="0.5",
                  lw=2.5, alpha=0.5, label="asin(F_y / weight)")
    ax[0, 0].set_ylabel("y - y_ref [mm]")
    ax[0, 0].set_title("first 10 s: the ramp-tracking transient", fontsize=8)
    ax[0, 0].legend(fontsize=7)
    ax[0, 1].set_ylabel("y - y_ref [mm]")
    ax[0, 1].set_title("10 to 200 s (x error: < 1e-13 m in every run)", fontsize=8)
    ax[0, 1].legend(fontsize=7)
    ax[1, 0].set_ylabel("z - z_ref [mm]")
    ax[1, 0].legend(fontsize=7)
    ax[1, 1].set_ylabel("roll [deg] (pitch < 1e-10 deg)")
    ax[1, 1].legend(fontsize=7, loc="lower right")
    ax[2, 0].set_yscale("log")
    ax[2, 0].set_xscale("symlog", linthresh=0.1)
    ax[2, 0].set_ylim(1e-3, 100)
    ax[2, 0].set_ylabel("|roll torque command| [N m]")
    ax[2, 0].annotate("t = 0 derivative kick: 37.2 N m\n(k_d phi_d(0+)/tau_f + k_p phi_d)",
                      xy=(0, 37.17), xytext=(0.5, 20), fontsize=8,
                      arrowprops=dict(arrowstyle="->"))
    ax[2, 0].plot(t, LEVER * runs["baseline"]["fe_y"], color="0.5", lw=2.5, alpha=0.5,
                  label=f"{LEVER:.4f} m x F_y (the force moment)")
    print(f"lever arm of the force about the system CoM: {LEVER:.4f} m")
    ax[2, 0].legend(fontsize=7, loc="lower left")
    r = runs["baseline"]
    for i in range(1, 5):
        ax[2, 1].plot(t, r[f"omega_{i}"], lw=0.8, label=f"rotor {i}")
    ax[2, 1].set_xscale("symlog", linthresh=0.1)
    ax[2, 1].set_ylabel("rotor speed, baseline [rad/s]")
    ax[2, 1].axhline(P.omega_max, color="k", lw=0.6, ls="--")
    ax[2, 1].annotate("saturated at t = 0\n(rotor 2 at 700, rotor 4 at 0)", xy=(0, 700),
                      xytext=(0.3, 560), fontsize=8, arrowprops=dict(arrowstyle="->"))
    ax[2, 1].legend(fontsize=7, ncol=4, loc="lower right")
    ax[3, 0].plot(t, r["fe_y"], color="k", lw=1.2, label="F_ext,y (applied to the end effector)")
    ax[3, 0].set_ylabel("force [N]")
    ax[3, 0].legend(fontsize=7)
    ax[3, 1].plot(t, np.degrees(r["q1"]), color="k", lw=1.2, label="q1 (held)")
    ax[3, 1].set_ylim(-91, -89)
    ax[3, 1].set_ylabel("q1 [deg]")
    tj = max(np.max(np.abs(rr["tau_j"])) for rr in runs.values())
    ax[3, 1].set_title(f"joint: q1 = -90 deg; |tau_j| < {tj:.0e} N m in every run "
                       "(the force is along the joint axis)", fontsize=8)
    ax[3, 1].legend(fontsize=7, loc="lower right")
    for a in (ax[3, 0], ax[3, 1], ax[1, 0], ax[1, 1], ax[2, 0], ax[2, 1], ax[0, 1]):
        a.set_xlabel("t [s]")
    ax[0, 0].set_xlabel("t [s]")
    for a in ax.flat:
        a.grid(True, alpha=0.3)
    fig.suptitle("force-track: y at 0.1 m/s while F_ext,y ramps 0.001 -> 0.2 N "
                 "(Table 4 gains, arm held hanging)")
    _save(fig, "simulation_force_track.png")


def kick() -> None:
    runs = {c: simulate("force-track", controller=c, duration=0.3, output_dt=1e-4)
            for c in ("baseline", "dob+feedforward")}
    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True, constrained_layout=True)
    for c, r in runs.items():
        t = r.t
        ls = "-" if c == "baseline" else ":"
        ax[0, 0].plot(t, np.degrees(r["phi_d"]), color=COLORS[c], ls=ls, label=f"{c} phi_d")
        ax[0, 0].plot(t, np.degrees(r["phi"]), color="k", ls=ls, lw=0.8, label=f"{c} phi")
        ax[0, 1].plot(t, r["tau_x_cmd"], color=COLORS[c], ls=ls, label=f"{c} tau_x_cmd")
        ax[0, 1].plot(t, r["tau_x"], color="k", ls=ls, lw=0.8, label=f"{c} tau_x achieved")
        ax[1, 1].plot(t, r["T"], color="k", ls=ls, lw=0.8, label=f"{c} T achieved")
        ax[1, 1].plot(t, r["T_cmd"], color=COLORS[c], ls=ls, label=f"{c} T_cmd")
        sat = r["saturated"] > 0.5
        idx = np.nonzero(sat)[0]
        print(f"kick/{c}: tau_x_cmd(0) {r['tau_x_cmd'][0]:.3f} N m, achieved {r['tau_x'][0]:.3f}"
              f" N m; phi_d(0) {np.degrees(r['phi_d'][0]):.4f} deg; T(0) {r['T'][0]:.2f} N vs "
              f"T_cmd {r['T_cmd'][0]:.2f} N; saturated from {t[idx[0]]:.4f} to {t[idx[-1]]:.4f}"
              f" s ({idx.size} of the 1e-4 s samples, contiguous: "
              f"{idx[-1] - idx[0] + 1 == idx.size}); min roll {np.degrees(r['phi'].min()):.3f} "
              f"deg at t = {t[r['phi'].argmin()]:.3f} s; max |wx| {np.max(np.abs(r['wx'])):.3f}"
              " rad/s")
    r = runs["baseline"]
    for i in range(1, 5):
        ax[1, 0].plot(r.t, r[f"omega_{i}"], lw=1.0, label=f"rotor {i}")
    ax[1, 0].fill_between(r.t, 0, 720, where=r["saturated"] > 0.5, color="0.85",
                          label="saturated")
    ax[1, 0].set_ylim(-10, 720)
    ax[1, 0].set_ylabel("rotor speed, baseline [rad/s]")
    ax[1, 0].legend(fontsize=7, ncol=3)
    ax[0, 0].set_ylabel("roll [deg]")
    ax[0, 0].legend(fontsize=7)
    ax[0, 1].set_ylabel("roll torque [N m]")
    ax[0, 1].legend(fontsize=7)
    ax[1, 1].set_ylabel("thrust [N]")
    ax[1, 1].legend(fontsize=7)
    for a in ax[1]:
        a.set_xlabel("t [s]")
    for a in ax.flat:
        a.grid(True, alpha=0.3)
    fig.suptitle("force-track, first 0.3 s: the step of phi_d at t = 0 through the filtered "
                 "derivative k_d s/(tau_f s + 1)")
    _save(fig, "simulation_kick.png")


def derivative_measurement() -> None:
    cfg = ControllerConfig(derivative="measurement")
    runs = {c: simulate("hover-arm", controller=c, config=cfg) for c in ("baseline", "dob")}
    cl = closed_loop(controller="baseline", config=cfg)
    growth = float(cl.poles().real.max())
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.8), constrained_layout=True)
    for c, r in runs.items():
        t = r.t
        ax[0].semilogy(t, np.abs(_err(r, "y")) + 1e-20, color=COLORS[c], lw=0.6, label=c)
        ax[1].semilogy(t, np.degrees(np.abs(r["phi"])) + 1e-20, color=COLORS[c], lw=0.6,
                       label=c)
        ax[2].plot(t, _err(r, "x"), color=COLORS[c], lw=0.6, label=c)
        if r.meta["status"]:
            for a in ax:
                a.axvline(t[-1], color=COLORS[c], ls=":", lw=1)
            ax[1].annotate(f"{c} stopped at {t[-1]:.2f} s\n(step budget spent)", xy=(t[-1], 1),
                           xytext=(15, 30), fontsize=7, arrowprops=dict(arrowstyle="->"))
        env = [np.max(np.abs(_err(r, "y")[(t >= a) & (t < a + 10)])) for a in (100, 130)]
        print(f"derivative on the measurement, {c}: {r.message}; meta "
              f"{ {k: r.meta[k] for k in ('accepted_steps', 'rejected_steps', 'forced_steps')} }"
              f"; max |roll| {r.metrics['max_abs_roll_deg']:.1f} deg, max |y error| "
              f"{r.metrics['max_abs_y_error']:.3f} m, max |x error| "
              f"{r.metrics['max_abs_x_error']:.3f} m, max |pitch| "
              f"{r.metrics['max_abs_pitch_deg']:.2f} deg, rms x {r.metrics['rms_x_error']:.3g} m"
              f"; y-envelope growth 100-140 s {np.log(env[1] / env[0]) / 30:.3f} /s")
    t = runs["dob"].t
    ref = 1e-14 * np.exp(growth * (t - 60))
    ax[0].semilogy(t, ref, color="k", ls="--", lw=1,
                   label=f"exp({growth:.4f} t): rightmost linear pole")
    print(f"rightmost pole, baseline, derivative on the measurement: {growth:.4f} rad/s")
    ax[0].set_ylim(1e-18, 10)
    ax[1].set_ylim(1e-18, 1e3)
    ax[0].set_ylabel("|y - y_ref| [m]")
    ax[1].set_ylabel("|roll| [deg]")
    ax[2].set_ylabel("x - x_ref [m]")
    for a in ax:
        a.set_xlabel("t [s]")
        a.legend(fontsize=7, loc="upper left")
        a.grid(True, alpha=0.3)
    fig.suptitle("hover-arm with the attitude derivative on the measurement: the y/roll "
                 "cascade grows from round-off")
    _save(fig, "simulation_derivative_measurement.png")


def main() -> None:
    plt.rcParams.update({"font.size": 9})
    hover_arm()
    force_track()
    kick()
    derivative_measurement()


if __name__ == "__main__":
    main()
