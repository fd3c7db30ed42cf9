r"""The MPC in the nonlinear simulation (issue 16 item 3; docs/mpc.md §7).

* :class:`MPCHook`: the fast engine's Python sampled-controller hook
  (``simulate(scenario, design=..., controller_hook=MPCHook(mpc))``, mode
  ``"cascade"``: the MPC's wrench goes straight to the mixer; the integration between
  samples stays compiled).  The same :class:`~qarm_ctrl.mpc.MPC` object, so the same
  QP, estimator and law as the analysis (one definition, two uses).
* :func:`simulate_sampled`: a second, independent sampled simulation of the same
  closed loop (fixed-step RK4 on :func:`~qarm_ctrl.model.coupled.prescribed_state_derivative`
  between samples, the mixer's saturation from :func:`~qarm_ctrl.controller.mixer.mix`),
  to check the engine's hook against and to run the MPC where the hook is absent.
* :func:`simulate_mpc`: the scenario through the engine's hook.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

__all__ = ["MPCHook", "simulate_sampled", "simulate_mpc", "sampled_metrics"]


class MPCHook:
    """The fast engine's sampled-controller hook around one :class:`MPC` object.

    Parameters
    ----------
    mpc : MPC
        Called at its ``config.sample_time``; reset at the start of each run.
    computation_delay : bool
        Apply each sample's wrench one sample later (the engine's option).

    Attributes
    ----------
    rate : float
        [Hz], ``1 / mpc.config.sample_time``.
    mode : str
        ``"cascade"``: the output is the wrench ``(T, tau_x, tau_y, tau_z)`` [N, N m].
    """

    mode = "cascade"

    def __init__(self, mpc, *, computation_delay: bool = False):
        self.mpc = mpc
        self.rate = 1.0 / mpc.config.sample_time
        self.computation_delay = bool(computation_delay)

    def reset(self) -> None:
        """Reset the MPC (observer, warm start, counters) before a run."""
        self.mpc.reset()

    def __call__(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """One sample: the wrench for the plant state ``x`` (14,) (with the design's
        ``digital.estimation = "estimators"``, the estimates of its 12 rigid-body states)
        and reference ``ref`` (7,) = ``(x, y, z, vx, vy, vz, psi)`` [m, m/s, rad] at
        time ``t`` [s].

        Parameters
        ----------
        t : float
        x : ndarray, shape (14,)
        ref : ndarray, shape (7,)
        """
        v = ref[3:6]
        return self.mpc.step(x[:12], position=ref[:3], psi=float(ref[6]),
                             velocity=v if np.any(v) else None)


def _rk4_sample(x, t, h, substeps, U, tq, sig, p):
    """``substeps`` classical RK4 steps of the plant over one sample, wrench ``U`` held,
    the joint acceleration and the end-effector force (the scenario's signals ``sig``)
    evaluated at each stage's time."""
    from qarm_ctrl.model.coupled import prescribed_state_derivative

    head = np.concatenate([U[:1], U[1:] + tq])

    def f(s, ts):
        u = np.concatenate([head, sig["ddq1"](ts), sig["fe_x"](ts), sig["fe_y"](ts),
                            sig["fe_z"](ts)])
        return prescribed_state_derivative(s, u, p)[0]

    for i in range(substeps):
        ta = t + i * h
        k1 = f(x, ta)
        k2 = f(x + 0.5 * h * k1, ta + 0.5 * h)
        k3 = f(x + 0.5 * h * k2, ta + 0.5 * h)
        k4 = f(x + h * k3, ta + h)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def simulate_sampled(scenario, mpc, *, duration: float | None = None, substeps: int = 10,
                     saturate: bool = True) -> dict:
    """The MPC flying a scenario on the nonlinear model, independent of the engine.

    At each sample ``t_k = k Ts`` the MPC reads the true state (this simulation has no
    sensors or estimators; :func:`simulate_mpc` flies them) and the scenario's
    reference; its wrench goes through the mixer (speed limits when ``saturate``) and is
    held; ``substeps`` classical RK4 steps integrate the plant with the joint
    acceleration imposed, the end-effector force and the disturbance torque of the
    scenario (the force evaluated at each RK4 stage).

    Parameters
    ----------
    scenario : str or Scenario
    mpc : MPC
        Reset first.
    duration : float, optional
        Overrides the scenario's [s].
    substeps : int
        RK4 steps per sample, >= 1.
    saturate : bool
        Apply the rotor-speed limits in the mixer.

    Returns
    -------
    dict
        ``t`` (n + 1,) sample times [s]; ``x`` (n + 1, 14) plant states; ``u`` (n, 4)
        the applied wrench (after the mixer); ``ref`` (n + 1, 7); ``stats``; ``metrics``
        (:func:`sampled_metrics`); ``solve_times`` [s]; ``wall_time`` [s].

    Raises
    ------
    ValueError
        If the vehicle has a rotor lag (``params.tau_m > 0``: not modelled here), the
        scenario a wall or wind (not modelled here either), or ``substeps`` < 1.
    """
    from qarm_ctrl.controller.mixer import mix
    from qarm_ctrl.simulation.scenarios import load_scenario

    p = mpc.params
    if getattr(mpc, "mode", "") == "position":
        raise ValueError("simulate_sampled: the position MPC needs the compiled attitude "
                         "loop inside; use simulate_mpc (the engine)")
    if p.tau_m > 0:
        raise ValueError("simulate_sampled: params.tau_m > 0 (rotor lag) is not modelled "
                         "here; use simulate_mpc (the engine)")
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps = {substeps!r}: must be an integer >= 1")
    sc = load_scenario(scenario)
    if duration is not None:
        sc = sc.replace(duration=float(duration))
    for key in ("contact", "wind"):
        if getattr(sc, key) is not None:
            raise ValueError(f"simulate_sampled: scenario {sc.name!r} has a [{key}] table, "
                             "not modelled here; use simulate_mpc (the engine)")
    sig = sc.signals()
    Ts = mpc.config.sample_time
    n = int(math.floor(sc.duration / Ts + 1e-9))
    h = Ts / substeps
    tq = np.array(sc.torque_disturbance, dtype=float)
    x = sc.initial_state()
    X, U, R = np.empty((n + 1, 14)), np.empty((n, 4)), np.empty((n + 1, 7))
    hook = MPCHook(mpc)
    hook.reset()
    t0 = time.perf_counter()
    for k in range(n + 1):
        t = k * Ts
        R[k] = [float(sig[s](t)[0]) for s in ("x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref",
                                             "vz_ref", "psi_ref")]
        X[k] = x
        if k == n:
            break
        u = hook(t, x.copy(), R[k])
        Ua = mix(u, p, saturate=saturate).U if saturate else u
        U[k] = Ua
        x = _rk4_sample(x, t, h, substeps, Ua, tq, sig, p)
        if not np.all(np.isfinite(x)):
            X, U, R, n = X[:k + 2], U[:k + 1], R[:k + 2], k + 1
            X[-1] = x
            break
    wall = time.perf_counter() - t0
    t = np.arange(X.shape[0]) * Ts
    out = {"t": t, "x": X, "u": U, "ref": R, "stats": mpc.stats.to_dict(),
           "solve_times": np.array(mpc.solve_times), "wall_time": wall}
    out["metrics"] = sampled_metrics(t, X, U, R)
    return out


def sampled_metrics(t, x, u, ref) -> dict:
    """Table 5's metrics from sampled histories (trapezoidal means over the run).

    Parameters
    ----------
    t : ndarray, shape (n + 1,)
    x : ndarray, shape (n + 1, 14)
    u : ndarray, shape (n, 4)
        The wrench held over each sample.
    ref : ndarray, shape (n + 1, 7)

    Returns
    -------
    dict
        ``rms_x_error, rms_y_error, rms_z_error`` [m], ``max_abs_pitch_deg``,
        ``max_abs_roll_deg`` [deg], ``rms_torque`` [N m] (norm of the torque, held
        values), ``max_abs_x_error``, ``max_abs_y_error`` [m].
    """
    span = t[-1] - t[0]
    e = x[:, :3] - ref[:, :3]

    def rms(v):
        return float(math.sqrt(np.trapezoid(v**2, t) / span))

    tau = np.linalg.norm(u[:, 1:], axis=1)
    return {"rms_x_error": rms(e[:, 0]), "rms_y_error": rms(e[:, 1]),
            "rms_z_error": rms(e[:, 2]),
            "max_abs_x_error": float(np.abs(e[:, 0]).max()),
            "max_abs_y_error": float(np.abs(e[:, 1]).max()),
            "max_abs_roll_deg": float(np.degrees(np.abs(x[:, 3]).max())),
            "max_abs_pitch_deg": float(np.degrees(np.abs(x[:, 4]).max())),
            "rms_torque": float(math.sqrt(np.sum(tau**2) / tau.size))}


def simulate_mpc(scenario, mpc=None, *, design=None, sample_time: float | None = None,
                 computation_delay: bool = False, **kwargs):
    """The MPC flying a scenario in the fast engine, through its sampled-controller hook.

    ``Design(controller="mpc").simulate(scenario)`` calls this with ``mpc=None``.

    Parameters
    ----------
    scenario : str or Scenario
    mpc : MPC or PositionMPC, optional
        The controller; by default a fresh one from the design
        (:meth:`~qarm_ctrl.design.Design.mpc_controller`).  A
        :class:`~qarm_ctrl.mpc.PositionMPC` is the hook itself (mode ``"position"``),
        the design's attitude PID + DOB (its gains and config; ``controller="dob"``)
        running inside, compiled.
    design : Design, optional
        For the vehicle (and, with ``mpc=None``, the MPC's settings); a design with the
        MPC's ``params`` by default.  One of ``mpc`` and ``design`` is needed.
    sample_time : float, optional
        The MPC's sample time [s] (replaces ``design.mpc.sample_time``; with ``mpc=None``
        only): a campaign's ``simulate.sample_time``.
    computation_delay : bool
        Apply each sample's wrench one sample later (:class:`MPCHook`).
    **kwargs
        Passed to :func:`qarm_ctrl.simulation.engine.simulate` (``duration``,
        ``output_dt``, ...; not ``controller_hook``).

    Returns
    -------
    SimulationResult
        ``controller = "mpc"``, with ``meta["mpc"]``: the MPC's settings
        (``config``), counters and solve times (median, 99th percentile, worst [s],
        wall time inside :meth:`MPC.step`).

    Raises
    ------
    ValueError
        If neither ``mpc`` nor ``design`` is given, or ``sample_time`` with ``mpc``.
    """
    from qarm_ctrl.simulation.engine import simulate

    if mpc is None:
        if design is None:
            raise ValueError("simulate_mpc: give mpc= or design= (an MPC design)")
        if sample_time is not None:
            design = design.replace(**{"mpc.sample_time": float(sample_time)},
                                    source="simulate(sample_time=)")
        mpc = design.mpc_controller()
    elif sample_time is not None:
        raise ValueError("simulate_mpc: sample_time is the MPC's config.sample_time; give "
                         "it with design= (mpc=None), not with mpc=")
    if design is None:
        from qarm_ctrl.design import Design
        design = Design(params=mpc.params)
    kwargs.pop("controller", None)
    if getattr(mpc, "mode", "") == "position":      # the hook itself; PID + DOB inside
        mpc.computation_delay = bool(computation_delay)
        hook = mpc
    else:
        hook = MPCHook(mpc, computation_delay=computation_delay)
    r = simulate(scenario, design=design, controller="dob", controller_hook=hook, **kwargs)
    st = np.array(mpc.solve_times)
    r = dataclasses.replace(r, controller="mpc")
    r.meta["mpc"] = {"config": mpc.config.to_dict(), **mpc.stats.to_dict(),
                     "solve_time_median_s": float(np.median(st)) if st.size else math.nan,
                     "solve_time_p99_s": float(np.percentile(st, 99)) if st.size else math.nan,
                     "solve_time_max_s": float(st.max()) if st.size else math.nan}
    return r
