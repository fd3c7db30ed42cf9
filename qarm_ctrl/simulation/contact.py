r"""A wall the end effector can push: a spring-damper contact (issue 12, item 7).

The wall is the plane through ``position`` with outward unit normal ``n`` (pointing
from the wall into free space).  With the end effector at :math:`p_e` moving at
:math:`v_e`, the penetration is :math:`\delta = -n\cdot(p_e - p_w)` and the force
the wall applies *to* the end effector is

.. math::  F_c = n \, \max\bigl(0,\; k\,\delta + c\,\dot\delta\bigr)
           \quad (\delta > 0), \qquad F_c = 0 \quad (\delta \le 0),

a Kelvin-Voigt penalty contact that pushes and never pulls, without friction
(docs/assumptions.md §24).  It adds to the scenario's end-effector force, so every
reader of ``fe_*`` (the plant, the force feed-forward, the recorded signals) sees the
total.  :math:`v_e` is exact: :math:`v_e = v + R\,(\omega \times b + \dot b)` with
:math:`b` the end effector in body axes (:func:`end_effector_velocity_kernel`).

The compiled engine evaluates it inside its right-hand side; the python-control engine
does not model contact (``simulate`` says so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

__all__ = ["Contact", "CONTACT_KEYS", "contact_force_kernel", "end_effector_velocity_kernel"]

#: Keys of a scenario's ``[contact]`` table.
CONTACT_KEYS = ("position", "normal", "stiffness", "damping")
#: Length of :meth:`Contact.pack`'s record.
PACKED = 8


@dataclass(frozen=True)
class Contact:
    """A flat wall (see the module notes).

    Parameters
    ----------
    position : tuple of 3 float
        A point of the wall's surface [m], world axes.
    normal : tuple of 3 float
        Outward normal (into free space), normalised here.
    stiffness : float
        k [N/m], > 0.
    damping : float
        c [N s/m], >= 0.
    """

    position: tuple[float, float, float]
    normal: tuple[float, float, float]
    stiffness: float
    damping: float = 0.0

    def __post_init__(self) -> None:
        try:
            n = np.asarray(self.normal, dtype=float)
        except (TypeError, ValueError):
            n = np.zeros(0)
        norm = float(np.linalg.norm(n)) if n.shape == (3,) else 0.0
        if not (math.isfinite(norm) and norm > 0.0):
            raise ValueError(f"contact.normal = {list(self.normal)!r}: must be three finite "
                             "numbers, not all zero")
        object.__setattr__(self, "normal", tuple(float(v) for v in n / norm))
        try:
            p = np.asarray(self.position, dtype=float)
        except (TypeError, ValueError):
            p = np.zeros(0)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"contact.position = {self.position!r}: must be three finite "
                             "numbers [m]")
        object.__setattr__(self, "position", tuple(float(v) for v in p))
        for key, low, v in (("stiffness", ">", self.stiffness),
                            ("damping", ">=", self.damping)):
            ok = (isinstance(v, (int, float)) and not isinstance(v, bool)
                  and math.isfinite(v) and (v > 0.0 if low == ">" else v >= 0.0))
            if not ok:
                raise ValueError(f"contact.{key} = {v!r}: must be a finite number {low} 0 "
                                 f"[{'N/m' if key == 'stiffness' else 'N s/m'}]")

    def penetration(self, ee) -> np.ndarray:
        """δ [m] of end-effector positions ``ee`` (3,) or (3, n): > 0 inside the wall."""
        ee = np.asarray(ee, dtype=float)
        d = ee - np.reshape(self.position, (3,) + (1,) * (ee.ndim - 1))
        return -np.tensordot(self.normal, d, axes=(0, 0))

    def force(self, ee, ee_velocity) -> np.ndarray:
        """The force on the end effector [N] at positions ``ee`` and velocities (3,) or
        (3, n), from the formula of the module notes (the Python reference)."""
        delta = self.penetration(ee)
        rate = -np.tensordot(self.normal, np.asarray(ee_velocity, dtype=float), axes=(0, 0))
        f = np.where(delta > 0.0, np.maximum(0.0, self.stiffness * delta
                                             + self.damping * rate), 0.0)
        return np.multiply.outer(self.normal, f)

    def pack(self) -> list[float]:
        """``[px, py, pz, nx, ny, nz, k, c]`` for :func:`contact_force_kernel`."""
        return [*self.position, *self.normal, float(self.stiffness), float(self.damping)]

    def to_dict(self) -> dict:
        return {"position": list(self.position), "normal": list(self.normal),
                "stiffness": self.stiffness, "damping": self.damping}


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def end_effector_velocity_kernel(state, p, out):  # pragma: no cover - compiled
    """The end effector's position (``out[0:3]``) and velocity (``out[3:6]``) in world
    axes: :math:`p_e = r + R b`, :math:`v_e = v + R(\\omega \\times b + \\dot b)`."""
    phi, theta, psi, q1, dq1 = state[3], state[4], state[5], state[12], state[13]
    wx, wy, wz = state[9], state[10], state[11]
    L_1, L_2 = p[12], p[13]
    sq, cq = np.sin(q1), np.cos(q1)
    bx = L_2 * cq
    bz = -L_1 + L_2 * sq
    dbx = -L_2 * sq * dq1
    dbz = L_2 * cq * dq1
    sf, cf = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    sp_, cp = np.sin(psi), np.cos(psi)
    # R = Rz(psi) Ry(theta) Rx(phi), row by row
    r00, r01, r02 = cp * ct, cp * st * sf - sp_ * cf, cp * st * cf + sp_ * sf
    r10, r11, r12 = sp_ * ct, sp_ * st * sf + cp * cf, sp_ * st * cf - cp * sf
    r20, r21, r22 = -st, ct * sf, ct * cf
    out[0] = state[0] + r00 * bx + r02 * bz
    out[1] = state[1] + r10 * bx + r12 * bz
    out[2] = state[2] + r20 * bx + r22 * bz
    ux = wy * bz + dbx                        # omega x b + db/dt, body axes (b_y = 0)
    uy = wz * bx - wx * bz
    uz = -wy * bx + dbz
    out[3] = state[6] + r00 * ux + r01 * uy + r02 * uz
    out[4] = state[7] + r10 * ux + r11 * uy + r12 * uz
    out[5] = state[8] + r20 * ux + r21 * uy + r22 * uz


@numba.njit(cache=True, nogil=True, error_model="numpy")
def contact_force_kernel(state, p, c, o, work):  # pragma: no cover - compiled
    """The wall's force on the end effector into ``work[6:9]`` for the wall packed at
    ``c[o:o + 8]`` (:meth:`Contact.pack`); ``work[0:6]`` gets the end effector's
    position and velocity."""
    end_effector_velocity_kernel(state, p, work)
    nx, ny, nz = c[o + 3], c[o + 4], c[o + 5]
    delta = -(nx * (work[0] - c[o]) + ny * (work[1] - c[o + 1]) + nz * (work[2] - c[o + 2]))
    f = 0.0
    if delta > 0.0:
        rate = -(nx * work[3] + ny * work[4] + nz * work[5])
        f = c[o + 6] * delta + c[o + 7] * rate
        if f < 0.0:
            f = 0.0
    work[6] = f * nx
    work[7] = f * ny
    work[8] = f * nz
