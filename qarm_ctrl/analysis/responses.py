r"""Frequency responses of a SISO loop as data: Bode, Nyquist and Nichols.

:func:`bode_response`, :func:`nichols_response` and :func:`nyquist_response` (with
:func:`nyquist_encirclements`) evaluate a loop :math:`L` exactly as
:func:`~qarm_ctrl.analysis.margins.allmargin` sees it and return frozen result objects
(:class:`BodeResponse`, :class:`NicholsResponse`, :class:`NyquistResponse`) whose
``plot()`` draws them with :mod:`qarm_ctrl.plots`; nothing here draws.

See docs/analysis.md, section '17. Frequency responses: Bode, Nyquist, Nichols
(`responses.py`)'.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import control
import numpy as np

from qarm_ctrl.analysis._nyquist import contour, refine, trusted
from qarm_ctrl.analysis.margins import LoopMargins, _Loop, allmargin

__all__ = [
    "BodeResponse",
    "NicholsResponse",
    "NyquistResponse",
    "bode_response",
    "nichols_response",
    "nyquist_response",
    "nyquist_encirclements",
]

_BODE_PER_DECADE = 100
_BODE_PHASE_STEP = math.radians(20.0)
_BODE_LOG_STEP = 0.3
_COMPRESSIONS = ("rational", "log", "none")
_NICHOLS_DB_SPAN = (-60.0, 60.0)    # the |T| grid never reaches beyond these [dB] ...
_NICHOLS_DB_MIN_SPAN = (-20.0, 20.0)  # ... and always covers these


# --------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------
def _frozen(values, dtype=float) -> np.ndarray:
    a = np.array(values, dtype=dtype).reshape(-1)
    a.setflags(write=False)
    return a


def _db(x) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(x))


def _nearest_critical(phase_deg) -> np.ndarray:
    """The line -180 + 360 n nearest to each phase [deg]."""
    return -180.0 + 360.0 * np.round((np.asarray(phase_deg, dtype=float) + 180.0) / 360.0)


def _sysname(L) -> str:
    return str(getattr(L, "name", "") or "")


# --------------------------------------------------------------------------------------
# The loop as allmargin sees it
# --------------------------------------------------------------------------------------
def _loop_and_margins(L, margins: LoopMargins | None) -> tuple[_Loop, LoopMargins]:
    if margins is None:
        margins = allmargin(L)
    elif not isinstance(margins, LoopMargins):
        raise TypeError(f"margins must be a LoopMargins (from allmargin(L)); "
                        f"got {type(margins).__name__}")
    loop = _Loop(L, margins.delay)  # validates L: SISO, proper, LTI
    if loop.dt != margins.dt:
        raise ValueError(f"margins are of a loop with dt = {margins.dt:g} s, L has dt = "
                         f"{loop.dt:g} s: pass allmargin(L) of this loop")
    return loop, margins


# --------------------------------------------------------------------------------------
# Bode and Nichols: the response on a frequency grid
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _LoopFrequencyResponse:
    r"""A SISO loop's response on a frequency grid, phase anchored, crossovers indexed.

    Attributes
    ----------
    omega : ndarray, shape (n,)
        Frequencies [rad/s], increasing; every crossover of :attr:`margins` inside the
        grid's range is one of them.
    response : ndarray of complex, shape (n,)
        :math:`L(j\omega)` (:math:`L(e^{j\omega\Delta t})` for a discrete loop) with
        the integrators snapped to the origin and the margins' loop delay
        :math:`e^{-j\omega\tau}` applied (docs/analysis.md §17).
    magnitude_db : ndarray, shape (n,)
        :math:`20\log_{10}|L|` [dB].
    phase_deg : ndarray, shape (n,)
        :math:`\angle L` [deg], unwrapped along the grid and anchored at the
        low-frequency asymptote (docs/analysis.md §17).
    margins : LoopMargins
        ``allmargin`` of the loop: the crossovers marked on the plots.
    gc_index : ndarray of int, shape (n_gc,)
        Index into :attr:`omega` of each gain crossover ``margins.pm_frequency``;
        ``-1`` where it is not on the grid (outside ``omega``'s range).
    pc_index : ndarray of int, shape (n_pc,)
        Index of each phase crossover ``margins.gm_frequency``; ``-1`` for those not
        on the grid (:math:`\omega = 0`, :math:`\infty`, or outside the range).
    sysname : str
        The loop's python-control name.
    """

    omega: np.ndarray
    response: np.ndarray
    magnitude_db: np.ndarray
    phase_deg: np.ndarray
    margins: LoopMargins
    gc_index: np.ndarray
    pc_index: np.ndarray
    sysname: str = ""

    @property
    def magnitude(self) -> np.ndarray:
        """:math:`|L|` [-]."""
        return np.abs(self.response)

    @property
    def dt(self) -> float:
        """Sample time [s]; 0 for a continuous-time loop."""
        return self.margins.dt

    @property
    def delay(self) -> float:
        """Loop delay [s] included in :attr:`response`."""
        return self.margins.delay

    @property
    def integrators(self) -> int:
        """Net integrators of the loop."""
        return self.margins.integrators

    @property
    def gc_critical_phase(self) -> np.ndarray:
        """The line :math:`-180^\\circ + 360^\\circ n` nearest to the phase at each gain
        crossover on the grid (``gc_index >= 0``) [deg]: where its phase margin is
        measured from."""
        return _nearest_critical(self.phase_deg[self.gc_index[self.gc_index >= 0]])

    @property
    def pc_critical_phase(self) -> np.ndarray:
        """The line :math:`-180^\\circ + 360^\\circ n` each phase crossover on the grid
        (``pc_index >= 0``) lies on [deg]."""
        return _nearest_critical(self.phase_deg[self.pc_index[self.pc_index >= 0]])


def _frequency_data(loop: _Loop, margins: LoopMargins, omega) -> dict:
    cross = np.concatenate([margins.pm_frequency, margins.gm_frequency])
    cross = cross[np.isfinite(cross) & (cross > 0)]
    if omega is None:
        f = np.asarray(loop.char_freqs, dtype=float)
        lo, hi = float(f.min()) / 10.0, float(f.max()) * 10.0
        if cross.size:
            lo, hi = min(lo, float(cross.min()) / 3.0), max(hi, float(cross.max()) * 3.0)
        if loop.dt > 0:
            hi = math.pi / loop.dt
            lo = min(lo, hi * 1e-3)
        else:   # start where L is evaluated accurately (see _discrepancy)
            lows = lo * 10.0 ** np.arange(0.0, 3.01, 0.25)
            lows = lows[lows < (float(cross.min()) if cross.size else hi) / 3.0]
            if lows.size:
                lo = float(lows[trusted(loop, lows, lambda x: 1j * x * np.array([1.0, 1.5]))])
        n = int(math.ceil(_BODE_PER_DECADE * math.log10(hi / lo))) + 1
        parts = [np.geomspace(lo, hi, n)]
        d = np.asarray(loop.dynamics, dtype=complex)
        light = (d.imag > 0) & (np.abs(d.real) < 0.3 * np.abs(d))
        if light.any():
            wn = np.abs(d[light])
            zeta = np.maximum(np.abs(d[light].real) / wn, 1e-7)
            parts.append((wn[:, None] * (1 + zeta[:, None] * np.linspace(-12, 12, 48))
                          ).ravel())
        w = np.unique(np.concatenate(parts))
        w = w[(w >= lo) & (w <= hi)]
    else:
        try:
            w = np.unique(np.asarray(omega, dtype=float).reshape(-1))
        except (TypeError, ValueError):
            raise ValueError(f"omega: must be 1-D frequencies [rad/s]; got {omega!r}") from None
        if w.size < 2 or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError("omega: must hold at least 2 finite, positive frequencies [rad/s]")
        if loop.dt > 0 and w[-1] > math.pi / loop.dt * (1 + 1e-12):
            raise ValueError(f"omega: a discrete loop is drawn up to pi/dt = "
                             f"{math.pi / loop.dt:g} rad/s")
    w = np.unique(np.concatenate([w, cross[(cross >= w[0]) & (cross <= w[-1])]]))
    Lw = loop.response(w)
    ok = np.isfinite(Lw) & (Lw != 0)
    w, Lw = w[ok], Lw[ok]
    if omega is None:
        w, Lw, _ = refine(lambda x, _p: loop.response(x), w, Lw, None, _BODE_PHASE_STEP,
                           _BODE_LOG_STEP, geometric=True)
    phase = np.degrees(np.unwrap(np.angle(Lw)))
    k = loop.integrators
    if loop.dt == 0:
        lf_gain = (Lw[0] * (1j * w[0]) ** k).real
    else:  # integrators at z = 1: (z - 1) ~ j w dt
        lf_gain = (Lw[0] * (np.exp(1j * w[0] * loop.dt) - 1) ** k).real
    target = -90.0 * k - (180.0 if lf_gain < 0 else 0.0)
    phase = phase - 360.0 * np.round((phase[0] - target) / 360.0)

    def where(freqs):
        idx = np.searchsorted(w, freqs)
        idx = np.clip(idx, 0, w.size - 1)
        hit = np.isfinite(freqs) & (freqs > 0) & (w[idx] == freqs)
        return _frozen(np.where(hit, idx, -1), dtype=int)

    return dict(omega=_frozen(w), response=_frozen(Lw, dtype=complex),
                magnitude_db=_frozen(_db(Lw)), phase_deg=_frozen(phase), margins=margins,
                gc_index=where(margins.pm_frequency), pc_index=where(margins.gm_frequency))


@dataclass(frozen=True)
class BodeResponse(_LoopFrequencyResponse):
    __doc__ = (r"""Bode data of a SISO loop with every margin of ``allmargin`` on the grid.

    From :func:`bode_response`; drawn by :func:`~qarm_ctrl.plots.bode_margins_plot`
    (or :meth:`plot`).
    """ + _LoopFrequencyResponse.__doc__.split("\n", 1)[1])

    @property
    def critical_phases(self) -> np.ndarray:
        """The lines :math:`-180^\\circ + 360^\\circ n` [deg] the phase reaches, and those
        of the crossovers on the grid, increasing: the phase-crossover lines of a Bode
        plot."""
        lo, hi = float(np.min(self.phase_deg)), float(np.max(self.phase_deg))
        levels = set(np.arange(math.ceil((lo + 180) / 360), math.floor((hi + 180) / 360) + 1)
                     * 360.0 - 180.0)
        levels |= set(self.gc_critical_phase)
        levels |= set(self.pc_critical_phase)
        return np.array(sorted(levels), dtype=float)

    def plot(self, **kwargs) -> control.ControlPlot:
        """Draw with :func:`~qarm_ctrl.plots.bode_margins_plot` (keywords passed on).

        Parameters
        ----------
        **kwargs
            Keywords of :func:`~qarm_ctrl.plots.bode_margins_plot` other than the
            computation's (``margins``, ``omega``): ``ax``, the magnitude and phase
            axes to draw into, and ``title``.

        Returns
        -------
        control.ControlPlot
        """
        from qarm_ctrl.plots.loop import bode_margins_plot

        return bode_margins_plot(self, **kwargs)


@dataclass(frozen=True)
class NicholsResponse(_LoopFrequencyResponse):
    __doc__ = (r"""Nichols data of a SISO loop: gain [dB] against unwrapped phase [deg].

    From :func:`nichols_response`; drawn by :func:`~qarm_ctrl.plots.nichols_plot` (or
    :meth:`plot`).  The same grid and phase as :class:`BodeResponse`.
    """ + _LoopFrequencyResponse.__doc__.split("\n", 1)[1])

    @property
    def critical_phases(self) -> np.ndarray:
        """Phases [deg] of the critical points :math:`(-180^\\circ + 360^\\circ n, 0\\,
        \\mathrm{dB})` within 45° of the locus's phase range, and those of the crossovers
        on the grid (at least one: the nearest to the middle of the range)."""
        x = self.phase_deg
        xlo, xhi = float(x.min()), float(x.max())
        crit = np.arange(math.ceil((xlo - 45 + 180) / 360),
                         math.floor((xhi + 45 + 180) / 360) + 1)
        crit = crit * 360.0 - 180.0
        crit = np.union1d(crit, self.gc_critical_phase)
        crit = np.union1d(crit, self.pc_critical_phase)
        if crit.size == 0:
            crit = _nearest_critical(np.array([0.5 * (xlo + xhi)]))
        return crit

    def closed_loop_grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""The closed-loop gain :math:`|T| = |L/(1+L)|` [dB] over the chart's plane.

        Returns
        -------
        phase, gain : ndarray, shape (241, 361)
            A mesh of open-loop phase [deg] (90° beyond the critical points and the
            locus) and gain [dB] (the locus's range clipped to ±60 dB, at least
            ±20 dB).
        closed_loop_db : ndarray, shape (241, 361)
            :math:`20\log_{10}|T|` at each point: its contours are the M circles.
        """
        x, y = self.phase_deg, self.magnitude_db
        xlo, xhi = float(x.min()), float(x.max())
        crit = self.critical_phases
        fin = y[np.isfinite(y)]
        ylo = max(float(fin.min()), _NICHOLS_DB_SPAN[0])
        yhi = min(float(fin.max()), _NICHOLS_DB_SPAN[1])
        ylo, yhi = min(ylo, _NICHOLS_DB_MIN_SPAN[0]), max(yhi, _NICHOLS_DB_MIN_SPAN[1])
        xs = np.linspace(min(xlo, crit.min() - 90), max(xhi, crit.max() + 90), 361)
        ys = np.linspace(ylo, yhi, 241)
        X, Y = np.meshgrid(xs, ys)
        Lg = 10 ** (Y / 20) * np.exp(1j * np.radians(X))
        with np.errstate(divide="ignore", invalid="ignore"):
            T_db = _db(Lg / (1 + Lg))
        return X, Y, T_db

    def plot(self, **kwargs) -> control.ControlPlot:
        """Draw with :func:`~qarm_ctrl.plots.nichols_plot` (keywords passed on).

        Parameters
        ----------
        **kwargs
            Keywords of :func:`~qarm_ctrl.plots.nichols_plot` other than the
            computation's (``margins``, ``omega``): ``m_circles`` (levels of the
            constant-:math:`|T|` contours [dB]), ``db_limits`` (gain-axis limits [dB]),
            ``ax`` and ``title``.

        Returns
        -------
        control.ControlPlot
        """
        from qarm_ctrl.plots.loop import nichols_plot

        return nichols_plot(self, **kwargs)


def bode_response(
    L: control.TransferFunction | control.StateSpace,
    omega=None,
    *,
    margins: LoopMargins | None = None,
) -> BodeResponse:
    r"""Frequency response of a SISO loop on a grid that resolves it, margins attached.

    Parameters
    ----------
    L : control.TransferFunction or control.StateSpace
        SISO loop transfer (negative unity feedback), continuous or discrete time.
    omega : array_like, optional
        Frequencies [rad/s], used as given (plus the crossover frequencies inside
        their range); by default the automatic grid of docs/analysis.md §17.
    margins : LoopMargins, optional
        ``allmargin(L)`` (computed if not given).  If it was computed with a loop
        delay, the response includes :math:`e^{-j\omega\tau}`.

    Returns
    -------
    BodeResponse

    Examples
    --------
    >>> import control
    >>> r = bode_response(control.tf(25, [1, 10, 10, 10]))     # MATLAB's example
    >>> i = r.gc_index[0]                                       # the gain crossover
    >>> round(float(r.omega[i]), 4), bool(abs(r.magnitude_db[i]) < 1e-9)
    (1.7844, True)
    >>> round(float(r.phase_deg[i] + 180.0), 4)                 # its phase margin [deg]
    29.1104
    """
    loop, m = _loop_and_margins(L, margins)
    return BodeResponse(**_frequency_data(loop, m, omega), sysname=_sysname(L))


def nichols_response(
    L: control.TransferFunction | control.StateSpace,
    omega=None,
    *,
    margins: LoopMargins | None = None,
) -> NicholsResponse:
    r"""Nichols data of a SISO loop (the grid and phase of :func:`bode_response`).

    Parameters
    ----------
    L : control.TransferFunction or control.StateSpace
        SISO loop transfer (negative unity feedback).
    omega : array_like, optional
        Frequencies [rad/s]; as for :func:`bode_response`.
    margins : LoopMargins, optional
        ``allmargin(L)`` (computed if not given).

    Returns
    -------
    NicholsResponse

    Examples
    --------
    >>> import control
    >>> r = nichols_response(control.tf(25, [1, 10, 10, 10]))
    >>> r.critical_phases
    array([-180.])
    """
    loop, m = _loop_and_margins(L, margins)
    return NicholsResponse(**_frequency_data(loop, m, omega), sysname=_sysname(L))


# --------------------------------------------------------------------------------------
# Nyquist
# --------------------------------------------------------------------------------------
def _compress(z: np.ndarray, mode: str) -> np.ndarray:
    z = np.asarray(z, dtype=complex)
    if mode == "none":
        return z
    r = np.abs(z)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rho = 2.0 * r / (1.0 + r) if mode == "rational" else np.log2(1.0 + r)
        rho = np.where(np.isinf(r), 2.0 if mode == "rational" else np.inf, rho)
        unit = np.where(r > 0, z / np.where(np.isinf(r), 1.0, r), 0.0)
        unit = np.where(np.isinf(r), np.exp(1j * np.angle(z)), unit)
    return unit * rho


@dataclass(frozen=True)
class NyquistResponse:
    r"""The Nyquist contour of a SISO loop, its image and the encirclement count.

    From :func:`nyquist_response`; drawn by :func:`~qarm_ctrl.plots.nyquist_plot` (or
    :meth:`plot`).  The contour is held for :math:`\operatorname{Im} s \ge 0`; the
    other half is its mirror image (:math:`L(\bar s) = \overline{L(s)}`).

    Attributes
    ----------
    contour : ndarray of complex, shape (n,)
        Points :math:`s` of the upper half of the indented contour, in the order
        travelled: the quarter arc :math:`\varepsilon e^{j\vartheta}`,
        :math:`\vartheta` from 0 to :math:`\pi/2`, then up the imaginary axis (with a
        semicircle to the right around each pole on it) to :math:`j\omega_{max}`
        (:math:`10^3` times the fastest characteristic frequency).
    response : ndarray of complex, shape (n,)
        :math:`L(s)` on :attr:`contour` (integrators snapped, as ``allmargin``).
    indentation : ndarray of bool, shape (n,)
        The point lies on an indentation (around the integrators or an imaginary-axis
        pole).
    indent_radius : float
        Radius :math:`\varepsilon` [rad/s] of the indentation around the origin
        (``nan`` without integrators).
    integrators : int
        Net integrators indented around.
    encirclements : int
        :math:`N`, clockwise encirclements of :math:`-1` by the closed image.
    open_loop_rhp_poles : int
        :math:`P`, open-loop poles inside the contour (:math:`\operatorname{Re} p > 0`,
        hidden modes included).
    margins : LoopMargins
        ``allmargin`` of the loop (with its delay): its crossovers are marked on the plot,
        its closed-loop eigenvalue count checks :math:`Z`.
    gc_response : ndarray of complex, shape (n_gc,)
        :math:`L(j\omega)` at each gain crossover ``margins.pm_frequency``.
    sysname : str
        The loop's python-control name.
    """

    contour: np.ndarray
    response: np.ndarray
    indentation: np.ndarray
    indent_radius: float
    integrators: int
    encirclements: int
    open_loop_rhp_poles: int
    margins: LoopMargins
    gc_response: np.ndarray
    sysname: str = ""

    @property
    def closed_loop_rhp_poles(self) -> int:
        """:math:`Z = N + P`, closed-loop poles in the open right half-plane."""
        return self.encirclements + self.open_loop_rhp_poles

    N = property(lambda self: self.encirclements, doc=":attr:`encirclements`.")
    P = property(lambda self: self.open_loop_rhp_poles, doc=":attr:`open_loop_rhp_poles`.")
    Z = property(lambda self: self.closed_loop_rhp_poles, doc=":attr:`closed_loop_rhp_poles`.")
    count = property(lambda self: self.encirclements,
                     doc=":math:`N` (python-control's ``NyquistResponseData.count``).")

    @property
    def pc_response(self) -> np.ndarray:
        """:math:`L = -1/GM` at each phase crossover ``margins.gm_frequency`` (on the
        negative real axis; :math:`-\\infty` for a gain margin of 0)."""
        with np.errstate(divide="ignore"):
            return -1.0 / self.margins.gain_margin + 0j

    @property
    def agrees_with_eigenvalues(self) -> bool | None:
        """:math:`Z` equals ``margins.unstable_closed_loop_poles`` (the eigenvalues of
        the closed-loop realisation); ``None`` when ``allmargin`` found closed-loop
        poles on the imaginary axis (then the count is not comparable)."""
        if self.margins.marginal_closed_loop_poles:
            return None
        return self.margins.unstable_closed_loop_poles == self.closed_loop_rhp_poles

    def compressed(self, mode: str = "rational") -> np.ndarray:
        """:attr:`response` with its radius compressed (docs/analysis.md §17).

        Parameters
        ----------
        mode : {"rational", "log", "none"}
            How a radius :math:`r = |L|` is drawn: ``"rational"`` at
            :math:`2r/(1+r)` (the whole plane inside radius 2, :math:`-1` and the unit
            circle in place), ``"log"`` at :math:`\\log_2(1+r)`, ``"none"`` at
            :math:`r`; the phase is kept.

        Returns
        -------
        ndarray of complex, shape (n,)

        Raises
        ------
        ValueError
            If ``mode`` is not one of the three.
        """
        if mode not in _COMPRESSIONS:
            raise ValueError(f"compression = {mode!r}: must be one of "
                             f"{', '.join(_COMPRESSIONS)}")
        return _compress(self.response, mode)

    def plot(self, **kwargs) -> control.ControlPlot:
        """Draw with :func:`~qarm_ctrl.plots.nyquist_plot` (keywords passed on).

        Parameters
        ----------
        **kwargs
            Keywords of :func:`~qarm_ctrl.plots.nyquist_plot` other than the
            computation's (``margins``, ``indent_radius``): ``compression`` (as
            :meth:`compressed`'s ``mode``), ``arrows`` (arrowheads per branch),
            ``ax`` and ``title``.

        Returns
        -------
        control.ControlPlot
        """
        from qarm_ctrl.plots.nyquist import nyquist_plot

        return nyquist_plot(self, **kwargs)


def nyquist_response(
    L: control.TransferFunction | control.StateSpace,
    *,
    margins: LoopMargins | None = None,
    indent_radius: float | None = None,
) -> NyquistResponse:
    r"""The indented Nyquist contour of a SISO loop, its image and :math:`N, P, Z`.

    Parameters
    ----------
    L : control.TransferFunction or control.StateSpace
        Continuous-time SISO loop transfer, negative unity feedback.
    margins : LoopMargins, optional
        ``allmargin(L)`` (computed if not given), or ``allmargin(L, delay=T)``: the
        contour's image is then that of :math:`L(s)e^{-sT}`, whose spiral into the
        origin is resolved while :math:`|L|` is above 0.005.
    indent_radius : float, optional
        Radius :math:`\varepsilon` [rad/s] of the semicircular indentations around
        integrators and imaginary-axis poles (default: docs/analysis.md §17).

    Returns
    -------
    NyquistResponse

    Raises
    ------
    ValueError
        If ``L`` is discrete or not a SISO LTI loop, or if the curve passes
        through :math:`-1` (a closed-loop pole on the imaginary axis).

    Warns
    -----
    RuntimeWarning
        If :math:`Z` disagrees with ``margins.unstable_closed_loop_poles`` (the
        eigenvalue count of :func:`~qarm_ctrl.analysis.margins.allmargin`).

    Examples
    --------
    >>> import control
    >>> r = nyquist_response(control.tf(2, [1, -1]))     # 2/(s - 1): stabilised
    >>> r.N, r.P, r.Z, r.agrees_with_eigenvalues
    (-1, 1, 0, True)
    """
    loop, m = _loop_and_margins(L, margins)
    c = contour(loop, indent_radius)
    if c.N is None:
        raise ValueError("the Nyquist curve passes through -1 (a closed-loop pole on the "
                         "imaginary axis): the encirclement count is undefined")
    out = NyquistResponse(
        contour=_frozen(c.s, dtype=complex), response=_frozen(c.L, dtype=complex),
        indentation=_frozen(c.indentation, dtype=bool), indent_radius=float(c.origin_radius),
        integrators=int(c.integrators), encirclements=int(c.N),
        open_loop_rhp_poles=int(c.P), margins=m,
        gc_response=_frozen(loop.at(1j * m.pm_frequency)
                            * np.exp(-1j * m.pm_frequency * m.delay), dtype=complex),
        sysname=_sysname(L))
    if out.agrees_with_eigenvalues is False:
        warnings.warn(f"Nyquist count Z = {out.Z} disagrees with allmargin's "
                      f"{m.unstable_closed_loop_poles} unstable closed-loop poles",
                      RuntimeWarning, stacklevel=2)
    return out


def nyquist_encirclements(L: control.TransferFunction | control.StateSpace, *,
                          indent_radius: float | None = None) -> tuple[int, int, int]:
    r"""Nyquist count of a SISO loop: encirclements of -1, open- and closed-loop RHP poles.

    The count of :func:`nyquist_response` alone (no margins computed).

    Parameters
    ----------
    L : control.TransferFunction or control.StateSpace
        Continuous-time SISO loop transfer, negative unity feedback.
    indent_radius : float, optional
        Radius :math:`\varepsilon` [rad/s] of the semicircular indentations around
        integrators and imaginary-axis poles (default: docs/analysis.md §17).

    Returns
    -------
    N : int
        Clockwise encirclements of :math:`-1` by :math:`L` along the indented contour
        (the winding number of :math:`1 + L` about 0, indentation arcs included).
    P : int
        Open-loop poles inside the contour (``Re p > 0``; integrators and
        imaginary-axis poles are indented around, so not counted).
    Z : int
        :math:`N + P`, the closed-loop poles in the open right half-plane.

    Raises
    ------
    ValueError
        If ``L`` is discrete or not a SISO LTI loop, or if the curve passes through
        :math:`-1` (a closed-loop pole on the imaginary axis).

    Examples
    --------
    >>> import control
    >>> nyquist_encirclements(control.tf(2, [1, -1]))       # 2/(s - 1): stabilised
    (-1, 1, 0)
    >>> nyquist_encirclements(control.tf(10, [1, 3, 2, 0]))  # 10/(s(s+1)(s+2)), K > 6
    (2, 0, 2)
    """
    c = contour(_Loop(L, 0.0), indent_radius)
    if c.N is None:
        raise ValueError("the Nyquist curve passes through -1 (a closed-loop pole on the "
                         "imaginary axis): the encirclement count is undefined")
    return c.N, c.P, c.N + c.P
