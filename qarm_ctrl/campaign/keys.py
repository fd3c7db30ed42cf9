"""The keys a campaign can vary: a registry of key spaces, extensible by later stages.

A campaign's uncertain quantities are dotted keys (``params.m_2``, ``arm.q1``,
``simulate.sample_time``).  Each key belongs to one :class:`KeySpace`, which says which
keys it has, what a key's nominal value is and how a set of values is applied to a
:class:`SampleContext` (the design, the scenario and the options of ``simulate()``).
Three spaces ship:

* ``design``: every key of :meth:`qarm_ctrl.Design.keys` under ``params.``, ``gains.``
  and ``config.`` (applied with :meth:`Design.replace`);
* ``scenario``: the scenario's dotted keys (``duration``, ``arm.q1``,
  ``disturbance.torque``, ...; applied with :meth:`Scenario.with_overrides`);
* ``simulate``: options of :func:`~qarm_ctrl.simulation.simulate`
  (``simulate.sample_time``, 0 meaning continuous time; ``simulate.computation_delay``).

A vector key can be varied one component at a time: ``disturbance.torque[1]``.
A later stage (sensors, rotor dynamics, wind) adds its keys with
:func:`register_key_space`; nothing else in the campaign package changes.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["KeySpace", "SampleContext", "register_key_space", "key_spaces", "resolve_key",
           "all_keys", "nominal_value", "apply_values"]


@dataclass(frozen=True)
class SampleContext:
    """What one run is made of: the design, the scenario and ``simulate()``'s options.

    Attributes
    ----------
    design : qarm_ctrl.Design
    scenario : qarm_ctrl.simulation.Scenario
    options : mapping
        Keyword arguments of :meth:`Design.simulate` (``duration``, ``sample_time``, ...).
    """

    design: Any
    scenario: Any
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class KeySpace:
    """A family of dotted keys a campaign can vary.

    Attributes
    ----------
    name : str
        ``"design"``, ``"scenario"``, ``"simulate"``, ...
    keys : callable() -> iterable of str
        Every key of the space.
    nominal : callable(SampleContext, key) -> value
        The key's value in the campaign's nominal run (for ``relative`` distributions
        and for runs that do not vary it).
    apply : callable(SampleContext, dict of key -> value) -> SampleContext
        The context with the values set; raises ``ValueError`` for a value the target
        rejects (the sample is then recorded as invalid).
    """

    name: str
    keys: Callable[[], Iterable[str]]
    nominal: Callable[[SampleContext, str], Any]
    apply: Callable[[SampleContext, dict[str, Any]], SampleContext]


_SPACES: dict[str, KeySpace] = {}


def register_key_space(space: KeySpace, *, replace: bool = False) -> None:
    """Add a key space (a later stage's keys: ``rotor.*``, ``sensors.*``, ``wind.*``).

    Parameters
    ----------
    space : KeySpace
    replace : bool
        Allow replacing a space of the same name.

    Raises
    ------
    ValueError
        If a space of that name exists (and ``replace`` is false), or if one of its keys
        already belongs to another space.
    """
    if space.name in _SPACES and not replace:
        raise ValueError(f"key space {space.name!r} is already registered")
    mine = set(space.keys())
    for other in _SPACES.values():
        if other.name != space.name and mine & set(other.keys()):
            clash = sorted(mine & set(other.keys()))[0]
            raise ValueError(f"key {clash!r} of space {space.name!r} already belongs to "
                             f"space {other.name!r}")
    _SPACES[space.name] = space


def key_spaces() -> tuple[KeySpace, ...]:
    """The registered key spaces, in the order their values are applied."""
    return tuple(_SPACES.values())


def all_keys() -> tuple[str, ...]:
    """Every dotted key a campaign can vary."""
    return tuple(k for s in _SPACES.values() for k in s.keys())


_COMPONENT = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")


def resolve_key(key: str) -> tuple[KeySpace, str, int | None]:
    """``(space, base key, component index or None)`` of a dotted key.

    Raises
    ------
    ValueError
        For an unknown key: the closest known keys and the keys of its table.
    """
    m = _COMPONENT.match(key)
    base, index = (m["base"], int(m["index"])) if m else (key, None)
    for space in _SPACES.values():
        if base in set(space.keys()):
            return space, base, index
    import difflib

    keys = all_keys()
    near = difflib.get_close_matches(base, keys, n=3, cutoff=0.6)
    table = base.partition(".")[0] + "."
    same = [k for k in keys if k.startswith(table)] if "." in base else []
    hint = f" (did you mean {' or '.join(map(repr, near))}?)" if near else ""
    listed = (f"allowed in [{table[:-1]}]: {', '.join(same)}" if same else
              "allowed: " + ", ".join(dict.fromkeys(
                  k.partition(".")[0] + (".*" if "." in k else "") for k in keys)))
    raise ValueError(f"unknown key {key!r}{hint}; {listed}")


def nominal_value(ctx: SampleContext, key: str) -> Any:
    """The nominal value of a key (a component of a vector key for ``key[i]``)."""
    space, base, index = resolve_key(key)
    value = space.nominal(ctx, base)
    if index is None:
        return value
    if not isinstance(value, list | tuple) or index >= len(value):
        raise ValueError(f"key {key!r}: {base!r} is not a vector with a component {index}")
    return value[index]


def apply_values(ctx: SampleContext, values: Mapping[str, Any]) -> SampleContext:
    """The context with every value set, space by space in registration order."""
    per_space: dict[str, dict[str, Any]] = {}
    vectors: dict[str, list] = {}
    for key, value in values.items():
        space, base, index = resolve_key(key)
        target = per_space.setdefault(space.name, {})
        if index is None:
            target[base] = value
        else:
            vec = vectors.setdefault(base, list(space.nominal(ctx, base)))
            vec[index] = value
            target[base] = vec
    for space in _SPACES.values():
        if space.name in per_space:
            ctx = space.apply(ctx, per_space[space.name])
    return ctx


# -- the shipped spaces ----------------------------------------------------------------------

def _design_keys() -> tuple[str, ...]:
    from qarm_ctrl.design import Design

    return tuple(k for k in Design.keys() if k.partition(".")[0] in ("params", "gains", "config"))


def _design_nominal(ctx: SampleContext, key: str) -> Any:
    value = ctx.design.get(key)
    if key == "config.nominal_inertia" and value is None:  # the bare quadrotor's, as built
        p = ctx.design.params
        return [p.I_x, p.I_y, p.I_z]
    return list(value) if isinstance(value, tuple) else value


def _design_apply(ctx: SampleContext, values: dict[str, Any]) -> SampleContext:
    pairs = [x for kv in values.items() for x in kv]
    return dataclasses.replace(ctx, design=ctx.design.replace(*pairs, source="campaign"))


_SCENARIO_KEYS = ("duration", "initial.position", "initial.psi", "reference.position",
                  "reference.velocity", "reference.psi", "arm.q1", "arm.dq1", "arm.ddq1",
                  "force.start", "force.end", "disturbance.torque")


def _scenario_nominal(ctx: SampleContext, key: str) -> Any:
    if key == "duration" and ctx.options.get("duration") is not None:
        return ctx.options["duration"]
    data = ctx.scenario.to_dict()
    section, _, name = key.partition(".")
    return data[section] if not name else data[section][name]


def _scenario_apply(ctx: SampleContext, values: dict[str, Any]) -> SampleContext:
    values = dict(values)
    options = dict(ctx.options)
    if "duration" in values:  # simulate(duration=) would override the scenario's
        options["duration"] = values["duration"]
    return SampleContext(ctx.design, ctx.scenario.with_overrides(values), options)


_SIMULATE_KEYS = ("simulate.sample_time", "simulate.computation_delay")


def _simulate_nominal(ctx: SampleContext, key: str) -> Any:
    name = key.partition(".")[2]
    value = ctx.options.get(name)
    if name == "sample_time":
        return 0.0 if value is None else value
    return bool(value)


def _simulate_apply(ctx: SampleContext, values: dict[str, Any]) -> SampleContext:
    options = dict(ctx.options)
    for key, value in values.items():
        name = key.partition(".")[2]
        if name == "sample_time":
            if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
                raise ValueError(f"{key} = {value!r}: must be a period >= 0 s "
                                 "(0: continuous time)")
            options[name] = None if value == 0 else float(value)
        else:
            if not isinstance(value, bool):
                raise ValueError(f"{key} = {value!r}: must be true or false")
            options[name] = value
    if options.get("computation_delay") and options.get("sample_time") is None:
        raise ValueError("simulate.computation_delay = true needs a sample time "
                         "(simulate.sample_time > 0)")
    return dataclasses.replace(ctx, options=options)


register_key_space(KeySpace("design", _design_keys, _design_nominal, _design_apply))
register_key_space(KeySpace("scenario", lambda: _SCENARIO_KEYS, _scenario_nominal,
                            _scenario_apply))
register_key_space(KeySpace("simulate", lambda: _SIMULATE_KEYS, _simulate_nominal,
                            _simulate_apply))
