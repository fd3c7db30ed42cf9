"""The OSQP set-up and the reading of its result, shared by both MPC scopes.

One definition for :class:`~qarm_ctrl.mpc.MPC` and
:class:`~qarm_ctrl.mpc.position.PositionMPC`: the settings handed to OSQP, and what
counts as a solved step.  A step is *solved* when OSQP reports ``solved``, or ``solved
inaccurate`` before its iteration cap: OSQP 1.1.3 reports ``solved inaccurate`` when it
stops at ``max_iter`` with residuals within ten times the tolerances, so that status
alone does not tell a cap hit (docs/mpc.md §6); such a step is a fallback.
"""

from __future__ import annotations

__all__ = ["setup_osqp", "outcome"]


def setup_osqp(P, q, A, l, u, config, osqp_settings=None):
    """``(solver, max_iter)``: an OSQP solver set up on the QP with the config's settings.

    Parameters
    ----------
    P, q, A, l, u
        The QP (``min 1/2 z'Pz + q'z`` s.t. ``l <= Az <= u``), sparse ``P``, ``A``.
    config : MPCConfig
        ``eps_abs``, ``eps_rel``, ``max_iter``, ``polish`` are read.
    osqp_settings : dict, optional
        Extra OSQP settings, overriding the config's.
    """
    import osqp

    settings = {"eps_abs": config.eps_abs, "eps_rel": config.eps_rel,
                "max_iter": config.max_iter, "polishing": config.polish,
                "warm_starting": True, "verbose": False, **(osqp_settings or {})}
    solver = osqp.OSQP()
    solver.setup(P, q, A, l, u, **settings)
    return solver, int(settings["max_iter"])


def outcome(res, max_iter: int) -> tuple[bool, bool, bool]:
    """``(solved, inaccurate, cap_hit)`` of one OSQP result.

    ``cap_hit``: OSQP stopped at ``max_iter`` (whatever its status); ``solved``: its
    status is ``solved``, or ``solved inaccurate`` without a cap hit.

    Parameters
    ----------
    res
        OSQP's result (``res.info.status_val``, ``res.info.iter``).
    max_iter : int
        The iteration cap the solver was set up with.
    """
    import osqp

    status = res.info.status_val
    inaccurate = status == osqp.SolverStatus.OSQP_SOLVED_INACCURATE
    cap_hit = int(res.info.iter) >= max_iter
    # ``solved`` at the cap passed the same tolerance test as any solved step (OSQP
    # checks termination at its last iteration); ``solved inaccurate`` there did not.
    solved = status == osqp.SolverStatus.OSQP_SOLVED or (inaccurate and not cap_hit)
    return solved, inaccurate, cap_hit
