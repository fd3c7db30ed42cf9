r"""The unconstrained MPC as an LTI controller: its loops, margins and linear runs.

One definition, two uses: the matrices here are those the :class:`~qarm_ctrl.mpc.MPC`
object solves its QP with (``mpc.K``, ``mpc.P``, its estimator and steady-state target
map, :meth:`~qarm_ctrl.mpc.controller.MPC.lti_law`); nothing is recomputed.

* :func:`discrete_plant`: the vehicle's hover linearisation (with the rotor lag when
  ``params.tau_m > 0``: the MPC does not model it, the plant has it) discretised with
  the exact ZOH at the MPC's sample time, inputs the wrench and the disturbances.
* :func:`loop_at`: the loop broken at one wrench input (``T``, ``tau_x``, ``tau_y``,
  ``tau_z``, the analysis points of the cascade's wiring), the others closed: a
  discrete SISO ``control.StateSpace`` for :func:`~qarm_ctrl.analysis.margins.allmargin`.
* :func:`margins`: :func:`~qarm_ctrl.analysis.margins.allmargin` at each point.
* :func:`simulate_linear`: the MPC (its QP, every step) or its LTI law in closed loop
  with :func:`discrete_plant`, under constant disturbances (docs/mpc.md §4-§5).

The position-loop MPC (:class:`~qarm_ctrl.mpc.PositionMPC`, ``scope = "position"``) is
analysed by the same functions: its law :meth:`~qarm_ctrl.mpc.PositionMPC.lti_law` on
:func:`~qarm_ctrl.mpc.position.inner_plant` (the attitude PID + DOB closed around the
vehicle), broken at its outputs ``T, phi_d, theta_d`` (:data:`POSITION_POINTS`).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from qarm_ctrl.mpc.model import INPUTS, STATES, zoh

__all__ = ["POINTS", "POSITION_POINTS", "points_of", "discrete_plant", "lti_system",
           "closed_loop_matrix", "closed_loop", "sensitivity", "MPC_LOOP_OUTPUTS",
           "robustness_map", "MPCRobustnessMap",
           "loop_at", "margins", "survey", "campaign_prediction", "simulate_linear"]

#: The analysis points of the MPC's loop: its four wrench outputs.
POINTS = INPUTS
#: The analysis points of the position MPC's loop: its outputs (thrust, roll and pitch
#: set points; ``psi_d`` is the yaw reference, not fed back).
POSITION_POINTS = ("T", "phi_d", "theta_d")


def points_of(mpc) -> tuple[str, ...]:
    """The analysis points of ``mpc``'s loop: :data:`POINTS` or, for a position MPC,
    :data:`POSITION_POINTS`.

    Parameters
    ----------
    mpc : MPC or PositionMPC
    """
    return POSITION_POINTS if getattr(mpc, "mode", "") == "position" else POINTS
_DIST = ("fe_x", "fe_y", "fe_z", "tau_dx", "tau_dy", "tau_dz")


def discrete_plant(mpc, q1: float | None = None, params=None) -> control.StateSpace:
    """The plant the MPC controls, linear, ZOH at its sample time.

    Parameters
    ----------
    mpc : MPC
        Its ``params``, ``config.q1`` and ``config.sample_time`` are used.
    q1 : float, optional
        Arm angle [rad] of the plant's linearisation (the MPC's model stays at
        ``config.q1``); ``config.q1`` by default.
    params : QuadArmParams, optional
        The plant's vehicle (a campaign's sample; the MPC's model keeps its own
        ``mpc.params``); ``mpc.params`` by default.

    Returns
    -------
    control.StateSpace
        Discrete (``dt`` = the sample time); inputs ``T, tau_x, tau_y, tau_z`` (wrench
        deviations from the trim) then ``fe_x, fe_y, fe_z`` (end-effector force, world
        axes [N]) and ``tau_dx, tau_dy, tau_dz`` (body disturbance torques [N m], entering
        as the wrench's torques); outputs the 12 rigid-body states (deviations); states
        those and the rotor speeds when ``params.tau_m > 0`` (the disturbance torques
        then bypass the rotors).
    """
    from qarm_ctrl.linear.linearize import linearize_hover

    p, cfg = (mpc.params if params is None else params), mpc.config
    q1 = cfg.q1 if q1 is None else float(q1)
    lin_r = linearize_hover(p, q1=q1, joint="locked", rotors=True)
    lin = linearize_hover(p, q1=q1, joint="locked")
    A = np.asarray(lin_r.A)
    n = A.shape[0]
    Bw = np.asarray(lin_r.B)[:, [lin_r.input_labels.index(k) for k in INPUTS]]
    Bf = np.asarray(lin_r.B)[:, [lin_r.input_labels.index(k) for k in _DIST[:3]]]
    Bt = np.zeros((n, 3))
    Bt[:12] = np.asarray(lin.B)[:, [lin.input_labels.index(k) for k in INPUTS[1:]]]
    Ad, Bd = zoh(A, np.hstack([Bw, Bf, Bt]), cfg.sample_time)
    C = np.eye(n)[:12]
    return control.ss(Ad, Bd, C, np.zeros((12, 10)), cfg.sample_time,
                      states=list(lin_r.state_labels), inputs=list(INPUTS + _DIST),
                      outputs=list(STATES), name="plant_d")


def lti_system(mpc) -> control.StateSpace:
    r"""The unconstrained MPC law as a discrete ``control.StateSpace``.

    Parameters
    ----------
    mpc : MPC

    Returns
    -------
    control.StateSpace
        Inputs the 12 measured state deviations then the reference deviations
        ``r_x, r_y, r_z, r_psi``; outputs the wrench deviations ``T .. tau_z``; states
        the disturbance estimator's (none for ``disturbance="none"``).
        :math:`\delta u = C_c\xi + D_c\,\delta x + M_r r`,
        :math:`\xi^+ = A_c\xi + B_c\,\delta x + G_u M_r r`.
    """
    law = mpc.lti_law()
    nxi = law.A_c.shape[0]
    est = mpc.estimator
    Gu = est.G_u if est is not None else np.zeros((0, 4))
    B = np.hstack([law.B_c, Gu @ law.M_r]) if nxi else np.zeros((0, 16))
    D = np.hstack([law.D_c, law.M_r])
    return control.ss(law.A_c, B, law.C_c, D, law.sample_time,
                      inputs=list(STATES) + ["r_x", "r_y", "r_z", "r_psi"],
                      outputs=list(INPUTS),
                      states=[f"xi_{i}" for i in range(nxi)], name="mpc_lti")


def _open_loop(mpc, q1=None, params=None, delay=False):
    """(A, B, C) of the series controller * plant, the MPC's outputs in -> its outputs
    out (positive feedback closes it), reference off; with ``delay`` the outputs reach
    the plant one sample late (delay states after the plant's).  The whole-cascade MPC
    on :func:`discrete_plant` (four wrench channels), the position MPC on
    :func:`~qarm_ctrl.mpc.position.inner_plant` (three: thrust, roll and pitch set
    points; ``psi_d`` held at the reference)."""
    if getattr(mpc, "mode", "") == "position":
        from qarm_ctrl.mpc.position import _IXP, inner_plant

        G, law = inner_plant(mpc, q1, params), mpc.lti_law()
        Ag, Bg, Cg = np.asarray(G.A), np.asarray(G.B)[:, :3], np.asarray(G.C)[_IXP]
        Ak, Bk, Ck, Dk = law.A_c, law.B_c, law.C_c, law.D_c
    else:
        G, K = discrete_plant(mpc, q1, params), lti_system(mpc)
        Ag, Bg, Cg = np.asarray(G.A), np.asarray(G.B)[:, :4], np.asarray(G.C)
        Ak, Bk, Ck, Dk = (np.asarray(K.A), np.asarray(K.B)[:, :12], np.asarray(K.C),
                          np.asarray(K.D)[:, :12])
    m = Bg.shape[1]
    if delay:
        n = Ag.shape[0]
        Ag = np.block([[Ag, Bg], [np.zeros((m, n + m))]])
        Bg = np.vstack([np.zeros((n, m)), np.eye(m)])
        Cg = np.hstack([Cg, np.zeros((Cg.shape[0], m))])
    ng, nk = Ag.shape[0], Ak.shape[0]
    A = np.block([[Ag, np.zeros((ng, nk))], [Bk @ Cg, Ak]])
    B = np.vstack([Bg, np.zeros((nk, m))])
    C = np.hstack([Dk @ Cg, Ck])
    return A, B, C


def closed_loop_matrix(mpc, q1: float | None = None, *, params=None,
                       delay: bool = False) -> np.ndarray:
    """The state matrix of the linear closed loop (plant states then the estimator's).

    Parameters
    ----------
    mpc : MPC
    q1 : float, optional
        The plant's arm angle [rad] (:func:`discrete_plant`).
    params : QuadArmParams, optional
        The plant's vehicle (:func:`discrete_plant`).
    delay : bool
        One sample of computation delay between the law and the plant.
    """
    A, B, C = _open_loop(mpc, q1, params, delay)
    return A + B @ C


def closed_loop(mpc, q1: float | None = None) -> control.StateSpace:
    """The discrete linear closed loop of the unconstrained law and the plant.

    Parameters
    ----------
    mpc : MPC
    q1 : float, optional
        The plant's arm angle [rad] (:func:`discrete_plant`).

    Returns
    -------
    control.StateSpace
        Inputs ``T_dis .. tau_z_dis`` (wrench perturbations added at the plant's input;
        a position MPC: ``T_dis, phi_d_dis, theta_d_dis``); outputs the plant's 12
        state deviations (a position MPC: those of its
        :func:`~qarm_ctrl.mpc.position.inner_plant`) then the law's outputs; states the
        plant's then the estimator's.
    """
    pts = points_of(mpc)
    A, B, C = _open_loop(mpc, q1)
    n = A.shape[0]
    if getattr(mpc, "mode", "") == "position":
        from qarm_ctrl.mpc.position import inner_plant

        Cx = np.zeros((12, n))
        Cg = np.asarray(inner_plant(mpc, q1).C)
        Cx[:, :Cg.shape[1]] = Cg
    else:
        Cx = np.zeros((12, n))
        Cx[:, :12] = np.eye(12)
    m = len(pts)
    return control.ss(A + B @ C, B, np.vstack([Cx, C]), np.zeros((12 + m, m)),
                      mpc.config.sample_time, inputs=[f"{p}_dis" for p in pts],
                      outputs=list(STATES) + list(pts), name="mpc_closed_loop")


def loop_at(mpc, point: str, q1: float | None = None, *, params=None,
            delay: bool = False) -> control.StateSpace:
    """The loop broken at one wrench input, the other three closed.

    Parameters
    ----------
    mpc : MPC or PositionMPC
    point : {"T", "tau_x", "tau_y", "tau_z"}
        A position MPC: ``"T"``, ``"phi_d"``, ``"theta_d"``.
    q1 : float, optional
        The plant's arm angle [rad] (:func:`discrete_plant`); the law is the MPC's,
        designed at ``config.q1``.
    params : QuadArmParams, optional
        The plant's vehicle (:func:`discrete_plant`).
    delay : bool
        One sample of computation delay between the law and the plant.

    Returns
    -------
    control.StateSpace
        Discrete SISO :math:`L(z)` for negative feedback (closed loop :math:`1/(1+L)`).
    """
    pts = points_of(mpc)
    if point not in pts:
        raise ValueError(f"point = {point!r}: must be one of {', '.join(pts)} (the MPC's "
                         "loop points: its outputs)")
    return _loop(_open_loop(mpc, q1, params, delay), point, mpc.config.sample_time, pts)


def _loop(open_loop, point: str, dt: float, points=POINTS) -> control.StateSpace:
    """The loop at ``point`` (of ``points``) from :func:`_open_loop`'s ``(A, B, C)``."""
    A, B, C = open_loop
    i = points.index(point)
    o = [j for j in range(len(points)) if j != i]
    Acl = A + B[:, o] @ C[o]
    return control.ss(Acl, B[:, [i]], -C[[i]], [[0.0]], dt,
                      inputs=[point], outputs=[f"{point}_loop"], name=f"L_{point}")


def margins(mpc, points=None, q1: float | None = None) -> dict:
    """:func:`~qarm_ctrl.analysis.margins.allmargin` of :func:`loop_at` at each point.

    Parameters
    ----------
    mpc : MPC or PositionMPC
    points : sequence of str, optional
        Of :func:`points_of` (all by default).
    q1 : float, optional
        The plant's arm angle [rad].

    Returns
    -------
    dict
        ``{point: LoopMargins}``.
    """
    from qarm_ctrl.analysis.margins import allmargin

    pts = points_of(mpc)
    points = pts if points is None else tuple(points)
    for p in points:
        if p not in pts:
            raise ValueError(f"point = {p!r}: must be one of {', '.join(pts)} (the MPC's "
                             "loop points: its outputs)")
    ol = _open_loop(mpc, q1)
    return {pt: allmargin(_loop(ol, pt, mpc.config.sample_time, pts)) for pt in points}


def survey(design, *, points=None, arm_angles_deg=None, progress=None):
    r"""An MPC design's margins at its wrench points over arm angles, against its
    requirements: :meth:`Design.survey` for ``controller = "mpc"``.

    The law is the design's unconstrained MPC (designed at ``design.mpc.q1``); the
    plant is linearised at each arm angle (:func:`discrete_plant`), so the rows show
    how the one law copes with the arm's range.  Each row as
    :func:`~qarm_ctrl.analysis.survey.margin_survey`'s: ``allmargin`` of
    :func:`loop_at`; stability from the closed loop's eigenvalues (``max_pole_real`` is
    :math:`\ln(\max|z|)/T_s` [1/s], the equivalent continuous pole's real part);
    :math:`M_s` and the balanced disk margin also from :math:`1/(1+L)` on the unit
    circle, as the survey of a sampled design finds them (the smaller of that and
    ``allmargin``'s).

    Parameters
    ----------
    design : Design
        With ``controller = "mpc"``.
    points : iterable of str, optional
        Of :data:`POINTS` (a position MPC, ``scope = "position"``:
        :data:`POSITION_POINTS`); all by default.
    arm_angles_deg : iterable of float, optional
        [deg]; the design's :attr:`~qarm_ctrl.design.Design.arm_angles_deg` by default.
    progress : callable(done, total), optional
        Called after each arm angle.

    Returns
    -------
    MarginSurvey
        Rows labelled ``gains = design.name``, ``controller = "mpc"``,
        ``derivative = "-"``.
    """
    import math
    import time

    from qarm_ctrl.analysis.margins import allmargin
    from qarm_ctrl.analysis.survey import (
        MarginSurvey,
        _disk_and_ms,
        _row,
        _sensitivity_peaks_discrete,
    )

    t0 = time.perf_counter()
    mpc = design.mpc_controller()
    pts = points_of(mpc)
    points = pts if points is None else tuple(points)
    for p in points:
        if p not in pts:
            raise ValueError(f"points: {p!r} is not a point of the MPC's loop; allowed: "
                             f"{', '.join(pts)}")
    angles = design.arm_angles_deg if arm_angles_deg is None else tuple(arm_angles_deg)
    q1s = [math.radians(float(a)) for a in angles]
    if not q1s or not all(math.isfinite(q) for q in q1s):
        raise ValueError(f"arm_angles_deg = {arm_angles_deg!r}: need finite angles [deg]")
    Ts = mpc.config.sample_time
    req = design.requirements
    rows = []
    for done, q1 in enumerate(q1s, 1):
        ol = _open_loop(mpc, q1)            # once per angle: the plant's linearisation
        z = np.linalg.eigvals(ol[0] + ol[1] @ ol[2])
        rmax = float(np.abs(z).max())
        stable = rmax < 1.0 - 1e-9
        n_bad = int(np.sum(np.abs(z) >= 1.0 - 1e-9))
        max_re = math.log(rmax) / Ts if rmax > 0 else -math.inf
        for p in points:
            L = _loop(ol, p, Ts, pts)
            lm = allmargin(L)
            ms, w_ms, alpha, g, dpm, w_disk = _disk_and_ms(
                lm, _sensitivity_peaks_discrete(L) if stable else None)
            rows.append(_row(design.name, "mpc", "-", q1, p, stable, n_bad, max_re, lm, ms,
                             w_ms, alpha, g, dpm, w_disk, req))
        if progress is not None:
            progress(done, len(q1s))
    return MarginSurvey(tuple(rows), req, time.perf_counter() - t0)


def simulate_linear(mpc, steps: int, *, position=(0.0, 0.0, 0.0), psi: float = 0.0,
                    x0=None, force=(0.0, 0.0, 0.0), torque=(0.0, 0.0, 0.0),
                    law: str = "qp") -> dict:
    """The MPC in closed loop with the linear plant (:func:`discrete_plant`).

    Parameters
    ----------
    mpc : MPC
        Reset first; its statistics and solve times are those of this run.
    steps : int
        Samples to run, >= 1.
    position : 3 floats
        Position reference [m] (absolute: the trim is at the origin).
    psi : float
        Yaw reference [rad].
    x0 : array_like, shape (12,), optional
        Initial state deviation; zero (the trim) by default.
    force : 3 floats
        Constant end-effector force [N] (world axes), from ``t = 0``.
    torque : 3 floats
        Constant body disturbance torque [N m], from ``t = 0``.
    law : {"qp", "lti"}
        ``"qp"``: :meth:`MPC.step` every sample (the QP); ``"lti"``: the unconstrained
        law :func:`lti_system`.

    Returns
    -------
    dict
        ``t`` (steps + 1,) [s]; ``x`` (steps + 1, 12) absolute states; ``u`` (steps, 4)
        the wrench [N, N m]; ``stats`` (the MPC's counters, ``"qp"`` only).
    """
    if law not in ("qp", "lti"):
        raise ValueError(f"law = {law!r}: must be 'qp' or 'lti'")
    if isinstance(steps, bool) or int(steps) != steps or steps < 1:
        raise ValueError(f"steps = {steps!r}: must be an integer >= 1")
    G = discrete_plant(mpc)
    Ag, Bg = np.asarray(G.A), np.asarray(G.B)
    ng = Ag.shape[0]
    w = np.concatenate([np.asarray(force, float), np.asarray(torque, float)])
    xg = np.zeros(ng)
    if x0 is not None:
        xg[:12] = np.asarray(x0, dtype=float)
    mpc.reset()
    xt = mpc.x_trim
    r = np.array([*position, psi], dtype=float) - xt[[STATES.index(k) for k in
                                                      ("x", "y", "z", "psi")]]
    if law == "lti":
        K = lti_system(mpc)
        Ak, Bk, Ck, Dk = (np.asarray(K.A), np.asarray(K.B), np.asarray(K.C),
                          np.asarray(K.D))
        xi = np.zeros(Ak.shape[0])
    X = np.empty((steps + 1, 12))
    U = np.empty((steps, 4))
    X[0] = xg[:12] + xt
    for k in range(steps):
        dx = xg[:12]
        if law == "qp":
            du = mpc.step(dx + xt, position=position, psi=psi) - mpc.model.u_trim
        else:
            inp = np.concatenate([dx, r])
            du = Ck @ xi + Dk @ inp
            xi = Ak @ xi + Bk @ inp
        U[k] = du + mpc.model.u_trim
        xg = Ag @ xg + Bg @ np.concatenate([du, w])
        X[k + 1] = xg[:12] + xt
    t = np.arange(steps + 1) * mpc.config.sample_time
    out = {"t": t, "x": X, "u": U}
    if law == "qp":
        out["stats"] = mpc.stats.to_dict()
    return out


def campaign_prediction(mpc, params, q1s, points, requirements, *,
                        delay: bool = False) -> dict:
    """A campaign sample's linear columns for the MPC (those of
    :func:`qarm_ctrl.campaign.linear.linear_prediction`): the unconstrained law of
    ``mpc`` (its model: the nominal vehicle when the campaign pins it) on the sample's
    plant ``params`` at each arm angle.

    ``lin_max_real_pole`` is :math:`\\ln(\\max|z|)/T_s` over the angles [1/s] (the
    equivalent continuous pole's real part: negative iff the discrete loop is stable);
    margins at the MPC's points ``T .. tau_z`` as :func:`survey`'s rows, the worst over
    the angles, judged by ``requirements``; the other points (``ax, ay, az``: not in the
    MPC's loop) NaN with ``_passed`` None; the robustness-map columns (the DOB's) None.

    Parameters
    ----------
    mpc : MPC
    params : QuadArmParams
        The sample's vehicle.
    q1s : sequence of float
        Arm angles [rad].
    points : sequence of str
        The campaign's analysis points.
    requirements : Requirements
    delay : bool
        One sample of computation delay (the campaign's ``simulate.computation_delay``).

    Returns
    -------
    dict
    """
    import math

    from qarm_ctrl.analysis.margins import allmargin
    from qarm_ctrl.analysis.survey import _sensitivity_peaks_discrete
    from qarm_ctrl.campaign.definition import LINEAR_COLUMNS

    better = {"gain_margin": min, "gain_reduction_margin": max, "phase_margin": min,
              "delay_margin": min, "max_sensitivity": max}
    Ts = mpc.config.sample_time
    row: dict = {}
    worst, worst_q1 = -math.inf, math.nan
    ols = {q1: _open_loop(mpc, q1, params, delay) for q1 in q1s}
    from qarm_ctrl.analysis.sampled import sampled_stability

    stable = True
    for q1 in q1s:
        A, B, C = ols[q1]
        ok, _, _, re = sampled_stability(np.linalg.eigvals(A + B @ C), Ts)
        stable = stable and ok
        if re > worst or math.isnan(re):
            worst, worst_q1 = re, q1
    row["lin_max_real_pole"] = worst
    row["lin_stable"] = bool(stable)     # the survey's rule: every |z| < 1 - 1e-9
    row["lin_worst_q1_deg"] = math.degrees(worst_q1)
    pts = points_of(mpc)
    for p in points:
        if p not in pts:
            row.update({f"lin_{p}_{c}": math.nan for c in LINEAR_COLUMNS})
            row[f"lin_{p}_passed"] = None
            continue
        vals: dict = {}
        ok = True
        for q1 in q1s:
            L = _loop(ols[q1], p, Ts, pts)
            lm = allmargin(L)
            ms = _sensitivity_peaks_discrete(L)[0] if lm.stable else math.nan
            for c in requirements.check(lm, ms):
                if c.name in better:
                    v = float(c.value)
                    vals[c.name] = v if c.name not in vals else better[c.name](vals[c.name], v)
                ok = ok and c.passed
        row.update({f"lin_{p}_{c}": vals.get(c, math.nan) for c in LINEAR_COLUMNS})
        row[f"lin_{p}_passed"] = ok
    return row


#: The loop output of each MPC point's gang-of-four split (as
#: :data:`~qarm_ctrl.analysis.sensitivity.LOOP_OUTPUTS` for the PID's points).
MPC_LOOP_OUTPUTS = {"T": "z", "tau_x": "phi", "tau_y": "theta", "tau_z": "psi",
                    "phi_d": "y", "theta_d": "x"}


def sensitivity(mpc, point: str, q1: float | None = None, *, omega=None,
                output: str | None = None):
    r"""Loop-at-a-time sensitivities of the unconstrained law at one of its points:
    :meth:`Design.sensitivity` for ``controller = "mpc"``.

    The loop :func:`loop_at` (the others closed) on the unit circle,
    :math:`z = e^{j\omega T_s}`: :math:`S = 1/(1+L)`, :math:`T = L/(1+L)`, :math:`P`
    from the plant side of the point to ``output`` with the point open,
    :math:`PS`, :math:`CS = T/P`; :math:`M_s` (refined, as the survey's) and
    :math:`M_t` over :math:`[0, \pi/T_s]`.

    Parameters
    ----------
    mpc : MPC or PositionMPC
    point : str
        Of :func:`points_of`.
    q1 : float, optional
        The plant's arm angle [rad].
    omega : array_like, optional
        Frequencies [rad/s], below the Nyquist frequency :math:`\pi/T_s`;
        :func:`~qarm_ctrl.analysis.sensitivity.default_omega` cut there by default.
    output : str, optional
        One of the 12 states; :data:`MPC_LOOP_OUTPUTS` by default.

    Returns
    -------
    LoopSensitivity
        ``controller = "mpc"``, ``derivative = "-"``, ``dt`` the sample time,
        ``definition = "sampled"`` (single rate, exact); ``closed_loop_poles`` the
        discrete closed loop's eigenvalues as :math:`\ln z / T_s` [rad/s].
    """
    import math

    from qarm_ctrl.analysis._frequency import discrete_dynamics_grid, peaks, state_space_response
    from qarm_ctrl.analysis.sensitivity import LoopSensitivity, default_omega
    from qarm_ctrl.analysis.survey import _sensitivity_peaks_discrete

    pts = points_of(mpc)
    if point not in pts:
        raise ValueError(f"point = {point!r}: must be one of {', '.join(pts)} (the MPC's "
                         "loop points: its outputs)")
    output = MPC_LOOP_OUTPUTS[point] if output is None else output
    if output not in STATES:
        raise ValueError(f"output = {output!r}: must be one of {', '.join(STATES)}")
    Ts = mpc.config.sample_time
    top = math.pi / Ts
    w = default_omega() if omega is None else np.asarray(omega, dtype=float).ravel()
    if omega is None:
        w = w[w < top]
    elif w.size == 0 or np.any(w < 0) or np.any(w > top) or not np.all(np.isfinite(w)):
        raise ValueError(f"omega: must be finite frequencies in [0, pi/Ts = {top:.6g}] "
                         "rad/s")
    ol = _open_loop(mpc, q1)
    A, B, C = ol
    i = pts.index(point)
    o = [j for j in range(len(pts)) if j != i]
    Acl = A + B[:, o] @ C[o]
    if getattr(mpc, "mode", "") == "position":
        from qarm_ctrl.mpc.position import inner_plant

        Cg = np.asarray(inner_plant(mpc, q1).C)
    else:
        Cg = np.asarray(discrete_plant(mpc, q1).C)
    Cy = np.zeros((1, A.shape[0]))
    Cy[0, :Cg.shape[1]] = Cg[STATES.index(output)]
    Cb = np.vstack([-C[[i]], Cy])
    Db = np.zeros((2, 1))

    def resp(x):
        G = state_space_response(Acl, B[:, [i]], Cb, Db, s=np.exp(1j * x * Ts))
        return G[:, 0, 0], G[:, 1, 0]

    L, P = resp(w)
    S = 1.0 / (1.0 + L)
    T = L * S
    with np.errstate(divide="ignore", invalid="ignore"):
        CS = T / P
    z = np.linalg.eigvals(A + B @ C)
    stable = bool(np.all(np.abs(z) < 1.0 - 1e-9))
    with np.errstate(divide="ignore"):
        poles = np.log(z.astype(complex)) / Ts
    Ms = w_Ms = Mt = w_Mt = math.nan
    if stable:
        Ms, w_Ms = _sensitivity_peaks_discrete(_loop(ol, point, Ts, pts))[:2]
        g = discrete_dynamics_grid(np.linalg.eigvals(Acl), Ts)

        def mag_T(x):
            Lx = resp(x)[0]
            return np.abs(Lx / (1.0 + Lx))[:, None]

        pk, wk = peaks(mag_T, g, mag_T(g), maxima=3)
        Mt, w_Mt = float(pk[0]), float(min(wk[0], top))

    def ro(a):
        a = np.array(a)
        a.setflags(write=False)
        return a

    return LoopSensitivity(
        point=point, output=output, controller="mpc", derivative="-", omega=ro(w),
        L=ro(L), S=ro(S), T=ro(T), P=ro(P), PS=ro(P * S), CS=ro(CS), stable=stable,
        closed_loop_poles=ro(poles), Ms=float(Ms), w_Ms=float(w_Ms), Mt=Mt, w_Mt=w_Mt,
        dt=Ts, definition="sampled")


#: The loop point of each attitude axis (whole cascade, position scope).
_AXIS_POINTS = {"full": {"roll": "tau_x", "pitch": "tau_y", "yaw": "tau_z"},
                "position": {"roll": "phi_d", "pitch": "theta_d"}}
_AXIS_INERTIA = {"roll": "I_x", "pitch": "I_y", "yaw": "I_z"}


@dataclass(frozen=True, eq=False)
class MPCRobustnessMap:
    r"""Stability and margins of the unconstrained MPC law over plant-inertia ratios and
    computation delays (:func:`robustness_map`).

    Arrays have shape ``(n_ratio, n_delay)``.

    Attributes
    ----------
    axis : str
    point : str
        The loop point of the axis (``tau_x`` .. ``tau_z``; position scope ``phi_d``,
        ``theta_d``).
    ratios : ndarray, shape (n_ratio,)
        The plant's body inertia about the axis over the MPC model's
        (``params.I_x``, ``I_y`` or ``I_z``, the quadrotor's own, Table 2) [-].
    delays : tuple of int
        Computation delay [samples] (0 or 1).
    sample_time : float
        [s].
    nominal_inertia : float
        The model's body inertia [kg m^2].
    spectral_radius : ndarray
        :math:`\max|z|` of the closed loop (every point closed) [-].
    stable : ndarray of bool
        Every :math:`|z| < 1 - 10^{-9}` (the survey's rule).
    gain_margin_lower, gain_margin_upper : ndarray
        Largest gain margin below 1 (0 if none), smallest above 1 (inf if none) [-].
    phase_margin : ndarray
        Smallest phase margin [deg] (inf: no gain crossover).
    delay_margin : ndarray
        Smallest delay margin [s].
    disk_margin : ndarray
        Balanced disk margin :math:`\alpha` [-] (0 if unstable).
    valid : ndarray of bool, shape (n_ratio,)
        The scaled inertia is a rigid body's (the quadrotor's triangle inequalities,
        :class:`~qarm_ctrl.params.QuadArmParams`); the other rows are NaN and not stable.
    """

    axis: str
    point: str
    ratios: np.ndarray
    delays: tuple
    sample_time: float
    nominal_inertia: float
    spectral_radius: np.ndarray
    stable: np.ndarray
    gain_margin_lower: np.ndarray
    gain_margin_upper: np.ndarray
    phase_margin: np.ndarray
    delay_margin: np.ndarray
    disk_margin: np.ndarray
    valid: np.ndarray

    def stable_ratios(self, delay: int = 0) -> tuple[float, float]:
        """The smallest and largest ratio of the grid's stable run that contains 1 (or
        the ratio nearest 1), at ``delay`` samples; ``(nan, nan)`` if it is unstable.

        Parameters
        ----------
        delay : int
            One of :attr:`delays`.
        """
        j = self.delays.index(delay)
        i = int(np.argmin(np.abs(np.log(self.ratios))))
        ok = self.stable[:, j]
        if not ok[i]:
            return (float("nan"), float("nan"))
        lo = hi = i
        while lo > 0 and ok[lo - 1]:
            lo -= 1
        while hi < ok.size - 1 and ok[hi + 1]:
            hi += 1
        return float(self.ratios[lo]), float(self.ratios[hi])

    def table(self) -> str:
        """A text table: one row per ratio and delay."""
        lines = [f"MPC robustness map, {self.axis} ({self.point}); J_n = "
                 f"{self.nominal_inertia:g} kg m^2, Ts = {self.sample_time:g} s",
                 f"{'J/J_n':>7s} {'delay':>5s} {'stable':>6s} {'max|z|':>9s} {'GM low':>7s} "
                 f"{'GM up':>7s} {'PM [deg]':>8s} {'DM [ms]':>8s} {'disk':>6s}"]
        for i, r in enumerate(self.ratios):
            for j, k in enumerate(self.delays):
                lines.append(
                    f"{r:7.3g} {k:5d} {str(bool(self.stable[i, j])):>6s} "
                    f"{self.spectral_radius[i, j]:9.6f} {self.gain_margin_lower[i, j]:7.3g} "
                    f"{self.gain_margin_upper[i, j]:7.3g} {self.phase_margin[i, j]:8.1f} "
                    f"{1e3 * self.delay_margin[i, j]:8.1f} {self.disk_margin[i, j]:6.3f}")
        return "\n".join(lines)


def robustness_map(mpc, axis: str = "pitch", *, ratios=None, delays=(0, 1),
                   q1: float | None = None) -> MPCRobustnessMap:
    r"""The unconstrained law's stability and margins at one axis's point over the
    plant's inertia about that axis and the computation delay:
    :meth:`Design.robustness_map` for ``controller = "mpc"``.

    The MPC (its model, law and estimator) stays the nominal one; the plant
    (:func:`discrete_plant`, or the position scope's
    :func:`~qarm_ctrl.mpc.position.inner_plant`) is linearised with the quadrotor's
    body inertia about ``axis`` scaled by each ratio, and with 0 or 1 sample of
    computation delay between law and plant.  The DOB's map
    (:func:`~qarm_ctrl.analysis.robustness.robustness_map`) sweeps the observer's
    bandwidth; the MPC has none (its ``"dob"`` variant's bandwidths are
    ``gains.g_*``), so this map sweeps the delay instead.

    Parameters
    ----------
    mpc : MPC or PositionMPC
    axis : {"roll", "pitch", "yaw"}
        (``"yaw"``: whole cascade only.)
    ratios : array_like, optional
        Plant / model inertia ratios [-], > 0; ``np.geomspace(0.5, 2, 13)`` by default.
        A ratio whose inertia breaks the body's triangle inequalities (pitch: outside
        about 0.71 .. 2.1 for Table 2) is a row of NaN (:attr:`MPCRobustnessMap.valid`).
    delays : sequence of int
        Computation delays [samples], each 0 or 1.
    q1 : float, optional
        The plant's arm angle [rad]; the law's ``config.q1`` by default.

    Returns
    -------
    MPCRobustnessMap
    """
    import math

    from qarm_ctrl.analysis.margins import allmargin

    scope = "position" if getattr(mpc, "mode", "") == "position" else "full"
    if axis not in _AXIS_POINTS[scope]:
        raise ValueError(f"axis = {axis!r}: must be one of "
                         f"{', '.join(_AXIS_POINTS[scope])} (the MPC's {scope} scope)")
    point = _AXIS_POINTS[scope][axis]
    r = np.geomspace(0.5, 2.0, 13) if ratios is None else np.asarray(ratios, float).ravel()
    if r.size == 0 or not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise ValueError(f"ratios = {ratios!r}: must be finite inertia ratios > 0")
    delays = tuple(delays)
    if not delays or any(isinstance(k, bool) or k not in (0, 1) for k in delays):
        raise ValueError(f"delays = {delays!r}: each must be 0 or 1 [samples]")
    pts, Ts = points_of(mpc), mpc.config.sample_time
    key = _AXIS_INERTIA[axis]
    J_n = float(getattr(mpc.params, key))
    shape = (r.size, len(delays))
    out = {k: np.full(shape, np.nan) for k in ("rho", "gl", "gu", "pm", "dm", "disk")}
    stable = np.zeros(shape, dtype=bool)
    valid = np.ones(r.size, dtype=bool)
    for i, ratio in enumerate(r):
        try:
            p = mpc.params.replace(**{key: float(ratio) * J_n})
        except ValueError:            # not a rigid body's inertia
            valid[i] = False
            continue
        for j, k in enumerate(delays):
            ol = _open_loop(mpc, q1, p, bool(k))
            rho = float(np.abs(np.linalg.eigvals(ol[0] + ol[1] @ ol[2])).max())
            stable[i, j] = rho < 1.0 - 1e-9
            lm = allmargin(_loop(ol, point, Ts, pts))
            g = np.asarray(lm.gain_margin, float)
            pm = np.asarray(lm.phase_margin, float)
            dm = np.asarray(lm.delay_margin, float)
            out["rho"][i, j] = rho
            out["gl"][i, j] = g[g < 1].max() if np.any(g < 1) else 0.0
            out["gu"][i, j] = g[g > 1].min() if np.any(g > 1) else math.inf
            out["pm"][i, j] = pm[np.argmin(np.abs(pm))] if pm.size else math.inf
            out["dm"][i, j] = dm.min() if dm.size else math.inf
            out["disk"][i, j] = float(lm.disk_margin) if stable[i, j] else 0.0
    ro = {}
    for k, v in out.items():
        v.setflags(write=False)
        ro[k] = v
    for a in (stable, r, valid):
        a.setflags(write=False)
    return MPCRobustnessMap(axis, point, r, delays, Ts, J_n, ro["rho"], stable, ro["gl"],
                            ro["gu"], ro["pm"], ro["dm"], ro["disk"], valid)
