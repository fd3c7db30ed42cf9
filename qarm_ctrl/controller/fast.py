r"""The linear closed loop of the one wiring, assembled by numpy.

:func:`~qarm_ctrl.controller.loops.closed_loop` interconnects the blocks of
:func:`~qarm_ctrl.controller.wiring.closed_loop_wiring` with
:func:`control.interconnect` (about 0.1-0.2 s a loop, most of it python-control's
bookkeeping).  This module takes the same wiring, computes its connection matrices
once from the signal names (:class:`Connection`) and closes the loop with a few
dense matrix products (:func:`assemble`): the same blocks, the same rule, the same
state order, a few hundred microseconds.  Tuning, campaigns and surveys evaluate
many designs through it; ``closed_loop`` stays the independent path that checks it
(``tests/test_fast.py``: equal to 1e-10 relative).

See docs/tuning.md, section '1. The fast closed loop' (the algebra and the timings).
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import control
import numpy as np

__all__ = [
    "Connection",
    "LinearLoop",
    "assemble",
    "interconnect_lti",
    "closed_loop_matrices",
    "loop_matrices",
    "wiring_loop",
    "open_loop",
    "point_loops",
    "frequency_response",
    "LoopFamily",
]

# Outputs of every closed loop besides the plant's: the same list as loops.closed_loop.
_CONTROLLER_OUTPUTS = ("T_cmd", "tau_x_cmd", "tau_y_cmd", "tau_z_cmd", "ax_d", "ay_d", "az_d",
                       "phi_d", "theta_d")
_COND_LIMIT = 1e8       # eigenvector condition number above which the modal response is
                        # replaced by a batched solve


# --------------------------------------------------------------------------------------
# The connection of a wiring, from names only
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Connection:
    r"""How a wiring's blocks connect, as matrices computed once from the signal names.

    With the blocks' matrices stacked block-diagonally (states, inputs and outputs in
    block order) every block input is one signal: a block output (``K``) or an input of
    the loop (``E``), ``u = K y + E w``.

    Attributes
    ----------
    blocks : tuple of str
        Block names, in the wiring's order.
    nstates, ninputs, noutputs : tuple of int
        Per block.
    states : tuple of str
        Closed-loop state names ``<block>_<state>``, in block order, as
        :func:`control.interconnect` names and orders them.
    signals : tuple of str
        Every block output, stacked in block order.
    inputs : tuple of str
        The loop's inputs.
    K : ndarray, shape (sum(ninputs), len(signals))
    E : ndarray, shape (sum(ninputs), len(inputs))
    """

    blocks: tuple[str, ...]
    nstates: tuple[int, ...]
    ninputs: tuple[int, ...]
    noutputs: tuple[int, ...]
    states: tuple[str, ...]
    signals: tuple[str, ...]
    inputs: tuple[str, ...]
    K: np.ndarray
    E: np.ndarray

    @classmethod
    def from_wiring(cls, wiring) -> Connection:
        """The connection of a :class:`~qarm_ctrl.controller.wiring.Wiring` of LTI blocks.

        Parameters
        ----------
        wiring : Wiring
            Every block of kind ``"lti"`` (the linear closed loop).

        Raises
        ------
        ValueError
            If a block is nonlinear (naming it).
        """
        for b in wiring.blocks:
            if b.kind != "lti":
                raise ValueError(f"wiring {wiring.name!r}: block {b.name!r} is {b.kind!r}, not "
                                 "linear; the fast closed loop needs every block 'lti' "
                                 "(plant='linear')")
        signals = tuple(s for b in wiring.blocks for s in b.outputs)
        where = {s: k for k, s in enumerate(signals)}
        loop_in = {s: k for k, s in enumerate(wiring.inputs)}
        reads = [u for b in wiring.blocks for u in b.inputs]
        K = np.zeros((len(reads), len(signals)))
        E = np.zeros((len(reads), len(wiring.inputs)))
        for i, u in enumerate(reads):   # the Wiring checked that each is exactly one of these
            if u in where:
                K[i, where[u]] = 1.0
            else:
                E[i, loop_in[u]] = 1.0
        delim = control.config.defaults["iosys.state_name_delim"]     # as interconnect
        states = tuple(f"{b.name}{delim}{s}" for b in wiring.blocks for s in b.states)
        return cls(tuple(b.name for b in wiring.blocks),
                   tuple(b.nstates for b in wiring.blocks),
                   tuple(len(b.inputs) for b in wiring.blocks),
                   tuple(len(b.outputs) for b in wiring.blocks),
                   states, signals, tuple(wiring.inputs), K, E)

    def close(self, matrices: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
              ) -> LinearLoop:
        r"""Close the loop around blocks with these matrices.

        .. math::

            y = M (C x + D E w),\quad M = (I - D K)^{-1},\qquad
            \dot x = (A + B K M C)\,x + (B K M D E + B E)\,w

        with :math:`A, B, C, D` block diagonal.

        Parameters
        ----------
        matrices : sequence of (A, B, C, D)
            One per block, in :attr:`blocks` order, of the sizes recorded here.

        Returns
        -------
        LinearLoop
            Inputs the loop's inputs, outputs every signal.

        Raises
        ------
        ValueError
            For a block of the wrong size, or an algebraic loop that does not close
            (:math:`I - DK` singular).
        """
        if len(matrices) != len(self.blocks):
            raise ValueError(f"{len(matrices)} blocks given for {len(self.blocks)}")
        n, m, p = sum(self.nstates), sum(self.ninputs), sum(self.noutputs)
        A = np.zeros((n, n))
        B = np.zeros((n, m))
        C = np.zeros((p, n))
        D = np.zeros((p, m))
        i = j = k = 0
        for name, ns, ni, no, mats in zip(self.blocks, self.nstates, self.ninputs,
                                          self.noutputs, matrices, strict=True):
            a, b, c, d = (np.asarray(x, dtype=float) for x in mats)
            if d.shape != (no, ni) or a.shape != (ns, ns) or b.shape != (ns, ni) \
                    or c.shape != (no, ns):
                raise ValueError(f"block {name!r}: matrices of shapes {a.shape}, {b.shape}, "
                                 f"{c.shape}, {d.shape}; the wiring has {ns} states, "
                                 f"{ni} inputs, {no} outputs")
            A[i:i + ns, i:i + ns] = a
            B[i:i + ns, j:j + ni] = b
            C[k:k + no, i:i + ns] = c
            D[k:k + no, j:j + ni] = d
            i, j, k = i + ns, j + ni, k + no
        IDK = np.eye(p) - D @ self.K
        try:
            M = np.linalg.solve(IDK, np.hstack([C, D @ self.E]))
        except np.linalg.LinAlgError:
            raise ValueError("the loop has an algebraic loop that does not close "
                             "(I - D K is singular)") from None
        MC, MDE = M[:, :n], M[:, n:]
        BK = B @ self.K
        return LinearLoop(A + BK @ MC, BK @ MDE + B @ self.E, MC, MDE,
                          self.states, self.inputs, self.signals)


_CONNECTIONS: OrderedDict = OrderedDict()


def _signature(wiring) -> tuple:
    return tuple((b.name, b.inputs, b.outputs, b.states) for b in wiring.blocks) + (
        wiring.inputs,)


def _connection(wiring) -> Connection:
    """:meth:`Connection.from_wiring`, cached by the wiring's names."""
    key = _signature(wiring)
    conn = _CONNECTIONS.get(key)
    if conn is None:
        conn = _CONNECTIONS[key] = Connection.from_wiring(wiring)
        if len(_CONNECTIONS) > 64:
            _CONNECTIONS.popitem(last=False)
    return conn


def _matrices(block) -> tuple[np.ndarray, ...]:
    s = block.system
    return tuple(np.asarray(x, dtype=float) for x in (s.A, s.B, s.C, s.D))


def assemble(wiring, matrices: Mapping[str, tuple] | None = None) -> LinearLoop:
    """The closed loop of a linear wiring, every signal an output.

    Parameters
    ----------
    wiring : Wiring
        From :func:`~qarm_ctrl.controller.wiring.closed_loop_wiring` with
        ``plant="linear"`` (every block LTI).
    matrices : mapping of str to (A, B, C, D), optional
        Block name -> matrices to use in place of that block's system (same sizes).

    Returns
    -------
    LinearLoop
    """
    matrices = matrices or {}
    unknown = set(matrices) - {b.name for b in wiring.blocks}
    if unknown:
        raise ValueError(f"matrices for unknown block(s) {sorted(unknown)}; blocks: "
                         f"{', '.join(b.name for b in wiring.blocks)}")
    return _connection(wiring).close([matrices[b.name] if b.name in matrices
                                      else _matrices(b) for b in wiring.blocks])


# --------------------------------------------------------------------------------------
# Any set of named LTI blocks (the controller's inner loop), as blocks.connect gives it
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Names:
    """A block's names, the part of a wiring's block :meth:`Connection.from_wiring` reads."""

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    states: tuple[str, ...]
    kind: str = "lti"

    @property
    def nstates(self) -> int:
        return len(self.states)


@dataclass(frozen=True)
class _NamedBlocks:
    """Blocks and loop inputs by name: what :meth:`Connection.from_wiring` needs."""

    name: str
    blocks: tuple[_Names, ...]
    inputs: tuple[str, ...]


_LTI_CONNECTIONS: OrderedDict = OrderedDict()


def _lti_connection(key: tuple, name: str) -> Connection:
    """The connection of named blocks, checked and cached by their names."""
    conn = _LTI_CONNECTIONS.get(key)
    if conn is not None:
        return conn
    *blocks, loop_inputs, outputs = key
    where = f"interconnection {name!r}"
    names = [b[0] for b in blocks]
    twice = [n for n in names if names.count(n) > 1]
    if twice:
        raise ValueError(f"{where}: two blocks named {twice[0]!r}")
    produced: dict[str, str] = {}
    for b in blocks:
        for s in b[2]:
            if s in produced:
                raise ValueError(f"{where}: signal {s!r} is an output of {produced[s]!r} and "
                                 f"of {b[0]!r}")
            if s in loop_inputs:
                raise ValueError(f"{where}: signal {s!r} is both an input of the "
                                 f"interconnection and an output of block {b[0]!r}")
            produced[s] = b[0]
    read = {u for b in blocks for u in b[1]}
    for b in blocks:
        for u in b[1]:
            if u not in produced and u not in loop_inputs:
                raise ValueError(f"{where}: input {u!r} of block {b[0]!r} is connected to "
                                 "nothing (neither a block output nor an input)")
    for u in loop_inputs:
        if u not in read:
            raise ValueError(f"{where}: input {u!r} is read by no block")
    for y in outputs:
        if y not in produced:
            raise ValueError(f"{where}: output {y!r} is produced by no block")
    unread = [s for s, b in produced.items() if s not in read and s not in outputs]
    if unread:
        raise ValueError(f"{where}: output {unread[0]!r} of block {produced[unread[0]]!r} "
                         "is read by no block and is not an output")
    wiring = _NamedBlocks(name, tuple(_Names(*b) for b in blocks), tuple(loop_inputs))
    conn = _LTI_CONNECTIONS[key] = Connection.from_wiring(wiring)
    if len(_LTI_CONNECTIONS) > 64:
        _LTI_CONNECTIONS.popitem(last=False)
    return conn


def interconnect_lti(systems: Sequence[control.StateSpace], *, inputs: Sequence[str],
                     outputs: Sequence[str], name: str) -> control.StateSpace:
    r"""Named LTI blocks interconnected by signal name, by the connection algebra.

    What :func:`~qarm_ctrl.controller.blocks.connect` followed by ``control.ss`` gives
    for blocks that are all ``control.StateSpace`` (the same matrices to round-off, the
    same input, output and state names and state order: ``<block>_<state>`` in block
    order), without python-control's interconnection, which builds a nonlinear system
    and linearises it by finite differences (about 25 ms for the controller's inner
    loop; this takes well under 1 ms once the names have been seen).  Each block input
    is the block output of that name or the interconnection's input of that name
    (:meth:`Connection.close`); the connection is computed once per set of names.

    Parameters
    ----------
    systems : sequence of control.StateSpace
        Continuous-time blocks with named signals (unique block names).
    inputs : sequence of str
        The interconnection's inputs, each read by at least one block.
    outputs : sequence of str
        Block outputs to expose, in order.
    name : str
        The interconnection's name.

    Returns
    -------
    control.StateSpace

    Raises
    ------
    ValueError
        Naming the signal: a block input connected to nothing, an input no block reads,
        a block output read by nobody and not an output (as ``connect``'s
        ``check_unused`` would), a signal produced twice, a block not linear.

    Examples
    --------
    >>> import control
    >>> a = control.ss(-1.0, 1.0, 1.0, 0.0, inputs="u", outputs="y", name="a")
    >>> b = control.ss([], [], [], 2.0, inputs="y", outputs="z", name="b")
    >>> sys = interconnect_lti([a, b], inputs=["u"], outputs=["z"], name="ab")
    >>> float(sys.dcgain())
    2.0
    """
    for s in systems:
        if not isinstance(s, control.StateSpace) or not s.isctime():
            raise ValueError(f"interconnection {name!r}: block {getattr(s, 'name', s)!r} is "
                             "not a continuous-time control.StateSpace")
    key = tuple((s.name, tuple(s.input_labels), tuple(s.output_labels),
                 tuple(s.state_labels)) for s in systems) + (tuple(inputs), tuple(outputs))
    conn = _lti_connection(key, name)
    loop = conn.close([tuple(np.asarray(x, dtype=float) for x in (s.A, s.B, s.C, s.D))
                       for s in systems]).select(outputs)
    return control.ss(loop.A, loop.B, loop.C, loop.D, inputs=list(inputs),
                      outputs=list(outputs), states=list(loop.states) or None, name=name)


# --------------------------------------------------------------------------------------
# The result: matrices with names
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class LinearLoop:
    """A linear system as named matrices (``x' = A x + B u``, ``y = C x + D u``).

    Attributes
    ----------
    A, B, C, D : ndarray
    states, inputs, outputs : tuple of str
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def _index(self, names, labels, kind) -> list[int]:
        out = []
        for s in names:
            try:
                out.append(labels.index(s))
            except ValueError:
                raise ValueError(f"no {kind} {s!r}; {kind}s: {', '.join(labels)}") from None
        return out

    def select(self, outputs: Iterable[str] | None = None,
               inputs: Iterable[str] | None = None) -> LinearLoop:
        """The channels from ``inputs`` to ``outputs`` (names; all by default).

        Parameters
        ----------
        outputs, inputs : iterable of str, optional
        """
        outputs = self.outputs if outputs is None else tuple(outputs)
        inputs = self.inputs if inputs is None else tuple(inputs)
        io = self._index(outputs, self.outputs, "output")
        ii = self._index(inputs, self.inputs, "input")
        return LinearLoop(self.A, self.B[:, ii], self.C[io], self.D[np.ix_(io, ii)],
                          self.states, inputs, outputs)

    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A``."""
        return np.linalg.eigvals(self.A) if self.A.size else np.zeros(0, complex)

    def response(self, omega) -> np.ndarray:
        """``C (j w I - A)^-1 B + D`` at every ``w`` [rad/s]: shape (n_w, n_out, n_in).

        Parameters
        ----------
        omega : array_like
            Frequencies [rad/s].
        """
        return frequency_response(self.A, self.B, self.C, self.D, omega)

    def to_statespace(self, name: str | None = None) -> control.StateSpace:
        """As a named ``control.StateSpace``.

        Parameters
        ----------
        name : str, optional
        """
        return control.ss(self.A, self.B, self.C, self.D, states=list(self.states) or None,
                          inputs=list(self.inputs), outputs=list(self.outputs), name=name)


# --------------------------------------------------------------------------------------
# Batched frequency response
# --------------------------------------------------------------------------------------
def frequency_response(A, B, C, D, omega) -> np.ndarray:
    r""":math:`C (j\omega I - A)^{-1} B + D` on a grid, for one system or a stack of them.

    Modal: :math:`A = V \Lambda V^{-1}`, then each frequency costs
    :math:`O(n\,n_y\,n_u)` instead of a solve; a system whose eigenvector matrix has
    a condition number above 1e8 (near-defective :math:`A`) is evaluated by a batched
    solve instead.

    Parameters
    ----------
    A : array_like, shape (..., n, n)
    B : array_like, shape (..., n, m)
    C : array_like, shape (..., p, n)
    D : array_like, shape (..., p, m)
    omega : array_like, shape (n_w,)
        Frequencies [rad/s].

    Returns
    -------
    ndarray, complex, shape (..., n_w, p, m)
    """
    A, B, C, D = (np.asarray(x, dtype=float) for x in (A, B, C, D))
    w = np.asarray(omega, dtype=float).reshape(-1)
    if A.ndim > 2:
        lead = A.shape[:-2]
        out = [frequency_response(A[i], B[i], C[i], D[i], w)
               for i in np.ndindex(*lead)]
        return np.stack(out).reshape(*lead, w.size, *D.shape[-2:])
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D.astype(complex), (w.size, *D.shape)).copy()
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < _COND_LIMIT:
        Bt = np.linalg.solve(V, B.astype(complex))
        Ct = C @ V
        R = 1.0 / (1j * w[:, None] - lam[None, :])          # (n_w, n)
        return (Ct[None, :, :] * R[:, None, :]) @ Bt + D
    M = 1j * w[:, None, None] * np.eye(n) - A
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (w.size, *B.shape)))
    return C @ X + D


# --------------------------------------------------------------------------------------
# The paper's loops, as loops.closed_loop and loops.loop_transfer give them
# --------------------------------------------------------------------------------------
def _controller_of(source):
    from qarm_ctrl.controller.blocks import PaperController
    from qarm_ctrl.design import Design

    if isinstance(source, PaperController):
        return source
    if isinstance(source, Design):
        return source.controller_blocks()
    raise ValueError(f"{source!r}: must be a Design or a PaperController")


def _outputs(wiring, open_at: str | None) -> list[str]:
    from qarm_ctrl.controller.wiring import MIXED

    outputs = list(wiring.block("plant").outputs) + list(_CONTROLLER_OUTPUTS)
    outputs += [s for s in MIXED.values() if wiring.produces(s)]   # rotor lag: T_rot, ...
    if open_at is not None and wiring.controller_side(open_at) not in outputs:
        outputs.append(wiring.controller_side(open_at))
    return outputs


def closed_loop_matrices(source, q1: float = -math.pi / 2, *, open_at: str | None = None
                         ) -> LinearLoop:
    """What :func:`~qarm_ctrl.controller.loops.closed_loop` returns, as matrices.

    Parameters
    ----------
    source : Design or PaperController
        The design (its controller blocks are built) or prebuilt blocks.
    q1 : float
        Arm angle of the linearisation [rad].
    open_at : str, optional
        An analysis point to leave open.

    Returns
    -------
    LinearLoop
        The same inputs, outputs and state order as ``closed_loop``.

    Examples
    --------
    >>> from qarm_ctrl.design import Design
    >>> cl = closed_loop_matrices(Design.paper("hover"), q1=0.3)
    >>> cl.A.shape, bool(cl.poles().real.max() < 0)
    ((24, 24), True)
    """
    from qarm_ctrl.controller.wiring import closed_loop_wiring

    wiring = closed_loop_wiring(_controller_of(source), plant="linear", q1=q1, open_at=open_at)
    return wiring_loop(wiring, open_at)


def wiring_loop(wiring, open_at: str | None = None,
                matrices: Mapping[str, tuple] | None = None) -> LinearLoop:
    """:func:`closed_loop_matrices` of a wiring built already, with some blocks' matrices
    replaced: for many samples of one structure, whose wiring is kept and whose
    sample-dependent blocks (plant, controller) are put in by name.

    Parameters
    ----------
    wiring : Wiring
        From :func:`~qarm_ctrl.controller.wiring.closed_loop_wiring` with
        ``plant="linear"`` and this ``open_at``.
    open_at : str, optional
        The point the wiring leaves open.
    matrices : mapping of str to (A, B, C, D), optional
        Block name -> matrices (:func:`assemble`).

    Returns
    -------
    LinearLoop
        As :func:`closed_loop_matrices`.
    """
    return assemble(wiring, matrices).select(_outputs(wiring, open_at))


def loop_matrices(point: str, source, q1: float = -math.pi / 2) -> LinearLoop:
    r"""What :func:`~qarm_ctrl.controller.loops.loop_transfer` returns, as matrices:
    :math:`L = -(\text{controller side} \leftarrow \text{plant side})` with every other
    loop closed.

    Parameters
    ----------
    point : str
        An analysis point.
    source : Design or PaperController
    q1 : float
        Arm angle [rad].

    Returns
    -------
    LinearLoop
        SISO, input the plant side, output the controller side.
    """
    from qarm_ctrl.controller.wiring import ANALYSIS_POINTS

    if point not in ANALYSIS_POINTS:
        raise ValueError(f"point = {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    return open_loop(closed_loop_matrices(source, q1, open_at=point), point)


def open_loop(loop: LinearLoop, point: str) -> LinearLoop:
    r""":math:`L` at ``point`` from the loop left open there
    (:func:`closed_loop_matrices` or :func:`wiring_loop` with ``open_at=point``):
    :math:`L = -(\text{controller side} \leftarrow \text{plant side})`.

    Parameters
    ----------
    loop : LinearLoop
    point : str
        The open analysis point.

    Returns
    -------
    LinearLoop
        SISO, input the plant side, output the controller side.
    """
    from qarm_ctrl.controller.wiring import ANALYSIS_POINTS, controller_side

    if point not in ANALYSIS_POINTS:
        raise ValueError(f"point = {point!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    sub = loop.select([controller_side(point, loop.outputs)], [ANALYSIS_POINTS[point][1]])
    return dataclasses.replace(sub, C=-sub.C, D=-sub.D)


def point_loops(loop: LinearLoop, points: Iterable[str]) -> LinearLoop:
    r"""The channels ``<point>_dis -> controller side`` of a loop closed at every point.

    At a closed point, ``plant side = controller side + dis`` and
    ``controller side = -L (plant side)``, so the channel is :math:`G = -L/(1+L)`:
    the point's sensitivity is :math:`S = 1 + G = 1/(1+L)`, its complementary
    sensitivity :math:`T = -G` and :math:`L = -G/(1+G)`, every point from the one
    closed loop and its one eigendecomposition.

    Parameters
    ----------
    loop : LinearLoop
        From :func:`assemble` or :func:`closed_loop_matrices` with no point open.
    points : iterable of str
        Analysis points.

    Returns
    -------
    LinearLoop
        Inputs ``<point>_dis``, outputs the controller sides, in ``points`` order.
    """
    from qarm_ctrl.controller.wiring import ANALYSIS_POINTS, controller_side

    points = tuple(points)
    bad = [p for p in points if p not in ANALYSIS_POINTS]
    if bad:
        raise ValueError(f"point {bad[0]!r}: must be one of {', '.join(ANALYSIS_POINTS)}")
    return loop.select([controller_side(p, loop.outputs) for p in points],
                       [f"{p}_dis" for p in points])


# --------------------------------------------------------------------------------------
# Many designs at several arm angles and vehicles: the wiring built once per operating point
# --------------------------------------------------------------------------------------
def _lti_systems(ctrl) -> dict[str, control.StateSpace]:
    """The controller's LTI blocks by system name (every StateSpace field)."""
    out = {}
    for f in dataclasses.fields(ctrl):
        v = getattr(ctrl, f.name)
        if isinstance(v, control.StateSpace):
            out[v.name] = v
    return out


class LoopFamily:
    """Closed loops of many controllers over fixed operating points, fast.

    The wiring of each operating point (arm angle, vehicle) is built once, with
    :func:`~qarm_ctrl.controller.wiring.closed_loop_wiring`; for a new controller
    only its blocks (role ``"controller"``) are put in, by name, and the loop closed
    by :func:`assemble`.  The controller of every vehicle is the one given (built
    for the nominal vehicle): a vehicle sample changes the plant, not what the
    controller knows.

    Parameters
    ----------
    q1s : sequence of float
        Arm angles [rad].
    vehicles : sequence of QuadArmParams, optional
        Vehicles (plants); by default the controller's own (``ctrl.params``).

    Examples
    --------
    >>> from qarm_ctrl.design import Design
    >>> fam = LoopFamily([-1.5, 0.0])
    >>> [cl.A.shape for cl in fam.closed_loops(Design.paper("hover").controller_blocks())]
    [(24, 24), (24, 24)]
    """

    def __init__(self, q1s: Sequence[float], vehicles: Sequence | None = None) -> None:
        self.q1s = tuple(float(q) for q in q1s)
        if not self.q1s or not all(math.isfinite(q) for q in self.q1s):
            raise ValueError(f"q1s = {q1s!r}: need at least one finite arm angle [rad]")
        self.vehicles = None if vehicles is None else tuple(vehicles)
        self._templates: dict = {}

    def _template(self, ctrl, params, q1):
        from qarm_ctrl.controller.wiring import closed_loop_wiring

        key = (params, q1, ctrl.variant, ctrl.config,
               tuple((n, s.nstates, s.ninputs, s.noutputs)
                     for n, s in _lti_systems(ctrl).items()))
        t = self._templates.get(key)
        if t is None:
            wiring = closed_loop_wiring(dataclasses.replace(ctrl, params=params),
                                        plant="linear", q1=q1)
            names = [b.name for b in wiring.blocks if b.role == "controller"]
            t = self._templates[key] = (wiring, names)
        return t

    def closed_loops(self, ctrl) -> list[LinearLoop]:
        """The closed loop (every signal an output) at each (vehicle, arm angle).

        Parameters
        ----------
        ctrl : PaperController
            The controller blocks.

        Returns
        -------
        list of LinearLoop
            Vehicle-major: ``[(v0, q0), (v0, q1), ..., (v1, q0), ...]``.
        """
        systems = _lti_systems(ctrl)
        vehicles = self.vehicles or (ctrl.params,)
        out = []
        for params in vehicles:
            for q1 in self.q1s:
                wiring, names = self._template(ctrl, params, q1)
                missing = [n for n in names if n not in systems]
                if missing:
                    raise ValueError(f"the controller has no LTI block {missing[0]!r}")
                mats = {n: tuple(np.asarray(x, dtype=float) for x in
                                 (systems[n].A, systems[n].B, systems[n].C, systems[n].D))
                        for n in names}
                out.append(assemble(wiring, mats))
        return out
