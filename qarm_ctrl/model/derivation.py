"""Symbolic derivation of the exact coupled equations of motion (Kane's method).

:func:`derive_equations` derives the whole vehicle (quadrotor, link 1, link 2 on the
revolute joint) as one multibody system with :mod:`sympy.physics.mechanics`, giving
``M(q) du/dt = F(q, u, inputs)`` in the plant's own states (a
:class:`KaneEquations`), with no algebraic loop (docs/assumptions.md §3);
:func:`generate_module_source` and :func:`generate_jacobian_source` print it as the
generated modules ``_kane_code.py`` (numba) and ``_kane_jacobian.py``, which
``python -m qarm_ctrl.model.derivation`` rewrites.

See docs/model.md, section '3. The exact coupled model (Kane's method)' (subsections
'Equations' and 'Code generation and compilation').
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import sympy as sp
import sympy.physics.mechanics as me
from sympy.printing.pycode import PythonCodePrinter

from qarm_ctrl.model.kinematics import STATE_NAMES

__all__ = [
    "KaneEquations",
    "derive_equations",
    "generate_module_source",
    "generate_jacobian_source",
    "GENERATED_PATH",
    "JACOBIAN_PATH",
]

INPUT_NAMES = ("T", "tau_x", "tau_y", "tau_z", "tau_j", "fe_x", "fe_y", "fe_z")
#: Must equal ``QuadArmParams.KERNEL_FIELDS`` plus ``m_p``, the payload: a point mass
#: at the end effector (0 unless a scenario's ``[payload]`` has been picked up;
#: docs/assumptions.md §27) -- checked by the tests.
PARAM_NAMES = ("m_q", "I_x", "I_y", "I_z", "m_1", "I_x1", "I_y1", "I_z1",
               "m_2", "I_x2", "I_y2", "I_z2", "L_1", "L_2", "g", "m_p")

GENERATED_PATH = Path(__file__).with_name("_kane_code.py")
JACOBIAN_PATH = Path(__file__).with_name("_kane_jacobian.py")


@dataclass(frozen=True)
class KaneEquations:
    """The derived equations with plain (time-free) symbols.

    Attributes
    ----------
    states, inputs, params : tuple of sympy.Symbol
        In the plant's order (``STATE_NAMES``, ``INPUT_NAMES``, ``PARAM_NAMES``).
    mass_matrix : sympy.Matrix, shape (7, 7)
        :math:`M(q)` multiplying :math:`\\dot u`.
    forcing : sympy.Matrix, shape (7, 1)
        :math:`F(q, u, \\text{inputs})`.
    qdot : sympy.Matrix, shape (7, 1)
        Kinematic differential equations :math:`\\dot q = f(q, u)` (ZYX Euler
        rates, docs/assumptions.md §5).
    end_effector : sympy.Matrix, shape (3, 1)
        End-effector position in world axes.
    """

    states: tuple
    inputs: tuple
    params: tuple
    mass_matrix: sp.Matrix
    forcing: sp.Matrix
    qdot: sp.Matrix
    end_effector: sp.Matrix


@functools.cache
def derive_equations(payload: bool = True) -> KaneEquations:
    """Derive the coupled equations of motion with Kane's method (cached).

    Parameters
    ----------
    payload : bool
        Include the payload, a particle of mass ``m_p`` at the end effector
        (docs/assumptions.md §27).  ``False``: the vehicle alone (``m_p`` appears
        nowhere), the part of the model the generated code evaluates first, unchanged
        from before the payload existed; M and F are linear in ``m_p``, so the whole
        model is that part plus ``m_p`` times the derivative with respect to ``m_p``
        (:func:`generate_module_source`).
    """
    t = me.dynamicsymbols._t
    x, y, z, phi, theta, psi, q1 = me.dynamicsymbols("x y z phi theta psi q1")
    vx, vy, vz, wx, wy, wz, dq1 = me.dynamicsymbols("vx vy vz wx wy wz dq1")
    inputs = sp.symbols(INPUT_NAMES)
    T, tau_x, tau_y, tau_z, tau_j, fe_x, fe_y, fe_z = inputs
    params = sp.symbols(PARAM_NAMES, positive=True)
    (m_q, I_x, I_y, I_z, m_1, I_x1, I_y1, I_z1,
     m_2, I_x2, I_y2, I_z2, L_1, L_2, g, m_p) = params

    N = me.ReferenceFrame("N")                     # world, z up
    # Body->world R = Rz(psi) Ry(theta) Rx(phi): the paper's matrix.
    B = N.orientnew("B", "Body", (psi, theta, phi), "ZYX")
    B.set_ang_vel(N, wx * B.x + wy * B.y + wz * B.z)
    # Link 2 turns about the joint axis z_1 = -y_b; q1 = 0 points it along x_b.
    # L.x is the D-H x_2 (along the link); L.y = -y_2, L.z = -z_2, so a
    # diagonal inertia in L equals the same diagonal inertia in frame 2.
    L = B.orientnew("L", "Axis", (q1, -B.y))
    L.set_ang_vel(B, -dq1 * B.y)

    O = me.Point("O")
    O.set_vel(N, 0)
    Bo = O.locatenew("Bo", x * N.x + y * N.y + z * N.z)   # quadrotor CoM
    Bo.set_vel(N, vx * N.x + vy * N.y + vz * N.z)
    C1 = Bo.locatenew("C1", -L_1 / 2 * B.z)               # link 1 CoM
    C1.v2pt_theory(Bo, N, B)
    J = Bo.locatenew("J", -L_1 * B.z)                      # joint
    J.v2pt_theory(Bo, N, B)
    C2 = J.locatenew("C2", L_2 / 2 * L.x)                  # link 2 CoM
    C2.v2pt_theory(J, N, L)
    E = J.locatenew("E", L_2 * L.x)                        # end effector
    E.v2pt_theory(J, N, L)

    bodies = [
        me.RigidBody("quadrotor", Bo, B, m_q, (me.inertia(B, I_x, I_y, I_z), Bo)),
        me.RigidBody("link1", C1, B, m_1, (me.inertia(B, I_x1, I_y1, I_z1), C1)),
        me.RigidBody("link2", C2, L, m_2, (me.inertia(L, I_x2, I_y2, I_z2), C2)),
    ]
    if payload:
        bodies.append(me.Particle("payload", E, m_p))          # held at the end effector
    loads = [
        (Bo, T * B.z - m_q * g * N.z),
        (C1, -m_1 * g * N.z),
        (C2, -m_2 * g * N.z),
        (E, fe_x * N.x + fe_y * N.y + fe_z * N.z - (m_p * g * N.z if payload else 0)),
        # Joint motor: tau_j about z_1 = -y_b on link 2, the reaction on the body.
        (B, tau_x * B.x + tau_y * B.y + tau_z * B.z + tau_j * B.y),
        (L, -tau_j * B.y),
    ]

    sphi, cphi, ttheta, ctheta = sp.sin(phi), sp.cos(phi), sp.tan(theta), sp.cos(theta)
    euler_rates = [
        wx + sphi * ttheta * wy + cphi * ttheta * wz,
        cphi * wy - sphi * wz,
        (sphi * wy + cphi * wz) / ctheta,
    ]
    qs = [x, y, z, phi, theta, psi, q1]
    us = [vx, vy, vz, wx, wy, wz, dq1]
    qdot_rhs = [vx, vy, vz, *euler_rates, dq1]
    kd = [q.diff(t) - rhs for q, rhs in zip(qs, qdot_rhs, strict=True)]
    kane = me.KanesMethod(N, q_ind=qs, u_ind=us, kd_eqs=kd)
    kane.kanes_equations(bodies, loads)

    states = sp.symbols(STATE_NAMES)
    to_plain = {x: states[0], y: states[1], z: states[2], phi: states[3],
                theta: states[4], psi: states[5], vx: states[6], vy: states[7],
                vz: states[8], wx: states[9], wy: states[10], wz: states[11],
                q1: states[12], dq1: states[13]}
    M = me.msubs(kane.mass_matrix, to_plain)
    F = me.msubs(kane.forcing, to_plain)
    qdot = me.msubs(sp.Matrix(qdot_rhs), to_plain)
    ee = me.msubs(E.pos_from(O).to_matrix(N), to_plain)
    leftover = [s for s in (M.free_symbols | F.free_symbols) if isinstance(s, sp.Function)]
    if me.find_dynamicsymbols(M) or me.find_dynamicsymbols(F) or leftover:
        raise RuntimeError("derivation left time-dependent symbols in M or F")
    return KaneEquations(tuple(states), tuple(inputs), tuple(params), M, F, qdot, ee)


class _KernelPrinter(PythonCodePrinter):
    """Python printer emitting ``math.`` calls and ``x*x`` for small powers."""

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and 1 < int(exp) <= 4:
            b = self.parenthesize(base, 100)
            # Parenthesised: the Mul printer may put this in a denominator.
            return "(" + "*".join([b] * int(exp)) + ")"
        if exp == -1:
            return f"1.0/{self.parenthesize(base, 100)}"
        return super()._print_Pow(expr, rational=rational)


def _header(what: str, signature: str, doc: str, module: str = "numpy as np") -> list[str]:
    return [
        '"""Generated by qarm_ctrl.model.derivation -- do not edit by hand.',
        "",
        what,
        "Regenerate with:  python -m qarm_ctrl.model.derivation",
        '"""',
        "",
        "import math",
        "",
        f"import {module}",
        "",
        "",
        signature,
        f'    """{doc}"""',
    ]


def _unpack_lines(eqs: KaneEquations, extra: tuple = ()) -> list[str]:
    lines = [f"    {s} = state[{k}]" for k, s in enumerate(eqs.states)]
    lines += [f"    {s} = inputs[{k}]" for k, s in enumerate(eqs.inputs)]
    lines += [f"    {s} = p[{k}]" for k, s in enumerate(eqs.params)]
    lines += [f"    {s} = acc[{k}]" for k, s in enumerate(extra)]
    return lines


def _payload_part(full: sp.Matrix, base: sp.Matrix, m_p: sp.Symbol) -> sp.Matrix:
    """d(full)/d(m_p), checked to be all of the difference: ``full = base + m_p * it``."""
    part = full.diff(m_p)
    if any(e != 0 for e in part.diff(m_p)):
        raise RuntimeError("the model is not linear in the payload mass")
    return part


def generate_module_source(eqs: KaneEquations | None = None) -> str:
    """Python source of ``_kane_code.py``: a numba kernel evaluating M and F.

    The vehicle alone (:func:`derive_equations` with ``payload=False``) is evaluated
    first, by the same code as before the payload existed (so a run without a payload
    is the same to the bit); then, only if ``m_p != 0``, ``m_p`` times the payload's
    part, ``dM/dm_p`` and ``dF/dm_p`` (M and F are linear in ``m_p``).
    """
    eqs = eqs or derive_equations()
    base = derive_equations(payload=False)
    m_p = eqs.params[-1]
    M, F = base.mass_matrix, base.forcing
    Mp = _payload_part(eqs.mass_matrix, M, m_p)
    Fp = _payload_part(eqs.forcing, F, m_p)
    upper = [(i, j) for i in range(7) for j in range(i, 7)]
    exprs = [M[i, j] for i, j in upper] + list(F)
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("c"), optimizations="basic")
    printer = _KernelPrinter({"fully_qualified_modules": True})

    lines = _header(
        "Mass matrix and forcing of the coupled quadrotor-arm model, M(q) du/dt = F.",
        "@numba.njit(cache=True, nogil=True, error_model=\"numpy\", inline=\"always\")\n"
        "def mass_forcing(state, inputs, p, M, F):  # pragma: no cover - compiled",
        "Fill M (7, 7) and F (7,) for the 14-state, 8-input, 16-parameter vectors.",
        module="numba",
    )
    lines += _unpack_lines(eqs)
    for sym, expr in replacements:
        lines.append(f"    {sym} = {printer.doprint(expr)}")
    n_upper = len(upper)
    for (i, j), expr in zip(upper, reduced[:n_upper], strict=True):
        target = f"M[{i}, {j}]" if i == j else f"M[{i}, {j}] = M[{j}, {i}]"
        lines.append(f"    {target} = {printer.doprint(expr)}")
    for i, expr in enumerate(reduced[n_upper:]):
        lines.append(f"    F[{i}] = {printer.doprint(expr)}")
    entries = [("M", i, j, Mp[i, j]) for i, j in upper if Mp[i, j] != 0] + [
        ("F", i, None, Fp[i]) for i in range(7) if Fp[i] != 0]
    rep_p, red_p = sp.cse([e[3] for e in entries], symbols=sp.numbered_symbols("d"),
                          optimizations="basic")
    lines.append("    if m_p != 0.0:  # the payload at the end effector: m_p * d(M, F)/dm_p")
    lines += [f"        {sym} = {printer.doprint(expr)}" for sym, expr in rep_p]
    for (name, i, j, _), expr in zip(entries, red_p, strict=True):
        if name == "F":
            lines.append(f"        F[{i}] += m_p*({printer.doprint(expr)})")
        else:
            lines.append(f"        M[{i}, {j}] += m_p*({printer.doprint(expr)})")
            if i != j:
                lines.append(f"        M[{j}, {i}] = M[{i}, {j}]")
    return "\n".join(lines) + "\n"


def generate_jacobian_source(eqs: KaneEquations | None = None) -> str:
    """Python source of ``_kane_jacobian.py``: exact first derivatives for linearisation.

    With the accelerations :math:`a = M^{-1} F` known, the Jacobian of the
    accelerations is :math:`\\partial a/\\partial x = M^{-1}(\\partial F/\\partial x
    - \\partial (M a)/\\partial x |_{a\\,\\text{fixed}})`, so only first derivatives of
    ``M`` and ``F`` are generated -- never the symbolic inverse of ``M``.  The
    function is plain Python (it runs once per linearisation, so compiling it
    would cost more than it saves).
    """
    eqs = eqs or derive_equations()
    base = derive_equations(payload=False)
    m_p = eqs.params[-1]
    acc = sp.symbols("a0:7")
    states, inputs = list(eqs.states), list(eqs.inputs)

    def blocks_of(e: KaneEquations) -> dict:
        return {
            "dF_dx": e.forcing.jacobian(states),
            "dF_du": e.forcing.jacobian(inputs),
            "dMa_dx": (e.mass_matrix * sp.Matrix(acc)).jacobian(states),
            "dqdot_dx": e.qdot.jacobian(states),
            "dee_dx": e.end_effector.jacobian(states),
        }

    blocks = blocks_of(base)            # the vehicle alone, then the payload's part
    full = blocks_of(eqs)
    parts = {name: _payload_part(full[name], m, m_p) for name, m in blocks.items()}
    entries = [(name, i, j, m[i, j]) for name, m in blocks.items()
               for i in range(m.rows) for j in range(m.cols) if m[i, j] != 0]
    replacements, reduced = sp.cse([e[3] for e in entries], symbols=sp.numbered_symbols("c"),
                                   optimizations="basic")
    extra = [(name, i, j, m[i, j]) for name, m in parts.items()
             for i in range(m.rows) for j in range(m.cols) if m[i, j] != 0]
    rep_p, red_p = sp.cse([e[3] for e in extra], symbols=sp.numbered_symbols("d"),
                          optimizations="basic")
    printer = _KernelPrinter({"fully_qualified_modules": True})
    lines = _header(
        "Exact Jacobians of the coupled quadrotor-arm model (for linearisation).",
        "def jacobians(state, inputs, acc, p):",
        "Return dF/dx (7,14), dF/du (7,8), d(M acc)/dx (7,14), dqdot/dx (7,14), dee/dx (3,14).",
    )
    lines += _unpack_lines(eqs, acc)
    for name, m in blocks.items():
        lines.append(f"    {name} = np.zeros(({m.rows}, {m.cols}))")
    lines += [f"    {sym} = {printer.doprint(expr)}" for sym, expr in replacements]
    for (name, i, j, _), expr in zip(entries, reduced, strict=True):
        lines.append(f"    {name}[{i}, {j}] = {printer.doprint(expr)}")
    lines.append("    if m_p != 0.0:  # the payload at the end effector: m_p * d(...)/dm_p")
    lines += [f"        {sym} = {printer.doprint(expr)}" for sym, expr in rep_p]
    for (name, i, j, _), expr in zip(extra, red_p, strict=True):
        lines.append(f"        {name}[{i}, {j}] += m_p*({printer.doprint(expr)})")
    lines.append(f"    return {', '.join(blocks)}")
    return "\n".join(lines) + "\n"


def main() -> None:  # pragma: no cover - developer tool
    """Re-derive the equations and rewrite the generated modules."""
    eqs = derive_equations()
    GENERATED_PATH.write_text(generate_module_source(eqs), encoding="utf-8")
    JACOBIAN_PATH.write_text(generate_jacobian_source(eqs), encoding="utf-8")
    print(f"wrote {GENERATED_PATH} and {JACOBIAN_PATH}")


if __name__ == "__main__":  # pragma: no cover
    main()
