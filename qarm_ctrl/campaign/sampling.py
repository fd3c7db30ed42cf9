"""Distributions of the uncertain quantities and the sample table, generated up front.

Every plan draws an ``(N, d)`` table of numbers in (0, 1) -- independent uniforms
(``"random"``), a Latin hypercube (``"lhs"``) or a scrambled Sobol sequence
(``"sobol"``, :mod:`scipy.stats.qmc`) -- from the campaign's seed, and each column is
mapped through its distribution's inverse CDF.  The whole table is made before any run,
in the process that starts the campaign, so it cannot depend on the workers, the
executor or the order runs finish in.  Each sample also gets its own independent
stream, ``numpy.random.SeedSequence(seed).spawn(N)[i]``, for stochastic effects inside
a run (its state is the ``sample_seed`` column).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Distribution", "DISTRIBUTIONS", "PLANS", "unit_table", "sample_seeds"]

#: Distribution name -> (required parameters, optional parameters).
DISTRIBUTIONS = {
    "normal": (("mean", "std"), ()),
    "truncated_normal": (("mean", "std", "low", "high"), ()),
    "uniform": (("low", "high"), ()),
    "log_uniform": (("low", "high"), ()),
    "choice": (("values",), ("weights",)),
}
#: ``relative``: how a draw becomes the key's value.
RELATIVE = ("absolute", "offset", "factor")
#: Sampling plans.
PLANS = ("random", "lhs", "sobol")
_EPS = 1e-12  # keeps the inverse CDFs of unbounded distributions finite


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{where} = {value!r}: must be a number")
    if not math.isfinite(value):
        raise ValueError(f"{where} = {value!r}: must be finite")
    return float(value)


@dataclass(frozen=True)
class Distribution:
    """One uncertain quantity's distribution.

    Attributes
    ----------
    kind : {"normal", "truncated_normal", "uniform", "log_uniform", "choice"}
    parameters : mapping
        ``mean, std`` (normal); ``mean, std, low, high`` (truncated normal: the normal
        restricted to [low, high]); ``low, high`` (uniform, log-uniform with
        ``0 < low``); ``values`` and optional ``weights`` (choice).
    relative : {"absolute", "offset", "factor"}
        The draw is the value, is added to the nominal value, or multiplies it (each
        component of a vector).
    """

    kind: str
    parameters: Mapping[str, Any] = field(default_factory=dict)
    relative: str = "absolute"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str) -> Distribution:
        """Validate one ``[uncertain.NAME]`` table (without its ``keys``).

        Raises
        ------
        ValueError
            Naming ``where.<field>``: unknown distribution or field, a missing
            parameter, ``std < 0``, ``low >= high``, ``low <= 0`` for log-uniform, an empty
            choice, bad weights.
        """
        data = dict(data)
        kind = data.pop("distribution", None)
        if kind is None:
            raise ValueError(f"{where}: needs a distribution ({', '.join(DISTRIBUTIONS)})")
        if kind not in DISTRIBUTIONS:
            raise ValueError(f"{where}.distribution = {kind!r}: must be one of "
                             f"{', '.join(DISTRIBUTIONS)}")
        relative = data.pop("relative", "absolute")
        if relative not in RELATIVE:
            raise ValueError(f"{where}.relative = {relative!r}: must be one of "
                             f"{', '.join(RELATIVE)}")
        required, optional = DISTRIBUTIONS[kind]
        for k in data:
            if k not in required + optional:
                raise ValueError(f"{where}: unknown key {k!r} for a {kind} distribution; "
                                 f"allowed: distribution, relative, keys, "
                                 f"{', '.join(required + optional)}")
        for k in required:
            if k not in data:
                raise ValueError(f"{where}: a {kind} distribution needs {k!r} "
                                 f"({', '.join(required)})")
        p: dict[str, Any] = {}
        if kind == "choice":
            values = data["values"]
            if not isinstance(values, list) or not values:
                raise ValueError(f"{where}.values = {values!r}: must be a non-empty list")
            numeric = all(isinstance(v, int | float) and not isinstance(v, bool)
                          for v in values)
            if relative != "absolute" and not numeric:
                raise ValueError(f"{where}.relative = {relative!r}: needs numeric values")
            p["values"] = list(values)
            if "weights" in data:
                w = data["weights"]
                if (not isinstance(w, list) or len(w) != len(values)
                        or not all(isinstance(x, int | float) and not isinstance(x, bool)
                                   and math.isfinite(x) and x >= 0 for x in w)
                        or not sum(w) > 0):
                    raise ValueError(f"{where}.weights = {w!r}: must be {len(values)} "
                                     "numbers >= 0, not all zero")
                p["weights"] = [float(x) for x in w]
        else:
            for k in required:
                p[k] = _number(data[k], f"{where}.{k}")
            if "std" in p and p["std"] < 0:
                raise ValueError(f"{where}.std = {p['std']!r}: must be >= 0")
            if kind == "truncated_normal" and p["std"] == 0:
                raise ValueError(f"{where}.std = 0: a truncated normal needs std > 0")
            if "low" in p and not p["low"] < p["high"]:
                raise ValueError(f"{where}: low = {p['low']!r} must be < high = "
                                 f"{p['high']!r}")
            if kind == "log_uniform" and p["low"] <= 0:
                raise ValueError(f"{where}.low = {p['low']!r}: a log-uniform "
                                 "distribution needs 0 < low < high")
            if kind == "truncated_normal":
                a, b = ((p["low"] - p["mean"]) / p["std"], (p["high"] - p["mean"]) / p["std"])
                from scipy.special import ndtr

                if not ndtr(b) - ndtr(a) > 1e-12:
                    raise ValueError(f"{where}: [low, high] = [{p['low']!r}, {p['high']!r}] "
                                     "holds no probability of the normal "
                                     f"({p['mean']!r}, {p['std']!r})")
        return cls(kind, p, relative)

    @property
    def numeric(self) -> bool:
        """Whether every draw is a real number."""
        if self.kind != "choice":
            return True
        return all(isinstance(v, int | float) and not isinstance(v, bool)
                   for v in self.parameters["values"])

    def ppf(self, u: np.ndarray) -> list:
        """Draws from uniforms ``u`` in (0, 1): the inverse CDF.

        Returns a list of Python values (floats, or the choice's values as given).
        """
        from scipy import stats

        u = np.clip(np.asarray(u, dtype=float), _EPS, 1.0 - _EPS)
        p = self.parameters
        if self.kind == "normal":
            x = p["mean"] + p["std"] * stats.norm.ppf(u) if p["std"] > 0 else \
                np.full_like(u, p["mean"])
        elif self.kind == "truncated_normal":
            a, b = (p["low"] - p["mean"]) / p["std"], (p["high"] - p["mean"]) / p["std"]
            x = np.clip(stats.truncnorm.ppf(u, a, b, loc=p["mean"], scale=p["std"]),
                        p["low"], p["high"])
        elif self.kind == "uniform":
            x = p["low"] + (p["high"] - p["low"]) * u
        elif self.kind == "log_uniform":
            lo, hi = math.log(p["low"]), math.log(p["high"])
            x = np.exp(lo + (hi - lo) * u)
        else:
            w = np.asarray(p.get("weights", [1.0] * len(p["values"])), dtype=float)
            edges = np.cumsum(w) / w.sum()
            idx = np.minimum(np.searchsorted(edges, u, side="right"), len(edges) - 1)
            return [p["values"][i] for i in idx]
        return [float(v) for v in x]

    def bounds(self) -> tuple[float, float]:
        """The range a worst-case search explores: [low, high] for bounded
        distributions, mean ± 3 std for a normal (choice: its smallest and largest
        value)."""
        p = self.parameters
        if self.kind == "normal":
            return p["mean"] - 3 * p["std"], p["mean"] + 3 * p["std"]
        if self.kind == "choice":
            if not self.numeric:
                raise ValueError("a worst-case search needs numeric choices")
            return float(min(p["values"])), float(max(p["values"]))
        return p["low"], p["high"]

    def snap(self, x: float) -> Any:
        """A worst-case search's point as a draw of this distribution (a choice's
        nearest value; log-uniform and bounded ones clipped)."""
        if self.kind == "choice":
            values = self.parameters["values"]
            return min(values, key=lambda v: (abs(v - x), values.index(v)))
        lo, hi = self.bounds()
        return float(min(max(x, lo), hi))


def unit_table(plan: str, n: int, d: int, seed: int) -> np.ndarray:
    """The ``(n, d)`` table of numbers in [0, 1) a plan draws from a seed.

    Parameters
    ----------
    plan : {"random", "lhs", "sobol"}
    n, d : int
        Samples and uncertain quantities.
    seed : int
        The campaign's seed; ``numpy.random.default_rng(SeedSequence(seed))`` drives
        the plan.
    """
    from scipy.stats import qmc

    if plan not in PLANS:
        raise ValueError(f"plan = {plan!r}: must be one of {', '.join(PLANS)}")
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    if plan == "random":
        return rng.random((n, d))
    if plan == "lhs":
        return qmc.LatinHypercube(d, rng=rng).random(n)
    with warnings.catch_warnings():  # balance needs n = 2^m; any n is still a valid design
        warnings.simplefilter("ignore", UserWarning)
        return qmc.Sobol(d, scramble=True, rng=rng).random(n)


def sample_seeds(seed: int, n: int) -> list[int]:
    """Each sample's own stream: the first 63-bit word of
    ``SeedSequence(seed).spawn(n)[i]`` (``numpy.random.default_rng(SeedSequence(seed)
    .spawn(n)[i])`` is the stream itself)."""
    children = np.random.SeedSequence(seed).spawn(n)
    return [int(c.generate_state(1, np.uint64)[0] >> np.uint64(1)) for c in children]


def _is_sequence(x: Any) -> bool:
    return isinstance(x, Sequence) and not isinstance(x, str)
