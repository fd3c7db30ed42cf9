"""The result of a simulation: named histories, metrics, plots and export."""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qarm_ctrl._io import umask

__all__ = ["SimulationResult", "SIGNALS", "SIGNAL_UNITS", "compute_metrics"]

#: Every recorded signal, in order.  States, references, controller commands,
#: achieved wrench, rotor speeds, disturbances, joint torque, end effector.
SIGNALS = (
    "x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "wx", "wy", "wz", "q1", "dq1",
    "x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref", "psi_ref",
    "ax_d", "ay_d", "az_d", "T_cmd", "phi_d", "theta_d",
    "tau_x_cmd", "tau_y_cmd", "tau_z_cmd",
    "T", "tau_x", "tau_y", "tau_z",
    "omega_1", "omega_2", "omega_3", "omega_4", "saturated",
    "fe_x", "fe_y", "fe_z", "tau_x_dis", "tau_y_dis", "tau_z_dis", "ddq1",
    "tau_j", "ee_x", "ee_y", "ee_z",
)


#: The unit of every signal of :data:`SIGNALS` (angles in rad, as recorded).
SIGNAL_UNITS = {
    **dict.fromkeys(("x", "y", "z", "x_ref", "y_ref", "z_ref", "ee_x", "ee_y", "ee_z"), "m"),
    **dict.fromkeys(("phi", "theta", "psi", "psi_ref", "phi_d", "theta_d", "q1"), "rad"),
    **dict.fromkeys(("vx", "vy", "vz", "vx_ref", "vy_ref", "vz_ref"), "m/s"),
    **dict.fromkeys(("wx", "wy", "wz", "dq1"), "rad/s"),
    **dict.fromkeys(("ax_d", "ay_d", "az_d"), "m/s^2"),
    **dict.fromkeys(("T_cmd", "T", "fe_x", "fe_y", "fe_z"), "N"),
    **dict.fromkeys(("tau_x_cmd", "tau_y_cmd", "tau_z_cmd", "tau_x", "tau_y", "tau_z",
                     "tau_x_dis", "tau_y_dis", "tau_z_dis", "tau_j"), "N m"),
    **dict.fromkeys(("omega_1", "omega_2", "omega_3", "omega_4"), "rad/s"),
    "saturated": "-", "ddq1": "rad/s^2",
    # recorded by a run with estimators (simulation/sensing_loop.py)
    **dict.fromkeys(("phi_hat", "theta_hat", "psi_hat", "psi_heading", "q1_enc"), "rad"),
    **dict.fromkeys(("wx_hat", "wy_hat", "wz_hat", "wx_gyro", "wy_gyro", "wz_gyro"), "rad/s"),
    **dict.fromkeys(("x_hat", "y_hat", "z_hat", "x_fix", "y_fix", "z_fix"), "m"),
    **dict.fromkeys(("vx_hat", "vy_hat", "vz_hat"), "m/s"),
    **dict.fromkeys(("fx_acc", "fy_acc", "fz_acc"), "m/s^2"),
}


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(v * v))) if v.size else math.nan


#: Unit of each metric of :func:`compute_metrics` (printed and exported with it).
METRIC_UNITS = {
    "rms_x_error": "m", "rms_y_error": "m", "rms_z_error": "m",
    "max_abs_x_error": "m", "max_abs_y_error": "m", "max_abs_z_error": "m",
    "max_abs_roll_deg": "deg", "max_abs_pitch_deg": "deg",
    "rms_torque": "N m", "peak_torque": "N m", "control_energy": "N^2 m^2 s",
    "peak_rotor_speed": "rad/s",
    "saturation_time": "s", "omega_max": "rad/s", "diverged_at": "s",
}


def compute_metrics(t: np.ndarray, s: dict[str, np.ndarray], *, omega_max: float,
                    diverged_at: float | None, exact: dict | None = None
                    ) -> dict[str, float | None]:
    r"""Scenario metrics of a run.

    Errors are against the scenario's reference trajectory.  ``rms_torque``,
    ``peak_torque`` and ``control_energy`` are of the Euclidean norm of the
    body-torque command :math:`\tau = (\tau_{x,cmd}, \tau_{y,cmd}, \tau_{z,cmd})`;
    ``control_energy`` is :math:`\int \lVert\tau\rVert^2 dt` [N^2 m^2 s];
    ``saturation_time`` the time with any rotor at its speed limit.

    With ``exact`` (the fast engine's integrator, docs/assumptions.md §22) every
    integral metric is that of the run itself, :math:`\mathrm{RMS}(e) =
    \sqrt{\tfrac{1}{T}\int_0^T e^2 dt}` from quadrature states integrated with the
    state, so it does not depend on the output grid, and every peak is the largest of
    the integrator's own points (each step's end, the state errors' extrema inside
    the steps on the continuous extension) and the samples.  Without it (the
    python-control engine) they come from the uniform samples: RMS over the samples,
    ``saturation_time`` by the rectangle rule.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times [s], uniform.
    s : dict of str -> ndarray (n,)
        The recorded signals (:data:`SIGNALS`).
    omega_max : float
        The rotor speed limit [rad/s], reported alongside.
    diverged_at : float or None
        Time the run was stopped as diverging, if it was.
    exact : dict, optional
        ``{"integrals": {...}, "peaks": {...}}`` from the fast engine.
    """
    ex, ey, ez = s["x"] - s["x_ref"], s["y"] - s["y_ref"], s["z"] - s["z_ref"]
    tau = np.sqrt(s["tau_x_cmd"] ** 2 + s["tau_y_cmd"] ** 2 + s["tau_z_cmd"] ** 2)
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    span = float(t[-1] - t[0]) if t.size > 1 else 0.0
    omega = np.vstack([s[f"omega_{i}"] for i in range(1, 5)])
    out = {
        "rms_x_error": _rms(ex), "rms_y_error": _rms(ey), "rms_z_error": _rms(ez),
        "max_abs_x_error": float(np.max(np.abs(ex))),
        "max_abs_y_error": float(np.max(np.abs(ey))),
        "max_abs_z_error": float(np.max(np.abs(ez))),
        "max_abs_roll_deg": float(np.degrees(np.max(np.abs(s["phi"])))),
        "max_abs_pitch_deg": float(np.degrees(np.max(np.abs(s["theta"])))),
        "rms_torque": _rms(tau), "peak_torque": float(np.max(tau)),
        "control_energy": _rms(tau) ** 2 * span,
        "peak_rotor_speed": float(np.max(omega)),
        "saturation_time": float(np.sum(s["saturated"] > 0.5) * dt),
        "omega_max": float(omega_max),
        "diverged_at": diverged_at,
    }
    if exact is not None and span > 0.0:
        q, pk = exact["integrals"], exact["peaks"]
        for axis in "xyz":
            out[f"rms_{axis}_error"] = math.sqrt(max(q[f"{axis}_error_sq"], 0.0) / span)
            out[f"max_abs_{axis}_error"] = max(out[f"max_abs_{axis}_error"],
                                               pk[f"max_abs_{axis}_error"])
        out["rms_torque"] = math.sqrt(max(q["torque_sq"], 0.0) / span)
        out["control_energy"] = q["torque_sq"]
        out["saturation_time"] = q["saturated"]
        out["peak_torque"] = max(out["peak_torque"], pk["peak_torque"])
        for name in ("roll", "pitch"):
            out[f"max_abs_{name}_deg"] = max(out[f"max_abs_{name}_deg"],
                                             math.degrees(pk[f"max_abs_{name}"]))
        out["peak_rotor_speed"] = max(out["peak_rotor_speed"],
                                      *(pk[f"peak_omega_{i}"] for i in range(1, 5)))
    return out


@dataclass(frozen=True)
class SimulationResult:
    """Histories of a closed-loop simulation.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times [s] (uniform).
    signals : dict of str -> ndarray (n,)
        Every name of :data:`SIGNALS`; ``result["theta"]`` is a shortcut.
    metrics : dict
        See :func:`compute_metrics`.
    scenario, controller, engine : str
    diverged_at : float or None
        Time at which the run was stopped as diverging, if it was.
    message : str
        How the run ended.
    meta : dict
        Options the run used (tolerances, step counts, wall time).
    """

    t: np.ndarray
    signals: dict[str, np.ndarray]
    metrics: dict[str, Any]
    scenario: str
    controller: str
    engine: str
    diverged_at: float | None = None
    message: str = "completed"
    meta: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; signals: {', '.join(self.signals)}") from None

    @property
    def diverged(self) -> bool:
        return self.diverged_at is not None

    # -- export -------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict: what produced it (:func:`qarm_ctrl.provenance.provenance`, and
        ``meta["design"]``, ``meta["scenario_definition"]`` where known), metadata, metrics
        and the histories as lists."""
        from qarm_ctrl.provenance import provenance
        from qarm_ctrl.requirements import json_safe

        return json_safe({
            "provenance": provenance(), "scenario": self.scenario,
            "controller": self.controller, "engine": self.engine, "message": self.message,
            "diverged_at": self.diverged_at, "meta": self.meta, "metrics": self.metrics,
            "units": {k: SIGNAL_UNITS[k] for k in self.signals},
            "t": self.t.tolist(), "signals": {k: v.tolist() for k, v in self.signals.items()}})

    def save(self, directory: str | Path, *, formats: tuple[str, ...] = ("json", "csv", "npz"),
             stem: str | None = None) -> list[Path]:
        """Write histories and metrics to ``directory`` (created if needed).

        Each file is written to a temporary name (``.<stem>.<random>.<fmt>.part``) and
        renamed, so an interrupted write never leaves a half-written file; temporary
        files that a killed run left in the folder are removed first.  Files get the
        user's umask.  The JSON holds everything (provenance, design, scenario, metrics);
        the CSV header names each column's unit (``x [m]``); the npz holds the histories
        and a ``provenance`` JSON string.

        Parameters
        ----------
        directory : str or Path
        formats : tuple of {"json", "csv", "npz"}
        stem : str, optional
            File name without suffix; ``<scenario>_<controller>`` by default.

        Returns
        -------
        list of Path
            The paths written.
        """
        bad = [f for f in formats if f not in ("json", "csv", "npz")]
        if bad:
            raise ValueError(f"unknown format {bad[0]!r}; use json, csv or npz")
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        stem = stem or f"{self.scenario}_{self.controller}".replace("+", "-")
        for stale in directory.glob(f".{stem}.*.part"):
            stale.unlink(missing_ok=True)
        mode = 0o666 & ~umask()
        written = []
        for fmt in formats:
            path = directory / f"{stem}.{fmt}"
            fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{stem}.", suffix=f".{fmt}.part")
            os.close(fd)
            try:
                if fmt == "json":
                    Path(tmp).write_text(json.dumps(self.to_dict()), encoding="utf-8")
                elif fmt == "csv":
                    with open(tmp, "w", newline="", encoding="utf-8") as fh:
                        w = csv.writer(fh)
                        w.writerow(["t [s]", *(f"{k} [{SIGNAL_UNITS[k]}]" for k in self.signals)])
                        cols = np.column_stack([self.t, *self.signals.values()])
                        w.writerows(cols.tolist())
                else:
                    with open(tmp, "wb") as fh:
                        np.savez_compressed(fh, t=self.t, **self.signals,
                                            provenance=json.dumps(self.to_dict()["provenance"]))
                os.chmod(tmp, mode)
                os.replace(tmp, path)
            finally:
                if os.path.exists(tmp):
                    os.unlink(tmp)
            written.append(path)
        return written

    # -- plots ----------------------------------------------------------------------
    def plot(self, signals=("x", "y", "z", "phi", "theta", "psi"), *, errors: bool = True,
             ax=None, **kwargs):
        """Time histories, drawn by :func:`qarm_ctrl.plots.time_history_plot`.

        Position signals are drawn as errors from the reference (``errors=True``),
        angles in degrees.  Returns its :class:`control.ControlPlot` (neither shown nor
        saved).

        Parameters
        ----------
        signals : sequence of str or str
            Names of :data:`SIGNALS` to draw, one axes each, top to bottom.
        errors : bool
            Draw ``x``, ``y``, ``z`` as their errors from the reference, e.g.
            ``x - x_ref`` [m].
        ax : sequence of Axes, optional
            One axes per signal to draw into (new axes by default).
        **kwargs
            ``labels`` (legend label), ``fig`` (a figure to draw into instead of
            ``ax``) and ``title``, passed on to
            :func:`~qarm_ctrl.plots.time_history_plot`.

        Returns
        -------
        control.ControlPlot
        """
        # The presentation stage sits below this one; imported when asked to draw, as
        # python-control's response objects do.
        from qarm_ctrl.plots.time import time_history_plot

        return time_history_plot(self, signals, errors=errors, ax=ax, **kwargs)
